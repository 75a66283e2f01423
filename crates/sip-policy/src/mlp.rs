//! The training path (feature `train`): a dense network of any depth in f32 or f64, trained
//! by batched forward and backward passes. The one training network of every algorithm and
//! task: the policy's ([`crate::gaussian::GaussianPolicy`] puts the Gaussian head and the input
//! layout on it) and a value network's.
//!
//! ```text
//! h_0 = x                        (n x widths[0], the features already scaled)
//! h_l = act_l(h_{l-1} W_l^T + b_l)   W_l: widths[l] x widths[l-1], row-major
//! ```
//! Layout of `theta`: layer after layer, `W_l` then `b_l` (the order of [`Mlp::to_dense`] and of
//! the weight file's `layers`).
//!
//! The network is generic over its [`Scalar`]: `f64` or `f32` (twice the vector width, and the
//! weights it saves are exactly those the f32 inference runs).
//!
//! ## Kernels and the order of the sums
//! * The shallow networks `4-H-k` (one ReLU hidden layer, `k` = 1 or 2 outputs), in f64 and in
//!   f32, run on dedicated register-blocked kernels (`kernel`), many samples side by side: a hidden unit's
//!   pre-activation is summed from its bias, input after input; an output from 0, unit after
//!   unit, with its bias added last; gradients accumulate sample after sample. These are the
//!   sums of the paper's network as sip trained it from the start, so its results keep their
//!   bits.
//! * Every other network runs its products on `gemm`'s register-tiled kernels: each element a
//!   chain of fused multiply-adds in order of `k`, in blocks of 256 (`matrixmultiply`'s FMA
//!   sums, which computed them before, so on a CPU with FMA the results keep their bits; now
//!   the same on every CPU and build).
//! * One sample at a time ([`Mlp::forward_one`], the rollouts of VPG and ARS) sums as the
//!   shallow kernels do, at any depth: hidden units from the bias, the outputs from 0 with the
//!   bias last.
//!
//! The backward pass is the exact gradient (checked against central finite differences in the
//! tests).

use crate::file::Dense;
use crate::gemm::{Mat, Shape};
use crate::kernel::{AdamStep, adam_update, adam_update_f32};
use crate::net::{Activation, InputLayout, MAX_LAYERS, MAX_WIDTH};
use crate::{Error, InitScheme};
use core::fmt::Debug;
use core::ops::{Add, AddAssign, Mul, MulAssign, Sub};
use rand::Rng;

/// The kernels behind [`Scalar`], not part of its public face (the trait cannot be named
/// outside the crate, so [`Scalar`] cannot be implemented there).
pub(crate) mod sealed {
    use crate::gemm::{Mat, Shape};
    use crate::kernel::AdamStep;
    use crate::net::Activation;

    /// Implemented by `f32` and `f64` only.
    pub trait Sealed: Sized {
        /// `C = A B` or `C = C + A B` by this type's kernel (`crate::gemm`); every element of
        /// the operands lies inside its slice (checked by the caller).
        fn gemm(s: Shape, a: Mat<'_, Self>, b: Mat<'_, Self>, c: &mut [Self], rsc: usize, csc: usize);
        /// Adam's element-wise update in this type ([`crate::optim::Adam::step`]).
        fn adam(theta: &mut [Self], grad: &[Self], m: &mut [Self], v: &mut [Self], step: AdamStep);
        /// The backward pass's element-wise work at a layer of `o` units: `d` through the
        /// activation's slope at the outputs `y`, and the bias gradient into `g` (`kernel`).
        fn backprop(act: Activation, d: &mut [Self], y: &[Self], g: &mut [Self], o: usize);
        /// The shallow kernels' forward pass (`x`: `n` rows of 4, `out`: `n` rows of `k`, sums
        /// from 0 without the output bias); `false` where this type has none (then gemm runs).
        fn shallow_forward(
            _w1: &[Self],
            _b1: &[Self],
            _w2: &[Self],
            _k: usize,
            _x: &[Self],
            _out: &mut [Self],
        ) -> bool {
            false
        }
        /// The shallow kernels' backward pass into `grad` (the layout of `theta`).
        fn shallow_backward(
            _w1: &[Self],
            _b1: &[Self],
            _w2: &[Self],
            _k: usize,
            _x: &[Self],
            _d: &[Self],
            _grad: &mut [Self],
        ) -> bool {
            false
        }
    }
}

/// The floating-point type a network trains in: `f32` or `f64`.
pub trait Scalar:
    sealed::Sealed
    + Copy
    + Default
    + PartialOrd
    + Debug
    + Send
    + Sync
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + AddAssign
    + MulAssign
    + 'static
{
    /// 0.
    const ZERO: Self;
    /// 1.
    const ONE: Self;
    /// The nearest value of this type.
    fn from_f64(v: f64) -> Self;
    /// As f64 (exact).
    fn to_f64(self) -> f64;
    /// `tanh`.
    fn tanh(self) -> Self;
    /// Neither NaN nor infinite.
    fn is_finite(self) -> bool;
}

