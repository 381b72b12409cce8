//! Reports: the README's main command leaves the paper's figures behind; every PNG decodes at
//! its size; the CSV reads back to the trace bit for bit; a launch run adds latency plots.

use crate::support::{ptswarm, serial, topology, unique_run_id, RunDir};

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

fn png_size(path: &std::path::Path) -> (u32, u32) {
    let decoder = png::Decoder::new(
        std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())),
    );
    let mut reader = decoder
        .read_info()
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader
        .next_frame(&mut buf)
        .unwrap_or_else(|e| panic!("{} does not decode: {e}", path.display()));
    (info.width, info.height)
}

/// Proves `ptswarm sim` writes the report by default: every figure of the paper's Figs. 4-18
/// and `report.md` with the claims table, each PNG decoding at 1024x768.
#[test]
fn sim_writes_every_figure_and_the_report_works() {
    let dir = RunDir::new("report-sim");
    let out = ptswarm()
        .arg("sim")
        .arg(topology("paper.toml"))
        .arg("--out")
        .arg(&dir.0)
        .args(["--duration", "8"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for f in FIGURES {
        assert_eq!(png_size(&dir.join(f)), (1024, 768), "{f}");
    }
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    for f in FIGURES {
        assert!(md.contains(f), "report.md does not show {f}");
    }
    assert!(md.contains("holds"), "report.md has no claims table");
}

/// Proves `trace.csv` is the trace: read back, every recorded tick equals the `trace.bin` tick
/// bit for bit, and it has one header row.
#[test]
fn csv_round_trips_against_the_trace_works() {
    let dir = RunDir::new("report-csv");
    let out = ptswarm()
        .arg("sim")
        .arg(topology("cycle-4.toml"))
        .arg("--out")
        .arg(&dir.0)
        .args(["--duration", "1", "--no-report"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let trace = ptswarm_trace::read_all(dir.join("trace.bin")).unwrap();
    let csv = ptswarm_trace::read_csv(dir.join("trace.csv")).unwrap();
    assert_eq!(csv.ticks.len(), trace.ticks.len());
    for (a, b) in csv.ticks.iter().zip(&trace.ticks) {
        assert_eq!(a.tick, b.tick);
        for (va, vb) in a.vehicles.iter().zip(&b.vehicles) {
            assert_eq!(va.p.map(f64::to_bits), vb.p.map(f64::to_bits));
            assert_eq!(va.tau.map(f64::to_bits), vb.tau.map(f64::to_bits));
            assert_eq!(va.s.map(f64::to_bits), vb.s.map(f64::to_bits));
        }
    }
    let text = std::fs::read_to_string(dir.join("trace.csv")).unwrap();
    let header = text.lines().next().unwrap();
    assert!(
        header.starts_with("tick,")
            && header.contains("_m")
            && !text.lines().nth(1).unwrap().starts_with("tick")
    );
    assert_eq!(text.lines().count(), 1 + trace.ticks.len() * 4);
}

/// Proves a multi-process run also plots its latency: the per-stage CDF and the tick-jitter
/// histogram, from `latency.json`.
#[test]
fn launch_report_has_latency_plots_works() {
    let _guard = serial();
    let dir = RunDir::new("report-launch");
    let run_id = unique_run_id("report");
    let out = ptswarm()
        .arg("launch")
        .arg(topology("paper.toml"))
        .arg("--out")
        .arg(&dir.0)
        .args([
            "--run-id",
            &run_id,
            "--duration",
            "2",
            "--tick-timeout-ms",
            "10000",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let latency: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("latency.json")).unwrap()).unwrap();
    assert!(latency["overall"]["round"]["p50"].as_f64().unwrap() > 0.0);
    for f in ["latency_cdf.png", "tick_jitter.png"] {
        assert_eq!(png_size(&dir.join(f)), (1024, 768), "{f}");
    }
}
