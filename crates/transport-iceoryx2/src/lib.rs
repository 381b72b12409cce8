//! The iceoryx2 backend of the ptswarm transport: shared memory, zero-copy.
//!
//! It implements only [`ptswarm_transport::backend`]'s interface; the protocol (checks, hold
//! queues, waits, liveness bookkeeping) is the core's. Use it as
//! `ptswarm_transport::Plant::<Iceoryx2>::new(...)`, or through `ptswarm-transports`.
//!
//! | interface | iceoryx2 |
//! |---|---|
//! | node of a role | `Node<ipc::Service>` named `ptswarm/<run-id>/<role>`, signal handling left to the application |
//! | publisher / subscriber of a [`Channel`] | publish-subscribe service [`Channel::service_name`] with payload [`Wire<M>`] and the capacities of [`SwarmServiceSettings::for_swarm`] |
//! | send | loan a sample, write the payload in place, send (one copy into shared memory; [`Publish::send_with`] writes it in place) |
//! | refresh | re-connect the publisher when the subscriber set changed, so history reaches late subscribers |
//! | sender proof | the role of the node that owns the sample's publisher ([`Sender::Role`], [`Sender::Outsider`]): see [publisher identity](#publisher-identity) |
//! | notifier / listener | a futex slot of the run's [wake-up table](wake) (`/dev/shm/ptswarm_wake.<run-id>`): no syscall when the target polls; or, for a backend that must `poll(2)` the wake-up with other descriptors ([`Iceoryx2::open_node_with`], [`WakeKind::Event`]), the event service `ptswarm/<run-id>/<role>/wake` |
//! | liveness | `Node::list`: alive, dead (the kernel released the node's file lock, survives SIGKILL), absent; one listing per process shared by every question, repeated no sooner than 20 times its own duration (see [node table](#node-table)) |
//! | remove dead | `DeadNodeView::blocking_remove_stale_resources` |
//!
//! Every process that creates a node or opens a service also cleans up dead nodes of the host
//! (iceoryx2's default), so a dead peer may vanish before its watcher looks: the core reports
//! peers it saw alive earlier that are now absent as lost too.
//!
//! # Publisher identity
//!
//! Every iceoryx2 sample carries its publisher's unique id. A subscriber resolves an id it has
//! not seen to a role once, and caches the answer: the service's dynamic config names the node
//! that created the publisher (`PublisherDetails::node_id`), the [node table](#node-table)
//! that node's name, and [`ServiceNames::role_of_node`] the role of the name
//! (`ptswarm/<run-id>/<role>`). A publisher no longer in the dynamic config (a re-connect
//! replaced it after it sent the sample) is owned by the one live node of its process: the
//! id of an `ipc::Service` port carries the process id, as a node id does. The last
//! publisher seen is compared first, so a sample of the usual writer costs one `u128`
//! compare; the core then trusts the sample only if that role writes the channel.
//!
//! A name is no proof by itself: any process may create a node called `ptswarm/<run>/plant`.
//! The rule, per subscriber: a role is **held** by the first live node of that name whose
//! publisher it trusted. A publisher resolves to the role only if its node is alive, has the
//! role's name, and either holds the role already or no other live node has the name (and
//! then it holds it from now on). So an impostor started after the real process is never
//! trusted while the real one lives; if two live nodes share a role's name before either was
//! trusted, neither is (the run stalls rather than follow a forgery) until one is gone. A
//! restarted process is trusted once its predecessor's node is dead. An id that did not
//! resolve (a vanished publisher, an ambiguous name) is asked again after
//! [`RESOLVE_RETRY`]; one that resolved is kept for the subscriber's life.
//!
//! This defends against stray and impostor publishers of cooperating users' processes, not
//! against a process that writes iceoryx2's shared memory (its management segments) directly.
//!
//! # Node table
//!
//! [`Node::list`] opens and locks every node's files; with 66 processes listing at once on 2
//! cores a listing took 1-2 s, and a 64-follower swarm whose every process listed on every
//! liveness question (and every subscriber on every new publisher) spent its start-up
//! listing. So each process keeps one table of the host's nodes: a publisher whose node is
//! not in it lists again (an id that stays unresolved is asked again only after
//! [`RESOLVE_RETRY`]), and liveness questions
//! ([`BackendNode::peers`], [`BackendNode::liveness`]) list again only when the table is
//! older than 20 times the duration of the listing that made it (a few ms on a quiet host,
//! longer when listing is slow, instead of a collapse). Clean-ups list afresh.
#![warn(missing_docs)]

use core::fmt::Debug;
use std::collections::{BTreeMap, BTreeSet};
use std::sync::{Mutex, MutexGuard, PoisonError};
use std::time::{Duration, Instant};

use iceoryx2::config::Config;
use iceoryx2::node::{DeadNodeView, Node, NodeBuilder, NodeState, NodeView};
use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::{CallbackProgression, NodeName, SignalHandlingMode, ZeroCopySend};
use iceoryx2::service::ipc;
use iceoryx2::service::port_factory::event::PortFactory as EventFactory;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use iceoryx2::service::port_factory::PortFactory;
use iceoryx2::service::Service;
use ptswarm_msgs::{Message, Role, ServiceNames};
use ptswarm_transport::backend::{
    Backend, BackendNode, Channel, Incoming, Listen, Liveness, Notify, Publish, Sender, Subscribe,
    Swarm,
};
use ptswarm_transport::BackendError;

pub mod settings;
pub mod wake;

pub use settings::{
    open_event, open_publish_subscribe, EventSettings, PubSubSettings, SwarmServiceSettings,
};

/// How long a cleanup waits for another process that is cleaning up the same dead node.
const CLEANUP_TIMEOUT: Duration = Duration::from_millis(200);

/// How long a subscriber keeps a publisher id it could not resolve to a role (its node was
/// not found alive, or another live node has the same role name) before it asks again.
pub const RESOLVE_RETRY: Duration = Duration::from_millis(100);

