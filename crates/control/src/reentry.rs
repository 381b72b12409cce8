//! Safe re-entry of a follower into a running formation: after a loss (its vehicle flown by
//! the failsafe, landing under the x-y of the loss) or a cut-off (its formation point held while
//! the formation moved on), the vehicle is somewhere off its slot, possibly inside the others'
//! altitude band and next to another vehicle's slot. Converging straight to the slot flies
//! through whoever is in the way.
//!
//! [`ReEntry`] instead shifts the follower's formation offset by `r(t)` (relative to its slot,
//! in the formation's frame: the consensus then drives `P -> P_d + Delta + r`) along three legs
//! that keep it out of the other vehicles' way:
//!
//! 1. **vertical** in its current column, to a traverse altitude `clearance` below the lowest
//!    (or above the highest) slot of the other followers over the rest of the run;
//! 2. **horizontal** at that altitude to its own column (everybody else is at least
//!    `clearance` above or below);
//! 3. **vertical** into its slot, in its own column (the others' columns are at their slot
//!    spacing).
//!
//! It starts at `r0`, the follower's current offset from its slot (so the consensus error does
//! not jump), and ends at `r = 0` (the formation's own law again). Each leg is a quintic
//! smoothstep: position, velocity and acceleration are continuous, the speed peaks at
//! [`ReEntryParams::speed`]. A vehicle already within [`ReEntryParams::direct_within`] of its
//! column goes straight (one leg). Below the traverse altitude the ground is respected: if the
//! lower traverse would come within [`ReEntryParams::ground`] of `z = 0`, it goes above.
//!
//! Pure math: time is an argument, the other slots are data.
//!
//! ```
//! use ptswarm_control::reentry::{ReEntry, ReEntryParams};
//! use ptswarm_control::{FormationParams, FormationSlot, FormationSpacing};
//! let slot = |d: [f64; 3]| FormationSpacing::new(
//!     FormationSlot { delta0: d, delta_inf: d }, FormationParams::default());
//! let own = slot([-1.0, 1.0, 1.0]);
//! let others = [slot([1.0, 1.0, 0.5]), slot([-1.0, -1.0, 0.5])];
//! // 2 m behind its slot and 1.5 m below it (its slot is at 11 m).
//! let sut = ReEntry::plan(20.0, [0.0, -2.0, -1.5], 11.0, &own, &others, &ReEntryParams::default());
//! let (r, v) = sut.at(sut.end());
//! assert!(r.iter().chain(&v).all(|x| x.abs() < 1e-12));
//! // The traverse altitude is 1 m below the others' lowest slot (0.5 m): 1.5 m below its own.
//! assert_eq!(sut.waypoints()[1], [0.0, -2.0, -1.5]);
//! ```

use crate::formation::FormationSpacing;

/// How a follower re-enters the formation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReEntryParams {
    /// Vertical distance kept from the other followers' slots while traversing (m).
    pub clearance: f64,
    /// Lowest altitude of a traverse below the formation (m above `z = 0`).
    pub ground: f64,
    /// Peak speed of each leg (m/s).
    pub speed: f64,
    /// A follower whose horizontal offset from its slot is below this goes straight (m).
    pub direct_within: f64,
}

impl Default for ReEntryParams {
    /// 1 m clearance, 1 m above the ground, 1.5 m/s, straight within 0.25 m.
    fn default() -> Self {
        Self {
            clearance: 1.0,
            ground: 1.0,
            speed: 1.5,
            direct_within: 0.25,
        }
    }
}

/// One leg: from `a` to `b` over `[t0, t0 + dur]`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Leg {
    t0: f64,
    dur: f64,
    a: [f64; 3],
    b: [f64; 3],
}

/// Quintic smoothstep `s(x) = 10x^3 - 15x^4 + 6x^5` and `s'(x)` on `[0, 1]`.
fn smoothstep(x: f64) -> (f64, f64) {
    let x = x.clamp(0.0, 1.0);
    let x2 = x * x;
    (
        x2 * x * (10.0 - 15.0 * x + 6.0 * x2),
        30.0 * x2 * (1.0 - 2.0 * x + x2),
    )
}

/// The peak of `s'` (15/8): a leg of length `L` at peak speed `v` lasts `15 L / (8 v)`.
const PEAK: f64 = 1.875;

