//! One environment of a plant as a Python class, the same for every plant: [`native_env!`]
//! writes the class (`NativeEnv` of the single pendulum, `NativeDipEnv` of the double) over the
//! plant's own environment, state and frame. A pyo3 class cannot be generic, so the one
//! definition is a macro, as `sip_dynamics::environment`'s impls are.

use crate::{EpisodeOverError, real_vector};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// A state of `N` values from Python (a numpy array of a real dtype, a list or a tuple), finite.
pub(crate) fn finite_array<const N: usize>(a: &Bound<'_, PyAny>, what: &str) -> PyResult<[f64; N]> {
    let v = real_vector(a, what)?;
    let Ok(arr) = <[f64; N]>::try_from(v.as_slice()) else {
        return Err(PyValueError::new_err(format!("{what} must have shape ({N},), got ({},)", v.len())));
    };
    if !arr.iter().all(|x| x.is_finite()) {
        return Err(PyValueError::new_err(format!("{what} must be finite")));
    }
    Ok(arr)
}

/// A step's error as Python's: stepping an ended episode is `EpisodeOverError`, the rest
/// (a non-finite voltage) `ValueError`.
pub(crate) fn step_error(e: sip_dynamics::Error) -> PyErr {
    match e {
        sip_dynamics::Error::EpisodeOver => EpisodeOverError::new_err(e.to_string()),
        _ => PyValueError::new_err(e.to_string()),
    }
}

/// A frame's size in pixels, checked (each side 32 to 4096), before any class draws one.
pub(crate) fn check_frame_size(width: usize, height: usize) -> PyResult<()> {
    if !(32..=4096).contains(&width) || !(32..=4096).contains(&height) {
        return Err(PyValueError::new_err("render size must be between 32 and 4096 pixels"));
    }
    Ok(())
}

/// `(obs, reward, terminated, truncated, volts)` of one step.
pub(crate) type EnvStep<'py> = (Bound<'py, numpy::PyArray1<f64>>, f64, bool, bool, f64);

