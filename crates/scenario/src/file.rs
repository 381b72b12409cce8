//! The scenario file exactly as written (serde structs), before names are resolved and values
//! checked. Every table rejects unknown keys; every table but `[scenario]` and `[[follower]]`
//! defaults to the paper's values.

use serde::Deserialize;

use ptswarm_control::params::{
    AttitudeGains, EsoGains, FixedTimeGains, FormationParams, LeaderParams, PositionGains,
    Protocol, PtesoGains, Readings,
};
use ptswarm_model::params::{DisturbanceParams, QuadParams};

use crate::network::{GilbertElliott, Jitter};
use crate::run::RunSettings;

/// The whole file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawFile {
    pub(crate) scenario: RawScenario,
    #[serde(default)]
    pub(crate) leader: LeaderParams,
    #[serde(default)]
    pub(crate) plant: QuadParams,
    #[serde(default)]
    pub(crate) disturbance: DisturbanceParams,
    #[serde(default)]
    pub(crate) formation: FormationParams,
    #[serde(default)]
    pub(crate) position: PositionGains,
    #[serde(default)]
    pub(crate) eso: EsoGains,
    #[serde(default)]
    pub(crate) attitude: AttitudeGains,
    #[serde(default)]
    pub(crate) pteso: PtesoGains,
    #[serde(default)]
    pub(crate) fixed_time: FixedTimeGains,
    #[serde(default)]
    pub(crate) readings: Readings,
    #[serde(default)]
    pub(crate) run: RunSettings,
    #[serde(default)]
    pub(crate) network: RawNetwork,
    #[serde(default)]
    pub(crate) follower: Vec<RawFollower>,
    #[serde(default)]
    pub(crate) host: Vec<RawHost>,
    #[serde(default)]
    pub(crate) placement: Option<RawPlacement>,
}

/// One `[[host]]`: a machine of a multi-host run.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawHost {
    pub(crate) name: String,
    #[serde(default)]
    pub(crate) listen: Option<String>,
    #[serde(default)]
    pub(crate) connect: Option<String>,
    #[serde(default)]
    pub(crate) relay: bool,
}

/// `[placement]`: where the plant and the leader run (default: the first host).
#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawPlacement {
    #[serde(default)]
    pub(crate) plant: Option<String>,
    #[serde(default)]
    pub(crate) leader: Option<String>,
}

/// `[scenario]`: `name` is required, the rest defaults to the paper scenario.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawScenario {
    pub(crate) name: String,
    #[serde(default)]
    pub(crate) protocol: Protocol,
    #[serde(default = "default_dt")]
    pub(crate) dt: f64,
    #[serde(default = "default_duration")]
    pub(crate) duration: f64,
}

/// Paper default step: 1 ms (model doc section 1).
pub(crate) const DEFAULT_DT: f64 = 0.001;
/// Paper default duration: 30 s (Sec. 4.1).
pub(crate) const DEFAULT_DURATION: f64 = 30.0;

fn default_dt() -> f64 {
    DEFAULT_DT
}

fn default_duration() -> f64 {
    DEFAULT_DURATION
}

/// One `[[follower]]`: everything but `yaw0` and `k` is required.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawFollower {
    pub(crate) name: String,
    pub(crate) p0: [f64; 3],
    #[serde(default)]
    pub(crate) yaw0: f64,
    pub(crate) delta0: [f64; 3],
    pub(crate) delta_inf: [f64; 3],
    pub(crate) neighbours: Vec<String>,
    #[serde(default)]
    pub(crate) k: Option<f64>,
    #[serde(default)]
    pub(crate) host: Option<String>,
}

/// The impairment keys shared by `[network]` and `[[network.edge]]` (all optional).
#[derive(Debug, Default, Clone, Copy)]
pub(crate) struct RawImpairment {
    pub(crate) delay_ms: Option<f64>,
    pub(crate) delay_ticks: Option<u64>,
    pub(crate) jitter: Option<Jitter>,
    pub(crate) loss: Option<f64>,
    pub(crate) burst: Option<GilbertElliott>,
}

/// `[network]`: absent = no impairment.
#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawNetwork {
    #[serde(default)]
    pub(crate) seed: u64,
    #[serde(default)]
    pub(crate) leader: bool,
    #[serde(default)]
    pub(crate) start_s: f64,
    #[serde(default)]
    pub(crate) delay_ms: Option<f64>,
    #[serde(default)]
    pub(crate) delay_ticks: Option<u64>,
    #[serde(default)]
    pub(crate) jitter: Option<Jitter>,
    #[serde(default)]
    pub(crate) loss: Option<f64>,
    #[serde(default)]
    pub(crate) burst: Option<GilbertElliott>,
    #[serde(default)]
    pub(crate) edge: Vec<RawEdge>,
}

impl RawNetwork {
    /// The impairment keys of the table itself.
    pub(crate) fn impairment(&self) -> RawImpairment {
        RawImpairment {
            delay_ms: self.delay_ms,
            delay_ticks: self.delay_ticks,
            jitter: self.jitter,
            loss: self.loss,
            burst: self.burst,
        }
    }
}

/// One `[[network.edge]]` override.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawEdge {
    pub(crate) from: String,
    pub(crate) to: String,
    #[serde(default)]
    pub(crate) delay_ms: Option<f64>,
    #[serde(default)]
    pub(crate) delay_ticks: Option<u64>,
    #[serde(default)]
    pub(crate) jitter: Option<Jitter>,
    #[serde(default)]
    pub(crate) loss: Option<f64>,
    #[serde(default)]
    pub(crate) burst: Option<GilbertElliott>,
}

impl RawEdge {
    /// The impairment keys of the override.
    pub(crate) fn impairment(&self) -> RawImpairment {
        RawImpairment {
            delay_ms: self.delay_ms,
            delay_ticks: self.delay_ticks,
            jitter: self.jitter,
            loss: self.loss,
            burst: self.burst,
        }
    }
}
