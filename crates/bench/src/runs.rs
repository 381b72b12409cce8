//! The child processes of a benchmark: the ping-pong server, `ptswarm launch`, `ptswarm topology
//! generate` and `cyclictest`, and those of the multihost part on test hosts (a launcher per
//! host, the ping-pong server and client); and reading their figures back.
//!
//! Every child gets its own run id (`b<pid>-<n>-<what>`), writes its stdout and stderr to
//! `<out>/logs/<what>.log`, is asked by the kernel to stop if the benchmark dies
//! (`PR_SET_PDEATHSIG`), and is stopped by PID (SIGTERM, then SIGKILL) if it overruns its time
//! or when [`BenchOptions::stop`] is raised (Ctrl-C).

use std::collections::BTreeMap;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use ptswarm_eval::latency::PacingReport;
use ptswarm_eval::{LatencyReport, LatencyStage};
use ptswarm_transport::WaitStrategy;
use serde_json::Value;

use crate::multihost::{host_address, TestHosts, HOSTS, RTT_PORT};
use crate::report::{
    CyclictestFigures, EventPingPongFigures, LockstepRun, PacedFigures, PingPongFigures, Stats,
};
use crate::{io_err, BenchError, BenchOptions, Progress};

/// One running child: what it is, the process, its log.
type Running = (String, Child, PathBuf);

/// The sequence number of the next run id, over every [`Ctx`] of this process: two benches in
/// one process (the tests) never share an id.
static RUN_SEQ: AtomicUsize = AtomicUsize::new(0);

/// What the benchmark's children share: the binary, the output directory and the settings.
pub(crate) struct Ctx<'a> {
    exe: PathBuf,
    out: PathBuf,
    logs: PathBuf,
    cyclictest: Option<PathBuf>,
    ping_iterations: usize,
    rt_priority: Option<i32>,
    stop: Option<Arc<AtomicBool>>,
    keep_traces: bool,
    _progress: std::marker::PhantomData<&'a Progress>,
}

/// The first executable file named `name` on `PATH`.
pub fn find_on_path(name: &str) -> Option<PathBuf> {
    use std::os::unix::fs::PermissionsExt;
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .chain(["/usr/sbin", "/usr/bin", "/sbin", "/bin"].map(PathBuf::from))
        .map(|d| d.join(name))
        .find(|p| {
            std::fs::metadata(p).is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
        })
}

/// Reads a JSON file.
pub fn read_json(path: &Path) -> Result<Value, BenchError> {
    let text = std::fs::read_to_string(path).map_err(io_err("cannot read", path))?;
    serde_json::from_str(&text).map_err(|e| BenchError::Parse {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })
}

/// The number at `keys` in `v`, or a parse error naming `path` and the keys.
fn num(v: &Value, keys: &[&str], path: &Path) -> Result<f64, BenchError> {
    keys.iter()
        .fold(v, |v, k| &v[*k])
        .as_f64()
        .filter(|x| x.is_finite())
        .ok_or_else(|| BenchError::Parse {
            path: path.to_path_buf(),
            reason: format!("no number at {}", keys.join(".")),
        })
}

/// Reads a run's `latency.json` (the eval crate's [`LatencyReport`]).
fn read_latency(path: &Path) -> Result<LatencyReport, BenchError> {
    LatencyReport::read(path).map_err(|e| BenchError::Parse {
        path: path.to_path_buf(),
        // The error's own text names the path again.
        reason: std::error::Error::source(&e).map_or_else(|| e.to_string(), |s| s.to_string()),
    })
}

/// The bench's [`Stats`] of latency.json's statistics `s` (named `what` in an error): every
/// figure must be there, which it is when the histogram has samples.
fn stats(s: &ptswarm_eval::Stats, what: &str, path: &Path) -> Result<Stats, BenchError> {
    let figure = |x: Option<f64>, name: &str| {
        x.filter(|x| x.is_finite())
            .ok_or_else(|| BenchError::Parse {
                path: path.to_path_buf(),
                reason: format!("no number at {what}.{name} ({} samples)", s.count),
            })
    };
    Ok(Stats {
        count: s.count,
        mean_us: figure(s.mean, "mean")?,
        p50_us: figure(s.p50, "p50")?,
        p90_us: figure(s.p90, "p90")?,
        p99_us: figure(s.p99, "p99")?,
        max_us: figure(s.max, "max")?,
    })
}

/// latency.json's `pacing`, which a paced run has.
fn pacing<'r>(lat: &'r LatencyReport, path: &Path) -> Result<&'r PacingReport, BenchError> {
    lat.pacing.as_ref().ok_or_else(|| BenchError::Parse {
        path: path.to_path_buf(),
        reason: "no pacing section (not a paced run)".into(),
    })
}