/// Publisher ids a subscriber remembers; the oldest is forgotten beyond (and resolved again
/// if it reappears).
const KNOWN_PUBLISHERS: usize = 16;

/// A payload of [`ptswarm_msgs`] as iceoryx2 sees it: `#[repr(transparent)]` over `M` (same
/// size, alignment and bytes), announcing [`Message::TYPE_NAME`] (`ptswarm::v1::<Type>`) as
/// its type name, so C, C++ and Python clients that declare the documented struct match.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(transparent)]
pub struct Wire<M>(pub M);

// SAFETY: `Wire<M>` is `#[repr(transparent)]` over `M: Pod` (`#[repr(C)]`, no padding, no
// pointers, every bit pattern valid), so it is self-contained and position-independent in
// shared memory; its type name is the documented, stable name of `M`'s layout.
unsafe impl<M: Message> ZeroCopySend for Wire<M> {
    unsafe fn type_name() -> &'static str {
        M::TYPE_NAME
    }
}

/// What the iceoryx2 backend reports.
#[derive(Debug, thiserror::Error)]
pub enum Iceoryx2Error {
    /// A node or service name iceoryx2 refuses.
    #[error("invalid iceoryx2 name {name}")]
    Name {
        /// The name.
        name: String,
        /// iceoryx2's error.
        #[source]
        source: BackendError,
    },
    /// The node could not be created.
    #[error("cannot create node {name}")]
    Node {
        /// Node name.
        name: String,
        /// iceoryx2's error.
        #[source]
        source: BackendError,
    },
    /// A service could not be opened or created (it exists with other settings or another
    /// payload type, or stayed in flux).
    #[error("cannot open or create service {name}")]
    Service {
        /// Service name.
        name: String,
        /// iceoryx2's error.
        #[source]
        source: BackendError,
    },
    /// A port (publisher, subscriber, notifier, listener) of a service could not be created.
    #[error("cannot create a port on {name}")]
    Port {
        /// Service name.
        name: String,
        /// iceoryx2's error.
        #[source]
        source: BackendError,
    },
    /// Loaning, sending, receiving, notifying or waiting failed.
    #[error("{what} on {name} failed")]
    Io {
        /// What failed.
        what: &'static str,
        /// Service name.
        name: String,
        /// iceoryx2's error.
        #[source]
        source: BackendError,
    },
    /// Nodes or services could not be listed.
    #[error("cannot list iceoryx2 nodes or services")]
    List(#[source] BackendError),
}

impl Iceoryx2Error {
    fn name<E: core::error::Error + Send + Sync + 'static>(
        name: &str,
    ) -> impl FnOnce(E) -> Self + '_ {
        move |e| Iceoryx2Error::Name {
            name: name.to_owned(),
            source: Box::new(e),
        }
    }

    fn port<E: core::error::Error + Send + Sync + 'static>(
        name: &str,
    ) -> impl FnOnce(E) -> Self + '_ {
        move |e| Iceoryx2Error::Port {
            name: name.to_owned(),
            source: Box::new(e),
        }
    }

    fn io<'a, E: core::error::Error + Send + Sync + 'static>(
        what: &'static str,
        name: &'a str,
    ) -> impl FnOnce(E) -> BackendError + 'a {
        move |e| {
            Box::new(Iceoryx2Error::Io {
                what,
                name: name.to_owned(),
                source: Box::new(e),
            })
        }
    }
}

/// Sets iceoryx2's log level from `IOX2_LOG_LEVEL`, errors only by default.
pub fn init_logs() {
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
}

/// The iceoryx2 backend (`ipc::Service`).
#[derive(Debug, Clone, Copy, Default)]
pub struct Iceoryx2;

/// A node of the host as [`Node::list`] reported it.
struct Listed {
    id: u128,
    /// The process that created the node (from its unique id).
    pid: Option<u32>,
    name: Option<String>,
    alive: bool,
    dead: Option<DeadNodeView<ipc::Service>>,
}

/// The host's nodes as this process last listed them, shared by every subscriber of the
/// process: resolving a publisher reads this table and lists the nodes again only when the
/// publisher's node is not in it (a node created since), or when the table refused it (the
/// role's holder may have died since) and is older than [`RELIST_AFTER`]. Listing is slow with many nodes (every node's files are opened and
/// locked: 2 s per list measured with 66 processes listing at once on 2 cores), so each
/// subscriber listing on its own stalled a 64-follower start.
static NODE_TABLE: Mutex<NodeTable> = Mutex::new(NodeTable {
    nodes: Vec::new(),
    listed_at: None,
    took: Duration::ZERO,
    stale_since: None,
});

/// A liveness question is answered from [`NODE_TABLE`] while the table is younger than this
/// many times the duration of the listing that made it: a listing costs every node's files,
/// and with many processes listing on few cores it slows down until the processes do little
/// else (measured: 66 processes on 2 cores, 1-2 s per listing). Spacing listings by their own
/// cost keeps liveness at most a few percent of a process's time; when listing is cheap
/// (about 1 ms for 66 nodes on a quiet machine) an answer is at most a few ms old.
const LIVENESS_COST_FACTOR: u32 = 20;

/// How old [`NODE_TABLE`] must be before a refused publisher lists the nodes again.
const RELIST_AFTER: Duration = Duration::from_millis(100);

/// The host's nodes at one listing ([`NODE_TABLE`]).
struct NodeTable {
    nodes: Vec<Listed>,
    listed_at: Option<Instant>,
    /// How long that listing took.
    took: Duration,
    /// When this process last created a node: a listing that started before it misses the
    /// node, so the next liveness question lists again (a process's own nodes are known).
    stale_since: Option<Instant>,
}

impl NodeTable {
    /// Replaces the table with a listing that started at `started`.
    fn store(&mut self, nodes: &[Listed], started: Instant) {
        self.nodes = nodes.iter().map(Listed::without_view).collect();
        let now = Instant::now();
        self.listed_at = Some(now);
        self.took = now - started;
        if self.stale_since.is_some_and(|t| t <= started) {
            self.stale_since = None;
        }
    }

