//! What each frame of `dbc/dct_bench.dbc` means at the level of physical values, for both
//! ends of the bus: the bench writes the BENCH messages and reads the TCU ones, the TCU the
//! other way round, and both use these same maps, so the two sides cannot drift apart.
//!
//! Every signal and value-table entry is looked up by name once, when the map is built, and
//! its unit is checked against the unit conversion done here (rpm to rad/s, % to 0..1,
//! km/h to m/s): a DBC that changed a unit fails at start instead of scaling silently wrong.
//! Encoding and decoding then neither allocate nor fail.
//!
//! Decoding is defensive. An analog value outside the DBC range is clamped to it and
//! counted in [`Decoded::clamped`]; a raw value that is not in the signal's value table
//! (a gear 9, a lever 7) makes the frame [`Decoded::invalid`], and receivers then ignore the
//! whole frame and keep the previous values.

use std::f64::consts::PI;

use serde::{Deserialize, Serialize};

use dct_signals::{Codec, LookupError, MessageHandle, MessageRef, Payload, SignalHandle};

use crate::controller::{DriverLever, ShiftPhase, SyncCommand};

/// rad/s per rpm.
pub const RAD_S_PER_RPM: f64 = PI / 30.0;
/// m/s per km/h.
pub const M_S_PER_KM_H: f64 = 1.0 / 3.6;
/// Brake pedal (0..1) above which the brake switch reads "Pressed".
pub const BRAKE_SWITCH_THRESHOLD: f64 = 0.02;

/// The DBC does not fit the meaning given to it here.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum MapError {
    #[error(transparent)]
    Lookup(#[from] LookupError),
    #[error("signal {signal}: unit is {found:?}, the bench expects {expected:?}")]
    Unit {
        signal: String,
        expected: String,
        found: String,
    },
    #[error("message {0}: no E2E protection, but the bench needs every frame protected")]
    Unprotected(String),
}

/// A decoded value and what was wrong with it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Decoded<T> {
    pub value: T,
    /// Analog values outside the DBC range, clamped to it.
    pub clamped: u8,
    /// A value-table signal carried a raw value the table does not name: do not apply.
    pub invalid: bool,
}

/// One analog signal with its unit-checked range.
#[derive(Clone, Copy, Debug)]
pub struct Sig {
    pub handle: SignalHandle,
    pub min: f64,
    pub max: f64,
}

impl Sig {
    fn lookup(msg: &MessageRef<'_>, name: &str, unit: &str) -> Result<Sig, MapError> {
        let handle = msg.signal(name)?;
        let Some((_, def)) = msg.signals().find(|(h, _)| *h == handle) else {
            return Err(LookupError::NoSignal {
                message: msg.name().to_string(),
                signal: name.to_string(),
            }
            .into());
        };
        if def.unit != unit {
            return Err(MapError::Unit {
                signal: name.to_string(),
                expected: unit.to_string(),
                found: def.unit.clone(),
            });
        }
        Ok(Sig {
            handle,
            min: def.min,
            max: def.max,
        })
    }

    fn write(&self, codec: &Codec, p: &mut Payload, value: f64) {
        // Out-of-range values are clamped and counted by the codec (the payload's flag).
        let _ = codec.set(p, self.handle, value);
    }

    fn read(&self, codec: &Codec, data: &[u8], clamped: &mut u8) -> f64 {
        let v = codec.get(data, self.handle);
        if v.is_nan() || v < self.min || v > self.max {
            *clamped = clamped.saturating_add(1);
            if v.is_nan() {
                return self.min;
            }
        }
        v.clamp(self.min, self.max)
    }
}

/// A value-table signal: entry `i` of `names` is the `i`-th variant of the Rust enum.
#[derive(Clone, Copy, Debug)]
pub struct EnumSig<const N: usize> {
    pub handle: SignalHandle,
    /// Physical value of each entry, from the DBC's `VAL_` table.
    values: [f64; N],
}

impl<const N: usize> EnumSig<N> {
    fn lookup(
        codec: &Codec,
        msg: &MessageRef<'_>,
        name: &str,
        names: [&str; N],
    ) -> Result<Self, MapError> {
        let handle = msg.signal(name)?;
        let mut values = [0.0; N];
        for (v, n) in values.iter_mut().zip(names) {
            *v = codec.enum_value(handle, n)?;
        }
        Ok(Self { handle, values })
    }

    fn write(&self, codec: &Codec, p: &mut Payload, index: usize) {
        if let Some(&v) = self.values.get(index) {
            let _ = codec.set(p, self.handle, v);
        }
    }

    /// The entry the frame carries; `None` for a value the table does not name.
    fn read(&self, codec: &Codec, data: &[u8]) -> Option<usize> {
        let v = codec.get(data, self.handle);
        self.values.iter().position(|&x| (x - v).abs() < 1e-9)
    }
}

