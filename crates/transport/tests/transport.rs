//! End-to-end tests of the iceoryx2 transport: real shared memory, real processes where a
//! fault needs one. Every test has its own run id and checks that nothing of its run remains.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread;
use std::time::{Duration, Instant};

use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::*;
use ptswarm_msgs::{
    run_tag, stamp, ClockMsg, CmdMsg, Role, ServiceNames, ShareMsg, StateMsg, LEADER_INDEX,
};
use ptswarm_transport::pingpong::summarize;
use ptswarm_transport::settings::open_publish_subscribe;
use ptswarm_transport::*;

/// A unique run id, and cleanup of what a failed test may leave behind.
struct TestRun {
    id: String,
    children: Vec<Child>,
}

impl TestRun {
    fn new(what: &str) -> Self {
        static COUNTER: AtomicUsize = AtomicUsize::new(0);
        let id = format!(
            "t{}-{}-{what}",
            std::process::id(),
            COUNTER.fetch_add(1, Ordering::Relaxed)
        );
        Self {
            id,
            children: Vec::new(),
        }
    }

    fn names(&self) -> ServiceNames {
        ServiceNames::new(&self.id).unwrap()
    }

    fn tag(&self) -> u64 {
        run_tag(&self.id)
    }

    /// Polls until nothing of the run remains (another process may be cleaning up concurrently).
    fn assert_no_resources_left(&self) {
        let give_up = Instant::now() + Duration::from_secs(3);
        loop {
            let (nodes, services) = run_resources(&self.id).unwrap();
            if nodes.is_empty() && services.is_empty() {
                return;
            }
            if Instant::now() > give_up {
                panic!(
                    "run {} left nodes {nodes:?} and services {services:?}",
                    self.id
                );
            }
            thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for TestRun {
    fn drop(&mut self) {
        for child in &mut self.children {
            let _ = child.kill();
            let _ = child.wait();
        }
        cleanup_stale_nodes();
    }
}

/// Heavy tests (lock-step, ping-pong) run one at a time: the machine has 2 cores.
fn serial() -> MutexGuard<'static, ()> {
    static SERIAL: Mutex<()> = Mutex::new(());
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

fn soon(ms: u64) -> Instant {
    Instant::now() + Duration::from_millis(ms)
}

// ---------------------------------------------------------------------------------------------
// Lock-step: plant + leader + 2 followers on threads, over real iceoryx2.
// ---------------------------------------------------------------------------------------------

/// A graph for the lock-step tests: in-neighbour slots and out-neighbours of each follower,
/// and the leader's out-neighbours.
#[derive(Clone)]
struct Topology {
    ins: Vec<Vec<Option<usize>>>,
    outs: Vec<Vec<usize>>,
    leader_outs: Vec<usize>,
}

impl Topology {
    /// F0 hears the leader and F1, F1 hears F0.
    fn pair() -> Self {
        Self::from_ins(vec![vec![None, Some(1)], vec![Some(0)]])
    }

    /// F0 hears the leader; every other follower hears F0 and its predecessor: F0's share has
    /// n - 1 subscribers.
    fn star_chain(n: usize) -> Self {
        let ins = (0..n)
            .map(|i| match i {
                0 => vec![None],
                1 => vec![Some(0)],
                _ => vec![Some(0), Some(i - 1)],
            })
            .collect();
        Self::from_ins(ins)
    }

    fn from_ins(ins: Vec<Vec<Option<usize>>>) -> Self {
        let n = ins.len();
        let outs = (0..n)
            .map(|j| (0..n).filter(|i| ins[*i].contains(&Some(j))).collect())
            .collect();
        let leader_outs = (0..n).filter(|i| ins[*i].contains(&None)).collect();
        Self {
            ins,
            outs,
            leader_outs,
        }
    }

    fn n(&self) -> usize {
        self.ins.len()
    }

    /// The same numbers computed in one thread with direct calls: what the transport must
    /// deliver.
    fn reference(&self, ticks: u64) -> Vec<Vec<f64>> {
        let mut p = initial(self.n());
        let mut out = Vec::new();
        for k in 0..ticks {
            p = (0..self.n())
                .map(|i| {
                    let shares: Vec<f64> = self.ins[i]
                        .iter()
                        .map(|j| j.map_or(leader_x(k), |j| p[j]))
                        .collect();
                    follower_thrust(p[i], &shares)
                })
                .collect();
            out.push(p.clone());
        }
        out
    }
}

fn initial(n: usize) -> Vec<f64> {
    (0..n).map(|i| i as f64).collect()
}
fn leader_x(k: u64) -> f64 {
    (k % 10) as f64 * 0.5
}
fn follower_thrust(p: f64, shares: &[f64]) -> f64 {
    0.5 * p + 0.4 * shares.iter().sum::<f64>() / shares.len() as f64 + 1.0
}

fn lock_step(wait: WaitStrategy, ticks: u64, topo: Topology) {
    let _serial = serial();
    let run = TestRun::new("lockstep");
    let id = run.id.clone();
    let tag = run.tag();
    let n = topo.n();
    // Tick 0 waits for every endpoint of the run to be constructed, on a loaded 2-core host.
    let timeout = |k: u64| Duration::from_secs(if k == 0 { 60 } else { 30 });

    // The plant starts first and publishes tick 0 before anyone subscribed: the transport must
    // re-deliver it (history + refresh) without a start-up barrier.
    let plant = {
        let id = id.clone();
        thread::spawn(move || -> Result<(Vec<Vec<f64>>, DropCounters), String> {
            let mut sut = IceoryxPlant::new(&id, n, wait).map_err(|e| e.to_string())?;
            let mut p = initial(n);
            let mut trace = Vec::new();
            for k in 0..ticks {
                let t = k as f64 * 0.001;
                sut.publish_clock(&ClockMsg {
                    run_tag: tag,
                    tick: k,
                    t,
                    ..Default::default()
                })
                .map_err(|e| e.to_string())?;
                for (i, pi) in p.iter().enumerate() {
                    let state = StateMsg {
                        vehicle: i as u32,
                        run_tag: tag,
                        tick: k,
                        t,
                        p: [*pi, 0.0, 0.0],
                        stamp_published_ns: now_ns(),
                        ..Default::default()
                    };
                    sut.publish_state(i, &state).map_err(|e| e.to_string())?;
                }
                let mut pending = vec![true; n];
                let mut cmds = vec![CmdMsg::default(); n];
                sut.collect_cmds(k, &mut pending, &mut cmds, Instant::now() + timeout(k))
                    .map_err(|e| format!("plant tick {k}: {e} (pending {pending:?})"))?;
                for (i, cmd) in cmds.iter().enumerate() {
                    assert_eq!((cmd.tick, cmd.vehicle), (k, i as u32));
                    p[i] = cmd.thrust;
                }
                trace.push(p.clone());
                if k % 100 == 1 {
                    // Every peer is alive: none may be reported lost.
                    let listed = Instant::now();
                    let lost = sut.dead_peers();
                    if k == 1 {
                        println!(
                            "dead_peers with {} nodes took {:?}",
                            n + 2,
                            listed.elapsed()
                        );
                    }
                    if !lost.is_empty() {
                        return Err(format!("live peers reported lost at tick {k}: {lost:?}"));
                    }
                }
            }
            Ok((trace, sut.drops()))
        })
    };
    thread::sleep(Duration::from_millis(30));
    let started = Instant::now();

    let leader = {
        let id = id.clone();
        let outs = topo.leader_outs.clone();
        thread::spawn(move || -> Result<DropCounters, String> {
            let mut sut = IceoryxLeader::new(&id, &outs, n, wait).map_err(|e| e.to_string())?;
            for k in 0..ticks {
                let clock = sut
                    .recv_clock(k, Instant::now() + timeout(k))
                    .map_err(|e| format!("leader tick {k}: {e}"))?;
                if clock.tick != k {
                    return Err(format!("leader expected clock {k}, got {}", clock.tick));
                }
                let share = ShareMsg {
                    sender: LEADER_INDEX,
                    run_tag: tag,
                    tick: k,
                    x1: [leader_x(k), 0.0, 0.0],
                    ..Default::default()
                };
                sut.publish_share(&share).map_err(|e| e.to_string())?;
            }
            Ok(sut.drops())
        })
    };

    let followers: Vec<_> = (0..n)
        .map(|i| {
            let id = id.clone();
            let ins = topo.ins[i].clone();
            let outs = topo.outs[i].clone();
            thread::spawn(move || -> Result<DropCounters, String> {
                let mut sut = IceoryxFollower::new(&id, i, &ins, &outs, n, wait)
                    .map_err(|e| e.to_string())?;
                for k in 0..ticks {
                    let deadline = Instant::now() + timeout(k);
                    let state = sut
                        .recv_state(k, deadline)
                        .map_err(|e| format!("follower {i} state {k}: {e}"))?;
                    if state.tick != k {
                        return Err(format!(
                            "follower {i} expected state {k}, got {}",
                            state.tick
                        ));
                    }
                    let share = ShareMsg {
                        sender: i as u32,
                        run_tag: tag,
                        tick: k,
                        x1: state.p,
                        ..Default::default()
                    };
                    sut.publish_share(&share).map_err(|e| e.to_string())?;
                    let mut pending = vec![true; ins.len()];
                    let mut shares = vec![ShareMsg::default(); ins.len()];
                    sut.collect_shares(k, &mut pending, &mut shares, deadline)
                        .map_err(|e| format!("follower {i} shares {k}: {e}"))?;
                    for (slot, s) in shares.iter().enumerate() {
                        let want = ins[slot].map_or(LEADER_INDEX, |j| j as u32);
                        assert_eq!((s.tick, s.sender), (k, want));
                    }
                    let x: Vec<f64> = shares.iter().map(|s| s.x1[0]).collect();
                    let cmd = CmdMsg {
                        vehicle: i as u32,
                        run_tag: tag,
                        tick: k,
                        thrust: follower_thrust(state.p[0], &x),
                        ..Default::default()
                    };
                    sut.publish_cmd(&cmd).map_err(|e| e.to_string())?;
                }
                Ok(sut.drops())
            })
        })
        .collect();

    // Join every thread before judging, so that the first failure is the one reported.
    let plant = plant.join().unwrap();
    let leader = leader.join().unwrap();
    let followers: Vec<_> = followers.into_iter().map(|f| f.join().unwrap()).collect();
    let errors: Vec<&String> = followers
        .iter()
        .filter_map(|f| f.as_ref().err())
        .chain(leader.as_ref().err())
        .chain(plant.as_ref().err())
        .collect();
    assert!(errors.is_empty(), "{errors:#?}");
    let (trace, plant_drops) = plant.unwrap();
    let leader_drops = leader.unwrap();
    let follower_drops: Vec<DropCounters> = followers.into_iter().map(Result::unwrap).collect();
    let elapsed = started.elapsed();
    println!(
        "lock-step {wait}, {n} followers on threads: {ticks} ticks in {elapsed:?} ({:.1} µs/tick)",
        elapsed.as_secs_f64() * 1e6 / ticks as f64
    );

    let want = topo.reference(ticks);
    assert_eq!(trace.len(), want.len());
    for (k, (got, want)) in trace.iter().zip(&want).enumerate() {
        let bits = |v: &Vec<f64>| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(got), bits(want), "tick {k}");
    }
    assert_eq!(plant_drops.total(), 0, "{plant_drops:?}");
    assert_eq!(leader_drops.total(), 0, "{leader_drops:?}");
    for d in follower_drops {
        assert_eq!(d.total(), 0, "{d:?}");
    }
    run.assert_no_resources_left();
}

/// Proves a 1000-tick lock-step over real iceoryx2 computes the single-thread numbers bit for
/// bit, with busy-spin waits (slow here: 4 spinning threads on 2 cores).
#[test]
fn lock_step_1000_ticks_spin_works() {
    lock_step(WaitStrategy::Spin, 1000, Topology::pair());
}

/// Proves the lock-step with yield-polling.
#[test]
fn lock_step_1000_ticks_yield_works() {
    lock_step(WaitStrategy::Yield, 1000, Topology::pair());
}

/// Proves the lock-step with blocking event waits.
#[test]
fn lock_step_1000_ticks_block_works() {
    lock_step(WaitStrategy::Block, 1000, Topology::pair());
}

/// Proves the lock-step with the hybrid (yield, then block) wait.
#[test]
fn lock_step_1000_ticks_hybrid_works() {
    lock_step(
        WaitStrategy::Hybrid {
            spin: Duration::from_micros(50),
        },
        1000,
        Topology::pair(),
    );
}

/// Proves the service settings carry a 64-follower swarm in which one share has 63 subscribers.
#[test]
fn lock_step_64_followers_works() {
    lock_step(WaitStrategy::Block, 50, Topology::star_chain(64));
}

// ---------------------------------------------------------------------------------------------
// Rogue samples: a second publisher on the run's services sends what a receiver must drop.
// ---------------------------------------------------------------------------------------------

struct Rogue<T: core::fmt::Debug + ZeroCopySend + 'static> {
    publisher: Publisher<ipc::Service, T, ()>,
}

impl<T: core::fmt::Debug + ZeroCopySend + Copy + 'static> Rogue<T> {
    fn new(node: &Node<ipc::Service>, name: &str, settings: &settings::PubSubSettings) -> Self {
        let factory = open_publish_subscribe::<T>(node, name, settings).unwrap();
        Self {
            publisher: factory.publisher_builder().create().unwrap(),
        }
    }

