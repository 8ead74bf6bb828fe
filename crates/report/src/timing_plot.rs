//! `timing.png`: what a bench engineer looks at to trust a run's timing. Three panels
//! from a [`dct_rt::TimingReport`]: the wake-latency histogram and the execution-time
//! histogram (log-spaced bins, log count), and the worst latency per block of ticks over
//! the run (log scale); the deadline (wall period) is drawn in red on all three.

use std::path::Path;

use dct_rt::{HistBin, TimingReport};
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::plots::common::{draw_err, framed_legend, white_canvas, FONT};
use crate::plots::PlotError;

/// Size of `timing.png`, pixels.
pub const TIMING_SIZE_PX: (u32, u32) = (1400, 1000);

/// Lowest latency drawn, us: log axes cannot show 0; smaller values sit on this floor.
const FLOOR_US: f64 = 0.05;
const DEADLINE: RGBColor = RGBColor(214, 39, 40);
const WAKE: RGBColor = RGBColor(31, 119, 180);
const EXEC: RGBColor = RGBColor(44, 160, 44);
const TURNAROUND: RGBColor = RGBColor(255, 127, 14);

/// Write `timing.png` for `report` to `path`. A report without ticks is an error and
/// writes no file.
pub fn timing_png(path: &Path, report: &TimingReport) -> Result<(), PlotError> {
    if report.ticks == 0 || report.wake_latency_histogram.is_empty() {
        return Err(PlotError::Empty {
            what: "timing report (no ticks)".into(),
        });
    }
    let deadline_us = report.wall_period_us;
    if !(deadline_us.is_finite() && deadline_us > 0.0) {
        return Err(PlotError::Invalid(format!(
            "wall period {deadline_us} us is not a positive number"
        )));
    }
    let e = draw_err(path);
    let root = white_canvas(path, TIMING_SIZE_PX)?;
    let title = format!(
        "{} Hz (x{} time scale), {} ticks, {} deadline misses ({:.2e}), max {} in a row, max lag {:.0} us  |  {} {}, FIFO {}, mlockall {}, cpu {}",
        report.rate_hz,
        report.time_scale,
        report.ticks,
        report.deadline_misses,
        report.miss_rate,
        report.max_consecutive_misses,
        report.max_lag_us,
        report.machine.kernel,
        report.machine.preemption,
        yes_no(report.grants.sched_fifo.granted),
        yes_no(report.grants.mlockall.granted),
        report
            .grants
            .cpu
            .map_or("unpinned".to_string(), |c| c.to_string()),
    );
    let root = root.titled(&title, (FONT, 17)).map_err(&e)?;
    let (top, bottom) = root.split_vertically(TIMING_SIZE_PX.1 / 2 - 20);
    let (left, right) = top.split_horizontally(TIMING_SIZE_PX.0 / 2);

    let w = &report.wake_latency_us;
    histogram_panel(
        &left,
        &format!(
            "wake latency: p50 {:.2}  p99 {:.2}  p99.9 {:.2}  max {:.1} us",
            w.p50, w.p99, w.p999, w.max
        ),
        &report.wake_latency_histogram,
        deadline_us,
        WAKE,
    )
    .map_err(&e)?;
    let x = &report.exec_us;
    histogram_panel(
        &right,
        &format!(
            "execution time: p50 {:.2}  p99 {:.2}  p99.9 {:.2}  max {:.1} us",
            x.p50, x.p99, x.p999, x.max
        ),
        &report.exec_histogram,
        deadline_us,
        EXEC,
    )
    .map_err(&e)?;
    over_run_panel(&bottom, report, deadline_us).map_err(&e)?;
    root.present().map_err(&e)
}

fn yes_no(b: bool) -> &'static str {
    if b {
        "yes"
    } else {
        "no"
    }
}

/// The x range of a latency axis: from the floor to past both the data and the deadline.
fn latency_axis(max_us: f64, deadline_us: f64) -> (f64, f64) {
    let hi = max_us.max(deadline_us).max(1.0) * 2.0;
    (FLOOR_US, hi)
}

type DrawResult =
    Result<(), DrawingAreaErrorKind<<BitMapBackend<'static> as DrawingBackend>::ErrorType>>;

