//! Real-time privileges for the sim thread: SCHED_FIFO, mlockall, CPU affinity. Each is
//! used when the process may have it; when not, a clear warning, never a failure, and the
//! report records which were granted.

use serde::{Deserialize, Serialize};

use crate::config::{RtConfig, Scheduler};

/// Whether one privilege was asked for and obtained.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Grant {
    pub requested: bool,
    pub granted: bool,
    /// What was asked ("priority 80", "cpu 1") or why it failed.
    pub detail: String,
}

impl Default for Grant {
    fn default() -> Self {
        Grant::not_requested()
    }
}

impl Grant {
    fn not_requested() -> Self {
        Grant {
            requested: false,
            granted: false,
            detail: "not requested".into(),
        }
    }
}

/// The privileges the sim thread ran with.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RtGrants {
    pub sched_fifo: Grant,
    /// SCHED_DEADLINE (`scheduler = "deadline"`): runtime / deadline / period in the detail.
    #[serde(default)]
    pub sched_deadline: Grant,
    pub mlockall: Grant,
    /// The 0 us PM QoS request that keeps idle CPUs polling ([`crate::idle_poll`]).
    #[serde(default)]
    pub idle_poll: Grant,
    pub affinity: Grant,
    /// The CPU the sim thread was pinned to, if it was.
    pub cpu: Option<usize>,
    /// The CPUs the run's other threads (bus, TCU, writer, watchdog) were kept on, when
    /// they were kept off the sim thread's ([`keep_off_sim_cpu`]).
    #[serde(default)]
    pub other_threads_cpus: Option<Vec<usize>>,
}

impl RtGrants {
    /// No privileges asked (unpaced runs, tests).
    pub fn none() -> Self {
        RtGrants {
            sched_fifo: Grant::not_requested(),
            sched_deadline: Grant::not_requested(),
            mlockall: Grant::not_requested(),
            idle_poll: Grant::not_requested(),
            affinity: Grant::not_requested(),
            cpu: None,
            other_threads_cpus: None,
        }
    }
}

/// The CPUs this process may run on, ascending.
pub fn allowed_cpus() -> Vec<usize> {
    crate::sys::allowed_cpus()
}

/// The CPUs the process could use when it first asked: [`keep_off_sim_cpu`] narrows the
/// mask of the threads it guards, and the sim thread, started from one of them, must still
/// be able to choose its own CPU from the whole set.
pub fn process_cpus() -> Vec<usize> {
    static CPUS: std::sync::OnceLock<Vec<usize>> = std::sync::OnceLock::new();
    CPUS.get_or_init(allowed_cpus).clone()
}

/// Pin the calling thread to `cpus`.
pub fn pin_current_thread(cpus: &[usize]) -> Result<(), std::io::Error> {
    crate::sys::pin_current_thread(cpus)
}

fn set_fifo(priority: u8) -> Result<(), std::io::Error> {
    crate::sys::set_fifo(priority)
}

/// SCHED_DEADLINE for the calling thread: `runtime_ns` of CPU in every `period_ns`, due
/// `period_ns` after each activation (thread-priority's sched_setattr; pid 0 = this thread).
fn set_deadline(runtime_ns: u64, period_ns: u64) -> Result<(), std::io::Error> {
    use std::time::Duration;
    use thread_priority::unix::{
        set_thread_priority_and_policy, DeadlineFlags, RealtimeThreadSchedulePolicy,
        ThreadSchedulePolicy,
    };
    use thread_priority::ThreadPriority;
    let prio = ThreadPriority::Deadline {
        runtime: Duration::from_nanos(runtime_ns),
        deadline: Duration::from_nanos(period_ns),
        period: Duration::from_nanos(period_ns),
        flags: DeadlineFlags::RESET_ON_FORK,
    };
    let policy = ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Deadline);
    // The crate returns the syscall's -1, not errno: read errno at once.
    set_thread_priority_and_policy(0, prio, policy).map_err(|_| std::io::Error::last_os_error())
}

/// SCHED_DEADLINE with the run's period; when the kernel refuses it for a pinned thread
/// (admission control on: a deadline task must be free to run on its whole root domain),
/// unpins and tries again, saying so in the affinity grant.
fn apply_deadline(cfg: &RtConfig, g: &mut RtGrants) {
    let period_ns = cfg.wall_period_ns().round() as u64;
    let runtime_ns = (cfg.wall_period_ns() * cfg.deadline_runtime_share).round() as u64;
    let detail = format!(
        "runtime {:.1} us, deadline = period {:.1} us",
        runtime_ns as f64 / 1e3,
        period_ns as f64 / 1e3
    );
    let mut result = set_deadline(runtime_ns, period_ns);
    if matches!(&result, Err(e) if e.raw_os_error() == Some(libc::EPERM)) && g.cpu.is_some() {
        let all = process_cpus();
        if pin_current_thread(&all).is_ok() {
            result = set_deadline(runtime_ns, period_ns);
            if result.is_ok() {
                g.affinity = refused(
                    "CPU affinity",
                    format!(
                        "SCHED_DEADLINE runs on all of cpus {all:?} while DL admission control is on (kernel.sched_rt_runtime_us != -1)"
                    ),
                );
                g.cpu = None;
            } else if let Some(c) = g.cpu {
                let _ = pin_current_thread(&[c]);
            }
        }
    }
    g.sched_deadline = match result {
        Ok(()) => Grant {
            requested: true,
            granted: true,
            detail,
        },
        Err(e) => refused(
            "SCHED_DEADLINE",
            format!(
                "{detail}: {e} (needs root / CAP_SYS_NICE, a period >= kernel.sched_deadline_period_min_us, and free DL bandwidth)"
            ),
        ),
    };
}

