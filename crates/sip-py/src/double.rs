//! The double pendulum in `sip_py._native`: its environment (`NativeDipEnv`, the core of
//! `sip_py.DipEnv`) and batch (`NativeDipVectorEnv`, of `sip_py.DipVectorEnv`), and the checks'
//! functions (its accelerations, linearisation and LQR gain).

use crate::ConfigError;
use crate::native_batch::native_batch;
use crate::native_env::native_env;
use numpy::{PyArray1, PyArray2, PyArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use sip_dynamics::SamplePeriod;
use sip_dynamics::dip::DipState;
use sip_dynamics::dip_env::{DipBatchEnv, DipEnv, DipEnvConfig};

/// Parse and validate a double-pendulum configuration given as JSON (the serde form of
/// [`DipEnvConfig`]; missing fields take their defaults).
fn dip_env_config(json: &str) -> PyResult<DipEnvConfig> {
    let cfg: DipEnvConfig =
        serde_json::from_str(json).map_err(|e| ConfigError::new_err(format!("configuration: {e}")))?;
    cfg.validate().map_err(|e| ConfigError::new_err(e.to_string()))?;
    Ok(cfg)
}

/// The frame of `env` with `volts` applied (`NativeDipEnv.render_rgb`): the cart and both
/// links at the true state, the time, both angles and `volts` in its top-left corner.
fn dip_frame<'py>(
    py: Python<'py>,
    env: &DipEnv,
    volts: f64,
    width: usize,
    height: usize,
) -> PyResult<Bound<'py, numpy::PyArray3<u8>>> {
    let (s, cfg, p) = (env.state(), env.config(), env.params());
    let t = env.steps() as f64 * cfg.dt.seconds();
    let label = format!(
        "t {t:5.2} s  a1 {:+6.2}  a2 {:+6.2} deg  V {volts:+5.2}",
        s.alpha1.to_degrees(),
        s.alpha2.to_degrees()
    );
    // The lower link to its joint, then the upper link as a uniform rod (twice its centre of
    // mass), as the single pendulum is drawn.
    let links = [(s.alpha1, p.upper.joint_at), (s.alpha2, 2.0 * p.upper.l2)];
    let img = crate::render::draw_links(
        s.x,
        &links,
        cfg.x_limit,
        volts / cfg.voltage_limit,
        false,
        width,
        height,
        Some(&label),
    );
    PyArray1::from_vec(py, img).reshape([height, width, 3])
}

native_env! {
    /// One double-pendulum environment (`sip_dynamics::dip_env::DipEnv`), the native core of
    /// `sip_py.DipEnv`.
    NativeDipEnv(DipEnv, DipState, 6), dip_env_config, dip_frame
}

/// Lane `lane`'s frame of `batch` with its last voltage (`NativeDipVectorEnv.render_rgb`).
fn dip_batch_frame<'py>(
    py: Python<'py>,
    batch: &DipBatchEnv,
    lane: usize,
    width: usize,
    height: usize,
) -> PyResult<Bound<'py, numpy::PyArray3<u8>>> {
    let Some(env) = batch.env(lane) else {
        return Err(PyValueError::new_err(format!("lane must be below {}", batch.len())));
    };
    dip_frame(py, env, batch.voltages()[lane], width, height)
}

/// Every lane's true state, row-major.
fn dip_batch_states(batch: &DipBatchEnv) -> Vec<f64> {
    (0..batch.len()).flat_map(|i| batch.state(i).map(DipState::to_array).unwrap_or_default()).collect()
}

native_batch! {
    /// `n` double-pendulum environments stepped together (`sip_dynamics::dip_env::DipBatchEnv`,
    /// in any of Gymnasium's autoreset modes, lane `i` seeded `seed + i`), the native core of
    /// `sip_py.DipVectorEnv`.
    NativeDipVectorEnv(DipBatchEnv, DipState, 6), "DipVectorEnv", dip_env_config, dip_batch_frame, dip_batch_states
}

/// The names of the joint's and upper link's parameters that the randomisation's `links` draws,
/// in its order.
#[pyfunction]
fn dip_link_names() -> Vec<&'static str> {
    sip_dynamics::dip_env::DIP_LINK_NAMES.to_vec()
}

/// The default double-pendulum environment configuration as JSON.
#[pyfunction]
fn default_dip_env_config() -> String {
    serde_json::to_string(&DipEnvConfig::default()).unwrap_or_default()
}

/// The double pendulum's default parameters as JSON (the serde form of
/// `sip_dynamics::dip::DipParams`: `ip02`, the single pendulum's table, and the joint and upper
/// link).
#[pyfunction]
fn dip_default_params() -> String {
    serde_json::to_string(&sip_dynamics::dip::DipParams::default()).unwrap_or_default()
}