    fn send(&self, msg: T) {
        self.publisher.send_copy(msg).unwrap();
    }
}

fn rogue_node(run: &TestRun) -> Node<ipc::Service> {
    NodeBuilder::new()
        .name(&NodeName::new(&run.names().node_name(Role::Tool("rogue"))).unwrap())
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .unwrap()
}

/// Proves a follower drops and counts foreign-run, bad-layout, NaN, wrong-vehicle and stale
/// states, and still takes the valid one.
#[test]
fn recv_state_drops_rogue_samples_works() {
    let run = TestRun::new("rogue-state");
    let settings = SwarmServiceSettings::for_swarm(1);
    let tag = run.tag();
    {
        let mut plant = IceoryxPlant::new(&run.id, 1, WaitStrategy::Block).unwrap();
        let mut sut =
            IceoryxFollower::new(&run.id, 0, &[None], &[], 1, WaitStrategy::Block).unwrap();
        let node = rogue_node(&run);
        let rogue = Rogue::<StateMsg>::new(&node, &run.names().state(0), &settings.state);
        let valid = StateMsg {
            run_tag: tag,
            tick: 5,
            ..Default::default()
        };
        rogue.send(StateMsg {
            run_tag: run_tag("another-run"),
            ..valid
        });
        rogue.send(StateMsg {
            layout_version: 99,
            ..valid
        });
        rogue.send(StateMsg {
            p: [0.0, f64::NAN, 0.0],
            ..valid
        });
        rogue.send(StateMsg {
            vehicle: 3,
            ..valid
        });
        assert_eq!(sut.recv_state(5, soon(50)), Err(RecvError::Timeout));
        assert_eq!(
            sut.drops(),
            DropCounters {
                foreign_run: 1,
                bad_layout: 1,
                non_finite: 1,
                wrong_sender: 1,
                ..Default::default()
            }
        );

        rogue.send(StateMsg { tick: 2, ..valid });
        plant
            .publish_state(0, &StateMsg { t: 0.5, ..valid })
            .unwrap();
        let got = sut.recv_state(5, soon(1000)).unwrap();
        assert_eq!(got, StateMsg { t: 0.5, ..valid });
        assert_eq!(sut.drops().stale_tick, 1);
        assert_eq!(sut.drops().total(), 5);
    }
    run.assert_no_resources_left();
}

