//! What the flood example prints: a line per run as it ends, the table of every run, the
//! comparisons with and without the flood, the bus totals and the CPU and load figures.

use crate::paired_stats::{hodges_lehmann, median, range, sign_test_p, wilcoxon_p};
use crate::{Pair, Row};

impl Row {
    /// `lead` and the other processes' real-time threads seen during the run; empty when
    /// there were none.
    fn contention_note(&self, lead: &str) -> String {
        if self.contended() {
            format!("{lead}{}", self.contenders.join(", "))
        } else {
            String::new()
        }
    }
}

/// The line a run leaves on stderr as it ends.
pub(crate) fn print_progress(row: &Row) {
    eprintln!(
        "  {:<9} try {} misses {:>7}  load {:.2} -> {:.2}{}",
        row.name,
        row.attempt + 1,
        row.misses,
        row.load_before,
        row.load_after,
        row.contention_note("  CONTENDED by ")
    );
}

/// The table of every run, in the order they were made, and what its columns are.
pub(crate) fn print_runs(runs: &[Row]) {
    println!(
        "{:<9} {:>3} {:>7} {:>8} {:>7} {:>5} {:>9} {:>8} {:>8} {:>5} | {:>7} {:>7} {:>7} {:>4} | {:>6} {:>6} {:>6} | {:>6} {:>6} {:>11}",
        "run", "try", "ticks", "misses", "rate", "maxc", "maxlag_us", "wake99", "turn99", "fifo",
        "flood", "rx_all", "rx_unk", "rxov", "sim_fr", "sim_uk", "sim_rj", "cpu_s", "wall_s",
        "load1"
    );
    for r in runs {
        println!(
            "{:<9} {:>3} {:>7} {:>8} {:>7.1e} {:>5} {:>9.0} {:>8.1} {:>8.1} {:>5} | {:>7} {:>7} {:>7} {:>4} | {:>6} {:>6} {:>6} | {:>6.2} {:>6.2} {:>5.2}-{:<5.2}{}{}",
            r.name,
            r.attempt + 1,
            r.ticks,
            r.misses,
            r.miss_rate,
            r.max_consecutive,
            r.max_lag_us,
            r.wake_p99_us,
            r.turnaround_p99_us,
            r.sched_fifo,
            r.flood_sent,
            r.rx_frames,
            r.rx_unknown,
            r.rx_queue_overflow,
            r.sim_frames,
            r.sim_unknown,
            r.sim_rejected,
            r.cpu_s,
            r.wall_s,
            r.load_before,
            r.load_after,
            if r.safe_state { "  safe-state" } else { "" },
            r.contention_note("  CONTENDED: "),
        );
    }
    println!(
        "columns: try = attempt of the pair; maxc = max consecutive misses; wake99/turn99 = wake \
         latency / turnaround p99, us; flood = frames the flooder sent; rx_all / rx_unk / rxov = \
         the bench's rx thread: frames taken off the bus / of those unknown IDs (counted, \
         dropped) / lost on a full rx queue; sim_fr / sim_uk / sim_rj = the sim thread: frames \
         taken from its rx queue / unknown IDs seen / frames refused; cpu_s = process CPU time; \
         load1 = 1-min load average before-after; safe-state = the watchdog's deadline policy \
         put the bench in its safe state; CONTENDED = another process had real-time threads"
    );
}

/// The misses with and without the flood: over the uncontended pairs (both runs without
/// another process's real-time threads), then over every run.
pub(crate) fn print_comparisons(runs: &[Row], pairs: &[Pair]) {
    let clean_pairs: Vec<(&Row, &Row)> = pairs
        .iter()
        .map(|&(i, j)| (&runs[i], &runs[j]))
        .filter(|(x, y)| !x.contended() && !y.contended())
        .map(|(x, y)| if x.flood { (y, x) } else { (x, y) })
        .collect();
    println!(
        "uncontended pairs (both runs without another process's real-time threads): {} of {}",
        clean_pairs.len(),
        pairs.len()
    );
    if !clean_pairs.is_empty() {
        let p: Vec<&Row> = clean_pairs.iter().map(|(p, _)| *p).collect();
        let f: Vec<&Row> = clean_pairs.iter().map(|(_, f)| *f).collect();
        compare("uncontended pairs", &p, &f);
    }
    let p: Vec<&Row> = runs.iter().filter(|r| !r.flood).collect();
    let f: Vec<&Row> = runs.iter().filter(|r| r.flood).collect();
    compare("every run (contended too)", &p, &f);
}

