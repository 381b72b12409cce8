//! A follower: its ESO, PTESO and PTSMAC, one tick per state received.

use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use ptswarm_control::reentry::SlotOffset;
use ptswarm_control::Share;
use ptswarm_model::VehicleState;
use ptswarm_msgs::{health, stamp, state_flags, CmdMsg, ShareMsg, StateMsg, LAYOUT_VERSION};
use ptswarm_scenario::{reachable_from_leader, LeaderLoss, Neighbour, Scenario};
use ptswarm_trace::record::STAGE_COUNT;
use ptswarm_transport::{FollowerTransport, RecvError};

use super::{
    bit, ended_without_end, on_plant_silence, set_bit, transport_err, PeerOptions,
    LEADER_BACK_WAIT, PLANT_CHECK, STARTUP_TIMEOUT,
};
use crate::clock::Clock;
use crate::core::{tick_time, FollowerRole};
use crate::network::{hold_when_starved, NeighbourInbox};
use crate::RunError;

/// How one step of a [`Follower`] ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FollowerStep {
    /// A new tick was computed and its command published.
    Computed,
    /// A re-offer of a tick already answered: the cached share and command were repeated.
    Repeated,
    /// The plant moved on while this follower waited (it was declared lost): tick dropped.
    Skipped,
    /// The plant ended the run.
    End,
}

/// What [`Follower::await_state`] received.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Awaited {
    /// The state of a tick not answered yet.
    State(StateMsg),
    /// A re-offer of the tick already answered (answered again from the cache).
    Repeated,
    /// The plant's END.
    End,
}

/// How [`Follower::collect_shares`] ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Collected {
    /// Every in-neighbour's share arrived or the neighbour was dropped for the tick.
    Done,
    /// The plant is at a later tick: this one is dropped.
    Skip,
    /// The plant's END arrived.
    End,
}

/// What a follower works out for the tick in progress.
#[derive(Debug, Clone, Copy)]
struct TickState {
    st: StateMsg,
    tick: u64,
    t: f64,
    meas: VehicleState,
    own: Share,
    /// Followers lost for this tick (the plant's mask plus silent in-neighbours).
    lost_mask: [u64; 2],
    cut_off: bool,
    health: u32,
    share: ShareMsg,
    stamps: [u64; STAGE_COUNT],
}

/// Follower `index` as a state machine: its controller, the in-neighbours' health as it sees
/// it, the leader's (lost or not, last share) and its cut-off anchor.
pub struct Follower<'a> {
    scenario: &'a Scenario,
    opts: &'a PeerOptions,
    tp: &'a mut dyn FollowerTransport,
    clock: &'a dyn Clock,
    index: usize,
    tag: u64,
    role: FollowerRole,
    /// In-neighbour slots (the transport's order).
    slots: Vec<Neighbour>,
    neighbour_lists: Vec<Vec<Neighbour>>,
    pending: Vec<bool>,
    got: Vec<ShareMsg>,
    /// A neighbour is only timed out after it was heard once (start-up takes long on 2 cores).
    heard: Vec<bool>,
    neighbour_buf: Vec<Share>,
    /// The share and command of the last tick answered, for re-offers.
    cached: Option<(ShareMsg, CmdMsg)>,
    at_least: u64,
    computed: u64,
    first: bool,
    last_plant_check: Instant,
    /// The last leader share received.
    last_leader: Option<ShareMsg>,
    /// The leader is lost (plant flag or silence).
    leader_lost: bool,
    /// Cut off from the leader: the formation point held.
    anchor: Option<Share>,
    /// The `[network]` model of the in-edges and the zero-order hold of their shares.
    inbox: NeighbourInbox,
    /// Nothing delivered yet by any in-edge (delay, loss): the point held meanwhile.
    net_anchor: Option<Share>,
    /// The plant flies this vehicle with its failsafe (its own bit in the lost mask, or a
    /// `--rejoin` start): its commands are not applied.
    was_lost: bool,
    /// Cut off from the leader at the last tick.
    was_cut_off: bool,
    /// The last lost mask and whether it cut this follower off ([`Follower::cut_off`]).
    reach: Option<([u64; 2], bool)>,
    /// The vehicle's offset from its slot at the last tick computed while lost.
    lost_offset: Option<SlotOffset>,
    /// A re-entry into the formation is due at the next computed tick (reconnected, or taken
    /// back without a known offset): planned from that tick's shares.
    reentry_due: bool,
    cur: Option<TickState>,
}

