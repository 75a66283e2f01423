//! The native half of the `sip_py` Python package (`sip_py._native`).
//!
//! The Python half (`python/sip_py`) holds the Gymnasium classes, which subclass
//! `gymnasium.Env` / `gymnasium.vector.VectorEnv` around the native objects here, and the
//! exception tree (`sip_py.errors`), whose classes this module declares with
//! `import_exception!` (they are Python classes because `ConfigError` is both a `SipError` and a
//! `ValueError`; the module imports them when it is loaded, so raising one cannot fail later).
//! Every method that does real work (vector steps, rollouts, batched inference, training)
//! releases the GIL. No panic reaches Python: inputs are checked before they reach the Rust
//! crates, whose own errors are values.

use numpy::{PyArray1, PyArray2, PyArray3, PyArrayDescrMethods, PyArrayMethods, PyUntypedArray, PyUntypedArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyList, PyTuple};
use sip_dynamics::{BatchEnv, Env, EnvConfig, Integrator, SamplePeriod, State};

mod control;
mod double;
mod evaluate;
mod native_batch;
mod native_env;
mod policy;
mod render;
mod sweep;

pyo3::import_exception!(sip_py.errors, ConfigError);
pyo3::import_exception!(sip_py.errors, WeightFileError);
pyo3::import_exception!(sip_py.errors, TrainingError);
pyo3::import_exception!(sip_py.errors, EpisodeOverError);

/// Parse and validate an environment configuration given as JSON (the serde form of
/// [`EnvConfig`]; missing fields take their defaults).
fn env_config(json: &str) -> PyResult<EnvConfig> {
    let cfg: EnvConfig = serde_json::from_str(json).map_err(|e| ConfigError::new_err(format!("configuration: {e}")))?;
    cfg.validate().map_err(|e| ConfigError::new_err(e.to_string()))?;
    Ok(cfg)
}

pub(crate) fn check_scale(action_scale: f64) -> PyResult<()> {
    if action_scale.is_finite() && action_scale > 0.0 {
        Ok(())
    } else {
        Err(ConfigError::new_err("action_scale must be finite and > 0"))
    }
}

/// `TypeError` unless the array's dtype is real (float, signed or unsigned integer; bool and
/// complex are not).
pub(crate) fn require_real(arr: &Bound<'_, PyUntypedArray>, what: &str) -> PyResult<()> {
    if matches!(arr.dtype().kind(), b'f' | b'i' | b'u') {
        Ok(())
    } else {
        Err(PyTypeError::new_err(format!("{what} dtype must be real, got {}", arr.dtype())))
    }
}

/// The one action value of a shape-(1,) action: a numpy array of a real dtype, or a list/tuple
/// of one number. Wrong shapes are `ValueError`, wrong types `TypeError`, NaN/inf `ValueError`.
pub(crate) fn action_value(a: &Bound<'_, PyAny>) -> PyResult<f64> {
    let v = if let Ok(arr) = a.cast::<PyArray1<f64>>() {
        if arr.len() != 1 {
            return Err(PyValueError::new_err(format!("action must have shape (1,), got ({},)", arr.len())));
        }
        arr.get_owned(0).unwrap_or(f64::NAN)
    } else if let Ok(arr) = a.cast::<PyUntypedArray>() {
        require_real(arr, "action")?;
        if arr.shape() != [1] {
            return Err(PyValueError::new_err(format!("action must have shape (1,), got {:?}", arr.shape())));
        }
        arr.call_method1("item", (0,))?.extract::<f64>()?
    } else if let Ok(seq) = a
        .cast::<PyList>()
        .map(|l| l.as_sequence().clone())
        .or_else(|_| a.cast::<PyTuple>().map(|t| t.as_sequence().clone()))
    {
        if seq.len()? != 1 {
            return Err(PyValueError::new_err(format!(
                "action must have shape (1,), got a sequence of {}",
                seq.len()?
            )));
        }
        let item = seq.get_item(0)?;
        if item.is_instance_of::<pyo3::types::PyBool>() {
            return Err(PyTypeError::new_err("action must be a real number, got bool"));
        }
        item.extract::<f64>().map_err(|_| {
            PyTypeError::new_err(format!(
                "action must be a real number, got {}",
                item.get_type().name().map(|n| n.to_string()).unwrap_or_default()
            ))
        })?
    } else if a.is_instance_of::<pyo3::types::PyFloat>() || a.is_instance_of::<pyo3::types::PyInt>() {
        return Err(PyValueError::new_err("action must have shape (1,): wrap the number, e.g. np.array([v])"));
    } else {
        return Err(PyTypeError::new_err(format!(
            "action must be a numpy array of shape (1,), got {}",
            a.get_type().name().map(|n| n.to_string()).unwrap_or_default()
        )));
    };
    if !v.is_finite() {
        return Err(PyValueError::new_err("action must be finite (got NaN or infinity)"));
    }
    Ok(v)
}

