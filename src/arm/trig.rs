//! `sin_cos` and `atan2` for joint angles without the libm calls.
//!
//! Forward kinematics runs for every posture the planner checks (seven `sin_cos` each) and
//! the IK for every swivel angle it tries; glibc's `sincos` is a general routine (huge
//! arguments, errno, rounding modes) costing about 110 instructions a call, a sixth of a
//! planning query's instructions on the shared desk. Joint and swivel angles are a few radians
//! at most, so a Cody–Waite reduction by π/2 and the fdlibm minimax kernels on [−π/4, π/4]
//! give the same values to within a few units in the last place for a third of the cost.
//! Arguments beyond ±2²⁰ (never a joint angle) and non-finite ones go to the standard routine.
//! `atan2` (six to nine per IK posture, plus the swivel intervals' roots) is likewise the
//! fdlibm reduction and polynomial, on the quotient; zeros and non-finite arguments go to the
//! standard routine, which defines their signed results.

// The fdlibm constants are written as fdlibm publishes them, so they can be checked against
// it digit for digit; the digits beyond a double's precision round to the same value.
#![allow(clippy::excessive_precision)]

use std::f64::consts::FRAC_2_PI;

/// The first 33 bits of π/2, so that `n · PIO2_HI` is exact for `|n| < 2²⁰`.
const PIO2_HI: f64 = 1.570_796_326_734_125_614_17e0;
/// π/2 − `PIO2_HI`.
const PIO2_LO: f64 = 6.077_100_506_506_192_249_32e-11;
/// Adding and subtracting it rounds a double below 2⁵¹ to the nearest integer.
const ROUND_MAGIC: f64 = 6_755_399_441_055_744.0;
/// Above this the reduction's product is no longer exact.
const FAST_LIMIT: f64 = 1_048_576.0;

/// fdlibm `__kernel_sin` coefficients.
const S1: f64 = -1.666_666_666_666_663_243_48e-1;
const S2: f64 = 8.333_333_333_322_489_461_24e-3;
const S3: f64 = -1.984_126_982_985_794_931_34e-4;
const S4: f64 = 2.755_731_370_707_006_767_89e-6;
const S5: f64 = -2.505_076_025_340_686_341_95e-8;
const S6: f64 = 1.589_690_995_211_550_102_21e-10;

/// fdlibm `__kernel_cos` coefficients.
const C1: f64 = 4.166_666_666_666_660_190_37e-2;
const C2: f64 = -1.388_888_888_887_410_957_49e-3;
const C3: f64 = 2.480_158_728_947_672_941_78e-5;
const C4: f64 = -2.755_731_435_139_066_330_35e-7;
const C5: f64 = 2.087_572_321_298_174_827_90e-9;
const C6: f64 = -1.135_964_755_778_819_482_65e-11;

/// fdlibm `atan` breakpoints: `atan(0.5)`, `atan(1)`, `atan(1.5)`, `atan(∞)`, high and low parts.
const ATAN_HI: [f64; 4] = [
    4.636_476_090_008_060_935_15e-1,
    std::f64::consts::FRAC_PI_4,
    9.827_937_232_473_290_540_82e-1,
    std::f64::consts::FRAC_PI_2,
];
const ATAN_LO: [f64; 4] = [
    2.269_877_745_296_168_709_24e-17,
    3.061_616_997_868_383_017_93e-17,
    1.390_331_103_123_099_845_16e-17,
    6.123_233_995_736_766_035_87e-17,
];
/// fdlibm `atan` polynomial.
const AT: [f64; 11] = [
    3.333_333_333_333_293_180_27e-1,
    -1.999_999_999_987_648_324_76e-1,
    1.428_571_427_250_346_637_11e-1,
    -1.111_111_040_546_235_578_80e-1,
    9.090_887_133_436_506_561_96e-2,
    -7.691_876_205_044_829_994_95e-2,
    6.661_073_137_387_531_206_69e-2,
    -5.833_570_133_790_573_486_45e-2,
    4.976_877_994_615_932_360_17e-2,
    -3.653_157_274_421_691_552_70e-2,
    1.628_582_011_536_578_236_23e-2,
];
/// π − the double nearest π.
const PI_LO: f64 = 1.224_646_799_147_353_177_2e-16;

/// `atan(x)` for `x ≥ 0` (fdlibm's reduction to `|x| < 7/16`).
fn atan_non_negative(x: f64) -> f64 {
    let (id, x) = if x < 0.4375 {
        (None, x)
    } else if x < 0.6875 {
        (Some(0), (2.0 * x - 1.0) / (2.0 + x))
    } else if x < 1.1875 {
        (Some(1), (x - 1.0) / (x + 1.0))
    } else if x < 2.4375 {
        (Some(2), (x - 1.5) / (1.0 + 1.5 * x))
    } else {
        (Some(3), -1.0 / x)
    };
    let z = x * x;
    let w = z * z;
    let s1 = z * (AT[0] + w * (AT[2] + w * (AT[4] + w * (AT[6] + w * (AT[8] + w * AT[10])))));
    let s2 = w * (AT[1] + w * (AT[3] + w * (AT[5] + w * (AT[7] + w * AT[9]))));
    match id {
        None => x - x * (s1 + s2),
        Some(i) => ATAN_HI[i] - ((x * (s1 + s2) - ATAN_LO[i]) - x),
    }
}

