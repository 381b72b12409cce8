//! The per-edge backend of a swarm spread over several hosts: iceoryx2 between the processes
//! of one host, Zenoh between hosts.
//!
//! A process learns which roles run on other hosts from [`REMOTE_ENV`] (set by
//! `ptswarm launch --host`); every other role (and every tool) is on its own host. Per
//! channel:
//!
//! | port | local peer | remote peer |
//! |---|---|---|
//! | publisher | iceoryx2 publisher when some reader is local | Zenoh publisher when some reader is remote (both when both) |
//! | subscriber | iceoryx2 when the writer is local | Zenoh when the writer is remote |
//! | notifier | iceoryx2 wake event ([`WakeKind::Event`]: a descriptor to poll) | nothing (the Zenoh sample wakes the reader) |
//! | liveness | iceoryx2 node state | Zenoh liveliness token |
//!
//! The process's listener `poll(2)`s its iceoryx2 wake event and the `eventfd` its Zenoh
//! subscribers signal, so a remote sample wakes it exactly as a local one does and every wait
//! strategy works unchanged. The Zenoh session is opened only by a process that opens a
//! remote port: with no remote role (the default), this is iceoryx2 and nothing else.
//!
//! Behind a host's relay ([`crate::relay`], [`RELAYED_ENV`]), a process has no remote role:
//! every port is iceoryx2, its wake-ups of the host's roles go through the run's futex table,
//! and those of the roles the relay stands for through the relay's one event.
//!
//! A remote plant whose token vanished is either dead or cut off by the network, and Zenoh
//! cannot tell which (both end in an expired lease). The other roles keep it alive for
//! [`REMOTE_PLANT_GRACE`] after its token went, so that a partition shorter than that heals
//! (the plant takes the partitioned followers back as rejoining); after it, they report the
//! plant lost and exit, as they do for a local plant that died. Behind a relay, the plant's
//! node on this host is the relay's mirror of its token (it goes when the token goes, or when
//! the relay dies and is restarted): the roles there give it the same grace.

use std::collections::BTreeSet;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use ptswarm_msgs::{Message, Role, ServiceNames};
use ptswarm_transport::backend::{
    Backend, BackendNode, Channel, Incoming, Listen, Liveness, Notify, Publish, Subscribe, Swarm,
};
use ptswarm_transport::BackendError;
use ptswarm_transport_iceoryx2::{
    Iceoryx2, Iceoryx2Listener, Iceoryx2Node, Iceoryx2Notifier, Iceoryx2Publisher,
    Iceoryx2Subscriber, WakeKind,
};
use ptswarm_transport_zenoh::{
    poll_readable, Wake, Zenoh, ZenohNode, ZenohPublisher, ZenohSubscriber,
};

/// Environment variable: the roles of the run that run on other hosts, comma-separated role
/// paths (`plant`, `leader`, `uav/3`).
pub const REMOTE_ENV: &str = "PTSWARM_REMOTE_ROLES";
/// Environment variable: the roles of the run on other hosts that this host's relay stands
/// for ([`crate::relay`]), in the form of [`REMOTE_ENV`]. A process with such roles speaks
/// iceoryx2 only, wakes the roles of its host through the run's futex table (as on one host)
/// and those roles by iceoryx2 events, on which the relay waits.
pub const RELAYED_ENV: &str = "PTSWARM_RELAYED_ROLES";

/// How long a remote plant counts as alive after its liveliness token vanished (a network
/// partition may heal within it).
pub const REMOTE_PLANT_GRACE: Duration = Duration::from_secs(5);

/// The per-edge backend (iceoryx2 inside a host, Zenoh between hosts).
#[derive(Debug, Clone, Copy, Default)]
pub struct Routed;

/// The roles in [`REMOTE_ENV`].
pub fn remote_roles(names: &ServiceNames) -> Result<BTreeSet<Role>, BackendError> {
    roles_in(names, REMOTE_ENV)
}

