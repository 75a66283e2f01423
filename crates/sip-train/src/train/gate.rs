//! The success gate: "trained" means the policy's mean action, run by the same f32 inference
//! that is deployed, passes a validation of fresh episodes under the training conditions (see
//! [`GateConfig`]). Every algorithm uses this one gate.

use crate::Error;
use crate::evaluate::{EpisodeEnd, policy_controller, run_episode};
use crate::train::conditions::GateConfig;
use crate::train::config::TrainConfig;
use crate::train::vpg::derive_seed;
use serde::Serialize;
use sip_dynamics::{Env, EnvConfig};
use sip_policy::file::Weights;
use sip_policy::train::TrainPolicy;

/// The stream tag of the gate's episodes (disjoint from training's and from `sip eval`'s).
pub const GATE_STREAM: u64 = 77;

/// What the gate did during a run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GateReport {
    /// `false`: the paper's one-trial criterion was the gate.
    pub enabled: bool,
    /// A validation passed.
    pub passed: bool,
    /// Validations run.
    pub attempts: u32,
    /// Episodes per validation.
    pub episodes: u32,
    /// Length of each, s.
    pub seconds: f64,
    /// Survivors needed.
    pub needed: u32,
    /// Survivors of the last validation.
    pub last_survived: u32,
    /// Most survivors of any validation.
    pub best_survived: u32,
    /// RMS cart position of the last validation, m.
    pub last_rms_x_m: f64,
    /// The largest RMS cart position that passes, m (0: not checked).
    pub max_rms_x_m: f64,
    /// Environment steps the validations ran.
    pub steps: u64,
}

/// The gate of one run.
#[derive(Debug, Clone)]
pub struct Gate {
    cfg: GateConfig,
    env: EnvConfig,
    steps_per_episode: u32,
    base_seed: u64,
    last_trial: Option<u32>,
    report: GateReport,
}

/// One validation's result.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Enough episodes survived.
    Passed,
    /// Too many fell (the validation stops as soon as it cannot pass), or the cart wandered
    /// too far.
    Failed {
        /// Survivors.
        survived: u32,
    },
    /// Interrupted by the caller.
    Interrupted,
}

impl Gate {
    /// The gate of `cfg` (its `[gate]` table, under the training conditions).
    pub fn new(cfg: &TrainConfig) -> Self {
        let env = EnvConfig { max_steps: 0, ..cfg.env_config() };
        let g = cfg.gate;
        Self {
            cfg: g,
            steps_per_episode: (g.seconds / cfg.dt).round().max(1.0) as u32,
            env,
            base_seed: derive_seed(cfg.seed, GATE_STREAM),
            last_trial: None,
            report: GateReport {
                enabled: !g.is_paper(),
                passed: false,
                attempts: 0,
                episodes: g.episodes,
                seconds: g.seconds,
                needed: if g.is_paper() { 0 } else { g.needed() },
                last_survived: 0,
                best_survived: 0,
                last_rms_x_m: 0.0,
                max_rms_x_m: g.max_rms_x_m,
                steps: 0,
            },
        }
    }

    /// `false` for the paper's one-trial criterion.
    pub fn enabled(&self) -> bool {
        self.report.enabled
    }

    /// May a validation run after trial `trial` (at most one every `every` trials)?
    pub fn due(&self, trial: u32) -> bool {
        self.enabled() && self.last_trial.is_none_or(|t| trial >= t.saturating_add(self.cfg.every))
    }

    /// The report so far.
    pub fn report(&self) -> GateReport {
        self.report
    }