impl<'a> Ctx<'a> {
    pub(crate) fn new(opts: &BenchOptions, _progress: &'a Progress) -> Result<Self, BenchError> {
        // Absolute paths: the children on test hosts run in other mount namespaces, where
        // nsenter starts them in `/`.
        let out = std::fs::canonicalize(&opts.out).map_err(io_err("cannot resolve", &opts.out))?;
        let logs = out.join("logs");
        std::fs::create_dir_all(&logs).map_err(io_err("cannot create", &logs))?;
        Ok(Self {
            exe: std::fs::canonicalize(&opts.exe).map_err(io_err("cannot resolve", &opts.exe))?,
            out,
            logs,
            cyclictest: opts
                .cyclictest
                .clone()
                .or_else(|| find_on_path("cyclictest")),
            ping_iterations: opts.sizes.ping_iterations,
            rt_priority: opts.jitter_rt_priority,
            stop: opts.stop.clone(),
            keep_traces: opts.keep_traces,
            _progress: std::marker::PhantomData,
        })
    }

    /// Removes the [`TRACE_FILES`](crate::TRACE_FILES) of run directory `dir`, whose figures
    /// were read, unless the traces are kept.
    fn prune(&self, dir: &Path) {
        if !self.keep_traces {
            for name in crate::TRACE_FILES {
                let _ = std::fs::remove_file(dir.join(name));
            }
        }
    }

    fn run_id(&self, what: &str) -> String {
        let n = RUN_SEQ.fetch_add(1, Ordering::Relaxed);
        let mut id = format!("b{}-{n}-{what}", std::process::id());
        id.truncate(ptswarm_msgs::MAX_RUN_ID_LEN);
        id
    }

    fn spawn(
        &self,
        what: &str,
        program: &Path,
        args: &[String],
    ) -> Result<(Child, PathBuf), BenchError> {
        self.spawn_with(what, program, args, &[])
    }

    /// [`Ctx::spawn`] with `env` added to the child's environment.
    fn spawn_with(
        &self,
        what: &str,
        program: &Path,
        args: &[String],
        env: &[(&str, String)],
    ) -> Result<(Child, PathBuf), BenchError> {
        let log = self.logs.join(format!("{what}.log"));
        let file = std::fs::File::create(&log).map_err(io_err("cannot create", &log))?;
        let err = file.try_clone().map_err(io_err("cannot reopen", &log))?;
        let mut cmd = Command::new(program);
        cmd.args(args).stdin(Stdio::null()).stdout(file).stderr(err);
        cmd.envs(env.iter().map(|(k, v)| (k, v)));
        // SAFETY: prctl is async-signal-safe; it only asks the kernel to SIGTERM the child when
        // the benchmark dies, so no child outlives it.
        unsafe {
            cmd.pre_exec(|| {
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
                Ok(())
            });
        }
        let child = cmd.spawn().map_err(|source| BenchError::Spawn {
            what: what.to_string(),
            source,
        })?;
        Ok((child, log))
    }

    /// True once the benchmark was asked to stop ([`BenchOptions::stop`]).
    pub(crate) fn stopped(&self) -> bool {
        self.stop.as_ref().is_some_and(|s| s.load(Ordering::SeqCst))
    }

    /// Waits for `child` up to `timeout`; stops it by PID when it overruns.
    fn finish(
        &self,
        what: &str,
        child: Child,
        log: PathBuf,
        timeout: Duration,
    ) -> Result<(), BenchError> {
        self.finish_all(vec![(what.to_string(), child, log)], timeout)
    }

    /// Waits for every child up to `timeout`. When one fails, overruns, or the benchmark is
    /// stopped, stops the others by PID and reports the first failure.
    fn finish_all(&self, mut running: Vec<Running>, timeout: Duration) -> Result<(), BenchError> {
        let give_up = Instant::now() + timeout;
        let mut failure = None;
        while failure.is_none() && !running.is_empty() {
            // Before the exit statuses: a Ctrl-C reaches the children too, and their failing
            // exits are the stop's, not failures of their own.
            let stopped = self.stopped();
            let mut k = 0;
            while k < running.len() {
                let (what, child, log) = &mut running[k];
                match child.try_wait() {
                    Ok(Some(status)) => {
                        // Reaped: off the list, so that it is never signalled by PID again.
                        let e = if stopped {
                            Some(BenchError::Stopped { what: what.clone() })
                        } else if status.success() {
                            None
                        } else {
                            Some(BenchError::Child {
                                what: what.clone(),
                                status: status.to_string(),
                                log: log.clone(),
                            })
                        };
                        running.swap_remove(k);
                        if e.is_some() {
                            failure = e;
                            break;
                        }
                    }
                    Ok(None) if stopped => {
                        failure = Some(BenchError::Stopped { what: what.clone() });
                        break;
                    }
                    Ok(None) if Instant::now() < give_up => k += 1,
                    _ => {
                        failure = Some(BenchError::Child {
                            what: what.clone(),
                            status: format!("timed out after {timeout:?}"),
                            log: log.clone(),
                        });
                        break;
                    }
                }
            }
            if failure.is_none() && !running.is_empty() {
                std::thread::sleep(Duration::from_millis(20));
            }
        }
        for (_, child, _) in &mut running {
            stop(child);
        }
        failure.map_or(Ok(()), Err)
    }

