//! Prescribed-time scaling (Lemma 1) and the prescribed-time ESO of the attitude loop (Lemma 2).

use ptswarm_model::rk4::{rk4_step_staged, RK4_STAGE_TIME};

use crate::laws::{sgn, sig};
use crate::params::PtesoGains;

/// Lemma 1's scaling function over the window `[a, b)`:
/// `phi = p / (b - t)` inside, `p / (b - a)` elsewhere, clamped at `phi_max`;
/// `phi' = phi^2 / p` inside (and not clamped), 0 elsewhere.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PrescribedTimeScaling {
    a: f64,
    b: f64,
    p: f64,
    phi_max: f64,
    /// `(p / (b - a)).min(phi_max)`, the value outside the window, computed once.
    outside: f64,
}

impl PrescribedTimeScaling {
    /// Scaling over `[a, b)` with numerator `p` and clamp `phi_max`.
    pub fn new(a: f64, b: f64, p: f64, phi_max: f64) -> Self {
        Self {
            a,
            b,
            p,
            phi_max,
            outside: (p / (b - a)).min(phi_max),
        }
    }

    /// `(phi, phi')` at time `t`.
    pub fn at(&self, t: f64) -> (f64, f64) {
        if t >= self.a && t < self.b {
            let phi = self.p / (self.b - t);
            if phi >= self.phi_max {
                (self.phi_max, 0.0)
            } else {
                (phi, phi * phi / self.p)
            }
        } else {
            (self.outside, 0.0)
        }
    }
}

/// PTESO of Lemma 2, per axis, on the measured angle y, fed the applied torque (reading A3):
///
/// ```text
/// e1      = y - y1
/// y1'     = y2 + T zeta Xi l1 e1 + (1-T) k1 Gam^(1/3) sig(e1)^(2/3)
/// y2'     = f_Phi + tau/J + dhat_a + T zeta^2 Xi^2 l2 e1 + (1-T) k2 Gam^(2/3) sig(e1)^(1/3)
/// dhat_a' = T zeta^3 Xi^3 l3 e1 + (1-T) k3 Gam sgn(e1)
/// Xi = min(sec^2(pi t / (2 tf)), Ximax),  T = 1 for t < tf, 0 after.
/// ```
#[derive(Debug, Clone, Copy)]
pub struct Pteso {
    g: PtesoGains,
    tf: f64,
    inertia: [f64; 3],
    /// `g.gam.cbrt()` and `g.gam.powf(2.0 / 3.0)`, computed once.
    gam_pow: [f64; 2],
    /// The linear gains `l = (3w, 3w^2, w^3)`, computed once.
    l: [f64; 3],
    /// Per axis `[y1, y2, dhat_a]`.
    x: [[f64; 3]; 3],
}

impl Pteso {
    /// An observer with prescribed time `tf`, started on the measured angle and rate.
    pub fn new(
        g: PtesoGains,
        tf: f64,
        inertia: [f64; 3],
        theta: [f64; 3],
        omega: [f64; 3],
    ) -> Self {
        let mut x = [[0.0; 3]; 3];
        for a in 0..3 {
            x[a] = [theta[a], omega[a], 0.0];
        }
        let w = g.w;
        Self {
            g,
            tf,
            inertia,
            gam_pow: [g.gam.cbrt(), crate::libm::pow(g.gam, 2.0 / 3.0)],
            l: [3.0 * w, 3.0 * w * w, w * w * w],
            x,
        }
    }

    /// The disturbance estimate dhat_a (rad/s^2).
    pub fn disturbance(&self) -> [f64; 3] {
        [self.x[0][2], self.x[1][2], self.x[2][2]]
    }

    /// The angle and rate estimates `(y1, y2)`.
    pub fn estimates(&self) -> ([f64; 3], [f64; 3]) {
        (
            [self.x[0][0], self.x[1][0], self.x[2][0]],
            [self.x[0][1], self.x[1][1], self.x[2][1]],
        )
    }

    /// Xi and T of Lemma 2 at time `t`.
    pub fn schedule(&self, t: f64) -> (f64, f64) {
        schedule(self.tf, self.g.xi_max, t)
    }

