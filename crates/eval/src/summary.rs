//! [`SummaryBuilder`]: online metrics over every tick, and the claims of model doc section 7, written
//! as `summary.json` ([`RunSummary`] serializes to it) and printed by [`RunSummary::print_table`].
//!
//! # summary.json
//!
//! ```text
//! {
//!   "scenario": str, "mode": str, "protocol": str, "dt": s, "duration_s": s,
//!   "ticks": integrated ticks (argument of finish), "ticks_observed": ticks seen by observe,
//!   "t_end_s": time of the last tick observed (null if none),
//!   "nan": bool (any non-finite value in any vehicle's state, command or controller state),
//!   "nan_first": null | {"tick", "t_s", "vehicle"},
//!   "min_separation_m": null (fewer than 2 vehicles) | m, over all vehicles and all ticks,
//!   "min_separation_at": null | {"tick", "t_s", "a", "b"},
//!   "separation_violations": [{"a", "b", "tick", "from_s", "to_s", "min_m", "min_at_s",
//!                              "a_status", "b_status", "after_fault", "cause"}],
//!   "separation_violations_total", "separation_violated_after_fault": bool,
//!   "trace_digest": hex,
//!   "followers": { "<name>": {            (object in follower order)
//!       "samples": Active ticks of the whole run,
//!       "lost_at_s": null | time of the first tick whose status was not Active,
//!       "lost_status": null | "Lost" | "CutOff" (the status of that tick),
//!       "status_at_end": "Active" | "Lost" | "CutOff", "lost_for_good": bool (Lost at the end),
//!       "lost_intervals": [[from_s, to_s], ...], "cut_off_intervals": [[from_s, to_s], ...],
//!       "healthy_intervals": [{"from_s", "to_s", "samples", "final_position_error_m",
//!                              "rms_position_error_m", "max_position_error_m"}],
//!       "final_position_error_m" (at the last Active tick), "final_position_error_at_s",
//!       "rms_position_error_last10s_m",
//!       "position_settle_s", "attitude_settle_s", "surface_settle_s": null = never,
//!       "max_abs_us": [x,y,z], "max_abs_tau_cmd": [3], "max_abs_tau": [3], "max_abs_x2": [3],
//!       "max_speed_mps", "max_abs_roll_pitch_rad", "roll_pitch_oscillation_last20s_rad" } },
//!   "claims": [ {"id", "claim", "figure", "holds"} ],
//!   "criteria": {"umax", "vmax", "tau_max", "t_a", "t_as", "position_tol_m", "attitude_tol",
//!                "surface_tol", "final_error_tol_m", "min_separation_tol_m",
//!                "us_tens_threshold", "oscillation_tol_rad"},
//!   "notes": [str],
//!   ... every key of the `extra` object given to finish (processes, faults, drops, ...)
//! }
//! ```
//!
//! Non-finite numbers appear as `null`. A "settle" time is the time of the first sample after
//! which the quantity stays below its tolerance until the last sample (counted from the last
//! return after a loss). A follower's figures use its Active samples over the whole run: a
//! follower that rejoins is judged on its samples after the return too; one lost for good on
//! its samples before the loss (both noted in `notes`).

use std::collections::VecDeque;
use std::fmt;
use std::path::Path;

use serde::de::{Deserializer, MapAccess, Visitor};
use serde::ser::{SerializeMap, Serializer};
use serde::{Deserialize, Serialize};

use ptswarm_trace::fields::vehicle_f64s;
use ptswarm_trace::record::{TickRecord, TraceHeader, VehicleRecord, VehicleStatus};

use crate::claims::{amax, claims, Claim};
use crate::EvalError;

/// Length of the window of `rms_position_error_last10s_m` (s).
pub const RMS_WINDOW_S: f64 = 10.0;
/// Length of the window of `roll_pitch_oscillation_last20s_rad` (s).
pub const OSCILLATION_WINDOW_S: f64 = 20.0;

/// What the summary needs to know about the run, and the acceptance criteria.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SummaryConfig {
    /// Scenario name.
    pub scenario: String,
    /// "sim" or "launch".
    pub mode: String,
    /// "proposed" or "fixed-time" (any other value gets only the protocol-free claims).
    pub protocol: String,
    /// Integration step (s).
    pub dt: f64,
    /// Configured duration (s).
    pub duration_s: f64,
    /// Follower names, in vehicle-index order.
    pub followers: Vec<String>,
    /// The limits and tolerances the claims are judged with.
    pub criteria: Criteria,
}

/// The limits and tolerances the claims are judged with (`criteria` in summary.json).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Criteria {
    /// Bound of the intermediate control U_s (m/s^2).
    pub umax: f64,
    /// Speed bound of X2 (m/s).
    pub vmax: f64,
    /// Torque bound of Eq. 26 (N m).
    pub tau_max: f64,
    /// Prescribed attitude convergence time Ta (s).
    pub t_a: f64,
    /// Prescribed sliding-surface convergence time Tas (s).
    pub t_as: f64,
    /// |P - target| below which the position counts as settled (m); also the fixed-time
    /// "does not converge" threshold of the last-10 s RMS.
    pub position_tol_m: f64,
    /// max |X3| below which the attitude counts as settled (rad).
    pub attitude_tol: f64,
    /// max |S| below which the surface counts as settled.
    pub surface_tol: f64,
    /// Final formation error that the claim allows (m).
    pub final_error_tol_m: f64,
    /// Distance between two UAVs above which there is no collision (m).
    pub min_separation_tol_m: f64,
    /// Fixed-time claim: max |U_s| "reaches tens" when at least this (m/s^2).
    pub us_tens_threshold: f64,
    /// Fixed-time claim: roll/pitch "keep oscillating" when the last-20 s RMS exceeds this (rad).
    pub oscillation_tol_rad: f64,
}

impl Default for Criteria {
    /// The paper's limits (model doc sections 3 and 4) and the tolerances of model doc section 7.
    fn default() -> Self {
        Self {
            umax: 5.0,
            vmax: 5.0,
            tau_max: 1.0,
            t_a: 6.0,
            t_as: 3.0,
            position_tol_m: 0.05,
            attitude_tol: 1e-3,
            surface_tol: 1e-3,
            final_error_tol_m: 0.1,
            min_separation_tol_m: 0.5,
            us_tens_threshold: 10.0,
            oscillation_tol_rad: 0.01,
        }
    }
}

impl Default for SummaryConfig {
    /// The paper scenario (model doc sections 3, 4 and 7) with no follower names.
    fn default() -> Self {
        Self {
            scenario: "paper".into(),
            mode: "sim".into(),
            protocol: "proposed".into(),
            dt: 1e-3,
            duration_s: 30.0,
            followers: Vec::new(),
            criteria: Criteria::default(),
        }
    }
}

impl SummaryConfig {
    /// The run fields from `header`, the paper's limits and tolerances for the rest.
    pub fn from_header(header: &TraceHeader) -> Self {
        Self {
            scenario: header.scenario.clone(),
            mode: header.mode.clone(),
            protocol: header.protocol.clone(),
            dt: header.dt,
            duration_s: header.duration_s,
            followers: header.followers.clone(),
            ..Self::default()
        }
    }
}

/// "Settled for good": the time of the first sample of the final run of good samples.
#[derive(Debug, Clone, Copy, Default)]
struct Settle(Option<f64>);

impl Settle {
    fn observe(&mut self, t: f64, good: bool) {
        if !good {
            self.0 = None;
        } else if self.0.is_none() {
            self.0 = Some(t);
        }
    }
}

/// `[a, b) s` pairs as text, `none` when empty.
fn intervals_text(v: &[[f64; 2]]) -> String {
    if v.is_empty() {
        return "none".into();
    }
    v.iter()
        .map(|[a, b]| format!("{a:.3}-{b:.3} s"))
        .collect::<Vec<_>>()
        .join(", ")
}

