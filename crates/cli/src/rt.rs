//! Options every role process and the launcher share beyond the scenario: which transport
//! carries the lock-step (`--transport`), and the real-time knobs (`--rt-priority`, `--cpu`,
//! `--mlock`, `--no-dma-latency`), each applied with a clear warning and a graceful fallback
//! when not permitted.
//!
//! A paced run also holds `/dev/cpu_dma_latency` at 0 in the plant (the kernel's PM QoS
//! request keeps the CPUs out of deep idle states, so a sleeping process wakes in
//! microseconds; what cyclictest does by default) unless `--no-dma-latency`, and every role
//! of a paced run asks for a 1 µs timer slack ([`fine_timer_slack`]) so that its sleeps end
//! when asked.

use clap::Args;
use ptswarm_transport::WaitStrategy;

/// Which transport carries the lock-step messages (the mapping to endpoints lives in
/// `ptswarm-transports`).
pub use ptswarm_transports::TransportKind;

/// `--transport`, `--rt-priority`, `--cpu`, `--mlock`, `--no-dma-latency`, `--overrun`.
#[derive(Debug, Clone, Default, Args)]
pub struct RtArgs {
    /// Transport of the lock-step: iceoryx2 (shared memory), uds (Unix datagram sockets),
    /// zenoh (every edge over Zenoh/TCP; `launch` hands out the endpoints) or routed (what
    /// `launch --host` runs: iceoryx2 inside a host, Zenoh between hosts).
    #[arg(long, value_enum, default_value_t = TransportKind::Iceoryx2)]
    pub transport: TransportKind,
    /// Run under SCHED_FIFO at this priority (1-99), or 0 for SCHED_OTHER: every thread of
    /// the process (the transport's too: Zenoh's threads deliver what the role waits for),
    /// but for a thread that chose its own policy (the plant's recorder). Without it a
    /// paced run whose wait sleeps (not spin or yield), and a lock-step run with `block`
    /// (the lock-step default beyond 8 processes per CPU where permitted), run under
    /// SCHED_FIFO 20 when permitted, every other run SCHED_OTHER: the same rule for `launch`
    /// and for a role started by hand. Without permission (CAP_SYS_NICE or RLIMIT_RTPRIO)
    /// the process stays SCHED_OTHER, with a warning when paced. A follower whose wait is
    /// `block` runs at this priority minus its depth in the graph (at least 1), so that the
    /// one nearest the leader runs first. Beware: spinning SCHED_FIFO processes on fewer
    /// cores than processes starve everything else.
    #[arg(long, value_parser = clap::value_parser!(i32).range(0..=99))]
    pub rt_priority: Option<i32>,
    /// Pin the process to these CPUs (`0`, `0,1`, `0-3,6`); on failure a warning is printed
    /// and the process stays unpinned. The launcher passes the same list to every child.
    #[arg(long)]
    pub cpu: Option<String>,
    /// Lock all current and future memory (mlockall) so page faults never stall a tick; on
    /// failure (RLIMIT_MEMLOCK) a warning is printed and the run continues unlocked.
    #[arg(long)]
    pub mlock: bool,
    /// Do not hold `/dev/cpu_dma_latency` at 0 while a paced run lasts (held by default when
    /// permitted: root or write access to the device; else a warning).
    #[arg(long)]
    pub no_dma_latency: bool,
    /// Paced: what the plant does after a stall ran a tick past the start of the next period
    /// too. `skip` (the default: the scenario's `[run] overrun`, itself `skip` unless set):
    /// skip the periods that passed, as cyclictest does, so that a stall costs one late tick
    /// and the simulation falls behind the wall clock by the skipped periods. `catch-up`: keep
    /// every tick's absolute schedule, running the ticks after a stall back to back (each
    /// late) until it has caught up. The trace is the same either way.
    #[arg(long, value_parser = clap::builder::PossibleValuesParser::new(
        ptswarm_scenario::Overrun::ALL.map(ptswarm_scenario::Overrun::as_str)
    ))]
    pub overrun: Option<String>,
    /// The SCHED_FIFO priority of the process's other threads (the transport's) when
    /// `rt_priority` is above 0; `None`: `rt_priority`. A follower sets it to the run's
    /// priority before taking its depth off (see [`fifo_every_thread`]).
    #[arg(skip)]
    pub threads_rt_priority: Option<i32>,
}