    /// Integrates from `t` to `t + dt` (RK4) with the measured angle `y`, the coupling `f_phi`
    /// and the torque `tau` held over the step.
    pub fn step(&mut self, t: f64, dt: f64, y: [f64; 3], f_phi: [f64; 3], tau: [f64; 3]) {
        // RK4 evaluates the schedule at t, t + dt/2 (twice) and t + dt on every axis: Lemma 2's
        // gains at those times once each here (the same expressions as `rk4_step_staged`'s).
        let h2 = 0.5 * dt;
        let this = Lemma2Gains {
            g: self.g,
            tf: self.tf,
            gam_pow: self.gam_pow,
            l: self.l,
        };
        let gains = [this.at(t), this.at(t + h2), this.at(t + dt)];
        for a in 0..3 {
            let b = tau[a] / self.inertia[a];
            // Inlined into the RK4: since `sig` calls `libm::pow` through a pointer, LLVM no
            // longer did so on its own, and the four calls per axis cost what the pointer saved.
            self.x[a] = rk4_step_staged(
                t,
                dt,
                &self.x[a],
                #[inline(always)]
                |stage, _, x| {
                    let c = &gains[RK4_STAGE_TIME[stage]];
                    let e1 = y[a] - x[0];
                    [
                        x[1] + c.lin[0] * e1 + c.pow[0] * sig_scaled(c.pow[0], e1, 2.0 / 3.0),
                        f_phi[a]
                            + b
                            + x[2]
                            + c.lin[1] * e1
                            + c.pow[1] * sig_scaled(c.pow[1], e1, 1.0 / 3.0),
                        c.lin[2] * e1 + c.pow[2] * sgn(e1),
                    ]
                },
            );
        }
    }
}

/// What Lemma 2's gains at a time are made of: the gains, `tf`, `Gam^(1/3)`, `Gam^(2/3)`, `l`.
#[derive(Debug, Clone, Copy)]
struct Lemma2Gains {
    g: PtesoGains,
    tf: f64,
    gam_pow: [f64; 2],
    l: [f64; 3],
}

impl Lemma2Gains {
    /// The coefficients of `e1` and of its powers in Lemma 2's right-hand sides at time `s`,
    /// each the same product, in the same order, as written out in the law:
    /// `T zeta Xi l1`, `T (zeta Xi)^2 l2`, `T (zeta Xi)^3 l3` and `(1-T) k1 Gam^(1/3)`,
    /// `(1-T) k2 Gam^(2/3)`, `(1-T) k3 Gam`.
    fn at(&self, s: f64) -> StageGains {
        let g = &self.g;
        let l = self.l;
        let [gam_cbrt, gam_23] = self.gam_pow;
        let (xi, tt) = schedule(self.tf, g.xi_max, s);
        let z = g.zeta * xi;
        StageGains {
            lin: [tt * z * l[0], tt * z * z * l[1], tt * z * z * z * l[2]],
            pow: [
                (1.0 - tt) * g.k1 * gam_cbrt,
                (1.0 - tt) * g.k2 * gam_23,
                (1.0 - tt) * g.k3 * g.gam,
            ],
        }
    }
}

/// Lemma 2's gains at one RK4 stage time (see [`Lemma2Gains::at`]).
#[derive(Debug, Clone, Copy)]
struct StageGains {
    lin: [f64; 3],
    pow: [f64; 3],
}

/// `sig(e)^a`, or, when its coefficient `c` is zero (`T = 1`, before `tf`), `sgn(e)`: then
/// `c * sig(e)^a` and `c * sgn(e)` are the same signed zero for every finite `e` (`|e|^a` is
/// positive and finite for `e != 0` and `a` in (0, 1), and `sig(+-0)^a = sgn(+-0) = +0`), so
/// the product keeps its bits without the `powf`. A non-finite `e` takes `sig` (NaN either way).
#[inline]
fn sig_scaled(c: f64, e: f64, a: f64) -> f64 {
    if c == 0.0 && e.is_finite() {
        sgn(e)
    } else {
        sig(e, a)
    }
}

