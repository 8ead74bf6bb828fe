//! Figs. 4-7: the rattle map of the 1-2 shift (section 6's rattling pairs per phase).

use super::figures::{
    need, owned, rattling, set_difference, set_text, sorted, Row, FIG4_RUNNING_1, FIG5_PRESELECT_2,
    FIG6_CROSSING_1_2, FIG7_RUNNING_2,
};
use super::runs::PaperRuns;
use crate::summary::{PhaseRecord, RunSummary};

/// Figs. 4-7: the rattle map of the 1-2 shift of run-up (a).
pub fn rows(runs: &PaperRuns) -> Result<Vec<Row>, String> {
    let s = runs.a.summary();
    let mut rows = vec![fig4_row(runs)?];
    rows.extend(fig5_rows(s)?);
    rows.extend(fig6_7_rows(s)?);
    Ok(rows)
}

/// Fig. 4, 1st running: the paper preset and the vehicle preset.
fn fig4_row(runs: &PaperRuns) -> Result<Row, String> {
    let s = runs.a.summary();
    let ours = rattling(s, "running 1")?;
    let vehicle = rattling(runs.vehicle_first.summary(), "running 1")?;
    let paper = owned(&FIG4_RUNNING_1);
    Ok(Row {
        figure: "Fig. 4".into(),
        what: "1st running: rattling pairs".into(),
        paper: set_text(&paper),
        ours: format!(
            "{} (run-up (a), `running 1`); vehicle preset in 1st: {}",
            set_text(&ours),
            set_text(&vehicle)
        ),
        difference: format!("paper preset: {}; vehicle preset: {}", set_difference(&paper, &ours), set_difference(&paper, &vehicle)),
        why: "The paper preset's D is the vehicle itself, rigid at 10 kg m^2: at full load in 1st its acceleration never reverses, so We (nothing on it but its mesh with D while 2nd is not engaged) rides on one flank. With half-shafts and tyres (dct_vehicle.toml) D is the light differential, follows the firing-order ripple, and We rattles: the paper's set.".into(),
        holds: ours == owned(&["g3", "g5"]) && vehicle == paper,
    })
}

/// Fig. 5, 2nd pre-selected: its rattling pairs, and whether it is the worst phase.
fn fig5_rows(s: &RunSummary) -> Result<Vec<Row>, String> {
    Ok(vec![preselect_row(s)?, worst_phase_row(s)?])
}

/// The phases of the 1-2 shift, in order.
const SHIFT_1_2_PHASES: [&str; 5] = [
    "running 1",
    "synchronising 2",
    "preselect 2",
    "crossing 1-2",
    "running 2",
];

/// A mesh's impacts per second in a phase and the share of its 20 ms windows with impacts
/// (0 for a mesh the phase has no figure of).
fn impacts_and_persistence(p: &PhaseRecord, mesh: &str) -> (f64, f64) {
    (
        p.impacts_per_s.get(mesh).copied().unwrap_or(0.0),
        p.rattle_persistence.get(mesh).copied().unwrap_or(0.0),
    )
}

/// Fig. 5's rattling pairs in `preselect 2`, with g4's and g6's impacts that stay below
/// the rattle threshold.
fn preselect_row(s: &RunSummary) -> Result<Row, String> {
    let pre = need(s, "preselect 2")?;
    let paper = owned(&FIG5_PRESELECT_2);
    let ours = sorted(&pre.rattling);
    let soft: Vec<String> = ["g4", "g6"]
        .iter()
        .map(|m| {
            let (per_s, persistence) = impacts_and_persistence(pre, m);
            format!(
                "{m} {per_s:.0} impacts/s in {:.0} % of the 20 ms windows",
                100.0 * persistence
            )
        })
        .collect();
    let g46_impact = ["g4", "g6"].iter().all(|m| {
        let (per_s, persistence) = impacts_and_persistence(pre, m);
        per_s > 100.0 && persistence > 0.9
    });
    Ok(Row {
        figure: "Fig. 5".into(),
        what: "2nd pre-selected (dog engaged, 1st running): rattling pairs".into(),
        paper: set_text(&paper),
        ours: format!(
            "{} (run-up (a), `preselect 2`, {:.3}-{:.3} s); {}",
            set_text(&ours),
            pre.t0_s,
            pre.t1_s,
            soft.join(", ")
        ),
        difference: set_difference(&paper, &ours),
        why: "g4 and g6 impact in nearly every 20 ms window but softer than the 1 mm/s mean impact speed that counts as rattle: Table A1's heavier We (2.94e-4 kg m^2 instead of Table A4's 1.37e-5, docs/model.md) drives the even shaft more smoothly. We rattles here, as the even shaft now loads it through g2.".into(),
        holds: ["g2", "g3", "g5", "we_d"].iter().all(|m| ours.iter().any(|o| o == m))
            && !ours.iter().any(|o| o == "g4" || o == "g6")
            && g46_impact,
    })
}

