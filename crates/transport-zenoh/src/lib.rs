//! The Zenoh backend of the ptswarm transport: the same lock-step protocol between hosts.
//!
//! It implements only [`ptswarm_transport::backend`]'s interface; the protocol is the core's.
//! Zenoh 1.10's blocking API (`zenoh::Wait`) is used throughout: no async code here, Zenoh runs
//! its own threads (never call this from inside a current-thread tokio runtime).
//!
//! | interface | Zenoh |
//! |---|---|
//! | session | one per process (a host's relay: one for the host) ([`Plan`]: peer mode, multicast and gossip scouting off, explicit TCP listen/connect endpoints, link lease from [`LEASE_ENV`] (`launch` gives [`lease_for_load`]; default [`DEFAULT_LEASE_MS`]) with 4 keep-alives per lease), opened by the first node and kept for the process's life; a process that opens no Zenoh node opens no session |
//! | node of a role | a liveliness token `ptswarm/<run-id>/alive/<host>/<zid>/<role>` (`zid`: the session's Zenoh id) and a liveliness subscriber on `ptswarm/<run-id>/**` (history on) that keeps the other sessions' live tokens |
//! | publisher / subscriber of a [`Channel`] | key expression [`Channel::service_name`]; publishers express (batched with [`BATCH_ENV`]), real-time priority, drop on congestion; subscribers with a callback that files the sample in a bounded ring ([`QUEUE_CAPACITY`], the oldest dropped and counted as stale) and wakes the process's listener |
//! | payload | a 24-byte header ([`wire`]: magic, layout fingerprint, publisher id, sequence number) and the payload's raw `#[repr(C)]` bytes; a foreign header or length is `bad_layout` |
//! | refresh | each subscriber declares a token `ptswarm/<run-id>/zsub/<channel>/<zid>-<n>`; a publisher re-sends its last sample when that set changes (late subscribers get history); a subscriber that already has that sample (same publisher, sequence not newer) drops the re-send silently |
//! | sender proof | none ([`Sender::Unknown`]): the core checks the payload's own fields |
//! | notifier / listener | the subscriber callback is the wake-up: the notifier does nothing, the listener `poll(2)`s an `eventfd` the callbacks write ([`Wake`]) |
//! | liveness | the role's token: present = alive, else absent; in the plant's poll of its peers, a role whose token vanished (and none came back) is dead, however seldom the plant polls. A killed process's TCP links close at once; a stopped or unreachable one is dropped when its lease (100 ms) expires |
//! | links | TCP, each with its linger time turned off when a peer's token appears ([`linger`]: Zenoh sets 10 s, and the close of a cut link then held a Zenoh thread for the whole partition) |
//! | cleanup | nothing persists on the host: a process's tokens and ports go with it |
//!
//! Tokens of nodes of the same process are kept in a process-wide table (Zenoh's own view of
//! them is ignored: it reports a local token's undeclaration late, if at all), so several
//! nodes in one process (the tests) see each other at once.
#![warn(missing_docs)]

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::os::fd::{AsFd, OwnedFd};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use ptswarm_msgs::{Message, Role, ServiceNames};
use ptswarm_transport::backend::{
    Backend, BackendNode, Channel, Incoming, Listen, Liveness, Notify, Publish, Sender, Subscribe,
    Swarm,
};
use ptswarm_transport::{BackendError, DropReason};
use zenoh::qos::{CongestionControl, Priority};
use zenoh::sample::SampleKind;
use zenoh::Wait;

pub mod linger;
pub mod wire;

pub use zenoh;

