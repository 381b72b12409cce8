//! The `plant`, `leader` and `follower` subcommands: one role per OS process over iceoryx2
//! (default) or Unix sockets (`--transport uds`), endpoints from `ptswarm-transports`.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::Args;
use ptswarm_runtime::roles::{run_follower, run_leader, run_plant, PeerOptions, PlantOptions};
use ptswarm_runtime::RunError;
use ptswarm_scenario::{Neighbour, Scenario};
use ptswarm_transport::{Swarm, WaitStrategy};

use crate::rt::TransportKind;

use crate::{load_scenario, shutdown_flag};

/// Options of every role process.
#[derive(Debug, Clone, Args)]
pub struct PeerArgs {
    /// Scenario file (TOML).
    pub topology: PathBuf,
    /// Run id: the namespace `ptswarm/<run-id>/` of every service of the run.
    #[arg(long)]
    pub run_id: String,
    /// Wait strategy: spin, yield, block, hybrid[:µs], timed[:µs] or auto (default: the
    /// scenario's `[run] wait`).
    #[arg(long)]
    pub wait: Option<String>,
    /// Override the scenario's duration (s).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Tick rate: `max` (lock-step as fast as possible) or ticks per second (paced real time;
    /// default: the scenario's `[run] rate_hz`). The plant paces at it; the leader and the
    /// followers give it to a `timed` wait.
    #[arg(long, default_value = "max")]
    pub rate: String,
    /// A follower silent this long (ms) is declared hung by the plant; followers drop a
    /// silent in-neighbour after half of it (default: the scenario's `[run] tick_timeout_ms`).
    #[arg(long)]
    pub tick_timeout_ms: Option<f64>,
    /// Transport and real-time options.
    #[command(flatten)]
    pub rt: crate::rt::RtArgs,
    /// Leader and follower: write this process's dropped-sample counts to
    /// `<DIR>/drops-<name>.json` when it exits (`ptswarm launch` passes its `--out` and folds
    /// the files into summary.json; the plant reports its own there directly).
    #[arg(long, value_name = "DIR")]
    pub drops_dir: Option<PathBuf>,
}

/// The shape of `s`'s swarm that the transport sizes its channels by: the leader and every
/// follower of a run derive it from the same scenario.
fn swarm_shape(s: &Scenario) -> Swarm {
    Swarm::new(s.followers.len(), s.share_readers())
}

/// Writes `drops` to `--drops-dir`, if given, as `drops-<process>.json` (a failure only warns).
fn report_drops(peer: &PeerArgs, process: &str, drops: ptswarm_transport::DropCounters) {
    if let Some(dir) = &peer.drops_dir {
        if let Err(e) = ptswarm_runtime::drops::write_process_drops(dir, process, &drops) {
            tracing::warn!("dropped-sample counts not written: {e}");
        }
    }
}

/// The tick timeout: `--tick-timeout-ms`, else the scenario's, capped in paced mode at
/// max(50 periods, 100 ms) so a hung follower costs ~100 ticks, not hundreds.
pub fn tick_timeout(peer: &PeerArgs, s: &Scenario, rate_hz: Option<f64>) -> Duration {
    let ms = peer.tick_timeout_ms.unwrap_or(match rate_hz {
        Some(r) => s.run.tick_timeout_ms.min((50_000.0 / r).max(100.0)),
        None => s.run.tick_timeout_ms,
    });
    Duration::from_secs_f64(ms.max(1.0) / 1e3)
}

/// Options of the plant process.
#[derive(Debug, Clone, Args)]
pub struct PlantArgs {
    /// Options every role has.
    #[command(flatten)]
    pub peer: PeerArgs,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
    /// JSON object merged into summary.json (used by the launcher).
    #[arg(long, hide = true)]
    pub extra_json: Option<String>,
    /// Show a progress bar (when stderr is a terminal).
    #[arg(long)]
    pub progress: bool,
    /// Fault to inject, `kill:F2@10s=PID` (the launcher passes the target's PID).
    #[arg(long = "fault")]
    pub faults: Vec<String>,
    /// The Foxglove recording (the plant writes it).
    #[command(flatten)]
    pub mcap: crate::McapArgs,
}

/// Options of a follower process.
#[derive(Debug, Clone, Args)]
pub struct FollowerArgs {
    /// Options every role has.
    #[command(flatten)]
    pub peer: PeerArgs,
    /// Follower name, as in the scenario file (e.g. F3).
    #[arg(long)]
    pub id: String,
    /// Attach to a running swarm (re-initialise the observers from the current measurement).
    #[arg(long)]
    pub rejoin: bool,
}

