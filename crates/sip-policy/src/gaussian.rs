//! The policy as every algorithm trains it (feature `train`): an [`Mlp`] on the features of an
//! input layout, and the Gaussian head over the motor voltage; its log-likelihood, the VPG and
//! PPO losses with their exact gradients, and its weight file ([`GaussianPolicy::to_network`]).
//!
//! ```text
//! f = features(s) .* obs_scale,  o = mlp(f)
//! mu = mean_scale o0,  sigma = std_scale softplus(o1) + std_floor          (V)
//! log pi(a | s) = -(a - mu)^2 / (2 sigma^2) - ln sigma - ln(2 pi) / 2
//! H = ln(sigma sqrt(2 pi e))
//! ```
//!
//! ## The VPG loss (the paper's Algorithm 1)
//! For an episode of `T` steps with sampled (unclipped) actions `a_t`, per-step weights `w_t`
//! (the normalised discounted returns) and entropy coefficient `eps`:
//! `L = - sum_t w_t log pi(a_t | s_t) - eps * sum_t H(pi(. | s_t))`. The paper writes
//! `L = -R . a~ + eps H`; minimising that would *lower* the entropy, the opposite of its stated
//! purpose ("to prevent the standard deviation from getting too small"), so the bonus enters
//! with a minus sign here: a positive `eps` raises exploration.
//!
//! ## The PPO loss (Schulman et al. 2017)
//! `r_t = exp(log pi(a_t | s_t) - logp_old_t)`,
//! `L = -(1/N) sum_t min(r_t A_t, clip(r_t, 1 - clip, 1 + clip) A_t) - eps (1/N) sum_t H_t`; its
//! gradient is `A_t r_t grad log pi` where the unclipped term is the minimum and 0 where the
//! clipped one is. The head's terms are computed in f64 whatever the network's scalar.
//!
//! Both losses evaluate the head over the whole minibatch in one vectorised kernel per loss
//! (compiled for the widest vector unit, as the network's kernels are; its `exp`, `log` and
//! `log1p` are [`crate::math`]'s, which have `libm`'s bits), then sum the per-sample terms in
//! sample order: the same bits as the sample-by-sample formulas, on every vector unit.

use crate::dispatch::widest;
use crate::file::{Dense, Network};
use crate::math;
use crate::mlp::{Mlp, MlpWorkspace, Scalar};
use crate::net::{Activation, GaussianHead, InputLayout};
use crate::{Error, InitScheme};
use rand::Rng;

const HALF_LN_2PI: f64 = 0.918_938_533_204_672_8;

/// `log N(a; mu, sigma)`, the log-likelihood every training path uses.
#[inline(always)]
pub fn gaussian_log_prob(a: f64, mu: f64, sigma: f64) -> f64 {
    log_prob_given_ln_sigma(a, mu, sigma, math::log(sigma))
}

/// [`gaussian_log_prob`] with `ln sigma` already at hand ([`distributions`]): the same bits.
#[inline(always)]
pub fn log_prob_given_ln_sigma(a: f64, mu: f64, sigma: f64, ln_sigma: f64) -> f64 {
    let z = (a - mu) / sigma;
    -0.5 * z * z - ln_sigma - HALF_LN_2PI
}

/// The head's distribution for a batch of outputs (`out`: `o0, o1` of each sample, one after
/// the other): `mu`, `sigma` and `ln sigma` of sample `t` into element `t` of each (which must
/// hold as many as there are samples). One vectorised pass; the bits of
/// [`GaussianHead::distribution`] and of [`crate::math::log`].
pub fn distributions(head: &GaussianHead, out: &[f64], mu: &mut [f64], sigma: &mut [f64], ln_sigma: &mut [f64]) {
    let (o, _) = out.as_chunks::<2>();
    distribution_columns(*head, o, mu, sigma, ln_sigma);
}

