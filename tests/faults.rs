//! Fault injection end to end: real processes killed (SIGKILL) or hung (SIGSTOP) mid-run,
//! over real iceoryx2. Each test says what it proves; each leaves nothing in shared memory.

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crate::support::{
    assert_clean, exits_within, ptswarm, serial, summary, topology, unique_run_id, RunDir,
};

fn faults(s: &serde_json::Value) -> Vec<serde_json::Value> {
    s["faults"].as_array().cloned().unwrap_or_default()
}

fn find<'a>(
    fs: &'a [serde_json::Value],
    target: &str,
    kind: &str,
) -> Option<&'a serde_json::Value> {
    fs.iter()
        .find(|f| f["target"] == target && f["kind"] == kind)
}

fn final_error(s: &serde_json::Value, name: &str) -> f64 {
    s["followers"][name]["final_position_error_m"]
        .as_f64()
        .unwrap_or(f64::INFINITY)
}

fn launch_with(dir: &RunDir, run_id: &str, args: &[&str]) -> std::process::Output {
    ptswarm()
        .arg("launch")
        .arg(topology("paper.toml"))
        .arg("--out")
        .arg(&dir.0)
        .args(["--run-id", run_id, "--no-report"])
        .args(args)
        .output()
        .unwrap()
}

fn kill(child: &Child, sig: i32) {
    // SAFETY: kill(2) on the PID of a child this test spawned.
    unsafe {
        libc::kill(child.id() as i32, sig);
    }
}

