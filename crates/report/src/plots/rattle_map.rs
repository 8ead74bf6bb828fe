//! The rattle map: which mesh is loaded, rattling or quiet in which phase of a shift, as
//! one picture (meshes down, time across) instead of the paper's Figs. 4-7.

use std::path::Path;

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::common::{
    check_windows, draw_err, light_grid, tick_label, white_canvas, widen, PlotError, TimeWindow,
    FONT,
};

/// State of one mesh over one time span, as the plant's rattle metrics classify it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MeshState {
    /// Teeth in contact, transmitting torque (the running gear, the final drives).
    Loaded,
    /// Unloaded and impacting across the backlash.
    Rattling,
    /// Unloaded and not impacting.
    Quiet,
}

/// Colour of [`MeshState::Rattling`] cells.
pub const RATTLING_RGB: (u8, u8, u8) = (214, 39, 40);
const RATTLING: RGBColor = RGBColor(RATTLING_RGB.0, RATTLING_RGB.1, RATTLING_RGB.2);
const LOADED: RGBColor = RGBColor(80, 96, 118);
const QUIET: RGBColor = RGBColor(206, 230, 206);

impl MeshState {
    fn colour(self) -> RGBColor {
        match self {
            MeshState::Loaded => LOADED,
            MeshState::Rattling => RATTLING,
            MeshState::Quiet => QUIET,
        }
    }

    fn legend(self) -> &'static str {
        match self {
            MeshState::Loaded => "loaded (teeth in contact, carrying torque)",
            MeshState::Rattling => "rattling (impacts across the backlash)",
            MeshState::Quiet => "quiet (unloaded, no impacts)",
        }
    }
}

const WIDTH_PX: u32 = 1400;
const ROW_H_PX: u32 = 46;
const LEGEND_H_PX: u32 = 50;

/// Size (width, height) in pixels of a rattle map with `n_meshes` rows.
pub fn rattle_map_size_px(n_meshes: usize) -> (u32, u32) {
    let n = u32::try_from(n_meshes).unwrap_or(1000).min(1000);
    (WIDTH_PX, (200 + n * ROW_H_PX).max(400))
}

/// One state per mesh per phase: `states[mesh][phase]`, each phase a cell spanning its
/// time window. Phases need not touch; gaps between them stay blank.
pub fn rattle_map_png(
    path: &Path,
    title: &str,
    mesh_names: &[&str],
    phases: &[TimeWindow],
    states: &[Vec<MeshState>],
) -> Result<(), PlotError> {
    if phases.is_empty() {
        return Err(PlotError::Empty {
            what: "shift phases".into(),
        });
    }
    check_windows(phases)?;
    check_rows(mesh_names, states, phases.len(), "phases")?;
    let cells = states
        .iter()
        .map(|row| {
            row.iter()
                .zip(phases)
                .map(|(&s, &(t0, t1, _))| (t0, t1, s))
                .collect()
        })
        .collect();
    let t_lo = phases.iter().map(|p| p.0).fold(f64::INFINITY, f64::min);
    let t_hi = phases.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max);
    render(path, title, mesh_names, cells, phases, (t_lo, t_hi))
}