fn lock_memory() -> Result<(), std::io::Error> {
    crate::sys::lock_memory()
}

/// Touch 64 kB of stack so the loop's stack pages are resident before the first tick.
fn prefault_stack() {
    const BYTES: usize = 64 * 1024;
    let mut buf = [0u8; BYTES];
    for i in (0..BYTES).step_by(4096) {
        buf[i] = std::hint::black_box(1);
    }
    std::hint::black_box(&buf);
}

/// The CPU the sim thread should use: the configured one if the process may run there,
/// else the highest-numbered allowed CPU.
pub fn choose_cpu(cfg: &RtConfig, allowed: &[usize]) -> Result<usize, String> {
    match cfg.cpu {
        Some(c) if allowed.contains(&c) => Ok(c),
        Some(c) => Err(format!("cpu {c} is not in the allowed set {allowed:?}")),
        None => allowed
            .last()
            .copied()
            .ok_or_else(|| "no allowed CPU found".to_string()),
    }
}

/// While alive, keeps the calling thread, and every thread it starts (they inherit its
/// mask), off the CPU the sim thread will be pinned to: the bus, TCU and writer threads
/// then never take the loop's core. Dropping it restores the previous mask.
pub struct OffSimCpu {
    previous: Vec<usize>,
    /// The CPUs the calling thread now runs on.
    pub cpus: Vec<usize>,
}

impl Drop for OffSimCpu {
    fn drop(&mut self) {
        // Best effort: failing only leaves this thread on fewer CPUs.
        let _ = pin_current_thread(&self.previous);
    }
}

/// The CPUs left to the other threads when the sim thread takes `sim_cpu`; empty when
/// there are none (one CPU: everything shares it).
pub fn cpus_besides(sim_cpu: usize, allowed: &[usize]) -> Vec<usize> {
    allowed.iter().copied().filter(|&c| c != sim_cpu).collect()
}

/// [`OffSimCpu`] for a run with `cfg`: None when the sim thread is not pinned, or when no
/// other CPU is allowed, or the mask cannot be set (a warning; the run goes on).
pub fn keep_off_sim_cpu(cfg: &RtConfig) -> Option<OffSimCpu> {
    if cfg.unpaced || !cfg.pin_cpu {
        return None;
    }
    let previous = allowed_cpus();
    let allowed = process_cpus();
    let sim_cpu = choose_cpu(cfg, &allowed).ok()?;
    let cpus = cpus_besides(sim_cpu, &allowed);
    if cpus.is_empty() {
        tracing::warn!(
            "only cpu {sim_cpu} is allowed: the bus, TCU and writer threads share the sim thread's core"
        );
        return None;
    }
    match pin_current_thread(&cpus) {
        Ok(()) => Some(OffSimCpu { previous, cpus }),
        Err(e) => {
            tracing::warn!("cannot keep the other threads off cpu {sim_cpu}: {e}");
            None
        }
    }
}

/// Apply the configured privileges to the calling thread (call it on the sim thread).
/// Each failure is a `tracing` warning and a `granted: false` in the result.
pub fn apply_to_current_thread(cfg: &RtConfig) -> RtGrants {
    let mut g = RtGrants::none();
    if cfg.unpaced {
        return g;
    }
    if cfg.pin_cpu {
        let allowed = process_cpus();
        g.affinity = match choose_cpu(cfg, &allowed) {
            Ok(cpu) => match pin_current_thread(&[cpu]) {
                Ok(()) => {
                    g.cpu = Some(cpu);
                    Grant {
                        requested: true,
                        granted: true,
                        detail: format!("cpu {cpu}"),
                    }
                }
                Err(e) => refused("CPU affinity", format!("cpu {cpu}: {e}")),
            },
            Err(why) => refused("CPU affinity", why),
        };
    }
    let rt_runtime = crate::machine::SysRoot::system().read_i64(crate::machine::RT_RUNTIME);
    if cfg.resolved_scheduler(rt_runtime) == Scheduler::Deadline {
        apply_deadline(cfg, &mut g);
    } else if cfg.sched_fifo_priority > 0 {
        let p = cfg.sched_fifo_priority;
        g.sched_fifo = match set_fifo(p) {
            Ok(()) => Grant {
                requested: true,
                granted: true,
                detail: format!("priority {p}"),
            },
            Err(e) => refused(
                "SCHED_FIFO",
                format!("priority {p}: {e} (needs CAP_SYS_NICE or an rtprio limit)"),
            ),
        };
    }
    if cfg.mlockall {
        g.mlockall = match lock_memory() {
            Ok(()) => Grant {
                requested: true,
                granted: true,
                detail: "MCL_CURRENT|MCL_FUTURE".into(),
            },
            Err(e) => refused(
                "mlockall",
                format!("{e} (needs CAP_IPC_LOCK or a memlock limit)"),
            ),
        };
    }
    prefault_stack();
    g
}

