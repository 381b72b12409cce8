//! The vehicle's own autopilot, flown when its follower (the formation controller) is lost:
//! a small cascaded inner controller that needs nothing but the vehicle's state.
//!
//! - [`PositionHold`]: hold the position and heading of the moment of loss.
//! - [`Land`]: hold the x-y and heading of the moment of loss and descend at a fixed rate until
//!   the vehicle touches the ground `z = 0`, then stop the motors ([`Land::on_ground`]).
//!
//! Both are plain structs: `new` takes the state at the moment of loss, `step(t, state)` returns
//! the thrust and torques to hold over the next step. No clock, no process: time is an argument.
//!
//! # Control law
//!
//! Position (per axis, with reference `p_r`, `v_r`): a PID with its three poles at `-a`
//! (`k_p = 3a^2`, `k_d = 3a`, `k_i = a^3`) plus the drag `K_p v / m`, so the constant
//! disturbance bias of Sec. 4.1 is rejected. The desired acceleration becomes a thrust vector
//! `f = m (a_d + g e3)`, its horizontal part limited to the tilt `max_tilt`; the thrust is `|f|`
//! and the desired roll and pitch align `R(Theta) e3` with `f` at the held yaw. Attitude (per
//! Euler angle): `tau = I (k_pa e - k_da Theta') + K_a Theta'`, the Euler rates of Eq. 1.
//!
//! ```
//! use ptswarm_model::{DisturbanceParams, QuadParams, Quadrotor, VehicleState};
//! use ptswarm_model::failsafe::PositionHold;
//! let quad = Quadrotor::new(QuadParams::default(), DisturbanceParams::default());
//! let mut x = VehicleState::at_rest([1.0, 2.0, 5.0], 0.3);
//! let mut hold = PositionHold::new(QuadParams::default(), 0.0, &x);
//! for k in 0..20_000 {
//!     let t = k as f64 * 1e-3;
//!     let u = hold.step(t, &x);
//!     x = quad.step(t, 1e-3, &x, &u).state;
//! }
//! assert!((x.p[0] - 1.0).abs() < 0.05 && (x.p[1] - 2.0).abs() < 0.05 && (x.p[2] - 5.0).abs() < 0.05);
//! ```

use crate::params::QuadParams;
use crate::quadrotor::{Input, VehicleState};

/// Gains and limits of the failsafe autopilot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AutopilotGains {
    /// Position-loop pole `a` (1/s): `k_p = 3a^2`, `k_d = 3a`, `k_i = a^3`.
    pub position_pole: f64,
    /// Bound on each axis of the position integral (m s).
    pub integral_max: f64,
    /// Attitude natural frequency (rad/s).
    pub attitude_wn: f64,
    /// Attitude damping ratio.
    pub attitude_zeta: f64,
    /// Largest roll or pitch the position loop may ask for (rad).
    pub max_tilt: f64,
    /// Smallest vertical thrust share, as a fraction of `m g` (keeps the thrust direction
    /// defined when the loop asks to fall).
    pub min_lift: f64,
    /// [`Land`]: descent rate (m/s).
    pub descent_rate: f64,
}

impl Default for AutopilotGains {
    fn default() -> Self {
        Self {
            position_pole: 1.5,
            integral_max: 1.5,
            attitude_wn: 12.0,
            attitude_zeta: 0.8,
            max_tilt: 0.35,
            min_lift: 0.3,
            descent_rate: 1.0,
        }
    }
}

/// The cascaded position and attitude controller shared by [`PositionHold`] and [`Land`].
#[derive(Debug, Clone, Copy, PartialEq)]
struct Cascade {
    params: QuadParams,
    gains: AutopilotGains,
    yaw: f64,
    integral: [f64; 3],
    last_t: Option<f64>,
}

impl Cascade {
    fn new(params: QuadParams, gains: AutopilotGains, yaw: f64) -> Self {
        Self {
            params,
            gains,
            yaw,
            integral: [0.0; 3],
            last_t: None,
        }
    }

