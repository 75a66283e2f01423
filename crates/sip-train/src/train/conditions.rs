//! The conditions a policy trains under: the rig's imperfections (a distribution of plants,
//! the observation model, the actuation delay, motor play, voltage noise, random taps) and the
//! success gate (the reward's weights are the plant's own [`sip_dynamics::RewardWeights`]).
//! Every setting is a TOML table of `config.toml` (`[randomize]`, `[sensing]`, `[actuation]`,
//! `[taps]`, `[gate]`),
//! a flag of `train`/`sip train`/`sip sweep`, and a keyword of `sip_py.train`; all are off in
//! `--preset paper`.

use crate::Error;
use serde::{Deserialize, Serialize};
use sip_dynamics::{PARAM_NAMES, RandomTaps, Randomization, SensorConfig, VelocityEstimate};

/// Per-episode multiplicative ranges `[lo, hi]` of the physical parameters (domain
/// randomisation): at every training reset each parameter is its nominal value times a factor
/// drawn from `U(lo, hi)`, from the run's seed. `[1, 1]` (the default) keeps a parameter fixed.
/// `km_kt` draws one factor for the torque and back-EMF constants together (one constant of the
/// motor); it excludes setting `km` or `kt` on their own.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
#[allow(missing_docs)] // each field is the parameter of the same name in `sip_dynamics::Params`
pub struct RandomizeConfig {
    pub bp: [f64; 2],
    pub beq: [f64; 2],
    pub g: [f64; 2],
    pub ip: [f64; 2],
    pub jp: [f64; 2],
    pub jm: [f64; 2],
    pub kg: [f64; 2],
    pub kt: [f64; 2],
    pub km: [f64; 2],
    pub lp: [f64; 2],
    pub m: [f64; 2],
    pub mp: [f64; 2],
    pub rm: [f64; 2],
    pub r: [f64; 2],
    /// `km` and `kt` together (one draw).
    pub km_kt: [f64; 2],
}

const FIXED: [f64; 2] = [1.0, 1.0];

impl Default for RandomizeConfig {
    fn default() -> Self {
        Self {
            bp: FIXED,
            beq: FIXED,
            g: FIXED,
            ip: FIXED,
            jp: FIXED,
            jm: FIXED,
            kg: FIXED,
            kt: FIXED,
            km: FIXED,
            lp: FIXED,
            m: FIXED,
            mp: FIXED,
            rm: FIXED,
            r: FIXED,
            km_kt: FIXED,
        }
    }
}

impl RandomizeConfig {
    /// Every parameter whose uncertainty matters on a real IP02 by `+-fraction`: the pendulum
    /// (`lp`, `mp`, `bp`), the cart (`m`, `beq`), the motor (`km_kt`, `rm`, `jm`). Gravity, the
    /// gearbox ratio and the pinion radius are known exactly; `ip`, `jp` are not used by the
    /// equations of motion.
    pub fn uncertain(fraction: f64) -> Self {
        let r = [1.0 - fraction, 1.0 + fraction];
        Self { bp: r, beq: r, jm: r, lp: r, m: r, mp: r, rm: r, km_kt: r, ..Self::default() }
    }

    fn ranges(&self) -> [(&'static str, [f64; 2]); 15] {
        [
            ("bp", self.bp),
            ("beq", self.beq),
            ("g", self.g),
            ("ip", self.ip),
            ("jp", self.jp),
            ("jm", self.jm),
            ("kg", self.kg),
            ("kt", self.kt),
            ("km", self.km),
            ("lp", self.lp),
            ("m", self.m),
            ("mp", self.mp),
            ("rm", self.rm),
            ("r", self.r),
            ("km_kt", self.km_kt),
        ]
    }

    /// True when nothing is randomised.
    pub fn is_off(&self) -> bool {
        self.ranges().iter().all(|(_, r)| *r == FIXED)
    }

    /// Check every range: finite, `0 < lo <= hi`; `km_kt` not together with `km` or `kt`.
    pub fn validate(&self) -> Result<(), Error> {
        for (name, [lo, hi]) in self.ranges() {
            if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= hi && hi <= 100.0) {
                return Err(Error::config(format!("randomize.{name}"), "must be [lo, hi] with 0 < lo <= hi <= 100"));
            }
        }
        if self.km_kt != FIXED && (self.km != FIXED || self.kt != FIXED) {
            return Err(Error::config("randomize.km_kt", "set km_kt, or km and kt on their own, not both"));
        }
        Ok(())
    }

    /// The plant's randomisation (with the episode play range of `actuation`).
    pub fn randomization(&self, play_volts: [f64; 2]) -> Randomization {
        let mut r = Randomization { play_volts: (play_volts[0], play_volts[1]), ..Randomization::default() };
        for (name, [lo, hi]) in self.ranges() {
            if let Some(i) = PARAM_NAMES.iter().position(|n| *n == name) {
                r.factors[i] = (lo, hi);
            }
        }
        if self.km_kt != FIXED {
            let kt = PARAM_NAMES.iter().position(|n| *n == "kt").unwrap_or(7);
            r.factors[kt] = (self.km_kt[0], self.km_kt[1]);
            r.link_km_kt = true;
        }
        r
    }
}

