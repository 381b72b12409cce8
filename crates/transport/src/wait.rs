//! The wait strategies, and the one wait loop every endpoint of every backend runs.
//!
//! A wait polls the subscribers first (the fast path costs no syscall), then spins, yields or
//! blocks on the backend's [`Listen`]er. Blocking is cut into slices of at most
//! [`BLOCK_SLICE`] so that the shutdown flag and liveness are checked even when nobody sends;
//! every [`REFRESH_PERIOD`] the caller re-delivers history to late subscribers, every
//! [`LIVENESS_PERIOD`] it checks the peers it depends on.
//!
//! [`WaitStrategy::Timed`] is time-triggered: in a paced run (the strategy carries the period)
//! each kind of input ([`Input`]: a follower's state and shares, the leader's clock, the
//! plant's commands) arrives at about the same phase of every period. The waiter learns that
//! phase from the arrivals it sees (the earliest arrival phase of the last windows of
//! [`PHASE_WINDOW`] arrivals), sleeps on its listener until `lead` before the next arrival is
//! due (a timed block, so that an input that comes earlier than learned, after a stall taught
//! a late phase, wakes the waiter instead of waiting for it until then; a sender that finds
//! the waiter's timer fired but the waiter not yet running pays a wake-up call), and then
//! polls with yields for [`TIMED_POLL_WINDOW`] before falling back to blocking. Until
//! [`ON_TIME_STREAK`] arrivals in a row came on time (at start-up, or after the run fell
//! behind and sends back to back), the waiter does not sleep for an input: it polls and blocks
//! as `hybrid`. A follower further from the leader than one hop waits with a shorter lead
//! ([`WaitStrategy::for_depth`]), so that it wakes after the in-neighbours it depends on.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::backend::Listen;
use crate::error::{Operation, RecvError};

/// Longest single block on the listener.
pub const BLOCK_SLICE: Duration = Duration::from_millis(10);
/// How often a long wait re-delivers history to late subscribers.
pub const REFRESH_PERIOD: Duration = Duration::from_millis(2);
/// How often a long wait checks peer liveness.
pub const LIVENESS_PERIOD: Duration = Duration::from_millis(100);

/// How a process waits for the messages of a tick.
///
/// See the [crate docs](crate#choosing-a-wait-strategy) for which to choose.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum WaitStrategy {
    /// Busy-poll the subscribers.
    Spin,
    /// Poll the subscribers, calling `std::thread::yield_now()` between polls.
    Yield,
    /// Block on the process's wake-up listener until a sender wakes it (or the deadline).
    Block,
    /// Poll with yields for up to `spin`, then block as [`WaitStrategy::Block`].
    Hybrid {
        /// How long to poll before blocking.
        spin: Duration,
    },
    /// Time-triggered (paced runs): sleep on the listener (a sender can wake it) until `lead`
    /// before the input is due, poll with yields for [`TIMED_POLL_WINDOW`], then block.
    /// Without a period (lock-step) or before the phase of an input is learned: poll with
    /// yields for [`TIMED_POLL_WINDOW`], then block.
    Timed {
        /// How long before an input is due the sleep ends.
        lead: Duration,
        /// The tick period of the run; `None` = lock-step (see [`WaitStrategy::with_period`]).
        period: Option<Duration>,
    },
}

/// How long [`WaitStrategy::Timed`] polls (from when the input is due, or from the start of
/// the wait if later) before it blocks; at most a quarter of the period.
pub const TIMED_POLL_WINDOW: Duration = Duration::from_micros(200);

/// How much later a [`WaitStrategy::Timed`] wait wakes for each hop it is further from the
/// leader ([`WaitStrategy::for_depth`]).
pub const DEPTH_STAGGER: Duration = Duration::from_micros(25);

/// A swarm of at most this many processes per core is small: paced, it sleeps between ticks
/// ([`WaitStrategy::adaptive`] picks [`WaitStrategy::Timed`] for it, [`WaitStrategy::Block`]
/// for a larger one; `launch` pins it round robin, and not a larger one). The paper scenario
/// (6 processes) on 2 cores is small, a tree of 8 followers (10 processes) is not.
pub const SMALL_SWARM_PROCESSES_PER_CORE: usize = 4;

/// A lock-step swarm of more than this many processes per core blocks under SCHED_FIFO
/// where permitted ([`WaitStrategy::adaptive`]); the tree of 16 followers (18 processes) on 2
/// cores is large, the tree of 8 (10 processes) is not.
pub const LARGE_LOCKSTEP_PROCESSES_PER_CORE: usize = 8;

