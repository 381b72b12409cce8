//! The wake-up hop alone: a two-process ping-pong of events only (no payload), each side
//! sleeping in the kernel (`blocking_wait`) until the other notifies it, over
//!
//! * [`EventKind::Ipc`]: the event of an iceoryx2 `ipc::Service` (the event the iceoryx2
//!   transport wakes its processes with; a unix-datagram trigger), and
//! * [`EventKind::Semaphore`]: iceoryx2-cal's `SemaphoreShmCountingBitSet` event (a
//!   process-shared POSIX semaphore in shared memory; `blocking_wait` is `sem_wait`), and
//! * [`EventKind::Futex`]: the iceoryx2 backend's futex wake-up table
//!   ([`ptswarm_transport_iceoryx2::wake`], what the transport uses now; each side blocks in
//!   `FUTEX_WAIT` until notified).
//!
//! The server is `ptswarm event-ping-pong-server` (a child), the client runs in the benchmark
//! process. Both block with `blocking_wait`: a hung peer is stopped by PID by the benchmark
//! (the server also dies with its parent, `PR_SET_PDEATHSIG`).

use std::time::{Duration, Instant};

use iceoryx2::prelude::{
    ipc, EventId, NodeBuilder, SemanticString, ServiceName, SignalHandlingMode,
};
use iceoryx2_cal::event::event_state::EventState;
use iceoryx2_cal::event::{
    Event, FileName, Listener, ListenerBuilder, NamedConceptBuilder, Notifier, NotifierBuilder,
    SemaphoreShmCountingBitSet,
};
use ptswarm_msgs::Role;
use ptswarm_transport_iceoryx2::wake::{FutexListener, FutexNotifier, WakeTable};

/// Which event implementation a ping-pong runs over.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EventKind {
    /// The event of an iceoryx2 `ipc::Service` (`ipc-event`).
    Ipc,
    /// iceoryx2-cal's semaphore event `SemaphoreShmCountingBitSet` (`sem-event`).
    Semaphore,
    /// The iceoryx2 backend's futex wake-up table (`futex-table`).
    Futex,
}

impl EventKind {
    /// Both, in table order.
    pub const ALL: [EventKind; 3] = [EventKind::Ipc, EventKind::Semaphore, EventKind::Futex];

    /// `ipc-event`, `sem-event` or `futex-table` (the name on the command line and in
    /// `bench.json`).
    pub fn as_str(self) -> &'static str {
        match self {
            EventKind::Ipc => "ipc-event",
            EventKind::Semaphore => "sem-event",
            EventKind::Futex => "futex-table",
        }
    }
}

impl core::str::FromStr for EventKind {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        EventKind::ALL
            .into_iter()
            .find(|k| k.as_str() == s)
            .ok_or_else(|| {
                format!("unknown event kind {s:?}: expected ipc-event, sem-event or futex-table")
            })
    }
}

/// The stop event id (a ping is id 0).
const STOP: usize = 1;
/// How long either side waits for the other to appear.
const CONNECT_TIMEOUT: Duration = Duration::from_secs(10);

/// One side: a listener on its own name, a notifier on the peer's.
trait Side {
    /// Notifies the peer with event id `id`; how many listeners were notified.
    fn notify(&mut self, id: usize) -> Result<usize, String>;
    /// Blocks until notified; returns the largest event id received.
    fn wait(&mut self) -> Result<usize, String>;
}

fn names(run_id: &str) -> (String, String) {
    (
        format!("ptswarm_ev_{run_id}_ping"),
        format!("ptswarm_ev_{run_id}_pong"),
    )
}

/// Retries `open` every millisecond until it succeeds or [`CONNECT_TIMEOUT`] passes.
fn retry<T, E: core::fmt::Debug>(
    what: &str,
    mut open: impl FnMut() -> Result<T, E>,
) -> Result<T, String> {
    let give_up = Instant::now() + CONNECT_TIMEOUT;
    loop {
        match open() {
            Ok(t) => return Ok(t),
            Err(e) if Instant::now() >= give_up => return Err(format!("{what}: {e:?}")),
            Err(_) => std::thread::sleep(Duration::from_millis(1)),
        }
    }
}

