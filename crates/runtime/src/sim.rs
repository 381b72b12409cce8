//! The single-process reference run: plant, leader and every follower by direct calls, in the
//! same order and with the same code as the multi-process swarm.

use ptswarm_control::{FollowerOutput, Share};
use ptswarm_topology::{Neighbour, Scenario};
use ptswarm_trace::record::{VehicleStatus, STAGE_COUNT};

use crate::core::{tick_time, FollowerRole, LeaderRole, PlantCore};
use crate::output::{RunInfo, RunOutputs};
use crate::RunError;

/// Runs `scenario` in one process and writes the run's outputs to `out` (see [`RunOutputs`]).
/// `progress` is called after every tick with the tick number.
pub fn run_sim(
    scenario: &Scenario,
    out: &std::path::Path,
    mut progress: impl FnMut(u64),
) -> Result<ptswarm_eval::RunSummary, RunError> {
    let n = scenario.followers.len();
    let dt = scenario.dt;
    let leader = LeaderRole::new(scenario);
    let mut followers: Vec<FollowerRole> = (0..n).map(|i| FollowerRole::new(scenario, i)).collect();
    let mut plant = PlantCore::new(scenario);
    let info = RunInfo {
        mode: "sim".into(),
        run_id: "sim".into(),
    };
    let mut outputs = RunOutputs::create(scenario, out, &info)?;
    let status = vec![VehicleStatus::Active; n];
    let stamps = vec![[0u64; STAGE_COUNT]; n];
    let mut cmds = vec![FollowerOutput::default(); n];
    let mut shares = vec![Share::default(); n];
    let mut neighbour_buf: Vec<Share> = Vec::with_capacity(n);
    for tick in 0..scenario.ticks() {
        let t = tick_time(tick, dt);
        let leader_share = leader.share(t);
        for (i, f) in followers.iter().enumerate() {
            shares[i] = f.share(t, &plant.states[i]);
        }
        for (i, f) in followers.iter_mut().enumerate() {
            neighbour_buf.clear();
            let mut hears_leader = false;
            for nb in &f.in_neighbours {
                match nb {
                    Neighbour::Leader => hears_leader = true,
                    Neighbour::Follower(j) => neighbour_buf.push(shares[*j]),
                }
            }
            let meas = plant.states[i];
            let outer = f.outer(
                t,
                &meas,
                &shares[i],
                &neighbour_buf,
                hears_leader.then_some(&leader_share),
            );
            cmds[i] = f.inner(t, dt, &meas, &outer);
        }
        let record = plant.step(&cmds, &status, &stamps);
        outputs.observe(&record)?;
        progress(tick);
    }
    outputs.finish(plant.tick, serde_json::json!({}))
}
