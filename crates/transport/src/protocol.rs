//! The building blocks every endpoint is made of, written once for every backend: the node,
//! an outbox (publisher + the notifiers of its readers), an inbox (subscriber + the checks),
//! drop reasons, liveness of the plant and of the plant's peers.

use std::collections::BTreeSet;

use ptswarm_msgs::{Message, Role, ServiceNames, LAYOUT_VERSION};

use crate::backend::{
    Backend, BackendNode, Channel, Incoming, Liveness, Notify, Publish, Sender, Subscribe, Swarm,
};
use crate::error::{Operation, RecvError, TransportError};
use crate::wait::Waiter;
use crate::{DropCounters, WaitStrategy};

/// Why a sample was dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DropReason {
    /// `run_tag` of another run.
    ForeignRun,
    /// Older than the tick being collected, or superseded.
    StaleTick,
    /// Newer than the receiver expects (beyond its tick window, see [`check`]).
    FutureTick,
    /// A non-finite `f64` field.
    NonFinite,
    /// An unknown `layout_version`, or bytes that are no payload of the channel.
    BadLayout,
    /// The claimed vehicle / sender (the payload's own `vehicle` / `sender` field) is not the
    /// channel's writer.
    WrongSender,
    /// Valid in every field, tick included, but the link proves that it does not come from
    /// the channel's writer (another role, or no role of the run: [`Trust::Untrusted`]).
    UntrustedPublisher,
}

impl DropCounters {
    /// Counts one drop.
    pub fn count(&mut self, reason: DropReason) {
        let counter = match reason {
            DropReason::ForeignRun => &mut self.foreign_run,
            DropReason::StaleTick => &mut self.stale_tick,
            DropReason::FutureTick => &mut self.future_tick,
            DropReason::NonFinite => &mut self.non_finite,
            DropReason::BadLayout => &mut self.bad_layout,
            DropReason::WrongSender => &mut self.wrong_sender,
            DropReason::UntrustedPublisher => &mut self.untrusted_publisher,
        };
        *counter += 1;
    }
}

/// What the link's proof ([`Sender`]) says about a sample, against its channel's writer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Trust {
    /// The link proves the channel's writer sent it.
    Writer,
    /// The link proves nothing ([`Sender::Unknown`]): the sample gets the content and tick
    /// checks only.
    Unproven,
    /// The link proves another role, or no role of the run, sent it: dropped as
    /// [`DropReason::UntrustedPublisher`] once it passed every other check.
    Untrusted,
}

/// What `sender` proves for a sample of `channel`.
pub fn trust(sender: Sender, channel: Channel) -> Trust {
    match sender {
        Sender::Role(r) if r == channel.writer() => Trust::Writer,
        Sender::Unknown => Trust::Unproven,
        Sender::Role(_) | Sender::Outsider => Trust::Untrusted,
    }
}

/// Checks a sample's content: layout version, run tag, claimed origin and finiteness, in that
/// order.
///
/// The order of all checks a receiver makes, each drop counted under the first that fails:
///
/// 1. content ([`check`]): [`BadLayout`](DropReason::BadLayout),
///    [`ForeignRun`](DropReason::ForeignRun), [`WrongSender`](DropReason::WrongSender) (the
///    payload's own `vehicle` / `sender` field), [`NonFinite`](DropReason::NonFinite);
/// 2. the tick window: [`StaleTick`](DropReason::StaleTick) below it,
///    [`FutureTick`](DropReason::FutureTick) beyond it. A follower expects the state of tick
///    `k` (`tick_at_least`, a re-offer of the tick it answered) or `k + 1`, the shares of the
///    tick it collects (held: `k + 1` only), the plant the commands of its tick, the leader
///    the clock of `k` or `k + 1`. Beyond the window only a re-synchronisation passes: a
///    follower's first state, the plant's END, a state that tells a follower it was declared
///    lost (`REJOIN_ALLOWED`: the plant went on without it), the leader's first clock, and a
///    clock ahead of the window for the second time, of the same tick or later (the plant went
///    on while the leader lagged, and may wait there for its share);
/// 3. publisher identity ([`trust`]): [`UntrustedPublisher`](DropReason::UntrustedPublisher)
///    when the link proves another role or no role of the run sent it.
///
/// So a sample is counted as untrusted exactly when it is valid in every field, and garbage
/// keeps its own reason whoever sent it.
pub fn check<M: Message>(msg: &M, run_tag: u64, channel: Channel) -> Result<(), DropReason> {
    let origin = match channel {
        Channel::State(i) | Channel::Cmd(i) | Channel::Share(Some(i)) => Some(index_u32(i)),
        Channel::Share(None) => Some(ptswarm_msgs::LEADER_INDEX),
        _ => None,
    };
    if msg.layout_version() != LAYOUT_VERSION {
        Err(DropReason::BadLayout)
    } else if msg.run_tag() != run_tag {
        Err(DropReason::ForeignRun)
    } else if origin.is_some() && msg.origin() != origin {
        Err(DropReason::WrongSender)
    } else if !msg.finite() {
        Err(DropReason::NonFinite)
    } else {
        Ok(())
    }
}

