//! Classic fixed-step 4th-order Runge-Kutta on fixed-size arrays, inputs held over the step.

/// One RK4 step of `x' = f(t, x)` from `t` to `t + dt`.
///
/// The evaluation order is fixed, so the same inputs give bit-identical outputs on any call site.
pub fn rk4_step<const N: usize>(
    t: f64,
    dt: f64,
    x: &[f64; N],
    mut f: impl FnMut(f64, &[f64; N]) -> [f64; N],
) -> [f64; N] {
    rk4_step_staged(t, dt, x, |_, s, x| f(s, x))
}

/// [`rk4_step`] with the stage, `0..4`, passed to `f` before its time: the stages are evaluated
/// at `t`, `t + dt/2`, `t + dt/2` and `t + dt` ([`RK4_STAGE_TIME`] indexes those three times),
/// so `f` can look up values it computed once per time. The same operations as [`rk4_step`].
pub fn rk4_step_staged<const N: usize>(
    t: f64,
    dt: f64,
    x: &[f64; N],
    mut f: impl FnMut(usize, f64, &[f64; N]) -> [f64; N],
) -> [f64; N] {
    let h2 = 0.5 * dt;
    let k1 = f(0, t, x);
    let x2 = axpy(x, h2, &k1);
    let k2 = f(1, t + h2, &x2);
    let x3 = axpy(x, h2, &k2);
    let k3 = f(2, t + h2, &x3);
    let x4 = axpy(x, dt, &k3);
    let k4 = f(3, t + dt, &x4);
    let mut out = *x;
    for i in 0..N {
        out[i] = x[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    out
}

/// For each stage of [`rk4_step_staged`], which of its three times `[t, t + dt/2, t + dt]`
/// (computed as `t`, `t + 0.5 * dt`, `t + dt`) it is evaluated at.
pub const RK4_STAGE_TIME: [usize; 4] = [0, 1, 1, 2];

fn axpy<const N: usize>(x: &[f64; N], a: f64, k: &[f64; N]) -> [f64; N] {
    let mut out = *x;
    for i in 0..N {
        out[i] = x[i] + a * k[i];
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rk4_exponential_decay_is_fourth_order_works() {
        // x' = -x, x(0) = 1: error at t = 1 must fall ~16x when dt halves.
        let err = |dt: f64| {
            let n = (1.0 / dt).round() as usize;
            let mut x = [1.0];
            for k in 0..n {
                x = rk4_step(k as f64 * dt, dt, &x, |_, x| [-x[0]]);
            }
            (x[0] - (-1.0f64).exp()).abs()
        };
        let ratio = err(0.1) / err(0.05);
        assert!((14.0..18.0).contains(&ratio), "ratio {ratio}");
    }
}
