//! The paper scenario in one process (`ptswarm sim`): the claims of model doc section 7 hold with
//! the working readings, and the printed readings fail the way the model doc says.

use ptswarm_control::Reading;
use ptswarm_scenario::Scenario;

use crate::support::{topology, RunDir};

fn run(scenario: &Scenario, dir: &RunDir) -> serde_json::Value {
    let summary = ptswarm_runtime::sim::run_sim(scenario, &dir.0, |_| {}).expect("sim runs");
    serde_json::to_value(&summary).unwrap()
}

fn followers(s: &serde_json::Value) -> Vec<(String, serde_json::Value)> {
    s["followers"]
        .as_object()
        .unwrap()
        .iter()
        .map(|(k, v)| (k.clone(), v.clone()))
        .collect()
}

fn worst(s: &serde_json::Value, field: &str) -> f64 {
    followers(s)
        .iter()
        .map(|(_, f)| f[field].as_f64().unwrap_or(f64::INFINITY))
        .fold(0.0, f64::max)
}

fn worst3(s: &serde_json::Value, field: &str) -> f64 {
    followers(s)
        .iter()
        .flat_map(|(_, f)| {
            f[field]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect::<Vec<_>>()
        })
        .fold(0.0, f64::max)
}

/// Proves the paper's Section 4.1 claims reproduce with the model doc's working readings: attitude
/// errors settle before Ta = 6 s, surfaces before Tas = 3 s, |U_s| <= 5, |tau| <= 1, final
/// formation error < 0.1 m, no NaN, |X2| <= vmax, no two UAVs closer than 0.5 m.
#[test]
fn paper_scenario_meets_the_claims_works() {
    let dir = RunDir::new("paper-sim");
    let sut = Scenario::load(topology("paper.toml")).unwrap();
    let s = run(&sut, &dir);
    assert_eq!(s["mode"], "sim");
    assert_eq!(s["protocol"], "proposed");
    assert_eq!(s["ticks"], 30_000);
    assert_eq!(s["nan"], false);
    assert!(
        worst(&s, "attitude_settle_s") < 6.0,
        "attitude settle {}",
        worst(&s, "attitude_settle_s")
    );
    assert!(
        worst(&s, "surface_settle_s") < 3.0,
        "surface settle {}",
        worst(&s, "surface_settle_s")
    );
    assert!(worst3(&s, "max_abs_us") <= 5.0 + 1e-12);
    assert!(worst3(&s, "max_abs_tau") <= 1.0);
    assert!(
        worst3(&s, "max_abs_tau_cmd") > 1.0,
        "saturation should be active in the first seconds"
    );
    assert!(
        worst(&s, "final_position_error_m") < 0.1,
        "final error {}",
        worst(&s, "final_position_error_m")
    );
    assert!(worst3(&s, "max_abs_x2") <= 5.0);
    assert!(s["min_separation_m"].as_f64().unwrap() > 0.5);
    let claims = s["claims"].as_array().unwrap();
    assert!(claims.len() >= 8);
    for c in claims {
        assert_eq!(c["holds"], true, "claim does not hold: {c}");
    }
    for f in ["trace.bin", "trace.csv", "summary.json"] {
        assert!(dir.join(f).exists(), "{f} missing");
    }
}

/// Proves reading P1 matters: with the printed "+" sign of Eq. 19 the formation drifts away
/// (final error > 10 m), and the summary says the formation claim does not hold.
#[test]
fn printed_p1_sign_drifts_away_works() {
    let dir = RunDir::new("paper-p1");
    let mut sut = Scenario::load(topology("paper.toml")).unwrap();
    sut.controller.readings.p1 = Reading::Printed;
    let s = run(&sut, &dir);
    assert!(
        worst(&s, "final_position_error_m") > 10.0,
        "P1 printed should drift, got {}",
        worst(&s, "final_position_error_m")
    );
    let formation = s["claims"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["claim"].as_str().unwrap().starts_with("formation"))
        .unwrap();
    assert_eq!(formation["holds"], false);
}

/// Proves reading P2 matters: with the printed `e = X2 - r` the followers lag the moving
/// leader by more than 1 m.
#[test]
fn printed_p2_error_lags_the_leader_works() {
    let dir = RunDir::new("paper-p2");
    let mut sut = Scenario::load(topology("paper.toml")).unwrap();
    sut.controller.readings.p2 = Reading::Printed;
    let s = run(&sut, &dir);
    let e = worst(&s, "rms_position_error_last10s_m");
    assert!(e > 1.0, "P2 printed should lag > 1 m, got {e}");
}

/// Proves the comparison method of Sec. 4.2 behaves as the paper says where it does: its
/// unconstrained intermediate control reaches tens (here > 10), far above umax = 5.
#[test]
fn fixed_time_comparison_exceeds_the_input_bound_works() {
    let dir = RunDir::new("paper-ft");
    let sut = Scenario::load(topology("paper-fixed-time.toml")).unwrap();
    let s = run(&sut, &dir);
    assert_eq!(s["protocol"], "fixed-time");
    assert!(
        worst3(&s, "max_abs_us") > 10.0,
        "max |U_s| {}",
        worst3(&s, "max_abs_us")
    );
}

/// Proves the reference run is deterministic: two runs give the same trace digest, and a
/// one-ulp change of a gain changes it.
#[test]
fn sim_digest_is_deterministic_works() {
    let mut sut = Scenario::load(topology("paper.toml")).unwrap();
    sut.duration = 2.0;
    let (a, b, c) = (
        RunDir::new("det-a"),
        RunDir::new("det-b"),
        RunDir::new("det-c"),
    );
    let da = run(&sut, &a)["trace_digest"].clone();
    let db = run(&sut, &b)["trace_digest"].clone();
    assert_eq!(da, db);
    sut.controller.position.k = f64::from_bits(sut.controller.position.k.to_bits() + 1);
    for f in sut.followers.iter_mut() {
        f.position.k = sut.controller.position.k;
    }
    assert_ne!(run(&sut, &c)["trace_digest"], da);
}