    /// True when a liveness question should list again ([`LIVENESS_COST_FACTOR`]).
    fn due_for_liveness(&self) -> bool {
        self.stale_since.is_some()
            || self
                .listed_at
                .is_none_or(|t| t.elapsed() >= self.took * LIVENESS_COST_FACTOR)
    }

    /// True when a miss may list again.
    fn stale(&self) -> bool {
        self.listed_at.is_none_or(|t| t.elapsed() >= RELIST_AFTER)
    }
}

/// The node table of this process, listing the nodes first if `refresh` says so; true when
/// it listed.
fn node_table(refresh: impl FnOnce(&NodeTable) -> bool) -> (MutexGuard<'static, NodeTable>, bool) {
    let mut table = NODE_TABLE.lock().unwrap_or_else(PoisonError::into_inner);
    let listed = refresh(&table);
    if listed {
        let started = Instant::now();
        if let Ok(nodes) = list_nodes_uncached() {
            table.store(&nodes, started);
        }
    }
    (table, listed)
}

/// Lists the host's nodes, and keeps the listing in [`NODE_TABLE`] (for clean-ups: the
/// views of dead nodes come from this listing).
fn list_nodes() -> Result<Vec<Listed>, Iceoryx2Error> {
    let started = Instant::now();
    let nodes = list_nodes_uncached()?;
    NODE_TABLE
        .lock()
        .unwrap_or_else(PoisonError::into_inner)
        .store(&nodes, started);
    Ok(nodes)
}

/// The host's nodes for a liveness question (no clean-up views): [`NODE_TABLE`], listed
/// again first if it is due ([`LIVENESS_COST_FACTOR`]).
fn nodes_for_liveness() -> MutexGuard<'static, NodeTable> {
    node_table(NodeTable::due_for_liveness).0
}

fn list_nodes_uncached() -> Result<Vec<Listed>, Iceoryx2Error> {
    let mut nodes = Vec::new();
    Node::<ipc::Service>::list(Config::global_config(), |state| {
        let name_of = |details: &Option<iceoryx2::node::NodeDetails>| {
            details.as_ref().map(|d| d.name().as_str().to_owned())
        };
        match state {
            NodeState::Alive(view) => nodes.push(Listed {
                id: view.id().value(),
                pid: node_pid(view.id()),
                name: name_of(view.details()),
                alive: true,
                dead: None,
            }),
            NodeState::Dead(view) => nodes.push(Listed {
                id: view.id().value(),
                pid: node_pid(view.id()),
                name: name_of(view.details()),
                alive: false,
                dead: Some(view),
            }),
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => {}
        }
        CallbackProgression::Continue
    })
    .map_err(|e| Iceoryx2Error::List(Box::new(e)))?;
    Ok(nodes)
}

/// The process that created node `id`.
fn node_pid(id: &iceoryx2::identifiers::UniqueNodeId) -> Option<u32> {
    id.pid::<ipc::Service>()
        .ok()
        .and_then(|p| u32::try_from(p.value()).ok())
}

/// The process that created publisher `id`: an `ipc::Service` port id is a
/// [`UniqueSystemId`](iceoryx2::unique_id_generator::unique_system_id::UniqueSystemId),
/// which carries it.
fn publisher_pid(id: u128) -> Option<u32> {
    let id = iceoryx2::unique_id_generator::unique_system_id::UniqueSystemId::from(id);
    u32::try_from(id.pid().value()).ok()
}

impl Listed {
    /// This entry without the view to clean it up (for [`NODE_TABLE`]).
    fn without_view(&self) -> Listed {
        Listed {
            id: self.id,
            pid: self.pid,
            name: self.name.clone(),
            alive: self.alive,
            dead: None,
        }
    }
}

fn remove_stale(view: DeadNodeView<ipc::Service>) -> bool {
    view.blocking_remove_stale_resources(CLEANUP_TIMEOUT)
        .is_ok()
}

impl Backend for Iceoryx2 {
    type Node = Iceoryx2Node;
    const NAME: &'static str = "iceoryx2";
    const PROVES_SENDER: bool = true;

    fn open_node(
        names: &ServiceNames,
        role: Role,
        swarm: Swarm,
    ) -> Result<Iceoryx2Node, BackendError> {
        Self::open_node_with(names, role, swarm, WakeKind::Futex)
    }

    /// Removes the stale resources of every dead iceoryx2 node on the host (of any run, or of
    /// no ptswarm run at all), and the [wake-up tables](wake) of runs with no live node.
    fn cleanup_stale() -> usize {
        // The tables first, then the nodes (see `wake::tables`).
        let tables = wake::tables();
        let nodes = match list_nodes() {
            Ok(nodes) => nodes,
            Err(_) => return 0,
        };
        let me = std::process::id();
        let live: BTreeSet<String> = nodes
            .iter()
            .filter(|n| n.alive && n.pid != Some(me))
            .filter_map(|n| n.name.as_deref())
            .filter_map(|name| name.strip_prefix("ptswarm/"))
            .filter_map(|rest| rest.split('/').next())
            .map(str::to_owned)
            .collect();
        let tables = wake::cleanup_stale(&tables, |run| live.contains(run));
        nodes
            .into_iter()
            .filter_map(|n| n.dead)
            .map(remove_stale)
            .filter(|cleaned| *cleaned)
            .count()
            + tables
    }

    /// The nodes (any state) and services whose names start with `ptswarm/<run-id>/`, and the
    /// run's [wake-up table](wake).
    fn run_resources(names: &ServiceNames) -> Result<Vec<String>, BackendError> {
        let prefix = names.prefix();
        let mut out: Vec<String> = list_nodes()?
            .into_iter()
            .filter_map(|n| n.name)
            .filter(|name| name.starts_with(&prefix))
            .collect();
        let mut services = BTreeSet::new();
        ipc::Service::list(Config::global_config(), |details| {
            let name = details.static_details.name().as_str();
            if name.starts_with(&prefix) {
                services.insert(name.to_owned());
            }
            CallbackProgression::Continue
        })
        .map_err(|e| Iceoryx2Error::List(Box::new(e)))?;
        out.extend(services);
        if wake::exists(names.run_id()) {
            out.push(format!("/dev/shm/{}", wake::table_name(names.run_id())));
        }
        Ok(out)
    }
}