    /// (a) One raw ping-pong: the server as a child, the client here.
    pub(crate) fn ping_pong(
        &self,
        transport: &str,
        wait: &str,
    ) -> Result<PingPongFigures, BenchError> {
        let what = format!("pingpong-{transport}-{wait}");
        let run_id = self.run_id(&format!("pp-{transport}-{wait}"));
        let strategy: WaitStrategy =
            wait.parse()
                .map_err(
                    |e: ptswarm_transport::ParseWaitStrategyError| BenchError::PingPong {
                        transport: transport.into(),
                        wait: wait.into(),
                        reason: e.to_string(),
                    },
                )?;
        let args: Vec<String> = [
            "ping-pong-server",
            "--run-id",
            &run_id,
            "--wait",
            wait,
            "--transport",
            transport,
        ]
        .map(String::from)
        .to_vec();
        let (mut child, log) = self.spawn(&what, &self.exe, &args)?;
        let rtts = transport
            .parse::<ptswarm_transports::TransportKind>()
            .map_err(|e| e.to_string())
            .and_then(|kind| {
                ptswarm_transports::ping_pong_client(kind, &run_id, strategy, self.ping_iterations)
                    .map_err(|e| e.to_string())
            });
        let rtts = match rtts {
            Ok(r) => r,
            Err(e) => {
                stop(&mut child);
                return Err(BenchError::PingPong {
                    transport: transport.into(),
                    wait: wait.into(),
                    reason: e,
                });
            }
        };
        self.finish(&what, child, log, Duration::from_secs(10))?;
        Ok(PingPongFigures::from_rtts(transport, wait, &rtts))
    }

    /// (e) One event-only ping-pong over `kind` (both sides `blocking_wait`), with
    /// `/dev/cpu_dma_latency` held at 0 by this process while it lasts when `dma_latency`.
    pub(crate) fn event_ping_pong(
        &self,
        kind: crate::event::EventKind,
        dma_latency: bool,
    ) -> Result<EventPingPongFigures, BenchError> {
        let what = format!("event-pingpong-{}-dma-{dma_latency}", kind.as_str());
        let run_id = self.run_id(&format!("ev{}", kind.as_str()));
        let held = dma_latency.then(hold_dma_latency);
        let dma = match &held {
            None => "off".to_string(),
            Some(Ok(_)) => "held at 0".to_string(),
            Some(Err(e)) => format!("not permitted ({e})"),
        };
        let args: Vec<String> = [
            "event-ping-pong-server",
            "--run-id",
            &run_id,
            "--kind",
            kind.as_str(),
        ]
        .map(String::from)
        .to_vec();
        let (mut child, log) = self.spawn(&what, &self.exe, &args)?;
        let rtts = match crate::event::event_ping_pong_client(kind, &run_id, self.ping_iterations) {
            Ok(r) => r,
            Err(reason) => {
                stop(&mut child);
                return Err(BenchError::PingPong {
                    transport: kind.as_str().into(),
                    wait: "blocking_wait".into(),
                    reason,
                });
            }
        };
        self.finish(&what, child, log, Duration::from_secs(10))?;
        drop(held);
        let p = PingPongFigures::from_rtts(kind.as_str(), "blocking_wait", &rtts);
        Ok(EventPingPongFigures {
            kind: kind.as_str().into(),
            dma_latency: dma,
            rtt: p.rtt,
            min_us: p.min_us,
        })
    }

    /// (b), (c) One `ptswarm launch` in lock-step; its round and stage figures.
    pub(crate) fn lockstep(
        &self,
        topology: &Path,
        transport: &str,
        wait: &str,
        secs: f64,
        name: &str,
    ) -> Result<LockstepRun, BenchError> {
        self.lockstep_with(topology, transport, wait, secs, name, &[])
    }

    /// [`Ctx::lockstep`] with `extra` arguments to `ptswarm launch` (e.g. `--pin`).
    pub(crate) fn lockstep_with(
        &self,
        topology: &Path,
        transport: &str,
        wait: &str,
        secs: f64,
        name: &str,
        extra: &[&str],
    ) -> Result<LockstepRun, BenchError> {
        let dir = self.out.join("runs").join(name);
        let _ = std::fs::remove_dir_all(&dir);
        let run_id = self.run_id(name);
        let mut args = launch_args(topology, &dir, &run_id, wait, "max", secs, Some(transport));
        args.extend(extra.iter().map(|a| a.to_string()));
        let (child, log) = self.spawn(name, &self.exe, &args)?;
        // Spinning swarms on few cores run far slower than real time: be generous.
        self.finish(
            name,
            child,
            log,
            Duration::from_secs_f64(120.0 + secs * 60.0),
        )?;
        let run = read_lockstep(&dir, name, &run_id, transport, wait, secs)?;
        self.prune(&dir);
        Ok(run)
    }

