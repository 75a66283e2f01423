//! The double pendulum's balance: keep both links upright and the cart on the track
//! (`pendulum = "double"`).
//!
//! | | |
//! |---|---|
//! | dynamics | [`sip_dynamics::dip_env::DipEnv`]: starts in the reset box around upright (the single pendulum's box, its `alpha` range for both links and its `alpha_dot` range for both rates), ends when either link is beyond `alpha_limit` (12 deg) or the cart off the track (0.4 m) |
//! | plant | the IP02 and lower link of `[params]`, the joint and upper link of `[upper]` ([`DipParams`]) |
//! | training conditions | the run's `[randomize]`, `[sensing]`, `[actuation]` and `[taps]` on the double pendulum ([`dip_env_config`]) |
//! | policy | `[x, alpha1, alpha2, x_dot, alpha1_dot, alpha2_dot]` (input layout `dip_state`, unscaled: ARS normalises the states itself), `hidden` ReLU units, the Gaussian head |
//! | training start | the reset box (no curriculum) |
//! | gate | an episode succeeds when it survives (and the pooled RMS of `x` must stay within `gate.max_rms_x_m`) |
//! | evaluation | `sip eval --double`'s `nominal`, `tap` and `rig` on fresh seeds, `eval_episodes` each |
//! | scenarios | `sip eval --double`'s ([`Scenario::DOUBLE`]): the single pendulum's that the double's environment models |
//!
//! Its preset trains it by ARS (linear; MLP and odd MLP too: the double pendulum's EOM are odd in
//! `(x, alpha1, alpha2, V)` as the single's are); VPG and PPO run on it through the same loop.

use super::{Evaluation, EvaluationResult, PlantConfig, Success, TaskInfo, TaskSpec};
use crate::Error;
use crate::evaluate::Scenario;
use crate::evaluate::ScenarioSettings;
use crate::evaluate::deployed;
use crate::evaluate::double::{DipReport, dip_table, run_dip_scenario};
use crate::train::common::{derive_seed, stream};
use crate::train::config::TrainConfig;
use serde_json::json;
use sip_dynamics::dip::{DipParams, UpperLink};
use sip_dynamics::dip_env::{DipEnvConfig, DipRandomization, DipSensorConfig};
use sip_dynamics::{EnvConfig, PARAM_NAMES};
use sip_policy::file::Network;
use sip_policy::net::InputLayout;

/// The scenarios of the evaluation after training.
pub const EVALUATION: [Scenario; 3] = [Scenario::Nominal, Scenario::Tap, Scenario::Rig];

/// The double pendulum's balance task.
#[derive(Debug, Clone, Copy, Default)]
pub struct DoubleBalance;

/// What the double pendulum's balance is.
pub const INFO: TaskInfo = TaskInfo {
    inputs: InputLayout::DipState,
    success: Success::Survived,
    scenarios: Scenario::of(sip_dynamics::Pendulum::Double, sip_dynamics::Task::Balance),
    run_dir: "runs/double-seed",
    trial_noun: "trial",
};