/// [`WaitStrategy::Timed`] learns the arrival phase of an input over windows of this many
/// arrivals (the earliest phase of the current and the previous window).
pub const PHASE_WINDOW: u32 = 64;

/// [`WaitStrategy::Timed`] sleeps for an input only after this many arrivals in a row came
/// within [`TIMED_POLL_WINDOW`] after they were due.
pub const ON_TIME_STREAK: u32 = 8;

impl WaitStrategy {
    /// The default yield phase of [`WaitStrategy::Hybrid`] when parsed from `"hybrid"`.
    pub const DEFAULT_HYBRID_SPIN: Duration = Duration::from_micros(50);
    /// The default `lead` of [`WaitStrategy::Timed`] when parsed from `"timed"`.
    pub const DEFAULT_TIMED_LEAD: Duration = Duration::from_micros(100);

    /// The wait strategy that adapts to the run (`--wait auto`, the default): `processes`
    /// processes (plant, leader and followers) on `cores` CPUs, paced (`period` given) or
    /// lock-step, `fifo` whether the run's processes may run under SCHED_FIFO (a lock-step
    /// `block` does where permitted, see `ptswarm_cli::rt::default_scheduling`),
    /// `across_hosts` whether some of the swarm's processes run on other hosts. Chosen by
    /// measurement (alternated launches and `ptswarm bench`; the "Choosing the wait" in
    /// docs/performance-log.md has the figures):
    ///
    /// * Lock-step, up to [`LARGE_LOCKSTEP_PROCESSES_PER_CORE`] per core, or without
    ///   SCHED_FIFO: [`WaitStrategy::Yield`]. A lock-step run takes every core anyway, and
    ///   handing the core over with `sched_yield` costs less than a kernel wake-up.
    /// * Lock-step, more processes per core, under SCHED_FIFO: [`WaitStrategy::Block`], its
    ///   followers by depth (each CPU runs the waiting follower nearest the leader first).
    ///   With 33 processes per core most yields hand the core to a follower whose input is
    ///   not there yet. Alternated pairs (docs/performance-log.md, 2026-12-24, 12:20 UTC):
    ///   the tree of 64 ran more ticks/s in 13 of 15 pairs (median 1 234 against 1 086),
    ///   with less CPU per tick and about half the round p99; the tree of 32 ahead in 5 of
    ///   6; the tree of 16 even (4 of 8); the tree of 8 behind in 5 of 6. Without
    ///   SCHED_FIFO, `block` gave the tree of 64 no more ticks than `yield`.
    /// * Lock-step across hosts: [`WaitStrategy::Yield`] at any size (and so SCHED_OTHER).
    ///   The tree of 64 over two test hosts (34 processes each, on the same 2 CPUs), 6
    ///   alternated pairs: 88-190 ticks/s (median 112) with `block` under SCHED_FIFO,
    ///   155-304 (median 257) with `yield`, at about half the CPU per tick
    ///   (docs/performance-log.md, 2026-12-24, 20:50 UTC).
    /// * Paced, a small swarm (at most [`SMALL_SWARM_PROCESSES_PER_CORE`] per core):
    ///   [`WaitStrategy::Timed`] with the default lead and the run's period: every process
    ///   sleeps until just before its input is due and polls then, so a round is a chain of
    ///   polls instead of kernel wake-ups.
    /// * Paced, larger: [`WaitStrategy::Block`]: the pollers of a time-triggered wait crowd
    ///   the cores the late processes need, and so do the yields of [`WaitStrategy::Hybrid`]
    ///   (the choice before 2026-12-24). Under the SCHED_FIFO that `launch` gives a paced
    ///   swarm, `block` missed fewer deadlines than `hybrid` under SCHED_OTHER in 12 of 14
    ///   alternated pairs of trees of 8 to 32 followers (median 6.5 against 40.5 of 4 999),
    ///   and took less CPU in all of them; a star of 32 was mixed (ahead in 5 of 9 pairs).
    pub fn adaptive(
        processes: usize,
        cores: usize,
        period: Option<Duration>,
        fifo: bool,
        across_hosts: bool,
    ) -> Self {
        let cores = cores.max(1);
        match period {
            None if fifo
                && !across_hosts
                && processes > LARGE_LOCKSTEP_PROCESSES_PER_CORE * cores =>
            {
                WaitStrategy::Block
            }
            None => WaitStrategy::Yield,
            Some(p) if processes <= SMALL_SWARM_PROCESSES_PER_CORE * cores => WaitStrategy::Timed {
                lead: Self::DEFAULT_TIMED_LEAD,
                period: Some(p),
            },
            Some(_) => WaitStrategy::Block,
        }
    }

