//! The double pendulum as an environment: [`DipEnv`], and [`DipBatchEnv`], N of them stepped by
//! one call (feature `alloc`).
//!
//! The plant is [`crate::dip`]'s, integrated by the schemes every plant shares
//! ([`crate::mechanism::step_mechanism`]); the command goes through the same actuator as the
//! single pendulum's (the clip, the actuation delay, the motor's play, voltage noise, taps and a
//! jittered period: [`DisturbanceConfig`], one code path for both plants), and the sensors are
//! the rig's three encoders ([`DipSensorConfig`]). The task ([`DipEnvConfig::task`]) is the
//! balance of both links or their swing-up from hanging.

#[cfg(feature = "alloc")]
use crate::batch::Autoreset;
use crate::dip::{DipCoeffs, DipParams, DipState, dip_step};
use crate::disturbance::{DisturbanceConfig, Randomization};
use crate::env::{ALPHA_LIMIT_12_DEG, DelayLine, MAX_ACTION_DELAY, check_limits, check_reset_box, drive};
use crate::math::{abs, clamp_sym, sin_cos};
use crate::mechanism::Integrator;
use crate::period::SamplePeriod;
use crate::sensor::{
    CART_M_PER_COUNT, PENDULUM_RAD_PER_COUNT, VelocityEstimate, check_velocity_estimate, quantize, tustin_derivative,
};
use crate::task::{RewardWeights, SWING_UP_STEPS, Task};
use crate::{Error, Result, SipRng};
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;

/// The three encoders of the double pendulum on the IP02 and how velocities are estimated.
/// `Default` is a perfect sensor: the observation is the true state.
///
/// The cart's encoder reads `x`, the pivot's the lower link's angle `alpha1`, and the joint's
/// (the third encoder, on the lower link's end) the relative angle `alpha2 - alpha1`: the upper
/// link's observed angle is the pivot's reading plus the joint's, so it carries the
/// quantisation and the noise of both.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct DipSensorConfig {
    /// Standard deviation of the Gaussian noise on each reading: the three encoders
    /// `[x (m), alpha1 (rad), alpha2 - alpha1 (rad)]`, then the three rates
    /// `[x_dot (m/s), alpha1_dot (rad/s), alpha2_dot (rad/s)]` (the rates' entries are ignored
    /// with filtered velocities: the noise enters through the positions). Default all 0.
    pub noise_std: [f64; 6],
    /// Quantise the three encoders to whole counts (round to nearest). Default false.
    pub quantize: bool,
    /// Cart encoder resolution, m/count. Default [`CART_M_PER_COUNT`].
    pub cart_m_per_count: f64,
    /// Pivot encoder resolution, rad/count. Default [`PENDULUM_RAD_PER_COUNT`] (4096 counts per
    /// revolution).
    pub lower_rad_per_count: f64,
    /// Joint encoder resolution, rad/count. Default [`PENDULUM_RAD_PER_COUNT`] (an assumption:
    /// the same 4096-count encoder as the pivot's).
    pub joint_rad_per_count: f64,
    /// Velocity estimate (the derivative filter runs on the observed `x`, `alpha1`, `alpha2`).
    /// Default [`VelocityEstimate::True`].
    pub velocity: VelocityEstimate,
}

impl Default for DipSensorConfig {
    fn default() -> Self {
        Self {
            noise_std: [0.0; 6],
            quantize: false,
            cart_m_per_count: CART_M_PER_COUNT,
            lower_rad_per_count: PENDULUM_RAD_PER_COUNT,
            joint_rad_per_count: PENDULUM_RAD_PER_COUNT,
            velocity: VelocityEstimate::True,
        }
    }
}

impl DipSensorConfig {
    /// True when the observation is the true state.
    pub fn is_identity(&self) -> bool {
        self.noise_std == [0.0; 6] && !self.quantize && self.velocity == VelocityEstimate::True
    }

    /// The rig's sensing, as [`crate::SensorConfig::realistic`] is the single pendulum's: three
    /// quantised encoders, Quanser's 50 rad/s derivative filter, and the given noise on the
    /// three encoder readings `[x (m), alpha1 (rad), alpha2 - alpha1 (rad)]`.
    pub fn realistic(encoder_noise: [f64; 3]) -> Self {
        let [x, a1, joint] = encoder_noise;
        Self {
            noise_std: [x, a1, joint, 0.0, 0.0, 0.0],
            quantize: true,
            velocity: VelocityEstimate::Filtered { cutoff_rad_s: 50.0 },
            ..Self::default()
        }
    }

    fn validate(&self, dt: f64) -> Result<()> {
        if !self.noise_std.iter().all(|s| s.is_finite() && *s >= 0.0 && *s <= 1e3) {
            return Err(Error::config("sensor.noise_std", "must be in [0, 1e3]"));
        }
        for (field, res) in [
            ("sensor.cart_m_per_count", self.cart_m_per_count),
            ("sensor.lower_rad_per_count", self.lower_rad_per_count),
            ("sensor.joint_rad_per_count", self.joint_rad_per_count),
        ] {
            if !(res.is_finite() && res > 0.0) {
                return Err(Error::config(field, "must be finite and > 0"));
            }
        }
        check_velocity_estimate(self.velocity, dt)
    }
}

/// The running state of the three encoders' observer (the previous positions and the filter's
/// velocities).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
struct DipObserver {
    prev: [f64; 3],
    vel: [f64; 3],
}

impl DipObserver {
    fn positions<R: Rng>(cfg: &DipSensorConfig, s: &DipState, rng: &mut R) -> [f64; 3] {
        let mut r = [s.x, s.alpha1, s.alpha2 - s.alpha1];
        if cfg.quantize {
            r[0] = quantize(r[0], cfg.cart_m_per_count);
            r[1] = quantize(r[1], cfg.lower_rad_per_count);
            r[2] = quantize(r[2], cfg.joint_rad_per_count);
        }
        for (i, ri) in r.iter_mut().enumerate() {
            if cfg.noise_std[i] > 0.0 {
                let z: f64 = rng.sample(StandardNormal);
                *ri += cfg.noise_std[i] * z;
            }
        }
        [r[0], r[1], r[1] + r[2]]
    }

    fn rates<R: Rng>(cfg: &DipSensorConfig, s: &DipState, rng: &mut R) -> [f64; 3] {
        let mut v = [s.x_dot, s.alpha1_dot, s.alpha2_dot];
        for (i, vi) in v.iter_mut().enumerate() {
            if cfg.noise_std[3 + i] > 0.0 {
                let z: f64 = rng.sample(StandardNormal);
                *vi += cfg.noise_std[3 + i] * z;
            }
        }
        v
    }

    fn reset<R: Rng>(&mut self, cfg: &DipSensorConfig, s: &DipState, rng: &mut R) -> DipState {
        let p = Self::positions(cfg, s, rng);
        let v = match cfg.velocity {
            VelocityEstimate::True => Self::rates(cfg, s, rng),
            VelocityEstimate::Filtered { .. } => [0.0; 3],
        };
        (self.prev, self.vel) = (p, v);
        DipState::join(p, v)
    }

