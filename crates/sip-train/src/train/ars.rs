//! Augmented Random Search, V2-t (Mania, Guy and Recht 2018, "Simple random search provides a
//! competitive approach to reinforcement learning"), a leaf of the one loop ([`super::run`]).
//!
//! The policy is deterministic: the mean action, either linear in the normalised state
//! (`u = mean_scale m . (s - mu) / sigma`, no bias, as in the ARS paper), the n-H-2 network's mean
//! output, or that network made odd (`mean(-s) = -mean(s)`, the plant's symmetry: mirrored pairs
//! of units, [`ArsPolicy::OddMlp`], the default recipe's); `n` is the plant's state, 4 for the
//! single pendulum and 6 for the double. Each iteration:
//! 1. `directions` perturbations `delta_k ~ N(0, I)` of the parameters; each direction is tried
//!    as `theta + noise delta_k` and `theta - noise delta_k` on the same episode (the same plant
//!    draw, initial state and disturbances: common random numbers), in parallel (rayon);
//! 2. the `top` directions by `max(r+, r-)` are kept, and
//!    `theta += step / (top sigma_R) sum_k (r+_k - r-_k) delta_k`, with `sigma_R` the std of the
//!    `2 top` returns used;
//! 3. (V2) the running std of every state visited updates the normalisation `sigma` (before the
//!    first update: the reset distribution's std); `mu` is the running mean only with
//!    `center_states` (the ARS paper's choice), else the origin, the plant's symmetry point.
//!
//! The gate ([`super::gate`]) validates `theta` after an iteration in which at least three
//! quarters of the episodes survived. A linear policy is saved as the n-8-2 network that
//! computes it exactly (two ReLU units `relu(z)` and `relu(-z)` whose difference is `z`; six
//! units unused), so every exporter and the deploy loop take it unchanged.

use crate::Error;
use crate::task::TaskSpec;
use crate::task::env::MAX_STATE;
use crate::task::{PlantConfig, TrainEnv};
use crate::train::common::{ObsNorm, derive_seed, stream, worth_validating};
use crate::train::config::{ArsConfig, ArsPolicy, TrainConfig};
use crate::train::learner::{Batch, Diverged, Episode, Learner};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use sip_dynamics::SipRng;
use sip_policy::GaussianHead;
use sip_policy::file::{Dense, Network};
use sip_policy::gaussian::GaussianPolicy;
use sip_policy::net::{Activation, InputLayout};

/// Hidden units of the network a linear policy is saved as.
pub const LINEAR_HIDDEN: usize = 8;

/// The std of the saved policy's Gaussian (unused by the deterministic policy; deployment takes
/// the mean), V.
const SAVED_STD: f64 = 0.1;

/// `softplus^-1(y) = ln(e^y - 1)`.
fn inv_softplus(y: f64) -> f64 {
    (y.exp() - 1.0).ln()
}

/// The parameters ARS searches and how they become a policy.
#[derive(Debug, Clone)]
enum Params {
    /// `u = mean_scale m . n` on the normalised state `n` (one weight per state component).
    Linear(Vec<f64>),
    /// The network's mean path (`W1`, `b1`, `W2` row 0, `b2[0]`) inside a [`GaussianPolicy`];
    /// with `odd`, only its first half of hidden units is searched and the second half mirrors
    /// it ([`mirror`]).
    Mlp { p: GaussianPolicy, odd: bool },
}

/// The inputs and hidden units of the n-H-2 network.
fn shape(p: &GaussianPolicy) -> (usize, usize) {
    let w = p.net.widths();
    (w[0], w[1])
}

/// The indices of `theta` ARS searches (its layout: `W1` H x n row-major, `b1`, `W2` 2 x H,
/// `b2`): the mean path (`W1`, `b1`, the mean row of `W2`, its bias), or with `odd` the first
/// `H/2` units' rows of `W1`, biases and output weights (the rest follows by [`mirror`]).
fn mlp_indices((n, h): (usize, usize), odd: bool) -> impl Iterator<Item = usize> {
    let k = h / 2;
    let [a, b, c] = if odd {
        [0..n * k, n * h..n * h + k, (n + 1) * h..(n + 1) * h + k]
    } else {
        [0..(n + 1) * h, (n + 1) * h..(n + 2) * h, (n + 3) * h..(n + 3) * h + 1]
    };
    a.chain(b).chain(c)
}

