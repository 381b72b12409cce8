//! The figures of a run report, as one table ([`FIGURES`]): the file, the title, what series to
//! draw, the paper's figure numbers and the caption. Drawing dispatches on [`Series`]; there is
//! one drawing function per kind of figure, not per figure.

use std::path::Path;

use plotters::prelude::*;

use ptswarm_eval::{Criteria, LatencyReport};

use crate::data::{Ch, Data, CLOSEUP_S};
use crate::plot::{
    bounds, color, draw_grid, draw_legend, legend_line, padded, root_area, short, text_style,
    DrawResult, Line, Panel, Style, MAX_LEGEND, PALETTE,
};

const AXES: [&str; 3] = ["x", "y", "z"];
const ANGLES: [&str; 3] = ["roll phi", "pitch theta", "yaw psi"];

/// A limit of the summary's criteria drawn as +- lines.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Limit {
    /// +-umax (intermediate control).
    Umax,
}

/// What a figure draws.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Series {
    /// 3-D trajectories of the leader and every follower.
    Trajectory3d,
    /// Top view (x, y) of the same trajectories.
    TrajectoryTop,
    /// One panel per axis: every follower's `ch` (solid) against its `target` (dashed), and
    /// the leader's position or velocity.
    Tracking {
        ch: Ch,
        target: Ch,
        unit: &'static str,
    },
    /// One panel per axis of `ch`, one line per follower, with +-`limit` dashed.
    PerAxis {
        ch: Ch,
        names: [&'static str; 3],
        unit: &'static str,
        symbol: &'static str,
        limit: Option<Limit>,
    },
    /// Torques before and after the saturation, per axis, with +-tau_max.
    Torques,
    /// X3 (`x3`) or S over 0..[`CLOSEUP_S`], with Tas and Ta marked.
    Closeup { x3: bool },
    /// latency.json's per-stage CDF.
    LatencyCdf,
    /// Tick-start lateness (paced) or interval between tick starts (lock-step).
    TickJitter,
}

/// One figure of the report.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct FigureSpec {
    /// PNG file name in the run directory.
    pub file: &'static str,
    /// Title, before " - scenario (protocol, mode)"; `{tau_max}` is filled in.
    pub title: &'static str,
    /// What to draw.
    pub series: Series,
    /// The paper's figure for the proposed method and, if any, for the fixed-time comparison.
    pub paper: Option<(u32, Option<u32>)>,
    /// Caption in report.md; `{paper}`, `{umax}`, `{tau_max}`, `{t_as}`, `{t_a}` are filled in.
    pub caption: &'static str,
    /// Caption of a fixed-time run, when it differs.
    pub caption_fixed_time: Option<&'static str>,
    /// Drawn only when the run has a latency.json.
    pub needs_latency: bool,
}

const fn fig(
    file: &'static str,
    title: &'static str,
    series: Series,
    paper: (u32, Option<u32>),
    caption: &'static str,
) -> FigureSpec {
    FigureSpec {
        file,
        title,
        series,
        paper: Some(paper),
        caption,
        caption_fixed_time: None,
        needs_latency: false,
    }
}

