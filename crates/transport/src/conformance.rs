//! The conformance suite: the tests every backend must pass, written once and instantiated
//! per backend with [`conformance_suite!`](crate::conformance_suite):
//!
//! ```ignore
//! ptswarm_transport::conformance_suite!(MyBackend, doomed = start_follower_in_a_process);
//! ```
//!
//! `doomed` starts follower `index` of a swarm of `n` in run `run_id` *elsewhere* (another
//! process for a process backend: `ptswarm-transports`' `doomed_follower` fixture) and returns
//! a closure that kills it as SIGKILL would; [`inproc_doomed`] does it for the in-process
//! backend. Every test uses its own run id and checks that nothing of its run remains.
//!
//! The functions are public so the macro can call them; they panic on failure, as tests do.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, RwLock, RwLockWriteGuard};
use std::thread;
use std::time::{Duration, Instant};

use ptswarm_msgs::{
    run_tag, ClockMsg, CmdMsg, Message, Role, ServiceNames, ShareMsg, StateMsg, TelemetryMsg,
    LEADER_INDEX,
};

use crate::backend::{Backend, BackendNode, Channel, Notify, Publish};
use crate::pingpong::{ping_pong_client, ping_pong_server, RoundTripStats};
use crate::*;

/// Starts a follower elsewhere; the returned closure kills it (SIGKILL-like).
pub type Doomed = Box<dyn FnOnce()>;

/// Instantiates the conformance suite for a backend: one `#[test]` per property.
#[macro_export]
macro_rules! conformance_suite {
    ($backend:ty, doomed = $doomed:expr) => {
        use $crate::conformance as __c;
        #[test]
        fn lock_step_1000_ticks_spin_works() {
            __c::lock_step::<$backend>($crate::WaitStrategy::Spin, 1000, __c::Topology::pair());
        }
        #[test]
        fn lock_step_1000_ticks_yield_works() {
            __c::lock_step::<$backend>($crate::WaitStrategy::Yield, 1000, __c::Topology::pair());
        }
        #[test]
        fn lock_step_1000_ticks_block_works() {
            __c::lock_step::<$backend>($crate::WaitStrategy::Block, 1000, __c::Topology::pair());
        }
        #[test]
        fn lock_step_1000_ticks_hybrid_works() {
            __c::lock_step::<$backend>(
                $crate::WaitStrategy::default(),
                1000,
                __c::Topology::pair(),
            );
        }
        #[test]
        fn lock_step_1000_ticks_timed_works() {
            __c::lock_step::<$backend>(
                "timed".parse().expect("timed"),
                1000,
                __c::Topology::pair(),
            );
        }
        #[test]
        fn lock_step_200_ticks_timed_with_a_period_works() {
            // A period the (unpaced) lock-step does not keep: the learned phases are wrong,
            // the waits must still complete.
            __c::lock_step::<$backend>(
                "timed:100@1000".parse().expect("timed"),
                200,
                __c::Topology::pair(),
            );
        }
        #[test]
        fn lock_step_64_followers_works() {
            __c::lock_step::<$backend>(
                $crate::WaitStrategy::Block,
                50,
                __c::Topology::star_chain(64),
            );
        }
        #[test]
        fn recv_state_drops_bad_samples_works() {
            __c::recv_state_drops_bad_samples::<$backend>();
        }
        #[test]
        fn collect_shares_drops_bad_and_keeps_future_samples_works() {
            __c::collect_shares_drops_bad_and_keeps_future_samples::<$backend>();
        }
        #[test]
        fn collect_cmds_drops_bad_samples_works() {
            __c::collect_cmds_drops_bad_samples::<$backend>();
        }
        #[test]
        fn impersonation_is_dropped_where_the_link_proves_the_sender_works() {
            __c::impersonation::<$backend>();
        }
        #[test]
        fn forged_cmd_clock_and_share_are_untrusted_works() {
            __c::forged_cmd_clock_and_share_are_untrusted::<$backend>();
        }
        #[test]
        fn recv_state_keeps_to_its_tick_window_works() {
            __c::recv_state_keeps_to_its_tick_window::<$backend>();
        }
        #[test]
        fn collect_shares_holds_only_the_next_tick_works() {
            __c::collect_shares_holds_only_the_next_tick::<$backend>();
        }
        #[test]
        fn recv_clock_keeps_to_its_tick_window_works() {
            __c::recv_clock_keeps_to_its_tick_window::<$backend>();
        }
        #[test]
        fn late_subscriber_gets_last_state_works() {
            __c::late_subscriber_gets_last_state::<$backend>();
        }
        #[test]
        fn set_last_tick_drops_samples_beyond_the_run_works() {
            __c::set_last_tick_drops_samples_beyond_the_run::<$backend>();
        }
        #[test]
        fn waits_return_on_shutdown_flag_works() {
            __c::waits_return_on_shutdown_flag::<$backend>();
        }
        #[test]
        fn recv_state_reports_lost_plant_works() {
            __c::recv_state_reports_lost_plant::<$backend>();
        }
        #[test]
        fn dead_peers_reports_killed_follower_works() {
            __c::dead_peers_reports_killed_follower::<$backend>(&$doomed);
        }
        #[test]
        fn dead_peers_reports_follower_killed_between_polls_works() {
            __c::dead_peers_reports_follower_killed_between_polls::<$backend>(&$doomed);
        }
        #[test]
        fn cleanup_stale_removes_killed_node_works() {
            __c::cleanup_stale_removes_killed_node::<$backend>(&$doomed);
        }
        #[test]
        fn constructors_refuse_bad_arguments_works() {
            __c::constructors_refuse_bad_arguments::<$backend>();
        }
        #[test]
        fn ping_pong_round_trips_works() {
            __c::ping_pong_round_trips::<$backend>();
        }
        #[test]
        fn telemetry_reaches_a_reader_works() {
            __c::telemetry_reaches_a_reader::<$backend>();
        }
    };
}