impl RtArgs {
    /// The command-line arguments that reproduce these options in a child process.
    pub fn forward(&self) -> Vec<String> {
        let mut a = vec![
            "--transport".to_string(),
            self.transport.as_str().to_string(),
        ];
        if let Some(p) = self.rt_priority {
            a.extend(["--rt-priority".into(), p.to_string()]);
        }
        if let Some(c) = &self.cpu {
            a.extend(["--cpu".into(), c.clone()]);
        }
        if self.mlock {
            a.push("--mlock".into());
        }
        if self.no_dma_latency {
            a.push("--no-dma-latency".into());
        }
        if let Some(o) = &self.overrun {
            a.extend(["--overrun".into(), o.clone()]);
        }
        a
    }

    /// The overrun policy: `--overrun`, else the scenario's `[run] overrun`.
    pub fn overrun(&self, scenario: &ptswarm_scenario::Scenario) -> ptswarm_scenario::Overrun {
        self.overrun
            .as_deref()
            .and_then(ptswarm_scenario::Overrun::from_name)
            .unwrap_or(scenario.run.overrun)
    }

    /// Applies `--cpu`, `--mlock` and `--rt-priority` to the calling process, in that order,
    /// warning on stderr (prefixed with `who`) for each one that is not permitted. A malformed
    /// `--cpu` list is an error (exit code 2). The roles call it once their transport exists,
    /// so that `--mlock` covers its mappings.
    pub fn apply(&self, who: &str) -> Result<(), std::process::ExitCode> {
        if let Some(list) = &self.cpu {
            let cpus = parse_cpu_list(list).map_err(|e| {
                esay!("error: --cpu {list}: {e}");
                std::process::ExitCode::from(2)
            })?;
            if let Err(e) = pin_to(&cpus) {
                esay!("{who}: warning: --cpu {list} not applied ({e}); running unpinned");
            }
        }
        if self.mlock {
            lock_memory(who);
        }
        if let Some(prio) = self.rt_priority.filter(|p| *p > 0) {
            let others = self.threads_rt_priority.unwrap_or(prio).clamp(prio, 99);
            if let Err(e) = fifo_every_thread(prio, others) {
                esay!("{who}: warning: --rt-priority {prio} not applied ({e}; needs CAP_SYS_NICE or RLIMIT_RTPRIO >= {prio}); running SCHED_OTHER");
            }
        }
        Ok(())
    }
}

/// Puts the calling thread under SCHED_FIFO `prio`, then every other thread of this process
/// that runs SCHED_OTHER (the transport's: Zenoh's runtime threads; the ctrl-c handler) under
/// SCHED_FIFO `others`. A thread that chose its own policy (the plant's recorder,
/// SCHED_IDLE) keeps it, and threads started later inherit the policy of the thread that
/// starts them. The error is the calling thread's; the others are best effort.
///
/// The transport's threads deliver what the calling thread waits for. Left SCHED_OTHER under
/// SCHED_FIFO pollers, they ran only when every poller on their CPU slept: over two hosts,
/// each Zenoh sample then waited for its receiver's poll window to end, and a paced paper
/// run missed every deadline (6 000 ticks at 446-505 ticks/s instead of 1 000;
/// docs/performance-log.md, "Zenoh's threads under SCHED_FIFO"). A follower gives them the
/// run's priority, not its own lower one: at 20 minus the depth, the deepest followers of a
/// two-host lock-step tree of 64 sent no keep-alive for 100 ms of start-up and lost their
/// links.
fn fifo_every_thread(prio: i32, others: i32) -> std::io::Result<()> {
    let set = |tid: libc::pid_t, prio: i32| {
        let param = libc::sched_param {
            sched_priority: prio,
        };
        // SAFETY: sched_setscheduler(2) on a thread id of this process (0: the calling
        // thread) with a valid param; a thread that ended meanwhile gives ESRCH.
        unsafe { libc::sched_setscheduler(tid, libc::SCHED_FIFO, &param) == 0 }
    };
    if !set(0, prio) {
        return Err(std::io::Error::last_os_error());
    }
    let Ok(tasks) = std::fs::read_dir("/proc/self/task") else {
        return Ok(());
    };
    for tid in tasks.filter_map(|e| e.ok()?.file_name().to_str()?.parse::<libc::pid_t>().ok()) {
        // SAFETY: sched_getscheduler(2) on a thread id of this process.
        if unsafe { libc::sched_getscheduler(tid) } == libc::SCHED_OTHER {
            set(tid, others);
        }
    }
    Ok(())
}