    /// Validate `policy` after trial `trial`: fresh episodes (never seen by training, nor by an
    /// earlier validation) of the training conditions, the mean action by the f32 inference.
    pub fn attempt(
        &mut self,
        policy: &TrainPolicy,
        trial: u32,
        interrupted: &dyn Fn() -> bool,
    ) -> Result<Verdict, Error> {
        self.last_trial = Some(trial);
        let mut ctrl = policy_controller(&Weights::from_train(policy))?;
        let n = self.cfg.episodes;
        let start = self.base_seed.wrapping_add(self.report.attempts as u64 * n as u64);
        self.report.attempts += 1;
        let mut env = Env::new(self.env, start)?;
        let needed = self.report.needed;
        let (mut survived, mut failed) = (0u32, 0u32);
        let (mut sum_x2, mut count) = (0.0, 0u64);
        for i in 0..n {
            env.reset(Some(start.wrapping_add(i as u64)));
            let initial = env.state();
            let end =
                run_episode(&mut *ctrl, &mut env, Some(initial), self.steps_per_episode, interrupted, &mut |r| {
                    if r.step > 0 {
                        sum_x2 += r.state.x * r.state.x;
                        count += 1;
                    }
                })?;
            self.report.steps += end.survived_steps(self.steps_per_episode) as u64;
            match end {
                EpisodeEnd::Survived => survived += 1,
                EpisodeEnd::Failed(_) => failed += 1,
                EpisodeEnd::Interrupted(_) => return Ok(Verdict::Interrupted),
            }
            if n - failed < needed {
                break;
            }
        }
        self.report.last_survived = survived;
        self.report.best_survived = self.report.best_survived.max(survived);
        self.report.last_rms_x_m = (sum_x2 / count.max(1) as f64).sqrt();
        let regulated = self.cfg.max_rms_x_m == 0.0 || self.report.last_rms_x_m <= self.cfg.max_rms_x_m;
        if survived >= needed && regulated {
            self.report.passed = true;
            Ok(Verdict::Passed)
        } else {
            Ok(Verdict::Failed { survived })
        }
    }
}

/// Is a validation worth running after a batch of `total` training episodes of which `failed`
/// failed? At least one ended and at most a quarter failed (PPO and ARS; VPG validates only
/// batches in which every episode survived).
pub(crate) fn worth_validating(failed: usize, total: usize) -> bool {
    total > 0 && 4 * failed <= total
}

/// The policy a run keeps when it does not pass its gate: the one that survived the most
/// validation episodes, or, before any validation ran, the latest that set a new longest
/// training episode. One for VPG, PPO and ARS alike.
#[derive(Debug, Clone)]
pub(crate) struct Fallback {
    policy: TrainPolicy,
    validated: Option<u32>,
}

impl Fallback {
    /// Start from `policy` (the initial one).
    pub fn new(policy: TrainPolicy) -> Self {
        Self { policy, validated: None }
    }

    /// A training episode set a new longest length with the policy `make` builds: kept unless a
    /// validation already chose one (`make` is not called then; `None` keeps the previous).
    pub fn longest(&mut self, make: impl FnOnce() -> Option<TrainPolicy>) {
        if self.validated.is_none() {
            if let Some(p) = make() {
                self.policy = p;
            }
        }
    }

    /// A validation of `policy` failed with `survived` survivors: kept when no validation
    /// survived more. True when it was kept.
    pub fn validated(&mut self, survived: u32, policy: &TrainPolicy) -> bool {
        let better = self.validated.is_none_or(|b| survived > b);
        if better {
            self.validated = Some(survived);
            self.policy.clone_from(policy);
        }
        better
    }

    /// The kept policy.
    pub fn into_policy(self) -> TrainPolicy {
        self.policy
    }

    /// The gate's `verdict` on `policy` after the trials `batch` (PPO's rollout, ARS's
    /// directions): its survivors recorded on the batch's last trial, a failed validation
    /// offered to the fallback. `Some(cause)` when training ends here (`Success` or
    /// `Interrupted`); the caller then keeps `policy` on success.
    pub fn settle(
        &mut self,
        verdict: Verdict,
        gate: &Gate,
        batch: &mut [crate::train::run::TrialRecord],
        policy: &TrainPolicy,
    ) -> Option<crate::train::run::StopCause> {
        use crate::train::run::StopCause;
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
                self.validated(survived, policy);
                None
            }
            Verdict::Interrupted => Some(StopCause::Interrupted),
        }
    }
}
