//! Vanilla Policy Gradient, the paper's Algorithm 1, under the training conditions of
//! [`super::conditions`].
//!
//! Each trial: reset (a fresh plant draw under domain randomisation); sample
//! `a_t ~ N(mu(o_t), sigma(o_t))` from the observation `o_t`; clip to +-10 V for the plant only
//! (the log-likelihood uses the unclipped sample); step; until the pendulum falls, the cart leaves
//! the track, or `success_steps` steps pass. Every `batch_episodes` trials (1 in the paper):
//! discounted returns `R_t = sum_k gamma^k r_{t+k}` of the rewards of `[reward]`, normalised to zero
//! mean and unit std per episode (the paper's) or over the batch (`normalize = "batch"`), the loss
//! of `sip_policy::train` with those weights and the entropy coefficient (summed over the batch's
//! episodes and divided by their number), and one Adam step.
//!
//! Training is finished by the gate ([`super::gate`]): the paper's criterion is the first trial
//! that lasts `success_steps`; the robust one a validation under the training conditions.
//!
//! A run that diverges (a non-finite action, gradient or loss, or weights beyond the f32 range
//! of the deployed inference) is not an error: it ends with [`StopCause::Diverged`] and keeps
//! the best policy it had while it was still finite.

use crate::Error;
use crate::train::conditions::Limits;
use crate::train::config::{Normalize, TrainConfig};
use crate::train::gate::{Fallback, Gate, Verdict};
pub use crate::train::run::{Outcome, StopCause, TrialRecord, derive_seed};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use sip_dynamics::{Env, SipRng, State};
use sip_policy::train::{Adam, TrainPolicy, Workspace};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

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

/// The paper's per-episode weights: discounted returns of a trial of `len` steps under the
/// survival reward (`failed`: its last step failed and earns `reward.failure`), normalised.
pub fn normalised_returns(len: usize, failed: bool, cfg: &TrainConfig, out: &mut Vec<f64>) {
    let mut rewards = vec![cfg.reward.alive; len];
    if failed && len > 0 {
        rewards[len - 1] = cfg.reward.failure;
    }
    discounted_returns(&rewards, cfg.vpg.gamma, out);
    normalise(out, cfg.vpg.norm_eps);
}

/// One episode of a batch.
#[derive(Debug, Clone, Default)]
struct Episode {
    obs: Vec<[f64; 4]>,
    actions: Vec<f64>,
    rewards: Vec<f64>,
    failed: bool,
    sum_v: f64,
    sum_std: f64,
}

impl Episode {
    fn clear(&mut self) {
        self.obs.clear();
        self.actions.clear();
        self.rewards.clear();
        self.failed = false;
        self.sum_v = 0.0;
        self.sum_std = 0.0;
    }

    fn len(&self) -> usize {
        self.obs.len()
    }
}

/// The VPG trainer: owns the environment, the policy, the optimiser and all buffers (no
/// allocation per step once the buffers have grown to a batch's length).
pub struct Trainer {
    cfg: TrainConfig,
    limits: Limits,
    env: Env,
    policy: TrainPolicy,
    adam: Adam,
    init_rng: SipRng,
    action_rng: SipRng,
    ws: Workspace,
    grad: Vec<f64>,
    acc: Vec<f64>,
    batch: Vec<Episode>,
    filled: usize,
    weights: Vec<f64>,
    returns: Vec<f64>,
}

/// The network left the finite (f32) range: the run diverged.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Divergence;

impl Trainer {
    /// A trainer for a validated configuration.
    pub fn new(cfg: &TrainConfig) -> Result<Self, Error> {
        cfg.validate()?;
        let mut init_rng = SipRng::seed_from_u64(derive_seed(cfg.seed, 1));
        let policy = TrainPolicy::init(cfg.hidden, cfg.init, cfg.scaling(), &mut init_rng);
        let env = Env::new(cfg.env_config(), derive_seed(cfg.seed, 2))?;
        let n = policy.num_params();
        Ok(Self {
            limits: cfg.limits(),
            cfg: cfg.clone(),
            env,
            adam: Adam::new(n, cfg.vpg.lr),
            policy,
            init_rng,
            action_rng: SipRng::seed_from_u64(derive_seed(cfg.seed, 3)),
            ws: Workspace::default(),
            grad: vec![0.0; n],
            acc: vec![0.0; n],
            batch: vec![Episode::default(); cfg.vpg.batch_episodes as usize],
            filled: 0,
            weights: Vec::new(),
            returns: Vec::new(),
        })
    }

    /// The current policy.
    pub fn policy(&self) -> &TrainPolicy {
        &self.policy
    }

