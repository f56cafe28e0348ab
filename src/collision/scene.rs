//! The obstacle scene: boxes, spheres and triangle meshes with poses and a spatial index.
//!
//! SKELETON: the collision work fills in the bodies and the index.

use std::sync::Arc;

use bevy::math::{Quat, Vec3};

/// What an obstacle is to the character.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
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
}

impl TriangleMesh {
    /// A mesh from vertices and triangles; `None` if an index is out of range or a vertex is
    /// not finite.
    pub fn new(vertices: Vec<Vec3>, triangles: Vec<[u32; 3]>) -> Option<Self> {
        let n = vertices.len() as u32;
        if vertices.iter().any(|v| !v.is_finite()) || triangles.iter().flatten().any(|&i| i >= n) {
            return None;
        }
        Some(Self {
            vertices,
            triangles,
        })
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
    /// A closed triangle mesh.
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

/// Names an obstacle in a [`CollisionScene`]; stays valid while the obstacle exists.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ObstacleId(pub u32);

/// The obstacles the arm must avoid.
#[derive(Clone, Debug, Default)]
pub struct CollisionScene {
    epoch: u64,
}

impl CollisionScene {
    /// An empty scene.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds an obstacle.
    pub fn insert(&mut self, obstacle: Obstacle) -> ObstacleId {
        let _ = obstacle;
        todo!("collision work")
    }

    /// Removes an obstacle; returns it if it existed.
    pub fn remove(&mut self, id: ObstacleId) -> Option<Obstacle> {
        let _ = id;
        todo!("collision work")
    }

    /// Moves an obstacle without touching its geometry. Returns `false` for an unknown id.
    pub fn set_pose(&mut self, id: ObstacleId, translation: Vec3, rotation: Quat) -> bool {
        let _ = (id, translation, rotation);
        todo!("collision work")
    }

    /// One obstacle.
    pub fn get(&self, id: ObstacleId) -> Option<&Obstacle> {
        let _ = id;
        todo!("collision work")
    }

    /// Every obstacle with its id.
    pub fn iter(&self) -> impl Iterator<Item = (ObstacleId, &Obstacle)> {
        let _ = self;
        std::iter::empty()
    }

    /// Number of obstacles.
    pub fn len(&self) -> usize {
        todo!("collision work")
    }

    /// Whether the scene has no obstacles.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Total triangle count of mesh obstacles (boxes count 12, spheres as tessellated).
    pub fn triangle_count(&self) -> usize {
        todo!("collision work")
    }

    /// Changes on every insert, remove and move.
    pub fn epoch(&self) -> u64 {
        self.epoch
    }
}
