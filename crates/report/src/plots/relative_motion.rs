//! Relative motion of gear pairs against the backlash band, one panel per pair stacked
//! over a shared time axis: Figs. 11-12 (six pairs) and Fig. 3 (the single-pair rig).

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::common::{
    check_series, check_windows, draw_err, envelope, finite_range, framed_legend, label_windows,
    light_grid, line_mark, shade_windows, significant, tick_label, time_range, white_canvas,
    PlotError, TimeChart, TimeWindow, FONT,
};

const WIDTH_PX: u32 = 1400;
const PANEL_H_PX: u32 = 220;
const TITLE_H_PX: u32 = 50;
const MIN_H_PX: u32 = 450;
const CURVE: RGBColor = RGBColor(31, 119, 180);
const BAND_EDGE: RGBColor = RGBColor(200, 60, 40);

/// Size (width, height) in pixels of [`relative_motion_png`]'s picture for `n_pairs`.
pub fn relative_motion_size_px(n_pairs: usize) -> (u32, u32) {
    let n = u32::try_from(n_pairs)
        .unwrap_or(u32::MAX / PANEL_H_PX)
        .max(1);
    (WIDTH_PX, (TITLE_H_PX + 40 + n * PANEL_H_PX).max(MIN_H_PX))
}

/// Plot each pair's relative displacement along the pitch line (`pairs`: name and one value
/// per `t_s` sample, in metres, pinion minus wheel) in micrometres against time [s], one
/// panel per pair, with the band ±`half_backlash_m` shaded: inside it the teeth are apart
/// (oil film), outside they are in contact. `windows` (shift phases) are shaded in every
/// panel and labelled in the top one. `half_backlash_m = 0` draws no band.
pub fn relative_motion_png(
    path: &Path,
    title: &str,
    t_s: &[f64],
    pairs: &[(&str, &[f64])],
    half_backlash_m: f64,
    windows: &[TimeWindow],
) -> Result<(), PlotError> {
    let t_range = time_range(t_s)?;
    check_series(t_s.len(), pairs, "gear pair")?;
    check_windows(windows)?;
    check_half_backlash(half_backlash_m)?;
    let b_um = half_backlash_m * 1e6;
    let half_ranges_um = panel_half_ranges_um(pairs, b_um)?;

    let e = draw_err(path);
    let root = white_canvas(path, relative_motion_size_px(pairs.len()))?;
    let body = root.titled(title, (FONT, 26)).map_err(&e)?;
    let panels = body.split_evenly((pairs.len(), 1));
    let stack = Stack {
        t_s,
        t_range,
        b_um,
        windows,
        last: pairs.len() - 1,
    };
    for (k, ((panel, pair), half_um)) in panels.iter().zip(pairs).zip(&half_ranges_um).enumerate() {
        stack.draw_panel(panel, k, *pair, *half_um).map_err(&e)?;
    }
    root.present().map_err(&e)
}

fn check_half_backlash(half_backlash_m: f64) -> Result<(), PlotError> {
    if half_backlash_m.is_finite() && half_backlash_m >= 0.0 {
        Ok(())
    } else {
        Err(PlotError::Invalid(format!(
            "half backlash must be finite and >= 0 m, got {half_backlash_m}"
        )))
    }
}

/// Each panel's half height (µm): symmetric about zero, so that the band sits in the middle
/// of every panel, with room above the pair's largest excursion and around the band.
fn panel_half_ranges_um(pairs: &[(&str, &[f64])], b_um: f64) -> Result<Vec<f64>, PlotError> {
    pairs
        .iter()
        .map(|(name, x_m)| {
            let (lo, hi) =
                finite_range(x_m.iter().copied()).ok_or_else(|| PlotError::NoFiniteData {
                    what: format!("gear pair '{name}'"),
                })?;
            let peak_um = lo.abs().max(hi.abs()) * 1e6;
            let half = (1.15 * peak_um).max(1.6 * b_um).max(1.0);
            if half.is_finite() {
                Ok(half)
            } else {
                Err(PlotError::Invalid(format!(
                    "gear pair '{name}': displacement too large to draw"
                )))
            }
        })
        .collect()
}

