//! The ptswarm message types of a recording, with the protobuf schemas the Foxglove SDK derives
//! from them (`#[derive(foxglove::Encode)]`): each channel's schema is published in the MCAP file
//! (a `FileDescriptorSet`), so Foxglove's plot and raw-message panels decode them without any
//! ptswarm code. The schema name of type `T` is `t.T` (lower-case package, e.g.
//! `followersample.FollowerSample`).
//!
//! Vectors are [`Vec3`] messages, so a plot path reads `/follower/F1.s.x`.

use foxglove::Encode;
use ptswarm_trace::record::{FaultRecord, TickRecord, VehicleRecord, VehicleStatus};

/// A 3-vector (x, y, z) or an Euler triple (phi, theta, psi as x, y, z).
#[derive(Debug, Clone, Copy, PartialEq, Default, Encode)]
pub struct Vec3 {
    /// First component.
    pub x: f64,
    /// Second component.
    pub y: f64,
    /// Third component.
    pub z: f64,
}

impl From<[f64; 3]> for Vec3 {
    fn from(v: [f64; 3]) -> Self {
        Self {
            x: v[0],
            y: v[1],
            z: v[2],
        }
    }
}

/// The status of a vehicle, as in [`VehicleStatus`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Encode)]
pub enum Status {
    /// Its follower delivered a command (healthy).
    #[default]
    Active,
    /// Its follower is lost; the plant applies the failsafe.
    Lost,
    /// Alive but cut off from the leader.
    CutOff,
}

impl From<VehicleStatus> for Status {
    fn from(s: VehicleStatus) -> Self {
        match s {
            VehicleStatus::Active => Status::Active,
            VehicleStatus::Lost => Status::Lost,
            VehicleStatus::CutOff => Status::CutOff,
        }
    }
}

impl Status {
    /// Lower-case name, as in logs.
    pub fn as_str(self) -> &'static str {
        match self {
            Status::Active => "active",
            Status::Lost => "lost (failsafe applied)",
            Status::CutOff => "cut off from the leader",
        }
    }
}

