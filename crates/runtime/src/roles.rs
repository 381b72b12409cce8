//! The three process roles of a multi-process run: plant (clock, dynamics, barrier, faults,
//! trace), leader and follower. Each is a loop over a transport; the per-tick computation is
//! the shared code of [`crate::core`], so the trace equals that of `sim` bit for bit.
//!
//! Protocol of one tick `k` (see `shared/ARCHITECTURE.md`): the plant publishes `state_i[k]`
//! to every follower and `clock[k]` to the leader; each follower publishes `share_i[k]`, waits
//! for its in-neighbours' `share_j[k]`, computes, publishes `cmd_i[k]`; the plant waits for
//! every command (or declares the follower lost) and integrates.
//!
//! Startup and lost samples are handled by retransmission: while the plant waits, it
//! re-publishes `state[k]` every [`RETRANSMIT`]; a follower (or the leader) that already
//! answered tick `k` re-publishes its cached share and command, without recomputing.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use ptswarm_control::{FollowerOutput, Share};
use ptswarm_model::VehicleState;
use ptswarm_msgs::{
    health, stamp, state_flags, ClockMsg, CmdMsg, ShareMsg, StateMsg, TelemetryMsg, LAYOUT_VERSION,
    LEADER_INDEX,
};
use ptswarm_topology::{reachable_from_leader, LeaderLoss, Neighbour, Scenario};
use ptswarm_trace::record::{FaultRecord, VehicleStatus, STAGE_COUNT};
use ptswarm_transport::{now_ns, FollowerTransport, LeaderTransport, PlantTransport, RecvError};

use crate::core::{tick_time, FollowerRole, LeaderRole, PlantCore};
use crate::output::{RunInfo, RunOutputs};
use crate::RunError;

/// Interval after which a waiting plant re-publishes the current tick's states.
pub const RETRANSMIT: Duration = Duration::from_millis(20);

/// Every this many ticks, a plant with lost followers waits [`REJOIN_WINDOW`] for them.
pub const REJOIN_EVERY: u64 = 100;

/// How long the plant waits for lost followers in a rejoin window.
pub const REJOIN_WINDOW: Duration = Duration::from_millis(5);

/// How often a waiting follower or leader checks that the plant is still alive.
pub const PLANT_CHECK: Duration = Duration::from_millis(100);

/// Options of the plant process.
#[derive(Debug, Clone)]
pub struct PlantOptions {
    /// Run id (service namespace).
    pub run_id: String,
    /// Paced real-time rate (ticks per second); `None` = lock-step as fast as possible.
    pub rate_hz: Option<f64>,
    /// A follower that has not answered within this time is declared hung.
    pub tick_timeout: Duration,
    /// Maximum wait for the first tick (processes starting up).
    pub startup_timeout: Duration,
    /// Set to stop the run (Ctrl-C / SIGTERM).
    pub shutdown: Arc<AtomicBool>,
    /// Extra JSON merged into `summary.json` (e.g. the launcher's process map).
    pub extra: serde_json::Value,
    /// Faults to inject at the start of their tick (with the target's PID).
    pub faults: Vec<crate::faults::FaultSpec>,
}

fn set_bit(mask: &mut [u64; 2], i: usize) {
    mask[i / 64] |= 1 << (i % 64);
}

fn bit(mask: &[u64; 2], i: usize) -> bool {
    mask[i / 64] & (1 << (i % 64)) != 0
}

fn cmd_to_output(c: &CmdMsg) -> FollowerOutput {
    FollowerOutput {
        thrust: c.thrust,
        tau: c.tau,
        tau_cmd: c.tau_cmd,
        us: c.us,
        x2: c.x2,
        x3: c.x3,
        x4: c.x4,
        s: c.s,
        att_cmd: c.att_cmd,
    }
}

