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

/// (b), (c) One lock-step `ptswarm launch` run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LockstepRun {
    /// Name of the run (its directory under `runs/`).
    pub name: String,
    /// `iceoryx2` or `uds`.
    pub transport: String,
    /// Wait strategy of every process.
    pub wait: String,
    /// Followers.
    pub n_followers: usize,
    /// Simulated seconds.
    pub duration_s: f64,
    /// Ticks integrated.
    pub ticks: u64,
    /// Wall time of the plant's tick loop (`summary.json` `wall_time_s`).
    pub wall_time_s: f64,
    /// Ticks per wall second.
    pub ticks_per_s: f64,
    /// Simulated seconds per wall second.
    pub real_time_factor: f64,
    /// The lock-step round (state published → barrier complete), one sample per tick.
    pub round: Stats,
    /// Every stage of latency.json (overall).
    pub stages: BTreeMap<String, Stats>,
    /// CDF points `[µs, fraction]` per stage (for the plots; not in bench.json).
    #[serde(skip)]
    pub cdf: BTreeMap<String, Vec<[f64; 2]>>,
    /// The run directory.
    pub dir: PathBuf,
}

/// (c) One point of the scaling curve.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScalingPoint {
    /// Followers.
    pub n: usize,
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
}

impl ScalingPoint {
    /// The point of a run with `n` followers.
    pub fn from_run(n: usize, run: &LockstepRun) -> Self {
        Self {
            n,
            round_p50_us: run.round.p50_us,
            round_p99_us: run.round.p99_us,
            per_follower_us: run.round.p50_us / n.max(1) as f64,
            ticks_per_s: run.ticks_per_s,
            ticks: run.ticks,
        }
    }
}

/// (d) The paced run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PacedFigures {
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
    /// Scheduling policy asked for (`SCHED_OTHER` or `SCHED_FIFO <prio>`).
    pub sched: String,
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
    /// Scheduling policy asked for (`SCHED_OTHER` or `SCHED_FIFO <prio>`).
    pub sched: String,
}

/// (d) Paced jitter next to cyclictest.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct JitterFigures {
    /// The paced lock-step run.
    pub paced: Option<PacedFigures>,
    /// cyclictest at the same interval; `None` when it is not installed.
    pub cyclictest: Option<CyclictestFigures>,
    /// `"cyclictest not installed"` when it is not.
    pub note: Option<String>,
}

/// One target of issue 4: a ratio of two figures of this run against a threshold.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Target {
    /// Short name.
    pub name: String,
    /// What is divided by what.
    pub definition: String,
    /// The ratio measured; `None` when a figure is missing (part not run, tool not installed).
    pub ratio: Option<f64>,
    /// `<=` or `>=`.
    pub comparison: String,
    /// The threshold.
    pub threshold: f64,
    /// Whether the ratio meets the threshold; `None` when it could not be computed.
    pub met: Option<bool>,
    /// Why a ratio is missing, or what it is made of.
    pub note: String,
}

