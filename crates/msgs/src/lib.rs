//! Wire types and service names of a ptswarm run.
//!
//! Every payload that crosses a process boundary in ptswarm is defined here, once. The payloads
//! are `#[repr(C)]`, fixed-size, contain no pointers, derive [`bytemuck::Pod`] (their byte
//! views, checked at compile time) and carry a stable [`Message::TYPE_NAME`], which the iceoryx2
//! transport announces as the service's type name, so that an
//! iceoryx2 client written in C, C++ or Python can open the same services and read them: declare
//! a struct with the byte layout documented below, open the service with the same type name and
//! size, and the samples are yours.
//!
//! # Layout
//!
//! | item | role |
//! |---|---|
//! | [`StateMsg`] | plant → follower *i*: the 6-DOF state of vehicle *i* at tick *k* |
//! | [`ClockMsg`] | plant → leader: tick *k* and its simulation time |
//! | [`ShareMsg`] | follower *j* or leader → out-neighbours: the shared estimates `X1`, `X2` |
//! | [`CmdMsg`] | follower *i* → plant: thrust, torques, diagnostics, stage stamps |
//! | [`TelemetryMsg`] | plant → anyone: a swarm snapshot every K ticks |
//! | [`PingMsg`] | benchmark client ↔ server: the raw round-trip floor |
//! | [`ServiceNames`], [`Role`] | the service and node names of one run |
//! | [`run_tag`], [`validate_run_id`] | run identity carried in every message |
//!
//! # Payload layouts
//!
//! Byte-offset tables of every field are in each type's documentation; the summary:
//!
//! | payload | iceoryx2 type name | size | align | service(s) below `ptswarm/<run-id>/` |
//! |---|---|---:|---:|---|
//! | [`StateMsg`] | `ptswarm::v1::StateMsg` | 160 | 8 | `uav/<i>/state` |
//! | [`ClockMsg`] | `ptswarm::v1::ClockMsg` | 40 | 8 | `clock` |
//! | [`ShareMsg`] | `ptswarm::v1::ShareMsg` | 88 | 8 | `uav/<j>/share`, `leader/share` |
//! | [`CmdMsg`] | `ptswarm::v1::CmdMsg` | 328 | 8 | `uav/<i>/cmd` |
//! | [`TelemetryMsg`] | `ptswarm::v1::TelemetryMsg` | 4272 | 8 | `telemetry` |
//! | [`PingMsg`] | `ptswarm::v1::PingMsg` | 32 | 8 | `bench/ping`, `bench/pong` |
//!
//! All services are publish-subscribe without a user header. A foreign client should `open`
//! them (the run creates them); a client that may create them must request exactly the
//! capacities of `ptswarm_transport_iceoryx2::SwarmServiceSettings::for_swarm` for the run's
//! followers and the most readers of its shares (the graph's largest out-degree). A process
//! of a one-host run is woken through the futex table of `ptswarm_transport_iceoryx2::wake`,
//! not through an iceoryx2 event; the event services `<role>/wake` (no payload) exist only
//! in a run over several hosts (the routed backend), so a foreign reader polls.
//!
//! # Common rules
//!
//! * All numbers are native-endian (little-endian on every supported host); `f64` is IEEE-754
//!   binary64, `u32`/`u64` unsigned.
//! * Every payload starts with `layout_version: u32` ([`LAYOUT_VERSION`]). A receiver drops a
//!   sample whose version it does not know.
//! * Every payload carries `run_tag: u64`, the FNV-1a 64 hash of the run id ([`run_tag`]). A
//!   receiver drops a sample whose tag is not its own run's.
//! * Every payload except [`PingMsg`] carries `tick: u64`, the lock-step tick *k* it belongs to.
//! * There is no implicit padding: fields named `reserved*` fill the gaps and are always zero.
//! * Timestamps (`stamp*`) are `CLOCK_MONOTONIC` nanoseconds, one clock for all processes of a
//!   host; `0` means "not stamped".
//!
//! # Example: the bytes on the wire
//!
//! ```
//! use ptswarm_msgs::{run_tag, Message, StateMsg};
//! let msg = StateMsg { run_tag: run_tag("demo"), tick: 3, ..StateMsg::default() };
//! // What the Unix-socket transport sends, and what an iceoryx2 sample holds:
//! let bytes: &[u8] = bytemuck::bytes_of(&msg);
//! assert_eq!(bytes.len(), 160);
//! assert_eq!(bytemuck::pod_read_unaligned::<StateMsg>(bytes), msg);
//! assert_eq!(StateMsg::TYPE_NAME, "ptswarm::v1::StateMsg");
//! assert_eq!(msg.tick(), Some(3));
//! ```
//!
//! An iceoryx2 client in Rust opens the services with `ptswarm_transport_iceoryx2::Wire<M>`
//! as payload type: `#[repr(transparent)]` over `M`, so same size, alignment and type name.
#![warn(missing_docs)]

use bytemuck::{Pod, Zeroable};

/// Version of every payload layout in this crate. Bumped whenever any layout changes.
pub const LAYOUT_VERSION: u32 = 2;

/// Slots of [`CmdMsg::share_age`]: the first in-neighbours (file order) whose share ages are
/// reported.
pub const SHARE_AGE_SLOTS: usize = 8;

/// `sender` value of a [`ShareMsg`] published by the virtual leader.
pub const LEADER_INDEX: u32 = u32::MAX;

/// The largest swarm the wire format carries: one bit per follower in
/// [`StateMsg::lost_mask`]. The scenario's limit and the wake-up table's follower slots are
/// this constant.
pub const MAX_FOLLOWERS: usize = 128;
const _: () = assert!(MAX_FOLLOWERS == 64 * 2, "lost_mask is [u64; 2]");

/// Capacity of the per-vehicle arrays of [`TelemetryMsg`]; a larger swarm reports its first
/// `MAX_TELEMETRY_VEHICLES` vehicles only.
pub const MAX_TELEMETRY_VEHICLES: usize = 128;

/// Longest run id accepted by [`validate_run_id`].
pub const MAX_RUN_ID_LEN: usize = 48;

