//! `sip_py.Policy` (a weight file with f32 no-alloc inference) and `sip_py.train`.

/// Observations per call of `Policy.mean_action` and `Policy.distribution`, at most (10 million:
/// 320 MB of input and output together).
pub const MAX_ROWS: usize = 10_000_000;

use crate::evaluate::{EvalSettings, Subject};
use crate::{ConfigError, TrainingError, WeightFileError};
use numpy::{PyArray1, PyArrayDyn, PyArrayMethods, PyUntypedArray, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyFloat;
use serde_json::{Value, json};
use sip_dynamics::Task;
use sip_policy::file::{NetF32, Network};
use sip_train::train::config::Pendulum;
use sip_train::{Preset, TrainConfig};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};

/// A trained (or fresh) Gaussian policy: the weight file (the one model; a version-1 file is
/// converted on loading) and its f32 inference.
#[pyclass(module = "sip_py._native", frozen)]
pub struct Policy {
    net: Network,
    f32: NetF32,
}

impl Policy {
    pub(crate) fn from_network(net: Network) -> PyResult<Self> {
        let f32 = net.to_f32();
        f32.as_ref().check().map_err(|e| WeightFileError::new_err(format!("layers: {e}")))?;
        Ok(Self { net, f32 })
    }

    fn scaling(&self) -> (Vec<f64>, f64, f64, f64) {
        let h = self.net.head;
        (self.net.obs_scale.clone(), h.mean_scale, h.std_scale, h.std_floor)
    }

    /// The observations as a float64 array of shape (n,) or (N, n), `n` the policy's state
    /// length (4 for the single pendulum, 6 for the double).
    fn observations<'py>(py: Python<'py>, obs: &Bound<'py, PyAny>, n: usize) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let arr = match obs.cast::<PyArrayDyn<f64>>() {
            Ok(a) => a.clone(),
            Err(_) => {
                if let Ok(u) = obs.cast::<PyUntypedArray>() {
                    crate::require_real(u, "observation")?;
                }
                let np = py.import("numpy")?;
                let a = np.call_method1("asarray", (obs, "float64"))?;
                a.cast_into::<PyArrayDyn<f64>>().map_err(|_| PyTypeError::new_err("observation must be numeric"))?
            }
        };
        let shape = arr.shape().to_vec();
        if !(shape == [n] || (shape.len() == 2 && shape[1] == n)) {
            return Err(PyValueError::new_err(format!(
                "observation must have shape ({n},) or (N, {n}) for this policy (inputs \"{}\"), got {shape:?}",
                if n == 6 { "dip_state" } else { "state or sin_cos" }
            )));
        }
        Ok(arr)
    }

    fn run<'py>(
        &self,
        py: Python<'py>,
        obs: &Bound<'py, PyAny>,
        both: bool,
    ) -> PyResult<(Py<PyAny>, Option<Py<PyAny>>)> {
        let n = self.f32.inputs.state_len();
        let arr = Self::observations(py, obs, n)?;
        let single = arr.ndim() == 1;
        // A documented cap instead of an allocation the interpreter cannot survive.
        if arr.len() / n > MAX_ROWS {
            return Err(PyValueError::new_err(format!(
                "at most {MAX_ROWS} observations per call (got {}): split the batch",
                arr.len() / n
            )));
        }
        let flat: Vec<f64> = match arr.to_vec() {
            Ok(v) => v,
            Err(_) => arr.readonly().as_array().iter().copied().collect(),
        };
        if let Some(i) = flat.iter().position(|v| !v.is_finite()) {
            return Err(PyValueError::new_err(format!("observation must be finite (element {i} is {})", flat[i])));
        }
        // The inference is f32: a value beyond its range would become infinite there.
        if let Some(i) = flat.iter().position(|v| !(*v as f32).is_finite()) {
            return Err(PyValueError::new_err(format!(
                "observation element {i} is {:e}, beyond the f32 range of the inference",
                flat[i]
            )));
        }
        let net = self.f32.as_ref();
        let (means, stds): (Vec<f64>, Vec<f64>) = py.detach(|| {
            flat.chunks_exact(n)
                .map(|c| {
                    // The observation rounded to f32, as the deployed loop sees it.
                    let mut s = [0.0f64; 6];
                    for (d, v) in s.iter_mut().zip(c) {
                        *d = *v as f32 as f64;
                    }
                    let (m, sd) = net.distribution(&s[..n]);
                    (m as f64, sd as f64)
                })
                .unzip()
        });
        if single {
            let m = PyFloat::new(py, means[0]).into_any().unbind();
            let s = both.then(|| PyFloat::new(py, stds[0]).into_any().unbind());
            Ok((m, s))
        } else {
            let m = PyArray1::from_vec(py, means).into_any().unbind();
            let s = both.then(|| PyArray1::from_vec(py, stds).into_any().unbind());
            Ok((m, s))
        }
    }
}

