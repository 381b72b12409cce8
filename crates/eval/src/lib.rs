//! What a ptswarm run achieved, computed online from its records (`ptswarm-trace`): the
//! metrics and the paper's claims of `summary.json` ([`RunSummary`]) and the latency
//! statistics of `latency.json` ([`LatencyReport`]). Both are typed serde structs: the runtime
//! writes them, `ptswarm-report` and the benchmarks read them back.
//!
//! ```
//! use ptswarm_eval::{RunSummary, SummaryBuilder, SummaryConfig};
//! use ptswarm_trace::TickRecord;
//!
//! let mut summary = SummaryBuilder::new(SummaryConfig::default());
//! summary.observe(&TickRecord::default()); // every tick
//! let summary: RunSummary = summary.finish(1, "digest", serde_json::Value::Null);
//! let json = summary.to_json_pretty();
//! assert_eq!(serde_json::from_str::<RunSummary>(&json).unwrap(), summary);
//! ```
//!
//! # Layout
//!
//! | module | role |
//! |---|---|
//! | [`summary`] | [`SummaryBuilder`] → [`RunSummary`] (`summary.json`): metrics per follower |
//! | [`claims`] | the claims of model doc section 7, judged on a [`RunSummary`] ([`Claim`]) |
//! | [`latency`] | [`LatencyBuilder`] → [`LatencyReport`] (`latency.json`): per-stage hdrhistograms, critical path, pacing, cross-host clocks |
//! | [`clock`] | [`clock::OffsetEstimator`]: each host's clock offset to the plant's, from the rounds' own stamps (NTP-style) |
//! | [`error`] | [`EvalError`] |

#![warn(missing_docs)]

pub mod claims;
pub mod clock;
pub mod error;
pub mod latency;
pub mod summary;

pub use claims::Claim;
pub use error::EvalError;
pub use latency::{LatencyBuilder, LatencyReport, LatencyStage, Stats};
pub use summary::{Criteria, FollowerSummary, RunSummary, SummaryBuilder, SummaryConfig};
