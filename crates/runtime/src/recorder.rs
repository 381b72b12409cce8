//! The plant's recorder: a thread that owns the run's outputs ([`RunOutputs`]) and feeds them
//! the ticks and faults the plant hands it, in order.
//!
//! Recording a tick (the SHA-256 digest, the summary, the latency histograms, `trace.bin`;
//! `trace.mcap` only when it cannot be derived from `trace.bin` after the run, see
//! [`crate::output`]) is most of the plant's own work at 64 followers, a few hundred µs a
//! tick. Done on the plant's thread it held up every round (lock-step) or the next tick's start
//! (paced, when the disk stalled a write). On its own thread, under SCHED_IDLE whatever the
//! plant's policy (when the roles sleep while they wait), it runs only on a CPU no role of the
//! swarm wants, and any role that wakes takes the CPU back at once; the plant's thread only
//! moves the tick's record into a bounded queue ([`QUEUE_TICKS`]: when the recorder falls that
//! far behind, the plant waits for it, and the CPUs it frees let the recorder catch up). With
//! roles that poll (`spin`, `yield`) no CPU is ever free, and a SCHED_IDLE recorder starved the
//! run (a `spin` lock-step fell from 56 to 10 ticks/s): the recorder then runs SCHED_OTHER at
//! nice [`RECORDER_NICE`].
//!
//! Measured back to back on the 2-vCPU VM, paper scenario, 5 s lock-step: under SCHED_OTHER at
//! nice 10 the recorder took time slices inside the rounds (round p50 97-107 µs, p99 523-686
//! µs, 7 000-7 200 ticks/s); under SCHED_IDLE round p50 84-86 µs, p99 166-267 µs, 4 700-5 500
//! ticks/s (on the plant's thread before: p50 140 µs, p99 238 µs, 3 900 ticks/s).
//!
//! The order of ticks, faults and flushes is that of the calls, so the trace and the digest
//! are the same as with the outputs on the plant's thread. A failure of the recorder (a full
//! disk) is returned by the next call, or by [`Recorder::finish`].

use std::collections::VecDeque;
use std::sync::mpsc::{sync_channel, SyncSender};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::Duration;

use ptswarm_eval::RunSummary;
use ptswarm_scenario::Scenario;
use ptswarm_trace::record::TickRecord;

use crate::faults::Fault;
use crate::output::RunOutputs;
use crate::RunError;

/// Ticks the queue holds before the plant waits for the recorder.
pub const QUEUE_TICKS: usize = 256;

/// The plant wakes the recorder when this many jobs are queued (or for a flush or the
/// finish), not for every tick: see [`BATCH_WAIT`].
pub const WAKE_AT: usize = 8;

/// The longest the recorder sleeps with jobs queued: it then records what is there, so a slow
/// paced run is recorded within this of its ticks.
///
/// Woken for every tick (a channel's `send` to a sleeping receiver), the recorder cost the
/// plant a `FUTEX_WAKE` per tick and itself a context switch per tick (`perf`: 11 % of the
/// recorder's samples in `finish_task_switch`, paper scenario with `trace.mcap`); in batches
/// both are paid once per [`WAKE_AT`] ticks, or per 10 ms.
pub const BATCH_WAIT: Duration = Duration::from_millis(10);

/// The recorder's nice value when it cannot be SCHED_IDLE (roles that poll).
pub const RECORDER_NICE: i32 = 10;

/// Paced runs: (scheduled start, actual start, round, period) of a tick, in ns.
pub type Pacing = (u64, u64, u64, u64);

/// What the plant hands the recorder.
enum Job {
    Tick(TickRecord, Option<Pacing>),
    Fault(Fault),
    FoundDead {
        index: usize,
        amended: Fault,
        event: Fault,
    },
    /// Flush the trace, then answer.
    Flush(SyncSender<()>),
    Finish {
        ticks: u64,
        extra: serde_json::Value,
    },
}

impl Job {
    /// The plant waits for the answer: wake the recorder at once.
    fn urgent(&self) -> bool {
        matches!(self, Job::Flush(_) | Job::Finish { .. })
    }
}

