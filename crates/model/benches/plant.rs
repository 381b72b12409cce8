//! Criterion benchmark: one RK4 plant step for a swarm of 4 vehicles.
use criterion::{black_box, criterion_group, criterion_main, Criterion};
use ptswarm_model::{DisturbanceParams, Input, QuadParams, Quadrotor, VehicleState};

fn plant_step_4_vehicles(c: &mut Criterion) {
    let quad = Quadrotor::new(QuadParams::default(), DisturbanceParams::default());
    let mut xs = [VehicleState::at_rest([0.0, 0.0, 1.0], 0.1); 4];
    let u = Input {
        thrust: 5.0,
        tau: [0.01, -0.01, 0.001],
    };
    c.bench_function("plant_step_4_vehicles", |b| {
        b.iter(|| {
            for x in xs.iter_mut() {
                *x = quad.step(black_box(1.0), 1e-3, x, black_box(&u)).state;
            }
        })
    });
}

criterion_group!(benches, plant_step_4_vehicles);
criterion_main!(benches);
