//! Fault injection changes exactly the frames it names, and supervision sees it.
//! Everything here runs on simulated time: deterministic, no threads.

use std::sync::Arc;

use dct_can::fault::{FaultConfig, FaultKind, FaultSpec};
use dct_can::{RxSupervisor, SupervisionConfig, Transmitter};
use dct_signals::{Codec, DecodeError, Frame, MessageHandle, Payload};

const TICK_US: u64 = 100;

fn codec() -> Arc<Codec> {
    Arc::new(Codec::embedded().unwrap())
}

/// Deterministic signal values: every value signal follows its own ramp in time.
fn fill(codec: &Codec, now_us: u64, msg: MessageHandle, p: &mut Payload) {
    let m = codec.message_ref(msg).unwrap();
    let e2e = m.def().e2e;
    for (i, (sig, def)) in m.signals().enumerate() {
        if e2e.is_some_and(|e| sig == e.counter || sig == e.crc) {
            continue;
        }
        let phase = ((now_us / 1000 + 37 * i as u64) % 1000) as f64 / 1000.0;
        let _ = codec.set(p, sig, def.min + phase * (def.max - def.min));
    }
}

/// Runs `node`'s transmitter for `secs` of simulated time; returns (time, frame) in order.
fn run(codec: &Arc<Codec>, node: &str, faults: &FaultConfig, secs: f64) -> Vec<(u64, Frame)> {
    let mut tx = Transmitter::new(codec.clone(), node, faults).unwrap();
    let mut out = Vec::new();
    let ticks = (secs * 1e6) as u64 / TICK_US;
    for tick in 0..ticks {
        let now = tick * TICK_US;
        tx.tick(now, |m, p| fill(codec, now, m, p), |f| out.push((now, f)));
    }
    out
}

fn one(message: &str, start_s: f64, end_s: f64, fault: FaultKind) -> FaultConfig {
    FaultConfig {
        faults: vec![FaultSpec {
            message: message.into(),
            start_s,
            end_s,
            fault,
        }],
    }
}

const START: f64 = 0.2;
const END: f64 = 0.3;

fn in_window(t: u64) -> bool {
    (200_000..300_000).contains(&t)
}

/// Runs baseline and faulty, and checks the faulty stream is exactly `expected(baseline)`.
fn check(
    message: &str,
    fault: FaultKind,
    expected: impl Fn(&Codec, MessageHandle, Vec<(u64, Frame)>) -> Vec<(u64, Frame)>,
) {
    let codec = codec();
    let msg = codec.message(message).unwrap().handle();
    let baseline = run(&codec, "BENCH", &FaultConfig::default(), 0.5);
    let faulty = run(
        &codec,
        "BENCH",
        &one(message, START, END, fault.clone()),
        0.5,
    );
    let want = expected(&codec, msg, baseline.clone());
    assert_ne!(
        want, baseline,
        "{fault:?}: the expectation must differ from the baseline"
    );
    assert_eq!(faulty.len(), want.len(), "{fault:?}: frame count");
    for (i, (got, want)) in faulty.iter().zip(&want).enumerate() {
        assert_eq!(got, want, "{fault:?}: frame {i} differs");
    }
}

fn is_target(codec: &Codec, msg: MessageHandle, f: &Frame) -> bool {
    codec.lookup(f.id, f.extended) == Some(msg)
}

#[test]
fn drop_removes_exactly_the_window() {
    check("BENCH_TransSpeeds", FaultKind::Drop, |codec, msg, base| {
        base.into_iter()
            .filter(|(t, f)| !(is_target(codec, msg, f) && in_window(*t)))
            .collect()
    });
}

#[test]
fn delay_moves_exactly_the_window() {
    check(
        "BENCH_Engine",
        FaultKind::Delay { delay_ms: 3.0 },
        |codec, msg, base| {
            // Delayed frames move 3 ms on; a tick releases them before it builds its own.
            let mut out: Vec<(u64, bool, Frame)> = base
                .into_iter()
                .map(|(t, f)| {
                    let moved = is_target(codec, msg, &f) && in_window(t);
                    (if moved { t + 3000 } else { t }, moved, f)
                })
                .collect();
            out.sort_by_key(|&(t, moved, _)| (t, !moved)); // stable: send order kept
            let out: Vec<(u64, Frame)> = out.into_iter().map(|(t, _, f)| (t, f)).collect();
            out
        },
    );
}

#[test]
fn repeat_copies_exactly_the_window() {
    check(
        "BENCH_Engine",
        FaultKind::Repeat { copies: 2 },
        |codec, msg, base| {
            base.into_iter()
                .flat_map(|(t, f)| {
                    let n = if is_target(codec, msg, &f) && in_window(t) {
                        3
                    } else {
                        1
                    };
                    std::iter::repeat_n((t, f), n)
                })
                .collect()
        },
    );
}

