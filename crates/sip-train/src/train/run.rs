//! The one training loop, and what every run reports.
//!
//! The loop owns the run (the pattern of Stable-Baselines3's `OnPolicyAlgorithm.learn`); the
//! algorithms are leaves behind [`Learner`]:
//!
//! ```text
//! until the gate passes, the trial cap, divergence or a signal:
//!     restart the network when the learner's restart rule says so (VPG)
//!     batch = learner.collect()                 one episode (VPG), a rollout (PPO), an iteration (ARS)
//!     record each episode that ended            a trial: TrialRecord, the longest so far kept as fallback
//!     the paper's criterion: the first episode that lasts `success_steps` ends training
//!     learner.update()
//!     gate: validate learner.candidate() when it is due, the batch is worth it and the
//!           validations hold no more than the learner's share of the env-steps
//! polish after success (the learner's own extra trials, VPG)
//! ```
//!
//! Everything an algorithm does differently is inside its leaf ([`super::vpg`],
//! [`super::ppo`], [`super::ars`]); every task comes in through
//! [`TaskSpec`].

use crate::Error;
use crate::task::{self, TaskSpec};
use crate::train::config::{AlgoConfig, Precision, TrainConfig};
use crate::train::gate::{Gate, GateReport, Verdict};
use crate::train::learner::{Diverged, Learner};
pub use crate::train::record::{StopCause, TrialRecord};
use sip_policy::file::Network;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// The result of a training run, whatever the task and algorithm.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// Why the run ended.
    pub stop: StopCause,
    /// The gate passed (`stop` is [`StopCause::Success`], or polishing after it was interrupted
    /// or diverged).
    pub success: bool,
    /// Stopped early by the caller (a signal).
    pub interrupted: bool,
    /// Trials run until success or the cap (restarts included, polishing not).
    pub trials: u32,
    /// Environment steps of training (the gate's are in `gate.steps`).
    pub steps: u64,
    /// Batches the learner collected (episodes for VPG, rollouts for PPO, iterations for ARS).
    pub iterations: u32,
    /// Restarts made.
    pub restarts: u32,
    /// Longest trial, steps.
    pub best_length: u32,
    /// Wall time, s (the gate's validations included).
    pub wall_seconds: f64,
    /// The policy to keep, as its weight file: the one that passed the gate (polished, if
    /// configured); else the one with the best validation, else the one that produced the
    /// longest trial.
    pub policy: Network,
    /// What the gate did.
    pub gate: GateReport,
    /// Every trial.
    pub history: Vec<TrialRecord>,
    /// The value network of an actor-critic algorithm (PPO) as its file (`format:
    /// "sip-value"`, any observation normalisation folded in); saved beside the policy as
    /// `value.json`.
    pub value: Option<String>,
}

/// Train with `cfg` by its algorithm on its task until the gate passes, the trial cap, or
/// `stop` is set. `on_trial` sees every trial.
pub fn train(cfg: &TrainConfig, stop: &AtomicBool, on_trial: &mut dyn FnMut(&TrialRecord)) -> Result<Outcome, Error> {
    cfg.validate()?;
    let task = task::of(cfg);
    match cfg.algo {
        AlgoConfig::Vpg(v) => run(cfg, task, crate::train::vpg::Vpg::new(cfg, v, task)?, stop, on_trial),
        AlgoConfig::Ars(a) => run(cfg, task, crate::train::ars::Ars::new(cfg, a, task)?, stop, on_trial),
        AlgoConfig::Ppo(p) => match p.precision {
            Precision::F64 => run(cfg, task, crate::train::ppo::Ppo::<f64>::new(cfg, p, task)?, stop, on_trial),
            Precision::F32 => run(cfg, task, crate::train::ppo::Ppo::<f32>::new(cfg, p, task)?, stop, on_trial),
        },
    }
}

