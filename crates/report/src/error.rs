//! The one error type of the crate.

use std::path::PathBuf;

/// Everything that can go wrong while writing a run report.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ReportError {
    /// `trace.bin` could not be read.
    #[error(transparent)]
    Trace(#[from] ptswarm_trace::TraceError),
    /// `summary.json` or `latency.json` could not be read.
    #[error(transparent)]
    Eval(#[from] ptswarm_eval::EvalError),
    /// A plot could not be drawn or saved.
    #[error("failed to draw {path}: {message}")]
    Plot {
        /// The image concerned.
        path: PathBuf,
        /// The drawing backend's message (plotters' errors are not `Send`/`'static`).
        message: String,
    },
    /// `report.md` could not be written.
    #[error("failed to write {path}: {source}")]
    Write {
        /// The file concerned.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
}
