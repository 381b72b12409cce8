//! `ptswarm relay`: the process that carries every edge between the roles of a host with
//! `relay = true` and the other hosts (`ptswarm_transports::relay`). `ptswarm launch --host`
//! starts it; it exits when the host's roles are gone, or on Ctrl-C / SIGTERM.

use std::process::ExitCode;

use clap::Args;
use ptswarm_msgs::ServiceNames;
use ptswarm_transports::relay::Relay;

use crate::roles::{role_scenario, run_rate, wait_strategy, PeerArgs};
use crate::shutdown_flag;

/// Options of the relay process.
#[derive(Debug, Clone, Args)]
pub struct RelayArgs {
    /// Options every process of a run has (`--wait` and `--rate` only choose its scheduling).
    #[command(flatten)]
    pub peer: PeerArgs,
    /// The host it runs on: a `[[host]]` of the scenario with `relay = true`.
    #[arg(long)]
    pub host: String,
}

/// `ptswarm relay`.
pub fn relay(mut args: RelayArgs) -> ExitCode {
    let s = match role_scenario(&args.peer) {
        Ok(s) => s,
        Err(c) => return c,
    };
    let file = args.peer.topology.display().to_string();
    let Some(hosts) = &s.hosts else {
        esay!("error: --host {}: {file} has no [[host]] tables", args.host);
        return ExitCode::from(2);
    };
    let Some(h) = hosts.index(&args.host) else {
        esay!("error: --host {}: {file} has no such host", args.host);
        return ExitCode::from(2);
    };
    if !hosts.relayed(h) {
        esay!(
            "error: --host {}: {file} does not give host {0:?} a relay (relay = true)",
            args.host
        );
        return ExitCode::from(2);
    }
    let (rate_hz, wait) = match run_rate(&args.peer, &s)
        .and_then(|r| wait_strategy(&args.peer, &s, r).map(|w| (r, w)))
    {
        Ok(v) => v,
        Err(c) => return c,
    };
    let names = match ServiceNames::new(&args.peer.run_id) {
        Ok(n) => n,
        Err(e) => {
            esay!("error: --run-id {:?}: {e}", args.peer.run_id);
            return ExitCode::from(2);
        }
    };
    let spec = crate::multihost::relay_spec(&s, hosts, h, names);
    let stop = shutdown_flag();
    let mut relay = match Relay::open(&spec) {
        Ok(r) => r,
        Err(e) => {
            tracing::error!("relay of host {}: cannot open its ports: {e}", args.host);
            return ExitCode::FAILURE;
        }
    };
    let who = format!("ptswarm relay {}", args.host);
    // Lock-step: SCHED_OTHER whatever the roles run. A SCHED_FIFO relay woken for every
    // sample took the CPU from the followers it feeds: both hosts of a tree of 64 relayed, 158-160
    // ticks/s against 250-380 (docs/performance-log.md, "A relay per host").
    if rate_hz.is_none() {
        args.peer.rt.rt_priority = Some(0);
    }
    args.peer.rt.resolve_default(rate_hz, wait, &who);
    if let Err(c) = args.peer.rt.apply(&who) {
        return c;
    }
    let result = relay.run(&stop);
    if let Some(dir) = &args.peer.drops_dir {
        if let Err(e) = ptswarm_runtime::drops::write_process_drops(dir, "relay", &relay.drops()) {
            tracing::warn!("dropped-sample counts not written: {e}");
        }
    }
    match result {
        Ok(stats) => {
            say!(
                "relay {}: {} samples carried in, {} out",
                args.host,
                stats.inbound,
                stats.outbound
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            tracing::error!("relay of host {}: {e}", args.host);
            ExitCode::FAILURE
        }
    }
}
