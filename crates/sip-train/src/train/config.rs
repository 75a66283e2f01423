//! Training settings: every choice the paper leaves open is an explicit, documented field, and
//! [`TrainConfig::with_overrides`] is the one way settings from a file or from Python keywords
//! are laid over a preset.
//!
//! The settings in a `config.toml`:
//!
//! * top level: the run (`seed`, `algo`, `max_trials`), the network (`hidden`, `init`,
//!   `obs_scale`, `mean_scale`, `std_scale`, `std_floor`), the task (`dt`, `integrator`,
//!   `success_steps`, `reset_low`, `reset_high`, `curriculum_trials`) and the post-training tests
//!   (`eval_episodes`, `eval_seconds`, `tap_alpha_dot`);
//! * `[params]`: the nominal plant, every physical parameter (a lab with another pendulum, or the
//!   cart without its extra weight, trains for its own rig);
//! * `[upper]`: the double pendulum's joint and upper link (`pendulum = "double"`;
//!   [`sip_dynamics::dip::UpperLink`]);
//! * `[randomize]`, `[sensing]`, `[actuation]`, `[taps]`: the rig's imperfections
//!   ([`super::conditions`]);
//! * `[reward]`, `[gate]`: the physically based reward and the success gate;
//! * `[algo]`: the algorithm and its own settings, one tagged table ([`AlgoConfig`]: `name =
//!   "vpg"`, `"ppo"` or `"ars"` and that algorithm's keys; another algorithm's key is an error
//!   of the table itself). Files of the earlier form (`algo = "ppo"` and a `[vpg]`, `[ppo]`,
//!   `[ars]` table each) still read.

use crate::Error;
use crate::train::conditions::{ActuationConfig, GateConfig, RandomizeConfig, SensingConfig, TapsConfig};
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};
use sip_dynamics::{DisturbanceConfig, EnvConfig, Integrator, Params, RewardWeights, SamplePeriod, Task};
use sip_policy::{GaussianHead, InitScheme};

/// Named starting points for [`TrainConfig`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Preset {
    /// The robust recipe (sip's default): trained against the rig's imperfections with a
    /// physically based reward until a validation under those imperfections passes.
    #[default]
    Default,
    /// The previous default: the paper's VPG with output scaling in units of 10 V, the discount
    /// factor and restart rule chosen from `sip sweep`, on the nominal plant, to the paper's
    /// one-trial criterion. Its figures (docs/runs.md, the sweep table) stay reproducible.
    Nominal,
    /// The paper's literal reading: raw network outputs (mean and std in volts straight from the
    /// network, std starting near softplus(0) = 0.69 V), lr 0.01, no restarts, nominal plant,
    /// survival reward, the one-trial criterion.
    Paper,
    /// The learned swing-up (`task = "swingup"`): PPO on a 5-64-64-2 ReLU network of the full
    /// angle, 8 s episodes from near hanging under the rig's imperfections, until 100 fresh
    /// 15 s swing-ups all succeed three times in a row. Chosen by measurement (docs/baselines.md).
    SwingUp,
    /// One policy for the IP02 family: the robust recipe with the randomisation widened to
    /// cover Quanser's long and medium pendulums and the cart with and without its weight
    /// (`lp`, `mp` down to half, `m` to 0.55, `B_eq` to 0.75 of the paper's).
    Family,
    /// The double pendulum's balance (`pendulum = "double"`): ARS on a linear policy of the six
    /// states, against the double pendulum's `rig` scenario with its plants widened (parameters
    /// +-25 %, the three encoders and the 50 rad/s filter, one sample of delay, up to 0.5 V of
    /// play, random taps of up to 0.5 rad/s), with the robust recipe's reward, until 27 of 30
    /// fresh 30-second episodes survive with the cart within 80 mm RMS, in three validations in
    /// a row. Chosen by measurement (docs/double.md).
    Double,
    /// The double pendulum's swing-up (`pendulum = "double"`, `task = "swingup"`): the learned
    /// swing-up's recipe on both links (PPO on an 8-64-64-2 ReLU network of both links' sines
    /// and cosines, 15 s episodes from both hanging under the rig's imperfections, until 100
    /// fresh swing-ups all end upright), with the validations held to a third of the env-steps
    /// and a cap of 450 000 episodes (about 330 M training steps). Measured (docs/double.md).
    DoubleSwingUp,
}

impl Preset {
    /// Every preset.
    pub const ALL: [Preset; 7] = [
        Preset::Default,
        Preset::Nominal,
        Preset::Paper,
        Preset::SwingUp,
        Preset::Family,
        Preset::Double,
        Preset::DoubleSwingUp,
    ];

    /// The name on the command line, in files and in Python: `default`, `nominal`, `paper`,
    /// `swingup`, `family`, `double` or `double-swingup`.
    pub const fn name(self) -> &'static str {
        match self {
            Preset::Default => "default",
            Preset::Nominal => "nominal",
            Preset::Paper => "paper",
            Preset::SwingUp => "swingup",
            Preset::Family => "family",
            Preset::Double => "double",
            Preset::DoubleSwingUp => "double-swingup",
        }
    }

    /// The preset a run of `task` on `pendulum` starts from when none is named (`train --task
    /// swingup`, `--double`, both; `sip_py.train(task=..., pendulum=...)`): the task's own.
    pub fn default_for(task: Task, pendulum: Pendulum) -> Self {
        match (task, pendulum) {
            (Task::SwingUp, Pendulum::Double) => Preset::DoubleSwingUp,
            (Task::SwingUp, Pendulum::Single) => Preset::SwingUp,
            (Task::Balance, Pendulum::Double) => Preset::Double,
            (Task::Balance, Pendulum::Single) => Preset::Default,
        }
    }

    /// Inverse of [`Preset::name`].
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name() == s)
    }

    /// The preset's settings of each algorithm: what `--algo` (or `algo = "NAME"`) switches to.
    /// The robust presets (`default`, `family`) hold the settings measured best there for each
    /// algorithm (docs/robust.md): VPG batches of 8 episodes normalised together with a restart
    /// after 10 000 trials without progress, PPO a restart after 100 000 (2 of seeds 0-19
    /// collapsed without it), an entropy bonus of 0.01 and its validations held to a third of
    /// the env-steps (docs/beyond.md), ARS on the 4-64-2 network's mean made odd (its 32
    /// mirrored pairs of units, [`ArsPolicy::OddMlp`]); the swing-up's PPO is its own
    /// (docs/baselines.md); `paper` is VPG without restarts.
    pub fn algo(self, algo: Algo) -> AlgoConfig {
        match (self, algo) {
            (Preset::Default | Preset::Family | Preset::Double, Algo::Vpg) => AlgoConfig::Vpg(VpgConfig {
                lr: 3e-3,
                gamma: 0.99,
                batch_episodes: 8,
                normalize: Normalize::Batch,
                restart_after: 10_000,
                ..VpgConfig::default()
            }),
            (Preset::Default | Preset::Family | Preset::Double, Algo::Ppo) => AlgoConfig::Ppo(PpoConfig {
                entropy_coef: 0.01,
                restart_after: 100_000,
                validation_share: 1.0 / 3.0,
                ..PpoConfig::default()
            }),
            (Preset::Default | Preset::Family, Algo::Ars) => AlgoConfig::Ars(ArsConfig {
                policy: ArsPolicy::OddMlp,
                directions: 8,
                top: 4,
                step: 0.02,
                noise: 0.03,
                ..ArsConfig::default()
            }),
            (Preset::Double, Algo::Ars) => AlgoConfig::Ars(ArsConfig {
                policy: ArsPolicy::Linear,
                directions: 8,
                top: 4,
                step: 0.02,
                noise: 0.03,
                ..ArsConfig::default()
            }),
            (Preset::Paper, Algo::Vpg) => AlgoConfig::Vpg(VpgConfig { restart_after: 0, ..VpgConfig::default() }),
            // The double swing-up keeps the single's earlier rollouts and step size (32
            // environments, 3e-4: its figures were measured with them).
            (Preset::DoubleSwingUp, Algo::Ppo) => match Preset::SwingUp.algo(Algo::Ppo) {
                AlgoConfig::Ppo(p) => {
                    AlgoConfig::Ppo(PpoConfig { validation_share: 1.0 / 3.0, lr: 3e-4, n_envs: 32, ..p })
                }
                other => other,
            },
            // 16 environments at 6e-4: over seeds 0-19 a median 9.6 s to the gate against 32 at
            // 3e-4's 16.9 s, the held-out swing-ups the same (docs/baselines.md).
            (Preset::SwingUp, Algo::Ppo) => AlgoConfig::Ppo(PpoConfig {
                lr: 6e-4,
                lr_schedule: LrSchedule::Constant,
                gamma: 0.995,
                gae_lambda: 0.95,
                clip: 0.2,
                entropy_coef: 0.0,
                n_envs: 16,
                rollout_steps: 128,
                epochs: 5,
                minibatches: 32,
                max_grad_norm: 0.5,
                normalize_advantages: true,
                normalize_observations: false,
                ..PpoConfig::default()
            }),
            (_, a) => AlgoConfig::defaults(a),
        }
    }
}

