//! Unit tests of the role state machines: a whole swarm in one process, one thread per role,
//! over the transport's in-process backend. Faults are injected at exact ticks by an injector
//! that kills, hangs or resumes in-process peers (or starts a replacement follower), so every
//! fault path of the plant, the leader and the followers runs in milliseconds, without
//! processes, files other than the plant's outputs, or shared memory.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use ptswarm_msgs::{ClockMsg, CmdMsg, Role, ShareMsg, StateMsg, TelemetryMsg};
use ptswarm_scenario::{Neighbour, Scenario};
use ptswarm_transport::inproc::{self, InProcess};
use ptswarm_transport::{
    DropCounters, Follower, FollowerTransport, Leader, LeaderTransport, Plant, PlantTransport,
    RecvError, TransportError, WaitStrategy,
};

use super::{
    run_follower, run_leader, run_plant, system_clock, Overrun, PeerOptions, PlantOptions,
};
use crate::faults::{parse_fault, FaultInjector, FaultKind, FaultSpec, FaultTarget};
use crate::RunError;

/// The plant's tick timeout in these tests (followers drop a silent neighbour after half).
const TICK_TIMEOUT: Duration = Duration::from_millis(200);

fn paper(duration: f64) -> Scenario {
    let mut s = Scenario::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../topologies/paper.toml"
    ))
    .unwrap();
    s.duration = duration;
    s
}

/// A run id and output directory unique to this test; the directory is removed on drop.
struct TestRun {
    id: String,
    dir: PathBuf,
}

impl TestRun {
    fn new(name: &str) -> Self {
        static SEQ: AtomicU64 = AtomicU64::new(0);
        let id = format!(
            "rt-{name}-{}-{}",
            std::process::id(),
            SEQ.fetch_add(1, Ordering::Relaxed)
        );
        let dir = std::env::temp_dir().join(format!("ptswarm-roles-{id}"));
        Self { id, dir }
    }
}

impl Drop for TestRun {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn peer_opts(run: &str, rejoin: bool) -> PeerOptions {
    peer_opts_timing_out(run, rejoin, TICK_TIMEOUT / 2)
}

fn peer_opts_timing_out(run: &str, rejoin: bool, neighbour_timeout: Duration) -> PeerOptions {
    PeerOptions {
        run_id: run.into(),
        shutdown: Arc::new(AtomicBool::new(false)),
        idle_timeout: Duration::from_secs(10),
        rejoin,
        neighbour_timeout,
        clock: system_clock(),
    }
}

/// The plant's options in these tests: lock-step, no faults, the system clock.
fn plant_opts(run: &TestRun, tick_timeout: Duration) -> PlantOptions {
    PlantOptions {
        run_id: run.id.clone(),
        rate_hz: None,
        overrun: Overrun::Skip,
        tick_timeout,
        startup_timeout: Duration::from_secs(10),
        shutdown: Arc::new(AtomicBool::new(false)),
        extra: serde_json::json!({}),
        faults: Vec::new(),
        clock: system_clock(),
        recorder_idle: true,
    }
}

type PeerResult = Result<u64, RunError>;

fn spawn_leader(s: &Scenario, run: &str) -> JoinHandle<PeerResult> {
    let (s, run) = (s.clone(), run.to_string());
    let n = s.followers.len();
    let mut tp =
        Leader::<InProcess>::new(&run, &s.leader_out_neighbours(), n, WaitStrategy::Block).unwrap();
    std::thread::spawn(move || run_leader(&s, &peer_opts(&run, false), &mut tp))
}

fn spawn_follower(s: &Scenario, run: &str, index: usize, rejoin: bool) -> JoinHandle<PeerResult> {
    spawn_follower_with(s, index, peer_opts(run, rejoin))
}

fn spawn_follower_with(s: &Scenario, index: usize, opts: PeerOptions) -> JoinHandle<PeerResult> {
    let (s, run) = (s.clone(), opts.run_id.clone());
    let ins: Vec<Option<usize>> = s.followers[index]
        .neighbours
        .iter()
        .map(|nb| match nb {
            Neighbour::Leader => None,
            Neighbour::Follower(j) => Some(*j),
        })
        .collect();
    let outs = s.out_neighbours(index);
    let n = s.followers.len();
    let mut tp =
        Follower::<InProcess>::new(&run, index, &ins, &outs, n, WaitStrategy::Block).unwrap();
    tp.set_last_tick(s.ticks());
    std::thread::spawn(move || run_follower(&s, index, &opts, &mut tp))
}

fn role_of(target: FaultTarget) -> Role {
    match target {
        FaultTarget::Plant => Role::Plant,
        FaultTarget::Leader => Role::Leader,
        FaultTarget::Follower(i) => Role::Follower(i),
    }
}

/// Kills, hangs and resumes in-process peers; can also start a replacement follower (with
/// `--rejoin`) at a given tick, as an operator restarting a killed process would.
struct InProcInjector {
    run: String,
    scenario: Scenario,
    restart: Option<(u64, usize)>,
    restarted: Vec<JoinHandle<PeerResult>>,
}

impl FaultInjector for InProcInjector {
    fn inject(&mut self, tick: u64, due: &[FaultSpec]) -> Vec<bool> {
        if let Some((at, i)) = self.restart {
            if at == tick {
                let h = spawn_follower(&self.scenario, &self.run, i, true);
                self.restarted.push(h);
            }
        }
        due.iter()
            .map(|f| {
                let role = role_of(f.target);
                match f.kind {
                    FaultKind::Kill => inproc::kill(&self.run, role),
                    FaultKind::Stop => inproc::hang(&self.run, role),
                    FaultKind::Resume => inproc::resume(&self.run, role),
                }
            })
            .collect()
    }
}

/// What a swarm run in threads gave.
struct Outcome {
    plant: Result<ptswarm_eval::RunSummary, RunError>,
    faults: Vec<serde_json::Value>,
    leader: PeerResult,
    followers: Vec<PeerResult>,
    restarted: Vec<PeerResult>,
    took: Duration,
}

impl Outcome {
    /// `(target, kind)` of every fault in order.
    fn story(&self) -> Vec<(String, String)> {
        self.faults
            .iter()
            .map(|f| {
                (
                    f["target"].as_str().unwrap_or("?").to_string(),
                    f["kind"].as_str().unwrap_or("?").to_string(),
                )
            })
            .collect()
    }

