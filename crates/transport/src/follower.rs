//! A follower's endpoint: its state in, neighbours' shares in, its share and command out.
//!
//! | channel | port |
//! |---|---|
//! | [`Channel::State`]`(i)` | subscriber |
//! | [`Channel::Share`]`(j)` of each in-neighbour *j* (`None` = the leader) | subscriber, one slot each |
//! | [`Channel::Share`]`(Some(i))` | publisher, read (and woken) by each out-neighbour |
//! | [`Channel::Cmd`]`(i)` | publisher, read (and woken) by the plant |
//!
//! Tick window (see [`check`](crate::check) for the order of the checks): `recv_state(k, ..)`
//! takes the state of tick `k` (a re-offer of the tick answered) or `k + 1`, and beyond that
//! only a re-synchronisation from the plant: this endpoint's first state (start-up, a
//! `--rejoin`), the END state, or a state flagged `REJOIN_ALLOWED` (this follower was declared
//! lost and the plant went on without it). Anything else ahead is `future_tick`, so a forged
//! state far ahead is dropped even before its publisher is looked at; within the window, it is
//! the publisher's identity that protects.
//!
//! Shares of the next tick (a neighbour ahead by one tick) are held per slot, at most
//! [`HELD_PER_SLOT`] (re-offers repeat them); the oldest is dropped (and counted) beyond. A
//! share further ahead is `future_tick`.

use std::collections::VecDeque;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Instant;

use ptswarm_msgs::{state_flags, CmdMsg, Role, ServiceNames, ShareMsg, StateMsg};

use crate::backend::{Backend, Channel, Swarm};
use crate::error::{ArgumentError, RecvError, TransportError};
use crate::protocol::{DropReason, Endpoint, Inbox, Outbox, PlantLiveness, Trust};
use crate::wait::{Input, Missing};
use crate::{DropCounters, FollowerTransport, WaitStrategy};

/// Future-tick shares kept per in-neighbour slot; the oldest is dropped (and counted) beyond.
pub const HELD_PER_SLOT: usize = 8;

/// One in-neighbour: its share subscriber and the future-tick samples received early.
struct Slot<B: Backend> {
    inbox: Inbox<B, ShareMsg>,
    held: VecDeque<ShareMsg>,
}

/// A follower process's endpoint over backend `B` (node `ptswarm/<run-id>/uav/<i>`).
pub struct Follower<B: Backend> {
    index: usize,
    state: Inbox<B, StateMsg>,
    slots: Vec<Slot<B>>,
    share: Outbox<B, ShareMsg>,
    cmd: Outbox<B, CmdMsg>,
    plant: PlantLiveness,
    /// States and shares of a later tick are dropped as future ([`FollowerTransport::set_last_tick`]).
    last_tick: u64,
    /// No state taken yet: the first one may be of any tick (start-up, a rejoin).
    first_state: bool,
    // Dropped last: every port above belongs to its node.
    ep: Endpoint<B>,
}

/// Checks a neighbour list of `of` (`None` = the leader): every index in range, none equal to
/// `of` itself, none listed twice.
pub(crate) fn check_neighbours(
    of: Role,
    n: usize,
    list: impl Iterator<Item = Option<usize>>,
) -> Result<(), ArgumentError> {
    let mut seen = Vec::new();
    for j in list {
        if let Some(j) = j {
            if j >= n || of == Role::Follower(j) {
                return Err(ArgumentError::BadNeighbour {
                    neighbour: j,
                    of,
                    n,
                });
            }
        }
        if seen.contains(&j) {
            return Err(ArgumentError::RepeatedNeighbour { neighbour: j, of });
        }
        seen.push(j);
    }
    Ok(())
}

/// Checks that `of`'s share has no more readers than the run's shares admit.
pub(crate) fn check_readers(of: Role, readers: usize, swarm: Swarm) -> Result<(), ArgumentError> {
    if readers > swarm.share_readers() {
        return Err(ArgumentError::TooManyReaders {
            of,
            readers,
            admitted: swarm.share_readers(),
        });
    }
    Ok(())
}