struct IpcSide {
    _node: iceoryx2::node::Node<ipc::Service>,
    _own: iceoryx2::service::port_factory::event::PortFactory<ipc::Service>,
    _peer: iceoryx2::service::port_factory::event::PortFactory<ipc::Service>,
    listener: iceoryx2::port::listener::Listener<ipc::Service>,
    notifier: iceoryx2::port::notifier::Notifier<ipc::Service>,
}

impl IpcSide {
    fn new(own: &str, peer: &str) -> Result<Self, String> {
        let node = NodeBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| format!("node: {e:?}"))?;
        let open = |name: &str| {
            let sn = ServiceName::new(name).map_err(|e| format!("{name}: {e:?}"))?;
            retry(name, || node.service_builder(&sn).event().open_or_create())
        };
        let own_f = open(own)?;
        let peer_f = open(peer)?;
        let listener = own_f
            .listener_builder()
            .create()
            .map_err(|e| format!("{own} listener: {e:?}"))?;
        let notifier = peer_f
            .notifier_builder()
            .create()
            .map_err(|e| format!("{peer} notifier: {e:?}"))?;
        Ok(Self {
            _node: node,
            _own: own_f,
            _peer: peer_f,
            listener,
            notifier,
        })
    }
}

impl Side for IpcSide {
    fn notify(&mut self, id: usize) -> Result<usize, String> {
        self.notifier
            .notify_with_custom_event_id(EventId::new(id))
            .map_err(|e| format!("notify: {e:?}"))
    }

    fn wait(&mut self) -> Result<usize, String> {
        let mut got = 0;
        self.listener
            .blocking_wait(|a| got = got.max(a.id.as_value()))
            .map_err(|e| format!("blocking_wait: {e:?}"))?;
        Ok(got)
    }
}

/// An iceoryx2-cal event `T` used directly: a listener on the own name, the peer's notifier.
struct CalSide<E: EventState, T: Event<E>> {
    listener: T::Listener,
    notifier: Option<T::Notifier>,
    peer: (String, FileName),
}

fn file_name(n: &str) -> Result<FileName, String> {
    FileName::new(n.as_bytes()).map_err(|e| format!("{n}: {e:?}"))
}

impl<E: EventState, T: Event<E>> CalSide<E, T> {
    fn new(own: &str, peer: &str) -> Result<Self, String> {
        let listener = T::ListenerBuilder::new(&file_name(own)?)
            .event_id_max(iceoryx2_cal::event::EventId::new(STOP))
            .create()
            .map_err(|e| format!("{own} listener: {e:?}"))?;
        Ok(Self {
            listener,
            notifier: None,
            peer: (peer.to_string(), file_name(peer)?),
        })
    }

    /// Opens the peer's notifier (once the peer's listener exists).
    fn connect(&mut self) -> Result<(), String> {
        let (name, file) = &self.peer;
        let n = retry(name, || T::NotifierBuilder::new(file).open())?;
        self.notifier = Some(n);
        Ok(())
    }
}

impl<E: EventState, T: Event<E>> Side for CalSide<E, T> {
    fn notify(&mut self, id: usize) -> Result<usize, String> {
        if self.notifier.is_none() {
            self.connect()?;
        }
        let n = self.notifier.as_ref().ok_or("not connected")?;
        n.notify(iceoryx2_cal::event::EventId::new(id))
            .map(|()| 1)
            .map_err(|e| format!("notify: {e:?}"))
    }

    fn wait(&mut self) -> Result<usize, String> {
        let mut got = 0;
        self.listener
            .blocking_wait(|a| got = got.max(a.id.as_value()))
            .map_err(|e| format!("blocking_wait: {e:?}"))?;
        Ok(got)
    }
}

/// One side over the run's futex wake-up table: it listens on its role's slot and notifies
/// the peer's; the stop is a notification of the [`STOP_ROLE`] slot, then of the peer.
struct FutexSide {
    table: std::sync::Arc<WakeTable>,
    listener: FutexListener,
    notifier: FutexNotifier,
    stop: FutexNotifier,
}

