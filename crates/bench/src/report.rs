//! What a benchmark measured ([`BenchReport`]), the targets computed from it ([`Target`]), and
//! its files: `bench.json` (this module's types, serialised), `bench.md` and the plots.
//!
//! Every duration is in microseconds.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::{io_err, transports, BenchError, BenchOptions, DEFAULT_WAIT, WAITS};

/// Order statistics of one distribution, µs.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Stats {
    /// Samples.
    pub count: u64,
    /// Mean.
    pub mean_us: f64,
    /// Median.
    pub p50_us: f64,
    /// 90th percentile.
    pub p90_us: f64,
    /// 99th percentile.
    pub p99_us: f64,
    /// Largest.
    pub max_us: f64,
}

/// (a) One raw two-process ping-pong.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PingPongFigures {
    /// `iceoryx2` or `uds`.
    pub transport: String,
    /// Wait strategy of both sides.
    pub wait: String,
    /// Round-trip times.
    pub rtt: Stats,
    /// Fastest round trip.
    pub min_us: f64,
}

impl PingPongFigures {
    /// Figures of round trips given in ns.
    pub fn from_rtts(transport: &str, wait: &str, rtts_ns: &[u64]) -> Self {
        let mut sorted = rtts_ns.to_vec();
        sorted.sort_unstable();
        let us = |ns: u64| ns as f64 / 1e3;
        let rank = |p: f64| {
            if sorted.is_empty() {
                return 0.0;
            }
            let r = ((p / 100.0) * sorted.len() as f64).ceil() as usize;
            us(sorted[r.clamp(1, sorted.len()) - 1])
        };
        let mean = if sorted.is_empty() {
            0.0
        } else {
            sorted.iter().map(|v| *v as f64).sum::<f64>() / sorted.len() as f64 / 1e3
        };
        Self {
            transport: transport.into(),
            wait: wait.into(),
            rtt: Stats {
                count: sorted.len() as u64,
                mean_us: mean,
                p50_us: rank(50.0),
                p90_us: rank(90.0),
                p99_us: rank(99.0),
                max_us: sorted.last().map_or(0.0, |v| us(*v)),
            },
            min_us: sorted.first().map_or(0.0, |v| us(*v)),
        }
    }
}

/// (e) One event-only two-process ping-pong (the wake-up hop alone, both sides asleep until
/// notified).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EventPingPongFigures {
    /// `ipc-event` (iceoryx2 `ipc::Service` event), `sem-event` (iceoryx2-cal
    /// `SemaphoreShmCountingBitSet`) or `futex-table` (the transport's futex wake-up table).
    pub kind: String,
    /// `/dev/cpu_dma_latency`: `off`, `held at 0` or `not permitted (...)`.
    pub dma_latency: String,
    /// Round-trip times.
    pub rtt: Stats,
    /// Fastest round trip.
    pub min_us: f64,
}

/// (e) One run of a lever: which lever, its setting, the figures.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LeverRow<T> {
    /// `baseline`, `cpu affinity`, `no cpu affinity`, `adaptive wait` or `SCHED_OTHER`.
    pub lever: String,
    /// The `ptswarm launch` options of the run.
    pub setting: String,
    /// What it measured.
    pub figures: T,
}

/// (e) The levers of issue 12, measured back to back.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct LeverFigures {
    /// The wake-up hop alone: ipc event vs semaphore event, without and with the dma latency.
    pub event_pingpong: Vec<EventPingPongFigures>,
    /// Lock-step, paper scenario and a large tree, the default wait (`auto`) unpinned
    /// (`--no-pin`), pinned (`--pin`), as `launch` runs it, and `--wait hybrid`.
    pub lockstep: Vec<LeverRow<LockstepRun>>,
    /// Paced 1 kHz, paper scenario: default (`auto`, pinned), unpinned, `--wait hybrid`,
    /// SCHED_OTHER.
    pub paced: Vec<LeverRow<PacedFigures>>,
}

/// (b), (c) One lock-step `ptswarm launch` run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LockstepRun {
    /// Name of the run (its directory under `runs/`).
    pub name: String,
    /// Its run id (`--run-id`).
    pub run_id: String,
    /// `iceoryx2`, `uds`, `zenoh` or `routed` (`launch --host` on each test host).
    pub transport: String,
    /// Wait strategy of every process.
    pub wait: String,
    /// Followers.
    pub n_followers: usize,
    /// Simulated seconds.
    pub duration_s: f64,
    /// Ticks integrated.
    pub ticks: u64,
    /// Wall time of the plant, start-up (every process up, tick 0) included (`summary.json`
    /// `wall_time_s`).
    pub wall_time_s: f64,
    /// Ticks per wall second once running: over the ticks after tick 0 (`summary.json`
    /// `cpu.ticks_per_s`, end of tick 0 to end of the last tick), or over `wall_time_s` when
    /// the plant did not report it.
    pub ticks_per_s: f64,
    /// Simulated seconds per wall second, at `ticks_per_s`.
    pub real_time_factor: f64,
    /// The lock-step round (state published → barrier complete), one sample per tick.
    pub round: Stats,
    /// Every stage of latency.json (overall).
    pub stages: BTreeMap<String, Stats>,
    /// CDF points `[µs, fraction]` per stage (for the plots; not in bench.json).
    #[serde(skip)]
    pub cdf: BTreeMap<String, Vec<[f64; 2]>>,
    /// CPU time of every process of the run per tick, from the end of tick 0 (`summary.json`
    /// `cpu.per_tick_us`); `None` when the plant did not report it.
    pub cpu_per_tick_us: Option<f64>,
    /// CPU time over wall time of the same interval: cores kept busy.
    pub cpu_cores: Option<f64>,
    /// `summary.json` `trace_digest` (the same for every transport and placement of a
    /// scenario and duration); `None` when the run did not report it.
    pub trace_digest: Option<String>,
    /// The ticks per second of every run of this configuration, in run order
    /// ([`BenchOptions::repeat`](crate::BenchOptions::repeat)); this row is the run of their
    /// median. One value when the configuration ran once; empty for rows never repeated.
    pub repeats: Vec<f64>,
    /// The run directory.
    pub dir: PathBuf,
}

