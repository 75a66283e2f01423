//! Disturbance models: taps (scheduled or random), motor play, voltage noise and the
//! per-episode randomisation of the plant (domain randomisation). All are off by default; the
//! random ones draw from the environment's seeded generator.

use crate::params::{N_PARAMS, PARAM_NAMES, Params};
use crate::{Error, Result};

/// A tap: a short disturbance at a chosen time after reset.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "kebab-case", tag = "kind"))]
pub enum Tap {
    /// An impulse on the pendulum: its angular velocity jumps by `delta_alpha_dot` (rad/s) at the
    /// start of the step that begins at `time` (s, rounded to the nearest step). The paper's
    /// "gentle tap" is of the order of 0.5-1 rad/s.
    Pendulum {
        /// Time after reset, s.
        time: f64,
        /// Jump of the pendulum angular velocity, rad/s (positive is counter-clockwise).
        delta_alpha_dot: f64,
    },
    /// A horizontal force pulse on the cart: `force` (N) during every step whose start lies in
    /// `[time, time + duration)`.
    Cart {
        /// Start time after reset, s.
        time: f64,
        /// Force, N (positive to the right).
        force: f64,
        /// Duration, s.
        duration: f64,
    },
}

impl Tap {
    /// The pendulum impulse (rad/s) applied at the start of step `k` (0-based) of length `h`.
    pub fn impulse_at(&self, k: u32, h: f64) -> f64 {
        match *self {
            Tap::Pendulum { time, delta_alpha_dot } if libm::round(time / h) as i64 == k as i64 => delta_alpha_dot,
            _ => 0.0,
        }
    }

    /// The cart force (N) during step `k` (0-based) of length `h`.
    pub fn force_at(&self, k: u32, h: f64) -> f64 {
        match *self {
            Tap::Cart { time, force, duration } => {
                let t = k as f64 * h;
                // A small tolerance keeps a pulse of duration n*h exactly n steps long.
                let tol = 1e-9 * h;
                if t + tol >= time && t + tol < time + duration { force } else { 0.0 }
            }
            _ => 0.0,
        }
    }
}

/// Taps at random times: in each step, with probability `rate_hz * dt`, the pendulum's angular
/// velocity jumps by a value uniform in `[-max_delta_alpha_dot, max_delta_alpha_dot]` (a
/// Poisson process of gentle taps, as a person touching the rig would give).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct RandomTaps {
    /// Mean number of taps per second, 1/s (e.g. 0.25: one every 4 s on average).
    pub rate_hz: f64,
    /// Largest jump of `alpha_dot`, rad/s (the paper's "gentle tap" is of the order of 0.5).
    pub max_delta_alpha_dot: f64,
}

impl RandomTaps {
    /// The jump of `alpha_dot` in one step of `dt` seconds (0 without a tap). Draws one uniform
    /// number per step, and one more when a tap happens.
    #[inline]
    pub fn draw<R: rand::Rng>(&self, dt: f64, rng: &mut R) -> f64 {
        let u: f64 = rng.random();
        if u < self.rate_hz * dt {
            let v: f64 = rng.random();
            self.max_delta_alpha_dot * (2.0 * v - 1.0)
        } else {
            0.0
        }
    }
}

/// Disturbances applied to the plant. `Default` is none.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct DisturbanceConfig {
    /// An optional tap at a set time. Default none.
    pub tap: Option<Tap>,
    /// Taps at random times. Default none.
    pub random_taps: Option<RandomTaps>,
    /// Motor play, modelled as a dead-band of half-width `play` volts on the voltage-to-force
    /// path: the motor sees `sign(V) max(|V| - play, 0)`. Default 0 (off).
    pub play: f64,
    /// Standard deviation of Gaussian noise added to the motor voltage after the dead-band, V.
    /// Default 0 (off).
    pub voltage_noise_std: f64,
    /// A jittered sample period: each step lasts `dt (1 + j u)` with `u` uniform in [-1, 1]
    /// (drawn per step), while the controller and its filter assume `dt` (a loop that is not
    /// real-time, or a device clock that wanders). A fraction in [0, 0.5]; default 0 (off).
    pub period_jitter: f64,
}

