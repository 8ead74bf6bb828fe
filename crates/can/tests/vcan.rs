//! SocketCAN on a real vcan interface: kernel receive timestamps, a lost interface, CAN FD.
//! All ignored: they need a kernel with vcan and root (`ip link`), which the VM harness in
//! scripts/vcan-vm/ provides:
//!
//! `scripts/vcan-vm/nextest -p dct-can -- --run-ignored only -E 'test(/vcan/)'`
//!
//! nextest runs tests in parallel processes, so the tests that take an interface down or
//! change its MTU make interfaces of their own (`ip link add ... type vcan`) and leave vcan0
//! to the exchange test. Without vcan they print `SKIPPED: ...` and fail unless
//! `DCT_ALLOW_NO_VCAN=1` is set.

use std::process::Command;
use std::sync::Arc;
use std::time::{Duration, Instant};

use dct_can::link::{self, LinkConfig};
use dct_can::socketcan_bus::iface_state;
use dct_can::{Bus, SocketCanBus, SystemClock, TimestampSource};
use dct_signals::Frame;

/// Reports a missing vcan loudly; fails unless the opt-out is set. `false`: skip the test.
fn vcan_available(what: &str) -> bool {
    eprintln!("SKIPPED: {what}");
    assert!(
        std::env::var("DCT_ALLOW_NO_VCAN").is_ok_and(|v| v == "1"),
        "{what}; set DCT_ALLOW_NO_VCAN=1 to accept"
    );
    false
}

