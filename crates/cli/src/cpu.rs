//! CPU time of the processes of a run, from `/proc/<pid>/task/<tid>/schedstat` (nanoseconds on
//! a CPU, every thread), and the `cpu` object the plant adds to `summary.json`.

use std::path::Path;
use std::time::Instant;

/// Nanoseconds every thread of process `pid` has run; `None` when it is gone (or `/proc` is
/// not readable).
pub fn process_cpu_ns(pid: u32) -> Option<u64> {
    let tasks = std::fs::read_dir(format!("/proc/{pid}/task")).ok()?;
    let mut total = 0u64;
    for t in tasks.flatten() {
        let Ok(text) = std::fs::read_to_string(t.path().join("schedstat")) else {
            continue;
        };
        total += text
            .split_whitespace()
            .next()
            .and_then(|v| v.parse::<u64>().ok())
            .unwrap_or(0);
    }
    Some(total)
}

/// The PIDs of a run: this process and every `"pid"` of the `processes` object of the
/// plant's `--extra-json` (the launcher's children).
pub fn run_pids(extra: &serde_json::Value) -> Vec<u32> {
    let mut pids = vec![std::process::id()];
    if let Some(procs) = extra.get("processes").and_then(|p| p.as_object()) {
        for p in procs.values() {
            if let Some(pid) = p.get("pid").and_then(|p| p.as_u64()) {
                let pid = pid as u32;
                if !pids.contains(&pid) {
                    pids.push(pid);
                }
            }
        }
    }
    pids
}

/// Time the hypervisor ran something else while this machine's CPUs wanted to run, summed
/// over the CPUs, in ms (`/proc/stat`'s `steal`, in clock ticks of 10 ms); `None` where not
/// readable.
pub fn host_steal_ms() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/stat").ok()?;
    let line = text.lines().find(|l| l.starts_with("cpu "))?;
    let ticks: u64 = line.split_whitespace().nth(8)?.parse().ok()?;
    // SAFETY: sysconf(3) with a valid name; no memory is passed.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    let hz = if hz > 0 { hz as u64 } else { 100 };
    Some(ticks * 1000 / hz)
}

/// CPU time of a set of processes at one instant.
#[derive(Debug, Clone)]
pub struct CpuSample {
    at: Instant,
    per_pid: Vec<(u32, Option<u64>)>,
    steal_ms: Option<u64>,
}

impl CpuSample {
    /// Samples `pids` now.
    pub fn take(pids: &[u32]) -> Self {
        Self {
            at: Instant::now(),
            per_pid: pids.iter().map(|&p| (p, process_cpu_ns(p))).collect(),
            steal_ms: host_steal_ms(),
        }
    }

    /// The `cpu` object of `summary.json` for the `ticks` run between `self` and `end`: CPU
    /// time of the processes alive at both samples, per tick and in cores, the tick rate over
    /// that window (`ticks_per_s`: the steady rate, without the start-up of the processes and
    /// the writing of the outputs) and the CPU time the VM's host stole meanwhile
    /// (`host_steal_ms`, every CPU of the machine; `null` where unknown).
    pub fn report(&self, end: &CpuSample, ticks: u64) -> serde_json::Value {
        let mut total = 0u64;
        let mut counted = 0usize;
        for (pid, before) in &self.per_pid {
            let after = end.per_pid.iter().find(|(p, _)| p == pid).and_then(|x| x.1);
            if let (Some(b), Some(a)) = (before, after) {
                total += a.saturating_sub(*b);
                counted += 1;
            }
        }
        let wall = end.at.saturating_duration_since(self.at).as_secs_f64();
        let per_tick_us = if ticks > 0 {
            total as f64 / 1e3 / ticks as f64
        } else {
            0.0
        };
        serde_json::json!({
            "per_tick_us": per_tick_us,
            "total_s": total as f64 / 1e9,
            "wall_s": wall,
            "cores": if wall > 0.0 { total as f64 / 1e9 / wall } else { 0.0 },
            "ticks": ticks,
            "processes": counted,
            "ticks_per_s": if wall > 0.0 { ticks as f64 / wall } else { 0.0 },
            // A VM's host taking the CPUs away: the deadline misses no code of the run causes.
            "host_steal_ms": match (self.steal_ms, end.steal_ms) {
                (Some(a), Some(b)) => serde_json::Value::from(b.saturating_sub(a)),
                _ => serde_json::Value::Null,
            },
            "source": "/proc/<pid>/task/*/schedstat of the plant, the launcher and its children, end of tick 0 to end of the last tick",
        })
    }
}

