use ptswarm_scenario::{GilbertElliott, Impairment, Jitter, LoadError, Neighbour};

use crate::common::{load, refused, BASE};

/// BASE (leader -> F1 -> F2, 1 s at 1 ms) with `table` appended.
fn with(table: &str) -> String {
    format!("{BASE}\n{table}")
}

#[test]
fn no_network_table_means_no_impairment_works() {
    let sut = load(BASE).unwrap();
    assert!(sut.network.is_ideal());
    assert_eq!(
        sut.network.edge(Neighbour::Follower(0), 1),
        Impairment::NONE
    );
    assert_eq!(sut.network.edge(Neighbour::Leader, 0), Impairment::NONE);
}

#[test]
fn network_table_resolves_every_key_works() {
    let text = with(
        r#"[network]
seed = 42
delay_ms = 20.0
jitter = { dist = "uniform", min_ms = 1.0, max_ms = 3.0 }
loss = 0.1
burst = { p_gb = 0.01, p_bg = 0.2 }
"#,
    );
    let sut = load(&text).unwrap();
    let n = &sut.network;
    assert_eq!(n.seed, 42);
    assert!(!n.impair_leader);
    let want = Impairment {
        delay_ticks: 20,
        jitter: Jitter::Uniform {
            min_ms: 1.0,
            max_ms: 3.0,
        },
        loss: 0.1,
        burst: Some(GilbertElliott {
            p_gb: 0.01,
            p_bg: 0.2,
            loss_good: 0.0,
            loss_bad: 1.0,
        }),
    };
    assert_eq!(n.edge(Neighbour::Follower(0), 1), want);
    // The leader's share is not impaired unless asked for.
    assert_eq!(n.edge(Neighbour::Leader, 0), Impairment::NONE);
    assert!(!n.is_ideal());
    let leader = load(&text.replace("seed = 42", "seed = 42\nleader = true")).unwrap();
    assert_eq!(leader.network.edge(Neighbour::Leader, 0), want);
}

#[test]
fn delay_in_ticks_and_integer_ms_works() {
    let sut = load(&with("[network]\ndelay_ticks = 7\n")).unwrap();
    assert_eq!(sut.network.default.delay_ticks, 7);
    let sut = load(&with("[network]\ndelay_ms = 50\n")).unwrap();
    assert_eq!(sut.network.default.delay_ticks, 50);
}

#[test]
fn edge_override_replaces_only_its_keys_works() {
    let text = with(
        r#"[network]
delay_ms = 10.0
loss = 0.2

[[network.edge]]
from = "F1"
to = "F2"
loss = 1.0

[[network.edge]]
from = "leader"
to = "F1"
jitter = { dist = "exponential", mean_ms = 2.0 }
"#,
    );
    let sut = load(&text).unwrap();
    let n = &sut.network;
    assert_eq!(
        n.edge(Neighbour::Follower(0), 1),
        Impairment {
            delay_ticks: 10,
            loss: 1.0,
            ..Impairment::NONE
        }
    );
    // A leader edge override applies although `leader = false`; it inherits nothing.
    assert_eq!(
        n.edge(Neighbour::Leader, 0),
        Impairment {
            jitter: Jitter::Exponential { mean_ms: 2.0 },
            ..Impairment::NONE
        }
    );
}

#[test]
fn probability_outside_unit_interval_is_refused_works() {
    let text = with("[network]\nloss = 1.5\n");
    refused(&text, "loss = 1.5", "network.loss", "must be in [0, 1]");
    let text = with("[network]\nburst = { p_gb = -0.1, p_bg = 0.5 }\n");
    refused(&text, "burst =", "network.burst.p_gb", "must be in [0, 1]");
    let text = with(
        "[network]\n\n[[network.edge]]\nfrom = \"F1\"\nto = \"F2\"\nburst = { p_gb = 0.1, p_bg = 0.5, loss_bad = 2.0 }\n",
    );
    refused(
        &text,
        "burst = { p_gb = 0.1",
        "network.edge[0].burst.loss_bad",
        "must be in [0, 1]",
    );
}

#[test]
fn delay_longer_than_the_run_is_refused_works() {
    // The run is 1 s = 1000 ticks.
    let text = with("[network]\ndelay_ms = 1000.0\n");
    refused(
        &text,
        "delay_ms = 1000.0",
        "network.delay_ms",
        "not shorter than the run",
    );
    let text = with("[network]\ndelay_ticks = 5000\n");
    refused(
        &text,
        "delay_ticks = 5000",
        "network.delay_ticks",
        "no share would ever arrive",
    );
    let text = with(
        "[network]\ndelay_ms = 500.0\njitter = { dist = \"uniform\", min_ms = 0.0, max_ms = 600.0 }\n",
    );
    refused(
        &text,
        "delay_ms = 500.0",
        "network.delay_ms",
        "not shorter than the run",
    );
    assert!(load(&with("[network]\ndelay_ms = 999.0\n")).is_ok());
}

