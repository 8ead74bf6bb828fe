//! What a campaign's results look like as a design: which axes vary, which is a strategy
//! axis, the metric of each case by name, and cases grouped for tables and plots.

use super::resolve::CampaignRecord;
use super::results::{case_metrics, cell};
use super::store::CaseResult;
use std::collections::BTreeMap;

/// One axis of the results: its path, label and distinct values in campaign order.
#[derive(Debug, Clone)]
pub struct AxisView {
    pub index: usize,
    pub path: String,
    pub label: String,
    pub values: Vec<serde_json::Value>,
    pub numeric: bool,
}

impl AxisView {
    pub fn position(&self, v: &serde_json::Value) -> Option<usize> {
        self.values.iter().position(|x| x == v)
    }

    pub fn names(&self) -> Vec<String> {
        self.values.iter().map(cell).collect()
    }

    /// x of value `v` on a plot: the number itself, or the category's position.
    pub fn x(&self, v: &serde_json::Value) -> f64 {
        if self.numeric {
            v.as_f64().unwrap_or(f64::NAN)
        } else {
            self.position(v).map_or(f64::NAN, |i| i as f64)
        }
    }

    pub fn is_strategy(&self) -> bool {
        self.path.ends_with("strategy")
    }
}

/// The results as a design.
pub struct Design<'a> {
    pub record: &'a CampaignRecord,
    pub cases: Vec<&'a CaseResult>,
    /// Axes with more than one value.
    pub varying: Vec<AxisView>,
    /// Several base scenarios (an implicit outer axis).
    pub many_scenarios: bool,
    metrics: BTreeMap<String, BTreeMap<&'static str, Option<f64>>>,
}

impl<'a> Design<'a> {
    pub fn new(record: &'a CampaignRecord, cases: Vec<&'a CaseResult>) -> Design<'a> {
        let varying = record
            .axes
            .iter()
            .enumerate()
            .filter_map(|(index, a)| {
                let mut values: Vec<serde_json::Value> = Vec::new();
                for v in &a.values {
                    if !values.contains(v) {
                        values.push(v.clone());
                    }
                }
                (values.len() > 1).then(|| AxisView {
                    index,
                    path: a.path.clone(),
                    label: a.label.clone(),
                    numeric: values.iter().all(|v| v.is_number()),
                    values,
                })
            })
            .collect();
        let metrics = cases
            .iter()
            .map(|c| (c.id.clone(), case_metrics(c).into_iter().collect()))
            .collect();
        Design {
            record,
            many_scenarios: record.scenarios.len() > 1,
            cases,
            varying,
            metrics,
        }
    }

    /// The value of metric `name` for `case` (None: not applicable or no result).
    pub fn metric(&self, case: &CaseResult, name: &str) -> Option<f64> {
        self.metrics
            .get(&case.id)
            .and_then(|m| m.get(name).copied().flatten())
    }

    /// The value of axis `index` in `case`.
    pub fn value<'c>(&self, case: &'c CaseResult, index: usize) -> Option<&'c serde_json::Value> {
        case.values.get(index).map(|(_, v)| v)
    }

    pub fn strategy_axis(&self) -> Option<&AxisView> {
        self.varying.iter().find(|a| a.is_strategy())
    }

    /// The scenario's file stem ("runup_a").
    pub fn scenario_name(case: &CaseResult) -> String {
        case.scenario
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default()
    }

    /// Cases grouped by everything but the axes in `except` (base scenario and the other
    /// axes' values), groups in case order.
    pub fn groups_without(&self, except: &[usize]) -> Vec<(String, Vec<&'a CaseResult>)> {
        let mut order: Vec<String> = Vec::new();
        let mut groups: BTreeMap<String, Vec<&'a CaseResult>> = BTreeMap::new();
        for c in &self.cases {
            let mut key: Vec<String> = Vec::new();
            if self.many_scenarios {
                key.push(Self::scenario_name(c));
            }
            for a in &self.varying {
                if !except.contains(&a.index) {
                    if let Some(v) = self.value(c, a.index) {
                        key.push(format!("{} = {}", a.label, cell(v)));
                    }
                }
            }
            let key = key.join(", ");
            if !groups.contains_key(&key) {
                order.push(key.clone());
            }
            groups.entry(key).or_default().push(c);
        }
        order
            .into_iter()
            .map(|k| {
                let v = groups.remove(&k).unwrap_or_default();
                (k, v)
            })
            .collect()
    }
}

/// A number for a table: four significant digits, no exponent within 1e-4..1e7.
pub fn fmt_num(v: Option<f64>) -> String {
    match v {
        None => "-".into(),
        Some(x) if !x.is_finite() => format!("{x}"),
        Some(0.0) => "0".into(),
        Some(x) if x.abs() >= 1e7 || x.abs() < 1e-4 => format!("{x:.3e}"),
        Some(x) => {
            let decimals = (3 - x.abs().log10().floor() as i32).max(0) as usize;
            let s = format!("{x:.decimals$}");
            if s.contains('.') {
                s.trim_end_matches('0').trim_end_matches('.').to_string()
            } else {
                s
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_are_short() {
        assert_eq!(fmt_num(Some(1234.567)), "1235");
        assert_eq!(fmt_num(Some(0.30000000000000004)), "0.3");
        assert_eq!(fmt_num(Some(0.012345)), "0.01235");
        assert_eq!(fmt_num(Some(2.5e-6)), "2.500e-6");
        assert_eq!(fmt_num(None), "-");
    }
}