/// (f) One lock-step run of the multihost part.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MultihostRun {
    /// `paper` (the benchmark's scenario) or `tree` (the generated tree).
    pub scenario: String,
    /// `one host, iceoryx2`, `one host, zenoh` (`--transport zenoh`: every edge over Zenoh) or
    /// `two hosts` (`launch --host` on each test host: iceoryx2 inside a host, Zenoh between).
    pub setup: String,
    /// Followers on the second test host (0 on one host).
    pub remote_followers: usize,
    /// Whether the trace digest equals that of the one-host iceoryx2 run of the same scenario
    /// and duration (`true` for that run itself); `None` when a digest is missing.
    pub digest_matches: Option<bool>,
    /// What it measured (transport `routed` on two hosts).
    pub figures: LockstepRun,
}

impl MultihostRun {
    /// The row of `figures`, its digest compared with `reference`.
    pub fn new(
        scenario: &str,
        setup: &str,
        remote_followers: usize,
        figures: LockstepRun,
        reference: Option<&str>,
    ) -> Self {
        Self {
            scenario: scenario.into(),
            setup: setup.into(),
            remote_followers,
            digest_matches: figures
                .trace_digest
                .as_deref()
                .zip(reference)
                .map(|(d, r)| d == r),
            figures,
        }
    }
}

/// (f) Several hosts (issue 11), measured in one run.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct MultihostFigures {
    /// Why the rows over two test hosts were not measured (not root, no network namespaces:
    /// the message of `scripts/lib/testhosts.sh up`); `None` when they were.
    pub skipped: Option<String>,
    /// The rows whose run failed (what, how, where its log is); the others were measured.
    pub failed: Vec<String>,
    /// Raw round trip between the two test hosts: `tcp` (std::net, `TCP_NODELAY`) and `zenoh`
    /// (the Zenoh backend's session, publishers and wake-up).
    pub rtt: Vec<PingPongFigures>,
    /// The lock-step rounds: the paper scenario on one host (iceoryx2, all-Zenoh) and over two
    /// hosts with 0, 2 and 4 followers on the second; the tree on one host and split.
    pub runs: Vec<MultihostRun>,
    /// The paper scenario paced at 1 kHz over the two hosts with
    /// [`PACED_REMOTE`](crate::multihost::PACED_REMOTE) followers on the second (what
    /// `launch` gives it: wait `auto`, its scheduling); `None` when not measured.
    pub paced: Option<PacedFigures>,
}

impl MultihostFigures {
    /// The paper-scenario run of `setup` with `remote` followers on the second host.
    pub fn paper(&self, setup: &str, remote: usize) -> Option<&MultihostRun> {
        self.runs
            .iter()
            .find(|r| r.scenario == "paper" && r.setup == setup && r.remote_followers == remote)
    }

    /// The raw round trip over `transport` between the test hosts.
    pub fn rtt(&self, transport: &str) -> Option<&PingPongFigures> {
        self.rtt.iter().find(|p| p.transport == transport)
    }
}

/// (c) One point of the scaling curve.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScalingPoint {
    /// Followers.
    pub n: usize,
    /// The wait strategy the run used (the default, resolved).
    pub wait: String,
    /// Round p50.
    pub round_p50_us: f64,
    /// Round p99.
    pub round_p99_us: f64,
    /// Round p50 / N.
    pub per_follower_us: f64,
    /// Ticks per wall second.
    pub ticks_per_s: f64,
    /// Ticks integrated.
    pub ticks: u64,
    /// CPU time of every process per tick.
    pub cpu_per_tick_us: Option<f64>,
    /// The ticks per second of every run of this N ([`LockstepRun::repeats`]).
    pub repeats: Vec<f64>,
}

impl ScalingPoint {
    /// The point of a run with `n` followers.
    pub fn from_run(n: usize, run: &LockstepRun) -> Self {
        Self {
            n,
            wait: run.wait.clone(),
            round_p50_us: run.round.p50_us,
            round_p99_us: run.round.p99_us,
            per_follower_us: run.round.p50_us / n.max(1) as f64,
            ticks_per_s: run.ticks_per_s,
            ticks: run.ticks,
            cpu_per_tick_us: run.cpu_per_tick_us,
            repeats: run.repeats.clone(),
        }
    }
}

/// (d) A paced run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PacedFigures {
    /// Name of the run (its directory under `runs/`).
    pub name: String,
    /// Wait strategy of every process.
    pub wait: String,
    /// Followers.
    pub n_followers: usize,
    /// `/dev/cpu_dma_latency` as the plant reported it: `held`, `off` or `not permitted: ..`.
    pub dma_latency: String,
    /// CPU time of every process per tick (from the end of tick 0).
    pub cpu_per_tick_us: Option<f64>,
    /// CPU time over wall time: cores kept busy.
    pub cpu_cores: Option<f64>,
    /// CPU time the VM's host stole during the run, every CPU (`summary.json`
    /// `cpu.host_steal_ms`): misses no code of the run causes; `None` where unknown.
    pub host_steal_ms: Option<u64>,
    /// Deadline misses in % of the paced ticks.
    pub miss_pct: f64,
    /// Rate, Hz.
    pub rate_hz: f64,
    /// Simulated seconds.
    pub duration_s: f64,
    /// Paced ticks.
    pub ticks: u64,
    /// Tick-start lateness (actual − scheduled) of the ticks that did not start early.
    pub start_late: Stats,
    /// Ticks that started early.
    pub early_starts: u64,
    /// The round of each paced tick.
    pub round: Stats,
    /// Rounds that ended after the next tick was due.
    pub deadline_misses: u64,
    /// Periods with no tick of their own: skipped after stalls (`latency.json`
    /// `pacing.skipped_periods`).
    pub skipped_periods: u64,
    /// The plant's overrun policy (`summary.json` `overrun`: `skip` or `catch-up`).
    pub overrun: String,
    /// Scheduling policy the swarm ran under (`summary.json` `scheduling`: `SCHED_OTHER` or
    /// `SCHED_FIFO <prio>`, with a note when a priority was not permitted).
    pub sched: String,
    /// The round p99 (µs) of every run of this configuration, in run order
    /// ([`BenchOptions::repeat`](crate::BenchOptions::repeat)); this row is the run of their
    /// median. One value when the configuration ran once; empty for rows never repeated.
    pub repeats: Vec<f64>,
    /// The run directory.
    pub dir: PathBuf,
}

