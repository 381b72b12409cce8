//! The plant's endpoint: states and clock out, commands in, peer liveness.
//!
//! | channel | port |
//! |---|---|
//! | [`Channel::State`]`(i)` (each *i*) | publisher, read (and woken) by follower *i* |
//! | [`Channel::Cmd`]`(i)` (each *i*) | subscriber |
//! | [`Channel::Clock`] | publisher, read (and woken) by the leader |
//! | [`Channel::Telemetry`] | publisher, read by [`TELEMETRY_READER`](crate::TELEMETRY_READER), not woken |
//!
//! A command is taken only for the tick being collected (older: `stale_tick`, newer:
//! `future_tick`) and only from follower *i*'s publisher on [`Channel::Cmd`]`(i)`
//! (`untrusted_publisher` otherwise; see [`check`](crate::check) for the order of the checks).

use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Instant;

use ptswarm_msgs::{stamp, ClockMsg, CmdMsg, Role, ServiceNames, StateMsg, TelemetryMsg};

use crate::backend::{Backend, BackendNode, Channel};
use crate::error::{ArgumentError, Operation, RecvError, TransportError};
use crate::protocol::{
    backend_err, recv_err, DropReason, Endpoint, GroupWake, Inbox, Outbox, PeerWatch, Trust,
};
use crate::wait::{Input, Missing};
use crate::{DropCounters, PlantTransport, WaitStrategy};

/// The plant process's endpoint over backend `B` (node `ptswarm/<run-id>/plant`).
pub struct Plant<B: Backend> {
    cmds: Vec<Inbox<B, CmdMsg>>,
    states: Vec<Outbox<B, StateMsg>>,
    clock: Outbox<B, ClockMsg>,
    telemetry: Outbox<B, TelemetryMsg>,
    /// The backend's one wake-up of every follower and the leader, if it has one: then the
    /// states and the clock are sent without their own wake-ups, and the group is woken once,
    /// after the last follower's state (or when the plant starts to wait).
    group: Option<GroupWake<B>>,
    peers: PeerWatch,
    // Dropped last: every port above belongs to its node.
    ep: Endpoint<B>,
}

