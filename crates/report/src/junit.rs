//! JUnit XML verdicts, in the shape Jenkins, GitLab, GitHub test reporters and Azure read:
//! `<testsuites><testsuite><testcase>` with `<failure>` / `<skipped>` children.
//!
//! Every name, message and detail is escaped; characters XML 1.0 forbids (control
//! characters other than tab, newline and carriage return) become U+FFFD, so any text a
//! criterion produces yields a file that parses.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Why the JUnit file could not be written.
#[derive(Debug, thiserror::Error)]
pub enum JunitError {
    /// Writing the file failed.
    #[error("writing JUnit XML to {path}: {source}")]
    Io {
        /// The target file.
        path: PathBuf,
        /// The underlying I/O error.
        #[source]
        source: std::io::Error,
    },
}

/// How one test case ended.
#[derive(Debug, Clone, PartialEq)]
pub enum JunitOutcome {
    /// The criterion held.
    Passed,
    /// The criterion did not hold: a one-line `message` and a longer `detail` (e.g. the
    /// measured values against the limits).
    Failed {
        /// One line, shown in CI summaries.
        message: String,
        /// Free text, shown when the case is opened.
        detail: String,
    },
    /// The case could not be judged because the test set-up itself failed (the bench, not
    /// the unit under test): JUnit's `<error>`, which CI systems show apart from failures.
    Error {
        /// One line, shown in CI summaries.
        message: String,
        /// Free text, shown when the case is opened.
        detail: String,
    },
    /// The criterion was not evaluated (e.g. no data for it), and why.
    Skipped {
        /// Why it was skipped.
        message: String,
    },
}

/// One test case: a criterion of a scenario, typically.
#[derive(Debug, Clone, PartialEq)]
pub struct JunitCase {
    /// Case name, e.g. the criterion (`max_deadline_miss`).
    pub name: String,
    /// Grouping shown by CI systems, e.g. `scenario.upshift_1_4`.
    pub classname: String,
    /// Duration [s]; non-finite or negative values are written as 0.
    pub time_s: f64,
    /// The verdict.
    pub outcome: JunitOutcome,
}