fn max3(acc: &mut [f64; 3], x: &[f64; 3]) {
    for k in 0..3 {
        acc[k] = acc[k].max(x[k].abs());
    }
}

fn norm(x: [f64; 3]) -> f64 {
    (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt()
}

fn max_abs(x: &[f64; 3]) -> f64 {
    // NaN counts as "not small": the settle checks use `<`, false for NaN.
    x.iter().fold(
        0.0_f64,
        |m, v| if v.is_nan() { f64::NAN } else { m.max(v.abs()) },
    )
}

/// A run of consecutive ticks with one status.
#[derive(Debug, Clone, Copy)]
struct Stretch {
    status: VehicleStatus,
    from: f64,
}

/// The figures of one healthy (Active) interval being accumulated.
#[derive(Debug, Clone, Copy)]
struct HealthyAcc {
    from: f64,
    to: f64,
    samples: u64,
    sum_err2: f64,
    max_err: f64,
    final_err: f64,
}

#[derive(Debug, Clone, Default)]
struct FollowerAcc {
    samples: u64,
    /// The first tick that was not Active.
    lost: Option<(f64, VehicleStatus)>,
    /// The current stretch of equal status.
    stretch: Option<Stretch>,
    /// Closed stretches of Lost and of CutOff: `[from, to)`.
    lost_intervals: Vec<[f64; 2]>,
    cut_off_intervals: Vec<[f64; 2]>,
    healthy: Vec<HealthyInterval>,
    healthy_now: Option<HealthyAcc>,
    /// |P - target| and time of the last Active sample.
    final_err: Option<(f64, f64)>,
    pos: Settle,
    att: Settle,
    surf: Settle,
    max_abs_us: [f64; 3],
    max_abs_tau_cmd: [f64; 3],
    max_abs_tau: [f64; 3],
    max_abs_x2: [f64; 3],
    max_speed: f64,
    max_abs_roll_pitch: f64,
    err_window: VecDeque<(f64, f64)>,
    att_window: VecDeque<(f64, f64, f64)>,
}

impl FollowerAcc {
    /// Closes the current stretch at `t` (the time of the first tick of the next one).
    fn close_stretch(&mut self, t: f64) {
        let Some(st) = self.stretch.take() else {
            return;
        };
        match st.status {
            VehicleStatus::Lost => self.lost_intervals.push([st.from, t]),
            VehicleStatus::CutOff => self.cut_off_intervals.push([st.from, t]),
            VehicleStatus::Active => {
                if let Some(h) = self.healthy_now.take() {
                    self.healthy.push(h.finish());
                }
            }
        }
    }

    fn observe(&mut self, t: f64, v: &VehicleRecord, cfg: &Criteria) {
        if self.stretch.is_none_or(|s| s.status != v.status) {
            self.close_stretch(t);
            self.stretch = Some(Stretch {
                status: v.status,
                from: t,
            });
            if v.status == VehicleStatus::Active && self.lost.is_some() {
                // Back after a loss: "settled for good" counts from the return.
                self.pos = Settle::default();
                self.att = Settle::default();
                self.surf = Settle::default();
            }
        }
        if v.status != VehicleStatus::Active {
            if self.lost.is_none() {
                self.lost = Some((t, v.status));
            }
            return;
        }
        self.samples += 1;
        let err = norm([
            v.p[0] - v.target[0],
            v.p[1] - v.target[1],
            v.p[2] - v.target[2],
        ]);
        self.final_err = Some((err, t));
        let h = self.healthy_now.get_or_insert(HealthyAcc {
            from: t,
            to: t,
            samples: 0,
            sum_err2: 0.0,
            max_err: 0.0,
            final_err: err,
        });
        h.to = t;
        h.samples += 1;
        h.sum_err2 += err * err;
        h.max_err = if err.is_nan() {
            f64::NAN
        } else {
            h.max_err.max(err)
        };
        h.final_err = err;
        self.pos.observe(t, err < cfg.position_tol_m);
        self.att.observe(t, max_abs(&v.x3) < cfg.attitude_tol);
        self.surf.observe(t, max_abs(&v.s) < cfg.surface_tol);
        max3(&mut self.max_abs_us, &v.us);
        max3(&mut self.max_abs_tau_cmd, &v.tau_cmd);
        max3(&mut self.max_abs_tau, &v.tau);
        max3(&mut self.max_abs_x2, &v.x2);
        self.max_speed = self.max_speed.max(norm(v.v));
        self.max_abs_roll_pitch = self
            .max_abs_roll_pitch
            .max(v.theta[0].abs())
            .max(v.theta[1].abs());
        push_window(
            &mut self.err_window,
            (t, err * err),
            t - RMS_WINDOW_S,
            |s| s.0,
        );
        push_window(
            &mut self.att_window,
            // The attitude error X3, not the angle: tilting to follow the leader's circle is
            // manoeuvring, not oscillation.
            (t, v.x3[0], v.x3[1]),
            t - OSCILLATION_WINDOW_S,
            |s| s.0,
        );
    }

    /// The summary; `t_end` is the time of the last tick observed (the end of an open stretch).
    fn finish(&self, name: &str, t_end: Option<f64>) -> FollowerSummary {
        let rms = (!self.err_window.is_empty()).then(|| {
            let sum: f64 = self.err_window.iter().map(|s| s.1).sum();
            (sum / self.err_window.len() as f64).sqrt()
        });
        // RMS of the roll and pitch tracking errors X3 over the window, the larger of the two.
        let osc = (!self.att_window.is_empty()).then(|| {
            let n = self.att_window.len() as f64;
            let (vp, vt) = self.att_window.iter().fold((0.0, 0.0), |(a, b), s| {
                (a + s.1 * s.1 / n, b + s.2 * s.2 / n)
            });
            vp.sqrt().max(vt.sqrt())
        });
        // The open stretch ends with the run.
        let mut lost_intervals = self.lost_intervals.clone();
        let mut cut_off_intervals = self.cut_off_intervals.clone();
        let mut healthy = self.healthy.clone();
        if let Some(st) = self.stretch {
            let end = t_end.unwrap_or(st.from);
            match st.status {
                VehicleStatus::Lost => lost_intervals.push([st.from, end]),
                VehicleStatus::CutOff => cut_off_intervals.push([st.from, end]),
                VehicleStatus::Active => healthy.extend(self.healthy_now.map(|h| h.finish())),
            }
        }
        let status_at_end = self.stretch.map(|s| s.status);
        FollowerSummary {
            name: name.to_string(),
            samples: self.samples,
            lost_at_s: self.lost.map(|l| l.0),
            lost_status: self.lost.map(|l| l.1),
            status_at_end,
            lost_for_good: status_at_end == Some(VehicleStatus::Lost),
            lost_intervals,
            cut_off_intervals,
            healthy_intervals: healthy,
            final_position_error_m: self.final_err.map(|e| e.0),
            final_position_error_at_s: self.final_err.map(|e| e.1),
            rms_position_error_last10s_m: rms,
            position_settle_s: self.pos.0,
            attitude_settle_s: self.att.0,
            surface_settle_s: self.surf.0,
            max_abs_us: self.max_abs_us,
            max_abs_tau_cmd: self.max_abs_tau_cmd,
            max_abs_tau: self.max_abs_tau,
            max_abs_x2: self.max_abs_x2,
            max_speed_mps: self.max_speed,
            max_abs_roll_pitch_rad: self.max_abs_roll_pitch,
            roll_pitch_oscillation_last20s_rad: osc,
        }
    }
}

impl HealthyAcc {
    fn finish(self) -> HealthyInterval {
        HealthyInterval {
            from_s: self.from,
            to_s: self.to,
            samples: self.samples,
            final_position_error_m: Some(self.final_err),
            rms_position_error_m: Some((self.sum_err2 / self.samples.max(1) as f64).sqrt()),
            max_position_error_m: Some(self.max_err),
        }
    }
}

/// The figures of one healthy interval: consecutive ticks at which the follower flew its
/// vehicle in formation (status Active).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HealthyInterval {
    /// Time of the first Active tick (s).
    #[serde(deserialize_with = "null_as_nan")]
    pub from_s: f64,
    /// Time of the last Active tick (s).
    #[serde(deserialize_with = "null_as_nan")]
    pub to_s: f64,
    /// Ticks in the interval.
    pub samples: u64,
    /// |P - target| at its last tick (m).
    pub final_position_error_m: Option<f64>,
    /// RMS of |P - target| over the interval (m).
    pub rms_position_error_m: Option<f64>,
    /// max |P - target| over the interval (m).
    pub max_position_error_m: Option<f64>,
}