/// Runs the plant: the clock, the dynamics of every vehicle, the barrier, fault detection and
/// the run's outputs in `out`. Returns the summary.
///
/// `progress` is called every 100 ticks with the tick number (a progress bar).
pub fn run_plant(
    scenario: &Scenario,
    out: &std::path::Path,
    opts: &PlantOptions,
    tp: &mut dyn PlantTransport,
    progress: &mut dyn FnMut(u64),
) -> Result<ptswarm_eval::RunSummary, RunError> {
    let n = scenario.followers.len();
    let tag = ptswarm_msgs::run_tag(&opts.run_id);
    let info = RunInfo {
        mode: "launch".into(),
        run_id: opts.run_id.clone(),
    };
    let mut outputs = RunOutputs::create(scenario, out, &info)?;
    let mut core = PlantCore::new(scenario);
    let names: Vec<String> = scenario.followers.iter().map(|f| f.name.clone()).collect();
    let service_names = ptswarm_msgs::ServiceNames::new(&opts.run_id)
        .map_err(|e| RunError::Transport(e.to_string()))?;
    let node_names: Vec<String> = (0..n)
        .map(|i| service_names.node_name(ptswarm_msgs::Role::Follower(i)))
        .collect();
    let leader_node = service_names.node_name(ptswarm_msgs::Role::Leader);
    let mut leader_dead = false;
    let mut leader_reported = false;
    let mut cut_off_reported = vec![false; n];
    let mut lost = vec![false; n];
    let mut node_dead = vec![false; n];
    let mut answered = vec![false; n];
    // Round (state published -> barrier complete) in ns, for the telemetry's round p99.
    let mut rounds =
        hdrhistogram::Histogram::<u64>::new(3).map_err(|e| RunError::Io(e.to_string()))?;
    let mut leader_injected_at: Option<Instant> = None;
    let mut injected_at: Vec<Option<Instant>> = vec![None; n];
    let mut lost_mask = [0u64; 2];
    let mut last_seen = vec![Instant::now(); n];
    let mut last_cmd = vec![FollowerOutput::default(); n];
    let mut cmds = vec![CmdMsg::default(); n];
    let mut outs = vec![FollowerOutput::default(); n];
    let mut status = vec![VehicleStatus::Active; n];
    let mut stamps = vec![[0u64; STAGE_COUNT]; n];
    let mut pending = vec![false; n];
    let ticks = scenario.ticks();
    let period_ns = opts.rate_hz.map(|r| (1e9 / r) as u64);
    let mut t0_ns = 0u64;
    let wall0 = Instant::now();
    let mut completed = true;
    for tick in 0..ticks {
        if opts.shutdown.load(Ordering::Relaxed) {
            completed = false;
            break;
        }
        let t = core.t();
        for f in opts.faults.iter().filter(|f| f.tick == tick) {
            let pid = if f.target == "plant" {
                Some(std::process::id() as i32)
            } else {
                f.pid
            };
            if let Some(pid) = pid.filter(|p| *p > 0) {
                if f.target == "plant" {
                    outputs.flush()?;
                }
                eprintln!(
                    "ptswarm plant: tick {tick}: injecting {} (pid {pid})",
                    f.spec
                );
                // SAFETY: kill(2) on a PID the launcher spawned for this run.
                unsafe {
                    libc::kill(pid, f.kind.signal());
                }
                if let Some(i) = scenario.follower_index(&f.target) {
                    injected_at[i] = Some(Instant::now());
                } else if f.target == "leader" {
                    leader_injected_at = Some(Instant::now());
                }
            }
        }
        // Paced mode: tick k starts at t0 + k / rate (absolute deadlines, sleep then spin).
        let scheduled = match period_ns {
            Some(p) if tick > 0 => {
                let due = t0_ns + tick * p;
                sleep_until_ns(due);
                Some(due)
            }
            _ => None,
        };
        let start_ns = now_ns();
        if tick == 0 {
            t0_ns = start_ns;
        }
        let publish = |tp: &mut dyn PlantTransport,
                       core: &PlantCore,
                       lost_mask: &[u64; 2],
                       leader_dead: bool|
         -> Result<u64, RunError> {
            let stamp_ns = now_ns();
            // The leader first: its share is the root of every follower's dependency chain.
            tp.publish_clock(&ClockMsg {
                layout_version: LAYOUT_VERSION,
                run_tag: tag,
                tick,
                t,
                stamp_published_ns: stamp_ns,
                ..ClockMsg::default()
            })
            .map_err(|e| RunError::Transport(e.to_string()))?;
            for (i, x) in core.states.iter().enumerate() {
                let msg = StateMsg {
                    layout_version: LAYOUT_VERSION,
                    vehicle: i as u32,
                    run_tag: tag,
                    tick,
                    t,
                    p: x.p,
                    v: x.v,
                    theta: x.theta,
                    omega: x.omega,
                    flags: (if bit(lost_mask, i) {
                        state_flags::REJOIN_ALLOWED
                    } else {
                        0
                    }) | if leader_dead {
                        state_flags::LEADER_LOST
                    } else {
                        0
                    },
                    lost_mask: *lost_mask,
                    tick_timeout_ms: opts.tick_timeout.as_millis().min(u32::MAX as u128) as u32,
                    stamp_published_ns: stamp_ns,
                };
                tp.publish_state(i, &msg)
                    .map_err(|e| RunError::Transport(e.to_string()))?;
            }
            Ok(stamp_ns)
        };
        let state_stamp = publish(tp, &core, &lost_mask, leader_dead)?;
        // Only live followers hold up the barrier. Lost ones are still offered the state
        // (REJOIN_ALLOWED) and are collected in the rejoin window below.
        let was_lost = lost.clone();
        for i in 0..n {
            pending[i] = !lost[i];
        }
        let tick_deadline = Instant::now() + opts.tick_timeout;
        loop {
            let waiting_for_live = (0..n).any(|i| pending[i] && !lost[i]);
            if !waiting_for_live {
                break;
            }
            let slice = (Instant::now() + RETRANSMIT).min(tick_deadline);
            // Only live followers hold up the barrier; lost ones are collected opportunistically.
            match tp.collect_cmds(tick, &mut pending, &mut cmds, slice) {
                Ok(()) => break,
                Err(RecvError::Timeout) => {}
                Err(RecvError::Shutdown) => {
                    completed = false;
                    break;
                }
                Err(e) => return Err(RunError::Transport(e.to_string())),
            }
            for d in tp.dead_peers() {
                if let Some(i) = node_names.iter().position(|n| *n == d) {
                    node_dead[i] = true;
                } else if d == leader_node && !leader_dead {
                    leader_dead = true;
                    leader_reported = true;
                    let fault = FaultRecord {
                        tick,
                        t,
                        target: "leader".into(),
                        kind: "dead".into(),
                        detected_after_ms: leader_injected_at
                            .take()
                            .map(|i: Instant| i.elapsed().as_secs_f64() * 1e3)
                            .unwrap_or(0.0),
                        policy: format!("{:?}", scenario.run.leader_loss).to_lowercase(),
                    };
                    eprintln!(
                        "ptswarm plant: tick {tick}: leader dead; followers {} its last state",
                        fault.policy
                    );
                    outputs.fault(fault)?;
                }
            }
            let now = Instant::now();
            for i in 0..n {
                // A follower that never answered is still starting: it gets the startup timeout.
                let hung = if answered[i] {
                    now >= tick_deadline
                } else {
                    now >= wall0 + opts.startup_timeout
                };
                if pending[i] && !lost[i] && (node_dead[i] || hung) {
                    lost[i] = true;
                    set_bit(&mut lost_mask, i);
                    let fault = FaultRecord {
                        tick,
                        t,
                        target: names[i].clone(),
                        kind: if node_dead[i] {
                            "dead".into()
                        } else {
                            "hung".into()
                        },
                        // From the injection when the plant injected it, else from the last command.
                        detected_after_ms: now
                            .duration_since(injected_at[i].take().unwrap_or(last_seen[i]))
                            .as_secs_f64()
                            * 1e3,
                        policy: scenario.run.failsafe.as_str().into(),
                    };
                    eprintln!(
                        "ptswarm plant: tick {tick}: follower {} {} (after {:.1} ms), failsafe {}",
                        fault.target, fault.kind, fault.detected_after_ms, fault.policy
                    );
                    outputs.fault(fault)?;
                }
            }
            if answered.iter().all(|a| !*a) && lost.iter().all(|l| *l) {
                return Err(RunError::Fatal(format!(
                    "no follower answered tick 0 within {:?}",
                    opts.startup_timeout
                )));
            }
            // Re-offer the tick (startup, lost samples, updated lost mask or leader state).
            publish(tp, &core, &lost_mask, leader_dead)?;
        }
        // Rejoin window: every REJOIN_EVERY ticks, give lost followers a few ms to answer.
        if !completed {
            break;
        }
        // A command arrived this tick from: a follower live at the start of the tick that is not
        // pending any more, or a lost one that answered in the rejoin window.
        let mut got_cmd: Vec<bool> = (0..n).map(|i| !was_lost[i] && !pending[i]).collect();
        if was_lost.iter().any(|l| *l) && tick.is_multiple_of(REJOIN_EVERY) {
            let mut rejoining = was_lost.clone();
            let _ = tp.collect_cmds(
                tick,
                &mut rejoining,
                &mut cmds,
                Instant::now() + REJOIN_WINDOW,
            );
            for i in 0..n {
                got_cmd[i] |= was_lost[i] && !rejoining[i];
            }
        }
        let barrier_ns = now_ns();
        for i in 0..n {
            if got_cmd[i] {
                if lost[i] {
                    // A restarted follower answered: take it back.
                    lost[i] = false;
                    node_dead[i] = false;
                    lost_mask[i / 64] &= !(1 << (i % 64));
                    let fault = FaultRecord {
                        tick,
                        t,
                        target: names[i].clone(),
                        kind: "rejoined".into(),
                        detected_after_ms: 0.0,
                        policy: "rejoin".into(),
                    };
                    eprintln!("ptswarm plant: tick {tick}: follower {} rejoined", names[i]);
                    outputs.fault(fault)?;
                }
                outs[i] = cmd_to_output(&cmds[i]);
                answered[i] = true;
                last_cmd[i] = outs[i];
                last_seen[i] = Instant::now();
                let cut_off = cmds[i].health & health::CUT_OFF_FROM_LEADER != 0;
                status[i] = if cut_off {
                    VehicleStatus::CutOff
                } else {
                    VehicleStatus::Active
                };
                if cut_off != cut_off_reported[i] {
                    cut_off_reported[i] = cut_off;
                    let kind = if cut_off { "cut-off" } else { "reconnected" };
                    eprintln!("ptswarm plant: tick {tick}: follower {} {kind} (no path to the leader: holding its last formation point)", names[i]);
                    outputs.fault(FaultRecord {
                        tick,
                        t,
                        target: names[i].clone(),
                        kind: kind.into(),
                        detected_after_ms: 0.0,
                        policy: "hold-formation-point".into(),
                    })?;
                }
                if cmds[i].health & health::LEADER_LOST != 0 && !leader_reported {
                    // A follower found the leader silent (hung leader: its node still looks alive).
                    leader_reported = true;
                    let fault = FaultRecord {
                        tick,
                        t,
                        target: "leader".into(),
                        kind: "hung".into(),
                        detected_after_ms: leader_injected_at
                            .take()
                            .map(|i| i.elapsed().as_secs_f64() * 1e3)
                            .unwrap_or(0.0),
                        policy: format!("{:?}", scenario.run.leader_loss).to_lowercase(),
                    };
                    eprintln!("ptswarm plant: tick {tick}: leader silent (reported by {}); followers {} its last state", names[i], fault.policy);
                    outputs.fault(fault)?;
                }
                stamps[i] = cmds[i].stamps;
                stamps[i][stamp::STATE_PUBLISHED] = state_stamp;
                stamps[i][stamp::BARRIER_COMPLETE] = barrier_ns;
            } else {
                outs[i] = core.failsafe(i, scenario.run.failsafe, &last_cmd[i]);
                status[i] = VehicleStatus::Lost;
                stamps[i] = [0; STAGE_COUNT];
            }
        }
        let _ = rounds.record(barrier_ns.saturating_sub(state_stamp).max(1));
        let mut record = core.step(&outs, &status, &stamps);
        record.tick_start_ns = start_ns;
        outputs.observe(&record)?;
        if let (Some(p), Some(s)) = (period_ns, scheduled) {
            outputs.observe_pacing(s, start_ns, barrier_ns.saturating_sub(state_stamp), p);
        }
        if tick % 100 == 0 {
            progress(tick);
        }
        if scenario.run.telemetry_every > 0 && tick % scenario.run.telemetry_every == 0 {
            let _ = tp.publish_telemetry(&telemetry(tag, &record, wall0, &lost, &rounds));
        }
    }
    // Tell every follower and the leader that the run is over.
    let end_tick = core.tick;
    for i in 0..n {
        let msg = StateMsg {
            layout_version: LAYOUT_VERSION,
            vehicle: i as u32,
            run_tag: tag,
            tick: end_tick,
            t: core.t(),
            flags: state_flags::END,
            stamp_published_ns: now_ns(),
            ..StateMsg::default()
        };
        let _ = tp.publish_state(i, &msg);
    }
    let _ = tp.publish_clock(&ClockMsg {
        layout_version: LAYOUT_VERSION,
        run_tag: tag,
        tick: u64::MAX,
        t: core.t(),
        stamp_published_ns: now_ns(),
        ..ClockMsg::default()
    });
    let mut extra = opts.extra.clone();
    if let serde_json::Value::Object(m) = &mut extra {
        m.insert("completed".into(), completed.into());
        let d = tp.drops();
        // The plant's own counts; `ptswarm launch` adds the other processes' (crate::drops).
        m.insert(
            "dropped_samples".into(),
            crate::drops::dropped_samples(&[("plant".into(), d)], &[]),
        );
        m.insert("wall_time_s".into(), wall0.elapsed().as_secs_f64().into());
    }
    let summary = outputs.finish(core.tick, extra)?;
    if !completed {
        return Err(RunError::Interrupted);
    }
    Ok(summary)
}

