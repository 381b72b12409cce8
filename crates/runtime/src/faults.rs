//! Faults of a run, both ways: the faults to **inject** (`--fault kill:F2@10s`, typed
//! [`FaultSpec`]s handed to a [`FaultInjector`] at the start of their tick) and the faults the
//! roles **detect** ([`Fault`]: who, what, when, who noticed, how long it took).
//!
//! Injection is not the plant's business: the plant only calls its [`FaultInjector`] with the
//! faults due at each tick. The command line's injector sends signals to the PIDs the launcher
//! spawned; the unit tests' injector kills or freezes in-process peers.

use std::fmt;
use std::time::Duration;

use ptswarm_scenario::{Failsafe, LeaderLoss, Scenario};
use ptswarm_trace::record::FaultRecord;

/// What to do to the target process.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FaultKind {
    /// `kill`: the process dies at once (SIGKILL), its endpoints are left dead.
    Kill,
    /// `stop`: the process hangs (SIGSTOP), its endpoints still look alive.
    Stop,
    /// `cont`: a stopped process resumes (SIGCONT).
    Resume,
}

impl FaultKind {
    /// The spelling in a fault spec: `kill`, `stop`, `cont`.
    pub fn as_str(self) -> &'static str {
        match self {
            FaultKind::Kill => "kill",
            FaultKind::Stop => "stop",
            FaultKind::Resume => "cont",
        }
    }
}

impl fmt::Display for FaultKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A process of the run a fault is injected into, or that a detected fault concerns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum FaultTarget {
    /// The plant (clock) process.
    Plant,
    /// The virtual leader.
    Leader,
    /// Follower *i* (0-based vehicle index).
    Follower(usize),
}

impl FaultTarget {
    /// `plant`, `leader` or the follower's name in `scenario` (as in specs and `summary.json`).
    pub fn name(self, scenario: &Scenario) -> String {
        match self {
            FaultTarget::Plant => "plant".into(),
            FaultTarget::Leader => "leader".into(),
            FaultTarget::Follower(i) => scenario
                .followers
                .get(i)
                .map(|f| f.name.clone())
                .unwrap_or_else(|| format!("follower {i}")),
        }
    }

    /// The target named `name` in `scenario` (`plant`, `leader` or a follower name).
    pub fn parse(name: &str, scenario: &Scenario) -> Option<Self> {
        match name {
            "plant" => Some(FaultTarget::Plant),
            "leader" => Some(FaultTarget::Leader),
            _ => scenario.follower_index(name).map(FaultTarget::Follower),
        }
    }
}

/// One fault to inject.
#[derive(Debug, Clone, PartialEq)]
pub struct FaultSpec {
    /// The spec as given (without a `=PID` suffix), for logs.
    pub spec: String,
    /// What to do.
    pub kind: FaultKind,
    /// To whom.
    pub target: FaultTarget,
    /// Tick at whose start the fault is injected.
    pub tick: u64,
    /// PID of the target, when the spec carried one (`spec=PID`, passed by the launcher to the
    /// plant process for its signal injector).
    pub pid: Option<i32>,
}

/// A fault spec that cannot be parsed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FaultSpecError {
    /// No `kind:` prefix.
    #[error("{spec:?}: expected kind:target@time, e.g. kill:F2@10s")]
    Syntax {
        /// The spec.
        spec: String,
    },
    /// Unknown kind.
    #[error("{spec:?}: unknown fault kind {kind:?} (known: kill, stop, cont)")]
    Kind {
        /// The spec.
        spec: String,
        /// The kind given.
        kind: String,
    },
    /// No `@time`.
    #[error("{spec:?}: missing @time")]
    MissingTime {
        /// The spec.
        spec: String,
    },
    /// Not a process of the run.
    #[error("{spec:?}: unknown target {target:?} (known: leader, plant, {known})")]
    Target {
        /// The spec.
        spec: String,
        /// The target given.
        target: String,
        /// The follower names of the scenario, comma separated.
        known: String,
    },
    /// Neither seconds nor a tick, or negative.
    #[error("{spec:?}: bad time {when:?} (use seconds >= 0 like 10s or a tick like 12000)")]
    Time {
        /// The spec.
        spec: String,
        /// The time given.
        when: String,
    },
    /// After the last tick.
    #[error("{spec:?}: tick {tick} is after the end of the run ({ticks} ticks)")]
    AfterEnd {
        /// The spec.
        spec: String,
        /// The tick.
        tick: u64,
        /// Ticks of the run.
        ticks: u64,
    },
    /// A `=PID` suffix that is not a number.
    #[error("{spec:?}: bad pid {pid:?}")]
    Pid {
        /// The spec.
        spec: String,
        /// The pid given.
        pid: String,
    },
}

