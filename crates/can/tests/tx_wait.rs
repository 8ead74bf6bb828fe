//! The tx thread's ways of waiting: a poll stretched by the time scale, a sleep until the
//! sender's announced next frame, or parked in the queue. All deliver every frame, in
//! order; a parked thread wakes for a frame sent after a long idle stretch. No timing is
//! asserted (the machine is shared): only that frames arrive, and within generous bounds
//! that say "woke", not "was fast".

use std::sync::Arc;
use std::time::{Duration, Instant};

use crossbeam_channel::Receiver;

use dct_can::link::{self, LinkConfig, LinkHandle, SimPort, TxWait};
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

/// A link with `wait` on a new virtual bus, and its peer there (both with room for
/// `buffer` frames).
fn start(
    wait: TxWait,
    time_scale: f64,
    clock: Arc<dyn dct_can::Clock>,
    buffer: usize,
) -> (SimPort, LinkHandle, impl Bus) {
    let bus = VirtualBus::new("vbus0");
    let peer = bus.node(buffer);
    let codec = Arc::new(Codec::embedded().unwrap());
    let (port, handle) = link::start(
        Arc::new(bus.node(buffer)),
        codec,
        clock,
        &config(wait, time_scale),
        None,
    )
    .unwrap();
    (port, handle, peer)
}

fn wall_clock() -> Arc<dyn dct_can::Clock> {
    Arc::new(dct_can::WallClock::new())
}

fn every_frame_arrives_in_order(wait: TxWait, time_scale: f64) {
    let (port, handle, peer) = start(wait, time_scale, wall_clock(), 8192);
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
    let latency = report
        .tx_latency
        .expect("frames were sent: their latency too");
    assert_eq!(
        latency.frames,
        u64::from(n),
        "{wait:?}: every frame measured"
    );
    assert!(
        latency.p50_us <= latency.p99_us && latency.p99_us <= latency.max_us,
        "{latency:?}"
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
fn an_announcing_tx_thread_without_announcements_sends_every_frame_in_order() {
    every_frame_arrives_in_order(TxWait::Announced, 1.0);
}

#[test]
fn an_announcing_tx_thread_sleeps_until_the_announced_frame_and_still_sends_an_early_one() {
    // A clock that stands still: the announced time stays 10 s ahead all through the test.
    let clock = Arc::new(dct_can::ManualClock::new(1_000_000_000));
    let (port, handle, peer) = start(TxWait::Announced, 1.0, clock.clone(), 64);
    port.announce_next_frames_at(11_000_000_000);
    std::thread::sleep(Duration::from_millis(100));
    let looks = handle.counts().tx_empty_looks;
    // Polling every 100 us would look about 1000 times in 100 ms; sleeping in stop-check
    // waits (recv_poll_ms, 5 ms) about 20. A busy machine only makes sleeps longer.
    assert!(
        (1..=60).contains(&looks),
        "{looks} looks at the empty queue in 100 ms"
    );
    // A frame queued before its announced time is still sent, within the stop-check wait.
    assert!(port.try_send(frame(9)));
    assert_eq!(receive(&peer, 1), vec![9]);
    // Once the announced time has come, the thread looks often (a tenth of the poll) until
    // the frames are there: they go out although the clock no longer moves.
    clock.set_ns(11_000_000_000);
    assert!(port.try_send(frame(10)));
    assert_eq!(receive(&peer, 1), vec![10]);
    let report = handle.stop();
    assert_eq!(report.counts.tx_frames, 2);
}

#[test]
fn a_parked_tx_thread_sends_every_frame_in_order() {
    every_frame_arrives_in_order(TxWait::Block, 1.0);
}

#[test]
fn a_parked_tx_thread_wakes_for_a_frame_after_a_long_idle_stretch() {
    let (port, handle, peer) = start(TxWait::Block, 1.0, wall_clock(), 64);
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
    let clock = wall_clock();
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

/// A bus that takes `step_ns` of the manual clock for every frame it sends, and sends only
/// when the test lets it (one token per frame): so every frame queued before the first
/// token was stamped at the same instant, and the clock moves only in `send`.
struct SlowBus<B> {
    inner: B,
    clock: Arc<dct_can::ManualClock>,
    step_ns: u64,
    gate: Receiver<()>,
}

impl<B: Bus> Bus for SlowBus<B> {
    fn name(&self) -> &str {
        self.inner.name()
    }
    fn fd_capable(&self) -> bool {
        self.inner.fd_capable()
    }
    fn send(&self, frame: &Frame) -> Result<(), dct_can::BusError> {
        // No token within 10 s: the test is over (or hung); send anyway and let it fail.
        let _ = self.gate.recv_timeout(Duration::from_secs(10));
        self.clock.advance_ns(self.step_ns);
        self.inner.send(frame)
    }
    fn recv(&self, timeout: Duration) -> Result<Option<dct_can::RxFrame>, dct_can::BusError> {
        self.inner.recv(timeout)
    }
    fn reconnect(&self) -> Result<(), dct_can::BusError> {
        self.inner.reconnect()
    }
}

#[test]
fn the_report_gives_how_long_frames_waited_between_queue_and_bus() {
    let clock = Arc::new(dct_can::ManualClock::new(1_000_000_000));
    let bus = VirtualBus::new("vbus0");
    let peer = bus.node(64);
    let (open, gate) = crossbeam_channel::unbounded();
    let slow = SlowBus {
        inner: bus.node(64),
        clock: clock.clone(),
        step_ns: 250_000,
        gate,
    };
    let codec = Arc::new(Codec::embedded().unwrap());
    let (port, handle) = link::start(
        Arc::new(slow),
        codec,
        clock,
        &config(TxWait::Poll, 1.0),
        None,
    )
    .unwrap();
    // Four frames queued at one instant; the bus takes 250 us for each, so they leave
    // 250, 500, 750 and 1000 us after they were queued.
    for k in 0..4 {
        assert!(port.try_send(frame(k)));
    }
    for _ in 0..4 {
        open.send(()).unwrap();
    }
    assert_eq!(receive(&peer, 4), vec![0, 1, 2, 3]);
    let latency = handle.stop().tx_latency.expect("four frames sent");
    assert_eq!(latency.frames, 4);
    let near = |got: f64, want: f64| (got - want).abs() <= want * 1e-3;
    assert!(near(latency.p50_us, 500.0), "{latency:?}");
    assert!(near(latency.max_us, 1000.0), "{latency:?}");
    assert!(near(latency.p99_us, 1000.0), "{latency:?}");
}
