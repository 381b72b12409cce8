//! [`LatencyBuilder`]: per-stage latency histograms from the stage stamps of every tick, the
//! critical path, and (for paced runs) tick-start jitter and deadline misses; written as
//! `latency.json`.
//!
//! # latency.json
//!
//! All durations in microseconds (`"unit": "us"`), from `hdrhistogram` histograms of nanoseconds
//! with 3 significant digits (`mean`, `min` and `max` are exact).
//!
//! ```text
//! {
//!   "unit": "us",
//!   "stages": ["state_hop", "share_publish", "share_wait", "outer", "inner", "cmd_hop",
//!              "follower_total", "round"],
//!   "definitions": {"state_hop": "StateReceived - StatePublished", ...},
//!   "ticks_observed": n, "ticks_with_stamps": n,
//!   "overall":   {"<stage>": STATS, ...},
//!   "cdf":       {"<stage>": [[us, fraction of samples <= us], ...]},   overall, for plots
//!   "followers": {"<name>": {"<stage>": STATS, ...}, ...},
//!   "follower_order": ["F1", ...],
//!   "inverted": {"<stage>": n},     samples skipped because the later stamp was earlier
//!   "critical_path": {
//!     "ticks": n,                    ticks with at least one CmdReceived stamp
//!     "last_cmd": {"<name>": n},     whose command reached the plant last
//!     "longest_stage": {"<stage>": n},   the longest chain stage of that follower
//!     "by_follower": {"<name>": {"<stage>": n}}
//!   },
//!   "clocks": null | {               runs whose followers are not all on the plant's host
//!     "plant_host": "a", "window_ticks": 1000,
//!     "hosts": {"<host>": {"followers": ["F3", ...], "offset_us": x, "uncertainty_us": x,
//!                          "samples": n, "windows": [{"first_tick": 0, "ticks": 1000,
//!                          "samples": n, "offset_us": x, "uncertainty_us": x}, ...]}},
//!     "cross_host": {"<name>": {"host": "b", "stages": ["state_hop", "cmd_hop"]}}
//!   },
//!   "pacing": null | {
//!     "ticks": n, "period_us": last period given,
//!     "start_late": STATS (actual - scheduled, ticks that started on time or late),
//!     "start_late_histogram": [[lo_us, hi_us, count], ...]  (bins doubling from 1 us),
//!     "early_starts": n, "max_early_us": x,
//!     "round": STATS, "deadline_misses": n, "deadline_miss_ratio": x,
//!     "skipped_periods": n  (periods with no tick of their own: skipped after a stall)
//!   }
//! }
//! STATS = {"count": n, "mean": us, "min": us, "p50": us, "p90": us, "p99": us, "p999": us,
//!          "max": us}   (all but count null when count is 0)
//! ```
//!
//! Per follower, `round` is BarrierDone - StatePublished of that vehicle; overall, it is one
//! sample per tick, the latest BarrierDone minus the earliest StatePublished. A duration is
//! recorded only when both of its stamps are non-zero (sim runs have none). A deadline is
//! missed when `actual + round > scheduled + period`. A tick scheduled more than a period after
//! the one before it skipped the periods between (the plant's `[run] overrun = "skip"`, after
//! a stall): they are counted in `skipped_periods`, and the simulation ended that many periods
//! behind the wall clock.
//!
//! # Hops between hosts
//!
//! A follower on another host than the plant stamps on its own host's clock, so its
//! `state_hop` and `cmd_hop` span two clocks ([`LatencyStage::CROSSES_CLOCKS`]). Given the
//! hosts ([`LatencyBuilder::with_hosts`]), the builder estimates each host's offset to the
//! plant's clock from the rounds themselves ([`crate::clock`], NTP-style, per window of
//! [`CLOCK_WINDOW_TICKS`] ticks), moves that follower's stamps onto the plant's clock with its
//! window's estimate, and then measures every stage as for a local follower: the cross-host
//! hops are correct within the window's uncertainty (half its best round trip), and `clocks`
//! says which hops crossed hosts and every estimate. A corrected hop that comes out negative
//! (a hop shorter than the uncertainty) is counted in `inverted`.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::path::Path;

use hdrhistogram::Histogram;
use serde::{Deserialize, Serialize};

use ptswarm_trace::record::{Stage, TickRecord, STAGE_COUNT};

use crate::clock::{HostClock, OffsetEstimator, OffsetSample};
use crate::EvalError;

/// Ticks per clock-offset window ([`LatencyBuilder::with_hosts`]): each window's cross-host hops
/// are corrected with the best sample of that window, so the estimate follows drift.
pub const CLOCK_WINDOW_TICKS: usize = 1000;

/// A measured span between two [`Stage`] stamps (its [`LatencyStage::name`] in latency.json).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LatencyStage {
    /// StateReceived - StatePublished: plant → follower hop.
    StateHop,
    /// SharePublished - StateReceived: the follower publishes its share.
    SharePublish,
    /// SharesReceived - SharePublished: waiting for the in-neighbours' shares.
    ShareWait,
    /// OuterDone - SharesReceived: ESO, consensus, attitude command.
    Outer,
    /// CmdPublished - OuterDone: PTESO, PTSMAC, publish.
    Inner,
    /// CmdReceived - CmdPublished: follower → plant hop.
    CmdHop,
    /// CmdPublished - StateReceived: everything the follower does in one tick.
    FollowerTotal,
    /// BarrierDone - StatePublished: the whole lock-step round.
    Round,
}

impl LatencyStage {
    /// Every stage, in the order of latency.json.
    pub const ALL: [Self; 8] = [
        Self::StateHop,
        Self::SharePublish,
        Self::ShareWait,
        Self::Outer,
        Self::Inner,
        Self::CmdHop,
        Self::FollowerTotal,
        Self::Round,
    ];

