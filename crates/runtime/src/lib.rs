//! The plant, leader and follower roles of a ptswarm run: in one process with direct calls
//! ([`sim`]) or as separate OS processes over iceoryx2 shared memory.
//!
//! # Layout
//! - [`core`]: what each role computes per tick, shared by every mode (the bit-identity lives here).
//! - [`sim`]: the single-process reference run.
//! - [`network`]: the seeded `[network]` model (delay, jitter, loss) and the zero-order hold of
//!   the neighbour shares, shared by `sim` and the follower process.
//! - [`output`]: the files a run writes.
//! - [`roles`]: the plant, leader and follower process loops over a transport.
//! - [`faults`]: fault-injection specs.
//! - [`drops`]: every process's dropped-sample counts, folded into `summary.json`.
#![warn(missing_docs)]

pub mod core;
pub mod drops;
pub mod faults;
pub mod network;
pub mod output;
pub mod roles;
pub mod sim;

/// Errors of a run.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// File system problem (message names the path).
    #[error("{0}")]
    Io(String),
    /// Trace writing or reading failed.
    #[error("trace: {0}")]
    Trace(#[from] ptswarm_trace::TraceError),
    /// The transport failed.
    #[error("transport: {0}")]
    Transport(String),
    /// A peer was lost in a way the run cannot survive (e.g. the plant died).
    #[error("{0}")]
    Fatal(String),
    /// Shut down by a signal.
    #[error("interrupted")]
    Interrupted,
}
