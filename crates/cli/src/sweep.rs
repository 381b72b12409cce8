//! `ptswarm sweep`: a parameter study over any scenario key.
//!
//! `--set KEY=V1,V2,...` (repeatable) edits the scenario text with `toml_edit` (keys such as
//! `network.delay_ms`, `position.k`, `follower[2].k` or `follower.F3.k`), the cartesian product
//! of all values is validated up front (nothing starts if one variant is refused), then up to
//! `--jobs` child `ptswarm sim` (or `launch`) processes run at once. Each finished run is one row
//! of `sweep.csv` and `sweep.json`; a failed or diverged run is a row that says so. Plots:
//! formation error against each swept key, and a heat map for two keys.
//!
//! Runs write only `summary.json` (`[run] trace = false`) unless `--keep-traces`: the digest and
//! every figure of a row are computed over every tick either way. Ctrl-C stops the children (by
//! PID: each runs in its own process group) and keeps the rows finished so far.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, Stdio};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use serde::Serialize;
use serde_json::Value as Json;
use toml_edit::{DocumentMut, Item, Table, Value};

use ptswarm_scenario::Scenario;

/// Final formation error above which a run counts as having lost the formation (m).
pub const FORMATION_LOST_M: f64 = 0.1;
/// Minimum separation below which a run counts as having lost the collision margin (m).
pub const MARGIN_LOST_M: f64 = 0.5;
/// Final formation error above which (or NaN) a run counts as diverged (m).
pub const DIVERGED_M: f64 = 10.0;

/// How each variant is run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// `ptswarm sim`: one process per run.
    Sim,
    /// `ptswarm launch`: a multi-process swarm per run (`--no-pin` when several run at once).
    Launch,
}

/// Arguments of `ptswarm sweep`.
#[derive(Debug, Clone, Args)]
pub struct SweepArgs {
    /// Scenario file (TOML).
    pub topology: PathBuf,
    /// `KEY=V1,V2,...`: a scenario key and its values (TOML literals; repeatable; the runs are
    /// the cartesian product). E.g. `network.delay_ms=0,10,20`, `follower.F3.k=0.2,0.3`.
    #[arg(long = "set", required = true)]
    pub set: Vec<String>,
    /// Run each variant with `sim` (one process) or `launch` (a swarm of processes).
    #[arg(long, value_enum, default_value_t = Mode::Sim)]
    pub mode: Mode,
    /// Runs at once (default: the number of cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Output directory (sweep.csv, sweep.json, plots, runs/NNNN/).
    #[arg(long)]
    pub out: PathBuf,
    /// Keep every run's trace.bin and trace.csv (default: summaries and digests only).
    #[arg(long)]
    pub keep_traces: bool,
    /// `--transport` of `launch` runs (iceoryx2 or uds).
    #[arg(long)]
    pub transport: Option<String>,
}

/// One swept key and its values.
#[derive(Debug, Clone)]
struct Axis {
    key: String,
    values: Vec<Value>,
}

/// One step of a key path.
#[derive(Debug, Clone, PartialEq)]
enum Seg {
    Key(String),
    Index(usize),
}

fn parse_path(key: &str) -> Result<Vec<Seg>> {
    let mut out = Vec::new();
    for part in key.split('.') {
        let (name, mut rest) = match part.find('[') {
            Some(i) => (&part[..i], &part[i..]),
            None => (part, ""),
        };
        if name.is_empty() {
            bail!("--set {key}: empty key segment");
        }
        out.push(Seg::Key(name.to_string()));
        while let Some(r) = rest.strip_prefix('[') {
            let end = r
                .find(']')
                .with_context(|| format!("--set {key}: missing ']'"))?;
            let i: usize = r[..end]
                .parse()
                .with_context(|| format!("--set {key}: bad index {:?}", &r[..end]))?;
            out.push(Seg::Index(i));
            rest = &r[end + 1..];
        }
        if !rest.is_empty() {
            bail!("--set {key}: unexpected {rest:?} after an index");
        }
    }
    Ok(out)
}

/// Splits `V1,V2,...` at the commas outside brackets, braces and quotes.
fn split_values(s: &str) -> Vec<String> {
    let (mut out, mut cur, mut depth, mut quote) = (Vec::new(), String::new(), 0i32, None);
    for c in s.chars() {
        match (quote, c) {
            (Some(q), _) if c == q => quote = None,
            (Some(_), _) => {}
            (None, '"' | '\'') => quote = Some(c),
            (None, '[' | '{') => depth += 1,
            (None, ']' | '}') => depth -= 1,
            (None, ',') if depth == 0 => {
                out.push(std::mem::take(&mut cur));
                continue;
            }
            _ => {}
        }
        cur.push(c);
    }
    out.push(cur);
    out.into_iter().map(|v| v.trim().to_string()).collect()
}

/// A TOML literal, or a bare word as a string.
fn parse_value(s: &str) -> Value {
    s.parse::<Value>().unwrap_or_else(|_| Value::from(s))
}

