//! The training path of version-2 networks (feature `train`): a dense network of any depth in
//! f64, trained by batched forward and backward passes, with the PPO loss of the Gaussian head
//! and the squared-error loss of a value network.
//!
//! ```text
//! h_0 = x                        (n x widths[0], the features already scaled)
//! h_l = act_l(h_{l-1} W_l^T + b_l)   W_l: widths[l] x widths[l-1], row-major
//! ```
//! Layout of `theta`: layer after layer, `W_l` then `b_l` (the order of [`Mlp::to_dense`] and of
//! the weight file's `layers`).
//!
//! The network is generic over its [`Scalar`]: `f64` (the gradient checks) or `f32` (what the
//! swing-up trains in: twice the vector width, and the weights it saves are exactly those the
//! f32 inference runs). The products run on `matrixmultiply`'s `dgemm`/`sgemm` (the kernels
//! `ndarray` uses: packed, cache blocked, vectorised for the CPU at run time, single-threaded
//! here, so the same inputs give the same bits on one machine whatever the thread count of the
//! caller). The backward pass is the exact gradient (checked against central finite
//! differences in the tests); the Gaussian head's terms are computed in f64 either way.
//!
//! The Gaussian head is the version-1 policy's, on the last layer's two outputs `o`:
//! `mean = mean_scale o0`, `std = std_scale softplus(o1) + std_floor` (V).

use crate::kernel::{AdamStep, adam_update, adam_update_f32};
use crate::net::{Activation, Dense, MAX_LAYERS, MAX_WIDTH};
use crate::train::{PpoStats, head, head_terms};
use crate::{Error, InitScheme, Scaling};
use core::fmt::Debug;
use core::ops::{Add, AddAssign, Mul, MulAssign, Sub};
use rand::Rng;

/// The kernels behind [`Scalar`], not part of its public face (the trait cannot be named
/// outside the crate, so [`Scalar`] cannot be implemented there).
pub(crate) mod sealed {
    use crate::kernel::AdamStep;

    /// Implemented by `f32` and `f64` only.
    pub trait Sealed: Sized {
        /// `C = alpha A B + beta C` by matrixmultiply's kernel for this type.
        ///
        /// # Safety
        /// As `matrixmultiply::dgemm`: every element of the `m x k`, `k x n` and `m x n` operands
        /// at the given strides lies inside its allocation, and `c` aliases neither.
        #[allow(clippy::too_many_arguments)]
        unsafe fn gemm_raw(
            m: usize,
            k: usize,
            n: usize,
            a: *const Self,
            rsa: isize,
            csa: isize,
            b: *const Self,
            rsb: isize,
            csb: isize,
            beta: Self,
            c: *mut Self,
            rsc: isize,
            csc: isize,
        );
        /// Adam's element-wise update in this type ([`crate::train::Adam::step`]).
        fn adam(theta: &mut [Self], grad: &[Self], m: &mut [Self], v: &mut [Self], step: AdamStep);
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

/// `Scalar` and its kernels for one type: `$gemm` is matrixmultiply's product, `$tanh` libm's,
/// `$adam` the Adam kernel of that type.
macro_rules! scalar {
    ($t:ty, $gemm:path, $tanh:path, $adam:path) => {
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
            unsafe fn gemm_raw(
                m: usize,
                k: usize,
                n: usize,
                a: *const Self,
                rsa: isize,
                csa: isize,
                b: *const Self,
                rsb: isize,
                csb: isize,
                beta: Self,
                c: *mut Self,
                rsc: isize,
                csc: isize,
            ) {
                // SAFETY: the caller's contract is the kernel's.
                unsafe { $gemm(m, k, n, 1.0, a, rsa, csa, b, rsb, csb, beta, c, rsc, csc) }
            }
            fn adam(theta: &mut [Self], grad: &[Self], m: &mut [Self], v: &mut [Self], step: AdamStep) {
                $adam(theta, grad, m, v, step)
            }
        }
    };
}

scalar!(f64, matrixmultiply::dgemm, libm::tanh, adam_update);
scalar!(f32, matrixmultiply::sgemm, libm::tanhf, adam_update_f32);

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
    n: usize,
}

