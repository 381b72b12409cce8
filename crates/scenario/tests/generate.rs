use ptswarm_scenario::{eq22_k_bound, generate, GraphKind, Neighbour, Scenario};

fn load(kind: GraphKind, n: usize, seed: u64) -> Scenario {
    let text = generate(kind, n, seed);
    Scenario::from_toml_str(&text, format!("{kind}-{n}-{seed}.toml").as_ref())
        .unwrap_or_else(|e| panic!("generate({kind}, {n}, {seed}) does not load: {e}\n{text}"))
}

#[test]
fn generate_every_kind_and_size_loads_works() {
    for kind in GraphKind::ALL {
        for n in 1..=70 {
            for seed in [0, 1, 7, 0xDEAD_BEEF] {
                if kind != GraphKind::Random && seed > 1 {
                    continue;
                }
                let sut = load(kind, n, seed);
                assert_eq!(sut.followers.len(), n);
                assert_eq!(sut.duration, 10.0);
                for (i, f) in sut.followers.iter().enumerate() {
                    let bound = eq22_k_bound(&f.position, sut.in_degree(i));
                    assert!(f.position.k < bound && f.position.k >= 0.85 * bound.min(0.35 / 0.9));
                }
            }
        }
    }
}

#[test]
fn generate_shapes_works() {
    let chain = load(GraphKind::Chain, 5, 0);
    assert_eq!(chain.depths(), (1..=5).map(Some).collect::<Vec<_>>());
    let ring = load(GraphKind::Ring, 5, 0);
    assert_eq!(
        ring.followers[0].neighbours,
        [Neighbour::Leader, Neighbour::Follower(4)]
    );
    assert_eq!(ring.in_degree(0), 2);
    assert!(ring.followers[0].position.k < 0.179);
    let star = load(GraphKind::Star, 9, 0);
    assert_eq!(star.leader_out_neighbours(), (0..9).collect::<Vec<_>>());
    let tree = load(GraphKind::Tree, 7, 0);
    assert_eq!(tree.depths(), [1, 2, 2, 3, 3, 3, 3].map(Some));
    assert_eq!(tree.out_neighbours(0), [1, 2]);
    // Four followers on the paper's quadrants.
    let signs: Vec<[bool; 2]> = chain
        .followers
        .iter()
        .take(4)
        .map(|f| [f.delta_inf[0] > 0.0, f.delta_inf[1] > 0.0])
        .collect();
    assert_eq!(
        signs,
        [[true, true], [false, true], [false, false], [true, false]]
    );
}

#[test]
fn generate_random_has_extra_edges_and_cycles_works() {
    let sut = load(GraphKind::Random, 40, 3);
    let edges: usize = (0..40).map(|i| sut.in_degree(i)).sum();
    assert!(edges > 45, "{edges} edges: no extra edges were drawn");
    // Some edge points from a later follower to an earlier one (a spanning tree alone never does).
    let back = sut.followers.iter().enumerate().any(|(i, f)| {
        f.neighbours
            .iter()
            .any(|n| matches!(n, Neighbour::Follower(j) if *j > i))
    });
    assert!(back);
}

#[test]
fn generate_is_deterministic_works() {
    assert_eq!(
        generate(GraphKind::Random, 20, 5),
        generate(GraphKind::Random, 20, 5)
    );
    assert_ne!(
        generate(GraphKind::Random, 20, 5),
        generate(GraphKind::Random, 20, 6)
    );
}

#[test]
fn generate_degenerate_sizes_are_refused_not_panics_works() {
    let msg = Scenario::from_toml_str(&generate(GraphKind::Chain, 0, 0), "g.toml".as_ref())
        .unwrap_err()
        .to_string();
    assert!(msg.contains("at least one [[follower]]"), "{msg}");
}

#[test]
fn graph_kind_parses_works() {
    for kind in GraphKind::ALL {
        assert_eq!(kind.as_str().parse::<GraphKind>(), Ok(kind));
    }
    assert!("mesh"
        .parse::<GraphKind>()
        .unwrap_err()
        .contains("unknown graph kind"));
}