widest! {
    /// [`distributions`] on the widest vector unit.
    fn distribution_columns(head: GaussianHead, o: &[[f64; 2]], mu: &mut [f64], sigma: &mut [f64], ln_sigma: &mut [f64]) {
        for (((o, m), s), l) in o.iter().zip(mu.iter_mut()).zip(sigma.iter_mut()).zip(ln_sigma.iter_mut()) {
            (*m, *s) = head.distribution(*o);
            *l = math::log(*s);
        }
    }
}

/// Everything of the head at one step that does not depend on the step's weight.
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
    #[inline(always)]
    pub(crate) fn new(head: &GaussianHead, o: [f64; 2], action: f64) -> Self {
        let (mu, sigma) = head.distribution(o);
        let diff = action - mu;
        let inv_s = 1.0 / sigma;
        let zsc = diff * inv_s;
        let ln_s = math::log(sigma);
        Head {
            logp: -0.5 * zsc * zsc - ln_s - HALF_LN_2PI,
            entropy: ln_s + HALF_LN_2PI + 0.5,
            mu,
            sigma,
            zsc,
            inv_s,
            // d softplus / dz
            sig: 1.0 / (1.0 + math::exp(-o[1])),
            ms: head.mean_scale,
            ss: head.std_scale,
        }
    }

    /// `dL/dO` for the loss `-w log pi - eps H`:
    /// `dlogp/dmu = diff / sigma^2`, `dlogp/dsigma = diff^2 / sigma^3 - 1 / sigma`,
    /// `dH/dsigma = 1 / sigma`.
    #[inline(always)]
    pub(crate) fn grad(&self, w: f64, eps: f64) -> [f64; 2] {
        let dmu = -w * self.zsc * self.inv_s;
        let dsigma = -w * (self.zsc * self.zsc - 1.0) * self.inv_s - eps * self.inv_s;
        [dmu * self.ms, dsigma * self.ss * self.sig]
    }
}

/// Summary of one VPG loss evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LossStats {
    /// The loss `L`.
    pub loss: f64,
    /// Mean of `mu_t` over the episode, V.
    pub mean_mu: f64,
    /// Mean of `sigma_t` over the episode, V.
    pub mean_sigma: f64,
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

/// The trained policy: network, input layout, feature scales, head (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct GaussianPolicy<T: Scalar = f64> {
    /// The network (two outputs).
    pub net: Mlp<T>,
    /// What it sees of the state.
    pub inputs: InputLayout,
    /// Multiplies each feature (one per feature of `inputs`).
    pub obs_scale: Vec<f64>,
    /// The Gaussian head.
    pub head: GaussianHead,
}

impl<T: Scalar> GaussianPolicy<T> {
    /// A policy of `net` (two outputs, `inputs.len()` inputs); `HiddenSizeMismatch` unless the
    /// shapes agree, `InvalidWeights` for a head or scale that is not valid.
    pub fn new(net: Mlp<T>, inputs: InputLayout, obs_scale: Vec<f64>, head: GaussianHead) -> Result<Self, Error> {
        if net.outputs() != 2 || net.inputs() != inputs.len() || obs_scale.len() != inputs.len() {
            return Err(Error::HiddenSizeMismatch);
        }
        if !head.is_valid() || !obs_scale.iter().all(|v| v.is_finite()) {
            return Err(Error::InvalidWeights);
        }
        Ok(Self { net, inputs, obs_scale, head })
    }

    /// A fresh policy: `hidden` layers of `activation` (widths, first to last), an identity
    /// output layer of 2, weights by `scheme`, the output layer's multiplied by `output_gain`
    /// (1: as drawn; 0.01: first actions near 0 V with the initial spread, common for PPO).
    #[allow(clippy::too_many_arguments)]
    pub fn init<R: Rng + ?Sized>(
        inputs: InputLayout,
        hidden: &[usize],
        activation: Activation,
        scheme: InitScheme,
        output_gain: f64,
        obs_scale: Vec<f64>,
        head: GaussianHead,
        rng: &mut R,
    ) -> Result<Self, Error> {
        let mut widths = vec![inputs.len()];
        widths.extend_from_slice(hidden);
        widths.push(2);
        let net = Mlp::init(&widths, activation, scheme, output_gain, rng)?;
        Self::new(net, inputs, obs_scale, head)
    }

