//! The success gate: "trained" means the policy's mean action, run by the same f32 inference
//! that is deployed, passes a validation of fresh episodes under the training conditions (see
//! [`GateConfig`]), each judged by its task's [`Success`](crate::task::Success). Every
//! algorithm and task uses this one gate.

use crate::Error;
use crate::evaluate::{EpisodeEnd, deployed, run_episode};
use crate::task::env::Tilt;
use crate::task::{PlantConfig, SuccessTracker, TaskSpec};
use crate::train::common::{derive_seed, stream};
use crate::train::conditions::GateConfig;
use crate::train::config::TrainConfig;
use serde::Serialize;
use sip_control::Controller;
use sip_dynamics::dip_env::DipEnv;
use sip_dynamics::{Env, Environment};
use sip_policy::file::{NetF32, Network};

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
    /// Successful episodes needed.
    pub needed: u32,
    /// Successful episodes of the last validation.
    pub last_survived: u32,
    /// Most successful episodes of any validation.
    pub best_survived: u32,
    /// RMS cart position of the last validation, m.
    pub last_rms_x_m: f64,
    /// The largest RMS cart position that passes, m (0: not checked).
    pub max_rms_x_m: f64,
    /// Environment steps the validations ran.
    pub steps: u64,
    /// Candidates not validated because their validation could have taken the validations past
    /// the learner's share of the env-steps (`algo.validation_share`).
    pub skipped: u32,
}

/// The gate of one run.
pub struct Gate {
    cfg: GateConfig,
    train: TrainConfig,
    task: &'static dyn TaskSpec,
    steps_per_episode: u32,
    base_seed: u64,
    last_trial: Option<u32>,
    report: GateReport,
}

/// One validation's result.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Enough episodes succeeded.
    Passed,
    /// Too many failed (the validation stops as soon as it cannot pass), or the cart wandered
    /// too far.
    Failed {
        /// Successful episodes.
        survived: u32,
    },
    /// Interrupted by the caller.
    Interrupted,
}