/// The slot whose notification tells the server to stop.
const STOP_ROLE: Role = Role::Tool("bench-stop");

impl FutexSide {
    fn new(run_id: &str, own: Role, peer: Role) -> Result<Self, String> {
        let table = WakeTable::open(run_id).map_err(|e| format!("wake-up table: {e}"))?;
        let err = |e: std::io::Error| e.to_string();
        Ok(Self {
            listener: table.listener(own).map_err(err)?,
            notifier: table.notifier(peer).map_err(err)?,
            stop: table.notifier(STOP_ROLE).map_err(err)?,
            table,
        })
    }
}

impl Side for FutexSide {
    fn notify(&mut self, id: usize) -> Result<usize, String> {
        if id >= STOP {
            self.stop.notify().map_err(|e| format!("notify: {e}"))?;
        }
        self.notifier
            .notify()
            .map(|()| 1)
            .map_err(|e| format!("notify: {e}"))
    }

    fn wait(&mut self) -> Result<usize, String> {
        // In slices: a peer that never comes ends the wait after CONNECT_TIMEOUT.
        let give_up = Instant::now() + CONNECT_TIMEOUT;
        loop {
            let woken = self
                .listener
                .block_for(Duration::from_millis(100), 1)
                .map_err(|e| format!("FUTEX_WAIT: {e}"))?;
            if woken {
                let stopped = self
                    .table
                    .notifications(STOP_ROLE)
                    .map_err(|e| e.to_string())?;
                return Ok(if stopped > 0 { STOP } else { 0 });
            }
            if Instant::now() >= give_up {
                return Err("no notification within the connect timeout".into());
            }
        }
    }
}

/// The server's (`server`) or the client's side of run `run_id`.
fn side(kind: EventKind, run_id: &str, server: bool) -> Result<Box<dyn Side>, String> {
    let (ping, pong) = names(run_id);
    let (own, peer) = if server { (ping, pong) } else { (pong, ping) };
    let (own_role, peer_role) = if server {
        (Role::BenchServer, Role::BenchClient)
    } else {
        (Role::BenchClient, Role::BenchServer)
    };
    Ok(match kind {
        EventKind::Ipc => Box::new(IpcSide::new(&own, &peer)?),
        EventKind::Semaphore => {
            Box::new(CalSide::<_, SemaphoreShmCountingBitSet>::new(&own, &peer)?)
        }
        EventKind::Futex => Box::new(FutexSide::new(run_id, own_role, peer_role)?),
    })
}

/// The server of run `run_id`: echoes every ping until the client's stop; returns the number
/// of pings echoed.
pub fn event_ping_pong_server(kind: EventKind, run_id: &str) -> Result<u64, String> {
    let mut side = side(kind, run_id, true)?;
    let mut served = 0;
    loop {
        if side.wait()? >= STOP {
            return Ok(served);
        }
        side.notify(0)?;
        served += 1;
    }
}

/// The client of run `run_id`: `iterations` round trips (after `iterations / 10`, at most 1000,
/// unrecorded warm-up ones), then stops the server. Each round trip in ns, in order.
pub fn event_ping_pong_client(
    kind: EventKind,
    run_id: &str,
    iterations: usize,
) -> Result<Vec<u64>, String> {
    let mut side = side(kind, run_id, false)?;
    // The first ping is repeated until it reaches the server's listener (a notification sent
    // before the listener exists is lost); its echoes are drained with the warm-up.
    retry("the server's listener", || match side.notify(0) {
        Ok(0) => Err("not there yet".to_string()),
        other => other,
    })?;
    side.wait()?;
    let warmup = (iterations / 10).min(1000);
    let mut rtts = Vec::with_capacity(iterations);
    for k in 0..warmup + iterations {
        let t0 = Instant::now();
        side.notify(0)?;
        side.wait()?;
        if k >= warmup {
            rtts.push(t0.elapsed().as_nanos() as u64);
        }
    }
    side.notify(STOP)?;
    Ok(rtts)
}
