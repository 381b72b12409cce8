//! Long-format CSV export: one header row, then one row per recorded tick per vehicle.
//!
//! Readable without editing by pandas (`pd.read_csv(path)`) and MATLAB (`readtable(path)`):
//! plain comma-separated values, `\n` line ends, column names that are valid identifiers with the
//! unit as suffix (`_m`, `_mps`, `_mps2`, `_rad`, `_radps`, `_N`, `_Nm`, `_rad2ps2`, `_ns`,
//! `_s`). Floats are printed with Rust's `{:e}` (shortest representation that parses back to the
//! same bits, e.g. `1.5e-3`); non-finite values as `NaN`, `Inf`, `-Inf` (a NaN's payload is not
//! kept). See [`csv_columns`] for the columns; `status` is 0 Active, 1 Lost, 2 CutOff; the
//! `stamp_*_ns` columns are the raw CLOCK_MONOTONIC stage stamps (0 in sim).

use std::borrow::Borrow;
use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter, Write};
use std::path::Path;
use std::sync::OnceLock;

use crate::fields::{set_vehicle_f64s, vehicle_f64s, VEHICLE_F64_COLUMNS, VEHICLE_F64_COUNT};
use crate::record::{TickRecord, VehicleRecord, VehicleStatus, STAGE_COUNT};
use crate::{Trace, TraceError};

const LEAD_COLUMNS: [&str; 5] = ["tick", "t_s", "vehicle", "vehicle_index", "status"];
const LEADER_COLUMNS: [&str; 6] = [
    "leader_x_m",
    "leader_y_m",
    "leader_z_m",
    "leader_vx_mps",
    "leader_vy_mps",
    "leader_vz_mps",
];
const STAMP_COLUMNS: [&str; 1 + STAGE_COUNT] = [
    "tick_start_ns",
    "stamp_state_published_ns",
    "stamp_state_received_ns",
    "stamp_share_published_ns",
    "stamp_shares_received_ns",
    "stamp_outer_done_ns",
    "stamp_cmd_published_ns",
    "stamp_cmd_received_ns",
    "stamp_barrier_done_ns",
];

/// Number of CSV columns.
pub const CSV_COLUMN_COUNT: usize =
    LEAD_COLUMNS.len() + VEHICLE_F64_COUNT + LEADER_COLUMNS.len() + STAMP_COLUMNS.len();

/// The CSV column names, in order: `tick, t_s, vehicle` (follower name), `vehicle_index`
/// (0-based), `status`, the 44 vehicle values (`x_m ... rotor_w2_4_rad2ps2`, in
/// [`crate::VehicleRecord`] order), `leader_x_m ... leader_vz_mps`, `tick_start_ns`, and one
/// `stamp_<stage>_ns` per [`crate::Stage`].
pub fn csv_columns() -> &'static [&'static str] {
    static NAMES: OnceLock<Vec<&'static str>> = OnceLock::new();
    NAMES.get_or_init(|| {
        let mut v = Vec::with_capacity(CSV_COLUMN_COUNT);
        v.extend(LEAD_COLUMNS);
        v.extend(VEHICLE_F64_COLUMNS);
        v.extend(LEADER_COLUMNS);
        v.extend(STAMP_COLUMNS);
        v
    })
}

/// The header row, without line end.
fn header_row() -> String {
    csv_columns().join(",")
}

/// Writes `trace` (its recorded ticks) to the CSV file `path`; returns the rows written.
pub fn write_csv(trace: &Trace, path: impl AsRef<Path>) -> Result<u64, TraceError> {
    let path = path.as_ref();
    let file = File::create(path).map_err(TraceError::io("create", path))?;
    let mut out = BufWriter::with_capacity(1 << 20, file);
    let rows = write_csv_to(&trace.header.followers, &trace.ticks, &mut out)
        .map_err(TraceError::io("write", path))?;
    out.flush().map_err(TraceError::io("write", path))?;
    Ok(rows)
}

