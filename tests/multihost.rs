//! Several hosts: `--transport zenoh` (every edge over Zenoh on one host), and the paper
//! scenario split over two test hosts (network + mount namespaces of
//! `scripts/lib/testhosts.sh`), each run by its own `ptswarm launch --host`: bit-identical to
//! the single-process run, with nothing left behind.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};

use crate::support::{
    assert_clean, children_of, ptswarm, repo, serial, sim_digest, summary, topology, unique_run_id,
    RunDir,
};

fn text(out: &Output) -> String {
    format!(
        "{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

/// Test hosts `<name>-<host>` (see `scripts/lib/testhosts.sh`), removed when dropped.
struct TestHosts {
    name: String,
}

impl TestHosts {
    fn script() -> PathBuf {
        repo().join("scripts/lib/testhosts.sh")
    }

    /// Brings up test hosts `hosts`, or says why it cannot (not root, no network
    /// namespaces) and returns `None`: the caller skips.
    fn up(hosts: &[&str]) -> Option<Self> {
        static N: AtomicU32 = AtomicU32::new(0);
        // SAFETY: geteuid(2) has no preconditions.
        if unsafe { libc::geteuid() } != 0 {
            println!("SKIPPED: test hosts need root (network and mount namespaces)");
            return None;
        }
        let name = format!(
            "m{:x}{}",
            std::process::id() & 0xfff,
            N.fetch_add(1, Ordering::SeqCst)
        );
        let sut = TestHosts { name };
        let out = Command::new(Self::script())
            .arg("up")
            .arg(&sut.name)
            .args(hosts)
            .output()
            .unwrap();
        if out.status.code() == Some(3) {
            println!("SKIPPED: {}", text(&out).trim());
            return None;
        }
        assert!(out.status.success(), "testhosts up: {}", text(&out));
        Some(sut)
    }

    /// Cuts (`false`) or restores (`true`) `host`'s link to the others.
    fn link(&self, host: &str, up: bool) {
        let out = Command::new(Self::script())
            .args(["link", &self.name, host, if up { "up" } else { "down" }])
            .output()
            .unwrap();
        assert!(out.status.success(), "testhosts link: {}", text(&out));
    }

    /// `ptswarm` on `host`.
    fn ptswarm(&self, host: &str) -> Command {
        let mut c = Command::new(Self::script());
        c.args(["exec", &self.name, host, env!("CARGO_BIN_EXE_ptswarm")]);
        c
    }

    fn namespaces(&self) -> Vec<String> {
        let out = Command::new("ip").args(["netns", "list"]).output().unwrap();
        String::from_utf8_lossy(&out.stdout)
            .lines()
            .filter_map(|l| l.split_whitespace().next())
            .filter(|n| n.starts_with(&format!("{}-", self.name)))
            .map(str::to_owned)
            .collect()
    }
}

impl Drop for TestHosts {
    fn drop(&mut self) {
        let _ = Command::new(Self::script())
            .args(["down", &self.name])
            .status();
    }
}

/// The launcher of one host of a multi-host run, started in the background, with `extra`
/// arguments after the common ones.
fn launch_on(
    hosts: &TestHosts,
    host: &str,
    topo: &Path,
    run_id: &str,
    out: &Path,
    extra: &[&str],
) -> std::process::Child {
    hosts
        .ptswarm(host)
        .arg("launch")
        .arg(topo)
        .args(["--host", host, "--run-id", run_id, "--no-report"])
        .arg("--out")
        .arg(out)
        // Bit-identity, not fault detection: a loaded machine must not make anyone look hung.
        .args(["--tick-timeout-ms", "10000"])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// `ptswarm launch <topo> --transport zenoh` on this host, with a generous tick timeout (the
/// tests check bit-identity and start-up, not fault detection), and `extra` arguments.
fn launch_zenoh(topo: &Path, out: &Path, run_id: &str, extra: &[&str]) -> Command {
    let mut c = ptswarm();
    c.arg("launch")
        .arg(topo)
        .arg("--out")
        .arg(out)
        .args(["--run-id", run_id, "--no-report", "--transport", "zenoh"])
        .args(["--tick-timeout-ms", "10000"])
        .args(extra);
    c
}

/// Proves `launch --transport zenoh` (6 processes, every edge a Zenoh TCP link on
/// 127.0.0.1) gives the same trace as the single-process run, and leaves nothing behind;
/// `--zenoh-lease-ms` is taken (the launcher says which lease its links have).
#[test]
fn launch_zenoh_paper_is_bit_identical_to_sim_works() {
    let _guard = serial();
    let topo = topology("paper.toml");
    let dir = RunDir::new("launch-zenoh");
    let run_id = unique_run_id("zenoh");
    let out = launch_zenoh(&topo, &dir.0, &run_id, &["--zenoh-lease-ms", "250"])
        .output()
        .unwrap();
    assert!(out.status.success(), "launch failed: {}", text(&out));
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(said.contains("lease 250 ms"), "{said}");
    let s = summary(&dir.0);
    assert_eq!(s["completed"], true);
    assert_eq!(s["ticks"], 30_000);
    assert_eq!(s["trace_digest"].as_str().unwrap(), sim_digest(&topo, None));
    assert_processes_gone(&s);
    assert_clean(&run_id);
}

/// Every process `summary.json` lists has exited, and with it every Zenoh port it listened on.
fn assert_processes_gone(s: &serde_json::Value) {
    let procs = s["processes"].as_object().expect("summary lists processes");
    // Processes of other hosts are listed by host only; this host's have their PIDs.
    let pids: Vec<(&String, i32)> = procs
        .iter()
        .filter_map(|(role, p)| p["pid"].as_i64().map(|pid| (role, pid as i32)))
        .collect();
    assert!(pids.len() >= 3, "{procs:?}");
    for (role, pid) in pids {
        // SAFETY: signal 0 only asks whether the process exists.
        let alive = unsafe { libc::kill(pid, 0) } == 0;
        assert!(!alive, "{role} (pid {pid}) still runs");
    }
}

/// The first entry of a summary's `faults` for `target` of `kind` (`dead`, `rejoined`, ...);
/// panics naming both, `context` and every fault if there is none.
fn fault<'a>(
    faults: &'a [serde_json::Value],
    target: &str,
    kind: &str,
    context: &str,
) -> &'a serde_json::Value {
    faults
        .iter()
        .find(|x| x["target"] == target && x["kind"] == kind)
        .unwrap_or_else(|| panic!("{target} not {kind} {context}: {faults:?}"))
}

/// Proves the paper scenario with F3 and F4 on a second host (own network and shared-memory
/// namespace: the only way between the hosts is TCP) gives the same trace as the
/// single-process run; the summary, written on the plant's host, says which host ran which
/// process; both launchers exit 0 and no namespace remains.
#[test]
fn two_hosts_paper_is_bit_identical_to_sim_works() {
    let _guard = serial();
    let topo = topology("paper-two-hosts.toml");
    let run_id = unique_run_id("2h");
    let (dir_a, dir_b) = (RunDir::new("mh-a"), RunDir::new("mh-b"));
    let Some(hosts) = TestHosts::up(&["a", "b"]) else {
        return;
    };
    let b = launch_on(&hosts, "b", &topo, &run_id, &dir_b.0, &[]);
    let a = launch_on(&hosts, "a", &topo, &run_id, &dir_a.0, &[]);
    let (a, b) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
    assert!(a.status.success(), "host a: {}", text(&a));
    assert!(b.status.success(), "host b: {}", text(&b));
    // 4 and 2 processes on 2 CPUs: the default lease; `auto` knows the swarm spans hosts.
    for (host, out) in [("a", &a), ("b", &b)] {
        let said = String::from_utf8_lossy(&out.stdout);
        assert!(said.contains("lease 100 ms"), "host {host}: {said}");
        assert!(
            said.contains("lock-step, across hosts"),
            "host {host}: {said}"
        );
    }
    let s = summary(&dir_a.0);
    assert_eq!(s["completed"], true);
    assert_eq!(s["ticks"], 30_000);
    assert_eq!(s["trace_digest"].as_str().unwrap(), sim_digest(&topo, None));
    let procs = &s["processes"];
    for (role, host) in [
        ("plant", "a"),
        ("leader", "a"),
        ("F1", "a"),
        ("F2", "a"),
        ("F3", "b"),
        ("F4", "b"),
    ] {
        assert_eq!(procs[role]["host"], host, "{role}: {procs}");
    }
    assert!(!dir_b.join("summary.json").exists());
    assert_processes_gone(&s);
    // Time across hosts: F3 and F4's state and command hops crossed hosts and were measured
    // with host b's estimated clock offset. The namespaces share one clock, so the estimate
    // must lie within its uncertainty (half the best round trip) of zero.
    let lat: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir_a.join("latency.json")).unwrap()).unwrap();
    let clocks = &lat["clocks"];
    assert_eq!(clocks["plant_host"], "a", "{clocks}");
    let cross: Vec<&String> = clocks["cross_host"].as_object().unwrap().keys().collect();
    assert_eq!(cross, ["F3", "F4"], "{clocks}");
    assert_eq!(
        clocks["cross_host"]["F3"]["stages"],
        serde_json::json!(["state_hop", "cmd_hop"])
    );
    let b_clock = &clocks["hosts"]["b"];
    let offset = b_clock["offset_us"].as_f64().unwrap();
    let uncertainty = b_clock["uncertainty_us"].as_f64().unwrap();
    assert!(uncertainty > 0.0, "{b_clock}");
    assert!(
        offset.abs() <= uncertainty,
        "offset {offset} us, uncertainty {uncertainty} us"
    );
    assert_eq!(
        b_clock["windows"].as_array().unwrap().len(),
        30,
        "{b_clock}"
    );
    println!("host b clock offset: {offset:.1} us +/- {uncertainty:.1} us");
    for w in b_clock["windows"].as_array().unwrap() {
        let (o, u) = (
            w["offset_us"].as_f64().unwrap(),
            w["uncertainty_us"].as_f64().unwrap(),
        );
        assert!(o.abs() <= u, "window {w}");
    }
    assert!(
        lat["followers"]["F3"]["state_hop"]["count"]
            .as_u64()
            .unwrap()
            > 29_000
    );
    let ns = hosts.namespaces();
    drop(hosts);
    assert!(!ns.is_empty());
    let out = Command::new("ip").args(["netns", "list"]).output().unwrap();
    let list = String::from_utf8_lossy(&out.stdout).to_string();
    for n in ns {
        assert!(!list.contains(&n), "namespace {n} left: {list}");
    }
    assert_clean(&run_id);
}

