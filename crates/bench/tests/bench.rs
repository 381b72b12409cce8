//! End-to-end test of `ptswarm bench --quick` through [`run_bench`]: real child processes of the
//! release `ptswarm` binary (built first if missing). Proves that one invocation writes every
//! file and that bench.json has every section with finite numbers (the multihost rows over two
//! test hosts only where they can be made: root, network namespaces); no timing is asserted.

use std::path::{Path, PathBuf};
use std::process::Command;

use ptswarm_bench::{run_bench, BenchOptions};
use serde_json::Value;

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The ptswarm binary: `PTSWARM_BIN`, else the newer of target/release/ptswarm and
/// target/debug/ptswarm (the workspace's own tests build the latter), else a release build into
/// a separate target directory (so it never waits on the lock of the running `cargo test`).
fn ptswarm_binary() -> PathBuf {
    if let Some(bin) = std::env::var_os("PTSWARM_BIN") {
        return PathBuf::from(bin);
    }
    let root = workspace();
    let target =
        std::env::var_os("CARGO_TARGET_DIR").map_or_else(|| root.join("target"), PathBuf::from);
    let newest = ["release", "debug"]
        .iter()
        .map(|profile| target.join(profile).join("ptswarm"))
        .filter_map(|bin| Some((std::fs::metadata(&bin).ok()?.modified().ok()?, bin)))
        .max();
    if let Some((_, bin)) = newest {
        return bin;
    }
    let own = target.join("bench-test");
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let status = Command::new(cargo)
        .args(["build", "--release", "--bin", "ptswarm", "--target-dir"])
        .arg(&own)
        .current_dir(&root)
        .status()
        .expect("cannot run cargo");
    assert!(
        status.success(),
        "cargo build --release --bin ptswarm failed"
    );
    own.join("release/ptswarm")
}

/// Every number under `v` is finite (serde_json has no NaN; this also rejects nulls at `path`s
/// that must hold numbers).
fn finite(v: &Value, path: &str) -> f64 {
    let x = v
        .pointer(path)
        .unwrap_or_else(|| panic!("bench.json lacks {path}"))
        .as_f64()
        .unwrap_or_else(|| panic!("bench.json {path} is not a number"));
    assert!(x.is_finite(), "{path} = {x}");
    x
}

/// One bench at a time: two would share 2 CPUs.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// The numbers of the JSON array `v` (named `what` in the panic if it is none), sorted.
fn sorted_numbers(v: &Value, what: &str) -> Vec<f64> {
    let mut n: Vec<f64> = v
        .as_array()
        .unwrap_or_else(|| panic!("{what}: not an array"))
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    n.sort_by(f64::total_cmp);
    n
}

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

/// Quick options of the paper scenario into a fresh temporary directory `name-<pid>`.
fn quick_opts(name: &str) -> (PathBuf, BenchOptions) {
    let out = std::env::temp_dir().join(format!("{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let mut opts = BenchOptions::new(
        ptswarm_binary(),
        workspace().join("topologies/paper.toml"),
        &out,
    )
    .quick();
    opts.progress = false;
    (out, opts)
}

/// The bench.json of a bench into `out`.
fn bench_json(out: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("bench.json")).unwrap()).unwrap()
}

