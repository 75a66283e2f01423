//! Evaluating a controller on the plant: balance time from fresh initial states, the tap test,
//! and traces for the seed's figure layout.

use crate::Error;
use serde::Serialize;
use sip_dynamics::{DisturbanceConfig, Env, EnvConfig, State, Tap};

/// One sample of a closed-loop trace, in the seed's figure units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TracePoint {
    /// Time, s.
    pub t: f64,
    /// Cart position, mm.
    pub x_mm: f64,
    /// Cart velocity, mm/s.
    pub x_dot_mm_s: f64,
    /// Pendulum angle, deg.
    pub alpha_deg: f64,
    /// Applied voltage, V.
    pub volts: f64,
}

impl TracePoint {
    /// The point of state `s` at time `t` (s) with `volts` applied.
    pub fn new(s: State, t: f64, volts: f64) -> Self {
        Self { t, x_mm: s.x * 1e3, x_dot_mm_s: s.x_dot * 1e3, alpha_deg: s.alpha.to_degrees(), volts }
    }
}

/// Balance test result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BalanceReport {
    /// Episodes run.
    pub episodes: u32,
    /// Episode length, s.
    pub seconds: f64,
    /// Time balanced in each episode, s.
    pub balance_seconds: Vec<f64>,
    /// Episodes that lasted the full length.
    pub survived: u32,
    /// Mean time balanced, s.
    pub mean_seconds: f64,
    /// Shortest time balanced, s.
    pub min_seconds: f64,
}

/// Tap test result: 20 s from rest-like start with a pendulum tap 10 s in.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TapReport {
    /// Angular-velocity jump of the tap, rad/s.
    pub tap_alpha_dot: f64,
    /// Balanced the full 20 s.
    pub survived: bool,
    /// Time balanced, s.
    pub balance_seconds: f64,
    /// Largest |alpha| after the tap, deg.
    pub max_abs_alpha_deg_after_tap: f64,
}

/// Run `ctrl` (observation -> volts) for at most `steps` steps from the environment's current
/// state; returns the steps survived. A non-finite command counts as a failure.
pub fn run_episode<C: FnMut(&State) -> f64>(
    env: &mut Env,
    ctrl: &mut C,
    steps: u32,
    mut on_step: impl FnMut(&Env, f64),
) -> u32 {
    let mut obs = env.observation();
    for k in 0..steps {
        let v = ctrl(&obs);
        match env.step(v) {
            Ok(s) => {
                on_step(env, s.voltage);
                if s.terminated {
                    return k;
                }
                obs = s.obs;
                if s.truncated {
                    return k + 1;
                }
            }
            Err(_) => return k,
        }
    }
    steps
}

fn eval_env(base: &EnvConfig, tap: Option<Tap>, seed: u64) -> Result<Env, Error> {
    let cfg = EnvConfig { max_steps: 0, disturbance: DisturbanceConfig { tap, ..base.disturbance }, ..*base };
    Env::new(cfg, seed).map_err(|e| Error::Config { field: "environment", problem: e.to_string() })
}

/// Balance time of `ctrl` from `episodes` fresh initial states of `base`'s reset box, each up to
/// `seconds` long.
pub fn balance_test<C: FnMut(&State) -> f64>(
    ctrl: &mut C,
    base: &EnvConfig,
    episodes: u32,
    seconds: f64,
    seed: u64,
) -> Result<BalanceReport, Error> {
    let steps = (seconds / base.dt).round() as u32;
    let mut env = eval_env(base, None, seed)?;
    let mut times = Vec::with_capacity(episodes as usize);
    for _ in 0..episodes {
        env.reset(None);
        let n = run_episode(&mut env, ctrl, steps, |_, _| {});
        times.push(n as f64 * base.dt);
    }
    let survived = times.iter().filter(|t| **t + 1e-9 >= steps as f64 * base.dt).count() as u32;
    let mean = times.iter().sum::<f64>() / times.len().max(1) as f64;
    let min = times.iter().cloned().fold(f64::INFINITY, f64::min);
    Ok(BalanceReport { episodes, seconds, balance_seconds: times, survived, mean_seconds: mean, min_seconds: min })
}

/// A closed-loop trace of `seconds` from `initial`, with an optional tap; also returns the
/// steps survived (the trace ends with the failing step if the pendulum falls).
pub fn trace<C: FnMut(&State) -> f64>(
    ctrl: &mut C,
    base: &EnvConfig,
    initial: State,
    seconds: f64,
    tap: Option<Tap>,
) -> Result<(Vec<TracePoint>, u32), Error> {
    let steps = (seconds / base.dt).round() as u32;
    let mut env = eval_env(base, tap, 0)?;
    let mut out = Vec::with_capacity(steps as usize + 1);
    env.reset_to(initial).map_err(|e| Error::Config { field: "initial state", problem: e.to_string() })?;
    out.push(TracePoint::new(initial, 0.0, 0.0));
    let survived = run_episode(&mut env, ctrl, steps, |e, v| out.push(TracePoint::new(e.state(), e.time(), v)));
    Ok((out, survived))
}

/// The tap test: 20 s from `initial` with a pendulum tap of `tap_alpha_dot` rad/s at 10 s.
pub fn tap_test<C: FnMut(&State) -> f64>(
    ctrl: &mut C,
    base: &EnvConfig,
    initial: State,
    tap_alpha_dot: f64,
) -> Result<(TapReport, Vec<TracePoint>), Error> {
    let tap = Tap::Pendulum { time: 10.0, delta_alpha_dot: tap_alpha_dot };
    let (tr, survived) = trace(ctrl, base, initial, 20.0, Some(tap))?;
    let max_after = tr.iter().filter(|p| p.t >= 10.0).map(|p| p.alpha_deg.abs()).fold(0.0, f64::max);
    let steps = (20.0 / base.dt).round() as u32;
    let report = TapReport {
        tap_alpha_dot,
        survived: survived >= steps,
        balance_seconds: survived as f64 * base.dt,
        max_abs_alpha_deg_after_tap: max_after,
    };
    Ok((report, tr))
}
