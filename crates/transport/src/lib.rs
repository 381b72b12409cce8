//! The lock-step message transport of a ptswarm run, independent of any backend.
//!
//! The transport moves whole messages ([`ptswarm_msgs`]) between the three process roles and
//! nothing else: it knows ticks, run tags and senders so that it can drop what does not belong
//! to the tick being collected, but it knows no control law. The runtime talks to it only
//! through the traits [`PlantTransport`], [`FollowerTransport`] and [`LeaderTransport`].
//!
//! The protocol is written once, here ([`Plant`], [`Follower`], [`Leader`],
//! [`TelemetryReader`], [`pingpong`]), generic over a narrow [`Backend`] interface (see
//! [`backend`] for its shape and why). A backend only moves bytes and wakes processes:
//!
//! | backend | crate | what it is |
//! |---|---|---|
//! | iceoryx2 shared memory | `ptswarm-transport-iceoryx2` | the product: zero-copy, one service per channel |
//! | Unix datagram sockets | `ptswarm-transport-uds` | the baseline a user would otherwise build |
//! | in-process | [`inproc`] (here) | threads of one process: fast, deterministic unit tests |
//!
//! `ptswarm-transports` maps `--transport` to these endpoints; the [`conformance_suite!`]
//! runs the same tests against every backend.
//!
//! # Layout
//!
//! | module | role |
//! |---|---|
//! | [`backend`] | the interface a backend implements: channels, ports, wake-ups, liveness |
//! | `protocol` | checks and drop reasons, outbox / inbox, plant liveness, the plant's peer watch |
//! | `wait` | the [`WaitStrategy`]s and the one wait loop |
//! | [`plant`], [`follower`], [`leader`], [`telemetry`] | the endpoints of the roles |
//! | [`pingpong`] | the raw round-trip benchmark (the latency floor) |
//! | [`inproc`] | the in-process backend, with hooks to kill or hang a peer |
//! | [`conformance`] | the tests every backend must pass |
//!
//! # One tick over the in-process backend
//!
//! Every endpoint is `Plant::<B>::new(...)` etc. for a backend `B`; over [`inproc::InProcess`]
//! the "processes" are threads (or, as here, one thread) of the test:
//!
//! ```
//! use std::time::{Duration, Instant};
//! use ptswarm_msgs::{run_tag, CmdMsg, ShareMsg, StateMsg, LEADER_INDEX};
//! use ptswarm_transport::inproc::InProcess;
//! use ptswarm_transport::*;
//! let run = "doc-one-tick";
//! let deadline = || Instant::now() + Duration::from_secs(1);
//! let mut plant = Plant::<InProcess>::new(run, 1, WaitStrategy::Block).unwrap();
//! let mut leader = Leader::<InProcess>::new(run, &[0], 1, WaitStrategy::Block).unwrap();
//! let mut follower = Follower::<InProcess>::new(run, 0, &[None], &[], 1, WaitStrategy::Block).unwrap();
//! let tag = run_tag(run);
//! plant.publish_state(0, &StateMsg { run_tag: tag, tick: 0, ..Default::default() }).unwrap();
//! leader.publish_share(&ShareMsg { run_tag: tag, sender: LEADER_INDEX, ..Default::default() }).unwrap();
//! let state = follower.recv_state(0, deadline()).unwrap();
//! let (mut pending, mut shares) = (vec![true], vec![ShareMsg::default()]);
//! follower.collect_shares(state.tick, &mut pending, &mut shares, deadline()).unwrap();
//! follower.publish_cmd(&CmdMsg { run_tag: tag, tick: state.tick, ..Default::default() }).unwrap();
//! let (mut pending, mut cmds) = (vec![true], vec![CmdMsg::default()]);
//! plant.collect_cmds(0, &mut pending, &mut cmds, deadline()).unwrap();
//! assert_eq!(cmds[0].tick, 0);
//! // A peer can be made to look dead (SIGKILLed) or silent (hung):
//! ptswarm_transport::inproc::kill(run, ptswarm_msgs::Role::Leader);
//! assert_eq!(plant.dead_peers(), vec![ptswarm_msgs::Role::Leader]);
//! ```
//!
//! # Choosing a wait strategy
//!
//! `yield` polls and hands the core over between polls: in lock-step every hop is a poll
//! away, and `sched_yield` hands a shared core to the next process for less than a kernel
//! wake-up costs, so it is the fastest lock-step wait even with many processes per core.
//! `hybrid:<µs>` ([`WaitStrategy::default`]) yields for that long and then sleeps on the
//! process's wake-up, so an idle or paced run costs almost no CPU; `block` pays a kernel
//! wake-up on every hop; `spin` is the floor of a two-process ping-pong and unusable once a
//! run has more processes than cores. `timed` is for paced runs (the CLI gives it the run's
//! period): every process sleeps between ticks without waiting for a sender's wake-up and
//! polls from just before its input is due, so the chain of kernel wake-ups of a paced round
//! (state, share, command) becomes a chain of polls. The CLI staggers it by depth
//! ([`WaitStrategy::for_depth`]): a follower further from the leader wakes later, so the
//! processes of one CPU queue for it in the order the tick's data flows. In lock-step it
//! behaves as a `hybrid` with a [`TIMED_POLL_WINDOW`] yield phase.
//! [`WaitStrategy::adaptive`] (the CLI's `--wait auto`, its default) picks one from the
//! pacing, the number of processes per core and whether SCHED_FIFO is permitted: `yield` in
//! lock-step, `block` for a lock-step swarm of more than
//! [`LARGE_LOCKSTEP_PROCESSES_PER_CORE`] per core under SCHED_FIFO (most of its yields would
//! hand the core to a follower whose input is not there yet), `timed` for a small paced
//! swarm, `block` for a larger one (whose polls would crowd the cores the late processes
//! need).
//! Figures: `ptswarm bench` (its report says when and where it ran); this crate quotes none.
//!
//! # Start-up and late joiners
//!
//! No start-up barrier is needed: a sender that waits (the plant in `collect_cmds`, a
//! follower in `collect_shares`, the leader in `recv_clock`) asks its backend every 2 ms to
//! re-deliver its last sample to readers that appeared since, and wakes them
//! ([`backend::Publish::refresh`]). A follower restarted mid-run therefore receives the
//! current state as soon as it connects. Give tick 0 a start-up timeout, not the tick timeout.
#![warn(missing_docs)]

