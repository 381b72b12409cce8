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
//! | a remote role R that writes to this host | a node named as R's, alive while R's liveliness token is, with R's publishers | the relay's subscribers of R's channels, open while some reader here has subscribed |
//! | a sample of R | published by R's node, then each reader here notified | received by the relay's subscriber |
//! | a role L of this host | its own process and node | L's liveliness token, declared by the relay while L's node is alive |
//! | a sample of L to another host | read by the relay's subscriber (woken by the wake-up L sends R); forwarded only when iceoryx2 proves L wrote it | sent by the relay's publisher of L's channel |
//!
//! So the roles of a relayed host open [`crate::Routed`] nodes with no remote role (iceoryx2
//! with event wake-ups), and every check of the core holds unchanged: a sample from another
//! host reaches a reader from the node that holds the writer's role (as over iceoryx2 on one
//! host), a start-up barrier sees a reader only once it subscribed. A role's token lives as its
//! own would: it vanishes when the role's process exits (the relay watches it through a
//! `pidfd`) and when the process has been stopped (SIGSTOP, a debugger) for a Zenoh lease, as
//! the lease of a stopped process's own session would expire; it returns when the process runs
//! again. A sample that iceoryx2 does not prove (another
//! node wrote L's channel) never leaves the host: it is counted as `untrusted_publisher` in
//! the relay's [`Relay::drops`]. Samples are forwarded in order, none held back: a run through
//! relays has the digest of the same run on one host.
//!
//! A remote role's node here lives exactly while its token does; the roles of this host give a
//! vanished plant the grace they give a remote plant's token ([`REMOTE_PLANT_GRACE`]). If the
//! relay dies, its host is cut off as by a partition: the other hosts lose its roles (their
//! tokens go), its roles lose the remote roles but wait for the plant, and a relay started again
//! (`ptswarm launch` restarts it) brings them back.

use std::collections::{BTreeMap, BTreeSet};
use std::os::fd::{AsFd, BorrowedFd, OwnedFd};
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
    poll_readable, AliveToken, Plan, Wake, ZenohNode, ZenohPublisher, ZenohSubscriber,
};

#[cfg(doc)]
use crate::routed::REMOTE_PLANT_GRACE;

/// How often the relay looks at the liveness of the roles and the subscribers of its ports
/// (and longest it sleeps).
pub const MAINTENANCE: Duration = Duration::from_millis(5);
/// How long the relay keeps looking for samples after the last one before it sleeps.
pub const SPIN: Duration = Duration::from_micros(30);
/// The relay exits once every role of its host it saw alive has been gone this long.
pub const LINGER: Duration = Duration::from_secs(1);
/// How often the relay lists the host's nodes once every role of its host it carries is
/// alive (until then: every [`MAINTENANCE`], or 20 times what a listing costs if that is longer).
/// It then watches their processes, and the listing only finds roles that come (back).
pub const STEADY_LISTING: Duration = Duration::from_millis(250);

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
    /// How long a role's process may be stopped before its token goes: the Zenoh lease.
    lease: Duration,
    /// What the lister thread saw, and how to ask it for more.
    seen: Arc<Sightings>,
    lister: Option<std::thread::JoinHandle<()>>,
}

impl Drop for Relay {
    fn drop(&mut self) {
        if let Some(thread) = self.lister.take() {
            self.seen.stop.store(true, Ordering::Relaxed);
            let _ = thread.join();
        }
    }
}

/// What the lister thread shares with the relay's thread.
#[derive(Default)]
struct Sightings {
    /// The roles alive on this host, as last seen (`None` before the first listing).
    here: Mutex<Option<Listing>>,
    /// Set by the relay when a role's process exited: list again soon (it may come back).
    relist: AtomicBool,
    /// Set when the relay drops: the lister ends.
    stop: AtomicBool,
}

/// A role's process on this host, as the lister last saw it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Seen {
    /// The process that created the role's node (when iceoryx2 tells it).
    pid: Option<u32>,
    /// That process was stopped (SIGSTOP, a debugger's stop) when listed.
    stopped: bool,
}

/// The roles of the run alive on this host.
type Listing = BTreeMap<Role, Seen>;

/// Whether process `pid` is stopped (`T`) or stopped by a tracer (`t`): the state field of
/// `/proc/<pid>/stat`, after the command name in parentheses.
fn process_stopped(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|stat| {
        stat.rsplit_once(')')
            .and_then(|(_, rest)| rest.trim_start().chars().next())
            .is_some_and(|state| state == 'T' || state == 't')
    })
}

/// The CPU time of the calling thread.
fn thread_cpu_time() -> Duration {
    let t = rustix::time::clock_gettime(rustix::time::ClockId::ThreadCPUTime);
    Duration::new(t.tv_sec as u64, t.tv_nsec as u32)
}