/// Every element finite: [`Scalar::is_finite`] over the slice without an early exit, so the
/// check runs on whole vectors (a gradient's or a batch's every element is read anyway).
pub(crate) fn all_finite<T: Scalar>(v: &[T]) -> bool {
    !v.iter().fold(false, |bad, x| bad | !x.is_finite())
}

/// `Scalar` and its kernels for one type: `$gemm` is its dense product, `$tanh` libm's,
/// `$adam` the Adam kernel of that type, `$shallow` its module of shallow kernels in `kernel`.
macro_rules! scalar {
    ($t:ty, $gemm:path, $tanh:path, $adam:path, $backprop:path, $shallow:ident) => {
        scalar!($t, $gemm, $tanh, $adam, $backprop;
            fn shallow_forward(w1: &[Self], b1: &[Self], w2: &[Self], k: usize, x: &[Self], out: &mut [Self]) -> bool {
                crate::kernel::$shallow::forward(w1, b1, w2, k, x, out)
            }
            fn shallow_backward(
                w1: &[Self], b1: &[Self], w2: &[Self], k: usize, x: &[Self], d: &[Self], grad: &mut [Self],
            ) -> bool {
                crate::kernel::$shallow::backward_flat(w1, b1, w2, k, x, d, grad)
            }
        );
    };
    ($t:ty, $gemm:path, $tanh:path, $adam:path, $backprop:path $(; $($extra:item)*)?) => {
        impl Scalar for $t {
            const ZERO: Self = 0.0;
            const ONE: Self = 1.0;
            fn from_f64(v: f64) -> Self {
                v as $t
            }
            fn to_f64(self) -> f64 {
                self as f64
            }
            fn tanh(self) -> Self {
                $tanh(self)
            }
            fn is_finite(self) -> bool {
                <$t>::is_finite(self)
            }
        }

        impl sealed::Sealed for $t {
            fn gemm(s: Shape, a: Mat<'_, Self>, b: Mat<'_, Self>, c: &mut [Self], rsc: usize, csc: usize) {
                $gemm(s, a, b, c, rsc, csc)
            }
            fn adam(theta: &mut [Self], grad: &[Self], m: &mut [Self], v: &mut [Self], step: AdamStep) {
                $adam(theta, grad, m, v, step)
            }
            fn backprop(act: Activation, d: &mut [Self], y: &[Self], g: &mut [Self], o: usize) {
                $backprop(act, d, y, g, o)
            }
            $($($extra)*)?
        }
    };
}

scalar!(f64, crate::gemm::gemm_f64, libm::tanh, adam_update, crate::kernel::backprop_f64, f64k);
scalar!(f32, crate::gemm::gemm_f32, libm::tanhf, adam_update_f32, crate::kernel::backprop_f32, f32k);

/// A dense network in `T` (f64 by default) with its parameters in one flat vector.
#[derive(Debug, Clone, PartialEq)]
pub struct Mlp<T: Scalar = f64> {
    widths: Vec<usize>,
    activations: Vec<Activation>,
    /// Every parameter, in the layout of the module docs.
    pub theta: Vec<T>,
}

/// Reusable buffers of the forward and backward passes (no allocation once grown).
#[derive(Debug, Clone)]
pub struct MlpWorkspace<T: Scalar = f64> {
    // Each layer's input and the last layer's output: acts[l] is h_l (n x widths[l]).
    acts: Vec<Vec<T>>,
    delta: Vec<T>,
    prev: Vec<T>,
    d_out: Vec<T>,
    // The Gaussian head's per-sample columns (f64 whatever `T`).
    head: Vec<f64>,
    n: usize,
}

impl<T: Scalar> MlpWorkspace<T> {
    /// The buffer of `dL/d(outputs)` the losses build.
    pub(crate) fn d_out(&mut self) -> &mut Vec<T> {
        &mut self.d_out
    }

    /// The buffer of the Gaussian head's columns.
    pub(crate) fn head(&mut self) -> &mut Vec<f64> {
        &mut self.head
    }
}

impl<T: Scalar> Default for MlpWorkspace<T> {
    fn default() -> Self {
        Self { acts: Vec::new(), delta: Vec::new(), prev: Vec::new(), d_out: Vec::new(), head: Vec::new(), n: 0 }
    }
}

#[inline]
fn activate<T: Scalar>(a: Activation, v: T) -> T {
    match a {
        Activation::Relu => {
            if v > T::ZERO {
                v
            } else {
                T::ZERO
            }
        }
        Activation::Tanh => v.tanh(),
        Activation::Identity => v,
    }
}