#[test]
fn crc_corruption_changes_only_the_crc_byte() {
    check(
        "BENCH_ClutchFb",
        FaultKind::CrcCorrupt,
        |codec, msg, base| {
            let crc_byte = codec.def(msg).unwrap().e2e.unwrap().crc_byte;
            base.into_iter()
                .map(|(t, mut f)| {
                    if is_target(codec, msg, &f) && in_window(t) {
                        f.data[crc_byte] ^= 0xA5;
                        assert!(matches!(codec.decode(&f), Err(DecodeError::BadCrc { .. })));
                    }
                    (t, f)
                })
                .collect()
        },
    );
}

#[test]
fn counter_freeze_keeps_the_counter_with_a_valid_crc() {
    check(
        "BENCH_Engine",
        FaultKind::CounterFreeze,
        |codec, msg, base| {
            let mut frozen = None;
            base.into_iter()
                .map(|(t, mut f)| {
                    if is_target(codec, msg, &f) && in_window(t) {
                        let c = *frozen.get_or_insert(codec.counter_of(msg, f.data()).unwrap());
                        codec.write_counter(msg, &mut f, c);
                        codec.write_crc(msg, &mut f);
                    }
                    (t, f)
                })
                .collect()
        },
    );
}

#[test]
fn stuck_signal_holds_the_window_opening_value() {
    check(
        "BENCH_Engine",
        FaultKind::SignalStuck {
            signal: "EngineSpeed".into(),
            value: None,
        },
        |codec, msg, base| {
            let sig = codec
                .message_ref(msg)
                .unwrap()
                .signal("EngineSpeed")
                .unwrap();
            let mut held = None;
            base.into_iter()
                .map(|(t, mut f)| {
                    if is_target(codec, msg, &f) && in_window(t) {
                        let raw = *held.get_or_insert(codec.get_raw(f.data(), sig));
                        let mut p = codec.payload(msg);
                        p_copy(&mut p, &f, codec, msg);
                        let _ = codec.set_raw(&mut p, sig, raw);
                        f = codec.seal(&p, codec.counter_of(msg, f.data()).unwrap());
                    }
                    (t, f)
                })
                .collect()
        },
    );
}

#[test]
fn offset_signal_moves_only_that_signal() {
    check(
        "BENCH_Engine",
        FaultKind::SignalOffset {
            signal: "EngineSpeed".into(),
            offset: 250.0,
        },
        |codec, msg, base| {
            let sig = codec
                .message_ref(msg)
                .unwrap()
                .signal("EngineSpeed")
                .unwrap();
            base.into_iter()
                .map(|(t, mut f)| {
                    if is_target(codec, msg, &f) && in_window(t) {
                        let mut p = codec.payload(msg);
                        p_copy(&mut p, &f, codec, msg);
                        let _ = codec.set(&mut p, sig, codec.get(f.data(), sig) + 250.0);
                        f = codec.seal(&p, codec.counter_of(msg, f.data()).unwrap());
                    }
                    (t, f)
                })
                .collect()
        },
    );
}

/// Rebuilds a payload from a frame's signals (the test's own path, not the injector's).
fn p_copy(p: &mut Payload, f: &Frame, codec: &Codec, msg: MessageHandle) {
    for (sig, _) in codec.message_ref(msg).unwrap().signals() {
        let _ = codec.set_raw(p, sig, codec.get_raw(f.data(), sig));
    }
}

/// Feeds a TCU stream with `fault` to the bench's supervisor, tick by tick.
fn supervise(fault: Option<FaultConfig>) -> (RxSupervisor, Vec<(u64, bool, bool)>) {
    let codec = codec();
    let frames = run(&codec, "TCU", &fault.unwrap_or_default(), 1.0);
    let mut sup = RxSupervisor::new(codec.clone(), "TCU", SupervisionConfig::default());
    let health = sup.health();
    let mut flags = Vec::new();
    let mut next = frames.iter().peekable();
    for tick in 0..10_000u64 {
        let now = tick * TICK_US;
        while let Some((_, f)) = next.next_if(|(t, _)| *t <= now) {
            let _ = sup.on_frame(now, f);
        }
        sup.poll(now);
        flags.push((now, health.is_silent(), health.is_corrupt()));
    }
    (sup, flags)
}

#[test]
fn a_clean_peer_is_healthy() {
    let (sup, flags) = supervise(None);
    assert!(flags.iter().all(|&(_, s, c)| !s && !c));
    let s = sup.summary();
    assert_eq!(s.messages.len(), 4, "TCU sends four messages");
    for m in &s.messages {
        assert!(m.counts.received > 0, "{}", m.message);
        assert_eq!(
            (
                m.counts.timeouts,
                m.counts.crc_errors,
                m.counts.counter_repeated,
                m.counts.counter_skipped
            ),
            (0, 0, 0, 0),
            "{}",
            m.message
        );
    }
}

