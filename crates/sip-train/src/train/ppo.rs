//! Proximal Policy Optimization (Schulman et al. 2017) with Generalized Advantage Estimation
//! (Schulman et al. 2016), under the training conditions of [`super::conditions`].
//!
//! Each iteration:
//! 1. **Rollout**: `n_envs` environments (each its own plant draws, generator and action noise)
//!    run `rollout_steps` steps with the current policy, in parallel (rayon): observations
//!    normalised by running statistics frozen for the rollout, actions sampled from the Gaussian
//!    policy, values of the value network, rewards of `[reward]`. An episode that is truncated
//!    (at `success_steps`) is bootstrapped with the value of its last observation.
//! 2. **Advantages** by GAE(lambda): `delta_t = r_t + gamma V(s_{t+1}) - V(s_t)`,
//!    `A_t = delta_t + gamma lambda A_{t+1}` within an episode; returns `A_t + V(s_t)`.
//! 3. **Update**: `epochs` passes over the rollout in `minibatches` shuffled minibatches; per
//!    minibatch the advantages are normalised, the clipped surrogate's gradient
//!    ([`sip_policy::train::TrainPolicy::ppo_loss_and_grad`]) and the value loss's
//!    ([`sip_policy::value::ValueNet::loss_and_grad`]) each clipped to `max_grad_norm`, and one
//!    Adam step on each network.
//! 4. **Gate** after a rollout in which at least one episode ended and at most a quarter of
//!    those failed (as for ARS; see [`super::gate`]): the rollout's
//!    policy, with the observation normalisation folded into its `obs_scale` and first-layer
//!    biases, validated by the deployed f32 inference.
//!
//! Trials are episodes, counted over all environments in the order they end (step, then
//! environment). Everything is seeded per environment and the update runs in a fixed order, so
//! the result does not depend on the thread count.

use crate::Error;
use crate::train::conditions::Limits;
use crate::train::config::{PpoConfig, TrainConfig};
use crate::train::gate::{Fallback, Gate, worth_validating};
use crate::train::run::{Outcome, StopCause, TrialRecord, derive_seed};
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use sip_dynamics::{Env, SipRng};
use sip_policy::Scaling;
use sip_policy::mlp::Scalar;
use sip_policy::train::{Adam, TrainPolicy, Workspace, gaussian_log_prob};
use sip_policy::value::{ValueNet, ValueWorkspace};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// Running mean and variance of the observations (Chan et al.'s parallel update, merged in a
/// fixed order).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObsNorm {
    count: f64,
    mean: [f64; 4],
    m2: [f64; 4],
}

impl Default for ObsNorm {
    fn default() -> Self {
        Self { count: 0.0, mean: [0.0; 4], m2: [0.0; 4] }
    }
}

impl ObsNorm {
    /// Add a batch of observations.
    pub fn update(&mut self, batch: &[[f64; 4]]) {
        if batch.is_empty() {
            return;
        }
        let n = batch.len() as f64;
        let mut mean = [0.0; 4];
        for o in batch {
            for i in 0..4 {
                mean[i] += o[i];
            }
        }
        mean.iter_mut().for_each(|m| *m /= n);
        let mut m2 = [0.0; 4];
        for o in batch {
            for i in 0..4 {
                m2[i] += (o[i] - mean[i]) * (o[i] - mean[i]);
            }
        }
        let total = self.count + n;
        for i in 0..4 {
            let d = mean[i] - self.mean[i];
            self.mean[i] += d * n / total;
            self.m2[i] += m2[i] + d * d * self.count * n / total;
        }
        self.count = total;
    }

    /// The mean.
    pub fn mean(&self) -> [f64; 4] {
        self.mean
    }

    /// The standard deviation (at least 1e-6 of the unit, so that a constant component is not
    /// divided by zero).
    pub fn std(&self) -> [f64; 4] {
        let c = self.count.max(1.0);
        self.m2.map(|m| (m / c).sqrt().max(1e-6))
    }
}

/// The identity normalisation (observations as they are).
const IDENTITY: ([f64; 4], [f64; 4]) = ([0.0; 4], [1.0; 4]);

