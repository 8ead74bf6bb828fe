//! The report's rows, one per figure or claim of the paper: its statement or number, ours,
//! the difference, and why it differs. Each row's `why` was written for one outcome of our
//! runs; `holds` says whether this run gave that outcome (the test asserts it for every row,
//! so that a model or calibration change that moves a result makes the explanation reviewed,
//! never silently wrong).

use super::events::{
    mean_scalogram_magnitude_um, phase, ridge_against_mesh_frequency, speed_band_rms,
    third_preselection,
};
use super::runs::{PaperRuns, Run};
use super::timeline::{Timeline, TOLERANCE_S};
use crate::summary::{PhaseRecord, RunSummary};
use dct_model::driveline::{CL1, CL2};
use dct_scenario::PlantSpec;

/// One row of the report.
#[derive(Debug, Clone)]
pub struct Row {
    pub figure: String,
    pub what: String,
    pub paper: String,
    pub ours: String,
    pub difference: String,
    pub why: String,
    /// This run gave the outcome `why` explains.
    pub holds: bool,
}

/// The paper's rattling pairs in the phases of Figs. 4-7 (section 6 text).
pub const FIG4_RUNNING_1: [&str; 3] = ["g3", "g5", "we_d"];
pub const FIG5_PRESELECT_2: [&str; 5] = ["g2", "g3", "g4", "g5", "g6"];
pub const FIG6_CROSSING_1_2: [&str; 4] = ["g3", "g4", "g5", "g6"];
pub const FIG7_RUNNING_2: [&str; 2] = ["g4", "g6"];
/// "The reduction compared to the previous case history is of about 40 %" (section 7.2).
pub const PAPER_REDUCTION: f64 = 0.40;
/// Fig. 13's example: gear 2 between 2 and 2.6 s, 500 rpm x 19 teeth, "about 160 Hz".
pub const FIG13_SHAFT_RPM: f64 = 500.0;
pub const FIG13_MESH_HZ: f64 = 160.0;

pub(super) fn sorted(v: &[String]) -> Vec<String> {
    let mut v = v.to_vec();
    v.sort();
    v
}

pub(super) fn set_text(v: &[String]) -> String {
    if v.is_empty() {
        "none".into()
    } else {
        v.join(" ")
    }
}

pub(super) fn owned(v: &[&str]) -> Vec<String> {
    let mut v: Vec<String> = v.iter().map(|s| s.to_string()).collect();
    v.sort();
    v
}

/// "missing we_d; extra g2" between the paper's set and ours.
pub(super) fn set_difference(paper: &[String], ours: &[String]) -> String {
    let missing: Vec<String> = paper
        .iter()
        .filter(|m| !ours.contains(m))
        .cloned()
        .collect();
    let extra: Vec<String> = ours
        .iter()
        .filter(|m| !paper.contains(m))
        .cloned()
        .collect();
    match (missing.is_empty(), extra.is_empty()) {
        (true, true) => "none".into(),
        (false, true) => format!("we lack {}", missing.join(" ")),
        (true, false) => format!("we add {}", extra.join(" ")),
        (false, false) => format!("we lack {}; we add {}", missing.join(" "), extra.join(" ")),
    }
}

pub(super) fn rattling(s: &RunSummary, name: &str) -> Result<Vec<String>, String> {
    phase(s, name)
        .map(|p| sorted(&p.rattling))
        .ok_or_else(|| format!("{}: no phase `{name}`", s.scenario))
}

pub(super) fn need<'a>(s: &'a RunSummary, name: &str) -> Result<&'a PhaseRecord, String> {
    phase(s, name).ok_or_else(|| format!("{}: no phase `{name}`", s.scenario))
}

/// Band RMS of a shaft's speed over a phase (the band of the scenario's `[quality]`).
fn phase_shaft_rms(r: &Run, name: &str, body: usize) -> Result<f64, String> {
    let p = need(r.summary(), name)?;
    let rec = &r.run.recording;
    let k0 = rec.t_s.iter().position(|&t| t > p.t0_s).unwrap_or(0);
    let k1 = rec.t_s.iter().rposition(|&t| t <= p.t1_s).unwrap_or(0);
    Ok(speed_band_rms(
        rec,
        k0..k1.max(k0) + 1,
        body,
        r.scenario.quality.oscillation_band_hz,
        r.scenario.tick_s(),
    ))
}

