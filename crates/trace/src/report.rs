//! [`write_report`]: the paper's figures as PNGs (1024x768) and a `report.md` that shows them
//! with captions and the claims table of `summary.json`.
//!
//! Reads `trace.bin` (required), `summary.json` and `latency.json` (both optional) from the run
//! directory and writes, into the same directory:
//!
//! | file | paper (proposed) | paper (fixed-time, Sec. 4.2) |
//! |---|---|---|
//! | `fig04_trajectory_3d.png` | Fig. 4 | |
//! | `fig05_trajectory_top.png` | Fig. 5 | |
//! | `fig06_positions.png` | Fig. 6 | |
//! | `fig07_velocities.png` | Fig. 7 | |
//! | `fig08_attitude.png` | Fig. 8 | Fig. 21 |
//! | `fig09_attitude_rates.png` | Fig. 9 | |
//! | `fig10_position_errors.png` | Fig. 10 | Fig. 19 |
//! | `fig11_velocity_errors.png` | Fig. 11 | Fig. 20 |
//! | `fig12_attitude_errors.png` | Fig. 12 | |
//! | `fig13_rate_errors.png` | Fig. 13 | |
//! | `fig14_sliding_surfaces.png` | Fig. 14 | |
//! | `fig15_intermediate_control.png` | Fig. 15 | Fig. 22 |
//! | `fig16_torques.png` | Fig. 16 | |
//! | `fig17_surface_closeup.png` | Fig. 17 | |
//! | `fig18_attitude_error_closeup.png` | Fig. 18 | |
//! | `latency_cdf.png` (with latency.json) | | |
//! | `tick_jitter.png` (with latency.json) | | |
//! | `report.md` | | |
//!
//! Text is drawn with a TTF font loaded at run time (see [`register_font`]); without one, the
//! plots are drawn without any text and a warning is printed and written into `report.md`.
//! Long series are reduced to a min/max envelope per bucket, so that peaks survive.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;
use serde_json::Value;

use crate::reader::TraceReader;
use crate::record::{Frame, TickRecord};
use crate::summary::SummaryConfig;
use crate::TraceError;

/// The font family name the report registers its font under and draws every text with.
pub const FONT_FAMILY: &str = "ptswarm-sans";

/// The font tried first.
pub const DEFAULT_FONT: &str = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";

/// End of the close-up window of Figs. 17-18 (s).
pub const CLOSEUP_S: f64 = 8.0;

type DrawResult<T> = Result<T, Box<dyn std::error::Error>>;

/// How [`write_report_with`] draws.
#[derive(Debug, Clone, PartialEq)]
pub struct ReportOptions {
    /// A TTF file to use instead of [`DEFAULT_FONT`] (and the search of /usr/share/fonts).
    pub font: Option<PathBuf>,
    /// Draw titles, labels and legends; `false` draws the plots without any text.
    pub text: bool,
    /// Image size in pixels.
    pub size: (u32, u32),
    /// Buckets per time series (each gives its min and its max).
    pub max_buckets: usize,
}

impl Default for ReportOptions {
    fn default() -> Self {
        Self {
            font: None,
            text: true,
            size: (1024, 768),
            max_buckets: 1500,
        }
    }
}

/// Registers a TTF font as [`FONT_FAMILY`] once per process: `preferred`, else
/// [`DEFAULT_FONT`], else the first `.ttf` found under /usr/share/fonts. Returns the file
/// registered, or `None` if there is none (later calls return the first call's answer).
pub fn register_font(preferred: Option<&Path>) -> Option<PathBuf> {
    static REGISTERED: OnceLock<Option<PathBuf>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            let mut candidates: Vec<PathBuf> =
                preferred.map(Path::to_path_buf).into_iter().collect();
            candidates.push(PathBuf::from(DEFAULT_FONT));
            candidates.extend(find_ttf(Path::new("/usr/share/fonts"), 6));
            candidates.into_iter().find(|path| {
                let Ok(bytes) = std::fs::read(path) else {
                    return false;
                };
                // plotters keeps a `&'static [u8]`; the font lives as long as the process.
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                plotters::style::register_font(FONT_FAMILY, FontStyle::Normal, bytes).is_ok()
            })
        })
        .clone()
}

fn find_ttf(dir: &Path, depth: u32) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut paths: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
    paths.sort();
    let mut out = Vec::new();
    for p in paths {
        if p.is_dir() && depth > 0 {
            out.extend(find_ttf(&p, depth - 1));
        } else if p.extension().is_some_and(|e| e.eq_ignore_ascii_case("ttf")) {
            out.push(p);
        }
    }
    out
}

/// Writes the report of `run_dir` with [`ReportOptions::default`]; returns the files written
/// (the PNGs, then `report.md`).
pub fn write_report(run_dir: &Path) -> Result<Vec<PathBuf>, TraceError> {
    write_report_with(run_dir, &ReportOptions::default())
}

/// Writes the report of `run_dir` with `opts`; returns the files written.
pub fn write_report_with(run_dir: &Path, opts: &ReportOptions) -> Result<Vec<PathBuf>, TraceError> {
    let mut warnings = Vec::new();
    let text = opts.text
        && {
            let found = register_font(opts.font.as_deref()).is_some();
            if !found {
                let w = "no TTF font found (tried DejaVuSans and /usr/share/fonts): plots are drawn without text";
                eprintln!("warning: {w}");
                warnings.push(w.to_string());
            }
            found
        };
    let summary = read_json(&run_dir.join("summary.json"))?;
    let latency = read_json(&run_dir.join("latency.json"))?;
    if summary.is_none() {
        warnings.push("summary.json not found: no claims table".into());
    }
    let limits = Limits::from_summary(summary.as_ref());
    let data = Data::load(&run_dir.join("trace.bin"), opts.max_buckets)?;
    if data.truncated {
        warnings.push("trace.bin ends with a damaged frame (the run was killed?): plotted the complete prefix".into());
    }
    if !data.ended {
        warnings.push("trace.bin has no end frame: the run did not finish cleanly".into());
    }
    let style = Style {
        text,
        size: opts.size,
    };
    let figures = figure_list(&data, &limits, latency.is_some());
    let mut written = Vec::new();
    for fig in &figures {
        let path = run_dir.join(fig.file);
        (fig.draw)(&path, &data, &limits, latency.as_ref(), &style).map_err(|e| {
            TraceError::Plot {
                path: path.clone(),
                message: e.to_string(),
            }
        })?;
        written.push(path);
    }
    let md = run_dir.join("report.md");
    let body = markdown(&data, summary.as_ref(), &figures, &warnings, &limits);
    std::fs::write(&md, body).map_err(TraceError::io("write", &md))?;
    written.push(md);
    Ok(written)
}

