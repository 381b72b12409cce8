//! The wire format: one datagram is exactly one `#[repr(C)]` payload of [`ptswarm_msgs`], its raw
//! bytes, native-endian, with the layout documented there. The payload type is told by the
//! datagram's length (every payload size is distinct, checked at compile time), so a C or
//! Python client needs nothing but the struct and `sendto(2)`. The checks a receiver makes are
//! those of the iceoryx2 transport, in the same order: layout version, run tag, sender, finite.

use ptswarm_msgs::{ClockMsg, CmdMsg, PingMsg, ShareMsg, StateMsg, TelemetryMsg, LAYOUT_VERSION};
use ptswarm_transport::DropCounters;

/// A payload that may be sent as its raw bytes.
///
/// # Safety
/// The type is `#[repr(C)]`, has no padding bytes and no field with invalid bit patterns (only
/// integers, floats and arrays of them), so every byte sequence of its size is a valid value.
pub(crate) unsafe trait Wire: Copy {}

// SAFETY: every payload of ptswarm-msgs is #[repr(C)] with explicit `reserved*` fields instead of
// padding (layout tests in ptswarm-msgs) and only u8/u32/u64/f64 fields.
unsafe impl Wire for StateMsg {}
// SAFETY: as above.
unsafe impl Wire for ClockMsg {}
// SAFETY: as above.
unsafe impl Wire for ShareMsg {}
// SAFETY: as above.
unsafe impl Wire for CmdMsg {}
// SAFETY: as above.
unsafe impl Wire for TelemetryMsg {}
// SAFETY: as above.
unsafe impl Wire for PingMsg {}

/// The largest payload (the telemetry snapshot).
pub(crate) const MAX_PAYLOAD: usize = core::mem::size_of::<TelemetryMsg>();

const SIZES: [usize; 6] = [
    core::mem::size_of::<StateMsg>(),
    core::mem::size_of::<ClockMsg>(),
    core::mem::size_of::<ShareMsg>(),
    core::mem::size_of::<CmdMsg>(),
    core::mem::size_of::<TelemetryMsg>(),
    core::mem::size_of::<PingMsg>(),
];

const _: () = {
    let mut i = 0;
    while i < SIZES.len() {
        let mut j = i + 1;
        while j < SIZES.len() {
            assert!(SIZES[i] != SIZES[j], "two payloads have the same size");
            j += 1;
        }
        assert!(SIZES[i] <= MAX_PAYLOAD);
        i += 1;
    }
};

/// The raw bytes of a payload.
pub(crate) fn bytes_of<T: Wire>(msg: &T) -> &[u8] {
    // SAFETY: `T: Wire` has no padding, so all `size_of::<T>()` bytes are initialised.
    unsafe {
        core::slice::from_raw_parts((msg as *const T).cast::<u8>(), core::mem::size_of::<T>())
    }
}

/// A payload from exactly `size_of::<T>()` bytes.
pub(crate) fn read<T: Wire>(bytes: &[u8]) -> Option<T> {
    if bytes.len() != core::mem::size_of::<T>() {
        return None;
    }
    // SAFETY: the length matches and every bit pattern is a valid `T` (`Wire`); the read is
    // unaligned-safe.
    Some(unsafe { core::ptr::read_unaligned(bytes.as_ptr().cast::<T>()) })
}

/// True when a datagram of `len` bytes carries a `T`.
pub(crate) fn is<T: Wire>(len: usize) -> bool {
    len == core::mem::size_of::<T>()
}

/// Why a sample was dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum DropReason {
    ForeignRun,
    StaleTick,
    FutureTick,
    NonFinite,
    BadLayout,
    WrongSender,
}

/// Counts a drop.
pub(crate) fn count(drops: &mut DropCounters, reason: DropReason) {
    let counter = match reason {
        DropReason::ForeignRun => &mut drops.foreign_run,
        DropReason::StaleTick => &mut drops.stale_tick,
        DropReason::FutureTick => &mut drops.future_tick,
        DropReason::NonFinite => &mut drops.non_finite,
        DropReason::BadLayout => &mut drops.bad_layout,
        DropReason::WrongSender => &mut drops.wrong_sender,
    };
    *counter += 1;
}

/// A payload a receiver checks before looking at its tick.
pub(crate) trait Checked {
    fn layout_version(&self) -> u32;
    fn run_tag(&self) -> u64;
    fn finite(&self) -> bool;

    /// Checks layout version, run tag, `sender_ok` (the claimed origin against the datagram's
    /// source path) and finiteness, in that order.
    fn check(&self, run_tag: u64, sender_ok: impl FnOnce(&Self) -> bool) -> Result<(), DropReason> {
        if self.layout_version() != LAYOUT_VERSION {
            Err(DropReason::BadLayout)
        } else if self.run_tag() != run_tag {
            Err(DropReason::ForeignRun)
        } else if !sender_ok(self) {
            Err(DropReason::WrongSender)
        } else if !self.finite() {
            Err(DropReason::NonFinite)
        } else {
            Ok(())
        }
    }
}

macro_rules! checked {
    ($t:ty, $finite:expr) => {
        impl Checked for $t {
            fn layout_version(&self) -> u32 {
                self.layout_version
            }
            fn run_tag(&self) -> u64 {
                self.run_tag
            }
            fn finite(&self) -> bool {
                #[allow(clippy::redundant_closure_call)]
                ($finite)(self)
            }
        }
    };
}

checked!(StateMsg, StateMsg::is_finite);
checked!(CmdMsg, CmdMsg::is_finite);
checked!(ShareMsg, ShareMsg::is_finite);
checked!(ClockMsg, ClockMsg::is_finite);
checked!(PingMsg, |_: &PingMsg| true);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wire_round_trips_works() {
        let sut = CmdMsg {
            tick: 42,
            thrust: 1.5,
            stamps: [1, 2, 3, 4, 5, 6, 7, 8],
            ..CmdMsg::default()
        };
        let bytes = bytes_of(&sut);
        assert_eq!(bytes.len(), 328);
        assert_eq!(read::<CmdMsg>(bytes), Some(sut));
        assert_eq!(read::<CmdMsg>(&bytes[1..]), None);
        assert!(is::<CmdMsg>(328) && !is::<StateMsg>(328));
    }

    #[test]
    fn check_order_works() {
        let ok = ShareMsg {
            run_tag: 7,
            ..ShareMsg::default()
        };
        assert_eq!(ok.check(7, |_| true), Ok(()));
        assert_eq!(ok.check(8, |_| true), Err(DropReason::ForeignRun));
        assert_eq!(ok.check(7, |_| false), Err(DropReason::WrongSender));
        let bad = ShareMsg {
            layout_version: 99,
            ..ok
        };
        assert_eq!(bad.check(8, |_| false), Err(DropReason::BadLayout));
        let nan = ShareMsg {
            x1: [f64::NAN, 0.0, 0.0],
            ..ok
        };
        assert_eq!(nan.check(7, |_| true), Err(DropReason::NonFinite));
    }
}