    /// The episode's start: the environment's reset, with the curriculum's smaller box early on.
    fn start(&mut self, trial: u32) -> State {
        let obs = self.env.reset(None);
        let c = self.cfg.curriculum_trials;
        if c == 0 {
            return obs;
        }
        let scale = 0.2 + 0.8 * (trial as f64 / c as f64).min(1.0);
        let (lo, hi) = (self.cfg.reset_low, self.cfg.reset_high);
        let s = self.env.state().to_array();
        let shrunk = std::array::from_fn(|i| {
            let centre = 0.5 * (lo[i] + hi[i]);
            centre + (s[i] - centre) * scale
        });
        // The plant drawn by the reset stays; only the initial state moves towards the centre.
        self.env.reset_to(State::from_array(shrunk)).unwrap_or(obs)
    }

    /// One episode into the next slot of the batch.
    fn rollout(&mut self, trial: u32) -> Result<usize, Divergence> {
        let mut o = self.start(trial);
        let slot = self.filled;
        let ep = &mut self.batch[slot];
        ep.clear();
        loop {
            let ob = o.to_array();
            let (mu, sigma) = self.policy.distribution(&ob);
            let z: f64 = StandardNormal.sample(&mut self.action_rng);
            let a = mu + sigma * z;
            if !a.is_finite() {
                return Err(Divergence);
            }
            ep.obs.push(ob);
            ep.actions.push(a);
            ep.sum_std += sigma;
            // The action is finite and the episode is running: the only errors `step` has.
            let step = self.env.step(a).map_err(|_| Divergence)?;
            ep.sum_v += step.voltage.abs();
            ep.rewards.push(self.cfg.reward.of(&step.state, step.voltage, step.terminated, &self.limits));
            o = step.obs;
            if step.terminated || step.truncated {
                ep.failed = step.terminated;
                self.filled += 1;
                return Ok(slot);
            }
        }
    }

    /// The weights of every step of the batch's episodes (into `self.weights`, episode after
    /// episode).
    fn batch_weights(&mut self) {
        self.weights.clear();
        let (gamma, eps) = (self.cfg.vpg.gamma, self.cfg.vpg.norm_eps);
        for ep in &self.batch[..self.filled] {
            discounted_returns(&ep.rewards, gamma, &mut self.returns);
            if self.cfg.vpg.normalize == Normalize::Episode {
                normalise(&mut self.returns, eps);
            }
            self.weights.extend_from_slice(&self.returns);
        }
        if self.cfg.vpg.normalize == Normalize::Batch {
            normalise(&mut self.weights, eps);
        }
    }

    /// One update from the filled batch (which it empties); a non-finite loss or gradient, or
    /// weights that leave the f32 range, leave the policy as it was and report the divergence.
    fn update(&mut self) -> Result<f64, Divergence> {
        self.batch_weights();
        let n = self.filled;
        self.filled = 0;
        let entropy = self.cfg.vpg.entropy_coef;
        let (mut loss, mut at) = (0.0, 0);
        for k in 0..n {
            let ep = &self.batch[k];
            let w = &self.weights[at..at + ep.len()];
            at += ep.len();
            let stats = self
                .policy
                .loss_and_grad(&ep.obs, &ep.actions, w, entropy, &mut self.grad, &mut self.ws)
                .map_err(|_| Divergence)?;
            loss += stats.loss;
            if n > 1 {
                if k == 0 {
                    self.acc.iter_mut().for_each(|a| *a = 0.0);
                }
                self.acc.iter_mut().zip(&self.grad).for_each(|(a, g)| *a += g);
            }
        }
        if n > 1 {
            let inv = 1.0 / n as f64;
            self.grad.iter_mut().zip(&self.acc).for_each(|(g, a)| *g = a * inv);
            loss *= inv;
        }
        if !loss.is_finite() {
            return Err(Divergence);
        }
        let before = self.policy.theta.clone();
        self.adam.step(&mut self.policy.theta, &self.grad).map_err(|_| Divergence)?;
        if !self.policy.is_f32_finite() {
            self.policy.theta = before;
            return Err(Divergence);
        }
        Ok(loss)
    }

    /// One VPG update from an explicit episode (observations, unclipped actions) that failed
    /// (`failed`) or not, under the survival reward; returns the loss. Used by tests and by
    /// callers that collect episodes themselves.
    pub fn update_from(&mut self, obs: &[[f64; 4]], actions: &[f64], failed: bool) -> Result<f64, Error> {
        if obs.len() != actions.len() {
            return Err(Error::config("episode", "observations and actions differ in length"));
        }
        let ep = &mut self.batch[0];
        ep.clear();
        ep.obs.extend_from_slice(obs);
        ep.actions.extend_from_slice(actions);
        ep.rewards.resize(obs.len(), self.cfg.reward.alive);
        if failed && !obs.is_empty() {
            ep.rewards[obs.len() - 1] = self.cfg.reward.failure;
        }
        ep.failed = failed;
        self.filled = 1;
        self.update().map_err(|_| Error::config("episode", "the update diverged (non-finite loss or gradient)"))
    }

