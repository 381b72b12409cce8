//! A read-only telemetry endpoint for monitors (`ptswarm report --live`, a dashboard).
//!
//! | service | port |
//! |---|---|
//! | `telemetry` | subscriber (gets the latest snapshot on connect: history 1) |
//!
//! The reader has no wake-up listener: the plant does not notify telemetry readers, they poll
//! at their own pace.

use iceoryx2::node::Node;
use iceoryx2::service::ipc;
use ptswarm_msgs::{Role, ServiceNames, TelemetryMsg};

use crate::endpoint::{create_node, Checked, DropReason, Inbox};
use crate::settings::SwarmServiceSettings;
use crate::{DropCounters, RecvError, TransportError};

/// Reads the telemetry of one run (node `ptswarm/<run-id>/<tool>`).
pub struct IceoryxTelemetryReader {
    run_tag: u64,
    inbox: Inbox<TelemetryMsg>,
    newest_tick: Option<u64>,
    drops: DropCounters,
    // Dropped last: the subscriber belongs to it.
    _node: Node<ipc::Service>,
}

impl IceoryxTelemetryReader {
    /// Opens the telemetry of run `run_id` (a swarm of `n_followers`) under the node name
    /// `ptswarm/<run-id>/<tool>`, e.g. `tool = "monitor"`.
    pub fn new(
        run_id: &str,
        n_followers: usize,
        tool: &'static str,
    ) -> Result<Self, TransportError> {
        let names = ServiceNames::new(run_id)?;
        let settings = SwarmServiceSettings::for_swarm(n_followers);
        let node = create_node(&names.node_name(Role::Tool(tool)))?;
        let inbox = Inbox::new(&node, names.telemetry(), &settings.telemetry)?;
        Ok(Self {
            run_tag: names.run_tag(),
            inbox,
            newest_tick: None,
            drops: DropCounters::default(),
            _node: node,
        })
    }

    /// The newest valid snapshot received since the last call, if any (never blocks).
    pub fn latest(&mut self) -> Result<Option<TelemetryMsg>, RecvError> {
        let mut best: Option<TelemetryMsg> = None;
        while let Some(msg) = self.inbox.next()? {
            if let Err(reason) = msg.check(self.run_tag, None) {
                self.drops.count(reason);
            } else if self.newest_tick.is_some_and(|t| msg.tick < t)
                || best.is_some_and(|b| msg.tick < b.tick)
            {
                self.drops.count(DropReason::StaleTick);
            } else {
                best = Some(msg);
            }
        }
        if let Some(b) = &best {
            self.newest_tick = Some(b.tick);
        }
        Ok(best)
    }

    /// Samples dropped so far.
    pub fn drops(&self) -> DropCounters {
        self.drops
    }
}