/// Appends `sample` and drops samples older than `from` (with a margin of a nanosecond, so
/// that a window of exactly 10 s at a 1 ms step holds 10 001 samples).
fn push_window<T>(w: &mut VecDeque<T>, sample: T, from: f64, time: impl Fn(&T) -> f64) {
    w.push_back(sample);
    while w.front().is_some_and(|s| time(s) < from - 1e-9) {
        w.pop_front();
    }
}

/// Where the first non-finite value was seen.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NanAt {
    /// Tick number.
    pub tick: u64,
    /// Simulated time (s).
    #[serde(deserialize_with = "null_as_nan")]
    pub t_s: f64,
    /// Vehicle name ("leader" for the leader's values).
    pub vehicle: String,
}

/// Where the minimum separation occurred.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SeparationAt {
    /// Tick number.
    pub tick: u64,
    /// Simulated time (s).
    #[serde(deserialize_with = "null_as_nan")]
    pub t_s: f64,
    /// One vehicle of the pair.
    pub a: String,
    /// The other vehicle of the pair.
    pub b: String,
}

/// A stretch of ticks at which two vehicles were closer than the separation tolerance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SeparationViolation {
    /// One vehicle of the pair.
    pub a: String,
    /// The other vehicle of the pair.
    pub b: String,
    /// First tick of the stretch.
    pub tick: u64,
    /// Time of that tick (s).
    #[serde(deserialize_with = "null_as_nan")]
    pub from_s: f64,
    /// Time of the last tick of the stretch (s).
    #[serde(deserialize_with = "null_as_nan")]
    pub to_s: f64,
    /// Smallest distance in the stretch (m).
    #[serde(deserialize_with = "null_as_nan")]
    pub min_m: f64,
    /// When it was smallest (s).
    #[serde(deserialize_with = "null_as_nan")]
    pub min_at_s: f64,
    /// Status of `a` at the first tick.
    pub a_status: VehicleStatus,
    /// Status of `b` at the first tick.
    pub b_status: VehicleStatus,
    /// At or after a fault (some vehicle not Active before or at the first tick, or an entry
    /// of `faults` at or before it).
    pub after_fault: bool,
    /// The vehicles' statuses and the latest fault of each (or the latest fault of the run).
    pub cause: String,
}

/// One entry of the `faults` array the runtime hands to [`SummaryBuilder::finish`].
#[derive(Debug, Clone, PartialEq, Deserialize)]
struct FaultEntry {
    tick: u64,
    #[serde(default)]
    t: f64,
    target: String,
    kind: String,
    #[serde(default)]
    policy: String,
}

impl FaultEntry {
    /// The entries of `extra["faults"]` that parse, in tick order.
    fn from_extra(extra: &serde_json::Value) -> Vec<FaultEntry> {
        let mut v: Vec<FaultEntry> = extra
            .get("faults")
            .and_then(|f| f.as_array())
            .map(|a| {
                a.iter()
                    .filter_map(|e| serde_json::from_value(e.clone()).ok())
                    .collect()
            })
            .unwrap_or_default();
        v.sort_by_key(|f| f.tick);
        v
    }

    fn text(&self) -> String {
        let mut s = format!("{} {} at {:.3} s", self.target, self.kind, self.t);
        if !self.policy.is_empty() {
            s += &format!(", policy {}", self.policy);
        }
        s
    }
}

impl SeparationViolation {
    /// Fills `cause` and completes `after_fault` from the run's fault entries.
    fn explain(&mut self, faults: &[FaultEntry]) {
        let before: Vec<&FaultEntry> = faults.iter().filter(|f| f.tick <= self.tick).collect();
        self.after_fault |= !before.is_empty();
        let latest_of = |who: &str| before.iter().rev().find(|f| f.target == who);
        let mut parts = Vec::new();
        let mut named = false;
        for (who, status) in [(&self.a, self.a_status), (&self.b, self.b_status)] {
            match latest_of(who) {
                Some(f) => {
                    named = true;
                    parts.push(format!("{who} {status:?} (last fault: {})", f.text()));
                }
                None => parts.push(format!("{who} {status:?}")),
            }
        }
        let mut cause = parts.join(", ");
        if !named {
            if let Some(f) = before.last() {
                cause += &format!("; latest fault: {}", f.text());
            } else if !self.after_fault {
                cause += "; before any fault";
            }
        }
        self.cause = cause;
    }
}

/// Accumulates the summary online: call [`SummaryBuilder::observe`] for every tick (recorded
/// or not), then [`SummaryBuilder::finish`] once.
#[derive(Debug, Clone)]
pub struct SummaryBuilder {
    cfg: SummaryConfig,
    acc: Vec<FollowerAcc>,
    ticks_observed: u64,
    t_end: Option<f64>,
    nan: Option<(u64, f64, usize)>,
    /// Squared distance, tick, t, pair.
    min_sep2: Option<(f64, u64, f64, usize, usize)>,
    /// First tick at which some vehicle was not Active.
    first_fault: Option<u64>,
    /// Per pair `i * n + j`, the open violation (index into `violations`), if any.
    open_violation: Vec<Option<usize>>,
    violations: Vec<SeparationViolation>,
    violations_total: u64,
}

/// At most this many separation violations are listed (all are counted).
pub const MAX_VIOLATIONS_LISTED: usize = 64;

impl SummaryBuilder {
    /// A builder for a run described by `cfg`.
    pub fn new(cfg: SummaryConfig) -> Self {
        let acc = vec![FollowerAcc::default(); cfg.followers.len()];
        Self {
            cfg,
            acc,
            ticks_observed: 0,
            t_end: None,
            nan: None,
            min_sep2: None,
            first_fault: None,
            open_violation: Vec::new(),
            violations: Vec::new(),
            violations_total: 0,
        }
    }

    /// The configuration given to [`SummaryBuilder::new`].
    pub fn config(&self) -> &SummaryConfig {
        &self.cfg
    }

