//! Scripted open-loop rollouts: the engine behind `sip simulate` and `sip_py.simulate`.

use crate::env::{Env, EnvConfig};
use crate::eom::State;
use crate::mechanism::Integrator;
use crate::period::SamplePeriod;
use crate::{Error, Result};
use alloc::vec::Vec;

/// One row of a rollout: the true state after `step` steps and the voltage applied during that
/// step (after clipping; 0 for row 0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Row {
    /// Step index (0 is the initial state).
    pub step: u32,
    /// Time, s (`step * dt`).
    pub t: f64,
    /// State after the step.
    pub state: State,
    /// Clipped voltage applied during the step, V.
    pub voltage: f64,
}

/// How a rollout ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum End {
    /// Every voltage was applied.
    Complete,
    /// The pendulum fell or the cart left the track (with termination on) in the last row's step.
    Terminated,
    /// The state overflowed to a non-finite value in step `.0` (1-based); that step produced
    /// no row.
    NonFinite(u32),
}

/// Apply `volts` open-loop from `initial` with the given scheme and step, on the nominal plant
/// of `base` (its parameters, limits and voltage limit; its reset box, sensor and disturbance
/// models are not used), handing each row to `on_row` as it is computed (constant memory
/// however long the rollout).
///
/// Row 0 is the initial state; then one row per voltage, until the voltages run out, or, with
/// `terminate`, the pendulum falls or the cart leaves the track (the rollout ends with the
/// terminating step), or the state stops being finite. Errors: a non-finite initial state or
/// voltage (the index of the bad voltage is in `Err((index, error))`, found when it is reached)
/// or an invalid configuration.
pub fn simulate_with(
    base: &EnvConfig,
    integrator: Integrator,
    dt: SamplePeriod,
    initial: State,
    volts: impl IntoIterator<Item = f64>,
    terminate: bool,
    mut on_row: impl FnMut(&Row),
) -> core::result::Result<End, (Option<usize>, Error)> {
    let mut cfg = EnvConfig {
        integrator,
        dt,
        max_steps: 0,
        sensor: Default::default(),
        disturbance: Default::default(),
        randomization: Default::default(),
        ..*base
    };
    if !terminate {
        cfg.x_limit = f64::MAX;
        cfg.alpha_limit = f64::MAX;
    }
    // The reset box only matters for random resets; keep it valid under any limits.
    cfg.reset_low = [0.0; 4];
    cfg.reset_high = [0.0; 4];
    let mut env = Env::new(cfg, 0).map_err(|e| (None, e))?;
    env.reset_to(initial).map_err(|e| (None, e))?;
    on_row(&Row { step: 0, t: 0.0, state: initial, voltage: 0.0 });
    for (k, v) in volts.into_iter().enumerate() {
        let s = env.step(v).map_err(|e| (Some(k), e))?;
        let step = (k + 1) as u32;
        if !s.state.is_finite() {
            return Ok(End::NonFinite(step));
        }
        on_row(&Row { step, t: step as f64 * dt.seconds(), state: s.state, voltage: s.voltage });
        if s.terminated {
            return Ok(End::Terminated);
        }
    }
    Ok(End::Complete)
}

/// [`simulate_with`], collecting the rows (a rollout whose state overflowed ends with the last
/// finite row).
pub fn simulate(
    base: &EnvConfig,
    integrator: Integrator,
    dt: SamplePeriod,
    initial: State,
    volts: &[f64],
    terminate: bool,
) -> core::result::Result<Vec<Row>, (Option<usize>, Error)> {
    if let Some(i) = volts.iter().position(|v| !v.is_finite()) {
        return Err((Some(i), Error::NonFiniteVoltage));
    }
    let mut rows = Vec::with_capacity(volts.len() + 1);
    simulate_with(base, integrator, dt, initial, volts.iter().copied(), terminate, |r| rows.push(*r))?;
    Ok(rows)
}

/// Convenience: [`simulate`] on the default plant, returning only the states.
pub fn trajectory(
    initial: State,
    volts: &[f64],
    integrator: Integrator,
    dt: SamplePeriod,
    terminate: bool,
) -> Result<Vec<State>> {
    simulate(&EnvConfig::default(), integrator, dt, initial, volts, terminate)
        .map(|rows| rows.into_iter().map(|r| r.state).collect())
        .map_err(|(_, e)| e)
}
