//! `dct-bench replay`: a short real-time run is recorded (time-scaled and without real-time
//! privileges, so it is cheap and its timing does not matter) and re-simulated from its
//! journal bit for bit; a corrupted journal makes replay fail naming the tick.

use dct_bench::journal::{Journal, JOURNAL_FILE};
use dct_bench::realtime::{self, RealtimeOptions};
use dct_bench::replay::{self, RecordedConfig, ReplayError, RunSetup};
use dct_scenario::Scenario;
use std::path::{Path, PathBuf};
use std::process::Command;

fn scenario_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("bench-configs/scenarios/runup_a.toml")
}

/// Records `duration_s` of the run-up in real time (4x slower than real time, sleeping).
fn record(dir: &Path, duration_s: f64) -> realtime::RealtimeRun {
    let scenario = Scenario::load(&scenario_path()).unwrap();
    let opts = RealtimeOptions {
        out: dir.to_path_buf(),
        duration_s: Some(duration_s),
        time_scale: Some(4.0),
        live_status: false,
        unprivileged: true,
        plots: false,
        ..RealtimeOptions::default()
    };
    let rt = realtime::rt_config_for(&scenario, realtime::bench_rt_defaults(), &opts);
    crate::common::run_with_builtin_tcu(&scenario, &rt, &opts).unwrap()
}

fn copy_run(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for f in [replay::CONFIG_FILE, JOURNAL_FILE] {
        std::fs::copy(from.join(f), to.join(f)).unwrap();
    }
}

/// Rewrites the journal line by line.
fn edit_journal(dir: &Path, mut edit: impl FnMut(&str) -> Option<String>) {
    let path = dir.join(JOURNAL_FILE);
    let text = std::fs::read_to_string(&path).unwrap();
    let out: Vec<String> = text
        .lines()
        .filter_map(|l| match edit(l) {
            Some(new) if new.is_empty() => None,
            Some(new) => Some(new),
            None => Some(l.to_string()),
        })
        .collect();
    std::fs::write(&path, out.join("\n") + "\n").unwrap();
}

fn bench() -> Command {
    Command::new(env!("CARGO_BIN_EXE_dct-bench"))
}

#[test]
fn a_recorded_run_replays_bit_for_bit() {
    let tmp = tempfile::tempdir().unwrap();
    let run = record(tmp.path(), 0.5);
    assert_eq!(run.timing.ticks, 5000);
    assert_eq!(run.summary.journal.records_dropped, 0);
    assert!(
        run.summary.journal.frames > 100,
        "the TCU's frames were applied"
    );

    let o = replay::replay_run_dir(tmp.path(), replay::bench_frames_for).unwrap();
    assert_eq!(o.first_mismatch, None);
    assert_eq!(o.ticks, 5000);
    assert_eq!(o.frames as u64, run.summary.journal.frames);
    assert!(!o.truncated);

    let out = bench().arg("replay").arg(tmp.path()).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(0), "{stdout}");
    assert!(stdout.contains("all 5000 ticks match"), "{stdout}");
}

