//! Wake-ups through futexes: one shared-memory table per run and host, one slot per role.
//!
//! # Why not iceoryx2's event
//!
//! iceoryx2's `ipc::Service` event is a Unix datagram socket per listener: every wake-up of a
//! sleeping process is a `sendto`, every block a `setsockopt` (the timeout), `fcntl`s and a
//! `recvfrom`, and the kernel's socket wake-up is a *sync* wake-up, which puts the woken
//! process on the waker's CPU, behind the waker. On the 2-vCPU VM a paced round of the paper
//! scenario then wakes its followers one after the other. iceoryx2-cal's semaphore event
//! blocks in `sem_wait` but its timed wait is an adaptive spin (yields, then sleeps), and the
//! core needs a real timed block (the shutdown flag, liveness, deadlines).
//!
//! So a wake-up here is a futex word in shared memory, the same memory every process of the
//! run on this host maps:
//!
//! * **notify** adds one to the target's `seq` and, only if the target said it is asleep,
//!   calls `FUTEX_WAKE`: a target that polls (the yield phase of `hybrid`, `yield`) costs no
//!   syscall at all.
//! * **block** says "asleep" and how many notifications it waits for (`want`: the wait loop
//!   marks `seq` before each poll and the poll says how many inputs are still missing, each
//!   announced by one notification), re-reads `seq`, and sleeps in `FUTEX_WAIT` until `seq`
//!   reaches `want`; a notifier calls `FUTEX_WAKE` only for the notification that reaches it.
//!   A plant waiting for 64 commands is woken once, by the last, instead of 64 times (each a
//!   context switch and a poll of every pending subscriber). Both sides use sequentially
//!   consistent atomics: either the notifier sees "asleep" and `want`, or the listener sees
//!   the new `seq`; no wake-up is lost. More notifications than inputs (a re-offer, a
//!   refresh, a stray sample) only wake it early. The timeout is the kernel's, relative, on
//!   the monotonic clock.
//!
//! # The table
//!
//! `/dev/shm/ptswarm_wake.<run-id>` (POSIX shared memory `ptswarm_wake.<run-id>`; `.` is not
//! a run-id character, so the name is unambiguous), [`TABLE_LEN`] bytes, created zeroed by
//! whichever process of the run opens it first (all zeros is the valid initial state: no
//! initialisation race). Slots: plant, leader, launcher, bench server, bench client,
//! [`TOOL_SLOTS`] slots shared by tools (a hash of the tool's name: two tools on one slot get
//! each other's wake-ups, which is allowed, never a lost one), then one per follower up to
//! [`MAX_FOLLOWERS`].
//!
//! **The group.** Waking the 4 followers and the leader of the paper scenario one by one cost
//! the plant about 20 µs per `FUTEX_WAKE` on the VM (each wakes a sleeper on another vCPU,
//! and each woken follower may preempt the plant before it wakes the next). So followers
//! and the leader also wait on one group slot (`futex_waitv` on both words, Linux 5.16+;
//! before, they wait on their own word in 1 ms slices and look at the group's in between),
//! and the plant notifies the group once per tick, after it published every state
//! ([`WakeTable::group_notifier`]): one syscall wakes them all. The group slot's `sleeping` is
//! a count (many sleepers).
//!
//! Every opener counts itself in `users` and the last to close it removes the name (open
//! mappings stay valid). A process killed by a fault never closes it: [`cleanup_stale`]
//! removes the table of a run with no live iceoryx2 node (outside the calling process), so
//! `ptswarm clean` and the launcher's clean-up at the end of a run leave nothing behind. A
//! process that opens the table while the last user removes it gets a table of its own: that
//! can only happen when the run has ended.
//!
//! Like iceoryx2's own management segments, the table trusts the processes of the host that
//! may open it (mode `0600`: the user's).

use std::io;
use std::ptr::NonNull;
use std::sync::atomic::{AtomicU32, Ordering::SeqCst};
use std::sync::Arc;
use std::time::{Duration, Instant};

use ptswarm_msgs::Role;
use rustix::fs::Mode;
use rustix::mm::{MapFlags, ProtFlags};
use rustix::shm;
use rustix::thread::futex;

