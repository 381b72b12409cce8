//! [`TraceReader`] iterates the frames of `trace.bin`; [`read_all`] loads a whole trace.
//!
//! A trace whose writer was killed ends with at most one partial frame. The reader stops cleanly
//! before it and reports [`TraceReader::truncated`]; every complete frame before it is returned.

use std::fs::File;
use std::io::{BufReader, ErrorKind, Read};
use std::path::{Path, PathBuf};

use crate::codec::{decode_payload, LEN_PREFIX, MAGIC, MAX_FRAME_LEN};
use crate::record::{FaultRecord, Frame, TickRecord, TraceHeader, TRACE_LAYOUT_VERSION};
use crate::TraceError;

/// Reads one trace file frame by frame. Opening reads and checks the magic and the header; the
/// iterator then yields the frames after the header, ending after the end frame, at the end of
/// the file, or before a truncated or corrupt frame (then [`TraceReader::truncated`] is true).
/// Only genuine I/O errors are yielded as `Err`. Frames appended after [`TraceReader::open`]
/// (a run still writing) are not read: the reader stops at the length the file had then.
#[derive(Debug)]
pub struct TraceReader {
    input: BufReader<File>,
    path: PathBuf,
    header: TraceHeader,
    file_len: u64,
    offset: u64,
    truncated: bool,
    done: bool,
    buf: Vec<u8>,
}

/// Result of reading one frame at the current offset.
enum Next {
    Frame(Frame),
    Eof,
    Damaged,
}

impl TraceReader {
    /// Opens `path` and reads its magic and header.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, TraceError> {
        let path = path.as_ref().to_path_buf();
        let file = File::open(&path).map_err(TraceError::io("open", &path))?;
        let file_len = file
            .metadata()
            .map_err(TraceError::io("stat", &path))?
            .len();
        let mut input = BufReader::with_capacity(256 << 10, file);
        let mut magic = Vec::with_capacity(MAGIC.len());
        (&mut input)
            .take(MAGIC.len() as u64)
            .read_to_end(&mut magic)
            .map_err(TraceError::io("read", &path))?;
        if magic[..] != MAGIC[..magic.len()] {
            return Err(TraceError::BadMagic { path });
        }
        let mut sut = Self {
            input,
            path,
            header: placeholder_header(),
            file_len,
            offset: magic.len() as u64,
            truncated: false,
            done: false,
            buf: Vec::new(),
        };
        if magic.len() < MAGIC.len() {
            return Err(sut.missing_header("the file ends inside the magic"));
        }
        match sut.read_frame()? {
            Next::Frame(Frame::Header(header)) => sut.header = header,
            Next::Frame(_) => return Err(sut.missing_header("the first frame is not a header")),
            Next::Eof => return Err(sut.missing_header("the file ends after the magic")),
            Next::Damaged => return Err(sut.missing_header("the header frame is incomplete")),
        }
        if sut.header.layout_version != TRACE_LAYOUT_VERSION {
            return Err(TraceError::LayoutVersion {
                path: sut.path,
                found: sut.header.layout_version,
                expected: TRACE_LAYOUT_VERSION,
            });
        }
        Ok(sut)
    }

    fn missing_header(&self, reason: &str) -> TraceError {
        TraceError::MissingHeader {
            path: self.path.clone(),
            reason: reason.to_string(),
        }
    }

    /// The header frame.
    pub fn header(&self) -> &TraceHeader {
        &self.header
    }

    /// The file being read.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// True once the iterator stopped before a partial or undecodable frame.
    pub fn truncated(&self) -> bool {
        self.truncated
    }

    /// Bytes of the file up to the end of the last complete frame read so far.
    pub fn valid_len(&self) -> u64 {
        self.offset
    }

    fn read_frame(&mut self) -> Result<Next, TraceError> {
        let remaining = self.file_len.saturating_sub(self.offset);
        if remaining == 0 {
            return Ok(Next::Eof);
        }
        if remaining < LEN_PREFIX as u64 {
            return Ok(Next::Damaged);
        }
        let mut len = [0u8; LEN_PREFIX];
        if !self.read_exact(&mut len)? {
            return Ok(Next::Damaged);
        }
        let len = u32::from_le_bytes(len);
        if len > MAX_FRAME_LEN || u64::from(len) > remaining - LEN_PREFIX as u64 {
            return Ok(Next::Damaged);
        }
        let mut buf = std::mem::take(&mut self.buf);
        buf.resize(len as usize, 0);
        let complete = self.read_exact(&mut buf);
        let next = match complete {
            Ok(true) => match decode_payload(&buf) {
                Ok(frame) => {
                    self.offset += (LEN_PREFIX + buf.len()) as u64;
                    Next::Frame(frame)
                }
                Err(_) => Next::Damaged,
            },
            Ok(false) => Next::Damaged,
            Err(e) => {
                self.buf = buf;
                return Err(e);
            }
        };
        self.buf = buf;
        Ok(next)
    }

    /// `read_exact` that reports a short file as `Ok(false)`.
    fn read_exact(&mut self, out: &mut [u8]) -> Result<bool, TraceError> {
        match self.input.read_exact(out) {
            Ok(()) => Ok(true),
            Err(e) if e.kind() == ErrorKind::UnexpectedEof => Ok(false),
            Err(e) => Err(TraceError::io("read", &self.path)(e)),
        }
    }
}

