//! Batched forward and backward kernels of the training path's 4-H-k ReLU networks (the policy,
//! k = 2, and the value network, k = 1), shared by [`crate::train`] and [`crate::value`].
//!
//! Every number is computed by exactly the operations, in exactly the order, of the
//! one-sample-at-a-time loops they replace, so training results keep their bits:
//! - the forward pass runs [`LANES`] samples side by side; each lane sums its own sample's
//!   outputs over the hidden units in order (vectorised across samples, never across the sum);
//! - the backward pass accumulates over samples in order, vectorised across hidden units: a
//!   block of 8 units keeps all its gradient accumulators in registers over every sample and is
//!   written back in `theta`'s layout at the end.
//!
//! Each kernel runs compiled for the widest x86-64 vector unit the CPU has (AVX-512, AVX2,
//! else the baseline) within `sip_dynamics::isa`'s limit (`SIP_ISA`); Rust never contracts
//! `a * b + c` into a fused multiply-add, so the wider builds change the speed, not the bits
//! (tested against the scalar formulas, and whole training runs under each build).

/// Samples per forward block.
pub(crate) const LANES: usize = 32;

/// Define `fn $name(args)` that runs `$body` compiled for the widest x86-64 vector unit the
/// CPU has within `sip_dynamics::isa`'s limit (the body is compiled three times: AVX-512, AVX2
/// and the baseline).
macro_rules! widest {
    ($(#[$m:meta])* $vis:vis fn $name:ident($($a:ident: $t:ty),* $(,)?) $body:block) => {
        $(#[$m])*
        #[allow(clippy::too_many_arguments)]
        $vis fn $name($($a: $t),*) {
            #[cfg(target_arch = "x86_64")]
            #[allow(clippy::too_many_arguments)]
            #[target_feature(enable = "avx512f,avx512dq,avx512vl,avx512bw,avx512cd,avx2,avx,fma,bmi1,bmi2,lzcnt,popcnt")]
            unsafe fn avx512($($a: $t),*) $body
            #[cfg(target_arch = "x86_64")]
            #[allow(clippy::too_many_arguments)]
            #[target_feature(enable = "avx2,avx,fma,bmi1,bmi2,lzcnt,popcnt")]
            unsafe fn avx2($($a: $t),*) $body
            #[allow(clippy::too_many_arguments)]
            #[inline(always)]
            fn base($($a: $t),*) $body
            #[cfg(target_arch = "x86_64")]
            match sip_dynamics::isa::active() {
                // SAFETY: `active` is never wider than `Isa::detected`, which checks every
                // feature the build is compiled for.
                sip_dynamics::isa::Isa::Avx512 => return unsafe { avx512($($a),*) },
                // SAFETY: as above.
                sip_dynamics::isa::Isa::Avx2 => return unsafe { avx2($($a),*) },
                sip_dynamics::isa::Isa::Scalar => {}
            }
            base($($a),*)
        }
    };
}

widest! {
    /// [`Layer::forward`] of the policy (two outputs, sums from 0).
    pub(crate) fn forward2(layer: Layer<'_>, s: &[[f64; 4]], w2: [&[f64]; 2], out: &mut [[f64; 2]]) {
        layer.forward(s, w2, [0.0; 2], out)
    }
}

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
    /// [`crate::train::Adam::step`]); the square root and the divisions are exactly rounded at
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

widest! {
    /// [`Layer::forward`] of the value network (one output, sums from `b2`).
    pub(crate) fn forward1(layer: Layer<'_>, s: &[[f64; 4]], w2: &[f64], b2: f64, out: &mut [[f64; 1]]) {
        layer.forward(s, [w2], [b2], out)
    }
}

widest! {
    /// [`backward`] of the policy.
    pub(crate) fn backward2(
        layer: Layer<'_>,
        s: &[[f64; 4]],
        d_out: &[[f64; 2]],
        w2: [&[f64]; 2],
        gw1: &mut [f64],
        gb1: &mut [f64],
        gw2: [&mut [f64]; 2],
        gb2: &mut [f64; 2],
    ) {
        backward(layer, s, d_out, w2, gw1, gb1, gw2, gb2)
    }
}

widest! {
    /// [`backward`] of the value network.
    pub(crate) fn backward1(
        layer: Layer<'_>,
        s: &[[f64; 4]],
        d_out: &[[f64; 1]],
        w2: &[f64],
        gw1: &mut [f64],
        gb1: &mut [f64],
        gw2: &mut [f64],
        gb2: &mut [f64; 1],
    ) {
        backward(layer, s, d_out, [w2], gw1, gb1, [gw2], gb2)
    }
}

/// One hidden layer's parameters: `W1` (H x 4, row-major) and `b1`.
#[derive(Clone, Copy)]
pub(crate) struct Layer<'a> {
    pub w1: &'a [f64],
    pub b1: &'a [f64],
}

impl Layer<'_> {
    fn hidden(&self) -> usize {
        self.b1.len()
    }

    /// For each of `n` samples and output `k` the sum `start_k + sum_j w2[k][j] relu(z_j)` in
    /// order of `j`, with the pre-activations `z_j = b1_j + W1_j . s` (summed left to right),
    /// written to `out[t][k]`.
    #[inline(always)]
    fn forward<const K: usize>(&self, s: &[[f64; 4]], w2: [&[f64]; K], start: [f64; K], out: &mut [[f64; K]]) {
        let h = self.hidden();
        let (w1, b1) = (&self.w1[..4 * h], &self.b1[..h]);
        let w2: [&[f64]; K] = core::array::from_fn(|k| &w2[k][..h]);
        let n = s.len();
        let out = &mut out[..n];
        let mut t0 = 0;
        while t0 + LANES <= n {
            let mut x = [[0.0; LANES]; 4];
            for (l, s) in s[t0..t0 + LANES].iter().enumerate() {
                for i in 0..4 {
                    x[i][l] = s[i];
                }
            }
            let mut acc = [[0.0; LANES]; K];
            for (k, a) in acc.iter_mut().enumerate() {
                *a = [start[k]; LANES];
            }
            for j in 0..h {
                let w = &w1[4 * j..4 * j + 4];
                let mut zj = [0.0; LANES];
                for l in 0..LANES {
                    zj[l] = b1[j] + w[0] * x[0][l] + w[1] * x[1][l] + w[2] * x[2][l] + w[3] * x[3][l];
                }
                for (k, a) in acc.iter_mut().enumerate() {
                    let wk = w2[k][j];
                    for l in 0..LANES {
                        let r = if zj[l] > 0.0 { zj[l] } else { 0.0 };
                        a[l] += wk * r;
                    }
                }
            }
            for l in 0..LANES {
                out[t0 + l] = core::array::from_fn(|k| acc[k][l]);
            }
            t0 += LANES;
        }
        for (t, s) in s.iter().enumerate().skip(t0) {
            let mut acc = start;
            for j in 0..h {
                let w = &w1[4 * j..4 * j + 4];
                let zj = b1[j] + w[0] * s[0] + w[1] * s[1] + w[2] * s[2] + w[3] * s[3];
                let r = if zj > 0.0 { zj } else { 0.0 };
                for k in 0..K {
                    acc[k] += w2[k][j] * r;
                }
            }
            out[t] = acc;
        }
    }
}