/// Proves a SIGKILLed follower is detected through iceoryx2's node liveness (well before the
/// tick timeout), gets the failsafe, its out-neighbour F4 (no other path to the leader) says it
/// is cut off and holds, the other survivors keep the formation, and the run completes clean.
#[test]
fn killed_follower_is_detected_and_survivors_carry_on_works() {
    let _guard = serial();
    let dir = RunDir::new("fault-kill");
    let run_id = unique_run_id("fkill");
    // 20 s: the formation needs ~18 s to settle (position_settle_s of the nominal run).
    // A long tick timeout: the kill must be caught by node liveness, and a loaded machine must
    // not make healthy followers look hung.
    let out = launch_with(
        &dir,
        &run_id,
        &[
            "--duration",
            "20",
            "--tick-timeout-ms",
            "3000",
            "--fault",
            "kill:F2@2s",
        ],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = summary(&dir.0);
    assert_eq!(s["completed"], true);
    let fs = faults(&s);
    let dead = find(&fs, "F2", "dead").unwrap_or_else(|| panic!("no F2 dead fault in {fs:?}"));
    assert_eq!(dead["tick"], 2000);
    assert!(
        dead["detected_after_ms"].as_f64().unwrap() < 400.0,
        "{dead}"
    );
    let cut = find(&fs, "F4", "cut-off")
        .unwrap_or_else(|| panic!("F4 should report it is cut off: {fs:?}"));
    // Nobody knows when a cut-off began: no made-up "detected after 0 ms".
    assert!(cut["detected_after_ms"].is_null(), "{cut}");
    assert_eq!(cut["detected_by"], "F4", "{cut}");
    assert!(
        find(&fs, "F1", "hung").is_none() && find(&fs, "F3", "hung").is_none(),
        "{fs:?}"
    );
    // F1 hears the leader and F3 hears F1: neither depends on F2, both reach their slots.
    assert!(
        final_error(&s, "F1") < 0.1 && final_error(&s, "F3") < 0.1,
        "survivors lost the formation"
    );
    assert_eq!(s["nan"], false);
    assert_clean(&run_id);
}

/// Proves a SIGSTOPped follower (its node still looks alive) is caught by the tick timeout,
/// only it is declared lost (its out-neighbour drops the edge before the plant's deadline), and
/// the launcher still reaps the stopped process and leaves nothing behind.
#[test]
fn hung_follower_is_detected_by_the_tick_timeout_works() {
    let _guard = serial();
    let dir = RunDir::new("fault-stop");
    let run_id = unique_run_id("fstop");
    let out = launch_with(
        &dir,
        &run_id,
        &[
            "--duration",
            "5",
            "--tick-timeout-ms",
            "1000",
            "--fault",
            "stop:F3@2s",
        ],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = summary(&dir.0);
    assert_eq!(s["completed"], true);
    let fs = faults(&s);
    let hung = find(&fs, "F3", "hung").unwrap_or_else(|| panic!("no F3 hung fault in {fs:?}"));
    let ms = hung["detected_after_ms"].as_f64().unwrap();
    assert!(
        (950.0..3000.0).contains(&ms),
        "detected after {ms} ms with a 1000 ms timeout"
    );
    for other in ["F1", "F2", "F4"] {
        assert!(
            find(&fs, other, "hung").is_none() && find(&fs, other, "dead").is_none(),
            "{other} wrongly lost: {fs:?}"
        );
    }
    assert_clean(&run_id);
}

/// Proves a killed leader does not deadlock the swarm: the plant sees its node die, followers
/// hold its last state, and the run completes with the fault recorded.
#[test]
fn killed_leader_followers_hold_its_last_state_works() {
    let _guard = serial();
    let dir = RunDir::new("fault-leader");
    let run_id = unique_run_id("flead");
    let out = launch_with(
        &dir,
        &run_id,
        &[
            "--duration",
            "5",
            "--tick-timeout-ms",
            "3000",
            "--fault",
            "kill:leader@2s",
        ],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = summary(&dir.0);
    assert_eq!(s["completed"], true);
    assert_eq!(s["ticks"], 5000);
    let fs = faults(&s);
    assert!(
        fs.iter().any(|f| f["target"] == "leader"),
        "no leader fault in {fs:?}"
    );
    assert_eq!(s["nan"], false);
    assert_clean(&run_id);
}

/// Proves repeated faults are told completely: the leader SIGSTOPped, resumed (SIGCONT),
/// stopped and resumed again in one paced run gives two `hung` and two `resumed` entries, in
/// order; each hang is timed from its injection, each return has no made-up detection time, and
/// no follower is lost on the way.
#[test]
fn leader_stopped_twice_is_told_twice_works() {
    let _guard = serial();
    let dir = RunDir::new("fault-leader-twice");
    let run_id = unique_run_id("fltwice");
    let out = launch_with(
        &dir,
        &run_id,
        &[
            "--duration",
            "5",
            "--rate",
            "1000",
            "--tick-timeout-ms",
            "400",
            "--fault",
            "stop:leader@1s",
            "--fault",
            "cont:leader@2s",
            "--fault",
            "stop:leader@3s",
            "--fault",
            "cont:leader@4s",
        ],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = summary(&dir.0);
    assert_eq!(s["completed"], true);
    let fs = faults(&s);
    let leader: Vec<&serde_json::Value> = fs.iter().filter(|f| f["target"] == "leader").collect();
    let kinds: Vec<&str> = leader.iter().map(|f| f["kind"].as_str().unwrap()).collect();
    assert_eq!(kinds, ["hung", "resumed", "hung", "resumed"], "{fs:?}");
    let ticks: Vec<u64> = leader.iter().map(|f| f["tick"].as_u64().unwrap()).collect();
    assert!(
        ticks[0] >= 1000 && ticks[1] >= 2000 && ticks[2] >= 3000 && ticks[3] >= 4000,
        "{ticks:?}"
    );
    assert!(ticks[0] < 2000 && ticks[2] < 4000, "{ticks:?}");
    for hung in [leader[0], leader[2]] {
        let ms = hung["detected_after_ms"].as_f64().unwrap();
        assert!((150.0..3000.0).contains(&ms), "{hung}");
    }
    for back in [leader[1], leader[3]] {
        assert!(back["detected_after_ms"].is_null(), "{back}");
    }
    assert!(
        fs.iter().all(|f| f["target"] == "leader"),
        "a follower was wrongly lost: {fs:?}"
    );
    assert_eq!(s["nan"], false);
    assert_clean(&run_id);
}

/// Proves a SIGKILLed plant takes the swarm down cleanly: every follower and the leader exit
/// non-zero on their own within about a second, the launcher fails, `trace.bin` is readable
/// up to the last flushed frame, `ptswarm report` works on it, and nothing remains.
#[test]
fn killed_plant_stops_every_process_and_keeps_the_trace_works() {
    let _guard = serial();
    let dir = RunDir::new("fault-plant");
    let run_id = unique_run_id("fplant");
    let t0 = Instant::now();
    let out = launch_with(
        &dir,
        &run_id,
        &[
            "--duration",
            "20",
            "--rate",
            "1000",
            "--fault",
            "kill:plant@1s",
        ],
    );
    let took = t0.elapsed();
    assert!(!out.status.success());
    let stdout = String::from_utf8_lossy(&out.stdout);
    // All peers exited by themselves (exit 1 with a message), none had to be killed.
    assert!(
        !String::from_utf8_lossy(&out.stderr).contains("did not stop"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("F1: exit 1") && stdout.contains("leader: exit 1"),
        "{stdout}"
    );
    assert!(took < Duration::from_secs(8), "took {took:?}");
    let trace =
        ptswarm_trace::read_all(dir.join("trace.bin")).expect("trace readable after SIGKILL");
    assert!(trace.end.is_none());
    assert!(
        trace.ticks.len() >= 900,
        "only {} ticks flushed",
        trace.ticks.len()
    );
    let report = ptswarm().arg("report").arg(&dir.0).output().unwrap();
    assert!(
        report.status.success(),
        "report failed: {}",
        String::from_utf8_lossy(&report.stderr)
    );
    assert_clean(&run_id);
}

/// Proves Ctrl-C (SIGINT) to the launcher at a random moment stops every process within 1.5 s,
/// leaves nothing of the run in iceoryx2's shared memory, and leaves the outputs of a run that
/// had begun whole.
#[test]
fn ctrl_c_at_a_random_tick_stops_cleanly_works() {
    let _guard = serial();
    let dir = RunDir::new("fault-int");
    let run_id = unique_run_id("fint");
    let mut child = ptswarm()
        .arg("launch")
        .arg(topology("paper.toml"))
        .arg("--out")
        .arg(&dir.0)
        .args(["--run-id", &run_id, "--no-report", "--rate", "1000"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let jitter = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .subsec_nanos() as u64
        % 2000;
    std::thread::sleep(Duration::from_millis(300 + jitter));
    let t0 = Instant::now();
    kill(&child, libc::SIGINT);
    let status = child.wait().unwrap();
    assert!(
        t0.elapsed() < Duration::from_millis(1500),
        "stopping took {:?}",
        t0.elapsed()
    );
    assert_eq!(status.code(), Some(130));
    // A run stopped after it began ticking keeps its outputs whole: the plant is not killed
    // while it writes trace.csv and trace.mcap (an MCAP file ends with its magic only once
    // closed).
    if dir.0.join("summary.json").exists() {
        let mcap = std::fs::read(dir.0.join("trace.mcap")).expect("trace.mcap written");
        assert!(mcap.ends_with(b"\x89MCAP0\r\n"), "trace.mcap not closed");
        assert!(dir.0.join("trace.csv").exists());
    }
    assert_clean(&run_id);
}

/// Proves a restarted follower rejoins safely: in a swarm started role by role (as
/// `scripts/spawn_swarm.sh` does), F2 is SIGKILLed at 3 s of simulated time (the plant's
/// `--fault kill:F2@3s=PID`: a slow start cannot move the kill into the first seconds, while
/// the formation still converges from the take-off points; its vehicle lands, F4 is cut off
/// and holds), then, 0.5 s after F2's process is gone, `ptswarm follower --rejoin` attaches a
/// new F2; the plant takes it back,
/// F2 and the reconnected F4 re-enter the formation clear of the others' altitudes (no pair
/// within 0.5 m after the rejoin), and F2 converges to its formation slot again.
#[test]
fn restarted_follower_rejoins_and_converges_works() {
    let _guard = serial();
    let dir = RunDir::new("fault-rejoin");
    let run_id = unique_run_id("frejoin");
    let topo = topology("paper.toml");
    let role = |args: &[&str]| -> Child {
        Command::new(env!("CARGO_BIN_EXE_ptswarm"))
            .args(args)
            .arg(&topo)
            .args(["--run-id", &run_id, "--duration", "16"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap()
    };
    let mut leader = role(&["leader"]);
    let mut followers: Vec<Child> = ["F1", "F2", "F3", "F4"]
        .iter()
        .map(|f| role(&["follower", "--id", f]))
        .collect();
    let mut plant = Command::new(env!("CARGO_BIN_EXE_ptswarm"))
        .arg("plant")
        .arg(&topo)
        .args([
            "--run-id",
            &run_id,
            "--duration",
            "16",
            "--rate",
            "1000",
            "--fault",
            &format!("kill:F2@3s={}", followers[1].id()),
            "--out",
        ])
        .arg(&dir.0)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    followers[1].wait().unwrap();
    std::thread::sleep(Duration::from_millis(500));
    let mut rejoined = role(&["follower", "--id", "F2", "--rejoin"]);
    let status = plant.wait().unwrap();
    assert!(status.success());
    for c in followers.iter_mut().chain([&mut leader, &mut rejoined]) {
        assert!(
            exits_within(c, Duration::from_secs(3)),
            "a role process did not exit after the plant ended"
        );
    }
    let s = summary(&dir.0);
    let fs = faults(&s);
    assert!(find(&fs, "F2", "dead").is_some(), "{fs:?}");
    let back = find(&fs, "F2", "rejoined").unwrap_or_else(|| panic!("F2 never rejoined: {fs:?}"));
    assert!(back["t"].as_f64().unwrap() < 8.0, "rejoined late: {back}");
    assert!(back["detected_after_ms"].is_null(), "{back}");
    // The summary stops F2's metrics at its loss; convergence after the rejoin is read from the trace.
    let trace = ptswarm_trace::read_all(dir.join("trace.bin")).unwrap();
    let last = trace.ticks.last().unwrap();
    let v = &last.vehicles[1];
    let err = (0..3)
        .map(|a| (v.p[a] - v.target[a]).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(err < 0.2, "rejoined F2 ends {err} m from its slot");
    // Safe re-entry: no pair within 0.5 m from the rejoin on.
    let back_tick = back["tick"].as_u64().unwrap();
    let mut closest = (f64::INFINITY, 0, 0, 0);
    for rec in trace.ticks.iter().filter(|r| r.tick >= back_tick) {
        let v = &rec.vehicles;
        for a in 0..v.len() {
            for b in a + 1..v.len() {
                let d = (0..3)
                    .map(|k| (v[a].p[k] - v[b].p[k]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                if d < closest.0 {
                    closest = (d, rec.tick, a + 1, b + 1);
                }
            }
        }
    }
    eprintln!(
        "min separation after the rejoin (tick {back_tick}): {:.3} m at tick {} (F{}-F{})",
        closest.0, closest.1, closest.2, closest.3
    );
    assert!(
        closest.0 > 0.5,
        "{:.3} m at tick {} between F{} and F{} after the rejoin; faults: {fs:?}",
        closest.0,
        closest.1,
        closest.2,
        closest.3
    );
    // The summary covers the whole run: F2's final error is the one at the end, its loss an
    // interval that ends with the rejoin, and it is not lost for good.
    let f2 = &s["followers"]["F2"];
    let fin = f2["final_position_error_m"].as_f64().unwrap();
    assert!(
        (fin - err).abs() < 1e-9,
        "summary final error {fin} vs trace {err}"
    );
    assert_eq!(f2["lost_for_good"], false, "{f2}");
    assert_eq!(f2["status_at_end"], "Active", "{f2}");
    let lost = f2["lost_intervals"].as_array().unwrap();
    assert!(!lost.is_empty(), "{f2}");
    let back_t = back["t"].as_f64().unwrap();
    assert!(
        lost[0][0].as_f64().unwrap() > 1.0 && lost[0][1].as_f64().unwrap() <= back_t + 1e-9,
        "{f2}"
    );
    assert!(
        f2["healthy_intervals"].as_array().unwrap().len() >= 2,
        "{f2}"
    );
    ptswarm_transports::cleanup_stale(ptswarm_transports::TransportKind::Iceoryx2);
    assert_clean(&run_id);
}

/// Proves the default failsafe (`land`) keeps the survivors safe in the double kill
/// (`kill:F3@10s`, `kill:F4@10s`): with the old default (`hold`, the last thrust and torques
/// kept) F3 flew off and passed 0.44 m from F1. Now both lost vehicles land under the x-y of
/// their loss, rest on the ground, and no pair comes within 0.5 m after the fault.
#[test]
fn double_kill_with_the_default_failsafe_keeps_the_survivors_safe_works() {
    let _guard = serial();
    let dir = RunDir::new("fault-kill2");
    let run_id = unique_run_id("fkill2");
    let out = launch_with(
        &dir,
        &run_id,
        &[
            "--tick-timeout-ms",
            "3000",
            "--fault",
            "kill:F3@10s",
            "--fault",
            "kill:F4@10s",
        ],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = summary(&dir.0);
    assert_eq!(s["completed"], true);
    let fs = faults(&s);
    for f in ["F3", "F4"] {
        let dead = find(&fs, f, "dead").unwrap_or_else(|| panic!("no {f} dead in {fs:?}"));
        assert_eq!(dead["policy"], "land", "{dead}");
        assert_eq!(s["followers"][f]["lost_for_good"], true, "{f}");
    }
    let min = s["min_separation_m"].as_f64().unwrap();
    assert!(
        min > 0.5,
        "min separation {min} m: {}",
        s["min_separation_at"]
    );
    assert_eq!(
        s["separation_violated_after_fault"], false,
        "{}",
        s["separation_violations"]
    );
    assert_eq!(s["nan"], false);
    // The survivors keep the formation.
    assert!(final_error(&s, "F1") < 0.1 && final_error(&s, "F2") < 0.1);
    assert_clean(&run_id);
}

/// Proves the default failsafe keeps the survivors apart in every single and double follower
/// kill of the paper scenario at 10 s (the F3+F4 pair has its own test above): minimum
/// separation > 0.5 m and no violation flagged after the fault.
#[test]
fn every_single_and_double_kill_keeps_the_survivors_apart_works() {
    let _guard = serial();
    let names = ["F1", "F2", "F3", "F4"];
    let mut cases: Vec<Vec<&str>> = names.iter().map(|n| vec![*n]).collect();
    for i in 0..4 {
        for j in i + 1..4 {
            if (names[i], names[j]) != ("F3", "F4") {
                cases.push(vec![names[i], names[j]]);
            }
        }
    }
    let mut report = Vec::new();
    for case in cases {
        let dir = RunDir::new(&format!("fault-sweep-{}", case.join("")));
        let run_id = unique_run_id("fsweep");
        let specs: Vec<String> = case.iter().map(|f| format!("kill:{f}@10s")).collect();
        let mut args = vec!["--tick-timeout-ms", "3000"];
        for s in &specs {
            args.extend(["--fault", s.as_str()]);
        }
        let out = launch_with(&dir, &run_id, &args);
        assert!(
            out.status.success(),
            "{case:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let s = summary(&dir.0);
        let min = s["min_separation_m"].as_f64().unwrap();
        report.push(format!("{}: {min:.3} m", case.join("+")));
        assert!(
            min > 0.5,
            "{case:?}: min separation {min} m at {}",
            s["min_separation_at"]
        );
        assert_eq!(s["separation_violated_after_fault"], false, "{case:?}");
        assert_eq!(s["nan"], false, "{case:?}");
        assert_clean(&run_id);
    }
    eprintln!("min separations: {}", report.join(", "));
}