#[test]
fn bench_quick_writes_every_section_works() {
    let _guard = serial();
    let (out, opts) = quick_opts("ptswarm-bench-test");
    let report = run_bench(&opts).expect("quick bench failed");
    for file in [
        "bench.json",
        "bench.md",
        "round_cdf_iceoryx2.png",
        "round_cdf_uds.png",
        "scaling.png",
    ] {
        let path = out.join(file);
        assert!(path.is_file(), "{} missing", path.display());
        assert!(
            std::fs::metadata(&path).unwrap().len() > 0,
            "{} empty",
            path.display()
        );
    }
    let json = bench_json(&out);
    let pingpong = json["pingpong"].as_array().expect("pingpong section");
    assert_eq!(pingpong.len(), 10, "2 transports x 5 waits");
    for i in 0..pingpong.len() {
        for k in ["p50_us", "p99_us", "max_us", "mean_us"] {
            assert!(finite(&json, &format!("/pingpong/{i}/rtt/{k}")) > 0.0);
        }
    }
    let lockstep = json["lockstep"].as_array().expect("lockstep section");
    assert_eq!(lockstep.len(), 10, "2 transports x 5 waits");
    for i in 0..lockstep.len() {
        for k in [
            "round/p50_us",
            "round/p99_us",
            "wall_time_s",
            "ticks_per_s",
            "real_time_factor",
        ] {
            assert!(finite(&json, &format!("/lockstep/{i}/{k}")) > 0.0);
        }
        assert!(json["lockstep"][i]["ticks"].as_u64().unwrap() > 0);
    }
    let scaling = json["scaling"].as_array().expect("scaling section");
    assert_eq!(
        scaling
            .iter()
            .map(|p| p["n"].as_u64().unwrap())
            .collect::<Vec<_>>(),
        [4, 8, 16]
    );
    // Every run names the wait it ran with: the default `auto` resolved as `launch` resolves it.
    let resolved =
        |n: usize, rate: Option<f64>| ptswarm_bench::resolved_wait("auto", n, rate, false);
    for (i, p) in scaling.iter().enumerate() {
        for k in ["round_p50_us", "round_p99_us", "per_follower_us"] {
            assert!(finite(&json, &format!("/scaling/{i}/{k}")) > 0.0);
        }
        let n = p["n"].as_u64().unwrap() as usize;
        assert_eq!(p["wait"], resolved(n, None).as_str(), "scaling N={n}");
    }
    let paced_wait = resolved(4, Some(1000.0));
    assert_ne!(paced_wait, "auto");
    assert_eq!(json["jitter"]["paced"]["wait"], paced_wait.as_str());
    for k in ["p50_us", "p99_us", "max_us"] {
        finite(&json, &format!("/jitter/paced/start_late/{k}"));
    }
    assert!(json["jitter"]["paced"]["ticks"].as_u64().unwrap() > 0);
    if json["jitter"]["cyclictest"].is_null() {
        assert_eq!(json["jitter"]["note"], "cyclictest not installed");
    } else {
        for k in ["p50_us", "p99_us", "max_us"] {
            finite(&json, &format!("/jitter/cyclictest/{k}"));
        }
    }
    for i in 0..lockstep.len() {
        assert!(finite(&json, &format!("/lockstep/{i}/cpu_per_tick_us")) > 0.0);
    }
    let waits = json["scaling_waits"]
        .as_array()
        .expect("scaling_waits section");
    assert_eq!(waits.len(), 8, "2 transports x 4 waits at the largest N");
    assert!(waits.iter().all(|r| r["n_followers"] == 16));
    let variants = json["jitter"]["variants"]
        .as_array()
        .expect("paced variants");
    assert_eq!(
        variants.len(),
        4,
        "3 other waits + the other dma latency setting"
    );
    let other_waits: Vec<&str> = variants[..3]
        .iter()
        .map(|v| v["wait"].as_str().unwrap())
        .collect();
    assert!(
        !other_waits.contains(&paced_wait.as_str()),
        "{other_waits:?}"
    );
    assert_eq!(variants[3]["wait"], paced_wait.as_str());
    for key in ["paced", "paced_64"] {
        let p = &json["jitter"][key];
        assert!(p["ticks"].as_u64().unwrap() > 0, "{key}");
        finite(&json, &format!("/jitter/{key}/round/p99_us"));
        finite(&json, &format!("/jitter/{key}/miss_pct"));
        assert!(finite(&json, &format!("/jitter/{key}/cpu_per_tick_us")) > 0.0);
    }
    assert_eq!(json["jitter"]["paced_64"]["n_followers"], 16);
    assert!(finite(&json, "/controller_step_us") > 0.0);
    let lv = &json["levers"];
    let events = lv["event_pingpong"]
        .as_array()
        .expect("levers.event_pingpong");
    assert_eq!(events.len(), 6, "3 event kinds x 2 dma latency settings");
    for i in 0..events.len() {
        assert!(finite(&json, &format!("/levers/event_pingpong/{i}/rtt/p50_us")) > 0.0);
    }
    let kinds: Vec<&str> = events.iter().map(|e| e["kind"].as_str().unwrap()).collect();
    assert_eq!(
        kinds,
        [
            "ipc-event",
            "sem-event",
            "futex-table",
            "ipc-event",
            "sem-event",
            "futex-table"
        ]
    );
    let ls = lv["lockstep"].as_array().expect("levers.lockstep");
    assert_eq!(ls.len(), 8, "4 settings x (paper, tree)");
    for (i, r) in ls.iter().enumerate() {
        assert!(finite(&json, &format!("/levers/lockstep/{i}/figures/ticks_per_s")) > 0.0);
        assert!(r["setting"].as_str().unwrap().starts_with("--wait"));
    }
    assert_eq!(ls[3]["figures"]["n_followers"], 4);
    assert_eq!(ls[4]["figures"]["n_followers"], 16);
    assert_eq!(ls[3]["figures"]["wait"], "hybrid");
    assert!(ls[0]["setting"].as_str().unwrap().ends_with("--no-pin"));
    assert!(ls[1]["setting"].as_str().unwrap().ends_with("--pin"));
    let paced = lv["paced"].as_array().expect("levers.paced");
    assert_eq!(paced.len(), 5);
    // The paced default runs SCHED_FIFO where permitted; the SCHED_OTHER lever never does, and
    // the cyclictest it is compared with runs under the swarm's policy.
    let sched = |r: &serde_json::Value| r["figures"]["sched"].as_str().unwrap().to_string();
    let expected =
        if ptswarm_transport::sched::fifo_permitted(ptswarm_transport::sched::PACED_RT_PRIORITY) {
            "SCHED_FIFO 20"
        } else {
            "SCHED_OTHER"
        };
    assert_eq!(sched(&paced[0]), expected);
    assert_eq!(paced[3]["lever"], "SCHED_OTHER");
    assert_eq!(sched(&paced[3]), "SCHED_OTHER");
    // The overrun policy: skip by default, catch-up (which never skips) in its lever.
    assert_eq!(paced[0]["figures"]["overrun"], "skip");
    assert_eq!(paced[4]["lever"], "catch-up overrun");
    assert_eq!(paced[4]["figures"]["overrun"], "catch-up");
    assert_eq!(paced[4]["figures"]["skipped_periods"], 0);
    let head = json["jitter"]["paced"]["sched"].as_str().unwrap();
    if !json["jitter"]["cyclictest"].is_null() {
        let cyc = json["jitter"]["cyclictest"]["sched"].as_str().unwrap();
        assert!(head.starts_with(cyc), "swarm {head}, cyclictest {cyc}");
    }
    let mh = &json["multihost"];
    assert_eq!(mh["failed"], serde_json::json!([]), "multihost rows failed");
    let runs = mh["runs"].as_array().expect("multihost.runs");
    let two_hosts = if mh["skipped"].is_null() { 6 } else { 0 };
    assert_eq!(
        runs.len(),
        3 + two_hosts,
        "3 one-host rows + 6 over two hosts (2 of them through relays): {mh}"
    );
    for i in 0..runs.len() {
        assert!(finite(&json, &format!("/multihost/runs/{i}/figures/round/p50_us")) > 0.0);
        assert_eq!(mh["runs"][i]["digest_matches"], true, "multihost run {i}");
    }
    // The raw round trips between the hosts: plain TCP and Zenoh.
    let rtts = if two_hosts > 0 { 2 } else { 0 };
    assert_eq!(mh["rtt"].as_array().expect("multihost.rtt").len(), rtts);
    let targets = json["targets"].as_array().expect("targets section");
    assert_eq!(targets.len(), 16, "13 of issue 12, 3 of issue 11");
    for (i, t) in targets.iter().enumerate() {
        let needs_cyclictest = t["name"].as_str().is_some_and(|n| n.contains("cyclictest"));
        let needs_hosts = t["name"]
            .as_str()
            .is_some_and(|n| n.starts_with("cross-host"));
        if (needs_cyclictest && json["jitter"]["cyclictest"].is_null())
            || (needs_hosts && two_hosts == 0)
        {
            assert!(t["met"].is_null());
        } else {
            finite(&json, &format!("/targets/{i}/value"));
            assert!(t["met"].is_boolean(), "target {i}: {t}");
        }
    }
    assert!(report.markdown.contains("## Targets"));
    // Without `keep_traces`, the runs keep their figures and lose their traces.
    for row in lockstep {
        let dir = PathBuf::from(row["dir"].as_str().expect("lockstep dir"));
        assert!(dir.join("latency.json").is_file(), "{}", dir.display());
    }
    let mut stack = vec![out.join("runs")];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap().map(Result::unwrap) {
            let name = entry.file_name();
            assert!(
                !ptswarm_bench::TRACE_FILES.iter().any(|t| name == *t),
                "{} kept",
                entry.path().display()
            );
            if entry.file_type().unwrap().is_dir() {
                stack.push(entry.path());
            }
        }
    }
    let _ = std::fs::remove_dir_all(&out);
}