fn pid_of(launcher: &std::process::Child, id: &str) -> u32 {
    let give_up = std::time::Instant::now() + std::time::Duration::from_secs(10);
    loop {
        if let Some((p, _)) = children_of(launcher.id())
            .into_iter()
            .find(|(_, i)| i == id)
        {
            return p;
        }
        assert!(std::time::Instant::now() < give_up, "no process {id}");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

fn signal(pid: u32, sig: i32) {
    // SAFETY: kill(2) on a process this test's launchers started.
    unsafe {
        libc::kill(pid as i32, sig);
    }
}

/// Asserts that every thread of process `pid` runs SCHED_FIFO, but for the plant's recorder
/// (SCHED_IDLE): Zenoh's runtime threads deliver what the role's SCHED_FIFO thread polls
/// for, and left SCHED_OTHER they starved behind it (a paced two-host run missed every
/// deadline).
fn assert_threads_fifo(pid: u32, who: &str) {
    let tasks = std::fs::read_dir(format!("/proc/{pid}/task")).unwrap();
    let mut seen = Vec::new();
    for tid in tasks.filter_map(|e| e.ok()?.file_name().to_str()?.parse::<i32>().ok()) {
        let comm = std::fs::read_to_string(format!("/proc/{pid}/task/{tid}/comm"))
            .unwrap_or_default()
            .trim()
            .to_owned();
        // SAFETY: sched_getscheduler(2) on a thread id (-1 if it ended meanwhile).
        let policy = unsafe { libc::sched_getscheduler(tid) };
        seen.push(format!("{comm}:{policy}"));
        assert!(
            policy == -1 || policy == libc::SCHED_FIFO || policy == libc::SCHED_IDLE,
            "{who}: thread {tid} ({comm}) runs policy {policy}, not SCHED_FIFO"
        );
    }
    assert!(
        seen.iter().any(|t| t.starts_with("rx-")),
        "{who}: no Zenoh RX thread among {seen:?}"
    );
}

/// Proves a swarm across hosts that spins (`--wait spin`) is bit-identical to sim, and that
/// each launcher whose processes fill its CPUs warns that Zenoh's threads then get a CPU only
/// when the kernel preempts a spinner (the paper scenario over two test hosts: 59-62 ticks/s,
/// against 2 300-3 800 with `yield`).
#[test]
fn two_hosts_spin_warns_and_is_bit_identical_to_sim_works() {
    let _guard = serial();
    let topo = topology("paper-two-hosts.toml");
    let run_id = unique_run_id("2hspin");
    let (dir_a, dir_b) = (RunDir::new("mh-sa"), RunDir::new("mh-sb"));
    let Some(hosts) = TestHosts::up(&["a", "b"]) else {
        return;
    };
    let spin = ["--wait", "spin", "--duration", "0.1"];
    let b = launch_on(&hosts, "b", &topo, &run_id, &dir_b.0, &spin);
    let a = launch_on(&hosts, "a", &topo, &run_id, &dir_a.0, &spin);
    let (a, b) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
    assert!(a.status.success(), "host a: {}", text(&a));
    assert!(b.status.success(), "host b: {}", text(&b));
    // 4 processes on host a, 2 on host b: both at least one per CPU on 2 CPUs or fewer.
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    for (host, out, processes) in [("a", &a, 4), ("b", &b, 2)] {
        let err = String::from_utf8_lossy(&out.stderr);
        let warned = err.contains("warning: --wait spin across hosts");
        assert_eq!(
            warned,
            processes >= cpus,
            "host {host} ({cpus} CPUs): {err}"
        );
    }
    let s = summary(&dir_a.0);
    assert_eq!(s["completed"], true);
    assert_eq!(
        s["trace_digest"].as_str().unwrap(),
        sim_digest(&topo, Some("0.1"))
    );
    assert_processes_gone(&s);
    drop(hosts);
    assert_clean(&run_id);
}

/// Launchers of a paced run (`--rate 1000`: wall time = simulated time) on both hosts.
fn paced(
    hosts: &TestHosts,
    topo: &Path,
    run_id: &str,
    outs: [&Path; 2],
    secs: &str,
) -> [std::process::Child; 2] {
    let start = |host: &str, out: &Path| {
        hosts
            .ptswarm(host)
            .arg("launch")
            .arg(topo)
            .args(["--host", host, "--run-id", run_id, "--no-report"])
            .arg("--out")
            .arg(out)
            .args([
                "--rate",
                "1000",
                "--duration",
                secs,
                "--tick-timeout-ms",
                "3000",
            ])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let b = start("b", outs[1]);
    let a = start("a", outs[0]);
    [a, b]
}

/// Proves a follower on the other host that is SIGKILLed (its TCP links close) or SIGSTOPped
/// (it goes silent: the 100 ms Zenoh lease expires) is detected as lost by the plant through
/// its liveliness token, long before the 3 s tick timeout would call it hung; the run
/// completes on the plant's host.
#[test]
fn remote_follower_kill_and_stop_are_detected_works() {
    let _guard = serial();
    let topo = topology("paper-two-hosts.toml");
    let run_id = unique_run_id("2hkill");
    let (dir_a, dir_b) = (RunDir::new("mh-ka"), RunDir::new("mh-kb"));
    let Some(hosts) = TestHosts::up(&["a", "b"]) else {
        return;
    };
    let [a, b] = paced(&hosts, &topo, &run_id, [&dir_a.0, &dir_b.0], "12");
    let (f3, f4) = (pid_of(&b, "F3"), pid_of(&b, "F4"));
    // The lease the launcher chose (2 processes on 2 CPUs: the default) is F4's.
    let env = std::fs::read(format!("/proc/{f4}/environ")).unwrap();
    assert!(
        env.split(|b| *b == 0)
            .any(|kv| kv == b"PTSWARM_ZENOH_LEASE_MS=100"),
        "F4's environment: {}",
        String::from_utf8_lossy(&env)
    );
    std::thread::sleep(std::time::Duration::from_secs(4));
    signal(f3, libc::SIGKILL);
    std::thread::sleep(std::time::Duration::from_secs(2));
    signal(f4, libc::SIGSTOP);
    std::thread::sleep(std::time::Duration::from_secs(2));
    signal(f4, libc::SIGCONT);
    let (a, b) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
    assert!(a.status.success(), "host a: {}", text(&a));
    // F3 was killed: host b's launcher says so.
    assert!(!b.status.success(), "host b: {}", text(&b));
    let s = summary(&dir_a.0);
    assert_eq!(s["completed"], true);
    let faults = s["faults"].as_array().cloned().unwrap_or_default();
    for f in ["F3", "F4"] {
        let lost = fault(&faults, f, "dead", "(remote)");
        println!(
            "remote {f} ({}) detected after {} ms",
            if f == "F3" { "SIGKILL" } else { "SIGSTOP" },
            lost["detected_after_ms"]
        );
    }
    assert!(
        !faults.iter().any(|x| x["kind"] == "hung"),
        "a tick timeout, not the liveliness token, caught it: {faults:?}"
    );
}

/// Proves a network partition (host b's link down for 1.5 s, then up again) is detected by
/// the plant through the expired Zenoh lease (F3 and F4 lost as dead, their failsafe
/// applied), that the partitioned followers wait for the plant meanwhile instead of exiting,
/// and that they rejoin when the link returns: both launchers exit 0 and the run completes.
/// Before the cut, every thread of F3 and of the plant runs SCHED_FIFO ([`assert_threads_fifo`]).
/// Then the same through a relay on host b (its lease expires; F3 and F4 wait for the plant as
/// the relay's node of it goes).
#[test]
fn partition_is_detected_and_followers_rejoin_works() {
    let _guard = serial();
    let dir = RunDir::new("mh-part");
    let Some(hosts) = TestHosts::up(&["a", "b"]) else {
        return;
    };
    for relayed in [&[][..], &["b"]] {
        let topo = relayed_paper(&dir, relayed);
        let run_id = unique_run_id("2hpart");
        let (dir_a, dir_b) = (RunDir::new("mh-pa"), RunDir::new("mh-pb"));
        let [a, b] = paced(&hosts, &topo, &run_id, [&dir_a.0, &dir_b.0], "10");
        let (f3, plant) = (pid_of(&b, "F3"), pid_of(&a, "plant"));
        std::thread::sleep(std::time::Duration::from_secs(4));
        if relayed.is_empty() {
            // (Behind a relay F3 runs no Zenoh thread.)
            assert_threads_fifo(f3, "F3");
            assert_threads_fifo(plant, "plant");
        }
        hosts.link("b", false);
        std::thread::sleep(std::time::Duration::from_millis(1500));
        hosts.link("b", true);
        let (a, b) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
        assert!(a.status.success(), "host a ({relayed:?}): {}", text(&a));
        assert!(b.status.success(), "host b ({relayed:?}): {}", text(&b));
        let s = summary(&dir_a.0);
        assert_eq!(s["completed"], true, "{s}");
        let faults = s["faults"].as_array().cloned().unwrap_or_default();
        for f in ["F3", "F4"] {
            let context = format!("after the partition (relay on {relayed:?})");
            let lost = fault(&faults, f, "dead", &context);
            fault(&faults, f, "rejoined", &context);
            println!(
                "partitioned {f} (relay on {relayed:?}) detected after {} ms, rejoined",
                lost["detected_after_ms"]
            );
        }
        for f in ["F1", "F2"] {
            assert!(
                !faults.iter().any(|x| x["target"] == f),
                "{f} (host a) was not partitioned: {faults:?}"
            );
        }
        assert_clean(&run_id);
    }
}

/// Proves that when the plant's host is lost (every process on it SIGKILLed), the followers
/// on the other host notice through Zenoh liveliness, exit non-zero with a message that names
/// the plant, and their launcher exits non-zero.
#[test]
fn plant_host_lost_remote_roles_exit_nonzero_works() {
    let _guard = serial();
    let topo = topology("paper-two-hosts.toml");
    let run_id = unique_run_id("2hlost");
    let (dir_a, dir_b) = (RunDir::new("mh-la"), RunDir::new("mh-lb"));
    let Some(hosts) = TestHosts::up(&["a", "b"]) else {
        return;
    };
    let [a, b] = paced(&hosts, &topo, &run_id, [&dir_a.0, &dir_b.0], "30");
    pid_of(&b, "F3");
    let plant = pid_of(&a, "plant");
    std::thread::sleep(std::time::Duration::from_secs(3));
    let out = Command::new("ip")
        .args(["netns", "pids", &format!("{}-a", hosts.name)])
        .output()
        .unwrap();
    let lost_at = std::time::Instant::now();
    // The plant first: a plant that outlives its launcher gets SIGTERM (its parent-death
    // signal) and ends the run properly, with END, which is not a lost host.
    signal(plant, libc::SIGKILL);
    for p in String::from_utf8_lossy(&out.stdout).split_whitespace() {
        signal(p.parse().unwrap(), libc::SIGKILL);
    }
    let b = b.wait_with_output().unwrap();
    let took = lost_at.elapsed();
    let _ = a.wait_with_output();
    println!("host b's launcher exited {took:?} after host a was lost");
    assert!(!b.status.success(), "host b: {}", text(&b));
    let said = text(&b);
    assert!(said.to_lowercase().contains("plant"), "host b: {said}");
}

/// `paper-two-hosts.toml` with `relay = true` on `relayed` hosts, written into `dir`.
fn relayed_paper(dir: &RunDir, relayed: &[&str]) -> PathBuf {
    let mut text = std::fs::read_to_string(topology("paper-two-hosts.toml")).unwrap();
    for (host, address) in [("a", "10.77.0.1"), ("b", "10.77.0.2")] {
        if relayed.contains(&host) {
            let table = format!("name = \"{host}\"\nlisten = \"tcp/{address}:7447\"\n");
            assert!(
                text.contains(&table),
                "paper-two-hosts.toml changed: {table}"
            );
            text = text.replace(&table, &format!("{table}relay = true\n"));
        }
    }
    let path = dir.join("relayed.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// The environment of process `pid`, `KEY=VALUE` per entry.
fn environ(pid: u32) -> Vec<String> {
    std::fs::read(format!("/proc/{pid}/environ"))
        .unwrap_or_default()
        .split(|b| *b == 0)
        .map(|kv| String::from_utf8_lossy(kv).into_owned())
        .collect()
}

/// The names of the threads of process `pid`.
fn threads(pid: u32) -> Vec<String> {
    std::fs::read_dir(format!("/proc/{pid}/task"))
        .map(|tasks| {
            tasks
                .filter_map(|t| {
                    let comm = std::fs::read_to_string(t.ok()?.path().join("comm")).ok()?;
                    Some(comm.trim().to_owned())
                })
                .collect()
        })
        .unwrap_or_default()
}

/// Proves the paper scenario over two test hosts with a relay on host b, and then on both
/// hosts, gives the same trace as the single-process run: each launcher says its links are the
/// relay's, each relay carried samples both ways, the followers behind it have no Zenoh
/// thread (they speak iceoryx2 only) and know which roles the relay stands for, the summary
/// lists the relays, and nothing is left behind.
#[test]
fn relayed_hosts_paper_is_bit_identical_to_sim_works() {
    let _guard = serial();
    let dir = RunDir::new("mh-relay");
    let digest = sim_digest(&topology("paper-two-hosts.toml"), Some("3"));
    let Some(hosts) = TestHosts::up(&["a", "b"]) else {
        return;
    };
    for relayed in [&["b"][..], &["a", "b"]] {
        let topo = relayed_paper(&dir, relayed);
        let run_id = unique_run_id("2hrelay");
        let (dir_a, dir_b) = (RunDir::new("mh-ra"), RunDir::new("mh-rb"));
        let short = ["--duration", "3"];
        let b = launch_on(&hosts, "b", &topo, &run_id, &dir_b.0, &short);
        let a = launch_on(&hosts, "a", &topo, &run_id, &dir_a.0, &short);
        // F3 behind host b's relay: iceoryx2 only.
        let f3 = pid_of(&b, "F3");
        let env = environ(f3);
        assert!(
            env.iter()
                .any(|kv| kv == "PTSWARM_RELAYED_ROLES=plant,leader,uav/0,uav/1"),
            "F3's environment: {env:?}"
        );
        assert!(
            !env.iter().any(|kv| kv.starts_with("PTSWARM_ZENOH_LISTEN=")),
            "F3 was given Zenoh endpoints: {env:?}"
        );
        std::thread::sleep(std::time::Duration::from_millis(300));
        let names = threads(f3);
        assert!(
            !names
                .iter()
                .any(|t| t.starts_with("rx-") || t.starts_with("tx-")),
            "F3 runs Zenoh threads behind the relay: {names:?}"
        );
        let (a, b) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
        assert!(a.status.success(), "host a ({relayed:?}): {}", text(&a));
        assert!(b.status.success(), "host b ({relayed:?}): {}", text(&b));
        for (host, out) in [("a", &a), ("b", &b)] {
            let said = String::from_utf8_lossy(&out.stdout);
            let through = said.contains("one session: the host's relay");
            assert_eq!(through, relayed.contains(&host), "host {host}: {said}");
            if relayed.contains(&host) {
                let line = said
                    .lines()
                    .find(|l| l.starts_with(&format!("relay {host}: ")))
                    .unwrap_or_else(|| panic!("host {host}'s relay said nothing: {said}"));
                // "relay b: N samples carried in, M out", both at least one per tick.
                let counts: Vec<u64> = line
                    .split(|c: char| !c.is_ascii_digit())
                    .filter_map(|w| w.parse().ok())
                    .collect();
                assert!(
                    counts.len() == 2 && counts.iter().all(|n| *n >= 3_000),
                    "{line}"
                );
            }
        }
        let s = summary(&dir_a.0);
        assert_eq!(s["completed"], true);
        assert_eq!(s["trace_digest"].as_str().unwrap(), digest, "{relayed:?}");
        if relayed.contains(&"a") {
            assert_eq!(s["processes"]["relay"]["host"], "a", "{}", s["processes"]);
        }
        assert_processes_gone(&s);
        assert_clean(&run_id);
    }
}

/// Proves a follower behind a relay that is SIGKILLed, and one that is SIGSTOPped for 2 s, are
/// detected as lost (dead, not hung at the 3 s tick timeout) by the plant on the other host,
/// as they are without a relay: the relay withdraws the token of a role whose process exited
/// (it watches it) or has been stopped for the Zenoh lease. The stopped one rejoins when it
/// runs again; the run completes on the plant's host.
#[test]
fn relayed_follower_kill_and_stop_are_detected_works() {
    let _guard = serial();
    let dir = RunDir::new("mh-rkill");
    let topo = relayed_paper(&dir, &["b"]);
    let run_id = unique_run_id("2hrkill");
    let (dir_a, dir_b) = (RunDir::new("mh-rka"), RunDir::new("mh-rkb"));
    let Some(hosts) = TestHosts::up(&["a", "b"]) else {
        return;
    };
    let [a, b] = paced(&hosts, &topo, &run_id, [&dir_a.0, &dir_b.0], "10");
    let (f3, f4) = (pid_of(&b, "F3"), pid_of(&b, "F4"));
    std::thread::sleep(std::time::Duration::from_secs(3));
    signal(f3, libc::SIGKILL);
    std::thread::sleep(std::time::Duration::from_secs(1));
    signal(f4, libc::SIGSTOP);
    std::thread::sleep(std::time::Duration::from_secs(2));
    signal(f4, libc::SIGCONT);
    let (a, b) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
    assert!(a.status.success(), "host a: {}", text(&a));
    assert!(!b.status.success(), "host b (F3 was killed): {}", text(&b));
    let s = summary(&dir_a.0);
    assert_eq!(s["completed"], true);
    let faults = s["faults"].as_array().cloned().unwrap_or_default();
    for (f, how) in [("F3", "SIGKILL"), ("F4", "SIGSTOP")] {
        let lost = fault(&faults, f, "dead", &format!("after {how} behind the relay"));
        println!(
            "{f} behind the relay ({how}) detected after {} ms",
            lost["detected_after_ms"]
        );
    }
    fault(&faults, "F4", "rejoined", "after SIGCONT");
    assert!(
        !faults.iter().any(|x| x["kind"] == "hung"),
        "a tick timeout, not the relay, caught it: {faults:?}"
    );
    drop(hosts);
    assert_clean(&run_id);
}

/// Proves a host's relay that is SIGKILLed mid-run is started again by its launcher, and that
/// the host's followers, cut off meanwhile as by a partition, wait for the plant and rejoin:
/// with a relay on host b, b's relay killed; with a relay on each host, the relay of the
/// plant's host killed. Both launchers exit 0 (no follower lost the plant) and the run
/// completes. With b's relay killed the plant, linked to b over Zenoh, sees F3's and F4's
/// tokens go and records them dead, then rejoined. With the plant's own relay killed the
/// plant sees them only through that relay's shared-memory nodes: the new relay's first node
/// removes the dead ones (iceoryx2 cleans dead nodes up when a node is created), often before
/// the plant's next node listing, and the plant then only waited for their commands. A
/// follower recorded dead there must be recorded rejoined too.
#[test]
fn relay_killed_is_restarted_and_followers_rejoin_works() {
    let _guard = serial();
    let dir = RunDir::new("mh-rrest");
    let Some(hosts) = TestHosts::up(&["a", "b"]) else {
        return;
    };
    for (relayed, killed) in [(&["b"][..], "b"), (&["a", "b"][..], "a")] {
        let topo = relayed_paper(&dir, relayed);
        let run_id = unique_run_id("2hrrest");
        let (dir_a, dir_b) = (RunDir::new("mh-rra"), RunDir::new("mh-rrb"));
        let [a, b] = paced(&hosts, &topo, &run_id, [&dir_a.0, &dir_b.0], "8");
        let relay = pid_of(if killed == "a" { &a } else { &b }, "relay");
        std::thread::sleep(std::time::Duration::from_secs(3));
        signal(relay, libc::SIGKILL);
        let (a, b) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
        assert!(a.status.success(), "host a ({relayed:?}): {}", text(&a));
        assert!(b.status.success(), "host b ({relayed:?}): {}", text(&b));
        let restarted = if killed == "a" { &a } else { &b };
        let said = String::from_utf8_lossy(&restarted.stdout);
        assert!(
            said.contains(&format!("the relay (pid {relay}) exited"))
                && said.contains("started it again"),
            "host {killed}'s launcher: {said}"
        );
        // "..., started it again, pid N (1 of 3)": that relay is gone too.
        let again: u32 = said
            .split("started it again, pid ")
            .nth(1)
            .and_then(|rest| rest.split_whitespace().next())
            .and_then(|pid| pid.parse().ok())
            .unwrap_or_else(|| panic!("no new relay PID: {said}"));
        // SAFETY: signal 0 only asks whether the process exists.
        assert!(
            unsafe { libc::kill(again as i32, 0) } != 0,
            "relay {again} runs"
        );
        let s = summary(&dir_a.0);
        assert_eq!(s["completed"], true, "{relayed:?}");
        let faults = s["faults"].as_array().cloned().unwrap_or_default();
        for f in ["F3", "F4"] {
            let context = format!(
                "({relayed:?}, relay of {killed} killed)\nhost a: {}\nhost b: {}",
                text(&a),
                text(&b)
            );
            let at = |kind: &str| {
                fault(&faults, f, kind, &context)["t"]
                    .as_f64()
                    .unwrap_or_else(|| panic!("{f} {kind}: no t {context}"))
            };
            let seen_dead = faults
                .iter()
                .any(|x| x["target"] == f && x["kind"] == "dead");
            if killed == "a" && !seen_dead {
                println!("relay of {killed} killed: {f} never seen lost (its commands waited)");
                continue;
            }
            let (lost, back) = (at("dead"), at("rejoined"));
            println!("relay of {killed} killed: {f} lost at {lost:.3} s, rejoined at {back:.3} s");
        }
        assert_processes_gone(&s);
        assert_clean(&run_id);
    }
}

/// Proves a launcher starts a relay that keeps dying again at most 3 times, then says its host
/// is cut off: the followers behind it wait out the plant's grace and exit non-zero, host b's
/// launcher exits non-zero, and the plant on host a completes the run with them lost.
#[test]
fn relay_that_keeps_dying_is_given_up_after_three_restarts_works() {
    let _guard = serial();
    let dir = RunDir::new("mh-rgive");
    let topo = relayed_paper(&dir, &["b"]);
    let run_id = unique_run_id("2hrgive");
    let (dir_a, dir_b) = (RunDir::new("mh-rga"), RunDir::new("mh-rgb"));
    let Some(hosts) = TestHosts::up(&["a", "b"]) else {
        return;
    };
    let [mut a, mut b] = paced(&hosts, &topo, &run_id, [&dir_a.0, &dir_b.0], "12");
    let mut relay = pid_of(&b, "relay");
    std::thread::sleep(std::time::Duration::from_secs(2));
    // The first relay and its 3 restarts: each killed once it is up.
    for kill in 0..4 {
        signal(relay, libc::SIGKILL);
        if kill == 3 {
            break;
        }
        let give_up = std::time::Instant::now() + std::time::Duration::from_secs(10);
        relay = loop {
            if let Some((p, _)) = children_of(b.id())
                .into_iter()
                .find(|(p, id)| id == "relay" && *p != relay)
            {
                break p;
            }
            if std::time::Instant::now() >= give_up {
                let _ = a.kill();
                let _ = b.kill();
                let (a, b) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
                panic!(
                    "relay {relay} not restarted after kill {}\nhost b: {}\nhost a: {}",
                    kill + 1,
                    text(&b),
                    text(&a)
                );
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        };
        std::thread::sleep(std::time::Duration::from_millis(500));
    }
    let (a, b) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
    assert!(a.status.success(), "host a: {}", text(&a));
    assert!(!b.status.success(), "host b: {}", text(&b));
    let said = text(&b);
    assert_eq!(said.matches("started it again").count(), 3, "{said}");
    assert!(
        said.contains("again after 3 restarts; not starting it again"),
        "{said}"
    );
    assert!(said.to_lowercase().contains("plant lost"), "{said}");
    let s = summary(&dir_a.0);
    assert_eq!(s["completed"], true);
    let faults = s["faults"].as_array().cloned().unwrap_or_default();
    for f in ["F3", "F4"] {
        fault(&faults, f, "dead", "(relay given up)");
    }
    drop(hosts);
    assert_clean(&run_id);
}

/// Proves `launch --host` refuses what it cannot run with exit code 2 and starts nothing: a
/// file without `[[host]]`, an unknown host, a missing `--run-id`, a lease without a Zenoh
/// link, a fault the plant could not inject (its target or the plant on another host).
#[test]
fn launch_host_refusals_exit_2_works() {
    let dir = RunDir::new("mh-refuse");
    for (topo, args, says) in [
        (
            "paper.toml",
            vec!["--host", "a", "--run-id", "x1"],
            "has no [[host]] tables",
        ),
        (
            "paper-two-hosts.toml",
            vec!["--host", "z", "--run-id", "x2"],
            "no such host (known: a, b)",
        ),
        ("paper-two-hosts.toml", vec!["--host", "a"], "same --run-id"),
        (
            "paper-two-hosts.toml",
            vec!["--host", "a", "--run-id", "x3", "--zenoh-lease-ms", "5"],
            "--zenoh-lease-ms",
        ),
        (
            "paper.toml",
            vec!["--zenoh-lease-ms", "200"],
            "--zenoh-lease-ms: no Zenoh link here",
        ),
        // A fault is injected by the plant, into a process of its host: F3 runs on b.
        (
            "paper-two-hosts.toml",
            vec!["--host", "a", "--run-id", "x4", "--fault", "kill:F3@1s"],
            "kill:F3@1s: F3 runs on host b, and the plant (host a) can signal only",
        ),
        (
            "paper-two-hosts.toml",
            vec!["--host", "b", "--run-id", "x5", "--fault", "stop:F3@1s"],
            "give --fault to `launch --host a`",
        ),
    ] {
        let out = ptswarm()
            .arg("launch")
            .arg(topology(topo))
            .arg("--out")
            .arg(&dir.0)
            .args(&args)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}: {}", text(&out));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(says), "{args:?}: {err}");
    }
    assert!(!dir.join("summary.json").exists());
}

/// Proves `ZENOH_RUNTIME` is read by Zenoh's own parser before anything starts: a value Zenoh
/// cannot parse (empty, or not RON) exits 2 naming the variable, with no process started and
/// no output written (Zenoh itself would panic in every child); a valid one runs.
#[test]
fn zenoh_runtime_env_is_checked_before_anything_starts_works() {
    let _guard = serial();
    let topo = topology("paper.toml");
    for (value, ok) in [
        ("", false),
        ("(rx: (worker_threads: many))", false),
        ("(rx: (worker_threads: 1))", true),
    ] {
        let dir = RunDir::new("mh-zrt");
        let run_id = unique_run_id("zrt");
        let out = launch_zenoh(&topo, &dir.0, &run_id, &["--duration", "0.2"])
            .env("ZENOH_RUNTIME", value)
            .output()
            .unwrap();
        if ok {
            assert!(out.status.success(), "{value:?}: {}", text(&out));
            assert_eq!(summary(&dir.0)["completed"], true);
        } else {
            assert_eq!(out.status.code(), Some(2), "{value:?}: {}", text(&out));
            let err = String::from_utf8_lossy(&out.stderr);
            assert!(err.contains("ZENOH_RUNTIME="), "{value:?}: {err}");
            assert!(!err.contains("panicked"), "{value:?}: {err}");
            assert!(!dir.join("summary.json").exists());
            let said = String::from_utf8_lossy(&out.stdout);
            assert!(!said.contains("plant pid"), "{value:?} started: {said}");
        }
        assert_clean(&run_id);
    }
}

/// Proves a scenario without `[[host]]` tables opens no Zenoh session at all: the launch of
/// the paper scenario logs none of the lines every Zenoh session logs when it opens ("Using
/// ZID", "Zenoh can be reached at").
#[test]
fn single_host_run_opens_no_zenoh_session_works() {
    let _guard = serial();
    let topo = topology("paper.toml");
    let dir = RunDir::new("mh-nozenoh");
    let run_id = unique_run_id("nozenoh");
    let out = ptswarm()
        .arg("launch")
        .arg(&topo)
        .arg("--out")
        .arg(&dir.0)
        .args(["--run-id", &run_id, "--no-report", "--duration", "0.5"])
        .env("RUST_LOG", "info")
        .output()
        .unwrap();
    assert!(out.status.success(), "launch failed: {}", text(&out));
    let said = text(&out);
    for zenoh_line in ["Using ZID", "Zenoh can be reached at"] {
        assert!(
            !said.contains(zenoh_line),
            "a Zenoh session was opened: {said}"
        );
    }
    assert_clean(&run_id);
}

/// A number of bench.json at `path` under `v`: present, finite, and positive.
fn positive(v: &serde_json::Value, path: &str) -> f64 {
    let x = v
        .pointer(path)
        .and_then(serde_json::Value::as_f64)
        .unwrap_or_else(|| panic!("bench.json lacks a number at {path}: {v}"));
    assert!(x.is_finite() && x > 0.0, "{path} = {x}");
    x
}

/// Proves `ptswarm bench --only multihost --quick` measures, in one run, every row of issue 11
/// point 7: the raw round trip between two test hosts over plain TCP and Zenoh, the paper
/// scenario with 0, 2 and 4 followers on the second host (and paced at 1 kHz with 2 there:
/// round and deadline misses; and with 4 there through a relay on each host), the tree split
/// over two hosts (directly, and through relays), and
/// the one-host iceoryx2 and all-Zenoh rows; each with plausible figures and the trace digest
/// of `ptswarm sim`; the three issue-11 targets computed; nothing left behind (no namespace of
/// the bench, no resource of any run). Speed is not asserted. Without root or network
/// namespaces the bench skips the rows over two hosts and says why (printed here); the
/// one-host rows are still checked.
#[test]
fn bench_multihost_quick_has_every_row_works() {
    let _guard = serial();
    let dir = RunDir::new("bench-mh");
    let child = ptswarm()
        .args(["bench", "--only", "multihost", "--quick", "--out"])
        .arg(&dir.0)
        .current_dir(repo())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let namespace = format!("bh{:05x}-", child.id() & 0xfffff);
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "bench failed: {}", text(&out));
    let said = text(&out);
    assert!(said.contains("## (f) Several hosts (issue 11)"), "{said}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("bench.json")).unwrap()).unwrap();
    let mh = &json["multihost"];
    assert_eq!(
        mh["failed"].as_array().unwrap().len(),
        0,
        "{}",
        mh["failed"]
    );
    let skipped = mh["skipped"].as_str();
    let mut want: Vec<(&str, &str, u64)> = vec![
        ("paper", "one host, iceoryx2", 0),
        ("paper", "one host, zenoh", 0),
        ("tree", "one host, iceoryx2", 0),
    ];
    match skipped {
        Some(why) => {
            println!("SKIPPED (the rows over two test hosts): {why}");
            assert!(said.contains("skipped"), "{said}");
            assert_eq!(mh["rtt"].as_array().unwrap().len(), 0);
        }
        None => {
            want.extend([
                ("paper", "two hosts", 0),
                ("paper", "two hosts", 2),
                ("paper", "two hosts", 4),
                ("paper", "two hosts, relays", 4),
                ("tree", "two hosts", 8), // the subtree under F2
                ("tree", "two hosts, relays", 8),
            ]);
            let rtt = mh["rtt"].as_array().unwrap();
            let kinds: Vec<&str> = rtt
                .iter()
                .map(|p| p["transport"].as_str().unwrap())
                .collect();
            assert_eq!(kinds, ["tcp", "zenoh"]);
            let paced = &mh["paced"];
            for k in ["/round/p50_us", "/round/p99_us", "/ticks"] {
                positive(paced, k);
            }
            assert_eq!(paced["n_followers"], 4, "{paced}");
            assert!(paced["deadline_misses"].is_u64(), "{paced}");
            assert!(
                said.contains("paced at 1000 Hz over the two hosts"),
                "{said}"
            );
            for i in 0..rtt.len() {
                for k in ["p50_us", "p99_us", "max_us"] {
                    positive(mh, &format!("/rtt/{i}/rtt/{k}"));
                }
                assert_eq!(mh["rtt"][i]["rtt"]["count"], 300, "quick: 300 round trips");
            }
        }
    }
    let runs = mh["runs"].as_array().unwrap();
    let got: Vec<(&str, &str, u64)> = runs
        .iter()
        .map(|r| {
            (
                r["scenario"].as_str().unwrap(),
                r["setup"].as_str().unwrap(),
                r["remote_followers"].as_u64().unwrap(),
            )
        })
        .collect();
    assert_eq!(got, want);
    let paper = sim_digest(&topology("paper.toml"), Some("1"));
    let tree = sim_digest(&dir.join("topologies/tree-16.toml"), Some("0.5"));
    for (i, r) in runs.iter().enumerate() {
        let f = &r["figures"];
        for k in ["round/p50_us", "round/p99_us", "ticks_per_s", "wall_time_s"] {
            positive(f, &format!("/{k}"));
        }
        assert!(f["ticks"].as_u64().unwrap() > 0, "run {i}: {f}");
        let n = if r["scenario"] == "paper" { 4 } else { 16 };
        assert_eq!(f["n_followers"], n, "run {i}");
        let digest = if r["scenario"] == "paper" {
            &paper
        } else {
            &tree
        };
        assert_eq!(f["trace_digest"].as_str(), Some(digest.as_str()), "run {i}");
        assert_eq!(r["digest_matches"], true, "run {i}");
        let run_id = f["run_id"].as_str().unwrap();
        assert_clean(run_id);
    }
    let targets = json["targets"].as_array().unwrap();
    for name in [
        "cross-host round (2 on host b)",
        "cross-host round (4 on host b)",
        "iceoryx2 vs all-Zenoh",
    ] {
        let t = targets
            .iter()
            .find(|t| t["name"] == name)
            .unwrap_or_else(|| panic!("no target {name:?}"));
        if skipped.is_some() && name.starts_with("cross-host") {
            assert!(t["value"].is_null() && t["met"].is_null(), "{t}");
            assert!(t["note"].as_str().unwrap().contains("skipped"), "{t}");
        } else {
            positive(t, "/value");
            assert!(t["met"].is_boolean(), "{t}");
        }
    }
    let list = Command::new("ip").args(["netns", "list"]).output();
    if let Ok(list) = list {
        let list = String::from_utf8_lossy(&list.stdout).to_string();
        assert!(!list.contains(&namespace), "namespaces left: {list}");
    }
}
