//! The lazily discretised workspace grid the wrist moves on (§3.2.1 of the paper).
//!
//! The grid is anchored at the start wrist, so the start posture sits exactly on a cell centre,
//! and its cells exist only as integer coordinates: nothing is allocated for a cell until the
//! search touches it (the search keeps its own per-cell maps). Cells whose centre lies beyond
//! the arm's reach are never offered as neighbours.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

use bevy::math::{DVec3, IVec3};

use crate::arm::ArmModel;

use super::Neighbourhood;

/// A cheap multiplicative hasher for the planner's integer and bit-pattern keys: the std
/// SipHash would dominate the cost of a cache lookup here, and the keys are not adversarial.
#[derive(Clone, Copy, Debug, Default)]
pub struct FastHasher(u64);

impl Hasher for FastHasher {
    fn finish(&self) -> u64 {
        self.0
    }

    fn write(&mut self, bytes: &[u8]) {
        for chunk in bytes.chunks(8) {
            let mut word = [0u8; 8];
            word[..chunk.len()].copy_from_slice(chunk);
            self.write_u64(u64::from_le_bytes(word));
        }
    }

    fn write_u64(&mut self, v: u64) {
        self.0 = (self.0.rotate_left(5) ^ v).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }

    fn write_u32(&mut self, v: u32) {
        self.write_u64(v as u64);
    }

    fn write_i32(&mut self, v: i32) {
        self.write_u64(v as u32 as u64);
    }

    fn write_usize(&mut self, v: usize) {
        self.write_u64(v as u64);
    }
}

/// A `HashMap` with [`FastHasher`].
pub type FastMap<K, V> = HashMap<K, V, BuildHasherDefault<FastHasher>>;

/// The 26 offsets of a cell's faces, edges and corners, faces first.
const OFFSETS_26: [IVec3; 26] = {
    let mut out = [IVec3::ZERO; 26];
    // Faces.
    out[0] = IVec3::new(1, 0, 0);
    out[1] = IVec3::new(-1, 0, 0);
    out[2] = IVec3::new(0, 1, 0);
    out[3] = IVec3::new(0, -1, 0);
    out[4] = IVec3::new(0, 0, 1);
    out[5] = IVec3::new(0, 0, -1);
    let mut n = 6;
    let mut x = -1;
    while x <= 1 {
        let mut y = -1;
        while y <= 1 {
            let mut z = -1;
            while z <= 1 {
                let nonzero = (x != 0) as i32 + (y != 0) as i32 + (z != 0) as i32;
                if nonzero >= 2 {
                    out[n] = IVec3::new(x, y, z);
                    n += 1;
                }
                z += 1;
            }
            y += 1;
        }
        x += 1;
    }
    out
};

/// The workspace grid: cell size, anchor and the reach shell cells must lie in.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WorkspaceGrid {
    /// World position of cell (0, 0, 0)'s centre: the start wrist.
    pub anchor: DVec3,
    /// Cell size (m).
    pub step: f64,
    shoulder: DVec3,
    max_reach: f64,
}

impl WorkspaceGrid {
    /// A grid of cells `step` wide centred on `anchor`, bounded by `model`'s wrist reach.
    pub fn new(model: &ArmModel, anchor: DVec3, step: f64) -> Self {
        Self {
            anchor,
            step,
            shoulder: model.shoulder,
            max_reach: model.max_wrist_reach(),
        }
    }

    /// The cell containing `p`.
    pub fn cell_of(&self, p: DVec3) -> IVec3 {
        let c = ((p - self.anchor) / self.step).round();
        IVec3::new(c.x as i32, c.y as i32, c.z as i32)
    }

    /// The centre of `cell`.
    pub fn centre(&self, cell: IVec3) -> DVec3 {
        self.anchor + cell.as_dvec3() * self.step
    }

    /// Whether the arm's wrist can reach the centre of `cell` at all (the paper computes
    /// only the cells "the arm could possibly reach").
    pub fn within_reach(&self, cell: IVec3) -> bool {
        self.centre(cell).distance(self.shoulder) <= self.max_reach
    }

    /// The neighbour offsets of a neighbourhood.
    pub fn offsets(neighbourhood: Neighbourhood) -> &'static [IVec3] {
        match neighbourhood {
            Neighbourhood::Six => &OFFSETS_26[..6],
            Neighbourhood::TwentySix => &OFFSETS_26[..],
        }
    }

    /// Distance from a cell centre within which the goal counts as "one step away": the
    /// longest single move of the neighbourhood.
    pub fn goal_radius(&self, neighbourhood: Neighbourhood) -> f64 {
        match neighbourhood {
            Neighbourhood::Six => self.step,
            Neighbourhood::TwentySix => self.step * 3f64.sqrt(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arm::ArmSide;

    #[test]
    fn twenty_six_offsets_are_distinct_and_start_with_the_six_faces() {
        let all = WorkspaceGrid::offsets(Neighbourhood::TwentySix);
        assert_eq!(all.len(), 26);
        for (i, a) in all.iter().enumerate() {
            assert_ne!(*a, IVec3::ZERO);
            for b in &all[i + 1..] {
                assert_ne!(a, b);
            }
        }
        for f in WorkspaceGrid::offsets(Neighbourhood::Six) {
            assert_eq!(f.abs().element_sum(), 1);
        }
    }

    #[test]
    fn grid_is_anchored_on_the_start_wrist_and_skips_cells_out_of_reach() {
        let model = ArmModel::human(ArmSide::Right);
        let anchor = DVec3::new(0.3, -0.1, -0.2);
        let grid = WorkspaceGrid::new(&model, anchor, 0.05);
        assert_eq!(grid.cell_of(anchor), IVec3::ZERO);
        assert!(
            grid.centre(IVec3::new(2, -1, 3))
                .abs_diff_eq(anchor + DVec3::new(0.1, -0.05, 0.15), 1e-12)
        );
        assert_eq!(
            grid.cell_of(grid.centre(IVec3::new(-4, 7, 1))),
            IVec3::new(-4, 7, 1)
        );
        assert!(grid.within_reach(IVec3::ZERO));
        assert!(!grid.within_reach(IVec3::new(40, 0, 0)));
    }
}
