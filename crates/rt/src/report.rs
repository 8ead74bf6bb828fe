//! The timing report of a run: `timing.json` (everything, serde) and `timing.txt` (the
//! fields cyclictest users and their scripts know). `timing.png` is drawn from the same
//! struct by `dct_report::timing_plot`.

use std::fmt::Write as _;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::attribution::StallReport;
use crate::config::RtConfig;
use crate::doctor::MachineCheck;
use crate::error::RtError;
use crate::machine::MachineInfo;
use crate::recurring::RecurringStalls;
use crate::sched::RtGrants;
use crate::stats::{CatchUp, CyclicHistogram, HistBin, LatencyPoint, Summary};
use crate::thread_cpu::ThreadCpuReport;
use crate::tick_loop::{LoopSummary, StopReason};
use crate::tune::TuningRecord;
use crate::watchdog::PolicyActions;

pub const TIMING_JSON: &str = "timing.json";
pub const TIMING_TXT: &str = "timing.txt";
pub const TIMING_PNG: &str = "timing.png";

/// Everything measured about a run's timing. All latencies are wall time, us.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TimingReport {
    pub rate_hz: u32,
    /// Simulated period, us.
    pub period_us: f64,
    pub time_scale: f64,
    /// Wall period (the deadline), us.
    pub wall_period_us: f64,
    /// Wall spin margin, us (= wall_period_us for pure spinning, 0 for sleep only).
    pub spin_margin_us: f64,
    pub unpaced: bool,
    pub ticks: u64,
    pub wall_duration_s: f64,
    pub stop_reason: StopReason,
    /// Release to start of the tick (cyclictest's latency).
    pub wake_latency_us: Summary,
    /// Start to end of the task's tick.
    pub exec_us: Summary,
    /// Release to end of the tick: over `wall_period_us` is a deadline miss.
    pub turnaround_us: Summary,
    pub deadline_misses: u64,
    /// deadline_misses / ticks.
    pub miss_rate: f64,
    pub max_consecutive_misses: u64,
    /// Furthest the loop fell behind its schedule (largest start lateness), us.
    pub max_lag_us: f64,
    /// The same in whole wall periods.
    pub max_lag_ticks: u64,
    pub catch_up: CatchUp,
    /// The first 1000 missed tick numbers.
    pub miss_ticks: Vec<u64>,
    /// Dropped frames / records reported by the task.
    pub queue_overflows: u64,
    pub policy_actions: PolicyActions,
    pub machine: MachineInfo,
    pub grants: RtGrants,
    /// What about the set-up makes these figures worse than the machine allows (e.g. RT
    /// throttling under a spinning loop); also printed as warnings when the run starts.
    #[serde(default)]
    pub warnings: Vec<String>,
    /// Thread id of the sim thread (cyclictest's PID column).
    pub sim_thread_tid: i64,
    /// The longest stall and what the machine showed about it (steal, IRQs, run-queue wait).
    #[serde(default)]
    pub stalls: StallReport,
    /// Stalls of about one length that began at one phase of a 100 ms grid, when the run had
    /// them: a periodic stop from outside the guest ([`crate::recurring`]).
    #[serde(default)]
    pub recurring_stalls: Option<RecurringStalls>,
    /// Each thread's share of a CPU over the loop: the bench's helper threads beside the sim
    /// thread (what is left on the machine for a TCU).
    #[serde(default)]
    pub thread_cpu: ThreadCpuReport,
    /// The cheap machine checks made at the start of the run (`dct-bench run`).
    #[serde(default)]
    pub machine_check: Option<MachineCheck>,
    /// What `--tune` changed, from what to what, and whether it was restored.
    #[serde(default)]
    pub tuning: Option<TuningRecord>,
    pub wake_latency_histogram: Vec<HistBin>,
    pub exec_histogram: Vec<HistBin>,
    pub latency_over_run: Vec<LatencyPoint>,
    pub cyclictest_histogram: CyclicHistogram,
}

/// Inputs besides the loop's own summary.
#[derive(Debug, Clone)]
pub struct ReportContext {
    pub policy_actions: PolicyActions,
    pub grants: RtGrants,
    pub machine: MachineInfo,
    pub queue_overflows: u64,
    pub sim_thread_tid: i64,
    pub stalls: StallReport,
    pub thread_cpu: ThreadCpuReport,
}

