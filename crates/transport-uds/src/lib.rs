//! The Unix-domain-socket backend of the ptswarm transport: the baseline a user would
//! otherwise build, with the same payloads (their raw `#[repr(C)]` bytes), the same lock-step
//! protocol and the same filtering as iceoryx2 — the protocol is `ptswarm-transport`'s core,
//! this crate only implements its [`backend`](ptswarm_transport::backend) interface.
//!
//! | interface | Unix sockets |
//! |---|---|
//! | node of a role | one `SOCK_DGRAM` socket per process, bound at `<base>/<run-id>/<role>.sock` ([`paths`]), and `flock(LOCK_EX)` held on `<role>.lock` for the process's life |
//! | publisher | `sendto(2)` of the payload's bytes to each reader's socket; a send to a missing socket is dropped, one to a full queue blocks at most [`SEND_BLOCK_BUDGET`] and then marks the reader congested |
//! | refresh | re-sends the last sample to a reader whose socket appeared since a dropped send (late subscribers get history) |
//! | subscriber | drains the one socket into per-channel queues: the payload type is told by the datagram's length (every payload size is distinct), the channel by the sender's bound path |
//! | sender proof | the sender's bound path, as the kernel reports it ([`Sender::Role`], or [`Sender::Outsider`] for a path that is no role of the run); a role's path is bound only by the process holding the role's lock, so no second live process can send from it |
//! | notifier / listener | a send is the wake-up: the notifier does nothing, the listener `poll(2)`s the socket |
//! | liveness | the lock file: held = alive, free = dead (the kernel drops a lock when its process dies, even by SIGKILL), missing = absent |
//! | cleanup | the endpoint removes its files when dropped, the last one the run directory; [`paths::cleanup_stale_runs`] removes what killed processes left |
//!
//! Telemetry goes to `<run-dir>/telemetry.sock` (the role
//! [`TELEMETRY_READER`](ptswarm_transport::TELEMETRY_READER)) when a monitor has bound it, and
//! is dropped otherwise.
#![warn(missing_docs)]

use std::collections::VecDeque;
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use ptswarm_msgs::{Message, Role, ServiceNames, TelemetryMsg};
use ptswarm_transport::backend::{
    Backend, BackendNode, Channel, Incoming, Listen, Liveness, Notify, Publish, Sender, Subscribe,
    Swarm,
};
use ptswarm_transport::{BackendError, DropReason};
use rustix::event::{poll, PollFd, PollFlags};
use rustix::net::{recvfrom, sendto, RecvFlags, SendFlags, SocketAddrUnix};

pub mod paths;

use paths::{role_of_stem, role_stem, run_dir, socket_path, Presence};

/// Longest time a send blocks on a full receiver queue before the sample is dropped.
pub const SEND_BLOCK_BUDGET: Duration = Duration::from_millis(20);
/// Receive buffer asked for with `SO_RCVBUF`.
const RCVBUF_BYTES: usize = 1 << 20;
/// Datagrams a channel's queue holds before the oldest is dropped (counted as stale).
const QUEUE_CAPACITY: usize = 16;
/// The largest payload (the telemetry snapshot).
const MAX_PAYLOAD: usize = core::mem::size_of::<TelemetryMsg>();

/// What the Unix-socket backend reports.
#[derive(Debug, thiserror::Error)]
pub enum UdsError {
    /// A socket path that does not fit `sockaddr_un`.
    #[error("socket path {} is longer than {} bytes (set {} to a shorter directory)", .0.display(), paths::MAX_SOCKET_PATH, paths::BASE_DIR_ENV)]
    PathTooLong(PathBuf),
    /// A live process holds the role.
    #[error("role {role} of this run is held by a live process ({})", lock_path.display())]
    RoleHeld {
        /// The role.
        role: Role,
        /// Its lock file.
        lock_path: PathBuf,
    },
    /// The run directory or the lock file could not be created.
    #[error("cannot create the lock file {}", lock_path.display())]
    Lock {
        /// The lock file.
        lock_path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// A socket call failed.
    #[error("{what} on {} failed", path.display())]
    Socket {
        /// The call.
        what: &'static str,
        /// The socket (ours, or the destination's).
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
}

fn socket_err<'a>(
    what: &'static str,
    path: &'a Path,
) -> impl FnOnce(std::io::Error) -> BackendError + 'a {
    move |source| {
        Box::new(UdsError::Socket {
            what,
            path: path.to_path_buf(),
            source,
        })
    }
}

/// The Unix-socket backend.
#[derive(Debug, Clone, Copy, Default)]
pub struct Uds;

