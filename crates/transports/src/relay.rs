//! A host's relay: one process that carries every edge between the roles of its host and the
//! other hosts, so that those roles speak iceoryx2 only.
//!
//! Without a relay, each role of a host that has a partner on another host opens its own Zenoh
//! session ([`crate::routed`]): the plant of a tree of 64 with 32 followers on host b keeps 32
//! TCP links, and every tick costs a Zenoh sample, a TCP send, a receive thread's wake-up and
//! the role's own wake-up per remote follower, on both sides. A relay (`[[host]] relay = true`,
//! started by `ptswarm launch --host NAME`) opens the host's only session: the other hosts
//! reach the whole host over one link, and its samples share TCP segments.
//!
//! To the roles of its host, the relay *is* the roles of the other hosts; to the other hosts,
//! it is the roles of its host:
//!
//! | what | inside the host (iceoryx2) | between hosts (Zenoh, the wire of [`crate::routed`]) |
//! |---|---|---|
//! | a remote role R that writes to this host | a node named as R's, alive while R's liveliness token is (the plant [`REMOTE_PLANT_GRACE`] longer), with R's publishers | the relay's subscribers of R's channels, open while some reader here has subscribed |
//! | a sample of R | published by R's node, then each reader here notified | received by the relay's subscriber |
//! | a role L of this host | its own process and node | L's liveliness token, declared by the relay while L's node is alive |
//! | a sample of L to another host | read by the relay's subscriber (woken by the wake-up L sends R); forwarded only when iceoryx2 proves L wrote it | sent by the relay's publisher of L's channel |
//!
//! So the roles of a relayed host open [`crate::Routed`] nodes with no remote role (iceoryx2
//! with event wake-ups), and every check of the core holds unchanged: a sample from another
//! host reaches a reader from the node that holds the writer's role (as over iceoryx2 on one
//! host), a start-up barrier sees a reader only once it subscribed, a killed role's token
//! vanishes when the relay sees its node dead. A sample that iceoryx2 does not prove (another
//! node wrote L's channel) never leaves the host: it is counted as `untrusted_publisher` in
//! the relay's [`Relay::drops`]. Samples are forwarded in order, none held back: a run through
//! relays has the digest of the same run on one host.
//!
//! If the relay dies, its host is cut off: the other hosts lose its roles (their tokens go),
//! and its roles lose every remote role.

use std::collections::BTreeSet;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use ptswarm_msgs::{ClockMsg, CmdMsg, Message, Role, ServiceNames, ShareMsg, StateMsg};
use ptswarm_transport::backend::{
    BackendNode, Channel, Incoming, Notify, Publish, Sender, Subscribe, Swarm,
};
use ptswarm_transport::{BackendError, DropCounters, DropReason};
use ptswarm_transport_iceoryx2::{
    Iceoryx2, Iceoryx2Listener, Iceoryx2Node, Iceoryx2Notifier, Iceoryx2Publisher,
    Iceoryx2Subscriber, WakeKind,
};
use ptswarm_transport_zenoh::{
    poll_readable, AliveToken, Wake, ZenohNode, ZenohPublisher, ZenohSubscriber,
};

use crate::routed::REMOTE_PLANT_GRACE;

/// How often the relay looks at the liveness of the roles and the subscribers of its ports
/// (and longest it sleeps).
pub const MAINTENANCE: Duration = Duration::from_millis(5);
/// How long the relay keeps looking for samples after the last one before it sleeps.
pub const SPIN: Duration = Duration::from_micros(30);
/// The relay exits once every role of its host it saw alive has been gone this long.
pub const LINGER: Duration = Duration::from_secs(1);

/// What a relay is for: the run, its host's roles, and every channel of the run with its
/// readers (the relay carries those whose writer and some reader are on different sides).
#[derive(Debug, Clone)]
pub struct RelaySpec {
    /// The run.
    pub names: ServiceNames,
    /// The shape of the swarm (every process of the run passes the same).
    pub swarm: Swarm,
    /// The roles that run on the relay's host.
    pub local: BTreeSet<Role>,
    /// Every channel of the run and its readers (the telemetry stays on the plant's host).
    pub channels: Vec<(Channel, Vec<Role>)>,
}