/// The report's `warnings`: set-up facts that cost deadlines.
pub fn setup_warnings(cfg: &RtConfig, machine: &MachineInfo, grants: &RtGrants) -> Vec<String> {
    let mut w = Vec::new();
    if grants.sched_fifo.granted && !cfg.unpaced {
        let share = crate::doctor::spin_share(cfg);
        w.extend(crate::machine::rt_throttling_warning(
            machine.sched_rt_runtime_us,
            machine.sched_rt_period_us,
            share,
        ));
    }
    w
}

impl TimingReport {
    pub fn build(cfg: &RtConfig, lp: &LoopSummary, ctx: ReportContext) -> Self {
        let r = &lp.recorder;
        let wall_period_us = cfg.wall_period_ns() / 1e3;
        let max_lag_us = r.max_lag_ns() as f64 / 1e3;
        let mut policy_actions = ctx.policy_actions;
        policy_actions.safe_state_tick = lp.safe_state_tick;
        TimingReport {
            rate_hz: cfg.rate_hz,
            period_us: cfg.period_s() * 1e6,
            time_scale: cfg.time_scale,
            wall_period_us,
            spin_margin_us: cfg.wall_spin_margin_ns() / 1e3,
            unpaced: cfg.unpaced,
            ticks: lp.ticks,
            wall_duration_s: lp.wall_duration_s,
            stop_reason: lp.stop_reason,
            wake_latency_us: r.wake_latency(),
            exec_us: r.exec(),
            turnaround_us: r.turnaround(),
            deadline_misses: r.deadline_misses(),
            miss_rate: if lp.ticks == 0 {
                0.0
            } else {
                r.deadline_misses() as f64 / lp.ticks as f64
            },
            max_consecutive_misses: r.max_miss_run(),
            max_lag_us,
            max_lag_ticks: (max_lag_us / wall_period_us).floor() as u64,
            catch_up: r.catch_up(),
            miss_ticks: r.miss_ticks().to_vec(),
            queue_overflows: ctx.queue_overflows,
            policy_actions,
            warnings: setup_warnings(cfg, &ctx.machine, &ctx.grants),
            machine: ctx.machine,
            grants: ctx.grants,
            sim_thread_tid: ctx.sim_thread_tid,
            stalls: ctx.stalls,
            recurring_stalls: crate::recurring::find(r.miss_ticks(), wall_period_us),
            thread_cpu: ctx.thread_cpu,
            machine_check: None,
            tuning: None,
            wake_latency_histogram: r.wake_latency_bins(),
            exec_histogram: r.exec_bins(),
            latency_over_run: r.series(cfg.period_s()),
            cyclictest_histogram: r.cyclic_histogram(),
        }
    }

    /// The SCHED_FIFO priority actually in force (0 when not granted), cyclictest's P.
    pub fn priority(&self) -> u8 {
        if !self.grants.sched_fifo.granted {
            return 0;
        }
        self.grants
            .sched_fifo
            .detail
            .trim_start_matches("priority ")
            .parse()
            .unwrap_or(0)
    }

    pub fn to_json(&self) -> Result<String, RtError> {
        Ok(serde_json::to_string_pretty(self)?)
    }

    /// `timing.txt`: cyclictest's summary line and `-h` histogram, field for field
    /// (`T:`/`P:`/`I:`/`C:`/`Min:`/`Act:`/`Avg:`/`Max:`, `%06d %06lu` rows, `# Total`,
    /// `# Min/Avg/Max Latencies`, `# Histogram Overflows`, overflow cycle numbers).
    pub fn to_cyclictest_text(&self) -> String {
        let h = &self.cyclictest_histogram;
        let mut s = String::new();
        let interval_us = self.wall_period_us.round() as u64;
        let _ = writeln!(
            s,
            "T:{:2} ({:5}) P:{:2} I:{} C:{:7} Min:{:7} Act:{:5} Avg:{:5} Max:{:8}",
            0,
            self.sim_thread_tid,
            self.priority(),
            interval_us,
            self.ticks,
            h.min_us,
            h.act_us,
            h.avg_us,
            h.max_us
        );
        s.push_str("# Histogram\n");
        for (i, c) in h.counts.iter().enumerate() {
            let _ = writeln!(s, "{i:06} {c:06}");
        }
        let total: u64 = h.counts.iter().sum();
        let _ = writeln!(s, "# Total: {total:09}");
        let _ = writeln!(s, "# Min Latencies: {:05}", h.min_us);
        let _ = writeln!(s, "# Avg Latencies: {:05}", h.avg_us);
        let _ = writeln!(s, "# Max Latencies: {:05}", h.max_us);
        let _ = writeln!(s, "# Histogram Overflows: {:05}", h.overflows);
        s.push_str("# Histogram Overflow at cycle number:\n");
        s.push_str("# Thread 0:");
        for t in &h.overflow_ticks {
            let _ = write!(s, " {t:05}");
        }
        let listed = h.overflow_ticks.len() as u64;
        if listed < h.overflows {
            let _ = write!(s, " # {:05} others", h.overflows - listed);
        }
        s.push_str("\n\n");
        s
    }

