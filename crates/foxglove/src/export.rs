//! [`export_run`]: `trace.mcap` from a finished run directory (`trace.bin` + `summary.json`).

use std::path::{Path, PathBuf};

use ptswarm_scenario::Scenario;

use crate::description::RunDescription;
use crate::error::ExportError;
use crate::recorder::{McapOptions, McapRecorder, Verdict};

/// The file name of a run's recording.
pub const MCAP_FILE: &str = "trace.mcap";

/// Writes `<run_dir>/trace.mcap` from `<run_dir>/trace.bin`, with the claims verdicts of
/// `<run_dir>/summary.json` when present, and the communication graph of `scenario` when
/// given (a trace does not hold the graph: without it, `/scene` has no edges).
///
/// Ticks are recorded as the live recorder would: those of `trace.bin` with
/// `tick % options.every == 0`, faults in file order before the first tick after them.
pub fn export_run(
    run_dir: &Path,
    scenario: Option<&Scenario>,
    options: McapOptions,
) -> Result<PathBuf, ExportError> {
    export_run_to(run_dir, &run_dir.join(MCAP_FILE), scenario, options)
}

/// [`export_run`] to another file.
pub fn export_run_to(
    run_dir: &Path,
    out: &Path,
    scenario: Option<&Scenario>,
    options: McapOptions,
) -> Result<PathBuf, ExportError> {
    let trace = ptswarm_trace::read_all(run_dir.join("trace.bin")).map_err(|source| {
        ExportError::Trace {
            dir: run_dir.to_path_buf(),
            source,
        }
    })?;
    if let Some(s) = scenario {
        if s.followers.len() != trace.header.followers.len() {
            return Err(ExportError::FollowerCount {
                run: trace.header.followers.len(),
                scenario: s.followers.len(),
            });
        }
    }
    let verdicts = read_verdicts(&run_dir.join("summary.json"))?;
    let desc = RunDescription::from_header(&trace.header, scenario);
    let mut rec = McapRecorder::create(out, &desc, options)?;
    let mut faults = trace.faults.iter().peekable();
    for tick in &trace.ticks {
        while let Some(f) = faults.next_if(|f| f.tick <= tick.tick) {
            rec.fault(f);
        }
        rec.observe(tick);
    }
    for f in faults {
        rec.fault(f);
    }
    let ticks = trace
        .end
        .as_ref()
        .map(|e| e.ticks)
        .or_else(|| trace.ticks.last().map(|t| t.tick + 1))
        .unwrap_or(0);
    Ok(rec.finish(ticks, &verdicts)?)
}

/// The `claims` of a `summary.json`; none when the file does not exist.
pub fn read_verdicts(path: &Path) -> Result<Vec<Verdict>, ExportError> {
    let err = |message: String| ExportError::Summary {
        path: path.to_path_buf(),
        message,
    };
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(err(e.to_string())),
    };
    let json: serde_json::Value = serde_json::from_str(&text).map_err(|e| err(e.to_string()))?;
    let Some(claims) = json.get("claims").and_then(|c| c.as_array()) else {
        return Ok(Vec::new());
    };
    claims
        .iter()
        .map(|c| {
            let s = |k: &str| {
                c.get(k)
                    .and_then(|v| v.as_str())
                    .map(str::to_string)
                    .ok_or_else(|| err(format!("claims: an entry without a string `{k}`")))
            };
            Ok(Verdict {
                id: s("id")?,
                claim: s("claim")?,
                figure: s("figure")?,
                holds: c
                    .get("holds")
                    .and_then(|v| v.as_bool())
                    .ok_or_else(|| err("claims: an entry without a boolean `holds`".into()))?,
            })
        })
        .collect()
}