    /// Adds one tick. Cost: O(N) per tick plus O(N^2) for the minimum separation.
    pub fn observe(&mut self, tick: &TickRecord) {
        self.ticks_observed += 1;
        self.t_end = Some(tick.t);
        let n = tick.vehicles.len();
        if self.acc.len() < n {
            self.acc.resize_with(n, FollowerAcc::default);
        }
        if self.nan.is_none() {
            let leader_bad = tick
                .leader_p
                .iter()
                .chain(&tick.leader_v)
                .any(|x| !x.is_finite());
            if !tick.t.is_finite() || leader_bad {
                self.nan = Some((tick.tick, tick.t, usize::MAX));
            } else if let Some(i) = tick
                .vehicles
                .iter()
                .position(|v| vehicle_f64s(v).iter().any(|x| !x.is_finite()))
            {
                self.nan = Some((tick.tick, tick.t, i));
            }
        }
        for (acc, v) in self.acc.iter_mut().zip(&tick.vehicles) {
            acc.observe(tick.t, v, &self.cfg.criteria);
        }
        if self.first_fault.is_none()
            && tick
                .vehicles
                .iter()
                .any(|v| v.status != VehicleStatus::Active)
        {
            self.first_fault = Some(tick.tick);
        }
        if self.open_violation.len() < n * n {
            self.open_violation.resize(n * n, None);
        }
        let tol = self.cfg.criteria.min_separation_tol_m;
        let tol2 = tol * tol;
        let mut best = self.min_sep2.map_or(f64::INFINITY, |m| m.0);
        for i in 0..n {
            let pi = tick.vehicles[i].p;
            for j in i + 1..n {
                let pj = tick.vehicles[j].p;
                let d2 =
                    (pi[0] - pj[0]).powi(2) + (pi[1] - pj[1]).powi(2) + (pi[2] - pj[2]).powi(2);
                if d2 < best {
                    best = d2;
                    self.min_sep2 = Some((d2, tick.tick, tick.t, i, j));
                }
                self.track_violation(tick, i, j, n, d2 < tol2, d2.sqrt());
            }
        }
    }

    /// Opens, extends or closes the violation of pair `(i, j)`.
    fn track_violation(
        &mut self,
        tick: &TickRecord,
        i: usize,
        j: usize,
        n: usize,
        close: bool,
        d: f64,
    ) {
        let slot = i * n + j;
        match (close, self.open_violation[slot]) {
            (true, Some(k)) => {
                let v = &mut self.violations[k];
                v.to_s = tick.t;
                if d < v.min_m {
                    v.min_m = d;
                    v.min_at_s = tick.t;
                }
            }
            (true, None) => {
                self.violations_total += 1;
                if self.violations.len() < MAX_VIOLATIONS_LISTED {
                    self.open_violation[slot] = Some(self.violations.len());
                    self.violations.push(SeparationViolation {
                        a: self.name(i),
                        b: self.name(j),
                        tick: tick.tick,
                        from_s: tick.t,
                        to_s: tick.t,
                        min_m: d,
                        min_at_s: tick.t,
                        a_status: tick.vehicles[i].status,
                        b_status: tick.vehicles[j].status,
                        after_fault: self.first_fault.is_some(),
                        cause: String::new(),
                    });
                }
            }
            (false, Some(_)) => self.open_violation[slot] = None,
            (false, None) => {}
        }
    }

    fn name(&self, i: usize) -> String {
        self.cfg
            .followers
            .get(i)
            .cloned()
            .unwrap_or_else(|| format!("V{i}"))
    }

    /// The summary: `ticks` integrated, the run's `digest`, and `extra` (a JSON object whose
    /// keys are merged into summary.json — processes, faults, drops, ...; a key that clashes
    /// with a summary field is kept as `extra_<key>`; a non-object value is kept as `extra`).
    pub fn finish(self, ticks: u64, digest: &str, extra: serde_json::Value) -> RunSummary {
        let followers: Vec<FollowerSummary> = self
            .acc
            .iter()
            .enumerate()
            .map(|(i, a)| a.finish(&self.name(i), self.t_end))
            .collect();
        let mut notes = Vec::new();
        for f in &followers {
            if f.lost_for_good {
                if let Some([from, _]) = f.lost_intervals.last() {
                    notes.push(format!(
                        "{} was Lost from t = {from:.3} s to the end (lost for good): its figures \
                         use only its healthy samples before",
                        f.name
                    ));
                }
            } else if let (Some(t), Some(status)) = (f.lost_at_s, f.lost_status) {
                notes.push(format!(
                    "{} was {status:?} from t = {t:.3} s and flew in formation again (lost {}, \
                     cut off {}): its figures use its healthy samples, final error at {}",
                    f.name,
                    intervals_text(&f.lost_intervals),
                    intervals_text(&f.cut_off_intervals),
                    f.final_position_error_at_s
                        .map_or("-".into(), |t| format!("{t:.3} s")),
                ));
            }
        }
        if self.ticks_observed == 0 {
            notes.push("no tick was observed".into());
        }
        let nan_first = self.nan.map(|(tick, t_s, i)| NanAt {
            tick,
            t_s,
            vehicle: if i == usize::MAX {
                "leader".into()
            } else {
                self.name(i)
            },
        });
        let min_separation_at = self.min_sep2.map(|(_, tick, t_s, a, b)| SeparationAt {
            tick,
            t_s,
            a: self.name(a),
            b: self.name(b),
        });
        let faults = FaultEntry::from_extra(&extra);
        let mut violations = self.violations.clone();
        for v in &mut violations {
            v.explain(&faults);
        }
        let violated_after_fault = violations.iter().any(|v| v.after_fault);
        for v in violations.iter().filter(|v| v.after_fault) {
            notes.push(format!(
                "separation {:.3} m < {} m between {} and {} at t = {:.3} s, after a fault: {}",
                v.min_m, self.cfg.criteria.min_separation_tol_m, v.a, v.b, v.min_at_s, v.cause
            ));
        }
        let mut summary = RunSummary {
            scenario: self.cfg.scenario.clone(),
            mode: self.cfg.mode.clone(),
            protocol: self.cfg.protocol.clone(),
            dt: self.cfg.dt,
            duration_s: self.cfg.duration_s,
            ticks,
            ticks_observed: self.ticks_observed,
            t_end_s: self.t_end,
            nan: self.nan.is_some(),
            nan_first,
            min_separation_m: self.min_sep2.map(|m| m.0.sqrt()),
            min_separation_at,
            separation_violations: violations,
            separation_violations_total: self.violations_total,
            separation_violated_after_fault: violated_after_fault,
            trace_digest: digest.to_string(),
            followers,
            claims: Vec::new(),
            criteria: self.cfg.criteria.clone(),
            notes,
            extra: serde_json::Map::new(),
        };
        summary.claims = claims(&summary, &self.cfg.criteria);
        summary.merge_extra(extra);
        summary
    }
}

/// The metrics of one follower (see the module docs for their definitions).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FollowerSummary {
    /// Follower name (the key in summary.json, not repeated inside).
    #[serde(skip)]
    pub name: String,
    /// Ticks used: every Active tick of the run.
    pub samples: u64,
    /// Time of the first tick at which the status was not Active.
    pub lost_at_s: Option<f64>,
    /// That status (Lost or CutOff; `"Lost"` / `"CutOff"` in the JSON).
    pub lost_status: Option<VehicleStatus>,
    /// Status at the last tick observed (None if no tick was).
    #[serde(default)]
    pub status_at_end: Option<VehicleStatus>,
    /// Lost at the end of the run (its last stretch is Lost): the figures stop at the loss.
    #[serde(default)]
    pub lost_for_good: bool,
    /// Every stretch of Lost ticks, `[from_s, to_s]`: from the first Lost tick to the first
    /// tick that was not Lost (or the last tick of the run, if lost for good).
    #[serde(default)]
    pub lost_intervals: Vec<[f64; 2]>,
    /// Every stretch of CutOff ticks, as `lost_intervals`.
    #[serde(default)]
    pub cut_off_intervals: Vec<[f64; 2]>,
    /// Every stretch of Active ticks, with its own figures.
    #[serde(default)]
    pub healthy_intervals: Vec<HealthyInterval>,
    /// |P - target| at the last Active sample (m): the end of the run for a follower that
    /// flies in formation at the end.
    pub final_position_error_m: Option<f64>,
    /// Time of that sample (s).
    #[serde(default)]
    pub final_position_error_at_s: Option<f64>,
    /// RMS of |P - target| over the last 10 s of samples (m).
    pub rms_position_error_last10s_m: Option<f64>,
    /// Time after which |P - target| < `position_tol_m` for good (s); None = never.
    pub position_settle_s: Option<f64>,
    /// Time after which max |X3| < `attitude_tol` for good (s); None = never.
    pub attitude_settle_s: Option<f64>,
    /// Time after which max |S| < `surface_tol` for good (s); None = never.
    pub surface_settle_s: Option<f64>,
    /// max |U_s| per axis (m/s^2).
    #[serde(deserialize_with = "null_as_nan3")]
    pub max_abs_us: [f64; 3],
    /// max |tau~| per axis, before saturation (N m).
    #[serde(deserialize_with = "null_as_nan3")]
    pub max_abs_tau_cmd: [f64; 3],
    /// max |tau| per axis, after saturation (N m).
    #[serde(deserialize_with = "null_as_nan3")]
    pub max_abs_tau: [f64; 3],
    /// max |X2| per axis (m/s).
    #[serde(deserialize_with = "null_as_nan3")]
    pub max_abs_x2: [f64; 3],
    /// max |V| (m/s).
    #[serde(deserialize_with = "null_as_nan")]
    pub max_speed_mps: f64,
    /// max of |phi| and |theta| (rad).
    #[serde(deserialize_with = "null_as_nan")]
    pub max_abs_roll_pitch_rad: f64,
    /// RMS of the roll and of the pitch tracking error X3 over the last 20 s, the larger (rad).
    pub roll_pitch_oscillation_last20s_rad: Option<f64>,
}