/// Index as the `u32` carried in `vehicle` / `sender` fields.
pub(crate) fn index_u32(i: usize) -> u32 {
    u32::try_from(i).unwrap_or(u32::MAX - 1)
}

/// What every endpoint has: names, its wait loop, its counters and its node (dropped last).
pub(crate) struct Endpoint<B: Backend> {
    pub(crate) names: ServiceNames,
    pub(crate) run_tag: u64,
    pub(crate) role: Role,
    pub(crate) waiter: Waiter<<B::Node as BackendNode>::Listener>,
    pub(crate) drops: DropCounters,
    pub(crate) node: B::Node,
}

pub(crate) fn backend_err<B: Backend>(
    operation: Operation,
) -> impl FnOnce(crate::error::BackendError) -> TransportError {
    move |source| TransportError::Backend {
        backend: B::NAME,
        operation,
        source,
    }
}

pub(crate) fn recv_err<B: Backend>(
    operation: Operation,
) -> impl FnOnce(crate::error::BackendError) -> RecvError {
    move |source| RecvError::Backend {
        backend: B::NAME,
        operation,
        source,
    }
}

impl<B: Backend> Endpoint<B> {
    /// Creates the node of `role` and its listener.
    pub(crate) fn new(
        run_id: &str,
        role: Role,
        swarm: Swarm,
        wait: WaitStrategy,
    ) -> Result<Self, TransportError> {
        let names = ServiceNames::new(run_id)?;
        let mut node = B::open_node(&names, role, swarm)
            .map_err(backend_err::<B>(Operation::OpenNode(role)))?;
        // The listener first: every sample that arrives after a subscriber exists is then
        // followed by a wake-up this listener sees.
        let listener = node
            .listener()
            .map_err(backend_err::<B>(Operation::OpenListener))?;
        Ok(Self {
            run_tag: names.run_tag(),
            names,
            role,
            waiter: Waiter::new(wait, listener, B::NAME),
            drops: DropCounters::default(),
            node,
        })
    }

    pub(crate) fn outbox<M: Message>(
        &mut self,
        channel: Channel,
        readers: &[Role],
        wake: bool,
    ) -> Result<Outbox<B, M>, TransportError> {
        let publisher = self
            .node
            .publisher(channel, readers)
            .map_err(backend_err::<B>(Operation::OpenPublisher(channel)))?;
        let wakes = readers
            .iter()
            .filter(|_| wake)
            .map(|r| {
                self.node
                    .notifier(*r)
                    .map(|n| (*r, n))
                    .map_err(backend_err::<B>(Operation::OpenNotifier(*r)))
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Outbox {
            channel,
            publisher,
            wakes,
        })
    }

    pub(crate) fn inbox<M: Message>(
        &mut self,
        channel: Channel,
    ) -> Result<Inbox<B, M>, TransportError> {
        let subscriber = self
            .node
            .subscriber(channel)
            .map_err(backend_err::<B>(Operation::OpenSubscriber(channel)))?;
        Ok(Inbox {
            channel,
            subscriber,
        })
    }

    pub(crate) fn node_name(&self) -> String {
        self.names.node_name(self.role)
    }
}

type Pub<B, M> = <<B as Backend>::Node as BackendNode>::Publisher<M>;
type Sub<B, M> = <<B as Backend>::Node as BackendNode>::Subscriber<M>;
type Notifier<B> = <<B as Backend>::Node as BackendNode>::Notifier;

/// A publisher and the notifiers of its readers.
pub(crate) struct Outbox<B: Backend, M: Message> {
    channel: Channel,
    publisher: Pub<B, M>,
    wakes: Vec<(Role, Notifier<B>)>,
}

impl<B: Backend, M: Message> Outbox<B, M> {
    /// Sends `msg` and wakes every reader.
    pub(crate) fn send(&mut self, msg: &M) -> Result<(), TransportError> {
        self.publisher
            .send(msg)
            .map_err(backend_err::<B>(Operation::Send(self.channel)))?;
        self.wake()
    }

