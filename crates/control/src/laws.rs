//! Scalar building blocks of the laws.

use crate::libm::pow;

/// `sig(x)^a = |x|^a sgn(x)`.
pub fn sig(x: f64, a: f64) -> f64 {
    pow(x.abs(), a) * sgn(x)
}

/// Sign with `sgn(0) = 0`.
pub fn sgn(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// Han's `fal(x, a, d)`: `|x|^a sgn(x)` outside `|x| <= d`, `x / d^(1-a)` inside.
pub fn fal(x: f64, a: f64, d: f64) -> f64 {
    if x.abs() > d {
        sig(x, a)
    } else {
        x / pow(d, 1.0 - a)
    }
}

/// [`fal`] with its constant `d^(1-a)` computed once, in [`Fal::new`]: each
/// [`eval`](Fal::eval) runs the same floating-point operations as `fal(x, a, d)` minus that
/// `powf`, so it returns the same bits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fal {
    a: f64,
    d: f64,
    /// `d.powf(1.0 - a)`, the divisor of the linear zone.
    d_pow: f64,
}

impl Fal {
    /// `fal(., a, d)`.
    pub fn new(a: f64, d: f64) -> Self {
        Self {
            a,
            d,
            d_pow: pow(d, 1.0 - a),
        }
    }

    /// `fal(x, a, d)`.
    #[inline]
    pub fn eval(&self, x: f64) -> f64 {
        if x.abs() > self.d {
            sig(x, self.a)
        } else {
            x / self.d_pow
        }
    }
}

/// Smooth saturation satC1(y; m) of Eq. 19: identity below 2m/3, a quadratic blend up to
/// 4m/3, constant `m sgn(y)` beyond. Continuous with a continuous derivative.
pub fn sat_c1(y: f64, m: f64) -> f64 {
    let a = y.abs();
    if a < 2.0 * m / 3.0 {
        y
    } else if a < 4.0 * m / 3.0 {
        sgn(y) * (2.0 * a - 3.0 * a * a / (4.0 * m) - m / 3.0)
    } else {
        m * sgn(y)
    }
}

/// Derivative of [`sat_c1`] with respect to `y`.
pub fn sat_c1_derivative(y: f64, m: f64) -> f64 {
    let a = y.abs();
    if a < 2.0 * m / 3.0 {
        1.0
    } else if a < 4.0 * m / 3.0 {
        2.0 - 3.0 * a / (2.0 * m)
    } else {
        0.0
    }
}

/// sigma(e) of Eq. 21: `lambda sgn(e)` for `|e| >= z`, `sig(e)^gam` below, `lambda = z^gam`.
pub fn sigma(e: f64, z: f64, gam: f64) -> f64 {
    if e.abs() >= z {
        pow(z, gam) * sgn(e)
    } else {
        sig(e, gam)
    }
}

/// [`sigma`] with its constant `lambda = z^gam` given (computed once by the caller as
/// `z.powf(gam)`): the same operations as `sigma(e, z, gam)` minus that `powf`, the same bits.
#[inline]
pub fn sigma_with_lambda(e: f64, z: f64, gam: f64, lambda: f64) -> f64 {
    if e.abs() >= z {
        lambda * sgn(e)
    } else {
        sig(e, gam)
    }
}

/// The tanh saturation of Eq. 26: `tau_max tanh(x / tau_max)`, |result| < tau_max.
pub fn tanh_saturation(x: f64, max: f64) -> f64 {
    max * (x / max).tanh()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn sat_c1_is_c1_at_the_knots_works() {
        let m = 2.0;
        for knot in [2.0 * m / 3.0, 4.0 * m / 3.0] {
            for s in [1.0, -1.0] {
                let y = s * knot;
                let h = 1e-7;
                assert!(
                    (sat_c1(y + h, m) - sat_c1(y - h, m)).abs() < 3e-7,
                    "jump at {y}"
                );
                let d_left = sat_c1_derivative(y - h, m);
                let d_right = sat_c1_derivative(y + h, m);
                assert!(
                    (d_left - d_right).abs() < 1e-6,
                    "kink at {y}: {d_left} vs {d_right}"
                );
            }
        }
    }

    #[test]
    fn fal_is_continuous_at_delta_works() {
        let d = 0.1;
        assert!((fal(d + 1e-12, 0.5, d) - fal(d - 1e-12, 0.5, d)).abs() < 1e-9);
    }

    proptest! {
        #[test]
        fn fal_and_sigma_with_constants_hoisted_are_bit_identical(x in -1.0f64..1.0, a in 0.1f64..2.0, d in 0.01f64..0.5, z in 0.1f64..3.0) {
            for x in [x, 0.0, -0.0, d, -d, 1e-310] {
                prop_assert_eq!(Fal::new(a, d).eval(x).to_bits(), fal(x, a, d).to_bits());
                prop_assert_eq!(
                    sigma_with_lambda(x, z, a, z.powf(a)).to_bits(),
                    sigma(x, z, a).to_bits()
                );
            }
        }

        #[test]
        fn sat_c1_is_bounded_monotone_and_matches_its_derivative(y in -20.0f64..20.0, m in 0.1f64..10.0) {
            let s = sat_c1(y, m);
            prop_assert!(s.abs() <= m + 1e-12);
            prop_assert!(sat_c1(y + 1e-3, m) >= s - 1e-12);
            let h = 1e-6;
            let fd = (sat_c1(y + h, m) - sat_c1(y - h, m)) / (2.0 * h);
            prop_assert!((fd - sat_c1_derivative(y, m)).abs() < 1e-4);
        }

        #[test]
        fn sigma_is_bounded_by_lambda(e in -50.0f64..50.0, z in 0.1f64..3.0, gam in 0.5f64..2.5) {
            prop_assert!(sigma(e, z, gam).abs() <= z.powf(gam) * (1.0 + 1e-12));
        }

        #[test]
        fn tanh_saturation_stays_below_max(x in -1e6f64..1e6, max in 0.01f64..10.0) {
            prop_assert!(tanh_saturation(x, max).abs() <= max);
        }
    }
}
