//! Service settings derived from the swarm size, identical in every process of a run.
//!
//! iceoryx2 fixes a service's capacities when the first process creates it; every later
//! `open_or_create` must ask for at most what exists, or it fails. So every process (plant,
//! leader, followers, monitors, a C client) derives the settings from the same number, the swarm
//! size, through [`SwarmServiceSettings::for_swarm`], and opens services only through
//! [`open_publish_subscribe`] and [`open_event`].

use core::fmt::Debug;
use std::time::{Duration, Instant};

use iceoryx2::node::Node;
use iceoryx2::prelude::{ServiceName, ZeroCopySend};
use iceoryx2::service::ipc;
use iceoryx2::service::port_factory::event::PortFactory as EventFactory;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;

use crate::Iceoryx2Error;
use ptswarm_transport::Swarm;

/// Capacities of one publish-subscribe service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PubSubSettings {
    /// Publishers the service admits at once.
    pub max_publishers: usize,
    /// Subscribers the service admits at once.
    pub max_subscribers: usize,
    /// Nodes that may have the service open at once.
    pub max_nodes: usize,
    /// Samples a subscriber's queue holds per publisher; the oldest is overwritten on overflow.
    pub subscriber_buffer_size: usize,
    /// Samples a subscriber may hold (borrow) at once.
    pub subscriber_max_borrowed_samples: usize,
    /// Samples a publisher keeps to deliver to subscribers that connect later.
    pub history_size: usize,
}

/// Capacities of one event (wake-up) service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EventSettings {
    /// Notifiers the service admits at once.
    pub max_notifiers: usize,
    /// Listeners the service admits at once.
    pub max_listeners: usize,
    /// Nodes that may have the service open at once.
    pub max_nodes: usize,
}

/// The settings of every service of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SwarmServiceSettings {
    /// `uav/<i>/state`: plant → follower *i*.
    pub state: PubSubSettings,
    /// `uav/<i>/cmd`: follower *i* → plant.
    pub cmd: PubSubSettings,
    /// `uav/<i>/share` and `leader/share`: one sender → its out-neighbours.
    pub share: PubSubSettings,
    /// `clock`: plant → leader.
    pub clock: PubSubSettings,
    /// `telemetry`: plant → anyone.
    pub telemetry: PubSubSettings,
    /// `bench/ping`, `bench/pong`: benchmark client ↔ server.
    pub bench: PubSubSettings,
    /// `<role>/wake`: anyone who sent a process data → that process.
    pub wake: EventSettings,
    /// `relay/wake`: the roles of a host → its relay, one notifier per role of another host
    /// each sends to.
    pub relay_wake: EventSettings,
}

impl SwarmServiceSettings {
    /// The settings of a run of `swarm` (a number of followers converts into the shape of any
    /// graph: [`Swarm`]).
    ///
    /// * `max_publishers = 4` everywhere: the owner, a restarted owner whose dead predecessor
    ///   is not yet cleaned up, and room for a foreign publisher to be *detected and dropped*
    ///   (counted in `ptswarm_transport::DropCounters`) instead of refused with an open
    ///   error that would hide it.
    /// * point-to-point services (state, cmd, clock) admit 4 subscribers (owner, restarted
    ///   owner, 2 monitors); a share admits its most readers, [`Swarm::share_readers`] (the
    ///   graph's largest out-degree; `n` in any graph), plus 3; telemetry admits 16 readers.
    ///   A process that opens a share service of a run later must not ask for more: a tool
    ///   that knows only the number of followers opens the share services first or not at all.
    /// * `max_nodes = n + 4` everywhere: every follower, the leader, the plant and two more.
    /// * `subscriber_buffer_size = 4` (safe overflow): lock-step needs 1; the slack absorbs a
    ///   late reader and a few rogue samples without overwriting the valid one.
    /// * `history_size = 1`: a subscriber that connects after the sender's last sample (start-up
    ///   order, a rejoining follower) still gets it; the senders re-deliver it while they wait
    ///   (see `ptswarm_transport`'s crate docs, start-up and late joiners), so no start-up barrier
    ///   is needed.
    /// * wake events admit `n + 4` notifiers (every possible sender), 4 listeners, `n + 4`
    ///   nodes.
    pub fn for_swarm(swarm: impl Into<Swarm>) -> Self {
        let swarm = swarm.into();
        let n = swarm.followers().max(1);
        let point_to_point = PubSubSettings {
            max_publishers: 4,
            max_subscribers: 4,
            max_nodes: n + 4,
            subscriber_buffer_size: 4,
            subscriber_max_borrowed_samples: 2,
            history_size: 1,
        };
        Self {
            state: point_to_point,
            cmd: point_to_point,
            share: PubSubSettings {
                max_subscribers: swarm.share_readers() + 3,
                ..point_to_point
            },
            clock: point_to_point,
            telemetry: PubSubSettings {
                max_subscribers: 16,
                ..point_to_point
            },
            bench: PubSubSettings {
                max_nodes: 8,
                ..point_to_point
            },
            wake: EventSettings {
                max_notifiers: n + 4,
                max_listeners: 4,
                max_nodes: n + 4,
            },
            // Every role of a host may wake its relay for each role of another host it sends
            // to: the plant for each follower and the leader, the leader and each follower for
            // the readers of its share and the plant. Sized by the followers alone: the plant
            // opens it too, and knows no graph.
            relay_wake: EventSettings {
                max_notifiers: (n + 2) * (n + 2) + 4,
                max_listeners: 4,
                max_nodes: n + 4,
            },
        }
    }
}