    /// The name of this kind of wait, without its parameters: `spin`, `yield`, `block`,
    /// `hybrid` or `timed` (what `--wait` accepts for the defaults).
    pub fn kind(&self) -> &'static str {
        match self {
            WaitStrategy::Spin => "spin",
            WaitStrategy::Yield => "yield",
            WaitStrategy::Block => "block",
            WaitStrategy::Hybrid { .. } => "hybrid",
            WaitStrategy::Timed { .. } => "timed",
        }
    }

    /// Whether a process with this wait never sleeps while it waits (`spin`, `yield`): it holds
    /// its CPU between ticks, so it must not run under SCHED_FIFO, and no CPU is left idle for
    /// a SCHED_IDLE thread.
    pub fn polls(&self) -> bool {
        matches!(self, WaitStrategy::Spin | WaitStrategy::Yield)
    }

    /// The strategy of a process `depth` hops from the leader (the leader is 0): a
    /// [`WaitStrategy::Timed`] wait wakes [`DEPTH_STAGGER`] later for every hop beyond the
    /// first (its lead never below [`DEPTH_STAGGER`], nor above the one given); every other
    /// strategy is returned unchanged.
    ///
    /// Processes that share a CPU then wake, and queue for it, in the order the tick's data
    /// flows. Without it, the queue followed the learned arrival phases, and those reinforce
    /// whatever order came first: in most runs of the paper scenario F3 (which needs F1's
    /// share) ran before F1 in nearly every tick, found the share missing and had to run
    /// twice.
    pub fn for_depth(self, depth: usize) -> Self {
        match self {
            WaitStrategy::Timed { lead, period } => {
                let later = DEPTH_STAGGER * depth.saturating_sub(1).min(u32::MAX as usize) as u32;
                WaitStrategy::Timed {
                    lead: lead.saturating_sub(later).max(lead.min(DEPTH_STAGGER)),
                    period,
                }
            }
            other => other,
        }
    }

    /// The strategy for a run of tick period `period` (`None`: lock-step): sets the period of
    /// [`WaitStrategy::Timed`], returns every other strategy unchanged.
    pub fn with_period(self, period: Option<Duration>) -> Self {
        match self {
            WaitStrategy::Timed { lead, .. } => WaitStrategy::Timed { lead, period },
            other => other,
        }
    }
}

impl Default for WaitStrategy {
    /// `Hybrid { spin: 50 µs }`, see the [crate docs](crate#choosing-a-wait-strategy).
    fn default() -> Self {
        WaitStrategy::Hybrid {
            spin: Self::DEFAULT_HYBRID_SPIN,
        }
    }
}

impl core::fmt::Display for WaitStrategy {
    /// `spin`, `yield`, `block`, `hybrid:<µs>`, `timed:<lead µs>` or
    /// `timed:<lead µs>@<period µs>` (the forms [`str::parse`] accepts).
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            WaitStrategy::Spin => f.write_str("spin"),
            WaitStrategy::Yield => f.write_str("yield"),
            WaitStrategy::Block => f.write_str("block"),
            WaitStrategy::Hybrid { spin } => write!(f, "hybrid:{}", spin.as_micros()),
            WaitStrategy::Timed { lead, period } => {
                write!(f, "timed:{}", lead.as_micros())?;
                match period {
                    Some(p) => write!(f, "@{}", p.as_micros()),
                    None => Ok(()),
                }
            }
        }
    }
}

/// A text that is not a [`WaitStrategy`]; carries the text.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "unknown wait strategy {0:?}: expected spin, yield, block, hybrid, hybrid:<microseconds>, timed or timed:<microseconds>"
)]
pub struct ParseWaitStrategyError(pub String);

impl core::str::FromStr for WaitStrategy {
    type Err = ParseWaitStrategyError;

