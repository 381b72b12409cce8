//! The quadrotor plant of Wang et al., "Cooperative Networked Quadrotor UAV Formation and
//! Prescribed Time Tracking Control with Speed and Input Saturation Constraints" (Drones 2025).
//!
//! Plain math: no processes, clocks or files. Time and inputs are arguments.
//!
//! ```
//! use ptswarm_model::{Quadrotor, QuadParams, DisturbanceParams, VehicleState, Input};
//! let quad = Quadrotor::new(QuadParams::default(), DisturbanceParams { enabled: false, ..Default::default() });
//! let hover = Input { thrust: 0.5 * 9.8, tau: [0.0; 3] };
//! let x = VehicleState::at_rest([0.0, 0.0, 1.0], 0.0);
//! let step = quad.step(0.0, 1e-3, &x, &hover);
//! assert!((step.state.p[2] - 1.0).abs() < 1e-12);
//! ```
//!
//! # Layout
//! - [`params`]: Table 1 parameters, Sec. 4.1 disturbance profile.
//! - [`mixer`]: the x-type mixer of Eq. 6 and the implied rotor speeds.
//! - [`quadrotor`]: Eq. 1 dynamics and the RK4 step with zero-order-hold inputs.
//! - [`rk4`]: the fixed-step RK4 integrator shared with the observers of `ptswarm-control`.
//! - [`failsafe`]: the vehicle's own autopilot flown when its follower is lost (land, position hold).
#![warn(missing_docs)]
// Per-axis laws index several arrays with the same axis, as the paper writes them.
#![allow(clippy::needless_range_loop)]

pub mod failsafe;
pub mod mixer;
pub mod params;
pub mod quadrotor;
pub mod rk4;

pub use mixer::Mixer;
pub use params::{DisturbanceParams, QuadParams};
pub use quadrotor::{Input, PlantStep, Quadrotor, VehicleState};

/// Rotation part `R(Theta) e3` of Eq. 1: the thrust direction in the inertial frame
/// for Euler angles `[phi, theta, psi]`.
pub fn thrust_direction(theta: [f64; 3]) -> [f64; 3] {
    let (sphi, cphi) = theta[0].sin_cos();
    let (sth, cth) = theta[1].sin_cos();
    let (spsi, cpsi) = theta[2].sin_cos();
    [
        cphi * sth * cpsi + sphi * spsi,
        cphi * sth * spsi - sphi * cpsi,
        cphi * cth,
    ]
}

/// The Euler-angle coupling terms f_Phi of Eq. 1 (used by the PTESO and PTSMAC of Eq. 33):
/// `[th' psi' (Iy-Iz)/Ix, phi' psi' (Iz-Ix)/Iy, phi' th' (Ix-Iy)/Iz]`.
pub fn euler_coupling(inertia: [f64; 3], omega: [f64; 3]) -> [f64; 3] {
    let [ix, iy, iz] = inertia;
    [
        omega[1] * omega[2] * (iy - iz) / ix,
        omega[0] * omega[2] * (iz - ix) / iy,
        omega[0] * omega[1] * (ix - iy) / iz,
    ]
}