    /// The consecutive stages from StatePublished to CmdReceived (the critical-path chain).
    pub const CHAIN: [Self; 6] = [
        Self::StateHop,
        Self::SharePublish,
        Self::ShareWait,
        Self::Outer,
        Self::Inner,
        Self::CmdHop,
    ];

    /// The stages that span the plant's and a follower's clocks (the other stages are measured
    /// on one clock).
    pub const CROSSES_CLOCKS: [Self; 2] = [Self::StateHop, Self::CmdHop];

    /// Name in latency.json.
    pub fn name(self) -> &'static str {
        match self {
            Self::StateHop => "state_hop",
            Self::SharePublish => "share_publish",
            Self::ShareWait => "share_wait",
            Self::Outer => "outer",
            Self::Inner => "inner",
            Self::CmdHop => "cmd_hop",
            Self::FollowerTotal => "follower_total",
            Self::Round => "round",
        }
    }

    /// The stamps it spans: (from, to).
    pub fn span(self) -> (Stage, Stage) {
        match self {
            Self::StateHop => (Stage::StatePublished, Stage::StateReceived),
            Self::SharePublish => (Stage::StateReceived, Stage::SharePublished),
            Self::ShareWait => (Stage::SharePublished, Stage::SharesReceived),
            Self::Outer => (Stage::SharesReceived, Stage::OuterDone),
            Self::Inner => (Stage::OuterDone, Stage::CmdPublished),
            Self::CmdHop => (Stage::CmdPublished, Stage::CmdReceived),
            Self::FollowerTotal => (Stage::StateReceived, Stage::CmdPublished),
            Self::Round => (Stage::StatePublished, Stage::BarrierDone),
        }
    }

    /// "To - From" in words, as in latency.json's `definitions`.
    pub fn definition(self) -> String {
        let (from, to) = self.span();
        format!("{to:?} - {from:?}")
    }

    /// The duration (ns) in one vehicle's stamps: None if a stamp is 0, `Err(())` if inverted.
    fn duration(self, stamps: &Stamps) -> Option<Result<u64, ()>> {
        let (from, to) = self.span();
        let (a, b) = (stamps[from as usize], stamps[to as usize]);
        if a == 0 || b == 0 {
            None
        } else {
            Some(b.checked_sub(a).ok_or(()))
        }
    }
}

/// One vehicle's stage stamps (ns, indices [`Stage`]).
type Stamps = [u64; STAGE_COUNT];

/// The stamps a follower takes on its own clock (StateReceived ..= CmdPublished).
const FOLLOWER_STAMPS: std::ops::RangeInclusive<usize> =
    Stage::StateReceived as usize..=Stage::CmdPublished as usize;

/// A histogram of nanoseconds with an exact sum, min and max.
///
/// Samples wait in a batch of [`BATCH`] before they go into the histogram. The recorder fills
/// hundreds of histograms every tick (8 per follower and 8 overall), so a sample recorded at
/// once lands on a bucket array the cache no longer holds; a batch holds one stage of one
/// follower over [`BATCH`] ticks, whose values are alike and touch a few cache lines of the
/// array. In a lock-step tree of 64 (`perf record -a`, 2 runs each) `record` had 1.4-1.8 % of
/// the samples unbatched, 0.8-0.9 % batched.
#[derive(Debug, Clone)]
struct Hist {
    h: Histogram<u64>,
    /// Samples not yet in `h` (at most [`BATCH`]).
    batch: Vec<u64>,
    sum: u128,
    min: u64,
    max: u64,
}

/// Samples a [`Hist`] holds back before it adds them to its histogram.
const BATCH: usize = 64;

/// Significant digits of the run-wide histograms (0.1 % resolution).
const OVERALL_DIGITS: u8 = 3;
/// Significant digits of the per-follower histograms (1 % resolution): a swarm of 64 has 512
/// of them, filled every tick; at 3 digits they take 60 MB and each record is a cache miss,
/// at 2 they take 5 MB.
const PER_FOLLOWER_DIGITS: u8 = 2;

/// Adds `ns` to `h`, growing it as needed (saturating_record alone would not).
fn add(h: &mut Histogram<u64>, ns: u64) {
    if h.record(ns).is_err() {
        h.saturating_record(ns);
    }
}

impl Hist {
    fn new(digits: u8) -> Self {
        Self {
            h: Histogram::new(digits).expect("2 or 3 significant digits is a valid precision"),
            batch: Vec::new(),
            sum: 0,
            min: u64::MAX,
            max: 0,
        }
    }

    fn record(&mut self, ns: u64) {
        if self.batch.len() == BATCH {
            for v in self.batch.drain(..) {
                add(&mut self.h, v);
            }
        } else if self.batch.capacity() == 0 {
            self.batch.reserve_exact(BATCH);
        }
        self.batch.push(ns);
        self.sum += u128::from(ns);
        self.min = self.min.min(ns);
        self.max = self.max.max(ns);
    }