    /// Parses `spin`, `yield`, `block`, `hybrid` (50 µs), `hybrid:<µs>`, `timed` (lead
    /// 100 µs), `timed:<lead µs>` or `timed:<lead µs>@<period µs>` (the period is normally set
    /// from the run's rate, [`WaitStrategy::with_period`]).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let us = |t: &str| t.parse::<u64>().ok().map(Duration::from_micros);
        let err = || ParseWaitStrategyError(s.to_owned());
        match s {
            "spin" => Ok(WaitStrategy::Spin),
            "yield" => Ok(WaitStrategy::Yield),
            "block" => Ok(WaitStrategy::Block),
            "hybrid" => Ok(WaitStrategy::default()),
            "timed" => Ok(WaitStrategy::Timed {
                lead: WaitStrategy::DEFAULT_TIMED_LEAD,
                period: None,
            }),
            _ => {
                if let Some(rest) = s.strip_prefix("hybrid:") {
                    return us(rest)
                        .map(|spin| WaitStrategy::Hybrid { spin })
                        .ok_or_else(err);
                }
                let rest = s.strip_prefix("timed:").ok_or_else(err)?;
                let (lead, period) = match rest.split_once('@') {
                    Some((l, p)) => (
                        us(l).ok_or_else(err)?,
                        Some(us(p).filter(|p| !p.is_zero()).ok_or_else(err)?),
                    ),
                    None => (us(rest).ok_or_else(err)?, None),
                };
                Ok(WaitStrategy::Timed { lead, period })
            }
        }
    }
}

/// Which periodic chores are due in this poll of a long wait.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Chores {
    /// Re-deliver history to subscribers that connected late.
    pub(crate) refresh: bool,
    /// Check that the peers this endpoint depends on are alive.
    pub(crate) liveness: bool,
}

/// The inputs an endpoint waits for, each with its own arrival phase in a paced run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Input {
    /// A follower's state.
    State = 0,
    /// A follower's in-neighbour shares.
    Shares = 1,
    /// The plant's commands.
    Cmds = 2,
    /// The leader's clock.
    Clock = 3,
}

/// The learned arrival phase of one input of a paced run, relative to `origin`.
#[derive(Debug, Clone, Copy, Default)]
struct Phase {
    /// The reference instant (re-anchored to the earliest arrival of each full window).
    origin: Option<Instant>,
    /// Earliest signed phase (ns, in `(-P/2, P/2]` from `origin`) of the current window.
    cur_min: Option<i64>,
    /// Earliest phase of the previous window (0 once re-anchored).
    prev_min: Option<i64>,
    /// Arrivals in the current window.
    count: u32,
    /// The last arrival.
    last: Option<Instant>,
    /// Arrivals in a row that came within the poll window after they were due.
    on_time: u32,
}

/// Signed ns from `b` to `a`.
fn signed_ns(a: Instant, b: Instant) -> i128 {
    if a >= b {
        (a - b).as_nanos() as i128
    } else {
        -((b - a).as_nanos() as i128)
    }
}

/// `at` shifted by `ns` (either sign); `None` when not representable.
fn shift(at: Instant, ns: i128) -> Option<Instant> {
    let d = Duration::from_nanos(ns.unsigned_abs().min(u64::MAX as u128) as u64);
    if ns >= 0 {
        at.checked_add(d)
    } else {
        at.checked_sub(d)
    }
}

impl Phase {
    fn observe(&mut self, at: Instant, period_ns: i128, window_ns: i128) {
        // On time relative to what was learned so far (before this arrival moves it)?
        let on_time = self.base().is_some_and(|base| {
            let mut late = signed_ns(at, base).rem_euclid(period_ns);
            if late > period_ns / 2 {
                late -= period_ns; // early: fine
            }
            late <= window_ns
        });
        self.on_time = if on_time {
            self.on_time.saturating_add(1)
        } else {
            0
        };
        self.last = Some(at);
        let origin = *self.origin.get_or_insert(at);
        let mut ph = signed_ns(at, origin).rem_euclid(period_ns);
        if ph > period_ns / 2 {
            ph -= period_ns;
        }
        let ph = ph as i64;
        self.cur_min = Some(self.cur_min.map_or(ph, |m| m.min(ph)));
        self.count += 1;
        if self.count >= PHASE_WINDOW {
            // Re-anchor on this window's earliest arrival: phases stay far from +-P/2.
            let m = self.cur_min.unwrap_or(0);
            self.origin = shift(origin, m as i128).or(self.origin);
            self.prev_min = Some(0);
            self.cur_min = None;
            self.count = 0;
        }
    }

    /// The instant of some due arrival (every due one is `base + k P`), once learned.
    fn base(&self) -> Option<Instant> {
        let m = match (self.prev_min, self.cur_min) {
            (Some(a), Some(b)) => a.min(b),
            (Some(a), None) | (None, Some(a)) => a,
            (None, None) => return None,
        };
        shift(self.origin?, m as i128)
    }
}

/// What a timed wait does: sleep until `wake` (if any), poll with yields until `poll_until`,
/// then block.
#[derive(Debug, Clone, Copy)]
struct Plan {
    wake: Option<Instant>,
    poll_until: Instant,
}

