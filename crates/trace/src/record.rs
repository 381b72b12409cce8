//! The records a run writes, one [`Frame`] at a time: a header, one [`TickRecord`] per recorded
//! tick, [`FaultRecord`]s as they happen, and an end marker.

use serde::{Deserialize, Serialize};

/// Version of the trace layout; bump on any change of the types in this module.
pub const TRACE_LAYOUT_VERSION: u32 = 2;

/// Share-age slots per vehicle and tick ([`VehicleRecord::share_age`]): the first in-neighbours
/// in file order.
pub const SHARE_AGE_SLOTS: usize = 8;

/// [`VehicleRecord::share_age`] of a slot without a share (no such in-neighbour, nothing arrived
/// yet, or the vehicle was lost).
pub const SHARE_AGE_NONE: u32 = u32::MAX;

/// Number of stage stamps per vehicle per tick (see [`Stage`]).
pub const STAGE_COUNT: usize = 8;

/// The stages of one lock-step tick, in order; index into [`VehicleRecord::stamps`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[repr(u8)]
pub enum Stage {
    /// The plant published `state[k]` of this vehicle.
    StatePublished = 0,
    /// The follower received `state[k]`.
    StateReceived = 1,
    /// The follower published its `share[k]`.
    SharePublished = 2,
    /// The follower received the last of its in-neighbours' `share[k]`.
    SharesReceived = 3,
    /// Outer loop (ESO, consensus, attitude command) done.
    OuterDone = 4,
    /// Inner loop (PTESO, PTSMAC) done and `cmd[k]` published.
    CmdPublished = 5,
    /// The plant received `cmd[k]`.
    CmdReceived = 6,
    /// The plant's barrier for tick k completed (all commands in).
    BarrierDone = 7,
}

/// Status of a vehicle at one tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[repr(u8)]
pub enum VehicleStatus {
    /// Its follower delivered a command for this tick.
    #[default]
    Active = 0,
    /// Its follower is lost; the plant applied the failsafe.
    Lost = 1,
    /// Its follower is alive but cut off from the leader (holding its last formation point).
    CutOff = 2,
}

/// First frame of every trace.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TraceHeader {
    /// [`TRACE_LAYOUT_VERSION`] of the writer.
    pub layout_version: u32,
    /// Scenario name.
    pub scenario: String,
    /// "sim" or "launch".
    pub mode: String,
    /// "proposed" or "fixed-time".
    pub protocol: String,
    /// Run id (service namespace) or "sim".
    pub run_id: String,
    /// Integration step (s).
    pub dt: f64,
    /// Configured duration (s).
    pub duration_s: f64,
    /// One tick in `record_every` is written (the digest still covers every tick).
    pub record_every: u64,
    /// Follower names, in vehicle-index order.
    pub followers: Vec<String>,
}

/// One vehicle at one tick: the state at the start of the tick and the command held over it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct VehicleRecord {
    /// Position P (m).
    pub p: [f64; 3],
    /// Velocity V (m/s).
    pub v: [f64; 3],
    /// Euler angles Theta = [phi, theta, psi] (rad).
    pub theta: [f64; 3],
    /// Euler rates Theta' (rad/s).
    pub omega: [f64; 3],
    /// Formation target P_d + Delta at this tick (m).
    pub target: [f64; 3],
    /// Applied total thrust F (N).
    pub thrust: f64,
    /// Applied torque tau after the Eq. 26 saturation (N m).
    pub tau: [f64; 3],
    /// Torque command tau~ before saturation (N m).
    pub tau_cmd: [f64; 3],
    /// Intermediate control U_s (m/s^2).
    pub us: [f64; 3],
    /// Position-loop speed error state X2 = V - Delta' (m/s).
    pub x2: [f64; 3],
    /// Attitude error X3 = Theta - Pc (rad).
    pub x3: [f64; 3],
    /// Attitude rate error X4 = Theta' - Pc' (rad/s).
    pub x4: [f64; 3],
    /// Sliding surface S (Eq. 31).
    pub s: [f64; 3],
    /// Filtered attitude command Pc (rad).
    pub att_cmd: [f64; 3],
    /// Implied rotor speeds squared w_k^2 of the Eq. 6 mixer ((rad/s)^2, may be negative).
    pub rotor_w2: [f64; 4],
    /// Status of the vehicle at this tick.
    pub status: VehicleStatus,
    /// CLOCK_MONOTONIC stamps (ns) of the [`Stage`]s; 0 where not applicable (sim).
    pub stamps: [u64; STAGE_COUNT],
    /// Age (ticks) of the share the follower used for each in-neighbour (file order), under the
    /// `[network]` model: 0 = this tick's share; [`SHARE_AGE_NONE`] where none was used. Not
    /// part of the digest (it is a function of the seeded model, and its effect on the
    /// vehicle is in the hashed fields).
    pub share_age: [u32; SHARE_AGE_SLOTS],
}

/// One recorded tick of the whole swarm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct TickRecord {
    /// Tick number k (t = k dt).
    pub tick: u64,
    /// Simulated time t (s).
    pub t: f64,
    /// Leader position P_d(t) (m).
    pub leader_p: [f64; 3],
    /// Leader velocity P_d'(t) (m/s).
    pub leader_v: [f64; 3],
    /// Wall-clock start of the tick, CLOCK_MONOTONIC ns (0 in sim).
    pub tick_start_ns: u64,
    /// Every vehicle, in follower-index order.
    pub vehicles: Vec<VehicleRecord>,
}

/// A fault the plant detected or a vehicle that rejoined.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FaultRecord {
    /// Tick at which it was detected.
    pub tick: u64,
    /// Simulated time at detection (s).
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

/// One frame of a trace file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Frame {
    /// Always first.
    Header(TraceHeader),
    /// A recorded tick.
    Tick(TickRecord),
    /// A fault event.
    Fault(FaultRecord),
    /// Clean end of the run, with the number of ticks integrated and the digest over all ticks.
    End {
        /// Ticks integrated.
        ticks: u64,
        /// Hex digest over every tick (see `digest`).
        digest: String,
    },
}
