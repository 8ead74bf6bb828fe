//! Writes a short candump -L log of the bench's frames on a virtual bus, to check the
//! log against other tools: `cargo run -p dct-can --example candump_demo -- out.log`.

use std::sync::Arc;
use std::time::{Duration, Instant};

use dct_can::link::{self, LinkConfig};
use dct_can::{FaultConfig, SystemClock, Transmitter, VirtualBus};
use dct_signals::Codec;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args()
        .nth(1)
        .ok_or("usage: candump_demo OUT.log")?;
    let codec = Arc::new(Codec::embedded()?);
    let bus = VirtualBus::new("vcan0");
    let _listener = bus.node(4096);
    let log = std::fs::File::create(&path)?;
    let clock = Arc::new(SystemClock::new());
    let (port, handle) = link::start(
        Arc::new(bus.node(4096)),
        codec.clone(),
        clock,
        &LinkConfig::default(),
        Some(Box::new(log)),
    )?;
    let speed = codec.message("BENCH_Engine")?.signal("EngineSpeed")?;
    let mut tx = Transmitter::new(codec.clone(), "BENCH", &FaultConfig::default())?;
    let start = Instant::now();
    while start.elapsed() < Duration::from_millis(200) {
        let now = start.elapsed().as_micros() as u64;
        tx.tick(
            now,
            |_, p| {
                let _ = codec.set(p, speed, 800.0 + now as f64 / 100.0);
            },
            |f| {
                port.try_send(f);
            },
        );
        std::thread::sleep(Duration::from_micros(200));
    }
    let report = handle.stop();
    println!("{} frames logged to {path}", report.counts.tx_frames);
    Ok(())
}
