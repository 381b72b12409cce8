//! Lock-step rounds between real processes, for each wait strategy: one plant (this process),
//! one leader and N followers (children), over iceoryx2. Prints the plant's round time (states
//! published → every command in) per strategy.
//!
//! ```text
//! cargo run --release -p ptswarm-transport --example lockstep [followers] [ticks] [--with-spin]
//! ```
//!
//! `spin` is left out unless asked for: N+2 busy-spinning processes on a 2-core host advance at
//! the scheduler's pace (tens of ms per tick, minutes to start up).
//!
//! The graph is a chain: leader → F0 → F1 → … → F(N-1). The example re-executes itself as
//! `lockstep leader <run-id> <n> <ticks> <strategy>` and `lockstep follower <run-id> <n> <ticks>
//! <strategy> <i>`.

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use ptswarm_msgs::{run_tag, ClockMsg, CmdMsg, ShareMsg, StateMsg, LEADER_INDEX};
use ptswarm_transport::pingpong::summarize;
use ptswarm_transport::*;

const STARTUP: Duration = Duration::from_secs(30);
const TICK: Duration = Duration::from_secs(5);

fn deadline(k: u64) -> Instant {
    Instant::now() + if k == 0 { STARTUP } else { TICK }
}

fn leader(run_id: &str, n: usize, ticks: u64, wait: WaitStrategy) -> Result<(), String> {
    let tag = run_tag(run_id);
    let mut sut = IceoryxLeader::new(run_id, &[0], n, wait).map_err(|e| e.to_string())?;
    for k in 0..ticks {
        let clock = sut
            .recv_clock(k, deadline(k))
            .map_err(|e| format!("leader {k}: {e}"))?;
        let x1 = [clock.t, 0.0, 0.0];
        let share = ShareMsg {
            sender: LEADER_INDEX,
            run_tag: tag,
            tick: k,
            x1,
            ..Default::default()
        };
        sut.publish_share(&share).map_err(|e| e.to_string())?;
    }
    Ok(())
}

fn follower(
    run_id: &str,
    n: usize,
    ticks: u64,
    wait: WaitStrategy,
    i: usize,
) -> Result<(), String> {
    let tag = run_tag(run_id);
    let ins = [if i == 0 { None } else { Some(i - 1) }];
    let outs: Vec<usize> = if i + 1 < n { vec![i + 1] } else { vec![] };
    let mut sut =
        IceoryxFollower::new(run_id, i, &ins, &outs, n, wait).map_err(|e| e.to_string())?;
    for k in 0..ticks {
        let state = sut
            .recv_state(k, deadline(k))
            .map_err(|e| format!("F{i} state {k}: {e}"))?;
        let share = ShareMsg {
            sender: i as u32,
            run_tag: tag,
            tick: k,
            x1: state.p,
            ..Default::default()
        };
        sut.publish_share(&share).map_err(|e| e.to_string())?;
        let (mut pending, mut shares) = ([true], [ShareMsg::default()]);
        sut.collect_shares(k, &mut pending, &mut shares, deadline(k))
            .map_err(|e| format!("F{i} shares {k}: {e}"))?;
        let thrust = 0.5 * state.p[0] + 0.5 * shares[0].x1[0];
        let cmd = CmdMsg {
            vehicle: i as u32,
            run_tag: tag,
            tick: k,
            thrust,
            ..Default::default()
        };
        sut.publish_cmd(&cmd).map_err(|e| e.to_string())?;
    }
    Ok(())
}

fn plant(run_id: &str, n: usize, ticks: u64, wait: WaitStrategy) -> Result<Vec<u64>, String> {
    let tag = run_tag(run_id);
    let mut sut = IceoryxPlant::new(run_id, n, wait).map_err(|e| e.to_string())?;
    let mut p = vec![1.0; n];
    let mut rounds = Vec::with_capacity(ticks as usize);
    for k in 0..ticks {
        let t = k as f64 * 1e-3;
        let start = now_ns();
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
                ..Default::default()
            };
            sut.publish_state(i, &state).map_err(|e| e.to_string())?;
        }
        let mut pending = vec![true; n];
        let mut cmds = vec![CmdMsg::default(); n];
        sut.collect_cmds(k, &mut pending, &mut cmds, deadline(k))
            .map_err(|e| format!("plant {k}: {e}"))?;
        if k > 0 {
            rounds.push(now_ns() - start);
        }
        for (pi, cmd) in p.iter_mut().zip(&cmds) {
            *pi = cmd.thrust;
        }
    }
    Ok(rounds)
}

