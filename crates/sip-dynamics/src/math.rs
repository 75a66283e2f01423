//! Branch-free, portable elementary functions used by the plant.
//!
//! The equations of motion need `sin(alpha)` and `cos(alpha)` once per step. Calling out to a
//! libm for each costs more than the rest of the step and blocks vectorisation of
//! [`crate::BatchEnv`], so this module evaluates both together with the fdlibm/musl kernels
//! (`__sin`, `__cos`, coefficients copied from musl `src/math/__sin.c`, `__cos.c`) after a
//! branch-free Cody-Waite reduction by `pi/2`. The result is the same bits on every platform
//! (pure IEEE-754 double arithmetic, no fused multiply-add, no lookup tables) and within one or two
//! ulp of the correctly rounded value for `|x| < 1e5` rad (tested against `libm`). Beyond that
//! the two-term reduction loses accuracy gracefully; a pendulum angle of 1e5 rad (16 000 turns)
//! is far outside anything the plant is used for.

#![allow(clippy::excessive_precision)] // fdlibm/musl constants, copied verbatim

const TOINT: f64 = 1.5 / f64::EPSILON;
const INVPIO2: f64 = core::f64::consts::FRAC_2_PI;
const PIO2_1: f64 = 1.570_796_326_734_125_614_17e0;
const PIO2_1T: f64 = 6.077_100_506_506_192_249_32e-11;

const S1: f64 = -1.666_666_666_666_663_243_48e-1;
const S2: f64 = 8.333_333_333_322_489_461_24e-3;
const S3: f64 = -1.984_126_982_985_794_931_34e-4;
const S4: f64 = 2.755_731_370_707_006_767_89e-6;
const S5: f64 = -2.505_076_025_340_686_341_95e-8;
const S6: f64 = 1.589_690_995_211_550_102_21e-10;

const C1: f64 = 4.166_666_666_666_660_190_37e-2;
const C2: f64 = -1.388_888_888_887_410_957_49e-3;
const C3: f64 = 2.480_158_728_947_672_941_78e-5;
const C4: f64 = -2.755_731_435_139_066_330_35e-7;
const C5: f64 = 2.087_572_321_298_174_827_90e-9;
const C6: f64 = -1.135_964_755_778_819_482_65e-11;

/// sin on `[-pi/4, pi/4]` of the double-double argument `x + y` (musl `__sin`, `iy = 1`).
#[inline(always)]
fn k_sin(x: f64, y: f64) -> f64 {
    let z = x * x;
    let w = z * z;
    let r = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6);
    let v = z * x;
    x - ((z * (0.5 * y - v * r) - y) - v * S1)
}

/// cos on `[-pi/4, pi/4]` of the double-double argument `x + y` (musl `__cos`).
#[inline(always)]
fn k_cos(x: f64, y: f64) -> f64 {
    let z = x * x;
    let w = z * z;
    let r = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6));
    let hz = 0.5 * z;
    let w = 1.0 - hz;
    w + (((1.0 - w) - hz) + (z * r - x * y))
}

/// `(sin(x), cos(x))`, branch-free and bit-reproducible; see the module documentation for its
/// accuracy. Non-finite input gives NaN for both.
#[inline(always)]
pub fn sin_cos(x: f64) -> (f64, f64) {
    // n = round-to-nearest(x * 2/pi), computed with the 1.5 * 2^52 trick; the low mantissa bits
    // of `t` hold n mod 2^k (two's complement), so `q & 3` is the quadrant for |n| < 2^51.
    let t = x * INVPIO2 + TOINT;
    let q = t.to_bits();
    let n = t - TOINT;
    let r = x - n * PIO2_1;
    let w = n * PIO2_1T;
    let y0 = r - w;
    let y1 = (r - y0) - w;
    let s = k_sin(y0, y1);
    let c = k_cos(y0, y1);
    // Quadrant n mod 4: 0 -> (s, c), 1 -> (c, -s), 2 -> (-s, -c), 3 -> (-c, s).
    let swap = q & 1 != 0;
    let (s1, c1) = if swap { (c, -s) } else { (s, c) };
    // Negate both for quadrants 2 and 3 by flipping the sign bit (exact, cheaper than a multiply).
    let sign = (q & 2) << 62;
    (f64::from_bits(s1.to_bits() ^ sign), f64::from_bits(c1.to_bits() ^ sign))
}