/// The queue between the plant (producer) and the recorder (consumer), in call order.
#[derive(Default)]
struct Queue {
    state: Mutex<QueueState>,
    /// The recorder waits here for jobs.
    ready: Condvar,
    /// The plant waits here for room.
    room: Condvar,
}

#[derive(Default)]
struct QueueState {
    jobs: VecDeque<Job>,
    /// The plant will queue nothing more (the [`Recorder`] was dropped or finished).
    closed: bool,
    /// The recorder thread ended (finished, failed or panicked): nothing is taken any more.
    stopped: bool,
    /// The recorder sleeps on `ready` / the plant on `room`: a notification is owed only then
    /// (a `Condvar` notification is a syscall even with nobody waiting).
    recorder_waiting: bool,
    plant_waiting: bool,
    /// The recorder thread's id once it runs under its lowered priority (0 before), and the
    /// plant's nice value.
    recorder_tid: libc::pid_t,
    plant_nice: i32,
    /// The plant found the queue full and raised the recorder to SCHED_OTHER at its own nice
    /// value; the recorder lowers itself again when it has caught up.
    boosted: bool,
    /// How often the plant found the queue full (and waited).
    waits: u64,
}

impl QueueState {
    /// The plant waits for the recorder: raises it to SCHED_OTHER at the plant's nice value
    /// (once its thread runs lowered), until it has caught up.
    ///
    /// Without this, the end of a run waited for a SCHED_IDLE recorder to write `trace.csv`
    /// and `trace.mcap`: with two other busy processes on the 2 CPUs, Ctrl-C to a paced paper
    /// run took 0.2-4.7 s to stop (9 runs of 10 over 1.3 s), against 0.09-0.31 s on an idle
    /// host; 0.12-0.74 s with the recorder raised.
    fn boost(&mut self) {
        if !self.boosted && self.recorder_tid != 0 {
            set_priority(self.recorder_tid, Priority::Normal(self.plant_nice));
            self.boosted = true;
        }
    }
}

impl Queue {
    fn lock(&self) -> MutexGuard<'_, QueueState> {
        // A panic while holding the lock leaves only a queue of jobs behind: still usable.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The plant's side: queues `job`, waiting while the queue is full; `false` when the
    /// recorder has stopped.
    ///
    /// A full queue is a recorder slower than the swarm (64 followers with a live
    /// `trace.mcap`), or
    /// one that gets no CPU: when other work keeps both CPUs busy, a SCHED_IDLE thread (weight
    /// 3 against 1 024 at nice 0) runs about 0.3 % of the time, so recording 256 ticks took
    /// seconds and the whole swarm waited (followers ended as the plant fell silent for their
    /// 10 s idle timeout). The plant, which waits for it anyway, raises it to SCHED_OTHER at
    /// the plant's nice value until it has caught up.
    fn push(&self, job: Job) -> bool {
        let mut st = self.lock();
        if st.jobs.len() >= QUEUE_TICKS && !st.stopped {
            st.waits += 1;
        }
        while st.jobs.len() >= QUEUE_TICKS && !st.stopped {
            st.boost();
            if st.recorder_waiting {
                self.ready.notify_one();
            }
            st.plant_waiting = true;
            st = self.room.wait(st).unwrap_or_else(|e| e.into_inner());
            st.plant_waiting = false;
        }
        if st.stopped {
            return false;
        }
        if job.urgent() {
            // The plant waits for the answer (a flush, the run's end): the recorder works at
            // the plant's priority until it has caught up.
            st.boost();
        }
        let wake = job.urgent() || st.jobs.len() + 1 >= WAKE_AT;
        st.jobs.push_back(job);
        if wake && st.recorder_waiting {
            self.ready.notify_one();
        }
        true
    }

    /// The plant's side: nothing more comes (again: no change). The plant then waits for the
    /// recorder to end, so the recorder is raised to the plant's priority.
    fn close(&self) {
        let mut st = self.lock();
        st.closed = true;
        st.boost();
        if st.recorder_waiting {
            self.ready.notify_one();
        }
    }