fn read_json(path: &Path) -> Result<Option<Value>, TraceError> {
    match std::fs::read(path) {
        Ok(bytes) => serde_json::from_slice(&bytes)
            .map(Some)
            .map_err(|source| TraceError::Json {
                action: "parse",
                path: path.to_path_buf(),
                source,
            }),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(TraceError::io("read", path)(e)),
    }
}

/// The limits drawn as lines, from summary.json's `criteria` or the paper's values.
#[derive(Debug, Clone)]
struct Limits {
    umax: f64,
    tau_max: f64,
    t_a: f64,
    t_as: f64,
}

impl Limits {
    fn from_summary(summary: Option<&Value>) -> Self {
        let d = SummaryConfig::default();
        let get = |key: &str, default: f64| {
            summary
                .and_then(|s| s["criteria"][key].as_f64())
                .unwrap_or(default)
        };
        Self {
            umax: get("umax", d.umax),
            tau_max: get("tau_max", d.tau_max),
            t_a: get("t_a", d.t_a),
            t_as: get("t_as", d.t_as),
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Data: every series the figures need, reduced while the trace is read.

/// A time series reduced to the min and the max of each bucket of `bucket` samples.
#[derive(Debug, Clone, Default)]
struct Envelope {
    bucket: usize,
    n: usize,
    lo: (f64, f64),
    hi: (f64, f64),
    pts: Vec<(f64, f64)>,
}

impl Envelope {
    fn new(bucket: usize) -> Self {
        Self {
            bucket: bucket.max(1),
            ..Self::default()
        }
    }

    fn push(&mut self, t: f64, v: f64) {
        if !v.is_finite() || !t.is_finite() {
            return;
        }
        if self.n == 0 {
            self.lo = (t, v);
            self.hi = (t, v);
        } else {
            if v < self.lo.1 {
                self.lo = (t, v);
            }
            if v > self.hi.1 {
                self.hi = (t, v);
            }
        }
        self.n += 1;
        if self.n >= self.bucket {
            self.flush();
        }
    }

    fn flush(&mut self) {
        if self.n == 0 {
            return;
        }
        let (a, b) = if self.lo.0 <= self.hi.0 {
            (self.lo, self.hi)
        } else {
            (self.hi, self.lo)
        };
        self.pts.push(a);
        if b != a {
            self.pts.push(b);
        }
        self.n = 0;
    }
}

/// The per-vehicle channels, three axes each.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Ch {
    P,
    V,
    Theta,
    Omega,
    Target,
    TargetV,
    PosErr,
    VelErr,
    X3,
    X4,
    S,
    Us,
    TauCmd,
    Tau,
}

const CH_COUNT: usize = 14;

fn channel(ch: Ch, tick: &TickRecord, v: &crate::record::VehicleRecord) -> [f64; 3] {
    let sub = |a: [f64; 3], b: [f64; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    match ch {
        Ch::P => v.p,
        Ch::V => v.v,
        Ch::Theta => v.theta,
        Ch::Omega => v.omega,
        Ch::Target => v.target,
        // Target velocity P_d' + Delta' = leader_v + (V - X2).
        Ch::TargetV => [
            tick.leader_v[0] + v.v[0] - v.x2[0],
            tick.leader_v[1] + v.v[1] - v.x2[1],
            tick.leader_v[2] + v.v[2] - v.x2[2],
        ],
        Ch::PosErr => sub(v.p, v.target),
        // X2 - P_d' = V - (P_d' + Delta'): the velocity tracking error.
        Ch::VelErr => sub(v.x2, tick.leader_v),
        Ch::X3 => v.x3,
        Ch::X4 => v.x4,
        Ch::S => v.s,
        Ch::Us => v.us,
        Ch::TauCmd => v.tau_cmd,
        Ch::Tau => v.tau,
    }
}

const ALL_CH: [Ch; CH_COUNT] = [
    Ch::P,
    Ch::V,
    Ch::Theta,
    Ch::Omega,
    Ch::Target,
    Ch::TargetV,
    Ch::PosErr,
    Ch::VelErr,
    Ch::X3,
    Ch::X4,
    Ch::S,
    Ch::Us,
    Ch::TauCmd,
    Ch::Tau,
];

#[derive(Debug, Clone)]
struct Vehicle {
    name: String,
    /// `[channel][axis]`.
    full: Vec<[Envelope; 3]>,
    /// X3 and S over 0..CLOSEUP_S at finer resolution.
    close_x3: [Envelope; 3],
    close_s: [Envelope; 3],
    traj: Vec<[f64; 3]>,
}

#[derive(Debug, Clone)]
struct Data {
    protocol: String,
    scenario: String,
    mode: String,
    t_end: f64,
    vehicles: Vec<Vehicle>,
    leader_p: [Envelope; 3],
    leader_v: [Envelope; 3],
    leader_traj: Vec<[f64; 3]>,
    /// Interval between consecutive recorded tick starts, per tick (us), when stamped.
    tick_intervals_us: Vec<f64>,
    faults: Vec<crate::record::FaultRecord>,
    ticks: u64,
    truncated: bool,
    ended: bool,
}

fn envs(bucket: usize) -> [Envelope; 3] {
    std::array::from_fn(|_| Envelope::new(bucket))
}

impl Data {
    fn load(path: &Path, max_buckets: usize) -> Result<Self, TraceError> {
        let mut reader = TraceReader::open(path)?;
        let h = reader.header().clone();
        let step = h.dt * h.record_every.max(1) as f64;
        let expected = if step > 0.0 && h.duration_s.is_finite() {
            (h.duration_s / step).ceil().clamp(1.0, 1e12) as usize + 1
        } else {
            1
        };
        let max_buckets = max_buckets.max(1);
        let bucket = expected.div_ceil(max_buckets);
        let close_expected = if step > 0.0 {
            (CLOSEUP_S / step).ceil() as usize + 1
        } else {
            1
        };
        let close_bucket = close_expected.div_ceil(max_buckets).min(bucket);
        let traj_stride = expected.div_ceil(4 * max_buckets).max(1);
        let mut data = Data {
            protocol: h.protocol.clone(),
            scenario: h.scenario.clone(),
            mode: h.mode.clone(),
            t_end: 0.0,
            vehicles: Vec::new(),
            leader_p: envs(bucket),
            leader_v: envs(bucket),
            leader_traj: Vec::new(),
            tick_intervals_us: Vec::new(),
            faults: Vec::new(),
            ticks: 0,
            truncated: false,
            ended: false,
        };
        let new_vehicle = |i: usize| Vehicle {
            name: h
                .followers
                .get(i)
                .cloned()
                .unwrap_or_else(|| format!("V{i}")),
            full: (0..CH_COUNT).map(|_| envs(bucket)).collect(),
            close_x3: envs(close_bucket),
            close_s: envs(close_bucket),
            traj: Vec::new(),
        };
        let mut last_start: Option<(u64, u64)> = None;
        for frame in reader.by_ref() {
            let tick = match frame? {
                Frame::Tick(t) => t,
                Frame::Fault(f) => {
                    data.faults.push(f);
                    continue;
                }
                Frame::End { .. } => {
                    data.ended = true;
                    continue;
                }
                Frame::Header(_) => continue,
            };
            let t = tick.t;
            let keep_traj = data.ticks.is_multiple_of(traj_stride as u64);
            data.ticks += 1;
            data.t_end = t;
            for k in 0..3 {
                data.leader_p[k].push(t, tick.leader_p[k]);
                data.leader_v[k].push(t, tick.leader_v[k]);
            }
            if keep_traj {
                data.leader_traj.push(tick.leader_p);
            }
            if tick.tick_start_ns != 0 {
                if let Some((k0, ns0)) = last_start {
                    if tick.tick > k0 && tick.tick_start_ns >= ns0 {
                        let per_tick = (tick.tick_start_ns - ns0) as f64 / (tick.tick - k0) as f64;
                        data.tick_intervals_us.push(per_tick / 1e3);
                    }
                }
                last_start = Some((tick.tick, tick.tick_start_ns));
            }
            while data.vehicles.len() < tick.vehicles.len() {
                let i = data.vehicles.len();
                data.vehicles.push(new_vehicle(i));
            }
            for (veh, v) in data.vehicles.iter_mut().zip(&tick.vehicles) {
                for (c, ch) in ALL_CH.iter().enumerate() {
                    for (env, x) in veh.full[c].iter_mut().zip(channel(*ch, &tick, v)) {
                        env.push(t, x);
                    }
                }
                if t <= CLOSEUP_S + 1e-9 {
                    for k in 0..3 {
                        veh.close_x3[k].push(t, v.x3[k]);
                        veh.close_s[k].push(t, v.s[k]);
                    }
                }
                if keep_traj && v.p.iter().all(|x| x.is_finite()) {
                    veh.traj.push(v.p);
                }
            }
        }
        data.truncated = reader.truncated();
        let flush = |e: &mut [Envelope; 3]| e.iter_mut().for_each(Envelope::flush);
        flush(&mut data.leader_p);
        flush(&mut data.leader_v);
        for v in &mut data.vehicles {
            v.full.iter_mut().for_each(flush);
            flush(&mut v.close_x3);
            flush(&mut v.close_s);
        }
        Ok(data)
    }

    fn series(&self, i: usize, ch: Ch, axis: usize) -> &[(f64, f64)] {
        let c = ALL_CH.iter().position(|x| *x == ch).unwrap_or(0);
        &self.vehicles[i].full[c][axis].pts
    }

    fn fixed_time(&self) -> bool {
        self.protocol == "fixed-time"
    }
}

// ---------------------------------------------------------------------------------------------
// Drawing helpers.

#[derive(Debug, Clone, Copy)]
struct Style {
    text: bool,
    size: (u32, u32),
}

const PALETTE: [RGBColor; 10] = [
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
const LIMIT_COLOR: RGBColor = RGBColor(200, 0, 0);
const MARK_COLOR: RGBColor = RGBColor(0, 110, 0);
/// At most this many series get a legend entry.
const MAX_LEGEND: usize = 8;

fn color(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

struct Line<'a> {
    pts: &'a [(f64, f64)],
    color: RGBColor,
    label: Option<String>,
    dashed: bool,
}

#[derive(Default)]
struct Panel<'a> {
    title: String,
    x_label: String,
    y_label: String,
    lines: Vec<Line<'a>>,
    /// Horizontal limit lines.
    hlines: Vec<f64>,
    /// Vertical marks with their labels.
    vlines: Vec<(f64, String)>,
    x_range: Option<(f64, f64)>,
}

fn padded(lo: f64, hi: f64) -> (f64, f64) {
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

fn bounds<'a>(pts: impl Iterator<Item = &'a (f64, f64)>) -> Option<(f64, f64, f64, f64)> {
    let mut b: Option<(f64, f64, f64, f64)> = None;
    for &(x, y) in pts {
        b = Some(match b {
            None => (x, x, y, y),
            Some((x0, x1, y0, y1)) => (x0.min(x), x1.max(x), y0.min(y), y1.max(y)),
        });
    }
    b
}

fn caption_font(size: u32) -> TextStyle<'static> {
    (FONT_FAMILY, size).into_text_style(&BitMapBackend::new("", (1, 1)).into_drawing_area())
}

fn root_area<'a>(
    path: &'a Path,
    style: &Style,
    title: &str,
) -> DrawResult<DrawingArea<BitMapBackend<'a>, Shift>> {
    let root = BitMapBackend::new(path, style.size).into_drawing_area();
    root.fill(&WHITE)?;
    if style.text {
        Ok(root.titled(title, caption_font(22))?)
    } else {
        Ok(root.margin(8, 8, 8, 8))
    }
}