/// `C (m x n) = A (m x k) B (k x n)`, or `C + A B` with `accumulate`, each operand given by
/// its row and column strides (the kernel checks that every operand holds its shape).
#[allow(clippy::too_many_arguments)]
fn gemm<T: Scalar>(
    (m, k, n): (usize, usize, usize),
    a: &[T],
    (rsa, csa): (usize, usize),
    b: &[T],
    (rsb, csb): (usize, usize),
    accumulate: bool,
    c: &mut [T],
    (rsc, csc): (usize, usize),
) {
    let (a, b) = (Mat { data: a, rs: rsa, cs: csa }, Mat { data: b, rs: rsb, cs: csb });
    T::gemm(Shape { m, k, n, accumulate }, a, b, c, rsc, csc);
}

impl<T: Scalar> Mlp<T> {
    /// A network from its parts: `widths` (inputs first), one activation per layer and
    /// `theta` in the module's layout. `HiddenSizeMismatch` unless the shapes agree (at most
    /// [`MAX_LAYERS`] layers of at most [`MAX_WIDTH`] units), `InvalidWeights` unless every
    /// parameter is finite.
    pub fn new(widths: Vec<usize>, activations: Vec<Activation>, theta: Vec<T>) -> Result<Self, Error> {
        let layers = widths.len().saturating_sub(1);
        let ok = widths.len() >= 2
            && layers <= MAX_LAYERS
            && widths.iter().all(|&w| (1..=MAX_WIDTH).contains(&w))
            && activations.len() == layers
            && theta.len() == Self::count(&widths);
        if !ok {
            return Err(Error::HiddenSizeMismatch);
        }
        if !theta.iter().all(|v| v.is_finite()) {
            return Err(Error::InvalidWeights);
        }
        Ok(Self { widths, activations, theta })
    }

    fn count(widths: &[usize]) -> usize {
        widths.windows(2).map(|p| p[0] * p[1] + p[1]).sum()
    }

    /// The network of inputs `x` that computes what this one computes on `x - shift`: the first
    /// layer's biases `b <- b - W shift` (in f64, summed input after input).
    pub fn fold_input_shift(&self, shift: &[f64]) -> Self {
        let (n, o) = (self.widths[0], self.widths[1]);
        let mut out = self.clone();
        for j in 0..o {
            let row = &self.theta[j * n..(j + 1) * n];
            let d = row.iter().zip(shift).map(|(w, s)| w.to_f64() * s).reduce(|a, b| a + b).unwrap_or(0.0);
            let b = &mut out.theta[n * o + j];
            *b = T::from_f64(b.to_f64() - d);
        }
        out
    }

    /// `Some(k)` for a shallow `4-H-k` ReLU network (module docs): its outputs.
    fn shallow(&self) -> Option<usize> {
        let w = &self.widths;
        (w.len() == 3 && w[0] == 4 && self.activations == [Activation::Relu, Activation::Identity]).then_some(w[2])
    }

    /// The outputs of one sample `x` (the features already scaled) into `out[..outputs()]`, with
    /// the sums of the module docs (hidden units from the bias, the outputs from 0 with the bias
    /// last). `HiddenSizeMismatch` unless the lengths agree.
    pub fn forward_one(&self, x: &[T], out: &mut [T]) -> Result<(), Error> {
        if x.len() != self.inputs() || out.len() < self.outputs() {
            return Err(Error::HiddenSizeMismatch);
        }
        if let Some(k @ 1..=2) = self.shallow() {
            // The same sums, fused: no buffers (the hot loop of VPG's and ARS's rollouts).
            let h = self.widths[1];
            let t = &self.theta;
            let (w1, b1, w2, b2) = (&t[..4 * h], &t[4 * h..5 * h], &t[5 * h..5 * h + k * h], &t[5 * h + k * h..]);
            let mut acc = [T::ZERO; 2];
            for j in 0..h {
                let w = &w1[4 * j..4 * j + 4];
                let z = b1[j] + w[0] * x[0] + w[1] * x[1] + w[2] * x[2] + w[3] * x[3];
                let a = if z > T::ZERO { z } else { T::ZERO };
                for (c, acc) in acc[..k].iter_mut().enumerate() {
                    *acc += w2[c * h + j] * a;
                }
            }
            for c in 0..k {
                out[c] = acc[c] + b2[c];
            }
            return Ok(());
        }
        // The layers write into one buffer from the other in turn (the references swap).
        let (mut buf_a, mut buf_b) = ([T::ZERO; MAX_WIDTH], [T::ZERO; MAX_WIDTH]);
        let (mut a, mut b) = (&mut buf_a, &mut buf_b);
        a[..x.len()].copy_from_slice(x);
        let layers = self.activations.len();
        let mut at = 0;
        for (l, &act) in self.activations.iter().enumerate() {
            let (i, o) = (self.widths[l], self.widths[l + 1]);
            let (w, bias) = (&self.theta[at..at + i * o], &self.theta[at + i * o..at + i * o + o]);
            at += i * o + o;
            for ((y, row), b0) in b[..o].iter_mut().zip(w.chunks_exact(i)).zip(bias) {
                *y = if l + 1 == layers {
                    let mut acc = T::ZERO;
                    for (w, x) in row.iter().zip(&a[..i]) {
                        acc += *w * *x;
                    }
                    activate(act, acc + *b0)
                } else {
                    let mut acc = *b0;
                    for (w, x) in row.iter().zip(&a[..i]) {
                        acc += *w * *x;
                    }
                    activate(act, acc)
                };
            }
            core::mem::swap(&mut a, &mut b);
        }
        out[..self.outputs()].copy_from_slice(&a[..self.outputs()]);
        Ok(())
    }