/// The roles of run `names` whose node on this host is alive (every node of this process
/// included), each with the process that created its node (when iceoryx2 tells it), from a
/// fresh listing of the host's nodes. A listing opens every node's files (about 1 ms for 66
/// nodes on a quiet machine): a relay asks it from a thread of its own, so that the samples
/// it forwards never wait for it.
pub fn live_roles(names: &ServiceNames) -> Result<BTreeMap<Role, Option<u32>>, BackendError> {
    Ok(list_nodes()?
        .into_iter()
        .filter(|n| n.alive)
        .filter_map(|n| Some((names.role_of_node(n.name.as_deref()?)?, n.pid)))
        .collect())
}

/// How a node's processes wake each other.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WakeKind {
    /// Futex slots of the run's [wake-up table](wake) (the default).
    Futex,
    /// iceoryx2 event services, whose listener has a descriptor to `poll(2)`
    /// ([`Iceoryx2Listener::fd`]): for a backend that waits on other descriptors too.
    Event,
}

impl Iceoryx2 {
    /// [`Backend::open_node`] with the wake-up mechanism `wake`; every process of a run on
    /// one host must use the same.
    pub fn open_node_with(
        names: &ServiceNames,
        role: Role,
        swarm: Swarm,
        wake: WakeKind,
    ) -> Result<Iceoryx2Node, BackendError> {
        Self::open_as(names, &names.node_name(role), Some(role), swarm, wake)
    }

    /// The node `name`, holding `role` (if any).
    fn open_as(
        names: &ServiceNames,
        name: &str,
        role: Option<Role>,
        swarm: Swarm,
        wake: WakeKind,
    ) -> Result<Iceoryx2Node, BackendError> {
        let node_name = NodeName::new(name).map_err(Iceoryx2Error::name(name))?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| Iceoryx2Error::Node {
                name: name.to_owned(),
                source: Box::new(e),
            })?;
        NODE_TABLE
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .stale_since = Some(Instant::now());
        let table = match wake {
            WakeKind::Futex => Some(
                wake::WakeTable::open(names.run_id()).map_err(|e| Box::new(e) as BackendError)?,
            ),
            WakeKind::Event => None,
        };
        Ok(Iceoryx2Node {
            names: names.clone(),
            role,
            settings: SwarmServiceSettings::for_swarm(swarm),
            table,
            node,
        })
    }
}

/// A process's iceoryx2 node in a run.
pub struct Iceoryx2Node {
    names: ServiceNames,
    /// The role it holds (`None`: a relay's own node, [`Iceoryx2Node::open_named`]).
    role: Option<Role>,
    settings: SwarmServiceSettings,
    /// The run's wake-up table ([`WakeKind::Futex`]), `None` for [`WakeKind::Event`].
    table: Option<std::sync::Arc<wake::WakeTable>>,
    node: Node<ipc::Service>,
}

impl Iceoryx2Node {
    fn pubsub_settings(&self, channel: Channel) -> PubSubSettings {
        let s = &self.settings;
        match channel {
            Channel::State(_) => s.state,
            Channel::Cmd(_) => s.cmd,
            Channel::Share(_) => s.share,
            Channel::Clock => s.clock,
            Channel::Telemetry => s.telemetry,
            Channel::BenchPing | Channel::BenchPong => s.bench,
        }
    }

    /// The underlying iceoryx2 node.
    pub fn node(&self) -> &Node<ipc::Service> {
        &self.node
    }

    /// A listener on the event service `name` with `settings` (a descriptor to poll).
    fn event_listener(
        &mut self,
        name: String,
        settings: &EventSettings,
    ) -> Result<Iceoryx2Listener, BackendError> {
        let factory = open_event(&self.node, &name, settings)?;
        let listener = factory
            .listener_builder()
            .create()
            .map_err(Iceoryx2Error::port(&name))?;
        Ok(Iceoryx2Listener::Event {
            name,
            _factory: factory,
            listener,
        })
    }

    /// A notifier on the event service `name` with `settings`.
    fn event_notifier(
        &mut self,
        name: String,
        settings: &EventSettings,
    ) -> Result<Iceoryx2Notifier, BackendError> {
        let factory = open_event(&self.node, &name, settings)?;
        let notifier = factory
            .notifier_builder()
            .create()
            .map_err(Iceoryx2Error::port(&name))?;
        Ok(Iceoryx2Notifier::Event {
            name,
            _factory: factory,
            notifier,
        })
    }

    /// A listener on the event a host's relay waits on ([`ServiceNames::relay_wake`], a
    /// descriptor to poll), whatever this node's [`WakeKind`].
    pub fn relay_listener(&mut self) -> Result<Iceoryx2Listener, BackendError> {
        let settings = self.settings.relay_wake;
        self.event_listener(self.names.relay_wake(), &settings)
    }

    /// A notifier on the event of [`Iceoryx2Node::relay_listener`], whatever this node's
    /// [`WakeKind`]: what a role of a host with a relay wakes a role of another host with.
    pub fn relay_notifier(&mut self) -> Result<Iceoryx2Notifier, BackendError> {
        let settings = self.settings.relay_wake;
        self.event_notifier(self.names.relay_wake(), &settings)
    }

    /// Opens the node `name`, which holds no role of the run (a host's relay), with the
    /// wake-ups `wake`; it has no listener of its own ([`Iceoryx2Node::relay_listener`]).
    pub fn open_named(
        names: &ServiceNames,
        name: &str,
        swarm: Swarm,
        wake: WakeKind,
    ) -> Result<Iceoryx2Node, BackendError> {
        Iceoryx2::open_as(names, name, None, swarm, wake)
    }
}

