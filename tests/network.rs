//! Networked control: the `[network]` model (delay, jitter, loss, bursty loss) applied to the
//! neighbour shares, deterministic and bit-identical between `sim` and `launch` on both
//! transports; and `ptswarm sweep`.

use std::path::{Path, PathBuf};

use ptswarm_trace::record::SHARE_AGE_NONE;

use crate::support::{assert_clean, ptswarm, serial, summary, topology, unique_run_id, RunDir};

/// The paper scenario's digest (30 s, no impairment).
const PAPER_DIGEST: &str = "fa4392a5fb281e2178286587ba8d983894fe19509d160293cdf24fc137e9a8c1";

/// Delay, jitter, independent and bursty loss on every edge, the leader's included.
const IMPAIRED: &str = r#"
[network]
seed = 7
leader = true
delay_ms = 20.0
jitter = { dist = "uniform", min_ms = 0.0, max_ms = 5.0 }
loss = 0.05
burst = { p_gb = 0.02, p_bg = 0.25, loss_good = 0.0, loss_bad = 0.9 }

[[network.edge]]
from = "F2"
to = "F4"
jitter = { dist = "exponential", mean_ms = 3.0 }
"#;

/// paper.toml with `table` appended, written into `dir`.
fn paper_with(dir: &RunDir, name: &str, table: &str) -> PathBuf {
    let text = std::fs::read_to_string(topology("paper.toml")).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, format!("{text}\n{table}")).unwrap();
    p
}

fn sim(topo: &Path, out: &Path, extra: &[&str]) -> serde_json::Value {
    let o = ptswarm()
        .arg("sim")
        .arg(topo)
        .arg("--out")
        .arg(out)
        .arg("--no-report")
        .args(extra)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "sim failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    summary(out)
}

fn digest(s: &serde_json::Value) -> String {
    s["trace_digest"].as_str().unwrap().to_string()
}

/// Every vehicle's recorded share ages, per recorded tick.
fn ages(dir: &Path) -> Vec<Vec<[u32; 8]>> {
    let trace = ptswarm_trace::read_all(dir.join("trace.bin")).unwrap();
    trace
        .ticks
        .iter()
        .map(|t| t.vehicles.iter().map(|v| v.share_age).collect())
        .collect()
}

fn final_error(s: &serde_json::Value, name: &str) -> f64 {
    s["followers"][name]["final_position_error_m"]
        .as_f64()
        .unwrap()
}

/// An explicit `[network]` table of zeros (and no trace files) reproduces the paper's digest:
/// the model is transparent when idle, and the digest does not depend on what is recorded.
#[test]
fn network_zero_impairment_keeps_the_paper_digest_works() {
    let dir = RunDir::new("net-zero");
    let topo = paper_with(
        &dir,
        "zero.toml",
        "[network]\nseed = 99\nleader = true\ndelay_ms = 0.0\nloss = 0.0\n",
    );
    let text = std::fs::read_to_string(&topo)
        .unwrap()
        .replace("record_every = 1 ", "record_every = 1\ntrace = false ");
    std::fs::write(&topo, text).unwrap();
    let out = dir.join("run");
    let s = sim(&topo, &out, &[]);
    assert_eq!(digest(&s), PAPER_DIGEST);
    assert!(!out.join("trace.bin").exists() && !out.join("trace.csv").exists());
}