    /// A policy from its weight file (the f64 values rounded to `T`).
    pub fn from_network(n: &Network) -> Result<Self, Error> {
        let theta = n.layers.iter().flat_map(|l| l.w.iter().flatten().chain(&l.b).map(|v| T::from_f64(*v))).collect();
        let net = Mlp::new(n.widths(), n.layers.iter().map(|l| l.activation).collect(), theta)?;
        Self::new(net, n.inputs, n.obs_scale.clone(), n.head)
    }

    /// The weight file of this policy (every parameter exactly, as f64).
    pub fn to_network(&self) -> Network {
        Network {
            inputs: self.inputs,
            layers: self.net.to_dense(),
            obs_scale: self.obs_scale.clone(),
            head: self.head,
            task: None,
            sample_period_s: None,
            metadata: Default::default(),
        }
    }

    /// The scaled features of the state `s` (computed in f64, rounded once to `T`), appended
    /// to `out`.
    #[inline]
    pub fn features(&self, s: &[f64], out: &mut Vec<T>) {
        let mut f = [0.0f64; crate::net::MAX_FEATURES];
        self.inputs.features_f64(s, &mut f);
        out.extend(f[..self.inputs.len()].iter().zip(&self.obs_scale).map(|(v, k)| T::from_f64(v * k)));
    }

    /// [`GaussianPolicy::features`] into `out[..inputs.len()]`.
    #[inline]
    pub fn features_into(&self, s: &[f64], out: &mut [T]) {
        let mut f = [0.0f64; crate::net::MAX_FEATURES];
        self.inputs.features_f64(s, &mut f);
        for ((o, v), k) in out.iter_mut().zip(&f[..self.inputs.len()]).zip(&self.obs_scale) {
            *o = T::from_f64(v * k);
        }
    }

    /// `(mu, sigma)` for one sample's scaled features, V (the network one sample at a time:
    /// [`Mlp::forward_one`]).
    pub fn distribution(&self, features: &[T]) -> Result<(f64, f64), Error> {
        let mut o = [T::ZERO; 2];
        self.net.forward_one(features, &mut o)?;
        Ok(self.head.distribution([o[0].to_f64(), o[1].to_f64()]))
    }

    /// The mean action for one sample's scaled features, V: the first of
    /// [`GaussianPolicy::distribution`], without the standard deviation.
    pub fn mean(&self, features: &[T]) -> Result<f64, Error> {
        let mut o = [T::ZERO; 2];
        self.net.forward_one(features, &mut o)?;
        Ok(o[0].to_f64() * self.head.mean_scale)
    }

    /// True when every parameter is representable by the f32 inference (finite after rounding
    /// to f32): what a diverging run must keep to be deployable.
    pub fn is_f32_finite(&self) -> bool {
        self.net.theta.iter().all(|v| (v.to_f64() as f32).is_finite())
    }

    /// The policy of raw features that computes what this one computes on `(f - mean) / std`
    /// (the running normalisation of PPO and ARS folded in): `obs_scale <- obs_scale / std`
    /// and the first layer's biases `b <- b - W (mean obs_scale / std)`, in f64.
    pub fn fold_normalisation(&self, mean: &[f64], std: &[f64]) -> Self {
        let n = self.inputs.len();
        let scale: Vec<f64> = (0..n).map(|i| self.obs_scale[i] / std[i]).collect();
        let shift: Vec<f64> = (0..n).map(|i| mean[i] * scale[i]).collect();
        Self { net: self.net.fold_input_shift(&shift), obs_scale: scale, ..self.clone() }
    }

