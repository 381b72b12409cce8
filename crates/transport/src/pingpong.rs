//! The raw round-trip benchmark: the latency floor under every tick.
//!
//! The client publishes a [`PingMsg`] on `bench/ping` and wakes `bench/server/wake`; the server
//! echoes it on `bench/pong` and wakes `bench/client/wake`; the client measures the round trip
//! with [`now_ns`](crate::now_ns()). Both sides wait with the same [`WaitStrategy`] machinery as
//! the lock-step endpoints, so the figures are those of one hop of a tick, there and back.
//!
//! ```no_run
//! use ptswarm_transport::{ping_pong_client, ping_pong_server, pingpong::summarize, WaitStrategy};
//! // process 1
//! let served = ping_pong_server("bench1", WaitStrategy::Spin).unwrap();
//! // process 2
//! let rtts = ping_pong_client("bench1", WaitStrategy::Spin, 10_000).unwrap();
//! println!("{:?}", summarize(&rtts));
//! ```

use std::time::{Duration, Instant};

use iceoryx2::node::Node;
use iceoryx2::service::ipc;
use ptswarm_msgs::{PingMsg, Role, ServiceNames};

use crate::endpoint::{create_node, Checked, Inbox, Outbox, Wake};
use crate::settings::SwarmServiceSettings;
use crate::wait::Waiter;
use crate::{now_ns, RecvError, TransportError, WaitStrategy};

/// The server returns when no ping arrived for this long.
pub const SERVER_IDLE_TIMEOUT: Duration = Duration::from_secs(30);
/// How long the client waits for the server to appear.
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(10);
/// How long either side waits for one message.
pub const HOP_TIMEOUT: Duration = Duration::from_secs(2);

/// Why a ping-pong run failed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PingPongError {
    /// The endpoint could not be set up or could not send.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// A ping or pong did not arrive.
    #[error("ping-pong wait failed: {0}")]
    Recv(#[from] RecvError),
    /// No server subscribed within [`CONNECT_TIMEOUT`].
    #[error("no ping-pong server appeared within {0:?}")]
    NoServer(Duration),
}

struct Side {
    run_tag: u64,
    waiter: Waiter,
    inbox: Inbox<PingMsg>,
    outbox: Outbox<PingMsg>,
    peer_wake: Wake,
    _node: Node<ipc::Service>,
}

impl Side {
    fn new(run_id: &str, me: Role, wait: WaitStrategy) -> Result<Self, TransportError> {
        let names = ServiceNames::new(run_id)?;
        let settings = SwarmServiceSettings::for_swarm(1);
        let (peer, inbox, outbox) = match me {
            Role::BenchServer => (Role::BenchClient, names.bench_ping(), names.bench_pong()),
            _ => (Role::BenchServer, names.bench_pong(), names.bench_ping()),
        };
        let node = create_node(&names.node_name(me))?;
        let waiter = Waiter::new(&node, names.wake(me), &settings.wake, wait)?;
        Ok(Self {
            run_tag: names.run_tag(),
            waiter,
            inbox: Inbox::new(&node, inbox, &settings.bench)?,
            outbox: Outbox::new(&node, outbox, &settings.bench)?,
            peer_wake: Wake::new(&node, names.wake(peer), &settings.wake)?,
            _node: node,
        })
    }

    fn send(&self, msg: &PingMsg) -> Result<(), TransportError> {
        self.outbox.send(msg)?;
        self.peer_wake.notify()
    }

    fn recv(
        &self,
        timeout: Duration,
        want: impl Fn(&PingMsg) -> bool,
    ) -> Result<PingMsg, RecvError> {
        let mut got = None;
        self.waiter.wait(Instant::now() + timeout, |_| {
            while let Some(msg) = self.inbox.next()? {
                if msg.check(self.run_tag, None).is_ok() && want(&msg) {
                    got = Some(msg);
                    return Ok(true);
                }
            }
            Ok(false)
        })?;
        got.ok_or(RecvError::Timeout)
    }
}

/// Echoes pings of run `run_id` until the client sends [`PingMsg::STOP`] or no ping arrives for
/// [`SERVER_IDLE_TIMEOUT`]; returns how many pings it echoed.
pub fn ping_pong_server(run_id: &str, wait: WaitStrategy) -> Result<u64, PingPongError> {
    let side = Side::new(run_id, Role::BenchServer, wait)?;
    let mut served = 0;
    loop {
        let ping = match side.recv(SERVER_IDLE_TIMEOUT, |_| true) {
            Ok(ping) => ping,
            Err(RecvError::Timeout) => return Ok(served),
            Err(e) => return Err(e.into()),
        };
        if ping.seq == PingMsg::STOP {
            return Ok(served);
        }
        side.send(&ping)?;
        served += 1;
    }
}

/// Sends `iterations` pings to the server of run `run_id` (after `iterations / 10`, at most
/// 1000, unrecorded warm-up pings), then stops the server. Returns each round trip in
/// nanoseconds, in order.
pub fn ping_pong_client(
    run_id: &str,
    wait: WaitStrategy,
    iterations: usize,
) -> Result<Vec<u64>, PingPongError> {
    let side = Side::new(run_id, Role::BenchClient, wait)?;
    let give_up = Instant::now() + CONNECT_TIMEOUT;
    while side.outbox.number_of_subscribers() == 0 {
        if Instant::now() >= give_up {
            return Err(PingPongError::NoServer(CONNECT_TIMEOUT));
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    let warmup = (iterations / 10).min(1000);
    let mut rtts = Vec::with_capacity(iterations);
    let mut ping = PingMsg {
        run_tag: side.run_tag,
        ..PingMsg::default()
    };
    for seq in 0..(warmup + iterations) as u64 {
        ping.seq = seq;
        ping.stamp_ns = now_ns();
        side.send(&ping)?;
        side.recv(HOP_TIMEOUT, |m| m.seq == seq)?;
        let rtt = now_ns() - ping.stamp_ns;
        if seq >= warmup as u64 {
            rtts.push(rtt);
        }
    }
    ping.seq = PingMsg::STOP;
    side.send(&ping)?;
    Ok(rtts)
}

/// Order statistics of a set of round trips, ns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Summary {
    /// Number of samples.
    pub count: usize,
    /// Fastest.
    pub min: u64,
    /// Median.
    pub p50: u64,
    /// 99th percentile.
    pub p99: u64,
    /// Slowest.
    pub max: u64,
}

/// Min, p50 (nearest rank), p99 and max of `samples`.
pub fn summarize(samples: &[u64]) -> Summary {
    if samples.is_empty() {
        return Summary::default();
    }
    let mut sorted = samples.to_vec();
    sorted.sort_unstable();
    let rank = |p: f64| {
        let r = ((p / 100.0) * sorted.len() as f64).ceil() as usize;
        sorted[r.clamp(1, sorted.len()) - 1]
    };
    Summary {
        count: sorted.len(),
        min: sorted[0],
        p50: rank(50.0),
        p99: rank(99.0),
        max: sorted[sorted.len() - 1],
    }
}
