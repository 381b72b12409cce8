//! Read `trace.mcap` back with the `mcap` crate: channels and schema names, message counts,
//! poses bit for bit against `trace.bin`, faults and verdicts.

mod common;

use std::collections::BTreeMap;
use std::path::Path;

use common::{description, temp_dir, tick, DT};
use foxglove::messages::{FrameTransforms, Log, SceneUpdate};
use prost::Message as _;
use ptswarm_foxglove::scene::{quaternion_from_euler, target_frame, LEADER_FRAME, WORLD_FRAME};
use ptswarm_foxglove::{
    export_run, follower_topic, McapOptions, McapRecorder, Verdict, SIM_EPOCH_NS,
};
use ptswarm_trace::record::{FaultRecord, TickRecord, TraceHeader, TRACE_LAYOUT_VERSION};
use ptswarm_trace::{TraceDigest, TraceWriter};

struct Read {
    /// topic -> (schema name, schema encoding, message encoding)
    channels: BTreeMap<String, (String, String, String)>,
    /// topic -> (log time, payload), in file order
    messages: BTreeMap<String, Vec<(u64, Vec<u8>)>>,
}

fn read(path: &Path) -> Read {
    let bytes = std::fs::read(path).expect("read mcap");
    let mut channels = BTreeMap::new();
    let mut messages: BTreeMap<String, Vec<(u64, Vec<u8>)>> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).expect("mcap stream") {
        let m = m.expect("mcap message");
        let schema = m
            .channel
            .schema
            .as_ref()
            .expect("every channel has a schema");
        channels.insert(
            m.channel.topic.clone(),
            (
                schema.name.clone(),
                schema.encoding.clone(),
                m.channel.message_encoding.clone(),
            ),
        );
        messages
            .entry(m.channel.topic.clone())
            .or_default()
            .push((m.log_time, m.data.to_vec()));
    }
    let summary = mcap::Summary::read(&bytes)
        .expect("summary")
        .expect("the file has a summary section");
    assert_eq!(
        summary.channels.len(),
        channels.len(),
        "the summary lists the channels that carry messages"
    );
    Read { channels, messages }
}

impl Read {
    fn count(&self, topic: &str) -> usize {
        self.messages.get(topic).map_or(0, Vec::len)
    }

    fn schema(&self, topic: &str) -> &str {
        &self
            .channels
            .get(topic)
            .unwrap_or_else(|| panic!("no {topic}"))
            .0
    }

    fn logs(&self) -> Vec<String> {
        self.messages["/log"]
            .iter()
            .map(|(_, d)| Log::decode(d.as_slice()).expect("log").message)
            .collect()
    }
}

fn record(dir: &Path, n: usize, ticks: u64, options: McapOptions, stamps: bool) -> Read {
    let path = dir.join("trace.mcap");
    let mut sut = McapRecorder::create(&path, &description(n, "launch"), options).unwrap();
    for k in 0..ticks {
        sut.observe(&tick(k, n, stamps, None));
    }
    let verdicts = [
        Verdict {
            id: "no_nan".into(),
            claim: "no NaN".into(),
            figure: "none".into(),
            holds: true,
        },
        Verdict {
            id: "attitude_within_ta".into(),
            claim: "attitude errors settle within Ta".into(),
            figure: "worst 7.1 s (F2)".into(),
            holds: false,
        },
    ];
    assert_eq!(sut.finish(ticks, &verdicts).unwrap(), path);
    read(&path)
}

