//! The cheap checks: pure functions from [`Facts`] to one [`Check`] row each (the figure,
//! what the bench needs, the fix).

use serde::{Deserialize, Serialize};

use super::facts::Facts;
use crate::machine::parse::format_cpu_list;

/// How a check came out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    Ok,
    /// Not known here (file absent); no judgement.
    Info,
    /// Costs margin; a bench PC should not have it.
    Warn,
    /// Makes deadline misses or stalls likely at this rate.
    Fail,
}

impl Status {
    pub fn label(self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::Info => "info",
            Status::Warn => "WARN",
            Status::Fail => "FAIL",
        }
    }
}

/// One row of the doctor's table.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Check {
    /// Stable key (`preemption`, `rt_throttling`, ...) for scripts.
    pub id: String,
    pub status: Status,
    /// What the machine has.
    pub figure: String,
    /// What the bench needs.
    pub needs: String,
    /// How to get there ("" when nothing is to do).
    pub fix: String,
}

fn row(id: &str, status: Status, figure: String, needs: &str, fix: String) -> Check {
    Check {
        id: id.into(),
        status,
        figure,
        needs: needs.into(),
        fix,
    }
}

/// How the loop will wait, which decides what some facts cost.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopPlan {
    pub rate_hz: u32,
    pub priority: u8,
    /// The share of each period the loop spins (0 = sleeps, 1 = pure spin).
    pub spin_share: f64,
}

pub fn preemption(f: &Facts) -> Check {
    let p = &f.preemption;
    let (status, fix) = if p == "PREEMPT_RT" {
        (Status::Ok, String::new())
    } else if p.starts_with("PREEMPT_DYNAMIC (full)") || p == "PREEMPT" {
        (
            Status::Warn,
            "boot a PREEMPT_RT kernel (Debian: linux-image-rt-amd64)".into(),
        )
    } else {
        (
            Status::Warn,
            "boot a PREEMPT_RT kernel (Debian: linux-image-rt-amd64); at least preempt=full".into(),
        )
    };
    row(
        "preemption",
        status,
        format!("{p} ({})", f.kernel),
        "PREEMPT_RT: kernel sections bounded to tens of us",
        fix,
    )
}

pub fn isolation(f: &Facts) -> Check {
    let c = f.cpu;
    let has = |v: &[usize]| v.contains(&c);
    let list = |v: &[usize]| {
        if v.is_empty() {
            "-".to_string()
        } else {
            format_cpu_list(v)
        }
    };
    let n = [has(&f.isolcpus), has(&f.nohz_full), has(&f.rcu_nocbs)]
        .iter()
        .filter(|&&b| b)
        .count();
    let status = match n {
        3 => Status::Ok,
        _ => Status::Warn,
    };
    row(
        "isolation",
        status,
        format!(
            "cpu {c}: isolcpus {} nohz_full {} rcu_nocbs {}",
            list(&f.isolcpus),
            list(&f.nohz_full),
            list(&f.rcu_nocbs)
        ),
        "the sim CPU in isolcpus, nohz_full and rcu_nocbs (no other tasks, no tick, no RCU callbacks)",
        if n == 3 {
            String::new()
        } else {
            format!("boot with isolcpus={c} nohz_full={c} rcu_nocbs={c}")
        },
    )
}

pub fn rt_throttling(f: &Facts, plan: &LoopPlan) -> Check {
    let needs = "sched_rt_runtime_us = -1 when the loop spins most of each period";
    let Some(rt) = f.sched_rt_runtime_us else {
        return row(
            "rt_throttling",
            Status::Info,
            "sched_rt_runtime_us unreadable".into(),
            needs,
            String::new(),
        );
    };
    let warning =
        crate::machine::rt_throttling_warning(Some(rt), f.sched_rt_period_us, plan.spin_share);
    let period = f.sched_rt_period_us.unwrap_or(1_000_000);
    let (status, figure) = match (rt, &warning) {
        (-1, _) => (Status::Ok, "off (sched_rt_runtime_us = -1)".to_string()),
        (_, Some(_)) => (
            Status::Fail,
            format!(
                "on ({rt} of {period} us): stops a loop spinning {:.0} % of its period for {:.0} ms a second",
                plan.spin_share * 100.0,
                (period - rt) as f64 / 1e3
            ),
        ),
        (_, None) => (
            Status::Ok,
            format!(
                "on ({rt} of {period} us), harmless to a loop spinning {:.0} % of its period",
                plan.spin_share * 100.0
            ),
        ),
    };
    let fix = if status == Status::Fail {
        "sysctl -w kernel.sched_rt_runtime_us=-1, or `dct-bench run --tune` (restored after)".into()
    } else {
        String::new()
    };
    row("rt_throttling", status, figure, needs, fix)
}

