//! `ptswarm launch`: spawns the plant, the leader and one process per follower as children,
//! supervises them, forwards Ctrl-C/SIGTERM, and leaves nothing behind.

use std::os::unix::process::CommandExt;
use std::path::PathBuf;
use std::process::{Child, Command, ExitCode, Stdio};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use clap::Args;

use ptswarm_runtime::faults::{FaultSpec, FaultTarget};
use ptswarm_scenario::{Placed, Scenario};
use ptswarm_transport::WaitStrategy;

use crate::rt::TransportKind;
use crate::{load_scenario, multihost, shutdown_count};

/// Arguments of `ptswarm launch`.
#[derive(Debug, Clone, Args)]
pub struct LaunchArgs {
    /// Scenario file (TOML).
    pub topology: PathBuf,
    /// Output directory.
    #[arg(long, default_value = "runs/launch")]
    pub out: PathBuf,
    /// Run id (default: generated, unique per launch).
    #[arg(long)]
    pub run_id: Option<String>,
    /// Wait strategy of every process: spin, yield, block, hybrid[:µs], timed[:µs] or auto
    /// (default: the scenario's `[run] wait`, itself `auto` unless set). auto = in lock-step
    /// yield, or block under SCHED_FIFO beyond 8 processes per CPU where permitted (on one
    /// host; across hosts yield); paced, timed for a swarm of at most 4 processes per CPU,
    /// block beyond.
    #[arg(long)]
    pub wait: Option<String>,
    /// Pin each process to one CPU of those the launcher may use, round robin: the plant to the
    /// first, the leader to the second, follower i to the (3 + i)-th (modulo their number).
    /// The default for a swarm of at most 4 processes per CPU (`--no-pin` turns it off);
    /// `--pin` pins a larger one too. Not with `--cpu` (which pins every process to the same
    /// list, and turns the default off).
    #[arg(long, conflicts_with = "no_pin")]
    pub pin: bool,
    /// Let the kernel place the processes (no pinning; see `--pin`).
    #[arg(long)]
    pub no_pin: bool,
    /// Tick rate: `max` (lock-step as fast as possible) or ticks per second (paced real time).
    #[arg(long, default_value = "max")]
    pub rate: String,
    /// Fault to inject, `kill:F2@10s`, `stop:F3@12000` (tick) or `kill:leader@5s`; repeatable.
    #[arg(long = "fault")]
    pub faults: Vec<String>,
    /// Declare a follower hung after this many ms without its command (default: scenario).
    #[arg(long)]
    pub tick_timeout_ms: Option<f64>,
    /// Override the scenario's duration (s).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Do not write the plots and report.md at the end of the run.
    #[arg(long)]
    pub no_report: bool,
    /// The Foxglove recording (forwarded to the plant).
    #[command(flatten)]
    pub mcap: crate::McapArgs,
    /// Transport and real-time options, forwarded to every child process.
    #[command(flatten)]
    pub rt: crate::rt::RtArgs,
    /// Start only the processes the scenario's `[[host]]` placement puts on host NAME (one
    /// launcher per host, the same --run-id on every host): iceoryx2 inside the host, Zenoh
    /// to the others.
    #[arg(long, value_name = "NAME")]
    pub host: Option<String>,
    /// Zenoh link lease of this host's processes, in ms (with --host, or --transport zenoh): a
    /// stopped peer or a cut link is seen after about this long. Default: 25 ms per process
    /// per CPU of this host, at least 100 (a busy host's keep-alives wait for a CPU).
    #[arg(long, value_name = "MS", value_parser = clap::value_parser!(u64).range(10..))]
    pub zenoh_lease_ms: Option<u64>,
}

/// A unique run id: `r<pid>-<ns since epoch, hex>`.
pub fn fresh_run_id() -> String {
    let ns = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0);
    format!("r{}-{:x}", std::process::id(), ns & 0xffff_ffff_ffff)
}

struct Proc {
    role: String,
    child: Child,
}

