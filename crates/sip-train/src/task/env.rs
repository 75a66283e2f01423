//! The plant a task's environments simulate, either pendulum's, as the learners (VPG's episode,
//! PPO's lanes, ARS's rollouts) and the gate take it: [`PlantConfig`] is what a task asks for,
//! [`TrainEnv`] the environment built from it, its observation the first `state_len` entries of
//! a buffer of [`MAX_STATE`].

use crate::Error;
use sip_dynamics::dip::DipState;
use sip_dynamics::dip_env::{DipEnv, DipEnvConfig};
use sip_dynamics::{Env, EnvConfig, RewardWeights, SamplePeriod, State};

/// The longest state of any plant (the double pendulum's six).
pub const MAX_STATE: usize = 6;

/// The environment a task trains or validates on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PlantConfig {
    /// The single pendulum.
    Single(EnvConfig),
    /// The double pendulum.
    Double(DipEnvConfig),
}

impl PlantConfig {
    /// The same environment without truncation (the gate counts its own steps).
    pub fn untruncated(self) -> Self {
        match self {
            PlantConfig::Single(c) => PlantConfig::Single(EnvConfig { max_steps: 0, ..c }),
            PlantConfig::Double(c) => PlantConfig::Double(DipEnvConfig { max_steps: 0, ..c }),
        }
    }

    /// The length of the plant's state (and observation).
    pub fn state_len(&self) -> usize {
        match self {
            PlantConfig::Single(_) => 4,
            PlantConfig::Double(_) => 6,
        }
    }

    /// The reset box's corners, in the plant's state order.
    pub fn reset_box(&self) -> (Vec<f64>, Vec<f64>) {
        match self {
            PlantConfig::Single(c) => (c.reset_low.to_vec(), c.reset_high.to_vec()),
            PlantConfig::Double(c) => (c.reset_low.to_vec(), c.reset_high.to_vec()),
        }
    }

    /// The sample period.
    pub fn dt(&self) -> SamplePeriod {
        match self {
            PlantConfig::Single(c) => c.dt,
            PlantConfig::Double(c) => c.dt,
        }
    }
}

/// What one [`TrainEnv::step`] did (its observation is written into the caller's buffer).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stepped {
    /// The pendulum fell or the cart left the track.
    pub terminated: bool,
    /// The step limit ended the episode.
    pub truncated: bool,
    /// The voltage applied, V.
    pub voltage: f64,
    /// The step's reward.
    pub reward: f64,
}

/// An environment of either plant.
#[expect(
    clippy::large_enum_variant,
    reason = "both plants take over a kilobyte; a box would add an indirection to every step for a fifth of it"
)]
#[derive(Debug, Clone)]
pub enum TrainEnv {
    /// The single pendulum.
    Single(Env),
    /// The double pendulum.
    Double(DipEnv),
}

impl TrainEnv {
    /// The environment of `cfg` seeded `seed` (reset there).
    pub fn new(cfg: &PlantConfig, seed: u64) -> Result<Self, Error> {
        Ok(match cfg {
            PlantConfig::Single(c) => TrainEnv::Single(Env::new(*c, seed)?),
            PlantConfig::Double(c) => TrainEnv::Double(DipEnv::new(*c, seed)?),
        })
    }

    /// A training episode's start: on the single pendulum, `start` moves the reset's draw (the
    /// task's start: a curriculum), on the double the reset's draw stands. The first
    /// observation goes into `obs[..state_len]`.
    pub fn begin(
        &mut self,
        start: impl FnOnce(&mut Env, State) -> Result<State, Error>,
        obs: &mut [f64; MAX_STATE],
    ) -> Result<(), Error> {
        match self {
            TrainEnv::Single(env) => {
                let first = env.observation();
                obs[..4].copy_from_slice(&start(env, first)?.to_array());
            }
            TrainEnv::Double(env) => obs.copy_from_slice(&env.observation().to_array()),
        }
        Ok(())
    }

    /// Start the next episode: a fresh draw of the reset distribution (the plant's too), then
    /// as [`TrainEnv::begin`].
    pub fn restart(
        &mut self,
        start: impl FnOnce(&mut Env, State) -> Result<State, Error>,
        obs: &mut [f64; MAX_STATE],
    ) -> Result<(), Error> {
        // A reset leaves its draw as the observation `begin` reads.
        match self {
            TrainEnv::Single(env) => _ = env.reset(None),
            TrainEnv::Double(env) => _ = env.reset(None),
        }
        self.begin(start, obs)
    }

    /// Apply `volts` for one step; the observation after it goes into `obs[..state_len]`.
    #[inline]
    /// The single pendulum's reward is its task's terms of `reward`; the double's is its
    /// configuration's.
    pub fn step(&mut self, volts: f64, reward: &RewardWeights, obs: &mut [f64; MAX_STATE]) -> Result<Stepped, Error> {
        match self {
            TrainEnv::Single(env) => {
                let step = env.step(volts)?;
                let c = env.config();
                let reward = c.task.reward(reward, &step.state, step.voltage, step.terminated, &c.limits());
                obs[..4].copy_from_slice(&step.obs.to_array());
                Ok(Stepped { terminated: step.terminated, truncated: step.truncated, voltage: step.voltage, reward })
            }
            TrainEnv::Double(env) => {
                let step = env.step(volts)?;
                obs.copy_from_slice(&step.obs.to_array());
                Ok(Stepped {
                    terminated: step.terminated,
                    truncated: step.truncated,
                    voltage: step.voltage,
                    reward: step.reward,
                })
            }
        }
    }

    /// Steps taken in the episode.
    pub fn steps(&self) -> u32 {
        match self {
            TrainEnv::Single(env) => env.steps(),
            TrainEnv::Double(env) => env.steps(),
        }
    }
}

/// What the gate reads of a plant's true state: the cart's position (for its RMS) and the
/// angle its success rule follows (the single pendulum's; the double's link farther from
/// upright).
pub trait Tilt: Copy {
    /// Cart position, m.
    fn cart(&self) -> f64;
    /// The angle judged, rad.
    fn tilt(&self) -> f64;
}

impl Tilt for State {
    #[inline]
    fn cart(&self) -> f64 {
        self.x
    }
    #[inline]
    fn tilt(&self) -> f64 {
        self.alpha
    }
}

impl Tilt for DipState {
    #[inline]
    fn cart(&self) -> f64 {
        self.x
    }
    #[inline]
    fn tilt(&self) -> f64 {
        let wrap = sip_control::swingup::wrap_angle;
        if wrap(self.alpha1).abs() >= wrap(self.alpha2).abs() { self.alpha1 } else { self.alpha2 }
    }
}