#[test]
fn every_channel_is_present_with_its_schema_and_one_message_per_tick() {
    let dir = temp_dir("every");
    let options = McapOptions {
        every: 1,
        scene_every: 50,
        compress: true,
    };
    let sut = record(dir.path(), 3, 1_000, options, true);
    let mut want = vec![
        ("/tf", "foxglove.FrameTransforms"),
        ("/scene", "foxglove.SceneUpdate"),
        ("/log", "foxglove.Log"),
        ("/latency", "latencysample.LatencySample"),
    ];
    let topics: Vec<String> = (1..=3).map(|i| follower_topic(&format!("F{i}"))).collect();
    for t in &topics {
        want.push((t.as_str(), "followersample.FollowerSample"));
    }
    for (topic, schema) in &want {
        assert_eq!(sut.schema(topic), *schema, "{topic}");
        let (_, schema_enc, msg_enc) = &sut.channels[*topic];
        assert_eq!(
            (schema_enc.as_str(), msg_enc.as_str()),
            ("protobuf", "protobuf")
        );
    }
    assert_eq!(
        sut.channels.len(),
        want.len(),
        "no fault: no /faults channel"
    );
    assert_eq!(sut.count("/tf"), 1_000);
    assert_eq!(sut.count("/latency"), 1_000);
    for t in &topics {
        assert_eq!(sut.count(t), 1_000, "{t}");
    }
    assert_eq!(sut.count("/scene"), 20, "ticks 0, 50, ..., 950");
    // Log times are simulated time from the epoch, in order.
    let tf = &sut.messages["/tf"];
    assert_eq!(tf[0].0, SIM_EPOCH_NS);
    assert_eq!(tf[999].0, SIM_EPOCH_NS + 999 * 1_000_000);
    assert!(tf.windows(2).all(|w| w[0].0 < w[1].0));
    // Start line, two verdicts and the end line.
    let logs = sut.logs();
    assert_eq!(logs.len(), 4, "{logs:?}");
    assert!(logs[1].contains("claim no_nan holds"), "{logs:?}");
    assert!(
        logs[2].contains("claim attitude_within_ta FAILS"),
        "{logs:?}"
    );
    assert!(logs[3].contains("1 of 2 claims hold"), "{logs:?}");
    // Each frame once per tick: the leader, three vehicles and their targets.
    let first = FrameTransforms::decode(tf[0].1.as_slice()).unwrap();
    let children: Vec<&str> = first
        .transforms
        .iter()
        .map(|t| t.child_frame_id.as_str())
        .collect();
    assert_eq!(
        children,
        [
            LEADER_FRAME,
            "F1",
            "F1/target",
            "F2",
            "F2/target",
            "F3",
            "F3/target"
        ]
    );
    assert!(first
        .transforms
        .iter()
        .all(|t| t.parent_frame_id == WORLD_FRAME));
    // The scene: vehicles, ghosts, leader, graph (3 edges) and path.
    let scene = SceneUpdate::decode(sut.messages["/scene"][19].1.as_slice()).unwrap();
    let ids: Vec<&str> = scene.entities.iter().map(|e| e.id.as_str()).collect();
    for id in ["vehicle/F1", "target/F3", "leader", "graph", "leader_path"] {
        assert!(ids.contains(&id), "{id} not in {ids:?}");
    }
    let graph = scene.entities.iter().find(|e| e.id == "graph").unwrap();
    assert_eq!(graph.lines[0].points.len(), 6);
    let path = scene
        .entities
        .iter()
        .find(|e| e.id == "leader_path")
        .unwrap();
    assert_eq!(path.lines[0].points.len(), 20);
}

#[test]
fn decimated_recordings_hold_one_tick_in_every() {
    let dir = temp_dir("decimated");
    let options = McapOptions {
        every: 10,
        scene_every: 25,
        compress: false,
    };
    assert_eq!(
        options.scene_every(),
        30,
        "rounded up to a multiple of every"
    );
    let sut = record(dir.path(), 2, 1_000, options, false);
    assert_eq!(sut.count("/tf"), 100);
    assert_eq!(sut.count("/follower/F2"), 100);
    assert_eq!(sut.count("/scene"), 34, "ticks 0, 30, ..., 990");
    assert_eq!(sut.count("/latency"), 0, "no stamps (sim): no latency");
    assert!(!sut.channels.contains_key("/latency"));
    let times: Vec<u64> = sut.messages["/tf"].iter().map(|m| m.0).collect();
    assert_eq!(times[1] - times[0], 10 * 1_000_000);
}

fn write_trace(dir: &Path, ticks: &[TickRecord], faults: &[(usize, FaultRecord)]) {
    let header = TraceHeader {
        layout_version: TRACE_LAYOUT_VERSION,
        scenario: "synthetic".into(),
        mode: "launch".into(),
        protocol: "proposed".into(),
        run_id: "test".into(),
        dt: DT,
        duration_s: ticks.len() as f64 * DT,
        record_every: 1,
        followers: common::names(ticks[0].vehicles.len()),
    };
    let mut w = TraceWriter::create(dir.join("trace.bin"), &header).unwrap();
    let mut d = TraceDigest::new();
    for (i, t) in ticks.iter().enumerate() {
        for (at, f) in faults {
            if *at == i {
                w.write_fault(f).unwrap();
            }
        }
        d.update(t);
        w.write_tick(t).unwrap();
    }
    w.finish(ticks.len() as u64, &d.finish()).unwrap();
}

