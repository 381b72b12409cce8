//! Generated scenarios (`ptswarm topology generate`) fly: a scenario of every graph kind keeps
//! every pair of followers more than 0.5 m apart in a sim of its first seconds, where paths
//! used to cross.

use ptswarm_scenario::{generate, GraphKind, Scenario};

use crate::support::RunDir;

/// Sim seconds: the transient where followers of the old generator crossed paths (0.9 s to
/// 5.6 s in the library files).
const SECONDS: f64 = 4.0;

/// The 0.5 m collision limit of the summary's `no collision` criterion.
const MIN_SEPARATION_M: f64 = 0.5;

/// Minimum separation of `generate(kind, n, seed)` in a `SECONDS` sim, and where it occurred.
fn min_separation(kind: GraphKind, n: usize, seed: u64) -> (f64, String) {
    let name = format!("{kind}-{n}-s{seed}.toml");
    let mut sut = Scenario::from_toml_str(&generate(kind, n, seed), name.as_ref())
        .unwrap_or_else(|e| panic!("{e}"));
    sut.duration = SECONDS;
    let dir = RunDir::new("generated");
    let summary = ptswarm_runtime::sim::run_sim(&sut, &dir.0, |_| {}).expect("sim runs");
    let at = summary
        .min_separation_at
        .as_ref()
        .map(|a| format!("{}-{} at {:.2} s", a.a, a.b, a.t_s))
        .unwrap_or_default();
    (summary.min_separation_m.expect("n >= 2"), at)
}

/// Proves the generator's placement (p0 right below each follower's slot, no sideways
/// formation change) keeps followers apart on every graph kind: chain, a ring short enough for
/// the protocol to keep together, star, a binary tree of depth 5 and seeded random graphs with
/// extra edges.
#[test]
fn generated_scenarios_keep_followers_apart_works() {
    let cases = [
        (GraphKind::Chain, 8, 1),
        (GraphKind::Ring, 6, 1),
        (GraphKind::Star, 16, 1),
        (GraphKind::Tree, 31, 1),
        (GraphKind::Random, 24, 1),
        (GraphKind::Random, 24, 2),
    ];
    for (kind, n, seed) in cases {
        let (sep, at) = min_separation(kind, n, seed);
        assert!(
            sep > MIN_SEPARATION_M,
            "generate({kind}, {n}, {seed}): followers {at} only {sep:.3} m apart"
        );
    }
}
