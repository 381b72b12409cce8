//! Plot helpers shared by the run report and the benchmark plots: the palette, the text styles
//! of the embedded font, legends, axis ranges and number labels, and the panels of the run
//! figures (time series with limit lines and marks, drawn on a grid).

use std::path::Path;

use plotters::chart::{ChartContext, SeriesLabelPosition};
use plotters::coord::{CoordTranslate, Shift};
use plotters::prelude::*;

use crate::font::FONT_FAMILY;

/// What drawing returns: plotters' errors, boxed.
pub type DrawResult<T> = Result<T, Box<dyn std::error::Error>>;

/// How to draw: with or without text, and the image size in pixels.
#[derive(Debug, Clone, Copy)]
pub struct Style {
    /// Draw titles, labels and legends.
    pub text: bool,
    /// Image size in pixels.
    pub size: (u32, u32),
}

/// The line colours, in order (matplotlib's `tab10`).
pub const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];
/// Colour of limit lines (e.g. +-umax).
pub const LIMIT_COLOR: RGBColor = RGBColor(200, 0, 0);
/// Colour of vertical marks (e.g. Ta).
pub const MARK_COLOR: RGBColor = RGBColor(0, 110, 0);
/// At most this many series get a legend entry.
pub const MAX_LEGEND: usize = 8;

/// The colour of series `i` (the palette repeats).
pub fn color(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

/// The text style of [`FONT_FAMILY`] at `size` pixels (register the font first, see
/// [`crate::register_font`]).
pub fn text_style(size: u32) -> TextStyle<'static> {
    TextStyle::from((FONT_FAMILY, f64::from(size)).into_font())
}

/// The legend entry of a line of `color`: a short horizontal stroke `width` pixels thick.
pub fn legend_line(color: RGBColor, width: u32) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(width))
}

/// Draws the legend of the labelled series of `chart` at `position`, text of `size` pixels, on
/// a translucent white box with a grey border.
pub fn draw_legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
    size: u32,
) -> DrawResult<()>
where
    DB::ErrorType: 'static,
{
    chart
        .configure_series_labels()
        .label_font(text_style(size))
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(160, 160, 160))
        .position(position)
        .draw()?;
    Ok(())
}

/// A line of a [`Panel`].
pub struct Line<'a> {
    /// The points (x, y).
    pub pts: &'a [(f64, f64)],
    /// Its colour.
    pub color: RGBColor,
    /// Its legend entry, if any.
    pub label: Option<String>,
    /// Dashed instead of solid.
    pub dashed: bool,
}

/// One chart of a figure: lines, horizontal limit lines and labelled vertical marks.
#[derive(Default)]
pub struct Panel<'a> {
    /// Caption above the chart.
    pub title: String,
    /// x axis description.
    pub x_label: String,
    /// y axis description.
    pub y_label: String,
    /// The lines.
    pub lines: Vec<Line<'a>>,
    /// Horizontal limit lines.
    pub hlines: Vec<f64>,
    /// Vertical marks with their labels.
    pub vlines: Vec<(f64, String)>,
    /// The x range; `None` = the range of the lines.
    pub x_range: Option<(f64, f64)>,
}

/// `lo..hi` with a 5 % margin on both sides (a degenerate range is widened).
pub fn padded(lo: f64, hi: f64) -> (f64, f64) {
    if !lo.is_finite() || !hi.is_finite() {
        return (0.0, 1.0);
    }
    let span = hi - lo;
    if span <= f64::EPSILON * hi.abs().max(lo.abs()).max(1e-300) {
        let d = if lo == 0.0 { 1.0 } else { 0.1 * lo.abs() };
        return (lo - d, hi + d);
    }
    (lo - 0.05 * span, hi + 0.05 * span)
}

/// The bounding box `(x0, x1, y0, y1)` of `pts`, `None` for no point.
pub fn bounds<'a>(pts: impl Iterator<Item = &'a (f64, f64)>) -> Option<(f64, f64, f64, f64)> {
    let mut b: Option<(f64, f64, f64, f64)> = None;
    for &(x, y) in pts {
        b = Some(match b {
            None => (x, x, y, y),
            Some((x0, x1, y0, y1)) => (x0.min(x), x1.max(x), y0.min(y), y1.max(y)),
        });
    }
    b
}