    /// Sends a sample filled in place and wakes every reader.
    pub(crate) fn send_with(&mut self, fill: &mut dyn FnMut(&mut M)) -> Result<(), TransportError> {
        self.publisher
            .send_with(fill)
            .map_err(backend_err::<B>(Operation::Send(self.channel)))?;
        self.wake()
    }

    fn wake(&mut self) -> Result<(), TransportError> {
        for (role, wake) in &mut self.wakes {
            wake.notify()
                .map_err(backend_err::<B>(Operation::Notify(*role)))?;
        }
        Ok(())
    }

    /// Re-delivers history to late readers and wakes them (failures retried next time);
    /// true when something was re-delivered.
    pub(crate) fn refresh(&mut self) -> bool {
        let again = self.publisher.refresh();
        if again {
            for (_, wake) in &mut self.wakes {
                let _ = wake.notify();
            }
        }
        again
    }

    pub(crate) fn subscribers(&self) -> usize {
        self.publisher.subscribers()
    }
}

/// One notifier for the readers of several outboxes ([`BackendNode::group_notifier`]), sent
/// once after they all sent: the plant's tick wakes every follower and the leader in one go.
pub(crate) struct GroupWake<B: Backend> {
    notifier: Notifier<B>,
    /// Something was sent since the last wake-up.
    due: bool,
}

impl<B: Backend> GroupWake<B> {
    pub(crate) fn new(notifier: Notifier<B>) -> Self {
        Self {
            notifier,
            due: false,
        }
    }

    /// Something was sent: the next [`GroupWake::flush`] wakes the group.
    pub(crate) fn owe(&mut self) {
        self.due = true;
    }

    /// Wakes the group if something was sent since the last wake-up.
    pub(crate) fn flush(&mut self) -> Result<(), crate::error::BackendError> {
        if std::mem::take(&mut self.due) {
            self.notifier.notify()?;
        }
        Ok(())
    }
}

/// A subscriber and the checks of its channel.
pub(crate) struct Inbox<B: Backend, M: Message> {
    pub(crate) channel: Channel,
    subscriber: Sub<B, M>,
}

impl<B: Backend, M: Message> Inbox<B, M> {
    /// The next sample whose content passes [`check`], with what the link proves of its
    /// sender; failures are counted in `drops`. The caller checks the tick, then the trust.
    pub(crate) fn next_checked(
        &mut self,
        run_tag: u64,
        drops: &mut DropCounters,
    ) -> Result<Option<(M, Trust)>, RecvError> {
        loop {
            match self
                .subscriber
                .next()
                .map_err(recv_err::<B>(Operation::Receive(self.channel)))?
            {
                None => return Ok(None),
                Some(Incoming::Rejected(reason)) => drops.count(reason),
                Some(Incoming::Sample(msg, sender)) => match check(&msg, run_tag, self.channel) {
                    Ok(()) => return Ok(Some((msg, trust(sender, self.channel)))),
                    Err(reason) => drops.count(reason),
                },
            }
        }
    }

    /// The next sample that passes [`check`] and is not [`Trust::Untrusted`], for channels
    /// without a tick window (telemetry, benchmarks); failures are counted in `drops`.
    pub(crate) fn next_valid(
        &mut self,
        run_tag: u64,
        drops: &mut DropCounters,
    ) -> Result<Option<M>, RecvError> {
        while let Some((msg, trust)) = self.next_checked(run_tag, drops)? {
            if trust == Trust::Untrusted {
                drops.count(DropReason::UntrustedPublisher);
            } else {
                return Ok(Some(msg));
            }
        }
        Ok(None)
    }

