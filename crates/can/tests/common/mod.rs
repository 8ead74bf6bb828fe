//! The bench <-> TCU exchange, run over any pair of buses (virtual or vcan).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use dct_can::link::{self, LinkConfig, LinkReport};
use dct_can::{
    Bus, Clock, FaultConfig, RxSupervisor, SupervisionConfig, SupervisionSummary, Transmitter,
};
use dct_signals::Codec;

pub struct Exchange {
    pub bench_link: LinkReport,
    pub tcu_link: LinkReport,
    pub bench_rx: SupervisionSummary,
    pub tcu_rx: SupervisionSummary,
    /// (odd input shaft speed the bench sent, clutch 1 target the TCU answered) pairs
    /// seen by the bench.
    pub echoes: Vec<(f64, f64)>,
    pub bench_sent_speeds: Vec<f64>,
}

/// The TCU answers each input shaft speed with a clutch force of `2 × speed` N: the bench
/// can check that what comes back is what it sent.
pub fn run_exchange(
    bench_bus: Arc<dyn Bus>,
    tcu_bus: Arc<dyn Bus>,
    clock: Arc<dyn Clock>,
    duration: Duration,
    log: Option<Box<dyn std::io::Write + Send>>,
) -> Exchange {
    let codec = Arc::new(Codec::embedded().unwrap());
    let cfg = LinkConfig::default();
    let sup_cfg = SupervisionConfig {
        // Shared 2-core machine: a generous timeout keeps scheduling noise out of it.
        timeout_cycles: 50.0,
        ..SupervisionConfig::default()
    };
    let (bench_port, bench_handle) =
        link::start(bench_bus, codec.clone(), clock.clone(), &cfg, log).unwrap();
    let (tcu_port, tcu_handle) = link::start(tcu_bus, codec.clone(), clock, &cfg, None).unwrap();

    let speeds = codec.message("BENCH_TransSpeeds").unwrap();
    let odd = speeds.signal("InputShaftOddSpeed").unwrap();
    let cmd = codec.message("TCU_ClutchCmd").unwrap();
    let c1 = cmd.signal("Clutch1ForceTarget").unwrap();
    let speeds_h = speeds.handle();
    let cmd_h = cmd.handle();

    let stop = Arc::new(AtomicBool::new(false));
    let tcu = {
        let (codec, stop, sup_cfg) = (codec.clone(), stop.clone(), sup_cfg.clone());
        std::thread::spawn(move || {
            let mut tx = Transmitter::new(codec.clone(), "TCU", &FaultConfig::default()).unwrap();
            let mut sup = RxSupervisor::new(codec.clone(), "BENCH", sup_cfg);
            let start = Instant::now();
            let mut last_speed = 0.0;
            while !stop.load(Ordering::Acquire) {
                let now = start.elapsed().as_micros() as u64;
                while let Some(rx) = tcu_port.try_recv() {
                    if let Ok(a) = sup.on_frame(now, &rx.frame) {
                        if a.msg == speeds_h && a.is_fresh() {
                            last_speed = codec.get(rx.frame.data(), odd);
                        }
                    }
                }
                sup.poll(now);
                tx.tick(
                    now,
                    |m, p| {
                        if m == cmd_h {
                            let _ = codec.set(p, c1, 2.0 * last_speed);
                        }
                    },
                    |f| {
                        tcu_port.try_send(f);
                    },
                );
                std::thread::sleep(Duration::from_micros(500));
            }
            sup.summary()
        })
    };

    let mut tx = Transmitter::new(codec.clone(), "BENCH", &FaultConfig::default()).unwrap();
    let mut sup = RxSupervisor::new(codec.clone(), "TCU", sup_cfg);
    let mut echoes = Vec::new();
    let mut sent = Vec::new();
    let start = Instant::now();
    while start.elapsed() < duration {
        let now = start.elapsed().as_micros() as u64;
        while let Some(rx) = bench_port.try_recv() {
            if let Ok(a) = sup.on_frame(now, &rx.frame) {
                if a.msg == cmd_h {
                    echoes.push((0.0, codec.get(rx.frame.data(), c1)));
                }
            }
        }
        sup.poll(now);
        // Speeds on a 0.5 rpm grid, different every frame.
        let speed = 1000.0 + (now / 5000) as f64 * 0.5;
        tx.tick(
            now,
            |m, p| {
                if m == speeds_h {
                    let _ = codec.set(p, odd, speed);
                    sent.push(speed);
                }
            },
            |f| {
                bench_port.try_send(f);
            },
        );
        std::thread::sleep(Duration::from_micros(500));
    }
    // Links first: a TCU that stopped reading while its link still runs would overflow.
    let bench_link = bench_handle.stop();
    let tcu_link = tcu_handle.stop();
    stop.store(true, Ordering::Release);
    let tcu_rx = tcu.join().unwrap();
    Exchange {
        bench_link,
        tcu_link,
        bench_rx: sup.summary(),
        tcu_rx,
        echoes,
        bench_sent_speeds: sent,
    }
}

/// What every exchange must show, whatever the bus.
pub fn check_exchange(x: &Exchange) {
    // Both sides received every message of the other, valid and in sequence.
    for (side, s) in [("bench", &x.bench_rx), ("tcu", &x.tcu_rx)] {
        assert!(!s.messages.is_empty(), "{side}: nothing supervised");
        for m in &s.messages {
            assert!(m.counts.received > 0, "{side}: no {} received", m.message);
            assert_eq!(m.counts.crc_errors, 0, "{side}: {}", m.message);
            assert_eq!(m.counts.wrong_length, 0, "{side}: {}", m.message);
            assert_eq!(m.counts.counter_repeated, 0, "{side}: {}", m.message);
            assert_eq!(
                m.counts.counter_skipped, 0,
                "{side}: {} lost frames",
                m.message
            );
        }
        assert_eq!(s.foreign, 0, "{side}");
    }
    // Every clutch target that came back is twice a speed the bench sent (0 before the
    // TCU has seen one).
    assert!(!x.echoes.is_empty());
    let mut nonzero = 0;
    for &(_, force) in &x.echoes {
        if force == 0.0 {
            continue;
        }
        nonzero += 1;
        let speed = force / 2.0;
        assert!(
            x.bench_sent_speeds.iter().any(|s| (s - speed).abs() < 0.25),
            "clutch target {force} N answers no speed the bench sent"
        );
    }
    assert!(nonzero > 0, "the TCU never answered a speed");
    // Nothing lost in the link queues.
    for l in [&x.bench_link, &x.tcu_link] {
        assert_eq!(l.counts.rx_queue_overflow, 0);
        assert_eq!(l.counts.tx_queue_overflow, 0);
        assert_eq!(l.counts.outages, 0);
        assert!(l.counts.tx_frames > 0 && l.counts.rx_frames > 0);
    }
    // Periods were measured for the bench's periodic messages.
    let fb = x
        .bench_link
        .periods
        .iter()
        .find(|p| p.message == "BENCH_ClutchFb")
        .unwrap();
    assert_eq!(fb.nominal_ms, 2.0);
    assert!(fb.intervals > 0 && fb.mean_ms > 0.0 && fb.max_ms >= fb.mean_ms);
}
