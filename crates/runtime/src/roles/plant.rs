//! The plant: clock, dynamics, barrier, fault detection and the run's outputs.

use std::sync::atomic::Ordering;
use std::time::Instant;

use ptswarm_control::FollowerOutput;
use ptswarm_eval::RunSummary as Summary;
use ptswarm_msgs::{
    health, stamp, state_flags, ClockMsg, CmdMsg, Role, ServiceNames, StateMsg, TelemetryMsg,
    LAYOUT_VERSION,
};
use ptswarm_scenario::{Neighbour, Overrun, Scenario};
use ptswarm_trace::record::{TickRecord, VehicleStatus, STAGE_COUNT};
use ptswarm_transport::{PlantTransport, RecvError};

use super::{
    bit, clear_bit, set_bit, transport_err, PlantOptions, REJOIN_EVERY, REJOIN_WINDOW, RETRANSMIT,
};
use crate::clock::Clock;
use crate::core::PlantCore;
use crate::faults::{Detected, Fault, FaultInjector, FaultKind, FaultSpec, FaultTarget, Policy};
use crate::network::{SHARE_AGE_NONE, SHARE_AGE_SLOTS};
use crate::output::{RunInfo, RunOutputs};
use crate::recorder::Recorder;
use crate::RunError;

/// How many times the plant sends END at the end of a run.
const END_SENDS: usize = 3;
/// The pause between two sends of END.
const END_RESEND_GAP: std::time::Duration = std::time::Duration::from_millis(10);

/// What the plant knows about one follower.
#[derive(Debug, Clone)]
struct FollowerBook {
    /// Declared lost (dead or hung) and not rejoined since.
    lost: bool,
    /// Its node was reported dead.
    node_dead: bool,
    /// It answered at least once (before that it gets the startup timeout).
    answered: bool,
    /// When a fault was injected into it and not yet detected.
    injected_at: Option<Instant>,
    /// When its last command arrived.
    last_seen: Instant,
    /// Its last command (the failsafe's base).
    last_cmd: FollowerOutput,
    /// Whether it last said it is cut off from the leader.
    cut_off: bool,
    /// The index in the plant's faults of its current loss (until it rejoins).
    loss: Option<usize>,
}

/// What the plant knows about the leader.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum LeaderHealth {
    /// Heard (or not reported otherwise).
    Alive,
    /// A follower reported it silent.
    Hung,
    /// Its node is gone: the plant tells every follower (`LEADER_LOST`).
    Dead,
}

/// The state of the tick being run.
#[derive(Debug, Clone)]
struct TickState {
    tick: u64,
    t: f64,
    /// Paced mode: the tick's scheduled start (ns).
    scheduled: Option<u64>,
    /// When the tick started (ns).
    start_ns: u64,
    /// When the tick's states were first published (ns).
    state_stamp: u64,
    /// Lost at the start of the tick (not holding up the barrier).
    was_lost: Vec<bool>,
    /// A follower live at the start of the tick that has not answered by this is hung.
    deadline: Instant,
    /// Whose command arrived this tick.
    got_cmd: Vec<bool>,
}

/// One slice of the barrier, as [`Plant::collect`] ends it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Barrier {
    /// Every follower live at the start of the tick answered or was declared lost.
    Complete,
    /// Still waiting: call [`Plant::collect`] again.
    Waiting,
    /// The shutdown flag was raised.
    Shutdown,
}

