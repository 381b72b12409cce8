//! Eq. 1 rigid-body dynamics of one quadrotor and its RK4 step with zero-order-hold inputs.

use serde::{Deserialize, Serialize};

use crate::mixer::Mixer;
use crate::params::{DisturbanceParams, QuadParams};
use crate::rk4::rk4_step;
use crate::{euler_coupling, thrust_direction};

/// State of one vehicle: position P, velocity V, Euler angles Theta, Euler rates Theta'.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct VehicleState {
    /// Position P = [x, y, z] (m).
    pub p: [f64; 3],
    /// Velocity V (m/s).
    pub v: [f64; 3],
    /// Euler angles Theta = [phi, theta, psi] (rad).
    pub theta: [f64; 3],
    /// Euler rates Theta' (rad/s).
    pub omega: [f64; 3],
}

impl VehicleState {
    /// A vehicle at rest at `p` with yaw `psi`.
    pub fn at_rest(p: [f64; 3], psi: f64) -> Self {
        Self {
            p,
            v: [0.0; 3],
            theta: [0.0, 0.0, psi],
            omega: [0.0; 3],
        }
    }

    /// `true` when every component is finite.
    pub fn is_finite(&self) -> bool {
        self.p
            .iter()
            .chain(&self.v)
            .chain(&self.theta)
            .chain(&self.omega)
            .all(|x| x.is_finite())
    }

    fn to_array(self) -> [f64; 12] {
        let mut x = [0.0; 12];
        x[0..3].copy_from_slice(&self.p);
        x[3..6].copy_from_slice(&self.v);
        x[6..9].copy_from_slice(&self.theta);
        x[9..12].copy_from_slice(&self.omega);
        x
    }

    fn from_array(x: &[f64; 12]) -> Self {
        let v3 = |i: usize| [x[i], x[i + 1], x[i + 2]];
        Self {
            p: v3(0),
            v: v3(3),
            theta: v3(6),
            omega: v3(9),
        }
    }
}

/// Thrust and torques held over one step (the follower's command).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Input {
    /// Total thrust F (N).
    pub thrust: f64,
    /// Torques [tau_phi, tau_th, tau_psi] (N m).
    pub tau: [f64; 3],
}

/// Result of one plant step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantStep {
    /// State at `t + dt`.
    pub state: VehicleState,
    /// Implied rotor speeds squared of the Eq. 6 mixer for the applied input ((rad/s)^2).
    pub rotor_w2: [f64; 4],
    /// The input actually applied (differs from the command only with motor saturation on).
    pub applied: Input,
}

/// One quadrotor: Table 1 parameters, Sec. 4.1 disturbances, Eq. 6 mixer.
#[derive(Debug, Clone, Copy)]
pub struct Quadrotor {
    params: QuadParams,
    disturbance: DisturbanceParams,
    mixer: Mixer,
}

impl Quadrotor {
    /// A plant with the given physical parameters and disturbance profile.
    pub fn new(params: QuadParams, disturbance: DisturbanceParams) -> Self {
        Self {
            mixer: Mixer::new(&params),
            params,
            disturbance,
        }
    }

    /// The physical parameters.
    pub fn params(&self) -> &QuadParams {
        &self.params
    }

    /// Translational disturbance `[dxu, dyu, dzu]` at time `t` (Sec. 4.1, m/s^2).
    pub fn translational_disturbance(&self, t: f64) -> [f64; 3] {
        let d = &self.disturbance;
        if !d.enabled {
            return [0.0; 3];
        }
        [d.trans_amp * (d.freq * t).sin() + d.trans_bias; 3]
    }

    /// Rotational disturbance `[dphiu, dthu, dpsiu]` at time `t` (Sec. 4.1, rad/s^2).
    pub fn rotational_disturbance(&self, t: f64) -> [f64; 3] {
        let d = &self.disturbance;
        if !d.enabled {
            return [0.0; 3];
        }
        [d.rot_amp * (d.freq * t).sin() + d.rot_bias; 3]
    }

    /// Time derivative of the state (Eq. 1) for input `u` and gyroscopic speed `wbar`.
    pub fn derivative(&self, t: f64, x: &VehicleState, u: &Input, wbar: f64) -> VehicleState {
        let q = &self.params;
        let [ix, iy, _iz] = q.inertia;
        let r = thrust_direction(x.theta);
        let dt = self.translational_disturbance(t);
        let da = self.rotational_disturbance(t);
        let mut acc = [0.0; 3];
        for i in 0..3 {
            acc[i] = r[i] * u.thrust / q.mass - q.k_p[i] / q.mass * x.v[i] + dt[i];
        }
        acc[2] -= q.g;
        let f = euler_coupling(q.inertia, x.omega);
        let w = x.omega;
        let gyro = [
            -(q.rotor_inertia / ix) * w[1] * wbar,
            (q.rotor_inertia / iy) * w[0] * wbar,
            0.0,
        ];
        let mut alpha = [0.0; 3];
        for i in 0..3 {
            alpha[i] =
                f[i] + gyro[i] - q.k_a[i] / q.inertia[i] * w[i] + u.tau[i] / q.inertia[i] + da[i];
        }
        VehicleState {
            p: x.v,
            v: acc,
            theta: x.omega,
            omega: alpha,
        }
    }

