//! `ptswarm monitor`: live telemetry of a running swarm, read from
//! the run's telemetry channel (`ptswarm/<run-id>/telemetry` over iceoryx2, the
//! `telemetry.sock` of the run over Unix sockets) like any other client would.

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
    let shutdown = crate::shutdown_flag();
    let mut reader = match ptswarm_transports::telemetry_reader(
        args.transport,
        &args.run_id,
        names.len().max(1),
    ) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: cannot open ptswarm/{}/telemetry: {e}", args.run_id);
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
                print!("{out}");
                let _ = std::io::stdout().flush();
                if args.once {
                    return ExitCode::SUCCESS;
                }
            }
            Ok(None) => {}
            Err(e) => {
                eprintln!("error: telemetry: {e}");
                return ExitCode::FAILURE;
            }
        }
        if last.elapsed() > Duration::from_secs_f64(args.timeout_s) {
            eprintln!(
                "monitor: no telemetry on ptswarm/{}/telemetry for {} s; exiting",
                args.run_id, args.timeout_s
            );
            return ExitCode::FAILURE;
        }
        std::thread::sleep(Duration::from_millis(if args.once { 5 } else { 200 }));
    }
    ExitCode::SUCCESS
}
