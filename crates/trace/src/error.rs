//! The one error type of the crate.

use std::path::{Path, PathBuf};

/// Everything that can go wrong while writing, reading or exporting a trace.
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
    /// A CSV file could not be read or written: malformed CSV or a field that does not parse.
    #[error("{path}:{line}: {source}")]
    Csv {
        /// The file concerned.
        path: PathBuf,
        /// 1-based line number (0 when the error has no position, e.g. a failed write).
        line: u64,
        /// The csv crate's error.
        #[source]
        source: csv::Error,
    },
    /// A CSV file parses but its rows do not form a trace written by [`crate::write_csv`].
    #[error("{path}:{line}: {problem}")]
    CsvLayout {
        /// The file concerned.
        path: PathBuf,
        /// 1-based line number.
        line: u64,
        /// What is wrong.
        problem: CsvLayoutError,
    },
}

/// How the rows of a CSV file fail to form a trace.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum CsvLayoutError {
    /// The file has no header row.
    #[error("empty file")]
    Empty,
    /// The header row is not [`crate::csv_columns`].
    #[error("unexpected header row")]
    Header,
    /// The `status` column holds no [`crate::VehicleStatus`].
    #[error("unknown status {0}")]
    Status(u8),
    /// A tick's first row is not vehicle 0.
    #[error("tick {tick} starts with vehicle_index {index}")]
    FirstVehicle {
        /// The tick.
        tick: u64,
        /// Its first row's vehicle index.
        index: usize,
    },
    /// A vehicle index that does not follow the previous row's.
    #[error("vehicle_index {index} out of order (expected {expected})")]
    OutOfOrder {
        /// The index found.
        index: usize,
        /// The index expected.
        expected: usize,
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