    /// The VPG loss of the module docs for one episode of scaled features (`n` rows) and its
    /// gradient with respect to every parameter (written into `grad`, the layout of
    /// `net.theta`): one batched forward pass, the head step by step, one backward pass.
    /// `actions` and `weights` have `n` values; every input must be finite.
    pub fn vpg_loss_and_grad(
        &self,
        features: &[T],
        actions: &[f64],
        weights: &[f64],
        entropy_coef: f64,
        grad: &mut [T],
        ws: &mut MlpWorkspace<T>,
    ) -> Result<LossStats, Error> {
        let n = actions.len();
        if features.len() != n * self.net.inputs() || weights.len() != n || grad.len() != self.net.num_params() {
            return Err(Error::HiddenSizeMismatch);
        }
        let finite = |v: &f64| v.is_finite();
        if !(actions.iter().all(finite) && weights.iter().all(finite) && entropy_coef.is_finite()) {
            return Err(Error::NonFiniteInput);
        }
        let mut cols = core::mem::take(ws.head());
        let out = self.net.forward(features, ws)?;
        let [o0, o1, d0, d1, term, mu, sigma] = columns(&mut cols, out);
        vpg_head(self.head, o0, o1, actions, weights, entropy_coef, [d0, d1, term, mu, sigma]);
        let (mut loss, mut sum_mu, mut sum_sigma) = (0.0, 0.0, 0.0);
        for t in 0..n {
            loss += term[t];
            sum_mu += mu[t];
            sum_sigma += sigma[t];
        }
        let mut d_out = core::mem::take(ws.d_out());
        interleave(d0, d1, &mut d_out);
        *ws.head() = cols;
        let result = self.net.backward(&d_out, ws, grad);
        *ws.d_out() = d_out;
        result?;
        let k = n.max(1) as f64;
        Ok(LossStats { loss, mean_mu: sum_mu / k, mean_sigma: sum_sigma / k })
    }

    /// PPO's clipped surrogate loss with an entropy bonus over a minibatch (module docs) and
    /// its gradient into `grad`. `features` holds `n` rows; `actions`, `logp_old` and
    /// `advantages` `n` values each.
    #[allow(clippy::too_many_arguments)]
    pub fn ppo_loss_and_grad(
        &self,
        features: &[T],
        actions: &[f64],
        logp_old: &[f64],
        advantages: &[f64],
        clip: f64,
        entropy_coef: f64,
        grad: &mut [T],
        ws: &mut MlpWorkspace<T>,
    ) -> Result<PpoStats, Error> {
        let n = actions.len();
        if features.len() != n * self.net.inputs() || logp_old.len() != n || advantages.len() != n {
            return Err(Error::HiddenSizeMismatch);
        }
        let mut cols = core::mem::take(ws.head());
        let out = self.net.forward(features, ws)?;
        let inv_n = 1.0 / n.max(1) as f64;
        let eps = entropy_coef * inv_n;
        let [o0, o1, d0, d1, loss, entropy, kl, clipped] = columns(&mut cols, out);
        let k = PpoTerms { clip, inv_n, eps };
        ppo_head(self.head, o0, o1, actions, logp_old, advantages, k, [d0, d1, loss, entropy, kl, clipped]);
        let mut stats = PpoStats::default();
        for t in 0..n {
            stats.loss -= loss[t];
            stats.entropy += entropy[t];
            stats.approx_kl += kl[t];
            stats.clip_fraction += clipped[t];
        }
        let mut d_out = core::mem::take(ws.d_out());
        interleave(d0, d1, &mut d_out);
        *ws.head() = cols;
        let result =
            if stats.loss.is_finite() { self.net.backward(&d_out, ws, grad) } else { Err(Error::NonFiniteInput) };
        *ws.d_out() = d_out;
        result.map(|()| stats)
    }
}

/// `cols` as `K` columns of the `n` samples of `out` (two outputs per sample): the first two
/// hold the outputs as f64, the rest are the kernel's to write.
fn columns<'a, T: Scalar, const K: usize>(cols: &'a mut Vec<f64>, out: &[T]) -> [&'a mut [f64]; K] {
    let n = out.len() / 2;
    cols.clear();
    cols.resize(K * n, 0.0);
    let mut it = cols.chunks_exact_mut(n.max(1));
    let c: [&mut [f64]; K] = core::array::from_fn(|_| it.next().map_or(&mut [][..], |c| &mut c[..n]));
    for (t, o) in out.chunks_exact(2).enumerate() {
        c[0][t] = o[0].to_f64();
        c[1][t] = o[1].to_f64();
    }
    c
}