/// A privilege asked for and not granted: a warning, and the grant that records why.
pub(crate) fn refused(what: &str, detail: String) -> Grant {
    tracing::warn!("real-time: {what} not granted, running without it: {detail}");
    Grant {
        requested: true,
        granted: false,
        detail,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cpus_besides_leaves_out_only_the_sim_cpu() {
        assert_eq!(cpus_besides(1, &[0, 1]), vec![0]);
        assert_eq!(cpus_besides(3, &[0, 1, 2, 3]), vec![0, 1, 2]);
        assert!(cpus_besides(0, &[0]).is_empty());
    }

    #[test]
    fn keep_off_sim_cpu_moves_this_thread_and_its_children_and_restores_on_drop() {
        // On a thread of its own: the mask must not leak into the harness.
        std::thread::spawn(|| {
            let before = allowed_cpus();
            if before.len() < 2 {
                eprintln!(
                    "SKIPPED: keep_off_sim_cpu needs 2 allowed CPUs, this process has {before:?}"
                );
                return;
            }
            let cfg = RtConfig {
                pin_cpu: true,
                cpu: None,
                sched_fifo_priority: 0,
                scheduler: Some(Scheduler::Fifo),
                mlockall: false,
                ..RtConfig::default()
            };
            let sim_cpu = *before.last().expect("non-empty");
            {
                let guard = keep_off_sim_cpu(&cfg).expect("kept off");
                assert!(!guard.cpus.contains(&sim_cpu), "{:?}", guard.cpus);
                assert_eq!(allowed_cpus(), guard.cpus);
                let child = std::thread::spawn(allowed_cpus).join().expect("child");
                assert_eq!(child, guard.cpus, "a thread started now inherits the mask");
                // The sim thread, started from a guarded thread, can still take its CPU.
                let sim_cfg = cfg.clone();
                let sim = std::thread::spawn(move || {
                    let g = apply_to_current_thread(&sim_cfg);
                    (g.cpu, allowed_cpus())
                })
                .join()
                .expect("sim thread");
                assert_eq!(sim, (Some(sim_cpu), vec![sim_cpu]));
            }
            assert_eq!(allowed_cpus(), before, "restored on drop");
            let unpinned = RtConfig {
                pin_cpu: false,
                ..RtConfig::default()
            };
            assert!(keep_off_sim_cpu(&unpinned).is_none());
        })
        .join()
        .expect("test thread");
    }

    #[test]
    fn cpu_choice_prefers_the_configured_cpu_and_rejects_foreign_ones() {
        let mut cfg = RtConfig::default();
        assert_eq!(choose_cpu(&cfg, &[0, 1, 3]), Ok(3));
        cfg.cpu = Some(1);
        assert_eq!(choose_cpu(&cfg, &[0, 1, 3]), Ok(1));
        cfg.cpu = Some(2);
        assert!(choose_cpu(&cfg, &[0, 1, 3]).unwrap_err().contains("cpu 2"));
        cfg.cpu = None;
        assert!(choose_cpu(&cfg, &[]).is_err());
    }

    #[test]
    fn grants_report_each_privilege_whether_or_not_it_was_given() {
        // On a thread of its own: SCHED_FIFO and affinity must not leak into the harness.
        let cfg = RtConfig {
            sched_fifo_priority: 1,
            scheduler: Some(Scheduler::Fifo),
            mlockall: false,
            ..RtConfig::default()
        };
        let g = std::thread::spawn(move || apply_to_current_thread(&cfg))
            .join()
            .unwrap();
        assert!(g.sched_fifo.requested);
        assert!(!g.mlockall.requested);
        assert!(g.affinity.requested);
        // Granted or not depends on the machine; the detail must say which.
        if g.affinity.granted {
            assert!(g.cpu.is_some());
        } else {
            assert!(!g.affinity.detail.is_empty());
        }
        let unpaced = RtConfig {
            unpaced: true,
            ..RtConfig::default()
        };
        assert_eq!(apply_to_current_thread(&unpaced), RtGrants::none());
    }
}