/// What the stacked panels share: the time axis, the backlash band and the windows.
struct Stack<'a> {
    t_s: &'a [f64],
    t_range: (f64, f64),
    b_um: f64,
    windows: &'a [TimeWindow<'a>],
    /// Index of the bottom panel, the one with the time axis's name.
    last: usize,
}

impl Stack<'_> {
    /// Panel `k` (0 at the top): one pair's motion over the band; the top panel also
    /// names the windows and carries the legend.
    fn draw_panel<'a, DB: DrawingBackend + 'a>(
        &self,
        area: &'a DrawingArea<DB, Shift>,
        k: usize,
        (name, x_m): (&str, &[f64]),
        half_um: f64,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let mut chart = self.panel_chart(area, k, name, half_um)?;
        shade_windows(&mut chart, self.windows)?;
        if self.b_um > 0.0 {
            self.draw_backlash_band(&mut chart)?;
        }
        self.draw_motion(&mut chart, x_m)?;
        if k == 0 {
            label_windows(&mut chart, self.windows)?;
            framed_legend(&mut chart, SeriesLabelPosition::UpperRight, 14)?;
        }
        Ok(())
    }

    /// The panel's chart and grid, ±`half_um` high; only the bottom one names the time axis
    /// (the others leave it the room of its tick text).
    fn panel_chart<'a, DB: DrawingBackend>(
        &self,
        area: &'a DrawingArea<DB, Shift>,
        k: usize,
        name: &str,
        half_um: f64,
    ) -> Result<TimeChart<'a, DB>, DrawingAreaErrorKind<DB::ErrorType>> {
        let (t_lo, t_hi) = self.t_range;
        let bottom = k == self.last;
        let mut chart = ChartBuilder::on(area)
            .caption(name, (FONT, 18))
            .margin_left(15)
            .margin_right(20)
            .margin_top(2)
            .x_label_area_size(if bottom { 45 } else { 22 })
            .y_label_area_size(85)
            .build_cartesian_2d(t_lo..t_hi, -half_um..half_um)?;
        let mut mesh = chart.configure_mesh();
        mesh.y_desc("x [µm]")
            .x_label_formatter(&|v| tick_label(*v))
            .y_label_formatter(&|v| tick_label(*v));
        light_grid(&mut mesh, 14, 16).y_labels(5);
        if bottom {
            mesh.x_desc("time [s]");
        }
        mesh.draw()?;
        Ok(chart)
    }

    /// The band |x| < b (teeth apart), grey, with its edges dashed.
    fn draw_backlash_band<DB: DrawingBackend>(
        &self,
        chart: &mut TimeChart<'_, DB>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let ((t_lo, t_hi), b_um) = (self.t_range, self.b_um);
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(t_lo, -b_um), (t_hi, b_um)],
                RGBColor(120, 120, 120).mix(0.15).filled(),
            )))?
            .label(format!(
                "backlash |x| < b = {} µm (teeth apart)",
                significant(b_um, 3)
            ))
            .legend(|(x, y)| {
                Rectangle::new(
                    [(x, y - 6), (x + 24, y + 6)],
                    RGBColor(120, 120, 120).mix(0.3).filled(),
                )
            });
        for edge in [-b_um, b_um] {
            chart.draw_series(DashedLineSeries::new(
                [(t_lo, edge), (t_hi, edge)],
                8,
                5,
                BAND_EDGE.stroke_width(1),
            ))?;
        }
        Ok(())
    }

    /// The pair's relative displacement `x_m`, drawn in µm, reduced to the panel's pixels.
    fn draw_motion<DB: DrawingBackend>(
        &self,
        chart: &mut TimeChart<'_, DB>,
        x_m: &[f64],
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let (t_lo, t_hi) = self.t_range;
        let (plot_w_px, _) = chart.plotting_area().dim_in_pixel();
        let x_um: Vec<f64> = x_m.iter().map(|x| x * 1e6).collect();
        let lines = envelope(self.t_s, &x_um, t_lo, t_hi, plot_w_px as usize);
        chart
            .draw_series(
                lines
                    .into_iter()
                    .map(|line| PathElement::new(line, CURVE.stroke_width(1))),
            )?
            .label("x = r_p·θ_p − r_w·θ_w")
            .legend(line_mark(CURVE, 2));
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plots::test_png::{count_near, decode, out_dir};

    const B_M: f64 = 40e-6;

    fn rattle(n: usize, amp_m: f64, f_hz: f64) -> (Vec<f64>, Vec<f64>) {
        let t: Vec<f64> = (0..n).map(|i| i as f64 * 1e-4).collect();
        let x = t
            .iter()
            .map(|t| {
                amp_m
                    * (2.0 * std::f64::consts::PI * f_hz * t).sin().signum()
                    * (t * 7.0).sin().abs()
            })
            .collect();
        (t, x)
    }

    #[test]
    fn six_pairs_stack_into_six_panels_of_the_documented_size() {
        let dir = out_dir();
        let path = dir.path().join("relative_motion.png");
        let (t, x) = rattle(100_000, 41e-6, 160.0);
        let loaded: Vec<f64> = t.iter().map(|_| 42e-6).collect();
        let names = ["1st", "2nd", "3rd", "4th", "5th", "6th"];
        let pairs: Vec<(&str, &[f64])> = names
            .iter()
            .enumerate()
            .map(|(i, n)| (*n, if i == 0 { &loaded[..] } else { &x[..] }))
            .collect();
        relative_motion_png(
            &path,
            "Mesh relative motion, case (a)",
            &t,
            &pairs,
            B_M,
            &[(2.0, 2.6, "1-2 shift")],
        )
        .expect("plot");
        let img = decode(&path);
        assert_eq!((img.width, img.height), relative_motion_size_px(6));
        assert!(
            count_near(&img, [31, 119, 180], 10) > 2000,
            "curves missing"
        );
    }

    #[test]
    fn single_rig_pair_has_one_panel_and_the_band_edges() {
        let dir = out_dir();
        let path = dir.path().join("rig.png");
        let (t, x) = rattle(5_000, 30e-6, 40.0);
        relative_motion_png(&path, "Single-pair rig", &t, &[("1st gear", &x)], B_M, &[])
            .expect("plot");
        let img = decode(&path);
        assert_eq!((img.width, img.height), relative_motion_size_px(1));
        assert!(
            count_near(&img, [200, 60, 40], 10) > 500,
            "band edges missing"
        );
        // No band requested, no band edges drawn.
        let no_band = dir.path().join("rig_no_band.png");
        relative_motion_png(&no_band, "no band", &t, &[("1st gear", &x)], 0.0, &[]).expect("plot");
        assert!(count_near(&decode(&no_band), [200, 60, 40], 10) < 50);
    }

    #[test]
    fn bad_input_is_a_clean_error() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("bad.png");
        let t = [0.0, 1.0];
        assert!(matches!(
            relative_motion_png(&path, "", &t, &[], B_M, &[]),
            Err(PlotError::Empty { .. })
        ));
        assert!(matches!(
            relative_motion_png(&path, "", &t, &[("a", &[0.0])], B_M, &[]),
            Err(PlotError::LengthMismatch {
                expected: 2,
                got: 1,
                ..
            })
        ));
        assert!(matches!(
            relative_motion_png(&path, "", &t, &[("a", &[0.0, 0.0])], -1.0, &[]),
            Err(PlotError::Invalid(_))
        ));
        assert!(matches!(
            relative_motion_png(
                &path,
                "",
                &t,
                &[("a", &[f64::NAN, f64::INFINITY])],
                B_M,
                &[]
            ),
            Err(PlotError::NoFiniteData { .. })
        ));
        assert!(!path.exists());
        // All-zero motion is legal: a flat line in the middle of the band.
        relative_motion_png(&path, "", &t, &[("a", &[0.0, 0.0])], B_M, &[]).expect("plot");
    }
}