/// A follower or leader gives up when the plant looks alive but sends nothing for this long
/// (a stopped plant); a dead plant is noticed within `PLANT_CHECK` (100 ms).
pub const IDLE_TIMEOUT: Duration = Duration::from_secs(10);

/// The scenario of a role process, with `--duration` applied.
pub fn role_scenario(peer: &PeerArgs) -> Result<Scenario, ExitCode> {
    let mut s = load_scenario(&peer.topology)?;
    crate::apply_common(
        &mut s,
        &crate::CommonRun {
            no_report: true,
            duration: peer.duration,
            mcap: crate::McapArgs::default(),
        },
    )?;
    if let Err(e) = ptswarm_msgs::ServiceNames::new(&peer.run_id) {
        esay!("error: --run-id {:?}: {e}", peer.run_id);
        return Err(ExitCode::from(2));
    }
    Ok(s)
}

/// The rate of `--rate`, or the scenario's `[run] rate_hz`; `None` = lock-step.
pub fn run_rate(peer: &PeerArgs, s: &Scenario) -> Result<Option<f64>, ExitCode> {
    Ok(parse_rate(&peer.rate)?.or(s.run.rate_hz))
}

/// The wait strategy of `--wait`, or the scenario's `[run] wait`, for a run at `rate_hz`
/// (`None` = lock-step): `auto` resolved, a `timed` wait given the run's period.
pub fn wait_strategy(
    peer: &PeerArgs,
    s: &Scenario,
    rate_hz: Option<f64>,
) -> Result<WaitStrategy, ExitCode> {
    let period = rate_hz.map(|r| Duration::from_secs_f64(1.0 / r));
    match requested_wait(peer.wait.as_deref(), s)? {
        Some(w) => Ok(w.with_period(period)),
        None => {
            // `launch` resolves `auto` for all its children (and passes `--wait`); a role
            // started alone does the same from the online CPUs (not its own affinity, which
            // `--cpu` may narrow), whether it may run under SCHED_FIFO and whether some
            // roles run on other hosts (`PTSWARM_REMOTE_ROLES`).
            let across_hosts = std::env::var(ptswarm_transports::routed::REMOTE_ENV)
                .is_ok_and(|v| !v.trim().is_empty());
            Ok(WaitStrategy::adaptive(
                s.followers.len() + 2,
                online_cpus(),
                period,
                crate::rt::fifo_available(peer.rt.rt_priority),
                across_hosts,
            ))
        }
    }
}

/// The CPUs online on this host (at least 1), whatever this process's affinity.
fn online_cpus() -> usize {
    // SAFETY: sysconf(3) has no preconditions.
    unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) }.max(1) as usize
}

/// The wait asked for: `--wait` if given, else the scenario's `[run] wait`; `None` = `auto`,
/// for the caller to resolve from the processes, CPUs and pacing
/// ([`WaitStrategy::adaptive`]). A bad `--wait` is reported on stderr.
pub fn requested_wait(cli: Option<&str>, s: &Scenario) -> Result<Option<WaitStrategy>, ExitCode> {
    match cli {
        Some("auto") => Ok(None),
        Some(w) => parse_wait(w).map(Some),
        None => Ok(scenario_wait(s)),
    }
}

/// Parses `--wait` (not `auto`, which the caller resolves), with the error on stderr.
pub fn parse_wait(w: &str) -> Result<WaitStrategy, ExitCode> {
    w.parse().map_err(|e| {
        esay!("error: --wait {w}: {e}");
        ExitCode::from(2)
    })
}

/// The wait strategy of the scenario's `[run] wait` (and `hybrid_spin_us`); `None` = `auto`.
pub fn scenario_wait(s: &Scenario) -> Option<WaitStrategy> {
    use ptswarm_scenario::WaitSetting;
    match s.run.wait {
        WaitSetting::Spin => Some(WaitStrategy::Spin),
        WaitSetting::Yield => Some(WaitStrategy::Yield),
        WaitSetting::Block => Some(WaitStrategy::Block),
        WaitSetting::Hybrid => Some(WaitStrategy::Hybrid {
            spin: Duration::from_micros(s.run.hybrid_spin_us),
        }),
        WaitSetting::Timed => Some(WaitStrategy::Timed {
            lead: WaitStrategy::DEFAULT_TIMED_LEAD,
            period: None,
        }),
        WaitSetting::Auto => None,
    }
}