/// `launch`'s summary, and its log (shown when an assertion on the run fails).
fn launch(topo: &Path, out: &Path, transport: &str) -> (serde_json::Value, String) {
    let run_id = unique_run_id("net");
    let o = ptswarm()
        .arg("launch")
        .arg(topo)
        .arg("--out")
        .arg(out)
        .args(["--run-id", &run_id, "--no-report"])
        .args(["--tick-timeout-ms", "10000", "--duration", "3"])
        .args(["--transport", transport])
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "launch failed: {}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert_clean(&run_id);
    (
        summary(out),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

fn launch_equals_sim(transport: &str) {
    let _guard = serial();
    let dir = RunDir::new("net-launch");
    let topo = paper_with(&dir, "impaired.toml", IMPAIRED);
    let s_sim = sim(&topo, &dir.join("sim"), &["--duration", "3"]);
    let (s_launch, log) = launch(&topo, &dir.join("launch"), transport);
    assert_eq!(s_launch["completed"], true, "{log}");
    assert_eq!(
        digest(&s_sim),
        digest(&s_launch),
        "{transport}: launch's log:\n{log}"
    );
    // The same shares were used, at the same ages, in both modes.
    let (a, b) = (ages(&dir.join("sim")), ages(&dir.join("launch")));
    assert_eq!(a.len(), 3000);
    assert!(a == b, "{transport}: recorded share ages differ");
    // And the impairment did something: ages beyond the fixed 20 ticks (jitter, losses).
    let max = a
        .iter()
        .flatten()
        .map(|v| v[0])
        .filter(|&x| x != SHARE_AGE_NONE)
        .max();
    assert!(max.is_some_and(|m| m > 25), "max age {max:?}");
    let ideal = sim(
        &topology("paper.toml"),
        &dir.join("ideal"),
        &["--duration", "3"],
    );
    assert_ne!(digest(&ideal), digest(&s_sim));
}

/// Delay, jitter, loss and bursty loss: `launch` over iceoryx2 is bit-identical to `sim`.
#[test]
fn network_launch_iceoryx2_equals_sim_under_impairments_works() {
    launch_equals_sim("iceoryx2");
}

/// The same over Unix-domain sockets.
#[test]
fn network_launch_uds_equals_sim_under_impairments_works() {
    launch_equals_sim("uds");
}

/// The seed drives the model: another seed, another run.
#[test]
fn network_seed_changes_the_digest_works() {
    let dir = RunDir::new("net-seed");
    let a = paper_with(&dir, "a.toml", IMPAIRED);
    let b = paper_with(&dir, "b.toml", &IMPAIRED.replace("seed = 7", "seed = 8"));
    let args = ["--duration", "3"];
    let (da, da2, db) = (
        digest(&sim(&a, &dir.join("a"), &args)),
        digest(&sim(&a, &dir.join("a2"), &args)),
        digest(&sim(&b, &dir.join("b"), &args)),
    );
    assert_eq!(da, da2, "the same seed must give the same run");
    assert_ne!(da, db);
}

/// Loss 1.0 on F3's only in-edge (F1 -> F3): F3 never uses a share and holds the formation
/// point of its first tick (`P - Delta` fixed, at rest), like a follower cut off from the
/// leader; the others are untouched.
#[test]
fn network_total_loss_on_the_only_in_edge_holds_works() {
    let dir = RunDir::new("net-cut");
    let topo = paper_with(
        &dir,
        "cut.toml",
        "[[network.edge]]\nfrom = \"F1\"\nto = \"F3\"\nloss = 1.0\n",
    );
    let out = dir.join("run");
    let s = sim(&topo, &out, &[]);
    let trace = ptswarm_trace::read_all(out.join("trace.bin")).unwrap();
    assert!(trace
        .ticks
        .iter()
        .all(|t| t.vehicles[2].share_age == [SHARE_AGE_NONE; 8]));
    assert!(trace.ticks.iter().all(|t| t.vehicles[0].share_age[0] == 0));
    // Held point: p0 - delta0 + delta_inf of F3.
    let held = [-0.5 + 3.5 - 1.0, -0.5 + 3.5 - 1.0, 0.0 - 1.5 + 0.5];
    let p = trace.ticks.last().unwrap().vehicles[2].p;
    let off: f64 = (0..3).map(|a| (p[a] - held[a]).powi(2)).sum::<f64>().sqrt();
    assert!(
        off < 0.2,
        "F3 ends at {p:?}, {off} m from the held point {held:?}"
    );
    assert!(final_error(&s, "F3") > 5.0);
    for f in ["F1", "F2", "F4"] {
        assert!(final_error(&s, f) < 0.1, "{f}: {}", final_error(&s, f));
    }
}

/// A fixed delay of 13 ticks on every edge: every recorded share age is exactly 13 once the
/// first share has arrived, and "none" before.
#[test]
fn network_share_ages_match_the_fixed_delay_works() {
    let dir = RunDir::new("net-age");
    let topo = paper_with(
        &dir,
        "delay.toml",
        "[network]\nleader = true\ndelay_ticks = 13\n",
    );
    let out = dir.join("run");
    sim(&topo, &out, &["--duration", "1"]);
    let a = ages(&out);
    assert_eq!(a.len(), 1000);
    for (k, vehicles) in a.iter().enumerate() {
        for v in vehicles {
            let want = if k < 13 { SHARE_AGE_NONE } else { 13 };
            assert_eq!(v[0], want, "tick {k}");
            assert!(v[1..].iter().all(|&x| x == SHARE_AGE_NONE));
        }
    }
}

fn read_csv(path: &Path) -> Vec<Vec<String>> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect()
}

/// `ptswarm sweep`: the cartesian product runs, one row each, summaries only; the ideal
/// variant has the digest of a plain run; the plots are written.
#[test]
fn sweep_runs_the_product_and_writes_rows_and_plots_works() {
    let _guard = serial();
    let dir = RunDir::new("net-sweep");
    let out = dir.join("sweep");
    let o = ptswarm()
        .arg("sweep")
        .arg(topology("paper.toml"))
        .args(["--set", "network.delay_ms=0,50"])
        .args(["--set", "network.loss=0,0.3"])
        .args(["--set", "scenario.duration=2.0"])
        .args(["--jobs", "2", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "sweep failed: {}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    let rows = read_csv(&out.join("sweep.csv"));
    assert_eq!(rows.len(), 5, "{rows:?}");
    let h = &rows[0];
    let col = |name: &str| h.iter().position(|c| c == name).unwrap();
    assert_eq!(
        &h[1..4],
        ["network.delay_ms", "network.loss", "scenario.duration"]
    );
    assert_eq!((rows[1][1].as_str(), rows[1][2].as_str()), ("0", "0"));
    assert_eq!((rows[4][1].as_str(), rows[4][2].as_str()), ("50", "0.3"));
    for r in &rows[1..] {
        assert_eq!(r[col("status")], "ok", "{r:?}");
    }
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("sweep.json")).unwrap()).unwrap();
    assert_eq!(json["rows"].as_array().unwrap().len(), 4);
    assert_eq!(json["complete"], true);
    // Summaries only: no trace files.
    for n in 0..4 {
        let run = out.join(format!("runs/{n:04}"));
        assert!(run.join("summary.json").exists());
        assert!(!run.join("trace.bin").exists());
    }
    let plain = sim(
        &topology("paper.toml"),
        &dir.join("plain"),
        &["--duration", "2"],
    );
    assert_eq!(rows[1][col("digest")], digest(&plain));
    let digests: std::collections::HashSet<&String> =
        rows[1..].iter().map(|r| &r[col("digest")]).collect();
    assert_eq!(digests.len(), 4, "every impairment changes the run");
    for plot in [
        "error_vs_network_delay_ms.png",
        "error_vs_network_loss.png",
        "heatmap_network_delay_ms_network_loss.png",
    ] {
        let bytes = std::fs::read(out.join(plot)).unwrap();
        assert!(bytes.starts_with(b"\x89PNG"), "{plot}");
    }
}

/// A variant that does not validate stops the sweep before anything runs (exit 2, file:line).
#[test]
fn sweep_refuses_a_bad_variant_before_starting_works() {
    let dir = RunDir::new("net-sweep-bad");
    let out = dir.join("sweep");
    let o = ptswarm()
        .arg("sweep")
        .arg(topology("paper.toml"))
        .args(["--set", "network.loss=0,1.5", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("network.loss") && err.contains("[0, 1]"),
        "{err}"
    );
    assert!(!out.join("runs/0000/summary.json").exists());
    assert!(!out.join("sweep.csv").exists());
}

/// Ctrl-C (SIGINT to the sweep) stops the runs in progress and keeps the finished rows.
#[test]
fn sweep_interrupted_keeps_finished_rows_works() {
    let _guard = serial();
    let dir = RunDir::new("net-sweep-int");
    let out = dir.join("sweep");
    let mut child = ptswarm()
        .arg("sweep")
        .arg(topology("paper.toml"))
        .args(["--set", "network.loss=0,0.1,0.2,0.3,0.4,0.5"])
        .args(["--set", "scenario.duration=1.0,60.0"])
        .args(["--jobs", "1", "--out"])
        .arg(&out)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Run 0 is 1 s long, run 1 is 60 s: interrupt while run 1 is in progress.
    let start = std::time::Instant::now();
    while !out.join("runs/0000/summary.json").exists() || !out.join("runs/0001/stderr.txt").exists()
    {
        assert!(start.elapsed().as_secs() < 120, "run 0 never finished");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    std::thread::sleep(std::time::Duration::from_millis(300));
    // SAFETY: kill(2) on the PID of the child this test spawned.
    unsafe {
        libc::kill(child.id() as i32, libc::SIGINT);
    }
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(130));
    assert!(
        start.elapsed().as_secs() < 60,
        "the 60 s run was not stopped"
    );
    let rows = read_csv(&out.join("sweep.csv"));
    assert_eq!(rows.len(), 3, "{rows:?}");
    assert_eq!(rows[0][3], "status");
    assert_eq!(rows[1][3], "ok");
    assert_eq!(rows[2][3], "interrupted");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("sweep.json")).unwrap()).unwrap();
    assert_eq!(json["complete"], false);
    assert_eq!(json["runs_planned"], 12);
}
