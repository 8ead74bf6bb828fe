//! The executive: a sim thread running the tick loop with real-time privileges and a
//! watchdog thread beside it; returns the task and the run's timing report.

use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::thread;
use std::time::Duration;

use crate::attribution::{self, Sampler, SimIdentity, StallReport, ThrottleContext};
use crate::clock::Clock;
use crate::config::RtConfig;
use crate::error::RtError;
use crate::machine::MachineInfo;
use crate::report::{ReportContext, TimingReport};
use crate::sched::{self, RtGrants};
use crate::shared::{LiveStatus, LoopState, RtShared};
use crate::thread_cpu::{CpuSnapshot, ThreadCpuReport};
use crate::tick_loop::{LoopSummary, TickLoop, TickTask};
use crate::watchdog::{run_watchdog, PolicyActions, Watchdog};

/// What a run hands back: the task (with the plant's final state) and the timing report.
#[derive(Debug)]
pub struct RunOutcome<T> {
    pub task: T,
    pub report: TimingReport,
}

/// Marks the loop finished when the sim thread ends, even by panic, so the watchdog
/// thread always exits.
struct FinishGuard<'a>(&'a RtShared);

impl Drop for FinishGuard<'_> {
    fn drop(&mut self) {
        self.0.mark_finished();
    }
}

fn current_tid() -> i64 {
    crate::sys::thread_id()
}

/// How often the stall sampler reads /proc/stat and the sim thread's schedstat, in simulated
/// time, and how many samples its ring keeps (2 s of simulated time).
const STALL_SAMPLE_PERIOD_SIM: Duration = Duration::from_millis(5);
const STALL_HISTORY_SAMPLES: u32 = 400;
/// The longest wall time between two looks, whatever the time scale.
const STALL_SAMPLE_PERIOD_MAX: Duration = Duration::from_millis(500);

/// The stall sampler's wall period: 5 ms of simulated time, stretched by the time scale like
/// every other poll of the run (at scale 50 the TCU's tolerance is 50 times longer in wall
/// time too, and reading /proc/stat 200 times a second took 16 % of a CPU in the TCG VM).
fn stall_sample_period(cfg: &RtConfig) -> Duration {
    STALL_SAMPLE_PERIOD_SIM
        .mul_f64(cfg.time_scale.max(1.0))
        .min(STALL_SAMPLE_PERIOD_MAX)
}

type SimResult<T> = Result<(T, LoopSummary, RtGrants, i64, ThreadCpuReport), RtError>;

/// Run `task` every tick until it finishes, `max_ticks`, `shared.request_stop()` (e.g.
/// from the signal handler) or a watchdog abort. The sim thread gets SCHED_FIFO,
/// mlockall and its CPU when permitted (warnings otherwise); the watchdog thread keeps
/// off the sim thread's CPU when it can. Blocks until both threads are done.
pub fn run<T, C>(
    task: T,
    clock: C,
    cfg: &RtConfig,
    shared: Arc<RtShared>,
) -> Result<RunOutcome<T>, RtError>
where
    T: TickTask + Send,
    C: Clock,
{
    run_inner(task, clock, cfg, shared, None)
}

/// [`run`], plus `on_status` called every `interval` on a thread of its own with a
/// snapshot of the loop (for a live status line), and once more at the end.
pub fn run_with_status<T, C, F>(
    task: T,
    clock: C,
    cfg: &RtConfig,
    shared: Arc<RtShared>,
    interval: Duration,
    mut on_status: F,
) -> Result<RunOutcome<T>, RtError>
where
    T: TickTask + Send,
    C: Clock,
    F: FnMut(&LiveStatus) + Send,
{
    run_inner(task, clock, cfg, shared, Some((interval, &mut on_status)))
}

type StatusHook<'f> = (Duration, &'f mut (dyn FnMut(&LiveStatus) + Send));