impl BackendNode for Iceoryx2Node {
    type Publisher<M: Message> = Iceoryx2Publisher<M>;
    type Subscriber<M: Message> = Iceoryx2Subscriber<M>;
    type Notifier = Iceoryx2Notifier;
    type Listener = Iceoryx2Listener;

    fn publisher<M: Message>(
        &mut self,
        channel: Channel,
        _readers: &[Role],
    ) -> Result<Iceoryx2Publisher<M>, BackendError> {
        let name = channel.service_name(&self.names);
        let factory =
            open_publish_subscribe::<Wire<M>>(&self.node, &name, &self.pubsub_settings(channel))?;
        let publisher = factory
            .publisher_builder()
            .create()
            .map_err(Iceoryx2Error::port(&name))?;
        let mut p = Iceoryx2Publisher {
            name,
            factory,
            publisher,
            subscribers_seen: (0, 0),
        };
        p.subscribers_seen = p.fingerprint();
        Ok(p)
    }

    fn subscriber<M: Message>(
        &mut self,
        channel: Channel,
    ) -> Result<Iceoryx2Subscriber<M>, BackendError> {
        let name = channel.service_name(&self.names);
        let settings = self.pubsub_settings(channel);
        let factory = open_publish_subscribe::<Wire<M>>(&self.node, &name, &settings)?;
        let subscriber = factory
            .subscriber_builder()
            .buffer_size(settings.subscriber_buffer_size)
            .history_request(settings.history_size)
            .create()
            .map_err(Iceoryx2Error::port(&name))?;
        Ok(Iceoryx2Subscriber {
            name,
            factory,
            subscriber,
            ids: PublisherIds::new(self.names.clone()),
        })
    }

    fn notifier(&mut self, target: Role) -> Result<Iceoryx2Notifier, BackendError> {
        if let Some(table) = &self.table {
            return Ok(Iceoryx2Notifier::Futex(
                table
                    .notifier(target)
                    .map_err(|e| Box::new(e) as BackendError)?,
            ));
        }
        let settings = self.settings.wake;
        self.event_notifier(self.names.wake(target), &settings)
    }

    /// The [wake-up table](wake)'s group slot when every target is a follower or the
    /// leader (they all wait on it), else `None`.
    fn group_notifier(
        &mut self,
        targets: &[Role],
    ) -> Result<Option<Iceoryx2Notifier>, BackendError> {
        let members = targets.iter().all(|r| wake::in_group(*r));
        Ok(match &self.table {
            Some(table) if members => Some(Iceoryx2Notifier::Futex(table.group_notifier())),
            _ => None,
        })
    }

    fn listener(&mut self) -> Result<Iceoryx2Listener, BackendError> {
        let Some(role) = self.role else {
            return Err("a node that holds no role has no listener of its own".into());
        };
        if let Some(table) = &self.table {
            return Ok(Iceoryx2Listener::Futex(
                table
                    .listener(role)
                    .map_err(|e| Box::new(e) as BackendError)?,
            ));
        }
        let settings = self.settings.wake;
        self.event_listener(self.names.wake(role), &settings)
    }

    fn peers(&self) -> Result<Vec<(Role, Liveness)>, BackendError> {
        let own = self.node.id().value();
        let table = nodes_for_liveness();
        if table.listed_at.is_none() {
            // Never listed: say why (or, listed now, answer from it).
            drop(table);
            list_nodes()?;
            return self.peers();
        }
        Ok(table
            .nodes
            .iter()
            .filter(|n| n.id != own)
            .filter_map(|n| {
                let role = self.names.role_of_node(n.name.as_deref()?)?;
                let l = if n.alive {
                    Liveness::Alive
                } else {
                    Liveness::Dead
                };
                Some((role, l))
            })
            .collect())
    }

    fn liveness(&self, role: Role) -> Liveness {
        let name = self.names.node_name(role);
        let table = nodes_for_liveness();
        let mine = table
            .nodes
            .iter()
            .filter(|n| n.name.as_deref() == Some(name.as_str()));
        let mut dead = false;
        for n in mine {
            if n.alive {
                return Liveness::Alive;
            }
            dead = true;
        }
        if dead {
            Liveness::Dead
        } else {
            Liveness::Absent
        }
    }

    fn remove_dead(&self, role: Role) {
        let name = self.names.node_name(role);
        if let Ok(nodes) = list_nodes() {
            for n in nodes {
                if n.name.as_deref() == Some(name.as_str()) {
                    if let Some(view) = n.dead {
                        remove_stale(view);
                    }
                }
            }
        }
    }
}

/// A publisher and what it needs to re-deliver its history to subscribers that connect late.
pub struct Iceoryx2Publisher<M: Message> {
    name: String,
    factory: PubSubFactory<ipc::Service, Wire<M>, ()>,
    publisher: Publisher<ipc::Service, Wire<M>, ()>,
    subscribers_seen: (usize, u128),
}

impl<M: Message> Iceoryx2Publisher<M> {
    fn fingerprint(&self) -> (usize, u128) {
        let mut count = 0;
        let mut ids = 0u128;
        self.factory.dynamic_config().list_subscribers(|details| {
            count += 1;
            ids ^= details.subscriber_id.value();
            CallbackProgression::Continue
        });
        (count, ids)
    }
}

impl<M: Message> Publish<M> for Iceoryx2Publisher<M> {
    fn send(&mut self, msg: &M) -> Result<(), BackendError> {
        let sample = self
            .publisher
            .loan_uninit()
            .map_err(Iceoryx2Error::io("loan", &self.name))?;
        sample
            .write_payload(Wire(*msg))
            .send()
            .map(|_| ())
            .map_err(Iceoryx2Error::io("send", &self.name))
    }

