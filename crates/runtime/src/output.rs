//! What every run writes into its output directory, fed one tick at a time by `sim` or by the
//! plant process: `trace.bin`, `summary.json`, `trace.csv`, (multi-process) `latency.json`
//! and, unless `[run] mcap = false`, `trace.mcap` (the Foxglove recording). With
//! `[run] trace = false` only `summary.json` (and `latency.json`): the digest and the summary
//! cover every tick either way.

use std::path::{Path, PathBuf};

use ptswarm_eval::{Criteria, LatencyBuilder, RunSummary, SummaryBuilder, SummaryConfig};
use ptswarm_foxglove::{McapOptions, McapRecorder, RunDescription, Verdict, MCAP_FILE};
use ptswarm_scenario::Scenario;
use ptswarm_trace::record::{TickRecord, TraceHeader, TRACE_LAYOUT_VERSION};
use ptswarm_trace::{TraceDigest, TraceWriter};

use crate::faults::Fault;
use crate::RunError;

/// Identity of a run, as written into its header and summary.
#[derive(Debug, Clone)]
pub struct RunInfo {
    /// "sim" or "launch".
    pub mode: String,
    /// Run id (service namespace), "sim" for single-process runs.
    pub run_id: String,
}

/// The writers of one run directory.
pub struct RunOutputs {
    dir: PathBuf,
    /// `None` with `[run] trace = false`.
    writer: Option<TraceWriter>,
    digest: TraceDigest,
    summary: SummaryBuilder,
    latency: Option<LatencyBuilder>,
    record_every: u64,
    faults: Vec<serde_json::Value>,
    mcap: Option<McapRecorder>,
}

impl RunOutputs {
    /// Creates `dir` and starts `trace.bin`.
    pub fn create(scenario: &Scenario, dir: &Path, info: &RunInfo) -> Result<Self, RunError> {
        std::fs::create_dir_all(dir)
            .map_err(|e| RunError::Io(format!("cannot create {}: {e}", dir.display())))?;
        let followers: Vec<String> = scenario.followers.iter().map(|f| f.name.clone()).collect();
        let header = TraceHeader {
            layout_version: TRACE_LAYOUT_VERSION,
            scenario: scenario.name.clone(),
            mode: info.mode.clone(),
            protocol: scenario.protocol.as_str().to_string(),
            run_id: info.run_id.clone(),
            dt: scenario.dt,
            duration_s: scenario.duration,
            record_every: scenario.run.record_every,
            followers: followers.clone(),
        };
        let writer = if scenario.run.trace {
            Some(TraceWriter::create(dir.join("trace.bin"), &header)?)
        } else {
            None
        };
        let a = &scenario.controller.attitude;
        let p = &scenario.controller.position;
        let cfg = SummaryConfig {
            scenario: scenario.name.clone(),
            mode: info.mode.clone(),
            protocol: scenario.protocol.as_str().to_string(),
            dt: scenario.dt,
            duration_s: scenario.duration,
            followers: followers.clone(),
            criteria: Criteria {
                umax: p.umax,
                vmax: p.vmax,
                tau_max: a.tau_max,
                t_a: a.t_a,
                t_as: a.t_as,
                ..Criteria::default()
            },
        };
        let latency = (info.mode != "sim").then(|| {
            let latency = LatencyBuilder::new(followers);
            match &scenario.hosts {
                // Followers on another host stamp on its clock: latency.json estimates the
                // offset and says which hops crossed hosts.
                Some(h) => {
                    let name = |i: usize| h.hosts[i].name.clone();
                    let of_followers: Vec<String> = h.followers.iter().map(|&i| name(i)).collect();
                    latency.with_hosts(&name(h.plant), &of_followers)
                }
                None => latency,
            }
        });
        let mcap = match scenario.run.mcap {
            true => Some(McapRecorder::create(
                dir.join(MCAP_FILE),
                &RunDescription::from_scenario(scenario, &info.mode, &info.run_id),
                McapOptions {
                    every: scenario.run.mcap_every,
                    ..McapOptions::default()
                },
            )?),
            false => None,
        };
        Ok(Self {
            dir: dir.to_path_buf(),
            writer,
            digest: TraceDigest::new(),
            summary: SummaryBuilder::new(cfg),
            latency,
            record_every: scenario.run.record_every.max(1),
            faults: Vec::new(),
            mcap,
        })
    }