#[test]
fn delay_not_a_whole_number_of_ticks_is_refused_works() {
    let text = with("[network]\ndelay_ms = 2.5\n");
    refused(
        &text,
        "delay_ms = 2.5",
        "network.delay_ms",
        "whole number of ticks",
    );
    let text = with("[network]\ndelay_ms = -1.0\n");
    refused(&text, "delay_ms = -1.0", "network.delay_ms", "must be >= 0");
    let text = with("[network]\ndelay_ms = 1.0\ndelay_ticks = 1\n");
    refused(&text, "delay_ticks = 1", "network.delay_ticks", "not both");
}

#[test]
fn edge_not_in_the_graph_is_refused_works() {
    // F2 listens to F1 only: leader -> F2 and F2 -> F1 are not edges.
    let text = with("[[network.edge]]\nfrom = \"leader\"\nto = \"F2\"\nloss = 0.5\n");
    refused(
        &text,
        "to = \"F2\"",
        "network.edge[0].to",
        "is not in the graph",
    );
    let text = with("[[network.edge]]\nfrom = \"F2\"\nto = \"F1\"\nloss = 0.5\n");
    refused(
        &text,
        "to = \"F1\"",
        "network.edge[0].to",
        "is not in the graph",
    );
    let text = with("[[network.edge]]\nfrom = \"F9\"\nto = \"F2\"\n");
    refused(
        &text,
        "from = \"F9\"",
        "network.edge[0].from",
        "unknown vehicle \"F9\"",
    );
    let text = with("[[network.edge]]\nfrom = \"F1\"\nto = \"leader\"\n");
    refused(
        &text,
        "to = \"leader\"",
        "network.edge[0].to",
        "unknown follower",
    );
    let text = with(
        "[[network.edge]]\nfrom = \"F1\"\nto = \"F2\"\n\n[[network.edge]]\nfrom = \"F1\"\nto = \"F2\"\nloss = 0.1\n",
    );
    let err = load(&text).unwrap_err();
    assert!(err.to_string().contains("duplicate override"), "{err}");
    assert_eq!(err.field(), Some("network.edge[1].to"));
}

#[test]
fn unknown_distribution_is_refused_works() {
    let text = with("[network]\njitter = { dist = \"cauchy\", scale_ms = 1.0 }\n");
    let err = load(&text).unwrap_err();
    assert!(matches!(err, LoadError::Type { .. }), "{err:?}");
    let msg = err.to_string();
    assert!(msg.contains("cauchy") && msg.contains("uniform"), "{msg}");
    assert!(msg.starts_with("fixtures/bad.toml:"), "{msg}");
    assert_eq!(err.line(), Some(crate::common::line_of(&text, "jitter =")));
    // A known distribution with a parameter it does not have.
    let text =
        with("[network]\njitter = { dist = \"exponential\", mean_ms = 1.0, max_ms = 2.0 }\n");
    let err = load(&text).unwrap_err();
    assert!(err.to_string().contains("max_ms"), "{err}");
}

#[test]
fn bad_jitter_parameters_are_refused_works() {
    let text = with("[network]\njitter = { dist = \"uniform\", min_ms = 3.0, max_ms = 1.0 }\n");
    refused(
        &text,
        "jitter =",
        "network.jitter.max_ms",
        "must be >= min_ms",
    );
    let text = with("[network]\njitter = { dist = \"exponential\", mean_ms = 0.0 }\n");
    refused(&text, "jitter =", "network.jitter.mean_ms", "must be > 0");
    let text = with("[network]\njitter = { dist = \"normal\", mean_ms = 1.0, std_ms = -1.0 }\n");
    refused(&text, "jitter =", "network.jitter.std_ms", "must be >= 0");
}

#[test]
fn start_time_resolves_and_is_checked_works() {
    let sut = load(&with("[network]\nstart_s = 0.25\nloss = 0.5\n")).unwrap();
    assert_eq!(sut.network.start_tick, 250);
    assert_eq!(load(BASE).unwrap().network.start_tick, 0);
    let text = with("[network]\nstart_s = 1.0\n");
    refused(
        &text,
        "start_s = 1.0",
        "network.start_s",
        "must be in [0, duration",
    );
    let text = with("[network]\nstart_s = 0.0005\n");
    refused(
        &text,
        "start_s = 0.0005",
        "network.start_s",
        "whole number of ticks",
    );
}

#[test]
fn unknown_network_key_is_refused_works() {
    let text = with("[network]\ndelay = 3\n");
    refused(&text, "delay = 3", "network.delay", "unknown field `delay`");
}

#[test]
fn trace_switch_defaults_on_works() {
    assert!(load(BASE).unwrap().run.trace);
    assert!(!load(&with("[run]\ntrace = false\n")).unwrap().run.trace);
}
