//! A flood of frames with identifiers the DBC does not know, on any [`Bus`]: the load of the
//! "10,000 frames/s of unknown IDs does not change the miss count" check. On the virtual bus
//! use [`VirtualBus::spawn_flood`](crate::VirtualBus::spawn_flood) (a node of its own); on
//! SocketCAN, or on a node handed over by someone else, [`spawn_flood_on`].

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use dct_signals::Frame;

use crate::bus::Bus;

/// A flood of frames with unknown identifiers.
#[derive(Clone, Debug)]
pub struct FloodConfig {
    /// Frames per second.
    pub rate_hz: f64,
    /// Identifiers cycled through (standard, 11 bits): pick ones the DBC does not use.
    pub first_id: u32,
    pub id_count: u32,
    /// Payload length, bytes (0..=8).
    pub len: u8,
    /// Stop by itself after this long; `None`: until [`FloodHandle::stop`].
    pub duration: Option<Duration>,
}

impl Default for FloodConfig {
    fn default() -> Self {
        Self {
            rate_hz: 10_000.0,
            first_id: 0x700,
            id_count: 0x80,
            len: 8,
            duration: Some(Duration::from_secs(10)),
        }
    }
}

/// A running flood.
pub struct FloodHandle {
    stop: Arc<AtomicBool>,
    sent: Arc<AtomicU64>,
    failed: Arc<AtomicU64>,
    thread: Option<JoinHandle<()>>,
}

impl FloodHandle {
    /// Frames sent so far.
    pub fn sent(&self) -> u64 {
        self.sent.load(Ordering::Relaxed)
    }

    /// Frames the bus refused so far (a full kernel queue, a lost interface).
    pub fn failed(&self) -> u64 {
        self.failed.load(Ordering::Relaxed)
    }

    /// Stops the flood and returns how many frames it sent.
    pub fn stop(mut self) -> u64 {
        self.halt();
        self.sent()
    }

    fn halt(&mut self) {
        self.stop.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for FloodHandle {
    fn drop(&mut self) {
        self.halt();
    }
}

/// Starts a thread that sends `config`'s frames on `bus` until stopped or `config.duration`
/// has passed. The bus may be shared with a link (its tx thread): `Bus::send` takes `&self`.
/// The flood thread runs under SCHED_OTHER whatever its creator's policy.
pub fn spawn_flood_on(bus: Arc<dyn Bus>, config: FloodConfig) -> std::io::Result<FloodHandle> {
    let stop = Arc::new(AtomicBool::new(false));
    let sent = Arc::new(AtomicU64::new(0));
    let failed = Arc::new(AtomicU64::new(0));
    let (stop2, sent2, failed2) = (stop.clone(), sent.clone(), failed.clone());
    let thread = std::thread::Builder::new()
        .name("can-flood".into())
        .spawn(move || {
            ordinary_priority();
            flood(&*bus, &config, &stop2, &sent2, &failed2)
        })?;
    Ok(FloodHandle {
        stop,
        sent,
        failed,
        thread: Some(thread),
    })
}

/// The flood stands for another node's traffic: its own CPU time must not come out of the
/// bench's real-time budget. A thread inherits its creator's policy (the bench's bus threads
/// run SCHED_FIFO), so the flooder drops back to SCHED_OTHER; a refusal only leaves it where
/// it was. The crate's one `unsafe`: neither rustix nor nix has `sched_setscheduler`.
#[allow(unsafe_code)]
fn ordinary_priority() {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: sched_setscheduler on the calling thread (pid 0) with a valid, initialised
    // sched_param that outlives the call; no memory is handed over.
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_OTHER, &param) };
    if rc != 0 {
        tracing::debug!(
            "flood thread keeps its scheduling policy: {}",
            std::io::Error::last_os_error()
        );
    }
}

fn flood(
    bus: &dyn Bus,
    cfg: &FloodConfig,
    stop: &AtomicBool,
    sent: &AtomicU64,
    failed: &AtomicU64,
) {
    let start = Instant::now();
    let rate = if cfg.rate_hz.is_finite() {
        cfg.rate_hz.max(0.0)
    } else {
        0.0
    };
    let ids = cfg.id_count.max(1);
    let len = usize::from(cfg.len.min(8));
    let mut n: u64 = 0;
    while !stop.load(Ordering::Acquire) {
        let elapsed = start.elapsed();
        if cfg.duration.is_some_and(|d| elapsed >= d) {
            break;
        }
        // Send whatever the rate says is due by now, then sleep 1 ms: bursts of ~10
        // frames at 10 kHz, the way a busy real bus delivers them too.
        let due = (elapsed.as_secs_f64() * rate) as u64;
        while n < due {
            let id = (cfg.first_id + (n as u32 % ids)) & 0x7FF;
            let payload = n.to_le_bytes();
            if let Ok(frame) = Frame::new(id, false, false, &payload[..len]) {
                let counter = if bus.send(&frame).is_ok() {
                    sent
                } else {
                    failed
                };
                counter.fetch_add(1, Ordering::Relaxed);
            }
            n += 1;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::VirtualBus;

    /// Waits up to 10 s (a condition, not a timing assertion).
    fn wait_for(cond: impl Fn() -> bool) {
        let start = Instant::now();
        while !cond() {
            assert!(start.elapsed() < Duration::from_secs(10), "never happened");
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    #[test]
    fn floods_any_bus_at_about_its_rate_and_stops() {
        let bus = VirtualBus::new("vbus");
        let (tx, rx) = (bus.node(1 << 16), bus.node(1 << 16));
        let handle = spawn_flood_on(
            Arc::new(tx),
            FloodConfig {
                rate_hz: 5_000.0,
                first_id: 0x700,
                id_count: 4,
                len: 3,
                duration: Some(Duration::from_millis(100)),
            },
        )
        .unwrap();
        wait_for(|| handle.sent() > 0);
        let sent = handle.stop();
        assert!(sent > 0);
        let mut got = 0;
        while let Ok(Some(f)) = rx.recv(Duration::from_millis(1)) {
            assert!((0x700..0x704).contains(&f.frame.id), "{:#x}", f.frame.id);
            assert_eq!(f.frame.len, 3);
            got += 1;
        }
        assert_eq!(got, sent);
    }

    #[test]
    fn a_down_bus_counts_failures() {
        let bus = VirtualBus::new("vbus");
        bus.set_link_up(false);
        let handle = spawn_flood_on(
            Arc::new(bus.node(1)),
            FloodConfig {
                duration: None,
                ..FloodConfig::default()
            },
        )
        .unwrap();
        wait_for(|| handle.failed() > 0);
        assert_eq!(handle.stop(), 0);
    }
}
