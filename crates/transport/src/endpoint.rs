//! Building blocks shared by the three endpoints: the node, an outbox (publisher + the
//! subscriber set it last saw), an inbox (subscriber), a wake-up notifier, sample validation.

use core::fmt::Debug;

use iceoryx2::node::{Node, NodeBuilder};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::{CallbackProgression, NodeName, SignalHandlingMode, ZeroCopySend};
use iceoryx2::service::ipc;
use iceoryx2::service::port_factory::event::PortFactory as EventFactory;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use iceoryx2::service::port_factory::PortFactory;
use ptswarm_msgs::{ClockMsg, CmdMsg, PingMsg, ShareMsg, StateMsg, TelemetryMsg, LAYOUT_VERSION};

use crate::settings::{open_event, open_publish_subscribe, EventSettings, PubSubSettings};
use crate::{DropCounters, RecvError, TransportError};

/// Creates the process's node. Signal handling is left to the application (the runtime installs
/// its own Ctrl-C handler), so iceoryx2 registers none.
pub(crate) fn create_node(name: &str) -> Result<Node<ipc::Service>, TransportError> {
    let node_name = NodeName::new(name).map_err(|e| TransportError::Node {
        name: name.to_owned(),
        reason: format!("{e:?}"),
    })?;
    NodeBuilder::new()
        .name(&node_name)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| TransportError::Node {
            name: name.to_owned(),
            reason: format!("{e:?}"),
        })
}

/// A publisher and what it needs to re-deliver its history to subscribers that connect late.
pub(crate) struct Outbox<T: Debug + ZeroCopySend + 'static> {
    name: String,
    factory: PubSubFactory<ipc::Service, T, ()>,
    publisher: Publisher<ipc::Service, T, ()>,
    subscribers_seen: (usize, u128),
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Outbox<T> {
    pub(crate) fn new(
        node: &Node<ipc::Service>,
        name: String,
        settings: &PubSubSettings,
    ) -> Result<Self, TransportError> {
        let factory = open_publish_subscribe::<T>(node, &name, settings)?;
        let publisher = factory
            .publisher_builder()
            .create()
            .map_err(|e| TransportError::Port {
                name: name.clone(),
                reason: format!("{e:?}"),
            })?;
        let mut outbox = Self {
            name,
            factory,
            publisher,
            subscribers_seen: (0, 0),
        };
        outbox.subscribers_seen = outbox.subscriber_fingerprint();
        Ok(outbox)
    }

    pub(crate) fn send(&self, msg: &T) -> Result<(), TransportError> {
        self.publisher
            .send_copy(*msg)
            .map(|_| ())
            .map_err(|e| TransportError::Send {
                name: self.name.clone(),
                reason: format!("{e:?}"),
            })
    }

    fn subscriber_fingerprint(&self) -> (usize, u128) {
        let mut count = 0;
        let mut ids = 0u128;
        self.factory.dynamic_config().list_subscribers(|details| {
            count += 1;
            ids ^= details.subscriber_id.value();
            CallbackProgression::Continue
        });
        (count, ids)
    }

    /// Connects subscribers that appeared since the last send or refresh and delivers the
    /// history to them. Returns true when the subscriber set changed, so the caller wakes the
    /// receiver.
    pub(crate) fn refresh(&mut self) -> bool {
        let seen = self.subscriber_fingerprint();
        if seen == self.subscribers_seen {
            return false;
        }
        self.subscribers_seen = seen;
        // A failed connection is retried on the next refresh or send.
        let _ = self.publisher.update_connections();
        true
    }

    pub(crate) fn number_of_subscribers(&self) -> usize {
        self.factory.dynamic_config().number_of_subscribers()
    }
}

/// A subscriber.
pub(crate) struct Inbox<T: Debug + ZeroCopySend + 'static> {
    name: String,
    _factory: PubSubFactory<ipc::Service, T, ()>,
    subscriber: Subscriber<ipc::Service, T, ()>,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Inbox<T> {
    pub(crate) fn new(
        node: &Node<ipc::Service>,
        name: String,
        settings: &PubSubSettings,
    ) -> Result<Self, TransportError> {
        let factory = open_publish_subscribe::<T>(node, &name, settings)?;
        let subscriber = factory
            .subscriber_builder()
            .buffer_size(settings.subscriber_buffer_size)
            .history_request(settings.history_size)
            .create()
            .map_err(|e| TransportError::Port {
                name: name.clone(),
                reason: format!("{e:?}"),
            })?;
        Ok(Self {
            name,
            _factory: factory,
            subscriber,
        })
    }

    /// The next sample, copied out of shared memory (the sample is released at once).
    pub(crate) fn next(&self) -> Result<Option<T>, RecvError> {
        match self.subscriber.receive() {
            Ok(Some(sample)) => Ok(Some(*sample)),
            Ok(None) => Ok(None),
            Err(e) => Err(RecvError::Transport(format!(
                "receive on {} failed: {e:?}",
                self.name
            ))),
        }
    }
}

/// A notifier on another process's wake-up event.
pub(crate) struct Wake {
    name: String,
    _factory: EventFactory<ipc::Service>,
    notifier: Notifier<ipc::Service>,
}

impl Wake {
    pub(crate) fn new(
        node: &Node<ipc::Service>,
        name: String,
        settings: &EventSettings,
    ) -> Result<Self, TransportError> {
        let factory = open_event(node, &name, settings)?;
        let notifier = factory
            .notifier_builder()
            .create()
            .map_err(|e| TransportError::Port {
                name: name.clone(),
                reason: format!("{e:?}"),
            })?;
        Ok(Self {
            name,
            _factory: factory,
            notifier,
        })
    }