/// Make the mean path odd: unit `k + j` (`k = H/2`) is unit `j` with its input weights and its
/// output weight negated and the same bias, and the output bias is 0, so that each pair adds
/// `v (relu(w.s + b) - relu(-w.s + b))`, an odd function of `s`, and the mean is
/// `mean(-s) = -mean(s)`: the plant's own symmetry (the EOM are odd in `(x, alpha, V)`), which a
/// free network breaks with a voltage bias and a cart that sits off centre.
fn mirror(p: &mut GaussianPolicy) {
    let (n, h) = shape(p);
    let k = h / 2;
    let t = &mut p.net.theta;
    for j in 0..k {
        for i in 0..n {
            t[n * (k + j) + i] = -t[n * j + i];
        }
        t[n * h + k + j] = t[n * h + j];
        t[(n + 1) * h + k + j] = -t[(n + 1) * h + j];
    }
    t[(n + 3) * h] = 0.0;
}

impl Params {
    fn len(&self) -> usize {
        match self {
            Params::Linear(m) => m.len(),
            Params::Mlp { p, odd: true } => {
                let (n, h) = shape(p);
                (n + 2) * (h / 2)
            }
            Params::Mlp { p, odd: false } => {
                let (n, h) = shape(p);
                (n + 2) * h + 1
            }
        }
    }

    fn perturbed(&self, delta: &[f64], k: f64) -> Params {
        match self {
            Params::Linear(m) => Params::Linear(m.iter().zip(delta).map(|(m, d)| m + k * d).collect()),
            Params::Mlp { p, odd } => {
                let mut q = p.clone();
                for (d, i) in delta.iter().zip(mlp_indices(shape(p), *odd)) {
                    q.net.theta[i] += k * d;
                }
                if *odd {
                    mirror(&mut q);
                }
                Params::Mlp { p: q, odd: *odd }
            }
        }
    }

    fn step(&mut self, g: &[f64]) {
        match self {
            Params::Linear(m) => m.iter_mut().zip(g).for_each(|(m, g)| *m += g),
            Params::Mlp { p, odd } => {
                for (d, i) in g.iter().zip(mlp_indices(shape(p), *odd)) {
                    p.net.theta[i] += d;
                }
                if *odd {
                    mirror(p);
                }
            }
        }
    }

    /// The mean action (V, unclipped) for the normalised state `n`.
    #[inline]
    fn action(&self, n: &[f64], mean_scale: f64) -> f64 {
        match self {
            // Summed in state order, left to right.
            Params::Linear(m) => mean_scale * m.iter().zip(n).skip(1).fold(m[0] * n[0], |z, (m, n)| z + m * n),
            Params::Mlp { p, .. } => {
                let mut f = [0.0; MAX_STATE];
                let f = &mut f[..n.len()];
                p.features_into(n, f);
                p.mean(f).unwrap_or(f64::NAN)
            }
        }
    }

    fn is_finite(&self) -> bool {
        match self {
            Params::Linear(m) => m.iter().all(|v| v.is_finite() && (*v as f32).is_finite()),
            Params::Mlp { p, .. } => p.is_f32_finite(),
        }
    }

    /// The policy of raw observations that computes this one exactly (normalisation folded);
    /// `None` when a parameter is not finite.
    fn deployable(&self, inputs: InputLayout, norm: &Norm, head: GaussianHead) -> Option<GaussianPolicy> {
        let p = match self {
            Params::Linear(m) => {
                let (h, n) = (LINEAR_HIDDEN, m.len());
                let mut w1 = vec![vec![0.0; n]; h];
                w1[0] = m.clone();
                w1[1] = m.iter().map(|v| -v).collect();
                let mut w2 = vec![vec![0.0; h], vec![0.0; h]];
                w2[0][0] = 1.0;
                w2[0][1] = -1.0;
                let b2 = vec![0.0, inv_softplus((SAVED_STD - head.std_floor).max(1e-3) / head.std_scale)];
                let layers = [
                    Dense { w: w1, b: vec![0.0; h], activation: Activation::Relu },
                    Dense { w: w2, b: b2, activation: Activation::Identity },
                ];
                &GaussianPolicy::from_layers(inputs, &layers, vec![1.0; n], head).ok()?
            }
            Params::Mlp { p, .. } => p,
        };
        let f = p.fold_normalisation(&norm.0, &norm.1);
        f.is_f32_finite().then_some(f)
    }
}

/// One episode of a deterministic policy: its summary and the raw observations it saw (for
/// the normalisation).
struct Run {
    episode: Episode,
    states: Vec<f64>,
}

/// The normalisation of the states: their mean and std, per component.
type Norm = (Vec<f64>, Vec<f64>);

/// No normalisation of `n` components.
fn identity(n: usize) -> Norm {
    (vec![0.0; n], vec![1.0; n])
}