    /// The run directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Feeds one integrated tick: digest and summary always, the trace file every
    /// `record_every` ticks.
    pub fn observe(&mut self, record: &TickRecord) -> Result<(), RunError> {
        self.digest.update(record);
        self.summary.observe(record);
        if let Some(l) = self.latency.as_mut() {
            l.observe(record);
        }
        if let Some(w) = self.writer.as_mut() {
            if record.tick.is_multiple_of(self.record_every) {
                w.write_tick(record)?;
            }
        }
        if let Some(m) = self.mcap.as_mut() {
            m.observe(record);
        }
        Ok(())
    }

    /// Tick-start pacing figures (paced real-time runs).
    pub fn observe_pacing(
        &mut self,
        scheduled_ns: u64,
        actual_ns: u64,
        round_ns: u64,
        period_ns: u64,
    ) {
        if let Some(l) = self.latency.as_mut() {
            l.observe_pacing(scheduled_ns, actual_ns, round_ns, period_ns);
        }
    }

    /// Records a fault: its [`FaultRecord`](ptswarm_trace::record::FaultRecord) into the trace (written and flushed at once) and
    /// its entry into `summary.json`'s `faults`, in the order recorded.
    pub fn fault(&mut self, fault: &Fault, scenario: &Scenario) -> Result<(), RunError> {
        let record = fault.record(scenario);
        if let Some(w) = self.writer.as_mut() {
            w.write_fault(&record)?;
        }
        if let Some(m) = self.mcap.as_mut() {
            m.fault(&record);
        }
        self.faults.push(fault.summary_json(scenario));
        Ok(())
    }

    /// Records that the loss at `index` (in the order of [`fault`](Self::fault)), recorded as
    /// hung, was found dead: the `event` ([`Detected::FoundDead`](crate::faults::Detected))
    /// goes into the trace and the recording as it happens, and the loss's `summary.json`
    /// entry is replaced by `amended` (one loss, one entry).
    pub fn found_dead(
        &mut self,
        index: usize,
        amended: &Fault,
        event: &Fault,
        scenario: &Scenario,
    ) -> Result<(), RunError> {
        let record = event.record(scenario);
        if let Some(w) = self.writer.as_mut() {
            w.write_fault(&record)?;
        }
        if let Some(m) = self.mcap.as_mut() {
            m.fault(&record);
        }
        if let Some(entry) = self.faults.get_mut(index) {
            *entry = amended.summary_json(scenario);
        }
        Ok(())
    }

    /// Flushes the trace to the OS.
    pub fn flush(&mut self) -> Result<(), RunError> {
        if let Some(w) = self.writer.as_mut() {
            w.flush()?;
        }
        Ok(())
    }

    /// Ends the trace, writes `summary.json` (with `extra` merged in), `latency.json` and
    /// `trace.csv` (the trace files only with `[run] trace`), and closes `trace.mcap` with the
    /// claims verdicts; returns the summary.
    pub fn finish(self, ticks: u64, mut extra: serde_json::Value) -> Result<RunSummary, RunError> {
        let digest = self.digest.finish();
        let traced = self.writer.is_some();
        if let Some(w) = self.writer {
            w.finish(ticks, &digest)?;
        }
        if let serde_json::Value::Object(m) = &mut extra {
            m.entry("faults")
                .or_insert_with(|| serde_json::Value::Array(self.faults));
        }
        let summary = self.summary.finish(ticks, &digest, extra);
        let json = serde_json::to_value(&summary).map_err(|e| RunError::Io(e.to_string()))?;
        write_json(&self.dir.join("summary.json"), &json)?;
        if let Some(m) = self.mcap {
            let verdicts: Vec<Verdict> = summary
                .claims
                .iter()
                .map(|c| Verdict {
                    id: c.id.clone(),
                    claim: c.claim.clone(),
                    figure: c.figure.clone(),
                    holds: c.holds,
                })
                .collect();
            m.finish(ticks, &verdicts)?;
        }
        if let Some(l) = self.latency {
            let json = serde_json::to_value(l.finish()).map_err(|e| RunError::Io(e.to_string()))?;
            write_json(&self.dir.join("latency.json"), &json)?;
        }
        if traced {
            // Streamed: a long run's trace does not fit in memory (a 10-minute paced soak is
            // 600 000 ticks of ~1.8 KB).
            ptswarm_trace::trace_file_to_csv(
                self.dir.join("trace.bin"),
                self.dir.join("trace.csv"),
            )?;
        }
        Ok(summary)
    }
}

/// Writes pretty JSON to `path`.
pub fn write_json(path: &Path, value: &serde_json::Value) -> Result<(), RunError> {
    let text = serde_json::to_string_pretty(value).map_err(|e| RunError::Io(e.to_string()))?;
    std::fs::write(path, text + "\n")
        .map_err(|e| RunError::Io(format!("cannot write {}: {e}", path.display())))
}