/// The summary of one run, the content of summary.json (see the module docs for the layout):
/// metrics per follower, the claims of model doc section 7, and what the run added (`extra`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    /// Scenario name.
    pub scenario: String,
    /// "sim" or "launch".
    pub mode: String,
    /// "proposed" or "fixed-time".
    pub protocol: String,
    /// Integration step (s).
    #[serde(deserialize_with = "null_as_nan")]
    pub dt: f64,
    /// Configured duration (s).
    #[serde(deserialize_with = "null_as_nan")]
    pub duration_s: f64,
    /// Ticks integrated.
    pub ticks: u64,
    /// Ticks given to [`SummaryBuilder::observe`].
    pub ticks_observed: u64,
    /// Time of the last tick observed (s).
    pub t_end_s: Option<f64>,
    /// Any non-finite value in any state or command.
    pub nan: bool,
    /// Where the first non-finite value was seen.
    pub nan_first: Option<NanAt>,
    /// Minimum distance between any two UAVs over the run (m); None with fewer than two.
    pub min_separation_m: Option<f64>,
    /// Where the minimum separation occurred.
    pub min_separation_at: Option<SeparationAt>,
    /// Every stretch of ticks at which a pair was closer than `min_separation_tol_m` (the
    /// first [`MAX_VIOLATIONS_LISTED`]), with its cause.
    #[serde(default)]
    pub separation_violations: Vec<SeparationViolation>,
    /// How many such stretches there were.
    #[serde(default)]
    pub separation_violations_total: u64,
    /// Some violation happened at or after a fault (a vehicle not Active, or an entry of
    /// `faults`): the flag of a failsafe or fault handling that endangers the survivors.
    #[serde(default)]
    pub separation_violated_after_fault: bool,
    /// Hex digest over every tick.
    pub trace_digest: String,
    /// Per follower, in follower order (a JSON object keyed by name, in that order).
    #[serde(
        serialize_with = "ordered_followers",
        deserialize_with = "followers_in_order"
    )]
    pub followers: Vec<FollowerSummary>,
    /// The claims of model doc section 7 for this protocol.
    pub claims: Vec<Claim>,
    /// The limits and tolerances the claims were judged with.
    pub criteria: Criteria,
    /// Lost followers and other caveats.
    pub notes: Vec<String>,
    /// The `extra` object given to [`SummaryBuilder::finish`], merged in (every key of
    /// summary.json that is not a field above).
    #[serde(flatten)]
    pub extra: serde_json::Map<String, serde_json::Value>,
}

fn ordered_followers<S: Serializer>(f: &[FollowerSummary], s: S) -> Result<S::Ok, S::Error> {
    let mut map = s.serialize_map(Some(f.len()))?;
    for v in f {
        map.serialize_entry(&v.name, v)?;
    }
    map.end()
}

/// The inverse of [`ordered_followers`]: the object's entries in file order, named by key.
fn followers_in_order<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<FollowerSummary>, D::Error> {
    struct V;
    impl<'de> Visitor<'de> for V {
        type Value = Vec<FollowerSummary>;
        fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
            f.write_str("an object of follower summaries keyed by name")
        }
        fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Self::Value, A::Error> {
            let mut out = Vec::with_capacity(map.size_hint().unwrap_or(0));
            while let Some((name, mut f)) = map.next_entry::<String, FollowerSummary>()? {
                f.name = name;
                out.push(f);
            }
            Ok(out)
        }
    }
    d.deserialize_map(V)
}

/// serde_json writes a non-finite f64 as `null`; read it back as NaN.
fn null_as_nan<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// [`null_as_nan`] for each axis.
fn null_as_nan3<'de, D: Deserializer<'de>>(d: D) -> Result<[f64; 3], D::Error> {
    let v = <[Option<f64>; 3]>::deserialize(d)?;
    Ok(v.map(|x| x.unwrap_or(f64::NAN)))
}

/// Keys of [`RunSummary`] that `extra` must not shadow.
const SUMMARY_KEYS: [&str; 21] = [
    "scenario",
    "mode",
    "protocol",
    "dt",
    "duration_s",
    "ticks",
    "ticks_observed",
    "t_end_s",
    "nan",
    "nan_first",
    "min_separation_m",
    "min_separation_at",
    "separation_violations",
    "separation_violations_total",
    "separation_violated_after_fault",
    "trace_digest",
    "followers",
    "claims",
    "criteria",
    "notes",
    "extra",
];

impl RunSummary {
    fn merge_extra(&mut self, extra: serde_json::Value) {
        match extra {
            serde_json::Value::Null => {}
            serde_json::Value::Object(map) => {
                for (k, v) in map {
                    let key = if SUMMARY_KEYS.contains(&k.as_str()) {
                        format!("extra_{k}")
                    } else {
                        k
                    };
                    self.extra.insert(key, v);
                }
            }
            other => {
                self.extra.insert("extra".into(), other);
            }
        }
    }

    /// True if every claim holds.
    pub fn all_claims_hold(&self) -> bool {
        self.claims.iter().all(|c| c.holds)
    }

    /// The claim with identifier `id`.
    pub fn claim(&self, id: &str) -> Option<&Claim> {
        self.claims.iter().find(|c| c.id == id)
    }

