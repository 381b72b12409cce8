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

use ptswarm_msgs::{Role, ServiceNames};
use ptswarm_scenario::{Hosts, Neighbour, Placed, Scenario};
use ptswarm_transport::backend::Channel;
use ptswarm_transport::Swarm;
use ptswarm_transport_zenoh as zenoh;
use ptswarm_transports::relay::RelaySpec;
use ptswarm_transports::routed::{RELAYED_ENV, REMOTE_ENV};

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
                batch: false,
            };
            (p, plan.to_env())
        })
        .collect())
}

/// The environment of process `p` on its host in a multi-host run: its host name, the roles
/// on other hosts (routed over Zenoh) and, when it has a partner there, its Zenoh endpoints
/// and links with a lease of `lease_ms`.
///
/// On a host with a relay, a process gets its host name and no remote role: the relay is the
/// other hosts' roles to it. A process of a host without one dials the partners on other hosts
/// that come before it, unless their host has a relay (the relay dials it).
pub fn routed_env(scenario: &Scenario, hosts: &Hosts, p: Placed, lease_ms: u64) -> Env {
    let h = hosts.host_of(p);
    let remote: Vec<Placed> = all(scenario)
        .into_iter()
        .filter(|q| hosts.host_of(*q) != h)
        .collect();
    let listed = |roles: Vec<Placed>| {
        roles
            .into_iter()
            .map(role_path)
            .collect::<Vec<_>>()
            .join(",")
    };
    if hosts.relayed(h) {
        return vec![
            (zenoh::HOST_ENV, hosts.hosts[h].name.clone()),
            (REMOTE_ENV, String::new()),
            (RELAYED_ENV, listed(remote)),
        ];
    }
    let plan = zenoh::Plan {
        host: hosts.hosts[h].name.clone(),
        listen: vec![hosts.listen_endpoint(p).to_string()],
        connect: partners(scenario, p)
            .into_iter()
            .filter(|q| {
                let g = hosts.host_of(*q);
                g != h && !hosts.relayed(g) && *q < p
            })
            .map(|q| hosts.connect_endpoint(q).to_string())
            .collect(),
        lease_ms,
        // A relay carries a whole host's samples on this process's link to it.
        batch: partners(scenario, p)
            .into_iter()
            .any(|q| hosts.host_of(q) != h && hosts.relayed(hosts.host_of(q))),
    };
    let mut env = plan.to_env();
    env.push((REMOTE_ENV, listed(remote)));
    env
}

/// The environment of the relay of host `h`: it listens on the host's base endpoint and dials
/// every partner of the host's roles on other hosts (a host with a relay: that relay, if its
/// host comes first in the file; the later relay dials), with links of lease `lease_ms`.
pub fn relay_env(scenario: &Scenario, hosts: &Hosts, h: usize, lease_ms: u64) -> Env {
    let mut connect: BTreeSet<String> = BTreeSet::new();
    for p in hosts.roles_on(h) {
        for q in partners(scenario, p) {
            let g = hosts.host_of(q);
            if g == h {
                continue;
            }
            if !hosts.relayed(g) {
                connect.insert(hosts.connect_endpoint(q).to_string());
            } else if g < h {
                connect.insert(hosts.relay_connect(g).to_string());
            }
        }
    }
    zenoh::Plan {
        host: hosts.hosts[h].name.clone(),
        listen: vec![hosts.relay_listen(h).to_string()],
        connect: connect.into_iter().collect(),
        lease_ms,
        batch: true,
    }
    .to_env()
}

/// The role a process holds in the transport.
pub fn role_of(p: Placed) -> Role {
    match p {
        Placed::Plant => Role::Plant,
        Placed::Leader => Role::Leader,
        Placed::Follower(i) => Role::Follower(i),
    }
}