fn spawn(role: &str, args: &[String], env: &[(&'static str, String)]) -> std::io::Result<Proc> {
    let exe = std::env::current_exe()?;
    let mut cmd = Command::new(exe);
    cmd.args(args).stdin(Stdio::null());
    for (k, v) in env {
        cmd.env(k, v);
    }
    // SAFETY: prctl is async-signal-safe; it only asks the kernel to SIGTERM the child when
    // the launcher dies, so no orphan outlives it.
    unsafe {
        cmd.pre_exec(|| {
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
            Ok(())
        });
    }
    Ok(Proc {
        role: role.to_string(),
        child: cmd.spawn()?,
    })
}

fn signal(p: &Proc, sig: i32) {
    // SAFETY: kill(2) on the PID of a child we spawned and have not reaped.
    unsafe {
        libc::kill(p.child.id() as i32, sig);
    }
}

/// `ptswarm launch`.
pub fn launch(args: LaunchArgs) -> ExitCode {
    let _span = tracing::info_span!("launch").entered();
    let mut scenario = match load_scenario(&args.topology) {
        Ok(s) => s,
        Err(c) => return c,
    };
    // Checked here: every child would refuse it, after all of them started.
    if let Err(c) = crate::apply_duration(&mut scenario, args.duration) {
        return c;
    }
    if let Err(c) = args.mcap.apply(&mut scenario) {
        return c;
    }
    // Raised here, inherited by every child (refused before anything starts).
    if let Err(c) = crate::limits::ensure_open_files(
        crate::limits::LimitRole::Launcher,
        scenario.followers.len(),
    ) {
        return c;
    }
    let rate = match crate::roles::parse_rate(&args.rate) {
        Ok(r) => r.or(scenario.run.rate_hz),
        Err(c) => return c,
    };
    let cpus = ptswarm_transport::sched::allowed_cpus();
    let placement = match Placement::of(&args, &scenario, cpus.len()) {
        Ok(p) => p,
        Err(c) => return c,
    };
    let faults = match ptswarm_runtime::faults::parse_faults(&args.faults, &scenario) {
        Ok(f) => f,
        Err(e) => {
            esay!("error: --fault: {e}");
            return ExitCode::from(2);
        }
    };
    if let Err(e) = placement.check_faults(&faults, &scenario) {
        esay!("error: --fault {e}");
        return ExitCode::from(2);
    }
    if args.zenoh_lease_ms.is_some() && placement.lease_ms.is_none() {
        esay!("error: --zenoh-lease-ms: no Zenoh link here (it needs --host or --transport zenoh)");
        return ExitCode::from(2);
    }
    // Zenoh would panic in every child that opens a session.
    if placement.lease_ms.is_some() {
        if let Err(e) = ptswarm_transport_zenoh::check_runtime_env() {
            esay!("error: {e}");
            return ExitCode::from(2);
        }
    }
    // `--wait` or the scenario's, checked before anything starts; `auto` (the default) is
    // resolved here for every child, from the processes of this host only (the others run on
    // other CPUs), and every child is given the result.
    let wait = match crate::roles::requested_wait(args.wait.as_deref(), &scenario) {
        Ok(Some(w)) => w,
        Ok(None) => {
            let period = rate.map(|r| Duration::from_secs_f64(1.0 / r));
            let processes = placement.local.len();
            let fifo = crate::rt::fifo_available(args.rt.rt_priority);
            let across_hosts = !placement.remote.is_empty();
            let chosen = WaitStrategy::adaptive(processes, cpus.len(), period, fifo, across_hosts);
            say!(
                "launch: wait auto: {chosen} ({processes} processes on {} CPUs, {}{}; --wait to choose)",
                cpus.len(),
                if period.is_some() {
                    "paced"
                } else {
                    "lock-step"
                },
                if across_hosts { ", across hosts" } else { "" }
            );
            chosen
        }
        Err(c) => return c,
    };
    let run_id = args.run_id.clone().unwrap_or_else(fresh_run_id);
    if let Err(e) = ptswarm_msgs::ServiceNames::new(&run_id) {
        esay!("error: --run-id {run_id:?}: {e}");
        return ExitCode::from(2);
    }
    let mut rt = args.rt.clone();
    rt.transport = placement.kind;
    ptswarm_transports::cleanup_stale(rt.transport);
    let shutdown = shutdown_count();
    let topo = args.topology.display().to_string();
    let mut common = vec![topo.clone(), "--run-id".into(), run_id.clone()];
    // Whether the roles poll while they wait (`spin`, `yield`): then never SCHED_FIFO below.
    let polling = wait.polls();
    common.extend(["--wait".into(), wait.to_string()]);
    if let Some(d) = args.duration {
        common.extend(["--duration".into(), d.to_string()]);
    }
    // Every role knows the rate: the plant paces at it, a `timed` wait sleeps by it.
    common.extend(["--rate".into(), args.rate.clone()]);
    // Every role uses the same tick timeout (the followers drop silent neighbours after half).
    let peer = crate::roles::PeerArgs {
        topology: args.topology.clone(),
        run_id: run_id.clone(),
        wait: None,
        duration: None,
        rate: args.rate.clone(),
        tick_timeout_ms: args.tick_timeout_ms,
        rt: Default::default(),
        drops_dir: None,
    };
    let timeout_ms = crate::roles::tick_timeout(&peer, &scenario, rate).as_secs_f64() * 1e3;
    // Paced with a wait that sleeps, or lock-step with `block` (the lock-step `auto` beyond 8
    // processes per CPU where permitted): SCHED_FIFO where permitted (`rt::default_scheduling`,
    // the rule a role started by hand follows too), at every size (paced beyond 4 processes
    // per CPU since 2026-12-24: fewer misses there too). A swarm that needs more than the CPUs
    // still sleeps at the end of each tick's round, and the kernel keeps about 5 % of every
    // second for SCHED_OTHER (`sched_rt_runtime_us` of 950 000 on older kernels; on 7.3,
    // whose limit is off, the fair server: a SCHED_FIFO thread that holds a CPU while a
    // SCHED_OTHER one waits is stopped for about 50 ms a second, docs/performance-log.md,
    // 2026-12-24, 20:50 UTC). The plant's SCHED_IDLE recorder thread runs in
    // those gaps; when its queue fills, the plant waits for it (and the swarm with it), see
    // `ptswarm_runtime::recorder`. The roles are told the outcome (`--rt-priority`, 0 when
    // refused), so they neither decide again nor warn 66 times.
    let processes = placement.local.len();
    if rt.rt_priority.is_none() {
        match crate::rt::default_scheduling(rate, wait) {
            crate::rt::DefaultScheduling::Other => {}
            crate::rt::DefaultScheduling::Fifo(prio) => {
                rt.rt_priority = Some(prio);
                let by_depth = if wait == WaitStrategy::Block {
                    " (a follower: minus its depth, nearest the leader first)"
                } else {
                    ""
                };
                say!(
                    "launch: {}, {processes} processes on {} CPUs: SCHED_FIFO {prio}{by_depth} (--rt-priority 0 for SCHED_OTHER)",
                    if rate.is_some() { "paced" } else { "lock-step" },
                    cpus.len()
                );
            }
            crate::rt::DefaultScheduling::Refused(prio) => {
                rt.rt_priority = Some(0);
                esay!(
                    "launch: warning: SCHED_FIFO {prio} not permitted (needs CAP_SYS_NICE or RLIMIT_RTPRIO >= {prio}); the paced swarm runs SCHED_OTHER and may miss deadlines while kernel threads hold a CPU"
                );
            }
        }
    }
    common.extend(["--tick-timeout-ms".into(), timeout_ms.to_string()]);
    if let Some(Err(e)) = args.rt.cpu.as_deref().map(crate::rt::parse_cpu_list) {
        esay!(
            "error: --cpu {}: {e}",
            args.rt.cpu.as_deref().unwrap_or_default()
        );
        return ExitCode::from(2);
    }
    if args.pin && args.rt.cpu.is_some() {
        esay!("error: --pin and --cpu: choose one (--pin pins each process to one CPU, round robin; --cpu pins every process to one list)");
        return ExitCode::from(2);
    }
    // Pinned (`--pin`, or by default a swarm of at most 4 processes per CPU without `--cpu`):
    // the k-th process (plant, leader, followers in order) on CPU k modulo the CPUs. Unpinned,
    // the kernel put every woken follower of a paced tick on the CPU it last ran on, one after
    // the other, while the plant held the other ("One CPU per process" in
    // docs/performance-log.md).
    let small = processes <= ptswarm_transport::SMALL_SWARM_PROCESSES_PER_CORE * cpus.len();
    let pinned = args.pin || (small && !args.no_pin && args.rt.cpu.is_none());
    if pinned && !args.pin && cpus.len() > 1 {
        say!(
            "launch: {processes} processes on {} CPUs: pinned round robin (plant, leader, followers; --no-pin to let the kernel place them)",
            cpus.len()
        );
    }
    let cpu_of =
        |k: usize| -> Option<usize> { (pinned && !cpus.is_empty()).then(|| cpus[k % cpus.len()]) };
    let pin = |k: usize| -> Vec<String> {
        cpu_of(k).map_or_else(Vec::new, |c| vec!["--cpu".into(), c.to_string()])
    };
    if args.rt.rt_priority.is_some_and(|p| p > 0) && polling {
        tracing::warn!("--rt-priority with --wait spin/yield: SCHED_FIFO processes that never sleep starve everything else when there are more processes than cores");
    }
    // A spinner never gives its CPU to the Zenoh threads that deliver its samples: over two
    // test hosts, the paper scenario with 4 followers on host b ran 59-62 ticks/s spinning
    // against 2 318-3 835 with `yield` (docs/performance-log.md, 2026-12-24, 22:35 UTC).
    if wait == WaitStrategy::Spin && !placement.remote.is_empty() && processes >= cpus.len() {
        esay!(
            "launch: warning: --wait spin across hosts with {processes} processes on {} CPUs: Zenoh's threads get a CPU only when the kernel preempts a spinner (yield or block hand it over)",
            cpus.len()
        );
    }
    common.extend(rt.forward());
    let mut procs: Vec<Proc> = Vec::new();
    let kill_all = |procs: &mut Vec<Proc>| {
        for p in procs.iter() {
            signal(p, libc::SIGKILL);
        }
        for p in procs.iter_mut() {
            let _ = p.child.wait();
        }
    };
    // Leader and followers first: the plant injects faults by PID and records every PID.
    // Leader and followers leave their dropped-sample counts in --out (folded in at the end).
    let drops_dir = vec!["--drops-dir".to_string(), args.out.display().to_string()];
    // (role, arguments, the CPU it is pinned to).
    let mut specs: Vec<(String, Vec<String>, Option<usize>)> = Vec::new();
    let mut spec_env: Vec<multihost::Env> = Vec::new();
    // The relay first: the host's roles reach the other hosts only through it.
    if let (Some(env), Some(host)) = (&placement.relay, &placement.host_name) {
        specs.push((
            "relay".into(),
            [
                vec!["relay".to_string()],
                common.clone(),
                drops_dir.clone(),
                vec!["--host".into(), host.clone()],
            ]
            .concat(),
            None,
        ));
        spec_env.push(env.clone());
    }
    if placement.is_local(Placed::Leader) {
        specs.push((
            "leader".into(),
            [
                vec!["leader".to_string()],
                common.clone(),
                drops_dir.clone(),
                pin(1),
            ]
            .concat(),
            cpu_of(1),
        ));
        spec_env.push(placement.env_of(Placed::Leader));
    }
    for (i, f) in scenario.followers.iter().enumerate() {
        if !placement.is_local(Placed::Follower(i)) {
            continue;
        }
        specs.push((
            f.name.clone(),
            [
                vec!["follower".to_string()],
                common.clone(),
                drops_dir.clone(),
                vec!["--id".into(), f.name.clone()],
                pin(2 + i),
            ]
            .concat(),
            cpu_of(2 + i),
        ));
        spec_env.push(placement.env_of(Placed::Follower(i)));
    }
    for ((role, a, _), env) in specs.iter().zip(&spec_env) {
        match spawn(role, a, env) {
            Ok(p) => procs.push(p),
            Err(e) => {
                tracing::error!("cannot start {role}: {e}");
                kill_all(&mut procs);
                return ExitCode::FAILURE;
            }
        }
    }
    let mut processes = serde_json::Map::new();
    processes.insert(
        "launcher".into(),
        serde_json::json!({ "pid": std::process::id() }),
    );
    for (p, (_, _, cpu)) in procs.iter().zip(&specs) {
        let mut entry = serde_json::json!({ "pid": p.child.id() });
        if let Some(h) = &placement.host_name {
            entry["host"] = h.clone().into();
        }
        if let Some(cpu) = cpu {
            entry["cpu"] = (*cpu).into();
        }
        processes.insert(p.role.clone(), entry);
    }
    // Processes of other hosts: where they run (their PIDs are theirs).
    for (name, host) in &placement.remote {
        processes.insert(name.clone(), serde_json::json!({ "host": host }));
    }
    if let Some(h) = &placement.host_name {
        processes.insert(
            "launcher".into(),
            serde_json::json!({ "pid": std::process::id(), "host": h }),
        );
        if placement.is_local(Placed::Plant) {
            processes.insert("plant".into(), serde_json::json!({ "host": h }));
        }
    }
    if let (true, Some(cpu)) = (placement.is_local(Placed::Plant), cpu_of(0)) {
        let entry = processes
            .entry("plant")
            .or_insert_with(|| serde_json::json!({}));
        entry["cpu"] = cpu.into();
    }
    let fault_pids: Vec<String> = faults
        .iter()
        .map(|f| {
            let pid = procs
                .iter()
                .find(|p| p.role == f.target.name(&scenario))
                .map(|p| p.child.id())
                .unwrap_or(0);
            format!("{}={pid}", f.spec)
        })
        .collect();
    let plant_local = placement.is_local(Placed::Plant);
    if plant_local {
        let mut plant_args = [
            vec!["plant".to_string()],
            common.clone(),
            vec!["--out".into(), args.out.display().to_string()],
            pin(0),
        ]
        .concat();
        for f in &fault_pids {
            plant_args.extend(["--fault".into(), f.clone()]);
        }
        plant_args.extend(args.mcap.forward());
        use std::io::IsTerminal;
        if std::io::stderr().is_terminal() {
            plant_args.push("--progress".into());
        }
        // The plant's own PID is added by the plant itself.
        let extra = serde_json::json!({ "processes": processes });
        plant_args.extend(["--extra-json".into(), extra.to_string()]);
        let plant = match spawn("plant", &plant_args, &placement.env_of(Placed::Plant)) {
            Ok(p) => p,
            Err(e) => {
                tracing::error!("cannot start plant: {e}");
                kill_all(&mut procs);
                return ExitCode::FAILURE;
            }
        };
        say!(
            "launch: run id {run_id}, plant pid {}, leader + {} followers",
            plant.child.id(),
            scenario.followers.len()
        );
        procs.insert(0, plant);
    } else {
        say!(
            "launch: run id {run_id}, host {}: {} processes (the plant runs on host {})",
            placement.host_name.as_deref().unwrap_or("-"),
            procs.len(),
            placement.plant_host.as_deref().unwrap_or("-")
        );
    }
    if let Some(ms) = placement.lease_ms {
        let through = if placement.relay.is_some() {
            " (one session: the host's relay)"
        } else {
            ""
        };
        say!(
            "launch: Zenoh links of this host{through}: lease {ms} ms (--zenoh-lease-ms to choose)"
        );
    }
    let started = Instant::now();
    let mut term_at: Option<Instant> = None;
    let mut plant_done_at: Option<Instant> = None;
    let mut plant_status = None;
    let mut relay_restarts = 0;
    loop {
        let signals = shutdown.load(Ordering::SeqCst);
        if signals > 0 && term_at.is_none() {
            // Ctrl-C / SIGTERM: stop everyone (SIGCONT first, for stopped processes).
            term_at = Some(Instant::now());
            for p in &procs {
                signal(p, libc::SIGCONT);
                signal(p, libc::SIGTERM);
            }
            if plant_local && plant_status.is_none() {
                say!("launch: stopping; the plant writes the run's outputs (Ctrl-C again to kill every process now)");
            }
        }
        if plant_local && plant_status.is_none() {
            if let Ok(Some(st)) = procs[0].child.try_wait() {
                plant_status = Some(st);
                plant_done_at = Some(Instant::now());
            }
        }
        if term_at.is_none() && plant_done_at.is_none() {
            restart_dead_relay(&mut procs, &specs, &spec_env, &mut relay_restarts);
        }
        if procs
            .iter_mut()
            .all(|p| matches!(p.child.try_wait(), Ok(Some(_))))
        {
            break;
        }
        // The plant is done: the others exit on its END message; SIGTERM stragglers after 2 s.
        if let (Some(t), None) = (plant_done_at, term_at) {
            if t.elapsed() > Duration::from_secs(2) {
                term_at = Some(Instant::now());
                for p in procs.iter_mut() {
                    if !matches!(p.child.try_wait(), Ok(Some(_))) {
                        signal(p, libc::SIGCONT);
                        signal(p, libc::SIGTERM);
                    }
                }
            }
        }
        // Whatever has not stopped 0.8 s after SIGTERM is killed, by PID; but not the plant
        // while it writes the run's outputs (trace.csv and trace.mcap of a long run take
        // seconds), unless a second Ctrl-C / SIGTERM asks for it.
        if term_at.is_some_and(|t| t.elapsed() > Duration::from_millis(800)) {
            for (k, p) in procs.iter_mut().enumerate() {
                let writing = plant_local && k == 0 && signals < 2;
                if !writing && !matches!(p.child.try_wait(), Ok(Some(_))) {
                    tracing::warn!("{} (pid {}) did not stop; killing it", p.role, p.child.id());
                    signal(p, libc::SIGKILL);
                    let _ = p.child.wait();
                }
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    if plant_local && plant_status.is_none() {
        // The plant exited between its own check and the check of everyone above.
        plant_status = procs[0].child.wait().ok();
    }
    let statuses: Vec<(String, Option<i32>)> = procs
        .iter_mut()
        .map(|p| (p.role.clone(), p.child.wait().ok().and_then(|s| s.code())))
        .collect();
    // Processes killed by a fault leave dead nodes (sockets, lock files) behind: clean them
    // up now.
    let kind = rt.transport;
    ptswarm_transports::cleanup_stale(kind);
    let left = ptswarm_transports::run_resources(kind, &run_id).unwrap_or_default();
    if !left.is_empty() {
        tracing::warn!(
            "{kind} resources of run {run_id} remain: {}",
            left.join(", ")
        );
    }
    let plant_ok = plant_status.map(|s| s.success()).unwrap_or(false);
    say!(
        "launch: {} processes finished in {:.2} s wall",
        statuses.len(),
        started.elapsed().as_secs_f64()
    );
    for (role, code) in &statuses {
        if *code != Some(0) {
            say!(
                "  {role}: exit {}",
                code.map(|c| c.to_string())
                    .unwrap_or_else(|| "by signal".into())
            );
        }
    }
    if args.out.join("summary.json").exists() {
        let peers: Vec<String> = specs.iter().map(|(role, _, _)| role.clone()).collect();
        if let Err(e) = ptswarm_runtime::drops::merge_process_drops(&args.out, &peers) {
            tracing::warn!("dropped-sample counts of leader and followers not merged: {e}");
        }
        crate::maybe_report(&args.out, args.no_report);
    }
    if shutdown.load(Ordering::SeqCst) > 0 {
        return ExitCode::from(130);
    }
    let others_ok = statuses.iter().all(|(_, code)| *code == Some(0));
    if (plant_local && plant_ok) || (!plant_local && others_ok) {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    }
}

/// How many times `launch` starts a host's relay again after it died.
const RELAY_RESTARTS: u32 = 3;

/// Starts the host's relay again (at most [`RELAY_RESTARTS`] times) if it exited while other
/// processes of the host run: until then the host is cut off, as by a partition, and its roles
/// wait for the plant (`ptswarm_transports::routed::REMOTE_PLANT_GRACE`); the new relay brings
/// them back (the plant takes its followers back as rejoining).
fn restart_dead_relay(
    procs: &mut [Proc],
    specs: &[(String, Vec<String>, Option<usize>)],
    spec_env: &[multihost::Env],
    restarts: &mut u32,
) {
    let Some(k) = procs.iter().position(|p| p.role == "relay") else {
        return;
    };
    let Ok(Some(status)) = procs[k].child.try_wait() else {
        return;
    };
    let others_run = procs
        .iter_mut()
        .enumerate()
        .any(|(j, p)| j != k && matches!(p.child.try_wait(), Ok(None)));
    let Some(spec) = specs.iter().position(|(role, _, _)| role == "relay") else {
        return;
    };
    if !others_run || *restarts > RELAY_RESTARTS {
        return;
    }
    *restarts += 1;
    if *restarts > RELAY_RESTARTS {
        esay!(
            "launch: the relay (pid {}) exited ({status}) again after {RELAY_RESTARTS} restarts; not starting it again: this host is cut off from the others",
            procs[k].child.id()
        );
        return;
    }
    let pid = procs[k].child.id();
    match spawn("relay", &specs[spec].1, &spec_env[spec]) {
        Ok(p) => {
            say!(
                "launch: the relay (pid {pid}) exited ({status}) while its host's roles run; started it again, pid {} ({} of {RELAY_RESTARTS})",
                p.child.id(),
                *restarts
            );
            procs[k] = p;
        }
        Err(e) => tracing::error!("cannot start the relay again: {e}"),
    }
}

/// Which processes start here, over which transport, with which network environment.
struct Placement {
    kind: TransportKind,
    local: Vec<Placed>,
    env: Vec<(Placed, multihost::Env)>,
    /// This host's name (`--host`).
    host_name: Option<String>,
    /// The plant's host (`--host`).
    plant_host: Option<String>,
    /// The processes of other hosts: name, host.
    remote: Vec<(String, String)>,
    /// The lease of this host's Zenoh links (ms), when its processes use Zenoh.
    lease_ms: Option<u64>,
    /// The environment of this host's relay, when it has one (`[[host]] relay = true`).
    relay: Option<multihost::Env>,
}

impl Placement {
    /// Which processes start here; `cpus`: how many CPUs this host gives them (the Zenoh
    /// lease grows with the processes per CPU, `--zenoh-lease-ms`).
    fn of(args: &LaunchArgs, scenario: &Scenario, cpus: usize) -> Result<Placement, ExitCode> {
        let everyone = multihost::all(scenario);
        let lease_for = |processes: usize| {
            args.zenoh_lease_ms
                .unwrap_or_else(|| ptswarm_transport_zenoh::lease_for_load(processes, cpus))
        };
        let Some(name) = &args.host else {
            let lease_ms =
                (args.rt.transport == TransportKind::Zenoh).then(|| lease_for(everyone.len()));
            let env = if let Some(lease_ms) = lease_ms {
                multihost::single_host_env(scenario, lease_ms).map_err(|e| {
                    esay!("error: --transport zenoh: no free local ports: {e}");
                    ExitCode::FAILURE
                })?
            } else {
                Vec::new()
            };
            if args.rt.transport == TransportKind::Routed {
                esay!("error: --transport routed is what --host NAME runs; give --host");
                return Err(ExitCode::from(2));
            }
            return Ok(Placement {
                kind: args.rt.transport,
                local: everyone,
                env,
                host_name: None,
                plant_host: None,
                remote: Vec::new(),
                lease_ms,
                relay: None,
            });
        };
        let file = args.topology.display();
        let Some(hosts) = &scenario.hosts else {
            esay!("error: --host {name}: {file} has no [[host]] tables");
            return Err(ExitCode::from(2));
        };
        let Some(h) = hosts.index(name) else {
            let known: Vec<&str> = hosts.hosts.iter().map(|h| h.name.as_str()).collect();
            esay!(
                "error: --host {name}: {file} has no such host (known: {})",
                known.join(", ")
            );
            return Err(ExitCode::from(2));
        };
        if !matches!(
            args.rt.transport,
            TransportKind::Iceoryx2 | TransportKind::Routed
        ) {
            esay!(
                "error: --host runs iceoryx2 inside the host and Zenoh between hosts; drop --transport {}",
                args.rt.transport
            );
            return Err(ExitCode::from(2));
        }
        if args.run_id.is_none() {
            esay!("error: --host {name}: give the same --run-id to the launcher of every host");
            return Err(ExitCode::from(2));
        }
        let (local, remote): (Vec<Placed>, Vec<Placed>) =
            everyone.into_iter().partition(|p| hosts.host_of(*p) == h);
        // A relay is one more process of the host.
        let relayed = hosts.relayed(h);
        let lease_ms = lease_for(local.len() + usize::from(relayed));
        Ok(Placement {
            relay: relayed.then(|| multihost::relay_env(scenario, hosts, h, lease_ms)),
            kind: TransportKind::Routed,
            env: local
                .iter()
                .map(|p| (*p, multihost::routed_env(scenario, hosts, *p, lease_ms)))
                .collect(),
            local,
            host_name: Some(name.clone()),
            plant_host: Some(hosts.hosts[hosts.plant].name.clone()),
            remote: remote
                .into_iter()
                .map(|p| {
                    (
                        multihost::process_name(scenario, p),
                        hosts.hosts[hosts.host_of(p)].name.clone(),
                    )
                })
                .collect(),
            lease_ms: Some(lease_ms),
        })
    }

    /// Whether the plant of this launch can inject `faults`: it signals their targets by PID
    /// at their tick, so across hosts a fault belongs to the launcher of the plant's host and
    /// its target must run there too (a fault given to another launcher, or on a process of
    /// another host, would be ignored). The message names the fault and where it could run.
    fn check_faults(&self, faults: &[FaultSpec], scenario: &Scenario) -> Result<(), String> {
        let (Some(here), Some(plant_host)) = (&self.host_name, &self.plant_host) else {
            return Ok(());
        };
        for f in faults {
            let name = f.target.name(scenario);
            if !self.is_local(Placed::Plant) {
                return Err(format!(
                    "{}: the plant injects faults at their tick and runs on host {plant_host}: give --fault to `launch --host {plant_host}`",
                    f.spec
                ));
            }
            let target = match f.target {
                FaultTarget::Plant => Placed::Plant,
                FaultTarget::Leader => Placed::Leader,
                FaultTarget::Follower(i) => Placed::Follower(i),
            };
            if !self.is_local(target) {
                let there = self
                    .remote
                    .iter()
                    .find(|(n, _)| *n == name)
                    .map_or("another host", |(_, h)| h.as_str());
                return Err(format!(
                    "{}: {name} runs on host {there}, and the plant (host {here}) can signal only the processes of its own host",
                    f.spec
                ));
            }
        }
        Ok(())
    }

    fn is_local(&self, p: Placed) -> bool {
        self.local.contains(&p)
    }

    fn env_of(&self, p: Placed) -> multihost::Env {
        self.env
            .iter()
            .find(|(q, _)| *q == p)
            .map(|(_, e)| e.clone())
            .unwrap_or_default()
    }
}
