//! `sip_py.Controller`: the classical controllers of `sip-control` (LQR, PID, SDRE, the energy
//! swing-up; the double pendulum's LQR), the same objects `sip eval` and `sip deploy` run.

use crate::ConfigError;
use crate::evaluate::{EvalSettings, Subject};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use sip_control::{Controller, Lqr, LqrDesign, LqrWeights};
use sip_dynamics::dip::DipParams;
use sip_dynamics::{Params, SamplePeriod, Task};
use sip_train::evaluate::controllers::{check_dip_lqr, dip_lqr_label};
use sip_train::evaluate::{BoxedController, Classical};

/// How a controller is built: again for each evaluation, so that an evaluation never moves the
/// state of the object the user holds.
#[derive(Clone, Copy)]
enum Design {
    /// A baseline of the single pendulum.
    Single { kind: Classical, params: Params, weights: LqrWeights },
    /// The double pendulum's discrete LQR.
    Double { params: DipParams, weights: LqrWeights<6> },
}

/// A built controller of either pendulum's state.
enum Built {
    Single(BoxedController),
    Double(Box<dyn Controller<6> + Send>),
}

impl Design {
    fn build(&self, dt: SamplePeriod) -> Result<Built, String> {
        Ok(match self {
            Design::Single { kind, params, weights } => {
                Built::Single(kind.build(params, dt, weights).map_err(|e| e.to_string())?)
            }
            Design::Double { params, weights } => Built::Double(Box::new(
                Lqr::dip(params, weights, LqrDesign::Discrete { dt }).map_err(|e| format!("q/r: {e}"))?,
            )),
        })
    }

    /// The task it performs.
    fn task(&self) -> Task {
        match self {
            Design::Single { kind: Classical::SwingUp, .. } => Task::SwingUp,
            _ => Task::Balance,
        }
    }

    /// Its label in reports, as `sip eval`'s.
    fn label(&self) -> String {
        match self {
            Design::Single { kind, weights, .. } => kind.label(weights),
            Design::Double { weights, .. } => dip_lqr_label(weights),
        }
    }
}

/// A classical controller: `control(obs) -> volts`.
#[pyclass(module = "sip_py._native")]
pub struct NativeController {
    // A Mutex makes the boxed controller shareable (Python objects may move between threads).
    inner: std::sync::Mutex<Built>,
    design: Design,
    dt: SamplePeriod,
    name: &'static str,
    gain: Option<Vec<f64>>,
}

#[pymethods]
impl NativeController {
    /// `NativeController(name, params_json, dt, q, r, pendulum="single")`: `name` one of `lqr`,
    /// `pid`, `sdre`, `swingup` (the double pendulum: `lqr`); `params_json` the plant's
    /// parameters (serde form of `Params`, or of `DipParams` for the double); `dt` the sample
    /// period, s; `q` (4 values, 6 for the double) and `r` the LQR weights (LQR, SDRE and the
    /// swing-up's catch).
    #[new]
    #[pyo3(signature = (name, params_json, dt, q, r, pendulum = "single"))]
    fn new(name: &str, params_json: &str, dt: f64, q: Vec<f64>, r: f64, pendulum: &str) -> PyResult<Self> {
        let cfg = |e: String| ConfigError::new_err(e);
        let dt = SamplePeriod::from_seconds(dt).map_err(|_| cfg("dt must be in [1e-6, 1] s".into()))?;
        if !q.iter().all(|v| v.is_finite() && *v >= 0.0) {
            return Err(cfg("q must be finite weights >= 0".into()));
        }
        if !(r.is_finite() && r > 0.0) {
            return Err(cfg("r must be finite and > 0".into()));
        }
        let design = match pendulum {
            "single" => {
                let kind = Classical::from_name(name).ok_or_else(|| {
                    cfg(format!("controller must be 'lqr', 'pid', 'sdre' or 'swingup', got {name:?}"))
                })?;
                let params: Params = serde_json::from_str(params_json).map_err(|e| cfg(format!("params: {e}")))?;
                params.validate().map_err(|e| cfg(e.to_string()))?;
                let q: [f64; 4] =
                    q.try_into().map_err(|q: Vec<f64>| cfg(format!("q must have 4 entries, got {}", q.len())))?;
                Design::Single { kind, params, weights: LqrWeights { q, r } }
            }
            "double" => {
                if name != "lqr" {
                    return Err(cfg(format!(
                        "controller {name:?}: the double pendulum's classical controller is 'lqr' (the others are \
                         single-pendulum designs)"
                    )));
                }
                let params: DipParams = serde_json::from_str(params_json).map_err(|e| cfg(format!("params: {e}")))?;
                params.validate().map_err(|e| cfg(e.to_string()))?;
                let q: [f64; 6] =
                    q.try_into().map_err(|q: Vec<f64>| cfg(format!("q must have 6 entries, got {}", q.len())))?;
                Design::Double { params, weights: LqrWeights { q, r } }
            }
            other => return Err(cfg(format!("pendulum must be 'single' or 'double', got {other:?}"))),
        };
        let inner = design.build(dt).map_err(cfg)?;
        let gain = match &design {
            Design::Single { kind: Classical::Lqr | Classical::SwingUp, params, weights } => {
                Lqr::new(params, weights, LqrDesign::Discrete { dt }).ok().map(|l| l.gain().to_vec())
            }
            Design::Double { params, weights } => {
                Lqr::dip(params, weights, LqrDesign::Discrete { dt }).ok().map(|l| l.gain().to_vec())
            }
            _ => None,
        };
        let name = match &design {
            Design::Single { kind, .. } => kind.name(),
            Design::Double { .. } => "lqr",
        };
        Ok(Self { inner: std::sync::Mutex::new(inner), design, dt, name, gain })
    }

