//! The multi-process swarm (`ptswarm launch`): every follower its own OS process over real
//! iceoryx2 shared memory, bit-identical to the single-process run, and clean afterwards.

use std::process::Stdio;
use std::time::{Duration, Instant};

use crate::support::{
    assert_clean, children_of, exits_within, ptswarm, serial, sim_digest, summary, topology,
    unique_run_id, RunDir,
};

fn launch(
    topo: &std::path::Path,
    dir: &RunDir,
    run_id: &str,
    extra: &[&str],
) -> std::process::Output {
    let out = ptswarm()
        .arg("launch")
        .arg(topo)
        .arg("--out")
        .arg(&dir.0)
        .args(["--run-id", run_id, "--no-report"])
        // A loaded CI machine must not make a healthy follower look hung (that would change
        // the trace): these tests are about bit-identity, not fault detection.
        .args(["--tick-timeout-ms", "10000"])
        .args(extra)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "launch failed: {}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Proves the central invariant: the paper scenario run as 6 OS processes over iceoryx2
/// (plant, leader, 4 followers) produces a trace bit-identical to the single-process run, the
/// summary lists every process with its PID, and nothing of the run remains in shared memory.
#[test]
fn launch_paper_is_bit_identical_to_sim_works() {
    let _guard = serial();
    let topo = topology("paper.toml");
    let dir = RunDir::new("launch-paper");
    let run_id = unique_run_id("paper");
    launch(&topo, &dir, &run_id, &[]);
    let s = summary(&dir.0);
    assert_eq!(s["mode"], "launch");
    assert_eq!(s["ticks"], 30_000);
    assert_eq!(s["completed"], true);
    assert_eq!(s["trace_digest"].as_str().unwrap(), sim_digest(&topo, None));
    let procs = s["processes"].as_object().unwrap();
    for role in ["plant", "leader", "F1", "F2", "F3", "F4"] {
        assert!(
            procs[role]["pid"].as_u64().unwrap() > 0,
            "no pid for {role}"
        );
    }
    assert_clean(&run_id);
}

/// Proves a launcher whose stdout and stderr are closed before it writes a word (`ptswarm
/// launch ... | head -1`) runs the swarm to the end all the same: exit 0, a complete run
/// bit-identical to sim, nothing left behind. Its messages are dropped; before, the first one
/// panicked the launcher ("failed printing to stdout: Broken pipe", exit 101, no run).
#[test]
fn launch_with_closed_stdout_and_stderr_still_runs_works() {
    let _guard = serial();
    let topo = topology("paper.toml");
    let dir = RunDir::new("launch-closed-pipes");
    let run_id = unique_run_id("closedpipe");
    let mut child = ptswarm()
        .arg("launch")
        .arg(&topo)
        .args([
            "--run-id",
            &run_id,
            "--duration",
            "1",
            "--no-mcap",
            "--no-report",
        ])
        .args(["--tick-timeout-ms", "10000", "--out"])
        .arg(&dir.0)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    drop(child.stderr.take());
    let status = child.wait().unwrap();
    assert!(status.success(), "launch: {status}");
    let s = summary(&dir.0);
    assert_eq!(s["completed"], true);
    assert_eq!(
        s["trace_digest"].as_str().unwrap(),
        sim_digest(&topo, Some("1"))
    );
    assert_clean(&run_id);
}

/// Proves the same invariant over the Unix-socket backend: `launch --transport uds` of the
/// paper scenario is bit-identical to the single-process run, and leaves no socket or lock
/// file (nor anything in iceoryx2).
#[test]
fn launch_uds_paper_is_bit_identical_to_sim_works() {
    let _guard = serial();
    let topo = topology("paper.toml");
    let dir = RunDir::new("launch-uds-paper");
    let run_id = unique_run_id("uds-paper");
    launch(&topo, &dir, &run_id, &["--transport", "uds"]);
    let s = summary(&dir.0);
    assert_eq!(s["completed"], true);
    assert_eq!(s["ticks"], 30_000);
    assert_eq!(s["trace_digest"].as_str().unwrap(), sim_digest(&topo, None));
    assert_clean(&run_id);
}

/// Proves bit-identity also holds with a cycle between followers (F3 <-> F4), where each
/// follower waits for a neighbour that waits for it.
#[test]
fn launch_with_a_follower_cycle_is_bit_identical_to_sim_works() {
    let _guard = serial();
    let topo = topology("cycle-4.toml");
    let dir = RunDir::new("launch-cycle");
    let run_id = unique_run_id("cycle");
    launch(&topo, &dir, &run_id, &["--duration", "5"]);
    assert_eq!(
        summary(&dir.0)["trace_digest"].as_str().unwrap(),
        sim_digest(&topo, Some("5"))
    );
    assert_clean(&run_id);
}

/// Proves every wait strategy runs the lock-step to the same numbers (short run).
#[test]
fn launch_every_wait_strategy_gives_the_same_trace_works() {
    let _guard = serial();
    let topo = topology("paper.toml");
    let reference = sim_digest(&topo, Some("1"));
    for wait in ["yield", "block", "hybrid", "timed"] {
        let dir = RunDir::new("launch-wait");
        let run_id = unique_run_id(wait);
        launch(&topo, &dir, &run_id, &["--duration", "1", "--wait", wait]);
        assert_eq!(
            summary(&dir.0)["trace_digest"].as_str().unwrap(),
            reference,
            "wait {wait}"
        );
        assert_clean(&run_id);
    }
}

/// Proves a paced run is bit-identical to `sim` with the time-triggered wait and with the
/// lock-step default, and under either overrun policy, and that the plant reports the CPU of
/// every process, whether it held `/dev/cpu_dma_latency` (`--no-dma-latency`: off), its
/// scheduling policy (SCHED_FIFO 20 by default where permitted, `--rt-priority 0`:
/// SCHED_OTHER) and its overrun policy (`skip` by default, `--overrun catch-up`, which never
/// skips a period).
#[test]
fn launch_paced_timed_is_bit_identical_and_reports_cpu_works() {
    let _guard = serial();
    let topo = topology("paper.toml");
    let reference = sim_digest(&topo, Some("1"));
    let defaults_off: &[&str] = &[
        "--no-dma-latency",
        "--rt-priority",
        "0",
        "--overrun",
        "catch-up",
    ];
    for (wait, extra) in [("timed", None), ("hybrid", Some(defaults_off))] {
        let dir = RunDir::new("launch-paced");
        let run_id = unique_run_id(&format!("paced-{wait}"));
        let mut args = vec!["--duration", "1", "--rate", "1000", "--wait", wait];
        args.extend(extra.unwrap_or_default());
        launch(&topo, &dir, &run_id, &args);
        let s = summary(&dir.0);
        assert_eq!(
            s["trace_digest"].as_str().unwrap(),
            reference,
            "wait {wait}"
        );
        let cpu = &s["cpu"];
        assert!(cpu["per_tick_us"].as_f64().unwrap() > 0.0, "{cpu}");
        assert_eq!(
            cpu["processes"], 7,
            "plant, launcher, leader, 4 followers: {cpu}"
        );
        assert_eq!(cpu["ticks"], 999);
        // The window is the ticks after tick 0, not the start-up or the writing of the
        // outputs: ticks 1..=999 start 1 ms apart from the end of tick 0 on, so the window
        // lasts at least 998 ms and its rate never beats the pacing; it is shorter than the
        // plant's whole wall time.
        let rate = cpu["ticks_per_s"].as_f64().unwrap();
        assert!(rate > 0.0 && rate <= 1001.5, "{cpu}");
        // /proc/stat is readable here: the host's steal over the window is a number of ms.
        assert!(cpu["host_steal_ms"].is_u64(), "{cpu}");
        let window = cpu["wall_s"].as_f64().unwrap();
        assert!(window < s["wall_time_s"].as_f64().unwrap(), "{cpu} {s}");
        // A paced swarm of 6 processes runs SCHED_FIFO where permitted, unless told not to.
        let sched = s["scheduling"].as_str().unwrap();
        let fifo = extra.is_none() && ptswarm_cli::rt::fifo_permitted(20);
        assert_eq!(sched, if fifo { "SCHED_FIFO 20" } else { "SCHED_OTHER" });
        let dma = s["dma_latency"].as_str().unwrap();
        if extra.is_some() {
            assert_eq!(dma, "off");
        } else {
            assert!(dma == "held" || dma.starts_with("not permitted"), "{dma}");
        }
        let overrun = if extra.is_some() { "catch-up" } else { "skip" };
        assert_eq!(s["overrun"], overrun, "{s}");
        let latency: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.0.join("latency.json")).unwrap()).unwrap();
        let skipped = latency["pacing"]["skipped_periods"].as_u64().unwrap();
        if extra.is_some() {
            assert_eq!(skipped, 0, "catch-up skips no period");
        }
        assert_clean(&run_id);
    }
}

