//! A generator for a scene like the paper's Figure 4: a seated character at a desk with a
//! detailed monitor and keyboard, a thermos and a teacup, 30,000+ triangles.
//!
//! The layout follows the shared `desk.json` (same arm, shoulder, torso, desk top, and the
//! thermos and teacup where that file has boxes for them), in the format's frame (x forward,
//! y left, z up). Curved objects are meshes of revolution, the teacup's handle a torus, the
//! keyboard one mesh of individual keys; every mesh is closed and written in world
//! coordinates, as the format's `mesh` obstacles are. The generator is deterministic: the
//! committed `assets/scenes/desk30k.json` is what [`desk30k`] writes.
//!
//! Two tasks, as in the paper: Task A reaches the thermos from rest ([`desk30k`]); Task B
//! goes from the thermos to the teacup ([`desk30k_task_b`]).

use std::f32::consts::{PI, TAU};
use std::sync::Arc;

use bevy::math::{DVec3, Quat, Vec3};

use super::{SceneFile, SceneGoal};
use crate::arm::{ArmModel, ArmPosture, ArmSide, IkGoal, ReachIk};
use crate::collision::{
    ArmCapsules, CollisionScene, ExactBackend, Obstacle, ObstacleKind, TriangleMesh,
};

/// The arm's shoulder, as in `desk.json`.
pub const SHOULDER: DVec3 = DVec3::new(0.0, -0.2, 1.05);

/// Task A's start: the arm at rest beside the body (as in `desk.json`).
pub const REST: ArmPosture = ArmPosture([0.0, 0.15, 0.0, 0.35, 0.0, 0.0, 0.0]);

/// Task A's goal: the wrist 0.10 m in front of the thermos.
pub const THERMOS_GOAL: DVec3 = DVec3::new(0.36, -0.40, 0.93);

/// Task B's goal: the wrist beside the teacup's handle.
pub const TEACUP_GOAL: DVec3 = DVec3::new(0.28, -0.36, 0.86);

/// Goal tolerance of both tasks (m).
pub const GOAL_TOLERANCE: f64 = 0.01;

/// Height of the desk's top surface.
const DESK_SURFACE: f32 = 0.74;

/// A mesh under construction (world coordinates).
#[derive(Default)]
struct MeshBuilder {
    vertices: Vec<Vec3>,
    triangles: Vec<[u32; 3]>,
}

impl MeshBuilder {
    /// Adds a vertex, rounded to 10 µm so the written file stays compact (shortest float
    /// text of a rounded value is short).
    fn vertex(&mut self, p: Vec3) -> u32 {
        self.vertices.push((p * 1e5).round() / 1e5);
        self.vertices.len() as u32 - 1
    }

    fn quad(&mut self, a: u32, b: u32, c: u32, d: u32) {
        self.triangles.push([a, b, c]);
        self.triangles.push([a, c, d]);
    }

    /// A solid of revolution about the vertical axis through `base`: `profile` is a list of
    /// `(radius, height)` from the bottom pole to the top pole (radius 0 at both ends, so the
    /// solid is closed), `segments` around. `scale` stretches the radius per axis (x, y) for
    /// elliptical shapes.
    fn revolve(&mut self, base: Vec3, profile: &[(f32, f32)], segments: u32, scale: (f32, f32)) {
        let mut rings: Vec<Vec<u32>> = Vec::new();
        for &(r, h) in profile {
            if r <= 0.0 {
                rings.push(vec![self.vertex(base + Vec3::new(0.0, 0.0, h))]);
            } else {
                let ring = (0..segments)
                    .map(|k| {
                        let a = TAU * k as f32 / segments as f32;
                        self.vertex(
                            base + Vec3::new(r * scale.0 * a.cos(), r * scale.1 * a.sin(), h),
                        )
                    })
                    .collect();
                rings.push(ring);
            }
        }
        for w in rings.windows(2) {
            let (lo, hi) = (&w[0], &w[1]);
            for k in 0..segments as usize {
                let k1 = (k + 1) % segments as usize;
                match (lo.len(), hi.len()) {
                    (1, 1) => {}
                    (1, _) => self.triangles.push([lo[0], hi[k1], hi[k]]),
                    (_, 1) => self.triangles.push([lo[k], lo[k1], hi[0]]),
                    _ => self.quad(lo[k], lo[k1], hi[k1], hi[k]),
                }
            }
        }
    }