const fn per_axis(
    ch: Ch,
    names: [&'static str; 3],
    unit: &'static str,
    symbol: &'static str,
) -> Series {
    Series::PerAxis {
        ch,
        names,
        unit,
        symbol,
        limit: None,
    }
}

/// Every figure, in report order.
pub(crate) const FIGURES: [FigureSpec; 17] = [
    fig(
        "fig04_trajectory_3d.png",
        "3-D trajectories",
        Series::Trajectory3d,
        (4, None),
        "3-D trajectories of the leader and the followers ({paper}).",
    ),
    fig(
        "fig05_trajectory_top.png",
        "Trajectories, top view",
        Series::TrajectoryTop,
        (5, None),
        "Top view of the trajectories ({paper}).",
    ),
    fig(
        "fig06_positions.png",
        "Positions",
        Series::Tracking {
            ch: Ch::P,
            target: Ch::Target,
            unit: "m",
        },
        (6, None),
        "Positions per axis against the formation target P_d + Delta, dashed ({paper}).",
    ),
    fig(
        "fig07_velocities.png",
        "Velocities",
        Series::Tracking {
            ch: Ch::V,
            target: Ch::TargetV,
            unit: "m/s",
        },
        (7, None),
        "Velocities of the leader and the followers, dashed: P_d' + Delta' ({paper}).",
    ),
    fig(
        "fig08_attitude.png",
        "Attitude angles",
        per_axis(Ch::Theta, ANGLES, "rad", ""),
        (8, Some(21)),
        "Attitude angles ({paper}).",
    ),
    fig(
        "fig09_attitude_rates.png",
        "Attitude rates",
        per_axis(Ch::Omega, ANGLES, "rad/s", "d/dt"),
        (9, None),
        "Attitude angular rates ({paper}).",
    ),
    fig(
        "fig10_position_errors.png",
        "Position errors P - (P_d + Delta)",
        per_axis(Ch::PosErr, AXES, "m", "e_p"),
        (10, Some(19)),
        "Position errors P - (P_d + Delta) ({paper}).",
    ),
    fig(
        "fig11_velocity_errors.png",
        "Velocity errors X2 - P_d'",
        per_axis(Ch::VelErr, AXES, "m/s", "e_v"),
        (11, Some(20)),
        "Velocity errors X2 - P_d' = V - (P_d' + Delta') ({paper}).",
    ),
    fig(
        "fig12_attitude_errors.png",
        "Attitude angle errors X3",
        per_axis(Ch::X3, ANGLES, "rad", "X3"),
        (12, None),
        "Attitude angle errors X3 = Theta - Pc ({paper}).",
    ),
    fig(
        "fig13_rate_errors.png",
        "Attitude rate errors X4",
        per_axis(Ch::X4, ANGLES, "rad/s", "X4"),
        (13, None),
        "Attitude rate errors X4 = Theta' - Pc' ({paper}).",
    ),
    fig(
        "fig14_sliding_surfaces.png",
        "Sliding surfaces S",
        per_axis(Ch::S, ANGLES, "rad/s", "S"),
        (14, None),
        "Sliding surfaces S, Eq. 31 ({paper}).",
    ),
    FigureSpec {
        caption_fixed_time: Some(
            "Intermediate control U_s, unconstrained; +-umax = {umax} dashed for reference ({paper}).",
        ),
        ..fig(
            "fig15_intermediate_control.png",
            "Intermediate control U_s",
            Series::PerAxis {
                ch: Ch::Us,
                names: AXES,
                unit: "m/s^2",
                symbol: "U_s",
                limit: Some(Limit::Umax),
            },
            (15, Some(22)),
            "Intermediate control U_s with +-umax = {umax} dashed ({paper}).",
        )
    },
    fig(
        "fig16_torques.png",
        "Torques before / after saturation (dashed: +-tau_max = {tau_max})",
        Series::Torques,
        (16, None),
        "Torques before (left) and after (right) the Eq. 26 saturation, +-tau_max = {tau_max} dashed ({paper}).",
    ),
    fig(
        "fig17_surface_closeup.png",
        "Sliding surfaces S, 0-8 s",
        Series::Closeup { x3: false },
        (17, None),
        "Sliding surfaces over 0-8 s, every follower, Tas = {t_as} s and Ta = {t_a} s marked ({paper}; the paper shows F4 only).",
    ),
    fig(
        "fig18_attitude_error_closeup.png",
        "Attitude angle errors X3, 0-8 s",
        Series::Closeup { x3: true },
        (18, None),
        "Attitude angle errors over 0-8 s, every follower, Tas = {t_as} s and Ta = {t_a} s marked ({paper}; the paper shows F4 only).",
    ),
    FigureSpec {
        file: "latency_cdf.png",
        title: "Per-stage latency CDF (all followers)",
        series: Series::LatencyCdf,
        paper: None,
        caption: "Latency CDF of each tick stage over all followers, from latency.json (log x).",
        caption_fixed_time: None,
        needs_latency: true,
    },
    FigureSpec {
        file: "tick_jitter.png",
        title: "Tick jitter",
        series: Series::TickJitter,
        paper: None,
        caption: "Tick jitter: tick-start lateness of a paced run (latency.json), or the interval between tick starts of a lock-step run (trace stamps).",
        caption_fixed_time: None,
        needs_latency: true,
    },
];

/// What every figure is drawn from.
pub(crate) struct Ctx<'a> {
    pub data: &'a Data,
    pub criteria: &'a Criteria,
    pub latency: Option<&'a LatencyReport>,
    pub style: Style,
}