/// The plant process as a state machine: the vehicles' states, the barrier's bookkeeping and
/// every follower's and the leader's health, advanced one phase at a time.
pub struct Plant<'a> {
    scenario: &'a Scenario,
    opts: &'a PlantOptions,
    tp: &'a mut dyn PlantTransport,
    injector: &'a mut dyn FaultInjector,
    clock: &'a dyn Clock,
    /// The run's outputs, on their own thread.
    outputs: Recorder,
    core: PlantCore,
    tag: u64,
    followers: Vec<FollowerBook>,
    leader: LeaderHealth,
    leader_injected_at: Option<Instant>,
    /// The index in the plant's faults of the leader's current hang.
    leader_hang: Option<usize>,
    lost_mask: [u64; 2],
    pending: Vec<bool>,
    cmds: Vec<CmdMsg>,
    outs: Vec<FollowerOutput>,
    status: Vec<VehicleStatus>,
    stamps: Vec<[u64; STAGE_COUNT]>,
    /// Round (state published -> barrier complete) in ns, for the telemetry's round p99.
    rounds: hdrhistogram::Histogram<u64>,
    period_ns: Option<u64>,
    /// Paced: when tick 1 started (ns), the origin of the schedule.
    t1_ns: u64,
    /// Paced with [`Overrun::Skip`]: the periods skipped so far (tick k is scheduled at
    /// `t1_ns + (k - 1 + skipped) * period`).
    skipped: u64,
    wall0: Instant,
    completed: bool,
    cur: TickState,
    faults: Vec<Fault>,
}

impl<'a> Plant<'a> {
    /// A plant for `scenario` writing to `out`, over `tp`, injecting through `injector`.
    pub fn new(
        scenario: &'a Scenario,
        out: &std::path::Path,
        opts: &'a PlantOptions,
        tp: &'a mut dyn PlantTransport,
        injector: &'a mut dyn FaultInjector,
    ) -> Result<Self, RunError> {
        let n = scenario.followers.len();
        let info = RunInfo {
            mode: "launch".into(),
            run_id: opts.run_id.clone(),
        };
        // A run id the transport would refuse: say so before creating any output.
        ServiceNames::new(&opts.run_id).map_err(transport_err)?;
        let outputs = Recorder::start(
            RunOutputs::create(scenario, out, &info)?,
            scenario,
            opts.recorder_idle,
        )?;
        let clock = opts.clock.as_ref();
        let now = clock.now();
        Ok(Self {
            scenario,
            opts,
            tp,
            injector,
            clock,
            outputs,
            core: PlantCore::new(scenario),
            tag: ptswarm_msgs::run_tag(&opts.run_id),
            followers: vec![
                FollowerBook {
                    lost: false,
                    node_dead: false,
                    answered: false,
                    injected_at: None,
                    last_seen: now,
                    last_cmd: FollowerOutput::default(),
                    cut_off: false,
                    loss: None,
                };
                n
            ],
            leader: LeaderHealth::Alive,
            leader_injected_at: None,
            leader_hang: None,
            lost_mask: [0; 2],
            pending: vec![false; n],
            cmds: vec![CmdMsg::default(); n],
            outs: vec![FollowerOutput::default(); n],
            status: vec![VehicleStatus::Active; n],
            stamps: vec![[0; STAGE_COUNT]; n],
            rounds: hdrhistogram::Histogram::new(3).map_err(|e| RunError::Io(e.to_string()))?,
            period_ns: opts.rate_hz.map(|r| (1e9 / r) as u64),
            t1_ns: 0,
            skipped: 0,
            wall0: now,
            completed: true,
            cur: TickState {
                tick: 0,
                t: 0.0,
                scheduled: None,
                start_ns: 0,
                state_stamp: 0,
                was_lost: vec![false; n],
                deadline: now,
                got_cmd: vec![false; n],
            },
            faults: Vec::new(),
        })
    }

    /// Ticks of the run.
    pub fn ticks(&self) -> u64 {
        self.scenario.ticks()
    }

    /// Every fault recorded so far, in order.
    pub fn faults(&self) -> &[Fault] {
        &self.faults
    }

    /// Whether follower `i` is currently lost.
    pub fn is_lost(&self, i: usize) -> bool {
        self.followers[i].lost
    }

