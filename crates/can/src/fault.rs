//! Fault injection on the bench's own transmitted frames: per message, in time windows of
//! simulated time. Configured by the scenario (serde, unknown fields rejected); resolved
//! against the DBC once, then applied without allocation on the simulation thread.

use serde::{Deserialize, Serialize};

use dct_signals::{Codec, Frame, MessageHandle, Payload, SignalHandle};

/// The faults of one run. TOML:
/// ```toml
/// [[faults]]
/// message = "BENCH_TransSpeeds"
/// start_s = 2.0
/// end_s = 2.5
/// fault = "drop"
///
/// [[faults]]
/// message = "BENCH_Engine"
/// start_s = 3.0
/// end_s = 4.0
/// fault = { signal_offset = { signal = "EngineSpeed", offset = 250.0 } }
/// ```
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultConfig {
    #[serde(default)]
    pub faults: Vec<FaultSpec>,
}

/// One fault: what, on which message, from when until when.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultSpec {
    /// DBC message name; must be one the bench transmits.
    pub message: String,
    /// Window start, simulated seconds (inclusive).
    pub start_s: f64,
    /// Window end, simulated seconds (exclusive).
    pub end_s: f64,
    pub fault: FaultKind,
}

/// What happens to the message's frames inside the window.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum FaultKind {
    /// Not sent.
    Drop,
    /// Sent `delay_ms` later (simulated time).
    Delay { delay_ms: f64 },
    /// Sent, then sent again `copies` more times, identical (same counter, same CRC).
    Repeat { copies: u32 },
    /// The alive counter keeps the value it had when the window opened (CRC valid).
    CounterFreeze,
    /// The CRC byte is wrong.
    CrcCorrupt,
    /// The signal keeps one value (CRC valid): `value`, or the one sent when the window
    /// opened.
    SignalStuck {
        signal: String,
        #[serde(default)]
        value: Option<f64>,
    },
    /// The signal is sent `offset` (physical units) off (CRC valid; clamped to its range).
    SignalOffset { signal: String, offset: f64 },
}

/// A fault configuration that does not fit the DBC.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("fault {index} ({message}): {what}")]
pub struct FaultConfigError {
    pub index: usize,
    pub message: String,
    pub what: String,
}

/// Longest delay a fault may ask for, ms.
pub const MAX_DELAY_MS: f64 = 10_000.0;
/// Most extra copies a repeat fault may ask for.
pub const MAX_REPEAT_COPIES: u32 = 16;

#[derive(Clone, Copy, Debug)]
enum Action {
    Drop,
    Delay {
        delay_us: u64,
    },
    Repeat {
        copies: u32,
    },
    CounterFreeze,
    CrcCorrupt,
    Stuck {
        sig: SignalHandle,
        value: Option<f64>,
    },
    Offset {
        sig: SignalHandle,
        offset: f64,
    },
}

#[derive(Clone, Copy, Debug)]
struct Armed {
    msg: MessageHandle,
    start_us: u64,
    end_us: u64,
    action: Action,
    /// Raw value latched when the window opened (stuck) or counter frozen at.
    latched: Option<u64>,
}

impl Armed {
    fn active(&self, msg: MessageHandle, now_us: u64) -> bool {
        self.msg == msg && (self.start_us..self.end_us).contains(&now_us)
    }
}

/// What the transmitter does with a sealed frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Disposition {
    pub drop: bool,
    pub delay_us: u64,
    /// Extra identical copies.
    pub copies: u32,
}

/// Faults resolved against the DBC.
#[derive(Clone, Debug, Default)]
pub struct FaultInjector {
    armed: Vec<Armed>,
}

fn to_us(s: f64) -> u64 {
    (s * 1e6).round() as u64
}

