//! The obstacle scene: boxes, spheres and triangle meshes with poses and a spatial index.
//!
//! Every obstacle keeps its geometry in its local frame, shared through `Arc`: a mesh's BVH is
//! built once, at insertion, and a move only updates the pose and the world bounds. Queries
//! transform themselves into each obstacle's local frame. Boxes and spheres stay exact
//! primitives for the exact backend and also carry a tessellation (12 triangles, an
//! icosphere) for the depth backends, which only draw triangles.

use std::collections::HashMap;
use std::sync::Arc;

use bevy::math::{DVec3, Mat3, Mat3A, Quat, Vec3, Vec3A};
use bevy::reflect::Reflect;

use super::KindFilter;
use super::bvh::{Aabb, TriangleBvh};

/// What an obstacle is to the character.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Reflect)]
pub enum ObstacleKind {
    /// Part of the environment.
    #[default]
    Environment,
    /// Part of the character's own body (torso, head): self-collision.
    Body,
}

/// An indexed triangle mesh in the obstacle's local frame. Shared (`Arc`) so that moving an
/// obstacle never copies or rebuilds its geometry.
#[derive(Clone, Debug)]
pub struct TriangleMesh {
    vertices: Vec<Vec3>,
    triangles: Vec<[u32; 3]>,
    closed: bool,
}

impl TriangleMesh {
    /// A mesh from vertices and triangles; `None` if an index is out of range or a vertex is
    /// not finite.
    pub fn new(vertices: Vec<Vec3>, triangles: Vec<[u32; 3]>) -> Option<Self> {
        let n = vertices.len() as u32;
        if vertices.iter().any(|v| !v.is_finite()) || triangles.iter().flatten().any(|&i| i >= n) {
            return None;
        }
        let closed = is_closed(&vertices, &triangles);
        Some(Self {
            vertices,
            triangles,
            closed,
        })
    }

    /// Whether the mesh bounds a solid: every edge is shared by an even number of triangles
    /// (two, or four where parts touch along an edge, as the Figure-4 desk's monitor bezel
    /// does), which is what the ray-parity inside test needs; vertices within a millionth of
    /// the mesh's size of each other count as one (a mesh split at its corners for normals,
    /// as Bevy's `Cuboid` is, or at a seam a rounding apart, as its `Cylinder` is, is
    /// closed). A closed mesh is solid, so a point inside it is in
    /// collision; an open one (a plane, a single triangle, a mesh with a hole) is a surface
    /// of no thickness, which the arm must keep off but cannot be inside. Without this the
    /// exact backend's inside test (ray parity) took a skewed prism behind an open surface for
    /// solid, where the depth views see only the surface, and the two backends disagreed by
    /// up to 46 cm.
    pub fn is_closed(&self) -> bool {
        self.closed
    }

    /// The vertices (local frame).
    pub fn vertices(&self) -> &[Vec3] {
        &self.vertices
    }

    /// The triangles as vertex indices.
    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }
}

/// Whether every edge of `triangles` is shared by an even number of them, vertices within a
/// millionth of the mesh's size of each other taken as one and triangles with a repeated
/// vertex left out ([`TriangleMesh::is_closed`]).
///
/// Welding within a tolerance, not only where positions are equal to the bit: Bevy's
/// `Cylinder`, UV `Sphere`, `ConicalFrustum` and `Torus` meshes put their seam and pole
/// vertices a rounding apart (`sin(τ)` is 1.7·10⁻⁷ in `f32`), and with exact welding their
/// seams counted as open.
fn is_closed(vertices: &[Vec3], triangles: &[[u32; 3]]) -> bool {
    if triangles.is_empty() {
        return false;
    }
    let size = vertices
        .iter()
        .fold(0f32, |m, v| m.max(v.abs().max_element()));
    let tolerance = (size * 1e-6).max(f32::MIN_POSITIVE);
    // Cells of the tolerance's size: a vertex's twin lies in its cell or a neighbour.
    let cell = |v: Vec3| (v / tolerance).floor().as_ivec3();
    let mut grid: HashMap<bevy::math::IVec3, Vec<u32>> = HashMap::with_capacity(vertices.len());
    let canonical: Vec<u32> = vertices
        .iter()
        .enumerate()
        .map(|(i, &v)| {
            let c = cell(v);
            let mut twin = None;
            'search: for dx in -1..=1 {
                for dy in -1..=1 {
                    for dz in -1..=1 {
                        let key = c + bevy::math::IVec3::new(dx, dy, dz);
                        if let Some(found) = grid.get(&key).and_then(|ids| {
                            ids.iter()
                                .copied()
                                .find(|&j| vertices[j as usize].distance(v) <= tolerance)
                        }) {
                            twin = Some(found);
                            break 'search;
                        }
                    }
                }
            }
            twin.unwrap_or_else(|| {
                grid.entry(c).or_default().push(i as u32);
                i as u32
            })
        })
        .collect();
    let mut edges: HashMap<(u32, u32), u32> = HashMap::with_capacity(triangles.len() * 3 / 2);
    for t in triangles {
        let c = t.map(|i| canonical[i as usize]);
        if c[0] == c[1] || c[1] == c[2] || c[0] == c[2] {
            // No area and no edges of its own: it neither opens nor closes the surface.
            continue;
        }
        for (a, b) in [(c[0], c[1]), (c[1], c[2]), (c[2], c[0])] {
            *edges.entry((a.min(b), a.max(b))).or_insert(0) += 1;
        }
    }
    !edges.is_empty() && edges.values().all(|&n| n % 2 == 0)
}