/// Figs. 9-10: the timeline and the shaft-speed fluctuations.
fn speed_rows(runs: &PaperRuns, timeline: &Timeline) -> Result<Vec<Row>, String> {
    Ok(vec![
        timeline_row(runs, timeline)?,
        fig9_row(runs)?,
        fig10_row(runs)?,
        reduction_row(runs)?,
    ])
}

/// Figs. 9-12's instants: how far the reference and the paper-timeline calibrations are off.
fn timeline_row(runs: &PaperRuns, timeline: &Timeline) -> Result<Row, String> {
    let worst_ref = timeline.worst_reference_off_s();
    let worst_tuned = timeline.worst_timeline_off_s();
    let fmt = |v: Option<f64>| v.map_or("an event missing".into(), |v| format!("{v:.2} s"));
    let PlantSpec::DriveLine { tcu, .. } = &runs.a.scenario.plant else {
        return Err("run-up (a) is not a driveline scenario".into());
    };
    let launch_rpm = tcu.launch_engine_speed_rpm;
    let upshift_rpm = tcu
        .upshift_rpm_full_pedal
        .first()
        .copied()
        .unwrap_or(f64::NAN);
    Ok(Row {
        figure: "Figs. 9-12".into(),
        what: "timeline: synchronisations and crossings (12 instants, section *Timeline*)".into(),
        paper: "2nd synchronised at 2 s, crossings 2.3-2.6, 4.6-4.9, 8.0-8.3 s, 3rd pre-selected at 4.3 s, 4th at 7.7 s".into(),
        ours: format!(
            "reference calibration: worst {} off; paper-timeline calibration: worst {} off",
            fmt(worst_ref),
            fmt(worst_tuned)
        ),
        difference: format!("reference {}, tuned {}", fmt(worst_ref), fmt(worst_tuned)),
        why: format!(
            "The reference calibration launches at {launch_rpm:.0} rpm and upshifts 1-2 at {upshift_rpm:.0} rpm at full pedal; the paper gives neither. {} was tuned to the paper's instants (keys listed under *Timeline*); every tuned instant is within {TOLERANCE_S} s.",
            timeline.timeline_file
        ),
        holds: worst_tuned.is_some_and(|w| w <= TOLERANCE_S)
            && worst_ref.is_some_and(|w| w > TOLERANCE_S),
    })
}

/// Fig. 9: run-up (a)'s even shaft across the phases of the 1-2 shift.
fn fig9_row(runs: &PaperRuns) -> Result<Row, String> {
    let a = &runs.a;
    let (run1, sync2, cross, run2) = (
        phase_shaft_rms(a, "running 1", CL2)?,
        phase_shaft_rms(a, "synchronising 2", CL2)?,
        phase_shaft_rms(a, "crossing 1-2", CL2)?,
        phase_shaft_rms(a, "running 2", CL2)?,
    );
    Ok(Row {
        figure: "Fig. 9".into(),
        what: "(a) even shaft: fluctuation rises when 2nd's synchronisation starts, Cl2's engagement reduces it".into(),
        paper: "a sudden increase at 2 s (green box), then reduced in the torque phase (no figure)".into(),
        ours: format!(
            "even-shaft band RMS: running 1 {run1:.3}, synchronising 2 {sync2:.3}, crossing 1-2 {cross:.3}, running 2 {run2:.3} rad/s"
        ),
        difference: format!(
            "rise: as the paper; crossing x{:.2} the synchronisation's, not lower",
            cross / sync2.max(1e-12)
        ),
        why: "The even shaft is at rest before (open clutch without drag in the paper preset), so the synchronisation starts its fluctuation. Once Cl2 carries torque the even shaft takes the engine's firing pulses (the loaded shaft fluctuates most here: `running 2`), so the crossing rises further. The paper's synchroniser is its eq. 20 spring-damper from the first instant, which swings the even shaft harder than this model's cone (docs/model.md): against that swing its crossing looks calmer.".into(),
        holds: sync2 > 2.0 * run1 && cross > sync2 && run2 > cross,
    })
}

