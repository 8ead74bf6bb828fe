use super::*;

fn sample(tick: u64, release: u64, wake: u64, end: u64, period: u64, waited: bool) -> TickSample {
    TickSample {
        tick,
        release_ns: release,
        wake_ns: wake,
        end_ns: end,
        deadline_ns: release + period,
        waited,
    }
}

#[test]
fn summaries_histograms_and_misses_follow_the_samples() {
    let mut r = TimingRecorder::new(10, 2);
    // wake latencies 1..=5 us, exec 10 us; tick 3 overruns (end past deadline 100 us).
    for k in 0..5u64 {
        let rel = k * 100_000;
        let wake = rel + (k + 1) * 1000;
        let end = if k == 3 { rel + 150_000 } else { wake + 10_000 };
        r.record(&sample(k, rel, wake, end, 100_000, true));
    }
    let w = r.wake_latency();
    assert_eq!(w.min, 1.0);
    assert_eq!(w.max, 5.0);
    assert!((w.mean - 3.0).abs() < 1e-9);
    assert!((w.p50 - 3.0).abs() < 0.01, "{w:?}");
    assert_eq!(r.deadline_misses(), 1);
    assert_eq!(r.miss_ticks(), &[3]);
    assert_eq!(r.max_miss_run(), 1);
    assert_eq!(r.long_miss_runs(), 0);
    let c = r.cyclic_histogram();
    assert_eq!(c.counts, vec![0, 1, 1, 1, 1, 1, 0, 0, 0, 0]);
    assert_eq!((c.min_us, c.act_us, c.avg_us, c.max_us), (1, 5, 3, 5));
    assert_eq!(c.overflows, 0);
    let bins_total: u64 = r.wake_latency_bins().iter().map(|b| b.count).sum();
    assert_eq!(bins_total, 5);
    // exec: 10 us four times, 146 us once (tick 3); each lands in the bin holding it.
    let eb = r.exec_bins();
    let holds = |us: f64| {
        eb.iter()
            .find(|b| b.lo_us <= us && us < b.hi_us)
            .map(|b| b.count)
    };
    assert_eq!(holds(10.0), Some(4), "{eb:?}");
    assert_eq!(holds(146.0), Some(1), "{eb:?}");
}

#[test]
fn overflows_beyond_the_last_bucket_keep_their_tick_numbers() {
    let mut r = TimingRecorder::new(3, 10);
    for k in 0..6u64 {
        let rel = k * 100_000;
        r.record(&sample(k, rel, rel + 5_000 + k, rel + 6_000, 100_000, true));
    }
    let c = r.cyclic_histogram();
    assert_eq!(c.overflows, 6);
    assert_eq!(c.overflow_ticks, vec![0, 1, 2]); // capacity = bucket count
}

#[test]
fn runs_of_consecutive_misses_and_catch_up_stretches_are_measured() {
    let mut r = TimingRecorder::new(10, 3);
    let p = 100_000;
    // ticks 0..2 on time; 2..6 miss (4 in a row) and 3..7 start behind; 7.. on time.
    for k in 0..10u64 {
        let rel = k * p;
        let behind = (3..7).contains(&k);
        let wake = if behind { rel + 40_000 } else { rel };
        let end = if (2..6).contains(&k) {
            rel + p + 40_000
        } else {
            wake + 1_000
        };
        r.record(&sample(k, rel, wake, end, p, !behind));
    }
    assert_eq!(r.deadline_misses(), 4);
    assert_eq!(r.max_miss_run(), 4);
    assert_eq!(r.long_miss_runs(), 1);
    let c = r.catch_up();
    assert_eq!(c.episodes, 1);
    assert_eq!(c.behind_ticks, 4);
    assert_eq!(c.longest_ticks, 4);
    assert!((c.longest_us - 400.0).abs() < 1e-9);
    assert!((r.max_lag_ns() as f64 - 40_000.0).abs() < 1e-9);
    assert!(!r.behind());
}

#[test]
fn the_series_stays_bounded_and_keeps_the_worst_tick() {
    let mut r = TimingRecorder::new(10, 3);
    let p = 1000;
    let n = SERIES_POINTS as u64 * 5 + 7;
    for k in 0..n {
        let rel = k * p;
        let lat = if k == 777 { 900 } else { 10 };
        r.record(&sample(k, rel, rel + lat, rel + lat + 5, p, true));
    }
    let s = r.series(1e-6);
    assert!(s.len() <= SERIES_POINTS + 1, "{}", s.len());
    assert_eq!(s.iter().map(|p| p.ticks).sum::<u64>(), n);
    let worst = s
        .iter()
        .max_by(|a, b| a.max_wake_latency_us.total_cmp(&b.max_wake_latency_us))
        .unwrap();
    assert!((worst.max_wake_latency_us - 0.9).abs() < 1e-9);
    assert!(worst.t_s <= 777e-6 && 777e-6 < worst.t_s + worst.ticks as f64 * 1e-6);
}