pub use ptswarm_transport::sched::{fifo_permitted, PACED_RT_PRIORITY};

/// The scheduling a run gets when `--rt-priority` is left out ([`default_scheduling`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DefaultScheduling {
    /// A wait that polls (`spin`, `yield`), lock-step with a wait that polls for a while
    /// (`hybrid`, `timed`), or lock-step `block` where SCHED_FIFO is not permitted:
    /// SCHED_OTHER.
    Other,
    /// Paced with a wait that sleeps, or lock-step with `block`, and permitted: SCHED_FIFO at
    /// this priority.
    Fifo(i32),
    /// Paced with a wait that sleeps, but SCHED_FIFO at this priority is not permitted
    /// (needs CAP_SYS_NICE or RLIMIT_RTPRIO): SCHED_OTHER.
    Refused(i32),
}

/// The one rule for the scheduling of a run without `--rt-priority`, the same for `launch`
/// and for a role started by hand (`scripts/spawn_swarm.sh`):
///
/// * A paced run (`rate_hz` given) whose wait sleeps gets SCHED_FIFO [`PACED_RT_PRIORITY`]
///   where permitted, so that no SCHED_OTHER thread of the host holds a CPU a woken role
///   needs ([`DefaultScheduling::Refused`], with a warning, where not).
/// * A lock-step run whose wait is `block` gets it too where permitted, its followers by
///   depth ([`follower_priority`]): that is what makes `block` pay in lock-step (the default
///   for more than [`ptswarm_transport::LARGE_LOCKSTEP_PROCESSES_PER_CORE`] processes per
///   CPU). Where not permitted it runs SCHED_OTHER without a warning: lock-step has no
///   deadlines, and `auto` then chooses `yield`.
/// * Never with a wait that polls (`spin`, `yield`), nor in lock-step with one that polls
///   for a while (`hybrid`, `timed`): a swarm that does not sleep would hold the CPUs under
///   SCHED_FIFO (a paced `yield` swarm missed 86 % of its deadlines so, and starved the
///   host; a lock-step `yield` tree of 64 under SCHED_FIFO starved its own start-up).
pub fn default_scheduling(rate_hz: Option<f64>, wait: WaitStrategy) -> DefaultScheduling {
    let sleeps = match rate_hz {
        Some(_) => !wait.polls(),
        None => wait == WaitStrategy::Block,
    };
    if !sleeps {
        return DefaultScheduling::Other;
    }
    match (fifo_permitted(PACED_RT_PRIORITY), rate_hz) {
        (true, _) => DefaultScheduling::Fifo(PACED_RT_PRIORITY),
        (false, Some(_)) => DefaultScheduling::Refused(PACED_RT_PRIORITY),
        (false, None) => DefaultScheduling::Other,
    }
}

/// Whether a run whose `--rt-priority` is `asked` (`None`: left out) may run under
/// SCHED_FIFO: an explicit priority above 0, or, left out, SCHED_FIFO
/// [`PACED_RT_PRIORITY`] permitted ([`default_scheduling`]). What `--wait auto` needs to know
/// in lock-step ([`WaitStrategy::adaptive`]).
pub fn fifo_available(asked: Option<i32>) -> bool {
    asked.map_or_else(|| fifo_permitted(PACED_RT_PRIORITY), |p| p > 0)
}

/// The SCHED_FIFO priority of a follower `depth` hops from the leader, in a run whose plant
/// and leader run at `priority`, when the follower waits with `wait`: `block` (what a paced
/// swarm of more than 4 processes per CPU waits with) gives `priority - depth`, at least 1;
/// every other wait, or SCHED_OTHER (`priority` 0), the priority unchanged.
///
/// A tick is a chain down the graph: a follower computes once the followers nearer the leader
/// have shared. The plant wakes every follower at once; under one priority they then run in
/// the order they woke, and a follower that runs before its in-neighbours finds their shares
/// missing and sleeps again. By depth, each CPU runs the waiting follower nearest the leader
/// first, and no follower that blocks holds a CPU a nearer one needs. Waits that poll with
/// yields (`timed`, `hybrid`) keep one priority: a `sched_yield` never lets a lower priority
/// run, so a poller above would hold its CPU until its poll ends. Measured in
/// docs/performance-log.md (2026-12-24, 10:04 UTC): the paced tree of 64, 8 alternated
/// pairs, misses of 4 999 ticks 373-4 627 against 3 671-4 999, CPU per tick lower in 7.
pub fn follower_priority(priority: i32, depth: usize, wait: WaitStrategy) -> i32 {
    if priority <= 0 || wait != WaitStrategy::Block {
        return priority;
    }
    let depth = i32::try_from(depth).unwrap_or(i32::MAX);
    priority.saturating_sub(depth).max(1)
}

