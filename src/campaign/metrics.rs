//! The metric columns of results.csv / results.jsonl, in one table: a new column (e.g. a
//! shift-quality figure) is one entry in [`METRICS`] and one row in docs/campaigns.md (a
//! test checks that every column is documented there).

use crate::summary::RunSummary;
use dct_scenario::{Outcome, Verdict};

/// What a metric is computed from.
pub struct CaseFacts<'a> {
    pub summary: &'a RunSummary,
    pub verdicts: &'a [Verdict],
}

/// One column: its name (as in results.csv), unit, meaning and how to compute it (`None`: not
/// applicable to this case, an empty cell).
pub struct Metric {
    pub name: &'static str,
    pub unit: &'static str,
    pub doc: &'static str,
    pub value: fn(&CaseFacts) -> Option<f64>,
}

fn count(f: &CaseFacts, outcome: Outcome) -> f64 {
    f.verdicts.iter().filter(|v| v.outcome == outcome).count() as f64
}

fn max_of(values: impl Iterator<Item = f64>) -> Option<f64> {
    values.fold(None, |acc, v| Some(acc.map_or(v, |a: f64| a.max(v))))
}

fn phase_kind_max(f: &CaseFacts, kind: &str) -> Option<f64> {
    max_of(
        f.summary
            .phases
            .iter()
            .filter(|p| p.kind == kind)
            .map(|p| p.rattle_index_w),
    )
}

fn impacts(f: &CaseFacts, mesh: &str) -> Option<f64> {
    f.summary.meshes.get(mesh).map(|m| m.impacts as f64)
}

/// The shifts that ended before the run did (a shift cut by the end of the run has no time).
fn completed<'a>(f: &'a CaseFacts) -> impl Iterator<Item = &'a crate::summary::ShiftRecord> {
    f.summary.shifts.iter().filter(|s| s.completed)
}

fn shift_max(f: &CaseFacts, value: fn(&crate::summary::ShiftRecord) -> f64) -> Option<f64> {
    max_of(completed(f).map(value))
}

/// The worst of a shift-quality figure over the completed shifts (where it is defined).
fn quality_max(
    f: &CaseFacts,
    value: fn(&dct_scenario::ShiftQuality) -> Option<f64>,
) -> Option<f64> {
    max_of(completed(f).filter_map(|s| value(&s.quality)))
}

/// The worst of a launch figure over the completed launches.
fn launch_max(f: &CaseFacts, value: fn(&crate::summary::LaunchRecord) -> f64) -> Option<f64> {
    max_of(f.summary.launches.iter().filter(|l| l.completed).map(value))
}

fn max_gear(f: &CaseFacts) -> Option<f64> {
    max_of(
        f.summary
            .phases
            .iter()
            .map(|p| f64::from(p.gear))
            .chain(std::iter::once(f64::from(f.summary.final_gear))),
    )
}

/// Rattle impact energy: each phase's rattle index times its duration, summed (J).
fn rattle_energy_j(f: &CaseFacts) -> Option<f64> {
    Some(f.summary.rattle_energy_j())
}

macro_rules! kind_metric {
    ($name:literal, $kind:literal) => {
        Metric {
            name: $name,
            unit: "W",
            doc: concat!("worst rattle index of the `", $kind, "` phases"),
            value: |f| phase_kind_max(f, $kind),
        }
    };
}

macro_rules! impacts_metric {
    ($name:literal, $mesh:literal) => {
        Metric {
            name: $name,
            unit: "count",
            doc: concat!("impacts of mesh ", $mesh, " over the run"),
            value: |f| impacts(f, $mesh),
        }
    };
}

