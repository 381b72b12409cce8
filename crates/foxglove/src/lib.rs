//! Open a ptswarm run in [Foxglove](https://foxglove.dev): an MCAP recording of the run with
//! Foxglove's schemas (`trace.mcap`, beside `trace.bin`), an exporter for runs that have only
//! `trace.bin`, and a live Foxglove WebSocket server fed by a running swarm's telemetry.
//!
//! The MCAP file is written by the Foxglove SDK (`foxglove` crate, its MCAP writer with LZ4
//! chunks); the well-known Foxglove schemas (`foxglove.FrameTransforms`, `foxglove.SceneUpdate`,
//! `foxglove.Log`) come from the SDK, the ptswarm ones (`followersample.FollowerSample`, ...)
//! are protobuf schemas the SDK derives from the types in [`schema`] and stores in the file.
//!
//! ```no_run
//! use ptswarm_foxglove::{McapOptions, McapRecorder, RunDescription};
//! # fn desc() -> RunDescription { unimplemented!() }
//! # fn ticks() -> Vec<ptswarm_trace::TickRecord> { unimplemented!() }
//! # fn main() -> Result<(), ptswarm_foxglove::McapError> {
//! let mut rec = McapRecorder::create("run/trace.mcap", &desc(), McapOptions::default())?;
//! let ticks = ticks();
//! for tick in &ticks {
//!     rec.observe(tick); // records one tick in `every`
//! }
//! rec.finish(ticks.len() as u64, &[])?;
//! # Ok(()) }
//! ```
//!
//! # Channels
//!
//! | topic | schema | content |
//! |---|---|---|
//! | `/tf` | `foxglove.FrameTransforms` | world → `leader`, world → each follower (P, attitude from Theta), world → `<follower>/target` (P_d + Delta_i) |
//! | `/scene` | `foxglove.SceneUpdate` | each vehicle (body, four rotors, heading arrow, name), its target as a ghost, the graph's edges coloured by state (green healthy, orange cut off, red lost/failsafe), the leader and its path |
//! | `/follower/<name>` | `followersample.FollowerSample` | position and velocity errors, X2, attitude errors X3/X4, surface S, U_s, tau before/after saturation, thrust, rotor speeds, state |
//! | `/latency` | `latencysample.LatencySample` | each tick's stage durations per follower (multi-process runs) |
//! | `/faults` | `faultevent.FaultEvent` | every fault, detection, policy and rejoin |
//! | `/log` | `foxglove.Log` | the same in words, status changes, the claims verdicts at the end |
//!
//! Log time: simulated time from [`SIM_EPOCH_NS`] (the Unix epoch), so Foxglove's timeline
//! reads in seconds of the run.
//!
//! # Layout
//!
//! | module | role |
//! |---|---|
//! | [`recorder`] | [`McapRecorder`], [`McapOptions`], the topic names |
//! | [`export`](mod@export) | [`export_run`]: `trace.mcap` from `trace.bin` + `summary.json`; [`record_trace`]: a run's own `trace.mcap`, after its last tick |
//! | [`scene`] | `/tf` and `/scene` from positions, attitudes and states |
//! | [`schema`] | the ptswarm message types and their derived schemas |
//! | [`description`] | [`RunDescription`]: identity and graph of a run |
//! | [`time`] | [`SIM_EPOCH_NS`]: log time = simulated time |
//! | `live` (feature `live`, default) | [`LiveServer`]: the Foxglove WebSocket protocol |
//! | [`error`] | [`McapError`], [`ExportError`], `LiveError` |

#![warn(missing_docs)]

pub mod description;
pub mod error;
pub mod export;
#[cfg(feature = "live")]
pub mod live;
pub mod recorder;
pub mod scene;
pub mod schema;
pub mod time;

pub use description::RunDescription;
#[cfg(feature = "live")]
pub use error::LiveError;
pub use error::{ExportError, McapError};
pub use export::{export_run, export_run_to, read_verdicts, record_trace, MCAP_FILE};
/// Log levels of [`McapRecorder::log`].
pub use foxglove::messages::log::Level;
#[cfg(feature = "live")]
pub use live::{LiveSample, LiveServer, DEFAULT_BIND, TOPIC_TELEMETRY};
pub use recorder::{
    follower_topic, McapOptions, McapRecorder, Verdict, TOPIC_FAULTS, TOPIC_LATENCY, TOPIC_LOG,
    TOPIC_SCENE, TOPIC_TF,
};
pub use schema::Status;
pub use time::SIM_EPOCH_NS;
