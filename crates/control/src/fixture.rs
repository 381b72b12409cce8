//! The fixture of the controller-step benchmark, shared by the criterion bench
//! (`cargo bench -p ptswarm-control --bench follower`) and `ptswarm bench`'s controller-step row,
//! so both time the same controller, state and inputs.
//!
//! [`StepFixture`] holds its measurement: stepped far beyond a run (criterion's default loop
//! reaches thousands of seconds), the x and y position-ESO states decay to subnormal numbers,
//! whose arithmetic is slow, a regime no run of the paper reaches. [`RunFixture`] restarts it
//! every [`RUN_STEPS`], so its mean step is the mean over one run's phases (t < tf of the
//! PTESO, t < T of the formation, after): the figure `ptswarm bench` reports.

use crate::{
    ControllerParams, FollowerController, FollowerOutput, FormationSlot, LeaderTrajectory, Share,
};
use ptswarm_model::{QuadParams, VehicleState};

/// One follower with the paper's parameters, a fixed measurement, one neighbour and the leader;
/// each [`step`](Self::step) advances time by 1 ms and runs share + outer + inner.
#[derive(Debug, Clone)]
pub struct StepFixture {
    sut: FollowerController,
    leader: LeaderTrajectory,
    meas: VehicleState,
    neighbour: Share,
    t: f64,
}

impl Default for StepFixture {
    fn default() -> Self {
        Self::new()
    }
}

impl StepFixture {
    /// The fixture at `t = 0`.
    pub fn new() -> Self {
        let params = ControllerParams::default();
        let slot = FormationSlot {
            delta0: [3.5, 3.5, 2.0],
            delta_inf: [1.0, 1.0, 0.5],
        };
        let sut = FollowerController::new(&params, &QuadParams::default(), slot, params.position);
        let neighbour = sut.share(1.0, &VehicleState::at_rest([0.4, 0.6, 0.1], 0.1));
        Self {
            sut,
            leader: LeaderTrajectory::new(Default::default()),
            meas: VehicleState::at_rest([0.5, 0.5, 0.2], 0.2),
            neighbour,
            t: 0.0,
        }
    }

    /// One timed step: `t += 1 ms`, the follower's own share, then [`FollowerController::step`]
    /// with the neighbour's and the leader's shares.
    #[inline]
    pub fn step(&mut self) -> FollowerOutput {
        self.t += 1e-3;
        let t = self.t;
        let own = self.sut.share(t, &self.meas);
        self.sut.step(
            t,
            1e-3,
            std::hint::black_box(&self.meas),
            &own,
            &[self.neighbour],
            Some(&self.leader.share(t)),
        )
    }
}

/// Steps of the paper's run: 30 s at dt = 1 ms.
pub const RUN_STEPS: u32 = 30_000;

/// A [`StepFixture`] started afresh every [`RUN_STEPS`] steps (see the module docs).
#[derive(Debug, Clone, Default)]
pub struct RunFixture {
    sut: StepFixture,
    steps: u32,
}

impl RunFixture {
    /// The fixture at `t = 0`.
    pub fn new() -> Self {
        Self::default()
    }

    /// One [`StepFixture::step`], after a restart when the run's [`RUN_STEPS`] are done.
    #[inline]
    pub fn step(&mut self) -> FollowerOutput {
        if self.steps == RUN_STEPS {
            self.sut = StepFixture::new();
            self.steps = 0;
        }
        self.steps += 1;
        self.sut.step()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_fixture_restarts_after_one_run_works() {
        let mut sut = RunFixture::new();
        let mut reference = StepFixture::new();
        let first = sut.step();
        assert_eq!(first, reference.step());
        for _ in 1..RUN_STEPS {
            sut.step();
        }
        // Step RUN_STEPS + 1 is the first step of a fresh run, not t = 30.001 s.
        assert_eq!(sut.step(), first);
    }
}