    fn find(&self, target: &str, kind: &str) -> Option<&serde_json::Value> {
        self.faults
            .iter()
            .find(|f| f["target"] == target && f["kind"] == kind)
    }
}

/// The plant's endpoint with a liveness that lags: deaths the backend reports before tick
/// `until` are held back and reported at the first poll from tick `until` on. This is the
/// race of a loaded host: a SIGKILLed follower's node still looks alive when the plant's tick
/// timeout expires (the kernel has not finished tearing the process down, or the node list
/// was read just before), and it is seen dead only later.
///
/// It also counts the clocks it publishes of one tick (offer and re-offers), for a test that
/// waits for them.
struct LaggingLiveness {
    inner: Plant<InProcess>,
    until: u64,
    tick: u64,
    held: Vec<Role>,
    clocks_of: Option<(u64, Arc<AtomicU64>)>,
}

impl LaggingLiveness {
    /// The in-process plant of `run` for `n` followers, its liveness lagging until tick
    /// `until`, counting in `clocks_of` the clocks it publishes of that tick.
    fn new(run: &TestRun, n: usize, until: u64, clocks_of: Option<(u64, Arc<AtomicU64>)>) -> Self {
        Self {
            inner: Plant::<InProcess>::new(&run.id, n, WaitStrategy::Block).unwrap(),
            until,
            tick: 0,
            held: Vec::new(),
            clocks_of,
        }
    }