/// What [`Relay::run`] reports.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RelayStats {
    /// Samples carried from other hosts into this one.
    pub inbound: u64,
    /// Samples carried from this host to the others.
    pub outbound: u64,
}

/// A running relay (see the [module](self)).
pub struct Relay {
    names: ServiceNames,
    swarm: Swarm,
    own: Iceoryx2Node,
    hub: ZenohNode,
    wake: Arc<Wake>,
    listener: Iceoryx2Listener,
    ghosts: Vec<Ghost>,
    locals: Vec<LocalRole>,
    outbound: Vec<Box<dyn Outbound>>,
    drops: DropCounters,
    stats: RelayStats,
    seen_local: bool,
    none_local_since: Option<Instant>,
    /// The roles alive on this host, as the lister thread last saw them.
    here: Arc<Mutex<Option<BTreeSet<Role>>>>,
    lister: Option<(Arc<AtomicBool>, std::thread::JoinHandle<()>)>,
}

impl Drop for Relay {
    fn drop(&mut self) {
        if let Some((stop, thread)) = self.lister.take() {
            stop.store(true, Ordering::Relaxed);
            let _ = thread.join();
        }
    }
}

/// Lists the host's nodes into `here` every [`MAINTENANCE`], or 20 times what a listing took
/// if that is longer (one listing opens every node's files), under SCHED_BATCH (kept when the
/// process goes SCHED_FIFO): a listing takes about a millisecond with many nodes, and in the
/// relay's own thread it held back every sample of a paced run for that long, every 20 ms.
fn spawn_lister(
    names: ServiceNames,
    here: Arc<Mutex<Option<BTreeSet<Role>>>>,
) -> Result<(Arc<AtomicBool>, std::thread::JoinHandle<()>), BackendError> {
    let stop = Arc::new(AtomicBool::new(false));
    let stopped = stop.clone();
    let thread = std::thread::Builder::new()
        .name("relay-nodes".into())
        .spawn(move || {
            let param = libc::sched_param { sched_priority: 0 };
            // SAFETY: sched_setscheduler(2) on the calling thread with a valid param.
            unsafe { libc::sched_setscheduler(0, libc::SCHED_BATCH, &param) };
            while !stopped.load(Ordering::Relaxed) {
                let started = Instant::now();
                if let Ok(roles) = ptswarm_transport_iceoryx2::live_roles(&names) {
                    *here.lock().unwrap_or_else(PoisonError::into_inner) = Some(roles);
                }
                // At most 5 % of a CPU, whatever a listing costs.
                std::thread::sleep(MAINTENANCE.max(started.elapsed() * 20));
            }
        })
        .map_err(|e| -> BackendError {
            format!("cannot start the relay's node lister: {e}").into()
        })?;
    Ok((stop, thread))
}

/// A remote role as the roles of this host see it: a node with its name and its publishers.
struct Ghost {
    role: Role,
    node: Option<Iceoryx2Node>,
    routes: Vec<Box<dyn Inbound>>,
}

/// A role of this host with an edge to another host: its token, while its node lives.
struct LocalRole {
    role: Role,
    token: Option<AliveToken>,
}

