//! Scenario files: one TOML file says everything about a run — the communication graph, the
//! virtual leader, the formation, the plant, every gain of the paper, and the runtime settings —
//! and [`Scenario::load`] refuses a bad one with `file:line:col: field: message`.
//!
//! ```no_run
//! use ptswarm_scenario::Scenario;
//!
//! let sut = Scenario::load("topologies/paper.toml").unwrap_or_else(|e| {
//!     eprintln!("{e}"); // topologies/paper.toml:12:8: scenario.dt: ...
//!     std::process::exit(e.exit_code());
//! });
//! assert_eq!(sut.ticks(), 30_000);
//! println!("{}", sut.graph_summary());
//! ```
//!
//! The file format (every table but `[scenario]` and `[[follower]]` optional, defaulting to the
//! paper's values; unknown keys refused):
//!
//! ```toml
//! [scenario]
//! name = "paper"
//! protocol = "proposed"   # or "fixed-time"
//! dt = 0.001              # s
//! duration = 30.0         # s
//! # [leader] [plant] [disturbance] [formation] [position] [eso] [attitude] [pteso]
//! # [fixed_time] [readings] [run] [network]
//! [[follower]]
//! name = "F1"
//! p0 = [0.5, 0.5, 0.0]
//! yaw0 = 0.2
//! delta0 = [3.5, 3.5, 2.0]
//! delta_inf = [1.0, 1.0, 0.5]
//! neighbours = ["leader"]  # in-neighbours; optional per-follower `k = 0.17`
//! ```
//!
//! # Layout
//!
//! - `lib.rs`: [`Scenario`], [`FollowerSpec`] and the graph queries the runtime needs.
//! - [`error`]: [`LoadError`], the one error of loading, with file, line and field.
//! - [`hosts`]: [`Hosts`], the `[[host]]` tables and `host` keys of a multi-host run.
//! - [`run`]: [`RunSettings`], the `[run]` table (wait strategy, timeouts, failsafe, pacing).
//! - [`network`](mod@network): [`NetworkSettings`], the `[network]` table (per-edge delay,
//!   jitter, loss, bursty loss, seed).
//! - [`graph`]: [`Neighbour`], [`reachable_from_leader`] (Assumption 1, also on a graph with
//!   faulty vertices removed) and [`eq22_k_bound`].
//! - [`generate`](mod@generate): scenario files for chain, ring, star, tree and random graphs of any size.
//! - `file` (private): the serde structs of the file exactly as written.
//! - `locate` (private): key path <-> byte span <-> line:column lookups for messages.
//! - `validate` (private): the semantic checks and the resolution of names into indices.

#![warn(missing_docs)]

pub mod error;
mod file;
pub mod generate;
pub mod graph;
pub mod hosts;
mod locate;
pub mod network;
pub mod run;
mod validate;

use std::path::{Path, PathBuf};

use ptswarm_control::params::{ControllerParams, LeaderParams, PositionGains, Protocol};
use ptswarm_model::params::{DisturbanceParams, QuadParams};

pub use error::LoadError;
pub use generate::{generate, GraphKind};
pub use graph::{eq22_k_bound, reachable_from_leader, Neighbour};
pub use hosts::{Endpoint, HostSpec, Hosts, Placed};
pub use network::{EdgeOverride, GilbertElliott, Impairment, Jitter, NetworkSettings};
pub use run::{Failsafe, LeaderLoss, Overrun, RunSettings, WaitSetting};

use locate::Locator;

/// The largest swarm a scenario may describe: the wire format's limit (one bit per follower
/// in a state's lost mask).
pub use ptswarm_msgs::MAX_FOLLOWERS;

/// Minimum distance between two followers' formation slots (`delta_inf`) and between two initial
/// positions (`p0`), in metres.
pub const MIN_SLOT_SPACING: f64 = 0.5;

/// The most ticks (`duration / dt`) one run may have.
pub const MAX_TICKS: u64 = 1_000_000_000;

/// A loaded and validated scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// The file, as given (for messages).
    pub path: PathBuf,
    /// `scenario.name`.
    pub name: String,
    /// `scenario.protocol`: the position-loop law every follower runs.
    pub protocol: Protocol,
    /// RK4 step (s).
    pub dt: f64,
    /// Simulated time (s); a whole number of steps.
    pub duration: f64,
    /// Virtual leader trajectory (Sec. 4.1).
    pub leader: LeaderParams,
    /// Quadrotor parameters (Table 1), the same for every vehicle.
    pub quad: QuadParams,
    /// External disturbance profile (Sec. 4.1).
    pub disturbance: DisturbanceParams,
    /// Protocol, readings and every gain, with the global position gains (see
    /// [`FollowerSpec::position`] for each follower's own).
    pub controller: ControllerParams,
    /// The `[run]` table.
    pub run: RunSettings,
    /// The `[network]` table: delay, jitter and loss of the shares on each edge.
    pub network: NetworkSettings,
    /// The followers; file order is the vehicle index.
    pub followers: Vec<FollowerSpec>,
    /// `[[host]]` and the `host` keys: where each process runs (`None`: all on one host).
    pub hosts: Option<Hosts>,
}

