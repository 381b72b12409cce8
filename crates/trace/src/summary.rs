//! [`SummaryBuilder`]: online metrics over every tick, and the claims of spec section 6, written
//! as `summary.json` ([`Summary`] serializes to it) and printed by [`Summary::print_table`].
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
//!   "trace_digest": hex,
//!   "followers": { "<name>": {            (object in follower order)
//!       "samples": ticks used (Active only, up to the first tick it was not),
//!       "lost_at_s": null | time of the first tick whose status was not Active,
//!       "lost_status": null | "Lost" | "CutOff",
//!       "final_position_error_m", "rms_position_error_last10s_m",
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
//! which the quantity stays below its tolerance until the last sample. A follower's metrics use
//! only its samples before the first tick at which its status was not Active (noted in `notes`).

use std::collections::VecDeque;

use serde::ser::{SerializeMap, Serializer};
use serde::Serialize;

use crate::record::{TickRecord, TraceHeader, VehicleRecord, VehicleStatus};

/// Length of the window of `rms_position_error_last10s_m` (s).
pub const RMS_WINDOW_S: f64 = 10.0;
/// Length of the window of `roll_pitch_oscillation_last20s_rad` (s).
pub const OSCILLATION_WINDOW_S: f64 = 20.0;

/// What the summary needs to know about the run, and the acceptance criteria.
#[derive(Debug, Clone, PartialEq, Serialize)]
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

