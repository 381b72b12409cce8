//! Fault fixture used by `tests/transport.rs::dead_peers_reports_sigkilled_follower_works`: a
//! follower node that announces itself and then waits to be killed with SIGKILL.
//!
//! Usage: `killed_follower_node <run-id> <n-followers> <index>`. Prints `ready` on stdout once
//! its node and ports exist; exits by itself after 60 s so it never outlives a crashed test.

use std::io::Write;
use std::time::Duration;

use ptswarm_transport::{IceoryxFollower, WaitStrategy};

fn main() {
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    let args: Vec<String> = std::env::args().collect();
    if args.len() != 4 {
        eprintln!("usage: killed_follower_node <run-id> <n-followers> <index>");
        std::process::exit(2);
    }
    let (Ok(n), Ok(index)) = (args[2].parse::<usize>(), args[3].parse::<usize>()) else {
        eprintln!("killed_follower_node: <n-followers> and <index> must be numbers");
        std::process::exit(2);
    };
    let follower = match IceoryxFollower::new(&args[1], index, &[None], &[], n, WaitStrategy::Block)
    {
        Ok(f) => f,
        Err(e) => {
            eprintln!("killed_follower_node: failed to create the follower endpoint: {e}");
            std::process::exit(1);
        }
    };
    println!("ready");
    let _ = std::io::stdout().flush();
    std::thread::sleep(Duration::from_secs(60));
    drop(follower);
}
