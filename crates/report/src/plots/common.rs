//! What every plot shares: the error type, input checks, axis ranges, the per-pixel
//! reduction of long series, colours, the canvas, chart, grid and legend set-up, and the
//! shaded time windows (shift phases).

use std::ops::Range;
use std::path::{Path, PathBuf};

use plotters::chart::MeshStyle;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::{CoordTranslate, Shift};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// Font family for all text; resolved by fontconfig.
pub(crate) const FONT: &str = "sans-serif";

/// A labelled time window `(t0_s, t1_s, label)`, e.g. a shift phase; `t0_s < t1_s`.
pub type TimeWindow<'a> = (f64, f64, &'a str);

/// Why a plot could not be written. No file is created for input errors.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// Nothing to plot (no samples, no series, no meshes...).
    #[error("{what}: nothing to plot")]
    Empty {
        /// What was empty.
        what: String,
    },
    /// A data slice does not match the length it must have.
    #[error("{what}: {got} values, expected {expected}")]
    LengthMismatch {
        /// Which slice.
        what: String,
        /// The length it must have.
        expected: usize,
        /// The length it has.
        got: usize,
    },
    /// Every value is NaN or infinite.
    #[error("{what}: no finite value to plot")]
    NoFiniteData {
        /// Which data.
        what: String,
    },
    /// An argument is out of its domain (reversed window, negative backlash...).
    #[error("invalid argument: {0}")]
    Invalid(String),
    /// The drawing backend failed (file not writable, unknown extension, font...).
    #[error("drawing {path}: {message}")]
    Draw {
        /// The target file.
        path: PathBuf,
        /// What the backend said.
        message: String,
    },
}

/// Map any backend error to [`PlotError::Draw`] for `path`.
pub(crate) fn draw_err<E: std::fmt::Display>(path: &Path) -> impl Fn(E) -> PlotError + '_ {
    move |e| PlotError::Draw {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// The picture at `path`, `size_px` (width, height), filled white: every plot's canvas.
pub(crate) fn white_canvas(
    path: &Path,
    size_px: (u32, u32),
) -> Result<DrawingArea<BitMapBackend<'_>, Shift>, PlotError> {
    let root = BitMapBackend::new(path, size_px).into_drawing_area();
    root.fill(&WHITE).map_err(draw_err(path))?;
    Ok(root)
}

/// The chart most plots draw on `area`: `caption` over it (`caption_px` high), 15 px
/// margins, label areas `label_areas_px` (below the x axis, left of the y axis), and the
/// axes `x` and `y`.
pub(crate) fn captioned_chart<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    caption: &str,
    caption_px: u32,
    label_areas_px: (u32, u32),
    (x, y): (Range<f64>, Range<f64>),
) -> Result<TimeChart<'a, DB>, DrawingAreaErrorKind<DB::ErrorType>> {
    ChartBuilder::on(area)
        .caption(caption, (FONT, caption_px))
        .margin(15)
        .x_label_area_size(label_areas_px.0)
        .y_label_area_size(label_areas_px.1)
        .build_cartesian_2d(x, y)
}

/// The grid of the plots over numbers: tick text `label_px` high, axis names `desc_px`,
/// light grid lines pale enough for the curves to stay in front.
pub(crate) fn light_grid<'m, 'a, 'b, X: Ranged, Y: Ranged, DB: DrawingBackend>(
    mesh: &'m mut MeshStyle<'a, 'b, X, Y, DB>,
    label_px: u32,
    desc_px: u32,
) -> &'m mut MeshStyle<'a, 'b, X, Y, DB> {
    mesh.label_style((FONT, label_px))
        .axis_desc_style((FONT, desc_px))
        .light_line_style(RGBColor(238, 238, 238))
}

/// The series legend in a framed, nearly opaque white box at `position`: readable over
/// the curves it names.
pub(crate) fn framed_legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
    font_px: u32,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    chart
        .configure_series_labels()
        .position(position)
        .label_font((FONT, font_px))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
}

/// A curve's legend mark: a 24 px stroke of `colour`, `width_px` wide, from the legend's
/// anchor (backend pixels).
pub(crate) fn line_mark(
    colour: RGBColor,
    width_px: u32,
) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], colour.stroke_width(width_px))
}

/// Colours of successive curves: flywheel black, then odd (blue) and even (red) branch,
/// then the rest; distinct in print and for the common colour-vision deficiencies.
pub(crate) const SERIES_COLOURS: [RGBColor; 8] = [
    RGBColor(20, 20, 20),
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(23, 190, 207),
    RGBColor(140, 86, 75),
];

/// Tints of successive shaded windows (green then red, as the paper's dotted boxes).
const WINDOW_TINTS: [RGBColor; 4] = [
    RGBColor(60, 170, 60),
    RGBColor(220, 60, 60),
    RGBColor(60, 110, 220),
    RGBColor(230, 150, 30),
];

pub(crate) fn window_tint(index: usize) -> RGBColor {
    WINDOW_TINTS[index % WINDOW_TINTS.len()]
}

