//! Vanilla Policy Gradient, the paper's Algorithm 1, a leaf of the one loop ([`super::run`]).
//!
//! Each trial: reset (a fresh plant draw under domain randomisation; the task's start);
//! sample `a_t ~ N(mu(o_t), sigma(o_t))` from the observation `o_t`; clip to +-10 V for the
//! plant only (the log-likelihood uses the unclipped sample); step; until the episode ends.
//! Every `batch_episodes` trials (1 in the paper): discounted returns
//! `R_t = sum_k gamma^k r_{t+k}` of the task's rewards, normalised to zero mean and unit std
//! per episode (the paper's) or over the batch (`normalize = "batch"`), the VPG loss of
//! [`sip_policy::gaussian`] with those weights and the entropy coefficient (summed over the
//! batch's episodes and divided by their number), and one Adam step.
//!
//! The gate validates the policy that collected a batch in which every episode survived. The
//! restart rule re-initialises the network after `restart_after` trials without progress;
//! polishing runs `polish_trials` more trials at `polish_lr` after success.
//!
//! A run that diverges (a non-finite action, gradient or loss, or weights beyond the f32 range
//! of the deployed inference) ends with `Diverged` and keeps the best policy it had while it
//! was still finite.

use crate::Error;
use crate::task::TaskSpec;
use crate::task::TrainEnv;
use crate::task::env::MAX_STATE;
use crate::train::common::{derive_seed, discounted_returns, normalise, stream};
use crate::train::config::{Normalize, TrainConfig, VpgConfig};
use crate::train::learner::{Batch, Diverged, Episode, Learner};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use sip_dynamics::{RewardWeights, SipRng};
use sip_policy::file::Network;
use sip_policy::gaussian::GaussianPolicy;
use sip_policy::mlp::MlpWorkspace;
use sip_policy::optim::Adam;

/// The paper's per-episode weights: discounted returns of a trial of `len` steps under the
/// survival reward (`failed`: its last step failed and earns `reward.failure`), normalised
/// with the settings `v`.
pub fn normalised_returns(len: usize, failed: bool, reward: &RewardWeights, v: &VpgConfig, out: &mut Vec<f64>) {
    let mut rewards = vec![reward.alive; len];
    if failed && len > 0 {
        rewards[len - 1] = reward.failure;
    }
    discounted_returns(&rewards, v.gamma, out);
    normalise(out, v.norm_eps);
}

/// One episode of a batch.
#[derive(Debug, Clone, Default)]
struct Steps {
    // The scaled features of every step, row after row.
    features: Vec<f64>,
    actions: Vec<f64>,
    rewards: Vec<f64>,
    failed: bool,
    sum_v: f64,
    sum_std: f64,
}

impl Steps {
    fn clear(&mut self) {
        self.features.clear();
        self.actions.clear();
        self.rewards.clear();
        self.failed = false;
        self.sum_v = 0.0;
        self.sum_std = 0.0;
    }

    fn len(&self) -> usize {
        self.actions.len()
    }
}

/// The VPG learner: owns the environment, the policy, the optimiser and all buffers (no
/// allocation per step once the buffers have grown to a batch's length).
pub struct Vpg {
    cfg: TrainConfig,
    v: VpgConfig,
    task: &'static dyn TaskSpec,
    env: TrainEnv,
    policy: GaussianPolicy,
    adam: Adam,
    init_rng: SipRng,
    action_rng: SipRng,
    ws: MlpWorkspace,
    grad: Vec<f64>,
    acc: Vec<f64>,
    batch: Vec<Steps>,
    filled: usize,
    weights: Vec<f64>,
    returns: Vec<f64>,
    // The policy the current batch is collected with (what the gate validates).
    batch_policy: GaussianPolicy,
    batch_survived: bool,
    updated: bool,
}

impl Vpg {
    /// A learner for a validated configuration.
    pub fn new(cfg: &TrainConfig, v: VpgConfig, task: &'static dyn TaskSpec) -> Result<Self, Error> {
        cfg.validate()?;
        v.validate()?;
        let mut init_rng = SipRng::seed_from_u64(derive_seed(cfg.seed, stream::INIT));
        let policy = crate::task::policy(task, cfg, &mut init_rng)?;
        let env = TrainEnv::new(&task.plant(cfg, 0), derive_seed(cfg.seed, stream::ENVS))?;
        let n = policy.net.num_params();
        Ok(Self {
            cfg: cfg.clone(),
            v,
            task,
            env,
            adam: Adam::new(n, v.lr),
            batch_policy: policy.clone(),
            policy,
            init_rng,
            action_rng: SipRng::seed_from_u64(derive_seed(cfg.seed, stream::ACTIONS)),
            ws: MlpWorkspace::default(),
            grad: vec![0.0; n],
            acc: vec![0.0; n],
            batch: vec![Steps::default(); v.batch_episodes as usize],
            filled: 0,
            weights: Vec::new(),
            returns: Vec::new(),
            batch_survived: true,
            updated: false,
        })
    }

    /// The current policy.
    pub fn policy(&self) -> &GaussianPolicy {
        &self.policy
    }

