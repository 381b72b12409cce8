//! Prescribed-time scaling (Lemma 1) and the prescribed-time ESO of the attitude loop (Lemma 2).

use ptswarm_model::rk4::rk4_step;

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
            gam_pow: [g.gam.cbrt(), g.gam.powf(2.0 / 3.0)],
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
        let g = self.g;
        let l = self.l;
        let [gam_cbrt, gam_23] = self.gam_pow;
        // RK4 evaluates the schedule at t, t + dt/2 (twice) and t + dt on every axis: once each
        // here (the same expressions as `rk4_step`'s), looked up by value below.
        let tf = self.tf;
        let h2 = 0.5 * dt;
        let times = [t, t + h2, t + dt];
        let sched = times.map(|s| self.schedule(s));
        let sched_at = |s: f64| match times.iter().position(|&ts| ts == s) {
            Some(i) => sched[i],
            None => schedule(tf, g.xi_max, s),
        };
        for a in 0..3 {
            let b = tau[a] / self.inertia[a];
            self.x[a] = rk4_step(t, dt, &self.x[a], |s, x| {
                let (xi, tt) = sched_at(s);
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
