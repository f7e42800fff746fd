//! The float functions the core needs beyond `core`'s. With `std` they are std's own (every
//! result the same to the bit as before the core was `no_std`-able); without it `libm`'s,
//! through num-traits' `Float`, which a module that calls `sin`, `sqrt`, `powf` and the
//! like brings into scope with `#[cfg(not(any(test, feature = "std")))] use
//! crate::math::Float as _;` (where std is linked, its inherent methods are there and the
//! import is not).

#[cfg(not(any(test, feature = "std")))]
pub use num_traits::Float;

/// `x mod m` in [0, |m|): std's `f64::rem_euclid`, the same expression, for `no_std` too.
pub fn rem_euclid(x: f64, m: f64) -> f64 {
    let r = x % m;
    if r < 0.0 { r + m.abs() } else { r }
}

/// atan(x) to an ulp or two: Cephes' rational approximation (range reduced at tan 3π/8
/// and 0.66). The per-frame path calls atan2 a dozen times; glibc's correctly rounded
/// atan2/acos took 15–20 ns each there (issue #31), this takes a few.
#[inline]
pub fn atan(x: f64) -> f64 {
    const P: [f64; 5] = [
        -8.750_608_600_031_904e-1,
        -1.615_753_718_733_365e1,
        -7.500_855_792_314_705e1,
        -1.228_866_684_490_136e2,
        -6.485_021_904_942_025e1,
    ];
    const Q: [f64; 5] = [
        2.485_846_490_142_306e1,
        1.650_270_098_316_988_5e2,
        4.328_810_604_912_903e2,
        4.853_903_996_359_137e2,
        1.945_506_571_482_614e2,
    ];
    const TAN_3PI_8: f64 = 2.414_213_562_373_095;
    const MORE_BITS: f64 = 6.123_233_995_736_766e-17;
    let a = x.abs();
    let (base, r, extra) = if a > TAN_3PI_8 {
        (core::f64::consts::FRAC_PI_2, -1.0 / a, MORE_BITS)
    } else if a <= 0.66 {
        (0.0, a, 0.0)
    } else {
        (
            core::f64::consts::FRAC_PI_4,
            (a - 1.0) / (a + 1.0),
            0.5 * MORE_BITS,
        )
    };
    let z = r * r;
    let p = (((P[0] * z + P[1]) * z + P[2]) * z + P[3]) * z + P[4];
    let q = ((((z + Q[0]) * z + Q[1]) * z + Q[2]) * z + Q[3]) * z + Q[4];
    let v = base + (r * (z * p / q) + r + extra);
    if x < 0.0 { -v } else { v }
}

/// atan2(y, x) in (−π, π] from [`atan`] of the smaller over the larger magnitude, within a
/// few ulp of std's; NaN for a NaN argument, 0 for (0, 0) as std.
#[inline]
pub fn atan2(y: f64, x: f64) -> f64 {
    if x.is_nan() || y.is_nan() {
        return f64::NAN;
    }
    let (ax, ay) = (x.abs(), y.abs());
    let (lo, hi) = if ay > ax { (ax, ay) } else { (ay, ax) };
    let r = if hi == 0.0 {
        0.0
    } else if hi.is_infinite() {
        // Both infinite: π/4; one: 0 (then turned to π/2 below as std does).
        if lo.is_infinite() {
            core::f64::consts::FRAC_PI_4
        } else {
            0.0
        }
    } else {
        atan(lo / hi)
    };
    unfold(r, y, x)
}

/// The angle of (y, x) from `r`, the angle of its octant's ratio min(|x|,|y|)/max(|x|,|y|).
#[inline]
fn unfold(mut r: f64, y: f64, x: f64) -> f64 {
    use core::f64::consts::{FRAC_PI_2, PI};
    if y.abs() > x.abs() {
        r = FRAC_PI_2 - r;
    }
    if x.is_sign_negative() {
        r = PI - r;
    }
    if y.is_sign_negative() { -r } else { r }
}

/// atan2(y, x) to 1.2e-5 rad (0.0007°): Abramowitz & Stegun 4.4.49's polynomial on the
/// octant's ratio, one division. For placing a direction in a table of 2° and 10° cells
/// (the tyre roll's), where a thousandth of a degree moves the value read by ~1e-4°; the
/// slope the monitor reports comes from [`atan2`].
#[inline]
pub fn atan2_coarse(y: f64, x: f64) -> f64 {
    let (ax, ay) = (x.abs(), y.abs());
    let (lo, hi) = if ay > ax { (ax, ay) } else { (ay, ax) };
    if hi == 0.0 || !hi.is_finite() {
        // (0, 0), NaN and infinities: the exact function's answers.
        return atan2(y, x);
    }
    let r = lo / hi;
    let z = r * r;
    let a = r
        * (0.999_866_0
            + z * (-0.330_299_5 + z * (0.180_141_0 + z * (-0.085_133_0 + z * 0.020_835_1))));
    unfold(a, y, x)
}