pub fn governor(f: &Facts) -> Check {
    let needs = "cpufreq governor `performance` (no frequency ramps under the loop)";
    match &f.governor {
        None => row(
            "governor",
            Status::Info,
            format!(
                "no cpufreq on cpu {} (a VM: the host sets the clock)",
                f.cpu
            ),
            needs,
            String::new(),
        ),
        Some(g) if g == "performance" => {
            row("governor", Status::Ok, g.clone(), needs, String::new())
        }
        Some(g) => row(
            "governor",
            Status::Warn,
            g.clone(),
            needs,
            if f.available_governors.iter().any(|a| a == "performance") {
                "`dct-bench run --tune` (restored after), or cpupower frequency-set -g performance"
                    .into()
            } else {
                "no `performance` governor offered: set the BIOS to maximum performance".into()
            },
        ),
    }
}

/// Exit latency above which an idle state costs a sleeping loop its wake-up margin, us.
pub const DEEP_IDLE_US: u64 = 20;

pub fn cstates(f: &Facts, plan: &LoopPlan) -> Check {
    let needs = "no idle state deeper than 20 us exit latency on the sim CPU";
    if f.idle_states.is_empty() {
        return row(
            "cstates",
            Status::Info,
            format!(
                "no cpuidle states (driver {})",
                f.idle_driver.as_deref().unwrap_or("none")
            ),
            needs,
            String::new(),
        );
    }
    let deep: Vec<_> = f
        .idle_states
        .iter()
        .enumerate()
        .filter(|(_, s)| !s.disabled && s.latency_us > DEEP_IDLE_US)
        .collect();
    let names: Vec<String> = f
        .idle_states
        .iter()
        .map(|s| {
            format!(
                "{} {} us{}",
                s.name,
                s.latency_us,
                if s.disabled { " (off)" } else { "" }
            )
        })
        .collect();
    let figure = format!(
        "{}: {}",
        f.idle_driver.as_deref().unwrap_or("cpuidle"),
        names.join(", ")
    );
    if deep.is_empty() {
        return row("cstates", Status::Ok, figure, needs, String::new());
    }
    // A loop that spins the whole period never idles; one that sleeps pays the exit latency.
    let status = if plan.spin_share >= 1.0 {
        Status::Info
    } else {
        Status::Warn
    };
    let cmds: Vec<String> = deep
        .iter()
        .map(|(i, _)| {
            format!(
                "echo 1 > /sys/devices/system/cpu/cpu{}/cpuidle/state{i}/disable",
                f.cpu
            )
        })
        .collect();
    row("cstates", status, figure, needs, cmds.join("; "))
}

/// Whether the sleep before each release ends on a CPU that polls, not one that halted (on a
/// VM the host then has to give the vCPU its core back first).
pub fn idle_poll(f: &Facts, plan: &LoopPlan) -> Check {
    let needs =
        "idle CPUs that poll while the loop sleeps (the run holds /dev/cpu_dma_latency at 0 us)";
    let halt_poll = f
        .guest_halt_poll_ns
        .map_or(String::new(), |ns| format!(", guest_halt_poll_ns {ns}"));
    let figure = format!(
        "cpuidle {}{halt_poll}; /dev/cpu_dma_latency writable: {}",
        f.idle_driver.as_deref().unwrap_or("none"),
        yes(f.may_request_idle_poll)
    );
    let status = if f.may_request_idle_poll || f.idle_states.is_empty() {
        Status::Ok
    } else if plan.spin_share >= 1.0 {
        // A loop that never sleeps never idles its CPU.
        Status::Info
    } else {
        Status::Warn
    };
    let fix = if status == Status::Warn {
        "run as root (the run then holds the request itself, released when it ends)".into()
    } else {
        String::new()
    };
    row("idle_poll", status, figure, needs, fix)
}

pub fn smt(f: &Facts) -> Check {
    let needs = "no SMT sibling running other work on the sim CPU's core";
    if f.smt_siblings.is_empty() {
        row(
            "smt",
            Status::Ok,
            format!("cpu {} has no SMT sibling", f.cpu),
            needs,
            String::new(),
        )
    } else {
        let s = format_cpu_list(&f.smt_siblings);
        row(
            "smt",
            Status::Warn,
            format!("cpu {} shares its core with cpu {s}", f.cpu),
            needs,
            format!("isolate cpu {s} too (isolcpus), or boot with nosmt"),
        )
    }
}

pub fn irqs(f: &Facts) -> Check {
    let needs = "no device IRQ on the sim CPU";
    if f.irqs.is_empty() {
        return row(
            "irqs",
            Status::Ok,
            format!("no device IRQ has fired on cpu {}", f.cpu),
            needs,
            String::new(),
        );
    }
    let mut top: Vec<_> = f.irqs.iter().collect();
    top.sort_by_key(|t| std::cmp::Reverse(t.0.count));
    let names: Vec<String> = top
        .iter()
        .take(4)
        .map(|(i, aff)| {
            let dev = i.name.split_whitespace().last().unwrap_or("");
            format!("{} {dev} {} (affinity {aff})", i.irq, i.count)
        })
        .collect();
    row(
        "irqs",
        Status::Warn,
        format!(
            "{} device IRQs fired on cpu {}: {}{}",
            f.irqs.len(),
            f.cpu,
            names.join(", "),
            if f.irqs.len() > 4 { ", ..." } else { "" }
        ),
        needs,
        "`dct-bench run --tune` moves the movable ones (restored after); or irqaffinity=<other cpus> at boot"
            .to_string(),
    )
}

