//! Branch-free `exp`, `log` and `log1p` in f64 with exactly the bits of the `libm` crate.
//!
//! The Gaussian head needs an `exp`, a `log1p` (the softplus), a `log` (the log-likelihood) and
//! another `exp` (the sigmoid, PPO's ratio) per sample. `libm`'s functions (ports of FreeBSD's
//! `e_exp.c`, `s_log1p.c` and `e_log.c`) branch on the argument's range, so a loop over a
//! minibatch calls them one sample at a time; they took a fifth of PPO's time. The functions
//! here compute every branch's arithmetic, the same IEEE operations in the same order, and
//! select the branch's result at the end, so a loop over samples vectorises (AVX2, AVX-512) and
//! every result is bit for bit `libm`'s (tested over millions of arguments and every special
//! case). No fused multiply-add, no table: the same bits on every machine and vector width.
//!
//! `libm` is pinned (`Cargo.lock`); the bit-equality tests are what would notice a change of
//! its algorithms.

#![allow(clippy::excessive_precision)] // fdlibm constants, copied verbatim

const LN2HI: f64 = 6.93147180369123816490e-01;
const LN2LO: f64 = 1.90821492927058770002e-10;
// fdlibm's `invln2` (0x3ff71547 652b82fe) is exactly `LOG2_E`.
const INVLN2: f64 = core::f64::consts::LOG2_E;
const P1: f64 = 1.66666666666666019037e-01;
const P2: f64 = -2.77777777770155933842e-03;
const P3: f64 = 6.61375632143793436117e-05;
const P4: f64 = -1.65339022054652515390e-06;
const P5: f64 = 4.13813679705723846039e-08;

const LG1: f64 = 6.666666666666735130e-01;
const LG2: f64 = 3.999999999940941908e-01;
const LG3: f64 = 2.857142874366239149e-01;
const LG4: f64 = 2.222219843214978396e-01;
const LG5: f64 = 1.818357216161805012e-01;
const LG6: f64 = 1.531383769920937332e-01;
const LG7: f64 = 1.479819860511658591e-01;

/// `2^n` for `n` in the normal range `[-1022, 1023]`.
#[inline(always)]
fn pow2(n: i32) -> f64 {
    f64::from_bits(((0x3ff + n) as u64) << 52)
}

/// `e^x`, the bits of `libm::exp` (FreeBSD `e_exp.c`: `x = k ln2 + r`, a rational
/// approximation of `e^r`, then `2^k` by `scalbn`'s steps).
#[inline(always)]
pub fn exp(x: f64) -> f64 {
    let hx = ((x.to_bits() >> 32) as u32) & 0x7fff_ffff;
    let negative = x.to_bits() >> 63 != 0;
    // Keep the reduction's integer in range for the lanes whose result is selected away below
    // (NaN stays NaN).
    let xc = x.clamp(-746.0, 710.0);
    // k = round(x / ln2) as `e_exp.c` computes it for each range of |x|.
    let k_far = (INVLN2 * xc + if negative { -0.5 } else { 0.5 }) as i32;
    let k_near = if negative { -1 } else { 1 };
    let k = if hx > 0x3fd6_2e42 { if hx >= 0x3ff0_a2b2 { k_far } else { k_near } } else { 0 };
    let kf = k as f64;
    let hi = xc - kf * LN2HI;
    let lo = kf * LN2LO;
    let r = hi - lo;
    let rr = r * r;
    let c = r - rr * (P1 + rr * (P2 + rr * (P3 + rr * (P4 + rr * P5))));
    let y = 1.0 + (r * c / (2.0 - c) - lo + hi);
    // scalbn(y, k): k lies in [-1076, 1024]; one pre-scaling outside the normal range.
    let (pre, n) = if k > 1023 {
        (pow2(1023), k - 1023)
    } else if k < -1022 {
        (pow2(-1022) * pow2(53), k + 1022 - 53)
    } else {
        (1.0, k)
    };
    let scaled = y * pre * pow2(n);
    let general = if k == 0 { y } else { scaled };
    let value = if hx <= 0x3e30_0000 { 1.0 + x } else { general };
    if x.is_nan() {
        x
    } else if x > 709.782712893383973096 {
        x * pow2(1023)
    } else if x < -745.13321910194110842 {
        0.0
    } else {
        value
    }
}

