//! The training path (feature `train`): an f64 copy of the network with cached forward passes,
//! the exact gradient of the VPG loss by manual backprop over a whole episode, and Adam.
//!
//! ## The loss
//! For an episode of `T` steps with observations `s_t`, sampled (unclipped) actions `a_t`,
//! per-step weights `w_t` (the normalised discounted returns) and entropy coefficient `eps`:
//! ```text
//! L = - sum_t w_t log pi(a_t | s_t) - eps * sum_t H(pi(. | s_t))
//! log pi(a | s) = -(a - mu)^2 / (2 sigma^2) - ln sigma - ln(2 pi) / 2
//! H = ln(sigma sqrt(2 pi e))
//! ```
//! The paper writes `L = -R . a~ + eps H`; minimising that would *lower* the entropy, the opposite
//! of its stated purpose ("to prevent the standard deviation from getting too small"), so the
//! bonus enters with a minus sign here: a positive `eps` raises exploration.

use crate::init::InitScheme;
use crate::kernel::{AdamStep, Layer, backward2, forward2};
use crate::mlp::Scalar;
use crate::{Error, Policy, Scaling, softplus_f64};
use rand::Rng;

const HALF_LN_2PI: f64 = 0.918_938_533_204_672_8;

/// `log N(a; mu, sigma)`, the log-likelihood every training path uses.
#[inline]
pub fn gaussian_log_prob(a: f64, mu: f64, sigma: f64) -> f64 {
    let z = (a - mu) / sigma;
    -0.5 * z * z - libm::log(sigma) - HALF_LN_2PI
}

/// `(mean, std)` of the Gaussian head for the last layer's outputs `o`:
/// `mean = mean_scale o0`, `std = std_scale softplus(o1) + std_floor` (V).
#[inline]
pub(crate) fn head(scaling: &Scaling, o: [f64; 2]) -> (f64, f64) {
    (o[0] * scaling.mean_scale, softplus_f64(o[1]) * scaling.std_scale + scaling.std_floor)
}

/// Everything of the head at one step that does not depend on the step's weight.
#[inline]
pub(crate) fn head_terms(scaling: &Scaling, o: [f64; 2], action: f64) -> Head {
    let (mu, sigma) = head(scaling, o);
    let diff = action - mu;
    let inv_s = 1.0 / sigma;
    let zsc = diff * inv_s;
    let ln_s = libm::log(sigma);
    Head {
        logp: -0.5 * zsc * zsc - ln_s - HALF_LN_2PI,
        entropy: ln_s + HALF_LN_2PI + 0.5,
        mu,
        sigma,
        zsc,
        inv_s,
        // d softplus / dz
        sig: 1.0 / (1.0 + libm::exp(-o[1])),
        ms: scaling.mean_scale,
        ss: scaling.std_scale,
    }
}

/// The network in f64 with its parameters in one flat vector `theta`:
/// `W1` (H x 4, row-major) at `[0, 4H)`, `b1` at `[4H, 5H)`, `W2` (2 x H, row-major) at
/// `[5H, 7H)`, `b2` at `[7H, 7H + 2)`. Gradients use the same layout.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainPolicy {
    hidden: usize,
    /// All parameters, in the layout above.
    pub theta: Vec<f64>,
    /// Scaling settings.
    pub scaling: Scaling,
}

/// Reusable buffers for [`TrainPolicy::loss_and_grad`] (no allocation once grown).
#[derive(Debug, Clone, Default)]
pub struct Workspace {
    s: Vec<[f64; 4]>,
    out: Vec<[f64; 2]>,
    d_out: Vec<[f64; 2]>,
}

/// The head's terms at one step ([`head_terms`]).
pub(crate) struct Head {
    pub(crate) logp: f64,
    pub(crate) entropy: f64,
    pub(crate) mu: f64,
    pub(crate) sigma: f64,
    zsc: f64,
    inv_s: f64,
    sig: f64,
    ms: f64,
    ss: f64,
}