/// An obstacle's geometry in its local frame.
#[derive(Clone, Debug)]
pub enum ObstacleShape {
    /// A box centred on the local origin.
    Box {
        /// Half the side lengths.
        half_extents: Vec3,
    },
    /// A sphere centred on the local origin.
    Sphere {
        /// Radius.
        radius: f32,
    },
    /// A triangle mesh: a solid if it is closed, else a surface of no thickness
    /// ([`TriangleMesh::is_closed`]).
    Mesh(Arc<TriangleMesh>),
}

/// One obstacle: geometry, pose and kind.
#[derive(Clone, Debug)]
pub struct Obstacle {
    /// A name for reports and debugging.
    pub name: String,
    /// Environment or body.
    pub kind: ObstacleKind,
    /// Local geometry.
    pub shape: ObstacleShape,
    /// World position of the local origin.
    pub translation: Vec3,
    /// World rotation of the local frame.
    pub rotation: Quat,
}

/// Builders in the manner of the plugin's [`crate::plugin::Obstacle`] component, so that a
/// scene written in code reads as shape, then placement: an unnamed environment obstacle at
/// the origin, unrotated, until told otherwise.
impl Obstacle {
    /// `shape`, centred on the origin, unrotated, unnamed, part of the environment.
    pub fn shape(shape: ObstacleShape) -> Self {
        Self {
            name: String::new(),
            kind: ObstacleKind::Environment,
            shape,
            translation: Vec3::ZERO,
            rotation: Quat::IDENTITY,
        }
    }

    /// A box of `half_extents` (see [`Obstacle::shape`]).
    pub fn cuboid(half_extents: Vec3) -> Self {
        Self::shape(ObstacleShape::Box { half_extents })
    }

    /// A sphere of `radius` (see [`Obstacle::shape`]).
    pub fn sphere(radius: f32) -> Self {
        Self::shape(ObstacleShape::Sphere { radius })
    }

    /// A triangle mesh, shared with every other obstacle that holds the same `Arc` (see
    /// [`Obstacle::shape`]).
    pub fn mesh(mesh: Arc<TriangleMesh>) -> Self {
        Self::shape(ObstacleShape::Mesh(mesh))
    }

    /// Builder: the name reports and debugging show.
    pub fn with_name(mut self, name: impl Into<String>) -> Self {
        self.name = name.into();
        self
    }

    /// Builder: where the local origin is, in the world.
    pub fn with_translation(mut self, translation: Vec3) -> Self {
        self.translation = translation;
        self
    }

    /// Builder: the local frame's world rotation.
    pub fn with_rotation(mut self, rotation: Quat) -> Self {
        self.rotation = rotation;
        self
    }

    /// Builder: the kind.
    pub fn with_kind(mut self, kind: ObstacleKind) -> Self {
        self.kind = kind;
        self
    }

    /// Builder: part of the character's own body (torso, head).
    pub fn body(self) -> Self {
        self.with_kind(ObstacleKind::Body)
    }
}

/// Names an obstacle in a [`CollisionScene`]; stays valid while the obstacle exists.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ObstacleId(pub u32);

/// Subdivision level of the icosphere that stands for a sphere in depth maps: 1280 triangles,
/// scaled to circumscribe the sphere ([`circumscribed_icosphere`]), so a depth map never
/// misses a contact the exact sphere has and overshoots it by under 0.8 % of the radius.
pub const SPHERE_SUBDIVISIONS: u32 = 3;

/// Geometry derived once per shape and shared between every copy and pose of it.
#[derive(Debug)]
pub(crate) struct ObstacleGeometry {
    /// The triangles depth backends draw (the mesh itself, or the primitive's tessellation).
    pub(crate) render: Arc<TriangleMesh>,
    /// BVH over `render`, local frame.
    pub(crate) bvh: TriangleBvh,
    /// Local bounding sphere centre and radius.
    pub(crate) sphere_center: Vec3,
    pub(crate) sphere_radius: f32,
    /// Centre and half extents of the local box around the shape (the BVH root: for a box
    /// obstacle the box itself), whose exact distance bounds the shape's from below.
    pub(crate) box_center: Vec3,
    pub(crate) box_half_extents: Vec3,
}