fn telemetry(
    tag: u64,
    record: &ptswarm_trace::record::TickRecord,
    wall0: Instant,
    lost: &[bool],
    rounds: &hdrhistogram::Histogram<u64>,
) -> TelemetryMsg {
    let mut m = TelemetryMsg {
        layout_version: LAYOUT_VERSION,
        run_tag: tag,
        tick: record.tick,
        t: record.t,
        ..TelemetryMsg::default()
    };
    let wall = wall0.elapsed().as_secs_f64();
    m.real_time_factor = if wall > 0.0 { record.t / wall } else { 0.0 };
    m.n = record
        .vehicles
        .len()
        .min(ptswarm_msgs::MAX_TELEMETRY_VEHICLES) as u32;
    for (i, v) in record
        .vehicles
        .iter()
        .take(ptswarm_msgs::MAX_TELEMETRY_VEHICLES)
        .enumerate()
    {
        m.p[i] = v.p;
        let e: f64 = (0..3).map(|a| (v.p[a] - v.target[a]).powi(2)).sum();
        m.formation_error[i] = e.sqrt();
        m.status[i] = if lost[i] {
            ptswarm_msgs::vehicle_status::LOST
        } else {
            v.status as u8
        };
    }
    m.round_p99_us = rounds.value_at_quantile(0.99) as f64 / 1e3;
    m
}

