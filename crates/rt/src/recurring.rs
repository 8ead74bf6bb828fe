//! Stalls that come back on a grid: runs of missed ticks of about the same length whose starts
//! fall at one phase of a fixed wall period, that phase slipping slowly against the loop's
//! clock. Anything of the guest's on the tick grid would keep its phase exactly; a slow slip
//! says the timer runs on another clock, the host's (a CPU cap on the VM stops the vCPU once per
//! period when the VM has used its share: docs/timing.md, "The 2.7 ms stalls"). A pure
//! function over the report's `miss_ticks`.

use serde::{Deserialize, Serialize};

/// The grid the search tries, wall ms: the default period of Linux's CFS bandwidth control.
pub const GRID_MS: f64 = 100.0;
/// A stall shorter than this is not looked at, wall us.
const MIN_STALL_US: f64 = 1_000.0;
/// How far a start may sit off the fitted phase, wall us.
const PHASE_TOLERANCE_US: f64 = 300.0;
/// The largest slip of the phase searched, parts per million of the run's time.
const MAX_DRIFT_PPM: f64 = 100.0;
/// At least this many stalls on the grid, and at least this share of the run's stalls: with
/// stalls at random phases a 0.6 ms window of 100 ms catches one in 170.
const MIN_ON_GRID: usize = 4;
const MIN_SHARE_ON_GRID: f64 = 0.25;

/// A run of consecutive missed ticks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Stall {
    start_tick: u64,
    ticks: u64,
}

/// The pattern found in a run (timing.json `recurring_stalls`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecurringStalls {
    /// The grid, wall ms.
    pub period_ms: f64,
    /// Stalls on it, and stalls of at least 1 ms in `miss_ticks` (the first 1000 misses).
    pub on_grid: usize,
    pub stalls: usize,
    /// Median length of the stalls on the grid, wall ms.
    pub length_ms: f64,
    /// Where in the period the first one started, wall ms.
    pub phase_ms: f64,
    /// How fast the phase slips against the loop's clock, ppm (0: on the guest's own clock).
    pub drift_ppm: f64,
    /// The ticks where the stalls on the grid started.
    pub start_ticks: Vec<u64>,
    /// The reading in words.
    pub detail: String,
}

/// Groups sorted, distinct missed ticks into runs.
fn stalls(miss_ticks: &[u64]) -> Vec<Stall> {
    let mut out: Vec<Stall> = Vec::new();
    for &t in miss_ticks {
        match out.last_mut() {
            Some(s) if t == s.start_tick + s.ticks => s.ticks += 1,
            _ => out.push(Stall {
                start_tick: t,
                ticks: 1,
            }),
        }
    }
    out
}

/// `x` wrapped into (-p/2, p/2].
fn centred(x: f64, p: f64) -> f64 {
    let r = x.rem_euclid(p);
    if r > p / 2.0 {
        r - p
    } else {
        r
    }
}

/// The stalls (indices into `long`) within `tol` ticks of the phase line through stalls `i` and
/// `j`; None when that line slips faster than [`MAX_DRIFT_PPM`].
fn on_line(long: &[Stall], i: usize, j: usize, period: f64, tol: f64) -> Option<Vec<usize>> {
    let (a, b) = (long[i].start_tick as f64, long[j].start_tick as f64);
    let slope = centred(b - a, period) / (b - a);
    if slope.abs() > MAX_DRIFT_PPM * 1e-6 {
        return None;
    }
    let members = (0..long.len())
        .filter(|&k| {
            let t = long[k].start_tick as f64;
            centred(t - a - slope * (t - a), period).abs() <= tol
        })
        .collect();
    Some(members)
}

/// The phase's slip over all of `kept` (ticks per tick, a line through the first), not just the
/// two stalls that found it. `kept` holds distinct starts (0 for fewer than two).
fn least_squares_slope(kept: &[Stall], period: f64) -> f64 {
    let t0 = kept[0].start_tick as f64;
    let (mut sxy, mut sxx) = (0.0, 0.0);
    for s in kept {
        let x = s.start_tick as f64 - t0;
        // The phase offset from the first (a slip of at most 100 ppm never nears half a period).
        let y = centred(x, period);
        sxy += x * y;
        sxx += x * x;
    }
    if sxx > 0.0 {
        sxy / sxx
    } else {
        0.0
    }
}