/// One episode of `params` from the environment seeded `seed`.
#[allow(clippy::too_many_arguments)]
fn episode(
    cfg: &TrainConfig,
    task: &dyn TaskSpec,
    plant: &PlantConfig,
    seed: u64,
    trial: u32,
    params: &Params,
    norm: &Norm,
    keep_states: bool,
) -> Option<Run> {
    let len = plant.state_len();
    let mut env = TrainEnv::new(plant, seed).ok()?;
    let mut rng = SipRng::seed_from_u64(seed);
    let mut o = [0.0; MAX_STATE];
    env.begin(|env, obs| task.start(cfg, env, obs, &mut rng, trial), &mut o).ok()?;
    let (mut ret, mut abs_v) = (0.0, 0.0);
    let mut states = Vec::new();
    let mut n = [0.0; MAX_STATE];
    loop {
        if keep_states {
            states.extend_from_slice(&o[..len]);
        }
        for ((n, o), (m, s)) in n.iter_mut().zip(&o[..len]).zip(norm.0.iter().zip(&norm.1)) {
            *n = (o - m) / s;
        }
        let a = params.action(&n[..len], cfg.mean_scale);
        let step = env.step(a, &cfg.reward, &mut o).ok()?;
        ret += step.reward;
        abs_v += step.voltage.abs();
        if step.terminated || step.truncated {
            let length = env.steps();
            let episode = Episode {
                length,
                failed: step.terminated,
                ret,
                mean_abs_v: abs_v / length.max(1) as f64,
                mean_std: 0.0,
            };
            return Some(Run { episode, states });
        }
    }
}

/// The ARS learner.
pub struct Ars {
    cfg: TrainConfig,
    task: &'static dyn TaskSpec,
    a: ArsConfig,
    plant: PlantConfig,
    params: Params,
    obs_norm: ObsNorm,
    rng: SipRng,
    iteration: u64,
    // The last iteration: its directions, the normalisation it ran with, its episodes.
    deltas: Vec<Vec<f64>>,
    norm: Norm,
    results: Vec<(Run, Run)>,
}

impl Ars {
    /// A learner for a validated configuration.
    pub fn new(cfg: &TrainConfig, a: ArsConfig, task: &'static dyn TaskSpec) -> Result<Self, Error> {
        cfg.validate()?;
        a.validate()?;
        let plant = task.plant(cfg, 0);
        let len = plant.state_len();
        let params = match a.policy {
            // ARS starts linear policies at zero.
            ArsPolicy::Linear => Params::Linear(vec![0.0; len]),
            ArsPolicy::Mlp | ArsPolicy::OddMlp => {
                let mut init = SipRng::seed_from_u64(derive_seed(cfg.seed, stream::INIT));
                // ARS normalises the states itself: the network sees them unscaled.
                let mut p: GaussianPolicy = crate::task::policy(task, cfg, &mut init)?;
                p.obs_scale = vec![1.0; len];
                let odd = a.policy == ArsPolicy::OddMlp;
                if odd {
                    let shape = task.policy_shape(cfg);
                    if shape.hidden.len() != 1 || !shape.hidden[0].is_multiple_of(2) {
                        return Err(Error::config(
                            "hidden",
                            "algo.policy = \"odd_mlp\" needs one hidden layer of an even width (its units come in pairs)",
                        ));
                    }
                    if !matches!(task.info().inputs, InputLayout::State | InputLayout::DipState) {
                        return Err(Error::config(
                            "algo.policy",
                            "\"odd_mlp\" needs a state input layout (a task whose inputs are odd in the state)",
                        ));
                    }
                    if a.center_states {
                        return Err(Error::config(
                            "algo.center_states",
                            "must be false with policy = \"odd_mlp\" (a centre other than the origin breaks the symmetry)",
                        ));
                    }
                    mirror(&mut p);
                }
                Params::Mlp { p, odd }
            }
        };
        Ok(Self {
            cfg: cfg.clone(),
            task,
            a,
            plant,
            params,
            obs_norm: ObsNorm::new(len),
            rng: SipRng::seed_from_u64(derive_seed(cfg.seed, stream::DIRECTIONS)),
            iteration: 0,
            deltas: Vec::new(),
            norm: identity(len),
            results: Vec::new(),
        })
    }

    fn normalisation(&self) -> Norm {
        let len = self.plant.state_len();
        if !self.a.normalize_states {
            return identity(len);
        }
        let (mean, std) = if self.obs_norm_ready() {
            (self.obs_norm.mean().to_vec(), self.obs_norm.std().to_vec())
        } else {
            // Before any state is seen: the reset distribution's (uniform) mean and std.
            let (lo, hi) = self.plant.reset_box();
            let std = (0..len).map(|i| if hi[i] > lo[i] { (hi[i] - lo[i]) / 12f64.sqrt() } else { 1.0 }).collect();
            ((0..len).map(|i| 0.5 * (lo[i] + hi[i])).collect(), std)
        };
        (if self.a.center_states { mean } else { vec![0.0; len] }, std)
    }