impl Iterator for TraceReader {
    type Item = Result<Frame, TraceError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        match self.read_frame() {
            Ok(Next::Frame(Frame::Header(_))) | Ok(Next::Damaged) => {
                // A second header can only be corruption.
                self.truncated = true;
                self.done = true;
                None
            }
            Ok(Next::Frame(frame)) => {
                if matches!(frame, Frame::End { .. }) {
                    self.done = true;
                }
                Some(Ok(frame))
            }
            Ok(Next::Eof) => {
                self.done = true;
                None
            }
            Err(e) => {
                self.done = true;
                Some(Err(e))
            }
        }
    }
}

fn placeholder_header() -> TraceHeader {
    TraceHeader {
        layout_version: 0,
        scenario: String::new(),
        mode: String::new(),
        protocol: String::new(),
        run_id: String::new(),
        dt: 0.0,
        duration_s: 0.0,
        record_every: 1,
        followers: Vec::new(),
    }
}

/// The end frame of a cleanly finished run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TraceEnd {
    /// Ticks integrated (every tick, recorded or not).
    pub ticks: u64,
    /// Hex digest over every tick (see [`crate::digest`]).
    pub digest: String,
}

/// A whole trace in memory.
#[derive(Debug, Clone, PartialEq)]
pub struct Trace {
    /// The header frame.
    pub header: TraceHeader,
    /// Every recorded tick, in file order.
    pub ticks: Vec<TickRecord>,
    /// Every fault, in file order.
    pub faults: Vec<FaultRecord>,
    /// The end frame; `None` if the writer did not finish (crash, kill).
    pub end: Option<TraceEnd>,
    /// True if a partial or corrupt last frame was dropped.
    pub truncated: bool,
}

impl Trace {
    /// Recomputes the digest over the recorded ticks and compares it with the end frame's.
    /// `None` when that is impossible: no end frame, or not every tick was recorded
    /// (`record_every > 1`, or fewer tick frames than the end frame counts).
    pub fn verify_digest(&self) -> Option<bool> {
        let end = self.end.as_ref()?;
        if self.header.record_every > 1 || self.ticks.len() as u64 != end.ticks {
            return None;
        }
        Some(crate::digest::digest_ticks(&self.ticks) == end.digest)
    }
}