    fn send_with(&mut self, fill: &mut dyn FnMut(&mut M)) -> Result<(), BackendError> {
        let mut sample = self
            .publisher
            .loan_uninit()
            .map_err(Iceoryx2Error::io("loan", &self.name))?;
        // SAFETY: `Wire<M>` is `#[repr(transparent)]` over `M: Pod`, for which all-zero bytes
        // are a valid value: after zeroing, the payload is initialised.
        let mut sample = unsafe {
            core::ptr::write_bytes(sample.payload_mut().as_mut_ptr(), 0, 1);
            sample.assume_init()
        };
        fill(&mut sample.payload_mut().0);
        sample
            .send()
            .map(|_| ())
            .map_err(Iceoryx2Error::io("send", &self.name))
    }

    fn refresh(&mut self) -> bool {
        let seen = self.fingerprint();
        if seen == self.subscribers_seen {
            return false;
        }
        self.subscribers_seen = seen;
        // A failed connection is retried on the next refresh or send.
        let _ = self.publisher.update_connections();
        true
    }

    fn subscribers(&self) -> usize {
        self.factory.dynamic_config().number_of_subscribers()
    }
}

/// A subscriber.
pub struct Iceoryx2Subscriber<M: Message> {
    name: String,
    factory: PubSubFactory<ipc::Service, Wire<M>, ()>,
    subscriber: Subscriber<ipc::Service, Wire<M>, ()>,
    ids: PublisherIds,
}

impl<M: Message> Subscribe<M> for Iceoryx2Subscriber<M> {
    /// The next sample, copied out of shared memory (the sample is released at once), with
    /// the role of its publisher's node ([publisher identity](crate#publisher-identity)).
    fn next(&mut self) -> Result<Option<Incoming<M>>, BackendError> {
        match self.subscriber.receive() {
            Ok(Some(sample)) => {
                let msg = sample.payload().0;
                let id = sample.origin().value();
                drop(sample);
                let factory = &self.factory;
                let sender = self.ids.sender(id, |id| node_of_publisher(factory, id));
                Ok(Some(Incoming::Sample(msg, sender)))
            }
            Ok(None) => Ok(None),
            Err(e) => Err(Iceoryx2Error::io("receive", &self.name)(e)),
        }
    }
}

/// The node id of publisher `id` of a service, if it is registered there.
fn node_of_publisher<M: Message>(
    factory: &PubSubFactory<ipc::Service, Wire<M>, ()>,
    id: u128,
) -> Option<u128> {
    let mut node = None;
    factory.dynamic_config().list_publishers(|details| {
        if details.publisher_id.value() == id {
            node = Some(details.node_id.value());
            CallbackProgression::Stop
        } else {
            CallbackProgression::Continue
        }
    });
    node
}

/// The live node that owns publisher `id`: `node` if the service still lists the publisher,
/// else the one live node of the publisher's process (none if it has none, or several).
fn owner(id: u128, node: Option<u128>, nodes: &[Listed]) -> Option<&Listed> {
    match node {
        Some(n) => nodes.iter().find(|l| l.id == n && l.alive),
        None => {
            let pid = publisher_pid(id)?;
            let mut of_process = nodes.iter().filter(|l| l.alive && l.pid == Some(pid));
            match (of_process.next(), of_process.next()) {
                (Some(only), None) => Some(only),
                _ => None,
            }
        }
    }
}

/// One resolved publisher id: what it proves, and until when (`None`: for good).
#[derive(Debug, Clone, Copy)]
struct Resolved {
    id: u128,
    sender: Sender,
    retry_at: Option<Instant>,
}

/// A subscriber's publisher ids resolved to roles, and the node that holds each role
/// ([publisher identity](crate#publisher-identity)).
struct PublisherIds {
    names: ServiceNames,
    /// The last publisher seen (the hot path).
    last: Option<Resolved>,
    /// Every publisher resolved, oldest first, at most [`KNOWN_PUBLISHERS`].
    known: Vec<Resolved>,
    /// The node (id) whose publisher was trusted for each role.
    holders: Vec<(Role, u128)>,
}

impl PublisherIds {
    fn new(names: ServiceNames) -> Self {
        Self {
            names,
            last: None,
            known: Vec::new(),
            holders: Vec::new(),
        }
    }

    /// What publisher `id` proves; `node_of` finds the node that owns it (only asked for an
    /// id not known, or due for a retry).
    fn sender(&mut self, id: u128, node_of: impl FnOnce(u128) -> Option<u128>) -> Sender {
        let fresh = |r: &Resolved| r.retry_at.is_none_or(|t| Instant::now() < t);
        if let Some(last) = self.last.filter(|r| r.id == id) {
            if fresh(&last) {
                return last.sender;
            }
        }
        let known = self.known.iter().position(|r| r.id == id);
        let resolved = match known.map(|k| self.known[k]).filter(fresh) {
            Some(r) => r,
            None => {
                if let Some(k) = known {
                    self.known.remove(k);
                }
                let node = node_of(id);
                // A node not in the table was created since it was listed: list now. Each
                // unresolved id is asked again only after RESOLVE_RETRY, which bounds this.
                let (table, listed) = node_table(|t| owner(id, node, &t.nodes).is_none());
                let mut r = self.resolve(id, node, &table.nodes);
                drop(table);
                if !listed && r.retry_at.is_some() {
                    // Resolved from an older listing and refused (the holder may have died
                    // since): decide again if the table may be listed afresh.
                    let (table, relisted) = node_table(NodeTable::stale);
                    if relisted {
                        r = self.resolve(id, node, &table.nodes);
                    }
                }
                if self.known.len() == KNOWN_PUBLISHERS {
                    self.known.remove(0);
                }
                self.known.push(r);
                r
            }
        };
        self.last = Some(resolved);
        resolved.sender
    }

