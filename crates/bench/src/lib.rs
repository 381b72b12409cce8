//! `ptswarm bench`: the latency figures of the control hierarchy, measured side by side with
//! the floor under them and with the baseline a user would otherwise build, in one invocation.
//!
//! [`run_bench`] runs, as child processes of the `ptswarm` binary it is given:
//!
//! * (a) **floor**: the raw two-process ping-pong for every wait strategy, over iceoryx2
//!   (`ptswarm ping-pong-server`, client in this process) and over Unix datagram sockets
//!   (`--transport uds`);
//! * (b) **lock-step**: the paper scenario (`ptswarm launch`) for every wait strategy over both
//!   transports, reading `latency.json` (round p50/p99, per stage) and `summary.json`
//!   (`cpu.ticks_per_s`: the rate after start-up; `wall_time_s`); every lock-step row runs with
//!   a 10 s tick timeout, so that a host stall does not declare a follower hung mid-row;
//! * (c) **scaling**: generated tree topologies with N = 4 … 64 followers with the default
//!   wait (`auto`, resolved per N as `launch` resolves it), round p50/p99 and the per-follower
//!   cost round p50 / N;
//! * (d) **jitter**: the paper scenario paced at 1 kHz (tick-start lateness, round, deadline
//!   misses from `latency.json`, CPU per tick from `summary.json`) with the defaults of a paced
//!   run, then back to back the levers (every other wait strategy; no `/dev/cpu_dma_latency`),
//!   a tree of 64 followers paced for 10 s (`jitter.paced_64`), and `cyclictest` at the same
//!   1 ms interval when it is installed (the report says so loudly when it is not);
//! * the controller step of one follower, timed in this process;
//! * (e) **levers** of issue 12, back to back: the wake-up hop alone over iceoryx2's ipc event
//!   and iceoryx2-cal's semaphore event (`blocking_wait`, with and without
//!   `/dev/cpu_dma_latency` held at 0); CPU affinity (`launch --pin` and `--no-pin`) in lock-step
//!   at N = 4 and 64 and paced at N = 4 (`--no-pin` against the pinned default); the adaptive
//!   wait (`--wait auto`, the default) against `hybrid` (the default before) at N = 4 and 64
//!   in lock-step and at N = 4 paced;
//! * (f) **multihost** of issue 11 ([`multihost`]): the raw round trip between two test hosts
//!   (network namespaces, `scripts/lib/testhosts.sh`) over plain TCP and over Zenoh, the
//!   lock-step round of the paper scenario with 0, 2 and 4 followers on the second host, a
//!   tree of 64 followers split over the two hosts, next to the one-host rows (the paper
//!   scenario over iceoryx2 and with every edge over Zenoh, the tree over iceoryx2); the rows
//!   over two hosts are skipped, with the reason in `bench.json`, where test hosts cannot be
//!   made (not root, no namespaces).
//!
//! and writes `bench.json`, `bench.md` (markdown tables and the targets) and PNG plots
//! (`round_cdf_iceoryx2.png`, `round_cdf_uds.png`: per-stage CDFs of the lock-step round;
//! `scaling.png`) into [`BenchOptions::out`]. The goals of issue 12 are computed from figures
//! measured in the same run and printed as met / not met (`targets`), and so are the two ratios
//! of issue 11 (cross-host round, iceoryx2 vs all-Zenoh); nothing is asserted.
//!
//! ```no_run
//! use ptswarm_bench::{run_bench, BenchOptions};
//! let opts = BenchOptions::new("target/release/ptswarm", "topologies/paper.toml", "/tmp/bench");
//! let report = run_bench(&opts).unwrap();
//! print!("{}", report.markdown);
//! ```
//!
//! # Layout
//!
//! | module | role |
//! |---|---|
//! | [`runs`] | child processes: ping-pong, `ptswarm launch`, topology generation, cyclictest |
//! | [`report`] | the report types, the targets, `bench.md` |
//! | [`plots`] | the PNG plots (plotters, the trace crate's font) |
//! | [`step`] | the controller step, timed in-process |
//! | [`event`] | the event-only ping-pong (ipc event vs semaphore event) |
//! | [`tcp`] | the raw round trip over plain TCP |
//! | [`multihost`] | test hosts, scenarios placed on two hosts, the multihost part |
#![warn(missing_docs)]

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Duration;

pub mod event;
pub mod hotcode;
pub mod multihost;
pub mod plots;
pub mod report;
pub mod runs;
pub mod step;
pub mod tcp;

pub use report::{
    BenchReport, EventPingPongFigures, JitterFigures, LeverFigures, LeverRow, LockstepRun,
    MultihostFigures, MultihostRun, PacedFigures, PingPongFigures, ScalingPoint, Target,
};

/// The wait strategies measured, in table order (`hybrid` = the lock-step default, 50 µs of
/// yielding; `timed` without a period, as in lock-step, yields for 200 µs before blocking).
pub const WAITS: [&str; 5] = ["spin", "yield", "block", "hybrid", "timed"];