    fn obs_norm_ready(&self) -> bool {
        self.obs_norm.std().iter().all(|s| *s > 1e-6) && self.obs_norm.mean().iter().all(|m| m.is_finite())
    }
}

impl Learner for Ars {
    fn initial_policy(&self) -> Result<Network, Error> {
        self.params
            .deployable(self.task.info().inputs, &identity(self.plant.state_len()), self.cfg.head())
            .map(|p| p.to_network())
            .ok_or_else(|| Error::config("ars", "the initial policy is not finite"))
    }

    fn collect(&mut self, trial: u32) -> Result<Batch, Diverged> {
        let a = self.a;
        self.norm = self.normalisation();
        let n = self.params.len();
        self.deltas =
            (0..a.directions).map(|_| (0..n).map(|_| StandardNormal.sample(&mut self.rng)).collect()).collect();
        let base = derive_seed(self.cfg.seed, stream::ENVS);
        let seeds: Vec<u64> =
            (0..a.directions as u64).map(|k| base.wrapping_add(self.iteration * a.directions as u64 + k)).collect();
        self.iteration += 1;
        let (cfg, task, plant, params, norm) = (&self.cfg, self.task, &self.plant, &self.params, &self.norm);
        let keep = a.normalize_states;
        let results: Vec<Option<(Run, Run)>> = self
            .deltas
            .par_iter()
            .zip(&seeds)
            .map(|(d, &seed)| {
                // Both signs on the same episode (common random numbers).
                let run = |k: f64| episode(cfg, task, plant, seed, trial, &params.perturbed(d, k), norm, keep);
                Some((run(a.noise)?, run(-a.noise)?))
            })
            .collect();
        self.results = results.into_iter().collect::<Option<Vec<_>>>().ok_or(Diverged)?;
        let episodes = self.results.iter().flat_map(|(p, m)| [p.episode, m.episode]).collect();
        Ok(Batch { episodes, env_steps: None })
    }

    fn episode_policy(&self, i: usize) -> Option<Network> {
        let sign = if i.is_multiple_of(2) { 1.0 } else { -1.0 };
        let d = self.deltas.get(i / 2)?;
        self.params
            .perturbed(d, sign * self.a.noise)
            .deployable(self.task.info().inputs, &self.norm, self.cfg.head())
            .map(|p| p.to_network())
    }

    fn update(&mut self, _steps: u64) -> Result<Option<f64>, Diverged> {
        let a = self.a;
        let results = &self.results;
        // The update from the top directions.
        let mut order: Vec<usize> = (0..results.len()).collect();
        order.sort_by(|&i, &j| {
            let si = results[i].0.episode.ret.max(results[i].1.episode.ret);
            let sj = results[j].0.episode.ret.max(results[j].1.episode.ret);
            sj.total_cmp(&si).then(i.cmp(&j))
        });
        let top = &order[..a.top as usize];
        let used: Vec<f64> = top.iter().flat_map(|&k| [results[k].0.episode.ret, results[k].1.episode.ret]).collect();
        let mean = used.iter().sum::<f64>() / used.len() as f64;
        let sd = (used.iter().map(|r| (r - mean) * (r - mean)).sum::<f64>() / used.len() as f64).sqrt();
        if sd > 1e-12 {
            let mut g = vec![0.0; self.params.len()];
            for &k in top {
                let diff = results[k].0.episode.ret - results[k].1.episode.ret;
                g.iter_mut().zip(&self.deltas[k]).for_each(|(g, d)| *g += diff * d);
            }
            let scale = a.step / (a.top as f64 * sd);
            g.iter_mut().for_each(|v| *v *= scale);
            self.params.step(&g);
        }
        if !self.params.is_finite() {
            return Err(Diverged);
        }
        if a.normalize_states {
            for (p, m) in &self.results {
                self.obs_norm.update(&p.states);
                self.obs_norm.update(&m.states);
            }
        }
        Ok(None)
    }

    fn candidate(&self, recorded: usize) -> Result<Option<Network>, Diverged> {
        let total = 2 * self.results.len();
        let episodes = self.results.iter().flat_map(|(p, m)| [&p.episode, &m.episode]);
        let survived = episodes.take(recorded).filter(|e| !e.failed).count();
        if !worth_validating(total - survived, total) {
            return Ok(None);
        }
        self.params
            .deployable(self.task.info().inputs, &self.normalisation(), self.cfg.head())
            .map(|p| Some(p.to_network()))
            .ok_or(Diverged)
    }
}