/// The POSIX shared-memory name prefix of a run's table (`ptswarm_wake.<run-id>`).
pub const TABLE_PREFIX: &str = "ptswarm_wake.";
/// Followers a table has slots for: the wire format's (and the scenario's) limit.
pub use ptswarm_msgs::MAX_FOLLOWERS;
/// Slots shared by [`Role::Tool`]s.
pub const TOOL_SLOTS: usize = 8;
/// Slots of the fixed roles: plant, leader, launcher, bench server, bench client.
const FIXED_SLOTS: usize = 5;
/// The group slot: every follower and the leader wait on it too; the plant's one
/// notification of a tick's states and clock wakes them all in one `FUTEX_WAKE`.
const GROUP_SLOT: usize = FIXED_SLOTS + TOOL_SLOTS + MAX_FOLLOWERS;
const SLOTS: usize = GROUP_SLOT + 1;
/// Bytes of a table: one page.
pub const TABLE_LEN: usize = 4096;
const _: () = assert!(std::mem::size_of::<Table>() <= TABLE_LEN);

/// One role's wake-up.
#[repr(C)]
struct Slot {
    /// Notifications so far (wrapping): the futex word.
    seq: AtomicU32,
    /// Non-zero while the role's process is in (or entering) `FUTEX_WAIT`.
    sleeping: AtomicU32,
    /// The `seq` the sleeper waits for: a notification that leaves `seq` short of it does
    /// not wake it ([`FutexListener::block_for`]).
    want: AtomicU32,
    _reserved: AtomicU32,
}

/// The shared memory's layout.
#[repr(C)]
struct Table {
    /// Processes that have the table open.
    users: AtomicU32,
    _reserved: AtomicU32,
    slots: [Slot; SLOTS],
}

/// A run's wake-up table, mapped into this process.
#[derive(Debug)]
pub struct WakeTable {
    table: NonNull<Table>,
    name: String,
}

// SAFETY: the mapping is shared memory accessed through atomics only; it stays mapped until
// the table is dropped.
unsafe impl Send for WakeTable {}
// SAFETY: as above.
unsafe impl Sync for WakeTable {}

/// The table's POSIX shared-memory name for `run_id`.
pub fn table_name(run_id: &str) -> String {
    format!("{TABLE_PREFIX}{run_id}")
}

/// The slot of `role`, `None` for a follower beyond [`MAX_FOLLOWERS`].
fn slot_of(role: Role) -> Option<usize> {
    Some(match role {
        Role::Plant => 0,
        Role::Leader => 1,
        Role::Launcher => 2,
        Role::BenchServer => 3,
        Role::BenchClient => 4,
        Role::Tool(name) => {
            // FNV-1a: the same in every process.
            let h = name.bytes().fold(0x811c_9dc5_u32, |h, b| {
                (h ^ u32::from(b)).wrapping_mul(0x0100_0193)
            });
            FIXED_SLOTS + h as usize % TOOL_SLOTS
        }
        Role::Follower(i) if i < MAX_FOLLOWERS => FIXED_SLOTS + TOOL_SLOTS + i,
        Role::Follower(_) => return None,
    })
}

impl WakeTable {
    /// Opens (creating it zeroed if it is not there) the table of run `run_id`.
    pub fn open(run_id: &str) -> io::Result<Arc<Self>> {
        let name = table_name(run_id);
        let fd = shm::open(
            name.as_str(),
            shm::OFlags::CREATE | shm::OFlags::RDWR,
            Mode::from_raw_mode(0o600),
        )?;
        let size = rustix::fs::fstat(&fd)?.st_size;
        if size == 0 {
            // Two first openers both truncate to the same length: harmless.
            rustix::fs::ftruncate(&fd, TABLE_LEN as u64)?;
        } else if size != TABLE_LEN as i64 {
            return Err(io::Error::new(
                io::ErrorKind::InvalidData,
                format!("/dev/shm/{name} has {size} bytes, not a wake-up table of {TABLE_LEN}"),
            ));
        }
        // SAFETY: a fresh shared mapping of the whole object; nothing else is mapped there.
        let ptr = unsafe {
            rustix::mm::mmap(
                std::ptr::null_mut(),
                TABLE_LEN,
                ProtFlags::READ | ProtFlags::WRITE,
                MapFlags::SHARED,
                &fd,
                0,
            )?
        };
        let table = NonNull::new(ptr.cast::<Table>())
            .ok_or_else(|| io::Error::other("mmap returned a null pointer"))?;
        let this = Self { table, name };
        this.table().users.fetch_add(1, SeqCst);
        Ok(Arc::new(this))
    }

