//! The executive's configuration, as it appears in a scenario file (serde, unknown keys
//! rejected). All durations are in *simulated* time; the loop multiplies them by
//! `time_scale` to get wall time, so a scenario means the same on a slow VM.

use serde::{Deserialize, Serialize};

use crate::error::RtError;
use crate::idle_poll::IdlePoll;

/// The tick loop: rate, waiting, scheduling.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RtConfig {
    /// Tick rate, Hz (the plant steps once per tick). Default 10 000.
    pub rate_hz: u32,
    /// Wall period = simulated period * time_scale (e.g. 37 in a slow qemu VM). Default 1.
    pub time_scale: f64,
    /// Sleep until this long before each release, then spin, us (simulated), 0..=period.
    /// The period itself = pure spinning: the lowest wake latency when the core is
    /// really dedicated (isolcpus), but where other tasks may run on that core the
    /// kernel's RT throttling / fair server then takes it away for ~50 ms a second.
    /// 0 = sleep only (cyclictest's way). `None` (default) = half the period, which
    /// measured best on the shared 2-core VM (see scripts/bench-timing), in wall time and
    /// not stretched by `time_scale` (at most half the wall period): the spin absorbs the
    /// machine's wake-up latency, which is wall time whatever the scale, so at scale 50 it
    /// spins 50 us of each 5 ms instead of half of every period.
    pub spin_margin_us: Option<f64>,
    /// SCHED_FIFO priority 1..=99 for the sim thread; 0 = do not ask. Default 80.
    pub sched_fifo_priority: u8,
    /// The sim thread's scheduling class: `fifo` (at `sched_fifo_priority`) or `deadline`
    /// (SCHED_DEADLINE, period = deadline = the wall period, runtime
    /// `deadline_runtime_share` of it; ahead of every FIFO thread). Unset (default): what
    /// measured best (docs/timing.md): `deadline` when RT throttling is off
    /// (`sched_rt_runtime_us = -1`, as `run --tune` sets it: the deadline thread can then be
    /// pinned) and the spin fits its runtime, else `fifo`.
    pub scheduler: Option<Scheduler>,
    /// SCHED_DEADLINE runtime as a share of the period, (0, 1). Default 0.9: it must cover
    /// the spin and the tick.
    pub deadline_runtime_share: f64,
    /// Lock all memory (mlockall) so no tick takes a page fault. Default true.
    pub mlockall: bool,
    /// How idle CPUs wait during the run, so the sleep before each release does not end in a
    /// vCPU the host has to wake (docs/timing.md). `true` / `"all"` (default): every idle CPU
    /// polls (a 0 us PM QoS request on `/dev/cpu_dma_latency`, root, as cyclictest holds it).
    /// `"sim_cpu"`: with `--tune`, only the sim CPU polls and the others poll
    /// `halt_poll_us` before they halt; without it, as `"all"`. `false` / `"off"`: no request.
    pub idle_poll: IdlePoll,
    /// With `idle_poll = "sim_cpu"` and `--tune`: how long the other CPUs poll before they
    /// halt, us (haltpoll's `guest_halt_poll_ns`, adaptive up to this), 0..=10000. Default 200.
    pub halt_poll_us: u32,
    /// Pin the sim thread to one CPU. Default true.
    pub pin_cpu: bool,
    /// The CPU to pin to; `None` = the highest-numbered CPU the process may use.
    pub cpu: Option<usize>,
    /// Stop after this many ticks; `None` = run until stopped.
    pub max_ticks: Option<u64>,
    /// Run as fast as possible, no waiting (replay, lockstep). Timing is still recorded.
    pub unpaced: bool,
    /// One-us buckets of the cyclictest-style histogram (`cyclictest -h`). Default 1000.
    pub histogram_buckets_us: u32,
    /// Virtual time only: how long each side polls the bus for the other's frame before it
    /// blocks, wall us (0..=100000; 0 = block at once). Default 1000. A vCPU that goes idle
    /// and is woken again costs tens of us on a VM, twice per step; polling, with the CPU
    /// yielded between polls, keeps both sides awake through a step; after a longer wait the
    /// next receive blocks at once (docs/bus.md, "Speed").
    pub virtual_poll_us: u32,
    /// The watchdog's conditions and policies.
    pub watchdog: WatchdogConfig,
}

impl Default for RtConfig {
    fn default() -> Self {
        RtConfig {
            rate_hz: 10_000,
            time_scale: 1.0,
            spin_margin_us: None,
            sched_fifo_priority: 80,
            scheduler: None,
            deadline_runtime_share: 0.9,
            mlockall: true,
            idle_poll: IdlePoll::All,
            halt_poll_us: 200,
            pin_cpu: true,
            cpu: None,
            max_ticks: None,
            unpaced: false,
            histogram_buckets_us: 1000,
            virtual_poll_us: 1000,
            watchdog: WatchdogConfig::default(),
        }
    }
}