    /// A torus around `center`, its ring in the plane spanned by `u` and `v`.
    fn torus(&mut self, center: Vec3, plane: (Vec3, Vec3), radii: (f32, f32), n: u32, m: u32) {
        let (u, v) = plane;
        let (major, minor) = radii;
        let w = u.cross(v).normalize();
        let first = self.vertices.len() as u32;
        for i in 0..n {
            let a = TAU * i as f32 / n as f32;
            let radial = u * a.cos() + v * a.sin();
            for j in 0..m {
                let b = TAU * j as f32 / m as f32;
                self.vertex(center + radial * (major + minor * b.cos()) + w * (minor * b.sin()));
            }
        }
        let idx = |i: u32, j: u32| first + (i % n) * m + (j % m);
        for i in 0..n {
            for j in 0..m {
                self.quad(idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1));
            }
        }
    }

    /// A box whose six faces are `nx × ny × nz` grids, centred at `center`, rotated by `rot`.
    fn grid_box(&mut self, center: Vec3, half: Vec3, rot: Quat, n: [u32; 3]) {
        // Each face: its normal axis, the two in-plane axes, and the grid counts along them.
        for (axis, sign) in [
            (0, 1.0),
            (0, -1.0),
            (1, 1.0),
            (1, -1.0),
            (2, 1.0),
            (2, -1.0),
        ] {
            let (a, b) = ((axis + 1) % 3, (axis + 2) % 3);
            let (na, nb) = (n[a], n[b]);
            let first = self.vertices.len() as u32;
            for j in 0..=nb {
                for i in 0..=na {
                    let mut p = Vec3::ZERO;
                    p[axis] = sign * half[axis];
                    p[a] = half[a] * (2.0 * i as f32 / na as f32 - 1.0);
                    p[b] = half[b] * (2.0 * j as f32 / nb as f32 - 1.0);
                    self.vertex(center + rot * p);
                }
            }
            let idx = |i: u32, j: u32| first + j * (na + 1) + i;
            for j in 0..nb {
                for i in 0..na {
                    // (a, b, axis) is right-handed, so counter-clockwise in (a, b) faces +axis.
                    if sign > 0.0 {
                        self.quad(idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1));
                    } else {
                        self.quad(idx(i, j), idx(i, j + 1), idx(i + 1, j + 1), idx(i + 1, j));
                    }
                }
            }
        }
    }

    /// A keycap: a frustum from a `bottom` footprint to a smaller `top`, rounded by a
    /// slightly domed, subdivided top face.
    fn keycap(&mut self, base: Vec3, bottom: (f32, f32), top: (f32, f32), height: f32) {
        let (bx, by) = (bottom.0 * 0.5, bottom.1 * 0.5);
        let (tx, ty) = (top.0 * 0.5, top.1 * 0.5);
        // Bottom corners, then a 3×3 grid of top vertices (dished by 0.8 mm in the middle).
        let b: Vec<u32> = [(-bx, -by), (bx, -by), (bx, by), (-bx, by)]
            .iter()
            .map(|&(x, y)| self.vertex(base + Vec3::new(x, y, 0.0)))
            .collect();
        let mut grid = [[0u32; 3]; 3];
        for (j, row) in grid.iter_mut().enumerate() {
            for (i, cell) in row.iter_mut().enumerate() {
                let (u, v) = (i as f32 - 1.0, j as f32 - 1.0);
                let dish = if i == 1 && j == 1 { 0.0008 } else { 0.0 };
                *cell = self.vertex(base + Vec3::new(u * tx, v * ty, height - dish));
            }
        }
        self.quad(b[0], b[3], b[2], b[1]);
        for j in 0..2 {
            for i in 0..2 {
                self.quad(
                    grid[j][i],
                    grid[j][i + 1],
                    grid[j + 1][i + 1],
                    grid[j + 1][i],
                );
            }
        }
        // Sides: bottom edge to the matching top-grid border.
        let ring_top = [
            grid[0][0], grid[0][1], grid[0][2], grid[1][2], grid[2][2], grid[2][1], grid[2][0],
            grid[1][0],
        ];
        for side in 0..4 {
            let (b0, b1) = (b[side], b[(side + 1) % 4]);
            let t0 = ring_top[2 * side];
            let tm = ring_top[2 * side + 1];
            let t1 = ring_top[(2 * side + 2) % 8];
            self.triangles.push([b0, b1, tm]);
            self.triangles.push([b0, tm, t0]);
            self.triangles.push([b1, t1, tm]);
        }
    }

    fn obstacle(self, name: &str, kind: ObstacleKind) -> Obstacle {
        Obstacle::mesh(Arc::new(
            TriangleMesh::new(self.vertices, self.triangles)
                .expect("generated indices are in range"),
        ))
        .with_name(name)
        .with_kind(kind)
    }
}