/// What one poll of a wait found: done, or how many inputs are still missing.
pub(crate) trait Polled {
    /// Every input is there.
    fn done(&self) -> bool;
    /// Inputs still missing, each announced by one wake-up (at least 1 when not done).
    fn missing(&self) -> u32;
}

impl Polled for bool {
    fn done(&self) -> bool {
        *self
    }
    fn missing(&self) -> u32 {
        1
    }
}

/// A poll's count of inputs still missing (0: done).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Missing(pub(crate) usize);

impl Polled for Missing {
    fn done(&self) -> bool {
        self.0 == 0
    }
    fn missing(&self) -> u32 {
        self.0.clamp(1, u32::MAX as usize) as u32
    }
}

/// A wait strategy, the process's listener and the shutdown flag.
pub(crate) struct Waiter<L> {
    strategy: WaitStrategy,
    listener: L,
    backend: &'static str,
    shutdown: Option<Arc<AtomicBool>>,
    /// [`WaitStrategy::Timed`]: the arrival phase of each [`Input`].
    phases: [Phase; 4],
}

impl<L: Listen> Waiter<L> {
    pub(crate) fn new(strategy: WaitStrategy, listener: L, backend: &'static str) -> Self {
        Self {
            strategy,
            listener,
            backend,
            shutdown: None,
            phases: [Phase::default(); 4],
        }
    }

    pub(crate) fn set_shutdown_flag(&mut self, flag: Arc<AtomicBool>) {
        self.shutdown = Some(flag);
    }

    fn shutdown_requested(&self) -> bool {
        self.shutdown
            .as_ref()
            .is_some_and(|f| f.load(Ordering::Relaxed))
    }

    /// Calls `poll` until it returns `Ok(true)`, the deadline passes (`Timeout`) or the shutdown
    /// flag is raised (`Shutdown`). `poll` is always called at least once, first without chores.
    /// An input without a phase of its own (the ping-pong): [`Waiter::wait_for`] learns none.
    pub(crate) fn wait<P: Polled>(
        &mut self,
        deadline: Instant,
        poll: impl FnMut(Chores) -> Result<P, RecvError>,
    ) -> Result<(), RecvError> {
        self.wait_inner(None, deadline, poll)
    }

    /// [`Waiter::wait`] for `input`: with [`WaitStrategy::Timed`] in a paced run, learns when
    /// `input` arrives and sleeps until just before it is due.
    pub(crate) fn wait_for<P: Polled>(
        &mut self,
        input: Input,
        deadline: Instant,
        poll: impl FnMut(Chores) -> Result<P, RecvError>,
    ) -> Result<(), RecvError> {
        self.wait_inner(Some(input), deadline, poll)
    }

    /// The plan of a timed wait for `input` starting at `now`.
    fn plan(
        &self,
        input: Option<Input>,
        lead: Duration,
        period: Option<Duration>,
        now: Instant,
    ) -> Plan {
        let window = period.map_or(TIMED_POLL_WINDOW, |p| TIMED_POLL_WINDOW.min(p / 4));
        let unplanned = Plan {
            wake: None,
            poll_until: now + window,
        };
        let (Some(input), Some(p)) = (input, period.filter(|p| !p.is_zero())) else {
            return unplanned;
        };
        let ph = &self.phases[input as usize];
        let (Some(base), Some(last)) = (ph.base(), ph.last) else {
            return unplanned;
        };
        let p_ns = p.as_nanos() as i128;
        // The latest due arrival at or before now, then: was it seen (the last arrival is
        // within half a period before it or after it)?
        let k = signed_ns(now, base).div_euclid(p_ns);
        let Some(last_due) = shift(base, k * p_ns) else {
            return unplanned;
        };
        let seen = signed_ns(last, last_due) > -(p_ns / 2);
        if !seen {
            // Overdue: poll, then block (woken by the sender).
            return unplanned;
        }
        // Sleep for the next one only while the run keeps time: the last [`ON_TIME_STREAK`]
        // arrivals came within the poll window after they were due (a run that fell behind
        // sends back to back, and sleeping would only deepen the hole).
        let on_time = ph.on_time >= ON_TIME_STREAK;
        let due = last_due + p;
        let wake = due
            .checked_sub(lead)
            .filter(|w| on_time && *w > now + lead / 2);
        Plan {
            wake,
            poll_until: due.max(now) + window,
        }
    }

