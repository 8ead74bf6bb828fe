//! Reversible machine tuning for the length of a run (`dct-bench run --tune`,
//! `dct-bench doctor --apply`): RT throttling off, the `performance` governor on the sim
//! CPU, movable IRQs off it; with `[rt] idle_poll = "sim_cpu"`, the sim CPU alone polls
//! when idle and the others poll briefly before they halt. Every change is written to a
//! state file (the originals) *before* it is made, and undone when the [`Tuning`] is
//! restored or dropped: at the end of the run, on an error return, after Ctrl-C / SIGTERM
//! (they stop the loop, the run returns). A SIGKILL or a crash cannot undo anything: the
//! state file stays, the next `dct-bench run --tune` / `doctor` says so and
//! `dct-bench doctor --restore` puts the originals back. Every path is under a [`SysRoot`],
//! so tests tune a fake tree.

use std::sync::Mutex;

use serde::{Deserialize, Serialize};

use crate::idle_poll::{haltpoll_in_use, resume_latency_path, IdlePoll, HALT_POLL_NS};
use crate::machine::parse::{cpu_list, format_cpu_list};
use crate::machine::{SysRoot, RT_RUNTIME};
use crate::RtConfig;

/// The state file, under the root: /run is a tmpfs, cleared at boot like the settings.
pub const STATE_FILE: &str = "run/dct-bench/tune.json";

/// What a tuning is for: the sim thread's CPU, and how the idle CPUs are to wait.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TuneRequest {
    pub cpu: usize,
    /// `[rt] idle_poll = "sim_cpu"`: the sim CPU's resume latency set to "n/a" and the other
    /// CPUs' halt poll to this many ns. None: idle CPUs are left alone (the run's own
    /// `/dev/cpu_dma_latency` request, which needs no restore, covers `"all"`).
    pub sim_cpu_poll_halt_ns: Option<u64>,
}

impl TuneRequest {
    /// The fixed set of changes for a sim thread on `cpu`.
    pub fn on_cpu(cpu: usize) -> Self {
        TuneRequest {
            cpu,
            sim_cpu_poll_halt_ns: None,
        }
    }

    /// What a run with `cfg` asks of `--tune`. The sim CPU's polling only for a paced run
    /// pinned to that CPU: an unpinned sim thread may run anywhere, so the setting would buy
    /// nothing (the run then holds the 0 us request instead).
    pub fn for_run(cfg: &RtConfig) -> Self {
        let sim_cpu_poll = cfg.idle_poll == IdlePoll::SimCpu && cfg.pin_cpu && !cfg.unpaced;
        TuneRequest {
            cpu: crate::doctor::candidate_cpu(cfg),
            sim_cpu_poll_halt_ns: sim_cpu_poll.then(|| u64::from(cfg.halt_poll_us) * 1000),
        }
    }
}

/// One setting changed for the run.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Change {
    pub what: String,
    /// The file, relative to the root (`proc/sys/kernel/sched_rt_runtime_us`).
    pub path: String,
    pub from: String,
    pub to: String,
    pub applied: bool,
    /// None until a restore was tried.
    pub restored: Option<bool>,
    pub error: Option<String>,
}

/// What `timing.json` `tuning` records.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct TuningRecord {
    /// The process that tuned (a state file whose pid is gone is stale).
    pub pid: u32,
    pub cpu: usize,
    pub state_file: String,
    pub changes: Vec<Change>,
    /// What could not be tuned here, and why ("cpufreq governor: no cpufreq on cpu 1").
    pub not_available: Vec<String>,
    /// Settings a crashed earlier run had left tuned, put back before this one began.
    pub recovered_from_earlier_run: Vec<Change>,
}

impl TuningRecord {
    /// Every applied change was put back.
    pub fn all_restored(&self) -> bool {
        self.changes
            .iter()
            .filter(|c| c.applied)
            .all(|c| c.restored == Some(true))
    }
}

/// Roots with a tuning in force in this process: [`restore_active`] undoes them from paths
/// that exit without unwinding (the hang guard's `process::exit`).
static ACTIVE: Mutex<Vec<SysRoot>> = Mutex::new(Vec::new());

/// The live tuning; restores on drop.
#[derive(Debug)]
pub struct Tuning {
    root: SysRoot,
    record: TuningRecord,
    done: bool,
}

fn save(root: &SysRoot, r: &TuningRecord) -> Result<(), String> {
    let path = root.path(STATE_FILE);
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    }
    let text = serde_json::to_string_pretty(r).map_err(|e| e.to_string())?;
    // Written whole, then renamed: a crash never leaves half a state file.
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, text).map_err(|e| format!("{}: {e}", tmp.display()))?;
    std::fs::rename(&tmp, &path).map_err(|e| format!("{}: {e}", path.display()))
}

