//! Prescribed-time sliding-mode attitude controller (Eqs. 31-33) with the tanh input
//! saturation of Eq. 26.

use crate::laws::{sgn, tanh_saturation};
use crate::params::{AttitudeGains, Readings};
use crate::pteso::PrescribedTimeScaling;

/// Inputs of one PTSMAC evaluation, all at the same instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PtsmacInput {
    /// Time t (s).
    pub t: f64,
    /// Measured Euler angles Theta (rad).
    pub theta: [f64; 3],
    /// Measured Euler rates Theta' (rad/s).
    pub omega: [f64; 3],
    /// Filtered command Pc, Pc', Pc''.
    pub pc: [[f64; 3]; 3],
    /// PTESO disturbance estimate dhat_a (rad/s^2).
    pub dhat: [f64; 3],
    /// Coupling f_Phi of Eq. 1 at the measured rates.
    pub f_phi: [f64; 3],
}

/// Output of one PTSMAC evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PtsmacOutput {
    /// X3 = Theta - Pc.
    pub x3: [f64; 3],
    /// X4 = Theta' - Pc'.
    pub x4: [f64; 3],
    /// Sliding surface S of Eq. 31.
    pub s: [f64; 3],
    /// Torque command tau~ before saturation (Eq. 33).
    pub tau_cmd: [f64; 3],
    /// Applied torque tau after Eq. 26.
    pub tau: [f64; 3],
}

/// The PTSMAC of Eqs. 31-33: surface `S = X4 + (c1 + c2 phiA) X3`, reaching law
/// `S' = -(c3 + c4 phiB) S - eta1 tanh(S/eps_a)`, torque by the exact dS/dt (A2), B~ = J^-1.
#[derive(Debug, Clone, Copy)]
pub struct Ptsmac {
    g: AttitudeGains,
    readings: Readings,
    inertia: [f64; 3],
    phi_a: PrescribedTimeScaling,
    phi_b: PrescribedTimeScaling,
}

impl Ptsmac {
    /// A controller with gains `g` for a body of `inertia`; `readings` selects A1 and A2.
    pub fn new(g: AttitudeGains, readings: Readings, inertia: [f64; 3]) -> Self {
        Self {
            phi_a: PrescribedTimeScaling::new(g.t_as, g.t_a, g.p, g.phi_max),
            phi_b: PrescribedTimeScaling::new(g.t_da, g.t_as, g.p, g.phi_max),
            g,
            readings,
            inertia,
        }
    }

    /// One evaluation.
    pub fn control(&self, i: &PtsmacInput) -> PtsmacOutput {
        let g = &self.g;
        let (phi_a, dphi_a) = self.phi_a.at(i.t);
        let (phi_b, _) = self.phi_b.at(i.t);
        let mut out = PtsmacOutput::default();
        for a in 0..3 {
            let x3 = i.theta[a] - i.pc[0][a];
            let x4 = i.omega[a] - i.pc[1][a];
            let ca = g.c1 + g.c2 * phi_a;
            // Eq. 31.
            let s = x4 + ca * x3;
            // A1: tanh(S/eps_a) in place of the printed sgn(S).
            let sw = if self.readings.a1.working() {
                (s / g.eps_a).tanh()
            } else {
                sgn(s)
            };
            // A2: exact dS/dt has c2 phiA' X3; the print reads "c2 phi' x2".
            let dphi_term = if self.readings.a2.working() {
                g.c2 * dphi_a * x3
            } else {
                g.c2 * dphi_a * x4
            };
            // Eq. 33.
            let tau_cmd = self.inertia[a]
                * (-i.f_phi[a]
                    - i.dhat[a]
                    - ca * x4
                    - dphi_term
                    - (g.c3 + g.c4 * phi_b) * s
                    - g.eta1 * sw
                    + i.pc[2][a]);
            out.x3[a] = x3;
            out.x4[a] = x4;
            out.s[a] = s;
            out.tau_cmd[a] = tau_cmd;
            // Eq. 26.
            out.tau[a] = tanh_saturation(tau_cmd, g.tau_max);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn ptsmac_torque_is_bounded(th in -1.5f64..1.5, om in -50.0f64..50.0, t in 0.0f64..30.0, dh in -100.0f64..100.0) {
            let sut = Ptsmac::new(AttitudeGains::default(), Readings::default(), [2.276e-2, 2.276e-2, 3.132e-2]);
            let out = sut.control(&PtsmacInput { t, theta: [th; 3], omega: [om; 3], dhat: [dh; 3], ..Default::default() });
            for a in 0..3 {
                prop_assert!(out.tau[a].abs() <= 1.0);
            }
        }
    }

    #[test]
    fn ptsmac_opposes_the_surface_works() {
        let sut = Ptsmac::new(
            AttitudeGains::default(),
            Readings::default(),
            [2.276e-2, 2.276e-2, 3.132e-2],
        );
        let out = sut.control(&PtsmacInput {
            t: 1.0,
            theta: [0.1, -0.1, 0.0],
            ..Default::default()
        });
        assert!(out.s[0] > 0.0 && out.tau[0] < 0.0);
        assert!(out.s[1] < 0.0 && out.tau[1] > 0.0);
    }
}