#[pymethods]
impl Policy {
    /// Load a weight file (`sip-policy` JSON). Raises `WeightFileError` naming the problem.
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<Self> {
        let w = Network::load(&path).map_err(|e| {
            // Name the file once (a field's error already does).
            let (shown, msg) = (path.display().to_string(), e.to_string());
            WeightFileError::new_err(if msg.contains(&shown) { msg } else { format!("{shown}: {msg}") })
        })?;
        Self::from_network(w)
    }

    /// Parse the JSON text of a weight file.
    #[staticmethod]
    fn from_json(text: &str) -> PyResult<Self> {
        let w = Network::from_json(text).map_err(|e| WeightFileError::new_err(e.to_string()))?;
        Self::from_network(w)
    }

    /// The weight file as JSON text.
    fn to_json(&self) -> String {
        self.net.to_json()
    }

    /// Pickle support: the weight file's JSON (a restored copy infers bit for bit the same).
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, (String,))> {
        Ok((slf.get_type().getattr("from_json")?, (slf.get().net.to_json(),)))
    }

    /// Write the weight file (atomically for a regular file: a temporary file renamed into
    /// place; through a symbolic link to its target; in place for a device or FIFO).
    fn save(&self, path: PathBuf) -> PyResult<()> {
        sip_train::output::write(&path, self.net.to_json().as_bytes())
            .map_err(|e| WeightFileError::new_err(e.to_string()))
    }

    /// Hidden units H: the first hidden layer's width.
    #[getter]
    fn hidden(&self) -> usize {
        self.net.widths()[1]
    }

    /// The weight file's format version as this policy is written (2; a version-1 file is
    /// converted on loading).
    #[getter]
    fn version(&self) -> u32 {
        sip_policy::file::VERSION as u32
    }

    /// Layer widths, inputs first (the paper's network: `[4, 64, 2]`).
    #[getter]
    fn widths(&self) -> Vec<usize> {
        self.net.widths()
    }

    /// The input layout: `state` or `sin_cos`.
    #[getter]
    fn inputs(&self) -> &'static str {
        self.net.inputs.name()
    }

    /// The task it was trained for (`balance`, `swingup`), or None when the file does not say.
    #[getter]
    fn task(&self) -> Option<String> {
        self.net.task.clone().or_else(|| self.net.metadata.get("task").and_then(|t| t.as_str()).map(str::to_string))
    }

    /// The control period it was trained at, s, or None when the file does not say.
    #[getter]
    fn sample_period_s(&self) -> Option<f64> {
        self.net.sample_period_s
    }

    /// The held-out scenarios of `sip eval` on this policy, the GIL released (see
    /// [`EvalSettings`] for `settings_json`): the JSON of `sip eval --json`'s report for it.
    /// Ctrl-C stops the evaluation and raises `KeyboardInterrupt`.
    fn evaluate(&self, py: Python<'_>, settings_json: &str) -> PyResult<String> {
        evaluate_policy(py, &self.net, &EvalSettings::parse(settings_json)?)
    }

    /// Output and input scaling as a dict (`obs_scale`, `mean_scale`, `std_scale`, `std_floor`).
    #[getter]
    fn scaling_json(&self) -> String {
        let (obs, m, sd, floor) = self.scaling();
        json!({"obs_scale": obs, "mean_scale": m, "std_scale": sd, "std_floor": floor}).to_string()
    }

    /// The file's metadata as JSON text.
    #[getter]
    fn metadata_json(&self) -> String {
        Value::Object(self.net.metadata.clone()).to_string()
    }

    /// The deterministic action (V): a float for an observation of shape (4,), an array of
    /// shape (N,) for (N, 4).
    fn mean_action(&self, py: Python<'_>, obs: &Bound<'_, PyAny>) -> PyResult<Py<PyAny>> {
        Ok(self.run(py, obs, false)?.0)
    }

    /// `(mean, std)` of the Gaussian (V): floats for shape (4,), arrays for (N, 4).
    fn distribution(&self, py: Python<'_>, obs: &Bound<'_, PyAny>) -> PyResult<(Py<PyAny>, Py<PyAny>)> {
        let (m, s) = self.run(py, obs, true)?;
        Ok((m, s.unwrap_or_else(|| py.None())))
    }

    fn __repr__(&self) -> String {
        let (_, m, sd, _) = self.scaling();
        format!(
            "Policy(inputs={}, widths={:?}, mean_scale={m}, std_scale={sd})",
            self.net.inputs.name(),
            self.net.widths()
        )
    }
}

