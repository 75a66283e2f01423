//! `Policy.evaluate` and `Controller.evaluate`: the held-out scenarios of `sip eval` from Python,
//! through the one evaluation of the CLI ([`sip_train::evaluate::evaluate_single`],
//! [`sip_train::evaluate::evaluate_double`]) and its report
//! ([`sip_train::evaluate::EvalDocument`]), the GIL released.

use crate::ConfigError;
use pyo3::prelude::*;
use sip_dynamics::dip::{DipParams, UpperLink};
use sip_dynamics::dip_env::DipEnvConfig;
use sip_dynamics::{EnvConfig, PARAM_NAMES, Params, Pendulum, SamplePeriod, Task};
use sip_train::evaluate::verdict::{swing_verdict, verdict};
use sip_train::evaluate::{EvalDocument, Scenario, ScenarioSettings, evaluate_double, evaluate_single};
use std::collections::BTreeMap;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};

/// What `evaluate` takes (the flags of `sip eval`).
#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct EvalSettings {
    /// `balance` or `swingup`; default the subject's own task.
    #[serde(default)]
    task: Option<String>,
    /// Scenario names; default every one of the pendulum's task.
    #[serde(default)]
    scenarios: Vec<String>,
    /// Episodes per scenario.
    episodes: u32,
    /// The seed of the initial states and noise.
    seed: u64,
    /// The `tap` scenario's pendulum tap, rad/s.
    tap: f64,
    /// Parameter overrides by name on the paper's plant (the double pendulum's `[upper]` names
    /// too); absent: the subject's own plant (a controller's design plant, the paper's for a
    /// policy).
    #[serde(default)]
    params: Option<BTreeMap<String, f64>>,
    /// The subject's label in the report; absent: its own.
    #[serde(default)]
    label: Option<String>,
}

impl EvalSettings {
    /// The settings of `settings_json`, refused naming what is wrong.
    pub fn parse(settings_json: &str) -> PyResult<Self> {
        serde_json::from_str(settings_json).map_err(config)
    }

    /// The task asked for, else `default`.
    pub fn task_or(&self, default: Task) -> PyResult<Task> {
        match &self.task {
            Some(name) => Task::from_name(name).ok_or_else(|| config(format!("task {name:?}: balance or swingup"))),
            None => Ok(default),
        }
    }
}

