//! The plant's endpoint: states and clock out, commands in, peer liveness.
//!
//! | service | port |
//! |---|---|
//! | `uav/<i>/state` (each *i*) | publisher, then notify `uav/<i>/wake` |
//! | `uav/<i>/cmd` (each *i*) | subscriber |
//! | `clock` | publisher, then notify `leader/wake` |
//! | `telemetry` | publisher |
//! | `plant/wake` | listener |

use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Instant;

use iceoryx2::node::Node;
use iceoryx2::service::ipc;
use ptswarm_msgs::{stamp, ClockMsg, CmdMsg, Role, ServiceNames, StateMsg, TelemetryMsg};

use crate::endpoint::{create_node, index_u32, Checked, DropReason, Inbox, Outbox, Wake};
use crate::resources::PeerWatch;
use crate::settings::SwarmServiceSettings;
use crate::wait::Waiter;
use crate::{DropCounters, PlantTransport, RecvError, TransportError, WaitStrategy};

/// The plant process's iceoryx2 endpoint (node `ptswarm/<run-id>/plant`).
pub struct IceoryxPlant {
    names: ServiceNames,
    run_tag: u64,
    waiter: Waiter,
    cmds: Vec<Inbox<CmdMsg>>,
    states: Vec<Outbox<StateMsg>>,
    follower_wakes: Vec<Wake>,
    clock: Outbox<ClockMsg>,
    leader_wake: Wake,
    telemetry: Outbox<TelemetryMsg>,
    peers: PeerWatch,
    drops: DropCounters,
    // Dropped last: every port above belongs to it.
    node: Node<ipc::Service>,
}

impl IceoryxPlant {
    /// Creates the plant's node and opens (or creates) every service of a run with
    /// `n_followers` followers.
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
        let names = ServiceNames::new(run_id)?;
        let settings = SwarmServiceSettings::for_swarm(n_followers);
        let node = create_node(&names.node_name(Role::Plant))?;
        let waiter = Waiter::new(&node, names.wake(Role::Plant), &settings.wake, wait)?;
        let mut cmds = Vec::with_capacity(n_followers);
        let mut states = Vec::with_capacity(n_followers);
        let mut follower_wakes = Vec::with_capacity(n_followers);
        for i in 0..n_followers {
            cmds.push(Inbox::new(&node, names.cmd(i), &settings.cmd)?);
            states.push(Outbox::new(&node, names.state(i), &settings.state)?);
            follower_wakes.push(Wake::new(
                &node,
                names.wake(Role::Follower(i)),
                &settings.wake,
            )?);
        }
        let clock = Outbox::new(&node, names.clock(), &settings.clock)?;
        let leader_wake = Wake::new(&node, names.wake(Role::Leader), &settings.wake)?;
        let telemetry = Outbox::new(&node, names.telemetry(), &settings.telemetry)?;
        let peers = PeerWatch::new(names.clone(), node.id().value());
        Ok(Self {
            run_tag: names.run_tag(),
            names,
            waiter,
            cmds,
            states,
            follower_wakes,
            clock,
            leader_wake,
            telemetry,
            peers,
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

    /// Number of followers.
    pub fn n_followers(&self) -> usize {
        self.states.len()
    }

    /// True when follower `vehicle` has subscribed to its state (a start-up barrier may wait
    /// for all; the transport itself needs none, see [`crate::settings`]).
    pub fn follower_connected(&self, vehicle: usize) -> bool {
        self.states
            .get(vehicle)
            .is_some_and(|s| s.number_of_subscribers() > 0)
    }

    /// True when the leader has subscribed to the clock.
    pub fn leader_connected(&self) -> bool {
        self.clock.number_of_subscribers() > 0
    }
}

impl PlantTransport for IceoryxPlant {
    fn publish_clock(&mut self, msg: &ClockMsg) -> Result<(), TransportError> {
        self.clock.send(msg)?;
        self.leader_wake.notify()
    }

    fn publish_state(&mut self, vehicle: usize, msg: &StateMsg) -> Result<(), TransportError> {
        let n = self.states.len();
        let (Some(outbox), Some(wake)) =
            (self.states.get(vehicle), self.follower_wakes.get(vehicle))
        else {
            return Err(TransportError::InvalidArgument(format!(
                "vehicle {vehicle} of a swarm of {n}"
            )));
        };
        outbox.send(msg)?;
        wake.notify()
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
            return Err(RecvError::Transport(format!(
                "collect_cmds needs {n} pending flags and outputs, got {} and {}",
                pending.len(),
                out.len()
            )));
        }
        let Self {
            run_tag,
            waiter,
            cmds,
            states,
            follower_wakes,
            clock,
            leader_wake,
            telemetry,
            drops,
            ..
        } = self;
        waiter.wait(deadline, |chores| {
            if chores.refresh {
                for (state, wake) in states.iter_mut().zip(follower_wakes.iter()) {
                    if state.refresh() {
                        let _ = wake.notify();
                    }
                }
                if clock.refresh() {
                    let _ = leader_wake.notify();
                }
                telemetry.refresh();
            }
            for (i, inbox) in cmds.iter().enumerate() {
                if !pending[i] {
                    continue;
                }
                while let Some(msg) = inbox.next()? {
                    if let Err(reason) = msg.check(*run_tag, Some(index_u32(i))) {
                        drops.count(reason);
                    } else if msg.tick == tick {
                        out[i] = msg;
                        // The follower → plant hop ends here (latency.json `cmd_hop`).
                        out[i].stamps[stamp::CMD_RECEIVED] = crate::now_ns();
                        pending[i] = false;
                        break;
                    } else if msg.tick < tick {
                        drops.count(DropReason::StaleTick);
                    } else {
                        drops.count(DropReason::FutureTick);
                    }
                }
            }
            Ok(!pending.iter().any(|p| *p))
        })
    }

    fn publish_telemetry(&mut self, msg: &TelemetryMsg) -> Result<(), TransportError> {
        self.telemetry.send(msg)
    }

    fn dead_peers(&mut self) -> Vec<String> {
        self.peers.poll()
    }

    fn drops(&self) -> DropCounters {
        self.drops
    }

    fn set_shutdown_flag(&mut self, flag: Arc<AtomicBool>) {
        self.waiter.set_shutdown_flag(flag);
    }
}