fn protected(msg: &MessageRef<'_>) -> Result<MessageHandle, MapError> {
    if msg.def().e2e.is_none() {
        return Err(MapError::Unprotected(msg.name().to_string()));
    }
    Ok(msg.handle())
}

const GEAR_NAMES: [&str; 7] = [
    "Neutral", "Gear1", "Gear2", "Gear3", "Gear4", "Gear5", "Gear6",
];
const OFF_ON_PADDLE: [&str; 2] = ["Released", "Pressed"];

fn gear_index(gear: u8) -> usize {
    usize::from(gear).min(GEAR_NAMES.len())
}

/// Reads a gear signal into `out`; marks `invalid` on an unknown value.
fn read_gear(sig: &EnumSig<7>, codec: &Codec, data: &[u8], invalid: &mut bool) -> u8 {
    match sig.read(codec, data) {
        Some(g) => g as u8,
        None => {
            *invalid = true;
            0
        }
    }
}

// ---------------------------------------------------------------------------------------
// Values carried by the frames.

/// Shaft speeds of `BENCH_TransSpeeds`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ShaftSpeeds {
    /// Odd and even input (primary) shafts, rad/s.
    pub input_rad_s: [f64; 2],
    /// Gearbox output (differential), rad/s.
    pub output_rad_s: f64,
}

/// Synchroniser state as `BENCH_SyncFb` reports it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SyncState {
    #[default]
    Neutral,
    Synchronising,
    Engaged,
    /// The synchroniser refused its command (e.g. a gear not on its shaft).
    Fault,
}

const SYNC_STATE_NAMES: [&str; 4] = ["Neutral", "Synchronising", "Engaged", "Fault"];

impl SyncState {
    fn index(self) -> usize {
        self as usize
    }
    fn from_index(i: usize) -> Self {
        [
            SyncState::Neutral,
            SyncState::Synchronising,
            SyncState::Engaged,
            SyncState::Fault,
        ][i.min(3)]
    }
}

/// One shaft of `BENCH_SyncFb`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SyncReport {
    pub fork_position_mm: f64,
    pub state: SyncState,
    /// Gear locked on the shaft, 0 for none.
    pub engaged_gear: u8,
}

/// `BENCH_Engine`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EngineReport {
    pub speed_rad_s: f64,
    /// Actual (mean) engine torque, N m.
    pub torque_nm: f64,
    /// Accelerator pedal 0..1.
    pub pedal: f64,
}

/// `BENCH_Driver`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DriverReport {
    pub lever: DriverLever,
    pub paddle_up: bool,
    pub paddle_down: bool,
    /// Brake pedal 0..1, carried as a pressure (full pedal = the signal's DBC maximum).
    pub brake: f64,
}

const LEVER_NAMES: [&str; 5] = ["P", "R", "N", "D", "M"];
const LEVERS: [DriverLever; 5] = [
    DriverLever::Park,
    DriverLever::Reverse,
    DriverLever::Neutral,
    DriverLever::Drive,
    DriverLever::Manual,
];

/// `BENCH_Vehicle`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct VehicleReport {
    pub speed_m_s: f64,
    pub oil_temperature_c: f64,
}

/// State of the bench in `BENCH_Status`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BenchState {
    #[default]
    Init,
    Running,
    SafeState,
    Aborted,
}

const BENCH_STATE_NAMES: [&str; 4] = ["Init", "Running", "SafeState", "Aborted"];
const BENCH_STATES: [BenchState; 4] = [
    BenchState::Init,
    BenchState::Running,
    BenchState::SafeState,
    BenchState::Aborted,
];

/// `BENCH_Status`: what the bench says about itself.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct BenchStatus {
    pub sim_time_s: f64,
    /// Deadline misses of the simulation thread since start (saturates in the frame).
    pub deadline_misses: u64,
    pub state: BenchState,
}

/// Fault flags of `TCU_Status`, in DBC bit order.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct StatusFaults {
    pub clutch1: bool,
    pub clutch2: bool,
    pub sync_odd: bool,
    pub sync_even: bool,
    pub sensor: bool,
    /// The TCU's receive supervision of the bench's frames failed (timeout or E2E).
    pub bus_rx: bool,
    pub over_temp: bool,
    pub internal: bool,
}

impl StatusFaults {
    fn as_array(&self) -> [bool; 8] {
        [
            self.clutch1,
            self.clutch2,
            self.sync_odd,
            self.sync_even,
            self.sensor,
            self.bus_rx,
            self.over_temp,
            self.internal,
        ]
    }

    fn from_array(a: [bool; 8]) -> Self {
        Self {
            clutch1: a[0],
            clutch2: a[1],
            sync_odd: a[2],
            sync_even: a[3],
            sensor: a[4],
            bus_rx: a[5],
            over_temp: a[6],
            internal: a[7],
        }
    }