/// Parses `--rate`.
pub fn parse_rate(rate: &str) -> Result<Option<f64>, ExitCode> {
    if rate == "max" {
        return Ok(None);
    }
    match rate.parse::<f64>() {
        Ok(r) if r.is_finite() && r > 0.0 && r <= 100_000.0 => Ok(Some(r)),
        _ => {
            esay!("error: --rate {rate}: expected `max` or a rate in Hz in (0, 100000]");
            Err(ExitCode::from(2))
        }
    }
}

fn exit_for(role: &str, e: &RunError) -> ExitCode {
    match e {
        RunError::Interrupted => {
            tracing::info!("{role}: interrupted");
            ExitCode::from(130)
        }
        _ => {
            tracing::error!("{role}: {e}");
            ExitCode::FAILURE
        }
    }
}

/// `ptswarm plant`.
pub fn plant(mut args: PlantArgs) -> ExitCode {
    let mut s = match role_scenario(&args.peer) {
        Ok(s) => s,
        Err(c) => return c,
    };
    if let Err(c) = args.mcap.apply(&mut s) {
        return c;
    }
    if let Err(c) =
        crate::limits::ensure_open_files(crate::limits::LimitRole::Plant, s.followers.len())
    {
        return c;
    }
    let rate_hz = match run_rate(&args.peer, &s) {
        Ok(r) => r,
        Err(c) => return c,
    };
    let wait = match wait_strategy(&args.peer, &s, rate_hz) {
        Ok(w) => w,
        Err(c) => return c,
    };
    let extra = match args
        .extra_json
        .as_deref()
        .map(serde_json::from_str::<serde_json::Value>)
    {
        None => serde_json::json!({}),
        Some(Ok(v @ serde_json::Value::Object(_))) => v,
        Some(_) => {
            esay!("error: --extra-json: expected a JSON object");
            return ExitCode::from(2);
        }
    };
    let faults = match ptswarm_runtime::faults::parse_faults(&args.faults, &s) {
        Ok(f) => f,
        Err(e) => {
            esay!("error: --fault: {e}");
            return ExitCode::from(2);
        }
    };
    let mut extra = extra;
    if let Some(p) = extra.get_mut("processes").and_then(|p| p.as_object_mut()) {
        // The launcher may have said where the plant runs (`--host`): keep it.
        let entry = p.entry("plant").or_insert_with(|| serde_json::json!({}));
        if !entry.is_object() {
            *entry = serde_json::json!({});
        }
        entry["pid"] = std::process::id().into();
    } else if let serde_json::Value::Object(m) = &mut extra {
        m.insert(
            "processes".into(),
            serde_json::json!({ "plant": { "pid": std::process::id() } }),
        );
    }
    ptswarm_transports::cleanup_stale(args.peer.rt.transport);
    let shutdown = shutdown_flag();
    let made = ptswarm_transports::plant(
        args.peer.rt.transport,
        &args.peer.run_id,
        s.followers.len(),
        wait,
    );
    let mut tp = match made {
        Ok(t) => t,
        Err(e) => {
            tracing::error!("plant: cannot open the run's services: {e}");
            return ExitCode::FAILURE;
        }
    };
    args.peer.rt.resolve_default(rate_hz, wait, "ptswarm plant");
    if let Err(c) = args.peer.rt.apply("ptswarm plant") {
        return c;
    }
    // Paced: fine sleeps, and the CPUs kept out of deep idle states while the run lasts.
    if rate_hz.is_some() {
        crate::rt::fine_timer_slack();
    }
    let dma = crate::rt::DmaLatency::hold(
        rate_hz.is_some() && !args.peer.rt.no_dma_latency,
        "ptswarm plant",
    );
    let pids = crate::cpu::run_pids(&extra);
    tp.set_shutdown_flag(shutdown.clone());
    let opts = PlantOptions {
        run_id: args.peer.run_id.clone(),
        rate_hz,
        overrun: args.peer.rt.overrun(&s),
        tick_timeout: tick_timeout(&args.peer, &s, rate_hz),
        startup_timeout: Duration::from_secs(30),
        shutdown,
        extra,
        faults,
        clock: ptswarm_runtime::roles::system_clock(),
        // Roles that sleep while they wait leave idle CPU to an idle recorder; pollers do not.
        recorder_idle: !wait.polls(),
    };
    let mut injector = crate::inject::SignalInjector::from_specs(&opts.faults);
    let started = std::time::Instant::now();
    let pb = if args.progress {
        crate::progress_bar(s.ticks())
    } else {
        indicatif::ProgressBar::hidden()
    };
    // CPU of every process of the run, and the wall time, from the end of tick 0 (start-up
    // done) to the end of the last tick (before the outputs are written).
    let mut cpu_start = None;
    let mut cpu_end = None;
    let last = s.ticks().saturating_sub(1);
    let result = run_plant(&s, &args.out, &opts, tp.as_mut(), &mut injector, &mut |k| {
        if k == 0 {
            cpu_start = Some(crate::cpu::CpuSample::take(&pids));
        }
        if k == last {
            cpu_end = Some(crate::cpu::CpuSample::take(&pids));
        }
        pb.set_position(k)
    });
    let cpu_end = cpu_end.unwrap_or_else(|| crate::cpu::CpuSample::take(&pids));
    pb.finish_and_clear();
    let overrun = rate_hz.map(|_| opts.overrun.as_str());
    let mut entries = vec![
        ("dma_latency", serde_json::Value::from(dma.describe())),
        ("overrun", serde_json::Value::from(overrun)),
        (
            "scheduling",
            serde_json::Value::from(crate::rt::describe_scheduling(args.peer.rt.rt_priority)),
        ),
    ];
    if let (Some(start), Ok(_)) = (&cpu_start, &result) {
        // The ticks after tick 0, the window of the CPU figures and of the pacing.
        let ticks = s.ticks().saturating_sub(1);
        let cpu = start.report(&cpu_end, ticks);
        // A paced swarm that needs all the host's CPUs is told so: its misses are the CPU's.
        let cores = cpu["cores"].as_f64().unwrap_or(0.0);
        let cpus = online_cpus();
        if let Some(w) = rate_hz.and_then(|r| crate::cpu::saturation_warning(cores, cpus, r)) {
            esay!("plant: warning: {w}");
        }
        // And one whose misses came with the VM's host taking the CPUs away is told that.
        let paced = crate::cpu::paced_misses(&args.out);
        if let (Some(steal), Some((misses, _))) = (cpu["host_steal_ms"].as_u64(), paced) {
            if let Some(w) = crate::cpu::steal_warning(steal, misses, ticks) {
                esay!("plant: warning: {w}");
            }
        }
        if let (Some(rate), Some((_, skipped))) = (rate_hz, paced) {
            if let Some(n) = crate::cpu::skipped_note(skipped, rate) {
                esay!("plant: {n}");
            }
        }
        entries.push(("cpu", cpu));
    }
    if args.out.join("summary.json").exists() {
        if let Err(e) = crate::cpu::add_to_summary(&args.out, &entries) {
            tracing::warn!("cpu figures not added to summary.json: {e}");
        }
    }
    drop(dma);
    match result {
        Ok(summary) => {
            crate::print_summary(&summary);
            // The run's own wall time (`wall_time_s`: start to last tick), and the whole
            // process's, which adds start-up and the outputs written after the last tick
            // (trace.csv and trace.mcap, from trace.bin).
            let total = started.elapsed().as_secs_f64();
            let run = summary
                .extra
                .get("wall_time_s")
                .and_then(serde_json::Value::as_f64)
                .unwrap_or(total);
            say!(
                "plant: {} ticks in {run:.2} s wall ({:.0} ticks/s), {total:.2} s with start-up and outputs; results in {}",
                s.ticks(),
                s.ticks() as f64 / run,
                args.out.display()
            );
            ExitCode::SUCCESS
        }
        Err(e) => exit_for("plant", &e),
    }
}

