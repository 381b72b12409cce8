//! The 3-D view: `/tf` transforms and `/scene` entities, shared by the recorder and the live
//! server.
//!
//! Frames: `world` (the scenario's inertial frame, z up), `leader` (the virtual leader P_d),
//! `<follower>` (each vehicle's body: position P, attitude from the Euler angles Theta) and
//! `<follower>/target` (its formation slot P_d + Delta_i, no rotation).

use foxglove::messages::{
    line_primitive, ArrowPrimitive, Color, CubePrimitive, CylinderPrimitive, FrameTransform,
    FrameTransforms, LinePrimitive, Point3, Pose, Quaternion, SceneEntity, SceneUpdate,
    SpherePrimitive, TextPrimitive, Timestamp, Vector3,
};
use ptswarm_scenario::Neighbour;

use crate::description::RunDescription;
use crate::schema::Status;

/// The root frame of every transform.
pub const WORLD_FRAME: &str = "world";
/// The virtual leader's frame.
pub const LEADER_FRAME: &str = "leader";

/// The frame of follower `name`'s formation target.
pub fn target_frame(name: &str) -> String {
    format!("{name}/target")
}

/// Quaternion of the Z-Y-X Euler angles `[phi, theta, psi]` (roll, pitch, yaw), the
/// convention of the model (`R = Rz(psi) Ry(theta) Rx(phi)`).
pub fn quaternion_from_euler(theta: [f64; 3]) -> Quaternion {
    let (sr, cr) = (theta[0] * 0.5).sin_cos();
    let (sp, cp) = (theta[1] * 0.5).sin_cos();
    let (sy, cy) = (theta[2] * 0.5).sin_cos();
    Quaternion {
        w: cr * cp * cy + sr * sp * sy,
        x: sr * cp * cy - cr * sp * sy,
        y: cr * sp * cy + sr * cp * sy,
        z: cr * cp * sy - sr * sp * cy,
    }
}

const IDENTITY: Quaternion = Quaternion {
    x: 0.0,
    y: 0.0,
    z: 0.0,
    w: 1.0,
};

fn v3(p: [f64; 3]) -> Vector3 {
    Vector3 {
        x: p[0],
        y: p[1],
        z: p[2],
    }
}

fn p3(p: [f64; 3]) -> Point3 {
    Point3 {
        x: p[0],
        y: p[1],
        z: p[2],
    }
}

fn transform(ts: Timestamp, child: String, p: [f64; 3], q: Quaternion) -> FrameTransform {
    FrameTransform {
        timestamp: Some(ts),
        parent_frame_id: WORLD_FRAME.to_string(),
        child_frame_id: child,
        translation: Some(v3(p)),
        rotation: Some(q),
    }
}

/// One vehicle's pose for [`frame_transforms`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehiclePose {
    /// Position (m).
    pub p: [f64; 3],
    /// Euler angles (rad); `None` = unknown (live telemetry carries positions only).
    pub theta: Option<[f64; 3]>,
    /// Formation target (m); `None` = unknown.
    pub target: Option<[f64; 3]>,
}

/// The `/tf` message of one tick: world → leader (when known), world → each follower,
/// world → each follower's target (when known).
pub fn frame_transforms(
    ts: Timestamp,
    names: &[String],
    leader_p: Option<[f64; 3]>,
    vehicles: &[VehiclePose],
) -> FrameTransforms {
    let mut transforms = Vec::with_capacity(1 + 2 * vehicles.len());
    if let Some(lp) = leader_p {
        transforms.push(transform(ts, LEADER_FRAME.to_string(), lp, IDENTITY));
    }
    for (name, v) in names.iter().zip(vehicles) {
        let q = v.theta.map_or(IDENTITY, quaternion_from_euler);
        transforms.push(transform(ts, name.clone(), v.p, q));
        if let Some(target) = v.target {
            transforms.push(transform(ts, target_frame(name), target, IDENTITY));
        }
    }
    FrameTransforms { transforms }
}

/// The colour of a status: green healthy, red lost (failsafe applied), orange cut off.
pub fn status_color(status: Status, alpha: f64) -> Color {
    let (r, g, b) = match status {
        Status::Active => (0.2, 0.8, 0.3),
        Status::Lost => (0.9, 0.15, 0.1),
        Status::CutOff => (1.0, 0.6, 0.0),
    };
    Color { r, g, b, a: alpha }
}

const LEADER_COLOR: Color = Color {
    r: 1.0,
    g: 0.85,
    b: 0.1,
    a: 1.0,
};

fn pose_at(p: [f64; 3]) -> Option<Pose> {
    Some(Pose {
        position: Some(v3(p)),
        orientation: Some(IDENTITY),
    })
}

/// The state of the scene that changes over a run: the leader's path so far and whether the
/// leader is lost (from fault records).
#[derive(Debug, Clone, Default)]
pub struct SceneState {
    leader_path: Vec<Point3>,
    /// True after a "leader" fault without a later rejoin.
    pub leader_lost: bool,
}

