//! Tuning against a fake /proc and /sys: nothing on the machine is read or changed.

use super::*;
use crate::idle_poll::{IdlePoll, CPUIDLE_DRIVER};
use std::path::Path;

fn put(root: &Path, rel: &str, text: &str) {
    let p = root.join(rel);
    std::fs::create_dir_all(p.parent().unwrap()).unwrap();
    std::fs::write(p, text).unwrap();
}

/// A 2-CPU machine: throttling on, powersave on cpu 1, IRQ 31 on both CPUs, IRQ 36 only
/// on cpu 1 (cannot move), IRQ 40 on cpu 0 only.
fn fake_machine() -> tempfile::TempDir {
    let d = tempfile::tempdir().unwrap();
    let r = d.path();
    put(r, "proc/sys/kernel/sched_rt_runtime_us", "950000\n");
    put(
        r,
        "sys/devices/system/cpu/cpu1/cpufreq/scaling_governor",
        "powersave\n",
    );
    put(
        r,
        "sys/devices/system/cpu/cpu1/cpufreq/scaling_available_governors",
        "performance powersave\n",
    );
    put(r, "proc/irq/31/smp_affinity_list", "0-1\n");
    std::fs::create_dir_all(r.join("proc/irq/31/virtio0-stats")).unwrap();
    put(r, "proc/irq/36/smp_affinity_list", "1\n");
    put(r, "proc/irq/40/smp_affinity_list", "0\n");
    put(r, "proc/irq/default_smp_affinity", "3\n");
    put(
        r,
        "sys/kernel/debug/sched/fair_server/cpu1/runtime",
        "50000000\n",
    );
    d
}

fn read(root: &Path, rel: &str) -> String {
    std::fs::read_to_string(root.join(rel))
        .unwrap()
        .trim()
        .to_string()
}

fn assert_original(r: &Path) {
    assert_eq!(read(r, "proc/sys/kernel/sched_rt_runtime_us"), "950000");
    assert_eq!(
        read(r, "sys/devices/system/cpu/cpu1/cpufreq/scaling_governor"),
        "powersave"
    );
    assert_eq!(read(r, "proc/irq/31/smp_affinity_list"), "0-1");
    assert_eq!(read(r, "proc/irq/36/smp_affinity_list"), "1");
    assert_eq!(
        read(r, "sys/kernel/debug/sched/fair_server/cpu1/runtime"),
        "50000000"
    );
    assert!(!r.join(STATE_FILE).exists(), "the state file is removed");
}

#[test]
fn apply_changes_what_it_records_and_restore_puts_it_back() {
    let d = fake_machine();
    let r = d.path();
    let mut t = Tuning::apply(&SysRoot::at(r), &TuneRequest::on_cpu(1)).unwrap();
    assert_eq!(read(r, "proc/sys/kernel/sched_rt_runtime_us"), "-1");
    assert_eq!(
        read(r, "sys/devices/system/cpu/cpu1/cpufreq/scaling_governor"),
        "performance"
    );
    assert_eq!(read(r, "proc/irq/31/smp_affinity_list"), "0");
    // Only on cpu 1, or not on it at all: left alone.
    assert_eq!(read(r, "proc/irq/36/smp_affinity_list"), "1");
    assert_eq!(read(r, "proc/irq/40/smp_affinity_list"), "0");
    let rec = t.record().clone();
    let whats: Vec<&str> = rec.changes.iter().map(|c| c.what.as_str()).collect();
    assert_eq!(
        whats,
        [
            "RT throttling off",
            "fair server off on the sim CPU",
            "performance governor",
            "IRQ 31 virtio0-stats off cpu 1"
        ]
    );
    assert_eq!(
        read(r, "sys/kernel/debug/sched/fair_server/cpu1/runtime"),
        "0"
    );
    let c = &rec.changes[0];
    assert_eq!(
        (c.from.as_str(), c.to.as_str(), c.applied),
        ("950000", "-1", true)
    );
    // The originals are on disk while the tuning is in force.
    let saved = read_state(&SysRoot::at(r)).unwrap().expect("state file");
    assert_eq!(saved.changes.len(), 4);
    let done = t.restore();
    assert!(done.all_restored(), "{done:?}");
    assert_original(r);
    drop(t); // a second restore (by drop) changes nothing
    assert_original(r);
}