    /// Starts tick `tick`: returns `false` when the shutdown flag is up (the run ends
    /// incomplete). Hands the faults due at this tick to the injector (flushing the trace first
    /// when the plant itself is a target), then, paced, sleeps until the tick's start.
    pub fn begin_tick(&mut self, tick: u64) -> Result<bool, RunError> {
        if self.opts.shutdown.load(Ordering::Relaxed) {
            self.completed = false;
            return Ok(false);
        }
        self.cur.tick = tick;
        self.cur.t = self.core.t();
        let due: Vec<FaultSpec> = self
            .opts
            .faults
            .iter()
            .filter(|f| f.tick == tick)
            .cloned()
            .collect();
        if due.iter().any(|f| f.target == FaultTarget::Plant) {
            self.outputs.flush()?;
        }
        let injected = self.injector.inject(tick, &due);
        let now = self.clock.now();
        for (f, _) in due.iter().zip(injected).filter(|(_, done)| *done) {
            if f.kind == FaultKind::Resume {
                continue;
            }
            match f.target {
                FaultTarget::Follower(i) => self.followers[i].injected_at = Some(now),
                FaultTarget::Leader => self.leader_injected_at = Some(now),
                FaultTarget::Plant => {}
            }
        }
        // Paced mode: tick 0 is the start-up (it ends when every process answered its first
        // state, milliseconds to seconds later); tick 1 starts as soon as it is over, tick k
        // at that instant t1 + (k - 1) / rate (absolute deadlines). Anchored at tick 0's start
        // instead, every tick until the schedule caught up with the start-up started late.
        // With `Overrun::Skip`, a tick whose period has passed as well (the previous one ran
        // past the start of the period after its own) is scheduled at the start of the period
        // it starts in: the periods between are skipped, and the schedule keeps its phase.
        self.cur.scheduled = match self.period_ns {
            Some(p) if tick > 0 => {
                if tick == 1 {
                    self.t1_ns = self.clock.now_ns();
                }
                let mut due = self.t1_ns + (tick - 1 + self.skipped) * p;
                if self.opts.overrun == Overrun::Skip {
                    let behind = self.clock.now_ns().saturating_sub(due) / p;
                    self.skipped += behind;
                    due += behind * p;
                }
                self.clock.sleep_until_ns(due);
                Some(due)
            }
            _ => None,
        };
        self.cur.start_ns = self.clock.now_ns();
        Ok(true)
    }

    /// Publishes the tick's clock (the leader first: its share is the root of every follower's
    /// dependency chain) and every vehicle's state; returns the publication stamp.
    fn offer(&mut self) -> Result<u64, RunError> {
        let (tick, t) = (self.cur.tick, self.cur.t);
        let stamp_ns = self.clock.now_ns();
        self.tp
            .publish_clock(&ClockMsg {
                layout_version: LAYOUT_VERSION,
                run_tag: self.tag,
                tick,
                t,
                stamp_published_ns: stamp_ns,
                ..ClockMsg::default()
            })
            .map_err(transport_err)?;
        let leader_flag = if self.leader == LeaderHealth::Dead {
            state_flags::LEADER_LOST
        } else {
            0
        };
        let tick_timeout_ms = self.opts.tick_timeout.as_millis().min(u32::MAX as u128) as u32;
        for (i, x) in self.core.states.iter().enumerate() {
            let rejoin = if bit(&self.lost_mask, i) {
                state_flags::REJOIN_ALLOWED
            } else {
                0
            };
            let msg = StateMsg {
                layout_version: LAYOUT_VERSION,
                vehicle: i as u32,
                run_tag: self.tag,
                tick,
                t,
                p: x.p,
                v: x.v,
                theta: x.theta,
                omega: x.omega,
                flags: rejoin | leader_flag,
                lost_mask: self.lost_mask,
                tick_timeout_ms,
                stamp_published_ns: stamp_ns,
            };
            self.tp.publish_state(i, &msg).map_err(transport_err)?;
        }
        Ok(stamp_ns)
    }

    /// Publishes the tick and opens its barrier: only followers live now hold it up; lost ones
    /// are still offered the state (`REJOIN_ALLOWED`) and collected in the rejoin window.
    pub fn publish(&mut self) -> Result<(), RunError> {
        self.cur.state_stamp = self.offer()?;
        for (i, f) in self.followers.iter().enumerate() {
            self.cur.was_lost[i] = f.lost;
            self.pending[i] = !f.lost;
        }
        self.cur.deadline = self.clock.now() + self.opts.tick_timeout;
        Ok(())
    }

