//! Criterion benchmark: one follower's full controller step (outer + inner loop + observers),
//! on the fixture `ptswarm bench` times too ([`ptswarm_control::fixture::StepFixture`]).
use criterion::{black_box, criterion_group, criterion_main, Criterion};
use ptswarm_control::fixture::StepFixture;

fn follower_step(c: &mut Criterion) {
    let mut sut = StepFixture::new();
    c.bench_function("follower_controller_step", |b| {
        b.iter(|| black_box(sut.step()))
    });
}

criterion_group!(benches, follower_step);
criterion_main!(benches);