/// A paced run keeps the host's CPUs this busy (a fraction of them) or more: it cannot sleep
/// between ticks, and its ticks run late whatever the wait or the scheduling.
pub const SATURATED: f64 = 0.9;

/// The warning for a paced run at `rate_hz` whose processes kept `cores` of the host's `cpus`
/// CPUs busy ([`SATURATED`] or more of them), from the plant's `cpu` report; `None` when it
/// left them room.
pub fn saturation_warning(cores: f64, cpus: usize, rate_hz: f64) -> Option<String> {
    let cpus = cpus.max(1);
    (cores >= SATURATED * cpus as f64).then(|| {
        format!(
            "the paced swarm kept {cores:.2} of the host's {cpus} CPUs busy: at {rate_hz} Hz it \
             needs about all the CPU this host has, so its ticks run late whatever the wait \
             (deadline misses in latency.json `pacing`); a lower --rate, fewer followers, or \
             some followers on other hosts (launch --host) give it room"
        )
    })
}

/// The warning for a paced run whose ticks missed their deadline (`misses` of `ticks`) while
/// the VM's host ran something else on this machine's CPUs (`steal_ms` summed over them, from
/// the plant's `cpu` report); `None` without misses or without steal. On the 2-vCPU VM
/// ptswarm is developed on, 36 paced paper runs of 5 s: 6 of the 8 with steal (10-260 ms)
/// missed (3-648 ticks), 23 of the 28 without it missed none (the others 3-12 ticks; see
/// docs/performance-log.md). A vCPU the host takes away holds a tick that long, whatever the
/// wait or the scheduling; steal is counted in steps of 10 ms, so a shorter theft reads as
/// none.
pub fn steal_warning(steal_ms: u64, misses: u64, ticks: u64) -> Option<String> {
    (steal_ms > 0 && misses > 0).then(|| {
        format!(
            "{misses} of {ticks} ticks missed their deadline while the VM's host took \
             {steal_ms} ms of this machine's CPU time (steal, /proc/stat): a tick whose vCPU \
             the host takes runs late whatever the swarm does; a quieter host, or a machine \
             of its own, tells the swarm's misses from the host's (summary.json \
             `cpu.host_steal_ms`, latency.json `pacing`)"
        )
    })
}

/// The deadline misses of a paced run and the periods it skipped after stalls, from
/// `dir/latency.json` (`pacing.deadline_misses`, `pacing.skipped_periods`: 0 when absent);
/// `None` for a lock-step run, or when the file is missing or unreadable.
pub fn paced_misses(dir: &Path) -> Option<(u64, u64)> {
    let text = std::fs::read_to_string(dir.join("latency.json")).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    let misses = v["pacing"]["deadline_misses"].as_u64()?;
    Some((misses, v["pacing"]["skipped_periods"].as_u64().unwrap_or(0)))
}

/// The note for a paced run at `rate_hz` that skipped `skipped` periods after stalls
/// (`--overrun skip`); `None` when it skipped none.
pub fn skipped_note(skipped: u64, rate_hz: f64) -> Option<String> {
    (skipped > 0).then(|| {
        format!(
            "{skipped} periods skipped after stalls (--overrun skip): the simulation ended \
             {:.1} ms behind the wall clock (latency.json `pacing.skipped_periods`)",
            skipped as f64 * 1e3 / rate_hz
        )
    })
}

