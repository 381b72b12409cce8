//! The `ptswarm` command line: thin wrappers around the library crates.
//!
//! # Layout
//! - `lib.rs`: argument parsing (clap) and dispatch.
//! - [`launch`]: the launcher that spawns and supervises plant, leader and followers.
//! - [`multihost`]: the Zenoh endpoints and host placement `launch` hands its children.
//! - [`limits`]: open-file limits a swarm of N needs, raised or refused before anything starts.
//! - [`roles`]: the `plant`, `leader` and `follower` subcommands over iceoryx2 or UDS.
//! - [`rt`]: `--transport`, `--rt-priority`, `--cpu`, `--mlock`.
//! - [`inject`]: the plant's fault injector (signals to the launcher's PIDs).
//!
//! Logs go through `tracing` to stderr ([`init_logging`]: level `info` unless `RUST_LOG` says
//! otherwise, e.g. `RUST_LOG=debug` or `RUST_LOG=ptswarm_runtime=warn`). Refusals of bad input
//! (exit code 2) are plain `error: ...` lines, not logs.
//! - [`bench`](mod@bench): `ptswarm bench` (the ptswarm-bench crate).
//! - [`monitor`]: live telemetry.
//! - [`sweep`]: `ptswarm sweep`, parameter studies over any scenario key.
#![warn(missing_docs)]

/// `println!` that drops the line instead of panicking when stdout is closed
/// (`ptswarm launch ... | head -1`): what the command does does not depend on anyone reading
/// its messages, and a launcher that panicked there left no run behind (exit 101).
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($arg)*);
    }};
}

/// `print!` that drops the text instead of panicking when stdout is closed (see `say!`).
macro_rules! put {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let mut out = std::io::stdout();
        let _ = write!(out, $($arg)*);
        let _ = out.flush();
    }};
}

/// `eprintln!` that drops the line instead of panicking when stderr is closed (see `say!`).
macro_rules! esay {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($arg)*);
    }};
}

pub mod bench;
pub mod cpu;
pub mod inject;
pub mod launch;
pub mod limits;
pub mod monitor;
pub mod multihost;
pub mod relay;
pub mod roles;
pub mod rt;
pub mod sweep;

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::Arc;

use clap::{Args, Parser, Subcommand, ValueEnum};
use ptswarm_scenario::Scenario;