/// User + system CPU seconds of this process and of its waited-for children.
fn cpu_seconds() -> f64 {
    let secs = |who| {
        // SAFETY: getrusage writes into the zeroed struct we pass.
        let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
        unsafe { libc::getrusage(who, &mut usage) };
        let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
        tv(usage.ru_utime) + tv(usage.ru_stime)
    };
    secs(libc::RUSAGE_SELF) + secs(libc::RUSAGE_CHILDREN)
}

fn main() {
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    let args: Vec<String> = std::env::args().collect();
    let arg = |i: usize| args.get(i).cloned().unwrap_or_default();
    let role = arg(1);
    if role == "leader" || role == "follower" {
        let (run_id, n, ticks) = (
            arg(2),
            arg(3).parse().unwrap_or(1),
            arg(4).parse().unwrap_or(1),
        );
        let wait: WaitStrategy = arg(5).parse().unwrap_or_default();
        let result = if role == "leader" {
            leader(&run_id, n, ticks, wait)
        } else {
            follower(&run_id, n, ticks, wait, arg(6).parse().unwrap_or(0))
        };
        if let Err(e) = result {
            eprintln!("lockstep {role}: {e}");
            std::process::exit(1);
        }
        return;
    }
    let n: usize = arg(1).parse().unwrap_or(4);
    let ticks: u64 = arg(2).parse().unwrap_or(5000);
    cleanup_stale_nodes();
    let exe = std::env::current_exe().expect("the example knows its own path");
    println!(
        "lock-step, plant + leader + {n} follower processes (chain), {ticks} ticks per strategy"
    );
    println!(
        "{:<12} {:>10} {:>10} {:>10} {:>10} {:>12}",
        "strategy", "p50 µs", "p99 µs", "max µs", "wall s", "cpu µs/tick"
    );
    let with_spin = args.iter().any(|a| a == "--with-spin");
    let spin = with_spin.then_some(WaitStrategy::Spin);
    for wait in spin.into_iter().chain([
        WaitStrategy::Yield,
        WaitStrategy::Block,
        WaitStrategy::Hybrid {
            spin: Duration::from_micros(20),
        },
        WaitStrategy::default(),
        WaitStrategy::Hybrid {
            spin: Duration::from_micros(200),
        },
    ]) {
        let run_id = format!(
            "lockstep-{}-{}",
            std::process::id(),
            wait.to_string().replace(':', "-")
        );
        let common = [
            run_id.clone(),
            n.to_string(),
            ticks.to_string(),
            wait.to_string(),
        ];
        let started = Instant::now();
        let cpu_before = cpu_seconds();
        let mut children: Vec<Child> = Vec::new();
        let spawn = |role: &str, extra: Option<usize>| -> Child {
            let mut cmd = Command::new(&exe);
            cmd.arg(role).args(&common).stdin(Stdio::null());
            if let Some(i) = extra {
                cmd.arg(i.to_string());
            }
            cmd.spawn()
                .expect("failed to start a lockstep child process")
        };
        children.push(spawn("leader", None));
        for i in 0..n {
            children.push(spawn("follower", Some(i)));
        }
        let result = plant(&run_id, n, ticks, wait);
        for mut child in children {
            let _ = child.wait();
        }
        match result {
            Ok(rounds) => {
                let s = summarize(&rounds);
                let us = |ns: u64| ns as f64 / 1e3;
                println!(
                    "{:<12} {:>10.1} {:>10.1} {:>10.1} {:>10.2} {:>12.1}",
                    wait.to_string(),
                    us(s.p50),
                    us(s.p99),
                    us(s.max),
                    started.elapsed().as_secs_f64(),
                    (cpu_seconds() - cpu_before) * 1e6 / ticks as f64
                );
            }
            Err(e) => println!("{:<12} failed: {e}", wait.to_string()),
        }
    }
}
