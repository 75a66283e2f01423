//! `sip_py.Policy` (a weight file with f32 no-alloc inference) and `sip_py.train`.

use crate::{ConfigError, TrainingError, WeightFileError};
use numpy::{PyArray1, PyArrayDyn, PyArrayMethods, PyUntypedArray, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyFloat;
use serde_json::{Value, json};
use sip_policy::file::{AnyWeights, RUNTIME_HIDDEN_SIZES, Weights, with_policy};
use sip_train::{Preset, TrainConfig};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};

type Dist = Box<dyn Fn([f32; 4]) -> (f32, f32) + Send + Sync>;

/// A trained (or fresh) Gaussian policy: the weight file (version 1, or a deeper version 2
/// network) and its f32 inference.
#[pyclass(module = "sip_py._native", frozen)]
pub struct Policy {
    weights: AnyWeights,
    dist: Dist,
}

impl Policy {
    pub(crate) fn from_weights(weights: Weights) -> PyResult<Self> {
        Self::from_any(AnyWeights::V1(weights))
    }

    pub(crate) fn from_any(weights: AnyWeights) -> PyResult<Self> {
        let dist = match &weights {
            AnyWeights::V1(w) => {
                with_policy!(w, p => Box::new(move |o: [f32; 4]| p.distribution(o)) as Dist).map_err(|_| {
                    WeightFileError::new_err(format!(
                        "hidden size {} is not one of {RUNTIME_HIDDEN_SIZES:?}",
                        w.hidden()
                    ))
                })?
            }
            AnyWeights::V2(n) => {
                let f = n.to_f32();
                f.as_ref().check().map_err(|e| WeightFileError::new_err(format!("layers: {e}")))?;
                Box::new(move |o: [f32; 4]| f.as_ref().distribution(o.map(|v| v as f64))) as Dist
            }
        };
        Ok(Self { weights, dist })
    }

    fn scaling(&self) -> (Vec<f64>, f64, f64, f64) {
        match &self.weights {
            AnyWeights::V1(w) => {
                let s = w.scaling;
                (s.obs_scale.to_vec(), s.mean_scale, s.std_scale, s.std_floor)
            }
            AnyWeights::V2(n) => (n.obs_scale.clone(), n.mean_scale, n.std_scale, n.std_floor),
        }
    }

