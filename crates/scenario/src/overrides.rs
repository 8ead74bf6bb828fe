//! Overrides of single values in a TOML document by dotted path with indices
//! (`mesh.oil_viscosity_pa_s`, `preselect_lead_s[0]`, `driver.pedal[0][1]`, `gears[2].name`).
//!
//! Campaigns change the documents, never the deserialised structs: the overridden text goes
//! through the same parser and the same checks as a file on disk (unknown keys, ranges, the
//! file, key and line in every message). The edit keeps the document's layout (comments,
//! other keys, line numbers of everything else).

use crate::load::{ConfigError, Sources};
use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};
use toml_edit::{DocumentMut, Item, Table, Value};

/// One step of a path: a key of a table, or an index into an array.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub enum Segment {
    Key(String),
    Index(usize),
}

/// A parsed dotted path.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct KeyPath(pub Vec<Segment>);

impl fmt::Display for KeyPath {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, s) in self.0.iter().enumerate() {
            match s {
                Segment::Key(k) if i == 0 => write!(f, "{k}")?,
                Segment::Key(k) => write!(f, ".{k}")?,
                Segment::Index(n) => write!(f, "[{n}]")?,
            }
        }
        Ok(())
    }
}

impl KeyPath {
    /// Parses `a.b[0].c`: keys of letters, digits, `_` and `-`; indices in brackets.
    pub fn parse(text: &str) -> Result<KeyPath, String> {
        let mut segs = Vec::new();
        for part in text.split('.') {
            let (key, mut rest) = match part.find('[') {
                Some(i) => (&part[..i], &part[i..]),
                None => (part, ""),
            };
            let key_ok = !key.is_empty()
                && key
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
            if !key_ok {
                return Err(format!(
                    "`{text}`: `{part}` is not a key (letters, digits, `_`, `-`, then optional [index])"
                ));
            }
            segs.push(Segment::Key(key.to_string()));
            while !rest.is_empty() {
                let close = rest
                    .find(']')
                    .ok_or_else(|| format!("`{text}`: missing `]`"))?;
                let n: usize = rest[1..close]
                    .parse()
                    .map_err(|_| format!("`{text}`: `{}` is not an index", &rest[1..close]))?;
                segs.push(Segment::Index(n));
                rest = &rest[close + 1..];
                if !rest.is_empty() && !rest.starts_with('[') {
                    return Err(format!("`{text}`: unexpected `{rest}` after an index"));
                }
            }
        }
        Ok(KeyPath(segs))
    }

    /// The first key (which file a campaign path addresses).
    pub fn root(&self) -> Option<&str> {
        match self.0.first() {
            Some(Segment::Key(k)) => Some(k),
            _ => None,
        }
    }

    /// The path without its first segment.
    pub fn tail(&self) -> KeyPath {
        KeyPath(self.0.iter().skip(1).cloned().collect())
    }
}

/// A place in the document being walked.
enum Slot<'a> {
    Table(&'a mut Table),
    Value(&'a mut Value),
    Item(&'a mut Item),
}

fn kind_of(item: &Item) -> &'static str {
    match item {
        Item::None => "nothing",
        Item::Value(v) => value_kind(v),
        Item::Table(_) => "a table",
        Item::ArrayOfTables(_) => "an array of tables",
    }
}

fn value_kind(v: &Value) -> &'static str {
    match v {
        Value::String(_) => "a string",
        Value::Integer(_) => "an integer",
        Value::Float(_) => "a number",
        Value::Boolean(_) => "a boolean",
        Value::Datetime(_) => "a date",
        Value::Array(_) => "an array",
        Value::InlineTable(_) => "a table",
    }
}