impl Head {
    /// `dL/dO` for the loss `-w log pi - eps H`:
    /// `dlogp/dmu = diff / sigma^2`, `dlogp/dsigma = diff^2 / sigma^3 - 1 / sigma`,
    /// `dH/dsigma = 1 / sigma`.
    #[inline]
    pub(crate) fn grad(&self, w: f64, eps: f64) -> [f64; 2] {
        let dmu = -w * self.zsc * self.inv_s;
        let dsigma = -w * (self.zsc * self.zsc - 1.0) * self.inv_s - eps * self.inv_s;
        [dmu * self.ms, dsigma * self.ss * self.sig]
    }
}

/// Summary of one PPO loss evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PpoStats {
    /// The loss `L` (surrogate and entropy bonus).
    pub loss: f64,
    /// Mean entropy of the action distribution, nats.
    pub entropy: f64,
    /// Mean of `logp_old - logp`: an estimate of the KL divergence from the old policy.
    pub approx_kl: f64,
    /// Fraction of steps where the clipped term was the minimum (no gradient).
    pub clip_fraction: f64,
}

/// Summary of one loss evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LossStats {
    /// The loss `L`.
    pub loss: f64,
    /// Mean of `mu_t` over the episode, V.
    pub mean_mu: f64,
    /// Mean of `sigma_t` over the episode, V.
    pub mean_sigma: f64,
}

impl TrainPolicy {
    /// A freshly initialised network with `hidden` units.
    pub fn init<R: Rng + ?Sized>(hidden: usize, scheme: InitScheme, scaling: Scaling, rng: &mut R) -> Self {
        let h = hidden;
        let mut theta = vec![0.0; 7 * h + 2];
        let mut uniform = |bound: f64, out: &mut [f64]| {
            for v in out {
                let u: f64 = rng.random();
                *v = bound * (2.0 * u - 1.0);
            }
        };
        let (wb1, bb1) = scheme.bounds(4, h);
        let (wb2, bb2) = scheme.bounds(h, 2);
        uniform(wb1, &mut theta[0..4 * h]);
        uniform(bb1, &mut theta[4 * h..5 * h]);
        uniform(wb2, &mut theta[5 * h..7 * h]);
        uniform(bb2, &mut theta[7 * h..7 * h + 2]);
        Self { hidden, theta, scaling }
    }

    /// A network from explicit parts (`w1`: H rows of 4, `w2`: 2 rows of H). Errors if the
    /// shapes disagree or a value is non-finite.
    pub fn from_parts(
        w1: &[[f64; 4]],
        b1: &[f64],
        w2: [&[f64]; 2],
        b2: [f64; 2],
        scaling: Scaling,
    ) -> Result<Self, Error> {
        let h = w1.len();
        if h == 0 || b1.len() != h || w2[0].len() != h || w2[1].len() != h {
            return Err(Error::HiddenSizeMismatch);
        }
        let mut theta = Vec::with_capacity(7 * h + 2);
        theta.extend(w1.iter().flatten());
        theta.extend_from_slice(b1);
        theta.extend_from_slice(w2[0]);
        theta.extend_from_slice(w2[1]);
        theta.extend_from_slice(&b2);
        if !theta.iter().all(|v| v.is_finite()) || !scaling.is_valid() {
            return Err(Error::InvalidWeights);
        }
        Ok(Self { hidden: h, theta, scaling })
    }

    /// Hidden units.
    pub fn hidden(&self) -> usize {
        self.hidden
    }
    /// Number of parameters, `7 H + 2`.
    pub fn num_params(&self) -> usize {
        self.theta.len()
    }
    /// `W1`, row-major H x 4.
    pub fn w1(&self) -> &[f64] {
        &self.theta[..4 * self.hidden]
    }
    /// `b1`.
    pub fn b1(&self) -> &[f64] {
        &self.theta[4 * self.hidden..5 * self.hidden]
    }
    /// `W2`, row-major 2 x H.
    pub fn w2(&self) -> &[f64] {
        &self.theta[5 * self.hidden..7 * self.hidden]
    }
    /// `b2`.
    pub fn b2(&self) -> [f64; 2] {
        [self.theta[7 * self.hidden], self.theta[7 * self.hidden + 1]]
    }

    fn scale_obs(&self, obs: &[f64; 4]) -> [f64; 4] {
        let k = &self.scaling.obs_scale;
        [obs[0] * k[0], obs[1] * k[1], obs[2] * k[2], obs[3] * k[3]]
    }