/// FNV-1a 64-bit hash of a run id: the `run_tag` carried in every payload.
///
/// ```
/// assert_eq!(ptswarm_msgs::run_tag(""), 0xcbf2_9ce4_8422_2325);
/// assert_eq!(ptswarm_msgs::run_tag("a"), 0xaf63_dc4c_8601_ec8c);
/// ```
pub const fn run_tag(run_id: &str) -> u64 {
    let bytes = run_id.as_bytes();
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    let mut i = 0;
    while i < bytes.len() {
        hash ^= bytes[i] as u64;
        hash = hash.wrapping_mul(0x0000_0100_0000_01b3);
        i += 1;
    }
    hash
}

fn all_finite(values: &[f64]) -> bool {
    values.iter().all(|v| v.is_finite())
}

fn all_finite3(values: &[[f64; 3]]) -> bool {
    values.iter().all(|v| all_finite(v))
}

/// Bit flags of [`StateMsg::flags`].
pub mod state_flags {
    /// The follower of this vehicle was declared lost; a restarted follower may rejoin by
    /// answering this state with a command for the same tick.
    pub const REJOIN_ALLOWED: u32 = 1 << 0;
    /// The run is over: the receiver exits cleanly.
    pub const END: u32 = 1 << 1;
    /// The plant found the leader's node dead: followers hold or extrapolate its last share.
    pub const LEADER_LOST: u32 = 1 << 2;
}

/// Bit flags of [`ShareMsg::health`] and [`CmdMsg::health`].
pub mod health {
    /// The sender has no remaining path to the leader in the (fault-reduced) graph.
    pub const CUT_OFF_FROM_LEADER: u32 = 1 << 0;
    /// The sender is holding its position instead of tracking the formation.
    pub const HOLDING: u32 = 1 << 1;
    /// The sender lost the leader (dead or silent) and uses its last share, held or
    /// extrapolated.
    pub const LEADER_LOST: u32 = 1 << 2;
}

/// Values of [`TelemetryMsg::status`].
pub mod vehicle_status {
    /// The vehicle's follower answers every tick.
    pub const ACTIVE: u8 = 0;
    /// The vehicle's follower was declared lost; the failsafe is applied.
    pub const LOST: u8 = 1;
    /// The follower is alive but has no path to the leader.
    pub const CUT_OFF_FROM_LEADER: u8 = 2;
}

/// Indices into [`CmdMsg::stamps`]: who fills which stage stamp.
pub mod stamp {
    /// Plant: state published (copied from [`StateMsg::stamp_published_ns`](crate::StateMsg)).
    pub const STATE_PUBLISHED: usize = 0;
    /// Follower: state received.
    pub const STATE_RECEIVED: usize = 1;
    /// Follower: own share published.
    pub const SHARE_PUBLISHED: usize = 2;
    /// Follower: last in-neighbour share received.
    pub const LAST_SHARE_RECEIVED: usize = 3;
    /// Follower: outer loop (ESO, consensus, attitude command) done.
    pub const OUTER_DONE: usize = 4;
    /// Follower: inner loop done, command published.
    pub const CMD_PUBLISHED: usize = 5;
    /// Plant: command received.
    pub const CMD_RECEIVED: usize = 6;
    /// Plant: barrier complete (all commands of the tick in).
    pub const BARRIER_COMPLETE: usize = 7;
    /// Number of stamps.
    pub const COUNT: usize = 8;
}

/// Plant → follower *i*: the state of vehicle *i* at tick *k*.
///
/// Service `ptswarm/<run-id>/uav/<i>/state`, type name `ptswarm::v1::StateMsg`, 160 bytes,
/// alignment 8.
///
/// | offset | size | field | type | meaning |
/// |---:|---:|---|---|---|
/// | 0 | 4 | `layout_version` | u32 | [`LAYOUT_VERSION`] |
/// | 4 | 4 | `vehicle` | u32 | vehicle index *i* |
/// | 8 | 8 | `run_tag` | u64 | [`run_tag`] of the run id |
/// | 16 | 8 | `tick` | u64 | tick *k* |
/// | 24 | 8 | `t` | f64 | simulation time of tick *k*, s |
/// | 32 | 24 | `p` | [f64; 3] | position `P`, m (world frame) |
/// | 56 | 24 | `v` | [f64; 3] | velocity `V`, m/s |
/// | 80 | 24 | `theta` | [f64; 3] | attitude `Θ` (roll, pitch, yaw), rad |
/// | 104 | 24 | `omega` | [f64; 3] | attitude rate `Θ'`, rad/s |
/// | 128 | 4 | `flags` | u32 | [`state_flags`] bits, others zero |
/// | 132 | 4 | `tick_timeout_ms` | u32 | the plant's tick timeout (ms): followers drop a silent in-neighbour after half of it; 0 = unknown |
/// | 136 | 8 | `stamp_published_ns` | u64 | monotonic ns when the plant published |
/// | 144 | 16 | `lost_mask` | [u64; 2] | bit *j* set: follower *j* is declared lost (bit j%64 of word j/64) |
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct StateMsg {
    /// [`LAYOUT_VERSION`].
    pub layout_version: u32,
    /// Vehicle index *i*.
    pub vehicle: u32,
    /// [`run_tag`] of the run id.
    pub run_tag: u64,
    /// Tick *k*.
    pub tick: u64,
    /// Simulation time of tick *k*, s.
    pub t: f64,
    /// Position `P`, m.
    pub p: [f64; 3],
    /// Velocity `V`, m/s.
    pub v: [f64; 3],
    /// Attitude `Θ` (roll, pitch, yaw), rad.
    pub theta: [f64; 3],
    /// Attitude rate `Θ'`, rad/s.
    pub omega: [f64; 3],
    /// [`state_flags`] bits.
    pub flags: u32,
    /// The plant's tick timeout in ms (followers drop a silent in-neighbour after half of it).
    pub tick_timeout_ms: u32,
    /// Monotonic ns when the plant published this sample.
    pub stamp_published_ns: u64,
    /// Membership as the plant sees it: bit *j* (bit `j % 64` of word `j / 64`) is set when
    /// follower *j* is declared lost; its out-neighbours drop the edge.
    pub lost_mask: [u64; 2],
}