impl<'a> Follower<'a> {
    /// Follower `index` of `scenario` over `tp`.
    pub fn new(
        scenario: &'a Scenario,
        index: usize,
        opts: &'a PeerOptions,
        tp: &'a mut dyn FollowerTransport,
    ) -> Self {
        let role = FollowerRole::new(scenario, index);
        let slots = role.in_neighbours.clone();
        let k = slots.len();
        let clock = opts.clock.as_ref();
        Self {
            scenario,
            opts,
            tp,
            clock,
            index,
            tag: ptswarm_msgs::run_tag(&opts.run_id),
            role,
            slots,
            neighbour_lists: scenario
                .followers
                .iter()
                .map(|f| f.neighbours.clone())
                .collect(),
            pending: vec![false; k],
            got: vec![ShareMsg::default(); k],
            heard: vec![false; k],
            neighbour_buf: Vec::with_capacity(k),
            cached: None,
            at_least: 0,
            computed: 0,
            first: true,
            last_plant_check: clock.now(),
            last_leader: None,
            leader_lost: false,
            anchor: None,
            inbox: NeighbourInbox::new(scenario, index),
            net_anchor: None,
            was_lost: false,
            was_cut_off: false,
            reach: None,
            lost_offset: None,
            reentry_due: false,
            cur: None,
        }
    }

    /// Ticks computed so far.
    pub fn computed(&self) -> u64 {
        self.computed
    }

    /// Whether the leader is currently taken as lost.
    pub fn leader_lost(&self) -> bool {
        self.leader_lost
    }

    /// One tick: [`await_state`](Self::await_state), [`share`](Self::share),
    /// [`collect_shares`](Self::collect_shares), [`compute`](Self::compute),
    /// [`publish_cmd`](Self::publish_cmd).
    pub fn step(&mut self) -> Result<FollowerStep, RunError> {
        let st = match self.await_state()? {
            Awaited::State(st) => st,
            Awaited::Repeated => return Ok(FollowerStep::Repeated),
            Awaited::End => return Ok(FollowerStep::End),
        };
        self.share(&st)?;
        match self.collect_shares()? {
            Collected::Done => {}
            Collected::Skip => return Ok(FollowerStep::Skipped),
            Collected::End => return Ok(FollowerStep::End),
        }
        let cmd = self.compute();
        self.publish_cmd(&cmd)?;
        Ok(FollowerStep::Computed)
    }

    /// Waits for this vehicle's next state (watching the plant's liveness meanwhile); a
    /// re-offer of the tick already answered is answered again from the cache.
    pub fn await_state(&mut self) -> Result<Awaited, RunError> {
        let st = self.wait_state()?;
        self.last_plant_check = self.clock.now();
        if st.flags & state_flags::END != 0 {
            return Ok(Awaited::End);
        }
        if let Some((share, cmd)) = self.cached.filter(|(s, _)| s.tick == st.tick) {
            // Retransmission of a tick already answered: repeat, do not recompute.
            self.tp.publish_share(&share).map_err(transport_err)?;
            self.tp.publish_cmd(&cmd).map_err(transport_err)?;
            self.at_least = st.tick;
            return Ok(Awaited::Repeated);
        }
        Ok(Awaited::State(st))
    }

    fn wait_state(&mut self) -> Result<StateMsg, RunError> {
        let started = self.computed > 0 || !self.first;
        let start = self.clock.now();
        loop {
            if self.opts.shutdown.load(Ordering::Relaxed) {
                return Err(RunError::Interrupted);
            }
            let deadline = self.clock.now() + PLANT_CHECK;
            match self.tp.recv_state(self.at_least, deadline) {
                Ok(s) => return Ok(s),
                Err(RecvError::Timeout) => {
                    let silent_for = self.clock.now() - start;
                    let done = self.computed > 0 && self.at_least + 1 >= self.scenario.ticks();
                    let tp = &mut *self.tp;
                    let silence = on_plant_silence(
                        started,
                        silent_for,
                        self.opts.idle_timeout,
                        "state",
                        || tp.plant_alive(),
                    );
                    if ended_without_end(done, silence)? {
                        return Ok(StateMsg {
                            layout_version: LAYOUT_VERSION,
                            tick: self.scenario.ticks(),
                            flags: state_flags::END,
                            ..StateMsg::default()
                        });
                    }
                }
                Err(RecvError::Shutdown) => return Err(RunError::Interrupted),
                Err(e) => return Err(transport_err(e)),
            }
        }
    }