    /// (f) One lock-step run of a scenario with `[[host]]` tables over the test hosts `on`
    /// (the plant's host first): one `ptswarm launch --host` per host with a shared run id,
    /// the plant's host started last; its figures from the plant's host's directory
    /// (`runs/<name>/<host>/`). Transport `routed`.
    pub(crate) fn lockstep_hosts(
        &self,
        hosts: &TestHosts,
        on: &[&str],
        topology: &Path,
        wait: &str,
        secs: f64,
        name: &str,
    ) -> Result<LockstepRun, BenchError> {
        let dir = self.out.join("runs").join(name);
        let run_id = self.run_id(name);
        self.launch_on_hosts(
            hosts,
            on,
            &dir,
            name,
            |host_dir| launch_args(topology, host_dir, &run_id, wait, "max", secs, None),
            Duration::from_secs_f64(120.0 + secs * 60.0),
        )?;
        let run = read_lockstep(&dir.join(on[0]), name, &run_id, "routed", wait, secs)?;
        for host in on {
            self.prune(&dir.join(host));
        }
        Ok(run)
    }

    /// (f) The raw round trip between test hosts `a` (client) and `b` (server) over `kind`:
    /// `tcp` (plain TCP, [`crate::tcp`]) or `zenoh` (the Zenoh backend's ping-pong with
    /// `wait`, each side's session listening on its host's address).
    pub(crate) fn rtt_between(
        &self,
        hosts: &TestHosts,
        kind: &str,
        wait: &str,
    ) -> Result<PingPongFigures, BenchError> {
        let what = format!("rtt-{kind}");
        let run_id = self.run_id(&what);
        let (a, b) = (host_address(0), host_address(1));
        let result = self.logs.join(format!("{what}.json"));
        let _ = std::fs::remove_file(&result);
        let common: Vec<String> = ["--run-id", &run_id, "--wait", wait]
            .map(String::from)
            .into();
        let (mut server, mut client) = (common.clone(), common);
        server.insert(0, "ping-pong-server".into());
        client.insert(0, "ping-pong-client".into());
        client.extend([
            "--iterations".into(),
            self.ping_iterations.to_string(),
            "--out".into(),
            result.display().to_string(),
        ]);
        let (mut server_env, mut client_env) = (Vec::new(), Vec::new());
        match kind {
            "tcp" => {
                let at = format!("{b}:{}", RTT_PORT + 1);
                for side in [&mut server, &mut client] {
                    side.extend(["--tcp".to_string(), at.clone()]);
                }
            }
            _ => {
                for side in [&mut server, &mut client] {
                    side.extend(["--transport".to_string(), kind.to_string()]);
                }
                let plan = |host: &str, own: &str, connect: Vec<String>| {
                    ptswarm_transport_zenoh::Plan {
                        host: host.into(),
                        listen: vec![format!("tcp/{own}:{RTT_PORT}")],
                        connect,
                        lease_ms: ptswarm_transport_zenoh::DEFAULT_LEASE_MS,
                        // As a role's link to another role: one sample at a time.
                        batch: false,
                    }
                    .to_env()
                };
                server_env = plan(HOSTS[1], &b, Vec::new());
                client_env = plan(HOSTS[0], &a, vec![format!("tcp/{b}:{RTT_PORT}")]);
            }
        }
        let (program, server) = hosts.exec(HOSTS[1], &self.exe, &server);
        let server_what = format!("{what}-server");
        let (mut s, slog) = self.spawn_with(&server_what, &program, &server, &server_env)?;
        let (program, client) = hosts.exec(HOSTS[0], &self.exe, &client);
        let client_what = format!("{what}-client");
        let (c, clog) = match self.spawn_with(&client_what, &program, &client, &client_env) {
            Ok(c) => c,
            Err(e) => {
                stop(&mut s);
                return Err(e);
            }
        };
        self.finish_all(
            vec![(client_what, c, clog), (server_what, s, slog)],
            Duration::from_secs(60 + self.ping_iterations as u64 / 500),
        )?;
        let j = read_json(&result)?;
        let rtts: Vec<u64> = j["rtts_ns"]
            .as_array()
            .map(|a| a.iter().filter_map(Value::as_u64).collect())
            .unwrap_or_default();
        if rtts.is_empty() {
            return Err(BenchError::Parse {
                path: result,
                reason: "no round trips (rtts_ns)".into(),
            });
        }
        let wait = if kind == "tcp" { "blocking read" } else { wait };
        Ok(PingPongFigures::from_rtts(kind, wait, &rtts))
    }