/// `2 s (hfsq + R) ...`: the common end of `log` and `log1p` for `f = m - 1`, `m` in
/// `[sqrt(2)/2, sqrt(2)]`, the exponent `k` and the correction `c`.
#[inline(always)]
fn log_tail(f: f64, k: i32, c: f64) -> f64 {
    let hfsq = 0.5 * f * f;
    let s = f / (2.0 + f);
    let z = s * s;
    let w = z * z;
    let t1 = w * (LG2 + w * (LG4 + w * LG6));
    let t2 = z * (LG1 + w * (LG3 + w * (LG5 + w * LG7)));
    let r = t2 + t1;
    let dk = k as f64;
    s * (hfsq + r) + (dk * LN2LO + c) - hfsq + f + dk * LN2HI
}

/// `(m, k)` with `bits = m 2^k` and `m` in `[sqrt(2)/2, sqrt(2))` (the high word's
/// exponent moved by `e_log.c`'s offset).
#[inline(always)]
fn reduce(ui: u64) -> (f64, i32) {
    let hu = ((ui >> 32) as u32).wrapping_add(0x3ff0_0000 - 0x3fe6_a09e);
    let k = (hu >> 20) as i32 - 0x3ff;
    let hu = (hu & 0x000f_ffff) + 0x3fe6_a09e;
    (f64::from_bits(((hu as u64) << 32) | (ui & 0xffff_ffff)), k)
}

/// `ln x`, the bits of `libm::log` (FreeBSD `e_log.c`).
#[inline(always)]
pub fn log(x: f64) -> f64 {
    let ui = x.to_bits();
    let hx = (ui >> 32) as u32;
    // A subnormal is scaled into the normal range first.
    let sub = hx < 0x0010_0000;
    let xs = if sub { x * pow2(54) } else { x };
    let (m, k) = reduce(xs.to_bits());
    let k = if sub { k - 54 } else { k };
    let value = log_tail(m - 1.0, k, 0.0);
    if ui << 1 == 0 {
        f64::NEG_INFINITY
    } else if hx >> 31 != 0 {
        f64::NAN
    } else if hx >= 0x7ff0_0000 {
        x
    } else if ui == 1.0f64.to_bits() {
        0.0
    } else {
        value
    }
}

