//! Long-format CSV export: one header row, then one row per recorded tick per vehicle, written
//! and read through the `csv` crate with serde (quoting, record splitting, field parsing and
//! line numbers are the crate's).
//!
//! Readable without editing by pandas (`pd.read_csv(path)`) and MATLAB (`readtable(path)`):
//! plain comma-separated values, `\n` line ends, column names that are valid identifiers with the
//! unit as suffix (`_m`, `_mps`, `_mps2`, `_rad`, `_radps`, `_N`, `_Nm`, `_rad2ps2`, `_ns`,
//! `_s`). Floats are printed with Rust's `{:e}` (shortest representation that parses back to the
//! same bits, e.g. `1.5e-3`); non-finite values as `NaN`, `Inf`, `-Inf` (a NaN's payload is not
//! kept). See [`csv_columns`] for the columns; `status` is 0 Active, 1 Lost, 2 CutOff; the
//! `stamp_*_ns` columns are the raw CLOCK_MONOTONIC stage stamps (0 in sim).

use std::borrow::Borrow;
use std::fmt::{self, Write as _};
use std::fs::File;
use std::io::{BufReader, BufWriter, Write};
use std::path::Path;
use std::sync::OnceLock;

use serde::de::{self, Deserialize, Deserializer, SeqAccess, Visitor};
use serde::ser::{Serialize, SerializeTuple, Serializer};

use crate::error::CsvLayoutError;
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

/// A float as the CSV prints it: `{:e}`, or `NaN`, `Inf`, `-Inf`.
struct Sci(f64);

impl Serialize for Sci {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let x = self.0;
        if x.is_nan() {
            s.serialize_str("NaN")
        } else if x.is_infinite() {
            s.serialize_str(if x > 0.0 { "Inf" } else { "-Inf" })
        } else {
            // Formatted on the stack: `collect_str` allocated a String per float (a third of
            // the time of writing trace.csv went to malloc, realloc and free).
            let mut buf = FloatBuf::default();
            write!(buf, "{x:e}").map_err(|_| serde::ser::Error::custom("float too long"))?;
            s.serialize_str(buf.as_str())
        }
    }
}

/// Room for one `{:e}` float: the longest, `-2.2250738585072014e-308`, has 24 bytes.
#[derive(Default)]
struct FloatBuf {
    bytes: [u8; 32],
    len: usize,
}

impl FloatBuf {
    fn as_str(&self) -> &str {
        // Only whole `&str`s are copied in.
        std::str::from_utf8(&self.bytes[..self.len]).expect("UTF-8 written")
    }
}

impl fmt::Write for FloatBuf {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        let end = self.len + s.len();
        self.bytes
            .get_mut(self.len..end)
            .ok_or(fmt::Error)?
            .copy_from_slice(s.as_bytes());
        self.len = end;
        Ok(())
    }
}

impl<'de> Deserialize<'de> for Sci {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl Visitor<'_> for V {
            type Value = Sci;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a float (`1.5e-3`, `NaN`, `Inf`, `-Inf`)")
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<Sci, E> {
                // Rust's parser also reads `NaN`, `Inf` and `-Inf`.
                v.parse().map(Sci).map_err(E::custom)
            }
        }
        d.deserialize_str(V)
    }
}

/// One row to write: the 64 columns of one vehicle at one tick, as a serde tuple.
struct RowOut<'a> {
    tick: &'a TickRecord,
    index: usize,
    name: &'a str,
    vehicle: &'a VehicleRecord,
}

impl Serialize for RowOut<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let (tick, v) = (self.tick, self.vehicle);
        let mut row = s.serialize_tuple(CSV_COLUMN_COUNT)?;
        row.serialize_element(&tick.tick)?;
        row.serialize_element(&Sci(tick.t))?;
        row.serialize_element(self.name)?;
        row.serialize_element(&self.index)?;
        row.serialize_element(&(v.status as u8))?;
        for x in vehicle_f64s(v)
            .iter()
            .chain(&tick.leader_p)
            .chain(&tick.leader_v)
        {
            row.serialize_element(&Sci(*x))?;
        }
        row.serialize_element(&tick.tick_start_ns)?;
        for stamp in &v.stamps {
            row.serialize_element(stamp)?;
        }
        row.end()
    }
}

/// One row read back, column by column.
struct RowIn {
    tick: u64,
    t: f64,
    name: String,
    index: usize,
    status: u8,
    vals: [f64; VEHICLE_F64_COUNT],
    leader: [f64; 6],
    tick_start_ns: u64,
    stamps: [u64; STAGE_COUNT],
}

