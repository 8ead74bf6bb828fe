//! What machine a run was timed on: the figures mean nothing without it. The pure
//! parsers of /proc and /sys text are in [`parse`]; every file is read through a
//! [`SysRoot`], so tests read hand-made trees.

pub mod parse;
pub mod root;

pub use root::SysRoot;

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct MachineInfo {
    /// `uname -r`.
    pub kernel: String,
    /// `uname -v` (carries PREEMPT_RT / PREEMPT_DYNAMIC and the build date).
    pub kernel_version: String,
    /// PREEMPT_RT, PREEMPT_DYNAMIC (and its current mode when debugfs shows it),
    /// PREEMPT, or "voluntary/none".
    pub preemption: String,
    /// `model name` of /proc/cpuinfo.
    pub cpu_model: String,
    pub cpus_online: usize,
    /// The CPUs this process may use.
    pub cpus_allowed: Vec<usize>,
    /// Current clocksource; `tsc` keeps clock_gettime in the vDSO (no syscall).
    pub clocksource: String,
    /// /proc/sys/kernel/sched_rt_runtime_us: RT tasks are throttled after this much CPU
    /// per second (-1 = never). A spinning SCHED_FIFO loop runs into it.
    pub sched_rt_runtime_us: Option<i64>,
    /// /proc/sys/kernel/sched_rt_period_us: the window of that budget.
    #[serde(default)]
    pub sched_rt_period_us: Option<i64>,
}

fn uname() -> (String, String) {
    // SAFETY: utsname is plain data; uname fills it with NUL-terminated strings.
    unsafe {
        let mut u: libc::utsname = std::mem::zeroed();
        if libc::uname(&mut u) != 0 {
            return ("unknown".into(), "unknown".into());
        }
        let s = |f: &[libc::c_char]| {
            let bytes: Vec<u8> = f
                .iter()
                .take_while(|&&c| c != 0)
                .map(|&c| c as u8)
                .collect();
            String::from_utf8_lossy(&bytes).into_owned()
        };
        (s(&u.release), s(&u.version))
    }
}

/// The preemption model from /sys/kernel/realtime, debugfs and `uname -v`.
pub fn preemption_model(
    realtime_flag: Option<&str>,
    debugfs_preempt: Option<&str>,
    version: &str,
) -> String {
    if realtime_flag == Some("1") || version.contains("PREEMPT_RT") {
        return "PREEMPT_RT".into();
    }
    if version.contains("PREEMPT_DYNAMIC") {
        // debugfs prints e.g. "none voluntary (full) lazy": the bracketed one is current.
        let mode = debugfs_preempt
            .filter(|s| s.contains('('))
            .map(parse::current_choice);
        return match mode {
            Some(m) => format!("PREEMPT_DYNAMIC ({m})"),
            None => "PREEMPT_DYNAMIC".into(),
        };
    }
    if version.contains("PREEMPT") {
        return "PREEMPT".into();
    }
    "voluntary/none".into()
}

pub fn cpu_model(cpuinfo: &str) -> String {
    cpuinfo
        .lines()
        .find_map(|l| {
            let (k, v) = l.split_once(':')?;
            (k.trim() == "model name").then(|| v.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into())
}

/// `uname -r` and `uname -v` from procfs under `root`, else from the uname call.
pub fn kernel_release_and_version(root: &SysRoot) -> (String, String) {
    match (
        root.read("proc/sys/kernel/osrelease"),
        root.read("proc/sys/kernel/version"),
    ) {
        (Some(r), Some(v)) => (r, v),
        _ => uname(),
    }
}

/// The preemption model of the kernel under `root`.
pub fn detect_preemption(root: &SysRoot, kernel_version: &str) -> String {
    preemption_model(
        root.read("sys/kernel/realtime").as_deref(),
        root.read("sys/kernel/debug/sched/preempt").as_deref(),
        kernel_version,
    )
}

impl MachineInfo {
    pub fn detect() -> Self {
        Self::detect_in(&SysRoot::system())
    }

    /// The facts as the files under `root` give them (the CPU counts are this process's).
    pub fn detect_in(root: &SysRoot) -> Self {
        let (kernel, kernel_version) = kernel_release_and_version(root);
        let preemption = detect_preemption(root, &kernel_version);
        // SAFETY: sysconf takes a constant name and returns a number.
        let online = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) };
        MachineInfo {
            kernel,
            kernel_version,
            preemption,
            cpu_model: cpu_model(&root.read_raw("proc/cpuinfo").unwrap_or_default()),
            cpus_online: usize::try_from(online).unwrap_or(0),
            cpus_allowed: crate::sched::process_cpus(),
            clocksource: root
                .read("sys/devices/system/clocksource/clocksource0/current_clocksource")
                .unwrap_or_else(|| "unknown".into()),
            sched_rt_runtime_us: root.read_i64(RT_RUNTIME),
            sched_rt_period_us: root.read_i64(RT_PERIOD),
        }
    }
}