    fn wait_inner<P: Polled>(
        &mut self,
        input: Option<Input>,
        deadline: Instant,
        mut poll: impl FnMut(Chores) -> Result<P, RecvError>,
    ) -> Result<(), RecvError> {
        let start = Instant::now();
        let mut next_refresh = start + REFRESH_PERIOD;
        let mut next_liveness = start + LIVENESS_PERIOD;
        let mut chores = Chores::default();
        let mut plan = None;
        loop {
            self.listener.mark();
            let polled = poll(chores)?;
            if polled.done() {
                if let (
                    Some(input),
                    WaitStrategy::Timed {
                        period: Some(p), ..
                    },
                ) = (input, self.strategy)
                {
                    if !p.is_zero() {
                        let window = TIMED_POLL_WINDOW.min(p / 4).as_nanos() as i128;
                        self.phases[input as usize].observe(
                            Instant::now(),
                            p.as_nanos() as i128,
                            window,
                        );
                    }
                }
                return Ok(());
            }
            if self.shutdown_requested() {
                return Err(RecvError::Shutdown);
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(RecvError::Timeout);
            }
            chores = Chores {
                refresh: now >= next_refresh,
                liveness: now >= next_liveness,
            };
            if chores.refresh {
                next_refresh = now + REFRESH_PERIOD;
            }
            if chores.liveness {
                next_liveness = now + LIVENESS_PERIOD;
            }
            match self.strategy {
                WaitStrategy::Spin => core::hint::spin_loop(),
                WaitStrategy::Yield => std::thread::yield_now(),
                WaitStrategy::Block => self.block(deadline - now, polled.missing())?,
                WaitStrategy::Hybrid { spin } => {
                    if now - start < spin {
                        std::thread::yield_now();
                    } else {
                        self.block(deadline - now, polled.missing())?;
                    }
                }
                WaitStrategy::Timed { lead, period } => {
                    let Plan { wake, poll_until } =
                        *plan.get_or_insert_with(|| self.plan(input, lead, period, start));
                    match wake {
                        // Asleep on the listener until `w`, never past the deadline: an input
                        // that comes earlier than learned (the phase learned late, after a
                        // stall) wakes it instead of waiting for it until `w`, and its arrival
                        // then teaches the phase again. In the normal case nothing comes
                        // before `w`; a sender still pays a wake-up call when the timer has
                        // fired but this process has not run yet (about 2.6 calls a tick in the
                        // paced paper scenario, see docs/performance-log.md).
                        Some(w) if now < w => {
                            self.block(w.min(deadline) - now, polled.missing())?
                        }
                        _ if now < poll_until => std::thread::yield_now(),
                        _ => self.block(deadline - now, polled.missing())?,
                    }
                }
            }
        }
    }

