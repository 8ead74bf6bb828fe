//! The machine check (`dct-bench doctor`): cheap checks of the kernel, the candidate CPU
//! and the process's permissions ([`checks`] over [`facts`]), a measured probe on the
//! executive itself ([`probe`]), and a verdict per rate: the bench *holds* a rate when its
//! longest stall stays under the stall the TCU tolerates ([`TcuLimit`]: its shortest frame
//! timeout less that message's cycle; else the TCU may time the bench out and every
//! TCU-facing result after it is the bench's artefact) and its ticks fit their period.

pub mod checks;
pub mod facts;
pub mod probe;
#[cfg(test)]
mod tests;

use serde::{Deserialize, Serialize};

pub use checks::{Check, LoopPlan, Status};
pub use facts::Facts;
pub use probe::{Probe, SpinFloor, StallCounts};

use crate::config::RtConfig;
use crate::machine::SysRoot;

/// The share of each period `cfg`'s loop spins (0 = sleeps, 1 = pure spin).
pub fn spin_share(cfg: &RtConfig) -> f64 {
    (cfg.wall_spin_margin_ns() / cfg.wall_period_ns()).clamp(0.0, 1.0)
}

/// The plan the checks judge for `cfg`.
pub fn plan_for(cfg: &RtConfig) -> LoopPlan {
    LoopPlan {
        rate_hz: cfg.rate_hz,
        priority: cfg.sched_fifo_priority,
        spin_share: spin_share(cfg),
    }
}

/// The CPU the sim thread would take with `cfg`.
pub fn candidate_cpu(cfg: &RtConfig) -> usize {
    let allowed = crate::sched::process_cpus();
    crate::sched::choose_cpu(cfg, &allowed).unwrap_or(0)
}

/// The cheap checks alone (no measurement): what `dct-bench run` does at start.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MachineCheck {
    pub cpu: usize,
    pub rate_hz: u32,
    pub checks: Vec<Check>,
}

/// A row when an earlier tuned run died (SIGKILL, crash) with the machine still tuned.
pub fn stale_tuning(root: &SysRoot) -> Option<Check> {
    let (figure, fix) = match crate::tune::read_state(root) {
        Ok(None) => return None,
        Ok(Some(r)) if r.pid == std::process::id() => return None,
        Ok(Some(r)) if root.path(&format!("proc/{}", r.pid)).exists() => (
            format!("a tuned run (pid {}) is running now", r.pid),
            "wait for it: it restores its settings when it ends".to_string(),
        ),
        Ok(Some(r)) => (
            format!(
                "a tuned run (pid {}) ended without restoring {} setting(s) ({})",
                r.pid,
                r.changes.len(),
                r.state_file
            ),
            "`dct-bench doctor --restore` (as root) puts the originals back".to_string(),
        ),
        Err(e) => (
            format!("unreadable state file: {e}"),
            "remove it".to_string(),
        ),
    };
    Some(Check {
        id: "tuning_state".into(),
        status: Status::Fail,
        figure,
        needs: "no setting left tuned by an earlier run".into(),
        fix,
    })
}

impl MachineCheck {
    pub fn run(root: &SysRoot, cfg: &RtConfig) -> Self {
        let cpu = candidate_cpu(cfg);
        let facts = Facts::gather(root, cpu);
        let mut checks = checks::all(&facts, &plan_for(cfg));
        checks.extend(stale_tuning(root));
        MachineCheck {
            cpu,
            rate_hz: cfg.rate_hz,
            checks,
        }
    }

    /// The checks that are not ok (warn or fail), worst first.
    pub fn problems(&self) -> Vec<&Check> {
        let mut v: Vec<&Check> = self
            .checks
            .iter()
            .filter(|c| c.status >= Status::Warn)
            .collect();
        v.sort_by_key(|c| std::cmp::Reverse(c.status));
        v
    }

    /// One line for the start of a run, None when every check is ok.
    pub fn warning_line(&self) -> Option<String> {
        let p = self.problems();
        if p.is_empty() {
            return None;
        }
        let ids: Vec<&str> = p.iter().map(|c| c.id.as_str()).collect();
        Some(format!(
            "warning: this machine is not fit for {} real time ({}); details in timing.json `machine_check`, fixes from `dct-bench doctor`",
            rate_label(self.rate_hz),
            ids.join(", ")
        ))
    }
}