/// The settings (a JSON object of `TrainConfig` keys, optionally with `preset`) laid over the
/// preset by [`TrainConfig::with_overrides`], the same merge as `train --config`.
pub(crate) fn train_config(settings: &str) -> Result<TrainConfig, String> {
    let mut obj = match serde_json::from_str::<Value>(settings) {
        Ok(Value::Object(m)) => m,
        Ok(_) => return Err("settings must be a mapping".into()),
        Err(e) => return Err(format!("settings: {e}")),
    };
    let swing = obj.get("task").and_then(Value::as_str) == Some("swingup");
    let double = obj.get("pendulum").and_then(Value::as_str) == Some("double");
    let preset = match obj.remove("preset") {
        // As `train --task swingup` and `train --double`: their own presets unless one is named.
        None | Some(Value::Null) => Preset::default_for(
            if swing { Task::SwingUp } else { Task::Balance },
            if double { Pendulum::Double } else { Pendulum::Single },
        ),
        Some(Value::String(s)) => Preset::from_name(&s).ok_or_else(|| {
            let names: Vec<&str> = Preset::ALL.iter().map(|p| p.name()).collect();
            format!("unknown preset `{s}` (expected {})", names.join(" or "))
        })?,
        Some(v) => return Err(format!("preset must be a string, got {v}")),
    };
    let mut base = TrainConfig::preset(preset);
    // `plant="plant.toml"`: train around a rig's plant file, as `train --plant`.
    match obj.remove("plant") {
        None | Some(Value::Null) => {}
        Some(Value::String(path)) => {
            base = sip_train::plant::PlantFile::load(&path).map_err(|e| format!("plant: {e}"))?.training(&base);
        }
        Some(v) => return Err(format!("plant must be the path of a plant file, got {v}")),
    }
    let cfg = base.with_overrides(&obj).map_err(|e| e.to_string())?;
    // What the CLI refuses for the swing-up, refused here too (by the same table).
    if cfg.task == sip_dynamics::Task::SwingUp {
        for s in sip_train::train::settings::SETTINGS {
            if let (Some(why), sip_train::train::settings::Target::Key(key)) = (s.not_swingup, s.target)
                && obj.contains_key(key)
            {
                return Err(format!("`{key}` is not a swing-up setting: {why}"));
            }
        }
    }
    Ok(cfg)
}

/// Train with the settings and defaults of the `train` binary, the GIL released (every task
/// and algorithm through the one loop). Returns `(summary_json, policy)`: the run's
/// `summary.json` (as `sip train` writes it, without the post-training evaluation) with the
/// resolved `config` and the `history` added. Ctrl-C stops training and raises
/// `KeyboardInterrupt`.
#[pyfunction]
pub fn train(py: Python<'_>, settings_json: &str) -> PyResult<(String, Policy)> {
    let cfg = train_config(settings_json).map_err(ConfigError::new_err)?;
    let out = run_training(py, &cfg)?;
    let net = trained_weights(&cfg, &out);
    let mut summary = sip_train::report::summary(&cfg, &out, None, out.interrupted);
    summary["config"] = json!(cfg);
    summary["history"] = history_json(&out.history);
    Ok((summary.to_string(), Policy::from_network(net)?))
}

