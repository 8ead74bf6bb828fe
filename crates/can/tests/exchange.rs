//! The bench <-> TCU exchange end to end: over the virtual bus here, over SocketCAN on a
//! vcan interface where the kernel has one.

mod common;

use std::io::Read;
use std::sync::Arc;
use std::time::Duration;

use dct_can::candump::parse_line;
use dct_can::{Bus, FloodConfig, SocketCanBus, SystemClock, VirtualBus};
use dct_signals::Codec;

use common::{check_exchange, run_exchange};

#[test]
fn virtual_bus_carries_the_exchange_and_logs_both_directions() {
    let bus = VirtualBus::new("vbus0");
    let clock = Arc::new(SystemClock::new());
    let log = tempfile::NamedTempFile::new().unwrap();
    let out = log.reopen().unwrap();
    let x = run_exchange(
        Arc::new(bus.node(4096)),
        Arc::new(bus.node(4096)),
        clock,
        Duration::from_millis(600),
        Some(Box::new(out)),
    );
    check_exchange(&x);

    // The candump log holds both directions, every line parses and decodes.
    let mut text = String::new();
    log.reopen().unwrap().read_to_string(&mut text).unwrap();
    let codec = Codec::embedded().unwrap();
    let (mut from_bench, mut from_tcu) = (0, 0);
    for line in text.lines() {
        let l = parse_line(line).unwrap();
        assert_eq!(l.iface, "vbus0");
        let rx = codec.decode(&l.frame).unwrap();
        match codec.def(rx.msg).unwrap().transmitter.as_deref() {
            Some("BENCH") => from_bench += 1,
            Some("TCU") => from_tcu += 1,
            other => panic!("frame from {other:?}"),
        }
    }
    assert_eq!(from_bench as u64, x.bench_link.counts.tx_frames);
    assert_eq!(from_tcu as u64, x.bench_link.counts.rx_frames);
    assert_eq!(x.bench_link.counts.log_overflow, 0);
}

#[test]
fn a_flood_of_unknown_ids_is_counted_and_harmless() {
    let bus = VirtualBus::new("vbus0");
    let flood = bus
        .spawn_flood(FloodConfig {
            rate_hz: 10_000.0,
            duration: None,
            ..FloodConfig::default()
        })
        .unwrap();
    let x = run_exchange(
        Arc::new(bus.node(8192)),
        Arc::new(bus.node(8192)),
        Arc::new(SystemClock::new()),
        Duration::from_millis(600),
        None,
    );
    let sent = flood.stop();
    assert!(sent > 0);
    check_exchange(&x);
    // Counted by the rx threads and kept off the simulation threads' queues.
    let (bench, tcu) = (
        x.bench_link.counts.rx_unknown_id,
        x.tcu_link.counts.rx_unknown_id,
    );
    assert!(
        bench > 0 && tcu > 0 && bench <= sent && tcu <= sent,
        "{bench} {tcu} of {sent}"
    );
    assert_eq!((x.bench_rx.unknown_id, x.tcu_rx.unknown_id), (0, 0));
}

/// The same exchange over SocketCAN. Needs a vcan interface (the VM harness in
/// scripts/vcan-vm/ provides one): DCT_VCAN_IFACE names it, default vcan0.
#[test]
#[ignore = "needs a vcan interface: run by the VM harness with --run-ignored only"]
fn vcan_carries_the_exchange() {
    let iface = std::env::var("DCT_VCAN_IFACE").unwrap_or_else(|_| "vcan0".into());
    let open = || SocketCanBus::open(&iface);
    let (bench, tcu) = match (open(), open()) {
        (Ok(a), Ok(b)) => (a, b),
        (Err(e), _) | (_, Err(e)) => {
            eprintln!("SKIPPED: no vcan interface ({iface}: {e})");
            assert!(
                std::env::var("DCT_ALLOW_NO_VCAN").is_ok_and(|v| v == "1"),
                "no vcan interface {iface}: {e}; set DCT_ALLOW_NO_VCAN=1 to accept"
            );
            return;
        }
    };
    assert!(
        bench.has_kernel_timestamps(),
        "SocketCAN gave no kernel receive timestamps"
    );
    eprintln!("vcan {iface}: CAN FD {}", bench.fd_capable());
    let x = run_exchange(
        Arc::new(bench),
        Arc::new(tcu),
        Arc::new(SystemClock::new()),
        Duration::from_millis(600),
        None,
    );
    check_exchange(&x);
}
