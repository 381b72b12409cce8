//! The scheduling policy of a paced swarm: the SCHED_FIFO priority `launch` gives its
//! processes, whether this process may have it, and the CPUs it may run on. Applying a
//! policy is the caller's (the role processes' command line); this module only says which
//! one and whether it is allowed, so that the launcher and the benchmark ask the same
//! question the same way.

/// The SCHED_FIFO priority `launch` gives every process of a paced swarm whose wait sleeps
/// (not `spin` or `yield`), when permitted (`--rt-priority 0`: SCHED_OTHER). Until
/// 2026-12-24 only a swarm of at most
/// [`SMALL_SWARM_PROCESSES_PER_CORE`](crate::SMALL_SWARM_PROCESSES_PER_CORE) processes per
/// CPU; a larger one with [`WaitStrategy::Block`](crate::WaitStrategy::Block) missed fewer
/// deadlines under it too (trees of 8 to 32 followers: median 6.5 against 40.5 of 4 999 under
/// SCHED_OTHER with `hybrid`, the default before). Above the kernel's threads of SCHED_OTHER:
/// on the 2-vCPU VM of the measurements, `kdamond` (DAMON's reclaim) runs 1.5 ms every 0.5 s,
/// and woken followers queued behind it on its CPU for 1.8 ms while the other CPU idled
/// (`perf sched`): a run of deadline misses each time.
pub const PACED_RT_PRIORITY: i32 = 20;

/// Whether this process may run a thread under SCHED_FIFO at `prio`: a short-lived thread
/// asks for it (the calling thread keeps its policy). `false` also when the thread cannot be
/// started.
pub fn fifo_permitted(prio: i32) -> bool {
    std::thread::spawn(move || {
        let param = libc::sched_param {
            sched_priority: prio,
        };
        // SAFETY: pthread_setschedparam(3) on the calling thread with a valid param.
        unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) == 0 }
    })
    .join()
    .unwrap_or(false)
}

/// The CPUs this process may run on (sched_getaffinity), in increasing order; `[0]` when
/// unknown.
pub fn allowed_cpus() -> Vec<usize> {
    // SAFETY: an all-zero cpu_set_t is a valid empty set.
    let mut set: libc::cpu_set_t = unsafe { core::mem::zeroed() };
    // SAFETY: sched_getaffinity(2) on the calling process with the set's own size.
    let ok =
        unsafe { libc::sched_getaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &mut set) }
            == 0;
    let cpus: Vec<usize> = (0..libc::CPU_SETSIZE as usize)
        // SAFETY: CPU_ISSET reads bit `c` < CPU_SETSIZE of a valid set.
        .filter(|&c| ok && unsafe { libc::CPU_ISSET(c, &set) })
        .collect();
    if cpus.is_empty() {
        vec![0]
    } else {
        cpus
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fifo_permitted_agrees_with_the_rtprio_limit_works() {
        // SAFETY: getrlimit(2)/geteuid(2) with a valid out-pointer.
        let (limit, root) = unsafe {
            let mut r = libc::rlimit {
                rlim_cur: 0,
                rlim_max: 0,
            };
            libc::getrlimit(libc::RLIMIT_RTPRIO, &mut r);
            (r.rlim_cur, libc::geteuid() == 0)
        };
        // Unprivileged: permitted exactly when RLIMIT_RTPRIO allows the priority. Root may be
        // refused too (a container without CAP_SYS_NICE, an RT bandwidth of 0): only the
        // unprivileged direction is a law.
        if !root {
            assert_eq!(
                fifo_permitted(PACED_RT_PRIORITY),
                limit >= PACED_RT_PRIORITY as libc::rlim_t
            );
        }
        // An invalid priority is never permitted.
        assert!(!fifo_permitted(100));
        assert!(!fifo_permitted(-1));
    }
}
