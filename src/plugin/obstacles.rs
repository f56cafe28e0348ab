//! Obstacles: the [`Obstacle`] component and how entities are mirrored into the collision
//! scene every planner checks against.
//!
//! The world's obstacles live in one authoritative [`CollisionScene`] inside
//! [`ReachCollisionWorld`]. Each tick the sync system turns entity changes into a short log
//! of operations (insert, move, remove); the log is applied to the authoritative scene and
//! replayed by every backend into its own scene, so a moving obstacle costs one
//! [`CollisionScene::set_pose`] per backend and never copies its geometry.
//!
//! Geometry is built in the obstacle's local frame with its world *scale* baked in (Bevy
//! meshes are scaled non-uniformly all the time); translation and rotation stay a pose. When
//! the scale changes the geometry is rebuilt, otherwise a move is only a pose update.

use std::sync::Arc;

use bevy::ecs::entity::EntityHashMap;
use bevy::mesh::{Indices, PrimitiveTopology, VertexAttributeValues};
use bevy::prelude::*;

use crate::collision::{
    self, ArmCapsules, CheckId, CheckStats, CollisionBackend, CollisionScene, CollisionVerdict,
    KindFilter, ObstacleId, ObstacleKind, ObstacleShape, TriangleMesh,
};

use super::config::{BackendFactory, BackendSharing, ReachBackend};

/// Where an obstacle's geometry comes from.
#[derive(Clone, Debug)]
pub enum ObstacleSource {
    /// The entity's [`Mesh3d`], read from `Assets<Mesh>` (triangle lists; the mesh must keep
    /// its data in the main world, `RenderAssetUsages::MAIN_WORLD`).
    Mesh3d,
    /// A shape given directly, in the entity's local frame.
    Shape(ObstacleShape),
}

/// Marks an entity the arms must avoid. Its world pose comes from its [`GlobalTransform`];
/// moving it is cheap, despawning it (or removing the component) removes it.
#[derive(Component, Clone, Debug, Reflect)]
#[reflect(Component)]
#[require(Transform)]
pub struct Obstacle {
    /// Geometry.
    #[reflect(ignore, default = "default_source")]
    pub source: ObstacleSource,
    /// Environment, or part of a character's body.
    pub kind: ObstacleKind,
}

fn default_source() -> ObstacleSource {
    ObstacleSource::Mesh3d
}

impl Default for Obstacle {
    fn default() -> Self {
        Self::mesh()
    }
}

impl Obstacle {
    /// The entity's [`Mesh3d`] is the obstacle.
    pub fn mesh() -> Self {
        Self {
            source: ObstacleSource::Mesh3d,
            kind: ObstacleKind::Environment,
        }
    }

    /// A box centred on the entity, `half_extents` in its local frame.
    pub fn cuboid(half_extents: Vec3) -> Self {
        Self::shape(ObstacleShape::Box { half_extents })
    }

    /// A sphere centred on the entity.
    pub fn sphere(radius: f32) -> Self {
        Self::shape(ObstacleShape::Sphere { radius })
    }

    /// Any collision shape, in the entity's local frame.
    pub fn shape(shape: ObstacleShape) -> Self {
        Self {
            source: ObstacleSource::Shape(shape),
            kind: ObstacleKind::Environment,
        }
    }

    /// Builder: part of a character's body (torso, head).
    pub fn body(mut self) -> Self {
        self.kind = ObstacleKind::Body;
        self
    }

    /// Builder: the kind.
    pub fn with_kind(mut self, kind: ObstacleKind) -> Self {
        self.kind = kind;
        self
    }
}

/// Why a mesh cannot become an obstacle.
#[derive(Clone, Debug, PartialEq)]
pub enum MeshObstacleError {
    /// The topology is not a triangle list.
    NotTriangleList,
    /// The mesh's data is not in the main world (extracted to the render world).
    NotInMainWorld,
    /// No `Float32x3` positions.
    NoPositions,
    /// An index is out of range or a position is not finite.
    BadGeometry,
}

