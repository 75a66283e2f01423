//! Training settings: every choice the paper leaves open is an explicit, documented field, and
//! [`TrainConfig::with_overrides`] is the one way settings from a file or from Python keywords
//! are laid over a preset.

use crate::Error;
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};
use sip_dynamics::{EnvConfig, Integrator};
use sip_policy::{InitScheme, Scaling};

/// Named starting points for [`TrainConfig`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Preset {
    /// sip's defaults: the paper's algorithm with output scaling in units of 10 V and the
    /// discount factor and restart rule chosen from `sip sweep` (see the README).
    Default,
    /// The paper's literal reading: raw network outputs (mean and std in volts straight from the
    /// network, std starting near softplus(0) = 0.69 V), lr 0.01, no restarts.
    Paper,
}

impl Preset {
    /// Every preset.
    pub const ALL: [Preset; 2] = [Preset::Default, Preset::Paper];

    /// The name on the command line, in files and in Python: `default` or `paper`.
    pub const fn name(self) -> &'static str {
        match self {
            Preset::Default => "default",
            Preset::Paper => "paper",
        }
    }

    /// Inverse of [`Preset::name`].
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name() == s)
    }
}

/// The run seed in files: TOML integers are signed 64-bit, so a seed of 2^63 or more is written
/// as a string of digits (and read back from either form), keeping every `config.toml` rerunnable.
mod seed_serde {
    use serde::{Deserializer, Serializer, de};

    pub fn serialize<S: Serializer>(seed: &u64, s: S) -> Result<S::Ok, S::Error> {
        if *seed <= i64::MAX as u64 { s.serialize_u64(*seed) } else { s.serialize_str(&seed.to_string()) }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<u64, D::Error> {
        struct V;
        impl de::Visitor<'_> for V {
            type Value = u64;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("an integer in [0, 2^64) (or a string of its digits)")
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<u64, E> {
                Ok(v)
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<u64, E> {
                u64::try_from(v).map_err(|_| E::custom("the seed must not be negative"))
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<u64, E> {
                v.parse().map_err(|_| E::custom(format!("`{v}` is not an integer in [0, 2^64)")))
            }
        }
        d.deserialize_any(V)
    }
}

/// Settings of one training run. `Default` is [`Preset::Default`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Seed of the run: network initialisation, initial states and action noise all derive from
    /// it. Default 0.
    #[serde(with = "seed_serde")]
    pub seed: u64,
    /// Trial cap, restarts included; reaching it is a reported failure. Default 5000.
    pub max_trials: u32,
    /// Training is finished at the first trial that survives this many steps. Default 500
    /// (10 s at 50 Hz, the paper's criterion).
    pub success_steps: u32,
    /// Adam learning rate. Default 0.01 (the paper's).
    pub lr: f64,
    /// Discount factor gamma of the returns. Default 0.95 (from `sip sweep`; the paper preset
    /// keeps it).
    pub gamma: f64,
    /// Entropy bonus coefficient eps (a positive value raises the std). Default 0.
    pub entropy_coef: f64,
    /// Epsilon added to the std when normalising returns. Default 1e-8.
    pub norm_eps: f64,
    /// Reward of the failing step (the paper rewards only surviving steps: 0; Gymnasium's
    /// CartPole gives 1). Default 0.
    pub failure_reward: f64,
    /// Hidden units. Default 64.
    pub hidden: usize,
    /// Weight initialisation. Default Glorot uniform (Keras).
    pub init: InitScheme,
    /// Observation scaling (multiplies `[x, alpha, x_dot, alpha_dot]`). Default 1.
    pub obs_scale: [f64; 4],
    /// Mean output scale, V. Default 10 (the paper preset: 1).
    pub mean_scale: f64,
    /// Std output scale, V. Default 10 (the paper preset: 1).
    pub std_scale: f64,
    /// Floor added to the std, V. Default 1e-3.
    pub std_floor: f64,
    /// Restart rule: re-initialise the network (and Adam) after this many trials without a new
    /// longest episode; 0 disables. Trials and steps count every restart. Default 200 (the
    /// paper's remark on unlucky initialisations; chosen with `sip sweep`); the paper preset: 0.
    pub restart_after: u32,
    /// Extra trials after success at `polish_lr` (the paper's optional polishing); 0 disables.
    /// Default 0.
    pub polish_trials: u32,
    /// Learning rate of the polishing trials. Default 0.001.
    pub polish_lr: f64,
    /// Lower corner of the initial-state box (m, rad, m/s, rad/s). Default -0.05 each.
    pub reset_low: [f64; 4],
    /// Upper corner of the initial-state box. Default 0.05 each.
    pub reset_high: [f64; 4],
    /// Integration scheme of the plant. Default semi-implicit Euler.
    pub integrator: Integrator,
    /// Episodes of the post-training balance test. Default 20.
    pub eval_episodes: u32,
    /// Length of each balance-test episode, s. Default 300 (5 minutes).
    pub eval_seconds: f64,
    /// Angular-velocity jump of the tap test at 10 s, rad/s. Default 0.5.
    pub tap_alpha_dot: f64,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self::preset(Preset::Default)
    }
}