fn primitive_box(name: &str, kind: ObstacleKind, center: Vec3, half: Vec3) -> Obstacle {
    Obstacle::cuboid(half)
        .with_name(name)
        .with_kind(kind)
        .with_translation(center)
}

/// The obstacles of the Figure 4 scene, in the file's frame.
pub fn obstacles() -> Vec<Obstacle> {
    use ObstacleKind::{Body, Environment as Env};
    let mut out = vec![
        primitive_box(
            "torso",
            Body,
            Vec3::new(-0.02, 0.0, 0.8),
            Vec3::new(0.1, 0.12, 0.3),
        ),
        Obstacle::sphere(0.1)
            .with_name("head")
            .body()
            .with_translation(Vec3::new(-0.01, 0.0, 1.3)),
        primitive_box(
            "desk_top",
            Env,
            Vec3::new(0.55, -0.05, 0.72),
            Vec3::new(0.35, 0.7, 0.02),
        ),
    ];
    for (i, (x, y)) in [(0.25, -0.7), (0.85, -0.7), (0.25, 0.6), (0.85, 0.6)]
        .into_iter()
        .enumerate()
    {
        out.push(primitive_box(
            &format!("desk_leg_{i}"),
            Env,
            Vec3::new(x, y, 0.35),
            Vec3::new(0.025, 0.025, 0.35),
        ));
    }
    out.extend(monitor());
    out.extend(keyboard());
    out.extend(thermos());
    out.extend(teacup());
    out
}

/// Bezel, screen panel, back housing, stand neck and base of the monitor (as in `desk.json`,
/// centred at x = 0.78, y = −0.05, screen centre at z = 1.0).
fn monitor() -> Vec<Obstacle> {
    let env = ObstacleKind::Environment;
    let (cx, cy, cz) = (0.78f32, -0.05f32, 1.0f32);
    // Bezel: four bars framing the screen, each a finely gridded box (rounded look in
    // rendering comes from the grid's shading; collision sees the exact boxes).
    let mut bezel = MeshBuilder::default();
    let (w, h, t, d) = (0.28f32, 0.17f32, 0.018f32, 0.015f32);
    bezel.grid_box(
        Vec3::new(cx - 0.01, cy, cz + h - t * 0.5),
        Vec3::new(d, w, t * 0.5),
        Quat::IDENTITY,
        [2, 40, 2],
    );
    bezel.grid_box(
        Vec3::new(cx - 0.01, cy, cz - h + t * 0.5),
        Vec3::new(d, w, t * 0.5),
        Quat::IDENTITY,
        [2, 40, 2],
    );
    for side in [-1.0f32, 1.0] {
        bezel.grid_box(
            Vec3::new(cx - 0.01, cy + side * (w - t * 0.5), cz),
            Vec3::new(d, t * 0.5, h - t),
            Quat::IDENTITY,
            [2, 2, 24],
        );
    }
    // Screen panel inside the bezel, slightly recessed.
    let mut screen = MeshBuilder::default();
    screen.grid_box(
        Vec3::new(cx - 0.004, cy, cz),
        Vec3::new(0.006, w - t - 0.0005, h - t - 0.0005),
        Quat::IDENTITY,
        [2, 40, 24],
    );
    // Back housing: a tapered shell behind the panel, a squashed solid of revolution about
    // the x axis (built about z, then rotated).
    let mut housing = MeshBuilder::default();
    // Widest at the front (a flat disc behind the panel), tapering to a flat back.
    let profile: Vec<(f32, f32)> = std::iter::once((0.0, 0.0))
        .chain((0..=16).map(|i| {
            let s = i as f32 / 16.0;
            (0.18 * (1.0 - 0.55 * s * s), 0.07 * s)
        }))
        .chain(std::iter::once((0.0, 0.07)))
        .collect();
    housing.revolve(Vec3::ZERO, &profile, 96, (1.4, 0.8));
    let rot = Quat::from_rotation_y(PI / 2.0) * Quat::from_rotation_z(PI / 2.0);
    for v in &mut housing.vertices {
        *v = ((Vec3::new(cx + 0.006, cy, cz) + rot * *v) * 1e5).round() / 1e5;
    }
    // Stand neck: an elliptic column from the base to the housing.
    let mut neck = MeshBuilder::default();
    let neck_profile: Vec<(f32, f32)> = std::iter::once((0.0, 0.0))
        .chain((0..=12).map(|i| (0.025, 0.27 * i as f32 / 12.0)))
        .chain(std::iter::once((0.0, 0.27)))
        .collect();
    neck.revolve(
        Vec3::new(cx + 0.05, cy, DESK_SURFACE + 0.012),
        &neck_profile,
        48,
        (0.8, 1.6),
    );
    // Base: a flat elliptic disc with a rounded rim.
    let mut base = MeshBuilder::default();
    let base_profile: Vec<(f32, f32)> = std::iter::once((0.0, 0.0))
        .chain((0..=10).map(|i| {
            let a = PI * i as f32 / 10.0 - PI / 2.0;
            (0.11 + 0.006 * a.cos(), 0.006 + 0.006 * a.sin())
        }))
        .chain(std::iter::once((0.0, 0.012)))
        .collect();
    base.revolve(
        Vec3::new(cx + 0.04, cy, DESK_SURFACE),
        &base_profile,
        64,
        (0.8, 1.2),
    );
    vec![
        bezel.obstacle("monitor_bezel", env),
        screen.obstacle("monitor_screen", env),
        housing.obstacle("monitor_housing", env),
        neck.obstacle("monitor_stand", env),
        base.obstacle("monitor_base", env),
    ]
}