/// "10 kHz", "1 kHz", "500 Hz".
pub fn rate_label(rate_hz: u32) -> String {
    if rate_hz >= 1000 && rate_hz.is_multiple_of(1000) {
        format!("{} kHz", rate_hz / 1000)
    } else if rate_hz >= 1000 {
        format!("{:.1} kHz", f64::from(rate_hz) / 1e3)
    } else {
        format!("{rate_hz} Hz")
    }
}

/// Whether one rate holds, and why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RateVerdict {
    pub rate_hz: u32,
    pub holds: bool,
    pub reason: String,
}

/// How late the bench's frames may be before the TCU times one out: the least tolerant
/// message's timeout less its cycle (the frame before the late one left on time, so the TCU
/// sees a gap of one cycle plus the lateness). The caller derives it from the DBC and the
/// TCU's supervision (`dct_can::PeerTimeout::tolerated_lag_us`, the bench's stall detector's
/// own limit); the doctor only compares against it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TcuLimit {
    /// The message, e.g. `BENCH_ClutchFb`.
    pub message: String,
    /// The TCU's receive timeout of it, us.
    pub timeout_us: f64,
    pub cycle_us: f64,
    /// The longest stall the TCU tolerates, us (simulated = wall at time scale 1).
    pub tolerated_lag_us: f64,
}

impl TcuLimit {
    /// "the 4 ms the TCU tolerates (BENCH_ClutchFb: 6 ms timeout less its 2 ms cycle)".
    pub fn phrase(&self) -> String {
        format!(
            "the {} ms the TCU tolerates ({}: {} ms timeout less its {} ms cycle)",
            self.tolerated_lag_us / 1e3,
            self.message,
            self.timeout_us / 1e3,
            self.cycle_us / 1e3
        )
    }
}

/// The verdict of one probe against the stall the TCU tolerates.
pub fn judge(p: &Probe, limit: Option<&TcuLimit>) -> RateVerdict {
    let period_us = 1e6 / f64::from(p.rate_hz.max(1));
    let stall_ms = p.max_lag_us / 1e3;
    let (holds, reason) = if !p.realtime {
        (
            false,
            "no real-time scheduling granted (SCHED_FIFO / SCHED_DEADLINE refused)".to_string(),
        )
    } else if let Some(l) = limit.filter(|l| p.max_lag_us >= l.tolerated_lag_us) {
        (
            false,
            format!("longest stall {stall_ms:.1} ms >= {}", l.phrase()),
        )
    } else if p.exec_p99_us >= period_us {
        (
            false,
            format!(
                "tick execution p99 {:.0} us > the {period_us:.0} us period",
                p.exec_p99_us
            ),
        )
    } else {
        let against = limit
            .map(|l| format!(" < {}", l.phrase()))
            .unwrap_or_default();
        (
            true,
            format!(
                "longest stall {stall_ms:.2} ms{against}, misses {:.1e}",
                p.miss_rate
            ),
        )
    };
    RateVerdict {
        rate_hz: p.rate_hz,
        holds,
        reason,
    }
}

/// The verdict line: "holds 10 kHz: no; longest stall 7.8 ms >= the 4 ms the TCU tolerates
/// (...); holds 1 kHz: yes (...)".
pub fn verdict_line(v: &[RateVerdict]) -> String {
    v.iter()
        .map(|r| {
            if r.holds {
                format!("holds {}: yes ({})", rate_label(r.rate_hz), r.reason)
            } else {
                format!("holds {}: no; {}", rate_label(r.rate_hz), r.reason)
            }
        })
        .collect::<Vec<_>>()
        .join("; ")
}

/// Everything `dct-bench doctor --json` prints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DoctorReport {
    pub rate_hz: u32,
    pub cpu: usize,
    /// The longest stall the TCU tolerates and the message it comes from; None: the TCU
    /// supervises none of the bench's frames.
    pub tcu_limit: Option<TcuLimit>,
    /// /proc/loadavg at the start: a busy machine measures worse.
    pub load_average: String,
    pub checks: Vec<Check>,
    pub facts: Facts,
    pub spin_floor: Option<SpinFloor>,
    pub probes: Vec<Probe>,
    pub verdicts: Vec<RateVerdict>,
    /// What `--apply` changed for the probes and whether it was put back.
    pub tuning: Option<crate::tune::TuningRecord>,
    pub verdict_line: String,
    /// The requested rate holds (the exit code: 0 yes, 1 no).
    pub holds: bool,
}

