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
    /// Run only these parts (repeatable): latency (ping-pong + lock-step), scaling, jitter.
    #[arg(long, value_parser = ["latency", "scaling", "jitter"])]
    pub only: Vec<String>,
    /// The paper scenario (lock-step and jitter parts).
    #[arg(long, default_value = "topologies/paper.toml")]
    pub topology: PathBuf,
    /// Run the jitter part under SCHED_FIFO at this priority (the paced swarm with
    /// `--rt-priority N`, cyclictest with `-p N`); default: both SCHED_OTHER.
    #[arg(long, value_parser = clap::value_parser!(i32).range(1..=99))]
    pub rt_priority: Option<i32>,
}

/// `ptswarm bench`.
pub fn bench(args: BenchArgs) -> ExitCode {
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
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
    if !args.only.is_empty() {
        let mut parts = Parts {
            latency: false,
            scaling: false,
            jitter: false,
        };
        for name in &args.only {
            let p = Parts::only(name).with_context(|| format!("unknown part {name:?}"))?;
            parts.latency |= p.latency;
            parts.scaling |= p.scaling;
            parts.jitter |= p.jitter;
        }
        opts.parts = parts;
    }
    let report =
        run_bench(&opts).with_context(|| format!("bench into {} failed", args.out.display()))?;
    print!("{}", report.markdown);
    println!();
    println!("targets (ratios measured in this run, not asserted):");
    for line in report.target_lines() {
        println!("  {line}");
    }
    println!("wrote:");
    for f in &report.files {
        println!("  {}", f.display());
    }
    Ok(())
}