fn parse_axis(spec: &str) -> Result<Axis> {
    let (key, values) = spec
        .split_once('=')
        .with_context(|| format!("--set {spec:?}: expected KEY=V1,V2,..."))?;
    let key = key.trim().to_string();
    parse_path(&key)?;
    let values: Vec<Value> = split_values(values)
        .iter()
        .filter(|v| !v.is_empty())
        .map(|v| parse_value(v))
        .collect();
    if values.is_empty() {
        bail!("--set {key}: no values");
    }
    Ok(Axis { key, values })
}

/// `value`, as a float if the key held a float and `value` is an integer (`0` for `0.0`).
fn coerce(old: Option<&Item>, value: &Value) -> Value {
    match (old.and_then(Item::as_value), value) {
        (Some(Value::Float(_)), Value::Integer(i)) => Value::from(*i.value() as f64),
        _ => value.clone(),
    }
}

fn set_in_table(
    t: &mut dyn toml_edit::TableLike,
    path: &[Seg],
    value: &Value,
    key: &str,
) -> Result<()> {
    let Some((Seg::Key(k), rest)) = path.split_first() else {
        bail!("--set {key}: an index where a key was expected");
    };
    if rest.is_empty() {
        let v = coerce(t.get(k), value);
        t.insert(k, Item::Value(v));
        return Ok(());
    }
    if t.get(k).is_none() {
        let mut fresh = Table::new();
        fresh.set_implicit(true);
        t.insert(k, Item::Table(fresh));
    }
    let child = t.get_mut(k).context("just inserted")?;
    set_in_item(child, rest, value, key)
}

fn set_in_item(item: &mut Item, path: &[Seg], value: &Value, key: &str) -> Result<()> {
    if let Some(aot) = item.as_array_of_tables_mut() {
        let (t, rest) = match path.split_first() {
            Some((Seg::Index(i), rest)) => (
                aot.get_mut(*i)
                    .with_context(|| format!("--set {key}: no element [{i}]"))?,
                rest,
            ),
            Some((Seg::Key(name), rest)) => (
                aot.iter_mut()
                    .find(|t| t.get("name").and_then(Item::as_str) == Some(name))
                    .with_context(|| format!("--set {key}: no element named {name:?}"))?,
                rest,
            ),
            None => bail!("--set {key}: cannot replace a whole array of tables"),
        };
        return set_in_table(t, rest, value, key);
    }
    if let Some((Seg::Index(i), rest)) = path.split_first() {
        let arr = item
            .as_array_mut()
            .with_context(|| format!("--set {key}: [{i}] on something that is not an array"))?;
        if !rest.is_empty() || *i >= arr.len() {
            bail!("--set {key}: index [{i}] out of range or not the last step");
        }
        arr.replace(*i, value.clone());
        return Ok(());
    }
    let t = item
        .as_table_like_mut()
        .with_context(|| format!("--set {key}: not a table"))?;
    set_in_table(t, path, value, key)
}

/// `text` with `key` set to `value`.
fn set_key(doc: &mut DocumentMut, key: &str, value: &Value) -> Result<()> {
    let path = parse_path(key)?;
    set_in_table(doc.as_table_mut(), &path, value, key)
}

/// The index tuples of the cartesian product, first axis slowest.
fn product(axes: &[Axis]) -> Vec<Vec<usize>> {
    let mut out = vec![Vec::new()];
    for a in axes {
        out = out
            .into_iter()
            .flat_map(|p| {
                (0..a.values.len()).map(move |i| {
                    let mut q = p.clone();
                    q.push(i);
                    q
                })
            })
            .collect();
    }
    out
}

/// A TOML value as a short string (`10`, `0.5`, `"x"`).
fn show(v: &Value) -> String {
    v.clone().decorated("", "").to_string()
}

fn number(v: &Value) -> Option<f64> {
    match v {
        Value::Integer(i) => Some(*i.value() as f64),
        Value::Float(f) => Some(*f.value()),
        _ => None,
    }
}

/// One run of the sweep.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    /// Run number (`runs/NNNN`).
    pub run: usize,
    /// The swept keys' values (TOML literals), in `--set` order.
    pub set: Vec<(String, String)>,
    /// "ok", "diverged", "failed" or "interrupted".
    pub status: String,
    /// Why it failed (last line of its stderr), if it did.
    pub error: Option<String>,
    /// `trace_digest` of the run.
    pub digest: Option<String>,
    /// max over followers of the final |P - target| (m).
    pub final_error_m: Option<f64>,
    /// max over followers of the RMS |P - target| over the last 10 s (m).
    pub rms_error_last10s_m: Option<f64>,
    /// max over followers of the position settle time (s); `None` if one never settles.
    pub settle_s: Option<f64>,
    /// Followers whose position never settles.
    pub unsettled: usize,
    /// max |U_s| over followers and axes (m/s^2).
    pub max_abs_us: Option<f64>,
    /// max |tau| over followers and axes (N m).
    pub max_abs_tau: Option<f64>,
    /// Minimum distance between two vehicles over the run (m).
    pub min_separation_m: Option<f64>,
    /// A non-finite number appeared.
    pub nan: bool,
    /// Claims that hold / claims checked.
    pub claims_held: Option<String>,
    /// Ids of the claims that do not hold.
    pub claims_failed: Vec<String>,
    /// Final error > [`FORMATION_LOST_M`].
    pub formation_lost: bool,
    /// Minimum separation < [`MARGIN_LOST_M`].
    pub margin_lost: bool,
    /// Wall time of the run (s).
    pub wall_s: f64,
}

