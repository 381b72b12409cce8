//! The role logic shared by every execution mode: what the plant, the leader and a follower
//! compute at one tick. `sim` calls these directly; the process roles call them between
//! transport operations. Same code, same operation order: bit-identical traces.

use ptswarm_control::consensus::ConsensusErrors;
use ptswarm_control::reentry::{ReEntry, ReEntryParams, SlotOffset};
use ptswarm_control::{
    FollowerController, FollowerOutput, FormationSlot, FormationSpacing, LeaderTrajectory,
    OuterOutput, Share,
};
use ptswarm_model::failsafe::{on_the_ground, Land, PositionHold};
use ptswarm_model::{Input, Quadrotor, VehicleState};
use ptswarm_scenario::Failsafe;
use ptswarm_scenario::{Neighbour, Scenario};
use ptswarm_trace::record::{TickRecord, VehicleRecord, VehicleStatus, STAGE_COUNT};

/// Simulated time of tick `k`: `t = k dt`, computed the same way everywhere.
pub fn tick_time(tick: u64, dt: f64) -> f64 {
    tick as f64 * dt
}

/// The virtual leader: publishes `P_d`, `P_d'` as its share.
#[derive(Debug, Clone, Copy)]
pub struct LeaderRole {
    trajectory: LeaderTrajectory,
}

impl LeaderRole {
    /// The leader of `scenario`.
    pub fn new(scenario: &Scenario) -> Self {
        Self {
            trajectory: LeaderTrajectory::new(scenario.leader),
        }
    }

    /// Share at time `t`.
    pub fn share(&self, t: f64) -> Share {
        self.trajectory.share(t)
    }
}

/// One follower's per-tick logic around its [`FollowerController`].
#[derive(Debug, Clone)]
pub struct FollowerRole {
    /// Vehicle index.
    pub index: usize,
    /// In-neighbours in file order (the leader may be one of them).
    pub in_neighbours: Vec<Neighbour>,
    controller: FollowerController,
    /// The other followers' slots (a re-entry keeps clear of them).
    others: Vec<FormationSpacing>,
}

impl FollowerRole {
    /// Follower `index` of `scenario`.
    pub fn new(scenario: &Scenario, index: usize) -> Self {
        let f = &scenario.followers[index];
        let slot = FormationSlot {
            delta0: f.delta0,
            delta_inf: f.delta_inf,
        };
        let others = scenario
            .followers
            .iter()
            .enumerate()
            .filter(|(j, _)| *j != index)
            .map(|(_, o)| {
                FormationSpacing::new(
                    FormationSlot {
                        delta0: o.delta0,
                        delta_inf: o.delta_inf,
                    },
                    scenario.controller.formation,
                )
            })
            .collect();
        Self {
            index,
            in_neighbours: f.neighbours.clone(),
            controller: FollowerController::new(
                &scenario.controller,
                &scenario.quad,
                slot,
                f.position,
            ),
            others,
        }
    }

    /// The vehicle's offset from its slot, `P - (P_d + Delta)` and `V - (P_d' + Delta')`, as
    /// this tick's shares tell it: the consensus errors `eta / d`, `zeta / d` of `own` against
    /// `neighbours` and `leader`; `None` without any share.
    pub fn offset_from_slot(
        &self,
        own: &Share,
        neighbours: &[Share],
        leader: Option<&Share>,
    ) -> Option<SlotOffset> {
        ConsensusErrors::new(own, neighbours, leader).mean_offset()
    }

    /// Starts a safe re-entry into the formation ([`ReEntry`]) at time `t` from the vehicle
    /// `meas`, `from` off its slot (see [`offset_from_slot`](Self::offset_from_slot)): from
    /// now on its shares are those of the re-entry's shifted slot, so its consensus errors
    /// start at zero and its out-neighbours see it where, and as fast as, the formation
    /// expects it.
    pub fn begin_reentry(&mut self, t: f64, meas: &VehicleState, from: SlotOffset) -> ReEntry {
        let plan = ReEntry::plan(
            t,
            from,
            meas.p[2] - from.p[2],
            self.controller.spacing(),
            &self.others,
            &ReEntryParams::default(),
        );
        self.controller.begin_reentry(plan.clone());
        plan
    }