/// Every metric column, in results.csv order.
pub const METRICS: &[Metric] = &[
    Metric {
        name: "max_gear",
        unit: "gear",
        doc: "highest gear reached",
        value: max_gear,
    },
    Metric {
        name: "final_gear",
        unit: "gear",
        doc: "gear at the end of the run",
        value: |f| Some(f64::from(f.summary.final_gear)),
    },
    Metric {
        name: "final_speed_km_h",
        unit: "km/h",
        doc: "vehicle speed at the end of the run",
        value: |f| Some(f.summary.final_vehicle_speed_km_h),
    },
    Metric {
        name: "rattle_energy_j",
        unit: "J",
        doc: "rattle impact energy: sum over the phases of rattle index x phase duration",
        value: rattle_energy_j,
    },
    Metric {
        name: "rattle_index_w_max",
        unit: "W",
        doc: "worst rattle index of any phase",
        value: |f| max_of(f.summary.phases.iter().map(|p| p.rattle_index_w)),
    },
    kind_metric!("rattle_index_w_max_launch", "launch"),
    kind_metric!("rattle_index_w_max_running", "running"),
    kind_metric!("rattle_index_w_max_synchronising", "synchronising"),
    kind_metric!("rattle_index_w_max_preselect", "preselect"),
    kind_metric!("rattle_index_w_max_crossing", "crossing"),
    kind_metric!("rattle_index_w_max_inertia", "inertia"),
    impacts_metric!("impacts_g1", "g1"),
    impacts_metric!("impacts_g2", "g2"),
    impacts_metric!("impacts_g3", "g3"),
    impacts_metric!("impacts_g4", "g4"),
    impacts_metric!("impacts_g5", "g5"),
    impacts_metric!("impacts_g6", "g6"),
    impacts_metric!("impacts_wo_d", "wo_d"),
    impacts_metric!("impacts_we_d", "we_d"),
    Metric {
        name: "shifts",
        unit: "count",
        doc: "shifts completed in the run (the per-shift metrics below are over these)",
        value: |f| Some(completed(f).count() as f64),
    },
    Metric {
        name: "shift_time_s_max",
        unit: "s",
        doc: "longest shift, request to end of the inertia phase",
        value: |f| shift_max(f, |s| s.duration_s),
    },
    Metric {
        name: "shift_time_s_mean",
        unit: "s",
        doc: "mean shift time",
        value: |f| {
            let n = completed(f).count();
            (n > 0).then(|| completed(f).map(|s| s.duration_s).sum::<f64>() / n as f64)
        },
    },
    Metric {
        name: "speed_oscillation_rms_rad_s_max",
        unit: "rad/s",
        doc: "worst shift's input-shaft speed oscillation (zero-phase band RMS, both shafts)",
        value: |f| shift_max(f, |s| s.speed_oscillation_rms_rad_s),
    },
    Metric {
        name: "torque_interruption_max",
        unit: "1",
        doc: "worst shift's output-torque dip, 1 - min/before (above 1: the torque reversed)",
        value: |f| shift_max(f, |s| s.torque_interruption),
    },
    Metric {
        name: "clutch_slip_energy_j_max",
        unit: "J",
        doc: "most clutch heat in one shift",
        value: |f| shift_max(f, |s| s.clutch_slip_energy_j),
    },
    Metric {
        name: "clutch_slip_energy_j_total",
        unit: "J",
        doc: "clutch heat summed over every shift, a cut one included",
        value: |f| {
            Some(
                f.summary
                    .shifts
                    .iter()
                    .map(|s| s.clutch_slip_energy_j)
                    .sum(),
            )
        },
    },
    Metric {
        name: "tie_up_nm_max",
        unit: "N m",
        doc: "largest clutch tie-up torque in a shift",
        value: |f| shift_max(f, |s| s.tie_up_nm),
    },
    Metric {
        name: "peak_jerk_m_s3_max",
        unit: "m/s^3",
        doc: "worst shift's peak vehicle jerk (low-passed acceleration, shuffle watch included)",
        value: |f| quality_max(f, |q| Some(q.peak_jerk_m_s3)),
    },
    Metric {
        name: "acceleration_dip_pct_max",
        unit: "%",
        doc: "worst shift's vehicle-acceleration dip, 100 (before - min) / before",
        value: |f| quality_max(f, |q| q.acceleration_dip_pct),
    },
    Metric {
        name: "shuffle_amplitude_m_s2_max",
        unit: "m/s^2",
        doc: "largest shuffle (band-passed acceleration) after a shift",
        value: |f| quality_max(f, |q| Some(q.shuffle_amplitude_m_s2)),
    },
    Metric {
        name: "shuffle_decay_s_max",
        unit: "s",
        doc: "slowest 1/e decay of the shuffle after a shift (empty: none found)",
        value: |f| quality_max(f, |q| q.shuffle_decay_s),
    },
    Metric {
        name: "vdv_m_s1_75_max",
        unit: "m/s^1.75",
        doc: "worst shift's vibration dose value, ISO 2631-1 Wd weighting",
        value: |f| quality_max(f, |q| Some(q.vdv_m_s1_75)),
    },
    Metric {
        name: "slip_time_s_max",
        unit: "s",
        doc: "longest oncoming-clutch slip in a shift",
        value: |f| quality_max(f, |q| Some(q.slip_time_s)),
    },
    Metric {
        name: "launch_peak_jerk_m_s3_max",
        unit: "m/s^3",
        doc: "worst launch's peak vehicle jerk (empty: no launch)",
        value: |f| launch_max(f, |l| l.quality.peak_jerk_m_s3),
    },
    Metric {
        name: "launch_clutch_slip_energy_j_max",
        unit: "J",
        doc: "most clutch heat in one launch (empty: no launch)",
        value: |f| launch_max(f, |l| l.clutch_slip_energy_j),
    },
    Metric {
        name: "driver_rms_error_km_h",
        unit: "km/h",
        doc: "speed-trace driver: RMS of trace minus vehicle speed (empty without a trace)",
        value: |f| f.summary.driver.map(|d| d.rms_error_km_h),
    },
    Metric {
        name: "driver_outside_tolerance_s",
        unit: "s",
        doc: "speed-trace driver: time off the trace by more than its tolerance",
        value: |f| f.summary.driver.map(|d| d.outside_tolerance_s),
    },
    Metric {
        name: "energy_balance_error",
        unit: "1",
        doc: "the plant's energy-ledger residual over the work put in (a sanity figure: near 0)",
        value: |f| Some(f.summary.energy.balance_error),
    },
    Metric {
        name: "verdicts_failed",
        unit: "count",
        doc: "criteria that fail the scenario (FAIL, or NOT JUDGED when required)",
        value: |f| Some(f.verdicts.iter().filter(|v| v.fails_scenario()).count() as f64),
    },
    Metric {
        name: "verdicts_not_judged",
        unit: "count",
        doc: "criteria the run gave nothing to judge (e.g. no shift)",
        value: |f| Some(count(f, Outcome::NotJudged)),
    },
    Metric {
        name: "verdicts_skipped",
        unit: "count",
        doc: "criteria that do not apply in lockstep (bus and real-time criteria, scenarios with [faults])",
        value: |f| Some(count(f, Outcome::Skipped)),
    },
];

/// The metric of that name.
pub fn metric(name: &str) -> Option<&'static Metric> {
    METRICS.iter().find(|m| m.name == name)
}

/// Every metric of a case, in column order.
pub fn values(f: &CaseFacts) -> Vec<(&'static str, Option<f64>)> {
    METRICS.iter().map(|m| (m.name, (m.value)(f))).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_column_is_documented() {
        let doc = include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/campaigns.md"));
        for m in METRICS {
            assert!(
                doc.contains(&format!("| `{}` |", m.name)),
                "docs/campaigns.md lacks a row for `{}`",
                m.name
            );
        }
        let mut names: Vec<&str> = METRICS.iter().map(|m| m.name).collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), METRICS.len(), "column names are unique");
    }
}