fn failing_run(root: &SysRoot) -> Result<(), String> {
    let _tuning = Tuning::apply(root, &TuneRequest::on_cpu(1))?;
    assert_eq!(
        root.read("proc/sys/kernel/sched_rt_runtime_us").as_deref(),
        Some("-1")
    );
    Err("the CAN interface is gone".into())
}

#[test]
fn a_run_that_fails_still_restores_everything() {
    let d = fake_machine();
    assert!(failing_run(&SysRoot::at(d.path())).is_err());
    assert_original(d.path());
}

#[test]
fn a_run_that_panics_still_restores_everything() {
    let d = fake_machine();
    let root = SysRoot::at(d.path());
    let r = std::panic::catch_unwind(|| {
        let _t = Tuning::apply(&root, &TuneRequest::on_cpu(1)).unwrap();
        panic!("a plant bug");
    });
    assert!(r.is_err());
    assert_original(d.path());
}

#[test]
fn after_a_crash_the_state_file_restores_and_the_next_run_recovers_first() {
    let d = fake_machine();
    let r = d.path();
    let root = SysRoot::at(r);
    // SIGKILL: no destructor runs.
    std::mem::forget(Tuning::apply(&root, &TuneRequest::on_cpu(1)).unwrap());
    assert_eq!(read(r, "proc/sys/kernel/sched_rt_runtime_us"), "-1");
    let back = restore_from_state(&root).unwrap().expect("a state file");
    assert!(back.all_restored());
    assert_original(r);
    assert_eq!(
        restore_from_state(&root).unwrap(),
        None,
        "nothing left to do"
    );

    // A crash, then a new tuned run: it restores the old originals before recording its own.
    std::mem::forget(Tuning::apply(&root, &TuneRequest::on_cpu(1)).unwrap());
    let mut t = Tuning::apply(&root, &TuneRequest::on_cpu(1)).unwrap();
    assert_eq!(t.record().recovered_from_earlier_run.len(), 4);
    assert_eq!(t.record().changes[0].from, "950000", "the true original");
    t.restore();
    assert_original(r);
}

#[test]
fn a_live_tuned_run_is_not_overridden() {
    let d = fake_machine();
    let r = d.path();
    let other = TuningRecord {
        pid: 999_999,
        changes: vec![Change {
            what: "RT throttling off".into(),
            path: RT_RUNTIME.into(),
            from: "950000".into(),
            to: "-1".into(),
            applied: true,
            restored: None,
            error: None,
        }],
        ..TuningRecord::default()
    };
    save(&SysRoot::at(r), &other).unwrap();
    std::fs::create_dir_all(r.join("proc/999999")).unwrap();
    let e = Tuning::apply(&SysRoot::at(r), &TuneRequest::on_cpu(1)).unwrap_err();
    assert!(e.contains("999999"), "{e}");
    assert!(restore_from_state(&SysRoot::at(r)).is_err());
    assert_eq!(read(r, "proc/sys/kernel/sched_rt_runtime_us"), "950000");
}

#[test]
fn what_the_machine_lacks_is_reported_not_available() {
    let d = tempfile::tempdir().unwrap();
    put(d.path(), "proc/sys/kernel/sched_rt_runtime_us", "-1\n");
    let mut t = Tuning::apply(&SysRoot::at(d.path()), &TuneRequest::on_cpu(1)).unwrap();
    let rec = t.restore();
    assert!(rec.changes.is_empty(), "throttling already off: {rec:?}");
    assert!(
        rec.not_available
            .iter()
            .any(|n| n.contains("no cpufreq on cpu 1")),
        "{rec:?}"
    );
    assert!(rec.not_available.iter().any(|n| n.contains("no /proc/irq")));
    assert!(rec
        .not_available
        .iter()
        .any(|n| n.contains("fair server off")));
}

