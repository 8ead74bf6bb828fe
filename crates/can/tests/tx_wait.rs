//! The tx thread's two ways of waiting: a poll stretched by the time scale, or parked in
//! the queue. Both deliver every frame, in order; a parked thread wakes for a frame sent
//! after a long idle stretch. No timing is asserted (the machine is shared): only that
//! frames arrive, and within generous bounds that say "woke", not "was fast".

use std::sync::Arc;
use std::time::{Duration, Instant};

use dct_can::link::{self, LinkConfig, TxWait};
use dct_can::{Bus, VirtualBus};
use dct_signals::{Codec, Frame};

fn frame(n: u16) -> Frame {
    let b = n.to_le_bytes();
    Frame::new(0x101, false, false, &[0, 0, b[0], b[1], 0, 0, 0, 0]).unwrap()
}

fn seq(f: &Frame) -> u16 {
    u16::from_le_bytes([f.data()[2], f.data()[3]])
}

/// Receives `n` frames at `peer` (10 s at most: a hang, not a timing figure).
fn receive(peer: &dyn Bus, n: usize) -> Vec<u16> {
    let start = Instant::now();
    let mut got = Vec::new();
    while got.len() < n && start.elapsed() < Duration::from_secs(10) {
        if let Ok(Some(rx)) = peer.recv(Duration::from_millis(20)) {
            got.push(seq(&rx.frame));
        }
    }
    got
}

fn config(wait: TxWait, time_scale: f64) -> LinkConfig {
    LinkConfig {
        tx_wait: wait,
        time_scale,
        thread_prefix: "test-can".into(),
        ..LinkConfig::default()
    }
}

#[test]
fn the_poll_is_simulated_time_stretched_by_the_time_scale() {
    let at = |scale: f64| config(TxWait::Poll, scale).tx_poll();
    assert_eq!(at(1.0), Duration::from_micros(100));
    assert_eq!(at(50.0), Duration::from_millis(5));
    assert_eq!(at(0.5), Duration::from_micros(50));
    assert_eq!(at(f64::NAN), Duration::from_micros(100), "not a scale: 1");
    assert_eq!(at(0.0), Duration::from_micros(100));
    assert_eq!(at(1e9), Duration::from_secs(1), "capped");
    let fine = LinkConfig {
        tx_poll_us: 1.0,
        ..config(TxWait::Poll, 1.0)
    };
    assert_eq!(fine.tx_poll(), Duration::from_micros(10), "floored");
}

fn every_frame_arrives_in_order(wait: TxWait, time_scale: f64) {
    let bus = VirtualBus::new("vbus0");
    let peer = bus.node(8192);
    let codec = Arc::new(Codec::embedded().unwrap());
    let clock: Arc<dyn dct_can::Clock> = Arc::new(dct_can::WallClock::new());
    let (port, handle) = link::start(
        Arc::new(bus.node(8192)),
        codec,
        clock,
        &config(wait, time_scale),
        None,
    )
    .unwrap();
    let n: u16 = 2000;
    for k in 0..n {
        // The queue holds 1024: wait for room rather than count a refusal.
        while !port.try_send(frame(k)) {
            std::thread::sleep(Duration::from_millis(1));
        }
        if k % 100 == 0 {
            std::thread::sleep(Duration::from_millis(2)); // let the thread go idle now and then
        }
    }
    let got = receive(&peer, usize::from(n));
    let report = handle.stop();
    assert_eq!(
        got,
        (0..n).collect::<Vec<_>>(),
        "{wait:?}: every frame, in order"
    );
    assert_eq!(report.counts.tx_frames, u64::from(n));
    assert_eq!(
        report.counts.tx_errors + report.counts.tx_dropped_link_down,
        0
    );
}

#[test]
fn a_polling_tx_thread_sends_every_frame_in_order() {
    every_frame_arrives_in_order(TxWait::Poll, 1.0);
}

#[test]
fn a_polling_tx_thread_at_time_scale_50_sends_every_frame_in_order() {
    every_frame_arrives_in_order(TxWait::Poll, 50.0);
}

#[test]
fn a_parked_tx_thread_sends_every_frame_in_order() {
    every_frame_arrives_in_order(TxWait::Block, 1.0);
}

#[test]
fn a_parked_tx_thread_wakes_for_a_frame_after_a_long_idle_stretch() {
    let bus = VirtualBus::new("vbus0");
    let peer = bus.node(64);
    let codec = Arc::new(Codec::embedded().unwrap());
    let clock: Arc<dyn dct_can::Clock> = Arc::new(dct_can::WallClock::new());
    let (port, handle) = link::start(
        Arc::new(bus.node(64)),
        codec,
        clock,
        &config(TxWait::Block, 1.0),
        None,
    )
    .unwrap();
    // Idle across several of its stop-check timeouts (recv_poll_ms, 5 ms).
    std::thread::sleep(Duration::from_millis(60));
    assert!(port.try_send(frame(7)));
    assert_eq!(
        receive(&peer, 1),
        vec![7],
        "the parked thread woke and sent"
    );
    // And it stops promptly when asked while parked (a hang would fail the test run).
    let report = handle.stop();
    assert_eq!(report.counts.tx_frames, 1);
}

#[test]
fn the_threads_carry_the_prefix_in_their_names() {
    let bus = VirtualBus::new("vbus0");
    let codec = Arc::new(Codec::embedded().unwrap());
    let clock: Arc<dyn dct_can::Clock> = Arc::new(dct_can::WallClock::new());
    let cfg = LinkConfig {
        thread_prefix: "names-can".into(),
        ..LinkConfig::default()
    };
    let (_port, handle) = link::start(
        Arc::new(bus.node(64)),
        codec,
        clock,
        &cfg,
        Some(Box::new(std::io::sink())),
    )
    .unwrap();
    let wanted = ["names-can-rx", "names-can-tx", "names-can-log"];
    let names = || -> Vec<String> {
        std::fs::read_dir("/proc/self/task")
            .unwrap()
            .filter_map(|e| std::fs::read_to_string(e.ok()?.path().join("comm")).ok())
            .map(|s| s.trim().to_string())
            .collect()
    };
    // A new thread names itself when it first runs: look until it has (10 s: a hang).
    let start = Instant::now();
    let mut seen = names();
    while !wanted.iter().all(|w| seen.iter().any(|n| n == w))
        && start.elapsed() < Duration::from_secs(10)
    {
        std::thread::sleep(Duration::from_millis(5));
        seen = names();
    }
    handle.stop();
    for want in wanted {
        assert!(seen.iter().any(|n| n == want), "{want} not in {seen:?}");
    }
}
