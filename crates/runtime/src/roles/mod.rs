//! The three process roles of a multi-process run: plant (clock, dynamics, barrier, fault
//! detection, trace), leader and follower. Each is a state machine over a transport — a struct
//! whose fields are the role's state and one method per phase of a tick — driven by a thin
//! `run_*` loop. The per-tick computation is the shared code of [`crate::core`], so the trace
//! equals that of `sim` bit for bit.
//!
//! Protocol of one tick `k`: the plant publishes `clock[k]` to the leader and `state_i[k]` to
//! every follower; each follower publishes `share_i[k]`, waits for its in-neighbours'
//! `share_j[k]`, computes, publishes `cmd_i[k]`; the plant waits for every command (or declares
//! the follower lost) and integrates.
//!
//! | role | phases of one tick |
//! |---|---|
//! | [`Plant`] | [`begin_tick`](Plant::begin_tick) (faults due, pacing) → [`publish`](Plant::publish) → [`collect`](Plant::collect) (barrier slices) → [`rejoin_window`](Plant::rejoin_window) → [`integrate`](Plant::integrate); [`finish`](Plant::finish) at the end |
//! | [`Follower`] | [`await_state`](Follower::await_state) → [`share`](Follower::share) → [`collect_shares`](Follower::collect_shares) → [`compute`](Follower::compute) → [`publish_cmd`](Follower::publish_cmd) |
//! | [`Leader`] | [`await_clock`](Leader::await_clock) → [`publish`](Leader::publish) |
//!
//! Startup and lost samples are handled by retransmission: while the plant waits, it
//! re-publishes `state[k]` every [`RETRANSMIT`]; a follower (or the leader) that already
//! answered tick `k` re-publishes its cached share and command, without recomputing.
//!
//! Every role reads time from a [`Clock`] passed in its options; the plant
//! injects faults only through the [`FaultInjector`](crate::faults::FaultInjector) it is given.

use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Duration;

use crate::clock::{Clock, SystemClock};
use crate::RunError;
pub use ptswarm_scenario::Overrun;

mod follower;
mod leader;
mod plant;
#[cfg(test)]
mod tests;

pub use crate::clock::sleep_until_ns;
pub use follower::{run_follower, Awaited, Collected, Follower, FollowerStep};
pub use leader::{run_leader, Leader};
pub use plant::{run_plant, Barrier, Plant};

/// Interval after which a waiting plant re-publishes the current tick's states.
pub const RETRANSMIT: Duration = Duration::from_millis(20);

/// Every this many ticks, a plant with lost followers waits [`REJOIN_WINDOW`] for them.
pub const REJOIN_EVERY: u64 = 100;

/// How long the plant waits for lost followers in a rejoin window.
pub const REJOIN_WINDOW: Duration = Duration::from_millis(5);

/// How often a waiting follower or leader checks that the plant is still alive.
pub const PLANT_CHECK: Duration = Duration::from_millis(100);

/// How long a follower that lost a silent leader waits, each tick, for the leader's share of
/// that tick before it goes on without it. The leader and the follower wake on the same clock;
/// a follower with no other in-neighbour to wait for looked at once, before a resumed leader
/// had published, and a late share is stale by the next tick: with the leader on the other
/// CPU the follower lost that race for hundreds to thousands of ticks (2 s of a paced run, or
/// the whole run). The wait is paid only while the leader is lost.
pub const LEADER_BACK_WAIT: Duration = Duration::from_micros(300);

/// Before the first state arrives the plant may not exist yet: wait up to this long for it.
pub const STARTUP_TIMEOUT: Duration = Duration::from_secs(30);