fn histogram_panel(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    caption: &str,
    bins: &[HistBin],
    deadline_us: f64,
    colour: RGBColor,
) -> DrawResult {
    let max_us = bins.iter().map(|b| b.hi_us).fold(0.0, f64::max);
    let max_count = bins.iter().map(|b| b.count).max().unwrap_or(1).max(1);
    let (x_lo, x_hi) = latency_axis(max_us, deadline_us);
    let y_hi = max_count as f64 * 3.0;
    let mut chart = ChartBuilder::on(area)
        .caption(caption, (FONT, 16))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d((x_lo..x_hi).log_scale(), (0.5..y_hi).log_scale())?;
    chart
        .configure_mesh()
        .x_desc("us")
        .y_desc("ticks")
        .label_style((FONT, 13))
        .x_label_formatter(&|v| format_us(*v))
        .y_label_formatter(&|v| format!("{v:.0}"))
        .draw()?;
    chart.draw_series(bins.iter().filter(|b| b.count > 0).map(|b| {
        let lo = b.lo_us.max(x_lo);
        let hi = b.hi_us.max(lo * 1.0001);
        Rectangle::new([(lo, 0.5), (hi, b.count as f64)], colour.mix(0.8).filled())
    }))?;
    deadline_vline(&mut chart, deadline_us, 0.5, y_hi)?;
    Ok(())
}

fn deadline_vline<'a, DB: DrawingBackend + 'a, X, Y>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
    deadline_us: f64,
    y_lo: f64,
    y_hi: f64,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>>
where
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    chart
        .draw_series(std::iter::once(PathElement::new(
            vec![(deadline_us, y_lo), (deadline_us, y_hi)],
            DEADLINE.stroke_width(2),
        )))?
        .label(format!("deadline {deadline_us:.0} us"))
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], DEADLINE.stroke_width(2)));
    framed_legend(chart, SeriesLabelPosition::UpperRight, 13)
}

fn over_run_panel(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    report: &TimingReport,
    deadline_us: f64,
) -> DrawResult {
    let pts = &report.latency_over_run;
    let t_hi = pts
        .last()
        .map(|p| p.t_s + p.ticks as f64 * report.period_us * 1e-6)
        .unwrap_or(1.0)
        .max(1e-6);
    let max_us = pts
        .iter()
        .map(|p| p.max_turnaround_us.max(p.max_wake_latency_us))
        .fold(0.0, f64::max);
    let (y_lo, y_hi) = latency_axis(max_us, deadline_us);
    let block = pts.iter().map(|p| p.ticks).max().unwrap_or(1);
    let mut chart = ChartBuilder::on(area)
        .caption(
            format!("worst per block of {block} ticks over the run (simulated time)"),
            (FONT, 16),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..t_hi, (y_lo..y_hi).log_scale())?;
    chart
        .configure_mesh()
        .x_desc("simulated time [s]")
        .y_desc("us")
        .label_style((FONT, 13))
        .y_label_formatter(&|v| format_us(*v))
        .draw()?;
    let floor = |v: f64| v.max(y_lo);
    // Wake latency below, turnaround (always >= it) on top.
    chart
        .draw_series(LineSeries::new(
            pts.iter().map(|p| (p.t_s, floor(p.max_wake_latency_us))),
            WAKE.stroke_width(1),
        ))?
        .label("wake latency")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], WAKE.stroke_width(2)));
    chart
        .draw_series(LineSeries::new(
            pts.iter().map(|p| (p.t_s, floor(p.max_turnaround_us))),
            TURNAROUND.stroke_width(1),
        ))?
        .label("turnaround (release to end)")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], TURNAROUND.stroke_width(2)));
    // Blocks with a miss get a red dot on the deadline line.
    chart.draw_series(
        pts.iter()
            .filter(|p| p.misses > 0)
            .map(|p| Circle::new((p.t_s, deadline_us), 3, DEADLINE.filled())),
    )?;
    chart
        .draw_series(std::iter::once(PathElement::new(
            vec![(0.0, deadline_us), (t_hi, deadline_us)],
            DEADLINE.stroke_width(2),
        )))?
        .label(format!(
            "deadline {deadline_us:.0} us (dots: blocks with a miss)"
        ))
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], DEADLINE.stroke_width(2)));
    framed_legend(&mut chart, SeriesLabelPosition::UpperLeft, 13)
}