/// A time-resolved map: `states[mesh][bin]` over the time bins between consecutive
/// `bin_edges_s` (strictly increasing, one more edge than bins), with `phases` marked and
/// named along the top.
pub fn rattle_timeline_png(
    path: &Path,
    title: &str,
    mesh_names: &[&str],
    bin_edges_s: &[f64],
    states: &[Vec<MeshState>],
    phases: &[TimeWindow],
) -> Result<(), PlotError> {
    if bin_edges_s.len() < 2 {
        return Err(PlotError::Empty {
            what: "time bins (need at least two edges)".into(),
        });
    }
    if let Some(w) = bin_edges_s
        .windows(2)
        .find(|w| !(w[0].is_finite() && w[1].is_finite() && w[0] < w[1]))
    {
        return Err(PlotError::Invalid(format!(
            "time bin edges must be finite and strictly increasing, found {} then {} s",
            w[0], w[1]
        )));
    }
    check_windows(phases)?;
    check_rows(mesh_names, states, bin_edges_s.len() - 1, "time bins")?;
    // Merge runs of one state into one cell: fewer shapes, no seams between bins.
    let cells = states
        .iter()
        .map(|row| {
            let mut merged: Vec<(f64, f64, MeshState)> = Vec::new();
            for (k, &s) in row.iter().enumerate() {
                let (t0, t1) = (bin_edges_s[k], bin_edges_s[k + 1]);
                match merged.last_mut() {
                    Some(last) if last.2 == s && last.1 == t0 => last.1 = t1,
                    _ => merged.push((t0, t1, s)),
                }
            }
            merged
        })
        .collect();
    let range = (bin_edges_s[0], bin_edges_s[bin_edges_s.len() - 1]);
    render(path, title, mesh_names, cells, phases, range)
}

fn check_rows(
    mesh_names: &[&str],
    states: &[Vec<MeshState>],
    n_columns: usize,
    columns: &str,
) -> Result<(), PlotError> {
    if mesh_names.is_empty() {
        return Err(PlotError::Empty {
            what: "mesh names".into(),
        });
    }
    if states.len() != mesh_names.len() {
        return Err(PlotError::LengthMismatch {
            what: "rattle states (one row per mesh)".into(),
            expected: mesh_names.len(),
            got: states.len(),
        });
    }
    for (name, row) in mesh_names.iter().zip(states) {
        if row.len() != n_columns {
            return Err(PlotError::LengthMismatch {
                what: format!("rattle states of mesh '{name}' (one per {columns})"),
                expected: n_columns,
                got: row.len(),
            });
        }
    }
    Ok(())
}

fn render(
    path: &Path,
    title: &str,
    mesh_names: &[&str],
    cells: Vec<Vec<(f64, f64, MeshState)>>,
    phases: &[TimeWindow],
    (t_lo, t_hi): (f64, f64),
) -> Result<(), PlotError> {
    let (t_lo, t_hi) = widen(t_lo, t_hi, 0.0)?;
    let n = mesh_names.len();
    let size = rattle_map_size_px(n);
    let e = draw_err(path);
    let root = white_canvas(path, size)?;
    let body = root.titled(title, (FONT, 26)).map_err(&e)?;
    let (map_area, legend_area) =
        body.split_vertically(body.dim_in_pixel().1.saturating_sub(LEGEND_H_PX));

    let mut chart = ChartBuilder::on(&map_area)
        .margin_left(15)
        .margin_right(25)
        .margin_top(50)
        .x_label_area_size(50)
        .y_label_area_size(110)
        .build_cartesian_2d(t_lo..t_hi, 0.0..n as f64)
        .map_err(&e)?;
    let mut mesh = chart.configure_mesh();
    mesh.x_desc("time [s]")
        .x_label_formatter(&|v| tick_label(*v))
        .disable_y_mesh()
        .y_labels(0);
    light_grid(&mut mesh, 16, 18).draw().map_err(&e)?;

    // Row 0 is at the top: the first mesh named is the first read.
    for (i, row) in cells.iter().enumerate() {
        let y1 = (n - i) as f64 - 0.08;
        let y0 = (n - i - 1) as f64 + 0.08;
        chart
            .draw_series(
                row.iter()
                    .map(|&(t0, t1, s)| Rectangle::new([(t0, y0), (t1, y1)], s.colour().filled())),
            )
            .map_err(&e)?;
    }
    for &(t0, t1, _) in phases {
        for t in [t0, t1] {
            if t > t_lo && t < t_hi {
                chart
                    .draw_series(DashedLineSeries::new(
                        [(t, 0.0), (t, n as f64)],
                        6,
                        4,
                        BLACK.mix(0.6).stroke_width(1),
                    ))
                    .map_err(&e)?;
            }
        }
    }

    let name_style =
        TextStyle::from((FONT, 17).into_font()).pos(Pos::new(HPos::Right, VPos::Center));
    for (i, name) in mesh_names.iter().enumerate() {
        let (x, y) = chart.backend_coord(&(t_lo, (n - i) as f64 - 0.5));
        root.draw(&Text::new(
            name.to_string(),
            (x - 10, y),
            name_style.clone(),
        ))
        .map_err(&e)?;
    }
    draw_phase_names(&root, &chart, phases, (t_lo, t_hi), n).map_err(&e)?;
    draw_legend(&legend_area).map_err(&e)?;
    root.present().map_err(&e)
}