/// The transports measured, in table order: every process backend of `ptswarm-transports`.
pub fn transports() -> impl Iterator<Item = &'static str> {
    ptswarm_transports::TransportKind::PROCESS_BACKENDS
        .into_iter()
        .map(|k| k.as_str())
}

/// The wait of the scaling part, of the lock-step targets and of the headline paced runs:
/// what `ptswarm launch` runs without `--wait` (the scenario's `[run] wait = "auto"`). The
/// figures name what it resolved to ([`resolved_wait`]).
pub const DEFAULT_WAIT: &str = "auto";

/// The wait strategies of the paced lever runs; the one the headline run resolved to is not
/// run again.
pub const PACED_WAITS: [&str; 4] = ["timed", "hybrid", "block", "yield"];

/// `wait` as `ptswarm launch` runs it for `followers` followers, lock-step (`rate_hz` `None`)
/// or paced: `auto` resolved as `launch` resolves it (from the processes and the CPUs this
/// process may use, which its children inherit, and whether SCHED_FIFO is permitted: the
/// bench's lock-step runs leave `--rt-priority` to `launch`, and whether the swarm spans
/// hosts) to one of [`WAITS`]; any other name unchanged.
pub fn resolved_wait(
    wait: &str,
    followers: usize,
    rate_hz: Option<f64>,
    across_hosts: bool,
) -> String {
    use ptswarm_transport::sched;
    if wait != "auto" {
        return wait.to_string();
    }
    let period = rate_hz.map(|r| Duration::from_secs_f64(1.0 / r));
    let cpus = sched::allowed_cpus().len();
    let fifo = sched::fifo_permitted(sched::PACED_RT_PRIORITY);
    ptswarm_transport::WaitStrategy::adaptive(followers + 2, cpus, period, fifo, across_hosts)
        .kind()
        .to_string()
}

/// The event-only ping-pong rows of the levers part: every event kind, without and with
/// `/dev/cpu_dma_latency` held at 0.
pub const EVENT_ROWS: usize = 4;

/// The lock-step lever variants at each N, back to back: (lever, `--wait`, more `launch`
/// arguments). The default (adaptive) wait unpinned (`--no-pin`), pinned (`--pin`), and as
/// `launch` runs it (pinned for a swarm of at most 4 processes per CPU); `hybrid` (the
/// default before 2026-12-23) as `launch` pins it.
pub const LEVER_LOCKSTEP: [(&str, &str, &[&str]); 4] = [
    ("no cpu affinity", DEFAULT_WAIT, &["--no-pin"]),
    ("cpu affinity", DEFAULT_WAIT, &["--pin"]),
    ("adaptive wait", DEFAULT_WAIT, &[]),
    ("hybrid wait", "hybrid", &[]),
];

/// The paced lever variants of the paper scenario, back to back: (lever, `--wait`, more
/// `launch` arguments). `SCHED_OTHER` runs against the SCHED_FIFO that `launch` picks for a
/// small paced swarm when permitted; `catch-up overrun` keeps every tick's absolute schedule
/// after a stall, against the default that skips the periods a stall took.
pub const LEVER_PACED: [(&str, &str, &[&str]); 5] = [
    ("baseline", DEFAULT_WAIT, &[]),
    ("no cpu affinity", DEFAULT_WAIT, &["--no-pin"]),
    ("hybrid wait", "hybrid", &[]),
    ("SCHED_OTHER", DEFAULT_WAIT, &["--rt-priority", "0"]),
    ("catch-up overrun", DEFAULT_WAIT, &["--overrun", "catch-up"]),
];

/// The wait strategies of every transport at the largest N of the scaling part (`spin` is left
/// out: N + 2 spinning processes on a few cores barely advance).
pub const SCALING_WAITS: [&str; 4] = ["yield", "block", "hybrid", "timed"];

/// Which parts of the benchmark to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Parts {
    /// (a) raw ping-pong and (b) lock-step rounds.
    pub latency: bool,
    /// (c) scaling with N.
    pub scaling: bool,
    /// (d) paced 1 kHz jitter and cyclictest (with `jitter.paced_64`).
    pub jitter: bool,
    /// Only `jitter.paced_64` and its cyclictest (the jitter part runs it too).
    pub paced64: bool,
    /// (e) the levers: event ping-pong, CPU affinity, adaptive wait.
    pub levers: bool,
    /// (f) several hosts: raw round trips and lock-step rounds over two test hosts.
    pub multihost: bool,
}

impl Parts {
    /// Every part.
    pub const ALL: Parts = Parts {
        latency: true,
        scaling: true,
        jitter: true,
        paced64: true,
        levers: true,
        multihost: true,
    };

    /// No part.
    pub const NONE: Parts = Parts {
        latency: false,
        scaling: false,
        jitter: false,
        paced64: false,
        levers: false,
        multihost: false,
    };