fn format_us(v: f64) -> String {
    if v >= 1000.0 {
        format!("{:.0} ms", v / 1000.0)
    } else if v >= 1.0 {
        format!("{v:.0}")
    } else {
        format!("{v:.2}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dct_rt::{ManualClock, RtConfig, RtShared, TickContext, TickLoop, TickOutcome, TickTask};

    /// A run on the hand-driven clock: 5 us ticks, an overrun every 2000 ticks.
    fn synthetic_report() -> TimingReport {
        struct Task(ManualClock);
        impl TickTask for Task {
            fn tick(&mut self, ctx: &TickContext) -> TickOutcome {
                let cost = match ctx.tick % 2000 {
                    1999 => 260_000,
                    k => 4_000 + (k % 7) * 300,
                };
                self.0.advance_ns(cost);
                TickOutcome::Continue
            }
            fn enter_safe_state(&mut self) {}
        }
        let clock = ManualClock::new(0);
        let cfg = RtConfig {
            max_ticks: Some(20_000),
            ..RtConfig::default()
        };
        let mut lp = TickLoop::new(&cfg, clock.clone(), RtShared::new()).unwrap();
        lp.run(&mut Task(clock));
        let summary = lp.finish();
        TimingReport::build(
            &cfg,
            &summary,
            dct_rt::report::ReportContext {
                policy_actions: Default::default(),
                grants: dct_rt::RtGrants::none(),
                machine: dct_rt::MachineInfo::detect(),
                queue_overflows: 0,
                sim_thread_tid: 1,
                stalls: Default::default(),
                thread_cpu: Default::default(),
            },
        )
    }

    /// Where to write: `DCT_REPORT_KEEP_PNG` (to look at it) or a temporary folder.
    fn out_dir() -> (Option<tempfile::TempDir>, std::path::PathBuf) {
        match std::env::var_os("DCT_REPORT_KEEP_PNG") {
            Some(p) => {
                let p = std::path::PathBuf::from(p);
                std::fs::create_dir_all(&p).unwrap();
                (None, p)
            }
            None => {
                let t = tempfile::tempdir().unwrap();
                let p = t.path().to_path_buf();
                (Some(t), p)
            }
        }
    }

    fn decode(path: &Path) -> (u32, u32, Vec<[u8; 3]>) {
        let file = std::fs::File::open(path).unwrap();
        let mut d = png::Decoder::new(std::io::BufReader::new(file));
        d.set_transformations(png::Transformations::normalize_to_color8());
        let mut r = d.read_info().unwrap();
        let mut buf = vec![0; r.output_buffer_size()];
        let info = r.next_frame(&mut buf).unwrap();
        let ch = info.color_type.samples();
        let px = buf[..info.buffer_size()]
            .chunks(ch)
            .map(|p| [p[0], p[1], p[2]])
            .collect();
        (info.width, info.height, px)
    }

    fn count_near(px: &[[u8; 3]], c: RGBColor) -> usize {
        px.iter()
            .filter(|p| {
                p[0].abs_diff(c.0) <= 8 && p[1].abs_diff(c.1) <= 8 && p[2].abs_diff(c.2) <= 8
            })
            .count()
    }

    #[test]
    fn draws_both_histograms_the_series_and_the_deadline() {
        let report = synthetic_report();
        assert!(report.deadline_misses > 0);
        let (_keep, dir) = out_dir();
        // Optionally draw a real run too: DCT_TIMING_JSON=path/to/timing.json.
        if let Some(p) = std::env::var_os("DCT_TIMING_JSON") {
            let real = TimingReport::read_json(Path::new(&p)).unwrap();
            timing_png(&dir.join("timing_real.png"), &real).unwrap();
        }
        let path = dir.join("timing.png");
        timing_png(&path, &report).unwrap();
        let (w, h, px) = decode(&path);
        assert_eq!((w, h), TIMING_SIZE_PX);
        // Every colour that carries data is present in quantity. Histogram bars are
        // blended with white at 0.8.
        let blend = |c: RGBColor| {
            let f = |v: u8| (0.8 * f64::from(v) + 0.2 * 255.0) as u8;
            RGBColor(f(c.0), f(c.1), f(c.2))
        };
        assert!(count_near(&px, DEADLINE) > 500, "deadline not drawn");
        assert!(count_near(&px, blend(WAKE)) > 500, "wake histogram missing");
        assert!(count_near(&px, blend(EXEC)) > 500, "exec histogram missing");
        assert!(count_near(&px, WAKE) > 200, "wake-latency series missing");
        assert!(
            count_near(&px, TURNAROUND) > 200,
            "turnaround series missing"
        );
    }

    #[test]
    fn an_empty_report_is_an_error_and_writes_nothing() {
        let mut report = synthetic_report();
        report.ticks = 0;
        let (_keep, dir) = out_dir();
        let path = dir.join("empty_timing.png");
        assert!(matches!(
            timing_png(&path, &report),
            Err(PlotError::Empty { .. })
        ));
        assert!(!path.exists());
        let mut report = synthetic_report();
        report.wall_period_us = f64::NAN;
        assert!(matches!(
            timing_png(&path, &report),
            Err(PlotError::Invalid(_))
        ));
    }
}
