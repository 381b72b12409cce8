//! Dropped samples of every process of a run, reported in `summary.json` as `dropped_samples`.
//!
//! Every receiver counts the samples it drops ([`DropCounters`]: another run's, stale or future
//! ticks, non-finite values, an unknown layout, the wrong claimed sender, a forged sample from
//! an untrusted publisher). The plant writes its own
//! counts into `summary.json` when the run ends. The leader and each follower outlive that
//! moment (they exit on the plant's END message), so each writes its cumulative counts to
//! `<dir>/drops-<process>.json` as it exits ([`write_process_drops`]), whatever ends it, and
//! `ptswarm launch`, once every child has exited, folds those files into `summary.json`
//! ([`merge_process_drops`]) and removes them. A process that left no file (killed by SIGKILL,
//! or a hand-started swarm without `--drops-dir`) is listed under `unreported`:
//!
//! ```json
//! "dropped_samples": {
//!   "total":      { "foreign_run": 12, "stale_tick": 40, "future_tick": 3, "non_finite": 9,
//!                   "bad_layout": 9, "wrong_sender": 9, "untrusted_publisher": 2 },
//!   "by_process": { "plant": { ... }, "leader": { ... }, "F1": { ... }, ... },
//!   "unreported": []
//! }
//! ```
//!
//! `total` is the sum over `by_process`; every counter object has the seven keys of
//! [`CATEGORIES`]:
//!
//! | key | the sample |
//! |---|---|
//! | `foreign_run` | carries another run's `run_tag` |
//! | `stale_tick` | is older than the tick being collected, or was superseded |
//! | `future_tick` | is beyond the receiver's tick window (a state or clock more than a tick ahead without a re-synchronisation, a share more than a tick ahead, a command of a later tick, anything past the run's last tick) |
//! | `non_finite` | has a NaN or infinite field |
//! | `bad_layout` | has an unknown `layout_version`, or is no payload of the channel |
//! | `wrong_sender` | claims (its `vehicle` / `sender` field) another origin than the channel's writer |
//! | `untrusted_publisher` | is valid in every field, tick included, but the link proves it does not come from the channel's writer: a forged sample (see `ptswarm_transport::check`) |

use std::path::{Path, PathBuf};

use ptswarm_transport::DropCounters;
use serde_json::{json, Map, Value};

use crate::RunError;

/// The keys of a counter object, in [`DropCounters`] field order.
pub const CATEGORIES: [&str; 7] = [
    "foreign_run",
    "stale_tick",
    "future_tick",
    "non_finite",
    "bad_layout",
    "wrong_sender",
    "untrusted_publisher",
];

/// The counter object of `d`.
pub fn counters_json(d: &DropCounters) -> Value {
    json!({
        "foreign_run": d.foreign_run,
        "stale_tick": d.stale_tick,
        "future_tick": d.future_tick,
        "non_finite": d.non_finite,
        "bad_layout": d.bad_layout,
        "wrong_sender": d.wrong_sender,
        "untrusted_publisher": d.untrusted_publisher,
    })
}

/// The counters of a counter object; missing or non-numeric keys count 0.
pub fn counters_from_json(v: &Value) -> DropCounters {
    let get = |k: &str| v.get(k).and_then(Value::as_u64).unwrap_or(0);
    DropCounters {
        foreign_run: get("foreign_run"),
        stale_tick: get("stale_tick"),
        future_tick: get("future_tick"),
        non_finite: get("non_finite"),
        bad_layout: get("bad_layout"),
        wrong_sender: get("wrong_sender"),
        untrusted_publisher: get("untrusted_publisher"),
    }
}

fn add(a: &mut DropCounters, b: &DropCounters) {
    a.foreign_run += b.foreign_run;
    a.stale_tick += b.stale_tick;
    a.future_tick += b.future_tick;
    a.non_finite += b.non_finite;
    a.bad_layout += b.bad_layout;
    a.wrong_sender += b.wrong_sender;
    a.untrusted_publisher += b.untrusted_publisher;
}

/// The `dropped_samples` object: `total`, `by_process` (in the order given) and `unreported`.
pub fn dropped_samples(by_process: &[(String, DropCounters)], unreported: &[String]) -> Value {
    let mut total = DropCounters::default();
    let mut each = Map::new();
    for (name, d) in by_process {
        add(&mut total, d);
        each.insert(name.clone(), counters_json(d));
    }
    json!({
        "total": counters_json(&total),
        "by_process": each,
        "unreported": unreported,
    })
}

/// `<dir>/drops-<process>.json`.
pub fn drops_file(dir: &Path, process: &str) -> PathBuf {
    dir.join(format!("drops-{process}.json"))
}

