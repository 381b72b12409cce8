//! The bound `SOCK_DGRAM` socket of a process, its destinations, and the four wait strategies
//! over it.
//!
//! One socket per process receives everything sent to that process and sends everything it
//! sends (`sendto(2)`), so a receiver learns the sender's bound path from `recvfrom(2)` and can
//! refuse a sample that claims to come from someone else. Unix datagrams are reliable and keep
//! message boundaries; the kernel queues at most `net.unix.max_dgram_qlen` (10 by default)
//! datagrams per receiver, and a sender blocks while that queue is full. A send is therefore
//! first tried without blocking, then blocking for at most [`SEND_BLOCK_BUDGET`]; a destination
//! that stays full for that long (a stopped process) is marked congested and further sends to it
//! are dropped without blocking until one goes through. A send to a socket that does not exist
//! (the receiver has not started, or is gone) is dropped: the lock-step protocol re-offers every
//! tick until it is answered, as it does over iceoryx2.

use std::os::fd::{AsRawFd, FromRawFd, OwnedFd, RawFd};
use std::os::unix::ffi::OsStrExt;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use ptswarm_transport::{RecvError, TransportError, WaitStrategy};

use crate::wire::MAX_PAYLOAD;

/// Longest time a send blocks on a full receiver queue before the sample is dropped.
pub const SEND_BLOCK_BUDGET: Duration = Duration::from_millis(20);
/// Receive buffer asked for with `SO_RCVBUF`.
const RCVBUF_BYTES: libc::c_int = 1 << 20;
/// Longest single block in `ppoll(2)`: the shutdown flag and liveness are checked this often.
pub(crate) const BLOCK_SLICE: Duration = Duration::from_millis(10);
/// How often a long wait lets the caller check peer liveness.
pub(crate) const LIVENESS_PERIOD: Duration = Duration::from_millis(100);

fn sockaddr(path: &Path) -> Result<(libc::sockaddr_un, libc::socklen_t), TransportError> {
    // SAFETY: an all-zero sockaddr_un is valid (AF_UNSPEC, empty path) and overwritten below.
    let mut sa: libc::sockaddr_un = unsafe { core::mem::zeroed() };
    sa.sun_family = libc::AF_UNIX as libc::sa_family_t;
    let bytes = path.as_os_str().as_bytes();
    if bytes.len() >= sa.sun_path.len() || bytes.contains(&0) {
        return Err(TransportError::InvalidArgument(format!(
            "socket path {} does not fit sockaddr_un",
            path.display()
        )));
    }
    for (dst, src) in sa.sun_path.iter_mut().zip(bytes) {
        *dst = *src as libc::c_char;
    }
    let len = core::mem::offset_of!(libc::sockaddr_un, sun_path) + bytes.len() + 1;
    Ok((sa, len as libc::socklen_t))
}

fn set_opt<T>(fd: RawFd, level: libc::c_int, name: libc::c_int, value: &T) -> bool {
    // SAFETY: setsockopt(2) with a pointer to a live value of the option's type and its size.
    unsafe {
        libc::setsockopt(
            fd,
            level,
            name,
            (value as *const T).cast(),
            core::mem::size_of::<T>() as libc::socklen_t,
        ) == 0
    }
}

/// Where a process sends to: a peer's socket path, pre-encoded.
pub(crate) struct Dest {
    path: PathBuf,
    sa: libc::sockaddr_un,
    len: libc::socklen_t,
    congested: bool,
}

impl Dest {
    pub(crate) fn new(path: PathBuf) -> Result<Self, TransportError> {
        let (sa, len) = sockaddr(&path)?;
        Ok(Self {
            path,
            sa,
            len,
            congested: false,
        })
    }

    /// The peer's socket path.
    pub(crate) fn path(&self) -> &Path {
        &self.path
    }

    /// The peer's socket path, as bytes (what `recvfrom` reports for its samples).
    pub(crate) fn path_bytes(&self) -> &[u8] {
        self.path.as_os_str().as_bytes()
    }
}

/// One received datagram: up to [`MAX_PAYLOAD`] bytes, 8-aligned, and its sender's path.
pub(crate) struct RecvBuf {
    data: [u64; MAX_PAYLOAD / 8 + 1],
    len: usize,
    src: libc::sockaddr_un,
    src_len: libc::socklen_t,
}

impl RecvBuf {
    pub(crate) fn new() -> Box<Self> {
        Box::new(Self {
            data: [0; MAX_PAYLOAD / 8 + 1],
            len: 0,
            // SAFETY: an all-zero sockaddr_un is a valid value.
            src: unsafe { core::mem::zeroed() },
            src_len: 0,
        })
    }