/// What `fault` does to message `m`, checked: parameters in range, signals that exist and
/// are not the E2E fields, E2E faults only on protected messages.
fn action_of(
    fault: &FaultKind,
    m: &dct_signals::MessageRef<'_>,
    fail: &dyn Fn(String) -> FaultConfigError,
) -> Result<Action, FaultConfigError> {
    let e2e = m.def().e2e;
    let signal = |name: &str| -> Result<SignalHandle, FaultConfigError> {
        let sig = m.signal(name).map_err(|e| fail(e.to_string()))?;
        if e2e.is_some_and(|e| sig == e.counter || sig == e.crc) {
            return Err(fail(format!(
                "{name} is an E2E field: use counter_freeze or crc_corrupt"
            )));
        }
        Ok(sig)
    };
    let action = match fault {
        FaultKind::Drop => Action::Drop,
        FaultKind::Delay { delay_ms } => {
            if !(0.0..=MAX_DELAY_MS).contains(delay_ms) {
                return Err(fail(format!(
                    "delay {delay_ms} ms outside 0..={MAX_DELAY_MS}"
                )));
            }
            Action::Delay {
                delay_us: to_us(delay_ms / 1000.0),
            }
        }
        FaultKind::Repeat { copies } => {
            if !(1..=MAX_REPEAT_COPIES).contains(copies) {
                return Err(fail(format!(
                    "copies {copies} outside 1..={MAX_REPEAT_COPIES}"
                )));
            }
            Action::Repeat { copies: *copies }
        }
        FaultKind::CounterFreeze | FaultKind::CrcCorrupt if e2e.is_none() => {
            return Err(fail("message has no E2E protection".into()));
        }
        FaultKind::CounterFreeze => Action::CounterFreeze,
        FaultKind::CrcCorrupt => Action::CrcCorrupt,
        FaultKind::SignalStuck {
            signal: name,
            value,
        } => {
            if value.is_some_and(|v| !v.is_finite()) {
                return Err(fail("stuck value must be finite".into()));
            }
            Action::Stuck {
                sig: signal(name)?,
                value: *value,
            }
        }
        FaultKind::SignalOffset {
            signal: name,
            offset,
        } => {
            if !offset.is_finite() {
                return Err(fail("offset must be finite".into()));
            }
            Action::Offset {
                sig: signal(name)?,
                offset: *offset,
            }
        }
    };
    Ok(action)
}

impl FaultInjector {
    /// No faults.
    pub fn none() -> Self {
        Self::default()
    }

    /// Checks `config` against the DBC: the messages must be sent by `node`, signals must
    /// exist and not be the E2E fields, windows and parameters must make sense.
    pub fn new(codec: &Codec, node: &str, config: &FaultConfig) -> Result<Self, FaultConfigError> {
        let mut armed = Vec::with_capacity(config.faults.len());
        for (index, f) in config.faults.iter().enumerate() {
            let fail = |what: String| FaultConfigError {
                index,
                message: f.message.clone(),
                what,
            };
            let m = codec.message(&f.message).map_err(|e| fail(e.to_string()))?;
            if m.def().transmitter.as_deref() != Some(node) {
                return Err(fail(format!("not transmitted by {node}")));
            }
            if !(f.start_s.is_finite()
                && f.end_s.is_finite()
                && 0.0 <= f.start_s
                && f.start_s < f.end_s)
            {
                return Err(fail(format!(
                    "window [{}, {}) s is empty or invalid",
                    f.start_s, f.end_s
                )));
            }
            let action = action_of(&f.fault, &m, &fail)?;
            armed.push(Armed {
                msg: m.handle(),
                start_us: to_us(f.start_s),
                end_us: to_us(f.end_s),
                action,
                latched: None,
            });
        }
        Ok(Self { armed })
    }

    /// Whether any fault is configured at all.
    pub fn is_empty(&self) -> bool {
        self.armed.is_empty()
    }

    /// Signal faults, on the filled payload before it is sealed.
    pub fn apply_signals(&mut self, codec: &Codec, now_us: u64, payload: &mut Payload) {
        let msg = payload.message();
        for a in &mut self.armed {
            if !a.active(msg, now_us) {
                if a.msg == msg && !matches!(a.action, Action::CounterFreeze) {
                    a.latched = None;
                }
                continue;
            }
            match a.action {
                Action::Stuck {
                    sig,
                    value: Some(v),
                } => {
                    let _ = codec.set(payload, sig, v);
                }
                Action::Stuck { sig, value: None } => {
                    let raw = *a.latched.get_or_insert(codec.get_raw(payload.data(), sig));
                    let _ = codec.set_raw(payload, sig, raw);
                }
                Action::Offset { sig, offset } => {
                    let v = codec.get(payload.data(), sig);
                    let _ = codec.set(payload, sig, v + offset);
                }
                _ => {}
            }
        }
    }

    /// The counter to send: `counter`, or the frozen one inside a freeze window.
    pub fn counter(&mut self, msg: MessageHandle, now_us: u64, counter: u8) -> u8 {
        let mut out = counter;
        for a in &mut self.armed {
            if !matches!(a.action, Action::CounterFreeze) || a.msg != msg {
                continue;
            }
            if a.active(msg, now_us) {
                out = *a.latched.get_or_insert(u64::from(counter)) as u8;
            } else {
                a.latched = None;
            }
        }
        out
    }

