//! The leader's endpoint: the clock in, `P_d`/`P_d'` out to its out-neighbours.
//!
//! | channel | port |
//! |---|---|
//! | [`Channel::Clock`] | subscriber |
//! | [`Channel::Share`]`(None)` | publisher, read (and woken) by each out-neighbour |

use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Instant;

use ptswarm_msgs::{ClockMsg, Role, ServiceNames, ShareMsg};

use crate::backend::{Backend, Channel};
use crate::error::{RecvError, TransportError};
use crate::protocol::{Endpoint, Inbox, Outbox, PlantLiveness};
use crate::wait::Input;
use crate::{DropCounters, LeaderTransport, WaitStrategy};

/// The leader process's endpoint over backend `B` (node `ptswarm/<run-id>/leader`).
pub struct Leader<B: Backend> {
    clock: Inbox<B, ClockMsg>,
    share: Outbox<B, ShareMsg>,
    plant: PlantLiveness,
    // Dropped last: every port above belongs to its node.
    ep: Endpoint<B>,
}

impl<B: Backend> Leader<B> {
    /// Creates the leader's node and opens its channels; `out_neighbours` are the followers
    /// that receive the leader's share.
    pub fn new(
        run_id: &str,
        out_neighbours: &[usize],
        n_followers: usize,
        wait: WaitStrategy,
    ) -> Result<Self, TransportError> {
        crate::follower::check_neighbours(
            Role::Leader,
            n_followers,
            out_neighbours.iter().map(|k| Some(*k)),
        )?;
        let mut ep = Endpoint::<B>::new(run_id, Role::Leader, n_followers, wait)?;
        let clock = ep.inbox(Channel::Clock)?;
        let readers: Vec<Role> = out_neighbours.iter().map(|k| Role::Follower(*k)).collect();
        let share = ep.outbox(Channel::Share(None), &readers, true)?;
        let mut plant = PlantLiveness::default();
        plant.alive(&ep.node);
        Ok(Self {
            clock,
            share,
            plant,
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
            ep,
        } = self;
        let Endpoint {
            run_tag,
            waiter,
            drops,
            node,
            ..
        } = ep;
        let mut best = None;
        waiter.wait_for(Input::Clock, deadline, |chores| {
            if chores.refresh {
                share.refresh();
            }
            // The END clock has tick u64::MAX: no upper bound.
            clock.take_newest(*run_tag, tick_at_least, u64::MAX, &mut best, drops)?;
            if best.is_none() && chores.liveness {
                plant.check(node)?;
            }
            Ok(best.is_some())
        })?;
        best.ok_or(RecvError::Timeout)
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