impl Default for StateMsg {
    fn default() -> Self {
        Self {
            layout_version: LAYOUT_VERSION,
            vehicle: 0,
            run_tag: 0,
            tick: 0,
            t: 0.0,
            p: [0.0; 3],
            v: [0.0; 3],
            theta: [0.0; 3],
            omega: [0.0; 3],
            flags: 0,
            tick_timeout_ms: 0,
            stamp_published_ns: 0,
            lost_mask: [0; 2],
        }
    }
}

impl StateMsg {
    /// True when every `f64` field is finite.
    pub fn is_finite(&self) -> bool {
        self.t.is_finite() && all_finite3(&[self.p, self.v, self.theta, self.omega])
    }
}

/// Plant → leader: the clock of tick *k*.
///
/// Service `ptswarm/<run-id>/clock`, type name `ptswarm::v1::ClockMsg`, 40 bytes, alignment 8.
///
/// | offset | size | field | type | meaning |
/// |---:|---:|---|---|---|
/// | 0 | 4 | `layout_version` | u32 | [`LAYOUT_VERSION`] |
/// | 4 | 4 | `reserved0` | u32 | zero |
/// | 8 | 8 | `run_tag` | u64 | [`run_tag`] of the run id |
/// | 16 | 8 | `tick` | u64 | tick *k* |
/// | 24 | 8 | `t` | f64 | simulation time of tick *k*, s |
/// | 32 | 8 | `stamp_published_ns` | u64 | monotonic ns when the plant published |
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct ClockMsg {
    /// [`LAYOUT_VERSION`].
    pub layout_version: u32,
    /// Always zero.
    pub reserved0: u32,
    /// [`run_tag`] of the run id.
    pub run_tag: u64,
    /// Tick *k*.
    pub tick: u64,
    /// Simulation time of tick *k*, s.
    pub t: f64,
    /// Monotonic ns when the plant published this sample.
    pub stamp_published_ns: u64,
}

impl Default for ClockMsg {
    fn default() -> Self {
        Self {
            layout_version: LAYOUT_VERSION,
            reserved0: 0,
            run_tag: 0,
            tick: 0,
            t: 0.0,
            stamp_published_ns: 0,
        }
    }
}

impl ClockMsg {
    /// True when every `f64` field is finite.
    pub fn is_finite(&self) -> bool {
        self.t.is_finite()
    }
}

/// Follower *j* or the leader → its out-neighbours: what a neighbour may know of it at tick *k*.
///
/// Services `ptswarm/<run-id>/uav/<j>/share` (follower *j*) and `ptswarm/<run-id>/leader/share`
/// (leader, `sender` = [`LEADER_INDEX`], `x1` = `P_d`, `x2` = `P_d'`), type name
/// `ptswarm::v1::ShareMsg`, 88 bytes, alignment 8.
///
/// | offset | size | field | type | meaning |
/// |---:|---:|---|---|---|
/// | 0 | 4 | `layout_version` | u32 | [`LAYOUT_VERSION`] |
/// | 4 | 4 | `sender` | u32 | follower index *j*, or [`LEADER_INDEX`] |
/// | 8 | 8 | `run_tag` | u64 | [`run_tag`] of the run id |
/// | 16 | 8 | `tick` | u64 | tick *k* |
/// | 24 | 24 | `x1` | [f64; 3] | position estimate `X1` (leader: `P_d`), m |
/// | 48 | 24 | `x2` | [f64; 3] | velocity estimate `X2` (leader: `P_d'`), m/s |
/// | 72 | 4 | `health` | u32 | [`health`] bits, others zero |
/// | 76 | 4 | `reserved0` | u32 | zero |
/// | 80 | 8 | `stamp_published_ns` | u64 | monotonic ns when the sender published |
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct ShareMsg {
    /// [`LAYOUT_VERSION`].
    pub layout_version: u32,
    /// Follower index *j*, or [`LEADER_INDEX`].
    pub sender: u32,
    /// [`run_tag`] of the run id.
    pub run_tag: u64,
    /// Tick *k*.
    pub tick: u64,
    /// Position estimate `X1` (leader: `P_d`), m.
    pub x1: [f64; 3],
    /// Velocity estimate `X2` (leader: `P_d'`), m/s.
    pub x2: [f64; 3],
    /// [`health`] bits.
    pub health: u32,
    /// Always zero.
    pub reserved0: u32,
    /// Monotonic ns when the sender published this sample.
    pub stamp_published_ns: u64,
}

impl Default for ShareMsg {
    fn default() -> Self {
        Self {
            layout_version: LAYOUT_VERSION,
            sender: 0,
            run_tag: 0,
            tick: 0,
            x1: [0.0; 3],
            x2: [0.0; 3],
            health: 0,
            reserved0: 0,
            stamp_published_ns: 0,
        }
    }
}

impl ShareMsg {
    /// True when every `f64` field is finite.
    pub fn is_finite(&self) -> bool {
        all_finite3(&[self.x1, self.x2])
    }
}