    /// A fresh network: hidden layers of `hidden` activation, an identity output layer. Weights
    /// are drawn by `scheme` (biases too where the scheme draws them); the output layer's are
    /// then multiplied by `output_gain` (0.01 for a policy, so that the first actions are near 0
    /// V with the initial spread, as in common PPO practice; 1 for a value network).
    pub fn init<R: Rng + ?Sized>(
        widths: &[usize],
        hidden: Activation,
        scheme: InitScheme,
        output_gain: f64,
        rng: &mut R,
    ) -> Result<Self, Error> {
        let layers = widths.len().saturating_sub(1);
        let mut activations = vec![hidden; layers];
        if let Some(last) = activations.last_mut() {
            *last = Activation::Identity;
        }
        let mut net = Self::new(widths.to_vec(), activations, vec![T::ZERO; Self::count(widths)])?;
        let mut at = 0;
        for l in 0..layers {
            let (fan_in, fan_out) = (widths[l], widths[l + 1]);
            let (wb, bb) = scheme.bounds(fan_in, fan_out);
            let gain = if l + 1 == layers { output_gain } else { 1.0 };
            for (i, v) in net.theta[at..at + fan_in * fan_out + fan_out].iter_mut().enumerate() {
                let u: f64 = rng.random();
                let bound = if i < fan_in * fan_out { wb } else { bb };
                *v = T::from_f64(gain * bound * (2.0 * u - 1.0));
            }
            at += fan_in * fan_out + fan_out;
        }
        Ok(net)
    }

    /// Layer widths, inputs first.
    pub fn widths(&self) -> &[usize] {
        &self.widths
    }

    /// One activation per layer.
    pub fn activations(&self) -> &[Activation] {
        &self.activations
    }

    /// Number of inputs.
    pub fn inputs(&self) -> usize {
        self.widths[0]
    }

    /// Number of outputs.
    pub fn outputs(&self) -> usize {
        self.widths[self.widths.len() - 1]
    }

    /// Number of parameters.
    pub fn num_params(&self) -> usize {
        self.theta.len()
    }

    /// The layers as the weight file holds them.
    pub fn to_dense(&self) -> Vec<Dense> {
        let mut at = 0;
        self.widths
            .windows(2)
            .zip(&self.activations)
            .map(|(p, &activation)| {
                let (i, o) = (p[0], p[1]);
                let f = |v: &[T]| v.iter().map(|x| x.to_f64()).collect::<Vec<f64>>();
                let w = self.theta[at..at + i * o].chunks_exact(i).map(f).collect();
                let b = f(&self.theta[at + i * o..at + i * o + o]);
                at += i * o + o;
                Dense { w, b, activation }
            })
            .collect()
    }

