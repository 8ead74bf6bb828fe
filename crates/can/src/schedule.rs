//! Transmit schedule from the DBC cycle times, driven by the simulation's own time.

use dct_signals::{Codec, MessageHandle};

#[derive(Clone, Copy, Debug)]
struct Slot {
    msg: MessageHandle,
    period_us: u64,
    next_due_us: u64,
}

/// The periodic messages one node sends, and when each is next due.
#[derive(Clone, Debug)]
pub struct TxSchedule {
    slots: Vec<Slot>,
}

impl TxSchedule {
    /// Every message `node` transmits that has a `GenMsgCycleTime`; all first due at 0.
    pub fn for_node(codec: &Codec, node: &str) -> Self {
        let slots = codec
            .messages_sent_by(node)
            .filter_map(|m| {
                let period_us = u64::from(m.def().cycle_time_ms?) * 1000;
                Some(Slot {
                    msg: m.handle(),
                    period_us,
                    next_due_us: 0,
                })
            })
            .collect();
        Self { slots }
    }

    /// The messages in the schedule with their periods, µs.
    pub fn entries(&self) -> impl Iterator<Item = (MessageHandle, u64)> + '_ {
        self.slots.iter().map(|s| (s.msg, s.period_us))
    }

    /// The simulated time the first message is next due, µs; None without periodic messages.
    pub fn next_due_us(&self) -> Option<u64> {
        self.slots.iter().map(|s| s.next_due_us).min()
    }

    /// Calls `due` for every message due at `now_us`, in DBC order. A late call sends
    /// each message once and realigns to its period grid, it never bursts the backlog.
    pub fn poll(&mut self, now_us: u64, mut due: impl FnMut(MessageHandle)) {
        for slot in &mut self.slots {
            if slot.next_due_us <= now_us {
                due(slot.msg);
                let behind = (now_us - slot.next_due_us) / slot.period_us;
                slot.next_due_us += (behind + 1) * slot.period_us;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn follows_the_dbc_cycle_times() {
        let codec = Codec::embedded().unwrap();
        let mut s = TxSchedule::for_node(&codec, "BENCH");
        let clutch_fb = codec.message("BENCH_ClutchFb").unwrap().handle();
        let status = codec.message("BENCH_Status").unwrap().handle();
        let periods: Vec<_> = s.entries().collect();
        assert!(periods.contains(&(clutch_fb, 2_000)));
        assert!(periods.contains(&(status, 100_000)));
        assert!(!periods
            .iter()
            .any(|(m, _)| codec.def(*m).unwrap().transmitter.as_deref() != Some("BENCH")));

        // 10 kHz ticks over 1 s: each message exactly 1 s / period times.
        let mut counts = vec![0u32; codec.len()];
        for tick in 0..10_000u64 {
            s.poll(tick * 100, |m| counts[m.index()] += 1);
        }
        assert_eq!(counts[clutch_fb.index()], 500);
        assert_eq!(counts[status.index()], 10);
    }

    #[test]
    fn a_late_poll_sends_once_and_realigns() {
        let codec = Codec::embedded().unwrap();
        let mut s = TxSchedule::for_node(&codec, "BENCH");
        let fb = codec.message("BENCH_ClutchFb").unwrap().handle();
        let mut n = 0;
        s.poll(0, |m| n += u32::from(m == fb));
        s.poll(9_500, |m| n += u32::from(m == fb)); // 4 periods late
        s.poll(9_900, |m| n += u32::from(m == fb)); // not due: next is 10 000
        s.poll(10_000, |m| n += u32::from(m == fb));
        assert_eq!(n, 3);
    }

    #[test]
    fn the_next_due_time_is_the_earliest_slot() {
        let codec = Codec::embedded().unwrap();
        let mut s = TxSchedule::for_node(&codec, "BENCH");
        assert_eq!(s.next_due_us(), Some(0), "everything is first due at 0");
        s.poll(0, |_| {});
        // BENCH_ClutchFb, every 2 ms, is the fastest of the bench's messages.
        assert_eq!(s.next_due_us(), Some(2_000));
        s.poll(2_000, |_| {});
        assert_eq!(s.next_due_us(), Some(4_000));
        assert_eq!(TxSchedule::for_node(&codec, "NOBODY").next_due_us(), None);
    }
}