impl ObstacleGeometry {
    fn of(shape: &ObstacleShape) -> Self {
        let render = match shape {
            ObstacleShape::Box { half_extents } => Arc::new(box_mesh(*half_extents)),
            ObstacleShape::Sphere { radius } => {
                Arc::new(circumscribed_icosphere(*radius, SPHERE_SUBDIVISIONS))
            }
            ObstacleShape::Mesh(mesh) => mesh.clone(),
        };
        let bvh = TriangleBvh::build(&render);
        let (sphere_center, sphere_radius) = match shape {
            ObstacleShape::Box { half_extents } => (Vec3::ZERO, half_extents.length()),
            ObstacleShape::Sphere { radius } => (Vec3::ZERO, *radius),
            ObstacleShape::Mesh(mesh) => {
                let b = bvh.bounds();
                let c = if mesh.vertices().is_empty() {
                    Vec3::ZERO
                } else {
                    b.center()
                };
                let r = mesh
                    .vertices()
                    .iter()
                    .map(|v| v.distance(c))
                    .fold(0.0, f32::max);
                (c, r)
            }
        };
        let (box_center, box_half_extents) = match shape {
            ObstacleShape::Box { half_extents } => (Vec3::ZERO, *half_extents),
            _ if bvh.is_empty() => (Vec3::ZERO, Vec3::ZERO),
            _ => (bvh.bounds().center(), bvh.bounds().half_extents()),
        };
        Self {
            render,
            bvh,
            sphere_center,
            sphere_radius,
            box_center,
            box_half_extents,
        }
    }
}

/// One obstacle with its cached geometry and world placement.
#[derive(Clone, Debug)]
pub(crate) struct SceneEntry {
    pub(crate) id: ObstacleId,
    pub(crate) obstacle: Obstacle,
    pub(crate) geometry: Arc<ObstacleGeometry>,
    /// Local-to-world rotation as a matrix (cheaper to apply than the quaternion).
    pub(crate) rotation: Mat3,
    /// World-to-local rotation (the transpose), in SIMD form for the distance queries.
    pub(crate) inverse_rotation: Mat3A,
    /// Whether the rotation is exactly the identity (an obstacle placed unturned, as every box
    /// of the shared scene files is in their own frame): the local frame is then the world
    /// frame moved, and turning points into it, which would give them back unchanged, is
    /// skipped.
    pub(crate) unrotated: bool,
    /// World box around the obstacle's triangles (for boxes and spheres: around the shape).
    pub(crate) world_aabb: Aabb,
    /// World bounding-sphere centre (radius in `geometry`).
    pub(crate) world_center: Vec3,
    /// The world box, sphere centre and translation again in SIMD form, for the exact
    /// backend's pruning.
    pub(crate) simd: EntrySimd,
}

/// A scene entry's placement in SIMD form.
#[derive(Clone, Copy, Debug)]
pub(crate) struct EntrySimd {
    pub(crate) world_min: Vec3A,
    pub(crate) world_max: Vec3A,
    pub(crate) world_center: Vec3A,
    pub(crate) translation: Vec3A,
}

impl EntrySimd {
    const ZERO: Self = Self {
        world_min: Vec3A::ZERO,
        world_max: Vec3A::ZERO,
        world_center: Vec3A::ZERO,
        translation: Vec3A::ZERO,
    };
}

impl SceneEntry {
    fn place(&mut self) {
        self.rotation = Mat3::from_quat(self.obstacle.rotation.normalize());
        self.inverse_rotation = Mat3A::from(self.rotation.transpose());
        self.unrotated = self.rotation == Mat3::IDENTITY;
        let t = self.obstacle.translation;
        self.world_aabb = match self.obstacle.shape {
            ObstacleShape::Sphere { radius } => Aabb {
                min: t - Vec3::splat(radius),
                max: t + Vec3::splat(radius),
            },
            _ => self.geometry.bvh.bounds().transformed(&self.rotation, t),
        };
        self.world_center = self.rotation * self.geometry.sphere_center + t;
        self.simd = EntrySimd {
            world_min: self.world_aabb.min.into(),
            world_max: self.world_aabb.max.into(),
            world_center: self.world_center.into(),
            translation: t.into(),
        };
    }

    /// A world point in the obstacle's local frame.
    pub(crate) fn to_local(&self, p: Vec3) -> Vec3 {
        let moved = p - self.obstacle.translation;
        if self.unrotated {
            return moved;
        }
        self.rotation.transpose() * moved
    }

    /// A world segment given as origin and direction in the obstacle's local frame (what the
    /// local-frame distance queries take).
    pub(crate) fn local_segment(&self, start: Vec3A, direction: Vec3A) -> (Vec3A, Vec3A) {
        let moved = start - self.simd.translation;
        if self.unrotated {
            return (moved, direction);
        }
        let m = &self.inverse_rotation;
        (*m * moved, *m * direction)
    }

    /// Whether a filter admits this obstacle.
    pub(crate) fn passes(&self, filter: KindFilter) -> bool {
        match filter {
            KindFilter::All => true,
            KindFilter::EnvironmentOnly => self.obstacle.kind == ObstacleKind::Environment,
        }
    }
}

/// The obstacles the arm must avoid.
///
/// Cloning is cheap: geometry and BVHs are shared.
#[derive(Clone, Debug, Default)]
pub struct CollisionScene {
    epoch: u64,
    next_id: u32,
    /// Sorted by id (ids only grow), so lookups are binary searches.
    entries: Vec<SceneEntry>,
}

impl CollisionScene {
    /// An empty scene.
    pub fn new() -> Self {
        Self::default()
    }

    /// A scene holding `obstacles`, ids in order from 0.
    pub fn from_obstacles(obstacles: impl IntoIterator<Item = Obstacle>) -> Self {
        let mut s = Self::new();
        for o in obstacles {
            s.insert(o);
        }
        s
    }