/// A thread that lists the host's nodes into `seen`, under SCHED_BATCH (kept when the process
/// goes SCHED_FIFO). A listing opens every node's files: about a millisecond of CPU with many
/// nodes. In the relay's own thread it held back every sample of a paced run for that long,
/// every 20 ms; in a thread of its own, it still took a CPU from the roles for that long
/// (lock-step, 4 followers behind the relay: round p99 1 573 µs listing every 20 ms, 621-631
/// every 500 ms). So it lists every [`MAINTENANCE`], or 20 times the CPU time of a listing if
/// that is longer (its wall time is no measure: preempted by a paced run's roles, one took
/// 15 ms), until every role of `wanted` is alive, then every [`STEADY_LISTING`], or sooner when
/// the relay asks (`relist`). Between listings it reads whether the listed processes are
/// stopped, every quarter `lease`.
fn spawn_lister(
    names: ServiceNames,
    wanted: BTreeSet<Role>,
    lease: Duration,
    seen: Arc<Sightings>,
) -> Result<std::thread::JoinHandle<()>, BackendError> {
    let stop_check = (lease / 4).clamp(MAINTENANCE, STEADY_LISTING);
    std::thread::Builder::new()
        .name("relay-nodes".into())
        .spawn(move || {
            let param = libc::sched_param { sched_priority: 0 };
            // SAFETY: sched_setscheduler(2) on the calling thread with a valid param.
            unsafe { libc::sched_setscheduler(0, libc::SCHED_BATCH, &param) };
            let mut listing: Option<Listing> = None;
            let mut next_listing = Instant::now();
            while !seen.stop.load(Ordering::Relaxed) {
                if Instant::now() >= next_listing || seen.relist.swap(false, Ordering::Relaxed) {
                    let started = thread_cpu_time();
                    if let Ok(roles) = ptswarm_transport_iceoryx2::live_roles(&names) {
                        listing = Some(
                            roles
                                .into_iter()
                                .map(|(role, pid)| {
                                    (
                                        role,
                                        Seen {
                                            pid,
                                            stopped: false,
                                        },
                                    )
                                })
                                .collect(),
                        );
                    }
                    let steady = listing
                        .as_ref()
                        .is_some_and(|l| wanted.iter().all(|r| l.contains_key(r)));
                    // At most 5 % of a CPU, whatever a listing costs.
                    let cost = thread_cpu_time().saturating_sub(started);
                    next_listing = Instant::now()
                        + if steady {
                            STEADY_LISTING
                        } else {
                            MAINTENANCE.max(cost * 20)
                        };
                }
                if let Some(l) = listing.as_mut() {
                    // Only the roles it carries: the nodes of the remote roles are its own.
                    for (_, s) in l.iter_mut().filter(|(r, _)| wanted.contains(r)) {
                        s.stopped = s.pid.is_some_and(process_stopped);
                    }
                    *seen.here.lock().unwrap_or_else(PoisonError::into_inner) = Some(l.clone());
                }
                let now = Instant::now();
                std::thread::sleep(next_listing.saturating_duration_since(now).min(stop_check));
            }
        })
        .map_err(|e| -> BackendError {
            format!("cannot start the relay's node lister: {e}").into()
        })
}

/// A remote role as the roles of this host see it: a node with its name and its publishers.
struct Ghost {
    role: Role,
    node: Option<Iceoryx2Node>,
    routes: Vec<Box<dyn Inbound>>,
}

/// A role of this host with an edge to another host: its token, while its node lives and its
/// process runs.
struct LocalRole {
    role: Role,
    token: Option<AliveToken>,
    /// The process of the role's node, watched for its exit.
    process: Option<Watched>,
    /// Since when the lister has seen that process stopped.
    stopped_since: Option<Instant>,
}

/// A process watched through a `pidfd`, which becomes readable when the process exits: the
/// relay sees a role die at its next maintenance ([`MAINTENANCE`]), not at the lister's next
/// listing. (Not in the relay's `poll` itself: with the pidfds there, the paced paper scenario's
/// round p50 through a relay was 28-66 µs longer in 3 alternated pairs.)
struct Watched {
    pid: u32,
    /// `None` once the process exited (or could not be watched: it was gone already).
    fd: Option<OwnedFd>,
}

impl Watched {
    fn new(pid: u32) -> Watched {
        let fd = i32::try_from(pid)
            .ok()
            .and_then(rustix::process::Pid::from_raw)
            .and_then(|p| {
                rustix::process::pidfd_open(p, rustix::process::PidfdFlags::empty()).ok()
            });
        Watched { pid, fd }
    }