/// Xi and T of Lemma 2 at time `t` for prescribed time `tf` and clamp `xi_max`.
fn schedule(tf: f64, xi_max: f64, t: f64) -> (f64, f64) {
    if t < tf {
        let c = (std::f64::consts::FRAC_PI_2 * t / tf).cos();
        let xi = if c.abs() < 1e-12 {
            xi_max
        } else {
            (1.0 / (c * c)).min(xi_max)
        };
        (xi, 1.0)
    } else {
        (1.0, 0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use ptswarm_model::rk4::rk4_step;

    /// [`Pteso::step`] as first written: Lemma 2's gains multiplied out in every RK4 stage and
    /// `sig` always evaluated.
    fn step_as_written(
        sut: &mut Pteso,
        t: f64,
        dt: f64,
        y: [f64; 3],
        f_phi: [f64; 3],
        tau: [f64; 3],
    ) {
        let g = sut.g;
        let l = sut.l;
        let [gam_cbrt, gam_23] = sut.gam_pow;
        let tf = sut.tf;
        for a in 0..3 {
            let b = tau[a] / sut.inertia[a];
            sut.x[a] = rk4_step(t, dt, &sut.x[a], |s, x| {
                let (xi, tt) = schedule(tf, g.xi_max, s);
                let e1 = y[a] - x[0];
                let z = g.zeta * xi;
                [
                    x[1] + tt * z * l[0] * e1 + (1.0 - tt) * g.k1 * gam_cbrt * sig(e1, 2.0 / 3.0),
                    f_phi[a]
                        + b
                        + x[2]
                        + tt * z * z * l[1] * e1
                        + (1.0 - tt) * g.k2 * gam_23 * sig(e1, 1.0 / 3.0),
                    tt * z * z * z * l[2] * e1 + (1.0 - tt) * g.k3 * g.gam * sgn(e1),
                ]
            });
        }
    }

    proptest! {
        /// Proves the hoisted stage gains and the `powf` skipped before `tf` leave every bit of
        /// the observer state as the law written out gives, before, across and after `tf`,
        /// including a measurement equal to the estimate (`e1 = +-0`).
        #[test]
        fn pteso_step_is_bit_identical_to_the_law_as_written(
            t in 0.0f64..4.0,
            th in -1.0f64..1.0,
            om in -5.0f64..5.0,
            dy in prop_oneof![Just(0.0f64), Just(-0.0f64), -1e-3f64..1e-3, -0.5f64..0.5],
            fp in -3.0f64..3.0,
            tau in -1.0f64..1.0,
        ) {
            let inertia = [2.276e-2, 2.276e-2, 3.132e-2];
            let mut sut = Pteso::new(PtesoGains::default(), 2.0, inertia, [th, -th, 0.5 * th], [om, 0.0, -om]);
            let mut reference = sut;
            let y = [th + dy, -th - dy, 0.5 * th];
            for k in 0..5 {
                let tk = t + k as f64 * 1e-3;
                sut.step(tk, 1e-3, y, [fp, -fp, 0.0], [tau, 0.0, -tau]);
                step_as_written(&mut reference, tk, 1e-3, y, [fp, -fp, 0.0], [tau, 0.0, -tau]);
                for a in 0..3 {
                    for i in 0..3 {
                        prop_assert_eq!(sut.x[a][i].to_bits(), reference.x[a][i].to_bits(), "t {} axis {} state {}", tk, a, i);
                    }
                }
            }
        }
    }

    #[test]
    fn prescribed_time_scaling_grows_inside_the_window_works() {
        let sut = PrescribedTimeScaling::new(3.0, 6.0, 2.0, 100.0);
        assert_eq!(sut.at(1.0), (2.0 / 3.0, 0.0));
        let (phi, dphi) = sut.at(5.0);
        assert!((phi - 2.0).abs() < 1e-12 && (dphi - 2.0).abs() < 1e-12);
        assert_eq!(sut.at(5.999), (100.0, 0.0));
        assert_eq!(sut.at(7.0), (2.0 / 3.0, 0.0));
    }

    #[test]
    fn pteso_recovers_a_constant_disturbance_works() {
        // theta'' = tau/J + d with d = 0.3 rad/s^2 and a small constant torque.
        let inertia = [2.276e-2, 2.276e-2, 3.132e-2];
        let mut sut = Pteso::new(PtesoGains::default(), 2.0, inertia, [0.0; 3], [0.0; 3]);
        let (dt, d, tau) = (1e-3, 0.3, [0.001, -0.002, 0.0]);
        let (mut th, mut om) = ([0.0f64; 3], [0.0f64; 3]);
        for k in 0..4000 {
            sut.step(k as f64 * dt, dt, th, [0.0; 3], tau);
            if k == 1000 {
                // Prescribed-time phase (t < tf): the linear high-gain part has converged.
                for a in 0..3 {
                    assert!(
                        (sut.disturbance()[a] - d).abs() < 0.01,
                        "t=1 axis {a}: {}",
                        sut.disturbance()[a]
                    );
                }
            }
            for a in 0..3 {
                let acc = tau[a] / inertia[a] + d;
                th[a] += om[a] * dt + 0.5 * acc * dt * dt;
                om[a] += acc * dt;
            }
        }
        // Fixed-time phase: with the measurement held over each step the sgn term chatters inside
        // one step, so dhat alone settles within ~0.1 and the sig^(1/3) term carries the rest;
        // the angle estimate still tracks.
        let (y1, _) = sut.estimates();
        for a in 0..3 {
            assert!(
                (sut.disturbance()[a] - d).abs() < 0.1,
                "axis {a}: {}",
                sut.disturbance()[a]
            );
            assert!(
                (y1[a] - th[a]).abs() < 2e-3,
                "axis {a}: y1 {} vs {}",
                y1[a],
                th[a]
            );
        }
    }
}
