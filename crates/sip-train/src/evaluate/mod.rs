//! How a controller is judged.
//!
//! * [`runner`]: one closed-loop episode of any [`sip_control::Controller`] on an environment,
//!   the one loop behind every evaluation, with a per-step hook for statistics and traces.
//! * [`scenario`]: named scenarios (`sip eval`'s table: nominal, long, tap, noise, play,
//!   mismatch, region) and [`scenario::ScenarioSpec`], the general form the post-training
//!   balance and tap tests also take.
//! * [`double`]: the double pendulum's scenarios and recovered region.
//! * `pool`: the statistics of a scenario's episodes, one pool for both pendulums.
//! * [`controllers`]: the controllers by name: a weight file's policy, LQR, PID, SDRE.

pub mod controllers;
pub mod double;
mod pool;
pub mod runner;
pub mod scenario;
pub mod verdict;

pub use controllers::{BoxedController, Classical, deployed, policy_controller};
pub use runner::{EpisodeEnd, StepRecord, TracePoint, run_episode};
pub use scenario::{
    RegionMap, Scenario, ScenarioReport, ScenarioSettings, ScenarioSpec, Start, run_scenario, run_spec,
};

use serde::Serialize;

/// One controller's evaluation on its scenarios, as `sip eval --json` writes it (a list of
/// them) and `sip_py.Policy.evaluate` returns it: the same keys for both pendulums (`gain`
/// and `verdict` null where the controller or pendulum has none).
#[derive(Debug, Clone, Serialize)]
pub struct EvalDocument<'a, R: Serialize> {
    /// The controller's label.
    pub controller: &'a str,
    /// `single` or `double`.
    pub plant: &'static str,
    /// The LQR's gain, where the controller is the double pendulum's LQR.
    pub gain: Option<&'a [f64]>,
    /// `balance` or `swingup`.
    pub task: &'static str,
    /// The evaluation's seed (as in `settings`).
    pub seed: u64,
    /// Episodes per scenario (as in `settings`).
    pub episodes: u32,
    /// The scenarios' settings.
    pub settings: &'a ScenarioSettings,
    /// One report per scenario run, in order.
    pub scenarios: &'a [R],
    /// Every scenario asked for ran to its end (not interrupted).
    pub complete: bool,
    /// Wall time of the evaluation, s.
    pub wall_seconds: f64,
    /// The single pendulum's verdict line ([`verdict::verdict`], [`verdict::swing_verdict`]).
    pub verdict: Option<&'a str>,
}

/// A scenario's report that says whether it ran to its end.
pub trait Completed {
    /// The scenario ran to its end (not interrupted).
    fn completed(&self) -> bool;
}

impl Completed for ScenarioReport {
    fn completed(&self) -> bool {
        self.complete
    }
}

impl Completed for double::DipReport {
    fn completed(&self) -> bool {
        self.complete
    }
}

impl<'a, R: Serialize + Completed> EvalDocument<'a, R> {
    /// The report of `controller` on `pendulum`'s `task` under `settings`: its `reports` of
    /// the `asked` scenarios (complete when all of them ran to their end) and the wall time;
    /// no gain or verdict (set them by struct update).
    pub fn new(
        controller: &'a str,
        pendulum: sip_dynamics::Pendulum,
        task: sip_dynamics::Task,
        settings: &'a ScenarioSettings,
        reports: &'a [R],
        asked: usize,
        wall_seconds: f64,
    ) -> Self {
        let complete = reports.len() == asked && reports.iter().all(Completed::completed);
        Self {
            controller,
            plant: pendulum.name(),
            gain: None,
            task: task.name(),
            seed: settings.seed,
            episodes: settings.episodes,
            settings,
            scenarios: reports,
            complete,
            wall_seconds,
            verdict: None,
        }
    }

    /// The document as JSON, its keys sorted.
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::to_value(self).unwrap_or(serde_json::Value::Null)
    }
}

/// `ctrl` on the single pendulum's `scenarios` of `base`, in order, stopping after the first
/// that was interrupted; with `traced`, one episode's trace per scenario (else empty).
pub fn evaluate_single(
    ctrl: &mut dyn sip_control::Controller,
    base: &sip_dynamics::EnvConfig,
    scenarios: &[Scenario],
    settings: &ScenarioSettings,
    traced: bool,
    interrupted: &dyn Fn() -> bool,
) -> Result<(Vec<ScenarioReport>, Vec<Vec<TracePoint>>), crate::Error> {
    let (mut reports, mut traces) = (Vec::new(), Vec::new());
    for s in scenarios {
        let mut trace = Vec::new();
        let r = run_scenario(ctrl, base, *s, settings, traced.then_some(&mut trace), interrupted)?;
        let complete = r.complete;
        reports.push(r);
        traces.push(trace);
        if !complete {
            break;
        }
    }
    Ok((reports, traces))
}

/// `ctrl` on the double pendulum's `scenarios` of `base`, in order, stopping after the first
/// that was interrupted.
pub fn evaluate_double(
    ctrl: &mut dyn sip_control::Controller<6>,
    base: &sip_dynamics::dip_env::DipEnvConfig,
    scenarios: &[Scenario],
    settings: &ScenarioSettings,
    interrupted: &dyn Fn() -> bool,
) -> Result<Vec<double::DipReport>, crate::Error> {
    let mut reports = Vec::new();
    for s in scenarios {
        let r = double::run_dip_scenario(ctrl, base, *s, settings, interrupted)?;
        let complete = r.complete;
        reports.push(r);
        if !complete {
            break;
        }
    }
    Ok(reports)
}