    /// Only the part named `latency`, `scaling`, `jitter`, `paced64`, `levers` or
    /// `multihost`.
    pub fn only(name: &str) -> Option<Parts> {
        let none = Parts::NONE;
        match name {
            "latency" => Some(Parts {
                latency: true,
                ..none
            }),
            "scaling" => Some(Parts {
                scaling: true,
                ..none
            }),
            "jitter" => Some(Parts {
                jitter: true,
                paced64: true,
                ..none
            }),
            "paced64" => Some(Parts {
                paced64: true,
                ..none
            }),
            "levers" => Some(Parts {
                levers: true,
                ..none
            }),
            "multihost" => Some(Parts {
                multihost: true,
                ..none
            }),
            _ => None,
        }
    }
}

/// Sizes of one benchmark run.
#[derive(Debug, Clone, PartialEq)]
pub struct Sizes {
    /// Recorded round trips per ping-pong (after 10 % warm-up).
    pub ping_iterations: usize,
    /// Simulated seconds of each lock-step run with `yield`, `block` and `hybrid`.
    pub lockstep_s: f64,
    /// Simulated seconds of each lock-step run with `spin` (N+2 spinning processes on few
    /// cores are slow).
    pub lockstep_spin_s: f64,
    /// Follower counts of the scaling part.
    pub scaling_n: Vec<usize>,
    /// Simulated seconds of each scaling run.
    pub scaling_s: f64,
    /// Simulated seconds of the paced run (ticks = seconds × rate).
    pub jitter_s: f64,
    /// Paced rate, Hz (cyclictest runs at the same interval).
    pub jitter_rate_hz: f64,
    /// Followers of `jitter.paced_64` (a generated tree).
    pub paced_64_n: usize,
    /// Simulated seconds of `jitter.paced_64`.
    pub paced_64_s: f64,
    /// Controller steps per timed batch (15 batches).
    pub step_iterations: usize,
    /// Followers of the large lock-step lever runs (a generated tree).
    pub lever_n: usize,
    /// Simulated seconds of each lock-step lever run.
    pub lever_s: f64,
    /// Simulated seconds of each paper-scenario run of the multihost part.
    pub multihost_s: f64,
    /// Followers of the tree split over two hosts (a generated tree, half on the second).
    pub multihost_64_n: usize,
    /// Simulated seconds of the tree runs of the multihost part.
    pub multihost_64_s: f64,
}

impl Sizes {
    /// The full benchmark: the whole paper scenario (30 s) per wait strategy, `spin` 2 s; N up
    /// to 64 for 3 s each; 5 s paced; the multihost paper rows 10 s, its tree of 64 2 s.
    pub fn full() -> Self {
        Self {
            ping_iterations: 20_000,
            lockstep_s: 30.0,
            lockstep_spin_s: 2.0,
            scaling_n: vec![4, 8, 16, 32, 64],
            scaling_s: 3.0,
            jitter_s: 5.0,
            jitter_rate_hz: 1000.0,
            paced_64_n: 64,
            paced_64_s: 10.0,
            step_iterations: 100_000,
            lever_n: 64,
            lever_s: 3.0,
            multihost_s: 10.0,
            multihost_64_n: 64,
            multihost_64_s: 2.0,
        }
    }

    /// A small version for tests: few iterations, N up to 16, 1 s runs (the multihost tree: 16
    /// followers, 0.5 s).
    pub fn quick() -> Self {
        Self {
            ping_iterations: 300,
            lockstep_s: 1.0,
            lockstep_spin_s: 0.2,
            scaling_n: vec![4, 8, 16],
            scaling_s: 1.0,
            jitter_s: 1.0,
            jitter_rate_hz: 1000.0,
            paced_64_n: 16,
            paced_64_s: 1.0,
            step_iterations: 2_000,
            lever_n: 16,
            lever_s: 1.0,
            multihost_s: 1.0,
            multihost_64_n: 16,
            multihost_64_s: 0.5,
        }
    }
}

/// Options of [`run_bench`].
#[derive(Debug, Clone)]
pub struct BenchOptions {
    /// The `ptswarm` binary the children are started from.
    pub exe: PathBuf,
    /// The paper scenario file.
    pub topology: PathBuf,
    /// Output directory (created).
    pub out: PathBuf,
    /// What to run.
    pub parts: Parts,
    /// How much.
    pub sizes: Sizes,
    /// Quick mode (recorded in the report).
    pub quick: bool,
    /// Show a progress bar when stderr is a terminal (else one line per step on stderr).
    pub progress: bool,
    /// The `cyclictest` binary; `None` looks it up on `PATH`.
    pub cyclictest: Option<PathBuf>,
    /// `--rt-priority N` for every process of the jitter part's paced swarms (0: SCHED_OTHER;
    /// falls back to SCHED_OTHER with a warning where not permitted). `None`: what `launch`
    /// picks (SCHED_FIFO for a small paced swarm where permitted). Each cyclictest runs under
    /// the policy the swarm it is compared with ran under (`summary.json` `scheduling`).
    pub jitter_rt_priority: Option<i32>,
    /// Hold `/dev/cpu_dma_latency` at 0 in the headline paced runs (`jitter.paced`,
    /// `jitter.paced_64`) and in their cyclictest, as a paced `ptswarm launch` does by default;
    /// `false` = `--no-dma-latency` (and cyclictest `--laptop`). The lever rows measure both.
    pub dma_latency: bool,
    /// `scripts/lib/testhosts.sh` of the multihost part; `None` looks in the current
    /// directory, then above the binary, then above the scenario file.
    pub testhosts: Option<PathBuf>,
    /// Raised (by a Ctrl-C handler) to stop the benchmark: the running children are stopped
    /// by PID, the test hosts removed, and [`run_bench`] returns [`BenchError::Stopped`].
    pub stop: Option<Arc<AtomicBool>>,
    /// Keep the trace files of every run (`trace.bin`, `trace.csv`, `trace.mcap`); `false`
    /// removes them once the run's figures are read ([`TRACE_FILES`]; a run whose figures
    /// cannot be read keeps them, for the post-mortem): the runs still record them, as
    /// `ptswarm launch` does, so the recording's cost stays in the figures.
    pub keep_traces: bool,
    /// Runs of each lock-step and paced configuration of (b), (c) and (d), in rounds: every
    /// configuration once per round, in table order, so that the runs of one configuration
    /// are spread over the benchmark instead of back to back (the host's noise comes and goes
    /// by the minute). Each row is the run of median key figure ([`median_run`]). 1 (the
    /// default) runs each once.
    pub repeat: usize,
}

