//! Semantic checks of a parsed scenario file, and the resolution of names into vehicle indices.
//! Every refusal names the field and points at its line (or at its table header when defaulted).

use std::collections::HashMap;
use std::path::Path;

use ptswarm_control::params::{ControllerParams, PositionGains, Protocol};

use crate::file::{RawFile, RawFollower, RawImpairment, RawNetwork};
use crate::graph::{bfs_depths, eq22_k_bound, Neighbour};
use crate::hosts::{Endpoint, HostSpec, Hosts};
use crate::locate::{FieldPath, Locator};
use crate::network::{EdgeOverride, GilbertElliott, Impairment, Jitter, NetworkSettings};
use crate::{FollowerSpec, LoadError, Scenario, MAX_FOLLOWERS, MAX_TICKS, MIN_SLOT_SPACING};

/// The longest vehicle or scenario name accepted (they become service and file names).
const MAX_NAME_LEN: usize = 32;

/// A number as short as it can be said: at most 4 decimals, trailing zeros dropped.
pub(crate) fn short(x: f64) -> String {
    if !x.is_finite() {
        return format!("{x}");
    }
    let s = format!("{x:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".to_string()
    } else {
        s.to_string()
    }
}

/// Collects refusals; the one reported is the earliest in the file.
struct Checker<'a> {
    path: &'a Path,
    text: &'a str,
    loc: &'a Locator,
    errors: Vec<(usize, FieldPath, String)>,
}

impl<'a> Checker<'a> {
    fn fail(&mut self, field: FieldPath, message: impl Into<String>) {
        let offset = self.loc.offset_of(&field);
        self.errors.push((offset, field, message.into()));
    }

    /// Ends a stage: `Err` with the earliest refusal of the stage, if any.
    fn finish(&mut self) -> Result<(), LoadError> {
        let Some((offset, field, message)) =
            self.errors.drain(..).min_by_key(|(offset, _, _)| *offset)
        else {
            return Ok(());
        };
        let (line, col) = self.loc.line_col(self.text, offset);
        Err(LoadError::Invalid {
            path: self.path.to_path_buf(),
            line,
            col,
            field: field.to_string(),
            message,
        })
    }

    fn finite(&mut self, field: FieldPath, v: f64) -> bool {
        if v.is_finite() {
            true
        } else {
            self.fail(field, format!("must be a finite number, got {v}"));
            false
        }
    }

    fn finite3(&mut self, field: FieldPath, v: [f64; 3]) -> bool {
        let mut ok = true;
        for (i, x) in v.into_iter().enumerate() {
            ok &= self.finite(field.clone().index(i), x);
        }
        ok
    }

    /// Finite and > 0; `what` says why (e.g. "a mass").
    fn positive(&mut self, field: FieldPath, v: f64, what: &str) {
        if self.finite(field.clone(), v) && v <= 0.0 {
            self.fail(field, format!("must be > 0 ({what}), got {v}"));
        }
    }

    fn non_negative(&mut self, field: FieldPath, v: f64, what: &str) {
        if self.finite(field.clone(), v) && v < 0.0 {
            self.fail(field, format!("must be >= 0 ({what}), got {v}"));
        }
    }

    fn name(&mut self, field: FieldPath, name: &str, max: usize) {
        let ok_chars = name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
        if name.is_empty() || name.len() > max || !ok_chars {
            self.fail(
                field,
                format!(
                    "name {name:?} must be 1 to {max} characters of ASCII letters, digits, '-' \
                     and '_'"
                ),
            );
        }
    }
}

fn keys(k: &[&str]) -> FieldPath {
    FieldPath::keys(k)
}

