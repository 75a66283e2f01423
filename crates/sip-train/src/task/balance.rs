//! The balance task (the paper's): keep the pendulum upright and the cart on the track.
//!
//! | | |
//! |---|---|
//! | dynamics | [`sip_dynamics::Task::Balance`]: starts in the reset box around upright, ends beyond `alpha_limit` (12 deg) or off the track (0.4 m) |
//! | policy | the paper's network: `[x, alpha, x_dot, alpha_dot]` scaled by `obs_scale`, `hidden` ReLU units (64), the Gaussian head |
//! | training start | the reset box; with `curriculum_trials`, a box growing linearly from a fifth of it to all of it |
//! | gate | an episode succeeds when it survives (and the pooled RMS of `x` must stay within `gate.max_rms_x_m`) |
//! | evaluation | 20 fresh five-minute balances on the nominal plant and a 0.5 rad/s tap 10 s into a 20 s run |
//! | scenarios | every scenario of `sip eval` ([`Scenario::ALL`]) |

use super::{Evaluation, EvaluationResult, PlantConfig, Success, TaskInfo, TaskSpec};
use crate::Error;
use crate::evaluate::scenario::Settle;
use crate::evaluate::{Scenario, ScenarioSpec, Start, TracePoint, policy_controller, run_spec};
use crate::train::common::{derive_seed, stream};
use crate::train::config::TrainConfig;
use serde_json::json;
use sip_dynamics::{DisturbanceConfig, Env, EnvConfig, SipRng, State, Tap};
use sip_policy::file::Network;
use sip_policy::net::InputLayout;

/// The initial state of the rollout figure: a 0.02 rad (1.1 deg) tilt at rest.
pub const PLOT_INITIAL: State = State::new(0.0, 0.02, 0.0, 0.0);

/// The balance task.
#[derive(Debug, Clone, Copy, Default)]
pub struct Balance;

/// What the balance is.
pub const INFO: TaskInfo = TaskInfo {
    inputs: InputLayout::State,
    success: Success::Survived,
    scenarios: Scenario::of(sip_dynamics::Pendulum::Single, sip_dynamics::Task::Balance),
    run_dir: "runs/seed",
    trial_noun: "trial",
};

impl TaskSpec for Balance {
    fn info(&self) -> &'static TaskInfo {
        &INFO
    }

    fn obs_scale(&self, cfg: &TrainConfig) -> Vec<f64> {
        cfg.obs_scale.to_vec()
    }

    fn plant(&self, cfg: &TrainConfig, _k: u32) -> PlantConfig {
        PlantConfig::Single(cfg.env_config())
    }

    fn start(&self, cfg: &TrainConfig, env: &mut Env, obs: State, _: &mut SipRng, trial: u32) -> Result<State, Error> {
        let c = cfg.curriculum_trials;
        if c == 0 {
            return Ok(obs);
        }
        let scale = 0.2 + 0.8 * (trial as f64 / c as f64).min(1.0);
        let (lo, hi) = (cfg.reset_low, cfg.reset_high);
        let s = env.state().to_array();
        let shrunk = std::array::from_fn(|i| {
            let centre = 0.5 * (lo[i] + hi[i]);
            centre + (s[i] - centre) * scale
        });
        // The plant drawn by the reset stays; only the initial state moves towards the centre.
        Ok(env.reset_to(State::from_array(shrunk)).unwrap_or(obs))
    }

    fn evaluate(&self, cfg: &TrainConfig, net: &Network, stop: &dyn Fn() -> bool) -> EvaluationResult {
        let mut ctrl = policy_controller(net)?;
        let env = cfg.nominal_env();
        let balance = ScenarioSpec {
            name: "balance".into(),
            env,
            episodes: cfg.eval_episodes,
            seconds: cfg.eval_seconds,
            start: Start::Draw { seed: derive_seed(cfg.seed, stream::EVALUATION) },
            settle: None,
            plants: None,
        };
        let tapped = Tap::Pendulum { time: 10.0, delta_alpha_dot: cfg.tap_alpha_dot };
        let tap = ScenarioSpec {
            name: "tap".into(),
            env: EnvConfig { disturbance: DisturbanceConfig { tap: Some(tapped), ..env.disturbance }, ..env },
            episodes: 1,
            seconds: 20.0,
            start: Start::Fixed { state: PLOT_INITIAL, seed: 0 },
            settle: Some(Settle { time: 10.0, band_deg: 1.0 }),
            plants: None,
        };
        let plain = ScenarioSpec { name: "unperturbed".into(), settle: None, env, ..tap.clone() };
        let (mut tr_plain, mut tr_tap): (Vec<TracePoint>, Vec<TracePoint>) = (Vec::new(), Vec::new());
        let balance = run_spec(&mut *ctrl, &balance, None, stop)?;
        let tap = run_spec(&mut *ctrl, &tap, Some(&mut tr_tap), stop)?;
        let plain_report = run_spec(&mut *ctrl, &plain, Some(&mut tr_plain), stop)?;
        if !(balance.complete && tap.complete && plain_report.complete) {
            return Ok(None);
        }
        let line = format!(
            "balance test: {}/{} episodes balanced {} s (mean {:.1} s); tap test ({} rad/s at 10 s): {}",
            balance.survived,
            balance.episodes,
            cfg.eval_seconds,
            balance.mean_survival_s,
            cfg.tap_alpha_dot,
            if tap.survived == 1 { "recovered" } else { "fell" }
        );
        Ok(Some(Evaluation {
            json: json!({"balance": balance, "tap": tap}),
            reports: vec![balance, tap],
            lines: vec![line],
            traces: vec![("unperturbed".into(), tr_plain), ("tap at 10 s".into(), tr_tap)],
        }))
    }
}