    /// One slice of the barrier: collects commands for up to [`RETRANSMIT`]; if some are still
    /// missing, marks dead nodes and hung followers lost, records the faults and re-offers the
    /// tick (startup, lost samples, an updated lost mask or leader state).
    pub fn collect(&mut self) -> Result<Barrier, RunError> {
        let waiting_for_live =
            (0..self.followers.len()).any(|i| self.pending[i] && !self.followers[i].lost);
        if !waiting_for_live {
            return Ok(Barrier::Complete);
        }
        let slice = (self.clock.now() + RETRANSMIT).min(self.next_decision());
        match self
            .tp
            .collect_cmds(self.cur.tick, &mut self.pending, &mut self.cmds, slice)
        {
            Ok(()) => return Ok(Barrier::Complete),
            Err(RecvError::Timeout) => {}
            Err(RecvError::Shutdown) => {
                self.completed = false;
                return Ok(Barrier::Shutdown);
            }
            Err(e) => return Err(transport_err(e)),
        }
        self.detect_dead()?;
        self.detect_hung()?;
        if self.followers.iter().all(|f| !f.answered && f.lost) {
            return Err(RunError::Fatal(format!(
                "no follower answered tick 0 within {:?}",
                self.opts.startup_timeout
            )));
        }
        self.offer()?;
        Ok(Barrier::Waiting)
    }

    /// When the barrier can next declare a pending follower lost ([`Plant::detect_hung`]):
    /// the tick's deadline for one that has answered before, the start-up deadline for one
    /// still starting. [`Plant::collect`] waits no later than this.
    ///
    /// Capped by the tick's deadline alone, the wait for tick 0 timed out at once from
    /// 100 ms (a paced run's tick timeout) until the last follower had started, and the plant
    /// re-offered the tick in a hot loop: 137 000 times in the 7 s start-up of a paced tree of
    /// 64, at SCHED_FIFO 20 on a whole CPU, which the starting followers needed.
    fn next_decision(&self) -> Instant {
        let startup = self.wall0 + self.opts.startup_timeout;
        (0..self.followers.len())
            .filter(|&i| self.pending[i] && !self.followers[i].lost)
            .map(|i| {
                if self.followers[i].answered {
                    self.cur.deadline
                } else {
                    startup
                }
            })
            .min()
            .unwrap_or(self.cur.deadline)
    }

    /// Polls the peers' liveness: marks dead followers (a follower already lost as hung is
    /// found dead: its loss entry becomes `dead`, see [`Plant::found_dead`]) and records a dead
    /// leader (or, if it was found silent before, turns that hang into its death).
    fn detect_dead(&mut self) -> Result<(), RunError> {
        for role in self.tp.dead_peers() {
            match role {
                Role::Follower(i) if i < self.followers.len() => {
                    let f = &mut self.followers[i];
                    let seen_hung = f.lost && !f.node_dead;
                    f.node_dead = true;
                    if let (true, Some(index)) = (seen_hung, f.loss) {
                        self.found_dead(index)?;
                    }
                }
                Role::Leader if self.leader != LeaderHealth::Dead => {
                    let hang = match self.leader {
                        LeaderHealth::Hung => self.leader_hang.take(),
                        _ => None,
                    };
                    self.leader = LeaderHealth::Dead;
                    match hang {
                        Some(index) => self.found_dead(index)?,
                        None => {
                            let after =
                                self.leader_injected_at.take().map(|i| self.clock.now() - i);
                            self.record(
                                FaultTarget::Leader,
                                Detected::Dead,
                                FaultTarget::Plant,
                                after,
                                Policy::LeaderLoss(self.scenario.run.leader_loss),
                            )?;
                        }
                    }
                }
                _ => {}
            }
        }
        Ok(())
    }