/// Environment variable: the endpoints this process's session listens on (comma-separated
/// Zenoh locators, `tcp/10.0.0.2:7447`). Default: a free port on `127.0.0.1`.
pub const LISTEN_ENV: &str = "PTSWARM_ZENOH_LISTEN";
/// Environment variable: the endpoints this process's session connects to (comma-separated;
/// retried in the background until the peer is up, and again after a link is lost).
pub const CONNECT_ENV: &str = "PTSWARM_ZENOH_CONNECT";
/// Environment variable: the name of the host this process runs on (liveliness tokens carry
/// it). Default `local`.
pub const HOST_ENV: &str = "PTSWARM_HOST";
/// Environment variable: the link lease in milliseconds (default [`DEFAULT_LEASE_MS`]).
pub const LEASE_ENV: &str = "PTSWARM_ZENOH_LEASE_MS";
/// Link lease: a peer that sends nothing (not even a keep-alive) for this long is dropped,
/// its tokens with it. 100 ms detects a stopped host or a cut link in about 100-170 ms.
/// The lease of a busy host is longer ([`lease_for_load`]).
pub const DEFAULT_LEASE_MS: u64 = 100;
/// Environment variable: `1` makes this process's publishers batched instead of express
/// (`launch` sets it for a host's relay and for the processes whose partners sit behind
/// one). An express sample takes a batch of its own: a relay's burst of a tick's samples
/// (32 states or commands on one link, for a tree of 64 over two hosts) filled Zenoh's queue
/// of 2 batches, and the sender waited up to 1 ms for room or dropped the sample. Batched, it
/// shares the link's next batch; one sample alone costs about 40 µs more per round trip
/// (raw round trip between two test hosts 142 against 102 µs, docs/performance-log.md).
pub const BATCH_ENV: &str = "PTSWARM_ZENOH_BATCH";
/// Environment variable: the threads of Zenoh's runtimes, read by Zenoh itself when the
/// process's first session opens (RON: `(rx: (worker_threads: 1))`; unset: Zenoh's defaults).
pub const RUNTIME_ENV: &str = zenoh_runtime::ZENOH_RUNTIME_ENV;
/// The lease [`lease_for_load`] gives each process a CPU of its host is shared by.
pub const LEASE_MS_PER_PROCESS_PER_CPU: u64 = 25;
/// Samples a subscriber's ring holds before the oldest is dropped (counted as stale).
pub const QUEUE_CAPACITY: usize = 16;
/// How long [`Zenoh::run_resources`] waits for the tokens of other processes.
const QUERY_TIMEOUT: Duration = Duration::from_millis(300);

/// Checks [`RUNTIME_ENV`] by Zenoh's own parser, before a session opens: Zenoh panics on a
/// value it cannot parse (an empty one too), deep inside its runtime. `Err` names the variable
/// and its value. Once parsed, Zenoh keeps the result for the process's life.
pub fn check_runtime_env() -> Result<(), ZenohError> {
    let Ok(value) = std::env::var(RUNTIME_ENV) else {
        return Ok(());
    };
    // Zenoh parses the variable once, lazily, and unwraps; its panic message is replaced by
    // the error returned here.
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let parsed = std::panic::catch_unwind(|| {
        let _ = &*zenoh_runtime::ZRUNTIME_PARAM;
    });
    std::panic::set_hook(hook);
    parsed.map_err(|_| ZenohError::Env {
        var: RUNTIME_ENV,
        value,
        reason: "not a Zenoh runtime configuration (RON, e.g. \"(rx: (worker_threads: 1))\"); unset it for Zenoh's defaults".into(),
    })
}

/// The link lease of the processes of a host that runs `processes` of the swarm's processes
/// on `cpus` CPUs: [`LEASE_MS_PER_PROCESS_PER_CPU`] per process per CPU, at least
/// [`DEFAULT_LEASE_MS`] (so up to 4 processes per CPU, and the paper scenario on any host,
/// keep 100 ms; 34 processes on 2 CPUs get 425 ms).
///
/// A keep-alive goes out every quarter lease, from a Zenoh thread that waits for a CPU behind
/// the host's other processes. With 34 processes on each of two test hosts sharing 2 CPUs
/// (a lock-step tree of 64), links expired after 100 ms at start-up and now and then later
/// (followers reported dead and back, once with a different trace digest): in 4 of 21 runs
/// with 100 ms, none of 18 with 400-500 ms, which also ran more ticks per second
/// (docs/performance-log.md, 2026-12-24, 20:50 UTC). The price is detection: a stopped
/// process or a cut link is seen after about one lease (a killed one at once: its links
/// close).
pub fn lease_for_load(processes: usize, cpus: usize) -> u64 {
    let per_cpu = processes.div_ceil(cpus.max(1)) as u64;
    (LEASE_MS_PER_PROCESS_PER_CPU * per_cpu).max(DEFAULT_LEASE_MS)
}

/// What the Zenoh backend reports.
#[derive(Debug, thiserror::Error)]
pub enum ZenohError {
    /// An environment variable that cannot be used.
    #[error("{var}={value:?}: {reason}")]
    Env {
        /// The variable.
        var: &'static str,
        /// Its value.
        value: String,
        /// What is wrong.
        reason: String,
    },
    /// The session could not be opened (a listen port in use, a bad locator).
    #[error("cannot open the Zenoh session (listen {listen:?}, connect {connect:?})")]
    Open {
        /// Listen endpoints.
        listen: Vec<String>,
        /// Connect endpoints.
        connect: Vec<String>,
        /// Zenoh's error.
        #[source]
        source: BackendError,
    },
    /// A declaration, a put or a query failed.
    #[error("{what} on {key} failed")]
    Io {
        /// What failed.
        what: &'static str,
        /// The key expression.
        key: String,
        /// Zenoh's error.
        #[source]
        source: BackendError,
    },
    /// The wake-up `eventfd` could not be created.
    #[error("cannot create the wake-up eventfd")]
    Wake(#[source] std::io::Error),
}

fn io_err<'a>(what: &'static str, key: &'a str) -> impl FnOnce(zenoh::Error) -> BackendError + 'a {
    move |source| {
        Box::new(ZenohError::Io {
            what,
            key: key.to_owned(),
            source,
        })
    }
}

/// Where this process's session listens and connects, and the host it runs on.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Plan {
    /// Host name (letters, digits, `-`, `_`).
    pub host: String,
    /// Listen endpoints.
    pub listen: Vec<String>,
    /// Connect endpoints.
    pub connect: Vec<String>,
    /// Link lease (ms).
    pub lease_ms: u64,
    /// Batched publishers ([`BATCH_ENV`]).
    pub batch: bool,
}

