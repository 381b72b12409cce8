//! The chaos soak of `scripts/chaos.sh`, one minute of it: a paced swarm of real processes
//! with a seeded schedule of follower SIGKILLs + `--rejoin` restarts and SIGSTOP/SIGCONTs.

use std::process::Command;

use crate::support::{leftovers, repo, serial, topology, unique_run_id, RunDir};

/// Proves a minute of random follower kills, restarts and hangs is told one for one in
/// `summary.json` (dead, rejoined, hung, rejoined), the run completes all 60 000 ticks without
/// NaN, the plant's open file descriptors do not grow, and no iceoryx2 resource is left.
/// (Leader stops are left to the script's default `CHAOS_TARGETS=all`: the leader's
/// hung/resumed bookkeeping is the `roles` branch's.)
#[test]
fn chaos_minute_of_follower_faults_is_told_one_for_one_works() {
    let _guard = serial();
    let dir = RunDir::new("chaos");
    let run_id = unique_run_id("chaos");
    let out = Command::new("bash")
        .arg(repo().join("scripts/chaos.sh"))
        .arg(topology("paper.toml"))
        .args(["1", "11"])
        .arg(&dir.0)
        .env("PTSWARM_BIN", env!("CARGO_BIN_EXE_ptswarm"))
        .env("CHAOS_TARGETS", "followers")
        .env("CHAOS_RUN_ID", &run_id)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.0.join("chaos.json")).unwrap()).unwrap();
    assert!(r["faults_injected"].as_u64().unwrap() >= 6, "{r}");
    assert_eq!(r["faults_injected"], r["faults_in_summary"], "{r}");
    assert_eq!(r["mismatched"], serde_json::json!({}), "{r}");
    assert_eq!(r["ticks"], 60_000);
    assert_eq!(r["nan"], false);
    // The script's `iceoryx2_left` counts every iceoryx2 file of the host created during the
    // soak (other runs included); what this run left is checked exactly by `leftovers` below.
    let fds = r["plant_fds"].as_array().unwrap();
    assert!(
        fds[1].as_u64() <= fds[0].as_u64().map(|f| f + 4),
        "fds grew: {r}"
    );
    let left = leftovers(&run_id);
    assert!(left.is_empty(), "left behind: {left:?}");
}