/// Zero-copy multi-process quadrotor swarm runtime (Wang et al., Drones 2025).
#[derive(Debug, Parser)]
#[command(name = "ptswarm", version)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Load and validate a scenario file; print the graph's summary.
    Check {
        /// Scenario file (TOML).
        topology: PathBuf,
        /// Print only the follower names, one per line (for scripts).
        #[arg(long)]
        list_followers: bool,
    },
    /// Run a scenario in one process (the reference run).
    Sim {
        /// Scenario file (TOML).
        topology: PathBuf,
        /// Output directory.
        #[arg(long, default_value = "runs/sim")]
        out: PathBuf,
        #[command(flatten)]
        common: CommonRun,
    },
    /// Run a scenario as a multi-process swarm: plant, leader and one process per follower.
    Launch(launch::LaunchArgs),
    /// The clock/plant process (steps the whole swarm, writes the run's outputs).
    Plant(roles::PlantArgs),
    /// The virtual-leader process.
    Leader(roles::PeerArgs),
    /// One follower process.
    Follower(roles::FollowerArgs),
    /// The relay of a host with `relay = true`: carries every edge between its roles and the
    /// other hosts (`launch --host` starts it).
    #[command(hide = true)]
    Relay(relay::RelayArgs),
    /// Convert a finished run directory (trace.bin + summary.json) for other tools.
    Export {
        /// Run directory.
        run_dir: PathBuf,
        /// Write `<run-dir>/trace.mcap`, the Foxglove recording (the only format so far).
        #[arg(long)]
        mcap: bool,
        /// Scenario file of the run, for the communication graph drawn in /scene (the trace
        /// does not hold it).
        #[arg(long)]
        topology: Option<PathBuf>,
        /// Record one tick in K.
        #[arg(long, value_name = "K", default_value_t = 1)]
        mcap_every: u64,
    },
    /// Write plots and report.md for a finished run directory.
    Report {
        /// Run directory (holds trace.bin and summary.json).
        run_dir: PathBuf,
    },
    /// Parameter sweep: run the cartesian product of `--set KEY=V1,V2,...` in parallel and
    /// tabulate and plot formation error, settle time, bounds and separation per run.
    Sweep(sweep::SweepArgs),
    /// Scenario-file tools.
    Topology {
        #[command(subcommand)]
        command: TopologyCommand,
    },
    /// Live telemetry of a running swarm (tick, real-time factor, formation errors, losses).
    Monitor(monitor::MonitorArgs),
    /// Remove the iceoryx2 resources (nodes, ports, segments) of processes that died.
    Clean,
    /// Benchmark: raw ping-pong floors, lock-step rounds over iceoryx2 and UDS, scaling,
    /// paced jitter vs cyclictest, several hosts; writes bench.json, bench.md and plots.
    Bench(bench::BenchArgs),
    /// Raw ping-pong server over a transport, or plain TCP with --tcp (used by `bench`).
    #[command(hide = true)]
    PingPongServer(PingPongArgs),
    /// Raw ping-pong client: writes `{"rtts_ns": [...]}` to --out (used by `bench` between
    /// test hosts, where the client cannot run in the bench's own process).
    #[command(hide = true)]
    PingPongClient {
        /// Both sides' options.
        #[command(flatten)]
        side: PingPongArgs,
        /// Recorded round trips (after 10 % warm-up).
        #[arg(long, default_value_t = 10_000)]
        iterations: usize,
        /// The JSON file of the round trips.
        #[arg(long)]
        out: PathBuf,
    },
    /// Event-only ping-pong server: ipc-event or sem-event (used by `bench`).
    #[command(hide = true)]
    EventPingPongServer {
        /// Run id.
        #[arg(long)]
        run_id: String,
        /// Event implementation: ipc-event or sem-event.
        #[arg(long)]
        kind: String,
    },
}

/// The options of both sides of the raw ping-pong.
#[derive(Debug, Clone, clap::Args)]
struct PingPongArgs {
    /// Run id (the same on both sides).
    #[arg(long)]
    run_id: String,
    /// Wait strategy.
    #[arg(long, default_value = "spin")]
    wait: String,
    /// Transport (Zenoh: the session's endpoints from PTSWARM_ZENOH_LISTEN/CONNECT).
    #[arg(long, value_enum, default_value_t = rt::TransportKind::Iceoryx2)]
    transport: rt::TransportKind,
    /// Plain TCP (std::net, TCP_NODELAY) instead of a transport: the server listens on this
    /// `<ip>:<port>` and echoes one client, the client connects to it.
    #[arg(long, value_name = "ADDR")]
    tcp: Option<String>,
}

#[derive(Debug, Subcommand)]
enum TopologyCommand {
    /// Write a valid generated scenario file.
    Generate {
        /// Graph shape.
        #[arg(long, value_enum)]
        kind: Kind,
        /// Number of followers.
        #[arg(long)]
        n: usize,
        /// Seed (random graphs).
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Output file.
        #[arg(long)]
        out: PathBuf,
    },
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum Kind {
    Chain,
    Ring,
    Star,
    Tree,
    Random,
}

/// Options shared by `sim` and `launch`.
#[derive(Debug, Clone, Args)]
pub struct CommonRun {
    /// Do not write the plots and report.md at the end of the run.
    #[arg(long)]
    pub no_report: bool,
    /// Override the scenario's duration (s).
    #[arg(long)]
    pub duration: Option<f64>,
    /// The Foxglove recording.
    #[command(flatten)]
    pub mcap: McapArgs,
}

/// `--no-mcap` and `--mcap-every`: the Foxglove recording `trace.mcap` of a run.
#[derive(Debug, Clone, Default, Args)]
pub struct McapArgs {
    /// Do not write trace.mcap (the scenario's `[run] mcap = false` does the same).
    #[arg(long)]
    pub no_mcap: bool,
    /// Record one tick in K into trace.mcap (default: the scenario's `[run] mcap_every`).
    #[arg(long, value_name = "K")]
    pub mcap_every: Option<u64>,
}

impl McapArgs {
    /// Applies the flags to `scenario.run`.
    pub fn apply(&self, scenario: &mut Scenario) -> Result<(), ExitCode> {
        if self.no_mcap {
            scenario.run.mcap = false;
        }
        if let Some(k) = self.mcap_every {
            if k == 0 {
                esay!("error: --mcap-every 0: must be >= 1 (--no-mcap turns it off)");
                return Err(ExitCode::from(2));
            }
            scenario.run.mcap_every = k;
        }
        Ok(())
    }