/// The roles in [`RELAYED_ENV`].
pub fn relayed_roles(names: &ServiceNames) -> Result<BTreeSet<Role>, BackendError> {
    roles_in(names, RELAYED_ENV)
}

fn roles_in(names: &ServiceNames, var: &'static str) -> Result<BTreeSet<Role>, BackendError> {
    let Ok(list) = std::env::var(var) else {
        return Ok(BTreeSet::new());
    };
    list.split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| {
            names
                .role_of_node(&format!("{}{s}", names.prefix()))
                .ok_or_else(|| -> BackendError { format!("{var}: {s:?} is no role").into() })
        })
        .collect()
}

impl Backend for Routed {
    type Node = RoutedNode;
    const NAME: &'static str = "routed";

    fn open_node(
        names: &ServiceNames,
        role: Role,
        swarm: Swarm,
    ) -> Result<RoutedNode, BackendError> {
        let remote = remote_roles(names)?;
        let relayed = relayed_roles(names)?;
        if !remote.is_empty() && !relayed.is_empty() {
            return Err(format!(
                "{REMOTE_ENV} and {RELAYED_ENV} are both set: a host has a relay or none"
            )
            .into());
        }
        // The listener polls the iceoryx2 wake-up with the Zenoh eventfd: an event service
        // has a descriptor, a futex slot has none. Behind a relay there is no Zenoh here.
        let wake = if relayed.is_empty() {
            WakeKind::Event
        } else {
            WakeKind::Futex
        };
        Ok(RoutedNode {
            names: names.clone(),
            role,
            local: Iceoryx2::open_node_with(names, role, swarm, wake)?,
            remote,
            relayed,
            zenoh: None,
            wake: Arc::new(Wake::new()?),
            relayed_plant: Mutex::new((false, None)),
            plant_heard: Arc::new(AtomicBool::new(false)),
        })
    }

    fn cleanup_stale() -> usize {
        Iceoryx2::cleanup_stale()
    }

    fn run_resources(names: &ServiceNames) -> Result<Vec<String>, BackendError> {
        let mut all = Iceoryx2::run_resources(names)?;
        all.extend(Zenoh::run_resources(names)?);
        Ok(all)
    }
}

/// A process's iceoryx2 node and, once it opened a remote port, its Zenoh node.
pub struct RoutedNode {
    names: ServiceNames,
    role: Role,
    local: Iceoryx2Node,
    remote: BTreeSet<Role>,
    /// The roles on other hosts this host's relay stands for ([`RELAYED_ENV`]).
    relayed: BTreeSet<Role>,
    zenoh: Option<ZenohNode>,
    wake: Arc<Wake>,
    /// Behind a relay, the plant's node (the relay's): whether it was seen alive, and since
    /// when it has not been.
    relayed_plant: Mutex<(bool, Option<Instant>)>,
    /// Behind a relay: set by this node's subscribers once a sample of the plant came. A
    /// role that runs its ticks never asks for the plant's liveness (it asks only when the
    /// plant is silent), so the plant's node may never have been seen alive when the relay
    /// first dies: the samples count as a sighting.
    plant_heard: Arc<AtomicBool>,
}

impl RoutedNode {
    fn is_remote(&self, role: Role) -> bool {
        self.remote.contains(&role)
    }

    fn zenoh(&mut self) -> Result<&mut ZenohNode, BackendError> {
        if self.zenoh.is_none() {
            self.zenoh = Some(ZenohNode::open(&self.names, self.role, self.wake.clone())?);
        }
        Ok(self.zenoh.as_mut().expect("just opened"))
    }

    /// True once this process opened its Zenoh node (it has a remote edge).
    pub fn uses_zenoh(&self) -> bool {
        self.zenoh.is_some()
    }
}

impl BackendNode for RoutedNode {
    type Publisher<M: Message> = RoutedPublisher<M>;
    type Subscriber<M: Message> = RoutedSubscriber<M>;
    type Notifier = RoutedNotifier;
    type Listener = RoutedListener;

