//! (f) Several hosts (issue 11): two test hosts on this machine (`scripts/lib/testhosts.sh`:
//! a network namespace each, joined by a veth bridge, with private `/dev/shm` and
//! `/tmp/iceoryx2`, so the only way between them is TCP), and on them
//!
//! * the raw round trip between the hosts over plain TCP ([`crate::tcp`]) and over Zenoh (the
//!   Zenoh backend's own session and publishers: `ptswarm ping-pong-server --transport zenoh`
//!   on host `b`, the client on host `a`);
//! * the lock-step round of the paper scenario with 0, 2 and 4 followers on host `b` (one
//!   `ptswarm launch --host` per host: iceoryx2 inside a host, Zenoh between hosts), and the
//!   paper scenario paced at [`PACED_RATE_HZ`] with [`PACED_REMOTE`] followers on host `b`
//!   (round, deadline misses);
//! * a tree of [`crate::Sizes::multihost_64_n`] followers split over the two hosts (the
//!   subtree under F2, half of the followers, on `b`: one follower edge, F1 → F2, crosses
//!   hosts, besides the plant's edges to every follower on `b`), with its ticks/s;
//!
//! next to the rows that need no test hosts, measured in the same run: the paper scenario on
//! one host over iceoryx2 and with every edge over Zenoh (`--transport zenoh`), and the tree
//! on one host over iceoryx2. Every run's trace digest is compared with the one-host iceoryx2
//! run of the same scenario. When test hosts cannot be made here (not root, no network
//! namespaces: `testhosts.sh up` exits 3) the rows over two hosts are skipped and the reason
//! is recorded (`multihost.skipped` in bench.json); the one-host rows still run. A row whose
//! run fails is recorded in `multihost.failed` (with its log) and the part goes on.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;

use crate::report::{MultihostRun, PingPongFigures};
use crate::runs::Ctx;
use crate::{BenchError, BenchOptions, BenchReport, Progress, DEFAULT_WAIT};

/// The two test hosts, in `testhosts.sh up` order: `a` runs the plant and the leader.
pub const HOSTS: [&str; 2] = ["a", "b"];

/// Followers on host `b` in the paper rows (the last ones in file order: F3, F4 with 2).
pub const REMOTE_PAPER: [usize; 3] = [0, 2, 4];

/// The first TCP port of each host's roles in the generated scenarios (each role of a host
/// takes the next one).
pub const SCENARIO_PORT: u16 = 7447;

/// The port of the raw round trips (Zenoh; plain TCP uses the next one).
pub const RTT_PORT: u16 = 7600;

/// The address `testhosts.sh up` gives the `i`-th host (from 0): `10.77.0.<i + 1>`.
pub fn host_address(i: usize) -> String {
    format!("10.77.0.{}", i + 1)
}

/// Test hosts `<name>-<host>` brought up by `scripts/lib/testhosts.sh`; removed (every
/// namespace, veth, mount, and any process still inside) when dropped.
#[derive(Debug)]
pub struct TestHosts {
    script: PathBuf,
    name: String,
}

/// Why test hosts could not be brought up.
#[derive(Debug)]
pub enum UpError {
    /// They cannot be made on this machine (exit 3: not root, no namespaces, tools missing).
    Cannot(String),
    /// The script failed otherwise (a bug or a broken machine).
    Failed(String),
}

impl TestHosts {
    /// Brings up `hosts` named `<name>-<host>` with `script` (`testhosts.sh`).
    pub fn up(script: &Path, name: &str, hosts: &[&str]) -> Result<Self, UpError> {
        let sut = TestHosts {
            script: script.to_path_buf(),
            name: name.to_string(),
        };
        let out = Command::new(script)
            .arg("up")
            .arg(name)
            .args(hosts)
            .output()
            .map_err(|e| UpError::Failed(format!("cannot run {}: {e}", script.display())))?;
        let text = String::from_utf8_lossy(&out.stderr).trim().to_string();
        match out.status.code() {
            Some(0) => Ok(sut),
            Some(3) => Err(UpError::Cannot(text)),
            _ => Err(UpError::Failed(format!(
                "{} up {name} failed ({}): {text}",
                script.display(),
                out.status
            ))),
        }
    }

    /// The program and arguments that run `program args` on `host`.
    pub fn exec(&self, host: &str, program: &Path, args: &[String]) -> (PathBuf, Vec<String>) {
        let mut all = vec![
            "exec".to_string(),
            self.name.clone(),
            host.to_string(),
            program.display().to_string(),
        ];
        all.extend(args.iter().cloned());
        (self.script.clone(), all)
    }
}