impl<'de> Deserialize<'de> for RowIn {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = RowIn;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                write!(f, "a row of {CSV_COLUMN_COUNT} columns")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<RowIn, A::Error> {
                let mut at = 0;
                let tick = column(&mut seq, &mut at)?;
                let t = column::<Sci, _>(&mut seq, &mut at)?.0;
                let name = column(&mut seq, &mut at)?;
                let index = column(&mut seq, &mut at)?;
                let status = column(&mut seq, &mut at)?;
                let mut vals = [0.0; VEHICLE_F64_COUNT];
                for x in &mut vals {
                    *x = column::<Sci, _>(&mut seq, &mut at)?.0;
                }
                let mut leader = [0.0; 6];
                for x in &mut leader {
                    *x = column::<Sci, _>(&mut seq, &mut at)?.0;
                }
                let tick_start_ns = column(&mut seq, &mut at)?;
                let mut stamps = [0; STAGE_COUNT];
                for x in &mut stamps {
                    *x = column(&mut seq, &mut at)?;
                }
                Ok(RowIn {
                    tick,
                    t,
                    name,
                    index,
                    status,
                    vals,
                    leader,
                    tick_start_ns,
                    stamps,
                })
            }
        }
        d.deserialize_tuple(CSV_COLUMN_COUNT, V)
    }
}

/// The next column of a row (`at` counts them).
fn column<'de, T: Deserialize<'de>, A: SeqAccess<'de>>(
    seq: &mut A,
    at: &mut usize,
) -> Result<T, A::Error> {
    let i = *at;
    *at += 1;
    seq.next_element()?
        .ok_or_else(|| de::Error::invalid_length(i, &"a row of every CSV column"))
}

fn writer<W: Write>(out: W) -> csv::Writer<W> {
    csv::WriterBuilder::new()
        .has_headers(false)
        .terminator(csv::Terminator::Any(b'\n'))
        .from_writer(out)
}

/// Writes `trace` (its recorded ticks) to the CSV file `path`; returns the rows written.
pub fn write_csv(trace: &Trace, path: impl AsRef<Path>) -> Result<u64, TraceError> {
    let path = path.as_ref();
    let file = File::create(path).map_err(TraceError::io("create", path))?;
    let mut out = BufWriter::with_capacity(1 << 20, file);
    let rows = write_csv_to(&trace.header.followers, &trace.ticks, &mut out).map_err(|source| {
        TraceError::Csv {
            path: path.to_path_buf(),
            line: 0,
            source,
        }
    })?;
    out.flush().map_err(TraceError::io("write", path))?;
    Ok(rows)
}

/// Converts the trace file `bin` to the CSV file `csv`, streaming: one tick in memory at a
/// time, whatever the length of the run. Returns the rows written.
pub fn trace_file_to_csv(bin: impl AsRef<Path>, csv: impl AsRef<Path>) -> Result<u64, TraceError> {
    let reader = crate::TraceReader::open(bin)?;
    let followers = reader.header().followers.clone();
    let path = csv.as_ref();
    let file = File::create(path).map_err(TraceError::io("create", path))?;
    let mut out = BufWriter::with_capacity(1 << 20, file);
    let mut failed = None;
    let ticks = reader
        .map_while(|frame| match frame {
            Ok(crate::record::Frame::Tick(t)) => Some(Some(t)),
            Ok(_) => Some(None),
            Err(e) => {
                failed = Some(e);
                None
            }
        })
        .flatten();
    let rows = write_csv_to(&followers, ticks, &mut out).map_err(|source| TraceError::Csv {
        path: path.to_path_buf(),
        line: 0,
        source,
    })?;
    if let Some(e) = failed {
        return Err(e);
    }
    out.flush().map_err(TraceError::io("write", path))?;
    Ok(rows)
}

