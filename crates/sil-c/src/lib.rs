//! dct-sil-c: the C API of [`dct_sil`] (header `include/dct_sil.h`, library
//! `libdct_sil_c.a`; docs/sil-client.md). Every function returns an error code rather than
//! panicking or touching a null pointer; a panic inside is caught at the boundary and
//! reported as `DCT_SIL_E_PANIC`. `unsafe` is confined to the pointer reads and writes of
//! the exported functions, each commented.

#![deny(unsafe_code)]

mod registry;

use std::ffi::{c_char, CStr};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::Arc;

use dct_can::Bus;
use dct_signals::Frame;
use dct_sil::{SilClient, SilConfig, SilError, StepEvent};

use registry::{lock, Entry};

pub const DCT_SIL_STEP: i32 = 0;
pub const DCT_SIL_FINAL: i32 = 1;
pub const DCT_SIL_E_NULL: i32 = -1;
pub const DCT_SIL_E_HANDLE: i32 = -2;
pub const DCT_SIL_E_BENCH_GONE: i32 = -3;
pub const DCT_SIL_E_PROTOCOL: i32 = -4;
pub const DCT_SIL_E_BUS: i32 = -5;
pub const DCT_SIL_E_USAGE: i32 = -6;
pub const DCT_SIL_E_OPEN: i32 = -7;
pub const DCT_SIL_E_FRAME: i32 = -8;
pub const DCT_SIL_E_PANIC: i32 = -9;

/// `dct_sil_frame` of the header.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DctSilFrame {
    pub id: u32,
    pub extended: u8,
    pub fd: u8,
    pub len: u8,
    pub data: [u8; 64],
}

/// `dct_sil_step` of the header.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DctSilStep {
    pub step: u32,
    pub now_us: u64,
    pub n_frames: u32,
}

impl From<&Frame> for DctSilFrame {
    fn from(f: &Frame) -> Self {
        Self {
            id: f.id,
            extended: u8::from(f.extended),
            fd: u8::from(f.fd),
            len: f.len,
            data: f.data,
        }
    }
}

impl DctSilFrame {
    fn to_frame(self) -> Option<Frame> {
        let data = self.data.get(..usize::from(self.len))?;
        Frame::new(self.id, self.extended != 0, self.fd != 0, data).ok()
    }
}

fn code_of(e: &SilError) -> i32 {
    match e {
        _ if e.is_bench_gone() => DCT_SIL_E_BENCH_GONE,
        _ if e.is_protocol() => DCT_SIL_E_PROTOCOL,
        SilError::Bus { .. } => DCT_SIL_E_BUS,
        SilError::BadFrame { .. } => DCT_SIL_E_FRAME,
        _ => DCT_SIL_E_USAGE,
    }
}

/// Runs `f` with no panic crossing the boundary.
fn guard(f: impl FnOnce() -> i32) -> i32 {
    catch_unwind(AssertUnwindSafe(f)).unwrap_or_else(|_| {
        registry::set_global_error("internal error: panic inside dct_sil".into());
        DCT_SIL_E_PANIC
    })
}

/// Runs `f` on the entry of handle `h`, recording its error message there.
fn with_entry(h: i32, f: impl FnOnce(&mut Entry) -> Result<i32, (i32, String)>) -> i32 {
    guard(|| {
        let Some(entry) = registry::get(h) else {
            registry::set_global_error(format!("{h} is not an open dct_sil handle"));
            return DCT_SIL_E_HANDLE;
        };
        let mut entry = lock(&entry);
        match f(&mut entry) {
            Ok(code) => code,
            Err((code, message)) => {
                entry.last_error = message;
                code
            }
        }
    })
}

fn sil_err(e: SilError) -> (i32, String) {
    (code_of(&e), e.to_string())
}

/// Opens a client on `bus` (the Rust side of `dct_sil_open`; tests use it with the
/// in-process virtual bus). Returns a handle > 0 or an error code.
pub fn open_on_bus(bus: Arc<dyn Bus>, config: SilConfig) -> i32 {
    guard(|| match SilClient::new(bus, config) {
        Ok(client) => registry::insert(client),
        Err(e) => {
            registry::set_global_error(e.to_string());
            DCT_SIL_E_OPEN
        }
    })
}

fn open_iface(iface: &str, bench_timeout_wall_ms: u32) -> i32 {
    let mut config = SilConfig::default();
    if bench_timeout_wall_ms > 0 {
        config.bench_timeout_wall_s = f64::from(bench_timeout_wall_ms) * 1e-3;
        config.startup_timeout_wall_s = config.bench_timeout_wall_s;
    }
    match dct_sil::open_iface(iface) {
        Ok(bus) => open_on_bus(bus, config),
        Err(e) => {
            registry::set_global_error(format!("cannot open {iface}: {e}"));
            DCT_SIL_E_OPEN
        }
    }
}

fn wait_step(entry: &mut Entry) -> Result<(i32, DctSilStep), (i32, String)> {
    entry.frames.clear();
    match entry.client.wait_step().map_err(sil_err)? {
        StepEvent::Step(s) => {
            let step = DctSilStep {
                step: u32::from(s.k),
                now_us: s.now_us,
                n_frames: s.frames.len() as u32,
            };
            entry.frames.extend(s.frames);
            Ok((DCT_SIL_STEP, step))
        }
        StepEvent::Final { k, now_us, .. } => Ok((
            DCT_SIL_FINAL,
            DctSilStep {
                step: u32::from(k),
                now_us,
                n_frames: 0,
            },
        )),
    }
}

fn send(entry: &mut Entry, frame: DctSilFrame) -> Result<i32, (i32, String)> {
    let Some(f) = frame.to_frame() else {
        return Err((
            DCT_SIL_E_FRAME,
            format!(
                "frame 0x{:X}: length {} is not a CAN or CAN FD length (or the id is too long)",
                frame.id, frame.len
            ),
        ));
    };
    entry.client.send(&f).map_err(sil_err)?;
    Ok(0)
}

/// Seals an E2E-protected message of the DBC: alive counter and CRC. Only frames of a
/// message this library was generated for, with E2E, and of its DBC length.
fn seal(frame: &mut DctSilFrame, counter: u8) -> i32 {
    let meta = dct_messages::LAYER
        .messages
        .iter()
        .find(|m| m.id == frame.id && m.extended == (frame.extended != 0));
    match meta.and_then(|m| m.e2e.as_ref().map(|e| (m, e))) {
        Some((m, e2e)) if m.len == frame.len => {
            e2e.layout
                .seal(&mut frame.data[..usize::from(frame.len)], counter & 0x0F);
            0
        }
        _ => {
            registry::set_global_error(format!(
                "frame 0x{:X} (length {}) is no E2E message of dbc/dct_bench.dbc",
                frame.id, frame.len
            ));
            DCT_SIL_E_FRAME
        }
    }
}

mod ffi;
pub use ffi::*;

#[cfg(test)]
mod tests;
