//! A foreign publisher next to a running swarm (`crates/transport-iceoryx2/src/bin/rogue_publisher.rs`): its
//! samples are dropped, counted by the process that received them, and reported in
//! `summary.json`; the run is bit-identical to the single-process one.

use std::io::{BufRead, BufReader, Read};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use crate::support::{
    assert_clean, exits_within, ptswarm, serial, sim_digest, summary, topology, unique_run_id,
    RunDir,
};

/// Every category the rogue sends, as named in `summary.json`.
const CATEGORIES: [&str; 7] = [
    "foreign_run",
    "stale_tick",
    "future_tick",
    "non_finite",
    "bad_layout",
    "wrong_sender",
    "untrusted_publisher",
];

/// Starts the rogue on run `run_id` of `n` followers and waits until its ports exist.
fn start_rogue(run_id: &str, n: usize) -> Child {
    let mut child = Command::new(crate::support::fixture("rogue_publisher"))
        .args([run_id, &n.to_string(), "--hz", "200", "--max-seconds", "60"])
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("start rogue_publisher");
    let mut line = String::new();
    BufReader::new(child.stdout.as_mut().unwrap())
        .read_line(&mut line)
        .unwrap();
    assert_eq!(line.trim(), "ready", "rogue_publisher did not start");
    child
}

/// Waits up to `limit` for `child` (started by this test) to exit; kills it by PID after that.
fn reap(child: &mut Child, limit: Duration) -> String {
    exits_within(child, limit);
    let status = child.wait().unwrap();
    let mut out = String::new();
    child
        .stdout
        .take()
        .unwrap()
        .read_to_string(&mut out)
        .unwrap();
    assert!(status.success(), "rogue_publisher: {status}, {out}");
    out
}

fn count(counters: &serde_json::Value, category: &str) -> u64 {
    counters[category]
        .as_u64()
        .unwrap_or_else(|| panic!("no {category} in {counters}"))
}

/// Proves a foreign process publishing on every state, command, share and clock service of a
/// running swarm (another run's tag, stale and future ticks, NaN, an unknown layout, the wrong
/// sender, and forgeries valid in every field, with wake-ups) cannot corrupt it, nor can the
/// tester's case of issue 15 (once, a finite, correctly tagged state for F2 200 ticks ahead,
/// and one of the current tick): the paper swarm (6 processes, paced at 1 kHz for 5 s so the
/// rogue sends about a thousand rounds; a 5 s tick timeout so that load never declares a
/// follower hung) completes with the trace digest of `ptswarm sim`, no fault recorded, and
/// `summary.json` reports drops in every category, both by the plant (commands) and by the
/// followers (states and shares), forgeries as `untrusted_publisher` by the plant, the leader
/// (clock) and F2, with no process unreported; nothing of the run remains. Before publisher
/// identity and the tick window, the forgeries were taken as the newest state, share, command
/// and clock, and the run derailed.
#[test]
fn rogue_publisher_cannot_corrupt_a_running_swarm_works() {
    let _guard = serial();
    let dir = RunDir::new("rogue");
    let run_id = unique_run_id("rogue");
    // First, so that it is there from tick 0 (it even creates the services).
    let mut rogue = start_rogue(&run_id, 4);
    let out = ptswarm()
        .arg("launch")
        .arg(topology("paper.toml"))
        .arg("--out")
        .arg(&dir.0)
        .args([
            "--run-id",
            &run_id,
            "--no-report",
            "--duration",
            "5",
            "--rate",
            "1000",
            // Liveness is not under test: a loaded machine must not declare anyone hung.
            "--tick-timeout-ms",
            "5000",
            // Neither is scheduling: under the paced default, SCHED_FIFO, the rogue
            // (SCHED_OTHER) runs only between rounds and its forged command of the current
            // tick rarely reaches the plant while it collects that tick.
            "--rt-priority",
            "0",
        ])
        .output()
        .unwrap();
    let rogue_out = reap(&mut rogue, Duration::from_secs(10));
    assert!(
        out.status.success(),
        "launch failed: {}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(rogue_out.contains("rounds"), "{rogue_out}");
    assert!(rogue_out.contains("one-shot at tick"), "{rogue_out}");

    let s = summary(&dir.0);
    assert_eq!(s["completed"], true);
    assert!(
        s["faults"].as_array().unwrap().is_empty(),
        "faults: {}",
        s["faults"]
    );
    assert_eq!(
        s["trace_digest"].as_str().unwrap(),
        sim_digest(&topology("paper.toml"), Some("5"))
    );

    let drops = &s["dropped_samples"];
    assert_eq!(drops["unreported"], serde_json::json!([]), "{drops}");
    let by = drops["by_process"].as_object().unwrap();
    for p in ["plant", "leader", "F1", "F2", "F3", "F4"] {
        assert!(by.contains_key(p), "no drops of {p}: {drops}");
    }
    for c in CATEGORIES {
        assert!(count(&drops["total"], c) > 0, "no {c} drop: {drops}");
        assert!(count(&by["plant"], c) > 0, "plant: no {c} drop: {drops}");
        let followers: u64 = ["F1", "F2", "F3", "F4"]
            .iter()
            .map(|f| count(&by[*f], c))
            .sum();
        assert!(followers > 0, "followers: no {c} drop: {drops}");
        let sum: u64 = by.values().map(|v| count(v, c)).sum();
        assert_eq!(count(&drops["total"], c), sum, "{c}: total is not the sum");
    }
    for (p, c) in [
        ("plant", "untrusted_publisher"),
        ("leader", "untrusted_publisher"),
        ("leader", "future_tick"),
        ("F2", "untrusted_publisher"),
        ("F2", "future_tick"),
    ] {
        assert!(count(&by[p], c) > 0, "{p}: no {c} drop: {drops}");
    }
    assert_clean(&run_id);
}