/// Check `raw` and turn it into a [`Scenario`].
pub(crate) fn build(
    raw: RawFile,
    path: &Path,
    text: &str,
    loc: &Locator,
) -> Result<Scenario, LoadError> {
    let mut c = Checker {
        path,
        text,
        loc,
        errors: Vec::new(),
    };
    check_sections(&mut c, &raw);
    check_followers(&mut c, &raw.follower);
    c.finish()?;

    let neighbours = resolve_neighbours(&mut c, &raw.follower);
    c.finish()?;

    check_spanning_tree(&mut c, &raw.follower, &neighbours);
    c.finish()?;

    let protocol = raw.scenario.protocol;
    if protocol == Protocol::Proposed {
        check_eq22(&mut c, &raw.position, &raw.follower, &neighbours);
    }
    check_spacing(
        &mut c,
        &raw.follower,
        |f| f.delta_inf,
        "delta_inf",
        "formation slots",
    );
    check_spacing(&mut c, &raw.follower, |f| f.p0, "p0", "initial positions");
    c.finish()?;

    let network = check_network(&mut c, &raw, &neighbours);
    c.finish()?;

    let hosts = check_hosts(&mut c, &raw);
    c.finish()?;

    let followers = raw
        .follower
        .iter()
        .zip(neighbours)
        .map(|(f, neighbours)| FollowerSpec {
            name: f.name.clone(),
            p0: f.p0,
            yaw0: f.yaw0,
            delta0: f.delta0,
            delta_inf: f.delta_inf,
            neighbours,
            position: PositionGains {
                k: f.k.unwrap_or(raw.position.k),
                ..raw.position
            },
        })
        .collect();
    Ok(Scenario {
        path: path.to_path_buf(),
        name: raw.scenario.name,
        protocol,
        dt: raw.scenario.dt,
        duration: raw.scenario.duration,
        leader: raw.leader,
        quad: raw.plant,
        disturbance: raw.disturbance,
        controller: ControllerParams {
            protocol,
            readings: raw.readings,
            formation: raw.formation,
            position: raw.position,
            eso: raw.eso,
            attitude: raw.attitude,
            pteso: raw.pteso,
            fixed_time: raw.fixed_time,
        },
        run: raw.run,
        network,
        followers,
        hosts,
    })
}

/// `[[host]]`, `[placement]` and the followers' `host` keys: known hosts, an endpoint per
/// host, no two hosts on the same ports.
fn check_hosts(c: &mut Checker<'_>, raw: &RawFile) -> Option<Hosts> {
    let named: Vec<(FieldPath, &str)> = raw
        .follower
        .iter()
        .enumerate()
        .filter_map(|(i, f)| Some((FieldPath::follower(i).key("host"), f.host.as_deref()?)))
        .chain(raw.placement.iter().flat_map(|p| {
            [
                ("plant", p.plant.as_deref()),
                ("leader", p.leader.as_deref()),
            ]
            .into_iter()
            .filter_map(|(k, v)| Some((keys(&["placement", k]), v?)))
        }))
        .collect();
    if raw.host.is_empty() {
        for (field, name) in named {
            c.fail(
                field,
                format!("unknown host {name:?}: the file has no [[host]] table"),
            );
        }
        if raw.placement.is_some() {
            c.fail(keys(&["placement"]), "[placement] needs [[host]] tables");
        }
        return None;
    }
    let mut hosts: Vec<HostSpec> = Vec::new();
    let mut seen: HashMap<&str, usize> = HashMap::new();
    for (i, h) in raw.host.iter().enumerate() {
        let fp = keys(&["host"]).index(i);
        c.name(fp.clone().key("name"), &h.name, MAX_NAME_LEN);
        if let Some(first) = seen.insert(h.name.as_str(), i) {
            c.fail(
                fp.clone().key("name"),
                format!("host {:?} is already defined by host[{first}]", h.name),
            );
        }
        let Some(listen) = &h.listen else {
            c.fail(
                fp.clone().key("name"),
                format!(
                    "host {:?} has no endpoints: set listen = \"tcp/<address>:<port>\"",
                    h.name
                ),
            );
            continue;
        };
        let listen = match Endpoint::parse(listen) {
            Ok(e) => e,
            Err(m) => {
                c.fail(fp.clone().key("listen"), m);
                continue;
            }
        };
        let connect = match h.connect.as_deref().map(Endpoint::parse) {
            None => listen.clone(),
            Some(Ok(e)) => e,
            Some(Err(m)) => {
                c.fail(fp.clone().key("connect"), m);
                continue;
            }
        };
        hosts.push(HostSpec {
            name: h.name.clone(),
            listen,
            connect,
            relay: h.relay,
        });
    }
    if hosts.len() != raw.host.len() {
        return None;
    }
    let index: HashMap<&str, usize> = hosts
        .iter()
        .enumerate()
        .map(|(i, h)| (h.name.as_str(), i))
        .collect();
    let known = hosts
        .iter()
        .map(|h| h.name.as_str())
        .collect::<Vec<_>>()
        .join(", ");
    let resolve = |c: &mut Checker<'_>, field: FieldPath, name: Option<&str>| match name {
        None => Some(0),
        Some(n) => match index.get(n) {
            Some(i) => Some(*i),
            None => {
                c.fail(field, format!("unknown host {n:?} (known: {known})"));
                None
            }
        },
    };
    let placement = raw.placement.as_ref();
    let plant = resolve(
        c,
        keys(&["placement", "plant"]),
        placement.and_then(|p| p.plant.as_deref()),
    );
    let leader = resolve(
        c,
        keys(&["placement", "leader"]),
        placement.and_then(|p| p.leader.as_deref()),
    );
    let followers: Vec<Option<usize>> = raw
        .follower
        .iter()
        .enumerate()
        .map(|(i, f)| resolve(c, FieldPath::follower(i).key("host"), f.host.as_deref()))
        .collect();
    let (Some(plant), Some(leader)) = (plant, leader) else {
        return None;
    };
    let followers: Option<Vec<usize>> = followers.into_iter().collect();
    let placed = Hosts {
        hosts,
        plant,
        leader,
        followers: followers?,
    };
    // Each host's roles take consecutive ports from its base: the ranges of two hosts on the
    // same address must not overlap, and must fit below 65536.
    let ranges: Vec<(usize, u32, u32)> = (0..placed.hosts.len())
        .map(|h| {
            let base = u32::from(placed.hosts[h].listen.port);
            (h, base, base + placed.ports_of(h) as u32)
        })
        .collect();
    for &(h, base, end) in &ranges {
        let fp = keys(&["host"]).index(h).key("listen");
        if end - 1 > u32::from(u16::MAX) {
            c.fail(
                fp.clone(),
                format!(
                    "host {:?} runs {} processes on ports {base}..{}: past 65535",
                    placed.hosts[h].name,
                    end - base,
                    end - 1
                ),
            );
        }
        for &(g, gbase, gend) in &ranges[..h] {
            let same = placed.hosts[g].listen.address == placed.hosts[h].listen.address;
            if same && base < gend && gbase < end {
                c.fail(
                    fp.clone(),
                    format!(
                        "duplicate endpoints: host {:?} uses ports {base}..{} of {}, host {:?} \
                         already {gbase}..{} (each process of a host takes one port from the \
                         base)",
                        placed.hosts[h].name,
                        end - 1,
                        placed.hosts[h].listen.address,
                        placed.hosts[g].name,
                        gend - 1
                    ),
                );
            }
        }
    }
    Some(placed)
}

