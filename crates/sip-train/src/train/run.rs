//! What every training algorithm reports: one record per trial, why the run ended, the
//! outcome; and [`train`], which runs the algorithm a configuration names.

use crate::Error;
use crate::train::config::{Algo, TrainConfig};
use crate::train::gate::GateReport;
use sip_policy::train::TrainPolicy;
use sip_policy::value::ValueNet;
use std::sync::atomic::AtomicBool;

/// What happened in one trial (a row of `training.csv`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct TrialRecord {
    /// 1-based trial number, counting every restart.
    pub trial: u32,
    /// Steps in the trial (the failing step included).
    pub length: u32,
    /// Mean |V| of the voltages applied, V.
    pub mean_abs_v: f64,
    /// Mean std of the action distribution, V.
    pub mean_std: f64,
    /// The loss of the update that followed (0 when no update was made).
    pub loss: f64,
    /// The network was re-initialised before this trial (restart rule).
    pub restarted: bool,
    /// The episode's undiscounted return (the sum of its rewards).
    #[serde(rename = "return")]
    pub ret: f64,
    /// Survivors of a gate validation run after this trial (empty when none ran).
    pub gate: Option<u32>,
}

/// Why a training run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum StopCause {
    /// The gate passed (the paper's criterion: a trial reached `success_steps`).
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
    /// The gate passed (`stop` is [`StopCause::Success`], or polishing after it was interrupted
    /// or diverged).
    pub success: bool,
    /// Stopped early by the caller (a signal).
    pub interrupted: bool,
    /// Trials run until success or the cap (restarts included, polishing not).
    pub trials: u32,
    /// Environment steps of training (the gate's are in `gate.steps`).
    pub steps: u64,
    /// Restarts made.
    pub restarts: u32,
    /// Longest trial, steps.
    pub best_length: u32,
    /// Wall time, s (the gate's validations included).
    pub wall_seconds: f64,
    /// The policy to keep: the one that passed the gate (polished, if configured); else the one
    /// with the best validation, else the one that produced the longest trial.
    pub policy: TrainPolicy,
    /// What the gate did.
    pub gate: GateReport,
    /// Every trial.
    pub history: Vec<TrialRecord>,
    /// The value network of an actor-critic algorithm (PPO) with the observation normalisation
    /// it was trained with, `(net, mean, std)`; saved beside the policy as `value.json`.
    pub value: Option<(ValueNet, [f64; 4], [f64; 4])>,
}

/// A generator seed derived from the run seed and a stream tag (SplitMix64 finaliser).
pub fn derive_seed(seed: u64, tag: u64) -> u64 {
    let mut z = seed ^ tag.wrapping_mul(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Train with `cfg` by its algorithm until its gate passes, the trial cap, or `stop` is set.
/// `on_trial` sees every trial.
/// The swing-up (`task = "swingup"`) trains a deeper network: [`crate::train::swingup::Trainer`].
pub fn train(cfg: &TrainConfig, stop: &AtomicBool, on_trial: &mut dyn FnMut(&TrialRecord)) -> Result<Outcome, Error> {
    if cfg.task != sip_dynamics::Task::Balance {
        return Err(Error::config(
            "task",
            "the swing-up trains a version-2 network: use train::swingup::Trainer (`sip train --task swingup`)",
        ));
    }
    match cfg.algo {
        Algo::Vpg => crate::train::vpg::Trainer::new(cfg)?.run(stop, on_trial),
        Algo::Ppo => crate::train::ppo::Trainer::new(cfg)?.run(stop, on_trial),
        Algo::Ars => crate::train::ars::Trainer::new(cfg)?.run(stop, on_trial),
    }
}
