//! Vanilla Policy Gradient, the paper's Algorithm 1.
//!
//! Each trial: reset; sample `a_t ~ N(mu(s_t), sigma(s_t))`; clip to +-10 V for the plant only
//! (the log-likelihood uses the unclipped sample); step; until the pendulum falls, the cart
//! leaves the track, or `success_steps` steps pass. After each failed trial: discounted returns
//! `R_t = sum_k gamma^k r_{t+k}` (`r = 1` for each surviving step, `failure_reward` for the failing
//! one), normalised to zero mean and unit std (`(R - mean) / (std + norm_eps)`), the loss of
//! `sip_policy::train` with those weights and the entropy coefficient, and one Adam step.
//! Training is finished at the first trial of `success_steps` steps.
//!
//! A run that diverges (a non-finite action, gradient or loss, or weights beyond the f32 range
//! of the deployed inference) is not an error: it ends with [`StopCause::Diverged`] and keeps
//! the best policy it had while it was still finite.

use crate::Error;
use crate::train::config::TrainConfig;
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use sip_dynamics::{Env, SipRng};
use sip_policy::train::{Adam, TrainPolicy, Workspace};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// What happened in one trial.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct TrialRecord {
    /// 1-based trial number, counting every restart.
    pub trial: u32,
    /// Steps in the trial (the failing step included).
    pub length: u32,
    /// Mean |V| of the clipped voltages applied, V.
    pub mean_abs_v: f64,
    /// Mean std of the action distribution, V.
    pub mean_std: f64,
    /// The loss of the update that followed (0 when no update was made).
    pub loss: f64,
    /// The network was re-initialised before this trial (restart rule).
    pub restarted: bool,
}

/// Why a training run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum StopCause {
    /// A trial reached `success_steps`.
    Success,
    /// The trial cap was reached without success.
    TrialCap,
    /// The network produced a non-finite action, loss or gradient, or left the f32 range, in
    /// this trial; the best finite policy before it is kept.
    Diverged {
        /// The trial (1-based) that diverged.
        trial: u32,
    },
    /// Stopped early by the caller (a signal).
    Interrupted,
}

impl StopCause {
    /// `success`, `trial_cap`, `diverged` or `interrupted`.
    pub const fn name(self) -> &'static str {
        match self {
            StopCause::Success => "success",
            StopCause::TrialCap => "trial_cap",
            StopCause::Diverged { .. } => "diverged",
            StopCause::Interrupted => "interrupted",
        }
    }
}

/// The result of a training run.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// Why the run ended.
    pub stop: StopCause,
    /// A trial reached `success_steps` (`stop` is [`StopCause::Success`], or polishing after it
    /// was interrupted or diverged).
    pub success: bool,
    /// Stopped early by the caller (a signal).
    pub interrupted: bool,
    /// Trials run until success or the cap (restarts included, polishing not).
    pub trials: u32,
    /// Environment steps run.
    pub steps: u64,
    /// Restarts made.
    pub restarts: u32,
    /// Longest trial, steps.
    pub best_length: u32,
    /// Wall time, s.
    pub wall_seconds: f64,
    /// The policy to keep: the one that succeeded (polished, if configured), else the one that
    /// produced the longest trial.
    pub policy: TrainPolicy,
    /// Every trial.
    pub history: Vec<TrialRecord>,
}