/// The files of a run directory that `ptswarm bench` removes after reading the run's figures,
/// unless [`BenchOptions::keep_traces`]: a 30 s run of the paper scenario writes about 270 MB
/// of them.
pub const TRACE_FILES: [&str; 3] = ["trace.bin", "trace.csv", "trace.mcap"];

impl BenchOptions {
    /// The full benchmark of every part.
    pub fn new(
        exe: impl Into<PathBuf>,
        topology: impl Into<PathBuf>,
        out: impl Into<PathBuf>,
    ) -> Self {
        Self {
            exe: exe.into(),
            topology: topology.into(),
            out: out.into(),
            parts: Parts::ALL,
            sizes: Sizes::full(),
            quick: false,
            progress: true,
            cyclictest: None,
            jitter_rt_priority: None,
            dma_latency: true,
            testhosts: None,
            stop: None,
            keep_traces: false,
            repeat: 1,
        }
    }

    /// Switches to [`Sizes::quick`].
    pub fn quick(mut self) -> Self {
        self.sizes = Sizes::quick();
        self.quick = true;
        self
    }
}

/// Why the benchmark could not finish.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// A file or directory could not be read or written.
    #[error("{what} {path}: {source}")]
    Io {
        /// What was being done.
        what: &'static str,
        /// The path.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A child process could not be started.
    #[error("cannot start {what}: {source}")]
    Spawn {
        /// Which child.
        what: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// A child process failed or timed out; its output is in `log`.
    #[error("{what} failed ({status}); see {log}")]
    Child {
        /// Which child.
        what: String,
        /// Exit status, or "timed out".
        status: String,
        /// The child's stdout and stderr.
        log: PathBuf,
    },
    /// A result file lacks a figure the benchmark needs.
    #[error("{path}: {reason}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// What is missing or malformed.
        reason: String,
    },
    /// The in-process ping-pong client failed.
    #[error("ping-pong over {transport} with {wait}: {reason}")]
    PingPong {
        /// Transport.
        transport: String,
        /// Wait strategy.
        wait: String,
        /// The client's error.
        reason: String,
    },
    /// The test hosts of the multihost part could be made here but `testhosts.sh up` failed.
    #[error("test hosts: {reason}")]
    TestHosts {
        /// The script's message.
        reason: String,
    },
    /// The benchmark was stopped ([`BenchOptions::stop`]) while `what` ran.
    #[error("stopped while {what} ran")]
    Stopped {
        /// The child that was running.
        what: String,
    },
    /// A plot could not be drawn.
    #[error("plot {path}: {reason}")]
    Plot {
        /// The PNG file.
        path: PathBuf,
        /// plotters' error.
        reason: String,
    },
}

pub(crate) fn io_err<'a>(
    what: &'static str,
    path: &'a Path,
) -> impl FnOnce(std::io::Error) -> BenchError + 'a {
    move |source| BenchError::Io {
        what,
        path: path.to_path_buf(),
        source,
    }
}

/// Progress of the benchmark: an indicatif bar on a terminal, else one line per step.
pub(crate) struct Progress {
    bar: Option<indicatif::ProgressBar>,
}