    /// Starts the tick of `st`: (on the first state of a rejoin, resets the observers) takes
    /// the measurement, works out the lost followers and whether a path to the leader remains,
    /// publishes this follower's share and marks the in-neighbours to wait for.
    pub fn share(&mut self, st: &StateMsg) -> Result<(), RunError> {
        if self.first && self.opts.rejoin {
            tracing::info!(
                tick = st.tick,
                "rejoining; observers start from this measurement"
            );
            self.role.reinitialise();
            self.was_lost = true;
        }
        self.first = false;
        let mut stamps = [0u64; STAGE_COUNT];
        stamps[stamp::STATE_RECEIVED] = self.clock.now_ns();
        let tick = st.tick;
        let t = tick_time(tick, self.scenario.dt);
        let meas = VehicleState {
            p: st.p,
            v: st.v,
            theta: st.theta,
            omega: st.omega,
        };
        if bit(&st.lost_mask, self.index) {
            // The plant flies the vehicle with its failsafe: our commands are not applied.
            self.was_lost = true;
            self.role.end_reentry();
        } else if std::mem::take(&mut self.was_lost) {
            // Taken back: the vehicle is wherever the failsafe flew it, and the observers
            // integrated commands that were not applied. Restart them and re-enter from here,
            // with this tick's share already that of the re-entry (the out-neighbours follow
            // the formation, not the vehicle's detour).
            self.role.reinitialise();
            match self.lost_offset.take() {
                Some(r0) => self.begin_reentry(tick, t, &meas, r0),
                None => self.reentry_due = true,
            }
        }
        let own = self.role.share(t, &meas);
        let published = self.role.published_share(&own);
        let lost_mask = st.lost_mask;
        if st.flags & state_flags::LEADER_LOST != 0 && !self.leader_lost && self.role.hears_leader()
        {
            self.leader_reported_dead(tick);
            self.leader_lost = true;
        }
        // Edges from lost followers are dropped; without a path to the leader, hold.
        let cut_off = self.cut_off(&lost_mask);
        if std::mem::replace(&mut self.was_cut_off, cut_off) && !cut_off {
            // Reconnected: the formation moved on while the point was held. Re-enter, from
            // where this tick's shares say the vehicle is.
            self.reentry_due = true;
        }
        let health = if cut_off {
            health::CUT_OFF_FROM_LEADER | health::HOLDING
        } else {
            0
        };
        let share = ShareMsg {
            layout_version: LAYOUT_VERSION,
            sender: self.index as u32,
            run_tag: self.tag,
            tick,
            x1: published.x1,
            x2: published.x2,
            health,
            stamp_published_ns: self.clock.now_ns(),
            ..ShareMsg::default()
        };
        self.tp.publish_share(&share).map_err(transport_err)?;
        stamps[stamp::SHARE_PUBLISHED] = share.stamp_published_ns;
        // The model decides which of this tick's shares will ever arrive: never wait for one
        // it drops; a delayed one is received now and held back until its arrival tick.
        self.inbox.begin_tick(tick);
        for (k, nb) in self.slots.iter().enumerate() {
            self.pending[k] = self.inbox.expects(k)
                && match nb {
                    Neighbour::Leader => !self.leader_lost,
                    Neighbour::Follower(j) => !bit(&lost_mask, *j) && !cut_off,
                };
            if self.pending[k] {
                self.got[k].tick = u64::MAX; // marks "not received this tick" for `heard`
            }
        }
        self.cur = Some(TickState {
            st: *st,
            tick,
            t,
            meas,
            own,
            lost_mask,
            cut_off,
            health,
            share,
            stamps,
        });
        Ok(())
    }

    /// Whether the lost followers of `lost_mask` cut this follower off from the leader. The
    /// mask changes only when a follower is lost or taken back, so the search runs then and
    /// not every tick.
    fn cut_off(&mut self, lost_mask: &[u64; 2]) -> bool {
        if let Some((mask, cut_off)) = self.reach {
            if mask == *lost_mask {
                return cut_off;
            }
        }
        let alive: Vec<bool> = (0..self.scenario.followers.len())
            .map(|j| j == self.index || !bit(lost_mask, j))
            .collect();
        let cut_off = !reachable_from_leader(&self.neighbour_lists, &alive)[self.index];
        self.reach = Some((*lost_mask, cut_off));
        cut_off
    }