impl RtConfig {
    /// Simulated tick period, ns (integer ns; 1e9 / rate rounded to nearest).
    pub fn period_ns(&self) -> u64 {
        (1e9 / f64::from(self.rate_hz.max(1))).round() as u64
    }

    /// Simulated tick period, s (exact quotient, what the plant's step uses).
    pub fn period_s(&self) -> f64 {
        1.0 / f64::from(self.rate_hz.max(1))
    }

    /// Wall-clock period, ns (may be fractional: release k is at round(k * this)).
    pub fn wall_period_ns(&self) -> f64 {
        1e9 / f64::from(self.rate_hz.max(1)) * self.time_scale
    }

    /// Wall-clock spin margin, ns.
    pub fn wall_spin_margin_ns(&self) -> f64 {
        match self.spin_margin_us {
            None => (self.period_ns() as f64 / 2.0).min(self.wall_period_ns() / 2.0),
            Some(us) => us * 1e3 * self.time_scale,
        }
    }

    /// The class the sim thread gets when `sched_rt_runtime_us` is `rt_runtime_us`.
    pub fn resolved_scheduler(&self, rt_runtime_us: Option<i64>) -> Scheduler {
        match self.scheduler {
            Some(s) => s,
            None if rt_runtime_us == Some(-1)
                && self.wall_spin_margin_ns()
                    < self.wall_period_ns() * self.deadline_runtime_share
                && self.sched_fifo_priority > 0 =>
            {
                Scheduler::Deadline
            }
            None => Scheduler::Fifo,
        }
    }

    /// Rejects settings the loop cannot honour, naming the key.
    pub fn validate(&self) -> Result<(), RtError> {
        let bad = |key: &str, why: String| Err(RtError::InvalidConfig(format!("{key}: {why}")));
        if self.rate_hz == 0 || self.rate_hz > 1_000_000 {
            return bad(
                "rate_hz",
                format!("{} is outside 1..=1000000", self.rate_hz),
            );
        }
        if !(self.time_scale.is_finite() && self.time_scale > 0.0 && self.time_scale <= 1e6) {
            return bad(
                "time_scale",
                format!("{} must be > 0 and <= 1e6", self.time_scale),
            );
        }
        if let Some(m) = self.spin_margin_us {
            let period_us = self.period_s() * 1e6;
            if !(m.is_finite() && (0.0..=period_us).contains(&m)) {
                return bad(
                    "spin_margin_us",
                    format!("{m} must be within 0..={period_us} (the period)"),
                );
            }
        }
        if self.sched_fifo_priority > 99 {
            return bad(
                "sched_fifo_priority",
                format!("{} is outside 0..=99", self.sched_fifo_priority),
            );
        }
        let share = self.deadline_runtime_share;
        if !(share.is_finite() && share > 0.0 && share < 1.0) {
            return bad(
                "deadline_runtime_share",
                format!("{share} must be within (0, 1)"),
            );
        }
        if self.scheduler == Some(Scheduler::Deadline)
            && self.wall_spin_margin_ns() >= self.wall_period_ns() * share
        {
            return bad(
                "spin_margin_us",
                format!(
                    "a SCHED_DEADLINE loop cannot spin {:.1} us of a {:.1} us runtime: lower the margin or raise deadline_runtime_share",
                    self.wall_spin_margin_ns() / 1e3,
                    self.wall_period_ns() * share / 1e3
                ),
            );
        }
        if self.histogram_buckets_us == 0 || self.histogram_buckets_us > 1_000_000 {
            return bad(
                "histogram_buckets_us",
                format!("{} is outside 1..=1000000", self.histogram_buckets_us),
            );
        }
        if self.halt_poll_us > 10_000 {
            return bad(
                "halt_poll_us",
                format!("{} is outside 0..=10000", self.halt_poll_us),
            );
        }
        if self.virtual_poll_us > 100_000 {
            return bad(
                "virtual_poll_us",
                format!("{} is outside 0..=100000", self.virtual_poll_us),
            );
        }
        self.watchdog.validate()
    }

    /// [`Self::virtual_poll_us`] as a duration.
    pub fn virtual_poll(&self) -> std::time::Duration {
        std::time::Duration::from_micros(u64::from(self.virtual_poll_us))
    }
}

/// The sim thread's scheduling class.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Scheduler {
    #[default]
    Fifo,
    Deadline,
}

