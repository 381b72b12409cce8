//! The leader's endpoint: the clock in, `P_d`/`P_d'` out to its out-neighbours.
//!
//! | channel | port |
//! |---|---|
//! | [`Channel::Clock`] | subscriber |
//! | [`Channel::Share`]`(None)` | publisher, read (and woken) by each out-neighbour |
//!
//! Tick window (see [`check`](crate::check)): `recv_clock(k, ..)` takes the clock of tick `k`
//! (a re-offer) or `k + 1`, from the plant's publisher only. The plant waits for the leader
//! only in the ticks where some follower expects its share (with a `[network]` model that
//! drops the leader's shares, not every tick), and not at all after a hang (SIGSTOP): it can
//! be further ahead, and the clocks in between may be gone (a full receive queue). A clock
//! beyond the window is taken as this endpoint's first clock, as the END clock (`u64::MAX`),
//! or when the plant's clock is seen ahead of the window a second time, at the same tick (a
//! re-offer: the plant waits there for this share) or a later one (the first such clock is
//! dropped as `future_tick`): one stray sample never moves the leader, a plant that went on
//! or waits ahead does.

use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Instant;

use ptswarm_msgs::{ClockMsg, Role, ServiceNames, ShareMsg};

use crate::backend::{Backend, Channel, Swarm};
use crate::error::{RecvError, TransportError};
use crate::protocol::{Endpoint, Inbox, Outbox, PlantLiveness, Trust};
use crate::wait::Input;
use crate::{DropCounters, LeaderTransport, WaitStrategy};

/// The leader process's endpoint over backend `B` (node `ptswarm/<run-id>/leader`).
pub struct Leader<B: Backend> {
    clock: Inbox<B, ClockMsg>,
    share: Outbox<B, ShareMsg>,
    plant: PlantLiveness,
    /// No clock taken yet: the first may be of any tick.
    first_clock: bool,
    /// The latest tick of a trusted clock seen beyond the window (dropped as future): another
    /// one beyond the window, of this tick (a re-offer) or later, re-synchronises.
    ahead: Option<u64>,
    // Dropped last: every port above belongs to its node.
    ep: Endpoint<B>,
}

impl<B: Backend> Leader<B> {
    /// Creates the leader's node and opens its channels in a run of `swarm` (a number of
    /// followers converts into the shape of any graph); `out_neighbours` are the followers
    /// that receive the leader's share.
    pub fn new(
        run_id: &str,
        out_neighbours: &[usize],
        swarm: impl Into<Swarm>,
        wait: WaitStrategy,
    ) -> Result<Self, TransportError> {
        let swarm = swarm.into();
        crate::follower::check_neighbours(
            Role::Leader,
            swarm.followers(),
            out_neighbours.iter().map(|k| Some(*k)),
        )?;
        crate::follower::check_readers(Role::Leader, out_neighbours.len(), swarm)?;
        let mut ep = Endpoint::<B>::new(run_id, Role::Leader, swarm, wait)?;
        let clock = ep.inbox(Channel::Clock)?;
        let readers: Vec<Role> = out_neighbours.iter().map(|k| Role::Follower(*k)).collect();
        let share = ep.outbox(Channel::Share(None), &readers, true)?;
        let mut plant = PlantLiveness::default();
        plant.alive(&ep.node);
        Ok(Self {
            clock,
            share,
            plant,
            first_clock: true,
            ahead: None,
            ep,
        })
    }

    /// The service names of the run.
    pub fn names(&self) -> &ServiceNames {
        &self.ep.names
    }

    /// This endpoint's node name.
    pub fn node_name(&self) -> String {
        self.ep.node_name()
    }
}

impl<B: Backend> LeaderTransport for Leader<B> {
    fn recv_clock(&mut self, tick_at_least: u64, deadline: Instant) -> Result<ClockMsg, RecvError> {
        let Self {
            clock,
            share,
            plant,
            first_clock,
            ahead,
            ep,
        } = self;
        let Endpoint {
            run_tag,
            waiter,
            drops,
            node,
            ..
        } = ep;
        let first = *first_clock;
        let window_end = tick_at_least.saturating_add(1);
        let mut resync = |m: &ClockMsg, trust: Trust| {
            if first || m.tick == u64::MAX {
                return true;
            }
            if trust == Trust::Untrusted {
                return false;
            }
            let again = ahead.is_some_and(|a| m.tick >= a);
            *ahead = Some(ahead.map_or(m.tick, |a| a.max(m.tick)));
            again
        };
        let mut best = None;
        waiter.wait_for(Input::Clock, deadline, |chores| {
            if chores.refresh {
                share.refresh();
            }
            clock.take_newest(
                *run_tag,
                tick_at_least,
                window_end,
                &mut resync,
                &mut best,
                drops,
            )?;
            if best.is_none() && chores.liveness {
                plant.check(node)?;
            }
            Ok(best.is_some())
        })?;
        let got = best.ok_or(RecvError::Timeout)?;
        *first_clock = false;
        *ahead = None;
        Ok(got)
    }

    fn publish_share(&mut self, msg: &ShareMsg) -> Result<(), TransportError> {
        self.share.send(msg)
    }

    fn plant_alive(&mut self) -> bool {
        self.plant.alive(&self.ep.node)
    }

    fn drops(&self) -> DropCounters {
        self.ep.drops
    }

    fn set_shutdown_flag(&mut self, flag: Arc<AtomicBool>) {
        self.ep.waiter.set_shutdown_flag(flag);
    }
}