/// What is evaluated: a controller of either pendulum, with the plant it is evaluated on when
/// `params` is not given.
pub(crate) enum Subject<'a> {
    /// A controller of the single pendulum's state.
    Single(&'a mut (dyn sip_control::Controller + Send), Params),
    /// A controller of the double pendulum's state, and its gain where it is the LQR (the
    /// report's `gain`, as `sip eval --double`'s).
    Double(&'a mut (dyn sip_control::Controller<6> + Send), DipParams, Option<[f64; 6]>),
}

fn config(e: impl std::fmt::Display) -> PyErr {
    ConfigError::new_err(format!("evaluate: {e}"))
}

/// `s.params` laid over the paper's plant, or `own` where there are none.
fn single_plant(s: &EvalSettings, own: Params) -> PyResult<Params> {
    let Some(overrides) = &s.params else { return Ok(own) };
    let mut p = Params::default();
    for (name, v) in overrides {
        p.set(name, *v).map_err(|_| {
            config(format!("params: unknown parameter `{name}` (those are {})", PARAM_NAMES.join(", ")))
        })?;
    }
    p.validate().map_err(|e| config(format!("params: {e}")))?;
    Ok(p)
}

/// [`single_plant`] for the double pendulum (its `[upper]` names too).
fn double_plant(s: &EvalSettings, own: DipParams) -> PyResult<DipParams> {
    let Some(overrides) = &s.params else { return Ok(own) };
    let mut p = DipParams::default();
    for (name, v) in overrides {
        p.set(name, *v).map_err(|_| {
            config(format!(
                "params: unknown parameter `{name}` (those are {}, and {})",
                PARAM_NAMES.join(", "),
                UpperLink::NAMES.join(", ")
            ))
        })?;
    }
    p.validate().map_err(|e| config(format!("params: {e}")))?;
    Ok(p)
}

/// The held-out scenarios of `task` for `subject`, sampled every `dt`, labelled `label` unless
/// the settings name one: the JSON of `sip eval --json`'s report. Ctrl-C stops the evaluation
/// and raises `KeyboardInterrupt`.
pub(crate) fn evaluate(
    py: Python<'_>,
    subject: Subject<'_>,
    task: Task,
    dt: SamplePeriod,
    label: &str,
    s: &EvalSettings,
) -> PyResult<String> {
    let pendulum = match subject {
        Subject::Single(..) => Pendulum::Single,
        Subject::Double(..) => Pendulum::Double,
    };
    let scenarios = Scenario::select(&s.scenarios, pendulum, task).map_err(|e| config(format!("scenarios: {e}")))?;
    let settings =
        ScenarioSettings { episodes: s.episodes, seed: s.seed, tap_alpha_dot: s.tap, ..ScenarioSettings::default() };
    settings.validate().map_err(config)?;
    let label = s.label.as_deref().unwrap_or(label);
    // Ctrl-C is checked every 1024 steps from the evaluation's own thread (Python runs its
    // signal handlers in the main thread only), the GIL taken for the check alone.
    let stop = AtomicBool::new(false);
    let steps = AtomicU32::new(0);
    let signal: Mutex<Option<PyErr>> = Mutex::new(None);
    let interrupted = || {
        if steps.fetch_add(1, Ordering::Relaxed) % 1024 == 1023
            && let Err(e) = Python::attach(|py| py.check_signals())
        {
            stop.store(true, Ordering::Relaxed);
            if let Ok(mut slot) = signal.lock() {
                *slot = Some(e);
            }
        }
        stop.load(Ordering::Relaxed)
    };
    let started = std::time::Instant::now();
    let run = |work: &mut (dyn FnMut() -> Result<serde_json::Value, sip_train::Error> + Send)| {
        let out = py.detach(work);
        if let Some(e) = signal.lock().ok().and_then(|mut s| s.take()) {
            return Err(e);
        }
        out.map_err(config)
    };
    let doc = match subject {
        Subject::Single(ctrl, own) => {
            let params = single_plant(s, own)?;
            let task_env = if task == Task::SwingUp { EnvConfig::swing_up() } else { EnvConfig::default() };
            let base = EnvConfig { dt, params, ..task_env };
            run(&mut || {
                let (reports, _) = evaluate_single(&mut *ctrl, &base, &scenarios, &settings, false, &interrupted)?;
                let verdict = if task == Task::SwingUp { swing_verdict(&reports) } else { verdict(&reports) };
                let secs = started.elapsed().as_secs_f64();
                let doc = EvalDocument::new(label, pendulum, task, &settings, &reports, scenarios.len(), secs);
                Ok(EvalDocument { verdict: Some(&verdict), ..doc }.to_json())
            })?
        }
        Subject::Double(ctrl, own, gain) => {
            let params = double_plant(s, own)?;
            let task_env = if task == Task::SwingUp { DipEnvConfig::swing_up() } else { DipEnvConfig::default() };
            let base = DipEnvConfig { dt, params, ..task_env };
            run(&mut || {
                let reports = evaluate_double(&mut *ctrl, &base, &scenarios, &settings, &interrupted)?;
                let secs = started.elapsed().as_secs_f64();
                let doc = EvalDocument::new(label, pendulum, task, &settings, &reports, scenarios.len(), secs);
                Ok(EvalDocument { gain: gain.as_ref().map(|g| g.as_slice()), ..doc }.to_json())
            })?
        }
    };
    Ok(doc.to_string())
}