/// A white image of `style.size` at `path`, titled `title` when drawing text.
pub fn root_area<'a>(
    path: &'a Path,
    style: &Style,
    title: &str,
) -> DrawResult<DrawingArea<BitMapBackend<'a>, Shift>> {
    let root = BitMapBackend::new(path, style.size).into_drawing_area();
    root.fill(&WHITE)?;
    if style.text {
        Ok(root.titled(title, text_style(22))?)
    } else {
        Ok(root.margin(8, 8, 8, 8))
    }
}

/// Draws one panel into `area`.
pub fn draw_panel(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    p: &Panel<'_>,
    style: &Style,
) -> DrawResult<()> {
    let all = || p.lines.iter().flat_map(|l| l.pts.iter());
    let (x0, x1) = match p.x_range {
        Some(r) => r,
        None => bounds(all()).map_or((0.0, 1.0), |b| (b.0, b.1)),
    };
    let (x0, x1) = if x1 > x0 { (x0, x1) } else { padded(x0, x1) };
    let in_x = all().filter(|(x, _)| *x >= x0 && *x <= x1);
    let (mut y0, mut y1) = bounds(in_x).map_or((f64::INFINITY, f64::NEG_INFINITY), |b| (b.2, b.3));
    for &h in &p.hlines {
        y0 = y0.min(h);
        y1 = y1.max(h);
    }
    let (y0, y1) = if y0.is_finite() {
        padded(y0, y1)
    } else {
        (-1.0, 1.0)
    };

    let mut builder = ChartBuilder::on(area);
    builder.margin(6).margin_right(24);
    if style.text {
        builder
            .caption(&p.title, text_style(15))
            .x_label_area_size(32)
            .y_label_area_size(62);
    }
    let mut chart = builder.build_cartesian_2d(x0..x1, y0..y1)?;
    {
        let mut mesh = chart.configure_mesh();
        mesh.light_line_style(RGBColor(235, 235, 235));
        if style.text {
            mesh.x_desc(p.x_label.as_str())
                .y_desc(p.y_label.as_str())
                .label_style(text_style(12))
                .axis_desc_style(text_style(13))
                .x_labels(8)
                .y_labels(6)
                .x_label_formatter(&|v| short(*v))
                .y_label_formatter(&|v| short(*v));
        } else {
            mesh.x_labels(0).y_labels(0);
        }
        mesh.draw()?;
    }
    let mut labelled = false;
    for line in &p.lines {
        let c = line.color;
        let pts = line
            .pts
            .iter()
            .copied()
            .filter(|(x, _)| *x >= x0 && *x <= x1);
        let series = if line.dashed {
            chart.draw_series(DashedLineSeries::new(pts, 6u32, 4u32, c.stroke_width(1)))?
        } else {
            chart.draw_series(LineSeries::new(pts, c.stroke_width(1)))?
        };
        if let Some(label) = &line.label {
            labelled = true;
            series.label(label.as_str()).legend(legend_line(c, 2));
        }
    }
    for &h in &p.hlines {
        chart.draw_series(DashedLineSeries::new(
            [(x0, h), (x1, h)],
            8u32,
            5u32,
            LIMIT_COLOR.stroke_width(1),
        ))?;
    }
    for (x, label) in &p.vlines {
        chart.draw_series(DashedLineSeries::new(
            [(*x, y0), (*x, y1)],
            8u32,
            5u32,
            MARK_COLOR.stroke_width(2),
        ))?;
        if style.text {
            chart.draw_series(std::iter::once(Text::new(
                label.clone(),
                (*x, y1 - 0.04 * (y1 - y0)),
                text_style(13).color(&MARK_COLOR),
            )))?;
        }
    }
    if style.text && labelled {
        draw_legend(&mut chart, SeriesLabelPosition::UpperRight, 11)?;
    }
    Ok(())
}

/// A short axis label of `v`: at most 3 decimals without trailing zeros, exponent form when very
/// small or large.
pub fn short(v: f64) -> String {
    let a = v.abs();
    if a != 0.0 && !(1e-2..1e4).contains(&a) {
        format!("{v:.1e}")
    } else {
        let s = format!("{v:.3}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        if s.is_empty() || s == "-" {
            "0".into()
        } else {
            s.into()
        }
    }
}

/// Draws `panels` on a grid of `layout` (rows, columns) under `title`, and saves the image.
pub fn draw_grid(
    path: &Path,
    style: &Style,
    title: &str,
    layout: (usize, usize),
    panels: &[Panel<'_>],
) -> DrawResult<()> {
    let root = root_area(path, style, title)?;
    let areas = root.split_evenly(layout);
    for (area, panel) in areas.iter().zip(panels) {
        draw_panel(area, panel, style)?;
    }
    root.present()?;
    Ok(())
}