    /// The loss `faults[index]`, recorded as hung, is found dead now: one fault, one loss
    /// entry. `summary.json` tells it as `dead` (with `first_seen_as: hung` and when it was
    /// found dead); the trace, the recording and the log get a `found-dead` event now.
    fn found_dead(&mut self, index: usize) -> Result<(), RunError> {
        let Some(loss) = self.faults.get_mut(index) else {
            return Ok(());
        };
        if loss.kind != Detected::Hung {
            return Ok(());
        }
        let event = loss.found_dead_at(self.cur.tick, self.cur.t);
        let amended = *loss;
        log_fault(self.scenario, &event);
        self.outputs.found_dead(index, amended, event)?;
        Ok(())
    }

    /// Whether a lost follower or the leader was declared hung and not found dead (nor back)
    /// since: its liveness is worth re-checking.
    fn hung_unconfirmed(&self) -> bool {
        self.leader == LeaderHealth::Hung || self.followers.iter().any(|f| f.lost && !f.node_dead)
    }

    fn detect_hung(&mut self) -> Result<(), RunError> {
        let now = self.clock.now();
        for i in 0..self.followers.len() {
            let f = &self.followers[i];
            // A follower that never answered is still starting: it gets the startup timeout.
            let hung = if f.answered {
                now >= self.cur.deadline
            } else {
                now >= self.wall0 + self.opts.startup_timeout
            };
            if !(self.pending[i] && !f.lost && (f.node_dead || hung)) {
                continue;
            }
            let kind = if f.node_dead {
                Detected::Dead
            } else {
                Detected::Hung
            };
            // From the injection when the plant injected it, else from the last command.
            let last_seen = f.last_seen;
            let since = self.followers[i].injected_at.take().unwrap_or(last_seen);
            self.followers[i].lost = true;
            self.followers[i].loss = Some(self.faults.len());
            set_bit(&mut self.lost_mask, i);
            self.record(
                FaultTarget::Follower(i),
                kind,
                FaultTarget::Plant,
                Some(now.saturating_duration_since(since)),
                Policy::Failsafe(self.scenario.run.failsafe),
            )?;
        }
        Ok(())
    }

    /// Notes whose command arrived this tick (a follower live at the start of the tick that is
    /// not pending any more) and, every [`REJOIN_EVERY`] ticks, re-checks the liveness of the
    /// peers declared hung (one found dead since is told so) and gives lost followers
    /// [`REJOIN_WINDOW`] to answer.
    pub fn rejoin_window(&mut self) -> Result<(), RunError> {
        let n = self.followers.len();
        for i in 0..n {
            self.cur.got_cmd[i] = !self.cur.was_lost[i] && !self.pending[i];
        }
        let due = self.cur.tick.is_multiple_of(REJOIN_EVERY);
        if due && self.hung_unconfirmed() {
            // A kill races the tick timeout: under load the node of a SIGKILLed process can
            // look alive for longer than the timeout, and nothing polls liveness while the
            // barrier completes without the lost follower. Look again.
            self.detect_dead()?;
        }
        if self.cur.was_lost.iter().any(|l| *l) && due {
            let mut rejoining = self.cur.was_lost.clone();
            let _ = self.tp.collect_cmds(
                self.cur.tick,
                &mut rejoining,
                &mut self.cmds,
                self.clock.now() + REJOIN_WINDOW,
            );
            for ((got, was_lost), still) in self
                .cur
                .got_cmd
                .iter_mut()
                .zip(&self.cur.was_lost)
                .zip(rejoining)
            {
                *got |= *was_lost && !still;
            }
        }
        Ok(())
    }