fn check_sections(c: &mut Checker<'_>, raw: &RawFile) {
    // [scenario]
    let s = &raw.scenario;
    c.name(keys(&["scenario", "name"]), &s.name, 2 * MAX_NAME_LEN);
    let dt_ok = c.finite(keys(&["scenario", "dt"]), s.dt);
    if dt_ok && !(s.dt > 0.0 && s.dt <= 0.1) {
        c.fail(
            keys(&["scenario", "dt"]),
            format!(
                "RK4 step must be in (0, 0.1] s (model doc section 1), got {}",
                s.dt
            ),
        );
    }
    let dur = keys(&["scenario", "duration"]);
    if c.finite(dur.clone(), s.duration) {
        if s.duration <= 0.0 {
            c.fail(dur, format!("must be > 0 s, got {}", s.duration));
        } else if dt_ok && s.dt > 0.0 && s.dt <= 0.1 {
            let ratio = s.duration / s.dt;
            let n = ratio.round();
            if (ratio - n).abs() > 1e-9 * ratio || n < 1.0 {
                c.fail(
                    dur,
                    format!(
                        "must be a whole number of steps: duration/dt = {}/{} = {} is not an \
                         integer (within 1e-9 relative)",
                        s.duration,
                        s.dt,
                        short(ratio)
                    ),
                );
            } else if n > MAX_TICKS as f64 {
                c.fail(
                    dur,
                    format!(
                        "duration/dt = {n:e} ticks exceeds the limit of {MAX_TICKS:e} ticks per run"
                    ),
                );
            }
        }
    }

    // [leader] (Sec. 4.1)
    let l = &raw.leader;
    c.finite(keys(&["leader", "omega"]), l.omega);
    c.finite(keys(&["leader", "radius_x"]), l.radius_x);
    c.finite(keys(&["leader", "radius_y"]), l.radius_y);
    c.finite(keys(&["leader", "height"]), l.height);
    c.non_negative(
        keys(&["leader", "climb_rate"]),
        l.climb_rate,
        "a climb rate",
    );

    // [plant] (Table 1)
    let q = &raw.plant;
    c.positive(keys(&["plant", "mass"]), q.mass, "a mass");
    c.positive(keys(&["plant", "g"]), q.g, "gravity");
    c.positive(keys(&["plant", "arm"]), q.arm, "a length");
    c.positive(keys(&["plant", "c_t"]), q.c_t, "a thrust coefficient");
    c.positive(keys(&["plant", "c_m"]), q.c_m, "a drag-torque coefficient");
    for (i, v) in q.inertia.into_iter().enumerate() {
        c.positive(keys(&["plant", "inertia"]).index(i), v, "an inertia");
    }
    c.non_negative(
        keys(&["plant", "rotor_inertia"]),
        q.rotor_inertia,
        "an inertia",
    );
    for (i, v) in q.k_p.into_iter().enumerate() {
        c.non_negative(keys(&["plant", "k_p"]).index(i), v, "a drag coefficient");
    }
    for (i, v) in q.k_a.into_iter().enumerate() {
        c.non_negative(keys(&["plant", "k_a"]).index(i), v, "a drag coefficient");
    }
    c.positive(keys(&["plant", "w_max"]), q.w_max, "a rotor speed");

    // [disturbance] (Sec. 4.1)
    let d = &raw.disturbance;
    c.finite(keys(&["disturbance", "trans_amp"]), d.trans_amp);
    c.finite(keys(&["disturbance", "trans_bias"]), d.trans_bias);
    c.finite(keys(&["disturbance", "rot_amp"]), d.rot_amp);
    c.finite(keys(&["disturbance", "rot_bias"]), d.rot_bias);
    c.non_negative(keys(&["disturbance", "freq"]), d.freq, "a frequency");

    // [formation] (Eq. 15)
    let f = &raw.formation;
    c.non_negative(keys(&["formation", "sigma"]), f.sigma, "a decay rate");
    if c.finite(keys(&["formation", "l"]), f.l) && f.l < 1.0 {
        c.fail(
            keys(&["formation", "l"]),
            format!(
                "Eq. 15 needs l >= 1 so that Delta' stays bounded at t_f, got {}",
                f.l
            ),
        );
    }
    c.positive(keys(&["formation", "t_f"]), f.t_f, "a time");

    // [position] (Eqs. 19-22)
    let p = &raw.position;
    c.positive(keys(&["position", "umax"]), p.umax, "an input bound");
    c.positive(keys(&["position", "alpha"]), p.alpha, "a gain");
    c.positive(keys(&["position", "vmax"]), p.vmax, "a speed bound");
    c.positive(keys(&["position", "m"]), p.m, "a speed bound");
    c.positive(keys(&["position", "z"]), p.z, "a threshold");
    c.positive(keys(&["position", "gam"]), p.gam, "an exponent");
    c.positive(keys(&["position", "k"]), p.k, "a gain");
    c.positive(keys(&["position", "eps"]), p.eps, "a boundary layer");
    c.non_negative(
        keys(&["position", "tau_max_eso"]),
        p.tau_max_eso,
        "an error bound",
    );
    let all_finite = [p.umax, p.alpha, p.vmax, p.m, p.z, p.tau_max_eso]
        .iter()
        .all(|x| x.is_finite());
    if raw.scenario.protocol == Protocol::Proposed && all_finite {
        if !(p.tau_max_eso < p.alpha && p.alpha < p.umax) {
            c.fail(
                keys(&["position", "alpha"]),
                format!(
                    "Eq. 22 requires tau_max_eso < alpha < umax, got {} < {} < {}",
                    p.tau_max_eso, p.alpha, p.umax
                ),
            );
        }
        if p.m >= p.vmax - p.z {
            c.fail(
                keys(&["position", "m"]),
                format!(
                    "Eq. 22 requires m < vmax - z = {} - {} = {}, got m = {}",
                    p.vmax,
                    p.z,
                    short(p.vmax - p.z),
                    p.m
                ),
            );
        }
    }

    // [eso] (Table 2)
    let e = &raw.eso;
    c.positive(keys(&["eso", "g1"]), e.g1, "an observer gain");
    c.positive(keys(&["eso", "g2"]), e.g2, "an observer gain");
    if c.finite(keys(&["eso", "mu1"]), e.mu1) && !(e.mu1 > 0.0 && e.mu1 <= 1.0) {
        c.fail(
            keys(&["eso", "mu1"]),
            format!("fal exponent must satisfy 0 < mu1 <= 1, got {}", e.mu1),
        );
    }
    c.positive(keys(&["eso", "delta1"]), e.delta1, "a linear zone");

    // [attitude] (Eqs. 23-33, Table 2)
    let a = &raw.attitude;
    c.positive(keys(&["attitude", "wf"]), a.wf, "a filter frequency");
    c.positive(keys(&["attitude", "c1"]), a.c1, "a surface gain");
    c.non_negative(keys(&["attitude", "c2"]), a.c2, "a surface gain");
    c.positive(keys(&["attitude", "c3"]), a.c3, "a reaching gain");
    c.non_negative(keys(&["attitude", "c4"]), a.c4, "a reaching gain");
    c.positive(keys(&["attitude", "eta1"]), a.eta1, "a switching gain");
    c.positive(keys(&["attitude", "eps_a"]), a.eps_a, "a boundary layer");
    c.positive(keys(&["attitude", "p"]), a.p, "Lemma 1 numerator");
    c.positive(keys(&["attitude", "phi_max"]), a.phi_max, "a clamp");
    c.positive(keys(&["attitude", "tau_max"]), a.tau_max, "a torque bound");
    let t_ok = c.finite(keys(&["attitude", "t_da"]), a.t_da)
        & c.finite(keys(&["attitude", "t_as"]), a.t_as)
        & c.finite(keys(&["attitude", "t_a"]), a.t_a);
    if t_ok && !(0.0 <= a.t_da && a.t_da < a.t_as && a.t_as < a.t_a) {
        c.fail(
            keys(&["attitude", "t_as"]),
            format!(
                "Lemma 1 windows need 0 <= t_da < t_as < t_a, got t_da = {}, t_as = {}, t_a = {}",
                a.t_da, a.t_as, a.t_a
            ),
        );
    }

    // [pteso] (Lemma 2)
    let t = &raw.pteso;
    c.positive(keys(&["pteso", "k1"]), t.k1, "an observer gain");
    c.positive(keys(&["pteso", "k2"]), t.k2, "an observer gain");
    c.positive(keys(&["pteso", "k3"]), t.k3, "an observer gain");
    c.positive(keys(&["pteso", "gam"]), t.gam, "an observer gain");
    c.positive(keys(&["pteso", "zeta"]), t.zeta, "an observer gain");
    c.positive(keys(&["pteso", "w"]), t.w, "a bandwidth");
    if c.finite(keys(&["pteso", "xi_max"]), t.xi_max) && t.xi_max < 1.0 {
        c.fail(
            keys(&["pteso", "xi_max"]),
            format!(
                "must be >= 1 (Xi = sec^2(pi t/(2 tf)) is never below 1), got {}",
                t.xi_max
            ),
        );
    }

    // [fixed_time] (model doc section 5)
    let ft = &raw.fixed_time;
    for (i, v) in ft.k.into_iter().enumerate() {
        c.positive(keys(&["fixed_time", "k"]).index(i), v, "a gain");
    }
    let ab_ok =
        c.finite(keys(&["fixed_time", "a"]), ft.a) & c.finite(keys(&["fixed_time", "b"]), ft.b);
    if ab_ok && !(0.0 < ft.a && ft.a < 1.0) {
        c.fail(
            keys(&["fixed_time", "a"]),
            format!(
                "model doc section 5 requires 0 < a < 1 < b, got a = {}, b = {}",
                ft.a, ft.b
            ),
        );
    } else if ab_ok && ft.b <= 1.0 {
        c.fail(
            keys(&["fixed_time", "b"]),
            format!(
                "model doc section 5 requires 0 < a < 1 < b, got a = {}, b = {}",
                ft.a, ft.b
            ),
        );
    }

    // [run]
    let r = &raw.run;
    if r.record_every < 1 {
        c.fail(
            keys(&["run", "record_every"]),
            "must be >= 1 (1 = record every tick), got 0",
        );
    }
    if r.mcap_every < 1 {
        c.fail(
            keys(&["run", "mcap_every"]),
            "must be >= 1 (1 = every tick into trace.mcap; mcap = false turns it off), got 0",
        );
    }
    c.positive(
        keys(&["run", "tick_timeout_ms"]),
        r.tick_timeout_ms,
        "a timeout",
    );
    if let Some(hz) = r.rate_hz {
        c.positive(
            keys(&["run", "rate_hz"]),
            hz,
            "a tick rate; omit it for lock-step",
        );
    }
}

