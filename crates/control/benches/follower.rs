//! Criterion benchmark: one follower's full controller step (outer + inner loop + observers),
//! on the fixture `ptswarm bench` times too ([`ptswarm_control::fixture::StepFixture`]).
//!
//! `follower_controller_step` steps one fixture for as long as criterion runs (t grows to
//! thousands of seconds with the measurement held: the x and y position-ESO states end up
//! subnormal, which makes their arithmetic slow). `follower_controller_step_30s` times the same
//! step on a fixture started afresh every 30 000 steps, the paper's 30 s at 1 kHz
//! ([`RunFixture`]), so its figure is the mean over one run's phases (t < tf of the PTESO,
//! t < T of the formation, after): the figure `ptswarm bench` reports.
use criterion::{black_box, criterion_group, criterion_main, Criterion};
use ptswarm_control::fixture::{RunFixture, StepFixture};

fn follower_step(c: &mut Criterion) {
    let mut sut = StepFixture::new();
    c.bench_function("follower_controller_step", |b| {
        b.iter(|| black_box(sut.step()))
    });
    let mut sut = RunFixture::new();
    c.bench_function("follower_controller_step_30s", |b| {
        b.iter(|| black_box(sut.step()))
    });
}

criterion_group!(benches, follower_step);
criterion_main!(benches);
