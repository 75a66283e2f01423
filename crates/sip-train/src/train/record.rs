//! What every training run records: one row per trial, and why it ended.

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
    /// Successful episodes of a gate validation run after this trial (empty when none ran).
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
