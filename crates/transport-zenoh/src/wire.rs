//! What a payload looks like on the network: a 24-byte header, then the payload's raw
//! `#[repr(C)]` bytes.
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 4 | magic `PTSZ` |
//! | 4 | 4 | layout fingerprint ([`fingerprint`]): `LAYOUT_VERSION`, payload size, endianness, pointer width |
//! | 8 | 8 | publisher id (random per publisher), little-endian |
//! | 16 | 8 | sequence number of the sample at that publisher, little-endian |
//!
//! The id and sequence let a subscriber drop, silently, the re-send of a sample it already
//! has (a publisher re-sends its last sample when a subscriber appears; Zenoh cannot address
//! the newcomer alone, iceoryx2's history can).
//!
//! Shared memory never leaves a machine, so iceoryx2 needs no such header; a Zenoh link may
//! join machines of another architecture, whose `#[repr(C)]` bytes mean something else. A
//! sample whose header or length does not match this build's is dropped as `bad_layout`
//! (architecture and endianness included), before any field is read.

use ptswarm_msgs::{Message, LAYOUT_VERSION};

/// The first four bytes of every sample.
pub const MAGIC: [u8; 4] = *b"PTSZ";
/// Header length.
pub const HEADER_LEN: usize = 24;
/// Length of the part of the header that must match exactly (magic and fingerprint).
const TYPE_LEN: usize = 8;

/// The layout fingerprint of `M` in this build: bits 0-15 the payload size, 16-23
/// [`LAYOUT_VERSION`], bit 24 big-endian, bits 25-31 the pointer width in bytes.
pub const fn fingerprint<M>() -> u32 {
    let size = core::mem::size_of::<M>() as u32 & 0xffff;
    let version = (LAYOUT_VERSION & 0xff) << 16;
    let big_endian = if cfg!(target_endian = "big") {
        1 << 24
    } else {
        0
    };
    let pointer = ((core::mem::size_of::<usize>() as u32) & 0x7f) << 25;
    size | version | big_endian | pointer
}

/// The header of `M`'s sample number `seq` of publisher `publisher` in this build.
pub fn header<M: Message>(publisher: u64, seq: u64) -> [u8; HEADER_LEN] {
    let mut h = [0; HEADER_LEN];
    h[..4].copy_from_slice(&MAGIC);
    // Always little-endian on the wire, so a big-endian peer's fingerprint reads as its own.
    h[4..8].copy_from_slice(&fingerprint::<M>().to_le_bytes());
    h[8..16].copy_from_slice(&publisher.to_le_bytes());
    h[16..].copy_from_slice(&seq.to_le_bytes());
    h
}

/// Header and payload bytes of `msg`.
pub fn encode<M: Message>(msg: &M, publisher: u64, seq: u64) -> Vec<u8> {
    let mut out = Vec::with_capacity(HEADER_LEN + core::mem::size_of::<M>());
    out.extend_from_slice(&header::<M>(publisher, seq));
    out.extend_from_slice(bytemuck::bytes_of(msg));
    out
}

/// Publisher id and sequence number of a sample (any type), if it is long enough.
pub fn origin(bytes: &[u8]) -> Option<(u64, u64)> {
    let id = u64::from_le_bytes(bytes.get(8..16)?.try_into().ok()?);
    let seq = u64::from_le_bytes(bytes.get(16..24)?.try_into().ok()?);
    Some((id, seq))
}

/// The payload in `bytes`, or `None` when the length, the magic or the layout differ.
pub fn decode<M: Message>(bytes: &[u8]) -> Option<M> {
    if bytes.len() != HEADER_LEN + core::mem::size_of::<M>()
        || bytes[..TYPE_LEN] != header::<M>(0, 0)[..TYPE_LEN]
    {
        return None;
    }
    bytemuck::try_pod_read_unaligned::<M>(&bytes[HEADER_LEN..]).ok()
}

#[cfg(test)]
mod tests {
    use super::*;
    use ptswarm_msgs::{CmdMsg, StateMsg};

    #[test]
    fn round_trip_and_rejections_works() {
        let s = StateMsg {
            tick: 7,
            ..Default::default()
        };
        let bytes = encode(&s, 7, 3);
        assert_eq!(decode::<StateMsg>(&bytes), Some(s));
        assert_eq!(origin(&bytes), Some((7, 3)));
        // Another type of the same run: other size, refused.
        assert_eq!(decode::<CmdMsg>(&bytes), None);
        // Truncated, foreign magic, another layout version or endianness.
        assert_eq!(decode::<StateMsg>(&bytes[..bytes.len() - 1]), None);
        let mut foreign = bytes.clone();
        foreign[0] = b'X';
        assert_eq!(decode::<StateMsg>(&foreign), None);
        let mut other = bytes.clone();
        other[4 + 3] ^= 1; // the big-endian bit
        assert_eq!(decode::<StateMsg>(&other), None);
        let mut version = bytes;
        version[4 + 2] ^= 0xff;
        assert_eq!(decode::<StateMsg>(&version), None);
    }
}
