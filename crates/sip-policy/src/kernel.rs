//! Batched forward and backward kernels of the training path's 4-H-k ReLU networks (the policy,
//! k = 2, and the value network, k = 1), in f64 (`f64k`) and f32 (`f32k`): one generic body,
//! compiled for each. Also Adam's update and the deep networks' element-wise backward work, each
//! through [`widest`](crate::dispatch::widest), the dispatch every vectorised kernel of the
//! crate runs through.
//!
//! Every number is computed by exactly the operations, in exactly the order, of the
//! one-sample-at-a-time loops they replace, so training results keep their bits:
//! - the forward pass runs [`LANES`] samples side by side (then 16, then 8, for a rollout's
//!   few environments); each lane sums its own sample's outputs over the hidden units in order
//!   (vectorised across samples, never across the sum);
//! - the backward pass accumulates over samples in order, vectorised across hidden units: a
//!   block of 16 units keeps all its gradient accumulators in registers over every sample and
//!   is written back in `theta`'s layout at the end (on AVX2, in two passes over each chunk of
//!   samples, so that they fit its sixteen registers).
//!
//! Each kernel runs compiled for the widest x86-64 vector unit the CPU has (AVX-512, AVX2,
//! else the baseline) within `sip_dynamics::isa`'s limit (`SIP_ISA`); Rust never contracts
//! `a * b + c` into a fused multiply-add, so the wider builds change the speed, not the bits
//! (tested against the scalar formulas, and whole training runs under each build).

use crate::dispatch::widest;
use crate::net::Activation;
use core::ops::{Add, AddAssign, Mul};

/// Samples per forward block.
pub(crate) const LANES: usize = 32;

/// Adam's decays, bias corrections, step size and epsilon for one step.
#[derive(Clone, Copy)]
pub struct AdamStep {
    pub(crate) beta1: f64,
    pub(crate) beta2: f64,
    pub(crate) bc1: f64,
    pub(crate) bc2: f64,
    pub(crate) lr: f64,
    pub(crate) eps: f64,
}

widest! {
    /// Adam's update of every parameter, element by element (the formula of
    /// [`crate::optim::Adam::step`]); the square root and the divisions are exactly rounded at
    /// every vector width, so the bits do not depend on the build.
    pub(crate) fn adam_update(theta: &mut [f64], grad: &[f64], m: &mut [f64], v: &mut [f64], a: AdamStep) {
        for (((t, g), m), v) in theta.iter_mut().zip(grad).zip(m.iter_mut()).zip(v.iter_mut()) {
            let g = *g;
            *m = a.beta1 * *m + (1.0 - a.beta1) * g;
            *v = a.beta2 * *v + (1.0 - a.beta2) * g * g;
            let mhat = *m / a.bc1;
            let vhat = *v / a.bc2;
            *t -= a.lr * mhat / (vhat.sqrt() + a.eps);
        }
    }
}

widest! {
    /// [`adam_update`] in f32 (the step's constants rounded to f32).
    pub(crate) fn adam_update_f32(theta: &mut [f32], grad: &[f32], m: &mut [f32], v: &mut [f32], a: AdamStep) {
        let (b1, b2, bc1, bc2, lr, eps) =
            (a.beta1 as f32, a.beta2 as f32, a.bc1 as f32, a.bc2 as f32, a.lr as f32, a.eps as f32);
        for (((t, g), m), v) in theta.iter_mut().zip(grad).zip(m.iter_mut()).zip(v.iter_mut()) {
            let g = *g;
            *m = b1 * *m + (1.0 - b1) * g;
            *v = b2 * *v + (1.0 - b2) * g * g;
            let mhat = *m / bc1;
            let vhat = *v / bc2;
            *t -= lr * mhat / (vhat.sqrt() + eps);
        }
    }
}