/// What a relay carries: every channel of the run between roles, with its readers (the
/// telemetry, read by tools of the plant's host, is not among them).
pub fn relay_spec(scenario: &Scenario, hosts: &Hosts, h: usize, names: ServiceNames) -> RelaySpec {
    let n = scenario.followers.len();
    let followers = |v: Vec<usize>| v.into_iter().map(Role::Follower).collect::<Vec<_>>();
    let mut channels = vec![
        (Channel::Clock, vec![Role::Leader]),
        (
            Channel::Share(None),
            followers(scenario.leader_out_neighbours()),
        ),
    ];
    for i in 0..n {
        channels.push((Channel::State(i), vec![Role::Follower(i)]));
        channels.push((Channel::Cmd(i), vec![Role::Plant]));
        channels.push((
            Channel::Share(Some(i)),
            followers(scenario.out_neighbours(i)),
        ));
    }
    RelaySpec {
        names,
        swarm: Swarm::new(n, scenario.share_readers()),
        local: hosts.roles_on(h).into_iter().map(role_of).collect(),
        channels,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The paper scenario over two hosts (F3, F4 on b), with `relay = true` on `relayed`.
    fn paper(relayed: &[&str]) -> (Scenario, Hosts) {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../topologies/paper-two-hosts.toml"
        );
        let mut text = std::fs::read_to_string(path).unwrap();
        for (host, address) in [("a", "10.77.0.1"), ("b", "10.77.0.2")] {
            if relayed.contains(&host) {
                let table = format!("name = \"{host}\"\nlisten = \"tcp/{address}:7447\"\n");
                text = text.replace(&table, &format!("{table}relay = true\n"));
            }
        }
        let s = Scenario::from_toml_str(&text, std::path::Path::new(path)).unwrap();
        let h = s.hosts.clone().unwrap();
        (s, h)
    }

    fn get<'a>(env: &'a Env, key: &str) -> Option<&'a str> {
        env.iter().find(|(k, _)| *k == key).map(|(_, v)| v.as_str())
    }

    #[test]
    fn relayed_host_roles_get_no_zenoh_and_know_the_relayed_roles_works() {
        let (s, h) = paper(&["b"]);
        let f3 = routed_env(&s, &h, Placed::Follower(2), 100);
        assert_eq!(get(&f3, REMOTE_ENV), Some(""));
        assert_eq!(get(&f3, RELAYED_ENV), Some("plant,leader,uav/0,uav/1"));
        assert_eq!(get(&f3, zenoh::LISTEN_ENV), None);
        // Host a's plant no longer dials F3 and F4: b's relay dials it.
        let plant = routed_env(&s, &h, Placed::Plant, 100);
        assert_eq!(get(&plant, zenoh::LISTEN_ENV), Some("tcp/10.77.0.1:7447"));
        assert_eq!(get(&plant, zenoh::CONNECT_ENV), Some(""));
        assert_eq!(get(&plant, REMOTE_ENV), Some("uav/2,uav/3"));
        // Its link to that relay carries host b's samples: batched.
        assert_eq!(get(&plant, zenoh::BATCH_ENV), Some("1"));
        let (s1, h1) = paper(&[]);
        let direct = routed_env(&s1, &h1, Placed::Plant, 100);
        assert_eq!(get(&direct, zenoh::BATCH_ENV), Some("0"));
        // F1 (host a) had F3 as its out-neighbour: it is dialled too.
        let f1 = routed_env(&s, &h, Placed::Follower(0), 100);
        assert_eq!(get(&f1, zenoh::CONNECT_ENV), Some(""));
    }

    #[test]
    fn relay_dials_the_partners_of_its_roles_works() {
        // b relayed, a not: b's relay dials a's processes with a partner on b (plant, leader
        // has none there, F1 -> F3, F2 -> F4) on their own ports.
        let (s, h) = paper(&["b"]);
        let relay = relay_env(&s, &h, 1, 250);
        assert_eq!(get(&relay, zenoh::LISTEN_ENV), Some("tcp/10.77.0.2:7447"));
        assert_eq!(
            get(&relay, zenoh::CONNECT_ENV),
            Some("tcp/10.77.0.1:7447,tcp/10.77.0.1:7449,tcp/10.77.0.1:7450")
        );
        assert_eq!(get(&relay, zenoh::LEASE_ENV), Some("250"));
        assert_eq!(get(&relay, zenoh::BATCH_ENV), Some("1"));
        // Both relayed: b's relay dials a's relay, and a's dials nothing (it comes first).
        let (s, h) = paper(&["a", "b"]);
        assert_eq!(
            get(&relay_env(&s, &h, 1, 100), zenoh::CONNECT_ENV),
            Some("tcp/10.77.0.1:7447")
        );
        assert_eq!(
            get(&relay_env(&s, &h, 0, 100), zenoh::CONNECT_ENV),
            Some("")
        );
    }

    #[test]
    fn relay_spec_lists_every_channel_with_its_readers_works() {
        let (s, h) = paper(&["b"]);
        let spec = relay_spec(&s, &h, 1, ServiceNames::new("r1").unwrap());
        assert_eq!(
            spec.local,
            BTreeSet::from([Role::Follower(2), Role::Follower(3)])
        );
        let readers = |c: Channel| {
            spec.channels
                .iter()
                .find(|(ch, _)| *ch == c)
                .map(|(_, r)| r.clone())
                .unwrap()
        };
        assert_eq!(readers(Channel::State(2)), [Role::Follower(2)]);
        assert_eq!(readers(Channel::Cmd(3)), [Role::Plant]);
        assert_eq!(readers(Channel::Share(Some(0))), [Role::Follower(2)]);
        assert_eq!(
            readers(Channel::Share(None)),
            [Role::Follower(0), Role::Follower(1)]
        );
        assert_eq!(readers(Channel::Clock), [Role::Leader]);
        // 4 states, 4 commands, 4 shares, the leader's share, the clock.
        assert_eq!(spec.channels.len(), 14);
    }
}
