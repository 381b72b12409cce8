//! A follower's endpoint: its state and its in-neighbours' shares in, its share and command out.
//!
//! | datagram | direction |
//! |---|---|
//! | [`StateMsg`] | `plant.sock` → `uav-<i>.sock`; accepted only from the plant's path |
//! | [`ShareMsg`] | `uav-<j>.sock` / `leader.sock` → `uav-<i>.sock`, for each in-neighbour *j* |
//! | [`ShareMsg`] | `uav-<i>.sock` → `uav-<k>.sock`, for each out-neighbour *k* |
//! | [`CmdMsg`] | `uav-<i>.sock` → `plant.sock` |
//!
//! Everything arrives on the one socket, in any order: a neighbour's share of tick *k* may
//! arrive before this follower's own state of tick *k*. Each wait therefore drains the socket
//! into a held state (the newest; superseded ones count as stale) and per-slot queues of shares,
//! and then answers from those.

use std::collections::VecDeque;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Instant;

use ptswarm_msgs::{CmdMsg, Role, ServiceNames, ShareMsg, StateMsg, LEADER_INDEX};
use ptswarm_transport::{
    check_neighbours, DropCounters, FollowerTransport, RecvError, TransportError, WaitStrategy,
};

use crate::endpoint::Endpoint;
use crate::paths::PeerLiveness;
use crate::socket::{Dest, RecvBuf, Socket};
use crate::wire::{bytes_of, count, is, read, Checked, DropReason};

/// Shares held per in-neighbour slot; the oldest is dropped (and counted) beyond.
const HELD_PER_SLOT: usize = 8;

/// One in-neighbour: who it is, its socket path, and its shares received but not yet used.
struct Slot {
    sender: u32,
    path: Vec<u8>,
    held: VecDeque<ShareMsg>,
}

/// What a follower has received and not yet used.
struct Rx {
    index: usize,
    plant_path: Vec<u8>,
    slots: Vec<Slot>,
    state: Option<StateMsg>,
}

/// A follower process's Unix-socket endpoint (`<run-dir>/uav-<i>.sock`).
pub struct UdsFollower {
    rx: Rx,
    out: Vec<Dest>,
    plant_dest: Dest,
    plant: PeerLiveness,
    ep: Endpoint,
}

impl UdsFollower {
    /// Claims follower `index`'s role in run `run_id` and binds its socket.
    ///
    /// `in_neighbours` lists whose shares this follower needs (`None` = the leader), in the slot
    /// order [`FollowerTransport::collect_shares`] uses; `out_neighbours` lists the followers
    /// this follower sends its share to.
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
        let ep = Endpoint::new(run_id, Role::Follower(index), wait)?;
        let plant_dest = ep.dest(Role::Plant)?;
        let slots = in_neighbours
            .iter()
            .map(|j| {
                let (role, sender) = match j {
                    Some(j) => (Role::Follower(*j), *j as u32),
                    None => (Role::Leader, LEADER_INDEX),
                };
                Ok(Slot {
                    sender,
                    path: ep.dest(role)?.path_bytes().to_vec(),
                    held: VecDeque::with_capacity(HELD_PER_SLOT),
                })
            })
            .collect::<Result<Vec<_>, TransportError>>()?;
        let out = out_neighbours
            .iter()
            .map(|k| ep.dest(Role::Follower(*k)))
            .collect::<Result<Vec<_>, _>>()?;
        let mut plant = PeerLiveness::new(&ep.dir, &ep.names, Role::Plant);
        plant.alive();
        Ok(Self {
            rx: Rx {
                index,
                plant_path: plant_dest.path_bytes().to_vec(),
                slots,
                state: None,
            },
            out,
            plant_dest,
            plant,
            ep,
        })
    }

    /// The names of the run.
    pub fn names(&self) -> &ServiceNames {
        &self.ep.names
    }

    /// This endpoint's node name (`ptswarm/<run-id>/uav/<i>`).
    pub fn node_name(&self) -> String {
        self.ep.node_name()
    }

    /// This follower's vehicle index.
    pub fn index(&self) -> usize {
        self.rx.index
    }

    /// Number of in-neighbour slots.
    pub fn n_slots(&self) -> usize {
        self.rx.slots.len()
    }

    /// The bound socket path.
    pub fn socket_path(&self) -> &std::path::Path {
        self.ep.socket_path()
    }

    /// Sends dropped because the receiver was absent or its queue stayed full.
    pub fn send_drops(&self) -> u64 {
        self.ep.socket.send_drops()
    }
}