/// Reads a whole trace file (see [`TraceReader`] for how a damaged tail is handled).
pub fn read_all(path: impl AsRef<Path>) -> Result<Trace, TraceError> {
    let mut reader = TraceReader::open(path)?;
    let mut trace = Trace {
        header: reader.header().clone(),
        ticks: Vec::new(),
        faults: Vec::new(),
        end: None,
        truncated: false,
    };
    for frame in reader.by_ref() {
        match frame? {
            Frame::Tick(t) => trace.ticks.push(t),
            Frame::Fault(f) => trace.faults.push(f),
            Frame::End { ticks, digest } => trace.end = Some(TraceEnd { ticks, digest }),
            Frame::Header(_) => unreachable!("the reader never yields a second header"),
        }
    }
    trace.truncated = reader.truncated();
    Ok(trace)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::codec::encode_frame;
    use crate::testutil::{sample_fault, sample_header, sample_tick, temp_dir};
    use crate::writer::TraceWriter;

    fn write_sample(path: &Path, ticks: u64) -> (Vec<TickRecord>, FaultRecord) {
        let header = sample_header(2);
        let mut sut = TraceWriter::create(path, &header).unwrap();
        let ticks: Vec<TickRecord> = (0..ticks).map(|k| sample_tick(k, 2)).collect();
        let fault = sample_fault();
        for (i, t) in ticks.iter().enumerate() {
            sut.write_tick(t).unwrap();
            if i == 1 {
                sut.write_fault(&fault).unwrap();
            }
        }
        sut.finish(ticks.len() as u64, "cafe").unwrap();
        (ticks, fault)
    }

    #[test]
    fn reader_round_trip_works() {
        let dir = temp_dir("round-trip");
        let path = dir.path().join("trace.bin");
        let (ticks, fault) = write_sample(&path, 5);
        let sut = read_all(&path).unwrap();
        assert_eq!(sut.header, sample_header(2));
        assert_eq!(sut.ticks, ticks);
        assert_eq!(sut.faults, vec![fault]);
        assert_eq!(
            sut.end,
            Some(TraceEnd {
                ticks: 5,
                digest: "cafe".into()
            })
        );
        assert!(!sut.truncated);
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[..8], b"PTSWTRC1");
    }

    #[test]
    fn reader_stops_at_truncation_at_every_byte_offset_works() {
        let dir = temp_dir("truncate");
        let full_path = dir.path().join("full.bin");
        let (ticks, fault) = write_sample(&full_path, 6);
        let full = std::fs::read(&full_path).unwrap();

        // Frame boundaries: magic, header, tick0, tick1, fault, tick2..tick5, end.
        let mut frames = vec![Frame::Header(sample_header(2))];
        for (i, t) in ticks.iter().enumerate() {
            frames.push(Frame::Tick(t.clone()));
            if i == 1 {
                frames.push(Frame::Fault(fault.clone()));
            }
        }
        frames.push(Frame::End {
            ticks: 6,
            digest: "cafe".into(),
        });
        let mut ends = vec![];
        let mut at = MAGIC.len();
        for f in &frames {
            at += encode_frame(f).unwrap().len();
            ends.push(at);
        }
        assert_eq!(at, full.len());

        let cut_path = dir.path().join("cut.bin");
        let from = ends[ends.len() - 4]; // the last three frames, byte by byte
        for cut in from..=full.len() {
            std::fs::write(&cut_path, &full[..cut]).unwrap();
            let sut = read_all(&cut_path).unwrap();
            let complete = ends.iter().filter(|&&e| e <= cut).count() - 1; // minus header
            let expected: Vec<&Frame> = frames[1..=complete].iter().collect();
            let got_ticks = expected
                .iter()
                .filter(|f| matches!(f, Frame::Tick(_)))
                .count();
            assert_eq!(sut.ticks.len(), got_ticks, "cut at {cut}");
            assert_eq!(sut.ticks[..], ticks[..got_ticks], "cut at {cut}");
            assert_eq!(sut.faults.len(), 1, "cut at {cut}");
            assert_eq!(sut.end.is_some(), cut == full.len(), "cut at {cut}");
            assert_eq!(sut.truncated, !ends.contains(&cut), "cut at {cut}");
        }
    }

    #[test]
    fn reader_verifies_the_end_digest_works() {
        let dir = temp_dir("verify");
        let path = dir.path().join("trace.bin");
        let ticks: Vec<TickRecord> = (0..4).map(|k| sample_tick(k, 2)).collect();
        let digest = crate::digest::digest_ticks(&ticks);
        let mut w = TraceWriter::create(&path, &sample_header(2)).unwrap();
        for t in &ticks {
            w.write_tick(t).unwrap();
        }
        w.finish(4, &digest).unwrap();
        let mut sut = read_all(&path).unwrap();
        assert_eq!(sut.verify_digest(), Some(true));
        sut.ticks[2].vehicles[1].s[0] += 1e-12;
        assert_eq!(sut.verify_digest(), Some(false));
        sut.ticks.pop();
        assert_eq!(sut.verify_digest(), None);
    }

    #[test]
    fn reader_stops_at_corrupt_last_frame_works() {
        let dir = temp_dir("corrupt");
        let path = dir.path().join("trace.bin");
        let (ticks, _) = write_sample(&path, 3);
        let mut bytes = std::fs::read(&path).unwrap();
        let end_len = encode_frame(&Frame::End {
            ticks: 3,
            digest: "cafe".into(),
        })
        .unwrap()
        .len();
        let end_at = bytes.len() - end_len;
        bytes[end_at + LEN_PREFIX] = 200; // no such variant
        std::fs::write(&path, &bytes).unwrap();
        let sut = read_all(&path).unwrap();
        assert_eq!(sut.ticks, ticks);
        assert!(sut.truncated);
        assert!(sut.end.is_none());

        // An absurd length prefix is corruption too, not an allocation.
        bytes[end_at..end_at + LEN_PREFIX].copy_from_slice(&u32::MAX.to_le_bytes());
        std::fs::write(&path, &bytes).unwrap();
        let mut reader = TraceReader::open(&path).unwrap();
        assert_eq!(reader.by_ref().count(), 4);
        assert!(reader.truncated());
        assert_eq!(reader.valid_len(), end_at as u64);
    }

    #[test]
    fn writer_flushes_every_100_ticks_works() {
        let dir = temp_dir("flush");
        let path = dir.path().join("trace.bin");
        let mut sut = TraceWriter::create(&path, &sample_header(1)).unwrap();
        assert_eq!(read_all(&path).unwrap().ticks.len(), 0);
        for k in 0..250 {
            sut.write_tick(&sample_tick(k, 1)).unwrap();
        }
        // What a SIGKILL now would leave: everything up to the last multiple of 100.
        let on_disk = read_all(&path).unwrap();
        assert_eq!(on_disk.ticks.len(), 200);
        assert!(!on_disk.truncated);
        assert!(on_disk.end.is_none());
        sut.write_fault(&sample_fault()).unwrap();
        let on_disk = read_all(&path).unwrap();
        assert_eq!((on_disk.ticks.len(), on_disk.faults.len()), (250, 1));
        assert_eq!(sut.ticks_written(), 250);
        sut.finish(250, "00").unwrap();
        assert!(read_all(&path).unwrap().end.is_some());
    }

    #[test]
    fn reader_rejects_bad_files_works() {
        let dir = temp_dir("bad");
        let path = dir.path().join("trace.bin");
        std::fs::write(&path, b"NOTATRACE").unwrap();
        assert!(matches!(
            TraceReader::open(&path),
            Err(TraceError::BadMagic { .. })
        ));
        for bytes in [
            &b""[..],
            &b"PTSW"[..],
            &b"PTSWTRC1"[..],
            &b"PTSWTRC1\x05\0\0\0ab"[..],
        ] {
            std::fs::write(&path, bytes).unwrap();
            assert!(
                matches!(
                    TraceReader::open(&path),
                    Err(TraceError::MissingHeader { .. })
                ),
                "{bytes:?}"
            );
        }
        let mut header = sample_header(1);
        header.layout_version = TRACE_LAYOUT_VERSION + 1;
        drop(TraceWriter::create(&path, &header).unwrap());
        assert!(matches!(
            TraceReader::open(&path),
            Err(TraceError::LayoutVersion { .. })
        ));
        assert!(matches!(
            TraceReader::open(dir.path().join("absent.bin")),
            Err(TraceError::Io { .. })
        ));
    }
}
