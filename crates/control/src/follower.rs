//! One follower's full controller: outer loop (consensus, ESO, attitude command) and inner loop
//! (command filter, PTESO, PTSMAC), as the same code in the simulator and in a follower process.

use ptswarm_model::{euler_coupling, thrust_direction, QuadParams, VehicleState};

use crate::attitude::{AttitudeCommand, CommandFilter};
use crate::consensus::{BoundedConsensus, ConsensusErrors, FixedTimeConsensus};
use crate::eso::HanEso;
use crate::formation::{FormationSlot, FormationSpacing};
use crate::params::{ControllerParams, PositionGains, Protocol};
use crate::pteso::Pteso;
use crate::ptsmac::{Ptsmac, PtsmacInput};
use crate::reentry::{ReEntry, SlotOffset};

/// What a vehicle shares with its out-neighbours each tick: `X1 = P - Delta`, `X2 = V - Delta'`
/// (for the leader, `P_d` and `P_d'`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Share {
    /// X1 (m).
    pub x1: [f64; 3],
    /// X2 (m/s).
    pub x2: [f64; 3],
}

impl Share {
    /// `true` when every component is finite.
    pub fn is_finite(&self) -> bool {
        self.x1.iter().chain(&self.x2).all(|x| x.is_finite())
    }
}

/// Result of the outer (position) loop of one tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct OuterOutput {
    /// The follower's own share this tick.
    pub own: Share,
    /// Consensus errors (Eqs. 16-17).
    pub errors: ConsensusErrors,
    /// Intermediate control U_s (Eq. 20, or the fixed-time law).
    pub us: [f64; 3],
    /// Position ESO disturbance estimate dhat_p used this tick.
    pub dhat_p: [f64; 3],
    /// Thrust and desired attitude (Eq. 4).
    pub command: AttitudeCommand,
}

/// Everything one tick of the controller produces: the command and its diagnostics.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FollowerOutput {
    /// Total thrust F (N).
    pub thrust: f64,
    /// Applied torque after Eq. 26 (N m).
    pub tau: [f64; 3],
    /// Torque command tau~ before saturation (N m).
    pub tau_cmd: [f64; 3],
    /// Intermediate control U_s (m/s^2).
    pub us: [f64; 3],
    /// X2 = V - Delta' (m/s).
    pub x2: [f64; 3],
    /// X3 = Theta - Pc (rad).
    pub x3: [f64; 3],
    /// X4 = Theta' - Pc' (rad/s).
    pub x4: [f64; 3],
    /// Sliding surface S (Eq. 31).
    pub s: [f64; 3],
    /// Filtered attitude command Pc (rad).
    pub att_cmd: [f64; 3],
}

/// Observer and filter states, created from the first measurement (and again on rejoin).
#[derive(Debug, Clone, Copy)]
struct Observers {
    eso: HanEso,
    pteso: Pteso,
    filter: Option<CommandFilter>,
    /// Printed A4 reading: previous raw command and its finite-difference rate.
    raw_prev: Option<([f64; 3], [f64; 3])>,
}

/// One follower's controller. Time is an input; nothing here knows of processes or clocks.
///
/// Per tick: [`share`](Self::share) → (exchange shares) → [`outer`](Self::outer) →
/// [`inner`](Self::inner), which also integrates the observers over `[t, t + dt]`.
/// [`step`](Self::step) runs the last two in one call.
#[derive(Debug, Clone)]
pub struct FollowerController {
    p: ControllerParams,
    quad: QuadParams,
    spacing: FormationSpacing,
    bounded: BoundedConsensus,
    fixed: FixedTimeConsensus,
    ptsmac: Ptsmac,
    obs: Option<Observers>,
    /// A re-entry in progress: its offset shifts the formation slot until it ends.
    reentry: Option<ReEntry>,
    /// During a re-entry, the vehicle's offset from the re-entry's reference at the last tick
    /// (its consensus errors): taken out of the share it publishes.
    lag: Option<SlotOffset>,
}

