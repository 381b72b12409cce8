//! Criterion benchmark: one follower's full controller step (outer + inner loop + observers).
use criterion::{black_box, criterion_group, criterion_main, Criterion};
use ptswarm_control::{ControllerParams, FollowerController, FormationSlot, LeaderTrajectory};
use ptswarm_model::{QuadParams, VehicleState};

fn follower_step(c: &mut Criterion) {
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
    c.bench_function("follower_controller_step", |b| {
        b.iter(|| {
            t += 1e-3;
            let own = sut.share(t, &meas);
            black_box(sut.step(
                t,
                1e-3,
                black_box(&meas),
                &own,
                &[neighbour],
                Some(&leader.share(t)),
            ))
        })
    });
}

criterion_group!(benches, follower_step);
criterion_main!(benches);