/// The keyboard (as in `desk.json`: centre x = 0.4, y = 0.02): a case and six rows of
/// individual keycaps.
fn keyboard() -> Vec<Obstacle> {
    let env = ObstacleKind::Environment;
    let (cx, cy) = (0.4f32, 0.02f32);
    let case_top = DESK_SURFACE + 0.012;
    let mut case = MeshBuilder::default();
    case.grid_box(
        Vec3::new(cx, cy, DESK_SURFACE + 0.006),
        Vec3::new(0.08, 0.22, 0.006),
        Quat::IDENTITY,
        [8, 22, 1],
    );
    let mut keys = MeshBuilder::default();
    let pitch = 0.019f32;
    // Keys per row (in key units) for a full-size layout, rows from the front (−x) back.
    let rows: [&[f32]; 6] = [
        &[1.25, 1.25, 1.25, 6.25, 1.25, 1.25, 1.25, 1.25],
        &[2.25, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 2.75],
        &[
            1.75, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 2.25,
        ],
        &[
            1.5, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.5,
        ],
        &[
            1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 2.0,
        ],
        &[
            1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0,
        ],
    ];
    for (r, row) in rows.iter().enumerate() {
        let x = cx - 0.0575 + r as f32 * pitch * 1.0;
        let total: f32 = row.iter().sum();
        // Rows run along y; the arm is on the −y side, so lay keys from +y towards −y.
        let mut y = cy - 0.04 + total * pitch * 0.5;
        for &units in row.iter() {
            let width = units * pitch;
            let centre = y - width * 0.5;
            keys.keycap(
                Vec3::new(x, centre, case_top),
                (pitch - 0.002, width - 0.002),
                (pitch - 0.006, width - 0.006),
                0.008,
            );
            y -= width;
        }
    }
    // Numeric keypad to the left of the main block (+y side).
    for r in 0..5 {
        for c in 0..4 {
            keys.keycap(
                Vec3::new(
                    cx - 0.0575 + (r + 1) as f32 * pitch,
                    cy + 0.13 + c as f32 * pitch,
                    case_top,
                ),
                (pitch - 0.002, pitch - 0.002),
                (pitch - 0.006, pitch - 0.006),
                0.008,
            );
        }
    }
    vec![
        case.obstacle("keyboard_case", env),
        keys.obstacle("keyboard_keys", env),
    ]
}