/// sin and cos of an angle known to be small (a body's roll on its tyres, a gyro sample's turn: degrees or less): Taylor
/// terms to x¹⁵ within an ulp for |x| ≤ 0.5 rad; larger angles go to the full
/// functions.
#[inline]
pub fn sin_cos_small(x: f64) -> (f64, f64) {
    if x.abs() > 0.5 || x.is_nan() {
        #[cfg(not(any(test, feature = "std")))]
        use num_traits::Float as _;
        return x.sin_cos();
    }
    // Taylor coefficients ±1/n! as constants (a division by 6.0 is a division: it cost
    // more than the sincos it replaced).
    const S: [f64; 7] = [
        -1.0 / 6.0,
        1.0 / 120.0,
        -1.0 / 5_040.0,
        1.0 / 362_880.0,
        -1.0 / 39_916_800.0,
        1.0 / 6_227_020_800.0,
        -1.0 / 1_307_674_368_000.0,
    ];
    const C: [f64; 7] = [
        -1.0 / 2.0,
        1.0 / 24.0,
        -1.0 / 720.0,
        1.0 / 40_320.0,
        -1.0 / 3_628_800.0,
        1.0 / 479_001_600.0,
        -1.0 / 87_178_291_200.0,
    ];
    let z = x * x;
    let ps = S[0] + z * (S[1] + z * (S[2] + z * (S[3] + z * (S[4] + z * (S[5] + z * S[6])))));
    let pc = C[0] + z * (C[1] + z * (C[2] + z * (C[3] + z * (C[4] + z * (C[5] + z * C[6])))));
    let s = x + x * z * ps;
    let c = 1.0 + z * pc;
    (s, c)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small deterministic generator (no dependency for a test of three functions).
    fn lcg(state: &mut u64) -> f64 {
        *state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (*state >> 11) as f64 / (1u64 << 53) as f64
    }

    #[test]
    fn atan2_is_within_a_few_ulp_of_std_everywhere() {
        let mut s = 1u64;
        let mut worst = 0.0f64;
        for i in 0..2_000_000 {
            let scale = [1e-300, 1e-8, 1.0, 9.81, 1e8, 1e300][i % 6];
            let y = (lcg(&mut s) * 2.0 - 1.0) * scale;
            let x = (lcg(&mut s) * 2.0 - 1.0) * [1e-8, 1.0, 1e8][i % 3];
            let (a, b) = (atan2(y, x), y.atan2(x));
            worst = worst.max((a - b).abs() / b.abs().max(1e-300) / f64::EPSILON);
        }
        assert!(worst <= 4.0, "worst {worst} ulp");
        for (y, x) in [
            (0.0, 0.0),
            (-0.0, 0.0),
            (0.0, -0.0),
            (-0.0, -0.0),
            (1.0, 0.0),
            (-1.0, 0.0),
            (0.0, -1.0),
            (-0.0, -1.0),
            (f64::INFINITY, 1.0),
            (1.0, f64::NEG_INFINITY),
            (f64::INFINITY, f64::INFINITY),
            (-f64::INFINITY, f64::NEG_INFINITY),
            (1.0, 1.0),
            (1.0, -1.0),
        ] {
            assert_eq!(
                atan2(y, x).to_bits(),
                y.atan2(x).to_bits(),
                "atan2({y}, {x})"
            );
        }
        assert!(atan2(f64::NAN, 1.0).is_nan() && atan2(1.0, f64::NAN).is_nan());
    }

    #[test]
    fn the_coarse_atan2_is_within_1_2e_5_rad() {
        let mut s = 5u64;
        let mut worst = 0.0f64;
        for _ in 0..1_000_000 {
            let (y, x) = (lcg(&mut s) * 2.0 - 1.0, lcg(&mut s) * 2.0 - 1.0);
            worst = worst.max((atan2_coarse(y, x) - y.atan2(x)).abs());
        }
        assert!(worst <= 1.2e-5, "{worst}"); // measured 1.15e-5
        for (y, x) in [(0.0, 0.0), (-0.0, -1.0), (1.0, 0.0), (0.0, -1.0)] {
            assert_eq!(
                atan2_coarse(y, x).to_bits(),
                y.atan2(x).to_bits(),
                "({y}, {x})"
            );
        }
        assert!(atan2_coarse(f64::NAN, 1.0).is_nan());
    }

    #[test]
    fn small_angle_sin_cos_is_within_an_ulp_of_std() {
        let mut s = 7u64;
        for _ in 0..1_000_000 {
            let x = (lcg(&mut s) * 2.0 - 1.0) * 0.6;
            let (a, b) = (sin_cos_small(x), x.sin_cos());
            assert!(
                (a.0 - b.0).abs() <= 2.0 * f64::EPSILON * b.0.abs().max(1e-300),
                "sin {x}"
            );
            assert!((a.1 - b.1).abs() <= 2.0 * f64::EPSILON, "cos {x}");
        }
        assert!(sin_cos_small(f64::NAN).0.is_nan());
    }
}