    /// Runs the plant of `s` with `opts` to the end, without fault injection.
    fn run(mut self, s: &Scenario, run: &TestRun, opts: &PlantOptions) -> ptswarm_eval::RunSummary {
        let plant = run_without_faults(s, run, opts, &mut self);
        drop(self);
        plant
    }
}

impl PlantTransport for LaggingLiveness {
    fn publish_clock(&mut self, msg: &ClockMsg) -> Result<(), TransportError> {
        if let Some((tick, n)) = &self.clocks_of {
            if msg.tick == *tick {
                n.fetch_add(1, Ordering::SeqCst);
            }
        }
        self.inner.publish_clock(msg)
    }
    fn publish_state(&mut self, vehicle: usize, msg: &StateMsg) -> Result<(), TransportError> {
        self.tick = msg.tick;
        self.inner.publish_state(vehicle, msg)
    }
    fn collect_cmds(
        &mut self,
        tick: u64,
        pending: &mut [bool],
        out: &mut [CmdMsg],
        deadline: Instant,
    ) -> Result<(), RecvError> {
        self.tick = tick;
        self.inner.collect_cmds(tick, pending, out, deadline)
    }
    fn publish_telemetry(&mut self, msg: &TelemetryMsg) -> Result<(), TransportError> {
        self.inner.publish_telemetry(msg)
    }
    fn publish_telemetry_with(
        &mut self,
        fill: &mut dyn FnMut(&mut TelemetryMsg),
    ) -> Result<(), TransportError> {
        self.inner.publish_telemetry_with(fill)
    }
    fn dead_peers(&mut self) -> Vec<Role> {
        self.held.extend(self.inner.dead_peers());
        if self.tick < self.until {
            return Vec::new();
        }
        let mut out = std::mem::take(&mut self.held);
        out.sort();
        out.dedup();
        out
    }
    fn drops(&self) -> DropCounters {
        self.inner.drops()
    }
    fn set_shutdown_flag(&mut self, flag: Arc<AtomicBool>) {
        self.inner.set_shutdown_flag(flag)
    }
}

/// Runs `s` with one thread per role, the plant on the calling thread, and `faults` injected
/// in-process.
fn run_swarm(
    s: &Scenario,
    run: &TestRun,
    faults: &[&str],
    restart: Option<(u64, usize)>,
) -> Outcome {
    run_swarm_lagging(s, run, faults, restart, 0)
}

/// [`run_swarm`] with the plant's liveness lagging until tick `lag_until` ([`LaggingLiveness`]).
fn run_swarm_lagging(
    s: &Scenario,
    run: &TestRun,
    faults: &[&str],
    restart: Option<(u64, usize)>,
    lag_until: u64,
) -> Outcome {
    let t0 = Instant::now();
    let n = s.followers.len();
    let faults: Vec<FaultSpec> = faults.iter().map(|f| parse_fault(f, s).unwrap()).collect();
    let mut tp = LaggingLiveness::new(run, n, lag_until, None);
    let leader = spawn_leader(s, &run.id);
    let followers: Vec<_> = (0..n)
        .map(|i| spawn_follower(s, &run.id, i, false))
        .collect();
    let opts = PlantOptions {
        faults,
        ..plant_opts(run, TICK_TIMEOUT)
    };
    let mut injector = InProcInjector {
        run: run.id.clone(),
        scenario: s.clone(),
        restart,
        restarted: Vec::new(),
    };
    let plant = run_plant(s, &run.dir, &opts, &mut tp, &mut injector, &mut |_| {});
    drop(tp);
    let leader = leader.join().unwrap();
    let followers = followers.into_iter().map(|h| h.join().unwrap()).collect();
    let restarted = injector
        .restarted
        .into_iter()
        .map(|h| h.join().unwrap())
        .collect();
    let faults = std::fs::read_to_string(run.dir.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|v| v["faults"].as_array().cloned())
        .unwrap_or_default();
    Outcome {
        plant,
        faults,
        leader,
        followers,
        restarted,
        took: t0.elapsed(),
    }
}

fn ms(f: &serde_json::Value) -> Option<f64> {
    f["detected_after_ms"].as_f64()
}

#[test]
fn healthy_inprocess_swarm_is_bit_identical_to_sim_works() {
    let s = paper(2.0);
    let run = TestRun::new("healthy");
    let sim_dir = run.dir.join("sim");
    let sim = crate::sim::run_sim(&s, &sim_dir, |_| {}).unwrap();
    let out = run_swarm(&s, &run, &[], None);
    let swarm = out.plant.as_ref().unwrap();
    assert_eq!(swarm.trace_digest, sim.trace_digest);
    assert!(out.faults.is_empty(), "{:?}", out.story());
    assert_eq!(out.leader.as_ref().ok(), Some(&2000));
    for f in &out.followers {
        assert_eq!(f.as_ref().ok(), Some(&2000));
    }
}

#[test]
fn killed_follower_is_dead_and_its_out_neighbour_cut_off_works() {
    let s = paper(0.6);
    let run = TestRun::new("kill");
    let out = run_swarm(&s, &run, &["kill:F2@300"], None);
    assert!(out.plant.is_ok(), "{:?}", out.plant.err());
    assert_eq!(
        out.story(),
        [
            ("F2".into(), "dead".into()),
            ("F4".into(), "cut-off".into())
        ],
        "{:?}",
        out.faults
    );
    let dead = out.find("F2", "dead").unwrap();
    assert_eq!(dead["tick"], 300);
    assert_eq!(dead["detected_by"], "plant");
    // Found through liveness in the first barrier slice, well before the tick timeout.
    let after = ms(dead).unwrap();
    assert!(after < TICK_TIMEOUT.as_secs_f64() * 1e3, "{after} ms");
    let cut = out.find("F4", "cut-off").unwrap();
    assert_eq!(cut["detected_by"], "F4");
    assert!(cut["detected_after_ms"].is_null(), "{cut}");
    assert!(
        out.followers[1].is_err(),
        "the killed follower's loop must end in an error"
    );
    for i in [0, 2, 3] {
        assert_eq!(out.followers[i].as_ref().ok(), Some(&600), "F{}", i + 1);
    }
}

/// The kill races the tick timeout: F2 is killed at tick 300, but the plant's liveness poll
/// sees it dead only from tick 301 on, after the tick timeout declared it hung. It is one
/// fault: one loss entry, told `dead` (first seen hung, found dead later), never a `hung`
/// that stays in the story. (Before the fix: `F2 hung` and nothing else.)
#[test]
fn kill_seen_only_after_the_tick_timeout_is_one_dead_loss_works() {
    let s = paper(0.8);
    let run = TestRun::new("kill-race");
    let out = run_swarm_lagging(&s, &run, &["kill:F2@300"], None, 301);
    assert!(out.plant.is_ok(), "{:?}", out.plant.err());
    assert_eq!(
        out.story(),
        [
            ("F2".into(), "dead".into()),
            ("F4".into(), "cut-off".into())
        ],
        "{:?}",
        out.faults
    );
    let dead = out.find("F2", "dead").unwrap();
    // When the loss was detected (and the failsafe began): the tick timeout at tick 300.
    assert_eq!(dead["tick"], 300, "{dead}");
    let after = ms(dead).unwrap();
    assert!(after >= TICK_TIMEOUT.as_secs_f64() * 1e3, "{dead}");
    // When it was found dead: the next liveness check, at most REJOIN_EVERY ticks later.
    assert_eq!(dead["first_seen_as"], "hung", "{dead}");
    let found = dead["found_dead_tick"].as_u64().unwrap();
    assert!((301..=400).contains(&found), "{dead}");
    // The trace tells it as it happened: hung at 300, found dead later.
    let trace = ptswarm_trace::read_all(run.dir.join("trace.bin")).unwrap();
    let kinds: Vec<(u64, &str)> = trace
        .faults
        .iter()
        .filter(|f| f.target == "F2")
        .map(|f| (f.tick, f.kind.as_str()))
        .collect();
    assert_eq!(
        kinds,
        [(300, "hung"), (found, "found-dead")],
        "{:?}",
        trace.faults
    );
    assert!(out.followers[1].is_err());
}

/// A follower killed, seen dead only late, and restarted: one loss told `dead`, then its
/// return; the restart before the lagging poll is found out at the rejoin itself.
#[test]
fn kill_seen_late_then_restart_is_dead_then_rejoined_works() {
    let s = paper(1.0);
    let run = TestRun::new("kill-race-rejoin");
    let out = run_swarm_lagging(&s, &run, &["kill:F2@200"], Some((250, 1)), 201);
    assert!(out.plant.is_ok(), "{:?}", out.plant.err());
    let story = out.story();
    let f2: Vec<&str> = story
        .iter()
        .filter(|(t, _)| t == "F2")
        .map(|(_, k)| k.as_str())
        .collect();
    assert_eq!(f2, ["dead", "rejoined"], "{:?}", out.faults);
    let dead = out.find("F2", "dead").unwrap();
    assert_eq!(dead["tick"], 200, "{dead}");
    assert_eq!(dead["first_seen_as"], "hung", "{dead}");
    let back = out.find("F2", "rejoined").unwrap();
    assert!(
        dead["found_dead_tick"].as_u64() <= back["tick"].as_u64(),
        "{dead} {back}"
    );
    assert!(out.restarted[0].is_ok(), "{:?}", out.restarted[0]);
}

#[test]
fn hung_follower_is_caught_by_the_tick_timeout_and_rejoins_when_resumed_works() {
    let s = paper(1.0);
    let run = TestRun::new("hang");
    let out = run_swarm(&s, &run, &["stop:F3@300", "cont:F3@500"], None);
    assert!(out.plant.is_ok(), "{:?}", out.plant.err());
    assert_eq!(
        out.story(),
        [
            ("F3".into(), "hung".into()),
            ("F3".into(), "rejoined".into())
        ],
        "{:?}",
        out.faults
    );
    let hung = out.find("F3", "hung").unwrap();
    assert_eq!(hung["tick"], 300);
    let after = ms(hung).unwrap();
    let timeout = TICK_TIMEOUT.as_secs_f64() * 1e3;
    assert!((timeout..timeout * 10.0).contains(&after), "{after} ms");
    // Lost followers are offered every tick and collected every REJOIN_EVERY ticks.
    let back = out.find("F3", "rejoined").unwrap();
    let tick = back["tick"].as_u64().unwrap();
    assert!(
        (500..=800).contains(&tick) && tick.is_multiple_of(100),
        "{back}"
    );
    assert!(back["detected_after_ms"].is_null(), "{back}");
    for f in &out.followers {
        assert!(f.is_ok(), "{f:?}");
    }
}

#[test]
fn restarted_follower_rejoins_and_its_out_neighbour_reconnects_works() {
    let s = paper(1.0);
    let run = TestRun::new("rejoin");
    let out = run_swarm(&s, &run, &["kill:F2@200"], Some((400, 1)));
    assert!(out.plant.is_ok(), "{:?}", out.plant.err());
    let story = out.story();
    let expect: Vec<(String, String)> = [
        ("F2", "dead"),
        ("F4", "cut-off"),
        ("F2", "rejoined"),
        ("F4", "reconnected"),
    ]
    .iter()
    .map(|(a, b)| (a.to_string(), b.to_string()))
    .collect();
    assert_eq!(story, expect, "{:?}", out.faults);
    let back = out.find("F2", "rejoined").unwrap();
    let tick = back["tick"].as_u64().unwrap();
    assert!((400..=700).contains(&tick), "{back}");
    let reconnected = out.find("F4", "reconnected").unwrap();
    assert!(reconnected["tick"].as_u64().unwrap() >= tick);
    for f in [back, reconnected] {
        assert!(f["detected_after_ms"].is_null(), "{f}");
    }
    assert_eq!(out.restarted.len(), 1);
    assert!(out.restarted[0].is_ok(), "{:?}", out.restarted[0]);
    assert_faults_between_their_ticks(&run, s.ticks(), 4);
}

/// Every fault of `run`'s trace (`expected` of them) sits between the tick records of the tick
/// before it and of its own tick, as it happened, and every tick is recorded once, in order:
/// the plant hands ticks and faults to its recorder thread, which must keep their order.
fn assert_faults_between_their_ticks(run: &TestRun, ticks: u64, expected: usize) {
    let reader = ptswarm_trace::TraceReader::open(run.dir.join("trace.bin")).unwrap();
    let mut last_tick = None;
    let mut faults = 0;
    for frame in reader {
        match frame.unwrap() {
            ptswarm_trace::record::Frame::Tick(t) => {
                assert_eq!(t.tick, last_tick.map_or(0, |k| k + 1), "ticks in order");
                last_tick = Some(t.tick);
            }
            ptswarm_trace::record::Frame::Fault(f) => {
                faults += 1;
                assert_eq!(
                    f.tick.checked_sub(1),
                    last_tick,
                    "{} {} at tick {} after tick record {last_tick:?}",
                    f.target,
                    f.kind,
                    f.tick
                );
            }
            _ => {}
        }
    }
    assert_eq!(faults, expected);
    assert_eq!(last_tick, Some(ticks - 1), "every tick recorded");
}

#[test]
fn leader_silent_then_back_twice_is_told_twice_works() {
    let s = paper(1.2);
    let run = TestRun::new("leader-hang");
    let out = run_swarm(
        &s,
        &run,
        &[
            "stop:leader@200",
            "cont:leader@400",
            "stop:leader@600",
            "cont:leader@800",
        ],
        None,
    );
    assert!(out.plant.is_ok(), "{:?}", out.plant.err());
    let story = out.story();
    let leader = |k: &str| ("leader".to_string(), k.to_string());
    assert_eq!(
        story,
        [
            leader("hung"),
            leader("resumed"),
            leader("hung"),
            leader("resumed")
        ],
        "{:?}",
        out.faults
    );
    let ticks: Vec<u64> = out
        .faults
        .iter()
        .map(|f| f["tick"].as_u64().unwrap())
        .collect();
    assert_eq!((ticks[0], ticks[2]), (200, 600), "{:?}", out.faults);
    assert!(
        (400..600).contains(&ticks[1]) && (800..1200).contains(&ticks[3]),
        "{ticks:?}"
    );
    for hung in [&out.faults[0], &out.faults[2]] {
        // Reported by a follower that hears the leader, timed from the injection.
        assert!(
            ["F1", "F2"].contains(&hung["detected_by"].as_str().unwrap()),
            "{hung}"
        );
        let after = ms(hung).unwrap();
        assert!(after >= TICK_TIMEOUT.as_secs_f64() * 1e3 / 2.0, "{hung}");
    }
    for back in [&out.faults[1], &out.faults[3]] {
        assert!(back["detected_after_ms"].is_null(), "{back}");
    }
    assert!(out.leader.is_ok() && out.followers.iter().all(|f| f.is_ok()));
}

#[test]
fn killed_leader_is_dead_once_and_never_hung_works() {
    let s = paper(0.6);
    let run = TestRun::new("leader-kill");
    let out = run_swarm(&s, &run, &["kill:leader@300"], None);
    assert!(out.plant.is_ok(), "{:?}", out.plant.err());
    assert_eq!(
        out.story(),
        [("leader".to_string(), "dead".to_string())],
        "{:?}",
        out.faults
    );
    let dead = &out.faults[0];
    assert_eq!(
        (dead["tick"].as_u64(), dead["detected_by"].as_str()),
        (Some(300), Some("plant"))
    );
    assert!(
        ms(dead).unwrap() < TICK_TIMEOUT.as_secs_f64() * 1e3,
        "{dead}"
    );
    assert!(out.leader.is_err());
    for f in &out.followers {
        assert_eq!(f.as_ref().ok(), Some(&600));
    }
}

#[test]
fn lost_plant_ends_every_follower_and_the_leader_with_plant_lost_works() {
    let s = paper(1.0);
    let run = TestRun::new("plant-kill");
    let out = run_swarm(&s, &run, &["kill:plant@300"], None);
    assert!(out.plant.is_err(), "a killed plant cannot finish");
    for f in out.followers.iter().chain([&out.leader]) {
        assert!(matches!(f, Err(RunError::PlantLost)), "{f:?}");
    }
    // The plant flushed its trace before the injector killed it.
    let trace = ptswarm_trace::read_all(run.dir.join("trace.bin")).unwrap();
    assert!(trace.end.is_none());
    assert_eq!(trace.ticks.len() as u64, 300 / s.run.record_every.max(1));
    assert!(out.took < Duration::from_secs(5), "{:?}", out.took);
}

/// The leader's endpoint, paused once: on its call for the clock after tick `at`, it waits
/// until the plant has published the clock of `at + 2` `offers` times, then takes what came.
struct PausedLeader {
    inner: Leader<InProcess>,
    at: u64,
    offers: u64,
    published: Arc<AtomicU64>,
    /// The tick taken right after the pause.
    taken: Arc<AtomicU64>,
}

impl LeaderTransport for PausedLeader {
    fn recv_clock(&mut self, tick_at_least: u64, deadline: Instant) -> Result<ClockMsg, RecvError> {
        if tick_at_least != self.at {
            return self.inner.recv_clock(tick_at_least, deadline);
        }
        let give_up = Instant::now() + Duration::from_secs(5);
        while self.published.load(Ordering::SeqCst) < self.offers && Instant::now() < give_up {
            std::thread::sleep(Duration::from_millis(1));
        }
        let got = self.inner.recv_clock(tick_at_least, deadline)?;
        self.taken.store(got.tick, Ordering::SeqCst);
        self.at = u64::MAX;
        Ok(got)
    }
    fn publish_share(&mut self, msg: &ShareMsg) -> Result<(), TransportError> {
        self.inner.publish_share(msg)
    }
    fn plant_alive(&mut self) -> bool {
        self.inner.plant_alive()
    }
    fn drops(&self) -> DropCounters {
        self.inner.drops()
    }
    fn set_shutdown_flag(&mut self, flag: Arc<AtomicBool>) {
        self.inner.set_shutdown_flag(flag)
    }
}

/// With a `[network]` model that drops the leader's shares, the plant does not wait for the
/// leader in every tick and can run ahead of a slow leader. Here no follower gets the
/// leader's share of tick `k + 1`, so the plant goes on to `k + 2` and waits there for it,
/// re-offering the clock, while the leader is paused after `k`. The clock of `k + 1` is gone
/// from the leader's queue when it wakes (the re-offers overwrote it): the first clock of
/// `k + 2` it sees is ahead of its window, and the re-offer must bring it there. Before, it
/// did not (a second sighting had to be of a later tick): the leader stayed behind until the
/// followers declared it silent and held its last state, and the run left `sim`'s.
#[test]
fn leader_behind_a_plant_waiting_ahead_takes_the_re_offer_works() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../topologies/paper.toml"
    ))
    .unwrap();
    let text = format!("{text}\n[network]\nseed = 3\nleader = true\nloss = 0.3\n");
    let mut s = Scenario::from_toml_str(&text, std::path::Path::new("paper+network.toml")).unwrap();
    s.duration = 0.4;
    // A tick k with the leader's share expected at k - 1, k and k + 2, by nobody at k + 1.
    let mut edges: Vec<_> = s
        .leader_out_neighbours()
        .iter()
        .map(|&i| crate::network::EdgeChannel::new(&s, Neighbour::Leader, i))
        .collect();
    let expected: Vec<bool> = (0..s.ticks())
        .map(|t| {
            edges
                .iter_mut()
                .any(|e| e.delivery(t) != crate::network::Delivery::Lost)
        })
        .collect();
    let k = (100..expected.len() as u64 - 3)
        .find(|&k| {
            let e = |t: u64| expected[t as usize];
            e(k - 1) && e(k) && !e(k + 1) && e(k + 2)
        })
        .expect("a tick to pause at");

    let run = TestRun::new("leader-behind");
    let n = s.followers.len();
    // Long timeouts: only a leader that never catches up is declared silent.
    let tick_timeout = Duration::from_secs(2);
    let published = Arc::new(AtomicU64::new(0));
    let taken = Arc::new(AtomicU64::new(u64::MAX));
    let tp = LaggingLiveness::new(&run, n, 0, Some((k + 2, published.clone())));
    let leader = {
        let mut ltp = PausedLeader {
            inner: Leader::<InProcess>::new(
                &run.id,
                &s.leader_out_neighbours(),
                n,
                WaitStrategy::Block,
            )
            .unwrap(),
            at: k,
            offers: inproc::QUEUE_CAPACITY as u64 + 1,
            published,
            taken: taken.clone(),
        };
        let (s, opts) = (
            s.clone(),
            peer_opts_timing_out(&run.id, false, tick_timeout / 2),
        );
        std::thread::spawn(move || run_leader(&s, &opts, &mut ltp))
    };
    let followers: Vec<_> = (0..n)
        .map(|i| {
            spawn_follower_with(
                &s,
                i,
                peer_opts_timing_out(&run.id, false, tick_timeout / 2),
            )
        })
        .collect();
    let plant = tp.run(&s, &run, &plant_opts(&run, tick_timeout));
    let answered = leader.join().unwrap().expect("the leader ends at END");
    assert!(answered < s.ticks(), "{answered}: k + 1 was skipped");
    for f in followers {
        assert_eq!(f.join().unwrap().ok(), Some(s.ticks()));
    }
    assert_eq!(taken.load(Ordering::SeqCst), k + 2, "paused at {k}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.dir.join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["faults"], serde_json::json!([]), "paused at {k}");
    let sim = crate::sim::run_sim(&s, &run.dir.join("sim"), |_| {}).unwrap();
    assert_eq!(plant.trace_digest, sim.trace_digest);
}

