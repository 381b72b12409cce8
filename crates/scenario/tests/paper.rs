use ptswarm_control::params::{
    AttitudeGains, EsoGains, FixedTimeGains, FormationParams, LeaderParams, PositionGains,
    Protocol, PtesoGains, Reading, Readings,
};
use ptswarm_model::params::{DisturbanceParams, QuadParams};
use ptswarm_scenario::{
    Failsafe, LeaderLoss, Neighbour, Overrun, RunSettings, Scenario, WaitSetting,
};

use crate::common::topologies_dir;

/// name, P(0), yaw(0), Delta0, DeltaInf.
type FollowerRow = (&'static str, [f64; 3], f64, [f64; 3], [f64; 3]);

fn paper() -> Scenario {
    Scenario::load(topologies_dir().join("paper.toml")).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn paper_toml_has_the_spec_numbers_works() {
    let sut = paper();
    assert_eq!(sut.name, "paper");
    assert_eq!(sut.protocol, Protocol::Proposed);
    assert_eq!(sut.dt, 0.001);
    assert_eq!(sut.duration, 30.0);
    assert_eq!(sut.ticks(), 30_000);
    assert_eq!(
        sut.leader,
        LeaderParams {
            omega: 0.2,
            radius_x: 8.0,
            radius_y: 8.0,
            height: 10.0,
            climb_rate: 0.3
        }
    );
    assert_eq!(
        sut.quad,
        QuadParams {
            mass: 0.5,
            g: 9.8,
            arm: 0.225,
            c_t: 1.681e-5,
            c_m: 2.783e-7,
            inertia: [2.276e-2, 2.276e-2, 3.132e-2],
            rotor_inertia: 6.16e-5,
            k_p: [0.1; 3],
            k_a: [0.1; 3],
            motor_saturation: false,
            w_max: 1000.0,
        }
    );
    assert_eq!(
        sut.disturbance,
        DisturbanceParams {
            enabled: true,
            trans_amp: 0.1,
            trans_bias: 0.5,
            rot_amp: 0.1,
            rot_bias: 0.0,
            freq: 1.0
        }
    );
    let c = &sut.controller;
    assert_eq!(c.protocol, Protocol::Proposed);
    assert_eq!(
        c.formation,
        FormationParams {
            sigma: 0.2,
            l: 2.0,
            t_f: 10.0
        }
    );
    let position = PositionGains {
        umax: 5.0,
        alpha: 4.5,
        vmax: 5.0,
        m: 2.0,
        z: 1.0,
        gam: 1.5,
        k: 0.35,
        eps: 0.12,
        tau_max_eso: 0.92,
    };
    assert_eq!(c.position, position);
    assert_eq!(
        c.eso,
        EsoGains {
            g1: 200.0,
            g2: 300.0,
            mu1: 0.5,
            delta1: 0.1
        }
    );
    assert_eq!(
        c.attitude,
        AttitudeGains {
            wf: 60.0,
            c1: 4.0,
            c2: 1.0,
            c3: 6.0,
            c4: 1.0,
            eta1: 5.0,
            eps_a: 0.01,
            t_as: 3.0,
            t_a: 6.0,
            t_da: 2.0,
            p: 2.0,
            phi_max: 100.0,
            tau_max: 1.0,
        }
    );
    assert_eq!(
        c.pteso,
        PtesoGains {
            k1: 3.82,
            k2: 6.94,
            k3: 1.5,
            gam: 1.2,
            zeta: 0.6,
            w: 25.0,
            xi_max: 20.0
        }
    );
    assert_eq!(
        c.fixed_time,
        FixedTimeGains {
            k: [2.0, 2.0, 6.0, 6.0],
            a: 0.3,
            b: 1.2
        }
    );
    let w = Reading::Working;
    assert_eq!(
        c.readings,
        Readings {
            p1: w,
            p2: w,
            p3: w,
            a1: w,
            a2: w,
            a3: w,
            a4: w,
            a5: w
        }
    );
    assert_eq!(
        sut.run,
        RunSettings {
            wait: WaitSetting::Auto,
            hybrid_spin_us: 50,
            record_every: 1,
            trace: true,
            tick_timeout_ms: 500.0,
            failsafe: Failsafe::Land,
            leader_loss: LeaderLoss::Hold,
            telemetry_every: 50,
            rate_hz: None,
            overrun: Overrun::Skip,
            mcap: true,
            mcap_every: 1,
        }
    );

    // Sec. 4.1 table (model doc section 2).
    let expected: [FollowerRow; 4] = [
        ("F1", [0.5, 0.5, 0.0], 0.2, [3.5, 3.5, 2.0], [1.0, 1.0, 0.5]),
        (
            "F2",
            [-0.5, 0.5, 0.0],
            0.1,
            [-3.0, 3.0, 2.0],
            [-1.0, 1.0, 1.0],
        ),
        (
            "F3",
            [-0.5, -0.5, 0.0],
            -0.1,
            [-3.5, -3.5, 1.5],
            [-1.0, -1.0, 0.5],
        ),
        (
            "F4",
            [0.5, -0.5, 0.0],
            -0.2,
            [4.0, -4.0, 2.5],
            [1.0, -1.0, 1.0],
        ),
    ];
    assert_eq!(sut.followers.len(), 4);
    for (f, (name, p0, yaw0, delta0, delta_inf)) in sut.followers.iter().zip(expected) {
        assert_eq!(f.name, name);
        assert_eq!(f.p0, p0);
        assert_eq!(f.yaw0, yaw0);
        assert_eq!(f.delta0, delta0);
        assert_eq!(f.delta_inf, delta_inf);
        assert_eq!(f.position, position);
    }
    // leader -> F1, leader -> F2, F1 -> F3, F2 -> F4.
    let graph: Vec<Vec<Neighbour>> = sut.neighbour_lists();
    assert_eq!(
        graph,
        vec![
            vec![Neighbour::Leader],
            vec![Neighbour::Leader],
            vec![Neighbour::Follower(0)],
            vec![Neighbour::Follower(1)]
        ]
    );
}

#[test]
fn paper_toml_equals_the_defaults_works() {
    // Every table of paper.toml restates the default: a file with only [scenario] and the
    // followers is the same scenario.
    let sut = paper();
    let text = std::fs::read_to_string(topologies_dir().join("paper.toml")).unwrap();
    let start = text.find("[leader]").unwrap();
    let end = text.find("# Followers").unwrap();
    let short = format!("{}{}", &text[..start], &text[end..]);
    let minimal = Scenario::from_toml_str(&short, &sut.path).unwrap();
    assert_eq!(minimal, sut);
}

#[test]
fn paper_fixed_time_differs_only_in_protocol_works() {
    let sut = Scenario::load(topologies_dir().join("paper-fixed-time.toml")).unwrap();
    let paper = paper();
    assert_eq!(sut.name, "paper-fixed-time");
    assert_eq!(sut.protocol, Protocol::FixedTime);
    assert_eq!(sut.controller.protocol, Protocol::FixedTime);
    let same = Scenario {
        path: paper.path.clone(),
        name: paper.name.clone(),
        protocol: paper.protocol,
        controller: paper.controller,
        ..sut
    };
    assert_eq!(same, paper);
}

#[test]
fn paper_graph_queries_works() {
    let sut = paper();
    assert_eq!(
        (0..4).map(|i| sut.in_degree(i)).collect::<Vec<_>>(),
        [1, 1, 1, 1]
    );
    assert_eq!(sut.leader_out_neighbours(), [0, 1]);
    assert_eq!(sut.out_neighbours(0), [2]);
    assert_eq!(sut.out_neighbours(1), [3]);
    assert!(sut.out_neighbours(2).is_empty());
    assert_eq!(sut.depths(), [Some(1), Some(1), Some(2), Some(2)]);
    assert_eq!(sut.follower_index("F3"), Some(2));
    assert_eq!(sut.follower_index("leader"), None);
    assert_eq!(sut.vehicle_name(Neighbour::Follower(3)), "F4");
    let summary = sut.graph_summary();
    assert!(summary.contains("leader -> F1,F2"), "{summary}");
    assert!(summary.contains("0.358"), "{summary}");
    let f3 = summary
        .lines()
        .find(|l| l.trim_start().starts_with("F3"))
        .unwrap();
    let cols: Vec<&str> = f3.split_whitespace().collect();
    assert_eq!(
        cols,
        ["F3", "1", "2", "F1", "-", "0.35", "0.358"],
        "{summary}"
    );
}
