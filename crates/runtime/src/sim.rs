//! The single-process reference run: plant, leader and every follower by direct calls, in the
//! same order and with the same code as the multi-process swarm. Neighbour shares go through
//! each follower's [`NeighbourInbox`] (the `[network]` model and the zero-order hold), exactly
//! as in the follower process.

use ptswarm_control::{FollowerOutput, Share};
use ptswarm_scenario::{Neighbour, Scenario};
use ptswarm_trace::record::{VehicleStatus, STAGE_COUNT};

use crate::core::{tick_time, FollowerRole, LeaderRole, PlantCore};
use crate::network::{hold_when_starved, NeighbourInbox};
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
    let mut inboxes: Vec<NeighbourInbox> =
        (0..n).map(|i| NeighbourInbox::new(scenario, i)).collect();
    let mut anchors: Vec<Option<Share>> = vec![None; n];
    let mut ages = vec![[0u32; crate::network::SHARE_AGE_SLOTS]; n];
    for tick in 0..scenario.ticks() {
        let t = tick_time(tick, dt);
        let leader_share = leader.share(t);
        for (i, f) in followers.iter().enumerate() {
            shares[i] = f.share(t, &plant.states[i]);
        }
        for (i, f) in followers.iter_mut().enumerate() {
            let inbox = &mut inboxes[i];
            inbox.begin_tick(tick);
            for (k, nb) in f.in_neighbours.iter().enumerate() {
                if inbox.expects(k) {
                    inbox.receive(
                        k,
                        match nb {
                            Neighbour::Leader => leader_share,
                            Neighbour::Follower(j) => shares[*j],
                        },
                    );
                }
            }
            neighbour_buf.clear();
            let mut leader_used = None;
            for (nb, used) in f.in_neighbours.iter().zip(inbox.select()) {
                match (nb, used) {
                    (Neighbour::Leader, Some(u)) => leader_used = Some(u.share),
                    (Neighbour::Follower(_), Some(u)) => neighbour_buf.push(u.share),
                    (_, None) => {}
                }
            }
            if let Some(a) = hold_when_starved(inbox.starved(), &shares[i], &mut anchors[i]) {
                leader_used = Some(a);
            }
            ages[i] = inbox.ages();
            let meas = plant.states[i];
            let outer = f.outer(t, &meas, &shares[i], &neighbour_buf, leader_used.as_ref());
            cmds[i] = f.inner(t, dt, &meas, &outer);
        }
        let mut record = plant.step(&cmds, &status, &stamps);
        for (v, a) in record.vehicles.iter_mut().zip(&ages) {
            v.share_age = *a;
        }
        outputs.observe(&record)?;
        progress(tick);
    }
    outputs.finish(plant.tick, serde_json::json!({}))
}
