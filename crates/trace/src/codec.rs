//! The one place that knows how a [`Frame`] becomes bytes: bincode 2 through serde with the
//! standard configuration, prefixed by its length as a little-endian `u32`.
//!
//! A trace file is [`MAGIC`] followed by frames, each `u32 LE payload length` + payload.

use serde::Serialize;

use crate::record::{FaultRecord, Frame, TickRecord, TraceHeader};
use crate::TraceError;

/// The first 8 bytes of every trace file.
pub const MAGIC: [u8; 8] = *b"PTSWTRC1";

/// Size of the length prefix of a frame (bytes).
pub const LEN_PREFIX: usize = 4;

/// Largest payload a reader accepts; a longer length prefix is treated as corruption.
pub const MAX_FRAME_LEN: u32 = 1 << 30;

fn config() -> bincode::config::Configuration {
    bincode::config::standard()
}

/// A borrowed mirror of [`Frame`] (same variants, same order), so that the writer can encode a
/// tick without cloning it. Serde encodes `&T` exactly as `T`, and `&str` exactly as `String`.
#[derive(Serialize)]
pub(crate) enum FrameRef<'a> {
    Header(&'a TraceHeader),
    Tick(&'a TickRecord),
    Fault(&'a FaultRecord),
    End { ticks: u64, digest: &'a str },
}

impl<'a> From<&'a Frame> for FrameRef<'a> {
    fn from(frame: &'a Frame) -> Self {
        match frame {
            Frame::Header(h) => FrameRef::Header(h),
            Frame::Tick(t) => FrameRef::Tick(t),
            Frame::Fault(f) => FrameRef::Fault(f),
            Frame::End { ticks, digest } => FrameRef::End {
                ticks: *ticks,
                digest,
            },
        }
    }
}

/// Appends one complete frame (length prefix + payload) to `out`.
pub(crate) fn append_frame(frame: FrameRef<'_>, out: &mut Vec<u8>) -> Result<(), TraceError> {
    let start = out.len();
    out.extend_from_slice(&[0; LEN_PREFIX]);
    if let Err(e) = bincode::serde::encode_into_std_write(&frame, out, config()) {
        out.truncate(start);
        return Err(TraceError::Encode {
            message: e.to_string(),
        });
    }
    let len = out.len() - start - LEN_PREFIX;
    if len > MAX_FRAME_LEN as usize {
        out.truncate(start);
        return Err(TraceError::Encode {
            message: format!("frame of {len} bytes is longer than {MAX_FRAME_LEN} bytes"),
        });
    }
    let len = len as u32;
    out[start..start + LEN_PREFIX].copy_from_slice(&len.to_le_bytes());
    Ok(())
}

/// Encodes one complete frame: length prefix + payload.
pub fn encode_frame(frame: &Frame) -> Result<Vec<u8>, TraceError> {
    let mut out = Vec::new();
    append_frame(frame.into(), &mut out)?;
    Ok(out)
}

/// Decodes one payload (the bytes after the length prefix); all bytes must be used.
pub fn decode_payload(payload: &[u8]) -> Result<Frame, TraceError> {
    let (frame, used): (Frame, usize) = bincode::serde::decode_from_slice(payload, config())
        .map_err(|e| TraceError::Decode {
            message: e.to_string(),
        })?;
    if used != payload.len() {
        return Err(TraceError::Decode {
            message: format!("frame uses {used} of its {} bytes", payload.len()),
        });
    }
    Ok(frame)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::{sample_fault, sample_header, sample_tick};

    #[test]
    fn codec_borrowed_frame_matches_owned_frame_works() {
        let frames = [
            Frame::Header(sample_header(2)),
            Frame::Tick(sample_tick(7, 2)),
            Frame::Fault(sample_fault()),
            Frame::End {
                ticks: 9,
                digest: "ab".into(),
            },
        ];
        for frame in &frames {
            let sut = encode_frame(frame).unwrap();
            let owned = bincode::serde::encode_to_vec(frame, config()).unwrap();
            assert_eq!(&sut[LEN_PREFIX..], &owned[..], "{frame:?}");
            let len = u32::from_le_bytes(sut[..LEN_PREFIX].try_into().unwrap()) as usize;
            assert_eq!(len, owned.len());
            assert_eq!(&decode_payload(&sut[LEN_PREFIX..]).unwrap(), frame);
        }
    }

    #[test]
    fn codec_rejects_trailing_bytes_works() {
        let mut sut = encode_frame(&Frame::Fault(sample_fault())).unwrap();
        sut.push(0);
        assert!(decode_payload(&sut[LEN_PREFIX..]).is_err());
    }
}
