//! The plant's recorder: a thread that owns the run's outputs ([`RunOutputs`]) and feeds them
//! the ticks and faults the plant hands it, in order.
//!
//! Recording a tick (the SHA-256 digest, the summary, the latency histograms, `trace.bin`,
//! `trace.mcap`) is most of the plant's own work at 64 followers, several hundred µs to ms a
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

use std::sync::mpsc::{sync_channel, Receiver, SyncSender};
use std::thread::JoinHandle;

use ptswarm_eval::RunSummary;
use ptswarm_scenario::Scenario;
use ptswarm_trace::record::TickRecord;

use crate::faults::Fault;
use crate::output::RunOutputs;
use crate::RunError;

/// Ticks the queue holds before the plant waits for the recorder.
pub const QUEUE_TICKS: usize = 256;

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

/// The recorder thread and the queue to it.
pub struct Recorder {
    tx: Option<SyncSender<Job>>,
    thread: Option<JoinHandle<Result<Option<RunSummary>, RunError>>>,
}

impl Recorder {
    /// Starts the recorder thread on `outputs` (`scenario` describes the faults), under
    /// SCHED_IDLE when `idle`, else SCHED_OTHER at nice [`RECORDER_NICE`].
    pub fn start(outputs: RunOutputs, scenario: &Scenario, idle: bool) -> Result<Self, RunError> {
        let (tx, rx) = sync_channel(QUEUE_TICKS);
        let scenario = scenario.clone();
        let thread = std::thread::Builder::new()
            .name("ptswarm-recorder".into())
            .spawn(move || {
                lower_priority(idle);
                record(outputs, &scenario, rx)
            })
            .map_err(|e| RunError::Io(format!("cannot start the recorder thread: {e}")))?;
        Ok(Self {
            tx: Some(tx),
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
        self.tx = None;
        match self.join()? {
            Some(summary) => Ok(summary),
            None => Err(RunError::Io("the recorder ended without a summary".into())),
        }
    }

    fn send(&mut self, job: Job) -> Result<(), RunError> {
        let sent = self.tx.as_ref().map(|tx| tx.send(job).is_ok());
        match sent {
            Some(true) => Ok(()),
            _ => Err(self.failure()),
        }
    }

    /// The recorder stopped: its error.
    fn failure(&mut self) -> RunError {
        self.tx = None;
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
        self.tx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The recorder's loop: every job in order until [`Job::Finish`] (the summary) or the plant's
/// end of the queue (`None`, after flushing the trace).
fn record(
    mut outputs: RunOutputs,
    scenario: &Scenario,
    rx: Receiver<Job>,
) -> Result<Option<RunSummary>, RunError> {
    while let Ok(job) = rx.recv() {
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
    outputs.flush()?;
    Ok(None)
}

/// Puts the calling thread under SCHED_IDLE (`idle`) or SCHED_OTHER at nice
/// [`RECORDER_NICE`]; it inherited the plant's policy, SCHED_FIFO in a small paced run. The
/// roles of the swarm come first. Silently kept where refused.
fn lower_priority(idle: bool) {
    let param = libc::sched_param { sched_priority: 0 };
    let policy = if idle {
        libc::SCHED_IDLE
    } else {
        libc::SCHED_OTHER
    };
    // SAFETY: sched_setscheduler(2) / setpriority(2) on the calling thread (tid) with valid
    // arguments; no memory is shared.
    unsafe {
        let tid = libc::gettid();
        libc::sched_setscheduler(tid, policy, &param);
        if !idle {
            libc::setpriority(libc::PRIO_PROCESS, tid as libc::id_t, RECORDER_NICE);
        }
    }
}
