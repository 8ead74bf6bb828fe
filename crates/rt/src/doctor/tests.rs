//! The checks on hand-made /proc and /sys trees and hand-made facts.

use super::checks::{self, LoopPlan, Status};
use super::facts::{Facts, IdleState, Permissions};
use super::*;
use std::path::Path;

fn put(root: &Path, rel: &str, text: &str) {
    let p = root.join(rel);
    std::fs::create_dir_all(p.parent().unwrap()).unwrap();
    std::fs::write(p, text).unwrap();
}

/// The development VM as its files show it.
fn vm_tree() -> tempfile::TempDir {
    let d = tempfile::tempdir().unwrap();
    let r = d.path();
    put(r, "proc/sys/kernel/osrelease", "6.18.44\n");
    put(r, "proc/sys/kernel/version", "#1 SMP PREEMPT_DYNAMIC @0\n");
    put(
        r,
        "proc/cmdline",
        "quiet panic=1 -- --init-arg isolcpus=1\n",
    );
    put(r, "proc/sys/kernel/sched_rt_runtime_us", "950000\n");
    put(r, "proc/sys/kernel/sched_rt_period_us", "1000000\n");
    put(r, "sys/devices/system/cpu/isolated", "\n");
    put(
        r,
        "sys/devices/system/cpu/cpuidle/current_driver",
        "haltpoll\n",
    );
    for (i, (n, l)) in [("POLL", "0"), ("haltpoll idle", "1")].iter().enumerate() {
        let s = format!("sys/devices/system/cpu/cpu1/cpuidle/state{i}");
        put(r, &format!("{s}/name"), n);
        put(r, &format!("{s}/latency"), l);
        put(r, &format!("{s}/disable"), "0");
    }
    put(
        r,
        "sys/devices/system/cpu/cpu1/topology/thread_siblings_list",
        "1\n",
    );
    put(
        r,
        "proc/interrupts",
        "           CPU0       CPU1\n 36:          0      35805 PCI-MSIX 1-edge virtio1-req.0\n LOC: 1 2 Local timer interrupts\n",
    );
    put(r, "proc/irq/36/smp_affinity_list", "0-1\n");
    put(
        r,
        "proc/cpuinfo",
        "model name\t: Xeon\nflags\t\t: fpu hypervisor\n",
    );
    put(
        r,
        "proc/stat",
        "cpu  1 2 3 4 5 6 7 800\ncpu0 1 2 3 4 5 6 7 300\ncpu1 1 2 3 4 5 6 7 500\n",
    );
    put(r, "proc/self/status", "CapEff:\t000001ffffffffff\n");
    put(
        r,
        "sys/devices/system/clocksource/clocksource0/current_clocksource",
        "tsc\n",
    );
    // An RT thread of another process allowed on cpu 1 at priority 90, and migration/1.
    let stat = |comm: &str, prio: u32| {
        let mut f: Vec<String> = (3..=52).map(|i| i.to_string()).collect();
        f[0] = "S".into();
        f[39 - 3] = "1".into();
        f[40 - 3] = prio.to_string();
        f[41 - 3] = "1".into();
        format!("77 ({comm}) {}", f.join(" "))
    };
    put(r, "proc/77/task/77/stat", &stat("irq-pump", 90));
    put(r, "proc/77/task/77/status", "Cpus_allowed_list:\t0-1\n");
    put(r, "proc/18/task/18/stat", &stat("migration/1", 99));
    put(r, "proc/18/task/18/status", "Cpus_allowed_list:\t1\n");
    d
}

fn plan(spin_share: f64) -> LoopPlan {
    LoopPlan {
        rate_hz: 10_000,
        priority: 80,
        spin_share,
    }
}

fn by_id<'a>(v: &'a [checks::Check], id: &str) -> &'a checks::Check {
    v.iter()
        .find(|c| c.id == id)
        .unwrap_or_else(|| panic!("no {id} in {v:?}"))
}

#[test]
fn facts_come_from_the_tree_under_the_root() {
    let d = vm_tree();
    let f = Facts::gather(&SysRoot::at(d.path()), 1);
    assert_eq!(f.preemption, "PREEMPT_DYNAMIC");
    assert_eq!(f.kernel, "6.18.44");
    assert!(
        f.isolcpus.is_empty(),
        "init's arguments are not the kernel's"
    );
    assert_eq!(f.sched_rt_runtime_us, Some(950_000));
    assert_eq!(f.governor, None);
    assert_eq!(f.idle_states.len(), 2);
    assert!(f.smt_siblings.is_empty());
    assert_eq!(f.irqs.len(), 1);
    assert_eq!(f.irqs[0].1, "0-1");
    assert!(f.hypervisor);
    assert_eq!(f.steal_s, Some(5.0));
    assert_eq!(
        f.rt_threads.len(),
        1,
        "migration/1 is not counted: {:?}",
        f.rt_threads
    );
    assert_eq!(f.rt_threads[0].sched.comm, "irq-pump");
    assert!(f.permissions.cap_eff.is_some());
}

