//! [`TraceWriter`]: appends frames to `trace.bin`, flushing to the OS often enough that a crash
//! (even SIGKILL) of the writing process loses at most the last [`FLUSH_EVERY_TICKS`] ticks.

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::codec::{append_frame, FrameRef, MAGIC};
use crate::record::{FaultRecord, TickRecord, TraceHeader};
use crate::TraceError;

/// Tick frames are handed to the OS at least this often.
pub const FLUSH_EVERY_TICKS: u32 = 100;

/// Pending bytes above which the writer flushes early, whatever the tick count (8 MiB).
const FLUSH_ABOVE_BYTES: usize = 8 << 20;

/// The most a flush hands the OS in one `write` call (64 KiB).
///
/// A thread in a `write` that copies into the page cache keeps its CPU until the call is
/// done, whatever its policy: on this project's VM a SCHED_IDLE recorder writing 100 ticks
/// of a swarm of 64 (about 3 MiB) at once held its CPU for about 3 ms while the followers
/// woken on that CPU waited, every 100 ticks (docs/performance-log.md, 2026-12-24, 14:00
/// UTC). The return to user space between calls lets them run: in 64 KiB calls a waiting
/// follower gets the CPU back within one chunk's copy.
pub const WRITE_CHUNK: usize = 64 << 10;

/// Writes one trace file: magic, header, then tick and fault frames, then the end frame.
///
/// Frames are encoded into an in-process buffer and written to the file at each flush, in
/// calls of at most [`WRITE_CHUNK`] bytes. The header and every fault are flushed at once;
/// ticks at least every [`FLUSH_EVERY_TICKS`]; [`TraceWriter::finish`] also calls `fsync`. A
/// writer dropped without `finish` flushes what it holds (best effort) and leaves a trace
/// without an end frame.
#[derive(Debug)]
pub struct TraceWriter {
    file: Option<File>,
    path: PathBuf,
    pending: Vec<u8>,
    unflushed_ticks: u32,
    flush_every: u32,
    ticks_written: u64,
}

impl TraceWriter {
    /// Creates (or truncates) `path`, writes the magic and `header`, and flushes them.
    pub fn create(path: impl AsRef<Path>, header: &TraceHeader) -> Result<Self, TraceError> {
        let path = path.as_ref().to_path_buf();
        let file = File::create(&path).map_err(TraceError::io("create", &path))?;
        let mut sut = Self {
            file: Some(file),
            path,
            pending: Vec::with_capacity(64 << 10),
            unflushed_ticks: 0,
            flush_every: FLUSH_EVERY_TICKS,
            ticks_written: 0,
        };
        sut.pending.extend_from_slice(&MAGIC);
        append_frame(FrameRef::Header(header), &mut sut.pending)?;
        sut.flush()?;
        Ok(sut)
    }

    /// Flushes after every `n` tick frames instead of [`FLUSH_EVERY_TICKS`] (`n` is clamped to
    /// 1..=[`FLUSH_EVERY_TICKS`], so the crash guarantee always holds).
    pub fn set_flush_every(&mut self, n: u32) {
        self.flush_every = n.clamp(1, FLUSH_EVERY_TICKS);
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Tick frames written so far (flushed or not).
    pub fn ticks_written(&self) -> u64 {
        self.ticks_written
    }

    /// Appends one tick frame; flushes every [`FLUSH_EVERY_TICKS`] tick frames.
    pub fn write_tick(&mut self, tick: &TickRecord) -> Result<(), TraceError> {
        append_frame(FrameRef::Tick(tick), &mut self.pending)?;
        self.ticks_written += 1;
        self.unflushed_ticks += 1;
        if self.unflushed_ticks >= self.flush_every || self.pending.len() >= FLUSH_ABOVE_BYTES {
            self.flush()?;
        }
        Ok(())
    }

    /// Appends one fault frame and flushes at once (with every tick before it).
    pub fn write_fault(&mut self, fault: &FaultRecord) -> Result<(), TraceError> {
        append_frame(FrameRef::Fault(fault), &mut self.pending)?;
        self.flush()
    }

    /// Hands every pending frame to the OS (no `fsync`).
    pub fn flush(&mut self) -> Result<(), TraceError> {
        if let Some(file) = self.file.as_mut() {
            for chunk in self.pending.chunks(WRITE_CHUNK) {
                file.write_all(chunk)
                    .map_err(TraceError::io("write", &self.path))?;
            }
        }
        self.pending.clear();
        self.unflushed_ticks = 0;
        Ok(())
    }

    /// Writes the end frame (`ticks` integrated, hex `digest` over every tick), flushes and
    /// fsyncs the file.
    pub fn finish(mut self, ticks: u64, digest: &str) -> Result<(), TraceError> {
        append_frame(FrameRef::End { ticks, digest }, &mut self.pending)?;
        self.flush()?;
        if let Some(file) = self.file.take() {
            file.sync_all()
                .map_err(TraceError::io("fsync", &self.path))?;
        }
        Ok(())
    }
}

impl Drop for TraceWriter {
    fn drop(&mut self) {
        // Best effort: a writer dropped on an error path still leaves every complete frame.
        let _ = self.flush();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::{sample_header, sample_tick, temp_dir};

    /// Proves a flush larger than [`WRITE_CHUNK`] (99 ticks of 64 vehicles, a few MiB, held
    /// until `finish`, then written in many `write` calls) leaves the same frames, in order,
    /// as were written.
    #[test]
    fn a_flush_of_many_chunks_writes_every_frame_in_order_works() {
        let dir = temp_dir("chunks");
        let path = dir.path().join("trace.bin");
        let ticks: Vec<TickRecord> = (0..u64::from(FLUSH_EVERY_TICKS - 1))
            .map(|k| sample_tick(k, 64))
            .collect();
        let mut sut = TraceWriter::create(&path, &sample_header(64)).unwrap();
        for t in &ticks {
            sut.write_tick(t).unwrap();
        }
        let before = std::fs::metadata(&path).unwrap().len();
        sut.finish(ticks.len() as u64, "00").unwrap();
        let after = std::fs::metadata(&path).unwrap().len();
        assert!(
            after - before > 8 * WRITE_CHUNK as u64,
            "one flush of {} bytes",
            after - before
        );
        let read = crate::reader::read_all(&path).unwrap();
        assert!(!read.truncated);
        assert_eq!(read.ticks, ticks);
        assert_eq!(read.end.map(|e| e.ticks), Some(ticks.len() as u64));
    }
}
