//! A read-only telemetry endpoint for monitors (`ptswarm monitor`, a dashboard).
//!
//! | channel | port |
//! |---|---|
//! | [`Channel::Telemetry`] | subscriber (gets the latest snapshot on connect where the backend keeps history) |
//!
//! The reader has no wake-up: the plant does not notify telemetry readers, they poll at their
//! own pace. Its role is [`TELEMETRY_READER`]: over a point-to-point backend (Unix sockets) the
//! plant sends telemetry to that role, so one reader per run.

use ptswarm_msgs::{Role, TelemetryMsg};

use crate::backend::{Backend, Channel};
use crate::error::{RecvError, TransportError};
use crate::protocol::{DropReason, Endpoint, Inbox};
use crate::{DropCounters, WaitStrategy};

/// The role of a telemetry reader.
pub const TELEMETRY_READER: Role = Role::Tool("telemetry");

/// What `ptswarm monitor` reads, over any backend.
pub trait TelemetrySource {
    /// The newest valid snapshot received since the last call, if any (never blocks).
    fn latest(&mut self) -> Result<Option<TelemetryMsg>, RecvError>;
    /// Samples dropped so far.
    fn drops(&self) -> DropCounters;
}

/// Reads the telemetry of one run over backend `B` (node `ptswarm/<run-id>/telemetry`).
pub struct TelemetryReader<B: Backend> {
    inbox: Inbox<B, TelemetryMsg>,
    newest_tick: Option<u64>,
    // Dropped last: the subscriber belongs to its node.
    ep: Endpoint<B>,
}

impl<B: Backend> TelemetryReader<B> {
    /// Opens the telemetry of run `run_id` (a swarm of `n_followers`).
    pub fn new(run_id: &str, n_followers: usize) -> Result<Self, TransportError> {
        let mut ep = Endpoint::<B>::new(
            run_id,
            TELEMETRY_READER,
            n_followers.into(),
            WaitStrategy::Spin,
        )?;
        let inbox = ep.inbox(Channel::Telemetry)?;
        Ok(Self {
            inbox,
            newest_tick: None,
            ep,
        })
    }
}

impl<B: Backend> TelemetrySource for TelemetryReader<B> {
    fn latest(&mut self) -> Result<Option<TelemetryMsg>, RecvError> {
        let mut best: Option<TelemetryMsg> = None;
        let Endpoint { run_tag, drops, .. } = &mut self.ep;
        while let Some(msg) = self.inbox.next_valid(*run_tag, drops)? {
            if self.newest_tick.is_some_and(|t| msg.tick < t)
                || best.is_some_and(|b| msg.tick < b.tick)
            {
                drops.count(DropReason::StaleTick);
            } else {
                best = Some(msg);
            }
        }
        if let Some(b) = &best {
            self.newest_tick = Some(b.tick);
        }
        Ok(best)
    }

    fn drops(&self) -> DropCounters {
        self.ep.drops
    }
}