/// Parses `kind:target@when[=pid]` where `kind` is `kill`, `stop` or `cont` and `when` is
/// seconds (`10s`, `2.5s`) or a tick (`12000`).
pub fn parse_fault(spec: &str, scenario: &Scenario) -> Result<FaultSpec, FaultSpecError> {
    let s = || spec.to_string();
    let (body, pid) = match spec.split_once('=') {
        Some((b, p)) => (
            b,
            Some(p.parse::<i32>().map_err(|_| FaultSpecError::Pid {
                spec: s(),
                pid: p.into(),
            })?),
        ),
        None => (spec, None),
    };
    let (kind, rest) = body
        .split_once(':')
        .ok_or_else(|| FaultSpecError::Syntax { spec: s() })?;
    let kind = match kind {
        "kill" => FaultKind::Kill,
        "stop" => FaultKind::Stop,
        "cont" => FaultKind::Resume,
        k => {
            return Err(FaultSpecError::Kind {
                spec: s(),
                kind: k.into(),
            })
        }
    };
    let (target, when) = rest
        .split_once('@')
        .ok_or_else(|| FaultSpecError::MissingTime { spec: s() })?;
    let target = FaultTarget::parse(target, scenario).ok_or_else(|| FaultSpecError::Target {
        spec: s(),
        target: target.into(),
        known: scenario
            .followers
            .iter()
            .map(|f| f.name.as_str())
            .collect::<Vec<_>>()
            .join(", "),
    })?;
    let bad_time = || FaultSpecError::Time {
        spec: s(),
        when: when.into(),
    };
    let tick = if let Some(secs) = when.strip_suffix('s') {
        let secs: f64 = secs.parse().map_err(|_| bad_time())?;
        if !(secs.is_finite() && secs >= 0.0) {
            return Err(bad_time());
        }
        (secs / scenario.dt).round() as u64
    } else {
        when.parse::<u64>().map_err(|_| bad_time())?
    };
    if tick >= scenario.ticks() {
        return Err(FaultSpecError::AfterEnd {
            spec: s(),
            tick,
            ticks: scenario.ticks(),
        });
    }
    Ok(FaultSpec {
        spec: body.to_string(),
        kind,
        target,
        tick,
        pid,
    })
}

/// Parses every `--fault`.
pub fn parse_faults(
    specs: &[String],
    scenario: &Scenario,
) -> Result<Vec<FaultSpec>, FaultSpecError> {
    specs.iter().map(|s| parse_fault(s, scenario)).collect()
}

/// Injects faults into the processes of a run. The plant calls [`inject`](Self::inject) at
/// the start of every tick, before it publishes the tick, with the faults due at that tick
/// (often none). A fault on the plant itself comes after the plant flushed its trace.
pub trait FaultInjector {
    /// Injects `due` (all with `tick == tick`); returns, in the same order, whether each was
    /// actually injected (a target without a known process is skipped). The plant measures
    /// detection times from this call for the injected ones.
    fn inject(&mut self, tick: u64, due: &[FaultSpec]) -> Vec<bool>;
}

/// An injector that injects nothing (a plant without a launcher, `--fault` without PIDs).
#[derive(Debug, Clone, Copy, Default)]
pub struct NoInjector;

impl FaultInjector for NoInjector {
    fn inject(&mut self, _tick: u64, due: &[FaultSpec]) -> Vec<bool> {
        vec![false; due.len()]
    }
}

