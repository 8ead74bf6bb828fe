//! Real-time privileges for the sim thread: SCHED_FIFO, mlockall, CPU affinity. Each is
//! used when the process may have it; when not, a clear warning, never a failure, and the
//! report records which were granted.

use serde::{Deserialize, Serialize};

use crate::config::RtConfig;

/// Whether one privilege was asked for and obtained.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Grant {
    pub requested: bool,
    pub granted: bool,
    /// What was asked ("priority 80", "cpu 1") or why it failed.
    pub detail: String,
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
    pub mlockall: Grant,
    pub affinity: Grant,
    /// The CPU the sim thread was pinned to, if it was.
    pub cpu: Option<usize>,
}

impl RtGrants {
    /// No privileges asked (unpaced runs, tests).
    pub fn none() -> Self {
        RtGrants {
            sched_fifo: Grant::not_requested(),
            mlockall: Grant::not_requested(),
            affinity: Grant::not_requested(),
            cpu: None,
        }
    }
}

/// The CPUs this process may run on, ascending.
pub fn allowed_cpus() -> Vec<usize> {
    // SAFETY: cpu_set_t is plain data; zeroed is the empty set. sched_getaffinity(0)
    // writes at most size_of::<cpu_set_t>() bytes into it.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return Vec::new();
        }
        (0..libc::CPU_SETSIZE as usize)
            .filter(|&c| libc::CPU_ISSET(c, &set))
            .collect()
    }
}

/// Pin the calling thread to `cpus`.
pub fn pin_current_thread(cpus: &[usize]) -> Result<(), std::io::Error> {
    // SAFETY: as above; CPU_SET only writes inside the set for c < CPU_SETSIZE, which the
    // filter guarantees. pid 0 = the calling thread.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        for &c in cpus.iter().filter(|&&c| c < libc::CPU_SETSIZE as usize) {
            libc::CPU_SET(c, &mut set);
        }
        if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) != 0 {
            return Err(std::io::Error::last_os_error());
        }
    }
    Ok(())
}

fn set_fifo(priority: u8) -> Result<(), std::io::Error> {
    let param = libc::sched_param {
        sched_priority: i32::from(priority),
    };
    // SAFETY: pthread_self() is the calling thread; `param` is a valid sched_param.
    let rc = unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
    if rc != 0 {
        return Err(std::io::Error::from_raw_os_error(rc));
    }
    Ok(())
}

fn lock_memory() -> Result<(), std::io::Error> {
    // SAFETY: mlockall takes flags only.
    if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(())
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

/// Apply the configured privileges to the calling thread (call it on the sim thread).
/// Each failure is a `tracing` warning and a `granted: false` in the result.
pub fn apply_to_current_thread(cfg: &RtConfig) -> RtGrants {
    let mut g = RtGrants::none();
    if cfg.unpaced {
        return g;
    }
    if cfg.pin_cpu {
        let allowed = allowed_cpus();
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
    if cfg.sched_fifo_priority > 0 {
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

fn refused(what: &str, detail: String) -> Grant {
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
