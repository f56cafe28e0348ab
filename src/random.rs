//! A tiny seeded random number generator, so tests, benchmarks and scene generators are
//! reproducible without pulling in an extra crate.

use bevy::math::{EulerRot, Quat, Vec3};

/// SplitMix64: fast, seedable and good enough for sampling postures and scenes.
#[derive(Clone, Debug)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    /// A generator whose whole sequence is fixed by `seed`.
    pub fn new(seed: u64) -> Self {
        Self { state: seed }
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[0, 1)`.
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in `[lo, hi)`.
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next_f64()
    }

    /// A point uniform in the cube `[−half, half)³`, drawn x, y, z in turn; single precision,
    /// as obstacle poses and collision queries are.
    pub fn vec3(&mut self, half: f64) -> Vec3 {
        Vec3::new(
            self.range(-half, half) as f32,
            self.range(-half, half) as f32,
            self.range(-half, half) as f32,
        )
    }

    /// A rotation whose XYZ Euler angles are each uniform in `[−3.2, 3.2)`: every orientation
    /// occurs (not uniformly over rotations), which is what collision tests want of a pose.
    pub fn rotation(&mut self) -> Quat {
        Quat::from_euler(
            EulerRot::XYZ,
            self.range(-3.2, 3.2) as f32,
            self.range(-3.2, 3.2) as f32,
            self.range(-3.2, 3.2) as f32,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_gives_same_sequence_and_values_stay_in_range() {
        let mut a = SplitMix64::new(7);
        let mut b = SplitMix64::new(7);
        for _ in 0..1000 {
            let x = a.range(-2.0, 3.0);
            assert_eq!(x, b.range(-2.0, 3.0));
            assert!((-2.0..3.0).contains(&x));
        }
    }

    #[test]
    fn points_stay_in_their_cube_and_rotations_are_unit_and_varied() {
        let mut rng = SplitMix64::new(11);
        let mut far = Vec3::ZERO;
        let mut turned = 0.0f32;
        for _ in 0..1000 {
            let p = rng.vec3(0.5);
            assert!(p.abs().max_element() <= 0.5, "{p}");
            far = far.max(p.abs());
            let r = rng.rotation();
            assert!((r.length() - 1.0).abs() < 1e-5);
            turned = turned.max(r.angle_between(Quat::IDENTITY));
        }
        assert!(far.min_element() > 0.45, "{far}");
        assert!(turned > 3.0, "{turned}");
    }
}