/// One channel's received, not yet taken datagrams.
struct Queue {
    channel: Channel,
    size: usize,
    origin_of: fn(&[u8]) -> Option<u32>,
    items: VecDeque<(Vec<u8>, Sender)>,
    overflowed: u64,
}

/// The socket and the queues every port of a node shares.
struct Shared {
    socket: UnixDatagram,
    path: PathBuf,
    dir: PathBuf,
    queues: Vec<Queue>,
    buf: Vec<u8>,
    send_drops: u64,
}

fn lock(m: &Mutex<Shared>) -> MutexGuard<'_, Shared> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

fn origin_of<M: Message>(bytes: &[u8]) -> Option<u32> {
    bytemuck::try_pod_read_unaligned::<M>(bytes)
        .ok()
        .and_then(|m| m.origin())
}

impl Shared {
    /// The role whose socket sent from `path`.
    fn sender_of(&self, path: Option<&[u8]>) -> Sender {
        use std::os::unix::ffi::OsStrExt;
        let Some(path) = path.map(|b| Path::new(std::ffi::OsStr::from_bytes(b))) else {
            return Sender::Outsider;
        };
        let role = (path.parent() == Some(self.dir.as_path()))
            .then(|| path.file_name()?.to_str()?.strip_suffix(".sock"))
            .flatten()
            .and_then(role_of_stem);
        role.map_or(Sender::Outsider, Sender::Role)
    }

    /// Reads one datagram without blocking and files it under its channel. `Ok(None)` when the
    /// socket is empty, `Ok(Some(Err(reason)))` for a datagram that is no payload of an open
    /// channel.
    fn pump(&mut self) -> Result<Option<Result<(), DropReason>>, BackendError> {
        let (len, from) = loop {
            match recvfrom(
                &self.socket,
                &mut self.buf[..],
                RecvFlags::DONTWAIT | RecvFlags::TRUNC,
            ) {
                Ok((_, len, from)) => break (len, from),
                Err(rustix::io::Errno::INTR) => continue,
                Err(rustix::io::Errno::AGAIN) => return Ok(None),
                Err(e) => return Err(socket_err("recvfrom", &self.path)(e.into())),
            }
        };
        if len > MAX_PAYLOAD {
            return Ok(Some(Err(DropReason::BadLayout)));
        }
        let from = from.and_then(|a| SocketAddrUnix::try_from(a).ok());
        let sender = self.sender_of(from.as_ref().and_then(|a| a.path_bytes()));
        let bytes = &self.buf[..len];
        let candidates: Vec<usize> = (0..self.queues.len())
            .filter(|q| self.queues[*q].size == len)
            .collect();
        let Some(first) = candidates.first().copied() else {
            return Ok(Some(Err(DropReason::BadLayout)));
        };
        // Several channels of one type (the plant's commands, a follower's shares): the one
        // the sender writes, else the one the sample claims (the core then drops it as
        // untrusted_publisher, as the proof names no writer of it).
        let claimed = (self.queues[first].origin_of)(bytes);
        let pick = candidates
            .iter()
            .copied()
            .find(|q| Sender::Role(self.queues[*q].channel.writer()) == sender)
            .or_else(|| {
                candidates.iter().copied().find(|q| {
                    claimed.is_some() && claimed == writer_index(self.queues[*q].channel.writer())
                })
            })
            .unwrap_or(first);
        let q = &mut self.queues[pick];
        if q.items.len() == QUEUE_CAPACITY {
            q.items.pop_front();
            q.overflowed += 1;
        }
        q.items.push_back((bytes.to_vec(), sender));
        Ok(Some(Ok(())))
    }
}

fn writer_index(role: Role) -> Option<u32> {
    match role {
        Role::Follower(i) => u32::try_from(i).ok(),
        Role::Leader => Some(ptswarm_msgs::LEADER_INDEX),
        _ => None,
    }
}

impl Backend for Uds {
    type Node = UdsNode;
    const NAME: &'static str = "uds";
    const PROVES_SENDER: bool = true;

    fn open_node(names: &ServiceNames, role: Role, _swarm: Swarm) -> Result<UdsNode, BackendError> {
        let dir = run_dir(names);
        let presence = Presence::claim(&dir, role)?;
        let path = presence.socket_path().to_path_buf();
        let socket = UnixDatagram::bind(&path).map_err(socket_err("bind", &path))?;
        // Best effort: a larger buffer only absorbs bursts (the queue length limit stays).
        let _ = rustix::net::sockopt::set_socket_recv_buffer_size(&socket, RCVBUF_BYTES);
        socket
            .set_write_timeout(Some(SEND_BLOCK_BUDGET))
            .map_err(socket_err("setsockopt(SO_SNDTIMEO)", &path))?;
        Ok(UdsNode {
            role,
            dir: dir.clone(),
            shared: Arc::new(Mutex::new(Shared {
                socket,
                path,
                dir,
                queues: Vec::new(),
                buf: vec![0; MAX_PAYLOAD + 8],
                send_drops: 0,
            })),
            _presence: presence,
        })
    }

