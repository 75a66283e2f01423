//! Augmented Random Search, V2-t (Mania, Guy and Recht 2018, "Simple random search provides a
//! competitive approach to reinforcement learning"), under the training conditions of
//! [`super::conditions`].
//!
//! The policy is deterministic: the mean action, either linear in the normalised state
//! (`u = mean_scale m . (s - mu) / sigma`, no bias, as in the ARS paper) or the 4-H-2 network's mean output. Each
//! iteration:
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
//! quarters of the episodes survived. A linear policy is saved as the 4-8-2 network that
//! computes it exactly (two ReLU units `relu(z)` and `relu(-z)` whose difference is `z`; six
//! units unused), so every exporter and the deploy loop take it unchanged.

use crate::Error;
use crate::train::conditions::Limits;
use crate::train::config::{ArsConfig, ArsPolicy, TrainConfig};
use crate::train::gate::{Fallback, Gate, worth_validating};
use crate::train::ppo::{ObsNorm, fold_normalisation};
use crate::train::run::{Outcome, StopCause, TrialRecord, derive_seed};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use sip_dynamics::{Env, EnvConfig, SipRng};
use sip_policy::Scaling;
use sip_policy::train::TrainPolicy;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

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
    /// `u = mean_scale m . n` on the normalised state `n`.
    Linear([f64; 4]),
    /// The network's mean path (`W1`, `b1`, `W2` row 0, `b2[0]`) inside a [`TrainPolicy`].
    Mlp(TrainPolicy),
}

fn mlp_indices(h: usize) -> impl Iterator<Item = usize> {
    (0..5 * h).chain(5 * h..6 * h).chain(std::iter::once(7 * h))
}

impl Params {
    fn len(&self) -> usize {
        match self {
            Params::Linear(_) => 4,
            Params::Mlp(p) => 6 * p.hidden() + 1,
        }
    }

    fn perturbed(&self, delta: &[f64], k: f64) -> Params {
        match self {
            Params::Linear(m) => Params::Linear(std::array::from_fn(|i| m[i] + k * delta[i])),
            Params::Mlp(p) => {
                let mut q = p.clone();
                for (d, i) in delta.iter().zip(mlp_indices(p.hidden())) {
                    q.theta[i] += k * d;
                }
                Params::Mlp(q)
            }
        }
    }

    fn step(&mut self, g: &[f64]) {
        match self {
            Params::Linear(m) => m.iter_mut().zip(g).for_each(|(m, g)| *m += g),
            Params::Mlp(p) => {
                let h = p.hidden();
                for (d, i) in g.iter().zip(mlp_indices(h)) {
                    p.theta[i] += d;
                }
            }
        }
    }

    /// The mean action (V, unclipped) for the normalised state `n`.
    #[inline]
    fn action(&self, n: &[f64; 4], mean_scale: f64) -> f64 {
        match self {
            Params::Linear(m) => mean_scale * (m[0] * n[0] + m[1] * n[1] + m[2] * n[2] + m[3] * n[3]),
            Params::Mlp(p) => p.distribution(n).0,
        }
    }

    fn is_finite(&self) -> bool {
        match self {
            Params::Linear(m) => m.iter().all(|v| v.is_finite() && (*v as f32).is_finite()),
            Params::Mlp(p) => p.is_f32_finite(),
        }
    }

    /// The policy of raw observations that computes this one exactly (normalisation folded);
    /// `None` when a parameter is not finite.
    fn deployable(&self, norm: ([f64; 4], [f64; 4]), scaling: Scaling) -> Option<TrainPolicy> {
        match self {
            Params::Linear(m) => {
                let h = LINEAR_HIDDEN;
                let mut w1 = vec![[0.0; 4]; h];
                let b1 = vec![0.0; h];
                w1[0] = *m;
                w1[1] = m.map(|v| -v);
                let mut w2 = [vec![0.0; h], vec![0.0; h]];
                w2[0][0] = 1.0;
                w2[0][1] = -1.0;
                let b2 = [0.0, inv_softplus((SAVED_STD - scaling.std_floor).max(1e-3) / scaling.std_scale)];
                let s = Scaling { obs_scale: [1.0; 4], ..scaling };
                let p = TrainPolicy::from_parts(&w1, &b1, [&w2[0], &w2[1]], b2, s).ok()?;
                let f = fold_normalisation(&p, norm.0, norm.1);
                f.is_f32_finite().then_some(f)
            }
            Params::Mlp(p) => {
                let f = fold_normalisation(p, norm.0, norm.1);
                f.is_f32_finite().then_some(f)
            }
        }
    }
}

/// One episode of a deterministic policy: its return, length, whether it failed, and the raw
/// observations it saw (for the normalisation).
struct Episode {
    ret: f64,
    length: u32,
    failed: bool,
    abs_v: f64,
    states: Vec<[f64; 4]>,
}

