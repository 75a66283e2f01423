//! A task, the training's side of it, in one file per task: what its policies see and how big
//! they are, the environments training and the gate run (the rig's imperfections of the
//! configuration, and the task's own variants), where a training episode starts, when a
//! validation episode is a success, the held-out scenarios of `sip eval`, and the evaluation
//! after training. The dynamics' side (where an episode starts, when it ends, what a step
//! earns) is [`sip_dynamics::Task`].
//!
//! * [`balance`]: the paper's task, keep the pendulum upright.
//! * [`swingup`]: swing the pendulum up from hanging and balance it.
//! * [`double`]: the double pendulum's balance.
//! * [`double_swingup`]: the double pendulum's swing-up.
//! * [`env`](mod@env): the environment of either pendulum, as the learners and the gate run it.
//! * [`success`]: when an episode is a success (the gate's and the evaluation's rule).
//!
//! Every loop, gate, report and exporter takes a task through [`TaskSpec`]: a new task is a
//! file here and a variant of [`sip_dynamics::Task`].

pub mod balance;
pub mod double;
pub mod double_swingup;
pub mod env;
pub mod success;
pub mod swingup;

use crate::Error;
use crate::evaluate::{Scenario, ScenarioReport, TracePoint};
use crate::train::config::Pendulum;
use crate::train::config::TrainConfig;
use crate::train::record::TrialRecord;
pub use env::{PlantConfig, TrainEnv};
use sip_dynamics::{Env, SipRng, State, Task};
use sip_policy::file::Network;
use sip_policy::net::{Activation, InputLayout};
pub use success::{Success, SuccessTracker};

/// The shape of a network a task trains: its hidden layers, their activation, the gain on the
/// output layer's initial weights (1: as drawn; 0.01: first actions near 0 V; 0: a value
/// network that starts at 0), and the feature scales.
#[derive(Debug, Clone, PartialEq)]
pub struct NetShape {
    /// Hidden layer widths, first to last.
    pub hidden: Vec<usize>,
    /// The hidden layers' activation.
    pub activation: Activation,
    /// Multiplies the output layer's initial weights.
    pub output_gain: f64,
}

/// The evaluation after training: the reports (as JSON for `summary.json`), the lines that
/// say what they mean, and the traces of the rollout figure.
#[derive(Debug, Clone)]
pub struct Evaluation {
    /// `summary.json`'s `evaluation`.
    pub json: serde_json::Value,
    /// The reports, scenario by scenario.
    pub reports: Vec<ScenarioReport>,
    /// What the evaluation says, line by line (printed after training).
    pub lines: Vec<String>,
    /// The rollout figure's rows: a title and a trace each.
    pub traces: Vec<(String, Vec<TracePoint>)>,
}

/// What a task is whatever the configuration: one table at the top of each task's file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskInfo {
    /// What its policies see of the state.
    pub inputs: InputLayout,
    /// When a validation episode (the gate's) succeeds.
    pub success: Success,
    /// The scenarios of `sip eval` for this task, in table order (the double pendulum's are
    /// those its environment models, [`Scenario::DOUBLE`]).
    pub scenarios: &'static [Scenario],
    /// The run directory when `--out` is not given, before `-{seed}` (`runs/seed`).
    pub run_dir: &'static str,
    /// What a training episode is called in messages (`trial`, `episode`).
    pub trial_noun: &'static str,
}

impl TaskInfo {
    /// The run directory of `seed` when `--out` is not given.
    pub fn default_run_dir(&self, seed: u64) -> String {
        format!("{}-{seed}", self.run_dir)
    }
}

/// The result of [`TaskSpec::evaluate`]: `None` when interrupted.
pub type EvaluationResult = Result<Option<Evaluation>, Error>;

/// The training's side of a task (the [module docs](self)).
pub trait TaskSpec: Sync {
    /// What the task is whatever the configuration.
    fn info(&self) -> &'static TaskInfo;

    /// The feature scales of its policies (one per feature of its [`TaskInfo::inputs`]).
    fn obs_scale(&self, cfg: &TrainConfig) -> Vec<f64>;

    /// The policy network of `cfg` (two outputs). Default: the paper's, one ReLU layer of
    /// `cfg.hidden` units.
    fn policy_shape(&self, cfg: &TrainConfig) -> NetShape {
        NetShape { hidden: vec![cfg.hidden], activation: sip_policy::net::Activation::Relu, output_gain: 1.0 }
    }

