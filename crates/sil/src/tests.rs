//! The client against a scripted bench on the in-process virtual bus.

use std::sync::Arc;
use std::thread;
use std::time::Duration;

use dct_can::VirtualBus;
use dct_messages::{StepDoneKind, TcuStepDone};
use dct_signals::Frame;

use crate::scripted::ScriptedBench;
use crate::*;

const WAIT: Duration = Duration::from_secs(5);

fn quick() -> SilConfig {
    SilConfig {
        ready_resend_wall_ms: 10,
        bench_timeout_wall_s: 0.3,
        startup_timeout_wall_s: 0.3,
        ..SilConfig::default()
    }
}

/// A bus with the client's node and the scripted bench's.
fn pair(config: SilConfig) -> (VirtualBus, SilClient, ScriptedBench) {
    let bus = VirtualBus::new("vsil");
    let client = SilClient::new(Arc::new(bus.node(256)), config).unwrap();
    let bench = ScriptedBench::new(Arc::new(bus.node(256)));
    (bus, client, bench)
}

fn frame(id: u32, byte: u8) -> Frame {
    Frame::new(id, false, false, &[byte; 8]).unwrap()
}

fn step(event: StepEvent) -> Step {
    match event {
        StepEvent::Step(s) => s,
        other => panic!("expected a step, got {other:?}"),
    }
}

#[test]
fn steps_deliver_frames_in_order_and_final_ends() {
    let (_bus, mut tcu, mut bench) = pair(quick());
    let script = thread::spawn(move || {
        bench.wait_ready(WAIT).unwrap();
        let mut answers = Vec::new();
        for k in 0..3u16 {
            for i in 0..4 {
                bench.send(&frame(0x100 + u32::from(k), i)).unwrap();
            }
            bench
                .time_sync(k, (u64::from(k) + 1) * 1000, false)
                .unwrap();
            answers.push(bench.wait_step_done(WAIT).unwrap());
        }
        bench.time_sync(3, 4000, true).unwrap();
        answers
    });
    for k in 0..3u16 {
        let s = step(tcu.wait_step().unwrap());
        assert_eq!(
            (s.k, s.index, s.now_us),
            (k, u64::from(k), (u64::from(k) + 1) * 1000)
        );
        let bytes: Vec<u8> = s.frames.iter().map(|f| f.data[0]).collect();
        assert_eq!(bytes, [0, 1, 2, 3], "arrival order kept");
        assert!(s.frames.iter().all(|f| f.id == 0x100 + u32::from(k)));
        for _ in 0..=k {
            tcu.send(&frame(0x200, k as u8)).unwrap();
        }
        tcu.step_done().unwrap();
    }
    let end = tcu.wait_step().unwrap();
    assert_eq!(
        end,
        StepEvent::Final {
            k: 3,
            now_us: 4000,
            unprocessed_frames: 0
        }
    );
    let answers = script.join().unwrap();
    for (k, a) in answers.iter().enumerate() {
        assert_eq!(a.done.step_done_kind, StepDoneKind::StepDone);
        assert_eq!(a.done.step_done_step, k as f64);
        assert_eq!(a.done.step_done_frames, (k + 1) as f64);
        assert_eq!(
            a.frames.len(),
            k + 1,
            "the TCU's frames precede its StepDone"
        );
    }
    let c = tcu.counts();
    assert_eq!((c.steps, c.frames_sent, c.step_done_sent), (3, 6, 3));
    assert_eq!(c.timesync_counter_errors, 0);
    assert!(tcu.wait_step().is_err(), "nothing after the final step");
}

#[test]
fn a_silent_bench_is_reported_with_what_was_seen() {
    let (_bus, mut tcu, mut bench) = pair(quick());
    let script = thread::spawn(move || {
        bench.wait_ready(WAIT).unwrap();
        bench.send(&frame(0x108, 0xAB)).unwrap();
        bench.time_sync(0, 1000, false).unwrap();
        bench.wait_step_done(WAIT).unwrap();
        // ... and then nothing: keep the node alive so the bus stays up.
        thread::sleep(Duration::from_millis(800));
    });
    step(tcu.wait_step().unwrap());
    tcu.step_done().unwrap();
    let err = tcu.wait_step().unwrap_err();
    assert!(err.is_bench_gone(), "{err}");
    let text = err.to_string();
    assert!(text.contains("no BENCH_TimeSync"), "{text}");
    assert!(
        text.contains("last step 0 at simulated time 1000 us"),
        "{text}"
    );
    assert!(text.contains("108#ABABABABABABABAB"), "{text}");
    script.join().unwrap();
}

#[test]
fn no_bench_at_all_times_out_at_startup() {
    let (_bus, mut tcu, _bench) = pair(quick());
    let err = tcu.wait_step().unwrap_err();
    assert!(matches!(err, SilError::BenchSilent { .. }), "{err}");
    assert!(err.to_string().contains("no step started yet"), "{err}");
    assert!(tcu.counts().ready_sent >= 2, "Ready re-sent while waiting");
}

#[test]
fn a_corrupt_time_sync_is_a_protocol_error() {
    let (_bus, mut tcu, mut bench) = pair(quick());
    let mut bad = bench.time_sync_frame(0, 1000, false);
    bad.data[0] ^= 0x5A;
    bench.send(&bad).unwrap();
    let err = tcu.wait_step().unwrap_err();
    assert!(err.is_protocol(), "{err}");
    assert!(matches!(err, SilError::TimeSyncCorrupt { .. }), "{err}");
    assert!(err.to_string().contains("CRC"), "{err}");
}

