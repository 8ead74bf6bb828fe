//! What machine a run was timed on: the figures mean nothing without it.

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
}

fn read_trim(path: &str) -> Option<String> {
    std::fs::read_to_string(path)
        .ok()
        .map(|s| s.trim().to_string())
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
        let mode = debugfs_preempt.and_then(|s| {
            let start = s.find('(')?;
            let end = s[start..].find(')')? + start;
            Some(s[start + 1..end].to_string())
        });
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

fn cpu_model(cpuinfo: &str) -> String {
    cpuinfo
        .lines()
        .find_map(|l| {
            let (k, v) = l.split_once(':')?;
            (k.trim() == "model name").then(|| v.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into())
}

impl MachineInfo {
    pub fn detect() -> Self {
        let (kernel, kernel_version) = uname();
        let preemption = preemption_model(
            read_trim("/sys/kernel/realtime").as_deref(),
            read_trim("/sys/kernel/debug/sched/preempt").as_deref(),
            &kernel_version,
        );
        // SAFETY: sysconf takes a constant name and returns a number.
        let online = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) };
        MachineInfo {
            kernel,
            kernel_version,
            preemption,
            cpu_model: cpu_model(&std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default()),
            cpus_online: usize::try_from(online).unwrap_or(0),
            cpus_allowed: crate::sched::allowed_cpus(),
            clocksource: read_trim(
                "/sys/devices/system/clocksource/clocksource0/current_clocksource",
            )
            .unwrap_or_else(|| "unknown".into()),
            sched_rt_runtime_us: read_trim("/proc/sys/kernel/sched_rt_runtime_us")
                .and_then(|s| s.parse().ok()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