/// Fig. 10: run-up (b)'s 1-2 crossing against (a)'s, and the even shaft just before it.
fn fig10_row(runs: &PaperRuns) -> Result<Row, String> {
    let both = |r: &Run, name: &str| -> Result<f64, String> {
        Ok(phase_shaft_rms(r, name, CL1)? + phase_shaft_rms(r, name, CL2)?)
    };
    let (ca, cb) = (
        both(&runs.a, "crossing 1-2")?,
        both(&runs.b, "crossing 1-2")?,
    );
    let (before_a, before_b) = (
        phase_shaft_rms(&runs.a, "preselect 2", CL2)?,
        phase_shaft_rms(&runs.b, "running 1", CL2)?,
    );
    let ratio = cb / ca.max(1e-12);
    Ok(Row {
        figure: "Fig. 10".into(),
        what: "(b) the 1-2 engagement without large fluctuations of the two shafts".into(),
        paper: "not accompanied by large fluctuations (no figure)".into(),
        ours: format!(
            "odd + even band RMS in `crossing 1-2`: (a) {ca:.3}, (b) {cb:.3} rad/s; even shaft just before it: (a) `preselect 2` {before_a:.3}, (b) `running 1` {before_b:.3} rad/s"
        ),
        difference: format!(
            "crossing (b)/(a) = {ratio:.2}; before it (b)/(a) = {:.2}",
            before_b / before_a.max(1e-12)
        ),
        why: "Both crossings start with 2nd engaged and run the same clutch ramps: their fluctuation is the engine's pulses reaching the even shaft through Cl2, alike in both. What (b) removes is the synchronisation's swing just before (2nd engaged since the start): lower there, as the paper says.".into(),
        holds: (0.8..1.25).contains(&ratio) && before_b < before_a,
    })
}

/// Section 7.2's ~40 %: the odd shaft's speed fluctuation in the 3rd-gear pre-selection.
fn reduction_row(runs: &PaperRuns) -> Result<Row, String> {
    let mut v = Vec::new();
    for r in [&runs.a, &runs.b] {
        let rec = &r.run.recording;
        let ticks = third_preselection(rec)
            .ok_or_else(|| format!("{}: 3rd never engaged", r.scenario.name))?;
        let (t0, t1) = (rec.t_s[ticks.start], rec.t_s[ticks.end]);
        let rms = speed_band_rms(
            rec,
            ticks,
            CL1,
            r.scenario.quality.oscillation_band_hz,
            r.scenario.tick_s(),
        );
        v.push((rms, t0, t1));
    }
    let ratio = v[1].0 / v[0].0.max(1e-12);
    Ok(Row {
        figure: "Fig. 10, section 7.2".into(),
        what: "(b) against (a): odd-shaft speed fluctuation in the 3rd-gear pre-selection".into(),
        paper: format!("reduced by about {:.0} % ((b)/(a) = {:.2})", 100.0 * PAPER_REDUCTION, 1.0 - PAPER_REDUCTION),
        ours: format!(
            "(a) {:.3} rad/s ({:.2}-{:.2} s), (b) {:.3} rad/s ({:.2}-{:.2} s): (b)/(a) = {ratio:.2}, reduced by {:.0} %",
            v[0].0, v[0].1, v[0].2, v[1].0, v[1].1, v[1].2, 100.0 * (1.0 - ratio)
        ),
        difference: format!("{:.0} points less reduction", 100.0 * (PAPER_REDUCTION - (1.0 - ratio))),
        why: "Same event in both runs (odd fork leaving neutral or 1st to 3rd's dog engaging), same zero-phase 20-250 Hz band RMS; nothing tuned. The direction holds, the size does not: the paper defines neither its fluctuation figure (band, window) nor when in the 1-2 engagement (b)'s pre-selection starts.".into(),
        holds: ratio < 1.0 && ratio > 1.0 - PAPER_REDUCTION / 2.0,
    })
}

