//! [`RunSettings`]: the `[run]` table, runtime behaviour that is not part of the paper.

use serde::{Deserialize, Serialize};

/// The scenario's `[run] wait` setting: how every process waits for the next tick of the
/// lock-step barrier (the transport's `ptswarm_transport::WaitStrategy`, with the hybrid
/// spin time given separately as `hybrid_spin_us`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum WaitSetting {
    /// Busy-poll without ever giving up the core: lowest latency, burns a core per process.
    Spin,
    /// Poll, calling `sched_yield` between polls: lets other processes run on a shared core.
    Yield,
    /// Block on an event notification until woken: cheapest, adds a wake-up latency per tick.
    Block,
    /// Yield for `hybrid_spin_us` microseconds, then block.
    Hybrid,
    /// Time-triggered (paced runs): sleep until just before the input is due, then poll.
    Timed,
    /// Chosen per run from the pacing and the processes per CPU (the default): in lock-step
    /// `yield`, or `block` under SCHED_FIFO beyond 8 processes per CPU where permitted;
    /// `timed` for a small paced swarm, `block` for a larger one.
    #[default]
    Auto,
}

/// What the plant applies to a follower it has declared hung (no command within
/// `tick_timeout_ms`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Failsafe {
    /// The vehicle's own autopilot lands it: holds the x-y and heading of the moment of loss,
    /// descends at a fixed rate and stops its motors on the ground `z = 0`
    /// (`ptswarm_model::failsafe::Land`; the default).
    #[default]
    Land,
    /// The vehicle's own autopilot holds the position and heading of the moment of loss
    /// (`ptswarm_model::failsafe::PositionHold`).
    PositionHold,
    /// Keep applying the last thrust and torques received from the follower: the vehicle
    /// flies on blind, possibly into the others.
    Hold,
    /// Cut the motors: zero thrust and torque; the vehicle falls.
    Cut,
    /// Level hover: thrust `m g`, zero torques.
    Hover,
}

impl Failsafe {
    /// The spelling in the scenario file and in `summary.json`.
    pub fn as_str(self) -> &'static str {
        match self {
            Failsafe::Land => "land",
            Failsafe::PositionHold => "position-hold",
            Failsafe::Hold => "hold",
            Failsafe::Cut => "cut",
            Failsafe::Hover => "hover",
        }
    }
}

/// What a follower uses as the leader's state when leader samples stop arriving.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum LeaderLoss {
    /// Keep the last received leader position, with zero velocity (the default).
    #[default]
    Hold,
    /// Propagate the last received leader position with its last velocity.
    Extrapolate,
}

/// What a paced plant does after a tick ran so late that the start of the next tick's period
/// has passed as well (a stall: the VM's host took the CPU, a long kernel path).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Overrun {
    /// Skip the periods that passed, as cyclictest does (the default): the next tick starts
    /// at once, scheduled at the start of the period it starts in, and the ticks after it keep
    /// the period's phase. A stall of k periods costs one late tick, not k + 1; the
    /// simulation falls behind the wall clock by the skipped periods (`latency.json`
    /// `pacing.skipped_periods`). Bit-identical to `catch-up`: the plant steps the same ticks.
    #[default]
    Skip,
    /// Keep every tick's absolute schedule (tick k at tick 1's start + (k - 1) periods): the
    /// ticks after a stall start at once, back to back, until the schedule has caught up, and
    /// each of them ends after its successor was due.
    CatchUp,
}

impl Overrun {
    /// Every policy, in the order `--help` lists them.
    pub const ALL: [Overrun; 2] = [Overrun::Skip, Overrun::CatchUp];

    /// The spelling in the scenario file, on the command line and in `latency.json`.
    pub fn as_str(self) -> &'static str {
        match self {
            Overrun::Skip => "skip",
            Overrun::CatchUp => "catch-up",
        }
    }

    /// The policy spelled `name` ([`Overrun::as_str`]), if any.
    pub fn from_name(name: &str) -> Option<Overrun> {
        Overrun::ALL.into_iter().find(|o| o.as_str() == name)
    }
}

/// The `[run]` table: how the runtime paces, records and supervises a run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunSettings {
    /// How every process waits at the tick barrier (default [`WaitSetting::Auto`]).
    pub wait: WaitSetting,
    /// Spin time before blocking with [`WaitSetting::Hybrid`], in microseconds (default 50).
    pub hybrid_spin_us: u64,
    /// Record every n-th tick to the trace (default 1 = every tick; must be >= 1).
    pub record_every: u64,
    /// Write the trace files (`trace.bin`, `trace.csv`) at all (default true). With `false` a
    /// run writes only `summary.json` (digest and figures over every tick, as always): what
    /// `ptswarm sweep` uses unless `--keep-traces`.
    pub trace: bool,
    /// The plant declares a follower hung when its command for a tick has not arrived after
    /// this many milliseconds (default 500; must be > 0), and applies `failsafe`.
    pub tick_timeout_ms: f64,
    /// What the plant applies to a lost follower's vehicle (default [`Failsafe::Land`]).
    pub failsafe: Failsafe,
    /// What followers do when the leader stops publishing (default [`LeaderLoss::Hold`]).
    pub leader_loss: LeaderLoss,
    /// Publish a telemetry sample every n-th tick (default 50; 0 = no telemetry).
    pub telemetry_every: u64,
    /// Pace the run at this tick rate in Hz (must be > 0); absent = lock-step as fast as
    /// possible (the default).
    pub rate_hz: Option<f64>,
    /// Paced: what the plant does after a stall (default [`Overrun::Skip`]).
    pub overrun: Overrun,
    /// Write `trace.mcap` (the Foxglove recording) beside `trace.bin` (default true).
    pub mcap: bool,
    /// Record one tick in `mcap_every` into `trace.mcap` (default 1 = every tick; must be
    /// >= 1). The 3-D scene is recorded every 50 ticks whatever this is.
    pub mcap_every: u64,
}

impl Default for RunSettings {
    fn default() -> Self {
        Self {
            wait: WaitSetting::Auto,
            hybrid_spin_us: 50,
            record_every: 1,
            trace: true,
            tick_timeout_ms: 500.0,
            failsafe: Failsafe::Land,
            leader_loss: LeaderLoss::Hold,
            telemetry_every: 50,
            rate_hz: None,
            overrun: Overrun::Skip,
            mcap: true,
            mcap_every: 1,
        }
    }
}