/// A 1-D sequence of real numbers (numpy arrays of a real dtype, lists, tuples).
pub(crate) fn real_vector(a: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<f64>> {
    if let Ok(arr) = a.cast::<PyUntypedArray>() {
        require_real(arr, what)?;
        if arr.ndim() != 1 {
            return Err(PyValueError::new_err(format!("{what} must be 1-D, got shape {:?}", arr.shape())));
        }
        return arr.call_method0("tolist")?.extract::<Vec<f64>>();
    }
    a.extract::<Vec<f64>>().map_err(|_| PyTypeError::new_err(format!("{what} must be a sequence of real numbers")))
}

/// The pickled form of a native environment: `{"format", "version", "action_scale", "env"}`
/// (`env`: the whole simulation, generator included, in serde form). Restoring validates the
/// configuration and the state; a blob of another format or version is a clear `ValueError`.
const STATE_VERSION: u32 = 1;

#[derive(serde::Serialize)]
struct Blob<'a, T> {
    format: &'a str,
    version: u32,
    action_scale: f64,
    env: &'a T,
}

#[derive(serde::Deserialize)]
struct Header {
    format: String,
    version: u64,
}

#[derive(serde::Deserialize)]
struct OwnedBlob<T> {
    action_scale: f64,
    env: T,
}

pub(crate) fn state_blob<T: serde::Serialize>(format: &str, action_scale: f64, env: &T) -> PyResult<String> {
    let blob = Blob { format, version: STATE_VERSION, action_scale, env };
    serde_json::to_string(&blob).map_err(|e| PyRuntimeError::new_err(format!("pickling failed: {e}")))
}

pub(crate) fn from_blob<T: serde::de::DeserializeOwned>(format: &str, blob: &str) -> PyResult<(T, f64)> {
    let bad = |why: String| PyValueError::new_err(format!("cannot unpickle {format}: {why}"));
    let h: Header = serde_json::from_str(blob).map_err(|e| bad(e.to_string()))?;
    if h.format != format {
        return Err(bad(format!("not a {format} state (format {:?})", h.format)));
    }
    if h.version != STATE_VERSION as u64 {
        return Err(bad(format!(
            "state version {}; this sip_py reads version {STATE_VERSION} (pickled by another sip_py version)",
            h.version
        )));
    }
    let b: OwnedBlob<T> = serde_json::from_str(blob).map_err(|e| bad(e.to_string()))?;
    check_scale(b.action_scale)?;
    Ok((b.env, b.action_scale))
}

/// An RGB frame (height, width, 3) of the plant at `s`, `t` seconds into its episode with
/// `volts` applied, overlaid with the time, angle and voltage (`render_mode="rgb_array"`); the
/// size is the caller's to check (`native_env::check_frame_size`).
fn frame<'py>(
    py: Python<'py>,
    cfg: &EnvConfig,
    s: &State,
    t: f64,
    volts: f64,
    width: usize,
    height: usize,
) -> PyResult<Bound<'py, PyArray3<u8>>> {
    let label = format!("t {t:6.2} s   alpha {:+7.2} deg   V {volts:+6.2}", s.alpha.to_degrees());
    let full_circle = cfg.task == sip_dynamics::Task::SwingUp;
    let img = render::draw(
        s,
        cfg.x_limit,
        cfg.params.lp,
        volts / cfg.voltage_limit,
        full_circle,
        width,
        height,
        Some(&label),
    );
    PyArray1::from_vec(py, img).reshape([height, width, 3])
}

/// The frame of `env` with `volts` applied (`NativeEnv.render_rgb`).
fn env_frame<'py>(
    py: Python<'py>,
    env: &Env,
    volts: f64,
    width: usize,
    height: usize,
) -> PyResult<Bound<'py, PyArray3<u8>>> {
    frame(py, env.config(), &env.state(), env.time(), volts, width, height)
}

native_env::native_env! {
    /// One environment (`sip_dynamics::Env`), the native core of `sip_py.SipEnv`.
    NativeEnv(Env, State, 4), env_config, env_frame
}