use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Instant;

use ptswarm_msgs::{ClockMsg, CmdMsg, Role, ShareMsg, StateMsg, TelemetryMsg};

pub mod backend;
pub mod conformance;
mod error;
pub mod follower;
pub mod inproc;
pub mod leader;
pub mod pingpong;
pub mod plant;
mod protocol;
pub mod sched;
pub mod telemetry;
mod wait;

pub use crate::backend::{Backend, BackendNode, Channel, Liveness, Sender, Swarm};
pub use crate::error::{ArgumentError, BackendError, Operation, RecvError, TransportError};
pub use crate::protocol::{check, trust, DropReason, Trust};
pub use follower::{Follower, HELD_PER_SLOT};
pub use leader::Leader;
pub use plant::Plant;
pub use ptswarm_msgs::Message;
pub use telemetry::{TelemetryReader, TelemetrySource, TELEMETRY_READER};
pub use wait::{
    ParseWaitStrategyError, WaitStrategy, BLOCK_SLICE, DEPTH_STAGGER,
    LARGE_LOCKSTEP_PROCESSES_PER_CORE, LIVENESS_PERIOD, ON_TIME_STREAK, PHASE_WINDOW,
    REFRESH_PERIOD, SMALL_SWARM_PROCESSES_PER_CORE, TIMED_POLL_WINDOW,
};

