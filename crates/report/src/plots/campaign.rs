//! Plots of a campaign's results: a metric against one axis (a line per group), a metric
//! over two axes (a heatmap with the value in each cell), and one strategy against another
//! per case (a scatter with the diagonal: points below it are better for the second).

use std::ops::Range;
use std::path::Path;

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::common::{
    captioned_chart, draw_err, finite_range, framed_legend, light_grid, line_mark, significant,
    tick_label, white_canvas, widen, PlotError, TimeChart, FONT, SERIES_COLOURS,
};
use super::scalogram::viridis;

/// Size of every campaign plot, (width, height) in pixels.
pub const CAMPAIGN_PLOT_SIZE_PX: (u32, u32) = (1100, 700);

/// An x axis of numbers, or of named categories (x = 0, 1, 2... is the i-th name).
#[derive(Debug, Clone, Copy)]
pub enum XAxis<'a> {
    Numeric(&'a str),
    Categories(&'a str, &'a [String]),
}

/// `series`: (name, points (x, y)); NaN points leave gaps. With `lines` false only markers
/// are drawn (random samples, where neighbours are not related).
pub fn metric_png(
    path: &Path,
    title: &str,
    x: XAxis,
    y_label: &str,
    series: &[(&str, Vec<(f64, f64)>)],
    lines: bool,
) -> Result<(), PlotError> {
    let axes = metric_axes(x, y_label, series)?;
    let e = draw_err(path);
    let root = white_canvas(path, CAMPAIGN_PLOT_SIZE_PX)?;
    let mut chart = captioned_chart(&root, title, 24, (60, 90), axes).map_err(&e)?;
    let (x_desc, names) = match x {
        XAxis::Numeric(d) => (d, None),
        XAxis::Categories(d, n) => (d, Some(n)),
    };
    let x_fmt = |v: &f64| match names {
        Some(n) => category_label(n, *v),
        None => tick_label(*v),
    };
    let mut mesh = chart.configure_mesh();
    mesh.x_desc(x_desc)
        .y_desc(y_label)
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&|v| tick_label(*v));
    light_grid(&mut mesh, 15, 18);
    if let Some(n) = names {
        mesh.x_labels(n.len().max(1) * 2 + 1);
    }
    mesh.draw().map_err(&e)?;
    for (k, (name, points)) in series.iter().enumerate() {
        let colour = SERIES_COLOURS[(k + 1) % SERIES_COLOURS.len()];
        draw_metric_series(&mut chart, name, points, colour, lines).map_err(&e)?;
    }
    if series.len() > 1 || series.first().is_some_and(|s| !s.0.is_empty()) {
        framed_legend(&mut chart, SeriesLabelPosition::UpperRight, 15).map_err(&e)?;
    }
    root.present().map_err(&e)
}

/// The axes of a metric plot: the finite points' x (or one slot per category) and y from
/// zero (or below) up, both with a margin.
fn metric_axes(
    x: XAxis,
    y_label: &str,
    series: &[(&str, Vec<(f64, f64)>)],
) -> Result<(Range<f64>, Range<f64>), PlotError> {
    let all = || series.iter().flat_map(|(_, p)| p.iter().copied());
    let (x_lo, x_hi) = finite_range(all().map(|p| p.0)).ok_or_else(|| PlotError::NoFiniteData {
        what: "x values".into(),
    })?;
    let (y_lo, y_hi) = finite_range(all().map(|p| p.1)).ok_or_else(|| PlotError::NoFiniteData {
        what: format!("{y_label} values"),
    })?;
    let (x_lo, x_hi) = match x {
        XAxis::Categories(_, names) => (-0.5, names.len().max(1) as f64 - 0.5),
        XAxis::Numeric(_) => widen(x_lo, x_hi, 0.05)?,
    };
    let (y_lo, y_hi) = widen(y_lo.min(0.0), y_hi, 0.08)?;
    Ok((x_lo..x_hi, y_lo..y_hi))
}

/// The category name at an axis tick `v`; none between the categories.
fn category_label(names: &[String], v: f64) -> String {
    let i = v.round();
    if (v - i).abs() < 1e-9 && i >= 0.0 && (i as usize) < names.len() {
        names[i as usize].clone()
    } else {
        String::new()
    }
}