    /// The same flags, for a child process.
    pub fn forward(&self) -> Vec<String> {
        let mut v = Vec::new();
        if self.no_mcap {
            v.push("--no-mcap".to_string());
        }
        if let Some(k) = self.mcap_every {
            v.extend(["--mcap-every".to_string(), k.to_string()]);
        }
        v
    }
}

/// Loads a scenario or prints the error (file:line: field: message) and returns exit code 2.
pub fn load_scenario(path: &Path) -> Result<Scenario, ExitCode> {
    Scenario::load(path).map_err(|e| {
        esay!("error: {e}");
        ExitCode::from(2)
    })
}

/// Applies `--duration` and the `trace.mcap` options.
pub fn apply_common(scenario: &mut Scenario, common: &CommonRun) -> Result<(), ExitCode> {
    apply_duration(scenario, common.duration)?;
    common.mcap.apply(scenario)
}

/// Applies `--duration` (when given): a positive multiple of the scenario's `dt`, else the
/// error is printed and exit code 2 returned.
pub fn apply_duration(scenario: &mut Scenario, duration: Option<f64>) -> Result<(), ExitCode> {
    if let Some(d) = duration {
        let ticks = d / scenario.dt;
        if !(d > 0.0 && d.is_finite()) || (ticks - ticks.round()).abs() > 1e-6 {
            esay!(
                "error: --duration {d}: must be a positive multiple of dt = {}",
                scenario.dt
            );
            return Err(ExitCode::from(2));
        }
        scenario.duration = d;
    }
    Ok(())
}

/// A flag set by Ctrl-C or SIGTERM (ctrlc with the `termination` feature).
pub fn shutdown_flag() -> Arc<AtomicBool> {
    let flag = Arc::new(AtomicBool::new(false));
    let f = flag.clone();
    let _ = ctrlc::set_handler(move || f.store(true, Ordering::SeqCst));
    flag
}

/// How many times Ctrl-C or SIGTERM arrived (the first asks for a clean stop, a second one
/// for an immediate one).
pub fn shutdown_count() -> Arc<AtomicU32> {
    let count = Arc::new(AtomicU32::new(0));
    let c = count.clone();
    let _ = ctrlc::set_handler(move || {
        c.fetch_add(1, Ordering::SeqCst);
    });
    count
}

/// A progress bar over `ticks` when stderr is a terminal, hidden otherwise.
pub fn progress_bar(ticks: u64) -> indicatif::ProgressBar {
    use std::io::IsTerminal;
    if !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let pb = indicatif::ProgressBar::new(ticks);
    pb.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} ticks ({per_sec}, eta {eta})",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    pb
}

/// Writes the report of `dir` unless disabled, printing where it went.
pub fn maybe_report(dir: &Path, disabled: bool) {
    if disabled {
        return;
    }
    match write_report(dir) {
        Ok(files) => say!(
            "report: {} files, see {}",
            files.len(),
            dir.join("report.md").display()
        ),
        Err(e) => esay!("warning: report not written: {e}"),
    }
}

/// Writes the plots and report.md of a run directory.
pub fn write_report(dir: &Path) -> Result<Vec<PathBuf>, String> {
    ptswarm_report::write_report(dir).map_err(|e| e.to_string())
}

/// Prints the summary table of a finished run.
pub fn print_summary(summary: &ptswarm_eval::RunSummary) {
    put!("{}", summary.print_table());
}

