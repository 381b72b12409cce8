use proptest::prelude::*;
use ptswarm_scenario::{reachable_from_leader, Neighbour, Scenario};

use Neighbour::{Follower as F, Leader};

/// Independent reachability: Warshall's transitive closure on the adjacency matrix with the
/// leader as vertex 0 (written differently from the crate's breadth-first search on purpose).
fn closure_reachable(followers: &[Vec<Neighbour>], alive: &[bool]) -> Vec<bool> {
    let n = followers.len() + 1;
    let live = |v: usize| v == 0 || alive.get(v - 1).copied().unwrap_or(true);
    let mut reach = vec![vec![false; n]; n];
    for (i, list) in followers.iter().enumerate() {
        for nb in list {
            let from = match *nb {
                Leader => 0,
                F(j) if j < followers.len() => j + 1,
                F(_) => continue,
            };
            if live(from) && live(i + 1) {
                reach[from][i + 1] = true;
            }
        }
    }
    for k in 0..n {
        let row_k = reach[k].clone();
        for row in reach.iter_mut() {
            if row[k] {
                for (x, &r) in row.iter_mut().zip(&row_k) {
                    *x |= r;
                }
            }
        }
    }
    (1..n).map(|v| reach[0][v]).collect()
}

#[test]
fn reachable_from_leader_on_paper_graph_works() {
    let sut = vec![vec![Leader], vec![Leader], vec![F(0)], vec![F(1)]];
    assert_eq!(reachable_from_leader(&sut, &[]), [true; 4]);
    // F1 crashes: F3 loses the leader, the F2 branch keeps it.
    assert_eq!(
        reachable_from_leader(&sut, &[false, true, true, true]),
        [false, true, false, true]
    );
}

#[test]
fn reachable_from_leader_through_cycle_works() {
    // F3 <-> F4 cycle hanging off F1 (cycle-4.toml): dropping F1 cuts both.
    let sut = vec![
        vec![Leader],
        vec![Leader],
        vec![F(0), F(3)],
        vec![F(1), F(2)],
    ];
    assert_eq!(reachable_from_leader(&sut, &[]), [true; 4]);
    assert_eq!(
        reachable_from_leader(&sut, &[false, true, true, true]),
        [false, true, true, true]
    );
    assert_eq!(
        reachable_from_leader(&sut, &[false, false, true, true]),
        [false; 4]
    );
    // A cycle with no edge from the leader is unreachable.
    let island = vec![vec![Leader], vec![F(2)], vec![F(1)]];
    assert_eq!(reachable_from_leader(&island, &[]), [true, false, false]);
}

fn arb_graph() -> impl Strategy<Value = (Vec<Vec<Neighbour>>, Vec<bool>)> {
    (1usize..12).prop_flat_map(|n| {
        let nb = prop_oneof![1 => Just(Leader), 4 => (0..n).prop_map(F)];
        (
            proptest::collection::vec(proptest::collection::vec(nb, 0..4), n),
            proptest::collection::vec(proptest::bool::weighted(0.85), n),
        )
    })
}

/// A scenario text for `graph` (self-loops and duplicates removed, empty lists given the
/// leader-free first other follower), on the fixed-time protocol so that Eq. 22 is not checked.
fn scenario_text(graph: &[Vec<Neighbour>]) -> (String, Vec<Vec<Neighbour>>) {
    let n = graph.len();
    let mut cleaned = Vec::new();
    let mut s =
        String::from("[scenario]\nname = \"g\"\nprotocol = \"fixed-time\"\nduration = 1.0\n");
    for (i, list) in graph.iter().enumerate() {
        let mut l: Vec<Neighbour> = Vec::new();
        for &nb in list {
            if nb != F(i) && !l.contains(&nb) {
                l.push(nb);
            }
        }
        if l.is_empty() {
            l.push(if n > 1 { F((i + 1) % n) } else { Leader });
        }
        let names: Vec<String> = l
            .iter()
            .map(|nb| match nb {
                Leader => "\"leader\"".to_string(),
                F(j) => format!("\"F{j}\""),
            })
            .collect();
        s += &format!(
            "\n[[follower]]\nname = \"F{i}\"\np0 = [{i}.0, 0.0, 0.0]\ndelta0 = [{i}.0, 3.0, 2.0]\n\
             delta_inf = [{i}.0, 1.0, 0.5]\nneighbours = [{}]\n",
            names.join(", ")
        );
        cleaned.push(l);
    }
    (s, cleaned)
}

proptest! {
    #[test]
    fn reachable_from_leader_matches_closure_works((graph, alive) in arb_graph()) {
        prop_assert_eq!(reachable_from_leader(&graph, &alive), closure_reachable(&graph, &alive));
        prop_assert_eq!(reachable_from_leader(&graph, &[]), closure_reachable(&graph, &[]));
    }

    #[test]
    fn scenario_spanning_tree_verdict_matches_closure_works((graph, _) in arb_graph()) {
        let (text, cleaned) = scenario_text(&graph);
        let reach = closure_reachable(&cleaned, &[]);
        let verdict = Scenario::from_toml_str(&text, "g.toml".as_ref());
        if reach.iter().all(|&r| r) {
            let sut = verdict.map_err(|e| TestCaseError::fail(e.to_string()))?;
            prop_assert!(sut.depths().iter().all(Option::is_some));
            prop_assert_eq!(sut.neighbour_lists(), cleaned);
        } else {
            let msg = verdict.err().map(|e| e.to_string()).unwrap_or_default();
            prop_assert!(msg.contains("no directed spanning tree"), "{}", msg);
            let unreachable: Vec<String> =
                (0..reach.len()).filter(|&i| !reach[i]).map(|i| format!("F{i}")).collect();
            let expected = format!("reaches {}", unreachable.join(", "));
            prop_assert!(msg.contains(&expected), "{}", msg);
        }
    }

    #[test]
    fn depths_are_shortest_hops_works((graph, _) in arb_graph()) {
        let (text, cleaned) = scenario_text(&graph);
        if let Ok(sut) = Scenario::from_toml_str(&text, "g.toml".as_ref()) {
            // Bellman-Ford relaxation: depth(i) = 1 + min over in-neighbours.
            let n = cleaned.len();
            let mut d = vec![usize::MAX; n];
            for _ in 0..n {
                for i in 0..n {
                    for nb in &cleaned[i] {
                        let via = match *nb { Leader => 0, F(j) => d[j] };
                        if via != usize::MAX { d[i] = d[i].min(via + 1); }
                    }
                }
            }
            let expected: Vec<Option<usize>> = d.into_iter().map(Some).collect();
            prop_assert_eq!(sut.depths(), expected);
        }
    }
}