    pub fn any(&self) -> bool {
        self.as_array().iter().any(|&b| b)
    }

    /// The reference TCU's fault bits (`controller::faults`) these flags stand for. Lossy:
    /// the status frame says which actuator is affected, not why.
    pub fn to_tcu_bits(&self) -> u8 {
        use crate::controller::faults as f;
        let mut bits = 0;
        if self.sync_odd || self.sync_even {
            bits |= f::PRESELECT_TIMEOUT;
        }
        if self.clutch1 || self.clutch2 {
            bits |= f::INERTIA_TIMEOUT;
        }
        if self.internal {
            bits |= f::REVERSE_UNAVAILABLE;
        }
        if self.bus_rx {
            bits |= f::BENCH_SILENT;
        }
        if self.sensor {
            bits |= f::INPUT_IMPLAUSIBLE;
        }
        bits
    }
}

/// `TCU_Status`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct TcuStatus {
    pub current_gear: u8,
    pub target_gear: u8,
    pub phase: ShiftPhase,
    pub faults: StatusFaults,
}

/// Entries of `TcuShiftPhase` in the order of [`PHASES`]; `Neutral` is optional (see
/// [`StatusMsg`]).
const PHASE_NAMES: [&str; 6] = [
    "Running",
    "Preselect",
    "Crossing",
    "Inertia",
    "Launch",
    "Safe",
];
const PHASES: [ShiftPhase; 6] = [
    ShiftPhase::Running,
    ShiftPhase::Preselect,
    ShiftPhase::Crossing,
    ShiftPhase::Inertia,
    ShiftPhase::Launch,
    ShiftPhase::Safe,
];

// ---------------------------------------------------------------------------------------
// The messages.

/// `TCU_ClutchCmd`: clamp-force targets of clutch 1 and 2, N.
#[derive(Clone, Copy, Debug)]
pub struct ClutchCmdMsg {
    pub msg: MessageHandle,
    force: [Sig; 2],
}

impl ClutchCmdMsg {
    pub fn write(&self, codec: &Codec, p: &mut Payload, force_n: &[f64; 2]) {
        for (s, &f) in self.force.iter().zip(force_n) {
            s.write(codec, p, f);
        }
    }
    pub fn read(&self, codec: &Codec, data: &[u8]) -> Decoded<[f64; 2]> {
        let mut clamped = 0;
        let value = self.force.map(|s| s.read(codec, data, &mut clamped));
        Decoded {
            value,
            clamped,
            invalid: false,
        }
    }
}

/// `TCU_SyncCmd`: target gear and fork force per secondary shaft (odd, even).
#[derive(Clone, Copy, Debug)]
pub struct SyncCmdMsg {
    pub msg: MessageHandle,
    target: [EnumSig<7>; 2],
    force: [Sig; 2],
}

impl SyncCmdMsg {
    pub fn write(&self, codec: &Codec, p: &mut Payload, cmd: &[SyncCommand; 2]) {
        for ((target, force), c) in self.target.iter().zip(&self.force).zip(cmd) {
            target.write(codec, p, gear_index(c.target_gear));
            force.write(codec, p, c.fork_force_n);
        }
    }
    pub fn read(&self, codec: &Codec, data: &[u8]) -> Decoded<[SyncCommand; 2]> {
        let (mut clamped, mut invalid) = (0, false);
        let mut value = [SyncCommand::default(); 2];
        for (k, v) in value.iter_mut().enumerate() {
            v.target_gear = read_gear(&self.target[k], codec, data, &mut invalid);
            v.fork_force_n = self.force[k].read(codec, data, &mut clamped);
        }
        Decoded {
            value,
            clamped,
            invalid,
        }
    }
}

/// `TCU_EngineTorqueReq`: torque reduction, N m; active exactly when above zero.
#[derive(Clone, Copy, Debug)]
pub struct TorqueReqMsg {
    pub msg: MessageHandle,
    active: EnumSig<2>,
    reduction: Sig,
}

impl TorqueReqMsg {
    pub fn write(&self, codec: &Codec, p: &mut Payload, reduction_nm: f64) {
        let active = reduction_nm > 0.0;
        self.active.write(codec, p, usize::from(active));
        self.reduction
            .write(codec, p, if active { reduction_nm } else { 0.0 });
    }
    /// The reduction in force: 0 unless the intervention is active.
    pub fn read(&self, codec: &Codec, data: &[u8]) -> Decoded<f64> {
        let mut clamped = 0;
        let reduction = self.reduction.read(codec, data, &mut clamped);
        let (value, invalid) = match self.active.read(codec, data) {
            Some(1) => (reduction, false),
            Some(_) => (0.0, false),
            None => (0.0, true),
        };
        Decoded {
            value,
            clamped,
            invalid,
        }
    }
}

