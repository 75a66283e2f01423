//! The single environment.

use crate::disturbance::{DisturbanceConfig, Randomization, dead_band};
use crate::eom::State;
use crate::integrate::{Integrator, step};
use crate::math::{abs, clamp_sym};
use crate::params::{Coeffs, Params};
use crate::period::SamplePeriod;
use crate::sensor::{Observer, SensorConfig};
use crate::task::{Limits, RewardWeights, SWING_UP_STEPS, Task};
use crate::{Error, Result, SipRng};
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;

/// 12 degrees in radians, the paper's pendulum failure limit.
pub const ALPHA_LIMIT_12_DEG: f64 = 12.0 * core::f64::consts::PI / 180.0;

/// The longest actuation delay an environment models, samples.
pub const MAX_ACTION_DELAY: u32 = 8;

/// Everything that defines an environment. `Default` is the paper's setting: appendix parameters,
/// semi-implicit Euler at h = 1/50 s, +-10 V, failure at |x| > 0.4 m or |alpha| > 12 deg, 500-step
/// episodes, reset from U(-0.05, 0.05) in all four states, no sensor or disturbance model.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct EnvConfig {
    /// Physical parameters. Default: the paper's appendix table.
    pub params: Params,
    /// Integration scheme. Default [`Integrator::SemiImplicitEuler`].
    pub integrator: Integrator,
    /// Step (control period) h, s (a number of seconds in files). Default the paper's 1/50 s;
    /// in [1e-6, 1] s.
    pub dt: SamplePeriod,
    /// Episode terminates when |x| > `x_limit`, m. Default 0.4.
    pub x_limit: f64,
    /// Episode terminates when |alpha| > `alpha_limit`, rad. Default 12 deg (0.2094 rad).
    pub alpha_limit: f64,
    /// Episode is truncated after this many steps; 0 disables truncation. Default 500 (10 s).
    pub max_steps: u32,
    /// Lower corner of the uniform reset box `[x, alpha, x_dot, alpha_dot]` (m, rad, m/s, rad/s).
    /// Default -0.05 each.
    pub reset_low: [f64; 4],
    /// Upper corner of the uniform reset box. Default +0.05 each.
    pub reset_high: [f64; 4],
    /// Commanded voltages are clipped to `[-voltage_limit, voltage_limit]`, V. Default 10.
    pub voltage_limit: f64,
    /// Actuation delay in whole samples: the command given at step `k` drives the motor during
    /// step `k + action_delay` (a digital controller whose computation takes a sample). The
    /// commands of the first `action_delay` steps of an episode are 0 V. Default 0; at most
    /// [`MAX_ACTION_DELAY`].
    pub action_delay: u32,
    /// Sensor model (what [`Step::obs`] holds). Default: perfect sensing.
    pub sensor: SensorConfig,
    /// Disturbances. Default: none.
    pub disturbance: DisturbanceConfig,
    /// Parameter randomisation at every reset. Default: off.
    pub randomization: Randomization,
    /// The reward's weights ([`Task::reward`]). Default the paper's: 1 per surviving step.
    pub reward: RewardWeights,
    /// The task. Default [`Task::Balance`]; [`EnvConfig::swing_up`] is the swing-up setting.
    pub task: Task,
}

impl Default for EnvConfig {
    fn default() -> Self {
        Self {
            params: Params::default(),
            integrator: Integrator::SemiImplicitEuler,
            dt: SamplePeriod::PAPER,
            x_limit: 0.4,
            alpha_limit: ALPHA_LIMIT_12_DEG,
            max_steps: 500,
            reset_low: [-0.05; 4],
            reset_high: [0.05; 4],
            voltage_limit: 10.0,
            action_delay: 0,
            sensor: SensorConfig::default(),
            disturbance: DisturbanceConfig::default(),
            randomization: Randomization::default(),
            reward: RewardWeights::default(),
            task: Task::Balance,
        }
    }
}

impl EnvConfig {
    /// The swing-up task on the paper's plant: [`Task::SwingUp`], 15 s episodes
    /// ([`SWING_UP_STEPS`]), the default reset box (so `alpha` starts within 0.05 rad of
    /// hanging, the other states within 0.05 of rest at the centre).
    pub fn swing_up() -> Self {
        Self { task: Task::SwingUp, max_steps: SWING_UP_STEPS, ..Self::default() }
    }

