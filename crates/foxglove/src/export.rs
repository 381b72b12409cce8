//! [`export_run`]: `trace.mcap` from a finished run directory (`trace.bin` + `summary.json`).

use std::path::{Path, PathBuf};

use ptswarm_scenario::Scenario;
use ptswarm_trace::record::Frame;
use ptswarm_trace::TraceReader;

use crate::description::RunDescription;
use crate::error::ExportError;
use crate::recorder::{McapOptions, McapRecorder, Verdict};

/// The file name of a run's recording.
pub const MCAP_FILE: &str = "trace.mcap";

/// Writes `<run_dir>/trace.mcap` from `<run_dir>/trace.bin`, with the claims verdicts of
/// `<run_dir>/summary.json` when present, and the communication graph of `scenario` when
/// given (a trace does not hold the graph: without it, `/scene` has no edges).
///
/// See [`record_trace`] for what is recorded.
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
    let reader = open_trace(run_dir)?;
    if let Some(s) = scenario {
        if s.followers.len() != reader.header().followers.len() {
            return Err(ExportError::FollowerCount {
                run: reader.header().followers.len(),
                scenario: s.followers.len(),
            });
        }
    }
    let verdicts = read_verdicts(&run_dir.join("summary.json"))?;
    let desc = RunDescription::from_header(reader.header(), scenario);
    drop(reader);
    record_trace(run_dir, out, &desc, options, &verdicts)
}

/// Writes `out` from the trace file `<run_dir>/trace.bin` of a run described by `desc`, with
/// the claims `verdicts`: what [`McapRecorder`] fed with the run's ticks and faults as they
/// happened writes, byte for byte, when `trace.bin` holds every tick it records
/// (`options.every` a multiple of the trace's `record_every`).
///
/// The frames are read one at a time in file order (the order the plant recorded ticks and
/// faults in), so a run of any length is exported in constant memory. A trace whose writer was
/// killed is exported up to its last complete frame; the end of the run is then the tick after
/// its last recorded one.
///
/// This is how a run writes its own `trace.mcap`: after the last tick, from the `trace.bin` it
/// wrote while it ran (see the runtime's `RunOutputs`).
pub fn record_trace(
    run_dir: &Path,
    out: &Path,
    desc: &RunDescription,
    options: McapOptions,
    verdicts: &[Verdict],
) -> Result<PathBuf, ExportError> {
    let reader = open_trace(run_dir)?;
    let mut rec = McapRecorder::create(out, desc, options)?;
    let (mut end, mut last) = (None, None);
    for frame in reader {
        match frame.map_err(|source| ExportError::Trace {
            dir: run_dir.to_path_buf(),
            source,
        })? {
            Frame::Tick(t) => {
                rec.observe(&t);
                last = Some(t.tick);
            }
            Frame::Fault(f) => rec.fault(&f),
            Frame::End { ticks, .. } => end = Some(ticks),
            // The reader ends before a second header.
            Frame::Header(_) => {}
        }
    }
    let ticks = end.or(last.map(|t| t + 1)).unwrap_or(0);
    Ok(rec.finish(ticks, verdicts)?)
}

fn open_trace(run_dir: &Path) -> Result<TraceReader, ExportError> {
    TraceReader::open(run_dir.join("trace.bin")).map_err(|source| ExportError::Trace {
        dir: run_dir.to_path_buf(),
        source,
    })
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