/// What the watchdog does when a condition fires.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Policy {
    /// Count it in the report, nothing else.
    Count,
    /// Count it and log a warning.
    Warn,
    /// Warn and put the plant in its safe state (the task's `enter_safe_state`).
    SafeState,
    /// Stop the loop; the run ends with its reports written.
    Abort,
}

/// Deadline misses: fires on every watchdog poll that sees new misses, once the run's
/// total has reached `threshold`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MissCondition {
    pub policy: Policy,
    #[serde(default = "one")]
    pub threshold: u64,
}

/// Consecutive misses: fires once for every run of at least `threshold` misses in a row.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConsecutiveCondition {
    pub policy: Policy,
    #[serde(default = "ten")]
    pub threshold: u64,
}

/// Heartbeat stall: fires once when the loop has not completed a tick for `stall_ms`
/// (simulated ms, scaled by time_scale); re-armed when ticks resume.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StallCondition {
    pub policy: Policy,
    #[serde(default = "hundred")]
    pub stall_ms: f64,
}

/// Silent TCU: fires when the bus layer raises the flag; re-armed when it drops.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FlagCondition {
    pub policy: Policy,
}

fn one() -> u64 {
    1
}
fn ten() -> u64 {
    10
}
fn hundred() -> f64 {
    100.0
}

/// The watchdog thread: how often it looks and what each condition does.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WatchdogConfig {
    /// Poll interval, ms of simulated time (× time_scale of wall time). Default 1.
    pub poll_interval_ms: f64,
    pub deadline_miss: MissCondition,
    pub consecutive_misses: ConsecutiveCondition,
    pub heartbeat_stall: StallCondition,
    pub silent_tcu: FlagCondition,
}

impl Default for WatchdogConfig {
    fn default() -> Self {
        WatchdogConfig {
            poll_interval_ms: 1.0,
            deadline_miss: MissCondition {
                policy: Policy::Count,
                threshold: 1,
            },
            consecutive_misses: ConsecutiveCondition {
                policy: Policy::Warn,
                threshold: 10,
            },
            heartbeat_stall: StallCondition {
                policy: Policy::SafeState,
                // Above the ~50 ms an RT-throttled core can vanish for on a shared machine.
                stall_ms: 100.0,
            },
            silent_tcu: FlagCondition {
                policy: Policy::Warn,
            },
        }
    }
}