impl Ctx<'_> {
    /// `text` with the criteria's placeholders filled in.
    fn fill(&self, text: &str) -> String {
        let c = self.criteria;
        text.replace("{umax}", &short(c.umax))
            .replace("{tau_max}", &short(c.tau_max))
            .replace("{t_as}", &short(c.t_as))
            .replace("{t_a}", &short(c.t_a))
    }

    fn title(&self, what: &str) -> String {
        let d = self.data;
        format!(
            "{} - {} ({}, {})",
            self.fill(what),
            d.scenario,
            d.protocol,
            d.mode
        )
    }

    fn label(&self, i: usize) -> Option<String> {
        (i < MAX_LEGEND).then(|| self.data.vehicles[i].name.clone())
    }
}

impl FigureSpec {
    /// The caption of this figure for the run of `ctx`.
    pub(crate) fn caption(&self, ctx: &Ctx<'_>) -> String {
        let ft = ctx.data.fixed_time();
        let template = match self.caption_fixed_time {
            Some(c) if ft => c,
            _ => self.caption,
        };
        let paper = match self.paper {
            None => String::new(),
            Some((proposed, fixed)) => match (ft, fixed) {
                (true, Some(f)) => format!(
                    "paper Fig. {f} (fixed-time comparison; Fig. {proposed} for the proposed method)"
                ),
                (true, None) => {
                    format!("counterpart of paper Fig. {proposed} for the fixed-time comparison")
                }
                (false, _) => format!("paper Fig. {proposed}"),
            },
        };
        ctx.fill(template).replace("{paper}", &paper)
    }

    /// Draws this figure into `path`.
    pub(crate) fn draw(&self, path: &Path, ctx: &Ctx<'_>) -> DrawResult<()> {
        let title = ctx.title(self.title);
        match self.series {
            Series::Trajectory3d => trajectory_3d(path, ctx, &title),
            Series::TrajectoryTop => trajectory_top(path, ctx, &title),
            Series::Tracking { ch, target, unit } => {
                tracking(path, ctx, &title, self.title, ch, target, unit)
            }
            Series::PerAxis {
                ch,
                names,
                unit,
                symbol,
                limit,
            } => {
                let mut panels = per_axis_panels(ctx, ch, names, unit, symbol);
                if let Some(Limit::Umax) = limit {
                    let umax = ctx.criteria.umax;
                    for p in &mut panels {
                        p.hlines = vec![umax, -umax];
                        p.title
                            .push_str(&format!(" (dashed: +-umax = {})", short(umax)));
                    }
                }
                draw_grid(path, &ctx.style, &title, (3, 1), &panels)
            }
            Series::Torques => torques(path, ctx, &title),
            Series::Closeup { x3 } => closeup(path, ctx, &title, x3),
            Series::LatencyCdf => latency_cdf(path, ctx, &title),
            Series::TickJitter => jitter(path, ctx, &title),
        }
    }
}

/// One panel per axis of `ch`, one line per follower.
fn per_axis_panels<'a>(
    ctx: &Ctx<'a>,
    ch: Ch,
    names: [&str; 3],
    unit: &str,
    symbol: &str,
) -> Vec<Panel<'a>> {
    let data = ctx.data;
    (0..3)
        .map(|k| Panel {
            title: format!("{symbol} {}", names[k]),
            x_label: "t (s)".into(),
            y_label: format!("{symbol} {} ({unit})", names[k]),
            lines: (0..data.vehicles.len())
                .map(|i| Line {
                    pts: data.series(i, ch, k),
                    color: color(i),
                    label: ctx.label(i).filter(|_| k == 0),
                    dashed: false,
                })
                .collect(),
            ..Panel::default()
        })
        .collect()
}

