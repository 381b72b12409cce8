//! The chaos soak of `scripts/chaos.sh`, one minute of it: a paced swarm of real processes
//! with a seeded schedule of follower SIGKILLs + `--rejoin` restarts, follower SIGSTOP/SIGCONTs
//! and leader SIGSTOP/SIGCONTs.

use std::process::Command;

use crate::support::{assert_clean, repo, serial, topology, unique_run_id, RunDir};

/// Proves a minute of random follower kills and restarts, follower hangs and leader hangs is
/// told one for one in `summary.json` (kill -> dead, restart -> rejoined, follower stop -> hung,
/// cont -> rejoined, leader stop -> hung, cont -> resumed), even when a kill races the tick
/// timeout on a loaded machine; the run completes all 60 000 ticks without NaN, the minimum
/// separation is reported, the plant's open file descriptors do not grow, and no iceoryx2
/// resource of the run is left.
#[test]
fn chaos_minute_of_faults_is_told_one_for_one_works() {
    let _guard = serial();
    let dir = RunDir::new("chaos");
    let run_id = unique_run_id("chaos");
    let out = Command::new("bash")
        .arg(repo().join("scripts/chaos.sh"))
        .arg(topology("paper.toml"))
        .args(["1", "11"])
        .arg(&dir.0)
        .env("PTSWARM_BIN", env!("CARGO_BIN_EXE_ptswarm"))
        .env("CHAOS_TARGETS", "all")
        .env("CHAOS_RUN_ID", &run_id)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let r: serde_json::Value = std::fs::read(dir.0.join("chaos.json"))
        .ok()
        .and_then(|b| serde_json::from_slice(&b).ok())
        .unwrap_or_else(|| {
            panic!(
                "no chaos.json: {stdout}\n{}",
                String::from_utf8_lossy(&out.stderr)
            )
        });
    eprintln!("chaos minute (seed 11): {r}");
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(r["faults_injected"].as_u64().unwrap() >= 6, "{r}");
    assert_eq!(r["faults_injected"], r["faults_in_summary"], "{r}");
    assert_eq!(r["mismatched"], serde_json::json!({}), "{r}");
    assert_eq!(r["plant_exit"], 0, "{r}");
    assert_eq!(r["ticks"], 60_000, "{r}");
    assert_eq!(r["completed"], true, "{r}");
    assert_eq!(r["nan"], false, "{r}");
    // The minimum separation and where it happened are reported (and any violation after a
    // fault is flagged in summary.json).
    let min = r["min_separation_m"].as_f64().unwrap_or(f64::NAN);
    assert!(min.is_finite() && min > 0.0, "{r}");
    assert!(r["min_separation_at"].is_object(), "{r}");
    assert!(r["separation_violated_after_fault"].is_boolean(), "{r}");
    let fds = r["plant_fds"].as_array().unwrap();
    assert!(
        fds[1].as_u64() <= fds[0].as_u64().map(|f| f + 4),
        "fds grew: {r}"
    );
    // The script's `iceoryx2_left` counts every iceoryx2 file of the host created during the
    // soak (other runs included); what this run left is checked exactly here.
    assert_clean(&run_id);
}
