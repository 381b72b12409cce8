//! The Unix-domain-socket transport of a ptswarm run: the baseline a user would otherwise build.
//!
//! It implements the same traits as the iceoryx2 transport
//! ([`PlantTransport`](ptswarm_transport::PlantTransport),
//! [`FollowerTransport`](ptswarm_transport::FollowerTransport),
//! [`LeaderTransport`](ptswarm_transport::LeaderTransport)), so the plant, leader and follower
//! loops of `ptswarm-runtime` run unchanged over it (`ptswarm launch --transport uds`), with the
//! same payloads ([`ptswarm_msgs`], sent as their raw `#[repr(C)]` bytes, see [`wire`](crate)),
//! the same lock-step protocol and the same filtering: a receiver drops and counts samples of
//! another run, of an older tick, with non-finite values, an unknown layout or the wrong sender
//! ([`DropCounters`](ptswarm_transport::DropCounters)). Because every process binds its own
//! socket, "the wrong sender" is checked against the kernel's word: a sample must claim the
//! origin whose socket path `recvfrom(2)` reports.
//!
//! # How it maps onto sockets
//!
//! * One `SOCK_DGRAM` socket per process, bound at `<base>/<run-id>/<role>.sock`
//!   ([`paths`]); everything for the process arrives there, and it sends with `sendto(2)`
//!   from it. A send is also the wake-up: there is no separate event.
//! * Waiting ([`WaitStrategy`](ptswarm_transport::WaitStrategy)): `spin` and `yield` poll
//!   with `recvfrom(MSG_DONTWAIT)`; `block` sleeps in `ppoll(2)` (ns timeout, in slices of
//!   10 ms so the shutdown flag and liveness are seen); `hybrid` yields, then blocks.
//! * Liveness: every process holds `flock(LOCK_EX)` on `<role>.lock` for its life; the kernel
//!   drops the lock when the process dies, even by SIGKILL. `plant_alive` probes the plant's
//!   lock; the plant's `dead_peers` probes every lock file of the run (see [`paths`]).
//! * Cleanup: each endpoint removes its socket and lock file when dropped and the run
//!   directory when it is the last; [`cleanup_stale_runs`] / [`cleanup_run`] remove what killed
//!   processes left, [`run_resources`] lists what remains.
//! * Telemetry goes to `<run-dir>/telemetry.sock` when a monitor has bound it, and is dropped
//!   otherwise.
//!
//! # One tick, two processes side by side
//!
//! ```no_run
//! use std::time::{Duration, Instant};
//! use ptswarm_msgs::{run_tag, CmdMsg, ShareMsg, StateMsg};
//! use ptswarm_transport::{FollowerTransport, PlantTransport, WaitStrategy};
//! use ptswarm_uds::{UdsFollower, UdsPlant};
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! // process 1: the plant of a swarm with one follower
//! let mut plant = UdsPlant::new("demo", 1, WaitStrategy::Block)?;
//! plant.publish_state(0, &StateMsg { run_tag: run_tag("demo"), tick: 0, ..Default::default() })?;
//! let (mut pending, mut cmds) = (vec![true], vec![CmdMsg::default()]);
//! plant.collect_cmds(0, &mut pending, &mut cmds, Instant::now() + Duration::from_secs(1))?;
//!
//! // process 2: follower 0, whose only in-neighbour is the leader
//! let mut follower = UdsFollower::new("demo", 0, &[None], &[], 1, WaitStrategy::Block)?;
//! let deadline = Instant::now() + Duration::from_secs(1);
//! let state = follower.recv_state(0, deadline)?;
//! let (mut pending, mut shares) = (vec![true], vec![ShareMsg::default()]);
//! follower.collect_shares(state.tick, &mut pending, &mut shares, deadline)?;
//! follower.publish_cmd(&CmdMsg { run_tag: run_tag("demo"), tick: state.tick, ..Default::default() })?;
//! # Ok(())
//! # }
//! ```
//!
//! # Layout
//!
//! | module | role |
//! |---|---|
//! | [`paths`] | run directory, file names, lock-file liveness, stale-file cleanup |
//! | `socket` | the bound datagram socket, sends that never block for long, the wait strategies |
//! | `wire` | raw-bytes encoding of the payloads and the receiver's checks |
//! | [`plant`], [`follower`], [`leader`] | the endpoints of the three roles |
//! | [`pingpong`] | the raw round trip over this transport (the UDS floor) |
//!
//! # Errors
//!
//! The endpoints return the transport-neutral errors of `ptswarm-transport`: a failure to
//! create the run directory or the lock file is `TransportError::Node`, to create or bind the
//! socket `TransportError::Port`, to send `TransportError::Send`, a path that does not fit
//! `sockaddr_un` `TransportError::InvalidArgument`.
#![warn(missing_docs)]

mod endpoint;
pub mod follower;
pub mod leader;
pub mod paths;
pub mod pingpong;
pub mod plant;
mod socket;
mod wire;

pub use follower::UdsFollower;
pub use leader::UdsLeader;
pub use paths::{base_dir, cleanup_run, cleanup_stale_runs, run_dir, run_resources};
pub use pingpong::{uds_ping_pong_client, uds_ping_pong_server};
pub use plant::UdsPlant;
pub use socket::SEND_BLOCK_BUDGET;