/// Runs `ip ARGS`; the error says what failed.
fn ip(args: &[&str]) -> Result<(), String> {
    let out = Command::new("ip")
        .args(args)
        .output()
        .map_err(|e| format!("cannot run ip {}: {e}", args.join(" ")))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "ip {} failed: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

/// A vcan interface of this test's own, up, with `mtu` (16 classic, 72 CAN FD).
fn own_vcan(name: &str, mtu: u32) -> Result<(), String> {
    if iface_state(name).is_none() {
        ip(&["link", "add", "dev", name, "type", "vcan"])?;
    }
    // vcan refuses an MTU change while it is up.
    ip(&["link", "set", name, "down"])?;
    ip(&["link", "set", name, "mtu", &mtu.to_string()])?;
    ip(&["link", "set", name, "up"])?;
    match iface_state(name) {
        Some(s) if s.up && s.mtu == mtu => Ok(()),
        other => Err(format!("{name} is not up with MTU {mtu}: {other:?}")),
    }
}

/// Waits (up to `limit`: a condition, not a timing assertion) until `cond` holds.
fn wait_for(what: &str, limit: Duration, mut cond: impl FnMut() -> bool) {
    let start = Instant::now();
    while !cond() {
        assert!(start.elapsed() < limit, "never happened: {what}");
        std::thread::sleep(Duration::from_millis(2));
    }
}

fn recv_one(bus: &SocketCanBus) -> Option<dct_can::RxFrame> {
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(10) {
        if let Ok(Some(f)) = bus.recv(Duration::from_millis(100)) {
            return Some(f);
        }
    }
    None
}

#[test]
#[ignore = "needs a vcan interface: run by the VM harness with --run-ignored only"]
fn vcan_kernel_receive_timestamps_are_present_and_monotonic() {
    let iface = std::env::var("DCT_VCAN_IFACE").unwrap_or_else(|_| "vcan0".into());
    let (tx, rx) = match (SocketCanBus::open(&iface), SocketCanBus::open(&iface)) {
        (Ok(a), Ok(b)) => (a, b),
        (Err(e), _) | (_, Err(e)) => {
            vcan_available(&format!("no vcan interface ({iface}: {e})"));
            return;
        }
    };
    assert!(rx.has_kernel_timestamps(), "SO_TIMESTAMPNS refused");
    // An identifier of this test's own: the exchange test may share vcan0.
    const ID: u32 = 0x7E5;
    let n = 200u32;
    let before_ns = wall_ns();
    for i in 0..n {
        let f = Frame::new(ID, false, false, &i.to_le_bytes()).unwrap();
        tx.send(&f).unwrap();
        if i % 20 == 0 {
            // Spread the frames out a little, so that equal stamps would mean a bug.
            std::thread::sleep(Duration::from_micros(200));
        }
    }
    let mut stamps = Vec::new();
    let start = Instant::now();
    while stamps.len() < n as usize && start.elapsed() < Duration::from_secs(20) {
        let Ok(Some(f)) = rx.recv(Duration::from_millis(100)) else {
            continue;
        };
        if f.frame.id != ID {
            continue;
        }
        assert_eq!(f.source, TimestampSource::Kernel, "frame {}", stamps.len());
        let seq = u32::from_le_bytes(f.frame.data()[..4].try_into().unwrap());
        assert_eq!(seq, stamps.len() as u32, "frames out of order");
        stamps.push(f.timestamp_ns);
    }
    let after_ns = wall_ns();
    assert_eq!(stamps.len(), n as usize, "frames lost");
    for (i, w) in stamps.windows(2).enumerate() {
        assert!(
            w[1] >= w[0],
            "stamp {} goes back: {} -> {}",
            i + 1,
            w[0],
            w[1]
        );
    }
    let first = stamps[0];
    let last = stamps[stamps.len() - 1];
    assert!(last > first, "all stamps equal: not real timestamps");
    // Kernel stamps are wall-clock (CLOCK_REALTIME): within the time the test ran.
    assert!(
        first >= before_ns && last <= after_ns,
        "stamps {first}..{last} outside the run {before_ns}..{after_ns}"
    );
    eprintln!(
        "{n} kernel stamps on {iface}, monotonic, spanning {:.3} ms",
        (last - first) as f64 / 1e6
    );
}

fn wall_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

#[test]
#[ignore = "needs a vcan interface and root: run by the VM harness with --run-ignored only"]
fn vcan_lost_interface_is_reported_retried_and_timed() {
    const IFACE: &str = "vcanlost0";
    if let Err(e) = own_vcan(IFACE, 16) {
        vcan_available(&format!("cannot make a vcan interface ({e})"));
        return;
    }
    let bus = SocketCanBus::open(IFACE).unwrap();
    let peer = SocketCanBus::open(IFACE).unwrap();
    let codec = Arc::new(dct_signals::Codec::embedded().unwrap());
    let cfg = LinkConfig {
        retry_ms: 20.0,
        ..LinkConfig::default()
    };
    let (port, handle) = link::start(
        Arc::new(bus),
        codec,
        Arc::new(SystemClock::new()),
        &cfg,
        None,
    )
    .unwrap();
    let frame = Frame::new(0x101, false, false, &[0; 8]).unwrap();
    assert!(port.try_send(frame));
    let got = recv_one(&peer).expect("the first frame never arrived");
    assert_eq!(got.frame, frame);

    // Down for about a second, measured around the two commands.
    let t_down = Instant::now();
    ip(&["link", "set", IFACE, "down"]).unwrap();
    let t_down_done = Instant::now();
    // The rx thread sees ENETDOWN on its socket; sending also fails while down.
    wait_for("loss noticed", Duration::from_secs(30), || {
        port.try_send(frame);
        !port.link_up()
    });
    wait_for("drops counted", Duration::from_secs(30), || {
        port.try_send(frame);
        handle.counts().tx_dropped_link_down >= 1
    });
    let held = Duration::from_secs(1);
    if let Some(rest) = held.checked_sub(t_down_done.elapsed()) {
        std::thread::sleep(rest);
    }
    let t_up = Instant::now();
    ip(&["link", "set", IFACE, "up"]).unwrap();
    wait_for("link back", Duration::from_secs(30), || port.link_up());
    let t_back = Instant::now();

    // Traffic flows again: the peer's socket saw the loss too and may need a fresh one.
    let _ = peer.reconnect();
    while peer
        .recv(Duration::from_millis(1))
        .is_ok_and(|f| f.is_some())
    {}
    wait_for("frames again", Duration::from_secs(30), || {
        port.try_send(frame);
        matches!(peer.recv(Duration::from_millis(20)), Ok(Some(_)))
    });

    let report = handle.stop();
    eprintln!(
        "outages {:?}, down_total_s {:.3}; commands: down..up {:.3} s, down..back {:.3} s",
        report.outages,
        report.down_total_s,
        (t_up - t_down_done).as_secs_f64(),
        (t_back - t_down).as_secs_f64()
    );
    assert_eq!(report.counts.outages, 1, "{report:?}");
    assert_eq!(report.outages.len(), 1);
    assert!(!report.down_at_end);
    assert!(report.counts.tx_dropped_link_down >= 1);
    // Generous bounds (the VM is slow): the outage lies between "after down returned,
    // until up started" (less the time to notice) and "before down, until seen back".
    let d = report.outages[0].duration_s;
    let lower = (t_up - t_down_done).as_secs_f64() * 0.5;
    let upper = (t_back - t_down).as_secs_f64() + 1.0;
    assert!(
        (lower..=upper).contains(&d),
        "outage {d:.3} s outside [{lower:.3}, {upper:.3}]"
    );
    assert!((report.down_total_s - d).abs() < 1e-9);
    let _ = ip(&["link", "del", IFACE]);
}

#[test]
#[ignore = "needs a vcan interface and root: run by the VM harness with --run-ignored only"]
fn vcan_fd_frames_round_trip_at_mtu_72() {
    const IFACE: &str = "vcanfd0";
    if let Err(e) = own_vcan(IFACE, 72) {
        vcan_available(&format!("cannot make a CAN FD vcan interface ({e})"));
        return;
    }
    let tx = SocketCanBus::open(IFACE).unwrap();
    let rx = SocketCanBus::open(IFACE).unwrap();
    assert!(tx.fd_capable() && rx.fd_capable(), "MTU 72 but no CAN FD");
    let mut sent = Vec::new();
    // Every FD length, with and without bit rate switch, standard and extended ids, and a
    // classic frame on the same FD socket.
    for (i, len) in [0usize, 1, 8, 12, 16, 20, 24, 32, 48, 64]
        .into_iter()
        .enumerate()
    {
        let data: Vec<u8> = (0..len)
            .map(|b| (b as u8).wrapping_mul(7) ^ i as u8)
            .collect();
        let extended = i % 2 == 1;
        let id = if extended {
            0x18DA_F100 + i as u32
        } else {
            0x600 + i as u32
        };
        let mut f = Frame::new(id, extended, true, &data).unwrap();
        f.brs = i % 3 == 0;
        sent.push(f);
    }
    sent.push(Frame::new(0x123, false, false, &[1, 2, 3, 4, 5, 6, 7, 8]).unwrap());
    for f in &sent {
        tx.send(f).unwrap();
    }
    for (i, want) in sent.iter().enumerate() {
        let got = recv_one(&rx).unwrap_or_else(|| panic!("frame {i} never arrived"));
        assert_eq!(&got.frame, want, "frame {i}");
        assert_eq!(got.source, TimestampSource::Kernel);
    }
    // A classic-only interface refuses FD frames cleanly, without a panic.
    if own_vcan("vcanclassic0", 16).is_ok() {
        let classic = SocketCanBus::open("vcanclassic0").unwrap();
        assert!(!classic.fd_capable());
        assert!(classic.send(&sent[9]).is_err());
        let _ = ip(&["link", "del", "vcanclassic0"]);
    }
    let _ = ip(&["link", "del", IFACE]);
    eprintln!("{} frames round-tripped on {IFACE} (MTU 72)", sent.len());
}