impl WatchdogConfig {
    pub fn validate(&self) -> Result<(), RtError> {
        let bad =
            |key: &str, why: String| Err(RtError::InvalidConfig(format!("watchdog.{key}: {why}")));
        if !(self.poll_interval_ms.is_finite()
            && self.poll_interval_ms > 0.0
            && self.poll_interval_ms <= 10_000.0)
        {
            return bad(
                "poll_interval_ms",
                format!("{} must be > 0 and <= 10000", self.poll_interval_ms),
            );
        }
        if self.deadline_miss.threshold == 0 {
            return bad("deadline_miss.threshold", "must be >= 1".into());
        }
        if self.consecutive_misses.threshold == 0 {
            return bad("consecutive_misses.threshold", "must be >= 1".into());
        }
        let s = self.heartbeat_stall.stall_ms;
        if !(s.is_finite() && s > 0.0) {
            return bad("heartbeat_stall.stall_ms", format!("{s} must be > 0"));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_10_khz() {
        let c = RtConfig::default();
        c.validate().unwrap();
        assert_eq!(c.period_ns(), 100_000);
        assert_eq!(c.wall_spin_margin_ns(), c.wall_period_ns() / 2.0);
    }

    #[test]
    fn the_default_spin_margin_is_wall_time_and_an_explicit_one_is_scaled() {
        let at = |time_scale: f64, spin_margin_us: Option<f64>| RtConfig {
            time_scale,
            spin_margin_us,
            ..RtConfig::default()
        };
        // Half the 100 us period in wall time at any scale above 1 ...
        assert_eq!(at(50.0, None).wall_spin_margin_ns(), 50e3);
        assert_eq!(at(1.0, None).wall_spin_margin_ns(), 50e3);
        // ... never more than half the wall period below it ...
        assert_eq!(at(0.5, None).wall_spin_margin_ns(), 25e3);
        // ... while a configured margin is simulated time.
        assert_eq!(at(50.0, Some(30.0)).wall_spin_margin_ns(), 30e3 * 50.0);
        at(50.0, None).validate().unwrap();
    }

    #[test]
    fn an_unset_scheduler_is_deadline_only_with_throttling_off_and_room_for_the_spin() {
        let c = RtConfig::default();
        assert_eq!(c.resolved_scheduler(Some(950_000)), Scheduler::Fifo);
        assert_eq!(c.resolved_scheduler(None), Scheduler::Fifo);
        assert_eq!(c.resolved_scheduler(Some(-1)), Scheduler::Deadline);
        let spin = RtConfig {
            spin_margin_us: Some(100.0),
            ..RtConfig::default()
        };
        assert_eq!(
            spin.resolved_scheduler(Some(-1)),
            Scheduler::Fifo,
            "pure spin"
        );
        let no_rt = RtConfig {
            sched_fifo_priority: 0,
            ..RtConfig::default()
        };
        assert_eq!(no_rt.resolved_scheduler(Some(-1)), Scheduler::Fifo);
        let fifo = RtConfig {
            scheduler: Some(Scheduler::Fifo),
            ..RtConfig::default()
        };
        assert_eq!(
            fifo.resolved_scheduler(Some(-1)),
            Scheduler::Fifo,
            "as configured"
        );
        let dl: RtConfig = toml::from_str("scheduler = \"deadline\"").unwrap();
        assert_eq!(dl.resolved_scheduler(Some(950_000)), Scheduler::Deadline);
        let bad = RtConfig {
            scheduler: Some(Scheduler::Deadline),
            spin_margin_us: Some(95.0),
            ..RtConfig::default()
        };
        assert!(bad
            .validate()
            .unwrap_err()
            .to_string()
            .contains("SCHED_DEADLINE"));
    }

    #[test]
    fn toml_round_trip_and_partial_tables() {
        let c: RtConfig = toml::from_str(
            r#"
            rate_hz = 1000
            time_scale = 37.0
            spin_margin_us = 50.0
            [watchdog.heartbeat_stall]
            policy = "abort"
            stall_ms = 5.0
            "#,
        )
        .unwrap();
        c.validate().unwrap();
        assert_eq!(c.rate_hz, 1000);
        assert_eq!(c.watchdog.heartbeat_stall.policy, Policy::Abort);
        assert_eq!(c.watchdog.silent_tcu.policy, Policy::Warn); // default kept
        assert!((c.wall_period_ns() - 37e6).abs() < 1e-6);
        assert!((c.wall_spin_margin_ns() - 50e3 * 37.0).abs() < 1e-6);
        let back: RtConfig = toml::from_str(&toml::to_string(&c).unwrap()).unwrap();
        assert_eq!(back, c);
    }

    #[test]
    fn idle_poll_takes_a_bool_or_a_mode_and_names_the_choices_when_wrong() {
        let mode = |v: &str| toml::from_str::<RtConfig>(&format!("idle_poll = {v}"));
        assert_eq!(mode("true").unwrap().idle_poll, IdlePoll::All);
        assert_eq!(mode("false").unwrap().idle_poll, IdlePoll::Off);
        assert_eq!(mode(r#""all""#).unwrap().idle_poll, IdlePoll::All);
        assert_eq!(mode(r#""sim_cpu""#).unwrap().idle_poll, IdlePoll::SimCpu);
        assert_eq!(mode(r#""off""#).unwrap().idle_poll, IdlePoll::Off);
        let e = mode(r#""cpu1""#).unwrap_err().to_string();
        assert!(e.contains("sim_cpu") && e.contains("cpu1"), "{e}");
        assert!(mode("3").is_err());
        let c = RtConfig {
            idle_poll: IdlePoll::SimCpu,
            ..RtConfig::default()
        };
        let back: RtConfig = toml::from_str(&toml::to_string(&c).unwrap()).unwrap();
        assert_eq!(back.idle_poll, IdlePoll::SimCpu);
        let c = RtConfig {
            halt_poll_us: 10_001,
            ..RtConfig::default()
        };
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("halt_poll_us"), "{e}");
    }

    #[test]
    fn unknown_keys_and_bad_values_are_rejected_with_the_key() {
        assert!(toml::from_str::<RtConfig>("rate_hzz = 3").is_err());
        assert!(toml::from_str::<RtConfig>("[watchdog.silent_tcu]\npolicy = \"explode\"").is_err());
        let c = RtConfig {
            spin_margin_us: Some(150.0),
            ..RtConfig::default()
        };
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("spin_margin_us"), "{e}");
        let c = RtConfig {
            time_scale: 0.0,
            ..RtConfig::default()
        };
        assert!(c.validate().unwrap_err().to_string().contains("time_scale"));
        let c = RtConfig {
            virtual_poll_us: 100_001,
            ..RtConfig::default()
        };
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("virtual_poll_us"), "{e}");
        let mut c = RtConfig::default();
        c.watchdog.consecutive_misses.threshold = 0;
        assert!(c
            .validate()
            .unwrap_err()
            .to_string()
            .contains("consecutive_misses"));
    }
}