    /// `z_j = b1_j + W1_j . s` of hidden unit `j` for a scaled observation `s` (shared by the
    /// single-observation and the episode forward passes).
    #[inline(always)]
    fn pre_activation(&self, j: usize, s: &[f64; 4]) -> f64 {
        let w = &self.theta[4 * j..4 * j + 4];
        self.theta[4 * self.hidden + j] + w[0] * s[0] + w[1] * s[1] + w[2] * s[2] + w[3] * s[3]
    }

    /// Raw outputs for one observation (f64).
    pub fn raw_outputs(&self, obs: &[f64; 4]) -> [f64; 2] {
        let h = self.hidden;
        let s = self.scale_obs(obs);
        let w2 = self.w2();
        let (mut o0, mut o1) = (0.0, 0.0);
        for j in 0..h {
            let z = self.pre_activation(j, &s);
            let a = if z > 0.0 { z } else { 0.0 };
            o0 += w2[j] * a;
            o1 += w2[h + j] * a;
        }
        let b2 = self.b2();
        [o0 + b2[0], o1 + b2[1]]
    }

    /// `(mu, sigma)` for one observation, V.
    pub fn distribution(&self, obs: &[f64; 4]) -> (f64, f64) {
        let o = self.raw_outputs(obs);
        self.head(o)
    }

    #[inline]
    fn head(&self, o: [f64; 2]) -> (f64, f64) {
        head(&self.scaling, o)
    }

    /// Forward pass over a batch, caching what the backward pass needs: the scaled observations
    /// `S`, the pre-activations `Z1 = S W1^T + b1` (T x H) and the outputs `O = relu(Z1) W2^T + b2`.
    fn forward(&self, obs: &[[f64; 4]], ws: &mut Workspace) {
        let t_len = obs.len();
        let h = self.hidden;
        let w2 = self.w2();
        let b2 = self.b2();
        ws.s.clear();
        ws.s.extend(obs.iter().map(|o| self.scale_obs(o)));
        ws.out.clear();
        ws.out.resize(t_len, [0.0; 2]);
        ws.d_out.clear();
        ws.d_out.resize(t_len, [0.0; 2]);
        let layer = Layer { w1: self.w1(), b1: self.b1() };
        forward2(layer, &ws.s, [&w2[..h], &w2[h..]], &mut ws.out);
        for o in &mut ws.out {
            *o = [o[0] + b2[0], o[1] + b2[1]];
        }
    }

    /// `dL/dO` of step `t` for the loss `-w log pi(a | s) - eps H`, given the step's outputs:
    /// through the head `mean = mean_scale o0`, `std = std_scale softplus(o1) + std_floor`.
    /// Returns the step's `(logp, entropy, mu, sigma)` too.
    #[inline]
    fn head_grad(&self, o: [f64; 2], action: f64, w: f64, eps: f64) -> ([f64; 2], [f64; 4]) {
        let h = self.head_terms(o, action);
        (h.grad(w, eps), [h.logp, h.entropy, h.mu, h.sigma])
    }

    /// Everything of the head at one step that does not depend on the step's weight.
    #[inline]
    fn head_terms(&self, o: [f64; 2], action: f64) -> Head {
        head_terms(&self.scaling, o, action)
    }

    /// Backward pass from `ws.d_out` (`dL/dO` per step) into `grad` (layout of `theta`).
    fn backward(&self, ws: &mut Workspace, grad: &mut [f64]) {
        let h = self.hidden;
        let w2 = self.w2();
        let (gw1, rest) = grad.split_at_mut(4 * h);
        let (gb1, rest) = rest.split_at_mut(h);
        let (gw2, gb2) = rest.split_at_mut(2 * h);
        let (gw2a, gw2b) = gw2.split_at_mut(h);
        let mut b2 = [0.0; 2];
        backward2(
            Layer { w1: self.w1(), b1: self.b1() },
            &ws.s,
            &ws.d_out,
            [&w2[..h], &w2[h..]],
            gw1,
            gb1,
            [gw2a, gw2b],
            &mut b2,
        );
        gb2[..2].copy_from_slice(&b2);
    }

