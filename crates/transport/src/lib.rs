//! The lock-step message transport of a ptswarm run, over iceoryx2 shared memory.
//!
//! The transport moves whole messages ([`ptswarm_msgs`]) between the three process roles and
//! nothing else: it knows ticks, run tags and senders so that it can drop what does not belong
//! to the tick being collected, but it knows no control law. The runtime talks to it only through
//! the traits [`PlantTransport`], [`FollowerTransport`] and [`LeaderTransport`], so another
//! transport (a Unix socket, a direct in-process call) can implement the same traits.
//!
//! # Layout
//!
//! | module | role |
//! |---|---|
//! | [`settings`] | the one function that derives every service's settings from the swarm size |
//! | `wait` | the four [`WaitStrategy`]s over subscribers and a wake-up listener |
//! | [`plant`], [`follower`], [`leader`] | the iceoryx2 endpoints of the three roles |
//! | [`telemetry`] | a read-only telemetry endpoint for monitors |
//! | [`resources`] | node liveness, stale-resource cleanup, what a run left behind |
//! | [`pingpong`] | the raw round-trip benchmark (the latency floor) |
//!
//! # One tick, two processes side by side
//!
//! ```no_run
//! use std::time::{Duration, Instant};
//! use ptswarm_msgs::{run_tag, CmdMsg, ShareMsg, StateMsg, LEADER_INDEX};
//! use ptswarm_transport::*;
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! // process 1: the plant of a swarm with one follower
//! let mut plant = IceoryxPlant::new("demo", 1, WaitStrategy::Block)?;
//! plant.publish_state(0, &StateMsg { run_tag: run_tag("demo"), tick: 0, ..Default::default() })?;
//! let (mut pending, mut cmds) = (vec![true], vec![CmdMsg::default()]);
//! plant.collect_cmds(0, &mut pending, &mut cmds, Instant::now() + Duration::from_secs(1))?;
//!
//! // process 2: follower 0, whose only in-neighbour is the leader
//! let mut follower = IceoryxFollower::new("demo", 0, &[None], &[], 1, WaitStrategy::Block)?;
//! let deadline = Instant::now() + Duration::from_secs(1);
//! let state = follower.recv_state(0, deadline)?;
//! let (mut pending, mut shares) = (vec![true], vec![ShareMsg::default()]);
//! follower.collect_shares(state.tick, &mut pending, &mut shares, deadline)?;
//! follower.publish_cmd(&CmdMsg { run_tag: run_tag("demo"), tick: state.tick, ..Default::default() })?;
//! # Ok(())
//! # }
//! ```
//!
//! # Choosing a wait strategy
//!
//! Measured on the 2-core development host (release build, other builds running beside it, so
//! read the tails as an upper bound). Raw round trip between two processes,
//! `examples/pingpong.rs`, 20 000 round trips:
//!
//! | strategy | p50 µs | p99 µs |
//! |---|---:|---:|
//! | `spin` | 1.4 | 1.7 |
//! | `yield` | 2.3 | 3.0 |
//! | `block` | 8.4 | 14.6 |
//! | `hybrid:50` | 2.3 | 3.1 |
//!
//! Lock-step round (states out → all commands in) with plant, leader and N follower processes
//! in a chain, `examples/lockstep.rs`, 5000 ticks; p50 / p99 µs and CPU µs per tick:
//!
//! | strategy | N = 2 | N = 4 | N = 8 |
//! |---|---|---|---|
//! | `spin` | — | 44 000 / 106 000 (50 ticks) | — |
//! | `yield` | 6.4 / 18 (27 cpu) | 15.6 / 283 (103 cpu) | 110 / 1198 (276 cpu) |
//! | `block` | 86 / 230 (92 cpu) | 52.6 / 199 (75 cpu) | 183 / 1708 (327 cpu) |
//! | `hybrid:50` | 7.9 / 30 (28 cpu) | 27.3 / 93 (45 cpu) | 41.7 / 237 (126 cpu) |
//! | `hybrid:200` | 8.4 / 20 (29 cpu) | 27.9 / 121 (47 cpu) | 39.1 / 149 (113 cpu) |
//!
//! `spin` wins a two-process ping-pong and is unusable as soon as a run has more processes than
//! cores (the scheduler time-slices the spinners: tens of ms per tick, minutes to start). `block`
//! pays a kernel wake-up per hop. `hybrid` with a 50-200 µs yield phase has the best p99 and the
//! least CPU per tick once N + 2 > cores, so [`WaitStrategy::default`] is `hybrid:50`.
//!
//! # Start-up and late joiners
//!
//! No start-up barrier is needed: every publish-subscribe service keeps a history of one sample,
//! and a sender that waits (the plant in `collect_cmds`, a follower in `collect_shares`, the
//! leader in `recv_clock`) re-delivers its last sample to subscribers that appeared since, and
//! wakes them, every 2 ms. A follower restarted mid-run therefore receives the current state as
//! soon as it subscribes. Constructing the endpoints of a 64-follower run takes 0.2-2 s on the
//! development host: give tick 0 a start-up timeout, not the tick timeout.
//!
//! # Threads
#![warn(missing_docs)]