impl<B: Backend> Plant<B> {
    /// Creates the plant's node and opens every channel of a run with `n_followers` followers.
    pub fn new(
        run_id: &str,
        n_followers: usize,
        wait: WaitStrategy,
    ) -> Result<Self, TransportError> {
        if n_followers == 0 {
            return Err(ArgumentError::NoFollowers.into());
        }
        let mut ep = Endpoint::<B>::new(run_id, Role::Plant, n_followers.into(), wait)?;
        let members: Vec<Role> = (0..n_followers)
            .map(Role::Follower)
            .chain([Role::Leader])
            .collect();
        let group = ep
            .node
            .group_notifier(&members)
            .map_err(backend_err::<B>(Operation::OpenNotifier(Role::Leader)))?
            .map(GroupWake::new);
        let each = group.is_none();
        let mut cmds = Vec::with_capacity(n_followers);
        let mut states = Vec::with_capacity(n_followers);
        for i in 0..n_followers {
            cmds.push(ep.inbox(Channel::Cmd(i))?);
            states.push(ep.outbox(Channel::State(i), &[Role::Follower(i)], each)?);
        }
        let clock = ep.outbox(Channel::Clock, &[Role::Leader], each)?;
        let telemetry = ep.outbox(Channel::Telemetry, &[crate::TELEMETRY_READER], false)?;
        Ok(Self {
            cmds,
            states,
            clock,
            telemetry,
            group,
            peers: PeerWatch::default(),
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

    /// Number of followers.
    pub fn n_followers(&self) -> usize {
        self.states.len()
    }

    /// True when follower `vehicle` is connected to its state channel (a start-up barrier may
    /// wait for all; the transport itself needs none).
    pub fn follower_connected(&self, vehicle: usize) -> bool {
        self.states
            .get(vehicle)
            .is_some_and(|s| s.subscribers() > 0)
    }

    /// True when the leader is connected to the clock.
    pub fn leader_connected(&self) -> bool {
        self.clock.subscribers() > 0
    }

    /// Sends the backend dropped because a receiver was absent or stayed full.
    pub fn send_drops(&self) -> u64 {
        self.ep.node.send_drops()
    }
}

impl<B: Backend> PlantTransport for Plant<B> {
    fn publish_clock(&mut self, msg: &ClockMsg) -> Result<(), TransportError> {
        self.clock.send(msg)?;
        if let Some(g) = self.group.as_mut() {
            g.owe();
        }
        Ok(())
    }

    /// With a group wake-up, the state of the last follower (or the next wait) wakes them all.
    fn publish_state(&mut self, vehicle: usize, msg: &StateMsg) -> Result<(), TransportError> {
        let n = self.states.len();
        self.states
            .get_mut(vehicle)
            .ok_or(ArgumentError::VehicleOutOfRange { index: vehicle, n })?
            .send(msg)?;
        if let Some(g) = self.group.as_mut() {
            g.owe();
            if vehicle + 1 == n {
                g.flush()
                    .map_err(backend_err::<B>(Operation::NotifyGroup))?;
            }
        }
        Ok(())
    }

    fn collect_cmds(
        &mut self,
        tick: u64,
        pending: &mut [bool],
        out: &mut [CmdMsg],
        deadline: Instant,
    ) -> Result<(), RecvError> {
        let n = self.cmds.len();
        if pending.len() != n || out.len() != n {
            return Err(ArgumentError::BufferLength {
                expected: n,
                pending: pending.len(),
                out: out.len(),
            }
            .into());
        }
        if let Some(g) = self.group.as_mut() {
            g.flush().map_err(recv_err::<B>(Operation::NotifyGroup))?;
        }
        let Self {
            cmds,
            states,
            clock,
            telemetry,
            group,
            ep,
            ..
        } = self;
        let Endpoint {
            run_tag,
            waiter,
            drops,
            ..
        } = ep;
        waiter.wait_for(Input::Cmds, deadline, |chores| {
            if chores.refresh {
                let mut again = false;
                for state in states.iter_mut() {
                    again |= state.refresh();
                }
                again |= clock.refresh();
                telemetry.refresh();
                if let (true, Some(g)) = (again, group.as_mut()) {
                    g.owe();
                    let _ = g.flush();
                }
            }
            for (i, inbox) in cmds.iter_mut().enumerate() {
                if !pending[i] {
                    continue;
                }
                while let Some((msg, trust)) = inbox.next_checked(*run_tag, drops)? {
                    if msg.tick < tick {
                        drops.count(DropReason::StaleTick);
                    } else if msg.tick > tick {
                        drops.count(DropReason::FutureTick);
                    } else if trust == Trust::Untrusted {
                        drops.count(DropReason::UntrustedPublisher);
                    } else {
                        out[i] = msg;
                        // The follower → plant hop ends here (latency.json `cmd_hop`).
                        out[i].stamps[stamp::CMD_RECEIVED] = crate::now_ns();
                        pending[i] = false;
                        break;
                    }
                }
            }
            Ok(Missing(pending.iter().filter(|p| **p).count()))
        })
    }

    fn publish_telemetry(&mut self, msg: &TelemetryMsg) -> Result<(), TransportError> {
        self.telemetry.send(msg)
    }

    fn publish_telemetry_with(
        &mut self,
        fill: &mut dyn FnMut(&mut TelemetryMsg),
    ) -> Result<(), TransportError> {
        self.telemetry.send_with(fill)
    }

    fn dead_peers(&mut self) -> Vec<Role> {
        self.peers.poll(&self.ep.node)
    }

    fn drops(&self) -> DropCounters {
        self.ep.drops
    }

    fn set_shutdown_flag(&mut self, flag: Arc<AtomicBool>) {
        self.ep.waiter.set_shutdown_flag(flag);
    }
}