impl DisturbanceConfig {
    /// True when no disturbance is active.
    pub fn is_none(&self) -> bool {
        self.tap.is_none()
            && self.random_taps.is_none()
            && self.play == 0.0
            && self.voltage_noise_std == 0.0
            && self.period_jitter == 0.0
    }

    pub(crate) fn validate(&self, dt: f64) -> Result<()> {
        if !(self.play.is_finite() && self.play >= 0.0) {
            return Err(Error::config("disturbance.play", "must be finite and >= 0 V"));
        }
        if !(self.voltage_noise_std.is_finite() && self.voltage_noise_std >= 0.0) {
            return Err(Error::config("disturbance.voltage_noise_std", "must be finite and >= 0 V"));
        }
        if !(self.period_jitter.is_finite() && (0.0..=0.5).contains(&self.period_jitter)) {
            return Err(Error::config("disturbance.period_jitter", "must be in [0, 0.5] (a fraction of the period)"));
        }
        let tap_ok = match self.tap {
            Some(Tap::Pendulum { time, delta_alpha_dot }) => {
                time.is_finite() && time >= 0.0 && delta_alpha_dot.is_finite()
            }
            Some(Tap::Cart { time, force, duration }) => {
                time.is_finite() && time >= 0.0 && force.is_finite() && duration.is_finite() && duration > 0.0
            }
            None => true,
        };
        if !tap_ok {
            return Err(Error::config(
                "disturbance.tap",
                "time must be finite and >= 0, magnitudes finite, a duration > 0",
            ));
        }
        if let Some(t) = self.random_taps {
            if !(t.rate_hz.is_finite() && t.rate_hz >= 0.0 && t.rate_hz * dt <= 1.0) {
                return Err(Error::config("disturbance.random_taps.rate_hz", "must be in [0, 1/dt] per second"));
            }
            let m = t.max_delta_alpha_dot;
            if !(m.is_finite() && (0.0..=100.0).contains(&m)) {
                return Err(Error::config("disturbance.random_taps.max_delta_alpha_dot", "must be in [0, 100] rad/s"));
            }
        }
        Ok(())
    }
}

/// The dead-band model of motor play: `sign(v) max(|v| - play, 0)`.
#[inline]
pub fn dead_band(v: f64, play: f64) -> f64 {
    if v > play {
        v - play
    } else if v < -play {
        v + play
    } else {
        0.0
    }
}

/// Per-episode randomisation of the plant (domain randomisation): at every reset each parameter
/// is the nominal value times a factor drawn from `U(lo, hi)`, and the motor play (when its range
/// is set) is drawn from `U(lo, hi)` V. `Default` is off: all factors `(1, 1)`, no play range.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default))]
pub struct Randomization {
    /// `(lo, hi)` multiplicative factor per parameter, in [`PARAM_NAMES`] order.
    pub factors: [(f64, f64); N_PARAMS],
    /// Draw one factor for the torque constant `kt` and use it for the back-EMF constant `km`
    /// too (they are one constant of the motor in SI units; `km`'s own range is then unused).
    /// Default false.
    pub link_km_kt: bool,
    /// `(lo, hi)` range of the episode's motor play (dead-band half-width), V; it replaces
    /// `disturbance.play` when `hi > 0`. Default `(0, 0)`: the play is `disturbance.play`.
    pub play_volts: (f64, f64),
}

impl Default for Randomization {
    fn default() -> Self {
        Self { factors: [(1.0, 1.0); N_PARAMS], link_km_kt: false, play_volts: (0.0, 0.0) }
    }
}