    /// Validate every field; the error names the first bad one.
    pub fn validate(&self) -> Result<()> {
        self.params.validate()?;
        check_limits(self.x_limit, self.alpha_limit, self.voltage_limit, self.action_delay)?;
        check_reset_box(&self.reset_low, &self.reset_high)?;
        // The initial state must lie strictly inside the failure limits (the paper's Algorithm 1:
        // "initialize state so |x| < 0.4 and |theta| < 12 deg").
        let inside = |lo: f64, hi: f64, lim: f64| abs(lo) < lim && abs(hi) < lim;
        if !inside(self.reset_low[0], self.reset_high[0], self.x_limit) {
            return Err(Error::config("reset_low/reset_high", "the reset range of x must lie inside x_limit"));
        }
        match self.task {
            Task::Balance if !inside(self.reset_low[1], self.reset_high[1], self.alpha_limit) => {
                return Err(Error::config(
                    "reset_low/reset_high",
                    "the reset range of alpha must lie inside alpha_limit",
                ));
            }
            Task::SwingUp if !inside(self.reset_low[1], self.reset_high[1], core::f64::consts::FRAC_PI_2) => {
                return Err(Error::config(
                    "reset_low/reset_high",
                    "the swing-up reset range of alpha (an offset from hanging) must lie inside +-pi/2",
                ));
            }
            _ => {}
        }
        self.sensor.validate(self.dt.seconds())?;
        self.disturbance.validate(self.dt.seconds())?;
        self.randomization.validate()?;
        self.reward.validate()?;
        Ok(())
    }

    /// The limits of the task's episodes and of the reward.
    #[inline]
    pub fn limits(&self) -> Limits {
        Limits { x: self.x_limit, alpha: self.alpha_limit, volts: self.voltage_limit }
    }

    /// True when no sensor model, disturbance, randomisation or dry friction is active: the
    /// observation is the true state and the plant is the nominal one with smooth dynamics (the
    /// fast path of [`crate::BatchEnv`]).
    pub fn is_nominal(&self) -> bool {
        !self.params.has_dry_friction()
            && self.sensor.is_identity()
            && self.disturbance.is_none()
            && self.randomization.is_off()
            && self.action_delay == 0
            && self.task == Task::Balance
            && self.reward == RewardWeights::default()
    }
}

/// The limits every environment's configuration shares: `x_limit` (m), `alpha_limit` (rad) and
/// `voltage_limit` (V) finite and > 0, the actuation delay at most [`MAX_ACTION_DELAY`].
pub(crate) fn check_limits(x_limit: f64, alpha_limit: f64, voltage_limit: f64, action_delay: u32) -> Result<()> {
    let pos = |v: f64| v.is_finite() && v > 0.0;
    if !pos(x_limit) {
        return Err(Error::config("x_limit", "must be finite and > 0 m"));
    }
    if !pos(alpha_limit) {
        return Err(Error::config("alpha_limit", "must be finite and > 0 rad"));
    }
    if !pos(voltage_limit) {
        return Err(Error::config("voltage_limit", "must be finite and > 0 V"));
    }
    if action_delay > MAX_ACTION_DELAY {
        return Err(Error::config("action_delay", "must be at most 8 samples"));
    }
    Ok(())
}

/// A reset box: every corner finite, `low <= high` component by component.
pub(crate) fn check_reset_box(low: &[f64], high: &[f64]) -> Result<()> {
    if low.iter().zip(high).all(|(lo, hi)| lo.is_finite() && hi.is_finite() && lo <= hi) {
        Ok(())
    } else {
        Err(Error::config("reset_low/reset_high", "must be finite with low <= high"))
    }
}

/// The result of one [`Env::step`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    /// What the controller observes (equals `state` without a sensor model).
    pub obs: State,
    /// The true state after the step.
    pub state: State,
    /// 1 for a step that survives, 0 for the step that fails (the paper sets `r_{t+1} = 1` only
    /// when the pole stays up and the cart on the track).
    pub reward: f64,
    /// The pole fell or the cart left the track (|alpha| > alpha_limit or |x| > x_limit), or the
    /// state became non-finite.
    pub terminated: bool,
    /// The step limit was reached without failure.
    pub truncated: bool,
    /// The voltage commanded to the motor during this step, V: clipped to +-voltage_limit,
    /// and with an actuation delay the command of `action_delay` steps ago (before the motor's
    /// play and voltage noise, which act inside the motor).
    pub voltage: f64,
}

/// The per-environment model state shared by [`Env`] and the general path of
/// [`crate::BatchEnv`]: the current (possibly randomised) parameters with their coefficients,
/// the episode's motor play, the pending commands of the actuation delay, and the observer.
#[derive(Debug, Clone, Copy)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub(crate) struct Lane {
    pub params: Params,
    pub coeffs: Coeffs,
    pub play: f64,
    pub observer: Observer,
    pending: [f64; MAX_ACTION_DELAY as usize],
    head: usize,
}

