//! TOML loading: unknown keys rejected, missing values named, and every error says which file,
//! which key and (when the parser knows) which line.

use serde::de::DeserializeOwned;
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{file}: cannot read: {source}")]
    Read {
        file: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{file}: key `{key}`: {message}")]
    Invalid {
        file: PathBuf,
        key: String,
        message: String,
    },
}

impl ConfigError {
    pub fn invalid(file: &Path, key: impl Into<String>, message: impl Into<String>) -> ConfigError {
        ConfigError::Invalid {
            file: file.to_path_buf(),
            key: key.into(),
            message: message.into(),
        }
    }
}

/// Parses TOML text into `T`; `file` is only used in messages.
pub fn parse_toml<T: DeserializeOwned>(text: &str, file: &Path) -> Result<T, ConfigError> {
    let de = toml::Deserializer::new(text);
    serde_path_to_error::deserialize(de).map_err(|e| {
        let key = e.path().to_string();
        let inner = e.into_inner();
        let line = inner
            .span()
            .map(|s| 1 + text[..s.start.min(text.len())].matches('\n').count());
        let message = inner.message().trim().to_string();
        let message = match line {
            Some(l) => format!("{message} (line {l})"),
            None => message,
        };
        ConfigError::invalid(
            file,
            if key == "." {
                "(top level)".into()
            } else {
                key
            },
            message,
        )
    })
}

/// Where the text of a config file comes from: the file system, or (campaigns) the file with
/// a case's overrides applied, so that every validation of a plain load applies to each case.
pub trait Sources {
    /// The text of the file at `path`.
    fn read(&self, path: &Path) -> Result<String, ConfigError>;
}

/// The files as they are on disk.
#[derive(Debug, Clone, Copy, Default)]
pub struct FileSources;

impl Sources for FileSources {
    fn read(&self, path: &Path) -> Result<String, ConfigError> {
        std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            file: path.to_path_buf(),
            source,
        })
    }
}

/// Reads and parses a TOML file.
pub fn load_toml<T: DeserializeOwned>(path: &Path) -> Result<T, ConfigError> {
    load_toml_from(&FileSources, path)
}

/// Reads a TOML file's text from `sources` and parses it.
pub fn load_toml_from<T: DeserializeOwned>(
    sources: &dyn Sources,
    path: &Path,
) -> Result<T, ConfigError> {
    parse_toml(&sources.read(path)?, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Inner {
        mass_kg: f64,
    }
    #[derive(Debug, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Outer {
        name: String,
        body: Inner,
    }

    fn msg(text: &str) -> String {
        parse_toml::<Outer>(text, Path::new("x.toml"))
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn unknown_key_is_named_with_file_and_line() {
        let m = msg("name = \"a\"\n[body]\nmass_kg = 1.0\nmas_kg = 2.0\n");
        assert!(m.starts_with("x.toml: key `body"), "{m}");
        assert!(m.contains("mas_kg") && m.contains("line 4"), "{m}");
    }

    #[test]
    fn missing_value_is_named() {
        let m = msg("name = \"a\"\n[body]\n");
        assert!(m.contains("mass_kg") && m.contains("x.toml"), "{m}");
    }

    #[test]
    fn wrong_type_is_named() {
        let m = msg("name = \"a\"\n[body]\nmass_kg = \"heavy\"\n");
        assert!(m.contains("body.mass_kg"), "{m}");
    }

    #[test]
    fn unreadable_file_says_so() {
        let e = load_toml::<Outer>(Path::new("/nonexistent/x.toml")).unwrap_err();
        assert!(e.to_string().contains("/nonexistent/x.toml: cannot read"));
    }
}
