//! The leader's endpoint: the clock in, its share out.
//!
//! | datagram | direction |
//! |---|---|
//! | [`ClockMsg`] | `plant.sock` → `leader.sock`; accepted only from the plant's path |
//! | [`ShareMsg`] | `leader.sock` → `uav-<k>.sock`, for each out-neighbour *k* |

use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Instant;

use ptswarm_msgs::{ClockMsg, Role, ServiceNames, ShareMsg};
use ptswarm_transport::{DropCounters, LeaderTransport, RecvError, TransportError, WaitStrategy};

use crate::endpoint::Endpoint;
use crate::paths::PeerLiveness;
use crate::socket::Dest;
use crate::wire::{bytes_of, count, is, read, Checked, DropReason};

/// The leader process's Unix-socket endpoint (`<run-dir>/leader.sock`).
pub struct UdsLeader {
    plant_path: Vec<u8>,
    clock: Option<ClockMsg>,
    out: Vec<Dest>,
    plant: PeerLiveness,
    ep: Endpoint,
}

impl UdsLeader {
    /// Claims the leader role of run `run_id`; `out_neighbours` are the followers that need the
    /// leader's share.
    pub fn new(
        run_id: &str,
        out_neighbours: &[usize],
        n_followers: usize,
        wait: WaitStrategy,
    ) -> Result<Self, TransportError> {
        if let Some(k) = out_neighbours.iter().find(|k| **k >= n_followers) {
            return Err(TransportError::InvalidArgument(format!(
                "out-neighbour {k} of the leader in a swarm of {n_followers}"
            )));
        }
        let ep = Endpoint::new(run_id, Role::Leader, wait)?;
        let plant_path = ep.dest(Role::Plant)?.path_bytes().to_vec();
        let out = out_neighbours
            .iter()
            .map(|k| ep.dest(Role::Follower(*k)))
            .collect::<Result<Vec<_>, _>>()?;
        let mut plant = PeerLiveness::new(&ep.dir, &ep.names, Role::Plant);
        plant.alive();
        Ok(Self {
            plant_path,
            clock: None,
            out,
            plant,
            ep,
        })
    }

    /// The names of the run.
    pub fn names(&self) -> &ServiceNames {
        &self.ep.names
    }

    /// This endpoint's node name (`ptswarm/<run-id>/leader`).
    pub fn node_name(&self) -> String {
        self.ep.node_name()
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

impl LeaderTransport for UdsLeader {
    fn recv_clock(&mut self, tick_at_least: u64, deadline: Instant) -> Result<ClockMsg, RecvError> {
        let Self {
            plant_path,
            clock,
            plant,
            ep,
            ..
        } = self;
        let Endpoint {
            run_tag,
            waiter,
            buf,
            drops,
            socket,
            ..
        } = ep;
        waiter.wait(socket, deadline, |chores| {
            while socket.try_recv(buf)? {
                let src = buf.source();
                let Some(msg) = buf
                    .bytes()
                    .filter(|b| is::<ClockMsg>(b.len()))
                    .and_then(read::<ClockMsg>)
                else {
                    count(drops, DropReason::BadLayout);
                    continue;
                };
                match (
                    msg.check(*run_tag, |_| src == plant_path.as_slice()),
                    clock.as_ref(),
                ) {
                    (Err(reason), _) => count(drops, reason),
                    (Ok(()), Some(held)) if held.tick > msg.tick => {
                        count(drops, DropReason::StaleTick)
                    }
                    (Ok(()), Some(_)) => {
                        count(drops, DropReason::StaleTick);
                        *clock = Some(msg);
                    }
                    (Ok(()), None) => *clock = Some(msg),
                }
            }
            if clock.is_some_and(|c| c.tick < tick_at_least) {
                *clock = None;
                count(drops, DropReason::StaleTick);
            }
            if clock.is_some() {
                return Ok(true);
            }
            if chores.liveness {
                plant.check()?;
            }
            Ok(false)
        })?;
        clock.take().ok_or(RecvError::Timeout)
    }

    fn publish_share(&mut self, msg: &ShareMsg) -> Result<(), TransportError> {
        for dest in &mut self.out {
            self.ep.socket.send(dest, bytes_of(msg))?;
        }
        Ok(())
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