    fn observe<R: Rng>(&mut self, cfg: &DipSensorConfig, h: f64, s: &DipState, rng: &mut R) -> DipState {
        let p = Self::positions(cfg, s, rng);
        let v = match cfg.velocity {
            VelocityEstimate::True => Self::rates(cfg, s, rng),
            VelocityEstimate::Filtered { cutoff_rad_s } => {
                let (a, b) = tustin_derivative(cutoff_rad_s, h);
                core::array::from_fn(|i| a * self.vel[i] + b * (p[i] - self.prev[i]))
            }
        };
        (self.prev, self.vel) = (p, v);
        DipState::join(p, v)
    }
}

/// The names of the double pendulum's own parameters that [`DipRandomization::links`] draws,
/// in its order.
pub const DIP_LINK_NAMES: [&str; 4] = ["joint_mass", "m2", "l2", "b2"];

/// Per-episode randomisation of the double pendulum (domain randomisation): the IP02's and the
/// lower link's parameters and the motor play as the single pendulum's ([`Randomization`], on
/// [`DipParams::ip02`]), and factors on the joint and the upper link ([`DIP_LINK_NAMES`]).
/// `Default` is off.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct DipRandomization {
    /// The IP02's and the lower link's factors and the play's range.
    pub ip02: Randomization,
    /// `(lo, hi)` factors on `joint_mass`, `m2`, `l2`, `b2`. Default `(1, 1)` each.
    pub links: [(f64, f64); 4],
}

impl Default for DipRandomization {
    fn default() -> Self {
        Self { ip02: Randomization::default(), links: [(1.0, 1.0); 4] }
    }
}

impl DipRandomization {
    /// Every uncertain parameter within `1 +- fraction`: the single pendulum's
    /// ([`Randomization::uncertain`]: `bp`, `beq`, `jm`, `lp`, `m`, `mp`, `rm`, the motor
    /// constants together) and all four of the joint's and the upper link's.
    pub fn uncertain(fraction: f64) -> Self {
        let r = (1.0 - fraction, 1.0 + fraction);
        Self { ip02: Randomization::uncertain(fraction), links: [r; 4] }
    }

    /// True when nothing is randomised.
    pub fn is_off(&self) -> bool {
        self.ip02.is_off() && self.links.iter().all(|&(lo, hi)| lo == 1.0 && hi == 1.0)
    }

    fn validate(&self) -> Result<()> {
        self.ip02.validate()?;
        if !self.links.iter().all(|&(lo, hi)| lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= hi) {
            return Err(Error::config("randomization.links", "each range must be finite with 0 < lo <= hi"));
        }
        Ok(())
    }

    /// One episode's draw around `nominal`: the IP02's parameters ([`Randomization::sample`]),
    /// then the links' (one uniform draw per randomised factor, in [`DIP_LINK_NAMES`] order),
    /// then the play ([`Randomization::sample_play`]).
    pub fn sample_episode<R: Rng>(&self, nominal: &DipParams, nominal_play: f64, rng: &mut R) -> (DipParams, f64) {
        let mut p = *nominal;
        p.ip02 = self.ip02.sample(&nominal.ip02, rng);
        for (v, &(lo, hi)) in
            [&mut p.upper.joint_mass, &mut p.upper.m2, &mut p.upper.l2, &mut p.upper.b2].into_iter().zip(&self.links)
        {
            if lo != 1.0 || hi != 1.0 {
                let u: f64 = rng.random();
                *v *= lo + (hi - lo) * u;
            }
        }
        (p, self.ip02.sample_play(nominal_play, rng))
    }
}

/// Everything that defines a double-pendulum environment. `Default`: the default plant
/// ([`DipParams::default`]), semi-implicit Euler at the paper's 1/50 s, +-10 V, failure at
/// |x| > 0.4 m or either link more than 12 deg from upright, 500-step episodes, reset from
/// U(-0.05, 0.05) in all six states, no sensor or disturbance model.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct DipEnvConfig {
    /// The task: [`Task::Balance`] (both links kept upright) or [`Task::SwingUp`] (both links
    /// swung up from hanging: the reset box is an offset from `alpha1 = alpha2 = pi`, the
    /// angles are free and not wrapped, the episode fails only off the track, and the alive
    /// term of the reward is `alive ((1 + cos alpha1) / 2 + (1 + cos alpha2) / 2) / 2`).
    /// Default [`Task::Balance`]; [`DipEnvConfig::swing_up`] is the swing-up setting.
    pub task: Task,
    /// Physical parameters. Default [`DipParams::default`] (two of them assumptions).
    pub params: DipParams,
    /// Integration scheme. Default [`Integrator::SemiImplicitEuler`].
    pub integrator: Integrator,
    /// Step (control period) h, s. Default the paper's 1/50 s.
    pub dt: SamplePeriod,
    /// The episode terminates when |x| > `x_limit`, m. Default 0.4.
    pub x_limit: f64,
    /// The episode terminates when |alpha1| or |alpha2| (each link's angle from upright)
    /// exceeds `alpha_limit`, rad. Default 12 deg (the paper's single-pendulum limit; an
    /// assumption for the double).
    pub alpha_limit: f64,
    /// The episode is truncated after this many steps; 0 disables truncation. Default 500.
    pub max_steps: u32,
    /// Lower corner of the uniform reset box `[x, alpha1, alpha2, x_dot, alpha1_dot,
    /// alpha2_dot]` (m, rad, rad, m/s, rad/s, rad/s). Default -0.05 each.
    pub reset_low: [f64; 6],
    /// Upper corner of the reset box. Default +0.05 each.
    pub reset_high: [f64; 6],
    /// Commands are clipped to `[-voltage_limit, voltage_limit]`, V. Default 10.
    pub voltage_limit: f64,
    /// Actuation delay in whole samples, as [`crate::EnvConfig::action_delay`]. Default 0; at
    /// most [`MAX_ACTION_DELAY`].
    pub action_delay: u32,
    /// The three encoders. Default: perfect sensing.
    pub sensor: DipSensorConfig,
    /// Disturbances, as the single pendulum's: a pendulum tap (scheduled or random) moves the
    /// lower link's rate `alpha1_dot`. Default: none.
    pub disturbance: DisturbanceConfig,
    /// Parameter and play randomisation at every reset. Default: off.
    pub randomization: DipRandomization,
    /// The reward's weights, as the single pendulum's ([`RewardWeights`]); `alpha` weighs
    /// `(alpha1^2 + alpha2^2) / alpha_limit^2` and `alpha_dot` `alpha1_dot^2 + alpha2_dot^2`.
    /// Default: 1 per surviving step.
    pub reward: RewardWeights,
}

impl Default for DipEnvConfig {
    fn default() -> Self {
        Self {
            task: Task::Balance,
            params: DipParams::default(),
            integrator: Integrator::SemiImplicitEuler,
            dt: SamplePeriod::PAPER,
            x_limit: 0.4,
            alpha_limit: ALPHA_LIMIT_12_DEG,
            max_steps: 500,
            reset_low: [-0.05; 6],
            reset_high: [0.05; 6],
            voltage_limit: 10.0,
            action_delay: 0,
            sensor: DipSensorConfig::default(),
            disturbance: DisturbanceConfig::default(),
            randomization: DipRandomization::default(),
            reward: RewardWeights::default(),
        }
    }
}