    /// Drains the inbox, keeping in `best` the newest valid, trusted sample of the window
    /// `tick_at_least ..= tick_at_most`, or beyond it when `resync` (asked of every sample
    /// beyond, the untrusted too: it must not let those move its own state) admits it. Below
    /// the window and superseded samples count as stale, beyond as future, then untrusted
    /// publishers as such.
    pub(crate) fn take_newest(
        &mut self,
        run_tag: u64,
        tick_at_least: u64,
        tick_at_most: u64,
        mut resync: impl FnMut(&M, Trust) -> bool,
        best: &mut Option<M>,
        drops: &mut DropCounters,
    ) -> Result<(), RecvError> {
        while let Some((msg, trust)) = self.next_checked(run_tag, drops)? {
            let tick = msg.tick().unwrap_or(0);
            if tick < tick_at_least {
                drops.count(DropReason::StaleTick);
            } else if tick > tick_at_most && !resync(&msg, trust) {
                drops.count(DropReason::FutureTick);
            } else if trust == Trust::Untrusted {
                drops.count(DropReason::UntrustedPublisher);
            } else {
                match best {
                    Some(b) if b.tick().unwrap_or(0) > tick => drops.count(DropReason::StaleTick),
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
}

/// Liveness of the plant, as seen by a follower or the leader.
#[derive(Debug, Default)]
pub(crate) struct PlantLiveness {
    seen_alive: bool,
}

impl PlantLiveness {
    pub(crate) fn alive(&mut self, node: &impl BackendNode) -> bool {
        let alive = node.liveness(Role::Plant) == Liveness::Alive;
        if alive {
            self.seen_alive = true;
        }
        alive
    }

    /// `Err(PeerLost)` when the plant was seen alive before and is not any more; a plant that
    /// has not started yet is not lost.
    ///
    /// Written with the earlier sighting read first, on purpose: as `self.seen_alive |= alive`
    /// in [`Self::alive`] and `!self.alive(node) && self.seen_alive` here, rustc 1.95's MIR
    /// GVN pass (release builds, opt-level 2 and 3; not the tests' debug build) compiled
    /// `seen_alive` as always true once inlined into a wait loop, and a follower waiting for
    /// a plant not yet started got `PeerLost(Plant)` at its first liveness check (the
    /// conformance test `impersonation` failed in release on every backend). rustc 1.100
    /// compiles both forms correctly; `.ci/run` runs this crate's tests in release too.
    pub(crate) fn check(&mut self, node: &impl BackendNode) -> Result<(), RecvError> {
        let seen_before = self.seen_alive;
        if self.alive(node) || !seen_before {
            Ok(())
        } else {
            Err(RecvError::PeerLost(Role::Plant))
        }
    }
}

/// Watches the followers and the leader of one run for peers that die (the plant's
/// `dead_peers`). Other roles (tools, monitors, benchmarks) may come and go unreported.
#[derive(Debug, Default)]
pub(crate) struct PeerWatch {
    /// Peers seen alive and not yet reported lost.
    seen: BTreeSet<Role>,
    /// Dead peers already reported (their cleanup may still be pending elsewhere).
    reported: BTreeSet<Role>,
}

impl PeerWatch {
    /// Roles of peers that died (whose resources are removed here) or vanished since the last
    /// call, sorted. Each loss is reported once; a restarted peer is watched afresh.
    pub(crate) fn poll(&mut self, node: &impl BackendNode) -> Vec<Role> {
        let Ok(peers) = node.peers() else {
            return Vec::new();
        };
        let watched = |r: &Role| matches!(r, Role::Follower(_) | Role::Leader);
        let alive: BTreeSet<Role> = peers
            .iter()
            .filter(|(r, l)| watched(r) && *l == Liveness::Alive)
            .map(|(r, _)| *r)
            .collect();
        let dead: BTreeSet<Role> = peers
            .iter()
            .filter(|(r, l)| watched(r) && *l == Liveness::Dead)
            .map(|(r, _)| *r)
            .collect();
        let mut lost = Vec::new();
        for role in &dead {
            self.seen.remove(role);
            node.remove_dead(*role);
            if self.reported.insert(*role) {
                lost.push(*role);
            }
        }
        for role in &alive {
            if !dead.contains(role) {
                self.reported.remove(role);
            }
            self.seen.insert(*role);
        }
        let vanished: Vec<Role> = self
            .seen
            .iter()
            .filter(|r| !alive.contains(*r) && !dead.contains(*r))
            .copied()
            .collect();
        for role in vanished {
            self.seen.remove(&role);
            lost.push(role);
        }
        lost.sort();
        lost.dedup();
        lost
    }
}