/// Proves clean shutdown: SIGTERM to the launcher mid-run stops every process within 1.5 s,
/// the trace stays readable, and nothing of the run remains in iceoryx2's shared memory.
#[test]
fn launch_sigterm_stops_everything_within_a_second_works() {
    let _guard = serial();
    let topo = topology("paper.toml");
    let dir = RunDir::new("launch-term");
    let run_id = unique_run_id("term");
    let mut child = ptswarm()
        .arg("launch")
        .arg(&topo)
        .arg("--out")
        .arg(&dir.0)
        .args(["--run-id", &run_id, "--no-report", "--rate", "1000"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Paced at 1 kHz the run would take 30 s; stop it after ~1.5 s.
    std::thread::sleep(Duration::from_millis(1500));
    let t0 = Instant::now();
    // SAFETY: kill(2) on the PID of the child this test spawned.
    unsafe {
        libc::kill(child.id() as i32, libc::SIGTERM);
    }
    let status = child.wait().unwrap();
    let took = t0.elapsed();
    assert!(
        took < Duration::from_millis(1500),
        "launcher took {took:?} to stop"
    );
    assert!(!status.success());
    let trace =
        ptswarm_trace::read_all(dir.join("trace.bin")).expect("trace readable after SIGTERM");
    assert!(!trace.ticks.is_empty());
    assert_clean(&run_id);
}

/// Proves the swarm scales in processes: a generated 16-follower ring (18 OS processes) runs
/// to completion and stays bit-identical to sim.
#[test]
fn launch_ring_of_16_runs_to_completion_works() {
    let _guard = serial();
    let topo = topology("ring-16.toml");
    let dir = RunDir::new("launch-ring");
    let run_id = unique_run_id("ring");
    launch(&topo, &dir, &run_id, &["--duration", "2"]);
    let s = summary(&dir.0);
    assert_eq!(s["completed"], true);
    assert_eq!(s["processes"].as_object().unwrap().len(), 16 + 3);
    assert_eq!(
        s["trace_digest"].as_str().unwrap(),
        sim_digest(&topo, Some("2"))
    );
    assert_clean(&run_id);
}

/// Proves the paced default beyond 4 processes per CPU: a generated ring of 16 followers (18
/// processes) paced at 1 kHz by default waits with `block` (what `launch` prints for `auto`),
/// runs SCHED_FIFO 20 where permitted, and stays bit-identical to sim.
#[test]
fn launch_paced_large_swarm_blocks_under_sched_fifo_works() {
    let _guard = serial();
    let topo = topology("ring-16.toml");
    let dir = RunDir::new("launch-paced-ring");
    let run_id = unique_run_id("paced-ring");
    let out = launch(&topo, &dir, &run_id, &["--duration", "1", "--rate", "1000"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    let expected = if 18 > 4 * cpus { "block" } else { "timed" };
    assert!(
        stdout.contains(&format!("launch: wait auto: {expected}")),
        "{stdout}"
    );
    let s = summary(&dir.0);
    assert_eq!(s["completed"], true);
    let fifo = ptswarm_cli::rt::fifo_permitted(20);
    assert_eq!(
        s["scheduling"].as_str().unwrap(),
        if fifo { "SCHED_FIFO 20" } else { "SCHED_OTHER" }
    );
    assert_eq!(
        s["trace_digest"].as_str().unwrap(),
        sim_digest(&topo, Some("1"))
    );
    assert_clean(&run_id);
}

/// Proves a lock-step swarm of more than 8 processes per CPU (a ring of 16 followers, 18
/// processes) by default waits with `block` under SCHED_FIFO 20 where permitted (what
/// `launch` prints for `auto`; `yield`, SCHED_OTHER, where not, or on more CPUs), that
/// `--rt-priority 0` keeps it on `yield`, and that both stay bit-identical to sim.
#[test]
fn launch_lockstep_large_swarm_blocks_under_sched_fifo_works() {
    let _guard = serial();
    let topo = topology("ring-16.toml");
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    let fifo = ptswarm_cli::rt::fifo_permitted(20);
    let blocks = fifo && 18 > 8 * cpus;
    for (extra, expected, scheduling) in [
        (
            &[][..],
            if blocks { "block" } else { "yield" },
            if blocks {
                "SCHED_FIFO 20"
            } else {
                "SCHED_OTHER"
            },
        ),
        (&["--rt-priority", "0"][..], "yield", "SCHED_OTHER"),
    ] {
        let dir = RunDir::new("launch-lockstep-ring");
        let run_id = unique_run_id("lockstep-ring");
        let mut args = vec!["--duration", "1"];
        args.extend_from_slice(extra);
        let out = launch(&topo, &dir, &run_id, &args);
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(
            stdout.contains(&format!("launch: wait auto: {expected}")),
            "{extra:?}: {stdout}"
        );
        let s = summary(&dir.0);
        assert_eq!(s["completed"], true);
        assert_eq!(s["scheduling"].as_str().unwrap(), scheduling, "{extra:?}");
        assert_eq!(
            s["trace_digest"].as_str().unwrap(),
            sim_digest(&topo, Some("1"))
        );
        assert_clean(&run_id);
    }
}

/// Proves that in a paced swarm whose followers wait with `block`, each follower runs
/// SCHED_FIFO at the run's priority minus its depth (`rt::follower_priority`), read from
/// `/proc/<pid>/stat` while the chain of 8 runs (F1 19, F2 18, ..., F8 12; plant and leader
/// 20), and that the run stays bit-identical to sim. Skipped, saying so, where SCHED_FIFO is
/// not permitted (needs root, CAP_SYS_NICE or RLIMIT_RTPRIO >= 20).
#[test]
fn paced_block_followers_run_at_the_priority_of_their_depth_works() {
    block_followers_run_at_the_priority_of_their_depth(&["--rate", "1000"], "3");
}

/// Proves the same in lock-step: `--wait block` without `--rt-priority` runs SCHED_FIFO 20
/// where permitted (`rt::default_scheduling`), the followers by depth, bit-identical to sim.
/// Skipped, saying so, where SCHED_FIFO is not permitted.
#[test]
fn lockstep_block_followers_run_at_the_priority_of_their_depth_works() {
    block_followers_run_at_the_priority_of_their_depth(&[], "60");
}

/// Launches the chain of 8 with `--wait block` and `args`, for `duration` simulated seconds,
/// and checks each role's policy and priority while it runs, then the digest.
fn block_followers_run_at_the_priority_of_their_depth(args: &[&str], duration: &str) {
    if !ptswarm_cli::rt::fifo_permitted(20) {
        eprintln!("skipped: SCHED_FIFO 20 is not permitted here (needs root, CAP_SYS_NICE or RLIMIT_RTPRIO >= 20)");
        return;
    }
    let _guard = serial();
    let topo = topology("chain-8.toml");
    let dir = RunDir::new("depth-priority");
    let run_id = unique_run_id("depth-prio");
    let mut launch = ptswarm()
        .arg("launch")
        .arg(&topo)
        .args(["--run-id", &run_id, "--duration", duration])
        .args(args)
        .args(["--wait", "block", "--no-mcap", "--no-report", "--out"])
        .arg(&dir.0)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // The launcher's children by role (`--id` or subcommand) -> (policy, rt_priority), fields
    // 41 and 40 of /proc/<pid>/stat (after the command name's closing parenthesis: 39 and 38).
    let sample = || {
        let mut seen = std::collections::BTreeMap::new();
        for (pid, name) in children_of(launch.id()) {
            let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
                continue;
            };
            let Some((_, rest)) = stat.rsplit_once(") ") else {
                continue;
            };
            let fields: Vec<&str> = rest.split_whitespace().collect();
            if fields.len() >= 40 {
                seen.insert(name, (fields[38].to_owned(), fields[37].to_owned()));
            }
        }
        seen
    };
    let expected: std::collections::BTreeMap<String, (String, String)> = (1..=8)
        .map(|i| (format!("F{i}"), ("1".to_owned(), (20 - i).to_string())))
        .chain(["plant", "leader"].map(|r| (r.to_owned(), ("1".to_owned(), "20".to_owned()))))
        .collect();
    let start = Instant::now();
    let mut last = sample();
    while last != expected && start.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(50));
        last = sample();
    }
    let ended = exits_within(&mut launch, Duration::from_secs(60));
    assert_eq!(
        last, expected,
        "(policy 1 = SCHED_FIFO, priority) of each role"
    );
    assert!(ended, "launch did not end");
    let s = summary(&dir.0);
    assert_eq!(s["completed"], true);
    assert_eq!(
        s["trace_digest"].as_str().unwrap(),
        sim_digest(&topo, Some(duration))
    );
    assert_clean(&run_id);
}

/// Proves a paced swarm started role by role (as `scripts/spawn_swarm.sh` does, without the
/// launcher) is scheduled by the launcher's rule: each role given `--rate 1000` and no
/// `--rt-priority` says it runs SCHED_FIFO 20 (or, where that is not permitted, warns), the
/// plant's summary reports the policy it got, `--rt-priority 0` keeps a role SCHED_OTHER
/// without a word, and the run stays bit-identical to sim.
#[test]
fn paced_roles_started_by_hand_get_the_launch_scheduling_works() {
    let _guard = serial();
    let topo = topology("paper.toml");
    let dir = RunDir::new("paced-by-hand");
    let run_id = unique_run_id("paced-hand");
    let role = |args: &[&str]| {
        ptswarm()
            .args(args)
            .arg(&topo)
            .args(["--run-id", &run_id, "--duration", "1", "--rate", "1000"])
            .args(["--tick-timeout-ms", "10000"])
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    // F4 is told SCHED_OTHER; the others decide by the rule.
    let mut children = [
        ("leader", role(&["leader"])),
        ("F1", role(&["follower", "--id", "F1"])),
        ("F2", role(&["follower", "--id", "F2"])),
        ("F3", role(&["follower", "--id", "F3"])),
        (
            "F4",
            role(&["follower", "--id", "F4", "--rt-priority", "0"]),
        ),
    ];
    let plant = ptswarm()
        .arg("plant")
        .arg(&topo)
        .args(["--run-id", &run_id, "--duration", "1", "--rate", "1000"])
        .args(["--tick-timeout-ms", "10000", "--out"])
        .arg(&dir.0)
        .output()
        .unwrap();
    let plant_err = String::from_utf8_lossy(&plant.stderr).to_string();
    assert!(plant.status.success(), "plant failed: {plant_err}");
    let fifo = ptswarm_cli::rt::fifo_permitted(20);
    let said = |who: &str, err: &str| {
        if fifo {
            assert!(
                err.contains(&format!(
                    "{who}: paced with a wait that sleeps: SCHED_FIFO 20"
                )),
                "{who}: {err}"
            );
        } else {
            assert!(
                err.contains(&format!("{who}: warning: SCHED_FIFO 20 not permitted")),
                "{who}: {err}"
            );
        }
    };
    said("ptswarm plant", &plant_err);
    for (name, child) in children.iter_mut() {
        assert!(
            exits_within(child, Duration::from_secs(5)),
            "{name} did not exit after the plant ended"
        );
        let mut err = String::new();
        use std::io::Read;
        child
            .stderr
            .take()
            .unwrap()
            .read_to_string(&mut err)
            .unwrap();
        match *name {
            "leader" => said("ptswarm leader", &err),
            "F4" => assert!(
                !err.contains("SCHED_FIFO"),
                "F4 was told SCHED_OTHER: {err}"
            ),
            f => said(&format!("ptswarm follower {f}"), &err),
        }
    }
    let s = summary(&dir.0);
    assert_eq!(s["completed"], true);
    assert_eq!(
        s["scheduling"].as_str().unwrap(),
        if fifo {
            "SCHED_FIFO 20"
        } else {
            "SCHED_OTHER (SCHED_FIFO 20 not permitted)"
        }
    );
    assert_eq!(
        s["trace_digest"].as_str().unwrap(),
        sim_digest(&topo, Some("1"))
    );
    assert_clean(&run_id);
}

/// Proves the swarm scales to 64 follower processes (66 OS processes on 2 cores): a generated
/// tree of 64 runs to completion, stays bit-identical to sim, and leaves nothing behind.
#[test]
fn launch_tree_of_64_runs_to_completion_works() {
    let _guard = serial();
    let topo = topology("tree-64.toml");
    let dir = RunDir::new("launch-tree64");
    let run_id = unique_run_id("tree64");
    launch(&topo, &dir, &run_id, &["--duration", "0.3"]);
    let s = summary(&dir.0);
    assert_eq!(s["completed"], true);
    assert_eq!(s["processes"].as_object().unwrap().len(), 64 + 3);
    assert_eq!(pinned_processes(&s), pinned_by_default(64 + 2));
    assert_eq!(
        s["trace_digest"].as_str().unwrap(),
        sim_digest(&topo, Some("0.3"))
    );
    assert_clean(&run_id);
}

/// How many of a swarm's `processes` `launch` pins by default: all up to 4 per CPU, else none.
fn pinned_by_default(processes: usize) -> usize {
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    if processes <= 4 * cpus {
        processes
    } else {
        0
    }
}

/// The processes of a run's `summary.json` with a `cpu` (pinned by the launcher).
fn pinned_processes(s: &serde_json::Value) -> usize {
    s["processes"]
        .as_object()
        .unwrap()
        .values()
        .filter(|p| p["cpu"].is_u64())
        .count()
}

/// Proves the paper scenario is pinned by default on a machine of 2 CPUs or more (every
/// process but the launcher on a CPU, in `summary.json`), not with `--no-pin`, and that
/// pinned, unpinned and `--wait auto` runs give the same numbers as `sim`; `--pin` with
/// `--cpu` is refused (exit code 2).
#[test]
fn launch_pinned_and_auto_wait_give_the_same_trace_works() {
    let _guard = serial();
    let topo = topology("paper.toml");
    let reference = sim_digest(&topo, Some("1"));
    let variants: [(&[&str], usize); 3] = [
        (&[], pinned_by_default(6)),
        (&["--no-pin", "--wait", "hybrid"], 0),
        (&["--wait", "auto"], pinned_by_default(6)),
    ];
    for (i, (args, pinned)) in variants.into_iter().enumerate() {
        let dir = RunDir::new("launch-lever");
        let run_id = unique_run_id(&format!("lever{i}"));
        let mut all = vec!["--duration", "1"];
        all.extend_from_slice(args);
        launch(&topo, &dir, &run_id, &all);
        let s = summary(&dir.0);
        assert_eq!(s["trace_digest"].as_str().unwrap(), reference, "{args:?}");
        assert_eq!(pinned_processes(&s), pinned, "{args:?}: {}", s["processes"]);
        assert_clean(&run_id);
    }
    let out = ptswarm()
        .args(["launch", topo.to_str().unwrap(), "--pin", "--cpu", "0"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    assert!(String::from_utf8_lossy(&out.stderr).contains("--pin"));
}

/// Proves every process of a launched swarm maps its code with the address and the file
/// offset equal modulo 2 MiB, what `build.rs` links the binary for (a large swarm runs about a
/// fifth faster that way, docs/performance-log.md): read from `/proc/<pid>/maps` of the
/// plant, the leader and each follower while a paced run lasts.
#[test]
fn launched_processes_map_their_code_at_2_mib_boundaries_works() {
    let _guard = serial();
    let topo = topology("paper.toml");
    let dir = RunDir::new("code-2mib");
    let run_id = unique_run_id("code-2mib");
    let mut launch = ptswarm()
        .arg("launch")
        .arg(&topo)
        .args(["--run-id", &run_id, "--duration", "3", "--rate", "1000"])
        .args(["--no-mcap", "--no-report", "--out"])
        .arg(&dir.0)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    const TWO_MIB: u64 = 2 << 20;
    // role -> (address - offset) modulo 2 MiB of its executable mapping of the ptswarm file.
    let sample = || {
        let mut seen = std::collections::BTreeMap::new();
        for (pid, name) in children_of(launch.id()) {
            let exe = std::fs::read_link(format!("/proc/{pid}/exe")).unwrap_or_default();
            let Ok(maps) = std::fs::read_to_string(format!("/proc/{pid}/maps")) else {
                continue;
            };
            for line in maps.lines() {
                let f: Vec<&str> = line.split_whitespace().collect();
                if f.len() < 6 || f[1] != "r-xp" || std::path::Path::new(f[5]) != exe {
                    continue;
                }
                let start = u64::from_str_radix(f[0].split('-').next().unwrap(), 16).unwrap();
                let offset = u64::from_str_radix(f[2], 16).unwrap();
                seen.insert(name.clone(), start.wrapping_sub(offset) % TWO_MIB);
            }
        }
        seen
    };
    let roles = ["F1", "F2", "F3", "F4", "leader", "plant"];
    let start = Instant::now();
    let mut last = sample();
    while last.len() < roles.len() && start.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(50));
        last = sample();
    }
    let ended = exits_within(&mut launch, Duration::from_secs(60));
    let expected: std::collections::BTreeMap<String, u64> =
        roles.iter().map(|r| (r.to_string(), 0)).collect();
    assert_eq!(
        last, expected,
        "(address - file offset) modulo 2 MiB of each role's code"
    );
    assert!(ended, "launch did not end");
    assert_eq!(summary(&dir.0)["completed"], true);
    assert_clean(&run_id);
}