fn draw_panel(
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
            .caption(&p.title, caption_font(15))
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
                .label_style(caption_font(12))
                .axis_desc_style(caption_font(13))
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
            series.label(label.as_str()).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2))
            });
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
                caption_font(13).color(&MARK_COLOR),
            )))?;
        }
    }
    if style.text && labelled {
        chart
            .configure_series_labels()
            .label_font(caption_font(11))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(160, 160, 160))
            .position(SeriesLabelPosition::UpperRight)
            .draw()?;
    }
    Ok(())
}

fn short(v: f64) -> String {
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

fn draw_grid(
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

const AXES: [&str; 3] = ["x", "y", "z"];
const ANGLES: [&str; 3] = ["roll phi", "pitch theta", "yaw psi"];

fn label(data: &Data, i: usize, suffix: &str) -> Option<String> {
    (i < MAX_LEGEND).then(|| format!("{}{suffix}", data.vehicles[i].name))
}

/// What a three-panel figure of one channel shows.
struct AxisSpec {
    ch: Ch,
    /// Panel names per axis.
    names: [&'static str; 3],
    unit: &'static str,
    symbol: &'static str,
}

/// One panel per axis of `spec.ch`, one line per follower.
fn per_axis_panels<'a>(data: &'a Data, spec: &AxisSpec) -> Vec<Panel<'a>> {
    (0..3)
        .map(|k| Panel {
            title: format!("{} {}", spec.symbol, spec.names[k]),
            x_label: "t (s)".into(),
            y_label: format!("{} {} ({})", spec.symbol, spec.names[k], spec.unit),
            lines: (0..data.vehicles.len())
                .map(|i| Line {
                    pts: data.series(i, spec.ch, k),
                    color: color(i),
                    label: label(data, i, "").filter(|_| k == 0),
                    dashed: false,
                })
                .collect(),
            ..Panel::default()
        })
        .collect()
}

fn simple_grid(
    path: &Path,
    data: &Data,
    style: &Style,
    title: &str,
    spec: &AxisSpec,
) -> DrawResult<()> {
    draw_grid(path, style, title, (3, 1), &per_axis_panels(data, spec))
}

// ---------------------------------------------------------------------------------------------
// The figures.

type DrawFn = fn(&Path, &Data, &Limits, Option<&Value>, &Style) -> DrawResult<()>;

struct Figure {
    file: &'static str,
    caption: String,
    draw: DrawFn,
}

fn title(data: &Data, what: &str) -> String {
    format!(
        "{what} - {} ({}, {})",
        data.scenario, data.protocol, data.mode
    )
}

fn fig_trajectory_3d(
    path: &Path,
    data: &Data,
    _: &Limits,
    _: Option<&Value>,
    style: &Style,
) -> DrawResult<()> {
    let root = root_area(path, style, &title(data, "3-D trajectories"))?;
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
            axes.label_style(caption_font(12));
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
            s.label(name).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2))
            });
        }
    }
    if style.text {
        chart
            .configure_series_labels()
            .label_font(caption_font(12))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(160, 160, 160))
            .position(SeriesLabelPosition::UpperLeft)
            .draw()?;
        root.draw(&Text::new(
            "axes: x (m), y (m) into the page, z (m) up",
            (20, style.size.1 as i32 - 60),
            caption_font(13),
        ))?;
    }
    root.present()?;
    Ok(())
}