/// What a role found out about a peer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Detected {
    /// The process is gone (its endpoints are dead).
    Dead,
    /// The process is silent although its endpoints look alive.
    Hung,
    /// A hung process speaks again (a leader found silent, then heard again).
    Resumed,
    /// A lost follower answers again and is taken back into the barrier.
    Rejoined,
    /// A follower has no path to the leader any more and holds its formation point.
    CutOff,
    /// A cut-off follower has a path to the leader again.
    Reconnected,
    /// A peer lost as [`Hung`](Detected::Hung) (silent, its node still alive) is found dead
    /// afterwards: a SIGKILLed process whose death the kernel and the backend showed only after
    /// the tick timeout, or a hung process killed later. Not a new loss: it is an event of the
    /// trace, the recording and the log, and in `summary.json` the loss entry itself becomes
    /// `dead` (see [`Fault::found_dead`]).
    FoundDead,
}

impl Detected {
    /// The spelling in `summary.json` and the trace: `dead`, `hung`, `resumed`, `rejoined`,
    /// `cut-off`, `reconnected`, `found-dead` (trace only).
    pub fn as_str(self) -> &'static str {
        match self {
            Detected::Dead => "dead",
            Detected::Hung => "hung",
            Detected::Resumed => "resumed",
            Detected::Rejoined => "rejoined",
            Detected::CutOff => "cut-off",
            Detected::Reconnected => "reconnected",
            Detected::FoundDead => "found-dead",
        }
    }
}

impl fmt::Display for Detected {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// What the swarm does about a detected fault.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Policy {
    /// The plant applies this failsafe to a lost follower's vehicle.
    Failsafe(Failsafe),
    /// The followers hold or extrapolate the lost leader's last share.
    LeaderLoss(LeaderLoss),
    /// The returning peer is tracked again.
    Resume,
    /// A rejoining follower's commands are applied again.
    Rejoin,
    /// A cut-off follower holds its last formation point.
    HoldFormationPoint,
    /// A reconnected follower follows the formation again.
    FollowFormation,
}

impl Policy {
    /// The spelling in `summary.json`: `land`, `position-hold`, `hold`, `cut`, `hover` (failsafes), `hold`,
    /// `extrapolate` (leader loss), `resume`, `rejoin`, `hold-formation-point`,
    /// `follow-formation`.
    pub fn as_str(self) -> &'static str {
        match self {
            Policy::Failsafe(f) => f.as_str(),
            Policy::LeaderLoss(LeaderLoss::Hold) => "hold",
            Policy::LeaderLoss(LeaderLoss::Extrapolate) => "extrapolate",
            Policy::Resume => "resume",
            Policy::Rejoin => "rejoin",
            Policy::HoldFormationPoint => "hold-formation-point",
            Policy::FollowFormation => "follow-formation",
        }
    }
}

impl fmt::Display for Policy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// One detected fault (or return), as the plant records it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fault {
    /// Tick at which it was detected.
    pub tick: u64,
    /// Simulated time of that tick (s).
    pub t: f64,
    /// Whom it concerns.
    pub target: FaultTarget,
    /// What was found.
    pub kind: Detected,
    /// Who found it: the plant, or the follower that reported it in its command.
    pub detected_by: FaultTarget,
    /// Wall time from the injection (or the last sign of life) to the detection; `None` when
    /// nobody knows when the fault began (a hang injected from outside, a return, a cut-off).
    pub detected_after: Option<Duration>,
    /// What the swarm does about it.
    pub policy: Policy,
    /// A loss first seen as [`Detected::Hung`] and found dead later, before any return: when it
    /// was found dead. `kind` is then [`Detected::Dead`], while `tick`, `t` and
    /// `detected_after` still say when the loss itself was detected (and the failsafe began).
    pub found_dead: Option<FoundDead>,
}

/// When a loss first seen as hung was found dead.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FoundDead {
    /// Tick at which the peer's node was found dead.
    pub tick: u64,
    /// Simulated time of that tick (s).
    pub t: f64,
}