/// The bus, summed over the flood runs and over the plain ones: what the flooder sent, what
/// the rx thread dropped or lost, what the sim thread took and refused.
pub(crate) fn print_bus_totals(runs: &[Row]) {
    let sum = |f: fn(&Row) -> u64, flood: bool| -> u64 {
        runs.iter().filter(|r| r.flood == flood).map(f).sum()
    };
    println!(
        "bus, flood runs: {} flood frames sent, {} counted and dropped as unknown IDs by the rx \
         thread, {} lost on a full rx queue; the sim thread took {} frames off its queue (plain \
         runs: {}), saw {} unknown IDs and refused {} frames",
        sum(|r| r.flood_sent, true),
        sum(|r| r.rx_unknown, true),
        sum(|r| r.rx_queue_overflow, true),
        sum(|r| r.sim_frames, true),
        sum(|r| r.sim_frames, false),
        sum(|r| r.sim_unknown, true),
        sum(|r| r.sim_rejected, true),
    );
    println!(
        "known frames at the rx thread (rx_all - rx_unk) vs frames the sim thread took: flood runs \
         {} vs {}, plain runs {} vs {}",
        sum(|r| r.rx_frames - r.rx_unknown, true),
        sum(|r| r.sim_frames, true),
        sum(|r| r.rx_frames - r.rx_unknown, false),
        sum(|r| r.sim_frames, false),
    );
}

/// Process CPU per wall second with and without the flood, and the load average over the
/// runs.
pub(crate) fn print_cpu_and_load(runs: &[Row]) {
    let cpu = |flood: bool| -> f64 {
        let v: Vec<f64> = runs
            .iter()
            .filter(|r| r.flood == flood)
            .map(|r| r.cpu_s / r.wall_s.max(1e-9))
            .collect();
        median(&v)
    };
    let loads: Vec<f64> = runs
        .iter()
        .flat_map(|r| [r.load_before, r.load_after])
        .collect();
    let (llo, lhi) = range(&loads);
    println!(
        "process CPU per wall second, median: plain {:.2}, flood {:.2}; 1-min load average over \
         the runs {llo:.2}..{lhi:.2} (median {:.2}) on {} CPUs",
        cpu(false),
        cpu(true),
        median(&loads),
        std::thread::available_parallelism().map_or(0, |n| n.get())
    );
}

/// Medians and ranges of the misses with and without the flood; for paired rows (same
/// length, pairwise neighbours in time) also the paired differences and their test.
fn compare(what: &str, plain: &[&Row], flooded: &[&Row]) {
    let m = |v: &[&Row]| -> Vec<f64> { v.iter().map(|r| r.misses as f64).collect() };
    let (pm, fm) = (m(plain), m(flooded));
    let ((plo, phi), (flo, fhi)) = (range(&pm), range(&fm));
    let (mp, mf) = (median(&pm), median(&fm));
    println!(
        "{what}: deadline misses, median plain {mp:.0} (n {}, range {plo:.0}..{phi:.0}), median \
         flood {mf:.0} (n {}, range {flo:.0}..{fhi:.0}), ratio of medians flood/plain {:.2}",
        pm.len(),
        fm.len(),
        mf / mp.max(1.0)
    );
    if what.contains("pairs") && pm.len() == fm.len() {
        let diffs: Vec<f64> = fm.iter().zip(&pm).map(|(f, p)| f - p).collect();
        let above = diffs.iter().filter(|&&d| d > 0.0).count();
        let nonzero = diffs.iter().filter(|&&d| d != 0.0).count();
        println!(
            "{what}: paired differences flood - plain {:?}, median {:+.0}; flood above plain in \
             {above} of {}; exact two-sided p: sign test {:.3}, Wilcoxon signed-rank {:.3}",
            diffs.iter().map(|d| *d as i64).collect::<Vec<_>>(),
            median(&diffs),
            diffs.len(),
            sign_test_p(above, nonzero),
            wilcoxon_p(&diffs)
        );
        let (hl, lo, hi) = hodges_lehmann(&diffs);
        println!(
            "{what}: flood effect on misses per run (Hodges-Lehmann): {hl:+.0}, 95 % CI \
             {lo:+.0} .. {hi:+.0} (of {} ticks a run)",
            plain.first().map_or(0, |r| r.ticks)
        );
        let ratios: Vec<f64> = fm
            .iter()
            .zip(&pm)
            .map(|(f, p)| ((f + 1.0) / (p + 1.0)).ln())
            .collect();
        let (hl, lo, hi) = hodges_lehmann(&ratios);
        println!(
            "{what}: flood/plain miss ratio (Hodges-Lehmann on log ratios): {:.2}, 95 % CI \
             {:.2} .. {:.2}",
            hl.exp(),
            lo.exp(),
            hi.exp()
        );
    }
}
