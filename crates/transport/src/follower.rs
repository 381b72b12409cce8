//! A follower's endpoint: its state in, neighbours' shares in, its share and command out.
//!
//! | service | port |
//! |---|---|
//! | `uav/<i>/state` | subscriber |
//! | `uav/<j>/share` (each in-neighbour *j*), `leader/share` (if the leader is one) | subscriber |
//! | `uav/<i>/share` | publisher, then notify `uav/<k>/wake` of each out-neighbour *k* |
//! | `uav/<i>/cmd` | publisher, then notify `plant/wake` |
//! | `uav/<i>/wake` | listener |

use std::collections::VecDeque;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Instant;

use iceoryx2::node::Node;
use iceoryx2::service::ipc;
use ptswarm_msgs::{CmdMsg, Role, ServiceNames, ShareMsg, StateMsg, LEADER_INDEX};

use crate::endpoint::{
    create_node, index_u32, take_newest, Checked, DropReason, Inbox, Outbox, PlantLiveness, Wake,
};
use crate::settings::SwarmServiceSettings;
use crate::wait::Waiter;
use crate::{DropCounters, FollowerTransport, RecvError, TransportError, WaitStrategy};

/// Future-tick shares kept per in-neighbour slot; the oldest is dropped (and counted) beyond.
const HELD_PER_SLOT: usize = 8;

/// One in-neighbour: its share subscriber and the future-tick samples received early.
struct Slot {
    sender: u32,
    inbox: Inbox<ShareMsg>,
    held: VecDeque<ShareMsg>,
}

/// A follower process's iceoryx2 endpoint (node `ptswarm/<run-id>/uav/<i>`).
pub struct IceoryxFollower {
    names: ServiceNames,
    run_tag: u64,
    index: usize,
    waiter: Waiter,
    state: Inbox<StateMsg>,
    slots: Vec<Slot>,
    share: Outbox<ShareMsg>,
    out_wakes: Vec<Wake>,
    cmd: Outbox<CmdMsg>,
    plant_wake: Wake,
    plant: PlantLiveness,
    drops: DropCounters,
    /// States and shares of a later tick are dropped as future ([`IceoryxFollower::set_last_tick`]).
    last_tick: u64,
    // Dropped last: every port above belongs to it.
    node: Node<ipc::Service>,
}

/// Checks a follower's neighbour list (`None` = the leader): every index in range, none equal
/// to the follower itself, none listed twice. Shared by every transport's follower endpoint.
pub fn check_neighbours(
    index: usize,
    n: usize,
    list: impl Iterator<Item = Option<usize>>,
    what: &str,
) -> Result<(), TransportError> {
    let mut seen = Vec::new();
    for j in list {
        if let Some(j) = j {
            if j >= n || j == index {
                return Err(TransportError::InvalidArgument(format!(
                    "{what} {j} of follower {index} in a swarm of {n}"
                )));
            }
        }
        if seen.contains(&j) {
            return Err(TransportError::InvalidArgument(format!(
                "{what} {j:?} of follower {index} listed twice"
            )));
        }
        seen.push(j);
    }
    Ok(())
}

impl IceoryxFollower {
    /// Creates follower `index`'s node and opens its services.
    ///
    /// `in_neighbours` lists whose shares this follower needs (`None` = the leader), in the slot
    /// order [`FollowerTransport::collect_shares`] uses; `out_neighbours` lists the followers
    /// that need this follower's share (they are woken after each share).
    pub fn new(
        run_id: &str,
        index: usize,
        in_neighbours: &[Option<usize>],
        out_neighbours: &[usize],
        n_followers: usize,
        wait: WaitStrategy,
    ) -> Result<Self, TransportError> {
        if index >= n_followers {
            return Err(TransportError::InvalidArgument(format!(
                "follower {index} of a swarm of {n_followers}"
            )));
        }
        check_neighbours(
            index,
            n_followers,
            in_neighbours.iter().copied(),
            "in-neighbour",
        )?;
        check_neighbours(
            index,
            n_followers,
            out_neighbours.iter().map(|k| Some(*k)),
            "out-neighbour",
        )?;
        let names = ServiceNames::new(run_id)?;
        let settings = SwarmServiceSettings::for_swarm(n_followers);
        let node = create_node(&names.node_name(Role::Follower(index)))?;
        // The listener first: every sample that arrives after a subscriber exists is then
        // followed by a wake-up this listener sees.
        let waiter = Waiter::new(
            &node,
            names.wake(Role::Follower(index)),
            &settings.wake,
            wait,
        )?;
        let state = Inbox::new(&node, names.state(index), &settings.state)?;
        let slots = in_neighbours
            .iter()
            .map(|j| {
                let (name, sender) = match j {
                    Some(j) => (names.share(*j), index_u32(*j)),
                    None => (names.leader_share(), LEADER_INDEX),
                };
                Ok(Slot {
                    sender,
                    inbox: Inbox::new(&node, name, &settings.share)?,
                    held: VecDeque::with_capacity(HELD_PER_SLOT),
                })
            })
            .collect::<Result<Vec<_>, TransportError>>()?;
        let share = Outbox::new(&node, names.share(index), &settings.share)?;
        let out_wakes = out_neighbours
            .iter()
            .map(|k| Wake::new(&node, names.wake(Role::Follower(*k)), &settings.wake))
            .collect::<Result<Vec<_>, _>>()?;
        let cmd = Outbox::new(&node, names.cmd(index), &settings.cmd)?;
        let plant_wake = Wake::new(&node, names.wake(Role::Plant), &settings.wake)?;
        let mut plant = PlantLiveness::new(&names);
        plant.alive();
        Ok(Self {
            run_tag: names.run_tag(),
            names,
            index,
            waiter,
            state,
            slots,
            share,
            out_wakes,
            cmd,
            plant_wake,
            plant,
            drops: DropCounters::default(),
            last_tick: u64::MAX,
            node,
        })
    }

