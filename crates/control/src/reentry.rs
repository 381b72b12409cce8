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
//! It starts at the follower's current offset from its slot, `r0` and `r0'` ([`SlotOffset`]:
//! position and velocity, so neither consensus error jumps), and ends at `r = 0` (the
//! formation's own law again). Each leg is a quintic (position, velocity and acceleration
//! continuous) whose speed peaks at [`ReEntryParams::speed`]; leg 1 leaves `r0` at `r0'` and
//! takes that velocity offset out within [`ReEntryParams::accel`]: a vehicle held at rest
//! (landing, or holding a point) while the formation flies on at 1.6 m/s falls further behind
//! its slot before it has caught up with the formation's speed, and the corner of leg 1 is
//! where that leaves it. Started at rest instead, the share told the out-neighbours that the
//! formation stood still.
//!
//! The legs are a reference, and the vehicle lags it: the consensus gain is low (`k = 0.35`
//! in the paper), and a formation moving at 1.6 m/s leaves little speed to catch up with. A
//! leg after a corner therefore starts only once the vehicle has arrived there, within
//! [`ReEntryParams::settle`] along the axes the leg before moved in: at the traverse altitude
//! after leg 1, in its own column after leg 2 ([`ReEntry::step`] is told the tracking error
//! each tick). Until then the reference waits there, with zero velocity and acceleration.
//! Without that wait the climb of leg 3 began with the vehicle still 1.5-2 m short of its own
//! column, next to another vehicle's.
//!
//! A vehicle already within [`ReEntryParams::direct_within`] of its column (after the drift of
//! leg 1) goes straight (one leg). Below the traverse altitude the ground is respected: if the
//! lower traverse would come within [`ReEntryParams::ground`] of `z = 0`, it goes above.
//!
//! What it does not know: where the other vehicles are. The plan keeps clear of their
//! *slots*; early in a run, while the formation is still converging from the take-off points
//! (the first 1.5 s of the paper scenario), or when two followers re-enter at the same time
//! at one traverse altitude, the others are not at their slots. Both at once is the case
//! measured to fail: in the paper scenario F2's loss cuts F4 off, and F4 re-enters in the
//! tick F2 is back; for kills at 0.6-0.8 s and 1.4 s (rejoin 0.5 s later) the two traverse
//! at the same altitude below the formation and come within 0.27-0.35 m of each other.
//! Sending the cut-off follower over the top instead, or one clearance lower, was measured
//! and is worse (0.14-0.37 m to F3 on the way up; 0.04-0.24 m to F2 or F3): a formation still
//! converging is narrower than its slots, so a vertical leg in the current column passes
//! next to another vehicle. Traverse levels by heading (aviation's semicircular rule: a
//! follower whose traverse heads towards `-x` of the formation frame goes one clearance
//! further out) separate F2 from F4, but F4 still passes F3 within 0.37-0.39 m after the
//! kills at 0.6 and 1.4 s, and the longer climb leaves F2 0.22-0.37 m off its slot at the
//! end of the run after kills at 4.2-4.3 s (0.10-0.11 m without): not kept either.
//! Re-entering one at a time (a share bit says "re-entering"; the cut-off follower waits
//! while an in-neighbour nearer the leader re-enters) was measured on the same 56 kills
//! (0.5-6 s) and is worse both ways it can wait: holding its point, F4 falls 10-13 m behind
//! the formation and is still 6-16 m off its slot at 14 s; keeping its place relative to the
//! formation, it waits next to F3's slot and 31 of the 56 kills come within 0.5 m (F3-F4,
//! down to 0.09 m), against 4.
//!
//! Pure math: time is an argument, the other slots are data.
//!
//! ```
//! use ptswarm_control::reentry::{ReEntry, ReEntryParams, SlotOffset};
//! use ptswarm_control::{FormationParams, FormationSlot, FormationSpacing};
//! let slot = |d: [f64; 3]| FormationSpacing::new(
//!     FormationSlot { delta0: d, delta_inf: d }, FormationParams::default());
//! let own = slot([-1.0, 1.0, 1.0]);
//! let others = [slot([1.0, 1.0, 0.5]), slot([-1.0, -1.0, 0.5])];
//! // 2 m behind its slot and 1.5 m below it (its slot is at 11 m).
//! let sut = ReEntry::plan(20.0, SlotOffset::at_rest([0.0, -2.0, -1.5]), 11.0, &own, &others, &ReEntryParams::default());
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
    /// Peak acceleration with which the first leg takes out the vehicle's velocity offset
    /// from its slot (m/s^2).
    pub accel: f64,
    /// A follower whose horizontal offset from its slot is below this goes straight (m).
    pub direct_within: f64,
    /// The next leg starts once the vehicle is this close to the corner it waits at, along
    /// the axes the leg before moved in (m).
    pub settle: f64,
}

