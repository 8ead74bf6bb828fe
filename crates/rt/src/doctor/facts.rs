//! The machine facts the doctor judges, gathered from /proc and /sys under a [`SysRoot`]
//! (and, for the process's own limits, from the kernel). Reading them takes milliseconds:
//! `dct-bench run` gathers them at start.

use serde::{Deserialize, Serialize};

use crate::machine::parse::{self, IrqCount, TaskSched};
use crate::machine::{self, SysRoot};

/// One cpuidle state of the candidate CPU.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct IdleState {
    pub name: String,
    /// Exit latency, us (what a wake-up from it costs).
    pub latency_us: u64,
    pub disabled: bool,
}

/// A real-time thread of another process that may run on the candidate CPU.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RtThread {
    pub pid: u32,
    pub tid: u32,
    #[serde(flatten)]
    pub sched: TaskSched,
}

/// The process's own real-time permissions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Permissions {
    pub euid: u32,
    /// CapEff of this process, None when unreadable.
    pub cap_eff: Option<u64>,
    /// RLIMIT_RTPRIO soft limit (None = unlimited).
    pub rlimit_rtprio: Option<u64>,
    /// RLIMIT_MEMLOCK soft limit, bytes (None = unlimited).
    pub rlimit_memlock: Option<u64>,
}

impl Permissions {
    fn has_cap(&self, cap: u32) -> bool {
        match self.cap_eff {
            Some(c) => c & (1u64 << cap) != 0,
            // No status file: root has every capability unless a container took them.
            None => self.euid == 0,
        }
    }

    /// SCHED_FIFO at `priority` will be granted.
    pub fn may_fifo(&self, priority: u8) -> bool {
        self.has_cap(parse::CAP_SYS_NICE)
            || self.rlimit_rtprio.is_none_or(|l| l >= u64::from(priority))
    }

    /// mlockall(MCL_CURRENT | MCL_FUTURE) of a whole run (~100 MB) will be granted.
    pub fn may_mlockall(&self) -> bool {
        const RUN_BYTES: u64 = 256 << 20;
        self.has_cap(parse::CAP_IPC_LOCK) || self.rlimit_memlock.is_none_or(|l| l >= RUN_BYTES)
    }
}

/// Everything the cheap checks look at.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Facts {
    /// The CPU the sim thread would take.
    pub cpu: usize,
    pub preemption: String,
    pub kernel: String,
    pub isolcpus: Vec<usize>,
    pub nohz_full: Vec<usize>,
    pub rcu_nocbs: Vec<usize>,
    pub sched_rt_runtime_us: Option<i64>,
    pub sched_rt_period_us: Option<i64>,
    /// scaling_governor of the CPU; None without cpufreq (common in VMs).
    pub governor: Option<String>,
    pub available_governors: Vec<String>,
    pub idle_driver: Option<String>,
    pub idle_states: Vec<IdleState>,
    /// The haltpoll driver's `guest_halt_poll_ns` (how long an idle vCPU polls before it
    /// halts), when the module is there.
    #[serde(default)]
    pub guest_halt_poll_ns: Option<u64>,
    /// Whether this process may hold a PM QoS request on `/dev/cpu_dma_latency` (the run's
    /// `idle_poll`).
    #[serde(default)]
    pub may_request_idle_poll: bool,
    /// The other hardware threads of the CPU's core.
    pub smt_siblings: Vec<usize>,
    /// Numbered device IRQs that fired on the CPU, with their affinity list.
    pub irqs: Vec<(IrqCount, String)>,
    pub permissions: Permissions,
    /// `hypervisor` in the CPU flags.
    pub hypervisor: bool,
    /// /sys/hypervisor/type when the guest says (xen ...).
    pub hypervisor_type: Option<String>,
    /// Steal time of the CPU since boot, s.
    pub steal_s: Option<f64>,
    pub clocksource: String,
    /// Real-time threads of other processes allowed on the CPU.
    pub rt_threads: Vec<RtThread>,
}

/// Kernel threads that run on every CPU at the top priority, briefly (CPU stopper work,
/// hotplug): always there, never a reason a loop misses by milliseconds.
fn is_per_cpu_kernel_helper(comm: &str) -> bool {
    ["migration/", "cpuhp/", "idle_inject/", "watchdog/"]
        .iter()
        .any(|p| comm.starts_with(p))
}

fn idle_states(root: &SysRoot, cpu: usize) -> Vec<IdleState> {
    let dir = format!("sys/devices/system/cpu/cpu{cpu}/cpuidle");
    root.list(&dir)
        .into_iter()
        .filter(|s| s.starts_with("state"))
        .filter_map(|s| {
            Some(IdleState {
                name: root.read(&format!("{dir}/{s}/name"))?,
                latency_us: root.read(&format!("{dir}/{s}/latency"))?.parse().ok()?,
                disabled: root.read(&format!("{dir}/{s}/disable")).as_deref() == Some("1"),
            })
        })
        .collect()
}