/// `dL/dO` of every sample, `[d0[t], d1[t]]` one after the other, into `d_out`.
fn interleave<T: Scalar>(d0: &[f64], d1: &[f64], d_out: &mut Vec<T>) {
    d_out.clear();
    d_out.extend(d0.iter().zip(d1).flat_map(|(a, b)| [T::from_f64(*a), T::from_f64(*b)]));
}

/// PPO's settings of one minibatch's head.
#[derive(Clone, Copy)]
struct PpoTerms {
    clip: f64,
    inv_n: f64,
    eps: f64,
}

widest! {
    /// VPG's head per sample: `dL/dO` into `out[0..2]`, `-w log pi - eps H` into `out[2]`, the
    /// mean and the standard deviation into `out[3..5]`.
    fn vpg_head(head: GaussianHead, o0: &[f64], o1: &[f64], a: &[f64], w: &[f64], eps: f64, out: [&mut [f64]; 5]) {
        let [d0, d1, term, mu, sigma] = out;
        let n = o0.len();
        let (o1, a, w, d0, d1, term, mu, sigma) =
            (&o1[..n], &a[..n], &w[..n], &mut d0[..n], &mut d1[..n], &mut term[..n], &mut mu[..n], &mut sigma[..n]);
        for t in 0..n {
            let h = Head::new(&head, [o0[t], o1[t]], a[t]);
            [d0[t], d1[t]] = h.grad(w[t], eps);
            term[t] = -w[t] * h.logp - eps * h.entropy;
            mu[t] = h.mu;
            sigma[t] = h.sigma;
        }
    }
}

widest! {
    /// PPO's head per sample (the module docs' loss): `dL/dO` into `out[0..2]`, then the terms
    /// of the loss, the mean entropy, the approximate KL and the clip fraction.
    fn ppo_head(
        head: GaussianHead,
        o0: &[f64],
        o1: &[f64],
        a: &[f64],
        logp_old: &[f64],
        adv: &[f64],
        k: PpoTerms,
        out: [&mut [f64]; 6],
    ) {
        let [d0, d1, loss, entropy, kl, clipped] = out;
        let n = o0.len();
        let (o1, a, logp_old, adv) = (&o1[..n], &a[..n], &logp_old[..n], &adv[..n]);
        let (d0, d1, loss, entropy, kl, clipped) =
            (&mut d0[..n], &mut d1[..n], &mut loss[..n], &mut entropy[..n], &mut kl[..n], &mut clipped[..n]);
        let (lo, hi) = (1.0 - k.clip, 1.0 + k.clip);
        for t in 0..n {
            let h = Head::new(&head, [o0[t], o1[t]], a[t]);
            let ratio = math::exp(h.logp - logp_old[t]);
            let at = adv[t];
            // `f64::clamp`'s comparisons, without its check of the bounds.
            let c = if ratio < lo {
                lo
            } else if ratio > hi {
                hi
            } else {
                ratio
            };
            let active = ratio * at <= c * at;
            let w = if active { at * ratio * k.inv_n } else { 0.0 };
            [d0[t], d1[t]] = h.grad(w, k.eps);
            loss[t] = (ratio * at).min(c * at) * k.inv_n + k.eps * h.entropy;
            entropy[t] = h.entropy * k.inv_n;
            kl[t] = (logp_old[t] - h.logp) * k.inv_n;
            clipped[t] = if active { 0.0 } else { k.inv_n };
        }
    }
}

impl GaussianPolicy<f64> {
    /// The policy of explicit layers (f64, the weight file's form), as a training policy.
    pub fn from_layers(
        inputs: InputLayout,
        layers: &[Dense],
        obs_scale: Vec<f64>,
        head: GaussianHead,
    ) -> Result<Self, Error> {
        let n = Network {
            inputs,
            layers: layers.to_vec(),
            obs_scale,
            head,
            task: None,
            sample_period_s: None,
            metadata: Default::default(),
        };
        Self::from_network(&n)
    }
}
