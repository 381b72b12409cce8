//! [`McapRecorder`]: writes `trace.mcap`, fed one tick at a time like `trace.bin`.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use foxglove::messages::{log::Level, FrameTransforms, Log, SceneUpdate};
use foxglove::{Channel, Context, McapWriteOptions, McapWriterHandle};
use ptswarm_trace::record::{FaultRecord, TickRecord};

use crate::description::RunDescription;
use crate::error::McapError;
use crate::scene::{frame_transforms, SceneState, VehiclePose};
use crate::schema::{FaultEvent, FollowerSample, LatencySample, Status};
use crate::time::{log_time_ns, timestamp};

/// Topic of the transforms (`foxglove.FrameTransforms`).
pub const TOPIC_TF: &str = "/tf";
/// Topic of the 3-D scene (`foxglove.SceneUpdate`).
pub const TOPIC_SCENE: &str = "/scene";
/// Topic of the stage durations (`latencysample.LatencySample`, multi-process runs).
pub const TOPIC_LATENCY: &str = "/latency";
/// Topic of the fault events (`faultevent.FaultEvent`).
pub const TOPIC_FAULTS: &str = "/faults";
/// Topic of the log (`foxglove.Log`): faults, policies, rejoins, status changes, verdicts.
pub const TOPIC_LOG: &str = "/log";

/// Topic of follower `name`'s samples (`followersample.FollowerSample`).
pub fn follower_topic(name: &str) -> String {
    format!("/follower/{name}")
}

/// How much a recording holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct McapOptions {
    /// Record `/tf`, `/follower/*` and `/latency` at every tick `k` with `k % every == 0`
    /// (1 = every tick; 0 is taken as 1).
    pub every: u64,
    /// Record the complete `/scene` every `scene_every` ticks (rounded up to a multiple of
    /// `every`), and at every recorded tick where a vehicle's status changed.
    pub scene_every: u64,
    /// LZ4-compress the MCAP chunks.
    pub compress: bool,
}

impl Default for McapOptions {
    /// Every tick; the scene every 50 ticks (20 Hz at dt = 1 ms); compressed.
    fn default() -> Self {
        Self {
            every: 1,
            scene_every: 50,
            compress: true,
        }
    }
}

impl McapOptions {
    /// `every` (at least 1).
    pub fn every(&self) -> u64 {
        self.every.max(1)
    }

    /// `scene_every` rounded up to a multiple of [`McapOptions::every`].
    pub fn scene_every(&self) -> u64 {
        let e = self.every();
        self.scene_every.max(1).div_ceil(e) * e
    }
}

/// The channels of a recording, on one [`Context`].
pub(crate) struct Channels {
    pub tf: Channel<FrameTransforms>,
    pub scene: Channel<SceneUpdate>,
    pub log: Channel<Log>,
    pub faults: Channel<FaultEvent>,
    pub latency: Channel<LatencySample>,
    pub followers: Vec<Channel<FollowerSample>>,
}

impl Channels {
    pub fn new(ctx: &Arc<Context>, names: &[String]) -> Self {
        Self {
            tf: ctx.channel_builder(TOPIC_TF).build(),
            scene: ctx.channel_builder(TOPIC_SCENE).build(),
            log: ctx.channel_builder(TOPIC_LOG).build(),
            faults: ctx.channel_builder(TOPIC_FAULTS).build(),
            latency: ctx.channel_builder(TOPIC_LATENCY).build(),
            followers: names
                .iter()
                .map(|n| ctx.channel_builder(follower_topic(n)).build())
                .collect(),
        }
    }
}

/// A `foxglove.Log` message.
pub(crate) fn log_message(time_ns: u64, level: Level, name: &str, message: String) -> Log {
    Log {
        timestamp: Some(timestamp(time_ns)),
        level: level as i32,
        message,
        name: name.to_string(),
        file: String::new(),
        line: 0,
    }
}

/// One claim verdict written to `/log` when the run ends.
#[derive(Debug, Clone, PartialEq)]
pub struct Verdict {
    /// Stable identifier (`attitude_within_ta`, ...).
    pub id: String,
    /// The claim, in words.
    pub claim: String,
    /// The figure that decides it.
    pub figure: String,
    /// Whether the run reproduces it.
    pub holds: bool,
}