    fn table(&self) -> &Table {
        // SAFETY: mapped, page-aligned, at least `size_of::<Table>()` bytes, valid for any bit
        // pattern (atomics only), until `drop`.
        unsafe { self.table.as_ref() }
    }

    fn slot(&self, index: usize) -> &Slot {
        &self.table().slots[index]
    }

    /// The POSIX shared-memory name of the table.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The notifications `role`'s slot has had (wrapping; the slot's `seq`).
    pub fn notifications(&self, role: Role) -> io::Result<u32> {
        Ok(self.slot(slot_index(role)?).seq.load(SeqCst))
    }

    /// A notifier that wakes `target`.
    pub fn notifier(self: &Arc<Self>, target: Role) -> io::Result<FutexNotifier> {
        Ok(FutexNotifier {
            table: self.clone(),
            slot: slot_index(target)?,
        })
    }

    /// A notifier that wakes every follower and the leader of the run on this host at once.
    pub fn group_notifier(self: &Arc<Self>) -> FutexNotifier {
        FutexNotifier {
            table: self.clone(),
            slot: GROUP_SLOT,
        }
    }

    /// The wake-up listener of `role` (its process's).
    pub fn listener(self: &Arc<Self>, role: Role) -> io::Result<FutexListener> {
        let slot = slot_index(role)?;
        // Counting from 0, not from the slot's current count: a notification sent before the
        // listener existed (a peer faster to start) wakes its first block instead of being
        // lost; a restarted process gets one spurious wake-up at most.
        let group = in_group(role).then_some(0);
        Ok(FutexListener {
            seen: 0,
            group,
            table: self.clone(),
            slot,
        })
    }
}

/// Whether `role` waits on the group slot too (a follower or the leader): a
/// [`WakeTable::group_notifier`] wakes exactly these.
pub fn in_group(role: Role) -> bool {
    matches!(role, Role::Follower(_) | Role::Leader)
}

fn slot_index(role: Role) -> io::Result<usize> {
    slot_of(role).ok_or_else(|| {
        io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("{role}: a wake-up table has slots for {MAX_FOLLOWERS} followers"),
        )
    })
}

impl Drop for WakeTable {
    fn drop(&mut self) {
        if self.table().users.fetch_sub(1, SeqCst) == 1 {
            let _ = shm::unlink(self.name.as_str());
        }
        // SAFETY: the mapping made in `open`, no reference into it outlives `self`.
        unsafe {
            let _ = rustix::mm::munmap(self.table.as_ptr().cast(), TABLE_LEN);
        }
    }
}

/// Wakes one role: a `FUTEX_WAKE` only when its process sleeps.
#[derive(Debug)]
pub struct FutexNotifier {
    table: Arc<WakeTable>,
    slot: usize,
}

impl FutexNotifier {
    /// Wakes the target (every process waiting on its slot).
    pub fn notify(&self) -> io::Result<()> {
        let slot = self.table.slot(self.slot);
        let seq = slot.seq.fetch_add(1, SeqCst).wrapping_add(1);
        let due = self.slot == GROUP_SLOT || reached(seq, slot.want.load(SeqCst));
        if slot.sleeping.load(SeqCst) != 0 && due {
            futex::wake(&slot.seq, futex::Flags::empty(), i32::MAX as u32)?;
        }
        Ok(())
    }
}

/// `seq` is at or past `want` (wrapping: within half the range).
fn reached(seq: u32, want: u32) -> bool {
    (seq.wrapping_sub(want) as i32) >= 0
}

