//! The dense products of the training path's deep networks, `C = A B` or `C = C + A B`, in
//! f32 and f64, with no heap allocation: sized for the networks sip trains (tens to a few
//! hundred units, minibatches of tens to thousands of samples).
//!
//! ## The order of the sums (every machine, every build)
//! Every element of `C` is the fused multiply-add chain `acc = fma(a_p,k, b_k,q, acc)` over `k`
//! in order, from 0, in blocks of [`KC`] = 256 terms; each block's sum is stored (the first
//! block of `C = A B`) or added to `C` (`C = C + A B`, and every later block). These are the
//! sums of `matrixmultiply` 0.3's FMA kernels (its AVX2 and AVX-512 ones, `KC` = 256), which
//! trained sip's deep networks before this module did: on a CPU with FMA the results keep
//! their bits (tested against `matrixmultiply` where the CPU has FMA). Unlike `matrixmultiply`,
//! the sums do not depend on the CPU: the baseline build (`SIP_ISA=scalar`, or a CPU without
//! FMA) rounds each fused multiply-add exactly too, in software (slower, the same bits).
//!
//! ## How
//! `C`, or its transpose where a cost model says it is cheaper, is cut into panels of `W`
//! columns (one vector: 16 f32 or 8 f64 on AVX-512, 8 or 4 on AVX2) and tiles of up to 8 rows.
//! A tile's 8 accumulators stay in registers over a block of `k`: per term, one row of the
//! panel is loaded and each of the tile's `a_p,k` broadcast into a fused multiply-add. A panel
//! of `B` whose rows are not contiguous is first copied into a buffer on the stack (a row at a
//! time by one gather; the last, narrower panel element by element, zero-padded: its padded
//! lanes are computed and never stored). No operand is packed otherwise: the networks' layers
//! fit in the first-level cache. Each kernel runs compiled for the widest vector unit the CPU
//! has within `sip_dynamics::isa`'s limit, as the shallow kernels do, on that unit's
//! intrinsics; the baseline build's lanes call `libm`'s `fma`/`fmaf` (exact, and many times
//! slower: a CPU without FMA, or `SIP_ISA=scalar`).

use crate::dispatch::widest;
use core::mem::MaybeUninit;

/// Terms summed per block before the block is added to `C` (`matrixmultiply`'s `KC`).
pub const KC: usize = 256;

/// One operand: its elements and its row and column strides (element `(i, j)` at
/// `i * rs + j * cs`).
#[derive(Clone, Copy)]
pub struct Mat<'a, T> {
    /// The elements.
    pub data: &'a [T],
    /// Row stride.
    pub rs: usize,
    /// Column stride.
    pub cs: usize,
}

/// The element type of the products: `f32` or `f64`, with an exactly rounded fused
/// multiply-add (`libm`'s, in software: the baseline build's, and the tests' reference).
pub(crate) trait Elem: Copy + core::ops::Add<Output = Self> {
    const ZERO: Self;
    /// `self * b + c`, rounded once.
    fn fma(self, b: Self, c: Self) -> Self;
}

impl Elem for f32 {
    const ZERO: f32 = 0.0;
    #[inline(always)]
    fn fma(self, b: f32, c: f32) -> f32 {
        libm::fmaf(self, b, c)
    }
}

impl Elem for f64 {
    const ZERO: f64 = 0.0;
    #[inline(always)]
    fn fma(self, b: f64, c: f64) -> f64 {
        libm::fma(self, b, c)
    }
}

/// The shape of one product: `C` (`m x n`) = `A` (`m x k`) `B` (`k x n`), and whether `C`
/// keeps its elements and adds the product (`accumulate`) or is overwritten.
#[derive(Clone, Copy)]
pub struct Shape {
    /// Rows of `A` and `C`.
    pub m: usize,
    /// Columns of `A`, rows of `B`: the terms of each sum.
    pub k: usize,
    /// Columns of `B` and `C`.
    pub n: usize,
    /// `C = C + A B` (else `C = A B`).
    pub accumulate: bool,
}

