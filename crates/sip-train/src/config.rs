//! Training settings: every choice the seed leaves open is an explicit, documented field.

use serde::{Deserialize, Serialize};
use sip_dynamics::{EnvConfig, Integrator};
use sip_policy::{InitScheme, Scaling};

/// Named starting points for [`TrainConfig`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Preset {
    /// sip's defaults: the seed's algorithm with output scaling in units of 10 V and the
    /// discount factor and restart rule chosen from `sip sweep` (see the README).
    Default,
    /// The seed's literal reading: raw network outputs (mean and std in volts straight from the
    /// network, std starting near softplus(0) = 0.69 V), lr 0.01, no restarts.
    Paper,
}

impl Preset {
    /// Parse `default` or `paper`.
    pub fn from_name(s: &str) -> Option<Self> {
        match s {
            "default" => Some(Self::Default),
            "paper" => Some(Self::Paper),
            _ => None,
        }
    }
}

/// Settings of one training run. `Default` is [`Preset::Default`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Seed of the run: network initialisation, initial states and action noise all derive from
    /// it. Default 0.
    pub seed: u64,
    /// Trial cap, restarts included; reaching it is a reported failure. Default 5000.
    pub max_trials: u32,
    /// Training is finished at the first trial that survives this many steps. Default 500
    /// (10 s at 50 Hz, the seed's criterion).
    pub success_steps: u32,
    /// Adam learning rate. Default 0.01 (the seed's).
    pub lr: f64,
    /// Discount factor gamma of the returns. Default 0.95 (from `sip sweep`; the paper preset
    /// keeps it).
    pub gamma: f64,
    /// Entropy bonus coefficient eps (a positive value raises the std). Default 0.
    pub entropy_coef: f64,
    /// Epsilon added to the std when normalising returns. Default 1e-8.
    pub norm_eps: f64,
    /// Reward of the failing step (the seed rewards only surviving steps: 0; Gymnasium's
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
    /// seed's remark on unlucky initialisations; chosen with `sip sweep`); the paper preset: 0.
    pub restart_after: u32,
    /// Extra trials after success at `polish_lr` (the seed's optional polishing); 0 disables.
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

    /// The training environment: the seed's plant with this reset box and integrator, episodes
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

    /// Check every field; the error names the first bad one (by its config-file name).
    pub fn validate(&self) -> Result<(), crate::Error> {
        let bad = |field: &'static str, why: &str| Err(crate::Error::Config { field, problem: why.to_string() });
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
        self.env_config().validate().map_err(|e| crate::Error::Config {
            field: "reset_low/reset_high",
            problem: format!("{e} (the initial state must lie inside |x| < 0.4 m, |alpha| < 12 deg)"),
        })
    }
}