#[test]
fn a_corrupted_journal_fails_replay_naming_the_tick() {
    let tmp = tempfile::tempdir().unwrap();
    record(tmp.path(), 0.5);

    // One digest flipped in its lowest bit: replay names exactly that tick.
    let bad = tmp.path().join("bad-digest");
    copy_run(tmp.path(), &bad);
    let target = 2345u64;
    edit_journal(&bad, |l| {
        let mut parts: Vec<String> = l.split_whitespace().map(String::from).collect();
        if parts.first().map(String::as_str) != Some("D") {
            return None;
        }
        let first: u64 = parts[1].parse().unwrap();
        let i = (target.checked_sub(first)? + 2) as usize;
        let d = u64::from_str_radix(parts.get(i)?, 16).unwrap() ^ 1;
        parts[i] = format!("{d:016x}");
        Some(parts.join(" "))
    });
    let o = replay::replay_run_dir(&bad, replay::bench_frames_for).unwrap();
    let m = o.first_mismatch.expect("a flipped digest must not match");
    assert_eq!(m.tick, target);
    assert_eq!(m.recorded ^ m.replayed, 1);
    // The record itself is the same: no field's fingerprint differs, and replay says so.
    assert_eq!(m.field, None);
    let out = bench().arg("replay").arg(&bad).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains(&format!("tick {target}")), "{stderr}");
    assert!(stderr.contains("no field fingerprint differs"), "{stderr}");

    // One clutch command frame dropped from the journal: the plant gets other inputs from
    // that tick on (the previous command is held), so replay fails there or after, never
    // before.
    let journal = Journal::read(&tmp.path().join(JOURNAL_FILE)).unwrap();
    let clutch: Vec<&(u64, dct_signals::Frame)> = journal
        .frames
        .iter()
        .filter(|(_, f)| f.id == 0x100)
        .collect();
    // A command that changes, applied before any safe state (which ignores commands) and
    // alone in its tick (a second one in the same tick would replace it anyway): on a loaded
    // machine the real-time run may have entered its safe state or bunched frames.
    let safe_from = journal.safe_state_tick.unwrap_or(u64::MAX);
    let changes = |i: usize| {
        let (t, f) = clutch[i];
        f.data()[2..] != clutch[i - 1].1.data()[2..]
            && *t < safe_from
            && clutch.get(i + 1).is_none_or(|next| next.0 != *t)
    };
    let (tick, frame) = (clutch.len() / 2..clutch.len())
        .chain(1..clutch.len() / 2)
        .find(|&i| changes(i))
        .map(|i| *clutch[i])
        .unwrap_or_else(|| {
            // Seen once under load (the message was lost): say what the recorded run held.
            panic!(
                "no clutch command that changes, alone in its tick, before the safe state \
                 (tick {safe_from}): {} clutch commands in the journal",
                clutch.len()
            )
        });
    let gone = tmp.path().join("frame-dropped");
    copy_run(tmp.path(), &gone);
    let mut body = String::new();
    dct_bench::journal::format_frame(&mut body, &frame);
    let line = format!("F {tick} {body}");
    let mut removed = false;
    edit_journal(&gone, |l| {
        (!removed && l == line).then(|| {
            removed = true;
            String::new()
        })
    });
    assert!(removed);
    let o = replay::replay_run_dir(&gone, replay::bench_frames_for).unwrap();
    let m = o.first_mismatch.unwrap_or_else(|| {
        panic!("the clutch command dropped at tick {tick} ({line}) did not change the plant")
    });
    assert!(
        m.tick >= tick,
        "mismatch at {} before the frame's tick {tick}",
        m.tick
    );
    // The plant's inputs changed first: the clutch command the frame carried.
    assert_eq!(
        m.field.as_deref(),
        Some("inputs.clutch_force_cmd_n"),
        "{m:?}"
    );

    // A journal of the old format is refused with a message that says what to do.
    let old = tmp.path().join("old-format");
    copy_run(tmp.path(), &old);
    edit_journal(&old, |l| {
        (l == dct_bench::journal::JOURNAL_MAGIC).then(|| "dct-bench journal 1".to_string())
    });
    let out = bench().arg("replay").arg(&old).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("re-record the run"), "{stderr}");
}

#[test]
fn a_journal_with_dropped_records_is_refused() {
    let scenario = Scenario::load(&scenario_path()).unwrap();
    let rt = realtime::bench_rt_defaults();
    let setup = RunSetup {
        ticks: 10,
        iface: None,
        builtin_tcu: true,
        tcu_cycle_ms: 1.0,
        series_every: 1,
        bench_version: "test".into(),
        clock: dct_scenario::TcuClock::Wall,
    };
    let config =
        RecordedConfig::from_json(&RecordedConfig::to_json(&scenario, &rt, &setup).unwrap())
            .unwrap();
    let text = "dct-bench journal 2\nD 0 0000000000000000\nE 1 3\n";
    let journal = Journal::parse(text.as_bytes()).unwrap();
    let bench = replay::bench_frames_for(&scenario).unwrap();
    match replay::replay_journal(&config, &journal, bench) {
        Err(ReplayError::Incomplete { dropped: 3 }) => {}
        other => panic!("{other:?}"),
    }
}

#[test]
fn the_recorded_config_reads_back_to_the_same_json() {
    let scenario = Scenario::load(&scenario_path()).unwrap();
    let mut rt = realtime::bench_rt_defaults();
    rt.time_scale = 37.5;
    let setup = RunSetup {
        ticks: 1234,
        iface: Some("vcan0".into()),
        builtin_tcu: false,
        tcu_cycle_ms: 1.0,
        series_every: 10,
        bench_version: "test".into(),
        clock: dct_scenario::TcuClock::Wall,
    };
    let json = RecordedConfig::to_json(&scenario, &rt, &setup).unwrap();
    let back = RecordedConfig::from_json(&json).unwrap();
    assert_eq!(back.rt, rt);
    assert_eq!(back.run.ticks, 1234);
    let again = RecordedConfig::to_json(&back.scenario, &back.rt, &back.run).unwrap();
    assert_eq!(again, json, "every parameter must survive the round trip");
    assert!(RecordedConfig::from_json("{}").is_err());
}