#[test]
fn the_vm_gets_the_rows_a_tcu_engineer_would_expect() {
    let d = vm_tree();
    let f = Facts::gather(&SysRoot::at(d.path()), 1);
    let v = checks::all(&f, &plan(1.0));
    assert_eq!(by_id(&v, "preemption").status, Status::Warn);
    let iso = by_id(&v, "isolation");
    assert_eq!(iso.status, Status::Warn);
    assert!(
        iso.fix.contains("isolcpus=1 nohz_full=1 rcu_nocbs=1"),
        "{}",
        iso.fix
    );
    // Pure spin under throttling: a fail with the sysctl as the fix.
    let thr = by_id(&v, "rt_throttling");
    assert_eq!(thr.status, Status::Fail);
    assert!(thr.fix.contains("sched_rt_runtime_us=-1"));
    assert_eq!(by_id(&v, "governor").status, Status::Info);
    assert_eq!(by_id(&v, "cstates").status, Status::Ok);
    assert_eq!(by_id(&v, "smt").status, Status::Ok);
    let irq = by_id(&v, "irqs");
    assert_eq!(irq.status, Status::Warn);
    assert!(irq.figure.contains("virtio1-req.0 35805"), "{}", irq.figure);
    assert_eq!(by_id(&v, "rt_threads").status, Status::Warn);
    assert_eq!(by_id(&v, "hypervisor").status, Status::Warn);
    assert!(by_id(&v, "hypervisor").figure.contains("5.0 s"));
    assert_eq!(by_id(&v, "clocksource").status, Status::Ok);
    // Half a period of sleep: throttling is harmless.
    let v = checks::all(&f, &plan(0.5));
    assert_eq!(by_id(&v, "rt_throttling").status, Status::Ok);
}

#[test]
fn idle_polling_is_checked_where_the_loop_sleeps() {
    let d = vm_tree();
    put(
        d.path(),
        "sys/module/haltpoll/parameters/guest_halt_poll_ns",
        "0\n",
    );
    let f = Facts::gather(&SysRoot::at(d.path()), 1);
    assert_eq!(f.guest_halt_poll_ns, Some(0));
    assert!(
        !f.may_request_idle_poll,
        "no dev/cpu_dma_latency in the tree"
    );
    let c = checks::idle_poll(&f, &plan(0.5));
    assert_eq!(c.status, Status::Warn);
    assert!(
        c.figure.contains("haltpoll, guest_halt_poll_ns 0"),
        "{}",
        c.figure
    );
    assert!(c.fix.contains("root"), "{}", c.fix);
    // A loop that never sleeps never idles its CPU.
    assert_eq!(checks::idle_poll(&f, &plan(1.0)).status, Status::Info);
    // Where the device may be opened, the run holds the request itself.
    put(d.path(), "dev/cpu_dma_latency", "");
    let f = Facts::gather(&SysRoot::at(d.path()), 1);
    assert!(f.may_request_idle_poll);
    assert_eq!(checks::idle_poll(&f, &plan(0.5)).status, Status::Ok);
}

#[test]
fn a_tuned_bench_pc_passes_every_check() {
    let f = Facts {
        cpu: 3,
        preemption: "PREEMPT_RT".into(),
        kernel: "6.12-rt".into(),
        isolcpus: vec![3],
        nohz_full: vec![3],
        rcu_nocbs: vec![3],
        sched_rt_runtime_us: Some(-1),
        sched_rt_period_us: Some(1_000_000),
        governor: Some("performance".into()),
        available_governors: vec!["performance".into()],
        idle_driver: Some("intel_idle".into()),
        idle_states: vec![IdleState {
            name: "C6".into(),
            latency_us: 133,
            disabled: true,
        }],
        smt_siblings: vec![],
        irqs: vec![],
        permissions: Permissions {
            euid: 1000,
            cap_eff: Some(0),
            rlimit_rtprio: Some(99),
            rlimit_memlock: None,
        },
        hypervisor: false,
        hypervisor_type: None,
        steal_s: Some(0.0),
        clocksource: "tsc".into(),
        rt_threads: vec![],
        guest_halt_poll_ns: None,
        may_request_idle_poll: true,
    };
    let v = checks::all(&f, &plan(1.0));
    assert!(
        v.iter().all(|c| c.status == Status::Ok && c.fix.is_empty()),
        "{v:#?}"
    );
    // An enabled deep C-state matters to a loop that sleeps, not to one that spins.
    let mut g = f.clone();
    g.idle_states[0].disabled = false;
    assert_eq!(checks::cstates(&g, &plan(0.5)).status, Status::Warn);
    assert!(checks::cstates(&g, &plan(0.5))
        .fix
        .contains("cpu3/cpuidle/state0/disable"));
    assert_eq!(checks::cstates(&g, &plan(1.0)).status, Status::Info);
    // No rtprio limit and no capability: FIFO refused, with the fix.
    let mut g = f.clone();
    g.permissions.rlimit_rtprio = Some(0);
    g.permissions.rlimit_memlock = Some(64 << 10);
    let p = checks::permissions(&g, &plan(1.0));
    assert!(p.iter().all(|c| c.status == Status::Fail), "{p:?}");
    assert!(p[0].fix.contains("setcap") && p[1].fix.contains("ulimit -l"));
    // An SMT sibling and a slow governor.
    let mut g = f;
    g.smt_siblings = vec![7];
    g.governor = Some("powersave".into());
    assert!(checks::smt(&g).fix.contains("cpu 7"));
    assert!(checks::governor(&g).fix.contains("--tune"));
}