/// Follower *i* → plant: the command of vehicle *i* for tick *k*, with diagnostics and stamps.
///
/// Service `ptswarm/<run-id>/uav/<i>/cmd`, type name `ptswarm::v1::CmdMsg`, 328 bytes,
/// alignment 8.
///
/// | offset | size | field | type | meaning |
/// |---:|---:|---|---|---|
/// | 0 | 4 | `layout_version` | u32 | [`LAYOUT_VERSION`] |
/// | 4 | 4 | `vehicle` | u32 | vehicle index *i* |
/// | 8 | 8 | `run_tag` | u64 | [`run_tag`] of the run id |
/// | 16 | 8 | `tick` | u64 | tick *k* the command answers |
/// | 24 | 8 | `thrust` | f64 | total thrust `F`, N |
/// | 32 | 24 | `tau` | [f64; 3] | applied (saturated) torques `τ`, N·m |
/// | 56 | 24 | `tau_cmd` | [f64; 3] | commanded torques before saturation, N·m |
/// | 80 | 24 | `us` | [f64; 3] | virtual position control `u_s` |
/// | 104 | 24 | `x2` | [f64; 3] | position-ESO `X2` |
/// | 128 | 24 | `x3` | [f64; 3] | position-ESO `X3` (disturbance estimate) |
/// | 152 | 24 | `x4` | [f64; 3] | PTESO state `X4` |
/// | 176 | 24 | `s` | [f64; 3] | PTSMAC sliding variable `s` |
/// | 200 | 24 | `att_cmd` | [f64; 3] | attitude command `Θ_d`, rad |
/// | 224 | 4 | `health` | u32 | [`health`] bits, others zero |
/// | 228 | 4 | `reserved0` | u32 | zero |
/// | 232 | 64 | `stamps` | [u64; 8] | stage stamps, indices in [`stamp`] |
/// | 296 | 32 | `share_age` | [u32; 8] | age (ticks) of the share used per in-neighbour, `u32::MAX` = none |
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct CmdMsg {
    /// [`LAYOUT_VERSION`].
    pub layout_version: u32,
    /// Vehicle index *i*.
    pub vehicle: u32,
    /// [`run_tag`] of the run id.
    pub run_tag: u64,
    /// Tick *k* the command answers.
    pub tick: u64,
    /// Total thrust `F`, N.
    pub thrust: f64,
    /// Applied (saturated) torques `τ`, N·m.
    pub tau: [f64; 3],
    /// Commanded torques before saturation, N·m.
    pub tau_cmd: [f64; 3],
    /// Virtual position control `u_s`.
    pub us: [f64; 3],
    /// Position-ESO estimate `X2`.
    pub x2: [f64; 3],
    /// Position-ESO estimate `X3`.
    pub x3: [f64; 3],
    /// PTESO state `X4`.
    pub x4: [f64; 3],
    /// PTSMAC sliding variable `s`.
    pub s: [f64; 3],
    /// Attitude command `Θ_d`, rad.
    pub att_cmd: [f64; 3],
    /// [`health`] bits.
    pub health: u32,
    /// Always zero.
    pub reserved0: u32,
    /// Stage stamps (monotonic ns), indices in [`stamp`].
    pub stamps: [u64; stamp::COUNT],
    /// Age in ticks of the share used for each in-neighbour (file order, the first
    /// [`SHARE_AGE_SLOTS`]); `u32::MAX` where none was used.
    pub share_age: [u32; SHARE_AGE_SLOTS],
}

impl Default for CmdMsg {
    fn default() -> Self {
        Self {
            layout_version: LAYOUT_VERSION,
            vehicle: 0,
            run_tag: 0,
            tick: 0,
            thrust: 0.0,
            tau: [0.0; 3],
            tau_cmd: [0.0; 3],
            us: [0.0; 3],
            x2: [0.0; 3],
            x3: [0.0; 3],
            x4: [0.0; 3],
            s: [0.0; 3],
            att_cmd: [0.0; 3],
            health: 0,
            reserved0: 0,
            stamps: [0; stamp::COUNT],
            share_age: [u32::MAX; SHARE_AGE_SLOTS],
        }
    }
}

impl CmdMsg {
    /// True when every `f64` field is finite.
    pub fn is_finite(&self) -> bool {
        self.thrust.is_finite()
            && all_finite3(&[
                self.tau,
                self.tau_cmd,
                self.us,
                self.x2,
                self.x3,
                self.x4,
                self.s,
                self.att_cmd,
            ])
    }
}

/// Plant → anyone: a snapshot of the swarm, published every K ticks.
///
/// Service `ptswarm/<run-id>/telemetry`, type name `ptswarm::v1::TelemetryMsg`, 4272 bytes,
/// alignment 8. Only the first `n` entries of the per-vehicle arrays are meaningful; the rest
/// are zero. `M` = [`MAX_TELEMETRY_VEHICLES`] = 128.
///
/// | offset | size | field | type | meaning |
/// |---:|---:|---|---|---|
/// | 0 | 4 | `layout_version` | u32 | [`LAYOUT_VERSION`] |
/// | 4 | 4 | `n` | u32 | number of valid vehicle entries (≤ M) |
/// | 8 | 8 | `run_tag` | u64 | [`run_tag`] of the run id |
/// | 16 | 8 | `tick` | u64 | tick *k* of the snapshot |
/// | 24 | 8 | `t` | f64 | simulation time, s |
/// | 32 | 8 | `real_time_factor` | f64 | simulated s per wall-clock s since the start |
/// | 40 | 8 | `round_p99_us` | f64 | p99 of the tick round trip so far, µs |
/// | 48 | 3072 | `p` | [[f64; 3]; M] | position of each vehicle, m |
/// | 3120 | 1024 | `formation_error` | [f64; M] | formation error norm of each vehicle, m |
/// | 4144 | 128 | `status` | [u8; M] | [`vehicle_status`] of each vehicle |
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct TelemetryMsg {
    /// [`LAYOUT_VERSION`].
    pub layout_version: u32,
    /// Number of valid vehicle entries.
    pub n: u32,
    /// [`run_tag`] of the run id.
    pub run_tag: u64,
    /// Tick *k* of the snapshot.
    pub tick: u64,
    /// Simulation time, s.
    pub t: f64,
    /// Simulated seconds per wall-clock second since the start.
    pub real_time_factor: f64,
    /// p99 of the tick round trip so far, µs.
    pub round_p99_us: f64,
    /// Position of each vehicle, m.
    pub p: [[f64; 3]; MAX_TELEMETRY_VEHICLES],
    /// Formation error norm of each vehicle, m.
    pub formation_error: [f64; MAX_TELEMETRY_VEHICLES],
    /// [`vehicle_status`] of each vehicle.
    pub status: [u8; MAX_TELEMETRY_VEHICLES],
}

impl Default for TelemetryMsg {
    fn default() -> Self {
        Self {
            layout_version: LAYOUT_VERSION,
            n: 0,
            run_tag: 0,
            tick: 0,
            t: 0.0,
            real_time_factor: 0.0,
            round_p99_us: 0.0,
            p: [[0.0; 3]; MAX_TELEMETRY_VEHICLES],
            formation_error: [0.0; MAX_TELEMETRY_VEHICLES],
            status: [vehicle_status::ACTIVE; MAX_TELEMETRY_VEHICLES],
        }
    }
}

impl TelemetryMsg {
    /// True when every `f64` field (including unused array entries) is finite.
    pub fn is_finite(&self) -> bool {
        all_finite(&[self.t, self.real_time_factor, self.round_p99_us])
            && all_finite3(&self.p)
            && all_finite(&self.formation_error)
    }
}

