//! Foxglove end to end: `trace.mcap` of real `sim` and `launch` runs read back with the `mcap`
//! crate (channels, counts, poses bit for bit against `trace.bin`, faults), `ptswarm export
//! --mcap`, and a WebSocket client on `ptswarm monitor --foxglove` of a live swarm.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use foxglove::messages::{FrameTransforms, Log, SceneUpdate};
use prost::Message as _;

use crate::support::{assert_clean, ptswarm, serial, summary, topology, unique_run_id, RunDir};

/// topic -> (schema name, log times and payloads)
type Topics = BTreeMap<String, (String, Vec<(u64, Vec<u8>)>)>;

fn read_mcap(path: &Path) -> Topics {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut out = Topics::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let schema = m
            .channel
            .schema
            .as_ref()
            .map(|s| s.name.clone())
            .unwrap_or_default();
        out.entry(m.channel.topic.clone())
            .or_insert_with(|| (schema, Vec::new()))
            .1
            .push((m.log_time, m.data.to_vec()));
    }
    out
}

fn count(t: &Topics, topic: &str) -> usize {
    t.get(topic).map_or(0, |c| c.1.len())
}

fn sim(dir: &RunDir, extra: &[&str]) {
    let out = ptswarm()
        .arg("sim")
        .arg(topology("paper.toml"))
        .arg("--out")
        .arg(&dir.0)
        .arg("--no-report")
        .args(extra)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "sim failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// The transforms of follower `i` (and its target) and of the leader equal tick `rec`.
fn assert_tf_equals_trace(tf: &FrameTransforms, rec: &ptswarm_trace::TickRecord) {
    let by: BTreeMap<&str, [u64; 3]> = tf
        .transforms
        .iter()
        .map(|t| {
            let v = t.translation.as_ref().unwrap();
            (t.child_frame_id.as_str(), [v.x, v.y, v.z].map(f64::to_bits))
        })
        .collect();
    assert_eq!(
        by["leader"],
        rec.leader_p.map(f64::to_bits),
        "tick {}",
        rec.tick
    );
    for (i, v) in rec.vehicles.iter().enumerate() {
        let name = format!("F{}", i + 1);
        assert_eq!(
            by[name.as_str()],
            v.p.map(f64::to_bits),
            "tick {} {name}",
            rec.tick
        );
        let target = format!("{name}/target");
        assert_eq!(
            by[target.as_str()],
            v.target.map(f64::to_bits),
            "tick {}",
            rec.tick
        );
    }
}

/// Proves a `sim` run writes trace.mcap beside trace.bin with every channel and its schema,
/// one /tf and one sample per follower per tick, the scene every 50 ticks, the verdicts in
/// /log, and the first and last poses of trace.bin bit for bit; `--mcap-every` decimates and
/// `--no-mcap` turns it off.
#[test]
fn sim_writes_trace_mcap_matching_trace_bin_works() {
    let dir = RunDir::new("fox-sim");
    sim(&dir, &["--duration", "2"]);
    let t = read_mcap(&dir.join("trace.mcap"));
    let mut want = vec![
        ("/tf".to_string(), "foxglove.FrameTransforms"),
        ("/scene".to_string(), "foxglove.SceneUpdate"),
        ("/log".to_string(), "foxglove.Log"),
    ];
    for i in 1..=4 {
        want.push((format!("/follower/F{i}"), "followersample.FollowerSample"));
    }
    for (topic, schema) in &want {
        assert_eq!(t.get(topic).map(|c| c.0.as_str()), Some(*schema), "{topic}");
    }
    assert_eq!(
        t.len(),
        want.len(),
        "sim: no /latency, no /faults: {:?}",
        t.keys()
    );
    assert_eq!(count(&t, "/tf"), 2000);
    for i in 1..=4 {
        assert_eq!(count(&t, &format!("/follower/F{i}")), 2000);
    }
    assert_eq!(count(&t, "/scene"), 40);
    let trace = ptswarm_trace::read_all(dir.join("trace.bin")).unwrap();
    let tf = &t["/tf"].1;
    assert_eq!(tf[1999].0, 1999 * 1_000_000, "log time = simulated time");
    assert_tf_equals_trace(
        &FrameTransforms::decode(tf[0].1.as_slice()).unwrap(),
        &trace.ticks[0],
    );
    assert_tf_equals_trace(
        &FrameTransforms::decode(tf[1999].1.as_slice()).unwrap(),
        &trace.ticks[1999],
    );
    // The graph of paper.toml: 4 edges (8 line points) in the scene.
    let scene = SceneUpdate::decode(t["/scene"].1[39].1.as_slice()).unwrap();
    let graph = scene.entities.iter().find(|e| e.id == "graph").unwrap();
    assert_eq!(graph.lines[0].points.len(), 8);
    // The verdicts of summary.json are in /log.
    let claims = summary(&dir.0)["claims"].as_array().unwrap().len();
    let logs: Vec<String> = t["/log"]
        .1
        .iter()
        .map(|m| Log::decode(m.1.as_slice()).unwrap().message)
        .collect();
    assert_eq!(
        logs.iter().filter(|l| l.starts_with("claim ")).count(),
        claims,
        "{logs:?}"
    );

    let dec = RunDir::new("fox-sim-dec");
    sim(&dec, &["--duration", "2", "--mcap-every", "10"]);
    let t = read_mcap(&dec.join("trace.mcap"));
    assert_eq!(count(&t, "/tf"), 200);
    assert_eq!(count(&t, "/follower/F3"), 200);
    assert_eq!(count(&t, "/scene"), 40, "50 is a multiple of 10");

    let off = RunDir::new("fox-sim-off");
    sim(&off, &["--duration", "0.5", "--no-mcap"]);
    assert!(off.join("trace.bin").exists() && !off.join("trace.mcap").exists());
}

/// Proves `ptswarm export <run-dir> --mcap` writes the same recording for a run made without
/// one: with the scenario's graph, the same /tf bytes as the live recorder wrote.
#[test]
fn export_mcap_of_an_older_run_works() {
    let live = RunDir::new("fox-live");
    sim(&live, &["--duration", "0.5"]);
    let old = RunDir::new("fox-old");
    sim(&old, &["--duration", "0.5", "--no-mcap"]);
    let out = ptswarm()
        .arg("export")
        .arg(&old.0)
        .arg("--mcap")
        .arg("--topology")
        .arg(topology("paper.toml"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(
        String::from_utf8_lossy(&out.stdout).trim(),
        old.join("trace.mcap").display().to_string()
    );
    let a = read_mcap(&live.join("trace.mcap"));
    let b = read_mcap(&old.join("trace.mcap"));
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    for topic in ["/tf", "/scene", "/follower/F4"] {
        assert_eq!(
            a[topic], b[topic],
            "{topic} differs between recorder and export"
        );
    }
    let none = ptswarm().arg("export").arg(&old.0).output().unwrap();
    assert_eq!(none.status.code(), Some(2), "no format chosen");
}

/// Proves a `launch` run with a killed follower records /latency (stage stamps of real
/// processes, one message per tick), the fault on /faults and /log, and F2's status change.
#[test]
fn launch_with_a_fault_records_latency_and_faults_works() {
    let _guard = serial();
    let dir = RunDir::new("fox-fault");
    let run_id = unique_run_id("foxf");
    let out = ptswarm()
        .arg("launch")
        .arg(topology("paper.toml"))
        .arg("--out")
        .arg(&dir.0)
        .args(["--run-id", &run_id, "--no-report"])
        .args(["--duration", "2", "--tick-timeout-ms", "3000"])
        .args(["--fault", "kill:F2@1s"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let t = read_mcap(&dir.join("trace.mcap"));
    assert_eq!(t["/latency"].0, "latencysample.LatencySample");
    assert_eq!(count(&t, "/latency"), 2000);
    assert_eq!(t["/faults"].0, "faultevent.FaultEvent");
    let n_faults = summary(&dir.0)["faults"].as_array().unwrap().len();
    assert!(n_faults >= 1);
    assert_eq!(count(&t, "/faults"), n_faults);
    let logs: Vec<String> = t["/log"]
        .1
        .iter()
        .map(|m| Log::decode(m.1.as_slice()).unwrap().message)
        .collect();
    assert!(
        logs.iter().any(|l| l.starts_with("fault: F2 dead")),
        "{logs:?}"
    );
    assert!(
        logs.iter().any(|l| l == "F2: lost (failsafe applied)"),
        "{logs:?}"
    );
    assert_clean(&run_id);
}

/// Proves `ptswarm monitor --foxglove` serves a live swarm over the Foxglove WebSocket
/// protocol: a client subscribes to /tf and receives the four followers' positions.
#[test]
fn monitor_foxglove_serves_tf_of_a_live_swarm_works() {
    let _guard = serial();
    let dir = RunDir::new("fox-mon");
    let run_id = unique_run_id("foxm");
    let mut swarm = ptswarm()
        .arg("launch")
        .arg(topology("paper.toml"))
        .arg("--out")
        .arg(&dir.0)
        .args(["--run-id", &run_id, "--no-report", "--no-mcap"])
        .args([
            "--duration",
            "30",
            "--rate",
            "1000",
            "--tick-timeout-ms",
            "3000",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut monitor = Command::new(env!("CARGO_BIN_EXE_ptswarm"))
        .args([
            "monitor",
            "--run-id",
            &run_id,
            "--foxglove",
            "--bind",
            "127.0.0.1:0",
        ])
        .arg("--topology")
        .arg(topology("paper.toml"))
        .args(["--timeout-s", "20"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stdout = monitor.stdout.take().unwrap();
    let result = std::panic::catch_unwind(move || {
        let mut line = String::new();
        BufReader::new(stdout).read_line(&mut line).unwrap();
        let addr = line
            .split("ws://")
            .nth(1)
            .and_then(|s| s.split_whitespace().next())
            .unwrap_or_else(|| panic!("no address in {line:?}"))
            .to_string();
        receive_tf(&addr)
    });
    // SAFETY: kill(2) on the PIDs of children this test spawned.
    unsafe {
        libc::kill(monitor.id() as i32, libc::SIGTERM);
        libc::kill(swarm.id() as i32, libc::SIGTERM);
    }
    let _ = monitor.wait();
    let _ = swarm.wait();
    let tf = match result {
        Ok(tf) => tf,
        Err(e) => std::panic::resume_unwind(e),
    };
    let names: Vec<&str> = tf
        .transforms
        .iter()
        .map(|t| t.child_frame_id.as_str())
        .collect();
    assert_eq!(names, ["F1", "F2", "F3", "F4"]);
    for t in &tf.transforms {
        let p = t.translation.as_ref().unwrap();
        assert!(p.x.is_finite() && p.y.is_finite() && p.z.is_finite());
    }
    assert_clean(&run_id);
}

/// Proves `monitor --foxglove` on a taken port exits at once with a clear error naming it.
#[test]
fn monitor_foxglove_on_a_taken_port_is_a_clear_error_works() {
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = taken.local_addr().unwrap().to_string();
    let run_id = unique_run_id("foxp");
    let out = ptswarm()
        .args([
            "monitor",
            "--run-id",
            &run_id,
            "--foxglove",
            "--bind",
            &addr,
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(&addr) && err.contains("already in use"),
        "{err}"
    );
    assert_clean(&run_id);
}

fn receive_tf(addr: &str) -> FrameTransforms {
    use tungstenite::client::IntoClientRequest;
    let mut req = format!("ws://{addr}").into_client_request().unwrap();
    req.headers_mut()
        .insert("sec-websocket-protocol", "foxglove.sdk.v1".parse().unwrap());
    let stream = std::net::TcpStream::connect(addr).unwrap();
    stream
        .set_read_timeout(Some(Duration::from_millis(500)))
        .unwrap();
    let (mut ws, _) = tungstenite::client(req, stream).unwrap();
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut subscribed = false;
    loop {
        assert!(
            Instant::now() < deadline,
            "no /tf from the live swarm within 60 s"
        );
        let msg = match ws.read() {
            Ok(m) => m,
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                continue
            }
            Err(e) => panic!("websocket: {e}"),
        };
        match msg {
            tungstenite::Message::Text(text) if !subscribed => {
                let json: serde_json::Value = serde_json::from_str(&text).unwrap();
                let tf = json["channels"]
                    .as_array()
                    .and_then(|cs| cs.iter().find(|c| c["topic"] == "/tf"));
                if let Some(ch) = tf {
                    let sub = serde_json::json!({
                        "op": "subscribe",
                        "subscriptions": [{"id": 1, "channelId": ch["id"]}],
                    });
                    ws.send(tungstenite::Message::Text(sub.to_string().into()))
                        .unwrap();
                    subscribed = true;
                }
            }
            tungstenite::Message::Binary(bin) if bin[0] == 1 => {
                let _ = ws.close(None);
                return FrameTransforms::decode(&bin[13..]).unwrap();
            }
            _ => {}
        }
    }
}
