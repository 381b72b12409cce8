//! [`NetworkSettings`]: the `[network]` table, a seeded model of what the communication graph
//! does to the neighbour shares — fixed delay, random jitter, independent and bursty
//! (Gilbert-Elliott) loss — with per-edge overrides in `[[network.edge]]`.
//!
//! ```toml
//! [network]
//! seed = 7                 # drives every random draw (default 0)
//! leader = false           # also impair the leader's share (default false)
//! start_s = 0.0            # the network is ideal before this time (default 0: from the start)
//! delay_ms = 20.0          # fixed delay, a whole number of ticks (or delay_ticks = 20)
//! jitter = { dist = "uniform", min_ms = 0.0, max_ms = 5.0 }  # or "exponential" (mean_ms),
//!                          # "normal" (mean_ms, std_ms, clipped at 0), "none" (the default)
//! loss = 0.1               # independent loss probability per share
//! burst = { p_gb = 0.01, p_bg = 0.3, loss_good = 0.0, loss_bad = 1.0 }  # Gilbert-Elliott
//!
//! [[network.edge]]         # an override: only the keys given replace the [network] values
//! from = "F1"
//! to = "F3"
//! loss = 1.0
//! ```
//!
//! Everything absent means no impairment: a scenario without `[network]` behaves exactly as
//! before. The model itself (who receives which share when) lives in the runtime; this module
//! only describes and validates it.

use serde::{Deserialize, Serialize};

use crate::graph::Neighbour;

/// Random extra delay added to the fixed delay of each share, in milliseconds (rounded to the
/// nearest tick when drawn).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(tag = "dist", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Jitter {
    /// No jitter (the default).
    #[default]
    None,
    /// Uniform on `[min_ms, max_ms]`.
    Uniform {
        /// Lower bound (ms, >= 0).
        min_ms: f64,
        /// Upper bound (ms, >= `min_ms`).
        max_ms: f64,
    },
    /// Exponential with mean `mean_ms` (ms, > 0).
    Exponential {
        /// Mean (ms).
        mean_ms: f64,
    },
    /// Normal with mean `mean_ms` and standard deviation `std_ms`, negative draws clipped to 0.
    Normal {
        /// Mean (ms, >= 0).
        mean_ms: f64,
        /// Standard deviation (ms, >= 0).
        std_ms: f64,
    },
}

impl Jitter {
    /// The name used in the file (`dist = "..."`).
    pub fn name(&self) -> &'static str {
        match self {
            Jitter::None => "none",
            Jitter::Uniform { .. } => "uniform",
            Jitter::Exponential { .. } => "exponential",
            Jitter::Normal { .. } => "normal",
        }
    }

    /// A typical extra delay (ms): the upper bound of a uniform, the mean otherwise.
    pub fn typical_ms(&self) -> f64 {
        match *self {
            Jitter::None => 0.0,
            Jitter::Uniform { max_ms, .. } => max_ms,
            Jitter::Exponential { mean_ms } => mean_ms,
            Jitter::Normal { mean_ms, .. } => mean_ms,
        }
    }
}

/// Gilbert-Elliott bursty loss: a two-state Markov chain per edge, stepped once per tick,
/// starting in the good state.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GilbertElliott {
    /// Probability of going from good to bad at a tick.
    pub p_gb: f64,
    /// Probability of going from bad to good at a tick.
    pub p_bg: f64,
    /// Loss probability in the good state (default 0).
    #[serde(default)]
    pub loss_good: f64,
    /// Loss probability in the bad state (default 1).
    #[serde(default = "one")]
    pub loss_bad: f64,
}

fn one() -> f64 {
    1.0
}

impl GilbertElliott {
    /// The long-run fraction of shares lost: `pi_bad loss_bad + pi_good loss_good`.
    pub fn mean_loss(&self) -> f64 {
        let s = self.p_gb + self.p_bg;
        if s <= 0.0 {
            return self.loss_good;
        }
        let bad = self.p_gb / s;
        bad * self.loss_bad + (1.0 - bad) * self.loss_good
    }
}

/// What one directed edge does to the shares sent over it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Impairment {
    /// Fixed delay (ticks): the share sent at tick `k` arrives at `k + delay_ticks` (+ jitter).
    pub delay_ticks: u64,
    /// Random extra delay.
    pub jitter: Jitter,
    /// Independent loss probability of each share.
    pub loss: f64,
    /// Bursty loss, on top of `loss` (a share is lost if either loses it).
    pub burst: Option<GilbertElliott>,
}

impl Impairment {
    /// No delay, no jitter, no loss.
    pub const NONE: Impairment = Impairment {
        delay_ticks: 0,
        jitter: Jitter::None,
        loss: 0.0,
        burst: None,
    };

    /// True when the edge delivers every share in the tick it was sent.
    pub fn is_none(&self) -> bool {
        self.delay_ticks == 0
            && self.jitter == Jitter::None
            && self.loss == 0.0
            && self.burst.is_none()
    }
}

/// One `[[network.edge]]` override, resolved: the edge `from -> to` and its impairment (the
/// `[network]` values with the override's keys replaced).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EdgeOverride {
    /// Sender (the leader or a follower).
    pub from: Neighbour,
    /// Receiving follower (vehicle index).
    pub to: usize,
    /// What the edge does.
    pub impairment: Impairment,
}

/// The `[network]` table, resolved and validated.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct NetworkSettings {
    /// Seed of every random draw of the model.
    pub seed: u64,
    /// Whether the `[network]` values also apply to the leader's edges (overrides of a leader
    /// edge always apply).
    pub impair_leader: bool,
    /// Shares sent before this tick are delivered at once, unimpaired (`start_s / dt`): the
    /// network degrades at `start_s` instead of from the first tick.
    pub start_tick: u64,
    /// The `[network]` values: every follower-to-follower edge without an override.
    pub default: Impairment,
    /// The `[[network.edge]]` overrides, in file order.
    pub edges: Vec<EdgeOverride>,
}

impl NetworkSettings {
    /// What the edge `from -> to` does to its shares.
    pub fn edge(&self, from: Neighbour, to: usize) -> Impairment {
        if let Some(e) = self.edges.iter().find(|e| e.from == from && e.to == to) {
            return e.impairment;
        }
        match from {
            Neighbour::Leader if !self.impair_leader => Impairment::NONE,
            _ => self.default,
        }
    }

    /// True when no edge is impaired (the run is the ideal lock-step of old).
    pub fn is_ideal(&self) -> bool {
        self.default.is_none() && self.edges.iter().all(|e| e.impairment.is_none())
    }
}
