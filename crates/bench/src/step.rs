//! One follower's controller step, timed in this process: the loop of the criterion bench
//! `cargo bench -p ptswarm-control --bench follower` (same controller, state and inputs), so
//! that `ptswarm bench` reports the figure without cargo.

use std::hint::black_box;
use std::time::Instant;

use ptswarm_control::{ControllerParams, FollowerController, FormationSlot, LeaderTrajectory};
use ptswarm_model::{QuadParams, VehicleState};

/// Batches timed; the median batch is reported.
pub const BATCHES: usize = 15;

/// The median over [`BATCHES`] batches of `iterations` steps of the time per step, µs.
pub fn controller_step_us(iterations: usize) -> f64 {
    let params = ControllerParams::default();
    let slot = FormationSlot {
        delta0: [3.5, 3.5, 2.0],
        delta_inf: [1.0, 1.0, 0.5],
    };
    let mut sut = FollowerController::new(&params, &QuadParams::default(), slot, params.position);
    let leader = LeaderTrajectory::new(Default::default());
    let meas = VehicleState::at_rest([0.5, 0.5, 0.2], 0.2);
    let neighbour = sut.share(1.0, &VehicleState::at_rest([0.4, 0.6, 0.1], 0.1));
    let mut t = 0.0;
    let iterations = iterations.max(1);
    let mut per_step: Vec<f64> = (0..BATCHES)
        .map(|_| {
            let start = Instant::now();
            for _ in 0..iterations {
                t += 1e-3;
                let own = sut.share(t, &meas);
                black_box(sut.step(
                    t,
                    1e-3,
                    black_box(&meas),
                    &own,
                    &[neighbour],
                    Some(&leader.share(t)),
                ));
            }
            start.elapsed().as_secs_f64() * 1e6 / iterations as f64
        })
        .collect();
    per_step.sort_by(f64::total_cmp);
    per_step[BATCHES / 2]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn controller_step_is_timed_works() {
        let us = controller_step_us(50);
        assert!(us.is_finite() && us > 0.0, "{us}");
    }
}