    /// Reads a summary.json.
    pub fn read(path: impl AsRef<Path>) -> Result<Self, EvalError> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(EvalError::io("read", path))?;
        serde_json::from_slice(&bytes).map_err(EvalError::json("parse", path))
    }

    /// Reads a summary.json if there is one (`Ok(None)` when the file does not exist).
    pub fn read_if_present(path: impl AsRef<Path>) -> Result<Option<Self>, EvalError> {
        match Self::read(path) {
            Err(EvalError::Io { source, .. }) if source.kind() == std::io::ErrorKind::NotFound => {
                Ok(None)
            }
            other => other.map(Some),
        }
    }

    /// summary.json as pretty-printed JSON.
    pub fn to_json_pretty(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
    }

    /// A short table for stdout: the run, one row per follower, then the claims.
    pub fn print_table(&self) -> String {
        use std::fmt::Write as _;
        let mut out = String::new();
        let digest: String = self.trace_digest.chars().take(16).collect();
        let _ = writeln!(
            out,
            "{} | {} | {} | dt {} s | {} ticks to t = {} s | digest {digest}",
            self.scenario,
            self.mode,
            self.protocol,
            self.dt,
            self.ticks,
            opt(self.t_end_s, 3),
        );
        let _ = writeln!(
            out,
            "{:<8} {:>9} {:>9} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8}",
            "follower",
            "final_m",
            "rms10_m",
            "pos_s",
            "att_s",
            "surf_s",
            "|Us|",
            "|tau|",
            "|X2|",
            "osc_rad"
        );
        for f in &self.followers {
            let _ = writeln!(
                out,
                "{:<8} {:>9} {:>9} {:>8} {:>8} {:>8} {:>8.3} {:>8.3} {:>8.3} {:>8}{}",
                f.name,
                opt(f.final_position_error_m, 4),
                opt(f.rms_position_error_last10s_m, 4),
                settle(f.position_settle_s),
                settle(f.attitude_settle_s),
                settle(f.surface_settle_s),
                amax(&f.max_abs_us).0,
                amax(&f.max_abs_tau).0,
                amax(&f.max_abs_x2).0,
                opt(f.roll_pitch_oscillation_last20s_rad, 4),
                f.lost_at_s
                    .map(|t| format!("  (lost at {t:.3} s)"))
                    .unwrap_or_default(),
            );
        }
        let sep = self
            .min_separation_m
            .map_or("n/a".to_string(), |d| format!("{d:.3} m"));
        let _ = writeln!(out, "nan: {} | min separation: {sep}", self.nan);
        let _ = writeln!(out, "claims:");
        for c in &self.claims {
            let verdict = if c.holds { "holds" } else { "DOES NOT HOLD" };
            let _ = writeln!(out, "  [{verdict:^13}] {}: {}", c.claim, c.figure);
        }
        for n in &self.notes {
            let _ = writeln!(out, "note: {n}");
        }
        out
    }
}

fn opt(x: Option<f64>, digits: usize) -> String {
    x.map_or("-".to_string(), |v| format!("{v:.digits$}"))
}