/// The phase with the most rattle energy.
fn top_phase(s: &RunSummary) -> String {
    s.phases
        .iter()
        .max_by(|a, b| a.rattle_energy_j().total_cmp(&b.rattle_energy_j()))
        .map_or("-".into(), |p| {
            format!("{} {:.2} J", p.name, p.rattle_energy_j())
        })
}

/// Figs. 11-12: relative motion.
fn relative_motion_rows(runs: &PaperRuns) -> Result<Vec<Row>, String> {
    let PlantSpec::DriveLine { params, .. } = &runs.a.scenario.plant else {
        return Err("run-up (a) is not a driveline scenario".into());
    };
    let b_um = params.mesh.half_backlash_m * 1e6;
    let (ea, eb) = (
        runs.a.summary().rattle_energy_j(),
        runs.b.summary().rattle_energy_j(),
    );
    Ok(vec![
        Row {
            figure: "Figs. 11-12".into(),
            what: "half circumferential backlash (the band in the plots)".into(),
            paper: "40 um (-40e-6 to +40e-6 m)".into(),
            ours: format!("{b_um:.0} um"),
            difference: format!("{:.1} um", b_um - 40.0),
            why: "-".into(),
            holds: (b_um - 40.0).abs() < 1e-9,
        },
        Row {
            figure: "Figs. 11-12".into(),
            what: "(b) against (a) over the whole 10 s run-up: rattle of the unloaded pairs".into(),
            paper: "(b): a significant reduction of the teeth's oscillations (no figure)".into(),
            ours: format!(
                "rattle impact energy (a) {ea:.2} J, (b) {eb:.2} J; most in (a) {}, (b) {}",
                top_phase(runs.a.summary()),
                top_phase(runs.b.summary())
            ),
            difference: format!("(b)/(a) = {:.2}", eb / ea.max(1e-12)),
            why: format!("Most of the energy is in the running phases, and there (b) holds the next gear engaged on the idle shaft, which the output then drives through it: {}. That outweighs the shorter pre-selections (b) saves. With Table A4's light We, (a)'s `preselect 4` dominated (32 J against 6 J; docs/model.md).", idle_shaft_text(runs)?),
            holds: (0.5..=2.0).contains(&(eb / ea.max(1e-12))) && idle_shaft_rattles_more(runs)?,
        },
    ])
}

/// The running phases in which (b)'s idle shaft has the next gear engaged.
const RUNNING_WITH_NEXT_GEAR: [&str; 2] = ["running 2", "running 3"];

/// (b) rattles with more impact energy than (a) in each running phase with the next gear
/// engaged. The energy, not the count of rattling pairs: a 1e-12 change of the initial engine
/// speed moves (b)'s `running 3` between 2 and 5 rattling pairs (docs/paper.md), while its
/// rattle energy stays above (a)'s in every such run.
fn idle_shaft_rattles_more(runs: &PaperRuns) -> Result<bool, String> {
    RUNNING_WITH_NEXT_GEAR.iter().try_fold(true, |ok, name| {
        Ok(ok
            && need(runs.b.summary(), name)?.rattle_energy_j()
                > need(runs.a.summary(), name)?.rattle_energy_j())
    })
}

/// "`running 2` (a) 0.41 J, rattling g4 g6; (b) 0.89 J, rattling g1 g3 ...; `running 3` ..."
fn idle_shaft_text(runs: &PaperRuns) -> Result<String, String> {
    let side = |s: &RunSummary, name: &str| -> Result<String, String> {
        Ok(format!(
            "{:.2} J, rattling {}",
            need(s, name)?.rattle_energy_j(),
            set_text(&rattling(s, name)?)
        ))
    };
    let parts = RUNNING_WITH_NEXT_GEAR
        .iter()
        .map(|name| {
            Ok(format!(
                "`{name}` (a) {}; (b) {}",
                side(runs.a.summary(), name)?,
                side(runs.b.summary(), name)?
            ))
        })
        .collect::<Result<Vec<_>, String>>()?;
    Ok(parts.join("; "))
}