use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::{Duration, Instant};

use ptswarm_msgs::{ClockMsg, CmdMsg, RunIdError, ShareMsg, StateMsg, TelemetryMsg};

pub mod follower;
pub mod leader;
pub mod pingpong;
pub mod plant;
pub mod resources;
pub mod settings;
pub mod telemetry;
mod wait;

mod endpoint;

pub use follower::{check_neighbours, IceoryxFollower};
pub use leader::IceoryxLeader;
pub use pingpong::{ping_pong_client, ping_pong_server};
pub use plant::IceoryxPlant;
pub use resources::{cleanup_stale_nodes, run_resources};
pub use settings::{EventSettings, PubSubSettings, SwarmServiceSettings};
pub use telemetry::IceoryxTelemetryReader;

/// How a process waits for the messages of a tick.
///
/// See the [crate docs](crate#choosing-a-wait-strategy) for measurements: `Spin` has the lowest
/// round trip but burns a core per waiting process, which a swarm of N+2 processes on 2 cores
/// cannot afford; `Block` costs a kernel wake-up per hop; `Hybrid` yields for a bounded time and
/// then blocks, and is the default.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum WaitStrategy {
    /// Busy-poll the subscribers.
    Spin,
    /// Poll the subscribers, calling `std::thread::yield_now()` between polls.
    Yield,
    /// Block on the process's wake-up listener until a sender notifies it (or the deadline).
    Block,
    /// Poll with yields for up to `spin`, then block as [`WaitStrategy::Block`].
    Hybrid {
        /// How long to poll before blocking.
        spin: Duration,
    },
}

impl WaitStrategy {
    /// The default yield phase of [`WaitStrategy::Hybrid`] when parsed from `"hybrid"`.
    pub const DEFAULT_HYBRID_SPIN: Duration = Duration::from_micros(50);
}

impl Default for WaitStrategy {
    /// `Hybrid { spin: 50 µs }`: chosen by measurement, see the
    /// [crate docs](crate#choosing-a-wait-strategy).
    fn default() -> Self {
        WaitStrategy::Hybrid {
            spin: Self::DEFAULT_HYBRID_SPIN,
        }
    }
}

impl core::fmt::Display for WaitStrategy {
    /// `spin`, `yield`, `block` or `hybrid:<µs>` (the form [`str::parse`] accepts).
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            WaitStrategy::Spin => f.write_str("spin"),
            WaitStrategy::Yield => f.write_str("yield"),
            WaitStrategy::Block => f.write_str("block"),
            WaitStrategy::Hybrid { spin } => write!(f, "hybrid:{}", spin.as_micros()),
        }
    }
}

/// A text that is not a [`WaitStrategy`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "unknown wait strategy {0:?}: expected spin, yield, block, hybrid or hybrid:<microseconds>"
)]
pub struct ParseWaitStrategyError(pub String);

impl core::str::FromStr for WaitStrategy {
    type Err = ParseWaitStrategyError;

    /// Parses `spin`, `yield`, `block`, `hybrid` (50 µs) or `hybrid:<µs>`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "spin" => Ok(WaitStrategy::Spin),
            "yield" => Ok(WaitStrategy::Yield),
            "block" => Ok(WaitStrategy::Block),
            "hybrid" => Ok(WaitStrategy::default()),
            _ => s
                .strip_prefix("hybrid:")
                .and_then(|us| us.parse::<u64>().ok())
                .map(|us| WaitStrategy::Hybrid {
                    spin: Duration::from_micros(us),
                })
                .ok_or_else(|| ParseWaitStrategyError(s.to_owned())),
        }
    }
}