    fn publisher<M: Message>(
        &mut self,
        channel: Channel,
        readers: &[Role],
    ) -> Result<RoutedPublisher<M>, BackendError> {
        let (remote, local): (Vec<Role>, Vec<Role>) =
            readers.iter().copied().partition(|r| self.is_remote(*r));
        let local_pub = if local.is_empty() && !remote.is_empty() {
            None
        } else {
            Some(self.local.publisher::<M>(channel, &local)?)
        };
        let remote_pub = if remote.is_empty() {
            None
        } else {
            Some(self.zenoh()?.publisher::<M>(channel, &remote)?)
        };
        Ok(RoutedPublisher {
            local: local_pub,
            remote: remote_pub,
        })
    }

    fn subscriber<M: Message>(
        &mut self,
        channel: Channel,
    ) -> Result<RoutedSubscriber<M>, BackendError> {
        Ok(if self.is_remote(channel.writer()) {
            RoutedSubscriber::Remote(self.zenoh()?.subscriber::<M>(channel)?)
        } else if channel.writer() == Role::Plant && self.relayed.contains(&Role::Plant) {
            RoutedSubscriber::Relayed(
                self.local.subscriber::<M>(channel)?,
                self.plant_heard.clone(),
            )
        } else {
            RoutedSubscriber::Local(self.local.subscriber::<M>(channel)?)
        })
    }

    fn notifier(&mut self, target: Role) -> Result<RoutedNotifier, BackendError> {
        Ok(RoutedNotifier(if self.is_remote(target) {
            Vec::new()
        } else if self.relayed.contains(&target) {
            vec![self.local.relay_notifier()?]
        } else {
            vec![self.local.notifier(target)?]
        }))
    }

    /// Behind a relay: the futex table's group slot for the targets of this host, and the
    /// relay's event once for all those of other hosts.
    fn group_notifier(&mut self, targets: &[Role]) -> Result<Option<RoutedNotifier>, BackendError> {
        if self.relayed.is_empty() {
            return Ok(None);
        }
        let (far, here): (Vec<Role>, Vec<Role>) =
            targets.iter().partition(|t| self.relayed.contains(t));
        let mut all = Vec::new();
        if !here.is_empty() {
            match self.local.group_notifier(&here)? {
                Some(n) => all.push(n),
                None => return Ok(None),
            }
        }
        if !far.is_empty() {
            all.push(self.local.relay_notifier()?);
        }
        Ok(Some(RoutedNotifier(all)))
    }

    fn listener(&mut self) -> Result<RoutedListener, BackendError> {
        let local = self.local.listener()?;
        Ok(if self.relayed.is_empty() {
            RoutedListener::Polled {
                local,
                wake: self.wake.clone(),
            }
        } else {
            RoutedListener::Local(local)
        })
    }

    fn peers(&self) -> Result<Vec<(Role, Liveness)>, BackendError> {
        let mut peers: Vec<(Role, Liveness)> = self
            .local
            .peers()?
            .into_iter()
            .filter(|(r, _)| !self.is_remote(*r))
            .collect();
        if let Some(z) = &self.zenoh {
            peers.extend(z.peers()?.into_iter().filter(|(r, _)| self.is_remote(*r)));
        }
        Ok(peers)
    }

    fn liveness(&self, role: Role) -> Liveness {
        if role == Role::Plant && self.relayed.contains(&role) {
            let seen = self.local.liveness(role);
            let mut plant = self
                .relayed_plant
                .lock()
                .unwrap_or_else(PoisonError::into_inner);
            let (was_alive, gone) = &mut *plant;
            *was_alive |= self.plant_heard.load(Ordering::Relaxed);
            if seen == Liveness::Alive {
                *was_alive = true;
                *gone = None;
                return seen;
            }
            // A plant neither seen nor heard from yet is not gone (it has not started); one
            // that went gets the grace of a remote plant's token.
            if !*was_alive {
                return seen;
            }
            let since = *gone.get_or_insert_with(Instant::now);
            if since.elapsed() < REMOTE_PLANT_GRACE {
                Liveness::Alive
            } else {
                seen
            }
        } else if !self.is_remote(role) {
            self.local.liveness(role)
        } else if let Some(z) = &self.zenoh {
            let seen = z.liveness(role);
            let cut_lately = || {
                z.absent_since(role)
                    .is_some_and(|t| t.elapsed() < REMOTE_PLANT_GRACE)
            };
            if role == Role::Plant && seen != Liveness::Alive && cut_lately() {
                Liveness::Alive
            } else {
                seen
            }
        } else {
            Liveness::Absent
        }
    }