/// Lane `lane`'s frame of `batch` with its last voltage (`NativeVectorEnv.render_rgb`).
fn batch_frame<'py>(
    py: Python<'py>,
    batch: &BatchEnv,
    lane: usize,
    width: usize,
    height: usize,
) -> PyResult<Bound<'py, PyArray3<u8>>> {
    let cfg = batch.config();
    let t = batch.episode_steps()[lane] as f64 * cfg.dt.seconds();
    frame(py, cfg, &batch.state(lane), t, batch.voltages()[lane], width, height)
}

/// Every lane's true state, row-major.
fn batch_states(batch: &BatchEnv) -> Vec<f64> {
    (0..batch.len()).flat_map(|i| batch.state(i).to_array()).collect()
}

native_batch::native_batch! {
    /// `n` environments stepped together (`sip_dynamics::BatchEnv`, in any of Gymnasium's
    /// autoreset modes, lane `i` seeded `seed + i`), the native core of `sip_py.SipVectorEnv`.
    NativeVectorEnv(BatchEnv, State, 4), "SipVectorEnv", env_config, batch_frame, batch_states
}

/// Environments of one `SipVectorEnv` or `DipVectorEnv`, at most (about 1 KB each).
pub const MAX_VECTOR_ENVS: usize = 1 << 20;

/// Voltages of one `simulate` call, at most (as `sip simulate` reads).
pub const MAX_SIMULATE: usize = 10_000_000;

/// Open-loop rollout: the (N+1, 4) trajectory from `initial` under `voltages`, exactly the
/// numbers of `sip simulate` (default parameters).
#[pyfunction]
#[pyo3(signature = (initial, voltages, integrator = "semi-implicit", dt = 0.02, terminate = false))]
fn simulate<'py>(
    py: Python<'py>,
    initial: &Bound<'py, PyAny>,
    voltages: &Bound<'py, PyAny>,
    integrator: &str,
    dt: f64,
    terminate: bool,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let s = State::from_array(native_env::finite_array::<4>(initial, "initial")?);
    let volts = real_vector(voltages, "voltages")?;
    if volts.len() > MAX_SIMULATE {
        return Err(PyValueError::new_err(format!(
            "at most {MAX_SIMULATE} voltages per call (got {}), as `sip simulate`",
            volts.len()
        )));
    }
    if let Some(i) = volts.iter().position(|v| !v.is_finite()) {
        return Err(PyValueError::new_err(format!("voltages[{i}] is not finite")));
    }
    let integ = Integrator::from_name(integrator).ok_or_else(|| {
        ConfigError::new_err(format!("unknown integrator `{integrator}` (expected semi-implicit, explicit or rk4)"))
    })?;
    let dt = SamplePeriod::from_seconds(dt).map_err(|_| ConfigError::new_err("dt must be in [1e-6, 1] s"))?;
    let traj = py
        .detach(|| sip_dynamics::rollout::trajectory(s, &volts, integ, dt, terminate))
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    let flat: Vec<f64> = traj.iter().flat_map(|s| s.to_array()).collect();
    PyArray1::from_vec(py, flat).reshape([traj.len(), 4])
}

/// The default environment configuration as JSON (the schema `NativeEnv` accepts).
#[pyfunction]
fn default_env_config() -> String {
    serde_json::to_string(&EnvConfig::default()).unwrap_or_default()
}

/// The default training settings as JSON (the settings `train` accepts).
#[pyfunction]
fn default_train_config() -> String {
    serde_json::to_string(&sip_train::TrainConfig::default()).unwrap_or_default()
}

/// The parameter names, in the order of `Randomization.factors`.
#[pyfunction]
fn param_names() -> Vec<&'static str> {
    sip_dynamics::PARAM_NAMES.to_vec()
}

/// The Python module.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    // The exception classes live in `sip_py.errors`: import them now, so that a broken package
    // fails here with an ImportError rather than when an error is raised.
    m.py().import("sip_py.errors")?;
    m.add_class::<NativeEnv>()?;
    m.add_class::<NativeVectorEnv>()?;
    m.add_class::<policy::Policy>()?;
    m.add_class::<control::NativeController>()?;
    m.add_function(wrap_pyfunction!(control::default_lqr_weights, m)?)?;
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(policy::train, m)?)?;
    m.add_function(wrap_pyfunction!(sweep::sweep_runs, m)?)?;
    m.add_function(wrap_pyfunction!(sweep::sweep_run, m)?)?;
    m.add_function(wrap_pyfunction!(sweep::sweep_check, m)?)?;
    m.add_function(wrap_pyfunction!(sweep::sweep_report, m)?)?;
    m.add_function(wrap_pyfunction!(default_env_config, m)?)?;
    m.add_function(wrap_pyfunction!(default_train_config, m)?)?;
    m.add_function(wrap_pyfunction!(param_names, m)?)?;
    double::register(m)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
