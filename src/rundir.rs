//! The run directory: summary, time series, resolved config, plots.

use crate::lockstep::{Recording, RigRecording};
use crate::summary::RunSummary;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

/// The default of `dct-bench run` (and the plant `dct-bench doctor` probes with): the
/// run-up scenario and the files it names, embedded so that a binary runs it from anywhere.
pub const DEFAULT_SCENARIO: [(&str, &str); 3] = [
    (
        "scenarios/runup_a.toml",
        include_str!("../bench-configs/scenarios/runup_a.toml"),
    ),
    (
        "dct_paper.toml",
        include_str!("../bench-configs/dct_paper.toml"),
    ),
    (
        "tcu_reference.toml",
        include_str!("../bench-configs/tcu_reference.toml"),
    ),
];
pub const DEFAULT_SCENARIO_NAME: &str = "runup_a";

/// Writes the embedded default scenario under `dir` (what ran is kept with the run) and
/// returns the path of its scenario file.
pub fn write_default_scenario(dir: &Path) -> std::io::Result<std::path::PathBuf> {
    for (rel, text) in DEFAULT_SCENARIO {
        let path = dir.join(rel);
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent)?;
        }
        std::fs::write(&path, text)?;
    }
    Ok(dir.join(DEFAULT_SCENARIO[0].0))
}

pub fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> std::io::Result<()> {
    let f = BufWriter::new(File::create(path)?);
    serde_json::to_writer_pretty(f, value).map_err(std::io::Error::other)
}

pub fn write_summary(dir: &Path, s: &RunSummary) -> std::io::Result<()> {
    write_json(&dir.join("summary.json"), s)
}

/// `series.csv`: one row per tick (every `every`-th), SI units named in the header.
pub fn write_series_csv(path: &Path, r: &Recording, every: usize) -> std::io::Result<()> {
    let mut csv = crate::series_csv::SeriesCsv::create(path, every)?;
    for k in 0..r.len() {
        csv.offer(&r.row(k))?;
    }
    csv.finish()
}

pub fn write_rig_csv(path: &Path, r: &RigRecording) -> std::io::Result<()> {
    let mut w = BufWriter::new(File::create(path)?);
    writeln!(w, "t_s,pinion_speed_rad_s,wheel_speed_rad_s,x_m,force_n")?;
    for k in 0..r.t_s.len() {
        writeln!(
            w,
            "{:.6},{:.5},{:.5},{:.4e},{:.4e}",
            r.t_s[k], r.pinion_speed_rad_s[k], r.wheel_speed_rad_s[k], r.x_m[k], r.force_n[k]
        )?;
    }
    w.flush()
}