fn cell(s: &str, w: usize) -> String {
    if s.chars().count() <= w {
        format!("{s:<w$}")
    } else {
        s.to_string()
    }
}

/// A probe's row, and the longest stall's cause under it.
fn probe_rows(p: &Probe) -> String {
    let mut s = String::new();
    s.push_str(&format!(
        "{} {} {:.1} s on the executive ({:?}, spin margin {:.0} us, cpu {}): misses {} ({:.2e}), wake p99 {:.1} / p99.9 {:.1} / max {:.0} us, exec p99 {:.1} us, stalls {} (>= 1 ms {}, >= the TCU's limit {}), longest {:.2} ms\n",
        cell("meas", 5),
        cell(&format!("probe {}", rate_label(p.rate_hz)), 12),
        p.duration_s,
        p.scheduler,
        p.spin_margin_us,
        p.cpu.map_or("-".into(), |c| c.to_string()),
        p.deadline_misses,
        p.miss_rate,
        p.wake_p99_us,
        p.wake_p999_us,
        p.wake_max_us,
        p.exec_p99_us,
        p.stalls.ge_period,
        p.stalls.ge_1ms,
        p.stalls.ge_tcu_limit,
        p.max_lag_us / 1e3
    ));
    if let Some(l) = &p.longest_stall {
        s.push_str(&format!(
            "{:18}longest stall {:.2} ms at {:.2} s: {} ({})\n",
            "",
            l.lag_us / 1e3,
            l.at_s,
            l.cause,
            l.detail
        ));
    }
    s
}

/// What `--apply` / `--tune` changed and whether it was put back.
fn tuning_rows(t: &crate::tune::TuningRecord) -> String {
    let mut s = String::new();
    for c in &t.changes {
        s.push_str(&format!(
            "{} {} {}: {} -> {} ({})\n",
            cell("tune", 5),
            cell("applied", 12),
            c.what,
            c.from,
            c.to,
            match (c.applied, c.restored) {
                (false, _) => c.error.clone().unwrap_or_else(|| "not changed".into()),
                (true, Some(true)) => "restored".into(),
                (true, _) => format!("NOT restored: {}", c.error.clone().unwrap_or_default()),
            }
        ));
    }
    for n in &t.not_available {
        s.push_str(&format!("{} {} {n}\n", cell("tune", 5), cell("n/a", 12)));
    }
    s
}

impl DoctorReport {
    /// The console table: one row per check (the figure, what the bench needs, the fix),
    /// the measured rows, then the verdict line.
    pub fn to_text(&self) -> String {
        let mut s = format!(
            "dct-bench doctor: cpu {} at {} (load average {})\n",
            self.cpu,
            rate_label(self.rate_hz),
            self.load_average
        );
        for c in &self.checks {
            s.push_str(&format!(
                "{} {} {}\n{:18}needs: {}\n",
                cell(c.status.label(), 5),
                cell(&c.id, 12),
                c.figure,
                "",
                c.needs
            ));
            if !c.fix.is_empty() {
                s.push_str(&format!("{:18}fix:   {}\n", "", c.fix));
            }
        }
        if let Some(f) = &self.spin_floor {
            s.push_str(&format!(
                "{} {} {:.1} s spinning on the clock: {} gaps >= {:.0} us ({} >= 1 ms, {} >= 10 ms), {:.2e} of the periods lost, longest {:.2} ms\n",
                cell("meas", 5),
                cell("spin_floor", 12),
                f.duration_s,
                f.gaps_ge_interval,
                f.interval_us,
                f.gaps_ge_1ms,
                f.gaps_ge_10ms,
                f.miss_rate,
                f.max_gap_us / 1e3
            ));
        }
        for p in &self.probes {
            s.push_str(&probe_rows(p));
        }
        if let Some(t) = &self.tuning {
            s.push_str(&tuning_rows(t));
        }
        s.push_str(&self.verdict_line);
        s.push('\n');
        s
    }
}
