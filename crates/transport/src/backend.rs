//! The narrow interface a backend implements: nodes, publishers, subscribers, wake-ups,
//! liveness. Everything else (what to accept, what to hold, how to wait) is the core's.
//!
//! # Why this shape
//!
//! * **Channels, not service names.** A [`Channel`] names one directed stream of one payload
//!   type ([`Channel::State`]`(i)`: plant → follower *i*, ...). iceoryx2 maps it to a service
//!   name ([`Channel::service_name`], unchanged for foreign clients), the Unix-socket backend
//!   to a destination socket, the in-process backend to a queue.
//! * **A publisher is told its readers.** Pub/sub backends ignore them; a point-to-point
//!   backend (a datagram socket) needs the destinations.
//! * **A subscriber returns what the link proves about the sender** ([`Sender`]), or a sample
//!   the backend could not even decode ([`Incoming::Rejected`]). The proof is a role of the
//!   run ([`Sender::Role`]) or "no role of this run" ([`Sender::Outsider`]); the core trusts a
//!   sample only when the proof names the channel's writer ([`crate::trust`]) and drops the
//!   others, valid in every other field, as `untrusted_publisher` (after the content and tick
//!   checks, [`crate::check`]). The protocol (what is trusted where) stays in the core; a
//!   backend only says what its link proves: a socket's bound path (Unix sockets), the hub's
//!   bookkeeping (in-process), or, over iceoryx2, the node that owns the sample's publisher:
//!   the backend resolves the publisher id of the sample header through the service's
//!   dynamic config and the node list once per unseen id and caches it, so the per-sample
//!   cost is one `u128` compare against the last publisher seen. How a backend resolves, and
//!   what it does about a second live node with a role's name, is the backend's to document.
//! * **Wake-ups are separate from data** ([`Notify`], [`Listen`]): iceoryx2 needs a wake-up
//!   next to each sample (a futex slot of the backend's wake-up table); where a send is the
//!   wake-up (a socket), the notifier is a no-op and the listener blocks on the data itself.
//!   A listener may count ([`Listen::mark`], [`Listen::block_for`]: sleep until as many
//!   wake-ups came as inputs are missing), and a backend may wake a group of roles with one
//!   notifier ([`BackendNode::group_notifier`]: the plant's tick wakes every follower and the
//!   leader at once); the defaults wake on the first and open one notifier per role.
//! * **Liveness is per role** ([`Liveness`]): alive, dead (the process is gone, its resources
//!   not yet removed) or absent. The core turns it into "seen alive, then gone".
//!
//! The generic associated types make every endpoint monomorphic: no dynamic dispatch on the
//! hot path; the role-facing traits ([`crate::PlantTransport`], ...) are the only `dyn` layer.

use std::time::Duration;

use ptswarm_msgs::{Message, Role, ServiceNames};

use crate::error::BackendError;
use crate::DropReason;

/// One directed stream of one payload type in a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Channel {
    /// [`StateMsg`](ptswarm_msgs::StateMsg): plant → follower *i*.
    State(usize),
    /// [`CmdMsg`](ptswarm_msgs::CmdMsg): follower *i* → plant.
    Cmd(usize),
    /// [`ShareMsg`](ptswarm_msgs::ShareMsg): follower *j* (`Some(j)`) or the leader (`None`) →
    /// its out-neighbours.
    Share(Option<usize>),
    /// [`ClockMsg`](ptswarm_msgs::ClockMsg): plant → leader.
    Clock,
    /// [`TelemetryMsg`](ptswarm_msgs::TelemetryMsg): plant → monitors.
    Telemetry,
    /// [`PingMsg`](ptswarm_msgs::PingMsg): benchmark client → server.
    BenchPing,
    /// [`PingMsg`](ptswarm_msgs::PingMsg): benchmark server → client.
    BenchPong,
}

impl Channel {
    /// The role that writes this channel.
    pub fn writer(self) -> Role {
        match self {
            Channel::State(_) | Channel::Clock | Channel::Telemetry => Role::Plant,
            Channel::Cmd(i) | Channel::Share(Some(i)) => Role::Follower(i),
            Channel::Share(None) => Role::Leader,
            Channel::BenchPing => Role::BenchClient,
            Channel::BenchPong => Role::BenchServer,
        }
    }

