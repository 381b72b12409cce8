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

#![warn(missing_docs)]

mod data;
pub mod error;
mod figures;
pub mod font;
mod markdown;
pub mod plot;

#[cfg(test)]
mod testutil;

use std::path::{Path, PathBuf};

use ptswarm_eval::{Criteria, LatencyReport, RunSummary};

pub use error::ReportError;
pub use font::{register_font, FontSource, FONT_FAMILY};

use crate::data::Data;
use crate::figures::{Ctx, FIGURES};
use crate::plot::Style;

pub use crate::data::CLOSEUP_S;

/// How [`write_report_with`] draws.
#[derive(Debug, Clone, PartialEq)]
pub struct ReportOptions {
    /// A TTF file to use instead of the embedded DejaVu Sans.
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

/// Writes the report of `run_dir` with [`ReportOptions::default`]; returns the files written
/// (the PNGs, then `report.md`).
pub fn write_report(run_dir: &Path) -> Result<Vec<PathBuf>, ReportError> {
    write_report_with(run_dir, &ReportOptions::default())
}

/// Writes the report of `run_dir` with `opts`; returns the files written.
pub fn write_report_with(
    run_dir: &Path,
    opts: &ReportOptions,
) -> Result<Vec<PathBuf>, ReportError> {
    let mut warnings = Vec::new();
    let text = opts.text && {
        let found = register_font(opts.font.as_deref()).is_some();
        if !found {
            let w = "no font could be registered: plots are drawn without text";
            eprintln!("warning: {w}");
            warnings.push(w.to_string());
        }
        found
    };
    let summary = RunSummary::read_if_present(run_dir.join("summary.json"))?;
    let latency = LatencyReport::read_if_present(run_dir.join("latency.json"))?;
    if summary.is_none() {
        warnings.push("summary.json not found: no claims table".into());
    }
    let criteria = summary
        .as_ref()
        .map_or_else(Criteria::default, |s| s.criteria.clone());
    let data = Data::load(&run_dir.join("trace.bin"), opts.max_buckets)?;
    if data.truncated {
        warnings.push("trace.bin ends with a damaged frame (the run was killed?): plotted the complete prefix".into());
    }
    if !data.ended {
        warnings.push("trace.bin has no end frame: the run did not finish cleanly".into());
    }
    let ctx = Ctx {
        data: &data,
        criteria: &criteria,
        latency: latency.as_ref(),
        style: Style {
            text,
            size: opts.size,
        },
    };
    let mut written = Vec::new();
    let mut shown = Vec::new();
    for fig in FIGURES
        .iter()
        .filter(|f| latency.is_some() || !f.needs_latency)
    {
        let path = run_dir.join(fig.file);
        fig.draw(&path, &ctx).map_err(|e| ReportError::Plot {
            path: path.clone(),
            message: e.to_string(),
        })?;
        written.push(path);
        shown.push((fig.file, fig.caption(&ctx)));
    }
    let md = run_dir.join("report.md");
    let body = markdown::markdown(&data, summary.as_ref(), &shown, &warnings, &criteria);
    std::fs::write(&md, body).map_err(|source| ReportError::Write {
        path: md.clone(),
        source,
    })?;
    written.push(md);
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::temp_dir;
    use ptswarm_eval::{LatencyBuilder, SummaryBuilder, SummaryConfig};
    use ptswarm_trace::record::{
        FaultRecord, TickRecord, TraceHeader, VehicleRecord, TRACE_LAYOUT_VERSION,
    };
    use ptswarm_trace::{TraceDigest, TraceError, TraceWriter};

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
                // Built from its serde form, which stays as the record's fields become typed.
                let fault: FaultRecord = serde_json::from_value(serde_json::json!({
                    "tick": k, "t": t, "target": "F3", "kind": "hung",
                    "detected_after_ms": 20.0, "policy": "hold"
                }))
                .unwrap();
                writer.write_fault(&fault).unwrap();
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
        let dir = temp_dir("report");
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
        let dir = temp_dir("report-notext");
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
        let dir = temp_dir("report-trunc");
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
            Err(ReportError::Trace(TraceError::Io { .. }))
        ));
    }

    #[test]
    fn report_finds_a_font_works() {
        // No file given: the embedded DejaVu Sans, whatever the machine has installed.
        assert_eq!(register_font(None), Some(&FontSource::Embedded));
        // Later calls keep the first answer, even with a file that does not exist.
        assert_eq!(
            register_font(Some(Path::new("/nonexistent/font.ttf"))),
            Some(&FontSource::Embedded)
        );
        // A TrueType file (sfnt version 1.0), not a Git LFS pointer or an empty file.
        assert_eq!(&crate::font::EMBEDDED_FONT[..4], &[0, 1, 0, 0]);
        assert!(crate::font::EMBEDDED_FONT.len() > 100_000);
    }

    /// The pixels of a PNG (RGB or RGBA, 8 bit) as (width, height, channels, bytes).
    fn pixels(path: &Path) -> (usize, usize, usize, Vec<u8>) {
        let decoder = png::Decoder::new(std::fs::File::open(path).unwrap());
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).unwrap();
        buf.truncate(info.buffer_size());
        let channels = info.color_type.samples();
        (info.width as usize, info.height as usize, channels, buf)
    }

    /// Dark pixels (every channel below 100) in rows `rows` of the image.
    fn dark_pixels(path: &Path, rows: std::ops::Range<usize>) -> usize {
        let (w, _, c, buf) = pixels(path);
        rows.flat_map(|y| (0..w).map(move |x| (y * w + x) * c))
            .filter(|&i| buf[i..i + 3].iter().all(|&b| b < 100))
            .count()
    }

    #[test]
    fn report_draws_text_without_system_fonts_works() {
        // The report never searches the system's fonts: with no font file given, every text
        // is drawn with the embedded font. Draw the same run with and without text and look
        // at the title band, which holds nothing but the title.
        let with = temp_dir("report-text");
        let without = temp_dir("report-no-text");
        for dir in [&with, &without] {
            synthetic_run(dir.path(), "proposed", false);
        }
        write_report(with.path()).unwrap();
        let opts = ReportOptions {
            text: false,
            ..ReportOptions::default()
        };
        write_report_with(without.path(), &opts).unwrap();
        let file = "fig06_positions.png";
        let title_band = 0..30;
        let text_px = dark_pixels(&with.path().join(file), title_band.clone());
        let blank_px = dark_pixels(&without.path().join(file), title_band);
        assert!(text_px > 300, "{text_px} dark pixels in the title band");
        assert_eq!(blank_px, 0);
        let md = std::fs::read_to_string(with.path().join("report.md")).unwrap();
        assert!(!md.contains("drawn without text"), "{md}");
    }
}