fn check_followers(c: &mut Checker<'_>, followers: &[RawFollower]) {
    if followers.is_empty() {
        c.fail(
            keys(&["follower"]),
            "at least one [[follower]] table is required (the scenario has no vehicles)",
        );
        return;
    }
    if followers.len() > MAX_FOLLOWERS {
        c.fail(
            FieldPath::follower(MAX_FOLLOWERS),
            format!(
                "too many followers: the file has {}, the limit is MAX_FOLLOWERS = {MAX_FOLLOWERS}",
                followers.len()
            ),
        );
        return;
    }
    let mut seen: HashMap<&str, usize> = HashMap::new();
    for (i, f) in followers.iter().enumerate() {
        let fp = FieldPath::follower(i);
        c.name(fp.clone().key("name"), &f.name, MAX_NAME_LEN);
        if f.name.eq_ignore_ascii_case("leader") {
            c.fail(
                fp.clone().key("name"),
                format!(
                    "{:?} is reserved for the virtual leader; rename the follower",
                    f.name
                ),
            );
        }
        if let Some(&first) = seen.get(f.name.as_str()) {
            c.fail(
                fp.clone().key("name"),
                format!(
                    "duplicate follower name {:?} (also follower[{first}])",
                    f.name
                ),
            );
        } else {
            seen.insert(&f.name, i);
        }
        c.finite3(fp.clone().key("p0"), f.p0);
        c.finite(fp.clone().key("yaw0"), f.yaw0);
        c.finite3(fp.clone().key("delta0"), f.delta0);
        c.finite3(fp.clone().key("delta_inf"), f.delta_inf);
        if let Some(k) = f.k {
            c.positive(fp.clone().key("k"), k, "a gain");
        }
        if f.neighbours.is_empty() {
            c.fail(
                fp.key("neighbours"),
                "empty neighbour list: every follower needs at least one in-neighbour (\"leader\" \
                 or a follower name)",
            );
        }
    }
}