/// The observation model in the loop: what the policy sees during training (and the gate).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensingConfig {
    /// Round positions to whole encoder counts (22.7485 um, 2 pi / 4096 rad). Default false.
    pub quantize: bool,
    /// Velocities from the rig's derivative filter `wc s / (s + wc)` (Tustin) of the measured
    /// positions, with this corner wc in rad/s; 0 gives the true velocities. Default 0.
    pub velocity_filter_rad_s: f64,
    /// Gaussian noise on the measured positions `[x (m), alpha (rad)]`. Default `[0, 0]`.
    pub noise: [f64; 2],
}

impl Default for SensingConfig {
    fn default() -> Self {
        Self { quantize: false, velocity_filter_rad_s: 0.0, noise: [0.0; 2] }
    }
}

impl SensingConfig {
    /// The rig's sensing: encoders, Quanser's 50 rad/s filter, no extra noise.
    pub fn rig() -> Self {
        Self { quantize: true, velocity_filter_rad_s: 50.0, noise: [0.0; 2] }
    }

    /// The plant's sensor model.
    pub fn sensor(&self) -> SensorConfig {
        SensorConfig {
            noise_std: [self.noise[0], self.noise[1], 0.0, 0.0],
            quantize: self.quantize,
            velocity: if self.velocity_filter_rad_s > 0.0 {
                VelocityEstimate::Filtered { cutoff_rad_s: self.velocity_filter_rad_s }
            } else {
                VelocityEstimate::True
            },
            ..SensorConfig::default()
        }
    }
}

/// The actuator between the policy and the plant.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ActuationConfig {
    /// Actuation delay in whole samples (a digital controller's command lands a sample late).
    /// Default 0; at most 8.
    pub delay_steps: u32,
    /// Motor play (dead-band half-width) drawn per episode from `U(lo, hi)`, V. Default `[0, 0]`.
    pub play_volts: [f64; 2],
    /// Gaussian noise on the motor voltage, V. Default 0.
    pub voltage_noise_std: f64,
}

impl Default for ActuationConfig {
    fn default() -> Self {
        Self { delay_steps: 0, play_volts: [0.0; 2], voltage_noise_std: 0.0 }
    }
}

/// Taps at random times during training episodes (a Poisson process).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TapsConfig {
    /// Mean taps per second, 1/s. Default 0 (off).
    pub rate_hz: f64,
    /// Largest jump of the pendulum's angular velocity, rad/s (uniform in `+-` this). Default 0.
    pub max_alpha_dot: f64,
}

impl Default for TapsConfig {
    fn default() -> Self {
        Self { rate_hz: 0.0, max_alpha_dot: 0.0 }
    }
}

impl TapsConfig {
    /// The plant's random taps, or none.
    pub fn random_taps(&self) -> Option<RandomTaps> {
        (self.rate_hz > 0.0 && self.max_alpha_dot > 0.0)
            .then_some(RandomTaps { rate_hz: self.rate_hz, max_delta_alpha_dot: self.max_alpha_dot })
    }
}

/// When training counts as done. With `episodes = 0`: the paper's criterion, the first training
/// episode that survives `success_steps` steps. Otherwise a validation of the deterministic
/// policy (its mean action): `episodes` fresh episodes of `seconds` under the training
/// conditions (the same plant distribution, sensing, delay, play and taps), from a seed stream
/// disjoint from training and from `sip eval`; it passes when at least `min_survival` of them
/// survive and, when `max_rms_x_m` is set, the cart's RMS position over all their steps is at
/// most that (a policy that lets the cart wander is not deployable either). It is tried after a training batch in which every episode survived, at most once
/// every `every` trials; training continues (and restarts, counted) until it passes or the
/// trial cap is reached.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GateConfig {
    /// Validation episodes; 0 is the paper's one-trial criterion. Default 0.
    pub episodes: u32,
    /// Length of each validation episode, s. Default 30.
    pub seconds: f64,
    /// Fraction of the validation episodes that must survive. Default 1.
    pub min_survival: f64,
    /// Fewest trials between two attempts. Default 1.
    pub every: u32,
    /// Largest RMS cart position over the validation, m; 0 disables the check. Default 0.
    pub max_rms_x_m: f64,
}

impl Default for GateConfig {
    fn default() -> Self {
        Self { episodes: 0, seconds: 30.0, min_survival: 1.0, every: 1, max_rms_x_m: 0.0 }
    }
}

impl GateConfig {
    /// True when the gate is the paper's one-trial criterion.
    pub fn is_paper(&self) -> bool {
        self.episodes == 0
    }

    /// Check the settings.
    pub fn validate(&self) -> Result<(), Error> {
        if self.episodes > 10_000 {
            return Err(Error::config("gate.episodes", "must be at most 10000"));
        }
        if !(self.seconds.is_finite() && self.seconds > 0.0 && self.seconds <= 3600.0) {
            return Err(Error::config("gate.seconds", "must be in (0, 3600] s"));
        }
        if !(self.min_survival.is_finite() && self.min_survival > 0.0 && self.min_survival <= 1.0) {
            return Err(Error::config("gate.min_survival", "must be in (0, 1]"));
        }
        if self.every == 0 {
            return Err(Error::config("gate.every", "must be >= 1"));
        }
        if !(self.max_rms_x_m.is_finite() && (0.0..=0.4).contains(&self.max_rms_x_m)) {
            return Err(Error::config("gate.max_rms_x_m", "must be in [0, 0.4] m (0: no check)"));
        }
        Ok(())
    }

    /// Survivors needed to pass.
    pub fn needed(&self) -> u32 {
        (self.min_survival * self.episodes as f64 - 1e-9).ceil().max(1.0) as u32
    }
}
