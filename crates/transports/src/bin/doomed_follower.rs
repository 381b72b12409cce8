//! Fault fixture of the conformance suite (`dead_peers_reports_killed_follower_works`,
//! `cleanup_stale_removes_killed_node_works`): a follower endpoint of the given backend that
//! announces itself and then waits to be killed with SIGKILL.
//!
//! Usage: `doomed_follower <transport> <run-id> <n-followers> <index>`. Prints `ready` on
//! stdout once its endpoint exists; exits by itself after 60 s so it never outlives a crashed
//! test.

use std::io::Write;
use std::process::ExitCode;
use std::time::Duration;

use ptswarm_transport::WaitStrategy;
use ptswarm_transports::TransportKind;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().collect();
    let usage = "usage: doomed_follower <transport> <run-id> <n-followers> <index>";
    let [_, kind, run_id, n, index] = args.as_slice() else {
        eprintln!("{usage}");
        return ExitCode::from(2);
    };
    let (Ok(kind), Ok(n), Ok(index)) = (
        kind.parse::<TransportKind>(),
        n.parse::<usize>(),
        index.parse::<usize>(),
    ) else {
        eprintln!("{usage}");
        return ExitCode::from(2);
    };
    let follower = match ptswarm_transports::follower(
        kind,
        run_id,
        index,
        &[None],
        &[],
        n.into(),
        WaitStrategy::Block,
    ) {
        Ok(f) => f,
        Err(e) => {
            eprintln!("doomed_follower: cannot create the follower endpoint: {e}");
            return ExitCode::FAILURE;
        }
    };
    println!("ready");
    let _ = std::io::stdout().flush();
    std::thread::sleep(Duration::from_secs(60));
    drop(follower);
    ExitCode::SUCCESS
}