    /// The histogram of every sample recorded, the batch included.
    fn all(&self) -> Cow<'_, Histogram<u64>> {
        if self.batch.is_empty() {
            return Cow::Borrowed(&self.h);
        }
        let mut h = self.h.clone();
        for &v in &self.batch {
            add(&mut h, v);
        }
        Cow::Owned(h)
    }

    fn stats(&self) -> Stats {
        let h = self.all();
        let n = h.len();
        if n == 0 {
            return Stats {
                count: 0,
                mean: None,
                min: None,
                p50: None,
                p90: None,
                p99: None,
                p999: None,
                max: None,
            };
        }
        let us = |ns: u64| Some(ns as f64 / 1e3);
        // hdrhistogram answers the highest value equivalent to the bucket; never beyond the
        // exact extremes.
        let q = |q: f64| us(h.value_at_quantile(q).clamp(self.min, self.max));
        Stats {
            count: n,
            mean: Some(self.sum as f64 / n as f64 / 1e3),
            min: us(self.min),
            p50: q(0.5),
            p90: q(0.9),
            p99: q(0.99),
            p999: q(0.999),
            max: us(self.max),
        }
    }

    /// Points `[us, fraction of samples <= us]` of the distribution, denser in the tail.
    fn cdf(&self) -> Vec<[f64; 2]> {
        let h = self.all();
        if h.is_empty() {
            return Vec::new();
        }
        h.iter_quantiles(4)
            .map(|v| {
                let ns = v.value_iterated_to().clamp(self.min, self.max);
                [ns as f64 / 1e3, v.quantile()]
            })
            .collect()
    }

    /// Bins `(lo_us, hi_us, count)` doubling in width from 1 us (the first bin is 0..1 us).
    fn log_bins(&self) -> Vec<(f64, f64, u64)> {
        let mut lo = 0.0;
        let mut bins = Vec::new();
        let h = self.all();
        if !h.is_empty() {
            for v in h.iter_log(1000, 2.0) {
                let hi = v.value_iterated_to() as f64 / 1e3;
                bins.push((lo, hi, v.count_since_last_iteration()));
                lo = hi;
            }
        }
        bins
    }
}

fn stage_map(hists: &[Hist]) -> BTreeMap<LatencyStage, Stats> {
    LatencyStage::ALL
        .iter()
        .zip(hists)
        .map(|(s, h)| (*s, h.stats()))
        .collect()
}

/// Statistics of one histogram, in microseconds; all but `count` are `None` (null) when
/// `count` is 0. Percentiles come from the hdrhistogram (3 significant digits), clamped to the
/// exact `min` and `max`; `mean`, `min` and `max` are exact.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Stats {
    /// Samples.
    pub count: u64,
    /// Mean (us).
    pub mean: Option<f64>,
    /// Smallest sample (us).
    pub min: Option<f64>,
    /// Median (us).
    pub p50: Option<f64>,
    /// 90th percentile (us).
    pub p90: Option<f64>,
    /// 99th percentile (us).
    pub p99: Option<f64>,
    /// 99.9th percentile (us).
    pub p999: Option<f64>,
    /// Largest sample (us).
    pub max: Option<f64>,
}

/// The content of latency.json (see the module docs for the layout).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LatencyReport {
    /// Always `"us"`: every duration is in microseconds.
    pub unit: String,
    /// Every stage, in order ([`LatencyStage::ALL`]).
    pub stages: Vec<LatencyStage>,
    /// "To - From" of each stage.
    pub definitions: BTreeMap<LatencyStage, String>,
    /// Ticks given to [`LatencyBuilder::observe`].
    pub ticks_observed: u64,
    /// Ticks with at least one duration.
    pub ticks_with_stamps: u64,
    /// Every follower together (`round`: one sample per tick, latest BarrierDone minus earliest
    /// StatePublished).
    pub overall: BTreeMap<LatencyStage, Stats>,
    /// Points `[us, fraction of samples <= us]` of `overall`, for plots.
    pub cdf: BTreeMap<LatencyStage, Vec<[f64; 2]>>,
    /// Per follower name.
    pub followers: BTreeMap<String, BTreeMap<LatencyStage, Stats>>,
    /// Follower names in vehicle-index order.
    pub follower_order: Vec<String>,
    /// Samples skipped because the later stamp was earlier.
    pub inverted: BTreeMap<LatencyStage, u64>,
    /// Whose command reached the plant last, and why.
    pub critical_path: CriticalPath,
    /// Clock offsets and cross-host hops; `None` (null) when every follower ran on the plant's
    /// host (or the hosts were not given).
    #[serde(default)]
    pub clocks: Option<ClockReport>,
    /// Tick-start pacing of a paced run; `None` (null) for a lock-step run.
    pub pacing: Option<PacingReport>,
}

/// Clock offsets of the hosts and which hops crossed hosts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClockReport {
    /// The plant's host: every offset is a host's clock minus this one's.
    pub plant_host: String,
    /// Ticks per estimation window.
    pub window_ticks: u64,
    /// Per remote host.
    pub hosts: BTreeMap<String, HostClock>,
    /// Per follower on a remote host: which of its hops crossed hosts (measured with the
    /// estimated offset, within its window's uncertainty).
    pub cross_host: BTreeMap<String, CrossHostHops>,
}

/// The hops of one follower that crossed hosts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CrossHostHops {
    /// The follower's host.
    pub host: String,
    /// The stages between the plant's clock and the follower's.
    pub stages: Vec<LatencyStage>,
}

/// The critical path of the lock-step rounds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CriticalPath {
    /// Ticks with at least one CmdReceived stamp.
    pub ticks: u64,
    /// Per follower: ticks at which its command reached the plant last.
    pub last_cmd: BTreeMap<String, u64>,
    /// Per chain stage: ticks at which it was the longest stage of that last follower.
    pub longest_stage: BTreeMap<LatencyStage, u64>,
    /// `longest_stage` per follower.
    pub by_follower: BTreeMap<String, BTreeMap<LatencyStage, u64>>,
}

/// Tick-start pacing of a paced run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PacingReport {
    /// Paced ticks.
    pub ticks: u64,
    /// The last tick period given (us).
    pub period_us: f64,
    /// Actual minus scheduled start, of the ticks that started on time or late.
    pub start_late: Stats,
    /// `start_late` in bins `(lo_us, hi_us, count)` doubling from 1 us.
    pub start_late_histogram: Vec<(f64, f64, u64)>,
    /// Ticks that started before their scheduled time.
    pub early_starts: u64,
    /// The earliest of those, before schedule (us).
    pub max_early_us: f64,
    /// Round durations of the paced ticks.
    pub round: Stats,
    /// Ticks with `actual + round > scheduled + period`.
    pub deadline_misses: u64,
    /// `deadline_misses / ticks`.
    pub deadline_miss_ratio: f64,
    /// Periods no tick was scheduled in: a tick scheduled k periods after the one before it
    /// skipped k - 1 of them (after a stall, with `[run] overrun = "skip"`).
    #[serde(default)]
    pub skipped_periods: u64,
}