/// Figs. 13-15: wavelet scalograms.
fn wavelet_rows(runs: &PaperRuns) -> Result<Vec<Row>, String> {
    let a = &runs.a;
    let PlantSpec::DriveLine { params, .. } = &a.scenario.plant else {
        return Err("run-up (a) is not a driveline scenario".into());
    };
    let s = a.summary();
    let (t0, t1) = (
        need(s, "synchronising 2")?.t0_s,
        need(s, "inertia 1-2")?.t1_s,
    );
    let teeth = f64::from(params.gears[1].pinion_teeth);
    let c = ridge_against_mesh_frequency(&a.run, a.scenario.rate_hz, 2, teeth, t0, t1)?;
    let mut rows = vec![Row {
        figure: "Fig. 13".into(),
        what: "gear 2's rattle frequency in the 1-2 shift = shaft speed x 19 teeth".into(),
        paper: format!("about {FIG13_MESH_HZ:.0} Hz ({FIG13_SHAFT_RPM:.0} rpm x 19), 2-2.6 s"),
        ours: format!(
            "ridge within one {:.1} % bin of 19 x shaft speed at {} of {} instants checked ({} skipped: an engine order near it); mean shaft {:.0} rpm, mesh {:.0} Hz, {t0:.2}-{t1:.2} s",
            100.0 * c.bin, c.within, c.checked, c.skipped, c.mean_shaft_rpm, c.mean_mesh_hz
        ),
        difference: format!("mesh frequency {:+.0} Hz (the shaft's speed), event {:+.2} s", c.mean_mesh_hz - FIG13_MESH_HZ, t0 - 2.0),
        why: "The relation holds; the figures differ because the even shaft is synchronised from rest up to 2nd's speed (about 2200 rpm at 4000 rpm engine) and the mean over the shift is taken; the paper's 500 rpm is one instant of that ramp. The reference TCU shifts earlier than the paper (*Timeline*).".into(),
        holds: c.checked >= 20
            && c.within as f64 >= 0.9 * c.checked as f64
            && c.mean_shaft_rpm > FIG13_SHAFT_RPM,
    }];
    let end = a.summary().duration_s.min(runs.b.summary().duration_s);
    let mut ratios = Vec::new();
    for g in [2usize, 3, 4] {
        let ma = mean_scalogram_magnitude_um(&a.run.recording, a.scenario.rate_hz, g, 0.0, end)?;
        let mb = mean_scalogram_magnitude_um(
            &runs.b.run.recording,
            runs.b.scenario.rate_hz,
            g,
            0.0,
            end,
        )?;
        ratios.push((g, ma, mb, mb / ma.max(1e-12)));
    }
    let text = ratios
        .iter()
        .map(|(g, ma, mb, r)| format!("g{g} (a) {ma:.3}, (b) {mb:.3} um: (b)/(a) {r:.2}"))
        .collect::<Vec<_>>()
        .join("; ");
    let r = |g: usize| ratios.iter().find(|x| x.0 == g).map_or(1.0, |x| x.3);
    rows.push(Row {
        figure: "Figs. 13-15".into(),
        what: "(b) against (a): wavelet amplitude of gears 2, 3, 4 over the run-up".into(),
        paper: "gears 2 and 3 clearly reduced in (b); gear 4 barely (no figure)".into(),
        ours: format!("mean Morlet magnitude 50-3000 Hz, 0-{end:.0} s: {text}"),
        difference: format!("g2 {:+.0} %, g3 {:+.0} %, g4 {:+.0} %", 100.0 * (r(2) - 1.0), 100.0 * (r(3) - 1.0), 100.0 * (r(4) - 1.0)),
        why: format!("Same transform and window in both runs. As for Figs. 11-12: in the running phases (b) holds the next gear engaged on the idle shaft and its gears move more ({}), which outweighs the pre-selections (b) saves.", idle_shaft_text(runs)?),
        holds: r(2) > 0.8 && r(3) > 0.8 && idle_shaft_rattles_more(runs)?,
    });
    Ok(rows)
}