    fn index(&self, id: ObstacleId) -> Option<usize> {
        self.entries.binary_search_by_key(&id, |e| e.id).ok()
    }

    /// Adds an obstacle.
    pub fn insert(&mut self, obstacle: Obstacle) -> ObstacleId {
        let id = ObstacleId(self.next_id);
        self.next_id += 1;
        // A mesh already in the scene (same `Arc`) shares its BVH instead of building another.
        let shared = match &obstacle.shape {
            ObstacleShape::Mesh(mesh) => {
                self.entries.iter().find_map(|e| match &e.obstacle.shape {
                    ObstacleShape::Mesh(m) if Arc::ptr_eq(m, mesh) => Some(e.geometry.clone()),
                    _ => None,
                })
            }
            _ => None,
        };
        let geometry = shared.unwrap_or_else(|| Arc::new(ObstacleGeometry::of(&obstacle.shape)));
        let mut entry = SceneEntry {
            id,
            obstacle,
            geometry,
            rotation: Mat3::IDENTITY,
            inverse_rotation: Mat3A::IDENTITY,
            unrotated: true,
            world_aabb: Aabb::EMPTY,
            world_center: Vec3::ZERO,
            simd: EntrySimd::ZERO,
        };
        entry.place();
        self.entries.push(entry);
        self.epoch += 1;
        id
    }

    /// Removes an obstacle; returns it if it existed.
    pub fn remove(&mut self, id: ObstacleId) -> Option<Obstacle> {
        let i = self.index(id)?;
        self.epoch += 1;
        Some(self.entries.remove(i).obstacle)
    }

    /// Moves an obstacle without touching its geometry. Returns `false` for an unknown id.
    pub fn set_pose(&mut self, id: ObstacleId, translation: Vec3, rotation: Quat) -> bool {
        let Some(i) = self.index(id) else {
            return false;
        };
        let e = &mut self.entries[i];
        e.obstacle.translation = translation;
        e.obstacle.rotation = rotation;
        e.place();
        self.epoch += 1;
        true
    }

    /// One obstacle.
    pub fn get(&self, id: ObstacleId) -> Option<&Obstacle> {
        self.index(id).map(|i| &self.entries[i].obstacle)
    }

    /// Every obstacle with its id.
    pub fn iter(&self) -> impl Iterator<Item = (ObstacleId, &Obstacle)> {
        self.entries.iter().map(|e| (e.id, &e.obstacle))
    }

    /// Number of obstacles.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether the scene has no obstacles.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Total triangle count of mesh obstacles (boxes count 12, spheres as tessellated).
    pub fn triangle_count(&self) -> usize {
        self.entries.iter().map(|e| e.geometry.bvh.len()).sum()
    }

    /// Changes on every insert, remove and move.
    pub fn epoch(&self) -> u64 {
        self.epoch
    }

    /// The triangles depth backends draw for an obstacle, in its local frame (a mesh itself,
    /// or the tessellation of a box or sphere); what a GPU backend uploads.
    pub fn render_mesh(&self, id: ObstacleId) -> Option<&Arc<TriangleMesh>> {
        self.index(id).map(|i| &self.entries[i].geometry.render)
    }

    /// The local-frame BVH over an obstacle's render triangles.
    pub fn bvh(&self, id: ObstacleId) -> Option<&TriangleBvh> {
        self.index(id).map(|i| &self.entries[i].geometry.bvh)
    }

    /// The world box around an obstacle.
    pub fn world_aabb(&self, id: ObstacleId) -> Option<Aabb> {
        self.index(id).map(|i| self.entries[i].world_aabb)
    }

    pub(crate) fn entries(&self) -> &[SceneEntry] {
        &self.entries
    }

    /// Whether the ball of `radius` around `centre` overlaps an obstacle that `filter` admits,
    /// by exact geometry (a closed mesh counts as the solid it encloses, an open one as a surface).
    ///
    /// A planner asks this of a wrist position before solving IK there: every link capsule
    /// that ends at the wrist contains this ball, so when it overlaps an obstacle no posture
    /// with the wrist there can be free, and the IK solves and checks can be skipped.
    pub fn ball_touches_obstacle(&self, centre: Vec3, radius: f32, filter: KindFilter) -> bool {
        let (c, grow) = (Vec3A::from(centre), Vec3A::splat(radius));
        self.entries.iter().any(|e| {
            // Outside the world box grown by `radius`, the ball cannot reach the obstacle.
            if !e.passes(filter)
                || !(c.cmpge(e.simd.world_min - grow) & c.cmple(e.simd.world_max + grow)).all()
            {
                return false;
            }
            let p = e.to_local(centre);
            match &e.obstacle.shape {
                ObstacleShape::Box { half_extents } => {
                    super::distance::point_box_signed_distance(p, *half_extents) < radius
                }
                ObstacleShape::Sphere { radius: r } => p.length() < r + radius,
                ObstacleShape::Mesh(_) => {
                    let bvh = &e.geometry.bvh;
                    super::distance::mesh_point_distance_squared(bvh, p) < radius * radius
                        || super::distance::mesh_contains(bvh, p)
                }
            }
        })
    }

