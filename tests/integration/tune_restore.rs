//! `dct-bench run --tune` against a fake /proc and /sys (the root is injectable): the run's
//! tuning is recorded in timing.json and put back whether the run ends, is stopped, or
//! fails. Nothing on the machine is read for tuning or changed.

use dct_bench::realtime::{self, RealtimeOptions, TcuPlacement};
use dct_bench::replay;
use dct_rt::{RtShared, SysRoot, TimingReport};
use dct_scenario::Scenario;
use std::path::Path;

fn runup() -> Scenario {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("bench-configs/scenarios/runup_a.toml");
    Scenario::load(&p).unwrap()
}

fn put(root: &Path, rel: &str, text: &str) {
    let p = root.join(rel);
    std::fs::create_dir_all(p.parent().unwrap()).unwrap();
    std::fs::write(p, text).unwrap();
}

/// Throttling on, one IRQ on every CPU; the candidate CPU is the last one this process may
/// use, so the IRQ's list is every allowed CPU.
fn fake_root() -> (tempfile::TempDir, String) {
    let d = tempfile::tempdir().unwrap();
    let cpus = dct_rt::sched::process_cpus();
    let all = dct_rt::machine::parse::format_cpu_list(&cpus);
    put(d.path(), "proc/sys/kernel/sched_rt_runtime_us", "950000\n");
    put(
        d.path(),
        "proc/irq/31/smp_affinity_list",
        &format!("{all}\n"),
    );
    (d, all)
}

fn read(root: &Path, rel: &str) -> String {
    std::fs::read_to_string(root.join(rel))
        .unwrap()
        .trim()
        .to_string()
}

fn options(out: &Path, root: &Path, duration_s: f64) -> RealtimeOptions {
    RealtimeOptions {
        out: out.to_path_buf(),
        duration_s: Some(duration_s),
        time_scale: Some(4.0),
        live_status: false,
        unprivileged: true,
        plots: false,
        tune: Some(SysRoot::at(root)),
        ..RealtimeOptions::default()
    }
}

#[test]
fn a_run_that_fails_restores_the_tuning() {
    let (root, all) = fake_root();
    let out = tempfile::tempdir().unwrap();
    let scenario = runup();
    let opts = options(out.path(), root.path(), 0.1);
    let rt = realtime::rt_config_for(&scenario, realtime::bench_rt_defaults(), &opts);
    // No such CAN interface: the run fails after the tuning was applied.
    let r = realtime::run(
        &scenario,
        &rt,
        &opts,
        TcuPlacement::Interface("dct-no-such-can9".into()),
        replay::bench_frames_for,
        RtShared::new(),
    );
    let e = r.err().expect("the run must fail without its interface");
    assert!(format!("{e:#}").contains("dct-no-such-can9"), "{e:#}");
    assert_eq!(
        read(root.path(), "proc/sys/kernel/sched_rt_runtime_us"),
        "950000"
    );
    assert_eq!(read(root.path(), "proc/irq/31/smp_affinity_list"), all);
    assert!(
        !root.path().join(dct_rt::tune::STATE_FILE).exists(),
        "nothing left to restore"
    );
}

