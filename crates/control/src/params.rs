//! Parameter sets of every law, with the paper's values as `Default`, and the printed-vs-working
//! reading switches of `docs/model-and-control.md` (rows P1-P4, A1-A5).
//!
//! All structs deserialize from a scenario file (`serde`, unknown keys rejected); a missing key
//! takes the paper's value.

use serde::{Deserialize, Serialize};

/// Which position-loop protocol a follower runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Protocol {
    /// The paper's bounded consensus law with speed and input saturation (Eqs. 19-21).
    #[default]
    Proposed,
    /// The dual-power fixed-time comparison law of model doc section 5 (no input limit).
    FixedTime,
}

impl Protocol {
    /// The name used in files and summaries ("proposed" or "fixed-time").
    pub fn as_str(self) -> &'static str {
        match self {
            Protocol::Proposed => "proposed",
            Protocol::FixedTime => "fixed-time",
        }
    }
}

/// A choice between the equation as printed in the paper and the reading that works.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Reading {
    /// The reading of `docs/model-and-control.md` that works (the default).
    #[default]
    Working,
    /// The equation exactly as printed; kept so a user can watch it fail.
    Printed,
}

impl Reading {
    /// `true` for [`Reading::Working`].
    pub fn working(self) -> bool {
        self == Reading::Working
    }
}

/// One switch per row of the model doc's "where the printed equations fail" tables.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Readings {
    /// P1: sign of the reference speed, `r = -satC1(k eta)` (working) or `+satC1` (printed).
    pub p1: Reading,
    /// P2: speed error `e = zeta/d - r` (working) or `e = X2 - r` (printed).
    pub p2: Reading,
    /// P3: `-alpha tanh(e/eps)` (working) or `-alpha sgn(e)` (printed) in Eq. 20.
    pub p3: Reading,
    /// A1: reaching law with `tanh(S/eps_a)` (working) or `sgn(S)` (printed).
    pub a1: Reading,
    /// A2: Eq. 33 as the exact derivative of S (working) or with the printed `c2 phi' X2` typo,
    /// read as `c2 phiA' X4` in place of `c2 phiA' X3` (printed).
    pub a2: Reading,
    /// A3: PTESO fed the applied, saturated torque (working) or the unsaturated one (printed).
    pub a3: Reading,
    /// A4: attitude command through the 2nd-order command filter (working) or raw, with
    /// finite-difference derivatives (printed: the paper specifies none).
    pub a4: Reading,
    /// A5: position ESO fed the measured thrust direction (working) or the commanded
    /// acceleration `U_s - dhat_p + ...` (printed reading).
    pub a5: Reading,
}

/// Formation spacing Delta(t) of Eq. 15 (shared shape parameters; Delta0/DeltaInf are per follower).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FormationParams {
    /// Decay rate sigma of Eq. 15 (1/s).
    pub sigma: f64,
    /// Exponent l of Eq. 15.
    pub l: f64,
    /// Prescribed formation time T of Eq. 15 (s); not given in the paper, 10 s chosen.
    pub t_f: f64,
}

impl Default for FormationParams {
    fn default() -> Self {
        Self {
            sigma: 0.2,
            l: 2.0,
            t_f: 10.0,
        }
    }
}

/// Gains of the bounded consensus law (Eqs. 19-22).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PositionGains {
    /// Input bound umax of Eq. 20 (m/s^2).
    pub umax: f64,
    /// Smooth part alpha of Eq. 20 (m/s^2).
    pub alpha: f64,
    /// Speed bound vmax (m/s).
    pub vmax: f64,
    /// Reference-speed bound m of Eq. 19 (m/s).
    pub m: f64,
    /// Threshold z of sigma (Eq. 21).
    pub z: f64,
    /// Exponent gamma of sigma (Eq. 21).
    pub gam: f64,
    /// Position gain k of Eq. 19.
    pub k: f64,
    /// Boundary layer eps of the tanh term (reading P3).
    pub eps: f64,
    /// Bound of the ESO estimation error used by Eq. 22.
    pub tau_max_eso: f64,
}

impl Default for PositionGains {
    fn default() -> Self {
        Self {
            umax: 5.0,
            alpha: 4.5,
            vmax: 5.0,
            m: 2.0,
            z: 1.0,
            gam: 1.5,
            k: 0.35,
            eps: 0.12,
            tau_max_eso: 0.92,
        }
    }
}

impl PositionGains {
    /// lambda = z^gamma of Eq. 21.
    pub fn lambda(&self) -> f64 {
        crate::libm::pow(self.z, self.gam)
    }
}

/// Han's nonlinear position ESO (Table 2).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EsoGains {
    /// Observer gain g1.
    pub g1: f64,
    /// Observer gain g2.
    pub g2: f64,
    /// fal exponent mu1.
    pub mu1: f64,
    /// fal linear zone delta1.
    pub delta1: f64,
}

