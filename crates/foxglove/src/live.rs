//! [`LiveServer`]: the Foxglove WebSocket protocol served from a running swarm's telemetry
//! (`ptswarm monitor --foxglove`).
//!
//! The telemetry sample the plant publishes every K ticks carries positions, formation errors
//! and statuses, so the live view has `/tf` (world → each follower, without attitude),
//! `/scene` (vehicles and the graph coloured by state, no ghosts), `/telemetry` and `/log`
//! (status changes); the recorded MCAP has everything.

use std::net::SocketAddr;
use std::sync::Arc;

use foxglove::messages::{log::Level, FrameTransforms, Log, SceneUpdate};
use foxglove::{Channel, Context, WebSocketServer, WebSocketServerHandle};

use crate::description::RunDescription;
use crate::error::LiveError;
use crate::recorder::{log_message, TOPIC_LOG, TOPIC_SCENE, TOPIC_TF};
use crate::scene::{frame_transforms, SceneState, VehiclePose};
use crate::schema::{LiveFollower, Status, TelemetrySample};
use crate::time::{log_time_ns, timestamp};

/// Topic of the live telemetry snapshots (`telemetrysample.TelemetrySample`).
pub const TOPIC_TELEMETRY: &str = "/telemetry";

/// The default address of `monitor --foxglove`: loopback, Foxglove's default port.
pub const DEFAULT_BIND: &str = "127.0.0.1:8765";

/// One telemetry snapshot, as the live server takes it.
#[derive(Debug, Clone, Copy)]
pub struct LiveSample<'a> {
    /// Tick k.
    pub tick: u64,
    /// Simulated time (s).
    pub t: f64,
    /// Simulated seconds per wall-clock second.
    pub real_time_factor: f64,
    /// p99 of the tick round trip so far (µs).
    pub round_p99_us: f64,
    /// Position of each vehicle (m).
    pub positions: &'a [[f64; 3]],
    /// Formation error norm of each vehicle (m).
    pub formation_error: &'a [f64],
    /// Status of each vehicle.
    pub status: &'a [Status],
}

/// A running Foxglove WebSocket server with the live channels.
pub struct LiveServer {
    handle: Option<WebSocketServerHandle>,
    addr: SocketAddr,
    tf: Channel<FrameTransforms>,
    scene: Channel<SceneUpdate>,
    telemetry: Channel<TelemetrySample>,
    log: Channel<Log>,
    _ctx: Arc<Context>,
    desc: RunDescription,
    state: SceneState,
    last_status: Vec<Status>,
}

impl LiveServer {
    /// Binds `bind` (port 0 = any free port) and starts serving on a thread pool of its own.
    pub fn start(bind: SocketAddr, desc: &RunDescription) -> Result<Self, LiveError> {
        let ctx = Context::new();
        let addr_s = bind.to_string();
        let tf = ctx.channel_builder(TOPIC_TF).build();
        let scene = ctx.channel_builder(TOPIC_SCENE).build();
        let telemetry = ctx.channel_builder(TOPIC_TELEMETRY).build();
        let log = ctx.channel_builder(TOPIC_LOG).build();
        let handle = WebSocketServer::new()
            .name(format!("ptswarm {}", desc.run_id))
            .bind(bind.ip().to_string(), bind.port())
            .context(&ctx)
            .start_blocking()
            .map_err(|e| match e {
                foxglove::FoxgloveError::Bind(io) if io.kind() == std::io::ErrorKind::AddrInUse => {
                    LiveError::AddrInUse {
                        addr: addr_s.clone(),
                    }
                }
                foxglove::FoxgloveError::Bind(source) => LiveError::Bind {
                    addr: addr_s.clone(),
                    source,
                },
                source => LiveError::Start {
                    addr: addr_s.clone(),
                    source,
                },
            })?;
        let addr = SocketAddr::new(bind.ip(), handle.port());
        Ok(Self {
            handle: Some(handle),
            addr,
            tf,
            scene,
            telemetry,
            log,
            _ctx: ctx,
            desc: desc.clone(),
            state: SceneState::default(),
            last_status: vec![Status::Active; desc.followers.len()],
        })
    }

    /// The address served (with the real port when 0 was asked for).
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// Connected clients.
    pub fn client_count(&self) -> usize {
        self.handle.as_ref().map_or(0, |h| h.client_count())
    }

    /// Publishes one snapshot on every live channel (stamped with its simulated time).
    ///
    /// A sample with more vehicles than the description names them `F<i>` (no edges).
    pub fn publish(&mut self, s: &LiveSample<'_>) {
        while self.desc.followers.len() < s.positions.len() {
            let i = self.desc.followers.len();
            self.desc.followers.push(format!("F{}", i + 1));
            self.desc.in_neighbours.push(Vec::new());
            self.last_status.push(Status::Active);
        }
        let time = log_time_ns(s.tick, self.desc.dt);
        let ts = timestamp(time);
        let n = self.desc.followers.len().min(s.positions.len());
        let names = &self.desc.followers[..n];
        let poses: Vec<VehiclePose> = s.positions[..n]
            .iter()
            .map(|p| VehiclePose {
                p: *p,
                theta: None,
                target: None,
            })
            .collect();
        self.tf
            .log_with_time(&frame_transforms(ts, names, None, &poses), time);
        let up = self
            .state
            .update(ts, &self.desc, None, &s.positions[..n], s.status, false);
        self.scene.log_with_time(&up, time);
        let followers = names
            .iter()
            .enumerate()
            .map(|(i, name)| LiveFollower {
                name: name.clone(),
                formation_error: s.formation_error.get(i).copied().unwrap_or(f64::NAN),
                status: s.status.get(i).copied().unwrap_or_default(),
            })
            .collect();
        self.telemetry.log_with_time(
            &TelemetrySample {
                tick: s.tick,
                t: s.t,
                real_time_factor: s.real_time_factor,
                round_p99_us: s.round_p99_us,
                followers,
            },
            time,
        );
        for (i, st) in s.status.iter().enumerate().take(n) {
            if self.last_status[i] != *st {
                self.last_status[i] = *st;
                let level = if *st == Status::Active {
                    Level::Info
                } else {
                    Level::Warning
                };
                let msg = format!("{}: {}", self.desc.followers[i], st.as_str());
                self.log
                    .log_with_time(&log_message(time, level, "ptswarm", msg), time);
            }
        }
    }

    /// Stops the server and waits until it has.
    pub fn stop(mut self) {
        if let Some(h) = self.handle.take() {
            h.stop().wait_blocking();
        }
    }
}

impl Drop for LiveServer {
    fn drop(&mut self) {
        if let Some(h) = self.handle.take() {
            h.stop().wait_blocking();
        }
    }
}

impl std::fmt::Debug for LiveServer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveServer")
            .field("addr", &self.addr)
            .finish_non_exhaustive()
    }
}