impl DipEnvConfig {
    /// The swing-up of both links on the default plant: [`Task::SwingUp`], 15 s episodes
    /// ([`SWING_UP_STEPS`]), the reset box an offset of U(-0.05, 0.05) from hanging.
    pub fn swing_up() -> Self {
        Self { task: Task::SwingUp, max_steps: SWING_UP_STEPS, ..Self::default() }
    }

    /// Validate every field; the error names the first bad one.
    pub fn validate(&self) -> Result<()> {
        self.params.validate()?;
        check_limits(self.x_limit, self.alpha_limit, self.voltage_limit, self.action_delay)?;
        check_reset_box(&self.reset_low, &self.reset_high)?;
        let inside = |i: usize, lim: f64| abs(self.reset_low[i]) < lim && abs(self.reset_high[i]) < lim;
        if !inside(0, self.x_limit) {
            return Err(Error::config("reset_low/reset_high", "the reset range of x must lie inside x_limit"));
        }
        match self.task {
            Task::Balance if !(inside(1, self.alpha_limit) && inside(2, self.alpha_limit)) => {
                return Err(Error::config(
                    "reset_low/reset_high",
                    "the reset ranges of alpha1 and alpha2 must lie inside alpha_limit",
                ));
            }
            Task::SwingUp if !(inside(1, core::f64::consts::FRAC_PI_2) && inside(2, core::f64::consts::FRAC_PI_2)) => {
                return Err(Error::config(
                    "reset_low/reset_high",
                    "the swing-up reset ranges of alpha1 and alpha2 (offsets from hanging) must lie inside +-pi/2",
                ));
            }
            _ => {}
        }
        self.sensor.validate(self.dt.seconds())?;
        self.disturbance.validate(self.dt.seconds())?;
        self.randomization.validate()?;
        self.reward.validate()
    }

    /// Does the episode end at `s`: the cart beyond `x_limit`, either link beyond
    /// `alpha_limit` (the balance only: the swing-up's angles are free), or a non-finite state?
    #[inline]
    pub fn terminated(&self, s: &DipState) -> bool {
        let angles_ok = match self.task {
            Task::Balance => abs(s.alpha1) <= self.alpha_limit && abs(s.alpha2) <= self.alpha_limit,
            Task::SwingUp => s.alpha1.is_finite() && s.alpha2.is_finite(),
        };
        !(abs(s.x) <= self.x_limit
            && angles_ok
            && s.x_dot.is_finite()
            && s.alpha1_dot.is_finite()
            && s.alpha2_dot.is_finite())
    }

    /// The reward of a step ending in `s` with `volts` applied during it (`failed`: the step
    /// that terminated), the terms of [`RewardWeights`] over both links; the swing-up's alive
    /// term is `alive` times the mean of both links' `(1 + cos alpha_i) / 2` (1 with both
    /// upright, 1/2 with one, 0 hanging).
    #[inline]
    pub fn reward(&self, s: &DipState, volts: f64, failed: bool) -> f64 {
        let w = &self.reward;
        if failed {
            return w.failure;
        }
        let sq = |v: f64| v * v;
        let alive = match self.task {
            Task::Balance => w.alive,
            Task::SwingUp => w.alive * (0.25 * ((1.0 + sin_cos(s.alpha1).1) + (1.0 + sin_cos(s.alpha2).1))),
        };
        alive
            - w.x * sq(s.x / self.x_limit)
            - w.x_dot * sq(s.x_dot)
            - w.alpha * (sq(s.alpha1 / self.alpha_limit) + sq(s.alpha2 / self.alpha_limit))
            - w.alpha_dot * (sq(s.alpha1_dot) + sq(s.alpha2_dot))
            - w.volts * sq(volts / self.voltage_limit)
    }

    /// An initial state from the reset box (one uniform draw per component, in state order),
    /// around the task's starting point (the swing-up's: both links hanging, `pi` added to
    /// `alpha1` and `alpha2`).
    pub fn draw_initial(&self, rng: &mut SipRng) -> DipState {
        let mut s = DipState::from_array(core::array::from_fn(|i| {
            let u: f64 = rng.random();
            self.reset_low[i] + (self.reset_high[i] - self.reset_low[i]) * u
        }));
        if self.task == Task::SwingUp {
            s.alpha1 += core::f64::consts::PI;
            s.alpha2 += core::f64::consts::PI;
        }
        s
    }
}

/// The result of one [`DipEnv::step`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DipStep {
    /// What the controller observes (the true state without a sensor model).
    pub obs: DipState,
    /// The true state after the step.
    pub state: DipState,
    /// The step's reward ([`DipEnvConfig::reward`]).
    pub reward: f64,
    /// The cart left the track, a link passed `alpha_limit` (the balance), or the state became
    /// non-finite.
    pub terminated: bool,
    /// The step limit was reached without failure.
    pub truncated: bool,
    /// The command applied during the step, V (clipped; with a delay, the one of
    /// `action_delay` steps ago).
    pub voltage: f64,
}

/// The double inverted pendulum on the IP02 as a reinforcement-learning environment.
///
/// ## Description
/// Two links in series on the IP02's cart: the lower is the paper's long pendulum, the upper is
/// free at a joint at its end (`docs/double.md` derives the equations of motion). The motor
/// voltage moves the cart; the goal is to keep both links upright without leaving the track.
///
/// ## Action Space
/// The motor voltage, V: any finite value, clipped to `[-10, 10]` (`voltage_limit`). A
/// non-finite voltage is an error and changes nothing.
///
/// ## Observation Space
/// | index | observation | unit | min | max |
/// |---|---|---|---|---|
/// | 0 | cart position `x` | m | -0.4 | 0.4 |
/// | 1 | lower link's angle `alpha1` from upright | rad | -0.2094 | 0.2094 |
/// | 2 | upper link's angle `alpha2` from upright (absolute) | rad | -0.2094 | 0.2094 |
/// | 3 | `x_dot` | m/s | -inf | inf |
/// | 4 | `alpha1_dot` | rad/s | -inf | inf |
/// | 5 | `alpha2_dot` | rad/s | -inf | inf |
///
/// With a [`DipSensorConfig`] the observation is what the three encoders and the derivative
/// filter give; the true state is in [`DipStep::state`].
///
/// ## Rewards
/// The balance: +1 per step after which the cart and both links are within their limits, 0 for
/// the failing step (the single pendulum's survival reward; [`RewardWeights`] adds penalties).
/// The swing-up: `((1 + cos alpha1) / 2 + (1 + cos alpha2) / 2) / 2` per step on the track.
///
/// ## Starting State
/// All six states uniform in `[-0.05, 0.05]`, configurable within the limits; the swing-up's
/// box is an offset from both links hanging (`alpha1 = alpha2 = pi`).
///
/// ## Episode End
/// * Termination: `|x| > 0.4 m`, `|alpha1| > 12 deg` or `|alpha2| > 12 deg` (the balance; the
///   swing-up's angles are free), or a non-finite state.
/// * Truncation: 500 steps (10 s at 50 Hz; 0 disables); [`DipEnvConfig::swing_up`] 750 (15 s).
///
/// After either, [`DipEnv::step`] returns [`Error::EpisodeOver`] until [`DipEnv::reset`].
#[derive(Debug, Clone)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct DipEnv {
    cfg: DipEnvConfig,
    params: DipParams,
    coeffs: DipCoeffs,
    play: f64,
    observer: DipObserver,
    pending: [f64; MAX_ACTION_DELAY as usize],
    head: usize,
    rng: SipRng,
    state: DipState,
    obs: DipState,
    steps: u32,
    done: bool,
}

