//! Observation models: what a controller sees, kept separate from the true state.
//!
//! The pipeline, applied after every step (and at reset), is
//! 1. positions: `x`, `alpha` quantised to whole encoder counts if [`SensorConfig::quantize`]
//!    (round to nearest count), then Gaussian noise of [`SensorConfig::noise_std`] added;
//! 2. velocities: either the true velocities plus noise ([`VelocityEstimate::True`]) or a
//!    discrete derivative filter of the measured positions ([`VelocityEstimate::Filtered`]).
//!
//! ## The velocity filter
//! Quanser estimates velocities with the high-pass filter `H(s) = wc s / (s + wc)` (typically
//! `wc = 50` rad/s). sip discretises it with the bilinear (Tustin) transform at the step `h`,
//! which keeps unit gain on a ramp:
//! ```text
//! v_k = a v_{k-1} + b (p_k - p_{k-1}),   a = (2/h - wc) / (2/h + wc),   b = wc (2/h) / (2/h + wc)
//! ```
//! (at h = 0.02 s, wc = 50: a = 1/3, b = 33.3). The zero-order-hold discretisation would
//! overstate velocities by about 58 % at 50 Hz. At reset the filter starts at rest: `v_0 = 0` and
//! `p_{-1} = p_0`.

use crate::eom::State;
use rand::Rng;
use rand_distr::StandardNormal;

/// Cart encoder resolution of the IP02, m/count (1024 lines in quadrature on a 56-tooth pinion).
pub const CART_M_PER_COUNT: f64 = 22.7485e-6;
/// Pendulum encoder resolution, rad/count (4096 counts per revolution).
pub const PENDULUM_RAD_PER_COUNT: f64 = 2.0 * core::f64::consts::PI / 4096.0;

/// How the observed velocities are produced.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "kebab-case", tag = "kind"))]
pub enum VelocityEstimate {
    /// The true velocities (plus any configured noise). Default.
    #[default]
    True,
    /// Tustin-discretised derivative filter `wc s / (s + wc)` of the measured positions.
    Filtered {
        /// Filter corner `wc`, rad/s (Quanser uses 50).
        cutoff_rad_s: f64,
    },
}

/// Sensor model settings. `Default` is a perfect sensor: the observation is the true state.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct SensorConfig {
    /// Standard deviation of Gaussian noise added to each observed component
    /// `[x (m), alpha (rad), x_dot (m/s), alpha_dot (rad/s)]`. Default all 0. With filtered
    /// velocities the velocity entries are ignored (the noise enters through the positions).
    pub noise_std: [f64; 4],
    /// Quantise positions to encoder counts. Default false.
    pub quantize: bool,
    /// Cart encoder resolution, m/count. Default [`CART_M_PER_COUNT`].
    pub cart_m_per_count: f64,
    /// Pendulum encoder resolution, rad/count. Default [`PENDULUM_RAD_PER_COUNT`].
    pub pendulum_rad_per_count: f64,
    /// Velocity estimate. Default [`VelocityEstimate::True`].
    pub velocity: VelocityEstimate,
}

impl Default for SensorConfig {
    fn default() -> Self {
        Self {
            noise_std: [0.0; 4],
            quantize: false,
            cart_m_per_count: CART_M_PER_COUNT,
            pendulum_rad_per_count: PENDULUM_RAD_PER_COUNT,
            velocity: VelocityEstimate::True,
        }
    }
}

impl SensorConfig {
    /// True when the observation is the true state (no model active).
    pub fn is_identity(&self) -> bool {
        self.noise_std == [0.0; 4] && !self.quantize && self.velocity == VelocityEstimate::True
    }

    /// Quantisation, derivative filter and the noise of robustness tests:
    /// encoders as on the rig, Quanser's 50 rad/s filter, and the given position noise.
    pub fn realistic(position_noise: [f64; 2]) -> Self {
        Self {
            noise_std: [position_noise[0], position_noise[1], 0.0, 0.0],
            quantize: true,
            velocity: VelocityEstimate::Filtered { cutoff_rad_s: 50.0 },
            ..Self::default()
        }
    }

    /// Check the settings for a sensor sampled every `dt` seconds: noise in [0, 1e3], positive
    /// resolutions, and a filter corner below the Nyquist limit `pi / dt` (above it the Tustin
    /// filter rings and its estimates are meaningless).
    pub(crate) fn validate(&self, dt: f64) -> crate::Result<()> {
        if !self.noise_std.iter().all(|s| s.is_finite() && *s >= 0.0 && *s <= 1e3) {
            return Err(crate::Error::config("sensor.noise_std", "must be in [0, 1e3]"));
        }
        if !(self.cart_m_per_count.is_finite() && self.cart_m_per_count > 0.0) {
            return Err(crate::Error::config("sensor.cart_m_per_count", "must be finite and > 0"));
        }
        if !(self.pendulum_rad_per_count.is_finite() && self.pendulum_rad_per_count > 0.0) {
            return Err(crate::Error::config("sensor.pendulum_rad_per_count", "must be finite and > 0"));
        }
        check_velocity_estimate(self.velocity, dt)
    }
}