/// `ln(1 + x)`, the bits of `libm::log1p` (FreeBSD `s_log1p.c`).
#[inline(always)]
pub fn log1p(x: f64) -> f64 {
    let hx = (x.to_bits() >> 32) as u32;
    // Near 0 (sqrt(2)/2 <= 1 + x < sqrt(2)): f = x, no correction. Elsewhere u = 1 + x rounded,
    // reduced, with the rounding error of 1 + x as the correction.
    let near = hx < 0x3fda_827a || hx >> 31 != 0;
    let near = near && hx <= 0xbfd2_bec4;
    let u = 1.0 + x;
    let (m, k_far) = reduce(u.to_bits());
    let c_far = if k_far < 54 { (if k_far >= 2 { 1.0 - (u - x) } else { x - (u - 1.0) }) / u } else { 0.0 };
    let (f, k, c) = if near { (x, 0, 0.0) } else { (m - 1.0, k_far, c_far) };
    let value = log_tail(f, k, c);
    let small = hx < 0x3fda_827a || hx >> 31 != 0;
    if small && hx >= 0xbff0_0000 {
        if x == -1.0 { f64::NEG_INFINITY } else { f64::NAN }
    } else if (small && (hx << 1) < (0x3ca0_0000 << 1)) || (!small && hx >= 0x7ff0_0000) {
        // |x| < 2^-53: x itself; +inf and NaN: themselves.
        x
    } else {
        value
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn same(a: f64, b: f64) -> bool {
        a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
    }

    /// Every bit pattern class: specials, the branch boundaries of each function and their
    /// neighbours, subnormals, and random bit patterns and values over the whole line.
    fn arguments() -> Vec<f64> {
        let mut v = vec![
            0.0,
            -0.0,
            1.0,
            -1.0,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            -f64::NAN,
            f64::MIN_POSITIVE,
            -f64::MIN_POSITIVE,
            f64::MAX,
            f64::MIN,
            f64::EPSILON,
            5e-324,
            -5e-324,
            709.782712893383973096,
            -745.13321910194110842,
            -708.39641853226410622,
            710.0,
            -746.0,
            0.5 * core::f64::consts::LN_2,
            1.5 * core::f64::consts::LN_2,
            core::f64::consts::FRAC_1_SQRT_2 - 1.0,
            core::f64::consts::SQRT_2 - 1.0,
            2f64.powi(-28),
            2f64.powi(-53),
            2f64.powi(53),
            2f64.powi(54),
        ];
        let edges: Vec<f64> = v.clone();
        for e in edges {
            let b = e.to_bits();
            for d in 1..=64u64 {
                v.push(f64::from_bits(b.wrapping_add(d)));
                v.push(f64::from_bits(b.wrapping_sub(d)));
                v.push(-f64::from_bits(b.wrapping_add(d)));
            }
        }
        for hi in [0x3fd6_2e42u64, 0x3ff0_a2b2, 0x3e30_0000, 0x4086_232b, 0x3fda_827a, 0xbfd2_bec4, 0x3ca0_0000] {
            for lo in [0u64, 1, 0xffff_ffff, 0x8000_0000] {
                for h in [hi - 1, hi, hi + 1] {
                    v.push(f64::from_bits((h << 32) | lo));
                    v.push(-f64::from_bits((h << 32) | lo));
                }
            }
        }
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(7);
        for _ in 0..1_000_000 {
            v.push(f64::from_bits(rng.random::<u64>()));
        }
        for scale in [1e-20, 1e-6, 0.3, 1.0, 3.0, 30.0, 800.0] {
            for _ in 0..300_000 {
                v.push(rng.random_range(-1.0..1.0) * scale);
            }
        }
        // Near -1 for log1p, near 1 for log.
        for _ in 0..200_000 {
            let d: f64 = rng.random_range(-1e-3..1e-3);
            v.push(-1.0 + d.abs());
            v.push(1.0 + d);
        }
        v
    }

    #[test]
    fn exp_log_and_log1p_have_libms_bits_everywhere() {
        for x in arguments() {
            assert!(same(exp(x), libm::exp(x)), "exp({x:e}): {:e} vs libm {:e}", exp(x), libm::exp(x));
            assert!(same(log(x), libm::log(x)), "log({x:e}): {:e} vs libm {:e}", log(x), libm::log(x));
            assert!(same(log1p(x), libm::log1p(x)), "log1p({x:e}): {:e} vs libm {:e}", log1p(x), libm::log1p(x));
        }
    }

    #[test]
    fn the_special_values_are_the_ieee_ones() {
        assert_eq!(exp(0.0), 1.0);
        assert_eq!(exp(f64::NEG_INFINITY), 0.0);
        assert_eq!(exp(f64::INFINITY), f64::INFINITY);
        assert_eq!(exp(1000.0), f64::INFINITY);
        assert!(exp(f64::NAN).is_nan());
        assert_eq!(log(1.0), 0.0);
        assert_eq!(log(0.0), f64::NEG_INFINITY);
        assert!(log(-1.0).is_nan() && log(f64::NAN).is_nan());
        assert_eq!(log1p(-1.0), f64::NEG_INFINITY);
        assert!(log1p(-2.0).is_nan());
        assert_eq!(log1p(f64::INFINITY), f64::INFINITY);
        // And against the defining identities, independent of libm.
        assert!((log(exp(1.2345)) - 1.2345).abs() < 1e-15);
        assert!((log1p(1e-300) - 1e-300).abs() == 0.0);
    }
}
