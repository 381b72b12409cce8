//! [`Hosts`]: the optional `[[host]]` tables and `host = "..."` keys of a swarm spread over
//! several machines.
//!
//! ```toml
//! [[host]]
//! name = "a"
//! listen = "tcp/10.77.0.1:7447"   # the roles of host a listen on 7447, 7448, ...
//! [[host]]
//! name = "b"
//! listen = "tcp/0.0.0.0:7447"
//! connect = "tcp/10.77.0.2:7447"  # how the other hosts reach b (default: listen)
//! relay = true                    # optional: one process carries every edge of b to the others
//!
//! [placement]                     # optional: default the first host
//! plant = "a"
//! leader = "a"
//!
//! [[follower]]
//! name = "F3"
//! host = "b"                      # optional: default the first host
//! ```
//!
//! Each role that has an edge to another host opens one Zenoh session, listening on its
//! host's base port plus its rank among the roles of that host ([`Hosts::roles_on`]: plant,
//! leader, then followers in file order), so host *h* needs TCP ports `base ..
//! base + roles_on(h).len()` open. Edges inside a host stay on iceoryx2. Without `[[host]]`
//! the whole run is on one host and no Zenoh session is opened at all.
//!
//! A host with `relay = true` runs one more process, its relay, which alone opens a Zenoh
//! session there (on the base port, the only one the host needs): it carries every edge
//! between the host's roles and the other hosts, and the roles of that host speak iceoryx2
//! only. See `ptswarm_transports::relay`.

use core::fmt;

/// A TCP endpoint `tcp/<address>:<port>`.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Endpoint {
    /// An IPv4 address, a bracketed IPv6 address or a DNS name.
    pub address: String,
    /// The port.
    pub port: u16,
}

impl Endpoint {
    /// Parses `tcp/<address>:<port>`.
    pub fn parse(text: &str) -> Result<Endpoint, String> {
        let rest = text.strip_prefix("tcp/").ok_or_else(|| {
            format!("{text:?}: expected tcp/<address>:<port> (Zenoh is built with TCP only)")
        })?;
        let (address, port) = rest
            .rsplit_once(':')
            .ok_or_else(|| format!("{text:?}: no port (expected tcp/<address>:<port>)"))?;
        let port: u16 = port
            .parse()
            .ok()
            .filter(|p| *p > 0)
            .ok_or_else(|| format!("{text:?}: the port must be 1 to 65535"))?;
        let ok = |c: char| c.is_ascii_alphanumeric() || ".-_:[]".contains(c);
        if address.is_empty() || !address.chars().all(ok) {
            return Err(format!("{text:?}: {address:?} is no address"));
        }
        Ok(Endpoint {
            address: address.to_owned(),
            port,
        })
    }

    /// The endpoint `offset` ports further (the offset fits: checked when the file is loaded).
    pub fn offset(&self, offset: usize) -> Endpoint {
        Endpoint {
            address: self.address.clone(),
            port: self.port + offset as u16,
        }
    }
}

impl fmt::Display for Endpoint {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "tcp/{}:{}", self.address, self.port)
    }
}

/// One `[[host]]`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct HostSpec {
    /// Its name (`--host NAME`).
    pub name: String,
    /// The base endpoint its roles listen on.
    pub listen: Endpoint,
    /// The base endpoint the other hosts connect to (default: `listen`).
    pub connect: Endpoint,
    /// One relay process carries the host's edges to the other hosts (`relay = true`).
    pub relay: bool,
}

/// A process of a run, by what it does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Placed {
    /// The plant.
    Plant,
    /// The virtual leader.
    Leader,
    /// Follower *i*.
    Follower(usize),
}

/// Where each process of a run runs.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Hosts {
    /// The hosts, in file order.
    pub hosts: Vec<HostSpec>,
    /// The plant's host.
    pub plant: usize,
    /// The leader's host.
    pub leader: usize,
    /// Each follower's host.
    pub followers: Vec<usize>,
}

impl Hosts {
    /// The index of the host `name`.
    pub fn index(&self, name: &str) -> Option<usize> {
        self.hosts.iter().position(|h| h.name == name)
    }

    /// The host of a process.
    pub fn host_of(&self, p: Placed) -> usize {
        match p {
            Placed::Plant => self.plant,
            Placed::Leader => self.leader,
            Placed::Follower(i) => self.followers[i],
        }
    }

    /// Every process of the run: plant, leader, followers.
    pub fn all(&self) -> Vec<Placed> {
        let mut all = vec![Placed::Plant, Placed::Leader];
        all.extend((0..self.followers.len()).map(Placed::Follower));
        all
    }

    /// The processes of host `h`, in port order.
    pub fn roles_on(&self, h: usize) -> Vec<Placed> {
        self.all()
            .into_iter()
            .filter(|p| self.host_of(*p) == h)
            .collect()
    }

    /// The TCP ports host `h` needs from its base: one per role, or one for its relay.
    pub fn ports_of(&self, h: usize) -> usize {
        if self.hosts[h].relay {
            1
        } else {
            self.roles_on(h).len().max(1)
        }
    }

    /// True when host `h` runs a relay.
    pub fn relayed(&self, h: usize) -> bool {
        self.hosts[h].relay
    }

    /// The endpoint the relay of host `h` listens on (its base).
    pub fn relay_listen(&self, h: usize) -> Endpoint {
        self.hosts[h].listen.clone()
    }

    /// The endpoint the other hosts reach the relay of host `h` at.
    pub fn relay_connect(&self, h: usize) -> Endpoint {
        self.hosts[h].connect.clone()
    }

    /// The endpoint process `p` listens on.
    pub fn listen_endpoint(&self, p: Placed) -> Endpoint {
        let h = self.host_of(p);
        let rank = self.rank(p);
        self.hosts[h].listen.offset(rank)
    }

    /// The endpoint the other hosts reach process `p` at.
    pub fn connect_endpoint(&self, p: Placed) -> Endpoint {
        let h = self.host_of(p);
        self.hosts[h].connect.offset(self.rank(p))
    }

    fn rank(&self, p: Placed) -> usize {
        self.roles_on(self.host_of(p))
            .iter()
            .position(|q| *q == p)
            .expect("a process is on its own host")
    }

    /// True when some edge of the run crosses hosts.
    pub fn is_split(&self) -> bool {
        let h = self.plant;
        self.leader != h || self.followers.iter().any(|f| *f != h)
    }
}