/// `--repeat 3`: every lock-step configuration of the latency part runs three times, in rounds
/// (each configuration once per round), and its row is the run of median ticks/s, carrying the
/// ticks/s of all three.
#[test]
fn bench_repeat_keeps_the_median_of_runs_in_rounds_works() {
    let _guard = serial();
    let (out, mut opts) = quick_opts("ptswarm-bench-repeat");
    opts.parts = ptswarm_bench::Parts::only("latency").unwrap();
    opts.sizes.lockstep_s = 0.3;
    opts.sizes.lockstep_spin_s = 0.05;
    opts.repeat = 3;
    run_bench(&opts).expect("bench --repeat 3 failed");
    let json = bench_json(&out);
    assert_eq!(json["host"]["repeat"], 3);
    let rows = json["lockstep"].as_array().expect("lockstep section");
    assert_eq!(rows.len(), 10, "2 transports x 5 waits, one row each");
    for row in rows {
        let keys = sorted_numbers(&row["repeats"], "repeats");
        assert_eq!(keys.len(), 3, "{row}");
        assert_eq!(row["ticks_per_s"].as_f64().unwrap(), keys[1], "{row}");
        let name = row["name"].as_str().unwrap();
        assert!(
            ["-r1", "-r2", "-r3"].iter().any(|r| name.ends_with(r)),
            "{name}"
        );
    }
    // In rounds: the last configuration's first run ended before the first configuration's
    // second run began (its summary.json was written before the other's).
    let written = |name: &str| {
        std::fs::metadata(out.join("runs").join(name).join("summary.json"))
            .and_then(|m| m.modified())
            .unwrap_or_else(|e| panic!("runs/{name}/summary.json: {e}"))
    };
    assert!(written("paper-uds-timed-r1") < written("paper-iceoryx2-spin-r2"));
    assert!(written("paper-uds-timed-r2") < written("paper-iceoryx2-spin-r3"));
    // The controller step: timed after each round, the median of the three.
    let steps = sorted_numbers(&json["controller_step_repeats"], "controller_step_repeats");
    assert_eq!(steps.len(), 3);
    assert_eq!(json["controller_step_us"].as_f64().unwrap(), steps[1]);
    let md = std::fs::read_to_string(out.join("bench.md")).unwrap();
    assert!(md.contains("ran 3 times, in rounds"), "{md}");
    let _ = std::fs::remove_dir_all(&out);
}