    /// Drops a re-entry in progress (the follower was lost again).
    pub fn end_reentry(&mut self) {
        self.controller.end_reentry();
    }

    /// The follower's share for this tick's measurement.
    pub fn share(&self, t: f64, meas: &VehicleState) -> Share {
        self.controller.share(t, meas)
    }

    /// The share to publish, given this tick's [`share`](Self::share) `own`
    /// ([`FollowerController::published_share`]).
    pub fn published_share(&self, own: &Share) -> Share {
        self.controller.published_share(own)
    }

    /// Outer loop (consensus, ESO, attitude command). `neighbours` are the follower
    /// in-neighbours' shares in `in_neighbours` order (absent ones skipped), `leader` the
    /// leader's share if the leader is an in-neighbour and present.
    pub fn outer(
        &mut self,
        t: f64,
        meas: &VehicleState,
        own: &Share,
        neighbours: &[Share],
        leader: Option<&Share>,
    ) -> OuterOutput {
        self.controller.outer(t, meas, own, neighbours, leader)
    }

    /// Inner loop (filter, PTSMAC) and the observer update over the step.
    pub fn inner(
        &mut self,
        t: f64,
        dt: f64,
        meas: &VehicleState,
        outer: &OuterOutput,
    ) -> FollowerOutput {
        self.controller.inner(t, dt, meas, outer)
    }

    /// Forget observer states (rejoin).
    pub fn reinitialise(&mut self) {
        self.controller.reinitialise();
    }

    /// Whether the leader is an in-neighbour.
    pub fn hears_leader(&self) -> bool {
        self.in_neighbours.contains(&Neighbour::Leader)
    }
}

/// The autopilot flying a lost vehicle, started at the moment of loss.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Autopilot {
    /// [`Failsafe::Land`].
    Land(Land),
    /// [`Failsafe::PositionHold`].
    PositionHold(PositionHold),
}

impl Autopilot {
    /// Whether the vehicle rests on the ground with its motors stopped.
    pub fn on_ground(&self) -> bool {
        matches!(self, Autopilot::Land(l) if l.on_ground())
    }
}

/// The plant: the 6-DOF state of every vehicle and the RK4 step of the whole swarm.
#[derive(Debug, Clone)]
pub struct PlantCore {
    dt: f64,
    quad: Quadrotor,
    leader: LeaderTrajectory,
    spacing: Vec<FormationSpacing>,
    /// The autopilot of every vehicle whose follower is lost (started at the loss, dropped
    /// when a tick is stepped with the vehicle not [`VehicleStatus::Lost`]).
    autopilots: Vec<Option<Autopilot>>,
    /// Current state of every vehicle (at the start of the current tick).
    pub states: Vec<VehicleState>,
    /// Current tick.
    pub tick: u64,
}

impl PlantCore {
    /// All vehicles of `scenario` at rest at their initial positions.
    pub fn new(scenario: &Scenario) -> Self {
        let states: Vec<VehicleState> = scenario
            .followers
            .iter()
            .map(|f| VehicleState::at_rest(f.p0, f.yaw0))
            .collect();
        let spacing = scenario
            .followers
            .iter()
            .map(|f| {
                FormationSpacing::new(
                    FormationSlot {
                        delta0: f.delta0,
                        delta_inf: f.delta_inf,
                    },
                    scenario.controller.formation,
                )
            })
            .collect();
        Self {
            dt: scenario.dt,
            quad: Quadrotor::new(scenario.quad, scenario.disturbance),
            leader: LeaderTrajectory::new(scenario.leader),
            autopilots: vec![None; states.len()],
            spacing,
            states,
            tick: 0,
        }
    }

    /// Simulated time of the current tick.
    pub fn t(&self) -> f64 {
        tick_time(self.tick, self.dt)
    }