#[test]
fn a_dropped_message_makes_the_peer_silent_for_the_window() {
    let (sup, flags) = supervise(Some(one("TCU_ClutchCmd", START, END, FaultKind::Drop)));
    let silent: Vec<u64> = flags.iter().filter(|f| f.1).map(|f| f.0).collect();
    // 2 ms cycle, timeout 3 cycles: silent from 6 ms after the last frame until the first
    // frame after the window.
    assert_eq!(silent.first(), Some(&(198_000 + 6_000)));
    assert_eq!(silent.last(), Some(&(300_000 - 100)));
    let cmd = sup.codec_message_counts("TCU_ClutchCmd");
    assert_eq!(cmd.timeouts, 1);
    assert_eq!(
        cmd.counter_skipped, 0,
        "a timeout restarts the counter check"
    );
    assert_eq!(sup.health().silent_events(), 1);
}

#[test]
fn crc_errors_and_frozen_counters_make_the_peer_corrupt() {
    for fault in [FaultKind::CrcCorrupt, FaultKind::CounterFreeze] {
        let (sup, flags) = supervise(Some(one("TCU_ClutchCmd", START, END, fault.clone())));
        let corrupt: Vec<u64> = flags.iter().filter(|f| f.2).map(|f| f.0).collect();
        assert!(!corrupt.is_empty(), "{fault:?}");
        assert!(
            corrupt.iter().all(|&t| (200_000..302_000).contains(&t)),
            "{fault:?}"
        );
        let cmd = sup.codec_message_counts("TCU_ClutchCmd");
        match fault {
            // 50 frames in a 100 ms window at 2 ms.
            FaultKind::CrcCorrupt => assert_eq!(cmd.crc_errors, 50),
            _ => assert_eq!(cmd.counter_repeated, 49),
        }
        assert!(
            !flags.last().unwrap().2,
            "{fault:?}: healthy again after the window"
        );
    }
}

trait CountsByName {
    fn codec_message_counts(&self, name: &str) -> dct_can::supervision::MessageCounts;
}

impl CountsByName for RxSupervisor {
    fn codec_message_counts(&self, name: &str) -> dct_can::supervision::MessageCounts {
        self.summary()
            .messages
            .into_iter()
            .find(|m| m.message == name)
            .unwrap()
            .counts
    }
}

#[test]
fn a_short_drop_is_a_counter_skip_not_a_timeout() {
    // One 2 ms frame dropped: the gap (4 ms) stays under the 6 ms timeout.
    let (sup, flags) = supervise(Some(one("TCU_ClutchCmd", 0.2, 0.202, FaultKind::Drop)));
    assert!(flags.iter().all(|f| !f.1 && !f.2));
    let cmd = sup.codec_message_counts("TCU_ClutchCmd");
    assert_eq!(
        (cmd.timeouts, cmd.counter_skipped, cmd.frames_lost),
        (0, 1, 1)
    );
}

/// What a transmitter says is its next frame (its link may sleep until then) is when that
/// frame comes: no frame before it, and, unless a fault drops it, one at the first tick at
/// or after it. Delayed frames count: 0.35 ms lies between two ticks.
#[test]
fn the_next_due_time_is_when_the_next_frame_comes() {
    let codec = codec();
    let cases = [
        ("no fault", FaultConfig::default()),
        (
            "delay",
            one(
                "BENCH_Engine",
                START,
                END,
                FaultKind::Delay { delay_ms: 0.35 },
            ),
        ),
        (
            "repeat",
            one("BENCH_Engine", START, END, FaultKind::Repeat { copies: 2 }),
        ),
        ("drop", one("BENCH_ClutchFb", START, END, FaultKind::Drop)),
    ];
    for (name, faults) in &cases {
        let mut tx = Transmitter::new(codec.clone(), "BENCH", faults).unwrap();
        let mut due = tx.next_due_us().expect("the bench sends periodic frames");
        let mut delayed_seen = false;
        for tick in 0..5_000u64 {
            let now = tick * TICK_US;
            let mut frames = 0;
            tx.tick(now, |m, p| fill(&codec, now, m, p), |_| frames += 1);
            if now < due {
                assert_eq!(
                    frames, 0,
                    "{name}: a frame at {now} us, announced for {due} us"
                );
            } else if now < due + TICK_US && *name != "drop" {
                assert!(
                    frames > 0,
                    "{name}: nothing at {now} us, announced for {due} us"
                );
            }
            delayed_seen |= !due.is_multiple_of(TICK_US);
            due = tx.next_due_us().unwrap();
            assert!(
                due > now,
                "{name}: after the tick at {now} us, {due} us is not ahead"
            );
        }
        assert_eq!(
            delayed_seen,
            *name == "delay",
            "{name}: only the delay fault puts a frame off the tick grid"
        );
        if *name == "drop" {
            assert!(tx.counts().dropped_by_fault > 0);
        }
    }
}