    /// Whether the capsule of `radius` around the segment `a`–`b` overlaps an obstacle that
    /// `filter` admits, by exact geometry: [`CollisionScene::ball_touches_obstacle`] swept
    /// along a segment, in one query per obstacle instead of one per sampled ball. The planner
    /// asks it about a wrist line per cell it considers, most of which pass far from most
    /// obstacles, so those are ruled out by a slab test against the obstacle's world box grown
    /// by `radius` (which holds every point within `radius` of the obstacle) before any
    /// distance is measured.
    pub fn capsule_touches_obstacle(
        &self,
        a: Vec3,
        b: Vec3,
        radius: f32,
        filter: KindFilter,
    ) -> bool {
        let (start, direction) = (Vec3A::from(a), Vec3A::from(b - a));
        let grow = Vec3A::splat(radius);
        self.entries.iter().any(|e| {
            if !e.passes(filter)
                || !super::distance::segment_meets_aabb(
                    start,
                    direction,
                    e.simd.world_min - grow,
                    e.simd.world_max + grow,
                )
            {
                return false;
            }
            match &e.obstacle.shape {
                ObstacleShape::Box { half_extents } => {
                    let (o, d) = e.local_segment(start, direction);
                    let h = Vec3A::from(*half_extents);
                    // The world box of a turned box is larger than the box: the same test in
                    // its own frame rules out more before the distance.
                    super::distance::segment_meets_aabb(o, d, -h - grow, h + grow)
                        && match super::distance::segment_box(o, d, h) {
                            super::distance::SegmentBox::Overlap(..) => true,
                            super::distance::SegmentBox::Apart(sq) => sq < radius * radius,
                        }
                }
                ObstacleShape::Sphere { radius: r } => {
                    let (la, lb) = (e.to_local(a), e.to_local(b));
                    super::distance::point_segment_distance_squared(Vec3::ZERO, la, lb - la)
                        < (r + radius) * (r + radius)
                }
                ObstacleShape::Mesh(_) => {
                    let (la, lb) = (e.to_local(a), e.to_local(b));
                    let bvh = &e.geometry.bvh;
                    super::distance::mesh_segment_distance_squared(bvh, la, lb, radius * radius)
                        < radius * radius
                        || super::distance::mesh_contains(bvh, la)
                }
            }
        })
    }

    /// Whether every point within `radius` of the convex hull of `points` is outside every
    /// obstacle that `filter` admits, by exact geometry (`false` also when it could not be
    /// shown). The hull of a link's axis at the two ends of a short motion holds the chords
    /// its points move along, so a motion check proves the interval with one query here
    /// where the covers of sampled postures would need more samples: a link that slides along
    /// an obstacle's face keeps its distance over the whole sheet it sweeps, which no ball
    /// around one posture's axis shows (see [`super::CollisionBackend::hull_clear`]).
    ///
    /// An obstacle whose world box is farther than `radius` from the hull's box is skipped;
    /// boxes and spheres are measured by GJK on the hull and the shape, meshes triangle by
    /// triangle within `radius` of the hull's box (their BVH prunes the rest), and a hull that
    /// meets no triangle must also lie outside the mesh.
    pub fn hull_clear(&self, points: &[Vec3; 4], radius: f32, filter: KindFilter) -> bool {
        use super::hull::{CentredBox, Points, apart_by};
        let (mut min, mut max) = (Vec3A::from(points[0]), Vec3A::from(points[0]));
        for p in &points[1..] {
            min = min.min(Vec3A::from(*p));
            max = max.max(Vec3A::from(*p));
        }
        let grow = Vec3A::splat(radius);
        let gap = f64::from(radius);
        self.entries.iter().all(|e| {
            if !e.passes(filter)
                || (min - grow).cmpgt(e.simd.world_max).any()
                || (max + grow).cmplt(e.simd.world_min).any()
            {
                return true;
            }
            let local: [DVec3; 4] = std::array::from_fn(|i| e.to_local(points[i]).as_dvec3());
            match &e.obstacle.shape {
                ObstacleShape::Box { half_extents } => {
                    apart_by(&local, &CentredBox(half_extents.as_dvec3()), gap)
                }
                ObstacleShape::Sphere { radius: r } => {
                    apart_by(&local, &Points(&[DVec3::ZERO]), gap + f64::from(*r))
                }
                ObstacleShape::Mesh(_) => {
                    let bvh = &e.geometry.bvh;
                    let hull_box = Aabb::from_points(local.iter().map(|p| p.as_vec3()));
                    let mut skipped = 0;
                    let touched = bvh.traverse(
                        |b| b.gap_squared(&hull_box) <= radius * radius,
                        |triangles| {
                            triangles
                                .iter()
                                .any(|t| !apart_by(&local, &Points(&t.map(|c| c.as_dvec3())), gap))
                        },
                        &mut skipped,
                    );
                    !touched && !super::distance::mesh_contains(bvh, local[0].as_vec3())
                }
            }
        })
    }
}

