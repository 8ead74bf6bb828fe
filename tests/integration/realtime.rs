//! `dct-bench run`: short real-time runs on the virtual bus, time-scaled and without
//! real-time privileges so they are cheap on a shared machine. Nothing here asserts a timing
//! figure: only what a run must write and do whatever the machine's timing was.

use dct_bench::journal::{Journal, JOURNAL_FILE};
use dct_bench::realtime::{self, RealtimeOptions, TcuNode, TcuPlacement};
use dct_bench::replay;
use dct_can::candump::parse_line;
use dct_rt::{RtShared, StopReason, TimingReport};
use dct_scenario::Scenario;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::sync::Arc;

fn runup() -> Scenario {
    let p: PathBuf =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("bench-configs/scenarios/runup_a.toml");
    Scenario::load(&p).unwrap()
}

fn options(dir: &Path, duration_s: f64, time_scale: f64) -> RealtimeOptions {
    RealtimeOptions {
        out: dir.to_path_buf(),
        duration_s: Some(duration_s),
        time_scale: Some(time_scale),
        live_status: false,
        unprivileged: true,
        ..RealtimeOptions::default()
    }
}

fn read_json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn a_run_writes_every_report_and_logs_both_directions() {
    let tmp = tempfile::tempdir().unwrap();
    let scenario = runup();
    let opts = options(tmp.path(), 0.5, 4.0);
    let rt = realtime::rt_config_for(&scenario, realtime::bench_rt_defaults(), &opts);
    let tcu = TcuPlacement::Virtual(realtime::builtin_tcu(&scenario, 1.0).unwrap());
    let shared = RtShared::new();
    // series.csv is streamed: 0.4 s into the 0.5 s run, rows are on disk already (the
    // writer flushes every 64 KB, about 90 rows).
    let midway = {
        let (shared, partial) = (shared.clone(), tmp.path().join("series.csv.partial"));
        std::thread::spawn(move || {
            while shared.heartbeat() < 4000 && shared.loop_state() != dct_rt::LoopState::Finished {
                std::thread::sleep(std::time::Duration::from_millis(5));
            }
            std::fs::read_to_string(&partial).map(|t| t.lines().count())
        })
    };
    let run = realtime::run(&scenario, &rt, &opts, tcu, replay::bench_frames_for, shared).unwrap();
    let rows_midway = midway
        .join()
        .unwrap()
        .expect("series.csv.partial during the run");
    assert!(
        rows_midway > 1,
        "{rows_midway} lines on disk 0.4 s into the run"
    );
    let dir = tmp.path();
    for f in [
        "config.json",
        "summary.json",
        "timing.json",
        "timing.txt",
        "timing.png",
        "candump.log",
        "journal.txt",
        "series.csv",
        "speeds.png",
        "relative_motion.png",
    ] {
        assert!(dir.join(f).is_file(), "{f} missing");
    }

    let timing = TimingReport::read_json(&dir.join("timing.json")).unwrap();
    assert_eq!(timing.ticks, 5000);
    assert_eq!(timing.stop_reason, StopReason::Completed);
    assert_eq!(timing.rate_hz, 10_000);
    assert_eq!(timing.time_scale, 4.0);
    // Every helper thread of the run is in the per-thread CPU report, by its name.
    let names: Vec<&str> = timing
        .thread_cpu
        .threads
        .iter()
        .map(|t| t.name.as_str())
        .collect();
    for want in [
        "dct-sim",
        "dct-writer",
        "dct-watchdog",
        "dct-tcu",
        "bench-can-tx",
        "bench-can-rx",
        "bench-can-log",
        "tcu-can-tx",
        "tcu-can-rx",
    ] {
        assert!(names.contains(&want), "{want} not in {names:?}");
    }
    assert!(timing.thread_cpu.wall_s > 0.0 && timing.thread_cpu.sim_share > 0.0);
    let txt = std::fs::read_to_string(dir.join("timing.txt")).unwrap();
    let head = txt.lines().next().unwrap_or("");
    assert!(head.starts_with("T: 0 ("), "{head}");
    assert!(
        head.contains("I:400 ") && head.contains("C:   5000 "),
        "{head}"
    );

    let s = read_json(&dir.join("summary.json"));
    assert_eq!(s["scenario"], "runup_a");
    assert_eq!(s["duration_s"], 0.5);
    for key in [
        "meshes", "phases", "shifts", "energy", "bus", "watchdog", "journal",
    ] {
        assert!(!s[key].is_null(), "summary.json has no {key}");
    }
    assert!(s["bus"]["bench"]["rx"]["applied"].as_u64().unwrap() > 100);
    assert!(s["bus"]["link"]["tx_frames"].as_u64().unwrap() > 100);
    assert!(!s["bus"]["tcu"].is_null(), "the built-in TCU's report");
    assert!(!s["phases"].as_array().unwrap().is_empty());
    // The model's step is part of every tick: none of its figures exceeds exec_us's.
    let exec = &timing.exec_us;
    for (key, exec_us) in [("p50", exec.p50), ("p99", exec.p99), ("max", exec.max)] {
        let step_us = s["plant_step_us"][key].as_f64().expect("plant_step_us");
        assert!(
            step_us > 0.0 && step_us <= exec_us * 1.001,
            "plant_step_us.{key} {step_us} against exec_us.{key} {exec_us}"
        );
    }
    // The CPU shares of timing.json, in the summary too.
    assert_eq!(s["cpu"]["sim_share"], timing.thread_cpu.sim_share);
    assert_eq!(s["cpu"]["helpers_share"], timing.thread_cpu.helpers_share);
    assert_eq!(
        s["cpu"]["busiest_helper"]["name"].as_str(),
        timing
            .thread_cpu
            .busiest_helper
            .as_ref()
            .map(|t| t.name.as_str())
    );
    // 0.5 s of the launch: g3 and g5 rattle, and the rattle index (impact power) says so.
    let launch = s["phases"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["name"] == "launch 1")
        .expect("a launch phase");
    assert!(
        launch["rattling"].as_array().is_some_and(|r| !r.is_empty())
            && launch["rattle_index_w"].as_f64().is_some_and(|w| w > 0.0),
        "rattling meshes with a rattle index: {launch}"
    );

    // The journal holds every TCU frame applied, and one digest per tick.
    let j = Journal::read(&dir.join(JOURNAL_FILE)).unwrap();
    assert_eq!(j.digests.len(), 5000);
    assert_eq!(j.frames.len() as u64, run.summary.journal.frames);
    assert!(j
        .frames
        .iter()
        .all(|(_, f)| f.id == 0x100 || f.id == 0x110 || f.id == 0x128 || f.id == 0x280));

    // candump -L: the TCU's frames (received) and the bench's (sent), both in the log.
    let log = std::fs::read_to_string(dir.join("candump.log")).unwrap();
    let ids: Vec<u32> = log
        .lines()
        .map(|l| parse_line(l).unwrap().frame.id)
        .collect();
    assert!(ids.contains(&0x100), "TCU_ClutchCmd not logged");
    assert!(ids.contains(&0x101), "BENCH_ClutchFb not logged");
    assert!(ids.contains(&0x300), "BENCH_Status not logged");

    // series.csv: decimated by 10.
    let rows = std::fs::read_to_string(dir.join("series.csv"))
        .unwrap()
        .lines()
        .count();
    assert_eq!(rows, 1 + 500);
    assert!(
        !dir.join("series.csv.partial").exists(),
        "renamed at the end"
    );
}