/// A process's wake-up: blocks in `FUTEX_WAIT` on its slot.
#[derive(Debug)]
pub struct FutexListener {
    table: Arc<WakeTable>,
    slot: usize,
    /// `seq` when the last block returned: a difference means a notification since.
    seen: u32,
    /// The group slot's `seq` at the last mark, for a follower or the leader.
    group: Option<u32>,
}

impl FutexListener {
    /// Takes the notifications so far as seen: [`FutexListener::block_for`] counts from here.
    pub fn mark(&mut self) {
        self.seen = self.table.slot(self.slot).seq.load(SeqCst);
        if let Some(g) = self.group.as_mut() {
            *g = self.table.slot(GROUP_SLOT).seq.load(SeqCst);
        }
    }

    /// Blocks until notified since the last block returned (or [`FutexListener::mark`]) or
    /// `timeout` passes; a signal ends the block early. Spurious returns are allowed.
    pub fn block(&mut self, timeout: Duration) -> io::Result<()> {
        self.block_for(timeout, 1).map(|_| ())
    }

    /// Blocks until `missing` notifications came since the last mark (or the last block), or
    /// `timeout` passes, or a signal arrives; true when they came.
    pub fn block_for(&mut self, timeout: Duration, missing: u32) -> io::Result<bool> {
        let table = self.table.clone();
        let slot = table.slot(self.slot);
        let group = self.group.map(|seen| (table.slot(GROUP_SLOT), seen));
        let want = self.seen.wrapping_add(missing.max(1));
        let deadline = Instant::now() + timeout;
        slot.want.store(want, SeqCst);
        slot.sleeping.store(1, SeqCst);
        if let Some((g, _)) = group {
            g.sleeping.fetch_add(1, SeqCst);
        }
        let mut result = Ok(false);
        loop {
            let now = slot.seq.load(SeqCst);
            let group_now = group.map(|(g, seen)| (g, seen, g.seq.load(SeqCst)));
            if reached(now, want) || group_now.is_some_and(|(_, seen, n)| n != seen) {
                result = Ok(true);
                break;
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                break;
            }
            let slept = match group_now {
                None => futex::wait(&slot.seq, futex::Flags::empty(), now, Some(&timespec(left))),
                Some((g, _, group_seq)) => wait_both(&slot.seq, now, &g.seq, group_seq, left),
            };
            match slept {
                // Woken, or a word moved before we slept: look again.
                Ok(()) | Err(rustix::io::Errno::AGAIN) => {}
                Err(rustix::io::Errno::INTR) | Err(rustix::io::Errno::TIMEDOUT) => break,
                Err(e) => {
                    result = Err(io::Error::from(e));
                    break;
                }
            }
        }
        slot.sleeping.store(0, SeqCst);
        if let Some((g, _)) = group {
            g.sleeping.fetch_sub(1, SeqCst);
        }
        self.mark();
        result
    }
}

fn timespec(d: Duration) -> rustix::time::Timespec {
    rustix::time::Timespec {
        tv_sec: d.as_secs().min(i64::MAX as u64) as _,
        tv_nsec: d.subsec_nanos() as _,
    }
}

/// `futex_waitv` on two shared words until either is woken or `left` passes.
fn wait_both(
    a: &AtomicU32,
    a_val: u32,
    b: &AtomicU32,
    b_val: u32,
    left: Duration,
) -> rustix::io::Result<()> {
    let word = |w: &AtomicU32, val: u32| {
        let mut wait = futex::Wait::new();
        wait.val = u64::from(val);
        wait.uaddr = futex::WaitPtr::new(w.as_ptr().cast());
        wait.flags = futex::WaitFlags::SIZE_U32;
        wait
    };
    // waitv's timeout is absolute.
    let now = rustix::time::clock_gettime(rustix::time::ClockId::Monotonic);
    let end = Duration::new(now.tv_sec as u64, now.tv_nsec as u32) + left;
    match futex::waitv(
        &[word(a, a_val), word(b, b_val)],
        futex::WaitvFlags::empty(),
        Some(&timespec(end)),
        futex::ClockId::Monotonic,
    ) {
        // A kernel before 5.16: wait on the own word in slices of 1 ms, so that a group
        // notification is seen within one.
        Err(rustix::io::Errno::NOSYS) => match futex::wait(
            a,
            futex::Flags::empty(),
            a_val,
            Some(&timespec(left.min(Duration::from_millis(1)))),
        ) {
            Err(rustix::io::Errno::TIMEDOUT) => Ok(()),
            other => other,
        },
        other => other.map(|_| ()),
    }
}