impl LatencyReport {
    /// Reads a latency.json.
    pub fn read(path: impl AsRef<Path>) -> Result<Self, EvalError> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(EvalError::io("read", path))?;
        serde_json::from_slice(&bytes).map_err(EvalError::json("parse", path))
    }

    /// Reads a latency.json if there is one (`Ok(None)` when the file does not exist).
    pub fn read_if_present(path: impl AsRef<Path>) -> Result<Option<Self>, EvalError> {
        match Self::read(path) {
            Err(EvalError::Io { source, .. }) if source.kind() == std::io::ErrorKind::NotFound => {
                Ok(None)
            }
            other => other.map(Some),
        }
    }
}

#[derive(Debug, Clone)]
struct Pacing {
    ticks: u64,
    period_ns: u64,
    late: Hist,
    early: u64,
    max_early_ns: u64,
    round: Hist,
    misses: u64,
    /// The previous tick's scheduled start, and the periods skipped so far.
    last_scheduled_ns: Option<u64>,
    skipped: u64,
}

/// Accumulates latency over a run: [`LatencyBuilder::observe`] every tick (recorded or not),
/// [`LatencyBuilder::observe_pacing`] every paced tick, then [`LatencyBuilder::finish`].
#[derive(Debug, Clone)]
pub struct LatencyBuilder {
    followers: Vec<String>,
    per: Vec<Vec<Hist>>,
    overall: Vec<Hist>,
    inverted: [u64; LatencyStage::ALL.len()],
    ticks: u64,
    ticks_with_stamps: u64,
    critical_ticks: u64,
    last_cmd: Vec<u64>,
    longest: Vec<[u64; LatencyStage::CHAIN.len()]>,
    pacing: Option<Pacing>,
    hosts: Option<Hosts>,
}

/// The hosts of a run whose followers are not all on the plant's host, and the ticks of the
/// current clock window (measured once the window's offsets are known).
#[derive(Debug, Clone)]
struct Hosts {
    plant: String,
    /// Remote host names, indexed as in `estimator`.
    names: Vec<String>,
    /// Per vehicle: its remote host's index, `None` on the plant's host.
    remote: Vec<Option<usize>>,
    estimator: OffsetEstimator,
    pending: Vec<Vec<Stamps>>,
    window_start: u64,
}

fn hists(digits: u8) -> Vec<Hist> {
    LatencyStage::ALL
        .iter()
        .map(|_| Hist::new(digits))
        .collect()
}

impl LatencyBuilder {
    /// A builder for vehicles named `followers` (in vehicle-index order).
    pub fn new(followers: Vec<String>) -> Self {
        let n = followers.len();
        Self {
            followers,
            per: (0..n).map(|_| hists(PER_FOLLOWER_DIGITS)).collect(),
            overall: hists(OVERALL_DIGITS),
            inverted: [0; LatencyStage::ALL.len()],
            ticks: 0,
            ticks_with_stamps: 0,
            critical_ticks: 0,
            last_cmd: vec![0; n],
            longest: vec![[0; LatencyStage::CHAIN.len()]; n],
            pacing: None,
            hosts: None,
        }
    }

    /// Says where the processes ran: the plant on `plant_host`, follower *i* (vehicle-index
    /// order) on `follower_hosts[i]`. Followers on another host get their stamps moved onto
    /// the plant's clock with the estimated offset of their host (see the module docs); when
    /// every follower is on the plant's host nothing changes and `clocks` stays null.
    pub fn with_hosts(mut self, plant_host: &str, follower_hosts: &[String]) -> Self {
        let mut names: Vec<String> = Vec::new();
        let remote: Vec<Option<usize>> = follower_hosts
            .iter()
            .map(|h| {
                (h != plant_host).then(|| {
                    names.iter().position(|n| n == h).unwrap_or_else(|| {
                        names.push(h.clone());
                        names.len() - 1
                    })
                })
            })
            .collect();
        if names.is_empty() {
            self.hosts = None;
            return self;
        }
        let mut estimator = OffsetEstimator::new(names.len());
        for (i, r) in remote.iter().enumerate() {
            if let (Some(h), Some(name)) = (r, self.followers.get(i)) {
                estimator.add_follower(*h, name);
            }
        }
        self.hosts = Some(Hosts {
            plant: plant_host.to_owned(),
            names,
            remote,
            estimator,
            pending: Vec::with_capacity(CLOCK_WINDOW_TICKS),
            window_start: 0,
        });
        self
    }

    fn grow(&mut self, n: usize) {
        while self.per.len() < n {
            let i = self.per.len();
            self.per.push(hists(PER_FOLLOWER_DIGITS));
            self.last_cmd.push(0);
            self.longest.push([0; LatencyStage::CHAIN.len()]);
            if self.followers.len() <= i {
                self.followers.push(format!("V{i}"));
            }
        }
    }

    /// Adds the stamps of one tick.
    pub fn observe(&mut self, tick: &TickRecord) {
        self.ticks += 1;
        self.grow(tick.vehicles.len());
        let Some(hosts) = self.hosts.as_mut() else {
            // One clock: measured at once, without a copy (the plant calls this every tick).
            self.measure(&tick.vehicles, |v| &v.stamps);
            return;
        };
        let stamps: Vec<Stamps> = tick.vehicles.iter().map(|v| v.stamps).collect();
        for (v, r) in stamps.iter().zip(&hosts.remote) {
            let sample = r.and_then(|_| {
                let at = |s: Stage| v[s as usize];
                OffsetSample::from_stamps(
                    at(Stage::StatePublished),
                    at(Stage::StateReceived),
                    at(Stage::CmdPublished),
                    at(Stage::CmdReceived),
                )
            });
            if let (Some(h), Some(sample)) = (r, sample) {
                hosts.estimator.add(*h, sample);
            }
        }
        hosts.pending.push(stamps);
        if hosts.pending.len() >= CLOCK_WINDOW_TICKS {
            self.close_window();
        }
    }