impl std::fmt::Display for MeshObstacleError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NotTriangleList => write!(f, "mesh topology is not a triangle list"),
            Self::NotInMainWorld => write!(
                f,
                "mesh data is not in the main world (use RenderAssetUsages::MAIN_WORLD)"
            ),
            Self::NoPositions => write!(f, "mesh has no Float32x3 positions"),
            Self::BadGeometry => write!(f, "mesh has out-of-range indices or non-finite positions"),
        }
    }
}

impl std::error::Error for MeshObstacleError {}

/// A Bevy mesh as a collision triangle mesh, positions multiplied by `scale`.
pub fn triangle_mesh_from_mesh(
    mesh: &Mesh,
    scale: Vec3,
) -> Result<TriangleMesh, MeshObstacleError> {
    if mesh.primitive_topology() != PrimitiveTopology::TriangleList {
        return Err(MeshObstacleError::NotTriangleList);
    }
    let positions = mesh
        .try_attribute_option(Mesh::ATTRIBUTE_POSITION)
        .map_err(|_| MeshObstacleError::NotInMainWorld)?;
    let Some(VertexAttributeValues::Float32x3(positions)) = positions else {
        return Err(MeshObstacleError::NoPositions);
    };
    let vertices: Vec<Vec3> = positions.iter().map(|p| Vec3::from(*p) * scale).collect();
    let indices: Vec<u32> = match mesh
        .try_indices_option()
        .map_err(|_| MeshObstacleError::NotInMainWorld)?
    {
        Some(Indices::U16(i)) => i.iter().map(|&v| v as u32).collect(),
        Some(Indices::U32(i)) => i.clone(),
        None => (0..vertices.len() as u32).collect(),
    };
    let triangles = indices
        .chunks_exact(3)
        .map(|c| [c[0], c[1], c[2]])
        .collect();
    TriangleMesh::new(vertices, triangles).ok_or(MeshObstacleError::BadGeometry)
}

/// A shape with a world scale baked in. Boxes and meshes scale exactly; a sphere under
/// non-uniform scale becomes the sphere around the ellipsoid (conservative).
fn scaled_shape(shape: &ObstacleShape, scale: Vec3) -> ObstacleShape {
    let scale = scale.abs();
    match shape {
        ObstacleShape::Box { half_extents } => ObstacleShape::Box {
            half_extents: *half_extents * scale,
        },
        ObstacleShape::Sphere { radius } => ObstacleShape::Sphere {
            radius: radius * scale.max_element(),
        },
        ObstacleShape::Mesh(mesh) => {
            if scale.abs_diff_eq(Vec3::ONE, 1e-6) {
                ObstacleShape::Mesh(mesh.clone())
            } else {
                let vertices = mesh.vertices().iter().map(|v| *v * scale).collect();
                match TriangleMesh::new(vertices, mesh.triangles().to_vec()) {
                    Some(m) => ObstacleShape::Mesh(Arc::new(m)),
                    None => ObstacleShape::Mesh(mesh.clone()),
                }
            }
        }
    }
}

/// One change of the obstacle scene.
#[derive(Clone, Debug)]
pub(crate) enum ObstacleOp {
    Insert(Entity, collision::Obstacle),
    SetPose(Entity, Vec3, Quat),
    Remove(Entity),
}

/// Applies one change to a scene and its entity→id map.
fn apply_op(scene: &mut CollisionScene, ids: &mut EntityHashMap<ObstacleId>, op: &ObstacleOp) {
    match op {
        ObstacleOp::Insert(entity, obstacle) => {
            if let Some(old) = ids.remove(entity) {
                scene.remove(old);
            }
            let id = scene.insert(obstacle.clone());
            ids.insert(*entity, id);
        }
        ObstacleOp::SetPose(entity, translation, rotation) => {
            if let Some(id) = ids.get(entity) {
                scene.set_pose(*id, *translation, *rotation);
            }
        }
        ObstacleOp::Remove(entity) => {
            if let Some(id) = ids.remove(entity) {
                scene.remove(id);
            }
        }
    }
}

/// What the sync system remembers about an obstacle entity.
#[derive(Clone, Debug)]
struct TrackedObstacle {
    scale: Vec3,
    translation: Vec3,
    rotation: Quat,
    mesh: Option<AssetId<Mesh>>,
}