fn list_env(var: &'static str) -> Option<Vec<String>> {
    let v = std::env::var(var).ok()?;
    Some(
        v.split(',')
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .map(str::to_owned)
            .collect(),
    )
}

/// True for a valid host name (what liveliness keys can carry).
pub fn valid_host_name(name: &str) -> bool {
    !name.is_empty()
        && name.len() <= 32
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_')
}

/// A free TCP port on `127.0.0.1` (bound and released: another process may take it first).
pub fn free_local_port() -> std::io::Result<u16> {
    Ok(std::net::TcpListener::bind(("127.0.0.1", 0))?
        .local_addr()?
        .port())
}

impl Plan {
    /// The plan of this process from [`HOST_ENV`], [`LISTEN_ENV`], [`CONNECT_ENV`],
    /// [`LEASE_ENV`] and [`BATCH_ENV`] ([`RUNTIME_ENV`] checked too).
    pub fn from_env() -> Result<Plan, ZenohError> {
        check_runtime_env()?;
        let host = std::env::var(HOST_ENV).unwrap_or_else(|_| "local".into());
        if !valid_host_name(&host) {
            return Err(ZenohError::Env {
                var: HOST_ENV,
                value: host,
                reason: "a host name is 1-32 letters, digits, '-' or '_'".into(),
            });
        }
        let listen = match list_env(LISTEN_ENV) {
            Some(l) => l,
            None => vec![format!(
                "tcp/127.0.0.1:{}",
                free_local_port().map_err(|e| ZenohError::Env {
                    var: LISTEN_ENV,
                    value: String::new(),
                    reason: format!("unset, and no free local port: {e}"),
                })?
            )],
        };
        let connect = list_env(CONNECT_ENV).unwrap_or_default();
        let lease_ms = match std::env::var(LEASE_ENV) {
            Ok(v) => v
                .parse::<u64>()
                .ok()
                .filter(|ms| *ms >= 10)
                .ok_or_else(|| ZenohError::Env {
                    var: LEASE_ENV,
                    value: v.clone(),
                    reason: "expected milliseconds, at least 10".into(),
                })?,
            Err(_) => DEFAULT_LEASE_MS,
        };
        let batch = match std::env::var(BATCH_ENV).as_deref() {
            Err(_) | Ok("0") | Ok("") => false,
            Ok("1") => true,
            Ok(other) => {
                return Err(ZenohError::Env {
                    var: BATCH_ENV,
                    value: other.to_owned(),
                    reason: "expected 0 or 1".into(),
                })
            }
        };
        Ok(Plan {
            host,
            listen,
            connect,
            lease_ms,
            batch,
        })
    }

    /// The environment a child process needs to follow this plan.
    pub fn to_env(&self) -> Vec<(&'static str, String)> {
        vec![
            (HOST_ENV, self.host.clone()),
            (LISTEN_ENV, self.listen.join(",")),
            (CONNECT_ENV, self.connect.join(",")),
            (LEASE_ENV, self.lease_ms.to_string()),
            (BATCH_ENV, u8::from(self.batch).to_string()),
        ]
    }

    /// The Zenoh configuration.
    pub fn config(&self) -> Result<zenoh::Config, BackendError> {
        let mut c = zenoh::Config::default();
        let settings: [(&str, String); 10] = [
            ("mode", "\"peer\"".into()),
            ("scouting/multicast/enabled", "false".into()),
            // An explicit clique: every process connects to the ones it was told of.
            ("scouting/gossip/enabled", "false".into()),
            ("listen/endpoints", serde_json_list(&self.listen)),
            ("connect/endpoints", serde_json_list(&self.connect)),
            // Peers that are not up yet are retried in the background (the peer default), and
            // quickly: a run starts in well under a second.
            (
                "connect/retry",
                "{ period_init_ms: 20, period_max_ms: 500, period_increase_factor: 2 }".into(),
            ),
            ("transport/link/tx/lease", self.lease_ms.to_string()),
            ("transport/link/tx/keep_alive", "4".into()),
            // Batched links: samples written while the link's thread is busy share its next
            // batch, and it never waits for more (Zenoh's default holds a batch up to 1 ms
            // when it sees them come).
            (
                "transport/link/tx/queue/batching/time_limit",
                if self.batch { "0" } else { "1" }.into(),
            ),
            ("timestamping/enabled", "false".into()),
        ];
        for (key, value) in settings {
            c.insert_json5(key, &value).map_err(|e| -> BackendError {
                format!("zenoh config {key}={value}: {e}").into()
            })?;
        }
        Ok(c)
    }
}

