//! Synthetic runs for the tests: ticks whose every number differs, so a test that compares
//! bits catches any rounding or mix-up.
#![allow(dead_code)]

use ptswarm_foxglove::RunDescription;
use ptswarm_scenario::Neighbour;
use ptswarm_trace::record::{TickRecord, VehicleRecord, VehicleStatus, STAGE_COUNT};

pub const DT: f64 = 0.001;

pub fn names(n: usize) -> Vec<String> {
    (1..=n).map(|i| format!("F{i}")).collect()
}

/// A chain leader -> F1 -> F2 -> ...
pub fn description(n: usize, mode: &str) -> RunDescription {
    RunDescription {
        scenario: "synthetic".into(),
        mode: mode.into(),
        protocol: "proposed".into(),
        run_id: "test".into(),
        dt: DT,
        followers: names(n),
        in_neighbours: (0..n)
            .map(|i| {
                if i == 0 {
                    vec![Neighbour::Leader]
                } else {
                    vec![Neighbour::Follower(i - 1)]
                }
            })
            .collect(),
        arm: 0.225,
    }
}

fn v3(seed: f64) -> [f64; 3] {
    [seed.sin(), (seed * 1.7).cos(), (seed * 0.3).sin() / 3.0]
}

/// Tick `k` of a swarm of `n`; `stamps` fills the stage stamps (a launch run), `lost` marks
/// vehicle 1 lost from that tick on.
pub fn tick(k: u64, n: usize, stamps: bool, lost_from: Option<u64>) -> TickRecord {
    let t = k as f64 * DT;
    let vehicles = (0..n)
        .map(|i| {
            let s = t + i as f64 * std::f64::consts::E;
            let mut st = [0u64; STAGE_COUNT];
            if stamps {
                let base = 1_000_000 + k * 1_000_000 + i as u64 * 7;
                for (j, x) in st.iter_mut().enumerate() {
                    *x = base + (j as u64 + 1) * 1_000 + k % 13;
                }
            }
            VehicleRecord {
                p: v3(s),
                v: v3(s + 0.1),
                theta: [0.1 * s.sin(), 0.05 * s.cos(), 0.2 + 0.01 * s],
                omega: v3(s + 0.2),
                target: v3(s + 0.3),
                thrust: 4.9 + 0.01 * s.sin(),
                tau: v3(s + 0.4),
                tau_cmd: v3(s + 0.5),
                us: v3(s + 0.6),
                x2: v3(s + 0.7),
                x3: v3(s + 0.8),
                x4: v3(s + 0.9),
                s: v3(s + 1.0),
                att_cmd: v3(s + 1.1),
                rotor_w2: [1.0e5 + s, 1.1e5 + s, 1.2e5 + s, 1.3e5 + s],
                status: match lost_from {
                    Some(from) if i == 1 && k >= from => VehicleStatus::Lost,
                    _ => VehicleStatus::Active,
                },
                stamps: st,
                share_age: [ptswarm_trace::record::SHARE_AGE_NONE;
                    ptswarm_trace::record::SHARE_AGE_SLOTS],
            }
        })
        .collect();
    TickRecord {
        tick: k,
        t,
        leader_p: v3(t * 0.5 + 10.0),
        leader_v: v3(t * 0.5 + 11.0),
        tick_start_ns: if stamps { 1_000_000 + k * 1_000_000 } else { 0 },
        vehicles,
    }
}

/// A unique temporary directory, removed on drop.
pub fn temp_dir(tag: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("ptswarm-foxglove-{tag}-"))
        .tempdir()
        .expect("temp dir")
}
