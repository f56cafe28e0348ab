//! A bounding-volume hierarchy over a mesh's triangles, built once in the mesh's local frame
//! so that moving an obstacle never rebuilds it: queries transform the query (a segment, a
//! ray, a frustum) into the local frame instead.

use bevy::math::{Mat3, Vec3};

use super::TriangleMesh;

/// An axis-aligned bounding box.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    /// Smallest corner.
    pub min: Vec3,
    /// Largest corner.
    pub max: Vec3,
}

impl Aabb {
    /// The empty box (grows from nothing).
    pub const EMPTY: Self = Self {
        min: Vec3::splat(f32::INFINITY),
        max: Vec3::splat(f32::NEG_INFINITY),
    };

    /// The smallest box holding every point.
    pub fn from_points(points: impl IntoIterator<Item = Vec3>) -> Self {
        let mut b = Self::EMPTY;
        for p in points {
            b.grow(p);
        }
        b
    }

    /// The largest coordinate magnitude in the box: how far from the origin of its frame it
    /// reaches along an axis (what `f32` precision is measured against).
    pub fn reach(&self) -> f32 {
        self.min.abs().max(self.max.abs()).max_element()
    }

    /// Grows the box to hold `p`.
    pub fn grow(&mut self, p: Vec3) {
        self.min = self.min.min(p);
        self.max = self.max.max(p);
    }

    /// The union of two boxes.
    pub fn union(&self, other: &Self) -> Self {
        Self {
            min: self.min.min(other.min),
            max: self.max.max(other.max),
        }
    }

    /// Centre point.
    pub fn center(&self) -> Vec3 {
        (self.min + self.max) * 0.5
    }

    /// Half the side lengths.
    pub fn half_extents(&self) -> Vec3 {
        (self.max - self.min) * 0.5
    }

    /// Whether the box holds `p`.
    pub fn contains(&self, p: Vec3) -> bool {
        p.cmpge(self.min).all() && p.cmple(self.max).all()
    }

    /// Squared gap between two boxes (0 when they overlap): a cheap lower bound on the
    /// distance between anything inside them.
    pub fn gap_squared(&self, other: &Self) -> f32 {
        let d = (self.min - other.max)
            .max(other.min - self.max)
            .max(Vec3::ZERO);
        d.length_squared()
    }

    /// The world box of this local box under a rotation and translation.
    pub fn transformed(&self, rotation: &Mat3, translation: Vec3) -> Self {
        let c = *rotation * self.center() + translation;
        let h = self.half_extents();
        let abs = Mat3::from_cols(
            rotation.x_axis.abs(),
            rotation.y_axis.abs(),
            rotation.z_axis.abs(),
        );
        let e = abs * h;
        Self {
            min: c - e,
            max: c + e,
        }
    }

    /// Whether the box lies entirely on the negative side of the plane `n·x + d = 0`.
    pub fn outside_plane(&self, n: Vec3, d: f32) -> bool {
        // The corner farthest along `n` (the "p-vertex").
        let p = Vec3::select(n.cmpge(Vec3::ZERO), self.max, self.min);
        n.dot(p) + d < 0.0
    }
}

/// One BVH node: a box over a contiguous range of the reordered triangles.
#[derive(Clone, Copy, Debug)]
pub(crate) struct BvhNode {
    pub(crate) bounds: Aabb,
    /// First triangle (in BVH order) under this node.
    pub(crate) start: u32,
    /// Number of triangles under this node.
    pub(crate) count: u32,
    /// Index of the left child (the right one follows it); 0 for a leaf.
    pub(crate) left: u32,
}

impl BvhNode {
    pub(crate) fn is_leaf(&self) -> bool {
        self.left == 0
    }
}

/// Triangles most leaves hold: small enough to prune well, large enough to keep the tree
/// shallow.
const LEAF_SIZE: usize = 4;