    /// The input that drives `x` to position `p_r` with velocity `v_r`.
    fn step(&mut self, t: f64, x: &VehicleState, p_r: [f64; 3], v_r: [f64; 3]) -> Input {
        let q = &self.params;
        let g = &self.gains;
        let dt = self.last_t.map_or(0.0, |t0| (t - t0).max(0.0));
        self.last_t = Some(t);
        let a = g.position_pole;
        let (kp, kd, ki) = (3.0 * a * a, 3.0 * a, a * a * a);
        let mut acc = [0.0; 3];
        for i in 0..3 {
            let e = p_r[i] - x.p[i];
            self.integral[i] = (self.integral[i] + e * dt).clamp(-g.integral_max, g.integral_max);
            acc[i] = kp * e
                + kd * (v_r[i] - x.v[i])
                + ki * self.integral[i]
                + q.k_p[i] / q.mass * x.v[i];
        }
        // Thrust vector: vertical share at least min_lift g, horizontal share within the tilt.
        let fz = (acc[2] + q.g).max(g.min_lift * q.g);
        let h = (acc[0] * acc[0] + acc[1] * acc[1]).sqrt();
        let h_max = fz * g.max_tilt.tan();
        let scale = if h > h_max { h_max / h } else { 1.0 };
        let f = [acc[0] * scale, acc[1] * scale, fz];
        let norm = (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt();
        // Align R(Theta) e3 with f at the held yaw (see `thrust_direction`): rotated by -psi,
        // the direction is [cos(phi) sin(th), sin(phi), cos(phi) cos(th)].
        let (spsi, cpsi) = self.yaw.sin_cos();
        let fx = f[0] * cpsi + f[1] * spsi;
        let fy = f[0] * spsi - f[1] * cpsi;
        let target = [(fy / norm).asin(), fx.atan2(f[2]), self.yaw];
        let wn = g.attitude_wn;
        let (kpa, kda) = (wn * wn, 2.0 * g.attitude_zeta * wn);
        let mut tau = [0.0; 3];
        for i in 0..3 {
            let e = wrap_angle(target[i] - x.theta[i]);
            tau[i] = q.inertia[i] * (kpa * e - kda * x.omega[i]) + q.k_a[i] * x.omega[i];
        }
        Input {
            thrust: q.mass * norm,
            tau,
        }
    }
}

/// `a` wrapped to `(-pi, pi]`.
fn wrap_angle(a: f64) -> f64 {
    let w = a.rem_euclid(std::f64::consts::TAU);
    if w > std::f64::consts::PI {
        w - std::f64::consts::TAU
    } else {
        w
    }
}

/// Holds the position and heading of the moment of loss.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionHold {
    cascade: Cascade,
    hold: [f64; 3],
}

impl PositionHold {
    /// Holds `lost.p` and the yaw of `lost`, the state at time `t` of the loss.
    pub fn new(params: QuadParams, t: f64, lost: &VehicleState) -> Self {
        Self::with_gains(params, AutopilotGains::default(), t, lost)
    }

    /// As [`PositionHold::new`] with other gains.
    pub fn with_gains(
        params: QuadParams,
        gains: AutopilotGains,
        t: f64,
        lost: &VehicleState,
    ) -> Self {
        let mut cascade = Cascade::new(params, gains, lost.theta[2]);
        cascade.last_t = Some(t);
        Self {
            cascade,
            hold: lost.p,
        }
    }

    /// The held position.
    pub fn target(&self) -> [f64; 3] {
        self.hold
    }

    /// The input to hold over `[t, t + dt]` for state `x`.
    pub fn step(&mut self, t: f64, x: &VehicleState) -> Input {
        self.cascade.step(t, x, self.hold, [0.0; 3])
    }
}

