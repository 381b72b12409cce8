//! The fault injector of the `plant` process: signals to the PIDs the launcher spawned.

use std::collections::HashMap;

use ptswarm_runtime::faults::{FaultInjector, FaultKind, FaultSpec, FaultTarget};

/// Injects `kill`, `stop` and `cont` faults as SIGKILL, SIGSTOP and SIGCONT to the target's
/// PID: the plant's own, or the one the launcher appended to the spec (`kill:F2@10s=PID`).
#[derive(Debug, Clone, Default)]
pub struct SignalInjector {
    pids: HashMap<FaultTarget, i32>,
}

impl SignalInjector {
    /// An injector for `faults`, with the PIDs they carry and this process as the plant.
    pub fn from_specs(faults: &[FaultSpec]) -> Self {
        let mut pids: HashMap<FaultTarget, i32> = faults
            .iter()
            .filter_map(|f| f.pid.filter(|p| *p > 0).map(|p| (f.target, p)))
            .collect();
        pids.insert(FaultTarget::Plant, std::process::id() as i32);
        Self { pids }
    }

    /// The PID a fault on `target` goes to, if known.
    pub fn pid(&self, target: FaultTarget) -> Option<i32> {
        self.pids.get(&target).copied()
    }
}

/// The signal of a fault kind.
pub fn signal(kind: FaultKind) -> i32 {
    match kind {
        FaultKind::Kill => libc::SIGKILL,
        FaultKind::Stop => libc::SIGSTOP,
        FaultKind::Resume => libc::SIGCONT,
    }
}

impl FaultInjector for SignalInjector {
    fn inject(&mut self, tick: u64, due: &[FaultSpec]) -> Vec<bool> {
        due.iter()
            .map(|f| {
                let Some(pid) = self.pid(f.target) else {
                    tracing::warn!(tick, "fault {} not injected: no PID for its target", f.spec);
                    return false;
                };
                tracing::info!(tick, "injecting {} (pid {pid})", f.spec);
                // SAFETY: kill(2) on a PID the launcher spawned for this run (or our own).
                let rc = unsafe { libc::kill(pid, signal(f.kind)) };
                if rc != 0 {
                    let e = std::io::Error::last_os_error();
                    tracing::warn!(tick, "fault {} not injected: kill({pid}): {e}", f.spec);
                }
                rc == 0
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn signal_injector_stops_and_resumes_a_child_works() {
        let mut child = std::process::Command::new("sleep")
            .arg("30")
            .spawn()
            .unwrap();
        let pid = child.id() as i32;
        let spec = |kind, tick| FaultSpec {
            spec: format!("{kind}:F1@{tick}"),
            kind,
            target: FaultTarget::Follower(0),
            tick,
            pid: Some(pid),
        };
        let faults = [
            spec(FaultKind::Stop, 1),
            spec(FaultKind::Resume, 2),
            spec(FaultKind::Kill, 3),
        ];
        let mut sut = SignalInjector::from_specs(&faults);
        assert_eq!(sut.pid(FaultTarget::Plant), Some(std::process::id() as i32));
        assert_eq!(sut.pid(FaultTarget::Leader), None);
        let state = || {
            std::fs::read_to_string(format!("/proc/{pid}/stat"))
                .map(|s| {
                    s.rsplit(')')
                        .next()
                        .unwrap_or("")
                        .trim()
                        .chars()
                        .next()
                        .unwrap_or('?')
                })
                .unwrap_or('?')
        };
        assert_eq!(sut.inject(1, &faults[..1]), vec![true]);
        let t0 = std::time::Instant::now();
        while state() != 'T' && t0.elapsed() < std::time::Duration::from_secs(2) {
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        assert_eq!(state(), 'T', "not stopped");
        assert_eq!(sut.inject(2, &faults[1..2]), vec![true]);
        while state() == 'T' && t0.elapsed() < std::time::Duration::from_secs(4) {
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        assert_ne!(state(), 'T', "not resumed");
        assert_eq!(sut.inject(3, &faults[2..]), vec![true]);
        let status = child.wait().unwrap();
        use std::os::unix::process::ExitStatusExt;
        assert_eq!(status.signal(), Some(libc::SIGKILL));
        let leader = FaultSpec {
            target: FaultTarget::Leader,
            pid: None,
            ..faults[0].clone()
        };
        assert_eq!(sut.inject(4, &[leader]), vec![false]);
    }
}