/// Samples a receiver dropped, by reason. Counted since the endpoint was created.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DropCounters {
    /// `run_tag` of another run.
    pub foreign_run: u64,
    /// Tick older than the one being collected (or superseded by a newer sample).
    pub stale_tick: u64,
    /// Tick newer than any tick the receiver can use (commands from the future, overflowing
    /// hold queues, states and shares beyond the run's last tick, see
    /// [`IceoryxFollower::set_last_tick`]).
    pub future_tick: u64,
    /// A non-finite `f64` field.
    pub non_finite: u64,
    /// An unknown `layout_version`.
    pub bad_layout: u64,
    /// `vehicle` / `sender` does not match the service it arrived on.
    pub wrong_sender: u64,
}

impl DropCounters {
    /// Sum of all counters.
    pub fn total(&self) -> u64 {
        self.foreign_run
            + self.stale_tick
            + self.future_tick
            + self.non_finite
            + self.bad_layout
            + self.wrong_sender
    }
}

/// Why a wait for messages ended without them.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RecvError {
    /// The deadline passed; partial results stay in the caller's buffers.
    #[error("timed out")]
    Timeout,
    /// A peer this endpoint depends on is gone (node dead or removed); carries its node name.
    #[error("peer {0} is lost")]
    PeerLost(String),
    /// The shutdown flag was raised.
    #[error("shutdown requested")]
    Shutdown,
    /// iceoryx2 failed, or the call was malformed.
    #[error("transport failure: {0}")]
    Transport(String),
}

/// A failure to set up an endpoint or to send.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TransportError {
    /// The run id does not match `[A-Za-z0-9_-]{1,48}`.
    #[error("invalid run id: {0}")]
    InvalidRunId(#[from] RunIdError),
    /// An argument is out of range (index, neighbour list, swarm size).
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
    /// The iceoryx2 node could not be created.
    #[error("failed to create iceoryx2 node {name}: {reason}")]
    Node {
        /// Node name.
        name: String,
        /// iceoryx2's error.
        reason: String,
    },
    /// A service could not be opened or created (for instance because it exists with other
    /// settings, or a different payload type).
    #[error("failed to open or create service {name}: {reason}")]
    Service {
        /// Service name.
        name: String,
        /// iceoryx2's error.
        reason: String,
    },
    /// A publisher, subscriber, notifier or listener could not be created.
    #[error("failed to create a port on service {name}: {reason}")]
    Port {
        /// Service name.
        name: String,
        /// iceoryx2's error.
        reason: String,
    },
    /// A sample could not be sent.
    #[error("failed to send on service {name}: {reason}")]
    Send {
        /// Service name.
        name: String,
        /// iceoryx2's error.
        reason: String,
    },
    /// A wake-up could not be delivered.
    #[error("failed to notify {name}: {reason}")]
    Notify {
        /// Event service name.
        name: String,
        /// iceoryx2's error.
        reason: String,
    },
    /// Nodes or services could not be listed.
    #[error("failed to list iceoryx2 resources: {0}")]
    List(String),
}

/// The plant's side of the lock-step: publishes states and the clock, collects commands.
pub trait PlantTransport {
    /// Publishes the clock of a tick to the leader and wakes it.
    fn publish_clock(&mut self, msg: &ClockMsg) -> Result<(), TransportError>;
    /// Publishes the state of `vehicle` and wakes its follower.
    fn publish_state(&mut self, vehicle: usize, msg: &StateMsg) -> Result<(), TransportError>;
    /// Waits until `cmd[tick]` of every vehicle with `pending[i] == true` is in `out[i]`
    /// (setting `pending[i] = false` as each arrives), or until `deadline`.
    ///
    /// Returns `Ok(())` when all arrived and `Err(Timeout)` at the deadline (partial results
    /// stay in `out`/`pending`). Drops and counts samples of another run, older or newer ticks,
    /// the wrong vehicle, a bad layout or non-finite values. Sets
    /// `out[i].stamps[stamp::CMD_RECEIVED]` to [`now_ns`] when command *i* is taken.
    fn collect_cmds(
        &mut self,
        tick: u64,
        pending: &mut [bool],
        out: &mut [CmdMsg],
        deadline: Instant,
    ) -> Result<(), RecvError>;
    /// Publishes a telemetry snapshot (no wake-up: telemetry readers poll).
    fn publish_telemetry(&mut self, msg: &TelemetryMsg) -> Result<(), TransportError>;
    /// Node names of this run's followers and leader that are gone: reported `Dead` by
    /// iceoryx2 (file-lock liveness, survives SIGKILL), or seen alive by an earlier call and now
    /// absent (another process already cleaned them up, or the peer exited). Removes the stale
    /// resources of the dead ones. Each loss is reported once; a restarted peer is watched
    /// afresh. [`ServiceNames::role_of_node`](ptswarm_msgs::ServiceNames::role_of_node) maps a
    /// name back to its role.
    ///
    /// It lists every node of the host (about 0.1-1 ms): call it when a wait times out, not on
    /// every tick. To detect a death within a tick, collect in slices:
    /// `collect_cmds(k, .., min(tick_deadline, now + 50 ms))`, and on `Timeout` before the tick
    /// deadline, call `dead_peers`, clear the lost vehicles' `pending` flags and collect again.
    fn dead_peers(&mut self) -> Vec<String>;
    /// Samples dropped so far.
    fn drops(&self) -> DropCounters;
    /// Makes every wait return `Err(Shutdown)` soon after `flag` becomes true.
    fn set_shutdown_flag(&mut self, flag: Arc<AtomicBool>);
}