/// The runs that have a table on this host now.
///
/// A clean-up takes these *before* it lists the nodes, then removes those whose run had no
/// live node in the listing ([`cleanup_stale`]): a process opens its run's table after it
/// created its node, so the creator of a table that existed before the listing was in the
/// listing if it lives. A table created while the listing ran (a run starting while another
/// process cleans up; with 66 processes a listing takes seconds) is not a candidate.
pub(crate) fn tables() -> Vec<String> {
    let Ok(dir) = std::fs::read_dir("/dev/shm") else {
        return Vec::new();
    };
    dir.filter_map(Result::ok)
        .filter_map(|e| e.file_name().into_string().ok())
        .filter_map(|n| n.strip_prefix(TABLE_PREFIX).map(str::to_owned))
        .filter(|run| ptswarm_msgs::validate_run_id(run).is_ok())
        .collect()
}

/// Removes the tables of the `candidates` ([`tables`], taken before the node listing) whose
/// run had no live iceoryx2 node outside this process (`live` names the runs that had one);
/// returns how many were removed.
pub(crate) fn cleanup_stale(candidates: &[String], live: impl Fn(&str) -> bool) -> usize {
    candidates
        .iter()
        .filter(|run| !live(run))
        .filter(|run| shm::unlink(table_name(run).as_str()).is_ok())
        .count()
}