    fn cleanup_stale() -> usize {
        paths::cleanup_stale_runs()
    }

    fn run_resources(names: &ServiceNames) -> Result<Vec<String>, BackendError> {
        Ok(paths::run_resources(names)
            .into_iter()
            .map(|p| p.display().to_string())
            .collect())
    }
}

/// A process's socket and lock file in a run. The socket closes when the last port goes;
/// the files are removed when the node is dropped.
pub struct UdsNode {
    role: Role,
    dir: PathBuf,
    shared: Arc<Mutex<Shared>>,
    _presence: Presence,
}

impl UdsNode {
    /// The bound socket path.
    pub fn socket_path(&self) -> PathBuf {
        lock(&self.shared).path.clone()
    }
}

impl BackendNode for UdsNode {
    type Publisher<M: Message> = UdsPublisher;
    type Subscriber<M: Message> = UdsSubscriber;
    type Notifier = UdsNotifier;
    type Listener = UdsListener;

    fn publisher<M: Message>(
        &mut self,
        _channel: Channel,
        readers: &[Role],
    ) -> Result<UdsPublisher, BackendError> {
        let dests = readers
            .iter()
            .map(|r| {
                let path = socket_path(&self.dir, &role_stem(*r));
                let addr = SocketAddrUnix::new(path.as_path())
                    .map_err(|e| socket_err("sockaddr_un", &path)(e.into()))?;
                Ok(Dest {
                    path,
                    addr,
                    congested: false,
                    missed: false,
                })
            })
            .collect::<Result<Vec<_>, BackendError>>()?;
        Ok(UdsPublisher {
            shared: self.shared.clone(),
            dests,
            last: Vec::new(),
        })
    }

    fn subscriber<M: Message>(&mut self, channel: Channel) -> Result<UdsSubscriber, BackendError> {
        let mut sh = lock(&self.shared);
        sh.queues.push(Queue {
            channel,
            size: core::mem::size_of::<M>(),
            origin_of: origin_of::<M>,
            items: VecDeque::new(),
            overflowed: 0,
        });
        Ok(UdsSubscriber {
            shared: self.shared.clone(),
            queue: sh.queues.len() - 1,
        })
    }

    fn notifier(&mut self, _target: Role) -> Result<UdsNotifier, BackendError> {
        Ok(UdsNotifier)
    }

    fn listener(&mut self) -> Result<UdsListener, BackendError> {
        let sh = lock(&self.shared);
        Ok(UdsListener {
            socket: sh.socket.try_clone().map_err(socket_err("dup", &sh.path))?,
            path: sh.path.clone(),
        })
    }

    fn peers(&self) -> Result<Vec<(Role, Liveness)>, BackendError> {
        Ok(paths::peers(&self.dir, self.role))
    }

    fn liveness(&self, role: Role) -> Liveness {
        paths::liveness(&self.dir, role)
    }

    fn remove_dead(&self, role: Role) {
        paths::remove_dead(&self.dir, role);
    }

    fn send_drops(&self) -> u64 {
        lock(&self.shared).send_drops
    }
}

/// Where a publisher sends to: a reader's socket path, pre-encoded.
struct Dest {
    path: PathBuf,
    addr: SocketAddrUnix,
    /// Its queue stayed full for [`SEND_BLOCK_BUDGET`]: sends are dropped without blocking
    /// until one goes through.
    congested: bool,
    /// The last send was dropped because the socket did not exist.
    missed: bool,
}

/// What became of one datagram.
enum Sent {
    Delivered,
    Absent,
    Full,
}

fn send_one(socket: &UnixDatagram, dest: &mut Dest, bytes: &[u8]) -> Result<Sent, BackendError> {
    let mut blocking = false;
    loop {
        let flags = if blocking {
            SendFlags::NOSIGNAL
        } else {
            SendFlags::DONTWAIT | SendFlags::NOSIGNAL
        };
        match sendto(socket, bytes, flags, &dest.addr) {
            Ok(_) => {
                dest.congested = false;
                return Ok(Sent::Delivered);
            }
            Err(rustix::io::Errno::INTR) => {}
            Err(rustix::io::Errno::AGAIN) if !blocking && !dest.congested => blocking = true,
            Err(rustix::io::Errno::AGAIN) => {
                dest.congested = true;
                return Ok(Sent::Full);
            }
            Err(
                rustix::io::Errno::NOENT
                | rustix::io::Errno::CONNREFUSED
                | rustix::io::Errno::NOTCONN,
            ) => return Ok(Sent::Absent),
            Err(e) => return Err(socket_err("sendto", &dest.path)(e.into())),
        }
    }
}