impl FollowerController {
    /// A controller for formation `slot` with this follower's position gains (`position`, the
    /// scenario's gains with any per-follower `k` applied).
    pub fn new(
        p: &ControllerParams,
        quad: &QuadParams,
        slot: FormationSlot,
        position: PositionGains,
    ) -> Self {
        Self {
            p: *p,
            quad: *quad,
            spacing: FormationSpacing::new(slot, p.formation),
            bounded: BoundedConsensus::new(position, p.readings),
            fixed: FixedTimeConsensus::new(p.fixed_time),
            ptsmac: Ptsmac::new(p.attitude, p.readings, quad.inertia),
            obs: None,
            reentry: None,
            lag: None,
        }
    }

    /// The follower's formation spacing.
    pub fn spacing(&self) -> &FormationSpacing {
        &self.spacing
    }

    /// Starts flying `reentry`: from its start to its end, the slot is shifted by its offset
    /// `r(t)` (the share becomes `X1 = P - Delta - r`, `X2 = V - Delta' - r'`), so the
    /// consensus drives the vehicle along the re-entry path instead of straight to its slot.
    pub fn begin_reentry(&mut self, reentry: ReEntry) {
        self.reentry = Some(reentry);
        self.lag = None;
    }

    /// Drops the re-entry in progress, if any.
    pub fn end_reentry(&mut self) {
        self.reentry = None;
        self.lag = None;
    }

    /// The re-entry in progress, if any.
    pub fn reentry(&self) -> Option<&ReEntry> {
        self.reentry.as_ref()
    }

    /// Forgets every observer state: the next tick re-initialises them from its measurement
    /// (a restarted follower rejoining a running swarm).
    pub fn reinitialise(&mut self) {
        self.obs = None;
    }

    /// Formation target `P_d + Delta(t)` for a leader position `leader_p`.
    pub fn target(&self, t: f64, leader_p: [f64; 3]) -> [f64; 3] {
        let (d, _, _) = self.spacing.at(t);
        [leader_p[0] + d[0], leader_p[1] + d[1], leader_p[2] + d[2]]
    }

    /// The share `X1 = P - Delta(t)`, `X2 = V - Delta'(t)` of measurement `meas` (Sec. 3.2).
    ///
    /// During a re-entry ([`begin_reentry`](Self::begin_reentry)) the slot is shifted by its
    /// offset: `X1 = P - Delta - r`, `X2 = V - Delta' - r'`.
    pub fn share(&self, t: f64, meas: &VehicleState) -> Share {
        let (d, dd, _) = self.spacing.at(t);
        let mut s = Share::default();
        for a in 0..3 {
            s.x1[a] = meas.p[a] - d[a];
            s.x2[a] = meas.v[a] - dd[a];
        }
        if let Some(re) = &self.reentry {
            let (r, rd) = re.at(t);
            for a in 0..3 {
                s.x1[a] -= r[a];
                s.x2[a] -= rd[a];
            }
        }
        s
    }

    /// The share to publish, given this tick's [`share`](Self::share) `own`: `own`, but during
    /// a re-entry without the vehicle's lag behind the re-entry's reference at the last tick.
    /// A vehicle that re-enters lags its reference (by up to 2 m in the paper scenario, whose
    /// consensus gain is low); with its own share its out-neighbours took that lag for the
    /// formation's position and flew off their slots with it. This share is its in-neighbours' view of the
    /// formation, one tick old, moved on by the vehicle's own motion since.
    pub fn published_share(&self, own: &Share) -> Share {
        let mut s = *own;
        if let (Some(_), Some(lag)) = (&self.reentry, &self.lag) {
            for a in 0..3 {
                s.x1[a] -= lag.p[a];
                s.x2[a] -= lag.v[a];
            }
        }
        s
    }

