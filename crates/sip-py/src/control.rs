//! `sip_py.Controller`: the classical controllers of `sip-control` (LQR, PID, SDRE, the energy
//! swing-up), the same objects `sip eval` and `sip deploy` run.

use crate::ConfigError;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use sip_control::{Lqr, LqrDesign, LqrWeights};
use sip_dynamics::{Params, SamplePeriod};
use sip_train::evaluate::{BoxedController, Classical};

/// A classical controller: `control(obs) -> volts`.
#[pyclass(module = "sip_py._native")]
pub struct NativeController {
    // A Mutex makes the boxed controller shareable (Python objects may move between threads).
    inner: std::sync::Mutex<BoxedController>,
    name: &'static str,
    gain: Option<[f64; 4]>,
}

#[pymethods]
impl NativeController {
    /// `NativeController(name, params_json, dt, q, r)`: `name` one of `lqr`, `pid`, `sdre`,
    /// `swingup`; `params_json` the plant's parameters (serde form of `Params`); `dt` the sample
    /// period, s; `q` (4 values) and `r` the LQR weights (LQR, SDRE and the swing-up's catch).
    #[new]
    fn new(name: &str, params_json: &str, dt: f64, q: [f64; 4], r: f64) -> PyResult<Self> {
        let c = Classical::from_name(name).ok_or_else(|| {
            ConfigError::new_err(format!("controller must be 'lqr', 'pid', 'sdre' or 'swingup', got {name:?}"))
        })?;
        let params: Params =
            serde_json::from_str(params_json).map_err(|e| ConfigError::new_err(format!("params: {e}")))?;
        params.validate().map_err(|e| ConfigError::new_err(e.to_string()))?;
        let dt = SamplePeriod::from_seconds(dt).map_err(|_| ConfigError::new_err("dt must be in [1e-6, 1] s"))?;
        if !q.iter().all(|v| v.is_finite() && *v >= 0.0) {
            return Err(ConfigError::new_err("q must be 4 finite weights >= 0"));
        }
        if !(r.is_finite() && r > 0.0) {
            return Err(ConfigError::new_err("r must be finite and > 0"));
        }
        let weights = LqrWeights { q, r };
        let inner = c.build(&params, dt, &weights).map_err(|e| ConfigError::new_err(e.to_string()))?;
        let gain = match c {
            Classical::Lqr | Classical::SwingUp => {
                Lqr::new(&params, &weights, LqrDesign::Discrete { dt }).ok().map(|l| l.gain())
            }
            _ => None,
        };
        Ok(Self { inner: std::sync::Mutex::new(inner), name: c.name(), gain })
    }

    /// The command, V, for the observation `[x, alpha, x_dot, alpha_dot]`.
    fn control(&mut self, obs: [f64; 4]) -> PyResult<f64> {
        if !obs.iter().all(|v| v.is_finite()) {
            return Err(PyValueError::new_err("observation must be finite"));
        }
        Ok(self.inner.lock().map_err(|_| PyValueError::new_err("controller poisoned"))?.control(&obs))
    }

    /// Forget integrator and filter state (before each episode).
    fn reset(&mut self) {
        if let Ok(mut c) = self.inner.lock() {
            c.reset();
        }
    }

    /// `lqr`, `pid`, `sdre` or `swingup`.
    #[getter]
    fn name(&self) -> &'static str {
        self.name
    }

    /// The discrete LQR gain `K` (`u = -K s`) of `lqr` and of the swing-up's catch, else None.
    #[getter]
    fn gain(&self) -> Option<[f64; 4]> {
        self.gain
    }
}