/// `policy` (trained on `(s - mean) / std`) as a network of raw observations: `obs_scale = 1/std`
/// and `b1 <- b1 - W1 (mean / std)`, exact in f64; the saved and deployed form.
pub fn fold_normalisation(policy: &TrainPolicy, mean: [f64; 4], std: [f64; 4]) -> TrainPolicy {
    let h = policy.hidden();
    let k = policy.scaling.obs_scale;
    // The network computes W1 (n .* k) + b1 with n = (s - mean) / std.
    let scale: [f64; 4] = std::array::from_fn(|i| k[i] / std[i]);
    let shift: [f64; 4] = std::array::from_fn(|i| mean[i] * scale[i]);
    let mut out = policy.clone();
    for j in 0..h {
        let w = &policy.w1()[4 * j..4 * j + 4];
        out.theta[4 * h + j] -= w[0] * shift[0] + w[1] * shift[1] + w[2] * shift[2] + w[3] * shift[3];
    }
    out.scaling = Scaling { obs_scale: scale, ..policy.scaling };
    out
}

/// One environment of the rollout: its plant, action noise, the episode in progress and its
/// slice of the rollout buffers.
struct Lane {
    env: Env,
    rng: SipRng,
    obs: [f64; 4],
    ep_len: u32,
    ep_ret: f64,
    ep_abs_v: f64,
    ep_std: f64,
    // Rollout buffers (one entry per step).
    raw: Vec<[f64; 4]>,
    norm: Vec<[f64; 4]>,
    actions: Vec<f64>,
    logp: Vec<f64>,
    values: Vec<f64>,
    rewards: Vec<f64>,
    // 1: the episode ended after this step (terminated or truncated).
    done: Vec<bool>,
    // The value that continues the return after this step: V(next obs) if the episode goes on
    // or was truncated, 0 if it terminated.
    next_value: Vec<f64>,
    // Steps whose next observation is not the next step's (a truncated episode's last, or the
    // rollout's last), with that observation, normalised.
    boot: Vec<(usize, [f64; 4])>,
    // 1: the episode failed on this step.
    failed: Vec<bool>,
    scratch: Vec<[f64; 4]>,
    boot_values: Vec<f64>,
    value_ws: ValueWorkspace,
    ended: Vec<Ended>,
    diverged: bool,
}

/// An episode that ended in a rollout.
#[derive(Debug, Clone, Copy)]
struct Ended {
    step: u32,
    length: u32,
    ret: f64,
    abs_v: f64,
    std: f64,
    failed: bool,
}

fn normalise(o: &[f64; 4], (mean, std): ([f64; 4], [f64; 4])) -> [f64; 4] {
    std::array::from_fn(|i| (o[i] - mean[i]) / std[i])
}

impl Lane {
    fn rollout(
        &mut self,
        steps: u32,
        policy: &TrainPolicy,
        value: &ValueNet,
        norm: ([f64; 4], [f64; 4]),
        reward: &Reward,
    ) {
        for v in [&mut self.logp, &mut self.values, &mut self.rewards, &mut self.next_value, &mut self.actions] {
            v.clear();
        }
        self.raw.clear();
        self.norm.clear();
        self.done.clear();
        self.ended.clear();
        self.boot.clear();
        self.failed.clear();
        for k in 0..steps {
            let n = normalise(&self.obs, norm);
            let (mu, sigma) = policy.distribution(&n);
            let z: f64 = StandardNormal.sample(&mut self.rng);
            let a = mu + sigma * z;
            if !a.is_finite() {
                self.diverged = true;
                return;
            }
            self.logp.push(gaussian_log_prob(a, mu, sigma));
            self.raw.push(self.obs);
            self.norm.push(n);
            self.actions.push(a);
            let Ok(step) = self.env.step(a) else {
                self.diverged = true;
                return;
            };
            let r = reward.cfg.of(&step.state, step.voltage, step.terminated, &reward.limits);
            self.rewards.push(r);
            self.ep_len += 1;
            self.ep_ret += r;
            self.ep_abs_v += step.voltage.abs();
            self.ep_std += sigma;
            let ended = step.terminated || step.truncated;
            self.done.push(ended);
            self.failed.push(step.terminated);
            // Bootstrap from the observation after the step (the final one of a truncated
            // episode), unless the episode failed: the next step's value where that step
            // continues the episode, else evaluated below.
            if !step.terminated && (step.truncated || k + 1 == steps) {
                self.boot.push((k as usize, normalise(&step.obs.to_array(), norm)));
            }
            if ended {
                let n = self.ep_len.max(1) as f64;
                self.ended.push(Ended {
                    step: k,
                    length: self.ep_len,
                    ret: self.ep_ret,
                    abs_v: self.ep_abs_v / n,
                    std: self.ep_std / n,
                    failed: step.terminated,
                });
                self.ep_len = 0;
                self.ep_ret = 0.0;
                self.ep_abs_v = 0.0;
                self.ep_std = 0.0;
                self.obs = self.env.reset(None).to_array();
            } else {
                self.obs = step.obs.to_array();
            }
        }
        // The values, in one batch (they do not steer the rollout).
        value.values(&self.norm, &mut self.values, &mut self.value_ws);
        self.scratch.clear();
        self.scratch.extend(self.boot.iter().map(|b| b.1));
        value.values(&self.scratch, &mut self.boot_values, &mut self.value_ws);
        let mut boot = self.boot.iter().map(|b| b.0).zip(&self.boot_values).peekable();
        for k in 0..self.values.len() {
            let next = if self.failed[k] {
                0.0
            } else if let Some((_, v)) = boot.next_if(|b| b.0 == k) {
                *v
            } else {
                self.values[k + 1]
            };
            self.next_value.push(next);
        }
    }
}

