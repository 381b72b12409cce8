//! Bad scenario files (`ptswarm check`, `ptswarm launch`): each is refused with exit code 2 and
//! one message naming the file, the line and the field; a refused launch starts nothing.

use std::path::{Path, PathBuf};

use crate::support::{assert_clean, ptswarm, serial, topology, unique_run_id, RunDir};

/// One bad file: `paper.toml` with `from` replaced by `to`; the message must name the line of
/// the edited file that contains `at` (or, with `in_header`, the header of that line's table:
/// a missing field has no line of its own), the field `field` and say `says`.
struct Bad {
    name: &'static str,
    from: &'static str,
    to: &'static str,
    at: &'static str,
    in_header: bool,
    field: &'static str,
    says: &'static str,
}

const BAD: &[Bad] = &[
    Bad {
        name: "unknown-key",
        from: "dt = 0.001 ",
        to: "dtt = 0.001 ",
        at: "dtt = 0.001",
        in_header: false,
        field: "scenario.dtt",
        says: "unknown field `dtt`",
    },
    Bad {
        name: "wrong-type",
        from: "omega = 0.2 ",
        to: "omega = \"fast\" ",
        at: "omega = \"fast\"",
        in_header: false,
        field: "leader.omega",
        says: "expected f64",
    },
    Bad {
        name: "missing-field",
        from: "delta_inf = [-1.0, 1.0, 1.0]  # m",
        to: "# m",
        at: "name = \"F2\"",
        in_header: true,
        field: "follower[1]",
        says: "missing field `delta_inf`",
    },
    Bad {
        name: "non-finite",
        from: "radius_x = 8.0 ",
        to: "radius_x = nan ",
        at: "radius_x = nan",
        in_header: false,
        field: "leader.radius_x",
        says: "finite",
    },
    Bad {
        name: "out-of-range",
        from: "dt = 0.001 ",
        to: "dt = -0.001 ",
        at: "dt = -0.001",
        in_header: false,
        field: "scenario.dt",
        says: "got -0.001",
    },
    Bad {
        name: "duplicate-name",
        from: "name = \"F2\" ",
        to: "name = \"F1\" ",
        at: "name = \"F1\"                   # follower F2",
        in_header: false,
        field: "follower[1].name",
        says: "duplicate follower name \"F1\"",
    },
    Bad {
        name: "unknown-vehicle",
        from: "neighbours = [\"F2\"]  ",
        to: "neighbours = [\"F9\"]  ",
        at: "neighbours = [\"F9\"]",
        in_header: false,
        field: "follower[3].neighbours[0]",
        says: "unknown vehicle \"F9\"",
    },
    Bad {
        name: "unknown-host",
        from: "neighbours = [\"F2\"]  ",
        to: "host = \"z\"\nneighbours = [\"F2\"]  ",
        at: "host = \"z\"",
        in_header: false,
        field: "follower[3].host",
        says: "unknown host \"z\": the file has no [[host]] table",
    },
    Bad {
        name: "self-loop",
        from: "neighbours = [\"F1\"]  ",
        to: "neighbours = [\"F3\"]  ",
        at: "neighbours = [\"F3\"]",
        in_header: false,
        field: "follower[2].neighbours[0]",
        says: "self-loop",
    },
    Bad {
        name: "no-spanning-tree",
        from: "neighbours = [\"leader\"]       # b_2",
        to: "neighbours = [\"F4\"]           # b_2",
        at: "neighbours = [\"F4\"]           # b_2",
        in_header: false,
        field: "follower[1].neighbours",
        says: "no path from the leader reaches F2, F4",
    },
    Bad {
        name: "eq22-violated",
        from: "neighbours = [\"leader\"]       # b_1 = 1 (model doc section 2)",
        to: "neighbours = [\"leader\"]       # b_1 = 1 (model doc section 2)\nk = 0.5",
        at: "k = 0.5",
        in_header: false,
        field: "follower[0].k",
        says: "Eq. 22 requires k < (alpha - tau_max_eso)/(2 d vmax) = (4.5 - 0.92)/(2*1*5) = 0.358",
    },
];

