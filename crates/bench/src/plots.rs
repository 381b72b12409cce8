//! The PNG plots of a benchmark: the per-stage CDF of the lock-step round for each transport
//! (`round_cdf_iceoryx2.png`, `round_cdf_uds.png`, default wait strategy) and the scaling curve
//! (`scaling.png`). Palette, text styles and legends are the run report's
//! ([`ptswarm_report::plot`]); text uses its embedded DejaVu Sans
//! ([`ptswarm_report::register_font`]), so no system font is needed.

use std::path::{Path, PathBuf};

use plotters::prelude::*;
use ptswarm_report::plot::{color, draw_legend, legend_line, text_style, DrawResult};
use ptswarm_report::register_font;

use crate::report::BenchReport;
use crate::{transports, BenchError, DEFAULT_WAIT};

const SIZE: (u32, u32) = (1024, 640);

/// Draws every plot the report has data for into `out`; returns the files written.
pub fn write_plots(report: &BenchReport, out: &Path) -> Result<Vec<PathBuf>, BenchError> {
    let text = register_font(None).is_some();
    let mut files = Vec::new();
    let wait = report.default_lockstep_wait();
    for transport in transports() {
        let Some(run) = report.run(transport, &wait) else {
            continue;
        };
        let path = out.join(format!("round_cdf_{transport}.png"));
        let title = format!(
            "Lock-step round per stage, paper scenario, {transport}, {wait} ({} ticks)",
            run.ticks
        );
        draw_cdf(&path, &title, &run.cdf, text).map_err(|e| BenchError::Plot {
            path: path.clone(),
            reason: e.to_string(),
        })?;
        files.push(path);
    }
    if report.scaling.len() >= 2 {
        let path = out.join("scaling.png");
        draw_scaling(&path, report, text).map_err(|e| BenchError::Plot {
            path: path.clone(),
            reason: e.to_string(),
        })?;
        files.push(path);
    }
    Ok(files)
}

fn draw_cdf(
    path: &Path,
    title: &str,
    cdf: &std::collections::BTreeMap<String, Vec<[f64; 2]>>,
    text: bool,
) -> DrawResult<()> {
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE)?;
    let pts = cdf.values().flatten().map(|p| p[0]).filter(|x| *x > 0.0);
    let (lo, hi) = pts.fold((f64::MAX, 0.0f64), |(lo, hi), x| (lo.min(x), hi.max(x)));
    let (lo, hi) = if hi > 0.0 {
        (lo * 0.8, hi * 1.25)
    } else {
        (0.1, 10.0)
    };
    let mut builder = ChartBuilder::on(&root);
    builder.margin(15);
    if text {
        builder
            .caption(title, text_style(20))
            .x_label_area_size(45)
            .y_label_area_size(60);
    }
    let mut chart = builder.build_cartesian_2d((lo..hi).log_scale(), 0.0..1.0)?;
    let mut mesh = chart.configure_mesh();
    if text {
        mesh.x_desc("latency (µs, log)")
            .y_desc("fraction of ticks ≤ latency")
            .label_style(text_style(13))
            .axis_desc_style(text_style(14));
    } else {
        mesh.disable_x_mesh()
            .disable_y_mesh()
            .x_labels(0)
            .y_labels(0);
    }
    mesh.draw()?;
    for (i, (stage, points)) in cdf.iter().filter(|(_, p)| !p.is_empty()).enumerate() {
        let color = color(i);
        let series = chart.draw_series(LineSeries::new(
            points.iter().filter(|p| p[0] > 0.0).map(|p| (p[0], p[1])),
            ShapeStyle::from(&color).stroke_width(if stage == "round" { 3 } else { 2 }),
        ))?;
        if text {
            series.label(stage.as_str()).legend(legend_line(color, 3));
        }
    }
    if text {
        draw_legend(&mut chart, SeriesLabelPosition::LowerRight, 13)?;
    }
    root.present()?;
    Ok(())
}

fn draw_scaling(path: &Path, report: &BenchReport, text: bool) -> DrawResult<()> {
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE)?;
    let s = &report.scaling;
    let n_lo = s.first().map_or(1, |p| p.n) as f64;
    let n_hi = s.last().map_or(2, |p| p.n) as f64;
    let ys = s
        .iter()
        .flat_map(|p| [p.round_p50_us, p.round_p99_us, p.per_follower_us])
        .filter(|y| *y > 0.0);
    let (lo, hi) = ys.fold((f64::MAX, 0.0f64), |(lo, hi), y| (lo.min(y), hi.max(y)));
    let (lo, hi) = if hi > 0.0 {
        (lo * 0.7, hi * 1.5)
    } else {
        (0.1, 10.0)
    };
    let mut builder = ChartBuilder::on(&root);
    builder.margin(15);
    if text {
        builder
            .caption(
                format!(
                    "Scaling: generated trees, iceoryx2, {}",
                    report
                        .scaling
                        .first()
                        .map_or(DEFAULT_WAIT, |p| p.wait.as_str())
                ),
                text_style(20),
            )
            .x_label_area_size(45)
            .y_label_area_size(60);
    }
    // x is log2(N), labelled with N itself at each power of two.
    let (x_lo, x_hi) = (n_lo.log2(), n_hi.log2());
    let mut chart = builder.build_cartesian_2d(x_lo - 0.25..x_hi + 0.25, (lo..hi).log_scale())?;
    let mut mesh = chart.configure_mesh();
    let label_n = |x: &f64| {
        let r = x.round();
        if (x - r).abs() < 0.05 {
            format!("{}", 2f64.powf(r) as u64)
        } else {
            String::new()
        }
    };
    if text {
        mesh.x_label_formatter(&label_n)
            .x_labels(((x_hi - x_lo) * 4.0 + 3.0) as usize)
            .x_desc("followers N (log scale)")
            .y_desc("µs (log)")
            .label_style(text_style(13))
            .axis_desc_style(text_style(14));
    } else {
        mesh.x_labels(0).y_labels(0);
    }
    mesh.draw()?;
    type Curve = (&'static str, fn(&crate::ScalingPoint) -> f64);
    let curves: [Curve; 3] = [
        ("round p50", |p| p.round_p50_us),
        ("round p99", |p| p.round_p99_us),
        ("per follower (p50 / N)", |p| p.per_follower_us),
    ];
    for (i, (label, f)) in curves.iter().enumerate() {
        let color = color(i);
        let pts: Vec<(f64, f64)> = s
            .iter()
            .map(|p| ((p.n as f64).log2(), f(p)))
            .filter(|(_, y)| *y > 0.0)
            .collect();
        let series = chart.draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))?;
        if text {
            series.label(*label).legend(legend_line(color, 3));
        }
        chart.draw_series(pts.iter().map(|p| Circle::new(*p, 4, color.filled())))?;
    }
    if text {
        draw_legend(&mut chart, SeriesLabelPosition::UpperLeft, 13)?;
    }
    root.present()?;
    Ok(())
}