/// Options of the plant process.
#[derive(Debug, Clone)]
pub struct PlantOptions {
    /// Run id (service namespace).
    pub run_id: String,
    /// Paced real-time rate (ticks per second); `None` = lock-step as fast as possible.
    pub rate_hz: Option<f64>,
    /// Paced: what the plant does after a stall ([`Overrun`]).
    pub overrun: Overrun,
    /// A follower that has not answered within this time is declared hung.
    pub tick_timeout: Duration,
    /// Maximum wait for the first tick (processes starting up).
    pub startup_timeout: Duration,
    /// Set to stop the run (Ctrl-C / SIGTERM).
    pub shutdown: Arc<AtomicBool>,
    /// Extra JSON merged into `summary.json` (e.g. the launcher's process map).
    pub extra: serde_json::Value,
    /// Faults handed to the plant's injector at the start of their tick.
    pub faults: Vec<crate::faults::FaultSpec>,
    /// The clock the plant reads and paces with.
    pub clock: Arc<dyn Clock>,
    /// Run the recorder thread under SCHED_IDLE ([`crate::recorder`]): when the roles sleep
    /// while they wait (`block`, `hybrid`, `timed`). With `spin` or `yield` no CPU is ever
    /// idle and an idle recorder would starve the run: it runs SCHED_OTHER at nice 10 then.
    pub recorder_idle: bool,
}

/// Options of a follower or leader process.
#[derive(Debug, Clone)]
pub struct PeerOptions {
    /// Run id.
    pub run_id: String,
    /// Set to stop (Ctrl-C / SIGTERM).
    pub shutdown: Arc<AtomicBool>,
    /// Give up when no state arrives for this long although the plant looks alive.
    pub idle_timeout: Duration,
    /// Join a running swarm (re-initialise observers from the first measurement received).
    pub rejoin: bool,
    /// An in-neighbour (or the leader) silent this long is dropped for the tick; keep it below
    /// the plant's tick timeout so only the silent follower misses the plant's deadline.
    pub neighbour_timeout: Duration,
    /// The clock the role reads.
    pub clock: Arc<dyn Clock>,
}

/// The clock of a process that takes it from the system ([`SystemClock`]).
pub fn system_clock() -> Arc<dyn Clock> {
    Arc::new(SystemClock)
}

fn set_bit(mask: &mut [u64; 2], i: usize) {
    mask[i / 64] |= 1 << (i % 64);
}

fn clear_bit(mask: &mut [u64; 2], i: usize) {
    mask[i / 64] &= !(1 << (i % 64));
}

fn bit(mask: &[u64; 2], i: usize) -> bool {
    mask[i / 64] & (1 << (i % 64)) != 0
}

fn transport_err(e: impl std::fmt::Display) -> RunError {
    RunError::Transport(e.to_string())
}

/// Whether a plant's silence after the last tick (`done`: this role answered it) is the end
/// of the run: the plant finished and went away, or is writing its results, but its END
/// sample was lost on the way (a congested network link drops samples). Then true, with a
/// warning; before the last tick the silence stays the error `silence` says.
fn ended_without_end(done: bool, silence: Result<(), RunError>) -> Result<bool, RunError> {
    match silence {
        Err(e @ (RunError::PlantLost | RunError::Fatal(_))) if done => {
            tracing::warn!(
                "no END from the plant after the last tick ({e}): the run is over, its END was lost"
            );
            Ok(true)
        }
        other => other.map(|()| false),
    }
}

/// What a follower or the leader does when nothing came from the plant for [`PLANT_CHECK`]:
/// before the first message, keep waiting up to [`STARTUP_TIMEOUT`] (the plant may start last);
/// after it, fail when the plant's process is gone (`plant_alive`, only asked then: it lists
/// the host's nodes) or when the plant stayed silent longer than `idle_timeout` (a stopped plant).
fn on_plant_silence(
    started: bool,
    silent_for: Duration,
    idle_timeout: Duration,
    what: &str,
    plant_alive: impl FnOnce() -> bool,
) -> Result<(), RunError> {
    if !started {
        if silent_for > STARTUP_TIMEOUT {
            return Err(RunError::Fatal(format!(
                "no plant appeared within {STARTUP_TIMEOUT:?}; exiting"
            )));
        }
        return Ok(());
    }
    if !plant_alive() {
        return Err(RunError::PlantLost);
    }
    if silent_for > idle_timeout {
        return Err(RunError::Fatal(format!(
            "no {what} from the plant for {idle_timeout:?}; exiting"
        )));
    }
    Ok(())
}