/// A follower's side of the lock-step.
pub trait FollowerTransport {
    /// Waits for the newest state of this vehicle with `tick >= tick_at_least`.
    fn recv_state(&mut self, tick_at_least: u64, deadline: Instant) -> Result<StateMsg, RecvError>;
    /// Publishes this follower's share and wakes each out-neighbour.
    fn publish_share(&mut self, msg: &ShareMsg) -> Result<(), TransportError>;
    /// Waits for `share[tick]` from each in-neighbour slot with `pending[j] == true` (slot order
    /// = the in-neighbour list given at construction, the leader being a slot too). Samples of
    /// a future tick are kept for a later call, stale ones dropped and counted.
    fn collect_shares(
        &mut self,
        tick: u64,
        pending: &mut [bool],
        out: &mut [ShareMsg],
        deadline: Instant,
    ) -> Result<(), RecvError>;
    /// Publishes this vehicle's command and wakes the plant.
    fn publish_cmd(&mut self, msg: &CmdMsg) -> Result<(), TransportError>;
    /// True while the plant's iceoryx2 node is alive. Lists every node of the host.
    fn plant_alive(&mut self) -> bool;
    /// Samples dropped so far.
    fn drops(&self) -> DropCounters;
    /// Makes every wait return `Err(Shutdown)` soon after `flag` becomes true.
    fn set_shutdown_flag(&mut self, flag: Arc<AtomicBool>);
}

/// The leader's side of the lock-step.
pub trait LeaderTransport {
    /// Waits for the newest clock sample with `tick >= tick_at_least`.
    fn recv_clock(&mut self, tick_at_least: u64, deadline: Instant) -> Result<ClockMsg, RecvError>;
    /// Publishes the leader's share and wakes each out-neighbour.
    fn publish_share(&mut self, msg: &ShareMsg) -> Result<(), TransportError>;
    /// True while the plant's iceoryx2 node is alive. Lists every node of the host.
    fn plant_alive(&mut self) -> bool;
    /// Samples dropped so far.
    fn drops(&self) -> DropCounters;
    /// Makes every wait return `Err(Shutdown)` soon after `flag` becomes true.
    fn set_shutdown_flag(&mut self, flag: Arc<AtomicBool>);
}

/// `CLOCK_MONOTONIC` in nanoseconds: the one clock every process of a host stamps with.
pub fn now_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    debug_assert_eq!(rc, 0);
    (ts.tv_sec as u64) * 1_000_000_000 + ts.tv_nsec as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wait_strategy_parse_round_trips_works() {
        for sut in [
            WaitStrategy::Spin,
            WaitStrategy::Yield,
            WaitStrategy::Block,
            WaitStrategy::Hybrid {
                spin: Duration::from_micros(20),
            },
        ] {
            assert_eq!(sut.to_string().parse::<WaitStrategy>(), Ok(sut));
        }
        assert_eq!(
            "hybrid".parse::<WaitStrategy>(),
            Ok(WaitStrategy::default())
        );
        assert!("fast".parse::<WaitStrategy>().is_err());
        assert!("hybrid:x".parse::<WaitStrategy>().is_err());
    }

    #[test]
    fn drop_counters_total_works() {
        let sut = DropCounters {
            foreign_run: 1,
            stale_tick: 2,
            future_tick: 3,
            non_finite: 4,
            bad_layout: 5,
            wrong_sender: 6,
        };
        assert_eq!(sut.total(), 21);
        assert_eq!(DropCounters::default().total(), 0);
    }

    #[test]
    fn now_ns_is_monotonic_works() {
        let a = now_ns();
        std::thread::sleep(Duration::from_millis(2));
        let b = now_ns();
        assert!(b - a >= 2_000_000, "{a} {b}");
    }
}