impl Drop for TestHosts {
    fn drop(&mut self) {
        let _ = Command::new(&self.script)
            .args(["down", &self.name])
            .stdout(std::process::Stdio::null())
            .status();
    }
}

/// `scripts/lib/testhosts.sh`: `opts.testhosts`, else in the current directory, else above the
/// binary (`target/<profile>/ptswarm`), else above the scenario file.
pub fn find_script(opts: &BenchOptions) -> Option<PathBuf> {
    if let Some(s) = &opts.testhosts {
        return Some(s.clone());
    }
    let rel = Path::new("scripts/lib/testhosts.sh");
    let cwd = std::env::current_dir().ok();
    let exe = std::fs::canonicalize(&opts.exe).ok();
    let topo = std::fs::canonicalize(&opts.topology).ok();
    cwd.iter()
        .flat_map(|d| d.ancestors().take(1))
        .chain(exe.iter().flat_map(|p| p.ancestors().skip(1)))
        .chain(topo.iter().flat_map(|p| p.ancestors().skip(1)))
        .map(|d| d.join(rel))
        .find(|p| p.is_file())
}

/// The scenario `text` (single-host) on the two test hosts: the `[[host]]` tables of [`HOSTS`]
/// at [`host_address`] port [`SCENARIO_PORT`], the plant and the leader on `a`, and the
/// followers whose index (file order) `remote` accepts on `b`.
pub fn on_two_hosts(text: &str, remote: impl Fn(usize) -> bool) -> Result<String, String> {
    place_on_two_hosts(text, remote, false)
}

/// [`on_two_hosts`] with `relay = true` on both hosts: each host's edges to the other go
/// through its relay.
pub fn on_two_relayed_hosts(text: &str, remote: impl Fn(usize) -> bool) -> Result<String, String> {
    place_on_two_hosts(text, remote, true)
}

fn place_on_two_hosts(
    text: &str,
    remote: impl Fn(usize) -> bool,
    relay: bool,
) -> Result<String, String> {
    if text.lines().any(|l| l.trim_start().starts_with("[[host]]")) {
        return Err("already has [[host]] tables: give a single-host scenario".into());
    }
    let mut out = String::with_capacity(text.len() + 256);
    let mut k = 0;
    for line in text.lines() {
        out.push_str(line);
        out.push('\n');
        if line.trim() == "[[follower]]" {
            if remote(k) {
                out.push_str(&format!("host = \"{}\"\n", HOSTS[1]));
            }
            k += 1;
        }
    }
    for (i, h) in HOSTS.iter().enumerate() {
        out.push_str(&format!(
            "\n[[host]]\nname = \"{h}\"\nlisten = \"tcp/{}:{SCENARIO_PORT}\"\n",
            host_address(i)
        ));
        if relay {
            out.push_str("relay = true\n");
        }
    }
    out.push_str(&format!(
        "\n[placement]\nplant = \"{0}\"\nleader = \"{0}\"\n",
        HOSTS[0]
    ));
    Ok(out)
}

/// Follower `root` and every follower below it (its out-neighbours, theirs, ...), by index.
pub fn subtree(scenario: &ptswarm_scenario::Scenario, root: usize) -> BTreeSet<usize> {
    let mut seen = BTreeSet::new();
    let mut next = vec![root];
    while let Some(i) = next.pop() {
        if seen.insert(i) {
            next.extend(scenario.out_neighbours(i));
        }
    }
    seen
}

/// The followers of the tree `path` that go on host `b`: the subtree under F1's first
/// out-neighbour (F2 in a generated tree: half of the followers).
fn tree_remote(path: &Path) -> Result<BTreeSet<usize>, BenchError> {
    let s = ptswarm_scenario::Scenario::load(path).map_err(|e| BenchError::Parse {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })?;
    Ok(match s.out_neighbours(0).first() {
        Some(&child) => subtree(&s, child),
        None => BTreeSet::new(),
    })
}

/// Followers of a scenario text (its `[[follower]]` tables).
fn followers_in(text: &str) -> usize {
    text.lines().filter(|l| l.trim() == "[[follower]]").count()
}

fn read(path: &Path) -> Result<String, BenchError> {
    std::fs::read_to_string(path).map_err(crate::io_err("cannot read", path))
}