/// [`fake_machine`] with cpu 1's resume latency and haltpoll's poll at 0, the cpuidle driver
/// `driver`; and a request for the sim CPU alone to poll, the others 200 us.
fn idle_machine(driver: &str) -> (tempfile::TempDir, TuneRequest) {
    let d = fake_machine();
    let r = d.path();
    put(r, &resume_latency_path(1), "0\n");
    put(r, CPUIDLE_DRIVER, driver);
    put(r, HALT_POLL_NS, "0\n");
    let req = TuneRequest {
        cpu: 1,
        sim_cpu_poll_halt_ns: Some(200_000),
    };
    (d, req)
}

#[test]
fn sim_cpu_polling_is_made_recorded_and_put_back_even_after_a_crash() {
    let (d, req) = idle_machine("haltpoll");
    let r = d.path();
    let root = SysRoot::at(r);
    let mut t = Tuning::apply(&root, &req).unwrap();
    let lat = "sys/devices/system/cpu/cpu1/power/pm_qos_resume_latency_us";
    let halt = "sys/module/haltpoll/parameters/guest_halt_poll_ns";
    assert_eq!(read(r, lat), "n/a");
    assert_eq!(read(r, halt), "200000");
    let whats: Vec<&str> = t.record().changes.iter().map(|c| c.what.as_str()).collect();
    assert!(whats.contains(&"the sim CPU polls when idle"), "{whats:?}");
    assert!(
        whats.contains(&"the other CPUs poll before they halt"),
        "{whats:?}"
    );
    t.restore();
    assert_original(r);
    assert_eq!((read(r, lat), read(r, halt)), ("0".into(), "0".into()));

    // Both outlive the process, unlike the 0 us request: a SIGKILL leaves them for the
    // state file to put back.
    std::mem::forget(Tuning::apply(&root, &req).unwrap());
    assert_eq!(read(r, lat), "n/a");
    assert!(restore_from_state(&root).unwrap().unwrap().all_restored());
    assert_eq!((read(r, lat), read(r, halt)), ("0".into(), "0".into()));
}

#[test]
fn without_haltpoll_only_the_sim_cpu_is_set_and_the_rest_is_not_available() {
    let (d, req) = idle_machine("intel_idle");
    let r = d.path();
    let mut t = Tuning::apply(&SysRoot::at(r), &req).unwrap();
    let rec = t.restore();
    assert!(rec
        .changes
        .iter()
        .any(|c| c.what == "the sim CPU polls when idle" && c.restored == Some(true)));
    assert!(
        rec.not_available
            .iter()
            .any(|n| n.contains("intel_idle, not haltpoll")),
        "{rec:?}"
    );
    assert!(
        !rec.changes.iter().any(|c| c.path == HALT_POLL_NS),
        "{rec:?}"
    );
    // The fixed set alone asks nothing of the idle CPUs.
    let mut t = Tuning::apply(&SysRoot::at(r), &TuneRequest::on_cpu(1)).unwrap();
    let rec = t.restore();
    assert!(
        !rec.changes.iter().any(|c| c.what.contains("idle")),
        "{rec:?}"
    );
}

#[test]
fn only_a_paced_pinned_sim_cpu_run_asks_for_the_sim_cpu_to_poll() {
    let sim_cpu = RtConfig {
        idle_poll: IdlePoll::SimCpu,
        halt_poll_us: 150,
        ..RtConfig::default()
    };
    assert_eq!(
        TuneRequest::for_run(&sim_cpu).sim_cpu_poll_halt_ns,
        Some(150_000)
    );
    for cfg in [
        RtConfig::default(),
        RtConfig {
            pin_cpu: false,
            ..sim_cpu.clone()
        },
        RtConfig {
            unpaced: true,
            ..sim_cpu.clone()
        },
    ] {
        assert_eq!(
            TuneRequest::for_run(&cfg).sim_cpu_poll_halt_ns,
            None,
            "{cfg:?}"
        );
    }
}