/// Holds the x-y and heading of the moment of loss, descends at
/// [`AutopilotGains::descent_rate`] and stops the motors on the ground `z = 0`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Land {
    cascade: Cascade,
    start: [f64; 3],
    t0: f64,
    on_ground: bool,
}

impl Land {
    /// Lands from `lost`, the state at time `t` of the loss.
    pub fn new(params: QuadParams, t: f64, lost: &VehicleState) -> Self {
        Self::with_gains(params, AutopilotGains::default(), t, lost)
    }

    /// As [`Land::new`] with other gains.
    pub fn with_gains(
        params: QuadParams,
        gains: AutopilotGains,
        t: f64,
        lost: &VehicleState,
    ) -> Self {
        let mut cascade = Cascade::new(params, gains, lost.theta[2]);
        cascade.last_t = Some(t);
        Self {
            cascade,
            start: lost.p,
            t0: t,
            on_ground: lost.p[2] <= 0.0,
        }
    }

    /// Whether the vehicle has touched the ground (motors stopped from then on).
    pub fn on_ground(&self) -> bool {
        self.on_ground
    }

    /// The x-y held during the descent.
    pub fn hold_xy(&self) -> [f64; 2] {
        [self.start[0], self.start[1]]
    }

    /// The input to hold over `[t, t + dt]` for state `x`: zero once on the ground.
    pub fn step(&mut self, t: f64, x: &VehicleState) -> Input {
        if !self.on_ground && x.p[2] <= 0.0 {
            self.on_ground = true;
        }
        if self.on_ground {
            return Input::default();
        }
        let rate = self.cascade.gains.descent_rate;
        let z_r = self.start[2] - rate * (t - self.t0);
        self.cascade
            .step(t, x, [self.start[0], self.start[1], z_r], [0.0, 0.0, -rate])
    }
}

