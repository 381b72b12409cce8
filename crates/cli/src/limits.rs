//! Host limits a swarm of N followers needs, checked (and raised) before anything starts.
//!
//! iceoryx2 keeps a file descriptor open per service, port and connection, so the process that
//! talks to every follower needs a number of open files that grows with N: measured on the
//! development machine (peak over a run), the plant holds 269 descriptors with 16 followers, 989
//! with 64, 1470 with 96 and 1949 with 128 (15 per follower + 29); the leader of a star 6 per
//! follower + 23; a follower about 50. Past the soft `RLIMIT_NOFILE` (often 1024, so about 64
//! followers) a service fails to open with iceoryx2's
//! `InternalFailure`, which says nothing about the cause. So every process raises its soft
//! limit up to what the swarm needs (children of `ptswarm launch` inherit it), and a swarm
//! whose needs exceed the hard limit is refused up front with the limit and the largest swarm
//! that fits. The swarm size itself is capped by the scenario loader at
//! [`MAX_FOLLOWERS`](ptswarm_scenario::MAX_FOLLOWERS) = 128 (the width of the lost-follower
//! mask and of the telemetry arrays).

use std::process::ExitCode;

/// Descriptors the plant needs per follower (measured: 15.0 from N = 16 to 128).
const PLANT_FDS_PER_FOLLOWER: u64 = 15;
/// Descriptors the leader needs per out-neighbour (measured: 6.0 on stars of 16 to 128).
const LEADER_FDS_PER_FOLLOWER: u64 = 7;
/// Descriptors every process needs besides (measured: 29 in the plant; std streams, trace
/// files, iceoryx2's node files), with margin.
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
    #[allow(clippy::unnecessary_cast)] // rlim_t is not u64 on every target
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
        esay!("error: {e}");
        ExitCode::from(2)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn open_files_needed_covers_the_measured_figures_works() {
        // Measured peak plant descriptors, and the leader of a 128-star.
        for (n, measured) in [(16, 269), (64, 989), (96, 1470), (128, 1949)] {
            assert!(open_files_needed(LimitRole::Plant, n) > measured, "n = {n}");
        }
        assert!(open_files_needed(LimitRole::Leader, 128) > 791);
        // 64 followers ran with a hard limit of 1024 (989 descriptors): not refused.
        assert!(open_files_needed(LimitRole::Plant, 64) <= 1024);
        assert_eq!(
            open_files_needed(LimitRole::Launcher, 10),
            open_files_needed(LimitRole::Plant, 10)
        );
    }

    #[test]
    fn limit_error_names_the_limit_and_what_fits_works() {
        let sut = LimitError {
            n: 128,
            needed: 1984,
            hard: 1024,
        };
        let msg = sut.to_string();
        assert!(
            msg.contains("128 followers") && msg.contains("1984"),
            "{msg}"
        );
        assert!(
            msg.contains("hard limit is 1024") && msg.contains("at most 64 followers"),
            "{msg}"
        );
    }
}