/// The state file under `root`, if one is there.
pub fn read_state(root: &SysRoot) -> Result<Option<TuningRecord>, String> {
    match root.read_raw(STATE_FILE) {
        None => Ok(None),
        Some(t) => serde_json::from_str(&t)
            .map(Some)
            .map_err(|e| format!("{}: {e}", root.path(STATE_FILE).display())),
    }
}

/// Puts every setting of `changes` back where the file differs from its original.
fn put_back(root: &SysRoot, changes: &mut [Change]) {
    for c in changes.iter_mut().filter(|c| c.applied) {
        let now = root.read(&c.path);
        if now.as_deref() == Some(c.from.as_str()) {
            c.restored = Some(true);
            continue;
        }
        match root.write(&c.path, &c.from) {
            Ok(()) => c.restored = Some(true),
            Err(e) => {
                c.restored = Some(false);
                c.error = Some(format!("restore failed: {e}"));
            }
        }
    }
}

/// `dct-bench doctor --restore`: puts back what a state file under `root` records and
/// removes it. Refuses while the process that wrote it is still alive.
pub fn restore_from_state(root: &SysRoot) -> Result<Option<TuningRecord>, String> {
    let Some(mut r) = read_state(root)? else {
        return Ok(None);
    };
    if r.pid != std::process::id() && root.path(&format!("proc/{}", r.pid)).exists() {
        return Err(format!(
            "the tuned run (pid {}) is still running: it restores the settings when it ends",
            r.pid
        ));
    }
    // Everything in the file may have been applied before the crash.
    for c in r.changes.iter_mut() {
        c.applied = true;
    }
    put_back(root, &mut r.changes);
    if r.all_restored() {
        let _ = std::fs::remove_file(root.path(STATE_FILE));
    } else {
        save(root, &r)?;
    }
    Ok(Some(r))
}

/// The record of [`crate::sched::keep_off_sim_cpu`] (done for every pinned run, undone when
/// the run's threads are gone) for `timing.json` `tuning`.
pub fn threads_change(from: &[usize], to: &[usize]) -> Change {
    Change {
        what: "the run's other threads off the sim CPU".into(),
        path: "sched_setaffinity of the run's threads".into(),
        from: format_cpu_list(from),
        to: format_cpu_list(to),
        applied: true,
        restored: Some(true),
        error: None,
    }
}

/// Undoes every tuning of this process (for exits that skip destructors).
pub fn restore_active() {
    let roots: Vec<SysRoot> = ACTIVE.lock().map(|v| v.clone()).unwrap_or_default();
    for root in roots {
        let _ = restore_from_state(&root);
    }
}

impl Tuning {
    /// Tunes the machine under `root` for `req`. Never fails: what cannot be done is
    /// recorded (`not_available`, or a change with `applied: false` and its error).
    /// Refuses (Err) only while another tuned run is alive, whose originals it would lose.
    pub fn apply(root: &SysRoot, req: &TuneRequest) -> Result<Tuning, String> {
        let cpu = req.cpu;
        let recovered = match restore_from_state(root)? {
            Some(r) => {
                tracing::warn!(
                    "a tuned run (pid {}) ended without restoring: its settings were put back first",
                    r.pid
                );
                r.changes
            }
            None => Vec::new(),
        };
        let mut t = Tuning {
            root: root.clone(),
            record: TuningRecord {
                pid: std::process::id(),
                cpu,
                state_file: root.path(STATE_FILE).display().to_string(),
                recovered_from_earlier_run: recovered,
                ..TuningRecord::default()
            },
            done: false,
        };
        if let Ok(mut a) = ACTIVE.lock() {
            a.push(root.clone());
        }
        t.set("RT throttling off", RT_RUNTIME, |_| Some("-1".into()));
        // Since Linux 6.12 the fair server (a deadline server for CFS tasks, 50 ms of each
        // second by default) also stops a spinning RT loop when normal tasks wait on its CPU.
        let fair = format!("sys/kernel/debug/sched/fair_server/cpu{cpu}/runtime");
        if root.read(&fair).is_some() {
            t.set("fair server off on the sim CPU", &fair, |_| {
                Some("0".into())
            });
        } else {
            t.record.not_available.push(format!(
                "fair server off: {} not readable (debugfs not mounted or not permitted)",
                root.path(&fair).display()
            ));
        }
        let gov = format!("sys/devices/system/cpu/cpu{cpu}/cpufreq/scaling_governor");
        let avail = root
            .read(&format!(
                "sys/devices/system/cpu/cpu{cpu}/cpufreq/scaling_available_governors"
            ))
            .unwrap_or_default();
        if root.read(&gov).is_none() {
            t.record
                .not_available
                .push(format!("performance governor: no cpufreq on cpu {cpu}"));
        } else if !avail.split_whitespace().any(|g| g == "performance") {
            t.record.not_available.push(format!(
                "performance governor: cpu {cpu} offers only `{avail}`"
            ));
        } else {
            t.set("performance governor", &gov, |_| Some("performance".into()));
        }
        t.move_irqs(cpu);
        if let Some(halt_ns) = req.sim_cpu_poll_halt_ns {
            t.poll_sim_cpu_only(cpu, halt_ns);
        }
        Ok(t)
    }