/// Writes the CSV of any sequence of ticks (for instance straight from a
/// [`crate::TraceReader`]) to `out`; `followers` names the vehicles by index (a vehicle without
/// a name is called `V<index>`). Returns the rows written.
pub fn write_csv_to<I>(
    followers: &[String],
    ticks: I,
    mut out: impl Write,
) -> Result<u64, std::io::Error>
where
    I: IntoIterator,
    I::Item: Borrow<TickRecord>,
{
    writeln!(out, "{}", header_row())?;
    let names: Vec<String> = followers.iter().map(|n| quote(n)).collect();
    let mut rows = 0;
    let mut line = String::with_capacity(2048);
    for tick in ticks {
        let tick = tick.borrow();
        for (i, v) in tick.vehicles.iter().enumerate() {
            line.clear();
            let name = names.get(i).cloned().unwrap_or_else(|| format!("V{i}"));
            push_row(&mut line, tick, i, &name, v);
            out.write_all(line.as_bytes())?;
            rows += 1;
        }
    }
    Ok(rows)
}

fn push_row(line: &mut String, tick: &TickRecord, i: usize, name: &str, v: &VehicleRecord) {
    use std::fmt::Write as _;
    let _ = write!(line, "{},", tick.tick);
    push_f64(line, tick.t);
    let _ = write!(line, ",{name},{i},{}", v.status as u8);
    for x in vehicle_f64s(v)
        .iter()
        .chain(&tick.leader_p)
        .chain(&tick.leader_v)
    {
        line.push(',');
        push_f64(line, *x);
    }
    let _ = write!(line, ",{}", tick.tick_start_ns);
    for s in &v.stamps {
        let _ = write!(line, ",{s}");
    }
    line.push('\n');
}

fn push_f64(line: &mut String, x: f64) {
    use std::fmt::Write as _;
    if x.is_nan() {
        line.push_str("NaN");
    } else if x.is_infinite() {
        line.push_str(if x > 0.0 { "Inf" } else { "-Inf" });
    } else {
        let _ = write!(line, "{x:e}");
    }
}

/// Quotes a name for CSV if it needs it.
fn quote(name: &str) -> String {
    if name.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", name.replace('"', "\"\""))
    } else {
        name.to_string()
    }
}

/// Splits one CSV line into fields (RFC 4180 quoting).
fn split_line(line: &str) -> Result<Vec<String>, String> {
    let mut fields = Vec::with_capacity(CSV_COLUMN_COUNT);
    let mut cur = String::new();
    let mut chars = line.chars().peekable();
    let mut quoted = false;
    while let Some(c) = chars.next() {
        match (quoted, c) {
            (true, '"') if chars.peek() == Some(&'"') => {
                chars.next();
                cur.push('"');
            }
            (true, '"') => quoted = false,
            (false, '"') if cur.is_empty() => quoted = true,
            (false, ',') => fields.push(std::mem::take(&mut cur)),
            (_, c) => cur.push(c),
        }
    }
    if quoted {
        return Err("unterminated quote".into());
    }
    fields.push(cur);
    Ok(fields)
}

/// The content of a CSV file written by [`write_csv`].
#[derive(Debug, Clone, PartialEq)]
pub struct CsvTrace {
    /// Vehicle names by index, from the rows of the first tick.
    pub followers: Vec<String>,
    /// The ticks, rebuilt from consecutive rows with the same `tick`.
    pub ticks: Vec<TickRecord>,
}

/// Reads a CSV file written by [`write_csv`] back into ticks (bit-exact for finite floats).
pub fn read_csv(path: impl AsRef<Path>) -> Result<CsvTrace, TraceError> {
    let path = path.as_ref();
    let file = File::open(path).map_err(TraceError::io("open", path))?;
    let mut lines = BufReader::new(file).lines();
    let err = |line: u64, message: String| TraceError::Csv {
        path: path.to_path_buf(),
        line,
        message,
    };
    let header = match lines.next() {
        Some(h) => h.map_err(TraceError::io("read", path))?,
        None => return Err(err(1, "empty file".into())),
    };
    if header.trim_end_matches('\r') != header_row() {
        return Err(err(1, "unexpected header row".into()));
    }
    let mut out = CsvTrace {
        followers: Vec::new(),
        ticks: Vec::new(),
    };
    for (n, line) in lines.enumerate() {
        let line_no = n as u64 + 2;
        let line = line.map_err(TraceError::io("read", path))?;
        let line = line.trim_end_matches('\r');
        if line.is_empty() {
            continue;
        }
        let fields = split_line(line).map_err(|m| err(line_no, m))?;
        parse_row(&fields, &mut out).map_err(|m| err(line_no, m))?;
    }
    Ok(out)
}