    /// Estimates the current window's offsets, moves its remote stamps onto the plant's clock
    /// and measures its ticks.
    fn close_window(&mut self) {
        let Some(hosts) = self.hosts.as_mut() else {
            return;
        };
        if hosts.pending.is_empty() {
            return;
        }
        let mut pending = std::mem::take(&mut hosts.pending);
        let first = hosts.window_start;
        hosts.window_start += pending.len() as u64;
        let offsets = hosts.estimator.close_window(first, pending.len() as u64);
        let remote = hosts.remote.clone();
        for tick in &mut pending {
            for (v, r) in tick.iter_mut().zip(&remote) {
                if let Some(offset) = r.and_then(|h| offsets[h]) {
                    for k in FOLLOWER_STAMPS {
                        if v[k] != 0 {
                            let moved = i128::from(v[k]) - i128::from(offset);
                            v[k] = u64::try_from(moved.max(1)).unwrap_or(u64::MAX);
                        }
                    }
                }
            }
            self.measure(tick, |v| v);
        }
        pending.clear();
        if let Some(hosts) = self.hosts.as_mut() {
            hosts.pending = pending;
        }
    }

    /// Records the stages of one tick's stamps (all on the plant's clock, or all on one host).
    fn measure<V>(&mut self, vehicles: &[V], stamps_of: fn(&V) -> &Stamps) {
        let stamps = || vehicles.iter().map(stamps_of);
        let mut any = false;
        let round = LatencyStage::ALL.len() - 1;
        for (i, v) in stamps().enumerate() {
            for (k, stage) in LatencyStage::ALL.iter().enumerate() {
                match stage.duration(v) {
                    None => {}
                    Some(Err(())) => self.inverted[k] += 1,
                    Some(Ok(ns)) => {
                        any = true;
                        self.per[i][k].record(ns);
                        if k != round {
                            self.overall[k].record(ns);
                        }
                    }
                }
            }
        }
        if any {
            self.ticks_with_stamps += 1;
        }
        // Overall round: latest barrier minus earliest state publication.
        let first = stamps()
            .map(|v| v[Stage::StatePublished as usize])
            .filter(|&s| s != 0)
            .min();
        let last = stamps()
            .map(|v| v[Stage::BarrierDone as usize])
            .max()
            .filter(|&s| s != 0);
        if let (Some(a), Some(b)) = (first, last) {
            if b >= a {
                self.overall[round].record(b - a);
            }
        }
        // Critical path: the follower whose command arrived last, and its longest stage.
        let last_cmd = stamps()
            .enumerate()
            .filter(|(_, v)| v[Stage::CmdReceived as usize] != 0)
            .max_by_key(|(_, v)| v[Stage::CmdReceived as usize]);
        if let Some((i, v)) = last_cmd {
            self.critical_ticks += 1;
            self.last_cmd[i] += 1;
            let longest = LatencyStage::CHAIN
                .iter()
                .enumerate()
                .filter_map(|(k, s)| s.duration(v).and_then(Result::ok).map(|d| (k, d)))
                .max_by_key(|&(_, d)| d);
            if let Some((k, _)) = longest {
                self.longest[i][k] += 1;
            }
        }
    }

    /// Adds one paced tick: when it was due (`scheduled_ns`) and started (`actual_ns`), how long
    /// its round took (`round_ns`), and the tick period (`period_ns`), all CLOCK_MONOTONIC ns.
    pub fn observe_pacing(
        &mut self,
        scheduled_ns: u64,
        actual_ns: u64,
        round_ns: u64,
        period_ns: u64,
    ) {
        let p = self.pacing.get_or_insert_with(|| Pacing {
            ticks: 0,
            period_ns,
            late: Hist::new(OVERALL_DIGITS),
            early: 0,
            max_early_ns: 0,
            round: Hist::new(OVERALL_DIGITS),
            misses: 0,
            last_scheduled_ns: None,
            skipped: 0,
        });
        p.ticks += 1;
        p.period_ns = period_ns;
        if let Some(last) = p.last_scheduled_ns.filter(|_| period_ns > 0) {
            let periods = (scheduled_ns.saturating_sub(last) + period_ns / 2) / period_ns;
            p.skipped += periods.saturating_sub(1);
        }
        p.last_scheduled_ns = Some(scheduled_ns);
        match actual_ns.checked_sub(scheduled_ns) {
            Some(late) => p.late.record(late),
            None => {
                p.early += 1;
                p.max_early_ns = p.max_early_ns.max(scheduled_ns - actual_ns);
            }
        }
        p.round.record(round_ns);
        if actual_ns.saturating_add(round_ns) > scheduled_ns.saturating_add(period_ns) {
            p.misses += 1;
        }
    }

