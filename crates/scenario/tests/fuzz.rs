use proptest::prelude::*;
use ptswarm_scenario::{LoadError, Scenario};

use crate::common::topologies_dir;

fn paper_text() -> &'static str {
    static TEXT: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    TEXT.get_or_init(|| std::fs::read_to_string(topologies_dir().join("paper.toml")).unwrap())
}

/// Every refusal names the file and (but for I/O) a line within the text.
fn check(text: &str) -> Result<(), TestCaseError> {
    match Scenario::from_toml_str(text, "fuzz.toml".as_ref()) {
        Ok(_) => {}
        Err(e) => {
            let msg = e.to_string();
            prop_assert!(msg.starts_with("fuzz.toml:"), "{}", msg);
            prop_assert!(!matches!(e, LoadError::Io { .. }), "unexpected I/O error");
            let line = e.line().unwrap();
            prop_assert!(
                line >= 1 && line <= text.lines().count().max(1) + 1,
                "{} {}",
                line,
                msg
            );
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn loader_arbitrary_string_never_panics_works(text in ".{0,400}") {
        check(&text)?;
    }

    #[test]
    fn loader_toml_like_string_never_panics_works(
        text in r#"(\[\[?(scenario|follower|run|position)\]\]?\n|[a-z_0-9]{1,8} = ("[A-Za-z0-9]{0,4}"|-?[0-9.e]{1,6}|\[[0-9., "F]{0,12}\]|nan|inf)\n){0,12}"#
    ) {
        check(&text)?;
    }

    #[test]
    fn loader_mutated_paper_never_panics_works(
        edits in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>(), 0u8..3), 1..6)
    ) {
        let mut bytes = paper_text().as_bytes().to_vec();
        for (at, byte, op) in edits {
            let i = at.index(bytes.len());
            match op {
                0 => bytes[i] = byte,
                1 => bytes.insert(i, byte),
                _ => { bytes.remove(i); }
            }
        }
        let text = String::from_utf8_lossy(&bytes);
        check(&text)?;
    }

    #[test]
    fn loader_mutated_numbers_never_panics_works(
        at in any::<prop::sample::Index>(),
        value in prop_oneof![
            Just("0".to_string()), Just("-1.0".to_string()), Just("nan".to_string()),
            Just("1e308".to_string()), Just("\"x\"".to_string()), Just("[]".to_string()),
            any::<f64>().prop_map(|x| format!("{x:?}")), any::<i64>().prop_map(|x| x.to_string()),
        ]
    ) {
        // Replace the value of one `key = value` line of paper.toml.
        let text = paper_text();
        let lines: Vec<&str> = text.lines().collect();
        let kv: Vec<usize> =
            (0..lines.len()).filter(|&i| lines[i].contains(" = ") && !lines[i].starts_with('#')).collect();
        let i = kv[at.index(kv.len())];
        let key = lines[i].split(" = ").next().unwrap();
        let mut out: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
        out[i] = format!("{key} = {value}");
        check(&out.join("\n"))?;
    }
}