/// Sleeps until CLOCK_MONOTONIC reaches `due_ns`: a coarse sleep, then a spin for the last
/// 100 µs.
pub fn sleep_until_ns(due_ns: u64) {
    loop {
        let now = now_ns();
        if now >= due_ns {
            return;
        }
        let left = due_ns - now;
        if left > 150_000 {
            std::thread::sleep(Duration::from_nanos(left - 100_000));
        } else {
            std::hint::spin_loop();
        }
    }
}

/// Options of a follower or leader process.
#[derive(Debug, Clone)]
pub struct PeerOptions {
    /// Run id.
    pub run_id: String,
    /// Set to stop (Ctrl-C / SIGTERM).
    pub shutdown: Arc<AtomicBool>,
    /// Give up when no state arrives for this long although the plant looks alive.
    pub idle_timeout: Duration,
    /// Join a running swarm (re-initialise observers from the first measurement received).
    pub rejoin: bool,
    /// An in-neighbour (or the leader) silent this long is dropped for the tick; keep it below
    /// the plant's tick timeout so only the silent follower misses the plant's deadline.
    pub neighbour_timeout: Duration,
}

/// Before the first state arrives the plant may not exist yet: wait up to this long for it.
pub const STARTUP_TIMEOUT: Duration = Duration::from_secs(30);