/// Samples a receiver dropped, by reason. Counted since the endpoint was created.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DropCounters {
    /// `run_tag` of another run.
    pub foreign_run: u64,
    /// Tick older than the one being collected (or superseded by a newer sample).
    pub stale_tick: u64,
    /// Tick beyond the receiver's window (a command of a later tick, a state or clock more
    /// than one tick ahead and no re-synchronisation, a share ahead by more than one tick,
    /// overflowing hold queues, states and shares beyond the run's last tick: see
    /// [`check`] and [`FollowerTransport::set_last_tick`]).
    pub future_tick: u64,
    /// A non-finite `f64` field.
    pub non_finite: u64,
    /// An unknown `layout_version` (or bytes that are no payload of the channel).
    pub bad_layout: u64,
    /// The payload's `vehicle` / `sender` field does not match the channel.
    pub wrong_sender: u64,
    /// Valid in every field, but the link proves it does not come from the channel's writer
    /// (another role's publisher or none of the run's: a forged sample).
    pub untrusted_publisher: u64,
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
            + self.untrusted_publisher
    }
}

/// The plant's side of the lock-step: publishes states and the clock, collects commands.
pub trait PlantTransport {
    /// Publishes the clock of a tick to the leader and wakes it (with the backend's group
    /// wake-up: together with the followers, after the last follower's state or when the
    /// plant starts to wait; so publish the clock before the states).
    fn publish_clock(&mut self, msg: &ClockMsg) -> Result<(), TransportError>;
    /// Publishes the state of `vehicle` and wakes its follower.
    fn publish_state(&mut self, vehicle: usize, msg: &StateMsg) -> Result<(), TransportError>;
    /// Waits until `cmd[tick]` of every vehicle with `pending[i] == true` is in `out[i]`
    /// (setting `pending[i] = false` as each arrives), or until `deadline`.
    ///
    /// Returns `Ok(())` when all arrived and `Err(Timeout)` at the deadline (partial results
    /// stay in `out`/`pending`). Drops and counts samples of another run, older or newer ticks,
    /// the wrong vehicle, a bad layout, non-finite values, or not from follower *i*'s
    /// publisher (`untrusted_publisher`). Sets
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
    /// Publishes a telemetry snapshot written in place by `fill` (starting from all zeros):
    /// zero-copy over iceoryx2 (the sample is loaned from shared memory).
    fn publish_telemetry_with(
        &mut self,
        fill: &mut dyn FnMut(&mut TelemetryMsg),
    ) -> Result<(), TransportError>;
    /// The followers and the leader of this run that are gone: reported dead by the backend
    /// (a lock the kernel released, survives SIGKILL), or seen alive by an earlier call and now
    /// absent (another process already cleaned them up, or the peer exited). Removes the
    /// resources of the dead ones. Each loss is reported once; a restarted peer is watched
    /// afresh. Sorted.
    ///
    /// It may list every node of the host (about 0.1-1 ms over iceoryx2): call it when a wait
    /// times out, not on every tick. To detect a death within a tick, collect in slices:
    /// `collect_cmds(k, .., min(tick_deadline, now + 50 ms))`, and on `Timeout` before the tick
    /// deadline, call `dead_peers`, clear the lost vehicles' `pending` flags and collect again.
    fn dead_peers(&mut self) -> Vec<Role>;
    /// Samples dropped so far.
    fn drops(&self) -> DropCounters;
    /// Makes every wait return `Err(Shutdown)` soon after `flag` becomes true.
    fn set_shutdown_flag(&mut self, flag: Arc<AtomicBool>);
}