impl DipEnv {
    /// A validated environment, its generator seeded with `seed`, reset to a first initial state.
    pub fn new(cfg: DipEnvConfig, seed: u64) -> Result<Self> {
        cfg.validate()?;
        let mut env = Self {
            cfg,
            params: cfg.params,
            coeffs: cfg.params.coefficients(),
            play: cfg.disturbance.play,
            observer: DipObserver::default(),
            pending: [0.0; MAX_ACTION_DELAY as usize],
            head: 0,
            rng: SipRng::seed_from_u64(seed),
            state: DipState::default(),
            obs: DipState::default(),
            steps: 0,
            done: false,
        };
        env.reset(None);
        Ok(env)
    }

    /// Check an environment restored from outside (a pickle): the configuration, finite
    /// states, the coefficients the parameters', the delay line's position within the line.
    pub fn check_restored(&self) -> Result<()> {
        self.cfg.validate()?;
        if !(self.state.is_finite() && self.obs.is_finite() && self.pending.iter().all(|v| v.is_finite())) {
            return Err(Error::config("state", "must be finite"));
        }
        self.params.validate()?;
        if self.coeffs != self.params.coefficients() {
            return Err(Error::config("params", "the restored coefficients disagree with the parameters"));
        }
        if !(self.play.is_finite() && self.play >= 0.0) {
            return Err(Error::config("play", "the restored play is not finite and >= 0"));
        }
        if self.head >= (self.cfg.action_delay as usize).max(1) {
            return Err(Error::config("action_delay", "the restored delay line's position is past its length"));
        }
        Ok(())
    }

    /// Start a new episode and return the first observation; `Some(seed)` re-seeds first.
    /// Under randomisation the episode's parameters and play are drawn first, then the initial
    /// state.
    pub fn reset(&mut self, seed: Option<u64>) -> DipState {
        if let Some(seed) = seed {
            self.rng = SipRng::seed_from_u64(seed);
        }
        if !self.cfg.randomization.is_off() {
            let (params, play) =
                self.cfg.randomization.sample_episode(&self.cfg.params, self.cfg.disturbance.play, &mut self.rng);
            (self.params, self.coeffs, self.play) = (params, params.coefficients(), play);
        }
        let s = self.cfg.draw_initial(&mut self.rng);
        self.start(s)
    }

    /// Start a new episode at the true state `state` (finite); the parameters stay.
    pub fn reset_to(&mut self, state: DipState) -> Result<DipState> {
        if !state.is_finite() {
            return Err(Error::NonFiniteState);
        }
        Ok(self.start(state))
    }

    fn start(&mut self, s: DipState) -> DipState {
        self.pending = [0.0; MAX_ACTION_DELAY as usize];
        self.head = 0;
        let obs =
            if self.cfg.sensor.is_identity() { s } else { self.observer.reset(&self.cfg.sensor, &s, &mut self.rng) };
        (self.state, self.obs, self.steps, self.done) = (s, obs, 0, false);
        obs
    }

    /// Apply `volts` (clipped) for one step. Errors: [`Error::NonFiniteVoltage`],
    /// [`Error::EpisodeOver`]; either changes nothing.
    pub fn step(&mut self, volts: f64) -> Result<DipStep> {
        if !volts.is_finite() {
            return Err(Error::NonFiniteVoltage);
        }
        if self.done {
            return Err(Error::EpisodeOver);
        }
        let cfg = &self.cfg;
        let commanded = clamp_sym(volts, cfg.voltage_limit);
        let line = DelayLine { pending: &mut self.pending, head: &mut self.head };
        let dt = cfg.dt.seconds();
        let mut s = self.state;
        let d = drive(
            &cfg.disturbance,
            dt,
            cfg.action_delay,
            line,
            self.play,
            self.steps,
            commanded,
            &mut s.alpha1_dot,
            &mut self.rng,
        );
        s = dip_step(&self.coeffs, cfg.integrator, d.h, s, d.motor, d.force);
        self.steps += 1;
        let terminated = cfg.terminated(&s);
        let truncated = !terminated && cfg.max_steps != 0 && self.steps >= cfg.max_steps;
        let obs = if cfg.sensor.is_identity() { s } else { self.observer.observe(&cfg.sensor, dt, &s, &mut self.rng) };
        let reward = cfg.reward(&s, d.applied, terminated);
        (self.state, self.obs, self.done) = (s, obs, terminated || truncated);
        Ok(DipStep { obs, state: s, reward, terminated, truncated, voltage: d.applied })
    }

    /// The true state.
    pub fn state(&self) -> DipState {
        self.state
    }

    /// The latest observation.
    pub fn observation(&self) -> DipState {
        self.obs
    }

    /// Steps taken in the current episode.
    pub fn steps(&self) -> u32 {
        self.steps
    }

    /// True after termination or truncation (until the next reset).
    pub fn is_done(&self) -> bool {
        self.done
    }

    /// The configuration.
    pub fn config(&self) -> &DipEnvConfig {
        &self.cfg
    }

    /// The parameters of the current episode (drawn at reset under randomisation).
    pub fn params(&self) -> &DipParams {
        &self.params
    }

    /// The motor play of the current episode, V.
    pub fn play(&self) -> f64 {
        self.play
    }
}

/// N independent [`DipEnv`]s with one configuration, stepped by one call, with the seeding and
/// the autoreset modes of [`crate::BatchEnv`]: environment `i` is seeded `seed + i` (wrapping);
/// in [`Autoreset::SameStep`] (the default) an environment that ends in a step keeps its final
/// observation and state ([`DipBatchEnv::final_observations`], [`DipBatchEnv::final_states`])
/// and is reset at once from its own generator; in [`Autoreset::NextStep`] the next step resets
/// it instead of stepping it; in [`Autoreset::Disabled`] it waits for
/// [`DipBatchEnv::reset_lanes`]. Every environment gives the bits of a [`DipEnv`] with the same
/// seed reset with `reset(None)` after each episode (tested). Observations are row-major,
/// `N x 6`; nothing is allocated per step.
#[cfg(feature = "alloc")]
#[derive(Debug, Clone)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct DipBatchEnv {
    envs: alloc::vec::Vec<DipEnv>,
    obs: alloc::vec::Vec<f64>,
    rewards: alloc::vec::Vec<f64>,
    terminated: alloc::vec::Vec<bool>,
    truncated: alloc::vec::Vec<bool>,
    voltages: alloc::vec::Vec<f64>,
    final_obs: alloc::vec::Vec<f64>,
    final_state: alloc::vec::Vec<f64>,
    autoreset: Autoreset,
    ended: alloc::vec::Vec<bool>,
}