/// What a follower or the leader does when nothing came from the plant for [`PLANT_CHECK`]:
/// before the first message, keep waiting up to [`STARTUP_TIMEOUT`] (the plant may start last);
/// after it, fail when the plant's process is gone (`plant_alive`, only asked then: it lists
/// the host's nodes) or when the plant stayed silent longer than `idle_timeout` (a stopped plant).
fn on_plant_silence(
    started: bool,
    silent_for: Duration,
    idle_timeout: Duration,
    what: &str,
    plant_alive: impl FnOnce() -> bool,
) -> Result<(), RunError> {
    if !started {
        if silent_for > STARTUP_TIMEOUT {
            return Err(RunError::Fatal(format!(
                "no plant appeared within {STARTUP_TIMEOUT:?}; exiting"
            )));
        }
        return Ok(());
    }
    if !plant_alive() {
        return Err(RunError::Fatal(PLANT_LOST.into()));
    }
    if silent_for > idle_timeout {
        return Err(RunError::Fatal(format!(
            "no {what} from the plant for {idle_timeout:?}; exiting"
        )));
    }
    Ok(())
}

/// The message of a follower or leader whose plant died.
const PLANT_LOST: &str = "plant lost: its process is gone; exiting";

fn wait_state(
    tp: &mut dyn FollowerTransport,
    at_least: u64,
    opts: &PeerOptions,
    started: bool,
) -> Result<StateMsg, RunError> {
    let start = Instant::now();
    loop {
        if opts.shutdown.load(Ordering::Relaxed) {
            return Err(RunError::Interrupted);
        }
        match tp.recv_state(at_least, Instant::now() + PLANT_CHECK) {
            Ok(s) => return Ok(s),
            Err(RecvError::Timeout) => {
                on_plant_silence(started, start.elapsed(), opts.idle_timeout, "state", || {
                    tp.plant_alive()
                })?
            }
            Err(RecvError::Shutdown) => return Err(RunError::Interrupted),
            Err(e) => return Err(RunError::Transport(e.to_string())),
        }
    }
}