/// A unique run id, and cleanup of what a failed test may leave behind.
pub struct TestRun<B: Backend> {
    /// The run id.
    pub id: String,
    _b: std::marker::PhantomData<B>,
}

impl<B: Backend> TestRun<B> {
    /// A fresh run id mentioning `what`.
    pub fn new(what: &str) -> Self {
        static COUNTER: AtomicUsize = AtomicUsize::new(0);
        let id = format!(
            "c{}-{}-{what}",
            std::process::id(),
            COUNTER.fetch_add(1, Ordering::Relaxed)
        );
        Self {
            id,
            _b: std::marker::PhantomData,
        }
    }

    /// The run's names.
    pub fn names(&self) -> ServiceNames {
        ServiceNames::new(&self.id).expect("valid run id")
    }

    /// The run's tag.
    pub fn tag(&self) -> u64 {
        run_tag(&self.id)
    }

    /// Polls until nothing of the run remains (another process may be cleaning up).
    pub fn assert_no_resources_left(&self) {
        let give_up = Instant::now() + Duration::from_secs(3);
        loop {
            let left = B::run_resources(&self.names()).expect("list run resources");
            if left.is_empty() {
                return;
            }
            assert!(
                Instant::now() < give_up,
                "{} run {} left {left:?}",
                B::NAME,
                self.id
            );
            thread::sleep(Duration::from_millis(20));
        }
    }

    /// A raw node of `role` in this run, to send what a well-behaved endpoint never would.
    pub fn raw(&self, role: Role, n: usize) -> Raw<B> {
        Raw {
            ports: Vec::new(),
            node: B::open_node(&self.names(), role, n.into()).expect("open raw node"),
        }
    }
}

impl<B: Backend> Drop for TestRun<B> {
    fn drop(&mut self) {
        clean_up::<B>();
    }
}

/// Held for writing by a test that waits for the plant to report a killed follower, for
/// reading by every clean-up of the suite: a clean-up ([`Backend::cleanup_stale`]) removes every
/// dead process's resources on the host, a killed follower's among them, and a test's plant that
/// polled only after another test's clean-up found nothing dead (iceoryx2's dead node, a Unix
/// socket with no listener) to report.
fn cleanup_lock() -> &'static RwLock<()> {
    static LOCK: RwLock<()> = RwLock::new(());
    &LOCK
}

/// [`Backend::cleanup_stale`], unless a test is waiting for a killed follower to be reported.
fn clean_up<B: Backend>() -> usize {
    let _g = cleanup_lock().read().unwrap_or_else(|e| e.into_inner());
    B::cleanup_stale()
}

/// Keeps the suite's clean-ups away while a killed follower waits to be reported.
fn no_clean_up() -> RwLockWriteGuard<'static, ()> {
    cleanup_lock().write().unwrap_or_else(|e| e.into_inner())
}

/// A raw node: publishes whatever a test wants on any channel.
pub struct Raw<B: Backend> {
    /// Publishers opened so far, kept open: a pub/sub backend may discard the unread samples
    /// of a publisher that goes away.
    ports: Vec<(Channel, Box<dyn std::any::Any>)>,
    /// The node (dropped last).
    pub node: B::Node,
}

impl<B: Backend> Raw<B> {
    /// Sends `msgs` on `channel` to `reader` and wakes it.
    pub fn send<M: Message>(&mut self, channel: Channel, reader: Role, msgs: &[M])
    where
        <B::Node as BackendNode>::Publisher<M>: 'static,
    {
        type P<B, M> = <<B as Backend>::Node as BackendNode>::Publisher<M>;
        let pos = self
            .ports
            .iter()
            .position(|(c, p)| *c == channel && p.is::<P<B, M>>());
        let pos = match pos {
            Some(pos) => pos,
            None => {
                let p = self
                    .node
                    .publisher::<M>(channel, &[reader])
                    .expect("raw publisher");
                self.ports.push((channel, Box::new(p)));
                self.ports.len() - 1
            }
        };
        let p = self.ports[pos]
            .1
            .downcast_mut::<P<B, M>>()
            .expect("publisher of this type");
        let mut wake = self.node.notifier(reader).expect("raw notifier");
        // Let the reader connect (pub/sub backends deliver only to connected subscribers).
        let give_up = Instant::now() + Duration::from_secs(2);
        while p.subscribers() == 0 && Instant::now() < give_up {
            thread::sleep(Duration::from_millis(1));
        }
        p.refresh();
        for m in msgs {
            p.send(m).expect("raw send");
        }
        wake.notify().expect("raw notify");
    }
}

/// Heavy tests (lock-step, ping-pong) run one at a time: small hosts have 2 cores.
pub fn serial() -> MutexGuard<'static, ()> {
    static SERIAL: Mutex<()> = Mutex::new(());
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

fn soon(ms: u64) -> Instant {
    Instant::now() + Duration::from_millis(ms)
}

/// A graph for the lock-step tests: in-neighbour slots and out-neighbours of each follower,
/// and the leader's out-neighbours.
#[derive(Clone)]
pub struct Topology {
    ins: Vec<Vec<Option<usize>>>,
    outs: Vec<Vec<usize>>,
    leader_outs: Vec<usize>,
}

impl Topology {
    /// F0 hears the leader and F1, F1 hears F0.
    pub fn pair() -> Self {
        Self::from_ins(vec![vec![None, Some(1)], vec![Some(0)]])
    }