    /// The datagram's bytes; `None` when it was longer than the buffer (truncated).
    pub(crate) fn bytes(&self) -> Option<&[u8]> {
        let cap = core::mem::size_of_val(&self.data);
        if self.len > cap {
            return None;
        }
        // SAFETY: `data` is `cap` initialised bytes and `len <= cap`.
        Some(unsafe { core::slice::from_raw_parts(self.data.as_ptr().cast::<u8>(), self.len) })
    }

    /// The sender's bound path (empty for an unbound sender).
    pub(crate) fn source(&self) -> &[u8] {
        let off = core::mem::offset_of!(libc::sockaddr_un, sun_path);
        let n = (self.src_len as usize)
            .saturating_sub(off)
            .min(self.src.sun_path.len());
        // SAFETY: `sun_path` is `c_char` (1 byte); the first `n` bytes were written by the kernel.
        let path =
            unsafe { core::slice::from_raw_parts(self.src.sun_path.as_ptr().cast::<u8>(), n) };
        let end = path.iter().position(|b| *b == 0).unwrap_or(path.len());
        &path[..end]
    }
}

/// A bound `SOCK_DGRAM` Unix socket.
pub(crate) struct Socket {
    fd: OwnedFd,
    path: PathBuf,
    send_drops: u64,
}

impl Socket {
    /// Creates the socket and binds it to `path` (which must not exist).
    pub(crate) fn bind(path: &Path) -> Result<Self, TransportError> {
        let port_err = |what: &str| TransportError::Port {
            name: path.display().to_string(),
            reason: format!("{what}: {}", std::io::Error::last_os_error()),
        };
        let (sa, len) = sockaddr(path)?;
        // SAFETY: socket(2) with constant arguments; the descriptor is owned at once.
        let raw = unsafe { libc::socket(libc::AF_UNIX, libc::SOCK_DGRAM | libc::SOCK_CLOEXEC, 0) };
        if raw < 0 {
            return Err(port_err("socket(AF_UNIX, SOCK_DGRAM)"));
        }
        // SAFETY: `raw` is a fresh descriptor nobody else owns.
        let fd = unsafe { OwnedFd::from_raw_fd(raw) };
        // Best effort: a larger buffer only absorbs bursts (the queue length limit stays).
        let _ = set_opt(
            fd.as_raw_fd(),
            libc::SOL_SOCKET,
            libc::SO_RCVBUF,
            &RCVBUF_BYTES,
        );
        let budget = libc::timeval {
            tv_sec: 0,
            tv_usec: SEND_BLOCK_BUDGET.as_micros() as libc::suseconds_t,
        };
        if !set_opt(fd.as_raw_fd(), libc::SOL_SOCKET, libc::SO_SNDTIMEO, &budget) {
            return Err(port_err("setsockopt(SO_SNDTIMEO)"));
        }
        // SAFETY: bind(2) with a valid sockaddr_un of length `len`.
        let rc = unsafe {
            libc::bind(
                fd.as_raw_fd(),
                (&sa as *const libc::sockaddr_un).cast(),
                len,
            )
        };
        if rc != 0 {
            return Err(port_err("bind"));
        }
        Ok(Self {
            fd,
            path: path.to_path_buf(),
            send_drops: 0,
        })
    }

    /// The bound path.
    pub(crate) fn path(&self) -> &Path {
        &self.path
    }

    /// Sends that were dropped because the receiver was absent or stayed full.
    pub(crate) fn send_drops(&self) -> u64 {
        self.send_drops
    }

    fn sendto(&self, dest: &Dest, bytes: &[u8], flags: libc::c_int) -> isize {
        // SAFETY: sendto(2) of a valid buffer to a valid sockaddr_un of length `dest.len`.
        unsafe {
            libc::sendto(
                self.fd.as_raw_fd(),
                bytes.as_ptr().cast(),
                bytes.len(),
                flags | libc::MSG_NOSIGNAL,
                (&dest.sa as *const libc::sockaddr_un).cast(),
                dest.len,
            )
        }
    }

    /// Sends one datagram to `dest` (see the module docs for when it is dropped instead).
    /// Returns whether it was sent.
    pub(crate) fn send(&mut self, dest: &mut Dest, bytes: &[u8]) -> Result<bool, TransportError> {
        let mut blocking = false;
        loop {
            let flags = if blocking { 0 } else { libc::MSG_DONTWAIT };
            if self.sendto(dest, bytes, flags) >= 0 {
                dest.congested = false;
                return Ok(true);
            }
            let err = std::io::Error::last_os_error();
            match err.raw_os_error() {
                Some(libc::EINTR) => {}
                Some(libc::EAGAIN) if !blocking && !dest.congested => blocking = true,
                Some(libc::EAGAIN) => {
                    dest.congested = true;
                    self.send_drops += 1;
                    return Ok(false);
                }
                Some(libc::ENOENT | libc::ECONNREFUSED | libc::ENOTCONN) => {
                    self.send_drops += 1;
                    return Ok(false);
                }
                _ => {
                    return Err(TransportError::Send {
                        name: dest.path.display().to_string(),
                        reason: err.to_string(),
                    })
                }
            }
        }
    }