fn serde_json_list(v: &[String]) -> String {
    let items: Vec<String> = v
        .iter()
        .map(|s| format!("\"{}\"", s.replace('\\', "\\\\").replace('"', "\\\"")))
        .collect();
    format!("[{}]", items.join(","))
}

/// This process's session and the plan it was opened with.
struct Process {
    session: zenoh::Session,
    /// The session's Zenoh id, as text: it marks this process's own tokens.
    zid: String,
    plan: Plan,
    ids: AtomicU64,
    /// Base of publisher ids (random per process).
    pub_base: u64,
    /// Releases the linger time of new TCP links ([`linger`]) when a peer's token appears.
    _links: zenoh::pubsub::Subscriber<()>,
}

static PROCESS: Mutex<Option<Arc<Process>>> = Mutex::new(None);

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

fn process() -> Result<Arc<Process>, BackendError> {
    let mut p = lock(&PROCESS);
    if let Some(p) = p.as_ref() {
        return Ok(p.clone());
    }
    let plan = Plan::from_env()?;
    let session = zenoh::open(plan.config()?)
        .wait()
        .map_err(|source| ZenohError::Open {
            listen: plan.listen.clone(),
            connect: plan.connect.clone(),
            source,
        })?;
    // Every peer's tokens arrive right after its link's handshake (also after a reconnect).
    let links = session
        .liveliness()
        .declare_subscriber("ptswarm/*/alive/**")
        .callback(|sample| {
            if sample.kind() == SampleKind::Put {
                linger::release_lingering_links();
            }
        })
        .wait()
        .map_err(io_err("liveliness subscriber", "ptswarm/*/alive/**"))?;
    linger::release_lingering_links();
    let pub_base = {
        use std::hash::{BuildHasher, Hasher};
        let mut h = std::collections::hash_map::RandomState::new().build_hasher();
        h.write_u32(std::process::id());
        h.finish()
    };
    let made = Arc::new(Process {
        zid: session.zid().to_string(),
        session,
        plan,
        ids: AtomicU64::new(0),
        pub_base,
        _links: links,
    });
    *p = Some(made.clone());
    Ok(made)
}

/// True once this process opened its Zenoh session (a process that uses no Zenoh node never
/// does).
pub fn session_is_open() -> bool {
    lock(&PROCESS).is_some()
}

/// The plan of this process's session, opening the session if it is not open yet (a test
/// hands the listen endpoints to a child process).
pub fn open_session() -> Result<Plan, BackendError> {
    Ok(process()?.plan.clone())
}

/// Live tokens declared by nodes of this process (key → count).
static LOCAL: Mutex<BTreeMap<String, usize>> = Mutex::new(BTreeMap::new());

/// A key in [`LOCAL`] for as long as it lives.
struct LocalKey(String);

impl LocalKey {
    fn new(key: &str) -> Self {
        *lock(&LOCAL).entry(key.to_owned()).or_default() += 1;
        Self(key.to_owned())
    }
}

impl Drop for LocalKey {
    fn drop(&mut self) {
        let mut l = lock(&LOCAL);
        if let Some(n) = l.get_mut(&self.0) {
            *n -= 1;
            if *n == 0 {
                l.remove(&self.0);
            }
        }
    }
}

/// A token declared on the session and in [`LOCAL`].
struct Token {
    _zenoh: zenoh::liveliness::LivelinessToken,
    _local: LocalKey,
}

fn declare_token(session: &zenoh::Session, key: &str) -> Result<Token, BackendError> {
    let t = session
        .liveliness()
        .declare_token(key.to_owned())
        .wait()
        .map_err(io_err("declare token", key))?;
    Ok(Token {
        _zenoh: t,
        _local: LocalKey::new(key),
    })
}

/// The live tokens of a run as one node sees them.
struct Tokens {
    prefix: String,
    remote: Mutex<BTreeSet<String>>,
    /// Remote tokens that vanished, and when (removed when they come back).
    gone: Mutex<BTreeMap<String, Instant>>,
}

impl Tokens {
    /// Live tokens whose key starts with `start` (remote and local).
    fn under(&self, start: &str) -> BTreeSet<String> {
        let mut keys: BTreeSet<String> = lock(&self.remote)
            .range(start.to_owned()..)
            .take_while(|k| k.starts_with(start))
            .cloned()
            .collect();
        keys.extend(
            lock(&LOCAL)
                .range(start.to_owned()..)
                .take_while(|(k, _)| k.starts_with(start))
                .map(|(k, _)| k.clone()),
        );
        keys
    }
}