impl Default for SummaryConfig {
    /// The paper scenario (spec sections 3, 4 and 6) with no follower names.
    fn default() -> Self {
        Self {
            scenario: "paper".into(),
            mode: "sim".into(),
            protocol: "proposed".into(),
            dt: 1e-3,
            duration_s: 30.0,
            followers: Vec::new(),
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

#[derive(Debug, Clone, Default)]
struct FollowerAcc {
    samples: u64,
    lost: Option<(f64, VehicleStatus)>,
    final_err: Option<f64>,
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
    fn observe(&mut self, t: f64, v: &VehicleRecord, cfg: &SummaryConfig) {
        if self.lost.is_some() {
            return;
        }
        if v.status != VehicleStatus::Active {
            self.lost = Some((t, v.status));
            return;
        }
        self.samples += 1;
        let err = norm([
            v.p[0] - v.target[0],
            v.p[1] - v.target[1],
            v.p[2] - v.target[2],
        ]);
        self.final_err = Some(err);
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

    fn finish(&self, name: &str) -> FollowerSummary {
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
        FollowerSummary {
            name: name.to_string(),
            samples: self.samples,
            lost_at_s: self.lost.map(|l| l.0),
            lost_status: self.lost.map(|l| format!("{:?}", l.1)),
            final_position_error_m: self.final_err,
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

/// Appends `sample` and drops samples older than `from` (with a margin of a nanosecond, so
/// that a window of exactly 10 s at a 1 ms step holds 10 001 samples).
fn push_window<T>(w: &mut VecDeque<T>, sample: T, from: f64, time: impl Fn(&T) -> f64) {
    w.push_back(sample);
    while w.front().is_some_and(|s| time(s) < from - 1e-9) {
        w.pop_front();
    }
}

/// Where the first non-finite value was seen.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct NanAt {
    /// Tick number.
    pub tick: u64,
    /// Simulated time (s).
    pub t_s: f64,
    /// Vehicle name ("leader" for the leader's values).
    pub vehicle: String,
}

/// Where the minimum separation occurred.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SeparationAt {
    /// Tick number.
    pub tick: u64,
    /// Simulated time (s).
    pub t_s: f64,
    /// One vehicle of the pair.
    pub a: String,
    /// The other vehicle of the pair.
    pub b: String,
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
}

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
            } else if let Some(i) = tick.vehicles.iter().position(|v| {
                crate::fields::vehicle_f64s(v)
                    .iter()
                    .any(|x| !x.is_finite())
            }) {
                self.nan = Some((tick.tick, tick.t, i));
            }
        }
        for (acc, v) in self.acc.iter_mut().zip(&tick.vehicles) {
            acc.observe(tick.t, v, &self.cfg);
        }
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
            }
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
    pub fn finish(self, ticks: u64, digest: &str, extra: serde_json::Value) -> Summary {
        let followers: Vec<FollowerSummary> = self
            .acc
            .iter()
            .enumerate()
            .map(|(i, a)| a.finish(&self.name(i)))
            .collect();
        let mut notes = Vec::new();
        for f in &followers {
            if let (Some(t), Some(status)) = (f.lost_at_s, &f.lost_status) {
                notes.push(format!(
                    "{} was {status} from t = {t:.3} s: its metrics use only the samples before",
                    f.name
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
        let mut summary = Summary {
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
            trace_digest: digest.to_string(),
            followers,
            claims: Vec::new(),
            criteria: self.cfg.clone(),
            notes,
            extra: serde_json::Map::new(),
        };
        summary.claims = claims(&summary, &self.cfg);
        summary.merge_extra(extra);
        summary
    }
}

/// The metrics of one follower (see the module docs for their definitions).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FollowerSummary {
    /// Follower name (the key in summary.json, not repeated inside).
    #[serde(skip)]
    pub name: String,
    /// Ticks used (Active, before the first non-Active tick).
    pub samples: u64,
    /// Time of the first tick at which the status was not Active.
    pub lost_at_s: Option<f64>,
    /// That status ("Lost" or "CutOff").
    pub lost_status: Option<String>,
    /// |P - target| at the last sample (m).
    pub final_position_error_m: Option<f64>,
    /// RMS of |P - target| over the last 10 s of samples (m).
    pub rms_position_error_last10s_m: Option<f64>,
    /// Time after which |P - target| < `position_tol_m` for good (s); None = never.
    pub position_settle_s: Option<f64>,
    /// Time after which max |X3| < `attitude_tol` for good (s); None = never.
    pub attitude_settle_s: Option<f64>,
    /// Time after which max |S| < `surface_tol` for good (s); None = never.
    pub surface_settle_s: Option<f64>,
    /// max |U_s| per axis (m/s^2).
    pub max_abs_us: [f64; 3],
    /// max |tau~| per axis, before saturation (N m).
    pub max_abs_tau_cmd: [f64; 3],
    /// max |tau| per axis, after saturation (N m).
    pub max_abs_tau: [f64; 3],
    /// max |X2| per axis (m/s).
    pub max_abs_x2: [f64; 3],
    /// max |V| (m/s).
    pub max_speed_mps: f64,
    /// max of |phi| and |theta| (rad).
    pub max_abs_roll_pitch_rad: f64,
    /// RMS of the roll and of the pitch tracking error X3 over the last 20 s, the larger (rad).
    pub roll_pitch_oscillation_last20s_rad: Option<f64>,
}

/// One claim of spec section 6 and whether this run reproduces it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Claim {
    /// Stable identifier (`attitude_within_ta`, `no_nan`, ...).
    pub id: String,
    /// The claim, in words.
    pub claim: String,
    /// The figure that decides it, with the follower concerned, e.g. `worst 4.87 s (F3)`.
    pub figure: String,
    /// Whether the run reproduces the claim.
    pub holds: bool,
}

/// The content of summary.json (see the module docs for the layout).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// Scenario name.
    pub scenario: String,
    /// "sim" or "launch".
    pub mode: String,
    /// "proposed" or "fixed-time".
    pub protocol: String,
    /// Integration step (s).
    pub dt: f64,
    /// Configured duration (s).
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
    /// Hex digest over every tick.
    pub trace_digest: String,
    /// Per follower, in follower order (a JSON object keyed by name).
    #[serde(serialize_with = "ordered_followers")]
    pub followers: Vec<FollowerSummary>,
    /// The claims of spec section 6 for this protocol.
    pub claims: Vec<Claim>,
    /// The limits and tolerances the claims were judged with.
    #[serde(serialize_with = "criteria_only")]
    pub criteria: SummaryConfig,
    /// Lost followers and other caveats.
    pub notes: Vec<String>,
    /// The `extra` object given to [`SummaryBuilder::finish`], merged in.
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

fn criteria_only<S: Serializer>(c: &SummaryConfig, s: S) -> Result<S::Ok, S::Error> {
    #[derive(Serialize)]
    struct Criteria {
        umax: f64,
        vmax: f64,
        tau_max: f64,
        t_a: f64,
        t_as: f64,
        position_tol_m: f64,
        attitude_tol: f64,
        surface_tol: f64,
        final_error_tol_m: f64,
        min_separation_tol_m: f64,
        us_tens_threshold: f64,
        oscillation_tol_rad: f64,
    }
    Criteria {
        umax: c.umax,
        vmax: c.vmax,
        tau_max: c.tau_max,
        t_a: c.t_a,
        t_as: c.t_as,
        position_tol_m: c.position_tol_m,
        attitude_tol: c.attitude_tol,
        surface_tol: c.surface_tol,
        final_error_tol_m: c.final_error_tol_m,
        min_separation_tol_m: c.min_separation_tol_m,
        us_tens_threshold: c.us_tens_threshold,
        oscillation_tol_rad: c.oscillation_tol_rad,
    }
    .serialize(s)
}

/// Keys of [`Summary`] that `extra` must not shadow.
const SUMMARY_KEYS: [&str; 18] = [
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
    "trace_digest",
    "followers",
    "claims",
    "criteria",
    "notes",
    "extra",
];

impl Summary {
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

/// Largest component and its index (NaN wins, so that it shows).
fn amax(x: &[f64; 3]) -> (f64, usize) {
    let mut best = (x[0], 0);
    for (k, &v) in x.iter().enumerate().skip(1) {
        if v.is_nan() || v > best.0 {
            best = (v, k);
        }
        if best.0.is_nan() {
            break;
        }
    }
    best
}

/// Formats a number with at most 3 decimals (or 4 significant digits in exponent form for
/// very small or large values), without trailing zeros: `5`, `0.998`, `3.067e-6`.
fn num(x: f64) -> String {
    let a = x.abs();
    if !x.is_finite() || (a != 0.0 && !(1e-3..1e4).contains(&a)) {
        format!("{x:.3e}")
    } else {
        let s = format!("{x:.3}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        if s == "-0" {
            "0".into()
        } else {
            s.into()
        }
    }
}

const XYZ: [&str; 3] = ["x", "y", "z"];
const ANG: [&str; 3] = ["phi", "theta", "psi"];

/// Worst (largest) per-follower value over followers with samples; `None` metric = infinite.
fn worst(
    fs: &[FollowerSummary],
    metric: impl Fn(&FollowerSummary) -> Option<f64>,
) -> Option<(&FollowerSummary, Option<f64>)> {
    let mut best: Option<(&FollowerSummary, Option<f64>)> = None;
    for f in fs.iter().filter(|f| f.samples > 0) {
        let m = metric(f).filter(|v| !v.is_nan());
        let worse = match (&best, m) {
            (None, _) => true,
            (Some((_, None)), _) => false,
            (Some(_), None) => true,
            (Some((_, Some(b))), Some(v)) => v > *b,
        };
        if worse {
            best = Some((f, m));
        }
    }
    best
}

/// Worst per-axis array value: (value, follower, axis).
fn worst_axis(
    fs: &[FollowerSummary],
    metric: impl Fn(&FollowerSummary) -> &[f64; 3],
) -> Option<(f64, &FollowerSummary, usize)> {
    let mut best: Option<(f64, &FollowerSummary, usize)> = None;
    for f in fs.iter().filter(|f| f.samples > 0) {
        let (v, k) = amax(metric(f));
        let replace = match best {
            None => true,
            Some(b) if b.0.is_nan() => false,
            Some(b) => v.is_nan() || v > b.0,
        };
        if replace {
            best = Some((v, f, k));
        }
    }
    best
}

fn lost_suffix(fs: &[FollowerSummary]) -> String {
    let lost: Vec<String> = fs
        .iter()
        .filter_map(|f| f.lost_at_s.map(|t| format!("{} from {t:.2} s", f.name)))
        .collect();
    if lost.is_empty() {
        String::new()
    } else {
        format!("; samples excluded after loss: {}", lost.join(", "))
    }
}

fn settle_claim(
    s: &Summary,
    id: &str,
    what: &str,
    bound_name: &str,
    bound: f64,
    metric: impl Fn(&FollowerSummary) -> Option<f64>,
) -> Claim {
    let claim = format!("{what} converge within {bound_name} = {} s", num(bound));
    let (figure, holds) = match worst(&s.followers, metric) {
        None => ("no follower samples".to_string(), false),
        Some((f, None)) => (format!("never settles ({})", f.name), false),
        Some((f, Some(t))) => (format!("worst {t:.2} s ({})", f.name), t < bound),
    };
    Claim {
        id: id.into(),
        claim,
        figure: figure + &lost_suffix(&s.followers),
        holds,
    }
}

fn no_nan_claim(s: &Summary) -> Claim {
    Claim {
        id: "no_nan".into(),
        claim: "no NaN or infinite value in any state or command".into(),
        figure: match &s.nan_first {
            None => "none".into(),
            Some(n) => format!("first at t = {:.3} s ({})", n.t_s, n.vehicle),
        },
        holds: !s.nan,
    }
}

fn separation_claim(s: &Summary, cfg: &SummaryConfig) -> Claim {
    let (figure, holds) = match (s.min_separation_m, &s.min_separation_at) {
        (Some(d), Some(at)) => (
            format!("min {} m ({}-{} at {:.2} s)", num(d), at.a, at.b, at.t_s),
            d > cfg.min_separation_tol_m,
        ),
        _ => ("fewer than two vehicles".into(), true),
    };
    Claim {
        id: "no_collision".into(),
        claim: format!(
            "no collision: every pair stays more than {} m apart",
            num(cfg.min_separation_tol_m)
        ),
        figure,
        holds,
    }
}

fn us_max(s: &Summary) -> Option<(f64, String)> {
    worst_axis(&s.followers, |f| &f.max_abs_us)
        .map(|(v, f, k)| (v, format!("max |U_s| {} ({}, {})", num(v), f.name, XYZ[k])))
}

/// The claims of spec section 6 for `s.protocol`.
fn claims(s: &Summary, cfg: &SummaryConfig) -> Vec<Claim> {
    let mut out = Vec::new();
    let none = || ("no follower samples".to_string(), false);
    match s.protocol.as_str() {
        "proposed" => {
            out.push(settle_claim(
                s,
                "attitude_within_ta",
                "attitude errors (max |X3| < attitude_tol)",
                "Ta",
                cfg.t_a,
                |f| f.attitude_settle_s,
            ));
            out.push(settle_claim(
                s,
                "surface_within_tas",
                "sliding surfaces (max |S| < surface_tol)",
                "Tas",
                cfg.t_as,
                |f| f.surface_settle_s,
            ));
            let (figure, holds) = us_max(s).map_or_else(none, |(v, text)| {
                (format!("{text} vs umax {}", num(cfg.umax)), v <= cfg.umax)
            });
            out.push(Claim {
                id: "us_within_umax".into(),
                claim: format!(
                    "intermediate controls U_s within [-{0}, {0}]",
                    num(cfg.umax)
                ),
                figure,
                holds,
            });
            let after = worst_axis(&s.followers, |f| &f.max_abs_tau);
            let before = worst_axis(&s.followers, |f| &f.max_abs_tau_cmd);
            let (figure, holds) = match (after, before) {
                (Some((a, fa, ka)), Some((b, fb, kb))) => (
                    format!(
                        "after saturation max {} N m ({}, tau_{}); before saturation max {} N m ({}, tau_{})",
                        num(a),
                        fa.name,
                        ANG[ka],
                        num(b),
                        fb.name,
                        ANG[kb]
                    ),
                    a <= cfg.tau_max,
                ),
                _ => none(),
            };
            out.push(Claim {
                id: "tau_within_tau_max".into(),
                claim: format!(
                    "torques after saturation within [-{0}, {0}] N m",
                    num(cfg.tau_max)
                ),
                figure,
                holds,
            });
            let fin = worst(&s.followers, |f| f.final_position_error_m);
            let rms = worst(&s.followers, |f| f.rms_position_error_last10s_m);
            let (figure, holds) = match (fin, rms) {
                (Some((ff, Some(e))), Some((fr, r))) => (
                    format!(
                        "worst final {} m ({}); worst RMS last 10 s {} m ({})",
                        num(e),
                        ff.name,
                        r.map_or("n/a".into(), num),
                        fr.name
                    ),
                    e < cfg.final_error_tol_m,
                ),
                (Some((ff, _)), _) => (format!("final error not finite ({})", ff.name), false),
                _ => none(),
            };
            out.push(Claim {
                id: "formation_final_error".into(),
                claim: format!(
                    "formation: final |P - (P_d + Delta)| below {} m",
                    num(cfg.final_error_tol_m)
                ),
                figure: figure + &lost_suffix(&s.followers),
                holds,
            });
            let x2 = worst_axis(&s.followers, |f| &f.max_abs_x2);
            let speed = worst(&s.followers, |f| Some(f.max_speed_mps));
            let (figure, holds) = match (x2, speed) {
                (Some((v, f, k)), Some((fs, sp))) => (
                    format!(
                        "max |X2| {} m/s ({}, {}); max speed {} m/s ({})",
                        num(v),
                        f.name,
                        XYZ[k],
                        sp.map_or("n/a".into(), num),
                        fs.name
                    ),
                    v <= cfg.vmax,
                ),
                _ => none(),
            };
            out.push(Claim {
                id: "speed_within_vmax".into(),
                claim: format!(
                    "speed constraint: |X2| <= vmax = {} m/s per axis",
                    num(cfg.vmax)
                ),
                figure,
                holds,
            });
        }
        "fixed-time" => {
            let (figure, holds) =
                us_max(s).map_or_else(none, |(v, text)| (text, v >= cfg.us_tens_threshold));
            out.push(Claim {
                id: "us_reaches_tens".into(),
                claim: format!(
                    "unconstrained intermediate control reaches tens (max |U_s| >= {})",
                    num(cfg.us_tens_threshold)
                ),
                figure,
                holds,
            });
            let rms = worst(&s.followers, |f| f.rms_position_error_last10s_m);
            let best = s
                .followers
                .iter()
                .filter_map(|f| f.rms_position_error_last10s_m.map(|r| (r, &f.name)))
                .min_by(|a, b| a.0.total_cmp(&b.0));
            let (figure, holds) = match (rms, best) {
                (Some((f, Some(r))), Some((b, bn))) => (
                    format!(
                        "worst RMS last 10 s {} m ({}); best {} m ({bn})",
                        num(r),
                        f.name,
                        num(b)
                    ),
                    r > cfg.position_tol_m,
                ),
                _ => none(),
            };
            out.push(Claim {
                id: "residual_error_does_not_converge".into(),
                claim: format!(
                    "residual position error does not converge (RMS over the last 10 s > {} m)",
                    num(cfg.position_tol_m)
                ),
                figure,
                holds,
            });
            let osc = worst(&s.followers, |f| f.roll_pitch_oscillation_last20s_rad);
            let (figure, holds) = match osc {
                Some((f, Some(o))) => (
                    format!(
                        "max RMS of the roll/pitch error {} rad ({})",
                        num(o),
                        f.name
                    ),
                    o > cfg.oscillation_tol_rad,
                ),
                _ => none(),
            };
            out.push(Claim {
                id: "roll_pitch_keep_oscillating".into(),
                claim: format!(
                    "roll/pitch keep oscillating about their command (RMS of the roll/pitch error X3 over the last 20 s > {} rad)",
                    num(cfg.oscillation_tol_rad)
                ),
                figure,
                holds,
            });
        }
        _ => {}
    }
    out.push(no_nan_claim(s));
    out.push(separation_claim(s, cfg));
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::VehicleRecord;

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
    ) -> Summary {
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
        assert_eq!(f2.lost_status.as_deref(), Some("Lost"));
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
}