/// The RT throttling budget: RT tasks may run this many us of each period (-1 = always).
pub const RT_RUNTIME: &str = "proc/sys/kernel/sched_rt_runtime_us";
/// The window of that budget, us.
pub const RT_PERIOD: &str = "proc/sys/kernel/sched_rt_period_us";

/// Why a SCHED_FIFO loop that spins `spin_share` of each period (0..1) will be stopped by
/// the kernel's RT throttling, if it will: with `sched_rt_runtime_us` below the RT period
/// (`sched_rt_period_us`, 1 s by default), RT tasks get at most runtime/period of a CPU, and
/// the rest of each second (50 ms by default) they are not run at all: a stall of hundreds
/// of ticks every second. None when the loop leaves enough idle time or throttling is off.
pub fn rt_throttling_warning(
    runtime_us: Option<i64>,
    period_us: Option<i64>,
    spin_share: f64,
) -> Option<String> {
    let runtime = runtime_us?;
    let period = period_us.unwrap_or(1_000_000);
    if runtime < 0 || period <= 0 {
        return None;
    }
    let allowed = runtime as f64 / period as f64;
    // The loop also computes in the part it does not spin: only a margin this close to the
    // whole period is sure to exceed the share; leave 10 % of it for the tick itself.
    (spin_share + 0.1 >= allowed).then(|| {
        format!(
            "RT throttling is on (kernel.sched_rt_runtime_us = {runtime} of {period}): a loop \
             spinning {:.0} % of each period will be stopped for {:.0} ms every {:.1} s; \
             for a dedicated spinning core run `sysctl -w kernel.sched_rt_runtime_us=-1` \
             (scripts/bench-timing does so for its run)",
            spin_share * 100.0,
            (period - runtime) as f64 / 1e3,
            period as f64 / 1e6
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rt_throttling_warns_only_when_the_spin_outlasts_the_rt_share() {
        // Pure spinning against the default 950 ms of 1 s: warned, with the 50 ms stop.
        let w = rt_throttling_warning(Some(950_000), Some(1_000_000), 1.0).expect("warned");
        assert!(
            w.contains("50 ms") && w.contains("sched_rt_runtime_us=-1"),
            "{w}"
        );
        // Half a period of spin leaves the CPU idle half the time: no warning.
        assert_eq!(
            rt_throttling_warning(Some(950_000), Some(1_000_000), 0.5),
            None
        );
        // Throttling off, or the setting unknown: nothing to say.
        assert_eq!(rt_throttling_warning(Some(-1), Some(1_000_000), 1.0), None);
        assert_eq!(rt_throttling_warning(None, None, 1.0), None);
        // A tighter share catches a smaller spin.
        assert!(rt_throttling_warning(Some(500_000), Some(1_000_000), 0.45).is_some());
    }

    #[test]
    fn preemption_model_reads_every_source() {
        assert_eq!(preemption_model(Some("1"), None, "#1 SMP"), "PREEMPT_RT");
        assert_eq!(
            preemption_model(None, None, "#1 SMP PREEMPT_RT Mon"),
            "PREEMPT_RT"
        );
        assert_eq!(
            preemption_model(
                None,
                Some("none voluntary (full) lazy"),
                "#1 SMP PREEMPT_DYNAMIC"
            ),
            "PREEMPT_DYNAMIC (full)"
        );
        assert_eq!(
            preemption_model(Some("0"), None, "#1 SMP PREEMPT_DYNAMIC @0"),
            "PREEMPT_DYNAMIC"
        );
        assert_eq!(
            preemption_model(None, None, "#1 SMP PREEMPT Tue"),
            "PREEMPT"
        );
        assert_eq!(preemption_model(None, None, "#1 SMP Tue"), "voluntary/none");
    }

    #[test]
    fn cpu_model_is_the_first_model_name() {
        let info = "processor\t: 0\nvendor_id\t: X\nmodel name\t: Intel(R) Xeon(R)\nprocessor\t: 1\nmodel name\t: other\n";
        assert_eq!(cpu_model(info), "Intel(R) Xeon(R)");
        assert_eq!(cpu_model(""), "unknown");
    }

    #[test]
    fn detect_fills_the_kernel_fields() {
        let m = MachineInfo::detect();
        assert!(!m.kernel.is_empty() && m.kernel != "unknown", "{m:?}");
        assert!(m.cpus_online >= 1);
    }
}