    /// Receives one datagram into `buf` without blocking; `Ok(false)` when none is queued.
    pub(crate) fn try_recv(&self, buf: &mut RecvBuf) -> Result<bool, RecvError> {
        loop {
            buf.src_len = core::mem::size_of::<libc::sockaddr_un>() as libc::socklen_t;
            // SAFETY: recvfrom(2) into `buf.data` (its full size) and `buf.src` (its size in
            // `src_len`). MSG_TRUNC makes the return value the datagram's real length.
            let n = unsafe {
                libc::recvfrom(
                    self.fd.as_raw_fd(),
                    buf.data.as_mut_ptr().cast(),
                    core::mem::size_of_val(&buf.data),
                    libc::MSG_DONTWAIT | libc::MSG_TRUNC,
                    (&mut buf.src as *mut libc::sockaddr_un).cast(),
                    &mut buf.src_len,
                )
            };
            if n >= 0 {
                buf.len = n as usize;
                return Ok(true);
            }
            let err = std::io::Error::last_os_error();
            match err.raw_os_error() {
                Some(libc::EINTR) => {}
                Some(libc::EAGAIN) => return Ok(false),
                _ => {
                    return Err(RecvError::Transport(format!(
                        "recvfrom on {} failed: {err}",
                        self.path.display()
                    )))
                }
            }
        }
    }

    /// Blocks until a datagram is queued or `timeout` passes (`ppoll(2)`, ns resolution).
    pub(crate) fn wait_readable(&self, timeout: Duration) -> Result<(), RecvError> {
        let mut pfd = libc::pollfd {
            fd: self.fd.as_raw_fd(),
            events: libc::POLLIN,
            revents: 0,
        };
        let ts = libc::timespec {
            tv_sec: timeout.as_secs() as libc::time_t,
            tv_nsec: timeout.subsec_nanos() as libc::c_long,
        };
        // SAFETY: ppoll(2) on one valid pollfd with a valid timeout and no signal mask.
        let rc = unsafe { libc::ppoll(&mut pfd, 1, &ts, core::ptr::null()) };
        if rc < 0 {
            let err = std::io::Error::last_os_error();
            if err.raw_os_error() != Some(libc::EINTR) {
                return Err(RecvError::Transport(format!(
                    "ppoll on {} failed: {err}",
                    self.path.display()
                )));
            }
        }
        Ok(())
    }
}

/// Which periodic chores are due in this poll of a long wait.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Chores {
    /// Check that the peers this endpoint depends on are alive ([`LIVENESS_PERIOD`]).
    pub(crate) liveness: bool,
}

/// A wait strategy and the shutdown flag of an endpoint.
pub(crate) struct Waiter {
    strategy: WaitStrategy,
    shutdown: Option<Arc<AtomicBool>>,
}

impl Waiter {
    pub(crate) fn new(strategy: WaitStrategy) -> Self {
        Self {
            strategy,
            shutdown: None,
        }
    }

    pub(crate) fn set_shutdown_flag(&mut self, flag: Arc<AtomicBool>) {
        self.shutdown = Some(flag);
    }

    fn shutdown_requested(&self) -> bool {
        self.shutdown
            .as_ref()
            .is_some_and(|f| f.load(Ordering::Relaxed))
    }

    /// Calls `poll` until it returns `Ok(true)`, the deadline passes (`Timeout`) or the shutdown
    /// flag is raised (`Shutdown`); between polls it spins, yields or blocks on `socket` as the
    /// strategy says. `poll` is always called at least once, first without chores.
    pub(crate) fn wait(
        &self,
        socket: &Socket,
        deadline: Instant,
        mut poll: impl FnMut(Chores) -> Result<bool, RecvError>,
    ) -> Result<(), RecvError> {
        let start = Instant::now();
        let mut next_liveness = start + LIVENESS_PERIOD;
        let mut chores = Chores::default();
        loop {
            if poll(chores)? {
                return Ok(());
            }
            if self.shutdown_requested() {
                return Err(RecvError::Shutdown);
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(RecvError::Timeout);
            }
            chores.liveness = now >= next_liveness;
            if chores.liveness {
                next_liveness = now + LIVENESS_PERIOD;
            }
            let block = |remaining: Duration| socket.wait_readable(remaining.min(BLOCK_SLICE));
            match self.strategy {
                WaitStrategy::Spin => core::hint::spin_loop(),
                WaitStrategy::Yield => std::thread::yield_now(),
                WaitStrategy::Block => block(deadline - now)?,
                WaitStrategy::Hybrid { spin } => {
                    if now - start < spin {
                        std::thread::yield_now();
                    } else {
                        block(deadline - now)?;
                    }
                }
            }
        }
    }
}
