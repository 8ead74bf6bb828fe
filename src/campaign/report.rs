//! `report.md` and its PNGs: the campaign at a glance, the headline table and plots chosen
//! by the design (a strategy axis: (a) against (b) per case; one axis: metric against it;
//! two axes: a heatmap; more or sampled axes: scatter per axis; none: a table of cases),
//! the failed cases, and last the timing (the only part that differs between identical
//! runs).

use super::design::{fmt_num, AxisView, Design};
use super::results::cell;
use super::store::{write_atomic, CaseResult, CaseStatus};
use dct_report::plots::{self, XAxis};
use std::fmt::Write as _;
use std::path::Path;

/// Heading of the part of report.md that holds timings.
pub const TIMING_HEADING: &str = "## Timing";

/// How the results came about (the report's last section).
pub struct Timing {
    pub lines: Vec<String>,
}

/// Per-case table rows beyond which a table shows the best and the worst cases only.
const MAX_TABLE_ROWS: usize = 40;

struct Writer<'a, 'b> {
    d: &'b Design<'a>,
    dir: &'b Path,
    md: String,
    metrics: Vec<String>,
}

fn unit_of(metric: &str) -> &'static str {
    super::metrics::metric(metric).map_or("", |m| m.unit)
}

impl Writer<'_, '_> {
    fn line(&mut self, s: impl AsRef<str>) {
        self.md.push_str(s.as_ref());
        self.md.push('\n');
    }

    fn image(&mut self, file: &str, result: Result<(), plots::PlotError>) {
        match result {
            Ok(()) => self.line(format!("\n![{file}]({file})\n")),
            Err(e) => self.line(format!("\n(plot {file} not drawn: {e})\n")),
        }
    }

    fn case_values(&self, c: &CaseResult) -> String {
        let mut parts = Vec::new();
        if self.d.many_scenarios {
            parts.push(Design::scenario_name(c));
        }
        for a in &self.d.varying {
            if let Some(v) = self.d.value(c, a.index) {
                parts.push(format!("{} = {}", a.label, cell(v)));
            }
        }
        parts.join(", ")
    }

    fn table_header(&mut self, first: &[String]) {
        let mut cols: Vec<String> = first.to_vec();
        cols.extend(self.metrics.iter().map(|m| format!("{m} [{}]", unit_of(m))));
        self.line(format!("| {} |", cols.join(" | ")));
        self.line(format!("|{}", "---|".repeat(cols.len())));
    }

    /// One row per case: id, status, the varying values, the headline metrics.
    fn case_table(&mut self, cases: &[&CaseResult]) {
        let mut first = vec!["case".to_string(), "status".to_string()];
        if self.d.many_scenarios {
            first.push("scenario".into());
        }
        first.extend(self.d.varying.iter().map(|a| a.label.clone()));
        self.table_header(&first);
        for c in cases {
            let mut row = vec![c.id.clone(), c.status.as_str().to_string()];
            if self.d.many_scenarios {
                row.push(Design::scenario_name(c));
            }
            row.extend(
                self.d
                    .varying
                    .iter()
                    .map(|a| self.d.value(c, a.index).map(cell).unwrap_or_default()),
            );
            row.extend(self.metrics.iter().map(|m| fmt_num(self.d.metric(c, m))));
            self.line(format!("| {} |", row.join(" | ")));
        }
    }

    /// The per-case table, or with many cases the ten best and ten worst by the first metric.
    fn case_table_or_extremes(&mut self) {
        let cases = self.d.cases.clone();
        if cases.len() <= MAX_TABLE_ROWS {
            self.case_table(&cases);
            return;
        }
        let m = self.metrics[0].clone();
        let mut ranked: Vec<&CaseResult> = cases
            .iter()
            .copied()
            .filter(|c| self.d.metric(c, &m).is_some())
            .collect();
        ranked.sort_by(|a, b| {
            let (x, y) = (self.d.metric(a, &m), self.d.metric(b, &m));
            x.partial_cmp(&y)
                .unwrap_or(std::cmp::Ordering::Equal)
                .then(a.index.cmp(&b.index))
        });
        self.line(format!("The 10 cases with the lowest `{m}`:\n"));
        self.case_table(&ranked[..ranked.len().min(10)]);
        self.line(format!("\nThe 10 cases with the highest `{m}`:\n"));
        let tail: Vec<&CaseResult> = ranked.iter().rev().take(10).copied().collect();
        self.case_table(&tail);
        self.line("\nEvery case is in results.csv.");
    }

