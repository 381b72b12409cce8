//! Attitude command of Eqs. 3-4 and the second-order command filter of reading A4.

use ptswarm_model::rk4::rk4_step;

/// Eqs. 3-4: thrust and desired attitude from the intermediate control.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AttitudeCommand {
    /// Q = m (U_s + g e3 - dhat_p) (N).
    pub q: [f64; 3],
    /// Total thrust F = |Q| (N).
    pub thrust: f64,
    /// Desired attitude Phi_d = [phi_d, th_d, psi_d] (rad); psi_d = 0.
    pub phi_d: [f64; 3],
}

impl AttitudeCommand {
    /// Eq. 4 for intermediate control `us`, disturbance estimate `dhat`, measured yaw `psi`.
    pub fn new(us: [f64; 3], dhat: [f64; 3], psi: f64, mass: f64, g: f64) -> Self {
        let q = [
            mass * (us[0] - dhat[0]),
            mass * (us[1] - dhat[1]),
            mass * (us[2] + g - dhat[2]),
        ];
        let thrust = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2]).sqrt();
        let (s, c) = psi.sin_cos();
        let phi_d = if thrust > 0.0 {
            ((q[0] * s - q[1] * c) / thrust).clamp(-1.0, 1.0).asin()
        } else {
            0.0
        };
        let th_d = ((q[0] * c + q[1] * s) / q[2]).atan();
        Self {
            q,
            thrust,
            phi_d: [phi_d, th_d, 0.0],
        }
    }
}

/// Second-order command filter (A4): `Pc'' = wf^2 (Phi_d - Pc) - 2 wf Pc'`, per axis, giving the
/// smooth Pc, Pc' and Pc'' the PTSMAC needs.
#[derive(Debug, Clone, Copy)]
pub struct CommandFilter {
    wf: f64,
    pc: [f64; 3],
    pc_dot: [f64; 3],
}

impl CommandFilter {
    /// A filter at rest on `phi_d0` (Pc(0) = Phi_d(0), Pc'(0) = 0).
    pub fn new(wf: f64, phi_d0: [f64; 3]) -> Self {
        Self {
            wf,
            pc: phi_d0,
            pc_dot: [0.0; 3],
        }
    }

    /// `(Pc, Pc', Pc'')` for input `phi_d` at the current filter state.
    pub fn output(&self, phi_d: [f64; 3]) -> ([f64; 3], [f64; 3], [f64; 3]) {
        let mut acc = [0.0; 3];
        for a in 0..3 {
            acc[a] = self.wf * self.wf * (phi_d[a] - self.pc[a]) - 2.0 * self.wf * self.pc_dot[a];
        }
        (self.pc, self.pc_dot, acc)
    }

    /// Integrates over one step (RK4) with `phi_d` held.
    pub fn step(&mut self, dt: f64, phi_d: [f64; 3]) {
        let wf = self.wf;
        for a in 0..3 {
            let next = rk4_step(0.0, dt, &[self.pc[a], self.pc_dot[a]], |_, x| {
                [x[1], wf * wf * (phi_d[a] - x[0]) - 2.0 * wf * x[1]]
            });
            self.pc[a] = next[0];
            self.pc_dot[a] = next[1];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn attitude_command_hover_is_level_works() {
        let sut = AttitudeCommand::new([0.0; 3], [0.0; 3], 0.3, 0.5, 9.8);
        assert!((sut.thrust - 4.9).abs() < 1e-12);
        assert!(sut.phi_d[0].abs() < 1e-12 && sut.phi_d[1].abs() < 1e-12);
    }

    #[test]
    fn attitude_command_tilts_towards_positive_x_works() {
        // +x acceleration at psi = 0 needs positive pitch (Eq. 1: x'' ~ s.th F/m).
        let sut = AttitudeCommand::new([1.0, 0.0, 0.0], [0.0; 3], 0.0, 0.5, 9.8);
        assert!(sut.phi_d[1] > 0.0 && sut.phi_d[0].abs() < 1e-12);
        // +y at psi = 0 needs negative roll (y'' ~ -s.phi F/m).
        let sut = AttitudeCommand::new([0.0, 1.0, 0.0], [0.0; 3], 0.0, 0.5, 9.8);
        assert!(sut.phi_d[0] < 0.0);
    }

    #[test]
    fn command_filter_tracks_a_step_works() {
        let mut sut = CommandFilter::new(60.0, [0.0; 3]);
        for _ in 0..500 {
            sut.step(1e-3, [0.1, -0.2, 0.0]);
        }
        let (pc, pc_dot, _) = sut.output([0.1, -0.2, 0.0]);
        assert!((pc[0] - 0.1).abs() < 1e-6 && (pc[1] + 0.2).abs() < 1e-6 && pc_dot[0].abs() < 1e-4);
    }
}