impl Default for ReEntryParams {
    /// 1 m clearance, 1 m above the ground, 1.5 m/s, 2 m/s^2, straight within 0.25 m, each
    /// corner reached within 0.25 m.
    fn default() -> Self {
        Self {
            clearance: 1.0,
            ground: 1.0,
            speed: 1.5,
            accel: 2.0,
            direct_within: 0.25,
            settle: 0.25,
        }
    }
}

/// Where a follower is relative to its formation slot: `p = P - (P_d + Delta)`,
/// `v = V - (P_d' + Delta')` (m, m/s).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SlotOffset {
    /// Position offset (m).
    pub p: [f64; 3],
    /// Velocity offset (m/s).
    pub v: [f64; 3],
}

impl SlotOffset {
    /// Offset `p` at the slot's velocity.
    pub fn at_rest(p: [f64; 3]) -> Self {
        Self { p, v: [0.0; 3] }
    }
}

/// What a vehicle must have reached, within [`ReEntryParams::settle`], before the leg after
/// a corner starts.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Arrive {
    /// The corner's altitude (`|e_z|`): the end of the vertical leg.
    Altitude,
    /// The corner's column (`|e_xy|`): the end of the traverse.
    Column,
    /// The corner itself.
    Point,
}

/// One leg: from `a` (leaving it at velocity `va`) to `b` (at rest) over `[t0, t0 + dur]`,
/// axis `k` within its first `axis_dur[k]` seconds.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Leg {
    t0: f64,
    dur: f64,
    axis_dur: [f64; 3],
    a: [f64; 3],
    b: [f64; 3],
    va: [f64; 3],
    arrive: Arrive,
}

impl Leg {
    /// A leg from rest to rest, every axis over `dur`.
    fn rest(t0: f64, dur: f64, a: [f64; 3], b: [f64; 3], arrive: Arrive) -> Self {
        Self {
            t0,
            dur,
            axis_dur: [dur; 3],
            a,
            b,
            va: [0.0; 3],
            arrive,
        }
    }

    /// How far `error` is from what this leg's end must reach ([`Arrive`]).
    fn off(&self, error: [f64; 3]) -> f64 {
        let (h, v) = (error[0].hypot(error[1]), error[2].abs());
        match self.arrive {
            Arrive::Altitude => v,
            Arrive::Column => h,
            Arrive::Point => h.hypot(v),
        }
    }