impl Progress {
    fn new(steps: u64, wanted: bool) -> Self {
        use std::io::IsTerminal;
        let bar = (wanted && std::io::stderr().is_terminal()).then(|| {
            let pb = indicatif::ProgressBar::new(steps);
            pb.set_style(
                indicatif::ProgressStyle::with_template(
                    "{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} {msg}",
                )
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            pb.enable_steady_tick(std::time::Duration::from_millis(200));
            pb
        });
        Self { bar }
    }

    /// Announces the next step.
    pub(crate) fn step(&self, what: &str) {
        match &self.bar {
            Some(pb) => {
                pb.set_message(what.to_string());
            }
            None => eprintln!("bench: {what}"),
        }
    }

    /// Marks a step done.
    pub(crate) fn done(&self) {
        if let Some(pb) = &self.bar {
            pb.inc(1);
        }
    }

    /// Prints a line without breaking the bar.
    pub(crate) fn note(&self, line: &str) {
        match &self.bar {
            Some(pb) => pb.println(line),
            None => eprintln!("bench: {line}"),
        }
    }

    fn finish(&self) {
        if let Some(pb) = &self.bar {
            pb.finish_and_clear();
        }
    }
}

/// Runs the benchmark: see the crate docs. Writes `bench.json`, `bench.md` and the plots into
/// `opts.out` and returns the report.
pub fn run_bench(opts: &BenchOptions) -> Result<BenchReport, BenchError> {
    std::fs::create_dir_all(&opts.out).map_err(io_err("cannot create", &opts.out))?;
    if !opts.exe.is_file() {
        return Err(BenchError::Io {
            what: "no ptswarm binary at",
            path: opts.exe.clone(),
            source: std::io::Error::from(std::io::ErrorKind::NotFound),
        });
    }
    if !opts.topology.is_file() {
        return Err(BenchError::Io {
            what: "no scenario file at",
            path: opts.topology.clone(),
            source: std::io::Error::from(std::io::ErrorKind::NotFound),
        });
    }
    let s = &opts.sizes;
    let p = opts.parts;
    let k = opts.repeat.max(1);
    // The paced levers: every wait but the headline's, then the other dma latency setting.
    let variants = PACED_WAITS.len();
    let steps = (p.latency as usize) * (2 * WAITS.len() * (1 + k) + k)
        + (p.scaling as usize) * (s.scaling_n.len() * (1 + k) + (2 * SCALING_WAITS.len() - 1) * k)
        + (p.jitter as usize) * ((variants + 1) * k + 2)
        + ((p.jitter || p.paced64) as usize) * 3
        + (p.levers as usize) * (EVENT_ROWS + 1 + 2 * LEVER_LOCKSTEP.len() + LEVER_PACED.len())
        + (p.multihost as usize) * multihost::STEPS;
    let progress = Progress::new(steps as u64, opts.progress);
    let ctx = runs::Ctx::new(opts, &progress)?;
    let mut report = BenchReport::new(opts);
    if p.latency {
        for transport in transports() {
            for wait in WAITS {
                progress.step(&format!("ping-pong {transport} {wait}"));
                report.pingpong.push(ctx.ping_pong(transport, wait)?);
                progress.done();
            }
        }
        let configs: Vec<(&str, &str)> = transports()
            .flat_map(|t| WAITS.iter().map(move |w| (t, *w)))
            .collect();
        // The controller step is timed after each round (the host's noise comes and goes).
        let mut steps_us = Vec::with_capacity(k);
        let runs = in_rounds(k, configs.len(), |c, round| {
            let (transport, wait) = configs[c];
            progress.step(&round_label(
                &format!("lock-step paper {transport} {wait}"),
                round,
                k,
            ));
            let secs = if wait == "spin" {
                s.lockstep_spin_s
            } else {
                s.lockstep_s
            };
            let run = ctx.lockstep(
                &opts.topology,
                transport,
                wait,
                secs,
                &round_name(&format!("paper-{transport}-{wait}"), round, k),
            )?;
            progress.note(&format!(
                "lock-step {transport} {wait}: round p50 {:.1} us, p99 {:.1} us, {:.0} ticks/s, CPU {} us/tick",
                run.round.p50_us,
                run.round.p99_us,
                run.ticks_per_s,
                run.cpu_per_tick_us.map_or("-".into(), |c| format!("{c:.1}"))
            ));
            progress.done();
            if c + 1 == configs.len() {
                progress.step(&round_label("controller step", round, k));
                steps_us.push(step::controller_step_us(s.step_iterations));
                progress.done();
            }
            Ok(run)
        })?;
        report.lockstep.extend(runs);
        report.controller_step_us = median_index(&steps_us).map(|i| steps_us[i]);
        report.controller_step_repeats = steps_us;
    }
    if p.scaling {
        let mut topologies = Vec::with_capacity(s.scaling_n.len());
        for &n in &s.scaling_n {
            progress.step(&format!("scaling N={n}: topology"));
            topologies.push(ctx.generate_tree(n)?);
            progress.done();
        }
        let series = in_rounds(k, s.scaling_n.len(), |c, round| {
            let n = s.scaling_n[c];
            progress.step(&round_label(&format!("scaling N={n}: lock-step"), round, k));
            let run = ctx.lockstep(
                &topologies[c],
                "iceoryx2",
                DEFAULT_WAIT,
                s.scaling_s,
                &round_name(&format!("scaling-{n}"), round, k),
            )?;
            progress.done();
            Ok(run)
        })?;
        for (n, run) in s.scaling_n.iter().zip(&series) {
            report.scaling.push(ScalingPoint::from_run(*n, run));
        }
        if let (Some(&n), Some(topo), Some(default_run)) =
            (s.scaling_n.last(), topologies.last(), series.last())
        {
            // Every transport and wait at the largest N; the default's row is the series' own.
            let all: Vec<(&str, &str)> = transports()
                .flat_map(|t| SCALING_WAITS.iter().map(move |w| (t, *w)))
                .collect();
            let is_default = |(t, w): &(&str, &str)| *t == "iceoryx2" && *w == default_run.wait;
            let configs: Vec<(&str, &str)> =
                all.iter().copied().filter(|c| !is_default(c)).collect();
            let mut others = in_rounds(k, configs.len(), |c, round| {
                let (transport, wait) = configs[c];
                progress.step(&round_label(
                    &format!("scaling N={n}: {transport} {wait}"),
                    round,
                    k,
                ));
                let run = ctx.lockstep(
                    topo,
                    transport,
                    wait,
                    s.scaling_s,
                    &round_name(&format!("scaling-{n}-{transport}-{wait}"), round, k),
                )?;
                progress.note(&format!(
                    "lock-step N={n} {transport} {wait}: round p50 {:.1} us, {:.0} ticks/s",
                    run.round.p50_us, run.ticks_per_s
                ));
                progress.done();
                Ok(run)
            })?
            .into_iter();
            for c in &all {
                if is_default(c) {
                    report.scaling_waits.push(default_run.clone());
                } else if let Some(run) = others.next() {
                    report.scaling_waits.push(run);
                }
            }
        }
    }
    let rate = s.jitter_rate_hz;
    let dma = opts.dma_latency;
    let note_paced = |p: &PacedFigures| {
        progress.note(&format!(
            "{}: N={} wait {} dma {} {}: round p50 {:.1} us, p99 {:.1} us, misses {} ({:.2} %), start late p99 {:.1} us, CPU {} us/tick, host steal {} ms",
            p.name,
            p.n_followers,
            p.wait,
            p.dma_latency,
            p.sched,
            p.round.p50_us,
            p.round.p99_us,
            p.deadline_misses,
            p.miss_pct,
            p.start_late.p99_us,
            p.cpu_per_tick_us.map_or("-".into(), |c| format!("{c:.0}")),
            p.host_steal_ms.map_or("-".into(), |s| s.to_string())
        ))
    };
    if p.jitter {
        // The headline (the default wait), every other wait, then the other dma latency
        // setting: (run name, wait, dma latency held).
        let followers = ptswarm_scenario::Scenario::load(&opts.topology)
            .map_err(|e| BenchError::Parse {
                path: opts.topology.clone(),
                reason: e.to_string(),
            })?
            .followers
            .len();
        let headline_wait = resolved_wait(DEFAULT_WAIT, followers, Some(rate), false);
        let other_dma = if dma {
            "paced-1khz-no-dma-latency"
        } else {
            "paced-1khz-dma-latency"
        };
        let mut configs: Vec<(String, &str, bool)> = vec![("paced-1khz".into(), DEFAULT_WAIT, dma)];
        configs.extend(
            PACED_WAITS
                .iter()
                .filter(|w| **w != headline_wait)
                .map(|w| (format!("paced-1khz-{w}"), *w, dma)),
        );
        configs.push((other_dma.into(), DEFAULT_WAIT, !dma));
        let mut runs = in_rounds(k, configs.len(), |c, round| {
            let (name, wait, held) = &configs[c];
            let what = match c {
                0 => "paced 1 kHz jitter".to_string(),
                _ if c + 1 == configs.len() => "paced 1 kHz, the other dma latency setting".into(),
                _ => format!("paced 1 kHz, wait {wait}"),
            };
            progress.step(&round_label(&what, round, k));
            let v = ctx.paced(
                &round_name(name, round, k),
                &opts.topology,
                s.jitter_s,
                rate,
                wait,
                *held,
            )?;
            note_paced(&v);
            progress.done();
            Ok(v)
        })?;
        let other = runs.pop();
        let mut runs = runs.into_iter();
        let paced = runs.next();
        report.jitter.variants.extend(runs);
        let paced_sched = paced.as_ref().map(|p| p.sched.clone()).unwrap_or_default();
        report.jitter.paced = paced;
        progress.step("cyclictest");
        report.jitter.cyclictest =
            ctx.cyclictest("cyclictest", s.jitter_s, rate, dma, &paced_sched)?;
        if report.jitter.cyclictest.is_none() {
            progress.note(
                "cyclictest NOT INSTALLED (Debian package rt-tests; scripts/bench_jitter.sh installs it): the lateness comparison is skipped",
            );
        }
        progress.done();
        let v_sched = other.as_ref().map(|v| v.sched.clone()).unwrap_or_default();
        report.jitter.variants.extend(other);
        progress.step("cyclictest, the other dma latency setting");
        let c = ctx.cyclictest("cyclictest-other-dma", s.jitter_s, rate, !dma, &v_sched)?;
        if dma {
            report.jitter.cyclictest_no_dma = c;
        } else {
            report.jitter.cyclictest_no_dma = report.jitter.cyclictest.take();
            report.jitter.cyclictest = c;
        }
        progress.done();
    }
    if p.jitter || p.paced64 {
        let n = s.paced_64_n;
        progress.step(&format!("paced N={n}: topology"));
        let topo = ctx.generate_tree(n)?;
        progress.done();
        progress.step(&format!("paced N={n}, {} s", s.paced_64_s));
        let name = format!("paced-1khz-tree-{n}");
        let p64 = ctx.paced(&name, &topo, s.paced_64_s, rate, DEFAULT_WAIT, dma)?;
        note_paced(&p64);
        let sched_64 = p64.sched.clone();
        report.jitter.paced_64 = Some(p64);
        progress.done();
        progress.step(&format!("cyclictest, {} s", s.paced_64_s));
        report.jitter.cyclictest_64 =
            ctx.cyclictest("cyclictest-64", s.paced_64_s, rate, dma, &sched_64)?;
        progress.done();
    }
    if p.levers {
        levers(opts, &ctx, &progress, &mut report)?;
    }
    if p.multihost {
        multihost::run(opts, &ctx, &progress, &mut report)?;
    }
    progress.finish();
    report.compute_targets();
    report.write(&opts.out)?;
    Ok(report)
}

/// A row that [`BenchOptions::repeat`] repeats: the figure its median is taken by.
pub trait Repeated: Clone {
    /// The key figure: ticks per second (lock-step), round p99 in µs (paced).
    fn key(&self) -> f64;
    /// Records the key figures of every run of the configuration, in run order.
    fn set_repeats(&mut self, keys: Vec<f64>);
}

impl Repeated for LockstepRun {
    fn key(&self) -> f64 {
        self.ticks_per_s
    }