fn descend<'a>(slot: Slot<'a>, seg: &Segment, at: &str) -> Result<Slot<'a>, String> {
    let slot = match slot {
        Slot::Item(Item::Table(t)) => Slot::Table(t),
        Slot::Item(Item::Value(v)) => Slot::Value(v),
        other => other,
    };
    match (slot, seg) {
        (Slot::Table(t), Segment::Key(k)) => {
            if !t.contains_key(k) {
                // A missing table on the way is created: the parser then says whether the
                // key may be there at all.
                t.insert(k, Item::Table(Table::new()));
            }
            t.get_mut(k)
                .map(Slot::Item)
                .ok_or_else(|| format!("`{at}`: no key `{k}`"))
        }
        (Slot::Value(Value::InlineTable(t)), Segment::Key(k)) => t
            .get_mut(k)
            .map(Slot::Value)
            .ok_or_else(|| format!("`{at}`: no key `{k}`")),
        (Slot::Value(Value::Array(a)), Segment::Index(i)) => {
            let n = a.len();
            a.get_mut(*i)
                .map(Slot::Value)
                .ok_or_else(|| format!("`{at}` has {n} entries, no index {i}"))
        }
        (Slot::Item(Item::ArrayOfTables(a)), Segment::Index(i)) => {
            let n = a.len();
            a.get_mut(*i)
                .map(Slot::Table)
                .ok_or_else(|| format!("`{at}` has {n} entries, no index {i}"))
        }
        (Slot::Item(item), Segment::Index(i)) => Err(format!(
            "`{at}` is {}, it has no index [{i}]",
            kind_of(item)
        )),
        (Slot::Value(v), Segment::Index(i)) => Err(format!(
            "`{at}` is {}, it has no index [{i}]",
            value_kind(v)
        )),
        (Slot::Item(item), Segment::Key(k)) => {
            Err(format!("`{at}` is {}, it has no key `{k}`", kind_of(item)))
        }
        (Slot::Value(v), Segment::Key(k)) => {
            Err(format!("`{at}` is {}, it has no key `{k}`", value_kind(v)))
        }
        (Slot::Table(_), Segment::Index(i)) => Err(format!("`{at}` is a table, no index [{i}]")),
    }
}

/// Keeps the old value's surrounding whitespace and trailing comment, so that the lines of
/// the document stay where they were; an integer stays an integer when the new number is
/// whole (a grid of `1.0, 2.0` for `odd_gear`).
fn replace_value(old: &mut Value, new: &Value) {
    let mut v = match (&*old, new) {
        (Value::Integer(_), Value::Float(f))
            if f.value().fract() == 0.0 && f.value().abs() < 9e15 =>
        {
            Value::from(*f.value() as i64)
        }
        _ => new.clone(),
    };
    let decor = old.decor().clone();
    *v.decor_mut() = decor;
    *old = v;
}

/// Sets the value at `path` in `doc` (the last key is added when missing).
pub fn set_value(doc: &mut DocumentMut, path: &KeyPath, value: &Value) -> Result<(), String> {
    let Some((last, init)) = path.0.split_last() else {
        return Err("empty path".into());
    };
    let mut slot = Slot::Table(doc.as_table_mut());
    let mut walked = KeyPath(vec![]);
    for seg in init {
        let at = if walked.0.is_empty() {
            "(top level)".to_string()
        } else {
            walked.to_string()
        };
        slot = descend(slot, seg, &at)?;
        walked.0.push(seg.clone());
    }
    let at = if walked.0.is_empty() {
        "(top level)".to_string()
    } else {
        walked.to_string()
    };
    let slot = match slot {
        Slot::Item(Item::Table(t)) => Slot::Table(t),
        Slot::Item(Item::Value(v)) => Slot::Value(v),
        other => other,
    };
    match (slot, last) {
        (Slot::Table(t), Segment::Key(k)) => match t.get_mut(k) {
            Some(Item::Value(old)) => replace_value(old, value),
            Some(other) => {
                return Err(format!(
                    "`{path}` is {}; only single values can be set",
                    kind_of(other)
                ))
            }
            None => {
                t.insert(k, Item::Value(value.clone()));
            }
        },
        (Slot::Value(Value::InlineTable(t)), Segment::Key(k)) => match t.get_mut(k) {
            Some(old) => replace_value(old, value),
            None => {
                t.insert(k, value.clone());
            }
        },
        (Slot::Value(Value::Array(a)), Segment::Index(i)) => {
            let n = a.len();
            let old = a
                .get_mut(*i)
                .ok_or_else(|| format!("`{at}` has {n} entries, no index {i}"))?;
            replace_value(old, value);
        }
        (slot, seg) => {
            let what = match slot {
                Slot::Table(_) => "a table",
                Slot::Value(v) => value_kind(v),
                Slot::Item(i) => kind_of(i),
            };
            let step = KeyPath(vec![seg.clone()]);
            return Err(format!("`{at}` is {what}: cannot set `{step}` in it"));
        }
    }
    Ok(())
}

/// Config files with overrides applied: each overridden file's edited text, every other file
/// read from `base`. Paths are compared as given (the campaign builds them the way the
/// scenario loader joins them).
pub struct OverriddenSources<'a> {
    base: &'a dyn Sources,
    texts: BTreeMap<PathBuf, String>,
}

impl<'a> OverriddenSources<'a> {
    pub fn new(base: &'a dyn Sources) -> Self {
        OverriddenSources {
            base,
            texts: BTreeMap::new(),
        }
    }