macro_rules! products {
    ($name:ident, $t:ty) => {
        widest! {
            /// The product of [`Shape`] in this type (module docs), on the widest vectors the CPU
            /// runs within `SIP_ISA`. Panics where an operand is shorter than its shape.
            pub fn $name(s: Shape, a: Mat<'_, $t>, b: Mat<'_, $t>, c: &mut [$t], rsc: usize, csc: usize) {
                product::<$t, <Width<VECTOR_BYTES> as Lanes<$t>>::V, { VECTOR_BYTES / size_of::<$t>() }>(s, a, b, c, rsc, csc)
            }
        }
    };
}

products!(gemm_f32, f32);
products!(gemm_f64, f64);

/// `W` lanes of `T` and the operations of a tile. The methods run only in a build whose CPU
/// features they are compiled for (`widest!` picks the build; each type belongs to one).
trait Vector<T>: Copy {
    /// Every lane `v`.
    unsafe fn splat(v: T) -> Self;
    /// `W` elements from `p` (any alignment).
    unsafe fn load(p: *const T) -> Self;
    /// Store the `W` lanes at `p` (any alignment).
    unsafe fn store(self, p: *mut T);
    /// `a b + c`, lane by lane, each rounded once.
    unsafe fn fma(a: Self, b: Self, c: Self) -> Self;
    /// `a + b`, lane by lane.
    unsafe fn add(a: Self, b: Self) -> Self;
    /// Lane `l` from `p + l stride` (`stride (W - 1)` below `i32::MAX`).
    unsafe fn gather(p: *const T, stride: usize) -> Self;
}

/// A build's vector width in bytes, and (through [`Lanes`]) its vector of each type.
struct Width<const BYTES: usize>;

trait Lanes<T> {
    type V: Vector<T>;
}

/// The baseline's lanes: an array, each lane's fused multiply-add exactly rounded by `libm`
/// (in software).
#[derive(Clone, Copy)]
struct Soft<T, const N: usize>([T; N]);

impl<T: Elem, const N: usize> Vector<T> for Soft<T, N> {
    #[inline(always)]
    unsafe fn splat(v: T) -> Self {
        Self([v; N])
    }
    #[inline(always)]
    unsafe fn load(p: *const T) -> Self {
        // SAFETY: the caller's `N` elements at `p`.
        Self(unsafe { p.cast::<[T; N]>().read_unaligned() })
    }
    #[inline(always)]
    unsafe fn store(self, p: *mut T) {
        // SAFETY: as `load`.
        unsafe { p.cast::<[T; N]>().write_unaligned(self.0) }
    }
    #[inline(always)]
    unsafe fn fma(a: Self, b: Self, c: Self) -> Self {
        Self(core::array::from_fn(|l| a.0[l].fma(b.0[l], c.0[l])))
    }
    #[inline(always)]
    unsafe fn add(a: Self, b: Self) -> Self {
        Self(core::array::from_fn(|l| a.0[l] + b.0[l]))
    }
    #[inline(always)]
    unsafe fn gather(p: *const T, stride: usize) -> Self {
        // SAFETY: the caller's lanes.
        Self(core::array::from_fn(|l| unsafe { *p.add(l * stride) }))
    }
}

impl Lanes<f32> for Width<16> {
    type V = Soft<f32, 4>;
}
impl Lanes<f64> for Width<16> {
    type V = Soft<f64, 2>;
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::{Lanes, Vector, Width};
    use core::arch::x86_64::*;