/// The backward pass's element-wise work at one layer, in this type: `d *= slope(act, y)`
/// element by element (`y` the layer's outputs; ReLU's slope 1 or 0, tanh's `1 - y^2`, as
/// `mlp`'s formulas), then `g[j]` the sum over the rows of `d` (`o` columns) of column `j`,
/// from 0, row after row (the bias gradient).
macro_rules! backprop_kernels {
    ($name:ident, $t:ty) => {
        crate::dispatch::widest! {
            pub(crate) fn $name(act: Activation, d: &mut [$t], y: &[$t], g: &mut [$t], o: usize) {
                match act {
                    Activation::Relu => {
                        for (d, y) in d.iter_mut().zip(y) {
                            *d *= if *y > 0.0 { 1.0 } else { 0.0 };
                        }
                    }
                    Activation::Tanh => {
                        for (d, y) in d.iter_mut().zip(y) {
                            *d *= 1.0 - *y * *y;
                        }
                    }
                    Activation::Identity => {}
                }
                let g = &mut g[..o];
                g.fill(0.0);
                for row in d.chunks_exact(o) {
                    for (g, d) in g.iter_mut().zip(row) {
                        *g += *d;
                    }
                }
            }
        }
    };
}

backprop_kernels!(backprop_f64, f64);
backprop_kernels!(backprop_f32, f32);

/// The element type of the shallow kernels: `f64` or `f32` (the same formulas; f32 fills
/// twice the lanes of a vector).
pub(crate) trait Num: Copy + Add<Output = Self> + Mul<Output = Self> + AddAssign + PartialOrd {
    const ZERO: Self;
}

impl Num for f64 {
    const ZERO: f64 = 0.0;
}

impl Num for f32 {
    const ZERO: f32 = 0.0;
}

/// The shallow kernels of one element type, as a module: `forward2` and `backward2` (the
/// policy, two outputs), `forward1` and `backward1` (the value network, one output), and
/// `forward` and `backward` over a network's flat parameters (what `Mlp` calls; `false` for an
/// output count they do not take).
macro_rules! shallow_kernels {
    ($module:ident, $t:ty) => {
        pub(crate) mod $module {
            use super::{Layer, backward};

            pub(crate) fn forward(w1: &[$t], b1: &[$t], w2: &[$t], k: usize, x: &[$t], out: &mut [$t]) -> bool {
                let h = b1.len();
                let layer = Layer { w1, b1 };
                let (s, _) = x.as_chunks::<4>();
                match k {
                    2 => forward2(layer, s, [&w2[..h], &w2[h..2 * h]], out.as_chunks_mut::<2>().0),
                    1 => forward1(layer, s, &w2[..h], 0.0, out.as_chunks_mut::<1>().0),
                    _ => return false,
                }
                true
            }

            pub(crate) fn backward_flat(
                w1: &[$t],
                b1: &[$t],
                w2: &[$t],
                k: usize,
                x: &[$t],
                d: &[$t],
                grad: &mut [$t],
            ) -> bool {
                let h = b1.len();
                let layer = Layer { w1, b1 };
                let (s, _) = x.as_chunks::<4>();
                let (gw1, rest) = grad.split_at_mut(4 * h);
                let (gb1, rest) = rest.split_at_mut(h);
                let (gw2, gb2) = rest.split_at_mut(k * h);
                match k {
                    2 => {
                        let (a, b) = gw2.split_at_mut(h);
                        let mut g = [0.0; 2];
                        backward2(layer, s, d.as_chunks::<2>().0, [&w2[..h], &w2[h..2 * h]], gw1, gb1, [a, b], &mut g);
                        gb2[..2].copy_from_slice(&g);
                    }
                    1 => {
                        let mut g = [0.0; 1];
                        backward1(layer, s, d.as_chunks::<1>().0, &w2[..h], gw1, gb1, gw2, &mut g);
                        gb2[0] = g[0];
                    }
                    _ => return false,
                }
                true
            }

            crate::dispatch::widest! {
                /// [`Layer::forward`] of the policy (two outputs, sums from 0).
                pub(crate) fn forward2(layer: Layer<'_, $t>, s: &[[$t; 4]], w2: [&[$t]; 2], out: &mut [[$t; 2]]) {
                    layer.forward(s, w2, [0.0; 2], out)
                }
            }

            crate::dispatch::widest! {
                /// [`Layer::forward`] of the value network (one output, sums from `b2`).
                pub(crate) fn forward1(layer: Layer<'_, $t>, s: &[[$t; 4]], w2: &[$t], b2: $t, out: &mut [[$t; 1]]) {
                    layer.forward(s, [w2], [b2], out)
                }
            }

            crate::dispatch::widest! {
                /// [`backward`] of the policy.
                pub(crate) fn backward2(
                    layer: Layer<'_, $t>,
                    s: &[[$t; 4]],
                    d_out: &[[$t; 2]],
                    w2: [&[$t]; 2],
                    gw1: &mut [$t],
                    gb1: &mut [$t],
                    gw2: [&mut [$t]; 2],
                    gb2: &mut [$t; 2],
                ) {
                    backward::<_, 2, { VECTOR_BYTES == 32 }>(layer, s, d_out, w2, gw1, gb1, gw2, gb2)
                }
            }

            crate::dispatch::widest! {
                /// [`backward`] of the value network.
                pub(crate) fn backward1(
                    layer: Layer<'_, $t>,
                    s: &[[$t; 4]],
                    d_out: &[[$t; 1]],
                    w2: &[$t],
                    gw1: &mut [$t],
                    gb1: &mut [$t],
                    gw2: &mut [$t],
                    gb2: &mut [$t; 1],
                ) {
                    backward::<_, 1, { VECTOR_BYTES == 32 }>(layer, s, d_out, [w2], gw1, gb1, [gw2], gb2)
                }
            }
        }
    };
}