/// A derivative filter's corner must lie in (0, pi/dt) rad/s (above the Nyquist limit the
/// Tustin filter rings and its estimates are meaningless); every sensor model checks it here.
pub(crate) fn check_velocity_estimate(velocity: VelocityEstimate, dt: f64) -> crate::Result<()> {
    if let VelocityEstimate::Filtered { cutoff_rad_s } = velocity
        && !(cutoff_rad_s.is_finite() && cutoff_rad_s > 0.0 && cutoff_rad_s < core::f64::consts::PI / dt)
    {
        return Err(crate::Error::config(
            "sensor.velocity.cutoff_rad_s",
            "must be > 0 and below the Nyquist limit pi/dt rad/s",
        ));
    }
    Ok(())
}

/// Tustin coefficients `(a, b)` of the derivative filter `wc s / (s + wc)` at step `h`.
pub fn tustin_derivative(cutoff_rad_s: f64, h: f64) -> (f64, f64) {
    let k = 2.0 / h;
    ((k - cutoff_rad_s) / (k + cutoff_rad_s), cutoff_rad_s * k / (k + cutoff_rad_s))
}

/// One Tustin derivative filter `wc s / (s + wc)` on a scalar signal:
/// `y_k = a y_{k-1} + b (u_k - u_{k-1})` with `(a, b)` from [`tustin_derivative`]. It starts at
/// rest on its first input (output 0, no step into the filter).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct TustinDerivative {
    prev: Option<(f64, f64)>,
}

impl TustinDerivative {
    /// A filter that has seen nothing yet.
    pub const fn new() -> Self {
        Self { prev: None }
    }

    /// The next output for input `u`, with precomputed coefficients `(a, b)`.
    #[inline]
    pub fn update_with(&mut self, u: f64, (a, b): (f64, f64)) -> f64 {
        let y = match self.prev {
            Some((u_prev, y_prev)) => a * y_prev + b * (u - u_prev),
            None => 0.0,
        };
        self.prev = Some((u, y));
        y
    }

    /// The next output for input `u` after a step of `h` seconds, cutoff `cutoff_rad_s`.
    #[inline]
    pub fn update(&mut self, u: f64, cutoff_rad_s: f64, h: f64) -> f64 {
        self.update_with(u, tustin_derivative(cutoff_rad_s, h))
    }
}

/// Position `p` rounded to a whole number of counts of size `res`.
#[inline]
pub fn quantize(p: f64, res: f64) -> f64 {
    libm::round(p / res) * res
}

/// The running state of a sensor model (previous measurement, filter outputs).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Observer {
    prev: [f64; 2],
    vel: [f64; 2],
}

impl Observer {
    fn measure_positions<R: Rng>(cfg: &SensorConfig, s: &State, rng: &mut R) -> [f64; 2] {
        let mut p = [s.x, s.alpha];
        if cfg.quantize {
            p[0] = quantize(p[0], cfg.cart_m_per_count);
            p[1] = quantize(p[1], cfg.pendulum_rad_per_count);
        }
        for (i, pi) in p.iter_mut().enumerate() {
            if cfg.noise_std[i] > 0.0 {
                let z: f64 = rng.sample(StandardNormal);
                *pi += cfg.noise_std[i] * z;
            }
        }
        p
    }

    fn velocities<R: Rng>(cfg: &SensorConfig, s: &State, rng: &mut R) -> [f64; 2] {
        let mut v = [s.x_dot, s.alpha_dot];
        for (i, vi) in v.iter_mut().enumerate() {
            if cfg.noise_std[2 + i] > 0.0 {
                let z: f64 = rng.sample(StandardNormal);
                *vi += cfg.noise_std[2 + i] * z;
            }
        }
        v
    }

    /// Start a new episode at `s` and return the first observation.
    pub fn reset<R: Rng>(&mut self, cfg: &SensorConfig, s: &State, rng: &mut R) -> State {
        let p = Self::measure_positions(cfg, s, rng);
        let v = match cfg.velocity {
            VelocityEstimate::True => Self::velocities(cfg, s, rng),
            VelocityEstimate::Filtered { .. } => [0.0, 0.0],
        };
        self.prev = p;
        self.vel = v;
        State::new(p[0], p[1], v[0], v[1])
    }

    /// Observe `s` one step of `h` seconds after the previous observation.
    pub fn observe<R: Rng>(&mut self, cfg: &SensorConfig, h: f64, s: &State, rng: &mut R) -> State {
        let p = Self::measure_positions(cfg, s, rng);
        let v = match cfg.velocity {
            VelocityEstimate::True => Self::velocities(cfg, s, rng),
            VelocityEstimate::Filtered { cutoff_rad_s } => {
                let (a, b) = tustin_derivative(cutoff_rad_s, h);
                [a * self.vel[0] + b * (p[0] - self.prev[0]), a * self.vel[1] + b * (p[1] - self.prev[1])]
            }
        };
        self.prev = p;
        self.vel = v;
        State::new(p[0], p[1], v[0], v[1])
    }
}
