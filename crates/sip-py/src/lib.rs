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

use numpy::{
    PyArray1, PyArray2, PyArray3, PyArrayDescrMethods, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArray,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyList, PyTuple};
use sip_dynamics::{Autoreset, BatchEnv, Env, EnvConfig, Integrator, SamplePeriod, State};

mod control;
mod double;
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
/// `volts` applied, overlaid with the time, angle and voltage (`render_mode="rgb_array"`).
fn frame<'py>(
    py: Python<'py>,
    cfg: &EnvConfig,
    s: &State,
    t: f64,
    volts: f64,
    width: usize,
    height: usize,
) -> PyResult<Bound<'py, PyArray3<u8>>> {
    if !(32..=4096).contains(&width) || !(32..=4096).contains(&height) {
        return Err(PyValueError::new_err("render size must be between 32 and 4096 pixels"));
    }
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

/// `n` environments stepped together (`sip_dynamics::BatchEnv`, in any of Gymnasium's autoreset
/// modes, lane `i` seeded `seed + i`), the native core of `sip_py.SipVectorEnv`.
#[pyclass(module = "sip_py._native")]
pub struct NativeVectorEnv {
    env: BatchEnv,
    action_scale: f64,
    scratch: Vec<f64>,
}

/// What a vector step returns where some lane ended: the pieces of Gymnasium's SAME_STEP
/// info, built here so that Python only assembles the dict.
type Ended<'py> = (
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<Py<PyAny>>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Option<Bound<'py, PyArray2<f64>>>,
);

type VecStep<'py> = (
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<f64>>,
    Option<Ended<'py>>,
);

#[pymethods]
impl NativeVectorEnv {
    /// `NativeVectorEnv(config_json, num_envs, seed, action_scale=1.0)`.
    #[new]
    #[pyo3(signature = (config_json, num_envs, seed, action_scale = 1.0))]
    fn new(config_json: &str, num_envs: usize, seed: u64, action_scale: f64) -> PyResult<Self> {
        check_scale(action_scale)?;
        let cfg = env_config(config_json)?;
        // About 1 KB per environment: the cap keeps a typo from aborting the interpreter.
        if num_envs == 0 || num_envs > MAX_VECTOR_ENVS {
            return Err(ConfigError::new_err(format!("num_envs must be between 1 and {MAX_VECTOR_ENVS}")));
        }
        let env = BatchEnv::new(cfg, num_envs, seed).map_err(|e| ConfigError::new_err(e.to_string()))?;
        Ok(Self { env, action_scale, scratch: vec![0.0; num_envs] })
    }

    /// Number of environments.
    #[getter]
    fn num_envs(&self) -> usize {
        self.env.len()
    }