impl Gate {
    /// The gate of `cfg` (its `[gate]` table, under the training conditions of its task).
    pub fn new(cfg: &TrainConfig, task: &'static dyn TaskSpec) -> Self {
        let g = cfg.gate;
        Self {
            cfg: g,
            steps_per_episode: cfg.dt.steps(g.seconds).max(1),
            train: cfg.clone(),
            task,
            base_seed: derive_seed(cfg.seed, stream::GATE),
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
                skipped: 0,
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

    /// May a candidate be validated after `train_steps` environment steps of training, when
    /// the validations may take at most `share` of all the run's steps (0: no limit)? Only when
    /// the validations stay within the share with this one at its longest (every episode to its
    /// end, every confirmation run), so that they never hold more. Counts the candidates it
    /// turns away.
    pub fn within_share(&mut self, train_steps: u64, share: f64) -> bool {
        let longest = self.cfg.episodes as f64 * self.steps_per_episode as f64 * (1.0 + self.cfg.confirm as f64);
        let gate = self.report.steps as f64 + longest;
        let within = share <= 0.0 || gate <= share * (gate + train_steps as f64);
        if !within {
            self.report.skipped += 1;
        }
        within
    }

    /// The report so far.
    pub fn report(&self) -> GateReport {
        self.report
    }

    /// Validate the policy `net` after trial `trial`: fresh episodes (never seen by training,
    /// nor by an earlier validation) of the training conditions, episode `i` in the task's
    /// environment `i`, the mean action by the f32 inference. A validation stops as soon as it
    /// cannot pass: too few successes left, or a cart whose RMS position can no longer come
    /// within `max_rms_x_m` once no more successes than the best validation's are possible.
    /// A pass counts only when the `confirm` further validations pass as well.
    pub fn attempt(&mut self, net: &Network, trial: u32, interrupted: &dyn Fn() -> bool) -> Result<Verdict, Error> {
        self.last_trial = Some(trial);
        let mut ctrl = deployed(net)?;
        let mut verdict = self.validate(&mut ctrl, interrupted)?;
        for _ in 0..self.cfg.confirm {
            if verdict != Verdict::Passed {
                break;
            }
            verdict = self.validate(&mut ctrl, interrupted)?;
        }
        self.report.passed = verdict == Verdict::Passed;
        Ok(verdict)
    }

    /// One validation of `ctrl` (a policy of either plant's state) on fresh episodes.
    fn validate(&mut self, ctrl: &mut NetF32, interrupted: &dyn Fn() -> bool) -> Result<Verdict, Error> {
        let n = self.cfg.episodes;
        let start = self.base_seed.wrapping_add(self.report.attempts as u64 * n as u64);
        self.report.attempts += 1;
        let needed = self.report.needed;
        let steps = self.steps_per_episode;
        let (mut survived, mut failed) = (0u32, 0u32);
        let (mut sum_x2, mut count) = (0.0, 0u64);
        for i in 0..n {
            let seed = start.wrapping_add(i as u64);
            let plant = self.task.gate_plant(&self.train, i);
            let mut judge = SuccessTracker::new(self.task.info().success);
            let mut on_step = |step: u32, t: f64, x: f64, tilt: f64| {
                if step > 0 {
                    sum_x2 += x * x;
                    count += 1;
                    judge.observe(t, tilt);
                }
            };
            let end = match plant {
                PlantConfig::Single(c) => {
                    let mut env = Env::new(c, seed)?;
                    env.reset(Some(seed));
                    episode(&mut *ctrl, &mut env, steps, interrupted, &mut on_step)?
                }
                PlantConfig::Double(c) => {
                    let mut env = DipEnv::new(c, seed)?;
                    env.reset(Some(seed));
                    episode(&mut *ctrl, &mut env, steps, interrupted, &mut on_step)?
                }
            };
            self.report.steps += end.survived_steps(steps) as u64;
            if let EpisodeEnd::Interrupted(_) = end {
                return Ok(Verdict::Interrupted);
            }
            if judge.succeeded(end, steps, plant.dt().seconds()) {
                survived += 1;
            } else {
                failed += 1;
            }
            if n - failed < needed {
                break;
            }
            // The RMS is over every step of every episode, at most `n * steps` of them: once the
            // sum of squares exceeds `max_rms^2 * n * steps` the validation cannot pass. It stops
            // there only when its successes can no longer beat the best validation's either, so
            // that what the loop learns from it (progress, the fallback policy) is what the whole
            // validation would have told: the same policies train and pass, with fewer steps.
            let cap = self.cfg.max_rms_x_m;
            let left = n - 1 - i;
            if cap > 0.0 && sum_x2 > cap * cap * n as f64 * steps as f64 && survived + left <= self.report.best_survived
            {
                break;
            }
        }
        self.report.last_survived = survived;
        self.report.best_survived = self.report.best_survived.max(survived);
        self.report.last_rms_x_m = (sum_x2 / count.max(1) as f64).sqrt();
        let regulated = self.cfg.max_rms_x_m == 0.0 || self.report.last_rms_x_m <= self.cfg.max_rms_x_m;
        if survived >= needed && regulated { Ok(Verdict::Passed) } else { Ok(Verdict::Failed { survived }) }
    }
}

/// One validation episode of `ctrl` on `env` from the state its reset drew, every step's
/// time, cart position and judged angle (the [`Tilt`]) to `on_step`.
fn episode<E: Environment<N>, const N: usize>(
    ctrl: &mut dyn Controller<N>,
    env: &mut E,
    steps: u32,
    interrupted: &dyn Fn() -> bool,
    on_step: &mut impl FnMut(u32, f64, f64, f64),
) -> Result<EpisodeEnd, Error>
where
    E::State: Tilt,
{
    let initial = env.true_state();
    run_episode(ctrl, env, Some(initial), steps, interrupted, &mut |r| {
        on_step(r.step, r.t, r.state.cart(), r.state.tilt())
    })
}