#[cfg(feature = "alloc")]
impl DipBatchEnv {
    /// `n >= 1` environments seeded `seed + i`, each reset once.
    pub fn new(cfg: DipEnvConfig, n: usize, seed: u64) -> Result<Self> {
        use alloc::vec;
        if n == 0 {
            return Err(Error::config("num_envs", "must be >= 1"));
        }
        let envs =
            (0..n).map(|i| DipEnv::new(cfg, seed.wrapping_add(i as u64))).collect::<Result<alloc::vec::Vec<_>>>()?;
        let obs = envs.iter().flat_map(|e| e.observation().to_array()).collect();
        Ok(Self {
            envs,
            obs,
            rewards: vec![0.0; n],
            terminated: vec![false; n],
            truncated: vec![false; n],
            voltages: vec![0.0; n],
            final_obs: vec![0.0; 6 * n],
            final_state: vec![0.0; 6 * n],
            autoreset: Autoreset::SameStep,
            ended: vec![false; n],
        })
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.envs.len()
    }

    /// Reset environment `i` (reseeded `seed + i` first when `seed` is given).
    fn reset_one(&mut self, i: usize, seed: Option<u64>) {
        let first = self.envs[i].reset(seed.map(|s| s.wrapping_add(i as u64)));
        self.obs[6 * i..6 * i + 6].copy_from_slice(&first.to_array());
        self.clear(i);
    }

    /// Start environment `i`'s episode at the true state `s` instead of its drawn one (after a
    /// reset: the episode's parameters stay), as [`DipEnv::reset_to`] does. Errors:
    /// [`Error::LengthMismatch`] for `i >= len()`, [`Error::NonFiniteState`]; nothing changes.
    pub fn reset_lane_to(&mut self, i: usize, s: DipState) -> Result<()> {
        let env = self.envs.get_mut(i).ok_or(Error::LengthMismatch)?;
        let obs = env.reset_to(s)?;
        self.obs[6 * i..6 * i + 6].copy_from_slice(&obs.to_array());
        self.clear(i);
        Ok(())
    }

    /// Check a batch restored from a serialised form (as [`DipEnv::check_restored`] checks an
    /// environment): every environment, one configuration, buffers of the batch's length.
    pub fn check_restored(&self) -> Result<()> {
        let n = self.envs.len();
        if n == 0 {
            return Err(Error::config("num_envs", "must be >= 1"));
        }
        for env in &self.envs {
            env.check_restored()?;
            if env.config() != self.envs[0].config() {
                return Err(Error::config("envs", "the restored environments disagree on their configuration"));
            }
        }
        let rows = [self.obs.len(), self.final_obs.len(), self.final_state.len()];
        let lanes =
            [self.rewards.len(), self.terminated.len(), self.truncated.len(), self.voltages.len(), self.ended.len()];
        if rows.iter().any(|&r| r != 6 * n) || lanes.iter().any(|&l| l != n) {
            return Err(Error::LengthMismatch);
        }
        if !(crate::math::all_finite(&self.obs) && crate::math::all_finite(&self.voltages)) {
            return Err(Error::config("obs", "must be finite"));
        }
        Ok(())
    }

    /// The configuration.
    pub fn config(&self) -> &DipEnvConfig {
        self.envs[0].config()
    }

    /// Always false (a batch has at least one environment).
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Step every environment with its voltage. Errors: [`Error::LengthMismatch`] for a
    /// wrong length, [`Error::NonFiniteVoltage`] for any non-finite entry; nothing changes.
    pub fn step(&mut self, volts: &[f64]) -> Result<()> {
        if volts.len() != self.len() {
            return Err(Error::LengthMismatch);
        }
        if !crate::math::all_finite(volts) {
            return Err(Error::NonFiniteVoltage);
        }
        if self.autoreset == Autoreset::Disabled && self.ended.iter().any(|e| *e) {
            return Err(Error::EpisodeOver);
        }
        for (i, &v) in volts.iter().enumerate() {
            if self.ended[i] {
                // NextStep: the step after the end resets the environment instead of stepping it.
                self.reset_one(i, None);
                continue;
            }
            let env = &mut self.envs[i];
            // An environment here never waits done: SameStep resets it in the step that ends it,
            // NextStep and Disabled mark it ended.
            let Ok(st) = env.step(v) else { continue };
            self.rewards[i] = st.reward;
            self.terminated[i] = st.terminated;
            self.truncated[i] = st.truncated;
            self.voltages[i] = st.voltage;
            let row = 6 * i..6 * i + 6;
            let done = st.terminated || st.truncated;
            if done && self.autoreset == Autoreset::SameStep {
                self.final_obs[row.clone()].copy_from_slice(&st.obs.to_array());
                self.final_state[row.clone()].copy_from_slice(&st.state.to_array());
                let first = env.reset(None);
                self.obs[row].copy_from_slice(&first.to_array());
            } else {
                self.obs[row].copy_from_slice(&st.obs.to_array());
                self.ended[i] = done;
            }
        }
        Ok(())
    }

    /// The true state of environment `i` (`None` past the end).
    pub fn state(&self, i: usize) -> Option<DipState> {
        self.envs.get(i).map(DipEnv::state)
    }

    /// Environment `i` itself, to read (`None` past the end): its parameters, configuration
    /// and step count, as a renderer needs them.
    pub fn env(&self, i: usize) -> Option<&DipEnv> {
        self.envs.get(i)
    }
}

#[cfg(feature = "alloc")]
crate::batch::lane_outputs!(DipBatchEnv, 6, "[x, alpha1, alpha2, x_dot, alpha1_dot, alpha2_dot]");

#[cfg(test)]
mod tests {
    use super::*;
    use crate::disturbance::{RandomTaps, Tap};

    fn bits(s: DipState) -> [u64; 6] {
        s.to_array().map(f64::to_bits)
    }

    /// The rig's imperfections all at once: three quantised, noisy encoders, the derivative
    /// filter, a sample of delay, play, voltage noise, random taps and a jittered period.
    fn rig() -> DipEnvConfig {
        DipEnvConfig {
            sensor: DipSensorConfig::realistic([1e-4, 1e-3, 1e-3]),
            action_delay: 1,
            disturbance: DisturbanceConfig {
                play: 0.2,
                voltage_noise_std: 0.1,
                random_taps: Some(RandomTaps { rate_hz: 0.5, max_delta_alpha_dot: 0.3 }),
                period_jitter: 0.05,
                ..DisturbanceConfig::default()
            },
            randomization: DipRandomization {
                ip02: Randomization { play_volts: (0.0, 0.5), ..Randomization::uncertain(0.2) },
                ..DipRandomization::uncertain(0.2)
            },
            max_steps: 60,
            ..DipEnvConfig::default()
        }
    }