/// Benchmark client ↔ server: one ping or its echo.
///
/// Services `ptswarm/<run-id>/bench/ping` (client → server) and `ptswarm/<run-id>/bench/pong`
/// (server → client), type name `ptswarm::v1::PingMsg`, 32 bytes, alignment 8.
///
/// | offset | size | field | type | meaning |
/// |---:|---:|---|---|---|
/// | 0 | 4 | `layout_version` | u32 | [`LAYOUT_VERSION`] |
/// | 4 | 4 | `reserved0` | u32 | zero |
/// | 8 | 8 | `run_tag` | u64 | [`run_tag`] of the run id |
/// | 16 | 8 | `seq` | u64 | sequence number; [`PingMsg::STOP`] ends the server |
/// | 24 | 8 | `stamp_ns` | u64 | monotonic ns when the client sent the ping |
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Pod, Zeroable)]
pub struct PingMsg {
    /// [`LAYOUT_VERSION`].
    pub layout_version: u32,
    /// Always zero.
    pub reserved0: u32,
    /// [`run_tag`] of the run id.
    pub run_tag: u64,
    /// Sequence number; [`PingMsg::STOP`] asks the server to return.
    pub seq: u64,
    /// Monotonic ns when the client sent the ping.
    pub stamp_ns: u64,
}

impl PingMsg {
    /// `seq` value that asks the server to return.
    pub const STOP: u64 = u64::MAX;
}

impl Default for PingMsg {
    fn default() -> Self {
        Self {
            layout_version: LAYOUT_VERSION,
            reserved0: 0,
            run_tag: 0,
            seq: 0,
            stamp_ns: 0,
        }
    }
}

/// Why a run id was refused by [`validate_run_id`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum RunIdError {
    /// The run id is empty.
    #[error("the run id is empty")]
    Empty,
    /// The run id is longer than [`MAX_RUN_ID_LEN`] bytes.
    #[error("the run id is {0} bytes long; at most {MAX_RUN_ID_LEN} are allowed")]
    TooLong(usize),
    /// The run id contains a character outside `[A-Za-z0-9_-]`.
    #[error("the run id contains {0:?}; only A-Z, a-z, 0-9, '_' and '-' are allowed")]
    InvalidCharacter(char),
}

/// Checks that a run id matches `[A-Za-z0-9_-]{1,48}`.
///
/// ```
/// use ptswarm_msgs::{validate_run_id, RunIdError};
/// assert!(validate_run_id("run-42_a").is_ok());
/// assert_eq!(validate_run_id("a/b"), Err(RunIdError::InvalidCharacter('/')));
/// ```
pub fn validate_run_id(run_id: &str) -> Result<(), RunIdError> {
    if run_id.is_empty() {
        return Err(RunIdError::Empty);
    }
    if let Some(c) = run_id
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || *c == '_' || *c == '-'))
    {
        return Err(RunIdError::InvalidCharacter(c));
    }
    if run_id.len() > MAX_RUN_ID_LEN {
        return Err(RunIdError::TooLong(run_id.len()));
    }
    Ok(())
}

/// A payload of this crate: plain bytes ([`Pod`]: `#[repr(C)]`, no padding, every bit pattern
/// valid), with its cross-language type name and the fields every receiver checks.
///
/// Transports send the payload's bytes ([`bytemuck::bytes_of`]) or place it in shared memory
/// as is; the iceoryx2 transport announces [`Message::TYPE_NAME`] as the service's type name.
pub trait Message: Pod + core::fmt::Debug + PartialEq + Send + Sync + 'static {
    /// The type name foreign clients open the service with (`ptswarm::v1::<Type>`).
    const TYPE_NAME: &'static str;
    /// The `layout_version` field.
    fn layout_version(&self) -> u32;
    /// The `run_tag` field.
    fn run_tag(&self) -> u64;
    /// The tick the payload belongs to (`None` for [`PingMsg`]).
    fn tick(&self) -> Option<u64>;
    /// The vehicle (state, command) or sender (share) index the payload claims, if it has one.
    fn origin(&self) -> Option<u32>;
    /// True when every `f64` field is finite.
    fn finite(&self) -> bool;
}

macro_rules! message {
    ($t:ident, $tick:expr, $origin:expr, $finite:expr) => {
        impl $t {
            /// The type name of this payload (see [`Message::TYPE_NAME`]).
            pub const TYPE_NAME: &'static str = concat!("ptswarm::v1::", stringify!($t));
        }
        impl Message for $t {
            const TYPE_NAME: &'static str = $t::TYPE_NAME;
            fn layout_version(&self) -> u32 {
                self.layout_version
            }
            fn run_tag(&self) -> u64 {
                self.run_tag
            }
            fn tick(&self) -> Option<u64> {
                #[allow(clippy::redundant_closure_call)]
                ($tick)(self)
            }
            fn origin(&self) -> Option<u32> {
                #[allow(clippy::redundant_closure_call)]
                ($origin)(self)
            }
            fn finite(&self) -> bool {
                #[allow(clippy::redundant_closure_call)]
                ($finite)(self)
            }
        }
    };
}

message!(
    StateMsg,
    |m: &StateMsg| Some(m.tick),
    |m: &StateMsg| Some(m.vehicle),
    StateMsg::is_finite
);
message!(
    ClockMsg,
    |m: &ClockMsg| Some(m.tick),
    |_: &ClockMsg| None,
    ClockMsg::is_finite
);
message!(
    ShareMsg,
    |m: &ShareMsg| Some(m.tick),
    |m: &ShareMsg| Some(m.sender),
    ShareMsg::is_finite
);
message!(
    CmdMsg,
    |m: &CmdMsg| Some(m.tick),
    |m: &CmdMsg| Some(m.vehicle),
    CmdMsg::is_finite
);
message!(
    TelemetryMsg,
    |m: &TelemetryMsg| Some(m.tick),
    |_: &TelemetryMsg| None,
    TelemetryMsg::is_finite
);
message!(
    PingMsg,
    |_: &PingMsg| None,
    |_: &PingMsg| None,
    |_: &PingMsg| true
);

/// A process role of a run: names its iceoryx2 node and its wake-up event.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Role {
    /// The plant (clock) process.
    Plant,
    /// The virtual leader process.
    Leader,
    /// Follower *i* (0-based vehicle index).
    Follower(usize),
    /// The launcher.
    Launcher,
    /// The ping-pong benchmark server.
    BenchServer,
    /// The ping-pong benchmark client.
    BenchClient,
    /// Anything else (a monitor, a test fixture); the text must be a valid name segment.
    Tool(&'static str),
}