/// Writes `text` placed on two hosts by `remote` (with a relay on each if `relay`) next to the
/// other generated topologies.
fn write_two_hosts(
    ctx: &Ctx<'_>,
    source: &Path,
    text: &str,
    name: &str,
    remote: impl Fn(usize) -> bool,
    relay: bool,
) -> Result<PathBuf, BenchError> {
    let placed = place_on_two_hosts(text, remote, relay).map_err(|reason| BenchError::Parse {
        path: source.to_path_buf(),
        reason,
    })?;
    let path = ctx.topologies()?.join(format!("{name}.toml"));
    std::fs::write(&path, placed).map_err(crate::io_err("cannot write", &path))?;
    Ok(path)
}

/// Followers on host `b` in the paced row (F3, F4: `topologies/paper-two-hosts.toml`).
pub const PACED_REMOTE: usize = 2;

/// Rate of the paced row, Hz.
pub const PACED_RATE_HZ: f64 = 1000.0;

/// Followers on host `b` in the paper row through relays.
pub const RELAYED_REMOTE: usize = 4;

/// The setup of the rows whose hosts have a relay each.
pub const RELAYED: &str = "two hosts, relays";

/// Steps of the multihost part (for the progress bar).
pub const STEPS: usize = 2 + 2 + REMOTE_PAPER.len() + 1 + 1 + 1 + 2 + 1;

fn note_run(progress: &Progress, r: &MultihostRun) {
    let f = &r.figures;
    progress.note(&format!(
        "{}: N={} ({} on host b): round p50 {:.1} us, p99 {:.1} us, {:.0} ticks/s, digest {}",
        f.name,
        f.n_followers,
        r.remote_followers,
        f.round.p50_us,
        f.round.p99_us,
        f.ticks_per_s,
        match r.digest_matches {
            Some(true) => "= one-host iceoryx2",
            Some(false) => "DIFFERS from one-host iceoryx2",
            None => "-",
        }
    ));
}

fn note_rtt(progress: &Progress, p: &PingPongFigures) {
    progress.note(&format!(
        "raw round trip a <-> b over {} ({}): p50 {:.1} us, p99 {:.1} us",
        p.transport, p.wait, p.rtt.p50_us, p.rtt.p99_us
    ));
}

