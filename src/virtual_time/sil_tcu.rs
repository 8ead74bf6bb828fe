//! The TCU side of the step protocol for the built-in TCU in process: the reference TCU
//! ([`CanTcu`]) on its own node of the in-process virtual bus, stepped by the bench's
//! `BENCH_TimeSync` frames, answering `TCU_StepDone`. The smallest TCU side that speaks the
//! protocol exactly as an external one must (docs/bus.md, "Virtual time"); a shared TCU-side
//! client can replace [`run_sil_tcu`] without the bench noticing.
//!
//! Wall clock: only for the Ready re-send and the "bench gone" timeout, as the protocol says.

use super::protocol::{self, Answer};
use dct_can::link::LinkCounts;
use dct_can::{Bus, LinkReport};
use dct_signals::Frame;
use dct_tcu::can_tcu::node::NodeReport;
use dct_tcu::can_tcu::CanTcu;
use std::time::{Duration, Instant};

/// Ready is re-sent this often (wall time) until the first TimeSync.
pub const READY_RESEND: Duration = Duration::from_millis(100);

/// What the TCU side keeps between TimeSyncs.
struct SilTcu<'a> {
    bus: &'a dyn Bus,
    tcu: CanTcu,
    buffered: Vec<Frame>,
    counter: u8,
    counts: LinkCounts,
    /// SilTime extended past its 2^32 µs wrap.
    now_us: u64,
    last_step: Option<u16>,
}

impl SilTcu<'_> {
    fn send(&mut self, f: &Frame) -> bool {
        match self.bus.send(f) {
            Ok(()) => {
                self.counts.tx_frames += 1;
                true
            }
            Err(_) => {
                self.counts.tx_errors += 1;
                false
            }
        }
    }

    fn answer(&mut self, a: Answer) {
        let f = protocol::step_done(a, self.counter);
        self.counter = (self.counter + 1) & 0x0F;
        self.send(&f);
    }

    /// TimeSync(k): now = SilTime, the buffered frames applied in arrival order, one logic
    /// step, the TCU's frames sent, then StepDone(k, n).
    fn step(&mut self, step: u16, time_us: u32) {
        let wrapped = (self.now_us & !0xFFFF_FFFF) | u64::from(time_us);
        self.now_us = if wrapped < self.now_us {
            wrapped + (1 << 32)
        } else {
            wrapped
        };
        let now = self.now_us;
        for f in std::mem::take(&mut self.buffered) {
            self.tcu.on_rx(now, &f);
        }
        let mut out: Vec<Frame> = Vec::new();
        self.tcu.tick(now, |f| out.push(f));
        let mut sent = 0u16;
        for f in &out {
            if self.send(f) {
                sent = sent.saturating_add(1);
            }
        }
        self.answer(Answer::Done { step, frames: sent });
        self.last_step = Some(step);
    }

    fn report(self, started: Instant, iface: String) -> NodeReport {
        NodeReport {
            tcu: self.tcu.summary(),
            link: LinkReport {
                iface,
                fd: self.bus.fd_capable(),
                counts: self.counts,
                outages: vec![],
                down_total_s: 0.0,
                down_at_end: false,
                periods: vec![],
            },
            // 0: virtual time, the TCU's time is the bench's SilTime.
            time_scale: 0.0,
            tcu_time_s: self.now_us as f64 * 1e-6,
            wall_s: started.elapsed().as_secs_f64(),
            late_wakeups: 0,
            tx_refused: 0,
        }
    }
}

/// Runs `tcu` on `bus` under the step protocol until the bench's final TimeSync. Fails
/// (with what it last saw) when no TimeSync comes for `bench_timeout` of wall time, a
/// TimeSync is corrupt, or the bus goes away.
pub fn run_sil_tcu(
    bus: &dyn Bus,
    tcu: CanTcu,
    bench_timeout: Duration,
) -> Result<NodeReport, String> {
    let started = Instant::now();
    let mut s = SilTcu {
        bus,
        tcu,
        buffered: Vec::with_capacity(64),
        counter: 0,
        counts: LinkCounts::default(),
        now_us: 0,
        last_step: None,
    };
    let mut synced = false;
    let mut last_ready: Option<Instant> = None;
    let mut last_heard = Instant::now();
    let seen = |s: &SilTcu| match s.last_step {
        Some(k) => format!("last TimeSync: step {k}, SilTime {} us", s.now_us),
        None => "no TimeSync yet".to_string(),
    };
    loop {
        if !synced && last_ready.is_none_or(|t| t.elapsed() >= READY_RESEND) {
            s.answer(Answer::Ready);
            last_ready = Some(Instant::now());
        }
        let wait = if synced {
            bench_timeout.saturating_sub(last_heard.elapsed())
        } else {
            READY_RESEND
        };
        let rx = match bus.recv(wait) {
            Ok(rx) => rx,
            Err(e) => return Err(format!("the bus went away: {e} ({})", seen(&s))),
        };
        let Some(rx) = rx else {
            if last_heard.elapsed() >= bench_timeout {
                return Err(format!(
                    "no BENCH_TimeSync for {:.1} s of wall time: the bench is gone ({})",
                    bench_timeout.as_secs_f64(),
                    seen(&s)
                ));
            }
            continue;
        };
        s.counts.rx_frames += 1;
        if !protocol::is_time_sync(&rx.frame) {
            s.buffered.push(rx.frame);
            continue;
        }
        let sync = protocol::decode_time_sync(&rx.frame)
            .map_err(|e| format!("a corrupt BENCH_TimeSync: {e} ({})", seen(&s)))?;
        synced = true;
        last_heard = Instant::now();
        if sync.last {
            return Ok(s.report(started, bus.name().to_string()));
        }
        s.step(sync.step, sync.time_us);
    }
}