/// Proves collect_shares drops foreign, wrong-sender and stale shares, keeps a future-tick share
/// for the next tick, and fills the slot of the right tick.
#[test]
fn collect_shares_drops_rogue_and_keeps_future_samples_works() {
    let run = TestRun::new("rogue-share");
    let settings = SwarmServiceSettings::for_swarm(1);
    let tag = run.tag();
    {
        let mut sut =
            IceoryxFollower::new(&run.id, 0, &[None], &[], 1, WaitStrategy::Yield).unwrap();
        let node = rogue_node(&run);
        let rogue = Rogue::<ShareMsg>::new(&node, &run.names().leader_share(), &settings.share);
        let at = |tick| ShareMsg {
            sender: LEADER_INDEX,
            run_tag: tag,
            tick,
            x1: [tick as f64, 0.0, 0.0],
            ..Default::default()
        };
        rogue.send(ShareMsg {
            run_tag: 7,
            ..at(3)
        });
        rogue.send(ShareMsg { sender: 0, ..at(3) });
        rogue.send(at(1));
        let (mut pending, mut out) = ([true], [ShareMsg::default()]);
        assert_eq!(
            sut.collect_shares(3, &mut pending, &mut out, soon(50)),
            Err(RecvError::Timeout)
        );
        assert_eq!(pending, [true]);
        assert_eq!(
            sut.drops(),
            DropCounters {
                foreign_run: 1,
                wrong_sender: 1,
                stale_tick: 1,
                ..Default::default()
            }
        );

        rogue.send(at(4));
        rogue.send(at(3));
        sut.collect_shares(3, &mut pending, &mut out, soon(1000))
            .unwrap();
        assert_eq!((pending, out[0]), ([false], at(3)));
        // Tick 4 arrived before tick 3 was collected: it was held, not dropped.
        let (mut pending, mut out) = ([true], [ShareMsg::default()]);
        sut.collect_shares(4, &mut pending, &mut out, soon(50))
            .unwrap();
        assert_eq!(out[0], at(4));
        assert_eq!(sut.drops().total(), 3);
    }
    run.assert_no_resources_left();
}

