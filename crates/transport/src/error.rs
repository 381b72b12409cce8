//! The errors of the transport: typed, with the backend's error as source.

use ptswarm_msgs::{Role, RunIdError};

use crate::backend::Channel;

/// A backend's own error, kept as the source of a [`TransportError`] or [`RecvError`].
pub type BackendError = Box<dyn std::error::Error + Send + Sync + 'static>;

/// What the transport was doing when a backend failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Operation {
    /// Creating the process's node (its claim on a role of the run).
    OpenNode(Role),
    /// Opening a publisher on a channel.
    OpenPublisher(Channel),
    /// Opening a subscriber on a channel.
    OpenSubscriber(Channel),
    /// Opening a wake-up notifier towards a role.
    OpenNotifier(Role),
    /// Opening the process's wake-up listener.
    OpenListener,
    /// Sending on a channel.
    Send(Channel),
    /// Waking a role.
    Notify(Role),
    /// Waking the followers and the leader at once.
    NotifyGroup,
    /// Receiving on a channel.
    Receive(Channel),
    /// Blocking on the wake-up listener.
    Block,
    /// Listing or removing the resources of runs.
    Resources,
}

impl core::fmt::Display for Operation {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Operation::OpenNode(r) => write!(f, "opening the node of {r}"),
            Operation::OpenPublisher(c) => write!(f, "opening a publisher on {c}"),
            Operation::OpenSubscriber(c) => write!(f, "opening a subscriber on {c}"),
            Operation::OpenNotifier(r) => write!(f, "opening a notifier towards {r}"),
            Operation::OpenListener => f.write_str("opening the wake-up listener"),
            Operation::Send(c) => write!(f, "sending on {c}"),
            Operation::Notify(r) => write!(f, "waking {r}"),
            Operation::NotifyGroup => f.write_str("waking the followers and the leader"),
            Operation::Receive(c) => write!(f, "receiving on {c}"),
            Operation::Block => f.write_str("blocking on the wake-up listener"),
            Operation::Resources => f.write_str("listing or removing run resources"),
        }
    }
}

/// An argument out of range.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ArgumentError {
    /// A swarm needs at least one follower.
    #[error("a swarm needs at least one follower")]
    NoFollowers,
    /// A vehicle index beyond the swarm.
    #[error("vehicle {index} of a swarm of {n}")]
    VehicleOutOfRange {
        /// The index given.
        index: usize,
        /// Swarm size.
        n: usize,
    },
    /// A neighbour index beyond the swarm, or the follower itself.
    #[error("neighbour {neighbour} of {of} in a swarm of {n}")]
    BadNeighbour {
        /// The neighbour given.
        neighbour: usize,
        /// Whose neighbour list it is in.
        of: Role,
        /// Swarm size.
        n: usize,
    },
    /// More out-neighbours than the run's shares admit ([`Swarm::share_readers`](crate::Swarm)).
    #[error("{of} has {readers} out-neighbours; the run's shares admit {admitted} readers")]
    TooManyReaders {
        /// Whose share it is.
        of: Role,
        /// Its out-neighbours.
        readers: usize,
        /// Readers a share of the run admits.
        admitted: usize,
    },
    /// A neighbour listed twice (`None` = the leader).
    #[error("neighbour {neighbour:?} of {of} listed twice")]
    RepeatedNeighbour {
        /// The neighbour given.
        neighbour: Option<usize>,
        /// Whose neighbour list it is in.
        of: Role,
    },
    /// `pending` / `out` buffers of the wrong length.
    #[error("expected {expected} pending flags and outputs, got {pending} and {out}")]
    BufferLength {
        /// Slots of the endpoint.
        expected: usize,
        /// Length of `pending`.
        pending: usize,
        /// Length of `out`.
        out: usize,
    },
}

/// A failure to set up an endpoint or to send.
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    /// The run id does not match `[A-Za-z0-9_-]{1,48}`.
    #[error("invalid run id: {0}")]
    InvalidRunId(#[from] RunIdError),
    /// An argument is out of range (index, neighbour list, swarm size).
    #[error("invalid argument: {0}")]
    InvalidArgument(#[from] ArgumentError),
    /// The backend failed.
    #[error("{backend} failed {operation}")]
    Backend {
        /// The backend's name (`iceoryx2`, `uds`, `in-process`).
        backend: &'static str,
        /// What the transport was doing.
        operation: Operation,
        /// The backend's error.
        #[source]
        source: BackendError,
    },
}

/// Why a wait for messages ended without them.
#[derive(Debug, thiserror::Error)]
pub enum RecvError {
    /// The deadline passed; partial results stay in the caller's buffers.
    #[error("timed out")]
    Timeout,
    /// A peer this endpoint depends on was seen alive and is gone (dead or removed).
    #[error("peer {0} is lost")]
    PeerLost(Role),
    /// The shutdown flag was raised.
    #[error("shutdown requested")]
    Shutdown,
    /// The call was malformed.
    #[error("invalid argument: {0}")]
    InvalidArgument(#[from] ArgumentError),
    /// The backend failed.
    #[error("{backend} failed {operation}")]
    Backend {
        /// The backend's name.
        backend: &'static str,
        /// What the transport was doing.
        operation: Operation,
        /// The backend's error.
        #[source]
        source: BackendError,
    },
}

impl RecvError {
    /// True for [`RecvError::Timeout`].
    pub fn is_timeout(&self) -> bool {
        matches!(self, RecvError::Timeout)
    }
}
