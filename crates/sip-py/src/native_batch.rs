//! A batch of a plant's environments as a Python class, the same for every plant:
//! [`native_batch!`] writes the class (`NativeVectorEnv` of the single pendulum's `BatchEnv`,
//! `NativeDipVectorEnv` of the double's `DipBatchEnv`) over the batch's own type, state and
//! frame, as [`crate::native_env`] does for one environment. The work of a step that is not
//! the batch's own (the actions checked and scaled, the `SAME_STEP` info's pieces) is in
//! plain generic functions here.

use crate::{EpisodeOverError, MAX_VECTOR_ENVS};
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use sip_dynamics::Autoreset;

/// What a vector step returns where some lane ended: the pieces of Gymnasium's SAME_STEP
/// info, built here so that Python only assembles the dict.
pub(crate) type Ended<'py> = (
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<Py<PyAny>>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Option<Bound<'py, PyArray2<f64>>>,
);

/// `(obs, rewards, terminated, truncated, volts, ended)` of a vector step.
pub(crate) type VecStep<'py> = (
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<f64>>,
    Option<Ended<'py>>,
);

/// A new batch's size and seed, checked: `1..=MAX_VECTOR_ENVS` lanes (about 1 KB each: the cap
/// keeps a typo from aborting the interpreter), `seed + n - 1` below 2**64.
pub(crate) fn check_size(num_envs: usize, seed: u64) -> PyResult<()> {
    if num_envs == 0 || num_envs > MAX_VECTOR_ENVS {
        return Err(crate::ConfigError::new_err(format!("num_envs must be between 1 and {MAX_VECTOR_ENVS}")));
    }
    if seed.checked_add(num_envs as u64 - 1).is_none() {
        return Err(crate::ConfigError::new_err("seed + num_envs - 1 must be below 2**64"));
    }
    Ok(())
}

/// A reset's seed for `n` lanes (lane `i` gets `seed + i`), checked.
pub(crate) fn check_seed(seed: Option<u64>, n: usize) -> PyResult<()> {
    if seed.is_some_and(|s| s.checked_add(n as u64 - 1).is_none()) {
        return Err(PyValueError::new_err(format!("seed must be at most 2**64 - {n} (lane i gets seed + i)")));
    }
    Ok(())
}

/// `actions` (shape (n, 1) or (n,)) times `scale` into `out`, every one finite.
pub(crate) fn scaled_actions(actions: &PyReadonlyArrayDyn<'_, f64>, scale: f64, out: &mut [f64]) -> PyResult<()> {
    let n = out.len();
    let shape = actions.shape();
    if !(shape == [n, 1] || shape == [n]) {
        return Err(PyValueError::new_err(format!("actions must have shape ({n}, 1) or ({n},), got {shape:?}")));
    }
    match actions.as_slice() {
        Ok(a) => out.iter_mut().zip(a).for_each(|(d, s)| *d = s * scale),
        Err(_) => out.iter_mut().zip(actions.as_array().iter()).for_each(|(d, s)| *d = s * scale),
    }
    if !out.iter().all(|v| v.is_finite()) {
        return Err(PyValueError::new_err("actions must be finite (got NaN or infinity)"));
    }
    Ok(())
}

/// A batch step's error as Python's: a waiting lane under `disabled` is `EpisodeOverError`.
pub(crate) fn batch_step_error(e: sip_dynamics::Error) -> PyErr {
    match e {
        sip_dynamics::Error::EpisodeOver => EpisodeOverError::new_err(
            "a sub-environment's episode has ended and autoreset is disabled: reset it first \
             (reset(options={\"reset_mask\": ...}))",
        ),
        _ => PyValueError::new_err(e.to_string()),
    }
}

/// The autoreset mode by its Python name.
pub(crate) fn autoreset_name(mode: Autoreset) -> &'static str {
    match mode {
        Autoreset::SameStep => "same_step",
        Autoreset::NextStep => "next_step",
        Autoreset::Disabled => "disabled",
    }
}

/// The autoreset mode of a Python name (`"same_step"`, `"next_step"`, `"disabled"`).
pub(crate) fn autoreset_of(mode: &str) -> PyResult<Autoreset> {
    Ok(match mode {
        "same_step" => Autoreset::SameStep,
        "next_step" => Autoreset::NextStep,
        "disabled" => Autoreset::Disabled,
        _ => {
            return Err(crate::ConfigError::new_err(format!(
                "autoreset must be 'same_step', 'next_step' or 'disabled', got {mode:?}"
            )));
        }
    })
}