    /// Metric against one axis: a line per group of the other axes.
    fn against_axis(&mut self, axis: &AxisView, lines: bool) {
        let groups = self.d.groups_without(&[axis.index]);
        let names = axis.names();
        for m in self.metrics.clone() {
            let series: Vec<(&str, Vec<(f64, f64)>)> = groups
                .iter()
                .map(|(k, cases)| {
                    let pts = cases
                        .iter()
                        .filter_map(|c| {
                            self.d
                                .value(c, axis.index)
                                .map(|v| (axis.x(v), self.d.metric(c, &m).unwrap_or(f64::NAN)))
                        })
                        .collect();
                    (k.as_str(), pts)
                })
                .collect();
            let x = if axis.numeric {
                XAxis::Numeric(&axis.label)
            } else {
                XAxis::Categories(&axis.label, &names)
            };
            let file = format!("{}_vs_{}.png", m, slug(&axis.path));
            let r = plots::metric_png(
                &self.dir.join(&file),
                &format!("{m} against {}", axis.label),
                x,
                &format!("{m} [{}]", unit_of(&m)),
                &series,
                lines,
            );
            self.image(&file, r);
        }
    }

    /// Two axes: a pivot table and a heatmap per metric (per group of the others).
    fn two_axes(&mut self, rows: &AxisView, cols: &AxisView) {
        for (group, cases) in self.d.groups_without(&[rows.index, cols.index]) {
            for m in self.metrics.clone() {
                let mut grid = vec![vec![None; cols.values.len()]; rows.values.len()];
                for c in &cases {
                    let (Some(r), Some(k)) = (
                        self.d.value(c, rows.index).and_then(|v| rows.position(v)),
                        self.d.value(c, cols.index).and_then(|v| cols.position(v)),
                    ) else {
                        continue;
                    };
                    grid[r][k] = self.d.metric(c, &m);
                }
                let title = if group.is_empty() {
                    m.clone()
                } else {
                    format!("{m} ({group})")
                };
                self.line(format!(
                    "\n**{title}** [{}]: rows {}, columns {}\n",
                    unit_of(&m),
                    rows.label,
                    cols.label
                ));
                let head: Vec<String> =
                    std::iter::once(format!("{} \\ {}", rows.label, cols.label))
                        .chain(cols.names())
                        .collect();
                self.line(format!("| {} |", head.join(" | ")));
                self.line(format!("|{}", "---|".repeat(head.len())));
                for (r, name) in rows.names().iter().enumerate() {
                    let cells: Vec<String> = grid[r].iter().map(|v| fmt_num(*v)).collect();
                    self.line(format!("| {name} | {} |", cells.join(" | ")));
                }
                let file = if group.is_empty() {
                    format!("heatmap_{m}.png")
                } else {
                    format!("heatmap_{m}_{}.png", slug(&group))
                };
                let r = plots::heatmap_png(
                    &self.dir.join(&file),
                    &title,
                    (&cols.label, &cols.names()),
                    (&rows.label, &rows.names()),
                    &grid,
                    unit_of(&m),
                );
                self.image(&file, r);
            }
        }
    }

    /// A strategy axis: each pair of cases that differ only in the strategy.
    fn strategies(&mut self, axis: &AxisView) {
        let (a, b) = (cell(&axis.values[0]), cell(&axis.values[1]));
        let pairs: Vec<(String, &CaseResult, &CaseResult)> = self
            .d
            .groups_without(&[axis.index])
            .into_iter()
            .filter_map(|(k, cases)| {
                let pick = |s: &str| {
                    cases
                        .iter()
                        .copied()
                        .find(|c| self.d.value(c, axis.index).map(cell).as_deref() == Some(s))
                };
                Some((k, pick(&a)?, pick(&b)?))
            })
            .collect();
        let mut head = vec!["cases".to_string()];
        let others: Vec<&AxisView> = self
            .d
            .varying
            .iter()
            .filter(|x| x.index != axis.index)
            .collect();
        head.push(if others.is_empty() && !self.d.many_scenarios {
            "(one pair)".into()
        } else {
            "with".into()
        });
        for m in &self.metrics {
            head.extend([
                format!("{m} ({a})"),
                format!("{m} ({b})"),
                format!("({b}) - ({a})"),
            ]);
        }
        self.line(format!("| {} |", head.join(" | ")));
        self.line(format!("|{}", "---|".repeat(head.len())));
        for (k, ca, cb) in &pairs {
            let mut row = vec![format!("{} / {}", ca.id, cb.id), k.clone()];
            for m in &self.metrics {
                let (x, y) = (self.d.metric(ca, m), self.d.metric(cb, m));
                row.extend([
                    fmt_num(x),
                    fmt_num(y),
                    fmt_num(x.zip(y).map(|(x, y)| y - x)),
                ]);
            }
            self.line(format!("| {} |", row.join(" | ")));
        }
        for m in self.metrics.clone() {
            let pts: Vec<(f64, f64)> = pairs
                .iter()
                .map(|(_, ca, cb)| {
                    (
                        self.d.metric(ca, &m).unwrap_or(f64::NAN),
                        self.d.metric(cb, &m).unwrap_or(f64::NAN),
                    )
                })
                .collect();
            let file = format!("pairs_{m}.png");
            let r = plots::paired_png(
                &self.dir.join(&file),
                &format!("{m}: strategy ({a}) against ({b}), per case"),
                &format!("{m} with ({a}) [{}]", unit_of(&m)),
                &format!("{m} with ({b}) [{}]", unit_of(&m)),
                &pts,
            );
            self.image(&file, r);
        }
        if others.len() == 1 {
            let other = others[0];
            self.against_axis(other, true);
        }
    }