/// One series: its finite points as markers, joined (when `lines`) by a line broken at
/// each non-finite point.
fn draw_metric_series<'a, DB: DrawingBackend + 'a>(
    chart: &mut TimeChart<'a, DB>,
    name: &str,
    points: &[(f64, f64)],
    colour: RGBColor,
    lines: bool,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    if lines {
        let mut segments: Vec<Vec<(f64, f64)>> = vec![vec![]];
        for &(px, py) in points {
            if px.is_finite() && py.is_finite() {
                if let Some(s) = segments.last_mut() {
                    s.push((px, py));
                }
            } else {
                segments.push(vec![]);
            }
        }
        chart.draw_series(
            segments
                .into_iter()
                .filter(|s| s.len() > 1)
                .map(move |s| PathElement::new(s, colour.stroke_width(2))),
        )?;
    }
    chart
        .draw_series(
            points
                .iter()
                .filter(|p| p.0.is_finite() && p.1.is_finite())
                .map(move |&p| Circle::new(p, 5, colour.filled())),
        )?
        .label(name)
        .legend(move |(x, y)| Circle::new((x + 10, y), 5, colour.filled()));
    Ok(())
}

/// A heatmap of `values[row][column]` (rows: `y_names` bottom to top, columns: `x_names`),
/// coloured on viridis from the smallest to the largest value, each cell labelled with its
/// value; `None` cells (a case that gave no result) are grey and labelled "-".
pub fn heatmap_png(
    path: &Path,
    title: &str,
    (x_label, x_names): (&str, &[String]),
    (y_label, y_names): (&str, &[String]),
    values: &[Vec<Option<f64>>],
    unit: &str,
) -> Result<(), PlotError> {
    check_heatmap_shape(x_names, y_names, values)?;
    let e = draw_err(path);
    let root = white_canvas(path, CAMPAIGN_PLOT_SIZE_PX)?;
    let (nx, ny) = (x_names.len(), y_names.len());
    let axes = (-0.5..nx as f64 - 0.5, -0.5..ny as f64 - 0.5);
    let caption = format!("{title} [{unit}]");
    let mut chart = captioned_chart(&root, &caption, 24, (60, 110), axes).map_err(&e)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .x_labels(nx * 2 + 1)
        .y_labels(ny * 2 + 1)
        .x_label_formatter(&|v| category_label(x_names, *v))
        .y_label_formatter(&|v| category_label(y_names, *v))
        .label_style((FONT, 15))
        .axis_desc_style((FONT, 18))
        .draw()
        .map_err(&e)?;
    draw_cells(&mut chart, values).map_err(&e)?;
    root.present().map_err(&e)
}

/// Both axes have names, and `values` has a row per y name of a value per x name.
fn check_heatmap_shape(
    x_names: &[String],
    y_names: &[String],
    values: &[Vec<Option<f64>>],
) -> Result<(), PlotError> {
    if x_names.is_empty() || y_names.is_empty() {
        return Err(PlotError::Empty {
            what: "heatmap axes".into(),
        });
    }
    if values.len() != y_names.len() || values.iter().any(|r| r.len() != x_names.len()) {
        return Err(PlotError::Invalid(format!(
            "heatmap needs {} rows of {} values",
            y_names.len(),
            x_names.len()
        )));
    }
    Ok(())
}

/// Each cell filled on viridis from the smallest to the largest finite value and labelled
/// with its value (dark text on the light end), grey and "-" without one.
fn draw_cells<DB: DrawingBackend>(
    chart: &mut TimeChart<'_, DB>,
    values: &[Vec<Option<f64>>],
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let (lo, hi) = finite_range(values.iter().flatten().flatten().copied()).unwrap_or((0.0, 1.0));
    let span = if hi > lo { hi - lo } else { 1.0 };
    let text = TextStyle::from((FONT, 15).into_font()).pos(Pos::new(HPos::Center, VPos::Center));
    for (r, row) in values.iter().enumerate() {
        for (c, v) in row.iter().enumerate() {
            let (x, y) = (c as f64, r as f64);
            let (fill, label, dark) = match v {
                Some(v) if v.is_finite() => {
                    let u = (v - lo) / span;
                    (viridis(u), significant(*v, 3), u > 0.6)
                }
                _ => (RGBColor(200, 200, 200), "-".to_string(), true),
            };
            chart.draw_series(std::iter::once(Rectangle::new(
                [(x - 0.5, y - 0.5), (x + 0.5, y + 0.5)],
                fill.filled(),
            )))?;
            let colour = if dark { BLACK } else { WHITE };
            chart.draw_series(std::iter::once(Text::new(
                label,
                (x, y),
                text.color(&colour),
            )))?;
        }
    }
    Ok(())
}

