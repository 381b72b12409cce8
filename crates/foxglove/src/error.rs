//! The errors of recording, exporting and serving.

use std::path::PathBuf;

/// Creating or finishing an MCAP recording failed.
#[derive(Debug, thiserror::Error)]
pub enum McapError {
    /// The MCAP file could not be created.
    #[error("cannot create {path}: {source}")]
    Create {
        /// The file.
        path: PathBuf,
        /// What the Foxglove SDK said.
        #[source]
        source: foxglove::FoxgloveError,
    },
    /// Writing the run's metadata record failed.
    #[error("cannot write the metadata of {path}: {source}")]
    Metadata {
        /// The file.
        path: PathBuf,
        /// What the Foxglove SDK said.
        #[source]
        source: foxglove::FoxgloveError,
    },
    /// Flushing or closing the MCAP file failed.
    #[error("cannot finish {path}: {source}")]
    Finish {
        /// The file.
        path: PathBuf,
        /// What the Foxglove SDK said.
        #[source]
        source: foxglove::FoxgloveError,
    },
    /// Syncing the finished file to disk failed.
    #[error("cannot sync {path}: {source}")]
    Sync {
        /// The file.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
}

/// Exporting a finished run directory to MCAP failed.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// `trace.bin` could not be read.
    #[error("cannot read the trace of {dir}: {source}")]
    Trace {
        /// The run directory.
        dir: PathBuf,
        /// The reader's error.
        #[source]
        source: ptswarm_trace::TraceError,
    },
    /// `summary.json` exists but could not be read or parsed.
    #[error("cannot read {path}: {message}")]
    Summary {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// The run has a different number of followers than the scenario given for its graph.
    #[error("the run has {run} followers, the scenario {scenario}")]
    FollowerCount {
        /// Followers in the trace header.
        run: usize,
        /// Followers in the scenario.
        scenario: usize,
    },
    /// Writing the MCAP file failed.
    #[error(transparent)]
    Mcap(#[from] McapError),
}

/// Starting the live WebSocket server failed.
#[cfg(feature = "live")]
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    /// Another process already listens on the address.
    #[error("cannot serve Foxglove on {addr}: the address is already in use (another `monitor --foxglove`, or Foxglove's own bridge?); choose another with --bind")]
    AddrInUse {
        /// The address asked for.
        addr: String,
    },
    /// Binding failed for another reason (permissions, no such interface, ...).
    #[error("cannot serve Foxglove on {addr}: {source}")]
    Bind {
        /// The address asked for.
        addr: String,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The server failed to start.
    #[error("cannot start the Foxglove server on {addr}: {source}")]
    Start {
        /// The address asked for.
        addr: String,
        /// What the Foxglove SDK said.
        #[source]
        source: foxglove::FoxgloveError,
    },
}