fn assert_pose_bits(tf: &FrameTransforms, rec: &TickRecord) {
    let by_child: BTreeMap<&str, _> = tf
        .transforms
        .iter()
        .map(|t| (t.child_frame_id.as_str(), t))
        .collect();
    let bits = |v: [f64; 3]| v.map(f64::to_bits);
    let tr = |child: &str| {
        let t = by_child[child].translation.as_ref().unwrap();
        bits([t.x, t.y, t.z])
    };
    assert_eq!(tr(LEADER_FRAME), bits(rec.leader_p), "tick {}", rec.tick);
    for (i, v) in rec.vehicles.iter().enumerate() {
        let name = format!("F{}", i + 1);
        assert_eq!(tr(&name), bits(v.p), "tick {} {name}", rec.tick);
        assert_eq!(
            tr(&target_frame(&name)),
            bits(v.target),
            "tick {} {name}",
            rec.tick
        );
        let q = by_child[name.as_str()].rotation.as_ref().unwrap();
        let want = quaternion_from_euler(v.theta);
        assert_eq!(
            [q.x, q.y, q.z, q.w].map(f64::to_bits),
            [want.x, want.y, want.z, want.w].map(f64::to_bits)
        );
    }
}

#[test]
fn export_matches_trace_bin_bit_for_bit_and_carries_the_faults() {
    let dir = temp_dir("export");
    let n = 3;
    let ticks: Vec<TickRecord> = (0..600).map(|k| tick(k, n, true, Some(400))).collect();
    let fault = FaultRecord {
        tick: 400,
        t: 0.4,
        target: "F2".into(),
        kind: "dead".into(),
        detected_after_ms: 12.5,
        policy: "hold".into(),
    };
    let rejoin = FaultRecord {
        tick: 550,
        t: 0.55,
        target: "leader".into(),
        kind: "hung".into(),
        detected_after_ms: 3.0,
        policy: "hold".into(),
    };
    write_trace(dir.path(), &ticks, &[(400, fault.clone()), (550, rejoin)]);
    std::fs::write(
        dir.path().join("summary.json"),
        r#"{"claims": [{"id": "no_nan", "claim": "no NaN", "figure": "none", "holds": true}]}"#,
    )
    .unwrap();
    let options = McapOptions {
        every: 1,
        scene_every: 100,
        compress: true,
    };
    let path = export_run(dir.path(), None, options).unwrap();
    assert_eq!(path, dir.path().join("trace.mcap"));
    let sut = read(&path);
    // First and last poses equal trace.bin's, bit for bit.
    let tf = &sut.messages["/tf"];
    assert_eq!(tf.len(), 600);
    let back = ptswarm_trace::read_all(dir.path().join("trace.bin")).unwrap();
    assert_pose_bits(
        &FrameTransforms::decode(tf[0].1.as_slice()).unwrap(),
        &back.ticks[0],
    );
    assert_pose_bits(
        &FrameTransforms::decode(tf[599].1.as_slice()).unwrap(),
        &back.ticks[599],
    );
    // The faults, on /faults with their schema, and in words on /log.
    assert_eq!(sut.schema("/faults"), "faultevent.FaultEvent");
    assert_eq!(sut.count("/faults"), 2);
    assert_eq!(sut.messages["/faults"][0].0, 400 * 1_000_000);
    let logs = sut.logs();
    assert!(
        logs.iter()
            .any(|l| l.contains("fault: F2 dead") && l.contains("policy: hold")),
        "{logs:?}"
    );
    assert!(
        logs.iter().any(|l| l == "F2: lost (failsafe applied)"),
        "{logs:?}"
    );
    assert!(
        logs.iter().any(|l| l.contains("claim no_nan holds")),
        "{logs:?}"
    );
    // The status change adds a scene at tick 400 (already a scene tick) and the leader
    // fault none: ticks 0..600 by 100 = 6.
    assert_eq!(sut.count("/scene"), 6);
    let last = SceneUpdate::decode(sut.messages["/scene"][5].1.as_slice()).unwrap();
    let graph = last.entities.iter().find(|e| e.id == "graph").unwrap();
    assert!(
        graph.lines[0].points.is_empty(),
        "no scenario given: no edges"
    );
}

#[test]
fn a_status_change_between_scene_ticks_adds_a_scene() {
    let dir = temp_dir("status");
    let path = dir.path().join("trace.mcap");
    let options = McapOptions {
        every: 1,
        scene_every: 100,
        compress: true,
    };
    let mut sut = McapRecorder::create(&path, &description(2, "sim"), options).unwrap();
    for k in 0..300 {
        sut.observe(&tick(k, 2, false, Some(150)));
    }
    sut.finish(300, &[]).unwrap();
    let back = read(&path);
    assert_eq!(back.count("/scene"), 4, "0, 100, 150 (F2 lost), 200");
    let at_150 = SceneUpdate::decode(back.messages["/scene"][2].1.as_slice()).unwrap();
    let graph = at_150.entities.iter().find(|e| e.id == "graph").unwrap();
    let red = ptswarm_foxglove::scene::status_color(ptswarm_foxglove::Status::Lost, 0.8);
    assert_eq!(graph.lines[0].colors[2], red, "the edge F1 -> F2 turns red");
    assert_ne!(graph.lines[0].colors[0], red, "leader -> F1 stays healthy");
}