/// Phase names centred over their windows above the map, staggered in two rows when
/// neighbours would overlap.
fn draw_phase_names<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    chart: &super::common::TimeChart<'_, DB>,
    phases: &[TimeWindow],
    (t_lo, t_hi): (f64, f64),
    n: usize,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let style = TextStyle::from((FONT, 16).into_font()).pos(Pos::new(HPos::Center, VPos::Bottom));
    let top_px = chart.backend_coord(&(t_lo, n as f64)).1;
    let mut row_right_px = [i32::MIN; 2];
    for &(t0, t1, label) in phases {
        let (a, b) = (t0.max(t_lo), t1.min(t_hi));
        if a >= b || label.is_empty() {
            continue;
        }
        let (w_px, _) = root.estimate_text_size(label, &style)?;
        let centre_px = chart.backend_coord(&(0.5 * (a + b), 0.0)).0;
        let left_px = centre_px - w_px as i32 / 2;
        let row = if left_px > row_right_px[0] + 8 {
            0
        } else if left_px > row_right_px[1] + 8 {
            1
        } else {
            usize::from(row_right_px[1] < row_right_px[0])
        };
        row_right_px[row] = centre_px + w_px as i32 / 2;
        let y_px = top_px - 6 - 22 * row as i32;
        root.draw(&Text::new(
            label.to_string(),
            (centre_px, y_px),
            style.clone(),
        ))?;
    }
    Ok(())
}

fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let style = TextStyle::from((FONT, 16).into_font()).pos(Pos::new(HPos::Left, VPos::Center));
    let states = [MeshState::Loaded, MeshState::Rattling, MeshState::Quiet];
    let widths: Vec<i32> = states
        .iter()
        .map(|s| {
            area.estimate_text_size(s.legend(), &style)
                .map(|(w, _)| w as i32)
        })
        .collect::<Result<_, _>>()?;
    let item_gap = 40;
    let total: i32 = widths.iter().map(|w| w + 30).sum::<i32>() + item_gap * 2;
    let (w_px, h_px) = area.dim_in_pixel();
    let mut x = ((w_px as i32 - total) / 2).max(10);
    let y = h_px as i32 / 2;
    for (s, w) in states.iter().zip(widths) {
        area.draw(&Rectangle::new(
            [(x, y - 9), (x + 22, y + 9)],
            s.colour().filled(),
        ))?;
        area.draw(&Rectangle::new(
            [(x, y - 9), (x + 22, y + 9)],
            BLACK.stroke_width(1),
        ))?;
        area.draw(&Text::new(s.legend(), (x + 30, y), style.clone()))?;
        x += w + 30 + item_gap;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plots::test_png::{count_near, decode, out_dir};
    use MeshState::{Loaded as L, Quiet as Q, Rattling as R};

    const MESHES: [&str; 8] = ["1st", "2nd", "3rd", "4th", "5th", "6th", "Wo–D", "We–D"];

    /// The paper's Figs. 4-7, phase by phase.
    fn paper_states() -> Vec<Vec<MeshState>> {
        vec![
            vec![L, L, L, Q], // 1st
            vec![Q, R, L, L], // 2nd
            vec![R, R, R, Q], // 3rd
            vec![Q, R, R, R], // 4th
            vec![R, R, R, Q], // 5th
            vec![Q, R, R, R], // 6th
            vec![L, L, L, Q], // Wo-D
            vec![R, L, L, L], // We-D
        ]
    }

    const PHASES: [TimeWindow; 4] = [
        (0.0, 2.0, "1st running"),
        (2.0, 2.3, "2nd pre-selected"),
        (2.3, 2.6, "Cl1/Cl2 crossing"),
        (2.6, 4.3, "2nd running"),
    ];

    #[test]
    fn phase_map_has_the_documented_size_and_shows_rattle() {
        let dir = out_dir();
        let path = dir.path().join("rattle_map.png");
        rattle_map_png(
            &path,
            "Rattle map, 1st -> 2nd",
            &MESHES,
            &PHASES,
            &paper_states(),
        )
        .expect("plot");
        let img = decode(&path);
        assert_eq!((img.width, img.height), rattle_map_size_px(MESHES.len()));
        let (r, g, b) = RATTLING_RGB;
        assert!(
            count_near(&img, [r, g, b], 4) > 5000,
            "rattling cells missing"
        );

        // The same map with no rattle anywhere shows the colour only in the legend.
        let none: Vec<Vec<MeshState>> = paper_states()
            .into_iter()
            .map(|row| {
                row.into_iter()
                    .map(|s| if s == R { Q } else { s })
                    .collect()
            })
            .collect();
        let quiet = dir.path().join("rattle_map_quiet.png");
        rattle_map_png(&quiet, "no rattle", &MESHES, &PHASES, &none).expect("plot");
        assert!(count_near(&decode(&quiet), [r, g, b], 4) < 600);
    }

    #[test]
    fn timeline_merges_bins_and_checks_edges() {
        let dir = out_dir();
        let path = dir.path().join("timeline.png");
        let edges: Vec<f64> = (0..=100).map(|k| k as f64 * 0.05).collect();
        let states: Vec<Vec<MeshState>> = (0..MESHES.len())
            .map(|m| {
                (0..100)
                    .map(|k| match (m + k / 7) % 3 {
                        0 => L,
                        1 => R,
                        _ => Q,
                    })
                    .collect()
            })
            .collect();
        rattle_timeline_png(&path, "timeline", &MESHES, &edges, &states, &PHASES).expect("plot");
        assert_eq!(decode(&path).height, rattle_map_size_px(MESHES.len()).1);

        let mut bad_edges = edges.clone();
        bad_edges[10] = bad_edges[9];
        assert!(matches!(
            rattle_timeline_png(&path, "", &MESHES, &bad_edges, &states, &PHASES),
            Err(PlotError::Invalid(_))
        ));
    }

    #[test]
    fn mismatched_shapes_are_clean_errors() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("bad.png");
        let states = paper_states();
        assert!(matches!(
            rattle_map_png(&path, "", &MESHES[..7], &PHASES, &states),
            Err(PlotError::LengthMismatch {
                expected: 7,
                got: 8,
                ..
            })
        ));
        assert!(matches!(
            rattle_map_png(&path, "", &MESHES, &PHASES[..3], &states),
            Err(PlotError::LengthMismatch {
                expected: 3,
                got: 4,
                ..
            })
        ));
        assert!(matches!(
            rattle_map_png(&path, "", &MESHES, &[], &states),
            Err(PlotError::Empty { .. })
        ));
        assert!(matches!(
            rattle_map_png(&path, "", &[], &PHASES, &[]),
            Err(PlotError::Empty { .. })
        ));
        assert!(!path.exists());
    }

    #[test]
    fn state_serialises_in_snake_case() {
        let json = serde_json::to_string(&[L, R, Q]).expect("json");
        assert_eq!(json, r#"["loaded","rattling","quiet"]"#);
    }
}