/// The class `$name` (with the doc comments before it) around one `$env` of states `$state`
/// (`$n` values): its configuration parsed and validated by `$config`, its frame drawn by
/// `$frame(py, &env, volts, width, height)`, pickled under the format `sip_py.$name`.
macro_rules! native_env {
    ($(#[$meta:meta])* $name:ident($env:ty, $state:ty, $n:literal), $config:path, $frame:path) => {
        $(#[$meta])*
        #[pyo3::pyclass(module = "sip_py._native")]
        pub struct $name {
            env: $env,
            action_scale: f64,
        }

        #[pyo3::pymethods]
        impl $name {
            /// `(config_json, seed, action_scale=1.0)`: the configuration as JSON (its serde
            /// form; missing fields take their defaults); the action times `action_scale` is the
            /// voltage.
            #[new]
            #[pyo3(signature = (config_json, seed, action_scale = 1.0))]
            fn new(config_json: &str, seed: u64, action_scale: f64) -> pyo3::PyResult<Self> {
                $crate::check_scale(action_scale)?;
                let env = <$env>::new($config(config_json)?, seed)
                    .map_err(|e| $crate::ConfigError::new_err(e.to_string()))?;
                Ok(Self { env, action_scale })
            }

            /// Pickle support: the whole simulation (state, generator, step count, delay line,
            /// drawn parameters), so that a restored copy continues bit for bit.
            fn __reduce__<'py>(
                slf: &pyo3::Bound<'py, Self>,
            ) -> pyo3::PyResult<(pyo3::Bound<'py, pyo3::PyAny>, (String,))> {
                use pyo3::types::PyAnyMethods;
                let this = slf.borrow();
                let blob = $crate::state_blob(concat!("sip_py.", stringify!($name)), this.action_scale, &this.env)?;
                Ok((slf.get_type().getattr("_restore")?, (blob,)))
            }

            /// Rebuild from `__reduce__`'s state; a tampered one is refused here, never a panic
            /// in `step` later.
            #[staticmethod]
            fn _restore(blob: &str) -> pyo3::PyResult<Self> {
                let (env, action_scale): ($env, f64) = $crate::from_blob(concat!("sip_py.", stringify!($name)), blob)?;
                env.check_restored()
                    .map_err(|e| pyo3::exceptions::PyValueError::new_err(format!("cannot unpickle: {e}")))?;
                Ok(Self { env, action_scale })
            }

            /// Reset (reseeding the generator when `seed` is given); returns the observation.
            #[pyo3(signature = (seed = None))]
            fn reset<'py>(&mut self, py: pyo3::Python<'py>, seed: Option<u64>) -> pyo3::Bound<'py, numpy::PyArray1<f64>> {
                numpy::PyArray1::from_slice(py, &self.env.reset(seed).to_array())
            }

            /// Start from a given true state; returns the observation.
            fn reset_to<'py>(
                &mut self,
                py: pyo3::Python<'py>,
                state: &pyo3::Bound<'py, pyo3::PyAny>,
            ) -> pyo3::PyResult<pyo3::Bound<'py, numpy::PyArray1<f64>>> {
                let s = <$state>::from_array($crate::native_env::finite_array::<$n>(state, "state")?);
                let obs = self.env.reset_to(s).map_err(|e| pyo3::exceptions::PyValueError::new_err(e.to_string()))?;
                Ok(numpy::PyArray1::from_slice(py, &obs.to_array()))
            }

            /// One step with a shape-(1,) action: `(obs, reward, terminated, truncated, volts)`.
            fn step<'py>(
                &mut self,
                py: pyo3::Python<'py>,
                action: &pyo3::Bound<'py, pyo3::PyAny>,
            ) -> pyo3::PyResult<$crate::native_env::EnvStep<'py>> {
                let a = $crate::action_value(action)?;
                self.step_volts(py, a * self.action_scale)
            }

            /// One step with a plain number of volts (the raw fast path).
            fn step_volts<'py>(
                &mut self,
                py: pyo3::Python<'py>,
                volts: f64,
            ) -> pyo3::PyResult<$crate::native_env::EnvStep<'py>> {
                let s = self.env.step(volts).map_err($crate::native_env::step_error)?;
                Ok((numpy::PyArray1::from_slice(py, &s.obs.to_array()), s.reward, s.terminated, s.truncated, s.voltage))
            }

            /// The true state: the cart's position, the angles, then their rates.
            #[getter]
            fn state<'py>(&self, py: pyo3::Python<'py>) -> pyo3::Bound<'py, numpy::PyArray1<f64>> {
                numpy::PyArray1::from_slice(py, &self.env.state().to_array())
            }

            /// Steps since reset.
            #[getter]
            fn steps(&self) -> u32 {
                self.env.steps()
            }

            /// Time since reset, s.
            #[getter]
            fn time(&self) -> f64 {
                self.env.steps() as f64 * self.env.config().dt.seconds()
            }

            /// The plant parameters of the current episode as JSON (drawn per episode under
            /// randomisation).
            fn episode_params_json(&self) -> String {
                serde_json::to_string(self.env.params()).unwrap_or_default()
            }

            /// Whether parameters are drawn per episode.
            #[getter]
            fn randomized(&self) -> bool {
                !self.env.config().randomization.is_off()
            }

            /// The effective configuration as JSON.
            fn config_json(&self) -> String {
                serde_json::to_string(self.env.config()).unwrap_or_default()
            }

            /// An RGB image (height x width x 3, uint8) of the plant at the true state, with the
            /// time, the angles and `volts` written in its top-left corner.
            #[pyo3(signature = (width = 600, height = 400, volts = 0.0))]
            fn render_rgb<'py>(
                &self,
                py: pyo3::Python<'py>,
                width: usize,
                height: usize,
                volts: f64,
            ) -> pyo3::PyResult<pyo3::Bound<'py, numpy::PyArray3<u8>>> {
                $crate::native_env::check_frame_size(width, height)?;
                $frame(py, &self.env, volts, width, height)
            }
        }
    };
}

pub(crate) use native_env;