    /// The iceoryx2 service name (`ptswarm/<run-id>/uav/<i>/state`, ...; see
    /// [`ServiceNames`]). Foreign clients rely on these names.
    pub fn service_name(self, names: &ServiceNames) -> String {
        match self {
            Channel::State(i) => names.state(i),
            Channel::Cmd(i) => names.cmd(i),
            Channel::Share(Some(j)) => names.share(j),
            Channel::Share(None) => names.leader_share(),
            Channel::Clock => names.clock(),
            Channel::Telemetry => names.telemetry(),
            Channel::BenchPing => names.bench_ping(),
            Channel::BenchPong => names.bench_pong(),
        }
    }
}

impl core::fmt::Display for Channel {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Channel::State(i) => write!(f, "uav/{i}/state"),
            Channel::Cmd(i) => write!(f, "uav/{i}/cmd"),
            Channel::Share(Some(j)) => write!(f, "uav/{j}/share"),
            Channel::Share(None) => f.write_str("leader/share"),
            Channel::Clock => f.write_str("clock"),
            Channel::Telemetry => f.write_str("telemetry"),
            Channel::BenchPing => f.write_str("bench/ping"),
            Channel::BenchPong => f.write_str("bench/pong"),
        }
    }
}

/// What a backend knows of a role's process.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Liveness {
    /// Running.
    Alive,
    /// Gone (however it died), its resources not yet removed.
    Dead,
    /// Not there (never started, exited cleanly, or cleaned up).
    Absent,
}

/// What the link proves about who sent a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sender {
    /// The link names the sending role: a socket's bound path, the in-process hub, the
    /// iceoryx2 node that owns the sample's publisher (and holds the role). Trusted only on a
    /// channel that role writes.
    Role(Role),
    /// The link proves the sender holds no role of this run (an unbound socket, a path
    /// outside the run's directory, a tool's node, an unknown publisher, an impostor node
    /// with a role's name): dropped as `untrusted_publisher` on a channel with a writer.
    Outsider,
    /// The link proves nothing (no backend of this workspace): the sample gets the content
    /// and tick checks only.
    Unknown,
}

/// What a subscriber hands the core.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Incoming<M> {
    /// A decoded sample and its sender's proof.
    Sample(M, Sender),
    /// Something arrived that is not a sample of this channel at all (a datagram of the wrong
    /// length, a queue overflow): counted under the reason, nothing delivered.
    Rejected(DropReason),
}

/// The shape of a run's swarm that a backend may size its capacities by: how many followers,
/// and how many readers a share can have. Every process of a run must pass the same (they
/// derive it from the same scenario), since the first process to open a channel fixes its
/// capacity. A number of followers alone converts into the shape that admits any graph.
///
/// Why the readers count: an iceoryx2 publisher keeps one connection slot per subscriber the
/// service admits and scans every slot on each send. Sized for any graph (`n` readers), a
/// share of a tree of 64 followers scanned 67 slots for its 2 readers. Sized by the graph, the
/// send path of iceoryx2 (`loan_uninit`, `send_sample`, `deliver_offset`,
/// `retrieve_returned_chunks`, `reclaim`) fell from 6.5-7.0 % to 1.9-3.9 % of the CPU samples
/// of a lock-step tree of 64 (`perf record -a`, two pairs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Swarm {
    followers: usize,
    share_readers: usize,
}

impl Swarm {
    /// `followers` followers whose shares (the leader's included) have at most
    /// `share_readers` readers each: the largest out-degree of the graph (at least 1).
    pub fn new(followers: usize, share_readers: usize) -> Self {
        Self {
            followers,
            share_readers: share_readers.max(1),
        }
    }

    /// Followers of the run.
    pub fn followers(&self) -> usize {
        self.followers
    }

    /// The most readers any share of the run has.
    pub fn share_readers(&self) -> usize {
        self.share_readers
    }
}

impl From<usize> for Swarm {
    /// `n` followers in any graph: a share may have every follower as a reader.
    fn from(n: usize) -> Self {
        Self::new(n, n)
    }
}

/// A transport backend: a marker type whose [`Node`](Backend::Node) does the work, plus the
/// host-wide resource chores.
pub trait Backend: 'static {
    /// The process's presence in a run, owner of every port.
    type Node: BackendNode;
    /// The name in error messages and `--transport` (`iceoryx2`, `uds`, `in-process`).
    const NAME: &'static str;
    /// True when the backend reports [`Sender::Role`] / [`Sender::Outsider`] proofs (a socket's
    /// bound path, the in-process hub, the iceoryx2 publisher's node), so that a forged
    /// sample is dropped as `untrusted_publisher`; false when it reports [`Sender::Unknown`].
    const PROVES_SENDER: bool = false;
    /// Creates the node of `role` in the run `names` of `swarm` (capacities may depend on it;
    /// every process of a run passes the same).
    fn open_node(
        names: &ServiceNames,
        role: Role,
        swarm: Swarm,
    ) -> Result<Self::Node, BackendError>;
    /// Removes what dead processes left behind, for every run on the host; returns how many
    /// nodes (or files) were removed.
    fn cleanup_stale() -> usize;
    /// Human-readable names of what run `names` still holds (nodes, services, files): empty
    /// once every endpoint of the run is dropped or cleaned up.
    fn run_resources(names: &ServiceNames) -> Result<Vec<String>, BackendError>;
}