/// A wake-up: an `eventfd` that subscriber callbacks write and a listener `poll(2)`s.
#[derive(Debug)]
pub struct Wake {
    fd: OwnedFd,
    /// Written only while the listener sleeps ([`Wake::lazy`], [`Wake::arm`]).
    lazy: bool,
    sleeping: std::sync::atomic::AtomicBool,
}

impl Wake {
    /// A fresh, unsignalled wake-up that every [`Wake::notify`] writes.
    pub fn new() -> Result<Self, ZenohError> {
        Self::make(false)
    }

    /// A wake-up that [`Wake::notify`] writes only after the listener [armed](Wake::arm) it:
    /// a burst of samples costs one `write(2)`, not one each. The listener arms it, looks at
    /// its subscribers once more, and sleeps only if they were empty.
    pub fn lazy() -> Result<Self, ZenohError> {
        Self::make(true)
    }

    fn make(lazy: bool) -> Result<Self, ZenohError> {
        use rustix::event::{eventfd, EventfdFlags};
        let fd = eventfd(0, EventfdFlags::NONBLOCK | EventfdFlags::CLOEXEC)
            .map_err(|e| ZenohError::Wake(e.into()))?;
        Ok(Self {
            fd,
            lazy,
            sleeping: std::sync::atomic::AtomicBool::new(false),
        })
    }

    /// Signals it (never blocks).
    pub fn notify(&self) {
        if !self.lazy || self.sleeping.swap(false, Ordering::AcqRel) {
            let _ = rustix::io::write(&self.fd, &1u64.to_ne_bytes());
        }
    }

    /// A lazy wake-up: the listener is about to sleep, the next [`Wake::notify`] writes.
    pub fn arm(&self) {
        self.sleeping.store(true, Ordering::Release);
    }

    /// A lazy wake-up: the listener stays awake (nothing needs writing).
    pub fn disarm(&self) {
        self.sleeping.store(false, Ordering::Release);
    }

    /// Clears it.
    pub fn drain(&self) {
        let mut buf = [0u8; 8];
        let _ = rustix::io::read(&self.fd, &mut buf);
    }

    /// The descriptor to poll for readability.
    pub fn fd(&self) -> std::os::fd::BorrowedFd<'_> {
        self.fd.as_fd()
    }
}