    fn headline(&mut self) {
        self.line("\n## Headline\n");
        let varying: Vec<AxisView> = self.d.varying.clone();
        let sampled = self.d.record.axes.len() != varying.len() || varying.len() > 2;
        if let Some(s) = self.d.strategy_axis().cloned() {
            self.strategies(&s);
        } else if varying.len() == 1 {
            self.case_table_or_extremes();
            self.against_axis(&varying[0], true);
        } else if varying.len() == 2 && !sampled {
            self.two_axes(&varying[0], &varying[1]);
        } else {
            self.case_table_or_extremes();
            let keep = std::mem::take(&mut self.metrics);
            self.metrics = keep[..1].to_vec();
            for a in &varying {
                self.against_axis(a, false);
            }
            self.metrics = keep;
        }
    }

    fn failures(&mut self) {
        let bad: Vec<&CaseResult> = self
            .d
            .cases
            .iter()
            .copied()
            .filter(|c| c.status != CaseStatus::Pass)
            .collect();
        self.line("\n## Cases that failed or gave no result\n");
        if bad.is_empty() {
            self.line("None: every case ran and passed its criteria (skipped criteria are counted in `verdicts_skipped`).");
            return;
        }
        self.line("| case | with | status | reason |\n|---|---|---|---|");
        for c in bad {
            let mut reason: String = c.reason.replace('|', "/").replace('\n', " ");
            if reason.chars().count() > 300 {
                reason = reason.chars().take(300).collect::<String>() + "...";
            }
            let with = self.case_values(c);
            self.line(format!(
                "| {} | {with} | {} | {reason} |",
                c.id,
                c.status.as_str()
            ));
        }
    }
}

/// A file-name-safe form of `s`.
fn slug(s: &str) -> String {
    let t: String = s
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect();
    t.trim_matches('_').to_string()
}

fn overview(w: &mut Writer, shard: Option<&str>) {
    let r = w.d.record;
    let count = |s: CaseStatus| w.d.cases.iter().filter(|c| c.status == s).count();
    let (p, f, e) = (
        count(CaseStatus::Pass),
        count(CaseStatus::Fail),
        count(CaseStatus::Error),
    );
    w.line(format!("# Campaign `{}`\n", r.name));
    if !r.description.is_empty() {
        w.line(format!("{}\n", r.description));
    }
    w.line("| | |\n|---|---|");
    w.line(format!(
        "| cases | {} of {} present: {p} pass, {f} fail, {e} error |",
        w.d.cases.len(),
        r.cases.len()
    ));
    if let Some(s) = shard {
        w.line(format!("| shard | {s} |"));
    }
    w.line(format!("| campaign hash | `{}` |", r.hash));
    w.line(format!("| seed | {} |", r.seed));
    let bases: Vec<String> = r
        .scenarios
        .iter()
        .map(|s| format!("`{}`", s.display()))
        .collect();
    w.line(format!("| base scenarios | {} |", bases.join(", ")));
    if !r.set.is_empty() {
        let set: Vec<String> = r
            .set
            .iter()
            .map(|(k, v)| format!("`{k}` = {}", cell(v)))
            .collect();
        w.line(format!("| in every case | {} |", set.join(", ")));
    }
    w.line(format!(
        "| design | {} |",
        if r.zip { "zipped" } else { "grid" }
    ));
    if !r.axes.is_empty() {
        w.line("\n## Axes\n\n| axis | path | values |\n|---|---|---|");
        for a in &r.axes {
            let mut v: Vec<String> = a.values.iter().map(cell).collect();
            if v.len() > 12 {
                let n = v.len();
                v.truncate(6);
                v.push(format!("... ({n} values)"));
            }
            w.line(format!("| {} | `{}` | {} |", a.label, a.path, v.join(", ")));
        }
    }
}

/// Writes report.md (and its PNGs) into `dir`.
pub fn write(
    dir: &Path,
    design: &Design,
    shard: Option<&str>,
    timing: &Timing,
) -> anyhow::Result<()> {
    let mut w = Writer {
        d: design,
        dir,
        md: String::new(),
        metrics: design.record.metrics.clone(),
    };
    overview(&mut w, shard);
    if !design.cases.is_empty() {
        w.headline();
    }
    w.failures();
    let _ = write!(w.md, "\n{TIMING_HEADING}\n\n");
    for l in &timing.lines {
        w.line(format!("- {l}"));
    }
    write_atomic(&dir.join("report.md"), w.md.as_bytes())?;
    Ok(())
}