fn fig_trajectory_top(
    path: &Path,
    data: &Data,
    _: &Limits,
    _: Option<&Value>,
    style: &Style,
) -> DrawResult<()> {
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
            label: label(data, i, ""),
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
    draw_grid(
        path,
        style,
        &title(data, "Trajectories, top view"),
        (1, 1),
        &[panel],
    )
}

fn fig_tracking(
    path: &Path,
    data: &Data,
    style: &Style,
    what: &str,
    ch: Ch,
    target: Ch,
    unit: &str,
) -> DrawResult<()> {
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
                    label: label(data, i, "").filter(|_| k == 0),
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
    draw_grid(path, style, &title(data, what), (3, 1), &panels)
}

fn fig_positions(
    path: &Path,
    data: &Data,
    _: &Limits,
    _: Option<&Value>,
    style: &Style,
) -> DrawResult<()> {
    fig_tracking(path, data, style, "Positions", Ch::P, Ch::Target, "m")
}

fn fig_velocities(
    path: &Path,
    data: &Data,
    _: &Limits,
    _: Option<&Value>,
    style: &Style,
) -> DrawResult<()> {
    fig_tracking(path, data, style, "Velocities", Ch::V, Ch::TargetV, "m/s")
}

fn fig_attitude(
    path: &Path,
    data: &Data,
    _: &Limits,
    _: Option<&Value>,
    style: &Style,
) -> DrawResult<()> {
    simple_grid(
        path,
        data,
        style,
        &title(data, "Attitude angles"),
        &AxisSpec {
            ch: Ch::Theta,
            names: ANGLES,
            unit: "rad",
            symbol: "",
        },
    )
}

fn fig_rates(
    path: &Path,
    data: &Data,
    _: &Limits,
    _: Option<&Value>,
    style: &Style,
) -> DrawResult<()> {
    simple_grid(
        path,
        data,
        style,
        &title(data, "Attitude rates"),
        &AxisSpec {
            ch: Ch::Omega,
            names: ANGLES,
            unit: "rad/s",
            symbol: "d/dt",
        },
    )
}

fn fig_pos_err(
    path: &Path,
    data: &Data,
    _: &Limits,
    _: Option<&Value>,
    style: &Style,
) -> DrawResult<()> {
    simple_grid(
        path,
        data,
        style,
        &title(data, "Position errors P - (P_d + Delta)"),
        &AxisSpec {
            ch: Ch::PosErr,
            names: AXES,
            unit: "m",
            symbol: "e_p",
        },
    )
}

fn fig_vel_err(
    path: &Path,
    data: &Data,
    _: &Limits,
    _: Option<&Value>,
    style: &Style,
) -> DrawResult<()> {
    simple_grid(
        path,
        data,
        style,
        &title(data, "Velocity errors X2 - P_d'"),
        &AxisSpec {
            ch: Ch::VelErr,
            names: AXES,
            unit: "m/s",
            symbol: "e_v",
        },
    )
}

