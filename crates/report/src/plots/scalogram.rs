//! Time-frequency colour map of a [`Scalogram`] with the mesh-frequency lines over it:
//! the paper's Figs. 13-15 (there, yellow lines = shaft speed x teeth).

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::common::{
    captioned_chart, draw_err, line_mark, significant, tick_label, white_canvas, widen, PlotError,
    TimeChart, FONT,
};
use crate::wavelet::Scalogram;

/// Size of [`scalogram_png`]'s picture, (width, height) in pixels.
pub const SCALOGRAM_SIZE_PX: (u32, u32) = (1400, 700);
/// Colour scale span: the darkest colour is this many dB below the largest magnitude.
pub const SCALOGRAM_DYNAMIC_RANGE_DB: f64 = 40.0;

const COLOUR_BAR_W_PX: u32 = 150;
/// Overlay line colours: white first (stands out on every viridis colour), then pink, cyan.
const OVERLAY_COLOURS: [RGBColor; 3] = [
    RGBColor(255, 255, 255),
    RGBColor(255, 105, 180),
    RGBColor(0, 230, 255),
];
/// Viridis stops (matplotlib's default map): perceptually uniform, readable in grey.
const VIRIDIS: [(u8, u8, u8); 8] = [
    (68, 1, 84),
    (70, 50, 127),
    (54, 92, 141),
    (39, 127, 143),
    (31, 162, 136),
    (74, 194, 110),
    (160, 219, 57),
    (254, 232, 37),
];

/// A named line over the map: `(t_s, f_hz)` points, e.g. the mesh frequency (pinion shaft
/// speed x teeth) over time. Non-finite points and points outside the frequency axis break
/// the line.
#[derive(Debug, Clone, Copy)]
pub struct Overlay<'a> {
    /// Legend text, e.g. `"mesh frequency (shaft speed × 19 teeth)"`.
    pub label: &'a str,
    /// Points (time [s], frequency [Hz]).
    pub points: &'a [(f64, f64)],
}

/// Draw `scalogram` as time [s] x frequency [Hz, log axis] coloured by magnitude in dB
/// relative to its largest value (a [`SCALOGRAM_DYNAMIC_RANGE_DB`] dB span, so rattle a
/// hundred times weaker than the peak still shows), with a colour bar stating what 0 dB is
/// in `magnitude_unit` (the signal's unit, e.g. `"µm"`), and `overlays` on top.
pub fn scalogram_png(
    path: &Path,
    title: &str,
    scalogram: &Scalogram,
    magnitude_unit: &str,
    overlays: &[Overlay],
) -> Result<(), PlotError> {
    let (t_range, f_range) = axis_ranges(scalogram)?;
    let ((t_lo, t_hi), (f_lo, f_hi)) = (t_range, f_range);
    let peak = scalogram.max_magnitude();

    let e = draw_err(path);
    let root = white_canvas(path, SCALOGRAM_SIZE_PX)?;
    let (main, bar) = root.split_horizontally(SCALOGRAM_SIZE_PX.0 - COLOUR_BAR_W_PX);
    // Linear in log10(f): the axis ticks are drawn by hand at 1-2-5 values, which
    // plotters' own log axis leaves out below the first decade mark.
    let axes = (t_lo..t_hi, f_lo.log10()..f_hi.log10());
    let mut chart = captioned_chart(&main, title, 26, (50, 85), axes).map_err(&e)?;
    // The raster first: the axes and lines go over it.
    draw_raster(&chart, scalogram, t_range, f_range).map_err(&e)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .disable_y_mesh()
        .x_desc("time [s]")
        .y_desc("frequency [Hz]")
        .x_label_formatter(&|v| tick_label(*v))
        .y_labels(0)
        .label_style((FONT, 16))
        .axis_desc_style((FONT, 18))
        .draw()
        .map_err(&e)?;
    draw_log_frequency_ticks(&root, &chart, f_range).map_err(&e)?;
    draw_overlays(&mut chart, overlays, t_range, f_range).map_err(&e)?;
    draw_colour_bar(&bar, peak, magnitude_unit).map_err(&e)?;
    root.present().map_err(&e)
}