/// The training algorithm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Algo {
    /// Vanilla Policy Gradient, the paper's Algorithm 1 ([`VpgConfig`]).
    #[default]
    Vpg,
    /// Proximal Policy Optimization with Generalized Advantage Estimation ([`PpoConfig`]).
    Ppo,
    /// Augmented Random Search, V2-t ([`ArsConfig`]).
    Ars,
}

impl Algo {
    /// Every algorithm.
    pub const ALL: [Algo; 3] = [Algo::Vpg, Algo::Ppo, Algo::Ars];

    /// `vpg`, `ppo` or `ars`.
    pub const fn name(self) -> &'static str {
        match self {
            Algo::Vpg => "vpg",
            Algo::Ppo => "ppo",
            Algo::Ars => "ars",
        }
    }

    /// Inverse of [`Algo::name`].
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|a| a.name() == s)
    }
}

/// How VPG weighs each step of an episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Normalize {
    /// The paper's: each episode's discounted returns normalised to zero mean and unit std on
    /// their own.
    #[default]
    Episode,
    /// The returns of the whole batch of episodes normalised together (REINFORCE with the
    /// batch mean as baseline): episodes that did better weigh more.
    Batch,
}

/// Vanilla Policy Gradient's own settings (`[algo]` with `name = "vpg"`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VpgConfig {
    /// Adam learning rate. Default 0.01 (the paper's).
    pub lr: f64,
    /// Discount factor gamma of the returns. Default 0.95 (from `sip sweep`).
    pub gamma: f64,
    /// Entropy bonus coefficient eps (a positive value raises the std). Default 0.
    pub entropy_coef: f64,
    /// Epsilon added to the std when normalising returns. Default 1e-8.
    pub norm_eps: f64,
    /// Episodes per update. Default 1 (the paper's).
    pub batch_episodes: u32,
    /// How returns are normalised. Default `episode` (the paper's).
    pub normalize: Normalize,
    /// Restart rule: re-initialise the network (and Adam) after this many trials without
    /// progress (a new longest episode, or a better gate result); 0 disables. Trials and steps
    /// count every restart. Default 200 (the paper's remark on unlucky initialisations; the
    /// default preset: 10 000).
    pub restart_after: u32,
    /// Extra trials after success at `polish_lr` (the paper's optional polishing); 0 disables.
    /// Default 0.
    pub polish_trials: u32,
    /// Learning rate of the polishing trials. Default 0.001.
    pub polish_lr: f64,
}

impl Default for VpgConfig {
    fn default() -> Self {
        Self {
            lr: 0.01,
            gamma: 0.95,
            entropy_coef: 0.0,
            norm_eps: 1e-8,
            batch_episodes: 1,
            normalize: Normalize::Episode,
            restart_after: 200,
            polish_trials: 0,
            polish_lr: 0.001,
        }
    }
}

impl VpgConfig {
    /// Check every setting; the error names it.
    pub fn validate(&self) -> Result<(), Error> {
        let bad = |f: &str, p: &str| Err(Error::config(format!("algo.{f}"), p));
        let finite_pos = |v: f64| v.is_finite() && v > 0.0;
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
        if !(1..=1024).contains(&self.batch_episodes) {
            return bad("batch_episodes", "must be in 1..=1024");
        }
        if !finite_pos(self.polish_lr) {
            return bad("polish_lr", "must be a finite number > 0");
        }
        Ok(())
    }
}

/// How PPO's learning rate changes over training.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LrSchedule {
    /// The same learning rate throughout.
    #[default]
    Constant,
    /// Linearly down to a tenth of it over `anneal_steps` environment steps, then constant.
    Linear,
}

/// PPO's own settings (`[algo]` with `name = "ppo"`): Schulman et al. 2017 (clipped surrogate) with GAE (Schulman et
/// al. 2016), a separate value network, minibatch Adam epochs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PpoConfig {
    /// Adam learning rate of both networks. Default 1e-3.
    pub lr: f64,
    /// The learning-rate schedule. Default constant.
    pub lr_schedule: LrSchedule,
    /// Environment steps of the linear schedule. Default 1e6.
    pub anneal_steps: u64,
    /// Discount factor. Default 0.99.
    pub gamma: f64,
    /// GAE's lambda, in [0, 1]. Default 0.95.
    pub gae_lambda: f64,
    /// Clip range of the probability ratio, in (0, 1). Default 0.2.
    pub clip: f64,
    /// Entropy bonus coefficient, >= 0. Default 0.
    pub entropy_coef: f64,
    /// Parallel environments of a rollout. Default 16.
    pub n_envs: u32,
    /// Steps per environment per rollout. Default 128.
    pub rollout_steps: u32,
    /// Passes over each rollout. Default 4.
    pub epochs: u32,
    /// Minibatches per pass; must divide `n_envs * rollout_steps`. Default 4.
    pub minibatches: u32,
    /// Largest global gradient norm of each network (clipped above it); 0 disables. Default 0.5.
    pub max_grad_norm: f64,
    /// Normalise advantages to zero mean and unit std within each minibatch. Default true.
    pub normalize_advantages: bool,
    /// Normalise observations by their running mean and std (folded into the saved policy's
    /// `obs_scale` and first-layer biases, so inference stays one function). Default true.
    pub normalize_observations: bool,
    /// Hidden units of the value network. Default 64.
    pub value_hidden: usize,
    /// Restart (fresh networks, optimisers and statistics) after this many trials without
    /// progress (no longer episode, no better validation), 0 = never. Default 0 (the robust
    /// preset: 100 000, which frees a run whose policy collapsed into short episodes).
    pub restart_after: u32,
    /// The largest share of the run's environment steps (training and validations) that the
    /// gate's validations may take: a rollout is not validated when its validation, at its
    /// longest, could take them past it, in [0, 1), 0 = no limit. Default 0 (the robust
    /// presets: 1/3).
    pub validation_share: f64,
    /// The scalar both networks train in: `f32` (the default: twice the vector width, and the
    /// saved weights are exactly the f32 inference's) or `f64` (the bits of the balance's runs
    /// before f32 became the default). The Gaussian head's terms are f64 either way.
    pub precision: Precision,
}