/// Runs follower `index`: its ESO, PTESO and PTSMAC, one tick per state received.
/// Returns the number of ticks computed.
///
/// Faults: an in-neighbour the plant declares lost (`lost_mask`) is dropped at once; one that
/// stays silent for [`PeerOptions::neighbour_timeout`] is dropped for the tick (the plant's
/// own, longer timeout then decides). If no path to the leader remains, the follower holds its
/// last formation point and says so (`CUT_OFF_FROM_LEADER`). If the leader is lost (plant flag
/// or silence), the last leader share is held or extrapolated (`[run] leader_loss`).
pub fn run_follower(
    scenario: &Scenario,
    index: usize,
    opts: &PeerOptions,
    tp: &mut dyn FollowerTransport,
) -> Result<u64, RunError> {
    let tag = ptswarm_msgs::run_tag(&opts.run_id);
    let dt = scenario.dt;
    let name = scenario.followers[index].name.clone();
    let mut role = FollowerRole::new(scenario, index);
    let slots = role.in_neighbours.clone();
    let neighbour_lists: Vec<Vec<Neighbour>> = scenario
        .followers
        .iter()
        .map(|f| f.neighbours.clone())
        .collect();
    let mut pending = vec![false; slots.len()];
    let mut got = vec![ShareMsg::default(); slots.len()];
    // A neighbour is only timed out after it was heard once (start-up takes long on 2 cores).
    let mut heard = vec![false; slots.len()];
    let mut neighbour_buf: Vec<Share> = Vec::with_capacity(slots.len());
    let mut cached: Option<(ShareMsg, CmdMsg)> = None;
    let mut at_least = 0u64;
    let mut computed = 0u64;
    let mut first = true;
    let mut last_plant_check: Instant;
    // Leader loss: the last leader share received, and whether the leader is lost.
    let mut last_leader: Option<ShareMsg> = None;
    let mut leader_lost = false;
    // Cut off from the leader: the formation point held.
    let mut anchor: Option<Share> = None;
    loop {
        let st = wait_state(tp, at_least, opts, computed > 0 || !first)?;
        last_plant_check = Instant::now();
        if st.flags & state_flags::END != 0 {
            return Ok(computed);
        }
        if let Some((share, cmd)) = cached.as_ref().filter(|(s, _)| s.tick == st.tick) {
            // Retransmission of a tick already answered: repeat, do not recompute.
            let (share, cmd) = (*share, *cmd);
            tp.publish_share(&share)
                .map_err(|e| RunError::Transport(e.to_string()))?;
            tp.publish_cmd(&cmd)
                .map_err(|e| RunError::Transport(e.to_string()))?;
            at_least = st.tick;
            continue;
        }
        if first && opts.rejoin {
            eprintln!("ptswarm follower {name}: rejoining at tick {}; observers start from this measurement", st.tick);
            role.reinitialise();
        }
        first = false;
        let mut stamps = [0u64; STAGE_COUNT];
        stamps[stamp::STATE_RECEIVED] = now_ns();
        let tick = st.tick;
        let t = tick_time(tick, dt);
        let meas = VehicleState {
            p: st.p,
            v: st.v,
            theta: st.theta,
            omega: st.omega,
        };
        let own = role.share(t, &meas);
        let mut lost_mask = st.lost_mask;
        if st.flags & state_flags::LEADER_LOST != 0 && !leader_lost && role.hears_leader() {
            eprintln!("ptswarm follower {name}: tick {tick}: the plant reports the leader dead; {:?} its last state", scenario.run.leader_loss);
            leader_lost = true;
        }
        // Edges from lost followers are dropped; without a path to the leader, hold.
        let alive: Vec<bool> = (0..scenario.followers.len())
            .map(|j| j == index || !bit(&lost_mask, j))
            .collect();
        let cut_off = !reachable_from_leader(&neighbour_lists, &alive)[index];
        let mut health_bits = if cut_off {
            health::CUT_OFF_FROM_LEADER | health::HOLDING
        } else {
            0
        };
        let share = ShareMsg {
            layout_version: LAYOUT_VERSION,
            sender: index as u32,
            run_tag: tag,
            tick,
            x1: own.x1,
            x2: own.x2,
            health: health_bits,
            stamp_published_ns: now_ns(),
            ..ShareMsg::default()
        };
        tp.publish_share(&share)
            .map_err(|e| RunError::Transport(e.to_string()))?;
        stamps[stamp::SHARE_PUBLISHED] = share.stamp_published_ns;
        for (k, nb) in slots.iter().enumerate() {
            pending[k] = match nb {
                Neighbour::Leader => !leader_lost,
                Neighbour::Follower(j) => !bit(&lost_mask, *j) && !cut_off,
            };
            if pending[k] {
                got[k].tick = u64::MAX; // marks "not received this tick" for `heard`
            }
        }
        // Wait for the in-neighbours' shares; meanwhile watch for a re-offer of this tick
        // (a neighbour or the leader was declared lost while we waited).
        let wait_start = Instant::now();
        // Half the plant's advertised tick timeout, so only the silent follower misses it.
        let neighbour_timeout = match st.tick_timeout_ms {
            0 => opts.neighbour_timeout,
            ms => opts
                .neighbour_timeout
                .min(Duration::from_millis(ms as u64) / 2),
        };
        loop {
            match tp.collect_shares(
                tick,
                &mut pending,
                &mut got,
                Instant::now() + Duration::from_millis(5),
            ) {
                Ok(()) => break,
                Err(RecvError::Timeout) => {
                    if opts.shutdown.load(Ordering::Relaxed) {
                        return Err(RunError::Interrupted);
                    }
                    match tp.recv_state(tick, Instant::now()) {
                        Ok(s) if s.flags & state_flags::END != 0 => return Ok(computed),
                        Ok(s) if s.tick == tick => {
                            last_plant_check = Instant::now(); // a re-offer: the plant is alive
                            lost_mask = s.lost_mask;
                            for (k, nb) in slots.iter().enumerate() {
                                match nb {
                                    Neighbour::Follower(j) if bit(&lost_mask, *j) => {
                                        pending[k] = false
                                    }
                                    Neighbour::Leader
                                        if s.flags & state_flags::LEADER_LOST != 0 =>
                                    {
                                        if !leader_lost {
                                            eprintln!("ptswarm follower {name}: tick {tick}: the plant reports the leader dead; {:?} its last state", scenario.run.leader_loss);
                                        }
                                        leader_lost = true;
                                        pending[k] = false;
                                    }
                                    _ => {}
                                }
                            }
                            tp.publish_share(&share)
                                .map_err(|e| RunError::Transport(e.to_string()))?;
                        }
                        Ok(s) if s.tick > tick => {
                            // The plant moved on without us (we were declared lost): drop this tick.
                            at_least = s.tick;
                            break;
                        }
                        // No re-offer for PLANT_CHECK (the plant re-offers every RETRANSMIT while
                        // it waits): only then pay for listing the host's nodes.
                        _ if last_plant_check.elapsed() >= PLANT_CHECK => {
                            last_plant_check = Instant::now();
                            if !tp.plant_alive() {
                                return Err(RunError::Fatal(PLANT_LOST.into()));
                            }
                        }
                        _ => {}
                    }
                    let waited = wait_start.elapsed();
                    if waited >= neighbour_timeout {
                        // Silent in-neighbours (hung, or a hung leader): drop them for this tick.
                        for (k, nb) in slots.iter().enumerate() {
                            if pending[k] && (heard[k] || waited >= STARTUP_TIMEOUT) {
                                pending[k] = false;
                                match nb {
                                    Neighbour::Leader => {
                                        eprintln!("ptswarm follower {name}: tick {tick}: leader silent for {:?}; {:?} its last state", neighbour_timeout, scenario.run.leader_loss);
                                        leader_lost = true;
                                    }
                                    Neighbour::Follower(j) => {
                                        eprintln!("ptswarm follower {name}: tick {tick}: in-neighbour {} silent for {:?}; dropping the edge", scenario.followers[*j].name, neighbour_timeout);
                                        set_bit(&mut lost_mask, *j);
                                    }
                                }
                            }
                        }
                    }
                }
                Err(RecvError::Shutdown) => return Err(RunError::Interrupted),
                Err(e) => return Err(RunError::Transport(e.to_string())),
            }
        }
        if at_least > tick {
            continue;
        }
        if leader_lost && st.flags & state_flags::LEADER_LOST == 0 {
            // The leader was only silent (not found dead by the plant): if its share of this
            // tick is here after all, it is back; resume tracking it.
            if let Some(k) = slots.iter().position(|nb| *nb == Neighbour::Leader) {
                let mut only_leader: Vec<bool> = (0..slots.len()).map(|j| j == k).collect();
                got[k].tick = u64::MAX;
                if tp
                    .collect_shares(tick, &mut only_leader, &mut got, Instant::now())
                    .is_ok()
                    && got[k].tick == tick
                {
                    eprintln!("ptswarm follower {name}: tick {tick}: the leader is back; tracking it again");
                    leader_lost = false;
                }
            }
        }
        for (k, h) in heard.iter_mut().enumerate() {
            *h |= got[k].tick == tick;
        }
        stamps[stamp::LAST_SHARE_RECEIVED] = now_ns();
        neighbour_buf.clear();
        let mut leader_share = None;
        for (k, nb) in slots.iter().enumerate() {
            match nb {
                Neighbour::Leader if !leader_lost => {
                    last_leader = Some(got[k]);
                    leader_share = Some(Share {
                        x1: got[k].x1,
                        x2: got[k].x2,
                    });
                }
                Neighbour::Leader => {
                    leader_share = last_leader.map(|l| match scenario.run.leader_loss {
                        LeaderLoss::Hold => Share {
                            x1: l.x1,
                            x2: [0.0; 3],
                        },
                        LeaderLoss::Extrapolate => {
                            let age = t - tick_time(l.tick, dt);
                            Share {
                                x1: [
                                    l.x1[0] + l.x2[0] * age,
                                    l.x1[1] + l.x2[1] * age,
                                    l.x1[2] + l.x2[2] * age,
                                ],
                                x2: l.x2,
                            }
                        }
                    });
                }
                Neighbour::Follower(j) => {
                    if !bit(&lost_mask, *j) && !cut_off {
                        neighbour_buf.push(Share {
                            x1: got[k].x1,
                            x2: got[k].x2,
                        });
                    }
                }
            }
        }
        if leader_lost && role.hears_leader() {
            health_bits |= health::LEADER_LOST;
        }
        if cut_off {
            // Hold the formation point of the moment the path to the leader was lost.
            let a = *anchor.get_or_insert(Share {
                x1: own.x1,
                x2: [0.0; 3],
            });
            neighbour_buf.clear();
            leader_share = Some(a);
        } else {
            anchor = None;
        }
        let outer = role.outer(t, &meas, &own, &neighbour_buf, leader_share.as_ref());
        stamps[stamp::OUTER_DONE] = now_ns();
        let fo = role.inner(t, dt, &meas, &outer);
        stamps[stamp::CMD_PUBLISHED] = now_ns();
        let cmd = CmdMsg {
            layout_version: LAYOUT_VERSION,
            run_tag: tag,
            tick,
            vehicle: index as u32,
            thrust: fo.thrust,
            tau: fo.tau,
            tau_cmd: fo.tau_cmd,
            us: fo.us,
            x2: fo.x2,
            x3: fo.x3,
            x4: fo.x4,
            s: fo.s,
            att_cmd: fo.att_cmd,
            health: health_bits,
            stamps,
            ..CmdMsg::default()
        };
        tp.publish_cmd(&cmd)
            .map_err(|e| RunError::Transport(e.to_string()))?;
        cached = Some((share, cmd));
        computed += 1;
        at_least = tick;
    }
}

