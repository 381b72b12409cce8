//! End-to-end tests of ptswarm: real `ptswarm` processes over real iceoryx2 shared memory.
//! Every test that starts processes takes the [`support::serial`] lock (a swarm is N+2
//! processes on a 2-core machine), uses its own run id and output directory, and cleans up.

mod support;

/// Chaos soak: a minute of random follower kills, restarts and hangs, told one for one.
mod chaos;
/// Bad scenario files: `check` and `launch` exit 2 naming file, line and field; nothing starts.
mod check;
/// Fault injection: killed and hung followers, leader and plant; Ctrl-C; rejoin.
mod faults;
/// Foxglove: trace.mcap of sim and launch runs, `export --mcap`, `monitor --foxglove`.
mod foxglove;
/// Generated scenarios: every graph kind keeps its followers more than 0.5 m apart.
mod generated;
/// Several hosts: `--transport zenoh`, and the paper scenario over two test hosts (namespaces).
mod multihost;
/// Networked control: delay, jitter and loss, bit-identical across modes and transports; sweeps.
mod network;
/// Foundation: the paper scenario in one process meets the paper's claims; printed readings fail.
mod paper;
/// Reports: figures, report.md, CSV round trip, latency plots.
mod report;
/// A rogue publisher on a running swarm's services: dropped, counted, reported; no corruption.
mod rogue;
/// Multi-process swarm: launch is bit-identical to sim, shuts down cleanly, leaves nothing behind.
mod swarm;