    /// The last tick of the run (that of the plant's END state, `duration / dt`): a state or
    /// share of a later tick can only come from a foreign publisher, and would otherwise be
    /// taken as the newest state or held for a tick that never comes. Such samples are dropped
    /// and counted as `future_tick`. Unbounded until called.
    pub fn set_last_tick(&mut self, last_tick: u64) {
        self.last_tick = last_tick;
    }

    /// The service names of the run.
    pub fn names(&self) -> &ServiceNames {
        &self.names
    }

    /// This endpoint's node name.
    pub fn node_name(&self) -> &str {
        self.node.name().as_str()
    }

    /// This follower's vehicle index.
    pub fn index(&self) -> usize {
        self.index
    }

    /// Number of in-neighbour slots.
    pub fn n_slots(&self) -> usize {
        self.slots.len()
    }

    fn refresh_outboxes(
        share: &mut Outbox<ShareMsg>,
        out_wakes: &[Wake],
        cmd: &mut Outbox<CmdMsg>,
        plant_wake: &Wake,
    ) {
        if share.refresh() {
            for wake in out_wakes {
                let _ = wake.notify();
            }
        }
        if cmd.refresh() {
            let _ = plant_wake.notify();
        }
    }
}

impl FollowerTransport for IceoryxFollower {
    fn recv_state(&mut self, tick_at_least: u64, deadline: Instant) -> Result<StateMsg, RecvError> {
        let Self {
            run_tag,
            index,
            waiter,
            state,
            share,
            out_wakes,
            cmd,
            plant_wake,
            plant,
            drops,
            last_tick,
            ..
        } = self;
        let mut best = None;
        waiter.wait(deadline, |chores| {
            if chores.refresh {
                Self::refresh_outboxes(share, out_wakes, cmd, plant_wake);
            }
            take_newest(
                state,
                *run_tag,
                Some(index_u32(*index)),
                tick_at_least,
                *last_tick,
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

    fn collect_shares(
        &mut self,
        tick: u64,
        pending: &mut [bool],
        out: &mut [ShareMsg],
        deadline: Instant,
    ) -> Result<(), RecvError> {
        let n = self.slots.len();
        if pending.len() != n || out.len() != n {
            return Err(RecvError::Transport(format!(
                "collect_shares needs {n} pending flags and outputs, got {} and {}",
                pending.len(),
                out.len()
            )));
        }
        let Self {
            run_tag,
            waiter,
            slots,
            share,
            out_wakes,
            cmd,
            plant_wake,
            plant,
            drops,
            last_tick,
            ..
        } = self;
        waiter.wait(deadline, |chores| {
            if chores.refresh {
                Self::refresh_outboxes(share, out_wakes, cmd, plant_wake);
            }
            for (j, slot) in slots.iter_mut().enumerate() {
                if !pending[j] {
                    continue;
                }
                while slot.held.front().is_some_and(|m| m.tick < tick) {
                    slot.held.pop_front();
                    drops.count(DropReason::StaleTick);
                }
                if let Some(pos) = slot.held.iter().position(|m| m.tick == tick) {
                    if let Some(msg) = slot.held.remove(pos) {
                        out[j] = msg;
                        pending[j] = false;
                        continue;
                    }
                }
                while let Some(msg) = slot.inbox.next()? {
                    if let Err(reason) = msg.check(*run_tag, Some(slot.sender)) {
                        drops.count(reason);
                    } else if msg.tick == tick {
                        out[j] = msg;
                        pending[j] = false;
                        break;
                    } else if msg.tick < tick {
                        drops.count(DropReason::StaleTick);
                    } else if msg.tick > *last_tick {
                        drops.count(DropReason::FutureTick);
                    } else {
                        if slot.held.len() == HELD_PER_SLOT {
                            slot.held.pop_front();
                            drops.count(DropReason::FutureTick);
                        }
                        slot.held.push_back(msg);
                    }
                }
            }
            let done = !pending.iter().any(|p| *p);
            if !done && chores.liveness {
                plant.check()?;
            }
            Ok(done)
        })
    }

    fn publish_cmd(&mut self, msg: &CmdMsg) -> Result<(), TransportError> {
        self.cmd.send(msg)?;
        self.plant_wake.notify()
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