/// `y.atan2(x)`, to within a few ulps of the standard routine.
#[inline]
pub fn atan2(y: f64, x: f64) -> f64 {
    if !(x.is_finite() && y.is_finite()) || x == 0.0 || y == 0.0 {
        return y.atan2(x);
    }
    // The quotient may overflow to ∞ (atan: π/2) or underflow to 0: both still right to an ulp
    // of the angle.
    let a = atan_non_negative(y.abs() / x.abs());
    match (x > 0.0, y > 0.0) {
        (true, true) => a,
        (true, false) => -a,
        (false, true) => (std::f64::consts::PI - a) + PI_LO,
        (false, false) => (a - PI_LO) - std::f64::consts::PI,
    }
}

/// `(x.sin(), x.cos())`, to within a few ulps of the standard routine.
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    if x.is_nan() || x.abs() >= FAST_LIMIT {
        return x.sin_cos();
    }
    let n = (x * FRAC_2_PI + ROUND_MAGIC) - ROUND_MAGIC;
    let r = (x - n * PIO2_HI) - n * PIO2_LO;
    let z = r * r;
    let s = r + r * z * (S1 + z * (S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)))));
    let hz = 0.5 * z;
    let w = 1.0 - hz;
    let c =
        w + (((1.0 - w) - hz) + z * z * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * C6))))));
    match (n as i64) & 3 {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sin_cos_matches_the_standard_routine() {
        let mut rng = crate::random::SplitMix64::new(11);
        let quarter = std::f64::consts::FRAC_PI_4;
        let specials = [
            0.0,
            -0.0,
            1e-300,
            quarter,
            -quarter,
            2.0 * quarter,
            4.0 * quarter,
            8.0 * quarter,
            -6.0 * quarter,
            3.1,
            FAST_LIMIT * 0.999,
        ];
        let mut worst: f64 = 0.0;
        let joints: Vec<f64> = (0..200_000).map(|_| rng.range(-8.0, 8.0)).collect();
        let far: Vec<f64> = (0..20_000).map(|_| rng.range(-1e5, 1e5)).collect();
        for x in specials.into_iter().chain(joints).chain(far) {
            let (s, c) = sin_cos(x);
            let (es, ec) = x.sin_cos();
            let err = (s - es).abs().max((c - ec).abs());
            // Absolute error: what forward kinematics sees; the reduction's is `|n|·2⁻⁸⁵`.
            let allowed = 4.0 * f64::EPSILON * (1.0 + x.abs() * 1e-5);
            assert!(err <= allowed, "{x}: ({s}, {c}) vs ({es}, {ec})");
            worst = worst.max(err);
        }
        assert!(worst > 0.0, "the standard routine itself was called");
    }

    #[test]
    fn atan2_matches_the_standard_routine() {
        let mut rng = crate::random::SplitMix64::new(12);
        let mut args: Vec<(f64, f64)> = (0..200_000)
            .map(|_| (rng.range(-3.0, 3.0), rng.range(-3.0, 3.0)))
            .collect();
        // Wide ratios, every breakpoint of the reduction, and what the IK meets at the poles.
        args.extend((0..20_000).map(|_| {
            let e = rng.range(-30.0, 30.0);
            (rng.range(-1.0, 1.0) * 10f64.powf(e), rng.range(-1.0, 1.0))
        }));
        for r in [0.4375, 0.6875, 1.1875, 2.4375, 1.0, 0.5, 1.5] {
            for (sy, sx) in [(1.0, 1.0), (-1.0, 1.0), (1.0, -1.0), (-1.0, -1.0)] {
                args.push((sy * r, sx));
                args.push((sy * r * (1.0 + f64::EPSILON), sx));
                args.push((sy * r * (1.0 - f64::EPSILON), sx));
            }
        }
        args.extend([
            (1e-300, 1.0),
            (1.0, 1e-300),
            (1e300, -1e-300),
            (-5e-324, -1.0),
        ]);
        for (y, x) in args {
            let (a, e) = (atan2(y, x), y.atan2(x));
            assert!(
                (a - e).abs() <= 3.0 * f64::EPSILON * e.abs().max(1e-300) + 1e-320,
                "atan2({y}, {x}): {a} vs {e}"
            );
        }
    }

    #[test]
    fn atan2_passes_zeros_and_non_finite_arguments_to_the_standard_routine() {
        let specials = [
            0.0,
            -0.0,
            1.0,
            -1.0,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
        ];
        for y in specials {
            for x in specials {
                let (a, e) = (atan2(y, x), y.atan2(x));
                assert!(
                    a.to_bits() == e.to_bits() || (a.is_nan() && e.is_nan()),
                    "{y} {x}"
                );
            }
        }
    }

    #[test]
    fn sin_cos_passes_huge_and_non_finite_arguments_to_the_standard_routine() {
        for x in [1e7, -3e12, f64::INFINITY, f64::NEG_INFINITY, f64::NAN] {
            let (s, c) = sin_cos(x);
            let (es, ec) = x.sin_cos();
            assert!(
                s.to_bits() == es.to_bits() || (s.is_nan() && es.is_nan()),
                "{x}"
            );
            assert!(
                c.to_bits() == ec.to_bits() || (c.is_nan() && ec.is_nan()),
                "{x}"
            );
        }
    }
}