fn irqs_on(root: &SysRoot, cpu: usize) -> Vec<(IrqCount, String)> {
    let text = root.read_raw("proc/interrupts").unwrap_or_default();
    parse::interrupts_on_cpu(&text, cpu)
        .into_iter()
        .filter(IrqCount::is_numbered)
        .map(|i| {
            let aff = root
                .read(&format!("proc/irq/{}/smp_affinity_list", i.irq))
                .unwrap_or_default();
            (i, aff)
        })
        .collect()
}

/// Real-time threads of other processes whose affinity includes `cpu`.
pub fn rt_threads_on(root: &SysRoot, cpu: usize, own_pid: u32) -> Vec<RtThread> {
    let mut out = Vec::new();
    for pid in root.list("proc") {
        let Ok(p) = pid.parse::<u32>() else { continue };
        if p == own_pid {
            continue;
        }
        for tid in root.list(&format!("proc/{pid}/task")) {
            let base = format!("proc/{pid}/task/{tid}");
            let Some(sched) = root
                .read(&format!("{base}/stat"))
                .and_then(|s| parse::task_stat(&s))
            else {
                continue;
            };
            if !sched.is_realtime() || is_per_cpu_kernel_helper(&sched.comm) {
                continue;
            }
            let allowed = root
                .read(&format!("{base}/status"))
                .and_then(|s| {
                    s.lines()
                        .find_map(|l| l.strip_prefix("Cpus_allowed_list:").map(parse::cpu_list))
                })
                .unwrap_or_default();
            if allowed.contains(&cpu) {
                out.push(RtThread {
                    pid: p,
                    tid: tid.parse().unwrap_or(0),
                    sched,
                });
            }
        }
    }
    out
}

/// This process's euid and real-time rlimits (from the kernel; capabilities from `root`).
pub fn permissions(root: &SysRoot) -> Permissions {
    Permissions {
        euid: crate::sys::effective_uid(),
        cap_eff: root
            .read_raw("proc/self/status")
            .and_then(|s| parse::cap_eff(&s)),
        rlimit_rtprio: crate::sys::soft_rlimit(crate::sys::Rlimit::Rtprio),
        rlimit_memlock: crate::sys::soft_rlimit(crate::sys::Rlimit::Memlock),
    }
}

impl Facts {
    /// Reads the facts for candidate `cpu` under `root`.
    pub fn gather(root: &SysRoot, cpu: usize) -> Facts {
        let (kernel, version) = machine::kernel_release_and_version(root);
        let cmdline = root.read("proc/cmdline").unwrap_or_default();
        let sysfs_or_cmdline = |file: &str, key: &str| {
            let v = root
                .read(&format!("sys/devices/system/cpu/{file}"))
                .map(|s| parse::cpu_list(&s))
                .unwrap_or_default();
            if v.is_empty() {
                parse::cmdline_cpus(&cmdline, key)
            } else {
                v
            }
        };
        let cpufreq = format!("sys/devices/system/cpu/cpu{cpu}/cpufreq");
        let steal = root
            .read_raw("proc/stat")
            .and_then(|s| parse::cpu_times(&s, Some(cpu)))
            .map(|t| t.steal as f64 / parse::USER_HZ as f64);
        let siblings = root
            .read(&format!(
                "sys/devices/system/cpu/cpu{cpu}/topology/thread_siblings_list"
            ))
            .map(|s| parse::cpu_list(&s))
            .unwrap_or_default();
        Facts {
            cpu,
            preemption: machine::detect_preemption(root, &version),
            kernel,
            isolcpus: sysfs_or_cmdline("isolated", "isolcpus"),
            nohz_full: sysfs_or_cmdline("nohz_full", "nohz_full"),
            rcu_nocbs: parse::cmdline_cpus(&cmdline, "rcu_nocbs"),
            sched_rt_runtime_us: root.read_i64(machine::RT_RUNTIME),
            sched_rt_period_us: root.read_i64(machine::RT_PERIOD),
            governor: root.read(&format!("{cpufreq}/scaling_governor")),
            available_governors: root
                .read(&format!("{cpufreq}/scaling_available_governors"))
                .map(|s| s.split_whitespace().map(String::from).collect())
                .unwrap_or_default(),
            idle_driver: root.read(crate::idle_poll::CPUIDLE_DRIVER),
            idle_states: idle_states(root, cpu),
            guest_halt_poll_ns: root
                .read(crate::idle_poll::HALT_POLL_NS)
                .and_then(|s| s.parse().ok()),
            // Opening it is a request only while it is open: closed again at once.
            may_request_idle_poll: std::fs::OpenOptions::new()
                .write(true)
                .open(root.path("dev/cpu_dma_latency"))
                .is_ok(),
            smt_siblings: siblings.into_iter().filter(|&c| c != cpu).collect(),
            irqs: irqs_on(root, cpu),
            permissions: permissions(root),
            hypervisor: root
                .read_raw("proc/cpuinfo")
                .is_some_and(|s| parse::cpuinfo_hypervisor(&s)),
            hypervisor_type: root.read("sys/hypervisor/type"),
            steal_s: steal,
            clocksource: root
                .read("sys/devices/system/clocksource/clocksource0/current_clocksource")
                .unwrap_or_else(|| "unknown".into()),
            rt_threads: rt_threads_on(root, cpu, std::process::id()),
        }
    }
}
