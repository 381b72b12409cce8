//! The in-process backend: every "process" of a run is a thread (or just a value) of one
//! process, connected through a hub keyed by run id. For fast, deterministic unit tests of
//! the role loops and of the protocol core; no files, no shared memory, nothing left behind.
//!
//! It behaves like the process backends where the protocol can tell: one queue of
//! [`QUEUE_CAPACITY`] samples per subscriber (the oldest overwritten, as iceoryx2's safe
//! overflow), a history of one sample per channel delivered to a subscriber that connects
//! late, wake-ups per role, and a sender proof ([`Sender::Role`]) as strong as a Unix socket's.
//!
//! # Using it in a test
//!
//! Open the endpoints as for any backend, with [`InProcess`] as the type parameter, one
//! thread per role (each endpoint is `Send`):
//!
//! ```
//! use ptswarm_transport::{inproc::InProcess, Follower, Leader, Plant, WaitStrategy};
//! let run = "doc-inproc"; // unique per test
//! let plant = Plant::<InProcess>::new(run, 2, WaitStrategy::Block).unwrap();
//! let leader = Leader::<InProcess>::new(run, &[0], 2, WaitStrategy::Block).unwrap();
//! let f0 = Follower::<InProcess>::new(run, 0, &[None], &[1], 2, WaitStrategy::Block).unwrap();
//! let f1 = std::thread::spawn(move || {
//!     Follower::<InProcess>::new(run, 1, &[Some(0)], &[], 2, WaitStrategy::Block).map(|_| ())
//! });
//! f1.join().unwrap().unwrap();
//! # drop((plant, leader, f0));
//! ```
//!
//! # Faults
//!
//! * [`kill`]`(run, role)`: the role's process "dies by SIGKILL": its liveness becomes
//!   [`Liveness::Dead`] until the plant's `dead_peers` (or [`Backend::cleanup_stale`]) removes
//!   it, nothing it sends arrives, and its own waits and sends fail with [`InProcError::Killed`]
//!   (so its thread ends). A new endpoint of the same role afterwards is a restart.
//! * [`hang`]`(run, role)`: the role stays alive but is silent: its sends are swallowed.
//!   [`resume`] ends the hang.

use std::collections::{BTreeMap, VecDeque};
use std::sync::atomic::{AtomicU8, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, LazyLock, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use ptswarm_msgs::{Message, Role, ServiceNames};

use crate::backend::{
    Backend, BackendNode, Channel, Incoming, Listen, Liveness, Notify, Publish, Sender, Subscribe,
    Swarm,
};
use crate::error::BackendError;

/// Samples a subscriber's queue holds; the oldest is overwritten beyond.
pub const QUEUE_CAPACITY: usize = 4;

/// What the in-process backend refuses.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum InProcError {
    /// The endpoint's role was killed by [`kill`] (or its node removed as dead).
    #[error("{0} was killed")]
    Killed(Role),
}

/// The in-process backend (a marker type: the hub is global, keyed by run id).
#[derive(Debug, Clone, Copy, Default)]
pub struct InProcess;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
enum Status {
    Alive,
    Hung,
    Killed,
}

/// A node's status, read without the run's lock (spinning pollers must not contend for it).
#[derive(Default)]
struct StatusCell(AtomicU8);

impl StatusCell {
    fn get(&self) -> Status {
        match self.0.load(Ordering::Acquire) {
            0 => Status::Alive,
            1 => Status::Hung,
            _ => Status::Killed,
        }
    }
    fn set(&self, s: Status) {
        self.0.store(s as u8, Ordering::Release);
    }
}

/// One subscriber's queue; `len` lets a poller see "empty" without taking the lock.
#[derive(Default)]
struct SubQueue {
    len: AtomicUsize,
    q: Mutex<VecDeque<(Vec<u8>, Role)>>,
}

struct Wake {
    flag: Mutex<bool>,
    cv: Condvar,
}

impl Wake {
    fn set(&self) {
        *lock(&self.flag) = true;
        self.cv.notify_all();
    }
}

struct NodeEntry {
    role: Role,
    status: Arc<StatusCell>,
    wake: Arc<Wake>,
}

