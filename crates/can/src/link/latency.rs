//! How long frames wait on their way: the link's from the sender's `try_send` to the bus
//! taking them (its share of the bench's output latency; the sim thread's share, a tick
//! that ends late, is in the timing report), the bench's from a frame's arrival to the tick
//! that applies it.

use hdrhistogram::Histogram;
use serde::Serialize;

/// Latencies above this are recorded as this (10 s: far past any peer's timeout).
const HIGHEST_NS: u64 = 10_000_000_000;

/// How long frames waited, µs of the clock that stamped both ends: for a link's sent
/// frames ([`super::LinkReport::tx_latency`]) from [`super::SimPort::try_send`] to the bus's
/// `send` returning (for SocketCAN: the frame is in the kernel's queue). Percentiles over
/// every frame measured, to the histogram's 3 significant digits.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct FrameLatency {
    /// Frames measured.
    pub frames: u64,
    pub p50_us: f64,
    pub p99_us: f64,
    pub p999_us: f64,
    pub max_us: f64,
}

/// The record of a [`FrameLatency`]. Allocates once, when made (about 300 KB); `record`
/// never allocates, so a real-time thread may call it.
pub struct LatencyRecorder {
    /// None only if the histogram could not be made (it cannot with these bounds): then
    /// nothing is measured, and the report says so by having no latency.
    hist: Option<Histogram<u64>>,
}

impl Default for LatencyRecorder {
    fn default() -> Self {
        Self::new()
    }
}

impl LatencyRecorder {
    pub fn new() -> Self {
        Self {
            hist: Histogram::new_with_bounds(1, HIGHEST_NS, 3).ok(),
        }
    }

    /// A frame that left one end at `from_ns` and reached the other at `to_ns` (a clock
    /// that went backwards counts 0).
    pub fn record(&mut self, from_ns: u64, to_ns: u64) {
        if let Some(h) = &mut self.hist {
            h.saturating_record(to_ns.saturating_sub(from_ns).min(HIGHEST_NS));
        }
    }

    /// The figures; None when no frame was measured.
    pub fn report(&self) -> Option<FrameLatency> {
        let h = self.hist.as_ref().filter(|h| !h.is_empty())?;
        let us = |ns: u64| ns as f64 / 1e3;
        Some(FrameLatency {
            frames: h.len(),
            p50_us: us(h.value_at_quantile(0.5)),
            p99_us: us(h.value_at_quantile(0.99)),
            p999_us: us(h.value_at_quantile(0.999)),
            max_us: us(h.max()),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_percentiles_are_of_every_recorded_frame() {
        let mut r = LatencyRecorder::new();
        assert_eq!(r.report(), None, "nothing sent, nothing to report");
        // 1000 frames: 989 of them 20 us, 10 of them 300 us, one 4 ms.
        for _ in 0..989 {
            r.record(1_000_000, 1_020_000);
        }
        for _ in 0..10 {
            r.record(2_000_000, 2_300_000);
        }
        r.record(5_000_000, 9_000_000);
        let l = r.report().expect("frames were recorded");
        assert_eq!(l.frames, 1000);
        let near = |got: f64, want: f64| (got - want).abs() <= want * 1e-3;
        assert!(near(l.p50_us, 20.0), "{l:?}");
        assert!(near(l.p99_us, 300.0), "{l:?}");
        assert!(near(l.p999_us, 300.0), "{l:?}");
        assert!(near(l.max_us, 4000.0), "{l:?}");
    }

    #[test]
    fn a_clock_that_goes_back_counts_zero_and_a_huge_wait_the_ceiling() {
        let mut r = LatencyRecorder::new();
        r.record(2_000, 1_000);
        let l = r.report().expect("one frame");
        assert_eq!((l.frames, l.max_us), (1, 0.0));
        r.record(0, u64::MAX);
        let l = r.report().expect("two frames");
        assert!((l.max_us - 1e7).abs() <= 1e7 * 1e-3, "{l:?}");
    }
}