    /// The loss `L` of the module docs for one episode and its gradient with respect to every
    /// parameter (written into `grad`, layout of `theta`). Batched over the episode: one forward
    /// pass caching the pre-activations `Z1 = S W1^T + b1` (T x H) and outputs, then one
    /// backward pass.
    ///
    /// `obs`, `actions` and `weights` must have the same length, and `grad` the length of
    /// `theta` (else [`Error::HiddenSizeMismatch`]); all inputs must be finite.
    pub fn loss_and_grad(
        &self,
        obs: &[[f64; 4]],
        actions: &[f64],
        weights: &[f64],
        entropy_coef: f64,
        grad: &mut [f64],
        ws: &mut Workspace,
    ) -> Result<LossStats, Error> {
        let t_len = obs.len();
        if actions.len() != t_len || weights.len() != t_len || grad.len() != self.theta.len() {
            return Err(Error::HiddenSizeMismatch);
        }
        let finite = |v: &f64| v.is_finite();
        let all_finite = obs.iter().flatten().all(finite)
            && actions.iter().all(finite)
            && weights.iter().all(finite)
            && entropy_coef.is_finite();
        if !all_finite {
            return Err(Error::NonFiniteInput);
        }
        self.forward(obs, ws);
        let (mut loss, mut sum_mu, mut sum_sigma) = (0.0, 0.0, 0.0);
        for t in 0..t_len {
            let (d, [logp, entropy, mu, sigma]) = self.head_grad(ws.out[t], actions[t], weights[t], entropy_coef);
            loss += -weights[t] * logp - entropy_coef * entropy;
            sum_mu += mu;
            sum_sigma += sigma;
            ws.d_out[t] = d;
        }
        self.backward(ws, grad);
        let n = t_len.max(1) as f64;
        Ok(LossStats { loss, mean_mu: sum_mu / n, mean_sigma: sum_sigma / n })
    }

    /// `log pi(a_t | s_t)` of every step of a batch, into `out` (resized).
    pub fn log_probs(&self, obs: &[[f64; 4]], actions: &[f64], out: &mut Vec<f64>) {
        out.clear();
        out.extend(obs.iter().zip(actions).map(|(o, &a)| {
            let (mu, sigma) = self.distribution(o);
            gaussian_log_prob(a, mu, sigma)
        }));
    }

    /// PPO's clipped surrogate loss (Schulman et al. 2017) over a minibatch and its gradient:
    ///
    /// ```text
    /// r_t = exp(log pi(a_t | s_t) - logp_old_t)
    /// L   = -(1/N) sum_t min(r_t A_t, clip(r_t, 1 - clip, 1 + clip) A_t) - eps (1/N) sum_t H_t
    /// ```
    ///
    /// The gradient of the surrogate is `A_t r_t grad log pi` where the unclipped term is the
    /// minimum (`r_t A_t <= clip(r_t) A_t`) and 0 where the clipped one is: the VPG loss's
    /// backward pass with per-step weights `A_t r_t [active] / N`.
    #[allow(clippy::too_many_arguments)]
    pub fn ppo_loss_and_grad(
        &self,
        obs: &[[f64; 4]],
        actions: &[f64],
        logp_old: &[f64],
        advantages: &[f64],
        clip: f64,
        entropy_coef: f64,
        grad: &mut [f64],
        ws: &mut Workspace,
    ) -> Result<PpoStats, Error> {
        let n = obs.len();
        if actions.len() != n || logp_old.len() != n || advantages.len() != n || grad.len() != self.theta.len() {
            return Err(Error::HiddenSizeMismatch);
        }
        self.forward(obs, ws);
        let inv_n = 1.0 / n.max(1) as f64;
        let eps = entropy_coef * inv_n;
        let mut stats = PpoStats::default();
        for t in 0..n {
            let head = self.head_terms(ws.out[t], actions[t]);
            let (logp, entropy) = (head.logp, head.entropy);
            let ratio = libm::exp(logp - logp_old[t]);
            let a = advantages[t];
            let clipped = ratio.clamp(1.0 - clip, 1.0 + clip);
            let active = ratio * a <= clipped * a;
            let w = if active { a * ratio * inv_n } else { 0.0 };
            ws.d_out[t] = head.grad(w, eps);
            stats.loss -= (ratio * a).min(clipped * a) * inv_n + eps * entropy;
            stats.entropy += entropy * inv_n;
            stats.approx_kl += (logp_old[t] - logp) * inv_n;
            stats.clip_fraction += if active { 0.0 } else { inv_n };
        }
        if !stats.loss.is_finite() {
            return Err(Error::NonFiniteInput);
        }
        self.backward(ws, grad);
        Ok(stats)
    }