#[allow(clippy::too_many_arguments)]
fn episode(
    env_cfg: &EnvConfig,
    seed: u64,
    params: &Params,
    norm: ([f64; 4], [f64; 4]),
    mean_scale: f64,
    reward: &crate::train::conditions::RewardConfig,
    limits: &Limits,
    keep_states: bool,
) -> Option<Episode> {
    let mut env = Env::new(*env_cfg, seed).ok()?;
    let mut o = env.observation().to_array();
    let (mut ret, mut abs_v) = (0.0, 0.0);
    let mut states = Vec::new();
    loop {
        if keep_states {
            states.push(o);
        }
        let n: [f64; 4] = std::array::from_fn(|i| (o[i] - norm.0[i]) / norm.1[i]);
        let a = params.action(&n, mean_scale);
        let step = env.step(a).ok()?;
        ret += reward.of(&step.state, step.voltage, step.terminated, limits);
        abs_v += step.voltage.abs();
        o = step.obs.to_array();
        if step.terminated || step.truncated {
            let length = env.steps();
            return Some(Episode { ret, length, failed: step.terminated, abs_v: abs_v / length.max(1) as f64, states });
        }
    }
}

/// The ARS trainer.
pub struct Trainer {
    cfg: TrainConfig,
    a: ArsConfig,
    params: Params,
    obs_norm: ObsNorm,
    rng: SipRng,
}

impl Trainer {
    /// A trainer for a validated configuration.
    pub fn new(cfg: &TrainConfig) -> Result<Self, Error> {
        cfg.validate()?;
        let a = cfg.ars;
        let params = match a.policy {
            // ARS starts linear policies at zero.
            ArsPolicy::Linear => Params::Linear([0.0; 4]),
            ArsPolicy::Mlp => {
                let mut init = SipRng::seed_from_u64(derive_seed(cfg.seed, 1));
                let scaling = Scaling { obs_scale: [1.0; 4], ..cfg.scaling() };
                Params::Mlp(TrainPolicy::init(cfg.hidden, cfg.init, scaling, &mut init))
            }
        };
        Ok(Self {
            cfg: cfg.clone(),
            a,
            params,
            obs_norm: ObsNorm::default(),
            rng: SipRng::seed_from_u64(derive_seed(cfg.seed, 6)),
        })
    }

    fn normalisation(&self) -> ([f64; 4], [f64; 4]) {
        if !self.a.normalize_states {
            return ([0.0; 4], [1.0; 4]);
        }
        let (mean, std) = if self.obs_norm_ready() {
            (self.obs_norm.mean(), self.obs_norm.std())
        } else {
            // Before any state is seen: the reset distribution's (uniform) mean and std.
            let (lo, hi) = (self.cfg.reset_low, self.cfg.reset_high);
            let std = core::array::from_fn(|i| if hi[i] > lo[i] { (hi[i] - lo[i]) / 12f64.sqrt() } else { 1.0 });
            (core::array::from_fn(|i| 0.5 * (lo[i] + hi[i])), std)
        };
        (if self.a.center_states { mean } else { [0.0; 4] }, std)
    }

    fn obs_norm_ready(&self) -> bool {
        self.obs_norm.std().iter().all(|s| *s > 1e-6) && self.obs_norm.mean().iter().all(|m| m.is_finite())
    }