    /// Run training until the gate passes, the trial cap, or `stop` is set. `on_trial` sees
    /// every trial.
    pub fn run(mut self, stop: &AtomicBool, on_trial: &mut dyn FnMut(&TrialRecord)) -> Result<Outcome, Error> {
        let start = Instant::now();
        let cfg = self.cfg.clone();
        let mut gate = Gate::new(&cfg);
        let interrupted = || stop.load(Ordering::Relaxed);
        let mut history = Vec::new();
        let (mut steps, mut restarts, mut best_length, mut since_best) = (0u64, 0u32, 0u32, 0u32);
        let mut fallback = Fallback::new(self.policy.clone());
        let mut cause = StopCause::TrialCap;
        let mut restart_next = false;
        // The policy the current batch is collected with (what the gate validates).
        let mut batch_policy = self.policy.clone();
        let mut batch_survived = true;
        for trial in 1..=cfg.max_trials {
            if interrupted() {
                cause = StopCause::Interrupted;
                break;
            }
            if restart_next {
                self.policy = TrainPolicy::init(cfg.hidden, cfg.init, cfg.scaling(), &mut self.init_rng);
                self.adam.reset();
                self.filled = 0;
                restarts += 1;
                since_best = 0;
            }
            if self.filled == 0 {
                batch_policy.clone_from(&self.policy);
                batch_survived = true;
            }
            let Ok(slot) = self.rollout(trial) else {
                cause = StopCause::Diverged { trial };
                break;
            };
            let ep = &self.batch[slot];
            let length = ep.len() as u32;
            steps += length as u64;
            batch_survived &= !ep.failed;
            let mut progress = length > best_length;
            if progress {
                best_length = length;
                fallback.longest(|| Some(batch_policy.clone()));
            }
            let n = length.max(1) as f64;
            let mut rec = TrialRecord {
                trial,
                length,
                mean_abs_v: ep.sum_v / n,
                mean_std: ep.sum_std / n,
                loss: 0.0,
                restarted: restart_next,
                ret: ep.rewards.iter().sum(),
                gate: None,
            };
            restart_next = false;
            if !gate.enabled() && !ep.failed {
                // The paper's criterion: this trial lasted `success_steps`.
                on_trial(&rec);
                history.push(rec);
                cause = StopCause::Success;
                break;
            }
            if self.filled == self.batch.len() {
                let update = self.update();
                rec.loss = update.unwrap_or(f64::NAN);
                if update.is_err() {
                    on_trial(&rec);
                    history.push(rec);
                    cause = StopCause::Diverged { trial };
                    break;
                }
                if batch_survived && gate.due(trial) {
                    match gate.attempt(&batch_policy, trial, &interrupted)? {
                        Verdict::Passed => {
                            rec.gate = Some(gate.report().last_survived);
                            on_trial(&rec);
                            history.push(rec);
                            self.policy.clone_from(&batch_policy);
                            cause = StopCause::Success;
                            break;
                        }
                        Verdict::Failed { survived } => {
                            rec.gate = Some(survived);
                            progress |= fallback.validated(survived, &batch_policy);
                        }
                        Verdict::Interrupted => {
                            on_trial(&rec);
                            history.push(rec);
                            cause = StopCause::Interrupted;
                            break;
                        }
                    }
                }
            }
            on_trial(&rec);
            history.push(rec);
            if progress {
                since_best = 0;
            } else {
                since_best += 1;
            }
            if cfg.vpg.restart_after > 0 && since_best >= cfg.vpg.restart_after {
                restart_next = true;
            }
        }
        let trials = history.len() as u32;
        let success = cause == StopCause::Success;
        let mut policy = if success { self.policy.clone() } else { fallback.into_policy() };
        if success && cfg.vpg.polish_trials > 0 {
            self.adam.lr = cfg.vpg.polish_lr;
            self.filled = 0;
            for k in 1..=cfg.vpg.polish_trials {
                if interrupted() {
                    cause = StopCause::Interrupted;
                    break;
                }
                let Ok(slot) = self.rollout(trials + k) else {
                    cause = StopCause::Diverged { trial: trials + k };
                    break;
                };
                let ep = &self.batch[slot];
                let n = ep.len().max(1) as f64;
                let mut rec = TrialRecord {
                    trial: trials + k,
                    length: ep.len() as u32,
                    mean_abs_v: ep.sum_v / n,
                    mean_std: ep.sum_std / n,
                    loss: 0.0,
                    restarted: false,
                    ret: ep.rewards.iter().sum(),
                    gate: None,
                };
                steps += ep.len() as u64;
                if self.filled == self.batch.len() {
                    let Ok(loss) = self.update() else {
                        cause = StopCause::Diverged { trial: trials + k };
                        break;
                    };
                    rec.loss = loss;
                }
                on_trial(&rec);
                history.push(rec);
            }
            // Polished only when every polishing trial ran; else the policy that succeeded.
            if cause == StopCause::Success {
                policy = self.policy.clone();
            }
        }
        Ok(Outcome {
            stop: cause,
            success,
            interrupted: cause == StopCause::Interrupted,
            trials,
            steps,
            restarts,
            best_length,
            wall_seconds: start.elapsed().as_secs_f64(),
            policy,
            gate: gate.report(),
            history,
            value: None,
        })
    }
}