fn trajectory_3d(path: &Path, ctx: &Ctx<'_>, title: &str) -> DrawResult<()> {
    let (data, style) = (ctx.data, &ctx.style);
    let root = root_area(path, style, title)?;
    let all = data
        .leader_traj
        .iter()
        .chain(data.vehicles.iter().flat_map(|v| v.traj.iter()));
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in all {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let r: Vec<(f64, f64)> = (0..3).map(|k| padded(lo[k], hi[k])).collect();
    let mut builder = ChartBuilder::on(&root);
    builder.margin(24);
    // plotters draws its second 3-D coordinate upwards: (x, z, y).
    let mut chart = builder.build_cartesian_3d(r[0].0..r[0].1, r[2].0..r[2].1, r[1].0..r[1].1)?;
    chart.with_projection(|mut pb| {
        pb.yaw = 0.7;
        pb.pitch = 0.35;
        pb.scale = 0.85;
        pb.into_matrix()
    });
    {
        let mut axes = chart.configure_axes();
        axes.light_grid_style(RGBColor(230, 230, 230))
            .max_light_lines(3);
        if style.text {
            axes.label_style(text_style(12));
        } else {
            axes.x_labels(0).y_labels(0).z_labels(0);
        }
        axes.draw()?;
    }
    let lines = std::iter::once(("leader P_d".to_string(), &data.leader_traj, BLACK)).chain(
        data.vehicles
            .iter()
            .enumerate()
            .map(|(i, v)| (v.name.clone(), &v.traj, color(i))),
    );
    for (n, (name, traj, c)) in lines.enumerate() {
        let s = chart.draw_series(LineSeries::new(
            traj.iter().map(|p| (p[0], p[2], p[1])),
            c.stroke_width(if n == 0 { 2 } else { 1 }),
        ))?;
        if style.text && n <= MAX_LEGEND {
            s.label(name).legend(legend_line(c, 2));
        }
    }
    if style.text {
        draw_legend(&mut chart, SeriesLabelPosition::UpperLeft, 12)?;
        root.draw(&Text::new(
            "axes: x (m), y (m) into the page, z (m) up",
            (20, style.size.1 as i32 - 60),
            text_style(13),
        ))?;
    }
    root.present()?;
    Ok(())
}

fn trajectory_top(path: &Path, ctx: &Ctx<'_>, title: &str) -> DrawResult<()> {
    let data = ctx.data;
    let xy = |traj: &[[f64; 3]]| traj.iter().map(|p| (p[0], p[1])).collect::<Vec<_>>();
    let leader = xy(&data.leader_traj);
    let followers: Vec<Vec<(f64, f64)>> = data.vehicles.iter().map(|v| xy(&v.traj)).collect();
    let mut lines = vec![Line {
        pts: &leader,
        color: BLACK,
        label: Some("leader P_d".into()),
        dashed: true,
    }];
    for (i, f) in followers.iter().enumerate() {
        lines.push(Line {
            pts: f,
            color: color(i),
            label: ctx.label(i),
            dashed: false,
        });
    }
    let all = lines.iter().flat_map(|l| l.pts.iter());
    let b = bounds(all).unwrap_or((0.0, 1.0, 0.0, 1.0));
    let panel = Panel {
        title: "top view".into(),
        x_label: "x (m)".into(),
        y_label: "y (m)".into(),
        lines,
        x_range: Some(padded(b.0, b.1)),
        ..Panel::default()
    };
    draw_grid(path, &ctx.style, title, (1, 1), &[panel])
}

fn tracking(
    path: &Path,
    ctx: &Ctx<'_>,
    title: &str,
    what: &str,
    ch: Ch,
    target: Ch,
    unit: &str,
) -> DrawResult<()> {
    let data = ctx.data;
    let leader = if ch == Ch::P {
        &data.leader_p
    } else {
        &data.leader_v
    };
    let panels: Vec<Panel<'_>> = (0..3)
        .map(|k| {
            let mut lines = vec![Line {
                pts: &leader[k].pts,
                color: BLACK,
                label: (k == 0).then(|| "leader".into()),
                dashed: false,
            }];
            for i in 0..data.vehicles.len() {
                lines.push(Line {
                    pts: data.series(i, ch, k),
                    color: color(i),
                    label: ctx.label(i).filter(|_| k == 0),
                    dashed: false,
                });
                lines.push(Line {
                    pts: data.series(i, target, k),
                    color: color(i),
                    label: None,
                    dashed: true,
                });
            }
            Panel {
                title: format!("{what} {} (dashed: leader + Delta)", AXES[k]),
                x_label: "t (s)".into(),
                y_label: format!("{} ({unit})", AXES[k]),
                lines,
                ..Panel::default()
            }
        })
        .collect();
    draw_grid(path, &ctx.style, title, (3, 1), &panels)
}

fn torques(path: &Path, ctx: &Ctx<'_>, title: &str) -> DrawResult<()> {
    let (data, lim) = (ctx.data, ctx.criteria);
    let mut panels = Vec::new();
    for k in 0..3 {
        for (ch, when) in [(Ch::TauCmd, "before"), (Ch::Tau, "after")] {
            panels.push(Panel {
                title: format!("tau_{} {when} saturation", ["phi", "theta", "psi"][k]),
                x_label: "t (s)".into(),
                y_label: "N m".into(),
                lines: (0..data.vehicles.len())
                    .map(|i| Line {
                        pts: data.series(i, ch, k),
                        color: color(i),
                        label: ctx.label(i).filter(|_| k == 0),
                        dashed: false,
                    })
                    .collect(),
                hlines: vec![lim.tau_max, -lim.tau_max],
                ..Panel::default()
            });
        }
    }
    draw_grid(path, &ctx.style, title, (3, 2), &panels)
}

fn closeup(path: &Path, ctx: &Ctx<'_>, title: &str, x3: bool) -> DrawResult<()> {
    let (data, lim) = (ctx.data, ctx.criteria);
    let unit = if x3 { "rad" } else { "rad/s" };
    let panels: Vec<Panel<'_>> = (0..3)
        .map(|k| Panel {
            title: format!("{} {}", if x3 { "X3" } else { "S" }, ANGLES[k]),
            x_label: "t (s)".into(),
            y_label: unit.into(),
            lines: data
                .vehicles
                .iter()
                .enumerate()
                .map(|(i, v)| Line {
                    pts: if x3 {
                        &v.close_x3[k].pts
                    } else {
                        &v.close_s[k].pts
                    },
                    color: color(i),
                    label: ctx.label(i).filter(|_| k == 0),
                    dashed: false,
                })
                .collect(),
            vlines: vec![
                (lim.t_as, format!(" Tas = {} s", short(lim.t_as))),
                (lim.t_a, format!(" Ta = {} s", short(lim.t_a))),
            ],
            x_range: Some((0.0, CLOSEUP_S.min(data.t_end.max(lim.t_a)).max(1e-3))),
            ..Panel::default()
        })
        .collect();
    draw_grid(path, &ctx.style, title, (3, 1), &panels)
}

fn latency_cdf(path: &Path, ctx: &Ctx<'_>, title: &str) -> DrawResult<()> {
    let style = &ctx.style;
    let root = root_area(path, style, title)?;
    let mut curves: Vec<(&str, Vec<(f64, f64)>)> = Vec::new();
    if let Some(lat) = ctx.latency {
        for stage in &lat.stages {
            let mut pts: Vec<(f64, f64)> = lat
                .cdf
                .get(stage)
                .map(|a| a.iter().map(|p| (p[0].max(0.01), p[1])).collect())
                .unwrap_or_default();
            // The CDF starts at 0 just below the smallest sample.
            if let Some(&(x, _)) = pts.first() {
                pts.insert(0, (x, 0.0));
            }
            if !pts.is_empty() {
                curves.push((stage.name(), pts));
            }
        }
    }
    let (mut x0, mut x1) = (f64::INFINITY, f64::NEG_INFINITY);
    for (_, pts) in &curves {
        for &(x, _) in pts {
            x0 = x0.min(x);
            x1 = x1.max(x);
        }
    }
    if !x0.is_finite() {
        (x0, x1) = (1.0, 1000.0);
    }
    let (x0, x1) = (x0 / 1.5, (x1 * 1.5).max(x0 * 10.0));
    let mut builder = ChartBuilder::on(&root);
    builder.margin(12);
    if style.text {
        builder.x_label_area_size(40).y_label_area_size(60);
        if curves.is_empty() {
            builder.caption("no stage stamps (sim run?)", text_style(15));
        }
    }
    let mut chart = builder.build_cartesian_2d((x0..x1).log_scale(), 0.0..1.02)?;
    {
        let mut mesh = chart.configure_mesh();
        if style.text {
            mesh.x_desc("latency (us, log scale)")
                .y_desc("fraction of samples <= latency")
                .label_style(text_style(12))
                .axis_desc_style(text_style(13))
                .x_label_formatter(&|v| short(*v));
        } else {
            mesh.x_labels(0).y_labels(0);
        }
        mesh.draw()?;
    }
    for (i, (stage, pts)) in curves.iter().enumerate() {
        let c = color(i);
        let s = chart.draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(2)))?;
        if style.text {
            s.label(*stage).legend(legend_line(c, 2));
        }
    }
    if style.text && !curves.is_empty() {
        draw_legend(&mut chart, SeriesLabelPosition::LowerRight, 12)?;
    }
    root.present()?;
    Ok(())
}

