//! Formation spacing Delta(t) (Eq. 15) and the virtual leader trajectory P_d(t) (Sec. 4.1).

use crate::follower::Share;
use crate::params::{FormationParams, LeaderParams};

/// One follower's formation slot: initial and final offsets from the leader.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FormationSlot {
    /// Delta0 of Eq. 15 (m).
    pub delta0: [f64; 3],
    /// DeltaInf of Eq. 15 (m).
    pub delta_inf: [f64; 3],
}

/// Delta(t), Delta'(t), Delta''(t) of Eq. 15 for one follower.
#[derive(Debug, Clone, Copy)]
pub struct FormationSpacing {
    slot: FormationSlot,
    p: FormationParams,
}

impl FormationSpacing {
    /// Spacing for `slot` with shape parameters `p`.
    pub fn new(slot: FormationSlot, p: FormationParams) -> Self {
        Self { slot, p }
    }

    /// `(Delta, Delta', Delta'')` at time `t`.
    ///
    /// Eq. 15: `Delta = (Delta0 - DeltaInf) exp(-sig t) ((T - t)/T)^l + DeltaInf` for `t < T`,
    /// `DeltaInf` after.
    pub fn at(&self, t: f64) -> ([f64; 3], [f64; 3], [f64; 3]) {
        let FormationParams { sigma, l, t_f } = self.p;
        if t >= t_f {
            return (self.slot.delta_inf, [0.0; 3], [0.0; 3]);
        }
        // g(t) = exp(-sig t) h(t)^l with h = (T - t)/T; g' and g'' by the product rule.
        let e = (-sigma * t).exp();
        let h = (t_f - t) / t_f;
        let hl = powf_01(h, l);
        let hl1 = if l >= 1.0 {
            l * powf_01(h, l - 1.0)
        } else {
            0.0
        };
        let hl2 = if l >= 2.0 {
            l * (l - 1.0) * powf_01(h, l - 2.0)
        } else {
            0.0
        };
        let dh = -1.0 / t_f;
        let g = e * hl;
        let dg = e * (-sigma * hl + hl1 * dh);
        let ddg = e * (sigma * sigma * hl - 2.0 * sigma * hl1 * dh + hl2 * dh * dh);
        let mut d = [0.0; 3];
        let mut dd = [0.0; 3];
        let mut ddd = [0.0; 3];
        for i in 0..3 {
            let a = self.slot.delta0[i] - self.slot.delta_inf[i];
            d[i] = a * g + self.slot.delta_inf[i];
            dd[i] = a * dg;
            ddd[i] = a * ddg;
        }
        (d, dd, ddd)
    }
}

/// `x.powf(y)`, without the call for the exponents 0 and 1 (the paper's `l = 2` makes the
/// exponents of Eq. 15's derivatives `l - 1 = 1` and `l - 2 = 0`): `pow(x, 0)` is 1 for every
/// `x`, and `pow(x, 1)` is `x` (the only double within the libm's error bound of the exact
/// result), so the bits are those of the call; `powf_01_is_powf_works` checks them.
#[inline]
fn powf_01(x: f64, y: f64) -> f64 {
    if y == 0.0 {
        1.0
    } else if y == 1.0 {
        x
    } else {
        crate::libm::pow(x, y)
    }
}

/// The virtual leader P_d(t) of Sec. 4.1 (reading P4: w = 0.2 rad/s by default).
#[derive(Debug, Clone, Copy)]
pub struct LeaderTrajectory {
    p: LeaderParams,
}

impl LeaderTrajectory {
    /// A leader with the given trajectory parameters.
    pub fn new(p: LeaderParams) -> Self {
        Self { p }
    }

    /// `(P_d, P_d')` at time `t`.
    pub fn at(&self, t: f64) -> ([f64; 3], [f64; 3]) {
        let LeaderParams {
            omega: w,
            radius_x,
            radius_y,
            height,
            climb_rate,
        } = self.p;
        let (s, c) = (w * t).sin_cos();
        let e = (-climb_rate * t).exp();
        (
            [radius_x - radius_x * c, radius_y * s, height * (1.0 - e)],
            [radius_x * w * s, radius_y * w * c, height * climb_rate * e],
        )
    }

    /// The leader's share `X1_0 = P_d`, `X2_0 = P_d'` (Sec. 3.2).
    pub fn share(&self, t: f64) -> Share {
        let (x1, x2) = self.at(t);
        Share { x1, x2 }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn formation_spacing_derivatives_match_finite_differences_works() {
        let sut = FormationSpacing::new(
            FormationSlot {
                delta0: [3.5, -3.0, 2.0],
                delta_inf: [1.0, -1.0, 0.5],
            },
            FormationParams::default(),
        );
        assert_eq!(sut.at(0.0).0, [3.5, -3.0, 2.0]);
        assert_eq!(sut.at(12.0).0, [1.0, -1.0, 0.5]);
        let h = 1e-5;
        for t in [0.5, 3.0, 7.7, 9.9] {
            let (_, d1, d2) = sut.at(t);
            for i in 0..3 {
                let fd1 = (sut.at(t + h).0[i] - sut.at(t - h).0[i]) / (2.0 * h);
                let fd2 = (sut.at(t + h).1[i] - sut.at(t - h).1[i]) / (2.0 * h);
                assert!((fd1 - d1[i]).abs() < 1e-6, "Delta' at {t}");
                assert!((fd2 - d2[i]).abs() < 1e-5, "Delta'' at {t}");
            }
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(4096))]
        #[test]
        fn powf_01_is_powf_works(x in proptest::num::f64::ANY, y in 0u8..4) {
            let y = f64::from(y) * 0.5;
            let (ours, libm) = (powf_01(x, y), x.powf(std::hint::black_box(y)));
            if libm.is_nan() {
                proptest::prop_assert!(ours.is_nan());
            } else {
                proptest::prop_assert_eq!(ours.to_bits(), libm.to_bits());
            }
        }
    }

    #[test]
    fn leader_starts_at_origin_with_paper_velocity_works() {
        let sut = LeaderTrajectory::new(LeaderParams::default());
        let (p, v) = sut.at(0.0);
        assert_eq!(p, [0.0, 0.0, 0.0]);
        assert!((v[1] - 1.6).abs() < 1e-12 && (v[2] - 3.0).abs() < 1e-12);
    }
}