fn known_list(followers: &[RawFollower]) -> String {
    const SHOWN: usize = 12;
    let mut names: Vec<&str> = vec!["leader"];
    names.extend(followers.iter().take(SHOWN).map(|f| f.name.as_str()));
    let mut s = names.join(", ");
    if followers.len() > SHOWN {
        s.push_str(&format!(", ... ({} more)", followers.len() - SHOWN));
    }
    s
}

fn resolve_neighbours(c: &mut Checker<'_>, followers: &[RawFollower]) -> Vec<Vec<Neighbour>> {
    let index: HashMap<&str, usize> = followers
        .iter()
        .enumerate()
        .map(|(i, f)| (f.name.as_str(), i))
        .collect();
    let mut all = Vec::with_capacity(followers.len());
    for (i, f) in followers.iter().enumerate() {
        let mut list: Vec<Neighbour> = Vec::with_capacity(f.neighbours.len());
        for (n, name) in f.neighbours.iter().enumerate() {
            let field = FieldPath::follower(i).key("neighbours").index(n);
            let nb = if name == "leader" {
                Neighbour::Leader
            } else if let Some(&j) = index.get(name.as_str()) {
                if j == i {
                    c.fail(
                        field,
                        format!("self-loop: {} lists itself as a neighbour", f.name),
                    );
                    continue;
                }
                Neighbour::Follower(j)
            } else {
                c.fail(
                    field,
                    format!(
                        "unknown vehicle {name:?} (known: {})",
                        known_list(followers)
                    ),
                );
                continue;
            };
            if list.contains(&nb) {
                c.fail(field, format!("duplicate neighbour {name:?}"));
                continue;
            }
            list.push(nb);
        }
        all.push(list);
    }
    all
}

