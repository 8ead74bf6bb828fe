//! Whether a lockstep run that records its series fits in this machine's memory, checked
//! before it starts: a run too long for the machine is refused with the figures, instead of
//! an allocation failure (or the OOM killer) hours into it.

/// Peak memory of a recording lockstep run per tick (bytes): the full-rate recording, the
/// plots' columns and the scalograms' working set. Measured as the slope of peak RSS over
/// the simulated duration (`sim runup_a` with `duration_s` 2 and 6: 8.15 MB per simulated
/// second at 10 kHz, i.e. 815 B per tick), rounded up.
pub const RECORDED_BYTES_PER_TICK: u64 = 850;

/// What a run costs besides its recording (the plant, the TCU, the binary), bytes.
pub const BASE_BYTES: u64 = 30 << 20;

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

/// Estimated peak bytes of `concurrent` recording runs of `ticks` ticks each.
pub fn recording_bytes(ticks: u64, concurrent: u64) -> f64 {
    concurrent as f64 * (ticks as f64 * RECORDED_BYTES_PER_TICK as f64 + BASE_BYTES as f64)
}

/// Refuses `concurrent` recording runs of `ticks` ticks when they cannot fit in
/// `available` bytes; the message gives the figures and what to do instead.
pub fn check_recording(
    what: &str,
    ticks: u64,
    concurrent: u64,
    available: Option<u64>,
) -> Result<(), String> {
    let need = recording_bytes(ticks, concurrent);
    match available {
        Some(avail) if need > avail as f64 => Err(format!(
            "{what}: {ticks} ticks{} with series need about {} ({RECORDED_BYTES_PER_TICK} B per tick recorded), \
             but this machine has {} available. Shorten duration_s, or run it without series \
             (`dct-bench sweep` keeps none unless --keep-runs{})",
            if concurrent > 1 { format!(" x {concurrent} parallel runs") } else { String::new() },
            human_bytes(need),
            human_bytes(avail as f64),
            if concurrent > 1 { "; or fewer --jobs" } else { "" }
        )),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_duration_the_machine_cannot_hold_is_refused_with_figures() {
        // duration_s = 1e9 at 10 kHz.
        let e = check_recording("runup_a", 10_000_000_000_000, 1, Some(20 << 30)).unwrap_err();
        assert!(
            e.contains("8.5 PB") && e.contains("21.5 GB available"),
            "{e}"
        );
        assert!(check_recording("runup_a", 100_000, 1, Some(20 << 30)).is_ok());
        let e = check_recording("x", 18_000_000, 4, Some(20 << 30)).unwrap_err();
        assert!(
            e.contains("x 4 parallel runs") && e.contains("fewer --jobs"),
            "{e}"
        );
        assert!(
            check_recording("x", u64::MAX, 1, None).is_ok(),
            "unknown: not refused"
        );
    }

    #[test]
    fn this_machine_reports_its_memory() {
        if cfg!(target_os = "linux") {
            assert!(available_bytes().is_some_and(|b| b > 0));
        }
    }
}