    /// The recorder's side: moves every queued job into `batch` (empty on entry), sleeping
    /// until there is one; `false` when the queue is closed and empty. Caught up (the queue
    /// empty) after the plant raised it, it goes back to `lowered`, unless the queue is closed
    /// (the plant waits for its last flush).
    fn take(&self, batch: &mut VecDeque<Job>, lowered: Priority) -> bool {
        let mut st = self.lock();
        if st.boosted && st.jobs.is_empty() && !st.closed {
            set_priority(st.recorder_tid, lowered);
            st.boosted = false;
        }
        loop {
            if !st.jobs.is_empty() {
                std::mem::swap(&mut st.jobs, batch);
                if st.plant_waiting {
                    self.room.notify_one();
                }
                return true;
            }
            if st.closed {
                return false;
            }
            st.recorder_waiting = true;
            st = self
                .ready
                .wait_timeout(st, BATCH_WAIT)
                .unwrap_or_else(|e| e.into_inner())
                .0;
            st.recorder_waiting = false;
        }
    }

    /// The recorder's side, once its priority is lowered: the plant may raise it from now on.
    fn lowered(&self, tid: libc::pid_t) {
        self.lock().recorder_tid = tid;
    }

    /// The plant's side: how often it found the queue full.
    fn waits(&self) -> u64 {
        self.lock().waits
    }

    /// The recorder's side, on every way out of its thread: the plant stops waiting for it.
    fn stop(&self) {
        let mut st = self.lock();
        st.stopped = true;
        if st.plant_waiting {
            self.room.notify_one();
        }
    }
}

/// Marks the queue stopped when the recorder thread ends, however it ends (a panic too).
struct StopOnDrop(Arc<Queue>);

impl Drop for StopOnDrop {
    fn drop(&mut self) {
        self.0.stop();
    }
}

/// The recorder thread and the queue to it.
pub struct Recorder {
    queue: Arc<Queue>,
    /// Taken when the thread is joined (the finish, a failure): nothing more is queued then.
    thread: Option<JoinHandle<Result<Option<RunSummary>, RunError>>>,
}

impl Recorder {
    /// Starts the recorder thread on `outputs` (`scenario` describes the faults), under
    /// SCHED_IDLE when `idle`, else SCHED_OTHER at nice [`RECORDER_NICE`]; raised to the
    /// plant's nice value while the plant waits for it (a full queue, a flush, the run's end).
    pub fn start(outputs: RunOutputs, scenario: &Scenario, idle: bool) -> Result<Self, RunError> {
        let queue = Arc::new(Queue::default());
        // SAFETY: getpriority(2) of the calling thread (it cannot fail for the caller itself).
        queue.lock().plant_nice = unsafe { libc::getpriority(libc::PRIO_PROCESS, 0) };
        let scenario = scenario.clone();
        let theirs = queue.clone();
        let thread = std::thread::Builder::new()
            .name("ptswarm-recorder".into())
            .spawn(move || {
                let _stop = StopOnDrop(theirs.clone());
                let lowered = if idle { Priority::Idle } else { Priority::Nice };
                // SAFETY: gettid(2) has no preconditions.
                let tid = unsafe { libc::gettid() };
                set_priority(tid, lowered);
                theirs.lowered(tid);
                record(outputs, &scenario, &theirs, lowered)
            })
            .map_err(|e| RunError::Io(format!("cannot start the recorder thread: {e}")))?;
        Ok(Self {
            queue,
            thread: Some(thread),
        })
    }

    /// Queues an integrated tick (and, paced, its pacing figures).
    pub fn observe(&mut self, record: TickRecord, pacing: Option<Pacing>) -> Result<(), RunError> {
        self.send(Job::Tick(record, pacing))
    }

    /// Queues a fault ([`RunOutputs::fault`]).
    pub fn fault(&mut self, fault: Fault) -> Result<(), RunError> {
        self.send(Job::Fault(fault))
    }