fn check_spanning_tree(c: &mut Checker<'_>, followers: &[RawFollower], nbrs: &[Vec<Neighbour>]) {
    let depth = bfs_depths(nbrs, &[]);
    let unreachable: Vec<usize> = (0..followers.len())
        .filter(|&i| depth[i].is_none())
        .collect();
    if let Some(&first) = unreachable.first() {
        let names: Vec<&str> = unreachable
            .iter()
            .map(|&i| followers[i].name.as_str())
            .collect();
        c.fail(
            FieldPath::follower(first).key("neighbours"),
            format!(
                "the graph has no directed spanning tree rooted at the leader (Assumption 1): no \
                 path from the leader reaches {}",
                names.join(", ")
            ),
        );
    }
}

fn check_eq22(
    c: &mut Checker<'_>,
    gains: &PositionGains,
    followers: &[RawFollower],
    nbrs: &[Vec<Neighbour>],
) {
    for (i, f) in followers.iter().enumerate() {
        let d = nbrs[i].len();
        let bound = eq22_k_bound(gains, d);
        let k = f.k.unwrap_or(gains.k);
        if k < bound {
            continue;
        }
        let origin = if f.k.is_some() {
            String::new()
        } else {
            format!(
                " (inherited from position.k; add e.g. `k = {}` to this follower)",
                short((0.9 * bound * 1e4).floor() / 1e4)
            )
        };
        c.fail(
            FieldPath::follower(i).key("k"),
            format!(
                "Eq. 22 requires k < (alpha - tau_max_eso)/(2 d vmax) = ({} - {})/(2*{}*{}) = {} \
                 for in-degree d = {}, got {}{}",
                gains.alpha,
                gains.tau_max_eso,
                d,
                gains.vmax,
                short(bound),
                d,
                k,
                origin
            ),
        );
    }
}

