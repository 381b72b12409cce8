//! What every run writes into its output directory, fed one tick at a time by `sim` or by the
//! plant process: `trace.bin`, `summary.json`, `trace.csv`, (multi-process) `latency.json`
//! and, unless `[run] mcap = false`, `trace.mcap` (the Foxglove recording). With
//! `[run] trace = false` only `summary.json` (and `latency.json`): the digest and the summary
//! cover every tick either way.
//!
//! While the run lasts, only the compact binary outputs are written: `trace.bin`, the digest,
//! the summary and the latency histograms. `trace.csv` and `trace.mcap` are derived from
//! `trace.bin` after the last tick, side by side on two threads ([`RunOutputs::finish`]):
//! encoding a tick for Foxglove (protobuf, LZ4) costs several times what writing it to
//! `trace.bin` does (measured at 64 followers: about 400 CPU-µs a tick, a quarter of the
//! swarm's CPU in lock-step), and a run on two cores has no CPU to spare for it. The recording
//! is byte for byte the one a live recorder would write (same calls in the same order, from
//! the frames of `trace.bin`). Only when `trace.bin` does not hold every tick the recording
//! wants (`[run] trace = false`, or `mcap_every` not a multiple of `record_every`) is
//! `trace.mcap` recorded live, tick by tick.

use std::path::{Path, PathBuf};

use ptswarm_eval::{Criteria, LatencyBuilder, RunSummary, SummaryBuilder, SummaryConfig};
use ptswarm_foxglove::{
    record_trace, McapOptions, McapRecorder, RunDescription, Verdict, MCAP_FILE,
};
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
    mcap: Mcap,
}

/// How `trace.mcap` is written.
enum Mcap {
    /// Not at all (`[run] mcap = false`).
    Off,
    /// After the last tick, from `trace.bin` (which holds every tick it records).
    AfterRun(RunDescription, McapOptions),
    /// Tick by tick, as the run goes (`trace.bin` lacks ticks the recording wants).
    Live(Box<McapRecorder>),
}

impl RunOutputs {
    /// Creates `dir` and starts `trace.bin`.
    pub fn create(scenario: &Scenario, dir: &Path, info: &RunInfo) -> Result<Self, RunError> {
        Self::create_with(scenario, dir, info, false)
    }