/// Writes the CSV of any sequence of ticks (for instance straight from a
/// [`crate::TraceReader`]) to `out`; `followers` names the vehicles by index (a vehicle without
/// a name is called `V<index>`). Returns the rows written.
pub fn write_csv_to<I>(followers: &[String], ticks: I, out: impl Write) -> Result<u64, csv::Error>
where
    I: IntoIterator,
    I::Item: Borrow<TickRecord>,
{
    let mut out = writer(out);
    out.write_record(csv_columns())?;
    let mut rows = 0;
    for tick in ticks {
        let tick = tick.borrow();
        for (index, vehicle) in tick.vehicles.iter().enumerate() {
            let unnamed;
            let name = match followers.get(index) {
                Some(n) => n.as_str(),
                None => {
                    unnamed = format!("V{index}");
                    &unnamed
                }
            };
            out.serialize(RowOut {
                tick,
                index,
                name,
                vehicle,
            })?;
            rows += 1;
        }
    }
    out.flush()?;
    Ok(rows)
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
    let mut input = csv::ReaderBuilder::new()
        .has_headers(false)
        .from_reader(BufReader::with_capacity(1 << 20, file));
    let csv_err = |source: csv::Error| TraceError::Csv {
        path: path.to_path_buf(),
        line: source.position().map_or(0, csv::Position::line),
        source,
    };
    let layout = |line: u64, problem: CsvLayoutError| TraceError::CsvLayout {
        path: path.to_path_buf(),
        line,
        problem,
    };
    let mut record = csv::StringRecord::new();
    if !input.read_record(&mut record).map_err(csv_err)? {
        return Err(layout(1, CsvLayoutError::Empty));
    }
    if !record.iter().eq(csv_columns().iter().copied()) {
        return Err(layout(1, CsvLayoutError::Header));
    }
    let mut out = CsvTrace {
        followers: Vec::new(),
        ticks: Vec::new(),
    };
    while input.read_record(&mut record).map_err(csv_err)? {
        let line = record.position().map_or(0, csv::Position::line);
        let row: RowIn = record.deserialize(None).map_err(csv_err)?;
        push_row(row, &mut out).map_err(|problem| layout(line, problem))?;
    }
    Ok(out)
}

fn push_row(row: RowIn, out: &mut CsvTrace) -> Result<(), CsvLayoutError> {
    let status = match row.status {
        0 => VehicleStatus::Active,
        1 => VehicleStatus::Lost,
        2 => VehicleStatus::CutOff,
        s => return Err(CsvLayoutError::Status(s)),
    };
    let mut vehicle = VehicleRecord {
        status,
        stamps: row.stamps,
        ..Default::default()
    };
    set_vehicle_f64s(&mut vehicle, &row.vals);
    let (tick, index, leader) = (row.tick, row.index, row.leader);
    let current = match out.ticks.last_mut() {
        Some(last) if last.tick == tick => last,
        _ => {
            if index != 0 {
                return Err(CsvLayoutError::FirstVehicle { tick, index });
            }
            out.ticks.push(TickRecord {
                tick,
                t: row.t,
                leader_p: [leader[0], leader[1], leader[2]],
                leader_v: [leader[3], leader[4], leader[5]],
                tick_start_ns: row.tick_start_ns,
                vehicles: Vec::new(),
            });
            out.ticks.last_mut().expect("just pushed")
        }
    };
    if index != current.vehicles.len() {
        return Err(CsvLayoutError::OutOfOrder {
            index,
            expected: current.vehicles.len(),
        });
    }
    current.vehicles.push(vehicle);
    if out.ticks.len() == 1 {
        out.followers.push(row.name);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reader::TraceEnd;
    use crate::testutil::{sample_header, sample_tick, temp_dir};

    /// Proves the stack buffer prints every float as `{:e}` does, the longest ones included.
    #[test]
    fn sci_prints_as_lower_exp_works() {
        let mut xs = vec![
            0.0,
            -0.0,
            1.0,
            -f64::MIN_POSITIVE,
            -f64::MIN_POSITIVE / 3.0,
            f64::from_bits(1),
            f64::MAX,
            f64::MIN,
            -2.225_073_858_507_201_4e-308,
            0.1 + 0.2,
        ];
        let mut bits = 0x9E37_79B9_7F4A_7C15_u64;
        for _ in 0..10_000 {
            bits = bits.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
            let x = f64::from_bits(bits);
            if x.is_finite() {
                xs.push(x);
            }
        }
        let mut w = csv::WriterBuilder::new().from_writer(Vec::new());
        for x in &xs {
            w.serialize([Sci(*x)]).unwrap();
        }
        let out = String::from_utf8(w.into_inner().unwrap()).unwrap();
        let want: String = xs.iter().map(|x| format!("{x:e}\n")).collect();
        assert_eq!(out, want);
    }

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
        let dir = temp_dir("csv");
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
        let dir = temp_dir("csv-layout");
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
        let dir = temp_dir("csv-bad");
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
        let dir = temp_dir("csv-quote");
        let path = dir.path().join("trace.csv");
        let mut trace = sample_trace();
        trace.ticks.truncate(2);
        trace.header.followers[1] = "a,\"b\"".into();
        trace.header.followers[2] = "line\nbreak".into();
        write_csv(&trace, &path).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.contains(",F1,0,"), "{text}");
        assert!(text.contains(",\"a,\"\"b\"\"\",1,"), "{text}");
        assert!(text.contains(",\"line\nbreak\",2,"), "{text}");
        let back = read_csv(&path).unwrap();
        assert_eq!(back.followers, trace.header.followers);
        assert_eq!(back.ticks, trace.ticks);
    }
}