/// The scalar PPO trains its networks in (`algo.precision`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Precision {
    /// f32.
    #[default]
    F32,
    /// f64.
    F64,
}

impl Precision {
    /// Both, as `algo.precision` names them.
    pub const ALL: [Precision; 2] = [Precision::F32, Precision::F64];

    /// `f32` or `f64`.
    pub fn name(self) -> &'static str {
        match self {
            Precision::F32 => "f32",
            Precision::F64 => "f64",
        }
    }
}

impl Default for PpoConfig {
    fn default() -> Self {
        Self {
            lr: 1e-3,
            lr_schedule: LrSchedule::Constant,
            anneal_steps: 1_000_000,
            gamma: 0.99,
            gae_lambda: 0.95,
            clip: 0.2,
            entropy_coef: 0.0,
            n_envs: 16,
            rollout_steps: 128,
            epochs: 4,
            minibatches: 4,
            max_grad_norm: 0.5,
            normalize_advantages: true,
            normalize_observations: true,
            value_hidden: 64,
            restart_after: 0,
            validation_share: 0.0,
            precision: Precision::F32,
        }
    }
}

impl PpoConfig {
    /// The learning rate after `steps` environment steps (the schedule of `lr_schedule`).
    pub fn lr_at(&self, steps: u64) -> f64 {
        match self.lr_schedule {
            LrSchedule::Constant => self.lr,
            LrSchedule::Linear => self.lr * (1.0 - steps as f64 / self.anneal_steps as f64).max(0.1),
        }
    }

    /// Samples per rollout.
    pub fn batch(&self) -> u64 {
        self.n_envs as u64 * self.rollout_steps as u64
    }

    /// Check every setting; the error names it.
    pub fn validate(&self) -> Result<(), Error> {
        let bad = |f: &str, p: &str| Err(Error::config(format!("algo.{f}"), p));
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return bad("lr", "must be a finite number > 0");
        }
        if self.anneal_steps == 0 {
            return bad("anneal_steps", "must be >= 1");
        }
        if !(self.gamma.is_finite() && self.gamma > 0.0 && self.gamma <= 1.0) {
            return bad("gamma", "must be in (0, 1]");
        }
        if !(self.gae_lambda.is_finite() && (0.0..=1.0).contains(&self.gae_lambda)) {
            return bad("gae_lambda", "must be in [0, 1]");
        }
        if !(self.clip.is_finite() && self.clip > 0.0 && self.clip < 1.0) {
            return bad("clip", "must be in (0, 1)");
        }
        if !(self.entropy_coef.is_finite() && self.entropy_coef >= 0.0) {
            return bad("entropy_coef", "must be a finite number >= 0");
        }
        if !(1..=4096).contains(&self.n_envs) {
            return bad("n_envs", "must be in 1..=4096");
        }
        if !(1..=100_000).contains(&self.rollout_steps) {
            return bad("rollout_steps", "must be in 1..=100000");
        }
        if !(1..=100).contains(&self.epochs) {
            return bad("epochs", "must be in 1..=100");
        }
        if self.minibatches == 0 || !self.batch().is_multiple_of(self.minibatches as u64) {
            return bad("minibatches", "must be >= 1 and divide n_envs * rollout_steps");
        }
        if self.batch() > 4_000_000 {
            return bad("rollout_steps", "n_envs * rollout_steps must be at most 4e6");
        }
        if !(self.max_grad_norm.is_finite() && self.max_grad_norm >= 0.0) {
            return bad("max_grad_norm", "must be a finite number >= 0");
        }
        if !(1..=1024).contains(&self.value_hidden) {
            return bad("value_hidden", "must be in 1..=1024");
        }
        if !(self.validation_share.is_finite() && (0.0..1.0).contains(&self.validation_share)) {
            return bad("validation_share", "must be in [0, 1)");
        }
        Ok(())
    }
}

/// The policy ARS searches.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ArsPolicy {
    /// `u = mean_scale (m . (s - mu) / sigma + c)`: five numbers, saved as an exact 4-8-2 network.
    #[default]
    Linear,
    /// The 4-H-2 network's mean output (its `hidden` units).
    Mlp,
    /// The 4-H-2 network's mean output made odd, `mean(-s) = -mean(s)` (the plant's symmetry):
    /// `H/2` pairs of ReLU units, each pair one unit and its mirror image (input and output
    /// weights negated, the same bias), no output bias. Half the parameters of `mlp`, saved as
    /// the same network (docs/robust.md).
    OddMlp,
}

/// ARS's own settings (`[algo]` with `name = "ars"`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArsConfig {
    /// The policy searched. Default linear (the default preset: odd_mlp).
    pub policy: ArsPolicy,
    /// Directions per iteration (each tried with both signs). Default 1 (the default preset: 8).
    pub directions: u32,
    /// Best directions the update uses, at most `directions`. Default 1 (the default preset: 4).
    pub top: u32,
    /// Step size alpha. Default 0.1 (the default preset: 0.02).
    pub step: f64,
    /// Exploration noise nu of the perturbations. Default 0.3 (the default preset: 0.03).
    pub noise: f64,
    /// Normalise states by the running std of those visited (V2); before the first iteration,
    /// by the std of the reset distribution. Default true.
    pub normalize_states: bool,
    /// Also subtract the running mean of the visited states (the ARS paper's V2). Default false:
    /// the plant is symmetric about upright, so the true mean is the origin, and the mean of the
    /// first few failing episodes only biases the policy (on the paper's criterion, centring
    /// raised the median from 22 to over 50 trials; docs/beyond.md).
    pub center_states: bool,
}

impl Default for ArsConfig {
    fn default() -> Self {
        // Chosen on the paper's criterion over seeds 0-99 and checked on 100-199 (docs/runs.md).
        Self {
            policy: ArsPolicy::Linear,
            directions: 1,
            top: 1,
            step: 0.1,
            noise: 0.3,
            normalize_states: true,
            center_states: false,
        }
    }
}

impl ArsConfig {
    /// Check every setting; the error names it.
    pub fn validate(&self) -> Result<(), Error> {
        let bad = |f: &str, p: &str| Err(Error::config(format!("algo.{f}"), p));
        if !(1..=1024).contains(&self.directions) {
            return bad("directions", "must be in 1..=1024");
        }
        if !(1..=self.directions).contains(&self.top) {
            return bad("top", "must be in 1..=directions");
        }
        if !(self.step.is_finite() && self.step > 0.0) {
            return bad("step", "must be a finite number > 0");
        }
        if !(self.noise.is_finite() && self.noise > 0.0) {
            return bad("noise", "must be a finite number > 0");
        }
        Ok(())
    }
}