/// The double pendulum of the single pendulum's environment `e` with the joint and upper link
/// `upper`: `e`'s task (the balance or the swing-up), the IP02 and the lower link of `e`; the
/// same integrator, period, limits, step limit, actuation, disturbances and reward; the reset
/// box with `e`'s `alpha` range for both links and its `alpha_dot` range for both rates; the
/// sensor's noise and resolution of the pivot for the joint too; the randomisation's factors
/// of `mp` for the joint's and upper link's masses, of `lp` for `l2` and of `bp` for `b2`.
pub fn dip_env_config(e: &EnvConfig, upper: &UpperLink) -> DipEnvConfig {
    let both = |a: [f64; 4]| [a[0], a[1], a[1], a[2], a[3], a[3]];
    let factor =
        |name: &str| PARAM_NAMES.iter().position(|n| *n == name).map_or((1.0, 1.0), |i| e.randomization.factors[i]);
    let s = e.sensor;
    DipEnvConfig {
        task: e.task,
        params: DipParams { ip02: e.params, upper: *upper },
        integrator: e.integrator,
        dt: e.dt,
        x_limit: e.x_limit,
        alpha_limit: e.alpha_limit,
        max_steps: e.max_steps,
        reset_low: both(e.reset_low),
        reset_high: both(e.reset_high),
        voltage_limit: e.voltage_limit,
        action_delay: e.action_delay,
        sensor: DipSensorConfig {
            noise_std: both(s.noise_std),
            quantize: s.quantize,
            cart_m_per_count: s.cart_m_per_count,
            lower_rad_per_count: s.pendulum_rad_per_count,
            joint_rad_per_count: s.pendulum_rad_per_count,
            velocity: s.velocity,
        },
        disturbance: e.disturbance,
        randomization: DipRandomization {
            ip02: e.randomization,
            links: [factor("mp"), factor("mp"), factor("lp"), factor("bp")],
        },
        reward: e.reward,
    }
}

impl TaskSpec for DoubleBalance {
    fn info(&self) -> &'static TaskInfo {
        &INFO
    }

    fn obs_scale(&self, _: &TrainConfig) -> Vec<f64> {
        vec![1.0; 6]
    }

    fn plant(&self, cfg: &TrainConfig, _k: u32) -> PlantConfig {
        PlantConfig::Double(dip_env_config(&cfg.env_config(), &cfg.upper))
    }

    fn evaluate(&self, cfg: &TrainConfig, net: &Network, stop: &dyn Fn() -> bool) -> EvaluationResult {
        let settings = ScenarioSettings {
            episodes: cfg.eval_episodes,
            seed: derive_seed(cfg.seed, stream::EVALUATION),
            tap_alpha_dot: cfg.tap_alpha_dot,
            ..ScenarioSettings::default()
        };
        let Some(reports) = evaluation(cfg, net, &EVALUATION, &settings, stop)? else {
            return Ok(None);
        };
        let line = format!("double pendulum, held-out episodes balanced: {}", counts(&reports, |r| r.survived));
        Ok(Some(dip_evaluation(Vec::new(), reports, line)))
    }
}

/// The double-pendulum evaluation after training of `net`: each of `scenarios` on the run's
/// nominal double pendulum (its task's), `None` when interrupted.
pub(super) fn evaluation(
    cfg: &TrainConfig,
    net: &Network,
    scenarios: &[Scenario],
    settings: &ScenarioSettings,
    interrupted: &dyn Fn() -> bool,
) -> Result<Option<Vec<DipReport>>, Error> {
    let mut ctrl = deployed(net)?;
    let base = dip_env_config(&cfg.nominal_env(), &cfg.upper);
    let mut reports = Vec::new();
    for s in scenarios {
        let r = run_dip_scenario(&mut ctrl, &base, *s, settings, interrupted)?;
        if !r.complete {
            return Ok(None);
        }
        reports.push(r);
    }
    Ok(Some(reports))
}

/// `scenario n/episodes, ...` of the reports, `n` what `count` reads of each.
pub(super) fn counts(reports: &[DipReport], count: fn(&DipReport) -> u32) -> String {
    reports.iter().map(|r| format!("{} {}/{}", r.scenario, count(r), r.episodes)).collect::<Vec<_>>().join(", ")
}

/// The [`Evaluation`] of the double pendulum's `reports`: `summary.json`'s object by scenario,
/// the lines `first`, the table and `last`.
pub(super) fn dip_evaluation(first: Vec<String>, reports: Vec<DipReport>, last: String) -> Evaluation {
    let mut lines = first;
    lines.push(dip_table(&reports).trim_end().to_string());
    lines.push(last);
    Evaluation {
        json: reports.iter().map(|r| (r.scenario.clone(), json!(r))).collect::<serde_json::Map<_, _>>().into(),
        reports: Vec::new(),
        lines,
        traces: Vec::new(),
    }
}