    /// An RGB frame (height, width, 3) of lane `lane`, drawn as `NativeEnv.render_rgb` does,
    /// with its last voltage.
    #[pyo3(signature = (lane, width = 600, height = 400))]
    fn render_rgb<'py>(
        &self,
        py: Python<'py>,
        lane: usize,
        width: usize,
        height: usize,
    ) -> PyResult<Bound<'py, PyArray3<u8>>> {
        if lane >= self.env.len() {
            return Err(PyValueError::new_err(format!("lane must be below {}", self.env.len())));
        }
        let cfg = self.env.config();
        let t = self.env.episode_steps()[lane] as f64 * cfg.dt.seconds();
        frame(py, cfg, &self.env.state(lane), t, self.env.voltages()[lane], width, height)
    }

    /// The autoreset mode: `"same_step"`, `"next_step"` or `"disabled"`.
    #[getter]
    fn autoreset(&self) -> &'static str {
        match self.env.autoreset_mode() {
            Autoreset::SameStep => "same_step",
            Autoreset::NextStep => "next_step",
            Autoreset::Disabled => "disabled",
        }
    }

    /// Set the autoreset mode (`"same_step"`, `"next_step"`, `"disabled"`).
    #[setter]
    fn set_autoreset(&mut self, mode: &str) -> PyResult<()> {
        let m = match mode {
            "same_step" => Autoreset::SameStep,
            "next_step" => Autoreset::NextStep,
            "disabled" => Autoreset::Disabled,
            _ => {
                return Err(ConfigError::new_err(format!(
                    "autoreset must be 'same_step', 'next_step' or 'disabled', got {mode:?}"
                )));
            }
        };
        self.env.set_autoreset_mode(m);
        Ok(())
    }

    /// The lanes whose episode ended and that wait for a reset (next_step: at the next step;
    /// disabled: at `reset_lanes`).
    #[getter]
    fn ended<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        PyArray1::from_slice(py, self.env.ended())
    }

    /// Reset the lanes where `mask` (bool array of shape (n,)) is true, lane `i` reseeded with
    /// `seed + i` when `seed` is given; returns every lane's observation, shape (n, 4).
    #[pyo3(signature = (mask, seed = None))]
    fn reset_lanes<'py>(
        slf: &Bound<'py, Self>,
        mask: numpy::PyReadonlyArray1<'py, bool>,
        seed: Option<u64>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let py = slf.py();
        let mut this = exclusive(slf)?;
        let n = this.env.len();
        if seed.is_some_and(|s| s.checked_add(n as u64 - 1).is_none()) {
            return Err(PyValueError::new_err(format!("seed must be at most 2**64 - {n} (lane i gets seed + i)")));
        }
        let m: Vec<bool> = mask.as_array().iter().copied().collect();
        this.env
            .reset_lanes(&m, seed)
            .map_err(|_| PyValueError::new_err(format!("reset_mask must have shape ({n},)")))?;
        PyArray1::from_slice(py, this.env.observations()).reshape([n, 4])
    }

    /// Start the lanes where `mask` is true at the true states `states` (shape (n, 4)); returns
    /// every lane's observation, shape (n, 4).
    fn set_states<'py>(
        slf: &Bound<'py, Self>,
        states: numpy::PyReadonlyArray2<'py, f64>,
        mask: numpy::PyReadonlyArray1<'py, bool>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let py = slf.py();
        let mut this = exclusive(slf)?;
        let n = this.env.len();
        let st = states.as_array();
        let m = mask.as_array();
        if st.shape() != [n, 4] || m.len() != n {
            return Err(PyValueError::new_err(format!("options['state'] must have shape (4,) or ({n}, 4)")));
        }
        if !st.iter().all(|v| v.is_finite()) {
            return Err(PyValueError::new_err("options['state'] must be finite"));
        }
        for i in (0..n).filter(|&i| m[i]) {
            let s = State::new(st[[i, 0]], st[[i, 1]], st[[i, 2]], st[[i, 3]]);
            this.env.reset_lane_to(i, s).map_err(|e| PyValueError::new_err(e.to_string()))?;
        }
        PyArray1::from_slice(py, this.env.observations()).reshape([n, 4])
    }

    /// Pickle support: every lane's simulation and generator.
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, (String,))> {
        let this = exclusive(slf)?;
        let blob = state_blob("sip_py.NativeVectorEnv", this.action_scale, &this.env)?;
        Ok((slf.get_type().getattr("_restore")?, (blob,)))
    }

    /// Rebuild from `__reduce__`'s state.
    #[staticmethod]
    fn _restore(blob: &str) -> PyResult<Self> {
        let (env, action_scale): (BatchEnv, f64) = from_blob("sip_py.NativeVectorEnv", blob)?;
        env.check_restored().map_err(|e| PyValueError::new_err(format!("cannot unpickle: {e}")))?;
        let n = env.len();
        Ok(Self { env, action_scale, scratch: vec![0.0; n] })
    }

    /// Reset every lane (lane `i` reseeded with `seed + i` when `seed` is given); returns the
    /// observations, shape (n, 4).
    #[pyo3(signature = (seed = None))]
    fn reset<'py>(slf: &Bound<'py, Self>, seed: Option<u64>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let py = slf.py();
        let mut this = exclusive(slf)?;
        let n = this.env.len();
        if seed.is_some_and(|s| s.checked_add(n as u64 - 1).is_none()) {
            return Err(PyValueError::new_err(format!("seed must be at most 2**64 - {n} (lane i gets seed + i)")));
        }
        let env = &mut this.env;
        py.detach(|| env.reset(seed));
        PyArray1::from_slice(py, this.env.observations()).reshape([n, 4])
    }

    /// Step every lane with float64 actions of shape (n, 1) or (n,). Returns `(obs, rewards,
    /// terminated, truncated, volts, ended)`; `ended` is `None` unless a lane ended, else
    /// `(done, alive, final_obs, volts_alive, volts_final, final_states)`: the masks, an object
    /// array holding each ended lane's last observation (None elsewhere), the voltages split by
    /// the masks (0 elsewhere), and the last true states (only with `with_final_states`).
    #[pyo3(signature = (actions, with_final_states = false))]
    fn step<'py>(
        slf: &Bound<'py, Self>,
        actions: PyReadonlyArrayDyn<'py, f64>,
        with_final_states: bool,
    ) -> PyResult<VecStep<'py>> {
        let py = slf.py();
        let mut this = exclusive(slf)?;
        let this = &mut *this;
        let n = this.env.len();
        let shape = actions.shape();
        if !(shape == [n, 1] || shape == [n]) {
            return Err(PyValueError::new_err(format!("actions must have shape ({n}, 1) or ({n},), got {shape:?}")));
        }
        let scale = this.action_scale;
        match actions.as_slice() {
            Ok(a) => this.scratch.iter_mut().zip(a).for_each(|(d, s)| *d = s * scale),
            Err(_) => this.scratch.iter_mut().zip(actions.as_array().iter()).for_each(|(d, s)| *d = s * scale),
        }
        if !this.scratch.iter().all(|v| v.is_finite()) {
            return Err(PyValueError::new_err("actions must be finite (got NaN or infinity)"));
        }
        let (env, scratch) = (&mut this.env, &this.scratch);
        py.detach(|| env.step(scratch)).map_err(|e| match e {
            sip_dynamics::Error::EpisodeOver => EpisodeOverError::new_err(
                "a sub-environment's episode has ended and autoreset is disabled: reset it first \
                 (reset(options={\"reset_mask\": ...}))",
            ),
            _ => PyValueError::new_err(e.to_string()),
        })?;
        let e = &this.env;
        let obs = PyArray1::from_slice(py, e.observations()).reshape([n, 4])?;
        let volts = e.voltages();
        // Only SAME_STEP builds the final observations (the other modes leave ended lanes be).
        let any_done = e.terminated().iter().zip(e.truncated()).any(|(a, b)| *a || *b);
        let ended = if e.autoreset_mode() == Autoreset::SameStep && any_done {
            let done: Vec<bool> = e.terminated().iter().zip(e.truncated()).map(|(a, b)| *a || *b).collect();
            let fo = e.final_observations();
            let none = py.None();
            let objects: Vec<Py<PyAny>> = (0..n)
                .map(|i| {
                    if done[i] {
                        PyArray1::from_slice(py, &fo[4 * i..4 * i + 4]).into_any().unbind()
                    } else {
                        none.clone_ref(py)
                    }
                })
                .collect();
            let alive: Vec<bool> = done.iter().map(|d| !d).collect();
            let v_alive: Vec<f64> = volts.iter().zip(&done).map(|(v, d)| if *d { 0.0 } else { *v }).collect();
            let v_final: Vec<f64> = volts.iter().zip(&done).map(|(v, d)| if *d { *v } else { 0.0 }).collect();
            let fs = if with_final_states {
                let v: Vec<f64> = e
                    .final_states()
                    .chunks_exact(4)
                    .zip(&done)
                    .flat_map(|(s, d)| if *d { [s[0], s[1], s[2], s[3]] } else { [0.0; 4] })
                    .collect();
                Some(PyArray1::from_vec(py, v).reshape([n, 4])?)
            } else {
                None
            };
            Some((
                PyArray1::from_vec(py, done),
                PyArray1::from_vec(py, alive),
                PyArray1::from_vec(py, objects),
                PyArray1::from_vec(py, v_alive),
                PyArray1::from_vec(py, v_final),
                fs,
            ))
        } else {
            None
        };
        Ok((
            obs,
            PyArray1::from_slice(py, e.rewards()),
            PyArray1::from_slice(py, e.terminated()),
            PyArray1::from_slice(py, e.truncated()),
            PyArray1::from_slice(py, volts),
            ended,
        ))
    }

    /// True states, shape (n, 4).
    #[getter]
    fn states<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let v: Vec<f64> = (0..self.env.len()).flat_map(|i| self.env.state(i).to_array()).collect();
        PyArray1::from_vec(py, v).reshape([self.env.len(), 4])
    }

    /// The effective configuration as JSON.
    fn config_json(&self) -> String {
        serde_json::to_string(self.env.config()).unwrap_or_default()
    }
}

/// Exclusive use of a vector env for one call. Its calls release the GIL, so a second thread
/// calling into the same env meanwhile would race it; PyO3's own "Already borrowed" says nothing
/// useful, this does.
fn exclusive<'py>(slf: &Bound<'py, NativeVectorEnv>) -> PyResult<PyRefMut<'py, NativeVectorEnv>> {
    slf.try_borrow_mut().map_err(|_| {
        PyRuntimeError::new_err(
            "this SipVectorEnv is in use by another thread; a vector env is not shared between threads: \
             give each thread its own env (or guard it with a lock)",
        )
    })
}

/// Environments of one `SipVectorEnv`, at most (about 1 KB each).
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