    fn set_repeats(&mut self, keys: Vec<f64>) {
        self.repeats = keys;
    }
}

impl Repeated for PacedFigures {
    fn key(&self) -> f64 {
        self.round.p99_us
    }

    fn set_repeats(&mut self, keys: Vec<f64>) {
        self.repeats = keys;
    }
}

/// The run of median key among `runs` of one configuration (for an even count the lower of
/// the two middle keys), carrying the keys of all of them in run order; `None` when `runs` is
/// empty. A run, not a per-figure median, so that a row's figures all come from one run.
pub fn median_run<T: Repeated>(runs: Vec<T>) -> Option<T> {
    let keys: Vec<f64> = runs.iter().map(Repeated::key).collect();
    let mut chosen = runs.get(median_index(&keys)?)?.clone();
    chosen.set_repeats(keys);
    Some(chosen)
}

/// The index of the median of `keys` (for an even count the lower of the two middle ones);
/// `None` when empty.
fn median_index(keys: &[f64]) -> Option<usize> {
    let mut order: Vec<usize> = (0..keys.len()).collect();
    order.sort_by(|a, b| keys[*a].total_cmp(&keys[*b]));
    order.get(order.len().checked_sub(1)? / 2).copied()
}

/// Runs configurations `0..configs` `repeat` times in rounds (`run(configuration, round)`,
/// every configuration once per round, in order) and returns each configuration's
/// [`median_run`], in configuration order.
fn in_rounds<T: Repeated>(
    repeat: usize,
    configs: usize,
    mut run: impl FnMut(usize, usize) -> Result<T, BenchError>,
) -> Result<Vec<T>, BenchError> {
    let repeat = repeat.max(1);
    let mut all: Vec<Vec<T>> = (0..configs).map(|_| Vec::with_capacity(repeat)).collect();
    for round in 0..repeat {
        for (c, runs) in all.iter_mut().enumerate() {
            runs.push(run(c, round)?);
        }
    }
    Ok(all.into_iter().filter_map(median_run).collect())
}

/// The run directory name of `base` in `round` (0-based) of `repeat` rounds: `base` itself
/// when the configuration runs once, else `base-r<round + 1>`.
fn round_name(base: &str, round: usize, repeat: usize) -> String {
    if repeat > 1 {
        format!("{base}-r{}", round + 1)
    } else {
        base.to_string()
    }
}

/// The progress label of `what` in `round` of `repeat` rounds.
fn round_label(what: &str, round: usize, repeat: usize) -> String {
    if repeat > 1 {
        format!("{what} (round {}/{repeat})", round + 1)
    } else {
        what.to_string()
    }
}

/// (e) The levers of issue 12, back to back.
fn levers(
    opts: &BenchOptions,
    ctx: &runs::Ctx<'_>,
    progress: &Progress,
    report: &mut BenchReport,
) -> Result<(), BenchError> {
    let s = &opts.sizes;
    let lv = &mut report.levers;
    for dma in [false, true] {
        for kind in event::EventKind::ALL {
            progress.step(&format!("event ping-pong {} dma {dma}", kind.as_str()));
            let f = ctx.event_ping_pong(kind, dma)?;
            progress.note(&format!(
                "event ping-pong {} (blocking_wait), dma latency {}: RTT p50 {:.1} us, p99 {:.1} us",
                f.kind, f.dma_latency, f.rtt.p50_us, f.rtt.p99_us
            ));
            lv.event_pingpong.push(f);
            progress.done();
        }
    }
    progress.step(&format!("levers: tree of {}", s.lever_n));
    let tree = ctx.generate_tree(s.lever_n)?;
    progress.done();
    for (label, topo) in [("paper", opts.topology.clone()), ("tree", tree)] {
        for (lever, wait, extra) in LEVER_LOCKSTEP {
            let (name, setting) = lever_run(&format!("lockstep-{label}"), wait, extra);
            progress.step(&name);
            let run = ctx.lockstep_with(&topo, "iceoryx2", wait, s.lever_s, &name, extra)?;
            progress.note(&format!(
                "{name}: N={} round p50 {:.1} us, p99 {:.1} us, {:.0} ticks/s, CPU {} us/tick",
                run.n_followers,
                run.round.p50_us,
                run.round.p99_us,
                run.ticks_per_s,
                run.cpu_per_tick_us
                    .map_or("-".into(), |c| format!("{c:.1}"))
            ));
            lv.lockstep.push(LeverRow {
                lever: lever.into(),
                setting,
                figures: run,
            });
            progress.done();
        }
    }
    for (lever, wait, extra) in LEVER_PACED {
        let (name, setting) = lever_run("paced", wait, extra);
        progress.step(&name);
        let p = ctx.paced_with(
            &name,
            &opts.topology,
            s.jitter_s,
            s.jitter_rate_hz,
            wait,
            opts.dma_latency,
            extra,
        )?;
        progress.note(&format!(
            "{name}: round p50 {:.1} us, p99 {:.1} us, misses {} ({:.2} %), start late p99 {:.1} us, CPU {} us/tick",
            p.round.p50_us,
            p.round.p99_us,
            p.deadline_misses,
            p.miss_pct,
            p.start_late.p99_us,
            p.cpu_per_tick_us.map_or("-".into(), |c| format!("{c:.0}"))
        ));
        lv.paced.push(LeverRow {
            lever: lever.into(),
            setting,
            figures: p,
        });
        progress.done();
    }
    Ok(())
}

/// A lever run's name (`lever-<part>-<wait>[-<args without dashes>]`, its directory under
/// `runs/` and its log) and its setting (`--wait <wait> <args>`, as `bench.json` shows it).
fn lever_run(part: &str, wait: &str, extra: &[&str]) -> (String, String) {
    let mut name = format!("lever-{part}-{wait}");
    let mut setting = format!("--wait {wait}");
    for a in extra {
        name.push('-');
        name.push_str(a.trim_start_matches('-'));
        setting.push(' ');
        setting.push_str(a);
    }
    (name, setting)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lever_run_names_and_settings_works() {
        assert_eq!(
            lever_run("lockstep-paper", "hybrid", &["--no-pin"]),
            (
                "lever-lockstep-paper-hybrid-no-pin".to_string(),
                "--wait hybrid --no-pin".to_string()
            )
        );
        assert_eq!(
            lever_run("paced", "hybrid", &["--rt-priority", "0"]),
            (
                "lever-paced-hybrid-rt-priority-0".to_string(),
                "--wait hybrid --rt-priority 0".to_string()
            )
        );
        assert_eq!(
            lever_run("paced", "auto", &[]),
            ("lever-paced-auto".to_string(), "--wait auto".to_string())
        );
    }

    /// A stand-in row: its name and key.
    #[derive(Debug, Clone, PartialEq)]
    struct Row(&'static str, f64, Vec<f64>);

    impl Repeated for Row {
        fn key(&self) -> f64 {
            self.1
        }

        fn set_repeats(&mut self, keys: Vec<f64>) {
            self.2 = keys;
        }
    }

    #[test]
    fn median_run_keeps_the_middle_run_and_every_key_works() {
        let runs = vec![
            Row("a", 30.0, vec![]),
            Row("b", 10.0, vec![]),
            Row("c", 20.0, vec![]),
        ];
        assert_eq!(
            median_run(runs),
            Some(Row("c", 20.0, vec![30.0, 10.0, 20.0]))
        );
        // An even count: the lower of the two middle keys.
        let runs = vec![
            Row("a", 4.0, vec![]),
            Row("b", 1.0, vec![]),
            Row("c", 3.0, vec![]),
            Row("d", 2.0, vec![]),
        ];
        assert_eq!(median_run(runs).unwrap().0, "d");
        assert_eq!(
            median_run(vec![Row("a", 1.0, vec![])]).unwrap().2,
            vec![1.0]
        );
        assert_eq!(median_run(Vec::<Row>::new()), None);
    }

    #[test]
    fn in_rounds_runs_each_configuration_once_per_round_works() {
        let mut order = Vec::new();
        let keys = [[5.0, 1.0, 3.0], [2.0, 6.0, 4.0]];
        let rows = in_rounds(3, 2, |c, round| {
            order.push((c, round));
            Ok(Row("x", keys[c][round], vec![]))
        })
        .unwrap();
        assert_eq!(order, [(0, 0), (1, 0), (0, 1), (1, 1), (0, 2), (1, 2)]);
        assert_eq!(rows[0].1, 3.0);
        assert_eq!(rows[0].2, vec![5.0, 1.0, 3.0]);
        assert_eq!(rows[1].1, 4.0);
        assert_eq!(round_name("paper-uds-yield", 1, 3), "paper-uds-yield-r2");
        assert_eq!(round_name("paper-uds-yield", 0, 1), "paper-uds-yield");
    }
}