impl<B: Backend> Follower<B> {
    /// Creates follower `index`'s node and opens its channels in a run of `swarm` (a number
    /// of followers converts into the shape of any graph).
    ///
    /// `in_neighbours` lists whose shares this follower needs (`None` = the leader), in the slot
    /// order [`FollowerTransport::collect_shares`] uses; `out_neighbours` lists the followers
    /// that need this follower's share (at most [`Swarm::share_readers`]).
    pub fn new(
        run_id: &str,
        index: usize,
        in_neighbours: &[Option<usize>],
        out_neighbours: &[usize],
        swarm: impl Into<Swarm>,
        wait: WaitStrategy,
    ) -> Result<Self, TransportError> {
        let swarm = swarm.into();
        let n_followers = swarm.followers();
        if index >= n_followers {
            return Err(ArgumentError::VehicleOutOfRange {
                index,
                n: n_followers,
            }
            .into());
        }
        let me = Role::Follower(index);
        check_neighbours(me, n_followers, in_neighbours.iter().copied())?;
        check_neighbours(me, n_followers, out_neighbours.iter().map(|k| Some(*k)))?;
        check_readers(me, out_neighbours.len(), swarm)?;
        let mut ep = Endpoint::<B>::new(run_id, me, swarm, wait)?;
        let state = ep.inbox(Channel::State(index))?;
        let slots = in_neighbours
            .iter()
            .map(|j| {
                Ok(Slot {
                    inbox: ep.inbox(Channel::Share(*j))?,
                    held: VecDeque::with_capacity(HELD_PER_SLOT),
                })
            })
            .collect::<Result<Vec<_>, TransportError>>()?;
        let readers: Vec<Role> = out_neighbours.iter().map(|k| Role::Follower(*k)).collect();
        let share = ep.outbox(Channel::Share(Some(index)), &readers, true)?;
        let cmd = ep.outbox(Channel::Cmd(index), &[Role::Plant], true)?;
        let mut plant = PlantLiveness::default();
        plant.alive(&ep.node);
        Ok(Self {
            index,
            state,
            slots,
            share,
            cmd,
            plant,
            last_tick: u64::MAX,
            first_state: true,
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

    /// This follower's vehicle index.
    pub fn index(&self) -> usize {
        self.index
    }

    /// Number of in-neighbour slots.
    pub fn n_slots(&self) -> usize {
        self.slots.len()
    }

    /// Sends the backend dropped because a receiver was absent or stayed full.
    pub fn send_drops(&self) -> u64 {
        use crate::backend::BackendNode;
        self.ep.node.send_drops()
    }
}

impl<B: Backend> FollowerTransport for Follower<B> {
    fn recv_state(&mut self, tick_at_least: u64, deadline: Instant) -> Result<StateMsg, RecvError> {
        let Self {
            state,
            share,
            cmd,
            plant,
            last_tick,
            first_state,
            ep,
            ..
        } = self;
        let Endpoint {
            run_tag,
            waiter,
            drops,
            node,
            ..
        } = ep;
        let last_tick = *last_tick;
        let first = *first_state;
        let window_end = tick_at_least.saturating_add(1).min(last_tick);
        let resync = |m: &StateMsg, _: Trust| {
            m.tick <= last_tick
                && (first || m.flags & (state_flags::END | state_flags::REJOIN_ALLOWED) != 0)
        };
        let mut best = None;
        waiter.wait_for(Input::State, deadline, |chores| {
            if chores.refresh {
                share.refresh();
                cmd.refresh();
            }
            state.take_newest(
                *run_tag,
                tick_at_least,
                window_end,
                resync,
                &mut best,
                drops,
            )?;
            if best.is_none() && chores.liveness {
                plant.check(node)?;
            }
            Ok(best.is_some())
        })?;
        let got = best.ok_or(RecvError::Timeout)?;
        *first_state = false;
        Ok(got)
    }

    fn publish_share(&mut self, msg: &ShareMsg) -> Result<(), TransportError> {
        self.share.send(msg)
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
            return Err(ArgumentError::BufferLength {
                expected: n,
                pending: pending.len(),
                out: out.len(),
            }
            .into());
        }
        let Self {
            slots,
            share,
            cmd,
            plant,
            last_tick,
            ep,
            ..
        } = self;
        let Endpoint {
            run_tag,
            waiter,
            drops,
            node,
            ..
        } = ep;
        waiter.wait_for(Input::Shares, deadline, |chores| {
            if chores.refresh {
                share.refresh();
                cmd.refresh();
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
                let next = tick.saturating_add(1);
                while let Some((msg, trust)) = slot.inbox.next_checked(*run_tag, drops)? {
                    if msg.tick < tick {
                        drops.count(DropReason::StaleTick);
                    } else if msg.tick > next || msg.tick > *last_tick {
                        drops.count(DropReason::FutureTick);
                    } else if trust == Trust::Untrusted {
                        drops.count(DropReason::UntrustedPublisher);
                    } else if msg.tick == tick {
                        out[j] = msg;
                        pending[j] = false;
                        break;
                    } else {
                        if slot.held.len() == HELD_PER_SLOT {
                            slot.held.pop_front();
                            drops.count(DropReason::FutureTick);
                        }
                        slot.held.push_back(msg);
                    }
                }
            }
            let missing = pending.iter().filter(|p| **p).count();
            if missing > 0 && chores.liveness {
                plant.check(node)?;
            }
            Ok(Missing(missing))
        })
    }

    fn publish_cmd(&mut self, msg: &CmdMsg) -> Result<(), TransportError> {
        self.cmd.send(msg)
    }

    fn plant_alive(&mut self) -> bool {
        self.plant.alive(&self.ep.node)
    }

    fn set_last_tick(&mut self, last_tick: u64) {
        self.last_tick = last_tick;
    }

    fn drops(&self) -> DropCounters {
        self.ep.drops
    }

    fn set_shutdown_flag(&mut self, flag: Arc<AtomicBool>) {
        self.ep.waiter.set_shutdown_flag(flag);
    }
}