/// Fig. 3, the single-pair rig (the model's calibration check).
fn rig_row(rig: &RunSummary) -> Row {
    let g1 = rig.meshes.get("g1");
    let impacts = g1.map_or(0, |m| m.impacts);
    let speed = g1.map_or(0.0, |m| m.mean_impact_speed_m_s);
    Row {
        figure: "Fig. 3".into(),
        what: "rig: unloaded 1st-gear pair, 600 +/- 100 rpm at 4 Hz".into(),
        paper: "bilateral rattle, numerical matching experimental (no figure)".into(),
        ours: format!(
            "{impacts} impacts, mean impact speed {:.2} mm/s, over {:?} s",
            speed * 1e3,
            rig.stats_window_s.unwrap_or([0.0, 0.0])
        ),
        difference: "not comparable as a number: the paper gives only the time histories".into(),
        why: "-".into(),
        holds: impacts > 0,
    }
}

/// The oil's effect (section 4: "the benefit effect of lubricant in reducing the gear rattle
/// phenomenon"; section 8: "the optimal lubrication conditions"), from the lubrication sweep:
/// rattle energy of run-up (a) per film semi-length and oil temperature.
pub fn lubrication_row(sweep: &super::sensitivity::Sweep) -> Row {
    let energy = |c: &super::sensitivity::SweepCase| c.metrics.first().copied().flatten();
    let mut lengths: Vec<f64> = sweep
        .cases
        .iter()
        .filter_map(|c| c.values.first().copied())
        .collect();
    let mut temps: Vec<f64> = sweep
        .cases
        .iter()
        .filter_map(|c| c.values.get(1).copied())
        .collect();
    for v in [&mut lengths, &mut temps] {
        v.sort_by(f64::total_cmp);
        v.dedup();
    }
    let at = |a: f64, t: f64| sweep.case(&[a, t]).and_then(energy);
    let (full, starved) = (lengths.last().copied(), lengths.first().copied());
    let mut starved_worse = !temps.is_empty();
    let mut colder_quieter = temps.len() > 1;
    let mut cells = Vec::new();
    for &t in &temps {
        let (f, s) = (full.and_then(|a| at(a, t)), starved.and_then(|a| at(a, t)));
        starved_worse &= matches!((f, s), (Some(f), Some(s)) if s > f);
        cells.push(format!(
            "{t} degC: full {} J, starved {} J",
            f.map_or("-".into(), |v| format!("{v:.2}")),
            s.map_or("-".into(), |v| format!("{v:.2}"))
        ));
    }
    for &a in &lengths {
        let e: Vec<Option<f64>> = temps.iter().map(|&t| at(a, t)).collect();
        colder_quieter &= e
            .windows(2)
            .all(|w| matches!((w[0], w[1]), (Some(c), Some(h)) if c < h));
    }
    Row {
        figure: "Sections 4, 8".into(),
        what: "lubrication: rattle energy of run-up (a), full vs starved meatus, by oil temperature".into(),
        paper: "the oil between the teeth reduces rattle; full meatus at 0.02 Pa s in the run-ups (no figure)".into(),
        ours: cells.join("; "),
        difference: "-".into(),
        why: "As the paper: a starved film (a = 0.25 mm) rattles more than the full meatus, and colder, more viscous oil less; the sweep's table has the figures.".into(),
        holds: starved_worse && colder_quieter,
    }
}

/// Every row, in figure order.
pub fn rows(runs: &PaperRuns, timeline: &Timeline) -> anyhow::Result<Vec<Row>> {
    let mut rows = vec![rig_row(&runs.rig)];
    rows.extend(super::rattle_rows::rows(runs).map_err(anyhow::Error::msg)?);
    rows.extend(speed_rows(runs, timeline).map_err(anyhow::Error::msg)?);
    rows.extend(relative_motion_rows(runs).map_err(anyhow::Error::msg)?);
    rows.extend(wavelet_rows(runs).map_err(anyhow::Error::msg)?);
    Ok(rows)
}
