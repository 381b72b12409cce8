//! The leader's endpoint: the clock in, `P_d`/`P_d'` out to its out-neighbours.
//!
//! | service | port |
//! |---|---|
//! | `clock` | subscriber |
//! | `leader/share` | publisher, then notify `uav/<k>/wake` of each out-neighbour *k* |
//! | `leader/wake` | listener |

use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Instant;

use iceoryx2::node::Node;
use iceoryx2::service::ipc;
use ptswarm_msgs::{ClockMsg, Role, ServiceNames, ShareMsg};

use crate::endpoint::{create_node, take_newest, Inbox, Outbox, PlantLiveness, Wake};
use crate::settings::SwarmServiceSettings;
use crate::wait::Waiter;
use crate::{DropCounters, LeaderTransport, RecvError, TransportError, WaitStrategy};

/// The leader process's iceoryx2 endpoint (node `ptswarm/<run-id>/leader`).
pub struct IceoryxLeader {
    names: ServiceNames,
    run_tag: u64,
    waiter: Waiter,
    clock: Inbox<ClockMsg>,
    share: Outbox<ShareMsg>,
    out_wakes: Vec<Wake>,
    plant: PlantLiveness,
    drops: DropCounters,
    // Dropped last: every port above belongs to it.
    node: Node<ipc::Service>,
}

impl IceoryxLeader {
    /// Creates the leader's node and opens its services; `out_neighbours` are the followers
    /// that receive the leader's share.
    pub fn new(
        run_id: &str,
        out_neighbours: &[usize],
        n_followers: usize,
        wait: WaitStrategy,
    ) -> Result<Self, TransportError> {
        for (pos, k) in out_neighbours.iter().enumerate() {
            if *k >= n_followers || out_neighbours[..pos].contains(k) {
                return Err(TransportError::InvalidArgument(format!(
                    "leader out-neighbour {k} (swarm of {n_followers}, no repeats)"
                )));
            }
        }
        let names = ServiceNames::new(run_id)?;
        let settings = SwarmServiceSettings::for_swarm(n_followers);
        let node = create_node(&names.node_name(Role::Leader))?;
        let waiter = Waiter::new(&node, names.wake(Role::Leader), &settings.wake, wait)?;
        let clock = Inbox::new(&node, names.clock(), &settings.clock)?;
        let share = Outbox::new(&node, names.leader_share(), &settings.share)?;
        let out_wakes = out_neighbours
            .iter()
            .map(|k| Wake::new(&node, names.wake(Role::Follower(*k)), &settings.wake))
            .collect::<Result<Vec<_>, _>>()?;
        let mut plant = PlantLiveness::new(&names);
        plant.alive();
        Ok(Self {
            run_tag: names.run_tag(),
            names,
            waiter,
            clock,
            share,
            out_wakes,
            plant,
            drops: DropCounters::default(),
            node,
        })
    }

    /// The service names of the run.
    pub fn names(&self) -> &ServiceNames {
        &self.names
    }

    /// This endpoint's node name.
    pub fn node_name(&self) -> &str {
        self.node.name().as_str()
    }
}

impl LeaderTransport for IceoryxLeader {
    fn recv_clock(&mut self, tick_at_least: u64, deadline: Instant) -> Result<ClockMsg, RecvError> {
        let Self {
            run_tag,
            waiter,
            clock,
            share,
            out_wakes,
            plant,
            drops,
            ..
        } = self;
        let mut best = None;
        waiter.wait(deadline, |chores| {
            if chores.refresh && share.refresh() {
                for wake in out_wakes.iter() {
                    let _ = wake.notify();
                }
            }
            // The END clock has tick u64::MAX: no upper bound.
            take_newest(
                clock,
                *run_tag,
                None,
                tick_at_least,
                u64::MAX,
                &mut best,
                drops,
            )?;
            if best.is_none() && chores.liveness {
                plant.check()?;
            }
            Ok(best.is_some())
        })?;
        best.ok_or(RecvError::Timeout)
    }

    fn publish_share(&mut self, msg: &ShareMsg) -> Result<(), TransportError> {
        self.share.send(msg)?;
        for wake in &self.out_wakes {
            wake.notify()?;
        }
        Ok(())
    }

    fn plant_alive(&mut self) -> bool {
        self.plant.alive()
    }

    fn drops(&self) -> DropCounters {
        self.drops
    }

    fn set_shutdown_flag(&mut self, flag: Arc<AtomicBool>) {
        self.waiter.set_shutdown_flag(flag);
    }
}