/// (d) cyclictest's figures.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CyclictestFigures {
    /// The command that ran.
    pub command: String,
    /// Interval, µs.
    pub interval_us: u64,
    /// Loops asked for.
    pub loops: u64,
    /// Samples in the histogram (with overflows).
    pub samples: u64,
    /// Smallest wake-up latency.
    pub min_us: f64,
    /// Mean wake-up latency.
    pub mean_us: f64,
    /// Median (1 µs histogram buckets).
    pub p50_us: f64,
    /// 99th percentile.
    pub p99_us: f64,
    /// Largest.
    pub max_us: f64,
    /// Samples beyond the histogram.
    pub overflows: u64,
    /// Wake-ups later than 1 ms (the buckets above 1000 µs and the overflows).
    pub over_1ms: u64,
    /// Scheduling policy asked for (`SCHED_OTHER` or `SCHED_FIFO <prio>`).
    pub sched: String,
}

/// (d) Paced jitter next to cyclictest.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct JitterFigures {
    /// The paced paper scenario with the defaults of a paced run ([`crate::DEFAULT_WAIT`],
    /// `/dev/cpu_dma_latency` held at 0).
    pub paced: Option<PacedFigures>,
    /// cyclictest at the same interval (holding `/dev/cpu_dma_latency` at 0, its default);
    /// `None` when it is not installed.
    pub cyclictest: Option<CyclictestFigures>,
    /// The levers, back to back with `paced`: the paper scenario paced with every other wait
    /// strategy, and with the default one without `/dev/cpu_dma_latency`.
    pub variants: Vec<PacedFigures>,
    /// cyclictest without `/dev/cpu_dma_latency` (`--laptop`), next to the variant without it.
    pub cyclictest_no_dma: Option<CyclictestFigures>,
    /// A generated tree of [`crate::Sizes::paced_64_n`] followers paced at the same rate
    /// (`jitter.paced_64`).
    pub paced_64: Option<PacedFigures>,
    /// cyclictest for as long as `paced_64` (its wake-ups later than 1 ms are the stretch goal).
    pub cyclictest_64: Option<CyclictestFigures>,
    /// `"cyclictest not installed"` when it is not.
    pub note: Option<String>,
}

/// One goal of issue 12 or 11: a figure (or ratio) of this run against a threshold.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Target {
    /// Short name.
    pub name: String,
    /// What is measured (or divided by what).
    pub definition: String,
    /// The figure measured; `None` when a figure is missing (part not run, tool not installed).
    pub value: Option<f64>,
    /// Unit of `value` and `threshold` (`us`, `%`, `x`, `ticks/s`, ...).
    pub unit: String,
    /// `<=` or `>=`.
    pub comparison: String,
    /// The threshold.
    pub threshold: f64,
    /// Whether the figure meets the threshold; `None` when it could not be computed.
    pub met: Option<bool>,
    /// Why a figure is missing, or what it is made of.
    pub note: String,
}

impl Target {
    fn new(
        name: &str,
        definition: &str,
        value: Option<f64>,
        unit: &str,
        comparison: &str,
        threshold: f64,
        note: String,
    ) -> Self {
        let value = value.filter(|r| r.is_finite());
        let met = value.map(|r| match comparison {
            "<=" => r <= threshold,
            "<" => r < threshold,
            _ => r >= threshold,
        });
        Self {
            name: name.into(),
            definition: definition.into(),
            value,
            unit: unit.into(),
            comparison: comparison.into(),
            threshold,
            met,
            note,
        }
    }

    /// `met`, `not met` or `n/a`.
    pub fn verdict(&self) -> &'static str {
        match self.met {
            Some(true) => "met",
            Some(false) => "not met",
            None => "n/a",
        }
    }
}

/// Where and on what the benchmark ran.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Host {
    /// Online CPUs.
    pub cpus: usize,
    /// `uname -sr`.
    pub kernel: String,
    /// Quick mode.
    pub quick: bool,
    /// The scenario file of (b) and (d).
    pub scenario: PathBuf,
    /// Unix seconds when the benchmark started.
    pub unix_time_s: u64,
    /// `/proc/loadavg` when the benchmark started (other work on the host skews every figure).
    pub loadavg_start: String,
    /// `/proc/loadavg` when the report was written.
    pub loadavg_end: String,
    /// Runs of each lock-step and paced configuration of (b), (c) and (d)
    /// ([`BenchOptions::repeat`](crate::BenchOptions::repeat)).
    pub repeat: usize,
    /// Where the hot functions of `build/hot-symbols.txt` lie in this binary (`None`: it
    /// could not be read).
    pub hot_code: Option<crate::hotcode::HotCode>,
}

/// `x` with `digits` decimals, followed by the range of `repeats` when the configuration ran
/// more than once (`17301 (15022-23472)`): the row is the run of their median.
fn with_range(x: f64, repeats: &[f64], digits: usize) -> String {
    let (lo, hi) = repeats
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(*v), hi.max(*v))
        });
    if repeats.len() > 1 {
        format!("{x:.digits$} ({lo:.digits$}-{hi:.digits$})")
    } else {
        format!("{x:.digits$}")
    }
}

/// `x` with `digits` decimals, or `-`.
fn opt(x: Option<f64>, digits: usize) -> String {
    x.map_or("-".into(), |v| format!("{v:.digits$}"))
}

/// A markdown table of raw round trips (transport, wait, order statistics).
fn ping_table(m: &mut String, rows: &[PingPongFigures]) {
    let _ = writeln!(
        m,
        "| transport | wait | p50 | p90 | p99 | max | samples |\n|---|---|---:|---:|---:|---:|---:|"
    );
    for p in rows {
        let r = &p.rtt;
        let _ = writeln!(
            m,
            "| {} | {} | {:.2} | {:.2} | {:.2} | {:.1} | {} |",
            p.transport, p.wait, r.p50_us, r.p90_us, r.p99_us, r.max_us, r.count
        );
    }
    let _ = writeln!(m);
}

/// `/proc/loadavg`, trimmed.
fn loadavg() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map_or_else(|_| "unknown".into(), |s| s.trim().to_string())
}