/// The thermos (as in `desk.json`: centre x = 0.5, y = −0.38, 0.25 m tall, radius 0.04): a
/// body of revolution with a shoulder and a separate screw lid.
fn thermos() -> Vec<Obstacle> {
    let env = ObstacleKind::Environment;
    let base = Vec3::new(0.5, -0.38, DESK_SURFACE);
    let mut body = MeshBuilder::default();
    let mut profile = vec![(0.0, 0.0), (0.036, 0.0), (0.039, 0.002)];
    for i in 0..=24 {
        // Slight waist and ribbing along the body.
        let h = 0.005 + 0.18 * i as f32 / 24.0;
        let rib = if i % 6 == 3 { 0.0008 } else { 0.0 };
        profile.push((0.04 - 0.002 * (PI * i as f32 / 24.0).sin() + rib, h));
    }
    for i in 1..=8 {
        // Shoulder narrowing to the neck.
        let a = PI / 2.0 * i as f32 / 8.0;
        profile.push((0.03 + 0.01 * a.cos(), 0.185 + 0.02 * a.sin()));
    }
    profile.push((0.03, 0.215));
    profile.push((0.0, 0.215));
    body.revolve(base, &profile, 96, (1.0, 1.0));
    let mut lid = MeshBuilder::default();
    let mut lid_profile = vec![(0.0, 0.215), (0.033, 0.215)];
    for i in 0..=12 {
        let h = 0.216 + 0.028 * i as f32 / 12.0;
        let thread = if i % 2 == 0 { 0.034 } else { 0.0335 };
        lid_profile.push((thread, h));
    }
    for i in 1..=6 {
        let a = PI / 2.0 * i as f32 / 6.0;
        lid_profile.push((0.024 + 0.01 * a.cos(), 0.244 + 0.006 * a.sin()));
    }
    lid_profile.push((0.0, 0.25));
    lid.revolve(base, &lid_profile, 96, (1.0, 1.0));
    vec![
        body.obstacle("thermos", env),
        lid.obstacle("thermos_lid", env),
    ]
}

/// The teacup (as in `desk.json`: centre x = 0.36, y = −0.22, 0.09 m tall) on a saucer, with a
/// torus handle towards the arm (−y).
fn teacup() -> Vec<Obstacle> {
    let env = ObstacleKind::Environment;
    let base = Vec3::new(0.36, -0.22, DESK_SURFACE);
    let mut saucer = MeshBuilder::default();
    saucer.revolve(
        base,
        &[
            (0.0, 0.0),
            (0.04, 0.0),
            (0.06, 0.004),
            (0.075, 0.008),
            (0.077, 0.01),
            (0.074, 0.011),
            (0.058, 0.007),
            (0.04, 0.006),
            (0.0, 0.006),
        ],
        96,
        (1.0, 1.0),
    );
    let mut cup = MeshBuilder::default();
    // Outside from the foot up to the rim, then the inside back down: a closed solid shell.
    let mut profile = vec![(0.0, 0.006), (0.028, 0.006), (0.03, 0.012)];
    for i in 0..=14 {
        let s = i as f32 / 14.0;
        profile.push((0.03 + 0.015 * s.powf(0.7), 0.012 + 0.078 * s));
    }
    profile.push((0.0435, 0.0905));
    for i in (0..=12).rev() {
        let s = i as f32 / 12.0;
        profile.push((0.027 + 0.015 * s.powf(0.7) - 0.001, 0.018 + 0.07 * s));
    }
    profile.push((0.0, 0.018));
    cup.revolve(base, &profile, 96, (1.0, 1.0));
    let mut handle = MeshBuilder::default();
    handle.torus(
        base + Vec3::new(0.0, -0.052, 0.052),
        (Vec3::new(0.0, -1.0, 0.0), Vec3::Z),
        (0.018, 0.0045),
        48,
        20,
    );
    vec![
        saucer.obstacle("saucer", env),
        cup.obstacle("teacup", env),
        handle.obstacle("teacup_handle", env),
    ]
}

/// The arm of the scene: the shared scenes' right arm at the desk's shoulder.
pub fn arm() -> ArmModel {
    ArmModel::human(ArmSide::Right).with_shoulder(SHOULDER)
}

fn scene_file(name: &str, description: &str, start: ArmPosture, goal: DVec3) -> SceneFile {
    SceneFile {
        name: name.to_string(),
        description: description.to_string(),
        arm: arm(),
        obstacles: obstacles(),
        start,
        derived: None,
        goal: SceneGoal {
            wrist_position: goal,
            tolerance: GOAL_TOLERANCE,
            orientation: None,
        },
    }
}

/// Task A of the Figure 4 scene: from rest to the wrist 0.10 m in front of the thermos.
pub fn desk30k() -> SceneFile {
    scene_file(
        "desk30k",
        "Figure-4-like desk scene (30k+ triangles): seated character, desk, detailed monitor, \
         keyboard with individual keys, thermos, teacup. Task A: reach from rest to 0.10 m in \
         front of the thermos",
        REST,
        THERMOS_GOAL,
    )
}