    /// Queues a loss found dead ([`RunOutputs::found_dead`]).
    pub fn found_dead(
        &mut self,
        index: usize,
        amended: Fault,
        event: Fault,
    ) -> Result<(), RunError> {
        self.send(Job::FoundDead {
            index,
            amended,
            event,
        })
    }

    /// Records everything queued and flushes the trace to the OS; returns when done (the
    /// plant calls it before a fault that targets itself).
    pub fn flush(&mut self) -> Result<(), RunError> {
        let (ack, done) = sync_channel(1);
        self.send(Job::Flush(ack))?;
        match done.recv() {
            Ok(()) => Ok(()),
            Err(_) => Err(self.failure()),
        }
    }

    /// Records everything queued, writes the end of the outputs ([`RunOutputs::finish`]) and
    /// returns the summary.
    pub fn finish(mut self, ticks: u64, extra: serde_json::Value) -> Result<RunSummary, RunError> {
        self.send(Job::Finish { ticks, extra })?;
        self.queue.close();
        let waits = self.queue.waits();
        if waits > 0 {
            tracing::info!(
                "the recorder fell {QUEUE_TICKS} ticks behind {waits} times: the plant waited \
                 for it, at the plant's priority meanwhile"
            );
        }
        match self.join()? {
            Some(summary) => Ok(summary),
            None => Err(RunError::Io("the recorder ended without a summary".into())),
        }
    }

    fn send(&mut self, job: Job) -> Result<(), RunError> {
        if self.thread.is_some() && self.queue.push(job) {
            Ok(())
        } else {
            Err(self.failure())
        }
    }

    /// The recorder stopped: its error.
    fn failure(&mut self) -> RunError {
        self.queue.close();
        match self.join() {
            Err(e) => e,
            Ok(_) => RunError::Io("the recorder thread ended early".into()),
        }
    }

    fn join(&mut self) -> Result<Option<RunSummary>, RunError> {
        match self.thread.take().map(JoinHandle::join) {
            Some(Ok(result)) => result,
            Some(Err(_)) => Err(RunError::Io("the recorder thread panicked".into())),
            None => Err(RunError::Io("the recorder thread already ended".into())),
        }
    }
}