/// Everything one benchmark run measured; serialised as `bench.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BenchReport {
    /// Where and how.
    pub host: Host,
    /// (a) raw ping-pong, per transport and wait strategy.
    pub pingpong: Vec<PingPongFigures>,
    /// (b) the paper scenario in lock-step, per transport and wait strategy.
    pub lockstep: Vec<LockstepRun>,
    /// (c) scaling with N (iceoryx2, default wait).
    pub scaling: Vec<ScalingPoint>,
    /// (c) the largest N of the scaling part over every transport and wait strategy of
    /// [`crate::SCALING_WAITS`] (iceoryx2 vs UDS at N = 64).
    pub scaling_waits: Vec<LockstepRun>,
    /// One follower's controller step, µs: the loop of the criterion bench
    /// `follower_controller_step_30s` (`cargo bench -p ptswarm-control --bench follower`: the
    /// fixture restarted every 30 s of simulated time) timed in this process, median of
    /// batches; with [`BenchOptions::repeat`](crate::BenchOptions::repeat), the median of
    /// one such figure per round of (b).
    pub controller_step_us: Option<f64>,
    /// Every figure [`controller_step_us`](Self::controller_step_us) is the median of, in run
    /// order.
    pub controller_step_repeats: Vec<f64>,
    /// (d) paced jitter and cyclictest.
    pub jitter: JitterFigures,
    /// (e) the levers, back to back.
    pub levers: LeverFigures,
    /// (f) several hosts.
    pub multihost: MultihostFigures,
    /// The targets, as ratios of the figures above.
    pub targets: Vec<Target>,
    /// `bench.md` (not in bench.json).
    #[serde(skip)]
    pub markdown: String,
    /// Files written (not in bench.json).
    #[serde(skip)]
    pub files: Vec<PathBuf>,
}

fn kernel() -> String {
    // SAFETY: an all-zero utsname is valid for uname(2) to fill.
    let mut u: libc::utsname = unsafe { core::mem::zeroed() };
    // SAFETY: uname(2) with a valid out-pointer.
    if unsafe { libc::uname(&mut u) } != 0 {
        return "unknown".into();
    }
    let field = |f: &[libc::c_char]| {
        let bytes: Vec<u8> = f
            .iter()
            .take_while(|c| **c != 0)
            .map(|c| *c as u8)
            .collect();
        String::from_utf8_lossy(&bytes).into_owned()
    };
    format!("{} {}", field(&u.sysname), field(&u.release))
}

impl BenchReport {
    /// An empty report for `opts`.
    pub fn new(opts: &BenchOptions) -> Self {
        Self {
            host: Host {
                cpus: std::thread::available_parallelism().map_or(1, |n| n.get()),
                kernel: kernel(),
                quick: opts.quick,
                scenario: opts.topology.clone(),
                unix_time_s: std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map_or(0, |d| d.as_secs()),
                loadavg_start: loadavg(),
                loadavg_end: String::new(),
                repeat: opts.repeat.max(1),
                hot_code: crate::hotcode::of_this_binary(),
            },
            pingpong: Vec::new(),
            lockstep: Vec::new(),
            scaling: Vec::new(),
            scaling_waits: Vec::new(),
            controller_step_us: None,
            controller_step_repeats: Vec::new(),
            jitter: JitterFigures::default(),
            levers: LeverFigures::default(),
            multihost: MultihostFigures::default(),
            targets: Vec::new(),
            markdown: String::new(),
            files: Vec::new(),
        }
    }

    /// The ping-pong of `transport` with `wait`.
    pub fn ping(&self, transport: &str, wait: &str) -> Option<&PingPongFigures> {
        self.pingpong
            .iter()
            .find(|p| p.transport == transport && p.wait == wait)
    }

    /// The paper lock-step run of `transport` with `wait`.
    pub fn run(&self, transport: &str, wait: &str) -> Option<&LockstepRun> {
        self.lockstep
            .iter()
            .find(|r| r.transport == transport && r.wait == wait)
    }

    /// The wait `launch` runs the paper scenario with in lock-step by default
    /// ([`crate::DEFAULT_WAIT`] resolved for its followers, 4 when it did not run).
    pub fn default_lockstep_wait(&self) -> String {
        let n = self.lockstep.first().map_or(4, |r| r.n_followers);
        crate::resolved_wait(DEFAULT_WAIT, n, None, false)
    }

    /// The waits of the scaling points, each once, in order (e.g. `yield`).
    fn scaling_waits_named(&self) -> String {
        let mut names: Vec<&str> = Vec::new();
        for p in &self.scaling {
            if !names.contains(&p.wait.as_str()) {
                names.push(&p.wait);
            }
        }
        names.join(", ")
    }

