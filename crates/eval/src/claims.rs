//! The claims of model doc section 7 (the paper's results) judged on a [`RunSummary`]: which hold
//! for this run, and the figure that decides each.

use serde::{Deserialize, Serialize};

use crate::summary::{Criteria, FollowerSummary, RunSummary};

/// One claim of model doc section 7 and whether this run reproduces it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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

/// Largest component and its index (NaN wins, so that it shows).
pub(crate) fn amax(x: &[f64; 3]) -> (f64, usize) {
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
    s: &RunSummary,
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

fn no_nan_claim(s: &RunSummary) -> Claim {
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

fn separation_claim(s: &RunSummary, cfg: &Criteria) -> Claim {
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

fn us_max(s: &RunSummary) -> Option<(f64, String)> {
    worst_axis(&s.followers, |f| &f.max_abs_us)
        .map(|(v, f, k)| (v, format!("max |U_s| {} ({}, {})", num(v), f.name, XYZ[k])))
}

/// The claims of model doc section 7 for `s.protocol`, judged with `cfg`.
pub(crate) fn claims(s: &RunSummary, cfg: &Criteria) -> Vec<Claim> {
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