/// The outputs of a batch step that [`step_output`] reads, in the batch's own slices.
pub(crate) struct StepView<'a> {
    pub mode: Autoreset,
    pub obs: &'a [f64],
    pub rewards: &'a [f64],
    pub terminated: &'a [bool],
    pub truncated: &'a [bool],
    pub volts: &'a [f64],
    pub final_obs: &'a [f64],
    pub final_states: &'a [f64],
}

/// What a vector step returns (see `NativeVectorEnv.step`) from the batch's outputs, states of
/// `N` values per lane: `ended` only in `SAME_STEP` and where some lane ended (the other modes
/// leave ended lanes be), its final states only `with_final_states`.
pub(crate) fn step_output<'py, const N: usize>(
    py: Python<'py>,
    e: StepView<'_>,
    with_final_states: bool,
) -> PyResult<VecStep<'py>> {
    let n = e.rewards.len();
    let obs = PyArray1::from_slice(py, e.obs).reshape([n, N])?;
    let any_done = e.terminated.iter().zip(e.truncated).any(|(a, b)| *a || *b);
    let ended = if e.mode == Autoreset::SameStep && any_done {
        let done: Vec<bool> = e.terminated.iter().zip(e.truncated).map(|(a, b)| *a || *b).collect();
        let none = py.None();
        let objects: Vec<Py<PyAny>> = (0..n)
            .map(|i| {
                if done[i] {
                    PyArray1::from_slice(py, &e.final_obs[N * i..N * i + N]).into_any().unbind()
                } else {
                    none.clone_ref(py)
                }
            })
            .collect();
        let alive: Vec<bool> = done.iter().map(|d| !d).collect();
        let v_alive: Vec<f64> = e.volts.iter().zip(&done).map(|(v, d)| if *d { 0.0 } else { *v }).collect();
        let v_final: Vec<f64> = e.volts.iter().zip(&done).map(|(v, d)| if *d { *v } else { 0.0 }).collect();
        let fs = if with_final_states {
            let v: Vec<f64> = e
                .final_states
                .chunks_exact(N)
                .zip(&done)
                .flat_map(|(s, d)| s.iter().map(move |x| if *d { *x } else { 0.0 }))
                .collect();
            Some(PyArray1::from_vec(py, v).reshape([n, N])?)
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
        PyArray1::from_slice(py, e.rewards),
        PyArray1::from_slice(py, e.terminated),
        PyArray1::from_slice(py, e.truncated),
        PyArray1::from_slice(py, e.volts),
        ended,
    ))
}

/// Exclusive use of a vector env (its Python class `what`) for one call. Its calls release the
/// GIL, so a second thread calling into the same env meanwhile would race it; PyO3's own
/// "Already borrowed" says nothing useful, this does.
pub(crate) fn exclusive<'py, T>(slf: &Bound<'py, T>, what: &str) -> PyResult<PyRefMut<'py, T>>
where
    T: pyo3::PyClass<Frozen = pyo3::pyclass::boolean_struct::False>,
{
    slf.try_borrow_mut().map_err(|_| {
        PyRuntimeError::new_err(format!(
            "this {what} is in use by another thread; a vector env is not shared between threads: \
             give each thread its own env (or guard it with a lock)"
        ))
    })
}

