//! `paper.md` and the console table, from the report's data.

use super::figures::Row;
use super::runs::{PaperRuns, Run};
use super::sensitivity::Sweep;
use super::timeline::{End, Timeline, TOLERANCE_S};
use super::SweepSize;
use std::fmt::Write as _;

/// A table cell: no line breaks, no column separators.
fn cell(s: &str) -> String {
    s.replace('|', "/").replace('\n', " ")
}

fn opt_s(v: Option<f64>) -> String {
    v.map_or("-".into(), |v| format!("{v:.2}"))
}

fn opt_off(v: Option<f64>) -> String {
    v.map_or("missing".into(), |v| format!("{v:+.2}"))
}

fn metric(v: Option<f64>) -> String {
    match v {
        None => "-".into(),
        Some(x) if x.fract() == 0.0 && x.abs() < 1e9 => format!("{x:.0}"),
        Some(x) if x != 0.0 && (x.abs() >= 1e4 || x.abs() < 1e-2) => format!("{x:.3e}"),
        Some(x) => format!("{x:.3}"),
    }
}

fn runs_section(md: &mut String, runs: &PaperRuns) {
    let _ = writeln!(md, "## Runs\n");
    let _ = writeln!(
        md,
        "| run | scenario | shifts | final gear | plots |\n|---|---|---|---|---|"
    );
    let line = |md: &mut String, what: &str, r: &Run| {
        let s = r.summary();
        let shifts: Vec<String> = s
            .shifts
            .iter()
            .map(|sh| {
                format!(
                    "{}-{} {:.2}-{:.2} s",
                    sh.from, sh.to, sh.t_start_s, sh.t_end_s
                )
            })
            .collect();
        let dir = format!("runs/{}", r.scenario.name);
        let _ = writeln!(
            md,
            "| {what} | `{}` | {} | {} | [speeds]({dir}/speeds.png), [relative motion]({dir}/relative_motion.png), [rattle map]({dir}/rattle_map.png), [g2]({dir}/scalogram_g2.png) [g3]({dir}/scalogram_g3.png) [g4]({dir}/scalogram_g4.png) |",
            r.scenario.name,
            cell(&shifts.join(", ")),
            s.final_gear
        );
    };
    line(md, "(a), reference calibration", &runs.a);
    line(md, "(b), reference calibration", &runs.b);
    line(md, "(a), paper-timeline calibration", &runs.timeline_a);
    line(md, "(b), paper-timeline calibration", &runs.timeline_b);
    line(md, "vehicle preset, 1st", &runs.vehicle_first);
    let _ = writeln!(
        md,
        "| Fig. 3 rig | `rig_fig3` | - | - | [relative motion](runs/rig_fig3/relative_motion.png), [speeds](runs/rig_fig3/speeds.png) |\n"
    );
}

fn rows_section(md: &mut String, rows: &[Row]) {
    let _ = writeln!(md, "## Figure by figure\n");
    let _ = writeln!(
        md,
        "| figure | what | paper | ours | difference | why it differs |\n|---|---|---|---|---|---|"
    );
    for r in rows {
        let why = if r.holds {
            cell(&r.why)
        } else {
            format!(
                "**REVIEW: this run gave another outcome than the one this was written for.** {}",
                cell(&r.why)
            )
        };
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} |",
            cell(&r.figure),
            cell(&r.what),
            cell(&r.paper),
            cell(&r.ours),
            cell(&r.difference),
            why
        );
    }
    let _ = writeln!(md);
}