/// The time axis must have samples, at least one of them finite.
pub(crate) fn time_range(t_s: &[f64]) -> Result<(f64, f64), PlotError> {
    if t_s.is_empty() {
        return Err(PlotError::Empty {
            what: "time axis".into(),
        });
    }
    let (lo, hi) = finite_range(t_s.iter().copied()).ok_or_else(|| PlotError::NoFiniteData {
        what: "time axis".into(),
    })?;
    widen(lo, hi, 0.0)
}

/// Every series has a name and exactly one value per time sample.
pub(crate) fn check_series(
    n_t: usize,
    series: &[(&str, &[f64])],
    what: &str,
) -> Result<(), PlotError> {
    if series.is_empty() {
        return Err(PlotError::Empty { what: what.into() });
    }
    for (name, values) in series {
        if values.len() != n_t {
            return Err(PlotError::LengthMismatch {
                what: format!("{what} '{name}'"),
                expected: n_t,
                got: values.len(),
            });
        }
    }
    Ok(())
}

pub(crate) fn check_windows(windows: &[TimeWindow]) -> Result<(), PlotError> {
    for (t0, t1, label) in windows {
        if !(t0.is_finite() && t1.is_finite() && t0 < t1) {
            return Err(PlotError::Invalid(format!(
                "time window '{label}' must have finite t0 < t1, got {t0} .. {t1} s"
            )));
        }
    }
    Ok(())
}

/// Smallest and largest finite value, if any.
pub(crate) fn finite_range(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    values
        .filter(|v| v.is_finite())
        .fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

/// Widen `lo..hi` by `margin` (fraction of the span) on both sides; a zero span (constant
/// data) becomes ±5 % of the value, or ±1 around zero, so the axis is never degenerate.
pub(crate) fn widen(lo: f64, hi: f64, margin: f64) -> Result<(f64, f64), PlotError> {
    let span = hi - lo;
    let (a, b) = if span > 1e-12 * lo.abs().max(hi.abs()) && span > f64::MIN_POSITIVE {
        (lo - margin * span, hi + margin * span)
    } else {
        let c = 0.5 * (lo + hi);
        let half = (0.05 * c.abs()).max(1.0);
        (c - half, c + half)
    };
    if a.is_finite() && b.is_finite() && a < b {
        Ok((a, b))
    } else {
        Err(PlotError::Invalid(format!(
            "axis range {lo} .. {hi} is too large to draw"
        )))
    }
}

/// One pixel column's worth of samples: enough to draw it exactly as the full series.
struct Bucket {
    index: usize,
    first: (f64, f64),
    min: (usize, f64, f64),
    max: (usize, f64, f64),
    last: (usize, f64, f64),
    first_n: usize,
}

impl Bucket {
    fn new(index: usize, n: usize, t: f64, y: f64) -> Self {
        Self {
            index,
            first: (t, y),
            min: (n, t, y),
            max: (n, t, y),
            last: (n, t, y),
            first_n: n,
        }
    }

    fn add(&mut self, n: usize, t: f64, y: f64) {
        if y < self.min.2 {
            self.min = (n, t, y);
        }
        if y > self.max.2 {
            self.max = (n, t, y);
        }
        self.last = (n, t, y);
    }

    fn flush(self, out: &mut Vec<(f64, f64)>) {
        let mut pts = vec![
            (self.first_n, self.first.0, self.first.1),
            self.min,
            self.max,
            self.last,
        ];
        pts.sort_by_key(|p| p.0);
        pts.dedup_by_key(|p| p.0);
        out.extend(pts.into_iter().map(|(_, t, y)| (t, y)));
    }
}

/// Reduce `(t, y)` to at most four points per time bucket (first, min, max, last, in time
/// order), split into separate polylines at non-finite samples.
pub(crate) fn envelope(
    t_s: &[f64],
    y: &[f64],
    t_lo: f64,
    t_hi: f64,
    buckets: usize,
) -> Vec<Vec<(f64, f64)>> {
    let buckets = buckets.max(1);
    let span = (t_hi - t_lo).max(f64::MIN_POSITIVE);
    let mut lines = Vec::new();
    let mut line = Vec::new();
    let mut current: Option<Bucket> = None;
    for (n, (&t, &v)) in t_s.iter().zip(y).enumerate() {
        if !(t.is_finite() && v.is_finite()) {
            if let Some(b) = current.take() {
                b.flush(&mut line);
            }
            if !line.is_empty() {
                lines.push(std::mem::take(&mut line));
            }
            continue;
        }
        let index = (((t - t_lo) / span) * buckets as f64)
            .floor()
            .clamp(0.0, (buckets - 1) as f64) as usize;
        match current.as_mut() {
            Some(b) if b.index == index => b.add(n, t, v),
            _ => {
                if let Some(b) = current.take() {
                    b.flush(&mut line);
                }
                current = Some(Bucket::new(index, n, t, v));
            }
        }
    }
    if let Some(b) = current.take() {
        b.flush(&mut line);
    }
    if !line.is_empty() {
        lines.push(line);
    }
    lines
}

/// A chart over (time [s], f64).
pub(crate) type TimeChart<'a, DB> =
    ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Shade each window over the full height of the chart (drawn under the curves).
pub(crate) fn shade_windows<DB: DrawingBackend>(
    chart: &mut TimeChart<'_, DB>,
    windows: &[TimeWindow],
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let (x, y) = (chart.x_range(), chart.y_range());
    for (k, &(t0, t1, _)) in windows.iter().enumerate() {
        let (a, b) = (t0.max(x.start), t1.min(x.end));
        if a < b {
            chart.draw_series(std::iter::once(Rectangle::new(
                [(a, y.start), (b, y.end)],
                window_tint(k).mix(0.12).filled(),
            )))?;
        }
    }
    Ok(())
}

/// Write the windows' labels along the top of the chart, centred on each window, in two
/// staggered rows when neighbours would overlap; drawn over the curves to stay readable.
pub(crate) fn label_windows<DB: DrawingBackend>(
    chart: &mut TimeChart<'_, DB>,
    windows: &[TimeWindow],
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let (x, y) = (chart.x_range(), chart.y_range());
    let (_, plot_h_px) = chart.plotting_area().dim_in_pixel();
    let row_h = (y.end - y.start) * 20.0 / f64::from(plot_h_px.max(1));
    let style = TextStyle::from((FONT, 15).into_font()).pos(Pos::new(HPos::Center, VPos::Top));
    let mut row_right_px = [i32::MIN; 2];
    for (k, &(t0, t1, label)) in windows.iter().enumerate() {
        let (a, b) = (t0.max(x.start), t1.min(x.end));
        if a >= b || label.is_empty() {
            continue;
        }
        let mid = 0.5 * (a + b);
        let (w_px, _) = chart.plotting_area().estimate_text_size(label, &style)?;
        let centre_px = chart.backend_coord(&(mid, y.end)).0;
        let left_px = centre_px - (w_px as i32) / 2;
        let row = if left_px > row_right_px[0] + 6 {
            0
        } else if left_px > row_right_px[1] + 6 {
            1
        } else if row_right_px[0] <= row_right_px[1] {
            0
        } else {
            1
        };
        row_right_px[row] = centre_px + (w_px as i32) / 2;
        let ty = y.end - row_h * (0.2 + row as f64);
        let colour = window_tint(k);
        chart.draw_series(std::iter::once(Text::new(
            label.to_string(),
            (mid, ty),
            style.color(&colour.mix(1.0)),
        )))?;
    }
    Ok(())
}

/// `v` with `digits` significant digits, no exponent, no trailing zeros.
pub(crate) fn significant(v: f64, digits: i32) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let decimals = (digits - 1 - v.abs().log10().floor() as i32).max(0) as usize;
    tick_label_with(v, decimals)
}

