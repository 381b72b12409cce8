//! Clock offsets between hosts, estimated from the lock-step round's own stamps.
//!
//! Stage stamps are `CLOCK_MONOTONIC` of the process that takes them, so a follower on another
//! host stamps `StateReceived` ... `CmdPublished` on a clock unrelated to the plant's. Every
//! tick of a remote follower is an NTP exchange without any extra message: the plant stamps
//! `StatePublished` (t1) and `CmdReceived` (t4) on its clock, the follower `StateReceived` (t2)
//! and `CmdPublished` (t3) on its own. With `d = (t4 - t1) - (t3 - t2)` the round trip spent on
//! the network and `o = ((t2 - t1) + (t3 - t4)) / 2` the offset this sample suggests (follower
//! clock minus plant clock), the true offset lies within `o ± d / 2` whatever the asymmetry of
//! the two hops, because neither hop can be negative. The sample with the smallest round trip
//! bounds it best: [`OffsetEstimator`] keeps, per window of ticks, the best sample of each host
//! (every follower of a host shares its clock), so the estimate follows drift between hosts.
//!
//! Hosts in network namespaces of one machine share one clock: their estimated offset must lie
//! within its uncertainty of zero.

use serde::{Deserialize, Serialize};

/// One NTP-style sample: the offset it suggests and the round trip that bounds it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OffsetSample {
    /// Follower clock minus plant clock (ns), `((t2 - t1) + (t3 - t4)) / 2`.
    pub offset_ns: i64,
    /// Network round trip (ns), `(t4 - t1) - (t3 - t2)`; the offset is within ± half of it.
    pub rtt_ns: u64,
}

impl OffsetSample {
    /// The sample of one tick from `t1` = StatePublished, `t4` = CmdReceived (plant clock) and
    /// `t2` = StateReceived, `t3` = CmdPublished (follower clock); `None` when a stamp is
    /// missing (0) or the stamps are inconsistent (the follower took longer than the round).
    pub fn from_stamps(t1: u64, t2: u64, t3: u64, t4: u64) -> Option<Self> {
        if t1 == 0 || t2 == 0 || t3 == 0 || t4 == 0 || t3 < t2 || t4 < t1 {
            return None;
        }
        let rtt = (t4 - t1).checked_sub(t3 - t2)?;
        let (t1, t2, t3, t4) = (
            i128::from(t1),
            i128::from(t2),
            i128::from(t3),
            i128::from(t4),
        );
        let offset = ((t2 - t1) + (t3 - t4)) / 2;
        Some(Self {
            offset_ns: i64::try_from(offset).ok()?,
            rtt_ns: rtt,
        })
    }

    /// The better of two samples: the one with the smaller round trip.
    fn best(a: Option<Self>, b: Self) -> Self {
        match a {
            Some(a) if a.rtt_ns <= b.rtt_ns => a,
            _ => b,
        }
    }
}

/// The estimate of one window of ticks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClockWindow {
    /// The window's first tick (index among the ticks observed).
    pub first_tick: u64,
    /// Ticks in the window.
    pub ticks: u64,
    /// Samples (remote-follower ticks with all four stamps) in the window.
    pub samples: u64,
    /// Host clock minus plant clock (us), from the window's best sample; `None` when the window
    /// had no sample (the previous window's estimate is used for its hops).
    pub offset_us: Option<f64>,
    /// Half the best sample's round trip (us): the true offset is within `offset_us ± this`.
    pub uncertainty_us: Option<f64>,
}

/// What latency.json says of one host's clock.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HostClock {
    /// The followers that run there.
    pub followers: Vec<String>,
    /// Host clock minus plant clock (us), from the best sample of the whole run.
    pub offset_us: Option<f64>,
    /// Half that sample's round trip (us).
    pub uncertainty_us: Option<f64>,
    /// Samples over the run.
    pub samples: u64,
    /// The estimate of every window, in order; each window's cross-host hops are corrected with
    /// its own estimate.
    pub windows: Vec<ClockWindow>,
}

/// Per-window best samples of every remote host.
#[derive(Debug, Clone)]
pub struct OffsetEstimator {
    hosts: Vec<HostState>,
}

#[derive(Debug, Clone)]
struct HostState {
    followers: Vec<String>,
    window_best: Option<OffsetSample>,
    window_samples: u64,
    run_best: Option<OffsetSample>,
    samples: u64,
    current: Option<OffsetSample>,
    windows: Vec<ClockWindow>,
}

impl OffsetEstimator {
    /// An estimator for `hosts` remote hosts (indices `0..hosts`).
    pub fn new(hosts: usize) -> Self {
        Self {
            hosts: (0..hosts)
                .map(|_| HostState {
                    followers: Vec::new(),
                    window_best: None,
                    window_samples: 0,
                    run_best: None,
                    samples: 0,
                    current: None,
                    windows: Vec::new(),
                })
                .collect(),
        }
    }

