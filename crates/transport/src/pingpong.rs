//! The raw round-trip benchmark: the latency floor under every tick, over any backend.
//!
//! The client publishes a [`PingMsg`] on [`Channel::BenchPing`] and wakes the server; the
//! server echoes it on [`Channel::BenchPong`] and wakes the client; the client measures the
//! round trip with [`now_ns`](crate::now_ns()). Both sides wait with the same
//! [`WaitStrategy`] loop as the lock-step endpoints, so the figures are those of one hop of a
//! tick, there and back.
//!
//! ```no_run
//! use ptswarm_transport::inproc::InProcess;
//! use ptswarm_transport::pingpong::{ping_pong_client, ping_pong_server, RoundTripStats};
//! use ptswarm_transport::WaitStrategy;
//! let server = std::thread::spawn(|| ping_pong_server::<InProcess>("bench1", WaitStrategy::Yield));
//! let rtts = ping_pong_client::<InProcess>("bench1", WaitStrategy::Yield, 10_000).unwrap();
//! println!("{:?}", RoundTripStats::of(&rtts));
//! # server.join().unwrap().unwrap();
//! ```

use std::time::{Duration, Instant};

use ptswarm_msgs::{PingMsg, Role};

use crate::backend::{Backend, Channel};
use crate::error::{RecvError, TransportError};
use crate::protocol::{Endpoint, Inbox, Outbox};
use crate::{now_ns, WaitStrategy};

/// The server returns when no ping arrived for this long.
pub const SERVER_IDLE_TIMEOUT: Duration = Duration::from_secs(30);
/// How long the client waits for the server to appear.
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(10);
/// How long either side waits for one message.
pub const HOP_TIMEOUT: Duration = Duration::from_secs(2);

/// Why a ping-pong run failed.
#[derive(Debug, thiserror::Error)]
pub enum PingPongError {
    /// The endpoint could not be set up or could not send.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// A ping or pong did not arrive.
    #[error("ping-pong wait failed: {0}")]
    Recv(#[from] RecvError),
    /// No server connected within [`CONNECT_TIMEOUT`].
    #[error("no ping-pong server appeared within {0:?}")]
    NoServer(Duration),
}

struct Side<B: Backend> {
    inbox: Inbox<B, PingMsg>,
    outbox: Outbox<B, PingMsg>,
    ep: Endpoint<B>,
}

impl<B: Backend> Side<B> {
    fn new(run_id: &str, me: Role, wait: WaitStrategy) -> Result<Self, TransportError> {
        let (peer, inbox, outbox) = match me {
            Role::BenchServer => (Role::BenchClient, Channel::BenchPing, Channel::BenchPong),
            _ => (Role::BenchServer, Channel::BenchPong, Channel::BenchPing),
        };
        let mut ep = Endpoint::<B>::new(run_id, me, 1.into(), wait)?;
        Ok(Self {
            inbox: ep.inbox(inbox)?,
            outbox: ep.outbox(outbox, &[peer], true)?,
            ep,
        })
    }

    fn recv(
        &mut self,
        timeout: Duration,
        want: impl Fn(&PingMsg) -> bool,
    ) -> Result<PingMsg, RecvError> {
        let mut got = None;
        let Self { inbox, ep, .. } = self;
        let Endpoint {
            run_tag,
            waiter,
            drops,
            ..
        } = ep;
        waiter.wait(Instant::now() + timeout, |_| {
            while let Some(msg) = inbox.next_valid(*run_tag, drops)? {
                if want(&msg) {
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
pub fn ping_pong_server<B: Backend>(
    run_id: &str,
    wait: WaitStrategy,
) -> Result<u64, PingPongError> {
    let mut side = Side::<B>::new(run_id, Role::BenchServer, wait)?;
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
        side.outbox.send(&ping)?;
        served += 1;
    }
}

/// Sends `iterations` pings to the server of run `run_id` (after `iterations / 10`, at most
/// 1000, unrecorded warm-up pings), then stops the server. Returns each round trip in
/// nanoseconds, in order.
pub fn ping_pong_client<B: Backend>(
    run_id: &str,
    wait: WaitStrategy,
    iterations: usize,
) -> Result<Vec<u64>, PingPongError> {
    let mut side = Side::<B>::new(run_id, Role::BenchClient, wait)?;
    let give_up = Instant::now() + CONNECT_TIMEOUT;
    while side.outbox.subscribers() == 0 {
        if Instant::now() >= give_up {
            return Err(PingPongError::NoServer(CONNECT_TIMEOUT));
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    let warmup = (iterations / 10).min(1000);
    let mut rtts = Vec::with_capacity(iterations);
    let mut ping = PingMsg {
        run_tag: side.ep.run_tag,
        ..PingMsg::default()
    };
    for seq in 0..(warmup + iterations) as u64 {
        ping.seq = seq;
        ping.stamp_ns = now_ns();
        side.outbox.send(&ping)?;
        side.recv(HOP_TIMEOUT, |m| m.seq == seq)?;
        let rtt = now_ns() - ping.stamp_ns;
        if seq >= warmup as u64 {
            rtts.push(rtt);
        }
    }
    ping.seq = PingMsg::STOP;
    side.outbox.send(&ping)?;
    Ok(rtts)
}

/// Order statistics of a set of round trips, ns (from an [`hdrhistogram`], 3 significant
/// digits).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RoundTripStats {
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

impl RoundTripStats {
    /// Min, p50, p99 and max of `samples` (all zero when empty).
    pub fn of(samples: &[u64]) -> Self {
        let Ok(mut h) = hdrhistogram::Histogram::<u64>::new(3) else {
            return Self::default();
        };
        for s in samples {
            // An auto-resizing histogram records every u64 but u64::MAX-scale outliers.
            let _ = h.record(*s);
        }
        if h.is_empty() {
            return Self::default();
        }
        Self {
            count: samples.len(),
            min: h.min(),
            p50: h.value_at_quantile(0.5),
            p99: h.value_at_quantile(0.99),
            max: h.max(),
        }
    }
}