/// Proves the plant drops foreign, NaN, future and stale commands and collects the valid one.
#[test]
fn collect_cmds_drops_rogue_samples_works() {
    let run = TestRun::new("rogue-cmd");
    let settings = SwarmServiceSettings::for_swarm(1);
    let tag = run.tag();
    {
        let mut sut = IceoryxPlant::new(&run.id, 1, WaitStrategy::Spin).unwrap();
        let mut follower =
            IceoryxFollower::new(&run.id, 0, &[None], &[], 1, WaitStrategy::Spin).unwrap();
        let node = rogue_node(&run);
        let rogue = Rogue::<CmdMsg>::new(&node, &run.names().cmd(0), &settings.cmd);
        let at = |tick| CmdMsg {
            run_tag: tag,
            tick,
            thrust: 9.81,
            ..Default::default()
        };
        rogue.send(CmdMsg {
            run_tag: 0,
            ..at(1)
        });
        rogue.send(CmdMsg {
            tau: [f64::INFINITY, 0.0, 0.0],
            ..at(1)
        });
        rogue.send(at(9));
        rogue.send(at(0));
        let (mut pending, mut out) = ([true], [CmdMsg::default()]);
        assert_eq!(
            sut.collect_cmds(1, &mut pending, &mut out, soon(50)),
            Err(RecvError::Timeout)
        );
        assert_eq!(
            sut.drops(),
            DropCounters {
                foreign_run: 1,
                non_finite: 1,
                future_tick: 1,
                stale_tick: 1,
                ..Default::default()
            }
        );
        follower.publish_cmd(&at(1)).unwrap();
        let before = now_ns();
        sut.collect_cmds(1, &mut pending, &mut out, soon(1000))
            .unwrap();
        // The plant stamps the arrival of the command.
        let received = out[0].stamps[stamp::CMD_RECEIVED];
        assert!(received >= before && received <= now_ns());
        out[0].stamps[stamp::CMD_RECEIVED] = 0;
        assert_eq!((pending, out[0]), ([false], at(1)));
        assert_eq!(sut.drops().total(), 4);
    }
    run.assert_no_resources_left();
}

