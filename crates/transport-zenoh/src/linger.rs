//! TCP links that close without blocking a thread.
//!
//! Zenoh 1.10 sets `SO_LINGER` to 10 s on every TCP link it opens or accepts
//! (`zenoh-link-tcp`, `TCP_LINGER_TIMEOUT`; upstream issue eclipse-zenoh/zenoh#2350, and
//! tokio-rs/tokio#7751 on why tokio deprecated `set_linger`). With a linger time, Linux's
//! `close(2)` of a TCP socket that still holds unacknowledged data waits in the kernel until
//! the peer acknowledges it or the time runs out, whether the socket is non-blocking or not.
//! A link to a host cut off by a partition always holds such data (keep-alives, the samples
//! sent before the lease expired), so Zenoh's close of it held one of its runtime threads in
//! `sk_stream_wait_close` until the network came back (and the peer acknowledged, after the
//! TCP retransmission back-off). Measured on the two test hosts (`scripts/lib/testhosts.sh`,
//! host b cut off for 1.5 s): 4 threads of host a's processes held so half-way through the
//! partition, 0 with the linger time off. The plant's Zenoh has two RX threads: once both are
//! held, the expiry of the other cut links waits too: a likely cause of the
//! partition test that once saw one of two cut followers declared lost and the other never.
//!
//! [`release_lingering_links`] turns the linger time off on every TCP socket of this process
//! that has one: `close(2)` then returns at once and the kernel finishes (or abandons) the
//! connection in the background, which is what a link already declared dead needs. The
//! session runs it whenever a liveliness token of another process appears (a link came up:
//! a peer's tokens arrive right after its handshake, also after a reconnect).

use std::os::fd::BorrowedFd;

use rustix::net::{sockopt, AddressFamily, SocketType};

/// Turns `SO_LINGER` off on every TCP socket of this process that has it on. Returns how many
/// it changed. Errors (a descriptor closed meanwhile, no `/proc`) skip that descriptor.
pub fn release_lingering_links() -> usize {
    own_fds()
        .into_iter()
        .filter(|&raw| {
            // SAFETY: the borrow lasts only for the socket-option calls below. If another
            // thread closed `raw` since the directory was read, they fail with EBADF; if the
            // number was reused meanwhile, it is another descriptor of this process, and only
            // a TCP socket with a linger time is changed (what this function is for).
            let fd = unsafe { BorrowedFd::borrow_raw(raw) };
            is_tcp(fd)
                && matches!(sockopt::socket_linger(fd), Ok(Some(_)))
                && sockopt::set_socket_linger(fd, None).is_ok()
        })
        .count()
}

/// The TCP sockets of this process and whether each lingers on close (`true`: a linger time is
/// set). For tests and diagnostics.
pub fn tcp_sockets_lingering() -> Vec<bool> {
    own_fds()
        .into_iter()
        .filter_map(|raw| {
            // SAFETY: as in `release_lingering_links`; only read here.
            let fd = unsafe { BorrowedFd::borrow_raw(raw) };
            is_tcp(fd).then(|| matches!(sockopt::socket_linger(fd), Ok(Some(_))))
        })
        .collect()
}

/// The open descriptors of this process (`/proc/self/fd`; none where it cannot be read).
fn own_fds() -> Vec<i32> {
    std::fs::read_dir("/proc/self/fd").map_or_else(
        |_| Vec::new(),
        |dir| {
            dir.filter_map(|e| e.ok()?.file_name().to_str()?.parse().ok())
                .collect()
        },
    )
}

fn is_tcp(fd: BorrowedFd<'_>) -> bool {
    matches!(sockopt::socket_type(fd), Ok(SocketType::STREAM))
        && matches!(
            sockopt::socket_domain(fd),
            Ok(AddressFamily::INET | AddressFamily::INET6)
        )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Proves a TCP socket with a linger time is found and released, and that a connected
    /// socket without one is left as it is.
    #[test]
    fn a_lingering_tcp_socket_is_released_works() {
        let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let client = std::net::TcpStream::connect(listener.local_addr().unwrap()).unwrap();
        let (server, _) = listener.accept().unwrap();
        sockopt::set_socket_linger(&client, Some(std::time::Duration::from_secs(10))).unwrap();
        assert_eq!(
            sockopt::socket_linger(&client).unwrap(),
            Some(std::time::Duration::from_secs(10))
        );
        assert!(release_lingering_links() >= 1);
        assert_eq!(sockopt::socket_linger(&client).unwrap(), None);
        assert_eq!(sockopt::socket_linger(&server).unwrap(), None);
        assert!(tcp_sockets_lingering().iter().all(|l| !l));
    }
}