/// One strategy against another: each point a pair of cases that differ only in the
/// strategy, x the first's value and y the second's, with the diagonal y = x.
pub fn paired_png(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    points: &[(f64, f64)],
) -> Result<(), PlotError> {
    let (lo, hi) = finite_range(points.iter().flat_map(|p| [p.0, p.1])).ok_or_else(|| {
        PlotError::NoFiniteData {
            what: "pairs".into(),
        }
    })?;
    let (lo, hi) = widen(lo.min(0.0), hi, 0.08)?;
    let e = draw_err(path);
    let root = white_canvas(path, (800, 800))?;
    let mut chart = captioned_chart(&root, title, 22, (60, 90), (lo..hi, lo..hi)).map_err(&e)?;
    let mut mesh = chart.configure_mesh();
    mesh.x_desc(x_label)
        .y_desc(y_label)
        .x_label_formatter(&|v| tick_label(*v))
        .y_label_formatter(&|v| tick_label(*v));
    light_grid(&mut mesh, 15, 18).draw().map_err(&e)?;
    chart
        .draw_series(std::iter::once(PathElement::new(
            vec![(lo, lo), (hi, hi)],
            RGBColor(150, 150, 150).stroke_width(1),
        )))
        .map_err(&e)?
        .label("equal (y = x)")
        .legend(line_mark(RGBColor(150, 150, 150), 2));
    let colour = SERIES_COLOURS[1];
    chart
        .draw_series(
            points
                .iter()
                .filter(|p| p.0.is_finite() && p.1.is_finite())
                .map(|&p| Circle::new(p, 6, colour.filled())),
        )
        .map_err(&e)?
        .label("case pair")
        .legend(move |(x, y)| Circle::new((x + 10, y), 5, colour.filled()));
    framed_legend(&mut chart, SeriesLabelPosition::UpperLeft, 15).map_err(&e)?;
    root.present().map_err(&e)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plots::test_png::{decode, distinct_colours, out_dir};

    #[test]
    fn metric_plot_draws_lines_and_categories() {
        let dir = out_dir();
        let p = dir.path().join("m.png");
        let s = vec![
            (
                "a",
                vec![(0.1, 1.0), (0.2, 2.0), (0.3, f64::NAN), (0.4, 3.0)],
            ),
            ("b", vec![(0.1, 2.0), (0.4, 1.0)]),
        ];
        metric_png(
            &p,
            "rattle vs crossing",
            XAxis::Numeric("crossing [s]"),
            "rattle [J]",
            &s,
            true,
        )
        .unwrap();
        let pic = decode(&p);
        assert_eq!((pic.width, pic.height), CAMPAIGN_PLOT_SIZE_PX);
        assert!(distinct_colours(&pic) > 10);
        let names = vec!["runup_a".to_string(), "kickdown".to_string()];
        metric_png(
            &p,
            "t",
            XAxis::Categories("scenario", &names),
            "y",
            &[("", vec![(0.0, 1.0), (1.0, 2.0)])],
            false,
        )
        .unwrap();
        assert!(metric_png(
            &p,
            "t",
            XAxis::Numeric("x"),
            "y",
            &[("a", vec![(f64::NAN, 1.0)])],
            true
        )
        .is_err());
    }

    #[test]
    fn heatmap_colours_cells_and_checks_its_shape() {
        let dir = out_dir();
        let p = dir.path().join("h.png");
        let xs = vec!["0.1".to_string(), "0.2".to_string()];
        let ys = vec!["a".to_string(), "b".to_string(), "c".to_string()];
        let v = vec![
            vec![Some(1.0), Some(2.0)],
            vec![Some(3.0), None],
            vec![Some(5.0), Some(6.0)],
        ];
        heatmap_png(&p, "rattle", ("x", &xs), ("y", &ys), &v, "J").unwrap();
        let pic = decode(&p);
        // The largest value's cell is viridis yellow.
        assert!(
            pic.rgb
                .iter()
                .any(|c| c[0] > 240 && c[1] > 220 && c[2] < 60),
            "a yellow cell"
        );
        assert!(heatmap_png(&p, "x", ("x", &xs), ("y", &ys), &v[..2], "J").is_err());
    }

    #[test]
    fn paired_plot_has_the_diagonal() {
        let dir = out_dir();
        let p = dir.path().join("p.png");
        paired_png(
            &p,
            "a vs b",
            "(a)",
            "(b)",
            &[(1.0, 0.5), (2.0, 1.0), (3.0, 3.5)],
        )
        .unwrap();
        assert!(decode(&p).width == 800);
        assert!(paired_png(&p, "x", "a", "b", &[]).is_err());
    }
}