impl Row {
    fn empty(run: usize, set: Vec<(String, String)>) -> Self {
        Row {
            run,
            set,
            status: String::new(),
            error: None,
            digest: None,
            final_error_m: None,
            rms_error_last10s_m: None,
            settle_s: None,
            unsettled: 0,
            max_abs_us: None,
            max_abs_tau: None,
            min_separation_m: None,
            nan: false,
            claims_held: None,
            claims_failed: Vec::new(),
            formation_lost: false,
            margin_lost: false,
            wall_s: 0.0,
        }
    }
}

fn max_opt(a: Option<f64>, b: f64) -> Option<f64> {
    Some(a.map_or(b, |a| {
        if b.is_nan() || a.is_nan() {
            f64::NAN
        } else {
            a.max(b)
        }
    }))
}

/// Fills `row` from a run's `summary.json`.
fn fill_from_summary(row: &mut Row, s: &Json) {
    row.digest = s["trace_digest"].as_str().map(str::to_string);
    row.nan = s["nan"].as_bool().unwrap_or(false);
    row.min_separation_m = s["min_separation_m"].as_f64();
    let followers: Vec<&Json> = match &s["followers"] {
        Json::Object(m) => m.values().collect(),
        Json::Array(a) => a.iter().collect(),
        _ => Vec::new(),
    };
    let mut settle = Some(0.0f64);
    for f in &followers {
        // JSON has no NaN: a non-finite final error is written as null.
        let fe = f["final_position_error_m"].as_f64().unwrap_or(f64::NAN);
        row.final_error_m = max_opt(row.final_error_m, fe);
        if let Some(r) = f["rms_position_error_last10s_m"].as_f64() {
            row.rms_error_last10s_m = max_opt(row.rms_error_last10s_m, r);
        }
        match f["position_settle_s"].as_f64() {
            Some(t) => settle = settle.map(|s| s.max(t)),
            None => {
                row.unsettled += 1;
                settle = None;
            }
        }
        for (key, out) in [
            ("max_abs_us", &mut row.max_abs_us),
            ("max_abs_tau", &mut row.max_abs_tau),
        ] {
            if let Some(a) = f[key].as_array() {
                for x in a {
                    *out = max_opt(*out, x.as_f64().unwrap_or(f64::NAN));
                }
            }
        }
    }
    row.settle_s = settle.filter(|_| !followers.is_empty());
    if let Some(claims) = s["claims"].as_array() {
        let held = claims.iter().filter(|c| c["holds"].as_bool() == Some(true));
        row.claims_held = Some(format!("{}/{}", held.count(), claims.len()));
        row.claims_failed = claims
            .iter()
            .filter(|c| c["holds"].as_bool() != Some(true))
            .filter_map(|c| c["id"].as_str().map(str::to_string))
            .collect();
    }
    let fe = row.final_error_m.unwrap_or(f64::NAN);
    row.formation_lost = fe.is_nan() || fe > FORMATION_LOST_M;
    row.margin_lost = row.min_separation_m.is_some_and(|d| d < MARGIN_LOST_M);
    row.status = if row.nan || fe.is_nan() || fe > DIVERGED_M {
        "diverged".into()
    } else {
        "ok".into()
    };
}

/// A run in progress.
struct Running {
    row: Row,
    child: Child,
    dir: PathBuf,
    started: Instant,
}

fn last_line(path: &Path) -> Option<String> {
    let text = std::fs::read_to_string(path).ok()?;
    text.lines()
        .rev()
        .find(|l| !l.trim().is_empty())
        .map(|l| l.trim().to_string())
}

fn finish_run(mut r: Running, status: std::process::ExitStatus) -> Row {
    r.row.wall_s = r.started.elapsed().as_secs_f64();
    let summary = std::fs::read_to_string(r.dir.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<Json>(&t).ok());
    match summary {
        Some(s) if status.success() => fill_from_summary(&mut r.row, &s),
        _ => {
            r.row.status = "failed".into();
            r.row.error = Some(
                last_line(&r.dir.join("stderr.txt"))
                    .unwrap_or_else(|| format!("exited with {status} without a summary.json")),
            );
        }
    }
    r.row
}