fn check_spacing(
    c: &mut Checker<'_>,
    followers: &[RawFollower],
    get: impl Fn(&RawFollower) -> [f64; 3],
    key: &str,
    what: &str,
) {
    for i in 0..followers.len() {
        for j in 0..i {
            let (a, b) = (get(&followers[i]), get(&followers[j]));
            let dist =
                ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
            if dist < MIN_SLOT_SPACING {
                c.fail(
                    FieldPath::follower(i).key(key),
                    format!(
                        "{what} ({key}) of {} and {} (follower[{j}]) are {} m apart, closer than \
                         the {MIN_SLOT_SPACING} m minimum",
                        followers[i].name,
                        followers[j].name,
                        short(dist)
                    ),
                );
                break;
            }
        }
    }
}

/// Checks `[network]` and its `[[network.edge]]` overrides and resolves them (names into
/// indices, milliseconds into ticks, overrides merged over the table's values).
fn check_network(c: &mut Checker<'_>, raw: &RawFile, nbrs: &[Vec<Neighbour>]) -> NetworkSettings {
    let net: &RawNetwork = &raw.network;
    let dt = raw.scenario.dt;
    let ticks = (raw.scenario.duration / dt).round() as u64;
    let base = FieldPath::keys(&["network"]);
    let default = resolve_impairment(c, &base, &net.impairment(), &Impairment::NONE, dt, ticks);
    let index: HashMap<&str, usize> = raw
        .follower
        .iter()
        .enumerate()
        .map(|(i, f)| (f.name.as_str(), i))
        .collect();
    let mut edges: Vec<EdgeOverride> = Vec::new();
    for (n, e) in net.edge.iter().enumerate() {
        let fp = base.clone().key("edge").index(n);
        let from = if e.from == "leader" {
            Some(Neighbour::Leader)
        } else if let Some(&j) = index.get(e.from.as_str()) {
            Some(Neighbour::Follower(j))
        } else {
            c.fail(
                fp.clone().key("from"),
                format!(
                    "unknown vehicle {:?} (known: {})",
                    e.from,
                    known_list(&raw.follower)
                ),
            );
            None
        };
        let to = match index.get(e.to.as_str()) {
            Some(&i) => Some(i),
            None => {
                c.fail(
                    fp.clone().key("to"),
                    format!(
                        "unknown follower {:?} (an edge ends at a follower; known: {})",
                        e.to,
                        known_list(&raw.follower)
                    ),
                );
                None
            }
        };
        let inherited = match from {
            Some(Neighbour::Leader) if !net.leader => Impairment::NONE,
            _ => default,
        };
        let impairment = resolve_impairment(c, &fp, &e.impairment(), &inherited, dt, ticks);
        let (Some(from), Some(to)) = (from, to) else {
            continue;
        };
        if !nbrs[to].contains(&from) {
            c.fail(
                fp.clone().key("to"),
                format!(
                    "the edge {} -> {} is not in the graph: {} does not list {:?} in its \
                     neighbours",
                    e.from, e.to, e.to, e.from
                ),
            );
            continue;
        }
        if let Some(first) = edges.iter().position(|x| x.from == from && x.to == to) {
            c.fail(
                fp.clone().key("to"),
                format!(
                    "duplicate override of the edge {} -> {} (also network.edge[{first}])",
                    e.from, e.to
                ),
            );
            continue;
        }
        edges.push(EdgeOverride {
            from,
            to,
            impairment,
        });
    }
    let mut start_tick = 0;
    let sf = base.clone().key("start_s");
    if c.finite(sf.clone(), net.start_s) {
        let n = net.start_s / dt;
        if net.start_s < 0.0 || n >= ticks as f64 {
            c.fail(
                sf,
                format!(
                    "must be in [0, duration = {} s), got {}",
                    raw.scenario.duration, net.start_s
                ),
            );
        } else if (n - n.round()).abs() > 1e-6 * n.max(1.0) {
            c.fail(
                sf,
                format!(
                    "must be a whole number of ticks (dt = {} s), got {}",
                    dt, net.start_s
                ),
            );
        } else {
            start_tick = n.round() as u64;
        }
    }
    NetworkSettings {
        seed: net.seed,
        impair_leader: net.leader,
        start_tick,
        default,
        edges,
    }
}