/// One follower of a [`Scenario`].
#[derive(Debug, Clone, PartialEq)]
pub struct FollowerSpec {
    /// Unique name (`F1`, ...), never `leader`.
    pub name: String,
    /// Initial position P(0) (m).
    pub p0: [f64; 3],
    /// Initial yaw psi(0) (rad).
    pub yaw0: f64,
    /// Initial formation offset Delta0 of Eq. 15 (m).
    pub delta0: [f64; 3],
    /// Final formation offset DeltaInf of Eq. 15 (m).
    pub delta_inf: [f64; 3],
    /// In-neighbours in file order, without duplicates or self-loops.
    pub neighbours: Vec<Neighbour>,
    /// The global position gains with this follower's `k` override applied.
    pub position: PositionGains,
}

impl Scenario {
    /// Read and validate the scenario file at `path`.
    pub fn load(path: impl AsRef<Path>) -> Result<Scenario, LoadError> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|source| LoadError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        match std::str::from_utf8(&bytes) {
            Ok(text) => Self::from_toml_str(text, path),
            Err(e) => {
                let good = std::str::from_utf8(&bytes[..e.valid_up_to()]).unwrap_or_default();
                let loc = Locator::new(good, None);
                let (line, col) = loc.line_col(good, good.len());
                Err(LoadError::Syntax {
                    path: path.to_path_buf(),
                    line,
                    col,
                    field: loc.raw_header_at(good.len()),
                    message: "the file is not valid UTF-8".into(),
                })
            }
        }
    }

    /// Validate the scenario text `text`; `path` is only used in messages and stored in
    /// [`Scenario::path`].
    pub fn from_toml_str(text: &str, path: &Path) -> Result<Scenario, LoadError> {
        let doc = match toml_edit::ImDocument::parse(text) {
            Ok(doc) => doc,
            Err(e) => {
                let loc = Locator::new(text, None);
                let offset = e.span().map_or(0, |s| s.start);
                let (line, col) = loc.line_col(text, offset);
                return Err(LoadError::Syntax {
                    path: path.to_path_buf(),
                    line,
                    col,
                    field: loc.raw_header_at(offset),
                    message: one_line(e.message()),
                });
            }
        };
        let loc = Locator::new(text, Some(&doc));
        let raw: file::RawFile = toml::from_str(text).map_err(|e| {
            let offset = e.span().map_or(0, |s| s.start);
            let (line, col) = loc.line_col(text, offset);
            let mut field = loc.path_at(offset).to_string();
            if e.span().is_none() {
                field = "(top level)".into();
            }
            LoadError::Type {
                path: path.to_path_buf(),
                line,
                col,
                field,
                message: one_line(e.message()),
            }
        })?;
        validate::build(raw, path, text, &loc)
    }

    /// Number of RK4 steps: `round(duration / dt)`.
    pub fn ticks(&self) -> u64 {
        (self.duration / self.dt).round() as u64
    }

    /// The in-neighbour lists, indexed by follower (the input of [`reachable_from_leader`]).
    pub fn neighbour_lists(&self) -> Vec<Vec<Neighbour>> {
        self.followers
            .iter()
            .map(|f| f.neighbours.clone())
            .collect()
    }

    /// In-degree `d_i = sum_j a_ij + b_i` of follower `i` (Eq. 17). Panics if `i` is out of range.
    pub fn in_degree(&self, i: usize) -> usize {
        self.followers[i].neighbours.len()
    }

    /// The followers that list follower `i` as an in-neighbour (who receive its state), in index
    /// order.
    pub fn out_neighbours(&self, i: usize) -> Vec<usize> {
        let me = Neighbour::Follower(i);
        (0..self.followers.len())
            .filter(|&j| self.followers[j].neighbours.contains(&me))
            .collect()
    }

    /// The followers that list the leader (`b_i = 1`), in index order.
    pub fn leader_out_neighbours(&self) -> Vec<usize> {
        (0..self.followers.len())
            .filter(|&j| self.followers[j].neighbours.contains(&Neighbour::Leader))
            .collect()
    }

    /// The most readers any share has: the largest out-degree of the graph, the leader's
    /// included (at least 1). Transports size their share channels by it.
    pub fn share_readers(&self) -> usize {
        (0..self.followers.len())
            .map(|i| self.out_neighbours(i).len())
            .chain([self.leader_out_neighbours().len()])
            .max()
            .unwrap_or(0)
            .max(1)
    }

    /// Vehicle index of the follower called `name`.
    pub fn follower_index(&self, name: &str) -> Option<usize> {
        self.followers.iter().position(|f| f.name == name)
    }

    /// Name of a neighbour: `"leader"` or the follower's name. Panics if out of range.
    pub fn vehicle_name(&self, n: Neighbour) -> &str {
        match n {
            Neighbour::Leader => "leader",
            Neighbour::Follower(j) => &self.followers[j].name,
        }
    }

    /// Hops from the leader of every follower (1 for a follower that lists the leader); `None`
    /// would mean unreachable, which a loaded scenario never has.
    pub fn depths(&self) -> Vec<Option<usize>> {
        graph::bfs_depths(&self.neighbour_lists(), &[])
    }

    /// Controller parameters of follower `i`: [`Scenario::controller`] with that follower's
    /// position gains (its `k`). Panics if `i` is out of range.
    pub fn follower_controller(&self, i: usize) -> ControllerParams {
        ControllerParams {
            position: self.followers[i].position,
            ..self.controller
        }
    }

    /// Human-readable graph report for `ptswarm check`: per follower its in-degree, depth, in-
    /// and out-neighbours, `k` and the Eq. 22 bound.
    pub fn graph_summary(&self) -> String {
        use std::fmt::Write as _;
        let depths = self.depths();
        let names = |v: Vec<String>| {
            if v.is_empty() {
                "-".to_string()
            } else {
                v.join(",")
            }
        };
        let mut rows = vec![[
            "follower".to_string(),
            "d".into(),
            "depth".into(),
            "in".into(),
            "out".into(),
            "k".into(),
            "Eq. 22: k <".into(),
        ]];
        for (i, f) in self.followers.iter().enumerate() {
            let ins = f
                .neighbours
                .iter()
                .map(|&n| self.vehicle_name(n).to_string())
                .collect();
            let outs = self
                .out_neighbours(i)
                .into_iter()
                .map(|j| self.followers[j].name.clone())
                .collect();
            let bound = match self.protocol {
                Protocol::Proposed => validate::short(eq22_k_bound(&f.position, self.in_degree(i))),
                Protocol::FixedTime => "n/a".into(),
            };
            rows.push([
                f.name.clone(),
                self.in_degree(i).to_string(),
                depths[i].map_or("-".into(), |d| d.to_string()),
                names(ins),
                names(outs),
                validate::short(f.position.k),
                bound,
            ]);
        }
        let mut widths = [0usize; 7];
        for row in &rows {
            for (w, cell) in widths.iter_mut().zip(row) {
                *w = (*w).max(cell.len());
            }
        }
        let mut s = String::new();
        let _ = writeln!(
            s,
            "scenario {:?} ({}): {} followers, {} s at dt = {} s ({} ticks)",
            self.name,
            self.protocol.as_str(),
            self.followers.len(),
            self.duration,
            self.dt,
            self.ticks()
        );
        let leader_out: Vec<String> = self
            .leader_out_neighbours()
            .into_iter()
            .map(|j| self.followers[j].name.clone())
            .collect();
        let _ = writeln!(s, "leader -> {}", names(leader_out));
        for row in &rows {
            let line: Vec<String> = row
                .iter()
                .zip(widths)
                .map(|(c, w)| format!("{c:<w$}"))
                .collect();
            let _ = writeln!(s, "  {}", line.join("  ").trim_end());
        }
        let max_depth = depths.iter().flatten().max().copied().unwrap_or(0);
        let _ = writeln!(
            s,
            "spanning tree rooted at the leader: yes (Assumption 1), max depth {max_depth}"
        );
        if self.protocol == Protocol::FixedTime {
            let _ = writeln!(s, "Eq. 22 does not apply to the fixed-time protocol");
        }
        let _ = writeln!(s, "{}", self.network_summary());
        s
    }
}

impl Scenario {
    /// One line on the `[network]` model for `ptswarm check`.
    pub fn network_summary(&self) -> String {
        let n = &self.network;
        if n.is_ideal() {
            return "network: ideal (every share arrives in the tick it is sent)".into();
        }
        let d = &n.default;
        let mut s = format!(
            "network: seed {}, delay {} ticks, jitter {}, loss {}",
            n.seed,
            d.delay_ticks,
            d.jitter.name(),
            validate::short(d.loss)
        );
        if let Some(b) = d.burst {
            s += &format!(", bursty loss (mean {})", validate::short(b.mean_loss()));
        }
        s += if n.impair_leader {
            ", leader's share impaired too"
        } else {
            ", leader's share not impaired"
        };
        if !n.edges.is_empty() {
            s += &format!(", {} edge overrides", n.edges.len());
        }
        if n.start_tick > 0 {
            s += &format!(", from tick {}", n.start_tick);
        }
        s
    }
}

/// A parser message on one line (they may span several).
fn one_line(message: &str) -> String {
    message
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join("; ")
}
