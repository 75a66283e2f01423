//! The conditions a policy trains under: the rig's imperfections (a distribution of plants,
//! the observation model, the actuation delay, motor play, voltage noise, random taps) and the
//! success gate (the reward's weights are the plant's own [`sip_dynamics::RewardWeights`]).
//! Every setting is a TOML table of `config.toml` (`[randomize]`, `[sensing]`, `[actuation]`,
//! `[taps]`, `[gate]`),
//! a flag of `train`/`sip train`/`sip sweep`, and a keyword of `sip_py.train`; all are off in
//! `--preset paper`.

use crate::Error;
use serde::{Deserialize, Serialize};
use sip_dynamics::{PARAM_NAMES, RandomTaps, Randomization, SensorConfig, UNCERTAIN_PARAMS, VelocityEstimate};
use std::collections::BTreeMap;

/// Per-episode multiplicative ranges `[lo, hi]` of the physical parameters (domain
/// randomisation), by the parameter's name in `sip_dynamics::PARAM_NAMES` (`[randomize] lp =
/// [0.7, 1.3]`): at every training reset each listed parameter is its nominal value times a
/// factor drawn from `U(lo, hi)`, from the run's seed; a parameter not listed (or `[1, 1]`)
/// stays fixed. `km_kt` draws one factor for the torque and back-EMF constants together (one
/// constant of the motor); it excludes setting `km` or `kt` on their own. Default: nothing
/// randomised.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(transparent)]
pub struct RandomizeConfig(pub BTreeMap<String, [f64; 2]>);

const FIXED: [f64; 2] = [1.0, 1.0];

/// The motor constants drawn as one.
pub const KM_KT: &str = "km_kt";

impl RandomizeConfig {
    /// Every parameter whose uncertainty matters on a real IP02 by `+-fraction`
    /// ([`sip_dynamics::UNCERTAIN_PARAMS`]: the pendulum, the cart, the motor's resistance and
    /// inertia) and the motor's constants as one (`km_kt`); dry friction is 0 on the paper's
    /// plant.
    pub fn uncertain(fraction: f64) -> Self {
        let r = [1.0 - fraction, 1.0 + fraction];
        Self(UNCERTAIN_PARAMS.iter().chain(&[KM_KT]).map(|n| (n.to_string(), r)).collect())
    }

    /// The range of `name` (`[1, 1]` when it is not randomised).
    pub fn get(&self, name: &str) -> [f64; 2] {
        self.0.get(name).copied().unwrap_or(FIXED)
    }

    /// True when nothing is randomised.
    pub fn is_off(&self) -> bool {
        self.0.values().all(|r| *r == FIXED)
    }

    /// Check every range: a parameter's name (or `km_kt`), finite, `0 < lo <= hi <= 100`;
    /// `km_kt` not together with `km` or `kt`.
    pub fn validate(&self) -> Result<(), Error> {
        for (name, &[lo, hi]) in &self.0 {
            if name != KM_KT && !PARAM_NAMES.contains(&name.as_str()) {
                return Err(Error::config(
                    format!("randomize.{name}"),
                    format!("is not a parameter (those are {}, and km_kt)", PARAM_NAMES.join(", ")),
                ));
            }
            if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= hi && hi <= 100.0) {
                return Err(Error::config(format!("randomize.{name}"), "must be [lo, hi] with 0 < lo <= hi <= 100"));
            }
        }
        if self.get(KM_KT) != FIXED && (self.get("km") != FIXED || self.get("kt") != FIXED) {
            return Err(Error::config("randomize.km_kt", "set km_kt, or km and kt on their own, not both"));
        }
        Ok(())
    }

    /// The plant's randomisation (with the episode play range of `actuation`).
    pub fn randomization(&self, play_volts: [f64; 2]) -> Randomization {
        let mut r = Randomization { play_volts: (play_volts[0], play_volts[1]), ..Randomization::default() };
        for (i, name) in PARAM_NAMES.iter().enumerate() {
            let [lo, hi] = self.get(name);
            r.factors[i] = (lo, hi);
        }
        let km_kt = self.get(KM_KT);
        if km_kt != FIXED {
            let kt = PARAM_NAMES.iter().position(|n| *n == "kt").unwrap_or(7);
            r.factors[kt] = (km_kt[0], km_kt[1]);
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
    /// A jittered sample period: each step `dt (1 + j u)`, `u` uniform in [-1, 1], the policy
    /// assuming `dt`. A fraction in [0, 0.5]. Default 0.
    pub period_jitter: f64,
}

impl Default for ActuationConfig {
    fn default() -> Self {
        Self { delay_steps: 0, play_volts: [0.0; 2], voltage_noise_std: 0.0, period_jitter: 0.0 }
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
    /// Further validations, each of fresh episodes, that a policy that passed must pass too
    /// before it counts as trained: a run tries many policies, and one that fails a few
    /// episodes in a hundred passes a single validation now and then by luck. Default 0 (the
    /// swing-up preset: 1).
    pub confirm: u32,
}

impl Default for GateConfig {
    fn default() -> Self {
        Self { episodes: 0, seconds: 30.0, min_survival: 1.0, every: 1, max_rms_x_m: 0.0, confirm: 0 }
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
        if self.confirm > 10 {
            return Err(Error::config("gate.confirm", "must be at most 10"));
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_uncertain_set_is_the_dynamics_crates_whichever_side_builds_it() {
        for f in [0.1, 0.3] {
            assert_eq!(RandomizeConfig::uncertain(f).randomization([0.0, 0.0]), Randomization::uncertain(f));
        }
    }
}