/// Whether run `run_id` has a table on this host.
pub(crate) fn exists(run_id: &str) -> bool {
    std::path::Path::new("/dev/shm")
        .join(table_name(run_id))
        .exists()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(name: &str) -> String {
        format!("wake-{name}-{}", std::process::id())
    }

    #[test]
    fn slots_are_distinct_for_every_role_but_tools_works() {
        let mut seen = std::collections::BTreeSet::new();
        for role in [
            Role::Plant,
            Role::Leader,
            Role::Launcher,
            Role::BenchServer,
            Role::BenchClient,
        ]
        .into_iter()
        .chain((0..MAX_FOLLOWERS).map(Role::Follower))
        {
            assert!(seen.insert(slot_of(role).unwrap()), "{role}");
        }
        let tool = slot_of(Role::Tool("telemetry")).unwrap();
        assert!((FIXED_SLOTS..FIXED_SLOTS + TOOL_SLOTS).contains(&tool));
        assert_eq!(slot_of(Role::Follower(MAX_FOLLOWERS)), None);
        // Every slot is a role's, a tool's or the group's.
        assert!(!seen.contains(&GROUP_SLOT));
        assert_eq!(SLOTS, seen.len() + TOOL_SLOTS + 1);
    }

    #[test]
    fn a_notification_before_the_block_is_not_lost_works() {
        let id = run("before");
        let table = WakeTable::open(&id).unwrap();
        let mut listener = table.listener(Role::Plant).unwrap();
        table.notifier(Role::Plant).unwrap().notify().unwrap();
        let t = Instant::now();
        listener.block(Duration::from_secs(5)).unwrap();
        assert!(t.elapsed() < Duration::from_secs(4), "{:?}", t.elapsed());
        // Consumed: the next block waits for its timeout.
        let t = Instant::now();
        listener.block(Duration::from_millis(30)).unwrap();
        assert!(
            t.elapsed() >= Duration::from_millis(25),
            "{:?}",
            t.elapsed()
        );
    }

    #[test]
    fn a_sleeping_listener_is_woken_by_another_thread_works() {
        let id = run("thread");
        let table = WakeTable::open(&id).unwrap();
        let mut listener = table.listener(Role::Follower(3)).unwrap();
        let notifier = table.notifier(Role::Follower(3)).unwrap();
        let other = table.notifier(Role::Follower(4)).unwrap();
        let waker = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(50));
            other.notify().unwrap(); // another slot: does not wake F3
            std::thread::sleep(Duration::from_millis(50));
            notifier.notify().unwrap();
        });
        let t = Instant::now();
        listener.block(Duration::from_secs(5)).unwrap();
        let took = t.elapsed();
        waker.join().unwrap();
        assert!(
            took >= Duration::from_millis(90),
            "woken by another slot: {took:?}"
        );
        assert!(took < Duration::from_secs(4), "not woken: {took:?}");
    }

    #[test]
    fn a_counting_block_sleeps_through_the_first_notifications_works() {
        let id = run("count");
        let table = WakeTable::open(&id).unwrap();
        let mut plant = table.listener(Role::Plant).unwrap();
        let cmd = table.notifier(Role::Plant).unwrap();
        plant.mark();
        let senders = std::thread::spawn(move || {
            for _ in 0..3 {
                std::thread::sleep(Duration::from_millis(40));
                cmd.notify().unwrap();
            }
        });
        let t = Instant::now();
        plant.block_for(Duration::from_secs(5), 3).unwrap();
        let took = t.elapsed();
        senders.join().unwrap();
        assert!(
            took >= Duration::from_millis(110),
            "woken before the third: {took:?}"
        );
        assert!(
            took < Duration::from_secs(4),
            "not woken by the third: {took:?}"
        );
    }

    #[test]
    fn one_group_notification_wakes_every_follower_and_the_leader_works() {
        let id = run("group");
        let table = WakeTable::open(&id).unwrap();
        let group = table.group_notifier();
        let sleepers: Vec<_> = [Role::Follower(0), Role::Follower(1), Role::Leader]
            .into_iter()
            .map(|role| {
                let mut l = table.listener(role).unwrap();
                l.mark();
                std::thread::spawn(move || {
                    let t = Instant::now();
                    let woken = l.block_for(Duration::from_secs(5), 1).unwrap();
                    (woken, t.elapsed())
                })
            })
            .collect();
        // The plant's own listener is not in the group.
        let mut plant = table.listener(Role::Plant).unwrap();
        plant.mark();
        std::thread::sleep(Duration::from_millis(50));
        group.notify().unwrap();
        for s in sleepers {
            let (woken, took) = s.join().unwrap();
            assert!(woken && took < Duration::from_secs(4), "{woken} {took:?}");
        }
        assert!(!plant.block_for(Duration::from_millis(20), 1).unwrap());
    }

    #[test]
    fn the_last_user_removes_the_table_and_cleanup_removes_orphans_works() {
        let id = run("last");
        let a = WakeTable::open(&id).unwrap();
        let b = WakeTable::open(&id).unwrap();
        assert!(exists(&id));
        drop(a);
        assert!(exists(&id), "removed while a user remains");
        drop(b);
        assert!(!exists(&id), "the last user did not remove it");
        // An orphan (its users were killed): removed when its run has no live node.
        let orphan = run("orphan");
        std::mem::forget(WakeTable::open(&orphan).unwrap());
        let candidates = tables();
        assert!(candidates.contains(&orphan));
        assert_eq!(
            cleanup_stale(&candidates, |_| true),
            0,
            "a live run's table removed"
        );
        assert!(exists(&orphan));
        // A table created after the candidates were taken (a run starting) is kept.
        let starting = run("starting");
        let fresh = WakeTable::open(&starting).unwrap();
        let only = |r: &str| r != orphan && r != starting;
        assert_eq!(cleanup_stale(&candidates, only), 1);
        assert!(!exists(&orphan));
        assert!(exists(&starting));
        drop(fresh);
        assert!(!exists(&starting));
    }

    #[test]
    fn a_foreign_object_is_refused_works() {
        let id = run("foreign");
        let name = table_name(&id);
        let fd = shm::open(
            name.as_str(),
            shm::OFlags::CREATE | shm::OFlags::RDWR,
            Mode::from_raw_mode(0o600),
        )
        .unwrap();
        rustix::fs::ftruncate(&fd, 100).unwrap();
        let err = WakeTable::open(&id).unwrap_err();
        assert!(err.to_string().contains("not a wake-up table"), "{err}");
        shm::unlink(name.as_str()).unwrap();
    }
}