    #[test]
    fn the_swing_up_starts_both_links_hanging_frees_the_angles_and_pays_for_height() {
        use core::f64::consts::PI;
        let cfg = DipEnvConfig::swing_up();
        assert_eq!((cfg.task, cfg.max_steps), (Task::SwingUp, SWING_UP_STEPS));
        let mut env = DipEnv::new(cfg, 5).unwrap();
        for seed in 0..50 {
            let s = env.reset(Some(seed));
            for (a, i) in [(s.alpha1, 1), (s.alpha2, 2)] {
                assert!((a - PI).abs() <= 0.05 && a >= cfg.reset_low[i] + PI, "{s:?}");
            }
            // The same draw as the balance's box, shifted by pi on both links.
            let b = DipEnv::new(DipEnvConfig::default(), 5).unwrap().reset(Some(seed));
            assert_eq!((s.x, s.x_dot, s.alpha1_dot, s.alpha2_dot), (b.x, b.x_dot, b.alpha1_dot, b.alpha2_dot));
            assert_eq!(s.alpha1, b.alpha1 + PI);
        }
        // Far past the balance's limit, any turn of either link: on the track, it goes on; off
        // the track it ends.
        let turned = DipState { alpha1: 3.0 * PI, alpha2: -7.5, ..DipState::default() };
        assert!(!cfg.terminated(&turned) && DipEnvConfig::default().terminated(&turned));
        assert!(cfg.terminated(&DipState { x: 0.41, ..turned }));
        assert!(cfg.terminated(&DipState { alpha2: f64::NAN, ..turned }));
        // The alive term: 1 with both up (any turn), 1/2 with one up, 0 hanging; the failing
        // step earns `failure`.
        let r = |a1: f64, a2: f64| cfg.reward(&DipState { alpha1: a1, alpha2: a2, ..DipState::default() }, 0.0, false);
        assert_eq!(r(0.0, 0.0), 1.0);
        assert!((r(2.0 * PI, -2.0 * PI) - 1.0).abs() < 1e-15);
        assert!((r(0.0, PI) - 0.5).abs() < 1e-15 && (r(PI, 0.0) - 0.5).abs() < 1e-15);
        assert!(r(PI, PI).abs() < 1e-15);
        assert!((r(0.5, 1.0) - 0.25 * (2.0 + 0.5f64.cos() + 1.0f64.cos())).abs() < 1e-15);
        assert_eq!(cfg.reward(&turned, 0.0, true), cfg.reward.failure);
        // A hanging pendulum left alone stays down for the episode, and is truncated at 15 s.
        env.reset_to(DipState { alpha1: PI, alpha2: PI, ..DipState::default() }).unwrap();
        let mut last = None;
        while !env.is_done() {
            last = Some(env.step(0.0).unwrap());
        }
        let last = last.unwrap();
        assert!(last.truncated && !last.terminated && env.steps() == SWING_UP_STEPS);
        assert!(last.reward.abs() < 1e-12 && (last.state.alpha1 - PI).abs() < 1e-9);
        // The swing-up's box is an offset from hanging, within +-pi/2.
        let wide = DipEnvConfig { reset_high: [0.05, 0.05, 1.6, 0.05, 0.05, 0.05], ..cfg };
        assert!(matches!(wide.validate(), Err(Error::InvalidConfig { field: "reset_low/reset_high", .. })));
        assert!(DipEnvConfig { reset_high: [0.05, 0.05, 1.5, 0.05, 0.05, 0.05], ..cfg }.validate().is_ok());
    }

    #[test]
    fn a_nominal_step_is_the_plants_step_of_the_clipped_command() {
        let cfg = DipEnvConfig::default();
        let c = cfg.params.coefficients();
        let mut env = DipEnv::new(cfg, 3).unwrap();
        let mut k = 0;
        while !env.is_done() {
            let s = env.state();
            let volts = [25.0, -3.0, 0.5][k % 3];
            let st = env.step(volts).unwrap();
            let want = dip_step(&c, Integrator::SemiImplicitEuler, 0.02, s, clamp_sym(volts, 10.0), 0.0);
            assert_eq!(bits(st.state), bits(want));
            assert_eq!(bits(st.obs), bits(want), "perfect sensing observes the true state");
            assert_eq!(st.voltage, clamp_sym(volts, 10.0));
            assert_eq!(st.terminated, cfg.terminated(&want));
            assert_eq!(st.reward, if st.terminated { 0.0 } else { 1.0 });
            k += 1;
        }
        // +10 V on a pendulum that starts near upright throws it over within a second.
        assert!(env.steps() < 50, "{}", env.steps());
        assert_eq!(env.step(0.0), Err(Error::EpisodeOver));
        // Held upright (reset to upright at rest, no command), it stays: truncation at 500.
        env.reset_to(DipState::default()).unwrap();
        let mut last = None;
        while !env.is_done() {
            last = Some(env.step(0.0).unwrap());
        }
        let last = last.unwrap();
        assert!(last.truncated && !last.terminated && env.steps() == 500);
    }

    #[test]
    fn either_link_past_its_limit_or_the_cart_off_the_track_ends_the_episode() {
        let cfg = DipEnvConfig::default();
        let lim = cfg.alpha_limit;
        let at = |a: [f64; 6]| cfg.terminated(&DipState::from_array(a));
        assert!(!at([0.39, lim, -lim, 5.0, 5.0, 5.0]));
        assert!(at([0.41, 0.0, 0.0, 0.0, 0.0, 0.0]));
        assert!(at([0.0, 1.01 * lim, 0.0, 0.0, 0.0, 0.0]));
        assert!(at([0.0, 0.0, -1.01 * lim, 0.0, 0.0, 0.0]));
        assert!(at([0.0, 0.0, 0.0, 0.0, 0.0, f64::NAN]));
        assert!(at([f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0]));
    }

    #[test]
    fn the_three_encoders_read_whole_counts_and_the_upper_link_through_the_joint() {
        let cfg = DipSensorConfig { quantize: true, ..DipSensorConfig::default() };
        let mut rng = SipRng::seed_from_u64(1);
        let (cx, ca) = (CART_M_PER_COUNT, PENDULUM_RAD_PER_COUNT);
        let whole = |v: f64, res: f64| ((v / res) - libm::round(v / res)).abs() < 1e-6;
        for _ in 0..1000 {
            let s = DipState::from_array(core::array::from_fn(|_| 0.3 * (2.0 * rng.random::<f64>() - 1.0)));
            let o = DipObserver::default().reset(&cfg, &s, &mut rng);
            assert!(whole(o.x, cx) && whole(o.alpha1, ca), "{o:?}");
            // The joint's encoder reads the relative angle: the upper link's reading is the
            // pivot's plus a whole number of the joint's counts, not a count of its own.
            assert!(whole(o.alpha2 - o.alpha1, ca), "{o:?}");
            assert!((o.x - s.x).abs() <= 0.5 * cx + 1e-15);
            assert!((o.alpha1 - s.alpha1).abs() <= 0.5 * ca + 1e-15);
            assert!((o.alpha2 - s.alpha2).abs() <= ca + 1e-15, "two half counts at most");
            // Perfect rates without a filter.
            assert_eq!((o.x_dot, o.alpha1_dot, o.alpha2_dot), (s.x_dot, s.alpha1_dot, s.alpha2_dot));
        }
    }