impl Lane {
    pub fn new(cfg: &EnvConfig) -> Self {
        let params = cfg.params;
        Self {
            params,
            coeffs: params.coefficients(),
            play: cfg.disturbance.play,
            observer: Observer::default(),
            pending: [0.0; MAX_ACTION_DELAY as usize],
            head: 0,
        }
    }

    /// Check a lane restored from outside (a pickle): its delay line's position within the
    /// line, its parameters valid and its coefficients theirs, finite play and pending commands.
    pub fn check_restored(&self, cfg: &EnvConfig) -> Result<()> {
        if self.head >= (cfg.action_delay as usize).max(1) {
            return Err(Error::config("action_delay", "the restored delay line's position is past its length"));
        }
        self.params.validate()?;
        if self.coeffs != self.params.coefficients() {
            return Err(Error::config("params", "the restored coefficients disagree with the parameters"));
        }
        if !(self.play.is_finite() && self.play >= 0.0 && self.pending.iter().all(|v| v.is_finite())) {
            return Err(Error::config("play", "the restored play or pending commands are not finite"));
        }
        Ok(())
    }

    /// Begin an episode: draw parameters and play (if randomised), then the initial state, then
    /// observe.
    pub fn begin(&mut self, cfg: &EnvConfig, rng: &mut SipRng) -> (State, State) {
        if !cfg.randomization.is_off() {
            let (params, play) = cfg.randomization.sample_episode(&cfg.params, cfg.disturbance.play, rng);
            self.params = params;
            self.coeffs = self.params.coefficients();
            self.play = play;
        }
        let s = draw_initial(cfg, rng);
        let obs = self.observe_reset(cfg, &s, rng);
        (s, obs)
    }

    /// Start an episode at the true state `s` (the parameters stay): the delay line empties,
    /// the observer starts afresh.
    pub fn observe_reset(&mut self, cfg: &EnvConfig, s: &State, rng: &mut SipRng) -> State {
        self.pending = [0.0; MAX_ACTION_DELAY as usize];
        self.head = 0;
        if cfg.sensor.is_identity() { *s } else { self.observer.reset(&cfg.sensor, s, rng) }
    }

    /// One step from `s` (which is updated) after `steps` completed steps of the episode.
    /// `volts` must be finite.
    #[inline]
    pub fn advance(&mut self, cfg: &EnvConfig, rng: &mut SipRng, s: &mut State, steps: &mut u32, volts: f64) -> Step {
        let commanded = clamp_sym(volts, cfg.voltage_limit);
        let line = DelayLine { pending: &mut self.pending, head: &mut self.head };
        let dt = cfg.dt.seconds();
        let d =
            drive(&cfg.disturbance, dt, cfg.action_delay, line, self.play, *steps, commanded, &mut s.alpha_dot, rng);
        let (applied, v, force, h) = (d.applied, d.motor, d.force, d.h);
        *s = step(&self.coeffs, cfg.integrator, h, *s, v, force);
        *steps += 1;
        let (terminated, truncated) = outcome(cfg, s, *steps);
        let obs =
            if cfg.sensor.is_identity() { *s } else { self.observer.observe(&cfg.sensor, cfg.dt.seconds(), s, rng) };
        let reward = cfg.task.reward(&cfg.reward, s, applied, terminated, &cfg.limits());
        Step { obs, state: *s, reward, terminated, truncated, voltage: applied }
    }
}

/// The pending commands of an actuation delay: a ring of `action_delay` commands and the
/// position of the oldest.
pub(crate) struct DelayLine<'a> {
    pub pending: &'a mut [f64; MAX_ACTION_DELAY as usize],
    pub head: &'a mut usize,
}

/// What the actuator and the disturbances make of one step's command (every plant's, the single
/// and the double pendulum's): the command applied after the delay, the voltage the motor sees
/// after its play and noise, the cart force, and the step's length.
pub(crate) struct Drive {
    pub applied: f64,
    pub motor: f64,
    pub force: f64,
    pub h: f64,
}

