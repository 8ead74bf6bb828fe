//! Idle CPUs poll instead of halting for the length of a run: a PM QoS request of 0 us on
//! `/dev/cpu_dma_latency`, held open, as cyclictest holds it by default.
//!
//! Why: the sim thread sleeps part of every period. When nothing else is runnable its CPU
//! goes idle; in a VM whose cpuidle driver is `haltpoll` with `guest_halt_poll_ns = 0` (this
//! one) the idle vCPU halts at once, the host gives its core away, and the wake-up at the
//! release comes back late, now and then by milliseconds. With a 0 us latency request the
//! cpuidle governor keeps idle CPUs in the POLL state, so a timer wake-up is an ordinary
//! interrupt on a running CPU. Other tasks are not held back: a polling idle CPU runs any
//! task that becomes runnable at once.
//!
//! Nothing is left to restore: the kernel drops the request when the file is closed, which
//! a process that ends in any way (SIGKILL included) does.

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::Path;

use crate::sched::Grant;

/// The kernel's PM QoS interface for the CPU wake-up latency (misc device, root only).
pub const CPU_DMA_LATENCY: &str = "/dev/cpu_dma_latency";

/// The open request; dropping it ends the request.
#[derive(Debug)]
pub struct IdlePollHold {
    _file: File,
}

/// The hold a run with `cfg` asks for: none for unpaced runs or `idle_poll = false`.
pub fn hold_for(cfg: &crate::RtConfig) -> (Grant, Option<IdlePollHold>) {
    if cfg.unpaced || !cfg.idle_poll {
        return (Grant::default(), None);
    }
    hold(Path::new(CPU_DMA_LATENCY), 0)
}

/// Asks `path` (normally [`CPU_DMA_LATENCY`]) for a wake-up latency of at most `max_us`
/// while the returned hold lives. The grant says what was asked or why it was refused.
pub fn hold(path: &Path, max_us: u32) -> (Grant, Option<IdlePollHold>) {
    let asked = || -> std::io::Result<File> {
        let mut f = OpenOptions::new().write(true).open(path)?;
        // The device takes the value as a binary s32 (a text "0x..." also works).
        let value = i32::try_from(max_us).unwrap_or(i32::MAX);
        f.write_all(&value.to_ne_bytes())?;
        Ok(f)
    };
    match asked() {
        Ok(file) => (
            Grant {
                requested: true,
                granted: true,
                detail: format!("{} {max_us} us", path.display()),
            },
            Some(IdlePollHold { _file: file }),
        ),
        Err(e) => (
            crate::sched::refused(
                "idle polling",
                format!(
                    "{}: {e} (needs root; without it an idle vCPU may halt and wake late)",
                    path.display()
                ),
            ),
            None,
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_request_is_written_as_a_binary_s32_and_held_open() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("cpu_dma_latency");
        std::fs::write(&path, b"").unwrap();
        let (grant, held) = hold(&path, 0);
        assert!(grant.granted, "{grant:?}");
        assert!(held.is_some());
        assert_eq!(std::fs::read(&path).unwrap(), 0i32.to_ne_bytes());
        let (_, _held) = hold(&path, 20);
        assert_eq!(std::fs::read(&path).unwrap(), 20i32.to_ne_bytes());
    }

    #[test]
    fn a_device_that_cannot_be_opened_is_a_refusal_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("missing").join("cpu_dma_latency");
        let (grant, held) = hold(&path, 0);
        assert!(grant.requested && !grant.granted);
        assert!(held.is_none());
        assert!(grant.detail.contains("cpu_dma_latency"), "{}", grant.detail);
        assert!(grant.detail.contains("needs root"), "{}", grant.detail);
    }
}