/// Runs the virtual leader: publishes `P_d`, `P_d'` for every clock tick.
pub fn run_leader(
    scenario: &Scenario,
    opts: &PeerOptions,
    tp: &mut dyn LeaderTransport,
) -> Result<u64, RunError> {
    let tag = ptswarm_msgs::run_tag(&opts.run_id);
    let leader = LeaderRole::new(scenario);
    let mut at_least = 0u64;
    let mut last: Option<ShareMsg> = None;
    let mut count = 0u64;
    let start = Instant::now();
    let mut last_clock = Instant::now();
    loop {
        if opts.shutdown.load(Ordering::Relaxed) {
            return Err(RunError::Interrupted);
        }
        let clock = match tp.recv_clock(at_least, Instant::now() + PLANT_CHECK) {
            Ok(c) => c,
            Err(RecvError::Timeout) => {
                let silent_for = if count == 0 {
                    start.elapsed()
                } else {
                    last_clock.elapsed()
                };
                on_plant_silence(count > 0, silent_for, opts.idle_timeout, "clock", || {
                    tp.plant_alive()
                })?;
                continue;
            }
            Err(RecvError::Shutdown) => return Err(RunError::Interrupted),
            Err(e) => return Err(RunError::Transport(e.to_string())),
        };
        last_clock = Instant::now();
        if clock.tick == u64::MAX {
            return Ok(count);
        }
        if let Some(s) = last.filter(|s| s.tick == clock.tick) {
            tp.publish_share(&s)
                .map_err(|e| RunError::Transport(e.to_string()))?;
            continue;
        }
        let share = leader.share(tick_time(clock.tick, scenario.dt));
        let msg = ShareMsg {
            layout_version: LAYOUT_VERSION,
            sender: LEADER_INDEX,
            run_tag: tag,
            tick: clock.tick,
            x1: share.x1,
            x2: share.x2,
            stamp_published_ns: now_ns(),
            ..ShareMsg::default()
        };
        tp.publish_share(&msg)
            .map_err(|e| RunError::Transport(e.to_string()))?;
        last = Some(msg);
        at_least = clock.tick;
        count += 1;
    }
}