fn dip_params(params_json: Option<&str>) -> PyResult<sip_dynamics::dip::DipParams> {
    let p: sip_dynamics::dip::DipParams = match params_json {
        Some(j) => serde_json::from_str(j).map_err(|e| ConfigError::new_err(format!("params_json: {e}")))?,
        None => Default::default(),
    };
    p.validate().map_err(|e| ConfigError::new_err(format!("params_json: {e}")))?;
    Ok(p)
}

/// A linear model `(A, B)` as numpy arrays.
type LinearModel<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<f64>>);

/// The double pendulum's linearisation at upright: `(A, B)`, shapes (6, 6) and (6,), state
/// `x, alpha1, alpha2, x_dot, alpha1_dot, alpha2_dot`, input in volts.
#[pyfunction]
#[pyo3(signature = (params_json = None))]
fn dip_linearize<'py>(py: Python<'py>, params_json: Option<&str>) -> PyResult<LinearModel<'py>> {
    let (a, b) = sip_dynamics::dip::dip_linearize(&dip_params(params_json)?.coefficients());
    let rows: Vec<f64> = (0..6).flat_map(|i| (0..6).map(move |j| a[(i, j)])).collect();
    Ok((PyArray1::from_vec(py, rows).reshape([6, 6])?, PyArray1::from_slice(py, b.as_slice())))
}

/// The double pendulum's LQR gain `K` (`u = -K s`) for `Q = diag(q)` and `R = r`: continuous
/// when `dt` is None, else discrete at the sample period `dt` (s).
#[pyfunction]
#[pyo3(signature = (q, r, dt = None, params_json = None))]
fn dip_lqr<'py>(
    py: Python<'py>,
    q: [f64; 6],
    r: f64,
    dt: Option<f64>,
    params_json: Option<&str>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let p = dip_params(params_json)?;
    let design = match dt {
        None => sip_control::LqrDesign::Continuous,
        Some(dt) => sip_control::LqrDesign::Discrete {
            dt: SamplePeriod::from_seconds(dt).map_err(|_| ConfigError::new_err("dt must be in [1e-6, 1] s"))?,
        },
    };
    let s = sip_control::lqr::design_dip(&p, q, r, design).map_err(|e| ConfigError::new_err(e.to_string()))?;
    Ok(PyArray1::from_slice(py, &s.k))
}

/// The double pendulum's accelerations `(x_ddot, alpha1_ddot, alpha2_ddot)` at each row of
/// `states` (shape (n, 6): `x, alpha1, alpha2, x_dot, alpha1_dot, alpha2_dot`) under `volts`
/// (shape (n,)), for the parameters `params_json` (default: the defaults); shape (n, 3).
#[pyfunction]
#[pyo3(signature = (states, volts, params_json = None))]
fn dip_accelerations<'py>(
    py: Python<'py>,
    states: numpy::PyReadonlyArray2<'py, f64>,
    volts: numpy::PyReadonlyArray1<'py, f64>,
    params_json: Option<&str>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    use sip_dynamics::mechanism::Mechanism;
    let p = dip_params(params_json)?;
    let (st, v) = (states.as_array(), volts.as_array());
    let n = st.shape()[0];
    if st.shape()[1] != 6 || v.len() != n {
        return Err(PyValueError::new_err(format!(
            "states must have shape (n, 6) and volts (n,), got {:?} and ({},)",
            st.shape(),
            v.len()
        )));
    }
    if !st.iter().chain(v.iter()).all(|x| x.is_finite()) {
        return Err(PyValueError::new_err("states and volts must be finite"));
    }
    let c = p.coefficients();
    let out: Vec<f64> = (0..n)
        .flat_map(|i| {
            let q = [st[[i, 0]], st[[i, 1]], st[[i, 2]]];
            let w = [st[[i, 3]], st[[i, 4]], st[[i, 5]]];
            c.accelerations(&q, &w, v[i], 0.0)
        })
        .collect();
    PyArray1::from_vec(py, out).reshape([n, 3])
}

/// Add the double pendulum's classes and functions to the module.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<NativeDipEnv>()?;
    m.add_class::<NativeDipVectorEnv>()?;
    m.add_function(wrap_pyfunction!(default_dip_env_config, m)?)?;
    m.add_function(wrap_pyfunction!(dip_link_names, m)?)?;
    m.add_function(wrap_pyfunction!(dip_default_params, m)?)?;
    m.add_function(wrap_pyfunction!(dip_accelerations, m)?)?;
    m.add_function(wrap_pyfunction!(dip_linearize, m)?)?;
    m.add_function(wrap_pyfunction!(dip_lqr, m)?)?;
    Ok(())
}