/// The algorithm of a run and its own settings: one tagged table, `[algo]` with `name` and that
/// algorithm's keys (a key of another algorithm is an unknown key of the table).
///
/// ```toml
/// [algo]
/// name = "ppo"
/// lr = 3e-4
/// n_envs = 32
/// ```
///
/// Files written before this table (`algo = "ppo"` at the top level with a `[vpg]`, `[ppo]`
/// and `[ars]` table) still read: [`TrainConfig::with_overrides`] takes the table of the named
/// algorithm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "name", rename_all = "snake_case")]
pub enum AlgoConfig {
    /// Vanilla Policy Gradient.
    Vpg(VpgConfig),
    /// PPO with GAE.
    Ppo(PpoConfig),
    /// Augmented Random Search.
    Ars(ArsConfig),
}

impl Default for AlgoConfig {
    fn default() -> Self {
        AlgoConfig::Vpg(VpgConfig::default())
    }
}

impl AlgoConfig {
    /// The algorithm's default settings.
    pub fn defaults(algo: Algo) -> Self {
        match algo {
            Algo::Vpg => AlgoConfig::Vpg(VpgConfig::default()),
            Algo::Ppo => AlgoConfig::Ppo(PpoConfig::default()),
            Algo::Ars => AlgoConfig::Ars(ArsConfig::default()),
        }
    }

    /// Which algorithm.
    pub const fn algo(&self) -> Algo {
        match self {
            AlgoConfig::Vpg(_) => Algo::Vpg,
            AlgoConfig::Ppo(_) => Algo::Ppo,
            AlgoConfig::Ars(_) => Algo::Ars,
        }
    }

    /// `vpg`, `ppo` or `ars`.
    pub const fn name(&self) -> &'static str {
        self.algo().name()
    }

    /// The learning rate (ARS: its step size).
    pub fn lr(&self) -> f64 {
        match self {
            AlgoConfig::Vpg(v) => v.lr,
            AlgoConfig::Ppo(p) => p.lr,
            AlgoConfig::Ars(a) => a.step,
        }
    }

    /// The discount factor (ARS: 1, it maximises the undiscounted return).
    pub fn gamma(&self) -> f64 {
        match self {
            AlgoConfig::Vpg(v) => v.gamma,
            AlgoConfig::Ppo(p) => p.gamma,
            AlgoConfig::Ars(_) => 1.0,
        }
    }

    /// Whether the algorithm discounts (`gamma` is one of its keys).
    pub const fn discounts(&self) -> bool {
        !matches!(self, AlgoConfig::Ars(_))
    }

    /// Check every setting; the error names it (`algo.KEY`).
    pub fn validate(&self) -> Result<(), Error> {
        match self {
            AlgoConfig::Vpg(v) => v.validate(),
            AlgoConfig::Ppo(p) => p.validate(),
            AlgoConfig::Ars(a) => a.validate(),
        }
    }

    /// The keys of the table (without `name`).
    pub fn keys(&self) -> Vec<String> {
        match serde_json::to_value(self) {
            Ok(Value::Object(m)) => m.into_iter().map(|(k, _)| k).filter(|k| k != "name").collect(),
            _ => Vec::new(),
        }
    }
}

/// The `family` preset's parameter ranges (factors of the paper's table): the medium pendulum
/// is 0.54 of the long one's `l_p` and 0.55 of its `M_p`, the cart alone 0.61 of the weighted
/// cart's mass and 0.80 of its `B_eq` (Quanser's `config_sp`, `config_ip02`); each range
/// reaches a little beyond. The other parameters keep the robust recipe's +-30 %.
pub const FAMILY_RANGES: [(&str, [f64; 2]); 4] =
    [("lp", [0.5, 1.1]), ("mp", [0.5, 1.1]), ("m", [0.55, 1.1]), ("beq", [0.75, 1.1])];

/// The length of the learned swing-up's training episodes, steps (8 s at 50 Hz; the gate and
/// the evaluations run whole 15 s episodes, [`sip_dynamics::SWING_UP_STEPS`]): a swing takes
/// about 3 s, and the rest of a 15 s episode is balance the value network bootstraps.
pub const SWING_UP_TRAINING_STEPS: u32 = 400;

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

/// The pendulum a run trains (`pendulum` in `config.toml`): the plant crate's own type.
pub use sip_dynamics::Pendulum;
/// The double pendulum's joint and upper link (`[upper]` in `config.toml`): the plant crate's
/// own type.
pub use sip_dynamics::dip::UpperLink;

fn is_default_upper(u: &UpperLink) -> bool {
    *u == UpperLink::default()
}

/// Settings of one training run. `Default` is [`Preset::Default`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Seed of the run: network initialisation, plants, initial states, noise and the gate's
    /// episodes all derive from it. Default 0.
    #[serde(with = "seed_serde")]
    pub seed: u64,
    /// The algorithm and its settings (`[algo]`, tagged by `name`). Default VPG with the
    /// paper's settings (the default preset: ARS; [`Preset::algo`]).
    pub algo: AlgoConfig,
    /// Trial cap (training episodes, restarts included); reaching it is a reported failure.
    /// Default 5000 (the default preset: 400 000; the swing-up's: 40 000).
    pub max_trials: u32,
    /// Training episodes are truncated after this many steps; with the paper's criterion
    /// (`gate.episodes = 0`) the first that lasts them ends training. Default 500 (10 s).
    pub success_steps: u32,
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
    /// The nominal plant: every physical parameter (`[params]`). Default the paper's table.
    pub params: Params,
    /// Step (control period) h, s, in [1e-6, 1]. Default the paper's 1/50 s (50 Hz).
    pub dt: SamplePeriod,
    /// Integration scheme of the plant. Default semi-implicit Euler.
    pub integrator: Integrator,
    /// Lower corner of the initial-state box (m, rad, m/s, rad/s). Default -0.05 each.
    pub reset_low: [f64; 4],
    /// Upper corner of the initial-state box. Default 0.05 each.
    pub reset_high: [f64; 4],
    /// Curriculum of initial states: over this many trials the reset box grows linearly from a
    /// fifth of its size to all of it; 0 disables (the full box from the start). Default 0.
    pub curriculum_trials: u32,
    /// Domain randomisation of the plant (`[randomize]`). Default off.
    pub randomize: RandomizeConfig,
    /// The observation model (`[sensing]`). Default perfect sensing.
    pub sensing: SensingConfig,
    /// Delay, play and voltage noise (`[actuation]`). Default none.
    pub actuation: ActuationConfig,
    /// Random taps during training (`[taps]`). Default none.
    pub taps: TapsConfig,
    /// The reward (`[reward]`). Default the paper's survival reward.
    pub reward: RewardWeights,
    /// The success gate (`[gate]`). Default the paper's one-trial criterion.
    pub gate: GateConfig,
    /// The task trained: `balance` (the paper's) or `swingup` (PPO on a full-angle network,
    /// the settings of `[swingup]`). Default `balance`.
    pub task: Task,
    /// The swing-up's network and starts (used when `task = "swingup"`).
    pub swingup: SwingUpConfig,
    /// The pendulum trained: `single` (the paper's IP02 pendulum) or `double` (a second link on
    /// the first, [`sip_dynamics::dip`]; the balance task). Default `single`.
    pub pendulum: Pendulum,
    /// The double pendulum's joint and upper link (`[upper]`, with `pendulum = "double"`; the
    /// cart and the lower link are `[params]`). Default [`UpperLink::default`]; written out only
    /// when it differs from it.
    #[serde(skip_serializing_if = "is_default_upper")]
    pub upper: UpperLink,
    /// Episodes of the post-training balance test. Default 20.
    pub eval_episodes: u32,
    /// Length of each balance-test episode, s. Default 300 (5 minutes).
    pub eval_seconds: f64,
    /// Angular-velocity jump of the tap test at 10 s, rad/s. Default 0.5.
    pub tap_alpha_dot: f64,
    /// The preset these settings were laid over (not written to files): a change of algorithm
    /// (`algo = "NAME"`, `--algo`, a sweep's `algos`) takes that algorithm's settings from it.
    #[serde(skip)]
    pub preset: Preset,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self::preset(Preset::Default)
    }
}

