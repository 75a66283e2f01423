//! The one episode runner: a [`Controller`] in closed loop with an [`Environment`] (the single
//! pendulum's [`sip_dynamics::Env`], the double pendulum's [`sip_dynamics::dip_env::DipEnv`]),
//! step by step.
//!
//! Each step the controller sees the observation (through the environment's sensor model) and
//! returns a command; the environment clips it to its voltage limit and applies it. The runner
//! reports every step to a hook (statistics, traces) and ends the episode when the pendulum falls
//! or the cart leaves the track (a non-finite command counts as a failure), when the step budget
//! is spent, or when `interrupted()` returns true (checked every step, so that a signal stops a
//! five-minute evaluation at once).

use crate::Error;
use serde::Serialize;
use sip_control::Controller;
use sip_dynamics::{Environment, State};

/// One step, as the hook of [`run_episode`] sees it (`S` the plant's state).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepRecord<S = State> {
    /// Steps completed in the episode (1 for the first step).
    pub step: u32,
    /// Time at the end of the step, s.
    pub t: f64,
    /// The true state after the step.
    pub state: S,
    /// The controller's command, V (before clipping).
    pub command: f64,
    /// The voltage commanded to the motor after clipping, V.
    pub voltage: f64,
}

/// How an episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EpisodeEnd {
    /// The step budget was spent with the pendulum up.
    Survived,
    /// The pendulum fell, the cart left the track, or the command was not finite, in this step
    /// (0-based: the number of steps that survived).
    Failed(u32),
    /// `interrupted()` returned true after this many steps.
    Interrupted(u32),
}

impl EpisodeEnd {
    /// Steps survived.
    pub fn survived_steps(self, budget: u32) -> u32 {
        match self {
            EpisodeEnd::Survived => budget,
            EpisodeEnd::Failed(k) | EpisodeEnd::Interrupted(k) => k,
        }
    }
}

/// Run `ctrl` on `env` for at most `steps` steps, from `initial` (the true state; `None`: a
/// fresh draw of the environment's reset distribution). The controller is reset first. The
/// hook sees the initial state first (`step` 0, no command), then every step, the failing one
/// included.
pub fn run_episode<E: Environment<N>, const N: usize>(
    ctrl: &mut dyn Controller<N>,
    env: &mut E,
    initial: Option<E::State>,
    steps: u32,
    interrupted: &dyn Fn() -> bool,
    on_step: &mut dyn FnMut(&StepRecord<E::State>),
) -> Result<EpisodeEnd, Error> {
    ctrl.reset();
    let mut obs = env.begin(initial)?;
    let dt = env.period();
    on_step(&StepRecord { step: 0, t: 0.0, state: env.true_state(), command: 0.0, voltage: 0.0 });
    for k in 0..steps {
        if interrupted() {
            return Ok(EpisodeEnd::Interrupted(k));
        }
        let command = ctrl.control(&obs);
        // A non-finite command is the controller's failure (the environment refuses it).
        let Ok(step) = env.advance(command) else {
            return Ok(EpisodeEnd::Failed(k));
        };
        on_step(&StepRecord {
            step: k + 1,
            t: (k + 1) as f64 * dt.seconds(),
            state: step.state,
            command,
            voltage: step.voltage,
        });
        if step.terminated {
            return Ok(EpisodeEnd::Failed(k));
        }
        obs = step.obs;
    }
    Ok(EpisodeEnd::Survived)
}

/// One sample of a closed-loop trace, in the paper's figure units.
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