    /// F0 hears the leader; every other follower hears F0 and its predecessor: F0's share has
    /// n - 1 readers.
    pub fn star_chain(n: usize) -> Self {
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

type Outcome<T> = Result<T, String>;

/// Plant, leader and followers on threads compute the single-thread numbers bit for bit, with
/// no drop, no peer reported lost and nothing left behind. The plant starts first and
/// publishes tick 0 before anyone connected: the backend must re-deliver it.
pub fn lock_step<B: Backend>(wait: WaitStrategy, ticks: u64, topo: Topology)
where
    Plant<B>: 'static,
{
    let _serial = serial();
    let run = TestRun::<B>::new("lockstep");
    let id = run.id.clone();
    let tag = run.tag();
    let n = topo.n();
    // Tick 0 waits for every endpoint of the run to be constructed, on a loaded 2-core host.
    let timeout = |k: u64| Duration::from_secs(if k == 0 { 60 } else { 30 });

    let plant = {
        let id = id.clone();
        thread::spawn(move || -> Outcome<(Vec<Vec<f64>>, DropCounters)> {
            let mut sut = Plant::<B>::new(&id, n, wait).map_err(|e| e.to_string())?;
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
                    if (cmd.tick, cmd.vehicle) != (k, i as u32) {
                        return Err(format!("plant tick {k}: command {cmd:?} in slot {i}"));
                    }
                    p[i] = cmd.thrust;
                }
                trace.push(p.clone());
                if k % 100 == 1 {
                    let lost = sut.dead_peers();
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
        thread::spawn(move || -> Outcome<DropCounters> {
            let mut sut = Leader::<B>::new(&id, &outs, n, wait).map_err(|e| e.to_string())?;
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
            thread::spawn(move || -> Outcome<DropCounters> {
                let mut sut =
                    Follower::<B>::new(&id, i, &ins, &outs, n, wait).map_err(|e| e.to_string())?;
                sut.set_last_tick(ticks);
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
                        if (s.tick, s.sender) != (k, want) {
                            return Err(format!(
                                "follower {i} tick {k}: share {s:?} in slot {slot}"
                            ));
                        }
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
    let plant = plant.join().expect("plant thread");
    let leader = leader.join().expect("leader thread");
    let followers: Vec<_> = followers
        .into_iter()
        .map(|f| f.join().expect("follower thread"))
        .collect();
    let errors: Vec<&String> = followers
        .iter()
        .filter_map(|f| f.as_ref().err())
        .chain(leader.as_ref().err())
        .chain(plant.as_ref().err())
        .collect();
    assert!(errors.is_empty(), "{errors:#?}");
    let (trace, plant_drops) = plant.expect("checked");
    let leader_drops = leader.expect("checked");
    let elapsed = started.elapsed();
    println!(
        "lock-step {} {wait}, {n} followers on threads: {ticks} ticks in {elapsed:?} ({:.1} µs/tick)",
        B::NAME,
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
    for d in followers {
        let d = d.expect("checked");
        assert_eq!(d.total(), 0, "{d:?}");
    }
    run.assert_no_resources_left();
}

/// A follower drops and counts foreign-run, bad-layout, NaN, wrong-vehicle and stale states
/// (sent on its state channel by a raw "plant"), and still takes the valid one.
pub fn recv_state_drops_bad_samples<B: Backend>() {
    let run = TestRun::<B>::new("bad-state");
    let tag = run.tag();
    {
        let mut sut =
            Follower::<B>::new(&run.id, 0, &[None], &[], 1, WaitStrategy::Block).expect("follower");
        let mut plant = run.raw(Role::Plant, 1);
        let valid = StateMsg {
            run_tag: tag,
            tick: 5,
            ..Default::default()
        };
        let bad = [
            StateMsg {
                run_tag: run_tag("another-run"),
                ..valid
            },
            StateMsg {
                layout_version: 99,
                ..valid
            },
            StateMsg {
                p: [0.0, f64::NAN, 0.0],
                ..valid
            },
            StateMsg {
                vehicle: 3,
                ..valid
            },
        ];
        plant.send(Channel::State(0), Role::Follower(0), &bad);
        assert!(matches!(
            sut.recv_state(5, soon(100)),
            Err(RecvError::Timeout)
        ));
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
        plant.send(
            Channel::State(0),
            Role::Follower(0),
            &[StateMsg { tick: 2, ..valid }, StateMsg { t: 0.5, ..valid }],
        );
        let got = sut.recv_state(5, soon(1000)).expect("valid state");
        assert_eq!(got, StateMsg { t: 0.5, ..valid });
        assert_eq!(sut.drops().stale_tick, 1);
        assert_eq!(sut.drops().total(), 5);
    }
    run.assert_no_resources_left();
}

/// `collect_shares` drops foreign, wrong-sender and stale shares, keeps a future-tick share
/// for the next tick, and fills the slot of the right tick.
pub fn collect_shares_drops_bad_and_keeps_future_samples<B: Backend>() {
    let run = TestRun::<B>::new("bad-share");
    let tag = run.tag();
    {
        let mut sut =
            Follower::<B>::new(&run.id, 0, &[None], &[], 1, WaitStrategy::Yield).expect("follower");
        let mut leader = run.raw(Role::Leader, 1);
        let share = |tick: u64| ShareMsg {
            sender: LEADER_INDEX,
            run_tag: tag,
            tick,
            x1: [tick as f64, 0.0, 0.0],
            ..Default::default()
        };
        leader.send(
            Channel::Share(None),
            Role::Follower(0),
            &[
                ShareMsg {
                    run_tag: run_tag("another-run"),
                    ..share(3)
                },
                ShareMsg {
                    sender: 7,
                    ..share(3)
                },
                share(2),
                share(4),
            ],
        );
        let (mut pending, mut out) = (vec![true], vec![ShareMsg::default()]);
        assert!(matches!(
            sut.collect_shares(3, &mut pending, &mut out, soon(100)),
            Err(RecvError::Timeout)
        ));
        assert!(pending[0]);
        leader.send(Channel::Share(None), Role::Follower(0), &[share(3)]);
        sut.collect_shares(3, &mut pending, &mut out, soon(1000))
            .expect("share of tick 3");
        assert_eq!(out[0], share(3));
        // The future one was held for tick 4.
        let (mut pending, mut out) = (vec![true], vec![ShareMsg::default()]);
        sut.collect_shares(4, &mut pending, &mut out, soon(10))
            .expect("held share of tick 4");
        assert_eq!(out[0], share(4));
        let d = sut.drops();
        assert_eq!(
            (d.foreign_run, d.wrong_sender, d.stale_tick),
            (1, 1, 1),
            "{d:?}"
        );
        assert_eq!(d.total(), 3);
    }
    run.assert_no_resources_left();
}

/// `collect_cmds` drops a command of another run, the wrong vehicle, a NaN, a stale and a
/// future tick, stamps the accepted one, and fills only the right slots.
pub fn collect_cmds_drops_bad_samples<B: Backend>() {
    let run = TestRun::<B>::new("bad-cmd");
    let tag = run.tag();
    {
        let mut sut = Plant::<B>::new(&run.id, 2, WaitStrategy::Block).expect("plant");
        let mut f1 = run.raw(Role::Follower(1), 2);
        let valid = CmdMsg {
            vehicle: 1,
            run_tag: tag,
            tick: 7,
            thrust: 2.5,
            ..Default::default()
        };
        f1.send(
            Channel::Cmd(1),
            Role::Plant,
            &[
                CmdMsg {
                    run_tag: run_tag("another-run"),
                    ..valid
                },
                CmdMsg {
                    vehicle: 0,
                    ..valid
                },
                CmdMsg {
                    thrust: f64::INFINITY,
                    ..valid
                },
                CmdMsg { tick: 6, ..valid },
            ],
        );
        let mut pending = vec![false, true];
        let mut out = vec![CmdMsg::default(); 2];
        assert!(matches!(
            sut.collect_cmds(7, &mut pending, &mut out, soon(100)),
            Err(RecvError::Timeout)
        ));
        f1.send(
            Channel::Cmd(1),
            Role::Plant,
            &[CmdMsg { tick: 8, ..valid }, valid],
        );
        sut.collect_cmds(7, &mut pending, &mut out, soon(1000))
            .expect("command of tick 7");
        assert_eq!(pending, vec![false, false]);
        assert_eq!(out[0], CmdMsg::default());
        assert_eq!((out[1].tick, out[1].thrust), (7, 2.5));
        assert!(out[1].stamps[ptswarm_msgs::stamp::CMD_RECEIVED] > 0);
        assert_eq!(
            sut.drops(),
            DropCounters {
                foreign_run: 1,
                wrong_sender: 1,
                non_finite: 1,
                stale_tick: 1,
                future_tick: 1,
                ..Default::default()
            }
        );
    }
    run.assert_no_resources_left();
}

/// A state valid in every field (tick included) sent by nodes that are not the plant — a tool
/// and the leader — is dropped as `untrusted_publisher` by a backend whose link proves the
/// sender ([`Backend::PROVES_SENDER`]), taken otherwise; the plant's own is taken.
pub fn impersonation<B: Backend>() {
    let run = TestRun::<B>::new("impostor");
    let tag = run.tag();
    {
        let mut sut =
            Follower::<B>::new(&run.id, 0, &[None], &[], 1, WaitStrategy::Block).expect("follower");
        let mut rogue = run.raw(Role::Tool("rogue"), 1);
        let mut leader = run.raw(Role::Leader, 1);
        let state = StateMsg {
            run_tag: tag,
            tick: 1,
            ..Default::default()
        };
        rogue.send(Channel::State(0), Role::Follower(0), &[state]);
        leader.send(Channel::State(0), Role::Follower(0), &[state]);
        let got = sut.recv_state(0, soon(200));
        if B::PROVES_SENDER {
            assert!(matches!(got, Err(RecvError::Timeout)), "{got:?}");
            assert_eq!(
                sut.drops(),
                DropCounters {
                    untrusted_publisher: 2,
                    ..Default::default()
                }
            );
            let mut plant = run.raw(Role::Plant, 1);
            plant.send(Channel::State(0), Role::Follower(0), &[state]);
            assert_eq!(sut.recv_state(0, soon(1000)).expect("the plant's"), state);
        } else {
            assert_eq!(got.expect("taken"), state);
        }
    }
    run.assert_no_resources_left();
}

/// A command, a clock and a share valid in every field from a tool's node are dropped as
/// `untrusted_publisher` by the plant, the leader and a follower (where the link proves the
/// sender); a sample with a wrong claimed origin from it stays `wrong_sender`.
pub fn forged_cmd_clock_and_share_are_untrusted<B: Backend>() {
    let run = TestRun::<B>::new("forged");
    let tag = run.tag();
    if !B::PROVES_SENDER {
        return;
    }
    {
        let mut plant = Plant::<B>::new(&run.id, 2, WaitStrategy::Block).expect("plant");
        let mut leader = Leader::<B>::new(&run.id, &[0], 2, WaitStrategy::Block).expect("leader");
        let mut follower =
            Follower::<B>::new(&run.id, 0, &[None], &[], 2, WaitStrategy::Block).expect("follower");
        let mut rogue = run.raw(Role::Tool("rogue"), 2);
        let cmd = CmdMsg {
            vehicle: 1,
            run_tag: tag,
            tick: 3,
            ..Default::default()
        };
        rogue.send(
            Channel::Cmd(1),
            Role::Plant,
            &[cmd, CmdMsg { vehicle: 7, ..cmd }],
        );
        // Both commands pending, as in a run: a backend may file the sample that claims no
        // vehicle of the swarm under any command channel (UDS: the first of that size).
        let (mut pending, mut out) = (vec![true, true], vec![CmdMsg::default(); 2]);
        assert!(matches!(
            plant.collect_cmds(3, &mut pending, &mut out, soon(200)),
            Err(RecvError::Timeout)
        ));
        assert_eq!(
            plant.drops(),
            DropCounters {
                untrusted_publisher: 1,
                wrong_sender: 1,
                ..Default::default()
            }
        );
        let clock = ClockMsg {
            run_tag: tag,
            tick: 0,
            ..Default::default()
        };
        rogue.send(Channel::Clock, Role::Leader, &[clock]);
        assert!(matches!(
            leader.recv_clock(0, soon(200)),
            Err(RecvError::Timeout)
        ));
        assert_eq!(
            leader.drops(),
            DropCounters {
                untrusted_publisher: 1,
                ..Default::default()
            }
        );
        let share = ShareMsg {
            sender: LEADER_INDEX,
            run_tag: tag,
            tick: 0,
            ..Default::default()
        };
        // Of the tick collected and of the next (which would be held).
        rogue.send(
            Channel::Share(None),
            Role::Follower(0),
            &[share, ShareMsg { tick: 1, ..share }],
        );
        let (mut pending, mut out) = (vec![true], vec![ShareMsg::default()]);
        assert!(matches!(
            follower.collect_shares(0, &mut pending, &mut out, soon(200)),
            Err(RecvError::Timeout)
        ));
        let (mut pending, mut out) = (vec![true], vec![ShareMsg::default()]);
        assert!(matches!(
            follower.collect_shares(1, &mut pending, &mut out, soon(50)),
            Err(RecvError::Timeout)
        ));
        assert_eq!(
            follower.drops(),
            DropCounters {
                untrusted_publisher: 2,
                ..Default::default()
            }
        );
    }
    run.assert_no_resources_left();
}

/// A follower takes its first state whatever its tick (start-up, a rejoin); then only the
/// state of the tick it answered or the next: two ahead is `future_tick`, unless the plant
/// says this follower was declared lost (`REJOIN_ALLOWED`) or ends the run (END).
pub fn recv_state_keeps_to_its_tick_window<B: Backend>() {
    let run = TestRun::<B>::new("window");
    let tag = run.tag();
    {
        let mut sut =
            Follower::<B>::new(&run.id, 0, &[None], &[], 1, WaitStrategy::Block).expect("follower");
        sut.set_last_tick(1000);
        let mut plant = run.raw(Role::Plant, 1);
        let state = |tick: u64| StateMsg {
            run_tag: tag,
            tick,
            ..Default::default()
        };
        plant.send(Channel::State(0), Role::Follower(0), &[state(200)]);
        assert_eq!(sut.recv_state(0, soon(1000)).expect("first").tick, 200);
        // Answered 200: 202 is beyond the window, 201 is taken.
        plant.send(Channel::State(0), Role::Follower(0), &[state(202)]);
        assert!(matches!(
            sut.recv_state(200, soon(100)),
            Err(RecvError::Timeout)
        ));
        assert_eq!(sut.drops().future_tick, 1);
        plant.send(
            Channel::State(0),
            Role::Follower(0),
            &[state(202), state(201)],
        );
        assert_eq!(sut.recv_state(200, soon(1000)).expect("k+1").tick, 201);
        assert_eq!(sut.drops().future_tick, 2);
        // A re-offer of the tick answered is in the window too.
        plant.send(Channel::State(0), Role::Follower(0), &[state(201)]);
        assert_eq!(sut.recv_state(201, soon(1000)).expect("k").tick, 201);
        // Declared lost, the plant went on: re-synchronise.
        let lost = StateMsg {
            flags: ptswarm_msgs::state_flags::REJOIN_ALLOWED,
            ..state(500)
        };
        plant.send(Channel::State(0), Role::Follower(0), &[lost]);
        assert_eq!(sut.recv_state(201, soon(1000)).expect("lost"), lost);
        let end = StateMsg {
            flags: ptswarm_msgs::state_flags::END,
            ..state(1000)
        };
        plant.send(Channel::State(0), Role::Follower(0), &[end]);
        assert_eq!(sut.recv_state(500, soon(1000)).expect("end"), end);
        assert_eq!(sut.drops().total(), 2);
    }
    run.assert_no_resources_left();
}

/// `collect_shares` holds a share of the next tick only: two ahead is `future_tick`.
pub fn collect_shares_holds_only_the_next_tick<B: Backend>() {
    let run = TestRun::<B>::new("hold");
    let tag = run.tag();
    {
        let mut sut =
            Follower::<B>::new(&run.id, 0, &[None], &[], 1, WaitStrategy::Block).expect("follower");
        let mut leader = run.raw(Role::Leader, 1);
        let share = |tick: u64| ShareMsg {
            sender: LEADER_INDEX,
            run_tag: tag,
            tick,
            ..Default::default()
        };
        leader.send(
            Channel::Share(None),
            Role::Follower(0),
            &[share(12), share(11), share(10)],
        );
        let (mut pending, mut out) = (vec![true], vec![ShareMsg::default()]);
        sut.collect_shares(10, &mut pending, &mut out, soon(1000))
            .expect("share 10");
        assert_eq!(out[0], share(10));
        let (mut pending, mut out) = (vec![true], vec![ShareMsg::default()]);
        sut.collect_shares(11, &mut pending, &mut out, soon(1000))
            .expect("held share 11");
        assert_eq!(out[0], share(11));
        let (mut pending, mut out) = (vec![true], vec![ShareMsg::default()]);
        assert!(matches!(
            sut.collect_shares(12, &mut pending, &mut out, soon(50)),
            Err(RecvError::Timeout)
        ));
        assert_eq!(
            sut.drops(),
            DropCounters {
                future_tick: 1,
                ..Default::default()
            }
        );
    }
    run.assert_no_resources_left();
}

/// The leader takes its first clock whatever its tick, then `k` or `k + 1`; a clock further
/// ahead is dropped as `future_tick` the first time, and taken when the plant's clock is seen
/// ahead again at a later tick (the plant went on while the leader was silent) or at the same
/// tick (the plant's re-offer: it waits there for the leader's share, and the clocks in between
/// never reached the leader); END always.
pub fn recv_clock_keeps_to_its_tick_window<B: Backend>() {
    let run = TestRun::<B>::new("clock-window");
    let tag = run.tag();
    {
        let mut sut = Leader::<B>::new(&run.id, &[], 1, WaitStrategy::Block).expect("leader");
        let mut plant = run.raw(Role::Plant, 1);
        let clock = |tick: u64| ClockMsg {
            run_tag: tag,
            tick,
            ..Default::default()
        };
        // A clock ahead of the window `tick_at_least, +1` seen for the first time: dropped,
        // and the wait for `tick_at_least` times out.
        let first_sighting_dropped =
            |plant: &mut Raw<B>, sut: &mut Leader<B>, ahead: u64, tick_at_least: u64| {
                plant.send(Channel::Clock, Role::Leader, &[clock(ahead)]);
                assert!(
                    matches!(
                        sut.recv_clock(tick_at_least, soon(100)),
                        Err(RecvError::Timeout)
                    ),
                    "{ahead} at {tick_at_least}"
                );
            };
        plant.send(Channel::Clock, Role::Leader, &[clock(3)]);
        assert_eq!(sut.recv_clock(0, soon(1000)).expect("first").tick, 3);
        first_sighting_dropped(&mut plant, &mut sut, 9, 3);
        plant.send(Channel::Clock, Role::Leader, &[clock(4)]);
        assert_eq!(sut.recv_clock(3, soon(1000)).expect("k+1").tick, 4);
        assert_eq!(sut.drops().future_tick, 1);
        // Taking an in-window clock forgot the one ahead: 10 is a first sighting again.
        first_sighting_dropped(&mut plant, &mut sut, 10, 4);
        plant.send(Channel::Clock, Role::Leader, &[clock(11)]);
        assert_eq!(sut.recv_clock(4, soon(1000)).expect("ahead again").tick, 11);
        // The plant waits at 20 for this leader's share and re-offers it (12 to 19 were lost
        // to a full queue): the first sighting is dropped, the re-offer taken.
        first_sighting_dropped(&mut plant, &mut sut, 20, 11);
        plant.send(Channel::Clock, Role::Leader, &[clock(20)]);
        assert_eq!(sut.recv_clock(11, soon(1000)).expect("re-offer").tick, 20);
        plant.send(Channel::Clock, Role::Leader, &[clock(u64::MAX)]);
        assert_eq!(sut.recv_clock(20, soon(1000)).expect("end").tick, u64::MAX);
        assert_eq!(sut.drops().future_tick, 3);
        assert_eq!(sut.drops().total(), 3);
    }
    run.assert_no_resources_left();
}

/// A follower that connects after the plant published a state still gets it: the refresh
/// the plant does while it waits for commands.
pub fn late_subscriber_gets_last_state<B: Backend>() {
    let run = TestRun::<B>::new("late");
    let tag = run.tag();
    {
        let mut plant = Plant::<B>::new(&run.id, 1, WaitStrategy::Block).expect("plant");
        let state = StateMsg {
            run_tag: tag,
            tick: 0,
            ..Default::default()
        };
        plant.publish_state(0, &state).expect("publish");
        let mut sut =
            Follower::<B>::new(&run.id, 0, &[None], &[], 1, WaitStrategy::Block).expect("follower");
        // The plant re-delivers while it waits for commands (every 2 ms); on a loaded host a
        // 30 ms wait may be descheduled before its first refresh, so it waits again, up to 2 s.
        let (mut pending, mut out) = ([true], [CmdMsg::default()]);
        let mut got = None;
        for _ in 0..20 {
            assert!(matches!(
                plant.collect_cmds(0, &mut pending, &mut out, soon(30)),
                Err(RecvError::Timeout)
            ));
            match sut.recv_state(0, soon(100)) {
                Ok(s) => {
                    got = Some(s);
                    break;
                }
                Err(RecvError::Timeout) => {}
                Err(e) => panic!("late state: {e}"),
            }
        }
        assert_eq!(got, Some(state), "the late follower never got the state");
    }
    run.assert_no_resources_left();
}

/// A follower with a last tick drops states and shares beyond it as `future_tick` (without
/// the bound the far-future state would be taken as the newest) and still takes the valid
/// ones.
pub fn set_last_tick_drops_samples_beyond_the_run<B: Backend>() {
    let run = TestRun::<B>::new("future");
    let tag = run.tag();
    {
        let mut sut =
            Follower::<B>::new(&run.id, 0, &[None], &[], 1, WaitStrategy::Block).expect("follower");
        sut.set_last_tick(100);
        let mut plant = run.raw(Role::Plant, 1);
        let mut leader = run.raw(Role::Leader, 1);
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
        plant.send(
            Channel::State(0),
            Role::Follower(0),
            &[
                StateMsg {
                    tick: 1 << 40,
                    ..state
                },
                state,
            ],
        );
        assert_eq!(sut.recv_state(0, soon(1000)).expect("state"), state);
        leader.send(
            Channel::Share(None),
            Role::Follower(0),
            &[ShareMsg { tick: 101, ..share }, share],
        );
        let (mut pending, mut out) = (vec![true], vec![ShareMsg::default()]);
        sut.collect_shares(5, &mut pending, &mut out, soon(1000))
            .expect("share");
        assert_eq!(out[0], share);
        assert_eq!(sut.drops().future_tick, 2);
        assert_eq!(sut.drops().total(), 2);
    }
    run.assert_no_resources_left();
}

/// Every wait strategy returns `Shutdown` promptly once the flag is raised.
pub fn waits_return_on_shutdown_flag<B: Backend>() {
    let run = TestRun::<B>::new("shutdown");
    for wait in [
        WaitStrategy::Spin,
        WaitStrategy::Yield,
        WaitStrategy::Block,
        WaitStrategy::default(),
        WaitStrategy::Timed {
            lead: WaitStrategy::DEFAULT_TIMED_LEAD,
            period: Some(std::time::Duration::from_millis(1)),
        },
    ] {
        let mut sut = Leader::<B>::new(&run.id, &[], 1, wait).expect("leader");
        let flag = Arc::new(AtomicBool::new(false));
        sut.set_shutdown_flag(flag.clone());
        let raiser = thread::spawn(move || {
            thread::sleep(Duration::from_millis(30));
            flag.store(true, Ordering::Relaxed);
        });
        let started = Instant::now();
        assert!(matches!(
            sut.recv_clock(0, soon(5000)),
            Err(RecvError::Shutdown)
        ));
        assert!(started.elapsed() < Duration::from_secs(2), "{wait}");
        raiser.join().expect("raiser");
    }
    run.assert_no_resources_left();
}

/// A follower waiting for a state returns `PeerLost(Plant)` when the plant goes away.
pub fn recv_state_reports_lost_plant<B: Backend>() {
    let run = TestRun::<B>::new("plant-lost");
    {
        let plant = Plant::<B>::new(&run.id, 1, WaitStrategy::Block).expect("plant");
        let mut sut =
            Follower::<B>::new(&run.id, 0, &[None], &[], 1, WaitStrategy::Block).expect("follower");
        assert!(sut.plant_alive());
        drop(plant);
        let started = Instant::now();
        let got = sut.recv_state(0, soon(5000));
        assert!(
            matches!(got, Err(RecvError::PeerLost(Role::Plant))),
            "{got:?}"
        );
        // Liveness is checked every 100 ms; allow for a loaded host.
        assert!(started.elapsed() < Duration::from_secs(3));
        assert!(!sut.plant_alive());
    }
    run.assert_no_resources_left();
}

/// The plant learns that a follower died even when it never polled the peers while that
/// follower was alive: in a run the plant polls them only when a command is late, so a follower
/// that came up and answered in time, and died seconds later, was never seen alive by a poll
/// (a Zenoh plant then missed the death and called the follower hung at the tick timeout).
pub fn dead_peers_reports_follower_killed_between_polls<B: Backend>(
    doomed: &dyn Fn(&str, usize, usize) -> Doomed,
) {
    killed_follower_is_reported::<B>("between", doomed, true);
}

/// The plant learns that a follower died (SIGKILL for a process backend), once, and its
/// resources are removed so that nothing of the run remains.
pub fn dead_peers_reports_killed_follower<B: Backend>(
    doomed: &dyn Fn(&str, usize, usize) -> Doomed,
) {
    killed_follower_is_reported::<B>("killed", doomed, false);
}

/// Kills follower 1 of a 2-follower run and asserts the plant reports it once, then that
/// nothing of the run remains. `between_polls`: the plant's last poll of its peers before the
/// death is from before the follower started (else right after it started), and its next
/// one comes 500 ms after the death.
fn killed_follower_is_reported<B: Backend>(
    name: &str,
    doomed: &dyn Fn(&str, usize, usize) -> Doomed,
    between_polls: bool,
) {
    let run = TestRun::<B>::new(name);
    {
        let _alone = no_clean_up();
        let mut sut = Plant::<B>::new(&run.id, 2, WaitStrategy::Block).expect("plant");
        if between_polls {
            assert!(sut.dead_peers().is_empty());
        }
        let kill = doomed(&run.id, 2, 1);
        if !between_polls {
            assert!(sut.dead_peers().is_empty());
        }
        let give_up = Instant::now() + Duration::from_secs(5);
        while !sut.follower_connected(1) && Instant::now() < give_up {
            thread::sleep(Duration::from_millis(5));
        }
        assert!(sut.follower_connected(1));
        if between_polls {
            // Alive for a while, unpolled.
            thread::sleep(Duration::from_millis(300));
        }
        let killed = Instant::now();
        kill();
        if between_polls {
            // The plant polls only once a command is late: by then the death is known to
            // the backend (a vanished Zenoh token) and, with no poll since, the plant never
            // saw the follower alive.
            thread::sleep(Duration::from_millis(500));
        }
        let mut lost = Vec::new();
        while lost.is_empty() && killed.elapsed() < Duration::from_secs(5) {
            lost = sut.dead_peers();
            thread::sleep(Duration::from_millis(1));
        }
        println!(
            "{}: killed follower reported after {:?} (between polls: {between_polls})",
            B::NAME,
            killed.elapsed()
        );
        assert_eq!(lost, vec![Role::Follower(1)]);
        assert!(sut.dead_peers().is_empty(), "reported once only");
        // Its subscriber went with its resources.
        let give_up = Instant::now() + Duration::from_secs(2);
        while sut.follower_connected(1) && Instant::now() < give_up {
            thread::sleep(Duration::from_millis(5));
        }
        assert!(!sut.follower_connected(1));
    }
    // What a killed process held open stays counted (iceoryx2's wake-up table): the launcher's
    // clean-up at the end of a run removes it, as here. Without it this test passed only when
    // a test beside it ran the clean-up first.
    clean_up::<B>();
    run.assert_no_resources_left();
}

/// `Backend::cleanup_stale` removes what a killed follower left.
pub fn cleanup_stale_removes_killed_node<B: Backend>(
    doomed: &dyn Fn(&str, usize, usize) -> Doomed,
) {
    let run = TestRun::<B>::new("stale");
    let kill = doomed(&run.id, 1, 0);
    let left = B::run_resources(&run.names()).expect("resources");
    assert!(
        left.iter().any(|r| r.contains("uav")),
        "the follower's resources are listed: {left:?}"
    );
    kill();
    // Another process on the host may clean it up first; either way it must go.
    clean_up::<B>();
    run.assert_no_resources_left();
}

/// Bad constructor arguments are refused with an error, not a panic.
pub fn constructors_refuse_bad_arguments<B: Backend>() {
    let run = TestRun::<B>::new("args");
    let w = WaitStrategy::Block;
    assert!(matches!(
        Plant::<B>::new("bad/id", 1, w),
        Err(TransportError::InvalidRunId(_))
    ));
    assert!(Plant::<B>::new(&run.id, 0, w).is_err());
    assert!(Follower::<B>::new(&run.id, 2, &[None], &[], 2, w).is_err());
    assert!(Follower::<B>::new(&run.id, 0, &[Some(0)], &[], 2, w).is_err());
    assert!(Follower::<B>::new(&run.id, 0, &[Some(1), Some(1)], &[], 2, w).is_err());
    assert!(Follower::<B>::new(&run.id, 0, &[None], &[5], 2, w).is_err());
    assert!(Leader::<B>::new(&run.id, &[1, 1], 2, w).is_err());
    // More out-neighbours than the run's shares admit readers.
    let one_reader = Swarm::new(3, 1);
    let too_many = |e: Result<_, TransportError>| {
        matches!(
            e,
            Err(TransportError::InvalidArgument(
                ArgumentError::TooManyReaders {
                    readers: 2,
                    admitted: 1,
                    ..
                }
            ))
        )
    };
    assert!(too_many(
        Follower::<B>::new(&run.id, 0, &[None], &[1, 2], one_reader, w).map(|_| ())
    ));
    assert!(too_many(
        Leader::<B>::new(&run.id, &[0, 1], one_reader, w).map(|_| ())
    ));
    run.assert_no_resources_left();
}

/// The ping-pong benchmark round-trips every ping for each strategy (server on a thread).
pub fn ping_pong_round_trips<B: Backend>() {
    let _serial = serial();
    let run = TestRun::<B>::new("pingpong");
    for wait in [
        WaitStrategy::Spin,
        WaitStrategy::Yield,
        WaitStrategy::Block,
        WaitStrategy::default(),
        WaitStrategy::Timed {
            lead: WaitStrategy::DEFAULT_TIMED_LEAD,
            period: Some(std::time::Duration::from_millis(1)),
        },
    ] {
        let id = run.id.clone();
        let server =
            thread::spawn(move || ping_pong_server::<B>(&id, wait).map_err(|e| e.to_string()));
        let rtts = ping_pong_client::<B>(&run.id, wait, 2000).expect("client");
        let served = server.join().expect("server thread").expect("server");
        assert_eq!(rtts.len(), 2000);
        assert_eq!(served, 2000 + 200);
        let s = RoundTripStats::of(&rtts);
        assert!(s.min > 0 && s.p50 <= s.p99 && s.p99 <= s.max, "{s:?}");
        println!(
            "ping-pong {} (threads) {wait}: p50 {:.2} µs, p99 {:.2} µs",
            B::NAME,
            s.p50 as f64 / 1e3,
            s.p99 as f64 / 1e3
        );
    }
    run.assert_no_resources_left();
}

/// A telemetry reader receives the plant's snapshots (the newest; an older one is stale).
pub fn telemetry_reaches_a_reader<B: Backend>() {
    let run = TestRun::<B>::new("telemetry");
    let tag = run.tag();
    {
        let mut reader = TelemetryReader::<B>::new(&run.id, 1).expect("reader");
        let mut plant = Plant::<B>::new(&run.id, 1, WaitStrategy::Block).expect("plant");
        let snap = TelemetryMsg {
            run_tag: tag,
            tick: 10,
            n: 1,
            ..Default::default()
        };
        let mut got = None;
        let give_up = Instant::now() + Duration::from_secs(2);
        while got.is_none() && Instant::now() < give_up {
            plant.publish_telemetry(&snap).expect("publish");
            got = reader.latest().expect("latest");
            thread::sleep(Duration::from_millis(2));
        }
        assert_eq!(got, Some(snap));
        plant
            .publish_telemetry_with(&mut |m: &mut TelemetryMsg| {
                m.clone_from(&snap);
                m.tick = 11;
            })
            .expect("publish in place");
        let give_up = Instant::now() + Duration::from_secs(2);
        let mut newest = None;
        while newest.is_none() && Instant::now() < give_up {
            newest = reader.latest().expect("latest");
            thread::sleep(Duration::from_millis(1));
        }
        assert_eq!(newest.map(|m| m.tick), Some(11));
    }
    run.assert_no_resources_left();
}

/// [`Doomed`] for the in-process backend: follower `index` on this thread, killed with
/// [`inproc::kill`] and then dropped.
pub fn inproc_doomed(run_id: &str, n: usize, index: usize) -> Doomed {
    let follower =
        Follower::<inproc::InProcess>::new(run_id, index, &[None], &[], n, WaitStrategy::Block)
            .expect("doomed follower");
    let run_id = run_id.to_owned();
    Box::new(move || {
        inproc::kill(&run_id, Role::Follower(index));
        drop(follower);
    })
}

#[cfg(test)]
mod inproc_suite {
    crate::conformance_suite!(
        crate::inproc::InProcess,
        doomed = crate::conformance::inproc_doomed
    );
}
