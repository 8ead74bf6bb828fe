//! Where /proc and /sys are: the real root for runs, a hand-made directory for tests. Every
//! machine fact and every tuning change goes through a [`SysRoot`], so the checks and the
//! restore logic are tested on fake files and never touch the machine they run on.

use std::path::{Path, PathBuf};

/// The root directory under which `proc/...` and `sys/...` are read and written.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SysRoot {
    root: PathBuf,
}

impl SysRoot {
    /// The machine's own /proc and /sys.
    pub fn system() -> Self {
        SysRoot {
            root: PathBuf::from("/"),
        }
    }

    /// A directory that stands for `/` (tests: a fake procfs / sysfs tree).
    pub fn at(root: impl Into<PathBuf>) -> Self {
        SysRoot { root: root.into() }
    }

    /// True for [`SysRoot::system`].
    pub fn is_system(&self) -> bool {
        self.root == Path::new("/")
    }

    /// The full path of `rel` (e.g. `"proc/sys/kernel/sched_rt_runtime_us"`).
    pub fn path(&self, rel: &str) -> PathBuf {
        self.root.join(rel.trim_start_matches('/'))
    }

    /// The file's text, trimmed; None when it is missing or unreadable.
    pub fn read(&self, rel: &str) -> Option<String> {
        std::fs::read_to_string(self.path(rel))
            .ok()
            .map(|s| s.trim().to_string())
    }

    /// The file's text as it is (for multi-line tables such as /proc/interrupts).
    pub fn read_raw(&self, rel: &str) -> Option<String> {
        std::fs::read_to_string(self.path(rel)).ok()
    }

    /// The file parsed as one number.
    pub fn read_i64(&self, rel: &str) -> Option<i64> {
        self.read(rel)?.parse().ok()
    }

    /// Write `value` (a sysctl or sysfs knob: one write, no create).
    pub fn write(&self, rel: &str, value: &str) -> std::io::Result<()> {
        use std::io::Write;
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .truncate(true)
            .open(self.path(rel))?;
        f.write_all(value.as_bytes())
    }

    /// Names in a directory (e.g. the IRQ numbers under proc/irq), sorted; empty if absent.
    pub fn list(&self, rel: &str) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(self.path(rel))
            .map(|d| {
                d.filter_map(|e| e.ok())
                    .map(|e| e.file_name().to_string_lossy().into_owned())
                    .collect()
            })
            .unwrap_or_default();
        v.sort();
        v
    }
}
