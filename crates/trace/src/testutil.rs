//! Fixtures shared by the unit tests: a unique temporary directory per test and sample records.

use crate::record::{
    FaultRecord, TickRecord, TraceHeader, VehicleRecord, VehicleStatus, STAGE_COUNT,
    TRACE_LAYOUT_VERSION,
};

/// A directory unique to one test, removed on drop; kept (and named on stderr) when
/// `PTSWARM_TRACE_KEEP_TEST_DIRS` is set, to look at the files a test wrote.
pub(crate) fn temp_dir(name: &str) -> tempfile::TempDir {
    let mut dir = tempfile::Builder::new()
        .prefix(&format!("ptswarm-trace-test-{name}-"))
        .tempdir()
        .expect("temporary directory");
    if std::env::var_os("PTSWARM_TRACE_KEEP_TEST_DIRS").is_some() {
        dir.disable_cleanup(true);
        eprintln!("kept {}", dir.path().display());
    }
    dir
}

pub(crate) fn follower_names(n: usize) -> Vec<String> {
    (1..=n).map(|i| format!("F{i}")).collect()
}

pub(crate) fn sample_header(n: usize) -> TraceHeader {
    TraceHeader {
        layout_version: TRACE_LAYOUT_VERSION,
        scenario: "test".into(),
        mode: "sim".into(),
        protocol: "proposed".into(),
        run_id: "sim".into(),
        dt: 1e-3,
        duration_s: 1.0,
        record_every: 1,
        followers: follower_names(n),
    }
}

/// A tick whose every value is distinct, irrational-looking, and depends on `k`.
pub(crate) fn sample_tick(k: u64, n: usize) -> TickRecord {
    let mut seed = k as f64 * 0.731 + 0.123_456_789;
    let mut next = || {
        seed = (seed * 1.618_033_988_749 + 0.377_123_457).fract() * 7.0 - 3.0;
        seed
    };
    let vehicles = (0..n)
        .map(|i| {
            let mut v = VehicleRecord::default();
            let mut vals = crate::fields::vehicle_f64s(&v);
            for x in &mut vals {
                *x = next();
            }
            vals[0] += 3.0 * i as f64; // keep vehicles apart
            crate::fields::set_vehicle_f64s(&mut v, &vals);
            v.status = VehicleStatus::Active;
            v.stamps =
                std::array::from_fn(|s| 1_000_000 + k * 10_000 + (s as u64) * 100 + i as u64);
            let _ = STAGE_COUNT;
            v
        })
        .collect();
    TickRecord {
        tick: k,
        t: k as f64 * 1e-3,
        leader_p: [next(), next(), next()],
        leader_v: [next(), next(), next()],
        tick_start_ns: 5_000_000 + k,
        vehicles,
    }
}

pub(crate) fn sample_fault() -> FaultRecord {
    FaultRecord {
        tick: 42,
        t: 0.042,
        target: "F2".into(),
        kind: "dead".into(),
        detected_after_ms: 3.5,
        policy: "hold".into(),
    }
}