/// How long [`open_publish_subscribe`] / [`open_event`] retry while another process is creating
/// or removing the same service.
pub const OPEN_RETRY_TIMEOUT: Duration = Duration::from_secs(2);

/// Opens (or creates) the publish-subscribe service `name` with payload `T` and `settings`.
///
/// Retries for up to [`OPEN_RETRY_TIMEOUT`] while the service is in flux (being created or
/// removed by another process).
pub fn open_publish_subscribe<T: Debug + ZeroCopySend>(
    node: &Node<ipc::Service>,
    name: &str,
    settings: &PubSubSettings,
) -> Result<PubSubFactory<ipc::Service, T, ()>, Iceoryx2Error> {
    let service = ServiceName::new(name).map_err(Iceoryx2Error::name(name))?;
    retry(name, || {
        node.service_builder(&service)
            .publish_subscribe::<T>()
            .max_publishers(settings.max_publishers)
            .max_subscribers(settings.max_subscribers)
            .max_nodes(settings.max_nodes)
            .subscriber_max_buffer_size(settings.subscriber_buffer_size)
            .subscriber_max_borrowed_samples(settings.subscriber_max_borrowed_samples)
            .history_size(settings.history_size)
            .enable_safe_overflow(true)
            .open_or_create()
    })
}

/// Opens (or creates) the event service `name` with `settings`.
pub fn open_event(
    node: &Node<ipc::Service>,
    name: &str,
    settings: &EventSettings,
) -> Result<EventFactory<ipc::Service>, Iceoryx2Error> {
    let service = ServiceName::new(name).map_err(Iceoryx2Error::name(name))?;
    retry(name, || {
        node.service_builder(&service)
            .event()
            .max_notifiers(settings.max_notifiers)
            .max_listeners(settings.max_listeners)
            .max_nodes(settings.max_nodes)
            .open_or_create()
    })
}

fn retry<T, E: core::error::Error + Send + Sync + 'static>(
    name: &str,
    mut attempt: impl FnMut() -> Result<T, E>,
) -> Result<T, Iceoryx2Error> {
    let give_up = Instant::now() + OPEN_RETRY_TIMEOUT;
    loop {
        match attempt() {
            Ok(v) => return Ok(v),
            // Incompatible settings or types, exhausted capacity and permissions never heal:
            // fail at once. Anything else (in flux, being created or removed) is retried.
            Err(e) if is_permanent(&format!("{e:?}")) || Instant::now() >= give_up => {
                return Err(Iceoryx2Error::Service {
                    name: name.to_owned(),
                    source: Box::new(e),
                })
            }
            Err(_) => std::thread::sleep(Duration::from_millis(5)),
        }
    }
}

/// Classifies an iceoryx2 open error by its variant name.
fn is_permanent(variant: &str) -> bool {
    [
        "Incompatible",
        "DoesNotSupport",
        "ExceedsMax",
        "InsufficientPermissions",
        "VersionMismatch",
    ]
    .iter()
    .any(|p| variant.contains(p))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn for_swarm_scales_with_the_swarm_works() {
        let sut = SwarmServiceSettings::for_swarm(64);
        assert!(sut.share.max_subscribers >= 64 + 2);
        assert!(sut.share.max_publishers >= 2);
        assert!(sut.state.max_nodes >= 64 + 4);
        assert!(sut.wake.max_notifiers >= 64 + 4);
        assert!(sut.wake.max_nodes >= 64 + 4);
        // A relay's event: the plant notifies it once per follower and the leader (65),
        // each of 64 followers once per reader of its share (up to 64) and the plant.
        assert!(sut.relay_wake.max_notifiers >= 65 + 64 * 65);
        assert!(sut.relay_wake.max_nodes >= 64 + 3);
        assert_eq!(sut, SwarmServiceSettings::for_swarm(64));
        assert_eq!(SwarmServiceSettings::for_swarm(0).state.max_nodes, 5);
    }

    #[test]
    fn for_swarm_sizes_shares_by_their_most_readers_works() {
        // A binary tree of 64: at most 2 readers per share.
        let sut = SwarmServiceSettings::for_swarm(Swarm::new(64, 2));
        assert_eq!(sut.share.max_subscribers, 2 + 3);
        // Everything else is sized by the followers, as for any graph.
        let any = SwarmServiceSettings::for_swarm(64);
        assert_eq!(any.share.max_subscribers, 64 + 3);
        assert_eq!(
            SwarmServiceSettings {
                share: any.share,
                ..sut
            },
            any
        );
    }
}
