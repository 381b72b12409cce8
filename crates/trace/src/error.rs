//! The one error type of the crate.

use std::path::{Path, PathBuf};

/// Everything that can go wrong while writing, reading, exporting or plotting a trace.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TraceError {
    /// An operating-system call on a file failed.
    #[error("failed to {action} {path}: {source}")]
    Io {
        /// What was being done ("create", "write", "read", ...).
        action: &'static str,
        /// The file concerned.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A frame could not be encoded (bincode).
    #[error("failed to encode a trace frame: {message}")]
    Encode {
        /// The encoder's message.
        message: String,
    },
    /// A frame could not be decoded (bincode), or did not use all of its bytes.
    #[error("failed to decode a trace frame: {message}")]
    Decode {
        /// The decoder's message.
        message: String,
    },
    /// The file does not start with the trace magic `PTSWTRC1`.
    #[error("{path} is not a ptswarm trace (it does not start with \"PTSWTRC1\")")]
    BadMagic {
        /// The file concerned.
        path: PathBuf,
    },
    /// The file has no complete, decodable header frame after the magic.
    #[error("{path} has no readable trace header: {reason}")]
    MissingHeader {
        /// The file concerned.
        path: PathBuf,
        /// Why the header could not be read.
        reason: String,
    },
    /// The trace was written with another record layout than this build reads.
    #[error("{path} has trace layout version {found}; this build reads version {expected}")]
    LayoutVersion {
        /// The file concerned.
        path: PathBuf,
        /// The version in the file's header.
        found: u32,
        /// [`crate::TRACE_LAYOUT_VERSION`].
        expected: u32,
    },
    /// A CSV file could not be parsed.
    #[error("{path}:{line}: {message}")]
    Csv {
        /// The file concerned.
        path: PathBuf,
        /// 1-based line number.
        line: u64,
        /// What is wrong with the line.
        message: String,
    },
    /// A JSON file (summary.json, latency.json) could not be read or written.
    #[error("failed to {action} JSON {path}: {source}")]
    Json {
        /// "parse" or "write".
        action: &'static str,
        /// The file concerned.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: serde_json::Error,
    },
    /// A plot could not be drawn or saved.
    #[error("failed to draw {path}: {message}")]
    Plot {
        /// The image concerned.
        path: PathBuf,
        /// The drawing backend's message.
        message: String,
    },
}

impl TraceError {
    /// A closure turning an [`std::io::Error`] into [`TraceError::Io`] for `path`.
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
}
