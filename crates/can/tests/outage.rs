//! A lost interface is reported, retried, and its duration measured; the run goes on.

use std::sync::Arc;
use std::time::{Duration, Instant};

use dct_can::link::{self, LinkConfig};
use dct_can::{Bus, ManualClock, VirtualBus};
use dct_signals::{Codec, Frame};

/// Waits (up to 10 s: a condition, not a timing assertion) until `cond` holds.
fn wait_for(what: &str, cond: impl Fn() -> bool) {
    let start = Instant::now();
    while !cond() {
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "never happened: {what}"
        );
        std::thread::sleep(Duration::from_millis(1));
    }
}

#[test]
fn a_lost_interface_is_retried_and_its_outage_measured() {
    let clock = Arc::new(ManualClock::new(1_000_000_000_000));
    let bus = VirtualBus::with_clock("vbus0", clock.clone());
    let peer = bus.node(4096);
    let codec = Arc::new(Codec::embedded().unwrap());
    let cfg = LinkConfig {
        retry_ms: 2.0,
        ..LinkConfig::default()
    };
    let (port, handle) =
        link::start(Arc::new(bus.node(4096)), codec, clock.clone(), &cfg, None).unwrap();
    let frame = Frame::new(0x101, false, false, &[0; 8]).unwrap();

    assert!(port.try_send(frame));
    wait_for("first frame", || handle.counts().tx_frames == 1);

    bus.set_link_up(false);
    wait_for("loss noticed", || !port.link_up());
    // Frames sent while the link is down are dropped and counted, not queued forever.
    assert!(port.try_send(frame));
    wait_for("drop counted", || handle.counts().tx_dropped_link_down >= 1);

    clock.advance_ns(2_500_000_000); // 2.5 s of outage on the bus clock
    bus.set_link_up(true);
    wait_for("link back", || port.link_up());

    assert!(port.try_send(frame));
    wait_for("sent again", || handle.counts().tx_frames == 2);
    assert!(peer.recv(Duration::from_secs(5)).unwrap().is_some());

    let report = handle.stop();
    assert_eq!(report.counts.outages, 1);
    assert_eq!(report.outages.len(), 1);
    assert_eq!(report.outages[0].duration_s, 2.5);
    assert_eq!(report.down_total_s, 2.5);
    assert!(!report.down_at_end);
    let json = serde_json::to_string(&report).unwrap();
    assert!(json.contains("\"down_total_s\":2.5"), "{json}");
}

#[test]
fn an_outage_still_open_at_the_end_counts_too() {
    let clock = Arc::new(ManualClock::new(0));
    let bus = VirtualBus::with_clock("vbus0", clock.clone());
    let codec = Arc::new(Codec::embedded().unwrap());
    let (port, handle) = link::start(
        Arc::new(bus.node(16)),
        codec,
        clock.clone(),
        &LinkConfig::default(),
        None,
    )
    .unwrap();
    bus.set_link_up(false);
    wait_for("loss noticed", || !port.link_up());
    clock.advance_ns(1_000_000_000);
    let report = handle.stop();
    assert!(report.down_at_end);
    assert_eq!(report.down_total_s, 1.0);
}
