//! Tests of the Unix-socket backend beyond the conformance suite (`ptswarm-transports`'
//! `tests/conformance.rs`): a rogue socket next to a lock-step run, and the role claim. Real
//! sockets, threads for the roles. Every test has its own run id and checks that nothing of
//! its run remains.

use std::os::unix::net::UnixDatagram;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;
use std::thread;
use std::time::{Duration, Instant};

use ptswarm_msgs::ServiceNames;
use ptswarm_msgs::{run_tag, state_flags, ClockMsg, CmdMsg, ShareMsg, StateMsg, LEADER_INDEX};
use ptswarm_transport::{Backend, Follower, Leader, Plant};
use ptswarm_transport::{
    FollowerTransport, LeaderTransport, PlantTransport, RecvError, WaitStrategy,
};
use ptswarm_transport_uds::paths::cleanup_run;
use ptswarm_transport_uds::Uds;

type UdsPlant = Plant<Uds>;
type UdsLeader = Leader<Uds>;
type UdsFollower = Follower<Uds>;

fn run_dir(run_id: &str) -> std::path::PathBuf {
    ptswarm_transport_uds::paths::run_dir(&ServiceNames::new(run_id).unwrap())
}

fn fresh_run_id(what: &str) -> String {
    static COUNTER: AtomicUsize = AtomicUsize::new(0);
    format!(
        "u{}-{}-{what}",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    )
}

fn bytes_of<T: bytemuck::Pod>(msg: &T) -> Vec<u8> {
    bytemuck::bytes_of(msg).to_vec()
}

fn assert_no_resources_left(run_id: &str) {
    let give_up = Instant::now() + Duration::from_secs(3);
    loop {
        let left = Uds::run_resources(&ServiceNames::new(run_id).unwrap()).unwrap();
        if left.is_empty() {
            return;
        }
        assert!(Instant::now() < give_up, "run {run_id} left {left:?}");
        thread::sleep(Duration::from_millis(10));
    }
}

const TICKS: u64 = 500;
/// In-neighbours of the three followers: F0 <- leader, F1 <- F0, F2 <- F0, F1.
const INS: [&[Option<usize>]; 3] = [&[None], &[Some(0)], &[Some(0), Some(1)]];
const OUTS: [&[usize]; 3] = [&[1, 2], &[2], &[]];

/// What follower `i` shares at `tick` (x1[0]) and the thrust it commands.
fn share_value(i: usize, tick: u64) -> f64 {
    tick as f64 + i as f64 * 1000.0
}
fn leader_value(tick: u64) -> f64 {
    -(tick as f64)
}
fn expected_thrust(i: usize, tick: u64) -> f64 {
    let state_p0 = tick as f64 * 0.5;
    let shares: f64 = INS[i]
        .iter()
        .map(|j| match j {
            None => leader_value(tick),
            Some(j) => share_value(*j, tick),
        })
        .sum();
    state_p0 + shares
}

/// One follower thread: the runtime's loop in miniature (answer each state once, repeat the
/// cached answer on a re-offer). Follower 1 also sends a non-finite and a stale command.
fn follower_loop(run_id: String, i: usize, wait: WaitStrategy) -> u64 {
    let tag = run_tag(&run_id);
    let mut sut = UdsFollower::new(&run_id, i, INS[i], OUTS[i], 3, wait).unwrap();
    let mut cached: Option<(ShareMsg, CmdMsg)> = None;
    let mut old_cmd = None;
    let mut at_least = 0;
    let mut pending = vec![false; INS[i].len()];
    let mut got = vec![ShareMsg::default(); INS[i].len()];
    loop {
        let st = sut
            .recv_state(at_least, Instant::now() + Duration::from_secs(10))
            .unwrap();
        if st.flags & state_flags::END != 0 {
            return sut.drops().stale_tick;
        }
        if let Some((share, cmd)) = cached.filter(|(s, _)| s.tick == st.tick) {
            sut.publish_share(&share).unwrap();
            sut.publish_cmd(&cmd).unwrap();
            continue;
        }
        let tick = st.tick;
        let share = ShareMsg {
            sender: i as u32,
            run_tag: tag,
            tick,
            x1: [share_value(i, tick), 0.0, 0.0],
            ..ShareMsg::default()
        };
        sut.publish_share(&share).unwrap();
        pending.iter_mut().for_each(|p| *p = true);
        loop {
            match sut.collect_shares(
                tick,
                &mut pending,
                &mut got,
                Instant::now() + Duration::from_millis(5),
            ) {
                Ok(()) => break,
                Err(RecvError::Timeout) => {
                    // A re-offer of this tick means someone missed our share: repeat it.
                    if let Ok(s) = sut.recv_state(tick, Instant::now()) {
                        assert_eq!(s.tick, tick);
                        sut.publish_share(&share).unwrap();
                    }
                }
                Err(e) => panic!("follower {i}: {e}"),
            }
        }
        let thrust = st.p[0] + got.iter().map(|s| s.x1[0]).sum::<f64>();
        let cmd = CmdMsg {
            vehicle: i as u32,
            run_tag: tag,
            tick,
            thrust,
            ..CmdMsg::default()
        };
        if i == 1 && tick == 100 {
            sut.publish_cmd(&CmdMsg {
                thrust: f64::NAN,
                ..cmd
            })
            .unwrap();
        }
        if i == 1 && tick == 200 {
            sut.publish_cmd(old_cmd.as_ref().unwrap()).unwrap();
        }
        if tick == 150 {
            old_cmd = Some(cmd);
        }
        sut.publish_cmd(&cmd).unwrap();
        cached = Some((share, cmd));
        at_least = tick;
    }
}