impl Relay {
    /// Opens the relay's iceoryx2 node, its Zenoh session (from the environment of
    /// [`ptswarm_transport_zenoh::Plan::from_env`]) and every port that lives as long as the
    /// relay.
    pub fn open(spec: &RelaySpec) -> Result<Relay, BackendError> {
        let names = &spec.names;
        let is_local = |r: &Role| spec.local.contains(r);
        let own_name = names.relay_node();
        let mut own = Iceoryx2Node::open_named(names, &own_name, spec.swarm, WakeKind::Futex)?;
        let wake = Arc::new(Wake::lazy()?);
        let speaker = *spec
            .local
            .iter()
            .next()
            .ok_or("a relay needs a role on its host")?;
        let mut hub = ZenohNode::open_unannounced(names, speaker, wake.clone())?;
        let mut ghosts: Vec<Ghost> = Vec::new();
        let mut outbound: Vec<Box<dyn Outbound>> = Vec::new();
        let mut speaks_for: BTreeSet<Role> = BTreeSet::new();
        for (channel, readers) in &spec.channels {
            let writer = channel.writer();
            let here: Vec<Role> = readers.iter().copied().filter(is_local).collect();
            let there: Vec<Role> = readers.iter().copied().filter(|r| !is_local(r)).collect();
            if !is_local(&writer) && !here.is_empty() {
                let notifiers = here
                    .iter()
                    .map(|r| own.notifier(*r))
                    .collect::<Result<Vec<_>, _>>()?;
                speaks_for.extend(here.iter().copied());
                let route = inbound_route(*channel, notifiers)?;
                match ghosts.iter_mut().find(|g| g.role == writer) {
                    Some(g) => g.routes.push(route),
                    None => ghosts.push(Ghost {
                        role: writer,
                        node: None,
                        routes: vec![route],
                    }),
                }
            } else if is_local(&writer) && !there.is_empty() {
                speaks_for.insert(writer);
                outbound.push(outbound_route(*channel, &mut hub, &there)?);
            }
        }
        let here = Arc::new(Mutex::new(None));
        // The roles of this host wake it there when they send to a role of another host.
        let listener = own.relay_listener()?;
        Ok(Relay {
            names: names.clone(),
            swarm: spec.swarm,
            own,
            hub,
            wake,
            listener,
            ghosts,
            locals: speaks_for
                .into_iter()
                .map(|role| LocalRole { role, token: None })
                .collect(),
            outbound,
            drops: DropCounters::default(),
            stats: RelayStats::default(),
            seen_local: false,
            none_local_since: None,
            lister: Some(spawn_lister(names.clone(), here.clone())?),
            here,
        })
    }

    /// Carries samples until `stop` is set, or until every role of the host it saw alive has
    /// been gone for [`LINGER`].
    pub fn run(&mut self, stop: &AtomicBool) -> Result<RelayStats, BackendError> {
        let mut maintained: Option<Instant> = None;
        let mut busy = Instant::now();
        while !stop.load(Ordering::Relaxed) {
            if maintained.is_none_or(|t| t.elapsed() >= MAINTENANCE) {
                maintained = Some(Instant::now());
                self.maintain()?;
                if self
                    .none_local_since
                    .is_some_and(|t| self.seen_local && t.elapsed() >= LINGER)
                {
                    break;
                }
            }
            if self.pump()? > 0 {
                busy = Instant::now();
                continue;
            }
            // A burst (a tick's states, its commands) comes sample by sample: keep looking
            // for a moment rather than sleep and be woken for each.
            if busy.elapsed() < SPIN {
                std::thread::yield_now();
                continue;
            }
            self.listener.drain()?;
            self.wake.arm();
            if self.pump()? > 0 {
                self.wake.disarm();
                busy = Instant::now();
                continue;
            }
            let local = self
                .listener
                .fd()
                .ok_or("the relay's iceoryx2 listener has no descriptor")?;
            poll_readable(&[self.wake.fd(), local], MAINTENANCE)?;
            self.wake.disarm();
            self.wake.drain();
            self.listener.drain()?;
        }
        self.pump()?;
        Ok(self.stats)
    }

    /// Samples the relay dropped, by reason.
    pub fn drops(&self) -> DropCounters {
        self.drops
    }

    /// Forwards every sample waiting on either side; how many.
    fn pump(&mut self) -> Result<u64, BackendError> {
        let mut moved = 0;
        for g in &mut self.ghosts {
            let up = g.node.is_some();
            for r in &mut g.routes {
                let n = r.pump(up, &mut self.drops)?;
                self.stats.inbound += n;
                moved += n;
            }
        }
        for r in &mut self.outbound {
            let n = r.pump(&mut self.drops)?;
            self.stats.outbound += n;
            moved += n;
        }
        Ok(moved)
    }

