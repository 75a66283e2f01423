//! What the algorithms share, in one place: seed streams, returns and their normalisation,
//! running observation statistics, GAE and PPO's minibatch schedule, gradient clipping, and
//! when a batch is worth validating.

use crate::train::config::PpoConfig;
use rand::Rng;
use sip_dynamics::SipRng;
use sip_policy::mlp::Scalar;

/// A generator seed derived from the run seed and a stream tag (SplitMix64 finaliser).
pub fn derive_seed(seed: u64, tag: u64) -> u64 {
    let mut z = seed ^ tag.wrapping_mul(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The seed streams of a run (tags of [`derive_seed`]); each generator draws from its own.
pub mod stream {
    /// Network initialisation (and VPG's restarts).
    pub const INIT: u64 = 1;
    /// The training environments (plants, initial states, disturbances).
    pub const ENVS: u64 = 2;
    /// Action noise.
    pub const ACTIONS: u64 = 3;
    /// PPO's minibatch shuffles.
    pub const SHUFFLE: u64 = 5;
    /// ARS's perturbation directions.
    pub const DIRECTIONS: u64 = 6;
    /// The gate's validation episodes (disjoint from training's and from `sip eval`'s).
    pub const GATE: u64 = 77;
    /// The post-training balance test's initial states.
    pub const EVALUATION: u64 = 99;
}

/// Discounted returns `R_t = r_t + gamma R_{t+1}` of `rewards`, into `out` (resized).
pub fn discounted_returns(rewards: &[f64], gamma: f64, out: &mut Vec<f64>) {
    out.clear();
    out.resize(rewards.len(), 0.0);
    let mut acc = 0.0;
    for t in (0..rewards.len()).rev() {
        acc = rewards[t] + gamma * acc;
        out[t] = acc;
    }
}

/// Normalise `v` in place to zero mean and unit (population) std: `(v - mean) / (std + eps)`.
/// An empty or constant vector gives zeros.
pub fn normalise(v: &mut [f64], eps: f64) {
    if v.is_empty() {
        return;
    }
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|r| (r - mean) * (r - mean)).sum::<f64>() / n;
    let denom = var.sqrt() + eps;
    for r in v.iter_mut() {
        *r = (*r - mean) / denom;
    }
}

/// Running mean and variance of observation vectors (Chan et al.'s parallel update, merged in
/// a fixed order), of any dimension.
#[derive(Debug, Clone, PartialEq)]
pub struct ObsNorm {
    count: f64,
    mean: Vec<f64>,
    m2: Vec<f64>,
}

impl ObsNorm {
    /// Statistics of `dim`-dimensional observations, none seen yet.
    pub fn new(dim: usize) -> Self {
        Self { count: 0.0, mean: vec![0.0; dim], m2: vec![0.0; dim] }
    }

    /// Observations seen.
    pub fn count(&self) -> f64 {
        self.count
    }

    /// Add a batch of observations (`rows` of the dimension, one after the other).
    pub fn update(&mut self, rows: &[f64]) {
        let d = self.mean.len();
        if rows.len() < d || d == 0 {
            return;
        }
        let batch = rows.chunks_exact(d);
        let n = batch.len() as f64;
        let mut mean = vec![0.0; d];
        for o in batch.clone() {
            for i in 0..d {
                mean[i] += o[i];
            }
        }
        mean.iter_mut().for_each(|m| *m /= n);
        let mut m2 = vec![0.0; d];
        for o in batch {
            for i in 0..d {
                m2[i] += (o[i] - mean[i]) * (o[i] - mean[i]);
            }
        }
        let total = self.count + n;
        for i in 0..d {
            let dm = mean[i] - self.mean[i];
            self.mean[i] += dm * n / total;
            self.m2[i] += m2[i] + dm * dm * self.count * n / total;
        }
        self.count = total;
    }

    /// The mean.
    pub fn mean(&self) -> Vec<f64> {
        self.mean.clone()
    }

    /// The standard deviation (at least 1e-6 of the unit, so that a constant component is not
    /// divided by zero).
    pub fn std(&self) -> Vec<f64> {
        let c = self.count.max(1.0);
        self.m2.iter().map(|m| (m / c).sqrt().max(1e-6)).collect()
    }
}

/// One environment's rollout as GAE needs it: per step the reward, `V(s_t)`, the value that
/// continues the return after the step (0 after a failure) and whether the episode ended.
pub(crate) struct Trajectory<'a> {
    pub(crate) rewards: &'a [f64],
    pub(crate) values: &'a [f64],
    pub(crate) next_value: &'a [f64],
    pub(crate) done: &'a [bool],
}