impl Default for EsoGains {
    fn default() -> Self {
        Self {
            g1: 200.0,
            g2: 300.0,
            mu1: 0.5,
            delta1: 0.1,
        }
    }
}

/// Attitude loop: command filter, prescribed-time windows and PTSMAC gains (Eqs. 23-33, Table 2).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AttitudeGains {
    /// Command-filter natural frequency wf (rad/s), reading A4.
    pub wf: f64,
    /// Surface gain c1 (Eq. 31).
    pub c1: f64,
    /// Surface gain c2 (Eq. 31).
    pub c2: f64,
    /// Reaching gain c3 (Eq. 32).
    pub c3: f64,
    /// Reaching gain c4 (Eq. 32).
    pub c4: f64,
    /// Switching gain eta1 (Eq. 32).
    pub eta1: f64,
    /// Boundary layer eps_a of tanh(S/eps_a), reading A1.
    pub eps_a: f64,
    /// Prescribed time of the sliding surface Tas (s).
    pub t_as: f64,
    /// Prescribed time of the attitude error Ta (s).
    pub t_a: f64,
    /// Prescribed time of the disturbance observer Tda (s); also the PTESO tf.
    pub t_da: f64,
    /// Numerator p of the scaling function phi (Lemma 1).
    pub p: f64,
    /// Clamp of the scaling function phimax (1/s).
    pub phi_max: f64,
    /// Torque bound tau_max of Eq. 26 (N m).
    pub tau_max: f64,
}

impl Default for AttitudeGains {
    fn default() -> Self {
        Self {
            wf: 60.0,
            c1: 4.0,
            c2: 1.0,
            c3: 6.0,
            c4: 1.0,
            eta1: 5.0,
            eps_a: 0.01,
            t_as: 3.0,
            t_a: 6.0,
            t_da: 2.0,
            p: 2.0,
            phi_max: 100.0,
            tau_max: 1.0,
        }
    }
}

/// Prescribed-time ESO of Lemma 2 (Table 2).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PtesoGains {
    /// Fixed-time gain k1.
    pub k1: f64,
    /// Fixed-time gain k2.
    pub k2: f64,
    /// Fixed-time gain k3.
    pub k3: f64,
    /// Gain Gamma.
    pub gam: f64,
    /// Prescribed-time gain zeta.
    pub zeta: f64,
    /// Bandwidth w of the linear gains l = (3w, 3w^2, w^3).
    pub w: f64,
    /// Clamp of Xi = sec^2(pi t / (2 tf)).
    pub xi_max: f64,
}

impl Default for PtesoGains {
    fn default() -> Self {
        Self {
            k1: 3.82,
            k2: 6.94,
            k3: 1.5,
            gam: 1.2,
            zeta: 0.6,
            w: 25.0,
            xi_max: 20.0,
        }
    }
}

/// Dual-power fixed-time comparison law (model doc section 5).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FixedTimeGains {
    /// Gains k1..k4.
    pub k: [f64; 4],
    /// Exponent a (< 1).
    pub a: f64,
    /// Exponent b (> 1).
    pub b: f64,
}

impl Default for FixedTimeGains {
    fn default() -> Self {
        Self {
            k: [2.0, 2.0, 6.0, 6.0],
            a: 0.3,
            b: 1.2,
        }
    }
}

/// Everything a follower's controller needs besides its own formation slot.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ControllerParams {
    /// Position-loop protocol.
    pub protocol: Protocol,
    /// Printed-vs-working switches.
    pub readings: Readings,
    /// Formation spacing shape.
    pub formation: FormationParams,
    /// Bounded consensus gains.
    pub position: PositionGains,
    /// Position ESO gains.
    pub eso: EsoGains,
    /// Attitude loop gains.
    pub attitude: AttitudeGains,
    /// PTESO gains.
    pub pteso: PtesoGains,
    /// Fixed-time comparison gains.
    pub fixed_time: FixedTimeGains,
}

/// Virtual leader trajectory (Sec. 4.1):
/// `P_d(t) = [rx - rx cos(w t), ry sin(w t), h (1 - exp(-c t))]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LeaderParams {
    /// Angular rate w (rad/s); the extracted paper reads 2, which is infeasible (reading P4).
    pub omega: f64,
    /// x amplitude rx (m).
    pub radius_x: f64,
    /// y amplitude ry (m).
    pub radius_y: f64,
    /// Final height h (m).
    pub height: f64,
    /// Climb rate c (1/s).
    pub climb_rate: f64,
}

impl Default for LeaderParams {
    fn default() -> Self {
        Self {
            omega: 0.2,
            radius_x: 8.0,
            radius_y: 8.0,
            height: 10.0,
            climb_rate: 0.3,
        }
    }
}