/// Topic `/follower/<name>`: everything a plot of one follower needs at one tick.
#[derive(Debug, Clone, PartialEq, Default, Encode)]
pub struct FollowerSample {
    /// Tick k.
    pub tick: u64,
    /// Simulated time (s).
    pub t: f64,
    /// Status at this tick.
    pub status: Status,
    /// Formation error norm |P - (P_d + Delta)| (m).
    pub formation_error: f64,
    /// Position error P - (P_d + Delta) (m).
    pub e_p: Vec3,
    /// Velocity relative to the leader V - P_d' (m/s).
    pub e_v: Vec3,
    /// Position-loop speed error state X2 = V - Delta' (m/s).
    pub x2: Vec3,
    /// Attitude error X3 = Theta - Pc (rad).
    pub x3: Vec3,
    /// Attitude rate error X4 = Theta' - Pc' (rad/s).
    pub x4: Vec3,
    /// Sliding surface S (Eq. 31).
    pub s: Vec3,
    /// Intermediate control U_s (m/s^2).
    pub us: Vec3,
    /// Torque command tau~ before the Eq. 26 saturation (N m).
    pub tau_cmd: Vec3,
    /// Applied torque tau after saturation (N m).
    pub tau: Vec3,
    /// Applied total thrust F (N).
    pub thrust: f64,
    /// Position P (m).
    pub p: Vec3,
    /// Velocity V (m/s).
    pub v: Vec3,
    /// Formation target P_d + Delta (m).
    pub target: Vec3,
    /// Euler angles Theta (rad).
    pub theta: Vec3,
    /// Euler rates Theta' (rad/s).
    pub omega: Vec3,
    /// Filtered attitude command Pc (rad).
    pub att_cmd: Vec3,
    /// Rotor speeds squared of the Eq. 6 mixer ((rad/s)^2), rotors 1..4.
    pub rotor_w2: Vec<f64>,
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

impl FollowerSample {
    /// The sample of vehicle `v` in tick `rec`.
    pub fn new(rec: &TickRecord, v: &VehicleRecord) -> Self {
        let e_p = sub(v.p, v.target);
        Self {
            tick: rec.tick,
            t: rec.t,
            status: v.status.into(),
            formation_error: (e_p[0] * e_p[0] + e_p[1] * e_p[1] + e_p[2] * e_p[2]).sqrt(),
            e_p: e_p.into(),
            e_v: sub(v.v, rec.leader_v).into(),
            x2: v.x2.into(),
            x3: v.x3.into(),
            x4: v.x4.into(),
            s: v.s.into(),
            us: v.us.into(),
            tau_cmd: v.tau_cmd.into(),
            tau: v.tau.into(),
            thrust: v.thrust,
            p: v.p.into(),
            v: v.v.into(),
            target: v.target.into(),
            theta: v.theta.into(),
            omega: v.omega.into(),
            att_cmd: v.att_cmd.into(),
            rotor_w2: v.rotor_w2.to_vec(),
        }
    }
}

/// One follower's stage durations in one tick (µs; 0 where a stamp is missing).
#[derive(Debug, Clone, PartialEq, Default, Encode)]
pub struct FollowerLatency {
    /// Follower name.
    pub name: String,
    /// Plant published the state → follower received it.
    pub state_us: f64,
    /// State received → own share published.
    pub share_publish_us: f64,
    /// Own share published → last in-neighbour share received.
    pub shares_wait_us: f64,
    /// Shares received → outer loop (ESO, consensus, attitude command) done.
    pub outer_us: f64,
    /// Outer loop done → inner loop done and command published.
    pub inner_us: f64,
    /// Command published → plant received it.
    pub cmd_us: f64,
    /// Plant published the state → plant received the command (the vehicle's round).
    pub round_us: f64,
}

/// Topic `/latency`: each tick's stage durations per follower (multi-process runs only: a
/// single-process `sim` stamps nothing).
#[derive(Debug, Clone, PartialEq, Default, Encode)]
pub struct LatencySample {
    /// Tick k.
    pub tick: u64,
    /// Simulated time (s).
    pub t: f64,
    /// Tick start → the plant's barrier done (µs).
    pub tick_us: f64,
    /// Every follower, in vehicle order.
    pub followers: Vec<FollowerLatency>,
}

fn span_us(from: u64, to: u64) -> f64 {
    if from == 0 || to == 0 || to < from {
        0.0
    } else {
        (to - from) as f64 / 1e3
    }
}

impl LatencySample {
    /// The stage durations of `rec`; `None` when it carries no stamps (sim).
    pub fn new(rec: &TickRecord, names: &[String]) -> Option<Self> {
        if rec
            .vehicles
            .iter()
            .all(|v| v.stamps.iter().all(|s| *s == 0))
        {
            return None;
        }
        let mut barrier = 0;
        let followers = rec
            .vehicles
            .iter()
            .enumerate()
            .map(|(i, v)| {
                let s = &v.stamps;
                barrier = barrier.max(s[7]);
                FollowerLatency {
                    name: names
                        .get(i)
                        .cloned()
                        .unwrap_or_else(|| format!("F{}", i + 1)),
                    state_us: span_us(s[0], s[1]),
                    share_publish_us: span_us(s[1], s[2]),
                    shares_wait_us: span_us(s[2], s[3]),
                    outer_us: span_us(s[3], s[4]),
                    inner_us: span_us(s[4], s[5]),
                    cmd_us: span_us(s[5], s[6]),
                    round_us: span_us(s[0], s[6]),
                }
            })
            .collect();
        Some(Self {
            tick: rec.tick,
            t: rec.t,
            tick_us: span_us(rec.tick_start_ns, barrier),
            followers,
        })
    }
}

/// Topic `/faults`: a fault the plant detected, a policy it applied, or a rejoin.
#[derive(Debug, Clone, PartialEq, Default, Encode)]
pub struct FaultEvent {
    /// Tick of detection.
    pub tick: u64,
    /// Simulated time of detection (s).
    pub t: f64,
    /// "leader", "plant" or a follower name.
    pub target: String,
    /// "dead", "hung", "left" or "rejoined".
    pub kind: String,
    /// Wall time from the fault (or last sign of life) to detection (ms).
    pub detected_after_ms: f64,
    /// The policy applied ("hold", "cut", "hover", "drop-edge", ...).
    pub policy: String,
}

impl From<&FaultRecord> for FaultEvent {
    fn from(f: &FaultRecord) -> Self {
        Self {
            tick: f.tick,
            t: f.t,
            target: f.target.clone(),
            kind: f.kind.clone(),
            detected_after_ms: f.detected_after_ms,
            policy: f.policy.clone(),
        }
    }
}

/// One follower in a live telemetry snapshot.
#[derive(Debug, Clone, PartialEq, Default, Encode)]
pub struct LiveFollower {
    /// Follower name.
    pub name: String,
    /// Formation error norm (m).
    pub formation_error: f64,
    /// Status.
    pub status: Status,
}

/// Topic `/telemetry` of the live view: the swarm snapshot the plant publishes every K ticks.
#[derive(Debug, Clone, PartialEq, Default, Encode)]
pub struct TelemetrySample {
    /// Tick k.
    pub tick: u64,
    /// Simulated time (s).
    pub t: f64,
    /// Simulated seconds per wall-clock second since the start.
    pub real_time_factor: f64,
    /// p99 of the tick round trip so far (µs).
    pub round_p99_us: f64,
    /// Every follower, in vehicle order.
    pub followers: Vec<LiveFollower>,
}