struct Reward {
    cfg: crate::train::conditions::RewardConfig,
    limits: Limits,
}

/// One environment's rollout as GAE needs it: per step the reward, `V(s_t)`, the value that
/// continues the return after the step (0 after a failure) and whether the episode ended.
pub(crate) struct Trajectory<'a> {
    pub(crate) rewards: &'a [f64],
    pub(crate) values: &'a [f64],
    pub(crate) next_value: &'a [f64],
    pub(crate) done: &'a [bool],
}

/// GAE advantages and returns of one environment's rollout, appended to `adv` and `ret`.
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

/// The rollout's per-step columns that PPO's minibatches draw from (observations stay with the
/// caller, in its own form).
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
                crate::train::vpg::normalise(&mut m.adv, 1e-8);
            }
            step(chunk, &m)?;
        }
    }
    Ok(())
}

/// Shuffle `idx` in place (Fisher-Yates with the run's own generator).
fn shuffle(idx: &mut [usize], rng: &mut SipRng) {
    for i in (1..idx.len()).rev() {
        let j = rng.random_range(0..=i);
        idx.swap(i, j);
    }
}

/// Clip `g` to global norm `max` (0: no clip; the norm summed in f64); returns the norm before.
pub(crate) fn clip_norm<T: Scalar>(g: &mut [T], max: f64) -> f64 {
    let norm = g.iter().map(|v| v.to_f64() * v.to_f64()).sum::<f64>().sqrt();
    if max > 0.0 && norm > max {
        let k = T::from_f64(max / norm);
        g.iter_mut().for_each(|v| *v *= k);
    }
    norm
}

/// The PPO trainer.
pub struct Trainer {
    cfg: TrainConfig,
    p: PpoConfig,
    policy: TrainPolicy,
    value: ValueNet,
    adam_pi: Adam,
    adam_v: Adam,
    lanes: Vec<Lane>,
    obs_norm: ObsNorm,
    shuffle_rng: SipRng,
    reward: Reward,
}