/// `ptswarm leader`.
pub fn leader(mut args: PeerArgs) -> ExitCode {
    let s = match role_scenario(&args) {
        Ok(s) => s,
        Err(c) => return c,
    };
    if let Err(c) =
        crate::limits::ensure_open_files(crate::limits::LimitRole::Leader, s.followers.len())
    {
        return c;
    }
    let rate_hz = match run_rate(&args, &s) {
        Ok(r) => r,
        Err(c) => return c,
    };
    let wait = match wait_strategy(&args, &s, rate_hz) {
        Ok(w) => w,
        Err(c) => return c,
    };
    if rate_hz.is_some() {
        crate::rt::fine_timer_slack();
    }
    let shutdown = shutdown_flag();
    let outs = s.leader_out_neighbours();
    let made = ptswarm_transports::leader(
        args.rt.transport,
        &args.run_id,
        &outs,
        swarm_shape(&s),
        wait,
    );
    let mut tp = match made {
        Ok(t) => t,
        Err(e) => {
            tracing::error!("leader: cannot open the run's services: {e}");
            return ExitCode::FAILURE;
        }
    };
    args.rt.resolve_default(rate_hz, wait, "ptswarm leader");
    if let Err(c) = args.rt.apply("ptswarm leader") {
        return c;
    }
    tp.set_shutdown_flag(shutdown.clone());
    let opts = PeerOptions {
        run_id: args.run_id.clone(),
        shutdown,
        idle_timeout: IDLE_TIMEOUT,
        rejoin: false,
        neighbour_timeout: tick_timeout(&args, &s, rate_hz) / 2,
        clock: ptswarm_runtime::roles::system_clock(),
    };
    let result = run_leader(&s, &opts, tp.as_mut());
    report_drops(&args, "leader", tp.drops());
    match result {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => exit_for("leader", &e),
    }
}