#[test]
fn a_stopped_run_restores_the_tuning_and_records_it_in_timing_json() {
    let (root, _) = fake_root();
    let out = tempfile::tempdir().unwrap();
    let scenario = runup();
    let opts = options(out.path(), root.path(), 10.0);
    let rt = realtime::rt_config_for(&scenario, realtime::bench_rt_defaults(), &opts);
    let shared = RtShared::new();
    // As Ctrl-C / SIGTERM would (they only set this flag), once the tuning is in force.
    let stopper = {
        let shared = shared.clone();
        let probe = root.path().join("proc/sys/kernel/sched_rt_runtime_us");
        std::thread::spawn(move || {
            for _ in 0..2000 {
                let tuned = std::fs::read_to_string(&probe).is_ok_and(|s| s.trim() == "-1");
                if tuned && shared.heartbeat() > 200 {
                    shared.request_stop();
                    return true;
                }
                std::thread::sleep(std::time::Duration::from_millis(5));
            }
            shared.request_stop();
            false
        })
    };
    let tcu = TcuPlacement::Virtual(realtime::builtin_tcu(&scenario, 1.0).unwrap());
    let run = realtime::run(&scenario, &rt, &opts, tcu, replay::bench_frames_for, shared)
        .expect("the run");
    assert!(
        stopper.join().unwrap(),
        "the tuning was never seen in force"
    );
    assert_eq!(
        read(root.path(), "proc/sys/kernel/sched_rt_runtime_us"),
        "950000"
    );
    let t = TimingReport::read_json(&run.dir.join(dct_rt::TIMING_JSON)).unwrap();
    let rec = t.tuning.expect("timing.json records the tuning");
    let c = rec
        .changes
        .iter()
        .find(|c| c.what == "RT throttling off")
        .expect("throttling change");
    assert_eq!((c.from.as_str(), c.to.as_str()), ("950000", "-1"));
    assert!(c.applied && c.restored == Some(true), "{c:?}");
    assert!(rec.all_restored());
    assert!(
        rec.not_available.iter().any(|n| n.contains("no cpufreq")),
        "{rec:?}"
    );
}

#[test]
fn sim_cpu_polling_is_tuned_for_the_run_put_back_after_it_and_recorded() {
    let (root, _) = fake_root();
    let cpus = dct_rt::sched::process_cpus();
    let sim_cpu = *cpus.last().expect("an allowed CPU");
    let latency = dct_rt::idle_poll::resume_latency_path(sim_cpu);
    put(root.path(), &latency, "0\n");
    put(root.path(), dct_rt::idle_poll::CPUIDLE_DRIVER, "haltpoll\n");
    put(root.path(), dct_rt::idle_poll::HALT_POLL_NS, "0\n");
    let out = tempfile::tempdir().unwrap();
    let scenario = runup();
    let opts = options(out.path(), root.path(), 0.1);
    let mut rt = realtime::rt_config_for(&scenario, realtime::bench_rt_defaults(), &opts);
    rt.idle_poll = dct_rt::idle_poll::IdlePoll::SimCpu;
    rt.halt_poll_us = 150;
    // Pinned (no privilege needed), as a privileged run is: the setting is for that CPU.
    rt.pin_cpu = true;
    rt.cpu = Some(sim_cpu);
    let run = crate::common::run_with_builtin_tcu(&scenario, &rt, &opts).expect("the run");
    assert_eq!(read(root.path(), &latency), "0");
    assert_eq!(read(root.path(), dct_rt::idle_poll::HALT_POLL_NS), "0");
    let t = TimingReport::read_json(&run.dir.join(dct_rt::TIMING_JSON)).unwrap();
    let rec = t.tuning.expect("timing.json records the tuning");
    let made = |what: &str| {
        rec.changes
            .iter()
            .find(|c| c.what == what)
            .map(|c| (c.to.clone(), c.applied, c.restored))
    };
    assert_eq!(
        made("the sim CPU polls when idle"),
        Some(("n/a".into(), true, Some(true))),
        "{rec:?}"
    );
    assert_eq!(
        made("the other CPUs poll before they halt"),
        Some(("150000".into(), true, Some(true))),
        "{rec:?}"
    );
    // The executive checks the machine's own setting, not the fake root's: unless this
    // machine's sim CPU polls already, the grant says it was not in force and every CPU
    // polled instead.
    let machine = dct_rt::SysRoot::system().read(&latency);
    let detail = &t.grants.idle_poll.detail;
    if machine.as_deref() == Some("n/a") {
        assert!(detail.starts_with(&format!("cpu {sim_cpu} ")), "{detail}");
    } else {
        assert!(detail.starts_with("sim_cpu not in force"), "{detail}");
        assert!(detail.contains(&format!("cpu {sim_cpu}")), "{detail}");
    }
}