    /// Follows the liveness of the roles on both sides and the subscribers of the ports.
    fn maintain(&mut self) -> Result<(), BackendError> {
        // One look at each side per round: the host's nodes, the run's tokens.
        let Some(here) = self
            .here
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .clone()
        else {
            // Not listed yet.
            return Ok(());
        };
        let there: BTreeSet<Role> = self
            .hub
            .alive_roles()
            .into_iter()
            .map(|(_, r, _)| r)
            .collect();
        let mut any_local = false;
        for l in &mut self.locals {
            let alive = here.contains(&l.role);
            any_local |= alive;
            match (alive, l.token.is_some()) {
                (true, false) => l.token = Some(self.hub.announce(l.role)?),
                (false, true) => l.token = None,
                _ => {}
            }
        }
        if any_local {
            self.seen_local = true;
            self.none_local_since = None;
        } else if self.none_local_since.is_none() {
            self.none_local_since = Some(Instant::now());
        }
        for g in &mut self.ghosts {
            let alive = there.contains(&g.role);
            if alive && g.node.is_none() {
                let mut node =
                    Iceoryx2::open_node_with(&self.names, g.role, self.swarm, WakeKind::Event)?;
                for r in &mut g.routes {
                    r.up(&mut node)?;
                }
                g.node = Some(node);
            } else if !alive && g.node.is_some() {
                let grace = if g.role == Role::Plant {
                    REMOTE_PLANT_GRACE
                } else {
                    Duration::ZERO
                };
                let lost = self
                    .hub
                    .absent_since(g.role)
                    .is_none_or(|t| t.elapsed() >= grace);
                if lost {
                    // The ports first: they hold the node.
                    for r in &mut g.routes {
                        r.down();
                    }
                    g.node = None;
                }
            }
            for r in &mut g.routes {
                r.maintain(&mut self.hub)?;
            }
        }
        for r in &mut self.outbound {
            r.maintain(&mut self.own)?;
        }
        Ok(())
    }
}

/// A channel from a remote writer to readers of this host.
trait Inbound {
    /// The writer's node is up: open its publisher.
    fn up(&mut self, ghost: &mut Iceoryx2Node) -> Result<(), BackendError>;
    /// The writer is gone: close its publisher and the Zenoh subscriber.
    fn down(&mut self);
    /// Opens the Zenoh subscriber once a reader subscribed here (closes it when none is);
    /// re-delivers the last sample to late readers.
    fn maintain(&mut self, hub: &mut ZenohNode) -> Result<(), BackendError>;
    /// Forwards what arrived (dropped, as `stale_tick`, while the writer's node is down).
    fn pump(&mut self, up: bool, drops: &mut DropCounters) -> Result<u64, BackendError>;
}

struct InboundRoute<M: Message> {
    channel: Channel,
    zsub: Option<ZenohSubscriber<M>>,
    ipub: Option<Iceoryx2Publisher<M>>,
    notifiers: Vec<Iceoryx2Notifier>,
}

impl<M: Message> Inbound for InboundRoute<M> {
    fn up(&mut self, ghost: &mut Iceoryx2Node) -> Result<(), BackendError> {
        self.ipub = Some(ghost.publisher::<M>(self.channel, &[])?);
        Ok(())
    }

    fn down(&mut self) {
        self.ipub = None;
        self.zsub = None;
    }

    fn maintain(&mut self, hub: &mut ZenohNode) -> Result<(), BackendError> {
        let Some(ipub) = self.ipub.as_mut() else {
            return Ok(());
        };
        ipub.refresh();
        let wanted = ipub.subscribers() > 0;
        match (wanted, self.zsub.is_some()) {
            (true, false) => self.zsub = Some(hub.subscriber::<M>(self.channel)?),
            (false, true) => self.zsub = None,
            _ => {}
        }
        Ok(())
    }

