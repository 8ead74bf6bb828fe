//! The executive's typed errors.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum RtError {
    /// A setting the loop cannot honour; the message names the key.
    #[error("invalid rt config: {0}")]
    InvalidConfig(String),
    #[error("cannot write {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot encode the timing report: {0}")]
    Json(#[from] serde_json::Error),
    #[error("cannot start the {thread} thread: {source}")]
    Spawn {
        thread: &'static str,
        #[source]
        source: std::io::Error,
    },
    #[error("the {0} thread panicked")]
    ThreadPanicked(&'static str),
    #[error("cannot install the signal handler: {0}")]
    Signal(#[source] std::io::Error),
}
