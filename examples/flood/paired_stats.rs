//! Paired statistics of the flood runs: median, exact Wilcoxon signed-rank and sign tests,
//! Hodges-Lehmann estimate.

pub(crate) fn median(v: &[f64]) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => v[n / 2],
        n => (v[n / 2 - 1] + v[n / 2]) / 2.0,
    }
}

/// Exact two-sided Wilcoxon signed-rank test of "the paired differences are centred on 0"
/// (zeros dropped, ties given their mean rank): the share of the 2^n sign patterns whose
/// rank sum of positive differences lies at least as far from its mean as the observed one.
pub(crate) fn wilcoxon_p(diffs: &[f64]) -> f64 {
    let d: Vec<f64> = diffs
        .iter()
        .copied()
        .filter(|d| *d != 0.0)
        .take(20)
        .collect();
    let n = d.len();
    if n == 0 {
        return 1.0;
    }
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&i, &j| d[i].abs().total_cmp(&d[j].abs()));
    let mut rank = vec![0.0; n];
    let mut i = 0;
    while i < n {
        let mut j = i;
        while j + 1 < n && d[order[j + 1]].abs() == d[order[i]].abs() {
            j += 1;
        }
        for k in i..=j {
            rank[order[k]] = (i + j) as f64 / 2.0 + 1.0;
        }
        i = j + 1;
    }
    let mean = rank.iter().sum::<f64>() / 2.0;
    let w = |mask: u32| -> f64 {
        (0..n)
            .filter(|k| mask & (1 << k) != 0)
            .map(|k| rank[k])
            .sum()
    };
    let observed = (0..n)
        .filter(|&k| d[k] > 0.0)
        .fold(0u32, |m, k| m | (1 << k));
    let dev = (w(observed) - mean).abs();
    let total = 1u32 << n;
    let hits = (0..total)
        .filter(|&m| (w(m) - mean).abs() >= dev - 1e-9)
        .count();
    hits as f64 / f64::from(total)
}

/// Hodges-Lehmann estimate of the centre of `d` (the median of the Walsh averages) and its
/// exact 95 % confidence interval from the Wilcoxon signed-rank distribution (no ties).
pub(crate) fn hodges_lehmann(d: &[f64]) -> (f64, f64, f64) {
    let n = d.len();
    let mut walsh = Vec::with_capacity(n * (n + 1) / 2);
    for i in 0..n {
        for j in i..n {
            walsh.push((d[i] + d[j]) / 2.0);
        }
    }
    walsh.sort_by(f64::total_cmp);
    let centre = median(&walsh);
    // Null distribution of W+ over ranks 1..n: counts[w] = subsets of {1..n} summing to w.
    let max_w = n * (n + 1) / 2;
    let mut counts = vec![0f64; max_w + 1];
    counts[0] = 1.0;
    for r in 1..=n {
        for w in (r..=max_w).rev() {
            counts[w] += counts[w - r];
        }
    }
    let total = 2f64.powi(n as i32);
    // Largest c with P(W+ <= c) <= 2.5 %: the interval is walsh[c] ..= walsh[N - 1 - c].
    let mut cum = 0.0;
    let mut c = None;
    for (w, k) in counts.iter().enumerate() {
        cum += k;
        if cum / total <= 0.025 {
            c = Some(w);
        } else {
            break;
        }
    }
    match c {
        Some(c) if c < walsh.len() / 2 => (centre, walsh[c], walsh[walsh.len() - 1 - c]),
        _ => (centre, f64::NEG_INFINITY, f64::INFINITY),
    }
}

/// Exact two-sided sign test: P(at least this lopsided a split of n fair coin flips).
pub(crate) fn sign_test_p(above: usize, n: usize) -> f64 {
    if n == 0 {
        return 1.0;
    }
    let k = above.min(n - above);
    let choose = |n: usize, k: usize| -> f64 {
        (0..k).fold(1.0, |c, i| c * (n - i) as f64 / (i + 1) as f64)
    };
    let tail: f64 = (0..=k).map(|i| choose(n, i)).sum::<f64>() / 2f64.powi(n as i32);
    (2.0 * tail).min(1.0)
}

pub(crate) fn range(v: &[f64]) -> (f64, f64) {
    let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    (lo, hi)
}