    /// Ticks given to [`LatencyBuilder::observe`].
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// The content of latency.json (see the module docs for the layout).
    pub fn finish(&self) -> LatencyReport {
        if self.hosts.as_ref().is_some_and(|h| !h.pending.is_empty()) {
            let mut closed = self.clone();
            closed.close_window();
            return closed.finish();
        }
        let n = self.per.len().min(self.followers.len());
        let names = &self.followers[..n];
        let chain_map = |counts: &[u64; LatencyStage::CHAIN.len()]| {
            LatencyStage::CHAIN
                .iter()
                .zip(counts)
                .map(|(s, c)| (*s, *c))
                .collect::<BTreeMap<_, _>>()
        };
        let mut longest_total = [0u64; LatencyStage::CHAIN.len()];
        for counts in &self.longest[..n] {
            for (total, c) in longest_total.iter_mut().zip(counts) {
                *total += c;
            }
        }
        let pacing = self.pacing.as_ref().map(|p| PacingReport {
            ticks: p.ticks,
            period_us: p.period_ns as f64 / 1e3,
            start_late: p.late.stats(),
            start_late_histogram: p.late.log_bins(),
            early_starts: p.early,
            max_early_us: p.max_early_ns as f64 / 1e3,
            round: p.round.stats(),
            deadline_misses: p.misses,
            deadline_miss_ratio: if p.ticks == 0 {
                0.0
            } else {
                p.misses as f64 / p.ticks as f64
            },
            skipped_periods: p.skipped,
        });
        LatencyReport {
            unit: "us".into(),
            stages: LatencyStage::ALL.to_vec(),
            definitions: LatencyStage::ALL
                .iter()
                .map(|s| (*s, s.definition()))
                .collect(),
            ticks_observed: self.ticks,
            ticks_with_stamps: self.ticks_with_stamps,
            overall: stage_map(&self.overall),
            cdf: LatencyStage::ALL
                .iter()
                .zip(&self.overall)
                .map(|(s, h)| (*s, h.cdf()))
                .collect(),
            followers: names
                .iter()
                .zip(&self.per)
                .map(|(name, h)| (name.clone(), stage_map(h)))
                .collect(),
            follower_order: self.followers.clone(),
            inverted: LatencyStage::ALL
                .iter()
                .zip(self.inverted)
                .map(|(s, c)| (*s, c))
                .collect(),
            critical_path: CriticalPath {
                ticks: self.critical_ticks,
                last_cmd: names.iter().cloned().zip(self.last_cmd.clone()).collect(),
                longest_stage: chain_map(&longest_total),
                by_follower: names
                    .iter()
                    .zip(&self.longest)
                    .map(|(name, c)| (name.clone(), chain_map(c)))
                    .collect(),
            },
            clocks: self.hosts.as_ref().map(|h| self.clock_report(h)),
            pacing,
        }
    }