    /// Applies every command that arrived (taking rejoining followers back, noting cut-offs
    /// and the leader's health as the followers report them) and the failsafe to the rest,
    /// integrates, and feeds the trace, the pacing figures and the telemetry.
    pub fn integrate(&mut self) -> Result<(), RunError> {
        let barrier_ns = self.clock.now_ns();
        let mut leader_reported_lost = false;
        let mut leader_heard_by = None;
        for i in 0..self.followers.len() {
            if !self.cur.got_cmd[i] {
                self.outs[i] =
                    self.core
                        .failsafe(i, self.scenario.run.failsafe, &self.followers[i].last_cmd);
                self.status[i] = VehicleStatus::Lost;
                self.stamps[i] = [0; STAGE_COUNT];
                continue;
            }
            if self.followers[i].lost {
                // A restarted (or resumed) follower answered. If it was lost as hung, ask once
                // more whether that process died meanwhile (its loss is then told `dead`
                // before the return); the poll also sees the new process alive, so that its
                // own death is reported later even if someone else cleans its node up first.
                if !self.followers[i].node_dead {
                    self.detect_dead()?;
                }
                // Take it back.
                let f = &mut self.followers[i];
                f.lost = false;
                f.node_dead = false;
                f.loss = None;
                f.injected_at = None;
                clear_bit(&mut self.lost_mask, i);
                self.record(
                    FaultTarget::Follower(i),
                    Detected::Rejoined,
                    FaultTarget::Plant,
                    None,
                    Policy::Rejoin,
                )?;
            }
            let cmd = self.cmds[i];
            self.outs[i] = cmd_to_output(&cmd);
            let f = &mut self.followers[i];
            f.answered = true;
            f.last_cmd = self.outs[i];
            f.last_seen = self.clock.now();
            let cut_off = cmd.health & health::CUT_OFF_FROM_LEADER != 0;
            self.status[i] = if cut_off {
                VehicleStatus::CutOff
            } else {
                VehicleStatus::Active
            };
            if cut_off != f.cut_off {
                f.cut_off = cut_off;
                let (kind, policy) = if cut_off {
                    (Detected::CutOff, Policy::HoldFormationPoint)
                } else {
                    (Detected::Reconnected, Policy::FollowFormation)
                };
                let me = FaultTarget::Follower(i);
                self.record(me, kind, me, None, policy)?;
            }
            if self.scenario.followers[i]
                .neighbours
                .contains(&Neighbour::Leader)
            {
                if cmd.health & health::LEADER_LOST != 0 {
                    leader_reported_lost = true;
                    if self.leader == LeaderHealth::Alive {
                        // A follower found the leader silent (hung: its node still looks alive).
                        self.leader = LeaderHealth::Hung;
                        self.leader_hang = Some(self.faults.len());
                        let after = self
                            .leader_injected_at
                            .take()
                            .map(|at| self.clock.now() - at);
                        self.record(
                            FaultTarget::Leader,
                            Detected::Hung,
                            FaultTarget::Follower(i),
                            after,
                            Policy::LeaderLoss(self.scenario.run.leader_loss),
                        )?;
                    }
                } else {
                    leader_heard_by.get_or_insert(i);
                }
            }
            self.stamps[i] = cmd.stamps;
            self.stamps[i][stamp::STATE_PUBLISHED] = self.cur.state_stamp;
            self.stamps[i][stamp::BARRIER_COMPLETE] = barrier_ns;
        }
        if let (LeaderHealth::Hung, false, Some(i)) =
            (self.leader, leader_reported_lost, leader_heard_by)
        {
            // Every follower that hears the leader and answered heard it this tick.
            self.leader = LeaderHealth::Alive;
            self.leader_hang = None;
            self.record(
                FaultTarget::Leader,
                Detected::Resumed,
                FaultTarget::Follower(i),
                None,
                Policy::Resume,
            )?;
        }
        let round = barrier_ns.saturating_sub(self.cur.state_stamp);
        let _ = self.rounds.record(round.max(1));
        let mut record = self.core.step(&self.outs, &self.status, &self.stamps);
        record.tick_start_ns = self.cur.start_ns;
        for (i, v) in record.vehicles.iter_mut().enumerate() {
            v.share_age = if self.cur.got_cmd[i] {
                self.cmds[i].share_age
            } else {
                [SHARE_AGE_NONE; SHARE_AGE_SLOTS]
            };
        }
        let every = self.scenario.run.telemetry_every;
        if every > 0 && self.cur.tick.is_multiple_of(every) {
            let msg = self.telemetry(&record);
            let _ = self.tp.publish_telemetry(&msg);
        }
        let pacing = match (self.period_ns, self.cur.scheduled) {
            (Some(p), Some(s)) => Some((s, self.cur.start_ns, round, p)),
            _ => None,
        };
        self.outputs.observe(record, pacing)
    }

