//! The one place that maps a transport kind to ptswarm endpoints.
//!
//! [`TransportKind`] names every backend; the functions below open the role endpoints, run
//! the ping-pong benchmark and do the resource chores of any of them. The `cli` and `bench`
//! crates never match on the kind: they call these functions, and iterate
//! [`TransportKind::PROCESS_BACKENDS`] where they need every backend. A new backend is one
//! variant and one line in [`with_backend!`](crate#adding-a-backend) here, plus one line in
//! `tests/conformance.rs`.
//!
//! # Adding a backend
//!
//! Implement [`ptswarm_transport::Backend`] in a crate of its own, add a variant to
//! [`TransportKind`] (its name in [`TransportKind::as_str`]) and a line in the private
//! `with_backend!` macro, and instantiate `ptswarm_transport::conformance_suite!` for it.
#![warn(missing_docs)]

use ptswarm_msgs::ServiceNames;
use ptswarm_transport::inproc::InProcess;
use ptswarm_transport::pingpong::{self, PingPongError};
use ptswarm_transport::{
    Backend, Follower, FollowerTransport, Leader, LeaderTransport, Operation, Plant,
    PlantTransport, Swarm, TelemetryReader, TelemetrySource, TransportError, WaitStrategy,
};
use ptswarm_transport_iceoryx2::Iceoryx2;
use ptswarm_transport_uds::Uds;
use ptswarm_transport_zenoh::Zenoh;

pub mod relay;
pub mod routed;

pub use routed::Routed;

/// Which backend carries a run's messages.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum TransportKind {
    /// iceoryx2 zero-copy shared memory (the product).
    #[default]
    Iceoryx2,
    /// Unix datagram sockets: the baseline a user would otherwise build.
    Uds,
    /// Zenoh over TCP for every edge, even on one host: what a user would otherwise pick for
    /// several hosts (`ptswarm launch --transport zenoh` gives each process its endpoints).
    Zenoh,
    /// iceoryx2 inside a host, Zenoh between hosts (what `ptswarm launch --host` runs; the
    /// roles on other hosts come from `PTSWARM_REMOTE_ROLES`, see [`routed`]).
    Routed,
    /// Threads of one process (tests only: the roles of a run must share the process).
    #[cfg_attr(feature = "clap", value(skip))]
    InProcess,
}

/// A text that names no transport; carries the text.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown transport {0:?}: expected iceoryx2, uds, zenoh, routed or in-process")]
pub struct ParseTransportKindError(pub String);

/// Runs `$body` with `$b` the backend type of `$kind`: the only match on the kind.
macro_rules! with_backend {
    ($kind:expr, $b:ident => $body:expr) => {
        match $kind {
            TransportKind::Iceoryx2 => {
                type $b = Iceoryx2;
                $body
            }
            TransportKind::Uds => {
                type $b = Uds;
                $body
            }
            TransportKind::Zenoh => {
                type $b = Zenoh;
                $body
            }
            TransportKind::Routed => {
                type $b = Routed;
                $body
            }
            TransportKind::InProcess => {
                type $b = InProcess;
                $body
            }
        }
    };
}

impl TransportKind {
    /// Every backend.
    pub const ALL: [TransportKind; 5] = [
        TransportKind::Iceoryx2,
        TransportKind::Uds,
        TransportKind::Zenoh,
        TransportKind::Routed,
        TransportKind::InProcess,
    ];
    /// The backends that connect separate processes of one host with nothing to configure
    /// (what `launch`, `bench` and `clean` iterate). Zenoh needs endpoints per process
    /// (`ptswarm launch --transport zenoh` hands them out) and leaves nothing on the host.
    pub const PROCESS_BACKENDS: [TransportKind; 2] = [TransportKind::Iceoryx2, TransportKind::Uds];

    /// Its name (`iceoryx2`, `uds`, `zenoh`, `routed`, `in-process`): what `--transport`
    /// accepts.
    pub fn as_str(self) -> &'static str {
        with_backend!(self, B => B::NAME)
    }
}