    /// The outputs of a batch `x` (`n` rows of [`Mlp::inputs`] values, row-major), `n` rows of
    /// [`Mlp::outputs`], kept in `ws` for [`Mlp::backward`]. `HiddenSizeMismatch` unless
    /// `x.len()` is a multiple of the inputs; `NonFiniteInput` for a non-finite input.
    pub fn forward<'w>(&self, x: &[T], ws: &'w mut MlpWorkspace<T>) -> Result<&'w [T], Error> {
        let n_in = self.inputs();
        if !x.len().is_multiple_of(n_in) {
            return Err(Error::HiddenSizeMismatch);
        }
        if !all_finite(x) {
            return Err(Error::NonFiniteInput);
        }
        let n = x.len() / n_in;
        ws.n = n;
        ws.acts.resize_with(self.widths.len(), Vec::new);
        ws.acts[0].clear();
        ws.acts[0].extend_from_slice(x);
        if let Some(k) = self.shallow() {
            // The shallow kernels (module docs): inputs and outputs are all the backward pass needs.
            let h = self.widths[1];
            let t = &self.theta;
            let (w1, b1, w2, b2) = (&t[..4 * h], &t[4 * h..5 * h], &t[5 * h..5 * h + k * h], &t[5 * h + k * h..]);
            let (head, tail) = ws.acts.split_at_mut(2);
            let out = &mut tail[0];
            out.clear();
            out.resize(n * k, T::ZERO);
            if T::shallow_forward(w1, b1, w2, k, &head[0], out) {
                for row in out.chunks_exact_mut(k) {
                    for (o, b) in row.iter_mut().zip(b2) {
                        *o += *b;
                    }
                }
                return Ok(&ws.acts[2]);
            }
        }
        let mut at = 0;
        for (l, &act) in self.activations.iter().enumerate() {
            let (i, o) = (self.widths[l], self.widths[l + 1]);
            let (w, b) = (&self.theta[at..at + i * o], &self.theta[at + i * o..at + i * o + o]);
            at += i * o + o;
            let (head, tail) = ws.acts.split_at_mut(l + 1);
            let (input, out) = (&head[l], &mut tail[0]);
            out.clear();
            out.resize(n * o, T::ZERO);
            for row in out.chunks_exact_mut(o) {
                row.copy_from_slice(b);
            }
            // out (n x o) += input (n x i) . W^T (i x o); W^T's element (k, j) is W[j i + k].
            gemm((n, i, o), input, (i, 1), w, (1, i), true, out, (o, 1));
            if act != Activation::Identity {
                out.iter_mut().for_each(|v| *v = activate(act, *v));
            }
        }
        Ok(&ws.acts[self.widths.len() - 1])
    }

    /// The gradient of a loss with respect to every parameter (into `grad`, overwritten), given
    /// `dL/d(outputs)` of the last [`Mlp::forward`] (`n` rows of [`Mlp::outputs`]).
    pub fn backward(&self, d_out: &[T], ws: &mut MlpWorkspace<T>, grad: &mut [T]) -> Result<(), Error> {
        let n = ws.n;
        if grad.len() != self.theta.len() || d_out.len() != n * self.outputs() || ws.acts.len() != self.widths.len() {
            return Err(Error::HiddenSizeMismatch);
        }
        if let Some(k) = self.shallow() {
            let h = self.widths[1];
            let t = &self.theta;
            if T::shallow_backward(&t[..4 * h], &t[4 * h..5 * h], &t[5 * h..5 * h + k * h], k, &ws.acts[0], d_out, grad)
            {
                return Ok(());
            }
        }
        ws.delta.clear();
        ws.delta.extend_from_slice(d_out);
        let layers = self.activations.len();
        // Offsets of each layer in theta.
        let mut offsets = [0usize; MAX_LAYERS + 1];
        for l in 0..layers {
            offsets[l + 1] = offsets[l] + self.widths[l] * self.widths[l + 1] + self.widths[l + 1];
        }
        for l in (0..layers).rev() {
            let (i, o) = (self.widths[l], self.widths[l + 1]);
            let at = offsets[l];
            // delta = dL/dz_l (n x o): the output's gradient through the activation's slope;
            // the bias gradient its column sums.
            let (gw, gb) = grad[at..at + i * o + o].split_at_mut(i * o);
            T::backprop(self.activations[l], &mut ws.delta, &ws.acts[l + 1], gb, o);
            // gW (o x i) = delta^T (o x n) . h_{l-1} (n x i).
            gemm((o, n, i), &ws.delta, (1, o), &ws.acts[l], (i, 1), false, gw, (i, 1));
            if l > 0 {
                // dL/dh_{l-1} (n x i) = delta (n x o) . W (o x i).
                ws.prev.clear();
                ws.prev.resize(n * i, T::ZERO);
                gemm((n, o, i), &ws.delta, (o, 1), &self.theta[at..at + i * o], (i, 1), false, &mut ws.prev, (i, 1));
                core::mem::swap(&mut ws.delta, &mut ws.prev);
            }
        }
        Ok(())
    }

    /// The outputs of a batch, copied into `out` (resized): [`Mlp::forward`] for callers that
    /// keep no workspace borrow.
    pub fn predict(&self, x: &[T], out: &mut Vec<T>, ws: &mut MlpWorkspace<T>) -> Result<(), Error> {
        let y = self.forward(x, ws)?;
        out.clear();
        out.extend_from_slice(y);
        Ok(())
    }

    /// The value loss `L = (1/N) sum_t 1/2 (V(s_t) - R_t)^2` of a one-output network over a
    /// batch, and its gradient into `grad`.
    pub fn value_loss_and_grad(
        &self,
        obs: &[T],
        targets: &[f64],
        grad: &mut [T],
        ws: &mut MlpWorkspace<T>,
    ) -> Result<f64, Error> {
        let n = targets.len();
        if self.outputs() != 1 || obs.len() != n * self.inputs() {
            return Err(Error::HiddenSizeMismatch);
        }
        let mut d_out = core::mem::take(&mut ws.d_out);
        d_out.clear();
        let out = self.forward(obs, ws)?;
        let inv_n = 1.0 / n.max(1) as f64;
        // `d_out` sized first: no call in the loop, so the loss's sum stays in a register.
        d_out.resize(n, T::ZERO);
        let mut loss = 0.0;
        for ((v, r), d) in out.iter().zip(targets).zip(d_out.iter_mut()) {
            let e = v.to_f64() - r;
            loss += 0.5 * e * e * inv_n;
            *d = T::from_f64(e * inv_n);
        }
        let result = if loss.is_finite() { self.backward(&d_out, ws, grad) } else { Err(Error::NonFiniteInput) };
        ws.d_out = d_out;
        result.map(|()| loss)
    }
}

