//! The plant's endpoint: states to every follower, the clock to the leader, commands in.
//!
//! | datagram | direction |
//! |---|---|
//! | [`StateMsg`] | plant → `uav-<i>.sock` |
//! | [`ClockMsg`] | plant → `leader.sock` |
//! | [`TelemetryMsg`] | plant → `telemetry.sock` (if a monitor bound it; dropped otherwise) |
//! | [`CmdMsg`] | `uav-<i>.sock` → `plant.sock`; accepted only from follower *i*'s path |
//!
//! [`PlantTransport::collect_cmds`] stamps `stamps[CMD_RECEIVED]` of each command it accepts
//! (`CLOCK_MONOTONIC`, when the datagram was read), so latency.json has the follower → plant hop.

use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Instant;

use ptswarm_msgs::{stamp, ClockMsg, CmdMsg, Role, ServiceNames, StateMsg, TelemetryMsg};
use ptswarm_transport::{
    now_ns, DropCounters, PlantTransport, RecvError, TransportError, WaitStrategy,
};

use crate::endpoint::Endpoint;
use crate::paths::PeerWatch;
use crate::socket::Dest;
use crate::wire::{bytes_of, count, is, read, Checked, DropReason};

/// The plant process's Unix-socket endpoint (`<run-dir>/plant.sock`).
pub struct UdsPlant {
    ep: Endpoint,
    states: Vec<Dest>,
    leader: Dest,
    telemetry: Dest,
    peers: PeerWatch,
}

impl UdsPlant {
    /// Claims the plant role of run `run_id` with `n_followers` followers and binds its socket.
    pub fn new(
        run_id: &str,
        n_followers: usize,
        wait: WaitStrategy,
    ) -> Result<Self, TransportError> {
        if n_followers == 0 {
            return Err(TransportError::InvalidArgument(
                "a swarm needs at least one follower".into(),
            ));
        }
        let ep = Endpoint::new(run_id, Role::Plant, wait)?;
        let states = (0..n_followers)
            .map(|i| ep.dest(Role::Follower(i)))
            .collect::<Result<Vec<_>, _>>()?;
        let leader = ep.dest(Role::Leader)?;
        let telemetry = ep.dest(Role::Tool("telemetry"))?;
        let peers = PeerWatch::new(&ep.dir, &ep.names, Role::Plant);
        Ok(Self {
            ep,
            states,
            leader,
            telemetry,
            peers,
        })
    }

    /// The names of the run.
    pub fn names(&self) -> &ServiceNames {
        &self.ep.names
    }

    /// This endpoint's node name (`ptswarm/<run-id>/plant`).
    pub fn node_name(&self) -> String {
        self.ep.node_name()
    }

    /// The bound socket path.
    pub fn socket_path(&self) -> &std::path::Path {
        self.ep.socket_path()
    }

    /// Number of followers.
    pub fn n_followers(&self) -> usize {
        self.states.len()
    }

    /// Sends dropped because the receiver was absent or its queue stayed full.
    pub fn send_drops(&self) -> u64 {
        self.ep.socket.send_drops()
    }
}

impl PlantTransport for UdsPlant {
    fn publish_clock(&mut self, msg: &ClockMsg) -> Result<(), TransportError> {
        self.ep
            .socket
            .send(&mut self.leader, bytes_of(msg))
            .map(|_| ())
    }

    fn publish_state(&mut self, vehicle: usize, msg: &StateMsg) -> Result<(), TransportError> {
        let n = self.states.len();
        let Some(dest) = self.states.get_mut(vehicle) else {
            return Err(TransportError::InvalidArgument(format!(
                "vehicle {vehicle} of a swarm of {n}"
            )));
        };
        self.ep.socket.send(dest, bytes_of(msg)).map(|_| ())
    }

    fn collect_cmds(
        &mut self,
        tick: u64,
        pending: &mut [bool],
        out: &mut [CmdMsg],
        deadline: Instant,
    ) -> Result<(), RecvError> {
        let n = self.states.len();
        if pending.len() != n || out.len() != n {
            return Err(RecvError::Transport(format!(
                "collect_cmds needs {n} pending flags and outputs, got {} and {}",
                pending.len(),
                out.len()
            )));
        }
        let Self { ep, states, .. } = self;
        let Endpoint {
            run_tag,
            waiter,
            buf,
            drops,
            socket,
            ..
        } = ep;
        waiter.wait(socket, deadline, |_| {
            while socket.try_recv(buf)? {
                let Some(bytes) = buf.bytes().filter(|b| is::<CmdMsg>(b.len())) else {
                    count(drops, DropReason::BadLayout);
                    continue;
                };
                let Some(msg) = read::<CmdMsg>(bytes) else {
                    continue;
                };
                let src = buf.source();
                let checked = msg.check(*run_tag, |m| {
                    states
                        .get(m.vehicle as usize)
                        .is_some_and(|d| d.path_bytes() == src)
                });
                let i = msg.vehicle as usize;
                if let Err(reason) = checked {
                    count(drops, reason);
                } else if msg.tick == tick && pending[i] {
                    out[i] = msg;
                    out[i].stamps[stamp::CMD_RECEIVED] = now_ns();
                    pending[i] = false;
                } else if msg.tick <= tick {
                    // Older, or a repeat of a command already collected.
                    count(drops, DropReason::StaleTick);
                } else {
                    count(drops, DropReason::FutureTick);
                }
            }
            Ok(!pending.iter().any(|p| *p))
        })
    }

    fn publish_telemetry(&mut self, msg: &TelemetryMsg) -> Result<(), TransportError> {
        self.ep
            .socket
            .send(&mut self.telemetry, bytes_of(msg))
            .map(|_| ())
    }

    fn dead_peers(&mut self) -> Vec<String> {
        self.peers.poll()
    }

    fn drops(&self) -> DropCounters {
        self.ep.drops
    }

    fn set_shutdown_flag(&mut self, flag: Arc<AtomicBool>) {
        self.ep.waiter.set_shutdown_flag(flag);
    }
}