    /// The observations as a float64 array of shape (4,) or (N, 4).
    fn observations<'py>(py: Python<'py>, obs: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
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
        if !(shape == [4] || (shape.len() == 2 && shape[1] == 4)) {
            return Err(PyValueError::new_err(format!("observation must have shape (4,) or (N, 4), got {shape:?}")));
        }
        Ok(arr)
    }

    fn run<'py>(
        &self,
        py: Python<'py>,
        obs: &Bound<'py, PyAny>,
        both: bool,
    ) -> PyResult<(Py<PyAny>, Option<Py<PyAny>>)> {
        let arr = Self::observations(py, obs)?;
        let single = arr.ndim() == 1;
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
        let dist = &self.dist;
        let (means, stds): (Vec<f64>, Vec<f64>) = py.detach(|| {
            flat.chunks_exact(4)
                .map(|c| {
                    let (m, s) = dist([c[0] as f32, c[1] as f32, c[2] as f32, c[3] as f32]);
                    (m as f64, s as f64)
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
        let w = AnyWeights::load(&path).map_err(|e| WeightFileError::new_err(format!("{}: {e}", path.display())))?;
        Self::from_any(w)
    }

    /// Parse the JSON text of a weight file.
    #[staticmethod]
    fn from_json(text: &str) -> PyResult<Self> {
        let w = AnyWeights::from_json(text).map_err(|e| WeightFileError::new_err(e.to_string()))?;
        Self::from_any(w)
    }

    /// The weight file as JSON text.
    fn to_json(&self) -> String {
        self.weights.to_json()
    }

    /// Pickle support: the weight file's JSON (a restored copy infers bit for bit the same).
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, (String,))> {
        Ok((slf.get_type().getattr("from_json")?, (slf.get().weights.to_json(),)))
    }

    /// Write the weight file (atomically for a regular file: a temporary file renamed into
    /// place; through a symbolic link to its target; in place for a device or FIFO).
    fn save(&self, path: PathBuf) -> PyResult<()> {
        sip_train::output::write(&path, self.weights.to_json().as_bytes())
            .map_err(|e| WeightFileError::new_err(e.to_string()))
    }

    /// Hidden units H (version 2: the first hidden layer's width).
    #[getter]
    fn hidden(&self) -> usize {
        match &self.weights {
            AnyWeights::V1(w) => w.hidden(),
            AnyWeights::V2(n) => n.widths()[1],
        }
    }

    /// The weight file's format version (1, or 2 for a deeper network).
    #[getter]
    fn version(&self) -> u32 {
        match self.weights {
            AnyWeights::V1(_) => 1,
            AnyWeights::V2(_) => 2,
        }
    }

    /// Layer widths, inputs first (version 1: `[4, H, 2]`).
    #[getter]
    fn widths(&self) -> Vec<usize> {
        self.weights.network().widths()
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
        let meta = match &self.weights {
            AnyWeights::V1(w) => w.metadata.clone(),
            AnyWeights::V2(n) => n.metadata.clone(),
        };
        Value::Object(meta).to_string()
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
        match &self.weights {
            AnyWeights::V1(w) => format!("Policy(hidden={}, mean_scale={m}, std_scale={sd})", w.hidden()),
            AnyWeights::V2(n) => {
                format!("Policy(version=2, inputs={}, widths={:?}, mean_scale={m})", n.inputs.name(), n.widths())
            }
        }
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
    let preset = match obj.remove("preset") {
        None | Some(Value::Null) => Preset::Default,
        Some(Value::String(s)) => Preset::from_name(&s).ok_or_else(|| {
            let names: Vec<&str> = Preset::ALL.iter().map(|p| p.name()).collect();
            format!("unknown preset `{s}` (expected {})", names.join(" or "))
        })?,
        Some(v) => return Err(format!("preset must be a string, got {v}")),
    };
    TrainConfig::preset(preset).with_overrides(&obj).map_err(|e| e.to_string())
}

/// Train with the settings and defaults of the `train` binary, the GIL released (the
/// swing-up, `task = "swingup"`, by its own trainer). Returns `(summary_json, policy)`. Ctrl-C
/// stops training and raises `KeyboardInterrupt`.
#[pyfunction]
pub fn train(py: Python<'_>, settings_json: &str) -> PyResult<(String, Policy)> {
    let cfg = train_config(settings_json).map_err(ConfigError::new_err)?;
    if cfg.task == sip_dynamics::Task::SwingUp {
        return train_swing_up(py, &cfg);
    }
    let out = run_training(py, &cfg)?;
    let weights = trained_weights(&cfg, &out);
    let summary = json!({
        "task": cfg.task.name(),
        "success": out.success,
        "outcome": out.stop.name(),
        "algo": cfg.algo.name(),
        "gate": out.gate,
        "interrupted": out.interrupted,
        "trials": out.trials,
        "steps": out.steps,
        "restarts": out.restarts,
        "best_length": out.best_length,
        "wall_seconds": out.wall_seconds,
        "steps_per_second": out.steps as f64 / out.wall_seconds.max(1e-12),
        "config": cfg,
        "history": history_json(&out.history),
    });
    Ok((summary.to_string(), Policy::from_weights(weights)?))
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

/// The learned swing-up: a version-2 policy of the full angle.
fn train_swing_up(py: Python<'_>, cfg: &TrainConfig) -> PyResult<(String, Policy)> {
    let out = detached(py, |stop, on_trial| sip_train::train::swingup::Trainer::new(cfg)?.run(stop, on_trial))?;
    let net = out.weight_file(cfg.seed, concat!("sip_py ", env!("CARGO_PKG_VERSION")));
    let summary = json!({
        "task": "swingup",
        "success": out.success,
        "outcome": out.stop.name(),
        "algo": cfg.algo.name(),
        "gate": out.gate,
        "interrupted": out.interrupted,
        "trials": out.trials,
        "iterations": out.iterations,
        "steps": out.steps,
        "restarts": 0,
        "best_length": out.history.iter().map(|r| r.length).max().unwrap_or(0),
        "wall_seconds": out.wall_seconds,
        "steps_per_second": out.steps as f64 / out.wall_seconds.max(1e-12),
        "config": cfg,
        "history": history_json(&out.history),
    });
    Ok((summary.to_string(), Policy::from_any(AnyWeights::V2(net))?))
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
            if k % 16 == 0 {
                if let Err(e) = Python::attach(|py| py.check_signals()) {
                    signal = Some(e);
                    stop.store(true, Ordering::Relaxed);
                }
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
pub(crate) fn trained_weights(cfg: &TrainConfig, out: &sip_train::Outcome) -> Weights {
    let mut weights = Weights::from_train(&out.policy);
    weights.metadata.insert(
        "training".into(),
        json!({"success": out.success, "trials": out.trials, "seed": cfg.seed, "tool": concat!("sip_py ", env!("CARGO_PKG_VERSION"))}),
    );
    weights
}