    fn record(
        &mut self,
        target: FaultTarget,
        kind: Detected,
        detected_by: FaultTarget,
        detected_after: Option<std::time::Duration>,
        policy: Policy,
    ) -> Result<(), RunError> {
        let fault = Fault {
            tick: self.cur.tick,
            t: self.cur.t,
            target,
            kind,
            detected_by,
            detected_after,
            policy,
            found_dead: None,
        };
        log_fault(self.scenario, &fault);
        self.outputs.fault(fault)?;
        self.faults.push(fault);
        Ok(())
    }

    fn telemetry(&self, record: &TickRecord) -> TelemetryMsg {
        let mut m = TelemetryMsg {
            layout_version: LAYOUT_VERSION,
            run_tag: self.tag,
            tick: record.tick,
            t: record.t,
            ..TelemetryMsg::default()
        };
        let wall = (self.clock.now() - self.wall0).as_secs_f64();
        m.real_time_factor = if wall > 0.0 { record.t / wall } else { 0.0 };
        m.n = record
            .vehicles
            .len()
            .min(ptswarm_msgs::MAX_TELEMETRY_VEHICLES) as u32;
        for (i, v) in record
            .vehicles
            .iter()
            .take(ptswarm_msgs::MAX_TELEMETRY_VEHICLES)
            .enumerate()
        {
            m.p[i] = v.p;
            let e: f64 = (0..3).map(|a| (v.p[a] - v.target[a]).powi(2)).sum();
            m.formation_error[i] = e.sqrt();
            m.status[i] = if self.followers[i].lost {
                ptswarm_msgs::vehicle_status::LOST
            } else {
                v.status as u8
            };
        }
        m.round_p99_us = self.rounds.value_at_quantile(0.99) as f64 / 1e3;
        m
    }

    /// Ends the run: tells every follower and the leader it is over, writes the outputs
    /// (summary with `completed`, the plant's dropped samples and the wall time) and returns
    /// the summary, or [`RunError::Interrupted`] after a shutdown.
    pub fn finish(mut self) -> Result<Summary, RunError> {
        if self.completed && self.hung_unconfirmed() {
            // The last word on a peer declared hung: dead or still hung at the end.
            self.detect_dead()?;
        }
        let end_tick = self.core.tick;
        let t = self.core.t();
        // END is sent END_SENDS times: a network link that drops samples under congestion
        // (Zenoh between hosts) must not leave a remote role waiting for it. A role that
        // answered the last tick also takes the plant's silence as the end (roles::mod).
        for round in 0..END_SENDS {
            if round > 0 {
                std::thread::sleep(END_RESEND_GAP);
            }
            // The clock first, as in a tick: the last follower's state wakes every reader
            // (a transport with a group wake-up sends one after the last state).
            let _ = self.tp.publish_clock(&ClockMsg {
                layout_version: LAYOUT_VERSION,
                run_tag: self.tag,
                tick: u64::MAX,
                t,
                stamp_published_ns: self.clock.now_ns(),
                ..ClockMsg::default()
            });
            for i in 0..self.followers.len() {
                let msg = StateMsg {
                    layout_version: LAYOUT_VERSION,
                    vehicle: i as u32,
                    run_tag: self.tag,
                    tick: end_tick,
                    t,
                    flags: state_flags::END,
                    stamp_published_ns: self.clock.now_ns(),
                    ..StateMsg::default()
                };
                let _ = self.tp.publish_state(i, &msg);
            }
        }
        let mut extra = self.opts.extra.clone();
        if let serde_json::Value::Object(m) = &mut extra {
            m.insert("completed".into(), self.completed.into());
            let d = self.tp.drops();
            // The plant's own counts; `ptswarm launch` adds the other processes' (crate::drops).
            m.insert(
                "dropped_samples".into(),
                crate::drops::dropped_samples(&[("plant".into(), d)], &[]),
            );
            let wall = self.clock.now() - self.wall0;
            m.insert("wall_time_s".into(), wall.as_secs_f64().into());
        }
        let summary = self.outputs.finish(end_tick, extra)?;
        if !self.completed {
            return Err(RunError::Interrupted);
        }
        Ok(summary)
    }
}