impl TrainConfig {
    /// The settings of a preset.
    pub fn preset(p: Preset) -> Self {
        let base = Self {
            seed: 0,
            max_trials: 5000,
            success_steps: 500,
            lr: 0.01,
            gamma: 0.95,
            entropy_coef: 0.0,
            norm_eps: 1e-8,
            failure_reward: 0.0,
            hidden: 64,
            init: InitScheme::Glorot,
            obs_scale: [1.0; 4],
            mean_scale: 10.0,
            std_scale: 10.0,
            std_floor: 1e-3,
            restart_after: 200,
            polish_trials: 0,
            polish_lr: 0.001,
            reset_low: [-0.05; 4],
            reset_high: [0.05; 4],
            integrator: Integrator::SemiImplicitEuler,
            eval_episodes: 20,
            eval_seconds: 300.0,
            tap_alpha_dot: 0.5,
        };
        match p {
            Preset::Default => base,
            Preset::Paper => Self { mean_scale: 1.0, std_scale: 1.0, restart_after: 0, ..base },
        }
    }

    /// The policy's scaling settings.
    pub fn scaling(&self) -> Scaling {
        Scaling {
            obs_scale: self.obs_scale,
            mean_scale: self.mean_scale,
            std_scale: self.std_scale,
            std_floor: self.std_floor,
        }
    }

    /// The training environment: the paper's plant with this reset box and integrator, episodes
    /// truncated at `success_steps`.
    pub fn env_config(&self) -> EnvConfig {
        EnvConfig {
            integrator: self.integrator,
            max_steps: self.success_steps,
            reset_low: self.reset_low,
            reset_high: self.reset_high,
            ..EnvConfig::default()
        }
    }

    /// `self` with `overrides` laid over it: each key is a setting (its name in `config.toml`),
    /// each value its new value. The one merge behind `train --config FILE` (TOML, converted to
    /// JSON values) and `sip_py.train(**keywords)`. An unknown key or a value of the wrong type
    /// is an error naming the key; the result is validated.
    pub fn with_overrides(&self, overrides: &Map<String, Value>) -> Result<Self, Error> {
        let mut merged = serde_json::to_value(self).map_err(|e| Error::config("(settings)", e.to_string()))?;
        let Some(base) = merged.as_object_mut() else {
            return Err(Error::config("(settings)", "internal: settings are not a table"));
        };
        for (key, value) in overrides {
            if !base.contains_key(key) {
                let known: Vec<&str> = base.keys().map(String::as_str).collect();
                return Err(Error::config(key.clone(), format!("unknown setting (known: {})", known.join(", "))));
            }
            let before = base.insert(key.clone(), value.clone());
            // Check this key alone, so that a type error names it.
            if let Err(e) = serde_json::from_value::<TrainConfig>(Value::Object(base.clone())) {
                if let Some(v) = before {
                    base.insert(key.clone(), v);
                }
                return Err(Error::config(key.clone(), e.to_string()));
            }
        }
        let cfg: TrainConfig =
            serde_json::from_value(merged).map_err(|e| Error::config("(settings)", e.to_string()))?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Check every field; the error names the first bad one (by its config-file name).
    pub fn validate(&self) -> Result<(), Error> {
        let bad = |field: &str, why: &str| Err(Error::config(field, why));
        let finite_pos = |v: f64| v.is_finite() && v > 0.0;
        if self.max_trials == 0 {
            return bad("max_trials", "must be >= 1");
        }
        if self.success_steps == 0 {
            return bad("success_steps", "must be >= 1");
        }
        if !finite_pos(self.lr) {
            return bad("lr", "must be a finite number > 0");
        }
        if !(self.gamma.is_finite() && self.gamma > 0.0 && self.gamma <= 1.0) {
            return bad("gamma", "must be in (0, 1]");
        }
        if !(self.entropy_coef.is_finite() && self.entropy_coef >= 0.0) {
            return bad("entropy_coef", "must be a finite number >= 0");
        }
        if !finite_pos(self.norm_eps) {
            return bad("norm_eps", "must be a finite number > 0");
        }
        if !self.failure_reward.is_finite() {
            return bad("failure_reward", "must be finite");
        }
        if !sip_policy::file::RUNTIME_HIDDEN_SIZES.contains(&self.hidden) {
            return bad("hidden", &format!("must be one of {:?}", sip_policy::file::RUNTIME_HIDDEN_SIZES));
        }
        if !self.obs_scale.iter().all(|v| v.is_finite()) {
            return bad("obs_scale", "must be finite");
        }
        if !finite_pos(self.mean_scale) {
            return bad("mean_scale", "must be a finite number > 0");
        }
        if !finite_pos(self.std_scale) {
            return bad("std_scale", "must be a finite number > 0");
        }
        if !(self.std_floor.is_finite() && self.std_floor >= 0.0) {
            return bad("std_floor", "must be a finite number >= 0");
        }
        if !finite_pos(self.polish_lr) {
            return bad("polish_lr", "must be a finite number > 0");
        }
        if self.eval_episodes == 0 {
            return bad("eval_episodes", "must be >= 1");
        }
        if !(finite_pos(self.eval_seconds) && self.eval_seconds <= 86_400.0) {
            return bad("eval_seconds", "must be in (0, 86400]");
        }
        if !self.tap_alpha_dot.is_finite() {
            return bad("tap_alpha_dot", "must be finite");
        }
        self.env_config().validate().map_err(|e| {
            Error::config(
                "reset_low/reset_high",
                format!("{e} (the initial state must lie inside |x| < 0.4 m, |alpha| < 12 deg)"),
            )
        })
    }
}