/// Fig. 5's claim that the pre-selection is the worst phase of the 1-2 shift: the phases
/// with the most rattling pairs, and the worst by impact power.
fn worst_phase_row(s: &RunSummary) -> Result<Row, String> {
    let worst = SHIFT_1_2_PHASES
        .iter()
        .map(|n| need(s, n).map(|p| (n.to_string(), p.rattling.len(), p.rattle_index_w)))
        .collect::<Result<Vec<_>, _>>()?;
    let max = worst.iter().map(|w| w.1).max().unwrap_or(0);
    let worst_names: Vec<String> = worst
        .iter()
        .filter(|w| w.1 == max)
        .map(|w| w.0.clone())
        .collect();
    let by_power = worst
        .iter()
        .max_by(|a, b| a.2.total_cmp(&b.2))
        .map_or("-".into(), |w| format!("{} {:.2} W", w.0, w.2));
    let pre_worst = worst_names.iter().any(|n| n == "preselect 2");
    Ok(Row {
        figure: "Fig. 5".into(),
        what: "the worst phase of the 1-2 shift (most rattling pairs)".into(),
        paper: "the pre-selection of 2nd (its unloaded gears on both shafts)".into(),
        ours: format!(
            "most pairs: {} ({max} each); per phase: {}; by impact power: {by_power}",
            worst_names.join(", "),
            worst
                .iter()
                .map(|w| format!("{} {} pairs {:.2} W", w.0, w.1, w.2))
                .collect::<Vec<_>>()
                .join(", ")
        ),
        difference: if pre_worst && worst_names.len() == 1 {
            "none".into()
        } else if pre_worst {
            format!("tied with {} other phase(s)", worst_names.len() - 1)
        } else {
            "another phase".into()
        },
        why: "Counted as the paper does (rattling pairs). `preselect 2` ties rather than leads because g4 and g6 impact there below the 1 mm/s that counts (row above): with them it would have 6 pairs. Weighed by impact power instead, the short `running 1` just before is the worst.".into(),
        holds: pre_worst
            && worst_names.len() > 1
            && max == 4
            && by_power.starts_with("running 1 "),
    })
}

/// Figs. 6-7: the crossing and 2nd running.
fn fig6_7_rows(s: &RunSummary) -> Result<Vec<Row>, String> {
    let mut rows = Vec::new();
    for (fig, what, name, paper) in [
        (
            "Fig. 6",
            "Cl1/Cl2 crossing: rattling pairs",
            "crossing 1-2",
            owned(&FIG6_CROSSING_1_2),
        ),
        (
            "Fig. 7",
            "2nd running, Cl2 engaged: rattling pairs",
            "running 2",
            owned(&FIG7_RUNNING_2),
        ),
    ] {
        let ours = rattling(s, name)?;
        rows.push(Row {
            figure: fig.into(),
            what: what.into(),
            paper: set_text(&paper),
            ours: format!("{} (run-up (a), `{name}`)", set_text(&ours)),
            difference: set_difference(&paper, &ours),
            why: "-".into(),
            holds: ours == paper,
        });
    }
    Ok(rows)
}