    #[test]
    fn the_derivative_filter_follows_a_ramp_of_every_coordinate() {
        // Positions moving at constant rates: the Tustin filter of each observed position
        // converges to its rate (unit gain on a ramp), from rest at reset.
        let cfg = DipSensorConfig { velocity: VelocityEstimate::Filtered { cutoff_rad_s: 50.0 }, ..Default::default() };
        let rates = [0.2, -0.7, 1.3];
        let mut rng = SipRng::seed_from_u64(0);
        let mut obs = DipObserver::default();
        let at = |k: f64| DipState::join(core::array::from_fn(|i| rates[i] * 0.02 * k), rates);
        let first = obs.reset(&cfg, &at(0.0), &mut rng);
        assert_eq!([first.x_dot, first.alpha1_dot, first.alpha2_dot], [0.0; 3]);
        let mut o = first;
        for k in 1..60 {
            o = obs.observe(&cfg, 0.02, &at(k as f64), &mut rng);
        }
        for (got, want) in [o.x_dot, o.alpha1_dot, o.alpha2_dot].into_iter().zip(rates) {
            assert!((got - want).abs() < 1e-9 * want.abs(), "{got} against {want}");
        }
    }

    #[test]
    fn randomisation_draws_each_episodes_plant_within_its_ranges_from_the_seed() {
        let cfg = DipEnvConfig { randomization: DipRandomization::uncertain(0.3), ..DipEnvConfig::default() };
        let nominal = cfg.params;
        let mut env = DipEnv::new(cfg, 9).unwrap();
        let mut seen = alloc::vec::Vec::new();
        for _ in 0..50 {
            env.reset(None);
            let p = *env.params();
            assert_eq!(p.validate(), Ok(()));
            for (got, want) in [
                (p.upper.m2, nominal.upper.m2),
                (p.upper.l2, nominal.upper.l2),
                (p.upper.joint_mass, nominal.upper.joint_mass),
                (p.upper.b2, nominal.upper.b2),
            ]
            .into_iter()
            .chain([(p.ip02.lp, nominal.ip02.lp), (p.ip02.m, nominal.ip02.m)])
            {
                assert!(got >= 0.7 * want - 1e-15 && got <= 1.3 * want + 1e-15, "{got} against {want}");
            }
            // Known exactly: gravity, the gearbox, the pinion; the motor's constants move as one.
            assert_eq!(
                (p.ip02.g, p.ip02.kg, p.ip02.r, p.upper.joint_at),
                (nominal.ip02.g, nominal.ip02.kg, nominal.ip02.r, nominal.upper.joint_at)
            );
            assert_eq!(p.ip02.km / nominal.ip02.km, p.ip02.kt / nominal.ip02.kt);
            // The step runs the episode's plant.
            let s = env.state();
            let want = dip_step(&p.coefficients(), Integrator::SemiImplicitEuler, 0.02, s, 1.0, 0.0);
            assert_eq!(bits(env.step(1.0).unwrap().state), bits(want));
            seen.push(p.upper.m2);
        }
        seen.dedup();
        assert_eq!(seen.len(), 50, "every episode draws its own plant");
        let again = DipEnv::new(cfg, 9).unwrap();
        let first = DipEnv::new(cfg, 9).unwrap();
        assert_eq!(again.params(), first.params());
        // The episode's drawn play is the one the motor sees: 3 V of play swallows a 2 V command.
        let play = DipRandomization {
            ip02: Randomization { play_volts: (3.0, 3.0), ..Default::default() },
            ..Default::default()
        };
        let mut env = DipEnv::new(DipEnvConfig { randomization: play, ..DipEnvConfig::default() }, 1).unwrap();
        assert_eq!(env.play(), 3.0);
        let s = env.state();
        let want = dip_step(&nominal.coefficients(), Integrator::SemiImplicitEuler, 0.02, s, 0.0, 0.0);
        assert_eq!(bits(env.step(2.0).unwrap().state), bits(want));
        let bad = DipRandomization { links: [(1.0, 1.0), (0.0, 1.0), (1.0, 1.0), (1.0, 1.0)], ..Default::default() };
        assert_eq!(
            DipEnv::new(DipEnvConfig { randomization: bad, ..DipEnvConfig::default() }, 0).err(),
            Some(Error::config("randomization.links", "each range must be finite with 0 < lo <= hi"))
        );
    }

    #[test]
    fn the_actuator_delays_and_a_tap_moves_the_lower_link() {
        let cfg = DipEnvConfig { action_delay: 2, ..DipEnvConfig::default() };
        let mut env = DipEnv::new(cfg, 0).unwrap();
        let applied: [f64; 4] = core::array::from_fn(|k| env.step([1.0, 2.0, 3.0, 4.0][k]).unwrap().voltage);
        assert_eq!(applied, [0.0, 0.0, 1.0, 2.0]);

        let tap = Tap::Pendulum { time: 0.0, delta_alpha_dot: 0.8 };
        let cfg = DipEnvConfig {
            disturbance: DisturbanceConfig { tap: Some(tap), ..Default::default() },
            ..Default::default()
        };
        let c = cfg.params.coefficients();
        let mut env = DipEnv::new(cfg, 0).unwrap();
        let mut s = env.state();
        s.alpha1_dot += 0.8;
        let want = dip_step(&c, Integrator::SemiImplicitEuler, 0.02, s, 0.0, 0.0);
        assert_eq!(bits(env.step(0.0).unwrap().state), bits(want));
    }

    #[cfg(feature = "alloc")]
    #[test]
    fn the_batch_is_its_environments_bit_for_bit_under_the_rigs_imperfections() {
        for cfg in [
            DipEnvConfig { max_steps: 40, ..DipEnvConfig::default() },
            rig(),
            DipEnvConfig { task: Task::SwingUp, ..rig() },
        ] {
            let n = 5;
            let mut batch = DipBatchEnv::new(cfg, n, 10).unwrap();
            let mut envs: alloc::vec::Vec<_> = (0..n).map(|i| DipEnv::new(cfg, 10 + i as u64).unwrap()).collect();
            let mut ended = 0;
            for k in 0..300 {
                let volts: alloc::vec::Vec<f64> = (0..n).map(|i| 4.0 * libm::sin(0.1 * (k + 7 * i) as f64)).collect();
                batch.step(&volts).unwrap();
                for (i, env) in envs.iter_mut().enumerate() {
                    let st = env.step(volts[i]).unwrap();
                    let row = 6 * i..6 * i + 6;
                    assert_eq!(batch.rewards()[i].to_bits(), st.reward.to_bits());
                    assert_eq!((batch.terminated()[i], batch.truncated()[i]), (st.terminated, st.truncated));
                    assert_eq!(batch.voltages()[i].to_bits(), st.voltage.to_bits());
                    let obs = if st.terminated || st.truncated {
                        ended += 1;
                        assert_eq!(batch.final_observations()[row.clone()], st.obs.to_array());
                        assert_eq!(batch.final_states()[row.clone()], st.state.to_array());
                        env.reset(None)
                    } else {
                        st.obs
                    };
                    let got: alloc::vec::Vec<u64> = batch.observations()[row].iter().map(|v| v.to_bits()).collect();
                    assert_eq!(got, bits(obs));
                    assert_eq!(batch.state(i).map(bits), Some(bits(env.state())));
                }
            }
            assert!(ended > 2 * n, "episodes ended and were reset: {ended}");
            // A seeded reset is environment i's fresh one, seeded seed + i.
            batch.reset(Some(77));
            for i in 0..n {
                let fresh = DipEnv::new(cfg, 77 + i as u64).unwrap();
                assert_eq!(batch.observations()[6 * i..6 * i + 6], fresh.observation().to_array());
                assert_eq!(batch.state(i).map(bits), Some(bits(fresh.state())));
            }
        }
    }