/// Adds `entries` (key, value) to the top-level object of `dir/summary.json`.
pub fn add_to_summary(dir: &Path, entries: &[(&str, serde_json::Value)]) -> Result<(), String> {
    let path = dir.join("summary.json");
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut v: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
    let Some(m) = v.as_object_mut() else {
        return Err(format!("{}: not a JSON object", path.display()));
    };
    for (k, val) in entries {
        m.insert((*k).to_string(), val.clone());
    }
    let text = serde_json::to_string_pretty(&v).map_err(|e| e.to_string())?;
    std::fs::write(&path, text + "\n").map_err(|e| format!("{}: {e}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn saturation_warning_only_for_a_busy_host_works() {
        assert_eq!(saturation_warning(1.79, 2, 1000.0), None);
        assert_eq!(saturation_warning(0.33, 2, 1000.0), None);
        let w = saturation_warning(1.87, 2, 1000.0).expect("1.87 of 2 CPUs is saturated");
        assert!(w.contains("1.87 of the host's 2 CPUs"), "{w}");
        assert!(w.contains("1000 Hz"), "{w}");
        // No CPU count (0) is one CPU.
        assert!(saturation_warning(0.95, 0, 500.0).is_some());
    }

    #[test]
    fn steal_warning_only_with_misses_and_steal_works() {
        assert_eq!(steal_warning(0, 12, 4999), None, "misses without steal");
        assert_eq!(steal_warning(20, 0, 4999), None, "steal without misses");
        let w = steal_warning(260, 648, 4999).expect("both");
        assert!(w.starts_with("648 of 4999 ticks"), "{w}");
        assert!(w.contains("took 260 ms"), "{w}");
    }

    #[test]
    fn skipped_note_only_when_periods_were_skipped_works() {
        assert_eq!(skipped_note(0, 1000.0), None);
        let n = skipped_note(7, 500.0).expect("skipped");
        assert!(n.starts_with("7 periods skipped"), "{n}");
        assert!(n.contains("14.0 ms behind"), "{n}");
    }

    #[test]
    fn paced_misses_read_from_latency_json_works() {
        let dir = std::env::temp_dir().join(format!("ptswarm-misses-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        assert_eq!(paced_misses(&dir), None, "no file");
        std::fs::write(dir.join("latency.json"), r#"{"overall": {}}"#).unwrap();
        assert_eq!(paced_misses(&dir), None, "lock-step: no pacing");
        let paced = r#"{"pacing": {"deadline_misses": 15, "ticks": 4999}}"#;
        std::fs::write(dir.join("latency.json"), paced).unwrap();
        assert_eq!(
            paced_misses(&dir),
            Some((15, 0)),
            "written before skipped_periods"
        );
        let paced = r#"{"pacing": {"deadline_misses": 15, "skipped_periods": 4}}"#;
        std::fs::write(dir.join("latency.json"), paced).unwrap();
        assert_eq!(paced_misses(&dir), Some((15, 4)));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn own_cpu_time_grows_works() {
        let me = std::process::id();
        let a = CpuSample::take(&[me, u32::MAX]);
        let mut x = 0u64;
        let t = Instant::now();
        while t.elapsed().as_millis() < 20 {
            x = x.wrapping_add(std::hint::black_box(1));
        }
        let b = CpuSample::take(&[me, u32::MAX]);
        let r = a.report(&b, 10);
        assert!(r["total_s"].as_f64().unwrap() > 0.005, "{r}");
        assert_eq!(r["processes"], 1, "the absent PID is not counted");
        assert!(x > 0);
    }

    #[test]
    fn run_pids_reads_the_launchers_processes_works() {
        let extra = serde_json::json!({"processes": {"leader": {"pid": 7}, "F1": {"pid": 9}}});
        let pids = run_pids(&extra);
        assert_eq!(pids.len(), 3);
        assert!(pids.contains(&7) && pids.contains(&9));
    }
}