    fn remove_dead(&self, role: Role) {
        if !self.is_remote(role) {
            self.local.remove_dead(role);
        }
    }

    fn send_drops(&self) -> u64 {
        self.local.send_drops()
    }
}

/// A channel's publisher on this host, on the network, or both.
pub struct RoutedPublisher<M: Message> {
    local: Option<Iceoryx2Publisher<M>>,
    remote: Option<ZenohPublisher<M>>,
}

impl<M: Message> Publish<M> for RoutedPublisher<M> {
    fn send(&mut self, msg: &M) -> Result<(), BackendError> {
        if let Some(p) = &mut self.local {
            p.send(msg)?;
        }
        if let Some(p) = &mut self.remote {
            p.send(msg)?;
        }
        Ok(())
    }

    fn send_with(&mut self, fill: &mut dyn FnMut(&mut M)) -> Result<(), BackendError> {
        if let (Some(local), None) = (&mut self.local, &self.remote) {
            return local.send_with(fill);
        }
        let mut msg = M::zeroed();
        fill(&mut msg);
        self.send(&msg)
    }

    fn refresh(&mut self) -> bool {
        let local = self.local.as_mut().is_some_and(|p| p.refresh());
        let remote = self.remote.as_mut().is_some_and(|p| p.refresh());
        local || remote
    }

    fn subscribers(&self) -> usize {
        self.local.as_ref().map_or(0, |p| p.subscribers())
            + self.remote.as_ref().map_or(0, |p| p.subscribers())
    }
}

/// A channel's subscriber: iceoryx2 for a local writer, Zenoh for a remote one.
pub enum RoutedSubscriber<M: Message> {
    /// The writer runs on this host.
    Local(Iceoryx2Subscriber<M>),
    /// The writer runs on another host.
    Remote(ZenohSubscriber<M>),
    /// The plant, behind this host's relay: a sample sets the node's flag that the plant was
    /// heard from.
    Relayed(Iceoryx2Subscriber<M>, Arc<AtomicBool>),
}

impl<M: Message> Subscribe<M> for RoutedSubscriber<M> {
    fn next(&mut self) -> Result<Option<Incoming<M>>, BackendError> {
        match self {
            RoutedSubscriber::Local(s) => s.next(),
            RoutedSubscriber::Remote(s) => s.next(),
            RoutedSubscriber::Relayed(s, heard) => {
                let got = s.next();
                if matches!(got, Ok(Some(_))) {
                    heard.store(true, Ordering::Relaxed);
                }
                got
            }
        }
    }
}

/// Wakes a local role (iceoryx2 event or futex slot), the relay (for a role it stands for),
/// or nothing (a remote role: the Zenoh sample is the wake-up).
pub struct RoutedNotifier(Vec<Iceoryx2Notifier>);

impl Notify for RoutedNotifier {
    fn notify(&mut self) -> Result<(), BackendError> {
        for n in &mut self.0 {
            n.notify()?;
        }
        Ok(())
    }
}

/// Waits on the iceoryx2 wake event and the Zenoh subscribers' `eventfd` at once; behind a
/// relay, on the role's futex slot as on one host.
pub enum RoutedListener {
    /// The iceoryx2 event and the Zenoh `eventfd`, polled together.
    Polled {
        /// The role's iceoryx2 event listener.
        local: Iceoryx2Listener,
        /// What the Zenoh subscribers signal.
        wake: Arc<Wake>,
    },
    /// Behind a relay: the role's own iceoryx2 listener.
    Local(Iceoryx2Listener),
}

