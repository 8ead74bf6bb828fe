//! serde mirrors of the plant's output types (which crates/model does not derive `Serialize`
//! for). serde's remote derive refuses a mirror field the real type lacks, and
//! [`every_plant_field_is_mirrored`] fails to build when the plant gains a field the
//! mirrors lack: the digest cannot drift from the data silently. When the model derives `Serialize`
//! itself, this file goes.

use dct_model::driveline::{ClutchTick, EnergyLedger, SynchroTick, BODY_COUNT, MESH_COUNT};
use dct_model::mesh::Flank;
use dct_model::rattle::MeshTick;
use dct_model::synchro::SyncState;
use dct_model::{DriveLineInputs, DriveLineOutputs, SynchroCommand};
use serde::ser::{SerializeTuple, Serializer};
use serde::Serialize;

/// A reference to a plant value, serialised through its mirror.
struct Via<'a, T>(&'a T);

macro_rules! via {
    ($t:ty, $def:ident) => {
        impl Serialize for Via<'_, $t> {
            fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                $def::serialize(self.0, s)
            }
        }
    };
}
via!(MeshTick, MeshTickDef);
via!(ClutchTick, ClutchTickDef);
via!(SynchroTick, SynchroTickDef);
via!(SynchroCommand, SynchroCommandDef);

/// A fixed array of a plant type, element by element (a tuple, as serde does arrays).
fn array<S, T, const N: usize>(v: &[T; N], s: S) -> Result<S::Ok, S::Error>
where
    S: Serializer,
    for<'a> Via<'a, T>: Serialize,
{
    let mut t = s.serialize_tuple(N)?;
    for x in v {
        t.serialize_element(&Via(x))?;
    }
    t.end()
}

#[derive(Serialize)]
#[serde(remote = "Flank")]
enum FlankDef {
    Free,
    Drive,
    Back,
}

#[derive(Serialize)]
#[serde(remote = "MeshTick")]
struct MeshTickDef {
    x_m: f64,
    xdot_m_s: f64,
    force_n: f64,
    #[serde(with = "FlankDef")]
    flank: Flank,
    impacts_drive: u32,
    impacts_back: u32,
    impact_speed_sum_m_s: f64,
    impact_speed2_sum_m2_s2: f64,
    max_impact_speed_m_s: f64,
    drive_contact_substeps: u32,
    back_contact_substeps: u32,
    substeps: u32,
    max_contact_force_n: f64,
}

#[derive(Serialize)]
#[serde(remote = "ClutchTick")]
struct ClutchTickDef {
    torque_nm: f64,
    slip_rad_s: f64,
    clamp_force_n: f64,
    stuck: bool,
    slip_energy_j: f64,
}

#[derive(Serialize)]
#[serde(remote = "SynchroTick")]
struct SynchroTickDef {
    state: SyncState,
    gear: u8,
    engaged_gear: u8,
    fork_position_mm: f64,
    cone_torque_nm: f64,
    command_rejected: bool,
}

#[derive(Serialize)]
#[serde(remote = "EnergyLedger")]
struct EnergyLedgerDef {
    work_in_j: f64,
    dissipated_j: f64,
    kinetic_j: f64,
    elastic_j: f64,
    conservative_work_j: f64,
}

#[derive(Serialize)]
#[serde(remote = "DriveLineOutputs")]
pub(super) struct DriveLineOutputsDef {
    time_s: f64,
    speed_rad_s: [f64; BODY_COUNT],
    #[serde(serialize_with = "array")]
    mesh: [MeshTick; MESH_COUNT],
    #[serde(serialize_with = "array")]
    clutch: [ClutchTick; 2],
    #[serde(serialize_with = "array")]
    synchro: [SynchroTick; 2],
    engine_torque_nm: f64,
    engine_mean_torque_nm: f64,
    engine_load: f64,
    output_torque_nm: f64,
    road_load_nm: f64,
    vehicle_speed_m_s: f64,
    vehicle_acceleration_m_s2: f64,
    oil_temperature_c: f64,
    #[serde(with = "EnergyLedgerDef")]
    energy: EnergyLedger,
}

#[derive(Serialize)]
#[serde(remote = "SynchroCommand")]
struct SynchroCommandDef {
    target_gear: u8,
    fork_force_n: f64,
}

#[derive(Serialize)]
#[serde(remote = "DriveLineInputs")]
pub(super) struct DriveLineInputsDef {
    clutch_force_cmd_n: [f64; 2],
    #[serde(serialize_with = "array")]
    synchro: [SynchroCommand; 2],
    pedal: f64,
    brake: f64,
    torque_reduction_nm: f64,
}

/// serde's remote derive checks that each mirror's fields exist on the plant type, not that
/// it has them all. These patterns (no `..`) do: a field added to the plant breaks the build
/// here until it is named, and so added to its mirror above (tick_record tests check that
/// the record's digest sees the fields the old hand-kept digest missed).
#[allow(dead_code)]
fn every_plant_field_is_mirrored(o: &DriveLineOutputs, i: &DriveLineInputs) {
    let DriveLineOutputs {
        time_s: _,
        speed_rad_s: _,
        mesh,
        clutch,
        synchro,
        engine_torque_nm: _,
        engine_mean_torque_nm: _,
        engine_load: _,
        output_torque_nm: _,
        road_load_nm: _,
        vehicle_speed_m_s: _,
        vehicle_acceleration_m_s2: _,
        oil_temperature_c: _,
        energy,
    } = o;
    let MeshTick {
        x_m: _,
        xdot_m_s: _,
        force_n: _,
        flank: _,
        impacts_drive: _,
        impacts_back: _,
        impact_speed_sum_m_s: _,
        impact_speed2_sum_m2_s2: _,
        max_impact_speed_m_s: _,
        drive_contact_substeps: _,
        back_contact_substeps: _,
        substeps: _,
        max_contact_force_n: _,
    } = &mesh[0];
    let ClutchTick {
        torque_nm: _,
        slip_rad_s: _,
        clamp_force_n: _,
        stuck: _,
        slip_energy_j: _,
    } = &clutch[0];
    let SynchroTick {
        state: _,
        gear: _,
        engaged_gear: _,
        fork_position_mm: _,
        cone_torque_nm: _,
        command_rejected: _,
    } = &synchro[0];
    let EnergyLedger {
        work_in_j: _,
        dissipated_j: _,
        kinetic_j: _,
        elastic_j: _,
        conservative_work_j: _,
    } = energy;
    let DriveLineInputs {
        clutch_force_cmd_n: _,
        synchro,
        pedal: _,
        brake: _,
        torque_reduction_nm: _,
    } = i;
    let SynchroCommand {
        target_gear: _,
        fork_force_n: _,
    } = &synchro[0];
    match Flank::Free {
        Flank::Free | Flank::Drive | Flank::Back => {}
    }
}
