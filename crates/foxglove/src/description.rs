//! [`RunDescription`]: what a recording needs to know about a run besides its ticks.

use ptswarm_scenario::{Neighbour, Scenario};
use ptswarm_trace::record::TraceHeader;

/// The identity and communication graph of a run, written into the MCAP metadata and drawn
/// in `/scene`.
#[derive(Debug, Clone, PartialEq)]
pub struct RunDescription {
    /// Scenario name.
    pub scenario: String,
    /// "sim" or "launch".
    pub mode: String,
    /// "proposed" or "fixed-time".
    pub protocol: String,
    /// Run id (service namespace) or "sim".
    pub run_id: String,
    /// Integration step (s); log time of tick k is `k * dt` after [`SIM_EPOCH_NS`](crate::SIM_EPOCH_NS).
    pub dt: f64,
    /// Follower names, in vehicle-index order (also their frame ids in `/tf`).
    pub followers: Vec<String>,
    /// In-neighbours of each follower (the edges drawn in `/scene`); empty lists when the
    /// graph is unknown (a run exported without its scenario).
    pub in_neighbours: Vec<Vec<Neighbour>>,
    /// Rotor arm length (m), for the drawn airframe.
    pub arm: f64,
}

impl RunDescription {
    /// The description of a run of `scenario`.
    pub fn from_scenario(scenario: &Scenario, mode: &str, run_id: &str) -> Self {
        Self {
            scenario: scenario.name.clone(),
            mode: mode.to_string(),
            protocol: scenario.protocol.as_str().to_string(),
            run_id: run_id.to_string(),
            dt: scenario.dt,
            followers: scenario.followers.iter().map(|f| f.name.clone()).collect(),
            in_neighbours: scenario.neighbour_lists(),
            arm: scenario.quad.arm,
        }
    }

    /// The description of a recorded run from its trace header, with the graph of `scenario`
    /// when given (the trace does not hold the graph).
    pub fn from_header(header: &TraceHeader, scenario: Option<&Scenario>) -> Self {
        let n = header.followers.len();
        Self {
            scenario: header.scenario.clone(),
            mode: header.mode.clone(),
            protocol: header.protocol.clone(),
            run_id: header.run_id.clone(),
            dt: header.dt,
            followers: header.followers.clone(),
            in_neighbours: scenario
                .map(|s| s.neighbour_lists())
                .unwrap_or_else(|| vec![Vec::new(); n]),
            arm: scenario.map_or(DEFAULT_ARM, |s| s.quad.arm),
        }
    }

    /// Number of (directed) edges of the graph, leader edges included.
    pub fn edge_count(&self) -> usize {
        self.in_neighbours.iter().map(Vec::len).sum()
    }
}

/// Arm length drawn when the scenario is unknown (Table 1's 0.225 m).
pub const DEFAULT_ARM: f64 = 0.225;