/// Writes one run's `trace.mcap` with the Foxglove SDK's MCAP writer.
///
/// Channels (schema names in brackets):
///
/// | topic | schema | when |
/// |---|---|---|
/// | `/tf` | `foxglove.FrameTransforms` | every recorded tick |
/// | `/follower/<name>` | `followersample.FollowerSample` | every recorded tick |
/// | `/latency` | `latencysample.LatencySample` | every recorded tick with stage stamps (launch) |
/// | `/scene` | `foxglove.SceneUpdate` | every `scene_every` ticks, and on status changes |
/// | `/faults` | `faultevent.FaultEvent` | every fault |
/// | `/log` | `foxglove.Log` | start, faults, status changes, claims verdicts at the end |
///
/// Log time of tick k: `SIM_EPOCH_NS + k dt` (see [`SIM_EPOCH_NS`](crate::SIM_EPOCH_NS)).
pub struct McapRecorder {
    path: PathBuf,
    // Declared before `ctx` so the writer is closed first.
    writer: Option<McapWriterHandle<BufWriter<File>>>,
    channels: Channels,
    _ctx: Arc<Context>,
    desc: RunDescription,
    options: McapOptions,
    scene: SceneState,
    last_status: Vec<Status>,
    last_time_ns: u64,
    poses: Vec<VehiclePose>,
    positions: Vec<[f64; 3]>,
    status: Vec<Status>,
}

