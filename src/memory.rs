//! Whether a lockstep run that keeps its series fits on this machine, checked before it
//! starts: a run the machine cannot hold is refused with the figures, instead of an allocation
//! failure, the OOM killer or a full disk hours into it. Runs stream their series to disk
//! (`crate::streaming`): their memory does not depend on the duration, their disk use does.

/// Peak memory of a streaming lockstep run with its series and plots, whatever its duration
/// (bytes). Measured with `cargo run --release --example bench_drive_cycle`: peak RSS 59 MB
/// for 60 s and 1800 s of the drive cycle alike (the three scalograms' block transforms, the
/// plots' envelope, the plant, the binary), rounded up.
pub const STREAMING_BYTES: u64 = 80 << 20;

/// Bytes of the plots and `summary.json` of a run, at most.
pub const PLOT_BYTES: u64 = 8 << 20;

/// Bytes this process may still allocate: the smaller of the kernel's `MemAvailable` and the
/// room left under a cgroup v2 `memory.max` (containers, Kubernetes, Slurm); `None` if
/// neither can be read (not Linux).
pub fn available_bytes() -> Option<u64> {
    let meminfo = std::fs::read_to_string("/proc/meminfo").ok().and_then(|t| {
        t.lines()
            .find(|l| l.starts_with("MemAvailable:"))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|kb| kb.parse::<u64>().ok())
            .map(|kb| kb * 1024)
    });
    let read = |f: &str| {
        std::fs::read_to_string(format!("/sys/fs/cgroup/{f}"))
            .ok()
            .and_then(|t| t.trim().parse::<u64>().ok())
    };
    let cgroup = match (read("memory.max"), read("memory.current")) {
        (Some(max), Some(cur)) => Some(max.saturating_sub(cur)),
        _ => None,
    };
    match (meminfo, cgroup) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, b) => a.or(b),
    }
}

/// CPU time of this process so far (user + system, s; NaN off Linux): for the benchmarks.
pub fn process_cpu_s() -> f64 {
    // /proc/self/stat fields 14 and 15: utime, stime in clock ticks (100 Hz on Linux).
    std::fs::read_to_string("/proc/self/stat")
        .ok()
        .and_then(|s| {
            let after = s.rsplit_once(')')?.1.to_string();
            let f: Vec<&str> = after.split_whitespace().collect();
            Some((f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?) / 100.0)
        })
        .unwrap_or(f64::NAN)
}

/// Peak resident memory of this process so far (VmHWM, MB; NaN off Linux).
pub fn peak_rss_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kb| kb.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

/// Bytes as "8.2 MB", "15.3 GB".
pub fn human_bytes(b: f64) -> String {
    let units = ["B", "kB", "MB", "GB", "TB", "PB", "EB"];
    let mut v = b;
    let mut u = 0;
    while v >= 1000.0 && u < units.len() - 1 {
        v /= 1000.0;
        u += 1;
    }
    format!("{v:.1} {}", units[u])
}

/// Bytes the file system holding `dir` (or its nearest existing parent) still has for an
/// unprivileged writer; `None` if it cannot be asked.
pub fn available_disk_bytes(dir: &std::path::Path) -> Option<u64> {
    let existing = dir.ancestors().find(|p| p.exists())?;
    let existing = if existing.as_os_str().is_empty() {
        std::path::Path::new(".")
    } else {
        existing
    };
    let st = rustix::fs::statvfs(existing).ok()?;
    Some(st.f_bavail.saturating_mul(st.f_frsize))
}

/// What `concurrent` runs of `ticks` ticks that keep their series, every `every`-th tick,
/// need: (memory, disk) in bytes.
pub fn streaming_need(ticks: u64, every: usize, concurrent: u64) -> (f64, f64) {
    let rows = ticks.div_ceil(every.max(1) as u64) as f64;
    let c = concurrent as f64;
    (
        c * STREAMING_BYTES as f64,
        c * (rows * crate::series_csv::ROW_BYTES as f64 + PLOT_BYTES as f64),
    )
}

/// Refuses `concurrent` runs of `ticks` ticks keeping their series every `every`-th tick when
/// their memory or their files cannot fit in `memory` / `disk` available bytes (`None`: not
/// known, not refused); the message gives the figures and what to do instead.
pub fn check_streaming(
    what: &str,
    ticks: u64,
    every: usize,
    concurrent: u64,
    memory: Option<u64>,
    disk: Option<u64>,
) -> Result<(), String> {
    let (need_mem, need_disk) = streaming_need(ticks, every, concurrent);
    let runs = if concurrent > 1 {
        format!(" x {concurrent} parallel runs")
    } else {
        String::new()
    };
    let fewer = if concurrent > 1 {
        "; or fewer --jobs"
    } else {
        ""
    };
    if let Some(avail) = memory.filter(|&a| need_mem > a as f64) {
        return Err(format!(
            "{what}: {ticks} ticks{runs} need about {} of memory ({} a streaming run), but this \
             machine has {} available{fewer}",
            human_bytes(need_mem),
            human_bytes(STREAMING_BYTES as f64),
            human_bytes(avail as f64),
        ));
    }
    match disk {
        Some(avail) if need_disk > avail as f64 => Err(format!(
            "{what}: {ticks} ticks{runs} with series every {every} tick(s) write about {} of \
             series.csv ({} B per row), but the run directory's disk has {} available. Shorten \
             duration_s, thin the series (--series-every N), or run it without series \
             (`dct-bench sweep` keeps none unless --keep-runs){fewer}",
            human_bytes(need_disk),
            crate::series_csv::ROW_BYTES,
            human_bytes(avail as f64),
        )),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_duration_the_disk_cannot_hold_is_refused_with_figures() {
        // duration_s = 1e9 at 10 kHz, every tick: 5 PB of series.
        let e = check_streaming(
            "runup_a",
            10_000_000_000_000,
            1,
            1,
            Some(20 << 30),
            Some(50 << 30),
        )
        .unwrap_err();
        assert!(
            e.contains("5.0 PB") && e.contains("53.7 GB available") && e.contains("--series-every"),
            "{e}"
        );
        // The memory does not grow with the duration: 1800 s fits in 1 GB.
        assert!(check_streaming("x", 18_000_000, 1, 1, Some(1 << 30), Some(50 << 30)).is_ok());
        // 18 M rows every 10th tick: 900 MB, not 9 GB.
        assert!(check_streaming("x", 18_000_000, 10, 1, Some(1 << 30), Some(1 << 30)).is_ok());
        assert!(check_streaming("x", 18_000_000, 1, 1, Some(1 << 30), Some(1 << 30)).is_err());
        let e = check_streaming("x", 18_000_000, 10, 4, Some(20 << 30), Some(2 << 30)).unwrap_err();
        assert!(
            e.contains("x 4 parallel runs") && e.contains("fewer --jobs"),
            "{e}"
        );
        let e = check_streaming("x", 100, 1, 64, Some(1 << 30), None).unwrap_err();
        assert!(
            e.contains("x: 100 ticks x 64 parallel runs need about") && e.contains("fewer --jobs"),
            "{e}"
        );
        assert!(
            check_streaming("x", u64::MAX, 1, 1, None, None).is_ok(),
            "unknown: not refused"
        );
    }

    #[test]
    fn this_machine_reports_its_memory_and_disk() {
        if cfg!(target_os = "linux") {
            assert!(available_bytes().is_some_and(|b| b > 0));
            let missing = std::env::temp_dir().join("dct-bench-no-such-dir/below");
            assert!(available_disk_bytes(&missing).is_some_and(|b| b > 0));
        }
    }
}