fn leader_loop(run_id: String, wait: WaitStrategy) {
    let tag = run_tag(&run_id);
    let mut sut = UdsLeader::new(&run_id, &[0], 3, wait).unwrap();
    let mut at_least = 0;
    loop {
        let clock = sut
            .recv_clock(at_least, Instant::now() + Duration::from_secs(10))
            .unwrap();
        if clock.tick == u64::MAX {
            return;
        }
        sut.publish_share(&ShareMsg {
            sender: LEADER_INDEX,
            run_tag: tag,
            tick: clock.tick,
            x1: [leader_value(clock.tick), 0.0, 0.0],
            ..ShareMsg::default()
        })
        .unwrap();
        at_least = clock.tick;
    }
}

/// Sends samples that every receiver must drop: another run's, from the wrong socket (a tick-0
/// command: untrusted during tick 0, stale after), claiming a vehicle no channel has, with an
/// unknown layout, and a datagram of no payload's size.
fn rogue_loop(run_id: String, stop: Arc<AtomicBool>) -> u64 {
    let dir = run_dir(&run_id);
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("rogue.sock");
    let rogue = UnixDatagram::bind(&path).unwrap();
    rogue.set_nonblocking(true).unwrap();
    let tag = run_tag(&run_id);
    let cmd = |vehicle: u32, run_tag: u64| CmdMsg {
        vehicle,
        run_tag,
        tick: 0,
        ..CmdMsg::default()
    };
    let foreign = bytes_of(&cmd(0, run_tag("another-run")));
    let impostor = bytes_of(&cmd(0, tag));
    // Claims a vehicle no channel has: filed under a command channel, wrong_sender.
    let misclaimed = bytes_of(&cmd(7, tag));
    let bad_layout = bytes_of(&CmdMsg {
        layout_version: 99,
        ..cmd(0, tag)
    });
    let fake_share = bytes_of(&ShareMsg {
        sender: 0,
        run_tag: tag,
        ..ShareMsg::default()
    });
    let fake_state = bytes_of(&StateMsg {
        vehicle: 2,
        run_tag: tag,
        tick: 1_000_000,
        ..StateMsg::default()
    });
    let plant = dir.join("plant.sock");
    let f2 = dir.join("uav-2.sock");
    let mut sent = 0;
    while !stop.load(Ordering::Relaxed) {
        for (to, what) in [
            (&plant, &foreign),
            (&plant, &impostor),
            (&plant, &misclaimed),
            (&plant, &bad_layout),
            (&plant, &vec![0u8; 13]),
            (&f2, &fake_share),
            (&f2, &fake_state),
        ] {
            if rogue.send_to(what, to).is_ok() {
                sent += 1;
            }
        }
        thread::sleep(Duration::from_millis(3));
    }
    drop(rogue);
    std::fs::remove_file(&path).unwrap();
    sent
}

