//! Receiver side of the 4-bit alive counter.

/// What one received counter value says about the sequence.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CounterStatus {
    /// First frame seen (or first after a reset): nothing to compare with.
    Initial,
    /// Exactly one more than the previous frame's.
    Ok,
    /// Same as the previous frame's: the sender is stuck or a frame was repeated.
    Repeated,
    /// Jumped: `lost` frames are missing (1..=14).
    Skipped { lost: u8 },
}

/// Tracks the alive counter of one message (modulo 16).
#[derive(Clone, Copy, Debug, Default)]
pub struct CounterCheck {
    last: Option<u8>,
}

impl CounterCheck {
    pub fn new() -> Self {
        Self::default()
    }

    /// Classifies `counter` against the previous one and remembers it.
    pub fn check(&mut self, counter: u8) -> CounterStatus {
        let counter = counter & 0x0F;
        let status = match self.last {
            None => CounterStatus::Initial,
            Some(last) => match counter.wrapping_sub(last) & 0x0F {
                0 => CounterStatus::Repeated,
                1 => CounterStatus::Ok,
                d => CounterStatus::Skipped { lost: d - 1 },
            },
        };
        self.last = Some(counter);
        status
    }

    /// Forgets the history, e.g. after a timeout: the next frame is `Initial`.
    pub fn reset(&mut self) {
        self.last = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn classifies_sequences_with_wrap() {
        let mut c = CounterCheck::new();
        assert_eq!(c.check(14), CounterStatus::Initial);
        assert_eq!(c.check(15), CounterStatus::Ok);
        assert_eq!(c.check(0), CounterStatus::Ok);
        assert_eq!(c.check(0), CounterStatus::Repeated);
        assert_eq!(c.check(3), CounterStatus::Skipped { lost: 2 });
        assert_eq!(c.check(2), CounterStatus::Skipped { lost: 14 });
        c.reset();
        assert_eq!(c.check(9), CounterStatus::Initial);
    }
}
