//! Golden digests of the paper's run-up (a) in lockstep: a change detector, not a paper check.
//!
//! The lockstep run (`dct-bench sim`) is deterministic: the same code and configs give the
//! same bits. This test runs `bench-configs/scenarios/runup_a.toml` for its 10 s and compares
//! - `tests/golden/runup_a.summary.json`: the run's `summary.json` (with `wall_s` set to 0),
//!   stored whole so that `git diff` shows what a change did (shift times, rattle maps,
//!   rattle indices, energy);
//! - `tests/golden/runup_a.digests`: FNV-1a 64 digests of the full-rate series (every body's
//!   speed, every mesh's relative displacement and force, clutch torques, slips and clamp
//!   forces, forks, engaged gears, engine and output torque, TCU phase and gear, floats by
//!   their IEEE-754 bits) and of the summary text.
//!
//! A refactor must leave both unchanged. A change meant to alter the plant, the TCU or the
//! configs changes them: update the golden files with
//!
//! ```sh
//! DCT_UPDATE_GOLDEN=1 cargo nextest run --test integration -E 'test(/^golden::/)'
//! ```
//!
//! and commit them with the change, saying in the message why the run-up changed (the diff
//! of `runup_a.summary.json` shows how). docs/design.md, "Golden digests", says the same.

use dct_bench::lockstep::{run_driveline, LockstepRun};
use dct_scenario::Scenario;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

const UPDATE_ENV: &str = "DCT_UPDATE_GOLDEN";

fn golden_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden")
}

/// FNV-1a, 64 bit: stable across Rust releases and platforms.
#[derive(Clone, Copy)]
struct Fnv(u64);

impl Fnv {
    fn new() -> Fnv {
        Fnv(0xcbf2_9ce4_8422_2325)
    }
    fn bytes(&mut self, b: &[u8]) {
        for &x in b {
            self.0 ^= u64::from(x);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    fn f64s(&mut self, v: &[f64]) {
        for x in v {
            self.bytes(&x.to_bits().to_le_bytes());
        }
    }
}

/// Digest of every recorded series, in a fixed order.
fn series_digest(run: &LockstepRun) -> u64 {
    let r = &run.recording;
    let mut h = Fnv::new();
    h.f64s(&r.t_s);
    for v in &r.speed_rad_s {
        h.f64s(v);
    }
    for v in r.mesh_x_m.iter().chain(&r.mesh_force_n) {
        h.f64s(v);
    }
    for v in r
        .clutch_torque_nm
        .iter()
        .chain(&r.clutch_slip_rad_s)
        .chain(&r.clutch_force_n)
        .chain(&r.fork_mm)
    {
        h.f64s(v);
    }
    for g in &r.engaged_gear {
        h.bytes(g);
    }
    h.f64s(&r.engine_torque_nm);
    h.f64s(&r.output_torque_nm);
    for p in &r.phase {
        h.bytes(p.name().as_bytes());
    }
    h.bytes(&r.gear);
    h.0
}

fn summary_text(run: &LockstepRun) -> String {
    let mut s = run.summary.clone();
    s.wall_s = 0.0;
    serde_json::to_string_pretty(&s).expect("the summary serialises") + "\n"
}

fn digests_text(series: u64, summary: &str) -> String {
    let mut h = Fnv::new();
    h.bytes(summary.as_bytes());
    let mut out = String::from(
        "# Golden digests of the lockstep run-up (a): see tests/integration/golden.rs.\n\
         # Update: DCT_UPDATE_GOLDEN=1 cargo nextest run --test integration -E 'test(/^golden::/)'\n",
    );
    let _ = writeln!(out, "series {series:016x}");
    let _ = writeln!(out, "summary {:016x}", h.0);
    out
}

/// Compares `got` with the golden file `name`, or writes it when updating.
fn check(name: &str, got: &str) -> Result<(), String> {
    let path = golden_dir().join(name);
    if std::env::var(UPDATE_ENV).is_ok_and(|v| v == "1") {
        std::fs::create_dir_all(golden_dir()).map_err(|e| e.to_string())?;
        std::fs::write(&path, got).map_err(|e| format!("{}: {e}", path.display()))?;
        eprintln!("UPDATED golden file {}", path.display());
        return Ok(());
    }
    let want = std::fs::read_to_string(&path).map_err(|e| {
        format!(
            "{}: {e}; create it with {UPDATE_ENV}=1 cargo nextest run --test integration -E 'test(/^golden::/)'",
            path.display()
        )
    })?;
    if want == got {
        return Ok(());
    }
    let first = want
        .lines()
        .zip(got.lines())
        .enumerate()
        .find(|(_, (a, b))| a != b)
        .map(|(i, (a, b))| format!("line {}: golden {a:?}, now {b:?}", i + 1))
        .unwrap_or_else(|| "the files differ in length".into());
    Err(format!(
        "{} changed ({first}). If the change is meant, run {UPDATE_ENV}=1 cargo nextest run \
         --test integration -E 'test(/^golden::/)' and commit the golden files, saying why the run-up changed",
        path.display()
    ))
}

#[test]
fn the_lockstep_runup_matches_its_golden_digests() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("bench-configs/scenarios/runup_a.toml");
    let scenario = Scenario::load(&path).expect("runup_a loads");
    let run = run_driveline(&scenario, true, &mut |_| {}).expect("the run-up runs");
    assert_eq!(run.recording.t_s.len() as u64, scenario.ticks());
    let summary = summary_text(&run);
    let digests = digests_text(series_digest(&run), &summary);
    let results = [
        check("runup_a.summary.json", &summary),
        check("runup_a.digests", &digests),
    ];
    let errors: Vec<String> = results.into_iter().filter_map(Result::err).collect();
    assert!(errors.is_empty(), "{}", errors.join("\n"));
}
