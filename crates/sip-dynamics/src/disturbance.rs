//! Disturbance models: taps, motor play, voltage noise and parameter randomisation.
//! All are off by default; the random ones draw from the environment's seeded generator.

use crate::params::{PARAM_NAMES, Params};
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

/// Disturbances applied to the plant. `Default` is none.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct DisturbanceConfig {
    /// An optional tap. Default none.
    pub tap: Option<Tap>,
    /// Motor play, modelled as a dead-band of half-width `play` volts on the voltage-to-force
    /// path: the motor sees `sign(V) max(|V| - play, 0)`. Default 0 (off).
    pub play: f64,
    /// Standard deviation of Gaussian noise added to the motor voltage after the dead-band, V.
    /// Default 0 (off).
    pub voltage_noise_std: f64,
}

impl DisturbanceConfig {
    /// True when no disturbance is active.
    pub fn is_none(&self) -> bool {
        self.tap.is_none() && self.play == 0.0 && self.voltage_noise_std == 0.0
    }

    pub(crate) fn validate(&self) -> Result<()> {
        if !(self.play.is_finite() && self.play >= 0.0) {
            return Err(Error::config("disturbance.play", "must be finite and >= 0 V"));
        }
        if !(self.voltage_noise_std.is_finite() && self.voltage_noise_std >= 0.0) {
            return Err(Error::config("disturbance.voltage_noise_std", "must be finite and >= 0 V"));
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

/// Parameter randomisation (domain randomisation): at every reset each parameter is the nominal
/// value times a factor drawn from `U(lo, hi)`, independently per parameter. `Default` is all
/// factors `(1, 1)`: off.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Randomization {
    /// `(lo, hi)` multiplicative factor per parameter, in [`PARAM_NAMES`] order.
    pub factors: [(f64, f64); 14],
}

impl Default for Randomization {
    fn default() -> Self {
        Self { factors: [(1.0, 1.0); 14] }
    }
}

impl Randomization {
    /// True when every factor range is `(1, 1)`.
    pub fn is_off(&self) -> bool {
        self.factors.iter().all(|&(lo, hi)| lo == 1.0 && hi == 1.0)
    }

    /// Randomise the parameter `name` by a factor in `[lo, hi]`.
    pub fn with(mut self, name: &str, lo: f64, hi: f64) -> Result<Self> {
        let i = PARAM_NAMES.iter().position(|n| *n == name).ok_or(Error::UnknownParameter)?;
        self.factors[i] = (lo, hi);
        Ok(self)
    }

    /// Every factor finite, `0 < lo <= hi`.
    pub(crate) fn validate(&self) -> Result<()> {
        for &(lo, hi) in &self.factors {
            if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= hi) {
                return Err(Error::config("randomization.factors", "each range must be finite with 0 < lo <= hi"));
            }
        }
        Ok(())
    }

    /// Draw a parameter set around `nominal` (one uniform draw per randomised parameter, in
    /// [`PARAM_NAMES`] order; fixed parameters draw nothing).
    pub fn sample<R: rand::Rng>(&self, nominal: &Params, rng: &mut R) -> Params {
        let mut a = nominal.as_array();
        for (v, &(lo, hi)) in a.iter_mut().zip(&self.factors) {
            if lo != 1.0 || hi != 1.0 {
                let u: f64 = rng.random();
                *v *= lo + (hi - lo) * u;
            }
        }
        Params::from_array(a)
    }
}