    /// An actor-critic algorithm's value network (one output), `value_hidden` the algorithm's
    /// own width setting (a task may use its own layers instead). Default: one ReLU layer of
    /// `value_hidden` units, starting at 0.
    fn value_shape(&self, _cfg: &TrainConfig, value_hidden: usize) -> NetShape {
        NetShape { hidden: vec![value_hidden], activation: Activation::Relu, output_gain: 0.0 }
    }

    /// Training environment `k` (a lane of a vectorised algorithm, or an episode): the plant,
    /// the configuration's training conditions and the task's own variants.
    fn plant(&self, cfg: &TrainConfig, k: u32) -> PlantConfig;

    /// The gate's episode `k`: the training conditions (and variants), without truncation.
    fn gate_plant(&self, cfg: &TrainConfig, k: u32) -> PlantConfig {
        self.plant(cfg, k).untruncated()
    }

    /// A training episode's start on the single pendulum after `env`'s reset gave `obs`
    /// (training trial `trial`, 1-based; `rng` is the caller's own stream): a curriculum or
    /// another start moves it. The environment's parameters stay. (A double-pendulum episode
    /// starts where its reset put it.) Default: the reset's draw.
    fn start(
        &self,
        _cfg: &TrainConfig,
        _env: &mut Env,
        obs: State,
        _rng: &mut SipRng,
        _trial: u32,
    ) -> Result<State, Error> {
        Ok(obs)
    }

    /// Is a validation worth running after a batch of `total` episodes of which `failed`
    /// failed? Default: at least one ended and at most a quarter failed.
    fn worth_validating(&self, failed: usize, total: usize) -> bool {
        crate::train::common::worth_validating(failed, total)
    }

    /// The learning curve of a run. Default: episode lengths against the success length.
    fn learning_curve_svg(&self, cfg: &TrainConfig, history: &[TrialRecord]) -> Result<String, Error> {
        crate::report::plots::learning_curve_svg(history, cfg.success_steps, gate_needed(cfg))
    }

    /// The evaluation after training of the policy `net` (`None` when `stop` says so).
    fn evaluate(&self, cfg: &TrainConfig, net: &Network, stop: &dyn Fn() -> bool) -> EvaluationResult;
}

/// A fresh policy of `task`: its network shape, input layout and feature scales, the
/// configuration's initialisation and head, drawn from `rng`.
pub fn policy<T: sip_policy::mlp::Scalar, R: rand::Rng + ?Sized>(
    task: &dyn TaskSpec,
    cfg: &TrainConfig,
    rng: &mut R,
) -> Result<sip_policy::gaussian::GaussianPolicy<T>, Error> {
    let shape = task.policy_shape(cfg);
    sip_policy::gaussian::GaussianPolicy::init(
        task.info().inputs,
        &shape.hidden,
        shape.activation,
        cfg.init,
        shape.output_gain,
        task.obs_scale(cfg),
        cfg.head(),
        rng,
    )
    .map_err(|e| Error::config("hidden", e.to_string()))
}

/// The number of the gate's validation episodes that must succeed, where the run has a gate.
pub fn gate_needed(cfg: &TrainConfig) -> Option<u32> {
    (cfg.gate.episodes > 0).then(|| cfg.gate.needed())
}

/// The task a run of `cfg` trains: [`on`] its pendulum, its task.
pub fn of(cfg: &TrainConfig) -> &'static dyn TaskSpec {
    on(cfg.pendulum, cfg.task)
}

/// The task `task` of the pendulum `pendulum`.
pub fn on(pendulum: Pendulum, task: Task) -> &'static dyn TaskSpec {
    match (pendulum, task) {
        (Pendulum::Single, Task::Balance) => &balance::Balance,
        (Pendulum::Single, Task::SwingUp) => &swingup::SwingUp,
        (Pendulum::Double, Task::Balance) => &double::DoubleBalance,
        (Pendulum::Double, Task::SwingUp) => &double_swingup::DoubleSwingUp,
    }
}

/// The training's side of `task` on the single pendulum ([`on`] it).
pub fn spec(task: Task) -> &'static dyn TaskSpec {
    on(Pendulum::Single, task)
}