fn fig_x3(
    path: &Path,
    data: &Data,
    _: &Limits,
    _: Option<&Value>,
    style: &Style,
) -> DrawResult<()> {
    simple_grid(
        path,
        data,
        style,
        &title(data, "Attitude angle errors X3"),
        &AxisSpec {
            ch: Ch::X3,
            names: ANGLES,
            unit: "rad",
            symbol: "X3",
        },
    )
}

fn fig_x4(
    path: &Path,
    data: &Data,
    _: &Limits,
    _: Option<&Value>,
    style: &Style,
) -> DrawResult<()> {
    simple_grid(
        path,
        data,
        style,
        &title(data, "Attitude rate errors X4"),
        &AxisSpec {
            ch: Ch::X4,
            names: ANGLES,
            unit: "rad/s",
            symbol: "X4",
        },
    )
}

fn fig_s(path: &Path, data: &Data, _: &Limits, _: Option<&Value>, style: &Style) -> DrawResult<()> {
    simple_grid(
        path,
        data,
        style,
        &title(data, "Sliding surfaces S"),
        &AxisSpec {
            ch: Ch::S,
            names: ANGLES,
            unit: "rad/s",
            symbol: "S",
        },
    )
}

fn fig_us(
    path: &Path,
    data: &Data,
    lim: &Limits,
    _: Option<&Value>,
    style: &Style,
) -> DrawResult<()> {
    let spec = AxisSpec {
        ch: Ch::Us,
        names: AXES,
        unit: "m/s^2",
        symbol: "U_s",
    };
    let mut panels = per_axis_panels(data, &spec);
    for p in &mut panels {
        p.hlines = vec![lim.umax, -lim.umax];
        p.title
            .push_str(&format!(" (dashed: +-umax = {})", short(lim.umax)));
    }
    draw_grid(
        path,
        style,
        &title(data, "Intermediate control U_s"),
        (3, 1),
        &panels,
    )
}

fn fig_torques(
    path: &Path,
    data: &Data,
    lim: &Limits,
    _: Option<&Value>,
    style: &Style,
) -> DrawResult<()> {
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
                        label: label(data, i, "").filter(|_| k == 0),
                        dashed: false,
                    })
                    .collect(),
                hlines: vec![lim.tau_max, -lim.tau_max],
                ..Panel::default()
            });
        }
    }
    draw_grid(
        path,
        style,
        &title(
            data,
            &format!(
                "Torques before / after saturation (dashed: +-tau_max = {})",
                short(lim.tau_max)
            ),
        ),
        (3, 2),
        &panels,
    )
}

fn closeup(path: &Path, data: &Data, lim: &Limits, style: &Style, x3: bool) -> DrawResult<()> {
    let (what, unit) = if x3 {
        ("Attitude angle errors X3, 0-8 s", "rad")
    } else {
        ("Sliding surfaces S, 0-8 s", "rad/s")
    };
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
                    label: label(data, i, "").filter(|_| k == 0),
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
    draw_grid(path, style, &title(data, what), (3, 1), &panels)
}

fn fig_s_close(
    path: &Path,
    data: &Data,
    lim: &Limits,
    _: Option<&Value>,
    style: &Style,
) -> DrawResult<()> {
    closeup(path, data, lim, style, false)
}

fn fig_x3_close(
    path: &Path,
    data: &Data,
    lim: &Limits,
    _: Option<&Value>,
    style: &Style,
) -> DrawResult<()> {
    closeup(path, data, lim, style, true)
}

fn fig_latency_cdf(
    path: &Path,
    data: &Data,
    _: &Limits,
    lat: Option<&Value>,
    style: &Style,
) -> DrawResult<()> {
    let root = root_area(
        path,
        style,
        &title(data, "Per-stage latency CDF (all followers)"),
    )?;
    let mut curves: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    if let Some(cdf) = lat.and_then(|l| l["cdf"].as_object()) {
        let order: Vec<String> = lat
            .and_then(|l| l["stages"].as_array())
            .map(|a| {
                a.iter()
                    .filter_map(|s| s.as_str().map(String::from))
                    .collect()
            })
            .unwrap_or_else(|| cdf.keys().cloned().collect());
        for stage in order {
            let mut pts: Vec<(f64, f64)> = cdf
                .get(&stage)
                .and_then(Value::as_array)
                .map(|a| {
                    a.iter()
                        .filter_map(|p| Some((p[0].as_f64()?.max(0.01), p[1].as_f64()?)))
                        .collect()
                })
                .unwrap_or_default();
            // The CDF starts at 0 just below the smallest sample.
            if let Some(&(x, _)) = pts.first() {
                pts.insert(0, (x, 0.0));
            }
            if !pts.is_empty() {
                curves.push((stage, pts));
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
            builder.caption("no stage stamps (sim run?)", caption_font(15));
        }
    }
    let mut chart = builder.build_cartesian_2d((x0..x1).log_scale(), 0.0..1.02)?;
    {
        let mut mesh = chart.configure_mesh();
        if style.text {
            mesh.x_desc("latency (us, log scale)")
                .y_desc("fraction of samples <= latency")
                .label_style(caption_font(12))
                .axis_desc_style(caption_font(13))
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
            s.label(stage.as_str()).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2))
            });
        }
    }
    if style.text && !curves.is_empty() {
        chart
            .configure_series_labels()
            .label_font(caption_font(12))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(160, 160, 160))
            .position(SeriesLabelPosition::LowerRight)
            .draw()?;
    }
    root.present()?;
    Ok(())
}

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