/// Axis tick text: at most six decimals, trailing zeros dropped ("4500", "0.05").
pub(crate) fn tick_label(v: f64) -> String {
    tick_label_with(v, 6)
}

fn tick_label_with(v: f64, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    let s = if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    };
    if s == "-0" {
        "0".to_string()
    } else {
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_are_short() {
        assert_eq!(tick_label(4500.0), "4500");
        assert_eq!(tick_label(0.05), "0.05");
        assert_eq!(tick_label(0.1 + 0.2), "0.3");
        assert_eq!(tick_label(-0.0000001), "0");
        assert_eq!(significant(19.9331, 3), "19.9");
        assert_eq!(significant(0.012345, 3), "0.0123");
        assert_eq!(significant(1234.6, 3), "1235");
    }

    #[test]
    fn envelope_keeps_extremes_and_splits_at_nan() {
        let t: Vec<f64> = (0..1000).map(f64::from).collect();
        let mut y: Vec<f64> = t.iter().map(|t| (t * 0.37).sin()).collect();
        y[300] = 5.0;
        y[301] = -7.0;
        y[600] = f64::NAN;
        let lines = envelope(&t, &y, 0.0, 999.0, 50);
        assert_eq!(lines.len(), 2, "split at the NaN");
        let pts: Vec<(f64, f64)> = lines.concat();
        assert!(pts.len() <= 4 * 51, "{} points", pts.len());
        assert!(pts.contains(&(300.0, 5.0)) && pts.contains(&(301.0, -7.0)));
        assert!(pts.windows(2).all(|w| w[0].0 < w[1].0), "time order kept");
        // More buckets than samples: every sample kept.
        let all = envelope(&t[..10], &y[..10], 0.0, 9.0, 100).concat();
        assert_eq!(all.len(), 10);
    }

    #[test]
    fn widen_never_returns_a_degenerate_axis() {
        assert_eq!(widen(4000.0, 4000.0, 0.05).expect("ok"), (3800.0, 4200.0));
        assert_eq!(widen(0.0, 0.0, 0.05).expect("ok"), (-1.0, 1.0));
        assert_eq!(widen(0.0, 10.0, 0.1).expect("ok"), (-1.0, 11.0));
        assert!(widen(-f64::MAX, f64::MAX, 0.1).is_err());
    }
}