/// A follower's side of the lock-step.
pub trait FollowerTransport {
    /// Waits for the newest state of this vehicle of tick `tick_at_least` or `tick_at_least +
    /// 1`, from the plant's publisher. A later tick is taken only to re-synchronise: as this
    /// endpoint's first state (start-up, `--rejoin`: any tick), the END state, or a state
    /// flagged `REJOIN_ALLOWED` (this follower was declared lost and the plant went on);
    /// otherwise it is dropped as `future_tick` (see [`check`]).
    fn recv_state(&mut self, tick_at_least: u64, deadline: Instant) -> Result<StateMsg, RecvError>;
    /// Publishes this follower's share and wakes each out-neighbour.
    fn publish_share(&mut self, msg: &ShareMsg) -> Result<(), TransportError>;
    /// Waits for `share[tick]` from each in-neighbour slot with `pending[j] == true` (slot order
    /// = the in-neighbour list given at construction, the leader being a slot too), from that
    /// in-neighbour's publisher. Samples of `tick + 1` are kept for the next call; stale ones,
    /// later ones and other publishers' are dropped and counted.
    fn collect_shares(
        &mut self,
        tick: u64,
        pending: &mut [bool],
        out: &mut [ShareMsg],
        deadline: Instant,
    ) -> Result<(), RecvError>;
    /// Publishes this vehicle's command and wakes the plant.
    fn publish_cmd(&mut self, msg: &CmdMsg) -> Result<(), TransportError>;
    /// True while the plant's process is alive (may list every node of the host).
    fn plant_alive(&mut self) -> bool;
    /// The last tick of the run (that of the plant's END state, `duration / dt`): a state or
    /// share of a later tick can only come from a foreign publisher; it is dropped and counted
    /// as `future_tick` even where a re-synchronisation would take a state ahead of the window
    /// (a first state, a `REJOIN_ALLOWED` one). Unbounded until called.
    fn set_last_tick(&mut self, last_tick: u64);
    /// Samples dropped so far.
    fn drops(&self) -> DropCounters;
    /// Makes every wait return `Err(Shutdown)` soon after `flag` becomes true.
    fn set_shutdown_flag(&mut self, flag: Arc<AtomicBool>);
}

/// The leader's side of the lock-step.
pub trait LeaderTransport {
    /// Waits for the newest clock sample of tick `tick_at_least` or `tick_at_least + 1`, from
    /// the plant's publisher. A later tick is taken only as this endpoint's first clock, as
    /// the END clock (`u64::MAX`), or when the plant's clock is seen beyond the window a
    /// second time, at the same tick (a re-offer: the plant waits there for this share) or a
    /// later one (the plant went on while this leader lagged); the first such sample is
    /// dropped as `future_tick`.
    fn recv_clock(&mut self, tick_at_least: u64, deadline: Instant) -> Result<ClockMsg, RecvError>;
    /// Publishes the leader's share and wakes each out-neighbour.
    fn publish_share(&mut self, msg: &ShareMsg) -> Result<(), TransportError>;
    /// True while the plant's process is alive (may list every node of the host).
    fn plant_alive(&mut self) -> bool;
    /// Samples dropped so far.
    fn drops(&self) -> DropCounters;
    /// Makes every wait return `Err(Shutdown)` soon after `flag` becomes true.
    fn set_shutdown_flag(&mut self, flag: Arc<AtomicBool>);
}

