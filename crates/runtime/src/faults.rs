//! Fault injection specs: `kill:F2@10s`, `stop:F3@12000` (a tick), `kill:leader@5s`.

use ptswarm_topology::Scenario;

/// What to do to the target process.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaultKind {
    /// SIGKILL: the process dies at once, its iceoryx2 node is left dead.
    Kill,
    /// SIGSTOP: the process hangs, its node still looks alive.
    Stop,
}

impl FaultKind {
    /// The signal number.
    pub fn signal(self) -> i32 {
        match self {
            FaultKind::Kill => libc::SIGKILL,
            FaultKind::Stop => libc::SIGSTOP,
        }
    }
}

/// One parsed fault.
#[derive(Debug, Clone, PartialEq)]
pub struct FaultSpec {
    /// The spec as given (without a `=PID` suffix).
    pub spec: String,
    /// Kind.
    pub kind: FaultKind,
    /// "leader", "plant" or a follower name.
    pub target: String,
    /// Tick at whose start the fault is injected.
    pub tick: u64,
    /// PID of the target, when known (`spec=PID`).
    pub pid: Option<i32>,
}

/// Parses `kind:target@when[=pid]` where `when` is seconds (`10s`, `2.5s`) or a tick (`12000`).
pub fn parse_fault(spec: &str, scenario: &Scenario) -> Result<FaultSpec, String> {
    let (body, pid) = match spec.split_once('=') {
        Some((b, p)) => (
            b,
            Some(
                p.parse::<i32>()
                    .map_err(|_| format!("{spec:?}: bad pid {p:?}"))?,
            ),
        ),
        None => (spec, None),
    };
    let (kind, rest) = body
        .split_once(':')
        .ok_or_else(|| format!("{spec:?}: expected kind:target@time, e.g. kill:F2@10s"))?;
    let kind = match kind {
        "kill" => FaultKind::Kill,
        "stop" => FaultKind::Stop,
        k => {
            return Err(format!(
                "{spec:?}: unknown fault kind {k:?} (known: kill, stop)"
            ))
        }
    };
    let (target, when) = rest
        .split_once('@')
        .ok_or_else(|| format!("{spec:?}: missing @time"))?;
    if target != "leader" && target != "plant" && scenario.follower_index(target).is_none() {
        let names: Vec<&str> = scenario.followers.iter().map(|f| f.name.as_str()).collect();
        return Err(format!(
            "{spec:?}: unknown target {target:?} (known: leader, plant, {})",
            names.join(", ")
        ));
    }
    let tick = if let Some(s) = when.strip_suffix('s') {
        let secs: f64 = s
            .parse()
            .map_err(|_| format!("{spec:?}: bad time {when:?}"))?;
        if !(secs.is_finite() && secs >= 0.0) {
            return Err(format!("{spec:?}: time must be >= 0"));
        }
        (secs / scenario.dt).round() as u64
    } else {
        when.parse::<u64>().map_err(|_| {
            format!("{spec:?}: bad time {when:?} (use seconds like 10s or a tick like 12000)")
        })?
    };
    if tick >= scenario.ticks() {
        return Err(format!(
            "{spec:?}: tick {tick} is after the end of the run ({} ticks)",
            scenario.ticks()
        ));
    }
    Ok(FaultSpec {
        spec: body.to_string(),
        kind,
        target: target.to_string(),
        tick,
        pid,
    })
}

/// Parses every `--fault`.
pub fn parse_faults(specs: &[String], scenario: &Scenario) -> Result<Vec<FaultSpec>, String> {
    specs.iter().map(|s| parse_fault(s, scenario)).collect()
}
