//! [`TickRecord`]: what one tick of a real-time run produced, the unit the sim thread hands
//! the writer (journal digest, phase tracker, series) and replay re-creates.

use dct_model::{DriveLineInputs, DriveLineOutputs};
use dct_tcu::TcuOutputs;

/// What one tick produced.
#[derive(Clone, Copy)]
pub struct TickRecord {
    pub tick: u64,
    pub outputs: DriveLineOutputs,
    /// The TCU's status as the bench last received it (with the commands in force).
    pub tcu: TcuOutputs,
    pub inputs: DriveLineInputs,
}
