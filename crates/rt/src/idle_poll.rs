//! How idle CPUs wait during a run (`[rt] idle_poll`).
//!
//! Why: the sim thread sleeps part of every period. When nothing else is runnable its CPU
//! goes idle; in a VM whose cpuidle driver is `haltpoll` with `guest_halt_poll_ns = 0` (this
//! one) the idle vCPU halts at once, the host gives its core away, and the wake-up at the
//! release comes back late, now and then by milliseconds.
//!
//! - [`IdlePoll::All`] (the default): a PM QoS request of 0 us on `/dev/cpu_dma_latency`,
//!   held open, as cyclictest holds it. The cpuidle governor keeps every idle CPU in the POLL
//!   state, so a timer wake-up is an ordinary interrupt on a running CPU. Other tasks are not
//!   held back: a polling idle CPU runs any task that becomes runnable at once. Nothing is
//!   left to restore: the kernel drops the request when the file is closed, which a process
//!   that ends in any way (SIGKILL included) does. The price on a VM whose host caps its CPU
//!   time: every vCPU looks busy to the host (docs/timing.md, "The 2.7 ms stalls").
//! - [`IdlePoll::SimCpu`]: only the sim CPU polls (its per-CPU resume latency set to "n/a");
//!   the others poll for up to `halt_poll_us` before they halt (haltpoll's
//!   `guest_halt_poll_ns`). Both are sysfs settings that outlive the process, so they are
//!   made by `--tune` with its state file ([`crate::tune`]); this module only checks that
//!   they are in force, and falls back to `All` when they are not.
//! - [`IdlePoll::Off`]: idle CPUs do as the machine says.

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::machine::SysRoot;
use crate::sched::Grant;

/// The kernel's PM QoS interface for the CPU wake-up latency (misc device, root only).
pub const CPU_DMA_LATENCY: &str = "/dev/cpu_dma_latency";

/// The open request; dropping it ends the request.
#[derive(Debug)]
pub struct IdlePollHold {
    _file: File,
}

/// How idle CPUs wait during a run (`[rt] idle_poll`): `true` or `"all"`, `"sim_cpu"`,
/// `false` or `"off"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum IdlePoll {
    /// Every idle CPU polls: the 0 us request on [`CPU_DMA_LATENCY`] (root).
    #[default]
    All,
    /// The sim CPU polls; the others poll `halt_poll_us` before they halt (`--tune`).
    SimCpu,
    /// No request.
    Off,
}

impl<'de> Deserialize<'de> for IdlePoll {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Mode;
        impl serde::de::Visitor<'_> for Mode {
            type Value = IdlePoll;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str(r#"true, false, "all", "sim_cpu" or "off""#)
            }
            fn visit_bool<E: serde::de::Error>(self, v: bool) -> Result<IdlePoll, E> {
                Ok(if v { IdlePoll::All } else { IdlePoll::Off })
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<IdlePoll, E> {
                match v {
                    "all" => Ok(IdlePoll::All),
                    "sim_cpu" => Ok(IdlePoll::SimCpu),
                    "off" => Ok(IdlePoll::Off),
                    other => Err(E::invalid_value(serde::de::Unexpected::Str(other), &self)),
                }
            }
        }
        d.deserialize_any(Mode)
    }
}

/// The per-CPU resume latency (sysfs, root): "n/a" = no wake-up latency tolerated, so the
/// cpuidle governor only ever polls on that CPU; "0" = no constraint.
pub fn resume_latency_path(cpu: usize) -> String {
    format!("sys/devices/system/cpu/cpu{cpu}/power/pm_qos_resume_latency_us")
}

/// The cpuidle driver in use (`haltpoll` in a KVM guest that has it).
pub const CPUIDLE_DRIVER: &str = "sys/devices/system/cpu/cpuidle/current_driver";

/// haltpoll's poll before an idle vCPU halts, ns (module parameter, every CPU).
pub const HALT_POLL_NS: &str = "sys/module/haltpoll/parameters/guest_halt_poll_ns";

/// The hold a run with `cfg` asks for, its sim thread on `cpu` (`None`: not pinned), the
/// machine under `root`: none for unpaced runs or `idle_poll = "off"`; for `"sim_cpu"`, a
/// check that the sim CPU's own setting is in force (else the 0 us request, saying why).
pub fn hold_for(
    cfg: &crate::RtConfig,
    cpu: Option<usize>,
    root: &SysRoot,
) -> (Grant, Option<IdlePollHold>) {
    hold_on(cfg, cpu, root, Path::new(CPU_DMA_LATENCY))
}