impl Fault {
    /// `detected_after` in ms.
    pub fn detected_after_ms(&self) -> Option<f64> {
        self.detected_after.map(|d| d.as_secs_f64() * 1e3)
    }

    /// The trace's record of this fault: names instead of indices; an unknown
    /// `detected_after` is NaN in the trace (and `null` in `summary.json`).
    pub fn record(&self, scenario: &Scenario) -> FaultRecord {
        FaultRecord {
            tick: self.tick,
            t: self.t,
            target: self.target.name(scenario),
            kind: self.kind.as_str().into(),
            detected_after_ms: self.detected_after_ms().unwrap_or(f64::NAN),
            policy: self.policy.as_str().into(),
        }
    }

    /// The `summary.json` entry: `tick`, `t`, `target`, `kind`, `detected_by`,
    /// `detected_after_ms` (`null` when unknown) and `policy`; a loss found dead after it was
    /// seen hung adds `first_seen_as: "hung"`, `found_dead_tick` and `found_dead_t`.
    pub fn summary_json(&self, scenario: &Scenario) -> serde_json::Value {
        let mut j = serde_json::json!({
            "tick": self.tick,
            "t": self.t,
            "target": self.target.name(scenario),
            "kind": self.kind.as_str(),
            "detected_by": self.detected_by.name(scenario),
            "detected_after_ms": self.detected_after_ms(),
            "policy": self.policy.as_str(),
        });
        if let (Some(fd), serde_json::Value::Object(m)) = (self.found_dead, &mut j) {
            m.insert("first_seen_as".into(), Detected::Hung.as_str().into());
            m.insert("found_dead_tick".into(), fd.tick.into());
            m.insert("found_dead_t".into(), fd.t.into());
        }
        j
    }

    /// Turns this loss, recorded as [`Detected::Hung`], into [`Detected::Dead`] found at
    /// `tick` / `t`; returns the trace's event for the finding ([`Detected::FoundDead`], nobody
    /// knows how long the process was dead before: `detected_after` unknown).
    pub fn found_dead_at(&mut self, tick: u64, t: f64) -> Fault {
        self.kind = Detected::Dead;
        self.found_dead = Some(FoundDead { tick, t });
        Fault {
            tick,
            t,
            kind: Detected::FoundDead,
            detected_after: None,
            found_dead: None,
            ..*self
        }
    }
}

