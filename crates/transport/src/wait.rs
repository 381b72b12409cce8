//! The four wait strategies, over a poll function and the process's wake-up listener.
//!
//! Every receiving process owns one listener on `ptswarm/<run-id>/<role>/wake`; every sender
//! notifies it after publishing. A wait polls the subscribers first (the fast path costs no
//! syscall), then spins, yields or blocks on the listener. Blocking is cut into slices of at
//! most [`BLOCK_SLICE`] so that the shutdown flag and liveness are checked even when nobody
//! sends.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use iceoryx2::node::Node;
use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::service::ipc;
use iceoryx2::service::port_factory::event::PortFactory as EventFactory;

use crate::settings::{open_event, EventSettings};
use crate::{RecvError, TransportError, WaitStrategy};

/// Longest single block on the listener.
pub(crate) const BLOCK_SLICE: Duration = Duration::from_millis(10);
/// How often a long wait lets the caller re-deliver history to late subscribers.
pub(crate) const REFRESH_PERIOD: Duration = Duration::from_millis(2);
/// How often a long wait lets the caller check peer liveness.
pub(crate) const LIVENESS_PERIOD: Duration = Duration::from_millis(100);

/// Which periodic chores are due in this poll of a long wait.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Chores {
    /// Re-deliver history to subscribers that connected late ([`REFRESH_PERIOD`]).
    pub(crate) refresh: bool,
    /// Check that the peers this endpoint depends on are alive ([`LIVENESS_PERIOD`]).
    pub(crate) liveness: bool,
}

pub(crate) struct Waiter {
    strategy: WaitStrategy,
    name: String,
    listener: Listener<ipc::Service>,
    _factory: EventFactory<ipc::Service>,
    shutdown: Option<Arc<AtomicBool>>,
}

impl Waiter {
    pub(crate) fn new(
        node: &Node<ipc::Service>,
        wake_name: String,
        settings: &EventSettings,
        strategy: WaitStrategy,
    ) -> Result<Self, TransportError> {
        let factory = open_event(node, &wake_name, settings)?;
        let listener = factory
            .listener_builder()
            .create()
            .map_err(|e| TransportError::Port {
                name: wake_name.clone(),
                reason: format!("{e:?}"),
            })?;
        Ok(Self {
            strategy,
            name: wake_name,
            listener,
            _factory: factory,
            shutdown: None,
        })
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
        &self,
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

    fn block(&self, remaining: Duration) -> Result<(), RecvError> {
        // The callback receives the drained event ids; the wake-up alone is what matters.
        match self.listener.timed_wait(|_| {}, remaining.min(BLOCK_SLICE)) {
            Ok(_) | Err(ListenerWaitError::InterruptSignal) => Ok(()),
            Err(e) => Err(RecvError::Transport(format!(
                "waiting on {} failed: {e:?}",
                self.name
            ))),
        }
    }
}