impl Drop for Recorder {
    /// An unfinished run (an error on the plant's side): the queued ticks are still recorded
    /// and the trace flushed, so that what happened until then is on disk.
    fn drop(&mut self) {
        self.queue.close();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The recorder's loop: every job in order, in batches, until [`Job::Finish`] (the summary)
/// or the plant's end of the queue (`None`, after flushing the trace).
fn record(
    mut outputs: RunOutputs,
    scenario: &Scenario,
    queue: &Queue,
    lowered: Priority,
) -> Result<Option<RunSummary>, RunError> {
    let mut batch = VecDeque::with_capacity(QUEUE_TICKS);
    while queue.take(&mut batch, lowered) {
        while let Some(job) = batch.pop_front() {
            match job {
                Job::Tick(record, pacing) => {
                    outputs.observe(&record)?;
                    if let Some((s, a, r, p)) = pacing {
                        outputs.observe_pacing(s, a, r, p);
                    }
                }
                Job::Fault(f) => outputs.fault(&f, scenario)?,
                Job::FoundDead {
                    index,
                    amended,
                    event,
                } => outputs.found_dead(index, &amended, &event, scenario)?,
                Job::Flush(ack) => {
                    outputs.flush()?;
                    let _ = ack.send(());
                }
                Job::Finish { ticks, extra } => return outputs.finish(ticks, extra).map(Some),
            }
        }
    }
    outputs.flush()?;
    Ok(None)
}

/// The recorder thread's scheduling.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Priority {
    /// SCHED_IDLE: runs only on a CPU nothing else wants (the roles sleep while they wait).
    Idle,
    /// SCHED_OTHER at nice [`RECORDER_NICE`] (the roles poll: a SCHED_IDLE recorder would
    /// never run).
    Nice,
    /// SCHED_OTHER at the plant's nice value, while the plant waits for it to catch up.
    Normal(i32),
}

/// Puts thread `tid` of this process under `priority`. The recorder starts with the plant's
/// policy (SCHED_FIFO in a small paced run) and lowers itself: the roles of the swarm come
/// first. Silently kept where refused (an unprivileged process may not lower a nice value).
fn set_priority(tid: libc::pid_t, priority: Priority) {
    let param = libc::sched_param { sched_priority: 0 };
    let (policy, nice) = match priority {
        Priority::Idle => (libc::SCHED_IDLE, None),
        Priority::Nice => (libc::SCHED_OTHER, Some(RECORDER_NICE)),
        Priority::Normal(nice) => (libc::SCHED_OTHER, Some(nice)),
    };
    // SAFETY: sched_setscheduler(2) / setpriority(2) on a thread of this process with valid
    // arguments; no memory is shared.
    unsafe {
        libc::sched_setscheduler(tid, policy, &param);
        if let Some(nice) = nice {
            libc::setpriority(libc::PRIO_PROCESS, tid as libc::id_t, nice);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicBool, Ordering};

    fn tick(k: u64) -> Job {
        Job::Tick(
            TickRecord {
                tick: k,
                ..TickRecord::default()
            },
            None,
        )
    }

    fn ticks_of(batch: &VecDeque<Job>) -> Vec<u64> {
        batch
            .iter()
            .map(|j| match j {
                Job::Tick(r, _) => r.tick,
                _ => u64::MAX,
            })
            .collect()
    }

    #[test]
    fn queue_hands_jobs_over_in_order_and_in_batches_works() {
        let q = Queue::default();
        for k in 0..5 {
            assert!(q.push(tick(k)));
        }
        let mut batch = VecDeque::new();
        assert!(q.take(&mut batch, Priority::Idle));
        assert_eq!(ticks_of(&batch), vec![0, 1, 2, 3, 4]);
        batch.clear();
        q.close();
        // Closed and empty: the recorder's loop ends.
        assert!(!q.take(&mut batch, Priority::Idle));
    }

    #[test]
    fn queue_makes_the_plant_wait_when_full_works() {
        let q = Arc::new(Queue::default());
        for k in 0..QUEUE_TICKS as u64 {
            assert!(q.push(tick(k)));
        }
        let pushed = Arc::new(AtomicBool::new(false));
        let plant = {
            let (q, pushed) = (q.clone(), pushed.clone());
            std::thread::spawn(move || {
                let ok = q.push(tick(QUEUE_TICKS as u64));
                pushed.store(true, Ordering::SeqCst);
                ok
            })
        };
        std::thread::sleep(Duration::from_millis(50));
        assert!(
            !pushed.load(Ordering::SeqCst),
            "a full queue took one more job"
        );
        let mut batch = VecDeque::new();
        assert!(q.take(&mut batch, Priority::Idle));
        assert_eq!(batch.len(), QUEUE_TICKS);
        assert!(plant.join().unwrap());
        batch.clear();
        assert!(q.take(&mut batch, Priority::Idle));
        assert_eq!(ticks_of(&batch), vec![QUEUE_TICKS as u64]);
    }

    /// The calling thread's scheduling policy.
    fn policy() -> libc::c_int {
        // SAFETY: sched_getscheduler(2) of the calling thread.
        unsafe { libc::sched_getscheduler(0) }
    }

    /// Waits until the recorder sleeps on an empty queue (past its check to lower itself).
    fn recorder_idle(q: &Queue) {
        loop {
            {
                let st = q.lock();
                if st.recorder_waiting && st.jobs.is_empty() {
                    return;
                }
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    #[test]
    fn the_plant_waiting_raises_an_idle_recorder_until_it_caught_up_works() {
        // SAFETY: geteuid(2) has no preconditions.
        if unsafe { libc::geteuid() } != 0 {
            eprintln!(
                "skipped: leaving SCHED_IDLE for SCHED_OTHER needs root (or a RLIMIT_NICE that \
                 allows the plant's nice value)"
            );
            return;
        }
        let q = Arc::new(Queue::default());
        let recorder = {
            let q = q.clone();
            std::thread::spawn(move || {
                // SAFETY: gettid(2) has no preconditions.
                let tid = unsafe { libc::gettid() };
                set_priority(tid, Priority::Idle);
                let idle = policy();
                q.lowered(tid);
                while !q.lock().plant_waiting {
                    std::thread::sleep(Duration::from_millis(1));
                }
                let raised = policy();
                let mut batch = VecDeque::new();
                let mut taken = Vec::new();
                while q.take(&mut batch, Priority::Idle) {
                    taken.push((ticks_of(&batch), policy()));
                    batch.clear();
                }
                (idle, raised, taken, policy())
            })
        };
        while q.lock().recorder_tid == 0 {
            std::thread::sleep(Duration::from_millis(1));
        }
        // A full queue: the plant waits, and raises the recorder.
        for k in 0..=QUEUE_TICKS as u64 {
            assert!(q.push(tick(k)));
        }
        recorder_idle(&q);
        // Caught up: lowered again, so the next tick is taken under SCHED_IDLE.
        let late = QUEUE_TICKS as u64 + 1;
        assert!(q.push(tick(late)));
        recorder_idle(&q);
        // A flush (the plant waits for its answer) raises it.
        let (ack, done) = sync_channel(1);
        assert!(q.push(Job::Flush(ack)));
        drop(done);
        recorder_idle(&q);
        // The end of the run (the plant joins it) raises it for good.
        q.close();
        let (idle, raised, taken, end) = recorder.join().unwrap();
        assert_eq!(idle, libc::SCHED_IDLE);
        assert_eq!(raised, libc::SCHED_OTHER, "raised while the plant waits");
        assert_eq!(q.waits(), 1);
        let policy_of = |tick: u64| {
            taken
                .iter()
                .find(|(ticks, _)| ticks.contains(&tick))
                .map(|(_, p)| *p)
        };
        assert_eq!(policy_of(0), Some(libc::SCHED_OTHER), "{taken:?}");
        assert_eq!(
            policy_of(late),
            Some(libc::SCHED_IDLE),
            "lowered once caught up"
        );
        assert_eq!(
            policy_of(u64::MAX),
            Some(libc::SCHED_OTHER),
            "raised for a flush"
        );
        assert_eq!(end, libc::SCHED_OTHER, "raised for the run's end");
        let all: Vec<u64> = taken.iter().flat_map(|(t, _)| t.clone()).collect();
        let expected: Vec<u64> = (0..=late).chain([u64::MAX]).collect();
        assert_eq!(all, expected);
    }

    #[test]
    fn queue_releases_a_waiting_plant_when_the_recorder_stops_works() {
        let q = Arc::new(Queue::default());
        for k in 0..QUEUE_TICKS as u64 {
            assert!(q.push(tick(k)));
        }
        let plant = {
            let q = q.clone();
            std::thread::spawn(move || q.push(tick(0)))
        };
        std::thread::sleep(Duration::from_millis(20));
        // The recorder thread ends (a failure): the plant's push returns false, not hangs.
        drop(StopOnDrop(q.clone()));
        assert!(!plant.join().unwrap());
        assert!(!q.push(tick(1)));
    }

    #[test]
    fn queue_hands_a_concurrent_recorder_every_job_in_order_works() {
        // A recorder thread taking batches while the plant pushes (woken by every WAKE_AT-th
        // job, by the urgent flush, or by its own BATCH_WAIT) gets every job once, in order.
        let q = Arc::new(Queue::default());
        let recorder = {
            let q = q.clone();
            std::thread::spawn(move || {
                let mut all = Vec::new();
                let mut batch = VecDeque::new();
                while q.take(&mut batch, Priority::Idle) {
                    all.extend(ticks_of(&batch));
                    batch.clear();
                }
                all
            })
        };
        for k in 0..100 {
            assert!(q.push(tick(k)));
        }
        let (ack, done) = sync_channel(1);
        assert!(q.push(Job::Flush(ack)));
        drop(done);
        q.close();
        let all = recorder.join().unwrap();
        let expected: Vec<u64> = (0..100).chain([u64::MAX]).collect();
        assert_eq!(all, expected);
    }
}
