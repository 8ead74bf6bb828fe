//! The exported functions: pointer checks and copies only; the work is in the crate root.
#![allow(unsafe_code)]
// These are called from C, where `unsafe fn` means nothing: the pointer contract is the
// header's, and every pointer is checked for NULL before the one commented access.
#![allow(clippy::not_unsafe_ptr_arg_deref)]

use super::*;

/// `int32_t dct_sil_open(const char *iface, uint32_t bench_timeout_wall_ms)`.
#[no_mangle]
pub extern "C" fn dct_sil_open(iface: *const c_char, bench_timeout_wall_ms: u32) -> i32 {
    guard(|| {
        if iface.is_null() {
            registry::set_global_error("dct_sil_open: iface is NULL".into());
            return DCT_SIL_E_NULL;
        }
        // SAFETY: non-null, and the header requires a NUL-terminated string that outlives
        // the call; it is only read.
        let name = unsafe { CStr::from_ptr(iface) };
        match name.to_str() {
            Ok(name) => open_iface(name, bench_timeout_wall_ms),
            Err(_) => {
                registry::set_global_error("dct_sil_open: iface is not UTF-8".into());
                DCT_SIL_E_OPEN
            }
        }
    })
}

/// `int32_t dct_sil_wait_step(int32_t h, dct_sil_step *step)`.
#[no_mangle]
pub extern "C" fn dct_sil_wait_step(h: i32, step: *mut DctSilStep) -> i32 {
    if step.is_null() {
        registry::set_global_error("dct_sil_wait_step: step is NULL".into());
        return DCT_SIL_E_NULL;
    }
    with_entry(h, |entry| {
        let (code, s) = wait_step(entry)?;
        // SAFETY: non-null and, by the header's contract, points to a writable
        // dct_sil_step (same layout: repr(C), checked by tests and the header's asserts).
        unsafe { step.write(s) };
        Ok(code)
    })
}

/// `int32_t dct_sil_recv(int32_t h, dct_sil_frame *frame)`: 1 with a frame, 0 when the
/// step's frames have all been read.
#[no_mangle]
pub extern "C" fn dct_sil_recv(h: i32, frame: *mut DctSilFrame) -> i32 {
    if frame.is_null() {
        registry::set_global_error("dct_sil_recv: frame is NULL".into());
        return DCT_SIL_E_NULL;
    }
    with_entry(h, |entry| {
        let Some(f) = entry.frames.pop_front() else {
            return Ok(0);
        };
        // SAFETY: non-null, points to a writable dct_sil_frame by the header's contract.
        unsafe { frame.write(DctSilFrame::from(&f)) };
        Ok(1)
    })
}

/// `int32_t dct_sil_send(int32_t h, const dct_sil_frame *frame)`.
#[no_mangle]
pub extern "C" fn dct_sil_send(h: i32, frame: *const DctSilFrame) -> i32 {
    if frame.is_null() {
        registry::set_global_error("dct_sil_send: frame is NULL".into());
        return DCT_SIL_E_NULL;
    }
    // SAFETY: non-null, points to a readable dct_sil_frame by the header's contract;
    // copied out at once (every bit pattern of it is a valid DctSilFrame).
    let f = unsafe { frame.read() };
    with_entry(h, |entry| send(entry, f))
}

/// `int32_t dct_sil_step_done(int32_t h)`.
#[no_mangle]
pub extern "C" fn dct_sil_step_done(h: i32) -> i32 {
    with_entry(h, |entry| {
        entry.client.step_done().map_err(sil_err)?;
        Ok(0)
    })
}

/// `int32_t dct_sil_seal(dct_sil_frame *frame, uint8_t counter)`.
#[no_mangle]
pub extern "C" fn dct_sil_seal(frame: *mut DctSilFrame, counter: u8) -> i32 {
    if frame.is_null() {
        registry::set_global_error("dct_sil_seal: frame is NULL".into());
        return DCT_SIL_E_NULL;
    }
    guard(|| {
        // SAFETY: non-null, points to a readable and writable dct_sil_frame by the
        // header's contract; no other reference to it exists during the call.
        let f = unsafe { &mut *frame };
        seal(f, counter)
    })
}

/// `size_t dct_sil_last_error(int32_t h, char *buf, size_t len)`: the message of the last
/// error of `h` (of the last call without a valid handle for an unknown `h`), NUL
/// terminated and cut to `len`; returns its full length.
#[no_mangle]
pub extern "C" fn dct_sil_last_error(h: i32, buf: *mut c_char, len: usize) -> usize {
    let message = catch_unwind(|| match registry::get(h) {
        Some(e) => lock(&e).last_error.clone(),
        None => registry::global_error(),
    })
    .unwrap_or_default();
    if !buf.is_null() && len > 0 {
        let n = message.len().min(len - 1);
        // SAFETY: buf is non-null and, by the header's contract, has room for len bytes;
        // n + 1 <= len bytes are written, the message's bytes cannot overlap it.
        unsafe {
            std::ptr::copy_nonoverlapping(message.as_ptr(), buf.cast::<u8>(), n);
            buf.add(n).write(0);
        }
    }
    message.len()
}

/// `int32_t dct_sil_close(int32_t h)`.
#[no_mangle]
pub extern "C" fn dct_sil_close(h: i32) -> i32 {
    guard(|| {
        if registry::remove(h) {
            0
        } else {
            registry::set_global_error(format!("{h} is not an open dct_sil handle"));
            DCT_SIL_E_HANDLE
        }
    })
}