    pub fn write_json(&self, path: &Path) -> Result<(), RtError> {
        write(path, self.to_json()?.as_bytes())
    }

    pub fn write_cyclictest_txt(&self, path: &Path) -> Result<(), RtError> {
        write(path, self.to_cyclictest_text().as_bytes())
    }

    /// Write `timing.json` and `timing.txt` into `run_dir` (which must exist).
    pub fn write_to_run_dir(&self, run_dir: &Path) -> Result<(), RtError> {
        self.write_json(&run_dir.join(TIMING_JSON))?;
        self.write_cyclictest_txt(&run_dir.join(TIMING_TXT))
    }

    /// Read a `timing.json` back (for plots and comparisons).
    pub fn read_json(path: &Path) -> Result<Self, RtError> {
        let text = std::fs::read_to_string(path).map_err(|source| RtError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Ok(serde_json::from_str(&text)?)
    }
}

fn write(path: &Path, bytes: &[u8]) -> Result<(), RtError> {
    std::fs::write(path, bytes).map_err(|source| RtError::Io {
        path: path.to_path_buf(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clock::ManualClock;
    use crate::shared::RtShared;
    use crate::tick_loop::{TickContext, TickLoop, TickOutcome, TickTask};

    struct Cost(ManualClock);
    impl TickTask for Cost {
        fn tick(&mut self, ctx: &TickContext) -> TickOutcome {
            // 5 us of work; tick 3 takes 150 us (one miss; tick 4 starts 50 us late).
            self.0
                .advance_ns(if ctx.tick == 3 { 150_000 } else { 5_000 });
            TickOutcome::Continue
        }
        fn enter_safe_state(&mut self) {}
        fn queue_overflows(&self) -> u64 {
            2
        }
    }

    fn report(buckets: u32) -> TimingReport {
        let clock = ManualClock::new(0);
        let cfg = RtConfig {
            max_ticks: Some(10),
            histogram_buckets_us: buckets,
            ..RtConfig::default()
        };
        let mut lp = TickLoop::new(&cfg, clock.clone(), RtShared::new()).unwrap();
        let mut task = Cost(clock);
        lp.run(&mut task);
        let summary = lp.finish();
        let mut grants = RtGrants::none();
        grants.sched_fifo.granted = true;
        grants.sched_fifo.detail = "priority 80".into();
        TimingReport::build(&cfg, &summary, context(grants, task.queue_overflows()))
    }

    /// A report's inputs besides the loop: nothing sampled, this machine's facts.
    fn context(grants: RtGrants, queue_overflows: u64) -> ReportContext {
        ReportContext {
            policy_actions: PolicyActions::default(),
            grants,
            machine: MachineInfo::detect(),
            queue_overflows,
            sim_thread_tid: 4242,
            stalls: StallReport::default(),
            thread_cpu: Default::default(),
        }
    }

    /// Stalls of 2.8 ms at tick 284 of every 1 000 (100 ms), as a host's CPU cap makes them.
    struct CappedHost(ManualClock);
    impl TickTask for CappedHost {
        fn tick(&mut self, ctx: &TickContext) -> TickOutcome {
            let stalled = ctx.tick % 1_000 == 284;
            self.0.advance_ns(if stalled { 2_800_000 } else { 5_000 });
            TickOutcome::Continue
        }
        fn enter_safe_state(&mut self) {}
    }

    #[test]
    fn stalls_on_a_100_ms_grid_are_reported_as_recurring() {
        let clock = ManualClock::new(0);
        let cfg = RtConfig {
            max_ticks: Some(6_000),
            ..RtConfig::default()
        };
        let mut lp = TickLoop::new(&cfg, clock.clone(), RtShared::new()).unwrap();
        lp.run(&mut CappedHost(clock));
        let r = TimingReport::build(&cfg, &lp.finish(), context(RtGrants::none(), 0));
        let rec = r.recurring_stalls.as_ref().expect("a recurring pattern");
        assert_eq!(rec.on_grid, 6, "{rec:?}");
        assert_eq!(rec.start_ticks[0], 284);
        assert!((rec.length_ms - 2.8).abs() < 0.15, "{rec:?}");
        assert!(rec.drift_ppm.abs() < 1e-9, "the guest's own clock: {rec:?}");
        let v: serde_json::Value = serde_json::from_str(&r.to_json().unwrap()).unwrap();
        assert_eq!(v["recurring_stalls"]["on_grid"], 6);
        // The report without such stalls has none.
        assert_eq!(report(100).recurring_stalls, None);
    }

    #[test]
    fn the_report_carries_the_required_fields() {
        let r = report(100);
        assert_eq!(r.rate_hz, 10_000);
        assert_eq!(r.ticks, 10);
        assert_eq!(r.deadline_misses, 1);
        assert_eq!(r.miss_ticks, vec![3]);
        assert!((r.miss_rate - 0.1).abs() < 1e-12);
        assert_eq!(r.max_consecutive_misses, 1);
        assert!((r.max_lag_us - 50.0).abs() < 1e-9);
        assert_eq!(r.max_lag_ticks, 0);
        assert_eq!(r.queue_overflows, 2);
        assert_eq!(r.priority(), 80);
        let v: serde_json::Value = serde_json::from_str(&r.to_json().unwrap()).unwrap();
        for key in [
            "rate_hz",
            "ticks",
            "wake_latency_us",
            "exec_us",
            "turnaround_us",
            "deadline_misses",
            "max_consecutive_misses",
            "max_lag_us",
            "miss_ticks",
            "queue_overflows",
            "policy_actions",
            "machine",
            "grants",
        ] {
            assert!(v.get(key).is_some(), "timing.json lacks {key}");
        }
        for key in ["min", "mean", "p50", "p99", "p999", "max"] {
            assert!(v["wake_latency_us"].get(key).is_some(), "lacks {key}");
        }
        for key in ["kernel", "preemption", "cpu_model"] {
            assert!(v["machine"].get(key).is_some(), "lacks machine.{key}");
        }
        assert_eq!(v["grants"]["sched_fifo"]["granted"], true);
    }

    #[test]
    fn json_round_trips_through_a_file() {
        let r = report(50);
        let dir = tempfile::tempdir().unwrap();
        r.write_to_run_dir(dir.path()).unwrap();
        let back = TimingReport::read_json(&dir.path().join(TIMING_JSON)).unwrap();
        assert_eq!(back, r);
        assert!(dir.path().join(TIMING_TXT).exists());
        let missing = TimingReport::read_json(&dir.path().join("nope.json"));
        assert!(matches!(missing, Err(RtError::Io { .. })));
    }

    #[test]
    fn the_text_is_in_cyclictest_format() {
        let r = report(50);
        let t = r.to_cyclictest_text();
        let lines: Vec<&str> = t.lines().collect();
        // Wake latencies: 0 us for 9 ticks, 50 us for tick 4 (overflows 50 buckets).
        assert_eq!(
            lines[0],
            "T: 0 ( 4242) P:80 I:100 C:     10 Min:      0 Act:    0 Avg:    5 Max:      50"
        );
        assert_eq!(lines[1], "# Histogram");
        assert_eq!(lines[2], "000000 000009");
        assert_eq!(lines[3], "000001 000000");
        assert_eq!(lines.len(), 2 + 50 + 8);
        assert_eq!(lines[52], "# Total: 000000009");
        assert_eq!(lines[53], "# Min Latencies: 00000");
        assert_eq!(lines[54], "# Avg Latencies: 00005");
        assert_eq!(lines[55], "# Max Latencies: 00050");
        assert_eq!(lines[56], "# Histogram Overflows: 00001");
        assert_eq!(lines[57], "# Histogram Overflow at cycle number:");
        assert_eq!(lines[58], "# Thread 0: 00004");
        // With a large enough histogram the 50 us tick lands in its bucket.
        let t = report(100).to_cyclictest_text();
        assert!(t.contains("\n000050 000001\n"));
        assert!(t.contains("# Histogram Overflows: 00000\n"));
    }
}