/// A generator seed derived from the run seed and a stream tag (SplitMix64 finaliser).
pub fn derive_seed(seed: u64, tag: u64) -> u64 {
    let mut z = seed ^ tag.wrapping_mul(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Normalised discounted returns of a trial of `len` steps (`failed`: its last step failed).
/// Writes into `out` (resized); an empty or constant return vector gives all zeros.
pub fn normalised_returns(len: usize, failed: bool, cfg: &TrainConfig, out: &mut Vec<f64>) {
    out.clear();
    out.resize(len, 0.0);
    let mut acc = 0.0;
    for t in (0..len).rev() {
        let r = if failed && t == len - 1 { cfg.failure_reward } else { 1.0 };
        acc = r + cfg.gamma * acc;
        out[t] = acc;
    }
    if len == 0 {
        return;
    }
    let n = len as f64;
    let mean = out.iter().sum::<f64>() / n;
    let var = out.iter().map(|r| (r - mean) * (r - mean)).sum::<f64>() / n;
    let denom = var.sqrt() + cfg.norm_eps;
    for r in out.iter_mut() {
        *r = (*r - mean) / denom;
    }
}

/// The VPG trainer: owns the environment, the policy, the optimiser and all buffers (no
/// allocation per step once the buffers have grown to an episode's length).
pub struct Trainer {
    cfg: TrainConfig,
    env: Env,
    policy: TrainPolicy,
    adam: Adam,
    init_rng: SipRng,
    action_rng: SipRng,
    ws: Workspace,
    grad: Vec<f64>,
    obs: Vec<[f64; 4]>,
    actions: Vec<f64>,
    weights: Vec<f64>,
}

/// One trial's rollout, before the update.
#[derive(Debug, Clone, Copy)]
struct Rollout {
    length: u32,
    failed: bool,
    mean_abs_v: f64,
    mean_std: f64,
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
            cfg: cfg.clone(),
            env,
            adam: Adam::new(n, cfg.lr),
            policy,
            init_rng,
            action_rng: SipRng::seed_from_u64(derive_seed(cfg.seed, 3)),
            ws: Workspace::default(),
            grad: vec![0.0; n],
            obs: Vec::new(),
            actions: Vec::new(),
            weights: Vec::new(),
        })
    }

    /// The current policy.
    pub fn policy(&self) -> &TrainPolicy {
        &self.policy
    }

    fn rollout(&mut self) -> Result<Rollout, Divergence> {
        self.obs.clear();
        self.actions.clear();
        let mut s = self.env.reset(None);
        let (mut sum_v, mut sum_std) = (0.0, 0.0);
        loop {
            let o = s.to_array();
            let (mu, sigma) = self.policy.distribution(&o);
            let z: f64 = StandardNormal.sample(&mut self.action_rng);
            let a = mu + sigma * z;
            if !a.is_finite() {
                return Err(Divergence);
            }
            self.obs.push(o);
            self.actions.push(a);
            sum_std += sigma;
            // The action is finite and the episode is running: the only errors `step` has.
            let step = self.env.step(a).map_err(|_| Divergence)?;
            sum_v += step.voltage.abs();
            s = step.obs;
            if step.terminated || step.truncated {
                let n = self.obs.len();
                return Ok(Rollout {
                    length: n as u32,
                    failed: step.terminated,
                    mean_abs_v: sum_v / n as f64,
                    mean_std: sum_std / n as f64,
                });
            }
        }
    }

    /// One update; a non-finite loss or gradient, or weights that leave the f32 range, leave the
    /// policy as it was and report the divergence.
    fn update(&mut self, failed: bool) -> Result<f64, Divergence> {
        normalised_returns(self.obs.len(), failed, &self.cfg, &mut self.weights);
        let stats = self
            .policy
            .loss_and_grad(&self.obs, &self.actions, &self.weights, self.cfg.entropy_coef, &mut self.grad, &mut self.ws)
            .map_err(|_| Divergence)?;
        if !stats.loss.is_finite() {
            return Err(Divergence);
        }
        let before = self.policy.theta.clone();
        self.adam.step(&mut self.policy.theta, &self.grad).map_err(|_| Divergence)?;
        if !self.policy.is_f32_finite() {
            self.policy.theta = before;
            return Err(Divergence);
        }
        Ok(stats.loss)
    }

    /// One VPG update from an explicit episode (observations, unclipped actions) that failed
    /// (`failed`) or not; returns the loss. Used by tests and by callers that collect episodes
    /// themselves.
    pub fn update_from(&mut self, obs: &[[f64; 4]], actions: &[f64], failed: bool) -> Result<f64, Error> {
        if obs.len() != actions.len() {
            return Err(Error::config("episode", "observations and actions differ in length"));
        }
        self.obs.clear();
        self.obs.extend_from_slice(obs);
        self.actions.clear();
        self.actions.extend_from_slice(actions);
        self.update(failed).map_err(|_| Error::config("episode", "the update diverged (non-finite loss or gradient)"))
    }

    /// Run training until success, the trial cap, or `stop` is set. `on_trial` sees every trial.
    pub fn run(mut self, stop: &AtomicBool, on_trial: &mut dyn FnMut(&TrialRecord)) -> Result<Outcome, Error> {
        let start = Instant::now();
        let cfg = self.cfg.clone();
        let mut history = Vec::new();
        let (mut steps, mut restarts, mut best_length, mut since_best) = (0u64, 0u32, 0u32, 0u32);
        let mut best_policy = self.policy.clone();
        let mut cause = StopCause::TrialCap;
        let mut restart_next = false;
        for trial in 1..=cfg.max_trials {
            if stop.load(Ordering::Relaxed) {
                cause = StopCause::Interrupted;
                break;
            }
            if restart_next {
                self.policy = TrainPolicy::init(cfg.hidden, cfg.init, cfg.scaling(), &mut self.init_rng);
                self.adam.reset();
                restarts += 1;
                since_best = 0;
            }
            let before = self.policy.clone();
            let Ok(r) = self.rollout() else {
                cause = StopCause::Diverged { trial };
                break;
            };
            steps += r.length as u64;
            if r.length > best_length {
                best_length = r.length;
                best_policy = before;
                since_best = 0;
            } else {
                since_best += 1;
            }
            let mut rec = TrialRecord {
                trial,
                length: r.length,
                mean_abs_v: r.mean_abs_v,
                mean_std: r.mean_std,
                loss: 0.0,
                restarted: restart_next,
            };
            restart_next = false;
            if !r.failed {
                on_trial(&rec);
                history.push(rec);
                cause = StopCause::Success;
                break;
            }
            let update = self.update(true);
            rec.loss = update.unwrap_or(f64::NAN);
            on_trial(&rec);
            history.push(rec);
            if update.is_err() {
                cause = StopCause::Diverged { trial };
                break;
            }
            if cfg.restart_after > 0 && since_best >= cfg.restart_after {
                restart_next = true;
            }
        }
        let trials = history.len() as u32;
        let success = cause == StopCause::Success;
        let mut policy = if success { self.policy.clone() } else { best_policy };
        if success && cfg.polish_trials > 0 {
            self.adam.lr = cfg.polish_lr;
            for k in 1..=cfg.polish_trials {
                if stop.load(Ordering::Relaxed) {
                    cause = StopCause::Interrupted;
                    break;
                }
                let Ok(r) = self.rollout() else {
                    cause = StopCause::Diverged { trial: trials + k };
                    break;
                };
                steps += r.length as u64;
                let Ok(loss) = self.update(r.failed) else {
                    cause = StopCause::Diverged { trial: trials + k };
                    break;
                };
                let rec = TrialRecord {
                    trial: trials + k,
                    length: r.length,
                    mean_abs_v: r.mean_abs_v,
                    mean_std: r.mean_std,
                    loss,
                    restarted: false,
                };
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
            history,
        })
    }
}

/// Train with `cfg` (convenience for [`Trainer::new`] + [`Trainer::run`]).
pub fn train(cfg: &TrainConfig, stop: &AtomicBool, on_trial: &mut dyn FnMut(&TrialRecord)) -> Result<Outcome, Error> {
    Trainer::new(cfg)?.run(stop, on_trial)
}