/// Looks for stalls on a [`GRID_MS`] grid in `miss_ticks` (sorted, as the report keeps them) of
/// a loop with wall period `wall_period_us`. None when there is no such pattern, or the grid is
/// too coarse in ticks to tell (under 100 ticks a period, a slowed-down run).
pub fn find(miss_ticks: &[u64], wall_period_us: f64) -> Option<RecurringStalls> {
    if !wall_period_us.is_finite() || wall_period_us <= 0.0 {
        return None;
    }
    let period = GRID_MS * 1e3 / wall_period_us;
    if period < 100.0 {
        return None;
    }
    let min_ticks = (MIN_STALL_US / wall_period_us).ceil() as u64;
    let long: Vec<Stall> = stalls(miss_ticks)
        .into_iter()
        .filter(|s| s.ticks >= min_ticks)
        .collect();
    let tol = PHASE_TOLERANCE_US / wall_period_us;
    let mut best: Option<Vec<usize>> = None;
    for i in 0..long.len() {
        for j in i + 1..long.len() {
            if let Some(m) = on_line(&long, i, j, period, tol) {
                if best.as_ref().is_none_or(|b| m.len() > b.len()) {
                    best = Some(m);
                }
            }
        }
    }
    let members = best?;
    // Stalls of one cause last about as long: keep those near the members' median length.
    let mut lengths: Vec<u64> = members.iter().map(|&k| long[k].ticks).collect();
    lengths.sort_unstable();
    let median = lengths[lengths.len() / 2] as f64;
    let kept: Vec<Stall> = members
        .iter()
        .map(|&k| long[k])
        .filter(|s| (s.ticks as f64 - median).abs() <= 0.25 * median)
        .collect();
    let share = kept.len() as f64 / long.len() as f64;
    if kept.len() < MIN_ON_GRID || share < MIN_SHARE_ON_GRID {
        return None;
    }
    let first = kept[0].start_tick as f64;
    let ms = |ticks: f64| ticks * wall_period_us / 1e3;
    let (length_ms, drift_ppm) = (ms(median), least_squares_slope(&kept, period) * 1e6);
    Some(RecurringStalls {
        period_ms: GRID_MS,
        on_grid: kept.len(),
        stalls: long.len(),
        length_ms,
        phase_ms: ms(first.rem_euclid(period)),
        drift_ppm,
        start_ticks: kept.iter().map(|s| s.start_tick).collect(),
        detail: format!(
            "{} of the run's {} stalls of 1 ms or more lasted about {length_ms:.1} ms and began at one \
             phase of a {GRID_MS:.0} ms grid, slipping {drift_ppm:+.0} ppm against the loop's clock: \
             a periodic stop from outside the guest's timers (on a VM, a host that caps the VM's \
             CPU time stops it once per period when its share is used up; docs/timing.md)",
            kept.len(),
            long.len()
        ),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Ticks of `n` stalls of `len` ticks starting at `starts`.
    fn misses(starts: &[u64], len: u64) -> Vec<u64> {
        starts.iter().flat_map(|&s| s..s + len).collect()
    }

    /// The long stalls of a real run (2026-12-25, out of the box, 20 s at 10 kHz on the EPYC VM):
    /// eight runs of 28-30 missed ticks near tick 284 of every 1 000, slipping one tick in
    /// ~46 000, among a few other stalls.
    fn recorded() -> Vec<u64> {
        let mut m = misses(&[9285], 11);
        m.extend(misses(&[12073], 10));
        m.extend(misses(&[45284, 46284, 93283, 95283, 139282], 28));
        m.extend(misses(&[84623], 11));
        m.extend(misses(&[138073], 11));
        m.extend(misses(&[184281, 185281], 28));
        m.extend(misses(&[187281], 30));
        m.sort_unstable();
        m
    }

    #[test]
    fn the_recorded_runs_of_28_missed_ticks_are_found_on_a_100_ms_grid() {
        let r = find(&recorded(), 100.0).expect("a pattern");
        assert_eq!(r.on_grid, 8, "{r:?}");
        assert_eq!(r.stalls, 12);
        assert_eq!(r.start_ticks[0], 45284);
        assert!((r.length_ms - 2.8).abs() < 0.05, "{r:?}");
        assert!((r.phase_ms - 28.4).abs() < 0.05, "{r:?}");
        // One tick of 1 000 lost in ~46 000 ticks: about -22 ppm.
        assert!((-30.0..-15.0).contains(&r.drift_ppm), "{r:?}");
        assert!(r.detail.contains("8 of the run's 12"), "{}", r.detail);
    }

    #[test]
    fn stalls_at_scattered_phases_are_no_pattern() {
        // 40 stalls at pseudo-random ticks (a fixed LCG): by chance a few share a phase.
        let mut x: u64 = 12345;
        let mut starts: Vec<u64> = (0..40)
            .map(|_| {
                x = x
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (x >> 33) % 200_000
            })
            .collect();
        starts.sort_unstable();
        starts.dedup_by(|a, b| *a < *b + 40);
        assert_eq!(find(&misses(&starts, 28), 100.0), None);
    }

    #[test]
    fn too_few_or_too_short_or_too_coarse_is_no_pattern() {
        // Three on the grid are not enough.
        assert_eq!(find(&misses(&[1284, 5284, 9284], 28), 100.0), None);
        // Short stalls (under 1 ms) are not looked at.
        assert_eq!(
            find(&misses(&[1284, 5284, 9284, 12284, 20284], 5), 100.0),
            None
        );
        // At time scale 50 a 100 ms grid is 20 ticks: nothing can be told apart.
        assert_eq!(find(&misses(&[28, 128, 228, 328, 428], 2), 5_000.0), None);
        assert_eq!(find(&[], 100.0), None);
        assert_eq!(find(&[1, 2, 3], 0.0), None);
    }

    #[test]
    fn a_grid_on_the_guest_s_own_clock_has_no_slip_and_stalls_of_other_lengths_are_left_out() {
        let mut m = misses(&[3_500, 17_500, 40_500, 90_500, 150_500], 27);
        // Same phase, much longer: another cause.
        m.extend(misses(&[60_500], 90));
        m.sort_unstable();
        let r = find(&m, 100.0).expect("a pattern");
        assert_eq!(r.on_grid, 5, "{r:?}");
        assert_eq!(r.stalls, 6);
        assert!(r.drift_ppm.abs() < 1e-9, "{r:?}");
        assert!(!r.start_ticks.contains(&60_500));
    }
}
