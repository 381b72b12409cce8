//! Quadrotor parameters (Table 1), disturbance profile (Sec. 4.1) and plant options.

use serde::{Deserialize, Serialize};

/// Physical parameters of one quadrotor (Table 1).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct QuadParams {
    /// Mass m (kg).
    pub mass: f64,
    /// Gravity g (m/s^2).
    pub g: f64,
    /// Arm length l (m).
    pub arm: f64,
    /// Thrust coefficient cT (N/(rad/s)^2).
    pub c_t: f64,
    /// Drag-torque coefficient cM (N m/(rad/s)^2).
    pub c_m: f64,
    /// Inertia [Ix, Iy, Iz] (kg m^2).
    pub inertia: [f64; 3],
    /// Rotor inertia Ir (kg m^2).
    pub rotor_inertia: f64,
    /// Translational drag Kp = diag(kx, ky, kz) (N s/m).
    pub k_p: [f64; 3],
    /// Rotational drag Ka = diag(kphi, kth, kpsi) (N m s/rad).
    pub k_a: [f64; 3],
    /// Motor saturation: clip w_k^2 to [0, w_max^2] (off by default, as in the paper).
    pub motor_saturation: bool,
    /// Maximum rotor speed w_max (rad/s) when `motor_saturation` is on.
    pub w_max: f64,
}

impl Default for QuadParams {
    fn default() -> Self {
        Self {
            mass: 0.5,
            g: 9.8,
            arm: 0.225,
            c_t: 1.681e-5,
            c_m: 2.783e-7,
            inertia: [2.276e-2, 2.276e-2, 3.132e-2],
            rotor_inertia: 6.16e-5,
            k_p: [0.1, 0.1, 0.1],
            k_a: [0.1, 0.1, 0.1],
            motor_saturation: false,
            w_max: 1000.0,
        }
    }
}

/// External disturbance profile (Sec. 4.1): `d(t) = amp sin(freq t) + bias` per channel.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DisturbanceParams {
    /// Switch all disturbances on or off.
    pub enabled: bool,
    /// Sine amplitude on the translational channels (m/s^2).
    pub trans_amp: f64,
    /// Constant bias on the translational channels (m/s^2).
    pub trans_bias: f64,
    /// Sine amplitude on the rotational channels (rad/s^2).
    pub rot_amp: f64,
    /// Constant bias on the rotational channels (rad/s^2).
    pub rot_bias: f64,
    /// Sine frequency (rad/s).
    pub freq: f64,
}

impl Default for DisturbanceParams {
    fn default() -> Self {
        Self {
            enabled: true,
            trans_amp: 0.1,
            trans_bias: 0.5,
            rot_amp: 0.1,
            rot_bias: 0.0,
            freq: 1.0,
        }
    }
}