    /// Frame faults after sealing: CRC corruption; returns what to do with the frame.
    pub fn apply_frame(
        &self,
        codec: &Codec,
        msg: MessageHandle,
        now_us: u64,
        frame: &mut Frame,
    ) -> Disposition {
        let mut d = Disposition::default();
        for a in self.armed.iter().filter(|a| a.active(msg, now_us)) {
            match a.action {
                Action::Drop => d.drop = true,
                Action::Delay { delay_us } => d.delay_us = d.delay_us.max(delay_us),
                Action::Repeat { copies } => d.copies = d.copies.max(copies),
                Action::CrcCorrupt => {
                    if let Some(e2e) = codec.def(msg).and_then(|m| m.e2e) {
                        // Any non-zero XOR makes the CRC wrong.
                        if let Some(b) = frame.data_mut().get_mut(e2e.crc_byte) {
                            *b ^= 0xA5;
                        }
                    }
                }
                _ => {}
            }
        }
        d
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(toml_text: &str) -> Result<FaultConfig, String> {
        toml::from_str(toml_text).map_err(|e| e.to_string())
    }

    #[test]
    fn toml_config_parses_every_kind() {
        let cfg = parse(
            r#"
[[faults]]
message = "BENCH_TransSpeeds"
start_s = 1.0
end_s = 2.0
fault = "drop"
[[faults]]
message = "BENCH_TransSpeeds"
start_s = 1.0
end_s = 2.0
fault = { delay = { delay_ms = 7.5 } }
[[faults]]
message = "BENCH_Engine"
start_s = 0
end_s = 1
fault = { repeat = { copies = 2 } }
[[faults]]
message = "BENCH_Engine"
start_s = 0
end_s = 1
fault = "counter_freeze"
[[faults]]
message = "BENCH_Engine"
start_s = 0
end_s = 1
fault = "crc_corrupt"
[[faults]]
message = "BENCH_Engine"
start_s = 0
end_s = 1
fault = { signal_stuck = { signal = "EngineSpeed" } }
[[faults]]
message = "BENCH_Engine"
start_s = 0
end_s = 1
fault = { signal_offset = { signal = "EngineSpeed", offset = -50.0 } }
"#,
        )
        .unwrap();
        assert_eq!(cfg.faults.len(), 7);
        assert_eq!(cfg.faults[1].fault, FaultKind::Delay { delay_ms: 7.5 });
        let codec = Codec::embedded().unwrap();
        assert!(FaultInjector::new(&codec, "BENCH", &cfg).is_ok());
    }

    #[test]
    fn unknown_fields_and_bad_references_are_errors() {
        let unknown_field = "[[faults]]\nmessage = \"BENCH_Engine\"\nstart_s = 0\nend_s = 1\nfault = \"drop\"\nwhen = 3\n";
        assert!(parse(unknown_field).unwrap_err().contains("when"));
        let unknown_inner = "[[faults]]\nmessage = \"BENCH_Engine\"\nstart_s = 0\nend_s = 1\nfault = { delay = { delay_ms = 1, jitter = 2 } }\n";
        assert!(parse(unknown_inner).unwrap_err().contains("jitter"));
        assert!(parse("fault = 1\n").is_err());

        let codec = Codec::embedded().unwrap();
        let check = |message: &str, fault: FaultKind, start_s: f64, end_s: f64| {
            let cfg = FaultConfig {
                faults: vec![FaultSpec {
                    message: message.into(),
                    start_s,
                    end_s,
                    fault,
                }],
            };
            FaultInjector::new(&codec, "BENCH", &cfg)
                .map(|_| ())
                .map_err(|e| e.to_string())
        };
        assert!(check("NoSuch", FaultKind::Drop, 0.0, 1.0)
            .unwrap_err()
            .contains("NoSuch"));
        assert!(check("TCU_ClutchCmd", FaultKind::Drop, 0.0, 1.0)
            .unwrap_err()
            .contains("not transmitted"));
        assert!(check("BENCH_Engine", FaultKind::Drop, 2.0, 1.0)
            .unwrap_err()
            .contains("window"));
        assert!(check(
            "BENCH_Engine",
            FaultKind::Delay { delay_ms: -1.0 },
            0.0,
            1.0
        )
        .is_err());
        assert!(check("BENCH_Engine", FaultKind::Repeat { copies: 0 }, 0.0, 1.0).is_err());
        let stuck = |s: &str| FaultKind::SignalStuck {
            signal: s.into(),
            value: None,
        };
        assert!(check("BENCH_Engine", stuck("Nope"), 0.0, 1.0)
            .unwrap_err()
            .contains("Nope"));
        assert!(check("BENCH_Engine", stuck("Engine_CRC"), 0.0, 1.0)
            .unwrap_err()
            .contains("E2E"));
    }
}
