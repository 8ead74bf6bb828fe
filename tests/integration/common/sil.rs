//! Virtual-time runs as processes: `dct-bench run --clock virtual` and `dct-tcu --clock
//! virtual` on one interface (`vcan0` in the VM, `unix:NAME` on the host), and the
//! comparison of two runs' candump logs.

use dct_bench::virtual_time::protocol::{self, Answer};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};

pub fn configs() -> PathBuf {
    super::root().join("bench-configs")
}

/// The run-up scenario (strategy `strategy`) cut to `duration_s`, judged on reaching
/// `min_gear`, in `dir` with the files it names.
pub fn runup(dir: &Path, strategy: &str, duration_s: f64, min_gear: u8) -> PathBuf {
    let sc = dir.join("scenarios");
    std::fs::create_dir_all(&sc).expect("mkdir");
    for f in ["dct_paper.toml", "tcu_reference.toml"] {
        std::fs::copy(configs().join(f), dir.join(f)).expect("copy config");
    }
    let text = std::fs::read_to_string(configs().join(format!("scenarios/runup_{strategy}.toml")))
        .expect("read the run-up");
    let text = text
        .replace("duration_s = 10.0", &format!("duration_s = {duration_s}"))
        .replace(
            "name = \"reaches 4th gear\"\nkind = \"min_gear_reached\"\nlimit = 4",
            &format!("name = \"reaches gear {min_gear}\"\nkind = \"min_gear_reached\"\nlimit = {min_gear}"),
        );
    // The upshifts up to `min_gear` are the events of the shortened run.
    let shifts: Vec<String> = (1..min_gear)
        .map(|g| format!("\"{g}-{}\"", g + 1))
        .collect();
    let text = text.replace(
        "sequence = [\"1-2\", \"2-3\", \"3-4\"]",
        &format!("sequence = [{}]", shifts.join(", ")),
    );
    assert!(
        text.contains(&format!("name = \"reaches gear {min_gear}\""))
            && text.contains(&format!("sequence = [{}]", shifts.join(", "))),
        "the run-up's gear or shift-sequence criterion has changed: update this test"
    );
    let p = sc.join(format!("vcan_runup_{strategy}.toml"));
    std::fs::write(&p, text).expect("write scenario");
    p
}

/// `dct-tcu --clock virtual` with the reference calibration and `strategy` on `iface`,
/// reporting to `report`.
pub fn start_tcu(iface: &str, strategy: &str, report: &Path) -> Child {
    Command::new(env!("CARGO_BIN_EXE_dct-tcu"))
        .args([
            "--iface",
            iface,
            "--strategy",
            strategy,
            "--clock",
            "virtual",
        ])
        .arg("--config")
        .arg(configs().join("tcu_reference.toml"))
        .arg("--report")
        .arg(report)
        .stdout(Stdio::inherit())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("dct-tcu starts")
}

/// `dct-bench run SCENARIO --clock virtual` into `out`, on `iface` or (None) with the
/// built-in TCU in process.
pub fn bench(sc: &Path, out: &Path, iface: Option<&str>) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_dct-bench"));
    c.arg("run").arg(sc).args(["--clock", "virtual"]);
    if let Some(i) = iface {
        c.args(["--iface", i]);
    }
    c.args(["--no-rt", "--no-plots", "--quiet"])
        .arg("--out")
        .arg(out)
        .output()
        .expect("dct-bench starts")
}

/// What a bench run and its TCU process gave.
pub struct PairRun {
    pub bench: Output,
    pub tcu_ok: bool,
    /// dct-tcu's report (tcu.json).
    pub tcu: serde_json::Value,
    pub out: PathBuf,
}

impl PairRun {
    pub fn stdout(&self) -> String {
        String::from_utf8_lossy(&self.bench.stdout).into_owned()
    }

