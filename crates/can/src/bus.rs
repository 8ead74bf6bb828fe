//! The one bus trait every backend implements.

use std::time::Duration;

use dct_signals::Frame;

use crate::error::BusError;

/// Where a receive timestamp was taken.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum TimestampSource {
    /// The kernel's socket timestamp (SO_TIMESTAMPNS).
    Kernel,
    /// Taken in user space after the read returned.
    User,
    /// The virtual bus's clock at the moment of sending.
    Virtual,
}

/// A received frame with its arrival time.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RxFrame {
    pub frame: Frame,
    /// Nanoseconds since the UNIX epoch.
    pub timestamp_ns: u64,
    pub source: TimestampSource,
}

/// A CAN bus as one node sees it. Shared by an rx and a tx thread (`&self` methods),
/// never touched by the simulation thread itself.
pub trait Bus: Send + Sync {
    /// Interface name, as written into candump logs.
    fn name(&self) -> &str;
    /// Whether CAN FD frames can be sent.
    fn fd_capable(&self) -> bool;
    /// Sends one frame. Frames the node sends are not received back by it.
    fn send(&self, frame: &Frame) -> Result<(), BusError>;
    /// Waits up to `timeout` for a frame; `Ok(None)` when none came.
    fn recv(&self, timeout: Duration) -> Result<Option<RxFrame>, BusError>;
    /// Tries to get a lost interface back; `Err(LinkDown)` while it is still gone.
    fn reconnect(&self) -> Result<(), BusError>;
}

/// Receives for one side of a step hand-off: polls the bus without blocking (yielding the
/// CPU between polls) for up to `max_poll`, then blocks, but polls only while the waits are
/// short.
///
/// A thread that parks and is woken again costs tens of us on a VM (a futex round trip and
/// an inter-processor interrupt). A virtual-time step hands the bus back and forth twice
/// per simulated millisecond, so when the other side answers within `max_poll` polling
/// keeps both awake. When it does not (a slow or oversubscribed machine, such as a TCG VM
/// where a step takes milliseconds), polling only burns a CPU the other side may need: so
/// after a wait longer than `max_poll` the next receive blocks at once, and polling resumes
/// after the next short wait.
#[derive(Debug, Clone)]
pub struct PollThenBlock {
    max_poll: Duration,
    /// How long the last receive that waited for its frame waited.
    last_wait: Duration,
}

impl PollThenBlock {
    /// `max_poll` = 0: every receive blocks at once (a plain [`Bus::recv`]).
    pub fn new(max_poll: Duration) -> Self {
        Self {
            max_poll,
            last_wait: Duration::ZERO,
        }
    }

    /// Whether the next receive will poll first.
    pub fn polls(&self) -> bool {
        !self.max_poll.is_zero() && self.last_wait <= self.max_poll
    }

    /// Waits up to `timeout` for a frame; `Ok(None)` when none came.
    pub fn recv(&mut self, bus: &dyn Bus, timeout: Duration) -> Result<Option<RxFrame>, BusError> {
        let started = std::time::Instant::now();
        // A frame already queued (the rest of a burst) says nothing about how fast the other
        // side answers: only a receive that had to wait moves the choice.
        if let Some(rx) = bus.recv(Duration::ZERO)? {
            return Ok(Some(rx));
        }
        let poll = if self.polls() {
            self.max_poll.min(timeout)
        } else {
            Duration::ZERO
        };
        let got = poll_then_block(bus, poll, timeout, started)?;
        if got.is_some() {
            self.last_wait = started.elapsed();
        }
        Ok(got)
    }
}