/// A backend kept in step with the world's obstacle scene: the backend owns its own copy of
/// the scene, replays the world's change log into it and maps entities to its own ids.
pub(crate) struct MirroredBackend {
    pub(crate) backend: Box<dyn CollisionBackend>,
    ids: EntityHashMap<ObstacleId>,
    generation: u64,
    /// The [`ReachCollisionWorld::backend_version`] it was built for.
    version: u64,
}

impl MirroredBackend {
    /// A backend over a copy of the world's current scene.
    pub(crate) fn new(world: &ReachCollisionWorld) -> Self {
        Self {
            backend: world.new_backend(),
            ids: world.ids.clone(),
            generation: world.generation,
            version: world.backend_version,
        }
    }

    /// Brings the backend's scene up to date: replays the last change log when only that is
    /// missing, copies the whole scene when more is.
    pub(crate) fn sync(&mut self, world: &ReachCollisionWorld) {
        if self.version != world.backend_version {
            // The backend itself was swapped: rebuild rather than replay.
            *self = Self::new(world);
            return;
        }
        if self.generation == world.generation {
            return;
        }
        if self.generation + 1 == world.generation {
            for op in &world.ops {
                apply_op(self.backend.scene_mut(), &mut self.ids, op);
            }
            self.generation = world.generation;
        } else {
            *self = Self::new(world);
        }
    }
}

/// The world's obstacles as the planners see them, and how backends are made.
#[derive(Resource)]
pub struct ReachCollisionWorld {
    scene: CollisionScene,
    ids: EntityHashMap<ObstacleId>,
    tracked: EntityHashMap<TrackedObstacle>,
    generation: u64,
    ops: Vec<ObstacleOp>,
    factory: BackendFactory,
    backend: ReachBackend,
    backend_version: u64,
    depth: collision::DepthSettings,
    sharing: BackendSharing,
    pub(crate) shared: Option<MirroredBackend>,
    pub(crate) router: VerdictRouter,
    stale_meshes: Vec<AssetId<Mesh>>,
    warned: EntityHashMap<MeshObstacleError>,
}

impl ReachCollisionWorld {
    pub(crate) fn new(
        backend: ReachBackend,
        depth: collision::DepthSettings,
        sharing: BackendSharing,
    ) -> Self {
        let factory = backend.factory();
        let mut world = Self {
            scene: CollisionScene::new(),
            ids: EntityHashMap::default(),
            tracked: EntityHashMap::default(),
            generation: 0,
            ops: Vec::new(),
            factory,
            backend,
            backend_version: 0,
            depth,
            sharing,
            shared: None,
            router: VerdictRouter::default(),
            stale_meshes: Vec::new(),
            warned: EntityHashMap::default(),
        };
        if sharing == BackendSharing::Shared {
            world.shared = Some(MirroredBackend::new(&world));
        }
        world
    }

    /// The authoritative obstacle scene.
    pub fn scene(&self) -> &CollisionScene {
        &self.scene
    }

    /// The scene id of an obstacle entity, once it is synced.
    pub fn obstacle_id(&self, entity: Entity) -> Option<ObstacleId> {
        self.ids.get(&entity).copied()
    }

    /// The synced obstacle of an entity.
    pub fn obstacle(&self, entity: Entity) -> Option<&collision::Obstacle> {
        self.scene.get(self.obstacle_id(entity)?)
    }

    /// How characters use backends.
    pub fn sharing(&self) -> BackendSharing {
        self.sharing
    }

    /// The shared backend, with [`BackendSharing::Shared`].
    pub fn shared_backend(&self) -> Option<&dyn CollisionBackend> {
        self.shared.as_ref().map(|m| &*m.backend)
    }

    /// Mutable access to the shared backend (for a backend's own pump systems).
    pub fn shared_backend_mut(&mut self) -> Option<&mut (dyn CollisionBackend + 'static)> {
        self.shared.as_mut().map(|m| &mut *m.backend)
    }

    /// Changes whenever an obstacle is added, moved or removed.
    pub fn generation(&self) -> u64 {
        self.generation
    }