/// Writes sweep.csv.
fn write_csv(path: &Path, axes: &[Axis], rows: &[Row]) -> Result<()> {
    let mut w =
        csv::Writer::from_path(path).with_context(|| format!("create {}", path.display()))?;
    let mut header: Vec<String> = vec!["run".into()];
    header.extend(axes.iter().map(|a| a.key.clone()));
    header.extend(
        [
            "status",
            "final_error_m",
            "rms_error_last10s_m",
            "settle_s",
            "unsettled",
            "max_abs_us",
            "max_abs_tau",
            "min_separation_m",
            "nan",
            "claims_held",
            "claims_failed",
            "formation_lost",
            "margin_lost",
            "wall_s",
            "digest",
            "error",
        ]
        .map(String::from),
    );
    w.write_record(&header)?;
    let f = |x: Option<f64>| x.map_or(String::new(), |x| format!("{x}"));
    for r in rows {
        let mut rec: Vec<String> = vec![r.run.to_string()];
        rec.extend(r.set.iter().map(|(_, v)| v.clone()));
        rec.extend([
            r.status.clone(),
            f(r.final_error_m),
            f(r.rms_error_last10s_m),
            f(r.settle_s),
            r.unsettled.to_string(),
            f(r.max_abs_us),
            f(r.max_abs_tau),
            f(r.min_separation_m),
            r.nan.to_string(),
            r.claims_held.clone().unwrap_or_default(),
            r.claims_failed.join(" "),
            r.formation_lost.to_string(),
            r.margin_lost.to_string(),
            format!("{:.3}", r.wall_s),
            r.digest.clone().unwrap_or_default(),
            r.error.clone().unwrap_or_default(),
        ]);
        w.write_record(&rec)?;
    }
    w.flush()?;
    Ok(())
}

