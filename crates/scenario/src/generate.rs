//! Scenario generator: valid scenario files of any size for chain, ring, star, tree and random
//! graphs, with the paper's leader and gains, collision-free formation slots and a per-follower
//! `k` derived from Eq. 22.
//!
//! ```
//! use ptswarm_scenario::{generate, GraphKind, Scenario};
//!
//! let text = generate(GraphKind::Ring, 6, 1);
//! let sut = Scenario::from_toml_str(&text, "ring-6.toml".as_ref()).unwrap();
//! assert_eq!(sut.in_degree(0), 2); // leader and F6
//! ```

use std::fmt::{self, Write as _};
use std::str::FromStr;

use ptswarm_control::params::PositionGains;

use crate::graph::{eq22_k_bound, Neighbour};

/// Shape of a generated communication graph.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum GraphKind {
    /// `leader -> F1 -> F2 -> ... -> Fn`: every follower has in-degree 1, depth = index.
    Chain,
    /// The chain plus `Fn -> F1`: a directed cycle through all followers (F1 has in-degree 2).
    Ring,
    /// `leader -> Fi` for every follower: depth 1 everywhere.
    Star,
    /// A binary tree rooted at `leader -> F1`: `F(i)` listens to `F(i/2)` (1-based).
    Tree,
    /// A random spanning tree (each follower listens to the leader or an earlier follower) plus
    /// random extra edges, which may close cycles; drawn from the seed.
    Random,
}

impl GraphKind {
    /// Every kind, in declaration order.
    pub const ALL: [GraphKind; 5] = [
        GraphKind::Chain,
        GraphKind::Ring,
        GraphKind::Star,
        GraphKind::Tree,
        GraphKind::Random,
    ];

    /// The name used on the command line and in generated scenario names.
    pub fn as_str(self) -> &'static str {
        match self {
            GraphKind::Chain => "chain",
            GraphKind::Ring => "ring",
            GraphKind::Star => "star",
            GraphKind::Tree => "tree",
            GraphKind::Random => "random",
        }
    }
}

impl fmt::Display for GraphKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for GraphKind {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        GraphKind::ALL
            .into_iter()
            .find(|k| k.as_str() == s)
            .ok_or_else(|| {
                format!("unknown graph kind {s:?} (expected chain, ring, star, tree or random)")
            })
    }
}

/// splitmix64 (Steele, Lea, Flood 2014): tiny, seedable, good enough for test graphs.
struct SplitMix64(u64);

impl SplitMix64 {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in 0..n (n > 0).
    fn below(&mut self, n: usize) -> usize {
        (self.unit() * n as f64) as usize % n.max(1)
    }
}

/// Spacing of the formation-slot lattice (m): well above the 0.5 m collision limit.
const SLOT_SPACING: f64 = 2.0;
/// delta0 is this much higher than delta_inf (m); x and y are the same (see [`generate`]).
const DELTA0_RISE: f64 = 1.5;
/// Generated runs are short so tests stay quick (s).
const DURATION: f64 = 10.0;
/// Fraction of the Eq. 22 bound used for `k`.
const K_MARGIN: f64 = 0.9;

/// The first `n` cells of the square lattice `((i + 1/2) s, (j + 1/2) s)`, nearest the origin
/// first, then counter-clockwise from +x: for n = 4 the paper's quadrants F1(+,+), F2(-,+),
/// F3(-,-), F4(+,-).
fn lattice(n: usize) -> Vec<(i64, i64)> {
    let half = ((n as f64).sqrt().ceil() as i64) / 2 + 2;
    let mut cells: Vec<(i64, i64)> = (-half..half)
        .flat_map(|i| (-half..half).map(move |j| (i, j)))
        .collect();
    let angle = |&(i, j): &(i64, i64)| {
        (j as f64 + 0.5)
            .atan2(i as f64 + 0.5)
            .rem_euclid(std::f64::consts::TAU)
    };
    cells.sort_by(|a, b| {
        let ra = (2 * a.0 + 1).pow(2) + (2 * a.1 + 1).pow(2);
        let rb = (2 * b.0 + 1).pow(2) + (2 * b.1 + 1).pow(2);
        ra.cmp(&rb).then(angle(a).total_cmp(&angle(b)))
    });
    cells.truncate(n);
    cells
}