/// [`Drive`] for the clipped command `commanded` at step `steps` of the episode, `dt` the
/// nominal period; a pendulum tap (scheduled, then random) moves `rate`, the (lower) link's
/// angular rate. The generator's draws, in order: the voltage noise, the random taps, the
/// period's jitter (each only where it is on).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(crate) fn drive(
    d: &DisturbanceConfig,
    dt: f64,
    action_delay: u32,
    line: DelayLine<'_>,
    play: f64,
    steps: u32,
    commanded: f64,
    rate: &mut f64,
    rng: &mut SipRng,
) -> Drive {
    let applied = if action_delay == 0 {
        commanded
    } else {
        // A ring of `action_delay` pending commands: take the oldest, queue the new one.
        let out = line.pending[*line.head];
        line.pending[*line.head] = commanded;
        *line.head = (*line.head + 1) % action_delay as usize;
        out
    };
    let mut v = applied;
    if play != 0.0 {
        v = dead_band(v, play);
    }
    if d.voltage_noise_std != 0.0 {
        let z: f64 = rng.sample(StandardNormal);
        v += d.voltage_noise_std * z;
    }
    let mut force = 0.0;
    if let Some(tap) = d.tap {
        *rate += tap.impulse_at(steps, dt);
        force = tap.force_at(steps, dt);
    }
    if let Some(taps) = d.random_taps {
        *rate += taps.draw(dt, rng);
    }
    let h = if d.period_jitter > 0.0 { dt * (1.0 + d.period_jitter * (2.0 * rng.random::<f64>() - 1.0)) } else { dt };
    Drive { applied, motor: v, force, h }
}

/// `(terminated, truncated)` after `steps` steps ending in `s`. A non-finite state terminates.
#[inline(always)]
pub(crate) fn outcome(cfg: &EnvConfig, s: &State, steps: u32) -> (bool, bool) {
    let terminated = cfg.task.terminated(s, &cfg.limits());
    let truncated = !terminated && cfg.max_steps != 0 && steps >= cfg.max_steps;
    (terminated, truncated)
}

/// Draw an initial state of `cfg`'s task from its reset box.
#[inline]
pub(crate) fn draw_initial(cfg: &EnvConfig, rng: &mut SipRng) -> State {
    cfg.task.draw_initial(&cfg.reset_low, &cfg.reset_high, rng)
}

/// The Quanser IP02 single inverted pendulum as a reinforcement-learning environment.
///
/// ## Description
/// A pendulum (the IP02 long pendulum, 0.6413 m) is hinged on a cart driven by a DC motor along
/// a finite track. The motor voltage moves the cart; the goal is to keep the pendulum upright
/// without running the cart off the track. Dynamics are the equations of motion with motor
/// electrodynamics and viscous damping of Bates, *A Hybrid Approach for Reinforcement Learning
/// Using Virtual Policy Gradient for Balancing an Inverted Pendulum* (the paper, Eq. EOM,
/// after Quanser and its reference \[Emi\]), with the appendix parameter table
/// ([`Params::default`]), integrated by semi-implicit Euler at h = 1/50 s ([`Integrator`]).
///
/// ## Action Space
/// One number: the motor voltage in volts. Any finite value is accepted and clipped to
/// `[-10, 10]` V (`voltage_limit`); the clipped value is reported in [`Step::voltage`]. A
/// non-finite voltage is an error and leaves the environment untouched.
///
/// ## Observation Space
/// | index | observation | unit | min | max |
/// |---|---|---|---|---|
/// | 0 | cart position `x` (right positive) | m | -0.4 | 0.4 |
/// | 1 | pendulum angle `alpha` from upright (counter-clockwise positive) | rad | -0.2094 (-12 deg) | 0.2094 |
/// | 2 | cart velocity `x_dot` | m/s | -inf | inf |
/// | 3 | pendulum angular velocity `alpha_dot` | rad/s | -inf | inf |
///
/// The bounds on `x` and `alpha` are where the episode terminates, not hard limits: the
/// terminating observation lies just outside them. With a [`SensorConfig`] the observation is
/// quantised, noisy and/or filtered; the true state is always in [`Step::state`].
///
/// ## Rewards
/// +1 for every step after which the pendulum is within `alpha_limit` and the cart within
/// `x_limit`; 0 for the failing step. An episode of `T` surviving steps returns `T`.
///
/// ## Starting State
/// All four states uniform in `[-0.05, 0.05]` (m, rad, m/s, rad/s), configurable with
/// `reset_low`/`reset_high` within the failure limits.
///
/// ## Episode End
/// * Termination: `|alpha| > 12 deg` or `|x| > 0.4 m` (configurable), or a non-finite state.
/// * Truncation: 500 steps (10 s at 50 Hz; `max_steps`, 0 disables).
///
/// ## Swing-up ([`Task::SwingUp`], [`EnvConfig::swing_up`])
/// The episode starts near hanging (`alpha = pi` plus the reset box's `alpha`), `alpha` is not
/// wrapped (it counts whole turns) and has no limit; the cart's limit stays. Reward
/// `(1 + cos alpha) / 2` per surviving step (1 upright, 0 hanging), 0 for the step that leaves
/// the track; 750-step (15 s) episodes.
///
/// After either, [`Env::step`] returns [`Error::EpisodeOver`] until [`Env::reset`].
///
/// ## Parameters
/// See [`EnvConfig`] (every field documents its unit and default) and [`Params`].
#[derive(Debug, Clone)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Env {
    cfg: EnvConfig,
    lane: Lane,
    rng: SipRng,
    state: State,
    obs: State,
    steps: u32,
    done: bool,
}

