//! The virtual leader: publishes `P_d`, `P_d'` for every clock tick.

use std::sync::atomic::Ordering;
use std::time::Instant;

use ptswarm_msgs::{ClockMsg, ShareMsg, LAYOUT_VERSION, LEADER_INDEX};
use ptswarm_scenario::Scenario;
use ptswarm_transport::{LeaderTransport, RecvError};

use super::{ended_without_end, on_plant_silence, transport_err, PeerOptions, PLANT_CHECK};
use crate::clock::Clock;
use crate::core::{tick_time, LeaderRole};
use crate::RunError;

/// The leader as a state machine: the trajectory, the last share (for re-offers) and when
/// the plant was last heard.
pub struct Leader<'a> {
    scenario: &'a Scenario,
    opts: &'a PeerOptions,
    tp: &'a mut dyn LeaderTransport,
    clock: &'a dyn Clock,
    tag: u64,
    role: LeaderRole,
    at_least: u64,
    last: Option<ShareMsg>,
    count: u64,
    start: Instant,
    last_clock: Instant,
}

impl<'a> Leader<'a> {
    /// The leader of `scenario` over `tp`.
    pub fn new(
        scenario: &'a Scenario,
        opts: &'a PeerOptions,
        tp: &'a mut dyn LeaderTransport,
    ) -> Self {
        let clock = opts.clock.as_ref();
        let now = clock.now();
        Self {
            scenario,
            opts,
            tp,
            clock,
            tag: ptswarm_msgs::run_tag(&opts.run_id),
            role: LeaderRole::new(scenario),
            at_least: 0,
            last: None,
            count: 0,
            start: now,
            last_clock: now,
        }
    }

    /// Shares published (ticks answered).
    pub fn count(&self) -> u64 {
        self.count
    }

    /// Waits for the next clock tick (watching the plant's liveness meanwhile); `None` at the
    /// plant's END.
    pub fn await_clock(&mut self) -> Result<Option<ClockMsg>, RunError> {
        loop {
            if self.opts.shutdown.load(Ordering::Relaxed) {
                return Err(RunError::Interrupted);
            }
            let deadline = self.clock.now() + PLANT_CHECK;
            match self.tp.recv_clock(self.at_least, deadline) {
                Ok(c) => {
                    self.last_clock = self.clock.now();
                    return Ok((c.tick != u64::MAX).then_some(c));
                }
                Err(RecvError::Timeout) => {
                    let since = if self.count == 0 {
                        self.start
                    } else {
                        self.last_clock
                    };
                    let silent_for = self.clock.now() - since;
                    let done = self.count > 0 && self.at_least + 1 >= self.scenario.ticks();
                    let tp = &mut *self.tp;
                    let silence = on_plant_silence(
                        self.count > 0,
                        silent_for,
                        self.opts.idle_timeout,
                        "clock",
                        || tp.plant_alive(),
                    );
                    if ended_without_end(done, silence)? {
                        return Ok(None);
                    }
                }
                Err(RecvError::Shutdown) => return Err(RunError::Interrupted),
                Err(e) => return Err(transport_err(e)),
            }
        }
    }

    /// Publishes the share of `clock`'s tick (a re-offer of the tick already answered repeats
    /// the cached share).
    pub fn publish(&mut self, clock: &ClockMsg) -> Result<(), RunError> {
        if let Some(s) = self.last.filter(|s| s.tick == clock.tick) {
            return self.tp.publish_share(&s).map_err(transport_err);
        }
        let share = self.role.share(tick_time(clock.tick, self.scenario.dt));
        let msg = ShareMsg {
            layout_version: LAYOUT_VERSION,
            sender: LEADER_INDEX,
            run_tag: self.tag,
            tick: clock.tick,
            x1: share.x1,
            x2: share.x2,
            stamp_published_ns: self.clock.now_ns(),
            ..ShareMsg::default()
        };
        self.tp.publish_share(&msg).map_err(transport_err)?;
        self.last = Some(msg);
        self.at_least = clock.tick;
        self.count += 1;
        Ok(())
    }
}

/// Runs the virtual leader: publishes `P_d`, `P_d'` for every clock tick. Returns the number
/// of ticks answered.
pub fn run_leader(
    scenario: &Scenario,
    opts: &PeerOptions,
    tp: &mut dyn LeaderTransport,
) -> Result<u64, RunError> {
    let _span = tracing::info_span!("leader").entered();
    let mut leader = Leader::new(scenario, opts, tp);
    while let Some(clock) = leader.await_clock()? {
        leader.publish(&clock)?;
    }
    Ok(leader.count())
}