    /// One vector type of one build: its lanes' operations by their intrinsics.
    macro_rules! vector {
        ($v:ident($raw:ty) of $t:ty, $bytes:literal bytes, $feature:literal:
         $splat:ident, $load:ident, $store:ident, $fma:ident, $add:ident;
         $index:ty, $set_index:ident, $mul_index:ident, $gather:expr) => {
            #[derive(Clone, Copy)]
            pub(super) struct $v($raw);
            impl Vector<$t> for $v {
                #[inline]
                #[target_feature(enable = $feature)]
                unsafe fn splat(v: $t) -> Self {
                    Self($splat(v))
                }
                #[inline]
                #[target_feature(enable = $feature)]
                unsafe fn load(p: *const $t) -> Self {
                    // SAFETY: the caller's lanes at `p`.
                    Self(unsafe { $load(p) })
                }
                #[inline]
                #[target_feature(enable = $feature)]
                unsafe fn store(self, p: *mut $t) {
                    // SAFETY: as `load`.
                    unsafe { $store(p, self.0) }
                }
                #[inline]
                #[target_feature(enable = $feature)]
                unsafe fn fma(a: Self, b: Self, c: Self) -> Self {
                    Self($fma(a.0, b.0, c.0))
                }
                #[inline]
                #[target_feature(enable = $feature)]
                unsafe fn add(a: Self, b: Self) -> Self {
                    Self($add(a.0, b.0))
                }
                #[inline]
                #[target_feature(enable = $feature)]
                unsafe fn gather(p: *const $t, stride: usize) -> Self {
                    const W: usize = $bytes / size_of::<$t>();
                    let lanes: [i32; W] = core::array::from_fn(|l| l as i32);
                    // SAFETY: `W` lanes of i32 are the index vector's bytes.
                    let at: $index = unsafe { core::mem::transmute(lanes) };
                    let at = $mul_index(at, $set_index(stride as i32));
                    // The caller's lanes, `p + l stride` (l stride below i32::MAX).
                    let gather = $gather;
                    Self(gather(at, p))
                }
            }
            impl Lanes<$t> for Width<$bytes> {
                type V = $v;
            }
        };
    }

    vector! { F32x16(__m512) of f32, 64 bytes, "avx512f":
    _mm512_set1_ps, _mm512_loadu_ps, _mm512_storeu_ps, _mm512_fmadd_ps, _mm512_add_ps;
    __m512i, _mm512_set1_epi32, _mm512_mullo_epi32, |at, p| unsafe { _mm512_i32gather_ps::<4>(at, p) } }
    vector! { F64x8(__m512d) of f64, 64 bytes, "avx512f":
    _mm512_set1_pd, _mm512_loadu_pd, _mm512_storeu_pd, _mm512_fmadd_pd, _mm512_add_pd;
    __m256i, _mm256_set1_epi32, _mm256_mullo_epi32, |at, p| unsafe { _mm512_i32gather_pd::<8>(at, p) } }
    vector! { F32x8(__m256) of f32, 32 bytes, "avx2,fma":
    _mm256_set1_ps, _mm256_loadu_ps, _mm256_storeu_ps, _mm256_fmadd_ps, _mm256_add_ps;
    __m256i, _mm256_set1_epi32, _mm256_mullo_epi32, |at, p| unsafe { _mm256_i32gather_ps::<4>(p, at) } }
    vector! { F64x4(__m256d) of f64, 32 bytes, "avx2,fma":
    _mm256_set1_pd, _mm256_loadu_pd, _mm256_storeu_pd, _mm256_fmadd_pd, _mm256_add_pd;
    __m128i, _mm_set1_epi32, _mm_mullo_epi32, |at, p| unsafe { _mm256_i32gather_pd::<8>(p, at) } }
}

/// The cost of computing `m x n` with panels along `n`, in vector FMAs (a model fitted to
/// timings of the deep networks' products): the tiles' FMAs; each element of `B` copied into
/// a panel, 2 where a full panel's row is one gather, 6 where it is copied element by element;
/// each element of `C` stored, 2 where its row is strided (else one vector store per `W`).
fn cost<const W: usize>(m: usize, k: usize, n: usize, b: Mat<'_, impl Copy>, csc: usize) -> usize {
    let fmas = m * n.div_ceil(W) * k;
    let (full, part) = (n / W * W, n % W);
    let copied = if b.cs == 1 { 6 * part * k } else { (2 * full + 6 * part) * k };
    let stored = if csc == 1 { m * n.div_ceil(W) } else { 2 * m * n };
    fmas + copied + stored
}