impl Trainer {
    /// A trainer for a validated configuration.
    pub fn new(cfg: &TrainConfig) -> Result<Self, Error> {
        cfg.validate()?;
        let p = cfg.ppo;
        let mut init_rng = SipRng::seed_from_u64(derive_seed(cfg.seed, 1));
        // With normalised observations the network sees (s - mean) / std: no extra scaling.
        let scaling =
            if p.normalize_observations { Scaling { obs_scale: [1.0; 4], ..cfg.scaling() } } else { cfg.scaling() };
        let policy = TrainPolicy::init(cfg.hidden, cfg.init, scaling, &mut init_rng);
        let value = ValueNet::init(p.value_hidden, cfg.init, &mut init_rng);
        let env_cfg = cfg.env_config();
        let env_seed = derive_seed(cfg.seed, 2);
        let lanes = (0..p.n_envs)
            .map(|i| {
                let mut env = Env::new(env_cfg, env_seed.wrapping_add(i as u64))?;
                let obs = env.reset(None).to_array();
                Ok(Lane {
                    env,
                    rng: SipRng::seed_from_u64(derive_seed(derive_seed(cfg.seed, 3), i as u64)),
                    obs,
                    ep_len: 0,
                    ep_ret: 0.0,
                    ep_abs_v: 0.0,
                    ep_std: 0.0,
                    raw: Vec::new(),
                    norm: Vec::new(),
                    actions: Vec::new(),
                    logp: Vec::new(),
                    values: Vec::new(),
                    rewards: Vec::new(),
                    done: Vec::new(),
                    next_value: Vec::new(),
                    boot: Vec::new(),
                    failed: Vec::new(),
                    scratch: Vec::new(),
                    boot_values: Vec::new(),
                    value_ws: ValueWorkspace::default(),
                    ended: Vec::new(),
                    diverged: false,
                })
            })
            .collect::<Result<Vec<_>, sip_dynamics::Error>>()?;
        Ok(Self {
            p,
            adam_pi: Adam::new(policy.num_params(), p.lr),
            adam_v: Adam::new(value.num_params(), p.lr),
            policy,
            value,
            lanes,
            obs_norm: ObsNorm::default(),
            shuffle_rng: SipRng::seed_from_u64(derive_seed(cfg.seed, 5)),
            reward: Reward { cfg: cfg.reward, limits: cfg.limits() },
            cfg: cfg.clone(),
        })
    }

    fn normalisation(&self) -> ([f64; 4], [f64; 4]) {
        if self.p.normalize_observations && self.obs_norm.count > 0.0 {
            (self.obs_norm.mean(), self.obs_norm.std())
        } else {
            IDENTITY
        }
    }

    /// The policy as saved and deployed: raw observations in, normalisation folded in.
    fn deployable(&self, norm: ([f64; 4], [f64; 4])) -> TrainPolicy {
        if self.p.normalize_observations {
            fold_normalisation(&self.policy, norm.0, norm.1)
        } else {
            self.policy.clone()
        }
    }

    /// One update over the rollout; `Err` when it diverged.
    fn update(&mut self, steps_so_far: u64) -> Result<f64, ()> {
        let p = self.p;
        let mut obs = Vec::new();
        let mut all = Columns::default();
        for lane in &self.lanes {
            obs.extend_from_slice(&lane.norm);
            let tr = Trajectory {
                rewards: &lane.rewards,
                values: &lane.values,
                next_value: &lane.next_value,
                done: &lane.done,
            };
            all.push_lane(&lane.actions, &lane.logp, tr, &p);
        }
        if obs.is_empty() {
            return Ok(0.0);
        }
        let lr = p.lr_at(steps_so_far);
        self.adam_pi.lr = lr;
        self.adam_v.lr = lr;
        let (mut ws, mut vws) = (Workspace::default(), ValueWorkspace::default());
        let mut g_pi = vec![0.0; self.policy.num_params()];
        let mut g_v = vec![0.0; self.value.num_params()];
        let mut m_obs = Vec::new();
        let mut last_loss = 0.0;
        for_each_minibatch(&all, &p, &mut self.shuffle_rng, |chunk, m| {
            m_obs.clear();
            m_obs.extend(chunk.iter().map(|&i| obs[i]));
            let s = self
                .policy
                .ppo_loss_and_grad(&m_obs, &m.actions, &m.logp, &m.adv, p.clip, p.entropy_coef, &mut g_pi, &mut ws)
                .map_err(|_| ())?;
            let vl = self.value.loss_and_grad(&m_obs, &m.ret, &mut g_v, &mut vws).map_err(|_| ())?;
            clip_norm(&mut g_pi, p.max_grad_norm);
            clip_norm(&mut g_v, p.max_grad_norm);
            self.adam_pi.step(&mut self.policy.theta, &g_pi).map_err(|_| ())?;
            self.adam_v.step(&mut self.value.theta, &g_v).map_err(|_| ())?;
            last_loss = s.loss + vl;
            Ok(())
        })?;
        if !self.policy.is_f32_finite() || !self.value.theta.iter().all(|v| v.is_finite()) {
            return Err(());
        }
        Ok(last_loss)
    }