shallow_kernels!(f64k, f64);
shallow_kernels!(f32k, f32);

/// One hidden layer's parameters: `W1` (H x 4, row-major) and `b1`.
#[derive(Clone, Copy)]
pub(crate) struct Layer<'a, T> {
    pub w1: &'a [T],
    pub b1: &'a [T],
}

impl<T: Num> Layer<'_, T> {
    fn hidden(&self) -> usize {
        self.b1.len()
    }

    /// For each of `n` samples and output `k` the sum `start_k + sum_j w2[k][j] relu(z_j)` in
    /// order of `j`, with the pre-activations `z_j = b1_j + W1_j . s` (summed left to right),
    /// written to `out[t][k]`: in blocks of [`LANES`] samples, then one of 16 and one of 8 (a
    /// rollout's batch of a few environments), the rest one by one.
    #[inline(always)]
    fn forward<const K: usize>(&self, s: &[[T; 4]], w2: [&[T]; K], start: [T; K], out: &mut [[T; K]]) {
        let h = self.hidden();
        let (w1, b1) = (&self.w1[..4 * h], &self.b1[..h]);
        let w2: [&[T]; K] = core::array::from_fn(|k| &w2[k][..h]);
        let n = s.len();
        let out = &mut out[..n];
        let t0 = self.blocks::<K, LANES>(0, s, w2, start, out);
        let t0 = self.blocks::<K, 16>(t0, s, w2, start, out);
        let t0 = self.blocks::<K, 8>(t0, s, w2, start, out);
        for (t, s) in s.iter().enumerate().skip(t0) {
            let mut acc = start;
            for j in 0..h {
                let w = &w1[4 * j..4 * j + 4];
                let zj = b1[j] + w[0] * s[0] + w[1] * s[1] + w[2] * s[2] + w[3] * s[3];
                let r = if zj > T::ZERO { zj } else { T::ZERO };
                for k in 0..K {
                    acc[k] += w2[k][j] * r;
                }
            }
            out[t] = acc;
        }
    }

    /// [`Layer::forward`] of the samples from `t0` on in blocks of `L` (each lane one sample,
    /// by the one-sample formula); the first sample left.
    #[inline(always)]
    fn blocks<const K: usize, const L: usize>(
        &self,
        mut t0: usize,
        s: &[[T; 4]],
        w2: [&[T]; K],
        start: [T; K],
        out: &mut [[T; K]],
    ) -> usize {
        let h = self.hidden();
        let (w1, b1) = (&self.w1[..4 * h], &self.b1[..h]);
        let n = s.len().min(out.len());
        while t0 + L <= n {
            let mut x = [[T::ZERO; L]; 4];
            for (l, s) in s[t0..t0 + L].iter().enumerate() {
                for i in 0..4 {
                    x[i][l] = s[i];
                }
            }
            let mut acc = [[T::ZERO; L]; K];
            for (k, a) in acc.iter_mut().enumerate() {
                *a = [start[k]; L];
            }
            for j in 0..h {
                let w = &w1[4 * j..4 * j + 4];
                let mut zj = [T::ZERO; L];
                for l in 0..L {
                    zj[l] = b1[j] + w[0] * x[0][l] + w[1] * x[1][l] + w[2] * x[2][l] + w[3] * x[3][l];
                }
                for (k, a) in acc.iter_mut().enumerate() {
                    let wk = w2[k][j];
                    for l in 0..L {
                        let r = if zj[l] > T::ZERO { zj[l] } else { T::ZERO };
                        a[l] += wk * r;
                    }
                }
            }
            for l in 0..L {
                out[t0 + l] = core::array::from_fn(|k| acc[k][l]);
            }
            t0 += L;
        }
        t0
    }
}