/// At most this many points are kept in the drawn leader path (older halves are thinned).
pub const MAX_PATH_POINTS: usize = 2_000;

impl SceneState {
    /// Appends a point to the leader's path (thinning it to [`MAX_PATH_POINTS`]).
    pub fn push_leader(&mut self, p: [f64; 3]) {
        if self.leader_path.len() >= MAX_PATH_POINTS {
            let kept: Vec<Point3> = self.leader_path.iter().step_by(2).cloned().collect();
            self.leader_path = kept;
        }
        self.leader_path.push(p3(p));
    }

    /// The complete `/scene` of one instant: every entity, so a seek in Foxglove (which
    /// replays the last message of a topic) shows the right picture.
    ///
    /// `positions` are the world positions of the vehicles (for the graph's lines),
    /// `with_targets` draws each target as a ghost.
    pub fn update(
        &self,
        ts: Timestamp,
        desc: &RunDescription,
        leader_p: Option<[f64; 3]>,
        positions: &[[f64; 3]],
        status: &[Status],
        with_targets: bool,
    ) -> SceneUpdate {
        let mut entities = Vec::with_capacity(2 * desc.followers.len() + 3);
        let a = desc.arm * std::f64::consts::FRAC_1_SQRT_2;
        for (i, name) in desc.followers.iter().enumerate() {
            let st = status.get(i).copied().unwrap_or_default();
            entities.push(vehicle_entity(ts, name, a, status_color(st, 1.0), st));
            if with_targets {
                entities.push(SceneEntity {
                    timestamp: Some(ts),
                    frame_id: target_frame(name),
                    id: format!("target/{name}"),
                    frame_locked: true,
                    spheres: vec![SpherePrimitive {
                        pose: pose_at([0.0; 3]),
                        size: Some(v3([0.35; 3])),
                        color: Some(status_color(st, 0.25)),
                    }],
                    ..SceneEntity::default()
                });
            }
        }
        if leader_p.is_some() {
            let c = if self.leader_lost {
                status_color(Status::Lost, 1.0)
            } else {
                LEADER_COLOR
            };
            entities.push(SceneEntity {
                timestamp: Some(ts),
                frame_id: LEADER_FRAME.to_string(),
                id: "leader".to_string(),
                frame_locked: true,
                spheres: vec![SpherePrimitive {
                    pose: pose_at([0.0; 3]),
                    size: Some(v3([0.3; 3])),
                    color: Some(c),
                }],
                texts: vec![label("leader", c)],
                ..SceneEntity::default()
            });
        }
        entities.push(self.graph_entity(ts, desc, leader_p, positions, status));
        if !self.leader_path.is_empty() {
            entities.push(SceneEntity {
                timestamp: Some(ts),
                frame_id: WORLD_FRAME.to_string(),
                id: "leader_path".to_string(),
                lines: vec![LinePrimitive {
                    r#type: line_primitive::Type::LineStrip as i32,
                    pose: pose_at([0.0; 3]),
                    thickness: 2.0,
                    scale_invariant: true,
                    points: self.leader_path.clone(),
                    color: Some(Color {
                        a: 0.6,
                        ..LEADER_COLOR
                    }),
                    ..LinePrimitive::default()
                }],
                ..SceneEntity::default()
            });
        }
        SceneUpdate {
            deletions: Vec::new(),
            entities,
        }
    }

    /// The communication graph: one line from each in-neighbour to the follower, coloured by
    /// the worse state of its two ends.
    fn graph_entity(
        &self,
        ts: Timestamp,
        desc: &RunDescription,
        leader_p: Option<[f64; 3]>,
        positions: &[[f64; 3]],
        status: &[Status],
    ) -> SceneEntity {
        let mut points = Vec::new();
        let mut colors = Vec::new();
        for (i, list) in desc.in_neighbours.iter().enumerate() {
            let Some(&to) = positions.get(i) else {
                continue;
            };
            let st_i = status.get(i).copied().unwrap_or_default();
            for n in list {
                let (from, st_j) = match *n {
                    Neighbour::Leader => match leader_p {
                        Some(lp) if self.leader_lost => (lp, Status::Lost),
                        Some(lp) => (lp, Status::Active),
                        None => continue,
                    },
                    Neighbour::Follower(j) => match positions.get(j) {
                        Some(p) => (*p, status.get(j).copied().unwrap_or_default()),
                        None => continue,
                    },
                };
                let c = status_color(worse(st_i, st_j), 0.8);
                points.push(p3(from));
                points.push(p3(to));
                colors.push(c);
                colors.push(c);
            }
        }
        SceneEntity {
            timestamp: Some(ts),
            frame_id: WORLD_FRAME.to_string(),
            id: "graph".to_string(),
            lines: vec![LinePrimitive {
                r#type: line_primitive::Type::LineList as i32,
                pose: pose_at([0.0; 3]),
                thickness: 3.0,
                scale_invariant: true,
                points,
                colors,
                ..LinePrimitive::default()
            }],
            ..SceneEntity::default()
        }
    }
}