/// Logs a recorded fault at `warn` (a loss) or `info` (a return).
fn log_fault(scenario: &Scenario, f: &Fault) {
    let who = f.target.name(scenario);
    let by = f.detected_by.name(scenario);
    let tick = f.tick;
    let after = f.detected_after_ms();
    let policy = f.policy.as_str();
    match (f.target, f.kind) {
        (FaultTarget::Leader, Detected::Dead) => {
            tracing::warn!(
                tick,
                ?after,
                "leader dead; followers {policy} its last state"
            )
        }
        (FaultTarget::Leader, Detected::Hung) => {
            tracing::warn!(
                tick,
                ?after,
                "leader silent (reported by {by}); followers {policy} its last state"
            )
        }
        (FaultTarget::Leader, Detected::Resumed) => {
            tracing::info!(
                tick,
                "leader back (reported by {by}); followers track it again"
            )
        }
        (_, Detected::Dead | Detected::Hung) => tracing::warn!(
            tick,
            "follower {who} {} (after {:.1} ms), failsafe {policy}",
            f.kind,
            after.unwrap_or(f64::NAN)
        ),
        (_, Detected::Rejoined) => tracing::info!(tick, "follower {who} rejoined"),
        (_, Detected::CutOff) => tracing::warn!(
            tick,
            "follower {who} cut off (no path to the leader): holding its last formation point"
        ),
        (_, Detected::Reconnected) => tracing::info!(
            tick,
            "follower {who} reconnected (a path to the leader again): following the formation"
        ),
        (_, Detected::Resumed) => tracing::info!(tick, "{who} resumed"),
        (_, Detected::FoundDead) => tracing::warn!(
            tick,
            "{who}, declared hung, is found dead (its process is gone): one loss, told dead"
        ),
    }
}

fn cmd_to_output(c: &CmdMsg) -> FollowerOutput {
    FollowerOutput {
        thrust: c.thrust,
        tau: c.tau,
        tau_cmd: c.tau_cmd,
        us: c.us,
        x2: c.x2,
        x3: c.x3,
        x4: c.x4,
        s: c.s,
        att_cmd: c.att_cmd,
    }
}

/// Runs the plant: the clock, the dynamics of every vehicle, the barrier, fault detection and
/// the run's outputs in `out`; `injector` injects the faults of `opts.faults` at their ticks.
/// Returns the summary.
///
/// `progress` is called with the tick number after every 100th tick and after the last one
/// (a progress bar; the CPU figures of `ptswarm plant` are taken at tick 0 and at the last).
pub fn run_plant(
    scenario: &Scenario,
    out: &std::path::Path,
    opts: &PlantOptions,
    tp: &mut dyn PlantTransport,
    injector: &mut dyn FaultInjector,
    progress: &mut dyn FnMut(u64),
) -> Result<Summary, RunError> {
    let _span = tracing::info_span!("plant").entered();
    let mut plant = Plant::new(scenario, out, opts, tp, injector)?;
    'ticks: for tick in 0..plant.ticks() {
        if !plant.begin_tick(tick)? {
            break;
        }
        plant.publish()?;
        loop {
            match plant.collect()? {
                Barrier::Complete => break,
                Barrier::Waiting => {}
                Barrier::Shutdown => break 'ticks,
            }
        }
        plant.rejoin_window()?;
        plant.integrate()?;
        if tick.is_multiple_of(100) || tick + 1 == plant.ticks() {
            progress(tick);
        }
    }
    plant.finish()
}