/// Writes `bad` into `dir`; returns the file and the 1-based line of `bad.at` in it.
fn write(dir: &RunDir, bad: &Bad) -> (PathBuf, usize) {
    let text = std::fs::read_to_string(topology("paper.toml")).unwrap();
    assert!(text.contains(bad.from), "paper.toml has no {:?}", bad.from);
    let text = text.replacen(bad.from, bad.to, 1);
    let lines: Vec<&str> = text.lines().collect();
    let mut line = lines
        .iter()
        .position(|l| l.contains(bad.at))
        .unwrap_or_else(|| panic!("{}: no line with {:?}", bad.name, bad.at));
    if bad.in_header {
        line = (0..=line)
            .rev()
            .find(|&i| lines[i].starts_with('['))
            .unwrap();
    }
    let line = line + 1;
    let path = dir.join(&format!("{}.toml", bad.name));
    std::fs::write(&path, text).unwrap();
    (path, line)
}

/// Asserts a refusal of `path`: exit code 2, nothing on stdout, one line on stderr naming
/// `path:line:`, the field and the message.
fn assert_refused(out: &std::process::Output, path: &Path, line: usize, bad: &Bad) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{}: {stderr}", bad.name);
    assert!(
        out.stdout.is_empty(),
        "{}: stdout {:?}",
        bad.name,
        String::from_utf8_lossy(&out.stdout)
    );
    let expected = format!("error: {}:{line}:", path.display());
    assert!(
        stderr.starts_with(&expected),
        "{}: expected {expected:?}, got {stderr:?}",
        bad.name
    );
    assert!(
        stderr.contains(&format!(": {}: ", bad.field)),
        "{}: no field {:?} in {stderr:?}",
        bad.name,
        bad.field
    );
    assert!(
        stderr.contains(bad.says),
        "{}: {:?} not in {stderr:?}",
        bad.name,
        bad.says
    );
    assert_eq!(
        stderr.trim_end().lines().count(),
        1,
        "{}: {stderr:?}",
        bad.name
    );
    assert!(!stderr.contains("panicked"), "{}: {stderr}", bad.name);
}