    /// Integrates every vehicle over `[t, t + dt]` with its command held and returns the tick's
    /// record (states at the start of the tick, commands, diagnostics). `status[i]` says how the
    /// command of vehicle `i` was obtained; `stamps[i]` are its stage stamps. The record's
    /// `share_age`s are left at "none": the caller fills in what the followers used.
    pub fn step(
        &mut self,
        cmds: &[FollowerOutput],
        status: &[VehicleStatus],
        stamps: &[[u64; STAGE_COUNT]],
    ) -> TickRecord {
        let t = self.t();
        let (leader_p, leader_v) = self.leader.at(t);
        let mut vehicles = Vec::with_capacity(self.states.len());
        for (i, x) in self.states.iter_mut().enumerate() {
            let c = &cmds[i];
            if status[i] != VehicleStatus::Lost {
                // Its follower flies it (again): the autopilot of a past loss is done.
                self.autopilots[i] = None;
            }
            let grounded = self.autopilots[i].is_some_and(|a| a.on_ground());
            let step = if grounded {
                // Landed: it rests on the ground, motors stopped.
                ptswarm_model::PlantStep {
                    state: on_the_ground(x),
                    rotor_w2: [0.0; 4],
                    applied: Input::default(),
                }
            } else {
                self.quad.step(
                    t,
                    self.dt,
                    x,
                    &Input {
                        thrust: c.thrust,
                        tau: c.tau,
                    },
                )
            };
            let (d, _, _) = self.spacing[i].at(t);
            vehicles.push(VehicleRecord {
                p: x.p,
                v: x.v,
                theta: x.theta,
                omega: x.omega,
                target: [leader_p[0] + d[0], leader_p[1] + d[1], leader_p[2] + d[2]],
                thrust: step.applied.thrust,
                tau: step.applied.tau,
                tau_cmd: c.tau_cmd,
                us: c.us,
                x2: c.x2,
                x3: c.x3,
                x4: c.x4,
                s: c.s,
                att_cmd: c.att_cmd,
                rotor_w2: step.rotor_w2,
                status: status[i],
                stamps: stamps[i],
                share_age: [ptswarm_trace::record::SHARE_AGE_NONE;
                    ptswarm_trace::record::SHARE_AGE_SLOTS],
            });
            *x = step.state;
        }
        let record = TickRecord {
            tick: self.tick,
            t,
            leader_p,
            leader_v,
            tick_start_ns: 0,
            vehicles,
        };
        self.tick += 1;
        record
    }

    /// The failsafe command for vehicle `index`, whose follower is lost, for the current tick:
    /// `last` is the follower's last command. [`Failsafe::Land`] and
    /// [`Failsafe::PositionHold`] start the vehicle's autopilot from its state at the first
    /// tick of the loss and keep it until a tick is stepped with the vehicle not lost.
    pub fn failsafe(
        &mut self,
        index: usize,
        policy: Failsafe,
        last: &FollowerOutput,
    ) -> FollowerOutput {
        let mut out = *last;
        let t = self.t();
        let x = self.states[index];
        let input = match policy {
            Failsafe::Hold => return out,
            Failsafe::Cut => Input::default(),
            Failsafe::Hover => {
                let q = self.quad.params();
                Input {
                    thrust: q.mass * q.g,
                    tau: [0.0; 3],
                }
            }
            Failsafe::Land | Failsafe::PositionHold => {
                let params = *self.quad.params();
                let pilot = self.autopilots[index].get_or_insert_with(|| match policy {
                    Failsafe::PositionHold => {
                        Autopilot::PositionHold(PositionHold::new(params, t, &x))
                    }
                    _ => Autopilot::Land(Land::new(params, t, &x)),
                });
                match pilot {
                    Autopilot::Land(l) => l.step(t, &x),
                    Autopilot::PositionHold(h) => h.step(t, &x),
                }
            }
        };
        out.thrust = input.thrust;
        out.tau = input.tau;
        out
    }

    /// The autopilot flying vehicle `index`, if its follower is lost.
    pub fn autopilot(&self, index: usize) -> Option<&Autopilot> {
        self.autopilots[index].as_ref()
    }
}