/// Where the committed scene files live, relative to the crate root.
pub const TASK_A_PATH: &str = "assets/scenes/desk30k.json";

/// The committed Task B file, relative to the crate root.
pub const TASK_B_PATH: &str = "assets/scenes/desk30k_task_b.json";

/// Task B's start: the arm with its wrist at the thermos goal, as an IK solve there gives it,
/// choosing among the swivel angles (every 0.05 rad of the feasible ones) and a few wrist
/// flexions the posture with the largest exact clearance. Rounded to 1e-6 rad like the shared
/// scenes. `None` if no such posture is collision-free.
pub fn task_b_start() -> Option<ArmPosture> {
    let arm = arm();
    let scene = CollisionScene::from_obstacles(obstacles());
    let exact = ExactBackend::new(scene);
    let mut best: Option<(f32, ArmPosture)> = None;
    for flexion in [0.0, -0.4, 0.4, -0.8, 0.8] {
        let Ok(ik) = ReachIk::new(&arm, &IkGoal::Position(THERMOS_GOAL)) else {
            return None;
        };
        let ik = ik.with_hand_angles([0.0, flexion, 0.0]);
        for phi in ik.alternatives(ik.natural_swivel(), 0.05, 128) {
            let Some(q) = ik.feasible_posture(phi) else {
                continue;
            };
            let q = ArmPosture(q.0.map(|a| (a * 1e6).round() / 1e6));
            if !arm.within_limits(&q, 0.0) {
                continue;
            }
            let caps = ArmCapsules::from_pose(&arm.forward(&q), arm.link_radius);
            let c = exact.clearance(&caps);
            if c > 0.0 && best.is_none_or(|(b, _)| c > b) {
                best = Some((c, q));
            }
        }
    }
    best.map(|(_, q)| q)
}

/// Task B of the Figure 4 scene: from the thermos goal (`start`, a collision-free posture
/// with the wrist there, e.g. [`task_b_start`]) to the teacup's handle.
pub fn desk30k_task_b(start: ArmPosture) -> SceneFile {
    scene_file(
        "desk30k_task_b",
        "Figure-4-like desk scene (30k+ triangles), task B: from the thermos to beside the \
         teacup's handle",
        start,
        TEACUP_GOAL,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::collision::ObstacleShape;

    #[test]
    fn scene_has_thirty_thousand_triangles_and_is_deterministic() {
        let a = CollisionScene::from_obstacles(obstacles());
        assert!(a.triangle_count() >= 30_000, "{}", a.triangle_count());
        let b = obstacles();
        for (x, (_, y)) in b.iter().zip(a.iter()) {
            assert_eq!(x.name, y.name);
            if let (ObstacleShape::Mesh(p), ObstacleShape::Mesh(q)) = (&x.shape, &y.shape) {
                assert_eq!(p.vertices(), q.vertices());
                assert_eq!(p.triangles(), q.triangles());
            }
        }
    }

    #[test]
    fn every_mesh_is_closed_and_faces_outwards() {
        for o in obstacles() {
            let ObstacleShape::Mesh(m) = &o.shape else {
                continue;
            };
            // A solid to the collision code too (the bezel has edges where four faces meet).
            assert!(m.is_closed(), "{} is not closed", o.name);
            // Closed and consistently oriented: every directed edge appears once and its
            // reverse once.
            let mut edges = std::collections::HashMap::new();
            for t in m.triangles() {
                for k in 0..3 {
                    *edges.entry((t[k], t[(k + 1) % 3])).or_insert(0i32) += 1;
                }
            }
            let v = m.vertices();
            // Boxes built from grids duplicate seam vertices; compare seam edges by position.
            let key = |i: u32| {
                let p = v[i as usize] * 1e5;
                (p.x.round() as i64, p.y.round() as i64, p.z.round() as i64)
            };
            let mut geo = std::collections::HashMap::new();
            for (&(a, b), &n) in &edges {
                *geo.entry((key(a), key(b))).or_insert(0i32) += n;
            }
            for (&(a, b), &n) in &geo {
                assert_eq!(
                    geo.get(&(b, a)).copied().unwrap_or(0),
                    n,
                    "{}: open edge {a:?}-{b:?}",
                    o.name
                );
            }
            let volume: f32 = m
                .triangles()
                .iter()
                .map(|t| v[t[0] as usize].dot(v[t[1] as usize].cross(v[t[2] as usize])) / 6.0)
                .sum();
            assert!(volume > 0.0, "{} has volume {volume}", o.name);
        }
    }
}
