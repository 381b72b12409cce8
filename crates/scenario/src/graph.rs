//! The communication graph (Assumption 1): in-neighbour lists, breadth-first depths and the
//! spanning-tree check, usable on a graph with vertices removed (faults).

use std::collections::VecDeque;

/// An in-neighbour of a follower: whose state it receives (`a_ij = 1` or `b_i = 1`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Neighbour {
    /// The virtual leader (`b_i = 1`).
    Leader,
    /// Follower `j` by vehicle index (`a_ij = 1`).
    Follower(usize),
}

/// Out-adjacency: `out[j]` = the followers that list follower `j`, in index order.
pub(crate) fn out_adjacency(followers: &[Vec<Neighbour>]) -> (Vec<usize>, Vec<Vec<usize>>) {
    let mut leader_out = Vec::new();
    let mut out = vec![Vec::new(); followers.len()];
    for (i, list) in followers.iter().enumerate() {
        for n in list {
            match *n {
                Neighbour::Leader => leader_out.push(i),
                Neighbour::Follower(j) if j < followers.len() => out[j].push(i),
                Neighbour::Follower(_) => {}
            }
        }
    }
    (leader_out, out)
}

/// Hops from the leader along the directed edges `j -> i` (follower `i` lists `j`), through
/// vertices with `alive[i]`; `None` for an unreachable or dead follower.
pub(crate) fn bfs_depths(followers: &[Vec<Neighbour>], alive: &[bool]) -> Vec<Option<usize>> {
    let is_alive = |i: usize| alive.get(i).copied().unwrap_or(true);
    let (leader_out, out) = out_adjacency(followers);
    let mut depth = vec![None; followers.len()];
    let mut queue = VecDeque::new();
    for i in leader_out {
        if is_alive(i) && depth[i].is_none() {
            depth[i] = Some(1);
            queue.push_back(i);
        }
    }
    while let Some(j) = queue.pop_front() {
        let next = depth[j].map(|d| d + 1);
        for &i in &out[j] {
            if is_alive(i) && depth[i].is_none() {
                depth[i] = next;
                queue.push_back(i);
            }
        }
    }
    depth
}

/// Which followers the leader's information still reaches: `result[i]` is `true` iff follower `i`
/// is alive and a directed path `leader -> ... -> i` runs through alive followers only.
///
/// `followers[i]` is follower `i`'s in-neighbour list. `alive[i] == false` removes follower `i`
/// (a crashed or hung vehicle); entries beyond `alive.len()` count as alive, so `&[]` checks the
/// intact graph. Neighbour indices out of range are ignored. The graph has a directed spanning
/// tree rooted at the leader (Assumption 1) iff every entry is `true`.
pub fn reachable_from_leader(followers: &[Vec<Neighbour>], alive: &[bool]) -> Vec<bool> {
    bfs_depths(followers, alive)
        .iter()
        .map(Option::is_some)
        .collect()
}

/// Eq. 22's bound on the position gain for a follower of in-degree `d`:
/// `k < (alpha - tau_max_eso) / (2 d vmax)`.
pub fn eq22_k_bound(gains: &ptswarm_control::params::PositionGains, in_degree: usize) -> f64 {
    (gains.alpha - gains.tau_max_eso) / (2.0 * in_degree.max(1) as f64 * gains.vmax)
}
