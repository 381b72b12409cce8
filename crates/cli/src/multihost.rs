//! What `ptswarm launch` hands each child about the network: the Zenoh endpoints of
//! `--transport zenoh` on one host, or the host placement of `--host NAME`.
//!
//! Zenoh peers do not relay (1.9+), so the processes that exchange messages over Zenoh form a
//! clique of direct TCP links: each process listens on its own endpoint and connects to the
//! endpoints of its Zenoh partners that come before it in the order plant, leader, followers
//! (the later one dials; Zenoh retries until the partner is up, and again after a link is
//! lost). A process's partners are the processes it has an edge with: the plant with everyone,
//! the leader with its out-neighbours, a follower with its in- and out-neighbours.

use std::collections::BTreeSet;

use ptswarm_scenario::{Hosts, Neighbour, Placed, Scenario};
use ptswarm_transport_zenoh as zenoh;
use ptswarm_transports::routed::REMOTE_ENV;

/// Environment variables of one child process.
pub type Env = Vec<(&'static str, String)>;

/// The processes `p` exchanges messages with.
pub fn partners(scenario: &Scenario, p: Placed) -> BTreeSet<Placed> {
    let n = scenario.followers.len();
    match p {
        Placed::Plant => {
            let mut all: BTreeSet<Placed> = (0..n).map(Placed::Follower).collect();
            all.insert(Placed::Leader);
            all
        }
        Placed::Leader => {
            let mut s: BTreeSet<Placed> = scenario
                .leader_out_neighbours()
                .into_iter()
                .map(Placed::Follower)
                .collect();
            s.insert(Placed::Plant);
            s
        }
        Placed::Follower(i) => {
            let mut s: BTreeSet<Placed> = scenario.followers[i]
                .neighbours
                .iter()
                .map(|nb| match nb {
                    Neighbour::Leader => Placed::Leader,
                    Neighbour::Follower(j) => Placed::Follower(*j),
                })
                .collect();
            s.extend(scenario.out_neighbours(i).into_iter().map(Placed::Follower));
            s.insert(Placed::Plant);
            s
        }
    }
}

/// The role path of a process (`plant`, `leader`, `uav/<i>`): what the transport names it.
pub fn role_path(p: Placed) -> String {
    match p {
        Placed::Plant => "plant".into(),
        Placed::Leader => "leader".into(),
        Placed::Follower(i) => format!("uav/{i}"),
    }
}

/// The launcher's name of a process (`plant`, `leader`, the follower's name).
pub fn process_name(scenario: &Scenario, p: Placed) -> String {
    match p {
        Placed::Plant => "plant".into(),
        Placed::Leader => "leader".into(),
        Placed::Follower(i) => scenario.followers[i].name.clone(),
    }
}

/// Every process of the scenario.
pub fn all(scenario: &Scenario) -> Vec<Placed> {
    let mut all = vec![Placed::Plant, Placed::Leader];
    all.extend((0..scenario.followers.len()).map(Placed::Follower));
    all
}

/// The environment of each process of `--transport zenoh` on one host: a free port on
/// `127.0.0.1` each, connections to earlier partners, links with a lease of `lease_ms`.
pub fn single_host_env(scenario: &Scenario, lease_ms: u64) -> std::io::Result<Vec<(Placed, Env)>> {
    let everyone = all(scenario);
    let mut ports = Vec::new();
    // Hold every listener until all ports are chosen, so that no two processes get the same.
    let mut held = Vec::new();
    for _ in &everyone {
        let l = std::net::TcpListener::bind(("127.0.0.1", 0))?;
        ports.push(l.local_addr()?.port());
        held.push(l);
    }
    drop(held);
    let endpoint = |p: Placed| {
        let k = everyone
            .iter()
            .position(|q| *q == p)
            .expect("known process");
        format!("tcp/127.0.0.1:{}", ports[k])
    };
    Ok(everyone
        .iter()
        .map(|&p| {
            let plan = zenoh::Plan {
                host: "local".into(),
                listen: vec![endpoint(p)],
                connect: partners(scenario, p)
                    .into_iter()
                    .filter(|q| *q < p)
                    .map(endpoint)
                    .collect(),
                lease_ms,
            };
            (p, plan.to_env())
        })
        .collect())
}

/// The environment of process `p` on its host in a multi-host run: its host name, the roles
/// on other hosts (routed over Zenoh) and, when it has a partner there, its Zenoh endpoints
/// and links with a lease of `lease_ms`.
pub fn routed_env(scenario: &Scenario, hosts: &Hosts, p: Placed, lease_ms: u64) -> Env {
    let h = hosts.host_of(p);
    let remote: Vec<Placed> = all(scenario)
        .into_iter()
        .filter(|q| hosts.host_of(*q) != h)
        .collect();
    let plan = zenoh::Plan {
        host: hosts.hosts[h].name.clone(),
        listen: vec![hosts.listen_endpoint(p).to_string()],
        connect: partners(scenario, p)
            .into_iter()
            .filter(|q| hosts.host_of(*q) != h && *q < p)
            .map(|q| hosts.connect_endpoint(q).to_string())
            .collect(),
        lease_ms,
    };
    let mut env = plan.to_env();
    env.push((
        REMOTE_ENV,
        remote
            .into_iter()
            .map(role_path)
            .collect::<Vec<_>>()
            .join(","),
    ));
    env
}
