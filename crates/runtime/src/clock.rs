//! The clock the role loops read and pace with, passed in so that a test can supply its own.
//!
//! Two views of one clock: [`Clock::now`] (an [`Instant`], for the deadlines handed to the
//! transport, which waits in real time) and [`Clock::now_ns`] (CLOCK_MONOTONIC nanoseconds, the
//! stamps every process of a host compares). A clock must keep both consistent with the real
//! monotonic clock up to a constant offset, or the transport's deadlines mean nothing.

use std::fmt::Debug;
use std::time::{Duration, Instant};

/// Time source and pacing of the role loops.
pub trait Clock: Debug + Send + Sync {
    /// The current instant (deadlines, timeouts, detection times).
    fn now(&self) -> Instant;
    /// The current CLOCK_MONOTONIC time in ns (message and stage stamps, pacing).
    fn now_ns(&self) -> u64;
    /// Returns once [`now_ns`](Self::now_ns) has reached `due_ns`.
    fn sleep_until_ns(&self, due_ns: u64);
}

/// The real clock: [`Instant`] and CLOCK_MONOTONIC ([`ptswarm_transport::now_ns`]); sleeps
/// coarsely, then spins for the last 100 µs.
#[derive(Debug, Clone, Copy, Default)]
pub struct SystemClock;

impl Clock for SystemClock {
    fn now(&self) -> Instant {
        Instant::now()
    }

    fn now_ns(&self) -> u64 {
        ptswarm_transport::now_ns()
    }

    fn sleep_until_ns(&self, due_ns: u64) {
        sleep_until_ns(due_ns)
    }
}

/// Sleeps until CLOCK_MONOTONIC reaches `due_ns`: a coarse sleep, then a spin for the last
/// 100 µs.
pub fn sleep_until_ns(due_ns: u64) {
    loop {
        let now = ptswarm_transport::now_ns();
        if now >= due_ns {
            return;
        }
        let left = due_ns - now;
        if left > 150_000 {
            std::thread::sleep(Duration::from_nanos(left - 100_000));
        } else {
            std::hint::spin_loop();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn system_clock_sleeps_until_the_due_time_works() {
        let sut = SystemClock;
        let due = sut.now_ns() + 3_000_000;
        let before = sut.now();
        sut.sleep_until_ns(due);
        assert!(sut.now_ns() >= due);
        assert!(before.elapsed() >= Duration::from_millis(2));
    }
}