impl RtArgs {
    /// A role's `--rt-priority` when it was left out: [`default_scheduling`]'s rule, said on
    /// stderr (prefixed with `who`) when it gives SCHED_FIFO or cannot. `launch` always
    /// passes `--rt-priority` to its roles, so this only decides for roles started by hand.
    pub fn resolve_default(&mut self, rate_hz: Option<f64>, wait: WaitStrategy, who: &str) {
        if self.rt_priority.is_some() {
            return;
        }
        match default_scheduling(rate_hz, wait) {
            DefaultScheduling::Other => {}
            DefaultScheduling::Fifo(p) => {
                let how = if rate_hz.is_some() {
                    "paced with a wait that sleeps"
                } else {
                    "lock-step with block"
                };
                esay!("{who}: {how}: SCHED_FIFO {p} (--rt-priority 0 for SCHED_OTHER)");
                self.rt_priority = Some(p);
            }
            DefaultScheduling::Refused(p) => {
                esay!("{who}: warning: SCHED_FIFO {p} not permitted (needs CAP_SYS_NICE or RLIMIT_RTPRIO >= {p}); running SCHED_OTHER, and the paced run may miss deadlines while other threads hold a CPU");
                self.rt_priority = Some(0);
            }
        }
    }
}

/// The calling process's scheduling policy as `summary.json` tells it (`scheduling`):
/// `SCHED_FIFO <priority>`, `SCHED_RR <priority>` or `SCHED_OTHER`, with ` (SCHED_FIFO <p>
/// not permitted)` when `asked` for a priority the process did not get.
pub fn describe_scheduling(asked: Option<i32>) -> String {
    // SAFETY: sched_getscheduler(2) / sched_getparam(2) on the calling process; `param` is a
    // valid out-pointer.
    let (policy, prio) = unsafe {
        let mut param = libc::sched_param { sched_priority: 0 };
        let policy = libc::sched_getscheduler(0);
        libc::sched_getparam(0, &mut param);
        (policy, param.sched_priority)
    };
    let now = match policy {
        libc::SCHED_FIFO => format!("SCHED_FIFO {prio}"),
        libc::SCHED_RR => format!("SCHED_RR {prio}"),
        _ => "SCHED_OTHER".to_string(),
    };
    match asked.filter(|p| *p > 0) {
        Some(p) if policy != libc::SCHED_FIFO => format!("{now} (SCHED_FIFO {p} not permitted)"),
        _ => now,
    }
}

/// Whether `/dev/cpu_dma_latency` is held at 0, as reported in `summary.json`
/// (`dma_latency`).
#[derive(Debug)]
pub enum DmaLatency {
    /// Held at 0 while this value lives (the open file is the kernel's QoS request).
    Held(std::fs::File),
    /// Not asked for: lock-step, or `--no-dma-latency`.
    Off,
    /// Asked for but refused (the error).
    NotPermitted(String),
}

impl DmaLatency {
    /// The device of the CPU-wide PM QoS latency request.
    pub const DEVICE: &'static str = "/dev/cpu_dma_latency";

    /// Holds `/dev/cpu_dma_latency` at 0 µs (writes a 4-byte 0 and keeps the file open: the
    /// kernel drops the request on close) when `wanted`; warns on stderr (prefixed with `who`)
    /// when not permitted.
    pub fn hold(wanted: bool, who: &str) -> Self {
        if !wanted {
            return DmaLatency::Off;
        }
        use std::io::Write;
        let opened = std::fs::OpenOptions::new()
            .write(true)
            .open(Self::DEVICE)
            .and_then(|mut f| f.write_all(&0i32.to_ne_bytes()).map(|()| f));
        match opened {
            Ok(f) => DmaLatency::Held(f),
            Err(e) => {
                esay!(
                    "{who}: warning: {} not held at 0 ({e}; needs root or write access to it); \
                     wake-ups from idle CPUs may cost tens of µs more (--no-dma-latency silences this)",
                    Self::DEVICE
                );
                DmaLatency::NotPermitted(e.to_string())
            }
        }
    }