/// The loop of the [module docs](self).
fn run<L: Learner>(
    cfg: &TrainConfig,
    task: &'static dyn TaskSpec,
    mut learner: L,
    stop: &AtomicBool,
    on_trial: &mut dyn FnMut(&TrialRecord),
) -> Result<Outcome, Error> {
    let start = Instant::now();
    let mut gate = Gate::new(cfg, task);
    let interrupted = || stop.load(Ordering::Relaxed);
    let mut history: Vec<TrialRecord> = Vec::new();
    let (mut steps, mut iterations, mut restarts, mut best_length, mut since_best) = (0u64, 0u32, 0u32, 0u32, 0u32);
    let mut fallback = Fallback::new(learner.initial_policy()?);
    let mut cause = StopCause::TrialCap;
    let mut kept: Option<Network> = None;
    let mut restart_next = false;
    'training: while (history.len() as u32) < cfg.max_trials {
        if interrupted() {
            cause = StopCause::Interrupted;
            break;
        }
        let restarted = std::mem::take(&mut restart_next);
        if restarted {
            learner.restart()?;
            restarts += 1;
            since_best = 0;
        }
        let Ok(batch) = learner.collect(history.len() as u32 + 1) else {
            cause = StopCause::Diverged { trial: history.len() as u32 + 1 };
            break;
        };
        iterations += 1;
        steps += batch.env_steps.unwrap_or(0);
        let first = history.len();
        let mut progress = false;
        for (i, e) in batch.episodes.iter().enumerate() {
            if history.len() as u32 >= cfg.max_trials {
                break;
            }
            if batch.env_steps.is_none() {
                steps += e.length as u64;
            }
            history.push(TrialRecord {
                trial: history.len() as u32 + 1,
                length: e.length,
                mean_abs_v: e.mean_abs_v,
                mean_std: e.mean_std,
                loss: 0.0,
                restarted: restarted && i == 0,
                ret: e.ret,
                gate: None,
            });
            if e.length > best_length {
                best_length = e.length;
                progress = true;
                fallback.longest(|| learner.episode_policy(i));
            }
            if !gate.enabled() && !e.failed {
                // The paper's criterion: the first episode that lasts `success_steps`.
                kept = learner.episode_policy(i);
                cause = if kept.is_some() {
                    StopCause::Success
                } else {
                    StopCause::Diverged { trial: history.len() as u32 }
                };
                history[first..].iter().for_each(&mut *on_trial);
                break 'training;
            }
        }
        let recorded = history.len() - first;
        match learner.update(steps) {
            Ok(Some(loss)) => history[first..].iter_mut().for_each(|r| r.loss = loss),
            Ok(None) => {}
            Err(Diverged) => {
                history[first..].iter_mut().for_each(|r| r.loss = f64::NAN);
                history[first..].iter().for_each(&mut *on_trial);
                cause = StopCause::Diverged { trial: history.len() as u32 };
                break;
            }
        }
        let trial = history.len() as u32;
        if gate.due(trial) {
            let Ok(candidate) = learner.candidate(recorded) else {
                history[first..].iter().for_each(&mut *on_trial);
                cause = StopCause::Diverged { trial };
                break;
            };
            if let Some(policy) = candidate
                && gate.within_share(steps, learner.validation_share())
            {
                let verdict = gate.attempt(&policy, trial, &interrupted)?;
                if let Some(end) = fallback.settle(verdict, &gate, &mut history[first..], &policy, &mut progress) {
                    history[first..].iter().for_each(&mut *on_trial);
                    if end == StopCause::Success {
                        learner.passed();
                        kept = Some(policy);
                    }
                    cause = end;
                    break;
                }
            }
        }
        history[first..].iter().for_each(&mut *on_trial);
        if progress {
            since_best = 0;
        } else {
            since_best += recorded as u32;
        }
        let after = learner.restart_after();
        if after > 0 && since_best >= after {
            restart_next = true;
        }
    }
    let trials = history.len() as u32;
    let success = cause == StopCause::Success;
    let mut policy = match kept {
        Some(p) if success => p,
        _ => fallback.into_policy(),
    };
    let polish = if success { learner.begin_polish() } else { 0 };
    for k in 1..=polish {
        if interrupted() {
            cause = StopCause::Interrupted;
            break;
        }
        let trial = trials + k;
        let Ok(batch) = learner.collect(trial) else {
            cause = StopCause::Diverged { trial };
            break;
        };
        let Some(e) = batch.episodes.first().copied() else { continue };
        steps += e.length as u64;
        let mut rec = TrialRecord {
            trial,
            length: e.length,
            mean_abs_v: e.mean_abs_v,
            mean_std: e.mean_std,
            loss: 0.0,
            restarted: false,
            ret: e.ret,
            gate: None,
        };
        match learner.update(steps) {
            Ok(Some(loss)) => rec.loss = loss,
            Ok(None) => {}
            Err(Diverged) => {
                cause = StopCause::Diverged { trial };
                break;
            }
        }
        on_trial(&rec);
        history.push(rec);
    }
    // Polished only when every polishing trial ran; else the policy that succeeded.
    if polish > 0
        && cause == StopCause::Success
        && let Some(p) = learner.current_policy()
    {
        policy = p;
    }
    Ok(Outcome {
        stop: cause,
        success,
        interrupted: cause == StopCause::Interrupted,
        trials,
        steps,
        iterations,
        restarts,
        best_length,
        wall_seconds: start.elapsed().as_secs_f64(),
        policy,
        gate: gate.report(),
        history,
        value: learner.value_file(),
    })
}