/// The longest episode the gate or the post-training test may ask for, in steps (about 20 days
/// of plant time at 50 Hz; minutes of compute).
pub const MAX_EPISODE_STEPS: f64 = 1e8;

/// Settings of files written before the `[vpg]` and `[reward]` tables: they still read.
const LEGACY_KEYS: [(&str, &str, &str); 8] = [
    ("lr", "vpg", "lr"),
    ("gamma", "vpg", "gamma"),
    ("entropy_coef", "vpg", "entropy_coef"),
    ("norm_eps", "vpg", "norm_eps"),
    ("restart_after", "vpg", "restart_after"),
    ("polish_trials", "vpg", "polish_trials"),
    ("polish_lr", "vpg", "polish_lr"),
    ("failure_reward", "reward", "failure"),
];

/// The leaves of `over` as (dotted path, value): tables of settings are walked into, so that
/// a partial table (`[randomize] lp = ...`, `[params] m = ...`) sets only what it names.
fn leaves(over: &Map<String, Value>, base: &Map<String, Value>, path: &str, out: &mut Vec<(String, Value)>) {
    for (key, value) in over {
        let name = if path.is_empty() { key.clone() } else { format!("{path}.{key}") };
        match (base.get(key), value) {
            (Some(Value::Object(b)), Value::Object(o)) => leaves(o, b, &name, out),
            _ => out.push((name, value.clone())),
        }
    }
}

/// Set the setting at dotted `path` in `root`; an unknown key is an error naming the path.
fn set_path(root: &mut Map<String, Value>, path: &str, value: Value) -> Result<(), Error> {
    let mut table = root;
    let mut parts = path.split('.').peekable();
    // `[randomize]` is a table by parameter name: a key it does not list yet is added (and
    // checked by name when the settings are validated).
    let open = |prefix: &str| prefix == "randomize";
    let mut prefix = String::new();
    while let Some(key) = parts.next() {
        let known = || table.keys().map(String::as_str).collect::<Vec<_>>().join(", ");
        let added = open(&prefix) && parts.peek().is_none();
        if !(table.contains_key(key) || added) {
            return Err(Error::config(path, format!("unknown setting (known here: {})", known())));
        }
        prefix = if prefix.is_empty() { key.to_string() } else { format!("{prefix}.{key}") };
        if parts.peek().is_none() {
            table.insert(key.to_string(), value);
            return Ok(());
        }
        table = match table.get_mut(key) {
            Some(Value::Object(t)) => t,
            _ => return Err(Error::config(path, "is not a table")),
        };
    }
    Ok(())
}

impl TrainConfig {
    /// The settings of a preset.
    pub fn preset(p: Preset) -> Self {
        let nominal = Self {
            seed: 0,
            algo: p.algo(Algo::Vpg),
            max_trials: 5000,
            success_steps: 500,
            hidden: 64,
            init: InitScheme::Glorot,
            obs_scale: [1.0; 4],
            mean_scale: 10.0,
            std_scale: 10.0,
            std_floor: 1e-3,
            params: Params::default(),
            dt: SamplePeriod::PAPER,
            integrator: Integrator::SemiImplicitEuler,
            reset_low: [-0.05; 4],
            reset_high: [0.05; 4],
            curriculum_trials: 0,
            randomize: RandomizeConfig::default(),
            sensing: SensingConfig::default(),
            actuation: ActuationConfig::default(),
            taps: TapsConfig::default(),
            reward: RewardWeights::default(),
            gate: GateConfig::default(),
            task: Task::Balance,
            swingup: SwingUpConfig::default(),
            pendulum: Pendulum::Single,
            upper: UpperLink::default(),
            eval_episodes: 20,
            eval_seconds: 300.0,
            tap_alpha_dot: 0.5,
            preset: p,
        };
        match p {
            Preset::Nominal => nominal,
            Preset::Paper => Self { mean_scale: 1.0, std_scale: 1.0, ..nominal },
            Preset::Default => Self::robust(nominal),
            Preset::SwingUp => Self::swing_up(nominal),
            Preset::Double => Self::double(nominal),
            // `swing_up` takes this preset's PPO. The double pendulum keeps whole 15 s episodes
            // and one confirmation (its figures were measured with them).
            Preset::DoubleSwingUp => {
                let single = Self::swing_up(nominal);
                let gate = GateConfig { confirm: 1, ..single.gate };
                Self {
                    pendulum: Pendulum::Double,
                    max_trials: 450_000,
                    success_steps: sip_dynamics::SWING_UP_STEPS,
                    gate,
                    ..single
                }
            }
            Preset::Family => {
                let mut cfg = Self::robust(nominal);
                for (name, range) in FAMILY_RANGES {
                    cfg.randomize.0.insert(name.to_string(), range);
                }
                cfg
            }
        }
    }

    /// The double pendulum's balance on top of the robust recipe (docs/double.md): the
    /// [`Preset::Double`] conditions, ARS on a linear policy, the gate of 27 of 30 three times.
    fn double(base: Self) -> Self {
        let robust = Self::robust(base);
        Self {
            // The discrete LQR keeps 85-95 % of the `rig` scenario's episodes up and its cart at
            // about 75 mm RMS: 30 of 30 is luck on this plant, 27 of 30 in three fresh
            // validations in a row is a measure.
            gate: GateConfig { min_survival: 0.9, confirm: 2, max_rms_x_m: 0.08, ..robust.gate },
            pendulum: Pendulum::Double,
            algo: robust.preset.algo(Algo::Ars),
            // +-25 %: between `rig`'s +-20 % and `plants`' +-30 % (at +-20 % the policies kept
            // fewer `rig` episodes than the LQR, at +-30 % they spent more voltage under noise).
            randomize: RandomizeConfig::uncertain(0.25),
            actuation: ActuationConfig { delay_steps: 1, play_volts: [0.0, 0.5], ..ActuationConfig::default() },
            taps: TapsConfig { rate_hz: 0.25, max_alpha_dot: 0.5 },
            ..robust
        }
    }

    /// The learned swing-up's recipe on top of `base` (docs/baselines.md): PPO with GAE on the
    /// 5-64-64-2 ReLU network of `[swingup]`, 16 environments of 8 s episodes from near
    /// hanging (truncated there, the value bootstrapped) under the rig's imperfections (plants
    /// within +-10 %, encoder counts with position noise and the 50 rad/s velocity filter, one
    /// sample of delay, up to 0.6 V of motor play; measurement and delay paired in turn with
    /// exact ones) on a 0.32 m track, the upright reward with small penalties on the cart's
    /// position and the voltage and one for leaving the track, a long horizon (gamma 0.995), 5
    /// epochs of 32 minibatches at 6e-4, until 100 fresh 15 s near-hanging starts under those
    /// conditions all swing up, three validations in a row. (The 8 s episodes: over seeds 0-19
    /// 1.17 M training steps to the gate at the median against 2.08 M with 15 s ones; the third
    /// validation keeps the held-out swing-ups where the 15 s episodes had them.)
    fn swing_up(base: Self) -> Self {
        Self {
            task: Task::SwingUp,
            algo: base.preset.algo(Algo::Ppo),
            success_steps: SWING_UP_TRAINING_STEPS,
            max_trials: 40_000,
            mean_scale: 10.0,
            std_scale: 3.0,
            std_floor: 0.05,
            randomize: RandomizeConfig::uncertain(0.1),
            sensing: SensingConfig { noise: [5e-4, 2e-3], ..SensingConfig::rig() },
            actuation: ActuationConfig { delay_steps: 1, play_volts: [0.0, 0.6], ..ActuationConfig::default() },
            reward: RewardWeights { alive: 1.0, failure: -1.0, x: 0.1, volts: 0.05, ..RewardWeights::default() },
            gate: GateConfig {
                episodes: 100,
                seconds: 15.0,
                min_survival: 1.0,
                every: 1,
                max_rms_x_m: 0.0,
                confirm: 2,
            },
            eval_episodes: 50,
            ..base
        }
    }