/// Blocks until one of `fds` is readable or `timeout` passes (EINTR counts as a wake-up).
pub fn poll_readable(
    fds: &[std::os::fd::BorrowedFd<'_>],
    timeout: Duration,
) -> Result<(), BackendError> {
    use rustix::event::{poll, PollFd, PollFlags};
    let ts = rustix::time::Timespec {
        tv_sec: timeout.as_secs() as _,
        tv_nsec: timeout.subsec_nanos() as _,
    };
    let mut pfds: Vec<PollFd<'_>> = fds.iter().map(|f| PollFd::new(f, PollFlags::IN)).collect();
    match poll(&mut pfds, Some(&ts)) {
        Ok(_) | Err(rustix::io::Errno::INTR) => Ok(()),
        Err(e) => Err(Box::new(std::io::Error::from(e))),
    }
}

/// The Zenoh backend.
#[derive(Debug, Clone, Copy, Default)]
pub struct Zenoh;

impl Backend for Zenoh {
    type Node = ZenohNode;
    const NAME: &'static str = "zenoh";

    fn open_node(
        names: &ServiceNames,
        role: Role,
        _swarm: Swarm,
    ) -> Result<ZenohNode, BackendError> {
        ZenohNode::open(names, role, Arc::new(Wake::new()?))
    }

    /// Nothing persists on the host.
    fn cleanup_stale() -> usize {
        0
    }

    /// The run's live tokens this process sees: its own nodes' and, when its session is open,
    /// every connected peer's (a process without a session sees only its own).
    fn run_resources(names: &ServiceNames) -> Result<Vec<String>, BackendError> {
        let prefix = names.prefix();
        let mut keys: BTreeSet<String> = lock(&LOCAL)
            .range(prefix.clone()..)
            .take_while(|(k, _)| k.starts_with(&prefix))
            .map(|(k, _)| k.clone())
            .collect();
        let open = lock(&PROCESS).clone();
        if let Some(p) = open {
            let selector = format!("{prefix}**");
            let replies = p
                .session
                .liveliness()
                .get(selector.clone())
                .timeout(QUERY_TIMEOUT)
                .wait()
                .map_err(io_err("liveliness get", &selector))?;
            while let Ok(reply) = replies.recv() {
                if let Ok(sample) = reply.result() {
                    keys.insert(sample.key_expr().as_str().to_owned());
                }
            }
        }
        Ok(keys
            .into_iter()
            .map(|k| format!("zenoh token {k}"))
            .collect())
    }
}

/// A process's presence in a run over Zenoh: its liveliness token and its view of the run's
/// tokens.
pub struct ZenohNode {
    process: Arc<Process>,
    names: ServiceNames,
    role: Role,
    alive_key: String,
    wake: Arc<Wake>,
    tokens: Arc<Tokens>,
    _watch: zenoh::pubsub::Subscriber<()>,
    /// The role's own token ([`ZenohNode::open`]; none for [`ZenohNode::open_unannounced`]).
    _token: Option<AliveToken>,
}

/// The key of `role`'s liveliness token declared by `process` in the run of `prefix`:
/// `<prefix>alive/<host>/<zid>/<role>`.
fn alive_key(prefix: &str, process: &Process, role: Role) -> String {
    format!("{prefix}alive/{}/{}/{role}", process.plan.host, process.zid)
}

/// A role's liveliness token declared by a process that speaks for it ([`ZenohNode::announce`]):
/// the role is alive for the other hosts while this lives.
pub struct AliveToken {
    _token: Token,
}

impl ZenohNode {
    /// Opens the node of `role` in run `names` (and this process's session if needed); its
    /// subscribers signal `wake`.
    pub fn open(names: &ServiceNames, role: Role, wake: Arc<Wake>) -> Result<Self, BackendError> {
        let mut node = Self::open_unannounced(names, role, wake)?;
        node._token = Some(node.announce(role)?);
        Ok(node)
    }

    /// [`ZenohNode::open`] without the role's token: a process that speaks for several roles
    /// (a host's relay) opens one such node for its ports and its view of the run, and
    /// declares each role's token with [`ZenohNode::announce`] while that role lives.
    pub fn open_unannounced(
        names: &ServiceNames,
        role: Role,
        wake: Arc<Wake>,
    ) -> Result<Self, BackendError> {
        let process = process()?;
        let prefix = names.prefix();
        let tokens = Arc::new(Tokens {
            prefix: prefix.clone(),
            remote: Mutex::new(BTreeSet::new()),
            gone: Mutex::new(BTreeMap::new()),
        });
        let watched = format!("{prefix}**");
        let seen = tokens.clone();
        let own = process.zid.clone();
        let watch = process
            .session
            .liveliness()
            .declare_subscriber(watched.clone())
            .history(true)
            .callback(move |sample| {
                let key = sample.key_expr().as_str().to_owned();
                if key.contains(own.as_str()) {
                    // This process's own: in LOCAL.
                    return;
                }
                let mut remote = lock(&seen.remote);
                let mut gone = lock(&seen.gone);
                match sample.kind() {
                    SampleKind::Put => {
                        gone.remove(&key);
                        remote.insert(key);
                    }
                    SampleKind::Delete => {
                        remote.remove(&key);
                        gone.insert(key, Instant::now());
                    }
                }
            })
            .wait()
            .map_err(io_err("liveliness subscriber", &watched))?;
        let alive_key = alive_key(&prefix, &process, role);
        Ok(Self {
            process,
            names: names.clone(),
            role,
            alive_key,
            wake,
            tokens,
            _watch: watch,
            _token: None,
        })
    }

    /// Declares `role`'s liveliness token from this process (the same key a process of that
    /// role declares): the other hosts see `role` alive until the token is dropped.
    pub fn announce(&self, role: Role) -> Result<AliveToken, BackendError> {
        let key = alive_key(&self.tokens.prefix, &self.process, role);
        Ok(AliveToken {
            _token: declare_token(&self.process.session, &key)?,
        })
    }

    /// The wake-up this node's subscribers signal.
    pub fn wake(&self) -> &Arc<Wake> {
        &self.wake
    }

    /// The host this process runs on ([`HOST_ENV`]).
    pub fn host(&self) -> &str {
        &self.process.plan.host
    }

    /// The live roles of the run (alive tokens), with their hosts.
    pub fn alive_roles(&self) -> Vec<(String, Role, bool)> {
        self.tokens
            .under(&self.alive_prefix())
            .into_iter()
            .filter_map(|key| {
                let (host, role) = self.role_of_token(&key)?;
                Some((host, role, key == self.alive_key))
            })
            .collect()
    }

    /// The roles of other processes whose alive token vanished since this node opened, and
    /// that are not in `alive` (the roles with a live token now): dead or cut off.
    fn gone_roles(&self, alive: &BTreeSet<Role>) -> BTreeSet<Role> {
        let start = self.alive_prefix();
        lock(&self.tokens.gone)
            .keys()
            .filter(|k| k.starts_with(&start))
            .filter_map(|k| self.role_of_token(k).map(|(_, role)| role))
            .filter(|role| !alive.contains(role))
            .collect()
    }

    /// `ptswarm/<run-id>/alive/`.
    fn alive_prefix(&self) -> String {
        format!("{}alive/", self.tokens.prefix)
    }

    /// The host and role of an alive token's key `.../alive/<host>/<zid>/<role>`.
    fn role_of_token(&self, key: &str) -> Option<(String, Role)> {
        let (host, rest) = key.strip_prefix(&self.alive_prefix())?.split_once('/')?;
        let (_zid, role) = rest.split_once('/')?;
        let role = self
            .names
            .role_of_node(&format!("{}{role}", self.tokens.prefix))?;
        Some((host.to_owned(), role))
    }

    /// When the last token of `role` that another process declared vanished, if `role` has
    /// had a token and has none now (a dead process and a cut link look the same).
    pub fn absent_since(&self, role: Role) -> Option<Instant> {
        if self.liveness(role) == Liveness::Alive {
            return None;
        }
        let suffix = format!("/{role}");
        let start = self.alive_prefix();
        lock(&self.tokens.gone)
            .iter()
            .filter(|(k, _)| k.starts_with(&start) && k.ends_with(&suffix))
            .map(|(_, t)| *t)
            .max()
    }

    fn subs_prefix(&self, channel: Channel) -> String {
        format!(
            "{}zsub/{}/",
            self.tokens.prefix,
            channel.to_string().replace('/', "-")
        )
    }
}

impl BackendNode for ZenohNode {
    type Publisher<M: Message> = ZenohPublisher<M>;
    type Subscriber<M: Message> = ZenohSubscriber<M>;
    type Notifier = ZenohNotifier;
    type Listener = ZenohListener;

    fn publisher<M: Message>(
        &mut self,
        channel: Channel,
        _readers: &[Role],
    ) -> Result<ZenohPublisher<M>, BackendError> {
        let key = channel.service_name(&self.names);
        let publisher = self
            .process
            .session
            .declare_publisher(key.clone())
            .express(!self.process.plan.batch)
            .priority(Priority::RealTime)
            .congestion_control(CongestionControl::Drop)
            .wait()
            .map_err(io_err("declare publisher", &key))?;
        let subs_prefix = self.subs_prefix(channel);
        let seen = self.tokens.under(&subs_prefix);
        let id = self.process.ids.fetch_add(1, Ordering::Relaxed);
        Ok(ZenohPublisher {
            key,
            publisher,
            id: self.process.pub_base.wrapping_add(id),
            seq: 0,
            tokens: self.tokens.clone(),
            subs_prefix,
            seen,
            last: Vec::new(),
            _m: core::marker::PhantomData,
        })
    }

    fn subscriber<M: Message>(
        &mut self,
        channel: Channel,
    ) -> Result<ZenohSubscriber<M>, BackendError> {
        let key = channel.service_name(&self.names);
        let ring = Arc::new(Mutex::new(Ring::default()));
        let (filed, wake) = (ring.clone(), self.wake.clone());
        let subscriber = self
            .process
            .session
            .declare_subscriber(key.clone())
            .callback(move |sample| {
                let bytes = sample.payload().to_bytes().into_owned();
                {
                    let mut r = lock(&filed);
                    if let Some((publisher, seq)) = wire::origin(&bytes) {
                        let last = r.last_seq.entry(publisher).or_insert(0);
                        if seq <= *last {
                            // A re-send of what this subscriber already has.
                            return;
                        }
                        *last = seq;
                    }
                    if r.items.len() == QUEUE_CAPACITY {
                        r.items.pop_front();
                        r.overflowed += 1;
                    }
                    r.items.push_back(bytes);
                }
                wake.notify();
            })
            .wait()
            .map_err(io_err("declare subscriber", &key))?;
        // Declared after the subscriber: a publisher that sees the token can reach it.
        let id = self.process.ids.fetch_add(1, Ordering::Relaxed);
        let token_key = format!(
            "{}{}-{id}",
            self.subs_prefix(channel),
            self.process.session.zid()
        );
        let token = declare_token(&self.process.session, &token_key)?;
        Ok(ZenohSubscriber {
            ring,
            _subscriber: subscriber,
            _token: token,
            _m: core::marker::PhantomData,
        })
    }

    fn notifier(&mut self, _target: Role) -> Result<ZenohNotifier, BackendError> {
        Ok(ZenohNotifier)
    }

    fn listener(&mut self) -> Result<ZenohListener, BackendError> {
        Ok(ZenohListener {
            wake: self.wake.clone(),
        })
    }

    /// Other processes' roles with a live token, `Alive`, and those whose tokens all vanished
    /// since this node opened, `Dead`. The node remembers every vanishing its liveliness
    /// subscriber saw, so a caller that polls seldom (the plant: only when a command is late)
    /// still learns of a process that was alive and died between two of its polls; reported
    /// `Absent`, it was lost only if some poll had caught it alive.
    fn peers(&self) -> Result<Vec<(Role, Liveness)>, BackendError> {
        let alive = self.alive_roles();
        let live: BTreeSet<Role> = alive.iter().map(|(_, r, _)| *r).collect();
        let mut peers: Vec<(Role, Liveness)> = alive
            .into_iter()
            .filter(|(_, _, own)| !own)
            .map(|(_, role, _)| (role, Liveness::Alive))
            .collect();
        peers.extend(
            self.gone_roles(&live)
                .into_iter()
                .map(|r| (r, Liveness::Dead)),
        );
        Ok(peers)
    }

    fn liveness(&self, role: Role) -> Liveness {
        if self.alive_roles().iter().any(|(_, r, _)| *r == role) {
            Liveness::Alive
        } else {
            Liveness::Absent
        }
    }

    /// Nothing to remove: a process's tokens and ports go with it.
    fn remove_dead(&self, _role: Role) {}
}

impl ZenohNode {
    /// The role of this node.
    pub fn role(&self) -> Role {
        self.role
    }
}

/// Sends a channel's samples.
pub struct ZenohPublisher<M: Message> {
    key: String,
    publisher: zenoh::pubsub::Publisher<'static>,
    id: u64,
    seq: u64,
    tokens: Arc<Tokens>,
    subs_prefix: String,
    seen: BTreeSet<String>,
    last: Vec<u8>,
    _m: core::marker::PhantomData<fn(M)>,
}

impl<M: Message> Publish<M> for ZenohPublisher<M> {
    fn send(&mut self, msg: &M) -> Result<(), BackendError> {
        self.seq += 1;
        self.last.clear();
        self.last
            .extend_from_slice(&wire::header::<M>(self.id, self.seq));
        self.last.extend_from_slice(bytemuck::bytes_of(msg));
        self.publisher
            .put(self.last.clone())
            .wait()
            .map_err(io_err("put", &self.key))
    }

    fn refresh(&mut self) -> bool {
        let now = self.tokens.under(&self.subs_prefix);
        if now == self.seen {
            return false;
        }
        self.seen = now;
        if !self.last.is_empty() {
            // A failed re-send is retried on the next change or send.
            let _ = self.publisher.put(self.last.clone()).wait();
        }
        true
    }

    fn subscribers(&self) -> usize {
        self.tokens.under(&self.subs_prefix).len()
    }
}

#[derive(Default)]
struct Ring {
    items: VecDeque<Vec<u8>>,
    overflowed: u64,
    /// The newest sequence number seen per publisher id.
    last_seq: BTreeMap<u64, u64>,
}

/// Receives a channel's samples (filed by Zenoh's callback).
pub struct ZenohSubscriber<M: Message> {
    ring: Arc<Mutex<Ring>>,
    _subscriber: zenoh::pubsub::Subscriber<()>,
    _token: Token,
    _m: core::marker::PhantomData<fn() -> M>,
}

impl<M: Message> Subscribe<M> for ZenohSubscriber<M> {
    fn next(&mut self) -> Result<Option<Incoming<M>>, BackendError> {
        let mut r = lock(&self.ring);
        if r.overflowed > 0 {
            r.overflowed -= 1;
            return Ok(Some(Incoming::Rejected(DropReason::StaleTick)));
        }
        Ok(r.items
            .pop_front()
            .map(|bytes| match wire::decode::<M>(&bytes) {
                Some(msg) => Incoming::Sample(msg, Sender::Unknown),
                None => Incoming::Rejected(DropReason::BadLayout),
            }))
    }
}

/// The sample is the wake-up: nothing to do.
pub struct ZenohNotifier;

impl Notify for ZenohNotifier {
    fn notify(&mut self) -> Result<(), BackendError> {
        Ok(())
    }
}

/// Blocks until a subscriber callback signals the node's [`Wake`].
pub struct ZenohListener {
    wake: Arc<Wake>,
}

impl Listen for ZenohListener {
    fn block(&mut self, timeout: Duration) -> Result<(), BackendError> {
        poll_readable(&[self.wake.fd()], timeout)?;
        self.wake.drain();
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lease_grows_with_the_processes_per_cpu_works() {
        // The paper scenario (6 processes) on one host of 2 CPUs, or split over two.
        assert_eq!(lease_for_load(6, 2), DEFAULT_LEASE_MS);
        assert_eq!(lease_for_load(3, 2), DEFAULT_LEASE_MS);
        assert_eq!(lease_for_load(8, 2), DEFAULT_LEASE_MS);
        // One host's half of the tree of 64 on 2 CPUs.
        assert_eq!(lease_for_load(34, 2), 425);
        assert_eq!(lease_for_load(66, 2), 825);
        assert_eq!(lease_for_load(34, 0), 34 * LEASE_MS_PER_PROCESS_PER_CPU);
        assert_eq!(lease_for_load(0, 2), DEFAULT_LEASE_MS);
    }
}