    /// Names follower `name` as one that runs on host `host`.
    pub fn add_follower(&mut self, host: usize, name: &str) {
        self.hosts[host].followers.push(name.to_owned());
    }

    /// Adds a sample of host `host` to the current window.
    pub fn add(&mut self, host: usize, sample: OffsetSample) {
        let h = &mut self.hosts[host];
        h.window_best = Some(OffsetSample::best(h.window_best, sample));
        h.run_best = Some(OffsetSample::best(h.run_best, sample));
        h.window_samples += 1;
        h.samples += 1;
    }

    /// Closes the window of `ticks` ticks that began at `first_tick`; returns each host's
    /// offset (ns) for the window's hops: its own best sample, else the last window's, else
    /// `None`.
    pub fn close_window(&mut self, first_tick: u64, ticks: u64) -> Vec<Option<i64>> {
        self.hosts
            .iter_mut()
            .map(|h| {
                let best = h.window_best.take();
                h.windows.push(ClockWindow {
                    first_tick,
                    ticks,
                    samples: std::mem::take(&mut h.window_samples),
                    offset_us: best.map(|s| s.offset_ns as f64 / 1e3),
                    uncertainty_us: best.map(|s| s.rtt_ns as f64 / 2e3),
                });
                if best.is_some() {
                    h.current = best;
                }
                h.current.map(|s| s.offset_ns)
            })
            .collect()
    }

    /// What latency.json says of each host (in host-index order).
    pub fn report(&self) -> Vec<HostClock> {
        self.hosts
            .iter()
            .map(|h| HostClock {
                followers: h.followers.clone(),
                offset_us: h.run_best.map(|s| s.offset_ns as f64 / 1e3),
                uncertainty_us: h.run_best.map(|s| s.rtt_ns as f64 / 2e3),
                samples: h.samples,
                windows: h.windows.clone(),
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offset_sample_bounds_the_true_offset_works() {
        // Follower clock 7 s + 250 us ahead; hop 30 us out, 10 us back, 100 us in the follower.
        let off = 7_000_250_000u64;
        let t1 = 1_000_000;
        let t2 = t1 + 30_000 + off;
        let t3 = t2 + 100_000;
        let t4 = t3 - off + 10_000;
        let s = OffsetSample::from_stamps(t1, t2, t3, t4).unwrap();
        assert_eq!(s.rtt_ns, 40_000);
        // Asymmetric hops: the estimate is off by (30 - 10) / 2 us, within the half round trip.
        assert_eq!(s.offset_ns, off as i64 + 10_000);
        assert!((s.offset_ns - off as i64).unsigned_abs() <= s.rtt_ns / 2);
        // A follower clock behind the plant's gives a negative offset.
        let s = OffsetSample::from_stamps(9_000_000, 4_000_010, 4_000_020, 9_000_040).unwrap();
        assert_eq!((s.offset_ns, s.rtt_ns), (-5_000_005, 30));
        assert_eq!(OffsetSample::from_stamps(0, 1, 2, 3), None);
        // The follower's own span longer than the round: inconsistent.
        assert_eq!(OffsetSample::from_stamps(10, 10, 100, 20), None);
    }

    #[test]
    fn windows_keep_their_best_sample_and_carry_it_over_works() {
        let mut sut = OffsetEstimator::new(1);
        sut.add_follower(0, "F3");
        let s = |offset_ns, rtt_ns| OffsetSample { offset_ns, rtt_ns };
        sut.add(0, s(500, 40));
        sut.add(0, s(480, 20));
        sut.add(0, s(900, 90));
        assert_eq!(sut.close_window(0, 10), vec![Some(480)]);
        // No sample: the last estimate carries over, the window says it had none.
        assert_eq!(sut.close_window(10, 10), vec![Some(480)]);
        sut.add(0, s(520, 30));
        assert_eq!(sut.close_window(20, 5), vec![Some(520)]);
        let r = &sut.report()[0];
        assert_eq!(r.followers, ["F3"]);
        assert_eq!((r.offset_us, r.uncertainty_us), (Some(0.48), Some(0.01)));
        assert_eq!(r.samples, 4);
        assert_eq!(r.windows.len(), 3);
        assert_eq!(r.windows[1].samples, 0);
        assert_eq!(r.windows[1].offset_us, None);
        assert_eq!(r.windows[2].uncertainty_us, Some(0.015));
        // Never a sample: no estimate at all.
        let mut none = OffsetEstimator::new(1);
        assert_eq!(none.close_window(0, 3), vec![None]);
        assert_eq!(none.report()[0].offset_us, None);
    }
}