    fn leader_reported_dead(&self, tick: u64) {
        tracing::warn!(
            tick,
            "the plant reports the leader dead; {:?} its last state",
            self.scenario.run.leader_loss
        );
    }

    /// Waits for the in-neighbours' shares of the tick. Meanwhile: answers re-offers (a
    /// neighbour or the leader was declared lost while we waited), drops in-neighbours silent
    /// for the neighbour timeout (the leader too: then held or extrapolated), checks that the
    /// plant lives, and notices a silent leader that speaks again.
    pub fn collect_shares(&mut self) -> Result<Collected, RunError> {
        let Some(mut cur) = self.cur else {
            return Ok(Collected::Done);
        };
        let tick = cur.tick;
        let wait_start = self.clock.now();
        // Half the plant's advertised tick timeout, so only the silent follower misses it.
        let neighbour_timeout = match cur.st.tick_timeout_ms {
            0 => self.opts.neighbour_timeout,
            ms => self
                .opts
                .neighbour_timeout
                .min(Duration::from_millis(ms as u64) / 2),
        };
        loop {
            let slice = self.clock.now() + Duration::from_millis(5);
            match self
                .tp
                .collect_shares(tick, &mut self.pending, &mut self.got, slice)
            {
                Ok(()) => break,
                Err(RecvError::Timeout) => {}
                Err(RecvError::Shutdown) => return Err(RunError::Interrupted),
                Err(e) => return Err(transport_err(e)),
            }
            if self.opts.shutdown.load(Ordering::Relaxed) {
                return Err(RunError::Interrupted);
            }
            match self.tp.recv_state(tick, self.clock.now()) {
                Ok(s) if s.flags & state_flags::END != 0 => {
                    self.cur = Some(cur);
                    return Ok(Collected::End);
                }
                Ok(s) if s.tick == tick => self.on_reoffer(&s, &mut cur)?,
                Ok(s) if s.tick > tick => {
                    // The plant moved on without us (we were declared lost): drop this tick.
                    self.at_least = s.tick;
                    self.cur = Some(cur);
                    return Ok(Collected::Skip);
                }
                // No re-offer for PLANT_CHECK (the plant re-offers every RETRANSMIT while it
                // waits): only then pay for listing the host's nodes.
                _ if self.clock.now() - self.last_plant_check >= PLANT_CHECK => {
                    self.last_plant_check = self.clock.now();
                    if !self.tp.plant_alive() {
                        return Err(RunError::PlantLost);
                    }
                }
                _ => {}
            }
            let waited = self.clock.now() - wait_start;
            if waited >= neighbour_timeout {
                self.drop_silent(tick, waited, neighbour_timeout, &mut cur);
            }
        }
        if self.leader_lost && cur.st.flags & state_flags::LEADER_LOST == 0 {
            self.check_leader_back(tick);
        }
        for (k, h) in self.heard.iter_mut().enumerate() {
            *h |= self.got[k].tick == tick;
        }
        for (k, g) in self.got.iter().enumerate() {
            if g.tick == tick && self.inbox.expects(k) {
                self.inbox.receive(k, Share { x1: g.x1, x2: g.x2 });
            }
        }
        cur.stamps[stamp::LAST_SHARE_RECEIVED] = self.clock.now_ns();
        self.cur = Some(cur);
        Ok(Collected::Done)
    }

    /// A re-offer of the tick: the plant is alive; take its lost mask and leader flag, stop
    /// waiting for the lost, and repeat the share (it may have been missed).
    fn on_reoffer(&mut self, s: &StateMsg, cur: &mut TickState) -> Result<(), RunError> {
        self.last_plant_check = self.clock.now();
        cur.lost_mask = s.lost_mask;
        for (k, nb) in self.slots.iter().enumerate() {
            match nb {
                Neighbour::Follower(j) if bit(&cur.lost_mask, *j) => self.pending[k] = false,
                Neighbour::Leader if s.flags & state_flags::LEADER_LOST != 0 => {
                    if !self.leader_lost {
                        self.leader_reported_dead(cur.tick);
                    }
                    self.leader_lost = true;
                    self.pending[k] = false;
                }
                _ => {}
            }
        }
        self.tp.publish_share(&cur.share).map_err(transport_err)
    }