/// The parameters whose uncertainty matters on a real IP02 (besides the motor's constants,
/// which are drawn as one): the pendulum (`lp`, `mp`, `bp`), the cart (`m`, `beq`), the motor
/// (`rm`, `jm`). Gravity, the gearbox ratio and the pinion radius are known exactly.
pub const UNCERTAIN_PARAMS: [&str; 7] = ["bp", "beq", "jm", "lp", "m", "mp", "rm"];

impl Randomization {
    /// Every parameter of [`UNCERTAIN_PARAMS`] and the motor's constants (`kt` and `km` as one,
    /// [`Randomization::link_km_kt`]) within `1 +- fraction`.
    pub fn uncertain(fraction: f64) -> Self {
        let r = (1.0 - fraction, 1.0 + fraction);
        let mut out = Self { link_km_kt: true, ..Self::default() };
        for (i, name) in PARAM_NAMES.iter().enumerate() {
            if UNCERTAIN_PARAMS.contains(name) || *name == "kt" {
                out.factors[i] = r;
            }
        }
        out
    }

    /// True when nothing is randomised.
    pub fn is_off(&self) -> bool {
        self.factors.iter().all(|&(lo, hi)| lo == 1.0 && hi == 1.0) && self.play_volts.1 == 0.0
    }

    /// Randomise the parameter `name` by a factor in `[lo, hi]`.
    pub fn with(mut self, name: &str, lo: f64, hi: f64) -> Result<Self> {
        let i = PARAM_NAMES.iter().position(|n| *n == name).ok_or(Error::UnknownParameter)?;
        self.factors[i] = (lo, hi);
        Ok(self)
    }

    /// Every factor finite with `0 < lo <= hi`; the play range finite with `0 <= lo <= hi`.
    pub(crate) fn validate(&self) -> Result<()> {
        for &(lo, hi) in &self.factors {
            if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= hi) {
                return Err(Error::config("randomization.factors", "each range must be finite with 0 < lo <= hi"));
            }
        }
        let (lo, hi) = self.play_volts;
        if !(lo.is_finite() && hi.is_finite() && lo >= 0.0 && lo <= hi) {
            return Err(Error::config("randomization.play_volts", "must be finite with 0 <= lo <= hi V"));
        }
        Ok(())
    }

    /// Draw a parameter set around `nominal` (one uniform draw per randomised parameter, in
    /// [`PARAM_NAMES`] order; fixed parameters draw nothing; with `link_km_kt`, `km` takes
    /// `kt`'s factor and draws nothing).
    pub fn sample<R: rand::Rng>(&self, nominal: &Params, rng: &mut R) -> Params {
        let mut a = nominal.as_array();
        let (kt, km) = (7, 8);
        let mut kt_factor = 1.0;
        for (i, (v, &(lo, hi))) in a.iter_mut().zip(&self.factors).enumerate() {
            if self.link_km_kt && i == km {
                *v *= kt_factor;
                continue;
            }
            if lo != 1.0 || hi != 1.0 {
                let u: f64 = rng.random();
                let f = lo + (hi - lo) * u;
                *v *= f;
                if i == kt {
                    kt_factor = f;
                }
            }
        }
        Params::from_array(a)
    }

    /// One episode's draw: the parameters (as [`Randomization::sample`]), then the play (one
    /// more uniform draw when its range is set; otherwise `nominal_play`).
    pub fn sample_episode<R: rand::Rng>(&self, nominal: &Params, nominal_play: f64, rng: &mut R) -> (Params, f64) {
        let params = self.sample(nominal, rng);
        (params, self.sample_play(nominal_play, rng))
    }

    /// The episode's motor play, V: one uniform draw from [`Randomization::play_volts`] when
    /// its range is set, otherwise `nominal_play` (no draw).
    pub fn sample_play<R: rand::Rng>(&self, nominal_play: f64, rng: &mut R) -> f64 {
        let (lo, hi) = self.play_volts;
        if hi > 0.0 {
            let u: f64 = rng.random();
            lo + (hi - lo) * u
        } else {
            nominal_play
        }
    }
}