/// Checks the impairment keys at `fp` and merges them over `inherited`.
fn resolve_impairment(
    c: &mut Checker<'_>,
    fp: &FieldPath,
    raw: &RawImpairment,
    inherited: &Impairment,
    dt: f64,
    ticks: u64,
) -> Impairment {
    let mut out = *inherited;
    match (raw.delay_ms, raw.delay_ticks) {
        (Some(_), Some(_)) => c.fail(
            fp.clone().key("delay_ticks"),
            "give the fixed delay either as delay_ms or as delay_ticks, not both",
        ),
        (Some(ms), None) => {
            let f = fp.clone().key("delay_ms");
            if c.finite(f.clone(), ms) {
                let n = ms / 1e3 / dt;
                if ms < 0.0 {
                    c.fail(f, format!("must be >= 0 ms, got {ms}"));
                } else if (n - n.round()).abs() > 1e-6 * n.max(1.0) {
                    c.fail(
                        f,
                        format!(
                            "must be a whole number of ticks: {ms} ms / dt = {} ticks (dt = {} ms)",
                            short(n),
                            short(dt * 1e3)
                        ),
                    );
                } else {
                    out.delay_ticks = n.round() as u64;
                }
            }
        }
        (None, Some(n)) => out.delay_ticks = n,
        (None, None) => {}
    }
    let delay_field = if raw.delay_ticks.is_some() {
        fp.clone().key("delay_ticks")
    } else {
        fp.clone().key("delay_ms")
    };
    if let Some(j) = raw.jitter {
        let jf = fp.clone().key("jitter");
        let nn = |c: &mut Checker<'_>, key: &str, v: f64| {
            c.non_negative(jf.clone().key(key), v, "a time in ms")
        };
        match j {
            Jitter::None => {}
            Jitter::Uniform { min_ms, max_ms } => {
                nn(c, "min_ms", min_ms);
                nn(c, "max_ms", max_ms);
                if min_ms.is_finite() && max_ms.is_finite() && max_ms < min_ms {
                    c.fail(
                        jf.clone().key("max_ms"),
                        format!("must be >= min_ms = {min_ms}, got {max_ms}"),
                    );
                }
            }
            Jitter::Exponential { mean_ms } => {
                c.positive(jf.clone().key("mean_ms"), mean_ms, "a mean delay in ms")
            }
            Jitter::Normal { mean_ms, std_ms } => {
                nn(c, "mean_ms", mean_ms);
                nn(c, "std_ms", std_ms);
            }
        }
        out.jitter = j;
    }
    if let Some(p) = raw.loss {
        probability(c, fp.clone().key("loss"), p);
        out.loss = p;
    }
    if let Some(b) = raw.burst {
        let bf = fp.clone().key("burst");
        let GilbertElliott {
            p_gb,
            p_bg,
            loss_good,
            loss_bad,
        } = b;
        probability(c, bf.clone().key("p_gb"), p_gb);
        probability(c, bf.clone().key("p_bg"), p_bg);
        probability(c, bf.clone().key("loss_good"), loss_good);
        probability(c, bf.clone().key("loss_bad"), loss_bad);
        out.burst = Some(b);
    }
    // A share that cannot arrive within the run is a mistake (e.g. seconds given as ms).
    let jitter_ticks = out.jitter.typical_ms() / 1e3 / dt;
    let longest = out.delay_ticks as f64
        + if jitter_ticks.is_finite() {
            jitter_ticks
        } else {
            0.0
        };
    if ticks > 0 && longest >= ticks as f64 {
        c.fail(
            delay_field,
            format!(
                "the delay ({} ticks fixed + {} ticks {} jitter) is not shorter than the run \
                 ({ticks} ticks): no share would ever arrive",
                out.delay_ticks,
                short(jitter_ticks),
                out.jitter.name()
            ),
        );
    }
    out
}

/// A probability: finite and in `[0, 1]`.
fn probability(c: &mut Checker<'_>, field: FieldPath, p: f64) {
    if c.finite(field.clone(), p) && !(0.0..=1.0).contains(&p) {
        c.fail(field, format!("a probability must be in [0, 1], got {p}"));
    }
}