impl Target {
    fn new(
        name: &str,
        definition: &str,
        ratio: Option<f64>,
        comparison: &str,
        threshold: f64,
        note: String,
    ) -> Self {
        let ratio = ratio.filter(|r| r.is_finite());
        let met = ratio.map(|r| {
            if comparison == "<=" {
                r <= threshold
            } else {
                r >= threshold
            }
        });
        Self {
            name: name.into(),
            definition: definition.into(),
            ratio,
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
    /// (d) paced jitter and cyclictest.
    pub jitter: JitterFigures,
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
            },
            pingpong: Vec::new(),
            lockstep: Vec::new(),
            scaling: Vec::new(),
            jitter: JitterFigures::default(),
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

    /// Computes the five targets of issue 4 from the figures measured.
    pub fn compute_targets(&mut self) {
        let w = DEFAULT_WAIT;
        let not_run = |what: &str| format!("{what} not run");
        let mut t = Vec::new();
        // 1. Round p50 <= 3x the raw iceoryx2 round trip (same wait strategy).
        let (ice, ping) = (self.run("iceoryx2", w), self.ping("iceoryx2", w));
        t.push(Target::new(
            "round vs raw hop",
            &format!("iceoryx2 paper round p50 / raw iceoryx2 ping-pong RTT p50 ({w})"),
            ice.zip(ping).map(|(r, p)| r.round.p50_us / p.rtt.p50_us),
            "<=",
            3.0,
            match ice.zip(ping) {
                Some((r, p)) => format!("{:.1} us / {:.1} us", r.round.p50_us, p.rtt.p50_us),
                None => not_run("latency part"),
            },
        ));
        // 2. iceoryx2 round >= 3x faster than the UDS round.
        let uds = self.run("uds", w);
        t.push(Target::new(
            "iceoryx2 vs UDS",
            &format!("UDS paper round p50 / iceoryx2 paper round p50 ({w})"),
            uds.zip(ice).map(|(u, i)| u.round.p50_us / i.round.p50_us),
            ">=",
            3.0,
            match uds.zip(ice) {
                Some((u, i)) => format!("{:.1} us / {:.1} us", u.round.p50_us, i.round.p50_us),
                None => not_run("latency part"),
            },
        ));
        // 3. Per-follower cost at the largest N <= 1.5x that at the smallest.
        let (first, last) = (self.scaling.first(), self.scaling.last());
        let pair = first.zip(last).filter(|(a, b)| a.n < b.n);
        t.push(Target::new(
            "per-follower cost",
            &match pair {
                Some((a, b)) => format!("(round p50 / N) at N={} / at N={}", b.n, a.n),
                None => "(round p50 / N) at N=64 / at N=4".into(),
            },
            pair.map(|(a, b)| b.per_follower_us / a.per_follower_us),
            "<=",
            1.5,
            match pair {
                Some((a, b)) => {
                    format!("{:.2} us / {:.2} us", b.per_follower_us, a.per_follower_us)
                }
                None => not_run("scaling part"),
            },
        ));
        // 4. Paced 1 kHz jitter p99 <= cyclictest p99.
        let paced = self.jitter.paced.as_ref();
        let cyc = self.jitter.cyclictest.as_ref();
        t.push(Target::new(
            "paced jitter vs cyclictest",
            "paced 1 kHz tick-start lateness p99 / cyclictest p99 (1 ms interval)",
            paced
                .zip(cyc)
                .map(|(p, c)| p.start_late.p99_us / c.p99_us.max(1.0)),
            "<=",
            1.0,
            match (paced, cyc) {
                (Some(p), Some(c)) => format!("{:.1} us / {:.1} us", p.start_late.p99_us, c.p99_us),
                (Some(_), None) => "cyclictest not installed".into(),
                _ => not_run("jitter part"),
            },
        ));
        // 5. Paper lock-step >= 20x real time (iceoryx2, default wait).
        t.push(Target::new(
            "faster than real time",
            &format!("simulated s / wall s, paper lock-step, iceoryx2 {w}"),
            ice.map(|r| r.real_time_factor),
            ">=",
            20.0,
            match ice {
                Some(r) => format!(
                    "{} ticks in {:.2} s wall ({:.0} ticks/s)",
                    r.ticks, r.wall_time_s, r.ticks_per_s
                ),
                None => not_run("latency part"),
            },
        ));
        self.targets = t;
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
        if !self.pingpong.is_empty() {
            let _ = writeln!(m, "## (a) Raw two-process ping-pong (round trip)\n");
            let _ = writeln!(m, "| transport | wait | p50 | p90 | p99 | max | samples |\n|---|---|---:|---:|---:|---:|---:|");
            for p in &self.pingpong {
                let r = &p.rtt;
                let _ = writeln!(
                    m,
                    "| {} | {} | {:.2} | {:.2} | {:.2} | {:.1} | {} |",
                    p.transport, p.wait, r.p50_us, r.p90_us, r.p99_us, r.max_us, r.count
                );
            }
            let _ = writeln!(m);
        }
        if !self.lockstep.is_empty() {
            let _ = writeln!(m, "## (b) Lock-step round of the paper scenario\n");
            let _ = writeln!(m, "Round = state published → barrier complete (one sample per tick). `/ RTT` = round p50 over the raw ping-pong p50 of the same transport and wait.\n");
            let _ = writeln!(m, "| transport | wait | sim s | round p50 | round p99 | state hop p50 | share wait p50 | cmd hop p50 | ticks/s | × real time | / RTT |\n|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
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
                        "| {transport} | {wait} | {} | {:.1} | {:.1} | {} | {} | {} | {:.0} | {:.1} | {rtt} |",
                        r.duration_s, r.round.p50_us, r.round.p99_us, st("state_hop"), st("share_wait"), st("cmd_hop"), r.ticks_per_s, r.real_time_factor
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
                "## (c) Scaling (generated trees, iceoryx2, {DEFAULT_WAIT})\n"
            );
            let _ = writeln!(m, "| N | round p50 | round p99 | per follower (p50 / N) | ticks/s |\n|---:|---:|---:|---:|---:|");
            for s in &self.scaling {
                let _ = writeln!(
                    m,
                    "| {} | {:.1} | {:.1} | {:.2} | {:.0} |",
                    s.n, s.round_p50_us, s.round_p99_us, s.per_follower_us, s.ticks_per_s
                );
            }
            let _ = writeln!(m);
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
                Some(c) => {
                    let _ = writeln!(
                        m,
                        "| cyclictest, wake-up latency ({}) | {:.0} | - | {:.0} | {:.0} | {} | `{}` |",
                        c.sched, c.p50_us, c.p99_us, c.max_us, c.samples, c.command
                    );
                }
                None => {
                    let _ = writeln!(
                        m,
                        "| cyclictest | - | - | - | - | - | cyclictest not installed |"
                    );
                }
            }
            let _ = writeln!(m);
        }
        let _ = writeln!(m, "## Targets (measured in this run, not asserted)\n");
        let _ = writeln!(
            m,
            "| target | ratio | threshold | verdict | figures |\n|---|---:|---|---|---|"
        );
        for t in &self.targets {
            let ratio = t.ratio.map_or("-".to_string(), |r| format!("{r:.2}"));
            let _ = writeln!(
                m,
                "| {}: {} | {ratio} | {} {} | **{}** | {} |",
                t.name,
                t.definition,
                t.comparison,
                t.threshold,
                t.verdict(),
                t.note
            );
        }
        m
    }

    /// The targets as printable lines.
    pub fn target_lines(&self) -> Vec<String> {
        self.targets
            .iter()
            .map(|t| {
                let ratio = t.ratio.map_or("n/a".to_string(), |r| format!("{r:.2}"));
                format!(
                    "{:<28} {ratio:>8} (target {} {}) {:<8} {}",
                    t.name,
                    t.comparison,
                    t.threshold,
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