// ---------------------------------------------------------------------------------------------
// Liveness, shutdown, cleanup.
// ---------------------------------------------------------------------------------------------

fn spawn_killed_follower(run: &mut TestRun, n: usize, index: usize) -> u32 {
    let mut child = Command::new(env!("CARGO_BIN_EXE_killed_follower_node"))
        .args([run.id.as_str(), &n.to_string(), &index.to_string()])
        .stdout(Stdio::piped())
        .spawn()
        .expect("failed to start killed_follower_node");
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    assert_eq!(line.trim(), "ready", "the fixture did not start");
    let pid = child.id();
    run.children.push(child);
    pid
}

fn sigkill(run: &mut TestRun, pid: u32) {
    // SAFETY: kill(2) on the PID of a child this test started and has not reaped yet.
    assert_eq!(unsafe { libc::kill(pid as i32, libc::SIGKILL) }, 0);
    if let Some(child) = run.children.iter_mut().find(|c| c.id() == pid) {
        let _ = child.wait();
    }
}

/// Proves the plant learns that a follower process died by SIGKILL, and that its stale
/// resources are removed so that nothing of the run remains.
#[test]
fn dead_peers_reports_sigkilled_follower_works() {
    let mut run = TestRun::new("sigkill");
    {
        let mut sut = IceoryxPlant::new(&run.id, 2, WaitStrategy::Block).unwrap();
        let pid = spawn_killed_follower(&mut run, 2, 1);
        assert!(sut.dead_peers().is_empty());
        assert!(sut.follower_connected(1));

        let killed = Instant::now();
        sigkill(&mut run, pid);
        let mut lost = Vec::new();
        while lost.is_empty() && killed.elapsed() < Duration::from_secs(5) {
            lost = sut.dead_peers();
            thread::sleep(Duration::from_millis(1));
        }
        println!("SIGKILLed follower reported after {:?}", killed.elapsed());
        assert_eq!(lost, vec![run.names().node_name(Role::Follower(1))]);
        // Reported once only.
        assert!(sut.dead_peers().is_empty());
        // Its subscriber was removed with the stale resources (here, or by another process
        // that got to the dead node first).
        let give_up = Instant::now() + Duration::from_secs(2);
        while sut.follower_connected(1) && Instant::now() < give_up {
            thread::sleep(Duration::from_millis(5));
        }
        assert!(!sut.follower_connected(1));
    }
    run.assert_no_resources_left();
}