    /// `idle_poll = "sim_cpu"`: the sim CPU never halts when idle (no wake-up latency
    /// tolerated there), the others poll up to `halt_ns` before they halt. Why not every CPU
    /// polling: to a host that caps the VM's CPU time a polling vCPU is a busy one
    /// (docs/timing.md, "The 2.7 ms stalls").
    fn poll_sim_cpu_only(&mut self, cpu: usize, halt_ns: u64) {
        self.set(
            "the sim CPU polls when idle",
            &resume_latency_path(cpu),
            |_| Some("n/a".into()),
        );
        match haltpoll_in_use(&self.root) {
            Ok(()) => self.set("the other CPUs poll before they halt", HALT_POLL_NS, |_| {
                Some(halt_ns.to_string())
            }),
            Err(driver) => self.record.not_available.push(format!(
                "the other CPUs' halt poll: the cpuidle driver is {driver}, not haltpoll"
            )),
        }
    }

    /// Records the change (state file first), then writes it. `target` maps the current
    /// value to the wanted one; None or equal = nothing to do.
    fn set(&mut self, what: &str, path: &str, target: impl Fn(&str) -> Option<String>) {
        let Some(from) = self.root.read(path) else {
            self.record.not_available.push(format!(
                "{what}: {} is absent",
                self.root.path(path).display()
            ));
            return;
        };
        let Some(to) = target(&from).filter(|t| *t != from) else {
            return;
        };
        self.record.changes.push(Change {
            what: what.into(),
            path: path.into(),
            from,
            to: to.clone(),
            applied: false,
            restored: None,
            error: None,
        });
        let i = self.record.changes.len() - 1;
        if let Err(e) = save(&self.root, &self.record) {
            self.record.changes[i].error =
                Some(format!("not changed: cannot save the original: {e}"));
            return;
        }
        match self.root.write(path, &to) {
            Ok(()) => self.record.changes[i].applied = true,
            Err(e) => self.record.changes[i].error = Some(format!("not changed: {e}")),
        }
        let _ = save(&self.root, &self.record);
    }

    fn move_irqs(&mut self, cpu: usize) {
        let mut any = false;
        for irq in self.root.list("proc/irq") {
            if irq.parse::<u32>().is_err() {
                continue;
            }
            any = true;
            let path = format!("proc/irq/{irq}/smp_affinity_list");
            let name = self
                .root
                .list(&format!("proc/irq/{irq}"))
                .into_iter()
                .find(|n| self.root.path(&format!("proc/irq/{irq}/{n}")).is_dir())
                .unwrap_or_default();
            self.set(&format!("IRQ {irq} {name} off cpu {cpu}"), &path, |cur| {
                let cpus = cpu_list(cur);
                let rest: Vec<usize> = cpus.iter().copied().filter(|&c| c != cpu).collect();
                (cpus.contains(&cpu) && !rest.is_empty()).then(|| format_cpu_list(&rest))
            });
        }
        if !any {
            self.record
                .not_available
                .push("IRQ affinity: no /proc/irq".into());
        }
    }

    pub fn record(&self) -> &TuningRecord {
        &self.record
    }

    /// Puts everything back (once) and returns the record with the outcome.
    pub fn restore(&mut self) -> TuningRecord {
        if !self.done {
            self.done = true;
            put_back(&self.root, &mut self.record.changes);
            if self.record.all_restored() {
                let _ = std::fs::remove_file(self.root.path(STATE_FILE));
            } else {
                let _ = save(&self.root, &self.record);
                tracing::error!(
                    "some tuned settings could not be restored; see {} and `dct-bench doctor --restore`",
                    self.record.state_file
                );
            }
            if let Ok(mut a) = ACTIVE.lock() {
                a.retain(|r| *r != self.root);
            }
        }
        self.record.clone()
    }
}

impl Drop for Tuning {
    fn drop(&mut self) {
        self.restore();
    }
}

#[cfg(test)]
#[path = "tune_tests.rs"]
mod tests;
