//! Speeds over time (flywheel, clutches, shafts) with shaded shift phases: Figs. 9-10.

use std::path::Path;

use plotters::prelude::*;

use super::common::{
    captioned_chart, check_series, check_windows, draw_err, envelope, finite_range, framed_legend,
    label_windows, light_grid, line_mark, shade_windows, tick_label, time_range, white_canvas,
    widen, PlotError, TimeWindow, SERIES_COLOURS,
};

/// Size of [`speeds_png`]'s picture, (width, height) in pixels.
pub const SPEEDS_SIZE_PX: (u32, u32) = (1400, 700);
/// Size of [`speeds_and_panel_png`]'s picture: the speeds as in [`speeds_png`] over a lower
/// panel of 300 px.
pub const SPEEDS_WITH_PANEL_SIZE_PX: (u32, u32) = (1400, 1000);
const LOWER_PANEL_H_PX: u32 = 300;

/// A panel's series: (name, one value per time sample).
pub type Series<'a> = [(&'a str, &'a [f64])];
/// A lower panel: its caption, series and y label.
pub type Panel<'a> = (&'a str, &'a Series<'a>, &'a str);

/// Checks one panel's series and gives its value range with head room for window labels.
fn panel_range(t_len: usize, series: &[(&str, &[f64])]) -> Result<(f64, f64), PlotError> {
    check_series(t_len, series, "speed series")?;
    let (y_lo, y_hi) = finite_range(series.iter().flat_map(|(_, v)| v.iter().copied()))
        .ok_or_else(|| PlotError::NoFiniteData {
            what: "speed series".into(),
        })?;
    let (y_lo, y_hi) = widen(y_lo, y_hi, 0.05)?;
    Ok((y_lo, y_hi + 0.08 * (y_hi - y_lo)))
}

/// One panel on `area`: `series` against time, the windows shaded (and labelled when
/// `label` is set), a legend at the lower right.
#[allow(clippy::too_many_arguments)]
fn draw_panel(
    area: &DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
    path: &Path,
    caption: &str,
    t_s: &[f64],
    series: &[(&str, &[f64])],
    y: (f64, f64, &str),
    windows: &[TimeWindow],
    label: bool,
) -> Result<(), PlotError> {
    let e = draw_err(path);
    let (t_lo, t_hi) = time_range(t_s)?;
    let caption_px = if label { 26 } else { 20 };
    let axes = (t_lo..t_hi, y.0..y.1);
    let mut chart = captioned_chart(area, caption, caption_px, (50, 85), axes).map_err(&e)?;
    let mut mesh = chart.configure_mesh();
    mesh.x_desc("time [s]")
        .y_desc(y.2)
        .x_label_formatter(&|v| tick_label(*v))
        .y_label_formatter(&|v| tick_label(*v));
    light_grid(&mut mesh, 16, 18).draw().map_err(&e)?;
    shade_windows(&mut chart, windows).map_err(&e)?;
    let (plot_w_px, _) = chart.plotting_area().dim_in_pixel();
    for (k, (name, values)) in series.iter().enumerate() {
        let colour = SERIES_COLOURS[k % SERIES_COLOURS.len()];
        let lines = envelope(t_s, values, t_lo, t_hi, plot_w_px as usize);
        // Thick polylines through sharp zigzags grow miter spikes that look like speed
        // peaks: dense (reduced) curves are drawn one pixel wide.
        let width = if t_s.len() > plot_w_px as usize { 1 } else { 2 };
        chart
            .draw_series(
                lines
                    .into_iter()
                    .map(move |line| PathElement::new(line, colour.stroke_width(width))),
            )
            .map_err(&e)?
            .label(*name)
            .legend(line_mark(colour, 3));
    }
    if label {
        label_windows(&mut chart, windows).map_err(&e)?;
    }
    framed_legend(&mut chart, SeriesLabelPosition::LowerRight, 16).map_err(&e)
}