struct SubEntry {
    channel: Channel,
    node: u64,
    queue: Arc<SubQueue>,
}

#[derive(Default)]
struct RunState {
    next_id: u64,
    nodes: BTreeMap<u64, NodeEntry>,
    subs: BTreeMap<u64, SubEntry>,
    /// The last sample of each channel (history of one) and a generation bumped whenever a
    /// subscriber joins.
    last: BTreeMap<Channel, (Vec<u8>, Role)>,
    generation: BTreeMap<Channel, u64>,
}

impl RunState {
    fn status(&self, node: u64) -> Status {
        self.nodes
            .get(&node)
            .map_or(Status::Killed, |n| n.status.get())
    }

    fn liveness(&self, role: Role, except: Option<u64>) -> Liveness {
        let mut dead = false;
        for (id, n) in &self.nodes {
            if Some(*id) == except || n.role != role {
                continue;
            }
            match n.status.get() {
                Status::Alive | Status::Hung => return Liveness::Alive,
                Status::Killed => dead = true,
            }
        }
        if dead {
            Liveness::Dead
        } else {
            Liveness::Absent
        }
    }

    fn remove_node(&mut self, node: u64) {
        self.nodes.remove(&node);
        self.subs.retain(|_, s| s.node != node);
    }
}

struct Run {
    state: Mutex<RunState>,
}

static HUB: LazyLock<Mutex<BTreeMap<String, Arc<Run>>>> = LazyLock::new(Default::default);

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

fn run_of(run_id: &str) -> Option<Arc<Run>> {
    lock(&HUB).get(run_id).cloned()
}

fn killed(role: Role) -> BackendError {
    Box::new(InProcError::Killed(role))
}

/// Makes every endpoint of `role` in run `run_id` look killed by SIGKILL (see the
/// [module docs](self#faults)); returns whether there was one.
pub fn kill(run_id: &str, role: Role) -> bool {
    let Some(run) = run_of(run_id) else {
        return false;
    };
    let mut st = lock(&run.state);
    let mut any = false;
    for n in st.nodes.values_mut().filter(|n| n.role == role) {
        if n.status.get() != Status::Killed {
            n.status.set(Status::Killed);
            n.wake.set();
            any = true;
        }
    }
    any
}

/// Makes `role` in run `run_id` silent but alive (its sends are swallowed); returns whether
/// there was such an endpoint.
pub fn hang(run_id: &str, role: Role) -> bool {
    set_status(run_id, role, Status::Alive, Status::Hung)
}

/// Ends a [`hang`]; returns whether there was a hung endpoint.
pub fn resume(run_id: &str, role: Role) -> bool {
    set_status(run_id, role, Status::Hung, Status::Alive)
}

fn set_status(run_id: &str, role: Role, from: Status, to: Status) -> bool {
    let Some(run) = run_of(run_id) else {
        return false;
    };
    let mut st = lock(&run.state);
    let mut any = false;
    for n in st
        .nodes
        .values_mut()
        .filter(|n| n.role == role && n.status.get() == from)
    {
        n.status.set(to);
        any = true;
    }
    any
}

/// A node of the in-process backend.
pub struct InProcNode {
    run_id: String,
    run: Arc<Run>,
    id: u64,
    role: Role,
}

impl Drop for InProcNode {
    fn drop(&mut self) {
        let mut hub = lock(&HUB);
        let mut st = lock(&self.run.state);
        // A killed process leaves its node behind (dead) until someone removes it.
        if st.status(self.id) != Status::Killed {
            st.remove_node(self.id);
        } else {
            st.subs.retain(|_, s| s.node != self.id);
        }
        if st.nodes.is_empty() {
            hub.remove(&self.run_id);
        }
    }
}

impl Backend for InProcess {
    type Node = InProcNode;
    const NAME: &'static str = "in-process";
    const PROVES_SENDER: bool = true;