/// A follower that starts 400 ms after the plant, with a tick timeout of 10 ms (a paced run's
/// is 100 ms): the plant waits for it with the start-up timeout and re-offers tick 0 every
/// [`super::RETRANSMIT`], about 20 times. Before, the wait for tick 0 timed out at once from
/// the tick timeout on, and the plant re-offered the tick in a hot loop (137 000 times in the
/// 7 s start-up of a paced tree of 64). The run stays sim's.
#[test]
fn plant_waiting_for_a_late_follower_re_offers_tick_0_at_the_retransmit_period_works() {
    let s = paper(0.05);
    let run = TestRun::new("late-start");
    let n = s.followers.len();
    let clocks = Arc::new(AtomicU64::new(0));
    let tp = LaggingLiveness::new(&run, n, 0, Some((0, clocks.clone())));
    let leader = spawn_leader(&s, &run.id);
    let early: Vec<_> = (1..n)
        .map(|i| spawn_follower(&s, &run.id, i, false))
        .collect();
    let late = {
        let (s, id) = (s.clone(), run.id.clone());
        std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(400));
            spawn_follower(&s, &id, 0, false).join().unwrap()
        })
    };
    let plant = tp.run(&s, &run, &plant_opts(&run, Duration::from_millis(10)));
    leader.join().unwrap().unwrap();
    for f in early {
        assert_eq!(f.join().unwrap().ok(), Some(s.ticks()));
    }
    assert_eq!(late.join().unwrap().ok(), Some(s.ticks()));
    let offers = clocks.load(Ordering::SeqCst);
    assert!(
        (5..=60).contains(&offers),
        "tick 0 offered {offers} times in a 400 ms start-up (every 20 ms: about 20)"
    );
    let sim = crate::sim::run_sim(&s, &run.dir.join("sim"), |_| {}).unwrap();
    assert_eq!(plant.trace_digest, sim.trace_digest);
}