/// `ptswarm follower`.
pub fn follower(mut args: FollowerArgs) -> ExitCode {
    let s = match role_scenario(&args.peer) {
        Ok(s) => s,
        Err(c) => return c,
    };
    let rate_hz = match run_rate(&args.peer, &s) {
        Ok(r) => r,
        Err(c) => return c,
    };
    let wait = match wait_strategy(&args.peer, &s, rate_hz) {
        Ok(w) => w,
        Err(c) => return c,
    };
    if rate_hz.is_some() {
        crate::rt::fine_timer_slack();
    }
    let Some(index) = s.follower_index(&args.id) else {
        let names: Vec<&str> = s.followers.iter().map(|f| f.name.as_str()).collect();
        esay!(
            "error: --id {}: no such follower in {} (known: {})",
            args.id,
            args.peer.topology.display(),
            names.join(", ")
        );
        return ExitCode::from(2);
    };
    // Paced with `timed`: wake after the in-neighbours this follower waits for.
    let depth = s.depths()[index].unwrap_or(1);
    let wait = wait.for_depth(depth);
    let shutdown = shutdown_flag();
    let ins: Vec<Option<usize>> = s.followers[index]
        .neighbours
        .iter()
        .map(|n| match n {
            Neighbour::Leader => None,
            Neighbour::Follower(j) => Some(*j),
        })
        .collect();
    let outs = s.out_neighbours(index);
    let made = ptswarm_transports::follower(
        args.peer.rt.transport,
        &args.peer.run_id,
        index,
        &ins,
        &outs,
        swarm_shape(&s),
        wait,
    )
    .map(|mut t| {
        // A state or share beyond the END tick is a foreign publisher's: dropped, counted.
        t.set_last_tick(s.ticks());
        t
    });
    let mut tp = match made {
        Ok(t) => t,
        Err(e) => {
            tracing::error!("follower {}: cannot open the run's services: {e}", args.id);
            return ExitCode::FAILURE;
        }
    };
    let who = format!("ptswarm follower {}", args.id);
    args.peer.rt.resolve_default(rate_hz, wait, &who);
    // With `block`, nearer the leader runs first (`rt::follower_priority`); the transport's
    // threads keep the run's priority.
    args.peer.rt.threads_rt_priority = args.peer.rt.rt_priority;
    args.peer.rt.rt_priority = args
        .peer
        .rt
        .rt_priority
        .map(|p| crate::rt::follower_priority(p, depth, wait));
    if let Err(c) = args.peer.rt.apply(&who) {
        return c;
    }
    tp.set_shutdown_flag(shutdown.clone());
    let opts = PeerOptions {
        run_id: args.peer.run_id.clone(),
        shutdown,
        idle_timeout: IDLE_TIMEOUT,
        rejoin: args.rejoin,
        neighbour_timeout: tick_timeout(&args.peer, &s, rate_hz) / 2,
        clock: ptswarm_runtime::roles::system_clock(),
    };
    let result = run_follower(&s, index, &opts, tp.as_mut());
    report_drops(&args.peer, &args.id, tp.drops());
    match result {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => exit_for(&format!("follower {}", args.id), &e),
    }
}

/// Hidden `ping-pong-server`: the echo side of the raw round-trip benchmark (iceoryx2 or UDS).
pub fn ping_pong_server(run_id: &str, wait: &str, transport: TransportKind) -> ExitCode {
    let wait: WaitStrategy = match wait.parse() {
        Ok(w) => w,
        Err(e) => {
            esay!("error: --wait {wait}: {e}");
            return ExitCode::from(2);
        }
    };
    let served = ptswarm_transports::ping_pong_server(transport, run_id, wait);
    match served {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!("ping-pong-server: {e}");
            ExitCode::FAILURE
        }
    }
}
