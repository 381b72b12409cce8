//! The x-type mixer of Eq. 6: `[F, tau_phi, tau_th, tau_psi]^T = M [w1^2, w2^2, w3^2, w4^2]^T`.

use nalgebra::{Matrix4, Vector4};

use crate::params::QuadParams;

/// Inverse of the Eq. 6 mixer: rotor speeds implied by a thrust/torque command.
///
/// Rotor numbering and signs are an assumption of the model doc; they only enter the gyroscopic
/// speed difference `wbar = w2 + w4 - w1 - w3`.
#[derive(Debug, Clone, Copy)]
pub struct Mixer {
    m: Matrix4<f64>,
    inv: Matrix4<f64>,
}

impl Mixer {
    /// Builds the Eq. 6 matrix from Table 1's `cT`, `cM` and arm length.
    pub fn new(q: &QuadParams) -> Self {
        let ct = q.c_t;
        let cm = q.c_m;
        let a = std::f64::consts::FRAC_1_SQRT_2 * q.arm * ct;
        #[rustfmt::skip]
        let m = Matrix4::new(
            ct, ct, ct, ct,
            a, a, -a, -a,
            a, -a, -a, a,
            -cm, cm, -cm, cm,
        );
        let inv = m
            .try_inverse()
            .expect("Eq. 6 mixer is invertible for cT, cM, l > 0");
        Self { m, inv }
    }

    /// `w_k^2` implied by thrust `f` and torques `tau` (may be negative: the paper models no
    /// motor limits).
    pub fn rotor_speeds_sq(&self, f: f64, tau: [f64; 3]) -> [f64; 4] {
        let w2 = self.inv * Vector4::new(f, tau[0], tau[1], tau[2]);
        [w2[0], w2[1], w2[2], w2[3]]
    }

    /// Thrust and torques produced by rotor speeds squared `w2` (the forward Eq. 6).
    pub fn forward(&self, w2: [f64; 4]) -> (f64, [f64; 3]) {
        let u = self.m * Vector4::from(w2);
        (u[0], [u[1], u[2], u[3]])
    }

    /// Gyroscopic speed difference `wbar = w2 + w4 - w1 - w3`, with `w_k^2` clipped at 0.
    pub fn wbar(w2: [f64; 4]) -> f64 {
        let w = w2.map(|x| x.max(0.0).sqrt());
        w[1] + w[3] - w[0] - w[2]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mixer_round_trip_works() {
        let sut = Mixer::new(&QuadParams::default());
        let w2 = sut.rotor_speeds_sq(4.9, [0.01, -0.02, 0.003]);
        let (f, tau) = sut.forward(w2);
        assert!((f - 4.9).abs() < 1e-9);
        assert!((tau[0] - 0.01).abs() < 1e-12 && (tau[1] + 0.02).abs() < 1e-12);
        assert!((tau[2] - 0.003).abs() < 1e-12);
    }

    #[test]
    fn mixer_hover_has_equal_rotors_and_zero_wbar_works() {
        let sut = Mixer::new(&QuadParams::default());
        let w2 = sut.rotor_speeds_sq(4.9, [0.0; 3]);
        assert!(w2.iter().all(|w| (w - w2[0]).abs() < 1e-6 * w2[0]));
        assert!(Mixer::wbar(w2).abs() < 1e-9);
    }
}