/// The state of a vehicle resting on the ground `z = 0` at the x-y and heading of `x`.
pub fn on_the_ground(x: &VehicleState) -> VehicleState {
    VehicleState::at_rest([x.p[0], x.p[1], 0.0], x.theta[2])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::DisturbanceParams;
    use crate::quadrotor::Quadrotor;

    const DT: f64 = 1e-3;

    /// A vehicle flying at `v` (m/s) at 10 m, level, with the Sec. 4.1 disturbances.
    fn moving(v: [f64; 3]) -> VehicleState {
        VehicleState {
            p: [11.0, 7.0, 10.0],
            v,
            theta: [0.05, -0.08, 0.2],
            omega: [0.1, -0.2, 0.05],
        }
    }

    fn fly(
        x0: VehicleState,
        seconds: f64,
        mut step: impl FnMut(f64, &VehicleState) -> (Input, bool),
    ) -> Vec<VehicleState> {
        let quad = Quadrotor::new(QuadParams::default(), DisturbanceParams::default());
        let mut x = x0;
        let mut out = vec![x];
        for k in 0..(seconds / DT).round() as usize {
            let t = 5.0 + k as f64 * DT;
            let (u, grounded) = step(t, &x);
            x = if grounded {
                on_the_ground(&x)
            } else {
                quad.step(t, DT, &x, &u).state
            };
            out.push(x);
        }
        out
    }

    fn dist_xy(a: &[f64; 3], b: [f64; 2]) -> f64 {
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
    }

    #[test]
    fn position_hold_stops_a_moving_vehicle_and_rejects_the_bias_works() {
        let x0 = moving([1.5, -0.7, 0.3]);
        let mut sut = PositionHold::new(QuadParams::default(), 5.0, &x0);
        let path = fly(x0, 30.0, |t, x| (sut.step(t, x), false));
        let hold = sut.target();
        let worst = path
            .iter()
            .map(|x| {
                (0..3)
                    .map(|i| (x.p[i] - hold[i]).powi(2))
                    .sum::<f64>()
                    .sqrt()
            })
            .fold(0.0, f64::max);
        assert!(worst < 1.5, "strayed {worst} m from the held point");
        let end = path.last().unwrap();
        // The 0.1 sin(t) m/s^2 disturbance leaves a wobble of a few cm; the 0.5 bias is gone.
        for i in 0..3 {
            assert!(
                (end.p[i] - hold[i]).abs() < 0.05,
                "axis {i}: {} vs {}",
                end.p[i],
                hold[i]
            );
            assert!(end.v[i].abs() < 0.05, "axis {i}: v {}", end.v[i]);
        }
        assert!(wrap_angle(end.theta[2] - x0.theta[2]).abs() < 1e-3);
        assert!(path.iter().all(|x| x.is_finite()));
    }

    #[test]
    fn land_descends_at_the_rate_over_the_point_of_loss_and_stops_on_the_ground_works() {
        let x0 = moving([1.5, -0.7, 0.0]);
        let mut sut = Land::new(QuadParams::default(), 5.0, &x0);
        let mut grounded_at = None;
        let mut k = 0usize;
        let path = fly(x0, 20.0, |t, x| {
            let u = sut.step(t, x);
            if sut.on_ground() && grounded_at.is_none() {
                grounded_at = Some(k);
            }
            k += 1;
            (u, sut.on_ground())
        });
        let landed = grounded_at.expect("never touched the ground");
        // 10 m at 1 m/s: about 10 s (plus the braking of the first second).
        let t_land = landed as f64 * DT;
        assert!((9.5..12.5).contains(&t_land), "landed after {t_land} s");
        // Mid-descent (after braking), it sinks at the rate.
        let mid = &path[(6.0 / DT) as usize];
        assert!((mid.v[2] + 1.0).abs() < 0.1, "sinking at {} m/s", mid.v[2]);
        // Never strays far from the x-y of the loss, and stays there on the ground.
        let xy = sut.hold_xy();
        let worst = path.iter().map(|x| dist_xy(&x.p, xy)).fold(0.0, f64::max);
        assert!(worst < 1.5, "strayed {worst} m from the x-y of loss");
        let end = path.last().unwrap();
        assert_eq!(end.p[2], 0.0);
        assert_eq!(end.v, [0.0; 3]);
        assert!(
            dist_xy(&end.p, xy) < 0.3,
            "landed {} m off",
            dist_xy(&end.p, xy)
        );
        assert!(path.iter().all(|x| x.p[2] > -0.01));
    }

    #[test]
    fn land_on_the_ground_already_keeps_the_motors_off_works() {
        let x0 = VehicleState::at_rest([0.5, 0.5, 0.0], 0.2);
        let mut sut = Land::new(QuadParams::default(), 0.0, &x0);
        assert!(sut.on_ground());
        assert_eq!(sut.step(0.0, &x0), Input::default());
    }

    #[test]
    fn autopilot_keeps_the_tilt_bounded_works() {
        // Lost while banking hard and far from level: the commanded attitude stays within the
        // tilt limit, so the vehicle rights itself and neither flips nor produces NaN.
        let x0 = VehicleState {
            p: [0.0, 0.0, 10.0],
            v: [4.0, 3.0, -1.0],
            theta: [0.6, -0.5, 1.0],
            omega: [2.0, -1.0, 0.5],
        };
        let mut sut = Land::new(QuadParams::default(), 5.0, &x0);
        let path = fly(x0, 4.0, |t, x| (sut.step(t, x), sut.on_ground()));
        let late = &path[(2.0 / DT) as usize..];
        assert!(late
            .iter()
            .all(|x| x.theta[0].abs() < 0.4 && x.theta[1].abs() < 0.4));
        assert!(path.iter().all(|x| x.is_finite()));
    }

    #[test]
    fn wrap_angle_works() {
        assert!((wrap_angle(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        assert!((wrap_angle(-0.1) + 0.1).abs() < 1e-12);
    }
}