/// The last element an `r x c` operand at these strides touches, plus one.
fn extent(r: usize, c: usize, rs: usize, cs: usize) -> usize {
    (r - 1) * rs + (c - 1) * cs + 1
}

#[inline(always)]
fn product<T: Elem, V: Vector<T>, const W: usize>(
    s: Shape,
    a: Mat<'_, T>,
    b: Mat<'_, T>,
    c: &mut [T],
    rsc: usize,
    csc: usize,
) {
    debug_assert_eq!(size_of::<V>(), W * size_of::<T>());
    let Shape { m, k, n, accumulate } = s;
    if m == 0 || n == 0 {
        return;
    }
    assert!(c.len() >= extent(m, n, rsc, csc), "gemm: C shorter than its shape");
    if k == 0 {
        if !accumulate {
            for i in 0..m {
                for j in 0..n {
                    c[i * rsc + j * csc] = T::ZERO;
                }
            }
        }
        return;
    }
    // The tiles read A and B unchecked: every element of both shapes lies inside its slice.
    assert!(
        a.data.len() >= extent(m, k, a.rs, a.cs) && b.data.len() >= extent(k, n, b.rs, b.cs),
        "gemm: an operand shorter than its shape"
    );
    // C^T = B^T A^T: the same sums, with panels along C's rows.
    let bt = Mat { data: a.data, rs: a.cs, cs: a.rs };
    if cost::<W>(n, k, m, bt, rsc) < cost::<W>(m, k, n, b, csc) {
        let at = Mat { data: b.data, rs: b.cs, cs: b.rs };
        panels::<T, V, W>(Shape { m: n, k, n: m, accumulate }, at, bt, c, csc, rsc);
    } else {
        panels::<T, V, W>(s, a, b, c, rsc, csc);
    }
}

/// Rows of `C` per register tile: 8 accumulators, enough in flight for two FMA pipes.
const ROWS: usize = 8;

/// [`product`] once the operands are checked to hold their shapes.
#[inline(always)]
fn panels<T: Elem, V: Vector<T>, const W: usize>(
    s: Shape,
    a: Mat<'_, T>,
    b: Mat<'_, T>,
    c: &mut [T],
    rsc: usize,
    csc: usize,
) {
    let Shape { m, k, n, accumulate } = s;
    // The copy of a panel: rows 0..kc written before they are read.
    let mut buf = [const { MaybeUninit::<[T; W]>::uninit() }; KC];
    for q0 in (0..n).step_by(W) {
        let w = W.min(n - q0);
        let direct = b.cs == 1 && w == W;
        for k0 in (0..k).step_by(KC) {
            let kc = KC.min(k - k0);
            let panel = if direct {
                // Rows k0..k0 + kc of B, W contiguous elements from column q0 in each: inside
                // `b` (checked in `product`; q0 + W <= n).
                Panel { at: b.data[(k0 * b.rs + q0)..].as_ptr(), ld: b.rs }
            } else {
                let src = b.data.as_ptr();
                let gathered = w == W && b.cs.checked_mul(W).is_some_and(|span| span <= i32::MAX as usize);
                for (kk, row) in buf[..kc].iter_mut().enumerate() {
                    let from = (k0 + kk) * b.rs + q0 * b.cs;
                    let mut r = [T::ZERO; W];
                    if gathered {
                        // SAFETY: elements (k0 + kk, q0 + l), l < W, of B, inside `b` (checked
                        // in `product`), at offsets l b.cs below i32::MAX; this build's vector.
                        unsafe { V::gather(src.add(from), b.cs).store(r.as_mut_ptr()) };
                    } else {
                        for (l, v) in r[..w].iter_mut().enumerate() {
                            // SAFETY: element (k0 + kk, q0 + l) of B, inside `b` (checked in
                            // `product`).
                            *v = unsafe { *src.add(from + l * b.cs) };
                        }
                    }
                    row.write(r);
                }
                Panel { at: buf.as_ptr().cast::<T>(), ld: W }
            };
            let t = Tile { k0, kc, q0, w, add: accumulate || k0 > 0, rsc, csc };
            let mut p0 = 0;
            // SAFETY (each call): rows p0..p0 + R <= m of A at columns k0..k0 + kc <= k lie
            // inside `a` (checked in `product`), the panel's rows 0..kc are as above, and the
            // vector type is this build's.
            while p0 + ROWS <= m {
                unsafe { tile::<T, V, W, ROWS>(p0, t, a, panel, c) };
                p0 += ROWS;
            }
            unsafe {
                match m - p0 {
                    0 => {}
                    1 => tile::<T, V, W, 1>(p0, t, a, panel, c),
                    2 => tile::<T, V, W, 2>(p0, t, a, panel, c),
                    3 => tile::<T, V, W, 3>(p0, t, a, panel, c),
                    4 => tile::<T, V, W, 4>(p0, t, a, panel, c),
                    5 => tile::<T, V, W, 5>(p0, t, a, panel, c),
                    6 => tile::<T, V, W, 6>(p0, t, a, panel, c),
                    _ => tile::<T, V, W, 7>(p0, t, a, panel, c),
                }
            }
        }
    }
}