    /// The robust recipe on top of `base` (docs/robust.md): ARS on the
    /// 4-64-2 network's mean, against every imperfection at once (parameters +-30 %, encoders
    /// and the 50 rad/s filter, one sample of delay, up to 1 V of play, random taps), with a
    /// physically based reward, until 30 fresh 30-second validations all survive with the cart
    /// within 40 mm RMS. Chosen by measurement (docs/robust.md); [`Preset::algo`] holds the
    /// robust settings measured best for the other algorithms. The cap of 400 000 trials is what PPO
    /// needs here (its trials are every episode of 16 environments, most of them short while
    /// it learns; the slowest of seeds 0-19 passed after 333 456); VPG restarts after 10 000
    /// trials without progress (a new longest episode or a validation with more survivors),
    /// which frees the runs whose policy collapsed into short episodes (5 of seeds 0-19
    /// without it), and PPO after 100 000 (2 of seeds 0-19 collapsed without it).
    fn robust(base: Self) -> Self {
        Self {
            algo: base.preset.algo(Algo::Ars),
            randomize: RandomizeConfig::uncertain(0.3),
            sensing: SensingConfig::rig(),
            actuation: ActuationConfig { delay_steps: 1, play_volts: [0.0, 1.0], ..ActuationConfig::default() },
            taps: TapsConfig { rate_hz: 0.25, max_alpha_dot: 0.8 },
            reward: RewardWeights { x: 0.9, volts: 0.05, ..RewardWeights::default() },
            gate: GateConfig {
                episodes: 30,
                seconds: 30.0,
                min_survival: 1.0,
                every: 1,
                max_rms_x_m: 0.04,
                confirm: 0,
            },
            std_scale: 3.0,
            max_trials: 400_000,
            ..base
        }
    }

    /// The active algorithm's learning rate (ARS: its step size).
    pub fn lr(&self) -> f64 {
        self.algo.lr()
    }

    /// The active algorithm's discount factor (ARS: 1, it does not discount).
    pub fn gamma(&self) -> f64 {
        self.algo.gamma()
    }

    /// `self` with the active algorithm's learning rate and discount factor set (a cell of
    /// `sip sweep`).
    pub fn with_lr_gamma(&self, lr: f64, gamma: f64) -> Self {
        let mut c = self.clone();
        match &mut c.algo {
            AlgoConfig::Vpg(v) => (v.lr, v.gamma) = (lr, gamma),
            AlgoConfig::Ppo(p) => (p.lr, p.gamma) = (lr, gamma),
            AlgoConfig::Ars(a) => a.step = lr,
        }
        c
    }

    /// `self` run by `algo`: unchanged if it is the run's algorithm already, else with the
    /// preset's settings of `algo` ([`Preset::algo`]).
    pub fn with_algo(&self, algo: Algo) -> Self {
        Self { algo: self.algo_for(algo), ..self.clone() }
    }

    /// The settings `algo` runs with here: the run's own if it is the run's algorithm, else the
    /// preset's ([`Preset::algo`]).
    fn algo_for(&self, algo: Algo) -> AlgoConfig {
        if self.algo.algo() == algo { self.algo } else { self.preset.algo(algo) }
    }

    /// The settings of PPO when it is the run's algorithm.
    pub fn ppo(&self) -> Option<&PpoConfig> {
        match &self.algo {
            AlgoConfig::Ppo(p) => Some(p),
            _ => None,
        }
    }

    /// The policy's Gaussian head (`mean_scale`, `std_scale`, `std_floor`).
    pub fn head(&self) -> GaussianHead {
        GaussianHead { mean_scale: self.mean_scale, std_scale: self.std_scale, std_floor: self.std_floor }
    }

    /// The nominal environment: the plant of `[params]` at `dt` with this reset box and
    /// integrator, episodes truncated at `success_steps`, none of the imperfections (the
    /// post-training tests and `sip eval` start from it).
    pub fn nominal_env(&self) -> EnvConfig {
        EnvConfig {
            task: self.task,
            params: self.params,
            integrator: self.integrator,
            dt: self.dt,
            max_steps: self.success_steps,
            reset_low: self.reset_low,
            reset_high: self.reset_high,
            ..EnvConfig::default()
        }
    }

    /// The training environment: [`TrainConfig::nominal_env`] with the rig's imperfections of
    /// `[randomize]`, `[sensing]`, `[actuation]` and `[taps]` (what the gate validates under too).
    pub fn env_config(&self) -> EnvConfig {
        EnvConfig {
            action_delay: self.actuation.delay_steps,
            sensor: self.sensing.sensor(),
            disturbance: DisturbanceConfig {
                random_taps: self.taps.random_taps(),
                voltage_noise_std: self.actuation.voltage_noise_std,
                period_jitter: self.actuation.period_jitter,
                ..DisturbanceConfig::default()
            },
            randomization: self.randomize.randomization(self.actuation.play_volts),
            reward: self.reward,
            ..self.nominal_env()
        }
    }

    /// True when the plant is trained without any of the rig's imperfections.
    pub fn is_nominal(&self) -> bool {
        self.env_config().is_nominal()
    }

    /// `self` with `overrides` laid over it: each key is a setting (its name in `config.toml`),
    /// each value its new value; a table (e.g. `randomize`, `params`) merges key by key. The one
    /// merge behind `train --config FILE` (TOML, converted to JSON values) and
    /// `sip_py.train(**keywords)`. An unknown key or a value of the wrong type is an error naming
    /// the key; the result is validated. The top-level VPG keys of files written before the
    /// `[vpg]` table (`lr`, `gamma`, ...) and `failure_reward` still read, and so do the tables
    /// of the form before `[algo]` (see [`AlgoConfig`]).
    pub fn with_overrides(&self, overrides: &Map<String, Value>) -> Result<Self, Error> {
        let mut over = overrides.clone();
        for (old, table, key) in LEGACY_KEYS {
            if let Some(v) = over.remove(old) {
                let t = over.entry(table).or_insert_with(|| Value::Object(Map::new()));
                if let Value::Object(t) = t {
                    t.entry(key).or_insert(v);
                }
            }
        }
        let algo = self.algo_override(&mut over)?;
        let mut merged = serde_json::to_value(self).map_err(|e| Error::config("(settings)", e.to_string()))?;
        let Some(base) = merged.as_object_mut() else {
            return Err(Error::config("(settings)", "internal: settings are not a table"));
        };
        base.insert("algo".into(), serde_json::to_value(algo).map_err(|e| Error::config("algo", e.to_string()))?);
        // Written out only where it is not the default, but always a setting.
        base.insert(
            "upper".into(),
            serde_json::to_value(self.upper).map_err(|e| Error::config("upper", e.to_string()))?,
        );
        let mut todo = Vec::new();
        leaves(&over, base, "", &mut todo);
        let paths: Vec<String> = todo.iter().map(|(p, _)| p.clone()).collect();
        // Setting by setting, so that a value of the wrong type is named by its path.
        for (path, value) in todo {
            set_path(base, &path, value)?;
            if let Err(e) = serde_json::from_value::<TrainConfig>(Value::Object(base.clone())) {
                return Err(Error::config(path, e.to_string()));
            }
        }
        let mut cfg: TrainConfig =
            serde_json::from_value(merged).map_err(|e| Error::config("(settings)", e.to_string()))?;
        cfg.preset = self.preset;
        if cfg.swingup != self.swingup && cfg.task != Task::SwingUp {
            let field = paths.iter().find(|p| p.starts_with("swingup")).cloned().unwrap_or("swingup".into());
            return Err(Error::config(field, "belongs to task swingup, but this run's task is balance"));
        }
        cfg.validate()?;
        Ok(cfg)
    }