    /// Resolves publisher `id`, owned by node `node` (if still registered), against the
    /// host's `nodes`, by the holder rule. A publisher no longer registered (replaced by a
    /// re-connect since it sent the sample, or gone) is owned by the one live node of its
    /// process, if there is exactly one.
    fn resolve(&mut self, id: u128, node: Option<u128>, nodes: &[Listed]) -> Resolved {
        let retry = Resolved {
            id,
            sender: Sender::Outsider,
            retry_at: Some(Instant::now() + RESOLVE_RETRY),
        };
        let Some(me) = owner(id, node, nodes) else {
            return retry;
        };
        let Some(role) = me.name.as_deref().and_then(|n| self.names.role_of_node(n)) else {
            // A tool's node, or one of another run: no role of this run, for good.
            return Resolved {
                id,
                sender: Sender::Outsider,
                retry_at: None,
            };
        };
        let trusted = Resolved {
            id,
            sender: Sender::Role(role),
            retry_at: None,
        };
        let namesakes_alive = |except: u128| {
            nodes
                .iter()
                .any(|l| l.alive && l.id != except && l.name == me.name)
        };
        match self.holders.iter().position(|(r, _)| *r == role) {
            Some(h) if self.holders[h].1 == me.id => trusted,
            // Held by another node that still lives: an impostor (or a second instance).
            Some(h) if nodes.iter().any(|l| l.alive && l.id == self.holders[h].1) => retry,
            holder => {
                if namesakes_alive(me.id) {
                    // Two live nodes with the role's name, neither trusted yet: trust neither.
                    return retry;
                }
                match holder {
                    Some(h) => self.holders[h].1 = me.id,
                    None => self.holders.push((role, me.id)),
                }
                trusted
            }
        }
    }
}

/// A notifier on another process's wake-up.
// Opened once per peer and never moved on the hot path: the size of the event variant costs
// nothing, a box would cost an indirection on every notify.
#[allow(clippy::large_enum_variant)]
pub enum Iceoryx2Notifier {
    /// A futex slot of the run's [wake-up table](wake).
    Futex(wake::FutexNotifier),
    /// An iceoryx2 event service ([`WakeKind::Event`]).
    Event {
        /// The event service's name.
        name: String,
        /// Keeps the service open.
        _factory: EventFactory<ipc::Service>,
        /// The port.
        notifier: Notifier<ipc::Service>,
    },
}

impl Notify for Iceoryx2Notifier {
    /// No syscall when the target polls: a futex slot wakes only a sleeping listener, and
    /// iceoryx2's event skips the socket write while the previous wake-up is not consumed.
    fn notify(&mut self) -> Result<(), BackendError> {
        match self {
            Iceoryx2Notifier::Futex(n) => n.notify().map_err(|e| Box::new(e) as BackendError),
            Iceoryx2Notifier::Event { name, notifier, .. } => notifier
                .notify()
                .map(|_| ())
                .map_err(Iceoryx2Error::io("notify", name)),
        }
    }
}

/// The process's wake-up listener.
// One per process, never moved on the hot path (see `Iceoryx2Notifier`).
#[allow(clippy::large_enum_variant)]
pub enum Iceoryx2Listener {
    /// Its futex slot of the run's [wake-up table](wake).
    Futex(wake::FutexListener),
    /// Its iceoryx2 event service ([`WakeKind::Event`]).
    Event {
        /// The event service's name.
        name: String,
        /// Keeps the service open.
        _factory: EventFactory<ipc::Service>,
        /// The port.
        listener: Listener<ipc::Service>,
    },
}

impl Iceoryx2Listener {
    /// The descriptor that becomes readable when the listener is notified, to `poll(2)` it
    /// together with other wake-ups (a backend that routes some channels elsewhere); `None`
    /// for a futex listener (open the node with [`WakeKind::Event`]).
    pub fn fd(&self) -> Option<std::os::fd::BorrowedFd<'_>> {
        use iceoryx2::prelude::FileDescriptorBased;
        match self {
            Iceoryx2Listener::Futex(_) => None,
            // SAFETY: the descriptor is the listener's own and stays open while `self` lives,
            // which bounds the borrow.
            Iceoryx2Listener::Event { listener, .. } => Some(unsafe {
                std::os::fd::BorrowedFd::borrow_raw(listener.file_descriptor().native_handle())
            }),
        }
    }

    /// Consumes the pending wake-ups without blocking.
    pub fn drain(&mut self) -> Result<(), BackendError> {
        match self {
            Iceoryx2Listener::Futex(l) => {
                l.mark();
                Ok(())
            }
            Iceoryx2Listener::Event { name, listener, .. } => listener
                .try_wait(|_| {})
                .map(|_| ())
                .map_err(Iceoryx2Error::io("wait", name)),
        }
    }
}

impl Listen for Iceoryx2Listener {
    fn mark(&mut self) {
        if let Iceoryx2Listener::Futex(l) = self {
            l.mark();
        }
    }

    fn block_for(&mut self, timeout: Duration, missing: u32) -> Result<(), BackendError> {
        match self {
            Iceoryx2Listener::Futex(l) => l
                .block_for(timeout, missing)
                .map(|_| ())
                .map_err(|e| Box::new(e) as BackendError),
            Iceoryx2Listener::Event { .. } => self.block(timeout),
        }
    }