impl Env {
    /// Check an environment restored from outside (a pickle, a file): the configuration, the
    /// state, and the per-episode model state (the delay line, the drawn parameters).
    pub fn check_restored(&self) -> Result<()> {
        self.cfg.validate()?;
        if !(self.state.is_finite() && self.obs.is_finite()) {
            return Err(Error::config("state", "must be finite"));
        }
        self.lane.check_restored(&self.cfg)
    }

    /// A validated environment, its generator seeded with `seed`, reset to a first initial state.
    pub fn new(cfg: EnvConfig, seed: u64) -> Result<Self> {
        cfg.validate()?;
        let mut env = Self {
            cfg,
            lane: Lane::new(&cfg),
            rng: SipRng::seed_from_u64(seed),
            state: State::default(),
            obs: State::default(),
            steps: 0,
            done: false,
        };
        env.reset(None);
        Ok(env)
    }

    /// Start a new episode and return the first observation. `Some(seed)` re-seeds the
    /// environment's generator first (reproducible resets); `None` continues its stream.
    pub fn reset(&mut self, seed: Option<u64>) -> State {
        if let Some(seed) = seed {
            self.rng = SipRng::seed_from_u64(seed);
        }
        let (s, obs) = self.lane.begin(&self.cfg, &mut self.rng);
        self.start(s, obs)
    }

    /// Start a new episode from the given true state (for scripted experiments such as
    /// `sip simulate`). Parameters are not re-randomised. The state must be finite.
    pub fn reset_to(&mut self, state: State) -> Result<State> {
        if !state.is_finite() {
            return Err(Error::NonFiniteState);
        }
        let obs = self.lane.observe_reset(&self.cfg, &state, &mut self.rng);
        Ok(self.start(state, obs))
    }

    fn start(&mut self, s: State, obs: State) -> State {
        self.state = s;
        self.obs = obs;
        self.steps = 0;
        self.done = false;
        obs
    }

    /// Apply `volts` (clipped to the voltage limit) for one step.
    ///
    /// Errors: [`Error::NonFiniteVoltage`] for NaN or infinite input, [`Error::EpisodeOver`]
    /// after termination or truncation; in both cases nothing changes.
    #[inline]
    pub fn step(&mut self, volts: f64) -> Result<Step> {
        if !volts.is_finite() {
            return Err(Error::NonFiniteVoltage);
        }
        if self.done {
            return Err(Error::EpisodeOver);
        }
        let step = self.lane.advance(&self.cfg, &mut self.rng, &mut self.state, &mut self.steps, volts);
        self.obs = step.obs;
        self.done = step.terminated || step.truncated;
        Ok(step)
    }

    /// The true state.
    pub fn state(&self) -> State {
        self.state
    }

    /// The latest observation.
    pub fn observation(&self) -> State {
        self.obs
    }

    /// Steps taken in the current episode.
    pub fn steps(&self) -> u32 {
        self.steps
    }

    /// Time since reset, s.
    pub fn time(&self) -> f64 {
        self.steps as f64 * self.cfg.dt.seconds()
    }

    /// True after termination or truncation (until the next reset).
    pub fn is_done(&self) -> bool {
        self.done
    }

    /// The configuration.
    pub fn config(&self) -> &EnvConfig {
        &self.cfg
    }

    /// The parameters of the current episode (differ from `config().params` under randomisation).
    pub fn params(&self) -> &Params {
        &self.lane.params
    }

    /// Replace the nominal parameters (validated); takes effect immediately and at every reset.
    pub fn set_params(&mut self, params: Params) -> Result<()> {
        params.validate()?;
        self.cfg.params = params;
        self.lane.params = params;
        self.lane.coeffs = params.coefficients();
        Ok(())
    }

    /// The motor play (dead-band half-width) of the current episode, V (drawn at reset when the
    /// play is randomised).
    pub fn play(&self) -> f64 {
        self.lane.play
    }
}
