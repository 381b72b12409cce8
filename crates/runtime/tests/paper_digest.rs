//! The bit-identity invariant at the level of the math: the paper scenario
//! (`topologies/paper.toml`) run in one process gives the trace digest every transport must
//! reproduce. A change to any law, observer or integrator that moves one f64 bit of the trace
//! fails here, without building the CLI or starting a process.

use std::path::PathBuf;

use ptswarm_scenario::Scenario;

/// The paper scenario's trace digest (the one of `ptswarm sim topologies/paper.toml`).
const PAPER_DIGEST: &str = "fa4392a5fb281e2178286587ba8d983894fe19509d160293cdf24fc137e9a8c1";

/// A run directory of its own, removed on drop.
struct RunDir(PathBuf);

impl RunDir {
    fn new(name: &str) -> Self {
        let dir = std::env::temp_dir().join(format!(
            "ptswarm-runtime-{name}-{}-{}",
            std::process::id(),
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_nanos())
        ));
        Self(dir)
    }
}

impl Drop for RunDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Proves the paper scenario's simulated trace is bit-identical to the reference digest.
#[test]
fn paper_scenario_trace_digest_is_unchanged_works() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../topologies/paper.toml");
    let scenario = Scenario::load(&path).expect("topologies/paper.toml loads");
    let dir = RunDir::new("paper-digest");
    let summary = ptswarm_runtime::sim::run_sim(&scenario, &dir.0, |_| {}).expect("sim runs");
    assert_eq!(summary.ticks, 30_000);
    assert_eq!(summary.trace_digest, PAPER_DIGEST);
}