/// Runs the plant of `s` with `opts` over `tp` to the end, without fault injection.
fn run_without_faults(
    s: &Scenario,
    run: &TestRun,
    opts: &PlantOptions,
    tp: &mut dyn ptswarm_transport::PlantTransport,
) -> ptswarm_eval::RunSummary {
    run_plant(
        s,
        &run.dir,
        opts,
        tp,
        &mut crate::faults::NoInjector,
        &mut |_| {},
    )
    .unwrap()
}

/// A clock that jumps instead of sleeping: paced runs take no wall time, and every pacing
/// deadline the plant asks for is recorded.
#[derive(Debug, Default)]
struct JumpingClock {
    offset_ns: AtomicU64,
    sleeps: std::sync::Mutex<Vec<u64>>,
}

impl crate::clock::Clock for JumpingClock {
    fn now(&self) -> Instant {
        Instant::now() + Duration::from_nanos(self.offset_ns.load(Ordering::SeqCst))
    }

    fn now_ns(&self) -> u64 {
        ptswarm_transport::now_ns() + self.offset_ns.load(Ordering::SeqCst)
    }

    fn sleep_until_ns(&self, due_ns: u64) {
        let now = self.now_ns();
        if due_ns > now {
            self.offset_ns.fetch_add(due_ns - now, Ordering::SeqCst);
        }
        self.sleeps.lock().unwrap().push(due_ns);
    }
}