    /// The `[algo]` table that `over` asks for, taken out of `over`: `algo` as a table (its
    /// `name`, or the run's algorithm, and keys of that algorithm) or as a bare name. A change
    /// of algorithm starts from the preset's settings of the new one ([`Preset::algo`]); the
    /// run's algorithm keeps its own. The form before `[algo]` reads too: `algo = "NAME"` with a
    /// table named after an algorithm (`[ppo]`, the `ppo={...}` keyword of `sip_py`, `--set
    /// ppo.clip=0.1`) sets that algorithm's keys when it is the run's; a table of another
    /// algorithm is an error, except in a file that has all three (as sip wrote them, where the
    /// others had no effect and are ignored).
    fn algo_override(&self, over: &mut Map<String, Value>) -> Result<AlgoConfig, Error> {
        let algo_named = |field: &str, v: &Value| match v.as_str().and_then(Algo::from_name) {
            Some(a) => Ok(a),
            None => Err(Error::config(field, format!("must be vpg, ppo or ars, not {v}"))),
        };
        let (algo, table) = match over.remove("algo") {
            None => (self.algo.algo(), Map::new()),
            Some(Value::Object(mut t)) => match t.remove("name") {
                None => (self.algo.algo(), t),
                Some(n) => (algo_named("algo.name", &n)?, t),
            },
            Some(v @ Value::String(_)) => (algo_named("algo", &v)?, Map::new()),
            Some(v) => return Err(Error::config("algo", format!("must be a table or an algorithm's name, not {v}"))),
        };
        let mut legacy = Vec::new();
        for a in Algo::ALL {
            match over.remove(a.name()) {
                None => {}
                Some(Value::Object(t)) => legacy.push((a, t)),
                Some(_) => return Err(Error::config(a.name(), "is not a table")),
            }
        }
        let start = self.algo_for(algo);
        let Ok(Value::Object(mut out)) = serde_json::to_value(start) else {
            return Err(Error::config("algo", "internal: the settings are not a table"));
        };
        let whole_old_file = legacy.len() == Algo::ALL.len();
        let named = legacy.into_iter().map(|(a, t)| (a.name().to_string(), a, t));
        for (prefix, a, t) in named.chain([("algo".to_string(), algo, table)]) {
            if a != algo {
                if whole_old_file {
                    continue;
                }
                let key = t.keys().next().map_or(prefix.clone(), |k| format!("{prefix}.{k}"));
                return Err(Error::config(
                    key,
                    format!("belongs to algo {}, but this run's algo is {}", a.name(), algo.name()),
                ));
            }
            for (k, v) in t {
                let field = format!("{prefix}.{k}");
                if k == "name" || !out.contains_key(&k) {
                    return Err(Error::config(
                        field,
                        format!("is not a setting of {} (its settings: {})", algo.name(), start.keys().join(", ")),
                    ));
                }
                let mut trial = out.clone();
                trial.insert(k.clone(), v.clone());
                if let Err(e) = serde_json::from_value::<AlgoConfig>(Value::Object(trial)) {
                    return Err(Error::config(field, e.to_string()));
                }
                out.insert(k, v);
            }
        }
        serde_json::from_value(Value::Object(out)).map_err(|e| Error::config("algo", e.to_string()))
    }