/// Writes the cumulative counts of `process` to `<dir>/drops-<process>.json`.
pub fn write_process_drops(dir: &Path, process: &str, d: &DropCounters) -> Result<(), RunError> {
    std::fs::create_dir_all(dir)
        .map_err(|e| RunError::Io(format!("cannot create {}: {e}", dir.display())))?;
    let path = drops_file(dir, process);
    let value =
        json!({ "process": process, "pid": std::process::id(), "dropped": counters_json(d) });
    crate::output::write_json(&path, &value)
}

/// Folds the drop files of `processes` found in `out` into `out/summary.json`: keeps the
/// counts already there (the plant's), adds each process's, lists the processes without a
/// file as `unreported`, rewrites the summary and removes the files it read. Returns the new
/// `dropped_samples` object.
pub fn merge_process_drops(out: &Path, processes: &[String]) -> Result<Value, RunError> {
    let path = out.join("summary.json");
    let text = std::fs::read_to_string(&path)
        .map_err(|e| RunError::Io(format!("cannot read {}: {e}", path.display())))?;
    let mut summary: Value = serde_json::from_str(&text)
        .map_err(|e| RunError::Io(format!("{}: not JSON: {e}", path.display())))?;
    let old = summary
        .get("dropped_samples")
        .cloned()
        .unwrap_or(Value::Null);
    let mut by_process: Vec<(String, DropCounters)> = old
        .get("by_process")
        .and_then(Value::as_object)
        .map(|m| {
            m.iter()
                .map(|(k, v)| (k.clone(), counters_from_json(v)))
                .collect()
        })
        .unwrap_or_default();
    let mut unreported: Vec<String> = Vec::new();
    let mut read = Vec::new();
    for p in processes {
        let file = drops_file(out, p);
        let counts = std::fs::read_to_string(&file)
            .ok()
            .and_then(|t| serde_json::from_str::<Value>(&t).ok())
            .map(|v| counters_from_json(&v["dropped"]));
        match counts {
            Some(d) => {
                by_process.retain(|(name, _)| name != p);
                by_process.push((p.clone(), d));
                read.push(file);
            }
            None => unreported.push(p.clone()),
        }
    }
    let merged = dropped_samples(&by_process, &unreported);
    if let Value::Object(m) = &mut summary {
        m.insert("dropped_samples".into(), merged.clone());
    }
    crate::output::write_json(&path, &summary)?;
    for file in read {
        let _ = std::fs::remove_file(file);
    }
    Ok(merged)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn counts(k: u64) -> DropCounters {
        DropCounters {
            foreign_run: k,
            stale_tick: 2 * k,
            future_tick: 3 * k,
            non_finite: 4 * k,
            bad_layout: 5 * k,
            wrong_sender: 6 * k,
            untrusted_publisher: 7 * k,
        }
    }

    #[test]
    fn dropped_samples_totals_every_process_works() {
        let sut = dropped_samples(
            &[("plant".into(), counts(1)), ("F1".into(), counts(10))],
            &["F2".into()],
        );
        assert_eq!(sut["total"], counters_json(&counts(11)));
        assert_eq!(sut["by_process"]["F1"]["wrong_sender"], 60);
        assert_eq!(sut["by_process"]["F1"]["untrusted_publisher"], 70);
        assert_eq!(sut["unreported"], json!(["F2"]));
        for c in CATEGORIES {
            assert!(sut["total"][c].is_u64(), "{c}");
        }
        assert_eq!(counters_from_json(&counters_json(&counts(7))), counts(7));
    }

    #[test]
    fn merge_process_drops_folds_files_into_the_summary_works() {
        let dir = std::env::temp_dir().join(format!("ptswarm-drops-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let plant = dropped_samples(&[("plant".into(), counts(1))], &[]);
        let summary = json!({ "ticks": 5, "dropped_samples": plant });
        crate::output::write_json(&dir.join("summary.json"), &summary).unwrap();
        write_process_drops(&dir, "leader", &counts(2)).unwrap();
        write_process_drops(&dir, "F1", &counts(3)).unwrap();

        let names = ["leader", "F1", "F2"].map(String::from);
        let sut = merge_process_drops(&dir, &names).unwrap();
        assert_eq!(sut["total"], counters_json(&counts(6)));
        assert_eq!(sut["unreported"], json!(["F2"]));
        let text = std::fs::read_to_string(dir.join("summary.json")).unwrap();
        let written: Value = serde_json::from_str(&text).unwrap();
        assert_eq!(written["dropped_samples"], sut);
        assert_eq!(written["ticks"], 5);
        assert!(!drops_file(&dir, "F1").exists() && !drops_file(&dir, "leader").exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