fn settle(x: Option<f64>) -> String {
    x.map_or("never".to_string(), |v| format!("{v:.3}"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use ptswarm_trace::record::VehicleRecord;

    const DT: f64 = 0.01;

    fn cfg(n: usize, protocol: &str) -> SummaryConfig {
        SummaryConfig {
            protocol: protocol.into(),
            dt: DT,
            followers: (1..=n).map(|i| format!("F{i}")).collect(),
            ..SummaryConfig::default()
        }
    }

    /// A well-behaved follower i at time t: everything converges at `1 + i` seconds.
    fn good_vehicle(i: usize, t: f64) -> VehicleRecord {
        let settled = t >= 1.0 + i as f64;
        let base = [4.0 * i as f64, 0.0, 10.0];
        let err = if settled { 0.01 } else { 1.0 };
        VehicleRecord {
            p: [base[0] + err, base[1], base[2]],
            v: [1.0, 2.0, 2.0],
            theta: [0.01 * (t * 3.0).sin(), 0.0, 0.0],
            target: base,
            us: [if t < 0.5 { -4.5 } else { 1.0 }, 0.5, 0.2],
            tau_cmd: [3.0, 0.1, 0.1],
            tau: [0.99, 0.1, 0.1],
            x2: [1.0, -2.0, 0.5],
            x3: [if settled { 1e-4 } else { 0.1 }, 0.0, 0.0],
            s: [if t >= 0.5 + 0.5 * i as f64 { 1e-4 } else { 0.5 }, 0.0, 0.0],
            ..Default::default()
        }
    }

    fn run(
        cfg: SummaryConfig,
        secs: f64,
        mut vehicle: impl FnMut(usize, f64) -> VehicleRecord,
    ) -> RunSummary {
        let n = cfg.followers.len();
        let mut sut = SummaryBuilder::new(cfg);
        let ticks = (secs / DT).round() as u64;
        for k in 0..=ticks {
            let t = k as f64 * DT;
            sut.observe(&TickRecord {
                tick: k,
                t,
                vehicles: (0..n).map(|i| vehicle(i, t)).collect(),
                ..Default::default()
            });
        }
        sut.finish(ticks + 1, "abc", serde_json::Value::Null)
    }

    fn near(a: Option<f64>, b: f64) -> bool {
        a.is_some_and(|a| (a - b).abs() < 1e-9)
    }

    #[test]
    fn summary_settle_times_and_proposed_claims_works() {
        let sut = run(cfg(3, "proposed"), 30.0, good_vehicle);
        assert_eq!(sut.ticks_observed, 3001);
        for (i, f) in sut.followers.iter().enumerate() {
            assert!(near(f.attitude_settle_s, 1.0 + i as f64), "{f:?}");
            assert!(near(f.position_settle_s, 1.0 + i as f64), "{f:?}");
            assert!(near(f.surface_settle_s, 0.5 + 0.5 * i as f64), "{f:?}");
            assert!(near(f.final_position_error_m, 0.01));
            assert!(near(f.rms_position_error_last10s_m, 0.01));
            assert_eq!(f.max_abs_us, [4.5, 0.5, 0.2]);
            assert_eq!(f.max_abs_tau_cmd[0], 3.0);
            assert!((f.max_speed_mps - 3.0).abs() < 1e-12);
        }
        let ids: Vec<&str> = sut.claims.iter().map(|c| c.id.as_str()).collect();
        assert_eq!(
            ids,
            [
                "attitude_within_ta",
                "surface_within_tas",
                "us_within_umax",
                "tau_within_tau_max",
                "formation_final_error",
                "speed_within_vmax",
                "no_nan",
                "no_collision"
            ]
        );
        assert!(sut.all_claims_hold(), "{}", sut.print_table());
        assert_eq!(
            sut.claim("attitude_within_ta").unwrap().figure,
            "worst 3.00 s (F3)"
        );
        let tau = &sut.claim("tau_within_tau_max").unwrap().figure;
        assert!(
            tau.contains("before saturation max 3 N m (F1, tau_phi)"),
            "{tau}"
        );
        assert!(!sut.nan);
        assert!(near(sut.min_separation_m, 4.0));
    }

    #[test]
    fn summary_late_or_missing_convergence_fails_claims_works() {
        // F2's attitude error spikes at 7 s: it settles only after Ta.
        let sut = run(cfg(3, "proposed"), 30.0, |i, t| {
            let mut v = good_vehicle(i, t);
            if i == 1 && (7.0..7.05).contains(&t) {
                v.x3[1] = -0.2;
            }
            if i == 2 {
                v.s[2] = 0.01 * (t * 10.0).sin() + 0.02; // never below 1e-3
                v.us[1] = -5.5;
            }
            v
        });
        let att = sut.claim("attitude_within_ta").unwrap();
        assert!(!att.holds);
        assert_eq!(att.figure, "worst 7.05 s (F2)");
        let surf = sut.claim("surface_within_tas").unwrap();
        assert!(!surf.holds);
        assert_eq!(surf.figure, "never settles (F3)");
        assert_eq!(sut.followers[2].surface_settle_s, None);
        let us = sut.claim("us_within_umax").unwrap();
        assert!(
            !us.holds && us.figure.contains("5.5 (F3, y) vs umax 5"),
            "{us:?}"
        );
        let table = sut.print_table();
        eprintln!("{table}");
        assert!(table.contains("DOES NOT HOLD"));
        assert_eq!(table.lines().filter(|l| l.starts_with("F")).count(), 3);
    }

    #[test]
    fn summary_detects_nan_and_collision_works() {
        let sut = run(cfg(2, "proposed"), 2.0, |i, t| {
            let mut v = good_vehicle(i, t);
            v.p = [0.0, 0.0, 10.0];
            if i == 1 {
                v.p = [0.3 + t, 0.0, 10.0]; // passes within 0.3 m of F1 at t = 0
                if t > 1.5 {
                    v.tau_cmd[2] = f64::NAN;
                }
            }
            v
        });
        assert!(sut.nan);
        let nan = sut.nan_first.as_ref().unwrap();
        assert_eq!(nan.vehicle, "F2");
        assert!((nan.t_s - 1.51).abs() < 1e-9);
        assert!(!sut.claim("no_nan").unwrap().holds);
        let sep = sut.claim("no_collision").unwrap();
        assert!(!sep.holds, "{sep:?}");
        assert!(near(sut.min_separation_m, 0.3));
        assert_eq!(sut.min_separation_at.as_ref().unwrap().b, "F2");
        // NaN appears as null in the JSON, not as invalid JSON.
        let json: serde_json::Value = serde_json::from_str(&sut.to_json_pretty()).unwrap();
        assert_eq!(json["nan"], true);
    }

    #[test]
    fn summary_excludes_samples_after_loss_works() {
        let sut = run(cfg(2, "proposed"), 30.0, |i, t| {
            let mut v = good_vehicle(i, t);
            if i == 1 && t >= 10.0 {
                v.status = VehicleStatus::Lost;
                v.p[2] = 10.0 - (t - 10.0) * 5.0; // falls
                v.x3[0] = 1.0;
            }
            v
        });
        let f2 = &sut.followers[1];
        assert!(near(f2.lost_at_s, 10.0));
        assert_eq!(f2.lost_status, Some(VehicleStatus::Lost));
        let json = serde_json::to_value(&sut).unwrap();
        assert_eq!(json["followers"]["F2"]["lost_status"], "Lost");
        assert_eq!(f2.samples, 1000);
        assert!(near(f2.final_position_error_m, 0.01));
        assert!(near(f2.attitude_settle_s, 2.0));
        assert!(sut.notes.iter().any(|n| n.contains("F2 was Lost")));
        let formation = sut.claim("formation_final_error").unwrap();
        assert!(formation.holds);
        assert!(
            formation.figure.contains("F2 from 10.00 s"),
            "{formation:?}"
        );
    }

    #[test]
    fn summary_figures_cover_a_rejoin_and_the_end_of_the_run_works() {
        // F2 lost 3-5 s (far off), cut off 5-6 s, back in formation from 6 s to the end.
        let sut = run(cfg(2, "proposed"), 30.0, |i, t| {
            let mut v = good_vehicle(i, t);
            if i == 1 {
                if (3.0..5.0).contains(&t) {
                    v.status = VehicleStatus::Lost;
                    v.p[0] += 1.6;
                } else if (5.0..6.0).contains(&t) {
                    v.status = VehicleStatus::CutOff;
                    v.p[0] += 0.8;
                } else if t >= 6.0 {
                    v.p[0] = v.target[0] + 0.03;
                }
            }
            v
        });
        let f2 = &sut.followers[1];
        assert!(near(f2.lost_at_s, 3.0));
        assert_eq!(f2.lost_status, Some(VehicleStatus::Lost));
        assert!(!f2.lost_for_good);
        assert_eq!(f2.status_at_end, Some(VehicleStatus::Active));
        assert_eq!(f2.lost_intervals.len(), 1);
        assert!((f2.lost_intervals[0][0] - 3.0).abs() < 1e-9);
        assert!((f2.lost_intervals[0][1] - 5.0).abs() < 1e-9);
        assert_eq!(f2.cut_off_intervals.len(), 1);
        assert!((f2.cut_off_intervals[0][1] - 6.0).abs() < 1e-9);
        // The final error is the one at the end of the run, not at the loss.
        assert!(near(f2.final_position_error_m, 0.03), "{f2:?}");
        assert!(near(f2.final_position_error_at_s, 30.0));
        assert_eq!(f2.samples, 3001 - 300);
        let h = &f2.healthy_intervals;
        assert_eq!(h.len(), 2, "{h:?}");
        assert!(near(Some(h[0].from_s), 0.0) && (h[0].to_s - 2.99).abs() < 1e-9);
        assert_eq!(h[0].samples, 300);
        assert!(near(h[0].final_position_error_m, 0.01));
        assert!((h[1].from_s - 6.0).abs() < 1e-9 && near(Some(h[1].to_s), 30.0));
        assert_eq!(h[1].samples, 2401);
        assert!(near(h[1].rms_position_error_m, 0.03));
        // Settled for good counts from the return.
        assert!(near(f2.position_settle_s, 6.0), "{f2:?}");
        assert!(sut
            .notes
            .iter()
            .any(|n| n.contains("F2 was Lost from t = 3.000 s and flew")));
        // Round trip through the JSON keeps the new fields.
        let back: RunSummary = serde_json::from_str(&sut.to_json_pretty()).unwrap();
        assert_eq!(back.followers[1].lost_intervals, f2.lost_intervals);
        assert_eq!(back.followers[1].healthy_intervals.len(), 2);
    }

    #[test]
    fn summary_says_lost_for_good_works() {
        let sut = run(cfg(2, "proposed"), 10.0, |i, t| {
            let mut v = good_vehicle(i, t);
            if i == 0 && t >= 4.0 {
                v.status = VehicleStatus::Lost;
            }
            v
        });
        let f1 = &sut.followers[0];
        assert!(f1.lost_for_good);
        assert_eq!(f1.status_at_end, Some(VehicleStatus::Lost));
        assert_eq!(f1.lost_intervals.len(), 1);
        assert!((f1.lost_intervals[0][0] - 4.0).abs() < 1e-9);
        assert!(near(Some(f1.lost_intervals[0][1]), 10.0));
        assert!((f1.final_position_error_at_s.unwrap() - 3.99).abs() < 1e-9);
        assert!(sut
            .notes
            .iter()
            .any(|n| n.contains("F1 was Lost from t = 4.000 s to the end (lost for good)")));
        assert!(!sut.followers[1].lost_for_good);
    }

    #[test]
    fn summary_flags_separation_violation_after_a_fault_with_its_cause_works() {
        // F2 lost at 2 s drifts into F1 (4 m away) at 1 m/s: closer than 0.5 m from 5.5 s.
        let mut b = SummaryBuilder::new(cfg(3, "proposed"));
        for k in 0..=1000u64 {
            let t = k as f64 * DT;
            let vehicles = (0..3)
                .map(|i| {
                    let mut v = good_vehicle(i, t);
                    v.p = [4.0 * i as f64, 0.0, 10.0];
                    if i == 1 && t >= 2.0 {
                        v.status = VehicleStatus::Lost;
                        v.p[0] = 4.0 - (t - 2.0);
                    }
                    v
                })
                .collect();
            b.observe(&TickRecord {
                tick: k,
                t,
                vehicles,
                ..Default::default()
            });
        }
        let faults = serde_json::json!({"faults": [
            {"tick": 200, "t": 2.0, "target": "F2", "kind": "dead", "detected_by": "plant",
             "detected_after_ms": 3.0, "policy": "hold"},
            {"tick": 900, "t": 9.0, "target": "leader", "kind": "hung", "detected_by": "F1",
             "detected_after_ms": null, "policy": "hold"}
        ]});
        let sut = b.finish(1001, "x", faults);
        assert!(sut.separation_violated_after_fault);
        assert_eq!(sut.separation_violations_total, 1);
        let v = &sut.separation_violations[0];
        assert_eq!((v.a.as_str(), v.b.as_str()), ("F1", "F2"));
        assert!((v.from_s - 5.51).abs() < 1e-9, "{v:?}");
        assert!(v.after_fault);
        assert_eq!(v.b_status, VehicleStatus::Lost);
        assert!(
            v.cause
                .contains("F2 Lost (last fault: F2 dead at 2.000 s, policy hold)"),
            "{}",
            v.cause
        );
        assert!(!v.cause.contains("leader"), "{}", v.cause);
        assert!(sut
            .notes
            .iter()
            .any(|n| n.contains("between F1 and F2") && n.contains("after a fault")));
        let json: serde_json::Value = serde_json::from_str(&sut.to_json_pretty()).unwrap();
        assert_eq!(json["separation_violated_after_fault"], true);
        assert_eq!(json["separation_violations"][0]["b_status"], "Lost");
    }

    #[test]
    fn summary_violation_before_any_fault_is_not_flagged_works() {
        let sut = run(cfg(2, "proposed"), 2.0, |i, t| {
            let mut v = good_vehicle(i, t);
            v.p = [0.3 * i as f64 + t, 0.0, 10.0];
            v
        });
        assert_eq!(sut.separation_violations.len(), 1);
        assert!(!sut.separation_violated_after_fault);
        assert!(sut.separation_violations[0]
            .cause
            .contains("before any fault"));
        assert!(!sut.claim("no_collision").unwrap().holds);
    }

    #[test]
    fn summary_windows_cover_the_last_seconds_works() {
        // Error 0.3 m before 25 s and 0.1 m after: the last 10 s (20..=30) hold 500 samples
        // of each (plus the one at 30 s).
        let sut = run(cfg(1, "fixed-time"), 30.0, |_, t| {
            let mut v = good_vehicle(0, t);
            v.p[0] = v.target[0] + if t < 25.0 - 1e-9 { 0.3 } else { 0.1 };
            v.x3[0] = if t < 10.0 {
                1.0
            } else if (t * 100.0).round() as i64 % 2 == 0 {
                0.05
            } else {
                -0.05
            };
            v.us[2] = if t < 29.0 { 2.0 } else { 40.0 };
            v
        });
        let f = &sut.followers[0];
        let expected = ((500.0 * 0.09 + 501.0 * 0.01) / 1001.0_f64).sqrt();
        assert!(near(f.rms_position_error_last10s_m, expected), "{f:?}");
        // The roll error alternates +-0.05 over the last 20 s (the 1.0 before 10 s is outside).
        let osc = f.roll_pitch_oscillation_last20s_rad.unwrap();
        assert!((osc - 0.05).abs() < 1e-4, "{osc}");
        assert!(sut.all_claims_hold(), "{}", sut.print_table());
        assert_eq!(
            sut.claims.iter().map(|c| c.id.as_str()).collect::<Vec<_>>(),
            [
                "us_reaches_tens",
                "residual_error_does_not_converge",
                "roll_pitch_keep_oscillating",
                "no_nan",
                "no_collision"
            ]
        );

        // A calm fixed-time run does not reproduce the paper's comparison.
        let calm = run(cfg(1, "fixed-time"), 30.0, good_vehicle);
        for id in [
            "us_reaches_tens",
            "residual_error_does_not_converge",
            "roll_pitch_keep_oscillating",
        ] {
            assert!(!calm.claim(id).unwrap().holds, "{id}");
        }
    }

    #[test]
    fn summary_json_keeps_follower_order_and_merges_extra_works() {
        let mut c = cfg(3, "proposed");
        c.followers = vec!["F10".into(), "F2".into(), "A".into()];
        let mut b = SummaryBuilder::new(c);
        b.observe(&TickRecord {
            vehicles: (0..3).map(|i| good_vehicle(i, 0.0)).collect(),
            ..Default::default()
        });
        let sut = b.finish(
            1,
            "d1",
            serde_json::json!({"processes": 6, "faults": [], "ticks": "clash"}),
        );
        let text = serde_json::to_string(&sut).unwrap();
        let (a, b, c) = (
            text.find("\"F10\"").unwrap(),
            text.find("\"F2\"").unwrap(),
            text.find("\"A\"").unwrap(),
        );
        assert!(a < b && b < c, "{text}");
        let json: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(json["processes"], 6);
        assert_eq!(json["ticks"], 1);
        assert_eq!(json["extra_ticks"], "clash");
        assert_eq!(json["trace_digest"], "d1");
        assert_eq!(json["criteria"]["umax"], 5.0);
        assert!(json["followers"]["F2"]["attitude_settle_s"].is_null());
        for key in [
            "final_position_error_m",
            "rms_position_error_last10s_m",
            "position_settle_s",
            "attitude_settle_s",
            "surface_settle_s",
            "max_abs_us",
            "max_abs_tau_cmd",
            "max_abs_tau",
            "max_abs_x2",
            "max_speed_mps",
            "max_abs_roll_pitch_rad",
            "roll_pitch_oscillation_last20s_rad",
        ] {
            assert!(json["followers"]["A"].get(key).is_some(), "{key}");
        }
        assert_eq!(json["claims"][0]["holds"], false);
    }

    #[test]
    fn summary_handles_64_followers_for_30000_ticks_quickly_works() {
        let n = 64;
        let mut c = cfg(n, "proposed");
        c.dt = 1e-3;
        let mut sut = SummaryBuilder::new(c);
        let mut tick = TickRecord {
            vehicles: (0..n).map(|i| good_vehicle(i, 0.0)).collect(),
            ..Default::default()
        };
        let start = std::time::Instant::now();
        for k in 0..30_000u64 {
            tick.tick = k;
            tick.t = k as f64 * 1e-3;
            for (i, v) in tick.vehicles.iter_mut().enumerate() {
                v.p[1] = (tick.t + i as f64).sin();
            }
            sut.observe(&tick);
        }
        let s = sut.finish(30_000, "", serde_json::Value::Null);
        let elapsed = start.elapsed();
        assert_eq!(s.followers.len(), 64);
        assert!(elapsed.as_secs_f64() < 20.0, "{elapsed:?}");
        eprintln!("64 followers x 30000 ticks: {elapsed:?}");
    }

    #[test]
    fn summary_json_reads_back_into_the_typed_summary_works() {
        let mut sut = run(cfg(3, "proposed"), 12.0, |i, t| {
            let mut v = good_vehicle(i, t);
            if i == 2 && t >= 11.0 {
                v.status = VehicleStatus::CutOff;
            }
            v
        });
        sut.merge_extra(serde_json::json!({"processes": {"plant": 1}, "wall_time_s": 2.5}));
        let text = sut.to_json_pretty();
        let back: RunSummary = serde_json::from_str(&text).unwrap();
        assert_eq!(back, sut);
        assert_eq!(
            back.followers
                .iter()
                .map(|f| f.name.as_str())
                .collect::<Vec<_>>(),
            ["F1", "F2", "F3"]
        );
        assert_eq!(back.followers[2].lost_status, Some(VehicleStatus::CutOff));
        assert_eq!(back.extra["wall_time_s"], 2.5);
        assert_eq!(back.criteria, Criteria::default());

        // Non-finite numbers are written as null and read back as NaN (or None).
        let mut nan = sut.clone();
        nan.followers[0].max_speed_mps = f64::NAN;
        nan.followers[0].max_abs_us[1] = f64::INFINITY;
        nan.followers[0].final_position_error_m = Some(f64::NAN);
        let back: RunSummary = serde_json::from_str(&nan.to_json_pretty()).unwrap();
        assert!(back.followers[0].max_speed_mps.is_nan());
        assert!(back.followers[0].max_abs_us[1].is_nan());
        assert_eq!(
            back.followers[0].max_abs_us[0],
            sut.followers[0].max_abs_us[0]
        );
        assert_eq!(back.followers[0].final_position_error_m, None);

        let dir = std::env::temp_dir().join(format!("ptswarm-eval-summary-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("summary.json");
        assert!(RunSummary::read_if_present(&path).unwrap().is_none());
        std::fs::write(&path, &text).unwrap();
        assert_eq!(RunSummary::read(&path).unwrap(), sut);
        std::fs::write(&path, "{").unwrap();
        assert!(matches!(
            RunSummary::read_if_present(&path),
            Err(EvalError::Json { .. })
        ));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