    /// Wakes the listener. Cheap when the listener has not consumed the previous wake-up (a
    /// spinning receiver): iceoryx2 then skips the socket write.
    pub(crate) fn notify(&self) -> Result<(), TransportError> {
        self.notifier
            .notify()
            .map(|_| ())
            .map_err(|e| TransportError::Notify {
                name: self.name.clone(),
                reason: format!("{e:?}"),
            })
    }
}

/// Why a sample was dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum DropReason {
    ForeignRun,
    StaleTick,
    FutureTick,
    NonFinite,
    BadLayout,
    WrongSender,
}

impl DropCounters {
    pub(crate) fn count(&mut self, reason: DropReason) {
        let counter = match reason {
            DropReason::ForeignRun => &mut self.foreign_run,
            DropReason::StaleTick => &mut self.stale_tick,
            DropReason::FutureTick => &mut self.future_tick,
            DropReason::NonFinite => &mut self.non_finite,
            DropReason::BadLayout => &mut self.bad_layout,
            DropReason::WrongSender => &mut self.wrong_sender,
        };
        *counter += 1;
    }
}

/// A payload a receiver can check before looking at its tick.
pub(crate) trait Checked {
    fn layout_version(&self) -> u32;
    fn run_tag(&self) -> u64;
    /// The vehicle or sender index the sample claims, if the payload has one.
    fn origin(&self) -> Option<u32>;
    fn finite(&self) -> bool;

    /// Checks layout version, run tag, origin and finiteness, in that order.
    fn check(&self, run_tag: u64, origin: Option<u32>) -> Result<(), DropReason> {
        if self.layout_version() != LAYOUT_VERSION {
            Err(DropReason::BadLayout)
        } else if self.run_tag() != run_tag {
            Err(DropReason::ForeignRun)
        } else if origin.is_some() && self.origin() != origin {
            Err(DropReason::WrongSender)
        } else if !self.finite() {
            Err(DropReason::NonFinite)
        } else {
            Ok(())
        }
    }
}

macro_rules! checked {
    ($t:ty, $origin:expr, $finite:expr) => {
        impl Checked for $t {
            fn layout_version(&self) -> u32 {
                self.layout_version
            }
            fn run_tag(&self) -> u64 {
                self.run_tag
            }
            fn origin(&self) -> Option<u32> {
                #[allow(clippy::redundant_closure_call)]
                ($origin)(self)
            }
            fn finite(&self) -> bool {
                #[allow(clippy::redundant_closure_call)]
                ($finite)(self)
            }
        }
    };
}

checked!(
    StateMsg,
    |m: &StateMsg| Some(m.vehicle),
    StateMsg::is_finite
);
checked!(CmdMsg, |m: &CmdMsg| Some(m.vehicle), CmdMsg::is_finite);
checked!(ShareMsg, |m: &ShareMsg| Some(m.sender), ShareMsg::is_finite);
checked!(ClockMsg, |_: &ClockMsg| None, ClockMsg::is_finite);
checked!(
    TelemetryMsg,
    |_: &TelemetryMsg| None,
    TelemetryMsg::is_finite
);
checked!(PingMsg, |_: &PingMsg| None, |_: &PingMsg| true);

/// Index as the `u32` carried in `vehicle` / `sender` fields.
pub(crate) fn index_u32(i: usize) -> u32 {
    u32::try_from(i).unwrap_or(u32::MAX - 1)
}

/// A payload that belongs to a tick.
pub(crate) trait Ticked {
    fn tick(&self) -> u64;
}

impl Ticked for StateMsg {
    fn tick(&self) -> u64 {
        self.tick
    }
}

impl Ticked for ClockMsg {
    fn tick(&self) -> u64 {
        self.tick
    }
}

/// Drains `inbox`, keeping in `best` the newest valid sample with `tick_at_least <= tick <=
/// tick_at_most`; older and superseded samples count as stale, later ones as future.
#[allow(clippy::too_many_arguments)]
pub(crate) fn take_newest<T: Debug + ZeroCopySend + Copy + Checked + Ticked + 'static>(
    inbox: &Inbox<T>,
    run_tag: u64,
    origin: Option<u32>,
    tick_at_least: u64,
    tick_at_most: u64,
    best: &mut Option<T>,
    drops: &mut DropCounters,
) -> Result<(), RecvError> {
    while let Some(msg) = inbox.next()? {
        if let Err(reason) = msg.check(run_tag, origin) {
            drops.count(reason);
        } else if msg.tick() < tick_at_least {
            drops.count(DropReason::StaleTick);
        } else if msg.tick() > tick_at_most {
            drops.count(DropReason::FutureTick);
        } else {
            match best {
                Some(b) if b.tick() > msg.tick() => drops.count(DropReason::StaleTick),
                Some(_) => {
                    drops.count(DropReason::StaleTick);
                    *best = Some(msg);
                }
                None => *best = Some(msg),
            }
        }
    }
    Ok(())
}

/// Liveness of the plant, as seen by a follower or the leader.
pub(crate) struct PlantLiveness {
    name: String,
    seen_alive: bool,
}

impl PlantLiveness {
    pub(crate) fn new(names: &ptswarm_msgs::ServiceNames) -> Self {
        Self {
            name: names.node_name(ptswarm_msgs::Role::Plant),
            seen_alive: false,
        }
    }

    pub(crate) fn alive(&mut self) -> bool {
        let alive = crate::resources::node_alive(&self.name);
        self.seen_alive |= alive;
        alive
    }

    /// `Err(PeerLost)` when the plant was seen alive before and is not any more; a plant that
    /// has not started yet is not lost.
    pub(crate) fn check(&mut self) -> Result<(), RecvError> {
        if !self.alive() && self.seen_alive {
            Err(RecvError::PeerLost(self.name.clone()))
        } else {
            Ok(())
        }
    }
}