    /// Outer loop: consensus errors over the in-neighbours' and leader's shares of this tick,
    /// intermediate control, attitude command (Eq. 4) from the ESO estimate.
    pub fn outer(
        &mut self,
        t: f64,
        meas: &VehicleState,
        own: &Share,
        neighbours: &[Share],
        leader: Option<&Share>,
    ) -> OuterOutput {
        let _ = t;
        let obs = Self::observers(&mut self.obs, &self.p, self.quad.inertia, meas, own);
        let dhat_p = obs.eso.disturbance();
        let errors = ConsensusErrors::new(own, neighbours, leader);
        if let (Some(_), Some(lag)) = (&self.reentry, errors.mean_offset()) {
            self.lag = Some(lag);
        }
        let us = match self.p.protocol {
            Protocol::Proposed => self.bounded.control(&errors, &own.x2).u,
            Protocol::FixedTime => self.fixed.control(&errors),
        };
        let command = AttitudeCommand::new(us, dhat_p, meas.theta[2], self.quad.mass, self.quad.g);
        OuterOutput {
            own: *own,
            errors,
            us,
            dhat_p,
            command,
        }
    }

    /// Inner loop: command filter, PTSMAC torque (Eqs. 31-33, 26), then integrates the ESO,
    /// PTESO and filter over `[t, t + dt]` with this tick's measurement and command held.
    pub fn inner(
        &mut self,
        t: f64,
        dt: f64,
        meas: &VehicleState,
        outer: &OuterOutput,
    ) -> FollowerOutput {
        let readings = self.p.readings;
        let wf = self.p.attitude.wf;
        let quad = self.quad;
        let phi_d = outer.command.phi_d;
        let obs = Self::observers(&mut self.obs, &self.p, quad.inertia, meas, &outer.own);
        // A4: the paper gives no Phi_d', Phi_d''; the working reading filters the command.
        let pc = if readings.a4.working() {
            let filter = obs
                .filter
                .get_or_insert_with(|| CommandFilter::new(wf, phi_d));
            let (pc, pcd, pcdd) = filter.output(phi_d);
            [pc, pcd, pcdd]
        } else {
            let (prev, prev_rate) = obs.raw_prev.unwrap_or((phi_d, [0.0; 3]));
            let mut rate = [0.0; 3];
            let mut acc = [0.0; 3];
            for a in 0..3 {
                rate[a] = (phi_d[a] - prev[a]) / dt;
                acc[a] = (rate[a] - prev_rate[a]) / dt;
            }
            obs.raw_prev = Some((phi_d, rate));
            [phi_d, rate, acc]
        };
        let f_phi = euler_coupling(quad.inertia, meas.omega);
        let att = self.ptsmac.control(&PtsmacInput {
            t,
            theta: meas.theta,
            omega: meas.omega,
            pc,
            dhat: obs.pteso.disturbance(),
            f_phi,
        });
        let thrust = outer.command.thrust;
        // A5: the ESO is fed the measured thrust direction, not the commanded acceleration.
        let a_act = if readings.a5.working() {
            let r = thrust_direction(meas.theta);
            [
                r[0] * thrust / quad.mass,
                r[1] * thrust / quad.mass,
                r[2] * thrust / quad.mass - quad.g,
            ]
        } else {
            let mut a = [0.0; 3];
            for i in 0..3 {
                a[i] = outer.us[i] - outer.dhat_p[i];
            }
            a
        };
        obs.eso.step(dt, outer.own.x2, a_act);
        // A3: the PTESO is fed the applied (saturated) torque.
        let tau_obs = if readings.a3.working() {
            att.tau
        } else {
            att.tau_cmd
        };
        obs.pteso.step(t, dt, meas.theta, f_phi, tau_obs);
        if let Some(filter) = obs.filter.as_mut() {
            filter.step(dt, phi_d);
        }
        if let Some(re) = self.reentry.as_mut() {
            // The vehicle's offset from the re-entry's reference, as the shares tell it
            // (unknown without a share: then it waits at the next corner).
            let error = outer
                .errors
                .mean_offset()
                .map_or([f64::INFINITY; 3], |o| o.p);
            re.step(t, dt, error);
        }
        if self.reentry.as_ref().is_some_and(|re| t + dt >= re.end()) {
            // Back in its slot: the formation's own law from the next tick on.
            self.reentry = None;
            self.lag = None;
        }
        FollowerOutput {
            thrust,
            tau: att.tau,
            tau_cmd: att.tau_cmd,
            us: outer.us,
            x2: outer.own.x2,
            x3: att.x3,
            x4: att.x4,
            s: att.s,
            att_cmd: pc[0],
        }
    }

