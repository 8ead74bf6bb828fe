use super::paired_stats::{hodges_lehmann, median, sign_test_p, wilcoxon_p};

#[test]
fn exact_tests_match_hand_counts() {
    // n = 5, all positive: only the all-positive and all-negative patterns are as far out.
    assert!((wilcoxon_p(&[169.0, 87.0, 104.0, 12.0, 1021.0]) - 2.0 / 32.0).abs() < 1e-12);
    // Ranks 1..5, the rank-2 one negative: W+ = 13, |W - 7.5| >= 5.5 for W in
    // {0, 1, 2, 13, 14, 15}: 6 of 32 patterns.
    assert!((wilcoxon_p(&[1.0, -2.0, 3.0, 4.0, 5.0]) - 6.0 / 32.0).abs() < 1e-12);
    assert!((sign_test_p(4, 5) - 12.0 / 32.0).abs() < 1e-12);
    assert!((sign_test_p(5, 5) - 2.0 / 32.0).abs() < 1e-12);
    assert_eq!(sign_test_p(3, 6), 1.0);
    assert_eq!(median(&[3.0, 1.0, 2.0, 10.0]), 2.5);
    // n = 12: the exact two-sided 5 % critical value of W+ is 13, so the interval runs
    // from the 14th to the 65th of the 78 Walsh averages.
    let d: Vec<f64> = (1..=12).map(f64::from).collect();
    let mut walsh: Vec<f64> = Vec::new();
    for i in 0..12 {
        for j in i..12 {
            walsh.push((d[i] + d[j]) / 2.0);
        }
    }
    walsh.sort_by(f64::total_cmp);
    let (centre, lo, hi) = hodges_lehmann(&d);
    assert_eq!((centre, lo, hi), (6.5, walsh[13], walsh[64]));
    // Too few pairs for a 95 % interval: unbounded.
    assert_eq!(
        hodges_lehmann(&[1.0, 2.0, 3.0, 4.0, 5.0]).1,
        f64::NEG_INFINITY
    );
}