/// Proves cleanup_stale_nodes removes what a SIGKILLed process left in shared memory.
#[test]
fn cleanup_stale_nodes_removes_sigkilled_node_works() {
    let mut run = TestRun::new("stale");
    let pid = spawn_killed_follower(&mut run, 1, 0);
    let (nodes, services) = run_resources(&run.id).unwrap();
    assert_eq!(nodes, vec![run.names().node_name(Role::Follower(0))]);
    assert!(services.contains(&run.names().state(0)), "{services:?}");
    sigkill(&mut run, pid);
    // Another process on the host may clean it up first; either way it must go.
    let _ = cleanup_stale_nodes();
    run.assert_no_resources_left();
}

/// Proves a follower waiting for a state returns PeerLost when the plant goes away.
#[test]
fn recv_state_reports_lost_plant_works() {
    let run = TestRun::new("plant-lost");
    {
        let plant = IceoryxPlant::new(&run.id, 1, WaitStrategy::Block).unwrap();
        let mut sut =
            IceoryxFollower::new(&run.id, 0, &[None], &[], 1, WaitStrategy::Block).unwrap();
        assert!(sut.plant_alive());
        drop(plant);
        let started = Instant::now();
        assert_eq!(
            sut.recv_state(0, soon(5000)),
            Err(RecvError::PeerLost(run.names().node_name(Role::Plant)))
        );
        // Liveness is checked every 100 ms; allow for a loaded host.
        assert!(started.elapsed() < Duration::from_secs(3));
        assert!(!sut.plant_alive());
    }
    run.assert_no_resources_left();
}

/// Proves every wait strategy returns Shutdown promptly once the flag is raised.
#[test]
fn waits_return_on_shutdown_flag_works() {
    let run = TestRun::new("shutdown");
    for wait in [
        WaitStrategy::Spin,
        WaitStrategy::Yield,
        WaitStrategy::Block,
        WaitStrategy::default(),
    ] {
        let mut sut = IceoryxLeader::new(&run.id, &[], 1, wait).unwrap();
        let flag = Arc::new(AtomicBool::new(false));
        sut.set_shutdown_flag(flag.clone());
        let raiser = thread::spawn(move || {
            thread::sleep(Duration::from_millis(30));
            flag.store(true, Ordering::Relaxed);
        });
        let started = Instant::now();
        assert_eq!(sut.recv_clock(0, soon(5000)), Err(RecvError::Shutdown));
        assert!(started.elapsed() < Duration::from_secs(2), "{wait}");
        raiser.join().unwrap();
    }
    run.assert_no_resources_left();
}

/// Proves bad constructor arguments are refused with an error, not a panic.
#[test]
fn constructors_refuse_bad_arguments_works() {
    let run = TestRun::new("args");
    let w = WaitStrategy::Block;
    assert!(matches!(
        IceoryxPlant::new("bad/id", 1, w),
        Err(TransportError::InvalidRunId(_))
    ));
    assert!(IceoryxPlant::new(&run.id, 0, w).is_err());
    assert!(IceoryxFollower::new(&run.id, 2, &[None], &[], 2, w).is_err());
    assert!(IceoryxFollower::new(&run.id, 0, &[Some(0)], &[], 2, w).is_err());
    assert!(IceoryxFollower::new(&run.id, 0, &[Some(1), Some(1)], &[], 2, w).is_err());
    assert!(IceoryxFollower::new(&run.id, 0, &[None], &[5], 2, w).is_err());
    assert!(IceoryxLeader::new(&run.id, &[1, 1], 2, w).is_err());
    run.assert_no_resources_left();
}