/// Write one suite of `cases` to `path` as JUnit XML (the file is replaced).
pub fn write_junit(path: &Path, suite_name: &str, cases: &[JunitCase]) -> Result<(), JunitError> {
    std::fs::write(path, junit_xml(suite_name, cases)).map_err(|source| JunitError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// The JUnit XML document for one suite of `cases`.
pub fn junit_xml(suite_name: &str, cases: &[JunitCase]) -> String {
    let failures = cases
        .iter()
        .filter(|c| matches!(c.outcome, JunitOutcome::Failed { .. }))
        .count();
    let skipped = cases
        .iter()
        .filter(|c| matches!(c.outcome, JunitOutcome::Skipped { .. }))
        .count();
    let errors = cases
        .iter()
        .filter(|c| matches!(c.outcome, JunitOutcome::Error { .. }))
        .count();
    let total_s: f64 = cases.iter().map(|c| clean_time(c.time_s)).sum();
    let counts = format!(
        r#"tests="{}" failures="{failures}" errors="{errors}" skipped="{skipped}" time="{total_s:.3}""#,
        cases.len()
    );
    let name = escape(suite_name);

    // `write!` into a String cannot fail; the results are ignored on purpose.
    let mut xml = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    let _ = writeln!(xml, r#"<testsuites name="{name}" {counts}>"#);
    let _ = writeln!(xml, r#"  <testsuite name="{name}" {counts}>"#);
    for case in cases {
        let _ = write!(
            xml,
            r#"    <testcase name="{}" classname="{}" time="{:.3}""#,
            escape(&case.name),
            escape(&case.classname),
            clean_time(case.time_s)
        );
        match &case.outcome {
            JunitOutcome::Passed => xml.push_str("/>\n"),
            JunitOutcome::Failed { message, detail } => {
                let _ = writeln!(
                    xml,
                    ">\n      <failure message=\"{}\" type=\"failure\">{}</failure>\n    </testcase>",
                    escape(message),
                    escape(detail)
                );
            }
            JunitOutcome::Error { message, detail } => {
                let _ = writeln!(
                    xml,
                    ">\n      <error message=\"{}\" type=\"bench_fault\">{}</error>\n    </testcase>",
                    escape(message),
                    escape(detail)
                );
            }
            JunitOutcome::Skipped { message } => {
                let _ = writeln!(
                    xml,
                    ">\n      <skipped message=\"{}\"/>\n    </testcase>",
                    escape(message)
                );
            }
        }
    }
    xml.push_str("  </testsuite>\n</testsuites>\n");
    xml
}

fn clean_time(t_s: f64) -> f64 {
    if t_s.is_finite() && t_s > 0.0 {
        t_s
    } else {
        0.0
    }
}

/// Escape for both attribute values and element text.
fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            // Kept literally in text, but attribute normalisation would turn them into
            // spaces: write them as character references so messages keep their lines.
            '\n' => out.push_str("&#10;"),
            '\r' => out.push_str("&#13;"),
            '\t' => out.push_str("&#9;"),
            c if is_xml_char(c) => out.push(c),
            _ => out.push('\u{FFFD}'),
        }
    }
    out
}

/// XML 1.0 `Char` production.
fn is_xml_char(c: char) -> bool {
    matches!(c as u32, 0x9 | 0xA | 0xD | 0x20..=0xD7FF | 0xE000..=0xFFFD | 0x10000..=0x10FFFF)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cases() -> Vec<JunitCase> {
        vec![
            JunitCase {
                name: "deadline_misses <= 0".into(),
                classname: "scenario.upshift".into(),
                time_s: 10.0,
                outcome: JunitOutcome::Passed,
            },
            JunitCase {
                name: "rattle \"3rd\" & 5th".into(),
                classname: "scenario.upshift".into(),
                time_s: 0.25,
                outcome: JunitOutcome::Failed {
                    message: "RMS x = 52 µm > 40 µm <limit> & 'more'".into(),
                    detail: "line 1\nline 2 with <tag> & \"quotes\"\u{1}\u{7}end".into(),
                },
            },
            JunitCase {
                name: "shift_time".into(),
                classname: "scenario.upshift".into(),
                time_s: f64::NAN,
                outcome: JunitOutcome::Skipped {
                    message: "no shift <happened>".into(),
                },
            },
            JunitCase {
                name: "gear reached".into(),
                classname: "scenario.upshift".into(),
                time_s: 0.0,
                outcome: JunitOutcome::Error {
                    message: "INVALID: the bench fell silent".into(),
                    detail: "8 ms > 6 ms".into(),
                },
            },
        ]
    }

    #[test]
    fn xml_parses_and_round_trips_every_text() {
        let xml = junit_xml("dct <bench> & \"co\"", &cases());
        let doc = roxmltree::Document::parse(&xml).expect("well-formed XML");
        let root = doc.root_element();
        assert_eq!(root.tag_name().name(), "testsuites");
        let suite = root
            .children()
            .find(|n| n.has_tag_name("testsuite"))
            .expect("suite");
        assert_eq!(suite.attribute("name"), Some("dct <bench> & \"co\""));
        assert_eq!(suite.attribute("tests"), Some("4"));
        assert_eq!(suite.attribute("failures"), Some("1"));
        assert_eq!(suite.attribute("skipped"), Some("1"));
        assert_eq!(suite.attribute("errors"), Some("1"));
        assert_eq!(suite.attribute("time"), Some("10.250"));

        let tc: Vec<_> = suite
            .children()
            .filter(|n| n.has_tag_name("testcase"))
            .collect();
        assert_eq!(tc.len(), 4);
        assert_eq!(tc[0].attribute("name"), Some("deadline_misses <= 0"));
        assert!(
            tc[0].children().all(|n| !n.is_element()),
            "passed has no child"
        );
        assert_eq!(tc[1].attribute("name"), Some("rattle \"3rd\" & 5th"));
        let failure = tc[1]
            .children()
            .find(|n| n.has_tag_name("failure"))
            .expect("failure");
        assert_eq!(
            failure.attribute("message"),
            Some("RMS x = 52 µm > 40 µm <limit> & 'more'")
        );
        assert_eq!(
            failure.text(),
            Some("line 1\nline 2 with <tag> & \"quotes\"\u{FFFD}\u{FFFD}end")
        );
        assert_eq!(tc[2].attribute("time"), Some("0.000"));
        let skipped = tc[2]
            .children()
            .find(|n| n.has_tag_name("skipped"))
            .expect("skipped");
        assert_eq!(skipped.attribute("message"), Some("no shift <happened>"));
        let error = tc[3]
            .children()
            .find(|n| n.has_tag_name("error"))
            .expect("error");
        assert_eq!(
            error.attribute("message"),
            Some("INVALID: the bench fell silent")
        );
        assert!(tc[3].children().all(|n| !n.has_tag_name("failure")));
    }

    #[test]
    fn no_raw_special_characters_leak() {
        let xml = junit_xml("s", &cases());
        // Outside markup, the only '<' and '&' left are the escapes themselves.
        for line in xml.lines().skip(1) {
            let inner = line.trim();
            assert!(
                !inner.contains("<limit>") && !inner.contains("<tag>"),
                "{line}"
            );
            assert!(!inner.contains("& "), "unescaped ampersand in: {line}");
        }
    }

    #[test]
    fn empty_suite_is_valid() {
        let xml = junit_xml("empty", &[]);
        let doc = roxmltree::Document::parse(&xml).expect("well-formed XML");
        assert_eq!(doc.root_element().attribute("tests"), Some("0"));
    }

    #[test]
    fn writes_a_file_and_reports_io_errors() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("junit.xml");
        write_junit(&path, "suite", &cases()).expect("written");
        let text = std::fs::read_to_string(&path).expect("read back");
        roxmltree::Document::parse(&text).expect("well-formed XML");

        let missing = dir.path().join("no/such/dir/junit.xml");
        let err = write_junit(&missing, "suite", &cases()).expect_err("must fail");
        assert!(err.to_string().contains("no/such/dir"), "{err}");
    }
}