/// In-neighbour lists of a `kind` graph on `n` followers.
fn graph(kind: GraphKind, n: usize, rng: &mut SplitMix64) -> Vec<Vec<Neighbour>> {
    use Neighbour::{Follower, Leader};
    let mut g: Vec<Vec<Neighbour>> = match kind {
        GraphKind::Chain | GraphKind::Ring => (0..n)
            .map(|i| vec![if i == 0 { Leader } else { Follower(i - 1) }])
            .collect(),
        GraphKind::Star => (0..n).map(|_| vec![Leader]).collect(),
        GraphKind::Tree => (0..n)
            .map(|i| {
                vec![if i == 0 {
                    Leader
                } else {
                    Follower((i - 1) / 2)
                }]
            })
            .collect(),
        GraphKind::Random => (0..n)
            .map(|i| match rng.below(i + 1) {
                0 => vec![Leader],
                r => vec![Follower(r - 1)],
            })
            .collect(),
    };
    match kind {
        GraphKind::Ring if n >= 2 => g[0].push(Follower(n - 1)),
        GraphKind::Random => {
            for (i, list) in g.iter_mut().enumerate() {
                let extras = match rng.unit() {
                    u if u < 0.10 => 2,
                    u if u < 0.45 => 1,
                    _ => 0,
                };
                for _ in 0..extras {
                    let pick = match rng.below(n) {
                        0 => Leader,
                        r if r - 1 == i => Follower(n - 1), // not self: take the last instead
                        r => Follower(r - 1),
                    };
                    if pick != Follower(i) && !list.contains(&pick) {
                        list.push(pick);
                    }
                }
            }
        }
        _ => {}
    }
    g
}

/// `[a, b, c]` with every number written as a TOML float.
fn vec3(v: [f64; 3]) -> String {
    format!("[{:?}, {:?}, {:?}]", v[0] + 0.0, v[1] + 0.0, v[2] + 0.0)
}