    /// The directory of the generated topologies (created).
    pub(crate) fn topologies(&self) -> Result<PathBuf, BenchError> {
        let dir = self.out.join("topologies");
        std::fs::create_dir_all(&dir).map_err(io_err("cannot create", &dir))?;
        Ok(dir)
    }

    /// (c) A generated tree topology with `n` followers.
    pub(crate) fn generate_tree(&self, n: usize) -> Result<PathBuf, BenchError> {
        let file = self.topologies()?.join(format!("tree-{n}.toml"));
        let what = format!("topology-tree-{n}");
        let args: Vec<String> = vec![
            "topology".into(),
            "generate".into(),
            "--kind".into(),
            "tree".into(),
            "--n".into(),
            n.to_string(),
            "--out".into(),
            file.display().to_string(),
        ];
        let (child, log) = self.spawn(&what, &self.exe, &args)?;
        self.finish(&what, child, log, Duration::from_secs(30))?;
        Ok(file)
    }

    /// (d) A scenario paced at `rate_hz` with `wait`, `/dev/cpu_dma_latency` held at 0 when
    /// `dma_latency`: tick-start lateness, deadline misses, CPU per tick.
    pub(crate) fn paced(
        &self,
        name: &str,
        topology: &Path,
        secs: f64,
        rate_hz: f64,
        wait: &str,
        dma_latency: bool,
    ) -> Result<PacedFigures, BenchError> {
        self.paced_with(name, topology, secs, rate_hz, wait, dma_latency, &[])
    }