impl core::fmt::Display for Role {
    /// The role's path below the run prefix: `plant`, `leader`, `uav/<i>`, `launcher`,
    /// `bench/server`, `bench/client` or the tool's text.
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Role::Plant => f.write_str("plant"),
            Role::Leader => f.write_str("leader"),
            Role::Follower(i) => write!(f, "uav/{i}"),
            Role::Launcher => f.write_str("launcher"),
            Role::BenchServer => f.write_str("bench/server"),
            Role::BenchClient => f.write_str("bench/client"),
            Role::Tool(name) => f.write_str(name),
        }
    }
}

/// The iceoryx2 service and node names of one run; all start with `ptswarm/<run-id>/`.
///
/// | name | messaging pattern | payload |
/// |---|---|---|
/// | `ptswarm/<run-id>/uav/<i>/state` | publish-subscribe | [`StateMsg`] |
/// | `ptswarm/<run-id>/uav/<i>/share` | publish-subscribe | [`ShareMsg`] |
/// | `ptswarm/<run-id>/uav/<i>/cmd` | publish-subscribe | [`CmdMsg`] |
/// | `ptswarm/<run-id>/leader/share` | publish-subscribe | [`ShareMsg`] |
/// | `ptswarm/<run-id>/clock` | publish-subscribe | [`ClockMsg`] |
/// | `ptswarm/<run-id>/telemetry` | publish-subscribe | [`TelemetryMsg`] |
/// | `ptswarm/<run-id>/bench/ping`, `.../bench/pong` | publish-subscribe | [`PingMsg`] |
/// | `ptswarm/<run-id>/<role>/wake` | event | none (wake-up only; runs over several hosts) |
///
/// Node names are `ptswarm/<run-id>/<role>`, see [`Role`].
///
/// ```
/// use ptswarm_msgs::{Role, ServiceNames};
/// let names = ServiceNames::new("r1").unwrap();
/// assert_eq!(names.state(3), "ptswarm/r1/uav/3/state");
/// assert_eq!(names.wake(Role::Follower(3)), "ptswarm/r1/uav/3/wake");
/// assert_eq!(names.node_name(Role::Plant), "ptswarm/r1/plant");
/// ```
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct ServiceNames {
    run_id: String,
}

impl ServiceNames {
    /// Names of the run `run_id`, which must pass [`validate_run_id`].
    pub fn new(run_id: &str) -> Result<Self, RunIdError> {
        validate_run_id(run_id)?;
        Ok(Self {
            run_id: run_id.to_owned(),
        })
    }

    /// The run id.
    pub fn run_id(&self) -> &str {
        &self.run_id
    }

    /// The [`run_tag`] of the run id.
    pub fn run_tag(&self) -> u64 {
        run_tag(&self.run_id)
    }

    /// `ptswarm/<run-id>/`: the prefix of every name of the run.
    pub fn prefix(&self) -> String {
        format!("ptswarm/{}/", self.run_id)
    }

    /// `ptswarm/<run-id>/uav/<i>/state`.
    pub fn state(&self, i: usize) -> String {
        format!("ptswarm/{}/uav/{i}/state", self.run_id)
    }

    /// `ptswarm/<run-id>/uav/<i>/share`.
    pub fn share(&self, i: usize) -> String {
        format!("ptswarm/{}/uav/{i}/share", self.run_id)
    }

    /// `ptswarm/<run-id>/uav/<i>/cmd`.
    pub fn cmd(&self, i: usize) -> String {
        format!("ptswarm/{}/uav/{i}/cmd", self.run_id)
    }

    /// `ptswarm/<run-id>/clock`.
    pub fn clock(&self) -> String {
        format!("ptswarm/{}/clock", self.run_id)
    }

    /// `ptswarm/<run-id>/leader/share`.
    pub fn leader_share(&self) -> String {
        format!("ptswarm/{}/leader/share", self.run_id)
    }

    /// `ptswarm/<run-id>/telemetry`.
    pub fn telemetry(&self) -> String {
        format!("ptswarm/{}/telemetry", self.run_id)
    }

    /// `ptswarm/<run-id>/bench/ping`.
    pub fn bench_ping(&self) -> String {
        format!("ptswarm/{}/bench/ping", self.run_id)
    }

    /// `ptswarm/<run-id>/bench/pong`.
    pub fn bench_pong(&self) -> String {
        format!("ptswarm/{}/bench/pong", self.run_id)
    }

    /// `ptswarm/<run-id>/<role>/wake`: the event a process waits on.
    pub fn wake(&self, role: Role) -> String {
        format!("ptswarm/{}/{role}/wake", self.run_id)
    }

    /// `ptswarm/<run-id>/relay`: the iceoryx2 node of a host's relay (no role of the run).
    pub fn relay_node(&self) -> String {
        format!("ptswarm/{}/relay", self.run_id)
    }

    /// `ptswarm/<run-id>/relay/wake`: the event a host's relay waits on; the roles of its host
    /// signal it when they send to a role of another host.
    pub fn relay_wake(&self) -> String {
        format!("ptswarm/{}/relay/wake", self.run_id)
    }

    /// `ptswarm/<run-id>/<role>`: the iceoryx2 node name of a process.
    pub fn node_name(&self, role: Role) -> String {
        format!("ptswarm/{}/{role}", self.run_id)
    }