    /// `held`, `off` or `not permitted: <error>` (the `summary.json` spelling).
    pub fn describe(&self) -> String {
        match self {
            DmaLatency::Held(_) => "held".into(),
            DmaLatency::Off => "off".into(),
            DmaLatency::NotPermitted(e) => format!("not permitted: {e}"),
        }
    }
}

/// Asks for a 1 µs timer slack for the calling thread (default 50 µs): a paced role's sleeps
/// (the plant's until the tick, a `timed` wait's until its input is due) then end when asked.
/// Silently kept at the default where refused.
pub fn fine_timer_slack() {
    // SAFETY: prctl(2) PR_SET_TIMERSLACK takes an integer argument; no memory is passed.
    unsafe {
        libc::prctl(libc::PR_SET_TIMERSLACK, 1000 as libc::c_ulong);
    }
}

/// `mlockall`: current and future memory when the process may lock without limit (root /
/// CAP_IPC_LOCK or an unlimited RLIMIT_MEMLOCK); else current memory only, because with
/// MCL_FUTURE every later mapping beyond the limit (a shared-memory segment, the heap) would
/// fail. Call it after the transport is set up, so its mappings are locked too.
fn lock_memory(who: &str) {
    let mut lim = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit(2) with a valid out-pointer.
    let limited = unsafe { libc::getrlimit(libc::RLIMIT_MEMLOCK, &mut lim) } == 0
        && lim.rlim_cur != libc::RLIM_INFINITY
        // SAFETY: geteuid(2) cannot fail.
        && unsafe { libc::geteuid() } != 0;
    let flags = if limited {
        esay!(
            "{who}: warning: RLIMIT_MEMLOCK is {} KiB: --mlock locks the current memory only (MCL_CURRENT)",
            lim.rlim_cur / 1024
        );
        libc::MCL_CURRENT
    } else {
        libc::MCL_CURRENT | libc::MCL_FUTURE
    };
    // SAFETY: mlockall(2) has no memory-safety preconditions.
    if unsafe { libc::mlockall(flags) } != 0 {
        let e = std::io::Error::last_os_error();
        esay!("{who}: warning: --mlock not applied ({e}; raise RLIMIT_MEMLOCK or grant CAP_IPC_LOCK); running unlocked");
    }
}

/// Parses a CPU list such as `0`, `0,2` or `0-3,6` into CPU numbers.
pub fn parse_cpu_list(list: &str) -> Result<Vec<usize>, String> {
    let max = libc::CPU_SETSIZE as usize;
    let mut cpus = Vec::new();
    for part in list.split(',').map(str::trim) {
        let (lo, hi) = match part.split_once('-') {
            Some((a, b)) => (a.trim(), b.trim()),
            None => (part, part),
        };
        let lo: usize = lo
            .parse()
            .map_err(|_| format!("{part:?} is not a CPU number or range"))?;
        let hi: usize = hi
            .parse()
            .map_err(|_| format!("{part:?} is not a CPU number or range"))?;
        if lo > hi || hi >= max {
            return Err(format!("{part:?} is not a valid range (CPUs 0..{max})"));
        }
        cpus.extend(lo..=hi);
    }
    cpus.sort_unstable();
    cpus.dedup();
    Ok(cpus)
}