/// A box's 12 outward-facing triangles.
pub fn box_mesh(half_extents: Vec3) -> TriangleMesh {
    let h = half_extents;
    let vertices = (0..8)
        .map(|i| {
            Vec3::new(
                if i & 1 == 0 { -h.x } else { h.x },
                if i & 2 == 0 { -h.y } else { h.y },
                if i & 4 == 0 { -h.z } else { h.z },
            )
        })
        .collect();
    let quads = [
        [0, 2, 3, 1], // -z
        [4, 5, 7, 6], // +z
        [0, 1, 5, 4], // -y
        [2, 6, 7, 3], // +y
        [0, 4, 6, 2], // -x
        [1, 3, 7, 5], // +x
    ];
    let triangles = quads
        .iter()
        .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
        .collect();
    TriangleMesh::new(vertices, triangles).expect("box indices are in range")
}

/// An icosphere of `20·4^subdivisions` outward-facing triangles with vertices on the sphere.
pub fn icosphere(radius: f32, subdivisions: u32) -> TriangleMesh {
    let t = (1.0 + 5f32.sqrt()) / 2.0;
    let mut vertices: Vec<Vec3> = [
        [-1.0, t, 0.0],
        [1.0, t, 0.0],
        [-1.0, -t, 0.0],
        [1.0, -t, 0.0],
        [0.0, -1.0, t],
        [0.0, 1.0, t],
        [0.0, -1.0, -t],
        [0.0, 1.0, -t],
        [t, 0.0, -1.0],
        [t, 0.0, 1.0],
        [-t, 0.0, -1.0],
        [-t, 0.0, 1.0],
    ]
    .iter()
    .map(|p| Vec3::from_array(*p).normalize())
    .collect();
    let mut triangles: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..subdivisions {
        let mut midpoints = std::collections::HashMap::new();
        let mut mid = |a: u32, b: u32, vertices: &mut Vec<Vec3>| -> u32 {
            *midpoints.entry((a.min(b), a.max(b))).or_insert_with(|| {
                let p = ((vertices[a as usize] + vertices[b as usize]) * 0.5).normalize();
                vertices.push(p);
                vertices.len() as u32 - 1
            })
        };
        let mut next = Vec::with_capacity(triangles.len() * 4);
        for [a, b, c] in triangles {
            let ab = mid(a, b, &mut vertices);
            let bc = mid(b, c, &mut vertices);
            let ca = mid(c, a, &mut vertices);
            next.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        triangles = next;
    }
    for v in &mut vertices {
        *v *= radius;
    }
    TriangleMesh::new(vertices, triangles).expect("icosphere indices are in range")
}

/// An icosphere scaled so that every face plane lies at least `radius` from the centre: the
/// mesh contains the sphere it stands for.
pub fn circumscribed_icosphere(radius: f32, subdivisions: u32) -> TriangleMesh {
    let unit = icosphere(1.0, subdivisions);
    let v = unit.vertices();
    let inner = unit
        .triangles()
        .iter()
        .map(|t| {
            let (a, b, c) = (v[t[0] as usize], v[t[1] as usize], v[t[2] as usize]);
            (b - a).cross(c - a).normalize().dot(a)
        })
        .fold(1.0, f32::min);
    let scale = radius / inner * (1.0 + 1e-6);
    let vertices = v.iter().map(|p| *p * scale).collect();
    TriangleMesh::new(vertices, unit.triangles().to_vec()).expect("same indices")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn signed_volume(m: &TriangleMesh) -> f32 {
        let v = m.vertices();
        m.triangles()
            .iter()
            .map(|t| v[t[0] as usize].dot(v[t[1] as usize].cross(v[t[2] as usize])) / 6.0)
            .sum()
    }

    fn cube(x: f32) -> Obstacle {
        Obstacle::cuboid(Vec3::splat(0.1)).with_translation(Vec3::new(x, 0.0, 0.0))
    }

    /// The tilted box's half extents and the rotation of every obstacle of [`placed`].
    const HALF: Vec3 = Vec3::new(0.2, 0.1, 0.05);

    fn tilt() -> Quat {
        Quat::from_rotation_z(0.4) * Quat::from_rotation_x(0.3)
    }

    /// An obstacle at `translation`, rotated by [`tilt`].
    fn placed(shape: ObstacleShape, translation: Vec3, kind: ObstacleKind) -> Obstacle {
        Obstacle::shape(shape)
            .with_kind(kind)
            .with_translation(translation)
            .with_rotation(tilt())
    }

    /// A solid box at x = 0.5, the same box as a mesh at `mesh_at` and a body ball at
    /// x = −0.5: one obstacle of each shape.
    fn three_shapes(mesh_at: Vec3) -> [Obstacle; 3] {
        [
            placed(
                ObstacleShape::Box { half_extents: HALF },
                Vec3::new(0.5, 0.0, 0.0),
                ObstacleKind::Environment,
            ),
            placed(
                ObstacleShape::Mesh(Arc::new(box_mesh(HALF))),
                mesh_at,
                ObstacleKind::Environment,
            ),
            placed(
                ObstacleShape::Sphere { radius: 0.1 },
                Vec3::new(-0.5, 0.0, 0.0),
                ObstacleKind::Body,
            ),
        ]
    }

    #[test]
    fn obstacle_builders_start_unnamed_in_the_environment_at_the_origin_and_set_each_field() {
        let plain = Obstacle::sphere(0.2);
        assert!(plain.name.is_empty());
        assert_eq!(plain.kind, ObstacleKind::Environment);
        assert_eq!(
            (plain.translation, plain.rotation),
            (Vec3::ZERO, Quat::IDENTITY)
        );
        assert!(matches!(plain.shape, ObstacleShape::Sphere { radius } if radius == 0.2));

        let placed = Obstacle::cuboid(Vec3::new(0.1, 0.2, 0.3))
            .with_name("shelf")
            .with_translation(Vec3::new(1.0, 2.0, 3.0))
            .with_rotation(tilt())
            .body();
        assert_eq!(placed.name, "shelf");
        assert_eq!(placed.kind, ObstacleKind::Body);
        assert_eq!(
            (placed.translation, placed.rotation),
            (Vec3::new(1.0, 2.0, 3.0), tilt())
        );
        assert!(matches!(
            placed.shape,
            ObstacleShape::Box { half_extents } if half_extents == Vec3::new(0.1, 0.2, 0.3)
        ));
        let back = placed.with_kind(ObstacleKind::Environment);
        assert_eq!(back.kind, ObstacleKind::Environment);

        let mesh = Arc::new(box_mesh(Vec3::splat(0.1)));
        let shared = Obstacle::mesh(mesh.clone());
        assert!(matches!(&shared.shape, ObstacleShape::Mesh(m) if Arc::ptr_eq(m, &mesh)));
    }

    #[test]
    fn ball_test_agrees_with_exact_distances_and_honours_the_filter() {
        let (half, rotation) = (HALF, tilt());
        let [solid_box, mesh_box, ball] = three_shapes(Vec3::new(0.5, 0.0, 0.0));
        let boxes = CollisionScene::from_obstacles([solid_box]);
        let meshes = CollisionScene::from_obstacles([mesh_box]);
        let body = CollisionScene::from_obstacles([ball]);
        let mut rng = crate::random::SplitMix64::new(11);
        let (mut touching, mut apart) = (0, 0);
        for _ in 0..4000 {
            let p = Vec3::new(
                rng.range(-0.8, 0.8) as f32,
                rng.range(-0.3, 0.3) as f32,
                rng.range(-0.3, 0.3) as f32,
            );
            let r = 0.05;
            let local = rotation.inverse() * (p - Vec3::new(0.5, 0.0, 0.0));
            let d = super::super::distance::point_box_signed_distance(local, half);
            let truth = d < r;
            assert_eq!(
                boxes.ball_touches_obstacle(p, r, KindFilter::All),
                truth,
                "{p}"
            );
            // The mesh is the same box's surface: the same answer away from the boundary.
            if (d - r).abs() > 1e-4 {
                assert_eq!(
                    meshes.ball_touches_obstacle(p, r, KindFilter::All),
                    truth,
                    "{p}"
                );
            }
            let sphere_truth = p.distance(Vec3::new(-0.5, 0.0, 0.0)) < 0.1 + r;
            assert_eq!(
                body.ball_touches_obstacle(p, r, KindFilter::All),
                sphere_truth
            );
            assert!(!body.ball_touches_obstacle(p, r, KindFilter::EnvironmentOnly));
            if truth {
                touching += 1;
            } else {
                apart += 1;
            }
        }
        assert!(touching > 100 && apart > 100, "{touching} / {apart}");
    }

    #[test]
    fn capsule_test_is_the_ball_test_swept_along_the_segment() {
        let rotation = tilt();
        let [solid_box, mesh_box, ball] = three_shapes(Vec3::new(0.0, 0.3, 0.0));
        let scene = CollisionScene::from_obstacles([solid_box, mesh_box, ball]);
        let mut rng = crate::random::SplitMix64::new(12);
        let mut point = || {
            Vec3::new(
                rng.range(-0.8, 0.8) as f32,
                rng.range(-0.3, 0.6) as f32,
                rng.range(-0.3, 0.3) as f32,
            )
        };
        let (mut touching, mut apart) = (0, 0);
        for _ in 0..1500 {
            let a = point();
            let b = a + (point() - a) * 0.4;
            let r = 0.05;
            const SAMPLES: usize = 300;
            let sampled = |radius: f32, filter: KindFilter| {
                (0..=SAMPLES).any(|i| {
                    let p = a.lerp(b, i as f32 / SAMPLES as f32);
                    scene.ball_touches_obstacle(p, radius, filter)
                })
            };
            // A point of the axis within `r` of an obstacle is within half a sample step of
            // a sample (slack for the mesh's boundary rounding).
            let slack = 0.5 * a.distance(b) / SAMPLES as f32 + 1e-4;
            for filter in [KindFilter::All, KindFilter::EnvironmentOnly] {
                let swept = scene.capsule_touches_obstacle(a, b, r, filter);
                if sampled(r - 1e-4, filter) {
                    assert!(swept, "{a} {b} {filter:?}: a sampled ball touches");
                }
                if swept {
                    assert!(
                        sampled(r + slack, filter),
                        "{a} {b} {filter:?}: no ball touches"
                    );
                }
                if filter == KindFilter::All {
                    if swept {
                        touching += 1;
                    } else {
                        apart += 1;
                    }
                }
            }
        }
        assert!(touching > 100 && apart > 100, "{touching} / {apart}");
        // A capsule wholly inside the mesh's solid, far from its surface.
        let centre = Vec3::new(0.0, 0.3, 0.0);
        let along = rotation * Vec3::new(0.02, 0.0, 0.0);
        assert!(scene.capsule_touches_obstacle(
            centre - along,
            centre + along,
            0.01,
            KindFilter::All
        ));
    }

    #[test]
    fn tessellations_are_closed_and_face_outwards() {
        let b = box_mesh(Vec3::new(1.0, 2.0, 3.0));
        assert_eq!(b.triangles().len(), 12);
        assert!((signed_volume(&b) - 48.0).abs() < 1e-4);
        let exact = 4.0 / 3.0 * std::f32::consts::PI;
        let s = icosphere(1.0, SPHERE_SUBDIVISIONS);
        assert_eq!(s.triangles().len(), 1280);
        let v = signed_volume(&s);
        assert!(v > 0.98 * exact && v < exact, "volume {v}");
        let c = circumscribed_icosphere(1.0, SPHERE_SUBDIVISIONS);
        let v = signed_volume(&c);
        assert!(v > exact && v < 1.02 * exact, "volume {v}");
        let far = c.vertices().iter().map(|p| p.length()).fold(0.0, f32::max);
        assert!(far < 1.008, "vertex radius {far}");
    }

    #[test]
    fn ids_stay_valid_across_removals_and_every_change_bumps_the_epoch() {
        let mut s = CollisionScene::new();
        let a = s.insert(cube(0.0));
        let b = s.insert(cube(1.0));
        let c = s.insert(cube(2.0));
        let e = s.epoch();
        assert_eq!(s.remove(b).map(|o| o.translation.x), Some(1.0));
        assert!(s.epoch() > e);
        assert!(s.get(b).is_none() && s.remove(b).is_none());
        assert_eq!(s.get(c).unwrap().translation.x, 2.0);
        let e = s.epoch();
        assert!(s.set_pose(a, Vec3::new(5.0, 0.0, 0.0), Quat::IDENTITY));
        assert!(s.epoch() > e);
        assert!(!s.set_pose(b, Vec3::ZERO, Quat::IDENTITY));
        assert_eq!(s.len(), 2);
        assert_eq!(s.triangle_count(), 24);
        let d = s.insert(cube(3.0));
        assert!(d > c);
        assert_eq!(
            s.iter().map(|(id, _)| id).collect::<Vec<_>>(),
            vec![a, c, d]
        );
    }

    #[test]
    fn moving_a_mesh_shares_its_geometry_and_moves_its_world_box() {
        let mesh = Arc::new(icosphere(0.5, 3));
        let mut s = CollisionScene::new();
        let id = s.insert(Obstacle::mesh(mesh.clone()));
        let before = s.entries()[0].geometry.clone();
        s.set_pose(id, Vec3::new(0.0, 0.0, 2.0), Quat::from_rotation_x(0.3));
        assert!(Arc::ptr_eq(&before, &s.entries()[0].geometry));
        let b = s.world_aabb(id).unwrap();
        assert!((b.center() - Vec3::new(0.0, 0.0, 2.0)).length() < 0.05);
        let copy = s.insert(Obstacle::mesh(mesh).with_translation(Vec3::X));
        assert!(Arc::ptr_eq(&before, &s.entries()[1].geometry));
        assert!(s.render_mesh(copy).is_some());
    }

    /// An obstacle whose rotation is the identity skips turning points into its frame; what
    /// it skips must give the points back bit for bit, and turning it makes it turn points.
    #[test]
    fn an_unrotated_obstacle_moves_points_into_its_frame_as_the_rotation_would() {
        let mut rng = crate::random::SplitMix64::new(5);
        let mut s = CollisionScene::new();
        let id = s.insert(Obstacle::cuboid(HALF).with_translation(Vec3::new(0.3, -0.2, 0.9)));
        let e = &s.entries()[0];
        assert!(e.unrotated);
        let v = |rng: &mut crate::random::SplitMix64| {
            DVec3::new(
                rng.range(-2.0, 2.0),
                rng.range(-2.0, 2.0),
                rng.range(-2.0, 2.0),
            )
            .as_vec3()
        };
        for _ in 0..1000 {
            let (p, d) = (v(&mut rng), v(&mut rng));
            let turned = e.rotation.transpose() * (p - e.obstacle.translation);
            assert_eq!(e.to_local(p), turned);
            let (o, dl) = e.local_segment(p.into(), d.into());
            let m = &e.inverse_rotation;
            assert_eq!(o, *m * (Vec3A::from(p) - e.simd.translation));
            assert_eq!(dl, *m * Vec3A::from(d));
        }
        s.set_pose(id, Vec3::ZERO, tilt());
        let e = &s.entries()[0];
        assert!(!e.unrotated);
        assert!((e.to_local(Vec3::X) - tilt().inverse() * Vec3::X).length() < 1e-6);
    }
}