/// A bounding-volume hierarchy over one mesh's triangles, in the mesh's local frame. Triangle
/// corners are stored in BVH order next to the nodes, so traversal touches no index arrays.
#[derive(Clone, Debug)]
pub struct TriangleBvh {
    pub(crate) nodes: Vec<BvhNode>,
    pub(crate) triangles: Vec<[Vec3; 3]>,
    /// Whether the mesh bounds a solid ([`TriangleMesh::is_closed`]).
    pub(crate) closed: bool,
}

impl TriangleBvh {
    /// Builds the hierarchy by median splits along the longest axis of the centroids.
    pub fn build(mesh: &TriangleMesh) -> Self {
        let v = mesh.vertices();
        let mut tris: Vec<[Vec3; 3]> = mesh
            .triangles()
            .iter()
            .map(|t| [v[t[0] as usize], v[t[1] as usize], v[t[2] as usize]])
            .collect();
        let mut nodes = vec![BvhNode {
            bounds: Aabb::EMPTY,
            start: 0,
            count: tris.len() as u32,
            left: 0,
        }];
        if !tris.is_empty() {
            Self::split(&mut nodes, &mut tris, 0);
        }
        Self {
            nodes,
            triangles: tris,
            closed: mesh.is_closed(),
        }
    }

    fn split(nodes: &mut Vec<BvhNode>, tris: &mut [[Vec3; 3]], node: usize) {
        let (start, count) = (nodes[node].start as usize, nodes[node].count as usize);
        let range = &mut tris[start..start + count];
        nodes[node].bounds = Aabb::from_points(range.iter().flatten().copied());
        if count <= LEAF_SIZE {
            return;
        }
        let centroids = Aabb::from_points(range.iter().map(|t| (t[0] + t[1] + t[2]) / 3.0));
        let ext = centroids.max - centroids.min;
        let axis = if ext.x >= ext.y && ext.x >= ext.z {
            0
        } else if ext.y >= ext.z {
            1
        } else {
            2
        };
        let mid = count / 2;
        range.select_nth_unstable_by(mid, |a, b| {
            let ca = a[0][axis] + a[1][axis] + a[2][axis];
            let cb = b[0][axis] + b[1][axis] + b[2][axis];
            ca.total_cmp(&cb)
        });
        let left = nodes.len();
        nodes[node].left = left as u32;
        nodes.push(BvhNode {
            bounds: Aabb::EMPTY,
            start: start as u32,
            count: mid as u32,
            left: 0,
        });
        nodes.push(BvhNode {
            bounds: Aabb::EMPTY,
            start: (start + mid) as u32,
            count: (count - mid) as u32,
            left: 0,
        });
        Self::split(nodes, tris, left);
        Self::split(nodes, tris, left + 1);
    }

    /// The box around every triangle.
    pub fn bounds(&self) -> Aabb {
        self.nodes[0].bounds
    }

    /// Number of triangles.
    pub fn len(&self) -> usize {
        self.triangles.len()
    }

    /// Whether the mesh has no triangles.
    pub fn is_empty(&self) -> bool {
        self.triangles.is_empty()
    }

    /// Triangle corners in BVH order.
    pub fn triangles(&self) -> &[[Vec3; 3]] {
        &self.triangles
    }

    /// Visits the triangles of every leaf whose box `keep` accepts; `skipped` learns how many
    /// triangles were pruned with rejected nodes. `visit` returns `true` to stop early.
    pub(crate) fn traverse(
        &self,
        mut keep: impl FnMut(&Aabb) -> bool,
        mut visit: impl FnMut(&[[Vec3; 3]]) -> bool,
        skipped: &mut u64,
    ) -> bool {
        if self.triangles.is_empty() {
            return false;
        }
        let mut stack = [0u32; 64];
        let mut top = 1;
        while top > 0 {
            top -= 1;
            let node = &self.nodes[stack[top] as usize];
            if !keep(&node.bounds) {
                *skipped += node.count as u64;
                continue;
            }
            if node.is_leaf() {
                let s = node.start as usize;
                if visit(&self.triangles[s..s + node.count as usize]) {
                    return true;
                }
            } else {
                stack[top] = node.left;
                stack[top + 1] = node.left + 1;
                top += 2;
            }
        }
        false
    }