/// A [`JumpingClock`] that stalls once: the pacing sleep of tick `stall_tick` ends
/// `stall_ns` late, as when the VM's host takes the CPU.
#[derive(Debug, Default)]
struct StallingClock {
    jumping: JumpingClock,
    stall_tick: usize,
    stall_ns: u64,
}

impl crate::clock::Clock for StallingClock {
    fn now(&self) -> Instant {
        self.jumping.now()
    }

    fn now_ns(&self) -> u64 {
        self.jumping.now_ns()
    }

    fn sleep_until_ns(&self, due_ns: u64) {
        self.jumping.sleep_until_ns(due_ns);
        // The first sleep is tick 1's.
        if self.jumping.sleeps.lock().unwrap().len() == self.stall_tick {
            self.jumping
                .offset_ns
                .fetch_add(self.stall_ns, Ordering::SeqCst);
        }
    }
}

/// The paper scenario paced at 5 Hz on a clock that stalls tick 10's start by 3.5 periods,
/// under `overrun`: the deadlines the plant slept until, and `latency.json`'s pacing.
fn paced_with_a_stall(overrun: Overrun, name: &str) -> (Vec<u64>, serde_json::Value) {
    const PERIOD_NS: u64 = 200_000_000;
    let s = paper(0.03);
    let run = TestRun::new(name);
    let n = s.followers.len();
    let clock = Arc::new(StallingClock {
        stall_tick: 10,
        stall_ns: PERIOD_NS * 7 / 2,
        ..Default::default()
    });
    let mut tp = Plant::<InProcess>::new(&run.id, n, WaitStrategy::Block).unwrap();
    let leader = spawn_leader(&s, &run.id);
    let followers: Vec<_> = (0..n)
        .map(|i| spawn_follower(&s, &run.id, i, false))
        .collect();
    let opts = PlantOptions {
        rate_hz: Some(1e9 / PERIOD_NS as f64),
        overrun,
        clock: clock.clone(),
        ..plant_opts(&run, TICK_TIMEOUT)
    };
    let summary = run_without_faults(&s, &run, &opts, &mut tp);
    drop(tp);
    assert!(leader.join().unwrap().is_ok());
    for f in followers {
        assert_eq!(f.join().unwrap().ok(), Some(30));
    }
    let sim = crate::sim::run_sim(&s, &run.dir.join("sim"), |_| {}).unwrap();
    assert_eq!(summary.trace_digest, sim.trace_digest, "{overrun:?}");
    let latency: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run.dir.join("latency.json")).unwrap()).unwrap();
    let sleeps = clock.jumping.sleeps.lock().unwrap().clone();
    assert_eq!(sleeps.len(), 29, "ticks 1-29 are paced");
    (sleeps, latency["pacing"].clone())
}

