use ptswarm_scenario::{generate, GraphKind, LoadError, Scenario, MAX_FOLLOWERS};

use crate::common::{edit, line_of, load, refused, BASE, FILE};

#[test]
fn base_fixture_loads_works() {
    let sut = load(BASE).unwrap();
    assert_eq!(sut.followers.len(), 2);
}

// --- what serde refuses: syntax, unknown keys, wrong types, missing fields -----------------

#[test]
fn syntax_error_names_line_and_table_works() {
    let text = edit(BASE, &[("duration = 1.0", "duration = = 1.0")]);
    let err = load(&text).unwrap_err();
    assert!(matches!(err, LoadError::Syntax { .. }), "{err:?}");
    refused(&text, "duration = =", "scenario", "TOML syntax error");
}

#[test]
fn unknown_key_is_refused_works() {
    let text = edit(BASE, &[("duration = 1.0", "duration = 1.0\nspeed = 3.0")]);
    let msg = refused(
        &text,
        "speed = 3.0",
        "scenario.speed",
        "unknown field `speed`",
    );
    assert!(msg.contains("expected one of"), "{msg}");
}

#[test]
fn unknown_key_in_embedded_params_is_refused_works() {
    let text = format!("{BASE}\n[position]\nk = 0.3\nkk = 0.3\n");
    refused(&text, "kk = 0.3", "position.kk", "unknown field `kk`");
}

#[test]
fn unknown_table_is_refused_works() {
    let text = format!("{BASE}\n[plnt]\nmass = 0.5\n");
    refused(&text, "[plnt]", "plnt", "unknown field `plnt`");
}

#[test]
fn unknown_follower_key_is_refused_works() {
    let text = edit(
        BASE,
        &[("neighbours = [\"F1\"]", "neighbours = [\"F1\"]\nyaw = 0.1")],
    );
    refused(&text, "yaw = 0.1", "follower[1].yaw", "unknown field `yaw`");
}

#[test]
fn wrong_type_is_refused_works() {
    let text = edit(BASE, &[("duration = 1.0", "duration = 1.0\ndt = \"fast\"")]);
    refused(
        &text,
        "dt = \"fast\"",
        "scenario.dt",
        "invalid type: string \"fast\"",
    );
}

#[test]
fn wrong_array_length_is_refused_works() {
    let text = edit(BASE, &[("p0 = [-0.5, 0.5, 0.0]", "p0 = [-0.5, 0.5]")]);
    refused(
        &text,
        "p0 = [-0.5, 0.5]",
        "follower[1].p0",
        "invalid length 2",
    );
}

#[test]
fn unknown_enum_variant_is_refused_works() {
    let text = edit(
        BASE,
        &[("duration = 1.0", "duration = 1.0\nprotocol = \"pid\"")],
    );
    refused(
        &text,
        "protocol = \"pid\"",
        "scenario.protocol",
        "unknown variant `pid`",
    );
}

#[test]
fn unknown_reading_is_refused_works() {
    let text = format!("{BASE}\n[readings]\np1 = \"literal\"\n");
    refused(
        &text,
        "p1 = \"literal\"",
        "readings.p1",
        "unknown variant `literal`",
    );
}

#[test]
fn missing_follower_field_is_refused_works() {
    let text = edit(BASE, &[("delta_inf = [-1.0, 1.0, 1.0]\n", "")]);
    let err = load(&text).unwrap_err();
    assert!(matches!(err, LoadError::Type { .. }), "{err:?}");
    // Points at the [[follower]] header of the second follower.
    let line = text
        .lines()
        .enumerate()
        .filter(|(_, l)| l.contains("[[follower]]"))
        .nth(1)
        .unwrap()
        .0
        + 1;
    let msg = err.to_string();
    assert!(msg.starts_with(&format!("{FILE}:{line}:")), "{msg}");
    assert!(
        msg.contains("follower[1]: missing field `delta_inf`"),
        "{msg}"
    );
}

