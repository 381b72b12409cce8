//! Raw iceoryx2 round trip between two processes, for each wait strategy: the latency floor
//! under every tick of a ptswarm run.
//!
//! ```text
//! cargo run --release -p ptswarm-transport --example pingpong [iterations]
//! ```
//!
//! The example re-executes itself as the server (`pingpong server <run-id> <strategy>`) and
//! runs the client in the parent process.

use std::process::{Command, Stdio};

use ptswarm_transport::pingpong::summarize;
use ptswarm_transport::{cleanup_stale_nodes, ping_pong_client, ping_pong_server, WaitStrategy};

fn main() {
    // iceoryx2 warns once per process that it runs on its default config; keep the table clean.
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    let args: Vec<String> = std::env::args().collect();
    if args.get(1).map(String::as_str) == Some("server") {
        let (Some(run_id), Some(Ok(wait))) = (args.get(2), args.get(3).map(|s| s.parse())) else {
            eprintln!("usage: pingpong server <run-id> <strategy>");
            std::process::exit(2);
        };
        if let Err(e) = ping_pong_server(run_id, wait) {
            eprintln!("pingpong server failed: {e}");
            std::process::exit(1);
        }
        return;
    }
    let iterations: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(20_000);
    cleanup_stale_nodes();
    let exe = std::env::current_exe().expect("the example knows its own path");
    println!("iceoryx2 ping-pong between two processes, {iterations} round trips per strategy");
    println!(
        "{:<12} {:>9} {:>9} {:>9} {:>9}",
        "strategy", "min µs", "p50 µs", "p99 µs", "max µs"
    );
    for wait in [
        WaitStrategy::Spin,
        WaitStrategy::Yield,
        WaitStrategy::Block,
        WaitStrategy::Hybrid {
            spin: std::time::Duration::from_micros(20),
        },
        WaitStrategy::default(),
        WaitStrategy::Hybrid {
            spin: std::time::Duration::from_micros(200),
        },
    ] {
        let run_id = format!(
            "pingpong-{}-{}",
            std::process::id(),
            wait.to_string().replace(':', "-")
        );
        let mut server = Command::new(&exe)
            .args(["server", &run_id, &wait.to_string()])
            .stdin(Stdio::null())
            .spawn()
            .expect("failed to start the ping-pong server process");
        let result = ping_pong_client(&run_id, wait, iterations);
        let _ = server.wait();
        match result {
            Ok(rtts) => {
                let s = summarize(&rtts);
                let us = |ns: u64| ns as f64 / 1000.0;
                println!(
                    "{:<12} {:>9.2} {:>9.2} {:>9.2} {:>9.2}",
                    wait.to_string(),
                    us(s.min),
                    us(s.p50),
                    us(s.p99),
                    us(s.max)
                );
            }
            Err(e) => println!("{:<12} failed: {e}", wait.to_string()),
        }
    }
}