    /// The input the rotors produce for a command: the command itself, or with motor saturation
    /// on, the command re-mixed from `w_k^2` clipped to `[0, w_max^2]`.
    pub fn applied_input(&self, cmd: &Input) -> (Input, [f64; 4]) {
        let w2 = self.mixer.rotor_speeds_sq(cmd.thrust, cmd.tau);
        if !self.params.motor_saturation {
            return (*cmd, w2);
        }
        let wmax2 = self.params.w_max * self.params.w_max;
        let clipped = w2.map(|w| w.clamp(0.0, wmax2));
        let (thrust, tau) = self.mixer.forward(clipped);
        (Input { thrust, tau }, clipped)
    }

    /// One RK4 step from `t` to `t + dt` with the command held (zero-order hold).
    pub fn step(&self, t: f64, dt: f64, x: &VehicleState, cmd: &Input) -> PlantStep {
        let (applied, rotor_w2) = self.applied_input(cmd);
        let wbar = Mixer::wbar(rotor_w2);
        let next = rk4_step(t, dt, &x.to_array(), |t, xa| {
            self.derivative(t, &VehicleState::from_array(xa), &applied, wbar)
                .to_array()
        });
        PlantStep {
            state: VehicleState::from_array(&next),
            rotor_w2,
            applied,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn calm() -> Quadrotor {
        Quadrotor::new(
            QuadParams::default(),
            DisturbanceParams {
                enabled: false,
                ..Default::default()
            },
        )
    }

    #[test]
    fn quadrotor_hover_equilibrium_holds_works() {
        let sut = calm();
        let mut x = VehicleState::at_rest([1.0, -2.0, 3.0], 0.3);
        let hover = Input {
            thrust: 0.5 * 9.8,
            tau: [0.0; 3],
        };
        for k in 0..10_000 {
            x = sut.step(k as f64 * 1e-3, 1e-3, &x, &hover).state;
        }
        assert!((x.p[0] - 1.0).abs() < 1e-12 && (x.p[1] + 2.0).abs() < 1e-12);
        assert!((x.p[2] - 3.0).abs() < 1e-9, "z drifted to {}", x.p[2]);
        assert!(x.theta[2] == 0.3 && x.omega == [0.0; 3]);
    }

    #[test]
    fn quadrotor_rk4_converges_at_fourth_order_works() {
        // A tilted, spinning vehicle with disturbances on: error against a dt/16 reference
        // must fall ~16x when dt halves.
        let sut = Quadrotor::new(QuadParams::default(), DisturbanceParams::default());
        let x0 = VehicleState {
            p: [0.0; 3],
            v: [1.0, -0.5, 0.2],
            theta: [0.2, -0.1, 0.4],
            omega: [0.5, -0.3, 0.2],
        };
        let u = Input {
            thrust: 5.5,
            tau: [0.002, -0.001, 0.0005],
        };
        let run = |dt: f64| {
            let n = (1.0 / dt).round() as usize;
            let mut x = x0;
            for k in 0..n {
                x = sut.step(k as f64 * dt, dt, &x, &u).state;
            }
            x
        };
        let reference = run(0.1 / 64.0);
        let err = |x: VehicleState| {
            x.to_array()
                .iter()
                .zip(reference.to_array().iter())
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max)
        };
        let e1 = err(run(0.1));
        let e2 = err(run(0.05));
        let ratio = e1 / e2;
        assert!(
            (12.0..20.0).contains(&ratio),
            "error ratio {ratio} ({e1:e} / {e2:e})"
        );
    }

    #[test]
    fn quadrotor_disturbance_matches_section_4_1_works() {
        let sut = Quadrotor::new(QuadParams::default(), DisturbanceParams::default());
        let t = 1.3f64;
        assert_eq!(sut.translational_disturbance(t), [0.1 * t.sin() + 0.5; 3]);
        assert_eq!(sut.rotational_disturbance(t), [0.1 * t.sin(); 3]);
    }

    #[test]
    fn quadrotor_motor_saturation_clips_rotors_works() {
        let q = QuadParams {
            motor_saturation: true,
            w_max: 400.0,
            ..Default::default()
        };
        let sut = Quadrotor::new(q, DisturbanceParams::default());
        let (applied, w2) = sut.applied_input(&Input {
            thrust: 20.0,
            tau: [0.5, 0.0, 0.0],
        });
        assert!(w2.iter().all(|w| (0.0..=160_000.0).contains(w)));
        assert!(applied.thrust < 20.0);
    }
}