    /// Every criterion passed (exit 0), and dct-tcu ran to the bench's final step (exit 0,
    /// outcome "final") without ever losing the bench.
    pub fn assert_passed_to_the_final_step(&self) {
        assert_eq!(self.bench.status.code(), Some(0), "{}", self.stdout());
        assert!(
            self.tcu_ok,
            "dct-tcu ends 0 on the final step: {}",
            self.tcu
        );
        assert_eq!(self.tcu["outcome"], "final", "{}", self.tcu);
        assert_eq!(self.tcu["tcu"]["counts"]["lost_events"], 0, "{}", self.tcu);
    }

    /// The same scenario `sc` with the built-in TCU in process (into `dir/in-process`) steps
    /// exactly as this run ([`assert_same_run`]).
    pub fn assert_same_as_in_process(&self, sc: &Path, dir: &Path) {
        let in_process = dir.join("in-process");
        let o = bench(sc, &in_process, None);
        // stderr too: the in-process TCU's own error is a warning there.
        assert_eq!(
            o.status.code(),
            Some(0),
            "{}\n{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        assert_same_run(&self.out, &in_process);
    }
}

/// The bench and dct-tcu (strategy `strategy`) as two processes over `iface`, in `dir/name`.
pub fn pair(dir: &Path, name: &str, sc: &Path, iface: &str, strategy: &str) -> PairRun {
    let report = dir.join(format!("{name}-tcu.json"));
    let tcu = start_tcu(iface, strategy, &report);
    let out = dir.join(name);
    let bench = bench(sc, &out, Some(iface));
    let status = tcu.wait_with_output().expect("dct-tcu ends").status;
    eprintln!(
        "{}\n{}",
        String::from_utf8_lossy(&bench.stdout),
        String::from_utf8_lossy(&bench.stderr)
    );
    let tcu = std::fs::read_to_string(&report)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or(serde_json::Value::Null);
    PairRun {
        bench,
        tcu_ok: status.success(),
        tcu,
        out,
    }
}

pub fn read(dir: &Path, f: &str) -> String {
    std::fs::read_to_string(dir.join(f))
        .unwrap_or_else(|e| panic!("{}: {e}", dir.join(f).display()))
}

/// A run's candump log without the interface name and without the TCU's Ready frames: how
/// many Readys arrive before the handshake depends on wall time by design (re-sent every
/// 100 ms until the bench is up); every other line is fixed by the scenario.
pub fn candump_without_ready(dir: &Path) -> Vec<String> {
    read(dir, "candump.log")
        .lines()
        .filter_map(|l| {
            let line = dct_can::candump::parse_line(l).unwrap_or_else(|e| panic!("{e}"));
            let ready = protocol::is_step_done(&line.frame)
                && protocol::decode_step_done(&line.frame).is_ok_and(|d| d.answer == Answer::Ready);
            (!ready).then(|| l.replacen(&format!(" {} ", line.iface), " IFACE ", 1))
        })
        .collect()
}

/// Asserts that runs `a` and `b` stepped alike: the same journal (every TCU frame applied at
/// the same tick, every tick's digest) and the same candump log apart from Ready frames.
pub fn assert_same_run(a: &Path, b: &Path) {
    let (ja, jb) = (read(a, "journal.txt"), read(b, "journal.txt"));
    assert!(
        ja.lines().count() > 100,
        "a journal of {} lines",
        ja.lines().count()
    );
    if ja != jb {
        let first = ja
            .lines()
            .zip(jb.lines())
            .position(|(x, y)| x != y)
            .unwrap_or(ja.lines().count().min(jb.lines().count()));
        panic!(
            "the journals of {} and {} differ from line {} on",
            a.display(),
            b.display(),
            first + 1
        );
    }
    let (ca, cb) = (candump_without_ready(a), candump_without_ready(b));
    assert!(ca.len() > 1000, "a candump log of {} lines", ca.len());
    if let Some(i) = ca.iter().zip(&cb).position(|(x, y)| x != y) {
        panic!(
            "the candump logs differ at frame {i}: {} / {}",
            ca[i], cb[i]
        );
    }
    assert_eq!(ca.len(), cb.len(), "the candump logs' lengths");
}
