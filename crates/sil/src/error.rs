//! What can go wrong on the TCU side of the step protocol, each error with what the client
//! last saw: the step, the simulated time and the last frames received.

use std::collections::VecDeque;
use std::fmt;

use dct_can::BusError;
use dct_messages::DecodeError;
use dct_signals::Frame;

/// How many received frames an error quotes.
pub const FRAMES_QUOTED: usize = 8;

/// What the client last saw, quoted by every [`SilError`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Seen {
    /// The last step started (raw `SilStep`), `None` before the first `BENCH_TimeSync`.
    pub step: Option<u16>,
    /// Simulated time of that step, µs (unwrapped past 2^32).
    pub now_us: Option<u64>,
    /// The last frames received, oldest first (at most [`FRAMES_QUOTED`]).
    pub last_frames: Vec<Frame>,
}

impl Seen {
    pub(crate) fn new(step: Option<u16>, now_us: Option<u64>, last: &VecDeque<Frame>) -> Self {
        Self {
            step,
            now_us,
            last_frames: last.iter().copied().collect(),
        }
    }
}

/// A frame as `candump` prints it: `7F0#0102...`.
pub struct CandumpFrame<'a>(pub &'a Frame);

impl fmt::Display for CandumpFrame<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let frame = self.0;
        if frame.extended {
            write!(f, "{:08X}", frame.id)?;
        } else {
            write!(f, "{:03X}", frame.id)?;
        }
        f.write_str(if frame.fd { "##0" } else { "#" })?;
        for b in frame.data() {
            write!(f, "{b:02X}")?;
        }
        Ok(())
    }
}

impl fmt::Display for Seen {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (self.step, self.now_us) {
            (Some(k), Some(t)) => write!(f, "last step {k} at simulated time {t} us")?,
            _ => f.write_str("no step started yet")?,
        }
        if self.last_frames.is_empty() {
            return f.write_str("; no frame received");
        }
        f.write_str("; last frames received:")?;
        for frame in &self.last_frames {
            write!(f, " {}", CandumpFrame(frame))?;
        }
        Ok(())
    }
}

/// Why a step could not be had or answered.
#[derive(Debug, thiserror::Error)]
pub enum SilError {
    /// No `BENCH_TimeSync` within the wall timeout: the bench has stopped or crashed.
    #[error("the bench is gone: no BENCH_TimeSync for {waited_s:.1} s of wall time; {seen}")]
    BenchSilent { waited_s: f64, seen: Seen },
    /// The CAN interface went down or away.
    #[error("the bench is gone: {source}; {seen}")]
    LinkLost {
        #[source]
        source: BusError,
        seen: Seen,
    },
    /// Any other bus error (send refused, socket error).
    #[error("bus error: {source}; {seen}")]
    Bus {
        #[source]
        source: BusError,
        seen: Seen,
    },
    /// A `BENCH_TimeSync` failed its E2E check or has the wrong length.
    #[error("protocol error: BENCH_TimeSync {frame} rejected: {source}; {seen}", frame = CandumpFrame(.frame))]
    TimeSyncCorrupt {
        #[source]
        source: DecodeError,
        frame: Box<Frame>,
        seen: Seen,
    },
    /// A `BENCH_TimeSync` for a step other than the next one (lost, repeated or a run
    /// joined in its middle).
    #[error("protocol error: BENCH_TimeSync for step {got}, expected step {expected}; {seen}")]
    OutOfSequence { expected: u16, got: u16, seen: Seen },
    /// `SilTime` did not advance from one step to the next.
    #[error("protocol error: BENCH_TimeSync of step {k} at simulated time {got_us} us, not after the previous step's {was_us} us; {seen}")]
    TimeNotAdvancing {
        k: u16,
        was_us: u64,
        got_us: u64,
        seen: Seen,
    },
    /// The client's settings are out of range.
    #[error("SIL client config: {0}")]
    Config(String),
    /// The caller broke the call order (send outside a step, wait without step_done).
    #[error("misuse of the SIL client: {what}; {seen}")]
    Usage { what: String, seen: Seen },
    /// The frame cannot be sent (length, CAN FD on a classic bus).
    #[error("frame {frame} cannot be sent: {what}", frame = CandumpFrame(.frame))]
    BadFrame { frame: Box<Frame>, what: String },
}

impl SilError {
    /// The bench stopped answering or the interface went away (not a protocol violation).
    pub fn is_bench_gone(&self) -> bool {
        matches!(
            self,
            SilError::BenchSilent { .. } | SilError::LinkLost { .. }
        )
    }

    /// The bench broke the protocol (corrupt or out-of-sequence `BENCH_TimeSync`).
    pub fn is_protocol(&self) -> bool {
        matches!(
            self,
            SilError::TimeSyncCorrupt { .. }
                | SilError::OutOfSequence { .. }
                | SilError::TimeNotAdvancing { .. }
        )
    }

    /// What the client had seen when it failed, when the error says.
    pub fn seen(&self) -> Option<&Seen> {
        match self {
            SilError::BenchSilent { seen, .. }
            | SilError::LinkLost { seen, .. }
            | SilError::Bus { seen, .. }
            | SilError::TimeSyncCorrupt { seen, .. }
            | SilError::OutOfSequence { seen, .. }
            | SilError::TimeNotAdvancing { seen, .. }
            | SilError::Usage { seen, .. } => Some(seen),
            SilError::BadFrame { .. } | SilError::Config(_) => None,
        }
    }
}