    fn block(&mut self, remaining: Duration, missing: u32) -> Result<(), RecvError> {
        self.listener
            .block_for(remaining.min(BLOCK_SLICE), missing)
            .map_err(|source| RecvError::Backend {
                backend: self.backend,
                operation: Operation::Block,
                source,
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct NoListener;

    impl Listen for NoListener {
        fn block(&mut self, timeout: Duration) -> Result<(), crate::error::BackendError> {
            std::thread::sleep(timeout);
            Ok(())
        }
    }

    const P: Duration = Duration::from_millis(1);
    const LEAD: Duration = Duration::from_micros(100);

    fn timed() -> Waiter<NoListener> {
        let strategy = WaitStrategy::Timed {
            lead: LEAD,
            period: Some(P),
        };
        Waiter::new(strategy, NoListener, "test")
    }

    /// Arrivals of ticks `0..n` at `t0 + k P + 30 µs + jitter(k)` (jitter 0..20 µs).
    fn learn<L>(sut: &mut Waiter<L>, t0: Instant, n: u32) {
        for k in 0..n {
            let jitter = Duration::from_micros(u64::from(k * 7 % 20));
            let at = t0 + P * k + Duration::from_micros(30) + jitter;
            sut.phases[Input::State as usize].observe(at, P.as_nanos() as i128, WINDOW_NS);
        }
    }

    const WINDOW_NS: i128 = TIMED_POLL_WINDOW.as_nanos() as i128;

    #[test]
    fn timed_plan_sleeps_until_lead_before_the_next_due_arrival_works() {
        let mut sut = timed();
        let t0 = Instant::now();
        // Arrivals jitter by 0-20 µs: the earliest arrival phase (30 µs) is the one learned.
        learn(&mut sut, t0, 3 * PHASE_WINDOW);
        let n = 3 * PHASE_WINDOW;
        // Called 200 µs into the period of the last arrival: the next one is due at +1030 µs.
        let now = t0 + P * (n - 1) + Duration::from_micros(200);
        let plan = sut.plan(Some(Input::State), LEAD, Some(P), now);
        let due = t0 + P * n + Duration::from_micros(30);
        assert_eq!(plan.wake, Some(due - LEAD));
        assert_eq!(plan.poll_until, due + TIMED_POLL_WINDOW);
    }

    /// Records the timeout of each block and returns at once.
    #[derive(Default)]
    struct Recording(Vec<Duration>);

    impl Listen for Recording {
        fn block(&mut self, timeout: Duration) -> Result<(), crate::error::BackendError> {
            self.0.push(timeout);
            Ok(())
        }
    }

    #[test]
    fn timed_sleep_is_a_block_a_sender_can_cut_short_works() {
        let strategy = WaitStrategy::Timed {
            lead: LEAD,
            period: Some(P),
        };
        let mut sut = Waiter::new(strategy, Recording::default(), "test");
        let n = 3 * PHASE_WINDOW;
        // The last arrival 170 µs ago; the next one is due in about 830 µs.
        let now = Instant::now();
        let t0 = now - P * (n - 1) - Duration::from_micros(200);
        learn(&mut sut, t0, n);
        let mut blocked = 0;
        sut.wait_for(Input::State, now + Duration::from_millis(50), |_| {
            Ok(!first_poll(&mut blocked))
        })
        .unwrap();
        // The sleep until `lead` before the due arrival went to the listener (where a sender
        // wakes it), not to a plain sleep: its timeout is the time left until then.
        let first = sut.listener.0[0];
        assert!(
            first > Duration::from_micros(300) && first < P,
            "first block {first:?}, blocks {:?}",
            sut.listener.0
        );
    }

    /// The poll of the test above: "not done" the first time, then done (the block returned,
    /// as when a sender woke it).
    fn first_poll(calls: &mut u32) -> bool {
        *calls += 1;
        *calls == 1
    }

    #[test]
    fn timed_plan_polls_for_an_overdue_or_imminent_input_works() {
        let mut sut = timed();
        let t0 = Instant::now();
        learn(&mut sut, t0, PHASE_WINDOW + 5);
        let n = PHASE_WINDOW + 5;
        // The next arrival is due 20 µs from now: too close to sleep for.
        let now = t0 + P * n + Duration::from_micros(10);
        let plan = sut.plan(Some(Input::State), LEAD, Some(P), now);
        assert_eq!(plan.wake, None);
        assert_eq!(
            plan.poll_until,
            t0 + P * n + Duration::from_micros(30) + TIMED_POLL_WINDOW
        );
        // Tick n's input is overdue (not seen 400 µs after it was due): poll from now.
        let now = t0 + P * n + Duration::from_micros(430);
        let plan = sut.plan(Some(Input::State), LEAD, Some(P), now);
        assert_eq!(plan.wake, None);
        assert_eq!(plan.poll_until, now + TIMED_POLL_WINDOW);
    }

    #[test]
    fn timed_plan_does_not_sleep_after_a_late_arrival_works() {
        let mut sut = timed();
        let t0 = Instant::now();
        learn(&mut sut, t0, PHASE_WINDOW);
        let n = PHASE_WINDOW;
        // Tick n arrived 400 µs late: the run is behind, wait for a wake-up instead.
        let late = t0 + P * n + Duration::from_micros(430);
        sut.phases[Input::State as usize].observe(late, P.as_nanos() as i128, WINDOW_NS);
        let now = late + Duration::from_micros(50);
        let plan = sut.plan(Some(Input::State), LEAD, Some(P), now);
        assert_eq!(plan.wake, None);
        // Back on time, it sleeps again only after ON_TIME_STREAK arrivals in a row.
        let phase = &mut sut.phases[Input::State as usize];
        for k in 1..=ON_TIME_STREAK {
            assert_eq!(phase.on_time, k - 1);
            let at = t0 + P * (n + k) + Duration::from_micros(35);
            phase.observe(at, P.as_nanos() as i128, WINDOW_NS);
        }
        let now = t0 + P * (n + ON_TIME_STREAK) + Duration::from_micros(200);
        let plan = sut.plan(Some(Input::State), LEAD, Some(P), now);
        assert!(plan.wake.is_some());
    }

    #[test]
    fn adaptive_wait_follows_pacing_and_processes_per_core_works() {
        let timed = WaitStrategy::Timed {
            lead: WaitStrategy::DEFAULT_TIMED_LEAD,
            period: Some(P),
        };
        for fifo in [false, true] {
            for (processes, cores) in [(2, 2), (6, 2), (10, 2), (16, 2), (8, 1), (0, 0)] {
                assert_eq!(
                    WaitStrategy::adaptive(processes, cores, None, fifo, false),
                    WaitStrategy::Yield,
                    "lock-step, {processes} on {cores}, fifo {fifo}"
                );
            }
            assert_eq!(WaitStrategy::adaptive(2, 8, Some(P), fifo, false), timed);
            assert_eq!(WaitStrategy::adaptive(6, 2, Some(P), fifo, false), timed);
            assert_eq!(WaitStrategy::adaptive(8, 2, Some(P), fifo, false), timed);
            for (processes, cores) in [(9, 2), (66, 2), (5, 1)] {
                assert_eq!(
                    WaitStrategy::adaptive(processes, cores, Some(P), fifo, false),
                    WaitStrategy::Block
                );
            }
        }
        for (processes, cores) in [(17, 2), (66, 2), (9, 1), (9, 0)] {
            assert_eq!(
                WaitStrategy::adaptive(processes, cores, None, true, false),
                WaitStrategy::Block,
                "large lock-step under SCHED_FIFO"
            );
            assert_eq!(
                WaitStrategy::adaptive(processes, cores, None, false, false),
                WaitStrategy::Yield,
                "large lock-step without SCHED_FIFO"
            );
            assert_eq!(
                WaitStrategy::adaptive(processes, cores, None, true, true),
                WaitStrategy::Yield,
                "large lock-step across hosts"
            );
            assert_eq!(
                WaitStrategy::adaptive(processes, cores, Some(P), true, true),
                WaitStrategy::adaptive(processes, cores, Some(P), true, false),
                "paced: the same wait across hosts"
            );
        }
    }

    #[test]
    fn wait_kind_names_parse_to_the_same_kind_works() {
        for sut in [
            WaitStrategy::Spin,
            WaitStrategy::Yield,
            WaitStrategy::Block,
            WaitStrategy::default(),
            WaitStrategy::adaptive(6, 2, Some(P), true, false),
        ] {
            let parsed: WaitStrategy = sut.kind().parse().unwrap();
            assert_eq!(parsed.kind(), sut.kind());
        }
    }

    #[test]
    fn timed_without_period_or_phase_polls_then_blocks_works() {
        let sut = timed();
        let now = Instant::now();
        for (input, period) in [
            (Some(Input::Cmds), Some(P)),
            (Some(Input::Cmds), None),
            (None, Some(P)),
        ] {
            let plan = sut.plan(input, LEAD, period, now);
            assert_eq!(plan.wake, None);
            assert_eq!(plan.poll_until, now + TIMED_POLL_WINDOW.min(P));
        }
    }

    #[test]
    fn timed_wait_returns_when_the_input_arrives_works() {
        let mut sut = timed();
        let t0 = Instant::now();
        let ready = t0 + Duration::from_millis(3);
        sut.wait_for(Input::Clock, t0 + Duration::from_secs(1), |_| {
            Ok(Instant::now() >= ready)
        })
        .unwrap();
        assert!(sut.phases[Input::Clock as usize].last.is_some());
        let err = sut.wait_for(
            Input::Clock,
            Instant::now() + Duration::from_millis(2),
            |_| Ok(false),
        );
        assert!(matches!(err, Err(RecvError::Timeout)));
    }

    #[test]
    fn for_depth_staggers_only_timed_waits_works() {
        let timed = |lead_us: u64| WaitStrategy::Timed {
            lead: Duration::from_micros(lead_us),
            period: Some(P),
        };
        let leads: Vec<u64> = (0..7)
            .map(|d| match timed(100).for_depth(d) {
                WaitStrategy::Timed { lead, period } => {
                    assert_eq!(period, Some(P));
                    lead.as_micros() as u64
                }
                other => panic!("{other}"),
            })
            .collect();
        // The leader and its out-neighbours keep the lead; 25 us later per hop, at least 25.
        assert_eq!(leads, [100, 100, 75, 50, 25, 25, 25]);
        // A lead below the stagger is kept, never raised.
        assert_eq!(timed(10).for_depth(3), timed(10));
        for w in [
            WaitStrategy::Spin,
            WaitStrategy::Yield,
            WaitStrategy::Block,
            WaitStrategy::default(),
        ] {
            assert_eq!(w.for_depth(3), w);
        }
    }
}
