//! The plant, leader and follower roles of a ptswarm run: in one process with direct calls
//! ([`sim`]) or as separate OS processes over a transport (iceoryx2, Unix sockets, in-process).
//!
//! # Layout
//! - [`core`]: what each role computes per tick, shared by every mode (the bit-identity lives here).
//! - [`sim`]: the single-process reference run.
//! - [`network`]: the seeded `[network]` model (delay, jitter, loss) and the zero-order hold of
//!   the neighbour shares, shared by `sim` and the follower process.
//! - [`output`]: the files a run writes.
//! - [`roles`]: the plant, leader and follower state machines over a transport.
//! - [`clock`]: the clock the roles read and pace with.
//! - [`faults`]: faults to inject (specs, the injector trait) and faults detected.
//! - [`drops`]: every process's dropped-sample counts, folded into `summary.json`.
#![warn(missing_docs)]

pub mod clock;
pub mod core;
pub mod drops;
pub mod faults;
pub mod network;
pub mod output;
pub mod recorder;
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
    /// The Foxglove recording (`trace.mcap`) failed.
    #[error("mcap: {0}")]
    Mcap(#[from] ptswarm_foxglove::McapError),
    /// The transport failed.
    #[error("transport: {0}")]
    Transport(String),
    /// A peer was lost in a way the run cannot survive (no plant appeared, no follower
    /// answered, a silent plant).
    #[error("{0}")]
    Fatal(String),
    /// The plant's process is gone: a follower or the leader cannot go on.
    #[error("plant lost: its process is gone; exiting")]
    PlantLost,
    /// Shut down by a signal.
    #[error("interrupted")]
    Interrupted,
}
