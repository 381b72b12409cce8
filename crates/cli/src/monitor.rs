//! `ptswarm monitor`: live telemetry of a running swarm, read from
//! the run's telemetry channel (`ptswarm/<run-id>/telemetry` over iceoryx2, the
//! `telemetry.sock` of the run over Unix sockets) like any other client would; printed, or with
//! `--foxglove` served over the Foxglove WebSocket protocol.

use std::io::{IsTerminal, Write};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use clap::Args;
use ptswarm_msgs::vehicle_status;

/// Arguments of `ptswarm monitor`.
#[derive(Debug, Clone, Args)]
pub struct MonitorArgs {
    /// Run id of the swarm to watch.
    #[arg(long)]
    pub run_id: String,
    /// Scenario file, for follower names (default: F1, F2, ...).
    #[arg(long)]
    pub topology: Option<PathBuf>,
    /// Print one snapshot and exit.
    #[arg(long)]
    pub once: bool,
    /// Give up after this many seconds without telemetry.
    #[arg(long, default_value_t = 10.0)]
    pub timeout_s: f64,
    /// Serve the telemetry to Foxglove (WebSocket protocol) instead of printing it.
    #[cfg(feature = "foxglove-live")]
    #[arg(long)]
    pub foxglove: bool,
    /// Address of the Foxglove server (loopback by default; port 0 = any free port).
    #[cfg(feature = "foxglove-live")]
    #[arg(long, default_value = ptswarm_foxglove::DEFAULT_BIND, requires = "foxglove")]
    pub bind: std::net::SocketAddr,
    /// Transport of the run (as given to `launch --transport`).
    #[arg(long, value_enum, default_value_t = crate::rt::TransportKind::Iceoryx2)]
    pub transport: crate::rt::TransportKind,
}

/// `ptswarm monitor`.
pub fn monitor(args: MonitorArgs) -> ExitCode {
    let names: Vec<String> = match &args.topology {
        Some(t) => match crate::load_scenario(t) {
            Ok(s) => s.followers.iter().map(|f| f.name.clone()).collect(),
            Err(c) => return c,
        },
        None => Vec::new(),
    };
    #[cfg(feature = "foxglove-live")]
    if args.foxglove {
        return serve_foxglove(&args);
    }
    let shutdown = crate::shutdown_flag();
    let mut reader = match ptswarm_transports::telemetry_reader(
        args.transport,
        &args.run_id,
        names.len().max(1),
    ) {
        Ok(r) => r,
        Err(e) => {
            esay!("error: cannot open ptswarm/{}/telemetry: {e}", args.run_id);
            return ExitCode::FAILURE;
        }
    };
    let tty = std::io::stdout().is_terminal();
    let mut last = Instant::now();
    while !shutdown.load(Ordering::SeqCst) {
        match reader.latest() {
            Ok(Some(m)) => {
                last = Instant::now();
                let mut out = String::new();
                if tty && !args.once {
                    out.push_str("\x1b[2J\x1b[H");
                }
                let n = (m.n as usize).min(m.formation_error.len());
                let lost: Vec<String> = (0..n)
                    .filter(|i| m.status[*i] == vehicle_status::LOST)
                    .map(|i| {
                        names
                            .get(i)
                            .cloned()
                            .unwrap_or_else(|| format!("F{}", i + 1))
                    })
                    .collect();
                out.push_str(&format!(
                    "run {}  tick {}  t = {:.3} s  real-time factor {:.1}x  round p99 {:.1} us  lost: {}\n",
                    args.run_id,
                    m.tick,
                    m.t,
                    m.real_time_factor,
                    m.round_p99_us,
                    if lost.is_empty() { "none".to_string() } else { lost.join(", ") }
                ));
                out.push_str("follower  formation error (m)  status\n");
                for i in 0..n {
                    let name = names
                        .get(i)
                        .cloned()
                        .unwrap_or_else(|| format!("F{}", i + 1));
                    let status = match m.status[i] {
                        vehicle_status::ACTIVE => "active",
                        vehicle_status::LOST => "LOST",
                        vehicle_status::CUT_OFF_FROM_LEADER => "cut off",
                        _ => "?",
                    };
                    out.push_str(&format!(
                        "{name:<9} {:>19.4}  {status}\n",
                        m.formation_error[i]
                    ));
                }
                put!("{out}");
                if args.once {
                    return ExitCode::SUCCESS;
                }
            }
            Ok(None) => {}
            Err(e) => {
                esay!("error: telemetry: {e}");
                return ExitCode::FAILURE;
            }
        }
        if last.elapsed() > Duration::from_secs_f64(args.timeout_s) {
            esay!(
                "monitor: no telemetry on ptswarm/{}/telemetry for {} s; exiting",
                args.run_id,
                args.timeout_s
            );
            return ExitCode::FAILURE;
        }
        std::thread::sleep(Duration::from_millis(if args.once { 5 } else { 200 }));
    }
    ExitCode::SUCCESS
}