/// `kc` rows of `W` elements of `B`'s panel, row `kk` at `at + kk ld`: in place, or the copy.
#[derive(Clone, Copy)]
struct Panel<T> {
    at: *const T,
    ld: usize,
}

/// Where a tile sums from and stores to.
#[derive(Clone, Copy)]
struct Tile {
    k0: usize,
    kc: usize,
    q0: usize,
    w: usize,
    add: bool,
    rsc: usize,
    csc: usize,
}

/// Rows `p0..p0 + R` of `C`, columns `q0..q0 + w`, over the terms `k0..k0 + kc`.
///
/// # Safety
/// Elements `(p0 + r, k0 + kk)` of `a` (`r < R`, `kk < kc`) lie inside `a.data`; the panel's
/// rows `0..kc` hold `W` initialised elements each; the CPU runs `V`.
#[inline(always)]
unsafe fn tile<T: Elem, V: Vector<T>, const W: usize, const R: usize>(
    p0: usize,
    t: Tile,
    a: Mat<'_, T>,
    panel: Panel<T>,
    c: &mut [T],
) {
    // SAFETY (the whole body): the function's contract.
    unsafe {
        let zero = V::splat(T::ZERO);
        let mut acc = [zero; R];
        let base = a.data.as_ptr().add(p0 * a.rs + t.k0 * a.cs);
        for kk in 0..t.kc {
            let b = V::load(panel.at.add(kk * panel.ld));
            let col = base.add(kk * a.cs);
            for (r, acc) in acc.iter_mut().enumerate() {
                *acc = V::fma(V::splat(*col.add(r * a.rs)), b, *acc);
            }
        }
        for (r, acc) in acc.iter().enumerate() {
            let row = (p0 + r) * t.rsc + t.q0 * t.csc;
            if t.csc == 1 && t.w == W {
                let dst = c[row..row + W].as_mut_ptr();
                let v = if t.add { V::add(V::load(dst), *acc) } else { *acc };
                v.store(dst);
            } else {
                let mut lanes = [T::ZERO; W];
                acc.store(lanes.as_mut_ptr());
                for (l, v) in lanes[..t.w].iter().enumerate() {
                    let e = &mut c[row + l * t.csc];
                    *e = if t.add { *e + *v } else { *v };
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// The module docs' sums, element by element.
    fn reference<T: Elem>(s: Shape, a: Mat<'_, T>, b: Mat<'_, T>, c: &mut [T], rsc: usize, csc: usize) {
        for i in 0..s.m {
            for j in 0..s.n {
                let e = &mut c[i * rsc + j * csc];
                if !s.accumulate {
                    *e = T::ZERO;
                }
                for k0 in (0..s.k).step_by(KC) {
                    let mut acc = T::ZERO;
                    for k in k0..s.k.min(k0 + KC) {
                        acc = a.data[i * a.rs + k * a.cs].fma(b.data[k * b.rs + j * b.cs], acc);
                    }
                    *e = if s.accumulate || k0 > 0 { *e + acc } else { acc };
                }
            }
        }
    }

    /// Row-major or column-major strides of an `r x c` matrix.
    fn strides(r: usize, c: usize, row_major: bool) -> (usize, usize) {
        if row_major { (c, 1) } else { (1, r) }
    }

    /// Shapes from 1 to past a block of `k` and past several panels and tiles, each operand in
    /// either layout, overwritten and accumulated, on every vector unit this CPU runs: bit for
    /// bit the reference (random operands, where a product rounded before the sum would
    /// differ).
    #[test]
    fn products_are_the_documented_sums_bit_for_bit_on_every_vector_unit() {
        use sip_dynamics::isa::{self, Isa};
        let widest = Isa::detected();
        for unit in Isa::ALL.into_iter().filter(|u| *u <= widest) {
            assert_eq!(isa::set_limit(Some(unit)), unit);
            products_match_the_reference(unit);
        }
        isa::set_limit(None);
    }

    fn products_match_the_reference(unit: sip_dynamics::isa::Isa) {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
        let dims = [1usize, 2, 5, 6, 7, 8, 9, 16, 17, 33, 64];
        for trial in 0..300 {
            let m = dims[rng.random_range(0..dims.len())];
            let n = dims[rng.random_range(0..dims.len())];
            let k = if trial % 10 == 0 { rng.random_range(250..600) } else { dims[rng.random_range(0..dims.len())] };
            let accumulate = trial % 2 == 0;
            let (ar, br, cr) = (rng.random_bool(0.5), rng.random_bool(0.5), rng.random_bool(0.5));
            let (rsa, csa) = strides(m, k, ar);
            let (rsb, csb) = strides(k, n, br);
            let (rsc, csc) = strides(m, n, cr);
            let av: Vec<f32> = (0..m * k).map(|_| rng.random_range(-1.0..1.0)).collect();
            let bv: Vec<f32> = (0..k * n).map(|_| rng.random_range(-1.0..1.0)).collect();
            let c0: Vec<f32> = (0..m * n).map(|_| rng.random_range(-1.0..1.0)).collect();
            let s = Shape { m, k, n, accumulate };
            let (a, b) = (Mat { data: &av, rs: rsa, cs: csa }, Mat { data: &bv, rs: rsb, cs: csb });
            let (mut got, mut want) = (c0.clone(), c0.clone());
            gemm_f32(s, a, b, &mut got, rsc, csc);
            reference(s, a, b, &mut want, rsc, csc);
            assert_eq!(
                got.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                want.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                "{unit}: f32 {m}x{k}x{n} trial {trial}"
            );
            let av: Vec<f64> = av.iter().map(|&v| v as f64 * 1.1).collect();
            let bv: Vec<f64> = bv.iter().map(|&v| v as f64 * 0.9).collect();
            let c0: Vec<f64> = c0.iter().map(|&v| v as f64).collect();
            let (a, b) = (Mat { data: &av, rs: rsa, cs: csa }, Mat { data: &bv, rs: rsb, cs: csb });
            let (mut got, mut want) = (c0.clone(), c0.clone());
            gemm_f64(s, a, b, &mut got, rsc, csc);
            reference(s, a, b, &mut want, rsc, csc);
            assert_eq!(
                got.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                want.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                "{unit}: f64 {m}x{k}x{n} trial {trial}"
            );
        }
    }

    /// `matrixmultiply` 0.3's FMA kernels (any CPU with FMA, the only kind it runs them on) sum
    /// as this module does: the products of the networks trained before it keep their bits.
    /// Its kernels without FMA sum otherwise, so on such a CPU there is nothing to compare.
    #[test]
    fn products_keep_matrixmultiplys_bits_where_it_runs_fma() {
        #[cfg(target_arch = "x86_64")]
        let fma = std::arch::is_x86_feature_detected!("fma") && std::arch::is_x86_feature_detected!("avx2");
        #[cfg(not(target_arch = "x86_64"))]
        let fma = false;
        if !fma {
            eprintln!("no FMA on this CPU: matrixmultiply sums otherwise here, nothing to compare");
            return;
        }
        let mut rng = rand_pcg::Pcg64::seed_from_u64(4);
        // The deep networks' products: forward (C += X W^T), weight gradient (delta^T H, k the
        // batch, past two blocks), input gradient (delta W).
        let shapes = [
            (64, 5, 64),
            (64, 64, 64),
            (64, 64, 2),
            (2, 64, 64),
            (64, 600, 5),
            (5, 600, 64),
            (300, 64, 64),
            (128, 8, 256),
        ];
        for (trial, &(m, k, n)) in shapes.iter().cycle().take(48).enumerate() {
            let accumulate = trial % 2 == 0;
            let (rsa, csa) = strides(m, k, trial % 3 != 0);
            let (rsb, csb) = strides(k, n, trial % 4 < 2);
            let (rsc, csc) = strides(m, n, true);
            let av: Vec<f32> = (0..m * k).map(|_| rng.random_range(-1.0..1.0)).collect();
            let bv: Vec<f32> = (0..k * n).map(|_| rng.random_range(-1.0..1.0)).collect();
            let c0: Vec<f32> = (0..m * n).map(|_| rng.random_range(-1.0..1.0)).collect();
            let (mut got, mut want) = (c0.clone(), c0.clone());
            let s = Shape { m, k, n, accumulate };
            gemm_f32(s, Mat { data: &av, rs: rsa, cs: csa }, Mat { data: &bv, rs: rsb, cs: csb }, &mut got, rsc, csc);
            let beta = if accumulate { 1.0 } else { 0.0 };
            // SAFETY: every element of the m x k, k x n and m x n operands at these strides
            // lies inside its vector; `want` aliases neither input.
            unsafe {
                matrixmultiply::sgemm(
                    m,
                    k,
                    n,
                    1.0,
                    av.as_ptr(),
                    rsa as isize,
                    csa as isize,
                    bv.as_ptr(),
                    rsb as isize,
                    csb as isize,
                    beta,
                    want.as_mut_ptr(),
                    rsc as isize,
                    csc as isize,
                );
            }
            assert!(got.iter().zip(&want).all(|(g, w)| g.to_bits() == w.to_bits()), "sgemm {m}x{k}x{n} trial {trial}");
            let av: Vec<f64> = av.iter().map(|&v| v as f64).collect();
            let bv: Vec<f64> = bv.iter().map(|&v| v as f64 * 0.7).collect();
            let c0: Vec<f64> = c0.iter().map(|&v| v as f64).collect();
            let (mut got, mut want) = (c0.clone(), c0.clone());
            gemm_f64(s, Mat { data: &av, rs: rsa, cs: csa }, Mat { data: &bv, rs: rsb, cs: csb }, &mut got, rsc, csc);
            // SAFETY: as above.
            unsafe {
                matrixmultiply::dgemm(
                    m,
                    k,
                    n,
                    1.0,
                    av.as_ptr(),
                    rsa as isize,
                    csa as isize,
                    bv.as_ptr(),
                    rsb as isize,
                    csb as isize,
                    beta as f64,
                    want.as_mut_ptr(),
                    rsc as isize,
                    csc as isize,
                );
            }
            assert!(got.iter().zip(&want).all(|(g, w)| g.to_bits() == w.to_bits()), "dgemm {m}x{k}x{n} trial {trial}");
        }
    }
}