/// The policy a run keeps when it does not pass its gate: the one that succeeded in the most
/// validation episodes, or, before any validation ran, the latest that set a new longest
/// training episode.
#[derive(Debug, Clone)]
pub(crate) struct Fallback {
    policy: Network,
    validated: Option<u32>,
}

impl Fallback {
    /// Start from `policy` (the initial one).
    pub fn new(policy: Network) -> Self {
        Self { policy, validated: None }
    }

    /// A training episode set a new longest length with the policy `make` builds: kept unless a
    /// validation already chose one (`make` is not called then; `None` keeps the previous).
    pub fn longest(&mut self, make: impl FnOnce() -> Option<Network>) {
        if self.validated.is_none()
            && let Some(p) = make()
        {
            self.policy = p;
        }
    }

    /// A validation of `policy` failed with `survived` successes: kept when no validation
    /// did better. True when it was kept.
    pub fn validated(&mut self, survived: u32, policy: &Network) -> bool {
        let better = self.validated.is_none_or(|b| survived > b);
        if better {
            self.validated = Some(survived);
            self.policy.clone_from(policy);
        }
        better
    }

    /// The kept policy.
    pub fn into_policy(self) -> Network {
        self.policy
    }

    /// The gate's `verdict` on `policy` after the trials `batch`: its successes recorded on the
    /// batch's last trial, a failed validation offered to the fallback. `Some(cause)` when
    /// training ends here (`Success` or `Interrupted`); `progress` is set when the fallback
    /// kept it.
    pub fn settle(
        &mut self,
        verdict: Verdict,
        gate: &Gate,
        batch: &mut [TrialRecord],
        policy: &Network,
        progress: &mut bool,
    ) -> Option<StopCause> {
        match verdict {
            Verdict::Passed => {
                if let Some(r) = batch.last_mut() {
                    r.gate = Some(gate.report().last_survived);
                }
                Some(StopCause::Success)
            }
            Verdict::Failed { survived } => {
                if let Some(r) = batch.last_mut() {
                    r.gate = Some(survived);
                }
                *progress |= self.validated(survived, policy);
                None
            }
            Verdict::Interrupted => Some(StopCause::Interrupted),
        }
    }
}