/// `TCU_Status`. `ShiftPhase::Neutral` is sent as the DBC's "Neutral" entry when the value
/// table has one; the present DBC has none, so it goes out as "Running" with current and
/// target gear Neutral (0), and "Running" in gear 0 reads back as `Neutral`.
#[derive(Clone, Copy, Debug)]
pub struct StatusMsg {
    pub msg: MessageHandle,
    current: EnumSig<7>,
    target: EnumSig<7>,
    phase: EnumSig<6>,
    /// The DBC's value for `ShiftPhase::Neutral`, if its table has one.
    phase_neutral: Option<f64>,
    phase_handle: SignalHandle,
    faults: [Sig; 8],
}

impl StatusMsg {
    pub fn write(&self, codec: &Codec, p: &mut Payload, s: &TcuStatus) {
        let neutral_as_running = s.phase == ShiftPhase::Neutral && self.phase_neutral.is_none();
        let (current, target) = if neutral_as_running {
            (0, 0)
        } else {
            (s.current_gear, s.target_gear)
        };
        self.current.write(codec, p, gear_index(current));
        self.target.write(codec, p, gear_index(target));
        match (s.phase, self.phase_neutral) {
            (ShiftPhase::Neutral, Some(v)) => {
                let _ = codec.set(p, self.phase_handle, v);
            }
            (ShiftPhase::Neutral, None) => self.phase.write(codec, p, 0),
            (phase, _) => {
                let i = PHASES.iter().position(|&x| x == phase).unwrap_or(5);
                self.phase.write(codec, p, i);
            }
        }
        for (sig, on) in self.faults.iter().zip(s.faults.as_array()) {
            sig.write(codec, p, f64::from(u8::from(on)));
        }
    }

    pub fn read(&self, codec: &Codec, data: &[u8]) -> Decoded<TcuStatus> {
        let (mut clamped, mut invalid) = (0, false);
        let current_gear = read_gear(&self.current, codec, data, &mut invalid);
        let target_gear = read_gear(&self.target, codec, data, &mut invalid);
        let raw_phase = codec.get(data, self.phase_handle);
        let phase = match (self.phase.read(codec, data), self.phase_neutral) {
            (_, Some(v)) if (v - raw_phase).abs() < 1e-9 => ShiftPhase::Neutral,
            (Some(0), None) if current_gear == 0 => ShiftPhase::Neutral,
            (Some(i), _) => PHASES[i],
            (None, _) => {
                invalid = true;
                ShiftPhase::Safe
            }
        };
        let mut flags = [false; 8];
        for (f, sig) in flags.iter_mut().zip(&self.faults) {
            *f = sig.read(codec, data, &mut clamped) >= 0.5;
        }
        Decoded {
            value: TcuStatus {
                current_gear,
                target_gear,
                phase,
                faults: StatusFaults::from_array(flags),
            },
            clamped,
            invalid,
        }
    }
}

/// `BENCH_ClutchFb`: clamp force of clutch 1 and 2, N.
#[derive(Clone, Copy, Debug)]
pub struct ClutchFbMsg {
    pub msg: MessageHandle,
    force: [Sig; 2],
}

impl ClutchFbMsg {
    pub fn write(&self, codec: &Codec, p: &mut Payload, force_n: &[f64; 2]) {
        for (s, &f) in self.force.iter().zip(force_n) {
            s.write(codec, p, f);
        }
    }
    pub fn read(&self, codec: &Codec, data: &[u8]) -> Decoded<[f64; 2]> {
        let mut clamped = 0;
        let value = self.force.map(|s| s.read(codec, data, &mut clamped));
        Decoded {
            value,
            clamped,
            invalid: false,
        }
    }
}

/// `BENCH_TransSpeeds` (rpm on the bus, rad/s here).
#[derive(Clone, Copy, Debug)]
pub struct TransSpeedsMsg {
    pub msg: MessageHandle,
    input: [Sig; 2],
    output: Sig,
}

impl TransSpeedsMsg {
    pub fn write(&self, codec: &Codec, p: &mut Payload, s: &ShaftSpeeds) {
        for (sig, &w) in self.input.iter().zip(&s.input_rad_s) {
            sig.write(codec, p, w / RAD_S_PER_RPM);
        }
        self.output.write(codec, p, s.output_rad_s / RAD_S_PER_RPM);
    }
    pub fn read(&self, codec: &Codec, data: &[u8]) -> Decoded<ShaftSpeeds> {
        let mut clamped = 0;
        let input_rad_s = self
            .input
            .map(|s| s.read(codec, data, &mut clamped) * RAD_S_PER_RPM);
        let output_rad_s = self.output.read(codec, data, &mut clamped) * RAD_S_PER_RPM;
        Decoded {
            value: ShaftSpeeds {
                input_rad_s,
                output_rad_s,
            },
            clamped,
            invalid: false,
        }
    }
}

