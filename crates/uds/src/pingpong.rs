//! The raw round trip over Unix datagram sockets: the same benchmark as
//! [`ptswarm_transport::pingpong`] (same [`PingMsg`], same warm-up, same wait strategies), with
//! `bench-client.sock` and `bench-server.sock` in the run directory.
//!
//! ```no_run
//! use ptswarm_transport::{pingpong::summarize, WaitStrategy};
//! // process 1
//! let served = ptswarm_uds::uds_ping_pong_server("bench1", WaitStrategy::Block).unwrap();
//! // process 2
//! let rtts = ptswarm_uds::uds_ping_pong_client("bench1", WaitStrategy::Block, 10_000).unwrap();
//! println!("{:?}", summarize(&rtts));
//! ```

use std::time::{Duration, Instant};

use ptswarm_msgs::{PingMsg, Role};
use ptswarm_transport::pingpong::{
    PingPongError, CONNECT_TIMEOUT, HOP_TIMEOUT, SERVER_IDLE_TIMEOUT,
};
use ptswarm_transport::{now_ns, RecvError, TransportError, WaitStrategy};

use crate::endpoint::Endpoint;
use crate::paths::{lock_path, probe, role_stem, Liveness};
use crate::socket::Dest;
use crate::wire::{bytes_of, is, read, Checked};

struct Side {
    peer: Dest,
    peer_role: Role,
    ep: Endpoint,
}

impl Side {
    fn new(run_id: &str, me: Role, wait: WaitStrategy) -> Result<Self, TransportError> {
        let peer_role = match me {
            Role::BenchServer => Role::BenchClient,
            _ => Role::BenchServer,
        };
        let ep = Endpoint::new(run_id, me, wait)?;
        Ok(Self {
            peer: ep.dest(peer_role)?,
            peer_role,
            ep,
        })
    }

    fn peer_alive(&self) -> bool {
        probe(&lock_path(&self.ep.dir, &role_stem(self.peer_role))) == Liveness::Alive
    }

    fn send(&mut self, msg: &PingMsg) -> Result<bool, TransportError> {
        self.ep.socket.send(&mut self.peer, bytes_of(msg))
    }

    fn recv(
        &mut self,
        timeout: Duration,
        want: impl Fn(&PingMsg) -> bool,
    ) -> Result<PingMsg, RecvError> {
        let mut got = None;
        let Endpoint {
            run_tag,
            waiter,
            buf,
            socket,
            ..
        } = &mut self.ep;
        waiter.wait(socket, Instant::now() + timeout, |_| {
            while socket.try_recv(buf)? {
                let msg = buf
                    .bytes()
                    .filter(|b| is::<PingMsg>(b.len()))
                    .and_then(read::<PingMsg>);
                if let Some(msg) = msg.filter(|m| m.check(*run_tag, |_| true).is_ok() && want(m)) {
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
pub fn uds_ping_pong_server(run_id: &str, wait: WaitStrategy) -> Result<u64, PingPongError> {
    let mut side = Side::new(run_id, Role::BenchServer, wait)?;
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
pub fn uds_ping_pong_client(
    run_id: &str,
    wait: WaitStrategy,
    iterations: usize,
) -> Result<Vec<u64>, PingPongError> {
    let mut side = Side::new(run_id, Role::BenchClient, wait)?;
    let give_up = Instant::now() + CONNECT_TIMEOUT;
    while !(side.peer_alive() && side.peer.path().exists()) {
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