/// Runs the multihost part into `report.multihost`.
pub(crate) fn run(
    opts: &BenchOptions,
    ctx: &Ctx<'_>,
    progress: &Progress,
    report: &mut BenchReport,
) -> Result<(), BenchError> {
    let s = &opts.sizes;
    let secs = s.multihost_s;
    let w = DEFAULT_WAIT;
    let mh = &mut report.multihost;
    // One host, no test hosts needed: the references.
    progress.step("multihost: paper, one host, iceoryx2");
    let ice = ctx.lockstep(&opts.topology, "iceoryx2", w, secs, "mh-paper-iceoryx2")?;
    let reference = ice.trace_digest.clone();
    let record = |runs: &mut Vec<MultihostRun>, row: MultihostRun| {
        note_run(progress, &row);
        runs.push(row);
        progress.done();
    };
    let paper = |setup: &str, remote: usize, f: crate::LockstepRun| {
        MultihostRun::new("paper", setup, remote, f, reference.as_deref())
    };
    record(&mut mh.runs, paper("one host, iceoryx2", 0, ice));
    progress.step("multihost: paper, one host, every edge over Zenoh");
    let zen = ctx.lockstep(&opts.topology, "zenoh", w, secs, "mh-paper-zenoh")?;
    record(&mut mh.runs, paper("one host, zenoh", 0, zen));
    let n = s.multihost_64_n;
    progress.step(&format!("multihost: tree of {n}, one host"));
    let tree = ctx.generate_tree(n)?;
    let tree_one = ctx.lockstep(
        &tree,
        "iceoryx2",
        w,
        s.multihost_64_s,
        &format!("mh-tree-{n}-iceoryx2"),
    )?;
    let tree_reference = tree_one.trace_digest.clone();
    let tree_row = |setup: &str, remote: usize, f: crate::LockstepRun| {
        MultihostRun::new("tree", setup, remote, f, tree_reference.as_deref())
    };
    record(&mut mh.runs, tree_row("one host, iceoryx2", 0, tree_one));
    // Two test hosts.
    let Some(script) = find_script(opts) else {
        mh.skipped = Some(
            "scripts/lib/testhosts.sh not found (run from the repository, or give --testhosts)"
                .into(),
        );
        return Ok(());
    };
    let name = format!("bh{:05x}", std::process::id() & 0xfffff);
    let hosts = match TestHosts::up(&script, &name, &HOSTS) {
        Ok(h) => h,
        Err(UpError::Cannot(reason)) => {
            progress.note(&format!("multihost rows SKIPPED: {reason}"));
            mh.skipped = Some(reason);
            return Ok(());
        }
        Err(UpError::Failed(reason)) => {
            return Err(BenchError::TestHosts { reason });
        }
    };
    // The raw round trip is two processes in lock-step: `auto` as `launch` would resolve it
    // (the ping-pong takes no `auto`).
    let rtt_wait = crate::resolved_wait(w, 0, None, false);
    for kind in ["tcp", "zenoh"] {
        progress.step(&format!("multihost: raw round trip a <-> b over {kind}"));
        if let Some(p) = tolerate(
            ctx,
            progress,
            &mut mh.failed,
            ctx.rtt_between(&hosts, kind, &rtt_wait),
        )? {
            note_rtt(progress, &p);
            mh.rtt.push(p);
        }
        progress.done();
    }
    let paper_text = read(&opts.topology)?;
    let n_paper = followers_in(&paper_text);
    let mut paced_topology = None;
    // Then the same with a relay on each host.
    let rows = REMOTE_PAPER
        .into_iter()
        .map(|r| (r, false))
        .chain([(RELAYED_REMOTE, true)]);
    for (remote, relay) in rows {
        let remote = remote.min(n_paper);
        let (name, setup) = if relay {
            (format!("mh-paper-two-relayed-hosts-{remote}"), RELAYED)
        } else {
            (format!("mh-paper-two-hosts-{remote}"), "two hosts")
        };
        progress.step(&format!(
            "multihost: paper, {remote} followers on host b ({setup})"
        ));
        let topo = write_two_hosts(
            ctx,
            &opts.topology,
            &paper_text,
            &name,
            |k| k >= n_paper - remote,
            relay,
        )?;
        let on = if remote > 0 { &HOSTS[..] } else { &HOSTS[..1] };
        let run = ctx.lockstep_hosts(&hosts, on, &topo, w, secs, &name);
        match tolerate(ctx, progress, &mut mh.failed, run)? {
            Some(f) => record(&mut mh.runs, paper(setup, remote, f)),
            None => progress.done(),
        }
        if !relay && remote == PACED_REMOTE.min(n_paper) {
            paced_topology = Some(topo);
        }
    }
    if let Some(topo) = paced_topology {
        let remote = PACED_REMOTE.min(n_paper);
        progress.step(&format!(
            "multihost: paper paced at {PACED_RATE_HZ} Hz, {remote} followers on host b"
        ));
        let name = format!("mh-paper-two-hosts-{remote}-paced");
        let run = ctx.paced_hosts(&hosts, &HOSTS, &topo, secs, PACED_RATE_HZ, &name);
        if let Some(p) = tolerate(ctx, progress, &mut mh.failed, run)? {
            progress.note(&format!(
                "paced: round p50 {:.1} us, p99 {:.1} us, {} misses of {} ticks ({:.2} %)",
                p.round.p50_us, p.round.p99_us, p.deadline_misses, p.ticks, p.miss_pct
            ));
            mh.paced = Some(p);
        }
        progress.done();
    }
    progress.step(&format!("multihost: tree of {n}, half on host b"));
    let tree_text = read(&tree)?;
    let remote = tree_remote(&tree)?;
    let on_b = |k: usize| remote.contains(&k);
    let name = format!("mh-tree-{n}-two-hosts");
    let topo = write_two_hosts(ctx, &tree, &tree_text, &name, on_b, false)?;
    let relayed_name = format!("mh-tree-{n}-two-relayed-hosts");
    let relayed = write_two_hosts(ctx, &tree, &tree_text, &relayed_name, on_b, true)?;
    progress.done();
    progress.step(&format!("multihost: tree of {n}, two hosts"));
    let run = ctx.lockstep_hosts(&hosts, &HOSTS, &topo, w, s.multihost_64_s, &name);
    match tolerate(ctx, progress, &mut mh.failed, run)? {
        Some(f) => record(&mut mh.runs, tree_row("two hosts", remote.len(), f)),
        None => progress.done(),
    }
    progress.step(&format!(
        "multihost: tree of {n}, two hosts, a relay on each"
    ));
    let run = ctx.lockstep_hosts(&hosts, &HOSTS, &relayed, w, s.multihost_64_s, &relayed_name);
    match tolerate(ctx, progress, &mut mh.failed, run)? {
        Some(f) => record(&mut mh.runs, tree_row(RELAYED, remote.len(), f)),
        None => progress.done(),
    }
    drop(hosts);
    Ok(())
}