    fn open_node(
        names: &ServiceNames,
        role: Role,
        _swarm: Swarm,
    ) -> Result<Self::Node, BackendError> {
        let mut hub = lock(&HUB);
        let run = hub
            .entry(names.run_id().to_owned())
            .or_insert_with(|| {
                Arc::new(Run {
                    state: Mutex::new(RunState::default()),
                })
            })
            .clone();
        let mut st = lock(&run.state);
        st.next_id += 1;
        let id = st.next_id;
        st.nodes.insert(
            id,
            NodeEntry {
                role,
                status: Arc::default(),
                wake: Arc::new(Wake {
                    flag: Mutex::new(false),
                    cv: Condvar::new(),
                }),
            },
        );
        drop(st);
        Ok(InProcNode {
            run_id: names.run_id().to_owned(),
            run,
            id,
            role,
        })
    }

    fn cleanup_stale() -> usize {
        let runs: Vec<Arc<Run>> = lock(&HUB).values().cloned().collect();
        let mut removed = 0;
        for run in runs {
            let mut st = lock(&run.state);
            let dead: Vec<u64> = st
                .nodes
                .iter()
                .filter(|(_, n)| n.status.get() == Status::Killed)
                .map(|(id, _)| *id)
                .collect();
            for id in dead {
                st.remove_node(id);
                removed += 1;
            }
        }
        removed
    }

    fn run_resources(names: &ServiceNames) -> Result<Vec<String>, BackendError> {
        let Some(run) = run_of(names.run_id()) else {
            return Ok(Vec::new());
        };
        let st = lock(&run.state);
        let mut out: Vec<String> = st.nodes.values().map(|n| names.node_name(n.role)).collect();
        out.extend(st.last.keys().map(|c| c.service_name(names)));
        out.sort();
        out.dedup();
        Ok(out)
    }
}

impl BackendNode for InProcNode {
    type Publisher<M: Message> = InProcPublisher;
    type Subscriber<M: Message> = InProcSubscriber;
    type Notifier = InProcNotifier;
    type Listener = InProcListener;

    fn publisher<M: Message>(
        &mut self,
        channel: Channel,
        _readers: &[Role],
    ) -> Result<InProcPublisher, BackendError> {
        let seen = *lock(&self.run.state).generation.get(&channel).unwrap_or(&0);
        Ok(InProcPublisher {
            run: self.run.clone(),
            node: self.id,
            role: self.role,
            channel,
            seen,
        })
    }

    fn subscriber<M: Message>(
        &mut self,
        channel: Channel,
    ) -> Result<InProcSubscriber, BackendError> {
        let mut st = lock(&self.run.state);
        st.next_id += 1;
        let id = st.next_id;
        let queue = Arc::new(SubQueue::default());
        if let Some(last) = st.last.get(&channel).cloned() {
            lock(&queue.q).push_back(last);
            queue.len.store(1, Ordering::Release);
        }
        st.subs.insert(
            id,
            SubEntry {
                channel,
                node: self.id,
                queue: queue.clone(),
            },
        );
        *st.generation.entry(channel).or_default() += 1;
        let status = st
            .nodes
            .get(&self.id)
            .map(|n| n.status.clone())
            .ok_or_else(|| killed(self.role))?;
        Ok(InProcSubscriber {
            run: self.run.clone(),
            status,
            role: self.role,
            id,
            queue,
        })
    }

    fn notifier(&mut self, target: Role) -> Result<InProcNotifier, BackendError> {
        Ok(InProcNotifier {
            run: self.run.clone(),
            target,
        })
    }

    fn listener(&mut self) -> Result<InProcListener, BackendError> {
        let st = lock(&self.run.state);
        let (wake, status) = st
            .nodes
            .get(&self.id)
            .map(|n| (n.wake.clone(), n.status.clone()))
            .ok_or_else(|| killed(self.role))?;
        Ok(InProcListener {
            status,
            role: self.role,
            wake,
        })
    }

    fn peers(&self) -> Result<Vec<(Role, Liveness)>, BackendError> {
        let st = lock(&self.run.state);
        Ok(st
            .nodes
            .iter()
            .filter(|(id, _)| **id != self.id)
            .map(|(_, n)| {
                let l = match n.status.get() {
                    Status::Killed => Liveness::Dead,
                    _ => Liveness::Alive,
                };
                (n.role, l)
            })
            .collect())
    }

    fn liveness(&self, role: Role) -> Liveness {
        lock(&self.run.state).liveness(role, Some(self.id))
    }

