//! The recording format of a ptswarm run: the framed trace file (`trace.bin`), the digest that
//! proves two runs computed the same numbers, and the CSV export.
//!
//! This crate depends on no other ptswarm crate: the runtime fills the records of [`record`].
//! What is computed from the records lives elsewhere: the metrics, claims and latency
//! statistics in `ptswarm-eval`, the plots and `report.md` in `ptswarm-report`.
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
//! | [`csv`] | [`write_csv`] / [`read_csv`]: long CSV (one row per tick and vehicle) for pandas and MATLAB, through the `csv` crate |
//! | [`fields`] | the 44 f64 fields of a [`VehicleRecord`] in one fixed order (digest, CSV, NaN checks) |
//! | [`error`] | [`TraceError`] |

#![warn(missing_docs)]

pub mod codec;
pub mod csv;
pub mod digest;
pub mod error;
pub mod fields;
pub mod reader;
pub mod record;
pub mod writer;

#[cfg(test)]
mod testutil;

pub use crate::csv::{
    csv_columns, read_csv, trace_file_to_csv, write_csv, write_csv_to, CsvTrace, CSV_COLUMN_COUNT,
};
pub use digest::{digest_ticks, TraceDigest};
pub use error::TraceError;
pub use fields::{vehicle_f64s, VEHICLE_F64_COLUMNS, VEHICLE_F64_COUNT};
pub use reader::{read_all, Trace, TraceEnd, TraceReader};
pub use record::{
    FaultRecord, Frame, Stage, TickRecord, TraceHeader, VehicleRecord, VehicleStatus, STAGE_COUNT,
    TRACE_LAYOUT_VERSION,
};
pub use writer::{TraceWriter, FLUSH_EVERY_TICKS};