/// The TOML text of a valid scenario with `n` followers on a `kind` graph.
///
/// Everything but the graph and the followers is the paper's (the tables are left out, so they
/// take their defaults), with `duration` 10 s. Formation slots `delta_inf` sit on a 2 m lattice
/// around the leader; each follower starts on the ground right below its slot (`p0` = `delta_inf`
/// in x and y, so it starts in its own slot's quadrant, as in the paper), and `delta0` is its slot
/// raised 1.5 m: the formation settles vertically (Eq. 15) but never moves sideways. Every
/// follower then starts with the same formation error and keeps to its own column of the
/// lattice (10 s sims: at least 1.73 m apart on chain-8, 1.98 m on star-32, 1.85 m on tree-64).
/// Shrinking the formation in x and y as the paper does (delta0 = 3.5 delta_inf), or starting
/// the followers closer together than their slots, makes the followers of a deep graph lag by
/// different amounts in different directions, and they cross paths: 5 mm apart on tree-64, 8 mm
/// on star-32 with p0 = delta_inf / 2. Each follower's `k` is `min(0.35, 0.9 * Eq. 22 bound)` for
/// its in-degree. `seed` draws the initial yaws and, for [`GraphKind::Random`], the graph. The
/// same arguments always give the same text.
///
/// Separation is not guaranteed on graphs the protocol itself cannot keep together: a long
/// directed cycle through the only leader-connected follower (a ring of more than about 8) or a
/// chain deeper than about 12 amplifies formation errors from hop to hop.
///
/// `n` = 0 or `n` > [`MAX_FOLLOWERS`](crate::MAX_FOLLOWERS) give a file the loader refuses, with
/// a message saying why.
pub fn generate(kind: GraphKind, n: usize, seed: u64) -> String {
    let mut rng = SplitMix64(seed);
    let g = graph(kind, n, &mut rng);
    let gains = PositionGains::default();
    let name = match kind {
        GraphKind::Random => format!("random-{n}-s{seed}"),
        _ => format!("{kind}-{n}"),
    };
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# Generated by ptswarm_scenario::generate({kind}, n = {n}, seed = {seed})."
    );
    let shape = match kind {
        GraphKind::Chain => "chain: leader -> F1 -> F2 -> ... (depth = index).",
        GraphKind::Ring => "ring: chain plus Fn -> F1, a directed cycle through every follower.",
        GraphKind::Star => "star: leader -> every follower.",
        GraphKind::Tree => "tree: binary tree rooted at leader -> F1; F(i) listens to F(i/2).",
        GraphKind::Random => {
            "random: seeded spanning tree plus random extra edges (may be cycles)."
        }
    };
    let _ = writeln!(s, "# {shape}");
    let _ = writeln!(
        s,
        "# Tables left out take the paper's values (leader, plant, disturbance, gains; see\n\
         # paper.toml). Slots delta_inf: {SLOT_SPACING} m lattice around the leader; p0 on the \
         ground right\n\
         # below the slot; delta0 = delta_inf raised {DELTA0_RISE} m (the formation only \
         settles vertically).\n\
         # k = min({}, {K_MARGIN} x Eq. 22 bound) for the follower's in-degree. Duration \
         {DURATION} s to keep tests quick.",
        gains.k
    );
    let _ = writeln!(s);
    let _ = writeln!(s, "[scenario]");
    let _ = writeln!(s, "name = {name:?}");
    let _ = writeln!(s, "protocol = \"proposed\"");
    let _ = writeln!(s, "dt = 0.001          # s, RK4 step (model doc section 1)");
    let _ = writeln!(s, "duration = {DURATION:?}     # s");

    let slots = lattice(n);
    for (i, (&(ci, cj), nbrs)) in slots.iter().zip(&g).enumerate() {
        let (x, y) = (ci as f64 + 0.5, cj as f64 + 0.5);
        let z = if (ci + cj).rem_euclid(2) == 0 {
            0.5
        } else {
            1.0
        };
        let delta_inf = [x * SLOT_SPACING, y * SLOT_SPACING, z];
        let delta0 = [delta_inf[0], delta_inf[1], z + DELTA0_RISE];
        // On the ground right below the slot: every follower starts with the same error.
        let p0 = [delta_inf[0], delta_inf[1], 0.0];
        let yaw0 = ((rng.unit() - 0.5) * 0.4 * 1000.0).round() / 1000.0;
        let d = nbrs.len();
        let bound = eq22_k_bound(&gains, d);
        let k = (gains.k.min(K_MARGIN * bound) * 1e4).floor() / 1e4;
        let names: Vec<String> = nbrs
            .iter()
            .map(|nb| match nb {
                Neighbour::Leader => "\"leader\"".to_string(),
                Neighbour::Follower(j) => format!("\"F{}\"", j + 1),
            })
            .collect();
        let _ = writeln!(s);
        let _ = writeln!(s, "[[follower]]");
        let _ = writeln!(s, "name = \"F{}\"", i + 1);
        let _ = writeln!(s, "p0 = {}", vec3(p0));
        let _ = writeln!(s, "yaw0 = {:?}", yaw0 + 0.0);
        let _ = writeln!(s, "delta0 = {}", vec3(delta0));
        let _ = writeln!(s, "delta_inf = {}", vec3(delta_inf));
        let _ = writeln!(s, "neighbours = [{}]", names.join(", "));
        let _ = writeln!(
            s,
            "k = {k:?}   # Eq. 22: k < {:.4} for in-degree {d}",
            bound
        );
    }
    s
}