    #[cfg(feature = "alloc")]
    #[test]
    fn next_step_resets_instead_of_stepping_and_disabled_waits_for_reset_lanes() {
        let cfg = DipEnvConfig { max_steps: 30, ..rig() };
        let n = 3;
        let mut batch = DipBatchEnv::new(cfg, n, 4).unwrap();
        batch.set_autoreset_mode(Autoreset::NextStep);
        let mut envs: alloc::vec::Vec<_> = (0..n).map(|i| DipEnv::new(cfg, 4 + i as u64).unwrap()).collect();
        let mut waiting = [false; 3];
        let mut resets = 0;
        for k in 0..200 {
            let volts: alloc::vec::Vec<f64> = (0..n).map(|i| 3.0 * libm::sin(0.2 * (k + 5 * i) as f64)).collect();
            batch.step(&volts).unwrap();
            for (i, env) in envs.iter_mut().enumerate() {
                let row = 6 * i..6 * i + 6;
                let obs = if waiting[i] {
                    // The step after the end: the reset's first observation, reward 0, no flags.
                    waiting[i] = false;
                    resets += 1;
                    assert_eq!((batch.rewards()[i], batch.terminated()[i], batch.truncated()[i]), (0.0, false, false));
                    env.reset(None)
                } else {
                    let st = env.step(volts[i]).unwrap();
                    assert_eq!(batch.rewards()[i].to_bits(), st.reward.to_bits());
                    assert_eq!((batch.terminated()[i], batch.truncated()[i]), (st.terminated, st.truncated));
                    waiting[i] = st.terminated || st.truncated;
                    st.obs
                };
                assert_eq!(batch.ended()[i], waiting[i]);
                let got: alloc::vec::Vec<u64> = batch.observations()[row].iter().map(|v| v.to_bits()).collect();
                assert_eq!(got, bits(obs));
            }
        }
        assert!(resets > n, "episodes ended and were reset: {resets}");

        let mut batch = DipBatchEnv::new(cfg, 2, 0).unwrap();
        batch.set_autoreset_mode(Autoreset::Disabled);
        while !batch.ended()[0] {
            batch.step(&[10.0, 0.0]).unwrap();
        }
        let obs = batch.observations().to_vec();
        assert_eq!(batch.step(&[0.0, 0.0]), Err(Error::EpisodeOver));
        assert_eq!(batch.observations(), &obs[..], "a refused step changes nothing");
        batch.reset_lanes(&[true, false], Some(9)).unwrap();
        assert_eq!(batch.observations()[..6], DipEnv::new(cfg, 9).unwrap().observation().to_array());
        assert_eq!(batch.observations()[6..], obs[6..], "the other lane keeps its episode");
        assert!(batch.step(&[0.0, 0.0]).is_ok());
        assert_eq!(batch.reset_lanes(&[true], None), Err(Error::LengthMismatch));
        let s = DipState { alpha1: 0.02, ..DipState::default() };
        batch.reset_lane_to(1, s).unwrap();
        assert_eq!(batch.state(1).map(bits), Some(bits(s)));
        assert_eq!(batch.reset_lane_to(2, s), Err(Error::LengthMismatch));
        assert!(batch.check_restored().is_ok());
    }

    #[cfg(feature = "alloc")]
    #[test]
    fn bad_input_is_refused_by_name_and_changes_nothing() {
        let bad = |cfg: DipEnvConfig| DipEnv::new(cfg, 0).err();
        let d = DipEnvConfig::default();
        let field = |e: Option<Error>| match e {
            Some(Error::InvalidConfig { field, .. }) | Some(Error::InvalidParameter { field }) => field,
            other => panic!("{other:?}"),
        };
        assert_eq!(field(bad(DipEnvConfig { alpha_limit: f64::NAN, ..d })), "alpha_limit");
        assert_eq!(
            field(bad(DipEnvConfig { reset_high: [0.05, 0.05, 0.3, 0.0, 0.0, 0.0], ..d })),
            "reset_low/reset_high"
        );
        assert_eq!(field(bad(DipEnvConfig { action_delay: 9, ..d })), "action_delay");
        let coarse = DipSensorConfig { joint_rad_per_count: 0.0, ..DipSensorConfig::default() };
        assert_eq!(field(bad(DipEnvConfig { sensor: coarse, ..d })), "sensor.joint_rad_per_count");
        let fast =
            DipSensorConfig { velocity: VelocityEstimate::Filtered { cutoff_rad_s: 200.0 }, ..Default::default() };
        assert_eq!(field(bad(DipEnvConfig { sensor: fast, ..d })), "sensor.velocity.cutoff_rad_s");
        let dry =
            DipParams { ip02: crate::Params { fc: 0.3, fs: 0.2, ..crate::Params::default() }, ..DipParams::default() };
        assert_eq!(field(bad(DipEnvConfig { params: dry, ..d })), "fs");
        assert_eq!(
            field(bad(DipEnvConfig {
                params: DipParams {
                    upper: crate::dip::UpperLink { m2: -1.0, ..Default::default() },
                    ..DipParams::default()
                },
                ..d
            })),
            "m2"
        );

        let mut env = DipEnv::new(rig(), 4).unwrap();
        let before = (bits(env.state()), bits(env.observation()), env.steps());
        assert_eq!(env.step(f64::NAN), Err(Error::NonFiniteVoltage));
        assert_eq!(env.reset_to(DipState { alpha2: f64::INFINITY, ..DipState::default() }), Err(Error::NonFiniteState));
        assert_eq!((bits(env.state()), bits(env.observation()), env.steps()), before);

        assert!(DipBatchEnv::new(d, 0, 0).is_err());
        let mut batch = DipBatchEnv::new(rig(), 3, 0).unwrap();
        let obs = batch.observations().to_vec();
        assert_eq!(batch.step(&[0.0, 0.0]), Err(Error::LengthMismatch));
        assert_eq!(batch.step(&[0.0, f64::NAN, 0.0]), Err(Error::NonFiniteVoltage));
        assert_eq!(batch.observations(), &obs[..]);
    }
}