    fn pump(&mut self, up: bool, drops: &mut DropCounters) -> Result<u64, BackendError> {
        let Some(zsub) = self.zsub.as_mut() else {
            return Ok(0);
        };
        let mut n = 0;
        while let Some(incoming) = zsub.next()? {
            match (incoming, self.ipub.as_mut()) {
                (Incoming::Sample(msg, _), Some(ipub)) if up => {
                    ipub.send(&msg)?;
                    for notifier in &mut self.notifiers {
                        notifier.notify()?;
                    }
                    n += 1;
                }
                (Incoming::Sample(..), _) => drops.count(DropReason::StaleTick),
                (Incoming::Rejected(reason), _) => drops.count(reason),
            }
        }
        Ok(n)
    }
}

/// A channel from a writer of this host to readers of other hosts.
trait Outbound {
    /// Opens the iceoryx2 subscriber once a remote reader subscribed (closes it when none is);
    /// re-sends the last sample to late remote readers.
    fn maintain(&mut self, own: &mut Iceoryx2Node) -> Result<(), BackendError>;
    /// Forwards what the writer sent.
    fn pump(&mut self, drops: &mut DropCounters) -> Result<u64, BackendError>;
}

struct OutboundRoute<M: Message> {
    channel: Channel,
    zpub: ZenohPublisher<M>,
    isub: Option<Iceoryx2Subscriber<M>>,
}

impl<M: Message> Outbound for OutboundRoute<M> {
    fn maintain(&mut self, own: &mut Iceoryx2Node) -> Result<(), BackendError> {
        self.zpub.refresh();
        let wanted = self.zpub.subscribers() > 0;
        match (wanted, self.isub.is_some()) {
            (true, false) => self.isub = Some(own.subscriber::<M>(self.channel)?),
            (false, true) => self.isub = None,
            _ => {}
        }
        Ok(())
    }

    fn pump(&mut self, drops: &mut DropCounters) -> Result<u64, BackendError> {
        let Some(isub) = self.isub.as_mut() else {
            return Ok(0);
        };
        let writer = self.channel.writer();
        let mut n = 0;
        while let Some(incoming) = isub.next()? {
            match incoming {
                Incoming::Sample(msg, Sender::Role(r)) if r == writer => {
                    self.zpub.send(&msg)?;
                    n += 1;
                }
                Incoming::Sample(..) => drops.count(DropReason::UntrustedPublisher),
                Incoming::Rejected(reason) => drops.count(reason),
            }
        }
        Ok(n)
    }
}

/// The payload type of a channel the relay carries.
fn inbound_route(
    channel: Channel,
    notifiers: Vec<Iceoryx2Notifier>,
) -> Result<Box<dyn Inbound>, BackendError> {
    fn route<M: Message>(channel: Channel, notifiers: Vec<Iceoryx2Notifier>) -> Box<dyn Inbound> {
        Box::new(InboundRoute::<M> {
            channel,
            zsub: None,
            ipub: None,
            notifiers,
        })
    }
    Ok(match channel {
        Channel::State(_) => route::<StateMsg>(channel, notifiers),
        Channel::Cmd(_) => route::<CmdMsg>(channel, notifiers),
        Channel::Share(_) => route::<ShareMsg>(channel, notifiers),
        Channel::Clock => route::<ClockMsg>(channel, notifiers),
        other => return Err(format!("a relay does not carry {other}").into()),
    })
}

fn outbound_route(
    channel: Channel,
    hub: &mut ZenohNode,
    readers: &[Role],
) -> Result<Box<dyn Outbound>, BackendError> {
    fn route<M: Message>(
        channel: Channel,
        hub: &mut ZenohNode,
        readers: &[Role],
    ) -> Result<Box<dyn Outbound>, BackendError> {
        Ok(Box::new(OutboundRoute::<M> {
            channel,
            zpub: hub.publisher::<M>(channel, readers)?,
            isub: None,
        }))
    }
    match channel {
        Channel::State(_) => route::<StateMsg>(channel, hub, readers),
        Channel::Cmd(_) => route::<CmdMsg>(channel, hub, readers),
        Channel::Share(_) => route::<ShareMsg>(channel, hub, readers),
        Channel::Clock => route::<ClockMsg>(channel, hub, readers),
        other => Err(format!("a relay does not carry {other}").into()),
    }
}
