//! [`TraceDigest`]: a SHA-256 over the simulated numbers of every tick, so that two runs (for
//! instance `ptswarm sim` and `ptswarm launch`) can be compared bit for bit without keeping
//! every tick.
//!
//! # Canonical encoding
//!
//! The hash starts with the 24 bytes `b"ptswarm-trace-digest-v1\n"`. Then, per tick, in order,
//! all little-endian: `tick` (u64), `t` (f64 bits), `leader_p` (3 f64), `leader_v` (3 f64), the
//! number of vehicles (u64), and for every vehicle its 44 f64 fields in declaration order of
//! [`VehicleRecord`] (`p, v, theta, omega, target, thrust, tau, tau_cmd, us, x2, x3, x4, s,
//! att_cmd, rotor_w2`), each as `to_bits().to_le_bytes()`, then `status` as one byte
//! (0 Active, 1 Lost, 2 CutOff). Wall-clock values (`stamps`, `tick_start_ns`) are left out:
//! they differ between runs that compute the same numbers.

use sha2::{Digest, Sha256};

use crate::fields::vehicle_f64s;
use crate::record::{TickRecord, VehicleRecord};

/// Domain prefix of the canonical encoding (its version).
pub const DIGEST_PREFIX: &[u8; 24] = b"ptswarm-trace-digest-v1\n";

/// Incremental SHA-256 over ticks; feed it every tick, recorded or not.
#[derive(Debug, Clone)]
pub struct TraceDigest {
    hasher: Sha256,
    buf: Vec<u8>,
    ticks: u64,
}

impl Default for TraceDigest {
    fn default() -> Self {
        Self::new()
    }
}

impl TraceDigest {
    /// A digest over no tick yet.
    pub fn new() -> Self {
        let mut hasher = Sha256::new();
        hasher.update(DIGEST_PREFIX);
        Self {
            hasher,
            buf: Vec::with_capacity(1024),
            ticks: 0,
        }
    }

    /// Adds one tick (see the module docs for the bytes hashed).
    pub fn update(&mut self, tick: &TickRecord) {
        let buf = &mut self.buf;
        buf.clear();
        buf.extend_from_slice(&tick.tick.to_le_bytes());
        push_f64s(buf, &[tick.t]);
        push_f64s(buf, &tick.leader_p);
        push_f64s(buf, &tick.leader_v);
        buf.extend_from_slice(&(tick.vehicles.len() as u64).to_le_bytes());
        for v in &tick.vehicles {
            push_vehicle(buf, v);
        }
        self.hasher.update(&self.buf);
        self.ticks += 1;
    }

    /// Ticks added so far.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// The lowercase hex SHA-256 (64 characters).
    pub fn finish(self) -> String {
        let bytes = self.hasher.finalize();
        let mut hex = String::with_capacity(2 * bytes.len());
        for b in bytes {
            hex.push(char::from_digit(u32::from(b >> 4), 16).unwrap_or('0'));
            hex.push(char::from_digit(u32::from(b & 0xf), 16).unwrap_or('0'));
        }
        hex
    }
}

/// The digest of a sequence of ticks.
pub fn digest_ticks<'a>(ticks: impl IntoIterator<Item = &'a TickRecord>) -> String {
    let mut d = TraceDigest::new();
    for t in ticks {
        d.update(t);
    }
    d.finish()
}

fn push_f64s(buf: &mut Vec<u8>, vals: &[f64]) {
    for x in vals {
        buf.extend_from_slice(&x.to_bits().to_le_bytes());
    }
}

fn push_vehicle(buf: &mut Vec<u8>, v: &VehicleRecord) {
    push_f64s(buf, &vehicle_f64s(v));
    buf.push(v.status as u8);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fields::{set_vehicle_f64s, VEHICLE_F64_COUNT};
    use crate::record::VehicleStatus;
    use crate::testutil::sample_tick;

    fn digest_of(t: &TickRecord) -> String {
        digest_ticks([t])
    }

    #[test]
    fn digest_changes_with_any_bit_of_any_field_works() {
        let base = sample_tick(3, 3);
        let reference = digest_of(&base);
        assert_eq!(reference.len(), 64);
        assert_eq!(reference, digest_of(&base.clone()));

        let mut t = base.clone();
        t.tick += 1;
        assert_ne!(digest_of(&t), reference);
        for k in 0..7 {
            let mut t = base.clone();
            let x = match k {
                0 => &mut t.t,
                1..=3 => &mut t.leader_p[k - 1],
                _ => &mut t.leader_v[k - 4],
            };
            *x = f64::from_bits(x.to_bits() ^ 1);
            assert_ne!(digest_of(&t), reference, "tick-level field {k}");
        }
        for vehicle in 0..3 {
            for field in 0..VEHICLE_F64_COUNT {
                let mut t = base.clone();
                let mut vals = vehicle_f64s(&t.vehicles[vehicle]);
                vals[field] = f64::from_bits(vals[field].to_bits() ^ 1);
                set_vehicle_f64s(&mut t.vehicles[vehicle], &vals);
                assert_ne!(digest_of(&t), reference, "vehicle {vehicle} field {field}");
            }
            let mut t = base.clone();
            t.vehicles[vehicle].status = VehicleStatus::Lost;
            assert_ne!(digest_of(&t), reference, "vehicle {vehicle} status");
        }
        let mut t = base.clone();
        t.vehicles.pop();
        assert_ne!(digest_of(&t), reference, "vehicle count");
    }

    #[test]
    fn digest_ignores_wall_clock_stamps_works() {
        let base = sample_tick(3, 2);
        let mut t = base.clone();
        t.tick_start_ns += 12345;
        for v in &mut t.vehicles {
            for s in &mut v.stamps {
                *s = s.wrapping_mul(31).wrapping_add(7);
            }
        }
        assert_ne!(t, base);
        assert_eq!(digest_of(&t), digest_of(&base));
    }

    #[test]
    fn digest_depends_on_tick_order_works() {
        let a = sample_tick(1, 2);
        let b = sample_tick(2, 2);
        assert_ne!(digest_ticks([&a, &b]), digest_ticks([&b, &a]));
        let mut d = TraceDigest::new();
        d.update(&a);
        d.update(&b);
        assert_eq!(d.ticks(), 2);
        assert_eq!(d.finish(), digest_ticks([&a, &b]));
    }
}