/// Hidden units per backward block (their accumulators stay in registers over all samples).
/// 8 units (one AVX2 register of f32) and 32 (two AVX-512 registers) measured slower.
const UNITS: usize = 16;

/// Samples per chunk of a backward block's two passes (their `dZ1` kept on the stack).
const CHUNK: usize = 64;

/// The backward pass of a 4-H-k ReLU network over `n` samples: from `d_out[t]` (`dL/dO` of
/// sample `t`) and the inputs `s` (the pre-activations recomputed, by the forward pass's
/// formula, rather than stored), accumulate in order of `t` the gradients of `W1` (into `gw1`,
/// row-major), `b1`, `W2` (row `k` into `gw2[k]`) and `b2` (`gb2`), each from 0. `SPLIT` (the
/// AVX2 build) takes each block of units in two passes over the samples, with the same sums:
/// in one pass AVX2's sixteen registers spilled the accumulators (nominal PPO 1.1x slower), and
/// two passes measured 1.06x slower on AVX-512's thirty-two.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn backward<T: Num, const K: usize, const SPLIT: bool>(
    layer: Layer<'_, T>,
    s: &[[T; 4]],
    d_out: &[[T; K]],
    w2: [&[T]; K],
    gw1: &mut [T],
    gb1: &mut [T],
    mut gw2: [&mut [T]; K],
    gb2: &mut [T; K],
) {
    let h = gb1.len();
    let n = s.len();
    let (d_out, gw1) = (&d_out[..n], &mut gw1[..4 * h]);
    *gb2 = [T::ZERO; K];
    for d in d_out {
        for k in 0..K {
            gb2[k] += d[k];
        }
    }
    // `g[i] += dz x_i`, lane by lane: one sample's terms of `W1`'s gradient.
    #[inline(always)]
    fn w1_grad<T: Num, const B: usize>(g: &mut [[T; B]; 4], dz: &[T; B], x: &[T; 4]) {
        for i in 0..4 {
            for l in 0..B {
                g[i][l] += dz[l] * x[i];
            }
        }
    }
    // One sample's `dZ1` at the units of `c` (`W1`'s columns), `b1` and `w` (`W2`'s), its terms
    // of `W2`'s and `b1`'s gradients added to `v` and `b`.
    #[inline(always)]
    fn unit_terms<T: Num, const K: usize, const B: usize>(
        d: &[T; K],
        x: &[T; 4],
        c: &[[T; B]; 4],
        b1: &[T; B],
        w: &[[T; B]; K],
        v: &mut [[T; B]; K],
        b: &mut [T; B],
    ) -> [T; B] {
        let mut zt = [T::ZERO; B];
        for l in 0..B {
            zt[l] = b1[l] + c[0][l] * x[0] + c[1][l] * x[1] + c[2][l] * x[2] + c[3][l] * x[3];
        }
        let (mut a, mut dz) = ([T::ZERO; B], [T::ZERO; B]);
        for l in 0..B {
            let active = zt[l] > T::ZERO;
            a[l] = if active { zt[l] } else { T::ZERO };
            // dZ1 = (dO W2) .* relu'(Z1); relu'(0) taken as 0.
            let mut sum = d[0] * w[0][l];
            for k in 1..K {
                sum += d[k] * w[k][l];
            }
            dz[l] = if active { sum } else { T::ZERO };
        }
        for k in 0..K {
            for l in 0..B {
                v[k][l] += d[k] * a[l];
            }
        }
        for l in 0..B {
            b[l] += dz[l];
        }
        dz
    }
    // One block of hidden units `j0..j0 + B`, accumulated over every sample in order.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn block<T: Num, const K: usize, const B: usize, const SPLIT: bool>(
        j0: usize,
        layer: Layer<'_, T>,
        s: &[[T; 4]],
        d_out: &[[T; K]],
        w2: &[&[T]; K],
        gw1: &mut [T],
        gb1: &mut [T],
        gw2: &mut [&mut [T]; K],
    ) {
        let w: [[T; B]; K] = core::array::from_fn(|k| core::array::from_fn(|l| w2[k][j0 + l]));
        let c: [[T; B]; 4] = core::array::from_fn(|i| core::array::from_fn(|l| layer.w1[4 * (j0 + l) + i]));
        let b1: [T; B] = core::array::from_fn(|l| layer.b1[j0 + l]);
        let (mut b, mut g) = ([T::ZERO; B], [[T::ZERO; B]; 4]);
        let mut v = [[T::ZERO; B]; K];
        // With `SPLIT`, two passes over each chunk of samples, so that fewer accumulators are
        // live at once: the first computes `dZ1` (kept for the chunk) and accumulates `W2`'s
        // and `b1`'s gradients, the second `W1`'s. Either way every sum keeps its order.
        if SPLIT {
            let mut dzs = [[T::ZERO; B]; CHUNK];
            for (d_out, s) in d_out.chunks(CHUNK).zip(s.chunks(CHUNK)) {
                for ((d, x), dz) in d_out.iter().zip(s).zip(dzs.iter_mut()) {
                    *dz = unit_terms(d, x, &c, &b1, &w, &mut v, &mut b);
                }
                for (x, dz) in s.iter().zip(&dzs) {
                    w1_grad(&mut g, dz, x);
                }
            }
        } else {
            for (d, x) in d_out.iter().zip(s) {
                let dz = unit_terms(d, x, &c, &b1, &w, &mut v, &mut b);
                w1_grad(&mut g, &dz, x);
            }
        }
        for l in 0..B {
            gb1[j0 + l] = b[l];
            for k in 0..K {
                gw2[k][j0 + l] = v[k][l];
            }
            for i in 0..4 {
                gw1[4 * (j0 + l) + i] = g[i][l];
            }
        }
    }
    let mut j0 = 0;
    while j0 + UNITS <= h {
        block::<T, K, UNITS, SPLIT>(j0, layer, s, d_out, &w2, gw1, gb1, &mut gw2);
        j0 += UNITS;
    }
    while j0 < h {
        block::<T, K, 1, SPLIT>(j0, layer, s, d_out, &w2, gw1, gb1, &mut gw2);
        j0 += 1;
    }
}
