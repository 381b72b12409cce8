//! The raw round trip over plain TCP (`std::net`, `TCP_NODELAY`, blocking reads): the floor
//! under a Zenoh link between two hosts. The messages are [`PingMsg`]-sized (32 bytes: the
//! payload of the transports' own ping-pong), echoed by the server as they come.
//!
//! The server is `ptswarm ping-pong-server --tcp ADDR` and the client `ptswarm
//! ping-pong-client --tcp ADDR`, each on its own test host (the bench's multihost part).

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::time::{Duration, Instant};

use ptswarm_msgs::PingMsg;

/// Bytes of one ping (the size of a [`PingMsg`]).
pub const PING_LEN: usize = core::mem::size_of::<PingMsg>();
/// How long the client retries connecting (the server may not listen yet), and how long the
/// server waits for its client.
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(10);
/// How long either side waits for one message.
pub const HOP_TIMEOUT: Duration = Duration::from_secs(2);

fn addr(text: &str) -> Result<SocketAddr, String> {
    text.parse()
        .map_err(|e| format!("{text:?}: expected <ip>:<port> ({e})"))
}

/// Listens on `listen`, serves one client: echoes every ping until the client closes the
/// connection; returns the number of pings echoed.
pub fn tcp_ping_pong_server(listen: &str) -> Result<u64, String> {
    let l = TcpListener::bind(addr(listen)?).map_err(|e| format!("bind {listen}: {e}"))?;
    l.set_nonblocking(true)
        .map_err(|e| format!("listen {listen}: {e}"))?;
    let give_up = Instant::now() + CONNECT_TIMEOUT;
    let mut s = loop {
        match l.accept() {
            Ok((s, _)) => break s,
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock && Instant::now() < give_up => {
                std::thread::sleep(Duration::from_millis(1))
            }
            Err(e) => return Err(format!("accept on {listen}: {e}")),
        }
    };
    s.set_nonblocking(false)
        .and_then(|()| s.set_nodelay(true))
        .and_then(|()| s.set_read_timeout(Some(CONNECT_TIMEOUT)))
        .map_err(|e| format!("socket options: {e}"))?;
    let mut buf = [0u8; PING_LEN];
    let mut served = 0;
    loop {
        match s.read_exact(&mut buf) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => return Ok(served),
            Err(e) => return Err(format!("read: {e}")),
        }
        s.write_all(&buf).map_err(|e| format!("write: {e}"))?;
        served += 1;
    }
}

/// Connects to the server at `server` (retrying for [`CONNECT_TIMEOUT`]), makes `iterations`
/// round trips (after `iterations / 10`, at most 1000, unrecorded warm-up ones) and closes the
/// connection. Each round trip in ns, in order.
pub fn tcp_ping_pong_client(server: &str, iterations: usize) -> Result<Vec<u64>, String> {
    let to = addr(server)?;
    let give_up = Instant::now() + CONNECT_TIMEOUT;
    let mut s = loop {
        match TcpStream::connect_timeout(&to, Duration::from_millis(200)) {
            Ok(s) => break s,
            Err(_) if Instant::now() < give_up => std::thread::sleep(Duration::from_millis(5)),
            Err(e) => return Err(format!("connect {server}: {e}")),
        }
    };
    s.set_nodelay(true)
        .and_then(|()| s.set_read_timeout(Some(HOP_TIMEOUT)))
        .map_err(|e| format!("socket options: {e}"))?;
    let warmup = (iterations / 10).min(1000);
    let mut rtts = Vec::with_capacity(iterations);
    let (mut out, mut back) = ([0u8; PING_LEN], [0u8; PING_LEN]);
    for seq in 0..(warmup + iterations) as u64 {
        out[..8].copy_from_slice(&seq.to_ne_bytes());
        let t0 = Instant::now();
        s.write_all(&out).map_err(|e| format!("write: {e}"))?;
        s.read_exact(&mut back)
            .map_err(|e| format!("read (ping {seq}): {e}"))?;
        let rtt = t0.elapsed().as_nanos() as u64;
        if back != out {
            return Err(format!("ping {seq}: the echo differs"));
        }
        if seq >= warmup as u64 {
            rtts.push(rtt);
        }
    }
    Ok(rtts)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tcp_ping_pong_round_trips_works() {
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let at = format!("127.0.0.1:{port}");
        let server = {
            let at = at.clone();
            std::thread::spawn(move || tcp_ping_pong_server(&at))
        };
        let rtts = tcp_ping_pong_client(&at, 50).unwrap();
        assert_eq!(rtts.len(), 50);
        assert!(rtts.iter().all(|r| *r > 0));
        assert_eq!(server.join().unwrap().unwrap(), 55, "5 warm-up + 50");
        assert!(tcp_ping_pong_client("not an address", 1).is_err());
    }
}