fn run_inner<T, C>(
    task: T,
    clock: C,
    cfg: &RtConfig,
    shared: Arc<RtShared>,
    status: Option<StatusHook<'_>>,
) -> Result<RunOutcome<T>, RtError>
where
    T: TickTask + Send,
    C: Clock,
{
    cfg.validate()?;
    let plan = RunPlan::new(cfg, &shared);
    let clock = &clock;
    let who = attribution::identity();
    // The sim thread warns with it while the report takes the original.
    let machine_for_sim = plan.machine.clone();
    thread::scope(|s| {
        let spawned = (|| -> Result<_, RtError> {
            let wd = spawn_watchdog(s, plan.watchdog, plan.others.clone(), clock)?;
            let stalls = spawn_stall_sampler(s, plan.sampler, plan.others, &shared, &who, clock)?;
            if let Some(hook) = status {
                spawn_status(s, hook, &shared)?;
            }
            let sim = spawn_sim(s, task, cfg, clock, &shared, &who, &machine_for_sim)?;
            Ok((wd, stalls, sim))
        })();
        let (wd, stalls, sim) = spawned.inspect_err(|_| shared.mark_finished())?;
        let sim_result = sim.join();
        shared.mark_finished();
        let actions = wd.join().map_err(|_| RtError::ThreadPanicked("watchdog"))?;
        let stalls = stalls
            .join()
            .map_err(|_| RtError::ThreadPanicked("stall sampler"))?;
        let (task, summary, grants, tid, thread_cpu) =
            sim_result.map_err(|_| RtError::ThreadPanicked("sim"))??;
        let report = TimingReport::build(
            cfg,
            &summary,
            ReportContext {
                policy_actions: actions,
                grants,
                machine: plan.machine,
                queue_overflows: task.queue_overflows(),
                sim_thread_tid: tid,
                stalls,
                thread_cpu,
            },
        );
        Ok(RunOutcome { task, report })
    })
}

/// What a run decides before any thread starts: the machine's facts, the watchdog, the CPUs
/// the other threads keep to, and the stall sampler (None for an unpaced run).
struct RunPlan {
    machine: MachineInfo,
    watchdog: Watchdog,
    /// The CPUs besides the sim thread's (empty when it is not pinned).
    others: Vec<usize>,
    sampler: Option<Sampler>,
}

impl RunPlan {
    fn new(cfg: &RtConfig, shared: &Arc<RtShared>) -> Self {
        let machine = MachineInfo::detect();
        let allowed = sched::process_cpus();
        let sim_cpu = if cfg.pin_cpu && !cfg.unpaced {
            sched::choose_cpu(cfg, &allowed).ok()
        } else {
            None
        };
        let others = sim_cpu
            .map(|c| sched::cpus_besides(c, &allowed))
            .unwrap_or_default();
        let sampler = (!cfg.unpaced).then(|| {
            let period = stall_sample_period(cfg);
            Sampler::new(
                period,
                period * STALL_HISTORY_SAMPLES,
                ThrottleContext {
                    runtime_us: machine.sched_rt_runtime_us,
                    period_us: machine.sched_rt_period_us,
                    spin_share: crate::doctor::spin_share(cfg),
                },
                cfg.wall_period_ns().round() as u64,
            )
        });
        RunPlan {
            watchdog: Watchdog::new(cfg, Arc::clone(shared)),
            machine,
            others,
            sampler,
        }
    }
}

fn spawn_error(thread: &'static str) -> impl FnOnce(std::io::Error) -> RtError {
    move |source| RtError::Spawn { thread, source }
}

/// The watchdog thread, off the sim thread's CPU when it can be; gives its actions.
fn spawn_watchdog<'s, C: Clock>(
    s: &'s thread::Scope<'s, '_>,
    mut watchdog: Watchdog,
    others: Vec<usize>,
    clock: &'s C,
) -> Result<thread::ScopedJoinHandle<'s, PolicyActions>, RtError> {
    thread::Builder::new()
        .name("dct-watchdog".into())
        .spawn_scoped(s, move || {
            if !others.is_empty() {
                // Best effort: a failure only means it may share the sim's core.
                let _ = sched::pin_current_thread(&others);
            }
            run_watchdog(&mut watchdog, clock);
            watchdog.into_actions()
        })
        .map_err(spawn_error("watchdog"))
}

/// The stall sampler thread (an empty report when there is no sampler: an unpaced run).
fn spawn_stall_sampler<'s, C: Clock>(
    s: &'s thread::Scope<'s, '_>,
    sampler: Option<Sampler>,
    others: Vec<usize>,
    shared: &Arc<RtShared>,
    who: &Arc<SimIdentity>,
    clock: &'s C,
) -> Result<thread::ScopedJoinHandle<'s, StallReport>, RtError> {
    let (shared, who) = (Arc::clone(shared), Arc::clone(who));
    thread::Builder::new()
        .name("dct-stalls".into())
        .spawn_scoped(s, move || {
            let Some(sampler) = sampler else {
                return StallReport::default();
            };
            if !others.is_empty() {
                let _ = sched::pin_current_thread(&others);
            }
            let root = crate::machine::SysRoot::system();
            attribution::run_sampler(sampler, &shared, &who, clock, &root)
        })
        .map_err(spawn_error("stall sampler"))
}