/// [`hold_for`] with the PM QoS device at `device` (tests: a plain file).
fn hold_on(
    cfg: &crate::RtConfig,
    cpu: Option<usize>,
    root: &SysRoot,
    device: &Path,
) -> (Grant, Option<IdlePollHold>) {
    if cfg.unpaced {
        return (Grant::default(), None);
    }
    match cfg.idle_poll {
        IdlePoll::Off => (Grant::default(), None),
        IdlePoll::All => hold(device, 0),
        IdlePoll::SimCpu => match sim_cpu_polls(cpu, root) {
            Ok(detail) => (
                Grant {
                    requested: true,
                    granted: true,
                    detail: format!("{detail}; {}", others_wait(root)),
                },
                None,
            ),
            Err(why) => {
                tracing::warn!(
                    "idle_poll = \"sim_cpu\": {why}; every CPU polls instead (run with --tune \
                     to have the sim CPU alone poll)"
                );
                let (mut grant, held) = hold(device, 0);
                grant.detail = format!("sim_cpu not in force ({why}): {}", grant.detail);
                (grant, held)
            }
        },
    }
}

/// The sim CPU's resume latency, when it is "n/a"; why not otherwise.
fn sim_cpu_polls(cpu: Option<usize>, root: &SysRoot) -> Result<String, String> {
    let cpu = cpu.ok_or("the sim thread is not pinned to a CPU")?;
    let rel = resume_latency_path(cpu);
    match root.read(&rel) {
        Some(v) if v == "n/a" => Ok(format!("cpu {cpu} pm_qos_resume_latency_us n/a")),
        Some(v) => Err(format!(
            "cpu {cpu} pm_qos_resume_latency_us is {v}, not n/a"
        )),
        None => Err(format!("{} is not readable", root.path(&rel).display())),
    }
}

/// Whether haltpoll is the cpuidle driver under `root` (its poll counts only then); the
/// driver there, or "not readable", when it is not.
pub fn haltpoll_in_use(root: &SysRoot) -> Result<(), String> {
    match root.read(CPUIDLE_DRIVER) {
        Some(d) if d == "haltpoll" => Ok(()),
        d => Err(d.unwrap_or_else(|| "not readable".into())),
    }
}

/// What the other CPUs do when idle, for the grant's detail.
fn others_wait(root: &SysRoot) -> String {
    match (haltpoll_in_use(root), root.read(HALT_POLL_NS)) {
        (Ok(()), Some(ns)) => format!("the others poll up to {ns} ns before they halt"),
        (in_use, _) => {
            let driver = in_use.err().unwrap_or_else(|| "haltpoll".into());
            format!("the others as the machine has them (cpuidle driver {driver})")
        }
    }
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
    fn sim_cpu_holds_nothing_when_its_setting_is_in_force_and_falls_back_when_not() {
        let dir = tempfile::tempdir().unwrap();
        let device = dir.path().join("cpu_dma_latency");
        std::fs::write(&device, b"").unwrap();
        let latency = dir.path().join(resume_latency_path(1));
        std::fs::create_dir_all(latency.parent().unwrap()).unwrap();
        let halt = dir.path().join(HALT_POLL_NS);
        std::fs::create_dir_all(halt.parent().unwrap()).unwrap();
        std::fs::write(&halt, "200000\n").unwrap();
        let driver = dir.path().join(CPUIDLE_DRIVER);
        std::fs::create_dir_all(driver.parent().unwrap()).unwrap();
        std::fs::write(&driver, "haltpoll\n").unwrap();
        let root = SysRoot::at(dir.path());
        let cfg = crate::RtConfig {
            idle_poll: IdlePoll::SimCpu,
            ..crate::RtConfig::default()
        };

        std::fs::write(&latency, "n/a\n").unwrap();
        let (grant, held) = hold_on(&cfg, Some(1), &root, &device);
        assert!(grant.granted && held.is_none(), "{grant:?}");
        assert!(grant.detail.contains("cpu 1"), "{}", grant.detail);
        assert!(grant.detail.contains("200000 ns"), "{}", grant.detail);
        assert_eq!(std::fs::read(&device).unwrap(), b"", "no global request");
        // Another driver: haltpoll's parameter says nothing about how the others wait.
        std::fs::write(&driver, "acpi_idle\n").unwrap();
        let (grant, _) = hold_on(&cfg, Some(1), &root, &device);
        assert!(
            grant.detail.contains("cpuidle driver acpi_idle"),
            "{}",
            grant.detail
        );

        // Not tuned (or not pinned): every CPU polls, and the grant says why.
        std::fs::write(&latency, "0\n").unwrap();
        for cpu in [Some(1), None] {
            let (grant, held) = hold_on(&cfg, cpu, &root, &device);
            assert!(grant.granted && held.is_some(), "{grant:?}");
            assert!(
                grant.detail.starts_with("sim_cpu not in force"),
                "{}",
                grant.detail
            );
            assert_eq!(std::fs::read(&device).unwrap(), 0i32.to_ne_bytes());
            std::fs::write(&device, b"").unwrap();
        }

        let off = crate::RtConfig {
            idle_poll: IdlePoll::Off,
            ..crate::RtConfig::default()
        };
        let (grant, held) = hold_on(&off, Some(1), &root, &device);
        assert!(!grant.requested && held.is_none());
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