    /// The role whose [`node_name`](Self::node_name) is `node_name`, for every role but
    /// [`Role::Tool`]; `None` for other names and other runs.
    ///
    /// ```
    /// use ptswarm_msgs::{Role, ServiceNames};
    /// let names = ServiceNames::new("r1").unwrap();
    /// assert_eq!(names.role_of_node("ptswarm/r1/uav/12"), Some(Role::Follower(12)));
    /// assert_eq!(names.role_of_node("ptswarm/r2/plant"), None);
    /// ```
    pub fn role_of_node(&self, node_name: &str) -> Option<Role> {
        let rest = node_name.strip_prefix(&self.prefix())?;
        match rest {
            "plant" => Some(Role::Plant),
            "leader" => Some(Role::Leader),
            "launcher" => Some(Role::Launcher),
            "bench/server" => Some(Role::BenchServer),
            "bench/client" => Some(Role::BenchClient),
            _ => {
                let digits = rest.strip_prefix("uav/")?;
                if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
                    return None;
                }
                digits.parse().ok().map(Role::Follower)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::{align_of, offset_of, size_of};

    #[test]
    fn state_msg_layout_matches_documented_table_works() {
        assert_eq!(size_of::<StateMsg>(), 160);
        assert_eq!(offset_of!(StateMsg, lost_mask), 144);
        assert_eq!(align_of::<StateMsg>(), 8);
        assert_eq!(offset_of!(StateMsg, layout_version), 0);
        assert_eq!(offset_of!(StateMsg, vehicle), 4);
        assert_eq!(offset_of!(StateMsg, run_tag), 8);
        assert_eq!(offset_of!(StateMsg, tick), 16);
        assert_eq!(offset_of!(StateMsg, t), 24);
        assert_eq!(offset_of!(StateMsg, p), 32);
        assert_eq!(offset_of!(StateMsg, v), 56);
        assert_eq!(offset_of!(StateMsg, theta), 80);
        assert_eq!(offset_of!(StateMsg, omega), 104);
        assert_eq!(offset_of!(StateMsg, flags), 128);
        assert_eq!(offset_of!(StateMsg, tick_timeout_ms), 132);
        assert_eq!(offset_of!(StateMsg, stamp_published_ns), 136);
    }

    #[test]
    fn clock_msg_layout_matches_documented_table_works() {
        assert_eq!(size_of::<ClockMsg>(), 40);
        assert_eq!(align_of::<ClockMsg>(), 8);
        assert_eq!(offset_of!(ClockMsg, layout_version), 0);
        assert_eq!(offset_of!(ClockMsg, reserved0), 4);
        assert_eq!(offset_of!(ClockMsg, run_tag), 8);
        assert_eq!(offset_of!(ClockMsg, tick), 16);
        assert_eq!(offset_of!(ClockMsg, t), 24);
        assert_eq!(offset_of!(ClockMsg, stamp_published_ns), 32);
    }

    #[test]
    fn share_msg_layout_matches_documented_table_works() {
        assert_eq!(size_of::<ShareMsg>(), 88);
        assert_eq!(align_of::<ShareMsg>(), 8);
        assert_eq!(offset_of!(ShareMsg, layout_version), 0);
        assert_eq!(offset_of!(ShareMsg, sender), 4);
        assert_eq!(offset_of!(ShareMsg, run_tag), 8);
        assert_eq!(offset_of!(ShareMsg, tick), 16);
        assert_eq!(offset_of!(ShareMsg, x1), 24);
        assert_eq!(offset_of!(ShareMsg, x2), 48);
        assert_eq!(offset_of!(ShareMsg, health), 72);
        assert_eq!(offset_of!(ShareMsg, reserved0), 76);
        assert_eq!(offset_of!(ShareMsg, stamp_published_ns), 80);
    }

    #[test]
    fn cmd_msg_layout_matches_documented_table_works() {
        assert_eq!(size_of::<CmdMsg>(), 328);
        assert_eq!(align_of::<CmdMsg>(), 8);
        assert_eq!(offset_of!(CmdMsg, layout_version), 0);
        assert_eq!(offset_of!(CmdMsg, vehicle), 4);
        assert_eq!(offset_of!(CmdMsg, run_tag), 8);
        assert_eq!(offset_of!(CmdMsg, tick), 16);
        assert_eq!(offset_of!(CmdMsg, thrust), 24);
        assert_eq!(offset_of!(CmdMsg, tau), 32);
        assert_eq!(offset_of!(CmdMsg, tau_cmd), 56);
        assert_eq!(offset_of!(CmdMsg, us), 80);
        assert_eq!(offset_of!(CmdMsg, x2), 104);
        assert_eq!(offset_of!(CmdMsg, x3), 128);
        assert_eq!(offset_of!(CmdMsg, x4), 152);
        assert_eq!(offset_of!(CmdMsg, s), 176);
        assert_eq!(offset_of!(CmdMsg, att_cmd), 200);
        assert_eq!(offset_of!(CmdMsg, health), 224);
        assert_eq!(offset_of!(CmdMsg, reserved0), 228);
        assert_eq!(offset_of!(CmdMsg, stamps), 232);
        assert_eq!(offset_of!(CmdMsg, share_age), 296);
    }

    #[test]
    fn telemetry_msg_layout_matches_documented_table_works() {
        assert_eq!(size_of::<TelemetryMsg>(), 4272);
        assert_eq!(align_of::<TelemetryMsg>(), 8);
        assert_eq!(offset_of!(TelemetryMsg, layout_version), 0);
        assert_eq!(offset_of!(TelemetryMsg, n), 4);
        assert_eq!(offset_of!(TelemetryMsg, run_tag), 8);
        assert_eq!(offset_of!(TelemetryMsg, tick), 16);
        assert_eq!(offset_of!(TelemetryMsg, t), 24);
        assert_eq!(offset_of!(TelemetryMsg, real_time_factor), 32);
        assert_eq!(offset_of!(TelemetryMsg, round_p99_us), 40);
        assert_eq!(offset_of!(TelemetryMsg, p), 48);
        assert_eq!(offset_of!(TelemetryMsg, formation_error), 3120);
        assert_eq!(offset_of!(TelemetryMsg, status), 4144);
    }

    #[test]
    fn ping_msg_layout_matches_documented_table_works() {
        assert_eq!(size_of::<PingMsg>(), 32);
        assert_eq!(align_of::<PingMsg>(), 8);
        assert_eq!(offset_of!(PingMsg, layout_version), 0);
        assert_eq!(offset_of!(PingMsg, reserved0), 4);
        assert_eq!(offset_of!(PingMsg, run_tag), 8);
        assert_eq!(offset_of!(PingMsg, seq), 16);
        assert_eq!(offset_of!(PingMsg, stamp_ns), 24);
    }

    #[test]
    fn type_names_are_stable_works() {
        assert_eq!(StateMsg::TYPE_NAME, "ptswarm::v1::StateMsg");
        assert_eq!(ClockMsg::TYPE_NAME, "ptswarm::v1::ClockMsg");
        assert_eq!(ShareMsg::TYPE_NAME, "ptswarm::v1::ShareMsg");
        assert_eq!(CmdMsg::TYPE_NAME, "ptswarm::v1::CmdMsg");
        assert_eq!(TelemetryMsg::TYPE_NAME, "ptswarm::v1::TelemetryMsg");
        assert_eq!(PingMsg::TYPE_NAME, "ptswarm::v1::PingMsg");
    }

    #[test]
    fn byte_views_round_trip_works() {
        let sut = CmdMsg {
            tick: 42,
            thrust: 1.5,
            ..CmdMsg::default()
        };
        let bytes = bytemuck::bytes_of(&sut);
        assert_eq!(bytes.len(), 328);
        assert_eq!(bytemuck::pod_read_unaligned::<CmdMsg>(bytes), sut);
        assert!(bytemuck::try_pod_read_unaligned::<CmdMsg>(&bytes[1..]).is_err());
    }

    #[test]
    fn defaults_carry_layout_version_works() {
        assert_eq!(StateMsg::default().layout_version, LAYOUT_VERSION);
        assert_eq!(ClockMsg::default().layout_version, LAYOUT_VERSION);
        assert_eq!(ShareMsg::default().layout_version, LAYOUT_VERSION);
        assert_eq!(CmdMsg::default().layout_version, LAYOUT_VERSION);
        assert_eq!(TelemetryMsg::default().layout_version, LAYOUT_VERSION);
        assert_eq!(PingMsg::default().layout_version, LAYOUT_VERSION);
    }

    #[test]
    fn is_finite_detects_every_float_field_works() {
        let mut sut = StateMsg::default();
        assert!(sut.is_finite());
        sut.omega[2] = f64::NAN;
        assert!(!sut.is_finite());

        assert!(ClockMsg::default().is_finite());
        let sut = ClockMsg {
            t: f64::INFINITY,
            ..Default::default()
        };
        assert!(!sut.is_finite());

        let mut sut = ShareMsg::default();
        assert!(sut.is_finite());
        sut.x2[1] = f64::NEG_INFINITY;
        assert!(!sut.is_finite());

        let mut sut = CmdMsg::default();
        assert!(sut.is_finite());
        sut.att_cmd[0] = f64::NAN;
        assert!(!sut.is_finite());
        let sut = CmdMsg {
            thrust: f64::NAN,
            ..Default::default()
        };
        assert!(!sut.is_finite());

        let mut sut = TelemetryMsg::default();
        assert!(sut.is_finite());
        sut.formation_error[127] = f64::NAN;
        assert!(!sut.is_finite());
        let mut sut = TelemetryMsg::default();
        sut.p[64][1] = f64::INFINITY;
        assert!(!sut.is_finite());
    }

    #[test]
    fn run_tag_is_fnv1a_64_works() {
        // Reference values of FNV-1a 64.
        assert_eq!(run_tag(""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(run_tag("a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(run_tag("foobar"), 0x8594_4171_f739_67e8);
        assert_ne!(run_tag("run-1"), run_tag("run-2"));
    }

    #[test]
    fn validate_run_id_works() {
        assert!(validate_run_id("a").is_ok());
        assert!(validate_run_id("Run_2-x").is_ok());
        assert!(validate_run_id(&"x".repeat(48)).is_ok());
        assert_eq!(validate_run_id(""), Err(RunIdError::Empty));
        assert_eq!(
            validate_run_id(&"x".repeat(49)),
            Err(RunIdError::TooLong(49))
        );
        assert_eq!(
            validate_run_id("a b"),
            Err(RunIdError::InvalidCharacter(' '))
        );
        assert_eq!(
            validate_run_id("a/b"),
            Err(RunIdError::InvalidCharacter('/'))
        );
        assert_eq!(validate_run_id("ä"), Err(RunIdError::InvalidCharacter('ä')));
        assert!(ServiceNames::new("a.b").is_err());
    }

    #[test]
    fn service_names_works() {
        let sut = ServiceNames::new("r-1").unwrap();
        assert_eq!(sut.prefix(), "ptswarm/r-1/");
        assert_eq!(sut.state(0), "ptswarm/r-1/uav/0/state");
        assert_eq!(sut.share(7), "ptswarm/r-1/uav/7/share");
        assert_eq!(sut.cmd(12), "ptswarm/r-1/uav/12/cmd");
        assert_eq!(sut.clock(), "ptswarm/r-1/clock");
        assert_eq!(sut.leader_share(), "ptswarm/r-1/leader/share");
        assert_eq!(sut.telemetry(), "ptswarm/r-1/telemetry");
        assert_eq!(sut.wake(Role::Plant), "ptswarm/r-1/plant/wake");
        assert_eq!(sut.wake(Role::Leader), "ptswarm/r-1/leader/wake");
        assert_eq!(sut.wake(Role::Follower(2)), "ptswarm/r-1/uav/2/wake");
        assert_eq!(sut.node_name(Role::Follower(2)), "ptswarm/r-1/uav/2");
        assert_eq!(sut.node_name(Role::Tool("rogue")), "ptswarm/r-1/rogue");
        assert_eq!(sut.bench_ping(), "ptswarm/r-1/bench/ping");
        for role in [
            Role::Plant,
            Role::Leader,
            Role::Follower(0),
            Role::Follower(63),
            Role::Launcher,
            Role::BenchServer,
            Role::BenchClient,
        ] {
            assert_eq!(sut.role_of_node(&sut.node_name(role)), Some(role));
        }
        assert_eq!(sut.role_of_node("ptswarm/r-1/rogue"), None);
        assert_eq!(sut.role_of_node("ptswarm/r-1/uav/"), None);
        assert_eq!(sut.role_of_node("ptswarm/r-1/uav/+1"), None);
        assert_eq!(sut.role_of_node("ptswarm/r-2/uav/1"), None);
        for name in [sut.state(127), sut.node_name(Role::Follower(127))] {
            assert!(name.starts_with(&sut.prefix()));
        }
        // The longest names fit iceoryx2's limits (service 255, node 128 bytes).
        let long = ServiceNames::new(&"x".repeat(48)).unwrap();
        assert!(long.state(usize::MAX).len() <= 255);
        assert!(long.node_name(Role::Follower(usize::MAX)).len() <= 128);
    }
}