/// A TCU that never says a word.
fn mute_tcu() -> TcuNode {
    Box::new(|env| {
        while !env.stop.load(Ordering::Acquire) {
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        Ok(None)
    })
}

#[test]
fn a_silent_tcu_brings_the_safe_state_a_stop_ends_the_run_and_it_still_replays() {
    let tmp = tempfile::tempdir().unwrap();
    let scenario = runup();
    // Long enough that only the stop below ends it.
    let opts = options(tmp.path(), 10.0, 4.0);
    let rt = realtime::rt_config_for(&scenario, realtime::bench_rt_defaults(), &opts);
    let shared = RtShared::new();
    // As Ctrl-C would: stop 1000 ticks after the safe state was entered.
    let watcher = {
        let shared = shared.clone();
        std::thread::spawn(move || {
            let mut safe_seen_at = None;
            while shared.loop_state() != dct_rt::LoopState::Finished {
                let st = shared.status();
                match safe_seen_at {
                    None if st.safe_state => safe_seen_at = Some(st.ticks),
                    Some(t) if st.ticks >= t + 1000 => {
                        shared.request_stop();
                        return;
                    }
                    _ => {}
                }
                std::thread::sleep(std::time::Duration::from_millis(5));
            }
        })
    };
    let run = realtime::run(
        &scenario,
        &rt,
        &opts,
        TcuPlacement::Virtual(mute_tcu()),
        replay::bench_frames_for,
        Arc::clone(&shared),
    )
    .unwrap();
    watcher.join().unwrap();

    assert_eq!(run.timing.stop_reason, StopReason::Stopped);
    assert!(run.timing.ticks < 100_000, "the stop ended the run");
    let k = run
        .summary
        .watchdog
        .safe_state_tick
        .expect("a silent TCU must bring the safe state");
    // The bench gives the TCU 500 ms (simulated) to start before it may be silent.
    assert!(
        k >= 5000,
        "safe state at tick {k}, inside the start-up grace"
    );
    assert!(run.summary.watchdog.policy_actions.triggers.silent_tcu >= 1);
    assert_eq!(run.summary.journal.frames, 0);
    // Every report is written on a stop too.
    for f in [
        "summary.json",
        "timing.json",
        "timing.txt",
        "journal.txt",
        "series.csv",
    ] {
        assert!(tmp.path().join(f).is_file(), "{f} missing");
    }
    let s = read_json(&tmp.path().join("summary.json"));
    assert_eq!(s["watchdog"]["safe_state_tick"], k);
    assert_eq!(s["bus"]["bench"]["source_at_end"], "safe");
    let j = Journal::read(&tmp.path().join(JOURNAL_FILE)).unwrap();
    assert_eq!(j.safe_state_tick, Some(k));
    assert_eq!(j.digests.len() as u64, run.timing.ticks);

    // The safe state is part of the journal: replay enters it at the same tick.
    let o = replay::replay_run_dir(tmp.path(), replay::bench_frames_for).unwrap();
    assert_eq!(o.first_mismatch, None);
    assert_eq!(o.ticks, run.timing.ticks);
    assert_eq!(o.safe_state_tick, Some(k));
}

#[test]
fn a_rig_scenario_is_refused_with_a_clear_error() {
    let tmp = tempfile::tempdir().unwrap();
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("bench-configs/scenarios/rig_fig3.toml");
    let scenario = Scenario::load(&p).unwrap();
    let opts = options(tmp.path(), 0.1, 1.0);
    let rt = realtime::rt_config_for(&scenario, realtime::bench_rt_defaults(), &opts);
    let err = realtime::run(
        &scenario,
        &rt,
        &opts,
        TcuPlacement::Virtual(mute_tcu()),
        replay::bench_frames_for,
        RtShared::new(),
    )
    .err()
    .expect("a rig has no driveline to run");
    assert!(err.to_string().contains("driveline"), "{err}");
}

#[test]
fn the_scenario_rt_table_sets_the_policies_and_a_bad_one_names_its_key() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("bench-configs/scenarios");
    let s = Scenario::load(&dir.join("drive_60s.toml")).unwrap();
    let rt = s.rt.clone().expect("drive_60s has an [rt] table");
    assert_eq!(rt.watchdog.silent_tcu.policy, dct_rt::Policy::SafeState);
    assert_eq!(rt.watchdog.deadline_miss.policy, dct_rt::Policy::Count);
    let opts = options(Path::new("unused"), 1.0, 3.0);
    let resolved = realtime::rt_config_for(&s, rt, &opts);
    assert_eq!(resolved.rate_hz, 10_000, "the scenario's rate wins");
    assert_eq!(resolved.time_scale, 3.0);
    assert_eq!(
        resolved.sched_fifo_priority, 0,
        "unprivileged asks for nothing"
    );
    // Without [rt]: the bench's defaults.
    assert_eq!(runup().rt, None);
    let d = realtime::bench_rt_defaults();
    assert_eq!(d.watchdog.deadline_miss.policy, dct_rt::Policy::Warn);
    assert_eq!(d.watchdog.silent_tcu.policy, dct_rt::Policy::SafeState);

    let text = std::fs::read_to_string(dir.join("drive_60s.toml"))
        .unwrap()
        .replace("stall_ms = 100.0", "stall_ms = -1.0");
    let err = Scenario::from_text(&text, &dir.join("bad_rt.toml")).unwrap_err();
    let msg = err.to_string();
    assert!(msg.contains("rt") && msg.contains("stall_ms"), "{msg}");
}