    /// [`outer`](Self::outer) then [`inner`](Self::inner).
    pub fn step(
        &mut self,
        t: f64,
        dt: f64,
        meas: &VehicleState,
        own: &Share,
        neighbours: &[Share],
        leader: Option<&Share>,
    ) -> FollowerOutput {
        let outer = self.outer(t, meas, own, neighbours, leader);
        self.inner(t, dt, meas, &outer)
    }

    fn observers<'a>(
        obs: &'a mut Option<Observers>,
        p: &ControllerParams,
        inertia: [f64; 3],
        meas: &VehicleState,
        own: &Share,
    ) -> &'a mut Observers {
        obs.get_or_insert_with(|| Observers {
            eso: HanEso::new(p.eso, own.x2),
            pteso: Pteso::new(p.pteso, p.attitude.t_da, inertia, meas.theta, meas.omega),
            filter: None,
            raw_prev: None,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reentry::ReEntryParams;

    /// During a re-entry the published share leaves out the vehicle's lag behind the
    /// re-entry's reference (the consensus errors of the last tick); otherwise it is the share.
    #[test]
    fn published_share_leaves_out_the_reentry_lag_works() {
        let params = ControllerParams::default();
        let slot = FormationSlot {
            delta0: [-3.0, 3.0, 2.0],
            delta_inf: [-1.0, 1.0, 1.0],
        };
        let mut sut =
            FollowerController::new(&params, &QuadParams::default(), slot, params.position);
        let meas = VehicleState::at_rest([0.5, 0.5, 5.0], 0.1);
        let t = 4.0;
        // The leader's share: the vehicle is 1 m behind in x and at rest while it flies at 1.6 m/s.
        let own = sut.share(t, &meas);
        let leader = Share {
            x1: [own.x1[0] + 1.0, own.x1[1], own.x1[2]],
            x2: [own.x2[0] + 1.6, own.x2[1], own.x2[2]],
        };
        sut.step(t, 1e-3, &meas, &own, &[], Some(&leader));
        assert_eq!(
            sut.published_share(&sut.share(t, &meas)),
            sut.share(t, &meas)
        );
        let from = SlotOffset {
            p: [-1.0, 0.0, 0.0],
            v: [-1.6, 0.0, 0.0],
        };
        let others = [FormationSpacing::new(
            FormationSlot {
                delta0: [3.5, 3.5, 2.0],
                delta_inf: [1.0, 1.0, 0.5],
            },
            params.formation,
        )];
        let plan = ReEntry::plan(
            t,
            from,
            6.0,
            sut.spacing(),
            &others,
            &ReEntryParams::default(),
        );
        sut.begin_reentry(plan);
        // The re-entry's first share: on its reference, no lag known yet.
        let own = sut.share(t, &meas);
        assert_eq!(sut.published_share(&own), own);
        for (a, (o, l)) in own.x1.iter().zip(&leader.x1).enumerate() {
            assert!((o - l).abs() < 1e-12, "x1[{a}]: {o} vs {l}");
        }
        // The leader moves on 0.1 m more than the vehicle: the lag of this tick is left out of
        // the next share.
        let ahead = Share {
            x1: [leader.x1[0] + 0.1, leader.x1[1], leader.x1[2]],
            ..leader
        };
        sut.step(t, 1e-3, &meas, &own, &[], Some(&ahead));
        let t1 = t + 1e-3;
        let share = sut.share(t1, &meas);
        let published = sut.published_share(&share);
        assert!(
            (share.x1[0] - published.x1[0] - (-0.1)).abs() < 1e-12,
            "{share:?} {published:?}"
        );
        assert_eq!(share.x1[1], published.x1[1]);
        sut.end_reentry();
        assert_eq!(
            sut.published_share(&sut.share(t1, &meas)),
            sut.share(t1, &meas)
        );
    }
}
