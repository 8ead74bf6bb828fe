//! `series.csv` of a driveline run, written row by row as the ticks come: a recording in
//! memory and a streamed run write the same bytes (one formatting, here).

use crate::recording::SeriesRow;
use dct_model::driveline::{BODY_NAMES, MESH_NAMES};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Columns after the speeds and the meshes, in order.
const TAIL_HEADER: &str = ",clutch1_torque_nm,clutch2_torque_nm,clutch1_slip_rad_s,clutch2_slip_rad_s,clutch1_force_n,clutch2_force_n,fork_odd_mm,fork_even_mm,engaged_odd,engaged_even,engine_torque_nm,output_torque_nm,tcu_phase,tcu_gear";

/// Bytes of one `series.csv` row at most in practice (measured: 430-470 on the run-ups and
/// the drive cycle), for the disk check of `crate::memory`.
pub const ROW_BYTES: u64 = 500;

/// A `series.csv` being written: the header, then every `every`-th tick offered. It is
/// written as `PATH.partial` and renamed to `PATH` by [`SeriesCsv::finish`]: a run that
/// fails midway leaves its rows under the `.partial` name, kept but never mistaken for a
/// whole run's series.
pub struct SeriesCsv {
    w: BufWriter<File>,
    path: PathBuf,
    every: u64,
    offered: u64,
}

/// Where a file streamed to `path` stands until it is complete: `path` + `.partial`.
pub fn partial_path(path: &Path) -> PathBuf {
    let mut name = path.as_os_str().to_os_string();
    name.push(".partial");
    PathBuf::from(name)
}

/// Flushes `w`, the writer of `partial_path(path)`, and gives the file its final name `path`;
/// an error here is a lost file (disk full).
pub fn finish_partial(mut w: impl Write, path: &Path) -> std::io::Result<()> {
    w.flush()?;
    drop(w);
    std::fs::rename(partial_path(path), path)
}

impl SeriesCsv {
    /// Creates `path.partial` and writes the header.
    pub fn create(path: &Path, every: usize) -> std::io::Result<SeriesCsv> {
        let mut w = BufWriter::with_capacity(1 << 16, File::create(partial_path(path))?);
        write!(w, "t_s")?;
        for b in BODY_NAMES {
            write!(w, ",speed_{b}_rad_s")?;
        }
        for m in MESH_NAMES {
            write!(w, ",x_{m}_m,force_{m}_n")?;
        }
        writeln!(w, "{TAIL_HEADER}")?;
        Ok(SeriesCsv {
            w,
            path: path.to_path_buf(),
            every: every.max(1) as u64,
            offered: 0,
        })
    }

    /// The next tick: written when it is an `every`-th one (the first always is).
    pub fn offer(&mut self, r: &SeriesRow) -> std::io::Result<()> {
        let due = self.offered.is_multiple_of(self.every);
        self.offered += 1;
        if due {
            write_row(&mut self.w, r)?;
        }
        Ok(())
    }

    /// Flushes and closes the file and gives it its final name; an error here is a lost
    /// series (disk full).
    pub fn finish(self) -> std::io::Result<()> {
        finish_partial(self.w, &self.path)
    }
}

fn write_row(w: &mut impl Write, r: &SeriesRow) -> std::io::Result<()> {
    write!(w, "{:.6}", r.t_s)?;
    for v in r.speed_rad_s {
        write!(w, ",{v:.5}")?;
    }
    for (x, f) in r.mesh_x_m.iter().zip(r.mesh_force_n) {
        write!(w, ",{x:.4e},{f:.4e}")?;
    }
    let (c, s, f) = (r.clutch_torque_nm, r.clutch_slip_rad_s, r.clutch_force_n);
    let (fm, g) = (r.fork_mm, r.engaged_gear);
    writeln!(
        w,
        ",{:.3},{:.3},{:.4},{:.4},{:.1},{:.1},{:.3},{:.3},{},{},{:.3},{:.3},{},{}",
        c[0],
        c[1],
        s[0],
        s[1],
        f[0],
        f[1],
        fm[0],
        fm[1],
        g[0],
        g[1],
        r.engine_torque_nm,
        r.output_torque_nm,
        r.phase.name(),
        r.gear
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(t_s: f64) -> SeriesRow {
        let o = dct_model::DriveLineOutputs {
            time_s: t_s,
            ..Default::default()
        };
        SeriesRow::of(&o, &dct_tcu::TcuOutputs::default())
    }

    fn lines(path: &Path) -> usize {
        std::fs::read_to_string(path).map_or(0, |s| s.lines().count())
    }

    #[test]
    fn a_series_is_partial_until_finished() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("series.csv");
        let mut s = SeriesCsv::create(&path, 2).expect("create");
        for k in 0..5 {
            s.offer(&row(k as f64 * 1e-4)).expect("row");
        }
        // A run that stops here (an error, a panic unwinding) drops the writer unfinished.
        drop(s);
        assert!(!path.exists(), "no series.csv for a run that did not end");
        assert_eq!(
            lines(&partial_path(&path)),
            1 + 3,
            "header + ticks 0, 2, 4 kept"
        );

        let mut s = SeriesCsv::create(&path, 1).expect("create again");
        s.offer(&row(0.0)).expect("row");
        s.finish().expect("finish");
        assert_eq!(lines(&path), 2);
        assert!(!partial_path(&path).exists(), "renamed, not copied");
    }
}
