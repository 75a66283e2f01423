//! The swing-up: swing the pendulum up from hanging and balance it (the self-erecting pendulum).
//!
//! | | |
//! |---|---|
//! | dynamics | [`sip_dynamics::Task::SwingUp`]: starts in the reset box around hanging, the angle free, ends off the track; the alive term of the reward `(1 + cos alpha) / 2` |
//! | policy | `[x, sin alpha, cos alpha, x_dot, alpha_dot]` scaled by `swingup.obs_scale`, the hidden layers of `swingup.hidden` (64, 64 ReLU), the Gaussian head; trained in f32 |
//! | training | episodes of `success_steps` (8 s; the gate's and the evaluations' are 15 s) on the track of `swingup.track_m` (0.32 m); with `swingup.mixed_sensing` the environments cycle through the pairings of the rig's measurement and delay with exact ones; `swingup.spread_starts` of the episodes start anywhere on the circle |
//! | gate | an episode (15 s) succeeds when it stays on the track and within 10 deg of upright for its last 3 s |
//! | evaluation and scenarios | `sip eval --task swingup`'s five ([`Scenario::SWING_UP`]), 50 near-hanging starts each |

use super::{Evaluation, EvaluationResult, NetShape, PlantConfig, Success, TaskInfo, TaskSpec};
use crate::Error;
use crate::evaluate::verdict::{swing_table, swing_verdict};
use crate::evaluate::{Scenario, ScenarioSettings, policy_controller, run_scenario};
use crate::train::config::TrainConfig;
use crate::train::record::TrialRecord;
use rand::Rng;
use sip_dynamics::{Env, EnvConfig, SipRng, State};
use sip_policy::file::Network;
use sip_policy::net::InputLayout;

/// The swing-up task.
#[derive(Debug, Clone, Copy, Default)]
pub struct SwingUp;

/// What the swing-up is.
pub const INFO: TaskInfo = TaskInfo {
    inputs: InputLayout::SinCos,
    success: Success::SWING_UP,
    scenarios: Scenario::of(sip_dynamics::Pendulum::Single, sip_dynamics::Task::SwingUp),
    run_dir: "runs/swingup-seed",
    trial_noun: "episode",
};

impl TaskSpec for SwingUp {
    fn info(&self) -> &'static TaskInfo {
        &INFO
    }

    fn obs_scale(&self, cfg: &TrainConfig) -> Vec<f64> {
        cfg.swingup.obs_scale.to_vec()
    }

    fn policy_shape(&self, cfg: &TrainConfig) -> NetShape {
        let s = &cfg.swingup;
        NetShape { hidden: s.hidden.clone(), activation: s.activation.activation(), output_gain: 0.01 }
    }

    fn value_shape(&self, cfg: &TrainConfig, _: usize) -> NetShape {
        let s = &cfg.swingup;
        NetShape { hidden: s.hidden.clone(), activation: s.activation.activation(), output_gain: 1.0 }
    }

    fn plant(&self, cfg: &TrainConfig, k: u32) -> PlantConfig {
        // Under `mixed_sensing` the environments cycle through the pairings of measurement and
        // delay: the policy meets the rig's measurements and exact ones, late and on time.
        let track = EnvConfig { x_limit: cfg.swingup.track_m, ..cfg.env_config() };
        PlantConfig::Single(variant(&track, cfg.swingup.mixed_sensing, k))
    }

    fn start(&self, cfg: &TrainConfig, env: &mut Env, obs: State, rng: &mut SipRng, _: u32) -> Result<State, Error> {
        let spread = cfg.swingup.spread_starts;
        if spread > 0.0 && rng.random::<f64>() < spread {
            let u = |rng: &mut SipRng, half: f64| half * (2.0 * rng.random::<f64>() - 1.0);
            let s = State::new(u(rng, 0.1), u(rng, std::f64::consts::PI), 0.0, u(rng, 2.0));
            return Ok(env.reset_to(s)?);
        }
        Ok(obs)
    }

    fn worth_validating(&self, _failed: usize, total: usize) -> bool {
        // Training episodes leave the track while the policy learns; a validation is what says
        // whether it swings up.
        total > 0
    }

    fn learning_curve_svg(&self, cfg: &TrainConfig, history: &[TrialRecord]) -> Result<String, Error> {
        crate::report::plots::return_curve_svg(history, super::gate_needed(cfg))
    }

    /// Every swing-up scenario of `sip eval --task swingup`, from the same starts (`sip eval`'s
    /// seed 0; training and the gate draw from streams of the run seed).
    fn evaluate(&self, cfg: &TrainConfig, net: &Network, stop: &dyn Fn() -> bool) -> EvaluationResult {
        let mut ctrl = policy_controller(net)?;
        let base = cfg.nominal_env();
        let settings = ScenarioSettings { episodes: cfg.eval_episodes, ..ScenarioSettings::default() };
        let mut reports = Vec::new();
        let mut trace = Vec::new();
        for s in Scenario::SWING_UP {
            let tr = (s == Scenario::Nominal).then_some(&mut trace);
            let r = run_scenario(&mut *ctrl, &base, s, &settings, tr, stop)?;
            if !r.complete {
                return Ok(None);
            }
            reports.push(r);
        }
        let lines = vec![
            format!("held-out evaluation ({} near-hanging starts per scenario):", cfg.eval_episodes),
            swing_table(&reports).trim_end().to_string(),
            swing_verdict(&reports),
        ];
        Ok(Some(Evaluation {
            json: serde_json::json!(reports),
            reports,
            lines,
            traces: vec![("swing-up, nominal plant".into(), trace)],
        }))
    }
}

/// Variant `k` of the conditions `cfg` under `swingup.mixed_sensing`: `k % 4` picks the
/// measurement (the rig's for 0 and 2, the exact state for 1 and 3) and the actuation delay
/// (the configured one for 0 and 3, none for 1 and 2), so that every pairing occurs; without
/// mixing, `cfg` itself.
pub fn variant(cfg: &EnvConfig, mixed: bool, k: u32) -> EnvConfig {
    if !mixed {
        return *cfg;
    }
    let sensor = if k.is_multiple_of(2) { cfg.sensor } else { sip_dynamics::SensorConfig::default() };
    let action_delay = if k.is_multiple_of(4) || k % 4 == 3 { cfg.action_delay } else { 0 };
    EnvConfig { sensor, action_delay, ..*cfg }
}