/// Hidden units per backward block (their accumulators stay in registers over all samples).
const UNITS: usize = 16;

/// The backward pass of a 4-H-k ReLU network over `n` samples: from `d_out[t]` (`dL/dO` of
/// sample `t`) and the inputs `s` (the pre-activations recomputed, by the forward pass's
/// formula, rather than stored), accumulate in order
/// of `t` the gradients of `W1` (into `gw1`, row-major), `b1`, `W2` (row `k` into `gw2[k]`) and
/// `b2` (`gb2`), each from 0.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn backward<const K: usize>(
    layer: Layer<'_>,
    s: &[[f64; 4]],
    d_out: &[[f64; K]],
    w2: [&[f64]; K],
    gw1: &mut [f64],
    gb1: &mut [f64],
    mut gw2: [&mut [f64]; K],
    gb2: &mut [f64; K],
) {
    let h = gb1.len();
    let n = s.len();
    let (d_out, gw1) = (&d_out[..n], &mut gw1[..4 * h]);
    *gb2 = [0.0; K];
    for d in d_out {
        for k in 0..K {
            gb2[k] += d[k];
        }
    }
    // One block of hidden units `j0..j0 + B`, accumulated over every sample in order.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn block<const K: usize, const B: usize>(
        j0: usize,
        layer: Layer<'_>,
        s: &[[f64; 4]],
        d_out: &[[f64; K]],
        w2: &[&[f64]; K],
        gw1: &mut [f64],
        gb1: &mut [f64],
        gw2: &mut [&mut [f64]; K],
    ) {
        let w: [[f64; B]; K] = core::array::from_fn(|k| core::array::from_fn(|l| w2[k][j0 + l]));
        let c: [[f64; B]; 4] = core::array::from_fn(|i| core::array::from_fn(|l| layer.w1[4 * (j0 + l) + i]));
        let b1: [f64; B] = core::array::from_fn(|l| layer.b1[j0 + l]);
        let (mut b, mut g) = ([0.0; B], [[0.0; B]; 4]);
        let mut v = [[0.0; B]; K];
        for (d, x) in d_out.iter().zip(s) {
            let mut zt = [0.0; B];
            for l in 0..B {
                zt[l] = b1[l] + c[0][l] * x[0] + c[1][l] * x[1] + c[2][l] * x[2] + c[3][l] * x[3];
            }
            let (mut a, mut dz) = ([0.0; B], [0.0; B]);
            for l in 0..B {
                let active = zt[l] > 0.0;
                a[l] = if active { zt[l] } else { 0.0 };
                // dZ1 = (dO W2) .* relu'(Z1); relu'(0) taken as 0.
                let mut sum = d[0] * w[0][l];
                for k in 1..K {
                    sum += d[k] * w[k][l];
                }
                dz[l] = if active { sum } else { 0.0 };
            }
            for k in 0..K {
                for l in 0..B {
                    v[k][l] += d[k] * a[l];
                }
            }
            for l in 0..B {
                b[l] += dz[l];
            }
            for i in 0..4 {
                for l in 0..B {
                    g[i][l] += dz[l] * x[i];
                }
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
        block::<K, UNITS>(j0, layer, s, d_out, &w2, gw1, gb1, &mut gw2);
        j0 += UNITS;
    }
    while j0 < h {
        block::<K, 1>(j0, layer, s, d_out, &w2, gw1, gb1, &mut gw2);
        j0 += 1;
    }
}