/// An axis's ends, (lo, hi).
type Ends = (f64, f64);

/// The time axis (s) and the frequency axis (Hz): the grid's ends, or ±10 % around a
/// single frequency.
fn axis_ranges(scalogram: &Scalogram) -> Result<(Ends, Ends), PlotError> {
    let t = scalogram.t_s();
    let f = scalogram.freqs_hz();
    if t.is_empty() || f.is_empty() {
        return Err(PlotError::Empty {
            what: "scalogram".into(),
        });
    }
    let t_range = widen(t[0], t[t.len() - 1], 0.0)?;
    let f_range = if f.len() > 1 {
        (f[0], f[f.len() - 1])
    } else {
        (f[0] / 1.1, f[0] * 1.1)
    };
    Ok((t_range, f_range))
}

/// The magnitudes pixel by pixel: each pixel row's frequency on the log axis interpolated
/// between the two grid rows around it, each column the largest value it covers.
fn draw_raster<DB: DrawingBackend>(
    chart: &TimeChart<'_, DB>,
    scalogram: &Scalogram,
    t_range: (f64, f64),
    (f_lo, f_hi): (f64, f64),
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let peak = scalogram.max_magnitude();
    let area = chart.plotting_area().strip_coord_spec();
    let (w_px, h_px) = area.dim_in_pixel();
    let pooled = pool_columns(scalogram, w_px as usize, t_range);
    for py in 0..h_px {
        // Pixel row centre -> frequency on the log axis (top = f_hi).
        let frac = (f64::from(py) + 0.5) / f64::from(h_px.max(1));
        let f_px = (f_hi.ln() - frac * (f_hi.ln() - f_lo.ln())).exp();
        let (lo_row, hi_row, w_hi) = bracket(scalogram.freqs_hz(), f_px);
        for (px, (lo, hi)) in pooled[lo_row].iter().zip(&pooled[hi_row]).enumerate() {
            let m = (1.0 - w_hi) * lo + w_hi * hi;
            area.draw_pixel((px as i32, py as i32), &colour_of(m, peak))?;
        }
    }
    Ok(())
}

