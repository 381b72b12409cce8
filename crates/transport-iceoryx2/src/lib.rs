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
//! | notifier / listener | event service `ptswarm/<run-id>/<role>/wake` |
//! | liveness | `Node::list`: alive, dead (the kernel released the node's file lock, survives SIGKILL), absent |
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
//! that created the publisher (`PublisherDetails::node_id`), [`Node::list`] that node's name,
//! and [`ServiceNames::role_of_node`] the role of the name (`ptswarm/<run-id>/<role>`). The
//! last publisher seen is compared first, so a sample of the usual writer costs one `u128`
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
#![warn(missing_docs)]

use core::fmt::Debug;
use std::collections::BTreeSet;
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
};
use ptswarm_transport::BackendError;

pub mod settings;

pub use settings::{
    open_event, open_publish_subscribe, EventSettings, PubSubSettings, SwarmServiceSettings,
};

/// How long a cleanup waits for another process that is cleaning up the same dead node.
const CLEANUP_TIMEOUT: Duration = Duration::from_millis(200);

/// How long a subscriber keeps a publisher id it could not resolve to a role (its node was
/// not found alive, or another live node has the same role name) before it asks again.
pub const RESOLVE_RETRY: Duration = Duration::from_millis(200);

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
    name: Option<String>,
    alive: bool,
    dead: Option<DeadNodeView<ipc::Service>>,
}

fn list_nodes() -> Result<Vec<Listed>, Iceoryx2Error> {
    let mut nodes = Vec::new();
    Node::<ipc::Service>::list(Config::global_config(), |state| {
        let name_of = |details: &Option<iceoryx2::node::NodeDetails>| {
            details.as_ref().map(|d| d.name().as_str().to_owned())
        };
        match state {
            NodeState::Alive(view) => nodes.push(Listed {
                id: view.id().value(),
                name: name_of(view.details()),
                alive: true,
                dead: None,
            }),
            NodeState::Dead(view) => nodes.push(Listed {
                id: view.id().value(),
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
        n_followers: usize,
    ) -> Result<Iceoryx2Node, BackendError> {
        let name = names.node_name(role);
        let node_name = NodeName::new(&name).map_err(Iceoryx2Error::name(&name))?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| Iceoryx2Error::Node {
                name: name.clone(),
                source: Box::new(e),
            })?;
        Ok(Iceoryx2Node {
            names: names.clone(),
            role,
            settings: SwarmServiceSettings::for_swarm(n_followers),
            node,
        })
    }

    /// Removes the stale resources of every dead iceoryx2 node on the host (of any run, or of
    /// no ptswarm run at all).
    fn cleanup_stale() -> usize {
        match list_nodes() {
            Ok(nodes) => nodes
                .into_iter()
                .filter_map(|n| n.dead)
                .map(remove_stale)
                .filter(|cleaned| *cleaned)
                .count(),
            Err(_) => 0,
        }
    }

    /// The nodes (any state) and services whose names start with `ptswarm/<run-id>/`.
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
        Ok(out)
    }
}

/// A process's iceoryx2 node in a run.
pub struct Iceoryx2Node {
    names: ServiceNames,
    role: Role,
    settings: SwarmServiceSettings,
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
        let name = self.names.wake(target);
        let factory = open_event(&self.node, &name, &self.settings.wake)?;
        let notifier = factory
            .notifier_builder()
            .create()
            .map_err(Iceoryx2Error::port(&name))?;
        Ok(Iceoryx2Notifier {
            name,
            _factory: factory,
            notifier,
        })
    }

    fn listener(&mut self) -> Result<Iceoryx2Listener, BackendError> {
        let name = self.names.wake(self.role);
        let factory = open_event(&self.node, &name, &self.settings.wake)?;
        let listener = factory
            .listener_builder()
            .create()
            .map_err(Iceoryx2Error::port(&name))?;
        Ok(Iceoryx2Listener {
            name,
            _factory: factory,
            listener,
        })
    }

    fn peers(&self) -> Result<Vec<(Role, Liveness)>, BackendError> {
        let own = self.node.id().value();
        Ok(list_nodes()?
            .into_iter()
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
        let Ok(nodes) = list_nodes() else {
            return Liveness::Absent;
        };
        let mine = nodes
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
                let nodes = list_nodes().unwrap_or_default();
                let r = self.resolve(id, node_of(id), &nodes);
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

    /// Resolves publisher `id`, owned by node `node` (if registered), against the host's
    /// `nodes`, by the holder rule.
    fn resolve(&mut self, id: u128, node: Option<u128>, nodes: &[Listed]) -> Resolved {
        let retry = Resolved {
            id,
            sender: Sender::Outsider,
            retry_at: Some(Instant::now() + RESOLVE_RETRY),
        };
        let Some(me) = node.and_then(|n| nodes.iter().find(|l| l.id == n && l.alive)) else {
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

/// A notifier on another process's wake-up event.
pub struct Iceoryx2Notifier {
    name: String,
    _factory: EventFactory<ipc::Service>,
    notifier: Notifier<ipc::Service>,
}

impl Notify for Iceoryx2Notifier {
    /// Cheap when the listener has not consumed the previous wake-up (a spinning receiver):
    /// iceoryx2 then skips the socket write.
    fn notify(&mut self) -> Result<(), BackendError> {
        self.notifier
            .notify()
            .map(|_| ())
            .map_err(Iceoryx2Error::io("notify", &self.name))
    }
}

/// The process's wake-up listener.
pub struct Iceoryx2Listener {
    name: String,
    _factory: EventFactory<ipc::Service>,
    listener: Listener<ipc::Service>,
}

impl Listen for Iceoryx2Listener {
    fn block(&mut self, timeout: Duration) -> Result<(), BackendError> {
        // The callback receives the drained event ids; the wake-up alone is what matters.
        match self.listener.timed_wait(|_| {}, timeout) {
            Ok(_) | Err(ListenerWaitError::InterruptSignal) => Ok(()),
            Err(e) => Err(Iceoryx2Error::io("wait", &self.name)(e)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn node(id: u128, name: &str, alive: bool) -> Listed {
        Listed {
            id,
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
