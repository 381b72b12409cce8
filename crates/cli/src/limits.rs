//! Host limits a swarm of N followers needs, checked (and raised) before anything starts.
//!
//! iceoryx2 keeps a file descriptor open per service, port and connection, so the process that
//! talks to every follower needs a number of open files that grows with N: measured on the
//! development machine, the plant holds 509 descriptors with 32 followers, 989 with 64 and 1949
//! with 128; the leader of a 128-follower star 791; a follower about 50. Past the soft
//! `RLIMIT_NOFILE` (often 1024, so about 64 followers) a service fails to open with iceoryx2's
//! `InternalFailure`, which says nothing about the cause. So every process raises its soft
//! limit up to what the swarm needs (children of `ptswarm launch` inherit it), and a swarm
//! whose needs exceed the hard limit is refused up front with the limit and the largest swarm
//! that fits. The swarm size itself is capped by the scenario loader at
//! [`MAX_FOLLOWERS`](ptswarm_topology::MAX_FOLLOWERS) = 128 (the width of the lost-follower
//! mask and of the telemetry arrays).

use std::process::ExitCode;

/// Descriptors the plant needs per follower (measured: 15.2 at N = 128), rounded up.
const PLANT_FDS_PER_FOLLOWER: u64 = 16;
/// Descriptors the leader needs per out-neighbour (measured: 6.2 on a 128-star), rounded up.
const LEADER_FDS_PER_FOLLOWER: u64 = 8;
/// Descriptors every process needs besides (std streams, trace files, iceoryx2's node files).
const BASE_FDS: u64 = 64;

/// The process role whose needs are checked.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LimitRole {
    /// The launcher: it checks for the plant, the largest of its children.
    Launcher,
    /// The plant (every follower's state and command).
    Plant,
    /// The leader (a share to each out-neighbour).
    Leader,
}

/// Open files the process `role` of a swarm of `n` followers needs.
pub fn open_files_needed(role: LimitRole, n: usize) -> u64 {
    let per = match role {
        LimitRole::Launcher | LimitRole::Plant => PLANT_FDS_PER_FOLLOWER,
        LimitRole::Leader => LEADER_FDS_PER_FOLLOWER,
    };
    BASE_FDS + per * n as u64
}

/// Why a swarm cannot run under this process's limits.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LimitError {
    /// Followers of the swarm.
    pub n: usize,
    /// Open files the swarm's busiest process needs.
    pub needed: u64,
    /// The hard `RLIMIT_NOFILE`.
    pub hard: u64,
}

impl std::fmt::Display for LimitError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let fits = self.hard.saturating_sub(BASE_FDS) / PLANT_FDS_PER_FOLLOWER;
        write!(
            f,
            "a swarm of {} followers needs about {} open files in the plant process (iceoryx2 \
             holds ~{PLANT_FDS_PER_FOLLOWER} per follower), but the hard limit is {} \
             (`ulimit -Hn`); raise it, or run at most {fits} followers",
            self.n, self.needed, self.hard
        )
    }
}

/// Raises the soft `RLIMIT_NOFILE` of this process to what `role` needs for `n` followers
/// (never lowers it); refuses when the hard limit is too low.
pub fn raise_open_files(role: LimitRole, n: usize) -> Result<(), LimitError> {
    let needed = open_files_needed(role, n);
    let mut lim = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit writes into the valid `rlimit` it is given.
    if unsafe { libc::getrlimit(libc::RLIMIT_NOFILE, &mut lim) } != 0 {
        return Ok(()); // Unknown limits: let iceoryx2 report what fails.
    }
    let (soft, hard) = (lim.rlim_cur as u64, lim.rlim_max as u64);
    if soft >= needed {
        return Ok(());
    }
    if hard < needed {
        return Err(LimitError { n, needed, hard });
    }
    lim.rlim_cur = needed as libc::rlim_t;
    // SAFETY: setrlimit reads the valid `rlimit`; a soft limit up to the hard one is allowed.
    if unsafe { libc::setrlimit(libc::RLIMIT_NOFILE, &lim) } != 0 {
        return Err(LimitError {
            n,
            needed,
            hard: soft,
        });
    }
    Ok(())
}

/// [`raise_open_files`] for a command: prints the refusal and returns exit code 2.
pub fn ensure_open_files(role: LimitRole, n: usize) -> Result<(), ExitCode> {
    raise_open_files(role, n).map_err(|e| {
        eprintln!("error: {e}");
        ExitCode::from(2)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn open_files_needed_covers_the_measured_figures_works() {
        // Measured plant descriptors at N = 32, 64, 128 and the leader of a 128-star.
        for (n, measured) in [(32, 509), (64, 989), (128, 1949)] {
            assert!(open_files_needed(LimitRole::Plant, n) > measured, "n = {n}");
        }
        assert!(open_files_needed(LimitRole::Leader, 128) > 791);
        assert_eq!(
            open_files_needed(LimitRole::Launcher, 10),
            open_files_needed(LimitRole::Plant, 10)
        );
    }

    #[test]
    fn limit_error_names_the_limit_and_what_fits_works() {
        let sut = LimitError {
            n: 128,
            needed: 2112,
            hard: 1024,
        };
        let msg = sut.to_string();
        assert!(
            msg.contains("128 followers") && msg.contains("2112"),
            "{msg}"
        );
        assert!(
            msg.contains("hard limit is 1024") && msg.contains("at most 60 followers"),
            "{msg}"
        );
    }
}