// ---------------------------------------------------------------------------------------------
// The latency floor.
// ---------------------------------------------------------------------------------------------

/// Proves the ping-pong benchmark round-trips every ping for each strategy and prints the
/// figures (server on a thread here; `examples/pingpong.rs` runs it in a second process).
#[test]
fn ping_pong_round_trips_works() {
    let _serial = serial();
    let run = TestRun::new("pingpong");
    for wait in [
        WaitStrategy::Spin,
        WaitStrategy::Yield,
        WaitStrategy::Block,
        WaitStrategy::default(),
    ] {
        let id = run.id.clone();
        let server = thread::spawn(move || ping_pong_server(&id, wait));
        let rtts = ping_pong_client(&run.id, wait, 2000).unwrap();
        let served = server.join().unwrap().unwrap();
        assert_eq!(rtts.len(), 2000);
        assert_eq!(served, 2000 + 200);
        let s = summarize(&rtts);
        assert!(s.min > 0 && s.p50 <= s.p99 && s.p99 <= s.max);
        println!(
            "ping-pong (threads) {wait}: p50 {:.2} µs, p99 {:.2} µs",
            s.p50 as f64 / 1e3,
            s.p99 as f64 / 1e3
        );
    }
    run.assert_no_resources_left();
}

/// Proves a follower that subscribes after the plant published a state still gets it: history
/// plus the refresh the plant does while it waits for commands.
#[test]
fn late_subscriber_gets_last_state_works() {
    let run = TestRun::new("late");
    let tag = run.tag();
    {
        let mut plant = IceoryxPlant::new(&run.id, 1, WaitStrategy::Block).unwrap();
        let state = StateMsg {
            run_tag: tag,
            tick: 0,
            ..Default::default()
        };
        plant.publish_state(0, &state).unwrap();
        let mut sut =
            IceoryxFollower::new(&run.id, 0, &[None], &[], 1, WaitStrategy::Block).unwrap();
        let (mut pending, mut out) = ([true], [CmdMsg::default()]);
        assert_eq!(
            plant.collect_cmds(0, &mut pending, &mut out, soon(30)),
            Err(RecvError::Timeout)
        );
        assert_eq!(sut.recv_state(0, soon(10)), Ok(state));
    }
    run.assert_no_resources_left();
}

/// Proves a follower with a last tick drops states and shares beyond it as `future_tick` (a
/// foreign publisher's; without the bound the far-future state would be taken as the newest)
/// and still takes the valid ones.
#[test]
fn set_last_tick_drops_samples_beyond_the_run_works() {
    let run = TestRun::new("rogue-future");
    let settings = SwarmServiceSettings::for_swarm(1);
    let tag = run.tag();
    {
        let mut sut =
            IceoryxFollower::new(&run.id, 0, &[None], &[], 1, WaitStrategy::Block).unwrap();
        sut.set_last_tick(100);
        let node = rogue_node(&run);
        let states = Rogue::<StateMsg>::new(&node, &run.names().state(0), &settings.state);
        let shares = Rogue::<ShareMsg>::new(&node, &run.names().leader_share(), &settings.share);
        let state = StateMsg {
            run_tag: tag,
            tick: 5,
            ..Default::default()
        };
        let share = ShareMsg {
            sender: LEADER_INDEX,
            run_tag: tag,
            tick: 5,
            ..Default::default()
        };
        states.send(StateMsg {
            tick: 1 << 40,
            ..state
        });
        states.send(state);
        assert_eq!(sut.recv_state(0, soon(1000)), Ok(state));
        shares.send(ShareMsg { tick: 101, ..share });
        shares.send(share);
        let (mut pending, mut out) = (vec![true], vec![ShareMsg::default()]);
        sut.collect_shares(5, &mut pending, &mut out, soon(1000))
            .unwrap();
        assert_eq!(out[0], share);
        assert_eq!(sut.drops().future_tick, 2);
        assert_eq!(sut.drops().total(), 2);
    }
    run.assert_no_resources_left();
}