fn timeline_section(md: &mut String, t: &Timeline) {
    let _ = writeln!(md, "## Timeline (Figs. 9-12)\n");
    let keys: Vec<String> = t.tuned.iter().map(|k| format!("`{}`", k.key)).collect();
    let _ = writeln!(
        md,
        "tuned: these TCU keys, to match the timeline: {} (`{}` against `{}`; the scenarios `runup_a_paper_timeline` and `runup_b_paper_timeline` are `runup_a` and `runup_b` with that calibration{}). The rows above use the reference calibration; only this section uses the tuned one. Tolerance: +/-{TOLERANCE_S} s.\n",
        keys.join(", "),
        t.timeline_file,
        t.reference_file,
        if t.scenario_differences.is_empty() {
            ", nothing else".to_string()
        } else {
            format!("; they also differ in {}", t.scenario_differences.join(", "))
        }
    );
    let _ = writeln!(md, "| key | reference | paper timeline |\n|---|---|---|");
    for k in &t.tuned {
        let _ = writeln!(
            md,
            "| `{}` | {} | {} |",
            k.key,
            cell(&k.reference),
            cell(&k.timeline)
        );
    }
    let _ = writeln!(
        md,
        "\n| strategy | event | paper (s) | source | reference calibration (s) | off | paper-timeline calibration (s) | off |\n|---|---|---|---|---|---|---|---|"
    );
    for e in &t.events {
        let which = match e.event.end {
            End::Start => "start",
            End::End => "end",
        };
        let _ = writeln!(
            md,
            "| ({}) | `{}` {which} | {:.2} | {} | {} | {} | {} | {} |",
            e.event.strategy,
            e.event.phase,
            e.event.paper_s,
            e.event.source,
            opt_s(e.reference_s),
            opt_off(e.reference_off_s()),
            opt_s(e.timeline_s),
            opt_off(e.timeline_off_s())
        );
    }
    let _ = writeln!(md);
}

fn sweep_section(md: &mut String, s: &Sweep) {
    let _ = writeln!(md, "### {}\n", s.title);
    let _ = writeln!(
        md,
        "Axes of `{}` ({}), on run-up (a); campaign report: [sweeps/{}/report.md](sweeps/{}/report.md). The paper states the sensitivity but gives no numbers for it.\n",
        s.campaign_file.file_name().map_or_else(String::new, |n| n.to_string_lossy().into_owned()),
        s.axis_paths.iter().map(|p| format!("`{p}`")).collect::<Vec<_>>().join(", "),
        s.name,
        s.name
    );
    let mut header: Vec<String> = s.axis_labels.clone();
    header.push("viscosity [Pa s]".into());
    header.push("status".into());
    header.push("shifts".into());
    header.extend(s.metric_names.iter().map(|m| format!("`{m}`")));
    let _ = writeln!(md, "| {} |", header.join(" | "));
    let _ = writeln!(md, "|{}", "---|".repeat(header.len()));
    for c in &s.cases {
        let mut cells: Vec<String> = c.values.iter().map(|v| format!("{v}")).collect();
        cells.push(metric(c.viscosity_pa_s));
        cells.push(if c.reason.is_empty() {
            c.status.as_str().to_string()
        } else {
            format!("{}: {}", c.status.as_str(), cell(&c.reason))
        });
        cells.push(c.shifts.to_string());
        cells.extend(c.metrics.iter().map(|v| metric(*v)));
        let _ = writeln!(md, "| {} |", cells.join(" | "));
    }
    let _ = writeln!(md);
}

/// The whole `paper.md`.
pub fn render(
    runs: &PaperRuns,
    rows: &[Row],
    timeline: &Timeline,
    sweeps: &[Sweep],
    size: SweepSize,
) -> String {
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# The paper, figure by figure\n\nBrancati, Pagano, Rocca, \"Dynamic Behaviour of an Automotive Dual Clutch Transmission during Gear Shift Maneuvers\" (Appl. Sci. 2023, 13, 4828) against dct-bench {} in lockstep. Written by `dct-bench paper` ({} sweeps); docs/paper.md says how each row is computed. Every comparison takes the same event with the same definition in both runs; nothing was tuned toward a figure except the calibration the *Timeline* section declares.\n",
        env!("CARGO_PKG_VERSION"),
        match size {
            SweepSize::Full => "full",
            SweepSize::Reduced => "reduced",
        }
    );
    rows_section(&mut md, rows);
    timeline_section(&mut md, timeline);
    let _ = writeln!(md, "## Sensitivities (section 8, the abstract)\n");
    for s in sweeps {
        sweep_section(&mut md, s);
    }
    runs_section(&mut md, runs);
    md
}

/// The rows as a plain-text table for the console.
pub fn console_table(rows: &[Row]) -> String {
    let mut out = String::new();
    for r in rows {
        let _ = writeln!(
            out,
            "{:<20} {}\n    paper: {}\n    ours:  {}\n    diff:  {}{}",
            r.figure,
            r.what,
            r.paper,
            r.ours,
            r.difference,
            if r.holds { "" } else { "   [REVIEW]" }
        );
    }
    out
}