    /// Run training until the gate passes, the trial cap, or `stop` is set.
    pub fn run(mut self, stop: &AtomicBool, on_trial: &mut dyn FnMut(&TrialRecord)) -> Result<Outcome, Error> {
        let start = Instant::now();
        let cfg = self.cfg.clone();
        let p = self.p;
        let mut gate = Gate::new(&cfg);
        let interrupted = || stop.load(Ordering::Relaxed);
        let mut history: Vec<TrialRecord> = Vec::new();
        let (mut steps, mut best_length) = (0u64, 0u32);
        let mut fallback = Fallback::new(self.deployable(IDENTITY));
        let mut cause = StopCause::TrialCap;
        let mut kept: Option<TrainPolicy> = None;
        'training: while (history.len() as u32) < cfg.max_trials {
            if interrupted() {
                cause = StopCause::Interrupted;
                break;
            }
            let norm = self.normalisation();
            let (policy, value, reward) = (&self.policy, &self.value, &self.reward);
            self.lanes.par_iter_mut().for_each(|l| l.rollout(p.rollout_steps, policy, value, norm, reward));
            let rollout_policy = self.deployable(norm);
            if self.lanes.iter().any(|l| l.diverged) {
                cause = StopCause::Diverged { trial: history.len() as u32 + 1 };
                break;
            }
            steps += self.lanes.iter().map(|l| l.rewards.len() as u64).sum::<u64>();
            // The episodes that ended, in the order they ended (step, then environment).
            let mut ended: Vec<(u32, usize, Ended)> =
                self.lanes.iter().enumerate().flat_map(|(i, l)| l.ended.iter().map(move |e| (e.step, i, *e))).collect();
            ended.sort_by_key(|(step, lane, _)| (*step, *lane));
            let failed_n = ended.iter().filter(|(_, _, e)| e.failed).count();
            let validate = worth_validating(failed_n, ended.len());
            let first = history.len();
            for (_, _, e) in &ended {
                if history.len() as u32 >= cfg.max_trials {
                    break;
                }
                let rec = TrialRecord {
                    trial: history.len() as u32 + 1,
                    length: e.length,
                    mean_abs_v: e.abs_v,
                    mean_std: e.std,
                    loss: 0.0,
                    restarted: false,
                    ret: e.ret,
                    gate: None,
                };
                if e.length > best_length {
                    best_length = e.length;
                    fallback.longest(|| Some(rollout_policy.clone()));
                }
                history.push(rec);
                if !gate.enabled() && !e.failed {
                    // The paper's criterion: the first episode that lasts `success_steps`.
                    history[first..].iter().for_each(&mut *on_trial);
                    kept = Some(rollout_policy);
                    cause = StopCause::Success;
                    break 'training;
                }
            }
            if self.p.normalize_observations {
                for l in &self.lanes {
                    self.obs_norm.update(&l.raw);
                }
            }
            let Ok(loss) = self.update(steps) else {
                cause = StopCause::Diverged { trial: history.len() as u32 };
                break;
            };
            history[first..].iter_mut().for_each(|r| r.loss = loss);
            let trial = history.len() as u32;
            if validate && gate.due(trial) {
                let verdict = gate.attempt(&rollout_policy, trial, &interrupted)?;
                if let Some(end) = fallback.settle(verdict, &gate, &mut history[first..], &rollout_policy) {
                    history[first..].iter().for_each(&mut *on_trial);
                    if end == StopCause::Success {
                        kept = Some(rollout_policy);
                    }
                    cause = end;
                    break;
                }
            }
            history[first..].iter().for_each(&mut *on_trial);
        }
        let success = cause == StopCause::Success;
        let policy = kept.unwrap_or_else(|| fallback.into_policy());
        let norm = self.normalisation();
        Ok(Outcome {
            stop: cause,
            success,
            interrupted: cause == StopCause::Interrupted,
            trials: history.len() as u32,
            steps,
            restarts: 0,
            best_length,
            wall_seconds: start.elapsed().as_secs_f64(),
            policy,
            gate: gate.report(),
            history,
            value: Some((self.value, norm.0, norm.1)),
        })
    }
}
