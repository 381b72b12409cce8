//! `report.md`: the run, the claims table and the follower metrics of the typed summary, the
//! faults of the trace, and every figure with its caption.

use std::fmt::Write as _;

use ptswarm_eval::{Criteria, RunSummary};

use crate::data::Data;
use crate::plot::short;

fn md_cell(s: &str) -> String {
    s.replace('|', "\\|").replace('\n', " ")
}

/// A metric with `digits` decimals; `None` (never, or not finite) as "never".
fn metric(v: Option<f64>, digits: usize) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{x:.digits$}"),
        _ => "never".into(),
    }
}

/// The serde form of a record field (a string for strings and for the fault enums).
fn serde_text<T: serde::Serialize>(v: &T) -> String {
    match serde_json::to_value(v) {
        Ok(serde_json::Value::String(s)) => s,
        Ok(other) => other.to_string(),
        Err(e) => format!("?({e})"),
    }
}

/// report.md of `data`, with the claims of `summary`, the `figures` as (file, caption), and the
/// `warnings`; `criteria` are the limits the figures were drawn with.
pub(crate) fn markdown(
    data: &Data,
    summary: Option<&RunSummary>,
    figures: &[(&str, String)],
    warnings: &[String],
    criteria: &Criteria,
) -> String {
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# ptswarm run report: {} ({}, {})\n",
        data.scenario, data.protocol, data.mode
    );
    let _ = writeln!(
        md,
        "{} recorded ticks up to t = {:.3} s, {} followers, {} faults. Limits: umax = {}, tau_max = {}, Tas = {} s, Ta = {} s.\n",
        data.ticks,
        data.t_end,
        data.vehicles.len(),
        data.faults.len(),
        short(criteria.umax),
        short(criteria.tau_max),
        short(criteria.t_as),
        short(criteria.t_a)
    );
    for w in warnings {
        let _ = writeln!(md, "> **Warning:** {w}\n");
    }
    if let Some(s) = summary {
        let _ = writeln!(md, "## Claims (model doc section 7)\n");
        let _ = writeln!(md, "| claim | figure | holds |\n|---|---|---|");
        for c in &s.claims {
            let holds = if c.holds {
                "holds"
            } else {
                "**DOES NOT HOLD**"
            };
            let _ = writeln!(
                md,
                "| {} | {} | {holds} |",
                md_cell(&c.claim),
                md_cell(&c.figure)
            );
        }
        if !s.followers.is_empty() {
            let _ = writeln!(md, "\n## Followers\n");
            let _ = writeln!(
                md,
                "| follower | final error (m) | RMS last 10 s (m) | position settle (s) | attitude settle (s) | surface settle (s) | lost at (s) |\n|---|---|---|---|---|---|---|"
            );
            for f in &s.followers {
                let lost = f.lost_at_s.map_or("-".into(), |t| format!("{t:.3}"));
                let _ = writeln!(
                    md,
                    "| {} | {} | {} | {} | {} | {} | {lost} |",
                    md_cell(&f.name),
                    metric(f.final_position_error_m, 4),
                    metric(f.rms_position_error_last10s_m, 4),
                    metric(f.position_settle_s, 3),
                    metric(f.attitude_settle_s, 3),
                    metric(f.surface_settle_s, 3),
                );
            }
        }
        for n in &s.notes {
            let _ = writeln!(md, "\nNote: {n}");
        }
        md.push('\n');
    }
    if !data.faults.is_empty() {
        let _ = writeln!(md, "## Faults\n\n| t (s) | target | kind | detected after (ms) | policy |\n|---|---|---|---|---|");
        for f in &data.faults {
            let _ = writeln!(
                md,
                "| {:.3} | {} | {} | {:.1} | {} |",
                f.t,
                md_cell(&serde_text(&f.target)),
                md_cell(&serde_text(&f.kind)),
                f.detected_after_ms,
                md_cell(&serde_text(&f.policy))
            );
        }
        md.push('\n');
    }
    let _ = writeln!(md, "## Figures\n");
    for (i, (file, caption)) in figures.iter().enumerate() {
        let _ = writeln!(md, "![{file}]({file})\n\n*Figure {}: {caption}*\n", i + 1);
    }
    md
}