/// The status thread: the hook every `interval`, and once more after the loop finished.
fn spawn_status<'s, 'f: 's>(
    s: &'s thread::Scope<'s, '_>,
    (interval, on_status): StatusHook<'f>,
    shared: &Arc<RtShared>,
) -> Result<(), RtError> {
    let shared = Arc::clone(shared);
    thread::Builder::new()
        .name("dct-status".into())
        .spawn_scoped(s, move || loop {
            let finished = shared.loop_state() == LoopState::Finished;
            on_status(&shared.status());
            if finished {
                return;
            }
            thread::sleep(interval);
        })
        .map_err(spawn_error("status"))?;
    Ok(())
}

/// The sim thread: its privileges, then the tick loop, with the threads' CPU read around it.
fn spawn_sim<'s, T, C>(
    s: &'s thread::Scope<'s, '_>,
    task: T,
    cfg: &'s RtConfig,
    clock: &'s C,
    shared: &Arc<RtShared>,
    who: &Arc<SimIdentity>,
    machine: &'s MachineInfo,
) -> Result<thread::ScopedJoinHandle<'s, SimResult<T>>, RtError>
where
    T: TickTask + Send + 's,
    C: Clock,
{
    let (shared, who) = (Arc::clone(shared), Arc::clone(who));
    thread::Builder::new()
        .name("dct-sim".into())
        .spawn_scoped(s, move || -> SimResult<T> {
            let _guard = FinishGuard(&shared);
            let mut grants = sched::apply_to_current_thread(cfg);
            // Held until the sim thread ends: the request lasts as long as the loop.
            let (idle_poll, _idle_poll_hold) =
                crate::idle_poll::hold_for(cfg, grants.cpu, &crate::machine::SysRoot::system());
            grants.idle_poll = idle_poll;
            for w in crate::report::setup_warnings(cfg, machine, &grants) {
                tracing::warn!("{w}");
            }
            let tid = current_tid();
            who.tid.store(tid, Ordering::Release);
            who.cpu_plus_one
                .store(grants.cpu.map_or(0, |c| c as i64 + 1), Ordering::Release);
            let mut task = task;
            let mut lp = TickLoop::new(cfg, clock, Arc::clone(&shared))?;
            // Outside the loop, while every thread of the run is alive.
            let proc_root = crate::machine::SysRoot::system();
            let cpu_start = CpuSnapshot::take(&proc_root);
            lp.run(&mut task);
            let cpu_end = CpuSnapshot::take(&proc_root);
            let thread_cpu = ThreadCpuReport::between(&cpu_start, &cpu_end, tid);
            Ok((task, lp.finish(), grants, tid, thread_cpu))
        })
        .map_err(spawn_error("sim"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clock::MonotonicClock;
    use crate::config::Policy;
    use crate::shared::Condition;
    use crate::tick_loop::{StopReason, TickContext, TickOutcome};

    /// Counts ticks; raises the silent-TCU flag at a given tick.
    struct Counter {
        ticks: u64,
        shared: Arc<RtShared>,
        silent_at: Option<u64>,
    }

    impl TickTask for Counter {
        fn tick(&mut self, ctx: &TickContext) -> TickOutcome {
            assert_eq!(
                ctx.tick, self.ticks,
                "ticks must arrive in order, none skipped"
            );
            self.ticks += 1;
            if self.silent_at == Some(ctx.tick) {
                self.shared.set_tcu_silent(true);
            }
            TickOutcome::Continue
        }
        fn enter_safe_state(&mut self) {}
    }

    /// Real clock, but no privileges and a sleeping wait: this checks the wiring of the
    /// threads, never their timing.
    fn quiet_cfg() -> RtConfig {
        RtConfig {
            rate_hz: 1000,
            spin_margin_us: Some(0.0),
            sched_fifo_priority: 0,
            mlockall: false,
            pin_cpu: false,
            ..RtConfig::default()
        }
    }

    #[test]
    fn the_stall_sampler_looks_every_5_simulated_ms_up_to_half_a_second() {
        let at = |time_scale: f64| {
            stall_sample_period(&RtConfig {
                time_scale,
                ..RtConfig::default()
            })
        };
        assert_eq!(at(1.0), Duration::from_millis(5));
        assert_eq!(
            at(0.5),
            Duration::from_millis(5),
            "never faster than at scale 1"
        );
        assert_eq!(at(50.0), Duration::from_millis(250));
        assert_eq!(at(1000.0), Duration::from_millis(500));
    }

    #[test]
    fn a_run_returns_the_task_and_a_complete_report() {
        let shared = RtShared::new();
        let cfg = RtConfig {
            max_ticks: Some(50),
            ..quiet_cfg()
        };
        let task = Counter {
            ticks: 0,
            shared: shared.clone(),
            silent_at: None,
        };
        let out = run(task, MonotonicClock::new(), &cfg, shared.clone()).unwrap();
        assert_eq!(out.task.ticks, 50);
        assert_eq!(out.report.ticks, 50);
        assert_eq!(out.report.stop_reason, StopReason::MaxTicks);
        assert!(out.report.sim_thread_tid > 0);
        assert!(!out.report.grants.sched_fifo.requested);
        assert_eq!(shared.heartbeat(), 50);
        let hist_total: u64 = out
            .report
            .wake_latency_histogram
            .iter()
            .map(|b| b.count)
            .sum();
        assert_eq!(hist_total, 50);
        // The helper threads are still alive when the loop's last CPU snapshot is taken.
        let names: Vec<&str> = out
            .report
            .thread_cpu
            .threads
            .iter()
            .map(|t| t.name.as_str())
            .collect();
        for want in ["dct-sim", "dct-watchdog", "dct-stalls"] {
            assert!(names.contains(&want), "{want} not in {names:?}");
        }
    }

    #[test]
    fn a_silent_tcu_with_the_abort_policy_ends_the_run_through_the_watchdog_thread() {
        let shared = RtShared::new();
        let mut cfg = RtConfig {
            max_ticks: Some(10_000_000), // would be hours: only the abort can end it
            ..quiet_cfg()
        };
        cfg.watchdog.silent_tcu.policy = Policy::Abort;
        let task = Counter {
            ticks: 0,
            shared: shared.clone(),
            silent_at: Some(20),
        };
        let out = run(task, MonotonicClock::new(), &cfg, shared).unwrap();
        assert_eq!(
            out.report.stop_reason,
            StopReason::Aborted(Condition::SilentTcu)
        );
        assert!(out.task.ticks > 20);
        assert_eq!(
            out.report.policy_actions.aborted_by,
            Some(Condition::SilentTcu)
        );
        assert_eq!(out.report.policy_actions.triggers.silent_tcu, 1);
    }

    #[test]
    fn the_stop_flag_ends_the_run_cleanly() {
        let shared = RtShared::new();
        let cfg = RtConfig {
            max_ticks: Some(10_000_000),
            ..quiet_cfg()
        };
        struct StopAt(Arc<RtShared>);
        impl TickTask for StopAt {
            fn tick(&mut self, ctx: &TickContext) -> TickOutcome {
                if ctx.tick == 5 {
                    self.0.request_stop(); // as the Ctrl-C handler would
                }
                TickOutcome::Continue
            }
            fn enter_safe_state(&mut self) {}
        }
        let out = run(StopAt(shared.clone()), MonotonicClock::new(), &cfg, shared).unwrap();
        assert_eq!(out.report.stop_reason, StopReason::Stopped);
        assert_eq!(out.report.ticks, 6);
    }

    #[test]
    fn the_status_hook_sees_the_run_up_to_its_last_tick() {
        let shared = RtShared::new();
        let cfg = RtConfig {
            max_ticks: Some(30),
            ..quiet_cfg()
        };
        let task = Counter {
            ticks: 0,
            shared: shared.clone(),
            silent_at: None,
        };
        let mut seen = Vec::new();
        let out = run_with_status(
            task,
            MonotonicClock::new(),
            &cfg,
            shared,
            Duration::from_millis(2),
            |s| seen.push(s.ticks),
        )
        .unwrap();
        assert_eq!(out.report.ticks, 30);
        assert_eq!(
            seen.last(),
            Some(&30),
            "the final snapshot is taken after the end"
        );
        assert!(seen.windows(2).all(|w| w[0] <= w[1]));
    }

    #[test]
    fn an_invalid_config_is_an_error_not_a_panic() {
        let cfg = RtConfig {
            rate_hz: 0,
            ..quiet_cfg()
        };
        let shared = RtShared::new();
        let task = Counter {
            ticks: 0,
            shared: shared.clone(),
            silent_at: None,
        };
        assert!(matches!(
            run(task, MonotonicClock::new(), &cfg, shared),
            Err(RtError::InvalidConfig(_))
        ));
    }
}