pub fn permissions(f: &Facts, plan: &LoopPlan) -> Vec<Check> {
    let p = &f.permissions;
    let who = if p.euid == 0 {
        "root".to_string()
    } else {
        format!("uid {}", p.euid)
    };
    let lim = |l: Option<u64>| l.map_or("unlimited".to_string(), |v| v.to_string());
    let fifo = p.may_fifo(plan.priority);
    let mlock = p.may_mlockall();
    vec![
        row(
            "sched_fifo",
            if fifo { Status::Ok } else { Status::Fail },
            format!(
                "{who}, CAP_SYS_NICE {}, rtprio limit {}",
                yes(p
                    .cap_eff
                    .is_some_and(|c| c & (1 << crate::machine::parse::CAP_SYS_NICE) != 0)),
                lim(p.rlimit_rtprio)
            ),
            "SCHED_FIFO at the sim thread's priority",
            if fifo {
                String::new()
            } else {
                format!(
                    "run as root, or `setcap cap_sys_nice,cap_ipc_lock+ep target/release/dct-bench`, or rtprio {} in /etc/security/limits.conf",
                    plan.priority
                )
            },
        ),
        row(
            "mlockall",
            if mlock { Status::Ok } else { Status::Fail },
            format!(
                "CAP_IPC_LOCK {}, memlock limit {}",
                yes(p
                    .cap_eff
                    .is_some_and(|c| c & (1 << crate::machine::parse::CAP_IPC_LOCK) != 0)),
                lim(p.rlimit_memlock)
            ),
            "mlockall of the whole run (no page fault in a tick)",
            if mlock {
                String::new()
            } else {
                "run as root, or `ulimit -l unlimited` (memlock in /etc/security/limits.conf)"
                    .into()
            },
        ),
    ]
}

fn yes(b: bool) -> &'static str {
    if b {
        "yes"
    } else {
        "no"
    }
}

pub fn hypervisor(f: &Facts) -> Check {
    let needs = "bare metal, or a vCPU the host never takes away (dedicated, no overcommit)";
    let steal = f
        .steal_s
        .map(|s| format!(", steal time on cpu {} so far {s:.1} s", f.cpu))
        .unwrap_or_default();
    if f.hypervisor {
        row(
            "hypervisor",
            Status::Warn,
            format!(
                "virtual machine{}{steal}",
                f.hypervisor_type
                    .as_deref()
                    .map(|t| format!(" ({t})"))
                    .unwrap_or_default()
            ),
            needs,
            "run on bare metal, or pin this vCPU to a dedicated host core".into(),
        )
    } else {
        row(
            "hypervisor",
            Status::Ok,
            format!("bare metal{steal}"),
            needs,
            String::new(),
        )
    }
}

pub fn clocksource(f: &Facts) -> Check {
    let ok = f.clocksource == "tsc";
    row(
        "clocksource",
        if ok { Status::Ok } else { Status::Warn },
        f.clocksource.clone(),
        "tsc (clock_gettime in the vDSO, no system call)",
        if ok {
            String::new()
        } else {
            "boot with clocksource=tsc tsc=reliable if the TSC is invariant".into()
        },
    )
}

pub fn rt_threads(f: &Facts, plan: &LoopPlan) -> Check {
    let needs = "no other real-time thread at or above the sim thread's priority on its CPU";
    let above: Vec<_> = f
        .rt_threads
        .iter()
        .filter(|t| t.sched.policy == 6 || t.sched.rt_priority >= u32::from(plan.priority))
        .collect();
    let names: Vec<String> = f
        .rt_threads
        .iter()
        .take(5)
        .map(|t| format!("{} ({}, prio {})", t.sched.comm, t.tid, t.sched.rt_priority))
        .collect();
    let figure = if f.rt_threads.is_empty() {
        format!("none may run on cpu {}", f.cpu)
    } else {
        format!(
            "{} may run on cpu {}: {}",
            f.rt_threads.len(),
            f.cpu,
            names.join(", ")
        )
    };
    let status = if above.is_empty() {
        Status::Ok
    } else {
        Status::Warn
    };
    row(
        "rt_threads",
        status,
        figure,
        needs,
        if above.is_empty() {
            String::new()
        } else {
            format!(
                "move them off cpu {} (taskset -p) or below priority {}",
                f.cpu, plan.priority
            )
        },
    )
}

/// Every cheap check, in the table's order.
pub fn all(f: &Facts, plan: &LoopPlan) -> Vec<Check> {
    let mut v = vec![
        preemption(f),
        isolation(f),
        rt_throttling(f, plan),
        governor(f),
        cstates(f, plan),
        idle_poll(f, plan),
        smt(f),
        irqs(f),
        rt_threads(f, plan),
    ];
    v.extend(permissions(f, plan));
    v.push(hypervisor(f));
    v.push(clocksource(f));
    v
}