impl Listen for RoutedListener {
    fn block(&mut self, timeout: Duration) -> Result<(), BackendError> {
        match self {
            RoutedListener::Polled { local, wake } => {
                let fd = local
                    .fd()
                    .ok_or("the routed backend's iceoryx2 node has no event wake-up")?;
                poll_readable(&[fd, wake.fd()], timeout)?;
                local.drain()?;
                wake.drain();
                Ok(())
            }
            RoutedListener::Local(l) => l.block(timeout),
        }
    }

    fn mark(&mut self) {
        if let RoutedListener::Local(l) = self {
            l.mark();
        }
    }

    fn block_for(&mut self, timeout: Duration, missing: u32) -> Result<(), BackendError> {
        match self {
            RoutedListener::Local(l) => l.block_for(timeout, missing),
            polled => polled.block(timeout),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Asks `node` for the plant's liveness until `want` (or 3 s pass); what it said last.
    fn plant_until(node: &RoutedNode, want: Liveness) -> Liveness {
        let give_up = std::time::Instant::now() + Duration::from_secs(3);
        loop {
            let now = node.liveness(Role::Plant);
            if now == want || std::time::Instant::now() > give_up {
                return now;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// Behind a relay the plant's node is the relay's: a plant not seen yet (nor heard from)
    /// is not alive (a follower started before it waits, it does not lose it), one seen or
    /// heard from and gone stays alive for the grace (the relay died and is started again, or
    /// the plant's token went).
    #[test]
    fn relayed_plant_gets_the_grace_only_once_seen_works() {
        let names =
            ServiceNames::new(&format!("routed-grace-{}", std::process::id())).expect("run id");
        let swarm = Swarm::from(4);
        // Follower `i` behind a relay that carries the plant and the leader; `heard`: the
        // plant's samples came.
        let relayed = |i: usize, heard: bool| RoutedNode {
            names: names.clone(),
            role: Role::Follower(i),
            local: Iceoryx2::open_node_with(&names, Role::Follower(i), swarm, WakeKind::Futex)
                .unwrap(),
            remote: BTreeSet::new(),
            relayed: BTreeSet::from([Role::Plant, Role::Leader]),
            zenoh: None,
            wake: Arc::new(Wake::new().unwrap()),
            relayed_plant: Mutex::new((false, None)),
            plant_heard: Arc::new(AtomicBool::new(heard)),
        };
        let follower = relayed(2, false);
        assert_ne!(
            follower.liveness(Role::Plant),
            Liveness::Alive,
            "no plant yet"
        );
        let ghost = Iceoryx2::open_node_with(&names, Role::Plant, swarm, WakeKind::Event).unwrap();
        assert_eq!(plant_until(&follower, Liveness::Alive), Liveness::Alive);
        drop(ghost);
        // iceoryx2 says the node is gone; the follower still counts the plant alive.
        let give_up = std::time::Instant::now() + Duration::from_secs(3);
        while follower.local.liveness(Role::Plant) == Liveness::Alive {
            assert!(
                std::time::Instant::now() < give_up,
                "the plant's node stays"
            );
            std::thread::sleep(Duration::from_millis(5));
        }
        assert_eq!(
            follower.liveness(Role::Plant),
            Liveness::Alive,
            "within the grace"
        );
        // Other relayed roles get no grace.
        assert_ne!(follower.liveness(Role::Leader), Liveness::Alive);
        // A role that got the plant's samples but never asked for its liveness while the
        // relay's node of it lived (a follower running its ticks) gets the grace too; one that
        // got nothing does not.
        assert_eq!(
            relayed(3, true).liveness(Role::Plant),
            Liveness::Alive,
            "heard from: within the grace"
        );
        assert_ne!(
            relayed(3, false).liveness(Role::Plant),
            Liveness::Alive,
            "never heard from, never seen: not started"
        );
    }
}