    /// The depth settings handed to backend factories.
    pub fn depth_settings(&self) -> collision::DepthSettings {
        self.depth
    }

    /// The backend the planners use.
    pub fn backend(&self) -> &ReachBackend {
        &self.backend
    }

    /// Changes whenever [`ReachCollisionWorld::reconfigure`] swaps the backend.
    pub fn backend_version(&self) -> u64 {
        self.backend_version
    }

    /// Swaps the collision backend, or its depth settings, while the app runs (a settings
    /// panel, a quality level).
    ///
    /// Every character gets a new backend over the current scene before its next step, with
    /// the backend's default [`BackendSharing`]. Queries still searching restart from the
    /// arm's current posture, because verdicts in flight on the old backend never arrive; a
    /// path being executed goes on, each posture checked by the new backend.
    pub fn reconfigure(&mut self, backend: ReachBackend, depth: collision::DepthSettings) {
        self.sharing = backend.default_sharing();
        self.factory = backend.factory();
        self.backend = backend;
        self.depth = depth;
        self.backend_version += 1;
        self.router = VerdictRouter::default();
        self.shared = (self.sharing == BackendSharing::Shared).then(|| MirroredBackend::new(self));
    }

    /// A new backend over a copy of the current scene.
    pub fn new_backend(&self) -> Box<dyn CollisionBackend> {
        (self.factory)(self.scene.clone(), &self.depth)
    }

    fn commit(&mut self, ops: Vec<ObstacleOp>) {
        if ops.is_empty() {
            return;
        }
        for op in &ops {
            apply_op(&mut self.scene, &mut self.ids, op);
        }
        self.generation += 1;
        self.ops = ops;
        if let Some(mut shared) = self.shared.take() {
            shared.sync(self);
            self.shared = Some(shared);
        }
    }
}

/// Marks meshes whose asset changed so their obstacles are rebuilt.
pub(crate) fn track_mesh_changes(
    mut events: MessageReader<AssetEvent<Mesh>>,
    mut world: ResMut<ReachCollisionWorld>,
) {
    for event in events.read() {
        if let AssetEvent::Modified { id } | AssetEvent::LoadedWithDependencies { id } = event {
            world.stale_meshes.push(*id);
        }
    }
}

type ObstacleQuery<'w, 's> = Query<
    'w,
    's,
    (
        Entity,
        Ref<'static, Obstacle>,
        &'static GlobalTransform,
        Option<Ref<'static, Mesh3d>>,
        Option<&'static Name>,
    ),
>;

/// Mirrors [`Obstacle`] entities into the collision scene.
pub(crate) fn sync_obstacles(
    mut world: ResMut<ReachCollisionWorld>,
    meshes: Option<Res<Assets<Mesh>>>,
    obstacles: ObstacleQuery,
    mut removed: RemovedComponents<Obstacle>,
) {
    let world = &mut *world;
    let mut ops = Vec::new();
    for entity in removed.read() {
        if obstacles.contains(entity) {
            continue;
        }
        if world.tracked.remove(&entity).is_some() {
            ops.push(ObstacleOp::Remove(entity));
        }
        world.warned.remove(&entity);
    }
    let stale = std::mem::take(&mut world.stale_meshes);
    for (entity, obstacle, global, mesh3d, name) in &obstacles {
        let (scale, rotation, translation) = global.to_scale_rotation_translation();
        let mesh_id = mesh3d.as_ref().map(|m| m.id());
        let tracked = world.tracked.get(&entity);
        let rebuild = match tracked {
            None => true,
            Some(t) => {
                obstacle.is_changed()
                    || mesh3d.as_ref().is_some_and(|m| m.is_changed())
                    || t.mesh != mesh_id
                    || !t.scale.abs_diff_eq(scale, 1e-5)
                    || mesh_id.is_some_and(|id| stale.contains(&id))
            }
        };
        if rebuild {
            let shape = match &obstacle.source {
                ObstacleSource::Shape(shape) => Ok(scaled_shape(shape, scale)),
                ObstacleSource::Mesh3d => match (&meshes, mesh_id) {
                    (Some(meshes), Some(id)) => match meshes.get(id) {
                        Some(mesh) => triangle_mesh_from_mesh(mesh, scale)
                            .map(|m| ObstacleShape::Mesh(Arc::new(m)))
                            .map_err(Some),
                        // Not loaded yet: try again next tick.
                        None => Err(None),
                    },
                    _ => Err(None),
                },
            };
            match shape {
                Ok(shape) => {
                    let name = name
                        .map(|n| n.as_str().to_owned())
                        .unwrap_or_else(|| format!("{entity}"));
                    ops.push(ObstacleOp::Insert(
                        entity,
                        collision::Obstacle {
                            name,
                            kind: obstacle.kind,
                            shape,
                            translation,
                            rotation,
                        },
                    ));
                    world.tracked.insert(
                        entity,
                        TrackedObstacle {
                            scale,
                            translation,
                            rotation,
                            mesh: mesh_id,
                        },
                    );
                    world.warned.remove(&entity);
                }
                Err(Some(error)) => {
                    if world.warned.get(&entity) != Some(&error) {
                        warn!("obstacle {entity} ignored: {error}");
                        world.warned.insert(entity, error);
                    }
                    if world.tracked.remove(&entity).is_some() {
                        ops.push(ObstacleOp::Remove(entity));
                    }
                }
                Err(None) => {}
            }
        } else if let Some(t) = world.tracked.get_mut(&entity)
            && (t.translation != translation || t.rotation != rotation)
        {
            t.translation = translation;
            t.rotation = rotation;
            ops.push(ObstacleOp::SetPose(entity, translation, rotation));
        }
    }
    world.commit(ops);
}