#[test]
fn a_skipped_step_is_a_protocol_error() {
    let (_bus, mut tcu, mut bench) = pair(quick());
    bench.time_sync(0, 1000, false).unwrap();
    step(tcu.wait_step().unwrap());
    tcu.step_done().unwrap();
    bench.time_sync(2, 3000, false).unwrap();
    let err = tcu.wait_step().unwrap_err();
    assert!(
        matches!(
            err,
            SilError::OutOfSequence {
                expected: 1,
                got: 2,
                ..
            }
        ),
        "{err}"
    );
    assert!(err.to_string().contains("step 2, expected step 1"), "{err}");
}

#[test]
fn a_run_joined_in_its_middle_is_refused() {
    let (_bus, mut tcu, mut bench) = pair(quick());
    bench.time_sync(7, 8000, false).unwrap();
    let err = tcu.wait_step().unwrap_err();
    assert!(
        matches!(
            err,
            SilError::OutOfSequence {
                expected: 0,
                got: 7,
                ..
            }
        ),
        "{err}"
    );
}

#[test]
fn time_that_does_not_advance_is_refused_and_wraps_are_unwrapped() {
    let (_bus, mut tcu, mut bench) = pair(quick());
    let near_wrap = u64::from(u32::MAX) - 499;
    bench.time_sync(0, near_wrap, false).unwrap();
    step(tcu.wait_step().unwrap());
    tcu.step_done().unwrap();
    bench.time_sync(1, near_wrap + 1000, false).unwrap();
    assert_eq!(step(tcu.wait_step().unwrap()).now_us, near_wrap + 1000);
    tcu.step_done().unwrap();
    bench.time_sync(2, near_wrap + 1000, false).unwrap();
    let err = tcu.wait_step().unwrap_err();
    assert!(
        matches!(err, SilError::TimeNotAdvancing { k: 2, .. }),
        "{err}"
    );
}

#[test]
fn ready_is_resent_until_the_first_time_sync_only() {
    let (_bus, mut tcu, mut bench) = pair(quick());
    let script = thread::spawn(move || {
        let mut readies = 0;
        let until = std::time::Instant::now() + Duration::from_millis(150);
        while std::time::Instant::now() < until {
            readies += bench.wait_ready(Duration::from_millis(50)).unwrap_or(0);
        }
        bench.time_sync(0, 1000, false).unwrap();
        let answer = bench.wait_step_done(WAIT).unwrap();
        bench.time_sync(1, 2000, true).unwrap();
        (readies, answer)
    });
    let s = step(tcu.wait_step().unwrap());
    assert_eq!(s.k, 0);
    // A slow step (wall time): no Ready may be sent during it.
    thread::sleep(Duration::from_millis(60));
    tcu.step_done().unwrap();
    assert!(matches!(tcu.wait_step().unwrap(), StepEvent::Final { .. }));
    let (readies, answer) = script.join().unwrap();
    assert!(readies >= 5, "Ready every 10 ms for 150 ms: got {readies}");
    // One Ready may cross the TimeSync on the bus; none may follow the step's 60 ms.
    assert!(
        answer.late_ready <= 1,
        "{} Ready after the first TimeSync",
        answer.late_ready
    );
    assert_eq!(
        (readies + answer.late_ready) as u64,
        tcu.counts().ready_sent
    );
}

#[test]
fn a_lost_interface_means_the_bench_is_gone() {
    let (bus, mut tcu, mut bench) = pair(quick());
    bench.time_sync(0, 1000, false).unwrap();
    step(tcu.wait_step().unwrap());
    bus.set_link_up(false);
    let err = tcu.step_done().unwrap_err();
    assert!(matches!(err, SilError::LinkLost { .. }), "{err}");
    assert!(err.is_bench_gone());
}

#[test]
fn calls_out_of_order_are_refused() {
    let (_bus, mut tcu, mut bench) = pair(quick());
    let f = frame(0x100, 1);
    assert!(matches!(tcu.send(&f), Err(SilError::Usage { .. })));
    assert!(matches!(tcu.step_done(), Err(SilError::Usage { .. })));
    bench.time_sync(0, 1000, false).unwrap();
    step(tcu.wait_step().unwrap());
    let err = tcu.wait_step().unwrap_err();
    assert!(
        err.to_string().contains("before step_done of step 0"),
        "{err}"
    );
    assert!(SilClient::new(
        Arc::new(VirtualBus::new("x").node(1)),
        SilConfig {
            bench_timeout_wall_s: f64::NAN,
            ..SilConfig::default()
        }
    )
    .is_err());
    assert!(SilConfig {
        poll_before_block_wall_us: 100_001,
        ..SilConfig::default()
    }
    .validate()
    .is_err_and(|e| e.contains("poll_before_block_wall_us")));
}

#[test]
fn ready_and_step_done_carry_e2e() {
    let (_bus, mut tcu, mut bench) = pair(quick());
    let script = thread::spawn(move || {
        bench.wait_ready(WAIT).unwrap();
        bench.time_sync(0, 1000, false).unwrap();
        bench.wait_step_done(WAIT).unwrap()
    });
    step(tcu.wait_step().unwrap());
    tcu.step_done().unwrap();
    let answer = script.join().unwrap();
    assert_eq!(
        answer.done,
        TcuStepDone {
            step_done_kind: StepDoneKind::StepDone,
            step_done_step: 0.0,
            step_done_frames: 0.0
        }
    );
}