    /// Visits leaves nearest-first by a lower bound `bound` (squared), skipping nodes whose
    /// bound is not below the current best that `visit` maintains (squared).
    pub(crate) fn traverse_nearest(
        &self,
        best_sq: &mut f32,
        bound_sq: impl Fn(&Aabb) -> f32,
        mut visit: impl FnMut(&[[Vec3; 3]], &mut f32),
    ) {
        if self.triangles.is_empty() {
            return;
        }
        let mut stack = [(0u32, 0f32); 64];
        let mut top = 1;
        stack[0] = (0, bound_sq(&self.nodes[0].bounds));
        while top > 0 {
            top -= 1;
            let (index, lb) = stack[top];
            if lb >= *best_sq {
                continue;
            }
            let node = &self.nodes[index as usize];
            if node.is_leaf() {
                let s = node.start as usize;
                visit(&self.triangles[s..s + node.count as usize], best_sq);
                continue;
            }
            let (l, r) = (node.left, node.left + 1);
            let lbl = bound_sq(&self.nodes[l as usize].bounds);
            let lbr = bound_sq(&self.nodes[r as usize].bounds);
            // Push the farther child first so the nearer one is visited next.
            let (near, far) = if lbl <= lbr {
                ((l, lbl), (r, lbr))
            } else {
                ((r, lbr), (l, lbl))
            };
            if far.1 < *best_sq {
                stack[top] = far;
                top += 1;
            }
            if near.1 < *best_sq {
                stack[top] = near;
                top += 1;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid_mesh(n: usize) -> TriangleMesh {
        let mut vertices = Vec::new();
        let mut triangles = Vec::new();
        for j in 0..=n {
            for i in 0..=n {
                vertices.push(Vec3::new(i as f32, j as f32, ((i * j) % 3) as f32 * 0.1));
            }
        }
        for j in 0..n {
            for i in 0..n {
                let a = (j * (n + 1) + i) as u32;
                let b = a + 1;
                let c = a + (n + 1) as u32;
                triangles.push([a, b, c + 1]);
                triangles.push([a, c + 1, c]);
            }
        }
        TriangleMesh::new(vertices, triangles).unwrap()
    }

    #[test]
    fn every_triangle_lies_inside_each_ancestor_box() {
        let bvh = TriangleBvh::build(&grid_mesh(20));
        assert_eq!(bvh.len(), 800);
        for node in &bvh.nodes {
            for t in &bvh.triangles[node.start as usize..(node.start + node.count) as usize] {
                for p in t {
                    assert!(node.bounds.contains(*p));
                }
            }
            if !node.is_leaf() {
                let (l, r) = (
                    &bvh.nodes[node.left as usize],
                    &bvh.nodes[node.left as usize + 1],
                );
                assert_eq!(l.start, node.start);
                assert_eq!(l.count + r.count, node.count);
            }
        }
    }

    #[test]
    fn traversal_counts_pruned_triangles_so_visited_plus_skipped_is_everything() {
        let bvh = TriangleBvh::build(&grid_mesh(16));
        let query = Aabb {
            min: Vec3::new(2.0, 2.0, -1.0),
            max: Vec3::new(5.0, 4.0, 1.0),
        };
        let mut skipped = 0;
        let mut visited = 0u64;
        bvh.traverse(
            |b| b.gap_squared(&query) == 0.0,
            |t| {
                visited += t.len() as u64;
                false
            },
            &mut skipped,
        );
        assert_eq!(visited + skipped, bvh.len() as u64);
        assert!(visited < bvh.len() as u64 / 4, "visited {visited}");
    }
}