impl Rx {
    /// Moves every queued datagram into the held state or the share slots.
    fn drain(
        &mut self,
        socket: &Socket,
        buf: &mut RecvBuf,
        drops: &mut DropCounters,
        run_tag: u64,
    ) -> Result<(), RecvError> {
        let Self {
            index,
            plant_path,
            slots,
            state,
        } = self;
        while socket.try_recv(buf)? {
            let src = buf.source();
            let Some(bytes) = buf.bytes() else {
                count(drops, DropReason::BadLayout);
                continue;
            };
            if is::<StateMsg>(bytes.len()) {
                let Some(msg) = read::<StateMsg>(bytes) else {
                    continue;
                };
                let checked = msg.check(run_tag, |m| {
                    m.vehicle as usize == *index && src == plant_path.as_slice()
                });
                match (checked, state.as_ref()) {
                    (Err(reason), _) => count(drops, reason),
                    (Ok(()), Some(held)) if held.tick > msg.tick => {
                        count(drops, DropReason::StaleTick)
                    }
                    (Ok(()), Some(_)) => {
                        count(drops, DropReason::StaleTick);
                        *state = Some(msg);
                    }
                    (Ok(()), None) => *state = Some(msg),
                }
            } else if is::<ShareMsg>(bytes.len()) {
                let Some(msg) = read::<ShareMsg>(bytes) else {
                    continue;
                };
                let mut slot_of = None;
                let checked = msg.check(run_tag, |m| {
                    slot_of = slots
                        .iter()
                        .position(|s| s.sender == m.sender && s.path.as_slice() == src);
                    slot_of.is_some()
                });
                match (checked, slot_of) {
                    (Ok(()), Some(j)) => {
                        let slot = &mut slots[j];
                        if slot.held.len() == HELD_PER_SLOT {
                            slot.held.pop_front();
                            count(drops, DropReason::FutureTick);
                        }
                        slot.held.push_back(msg);
                    }
                    (Err(reason), _) => count(drops, reason),
                    (Ok(()), None) => count(drops, DropReason::WrongSender),
                }
            } else {
                count(drops, DropReason::BadLayout);
            }
        }
        Ok(())
    }
}

impl FollowerTransport for UdsFollower {
    fn recv_state(&mut self, tick_at_least: u64, deadline: Instant) -> Result<StateMsg, RecvError> {
        let Self { rx, plant, ep, .. } = self;
        let Endpoint {
            run_tag,
            waiter,
            buf,
            drops,
            socket,
            ..
        } = ep;
        waiter.wait(socket, deadline, |chores| {
            rx.drain(socket, buf, drops, *run_tag)?;
            if rx.state.is_some_and(|s| s.tick < tick_at_least) {
                rx.state = None;
                count(drops, DropReason::StaleTick);
            }
            if rx.state.is_some() {
                return Ok(true);
            }
            if chores.liveness {
                plant.check()?;
            }
            Ok(false)
        })?;
        rx.state.take().ok_or(RecvError::Timeout)
    }

    fn publish_share(&mut self, msg: &ShareMsg) -> Result<(), TransportError> {
        for dest in &mut self.out {
            self.ep.socket.send(dest, bytes_of(msg))?;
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
        let n = self.rx.slots.len();
        if pending.len() != n || out.len() != n {
            return Err(RecvError::Transport(format!(
                "collect_shares needs {n} pending flags and outputs, got {} and {}",
                pending.len(),
                out.len()
            )));
        }
        let Self { rx, plant, ep, .. } = self;
        let Endpoint {
            run_tag,
            waiter,
            buf,
            drops,
            socket,
            ..
        } = ep;
        waiter.wait(socket, deadline, |chores| {
            rx.drain(socket, buf, drops, *run_tag)?;
            for (j, slot) in rx.slots.iter_mut().enumerate() {
                if !pending[j] {
                    continue;
                }
                let before = slot.held.len();
                slot.held.retain(|m| m.tick >= tick);
                drops.stale_tick += (before - slot.held.len()) as u64;
                if let Some(pos) = slot.held.iter().position(|m| m.tick == tick) {
                    if let Some(msg) = slot.held.remove(pos) {
                        out[j] = msg;
                        pending[j] = false;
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
        self.ep
            .socket
            .send(&mut self.plant_dest, bytes_of(msg))
            .map(|_| ())
    }

    fn plant_alive(&mut self) -> bool {
        self.plant.alive()
    }

    fn drops(&self) -> DropCounters {
        self.ep.drops
    }

    fn set_shutdown_flag(&mut self, flag: Arc<AtomicBool>) {
        self.ep.waiter.set_shutdown_flag(flag);
    }
}