    fn remove_dead(&self, role: Role) {
        let mut st = lock(&self.run.state);
        let dead: Vec<u64> = st
            .nodes
            .iter()
            .filter(|(_, n)| n.role == role && n.status.get() == Status::Killed)
            .map(|(id, _)| *id)
            .collect();
        for id in dead {
            st.remove_node(id);
        }
    }
}

/// The sending half of an in-process channel.
pub struct InProcPublisher {
    run: Arc<Run>,
    node: u64,
    role: Role,
    channel: Channel,
    seen: u64,
}

impl<M: Message> Publish<M> for InProcPublisher {
    fn send(&mut self, msg: &M) -> Result<(), BackendError> {
        let mut st = lock(&self.run.state);
        match st.status(self.node) {
            Status::Killed => return Err(killed(self.role)),
            Status::Hung => return Ok(()),
            Status::Alive => {}
        }
        let bytes = bytemuck::bytes_of(msg).to_vec();
        for sub in st.subs.values().filter(|s| s.channel == self.channel) {
            let mut q = lock(&sub.queue.q);
            if q.len() == QUEUE_CAPACITY {
                q.pop_front();
            }
            q.push_back((bytes.clone(), self.role));
            sub.queue.len.store(q.len(), Ordering::Release);
        }
        st.last.insert(self.channel, (bytes, self.role));
        Ok(())
    }

    fn refresh(&mut self) -> bool {
        // History is delivered when a subscriber joins; report the join so readers are woken.
        let now = *lock(&self.run.state)
            .generation
            .get(&self.channel)
            .unwrap_or(&0);
        let changed = now != self.seen;
        self.seen = now;
        changed
    }

    fn subscribers(&self) -> usize {
        let st = lock(&self.run.state);
        st.subs
            .values()
            .filter(|s| s.channel == self.channel && st.status(s.node) != Status::Killed)
            .count()
    }
}

/// The receiving half of an in-process channel.
pub struct InProcSubscriber {
    run: Arc<Run>,
    status: Arc<StatusCell>,
    role: Role,
    id: u64,
    queue: Arc<SubQueue>,
}

impl Drop for InProcSubscriber {
    fn drop(&mut self) {
        lock(&self.run.state).subs.remove(&self.id);
    }
}

impl<M: Message> Subscribe<M> for InProcSubscriber {
    fn next(&mut self) -> Result<Option<Incoming<M>>, BackendError> {
        if self.status.get() == Status::Killed {
            return Err(killed(self.role));
        }
        if self.queue.len.load(Ordering::Acquire) == 0 {
            return Ok(None);
        }
        let mut q = lock(&self.queue.q);
        let Some((bytes, from)) = q.pop_front() else {
            return Ok(None);
        };
        self.queue.len.store(q.len(), Ordering::Release);
        drop(q);
        Ok(Some(match bytemuck::try_pod_read_unaligned::<M>(&bytes) {
            Ok(msg) => Incoming::Sample(msg, Sender::Role(from)),
            Err(_) => Incoming::Rejected(crate::DropReason::BadLayout),
        }))
    }
}

/// Wakes the endpoints of one role.
pub struct InProcNotifier {
    run: Arc<Run>,
    target: Role,
}

impl Notify for InProcNotifier {
    fn notify(&mut self) -> Result<(), BackendError> {
        let st = lock(&self.run.state);
        for n in st.nodes.values().filter(|n| n.role == self.target) {
            n.wake.set();
        }
        Ok(())
    }
}

/// An endpoint's wake-up.
pub struct InProcListener {
    status: Arc<StatusCell>,
    role: Role,
    wake: Arc<Wake>,
}

impl Listen for InProcListener {
    fn block(&mut self, timeout: Duration) -> Result<(), BackendError> {
        if self.status.get() == Status::Killed {
            return Err(killed(self.role));
        }
        let deadline = Instant::now() + timeout;
        let mut flag = lock(&self.wake.flag);
        while !*flag {
            let now = Instant::now();
            if now >= deadline {
                return Ok(());
            }
            flag = match self.wake.cv.wait_timeout(flag, deadline - now) {
                Ok((g, _)) => g,
                Err(e) => e.into_inner().0,
            };
        }
        *flag = false;
        Ok(())
    }
}