/// `CLOCK_MONOTONIC` in nanoseconds: the one clock every process of a host stamps with.
pub fn now_ns() -> u64 {
    let ts = rustix::time::clock_gettime(rustix::time::ClockId::Monotonic);
    (ts.tv_sec as u64) * 1_000_000_000 + ts.tv_nsec as u64
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn wait_strategy_parse_round_trips_works() {
        for sut in [
            WaitStrategy::Spin,
            WaitStrategy::Yield,
            WaitStrategy::Block,
            WaitStrategy::Hybrid {
                spin: Duration::from_micros(20),
            },
            WaitStrategy::Timed {
                lead: Duration::from_micros(80),
                period: None,
            },
            WaitStrategy::Timed {
                lead: Duration::from_micros(80),
                period: Some(Duration::from_millis(1)),
            },
        ] {
            assert_eq!(sut.to_string().parse::<WaitStrategy>(), Ok(sut));
        }
        assert_eq!(
            "hybrid".parse::<WaitStrategy>(),
            Ok(WaitStrategy::default())
        );
        assert_eq!(
            "timed"
                .parse::<WaitStrategy>()
                .map(|w| w.with_period(Some(Duration::from_millis(2)))),
            Ok(WaitStrategy::Timed {
                lead: WaitStrategy::DEFAULT_TIMED_LEAD,
                period: Some(Duration::from_millis(2)),
            })
        );
        assert_eq!(
            WaitStrategy::Block.with_period(Some(Duration::from_millis(1))),
            WaitStrategy::Block
        );
        assert!("timed:x".parse::<WaitStrategy>().is_err());
        assert!("timed:50@0".parse::<WaitStrategy>().is_err());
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
            untrusted_publisher: 7,
        };
        assert_eq!(sut.total(), 28);
        assert_eq!(DropCounters::default().total(), 0);
        let mut counted = DropCounters::default();
        for reason in [
            DropReason::ForeignRun,
            DropReason::StaleTick,
            DropReason::FutureTick,
            DropReason::NonFinite,
            DropReason::BadLayout,
            DropReason::WrongSender,
            DropReason::UntrustedPublisher,
        ] {
            counted.count(reason);
        }
        assert_eq!(counted.total(), 7);
        assert_eq!(counted.untrusted_publisher, 1);
    }

    #[test]
    fn now_ns_is_monotonic_works() {
        let a = now_ns();
        std::thread::sleep(Duration::from_millis(2));
        let b = now_ns();
        assert!(b - a >= 2_000_000, "{a} {b}");
    }

    #[test]
    fn check_order_works() {
        use ptswarm_msgs::{ShareMsg, LEADER_INDEX};
        let ch = Channel::Share(None);
        let ok = ShareMsg {
            run_tag: 7,
            sender: LEADER_INDEX,
            ..ShareMsg::default()
        };
        assert_eq!(check(&ok, 7, ch), Ok(()));
        assert_eq!(check(&ok, 8, ch), Err(DropReason::ForeignRun));
        let claims_other = ShareMsg { sender: 3, ..ok };
        assert_eq!(check(&claims_other, 7, ch), Err(DropReason::WrongSender));
        let bad = ShareMsg {
            layout_version: 99,
            ..claims_other
        };
        assert_eq!(check(&bad, 8, ch), Err(DropReason::BadLayout));
        let nan = ShareMsg {
            x1: [f64::NAN, 0.0, 0.0],
            ..ok
        };
        assert_eq!(check(&nan, 7, ch), Err(DropReason::NonFinite));
        let nan_other = ShareMsg { sender: 3, ..nan };
        assert_eq!(check(&nan_other, 7, ch), Err(DropReason::WrongSender));
    }

    #[test]
    fn trust_names_the_writer_only_works() {
        let ch = Channel::Share(None);
        assert_eq!(trust(Sender::Role(Role::Leader), ch), Trust::Writer);
        assert_eq!(trust(Sender::Unknown, ch), Trust::Unproven);
        assert_eq!(trust(Sender::Outsider, ch), Trust::Untrusted);
        assert_eq!(trust(Sender::Role(Role::Plant), ch), Trust::Untrusted);
        assert_eq!(
            trust(Sender::Role(Role::Tool("rogue")), ch),
            Trust::Untrusted
        );
        assert_eq!(
            trust(Sender::Role(Role::Plant), Channel::State(2)),
            Trust::Writer
        );
        assert_eq!(
            trust(Sender::Role(Role::Follower(1)), Channel::Cmd(2)),
            Trust::Untrusted
        );
        assert_eq!(
            trust(Sender::Role(Role::Follower(2)), Channel::Cmd(2)),
            Trust::Writer
        );
    }
}