/// Sends a channel's samples to its readers' sockets.
pub struct UdsPublisher {
    shared: Arc<Mutex<Shared>>,
    dests: Vec<Dest>,
    last: Vec<u8>,
}

impl<M: Message> Publish<M> for UdsPublisher {
    fn send(&mut self, msg: &M) -> Result<(), BackendError> {
        let bytes = bytemuck::bytes_of(msg);
        let mut sh = lock(&self.shared);
        for dest in &mut self.dests {
            match send_one(&sh.socket, dest, bytes)? {
                Sent::Delivered => dest.missed = false,
                Sent::Absent => {
                    dest.missed = true;
                    sh.send_drops += 1;
                }
                Sent::Full => sh.send_drops += 1,
            }
        }
        self.last.clear();
        self.last.extend_from_slice(bytes);
        Ok(())
    }

    fn refresh(&mut self) -> bool {
        if self.last.is_empty() {
            return false;
        }
        let sh = lock(&self.shared);
        let mut resent = false;
        for dest in self
            .dests
            .iter_mut()
            .filter(|d| d.missed && d.path.exists())
        {
            if let Ok(Sent::Delivered) = send_one(&sh.socket, dest, &self.last) {
                dest.missed = false;
                resent = true;
            }
        }
        resent
    }

    fn subscribers(&self) -> usize {
        self.dests.iter().filter(|d| d.path.exists()).count()
    }
}

/// One channel's view of the node's socket.
pub struct UdsSubscriber {
    shared: Arc<Mutex<Shared>>,
    queue: usize,
}

impl<M: Message> Subscribe<M> for UdsSubscriber {
    fn next(&mut self) -> Result<Option<Incoming<M>>, BackendError> {
        let mut sh = lock(&self.shared);
        loop {
            let q = &mut sh.queues[self.queue];
            if q.overflowed > 0 {
                q.overflowed -= 1;
                return Ok(Some(Incoming::Rejected(DropReason::StaleTick)));
            }
            if let Some((bytes, sender)) = q.items.pop_front() {
                return Ok(Some(match bytemuck::try_pod_read_unaligned::<M>(&bytes) {
                    Ok(msg) => Incoming::Sample(msg, sender),
                    Err(_) => Incoming::Rejected(DropReason::BadLayout),
                }));
            }
            match sh.pump()? {
                None => return Ok(None),
                Some(Err(reason)) => return Ok(Some(Incoming::Rejected(reason))),
                Some(Ok(())) => {}
            }
        }
    }
}

/// A send is the wake-up: nothing to do.
pub struct UdsNotifier;

impl Notify for UdsNotifier {
    fn notify(&mut self) -> Result<(), BackendError> {
        Ok(())
    }
}

/// Blocks until the node's socket is readable (`poll(2)`).
pub struct UdsListener {
    socket: UnixDatagram,
    path: PathBuf,
}

impl Listen for UdsListener {
    fn block(&mut self, timeout: Duration) -> Result<(), BackendError> {
        let ts = rustix::time::Timespec {
            tv_sec: timeout.as_secs() as _,
            tv_nsec: timeout.subsec_nanos() as _,
        };
        let mut fds = [PollFd::new(&self.socket, PollFlags::IN)];
        match poll(&mut fds, Some(&ts)) {
            Ok(_) | Err(rustix::io::Errno::INTR) => Ok(()),
            Err(e) => Err(socket_err("poll", &self.path)(e.into())),
        }
    }
}

const _: () = {
    use ptswarm_msgs::{ClockMsg, CmdMsg, PingMsg, ShareMsg, StateMsg};
    let sizes = [
        core::mem::size_of::<StateMsg>(),
        core::mem::size_of::<ClockMsg>(),
        core::mem::size_of::<ShareMsg>(),
        core::mem::size_of::<CmdMsg>(),
        core::mem::size_of::<TelemetryMsg>(),
        core::mem::size_of::<PingMsg>(),
    ];
    let mut i = 0;
    while i < sizes.len() {
        let mut j = i + 1;
        while j < sizes.len() {
            assert!(sizes[i] != sizes[j], "two payloads have the same size");
            j += 1;
        }
        i += 1;
    }
};