/// After a non-blocking read found the queue empty: polls until `poll` has passed since
/// `started` (yielding the CPU before each read), then blocks for the rest of `timeout`.
fn poll_then_block(
    bus: &dyn Bus,
    poll: Duration,
    timeout: Duration,
    started: std::time::Instant,
) -> Result<Option<RxFrame>, BusError> {
    while started.elapsed() < poll {
        std::thread::yield_now();
        if let Some(rx) = bus.recv(Duration::ZERO)? {
            return Ok(Some(rx));
        }
    }
    bus.recv(timeout.saturating_sub(started.elapsed()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::virtual_bus::VirtualBus;
    use std::sync::Mutex;

    fn frame() -> Frame {
        Frame::new(0x123, false, false, &[1]).expect("a valid frame")
    }

    /// How the next frame arrives on the scripted bus.
    #[derive(Clone, Copy)]
    enum Arrival {
        /// Already queued: the first non-blocking read gets it.
        Queued,
        /// Comes after the receive has started waiting, this long after.
        After(Duration),
    }

    /// A bus whose frames arrive as scripted: the outcome of each step does not depend on
    /// how two threads happen to be scheduled.
    struct ScriptedBus {
        next: Mutex<Vec<Arrival>>,
        /// When the frame now awaited becomes available.
        due: Mutex<Option<std::time::Instant>>,
    }

    impl ScriptedBus {
        fn new(mut arrivals: Vec<Arrival>) -> Self {
            arrivals.reverse();
            Self {
                next: Mutex::new(arrivals),
                due: Mutex::new(None),
            }
        }
    }

    impl Bus for ScriptedBus {
        fn name(&self) -> &str {
            "scripted"
        }
        fn fd_capable(&self) -> bool {
            false
        }
        fn send(&self, _: &Frame) -> Result<(), BusError> {
            Ok(())
        }
        fn recv(&self, timeout: Duration) -> Result<Option<RxFrame>, BusError> {
            let mut due = self.due.lock().unwrap();
            let at = match *due {
                Some(at) => at,
                None => {
                    let now = std::time::Instant::now();
                    let at = match self.next.lock().unwrap().pop() {
                        None => return Ok(None),
                        Some(Arrival::Queued) => now,
                        Some(Arrival::After(d)) => now + d,
                    };
                    *due = Some(at);
                    at
                }
            };
            let now = std::time::Instant::now();
            if at > now {
                if now + timeout < at {
                    std::thread::sleep(timeout);
                    return Ok(None);
                }
                std::thread::sleep(at - now);
            }
            *due = None;
            Ok(Some(RxFrame {
                frame: frame(),
                timestamp_ns: 0,
                source: TimestampSource::User,
            }))
        }
        fn reconnect(&self) -> Result<(), BusError> {
            Ok(())
        }
    }

    #[test]
    fn polls_while_waits_are_short_and_blocks_after_a_long_one() {
        // A generous budget: a loaded test machine must not turn the short waits long.
        let budget = Duration::from_millis(100);
        let bus = ScriptedBus::new(vec![
            Arrival::After(Duration::from_millis(300)),
            Arrival::Queued,
            Arrival::Queued,
            Arrival::After(Duration::from_millis(2)),
        ]);
        let mut poller = PollThenBlock::new(budget);
        assert!(poller.polls());

        // The other side answers only after 300 ms: the poll phase runs out, the receive
        // blocks and still gets the frame, and the next receive does not poll.
        let got = poller.recv(&bus, Duration::from_secs(5)).unwrap();
        assert_eq!(got.map(|r| r.frame), Some(frame()));
        assert!(!poller.polls(), "after a wait longer than the poll budget");

        // The rest of a burst, already queued: no evidence either way, still blocking.
        for _ in 0..2 {
            assert!(poller.recv(&bus, Duration::from_secs(5)).unwrap().is_some());
            assert!(!poller.polls(), "a queued frame must not resume polling");
        }

        // A receive that waited, briefly: polling resumes.
        assert!(poller.recv(&bus, Duration::from_secs(5)).unwrap().is_some());
        assert!(poller.polls(), "after a short wait");
    }

    #[test]
    fn frames_on_a_real_bus_arrive_through_the_poller() {
        let bus = VirtualBus::new("vbus");
        let (me, other) = (bus.node(8), bus.node(8));
        let mut poller = PollThenBlock::new(Duration::from_millis(1));
        other.send(&frame()).unwrap();
        let got = poller.recv(&me, Duration::from_secs(5)).unwrap();
        assert_eq!(got.map(|r| r.frame), Some(frame()));
        let late = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(30));
            other.send(&frame()).unwrap();
        });
        let got = poller.recv(&me, Duration::from_secs(5)).unwrap();
        assert_eq!(got.map(|r| r.frame), Some(frame()));
        late.join().unwrap();
    }

    #[test]
    fn a_timeout_returns_none_and_zero_never_polls() {
        let bus = VirtualBus::new("vbus");
        let me = bus.node(8);
        let _other = bus.node(8);
        let mut poller = PollThenBlock::new(Duration::from_millis(1));
        assert_eq!(poller.recv(&me, Duration::from_millis(5)).unwrap(), None);
        assert!(
            poller.polls(),
            "a timeout says nothing about how the other side answers"
        );
        assert!(!PollThenBlock::new(Duration::ZERO).polls());
    }
}
