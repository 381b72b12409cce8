use std::path::{Path, PathBuf};

use ptswarm_scenario::{LoadError, Scenario};

/// The path every in-memory fixture claims to come from (checked in every message).
pub const FILE: &str = "fixtures/bad.toml";

/// A small valid scenario: two followers, leader -> F1 -> F2.
pub const BASE: &str = r#"[scenario]
name = "t"
duration = 1.0

[[follower]]
name = "F1"
p0 = [0.5, 0.5, 0.0]
delta0 = [3.5, 3.5, 2.0]
delta_inf = [1.0, 1.0, 0.5]
neighbours = ["leader"]

[[follower]]
name = "F2"
p0 = [-0.5, 0.5, 0.0]
delta0 = [-3.0, 3.0, 2.0]
delta_inf = [-1.0, 1.0, 1.0]
neighbours = ["F1"]
"#;

/// The repository's `topologies/` folder.
pub fn topologies_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../topologies")
}

/// `text` with each `(from, to)` replaced once; panics if `from` is not there.
pub fn edit(text: &str, edits: &[(&str, &str)]) -> String {
    let mut s = text.to_string();
    for (from, to) in edits {
        assert!(s.contains(from), "fixture does not contain {from:?}");
        s = s.replacen(from, to, 1);
    }
    s
}

/// 1-based line of the first line of `text` containing `needle`.
pub fn line_of(text: &str, needle: &str) -> usize {
    text.lines()
        .position(|l| l.contains(needle))
        .unwrap_or_else(|| panic!("no line contains {needle:?}"))
        + 1
}

pub fn load(text: &str) -> Result<Scenario, LoadError> {
    Scenario::from_toml_str(text, Path::new(FILE))
}

/// Load `text`, expect a refusal, and check that its message names the file, the line of the
/// first line containing `at`, the field `field`, and contains `says`. Returns the message.
pub fn refused(text: &str, at: &str, field: &str, says: &str) -> String {
    let err = match load(text) {
        Ok(_) => panic!("expected a refusal for field {field}, the file loaded:\n{text}"),
        Err(e) => e,
    };
    let msg = err.to_string();
    let line = line_of(text, at);
    assert!(
        msg.starts_with(&format!("{FILE}:{line}:")),
        "message does not point at {FILE}:{line}: {msg}"
    );
    assert!(
        msg.contains(&format!(" {field}: ")),
        "message does not name field {field}: {msg}"
    );
    assert!(msg.contains(says), "message does not say {says:?}: {msg}");
    assert_eq!(err.line(), Some(line));
    assert_eq!(err.field(), Some(field));
    assert_eq!(err.exit_code(), 2);
    msg
}