/// The class `$name` (with the doc comments before it; `$what` its Python class's name in
/// messages) around one `$batch` of states `$state` (`$n` values): its configuration parsed and
/// validated by `$config`, lane `i`'s frame drawn by `$frame(py, &batch, i, width, height)`, its
/// states read by `$states(&batch)` (row-major), pickled under the format `sip_py.$name`.
macro_rules! native_batch {
    (
        $(#[$meta:meta])* $name:ident($batch:ty, $state:ty, $n:literal), $what:literal,
        $config:path, $frame:path, $states:path
    ) => {
        $(#[$meta])*
        #[pyo3::pyclass(module = "sip_py._native")]
        pub struct $name {
            env: $batch,
            action_scale: f64,
            scratch: Vec<f64>,
        }

        #[pyo3::pymethods]
        impl $name {
            /// `(config_json, num_envs, seed, action_scale=1.0)`: lane `i` seeded `seed + i`.
            #[new]
            #[pyo3(signature = (config_json, num_envs, seed, action_scale = 1.0))]
            fn new(config_json: &str, num_envs: usize, seed: u64, action_scale: f64) -> pyo3::PyResult<Self> {
                $crate::check_scale(action_scale)?;
                let cfg = $config(config_json)?;
                $crate::native_batch::check_size(num_envs, seed)?;
                let env =
                    <$batch>::new(cfg, num_envs, seed).map_err(|e| $crate::ConfigError::new_err(e.to_string()))?;
                Ok(Self { env, action_scale, scratch: vec![0.0; num_envs] })
            }

            /// Number of environments.
            #[getter]
            fn num_envs(&self) -> usize {
                self.env.len()
            }

            /// An RGB frame (height, width, 3) of lane `lane`, drawn as the single environment's
            /// `render_rgb` draws it, with the lane's last voltage.
            #[pyo3(signature = (lane, width = 600, height = 400))]
            fn render_rgb<'py>(
                &self,
                py: pyo3::Python<'py>,
                lane: usize,
                width: usize,
                height: usize,
            ) -> pyo3::PyResult<pyo3::Bound<'py, numpy::PyArray3<u8>>> {
                if lane >= self.env.len() {
                    return Err(pyo3::exceptions::PyValueError::new_err(format!(
                        "lane must be below {}",
                        self.env.len()
                    )));
                }
                $crate::native_env::check_frame_size(width, height)?;
                $frame(py, &self.env, lane, width, height)
            }

            /// The autoreset mode: `"same_step"`, `"next_step"` or `"disabled"`.
            #[getter]
            fn autoreset(&self) -> &'static str {
                $crate::native_batch::autoreset_name(self.env.autoreset_mode())
            }

            /// Set the autoreset mode (`"same_step"`, `"next_step"`, `"disabled"`).
            #[setter]
            fn set_autoreset(&mut self, mode: &str) -> pyo3::PyResult<()> {
                self.env.set_autoreset_mode($crate::native_batch::autoreset_of(mode)?);
                Ok(())
            }

            /// The lanes whose episode ended and that wait for a reset (next_step: at the next
            /// step; disabled: at `reset_lanes`).
            #[getter]
            fn ended<'py>(&self, py: pyo3::Python<'py>) -> pyo3::Bound<'py, numpy::PyArray1<bool>> {
                numpy::PyArray1::from_slice(py, self.env.ended())
            }

            /// Reset the lanes where `mask` (bool array of shape (n,)) is true, lane `i`
            /// reseeded with `seed + i` when `seed` is given; returns every lane's observation.
            #[pyo3(signature = (mask, seed = None))]
            fn reset_lanes<'py>(
                slf: &pyo3::Bound<'py, Self>,
                mask: numpy::PyReadonlyArray1<'py, bool>,
                seed: Option<u64>,
            ) -> pyo3::PyResult<pyo3::Bound<'py, numpy::PyArray2<f64>>> {
                use numpy::PyArrayMethods;
                let py = slf.py();
                let mut this = $crate::native_batch::exclusive(slf, $what)?;
                let n = this.env.len();
                $crate::native_batch::check_seed(seed, n)?;
                let m: Vec<bool> = mask.as_array().iter().copied().collect();
                this.env.reset_lanes(&m, seed).map_err(|_| {
                    pyo3::exceptions::PyValueError::new_err(format!("reset_mask must have shape ({n},)"))
                })?;
                numpy::PyArray1::from_slice(py, this.env.observations()).reshape([n, $n])
            }

            /// Start the lanes where `mask` is true at the true states `states` (shape
            /// (n, states)); returns every lane's observation.
            fn set_states<'py>(
                slf: &pyo3::Bound<'py, Self>,
                states: numpy::PyReadonlyArray2<'py, f64>,
                mask: numpy::PyReadonlyArray1<'py, bool>,
            ) -> pyo3::PyResult<pyo3::Bound<'py, numpy::PyArray2<f64>>> {
                use numpy::PyArrayMethods;
                let py = slf.py();
                let mut this = $crate::native_batch::exclusive(slf, $what)?;
                let n = this.env.len();
                let (st, m) = (states.as_array(), mask.as_array());
                if st.shape() != [n, $n] || m.len() != n {
                    return Err(pyo3::exceptions::PyValueError::new_err(format!(
                        "options['state'] must have shape ({s},) or ({n}, {s})",
                        s = $n
                    )));
                }
                if !st.iter().all(|v| v.is_finite()) {
                    return Err(pyo3::exceptions::PyValueError::new_err("options['state'] must be finite"));
                }
                for i in (0..n).filter(|&i| m[i]) {
                    let s = <$state>::from_array(core::array::from_fn(|j| st[[i, j]]));
                    this.env
                        .reset_lane_to(i, s)
                        .map_err(|e| pyo3::exceptions::PyValueError::new_err(e.to_string()))?;
                }
                numpy::PyArray1::from_slice(py, this.env.observations()).reshape([n, $n])
            }

            /// Pickle support: every lane's simulation and generator.
            fn __reduce__<'py>(
                slf: &pyo3::Bound<'py, Self>,
            ) -> pyo3::PyResult<(pyo3::Bound<'py, pyo3::PyAny>, (String,))> {
                use pyo3::types::PyAnyMethods;
                let this = $crate::native_batch::exclusive(slf, $what)?;
                let blob = $crate::state_blob(concat!("sip_py.", stringify!($name)), this.action_scale, &this.env)?;
                Ok((slf.get_type().getattr("_restore")?, (blob,)))
            }

            /// Rebuild from `__reduce__`'s state (a tampered one is refused).
            #[staticmethod]
            fn _restore(blob: &str) -> pyo3::PyResult<Self> {
                let (env, action_scale): ($batch, f64) =
                    $crate::from_blob(concat!("sip_py.", stringify!($name)), blob)?;
                env.check_restored()
                    .map_err(|e| pyo3::exceptions::PyValueError::new_err(format!("cannot unpickle: {e}")))?;
                let n = env.len();
                Ok(Self { env, action_scale, scratch: vec![0.0; n] })
            }

            /// Reset every lane (lane `i` reseeded with `seed + i` when `seed` is given); returns
            /// the observations, shape (n, states).
            #[pyo3(signature = (seed = None))]
            fn reset<'py>(
                slf: &pyo3::Bound<'py, Self>,
                seed: Option<u64>,
            ) -> pyo3::PyResult<pyo3::Bound<'py, numpy::PyArray2<f64>>> {
                use numpy::PyArrayMethods;
                let py = slf.py();
                let mut this = $crate::native_batch::exclusive(slf, $what)?;
                let n = this.env.len();
                $crate::native_batch::check_seed(seed, n)?;
                let env = &mut this.env;
                py.detach(|| env.reset(seed));
                numpy::PyArray1::from_slice(py, this.env.observations()).reshape([n, $n])
            }

            /// Step every lane with float64 actions of shape (n, 1) or (n,). Returns `(obs,
            /// rewards, terminated, truncated, volts, ended)`; `ended` is `None` unless a lane
            /// ended in `same_step` mode, else `(done, alive, final_obs, volts_alive,
            /// volts_final, final_states)`: the masks, an object array holding each ended lane's
            /// last observation (None elsewhere), the voltages split by the masks (0 elsewhere),
            /// and the last true states (only with `with_final_states`).
            #[pyo3(signature = (actions, with_final_states = false))]
            fn step<'py>(
                slf: &pyo3::Bound<'py, Self>,
                actions: numpy::PyReadonlyArrayDyn<'py, f64>,
                with_final_states: bool,
            ) -> pyo3::PyResult<$crate::native_batch::VecStep<'py>> {
                let py = slf.py();
                let mut this = $crate::native_batch::exclusive(slf, $what)?;
                let this = &mut *this;
                $crate::native_batch::scaled_actions(&actions, this.action_scale, &mut this.scratch)?;
                let (env, scratch) = (&mut this.env, &this.scratch);
                py.detach(|| env.step(scratch)).map_err($crate::native_batch::batch_step_error)?;
                let e = &this.env;
                let view = $crate::native_batch::StepView {
                    mode: e.autoreset_mode(),
                    obs: e.observations(),
                    rewards: e.rewards(),
                    terminated: e.terminated(),
                    truncated: e.truncated(),
                    volts: e.voltages(),
                    final_obs: e.final_observations(),
                    final_states: e.final_states(),
                };
                $crate::native_batch::step_output::<$n>(py, view, with_final_states)
            }

            /// True states, shape (n, states).
            #[getter]
            fn states<'py>(
                &self,
                py: pyo3::Python<'py>,
            ) -> pyo3::PyResult<pyo3::Bound<'py, numpy::PyArray2<f64>>> {
                use numpy::PyArrayMethods;
                numpy::PyArray1::from_vec(py, $states(&self.env)).reshape([self.env.len(), $n])
            }

            /// The effective configuration as JSON.
            fn config_json(&self) -> String {
                serde_json::to_string(self.env.config()).unwrap_or_default()
            }
        }
    };
}

pub(crate) use native_batch;