impl McapRecorder {
    /// Creates (or truncates) `path` and writes the run's metadata record (`ptswarm`).
    pub fn create(
        path: impl AsRef<Path>,
        desc: &RunDescription,
        options: McapOptions,
    ) -> Result<Self, McapError> {
        let path = path.as_ref().to_path_buf();
        let ctx = Context::new();
        let mcap_options = McapWriteOptions::default()
            .profile("")
            .library(concat!("ptswarm-foxglove/", env!("CARGO_PKG_VERSION")))
            .compression(options.compress.then_some(foxglove::McapCompression::Lz4));
        let writer = ctx
            .mcap_writer_with_options(mcap_options)
            .create_new_buffered_file(&path)
            .map_err(|source| McapError::Create {
                path: path.clone(),
                source,
            })?;
        let mut meta = BTreeMap::new();
        meta.insert("scenario".to_string(), desc.scenario.clone());
        meta.insert("mode".to_string(), desc.mode.clone());
        meta.insert("protocol".to_string(), desc.protocol.clone());
        meta.insert("run_id".to_string(), desc.run_id.clone());
        meta.insert("dt".to_string(), format!("{}", desc.dt));
        meta.insert("followers".to_string(), desc.followers.join(","));
        meta.insert("record_every".to_string(), options.every().to_string());
        meta.insert("scene_every".to_string(), options.scene_every().to_string());
        meta.insert(
            "log_time".to_string(),
            format!(
                "simulated time: tick k at {} ns + k * dt",
                crate::time::SIM_EPOCH_NS
            ),
        );
        writer
            .write_metadata("ptswarm", meta)
            .map_err(|source| McapError::Metadata {
                path: path.clone(),
                source,
            })?;
        let channels = Channels::new(&ctx, &desc.followers);
        let n = desc.followers.len();
        let sut = Self {
            path,
            writer: Some(writer),
            channels,
            _ctx: ctx,
            desc: desc.clone(),
            options,
            scene: SceneState::default(),
            last_status: vec![Status::Active; n],
            last_time_ns: crate::time::SIM_EPOCH_NS,
            poses: Vec::with_capacity(n),
            positions: Vec::with_capacity(n),
            status: Vec::with_capacity(n),
        };
        sut.log(
            0,
            Level::Info,
            format!(
                "run {} of scenario {} ({}, {} protocol, {} followers, dt = {} s)",
                desc.run_id, desc.scenario, desc.mode, desc.protocol, n, desc.dt
            ),
        );
        Ok(sut)
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The options in force.
    pub fn options(&self) -> McapOptions {
        self.options
    }

    /// Whether tick `tick` is recorded (`tick % every == 0`).
    pub fn records(&self, tick: u64) -> bool {
        tick.is_multiple_of(self.options.every())
    }

    /// Feeds one integrated tick; records it if [`McapRecorder::records`] says so.
    pub fn observe(&mut self, rec: &TickRecord) {
        if !self.records(rec.tick) {
            return;
        }
        let time = log_time_ns(rec.tick, self.desc.dt);
        self.last_time_ns = time;
        let ts = timestamp(time);
        self.poses.clear();
        self.positions.clear();
        self.status.clear();
        for v in &rec.vehicles {
            self.poses.push(VehiclePose {
                p: v.p,
                theta: Some(v.theta),
                target: Some(v.target),
            });
            self.positions.push(v.p);
            self.status.push(v.status.into());
        }
        let tf = frame_transforms(ts, &self.desc.followers, Some(rec.leader_p), &self.poses);
        self.channels.tf.log_with_time(&tf, time);
        for (ch, v) in self.channels.followers.iter().zip(&rec.vehicles) {
            ch.log_with_time(&FollowerSample::new(rec, v), time);
        }
        if let Some(l) = LatencySample::new(rec, &self.desc.followers) {
            self.channels.latency.log_with_time(&l, time);
        }
        let mut changed = false;
        for (i, st) in self.status.iter().enumerate() {
            if self.last_status.get(i).is_some_and(|old| old != st) {
                changed = true;
                let name = &self.desc.followers[i];
                let level = if *st == Status::Active {
                    Level::Info
                } else {
                    Level::Warning
                };
                self.log(rec.tick, level, format!("{name}: {}", st.as_str()));
            }
        }
        if changed {
            self.last_status.clone_from(&self.status);
        }
        if changed || rec.tick.is_multiple_of(self.options.scene_every()) {
            self.scene.push_leader(rec.leader_p);
            let up = self.scene.update(
                ts,
                &self.desc,
                Some(rec.leader_p),
                &self.positions,
                &self.status,
                true,
            );
            self.channels.scene.log_with_time(&up, time);
        }
    }

    /// Records a fault (on `/faults` and `/log`).
    pub fn fault(&mut self, fault: &FaultRecord) {
        let time = log_time_ns(fault.tick, self.desc.dt);
        self.channels
            .faults
            .log_with_time(&FaultEvent::from(fault), time);
        if fault.target == "leader" {
            self.scene.leader_lost = fault.kind != "rejoined";
        }
        let level = if fault.kind == "rejoined" {
            Level::Info
        } else {
            Level::Error
        };
        self.log(
            fault.tick,
            level,
            format!(
                "fault: {} {} at t = {:.3} s (detected after {:.1} ms); policy: {}",
                fault.target, fault.kind, fault.t, fault.detected_after_ms, fault.policy
            ),
        );
    }

    /// Writes a line to `/log` at tick `tick`.
    pub fn log(&self, tick: u64, level: Level, message: String) {
        let time = log_time_ns(tick, self.desc.dt);
        self.channels
            .log
            .log_with_time(&log_message(time, level, "ptswarm", message), time);
    }

    /// Writes the claims verdicts to `/log` (at tick `ticks`, the end of the run), closes and
    /// syncs the file; returns its path.
    pub fn finish(mut self, ticks: u64, verdicts: &[Verdict]) -> Result<PathBuf, McapError> {
        let held = verdicts.iter().filter(|v| v.holds).count();
        for v in verdicts {
            let level = if v.holds { Level::Info } else { Level::Warning };
            self.log(
                ticks,
                level,
                format!(
                    "claim {} {}: {} ({})",
                    v.id,
                    if v.holds { "holds" } else { "FAILS" },
                    v.claim,
                    v.figure
                ),
            );
        }
        self.log(
            ticks,
            Level::Info,
            format!(
                "end of run: {ticks} ticks; {held} of {} claims hold",
                verdicts.len()
            ),
        );
        let writer = self.writer.take().expect("finish runs once");
        let buf = writer.close().map_err(|source| McapError::Finish {
            path: self.path.clone(),
            source,
        })?;
        let file = buf.into_inner().map_err(|e| McapError::Sync {
            path: self.path.clone(),
            source: e.into_error(),
        })?;
        file.sync_all().map_err(|source| McapError::Sync {
            path: self.path.clone(),
            source,
        })?;
        Ok(self.path.clone())
    }
}

impl std::fmt::Debug for McapRecorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("McapRecorder")
            .field("path", &self.path)
            .field("options", &self.options)
            .finish_non_exhaustive()
    }
}