/// `ptswarm monitor --foxglove`: every new telemetry sample goes to the live server.
#[cfg(feature = "foxglove-live")]
fn serve_foxglove(args: &MonitorArgs) -> ExitCode {
    use ptswarm_foxglove::{LiveSample, LiveServer, RunDescription, Status};
    let (desc, n) = match &args.topology {
        Some(t) => match crate::load_scenario(t) {
            Ok(s) => (
                RunDescription::from_scenario(&s, "launch", &args.run_id),
                s.followers.len(),
            ),
            Err(c) => return c,
        },
        None => (
            RunDescription {
                scenario: "?".into(),
                mode: "launch".into(),
                protocol: "?".into(),
                run_id: args.run_id.clone(),
                dt: 0.001,
                followers: Vec::new(),
                in_neighbours: Vec::new(),
                arm: ptswarm_foxglove::description::DEFAULT_ARM,
            },
            1,
        ),
    };
    // The server first: a taken port fails before anything touches shared memory.
    let mut server = match LiveServer::start(args.bind, &desc) {
        Ok(s) => s,
        Err(e) => {
            esay!("error: {e}");
            return ExitCode::FAILURE;
        }
    };
    let shutdown = crate::shutdown_flag();
    let mut reader = match ptswarm_transports::telemetry_reader(args.transport, &args.run_id, n) {
        Ok(r) => r,
        Err(e) => {
            esay!("error: cannot open ptswarm/{}/telemetry: {e}", args.run_id);
            server.stop();
            return ExitCode::FAILURE;
        }
    };
    say!(
        "monitor: Foxglove WebSocket server on ws://{} (Foxglove: Open connection -> Foxglove WebSocket); run {}",
        server.local_addr(),
        args.run_id
    );
    let _ = std::io::stdout().flush();
    let mut last = Instant::now();
    let mut last_tick = None;
    let mut status = Vec::new();
    while !shutdown.load(Ordering::SeqCst) {
        match reader.latest() {
            Ok(Some(m)) if last_tick != Some(m.tick) => {
                last = Instant::now();
                last_tick = Some(m.tick);
                let k = (m.n as usize).min(m.formation_error.len());
                status.clear();
                status.extend(m.status[..k].iter().map(|s| match *s {
                    vehicle_status::LOST => Status::Lost,
                    vehicle_status::CUT_OFF_FROM_LEADER => Status::CutOff,
                    _ => Status::Active,
                }));
                server.publish(&LiveSample {
                    tick: m.tick,
                    t: m.t,
                    real_time_factor: m.real_time_factor,
                    round_p99_us: m.round_p99_us,
                    positions: &m.p[..k],
                    formation_error: &m.formation_error[..k],
                    status: &status,
                });
            }
            Ok(_) => {}
            Err(e) => {
                esay!("error: telemetry: {e}");
                return ExitCode::FAILURE;
            }
        }
        if last.elapsed() > Duration::from_secs_f64(args.timeout_s) {
            esay!(
                "monitor: no telemetry on ptswarm/{}/telemetry for {} s; exiting",
                args.run_id,
                args.timeout_s
            );
            server.stop();
            return ExitCode::FAILURE;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    server.stop();
    ExitCode::SUCCESS
}