fn pin_to(cpus: &[usize]) -> std::io::Result<()> {
    // SAFETY: an all-zero cpu_set_t is the empty set; CPU_SET writes inside it for cpu < CPU_SETSIZE.
    let mut set: libc::cpu_set_t = unsafe { core::mem::zeroed() };
    for &c in cpus {
        // SAFETY: `c < CPU_SETSIZE` (checked by parse_cpu_list).
        unsafe { libc::CPU_SET(c, &mut set) };
    }
    // SAFETY: sched_setaffinity(2) on the calling process with a valid set of its size.
    let rc = unsafe { libc::sched_setaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &set) };
    if rc == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn follower_priority_goes_down_by_depth_only_for_block_works() {
        let timed = WaitStrategy::Timed {
            lead: WaitStrategy::DEFAULT_TIMED_LEAD,
            period: Some(std::time::Duration::from_millis(1)),
        };
        assert_eq!(follower_priority(20, 1, WaitStrategy::Block), 19);
        assert_eq!(follower_priority(20, 7, WaitStrategy::Block), 13);
        // Never below 1 (a chain deeper than the priority), never SCHED_OTHER.
        assert_eq!(follower_priority(20, 64, WaitStrategy::Block), 1);
        assert_eq!(follower_priority(3, usize::MAX, WaitStrategy::Block), 1);
        // SCHED_OTHER stays so; a wait that polls with yields keeps the one priority.
        assert_eq!(follower_priority(0, 3, WaitStrategy::Block), 0);
        assert_eq!(follower_priority(20, 3, timed), 20);
        assert_eq!(follower_priority(20, 3, WaitStrategy::default()), 20);
    }

    #[test]
    fn parse_cpu_list_works() {
        assert_eq!(parse_cpu_list("0"), Ok(vec![0]));
        assert_eq!(parse_cpu_list("1,0"), Ok(vec![0, 1]));
        assert_eq!(parse_cpu_list("0-3,6, 2"), Ok(vec![0, 1, 2, 3, 6]));
        assert!(parse_cpu_list("3-1").is_err());
        assert!(parse_cpu_list("x").is_err());
        assert!(parse_cpu_list("").is_err());
    }

    #[test]
    fn default_scheduling_is_fifo_only_for_waits_that_sleep_works() {
        use DefaultScheduling::*;
        use WaitStrategy::{Block, Spin, Yield};
        let hybrid: WaitStrategy = "hybrid".parse().unwrap();
        let timed: WaitStrategy = "timed".parse().unwrap();
        let fifo = fifo_permitted(PACED_RT_PRIORITY);
        for w in [Spin, Yield, hybrid, timed] {
            assert_eq!(default_scheduling(None, w), Other, "lock-step {w}");
        }
        for w in [Spin, Yield] {
            assert_eq!(
                default_scheduling(Some(1000.0), w),
                Other,
                "paced {w}: polls"
            );
        }
        let lockstep_block = default_scheduling(None, Block);
        assert_eq!(
            lockstep_block,
            if fifo { Fifo(PACED_RT_PRIORITY) } else { Other },
            "lock-step block: SCHED_FIFO where permitted, never a warning"
        );
        for w in [Block, hybrid, timed] {
            let paced = default_scheduling(Some(1000.0), w);
            if fifo {
                assert_eq!(paced, Fifo(PACED_RT_PRIORITY), "paced {w}");
            } else {
                assert_eq!(paced, Refused(PACED_RT_PRIORITY), "paced {w}");
            }
        }
        assert!(!fifo_available(Some(0)));
        assert!(fifo_available(Some(5)));
        assert_eq!(fifo_available(None), fifo);
        // An explicit --rt-priority is kept, whatever the rule says.
        let mut sut = RtArgs {
            transport: TransportKind::Iceoryx2,
            rt_priority: Some(0),
            cpu: None,
            mlock: false,
            no_dma_latency: false,
            overrun: None,
            threads_rt_priority: None,
        };
        sut.resolve_default(Some(1000.0), Block, "test");
        assert_eq!(sut.rt_priority, Some(0));
        sut.rt_priority = None;
        sut.resolve_default(None, Yield, "test");
        assert_eq!(
            sut.rt_priority, None,
            "lock-step yield: left to SCHED_OTHER"
        );
        sut.resolve_default(None, Block, "test");
        assert_eq!(
            sut.rt_priority.is_some(),
            fifo,
            "lock-step block: FIFO if permitted"
        );
        sut.rt_priority = None;
        sut.resolve_default(Some(1000.0), Block, "test");
        assert!(sut.rt_priority.is_some(), "paced: decided");
    }

    #[test]
    fn forward_round_trips_works() {
        let sut = RtArgs {
            transport: TransportKind::Uds,
            rt_priority: Some(10),
            cpu: Some("0-1".into()),
            mlock: true,
            no_dma_latency: true,
            overrun: Some("catch-up".into()),
            threads_rt_priority: Some(12),
        };
        assert_eq!(
            sut.forward(),
            [
                "--transport",
                "uds",
                "--rt-priority",
                "10",
                "--cpu",
                "0-1",
                "--mlock",
                "--no-dma-latency",
                "--overrun",
                "catch-up"
            ]
        );
    }

    /// Env var: set when this test binary runs as the child of
    /// `every_other_thread_gets_the_transport_priority_works`.
    const THREADS_CHILD: &str = "PTSWARM_TEST_FIFO_THREADS";

    /// (priority, policy) of thread `tid`.
    fn sched_of(tid: libc::pid_t) -> (i32, i32) {
        let mut param = libc::sched_param { sched_priority: 0 };
        // SAFETY: sched_getparam(2)/sched_getscheduler(2) on a thread of this process.
        unsafe {
            libc::sched_getparam(tid, &mut param);
            (param.sched_priority, libc::sched_getscheduler(tid))
        }
    }

    /// Not a test of its own: in the child process, a SCHED_OTHER thread and a SCHED_IDLE one
    /// exist when [`fifo_every_thread`] runs; prints what each thread ends up with.
    #[test]
    fn fifo_threads_child() {
        if std::env::var_os(THREADS_CHILD).is_none() {
            return;
        }
        let tid = |tx: std::sync::mpsc::Sender<(bool, libc::pid_t)>, idle: bool| {
            move || {
                if idle {
                    let p = libc::sched_param { sched_priority: 0 };
                    // SAFETY: sched_setscheduler(2) on the calling thread, valid param.
                    unsafe { libc::sched_setscheduler(0, libc::SCHED_IDLE, &p) };
                }
                // SAFETY: gettid(2) has no preconditions.
                tx.send((idle, unsafe { libc::gettid() })).unwrap();
                std::thread::sleep(std::time::Duration::from_secs(5));
            }
        };
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(tid(tx.clone(), false));
        std::thread::spawn(tid(tx, true));
        let (mut a, mut b) = (rx.recv().unwrap(), rx.recv().unwrap());
        if a.0 {
            std::mem::swap(&mut a, &mut b);
        }
        let (a, b) = (a.1, b.1);
        let ok = fifo_every_thread(10, 12).is_ok();
        // SAFETY: gettid(2) has no preconditions.
        let me = unsafe { libc::gettid() };
        let [x, y, z] = [me, a, b].map(sched_of);
        say!(
            "RESULT {ok} {} {} {} {} {} {}",
            x.0,
            x.1,
            y.0,
            y.1,
            z.0,
            z.1
        );
    }

    /// Proves `--rt-priority` reaches every thread of the process: the calling thread at its
    /// priority, another SCHED_OTHER thread (the transport's) at the threads' priority, and a
    /// thread that chose SCHED_IDLE (the recorder) left so. Run in a child process, as it
    /// changes every thread of the process it runs in. Without permission for SCHED_FIFO it
    /// says so and checks only that the child ran.
    #[test]
    fn every_other_thread_gets_the_transport_priority_works() {
        let out = std::process::Command::new(std::env::current_exe().unwrap())
            .args(["--exact", "rt::tests::fifo_threads_child", "--nocapture"])
            .args(["--test-threads", "1"])
            .env(THREADS_CHILD, "1")
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&out.stdout);
        let line = text
            .lines()
            .find_map(|l| l.split_once("RESULT ").map(|(_, r)| r))
            .unwrap_or_else(|| panic!("no result from the child: {text}"));
        let f: Vec<&str> = line.split(' ').collect();
        if f[0] != "true" {
            say!("SKIPPED: SCHED_FIFO not permitted here (CAP_SYS_NICE or RLIMIT_RTPRIO)");
            return;
        }
        let n = |i: usize| f[i].parse::<i32>().unwrap();
        assert_eq!(
            (n(1), n(2)),
            (10, libc::SCHED_FIFO),
            "calling thread: {line}"
        );
        assert_eq!((n(3), n(4)), (12, libc::SCHED_FIFO), "other thread: {line}");
        assert_eq!(n(6), libc::SCHED_IDLE, "idle thread: {line}");
    }
}

#[cfg(test)]
mod dma_tests {
    use super::*;

    #[test]
    fn dma_latency_off_when_not_wanted_works() {
        assert_eq!(DmaLatency::hold(false, "test").describe(), "off");
        let sut = DmaLatency::NotPermitted("Permission denied".into());
        assert_eq!(sut.describe(), "not permitted: Permission denied");
    }
}