#[test]
fn missing_scenario_table_is_refused_works() {
    let text = edit(BASE, &[("[scenario]\nname = \"t\"\nduration = 1.0\n", "")]);
    let err = load(&text).unwrap_err();
    let msg = err.to_string();
    assert!(msg.starts_with(&format!("{FILE}:1:")), "{msg}");
    assert!(msg.contains("missing field `scenario`"), "{msg}");
}

#[test]
fn missing_scenario_name_is_refused_works() {
    let text = edit(BASE, &[("name = \"t\"\n", "")]);
    refused(&text, "[scenario]", "scenario", "missing field `name`");
}

#[test]
fn non_utf8_file_is_refused_works() {
    let dir = std::env::temp_dir().join(format!("ptswarm-scenario-utf8-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bin.toml");
    let mut bytes = BASE.as_bytes().to_vec();
    bytes.extend_from_slice(b"\n# \xff\xfe\n");
    std::fs::write(&path, bytes).unwrap();
    let msg = Scenario::load(&path).unwrap_err().to_string();
    std::fs::remove_dir_all(&dir).unwrap();
    let line = BASE.lines().count() + 2;
    assert!(
        msg.starts_with(&format!("{}:{line}:", path.display())),
        "{msg}"
    );
    assert!(msg.contains("not valid UTF-8"), "{msg}");
}

#[test]
fn missing_file_is_refused_works() {
    let err = Scenario::load("no/such/scenario.toml").unwrap_err();
    assert!(matches!(err, LoadError::Io { .. }));
    let msg = err.to_string();
    assert!(
        msg.starts_with("no/such/scenario.toml: cannot read scenario file"),
        "{msg}"
    );
    assert_eq!(err.exit_code(), 2);
}

// --- numbers -------------------------------------------------------------------------------

#[test]
fn dt_out_of_range_is_refused_works() {
    let text = edit(BASE, &[("duration = 1.0", "duration = 1.0\ndt = 0.5")]);
    refused(&text, "dt = 0.5", "scenario.dt", "must be in (0, 0.1] s");
    let text = edit(BASE, &[("duration = 1.0", "duration = 1.0\ndt = 0.0")]);
    refused(&text, "dt = 0.0", "scenario.dt", "got 0");
}

#[test]
fn non_finite_number_is_refused_works() {
    let text = edit(BASE, &[("duration = 1.0", "duration = 1.0\ndt = nan")]);
    refused(
        &text,
        "dt = nan",
        "scenario.dt",
        "must be a finite number, got NaN",
    );
    let text = edit(BASE, &[("p0 = [-0.5, 0.5, 0.0]", "p0 = [-0.5, inf, 0.0]")]);
    refused(
        &text,
        "p0 = [-0.5, inf",
        "follower[1].p0[1]",
        "must be a finite number, got inf",
    );
}

#[test]
fn duration_not_positive_is_refused_works() {
    let text = edit(BASE, &[("duration = 1.0", "duration = -1.0")]);
    refused(
        &text,
        "duration = -1.0",
        "scenario.duration",
        "must be > 0 s",
    );
}

#[test]
fn duration_not_multiple_of_dt_is_refused_works() {
    let text = edit(BASE, &[("duration = 1.0", "duration = 1.0005")]);
    refused(
        &text,
        "duration = 1.0005",
        "scenario.duration",
        "whole number of steps",
    );
    // 0.3 / 0.1 is not exactly 3 in floating point: accepted within 1e-9.
    let ok = edit(BASE, &[("duration = 1.0", "duration = 0.3\ndt = 0.1")]);
    assert_eq!(load(&ok).unwrap().ticks(), 3);
}

#[test]
fn mass_not_positive_is_refused_works() {
    let text = format!("{BASE}\n[plant]\nmass = 0.0\n");
    refused(
        &text,
        "mass = 0.0",
        "plant.mass",
        "must be > 0 (a mass), got 0",
    );
}

#[test]
fn inertia_not_positive_is_refused_works() {
    let text = format!("{BASE}\n[plant]\ninertia = [0.02, -0.02, 0.03]\n");
    refused(
        &text,
        "inertia = ",
        "plant.inertia[1]",
        "must be > 0 (an inertia), got -0.02",
    );
}

#[test]
fn gain_not_positive_is_refused_works() {
    let text = format!("{BASE}\n[attitude]\nc1 = -4.0\n");
    refused(
        &text,
        "c1 = -4.0",
        "attitude.c1",
        "must be > 0 (a surface gain)",
    );
    let text = format!("{BASE}\n[eso]\ng2 = 0\n");
    refused(&text, "g2 = 0", "eso.g2", "must be > 0");
}

#[test]
fn exponent_gam_not_positive_is_refused_works() {
    let text = format!("{BASE}\n[position]\ngam = 0.0\n");
    refused(
        &text,
        "gam = 0.0",
        "position.gam",
        "must be > 0 (an exponent)",
    );
}

#[test]
fn eso_mu1_out_of_range_is_refused_works() {
    let text = format!("{BASE}\n[eso]\nmu1 = 1.5\n");
    refused(&text, "mu1 = 1.5", "eso.mu1", "0 < mu1 <= 1, got 1.5");
}

#[test]
fn fixed_time_exponents_out_of_range_is_refused_works() {
    let text = format!("{BASE}\n[fixed_time]\na = 1.2\n");
    refused(
        &text,
        "a = 1.2",
        "fixed_time.a",
        "0 < a < 1 < b, got a = 1.2, b = 1.2",
    );
    let text = format!("{BASE}\n[fixed_time]\nb = 0.9\n");
    refused(
        &text,
        "b = 0.9",
        "fixed_time.b",
        "0 < a < 1 < b, got a = 0.3, b = 0.9",
    );
}

#[test]
fn formation_exponent_below_one_is_refused_works() {
    let text = format!("{BASE}\n[formation]\nl = 0.5\n");
    refused(&text, "l = 0.5", "formation.l", "l >= 1");
}

#[test]
fn attitude_windows_out_of_order_is_refused_works() {
    let text = format!("{BASE}\n[attitude]\nt_as = 7.0\n");
    refused(
        &text,
        "t_as = 7.0",
        "attitude.t_as",
        "0 <= t_da < t_as < t_a",
    );
}

#[test]
fn record_every_zero_is_refused_works() {
    let text = format!("{BASE}\n[run]\nrecord_every = 0\n");
    refused(
        &text,
        "record_every = 0",
        "run.record_every",
        "must be >= 1",
    );
}

#[test]
fn mcap_every_zero_is_refused_works() {
    let text = format!("{BASE}\n[run]\nmcap_every = 0\n");
    refused(&text, "mcap_every = 0", "run.mcap_every", "must be >= 1");
}

#[test]
fn tick_timeout_not_positive_is_refused_works() {
    let text = format!("{BASE}\n[run]\ntick_timeout_ms = 0.0\n");
    refused(
        &text,
        "tick_timeout_ms = 0.0",
        "run.tick_timeout_ms",
        "must be > 0 (a timeout)",
    );
}

#[test]
fn rate_not_positive_is_refused_works() {
    let text = format!("{BASE}\n[run]\nrate_hz = -5.0\n");
    refused(&text, "rate_hz = -5.0", "run.rate_hz", "must be > 0");
}

#[test]
fn negative_run_integer_is_refused_works() {
    let text = format!("{BASE}\n[run]\nhybrid_spin_us = -1\n");
    refused(
        &text,
        "hybrid_spin_us = -1",
        "run.hybrid_spin_us",
        "invalid value",
    );
}

#[test]
fn k_override_not_positive_is_refused_works() {
    let text = edit(
        BASE,
        &[("neighbours = [\"F1\"]", "neighbours = [\"F1\"]\nk = -0.1")],
    );
    refused(&text, "k = -0.1", "follower[1].k", "must be > 0 (a gain)");
}

// --- Eq. 22 --------------------------------------------------------------------------------

#[test]
fn eq22_alpha_bounds_are_checked_works() {
    let text = format!("{BASE}\n[position]\nalpha = 5.5\n");
    refused(
        &text,
        "alpha = 5.5",
        "position.alpha",
        "Eq. 22 requires tau_max_eso < alpha < umax, got 0.92 < 5.5 < 5",
    );
    let text = format!("{BASE}\n[position]\ntau_max_eso = 4.6\n");
    // tau_max_eso has a line, but the rule is reported on alpha: defaulted, so at [position].
    refused(&text, "[position]", "position.alpha", "got 4.6 < 4.5 < 5");
}

#[test]
fn eq22_speed_bounds_are_checked_works() {
    let text = format!("{BASE}\n[position]\nm = 4.5\n");
    refused(
        &text,
        "m = 4.5",
        "position.m",
        "Eq. 22 requires m < vmax - z = 5 - 1 = 4, got m = 4.5",
    );
}

#[test]
fn eq22_k_for_in_degree_two_is_checked_works() {
    // F2 listens to the leader and F1: d = 2, bound 0.179; the inherited k = 0.35 fails at the
    // follower's header.
    let text = edit(
        BASE,
        &[("neighbours = [\"F1\"]", "neighbours = [\"leader\", \"F1\"]")],
    );
    let header = text.match_indices("[[follower]]").nth(1).unwrap().0;
    let line = text[..header].lines().count() + 1;
    let msg = load(&text).unwrap_err().to_string();
    assert!(msg.starts_with(&format!("{FILE}:{line}:")), "{msg}");
    assert!(
        msg.contains(
            "follower[1].k: Eq. 22 requires k < (alpha - tau_max_eso)/(2 d vmax) = \
             (4.5 - 0.92)/(2*2*5) = 0.179 for in-degree d = 2, got 0.35"
        ),
        "{msg}"
    );
    assert!(msg.contains("inherited from position.k"), "{msg}");
    // An explicit override that is too big points at its own line.
    let text = edit(
        &text,
        &[(
            "neighbours = [\"leader\", \"F1\"]",
            "neighbours = [\"leader\", \"F1\"]\nk = 0.2",
        )],
    );
    refused(
        &text,
        "k = 0.2",
        "follower[1].k",
        "= 0.179 for in-degree d = 2, got 0.2",
    );
    // A small enough one loads, and is applied to that follower only.
    let ok = edit(&text, &[("k = 0.2", "k = 0.17")]);
    let sut = load(&ok).unwrap();
    assert_eq!(sut.followers[1].position.k, 0.17);
    assert_eq!(sut.followers[0].position.k, 0.35);
    assert_eq!(sut.follower_controller(1).position.k, 0.17);
}

#[test]
fn eq22_does_not_apply_to_fixed_time_works() {
    let text = edit(
        BASE,
        &[
            (
                "duration = 1.0",
                "duration = 1.0\nprotocol = \"fixed-time\"",
            ),
            ("neighbours = [\"F1\"]", "neighbours = [\"leader\", \"F1\"]"),
        ],
    );
    let text = format!("{text}\n[position]\nalpha = 6.0\n");
    let sut = load(&text).unwrap();
    assert!(sut.graph_summary().contains("does not apply"));
}

// --- followers and the graph ---------------------------------------------------------------

#[test]
fn no_follower_is_refused_works() {
    let text = "[scenario]\nname = \"empty\"\n";
    let msg = load(text).unwrap_err().to_string();
    assert!(msg.starts_with(&format!("{FILE}:1:")), "{msg}");
    assert!(
        msg.contains("follower: at least one [[follower]] table is required"),
        "{msg}"
    );
}

#[test]
fn too_many_followers_is_refused_works() {
    let text = generate(GraphKind::Star, MAX_FOLLOWERS + 1, 0);
    let header = text
        .match_indices("[[follower]]")
        .nth(MAX_FOLLOWERS)
        .unwrap()
        .0;
    let line = text[..header].lines().count() + 1;
    let msg = load(&text).unwrap_err().to_string();
    assert!(msg.starts_with(&format!("{FILE}:{line}:")), "{msg}");
    assert!(
        msg.contains(
            "follower[128]: too many followers: the file has 129, the limit is MAX_FOLLOWERS = 128"
        ),
        "{msg}"
    );
    assert!(load(&generate(GraphKind::Star, MAX_FOLLOWERS, 0)).is_ok());
}

#[test]
fn duplicate_follower_name_is_refused_works() {
    let text = edit(BASE, &[("name = \"F2\"", "name = \"F1\"")]);
    let at = text.match_indices("name = \"F1\"").nth(1).unwrap().0;
    let line = text[..at].lines().count() + 1;
    let msg = load(&text).unwrap_err().to_string();
    assert!(msg.starts_with(&format!("{FILE}:{line}:")), "{msg}");
    assert!(
        msg.contains("follower[1].name: duplicate follower name \"F1\" (also follower[0])"),
        "{msg}"
    );
}

#[test]
fn follower_named_leader_is_refused_works() {
    let text = edit(BASE, &[("name = \"F2\"", "name = \"leader\"")]);
    refused(
        &text,
        "name = \"leader\"",
        "follower[1].name",
        "reserved for the virtual leader",
    );
}

#[test]
fn bad_follower_name_is_refused_works() {
    let text = edit(BASE, &[("name = \"F2\"", "name = \"F 2\"")]);
    refused(
        &text,
        "name = \"F 2\"",
        "follower[1].name",
        "ASCII letters, digits",
    );
}

#[test]
fn unknown_neighbour_is_refused_works() {
    let text = edit(
        BASE,
        &[("neighbours = [\"F1\"]", "neighbours = [\"F1\", \"F9\"]")],
    );
    refused(
        &text,
        "\"F9\"",
        "follower[1].neighbours[1]",
        "unknown vehicle \"F9\" (known: leader, F1, F2)",
    );
}

#[test]
fn self_loop_is_refused_works() {
    let text = edit(BASE, &[("neighbours = [\"F1\"]", "neighbours = [\"F2\"]")]);
    refused(
        &text,
        "neighbours = [\"F2\"]",
        "follower[1].neighbours[0]",
        "self-loop: F2 lists itself",
    );
}

#[test]
fn duplicate_neighbour_is_refused_works() {
    let text = edit(
        BASE,
        &[("neighbours = [\"F1\"]", "neighbours = [\"F1\", \"F1\"]")],
    );
    refused(
        &text,
        "neighbours = [\"F1\", \"F1\"]",
        "follower[1].neighbours[1]",
        "duplicate neighbour \"F1\"",
    );
}

#[test]
fn empty_neighbour_list_is_refused_works() {
    let text = edit(BASE, &[("neighbours = [\"F1\"]", "neighbours = []")]);
    refused(
        &text,
        "neighbours = []",
        "follower[1].neighbours",
        "empty neighbour list",
    );
}

#[test]
fn graph_without_spanning_tree_is_refused_works() {
    // F2 and F3 listen only to each other: the leader reaches F1 alone.
    let text = format!(
        "{}\n[[follower]]\nname = \"F3\"\np0 = [-0.5, -0.5, 0.0]\ndelta0 = [-3.5, -3.5, 1.5]\n\
         delta_inf = [-1.0, -1.0, 0.5]\nneighbours = [\"F2\"]\n",
        edit(BASE, &[("neighbours = [\"F1\"]", "neighbours = [\"F3\"]")])
    );
    refused(
        &text,
        "neighbours = [\"F3\"]",
        "follower[1].neighbours",
        "no directed spanning tree rooted at the leader (Assumption 1): no path from the leader reaches F2, F3",
    );
}

#[test]
fn formation_slot_collision_is_refused_works() {
    let text = edit(
        BASE,
        &[(
            "delta_inf = [-1.0, 1.0, 1.0]",
            "delta_inf = [0.8, 1.0, 0.6]",
        )],
    );
    refused(
        &text,
        "delta_inf = [0.8",
        "follower[1].delta_inf",
        "formation slots (delta_inf) of F2 and F1 (follower[0]) are 0.2236 m apart, closer than the 0.5 m minimum",
    );
}

#[test]
fn initial_position_collision_is_refused_works() {
    let text = edit(BASE, &[("p0 = [-0.5, 0.5, 0.0]", "p0 = [0.5, 0.5, 0.2]")]);
    refused(
        &text,
        "p0 = [0.5, 0.5, 0.2]",
        "follower[1].p0",
        "initial positions (p0) of F2 and F1",
    );
}

#[test]
fn earliest_error_is_reported_works() {
    // Two independent mistakes: the one higher up in the file is reported.
    let text = format!("{BASE}\n[plant]\nmass = -1.0\n");
    let text = edit(&text, &[("duration = 1.0", "duration = 1.0\ndt = 0.5")]);
    let msg = load(&text).unwrap_err().to_string();
    assert!(
        msg.starts_with(&format!("{FILE}:{}:", line_of(&text, "dt = 0.5"))),
        "{msg}"
    );
}

#[test]
fn inline_and_dotted_fields_are_located_works() {
    let text = format!("plant = {{ mass = -1.0 }}\n{BASE}");
    let msg = load(&text).unwrap_err().to_string();
    assert!(
        msg.starts_with(&format!("{FILE}:1:18: plant.mass: must be > 0")),
        "{msg}"
    );
    let text = format!("{BASE}\n[attitude]\nc1 = 4.0\n\n[run]\nwait = \"spin\"\n");
    let text = edit(&text, &[("[run]\n", "[run]\nfailsafe = \"hover\"\n")]);
    assert!(load(&text).is_ok());
    let text = edit(
        BASE,
        &[(
            "duration = 1.0",
            "duration = 1.0\n\n[position]\numax = 5.0\neso.g1 = -2.0",
        )],
    );
    refused(
        &text,
        "eso.g1 = -2.0",
        "position.eso",
        "unknown field `eso`",
    );
}

#[test]
fn failsafe_spellings_and_default_works() {
    use ptswarm_scenario::Failsafe;
    assert_eq!(load(BASE).unwrap().run.failsafe, Failsafe::Land);
    for (word, want) in [
        ("land", Failsafe::Land),
        ("position-hold", Failsafe::PositionHold),
        ("hold", Failsafe::Hold),
        ("cut", Failsafe::Cut),
        ("hover", Failsafe::Hover),
    ] {
        let text = format!("{BASE}\n[run]\nfailsafe = \"{word}\"\n");
        assert_eq!(load(&text).unwrap().run.failsafe, want, "{word}");
    }
    let text = format!("{BASE}\n[run]\nfailsafe = \"parachute\"\n");
    refused(
        &text,
        "failsafe = \"parachute\"",
        "run.failsafe",
        "unknown variant `parachute`",
    );
}

#[test]
fn overrun_spellings_and_default_works() {
    use ptswarm_scenario::Overrun;
    assert_eq!(load(BASE).unwrap().run.overrun, Overrun::Skip);
    for want in Overrun::ALL {
        let text = format!("{BASE}\n[run]\noverrun = \"{}\"\n", want.as_str());
        assert_eq!(load(&text).unwrap().run.overrun, want, "{}", want.as_str());
        assert_eq!(Overrun::from_name(want.as_str()), Some(want));
    }
    assert_eq!(Overrun::from_name("burst"), None);
    let text = format!("{BASE}\n[run]\noverrun = \"burst\"\n");
    refused(
        &text,
        "overrun = \"burst\"",
        "run.overrun",
        "unknown variant `burst`",
    );
}

#[test]
fn failsafe_as_str_is_the_file_spelling_works() {
    use ptswarm_scenario::Failsafe;
    for f in [
        Failsafe::Land,
        Failsafe::PositionHold,
        Failsafe::Hold,
        Failsafe::Cut,
        Failsafe::Hover,
    ] {
        let text = format!("{BASE}\n[run]\nfailsafe = \"{}\"\n", f.as_str());
        assert_eq!(load(&text).unwrap().run.failsafe, f);
    }
}