    /// The f32 inference policy with the same weights (rounded to f32). Errors with
    /// [`Error::HiddenSizeMismatch`] unless `H == hidden()`.
    pub fn to_policy<const H: usize>(&self) -> Result<Policy<H>, Error> {
        if self.hidden != H {
            return Err(Error::HiddenSizeMismatch);
        }
        let f = |v: &f64| *v as f32;
        let mut w1 = [[0.0f32; 4]; H];
        for (row, src) in w1.iter_mut().zip(self.w1().chunks_exact(4)) {
            *row = [f(&src[0]), f(&src[1]), f(&src[2]), f(&src[3])];
        }
        let mut b1 = [0.0f32; H];
        b1.iter_mut().zip(self.b1()).for_each(|(d, s)| *d = f(s));
        let mut w2 = [[0.0f32; H]; 2];
        let (w2_0, w2_1) = self.w2().split_at(H);
        w2[0].iter_mut().zip(w2_0).for_each(|(d, s)| *d = f(s));
        w2[1].iter_mut().zip(w2_1).for_each(|(d, s)| *d = f(s));
        let b2 = self.b2();
        Policy::from_parts(w1, b1, w2, [f(&b2[0]), f(&b2[1])], self.scaling)
    }

    /// True when every parameter is representable by the f32 inference (finite after rounding
    /// to f32): what a diverging run must keep to be deployable.
    pub fn is_f32_finite(&self) -> bool {
        self.theta.iter().all(|v| (*v as f32).is_finite())
    }
}

/// Adam (Kingma & Ba), as in Keras and PyTorch:
/// `m = b1 m + (1 - b1) g`, `v = b2 v + (1 - b2) g^2`,
/// `theta -= lr * (m / (1 - b1^t)) / (sqrt(v / (1 - b2^t)) + eps)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Adam<T: Scalar = f64> {
    /// Learning rate. Default 0.01 (the paper's).
    pub lr: f64,
    /// First-moment decay. Default 0.9.
    pub beta1: f64,
    /// Second-moment decay. Default 0.999.
    pub beta2: f64,
    /// Denominator epsilon. Default 1e-8.
    pub eps: f64,
    m: Vec<T>,
    v: Vec<T>,
    t: u64,
}

impl<T: Scalar> Adam<T> {
    /// Adam for `n` parameters with the given learning rate and the default betas and epsilon.
    pub fn new(n: usize, lr: f64) -> Self {
        Self { lr, beta1: 0.9, beta2: 0.999, eps: 1e-8, m: vec![T::ZERO; n], v: vec![T::ZERO; n], t: 0 }
    }

    /// Steps taken.
    pub fn steps(&self) -> u64 {
        self.t
    }

    /// Forget the moments (e.g. after re-initialising the network).
    pub fn reset(&mut self) {
        self.m.iter_mut().for_each(|x| *x = T::ZERO);
        self.v.iter_mut().for_each(|x| *x = T::ZERO);
        self.t = 0;
    }

    /// One update of `theta` with gradient `grad` (lengths must equal `n`; else
    /// [`Error::HiddenSizeMismatch`]; a non-finite gradient is rejected with
    /// [`Error::NonFiniteInput`] and nothing changes).
    pub fn step(&mut self, theta: &mut [T], grad: &[T]) -> Result<(), Error> {
        if theta.len() != self.m.len() || grad.len() != self.m.len() {
            return Err(Error::HiddenSizeMismatch);
        }
        if !grad.iter().all(|g| g.is_finite()) {
            return Err(Error::NonFiniteInput);
        }
        self.t += 1;
        let bc1 = 1.0 - libm::pow(self.beta1, self.t as f64);
        let bc2 = 1.0 - libm::pow(self.beta2, self.t as f64);
        let step = AdamStep { beta1: self.beta1, beta2: self.beta2, bc1, bc2, lr: self.lr, eps: self.eps };
        T::adam(theta, grad, &mut self.m, &mut self.v, step);
        Ok(())
    }
}