/// GAE advantages and returns of one environment's rollout, appended to `adv` and `ret`:
/// `delta_t = r_t + gamma V' - V(s_t)`, `A_t = delta_t + gamma lambda A_{t+1}` within an
/// episode, returns `A_t + V(s_t)`.
pub(crate) fn gae(tr: Trajectory<'_>, gamma: f64, lambda: f64, adv: &mut Vec<f64>, ret: &mut Vec<f64>) {
    let n = tr.rewards.len();
    let start = adv.len();
    adv.resize(start + n, 0.0);
    ret.resize(start + n, 0.0);
    let mut next_adv = 0.0;
    for t in (0..n).rev() {
        let delta = tr.rewards[t] + gamma * tr.next_value[t] - tr.values[t];
        // The advantage does not carry across the end of an episode.
        let carry = if tr.done[t] { 0.0 } else { gamma * lambda * next_adv };
        let a = delta + carry;
        adv[start + t] = a;
        ret[start + t] = a + tr.values[t];
        next_adv = a;
    }
}

/// The rollout's per-step columns that PPO's minibatches draw from (the features stay with the
/// caller).
#[derive(Default)]
pub(crate) struct Columns {
    pub(crate) actions: Vec<f64>,
    pub(crate) logp: Vec<f64>,
    pub(crate) adv: Vec<f64>,
    pub(crate) ret: Vec<f64>,
}

impl Columns {
    /// Append one environment's rollout: its actions and log-likelihoods, and the advantages and
    /// returns of its trajectory by GAE with `p`'s gamma and lambda.
    pub(crate) fn push_lane(&mut self, actions: &[f64], logp: &[f64], tr: Trajectory<'_>, p: &PpoConfig) {
        self.actions.extend_from_slice(actions);
        self.logp.extend_from_slice(logp);
        gae(tr, p.gamma, p.gae_lambda, &mut self.adv, &mut self.ret);
    }

    fn clear(&mut self) {
        self.actions.clear();
        self.logp.clear();
        self.adv.clear();
        self.ret.clear();
    }
}

/// PPO's update schedule: `epochs` passes, each over a fresh shuffle of the rollout's `n` steps
/// in `minibatches` minibatches; `step` gets each minibatch's indices and its columns (the
/// advantages normalised per minibatch when `normalize_advantages`). Stops at `step`'s first
/// error.
pub(crate) fn for_each_minibatch(
    all: &Columns,
    p: &PpoConfig,
    rng: &mut SipRng,
    mut step: impl FnMut(&[usize], &Columns) -> Result<(), ()>,
) -> Result<(), ()> {
    let n = all.actions.len();
    let mb = (n / p.minibatches as usize).max(1);
    let mut idx: Vec<usize> = (0..n).collect();
    let mut m = Columns::default();
    for _ in 0..p.epochs {
        shuffle(&mut idx, rng);
        for chunk in idx.chunks_exact(mb) {
            m.clear();
            for &i in chunk {
                m.actions.push(all.actions[i]);
                m.logp.push(all.logp[i]);
                m.adv.push(all.adv[i]);
                m.ret.push(all.ret[i]);
            }
            if p.normalize_advantages {
                normalise(&mut m.adv, 1e-8);
            }
            step(chunk, &m)?;
        }
    }
    Ok(())
}

/// Append the rows `idx` of `rows` (rows of `width` elements, one after the other) to `out`, in
/// the order of `idx`. The widths of sip's input layouts (4, 5, 6 and 8 features) copy as arrays
/// of a known length, without a call to `memcpy` per row.
pub(crate) fn gather_rows<T: Copy>(rows: &[T], width: usize, idx: &[usize], out: &mut Vec<T>) {
    fn fixed<T: Copy, const N: usize>(rows: &[T], idx: &[usize], out: &mut Vec<T>) {
        let (rows, _) = rows.as_chunks::<N>();
        out.reserve(idx.len() * N);
        for &i in idx {
            out.extend_from_slice(&rows[i]);
        }
    }
    match width {
        4 => fixed::<T, 4>(rows, idx, out),
        5 => fixed::<T, 5>(rows, idx, out),
        6 => fixed::<T, 6>(rows, idx, out),
        8 => fixed::<T, 8>(rows, idx, out),
        _ => {
            for &i in idx {
                out.extend_from_slice(&rows[i * width..(i + 1) * width]);
            }
        }
    }
}

/// Shuffle `idx` in place (Fisher-Yates with the run's own generator).
fn shuffle(idx: &mut [usize], rng: &mut SipRng) {
    for i in (1..idx.len()).rev() {
        let j = rng.random_range(0..=i);
        idx.swap(i, j);
    }
}

