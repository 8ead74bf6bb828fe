//! The C functions called from Rust in process, against a scripted bench on the virtual bus.

use std::ptr;
use std::thread;
use std::time::Duration;

use dct_can::VirtualBus;
use dct_messages::{Message, TcuClutchCmd};
use dct_sil::scripted::ScriptedBench;

use super::*;

const WAIT: Duration = Duration::from_secs(5);

fn quick() -> SilConfig {
    SilConfig {
        ready_resend_wall_ms: 10,
        bench_timeout_wall_s: 0.3,
        startup_timeout_wall_s: 0.3,
        ..SilConfig::default()
    }
}

fn last_error(h: i32) -> String {
    let mut buf = [0 as c_char; 512];
    let n = dct_sil_last_error(h, buf.as_mut_ptr(), buf.len());
    // c_char is i8 or u8: every value is one byte.
    let bytes: Vec<u8> = buf.iter().map(|&c| c as u8).collect();
    let text = CStr::from_bytes_until_nul(&bytes).unwrap();
    assert!(n >= text.to_bytes().len());
    text.to_string_lossy().into_owned()
}

#[test]
fn layouts_match_the_header() {
    assert_eq!(std::mem::size_of::<DctSilFrame>(), 72);
    assert_eq!(std::mem::size_of::<DctSilStep>(), 24);
    assert_eq!(std::mem::offset_of!(DctSilFrame, data), 7);
    assert_eq!(std::mem::offset_of!(DctSilStep, now_us), 8);
}

#[test]
fn a_step_through_the_c_functions() {
    let bus = VirtualBus::new("vsilc");
    let h = open_on_bus(Arc::new(bus.node(64)), quick());
    assert!(h > 0);
    let mut bench = ScriptedBench::new(Arc::new(bus.node(64)));
    let script = thread::spawn(move || {
        bench.wait_ready(WAIT).unwrap();
        for i in 0..3u8 {
            bench
                .send(&Frame::new(0x101, false, false, &[i; 8]).unwrap())
                .unwrap();
        }
        bench.time_sync(0, 1000, false).unwrap();
        let answer = bench.wait_step_done(WAIT).unwrap();
        bench.time_sync(1, 2000, true).unwrap();
        answer
    });
    let mut step = DctSilStep::default();
    assert_eq!(dct_sil_wait_step(h, &mut step), DCT_SIL_STEP);
    assert_eq!((step.step, step.now_us, step.n_frames), (0, 1000, 3));
    let mut frame = DctSilFrame::from(&Frame::default());
    for i in 0..3 {
        assert_eq!(dct_sil_recv(h, &mut frame), 1);
        assert_eq!((frame.id, frame.data[0]), (0x101, i));
    }
    assert_eq!(dct_sil_recv(h, &mut frame), 0, "all read");
    let cmd = TcuClutchCmd {
        clutch1_force_target_n: 1000.0,
        clutch2_force_target_n: 0.0,
    };
    let mut out = DctSilFrame::from(&cmd.encode(0));
    out.data[0] = 0; // spoil the CRC, then seal it again with counter 3
    assert_eq!(dct_sil_seal(&mut out, 3), 0);
    assert_eq!(dct_sil_send(h, &out), 0);
    assert_eq!(dct_sil_step_done(h), 0);
    assert_eq!(dct_sil_wait_step(h, &mut step), DCT_SIL_FINAL);
    let answer = script.join().unwrap();
    assert_eq!(answer.done.step_done_frames, 1.0);
    let got = TcuClutchCmd::decode(&answer.frames[0]).expect("sealed frame valid");
    assert_eq!((got.value, got.counter), (cmd, Some(3)));
    assert_eq!(dct_sil_close(h), 0);
    assert_eq!(dct_sil_close(h), DCT_SIL_E_HANDLE, "closed twice");
}

#[test]
fn null_pointers_and_bad_handles_are_error_codes() {
    let mut step = DctSilStep::default();
    let mut frame = DctSilFrame::from(&Frame::default());
    assert_eq!(dct_sil_open(ptr::null(), 0), DCT_SIL_E_NULL);
    assert!(last_error(0).contains("NULL"));
    assert_eq!(dct_sil_wait_step(12345, &mut step), DCT_SIL_E_HANDLE);
    assert!(last_error(12345).contains("12345 is not an open dct_sil handle"));
    assert_eq!(dct_sil_recv(-1, &mut frame), DCT_SIL_E_HANDLE);
    assert_eq!(dct_sil_send(0, &frame), DCT_SIL_E_HANDLE);
    assert_eq!(dct_sil_step_done(7777), DCT_SIL_E_HANDLE);
    assert_eq!(dct_sil_close(0), DCT_SIL_E_HANDLE);
    let bus = VirtualBus::new("vsilc-null");
    let h = open_on_bus(Arc::new(bus.node(8)), quick());
    assert_eq!(dct_sil_wait_step(h, ptr::null_mut()), DCT_SIL_E_NULL);
    assert_eq!(dct_sil_recv(h, ptr::null_mut()), DCT_SIL_E_NULL);
    assert_eq!(dct_sil_send(h, ptr::null()), DCT_SIL_E_NULL);
    assert_eq!(dct_sil_seal(ptr::null_mut(), 0), DCT_SIL_E_NULL);
    assert_eq!(dct_sil_last_error(h, ptr::null_mut(), 0), 0);
    // Out of order and malformed input.
    assert_eq!(
        dct_sil_send(h, &frame),
        DCT_SIL_E_USAGE,
        "send before a step"
    );
    assert!(
        last_error(h).contains("outside a step"),
        "{}",
        last_error(h)
    );
    frame.len = 9;
    assert_eq!(dct_sil_seal(&mut frame, 0), DCT_SIL_E_FRAME);
    assert_eq!(dct_sil_close(h), 0);
}

#[test]
fn a_silent_bench_is_bench_gone_with_the_message() {
    let bus = VirtualBus::new("vsilc-silent");
    let h = open_on_bus(Arc::new(bus.node(8)), quick());
    let mut step = DctSilStep::default();
    assert_eq!(dct_sil_wait_step(h, &mut step), DCT_SIL_E_BENCH_GONE);
    let message = last_error(h);
    assert!(message.contains("no BENCH_TimeSync"), "{message}");
    // A tiny buffer gets a cut, terminated message and the full length.
    let mut small = [1 as c_char; 4];
    let n = dct_sil_last_error(h, small.as_mut_ptr(), small.len());
    assert_eq!(n, message.len());
    assert_eq!(small[3], 0);
    assert_eq!(dct_sil_close(h), 0);
}

#[test]
fn open_refuses_a_missing_interface() {
    let name = std::ffi::CString::new("dct-no-such-can9").unwrap();
    assert_eq!(dct_sil_open(name.as_ptr(), 100), DCT_SIL_E_OPEN);
    assert!(
        last_error(0).contains("dct-no-such-can9"),
        "{}",
        last_error(0)
    );
}