/// `BENCH_SyncFb`: per shaft fork position, state and engaged gear.
#[derive(Clone, Copy, Debug)]
pub struct SyncFbMsg {
    pub msg: MessageHandle,
    fork: [Sig; 2],
    state: [EnumSig<4>; 2],
    engaged: [EnumSig<7>; 2],
}

impl SyncFbMsg {
    pub fn write(&self, codec: &Codec, p: &mut Payload, r: &[SyncReport; 2]) {
        for (k, r) in r.iter().enumerate() {
            self.fork[k].write(codec, p, r.fork_position_mm);
            self.state[k].write(codec, p, r.state.index());
            self.engaged[k].write(codec, p, gear_index(r.engaged_gear));
        }
    }
    pub fn read(&self, codec: &Codec, data: &[u8]) -> Decoded<[SyncReport; 2]> {
        let (mut clamped, mut invalid) = (0, false);
        let mut value = [SyncReport::default(); 2];
        for (k, v) in value.iter_mut().enumerate() {
            v.fork_position_mm = self.fork[k].read(codec, data, &mut clamped);
            v.state = match self.state[k].read(codec, data) {
                Some(i) => SyncState::from_index(i),
                None => {
                    invalid = true;
                    SyncState::Fault
                }
            };
            v.engaged_gear = read_gear(&self.engaged[k], codec, data, &mut invalid);
        }
        Decoded {
            value,
            clamped,
            invalid,
        }
    }
}

/// `BENCH_Engine` (rpm and % on the bus).
#[derive(Clone, Copy, Debug)]
pub struct EngineMsg {
    pub msg: MessageHandle,
    speed: Sig,
    torque: Sig,
    pedal: Sig,
}

impl EngineMsg {
    pub fn write(&self, codec: &Codec, p: &mut Payload, e: &EngineReport) {
        self.speed.write(codec, p, e.speed_rad_s / RAD_S_PER_RPM);
        self.torque.write(codec, p, e.torque_nm);
        self.pedal.write(codec, p, e.pedal * 100.0);
    }
    pub fn read(&self, codec: &Codec, data: &[u8]) -> Decoded<EngineReport> {
        let mut clamped = 0;
        let value = EngineReport {
            speed_rad_s: self.speed.read(codec, data, &mut clamped) * RAD_S_PER_RPM,
            torque_nm: self.torque.read(codec, data, &mut clamped),
            pedal: self.pedal.read(codec, data, &mut clamped) / 100.0,
        };
        Decoded {
            value,
            clamped,
            invalid: false,
        }
    }
}

/// `BENCH_Driver`.
#[derive(Clone, Copy, Debug)]
pub struct DriverMsg {
    pub msg: MessageHandle,
    lever: EnumSig<5>,
    paddle_up: EnumSig<2>,
    paddle_down: EnumSig<2>,
    brake_switch: EnumSig<2>,
    brake_pressure: Sig,
}

impl DriverMsg {
    pub fn write(&self, codec: &Codec, p: &mut Payload, d: &DriverReport) {
        let lever = LEVERS.iter().position(|&l| l == d.lever).unwrap_or(2);
        self.lever.write(codec, p, lever);
        self.paddle_up.write(codec, p, usize::from(d.paddle_up));
        self.paddle_down.write(codec, p, usize::from(d.paddle_down));
        self.brake_switch
            .write(codec, p, usize::from(d.brake > BRAKE_SWITCH_THRESHOLD));
        self.brake_pressure
            .write(codec, p, d.brake * self.brake_pressure.max);
    }
    pub fn read(&self, codec: &Codec, data: &[u8]) -> Decoded<DriverReport> {
        let (mut clamped, mut invalid) = (0, false);
        let mut flag = |s: &EnumSig<2>| match s.read(codec, data) {
            Some(i) => i == 1,
            None => {
                invalid = true;
                false
            }
        };
        let paddle_up = flag(&self.paddle_up);
        let paddle_down = flag(&self.paddle_down);
        let _switch = flag(&self.brake_switch);
        let lever = match self.lever.read(codec, data) {
            Some(i) => LEVERS[i],
            None => {
                invalid = true;
                DriverLever::Neutral
            }
        };
        let full = self.brake_pressure.max;
        let brake = if full > 0.0 {
            self.brake_pressure.read(codec, data, &mut clamped) / full
        } else {
            0.0
        };
        Decoded {
            value: DriverReport {
                lever,
                paddle_up,
                paddle_down,
                brake,
            },
            clamped,
            invalid,
        }
    }
}

/// `BENCH_Vehicle` (km/h on the bus).
#[derive(Clone, Copy, Debug)]
pub struct VehicleMsg {
    pub msg: MessageHandle,
    speed: Sig,
    oil: Sig,
}