/// Clip two gradients each to global norm `max` (0: no clip); returns both norms before. Each
/// norm is summed in f64, element after element; the two sequences of dependent additions are
/// interleaved, so each waits half as long.
pub(crate) fn clip_norms<T: Scalar>(a: &mut [T], b: &mut [T], max: f64) -> (f64, f64) {
    let sq = |v: &T| v.to_f64() * v.to_f64();
    let both = a.len().min(b.len());
    let (mut sa, mut sb) = (0.0, 0.0);
    for (x, y) in a[..both].iter().zip(&b[..both]) {
        sa += sq(x);
        sb += sq(y);
    }
    for x in &a[both..] {
        sa += sq(x);
    }
    for y in &b[both..] {
        sb += sq(y);
    }
    let (na, nb) = (sa.sqrt(), sb.sqrt());
    scale_to(a, na, max);
    scale_to(b, nb, max);
    (na, nb)
}

/// Scale `g`, of norm `norm`, to norm `max` where `0 < max < norm`.
fn scale_to<T: Scalar>(g: &mut [T], norm: f64, max: f64) {
    if max > 0.0 && norm > max {
        let k = T::from_f64(max / norm);
        g.iter_mut().for_each(|v| *v *= k);
    }
}

/// Is a validation worth running after a batch of `total` training episodes of which `failed`
/// failed? At least one ended and at most a quarter failed.
pub(crate) fn worth_validating(failed: usize, total: usize) -> bool {
    total > 0 && 4 * failed <= total
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every width's rows arrive whole and in the order asked, repeats included, after what
    /// `out` held.
    #[test]
    fn gather_rows_appends_the_rows_in_the_order_asked_at_every_width() {
        for width in [1usize, 3, 4, 5, 6, 8, 9] {
            let rows: Vec<f32> = (0..7 * width).map(|v| v as f32).collect();
            let idx = [6usize, 0, 3, 3, 1];
            let mut out = vec![-1.0f32];
            gather_rows(&rows, width, &idx, &mut out);
            let mut want = vec![-1.0f32];
            for &i in &idx {
                want.extend((0..width).map(|j| (i * width + j) as f32));
            }
            assert_eq!(out, want, "width {width}");
        }
    }

    /// Both norms are the element-after-element f64 sums, whichever gradient is longer, and
    /// each gradient is scaled to `max` only where its norm exceeds it.
    #[test]
    fn clip_norms_sums_each_gradient_in_order_and_scales_only_the_long_ones() {
        let grad = |n: usize, s: f32| (0..n).map(|i| s * (i as f32 * 0.37).sin()).collect::<Vec<f32>>();
        for (na, nb) in [(7usize, 3usize), (3, 7), (5, 5), (0, 4)] {
            let (a0, b0) = (grad(na, 0.9), grad(nb, 0.05));
            let seq = |g: &[f32]| {
                let mut s = 0.0f64;
                for v in g {
                    s += f64::from(*v) * f64::from(*v);
                }
                s.sqrt()
            };
            let (mut a, mut b) = (a0.clone(), b0.clone());
            let (x, y) = clip_norms(&mut a, &mut b, 0.5);
            assert_eq!((x.to_bits(), y.to_bits()), (seq(&a0).to_bits(), seq(&b0).to_bits()), "{na} {nb}");
            let k = (0.5 / x) as f32;
            let want: Vec<f32> = if x > 0.5 { a0.iter().map(|v| v * k).collect() } else { a0.clone() };
            assert_eq!(a, want);
            assert_eq!(b, b0, "a norm under max is left alone");
        }
    }

    #[test]
    fn the_running_statistics_equal_the_direct_computation_over_all_batches() {
        let batches: Vec<Vec<f64>> = (0..5)
            .map(|b| (0..(10 + b)).flat_map(|i| [i as f64, (i * b) as f64 * 0.1, 1.0, -(b as f64)]).collect())
            .collect();
        let mut norm = ObsNorm::new(4);
        batches.iter().for_each(|b| norm.update(b));
        let all: Vec<f64> = batches.concat();
        let rows = all.len() / 4;
        for i in 0..4 {
            let m = (0..rows).map(|r| all[4 * r + i]).sum::<f64>() / rows as f64;
            let v = (0..rows).map(|r| (all[4 * r + i] - m).powi(2)).sum::<f64>() / rows as f64;
            assert!((norm.mean()[i] - m).abs() < 1e-12);
            assert!((norm.std()[i] - v.sqrt().max(1e-6)).abs() < 1e-12);
        }
        assert_eq!(norm.count(), rows as f64);
    }

    #[test]
    fn gae_with_lambda_one_is_the_discounted_return_and_stops_at_episode_ends() {
        let rewards = [1.0, 2.0, 3.0, 4.0];
        let values = [0.0; 4];
        let next = [0.0; 4];
        let done = [false, true, false, false];
        let (mut adv, mut ret) = (Vec::new(), Vec::new());
        gae(
            Trajectory { rewards: &rewards, values: &values, next_value: &next, done: &done },
            0.5,
            1.0,
            &mut adv,
            &mut ret,
        );
        assert_eq!(adv, vec![1.0 + 0.5 * 2.0, 2.0, 3.0 + 0.5 * 4.0, 4.0]);
        assert_eq!(ret, adv);
    }
}
