//! `ptswarm bench`: runs [`ptswarm_bench::run_bench`] with this binary as the child processes and
//! prints the tables and the targets.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::Args;
use ptswarm_bench::{run_bench, BenchOptions, Parts};

/// Arguments of `ptswarm bench`.
#[derive(Debug, Clone, Args)]
pub struct BenchArgs {
    /// Output directory: bench.json, bench.md, PNG plots, logs/ and runs/.
    #[arg(long, default_value = "runs/bench")]
    pub out: PathBuf,
    /// A small version: few iterations, N up to 16, 1 s runs.
    #[arg(long)]
    pub quick: bool,
    /// Run only these parts (repeatable): latency (ping-pong + lock-step + controller step),
    /// scaling, jitter (paced runs and their levers, with paced64), paced64 (only the paced
    /// tree of 64 followers and its cyclictest), levers (back to back: the event-only
    /// ping-pong of iceoryx2's ipc event vs iceoryx2-cal's semaphore event with
    /// `blocking_wait`, without and with `/dev/cpu_dma_latency` held at 0; CPU affinity,
    /// `launch --pin` and `--no-pin`, and the adaptive `--wait auto`, in lock-step
    /// on the paper scenario and a tree of 64 followers and paced at 1 kHz on the paper
    /// scenario; bench.json `levers`), multihost (issue 11: the raw round trip between two
    /// test hosts over plain TCP and Zenoh, the lock-step round of the paper scenario with 0,
    /// 2 and 4 followers on the second host, a tree of 64 followers split over both, next to
    /// the paper scenario on one host over iceoryx2 and all-Zenoh; the test hosts are network
    /// namespaces and need root, else those rows are skipped; bench.json `multihost`).
    #[arg(long, value_parser = ["latency", "scaling", "jitter", "paced64", "levers", "multihost"])]
    pub only: Vec<String>,
    /// The paper scenario (lock-step and jitter parts).
    #[arg(long, default_value = "topologies/paper.toml")]
    pub topology: PathBuf,
    /// Run the jitter part's paced swarms with `--rt-priority N` (0: SCHED_OTHER); default:
    /// what `launch` picks (SCHED_FIFO 20 for the paper scenario where permitted, SCHED_OTHER
    /// for the tree of 64). Each cyclictest runs under the policy of the swarm it is compared
    /// with (`-p`).
    #[arg(long, value_parser = clap::value_parser!(i32).range(0..=99))]
    pub rt_priority: Option<i32>,
    /// Do not hold `/dev/cpu_dma_latency` at 0 in the headline paced runs (and run cyclictest
    /// with `--laptop`); the lever rows measure the other setting anyway.
    #[arg(long)]
    pub no_dma_latency: bool,
    /// Simulated seconds of the paced tree of 64 followers (`jitter.paced_64`; default 10, 1
    /// with --quick). `scripts/bench_paced_64.sh` runs 60.
    #[arg(long, value_name = "SECONDS", value_parser = positive_seconds)]
    pub paced_64_s: Option<f64>,
    /// The test-host script of the multihost part (default: scripts/lib/testhosts.sh of the
    /// repository, found from the current directory, the binary or the scenario).
    #[arg(long, value_name = "PATH")]
    pub testhosts: Option<PathBuf>,
    /// Keep every run's trace.bin, trace.csv and trace.mcap under runs/ (default: removed once
    /// the run's figures are read; summary.json and latency.json stay). A full bench writes
    /// about 9 GB of traces.
    #[arg(long)]
    pub keep_traces: bool,
    /// Run every lock-step and paced configuration of the latency, scaling and jitter parts
    /// K times, in rounds (each configuration once per round, so its runs are spread over the
    /// bench, not back to back), and report for each the run of median ticks/s (lock-step)
    /// or median round p99 (paced); bench.json `repeats` has every run's figure. An odd K
    /// gives a true median. The controller step is timed after each round of the lock-step
    /// runs (the median is reported); the ping-pong floors, the paced tree of 64, the levers
    /// and the hosts run once.
    #[arg(long, default_value_t = 1, value_name = "K", value_parser = clap::value_parser!(u16).range(1..=99))]
    pub repeat: u16,
}

/// A positive, finite number of seconds (clap refuses anything else with exit code 2, before
/// the bench starts).
fn positive_seconds(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!("expected a positive number of seconds, got {s:?}")),
    }
}

/// `ptswarm bench`.
pub fn bench(args: BenchArgs) -> ExitCode {
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            esay!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(args: &BenchArgs) -> anyhow::Result<()> {
    let exe = std::env::current_exe().context("cannot locate the running ptswarm binary")?;
    let mut opts = BenchOptions::new(exe, &args.topology, &args.out);
    if args.quick {
        opts = opts.quick();
    }
    opts.jitter_rt_priority = args.rt_priority;
    opts.dma_latency = !args.no_dma_latency;
    opts.testhosts = args.testhosts.clone();
    opts.keep_traces = args.keep_traces;
    opts.repeat = usize::from(args.repeat);
    // Ctrl-C / SIGTERM: stop the children by PID and remove the test hosts, then fail.
    opts.stop = Some(crate::shutdown_flag());
    if let Some(secs) = args.paced_64_s {
        opts.sizes.paced_64_s = secs;
    }
    if !args.only.is_empty() {
        let mut parts = Parts::NONE;
        for name in &args.only {
            let p = Parts::only(name).with_context(|| format!("unknown part {name:?}"))?;
            parts.latency |= p.latency;
            parts.scaling |= p.scaling;
            parts.jitter |= p.jitter;
            parts.paced64 |= p.paced64;
            parts.levers |= p.levers;
            parts.multihost |= p.multihost;
        }
        opts.parts = parts;
    }
    let report =
        run_bench(&opts).with_context(|| format!("bench into {} failed", args.out.display()))?;
    put!("{}", report.markdown);
    say!();
    say!("targets (goals of issues 12 and 11, figures measured in this run, not asserted):");
    for line in report.target_lines() {
        say!("  {line}");
    }
    say!("wrote:");
    for f in &report.files {
        say!("  {}", f.display());
    }
    Ok(())
}