/// The re-entry offset `r(t)` of one follower (see the [module docs](self)).
#[derive(Debug, Clone, PartialEq)]
pub struct ReEntry {
    waypoints: Vec<[f64; 3]>,
    legs: Vec<Leg>,
    t0: f64,
}

/// The range of `Delta_z` of `slot` from `t` on (Delta is monotone between `Delta(t)` and
/// `DeltaInf`, Eq. 15).
fn z_range(slot: &FormationSpacing, t: f64) -> (f64, f64) {
    let now = slot.at(t).0[2];
    let end = slot.at(f64::INFINITY).0[2];
    (now.min(end), now.max(end))
}

impl ReEntry {
    /// Plans a re-entry starting at `t0` from the offset `r0 = P - (P_d + Delta(t0))` of a
    /// follower whose slot is `own` and currently at altitude `slot_z` (m), among the other
    /// followers' slots `others`.
    pub fn plan(
        t0: f64,
        r0: [f64; 3],
        slot_z: f64,
        own: &FormationSpacing,
        others: &[FormationSpacing],
        p: &ReEntryParams,
    ) -> Self {
        let horizontal = r0[0].hypot(r0[1]);
        let mut waypoints = vec![r0];
        if horizontal >= p.direct_within && !others.is_empty() {
            let (own_lo, own_hi) = z_range(own, t0);
            let (lo, hi) = others
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |acc, s| {
                    let (a, b) = z_range(s, t0);
                    (acc.0.min(a), acc.1.max(b))
                });
            // Traverse altitudes relative to the own slot, valid whatever Delta does from now.
            let below = lo - own_hi - p.clearance;
            let above = hi - own_lo + p.clearance;
            let below_ok = slot_z + below >= p.ground;
            let z = if below_ok && r0[2] <= 0.5 * (below + above) {
                below
            } else {
                above
            };
            waypoints.push([r0[0], r0[1], z]);
            waypoints.push([0.0, 0.0, z]);
        }
        waypoints.push([0.0; 3]);
        let mut legs = Vec::with_capacity(waypoints.len() - 1);
        let mut t = t0;
        for w in waypoints.windows(2) {
            let len = (0..3)
                .map(|k| (w[1][k] - w[0][k]).powi(2))
                .sum::<f64>()
                .sqrt();
            if len < 1e-9 {
                continue;
            }
            let dur = PEAK * len / p.speed.max(1e-3);
            legs.push(Leg {
                t0: t,
                dur,
                a: w[0],
                b: w[1],
            });
            t += dur;
        }
        Self {
            waypoints,
            legs,
            t0,
        }
    }

    /// `(r, r')` at time `t`: `r0` before the start, `0` after the end.
    pub fn at(&self, t: f64) -> ([f64; 3], [f64; 3]) {
        let Some(first) = self.legs.first() else {
            return ([0.0; 3], [0.0; 3]);
        };
        if t <= first.t0 {
            return (first.a, [0.0; 3]);
        }
        for leg in &self.legs {
            if t < leg.t0 + leg.dur {
                let (s, ds) = smoothstep((t - leg.t0) / leg.dur);
                let mut r = [0.0; 3];
                let mut v = [0.0; 3];
                for k in 0..3 {
                    let d = leg.b[k] - leg.a[k];
                    r[k] = leg.a[k] + d * s;
                    v[k] = d * ds / leg.dur;
                }
                return (r, v);
            }
        }
        ([0.0; 3], [0.0; 3])
    }

    /// When it starts (s).
    pub fn start(&self) -> f64 {
        self.t0
    }

    /// When `r` reaches 0 (s).
    pub fn end(&self) -> f64 {
        self.legs.last().map_or(self.t0, |l| l.t0 + l.dur)
    }

    /// The corners of the path: `r0`, (the traverse's start and end,) `0`.
    pub fn waypoints(&self) -> &[[f64; 3]] {
        &self.waypoints
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formation::FormationSlot;
    use crate::params::FormationParams;

    fn slot(d0: [f64; 3], dinf: [f64; 3]) -> FormationSpacing {
        FormationSpacing::new(
            FormationSlot {
                delta0: d0,
                delta_inf: dinf,
            },
            FormationParams::default(),
        )
    }

    /// The paper's slots (Sec. 4.1): F2's own and F1, F3, F4's.
    fn paper() -> (FormationSpacing, Vec<FormationSpacing>) {
        (
            slot([-3.0, 3.0, 2.0], [-1.0, 1.0, 1.0]),
            vec![
                slot([3.5, 3.5, 2.0], [1.0, 1.0, 0.5]),
                slot([-3.5, -3.5, 1.5], [-1.0, -1.0, 0.5]),
                slot([4.0, -4.0, 2.5], [1.0, -1.0, 1.0]),
            ],
        )
    }

    #[test]
    fn reentry_starts_at_r0_ends_at_zero_and_is_smooth_works() {
        let (own, others) = paper();
        let p = ReEntryParams::default();
        let r0 = [1.2, -2.0, -3.0];
        let sut = ReEntry::plan(4.0, r0, 6.0, &own, &others, &p);
        assert_eq!(sut.at(4.0), (r0, [0.0; 3]));
        assert_eq!(sut.at(sut.end() + 1.0), ([0.0; 3], [0.0; 3]));
        // Continuous and within the peak speed everywhere (1 ms steps).
        let mut prev = sut.at(4.0).0;
        let mut t = 4.0;
        while t < sut.end() + 0.1 {
            t += 1e-3;
            let (r, v) = sut.at(t);
            let step = (0..3).map(|k| (r[k] - prev[k]).powi(2)).sum::<f64>().sqrt();
            assert!(step <= p.speed * 1e-3 * 1.0001, "jump {step} at {t}");
            let speed = v.iter().map(|x| x * x).sum::<f64>().sqrt();
            assert!(speed <= p.speed * 1.0001, "speed {speed} at {t}");
            prev = r;
        }
    }

    #[test]
    fn reentry_traverses_clear_of_the_other_slots_works() {
        let (own, others) = paper();
        let p = ReEntryParams::default();
        // 3 m behind its slot and 0.75 m below it: F3's slot (2 m in -y from F2's, 0.5 m
        // lower) is right on the straight line to the slot.
        let r0 = [0.0, -3.0, -0.75];
        let t0 = 20.0;
        let sut = ReEntry::plan(t0, r0, 11.0, &own, &others, &p);
        assert_eq!(sut.waypoints().len(), 4);
        let (d_own, _, _) = own.at(t0);
        let mut t = t0;
        while t <= sut.end() {
            let (r, _) = sut.at(t);
            let me = [d_own[0] + r[0], d_own[1] + r[1], d_own[2] + r[2]];
            for o in &others {
                let (d, _, _) = o.at(t);
                let dist = (0..3).map(|k| (me[k] - d[k]).powi(2)).sum::<f64>().sqrt();
                assert!(dist > 0.9, "{dist} m from a slot at {t}: r = {r:?}");
            }
            t += 1e-2;
        }
        // The straight line from r0 would pass through F3's slot: that is what is avoided.
        let f3 = others[1].at(t0).0;
        let closest_straight = (0..=100)
            .map(|k| {
                let s = k as f64 / 100.0;
                (0..3)
                    .map(|a| (d_own[a] + r0[a] * (1.0 - s) - f3[a]).powi(2))
                    .sum::<f64>()
                    .sqrt()
            })
            .fold(f64::INFINITY, f64::min);
        assert!(closest_straight < 0.1, "{closest_straight}");
    }

    #[test]
    fn reentry_goes_above_when_below_would_touch_the_ground_works() {
        let (own, others) = paper();
        let p = ReEntryParams::default();
        // Its slot is at 1.5 m: 1.5 m below it is the ground.
        let sut = ReEntry::plan(20.0, [2.0, 0.0, -1.0], 1.5, &own, &others, &p);
        let z = sut.waypoints()[1][2];
        assert!(z > 0.0, "{:?}", sut.waypoints());
        assert_eq!(z, 1.0 - 1.0 + p.clearance);
    }

    #[test]
    fn reentry_close_to_its_column_goes_straight_works() {
        let (own, others) = paper();
        let sut = ReEntry::plan(
            20.0,
            [0.1, 0.0, -0.5],
            11.0,
            &own,
            &others,
            &ReEntryParams::default(),
        );
        assert_eq!(sut.waypoints(), [[0.1, 0.0, -0.5], [0.0; 3]]);
        let empty = ReEntry::plan(
            20.0,
            [0.0; 3],
            11.0,
            &own,
            &others,
            &ReEntryParams::default(),
        );
        assert_eq!(empty.end(), 20.0);
        assert_eq!(empty.at(20.5), ([0.0; 3], [0.0; 3]));
    }
}
