//! The one error type of the crate: reading and writing summary.json and latency.json.

use std::path::{Path, PathBuf};

/// A JSON file of a run could not be read or written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EvalError {
    /// An operating-system call on the file failed.
    #[error("failed to {action} {path}: {source}")]
    Io {
        /// What was being done ("read", "write").
        action: &'static str,
        /// The file concerned.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The file is not the JSON expected (or could not be encoded).
    #[error("failed to {action} JSON {path}: {source}")]
    Json {
        /// "parse" or "encode".
        action: &'static str,
        /// The file concerned.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: serde_json::Error,
    },
}

impl EvalError {
    pub(crate) fn io<'a>(
        action: &'static str,
        path: &'a Path,
    ) -> impl FnOnce(std::io::Error) -> Self + 'a {
        move |source| Self::Io {
            action,
            path: path.to_path_buf(),
            source,
        }
    }

    pub(crate) fn json<'a>(
        action: &'static str,
        path: &'a Path,
    ) -> impl FnOnce(serde_json::Error) -> Self + 'a {
        move |source| Self::Json {
            action,
            path: path.to_path_buf(),
            source,
        }
    }
}
