//! Node liveness, stale-resource cleanup and what a run left behind.
//!
//! iceoryx2 keeps a monitoring token per node whose file lock the kernel releases when the
//! process dies, however it dies: `Node::list` reports such a node `Dead` until some process
//! removes its stale resources. Every process that creates a node or opens a service does that
//! cleanup for all dead nodes of the host (iceoryx2's default configuration), so a dead peer may
//! vanish from the list before its watcher looks: the plant's `dead_peers` therefore also reports peers it
//! saw alive earlier that are now absent.

use std::collections::{BTreeMap, BTreeSet};
use std::time::Duration;

use iceoryx2::config::Config;
use iceoryx2::node::{DeadNodeView, Node, NodeState, NodeView};
use iceoryx2::prelude::CallbackProgression;
use iceoryx2::service::{ipc, Service};
use ptswarm_msgs::{Role, ServiceNames};

use crate::TransportError;

/// How long a cleanup waits for another process that is cleaning up the same dead node.
const CLEANUP_TIMEOUT: Duration = Duration::from_millis(200);

/// A node of the host as [`Node::list`] reported it.
struct Listed {
    id: u128,
    name: Option<String>,
    alive: bool,
    dead: Option<DeadNodeView<ipc::Service>>,
}

fn list_nodes() -> Result<Vec<Listed>, TransportError> {
    let mut nodes = Vec::new();
    Node::<ipc::Service>::list(Config::global_config(), |state| {
        let name_of = |details: &Option<iceoryx2::node::NodeDetails>| {
            details.as_ref().map(|d| d.name().as_str().to_owned())
        };
        match state {
            NodeState::Alive(view) => nodes.push(Listed {
                id: view.id().value(),
                name: name_of(view.details()),
                alive: true,
                dead: None,
            }),
            NodeState::Dead(view) => nodes.push(Listed {
                id: view.id().value(),
                name: name_of(view.details()),
                alive: false,
                dead: Some(view),
            }),
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => {}
        }
        CallbackProgression::Continue
    })
    .map_err(|e| TransportError::List(format!("{e:?}")))?;
    Ok(nodes)
}

fn remove_stale(view: DeadNodeView<ipc::Service>) -> bool {
    view.blocking_remove_stale_resources(CLEANUP_TIMEOUT)
        .is_ok()
}

/// Removes the stale resources of every dead iceoryx2 node on the host (of any run, or of no
/// ptswarm run at all) and returns how many were cleaned up. Call it when a run starts.
pub fn cleanup_stale_nodes() -> usize {
    match list_nodes() {
        Ok(nodes) => nodes
            .into_iter()
            .filter_map(|n| n.dead)
            .map(remove_stale)
            .filter(|cleaned| *cleaned)
            .count(),
        Err(_) => 0,
    }
}

/// The iceoryx2 nodes (any state) and services whose names start with `ptswarm/<run-id>/`:
/// what the run `run_id` still holds. Both are empty once every endpoint of the run has been
/// dropped (or its process died and was cleaned up).
pub fn run_resources(run_id: &str) -> Result<(Vec<String>, Vec<String>), TransportError> {
    let prefix = ServiceNames::new(run_id)?.prefix();
    let nodes = list_nodes()?
        .into_iter()
        .filter_map(|n| n.name)
        .filter(|name| name.starts_with(&prefix))
        .collect();
    let mut services = BTreeSet::new();
    ipc::Service::list(Config::global_config(), |details| {
        let name = details.static_details.name().as_str();
        if name.starts_with(&prefix) {
            services.insert(name.to_owned());
        }
        CallbackProgression::Continue
    })
    .map_err(|e| TransportError::List(format!("{e:?}")))?;
    Ok((nodes, services.into_iter().collect()))
}

/// True when an alive node named `name` exists.
pub(crate) fn node_alive(name: &str) -> bool {
    list_nodes()
        .map(|nodes| {
            nodes
                .iter()
                .any(|n| n.alive && n.name.as_deref() == Some(name))
        })
        .unwrap_or(false)
}

/// Watches the followers and the leader of one run for peers that die. Other nodes of the run
/// (tools, monitors, benchmarks) may come and go without being reported.
pub(crate) struct PeerWatch {
    names: ServiceNames,
    prefix: String,
    own_id: u128,
    /// Peers seen alive and not yet reported lost, by node id.
    seen: BTreeMap<u128, String>,
    /// Dead peers already reported (their cleanup may still be pending elsewhere).
    reported: BTreeSet<u128>,
}

impl PeerWatch {
    pub(crate) fn new(names: ServiceNames, own_id: u128) -> Self {
        Self {
            prefix: names.prefix(),
            names,
            own_id,
            seen: BTreeMap::new(),
            reported: BTreeSet::new(),
        }
    }

    /// Names of peers that died (and are cleaned up here) or vanished since the last call.
    pub(crate) fn poll(&mut self) -> Vec<String> {
        let Ok(nodes) = list_nodes() else {
            return Vec::new();
        };
        let mut lost = Vec::new();
        let mut present = BTreeSet::new();
        for node in nodes {
            let Some(name) = node.name else { continue };
            if node.id == self.own_id || !name.starts_with(&self.prefix) {
                continue;
            }
            if !matches!(
                self.names.role_of_node(&name),
                Some(Role::Follower(_) | Role::Leader)
            ) {
                continue;
            }
            present.insert(node.id);
            if node.alive {
                self.seen.entry(node.id).or_insert(name);
            } else if let Some(view) = node.dead {
                self.seen.remove(&node.id);
                remove_stale(view);
                if self.reported.insert(node.id) {
                    lost.push(name);
                }
            }
        }
        let vanished: Vec<u128> = self
            .seen
            .keys()
            .filter(|id| !present.contains(id))
            .copied()
            .collect();
        for id in vanished {
            if let Some(name) = self.seen.remove(&id) {
                lost.push(name);
            }
        }
        lost.sort();
        lost.dedup();
        lost
    }
}
