//! examples/c-tcu built with `make tcu` (cc, with the static library of this build; `make`,
//! which runs cargo, when there is none) and run
//! as its own process against a scripted bench over the host-only `unix:NAME` transport.

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::time::Duration;

use dct_messages::{BenchClutchFb, Message, TcuClutchCmd};
use dct_sil::scripted::ScriptedBench;
use dct_sil::unix_bus::{Side, UnixDatagramBus};

const WAIT: Duration = Duration::from_secs(10);

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Builds the example into a temp dir; `None` (and a loud SKIPPED) without cc or make.
fn build(dir: &tempfile::TempDir) -> Option<PathBuf> {
    for tool in ["cc", "make"] {
        if Command::new("sh")
            .args(["-c", &format!("command -v {tool}")])
            .output()
            .map_or(true, |o| !o.status.success())
        {
            eprintln!("SKIPPED: no `{tool}` on this machine: the C example cannot be built");
            return None;
        }
    }
    let out = dir.path().join("tcu");
    let mut make = Command::new("make");
    make.arg("-C")
        .arg(root().join("examples/c-tcu"))
        .arg(format!("OUT={}", out.display()));
    // The static library of the build that made this test: `make tcu`, cc only. A `make`
    // that runs cargo from inside a test resolves the features anew and recompiles (a
    // minute); scripts/test-all runs `cargo build` first so that the library is there.
    match built_library() {
        Some(lib) => make.arg("tcu").arg(format!("LIB={}", lib.display())),
        None => make.arg("all"),
    };
    let status = make.status().expect("make runs");
    assert!(status.success(), "make of examples/c-tcu failed");
    Some(out)
}

/// `libdct_sil_c.a` in this test's profile directory (target/debug for the test profile),
/// when it is the newest build of the library there. `cargo build` copies the library up
/// there; `cargo test` and nextest build it in deps/ only, so a copy older than the newest
/// build in deps/ may be stale: then `None`, and make builds it.
fn built_library() -> Option<PathBuf> {
    let exe = std::env::current_exe().ok()?;
    let profile_dir = exe.parent()?.parent()?;
    let modified = |p: &std::path::Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
    let lib = profile_dir.join("libdct_sil_c.a");
    let copied_up = modified(&lib)?;
    let newest_build = std::fs::read_dir(profile_dir.join("deps"))
        .ok()?
        .filter_map(Result::ok)
        .filter(|e| {
            let name = e.file_name();
            let name = name.to_string_lossy();
            name.starts_with("libdct_sil_c-") && name.ends_with(".a")
        })
        .filter_map(|e| modified(&e.path()))
        .max()?;
    (copied_up >= newest_build).then_some(lib)
}

#[test]
fn the_c_tcu_answers_every_step_and_exits_on_final() {
    let dir = tempfile::tempdir().unwrap();
    let Some(exe) = build(&dir) else { return };
    let name = format!("c-tcu-{}", std::process::id());
    let mut bench =
        ScriptedBench::new(Arc::new(UnixDatagramBus::open(&name, Side::Bench).unwrap()));
    let child = Command::new(&exe)
        .args([format!("unix:{name}"), "5000".into()])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the C TCU starts");
    bench.wait_ready(WAIT).unwrap();
    let mut counters = Vec::new();
    for k in 0..20u16 {
        let fb = BenchClutchFb {
            clutch1_force_actual_n: 900.0,
            clutch2_force_actual_n: 0.0,
        };
        bench.send(&fb.encode(k as u8 & 0x0F)).unwrap();
        let now_us = (u64::from(k) + 1) * 1000;
        bench.time_sync(k, now_us, false).unwrap();
        let a = bench.wait_step_done(WAIT).unwrap();
        assert_eq!(a.done.step_done_step, f64::from(k));
        assert_eq!(a.done.step_done_frames, a.frames.len() as f64);
        // TCU_ClutchCmd every 2 ms of simulated time, valid E2E.
        assert_eq!(a.frames.len(), usize::from(now_us % 2000 == 0), "step {k}");
        for f in &a.frames {
            let cmd = TcuClutchCmd::decode(f).expect("a valid TCU_ClutchCmd");
            assert_eq!(cmd.value.clutch1_force_target_n, 1000.0);
            counters.push(cmd.counter.unwrap());
        }
    }
    bench.time_sync(20, 21_000, true).unwrap();
    let out = child.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout} {}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("20 steps, 20 bench frames, 10 clutch commands"),
        "{stdout}"
    );
    assert!(stdout.contains("900.0 N"), "{stdout}");
    assert_eq!(
        counters,
        (0..10).collect::<Vec<u8>>(),
        "alive counter counts"
    );
}

#[test]
fn the_c_tcu_exits_3_when_the_bench_goes_silent() {
    let dir = tempfile::tempdir().unwrap();
    let Some(exe) = build(&dir) else { return };
    let name = format!("c-tcu-silent-{}", std::process::id());
    let mut bench =
        ScriptedBench::new(Arc::new(UnixDatagramBus::open(&name, Side::Bench).unwrap()));
    let child = Command::new(&exe)
        .args([format!("unix:{name}"), "300".into()])
        .stderr(Stdio::piped())
        .spawn()
        .expect("the C TCU starts");
    bench.wait_ready(WAIT).unwrap();
    bench.time_sync(0, 1000, false).unwrap();
    bench.wait_step_done(WAIT).unwrap();
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{stderr}");
    assert!(stderr.contains("no BENCH_TimeSync"), "{stderr}");
    assert!(
        stderr.contains("last step 0 at simulated time 1000 us"),
        "{stderr}"
    );
}