/// Plot `series` (name, one value per `t_s` sample, in the unit `y_label` names, e.g.
/// `"speed [rpm]"`) against time [s], with each of `windows` shaded and labelled.
/// Series colours: first black, then blue, red, green... (flywheel, Cl1, Cl2 in that order
/// reads like the paper).
pub fn speeds_png(
    path: &Path,
    title: &str,
    t_s: &[f64],
    series: &[(&str, &[f64])],
    y_label: &str,
    windows: &[TimeWindow],
) -> Result<(), PlotError> {
    render(path, title, t_s, (series, y_label), None, windows)
}

/// [`speeds_png`] with a second panel below on the same time axis and windows: `lower`
/// (its caption, series and y label; e.g. the vehicle acceleration, whose scale the speeds'
/// rpm would flatten).
pub fn speeds_and_panel_png(
    path: &Path,
    title: &str,
    t_s: &[f64],
    series: &[(&str, &[f64])],
    y_label: &str,
    lower: Panel<'_>,
    windows: &[TimeWindow],
) -> Result<(), PlotError> {
    render(path, title, t_s, (series, y_label), Some(lower), windows)
}

/// Both pictures: every input checked before the file is created.
fn render(
    path: &Path,
    title: &str,
    t_s: &[f64],
    upper: (&Series<'_>, &str),
    lower: Option<Panel<'_>>,
    windows: &[TimeWindow],
) -> Result<(), PlotError> {
    time_range(t_s)?;
    check_windows(windows)?;
    let (y_lo, y_hi) = panel_range(t_s.len(), upper.0)?;
    let lower_range = lower.map(|l| panel_range(t_s.len(), l.1)).transpose()?;
    let size = if lower.is_some() {
        SPEEDS_WITH_PANEL_SIZE_PX
    } else {
        SPEEDS_SIZE_PX
    };
    let e = draw_err(path);
    let root = white_canvas(path, size)?;
    let (top, bottom) = match lower {
        Some(_) => {
            let (t, b) = root.split_vertically(size.1 - LOWER_PANEL_H_PX);
            (t, Some(b))
        }
        None => (root.clone(), None),
    };
    let y = (y_lo, y_hi, upper.1);
    draw_panel(&top, path, title, t_s, upper.0, y, windows, true)?;
    if let (Some(area), Some(l), Some((lo, hi))) = (bottom, lower, lower_range) {
        draw_panel(&area, path, l.0, t_s, l.1, (lo, hi, l.2), windows, false)?;
    }
    root.present().map_err(&e)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plots::test_png::{decode, distinct_colours, out_dir};

    fn run_up(n: usize) -> (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>) {
        let t: Vec<f64> = (0..n).map(|i| i as f64 * 1e-4).collect();
        let fly = t
            .iter()
            .map(|t| 4000.0 + 60.0 * (2.0 * std::f64::consts::PI * 133.0 * t).sin())
            .collect();
        let cl1 = t.iter().map(|t| (t * 2000.0).min(4000.0)).collect();
        let cl2 = t.iter().map(|t| 1500.0 + 100.0 * t).collect();
        (t, fly, cl1, cl2)
    }

    #[test]
    fn writes_a_png_of_the_documented_size() {
        let dir = out_dir();
        let path = dir.path().join("speeds.png");
        // 10 s at 10 kHz: the size the bench records.
        let (t, fly, cl1, cl2) = run_up(100_000);
        speeds_png(
            &path,
            "Run-up 1st -> 4th, strategy (a)",
            &t,
            &[("flywheel", &fly), ("Cl1", &cl1), ("Cl2", &cl2)],
            "speed [rpm]",
            &[(2.0, 2.3, "2nd pre-selected"), (2.3, 2.6, "Cl1 -> Cl2")],
        )
        .expect("plot");
        let img = decode(&path);
        assert_eq!((img.width, img.height), SPEEDS_SIZE_PX);
        // White background, black axes, three curves and two tints at least.
        assert!(distinct_colours(&img) > 20, "picture looks empty");
    }

    #[test]
    fn the_lower_panel_is_drawn_under_the_speeds() {
        let dir = out_dir();
        let path = dir.path().join("speeds_accel.png");
        let (t, fly, cl1, cl2) = run_up(20_000);
        let accel: Vec<f64> = t.iter().map(|t| (7.0 * t).sin()).collect();
        speeds_and_panel_png(
            &path,
            "with acceleration",
            &t,
            &[("flywheel", &fly), ("Cl1", &cl1), ("Cl2", &cl2)],
            "speed [rpm]",
            ("vehicle acceleration", &[("vehicle", &accel)], "[m/s^2]"),
            &[(0.5, 0.8, "1-2")],
        )
        .expect("plot");
        let img = decode(&path);
        assert_eq!((img.width, img.height), SPEEDS_WITH_PANEL_SIZE_PX);
        assert!(distinct_colours(&img) > 20, "picture looks empty");
        // A lower panel with no finite data is refused like the speeds are.
        let nan = vec![f64::NAN; t.len()];
        let err = speeds_and_panel_png(
            &path,
            "",
            &t,
            &[("f", &fly)],
            "",
            ("a", &[("a", &nan)], ""),
            &[],
        )
        .expect_err("must fail");
        assert!(err.to_string().contains("no finite"), "{err}");
    }

    #[test]
    fn nan_gaps_and_constant_data_are_drawn() {
        let dir = out_dir();
        let path = dir.path().join("const.png");
        let t: Vec<f64> = (0..100).map(f64::from).collect();
        let mut y = vec![1000.0; 100];
        y[50] = f64::NAN;
        speeds_png(&path, "constant", &t, &[("f", &y)], "speed [rpm]", &[]).expect("plot");
        assert_eq!(decode(&path).width, SPEEDS_SIZE_PX.0);
        // A single sample is a legal (if dull) plot too.
        let one = dir.path().join("one_sample.png");
        speeds_png(&one, "one", &[0.0], &[("f", &[1.0])], "speed [rpm]", &[]).expect("plot");
    }

    #[test]
    fn extreme_but_finite_values_do_not_panic() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("extreme.png");
        let t = [f64::NAN, 0.0, 1e-9, 2e-9];
        for y in [
            [0.0, 1e-300, 2e-300, 3e-300],
            [0.0, 1e300, -1e300, 0.0],
            [0.0, 1e15, 1e15 + 1.0, 1e15],
            [0.0, f64::INFINITY, f64::NEG_INFINITY, 5.0],
        ] {
            // Either a picture or a clean error, never a panic.
            match speeds_png(&path, "extreme", &t, &[("y", &y)], "y [-]", &[]) {
                Ok(()) => assert_eq!(decode(&path).width, SPEEDS_SIZE_PX.0),
                Err(e) => assert!(matches!(e, PlotError::Invalid(_)), "{e}"),
            }
        }
    }

    #[test]
    fn bad_input_is_a_clean_error_and_writes_nothing() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("bad.png");
        let t = [0.0, 1.0, 2.0];
        let short = [1.0, 2.0];
        let all_nan = [f64::NAN; 3];
        let cases: Vec<(Result<(), PlotError>, &str)> = vec![
            (
                speeds_png(&path, "", &[], &[("a", &[])], "", &[]),
                "time axis",
            ),
            (speeds_png(&path, "", &t, &[], "", &[]), "nothing"),
            (
                speeds_png(&path, "", &t, &[("a", &short)], "", &[]),
                "expected 3",
            ),
            (
                speeds_png(&path, "", &t, &[("a", &all_nan)], "", &[]),
                "no finite",
            ),
            (
                speeds_png(&path, "", &t, &[("a", &t)], "", &[(2.0, 1.0, "rev")]),
                "t0 < t1",
            ),
        ];
        for (result, needle) in cases {
            let err = result.expect_err("must fail");
            assert!(err.to_string().contains(needle), "{err} lacks '{needle}'");
        }
        assert!(!path.exists(), "no file for bad input");
    }

    #[test]
    fn unwritable_path_is_a_draw_error() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("missing/dir/speeds.png");
        let err = speeds_png(&path, "", &[0.0, 1.0], &[("a", &[1.0, 2.0])], "", &[])
            .expect_err("must fail");
        assert!(matches!(err, PlotError::Draw { .. }), "{err}");
    }
}
