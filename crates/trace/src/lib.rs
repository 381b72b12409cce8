//! The record of a ptswarm run and everything computed from it: the framed trace file
//! (`trace.bin`), the digest that proves two runs computed the same numbers, the CSV export, the
//! metrics and claims of `summary.json`, the latency histograms of `latency.json`, and the plots
//! and `report.md` that reproduce the paper's figures.
//!
//! This crate depends on no other ptswarm crate: the runtime fills the records of [`record`].
//!
//! ```no_run
//! use ptswarm_trace::{read_all, TraceDigest, TraceWriter};
//! # fn header() -> ptswarm_trace::TraceHeader { unimplemented!() }
//! # fn ticks() -> Vec<ptswarm_trace::TickRecord> { unimplemented!() }
//! # fn main() -> Result<(), ptswarm_trace::TraceError> {
//! // The plant process writes ...
//! let mut writer = TraceWriter::create("run/trace.bin", &header())?;
//! let mut digest = TraceDigest::new();
//! let ticks = ticks();
//! for tick in &ticks {
//!     digest.update(tick); // every tick
//!     writer.write_tick(tick)?; // or one in `record_every`
//! }
//! writer.finish(ticks.len() as u64, &digest.finish())?;
//!
//! // ... and `ptswarm report`, or any other process, reads.
//! let trace = read_all("run/trace.bin")?;
//! assert!(trace.end.is_some() && !trace.truncated);
//! # Ok(()) }
//! ```
//!
//! # Layout
//!
//! | module | role |
//! |---|---|
//! | [`record`] | the record types: [`Frame`], [`TraceHeader`], [`TickRecord`], [`VehicleRecord`], [`FaultRecord`], [`Stage`] |
//! | [`codec`] | the only user of bincode: frame = `u32` LE length + bincode-2 (serde, standard) payload |
//! | [`writer`] | [`TraceWriter`]: magic, header, ticks, faults, end; crash-safe flushing |
//! | [`reader`] | [`TraceReader`], [`read_all`], [`Trace`]: stop cleanly at a damaged tail |
//! | [`digest`] | [`TraceDigest`]: SHA-256 over the numbers of every tick, not the wall clock |
//! | [`csv`] | [`write_csv`] / [`read_csv`]: long CSV (one row per tick and vehicle) for pandas and MATLAB |
//! | [`summary`] | [`SummaryBuilder`] → [`Summary`] (`summary.json`): metrics per follower and the claims of spec §6 |
//! | [`latency`] | [`LatencyBuilder`] → `latency.json`: per-stage hdrhistograms, critical path, pacing |
//! | [`report`] | [`write_report`]: the PNG figures (paper Figs. 4-22) and `report.md` |
//! | [`error`] | [`TraceError`] |

#![warn(missing_docs)]

pub mod codec;
pub mod csv;
pub mod digest;
pub mod error;
mod fields;
pub mod latency;
pub mod reader;
pub mod record;
pub mod report;
pub mod summary;
pub mod writer;

#[cfg(test)]
mod testutil;

pub use crate::csv::{csv_columns, read_csv, write_csv, write_csv_to, CsvTrace, CSV_COLUMN_COUNT};
pub use digest::{digest_ticks, TraceDigest};
pub use error::TraceError;
pub use latency::{LatencyBuilder, LatencyStage};
pub use reader::{read_all, Trace, TraceEnd, TraceReader};
pub use record::{
    FaultRecord, Frame, Stage, TickRecord, TraceHeader, VehicleRecord, VehicleStatus, STAGE_COUNT,
    TRACE_LAYOUT_VERSION,
};
pub use report::{write_report, write_report_with, ReportOptions};
pub use summary::{Claim, FollowerSummary, Summary, SummaryBuilder, SummaryConfig};
pub use writer::{TraceWriter, FLUSH_EVERY_TICKS};