/// The per-trial columns of a run's history.
fn history_json(h: &[sip_train::TrialRecord]) -> serde_json::Value {
    json!({
        "trial": h.iter().map(|r| r.trial).collect::<Vec<_>>(),
        "length": h.iter().map(|r| r.length).collect::<Vec<_>>(),
        "mean_abs_v": h.iter().map(|r| r.mean_abs_v).collect::<Vec<_>>(),
        "mean_std": h.iter().map(|r| r.mean_std).collect::<Vec<_>>(),
        "loss": h.iter().map(|r| r.loss).collect::<Vec<_>>(),
        "restarted": h.iter().map(|r| r.restarted).collect::<Vec<_>>(),
        "return": h.iter().map(|r| r.ret).collect::<Vec<_>>(),
    })
}

/// Train `cfg` with the GIL released, checking for signals every 16 trials (Ctrl-C stops
/// training and raises `KeyboardInterrupt`).
pub(crate) fn run_training(py: Python<'_>, cfg: &TrainConfig) -> PyResult<sip_train::Outcome> {
    detached(py, |stop, on_trial| sip_train::train(cfg, stop, on_trial))
}

/// Run a trainer with the GIL released, checking for signals every 16 trials (Ctrl-C sets the
/// trainer's stop flag and raises `KeyboardInterrupt`); its errors as Python exceptions.
fn detached<T: Send>(
    py: Python<'_>,
    run: impl FnOnce(&AtomicBool, &mut dyn FnMut(&sip_train::TrialRecord)) -> Result<T, sip_train::Error> + Send,
) -> PyResult<T> {
    let stop = AtomicBool::new(false);
    let mut signal: Option<PyErr> = None;
    let outcome = py.detach(|| {
        let mut k = 0u32;
        run(&stop, &mut |_| {
            k += 1;
            if k.is_multiple_of(16)
                && let Err(e) = Python::attach(|py| py.check_signals())
            {
                signal = Some(e);
                stop.store(true, Ordering::Relaxed);
            }
        })
    });
    if let Some(e) = signal {
        return Err(e);
    }
    outcome.map_err(|e| match e {
        sip_train::Error::Config { .. } | sip_train::Error::Dynamics(_) => ConfigError::new_err(e.to_string()),
        _ => TrainingError::new_err(e.to_string()),
    })
}

/// The weight file of a finished run, with its training metadata.
pub(crate) fn trained_weights(cfg: &TrainConfig, out: &sip_train::Outcome) -> Network {
    sip_train::report::weight_file(cfg, out, concat!("sip_py ", env!("CARGO_PKG_VERSION")))
}

/// [`Policy::evaluate`]: the scenarios of the policy's pendulum (by its input layout) and task
/// (default the one its file records, else the balance; the other pendulum's or task's policy
/// refused by [`check_policy`]) on the paper's plant with `params` applied, at the period the
/// policy was trained at, by the f32 inference that is deployed.
fn evaluate_policy(py: Python<'_>, net: &Network, s: &EvalSettings) -> PyResult<String> {
    use sip_train::evaluate::controllers::{check_policy, trained_task};
    let config = |e: String| ConfigError::new_err(format!("evaluate: {e}"));
    let pendulum = if net.inputs.plant() == "double" { Pendulum::Double } else { Pendulum::Single };
    let task = s.task_or(trained_task(net).unwrap_or(Task::Balance))?;
    check_policy(net, pendulum, task).map_err(config)?;
    let dt = match net.sample_period_s {
        Some(h) => sip_dynamics::SamplePeriod::from_seconds(h).map_err(|e| config(format!("sample_period_s: {e}")))?,
        None => sip_dynamics::SamplePeriod::PAPER,
    };
    let mut f32 = sip_train::evaluate::deployed(net).map_err(|e| WeightFileError::new_err(e.to_string()))?;
    let subject = match pendulum {
        Pendulum::Single => Subject::Single(&mut f32, Default::default()),
        Pendulum::Double => Subject::Double(&mut f32, Default::default(), None),
    };
    crate::evaluate::evaluate(py, subject, task, dt, "policy", s)
}