fn parse_row(fields: &[String], out: &mut CsvTrace) -> Result<(), String> {
    if fields.len() != CSV_COLUMN_COUNT {
        return Err(format!(
            "{} fields, expected {CSV_COLUMN_COUNT}",
            fields.len()
        ));
    }
    let names = csv_columns();
    let int = |i: usize| -> Result<u64, String> {
        fields[i]
            .parse::<u64>()
            .map_err(|e| format!("column {}: {e}", names[i]))
    };
    let float = |i: usize| -> Result<f64, String> {
        fields[i]
            .parse::<f64>()
            .map_err(|e| format!("column {}: {e}", names[i]))
    };
    let tick = int(0)?;
    let t = float(1)?;
    let name = fields[2].clone();
    let index = int(3)? as usize;
    let status = match int(4)? {
        0 => VehicleStatus::Active,
        1 => VehicleStatus::Lost,
        2 => VehicleStatus::CutOff,
        s => return Err(format!("unknown status {s}")),
    };
    let mut at = LEAD_COLUMNS.len();
    let mut vals = [0.0; VEHICLE_F64_COUNT];
    for v in &mut vals {
        *v = float(at)?;
        at += 1;
    }
    let mut leader = [0.0; 6];
    for v in &mut leader {
        *v = float(at)?;
        at += 1;
    }
    let tick_start_ns = int(at)?;
    at += 1;
    let mut stamps = [0u64; STAGE_COUNT];
    for s in &mut stamps {
        *s = int(at)?;
        at += 1;
    }
    let mut vehicle = VehicleRecord {
        status,
        stamps,
        ..Default::default()
    };
    set_vehicle_f64s(&mut vehicle, &vals);

    let new_tick = out.ticks.last().is_none_or(|last| last.tick != tick);
    if new_tick {
        if index != 0 {
            return Err(format!("tick {tick} starts with vehicle_index {index}"));
        }
        out.ticks.push(TickRecord {
            tick,
            t,
            leader_p: [leader[0], leader[1], leader[2]],
            leader_v: [leader[3], leader[4], leader[5]],
            tick_start_ns,
            vehicles: Vec::new(),
        });
    }
    let current = out.ticks.last_mut().ok_or("no tick")?;
    if index != current.vehicles.len() {
        return Err(format!(
            "vehicle_index {index} out of order (expected {})",
            current.vehicles.len()
        ));
    }
    current.vehicles.push(vehicle);
    if out.ticks.len() == 1 {
        out.followers.push(name);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reader::TraceEnd;
    use crate::testutil::{sample_header, sample_tick, TempDir};

    fn sample_trace() -> Trace {
        let mut ticks: Vec<TickRecord> = (0..20).map(|k| sample_tick(k, 3)).collect();
        ticks[3].vehicles[1].p[0] = 1e-300;
        ticks[4].vehicles[2].us[2] = -1.234_567_890_123_456_7e250;
        ticks[5].vehicles[0].tau[1] = -0.0;
        ticks[6].vehicles[1].status = VehicleStatus::Lost;
        ticks[7].vehicles[2].status = VehicleStatus::CutOff;
        ticks[8].leader_v[1] = f64::MIN_POSITIVE / 3.0; // subnormal
        Trace {
            header: sample_header(3),
            ticks,
            faults: vec![],
            end: Some(TraceEnd {
                ticks: 20,
                digest: String::new(),
            }),
            truncated: false,
        }
    }

    #[test]
    fn csv_round_trip_is_bit_exact_works() {
        let dir = TempDir::new("csv");
        let path = dir.path().join("trace.csv");
        let trace = sample_trace();
        assert_eq!(write_csv(&trace, &path).unwrap(), 60);
        let sut = read_csv(&path).unwrap();
        assert_eq!(sut.followers, trace.header.followers);
        assert_eq!(sut.ticks.len(), trace.ticks.len());
        for (a, b) in sut.ticks.iter().zip(&trace.ticks) {
            assert_eq!(a.tick, b.tick);
            assert_eq!(a.t.to_bits(), b.t.to_bits());
            assert_eq!(a.tick_start_ns, b.tick_start_ns);
            for k in 0..3 {
                assert_eq!(a.leader_p[k].to_bits(), b.leader_p[k].to_bits());
                assert_eq!(a.leader_v[k].to_bits(), b.leader_v[k].to_bits());
            }
            for (va, vb) in a.vehicles.iter().zip(&b.vehicles) {
                let (fa, fb) = (vehicle_f64s(va), vehicle_f64s(vb));
                for i in 0..VEHICLE_F64_COUNT {
                    assert_eq!(fa[i].to_bits(), fb[i].to_bits(), "tick {} col {i}", a.tick);
                }
                assert_eq!((va.status, va.stamps), (vb.status, vb.stamps));
            }
        }
        assert_eq!(sut.ticks, trace.ticks);
    }

    #[test]
    fn csv_layout_is_one_header_row_with_units_works() {
        let dir = TempDir::new("csv-layout");
        let path = dir.path().join("trace.csv");
        let mut trace = sample_trace();
        trace.ticks.truncate(2);
        trace.ticks[1].vehicles[0].x3[0] = f64::NAN;
        trace.ticks[1].vehicles[0].x4[0] = f64::NEG_INFINITY;
        write_csv(&trace, &path).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 1 + 2 * 3);
        let header: Vec<&str> = lines[0].split(',').collect();
        assert_eq!(header.len(), CSV_COLUMN_COUNT);
        assert_eq!(&header[..4], &["tick", "t_s", "vehicle", "vehicle_index"]);
        for col in [
            "x_m",
            "vx_mps",
            "phi_rad",
            "thrust_N",
            "tau_phi_Nm",
            "us_x_mps2",
        ] {
            assert!(header.contains(&col), "{col}");
        }
        for col in ["status", "leader_x_m", "stamp_barrier_done_ns"] {
            assert!(header.contains(&col), "{col}");
        }
        let unique: std::collections::HashSet<_> = header.iter().collect();
        assert_eq!(unique.len(), header.len());
        // Identifiers MATLAB keeps as they are.
        assert!(header
            .iter()
            .all(|c| c.chars().all(|ch| ch.is_ascii_alphanumeric() || ch == '_')));
        let row: Vec<&str> = lines[4].split(',').collect();
        assert_eq!(row[2], "F1");
        let col = |name: &str| header.iter().position(|c| *c == name).unwrap();
        assert_eq!(row[col("x3_phi_rad")], "NaN");
        assert_eq!(row[col("x4_phi_radps")], "-Inf");
        assert!(row[col("t_s")].contains('e'));
        let back = read_csv(&path).unwrap();
        assert!(back.ticks[1].vehicles[0].x3[0].is_nan());
    }

    #[test]
    fn csv_reports_bad_rows_with_line_numbers_works() {
        let dir = TempDir::new("csv-bad");
        let path = dir.path().join("trace.csv");
        let mut trace = sample_trace();
        trace.ticks.truncate(1);
        write_csv(&trace, &path).unwrap();
        let mut text = std::fs::read_to_string(&path).unwrap();
        text = text.replacen(",F2,", ",F2,x", 1);
        std::fs::write(&path, text).unwrap();
        match read_csv(&path) {
            Err(TraceError::Csv { line, .. }) => assert_eq!(line, 3),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn csv_quotes_awkward_names_works() {
        assert_eq!(quote("F1"), "F1");
        let q = quote("a,\"b\"");
        assert_eq!(q, "\"a,\"\"b\"\"\"");
        assert_eq!(
            split_line(&format!("1,{q},2")).unwrap(),
            ["1", "a,\"b\"", "2"]
        );
    }
}