fn worse(a: Status, b: Status) -> Status {
    let rank = |s| match s {
        Status::Active => 0,
        Status::CutOff => 1,
        Status::Lost => 2,
    };
    if rank(a) >= rank(b) {
        a
    } else {
        b
    }
}

fn label(text: &str, color: Color) -> TextPrimitive {
    TextPrimitive {
        pose: pose_at([0.0, 0.0, 0.4]),
        billboard: true,
        font_size: 14.0,
        scale_invariant: true,
        color: Some(color),
        text: text.to_string(),
    }
}

/// A quadrotor in its body frame: a central body, four rotors at the X-configuration arm
/// positions, an arrow along the body x axis (heading) and its name.
fn vehicle_entity(ts: Timestamp, name: &str, a: f64, color: Color, st: Status) -> SceneEntity {
    let rotor = |x: f64, y: f64| CylinderPrimitive {
        pose: pose_at([x, y, 0.03]),
        size: Some(v3([0.16, 0.16, 0.01])),
        bottom_scale: 1.0,
        top_scale: 1.0,
        color: Some(Color { a: 0.8, ..color }),
    };
    let arm = LinePrimitive {
        r#type: line_primitive::Type::LineList as i32,
        pose: pose_at([0.0; 3]),
        thickness: 0.02,
        scale_invariant: false,
        points: vec![
            p3([a, a, 0.0]),
            p3([-a, -a, 0.0]),
            p3([a, -a, 0.0]),
            p3([-a, a, 0.0]),
        ],
        color: Some(Color {
            r: 0.2,
            g: 0.2,
            b: 0.2,
            a: 1.0,
        }),
        ..LinePrimitive::default()
    };
    SceneEntity {
        timestamp: Some(ts),
        frame_id: name.to_string(),
        id: format!("vehicle/{name}"),
        frame_locked: true,
        cubes: vec![CubePrimitive {
            pose: pose_at([0.0; 3]),
            size: Some(v3([0.12, 0.12, 0.05])),
            color: Some(color),
        }],
        cylinders: vec![rotor(a, a), rotor(-a, a), rotor(-a, -a), rotor(a, -a)],
        lines: vec![arm],
        arrows: vec![ArrowPrimitive {
            pose: pose_at([0.0; 3]),
            shaft_length: 0.3,
            shaft_diameter: 0.02,
            head_length: 0.08,
            head_diameter: 0.05,
            color: Some(color),
        }],
        texts: vec![label(&format!("{name} ({})", short(st)), color)],
        ..SceneEntity::default()
    }
}

fn short(st: Status) -> &'static str {
    match st {
        Status::Active => "ok",
        Status::Lost => "lost",
        Status::CutOff => "cut off",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quaternion_is_unit_and_matches_pure_yaw() {
        let q = quaternion_from_euler([0.0, 0.0, std::f64::consts::FRAC_PI_2]);
        let h = std::f64::consts::FRAC_PI_4;
        assert!((q.w - h.cos()).abs() < 1e-15 && (q.z - h.sin()).abs() < 1e-15);
        assert_eq!((q.x, q.y), (0.0, 0.0));
        let q = quaternion_from_euler([0.3, -0.2, 1.1]);
        let n = q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z;
        assert!((n - 1.0).abs() < 1e-12);
    }

    #[test]
    fn graph_lines_take_the_worse_colour_of_their_ends() {
        let desc = RunDescription {
            scenario: "t".into(),
            mode: "sim".into(),
            protocol: "proposed".into(),
            run_id: "sim".into(),
            dt: 0.001,
            followers: vec!["F1".into(), "F2".into()],
            in_neighbours: vec![vec![Neighbour::Leader], vec![Neighbour::Follower(0)]],
            arm: 0.225,
        };
        let state = SceneState::default();
        let ts = Timestamp::new(0, 0);
        let up = state.update(
            ts,
            &desc,
            Some([0.0; 3]),
            &[[1.0, 0.0, 0.0], [2.0, 0.0, 0.0]],
            &[Status::Active, Status::Lost],
            true,
        );
        let graph = up.entities.iter().find(|e| e.id == "graph").unwrap();
        let line = &graph.lines[0];
        assert_eq!(line.points.len(), 4);
        assert_eq!(line.colors[0], status_color(Status::Active, 0.8));
        assert_eq!(line.colors[2], status_color(Status::Lost, 0.8));
        assert_eq!(line.points[2].x, 1.0);
        assert_eq!(line.points[3].x, 2.0);
        // Two vehicles, two ghosts, the leader and the graph (no path yet).
        assert_eq!(up.entities.len(), 6);
    }
}