/// Proves `ptswarm check` refuses each kind of bad input the issue lists (unknown key, wrong
/// type, missing field, non-finite and out-of-range numbers, duplicate and unknown names, a
/// self-loop, no spanning tree, Eq. 22 violated) with exit code 2 and `file:line:col: field:
/// message` on stderr; and accepts the unedited file.
#[test]
fn check_refuses_bad_files_with_file_line_and_field_works() {
    let dir = RunDir::new("check-bad");
    for bad in BAD {
        let (path, line) = write(&dir, bad);
        let out = ptswarm().arg("check").arg(&path).output().unwrap();
        assert_refused(&out, &path, line, bad);
    }
    let out = ptswarm()
        .arg("check")
        .arg(topology("paper.toml"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Proves `ptswarm check` on a missing file and on bytes that are not UTF-8 exits 2 with the
/// file name, without a panic.
#[test]
fn check_refuses_unreadable_files_works() {
    let dir = RunDir::new("check-io");
    let missing = dir.join("missing.toml");
    let out = ptswarm().arg("check").arg(&missing).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains(&format!("{}: cannot read scenario file", missing.display())),
        "{stderr}"
    );

    let binary = dir.join("binary.toml");
    std::fs::write(&binary, b"[scenario]\nname = \"\xff\xfe\"\n").unwrap();
    let out = ptswarm().arg("check").arg(&binary).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains(&format!("{}:2:", binary.display())) && stderr.contains("not valid UTF-8"),
        "{stderr}"
    );
}

/// Proves a refused `ptswarm launch` starts nothing: exit code 2 with the same message as
/// `check`, no output directory, and no iceoryx2 node or service of its run id.
#[test]
fn launch_refuses_a_bad_file_and_starts_nothing_works() {
    let _guard = serial();
    let dir = RunDir::new("launch-bad");
    let bad = BAD.iter().find(|b| b.name == "no-spanning-tree").unwrap();
    let (path, line) = write(&dir, bad);
    let run_id = unique_run_id("bad");
    let out_dir = dir.join("run");
    let out = ptswarm()
        .arg("launch")
        .arg(&path)
        .arg("--out")
        .arg(&out_dir)
        .args(["--run-id", &run_id, "--no-report", "--duration", "1"])
        .output()
        .unwrap();
    assert_refused(&out, &path, line, bad);
    assert_started_nothing(&out_dir, &run_id);
}

/// Proves `ptswarm launch` refuses a bad `--wait`, `--rate` or `--duration` itself, before it
/// starts a process: exit code 2, one line naming the option, no process started (no "plant
/// pid" line, no output directory, no node or service of its run id). Before, a bad `--wait`
/// (and until 2026-12-23 a bad `--duration`) started the whole swarm, every role printed the
/// error and the launcher exited 1.
#[test]
fn launch_refuses_a_bad_wait_rate_or_duration_and_starts_nothing_works() {
    let _guard = serial();
    let dir = RunDir::new("launch-bad-option");
    for (option, value) in [
        ("--wait", "bogus"),
        ("--wait", "hybrid:x"),
        ("--rate", "0"),
        ("--duration", "-1"),
        ("--duration", "0.0005"),
    ] {
        let run_id = unique_run_id("badopt");
        let out_dir = dir.join("run");
        let mut launch = ptswarm();
        launch
            .arg("launch")
            .arg(topology("paper.toml"))
            .arg("--out")
            .arg(&out_dir)
            .args(["--run-id", &run_id, "--no-report"])
            .arg(format!("{option}={value}"));
        if option != "--duration" {
            launch.args(["--duration", "1"]);
        }
        let out = launch.output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert_eq!(out.status.code(), Some(2), "{option} {value}: {stderr}");
        assert_eq!(stderr.lines().count(), 1, "{option} {value}: {stderr}");
        assert!(
            stderr.starts_with(&format!("error: {option} {value}")),
            "{stderr}"
        );
        assert!(!stdout.contains("plant pid"), "{option} {value}: {stdout}");
        assert_started_nothing(&out_dir, &run_id);
    }
}

/// Proves `launch` refuses an `--overrun` other than `skip` or `catch-up` (clap's check)
/// before it starts a process: exit code 2, the option and the values it takes named, no
/// output directory, no node or service of its run id.
#[test]
fn launch_refuses_a_bad_overrun_and_starts_nothing_works() {
    let _guard = serial();
    let dir = RunDir::new("launch-bad-overrun");
    let run_id = unique_run_id("badovr");
    let out_dir = dir.join("run");
    let out = ptswarm()
        .arg("launch")
        .arg(topology("paper.toml"))
        .arg("--out")
        .arg(&out_dir)
        .args(["--run-id", &run_id, "--no-report", "--rate", "1000"])
        .args(["--overrun", "burst"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("'burst'") && stderr.contains("--overrun"),
        "{stderr}"
    );
    assert!(stderr.contains("skip, catch-up"), "{stderr}");
    assert_started_nothing(&out_dir, &run_id);
}

/// Proves `ptswarm bench` refuses a `--paced-64-s` that is not a positive number of seconds
/// before it measures anything: exit code 2, the option named, no output directory. Before,
/// the bench's own check exited 1.
#[test]
fn bench_refuses_a_bad_paced_64_duration_and_writes_nothing_works() {
    let dir = RunDir::new("bench-bad-option");
    for value in ["-3", "0", "inf", "ten"] {
        let out_dir = dir.join("bench");
        let out = ptswarm()
            .args(["bench", "--quick", "--out"])
            .arg(&out_dir)
            .arg(format!("--paced-64-s={value}"))
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{value}: {stderr}");
        assert!(stderr.contains("--paced-64-s"), "{value}: {stderr}");
        assert!(
            !out_dir.exists(),
            "{value}: the refused bench wrote {out_dir:?}"
        );
    }
}

/// Asserts a refused launch of `run_id` left nothing: no output directory `out_dir`, no
/// resource of any backend (`ptswarm_transports::run_resources`).
fn assert_started_nothing(out_dir: &Path, run_id: &str) {
    assert!(
        !out_dir.exists(),
        "a refused launch created {}",
        out_dir.display()
    );
    assert_clean(run_id);
}