/// `|x|` without relying on `std` (clears the sign bit).
#[inline(always)]
pub fn abs(x: f64) -> f64 {
    f64::from_bits(x.to_bits() & !(1u64 << 63))
}

/// `x` clamped to `[-limit, limit]`; NaN stays NaN (callers reject NaN before clamping).
#[inline(always)]
pub fn clamp_sym(x: f64, limit: f64) -> f64 {
    let y = if x > limit { limit } else { x };
    if y < -limit { -limit } else { y }
}

/// Whether every value is finite, in one pass without an early exit (so that it vectorises):
/// `x * 0` is zero for every finite `x`, NaN for an infinity or a NaN.
#[inline]
pub fn all_finite(v: &[f64]) -> bool {
    v.iter().fold(true, |ok, &x| ok & (x * 0.0 == 0.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ulp_diff(a: f64, b: f64) -> u64 {
        if a == b {
            return 0;
        }
        let ia = a.to_bits() as i64;
        let ib = b.to_bits() as i64;
        // Map to a monotone integer line so values of different sign compare sensibly.
        let ma = if ia < 0 { i64::MIN - ia } else { ia };
        let mb = if ib < 0 { i64::MIN - ib } else { ib };
        ma.abs_diff(mb)
    }

    #[test]
    fn matches_libm_within_two_ulp() {
        let mut worst = (0u64, 0.0f64);
        let n = 400_000;
        for i in 0..=n {
            // Dense near the balancing range, sparser out to 1e5.
            let u = i as f64 / n as f64 * 2.0 - 1.0;
            for x in [u * 0.25, u * 4.0, u * 40.0, u * 1e5] {
                let (s, c) = sin_cos(x);
                let es = libm::sin(x);
                let ec = libm::cos(x);
                // Compare in ulps relative to the larger of the two magnitudes' ulp: near a zero
                // of sin or cos the absolute error of ~1e-17 is what matters.
                let ds = if es.abs() < 1e-3 { ((s - es).abs() / 1.2e-19) as u64 } else { ulp_diff(s, es) };
                let dc = if ec.abs() < 1e-3 { ((c - ec).abs() / 1.2e-19) as u64 } else { ulp_diff(c, ec) };
                let d = ds.max(dc);
                if d > worst.0 {
                    worst = (d, x);
                }
            }
        }
        assert!(worst.0 <= 2, "worst error {} ulp at x = {:e}", worst.0, worst.1);
    }

    #[test]
    fn exact_at_special_points() {
        assert_eq!(sin_cos(0.0), (0.0, 1.0));
        let (s, c) = sin_cos(-0.0);
        assert_eq!(s.to_bits(), (-0.0f64).to_bits());
        assert_eq!(c, 1.0);
        let (s, c) = sin_cos(f64::NAN);
        assert!(s.is_nan() && c.is_nan());
        let (s, _) = sin_cos(f64::INFINITY);
        assert!(s.is_nan());
    }

    #[test]
    fn odd_and_even() {
        for i in 0..10_000 {
            let x = i as f64 * 1.2345e-3 * 7.0;
            let (s, c) = sin_cos(x);
            let (sn, cn) = sin_cos(-x);
            assert_eq!(s.to_bits(), (-sn).to_bits(), "sin not odd at {x}");
            assert_eq!(c.to_bits(), cn.to_bits(), "cos not even at {x}");
        }
    }

    #[test]
    fn clamp_and_abs() {
        assert_eq!(clamp_sym(12.0, 10.0), 10.0);
        assert_eq!(clamp_sym(-12.0, 10.0), -10.0);
        assert_eq!(clamp_sym(3.5, 10.0), 3.5);
        assert_eq!(abs(-2.5), 2.5);
        assert_eq!(abs(2.5), 2.5);
    }
}