/// The `format` of a value-network file.
pub const VALUE_FORMAT: &str = "sip-value";

impl<T: Scalar> Mlp<T> {
    /// The JSON text of a value network (`format: "sip-value"`, version 2): its layers as in a
    /// weight file, on the features of `inputs` scaled by `obs_scale` (any observation
    /// normalisation it was trained with folded in); one output, the value. Saved beside a
    /// run's policy; not needed to deploy it.
    pub fn value_json(&self, inputs: InputLayout, obs_scale: &[f64]) -> String {
        let layers: Vec<serde_json::Value> = self
            .to_dense()
            .iter()
            .map(|l| serde_json::json!({"W": l.w, "b": l.b, "activation": l.activation.name()}))
            .collect();
        let v = serde_json::json!({
            "format": VALUE_FORMAT,
            "version": 2,
            "inputs": inputs.name(),
            "obs_scale": obs_scale,
            "layers": layers,
        });
        serde_json::to_string_pretty(&v).unwrap_or_default() + "\n"
    }
}

impl Mlp<f64> {
    /// Parse [`Mlp::value_json`]: the network, its input layout and feature scales.
    pub fn from_value_json(text: &str) -> Result<(Self, InputLayout, Vec<f64>), crate::file::FileError> {
        use crate::file::FileError;
        let bad = |f: &str, p: &str| FileError::Field { field: f.into(), problem: p.into() };
        let v = crate::file::parse_strict(text)?;
        if v["format"] != VALUE_FORMAT || v["version"] != 2 {
            return Err(bad("format", "expected a sip-value file of version 2"));
        }
        let inputs = v["inputs"].as_str().and_then(InputLayout::from_name).ok_or_else(|| bad("inputs", "unknown"))?;
        let nums = |x: &serde_json::Value, f: &str| -> Result<Vec<f64>, FileError> {
            x.as_array()
                .ok_or_else(|| bad(f, "expected an array"))?
                .iter()
                .map(|y| y.as_f64().filter(|v| v.is_finite()).ok_or_else(|| bad(f, "expected finite numbers")))
                .collect()
        };
        let obs_scale = nums(&v["obs_scale"], "obs_scale")?;
        let mut widths = vec![inputs.len()];
        let (mut acts, mut theta) = (Vec::new(), Vec::new());
        for (l, layer) in v["layers"].as_array().ok_or_else(|| bad("layers", "expected an array"))?.iter().enumerate() {
            let f = format!("layers[{l}]");
            for row in layer["W"].as_array().ok_or_else(|| bad(&f, "expected W"))? {
                theta.extend(nums(row, &f)?);
            }
            let b = nums(&layer["b"], &f)?;
            widths.push(b.len());
            theta.extend(b);
            acts.push(
                layer["activation"].as_str().and_then(Activation::from_name).ok_or_else(|| bad(&f, "activation"))?,
            );
        }
        let net = Self::new(widths, acts, theta).map_err(|e| bad("layers", &e.to_string()))?;
        Ok((net, inputs, obs_scale))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gaussian::{GaussianPolicy, gaussian_log_prob};
    use crate::net::GaussianHead;
    use crate::optim::Adam;
    use rand::SeedableRng;
    use rand_pcg::Pcg64Mcg;

    fn net(act: Activation, outputs: usize, seed: u64) -> Mlp {
        let mut rng = Pcg64Mcg::seed_from_u64(seed);
        let mut m = Mlp::init(&[5, 7, 6, outputs], act, InitScheme::Pytorch, 1.0, &mut rng).unwrap();
        // Non-zero biases everywhere, so that every gradient entry is exercised.
        for v in &mut m.theta {
            *v += 0.05 * (2.0 * rng.random::<f64>() - 1.0);
        }
        m
    }

    fn batch(n: usize, seed: u64) -> Vec<f64> {
        let mut rng = Pcg64Mcg::seed_from_u64(seed);
        (0..n * 5).map(|_| 2.0 * rng.random::<f64>() - 1.0).collect()
    }

    /// The forward pass, one sample at a time, by the formula of the module docs.
    fn reference(m: &Mlp, x: &[f64]) -> Vec<f64> {
        let mut h = x.to_vec();
        for d in m.to_dense() {
            h =
                d.w.iter()
                    .zip(&d.b)
                    .map(|(row, b)| activate(d.activation, b + row.iter().zip(&h).map(|(w, v)| w * v).sum::<f64>()))
                    .collect();
        }
        h
    }

    #[test]
    fn the_batched_forward_pass_equals_the_formula_sample_by_sample() {
        for act in [Activation::Tanh, Activation::Relu] {
            let m = net(act, 2, 1);
            let x = batch(9, 2);
            let mut ws = MlpWorkspace::default();
            let y = m.forward(&x, &mut ws).unwrap().to_vec();
            for (row, out) in x.chunks_exact(5).zip(y.chunks_exact(2)) {
                let r = reference(&m, row);
                assert!((r[0] - out[0]).abs() < 1e-12 && (r[1] - out[1]).abs() < 1e-12, "{r:?} vs {out:?}");
            }
        }
    }

    /// Central finite differences of `loss` at every parameter against `grad`.
    fn check_gradient(m: &Mlp, grad: &[f64], loss: &dyn Fn(&Mlp) -> f64) {
        let h = 1e-6;
        for (i, g) in grad.iter().enumerate() {
            let (mut a, mut b) = (m.clone(), m.clone());
            a.theta[i] += h;
            b.theta[i] -= h;
            let fd = (loss(&a) - loss(&b)) / (2.0 * h);
            let tol = 1e-6 * (1.0 + fd.abs());
            assert!((fd - g).abs() < tol, "parameter {i}: analytic {g} vs finite difference {fd}");
        }
        assert_eq!(grad.len(), m.num_params());
    }

    #[test]
    fn the_ppo_gradient_matches_finite_differences() {
        let head = GaussianHead { mean_scale: 10.0, std_scale: 2.0, std_floor: 0.01 };
        for act in [Activation::Tanh, Activation::Relu] {
            let m = net(act, 2, 3);
            let n = 12;
            let x = batch(n, 4);
            let mut rng = Pcg64Mcg::seed_from_u64(5);
            let actions: Vec<f64> = (0..n).map(|_| 4.0 * (2.0 * rng.random::<f64>() - 1.0)).collect();
            let adv: Vec<f64> = (0..n).map(|_| 2.0 * rng.random::<f64>() - 1.0).collect();
            // Old log-likelihoods near the current ones (ratios within the clip range and
            // outside it, both present).
            let mut ws = MlpWorkspace::default();
            let out = m.forward(&x, &mut ws).unwrap().to_vec();
            let logp_old: Vec<f64> = out
                .chunks_exact(2)
                .zip(&actions)
                .enumerate()
                .map(|(t, (o, &a))| {
                    let (mu, s) = head.distribution([o[0], o[1]]);
                    gaussian_log_prob(a, mu, s) + if t % 3 == 0 { 0.5 } else { 0.01 * t as f64 }
                })
                .collect();
            let pol = |m: &Mlp| GaussianPolicy::new(m.clone(), InputLayout::SinCos, vec![1.0; 5], head).unwrap();
            let loss = |m: &Mlp| {
                let mut g = vec![0.0; m.num_params()];
                pol(m)
                    .ppo_loss_and_grad(&x, &actions, &logp_old, &adv, 0.2, 0.01, &mut g, &mut MlpWorkspace::default())
                    .unwrap()
                    .loss
            };
            let mut grad = vec![0.0; m.num_params()];
            let s = pol(&m).ppo_loss_and_grad(&x, &actions, &logp_old, &adv, 0.2, 0.01, &mut grad, &mut ws).unwrap();
            assert!(s.clip_fraction > 0.0 && s.clip_fraction < 1.0, "both branches present: {}", s.clip_fraction);
            check_gradient(&m, &grad, &loss);
        }
    }

    #[test]
    fn the_value_gradient_matches_finite_differences() {
        let m = net(Activation::Tanh, 1, 6);
        let x = batch(10, 7);
        let targets: Vec<f64> = (0..10).map(|i| i as f64 * 0.3 - 1.0).collect();
        let loss = |m: &Mlp| {
            let mut g = vec![0.0; m.num_params()];
            m.value_loss_and_grad(&x, &targets, &mut g, &mut MlpWorkspace::default()).unwrap()
        };
        let mut grad = vec![0.0; m.num_params()];
        m.value_loss_and_grad(&x, &targets, &mut grad, &mut MlpWorkspace::default()).unwrap();
        check_gradient(&m, &grad, &loss);
    }

    #[test]
    fn the_f32_network_computes_what_the_f64_one_does_to_f32_precision() {
        let head = GaussianHead { mean_scale: 10.0, std_scale: 2.0, std_floor: 0.01 };
        let m = net(Activation::Relu, 2, 11);
        let m32: Mlp<f32> =
            Mlp::new(m.widths().to_vec(), m.activations().to_vec(), m.theta.iter().map(|v| *v as f32).collect())
                .unwrap();
        // The f64 network with the f32 weights, exactly.
        let m64 =
            Mlp::new(m.widths().to_vec(), m.activations().to_vec(), m32.theta.iter().map(|v| *v as f64).collect())
                .unwrap();
        let n = 16;
        let x = batch(n, 12);
        let x32: Vec<f32> = x.iter().map(|v| *v as f32).collect();
        let x64: Vec<f64> = x32.iter().map(|v| *v as f64).collect();
        let actions: Vec<f64> = (0..n).map(|i| (i as f64 * 0.7).sin() * 3.0).collect();
        let adv: Vec<f64> = (0..n).map(|i| (i as f64 * 0.3).cos()).collect();
        let logp: Vec<f64> = vec![-2.0; n];
        let (mut g32, mut g64) = (vec![0.0f32; m.num_params()], vec![0.0f64; m.num_params()]);
        let p32 = GaussianPolicy::new(m32.clone(), InputLayout::SinCos, vec![1.0; 5], head).unwrap();
        let p64 = GaussianPolicy::new(m64.clone(), InputLayout::SinCos, vec![1.0; 5], head).unwrap();
        let s32 = p32
            .ppo_loss_and_grad(&x32, &actions, &logp, &adv, 0.2, 0.0, &mut g32, &mut MlpWorkspace::default())
            .unwrap();
        let s64 = p64
            .ppo_loss_and_grad(&x64, &actions, &logp, &adv, 0.2, 0.0, &mut g64, &mut MlpWorkspace::default())
            .unwrap();
        assert!((s32.loss - s64.loss).abs() < 1e-4 * (1.0 + s64.loss.abs()), "{} vs {}", s32.loss, s64.loss);
        let scale = g64.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        for (a, b) in g32.iter().zip(&g64) {
            assert!((*a as f64 - b).abs() < 1e-4 * scale, "{a} vs {b}");
        }
        // Adam in f32 moves the parameters as in f64, to f32 precision.
        let (mut t32, mut t64) = (m32.theta.clone(), m64.theta.clone());
        let (mut a32, mut a64) = (Adam::<f32>::new(t32.len(), 1e-3), Adam::<f64>::new(t64.len(), 1e-3));
        a32.step(&mut t32, &g32).unwrap();
        a64.step(&mut t64, &g64).unwrap();
        for (a, b) in t32.iter().zip(&t64) {
            assert!((*a as f64 - b).abs() < 1e-5, "{a} vs {b}");
        }
    }

    #[test]
    fn bad_shapes_and_numbers_are_errors() {
        let m = net(Activation::Tanh, 2, 8);
        let mut ws = MlpWorkspace::default();
        assert_eq!(m.forward(&[0.0; 7], &mut ws).unwrap_err(), Error::HiddenSizeMismatch);
        assert_eq!(m.forward(&[f64::NAN, 0.0, 0.0, 0.0, 0.0], &mut ws).unwrap_err(), Error::NonFiniteInput);
        let mut g = vec![0.0; 3];
        m.forward(&[0.0; 5], &mut ws).unwrap();
        assert_eq!(m.backward(&[0.0, 0.0], &mut ws, &mut g).unwrap_err(), Error::HiddenSizeMismatch);
        assert!(Mlp::new(vec![5, 2], vec![Activation::Identity], vec![0.0; 11]).is_err());
        assert_eq!(
            Mlp::new(vec![5, 2], vec![Activation::Identity], vec![f64::NAN; 12]).unwrap_err(),
            Error::InvalidWeights
        );
        assert!(m.value_loss_and_grad(&[0.0; 5], &[0.0], &mut vec![0.0; m.num_params()], &mut ws).is_err());
    }

    #[test]
    fn to_dense_keeps_the_layout() {
        let m = net(Activation::Relu, 2, 9);
        let d = m.to_dense();
        assert_eq!(d.len(), 3);
        assert_eq!((d[0].w.len(), d[0].w[0].len(), d[2].activation), (7, 5, Activation::Identity));
        assert_eq!(d[0].w[1][2], m.theta[5 + 2]);
        assert_eq!(d[0].b[0], m.theta[35]);
    }
}