impl fmt::Display for Fault {
    /// `tick 2000: F2 dead (detected by plant after 3.1 ms); policy hold`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "tick {}: {:?} {}", self.tick, self.target, self.kind)?;
        match self.detected_after_ms() {
            Some(ms) => write!(f, " (detected by {:?} after {ms:.1} ms)", self.detected_by)?,
            None => write!(f, " (detected by {:?})", self.detected_by)?,
        }
        if let Some(fd) = self.found_dead {
            write!(f, ", silent first, found dead at tick {}", fd.tick)?;
        }
        write!(f, "; policy {}", self.policy)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper() -> Scenario {
        Scenario::load(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../topologies/paper.toml"
        ))
        .unwrap()
    }

    #[test]
    fn parse_fault_reads_kind_target_time_and_pid_works() {
        let s = paper();
        let f = parse_fault("kill:F2@2s=1234", &s).unwrap();
        assert_eq!(f.kind, FaultKind::Kill);
        assert_eq!(f.target, FaultTarget::Follower(1));
        assert_eq!(f.tick, 2000);
        assert_eq!(f.pid, Some(1234));
        assert_eq!(f.spec, "kill:F2@2s");
        let f = parse_fault("cont:leader@150", &s).unwrap();
        assert_eq!(
            (f.kind, f.target, f.tick, f.pid),
            (FaultKind::Resume, FaultTarget::Leader, 150, None)
        );
        assert_eq!(
            parse_fault("stop:plant@0s", &s).unwrap().target,
            FaultTarget::Plant
        );
    }

    #[test]
    fn parse_fault_refuses_bad_specs_works() {
        let s = paper();
        assert!(matches!(
            parse_fault("F2@2s", &s),
            Err(FaultSpecError::Syntax { .. })
        ));
        assert!(matches!(
            parse_fault("boom:F2@2s", &s),
            Err(FaultSpecError::Kind { .. })
        ));
        assert!(matches!(
            parse_fault("kill:F2", &s),
            Err(FaultSpecError::MissingTime { .. })
        ));
        assert!(matches!(
            parse_fault("kill:F9@2s", &s),
            Err(FaultSpecError::Target { .. })
        ));
        assert!(matches!(
            parse_fault("kill:F2@-1s", &s),
            Err(FaultSpecError::Time { .. })
        ));
        assert!(matches!(
            parse_fault("kill:F2@xs", &s),
            Err(FaultSpecError::Time { .. })
        ));
        assert!(matches!(
            parse_fault("kill:F2@9999999", &s),
            Err(FaultSpecError::AfterEnd { .. })
        ));
        assert!(matches!(
            parse_fault("kill:F2@2s=x", &s),
            Err(FaultSpecError::Pid { .. })
        ));
        let e = parse_fault("kill:F9@2s", &s).unwrap_err().to_string();
        assert!(e.contains("known: leader, plant, F1, F2, F3, F4"), "{e}");
    }

    #[test]
    fn fault_record_keeps_the_summary_spelling_works() {
        let s = paper();
        let sut = Fault {
            tick: 7,
            t: 0.007,
            target: FaultTarget::Follower(3),
            kind: Detected::CutOff,
            detected_by: FaultTarget::Plant,
            detected_after: None,
            policy: Policy::HoldFormationPoint,
            found_dead: None,
        };
        let r = sut.record(&s);
        assert_eq!((r.target.as_str(), r.kind.as_str()), ("F4", "cut-off"));
        assert_eq!(r.policy, "hold-formation-point");
        assert!(r.detected_after_ms.is_nan());
        let j = sut.summary_json(&s);
        assert_eq!(j["detected_after_ms"], serde_json::Value::Null);
        assert_eq!(j["detected_by"], "plant");
        let hung = Fault {
            kind: Detected::Hung,
            target: FaultTarget::Leader,
            detected_by: FaultTarget::Follower(0),
            detected_after: Some(Duration::from_millis(250)),
            policy: Policy::LeaderLoss(LeaderLoss::Extrapolate),
            ..sut
        };
        let j = hung.summary_json(&s);
        assert_eq!(
            (j["target"].as_str(), j["kind"].as_str()),
            (Some("leader"), Some("hung"))
        );
        assert_eq!(j["detected_by"], "F1");
        assert_eq!(j["detected_after_ms"].as_f64(), Some(250.0));
        assert_eq!(j["policy"], "extrapolate");
    }

    #[test]
    fn hung_loss_found_dead_is_one_dead_entry_and_a_trace_event_works() {
        let s = paper();
        let mut sut = Fault {
            tick: 3000,
            t: 3.0,
            target: FaultTarget::Follower(1),
            kind: Detected::Hung,
            detected_by: FaultTarget::Plant,
            detected_after: Some(Duration::from_millis(100)),
            policy: Policy::Failsafe(Failsafe::Land),
            found_dead: None,
        };
        let event = sut.found_dead_at(3100, 3.1);
        let j = sut.summary_json(&s);
        assert_eq!(
            (j["kind"].as_str(), j["tick"].as_u64()),
            (Some("dead"), Some(3000))
        );
        assert_eq!(j["detected_after_ms"].as_f64(), Some(100.0));
        assert_eq!(j["first_seen_as"], "hung");
        assert_eq!(j["found_dead_tick"], 3100);
        assert_eq!(j["policy"], "land");
        let r = event.record(&s);
        assert_eq!(
            (r.tick, r.target.as_str(), r.kind.as_str()),
            (3100, "F2", "found-dead")
        );
        assert!(r.detected_after_ms.is_nan());
        assert!(sut.to_string().contains("found dead at tick 3100"), "{sut}");
    }
}