    /// `(r, r')` at time `t` within the leg.
    fn at(&self, t: f64) -> ([f64; 3], [f64; 3]) {
        let mut r = self.b;
        let mut v = [0.0; 3];
        for k in 0..3 {
            let dur = self.axis_dur[k];
            if dur <= 0.0 {
                continue;
            }
            let x = ((t - self.t0) / dur).clamp(0.0, 1.0);
            let (s, ds) = smoothstep(x);
            let (h, dh) = velocity_basis(x);
            let d = self.b[k] - self.a[k];
            r[k] = self.a[k] + d * s + self.va[k] * dur * h;
            v[k] = d * ds / dur + self.va[k] * dh;
        }
        (r, v)
    }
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

/// The quintic Hermite basis of a unit initial velocity, `h(x) = x - 6x^3 + 8x^4 - 3x^5`, and
/// `h'(x)`: `h(0) = h(1) = 0`, `h'(0) = 1`, `h'(1) = 0`, `h''` zero at both ends.
fn velocity_basis(x: f64) -> (f64, f64) {
    let x2 = x * x;
    (
        x * (1.0 + x2 * (-6.0 + x * (8.0 - 3.0 * x))),
        1.0 + x2 * (-18.0 + x * (32.0 - 15.0 * x)),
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
    /// [`ReEntryParams::settle`].
    settle: f64,
    /// Time the reference has waited at corners so far (s): the plan runs `held` late.
    held: f64,
    /// The first leg that has not started yet and waits for its corner (legs 1.. wait).
    gate: usize,
}

/// The range of `Delta_z` of `slot` from `t` on (Delta is monotone between `Delta(t)` and
/// `DeltaInf`, Eq. 15).
fn z_range(slot: &FormationSpacing, t: f64) -> (f64, f64) {
    let now = slot.at(t).0[2];
    let end = slot.at(f64::INFINITY).0[2];
    (now.min(end), now.max(end))
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

impl ReEntry {
    /// Plans a re-entry starting at `t0` from the offset `from` of a follower whose slot is
    /// `own` and currently at altitude `slot_z` (m), among the other followers' slots
    /// `others`.
    ///
    /// `r` starts at `from.p` with velocity `from.v`, so the shifted share is continuous
    /// (the out-neighbours see the formation's velocity, not the vehicle's). The first leg
    /// takes out the horizontal velocity offset at [`ReEntryParams::accel`] at most: the
    /// vehicle drifts `v t / 2` further off its slot meanwhile (a vehicle at rest under a
    /// formation flying at `v` falls behind before it catches up), and the rest of the plan
    /// starts from there.
    pub fn plan(
        t0: f64,
        from: SlotOffset,
        slot_z: f64,
        own: &FormationSpacing,
        others: &[FormationSpacing],
        p: &ReEntryParams,
    ) -> Self {
        let (r0, v0) = (from.p, from.v);
        let speed = p.speed.max(1e-3);
        let accel = p.accel.max(1e-3);
        // Taking out the horizontal velocity offset: `v (1 - 3x^2 + 2x^3)` over `tau`.
        let tau = 1.5 * v0[0].hypot(v0[1]) / accel;
        let drifted = [r0[0] + 0.5 * v0[0] * tau, r0[1] + 0.5 * v0[1] * tau];
        let mut waypoints = vec![r0];
        let mut legs = Vec::with_capacity(3);
        if drifted[0].hypot(drifted[1]) >= p.direct_within && !others.is_empty() {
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
            let first = [drifted[0], drifted[1], z];
            let second = [0.0, 0.0, z];
            let tz = (PEAK * (z - r0[2]).abs() / speed).max(1.5 * v0[2].abs() / accel);
            let dur = tau.max(tz);
            legs.push(Leg {
                t0,
                dur,
                axis_dur: [tau, tau, tz],
                a: r0,
                b: first,
                va: v0,
                arrive: Arrive::Altitude,
            });
            let across = PEAK * drifted[0].hypot(drifted[1]) / speed;
            legs.push(Leg::rest(t0 + dur, across, first, second, Arrive::Column));
            let up = PEAK * z.abs() / speed;
            if up > 0.0 {
                legs.push(Leg::rest(
                    t0 + dur + across,
                    up,
                    second,
                    [0.0; 3],
                    Arrive::Point,
                ));
            }
            waypoints.extend([first, second]);
        } else if norm(&r0) >= 1e-9 || norm(&v0) > 0.0 {
            let dur = (PEAK * norm(&r0) / speed).max(1.5 * norm(&v0) / accel);
            legs.push(Leg {
                va: v0,
                ..Leg::rest(t0, dur, r0, [0.0; 3], Arrive::Point)
            });
        }
        waypoints.push([0.0; 3]);
        Self {
            waypoints,
            legs,
            t0,
            settle: p.settle,
            held: 0.0,
            gate: 1,
        }
    }

    /// Advances the plan over the tick `[t, t + dt]`, given the vehicle's offset `error` from
    /// the reference `r(t)` (its consensus error, `eta / d`). A leg after a corner starts only
    /// once the vehicle has arrived there, within [`ReEntryParams::settle`] along the axes the
    /// leg before moved in (at the traverse altitude after a vertical leg, in its own column
    /// after the traverse): otherwise the reference stops at the corner (at `t + dt` at the
    /// latest) and waits.
    pub fn step(&mut self, t: f64, dt: f64, error: [f64; 3]) {
        let Some(leg) = self.legs.get(self.gate) else {
            return;
        };
        let corner = leg.t0;
        if t + dt - self.held <= corner {
            return;
        }
        // The reference reaches the corner within this tick (or waits there): `r'` and `r''`
        // are zero at a corner, so `r(t)` is the corner to within `dt^3`.
        if self.legs[self.gate - 1].off(error) <= self.settle {
            self.gate += 1;
        } else {
            self.held = t + dt - corner;
        }
    }

    /// How long the reference has waited at corners so far (s).
    pub fn held(&self) -> f64 {
        self.held
    }

    /// `(r, r')` at time `t`: `r0` (at rest) before the start, `0` after the end.
    pub fn at(&self, t: f64) -> ([f64; 3], [f64; 3]) {
        let t = t - self.held;
        let Some(first) = self.legs.first() else {
            return ([0.0; 3], [0.0; 3]);
        };
        if t < first.t0 {
            return (first.a, [0.0; 3]);
        }
        self.legs
            .iter()
            .find(|leg| t < leg.t0 + leg.dur)
            .map_or(([0.0; 3], [0.0; 3]), |leg| leg.at(t))
    }

    /// When it starts (s).
    pub fn start(&self) -> f64 {
        self.t0
    }

    /// When `r` reaches 0 (s), with the waits at corners so far.
    pub fn end(&self) -> f64 {
        self.legs.last().map_or(self.t0, |l| l.t0 + l.dur) + self.held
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
        let sut = ReEntry::plan(4.0, SlotOffset::at_rest(r0), 6.0, &own, &others, &p);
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
        let sut = ReEntry::plan(t0, SlotOffset::at_rest(r0), 11.0, &own, &others, &p);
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

    /// A vehicle that lags: the reference waits at a corner until the vehicle is there along
    /// the axes the leg before moved in, with zero velocity while it waits, and the end moves
    /// by the wait; a vehicle that keeps up is never held.
    #[test]
    fn reentry_waits_at_a_corner_until_the_vehicle_is_there_works() {
        let (own, others) = paper();
        let p = ReEntryParams::default();
        let r0 = [0.0, -3.0, -0.75];
        let dt = 1e-3;
        let plan = ReEntry::plan(20.0, SlotOffset::at_rest(r0), 11.0, &own, &others, &p);
        let nominal_end = plan.end();
        let corner_time = |i: usize| plan.legs[i].t0;
        let run = |mut re: ReEntry, error: &dyn Fn(f64) -> [f64; 3]| {
            let mut waits = Vec::new();
            let mut tick = 20_000u64;
            while (tick as f64) * dt < re.end() + 0.5 {
                let t = tick as f64 * dt;
                let held = re.held();
                re.step(t, dt, error(t));
                if re.held() > held {
                    let (r, v) = re.at(t + dt);
                    assert!(v.iter().all(|x| x.abs() < 1e-6), "{v:?} at {t}");
                    waits.push((t, r));
                }
                tick += 1;
            }
            (re, waits)
        };
        // On the reference at every tick: held less than a tick at each of the two corners.
        let (kept_up, _) = run(plan.clone(), &|_| [0.0; 3]);
        assert!(kept_up.held() < 2.0 * dt, "{}", kept_up.held());
        // 1 m off in x until 40 s, but on the right altitude: leg 1 (vertical) ends at once,
        // leg 2 (horizontal) waits in its corner for the vehicle, until 40 s.
        // `e` off the reference until `until`, on it after.
        let lag = |until: f64, e: [f64; 3]| move |t: f64| if t < until { e } else { [0.0; 3] };
        let (lagging, waits) = run(plan.clone(), &lag(40.0, [1.0, 0.0, 0.0]));
        let second = plan.waypoints()[2];
        let (first_wait, _) = waits[0];
        assert!(first_wait > corner_time(2) - 2.0 * dt, "{first_wait}");
        for (t, r) in &waits {
            let off = (0..3).map(|k| (r[k] - second[k]).abs()).fold(0.0, f64::max);
            assert!(off < 1e-9 && *t < 40.0, "{r:?} at {t}, corner {second:?}");
        }
        assert!(
            (lagging.held() - (40.0 - corner_time(2))).abs() < 2.0 * dt,
            "held {} s, corner reached at {}",
            lagging.held(),
            corner_time(2)
        );
        assert!((lagging.end() - (nominal_end + lagging.held())).abs() < 1e-9);
        // 1 m off in z: waits at the first corner (the traverse altitude) instead.
        let (_, waits) = run(plan.clone(), &lag(30.0, [0.0, 0.0, 1.0]));
        let first = plan.waypoints()[1];
        assert!(waits
            .iter()
            .all(|(_, r)| (0..3).all(|k| (r[k] - first[k]).abs() < 1e-9)));
        assert!(waits.last().unwrap().0 > 29.9, "{:?}", waits.last());
    }

    /// A vehicle held at rest while its formation flies on at 1.6 m/s (and descending at
    /// 1 m/s): `r` leaves `r0` at the vehicle's velocity offset, takes it out within the
    /// peak acceleration, and the first corner is where that leaves it.
    #[test]
    fn reentry_starts_at_the_velocity_offset_works() {
        let (own, others) = paper();
        let p = ReEntryParams::default();
        let from = SlotOffset {
            p: [-0.8, 0.0, -0.6],
            v: [-1.6, 0.0, -1.0],
        };
        let t0 = 20.0;
        let sut = ReEntry::plan(t0, from, 11.0, &own, &others, &p);
        assert_eq!(sut.at(t0), (from.p, from.v));
        let tau = 1.5 * 1.6 / p.accel;
        let first = sut.waypoints()[1];
        assert!((first[0] - (-0.8 - 0.8 * tau)).abs() < 1e-12, "{first:?}");
        assert_eq!(first[1], 0.0);
        let dt = 1e-3;
        let mut prev = sut.at(t0);
        let mut t = t0;
        while t < sut.end() + 0.1 {
            t += dt;
            let (r, v) = sut.at(t);
            for k in 0..3 {
                assert!(
                    (r[k] - prev.0[k]).abs() <= 2.0 * dt * 1.6,
                    "jump in r at {t}"
                );
                let a = (v[k] - prev.1[k]) / dt;
                // The take-out of the horizontal velocity offset stays within `accel`.
                assert!(
                    a.abs() <= p.accel * 1.01 || k == 2 || t > t0 + tau,
                    "accel {a} in axis {k} at {t}"
                );
            }
            prev = (r, v);
        }
        assert_eq!(prev, ([0.0; 3], [0.0; 3]));
    }

    #[test]
    fn reentry_goes_above_when_below_would_touch_the_ground_works() {
        let (own, others) = paper();
        let p = ReEntryParams::default();
        // Its slot is at 1.5 m: 1.5 m below it is the ground.
        let sut = ReEntry::plan(
            20.0,
            SlotOffset::at_rest([2.0, 0.0, -1.0]),
            1.5,
            &own,
            &others,
            &p,
        );
        let z = sut.waypoints()[1][2];
        assert!(z > 0.0, "{:?}", sut.waypoints());
        assert_eq!(z, 1.0 - 1.0 + p.clearance);
    }

    #[test]
    fn reentry_close_to_its_column_goes_straight_works() {
        let (own, others) = paper();
        let sut = ReEntry::plan(
            20.0,
            SlotOffset::at_rest([0.1, 0.0, -0.5]),
            11.0,
            &own,
            &others,
            &ReEntryParams::default(),
        );
        assert_eq!(sut.waypoints(), [[0.1, 0.0, -0.5], [0.0; 3]]);
        let empty = ReEntry::plan(
            20.0,
            SlotOffset::default(),
            11.0,
            &own,
            &others,
            &ReEntryParams::default(),
        );
        assert_eq!(empty.end(), 20.0);
        assert_eq!(empty.at(20.5), ([0.0; 3], [0.0; 3]));
    }
}