/// Proves the lock-step protocol runs over Unix sockets with one endpoint per thread: 500 ticks,
/// every command equal to what its inputs imply, and every rogue, stale and non-finite sample
/// dropped and counted by reason.
fn lockstep_over_uds(wait: WaitStrategy, what: &str) {
    let run_id = fresh_run_id(what);
    let tag = run_tag(&run_id);
    let mut plant = UdsPlant::new(&run_id, 3, wait).unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let rogue = {
        let (id, stop) = (run_id.clone(), stop.clone());
        thread::spawn(move || rogue_loop(id, stop))
    };
    let leader = {
        let id = run_id.clone();
        thread::spawn(move || leader_loop(id, wait))
    };
    let followers: Vec<_> = (0..3)
        .map(|i| {
            let id = run_id.clone();
            thread::spawn(move || follower_loop(id, i, wait))
        })
        .collect();
    let mut pending = vec![false; 3];
    let mut cmds = vec![CmdMsg::default(); 3];
    let state = |i: usize, tick: u64| StateMsg {
        vehicle: i as u32,
        run_tag: tag,
        tick,
        p: [tick as f64 * 0.5, 0.0, 0.0],
        ..StateMsg::default()
    };
    for tick in 0..TICKS {
        if tick == 250 {
            // A stale state: follower 0 already answered tick 100.
            plant.publish_state(0, &state(0, 100)).unwrap();
        }
        let give_up = Instant::now() + Duration::from_secs(10);
        pending.iter_mut().for_each(|p| *p = true);
        loop {
            for i in 0..3 {
                plant.publish_state(i, &state(i, tick)).unwrap();
            }
            plant
                .publish_clock(&ClockMsg {
                    run_tag: tag,
                    tick,
                    ..ClockMsg::default()
                })
                .unwrap();
            match plant.collect_cmds(
                tick,
                &mut pending,
                &mut cmds,
                Instant::now() + Duration::from_millis(20),
            ) {
                Ok(()) => break,
                Err(RecvError::Timeout) => {
                    assert!(
                        Instant::now() < give_up,
                        "tick {tick} never completed: {pending:?}"
                    )
                }
                Err(e) => panic!("plant: {e}"),
            }
        }
        for (i, cmd) in cmds.iter().enumerate() {
            assert_eq!(cmd.tick, tick);
            assert_eq!(
                cmd.thrust,
                expected_thrust(i, tick),
                "follower {i} tick {tick}"
            );
        }
    }
    stop.store(true, Ordering::Relaxed);
    let rogue_sent = rogue.join().unwrap();
    for i in 0..3 {
        plant
            .publish_state(
                i,
                &StateMsg {
                    flags: state_flags::END,
                    ..state(i, TICKS)
                },
            )
            .unwrap();
    }
    plant
        .publish_clock(&ClockMsg {
            run_tag: tag,
            tick: u64::MAX,
            ..ClockMsg::default()
        })
        .unwrap();
    leader.join().unwrap();
    let stale: Vec<u64> = followers.into_iter().map(|f| f.join().unwrap()).collect();
    let drops = plant.drops();
    assert!(rogue_sent > 0);
    assert!(drops.foreign_run > 0, "{drops:?}");
    assert!(drops.wrong_sender > 0, "{drops:?}");
    assert!(drops.bad_layout > 0, "{drops:?}");
    assert!(drops.non_finite >= 1, "{drops:?}");
    assert!(drops.stale_tick >= 1, "{drops:?}");
    assert!(
        stale[0] >= 1,
        "follower 0 did not drop the stale state: {stale:?}"
    );
    drop(plant);
    assert_no_resources_left(&run_id);
}

#[test]
fn lockstep_block_drops_rogue_and_stale_samples_works() {
    lockstep_over_uds(WaitStrategy::Block, "block");
}

#[test]
fn lockstep_hybrid_drops_rogue_and_stale_samples_works() {
    lockstep_over_uds(WaitStrategy::default(), "hybrid");
}

/// Proves two endpoints cannot hold the same role, and stale files of a dead run are cleaned.
#[test]
fn duplicate_role_is_refused_and_stale_files_cleaned_works() {
    let run_id = fresh_run_id("dup");
    let first = UdsPlant::new(&run_id, 1, WaitStrategy::Block).unwrap();
    assert!(UdsPlant::new(&run_id, 1, WaitStrategy::Block).is_err());
    drop(first);
    // A dead process's files: an unlocked lock file and a socket without a lock file.
    let dir = run_dir(&run_id);
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("uav-3.lock"), "1\n").unwrap();
    drop(UnixDatagram::bind(dir.join("uav-3.sock")).unwrap());
    drop(UnixDatagram::bind(dir.join("leader.sock")).unwrap());
    assert_eq!(cleanup_run(&ServiceNames::new(&run_id).unwrap()), 2);
    assert_no_resources_left(&run_id);
}