    /// The path of the active algorithm's learning rate (`algo.lr`; ARS: `algo.step`).
    pub fn lr_path(&self) -> &'static str {
        match self.algo {
            AlgoConfig::Ars(_) => "algo.step",
            AlgoConfig::Vpg(_) | AlgoConfig::Ppo(_) => "algo.lr",
        }
    }

    /// The path of the active algorithm's discount factor (`None` for ARS, which does not
    /// discount).
    pub fn gamma_path(&self) -> Option<&'static str> {
        self.algo.discounts().then_some("algo.gamma")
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
        if !(1..=sip_policy::net::MAX_WIDTH).contains(&self.hidden) {
            return bad("hidden", &format!("must be in 1..={} units", sip_policy::net::MAX_WIDTH));
        }
        if !self.obs_scale.iter().all(|v| v.is_finite() && *v > 0.0 && *v <= 1e6) {
            return bad("obs_scale", "each must be in (0, 1e6] (a 0 would blind the network to a feature)");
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
        if self.eval_episodes == 0 {
            return bad("eval_episodes", "must be >= 1");
        }
        if !(finite_pos(self.eval_seconds) && self.eval_seconds <= 86_400.0) {
            return bad("eval_seconds", "must be in (0, 86400]");
        }
        if !self.tap_alpha_dot.is_finite() {
            return bad("tap_alpha_dot", "must be finite");
        }
        self.algo.validate()?;
        if let Err(e) = self.upper.validate() {
            let field = match e {
                sip_dynamics::Error::InvalidParameter { field } => field,
                _ => "",
            };
            return Err(Error::config(
                format!("upper.{field}"),
                "must be finite, joint_at, m2 and l2 positive, joint_mass and b2 >= 0",
            ));
        }
        if self.pendulum == Pendulum::Single && self.upper != UpperLink::default() {
            return bad("upper", "belongs to the double pendulum (pendulum = \"double\")");
        }
        if self.pendulum == Pendulum::Double {
            if self.task == Task::SwingUp && self.swingup.spread_starts != 0.0 {
                return bad(
                    "swingup.spread_starts",
                    "is not used by the double pendulum's swing-up (its episodes start near hanging; set 0)",
                );
            }
            if self.curriculum_trials != 0 {
                return bad("curriculum_trials", "is not used by the double pendulum (set 0)");
            }
            if self.obs_scale != [1.0; 4] {
                return bad("obs_scale", "is not used by the double pendulum (its six states go in unscaled)");
            }
        }
        if self.task == Task::SwingUp {
            self.swingup.validate()?;
            let Some(ppo) = self.ppo() else {
                return bad("algo", "the swing-up is trained by ppo (task = \"swingup\" needs algo = \"ppo\")");
            };
            if self.reward.alpha != 0.0 {
                return bad("reward.alpha", "has no meaning for the swing-up (its reward pays (1 + cos alpha) / 2)");
            }
            if ppo.normalize_observations {
                return bad(
                    "algo.normalize_observations",
                    "is not used by the swing-up (its features are scaled by swingup.obs_scale)",
                );
            }
            if self.gate.episodes == 0 {
                return bad("gate.episodes", "must be >= 1 for the swing-up (it has no one-trial criterion)");
            }
            if self.gate.seconds < 3.0 {
                return bad("gate.seconds", "must be >= 3 s for the swing-up (success is judged on the last 3 s)");
            }
            if self.gate.max_rms_x_m != 0.0 {
                return bad("gate.max_rms_x_m", "is not used by the swing-up (set 0)");
            }
        }
        self.randomize.validate()?;
        self.gate.validate()?;
        let [lo, hi] = self.actuation.play_volts;
        if !(lo.is_finite() && hi.is_finite() && lo >= 0.0 && lo <= hi && hi <= 10.0) {
            return bad("actuation.play_volts", "must be [lo, hi] with 0 <= lo <= hi <= 10 V");
        }
        let n = self.sensing.noise;
        if !n.iter().all(|v| v.is_finite() && *v >= 0.0) {
            return bad("sensing.noise", "must be finite and >= 0");
        }
        let wc = self.sensing.velocity_filter_rad_s;
        if !(wc.is_finite() && wc >= 0.0) {
            return bad("sensing.velocity_filter_rad_s", "must be finite and >= 0 (0: true velocities)");
        }
        let t = self.taps;
        if !(t.rate_hz.is_finite() && t.rate_hz >= 0.0 && t.max_alpha_dot.is_finite() && t.max_alpha_dot >= 0.0) {
            return bad("taps", "rate_hz and max_alpha_dot must be finite and >= 0");
        }
        // The plant itself: parameters, dt, the reset box inside the failure limits, delay,
        // sensing, taps; the environment names the field in its own terms.
        self.env_config().validate().map_err(|e| match e {
            sip_dynamics::Error::InvalidParameter { field } => Error::config(format!("params.{field}"), e.to_string()),
            sip_dynamics::Error::InvalidConfig { field, problem } => {
                let name = match field {
                    "action_delay" => "actuation.delay_steps",
                    "sensor.velocity.cutoff_rad_s" => "sensing.velocity_filter_rad_s",
                    "sensor.noise_std" => "sensing.noise",
                    "disturbance.voltage_noise_std" => "actuation.voltage_noise_std",
                    "disturbance.period_jitter" => "actuation.period_jitter",
                    f if f.starts_with("disturbance.random_taps") => "taps",
                    "randomization.play_volts" => "actuation.play_volts",
                    f if f.starts_with("randomization") => "randomize",
                    "reset_low/reset_high" => "reset_low/reset_high",
                    other => other,
                };
                Error::config(name, problem)
            }
            other => Error::config("(plant)", other.to_string()),
        })?;
        // Episodes a run can finish: the gate's and the post-training test's, in steps of dt.
        for (field, seconds) in [("gate.seconds", self.gate.seconds), ("eval_seconds", self.eval_seconds)] {
            if seconds / self.dt.seconds() > MAX_EPISODE_STEPS {
                return bad(
                    field,
                    &format!(
                        "{seconds} s at dt = {:e} s is more than {MAX_EPISODE_STEPS:e} steps an episode",
                        self.dt.seconds()
                    ),
                );
            }
        }
        Ok(())
    }
}

/// The hidden layers' activation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HiddenActivation {
    /// `tanh` (smooth, as SB3's `MlpPolicy`; about three times slower to train here).
    Tanh,
    /// `max(0, v)` (the default).
    Relu,
}

impl HiddenActivation {
    pub fn activation(self) -> sip_policy::net::Activation {
        match self {
            HiddenActivation::Tanh => sip_policy::net::Activation::Tanh,
            HiddenActivation::Relu => sip_policy::net::Activation::Relu,
        }
    }
}

/// The swing-up's own settings (`[swingup]`). `Default` is the setting chosen by measurement
/// (docs/baselines.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SwingUpConfig {
    /// Hidden layer widths of the policy and of the value network, units (1 to 7 layers, each
    /// 1..=256). Default `[64, 64]`.
    pub hidden: Vec<usize>,
    /// Hidden activation, `relu` or `tanh`. Default `relu`.
    pub activation: HiddenActivation,
    /// Multiplies each feature `[x, sin alpha, cos alpha, x_dot, alpha_dot]` before the first
    /// layer (the weight file's `obs_scale`): 1/m, 1, 1, s/m, s/rad. Default
    /// `[2.5, 1, 1, 0.5, 0.1]` (each feature of order 1 over a swing).
    pub obs_scale: [f64; 5],
    /// Fraction of training episodes that start from a random point of the circle (angle
    /// uniform, `alpha_dot` within +-2 rad/s, the cart within +-0.1 m at rest) instead of near
    /// hanging (a common curriculum). The gate and every evaluation start near hanging. Default
    /// 0: measured, half the episodes from the circle kept the policy from ever learning to
    /// start the swing from rest (0 of 20 gate swing-ups after 2.2 M steps, against 20 of 20
    /// after 1.5 M without).
    pub spread_starts: f64,
    /// Half-length of the track in training and in the gate, m: leaving it ends the episode as
    /// a failure. Shorter than the plant's 0.4 m so that the policy keeps inside the rig's
    /// swing-up soft limit (0.36 m, `sip deploy --task swingup`) with a margin; every
    /// evaluation judges it on the full track. Default 0.32.
    pub track_m: f64,
    /// The environments (and the gate's episodes) cycle through the four pairings of the
    /// measurement (`[sensing]`'s, or the exact state) and the actuation delay
    /// (`[actuation]`'s, or none): the policy learns to swing up under each, so that it comes
    /// to rely neither on the filter's lag nor on the delay. Default true.
    pub mixed_sensing: bool,
}

impl Default for SwingUpConfig {
    fn default() -> Self {
        Self {
            hidden: vec![64, 64],
            activation: HiddenActivation::Relu,
            obs_scale: [2.5, 1.0, 1.0, 0.5, 0.1],
            spread_starts: 0.0,
            track_m: 0.32,
            mixed_sensing: true,
        }
    }
}

impl SwingUpConfig {
    /// Check the settings; the error names the first bad one.
    pub fn validate(&self) -> Result<(), Error> {
        let max_hidden = sip_policy::net::MAX_LAYERS - 1;
        if self.hidden.is_empty() || self.hidden.len() > max_hidden {
            return Err(Error::config("swingup.hidden", format!("must list 1 to {max_hidden} layer widths")));
        }
        if !self.hidden.iter().all(|w| (1..=sip_policy::net::MAX_WIDTH).contains(w)) {
            return Err(Error::config(
                "swingup.hidden",
                format!("every width must be in 1..={}", sip_policy::net::MAX_WIDTH),
            ));
        }
        if !self.obs_scale.iter().all(|v| v.is_finite() && *v > 0.0 && *v <= 1e6) {
            return Err(Error::config(
                "swingup.obs_scale",
                "each must be in (0, 1e6] (a 0 would blind the network to a feature)",
            ));
        }
        if !(self.spread_starts.is_finite() && (0.0..=1.0).contains(&self.spread_starts)) {
            return Err(Error::config("swingup.spread_starts", "must be in [0, 1]"));
        }
        if !(self.track_m.is_finite() && self.track_m > 0.1 && self.track_m <= 0.4) {
            return Err(Error::config("swingup.track_m", "must be in (0.1, 0.4] m"));
        }
        Ok(())
    }
}