/// Log-2 bins from 1 us of `values` (us): `[lo, hi, count]`.
/// Log-2 bins from 1 us of `values` (us): `[lo, hi, count]`.
fn log_bins(values: &[f64]) -> Vec<(f64, f64, u64)> {
    let mut bins: Vec<(f64, f64, u64)> = Vec::new();
    for &v in values.iter().filter(|v| v.is_finite() && **v >= 0.0) {
        let k = if v < 1.0 {
            0
        } else {
            v.log2().floor() as usize + 1
        };
        while bins.len() <= k {
            let j = bins.len();
            let lo = if j == 0 { 0.0 } else { 2f64.powi(j as i32 - 1) };
            bins.push((lo, 2f64.powi(j as i32), 0));
        }
        bins[k].2 += 1;
    }
    bins
}

fn jitter(path: &Path, ctx: &Ctx<'_>, title: &str) -> DrawResult<()> {
    let (data, style) = (ctx.data, &ctx.style);
    let paced: Option<Vec<(f64, f64, u64)>> = ctx
        .latency
        .and_then(|l| l.pacing.as_ref())
        .map(|p| p.start_late_histogram.clone());
    let (what, bins) = match paced {
        Some(b) => ("tick start lateness (actual - scheduled)", b),
        None => (
            "interval between tick starts (lock-step)",
            log_bins(&data.tick_intervals_us),
        ),
    };
    let bins: Vec<(f64, f64, u64)> = bins.into_iter().filter(|b| b.2 > 0).collect();
    let root = root_area(path, style, title)?;
    let x0 = bins.first().map_or(0.5, |b| b.0.max(0.5));
    let x1 = bins.last().map_or(1000.0, |b| b.1.max(x0 * 4.0));
    let ymax = bins.iter().map(|b| b.2).max().unwrap_or(1).max(1) as f64 * 1.1;
    let mut builder = ChartBuilder::on(&root);
    builder.margin(12);
    if style.text {
        builder.x_label_area_size(40).y_label_area_size(70);
        let cap = if bins.is_empty() {
            format!("{what}: no data")
        } else {
            what.to_string()
        };
        builder.caption(cap, text_style(15));
    }
    let mut chart = builder.build_cartesian_2d((x0..x1).log_scale(), 0.0..ymax)?;
    {
        let mut mesh = chart.configure_mesh();
        if style.text {
            mesh.x_desc("us (log scale, bins double in width)")
                .y_desc("ticks")
                .label_style(text_style(12))
                .axis_desc_style(text_style(13))
                .x_label_formatter(&|v| short(*v))
                .y_label_formatter(&|v| short(*v));
        } else {
            mesh.x_labels(0).y_labels(0);
        }
        mesh.draw()?;
    }
    chart.draw_series(bins.iter().map(|&(lo, hi, n)| {
        Rectangle::new(
            [(lo.max(x0), 0.0), (hi, n as f64)],
            PALETTE[0].mix(0.7).filled(),
        )
    }))?;
    chart.draw_series(bins.iter().map(|&(lo, hi, n)| {
        Rectangle::new(
            [(lo.max(x0), 0.0), (hi, n as f64)],
            PALETTE[0].stroke_width(1),
        )
    }))?;
    root.present()?;
    Ok(())
}
