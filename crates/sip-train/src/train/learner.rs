//! An algorithm as the one loop ([`super::run`]) drives it: [`Learner`], and what it hands
//! back.

use crate::Error;
use sip_policy::file::Network;

/// A learner's network left the finite (f32) range, or its rollout a finite action: the run
/// diverged.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Diverged;

/// A training episode that ended in a batch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Episode {
    /// Steps (the failing step included).
    pub length: u32,
    /// It ended by failing (not by its step limit).
    pub failed: bool,
    /// Its undiscounted return.
    pub ret: f64,
    /// Mean |V| of the voltages applied, V.
    pub mean_abs_v: f64,
    /// Mean std of the action distribution, V.
    pub mean_std: f64,
}

/// What one [`Learner::collect`] produced: the episodes that ended, in the order they ended,
/// and the environment steps it took (`None`: the sum of the recorded episodes' lengths).
#[derive(Debug, Clone, Default)]
pub struct Batch {
    /// The episodes that ended.
    pub episodes: Vec<Episode>,
    /// The environment steps the batch took (`None`: the sum of its recorded episodes').
    pub env_steps: Option<u64>,
}

/// An algorithm, as the loop drives it (the [module docs](self)).
pub trait Learner {
    /// The deployable policy before any learning (the fallback of a run that never improves).
    fn initial_policy(&self) -> Result<Network, Error>;

    /// Collect the next batch; `trial` is the number the first of its trials gets.
    fn collect(&mut self, trial: u32) -> Result<Batch, Diverged>;

    /// The deployable policy that produced episode `i` of the last batch (`None`: not finite).
    fn episode_policy(&self, i: usize) -> Option<Network>;

    /// Learn from the last batch (`steps`: environment steps so far, the batch's included).
    /// `Ok(None)`: no update was due (VPG between the episodes of a batch).
    fn update(&mut self, steps: u64) -> Result<Option<f64>, Diverged>;

    /// The policy the gate validates after the last batch and its update, when the batch is
    /// worth validating; `recorded` of its episodes entered the history.
    fn candidate(&self, recorded: usize) -> Result<Option<Network>, Diverged>;

    /// The largest share of the run's environment steps (training and validations) that the
    /// gate's validations may take: a candidate is not validated while they hold more. 0: no
    /// limit.
    fn validation_share(&self) -> f64 {
        0.0
    }

    /// The gate passed with the last candidate: continue (polish) from it.
    fn passed(&mut self) {}

    /// Trials without progress (a new longest episode, or a better validation) before the
    /// network restarts; 0: never.
    fn restart_after(&self) -> u32 {
        0
    }

    /// Re-initialise the network and the optimiser (the restart rule).
    fn restart(&mut self) -> Result<(), Error> {
        Ok(())
    }

    /// After success: the trials of polishing (0: none), the learner switched to it.
    fn begin_polish(&mut self) -> u32 {
        0
    }

    /// The current deployable policy (after polishing).
    fn current_policy(&self) -> Option<Network> {
        None
    }

    /// The value network's file, for an actor-critic algorithm.
    fn value_file(&self) -> Option<String> {
        None
    }
}