/// Verdicts of a shared backend, sorted by the character that asked for them.
///
/// [`CollisionBackend::collect`] hands over *every* verdict that has arrived, whoever
/// submitted it, and a planner may leave checks in flight between its steps; with one backend
/// shared by several planners each must get its own verdicts back and only those.
#[derive(Default)]
pub(crate) struct VerdictRouter {
    owners: bevy::platform::collections::HashMap<CheckId, Entity>,
    mailboxes: EntityHashMap<Vec<(CheckId, CollisionVerdict)>>,
}

impl VerdictRouter {
    /// The shared backend as one character sees it.
    pub(crate) fn view<'a>(
        &'a mut self,
        backend: &'a mut dyn CollisionBackend,
        owner: Entity,
    ) -> RoutedBackend<'a> {
        RoutedBackend {
            inner: backend,
            router: self,
            owner,
        }
    }

    /// Forgets a despawned character's pending verdicts.
    pub(crate) fn forget(&mut self, owner: Entity) {
        self.mailboxes.remove(&owner);
        self.owners.retain(|_, o| *o != owner);
    }
}

/// One character's view of a shared backend: submissions are tagged with the character,
/// collected verdicts are routed to their owners' mailboxes.
pub(crate) struct RoutedBackend<'a> {
    inner: &'a mut dyn CollisionBackend,
    router: &'a mut VerdictRouter,
    owner: Entity,
}