    /// [`RunOutputs::create`]; `live_mcap` records `trace.mcap` tick by tick even when it could
    /// be derived from `trace.bin` after the run (the tests compare the two).
    fn create_with(
        scenario: &Scenario,
        dir: &Path,
        info: &RunInfo,
        live_mcap: bool,
    ) -> Result<Self, RunError> {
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
            remove_stale(&dir.join("trace.csv"))?;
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
        let desc = RunDescription::from_scenario(scenario, &info.mode, &info.run_id);
        let options = McapOptions {
            every: scenario.run.mcap_every,
            ..McapOptions::default()
        };
        let record_every = scenario.run.record_every.max(1);
        let mcap = if !scenario.run.mcap {
            Mcap::Off
        } else if !live_mcap && scenario.run.trace && options.every().is_multiple_of(record_every) {
            // Written at the end: a previous run's file must not pass for this run's if this
            // one is killed before (the live recorder truncates it at once).
            remove_stale(&dir.join(MCAP_FILE))?;
            Mcap::AfterRun(desc, options)
        } else {
            Mcap::Live(Box::new(McapRecorder::create(
                dir.join(MCAP_FILE),
                &desc,
                options,
            )?))
        };
        Ok(Self {
            dir: dir.to_path_buf(),
            writer,
            digest: TraceDigest::new(),
            summary: SummaryBuilder::new(cfg),
            latency,
            record_every,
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
        if let Mcap::Live(m) = &mut self.mcap {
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
        if let Mcap::Live(m) = &mut self.mcap {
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
        if let Mcap::Live(m) = &mut self.mcap {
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
    /// `trace.csv` (the trace files only with `[run] trace`), and writes (or closes) `trace.mcap`
    /// with the claims verdicts; returns the summary. `trace.csv` and a `trace.mcap` recorded
    /// after the run are written at the same time, on two threads.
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
        let after_run = match self.mcap {
            Mcap::Off => None,
            Mcap::Live(m) => {
                m.finish(ticks, &verdicts)?;
                None
            }
            Mcap::AfterRun(desc, options) => Some((desc, options)),
        };
        if let Some(l) = self.latency {
            let json = serde_json::to_value(l.finish()).map_err(|e| RunError::Io(e.to_string()))?;
            write_json(&self.dir.join("latency.json"), &json)?;
        }
        if traced {
            let dir = &self.dir;
            std::thread::scope(|scope| -> Result<(), RunError> {
                let mcap = after_run.map(|(desc, options)| {
                    let verdicts = &verdicts;
                    scope.spawn(move || {
                        record_trace(dir, &dir.join(MCAP_FILE), &desc, options, verdicts)
                            .map_err(|e| RunError::Io(format!("trace.mcap: {e}")))
                    })
                });
                // Streamed: a long run's trace does not fit in memory (a 10-minute paced soak
                // is 600 000 ticks of ~1.8 KB).
                let csv =
                    ptswarm_trace::trace_file_to_csv(dir.join("trace.bin"), dir.join("trace.csv"));
                if let Some(m) = mcap {
                    m.join().map_err(|_| {
                        RunError::Io(format!("{}: the MCAP writer panicked", dir.display()))
                    })??;
                }
                csv?;
                Ok(())
            })?;
        }
        Ok(summary)
    }
}

/// Removes `path`, an output of an earlier run in the same directory that this run writes only
/// at its end; nothing to do when it does not exist.
fn remove_stale(path: &Path) -> Result<(), RunError> {
    match std::fs::remove_file(path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(RunError::Io(format!(
            "cannot remove the earlier run's {}: {e}",
            path.display()
        ))),
        _ => Ok(()),
    }
}

/// Writes pretty JSON to `path`.
pub fn write_json(path: &Path, value: &serde_json::Value) -> Result<(), RunError> {
    let text = serde_json::to_string_pretty(value).map_err(|e| RunError::Io(e.to_string()))?;
    std::fs::write(path, text + "\n")
        .map_err(|e| RunError::Io(format!("cannot write {}: {e}", path.display())))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::faults::{Detected, Fault, FaultTarget, Policy};
    use ptswarm_scenario::Failsafe;
    use ptswarm_trace::record::VehicleStatus;
    use std::time::Duration;

    /// Proves the `trace.mcap` a run derives from `trace.bin` after its last tick is the one a
    /// live recorder writes, byte for byte: the same ticks (a status change among them), a
    /// fault and its found-dead event in the same order; that it is not written before the run
    /// ends; and that an earlier run's `trace.mcap` and `trace.csv` in the directory are
    /// removed when the run starts.
    #[test]
    fn mcap_after_the_run_equals_the_live_recording_works() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../topologies/paper.toml");
        let mut scenario = Scenario::load(&path).expect("topologies/paper.toml loads");
        scenario.duration = 0.4;
        let root = tempfile::tempdir().unwrap();
        let sim = root.path().join("sim");
        crate::sim::run_sim(&scenario, &sim, |_| {}).expect("sim runs");
        let mut ticks = ptswarm_trace::read_all(sim.join("trace.bin"))
            .unwrap()
            .ticks;
        assert_eq!(ticks.len(), 400);
        for t in &mut ticks[150..] {
            t.vehicles[1].status = VehicleStatus::Lost;
        }
        let lost = Fault {
            tick: 150,
            t: 0.15,
            target: FaultTarget::Follower(1),
            kind: Detected::Hung,
            detected_by: FaultTarget::Plant,
            detected_after: Some(Duration::from_micros(12_500)),
            policy: Policy::Failsafe(Failsafe::Land),
            found_dead: None,
        };
        let info = RunInfo {
            mode: "launch".into(),
            run_id: "mcap-after".into(),
        };
        let run = |name: &str, live: bool| {
            let dir = root.path().join(name);
            let mut out = RunOutputs::create_with(&scenario, &dir, &info, live).unwrap();
            let mut loss = lost;
            for t in &ticks {
                if t.tick == 150 {
                    out.fault(&loss, &scenario).unwrap();
                }
                if t.tick == 300 {
                    let event = loss.found_dead_at(300, 0.3);
                    out.found_dead(0, &loss, &event, &scenario).unwrap();
                }
                out.observe(t).unwrap();
            }
            let during = dir.join(MCAP_FILE).exists();
            assert!(
                !dir.join("trace.csv").exists(),
                "{name}: a trace.csv before the end"
            );
            out.finish(ticks.len() as u64, serde_json::json!({}))
                .unwrap();
            (during, std::fs::read(dir.join(MCAP_FILE)).unwrap())
        };
        // An earlier run's files in the directory are gone as soon as the run starts.
        let earlier = root.path().join("after");
        std::fs::create_dir_all(&earlier).unwrap();
        std::fs::write(earlier.join(MCAP_FILE), b"an earlier run").unwrap();
        std::fs::write(earlier.join("trace.csv"), b"an earlier run").unwrap();
        let (live_during, live) = run("live", true);
        let (after_during, after) = run("after", false);
        assert!(live_during, "the live recorder writes as the run goes");
        assert!(
            !after_during,
            "nothing is encoded for Foxglove while the run lasts"
        );
        assert!(live.len() > 100_000, "{} bytes", live.len());
        assert!(
            live == after,
            "the recordings differ ({} vs {} bytes)",
            live.len(),
            after.len()
        );
    }
}