impl core::fmt::Display for TransportKind {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl core::str::FromStr for TransportKind {
    type Err = ParseTransportKindError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|k| k.as_str() == s)
            .ok_or_else(|| ParseTransportKindError(s.to_owned()))
    }
}

/// Keeps the backends' own logs at errors unless the user asks for more (iceoryx2 warns on
/// every start that it runs with its default config; `IOX2_LOG_LEVEL` overrides).
pub fn init_backend_logs() {
    ptswarm_transport_iceoryx2::init_logs();
}

/// The plant's endpoint of run `run_id` with `n_followers` followers.
pub fn plant(
    kind: TransportKind,
    run_id: &str,
    n_followers: usize,
    wait: WaitStrategy,
) -> Result<Box<dyn PlantTransport>, TransportError> {
    with_backend!(kind, B => Ok(Box::new(Plant::<B>::new(run_id, n_followers, wait)?)))
}

/// The leader's endpoint in a run of `swarm`; `out_neighbours` receive its share (see
/// [`Leader::new`]).
pub fn leader(
    kind: TransportKind,
    run_id: &str,
    out_neighbours: &[usize],
    swarm: Swarm,
    wait: WaitStrategy,
) -> Result<Box<dyn LeaderTransport>, TransportError> {
    with_backend!(kind, B => Ok(Box::new(Leader::<B>::new(run_id, out_neighbours, swarm, wait)?)))
}

/// Follower `index`'s endpoint in a run of `swarm` (see [`Follower::new`]).
pub fn follower(
    kind: TransportKind,
    run_id: &str,
    index: usize,
    in_neighbours: &[Option<usize>],
    out_neighbours: &[usize],
    swarm: Swarm,
    wait: WaitStrategy,
) -> Result<Box<dyn FollowerTransport>, TransportError> {
    with_backend!(kind, B => Ok(Box::new(Follower::<B>::new(
        run_id,
        index,
        in_neighbours,
        out_neighbours,
        swarm,
        wait,
    )?)))
}

/// A telemetry reader of run `run_id` (what `ptswarm monitor` reads).
pub fn telemetry_reader(
    kind: TransportKind,
    run_id: &str,
    n_followers: usize,
) -> Result<Box<dyn TelemetrySource>, TransportError> {
    with_backend!(kind, B => Ok(Box::new(TelemetryReader::<B>::new(run_id, n_followers)?)))
}

/// The echo side of the raw round-trip benchmark ([`pingpong::ping_pong_server`]).
pub fn ping_pong_server(
    kind: TransportKind,
    run_id: &str,
    wait: WaitStrategy,
) -> Result<u64, PingPongError> {
    with_backend!(kind, B => pingpong::ping_pong_server::<B>(run_id, wait))
}

/// The measuring side of the raw round-trip benchmark ([`pingpong::ping_pong_client`]).
pub fn ping_pong_client(
    kind: TransportKind,
    run_id: &str,
    wait: WaitStrategy,
    iterations: usize,
) -> Result<Vec<u64>, PingPongError> {
    with_backend!(kind, B => pingpong::ping_pong_client::<B>(run_id, wait, iterations))
}

/// Removes what dead processes left behind on this backend, for every run on the host;
/// returns how many nodes or files were removed.
pub fn cleanup_stale(kind: TransportKind) -> usize {
    with_backend!(kind, B => B::cleanup_stale())
}

/// What run `run_id` still holds on this backend (nodes, services, files): empty once every
/// endpoint of the run is gone.
pub fn run_resources(kind: TransportKind, run_id: &str) -> Result<Vec<String>, TransportError> {
    let names = ServiceNames::new(run_id)?;
    with_backend!(kind, B => B::run_resources(&names).map_err(|source| TransportError::Backend {
        backend: B::NAME,
        operation: Operation::Resources,
        source,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kinds_parse_round_trips_works() {
        for kind in TransportKind::ALL {
            assert_eq!(kind.as_str().parse::<TransportKind>(), Ok(kind));
        }
        assert_eq!(TransportKind::default().as_str(), "iceoryx2");
        assert!("tcp".parse::<TransportKind>().is_err());
        assert!(!TransportKind::PROCESS_BACKENDS.contains(&TransportKind::InProcess));
    }
}