    /// The command, V, for the observation `[x, alpha, x_dot, alpha_dot]` (the double
    /// pendulum's six states).
    fn control(&mut self, obs: Vec<f64>) -> PyResult<f64> {
        if !obs.iter().all(|v| v.is_finite()) {
            return Err(PyValueError::new_err("observation must be finite"));
        }
        let mut inner = self.inner.lock().map_err(|_| PyValueError::new_err("controller poisoned"))?;
        let n = obs.len();
        let shape = |want: usize| PyValueError::new_err(format!("observation must have shape ({want},), got ({n},)"));
        Ok(match &mut *inner {
            Built::Single(c) => c.control(&<[f64; 4]>::try_from(obs).map_err(|_| shape(4))?),
            Built::Double(c) => c.control(&<[f64; 6]>::try_from(obs).map_err(|_| shape(6))?),
        })
    }

    /// Forget integrator and filter state (before each episode).
    fn reset(&mut self) {
        if let Ok(mut c) = self.inner.lock() {
            match &mut *c {
                Built::Single(c) => c.reset(),
                Built::Double(c) => c.reset(),
            }
        }
    }

    /// `lqr`, `pid`, `sdre` or `swingup`.
    #[getter]
    fn name(&self) -> &'static str {
        self.name
    }

    /// `single` or `double`.
    #[getter]
    fn pendulum(&self) -> &'static str {
        match self.design {
            Design::Single { .. } => "single",
            Design::Double { .. } => "double",
        }
    }

    /// The discrete LQR gain `K` (`u = -K s`) of `lqr` and of the swing-up's catch, else None.
    #[getter]
    fn gain(&self) -> Option<Vec<f64>> {
        self.gain.clone()
    }

    /// The held-out scenarios of `sip eval --controller NAME` (`--double` for the double
    /// pendulum's LQR) on a fresh controller of this design, at its sample period, on its design
    /// plant unless the settings give `params`, the GIL released: the JSON of `sip eval
    /// --json`'s report. Ctrl-C raises `KeyboardInterrupt`.
    fn evaluate(&self, py: Python<'_>, settings_json: &str) -> PyResult<String> {
        let s = EvalSettings::parse(settings_json)?;
        let task = s.task_or(self.design.task())?;
        if let Design::Double { .. } = self.design {
            check_dip_lqr(task).map_err(|why| ConfigError::new_err(format!("evaluate: {why}")))?;
        }
        let label = self.design.label();
        let built = self.design.build(self.dt).map_err(|e| ConfigError::new_err(format!("evaluate: {e}")))?;
        let run = |subject| crate::evaluate::evaluate(py, subject, task, self.dt, &label, &s);
        match (self.design, built) {
            (Design::Single { params, .. }, Built::Single(mut c)) => run(Subject::Single(&mut *c, params)),
            (Design::Double { params, .. }, Built::Double(mut c)) => {
                let gain = self.gain.as_deref().and_then(|g| <[f64; 6]>::try_from(g).ok());
                run(Subject::Double(&mut *c, params, gain))
            }
            _ => Err(ConfigError::new_err("evaluate: the controller built does not match its design")),
        }
    }
}

/// The default LQR weights `(q, r)` of `pendulum` (`single`: Quanser's, `double`: sip's), the
/// one source of `sip_py.Controller`'s defaults.
#[pyfunction]
pub fn default_lqr_weights(pendulum: &str) -> PyResult<(Vec<f64>, f64)> {
    match pendulum {
        "single" => Ok((LqrWeights::QUANSER.q.to_vec(), LqrWeights::QUANSER.r)),
        "double" => Ok((LqrWeights::DIP.q.to_vec(), LqrWeights::DIP.r)),
        other => Err(ConfigError::new_err(format!("pendulum must be 'single' or 'double', got {other:?}"))),
    }
}