/// A node: opens ports and answers liveness questions about the other roles of its run.
pub trait BackendNode {
    /// Sends samples of `M` on one channel.
    type Publisher<M: Message>: Publish<M>;
    /// Receives samples of `M` from one channel.
    type Subscriber<M: Message>: Subscribe<M>;
    /// Wakes one role.
    type Notifier: Notify;
    /// This process's wake-up.
    type Listener: Listen;
    /// Opens a publisher on `channel`, read by `readers`.
    fn publisher<M: Message>(
        &mut self,
        channel: Channel,
        readers: &[Role],
    ) -> Result<Self::Publisher<M>, BackendError>;
    /// Opens a subscriber on `channel`.
    fn subscriber<M: Message>(
        &mut self,
        channel: Channel,
    ) -> Result<Self::Subscriber<M>, BackendError>;
    /// Opens a notifier that wakes `target`.
    fn notifier(&mut self, target: Role) -> Result<Self::Notifier, BackendError>;
    /// Opens one notifier that wakes every role of `targets` at once (one syscall for the
    /// plant's tick instead of one per follower), if the backend can; `None`: the caller
    /// opens one [`notifier`](BackendNode::notifier) per target. It may also wake other roles
    /// of the run (spurious wake-ups are allowed).
    fn group_notifier(&mut self, targets: &[Role]) -> Result<Option<Self::Notifier>, BackendError> {
        let _ = targets;
        Ok(None)
    }
    /// Opens this node's wake-up listener (once per node).
    fn listener(&mut self) -> Result<Self::Listener, BackendError>;
    /// The other roles of the run this backend sees, with their liveness (a role may appear
    /// twice: a restarted process next to its dead predecessor).
    fn peers(&self) -> Result<Vec<(Role, Liveness)>, BackendError>;
    /// The liveness of one role.
    fn liveness(&self, role: Role) -> Liveness;
    /// Removes the resources a dead process of `role` left behind.
    fn remove_dead(&self, role: Role);
    /// Sends the backend dropped because a receiver was absent or stayed full.
    fn send_drops(&self) -> u64 {
        0
    }
}

/// The sending half of a channel.
pub trait Publish<M: Message> {
    /// Sends a copy of `msg`.
    fn send(&mut self, msg: &M) -> Result<(), BackendError>;
    /// Sends a sample filled in place by `fill` (starting from all zeros): zero-copy where the
    /// backend can loan the sample's memory.
    fn send_with(&mut self, fill: &mut dyn FnMut(&mut M)) -> Result<(), BackendError> {
        let mut msg = M::zeroed();
        fill(&mut msg);
        self.send(&msg)
    }
    /// Delivers the last sample to readers that appeared since the last send or refresh;
    /// true when something changed (the core then wakes the readers).
    fn refresh(&mut self) -> bool;
    /// How many readers are connected.
    fn subscribers(&self) -> usize;
}

/// The receiving half of a channel.
pub trait Subscribe<M: Message> {
    /// The next sample, if one is queued (never blocks).
    fn next(&mut self) -> Result<Option<Incoming<M>>, BackendError>;
}

/// Wakes one role's listener.
pub trait Notify {
    /// Wakes it (a no-op where a send is the wake-up).
    fn notify(&mut self) -> Result<(), BackendError>;
}

/// A process's wake-up.
pub trait Listen {
    /// Blocks until woken or `timeout` passes (spurious wake-ups are fine).
    fn block(&mut self, timeout: Duration) -> Result<(), BackendError>;

    /// Called by the wait loop before each poll of the subscribers: wake-ups from now on are
    /// the ones [`Listen::block_for`] counts. Default: nothing.
    fn mark(&mut self) {}

    /// Blocks until `missing` wake-ups came since the last [`Listen::mark`] (the poll found
    /// that many inputs still missing, each announced by one wake-up) or `timeout` passes.
    /// A listener that can count (a futex slot) lets a plant waiting for 64 commands sleep
    /// through the first 63; the default blocks until the first, as [`Listen::block`].
    fn block_for(&mut self, timeout: Duration, missing: u32) -> Result<(), BackendError> {
        let _ = missing;
        self.block(timeout)
    }
}
