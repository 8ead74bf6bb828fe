//! `results.csv` and `results.jsonl`: one row per case in case order, from the case files
//! alone, so a sharded campaign merged gives the same bytes as the unsharded run (apart from
//! the `wall_s` column).

use super::metrics::{self, CaseFacts};
use super::resolve::CampaignRecord;
use super::store::{write_atomic, CaseResult};
use std::fmt::Write as _;
use std::path::Path;

/// A CSV field: quoted when it holds a comma, a quote or a line break.
fn field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// A value as a cell: strings bare, numbers in their shortest exact form.
pub fn cell(v: &serde_json::Value) -> String {
    match v {
        serde_json::Value::String(s) => s.clone(),
        serde_json::Value::Null => String::new(),
        other => other.to_string(),
    }
}

/// A metric as a cell: empty when not applicable.
pub fn number(v: Option<f64>) -> String {
    // -0 reads as a sign where there is none (a tie-up of 0 N m).
    v.map(|x| format!("{}", if x == 0.0 { 0.0 } else { x }))
        .unwrap_or_default()
}

/// The metrics of a case (`None` for each when it gave no summary).
pub fn case_metrics(r: &CaseResult) -> Vec<(&'static str, Option<f64>)> {
    match &r.summary {
        Some(s) => metrics::values(&CaseFacts {
            summary: s,
            verdicts: &r.verdicts,
        }),
        None => metrics::METRICS.iter().map(|m| (m.name, None)).collect(),
    }
}

/// results.csv: case_id, scenario, the axes, status, the metrics, reason, wall_s.
pub fn csv(record: &CampaignRecord, cases: &[&CaseResult]) -> String {
    let mut out = String::new();
    let mut header = vec!["case_id".to_string(), "scenario".to_string()];
    header.extend(record.axes.iter().map(|a| a.path.clone()));
    header.push("status".into());
    header.extend(metrics::METRICS.iter().map(|m| m.name.to_string()));
    header.push("reason".into());
    header.push("wall_s".into());
    let _ = writeln!(
        out,
        "{}",
        header
            .iter()
            .map(|h| field(h))
            .collect::<Vec<_>>()
            .join(",")
    );
    for r in cases {
        let mut row = vec![r.id.clone(), r.scenario.display().to_string()];
        row.extend(r.values.iter().map(|(_, v)| cell(v)));
        row.push(r.status.as_str().into());
        row.extend(case_metrics(r).into_iter().map(|(_, v)| number(v)));
        row.push(r.reason.clone());
        row.push(format!("{:.3}", r.wall_s));
        let _ = writeln!(
            out,
            "{}",
            row.iter().map(|c| field(c)).collect::<Vec<_>>().join(",")
        );
    }
    out
}

/// results.jsonl: per case its id, axes, status, reason, metrics, verdicts and the whole
/// summary (phases with their rattle maps, shifts, meshes).
pub fn jsonl(cases: &[&CaseResult]) -> String {
    let mut out = String::new();
    for r in cases {
        let metrics: serde_json::Map<String, serde_json::Value> = case_metrics(r)
            .into_iter()
            .map(|(k, v)| {
                (
                    k.to_string(),
                    v.map_or(serde_json::Value::Null, serde_json::Value::from),
                )
            })
            .collect();
        let values: serde_json::Map<String, serde_json::Value> = r.values.iter().cloned().collect();
        let row = serde_json::json!({
            "case_id": r.id,
            "index": r.index,
            "scenario": r.scenario,
            "values": values,
            "status": r.status,
            "reason": r.reason,
            "metrics": metrics,
            "verdicts": r.verdicts,
            "summary": r.summary,
            "wall_s": r.wall_s,
        });
        let _ = writeln!(out, "{row}");
    }
    out
}

/// Writes both files into `dir` (atomically).
pub fn write(dir: &Path, record: &CampaignRecord, cases: &[&CaseResult]) -> std::io::Result<()> {
    write_atomic(&dir.join("results.csv"), csv(record, cases).as_bytes())?;
    write_atomic(&dir.join("results.jsonl"), jsonl(cases).as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_are_quoted_only_when_needed() {
        assert_eq!(field("plain"), "plain");
        assert_eq!(field("a, b"), "\"a, b\"");
        assert_eq!(field("say \"x\""), "\"say \"\"x\"\"\"");
        assert_eq!(cell(&serde_json::json!(0.3)), "0.3");
        assert_eq!(cell(&serde_json::json!("b")), "b");
        assert_eq!(number(None), "");
    }
}