/// The overlay lines (on the log frequency axis) and, when there are any, their legend on
/// a dark box that the white line stands out on.
fn draw_overlays<'a, DB: DrawingBackend + 'a>(
    chart: &mut TimeChart<'a, DB>,
    overlays: &[Overlay],
    t_range: (f64, f64),
    f_range: (f64, f64),
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    for (k, overlay) in overlays.iter().enumerate() {
        let colour = OVERLAY_COLOURS[k % OVERLAY_COLOURS.len()];
        let lines = overlay_lines(overlay.points, t_range, f_range);
        let lines: Vec<Vec<(f64, f64)>> = lines
            .into_iter()
            .map(|l| l.into_iter().map(|(t, f)| (t, f.log10())).collect())
            .collect();
        chart
            .draw_series(
                lines
                    .into_iter()
                    .map(move |line| PathElement::new(line, colour.stroke_width(2))),
            )?
            .label(overlay.label)
            .legend(line_mark(colour, 3));
    }
    if overlays.is_empty() {
        return Ok(());
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font((FONT, 16).into_font().color(&WHITE))
        .background_style(BLACK.mix(0.6))
        .border_style(WHITE)
        .draw()
}

/// Per pixel column, the largest magnitude of the scalogram columns it covers (or the
/// nearest one when it covers none): `[freq_index][pixel_column]`.
fn pool_columns(s: &Scalogram, w_px: usize, (t_lo, t_hi): (f64, f64)) -> Vec<Vec<f64>> {
    let t = s.t_s();
    let n = t.len();
    let dt = if n > 1 {
        (t[n - 1] - t[0]) / (n - 1) as f64
    } else {
        1.0
    };
    let w = w_px.max(1);
    let index_at = |time: f64| ((time - t[0]) / dt).clamp(0.0, (n - 1) as f64);
    let ranges: Vec<(usize, usize)> = (0..w)
        .map(|px| {
            let ta = t_lo + (t_hi - t_lo) * px as f64 / w as f64;
            let tb = t_lo + (t_hi - t_lo) * (px + 1) as f64 / w as f64;
            let a = index_at(ta).ceil() as usize;
            let b = index_at(tb).floor() as usize;
            if a <= b {
                (a, b)
            } else {
                let nearest = index_at(0.5 * (ta + tb)).round() as usize;
                (nearest, nearest)
            }
        })
        .collect();
    (0..s.n_freqs())
        .map(|fi| {
            let row = s.row(fi).unwrap_or(&[]);
            ranges
                .iter()
                .map(|&(a, b)| {
                    row.get(a..=b.min(n - 1))
                        .unwrap_or(&[])
                        .iter()
                        .copied()
                        .filter(|m| m.is_finite())
                        .fold(0.0, f64::max)
                })
                .collect()
        })
        .collect()
}

/// The two grid rows around `f_hz` and the weight of the upper one (linear in log f),
/// clamped to the grid's ends.
fn bracket(freqs: &[f64], f_hz: f64) -> (usize, usize, f64) {
    let last = freqs.len() - 1;
    let upper = freqs.partition_point(|&g| g < f_hz);
    if upper == 0 {
        return (0, 0, 0.0);
    }
    if upper > last {
        return (last, last, 0.0);
    }
    let (a, b) = (freqs[upper - 1], freqs[upper]);
    let w = ((f_hz.ln() - a.ln()) / (b.ln() - a.ln())).clamp(0.0, 1.0);
    (upper - 1, upper, w)
}

/// Magnitude -> colour on the dB scale relative to `peak`.
fn colour_of(m: f64, peak: f64) -> RGBColor {
    let v = if peak > 0.0 && m > 0.0 {
        (20.0 * (m / peak).log10() + SCALOGRAM_DYNAMIC_RANGE_DB) / SCALOGRAM_DYNAMIC_RANGE_DB
    } else {
        0.0
    };
    viridis(v)
}

/// Viridis at `v` in [0, 1] (clamped; NaN reads as 0).
pub(crate) fn viridis(v: f64) -> RGBColor {
    let v = if v.is_finite() {
        v.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = v * (VIRIDIS.len() - 1) as f64;
    let i = (x.floor() as usize).min(VIRIDIS.len() - 2);
    let w = x - i as f64;
    let mix = |a: u8, b: u8| (f64::from(a) * (1.0 - w) + f64::from(b) * w).round() as u8;
    let (a, b) = (VIRIDIS[i], VIRIDIS[i + 1]);
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// Split overlay points into polylines at non-finite or off-axis points.
fn overlay_lines(
    points: &[(f64, f64)],
    (t_lo, t_hi): (f64, f64),
    (f_lo, f_hi): (f64, f64),
) -> Vec<Vec<(f64, f64)>> {
    let mut lines = Vec::new();
    let mut line = Vec::new();
    for &(t, f) in points {
        if t.is_finite()
            && f.is_finite()
            && (t_lo..=t_hi).contains(&t)
            && (f_lo..=f_hi).contains(&f)
        {
            line.push((t, f));
        } else if !line.is_empty() {
            lines.push(std::mem::take(&mut line));
        }
    }
    if !line.is_empty() {
        lines.push(line);
    }
    lines
}

/// Tick values of a log frequency axis: 1-2-5 per decade, or 1..9 when that gives fewer
/// than three, or just the ends of a very narrow axis.
fn log_ticks(f_lo: f64, f_hi: f64) -> Vec<f64> {
    let within = |mantissas: &[f64]| -> Vec<f64> {
        let (d_lo, d_hi) = (f_lo.log10().floor() as i32, f_hi.log10().ceil() as i32);
        (d_lo..=d_hi)
            .flat_map(|d| mantissas.iter().map(move |m| m * 10f64.powi(d)))
            .filter(|f| *f >= f_lo * (1.0 - 1e-9) && *f <= f_hi * (1.0 + 1e-9))
            .collect()
    };
    let ticks = within(&[1.0, 2.0, 5.0]);
    if ticks.len() >= 3 {
        return ticks;
    }
    let ticks = within(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]);
    if ticks.len() >= 2 {
        ticks
    } else {
        vec![f_lo, f_hi]
    }
}

fn draw_log_frequency_ticks<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    chart: &TimeChart<'_, DB>,
    (f_lo, f_hi): (f64, f64),
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let style = TextStyle::from((FONT, 16).into_font()).pos(Pos::new(HPos::Right, VPos::Center));
    let t_lo = chart.x_range().start;
    for f in log_ticks(f_lo, f_hi) {
        let (x, y) = chart.backend_coord(&(t_lo, f.log10()));
        root.draw(&PathElement::new(
            vec![(x - 6, y), (x, y)],
            BLACK.stroke_width(1),
        ))?;
        root.draw(&Text::new(significant(f, 3), (x - 9, y), style.clone()))?;
    }
    Ok(())
}

fn draw_colour_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    peak: f64,
    unit: &str,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let mut bar = ChartBuilder::on(area)
        .margin_top(60)
        .margin_bottom(65)
        .margin_right(60)
        .y_label_area_size(0)
        .right_y_label_area_size(45)
        .build_cartesian_2d(0.0..1.0, -SCALOGRAM_DYNAMIC_RANGE_DB..0.0)?;
    let steps = 200;
    bar.draw_series((0..steps).map(|k| {
        let a = -SCALOGRAM_DYNAMIC_RANGE_DB * (1.0 - k as f64 / steps as f64);
        let b = -SCALOGRAM_DYNAMIC_RANGE_DB * (1.0 - (k + 1) as f64 / steps as f64);
        let v = (k as f64 + 0.5) / steps as f64;
        Rectangle::new([(0.0, a), (1.0, b)], viridis(v).filled())
    }))?;
    bar.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_labels(5)
        .y_label_formatter(&|v| format!("{v:.0}"))
        .label_style((FONT, 14))
        .draw()?;
    let (w, h) = area.dim_in_pixel();
    let centre = TextStyle::from((FONT, 15).into_font()).pos(Pos::new(HPos::Center, VPos::Center));
    area.draw(&Text::new(
        "|W| [dB]",
        (w as i32 / 2 - 10, 38),
        centre.clone(),
    ))?;
    let (line1, line2) = if peak > 0.0 {
        (
            "0 dB =".to_string(),
            format!("{} {unit}", significant(peak, 3)),
        )
    } else {
        ("signal is zero".to_string(), format!("[{unit}]"))
    };
    area.draw(&Text::new(
        line1,
        (w as i32 / 2 - 10, h as i32 - 45),
        centre.clone(),
    ))?;
    area.draw(&Text::new(
        line2,
        (w as i32 / 2 - 10, h as i32 - 25),
        centre,
    ))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plots::test_png::{count_near, decode, out_dir};
    use crate::wavelet::{log_spaced_hz, morlet_scalogram};
    use std::f64::consts::PI;

    fn rattle_like() -> (Scalogram, Vec<(f64, f64)>) {
        // 160 Hz "mesh" tone for 2-2.6 s in a 4 s record, in micrometres.
        let fs = 10_000.0;
        let signal: Vec<f64> = (0..40_000)
            .map(|i| {
                let t = i as f64 / fs;
                let on = if (2.0..2.6).contains(&t) { 20.0 } else { 0.5 };
                on * (2.0 * PI * 160.0 * t).sin() + 2.0 * (2.0 * PI * 35.0 * t).sin()
            })
            .collect();
        let freqs = log_spaced_hz(20.0, 1000.0, 90);
        let s = morlet_scalogram(&signal, fs, &freqs, 6.0).expect("scalogram");
        let mesh: Vec<(f64, f64)> = (0..=40).map(|k| (k as f64 * 0.1, 160.0)).collect();
        (s, mesh)
    }

    #[test]
    fn writes_a_png_with_the_peak_where_the_tone_is() {
        let dir = out_dir();
        let path = dir.path().join("scalogram.png");
        let (s, mesh) = rattle_like();
        let overlay = [Overlay {
            label: "mesh frequency (500 rpm × 19)",
            points: &mesh,
        }];
        scalogram_png(&path, "2nd gear relative motion", &s, "µm", &overlay).expect("plot");
        let img = decode(&path);
        assert_eq!((img.width, img.height), SCALOGRAM_SIZE_PX);
        // The brightest viridis yellow appears (the tone burst) ...
        assert!(count_near(&img, [254, 232, 37], 12) > 200, "no peak colour");
        // ... and the white overlay line is drawn.
        assert!(
            count_near(&img, [255, 255, 255], 0) > 1000,
            "overlay missing"
        );
    }

    #[test]
    fn zero_and_single_row_scalograms_are_drawn_without_panic() {
        let dir = out_dir();
        let path = dir.path().join("flat.png");
        let zero = morlet_scalogram(&[0.0; 2000], 10_000.0, &[100.0], 6.0).expect("scalogram");
        scalogram_png(&path, "zero", &zero, "µm", &[]).expect("plot");
        assert_eq!(decode(&path).width, SCALOGRAM_SIZE_PX.0);
        let bad_overlay = [(f64::NAN, 100.0), (0.1, -5.0), (0.1, 100.0)];
        let overlay = [Overlay {
            label: "nonsense",
            points: &bad_overlay,
        }];
        let odd = dir.path().join("odd_overlay.png");
        scalogram_png(&odd, "odd overlay", &zero, "µm", &overlay).expect("plot");
    }

    #[test]
    fn colour_scale_is_clamped_and_total() {
        assert_eq!(viridis(f64::NAN), viridis(0.0));
        assert_eq!(viridis(-3.0), RGBColor(68, 1, 84));
        assert_eq!(viridis(7.0), RGBColor(254, 232, 37));
        assert_eq!(colour_of(1.0, 1.0), viridis(1.0));
        // 40 dB down and beyond: the floor colour.
        assert_eq!(colour_of(0.01, 1.0), viridis(0.0));
        assert_eq!(colour_of(1e-9, 1.0), viridis(0.0));
        assert_eq!(colour_of(1.0, 0.0), viridis(0.0));
    }

    #[test]
    fn log_ticks_cover_every_decade_and_narrow_axes() {
        assert_eq!(
            log_ticks(20.0, 1000.0),
            vec![20.0, 50.0, 100.0, 200.0, 500.0, 1000.0]
        );
        assert_eq!(log_ticks(140.0, 180.0), vec![140.0, 180.0]);
        assert_eq!(
            log_ticks(300.0, 700.0),
            vec![300.0, 400.0, 500.0, 600.0, 700.0]
        );
    }

    #[test]
    fn bracket_interpolates_in_log_frequency() {
        let f = [10.0, 100.0, 1000.0];
        assert_eq!(bracket(&f, 5.0), (0, 0, 0.0));
        assert_eq!(bracket(&f, 5000.0), (2, 2, 0.0));
        let (a, b, w) = bracket(&f, 31.622_776_6);
        assert_eq!((a, b), (0, 1));
        assert!((w - 0.5).abs() < 1e-6, "{w}");
    }
}
