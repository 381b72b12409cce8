//! Every control law of Wang et al. (Drones 2025) as a plain struct or function, and the
//! [`FollowerController`] that composes them into one vehicle's controller.
//!
//! No processes, clocks or files: time, measurements and neighbour shares are inputs; the
//! command is the output. Every law cites its equation; every departure from the printed paper
//! names its row (P1-P4, A1-A5) of `docs/model-and-control.md` and is a [`Readings`]
//! switch.
//!
//! ```
//! use ptswarm_control::{ControllerParams, FollowerController, FormationSlot, LeaderTrajectory};
//! use ptswarm_model::{QuadParams, VehicleState};
//! let slot = FormationSlot { delta0: [3.5, 3.5, 2.0], delta_inf: [1.0, 1.0, 0.5] };
//! let params = ControllerParams::default();
//! let mut sut = FollowerController::new(&params, &QuadParams::default(), slot, params.position);
//! let leader = LeaderTrajectory::new(Default::default());
//! let meas = VehicleState::at_rest([0.5, 0.5, 0.0], 0.2);
//! let own = sut.share(0.0, &meas);
//! let out = sut.step(0.0, 1e-3, &meas, &own, &[], Some(&leader.share(0.0)));
//! assert!(out.tau.iter().all(|t| t.abs() <= 1.0));
//! ```
//!
//! # Layout
//! - [`params`]: parameter sets (paper values as defaults) and the printed-vs-working switches.
//! - [`libm`]: `pow` through glibc's routine without its `errno` wrapper (same bits).
//! - [`laws`]: scalar functions: `sig`, `fal`, satC1 (Eq. 19), sigma (Eq. 21), tanh saturation (Eq. 26).
//! - [`formation`]: formation spacing Delta(t) (Eq. 15) and the virtual leader (Sec. 4.1).
//! - [`consensus`]: the bounded consensus law (Eqs. 16-21) and the fixed-time comparison law.
//! - [`eso`]: Han's position ESO.
//! - [`attitude`]: attitude command (Eqs. 3-4) and the command filter (A4).
//! - [`pteso`]: prescribed-time scaling (Lemma 1) and the PTESO (Lemma 2).
//! - [`ptsmac`]: the prescribed-time sliding-mode attitude controller (Eqs. 31-33, 26).
//! - [`follower`]: one follower's full controller, outer and inner loop.
//! - [`reentry`]: a safe path back into the formation for a follower that rejoins or
//!   reconnects.
#![warn(missing_docs)]
// Per-axis laws index several arrays with the same axis, as the paper writes them.
#![allow(clippy::needless_range_loop)]

pub mod attitude;
pub mod consensus;
pub mod eso;
#[doc(hidden)]
pub mod fixture;
pub mod follower;
pub mod formation;
pub mod laws;
pub mod libm;
pub mod params;
pub mod pteso;
pub mod ptsmac;
pub mod reentry;

pub use follower::{FollowerController, FollowerOutput, OuterOutput, Share};
pub use formation::{FormationSlot, FormationSpacing, LeaderTrajectory};
pub use params::{
    AttitudeGains, ControllerParams, EsoGains, FixedTimeGains, FormationParams, LeaderParams,
    PositionGains, Protocol, PtesoGains, Reading, Readings,
};