    /// Drops the in-neighbours silent for `timeout` (hung, or a hung leader) for this tick.
    fn drop_silent(&mut self, tick: u64, waited: Duration, timeout: Duration, cur: &mut TickState) {
        for (k, nb) in self.slots.iter().enumerate() {
            if !(self.pending[k] && (self.heard[k] || waited >= STARTUP_TIMEOUT)) {
                continue;
            }
            self.pending[k] = false;
            match nb {
                Neighbour::Leader => {
                    tracing::warn!(
                        tick,
                        "leader silent for {timeout:?}; {:?} its last state",
                        self.scenario.run.leader_loss
                    );
                    self.leader_lost = true;
                }
                Neighbour::Follower(j) => {
                    tracing::warn!(
                        tick,
                        "in-neighbour {} silent for {timeout:?}; dropping the edge",
                        self.scenario.followers[*j].name
                    );
                    set_bit(&mut cur.lost_mask, *j);
                }
            }
        }
    }

    /// The leader was only silent (not found dead by the plant): if its share of this tick
    /// arrives within [`LEADER_BACK_WAIT`], it is back; resume tracking it.
    fn check_leader_back(&mut self, tick: u64) {
        let Some(k) = self.slots.iter().position(|nb| *nb == Neighbour::Leader) else {
            return;
        };
        let mut only_leader: Vec<bool> = (0..self.slots.len()).map(|j| j == k).collect();
        self.got[k].tick = u64::MAX;
        let deadline = self.clock.now() + LEADER_BACK_WAIT;
        if self
            .tp
            .collect_shares(tick, &mut only_leader, &mut self.got, deadline)
            .is_ok()
            && self.got[k].tick == tick
        {
            tracing::info!(tick, "the leader is back; tracking it again");
            self.leader_lost = false;
        }
    }

    /// The tick's command: consensus over the shares received (the leader's held or
    /// extrapolated while lost, the formation point held while cut off), then the inner loop.
    pub fn compute(&mut self) -> CmdMsg {
        let Some(mut cur) = self.cur else {
            return CmdMsg::default();
        };
        let dt = self.scenario.dt;
        let used = self.inbox.select();
        self.neighbour_buf.clear();
        let mut leader_share = None;
        for (k, nb) in self.slots.iter().enumerate() {
            match nb {
                Neighbour::Leader if !self.leader_lost => {
                    let got = self.got[k];
                    let last_leader = &mut self.last_leader;
                    leader_share = used[k].map(|u| {
                        *last_leader = Some(ShareMsg {
                            tick: u.sent,
                            x1: u.share.x1,
                            x2: u.share.x2,
                            ..got
                        });
                        u.share
                    });
                }
                Neighbour::Leader => {
                    leader_share = self
                        .last_leader
                        .map(|l| held_leader(self.scenario.run.leader_loss, &l, cur.t, dt));
                }
                Neighbour::Follower(j) => {
                    if let Some(u) = used[k].filter(|_| !bit(&cur.lost_mask, *j) && !cur.cut_off) {
                        self.neighbour_buf.push(u.share);
                    }
                }
            }
        }
        if self.leader_lost && self.role.hears_leader() {
            cur.health |= health::LEADER_LOST;
        }
        let net_hold = hold_when_starved(self.inbox.starved(), &cur.own, &mut self.net_anchor);
        if let Some(a) = net_hold.filter(|_| !cur.cut_off) {
            // No in-edge delivered anything yet (or ever: loss 1.0): hold, as when cut off.
            self.neighbour_buf.clear();
            leader_share = Some(a);
            cur.health |= health::HOLDING;
        }
        if cur.cut_off {
            // Hold the formation point of the moment the path to the leader was lost.
            let a = *self.anchor.get_or_insert(Share {
                x1: cur.own.x1,
                x2: [0.0; 3],
            });
            self.neighbour_buf.clear();
            leader_share = Some(a);
        } else {
            self.anchor = None;
        }
        if self.was_lost || (self.reentry_due && !cur.cut_off) {
            let r0 =
                self.role
                    .offset_from_slot(&cur.own, &self.neighbour_buf, leader_share.as_ref());
            if self.was_lost {
                // Where the vehicle is while the failsafe flies it: the start of its re-entry.
                self.lost_offset = r0.or(self.lost_offset);
            } else if let Some(r0) = r0 {
                self.reentry_due = false;
                self.begin_reentry(cur.tick, cur.t, &cur.meas, r0);
                cur.own = self.role.share(cur.t, &cur.meas);
            }
        }
        let outer = self.role.outer(
            cur.t,
            &cur.meas,
            &cur.own,
            &self.neighbour_buf,
            leader_share.as_ref(),
        );
        cur.stamps[stamp::OUTER_DONE] = self.clock.now_ns();
        let fo = self.role.inner(cur.t, dt, &cur.meas, &outer);
        cur.stamps[stamp::CMD_PUBLISHED] = self.clock.now_ns();
        self.cur = Some(cur);
        CmdMsg {
            layout_version: LAYOUT_VERSION,
            run_tag: self.tag,
            tick: cur.tick,
            vehicle: self.index as u32,
            thrust: fo.thrust,
            tau: fo.tau,
            tau_cmd: fo.tau_cmd,
            us: fo.us,
            x2: fo.x2,
            x3: fo.x3,
            x4: fo.x4,
            s: fo.s,
            att_cmd: fo.att_cmd,
            health: cur.health,
            stamps: cur.stamps,
            share_age: self.inbox.ages(),
            ..CmdMsg::default()
        }
    }