    fn block(&mut self, timeout: Duration) -> Result<(), BackendError> {
        match self {
            Iceoryx2Listener::Futex(l) => l.block(timeout).map_err(|e| Box::new(e) as BackendError),
            // The callback receives the drained event ids; the wake-up alone is what matters.
            Iceoryx2Listener::Event { name, listener, .. } => {
                match listener.timed_wait(|_| {}, timeout) {
                    Ok(_) | Err(ListenerWaitError::InterruptSignal) => Ok(()),
                    Err(e) => Err(Iceoryx2Error::io("wait", name)(e)),
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use iceoryx2::prelude::ServiceName;

    /// A node of process `1000 + id`.
    fn node(id: u128, name: &str, alive: bool) -> Listed {
        Listed {
            id,
            pid: Some(1000 + id as u32),
            name: Some(name.to_owned()),
            alive,
            dead: None,
        }
    }

    fn ids() -> (PublisherIds, ServiceNames) {
        let names = ServiceNames::new("r1").unwrap();
        (PublisherIds::new(names.clone()), names)
    }

    #[test]
    fn publisher_of_a_role_node_is_that_role_works() {
        let (mut sut, names) = ids();
        let plant = names.node_name(Role::Plant);
        let nodes = [node(1, &plant, true), node(2, "ptswarm/r1/rogue", true)];
        let got = sut.resolve(10, Some(1), &nodes);
        assert_eq!(got.sender, Sender::Role(Role::Plant));
        assert!(got.retry_at.is_none());
        // A tool's node: no role, for good.
        let got = sut.resolve(11, Some(2), &nodes);
        assert_eq!((got.sender, got.retry_at), (Sender::Outsider, None));
        // Not registered, or its node not alive: not trusted, asked again later.
        assert!(sut.resolve(12, None, &nodes).retry_at.is_some());
        let dead = [node(3, &plant, false)];
        assert_eq!(sut.resolve(13, Some(3), &dead).sender, Sender::Outsider);
    }

    #[test]
    fn impostor_with_a_role_name_is_not_trusted_works() {
        let (mut sut, names) = ids();
        let plant = names.node_name(Role::Plant);
        let real = node(1, &plant, true);
        assert_eq!(
            sut.resolve(10, Some(1), &[node(1, &plant, true)]).sender,
            Sender::Role(Role::Plant)
        );
        // A second live node named like the plant, after the plant was trusted.
        let both = [real, node(2, &plant, true)];
        let got = sut.resolve(20, Some(2), &both);
        assert_eq!(got.sender, Sender::Outsider);
        assert!(got.retry_at.is_some());
        // Another publisher of the holder's node is trusted.
        assert_eq!(
            sut.resolve(11, Some(1), &both).sender,
            Sender::Role(Role::Plant)
        );
        // The holder died: its successor (a restart) is trusted.
        let restarted = [node(1, &plant, false), node(2, &plant, true)];
        assert_eq!(
            sut.resolve(20, Some(2), &restarted).sender,
            Sender::Role(Role::Plant)
        );
    }

    #[test]
    fn two_live_namesakes_before_any_trust_are_both_untrusted_works() {
        let (mut sut, names) = ids();
        let f2 = names.node_name(Role::Follower(1));
        let both = [node(1, &f2, true), node(2, &f2, true)];
        assert_eq!(sut.resolve(10, Some(1), &both).sender, Sender::Outsider);
        assert_eq!(sut.resolve(20, Some(2), &both).sender, Sender::Outsider);
        // Once one is gone, the other is trusted when asked again.
        let one = [node(1, &f2, true)];
        assert_eq!(
            sut.resolve(10, Some(1), &one).sender,
            Sender::Role(Role::Follower(1))
        );
    }

    /// A publisher id as `ipc::Service` makes them (seconds, nanoseconds, pid, counter).
    fn publisher_of(pid: u32, counter: u32) -> u128 {
        (u128::from(counter) << 96) | (u128::from(pid) << 64) | 0x0000_0007_0000_0001
    }

    #[test]
    fn publisher_ids_carry_their_process_works() {
        // The layout assumption checked against the library: a real publisher's id names
        // the process of its node.
        let node = NodeBuilder::new()
            .name(&NodeName::new("ptswarm/unit-pid/tool").unwrap())
            .create::<ipc::Service>()
            .unwrap();
        let service = node
            .service_builder(&ServiceName::new("ptswarm/unit-pid/probe").unwrap())
            .publish_subscribe::<u64>()
            .open_or_create()
            .unwrap();
        let publisher = service.publisher_builder().create().unwrap();
        let pid = publisher_pid(publisher.id().value());
        assert!(pid.is_some());
        assert_eq!(pid, node_pid(node.id()));
        assert_eq!(publisher_pid(publisher_of(4242, 3)), Some(4242));
    }

    #[test]
    fn unregistered_publisher_is_owned_by_its_process_node_works() {
        let (mut sut, names) = ids();
        let f2 = names.node_name(Role::Follower(1));
        let nodes = [
            node(1, &f2, true),
            node(2, &names.node_name(Role::Plant), true),
        ];
        // A publisher replaced by a re-connect since it sent: no longer in the service's
        // list, but its process has one live node, F2's.
        let got = sut.resolve(publisher_of(1001, 9), None, &nodes);
        assert_eq!(got.sender, Sender::Role(Role::Follower(1)));
        // A process with no live node, or with two: not resolved, asked again later.
        let got = sut.resolve(publisher_of(1003, 9), None, &nodes);
        assert_eq!(got.sender, Sender::Outsider);
        assert!(got.retry_at.is_some());
        let mut two = [node(1, &f2, true), node(2, "ptswarm/r1/tool", true)];
        two[1].pid = two[0].pid;
        let got = sut.resolve(publisher_of(1001, 10), None, &two);
        assert!(got.retry_at.is_some());
        // A dead process's node does not own anything.
        let dead = [node(1, &f2, false)];
        assert!(sut
            .resolve(publisher_of(1001, 11), None, &dead)
            .retry_at
            .is_some());
    }

    #[test]
    fn sender_caches_and_retries_works() {
        let (mut sut, _) = ids();
        let mut asked = 0;
        // Unregistered id: resolved once, then served from the cache until the retry is due.
        for _ in 0..3 {
            let got = sut.sender(7, |_| {
                asked += 1;
                None
            });
            assert_eq!(got, Sender::Outsider);
        }
        assert_eq!(asked, 1);
        sut.last.as_mut().unwrap().retry_at = Some(Instant::now());
        sut.known[0].retry_at = Some(Instant::now());
        let _ = sut.sender(7, |_| {
            asked += 1;
            None
        });
        assert_eq!(asked, 2);
        // The cache is bounded.
        for id in 100..100 + 2 * KNOWN_PUBLISHERS as u128 {
            let _ = sut.sender(id, |_| None);
        }
        assert_eq!(sut.known.len(), KNOWN_PUBLISHERS);
    }
}