impl<T: Scalar> Default for MlpWorkspace<T> {
    fn default() -> Self {
        Self { acts: Vec::new(), delta: Vec::new(), prev: Vec::new(), d_out: Vec::new(), n: 0 }
    }
}

/// The head's settings: `mean_scale`, `std_scale` and `std_floor` (V), as in the weight file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GaussianHead {
    /// Multiplies the first output to give the mean, V (> 0).
    pub mean_scale: f64,
    /// Multiplies `softplus(o1)` to give the standard deviation, V (> 0).
    pub std_scale: f64,
    /// Added to the standard deviation, V (>= 0).
    pub std_floor: f64,
}

impl GaussianHead {
    fn scaling(self) -> Scaling {
        Scaling {
            obs_scale: [1.0; 4],
            mean_scale: self.mean_scale,
            std_scale: self.std_scale,
            std_floor: self.std_floor,
        }
    }

    /// `(mean, std)` of the action for the last layer's outputs `o`, V.
    pub fn distribution(self, o: [f64; 2]) -> (f64, f64) {
        head(&self.scaling(), o)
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

/// `d act / d z` in terms of the activation's output `y`.
#[inline]
fn slope<T: Scalar>(a: Activation, y: T) -> T {
    match a {
        Activation::Relu => {
            if y > T::ZERO {
                T::ONE
            } else {
                T::ZERO
            }
        }
        Activation::Tanh => T::ONE - y * y,
        Activation::Identity => T::ONE,
    }
}

/// `C (m x n) = A (m x k) B (k x n) + beta C`, each given by its row and column strides.
#[allow(clippy::too_many_arguments)]
fn gemm<T: Scalar>(
    (m, k, n): (usize, usize, usize),
    a: &[T],
    (rsa, csa): (usize, usize),
    b: &[T],
    (rsb, csb): (usize, usize),
    beta: T,
    c: &mut [T],
    (rsc, csc): (usize, usize),
) {
    if m == 0 || n == 0 {
        return;
    }
    let last = |rows: usize, cols: usize, rs: usize, cs: usize| (rows - 1) * rs + (cols - 1) * cs;
    // Every element the kernel touches lies inside its slice (checked, not assumed).
    assert!(k == 0 || (a.len() > last(m, k, rsa, csa) && b.len() > last(k, n, rsb, csb)), "gemm operand too short");
    assert!(c.len() > last(m, n, rsc, csc), "gemm output too short");
    // SAFETY: the asserts above keep every access of the m x k, k x n and m x n operands, with
    // their strides, inside the slices; `c` does not alias `a` or `b` (a unique borrow).
    unsafe {
        T::gemm_raw(
            m,
            k,
            n,
            a.as_ptr(),
            rsa as isize,
            csa as isize,
            b.as_ptr(),
            rsb as isize,
            csb as isize,
            beta,
            c.as_mut_ptr(),
            rsc as isize,
            csc as isize,
        );
    }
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
        if x.len() % n_in != 0 {
            return Err(Error::HiddenSizeMismatch);
        }
        if !x.iter().all(|v| v.is_finite()) {
            return Err(Error::NonFiniteInput);
        }
        let n = x.len() / n_in;
        ws.n = n;
        ws.acts.resize_with(self.widths.len(), Vec::new);
        ws.acts[0].clear();
        ws.acts[0].extend_from_slice(x);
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
            gemm((n, i, o), input, (i, 1), w, (1, i), T::ONE, out, (o, 1));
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
            // delta = dL/dz_l (n x o): the output's gradient through the activation's slope.
            let act = self.activations[l];
            if act != Activation::Identity {
                for (d, y) in ws.delta.iter_mut().zip(&ws.acts[l + 1]) {
                    *d *= slope(act, *y);
                }
            }
            let (gw, rest) = grad[at..at + i * o + o].split_at_mut(i * o);
            // gW (o x i) = delta^T (o x n) . h_{l-1} (n x i).
            gemm((o, n, i), &ws.delta, (1, o), &ws.acts[l], (i, 1), T::ZERO, gw, (i, 1));
            rest.iter_mut().for_each(|g| *g = T::ZERO);
            for row in ws.delta.chunks_exact(o) {
                for (g, d) in rest.iter_mut().zip(row) {
                    *g += *d;
                }
            }
            if l > 0 {
                // dL/dh_{l-1} (n x i) = delta (n x o) . W (o x i).
                ws.prev.clear();
                ws.prev.resize(n * i, T::ZERO);
                gemm((n, o, i), &ws.delta, (o, 1), &self.theta[at..at + i * o], (i, 1), T::ZERO, &mut ws.prev, (i, 1));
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

    /// PPO's clipped surrogate loss with an entropy bonus over a minibatch, for a policy of two
    /// outputs under `head` (the formula of [`crate::train::TrainPolicy::ppo_loss_and_grad`]),
    /// and its gradient into `grad`. `obs` holds `n` rows of features; `actions`, `logp_old`
    /// and `advantages` `n` values each (the head's terms in f64).
    #[allow(clippy::too_many_arguments)]
    pub fn ppo_loss_and_grad(
        &self,
        head: GaussianHead,
        obs: &[T],
        actions: &[f64],
        logp_old: &[f64],
        advantages: &[f64],
        clip: f64,
        entropy_coef: f64,
        grad: &mut [T],
        ws: &mut MlpWorkspace<T>,
    ) -> Result<PpoStats, Error> {
        let n = actions.len();
        if self.outputs() != 2 || obs.len() != n * self.inputs() || logp_old.len() != n || advantages.len() != n {
            return Err(Error::HiddenSizeMismatch);
        }
        let scaling = head.scaling();
        let mut d_out = core::mem::take(&mut ws.d_out);
        d_out.clear();
        let out = self.forward(obs, ws)?;
        let inv_n = 1.0 / n.max(1) as f64;
        let eps = entropy_coef * inv_n;
        let mut stats = PpoStats::default();
        for (t, o) in out.chunks_exact(2).enumerate() {
            let h = head_terms(&scaling, [o[0].to_f64(), o[1].to_f64()], actions[t]);
            let ratio = libm::exp(h.logp - logp_old[t]);
            let a = advantages[t];
            let clipped = ratio.clamp(1.0 - clip, 1.0 + clip);
            let active = ratio * a <= clipped * a;
            let w = if active { a * ratio * inv_n } else { 0.0 };
            d_out.extend(h.grad(w, eps).map(T::from_f64));
            stats.loss -= (ratio * a).min(clipped * a) * inv_n + eps * h.entropy;
            stats.entropy += h.entropy * inv_n;
            stats.approx_kl += (logp_old[t] - h.logp) * inv_n;
            stats.clip_fraction += if active { 0.0 } else { inv_n };
        }
        let result = if stats.loss.is_finite() { self.backward(&d_out, ws, grad) } else { Err(Error::NonFiniteInput) };
        ws.d_out = d_out;
        result.map(|()| stats)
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
        let mut loss = 0.0;
        for (v, r) in out.iter().zip(targets) {
            let e = v.to_f64() - r;
            loss += 0.5 * e * e * inv_n;
            d_out.push(T::from_f64(e * inv_n));
        }
        let result = if loss.is_finite() { self.backward(&d_out, ws, grad) } else { Err(Error::NonFiniteInput) };
        ws.d_out = d_out;
        result.map(|()| loss)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::train::{Adam, gaussian_log_prob};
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
            let loss = |m: &Mlp| {
                let mut g = vec![0.0; m.num_params()];
                m.ppo_loss_and_grad(
                    head,
                    &x,
                    &actions,
                    &logp_old,
                    &adv,
                    0.2,
                    0.01,
                    &mut g,
                    &mut MlpWorkspace::default(),
                )
                .unwrap()
                .loss
            };
            let mut grad = vec![0.0; m.num_params()];
            let s = m.ppo_loss_and_grad(head, &x, &actions, &logp_old, &adv, 0.2, 0.01, &mut grad, &mut ws).unwrap();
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
        let s32 = m32
            .ppo_loss_and_grad(head, &x32, &actions, &logp, &adv, 0.2, 0.0, &mut g32, &mut MlpWorkspace::default())
            .unwrap();
        let s64 = m64
            .ppo_loss_and_grad(head, &x64, &actions, &logp, &adv, 0.2, 0.0, &mut g64, &mut MlpWorkspace::default())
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