impl VehicleMsg {
    pub fn write(&self, codec: &Codec, p: &mut Payload, v: &VehicleReport) {
        self.speed.write(codec, p, v.speed_m_s / M_S_PER_KM_H);
        self.oil.write(codec, p, v.oil_temperature_c);
    }
    pub fn read(&self, codec: &Codec, data: &[u8]) -> Decoded<VehicleReport> {
        let mut clamped = 0;
        let value = VehicleReport {
            speed_m_s: self.speed.read(codec, data, &mut clamped) * M_S_PER_KM_H,
            oil_temperature_c: self.oil.read(codec, data, &mut clamped),
        };
        Decoded {
            value,
            clamped,
            invalid: false,
        }
    }
}

/// `BENCH_Status`.
#[derive(Clone, Copy, Debug)]
pub struct BenchStatusMsg {
    pub msg: MessageHandle,
    state: EnumSig<4>,
    sim_time: Sig,
    misses: Sig,
}

impl BenchStatusMsg {
    pub fn write(&self, codec: &Codec, p: &mut Payload, s: &BenchStatus) {
        let i = BENCH_STATES.iter().position(|&x| x == s.state).unwrap_or(0);
        self.state.write(codec, p, i);
        // The DBC range of SimTime is its wrap-free span; past it the value is clamped.
        self.sim_time.write(codec, p, s.sim_time_s);
        // Saturates at the signal's maximum (the DBC says so).
        self.misses
            .write(codec, p, (s.deadline_misses as f64).min(self.misses.max));
    }
    pub fn read(&self, codec: &Codec, data: &[u8]) -> Decoded<BenchStatus> {
        let (mut clamped, mut invalid) = (0, false);
        let state = match self.state.read(codec, data) {
            Some(i) => BENCH_STATES[i],
            None => {
                invalid = true;
                BenchState::Init
            }
        };
        let value = BenchStatus {
            sim_time_s: self.sim_time.read(codec, data, &mut clamped),
            deadline_misses: self.misses.read(codec, data, &mut clamped) as u64,
            state,
        };
        Decoded {
            value,
            clamped,
            invalid,
        }
    }
}

/// Every message of the bus, resolved against a codec.
#[derive(Clone, Copy, Debug)]
pub struct BusMap {
    pub clutch_cmd: ClutchCmdMsg,
    pub sync_cmd: SyncCmdMsg,
    pub torque_req: TorqueReqMsg,
    pub tcu_status: StatusMsg,
    pub clutch_fb: ClutchFbMsg,
    pub trans_speeds: TransSpeedsMsg,
    pub sync_fb: SyncFbMsg,
    pub engine: EngineMsg,
    pub driver: DriverMsg,
    pub vehicle: VehicleMsg,
    pub bench_status: BenchStatusMsg,
}