fn fig_jitter(
    path: &Path,
    data: &Data,
    _: &Limits,
    lat: Option<&Value>,
    style: &Style,
) -> DrawResult<()> {
    let paced: Option<Vec<(f64, f64, u64)>> = lat
        .and_then(|l| l["pacing"]["start_late_histogram"].as_array())
        .map(|a| {
            a.iter()
                .filter_map(|b| Some((b[0].as_f64()?, b[1].as_f64()?, b[2].as_u64()?)))
                .collect()
        });
    let (what, bins) = match paced {
        Some(b) => ("tick start lateness (actual - scheduled)", b),
        None => (
            "interval between tick starts (lock-step)",
            log_bins(&data.tick_intervals_us),
        ),
    };
    let bins: Vec<(f64, f64, u64)> = bins.into_iter().filter(|b| b.2 > 0).collect();
    let root = root_area(path, style, &title(data, "Tick jitter"))?;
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
        builder.caption(cap, caption_font(15));
    }
    let mut chart = builder.build_cartesian_2d((x0..x1).log_scale(), 0.0..ymax)?;
    {
        let mut mesh = chart.configure_mesh();
        if style.text {
            mesh.x_desc("us (log scale, bins double in width)")
                .y_desc("ticks")
                .label_style(caption_font(12))
                .axis_desc_style(caption_font(13))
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

fn figure_list(data: &Data, lim: &Limits, latency: bool) -> Vec<Figure> {
    let ft = data.fixed_time();
    let paper = |proposed: u32, fixed: Option<u32>| match (ft, fixed) {
        (true, Some(f)) => format!(
            "paper Fig. {f} (fixed-time comparison; Fig. {proposed} for the proposed method)"
        ),
        (true, None) => {
            format!("counterpart of paper Fig. {proposed} for the fixed-time comparison")
        }
        (false, _) => format!("paper Fig. {proposed}"),
    };
    let mut figs = vec![
        Figure {
            file: "fig04_trajectory_3d.png",
            caption: format!("3-D trajectories of the leader and the followers ({}).", paper(4, None)),
            draw: fig_trajectory_3d,
        },
        Figure {
            file: "fig05_trajectory_top.png",
            caption: format!("Top view of the trajectories ({}).", paper(5, None)),
            draw: fig_trajectory_top,
        },
        Figure {
            file: "fig06_positions.png",
            caption: format!("Positions per axis against the formation target P_d + Delta, dashed ({}).", paper(6, None)),
            draw: fig_positions,
        },
        Figure {
            file: "fig07_velocities.png",
            caption: format!("Velocities of the leader and the followers, dashed: P_d' + Delta' ({}).", paper(7, None)),
            draw: fig_velocities,
        },
        Figure {
            file: "fig08_attitude.png",
            caption: format!("Attitude angles ({}).", paper(8, Some(21))),
            draw: fig_attitude,
        },
        Figure {
            file: "fig09_attitude_rates.png",
            caption: format!("Attitude angular rates ({}).", paper(9, None)),
            draw: fig_rates,
        },
        Figure {
            file: "fig10_position_errors.png",
            caption: format!("Position errors P - (P_d + Delta) ({}).", paper(10, Some(19))),
            draw: fig_pos_err,
        },
        Figure {
            file: "fig11_velocity_errors.png",
            caption: format!(
                "Velocity errors X2 - P_d' = V - (P_d' + Delta') ({}).",
                paper(11, Some(20))
            ),
            draw: fig_vel_err,
        },
        Figure {
            file: "fig12_attitude_errors.png",
            caption: format!("Attitude angle errors X3 = Theta - Pc ({}).", paper(12, None)),
            draw: fig_x3,
        },
        Figure {
            file: "fig13_rate_errors.png",
            caption: format!("Attitude rate errors X4 = Theta' - Pc' ({}).", paper(13, None)),
            draw: fig_x4,
        },
        Figure {
            file: "fig14_sliding_surfaces.png",
            caption: format!("Sliding surfaces S, Eq. 31 ({}).", paper(14, None)),
            draw: fig_s,
        },
        Figure {
            file: "fig15_intermediate_control.png",
            caption: if ft {
                format!(
                    "Intermediate control U_s, unconstrained; +-umax = {} dashed for reference ({}).",
                    short(lim.umax),
                    paper(15, Some(22))
                )
            } else {
                format!("Intermediate control U_s with +-umax = {} dashed ({}).", short(lim.umax), paper(15, None))
            },
            draw: fig_us,
        },
        Figure {
            file: "fig16_torques.png",
            caption: format!(
                "Torques before (left) and after (right) the Eq. 26 saturation, +-tau_max = {} dashed ({}).",
                short(lim.tau_max),
                paper(16, None)
            ),
            draw: fig_torques,
        },
        Figure {
            file: "fig17_surface_closeup.png",
            caption: format!(
                "Sliding surfaces over 0-8 s, every follower, Tas = {} s and Ta = {} s marked ({}; the paper shows F4 only).",
                short(lim.t_as),
                short(lim.t_a),
                paper(17, None)
            ),
            draw: fig_s_close,
        },
        Figure {
            file: "fig18_attitude_error_closeup.png",
            caption: format!(
                "Attitude angle errors over 0-8 s, every follower, Tas = {} s and Ta = {} s marked ({}; the paper shows F4 only).",
                short(lim.t_as),
                short(lim.t_a),
                paper(18, None)
            ),
            draw: fig_x3_close,
        },
    ];
    if latency {
        figs.push(Figure {
            file: "latency_cdf.png",
            caption:
                "Latency CDF of each tick stage over all followers, from latency.json (log x)."
                    .into(),
            draw: fig_latency_cdf,
        });
        figs.push(Figure {
            file: "tick_jitter.png",
            caption: "Tick jitter: tick-start lateness of a paced run (latency.json), or the interval between tick starts of a lock-step run (trace stamps).".into(),
            draw: fig_jitter,
        });
    }
    figs
}

// ---------------------------------------------------------------------------------------------
// report.md

fn md_cell(s: &str) -> String {
    s.replace('|', "\\|").replace('\n', " ")
}

fn json_num(v: &Value, digits: usize) -> String {
    match v.as_f64() {
        Some(x) => format!("{x:.digits$}"),
        None if v.is_null() => "never".into(),
        None => md_cell(&v.to_string()),
    }
}

fn markdown(
    data: &Data,
    summary: Option<&Value>,
    figures: &[Figure],
    warnings: &[String],
    lim: &Limits,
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
        short(lim.umax),
        short(lim.tau_max),
        short(lim.t_as),
        short(lim.t_a)
    );
    for w in warnings {
        let _ = writeln!(md, "> **Warning:** {w}\n");
    }
    if let Some(s) = summary {
        let _ = writeln!(md, "## Claims (spec section 6)\n");
        let _ = writeln!(md, "| claim | figure | holds |\n|---|---|---|");
        for c in s["claims"].as_array().into_iter().flatten() {
            let holds = if c["holds"].as_bool() == Some(true) {
                "holds"
            } else {
                "**DOES NOT HOLD**"
            };
            let _ = writeln!(
                md,
                "| {} | {} | {holds} |",
                md_cell(c["claim"].as_str().unwrap_or("?")),
                md_cell(c["figure"].as_str().unwrap_or("?"))
            );
        }
        if let Some(fs) = s["followers"].as_object() {
            let _ = writeln!(md, "\n## Followers\n");
            let _ = writeln!(
                md,
                "| follower | final error (m) | RMS last 10 s (m) | position settle (s) | attitude settle (s) | surface settle (s) | lost at (s) |\n|---|---|---|---|---|---|---|"
            );
            let mut names: Vec<&String> = data
                .vehicles
                .iter()
                .map(|v| &v.name)
                .filter(|n| fs.contains_key(n.as_str()))
                .collect();
            for n in fs.keys() {
                if !names.contains(&n) {
                    names.push(n);
                }
            }
            for n in names {
                let f = &fs[n.as_str()];
                let lost = f["lost_at_s"]
                    .as_f64()
                    .map_or("-".into(), |t| format!("{t:.3}"));
                let _ = writeln!(
                    md,
                    "| {} | {} | {} | {} | {} | {} | {lost} |",
                    md_cell(n),
                    json_num(&f["final_position_error_m"], 4),
                    json_num(&f["rms_position_error_last10s_m"], 4),
                    json_num(&f["position_settle_s"], 3),
                    json_num(&f["attitude_settle_s"], 3),
                    json_num(&f["surface_settle_s"], 3),
                );
            }
        }
        for n in s["notes"].as_array().into_iter().flatten() {
            let _ = writeln!(md, "\nNote: {}", n.as_str().unwrap_or(""));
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
                md_cell(&f.target),
                md_cell(&f.kind),
                f.detected_after_ms,
                md_cell(&f.policy)
            );
        }
        md.push('\n');
    }
    let _ = writeln!(md, "## Figures\n");
    for (i, f) in figures.iter().enumerate() {
        let _ = writeln!(
            md,
            "![{}]({})\n\n*Figure {}: {}*\n",
            f.file,
            f.file,
            i + 1,
            f.caption
        );
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::latency::LatencyBuilder;
    use crate::record::{
        FaultRecord, TickRecord, TraceHeader, VehicleRecord, TRACE_LAYOUT_VERSION,
    };
    use crate::summary::{SummaryBuilder, SummaryConfig};
    use crate::testutil::TempDir;
    use crate::{TraceDigest, TraceWriter};

    /// Writes a short synthetic run (trace.bin, summary.json, optionally latency.json).
    fn synthetic_run(dir: &Path, protocol: &str, latency: bool) {
        let followers: Vec<String> = (1..=4).map(|i| format!("F{i}")).collect();
        let header = TraceHeader {
            layout_version: TRACE_LAYOUT_VERSION,
            scenario: "synthetic".into(),
            mode: "launch".into(),
            protocol: protocol.into(),
            run_id: "test".into(),
            dt: 0.01,
            duration_s: 10.0,
            record_every: 2,
            followers: followers.clone(),
        };
        let mut writer = TraceWriter::create(dir.join("trace.bin"), &header).unwrap();
        let mut digest = TraceDigest::new();
        let mut summary = SummaryBuilder::new(SummaryConfig {
            protocol: protocol.into(),
            dt: 0.01,
            duration_s: 10.0,
            followers: followers.clone(),
            ..SummaryConfig::default()
        });
        let mut lat = LatencyBuilder::new(followers.clone());
        for k in 0..=1000u64 {
            let t = k as f64 * 0.01;
            let w = 0.2;
            let leader_p = [
                8.0 - 8.0 * (w * t).cos(),
                8.0 * (w * t).sin(),
                10.0 * (1.0 - (-0.3 * t).exp()),
            ];
            let leader_v = [
                8.0 * w * (w * t).sin(),
                8.0 * w * (w * t).cos(),
                3.0 * (-0.3 * t).exp(),
            ];
            let vehicles = (0..4)
                .map(|i| {
                    let q = [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)][i];
                    let decay = (-1.5 * t).exp();
                    let delta = [q.0, q.1, 0.5];
                    let target = [
                        leader_p[0] + delta[0],
                        leader_p[1] + delta[1],
                        leader_p[2] + delta[2],
                    ];
                    let p = [
                        target[0] - q.0 * 0.5 * decay,
                        target[1] - q.1 * 0.5 * decay,
                        target[2] - 10.0 * decay,
                    ];
                    let ang = 0.2 * decay * (3.0 * t + i as f64).sin();
                    let base = 2_000_000_000 + k * 1_000_000;
                    let mut stamps = [0u64; 8];
                    stamps[0] = base;
                    for (s, d) in [
                        3_000,
                        1_000,
                        4_000 + 100 * i as u64,
                        9_000 + k % 50,
                        6_000,
                        2_000 + 500 * i as u64,
                        1_000,
                    ]
                    .iter()
                    .enumerate()
                    {
                        stamps[s + 1] = stamps[s] + d;
                    }
                    VehicleRecord {
                        p,
                        v: [leader_v[0], leader_v[1], leader_v[2] + 15.0 * decay],
                        theta: [ang, -ang, 0.1 * decay],
                        omega: [3.0 * ang, -3.0 * ang, -0.15 * decay],
                        target,
                        thrust: 4.9,
                        tau: [(4.0 * ang).tanh(), -(4.0 * ang).tanh(), 0.01],
                        tau_cmd: [4.0 * ang, -4.0 * ang, 0.01],
                        us: [4.0 * decay, -3.0 * decay, 4.9 * decay],
                        x2: [leader_v[0], leader_v[1], leader_v[2] + 15.0 * decay],
                        x3: [ang, -ang, 0.05 * decay],
                        x4: [3.0 * ang, -3.0 * ang, -0.07 * decay],
                        s: [5.0 * ang, -5.0 * ang, 0.2 * decay],
                        att_cmd: [0.0; 3],
                        rotor_w2: [7e4; 4],
                        stamps,
                        ..Default::default()
                    }
                })
                .collect();
            let tick = TickRecord {
                tick: k,
                t,
                leader_p,
                leader_v,
                tick_start_ns: 2_000_000_000 + k * 1_000_000,
                vehicles,
            };
            digest.update(&tick);
            summary.observe(&tick);
            lat.observe(&tick);
            lat.observe_pacing(
                k * 1_000_000,
                k * 1_000_000 + 3_000 + (k % 17) * 900,
                40_000,
                1_000_000,
            );
            if k % 2 == 0 {
                writer.write_tick(&tick).unwrap();
            }
            if k == 500 {
                writer
                    .write_fault(&FaultRecord {
                        tick: k,
                        t,
                        target: "F3".into(),
                        kind: "hung".into(),
                        detected_after_ms: 20.0,
                        policy: "hold".into(),
                    })
                    .unwrap();
            }
        }
        let digest = digest.finish();
        writer.finish(1001, &digest).unwrap();
        let summary = summary.finish(1001, &digest, serde_json::json!({"processes": 6}));
        std::fs::write(dir.join("summary.json"), summary.to_json_pretty()).unwrap();
        if latency {
            std::fs::write(
                dir.join("latency.json"),
                serde_json::to_string_pretty(&lat.finish()).unwrap(),
            )
            .unwrap();
        }
    }

    fn png_size(path: &Path) -> (u32, u32) {
        let decoder = png::Decoder::new(std::fs::File::open(path).unwrap());
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).unwrap();
        // Something was drawn: not a blank white page.
        assert!(
            buf[..info.buffer_size()].iter().any(|&b| b < 128),
            "{} is blank",
            path.display()
        );
        (info.width, info.height)
    }

    const FIGURES: [&str; 15] = [
        "fig04_trajectory_3d.png",
        "fig05_trajectory_top.png",
        "fig06_positions.png",
        "fig07_velocities.png",
        "fig08_attitude.png",
        "fig09_attitude_rates.png",
        "fig10_position_errors.png",
        "fig11_velocity_errors.png",
        "fig12_attitude_errors.png",
        "fig13_rate_errors.png",
        "fig14_sliding_surfaces.png",
        "fig15_intermediate_control.png",
        "fig16_torques.png",
        "fig17_surface_closeup.png",
        "fig18_attitude_error_closeup.png",
    ];

    #[test]
    fn report_writes_every_figure_as_decodable_png_works() {
        let dir = TempDir::new("report");
        synthetic_run(dir.path(), "proposed", true);
        let sut = write_report(dir.path()).unwrap();
        let names: Vec<String> = sut
            .iter()
            .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        let mut expected: Vec<String> = FIGURES.iter().map(|s| s.to_string()).collect();
        expected.extend([
            "latency_cdf.png".into(),
            "tick_jitter.png".into(),
            "report.md".into(),
        ]);
        assert_eq!(names, expected);
        for p in &sut[..sut.len() - 1] {
            assert_eq!(png_size(p), (1024, 768), "{}", p.display());
        }
        let md = std::fs::read_to_string(dir.path().join("report.md")).unwrap();
        for f in &expected[..expected.len() - 1] {
            assert!(md.contains(&format!("]({f})")), "{f} not shown");
        }
        assert!(md.contains("| claim | figure | holds |"));
        assert!(md.contains("attitude errors"), "{md}");
        assert!(md.contains("| F3 |"));
        assert!(md.contains("hung"));
    }

    #[test]
    fn report_without_latency_or_text_works() {
        let dir = TempDir::new("report-notext");
        synthetic_run(dir.path(), "fixed-time", false);
        std::fs::remove_file(dir.path().join("summary.json")).unwrap();
        let opts = ReportOptions {
            text: false,
            size: (640, 480),
            ..ReportOptions::default()
        };
        let sut = write_report_with(dir.path(), &opts).unwrap();
        assert_eq!(sut.len(), FIGURES.len() + 1);
        for p in &sut[..FIGURES.len()] {
            assert_eq!(png_size(p), (640, 480), "{}", p.display());
        }
        let md = std::fs::read_to_string(dir.path().join("report.md")).unwrap();
        assert!(md.contains("summary.json not found"));
        assert!(md.contains("paper Fig. 19"));
        assert!(!dir.path().join("latency_cdf.png").exists());
    }

    #[test]
    fn report_plots_a_truncated_trace_works() {
        let dir = TempDir::new("report-trunc");
        synthetic_run(dir.path(), "proposed", false);
        let path = dir.path().join("trace.bin");
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() * 2 / 3]).unwrap();
        let sut = write_report(dir.path()).unwrap();
        assert_eq!(sut.len(), FIGURES.len() + 1);
        let md = std::fs::read_to_string(dir.path().join("report.md")).unwrap();
        assert!(md.contains("damaged frame"));
        assert!(md.contains("no end frame"));
        assert!(matches!(
            write_report(&dir.path().join("absent")),
            Err(TraceError::Io { .. })
        ));
    }

    #[test]
    fn report_envelope_keeps_peaks_works() {
        let mut sut = Envelope::new(10);
        for k in 0..1000 {
            let v = if k == 537 {
                40.0
            } else if k == 538 {
                -40.0
            } else {
                (k as f64).sin()
            };
            sut.push(k as f64, v);
        }
        sut.push(1000.0, f64::NAN);
        sut.flush();
        assert!(sut.pts.len() <= 200);
        assert!(sut.pts.contains(&(537.0, 40.0)));
        assert!(sut.pts.contains(&(538.0, -40.0)));
        assert!(sut.pts.windows(2).all(|w| w[0].0 <= w[1].0));
    }

    #[test]
    fn report_finds_a_font_works() {
        assert!(register_font(None).is_some(), "no TTF font on this machine");
        assert!(!find_ttf(Path::new("/usr/share/fonts"), 6).is_empty());
    }
}
