//! [`LoadError`]: why a scenario file was refused, always with file, line and field.

use std::path::PathBuf;

/// Why [`Scenario::load`](crate::Scenario::load) refused a scenario file.
///
/// `Display` reads like a compiler diagnostic:
/// `topologies/x.toml:12:1: follower[2].neighbours[0]: unknown vehicle "F9" (known: leader, F1, F2)`.
/// Follower indices in field paths are 0-based (file order, the vehicle index).
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    /// The file could not be read.
    #[error("{}: cannot read scenario file: {source}", path.display())]
    Io {
        /// The file, as given.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// The text is not valid TOML.
    #[error("{}:{line}:{col}: {field}: TOML syntax error: {message}", path.display())]
    Syntax {
        /// The file, as given.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// 1-based column (characters).
        col: usize,
        /// The table being parsed when the error occurred (found textually).
        field: String,
        /// The parser's message.
        message: String,
    },
    /// Valid TOML that does not fit the scenario format: an unknown key, a value of the wrong
    /// type, a missing required field, an unknown enum variant.
    #[error("{}:{line}:{col}: {field}: {message}", path.display())]
    Type {
        /// The file, as given.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// 1-based column (characters).
        col: usize,
        /// The offending field, e.g. `scenario.dt` or `follower[1]`.
        field: String,
        /// The deserializer's message.
        message: String,
    },
    /// Well-formed, but semantically invalid: a number out of range, a broken graph, Eq. 22
    /// violated, two formation slots too close, ...
    #[error("{}:{line}:{col}: {field}: {message}", path.display())]
    Invalid {
        /// The file, as given.
        path: PathBuf,
        /// 1-based line of the field (or of its table header when the field is defaulted).
        line: usize,
        /// 1-based column (characters).
        col: usize,
        /// The offending field, e.g. `follower[2].k`.
        field: String,
        /// What is wrong and what would be right.
        message: String,
    },
}

impl LoadError {
    /// Process exit code for a refused scenario (2: bad input, as for a usage error).
    pub fn exit_code(&self) -> i32 {
        2
    }

    /// The file the error is about.
    pub fn path(&self) -> &std::path::Path {
        match self {
            LoadError::Io { path, .. }
            | LoadError::Syntax { path, .. }
            | LoadError::Type { path, .. }
            | LoadError::Invalid { path, .. } => path,
        }
    }

    /// 1-based line, when the error has one (all but [`LoadError::Io`]).
    pub fn line(&self) -> Option<usize> {
        match self {
            LoadError::Io { .. } => None,
            LoadError::Syntax { line, .. }
            | LoadError::Type { line, .. }
            | LoadError::Invalid { line, .. } => Some(*line),
        }
    }

    /// The offending field, when the error has one (all but [`LoadError::Io`]).
    pub fn field(&self) -> Option<&str> {
        match self {
            LoadError::Io { .. } => None,
            LoadError::Syntax { field, .. }
            | LoadError::Type { field, .. }
            | LoadError::Invalid { field, .. } => Some(field),
        }
    }
}