#[test]
fn paced_plant_skips_the_periods_a_stall_took_works() {
    const P: u64 = 200_000_000;
    let (due, pacing) = paced_with_a_stall(Overrun::Skip, "skip");
    // Tick 10 (sleeps[9]) starts 3.5 periods late and misses its deadline; tick 11 is due at
    // the start of the period it starts in (two skipped), and the schedule keeps its phase.
    for (k, w) in due.windows(2).enumerate() {
        let expected = if k == 9 { 3 * P } else { P };
        assert_eq!(w[1] - w[0], expected, "ticks {} and {}", k + 1, k + 2);
    }
    assert_eq!(pacing["skipped_periods"], 2, "{pacing}");
    assert_eq!(pacing["deadline_misses"], 1, "{pacing}");

    let (due, pacing) = paced_with_a_stall(Overrun::CatchUp, "catchup");
    // Catching up: ticks 11 and 12 were due before tick 10 even started, and miss too.
    for (k, w) in due.windows(2).enumerate() {
        assert_eq!(w[1] - w[0], P, "ticks {} and {}", k + 1, k + 2);
    }
    assert_eq!(pacing["skipped_periods"], 0, "{pacing}");
    assert_eq!(pacing["deadline_misses"], 3, "{pacing}");
}

#[test]
fn paced_plant_sleeps_until_absolute_deadlines_of_its_clock_works() {
    let s = paper(0.3);
    let run = TestRun::new("paced");
    let n = s.followers.len();
    let clock = Arc::new(JumpingClock::default());
    let mut tp = Plant::<InProcess>::new(&run.id, n, WaitStrategy::Block).unwrap();
    let leader = spawn_leader(&s, &run.id);
    // A slow start-up: the followers come 50 ms after the plant, so tick 0 lasts that long.
    const LATE: Duration = Duration::from_millis(50);
    let started_ns = crate::clock::Clock::now_ns(clock.as_ref());
    let late = {
        let (s, id) = (s.clone(), run.id.clone());
        std::thread::spawn(move || {
            std::thread::sleep(LATE);
            (0..n)
                .map(|i| spawn_follower(&s, &id, i, false))
                .collect::<Vec<_>>()
        })
    };
    let opts = PlantOptions {
        rate_hz: Some(100.0),
        // The absolute schedule itself: a test thread held up for a period would otherwise
        // skip one.
        overrun: Overrun::CatchUp,
        clock: clock.clone(),
        ..plant_opts(&run, TICK_TIMEOUT)
    };
    let t0 = Instant::now();
    let summary = run_without_faults(&s, &run, &opts, &mut tp);
    // 300 ticks at 100 Hz are 3 s of real time: the clock jumped instead.
    assert!(t0.elapsed() < Duration::from_secs(2), "{:?}", t0.elapsed());
    drop(tp);
    assert!(leader.join().unwrap().is_ok());
    for f in late.join().unwrap() {
        assert_eq!(f.join().unwrap().ok(), Some(300));
    }
    let sleeps = clock.sleeps.lock().unwrap().clone();
    assert_eq!(
        sleeps.len(),
        299,
        "tick 0 starts at once, every later tick on its deadline"
    );
    // The schedule starts when the start-up is over: tick 1 is not due before tick 0 ended
    // (anchored at tick 0's start, ticks 1-5 would all have been due in the past).
    assert!(
        sleeps[0] >= started_ns + LATE.as_nanos() as u64,
        "tick 1 due {} ns after the plant started",
        sleeps[0] - started_ns
    );
    for (k, w) in sleeps.windows(2).enumerate() {
        assert_eq!(w[1] - w[0], 10_000_000, "deadlines {k}, {}", k + 1);
    }
    let sim = crate::sim::run_sim(&s, &run.dir.join("sim"), |_| {}).unwrap();
    assert_eq!(summary.trace_digest, sim.trace_digest);
}