    /// The fastest run (round p50) of `transport` among `runs`.
    fn best<'r>(runs: &'r [LockstepRun], transport: &str) -> Option<&'r LockstepRun> {
        runs.iter()
            .filter(|r| r.transport == transport)
            .min_by(|a, b| a.round.p50_us.total_cmp(&b.round.p50_us))
    }

    /// Computes the goals of issue 12, then those of issue 11, from the figures measured.
    pub fn compute_targets(&mut self) {
        let w = self.default_lockstep_wait();
        let w = w.as_str();
        let not_run = |what: &str| format!("{what} not run");
        let mut t = Vec::new();
        let paced = self.jitter.paced.as_ref();
        let cyc = self.jitter.cyclictest.as_ref();
        let paced_note = |p: Option<&PacedFigures>, what: &str| {
            match p {
            Some(p) => format!(
                "N={}, wait {}, dma latency {}, overrun {}, {} ticks: round p50 {:.1} / p99 {:.1} us, {} misses, {} periods skipped",
                p.n_followers,
                p.wait,
                p.dma_latency,
                p.overrun,
                p.ticks,
                p.round.p50_us,
                p.round.p99_us,
                p.deadline_misses,
                p.skipped_periods
            ),
            None => not_run(what),
        }
        };
        // 1. Paced 1 kHz, paper scenario.
        t.push(Target::new(
            "paced N=4 round p99",
            "paced paper scenario: round p99",
            paced.map(|p| p.round.p99_us),
            "us",
            "<=",
            100.0,
            paced_note(paced, "jitter part"),
        ));
        t.push(Target::new(
            "paced lateness vs cyclictest",
            "paced paper scenario tick-start lateness p99 / cyclictest p99 (same run, same policy)",
            paced
                .zip(cyc)
                .map(|(p, c)| p.start_late.p99_us / c.p99_us.max(1.0)),
            "x",
            "<=",
            2.0,
            match (paced, cyc) {
                (Some(p), Some(c)) => format!(
                    "{:.1} us / {:.1} us ({})",
                    p.start_late.p99_us, c.p99_us, c.sched
                ),
                (Some(_), None) => "cyclictest not installed (Debian package rt-tests)".into(),
                _ => not_run("jitter part"),
            },
        ));
        t.push(Target::new(
            "paced N=4 misses",
            "paced paper scenario: deadline misses / ticks",
            paced.map(|p| p.miss_pct),
            "%",
            "<=",
            0.1,
            paced_note(paced, "jitter part"),
        ));
        // 2. Paced with 64 followers.
        let p64 = self.jitter.paced_64.as_ref();
        t.push(Target::new(
            "paced N=64 misses",
            "paced tree of 64 followers: deadline misses / ticks",
            p64.map(|p| p.miss_pct),
            "%",
            "<=",
            0.1,
            paced_note(p64, "jitter part (paced_64)"),
        ));
        t.push(Target::new(
            "paced N=64 round p99",
            "paced tree of 64 followers: round p99 / period",
            p64.map(|p| p.round.p99_us / (1e6 / p.rate_hz)),
            "x",
            "<",
            1.0,
            paced_note(p64, "jitter part (paced_64)"),
        ));
        let c64 = self.jitter.cyclictest_64.as_ref();
        t.push(Target::new(
            "paced N=64 misses vs cyclictest (stretch)",
            "paced 64 deadline misses - cyclictest wake-ups later than 1 ms (same duration)",
            p64.zip(c64)
                .map(|(p, c)| p.deadline_misses as f64 - c.over_1ms as f64),
            "ticks",
            "<=",
            0.0,
            match (p64, c64) {
                (Some(p), Some(c)) => {
                    format!(
                        "{} misses, cyclictest {} late > 1 ms",
                        p.deadline_misses, c.over_1ms
                    )
                }
                (Some(_), None) => "cyclictest not installed (Debian package rt-tests)".into(),
                _ => not_run("jitter part (paced_64)"),
            },
        ));
        // 3. Lock-step.
        let (first, last) = (self.scaling.first(), self.scaling.last());
        t.push(Target::new(
            "lock-step N=64 ticks/s",
            &format!(
                "lock-step tree of the largest N, iceoryx2 {}: ticks per wall second",
                last.map_or(w, |p| p.wait.as_str())
            ),
            last.map(|p| p.ticks_per_s),
            "ticks/s",
            ">=",
            1000.0,
            match last {
                Some(p) => format!("N={}, {} ticks", p.n, p.ticks),
                None => not_run("scaling part"),
            },
        ));
        let pair = first.zip(last).filter(|(a, b)| a.n < b.n);
        t.push(Target::new(
            "per-follower cost",
            &match pair {
                Some((a, b)) => format!("(round p50 / N) at N={} / at N={}", b.n, a.n),
                None => "(round p50 / N) at N=64 / at N=4".into(),
            },
            pair.map(|(a, b)| b.per_follower_us / a.per_follower_us),
            "x",
            "<=",
            2.0,
            match pair {
                Some((a, b)) => {
                    format!("{:.2} us / {:.2} us", b.per_follower_us, a.per_follower_us)
                }
                None => not_run("scaling part"),
            },
        ));
        let (ice, ping) = (self.run("iceoryx2", w), self.ping("iceoryx2", "yield"));
        t.push(Target::new(
            "round vs raw yield hop",
            &format!("iceoryx2 paper round p50 ({w}) / raw iceoryx2 yield ping-pong RTT p50"),
            ice.zip(ping).map(|(r, p)| r.round.p50_us / p.rtt.p50_us),
            "x",
            "<=",
            6.0,
            match ice.zip(ping) {
                Some((r, p)) => format!("{:.1} us / {:.1} us", r.round.p50_us, p.rtt.p50_us),
                None => not_run("latency part"),
            },
        ));
        // 4. iceoryx2 vs UDS, each with its best wait strategy.
        for (label, runs, n) in [
            ("N=4", &self.lockstep, "paper scenario"),
            ("N=64", &self.scaling_waits, "largest scaling N"),
        ] {
            let (u, i) = (Self::best(runs, "uds"), Self::best(runs, "iceoryx2"));
            t.push(Target::new(
                &format!("iceoryx2 vs UDS {label}"),
                &format!("best UDS round p50 / best iceoryx2 round p50 ({n}, lock-step)"),
                u.zip(i).map(|(u, i)| u.round.p50_us / i.round.p50_us),
                "x",
                ">=",
                2.0,
                match u.zip(i) {
                    Some((u, i)) => format!(
                        "UDS {} {:.1} us / iceoryx2 {} {:.1} us (N={})",
                        u.wait, u.round.p50_us, i.wait, i.round.p50_us, i.n_followers
                    ),
                    None => not_run(if label == "N=4" {
                        "latency part"
                    } else {
                        "scaling part"
                    }),
                },
            ));
        }
        // 5. CPU per tick of a paced run: not both cores.
        t.push(Target::new(
            "paced N=4 CPU",
            "paced paper scenario: CPU time of every process / wall time (cores busy)",
            paced.and_then(|p| p.cpu_cores),
            "cores",
            "<=",
            1.0,
            match paced {
                Some(p) => format!(
                    "{} us CPU per tick",
                    p.cpu_per_tick_us.map_or("-".into(), |c| format!("{c:.0}"))
                ),
                None => not_run("jitter part"),
            },
        ));
        // 6. The controller step.
        t.push(Target::new(
            "controller step",
            "one follower's controller step over the paper run's 30 s (criterion loop, timed in-process)",
            self.controller_step_us,
            "us",
            "<=",
            1.0,
            match self.controller_step_us {
                Some(_) => "median of batches; `cargo bench -p ptswarm-control --bench follower` for criterion's figure".into(),
                None => not_run("latency part"),
            },
        ));
        self.multihost_targets(&mut t);
        self.targets = t;
    }

    /// The goals of issue 11: the cross-host round against the local round plus the raw Zenoh
    /// round trip, and iceoryx2 against every edge over Zenoh on one host.
    fn multihost_targets(&self, t: &mut Vec<Target>) {
        let mh = &self.multihost;
        let missing = |what: &str| match &mh.skipped {
            Some(why) => format!("{what} skipped: {why}"),
            None if !mh.failed.is_empty() => {
                format!("a row failed (multihost.failed): {}", mh.failed.join("; "))
            }
            None => format!("{what} not run (multihost part)"),
        };
        let ice = mh.paper("one host, iceoryx2", 0);
        let zen = mh.paper("one host, zenoh", 0);
        let rtt = mh.rtt("zenoh");
        for remote in [2, 4] {
            let cross = mh.paper("two hosts", remote);
            let parts = cross.zip(ice).zip(rtt);
            t.push(Target::new(
                &format!("cross-host round ({remote} on host b)"),
                &format!(
                    "paper round p50 with {remote} followers on host b / (one-host iceoryx2 round p50 + raw Zenoh RTT p50 a <-> b)"
                ),
                parts.map(|((c, i), r)| {
                    c.figures.round.p50_us / (i.figures.round.p50_us + r.rtt.p50_us)
                }),
                "x",
                "<=",
                1.5,
                match parts {
                    Some(((c, i), r)) => format!(
                        "{:.1} us / ({:.1} us + {:.1} us)",
                        c.figures.round.p50_us, i.figures.round.p50_us, r.rtt.p50_us
                    ),
                    None if ice.is_some() => missing("the rows over two test hosts"),
                    None => missing("the multihost part"),
                },
            ));
        }
        t.push(Target::new(
            "iceoryx2 vs all-Zenoh",
            "one-host paper round p50 with every edge over Zenoh / over iceoryx2",
            zen.zip(ice)
                .map(|(z, i)| z.figures.round.p50_us / i.figures.round.p50_us),
            "x",
            ">=",
            5.0,
            match zen.zip(ice) {
                Some((z, i)) => format!(
                    "{:.1} us / {:.1} us",
                    z.figures.round.p50_us, i.figures.round.p50_us
                ),
                None => missing("the one-host rows"),
            },
        ));
    }

    /// The markdown tables of `bench.md`.
    pub fn to_markdown(&self) -> String {
        let mut m = String::new();
        let h = &self.host;
        let _ = writeln!(m, "# ptswarm bench\n");
        let _ = writeln!(
            m,
            "{} CPUs, {}; load average at start `{}`, at end `{}`; scenario `{}`{}. All times in µs.\n",
            h.cpus,
            h.kernel,
            h.loadavg_start,
            h.loadavg_end,
            h.scenario.display(),
            if h.quick { "; **quick mode**" } else { "" }
        );
        if let Some(hot) = &h.hot_code {
            let _ = writeln!(m, "Binary: {} (`build.rs`).\n", hot.describe());
        }
        if h.repeat > 1 {
            let _ = writeln!(
                m,
                "Every configuration of (b), (c) and (d) ran {} times, in rounds (each configuration once per round, in the order of its table), and each row is the run of median ticks/s (lock-step) or median round p99 (paced), with the range of the runs in brackets; `repeats` in bench.json has every run's figure. The ping-pong floors, the paced tree of 64, the levers and the hosts ran once; the controller step was timed after each round of (b).\n",
                h.repeat
            );
        }
        if !self.pingpong.is_empty() {
            let _ = writeln!(m, "## (a) Raw two-process ping-pong (round trip)\n");
            ping_table(&mut m, &self.pingpong);
        }
        if !self.lockstep.is_empty() {
            let _ = writeln!(m, "## (b) Lock-step round of the paper scenario\n");
            let _ = writeln!(m, "Round = state published → barrier complete (one sample per tick). `/ RTT` = round p50 over the raw ping-pong p50 of the same transport and wait.\n");
            let _ = writeln!(m, "| transport | wait | sim s | round p50 | round p99 | state hop p50 | share wait p50 | cmd hop p50 | ticks/s | × real time | / RTT | CPU µs/tick | cores |\n|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
            for transport in transports() {
                for wait in WAITS {
                    let Some(r) = self.run(transport, wait) else {
                        continue;
                    };
                    let st = |s: &str| {
                        r.stages
                            .get(s)
                            .map_or("-".to_string(), |x| format!("{:.1}", x.p50_us))
                    };
                    let rtt = self.ping(transport, wait).map_or("-".to_string(), |p| {
                        format!("{:.1}", r.round.p50_us / p.rtt.p50_us)
                    });
                    let _ = writeln!(
                        m,
                        "| {transport} | {wait} | {} | {:.1} | {:.1} | {} | {} | {} | {} | {:.1} | {rtt} | {} | {} |",
                        r.duration_s, r.round.p50_us, r.round.p99_us, st("state_hop"), st("share_wait"), st("cmd_hop"), with_range(r.ticks_per_s, &r.repeats, 0), r.real_time_factor,
                        opt(r.cpu_per_tick_us, 1), opt(r.cpu_cores, 2)
                    );
                }
            }
            let _ = writeln!(
                m,
                "\n| wait | UDS round p50 / iceoryx2 round p50 |\n|---|---:|"
            );
            for wait in WAITS {
                if let (Some(u), Some(i)) = (self.run("uds", wait), self.run("iceoryx2", wait)) {
                    let _ = writeln!(m, "| {wait} | {:.2} |", u.round.p50_us / i.round.p50_us);
                }
            }
            let _ = writeln!(m);
        }
        if !self.scaling.is_empty() {
            let _ = writeln!(
                m,
                "## (c) Scaling (generated trees, iceoryx2, the default wait `{DEFAULT_WAIT}`: {})\n",
                self.scaling_waits_named()
            );
            let _ = writeln!(m, "| N | wait | round p50 | round p99 | per follower (p50 / N) | ticks/s | CPU µs/tick |\n|---:|---|---:|---:|---:|---:|---:|");
            for s in &self.scaling {
                let _ = writeln!(
                    m,
                    "| {} | {} | {:.1} | {:.1} | {:.2} | {} | {} |",
                    s.n,
                    s.wait,
                    s.round_p50_us,
                    s.round_p99_us,
                    s.per_follower_us,
                    with_range(s.ticks_per_s, &s.repeats, 0),
                    opt(s.cpu_per_tick_us, 0)
                );
            }
            let _ = writeln!(m);
        }
        if !self.scaling_waits.is_empty() {
            let n = self.scaling_waits[0].n_followers;
            let _ = writeln!(
                m,
                "### N = {n}: every transport and wait strategy (lock-step)\n"
            );
            let _ = writeln!(m, "| transport | wait | round p50 | round p99 | ticks/s | CPU µs/tick | cores |\n|---|---|---:|---:|---:|---:|---:|");
            for r in &self.scaling_waits {
                let _ = writeln!(
                    m,
                    "| {} | {} | {:.1} | {:.1} | {} | {} | {} |",
                    r.transport,
                    r.wait,
                    r.round.p50_us,
                    r.round.p99_us,
                    with_range(r.ticks_per_s, &r.repeats, 0),
                    opt(r.cpu_per_tick_us, 0),
                    opt(r.cpu_cores, 2)
                );
            }
            let _ = writeln!(m);
        }
        let paced_rows: Vec<&PacedFigures> = self
            .jitter
            .paced
            .iter()
            .chain(&self.jitter.variants)
            .chain(&self.jitter.paced_64)
            .collect();
        if !paced_rows.is_empty() {
            let _ = writeln!(m, "## (d) Paced runs: the levers, back to back\n");
            let _ = writeln!(m, "Round = state published → barrier complete; a miss = a round that ended after the next tick was due; skipped = periods with no tick of their own, skipped after a stall (`--overrun skip`, the default: a stall costs one late tick, as cyclictest counts it, and the simulation falls that many periods behind the wall clock). CPU = every process of the swarm, from the end of tick 0.\n");
            let _ = writeln!(m, "| run | N | wait | dma latency | ticks | round p50 | round p99 | start late p50 | start late p99 | misses | miss % | skipped | CPU µs/tick | cores |\n|---|---:|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
            for p in paced_rows {
                let _ = writeln!(
                    m,
                    "| {} | {} | {} | {} | {} | {:.1} | {} | {:.1} | {:.1} | {} | {:.2} | {} | {} | {} |",
                    p.name, p.n_followers, p.wait, p.dma_latency, p.ticks, p.round.p50_us, with_range(p.round.p99_us, &p.repeats, 1),
                    p.start_late.p50_us, p.start_late.p99_us, p.deadline_misses, p.miss_pct, p.skipped_periods,
                    opt(p.cpu_per_tick_us, 0), opt(p.cpu_cores, 2)
                );
            }
            let _ = writeln!(m);
        }
        if let Some(us) = self.controller_step_us {
            let us = with_range(us, &self.controller_step_repeats, 3);
            let rounds = if self.controller_step_repeats.len() > 1 {
                "; the median of one such figure after each round of (b)"
            } else {
                ""
            };
            let _ = writeln!(m, "## Controller step\n\nOne follower's controller step over the phases of the paper's 30 s run (the loop of the criterion bench `follower_controller_step_30s`, timed in this process, median of batches{rounds}): {us} µs.\n");
        }
        if self.jitter.paced.is_some()
            || self.jitter.cyclictest.is_some()
            || self.jitter.note.is_some()
        {
            let _ = writeln!(m, "## (d) Paced 1 kHz tick-start jitter\n");
            let _ = writeln!(m, "| source | p50 | p90 | p99 | max | samples | notes |\n|---|---:|---:|---:|---:|---:|---|");
            if let Some(p) = &self.jitter.paced {
                let s = &p.start_late;
                let _ = writeln!(
                    m,
                    "| ptswarm plant, start lateness ({}) | {:.1} | {:.1} | {:.1} | {:.1} | {} | {} deadline misses, {} early starts; round p50 {:.1}, p99 {:.1} |",
                    p.sched,
                    s.p50_us, s.p90_us, s.p99_us, s.max_us, s.count, p.deadline_misses, p.early_starts, p.round.p50_us, p.round.p99_us
                );
            }
            match &self.jitter.cyclictest {
                Some(_) => {
                    for c in [
                        &self.jitter.cyclictest,
                        &self.jitter.cyclictest_no_dma,
                        &self.jitter.cyclictest_64,
                    ]
                    .into_iter()
                    .flatten()
                    {
                        let _ = writeln!(
                            m,
                            "| cyclictest, wake-up latency ({}) | {:.0} | - | {:.0} | {:.0} | {} | {} later than 1 ms; `{}` |",
                            c.sched, c.p50_us, c.p99_us, c.max_us, c.samples, c.over_1ms, c.command
                        );
                    }
                }
                None => {
                    let _ = writeln!(
                        m,
                        "| cyclictest | - | - | - | - | - | **cyclictest not installed** (Debian package rt-tests; `scripts/bench_jitter.sh` installs it): no comparison |"
                    );
                }
            }
            let _ = writeln!(m);
        }
        let lv = &self.levers;
        if !lv.event_pingpong.is_empty() || !lv.lockstep.is_empty() || !lv.paced.is_empty() {
            let _ = writeln!(m, "## (e) Levers, back to back\n");
        }
        if !lv.event_pingpong.is_empty() {
            let _ = writeln!(m, "Event-only ping-pong (no payload, both sides sleep until notified): iceoryx2 `ipc::Service` event, iceoryx2-cal `SemaphoreShmCountingBitSet` (`blocking_wait`) and the transport's futex wake-up table (`FUTEX_WAIT`).\n");
            let _ = writeln!(m, "| event | dma latency | p50 | p90 | p99 | max | samples |\n|---|---|---:|---:|---:|---:|---:|");
            for e in &lv.event_pingpong {
                let r = &e.rtt;
                let _ = writeln!(
                    m,
                    "| {} | {} | {:.1} | {:.1} | {:.1} | {:.0} | {} |",
                    e.kind, e.dma_latency, r.p50_us, r.p90_us, r.p99_us, r.max_us, r.count
                );
            }
            let _ = writeln!(m);
        }
        if !lv.lockstep.is_empty() {
            let _ = writeln!(m, "| lock-step lever | setting | N | round p50 | round p99 | ticks/s | CPU µs/tick | cores |\n|---|---|---:|---:|---:|---:|---:|---:|");
            for l in &lv.lockstep {
                let r = &l.figures;
                let _ = writeln!(
                    m,
                    "| {} | `{}` | {} | {:.1} | {:.1} | {:.0} | {} | {} |",
                    l.lever,
                    l.setting,
                    r.n_followers,
                    r.round.p50_us,
                    r.round.p99_us,
                    r.ticks_per_s,
                    opt(r.cpu_per_tick_us, 1),
                    opt(r.cpu_cores, 2)
                );
            }
            let _ = writeln!(m);
        }
        if !lv.paced.is_empty() {
            let _ = writeln!(m, "| paced lever | setting | N | round p50 | round p99 | start late p99 | misses | miss % | skipped | CPU µs/tick | cores |\n|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
            for l in &lv.paced {
                let p = &l.figures;
                let _ = writeln!(
                    m,
                    "| {} | `{}` | {} | {:.1} | {:.1} | {:.1} | {} | {:.2} | {} | {} | {} |",
                    l.lever,
                    l.setting,
                    p.n_followers,
                    p.round.p50_us,
                    p.round.p99_us,
                    p.start_late.p99_us,
                    p.deadline_misses,
                    p.miss_pct,
                    p.skipped_periods,
                    opt(p.cpu_per_tick_us, 0),
                    opt(p.cpu_cores, 2)
                );
            }
            let _ = writeln!(m);
        }
        self.multihost_markdown(&mut m);
        let _ = writeln!(m, "## Targets (measured in this run, not asserted)\n");
        let _ = writeln!(
            m,
            "| goal | figure | target | verdict | made of |\n|---|---:|---|---|---|"
        );
        for t in &self.targets {
            let value = t
                .value
                .map_or("-".to_string(), |r| format!("{r:.2} {}", t.unit));
            let _ = writeln!(
                m,
                "| {}: {} | {value} | {} {} {} | **{}** | {} |",
                t.name,
                t.definition,
                t.comparison,
                t.threshold,
                t.unit,
                t.verdict(),
                t.note
            );
        }
        m
    }

    /// The markdown of the multihost part (f).
    fn multihost_markdown(&self, m: &mut String) {
        let mh = &self.multihost;
        if mh.runs.is_empty() && mh.skipped.is_none() && mh.failed.is_empty() {
            return;
        }
        let _ = writeln!(m, "## (f) Several hosts (issue 11)\n");
        let _ = writeln!(m, "Two test hosts on this machine (`scripts/lib/testhosts.sh`: network namespaces joined by a veth bridge, private `/dev/shm` and `/tmp/iceoryx2`: only TCP between them); host a runs the plant and the leader. Two hosts = one `ptswarm launch --host` per host: iceoryx2 inside a host, Zenoh between hosts. Wait `{DEFAULT_WAIT}` ({}).\n", self.default_lockstep_wait());
        if let Some(why) = &mh.skipped {
            let _ = writeln!(m, "**The rows over two test hosts were skipped:** {why}\n");
        }
        for f in &mh.failed {
            let _ = writeln!(m, "**FAILED:** {f}\n");
        }
        if !mh.rtt.is_empty() {
            let _ = writeln!(m, "Raw round trip between host a and host b:\n");
            ping_table(m, &mh.rtt);
        }
        if !mh.runs.is_empty() {
            let _ = writeln!(m, "| scenario | setup | N | on host b | sim s | round p50 | round p99 | ticks/s | × real time | CPU µs/tick | digest = one-host iceoryx2 |\n|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---|");
            for r in &mh.runs {
                let f = &r.figures;
                let _ = writeln!(
                    m,
                    "| {} | {} | {} | {} | {} | {:.1} | {:.1} | {:.0} | {:.2} | {} | {} |",
                    r.scenario,
                    r.setup,
                    f.n_followers,
                    r.remote_followers,
                    f.duration_s,
                    f.round.p50_us,
                    f.round.p99_us,
                    f.ticks_per_s,
                    f.real_time_factor,
                    opt(f.cpu_per_tick_us, 0),
                    match r.digest_matches {
                        Some(true) => "yes",
                        Some(false) => "**NO**",
                        None => "-",
                    }
                );
            }
            let _ = writeln!(m);
        }
        if let Some(p) = &mh.paced {
            let _ = writeln!(m, "The paper scenario paced at {:.0} Hz over the two hosts, {} followers on host b (wait `{}`, {}, as `launch` gives it): a miss = a round that ended after the next tick was due.\n", p.rate_hz, crate::multihost::PACED_REMOTE.min(p.n_followers), p.wait, p.sched);
            let _ = writeln!(m, "| sim s | ticks | round p50 | round p99 | start late p99 | misses | miss % | skipped | CPU µs/tick (host a) |\n|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
            let _ = writeln!(
                m,
                "| {} | {} | {:.1} | {:.1} | {:.1} | {} | {:.2} | {} | {} |\n",
                p.duration_s,
                p.ticks,
                p.round.p50_us,
                p.round.p99_us,
                p.start_late.p99_us,
                p.deadline_misses,
                p.miss_pct,
                p.skipped_periods,
                opt(p.cpu_per_tick_us, 0)
            );
        }
    }

    /// The targets as printable lines.
    pub fn target_lines(&self) -> Vec<String> {
        self.targets
            .iter()
            .map(|t| {
                let value = t.value.map_or("n/a".to_string(), |r| format!("{r:.2}"));
                let target = format!("{} {} {}", t.comparison, t.threshold, t.unit);
                format!(
                    "{:<42} {value:>10} {:<8} target {target:<14} {:<8} {}",
                    t.name,
                    t.unit,
                    t.verdict(),
                    t.note
                )
            })
            .collect()
    }

    /// Writes `bench.json`, `bench.md` and the plots into `out`; records the files.
    pub fn write(&mut self, out: &Path) -> Result<(), BenchError> {
        self.host.loadavg_end = loadavg();
        if self.jitter.cyclictest.is_none() && self.jitter.paced.is_some() {
            self.jitter.note = Some("cyclictest not installed".into());
        }
        self.markdown = self.to_markdown();
        let json_path = out.join("bench.json");
        let text = serde_json::to_string_pretty(self).map_err(|e| BenchError::Parse {
            path: json_path.clone(),
            reason: e.to_string(),
        })?;
        std::fs::write(&json_path, text + "\n").map_err(io_err("cannot write", &json_path))?;
        let md_path = out.join("bench.md");
        std::fs::write(&md_path, &self.markdown).map_err(io_err("cannot write", &md_path))?;
        self.files = vec![json_path, md_path];
        self.files.extend(crate::plots::write_plots(self, out)?);
        Ok(())
    }
}
