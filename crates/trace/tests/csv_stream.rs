//! `trace_file_to_csv` streams a trace file into the same CSV as `write_csv` of the whole trace.

use ptswarm_trace::record::{FaultRecord, TickRecord, TraceHeader, VehicleRecord};
use ptswarm_trace::{read_all, read_csv, trace_file_to_csv, write_csv, TraceWriter};

#[test]
fn streamed_csv_equals_the_whole_trace_csv_works() {
    let dir = std::env::temp_dir().join(format!("ptswarm-csv-stream-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bin = dir.join("trace.bin");
    let header = TraceHeader {
        layout_version: ptswarm_trace::record::TRACE_LAYOUT_VERSION,
        scenario: "s".into(),
        mode: "sim".into(),
        protocol: "proposed".into(),
        run_id: "r".into(),
        dt: 1e-3,
        duration_s: 0.05,
        record_every: 1,
        followers: vec!["A".into(), "B".into()],
    };
    let mut w = TraceWriter::create(&bin, &header).unwrap();
    for k in 0..50u64 {
        let v = |i: f64| VehicleRecord {
            p: [k as f64 * 0.1 + i, -1.5, 1e-7 * i],
            thrust: 4.9 + i,
            ..VehicleRecord::default()
        };
        let tick = TickRecord {
            tick: k,
            t: k as f64 * 1e-3,
            vehicles: vec![v(0.0), v(1.0)],
            ..TickRecord::default()
        };
        w.write_tick(&tick).unwrap();
        if k == 20 {
            w.write_fault(&FaultRecord {
                tick: k,
                t: 0.02,
                target: "B".into(),
                kind: "hung".into(),
                detected_after_ms: f64::NAN,
                policy: "land".into(),
            })
            .unwrap();
        }
    }
    w.finish(50, "digest").unwrap();
    let streamed = dir.join("streamed.csv");
    let whole = dir.join("whole.csv");
    assert_eq!(trace_file_to_csv(&bin, &streamed).unwrap(), 100);
    assert_eq!(write_csv(&read_all(&bin).unwrap(), &whole).unwrap(), 100);
    assert_eq!(
        std::fs::read(&streamed).unwrap(),
        std::fs::read(&whole).unwrap()
    );
    assert_eq!(read_csv(&streamed).unwrap().ticks.len(), 50);
    std::fs::remove_dir_all(&dir).unwrap();
}