/// The smallest distance between two vehicles at or after tick `from` in the run's trace, with
/// its tick and pair.
fn min_separation_from(dir: &std::path::Path, from: u64) -> (f64, u64, usize, usize) {
    let trace = ptswarm_trace::read_all(dir.join("trace.bin")).unwrap();
    let mut best = (f64::INFINITY, 0, 0, 0);
    for rec in trace.ticks.iter().filter(|r| r.tick >= from) {
        let v = &rec.vehicles;
        for a in 0..v.len() {
            for b in a + 1..v.len() {
                let d = (0..3)
                    .map(|k| (v[a].p[k] - v[b].p[k]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                if d < best.0 {
                    best = (d, rec.tick, a, b);
                }
            }
        }
    }
    best
}

/// The paper's kill + rejoin, at 10 moments of the run: F2 killed at 1.5, 2, .., 6 s (its
/// vehicle lands under the failsafe, F4 is cut off and holds), restarted with `--rejoin` 0.5 s
/// later. The restarted F2 and the reconnected F4 re-enter the formation clear of the others'
/// altitudes: no pair comes within 0.5 m after the rejoin, and F2 ends in its slot. With a
/// re-entry that ran open loop (its reference did not wait for the vehicle, started at rest,
/// and passed on the vehicle's lag to its out-neighbours) the kills at 1.5 and 5.5 s came
/// within 0.47 and 0.38 m, and F2 ended 0.24 m off its slot after the kill at 4.5 s.
#[test]
fn killed_and_restarted_follower_reenters_without_close_approach_works() {
    let s = paper(14.0);
    let mut failures = Vec::new();
    for kill in (1500..=6000).step_by(500) {
        let run = TestRun::new("reentry");
        let out = run_swarm(
            &s,
            &run,
            &[&format!("kill:F2@{kill}")],
            Some((kill + 500, 1)),
        );
        assert!(out.plant.is_ok(), "{:?}", out.plant.err());
        let back = out
            .find("F2", "rejoined")
            .unwrap_or_else(|| panic!("{:?}", out.faults));
        let tick = back["tick"].as_u64().unwrap();
        let (min, at, a, b) = min_separation_from(&run.dir, tick);
        let summary = out.plant.as_ref().unwrap();
        let f2 = summary.followers.iter().find(|f| f.name == "F2").unwrap();
        let err = f2.final_position_error_m.unwrap_or(f64::INFINITY);
        eprintln!(
            "kill at tick {kill}, rejoin at tick {tick}: min separation {min:.3} m at tick {at} \
             (F{} F{}), F2 ends {err:.3} m from its slot",
            a + 1,
            b + 1
        );
        if min <= 0.5 || err >= 0.2 {
            failures.push((kill, min, at, a + 1, b + 1, err));
        }
    }
    assert!(
        failures.is_empty(),
        "(kill tick, min separation m, at tick, between F, and F, F2's final error m): \
         {failures:?}"
    );
}