    /// [`Ctx::paced`] with `extra` arguments to `ptswarm launch` (e.g. `--pin`).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn paced_with(
        &self,
        name: &str,
        topology: &Path,
        secs: f64,
        rate_hz: f64,
        wait: &str,
        dma_latency: bool,
        extra: &[&str],
    ) -> Result<PacedFigures, BenchError> {
        let dir = self.out.join("runs").join(name);
        let _ = std::fs::remove_dir_all(&dir);
        let run_id = self.run_id(name);
        let rate = format!("{rate_hz}");
        let mut args = launch_args(topology, &dir, &run_id, wait, &rate, secs, Some("iceoryx2"));
        args.extend(extra.iter().map(|a| a.to_string()));
        if let (Some(p), false) = (self.rt_priority, extra.contains(&"--rt-priority")) {
            args.extend(["--rt-priority".into(), p.to_string()]);
        }
        if !dma_latency {
            args.push("--no-dma-latency".into());
        }
        let (child, log) = self.spawn(name, &self.exe, &args)?;
        self.finish(
            name,
            child,
            log,
            Duration::from_secs_f64(120.0 + secs * 10.0),
        )?;
        let figures = self.read_paced(name, &dir, &dir, secs, rate_hz, wait)?;
        self.prune(&dir);
        Ok(figures)
    }

    /// (f) A scenario paced at `rate_hz` over the test hosts `on` (the first runs the plant),
    /// each host's `ptswarm launch --host` with the wait `launch` picks (`auto`) and the
    /// scheduling it gives (or `--rt-priority` of the bench).
    pub(crate) fn paced_hosts(
        &self,
        hosts: &TestHosts,
        on: &[&str],
        topology: &Path,
        secs: f64,
        rate_hz: f64,
        name: &str,
    ) -> Result<PacedFigures, BenchError> {
        let dir = self.out.join("runs").join(name);
        let run_id = self.run_id(name);
        let rate = format!("{rate_hz}");
        let wait = crate::DEFAULT_WAIT;
        self.launch_on_hosts(
            hosts,
            on,
            &dir,
            name,
            |host_dir| {
                let mut args = launch_args(topology, host_dir, &run_id, wait, &rate, secs, None);
                if let Some(p) = self.rt_priority {
                    args.extend(["--rt-priority".into(), p.to_string()]);
                }
                args
            },
            Duration::from_secs_f64(120.0 + secs * 10.0),
        )?;
        let plant_dir = dir.join(on[0]);
        let figures = self.read_paced(name, &dir, &plant_dir, secs, rate_hz, wait)?;
        for host in on {
            self.prune(&dir.join(host));
        }
        Ok(figures)
    }

    /// Runs `ptswarm launch --host` on each test host of `on` (the others first: the first
    /// runs the plant), the arguments of each from `args` of its directory under `dir`, and
    /// waits for all of them (at most `timeout`).
    fn launch_on_hosts(
        &self,
        hosts: &TestHosts,
        on: &[&str],
        dir: &Path,
        name: &str,
        args: impl Fn(&Path) -> Vec<String>,
        timeout: Duration,
    ) -> Result<(), BenchError> {
        let _ = std::fs::remove_dir_all(dir);
        let mut running: Vec<Running> = Vec::new();
        for host in on.iter().rev() {
            let host_dir = dir.join(host);
            std::fs::create_dir_all(&host_dir).map_err(io_err("cannot create", &host_dir))?;
            let mut args = args(&host_dir);
            args.extend(["--host", host].map(String::from));
            let (program, args) = hosts.exec(host, &self.exe, &args);
            let what = format!("{name}-{host}");
            match self.spawn(&what, &program, &args) {
                Ok((child, log)) => running.push((what, child, log)),
                Err(e) => {
                    for (_, child, _) in &mut running {
                        stop(child);
                    }
                    return Err(e);
                }
            }
        }
        self.finish_all(running, timeout)
    }

    /// The figures of paced run `name` (directory `dir`) from the plant's `latency.json` and
    /// `summary.json` in `plant_dir`.
    fn read_paced(
        &self,
        name: &str,
        dir: &Path,
        plant_dir: &Path,
        secs: f64,
        rate_hz: f64,
        wait: &str,
    ) -> Result<PacedFigures, BenchError> {
        let path = plant_dir.join("latency.json");
        let lat = read_latency(&path)?;
        let sum = read_json(&plant_dir.join("summary.json"))?;
        let p = pacing(&lat, &path)?;
        let (ticks, deadline_misses) = (p.ticks, p.deadline_misses);
        let round = stats(&p.round, "pacing.round", &path)?;
        let round_p99 = round.p99_us;
        Ok(PacedFigures {
            name: name.to_string(),
            wait: crate::resolved_wait(wait, lat.follower_order.len(), Some(rate_hz), false),
            n_followers: lat.follower_order.len(),
            dma_latency: sum["dma_latency"].as_str().unwrap_or("unknown").to_string(),
            cpu_per_tick_us: sum["cpu"]["per_tick_us"].as_f64(),
            cpu_cores: sum["cpu"]["cores"].as_f64(),
            host_steal_ms: sum["cpu"]["host_steal_ms"].as_u64(),
            miss_pct: if ticks > 0 {
                100.0 * deadline_misses as f64 / ticks as f64
            } else {
                0.0
            },
            rate_hz,
            duration_s: secs,
            ticks,
            start_late: stats(&p.start_late, "pacing.start_late", &path)?,
            early_starts: p.early_starts,
            round,
            deadline_misses,
            skipped_periods: p.skipped_periods,
            overrun: sum["overrun"].as_str().unwrap_or("unknown").to_string(),
            // What the swarm ran under (`launch` picks SCHED_FIFO for a small paced swarm
            // when permitted), else what was asked for.
            sched: sum["scheduling"]
                .as_str()
                .map_or_else(|| sched_name(self.rt_priority), str::to_owned),
            repeats: vec![round_p99],
            dir: dir.to_path_buf(),
        })
    }

    /// (d) cyclictest at the same interval for the same number of loops, one thread under the
    /// scheduling policy of the paced swarm it is compared with (`sched`, a
    /// [`PacedFigures::sched`](crate::report::PacedFigures)), holding `/dev/cpu_dma_latency`
    /// at 0 as the swarm does (its default) or not (`--laptop`) when `dma_latency` is false;
    /// `None` when it is not installed. `name` names its log.
    pub(crate) fn cyclictest(
        &self,
        name: &str,
        secs: f64,
        rate_hz: f64,
        dma_latency: bool,
        sched: &str,
    ) -> Result<Option<CyclictestFigures>, BenchError> {
        let rt_priority = fifo_priority(sched);
        let Some(exe) = self.cyclictest.clone() else {
            return Ok(None);
        };
        let interval_us = (1e6 / rate_hz).round() as u64;
        let loops = (secs * rate_hz).round().max(1.0) as u64;
        let prio = rt_priority.unwrap_or(0).to_string();
        let mut args: Vec<String> = [
            "-q",
            "-p",
            &prio,
            "-t",
            "1",
            "-i",
            &interval_us.to_string(),
            "-l",
            &loops.to_string(),
            "-h",
            "20000",
        ]
        .map(String::from)
        .to_vec();
        if !dma_latency {
            args.push("--laptop".into());
        }
        let (child, log) = self.spawn(name, &exe, &args)?;
        self.finish(
            name,
            child,
            log.clone(),
            Duration::from_secs_f64(60.0 + secs * 3.0),
        )?;
        let text = std::fs::read_to_string(&log).map_err(io_err("cannot read", &log))?;
        let command = format!("{} {}", exe.display(), args.join(" "));
        parse_cyclictest(&text, command, interval_us, loops)
            .map(|mut c| {
                c.sched = sched_name(rt_priority);
                Some(c)
            })
            .ok_or_else(|| BenchError::Parse {
                path: log,
                reason: "no histogram in cyclictest's output".into(),
            })
    }
}

/// Holds `/dev/cpu_dma_latency` at 0 µs while the returned file is open (the kernel drops
/// the request on close).
fn hold_dma_latency() -> std::io::Result<std::fs::File> {
    use std::io::Write;
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/cpu_dma_latency")?;
    f.write_all(&0i32.to_ne_bytes())?;
    Ok(f)
}