/// A row's result: its figures, or `None` with the failure recorded in `failed` and printed
/// (the part goes on); a stop (Ctrl-C) is passed on.
fn tolerate<T>(
    ctx: &Ctx<'_>,
    progress: &Progress,
    failed: &mut Vec<String>,
    result: Result<T, BenchError>,
) -> Result<Option<T>, BenchError> {
    match result {
        Ok(t) => Ok(Some(t)),
        Err(e @ BenchError::Stopped { .. }) => Err(e),
        Err(e) if ctx.stopped() => Err(BenchError::Stopped {
            what: e.to_string(),
        }),
        Err(e) => {
            progress.note(&format!("multihost row FAILED: {e}"));
            failed.push(e.to_string());
            Ok(None)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn on_two_hosts_places_the_chosen_followers_works() {
        let text = "[scenario]\nname = \"x\"\n\n[[follower]]\nname = \"F1\"\n\n[[follower]]\nname = \"F2\"\n";
        let sut = on_two_hosts(text, |k| k == 1).unwrap();
        let f2 = sut.find("name = \"F2\"").unwrap();
        let host_b = sut.find("host = \"b\"").unwrap();
        assert!(host_b < f2 && host_b > sut.find("name = \"F1\"").unwrap());
        assert_eq!(sut.matches("host = \"b\"").count(), 1);
        assert!(sut.contains("[[host]]\nname = \"a\"\nlisten = \"tcp/10.77.0.1:7447\""));
        assert!(sut.contains("[[host]]\nname = \"b\"\nlisten = \"tcp/10.77.0.2:7447\""));
        assert!(sut.contains("[placement]\nplant = \"a\"\nleader = \"a\""));
        assert!(on_two_hosts(&sut, |_| true).is_err());
        assert_eq!(followers_in(&sut), 2);
        let relayed = on_two_relayed_hosts(text, |k| k == 1).unwrap();
        assert_eq!(relayed.matches("relay = true").count(), 2);
        assert!(!sut.contains("relay"));
    }

    #[test]
    fn tree_remote_is_the_subtree_under_f2_works() {
        let dir = std::env::temp_dir().join(format!("bench-subtree-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("tree-16.toml");
        std::fs::write(
            &path,
            ptswarm_scenario::generate(ptswarm_scenario::GraphKind::Tree, 16, 1),
        )
        .unwrap();
        let sut = tree_remote(&path).unwrap();
        // F2 (index 1) and below: F4, F5, F8-F11, F16 (binary tree in file order).
        assert_eq!(
            sut.into_iter().collect::<Vec<_>>(),
            [1, 3, 4, 7, 8, 9, 10, 15]
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn paper_with_two_on_b_is_paper_two_hosts_works() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../topologies");
        let paper = std::fs::read_to_string(root.join("paper.toml")).unwrap();
        let placed = on_two_hosts(&paper, |k| k >= 2).unwrap();
        let sut = ptswarm_scenario::Scenario::from_toml_str(&placed, Path::new("x.toml")).unwrap();
        let want = ptswarm_scenario::Scenario::load(root.join("paper-two-hosts.toml")).unwrap();
        assert_eq!(sut.hosts, want.hosts);
        assert!(sut.hosts.as_ref().unwrap().is_split());
        let relayed = on_two_relayed_hosts(&paper, |k| k >= 2).unwrap();
        let relayed = ptswarm_scenario::Scenario::from_toml_str(&relayed, Path::new("x.toml"))
            .unwrap()
            .hosts
            .unwrap();
        assert!(relayed.relayed(0) && relayed.relayed(1));
        assert_eq!(relayed.followers, want.hosts.as_ref().unwrap().followers);
        let none = on_two_hosts(&paper, |_| false).unwrap();
        let none = ptswarm_scenario::Scenario::from_toml_str(&none, Path::new("x.toml")).unwrap();
        assert!(!none.hosts.unwrap().is_split());
    }
}
