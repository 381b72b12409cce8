//! Fixtures of the end-to-end tests: unique run ids, temporary run directories removed on
//! drop, the `ptswarm` binary, and a lock that runs multi-process tests one at a time.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::{Mutex, MutexGuard};
use std::time::{Duration, Instant};

static SERIAL: Mutex<()> = Mutex::new(());
static COUNTER: AtomicU32 = AtomicU32::new(0);

/// Runs multi-process tests one at a time (they would starve each other on 2 cores).
pub fn serial() -> MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

/// A run id no other test (or test run) uses.
pub fn unique_run_id(prefix: &str) -> String {
    let n = COUNTER.fetch_add(1, Ordering::SeqCst);
    let ns = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64;
    format!("{prefix}-{}-{n}-{:x}", std::process::id(), ns & 0xffffff)
}

/// A temporary directory, removed when dropped (kept when `PTSWARM_KEEP_TEST_RUNS` is set).
pub struct RunDir(pub PathBuf);

impl RunDir {
    /// A fresh directory under the system temp dir.
    pub fn new(prefix: &str) -> Self {
        let p = std::env::temp_dir().join(unique_run_id(prefix));
        std::fs::create_dir_all(&p).unwrap();
        RunDir(p)
    }

    /// Path inside the directory.
    pub fn join(&self, p: &str) -> PathBuf {
        self.0.join(p)
    }
}

impl Drop for RunDir {
    fn drop(&mut self) {
        if std::env::var_os("PTSWARM_KEEP_TEST_RUNS").is_none() {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// The repository root.
pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A topology file of the library.
pub fn topology(name: &str) -> PathBuf {
    repo().join("topologies").join(name)
}

/// A `ptswarm` command.
pub fn ptswarm() -> Command {
    Command::new(env!("CARGO_BIN_EXE_ptswarm"))
}

/// Reads a run's `summary.json`.
pub fn summary(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("summary.json"))
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    serde_json::from_str(&text).unwrap()
}

/// The trace digest of `ptswarm sim` of `topo`, for `duration` simulated seconds when given
/// (the reference every multi-process run's digest is compared with).
pub fn sim_digest(topo: &Path, duration: Option<&str>) -> String {
    let dir = RunDir::new("sim");
    let mut cmd = ptswarm();
    cmd.arg("sim")
        .arg(topo)
        .arg("--out")
        .arg(&dir.0)
        .arg("--no-report");
    if let Some(d) = duration {
        cmd.args(["--duration", d]);
    }
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "sim failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    summary(&dir.0)["trace_digest"]
        .as_str()
        .unwrap()
        .to_string()
}

/// Asserts run `run_id` left nothing on any process backend ([`leftovers`]).
pub fn assert_clean(run_id: &str) {
    let left = leftovers(run_id);
    assert!(left.is_empty(), "run {run_id} left {left:?}");
}

/// Writes a copy of a library topology with `edits` applied (TOML text replacements).
pub fn edited_topology(dir: &RunDir, name: &str, edits: &[(&str, &str)]) -> PathBuf {
    let mut text = std::fs::read_to_string(topology(name)).unwrap();
    for (from, to) in edits {
        assert!(text.contains(from), "{name} has no {from:?}");
        text = text.replacen(from, to, 1);
    }
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// What run `run_id` still holds on any process backend (iceoryx2 nodes and services, Unix
/// socket files), each prefixed by its backend.
pub fn leftovers(run_id: &str) -> Vec<String> {
    ptswarm_transports::TransportKind::PROCESS_BACKENDS
        .into_iter()
        .flat_map(|kind| {
            ptswarm_transports::run_resources(kind, run_id)
                .expect("list run resources")
                .into_iter()
                .map(move |r| format!("{kind}: {r}"))
        })
        .collect()
}

/// A fixture binary of another workspace package (e.g. `rogue_publisher` of
/// `ptswarm-transport-iceoryx2`), next to this test's executable in `target/<profile>/`.
/// `cargo test --workspace` builds it; a filtered run needs
/// `cargo build -p ptswarm-transport-iceoryx2 --bins` first.
pub fn fixture(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("test executable");
    let dir = exe
        .parent()
        .and_then(|deps| deps.parent())
        .expect("target/<profile>/deps");
    let path = dir.join(name);
    assert!(
        path.exists(),
        "fixture {} missing: run `cargo build -p ptswarm-transport-iceoryx2 --bins` first",
        path.display()
    );
    path
}

/// The processes a launcher started, by their `--id` (followers) or subcommand.
pub fn children_of(pid: u32) -> Vec<(u32, String)> {
    let list =
        std::fs::read_to_string(format!("/proc/{pid}/task/{pid}/children")).unwrap_or_default();
    list.split_whitespace()
        .filter_map(|p| p.parse::<u32>().ok())
        .map(|p| {
            let cmd = std::fs::read(format!("/proc/{p}/cmdline")).unwrap_or_default();
            let args: Vec<String> = cmd
                .split(|b| *b == 0)
                .map(|a| String::from_utf8_lossy(a).into_owned())
                .collect();
            let id = args
                .iter()
                .position(|a| a == "--id")
                .and_then(|i| args.get(i + 1).cloned())
                .or_else(|| args.get(1).cloned())
                .unwrap_or_default();
            (p, id)
        })
        .collect()
}

/// Waits up to `limit` for `child` (started by the test) to exit: `true` if it did; else
/// SIGKILLs it by PID, reaps it and returns `false`.
pub fn exits_within(child: &mut Child, limit: Duration) -> bool {
    let give_up = Instant::now() + limit;
    while child.try_wait().unwrap().is_none() {
        if Instant::now() >= give_up {
            let _ = child.kill();
            let _ = child.wait();
            return false;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    true
}