    /// Applies `value` at `path` to the file at `file`; errors name the file and the key.
    pub fn set(&mut self, file: &Path, path: &KeyPath, value: &Value) -> Result<(), ConfigError> {
        let text = match self.texts.get(file) {
            Some(t) => t.clone(),
            None => self.base.read(file)?,
        };
        let mut doc: DocumentMut = text.parse().map_err(|e: toml_edit::TomlError| {
            ConfigError::invalid(file, "(top level)", e.message().trim().to_string())
        })?;
        set_value(&mut doc, path, value)
            .map_err(|m| ConfigError::invalid(file, path.to_string(), m))?;
        self.texts.insert(file.to_path_buf(), doc.to_string());
        Ok(())
    }

    /// As [`Self::set`], the value given as a parsed TOML value.
    pub fn set_toml(
        &mut self,
        file: &Path,
        path: &KeyPath,
        value: &toml::Value,
    ) -> Result<(), ConfigError> {
        let v: Value = value
            .to_string()
            .parse()
            .map_err(|e: toml_edit::TomlError| {
                ConfigError::invalid(
                    file,
                    path.to_string(),
                    format!("value {value}: {}", e.message()),
                )
            })?;
        self.set(file, path, &v)
    }

    /// The files that were changed.
    pub fn changed(&self) -> impl Iterator<Item = &Path> {
        self.texts.keys().map(|p| p.as_path())
    }
}

impl Sources for OverriddenSources<'_> {
    fn read(&self, path: &Path) -> Result<String, ConfigError> {
        match self.texts.get(path) {
            Some(t) => Ok(t.clone()),
            None => self.base.read(path),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DOC: &str = "name = \"x\"   # the name\nlead = [0.8, 0.3]\n[mesh]\nvisc = 0.02 # Table A3\ngear = 1\n\n[[gears]]\nteeth = 11\n[[gears]]\nteeth = 19\n[driver]\npedal = [[0.0, 1.0]]\nfault = { delay = { ms = 3 } }\n";

    fn set(path: &str, value: &str) -> Result<String, String> {
        let mut doc: DocumentMut = DOC.parse().unwrap();
        let v: Value = value.parse().unwrap();
        set_value(&mut doc, &KeyPath::parse(path)?, &v)?;
        Ok(doc.to_string())
    }

    #[test]
    fn paths_parse_and_print() {
        for p in [
            "a",
            "a.b",
            "lead[0]",
            "driver.pedal[0][1]",
            "gears[1].teeth",
        ] {
            assert_eq!(KeyPath::parse(p).unwrap().to_string(), p);
        }
        for bad in ["", "a..b", "a[", "a[x]", "a[0]b", "a b", "[0]"] {
            assert!(KeyPath::parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn values_are_replaced_in_place_keeping_lines_and_comments() {
        let out = set("mesh.visc", "0.05").unwrap();
        assert!(out.contains("visc = 0.05 # Table A3\n"), "{out}");
        assert_eq!(out.lines().count(), DOC.lines().count());
        let out = set("lead[1]", "0.5").unwrap();
        assert!(out.contains("lead = [0.8, 0.5]"), "{out}");
        let out = set("gears[1].teeth", "21").unwrap();
        assert!(
            out.contains("teeth = 11") && out.contains("teeth = 21"),
            "{out}"
        );
        let out = set("driver.pedal[0][1]", "0.4").unwrap();
        assert!(out.contains("pedal = [[0.0, 0.4]]"), "{out}");
        let out = set("driver.fault.delay.ms", "5").unwrap();
        assert!(out.contains("ms = 5"), "{out}");
        // A whole number for an integer stays an integer.
        let out = set("mesh.gear", "2.0").unwrap();
        assert!(out.contains("gear = 2\n"), "{out}");
    }

    #[test]
    fn missing_last_keys_are_added_for_the_parser_to_judge() {
        let out = set("mesh.new_key", "1.5").unwrap();
        assert!(out.contains("new_key = 1.5"), "{out}");
        let out = set("rt.mlockall", "false").unwrap();
        assert!(out.contains("mlockall = false"), "{out}");
    }

    #[test]
    fn impossible_paths_are_named() {
        let e = set("lead[5]", "1.0").unwrap_err();
        assert!(e.contains("`lead` has 2 entries, no index 5"), "{e}");
        let e = set("name[0]", "1.0").unwrap_err();
        assert!(e.contains("`name` is a string"), "{e}");
        let e = set("mesh", "1.0").unwrap_err();
        assert!(e.contains("only single values"), "{e}");
        let e = set("gears[7].teeth", "1").unwrap_err();
        assert!(e.contains("`gears` has 2 entries"), "{e}");
        let e = set("mesh.visc.x", "1").unwrap_err();
        assert!(e.contains("`mesh.visc` is a number"), "{e}");
    }
}
