//! The wait strategies, and the one wait loop every endpoint of every backend runs.
//!
//! A wait polls the subscribers first (the fast path costs no syscall), then spins, yields or
//! blocks on the backend's [`Listen`]er. Blocking is cut into slices of at most
//! [`BLOCK_SLICE`] so that the shutdown flag and liveness are checked even when nobody sends;
//! every [`REFRESH_PERIOD`] the caller re-delivers history to late subscribers, every
//! [`LIVENESS_PERIOD`] it checks the peers it depends on.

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
}

impl WaitStrategy {
    /// The default yield phase of [`WaitStrategy::Hybrid`] when parsed from `"hybrid"`.
    pub const DEFAULT_HYBRID_SPIN: Duration = Duration::from_micros(50);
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

/// A text that is not a [`WaitStrategy`]; carries the text.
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

/// Which periodic chores are due in this poll of a long wait.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Chores {
    /// Re-deliver history to subscribers that connected late.
    pub(crate) refresh: bool,
    /// Check that the peers this endpoint depends on are alive.
    pub(crate) liveness: bool,
}

/// A wait strategy, the process's listener and the shutdown flag.
pub(crate) struct Waiter<L> {
    strategy: WaitStrategy,
    listener: L,
    backend: &'static str,
    shutdown: Option<Arc<AtomicBool>>,
}

impl<L: Listen> Waiter<L> {
    pub(crate) fn new(strategy: WaitStrategy, listener: L, backend: &'static str) -> Self {
        Self {
            strategy,
            listener,
            backend,
            shutdown: None,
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
    pub(crate) fn wait(
        &mut self,
        deadline: Instant,
        mut poll: impl FnMut(Chores) -> Result<bool, RecvError>,
    ) -> Result<(), RecvError> {
        let start = Instant::now();
        let mut next_refresh = start + REFRESH_PERIOD;
        let mut next_liveness = start + LIVENESS_PERIOD;
        let mut chores = Chores::default();
        loop {
            if poll(chores)? {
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
                WaitStrategy::Block => self.block(deadline - now)?,
                WaitStrategy::Hybrid { spin } => {
                    if now - start < spin {
                        std::thread::yield_now();
                    } else {
                        self.block(deadline - now)?;
                    }
                }
            }
        }
    }

    fn block(&mut self, remaining: Duration) -> Result<(), RecvError> {
        self.listener
            .block(remaining.min(BLOCK_SLICE))
            .map_err(|source| RecvError::Backend {
                backend: self.backend,
                operation: Operation::Block,
                source,
            })
    }
}