    fn exited(&self) -> bool {
        self.fd.is_none()
    }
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
        let seen = Arc::new(Sightings::default());
        let lease = Duration::from_millis(Plan::from_env().map_err(Box::new)?.lease_ms);
        // The roles of this host wake it there when they send to a role of another host.
        let listener = own.relay_listener()?;
        let lister = spawn_lister(names.clone(), speaks_for.clone(), lease, seen.clone())?;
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
                .map(|role| LocalRole {
                    role,
                    token: None,
                    process: None,
                    stopped_since: None,
                })
                .collect(),
            outbound,
            drops: DropCounters::default(),
            stats: RelayStats::default(),
            seen_local: false,
            none_local_since: None,
            lease,
            lister: Some(lister),
            seen,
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
            .seen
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
        let exited = exited_processes(&self.locals)?;
        let mut any_local = false;
        for l in &mut self.locals {
            let seen = here.get(&l.role);
            // A new process for the role (the first, or one restarted): watch it.
            match seen.and_then(|s| s.pid) {
                Some(pid) if l.process.as_ref().is_none_or(|w| w.pid != pid) => {
                    l.process = Some(Watched::new(pid));
                }
                Some(_) => {}
                None => l.process = None,
            }
            if let Some(w) = l.process.as_mut().filter(|w| exited.contains(&w.pid)) {
                w.fd = None;
                // It may come back (a restart): the lister looks again now, not in 250 ms.
                self.seen.relist.store(true, Ordering::Relaxed);
            }
            l.stopped_since = match (seen.is_some_and(|s| s.stopped), l.stopped_since) {
                (true, since) => Some(since.unwrap_or_else(Instant::now)),
                (false, _) => None,
            };
            let alive = seen.is_some()
                && !l.process.as_ref().is_some_and(Watched::exited)
                && l.stopped_since.is_none_or(|t| t.elapsed() < self.lease);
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
                // The ports first: they hold the node.
                for r in &mut g.routes {
                    r.down();
                }
                g.node = None;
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

/// The PIDs of the watched processes of `locals` that have exited (one `poll(2)` of their
/// descriptors).
fn exited_processes(locals: &[LocalRole]) -> Result<BTreeSet<u32>, BackendError> {
    use rustix::event::{poll, PollFd, PollFlags};
    let watched: Vec<(u32, BorrowedFd<'_>)> = locals
        .iter()
        .filter_map(|l| {
            let w = l.process.as_ref()?;
            Some((w.pid, w.fd.as_ref()?.as_fd()))
        })
        .collect();
    if watched.is_empty() {
        return Ok(BTreeSet::new());
    }
    let mut pfds: Vec<PollFd<'_>> = watched
        .iter()
        .map(|(_, fd)| PollFd::new(fd, PollFlags::IN))
        .collect();
    let zero = rustix::time::Timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    match poll(&mut pfds, Some(&zero)) {
        Ok(_) | Err(rustix::io::Errno::INTR) => {}
        Err(e) => return Err(Box::new(std::io::Error::from(e))),
    }
    Ok(watched
        .iter()
        .zip(&pfds)
        .filter(|(_, p)| !p.revents().is_empty())
        .map(|((pid, _), _)| *pid)
        .collect())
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A child process that sleeps until killed.
    fn sleeper() -> std::process::Child {
        std::process::Command::new("sleep")
            .arg("30")
            .spawn()
            .expect("sleep(1)")
    }

    fn signal(child: &std::process::Child, sig: i32) {
        // SAFETY: kill(2) on a child this test spawned and has not reaped.
        unsafe { libc::kill(child.id() as i32, sig) };
    }

    /// Waits up to 2 s for `cond`.
    fn eventually(cond: impl Fn() -> bool) -> bool {
        let give_up = Instant::now() + Duration::from_secs(2);
        while !cond() {
            if Instant::now() > give_up {
                return false;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        true
    }

    fn local(pid: u32) -> LocalRole {
        LocalRole {
            role: Role::Follower(0),
            token: None,
            process: Some(Watched::new(pid)),
            stopped_since: None,
        }
    }

    #[test]
    fn a_stopped_process_is_told_stopped_and_running_again_works() {
        let mut child = sleeper();
        let pid = child.id();
        assert!(!process_stopped(pid));
        signal(&child, libc::SIGSTOP);
        assert!(eventually(|| process_stopped(pid)), "not seen stopped");
        signal(&child, libc::SIGCONT);
        assert!(eventually(|| !process_stopped(pid)), "not seen running");
        child.kill().unwrap();
        child.wait().unwrap();
        // Gone: not stopped (the relay sees the exit through the pidfd).
        assert!(!process_stopped(pid));
    }

    #[test]
    fn a_watched_process_is_seen_exited_once_it_dies_works() {
        let mut child = sleeper();
        let pid = child.id();
        let locals = [local(pid)];
        assert!(!locals[0].process.as_ref().unwrap().exited());
        assert!(exited_processes(&locals).unwrap().is_empty());
        // Stopped is not exited.
        signal(&child, libc::SIGSTOP);
        assert!(eventually(|| process_stopped(pid)));
        assert!(exited_processes(&locals).unwrap().is_empty());
        child.kill().unwrap();
        // Readable at the exit, before the parent reaps it.
        assert!(eventually(
            || exited_processes(&locals).unwrap() == BTreeSet::from([pid])
        ));
        child.wait().unwrap();
        // A process that is gone already cannot be watched: it counts as exited.
        assert!(Watched::new(pid).exited());
    }
}