/// The priority of `SCHED_FIFO <p>` (the start of a [`PacedFigures::sched`](crate::report::PacedFigures));
/// `None` for any other policy.
pub(crate) fn fifo_priority(sched: &str) -> Option<i32> {
    sched
        .strip_prefix("SCHED_FIFO ")
        .and_then(|r| r.split_whitespace().next())
        .and_then(|p| p.parse().ok())
}

fn sched_name(rt_priority: Option<i32>) -> String {
    rt_priority.map_or("SCHED_OTHER".into(), |p| format!("SCHED_FIFO {p}"))
}

/// Stops a child by PID: SIGTERM (the launcher forwards it), SIGKILL after 2 s.
fn stop(child: &mut Child) {
    let pid = child.id() as i32;
    // SAFETY: kill(2) on the PID of a child we spawned and have not reaped.
    unsafe {
        libc::kill(pid, libc::SIGTERM);
    }
    let give_up = Instant::now() + Duration::from_secs(2);
    while Instant::now() < give_up {
        if matches!(child.try_wait(), Ok(Some(_))) {
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = child.kill();
    let _ = child.wait();
}

fn launch_args(
    topology: &Path,
    dir: &Path,
    run_id: &str,
    wait: &str,
    rate: &str,
    secs: f64,
    transport: Option<&str>,
) -> Vec<String> {
    let mut args: Vec<String> = vec![
        "launch".into(),
        topology.display().to_string(),
        "--out".into(),
        dir.display().to_string(),
        "--run-id".into(),
        run_id.into(),
        "--wait".into(),
        wait.into(),
        "--rate".into(),
        rate.into(),
        "--duration".into(),
        format!("{secs}"),
        "--no-report".into(),
    ];
    if let Some(t) = transport {
        args.extend(["--transport".into(), t.into()]);
    }
    if rate == "max" {
        args.extend(["--tick-timeout-ms".into(), LOCKSTEP_TICK_TIMEOUT_MS.into()]);
    }
    args
}

/// The tick timeout of the lock-step rows (ms): they measure figures, not fault detection, and
/// a host that stalls the swarm for half a second (steal on a shared VM) must not make a
/// follower look hung and change the row's trace. Paced rows keep the scenario's.
const LOCKSTEP_TICK_TIMEOUT_MS: &str = "10000";

/// Reads the figures of a finished lock-step run directory (run `run_id`).
pub fn read_lockstep(
    dir: &Path,
    name: &str,
    run_id: &str,
    transport: &str,
    wait: &str,
    secs: f64,
) -> Result<LockstepRun, BenchError> {
    let lpath = dir.join("latency.json");
    let spath = dir.join("summary.json");
    let lat = read_latency(&lpath)?;
    let sum = read_json(&spath)?;
    let wall = num(&sum, &["wall_time_s"], &spath)?;
    let ticks = sum["ticks"].as_u64().unwrap_or(0);
    let dt = sum["dt"].as_f64().unwrap_or(0.001);
    // The steady rate (after start-up, before the outputs are written) when the plant gives
    // it, else over the plant's whole wall time.
    let ticks_per_s = match sum["cpu"]["ticks_per_s"].as_f64() {
        Some(r) if r > 0.0 => r,
        _ if wall > 0.0 => ticks as f64 / wall,
        _ => 0.0,
    };
    let mut stages = BTreeMap::new();
    let mut cdf = BTreeMap::new();
    for stage in &lat.stages {
        let name = stage.name();
        if let Some(Ok(st)) = lat.overall.get(stage).map(|s| stats(s, name, &lpath)) {
            stages.insert(name.to_string(), st);
        }
        cdf.insert(
            name.to_string(),
            lat.cdf.get(stage).cloned().unwrap_or_default(),
        );
    }
    let round = lat
        .overall
        .get(&LatencyStage::Round)
        .ok_or_else(|| BenchError::Parse {
            path: lpath.clone(),
            reason: "no overall.round".into(),
        })
        .and_then(|s| stats(s, "overall.round", &lpath))?;
    Ok(LockstepRun {
        trace_digest: sum["trace_digest"].as_str().map(str::to_owned),
        cpu_per_tick_us: sum["cpu"]["per_tick_us"].as_f64(),
        cpu_cores: sum["cpu"]["cores"].as_f64(),
        name: name.to_string(),
        run_id: run_id.to_string(),
        transport: transport.to_string(),
        wait: crate::resolved_wait(wait, lat.follower_order.len(), None, transport == "routed"),
        n_followers: lat.follower_order.len(),
        duration_s: secs,
        ticks,
        wall_time_s: wall,
        ticks_per_s,
        real_time_factor: ticks_per_s * dt,
        round,
        stages,
        cdf,
        repeats: vec![ticks_per_s],
        dir: dir.to_path_buf(),
    })
}

/// Parses cyclictest's `-q -h` output: the histogram (`bucket_us count` lines) and the
/// `# Min/Avg/Max Latencies` lines.
pub fn parse_cyclictest(
    text: &str,
    command: String,
    interval_us: u64,
    loops: u64,
) -> Option<CyclictestFigures> {
    let mut hist: Vec<(u64, u64)> = Vec::new();
    let mut min = None;
    let mut avg = None;
    let mut max = None;
    let mut overflows = 0;
    for line in text.lines() {
        let line = line.trim();
        let field = |prefix: &str| {
            line.strip_prefix(prefix)
                .and_then(|r| r.split_whitespace().next())
                .and_then(|v| v.parse::<f64>().ok())
        };
        if let Some(v) = field("# Min Latencies:") {
            min = Some(v);
        } else if let Some(v) = field("# Avg Latencies:") {
            avg = Some(v);
        } else if let Some(v) = field("# Max Latencies:") {
            max = Some(v);
        } else if let Some(v) = field("# Histogram Overflows:") {
            overflows = v as u64;
        } else if !line.starts_with('#') {
            let mut it = line.split_whitespace();
            if let (Some(b), Some(c)) = (it.next(), it.next()) {
                if let (Ok(b), Ok(c)) = (b.parse::<u64>(), c.parse::<u64>()) {
                    hist.push((b, c));
                }
            }
        }
    }
    let total: u64 = hist.iter().map(|(_, c)| c).sum::<u64>() + overflows;
    let over_1ms = hist
        .iter()
        .filter(|(b, _)| *b > 1000)
        .map(|(_, c)| c)
        .sum::<u64>()
        + overflows;
    if total == 0 {
        return None;
    }
    let max_us = max?;
    let quantile = |q: f64| {
        let want = (q * total as f64).ceil() as u64;
        let mut seen = 0;
        for (b, c) in &hist {
            seen += c;
            if seen >= want {
                return *b as f64;
            }
        }
        max_us
    };
    Some(CyclictestFigures {
        command,
        interval_us,
        loops,
        samples: total,
        min_us: min.unwrap_or(0.0),
        mean_us: avg.unwrap_or(0.0),
        p50_us: quantile(0.5),
        p99_us: quantile(0.99),
        max_us,
        overflows,
        over_1ms,
        sched: "SCHED_OTHER".into(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_cyclictest_quantiles_works() {
        let mut text = String::from("# Histogram\n");
        for b in 0..100u64 {
            text.push_str(&format!("{b:06} {:06}\n", if b < 10 { 0 } else { 10 }));
        }
        text.push_str("# Total: 000000900\n# Min Latencies: 00010\n# Avg Latencies: 00054\n# Max Latencies: 00099\n# Histogram Overflows: 00000\n");
        let sut = parse_cyclictest(&text, "x".into(), 1000, 900).unwrap();
        assert_eq!(sut.samples, 900);
        assert_eq!(sut.min_us, 10.0);
        assert_eq!(sut.max_us, 99.0);
        assert_eq!(sut.p50_us, 54.0);
        assert_eq!(sut.p99_us, 99.0);
        assert_eq!(sut.over_1ms, 0);
        assert!(parse_cyclictest("nothing", "x".into(), 1000, 1).is_none());
    }

    /// A run without a single round (its latency.json written by the eval crate's builder,
    /// as a plant writes it) is refused, naming the file and the figure; a paced figure asked
    /// of a lock-step run names the missing section.
    #[test]
    fn read_lockstep_refuses_a_run_without_rounds_works() {
        let dir = std::env::temp_dir().join(format!("ptswarm-bench-read-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let lat = ptswarm_eval::LatencyBuilder::new(vec!["F1".into(), "F2".into()]).finish();
        std::fs::write(dir.join("latency.json"), serde_json::to_vec(&lat).unwrap()).unwrap();
        std::fs::write(
            dir.join("summary.json"),
            r#"{"wall_time_s": 1.0, "ticks": 0}"#,
        )
        .unwrap();
        let err = read_lockstep(&dir, "r", "id", "iceoryx2", "hybrid", 1.0).unwrap_err();
        let text = err.to_string();
        assert!(text.contains("latency.json"), "{text}");
        assert!(text.contains("overall.round.mean (0 samples)"), "{text}");
        let lpath = dir.join("latency.json");
        let read = read_latency(&lpath).unwrap();
        assert_eq!(read.follower_order, ["F1", "F2"]);
        let err = pacing(&read, &lpath).unwrap_err().to_string();
        assert!(err.contains("no pacing section"), "{err}");
        std::fs::write(&lpath, "{").unwrap();
        let err = read_lockstep(&dir, "r", "id", "iceoryx2", "hybrid", 1.0).unwrap_err();
        assert!(matches!(err, BenchError::Parse { .. }), "{err}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
