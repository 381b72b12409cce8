//! One follower's controller step, timed in this process: the fixture of the criterion bench
//! `cargo bench -p ptswarm-control --bench follower` ([`RunFixture`]: same controller, state
//! and inputs, restarted every 30 s of simulated time as its `follower_controller_step_30s`),
//! so that `ptswarm bench` reports the figure without cargo.

use std::hint::black_box;
use std::time::Instant;

use ptswarm_control::fixture::RunFixture;

/// Batches timed; the median batch is reported.
pub const BATCHES: usize = 15;

/// The median over [`BATCHES`] batches of `iterations` steps of the time per step, µs.
pub fn controller_step_us(iterations: usize) -> f64 {
    let mut sut = RunFixture::new();
    let iterations = iterations.max(1);
    let mut per_step: Vec<f64> = (0..BATCHES)
        .map(|_| {
            let start = Instant::now();
            for _ in 0..iterations {
                black_box(sut.step());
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