impl BusMap {
    /// Resolves every message, signal and value-table entry by name and checks units.
    pub fn new(codec: &Codec) -> Result<Self, MapError> {
        let m = |name: &str| codec.message(name).map_err(MapError::from);
        let gear = |msg: &MessageRef<'_>, name: &str| EnumSig::lookup(codec, msg, name, GEAR_NAMES);

        let cmd = m("TCU_ClutchCmd")?;
        let clutch_cmd = ClutchCmdMsg {
            msg: protected(&cmd)?,
            force: [
                Sig::lookup(&cmd, "Clutch1ForceTarget", "N")?,
                Sig::lookup(&cmd, "Clutch2ForceTarget", "N")?,
            ],
        };
        let sync = m("TCU_SyncCmd")?;
        let sync_cmd = SyncCmdMsg {
            msg: protected(&sync)?,
            target: [
                gear(&sync, "SyncOddTargetGear")?,
                gear(&sync, "SyncEvenTargetGear")?,
            ],
            force: [
                Sig::lookup(&sync, "SyncOddForkForce", "N")?,
                Sig::lookup(&sync, "SyncEvenForkForce", "N")?,
            ],
        };
        let tq = m("TCU_EngineTorqueReq")?;
        let torque_req = TorqueReqMsg {
            msg: protected(&tq)?,
            active: EnumSig::lookup(
                codec,
                &tq,
                "TorqueInterventionActive",
                ["Inactive", "Active"],
            )?,
            reduction: Sig::lookup(&tq, "TorqueReductionReq", "N m")?,
        };
        let st = m("TCU_Status")?;
        let phase_handle = st.signal("TcuShiftPhase")?;
        let fault = |n: &str| Sig::lookup(&st, n, "");
        let tcu_status = StatusMsg {
            msg: protected(&st)?,
            current: gear(&st, "TcuCurrentGear")?,
            target: gear(&st, "TcuTargetGear")?,
            phase: EnumSig::lookup(codec, &st, "TcuShiftPhase", PHASE_NAMES)?,
            phase_neutral: codec.enum_value(phase_handle, "Neutral").ok(),
            phase_handle,
            faults: [
                fault("TcuFaultClutch1")?,
                fault("TcuFaultClutch2")?,
                fault("TcuFaultSyncOdd")?,
                fault("TcuFaultSyncEven")?,
                fault("TcuFaultSensor")?,
                fault("TcuFaultBusRx")?,
                fault("TcuFaultOverTemp")?,
                fault("TcuFaultInternal")?,
            ],
        };
        let fb = m("BENCH_ClutchFb")?;
        let clutch_fb = ClutchFbMsg {
            msg: protected(&fb)?,
            force: [
                Sig::lookup(&fb, "Clutch1ForceActual", "N")?,
                Sig::lookup(&fb, "Clutch2ForceActual", "N")?,
            ],
        };
        let ts = m("BENCH_TransSpeeds")?;
        let trans_speeds = TransSpeedsMsg {
            msg: protected(&ts)?,
            input: [
                Sig::lookup(&ts, "InputShaftOddSpeed", "rpm")?,
                Sig::lookup(&ts, "InputShaftEvenSpeed", "rpm")?,
            ],
            output: Sig::lookup(&ts, "OutputShaftSpeed", "rpm")?,
        };
        let sf = m("BENCH_SyncFb")?;
        let state = |n: &str| EnumSig::lookup(codec, &sf, n, SYNC_STATE_NAMES);
        let sync_fb = SyncFbMsg {
            msg: protected(&sf)?,
            fork: [
                Sig::lookup(&sf, "ForkPosOdd", "mm")?,
                Sig::lookup(&sf, "ForkPosEven", "mm")?,
            ],
            state: [state("SyncStateOdd")?, state("SyncStateEven")?],
            engaged: [gear(&sf, "EngagedGearOdd")?, gear(&sf, "EngagedGearEven")?],
        };
        let en = m("BENCH_Engine")?;
        let engine = EngineMsg {
            msg: protected(&en)?,
            speed: Sig::lookup(&en, "EngineSpeed", "rpm")?,
            torque: Sig::lookup(&en, "EngineTorqueActual", "N m")?,
            pedal: Sig::lookup(&en, "PedalPosition", "%")?,
        };
        let dr = m("BENCH_Driver")?;
        let switch = |n: &str| EnumSig::lookup(codec, &dr, n, OFF_ON_PADDLE);
        let driver = DriverMsg {
            msg: protected(&dr)?,
            lever: EnumSig::lookup(codec, &dr, "SelectorLever", LEVER_NAMES)?,
            paddle_up: switch("PaddleUp")?,
            paddle_down: switch("PaddleDown")?,
            brake_switch: switch("BrakeSwitch")?,
            brake_pressure: Sig::lookup(&dr, "BrakePressure", "bar")?,
        };
        let ve = m("BENCH_Vehicle")?;
        let vehicle = VehicleMsg {
            msg: protected(&ve)?,
            speed: Sig::lookup(&ve, "VehicleSpeed", "km/h")?,
            oil: Sig::lookup(&ve, "OilTemperature", "degC")?,
        };
        let bs = m("BENCH_Status")?;
        let bench_status = BenchStatusMsg {
            msg: protected(&bs)?,
            state: EnumSig::lookup(codec, &bs, "BenchState", BENCH_STATE_NAMES)?,
            sim_time: Sig::lookup(&bs, "SimTime", "s")?,
            misses: Sig::lookup(&bs, "DeadlineMisses", "")?,
        };
        Ok(Self {
            clutch_cmd,
            sync_cmd,
            torque_req,
            tcu_status,
            clutch_fb,
            trans_speeds,
            sync_fb,
            engine,
            driver,
            vehicle,
            bench_status,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn setup() -> (Codec, BusMap) {
        let codec = Codec::embedded().expect("embedded DBC");
        let map = BusMap::new(&codec).expect("the bench's DBC fits the map");
        (codec, map)
    }

    #[test]
    fn every_message_round_trips_within_its_resolution() {
        let (c, m) = setup();
        let mut p = c.payload(m.trans_speeds.msg);
        let speeds = ShaftSpeeds {
            input_rad_s: [420.0, -12.3],
            output_rad_s: 77.7,
        };
        m.trans_speeds.write(&c, &mut p, &speeds);
        let back = m.trans_speeds.read(&c, p.data());
        assert_eq!((back.clamped, back.invalid), (0, false));
        // 0.5 rpm and 0.25 rpm LSB: half of it in rad/s.
        assert!((back.value.input_rad_s[0] - 420.0).abs() <= 0.25 * RAD_S_PER_RPM + 1e-9);
        assert!((back.value.input_rad_s[1] + 12.3).abs() <= 0.25 * RAD_S_PER_RPM + 1e-9);
        assert!((back.value.output_rad_s - 77.7).abs() <= 0.125 * RAD_S_PER_RPM + 1e-9);

        let mut p = c.payload(m.sync_fb.msg);
        let r = [
            SyncReport {
                fork_position_mm: 7.99,
                state: SyncState::Engaged,
                engaged_gear: 3,
            },
            SyncReport {
                fork_position_mm: -1.5,
                state: SyncState::Synchronising,
                engaged_gear: 0,
            },
        ];
        m.sync_fb.write(&c, &mut p, &r);
        let back = m.sync_fb.read(&c, p.data());
        assert!(!back.invalid);
        assert_eq!(back.value[0].engaged_gear, 3);
        assert_eq!(back.value[1].state, SyncState::Synchronising);
        assert!((back.value[1].fork_position_mm + 1.5).abs() < 0.006);

        let mut p = c.payload(m.driver.msg);
        let d = DriverReport {
            lever: DriverLever::Manual,
            paddle_up: true,
            paddle_down: false,
            brake: 0.5,
        };
        m.driver.write(&c, &mut p, &d);
        let back = m.driver.read(&c, p.data());
        assert_eq!(back.value, d);

        let mut p = c.payload(m.tcu_status.msg);
        let s = TcuStatus {
            current_gear: 2,
            target_gear: 3,
            phase: ShiftPhase::Crossing,
            faults: StatusFaults {
                bus_rx: true,
                sync_even: true,
                ..StatusFaults::default()
            },
        };
        m.tcu_status.write(&c, &mut p, &s);
        assert_eq!(m.tcu_status.read(&c, p.data()).value, s);

        let mut p = c.payload(m.sync_cmd.msg);
        let cmd = [
            SyncCommand {
                target_gear: 5,
                fork_force_n: 600.0,
            },
            SyncCommand {
                target_gear: 0,
                fork_force_n: 0.0,
            },
        ];
        m.sync_cmd.write(&c, &mut p, &cmd);
        assert_eq!(m.sync_cmd.read(&c, p.data()).value, cmd);

        let mut p = c.payload(m.torque_req.msg);
        m.torque_req.write(&c, &mut p, 60.0);
        assert_eq!(m.torque_req.read(&c, p.data()).value, 60.0);
        let mut p = c.payload(m.torque_req.msg);
        m.torque_req.write(&c, &mut p, -5.0);
        assert_eq!(m.torque_req.read(&c, p.data()).value, 0.0);
    }

    #[test]
    fn neutral_phase_survives_the_dbc_without_a_neutral_entry() {
        let (c, m) = setup();
        let mut p = c.payload(m.tcu_status.msg);
        let s = TcuStatus {
            current_gear: 1,
            target_gear: 1,
            phase: ShiftPhase::Neutral,
            faults: StatusFaults::default(),
        };
        m.tcu_status.write(&c, &mut p, &s);
        let back = m.tcu_status.read(&c, p.data()).value;
        assert_eq!(back.phase, ShiftPhase::Neutral);
        // Running in a gear is not mistaken for neutral.
        let mut p = c.payload(m.tcu_status.msg);
        let running = TcuStatus {
            phase: ShiftPhase::Running,
            ..s
        };
        m.tcu_status.write(&c, &mut p, &running);
        assert_eq!(m.tcu_status.read(&c, p.data()).value, running);
    }

    #[test]
    fn values_outside_the_table_or_range_are_flagged() {
        let (c, m) = setup();
        let mut p = c.payload(m.sync_cmd.msg);
        // Raw gear 9 on the odd shaft: not in the value table.
        let _ = c.set_raw(&mut p, m.sync_cmd.target[0].handle, 9);
        let back = m.sync_cmd.read(&c, p.data());
        assert!(back.invalid);
        let mut p = c.payload(m.clutch_cmd.msg);
        // Raw 0xFFFF * 0.25 N = 16384 N > 12000 N.
        let _ = c.set_raw(&mut p, m.clutch_cmd.force[1].handle, 0xFFFF);
        let back = m.clutch_cmd.read(&c, p.data());
        assert_eq!(back.clamped, 1);
        assert_eq!(back.value[1], m.clutch_cmd.force[1].max);
    }

    #[test]
    fn a_dbc_with_another_unit_is_refused() {
        let text = dct_signals::DEFAULT_DBC.replace(
            "SG_ EngineSpeed : 16|16@1+ (0.25,0) [0|10000] \"rpm\"",
            "SG_ EngineSpeed : 16|16@1+ (0.25,0) [0|10000] \"rad/s\"",
        );
        assert_ne!(text, dct_signals::DEFAULT_DBC, "the test edits the DBC");
        let codec = Codec::from_dbc_str(&text).expect("still a valid DBC");
        let err = BusMap::new(&codec).unwrap_err();
        assert!(err.to_string().contains("EngineSpeed"), "{err}");
    }
}