    /// One episode into the next slot of the batch.
    fn rollout(&mut self, trial: u32) -> Result<usize, Diverged> {
        let mut o = [0.0; MAX_STATE];
        let (task, cfg, rng) = (self.task, &self.cfg, &mut self.action_rng);
        self.env.restart(|env, first| task.start(cfg, env, first, rng, trial), &mut o).map_err(|_| Diverged)?;
        let len = self.policy.inputs.state_len();
        let slot = self.filled;
        let ep = &mut self.batch[slot];
        ep.clear();
        loop {
            let at = ep.features.len();
            self.policy.features(&o[..len], &mut ep.features);
            let (mu, sigma) = self.policy.distribution(&ep.features[at..]).map_err(|_| Diverged)?;
            let z: f64 = StandardNormal.sample(&mut self.action_rng);
            let a = mu + sigma * z;
            if !a.is_finite() {
                return Err(Diverged);
            }
            ep.actions.push(a);
            ep.sum_std += sigma;
            // The action is finite and the episode is running: the only errors `step` has.
            let step = self.env.step(a, &self.cfg.reward, &mut o).map_err(|_| Diverged)?;
            ep.sum_v += step.voltage.abs();
            ep.rewards.push(step.reward);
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
        let (gamma, eps) = (self.v.gamma, self.v.norm_eps);
        for ep in &self.batch[..self.filled] {
            discounted_returns(&ep.rewards, gamma, &mut self.returns);
            if self.v.normalize == Normalize::Episode {
                normalise(&mut self.returns, eps);
            }
            self.weights.extend_from_slice(&self.returns);
        }
        if self.v.normalize == Normalize::Batch {
            normalise(&mut self.weights, eps);
        }
    }

    /// One update from the filled batch (which it empties); a non-finite loss or gradient, or
    /// weights that leave the f32 range, leave the policy as it was and report the divergence.
    fn step(&mut self) -> Result<f64, Diverged> {
        self.batch_weights();
        let n = self.filled;
        self.filled = 0;
        let entropy = self.v.entropy_coef;
        let (mut loss, mut at) = (0.0, 0);
        for k in 0..n {
            let ep = &self.batch[k];
            let w = &self.weights[at..at + ep.len()];
            at += ep.len();
            let stats = self
                .policy
                .vpg_loss_and_grad(&ep.features, &ep.actions, w, entropy, &mut self.grad, &mut self.ws)
                .map_err(|_| Diverged)?;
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
            return Err(Diverged);
        }
        let before = self.policy.net.theta.clone();
        self.adam.step(&mut self.policy.net.theta, &self.grad).map_err(|_| Diverged)?;
        if !self.policy.is_f32_finite() {
            self.policy.net.theta = before;
            return Err(Diverged);
        }
        Ok(loss)
    }

    /// One VPG update from an explicit episode (states, unclipped actions) that failed
    /// (`failed`) or not, under the survival reward; returns the loss. Used by tests and by
    /// callers that collect episodes themselves.
    pub fn update_from(&mut self, obs: &[[f64; 4]], actions: &[f64], failed: bool) -> Result<f64, Error> {
        if obs.len() != actions.len() {
            return Err(Error::config("episode", "observations and actions differ in length"));
        }
        let ep = &mut self.batch[0];
        ep.clear();
        for o in obs {
            self.policy.features(o, &mut ep.features);
        }
        ep.actions.extend_from_slice(actions);
        ep.rewards.resize(obs.len(), self.cfg.reward.alive);
        if failed && !obs.is_empty() {
            ep.rewards[obs.len() - 1] = self.cfg.reward.failure;
        }
        ep.failed = failed;
        self.filled = 1;
        self.step().map_err(|_| Error::config("episode", "the update diverged (non-finite loss or gradient)"))
    }
}

impl Learner for Vpg {
    fn initial_policy(&self) -> Result<Network, Error> {
        Ok(self.policy.to_network())
    }

    fn collect(&mut self, trial: u32) -> Result<Batch, Diverged> {
        if self.filled == 0 {
            self.batch_policy.clone_from(&self.policy);
            self.batch_survived = true;
        }
        self.updated = false;
        let slot = self.rollout(trial)?;
        let ep = &self.batch[slot];
        let length = ep.len() as u32;
        self.batch_survived &= !ep.failed;
        let n = length.max(1) as f64;
        let episode = Episode {
            length,
            failed: ep.failed,
            ret: ep.rewards.iter().sum(),
            mean_abs_v: ep.sum_v / n,
            mean_std: ep.sum_std / n,
        };
        Ok(Batch { episodes: vec![episode], env_steps: None })
    }

    fn episode_policy(&self, _: usize) -> Option<Network> {
        Some(self.batch_policy.to_network())
    }

    fn update(&mut self, _steps: u64) -> Result<Option<f64>, Diverged> {
        if self.filled < self.batch.len() {
            return Ok(None);
        }
        self.updated = true;
        self.step().map(Some)
    }

    fn candidate(&self, _recorded: usize) -> Result<Option<Network>, Diverged> {
        Ok((self.updated && self.batch_survived).then(|| self.batch_policy.to_network()))
    }

    fn passed(&mut self) {
        self.policy.clone_from(&self.batch_policy);
    }

    fn restart_after(&self) -> u32 {
        self.v.restart_after
    }

    fn restart(&mut self) -> Result<(), Error> {
        self.policy = crate::task::policy(self.task, &self.cfg, &mut self.init_rng)?;
        self.adam.reset();
        self.filled = 0;
        Ok(())
    }

    fn begin_polish(&mut self) -> u32 {
        self.adam.lr = self.v.polish_lr;
        self.filled = 0;
        self.v.polish_trials
    }

    fn current_policy(&self) -> Option<Network> {
        Some(self.policy.to_network())
    }
}