    /// Starts a safe re-entry into the formation, `from` off its slot (see
    /// [`FollowerRole::begin_reentry`](crate::core::FollowerRole::begin_reentry)).
    fn begin_reentry(&mut self, tick: u64, t: f64, meas: &VehicleState, from: SlotOffset) {
        let plan = self.role.begin_reentry(t, meas, from);
        let [x, y, z] = from.p;
        let [vx, vy, vz] = from.v;
        tracing::info!(
            tick,
            "re-entering the formation from [{x:.2}, {y:.2}, {z:.2}] m and [{vx:.2}, {vy:.2}, \
             {vz:.2}] m/s off its slot, clear of the others' altitudes; back in its slot in \
             {:.1} s at the earliest",
            plan.end() - plan.start()
        );
    }

    /// Publishes the tick's command and caches it (with the share) for re-offers.
    pub fn publish_cmd(&mut self, cmd: &CmdMsg) -> Result<(), RunError> {
        self.tp.publish_cmd(cmd).map_err(transport_err)?;
        if let Some(cur) = self.cur.take() {
            self.cached = Some((cur.share, *cmd));
        }
        self.computed += 1;
        self.at_least = cmd.tick;
        Ok(())
    }
}

/// The leader's share while it is lost: held (zero velocity) or extrapolated.
fn held_leader(policy: LeaderLoss, l: &ShareMsg, t: f64, dt: f64) -> Share {
    match policy {
        LeaderLoss::Hold => Share {
            x1: l.x1,
            x2: [0.0; 3],
        },
        LeaderLoss::Extrapolate => {
            let age = t - tick_time(l.tick, dt);
            Share {
                x1: [
                    l.x1[0] + l.x2[0] * age,
                    l.x1[1] + l.x2[1] * age,
                    l.x1[2] + l.x2[2] * age,
                ],
                x2: l.x2,
            }
        }
    }
}

/// Runs follower `index`: its ESO, PTESO and PTSMAC, one tick per state received.
/// Returns the number of ticks computed.
///
/// Faults: an in-neighbour the plant declares lost (`lost_mask`) is dropped at once; one that
/// stays silent for [`PeerOptions::neighbour_timeout`] is dropped for the tick (the plant's
/// own, longer timeout then decides). If no path to the leader remains, the follower holds its
/// last formation point and says so (`CUT_OFF_FROM_LEADER`). If the leader is lost (plant flag
/// or silence), the last leader share is held or extrapolated (`[run] leader_loss`).
pub fn run_follower(
    scenario: &Scenario,
    index: usize,
    opts: &PeerOptions,
    tp: &mut dyn FollowerTransport,
) -> Result<u64, RunError> {
    let _span = tracing::info_span!("follower", id = %scenario.followers[index].name).entered();
    let mut follower = Follower::new(scenario, index, opts, tp);
    loop {
        if follower.step()? == FollowerStep::End {
            return Ok(follower.computed());
        }
    }
}