/// Entry point of `ptswarm sweep`.
pub fn sweep(args: SweepArgs) -> ExitCode {
    match run(&args) {
        Ok(code) => code,
        Err(e) => {
            esay!("error: sweep: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn run(args: &SweepArgs) -> Result<ExitCode> {
    let text = std::fs::read_to_string(&args.topology)
        .with_context(|| format!("read {}", args.topology.display()))?;
    if let Err(e) = Scenario::from_toml_str(&text, &args.topology) {
        esay!("error: {e}");
        return Ok(ExitCode::from(2));
    }
    let axes: Vec<Axis> = args
        .set
        .iter()
        .map(|s| parse_axis(s))
        .collect::<Result<_>>()?;
    let combos = product(&axes);
    // Build and validate every variant before starting anything.
    std::fs::create_dir_all(args.out.join("runs"))
        .with_context(|| format!("create {}", args.out.display()))?;
    let mut variants: Vec<(PathBuf, Row)> = Vec::with_capacity(combos.len());
    for (n, combo) in combos.iter().enumerate() {
        let mut doc: DocumentMut = text
            .parse()
            .with_context(|| format!("parse {}", args.topology.display()))?;
        let mut set = Vec::new();
        for (a, &i) in axes.iter().zip(combo) {
            set_key(&mut doc, &a.key, &a.values[i])?;
            set.push((a.key.clone(), show(&a.values[i])));
        }
        if !args.keep_traces {
            set_key(&mut doc, "run.trace", &Value::from(false))?;
        }
        let variant = doc.to_string();
        let label = set
            .iter()
            .map(|(k, v)| format!("{k}={v}"))
            .collect::<Vec<_>>()
            .join(" ");
        let dir = args.out.join("runs").join(format!("{n:04}"));
        let file = dir.join("scenario.toml");
        if let Err(e) = Scenario::from_toml_str(&variant, &file) {
            esay!("error: variant {n} ({label}) is refused: {e}");
            return Ok(ExitCode::from(2));
        }
        std::fs::create_dir_all(&dir).with_context(|| format!("create {}", dir.display()))?;
        std::fs::write(&file, &variant).with_context(|| format!("write {}", file.display()))?;
        variants.push((dir, Row::empty(n, set)));
    }
    let jobs = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    esay!(
        "sweep: {} runs ({}), {jobs} at a time, mode {:?}; results in {}",
        variants.len(),
        axes.iter()
            .map(|a| format!("{} x{}", a.key, a.values.len()))
            .collect::<Vec<_>>()
            .join(", "),
        args.mode,
        args.out.display()
    );
    let exe = std::env::current_exe().context("find the ptswarm executable")?;
    let shutdown = crate::shutdown_flag();
    let pb = crate::progress_bar(variants.len() as u64);
    pb.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} runs ({msg})",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let started = Instant::now();
    let mut queue = variants.into_iter();
    let mut running: Vec<Running> = Vec::new();
    let mut rows: Vec<Row> = Vec::new();
    let mut interrupted = false;
    loop {
        if shutdown.load(Ordering::Relaxed) && !interrupted {
            interrupted = true;
            pb.println("sweep: interrupted; stopping the runs in progress");
            for r in &running {
                // SAFETY: kill(2) on the PID of a child this process spawned and has not reaped.
                unsafe {
                    libc::kill(r.child.id() as i32, libc::SIGTERM);
                }
            }
        }
        while !interrupted && running.len() < jobs {
            let Some((dir, row)) = queue.next() else {
                break;
            };
            let mut cmd = Command::new(&exe);
            match args.mode {
                Mode::Sim => cmd.arg("sim"),
                Mode::Launch => cmd.arg("launch"),
            };
            cmd.arg(dir.join("scenario.toml"))
                .arg("--out")
                .arg(&dir)
                .arg("--no-report");
            if let (Mode::Launch, Some(t)) = (args.mode, &args.transport) {
                cmd.arg("--transport").arg(t);
            }
            // Swarms side by side: each pinned round robin from the first CPU would pile onto
            // the same CPUs and leave the others idle.
            if args.mode == Mode::Launch && jobs > 1 {
                cmd.arg("--no-pin");
            }
            let stdout = std::fs::File::create(dir.join("stdout.txt"))?;
            let stderr = std::fs::File::create(dir.join("stderr.txt"))?;
            // Own process group: a Ctrl-C at the terminal reaches the sweep only, which stops
            // its children itself.
            std::os::unix::process::CommandExt::process_group(&mut cmd, 0);
            let child = cmd
                .stdin(Stdio::null())
                .stdout(stdout)
                .stderr(stderr)
                .spawn()
                .with_context(|| format!("spawn {}", exe.display()))?;
            running.push(Running {
                row,
                child,
                dir,
                started: Instant::now(),
            });
        }
        if running.is_empty() {
            break;
        }
        let mut i = 0;
        while i < running.len() {
            match running[i].child.try_wait() {
                Ok(Some(status)) => {
                    let r = running.swap_remove(i);
                    let mut row = finish_run(r, status);
                    if interrupted && row.status == "failed" {
                        row.status = "interrupted".into();
                    }
                    pb.inc(1);
                    if pb.is_hidden() {
                        esay!(
                            "sweep: run {} {} {}: final error {}",
                            row.run,
                            row.set
                                .iter()
                                .map(|(k, v)| format!("{k}={v}"))
                                .collect::<Vec<_>>()
                                .join(" "),
                            row.status,
                            row.final_error_m
                                .map_or("-".into(), |e| format!("{e:.4} m"))
                        );
                    }
                    rows.push(row);
                }
                Ok(None) => i += 1,
                Err(e) => bail!("wait for a run: {e}"),
            }
        }
        pb.set_message(format!("{} running", running.len()));
        std::thread::sleep(Duration::from_millis(20));
    }
    pb.finish_and_clear();
    rows.sort_by_key(|r| r.run);
    let wall = started.elapsed().as_secs_f64();
    write_csv(&args.out.join("sweep.csv"), &axes, &rows)?;
    let json = serde_json::json!({
        "scenario": args.topology.display().to_string(),
        "mode": args.mode,
        "jobs": jobs,
        "keep_traces": args.keep_traces,
        "keys": axes.iter().map(|a| serde_json::json!({
            "key": a.key,
            "values": a.values.iter().map(show).collect::<Vec<_>>(),
        })).collect::<Vec<_>>(),
        "runs_planned": combos.len(),
        "complete": !interrupted,
        "wall_time_s": wall,
        "thresholds": {
            "formation_lost_final_error_m": FORMATION_LOST_M,
            "margin_lost_min_separation_m": MARGIN_LOST_M,
            "diverged_final_error_m": DIVERGED_M,
        },
        "rows": rows,
    });
    let path = args.out.join("sweep.json");
    let mut f =
        std::fs::File::create(&path).with_context(|| format!("create {}", path.display()))?;
    writeln!(f, "{}", serde_json::to_string_pretty(&json)?)?;
    let plots = match plots::write_plots(&args.out, &axes, &rows, &args.topology) {
        Ok(p) => p,
        Err(e) => {
            esay!("warning: sweep plots not written: {e:#}");
            Vec::new()
        }
    };
    put!("{}", table(&axes, &rows));
    say!(
        "sweep: {} of {} runs in {wall:.1} s wall with {jobs} jobs ({} ok, {} diverged, {} failed{}); {} plots; see {}",
        rows.len(),
        combos.len(),
        rows.iter().filter(|r| r.status == "ok").count(),
        rows.iter().filter(|r| r.status == "diverged").count(),
        rows.iter().filter(|r| r.status == "failed").count(),
        if interrupted { ", interrupted" } else { "" },
        plots.len(),
        args.out.join("sweep.csv").display()
    );
    Ok(if interrupted {
        ExitCode::from(130)
    } else {
        ExitCode::SUCCESS
    })
}

/// A text table of the rows (markdown).
fn table(axes: &[Axis], rows: &[Row]) -> String {
    let mut s = String::new();
    let keys: Vec<&str> = axes.iter().map(|a| a.key.as_str()).collect();
    s += &format!(
        "| {} | status | final err (m) | RMS last 10 s (m) | settle (s) | max abs U_s | max abs tau | min sep (m) | claims |\n",
        keys.join(" | ")
    );
    s += &format!("|{}\n", "---|".repeat(keys.len() + 8));
    let f = |x: Option<f64>, p: usize| {
        x.map_or("-".to_string(), |x| {
            if x.abs() >= 1e6 {
                format!("{x:.1e}")
            } else {
                format!("{x:.p$}")
            }
        })
    };
    for r in rows {
        let vals: Vec<&str> = r.set.iter().map(|(_, v)| v.as_str()).collect();
        let mut status = r.status.clone();
        if r.formation_lost && r.status == "ok" {
            status += ", formation lost";
        }
        if r.margin_lost {
            status += ", margin lost";
        }
        s += &format!(
            "| {} | {status} | {} | {} | {} | {} | {} | {} | {} |\n",
            vals.join(" | "),
            f(r.final_error_m, 4),
            f(r.rms_error_last10s_m, 4),
            if r.unsettled > 0 {
                "never".to_string()
            } else {
                f(r.settle_s, 2)
            },
            f(r.max_abs_us, 2),
            f(r.max_abs_tau, 3),
            f(r.min_separation_m, 3),
            r.claims_held.clone().unwrap_or("-".into()),
        );
    }
    s
}

mod plots {
    //! Formation error against each swept key; a heat map for two keys.

    use std::path::{Path, PathBuf};

    use anyhow::{Context, Result};
    use plotters::prelude::*;

    use super::{number, Axis, Row, FORMATION_LOST_M};
    use ptswarm_report::{register_font, FONT_FAMILY};

    fn safe(key: &str) -> String {
        key.chars()
            .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
            .collect()
    }

    /// The x position of value `i` of an axis: its number if every value is one, else `i`.
    fn xs(a: &Axis) -> Vec<f64> {
        let nums: Vec<Option<f64>> = a.values.iter().map(number).collect();
        if nums.iter().all(Option::is_some) {
            nums.into_iter().flatten().collect()
        } else {
            (0..a.values.len()).map(|i| i as f64).collect()
        }
    }

    fn value_index(a: &Axis, row: &Row, k: usize) -> usize {
        let v = &row.set[k].1;
        a.values
            .iter()
            .position(|x| &super::show(x) == v)
            .unwrap_or(0)
    }

    /// Writes the plots into `out`; returns their paths.
    pub(super) fn write_plots(
        out: &Path,
        axes: &[Axis],
        rows: &[Row],
        scenario: &Path,
    ) -> Result<Vec<PathBuf>> {
        register_font(None);
        let name = scenario
            .file_stem()
            .map_or("scenario".into(), |s| s.to_string_lossy().to_string());
        let swept: Vec<usize> = (0..axes.len())
            .filter(|&k| axes[k].values.len() > 1)
            .collect();
        // The keys set to one value, named in the title.
        let fixed: Vec<String> = axes
            .iter()
            .filter(|a| a.values.len() == 1)
            .map(|a| format!("{}={}", a.key, super::show(&a.values[0])))
            .collect();
        let name = if fixed.is_empty() {
            name
        } else {
            format!("{name} ({})", fixed.join(", "))
        };
        let mut files = Vec::new();
        for &k in &swept {
            let path = out.join(format!("error_vs_{}.png", safe(&axes[k].key)));
            error_vs(&path, axes, rows, k, &swept, &name)
                .with_context(|| format!("plot {}", path.display()))?;
            files.push(path);
        }
        if swept.len() == 2 {
            let (a, b) = (swept[0], swept[1]);
            let path = out.join(format!(
                "heatmap_{}_{}.png",
                safe(&axes[a].key),
                safe(&axes[b].key)
            ));
            heatmap(&path, axes, rows, a, b, &name)
                .with_context(|| format!("plot {}", path.display()))?;
            files.push(path);
        }
        Ok(files)
    }

    const FLOOR: f64 = 1e-4;
    const CEIL: f64 = 1e2;

    fn error_vs(
        path: &Path,
        axes: &[Axis],
        rows: &[Row],
        k: usize,
        swept: &[usize],
        name: &str,
    ) -> Result<()> {
        let a = &axes[k];
        let x = xs(a);
        let (x0, x1) = x
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
                (l.min(*v), h.max(*v))
            });
        let pad = ((x1 - x0) * 0.05).max(1e-9);
        let root = BitMapBackend::new(path, (800, 500)).into_drawing_area();
        root.fill(&WHITE)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!("{name}: final error vs {}", a.key),
                (FONT_FAMILY, 14),
            )
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d((x0 - pad)..(x1 + pad), (FLOOR..CEIL).log_scale())?;
        chart
            .configure_mesh()
            .x_desc(a.key.as_str())
            .y_desc("max final |P - target| (m)")
            .label_style((FONT_FAMILY, 12))
            .draw()?;
        chart.draw_series(LineSeries::new(
            [(x0 - pad, FORMATION_LOST_M), (x1 + pad, FORMATION_LOST_M)],
            BLACK.mix(0.4),
        ))?;
        // One series per combination of the other swept keys.
        let others: Vec<usize> = swept.iter().copied().filter(|&j| j != k).collect();
        // (values of the other keys, points (x, y, bad)).
        type Group = (Vec<String>, Vec<(f64, f64, bool)>);
        let mut groups: Vec<Group> = Vec::new();
        for r in rows {
            let key: Vec<String> = others.iter().map(|&j| r.set[j].1.clone()).collect();
            let xi = x[value_index(a, r, k)];
            let bad = r.status != "ok";
            let y = r
                .final_error_m
                .filter(|e| e.is_finite() && !bad)
                .unwrap_or(CEIL)
                .clamp(FLOOR, CEIL);
            match groups.iter_mut().find(|(g, _)| *g == key) {
                Some((_, pts)) => pts.push((xi, y, bad)),
                None => groups.push((key, vec![(xi, y, bad)])),
            }
        }
        for (n, (key, mut pts)) in groups.into_iter().enumerate() {
            pts.sort_by(|p, q| p.0.total_cmp(&q.0));
            let color = Palette99::pick(n).to_rgba();
            let label = if others.is_empty() {
                "final error".to_string()
            } else {
                others
                    .iter()
                    .zip(&key)
                    .map(|(&j, v)| format!("{}={v}", axes[j].key))
                    .collect::<Vec<_>>()
                    .join(", ")
            };
            chart
                .draw_series(LineSeries::new(
                    pts.iter().map(|p| (p.0, p.1)),
                    color.stroke_width(2),
                ))?
                .label(label)
                .legend(move |(x, y)| {
                    PathElement::new([(x, y), (x + 16, y)], color.stroke_width(2))
                });
            chart.draw_series(pts.iter().map(|p| {
                if p.2 {
                    Cross::new((p.0, p.1), 6, RED.stroke_width(2)).into_dyn()
                } else {
                    Circle::new((p.0, p.1), 3, color.filled()).into_dyn()
                }
            }))?;
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font((FONT_FAMILY, 12))
            .position(SeriesLabelPosition::UpperLeft)
            .draw()?;
        root.present()?;
        Ok(())
    }

    /// Green below [`FORMATION_LOST_M`] (lighter towards the threshold), then yellow to red
    /// up to 10 m, on log10 of the error.
    fn color_of(e: f64) -> RGBColor {
        let lerp = |a: (f64, f64, f64), b: (f64, f64, f64), t: f64| {
            let t = t.clamp(0.0, 1.0);
            RGBColor(
                (a.0 + (b.0 - a.0) * t) as u8,
                (a.1 + (b.1 - a.1) * t) as u8,
                (a.2 + (b.2 - a.2) * t) as u8,
            )
        };
        let l = e.max(FLOOR).log10();
        let th = FORMATION_LOST_M.log10();
        if e < FORMATION_LOST_M {
            lerp(
                (60.0, 170.0, 90.0),
                (190.0, 230.0, 140.0),
                (l + 3.0) / (th + 3.0),
            )
        } else {
            lerp(
                (250.0, 210.0, 70.0),
                (220.0, 50.0, 40.0),
                (l - th) / (1.0 - th),
            )
        }
    }

    fn heatmap(
        path: &Path,
        axes: &[Axis],
        rows: &[Row],
        a: usize,
        b: usize,
        name: &str,
    ) -> Result<()> {
        let (na, nb) = (axes[a].values.len(), axes[b].values.len());
        let root = BitMapBackend::new(path, (820, 650)).into_drawing_area();
        root.fill(&WHITE)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!("{name}: max final formation error (m)"),
                (FONT_FAMILY, 14),
            )
            .margin(12)
            .margin_bottom(40)
            .x_label_area_size(50)
            .y_label_area_size(70)
            .build_cartesian_2d(0f64..na as f64, 0f64..nb as f64)?;
        let la: Vec<String> = axes[a].values.iter().map(super::show).collect();
        let lb: Vec<String> = axes[b].values.iter().map(super::show).collect();
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(axes[a].key.as_str())
            .y_desc(axes[b].key.as_str())
            .x_labels(na * 2 + 1)
            .y_labels(nb * 2 + 1)
            .x_label_formatter(&|x| {
                let i = x.floor() as usize;
                if (x - x.floor() - 0.5).abs() < 1e-6 && i < la.len() {
                    la[i].clone()
                } else {
                    String::new()
                }
            })
            .y_label_formatter(&|y| {
                let i = y.floor() as usize;
                if (y - y.floor() - 0.5).abs() < 1e-6 && i < lb.len() {
                    lb[i].clone()
                } else {
                    String::new()
                }
            })
            .label_style((FONT_FAMILY, 13))
            .draw()?;
        for r in rows {
            let (i, j) = (value_index(&axes[a], r, a), value_index(&axes[b], r, b));
            let (i, j) = (i as f64, j as f64);
            let (fill, text) = match (r.status.as_str(), r.final_error_m) {
                ("ok", Some(e)) => (color_of(e), format!("{e:.3}")),
                ("diverged", _) => (RGBColor(120, 0, 0), "diverged".to_string()),
                (s, _) => (RGBColor(160, 160, 160), s.to_string()),
            };
            chart.draw_series([Rectangle::new(
                [(i + 0.02, j + 0.02), (i + 0.98, j + 0.98)],
                fill.filled(),
            )])?;
            let mut label = text;
            if r.margin_lost {
                label += " !sep";
            }
            let ink = if r.status == "ok" { BLACK } else { WHITE };
            chart.draw_series([Text::new(
                label,
                (i + 0.12, j + 0.55),
                (FONT_FAMILY, 14).into_font().color(&ink),
            )])?;
        }
        root.draw(&Text::new(
            format!(
                "green: < {FORMATION_LOST_M} m (formation kept); yellow to red: 0.1 to 10 m (log); \"!sep\": min separation < {} m",
                super::MARGIN_LOST_M
            ),
            (20, 628),
            (FONT_FAMILY, 12).into_font(),
        ))?;
        root.present()?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SCENARIO: &str = "[scenario]\nname = \"t\" # comment kept\n\n[position]\nk = 0.3\n\n[[follower]]\nname = \"F1\"\nk = 0.2\np0 = [0.0, 1.0, 2.0]\n\n[[follower]]\nname = \"F2\"\n";

    fn edited(key: &str, value: &str) -> String {
        let mut doc: DocumentMut = SCENARIO.parse().unwrap();
        set_key(&mut doc, key, &parse_value(value)).unwrap();
        doc.to_string()
    }

    #[test]
    fn set_key_edits_tables_arrays_and_named_followers_works() {
        let s = edited("position.k", "0.25");
        assert!(
            s.contains("k = 0.25") && s.contains("# comment kept"),
            "{s}"
        );
        // An integer for a float key stays a float.
        assert!(edited("position.k", "1").contains("k = 1.0"));
        let s = edited("network.delay_ms", "20");
        assert!(s.contains("[network]\ndelay_ms = 20"), "{s}");
        let s = edited("follower.F2.k", "0.1");
        let f2 = &s[s.find("name = \"F2\"").unwrap()..];
        assert!(f2.contains("k = 0.1"), "{s}");
        let s = edited("follower[0].p0[1]", "5.0");
        assert!(s.contains("p0 = [0.0, 5.0, 2.0]"), "{s}");
        let s = edited(
            "network.jitter",
            "{ dist = \"uniform\", min_ms = 0, max_ms = 2 }",
        );
        assert!(s.contains("jitter = { dist = \"uniform\""), "{s}");
        let mut doc: DocumentMut = SCENARIO.parse().unwrap();
        assert!(set_key(&mut doc, "follower.F9.k", &parse_value("1")).is_err());
        assert!(set_key(&mut doc, "follower[5].k", &parse_value("1")).is_err());
    }

    #[test]
    fn values_split_outside_brackets_works() {
        assert_eq!(split_values("0, 0.1,0.5"), ["0", "0.1", "0.5"]);
        assert_eq!(
            split_values("[1, 2], \"a,b\", {x = 1, y = 2}"),
            ["[1, 2]", "\"a,b\"", "{x = 1, y = 2}"]
        );
        let a = parse_axis("network.loss=0,0.1").unwrap();
        assert_eq!(a.key, "network.loss");
        assert_eq!(a.values.len(), 2);
        assert!(parse_axis("network.loss").is_err());
        assert_eq!(show(&parse_value("uniform")), "\"uniform\"");
    }

    #[test]
    fn product_is_cartesian_first_key_slowest_works() {
        let axes = vec![parse_axis("a=1,2").unwrap(), parse_axis("b=1,2,3").unwrap()];
        let p = product(&axes);
        assert_eq!(p.len(), 6);
        assert_eq!(p[0], [0, 0]);
        assert_eq!(p[1], [0, 1]);
        assert_eq!(p[5], [1, 2]);
    }

    #[test]
    fn summary_rows_classify_runs_works() {
        let s = serde_json::json!({
            "trace_digest": "ab",
            "nan": false,
            "min_separation_m": 0.4,
            "followers": {
                "F1": {"final_position_error_m": 0.05, "rms_position_error_last10s_m": 0.04,
                       "position_settle_s": 3.0, "max_abs_us": [1.0, -2.0, 0.5], "max_abs_tau": [0.1, 0.2, 0.3]},
                "F2": {"final_position_error_m": 0.2, "rms_position_error_last10s_m": 0.1,
                       "position_settle_s": null, "max_abs_us": [1.0, 4.0, 0.5], "max_abs_tau": [0.1, 0.2, 0.3]}
            },
            "claims": [{"id": "C1", "holds": true}, {"id": "C2", "holds": false}]
        });
        let mut row = Row::empty(0, vec![]);
        fill_from_summary(&mut row, &s);
        assert_eq!(row.status, "ok");
        assert_eq!(row.final_error_m, Some(0.2));
        assert_eq!(row.settle_s, None);
        assert_eq!(row.unsettled, 1);
        assert_eq!(row.max_abs_us, Some(4.0));
        assert!(row.formation_lost && row.margin_lost);
        assert_eq!(row.claims_held.as_deref(), Some("1/2"));
        assert_eq!(row.claims_failed, ["C2"]);
        let mut s = s;
        s["followers"]["F2"]["final_position_error_m"] = Json::Null;
        let mut row = Row::empty(0, vec![]);
        fill_from_summary(&mut row, &s);
        assert_eq!(row.status, "diverged");
    }
}