/// `ptswarm export <run-dir> --mcap`.
fn export(run_dir: &Path, mcap: bool, topology: Option<&Path>, every: u64) -> ExitCode {
    if !mcap {
        esay!("error: export: choose a format (--mcap)");
        return ExitCode::from(2);
    }
    if every == 0 {
        esay!("error: --mcap-every 0: must be >= 1");
        return ExitCode::from(2);
    }
    let scenario = match topology.map(load_scenario).transpose() {
        Ok(s) => s,
        Err(code) => return code,
    };
    let options = ptswarm_foxglove::McapOptions {
        every,
        ..ptswarm_foxglove::McapOptions::default()
    };
    match ptswarm_foxglove::export_run(run_dir, scenario.as_ref(), options) {
        Ok(path) => {
            say!("{}", path.display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            esay!("error: export of {}: {e}", run_dir.display());
            ExitCode::FAILURE
        }
    }
}

/// Installs the process's log subscriber once: `tracing` events to stderr, filtered by
/// `RUST_LOG` (default `info`), coloured only on a terminal. Later calls do nothing.
pub fn init_logging() {
    use std::io::IsTerminal;
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .with_target(false)
        .try_init();
}

/// Entry point of the `ptswarm` binary.
pub fn main() -> ExitCode {
    init_logging();
    // Backends' own logs: errors only unless the user asks for more.
    ptswarm_transports::init_backend_logs();
    let cli = Cli::parse();
    match cli.command {
        Command::Check {
            topology,
            list_followers,
        } => match load_scenario(&topology) {
            Ok(s) if list_followers => {
                for f in &s.followers {
                    say!("{}", f.name);
                }
                ExitCode::SUCCESS
            }
            Ok(s) => {
                say!(
                    "{}: ok ({} followers, {} ticks of {} s, protocol {})",
                    topology.display(),
                    s.followers.len(),
                    s.ticks(),
                    s.dt,
                    s.protocol.as_str()
                );
                say!("{}", s.graph_summary());
                ExitCode::SUCCESS
            }
            Err(code) => code,
        },
        Command::Sim {
            topology,
            out,
            common,
        } => {
            let mut scenario = match load_scenario(&topology) {
                Ok(s) => s,
                Err(code) => return code,
            };
            if let Err(code) = apply_common(&mut scenario, &common) {
                return code;
            }
            let pb = progress_bar(scenario.ticks());
            let started = std::time::Instant::now();
            let result = ptswarm_runtime::sim::run_sim(&scenario, &out, |k| {
                if k % 100 == 0 {
                    pb.set_position(k);
                }
            });
            pb.finish_and_clear();
            match result {
                Ok(summary) => {
                    print_summary(&summary);
                    say!(
                        "sim: {} ticks in {:.2} s wall; results in {}",
                        scenario.ticks(),
                        started.elapsed().as_secs_f64(),
                        out.display()
                    );
                    maybe_report(&out, common.no_report);
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    esay!("error: sim failed: {e}");
                    ExitCode::FAILURE
                }
            }
        }
        Command::Launch(args) => launch::launch(args),
        Command::Plant(args) => roles::plant(args),
        Command::Leader(args) => roles::leader(args),
        Command::Follower(args) => roles::follower(args),
        Command::Relay(args) => relay::relay(args),
        Command::Export {
            run_dir,
            mcap,
            topology,
            mcap_every,
        } => export(&run_dir, mcap, topology.as_deref(), mcap_every),
        Command::Report { run_dir } => match write_report(&run_dir) {
            Ok(files) => {
                for f in &files {
                    say!("{}", f.display());
                }
                ExitCode::SUCCESS
            }
            Err(e) => {
                esay!("error: report of {}: {e}", run_dir.display());
                ExitCode::from(2)
            }
        },
        Command::Topology {
            command: TopologyCommand::Generate { kind, n, seed, out },
        } => {
            let kind = match kind {
                Kind::Chain => ptswarm_scenario::GraphKind::Chain,
                Kind::Ring => ptswarm_scenario::GraphKind::Ring,
                Kind::Star => ptswarm_scenario::GraphKind::Star,
                Kind::Tree => ptswarm_scenario::GraphKind::Tree,
                Kind::Random => ptswarm_scenario::GraphKind::Random,
            };
            if n == 0 || n > ptswarm_scenario::MAX_FOLLOWERS {
                esay!(
                    "error: --n {n}: must be 1..={}",
                    ptswarm_scenario::MAX_FOLLOWERS
                );
                return ExitCode::from(2);
            }
            let text = ptswarm_scenario::generate(kind, n, seed);
            if let Err(e) = std::fs::write(&out, text) {
                esay!("error: cannot write {}: {e}", out.display());
                return ExitCode::from(2);
            }
            match Scenario::load(&out) {
                Ok(_) => {
                    say!("wrote {}", out.display());
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    esay!("error: generated file does not validate (a bug): {e}");
                    ExitCode::FAILURE
                }
            }
        }
        Command::Monitor(args) => monitor::monitor(args),
        Command::Sweep(args) => sweep::sweep(args),
        Command::Clean => {
            for kind in rt::TransportKind::PROCESS_BACKENDS {
                let n = ptswarm_transports::cleanup_stale(kind);
                say!("clean: {kind}: removed what {n} dead processes left behind");
            }
            ExitCode::SUCCESS
        }
        Command::Bench(args) => bench::bench(args),
        Command::PingPongServer(PingPongArgs {
            tcp: Some(addr), ..
        }) => match ptswarm_bench::tcp::tcp_ping_pong_server(&addr) {
            Ok(n) => {
                say!("tcp ping-pong server: {n} pings echoed");
                ExitCode::SUCCESS
            }
            Err(e) => {
                esay!("error: tcp ping-pong server: {e}");
                ExitCode::FAILURE
            }
        },
        Command::PingPongServer(PingPongArgs {
            run_id,
            wait,
            transport,
            tcp: None,
        }) => roles::ping_pong_server(&run_id, &wait, transport),
        Command::PingPongClient {
            side,
            iterations,
            out,
        } => ping_pong_client(&side, iterations, &out),
        Command::EventPingPongServer { run_id, kind } => event_ping_pong_server(&run_id, &kind),
    }
}

/// Hidden `ping-pong-client`: `iterations` round trips to the server over `side.transport`
/// (or plain TCP to `side.tcp`), written to `out` as `{"transport", "wait", "rtts_ns"}`.
fn ping_pong_client(side: &PingPongArgs, iterations: usize, out: &std::path::Path) -> ExitCode {
    let PingPongArgs {
        run_id,
        wait,
        transport,
        tcp,
    } = side;
    let (transport, tcp) = (*transport, tcp.as_deref());
    let rtts = match tcp {
        Some(addr) => ptswarm_bench::tcp::tcp_ping_pong_client(addr, iterations),
        None => match wait.parse() {
            Ok(w) => ptswarm_transports::ping_pong_client(transport, run_id, w, iterations)
                .map_err(|e| e.to_string()),
            Err(e) => {
                esay!("error: --wait {wait}: {e}");
                return ExitCode::from(2);
            }
        },
    };
    let rtts = match rtts {
        Ok(r) => r,
        Err(e) => {
            esay!("error: ping-pong client: {e}");
            return ExitCode::FAILURE;
        }
    };
    let doc = serde_json::json!({
        "transport": if tcp.is_some() { "tcp" } else { transport.as_str() },
        "wait": wait,
        "rtts_ns": rtts,
    });
    match std::fs::write(out, doc.to_string()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            esay!("error: cannot write {}: {e}", out.display());
            ExitCode::from(2)
        }
    }
}

/// `ptswarm event-ping-pong-server`.
fn event_ping_pong_server(run_id: &str, kind: &str) -> ExitCode {
    let kind: ptswarm_bench::event::EventKind = match kind.parse() {
        Ok(k) => k,
        Err(e) => {
            esay!("error: --kind: {e}");
            return ExitCode::from(2);
        }
    };
    match ptswarm_bench::event::event_ping_pong_server(kind, run_id) {
        Ok(n) => {
            say!("event ping-pong server: {n} pings echoed");
            ExitCode::SUCCESS
        }
        Err(e) => {
            esay!("error: event ping-pong server: {e}");
            ExitCode::FAILURE
        }
    }
}