    /// Run training until the gate passes, the trial cap, or `stop` is set.
    pub fn run(mut self, stop: &AtomicBool, on_trial: &mut dyn FnMut(&TrialRecord)) -> Result<Outcome, Error> {
        let start = Instant::now();
        let cfg = self.cfg.clone();
        let a = self.a;
        let env_cfg = cfg.env_config();
        let limits = cfg.limits();
        let mut gate = Gate::new(&cfg);
        let interrupted = || stop.load(Ordering::Relaxed);
        let scaling = cfg.scaling();
        let mut history: Vec<TrialRecord> = Vec::new();
        let (mut steps, mut best_length) = (0u64, 0u32);
        let Some(initial) = self.params.deployable(([0.0; 4], [1.0; 4]), scaling) else {
            return Err(Error::config("ars", "the initial policy is not finite"));
        };
        let mut fallback = Fallback::new(initial);
        let mut cause = StopCause::TrialCap;
        let mut kept: Option<TrainPolicy> = None;
        let episode_base = derive_seed(cfg.seed, 2);
        let mut iteration: u64 = 0;
        'training: while (history.len() as u32) < cfg.max_trials {
            if interrupted() {
                cause = StopCause::Interrupted;
                break;
            }
            let norm = self.normalisation();
            let n = self.params.len();
            let deltas: Vec<Vec<f64>> =
                (0..a.directions).map(|_| (0..n).map(|_| StandardNormal.sample(&mut self.rng)).collect()).collect();
            let seeds: Vec<u64> = (0..a.directions as u64)
                .map(|k| episode_base.wrapping_add(iteration * a.directions as u64 + k))
                .collect();
            iteration += 1;
            let params = &self.params;
            let keep = a.normalize_states;
            let results: Vec<Option<(Episode, Episode)>> = deltas
                .par_iter()
                .zip(&seeds)
                .map(|(d, &seed)| {
                    // Both signs on the same episode (common random numbers).
                    let run = |k: f64| {
                        episode(
                            &env_cfg,
                            seed,
                            &params.perturbed(d, k),
                            norm,
                            cfg.mean_scale,
                            &cfg.reward,
                            &limits,
                            keep,
                        )
                    };
                    Some((run(a.noise)?, run(-a.noise)?))
                })
                .collect();
            let Some(results) = results.into_iter().collect::<Option<Vec<_>>>() else {
                cause = StopCause::Diverged { trial: history.len() as u32 + 1 };
                break;
            };
            let first = history.len();
            let mut survived = 0usize;
            for (k, (p, m)) in results.iter().enumerate() {
                for (sign, e) in [(1.0, p), (-1.0, m)] {
                    if history.len() as u32 >= cfg.max_trials {
                        break;
                    }
                    steps += e.length as u64;
                    survived += usize::from(!e.failed);
                    history.push(TrialRecord {
                        trial: history.len() as u32 + 1,
                        length: e.length,
                        mean_abs_v: e.abs_v,
                        mean_std: 0.0,
                        loss: 0.0,
                        restarted: false,
                        ret: e.ret,
                        gate: None,
                    });
                    let this = || params.perturbed(&deltas[k], sign * a.noise).deployable(norm, scaling);
                    if e.length > best_length {
                        best_length = e.length;
                        fallback.longest(this);
                    }
                    if !gate.enabled() && !e.failed {
                        // The paper's criterion: the first episode that lasts `success_steps`.
                        kept = this();
                        history[first..].iter().for_each(&mut *on_trial);
                        cause = if kept.is_some() {
                            StopCause::Success
                        } else {
                            StopCause::Diverged { trial: history.len() as u32 }
                        };
                        break 'training;
                    }
                }
            }
            // The update from the top directions.
            let mut order: Vec<usize> = (0..results.len()).collect();
            order.sort_by(|&i, &j| {
                let si = results[i].0.ret.max(results[i].1.ret);
                let sj = results[j].0.ret.max(results[j].1.ret);
                sj.total_cmp(&si).then(i.cmp(&j))
            });
            let top = &order[..a.top as usize];
            let used: Vec<f64> = top.iter().flat_map(|&k| [results[k].0.ret, results[k].1.ret]).collect();
            let mean = used.iter().sum::<f64>() / used.len() as f64;
            let sd = (used.iter().map(|r| (r - mean) * (r - mean)).sum::<f64>() / used.len() as f64).sqrt();
            if sd > 1e-12 {
                let mut g = vec![0.0; n];
                for &k in top {
                    let diff = results[k].0.ret - results[k].1.ret;
                    g.iter_mut().zip(&deltas[k]).for_each(|(g, d)| *g += diff * d);
                }
                let scale = a.step / (a.top as f64 * sd);
                g.iter_mut().for_each(|v| *v *= scale);
                self.params.step(&g);
            }
            if !self.params.is_finite() {
                cause = StopCause::Diverged { trial: history.len() as u32 };
                break;
            }
            if a.normalize_states {
                for (p, m) in &results {
                    self.obs_norm.update(&p.states);
                    self.obs_norm.update(&m.states);
                }
            }
            let trial = history.len() as u32;
            let total = 2 * results.len();
            if worth_validating(total - survived, total) && gate.due(trial) {
                let Some(policy) = self.params.deployable(self.normalisation(), scaling) else {
                    cause = StopCause::Diverged { trial };
                    break;
                };
                let verdict = gate.attempt(&policy, trial, &interrupted)?;
                if let Some(end) = fallback.settle(verdict, &gate, &mut history[first..], &policy) {
                    history[first..].iter().for_each(&mut *on_trial);
                    if end == StopCause::Success {
                        kept = Some(policy);
                    }
                    cause = end;
                    break;
                }
            }
            history[first..].iter().for_each(&mut *on_trial);
        }
        Ok(Outcome {
            stop: cause,
            success: cause == StopCause::Success,
            interrupted: cause == StopCause::Interrupted,
            trials: history.len() as u32,
            steps,
            restarts: 0,
            best_length,
            wall_seconds: start.elapsed().as_secs_f64(),
            policy: kept.unwrap_or_else(|| fallback.into_policy()),
            gate: gate.report(),
            history,
            value: None,
        })
    }
}