impl CollisionBackend for RoutedBackend<'_> {
    fn name(&self) -> &str {
        self.inner.name()
    }

    fn submit(&mut self, capsules: &ArmCapsules) -> CheckId {
        let id = self.inner.submit(capsules);
        self.router.owners.insert(id, self.owner);
        id
    }

    /// Checks without losing this character's other verdicts (its planner may still be
    /// waiting for them): they go back into its mailbox.
    fn check_now(&mut self, capsules: &ArmCapsules) -> Option<CollisionVerdict> {
        let id = self.submit(capsules);
        let mut arrived = Vec::new();
        self.collect(&mut arrived);
        let mut found = None;
        for (i, verdict) in arrived {
            if i == id {
                found = Some(verdict);
            } else {
                self.router
                    .mailboxes
                    .entry(self.owner)
                    .or_default()
                    .push((i, verdict));
            }
        }
        if found.is_none() {
            // Not answered at once: nobody will collect it.
            self.router.owners.remove(&id);
        }
        found
    }

    fn collect(&mut self, verdicts: &mut Vec<(CheckId, CollisionVerdict)>) {
        let mut arrived = Vec::new();
        self.inner.collect(&mut arrived);
        for (id, verdict) in arrived {
            match self.router.owners.remove(&id) {
                Some(owner) if owner == self.owner => verdicts.push((id, verdict)),
                Some(owner) => self
                    .router
                    .mailboxes
                    .entry(owner)
                    .or_default()
                    .push((id, verdict)),
                // Submitted by someone else directly on the backend: not ours to route.
                None => {}
            }
        }
        if let Some(mine) = self.router.mailboxes.get_mut(&self.owner) {
            verdicts.append(mine);
        }
    }

    fn in_flight(&self) -> usize {
        self.router
            .owners
            .values()
            .filter(|o| **o == self.owner)
            .count()
            + self
                .router
                .mailboxes
                .get(&self.owner)
                .map_or(0, |m| m.len())
    }

    fn scene(&self) -> &CollisionScene {
        self.inner.scene()
    }

    fn scene_mut(&mut self) -> &mut CollisionScene {
        self.inner.scene_mut()
    }

    fn epoch(&self) -> u64 {
        self.inner.epoch()
    }

    fn is_synchronous(&self) -> bool {
        self.inner.is_synchronous()
    }

    fn stats(&self) -> CheckStats {
        self.inner.stats()
    }

    fn reset_stats(&mut self) {
        self.inner.reset_stats();
    }

    fn exact_geometry_filter(&self) -> Option<KindFilter> {
        self.inner.exact_geometry_filter()
    }

    fn ball_blocked(&self, centre: Vec3, radius: f32) -> bool {
        self.inner.ball_blocked(centre, radius)
    }

    fn capsule_blocked(&self, a: Vec3, b: Vec3, radius: f32) -> bool {
        self.inner.capsule_blocked(a, b, radius)
    }

    /// Forwarded like the other exact queries: without it a shared backend's motion checks
    /// would lose the hull proofs and sample every interval their covers leave open.
    fn hull_clear(&self, points: &[Vec3; 4], radius: f32) -> bool {
        self.inner.hull_clear(points, radius)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::collision::{ExactBackend, Obstacle};
    use crate::random::SplitMix64;

    fn random_point(rng: &mut SplitMix64) -> Vec3 {
        Vec3::new(
            rng.range(-0.4, 0.4) as f32,
            rng.range(-0.4, 0.4) as f32,
            rng.range(-0.4, 0.4) as f32,
        )
    }

    #[test]
    fn a_routed_view_answers_every_exact_query_as_its_backend_does() {
        let scene = CollisionScene::from_obstacles([Obstacle::cuboid(Vec3::new(0.2, 0.1, 0.15))
            .with_translation(Vec3::new(0.05, 0.0, -0.1))
            .with_rotation(Quat::from_rotation_z(0.4))]);
        let mut backend = ExactBackend::new(scene);
        let reference = backend.clone();
        let mut router = VerdictRouter::default();
        let view = router.view(&mut backend, Entity::from_raw_u32(7).unwrap());
        assert_eq!(view.exact_geometry_filter(), Some(KindFilter::All));
        let mut rng = SplitMix64::new(11);
        let (mut blocked, mut clear) = (0, 0);
        for _ in 0..400 {
            let [a, b, c, d] = std::array::from_fn(|_| random_point(&mut rng));
            let r = rng.range(0.01, 0.08) as f32;
            let ball = reference.ball_blocked(a, r);
            assert_eq!(view.ball_blocked(a, r), ball);
            assert_eq!(
                view.capsule_blocked(a, b, r),
                reference.capsule_blocked(a, b, r)
            );
            // Short hulls, as a motion check asks them, so that some are clear.
            let near = |p: Vec3| a + (p - a) * 0.15;
            let hull = [a, near(b), near(c), near(d)];
            let free = reference.hull_clear(&hull, r);
            assert_eq!(view.hull_clear(&hull, r), free);
            blocked += ball as u32;
            clear += free as u32;
        }
        // Both answers occur, so the comparison is not of defaults.
        assert!(
            blocked > 20 && clear > 20,
            "{blocked} blocked, {clear} clear"
        );
    }
}