fn probe(rate: u32, max_lag_us: f64, exec_p99_us: f64, realtime: bool) -> Probe {
    Probe {
        rate_hz: rate,
        duration_s: 5.0,
        scheduler: crate::config::Scheduler::Fifo,
        spin_margin_us: 50.0,
        ticks: 50_000,
        deadline_misses: 10,
        miss_rate: 2e-4,
        wake_p99_us: 3.0,
        wake_p999_us: 40.0,
        wake_max_us: max_lag_us,
        exec_p50_us: 8.0,
        exec_p99_us,
        max_lag_us,
        stalls: StallCounts::default(),
        realtime,
        mlockall: true,
        cpu: Some(1),
        longest_stall: None,
        warnings: vec![],
    }
}

/// BENCH_ClutchFb as the reference TCU supervises it: 2 ms cycle, 6 ms timeout.
fn clutch_fb() -> TcuLimit {
    TcuLimit {
        message: "BENCH_ClutchFb".into(),
        timeout_us: 6_000.0,
        cycle_us: 2_000.0,
        tolerated_lag_us: 4_000.0,
    }
}

#[test]
fn the_verdict_names_the_stall_against_what_the_tcu_tolerates() {
    let l = clutch_fb();
    let v = [
        judge(&probe(10_000, 7_800.0, 14.0, true), Some(&l)),
        judge(&probe(1000, 900.0, 14.0, true), Some(&l)),
    ];
    assert_eq!(
        verdict_line(&v),
        "holds 10 kHz: no; longest stall 7.8 ms >= the 4 ms the TCU tolerates (BENCH_ClutchFb: 6 ms timeout less its 2 ms cycle); holds 1 kHz: yes (longest stall 0.90 ms < the 4 ms the TCU tolerates (BENCH_ClutchFb: 6 ms timeout less its 2 ms cycle), misses 2.0e-4)"
    );
    // Between the tolerated lag and the timeout: the run's stall detector calls this a
    // bench fault, so the doctor must not say the rate holds.
    let between = judge(&probe(10_000, 4_500.0, 14.0, true), Some(&l));
    assert!(!between.holds, "{}", between.reason);
    assert!(judge(&probe(10_000, 3_999.0, 14.0, true), Some(&l)).holds);
    assert!(
        !judge(&probe(10_000, 4_000.0, 14.0, true), Some(&l)).holds,
        "at the limit"
    );
    let l = &l;
    // A tick that does not fit its period cannot hold the rate, whatever the stalls.
    let slow = judge(&probe(10_000, 300.0, 140.0, true), Some(l));
    assert!(
        !slow.holds && slow.reason.contains("140 us > the 100 us period"),
        "{}",
        slow.reason
    );
    // Without real-time scheduling there is nothing to judge.
    assert!(!judge(&probe(10_000, 0.0, 5.0, false), Some(l)).holds);
    assert_eq!(rate_label(2500), "2.5 kHz");
    assert_eq!(rate_label(500), "500 Hz");
}

#[test]
fn a_run_warns_in_one_line_naming_the_failed_checks() {
    let d = vm_tree();
    let f = Facts::gather(&SysRoot::at(d.path()), 1);
    let mc = MachineCheck {
        cpu: 1,
        rate_hz: 10_000,
        checks: checks::all(&f, &plan(1.0)),
    };
    let line = mc.warning_line().expect("unfit");
    assert!(!line.contains('\n'));
    assert!(
        line.starts_with("warning: this machine is not fit for 10 kHz real time (rt_throttling, "),
        "{line}"
    );
    assert!(line.contains("dct-bench doctor"));
    let fit = MachineCheck {
        checks: vec![],
        ..mc
    };
    assert_eq!(fit.warning_line(), None);
}
