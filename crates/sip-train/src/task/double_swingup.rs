//! The double pendulum's swing-up: swing both links up from hanging and balance them
//! (`pendulum = "double"`, `task = "swingup"`).
//!
//! | | |
//! |---|---|
//! | dynamics | [`sip_dynamics::dip_env::DipEnv`] of [`sip_dynamics::Task::SwingUp`]: starts in the reset box around both links hanging, the angles free, ends off the track; the alive term of the reward the mean of both links' `(1 + cos alpha_i) / 2` |
//! | plant | the IP02 and lower link of `[params]`, the joint and upper link of `[upper]` |
//! | policy | `[x, sin alpha1, cos alpha1, sin alpha2, cos alpha2, x_dot, alpha1_dot, alpha2_dot]` (input layout `dip_sin_cos`) scaled by `swingup.obs_scale` (its sine, cosine and rate scales for both links), the hidden layers of `swingup.hidden`, the Gaussian head; trained in f32 |
//! | training | as the single swing-up's: the track of `swingup.track_m`, the pairings of the rig's measurement and delay with exact ones under `swingup.mixed_sensing` |
//! | gate | an episode succeeds when it stays on the track with both links within 10 deg of upright for its last 3 s |
//! | evaluation and scenarios | `sip eval --double --task swingup`'s nine ([`Scenario::DOUBLE_SWING_UP`]), near-hanging starts |
//!
//! `swingup.spread_starts` does not apply: the double pendulum's episodes start where its reset
//! puts them. Trained by PPO, as the single swing-up (docs/double.md reports what it reaches).

use super::double::{counts, dip_env_config, dip_evaluation, evaluation};
use super::swingup::SwingUp;
use super::{EvaluationResult, NetShape, PlantConfig, Success, TaskInfo, TaskSpec};
use crate::Error;
use crate::evaluate::Scenario;
use crate::evaluate::ScenarioSettings;
use crate::train::config::TrainConfig;
use crate::train::record::TrialRecord;
use sip_policy::file::Network;
use sip_policy::net::InputLayout;

/// The double pendulum's swing-up task.
#[derive(Debug, Clone, Copy, Default)]
pub struct DoubleSwingUp;

/// What the double pendulum's swing-up is.
pub const INFO: TaskInfo = TaskInfo {
    inputs: InputLayout::DipSinCos,
    success: Success::SWING_UP,
    scenarios: Scenario::of(sip_dynamics::Pendulum::Double, sip_dynamics::Task::SwingUp),
    run_dir: "runs/double-swingup-seed",
    trial_noun: "episode",
};

impl TaskSpec for DoubleSwingUp {
    fn info(&self) -> &'static TaskInfo {
        &INFO
    }

    /// The single swing-up's `[x, sin, cos, x_dot, alpha_dot]` scales: each link's sine and
    /// cosine by the angle's, both links' rates by the rate's.
    fn obs_scale(&self, cfg: &TrainConfig) -> Vec<f64> {
        let s = cfg.swingup.obs_scale;
        vec![s[0], s[1], s[2], s[1], s[2], s[3], s[4], s[4]]
    }

    fn policy_shape(&self, cfg: &TrainConfig) -> NetShape {
        SwingUp.policy_shape(cfg)
    }

    fn value_shape(&self, cfg: &TrainConfig, value_hidden: usize) -> NetShape {
        SwingUp.value_shape(cfg, value_hidden)
    }

    /// The single swing-up's environment `k` (its track, its pairing of measurement and
    /// delay) carried onto the double pendulum.
    fn plant(&self, cfg: &TrainConfig, k: u32) -> PlantConfig {
        match SwingUp.plant(cfg, k) {
            PlantConfig::Single(e) => PlantConfig::Double(dip_env_config(&e, &cfg.upper)),
            double => double,
        }
    }

    fn worth_validating(&self, failed: usize, total: usize) -> bool {
        SwingUp.worth_validating(failed, total)
    }

    fn learning_curve_svg(&self, cfg: &TrainConfig, history: &[TrialRecord]) -> Result<String, Error> {
        SwingUp.learning_curve_svg(cfg, history)
    }

    /// Every swing-up scenario of `sip eval --double --task swingup` on the full track, from
    /// the same starts (`sip eval`'s seed 0).
    fn evaluate(&self, cfg: &TrainConfig, net: &Network, stop: &dyn Fn() -> bool) -> EvaluationResult {
        let settings = ScenarioSettings {
            episodes: cfg.eval_episodes,
            tap_alpha_dot: cfg.tap_alpha_dot,
            ..ScenarioSettings::default()
        };
        let Some(reports) = evaluation(cfg, net, Scenario::DOUBLE_SWING_UP, &settings, stop)? else {
            return Ok(None);
        };
        let first = format!("held-out evaluation ({} near-hanging starts per scenario):", cfg.eval_episodes);
        let upright = counts(&reports, |r| r.swingup.map_or(0, |u| u.succeeded));
        let last = format!("double swing-up, held-out episodes upright for the last 3 s: {upright}");
        Ok(Some(dip_evaluation(vec![first], reports, last)))
    }
}