    fn clock_report(&self, hosts: &Hosts) -> ClockReport {
        ClockReport {
            plant_host: hosts.plant.clone(),
            window_ticks: CLOCK_WINDOW_TICKS as u64,
            hosts: hosts
                .names
                .iter()
                .cloned()
                .zip(hosts.estimator.report())
                .collect(),
            cross_host: self
                .followers
                .iter()
                .zip(&hosts.remote)
                .filter_map(|(name, r)| {
                    r.map(|h| {
                        let hops = CrossHostHops {
                            host: hosts.names[h].clone(),
                            stages: LatencyStage::CROSSES_CLOCKS.to_vec(),
                        };
                        (name.clone(), hops)
                    })
                })
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ptswarm_trace::record::VehicleRecord;

    #[test]
    fn hist_counts_the_batched_samples_as_if_recorded_at_once_works() {
        // Fewer samples than a batch, exactly one batch, and batches and a partial one.
        for n in [1, 7, BATCH, BATCH + 1, 3 * BATCH + 17] {
            let mut sut = Hist::new(PER_FOLLOWER_DIGITS);
            let mut direct = Histogram::<u64>::new(PER_FOLLOWER_DIGITS).unwrap();
            // Values from 1 us to about 40 ms, out of order.
            let values: Vec<u64> = (0..n as u64)
                .map(|i| 1_000 + (i * 7_919 % 211) * 190_000)
                .collect();
            for &v in &values {
                sut.record(v);
                add(&mut direct, v);
            }
            let got = sut.stats();
            assert_eq!(got.count, n as u64);
            for (q, p) in [(0.5, got.p50), (0.9, got.p90), (0.99, got.p99)] {
                let want = direct.value_at_quantile(q).clamp(sut.min, sut.max);
                assert_eq!(p, Some(want as f64 / 1e3), "n = {n}, q = {q}");
            }
            assert_eq!(got.max, Some(*values.iter().max().unwrap() as f64 / 1e3));
            let cdf_points: u64 = sut.log_bins().iter().map(|b| b.2).sum();
            assert_eq!(cdf_points, n as u64);
            assert!(!sut.cdf().is_empty());
        }
    }

    /// Stamps of a vehicle with the given stage durations (ns), starting at `t0`.
    fn stamped(t0: u64, d: [u64; STAGE_COUNT - 1]) -> VehicleRecord {
        let mut stamps = [0; STAGE_COUNT];
        stamps[0] = t0;
        for k in 1..STAGE_COUNT {
            stamps[k] = stamps[k - 1] + d[k - 1];
        }
        VehicleRecord {
            stamps,
            ..Default::default()
        }
    }

    fn names(n: usize) -> Vec<String> {
        (1..=n).map(|i| format!("F{i}")).collect()
    }

    #[test]
    fn latency_stage_durations_and_quantiles_works() {
        let mut sut = LatencyBuilder::new(names(2));
        for k in 0..1000u64 {
            let base = 1_000_000_000 + k * 1_000_000;
            // F1: outer takes k ns + 10 us; F2: everything 2 us, cmd hop 50 us (always last).
            let f1 = stamped(base, [3_000, 1_000, 4_000, 10_000 + k, 5_000, 2_000, 1_000]);
            let f2 = stamped(
                base + 500,
                [2_000, 2_000, 2_000, 2_000, 2_000, 50_000, 1_000],
            );
            sut.observe(&TickRecord {
                tick: k,
                vehicles: vec![f1, f2],
                ..Default::default()
            });
        }
        let j = serde_json::to_value(sut.finish()).unwrap();
        assert_eq!(j["unit"], "us");
        assert_eq!(j["ticks_with_stamps"], 1000);
        let f1_outer = &j["followers"]["F1"]["outer"];
        assert_eq!(f1_outer["count"], 1000);
        assert_eq!(f1_outer["min"], 10.0);
        assert_eq!(f1_outer["max"], 10.999);
        // Per-follower quantiles have 1 % resolution (PER_FOLLOWER_DIGITS); min, max and mean
        // are exact.
        let p50 = f1_outer["p50"].as_f64().unwrap();
        assert!((p50 - 10.5).abs() <= 0.011 * 10.5, "{p50}");
        let mean = f1_outer["mean"].as_f64().unwrap();
        assert!((mean - 10.4995).abs() < 1e-9, "{mean}");
        assert_eq!(j["followers"]["F1"]["state_hop"]["p99"], 3.0);
        assert_eq!(j["followers"]["F2"]["cmd_hop"]["p50"], 50.0);
        assert_eq!(j["overall"]["state_hop"]["count"], 2000);
        // follower total = share publish + share wait + outer + inner.
        let total = j["followers"]["F2"]["follower_total"]["max"]
            .as_f64()
            .unwrap();
        assert_eq!(total, 8.0);
        // Overall round: one per tick, latest barrier minus earliest state publication.
        assert_eq!(j["overall"]["round"]["count"], 1000);
        assert_eq!(j["overall"]["round"]["min"], 61.5);
        assert_eq!(j["critical_path"]["last_cmd"]["F2"], 1000);
        assert_eq!(j["critical_path"]["longest_stage"]["cmd_hop"], 1000);
        assert_eq!(j["critical_path"]["by_follower"]["F1"]["outer"], 0);
        assert!(j["pacing"].is_null());
        let cdf = j["cdf"]["outer"].as_array().unwrap();
        assert!(cdf.len() > 5);
        assert_eq!(cdf.last().unwrap()[1], 1.0);
        assert_eq!(cdf.last().unwrap()[0], 10.999);
    }

    #[test]
    fn latency_skips_zero_and_inverted_stamps_works() {
        let mut sut = LatencyBuilder::new(names(1));
        sut.observe(&TickRecord {
            vehicles: vec![VehicleRecord::default()],
            ..Default::default()
        });
        let mut v = stamped(1000, [1, 1, 1, 1, 1, 1, 1]);
        v.stamps[Stage::OuterDone as usize] = 1; // before SharesReceived
        sut.observe(&TickRecord {
            vehicles: vec![v],
            ..Default::default()
        });
        let j = serde_json::to_value(sut.finish()).unwrap();
        assert_eq!(j["ticks_observed"], 2);
        assert_eq!(j["ticks_with_stamps"], 1);
        assert_eq!(j["inverted"]["outer"], 1);
        assert_eq!(j["followers"]["F1"]["outer"]["count"], 0);
        assert!(j["followers"]["F1"]["outer"]["p50"].is_null());
        assert_eq!(j["followers"]["F1"]["state_hop"]["count"], 1);
    }

    #[test]
    fn latency_pacing_counts_jitter_and_misses_works() {
        let mut sut = LatencyBuilder::new(names(1));
        let period = 1_000_000;
        for k in 0..100u64 {
            let scheduled = 10_000_000 + k * period;
            let late = if k == 50 { 0 } else { 20_000 + k };
            let actual = if k == 99 {
                scheduled - 5_000
            } else {
                scheduled + late
            };
            let round = if k % 10 == 0 { 1_200_000 } else { 300_000 };
            sut.observe_pacing(scheduled, actual, round, period);
        }
        let j = serde_json::to_value(sut.finish()).unwrap();
        let p = &j["pacing"];
        assert_eq!(p["ticks"], 100);
        assert_eq!(p["period_us"], 1000.0);
        assert_eq!(p["early_starts"], 1);
        assert_eq!(p["max_early_us"], 5.0);
        assert_eq!(p["start_late"]["count"], 99);
        assert_eq!(p["start_late"]["min"], 0.0);
        assert_eq!(p["deadline_misses"], 10);
        assert_eq!(
            p["skipped_periods"], 0,
            "every tick a period after the one before"
        );
        assert_eq!(p["round"]["max"], 1200.0);
        let bins = p["start_late_histogram"].as_array().unwrap();
        let counted: u64 = bins.iter().map(|b| b[2].as_u64().unwrap()).sum();
        assert_eq!(counted, 99);
    }

    #[test]
    fn latency_pacing_counts_the_periods_a_stall_skipped_works() {
        let mut sut = LatencyBuilder::new(names(1));
        let period = 1_000_000;
        // Ticks 0-9 on schedule; tick 10's round stalls 3.6 periods; tick 11 is scheduled at
        // the start of the period it starts in (3 periods skipped), the rest a period apart.
        let mut scheduled = 5_000_000;
        for k in 0..20u64 {
            if k == 11 {
                scheduled += 3 * period;
            }
            let round = if k == 10 { 3_600_000 } else { 200_000 };
            let late = if k == 11 { 600_000 } else { 10_000 };
            sut.observe_pacing(scheduled, scheduled + late, round, period);
            scheduled += period;
        }
        let p = sut.finish().pacing.unwrap();
        assert_eq!(p.skipped_periods, 3);
        assert_eq!(p.deadline_misses, 1, "the stalled tick only");
        assert_eq!(p.ticks, 20);
    }

    #[test]
    fn latency_json_reads_back_into_the_typed_report_works() {
        let mut sut = LatencyBuilder::new(names(2));
        for k in 0..50u64 {
            let base = 1_000_000 + k * 1_000_000;
            sut.observe(&TickRecord {
                tick: k,
                vehicles: vec![
                    stamped(base, [1_000, 2_000, 3_000, 4_000, 5_000, 6_000, 7_000]),
                    stamped(
                        base + 10,
                        [7_000, 6_000, 5_000, 4_000, 3_000, 2_000, 1_000 + k],
                    ),
                ],
                ..Default::default()
            });
            sut.observe_pacing(k * 1_000, k * 1_000 + 5 * k, 900, 1_000);
        }
        let report = sut.finish();
        let text = serde_json::to_string_pretty(&report).unwrap();
        let back: LatencyReport = serde_json::from_str(&text).unwrap();
        assert_eq!(back, report);
        assert_eq!(back.stages, LatencyStage::ALL);
        assert_eq!(back.overall[&LatencyStage::Outer].count, 100);
        assert_eq!(back.followers["F2"][&LatencyStage::StateHop].p50, Some(7.0));
        let pacing = back.pacing.as_ref().unwrap();
        assert_eq!(pacing.ticks, 50);
        assert!(pacing.deadline_misses > 0);
        // The stage names of latency.json are LatencyStage::name.
        let json: serde_json::Value = serde_json::from_str(&text).unwrap();
        for s in LatencyStage::ALL {
            assert!(json["overall"].get(s.name()).is_some(), "{}", s.name());
        }
    }

    /// `v` with its follower stamps moved by `offset_ns` (another host's clock).
    fn on_clock(mut v: VehicleRecord, offset_ns: u64) -> VehicleRecord {
        for k in FOLLOWER_STAMPS {
            v.stamps[k] += offset_ns;
        }
        v
    }

    #[test]
    fn latency_cross_host_hops_are_measured_with_the_estimated_offset_works() {
        // F1 on the plant's host "a"; F2 on host "b", whose clock is 3 h + 250 us ahead. F2's
        // state hop takes 40 us and its command hop 20 us, except on every 100th tick where both
        // take 12 us (the best samples).
        let ahead = 3 * 3_600_000_000_000 + 250_000;
        let hosts = ["a".to_string(), "b".to_string()];
        let mut sut = LatencyBuilder::new(names(2)).with_hosts("a", &hosts);
        let ticks = 2 * CLOCK_WINDOW_TICKS as u64 + 300;
        for k in 0..ticks {
            let base = 1_000_000_000 + k * 1_000_000;
            let (up, down) = if k % 100 == 0 {
                (12_000, 12_000)
            } else {
                (40_000, 20_000)
            };
            let f1 = stamped(base, [5_000, 1_000, 2_000, 3_000, 4_000, 6_000, 1_000]);
            let f2 = stamped(base, [up, 1_000, 2_000, 3_000, 4_000, down, 1_000]);
            sut.observe(&TickRecord {
                tick: k,
                vehicles: vec![f1, on_clock(f2, ahead)],
                ..Default::default()
            });
        }
        let report = sut.finish();
        let clocks = report.clocks.as_ref().expect("F2 is on another host");
        assert_eq!(clocks.plant_host, "a");
        assert_eq!(clocks.cross_host.len(), 1);
        assert_eq!(clocks.cross_host["F2"].host, "b");
        assert_eq!(clocks.cross_host["F2"].stages, LatencyStage::CROSSES_CLOCKS);
        let b = &clocks.hosts["b"];
        assert_eq!(b.followers, ["F2"]);
        assert_eq!(b.samples, ticks);
        assert_eq!(b.windows.len(), 3);
        assert_eq!(b.windows[2].ticks, 300);
        let (offset, uncertainty) = (b.offset_us.unwrap(), b.uncertainty_us.unwrap());
        assert_eq!(uncertainty, 12.0);
        assert!(
            (offset - ahead as f64 / 1e3).abs() <= uncertainty,
            "{offset}"
        );
        // The best samples are symmetric: the estimate is exact and so are the hops.
        assert_eq!(offset, ahead as f64 / 1e3);
        let f2 = &report.followers["F2"];
        assert_eq!(f2[&LatencyStage::StateHop].p50, Some(40.0));
        assert_eq!(f2[&LatencyStage::StateHop].min, Some(12.0));
        assert_eq!(f2[&LatencyStage::CmdHop].p50, Some(20.0));
        assert_eq!(f2[&LatencyStage::Outer].p50, Some(3.0));
        assert_eq!(
            report.followers["F1"][&LatencyStage::StateHop].p50,
            Some(5.0)
        );
        assert_eq!(report.inverted[&LatencyStage::StateHop], 0);
        assert_eq!(report.critical_path.ticks, ticks);
        // Without the hosts, the same stamps give hops hours long (or inverted).
        let mut raw = LatencyBuilder::new(names(2));
        raw.observe(&TickRecord {
            vehicles: vec![
                stamped(1_000, [1; 7]),
                on_clock(stamped(1_000, [1; 7]), ahead),
            ],
            ..Default::default()
        });
        let raw = raw.finish();
        assert!(raw.clocks.is_none());
        assert_eq!(raw.inverted[&LatencyStage::CmdHop], 1);
    }

    #[test]
    fn latency_hosts_on_one_clock_estimate_an_offset_within_its_uncertainty_of_zero_works() {
        let hosts = ["a".to_string(), "a".to_string(), "b".to_string()];
        let mut sut = LatencyBuilder::new(names(3)).with_hosts("a", &hosts);
        for k in 0..500u64 {
            let base = 1_000_000 + k * 1_000_000;
            let hop = 15_000 + (k * 7919) % 30_000;
            let back = 10_000 + (k * 104_729) % 25_000;
            let v = |up, down| stamped(base, [up, 800, 900, 700, 600, down, 500]);
            sut.observe(&TickRecord {
                tick: k,
                vehicles: vec![v(2_000, 2_000), v(2_000, 3_000), v(hop, back)],
                ..Default::default()
            });
        }
        let report = sut.finish();
        let clocks = report.clocks.unwrap();
        assert_eq!(clocks.hosts.keys().collect::<Vec<_>>(), ["b"]);
        let b = &clocks.hosts["b"];
        assert!(
            b.offset_us.unwrap().abs() <= b.uncertainty_us.unwrap(),
            "{b:?}"
        );
        assert_eq!(clocks.cross_host.keys().collect::<Vec<_>>(), ["F3"]);
        // All on the plant's host: no clocks section.
        let local = vec!["a".to_string(); 3];
        let sut = LatencyBuilder::new(names(3)).with_hosts("a", &local);
        assert!(sut.finish().clocks.is_none());
    }
}
