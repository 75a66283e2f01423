//! # sip-dynamics: the Quanser IP02 single inverted pendulum
//!
//! The plant of the paper (Bates, *A Hybrid Approach for Reinforcement Learning Using
//! Virtual Policy Gradient for Balancing an Inverted Pendulum*): a cart driven by a DC motor on
//! a track, carrying the long pendulum, with motor electrodynamics and viscous damping.
//!
//! * [`Params`]: the appendix table (units and defaults on every field); derived groups are
//!   methods.
//! * [`accelerations`] / [`accel_with`]: Eq. (EOM) exactly; [`linearize`]: `(A, B)` at upright;
//!   [`energy`]: the conserved quantity of the frictionless plant.
//! * [`Integrator`]: semi-implicit (symplectic) Euler (default), explicit Euler (the paper's
//!   Eq. (Euler) read literally) and RK4. See the [`integrate`] module for the ambiguity.
//! * [`Env`]: one environment with Gymnasium semantics (documented in Gymnasium's sections);
//!   [`BatchEnv`]: N of them in structure-of-arrays layout (feature `alloc`).
//! * [`dip`] and [`dip_env`]: the double pendulum on the IP02, its plant and its environment
//!   ([`dip_env::DipEnv`], [`dip_env::DipBatchEnv`]).
//! * [`Task`]: where an episode starts, when it ends, what a step earns ([`RewardWeights`]).
//! * [`sensor`]: noise, encoder quantisation, derivative-filter velocity estimates;
//!   [`disturbance`]: taps, motor play, voltage noise, parameter randomisation.
//!
//! `#![no_std]`; the default `std` feature only adds `std::error::Error`-based conveniences
//! through `core::error::Error`. Math without std comes from `libm` and the portable
//! [`math::sin_cos`], so results are the same bits on every platform.
//!
//! ## Conventions
//! State `[x, alpha, x_dot, alpha_dot]` in m, rad, m/s, rad/s; `x` right positive, `alpha`
//! counter-clockwise positive from upright; voltage in V, time in s.
#![no_std]
#![warn(missing_docs)]

#[cfg(feature = "alloc")]
extern crate alloc;
#[cfg(feature = "std")]
extern crate std;

#[cfg(feature = "alloc")]
mod batch;
pub mod dip;
pub mod dip_env;
pub mod disturbance;
mod env;
mod environment;
mod eom;
pub mod integrate;
#[cfg(feature = "std")]
pub mod isa;
pub mod math;
pub mod mechanism;
mod params;
mod period;
#[cfg(feature = "alloc")]
pub mod rollout;
pub mod sensor;
mod task;

#[cfg(feature = "alloc")]
pub use batch::{Autoreset, BatchEnv};
pub use disturbance::{DisturbanceConfig, RandomTaps, Randomization, Tap, UNCERTAIN_PARAMS};
pub use env::{ALPHA_LIMIT_12_DEG, Env, EnvConfig, MAX_ACTION_DELAY, Step};
pub use environment::{Environment, Transition};
pub use eom::{State, accel_with, accelerations, derivative, energy, linearize};
pub use integrate::{step, step_with};
pub use mechanism::Integrator;
pub use params::{Coeffs, N_PARAMS, PARAM_NAMES, Params};
pub use period::SamplePeriod;
pub use sensor::{SensorConfig, VelocityEstimate};
pub use task::{Limits, RewardWeights, SWING_UP_STEPS, Task};

/// Which pendulum rides the cart: the one named by a training run (`pendulum` in its
/// `config.toml`), by a weight file's task and by a device's hello.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Pendulum {
    /// The paper's single pendulum on the IP02 (two encoders: cart and pivot).
    #[default]
    #[cfg_attr(feature = "serde", serde(rename = "single"))]
    Single,
    /// The double pendulum: a second link on the first ([`dip`]; a third encoder at the joint).
    #[cfg_attr(feature = "serde", serde(rename = "double"))]
    Double,
}

impl Pendulum {
    /// `single` or `double`.
    pub const fn name(self) -> &'static str {
        match self {
            Pendulum::Single => "single",
            Pendulum::Double => "double",
        }
    }

    /// The names of the state's entries, in order (the columns of every log of it).
    pub const fn state_names(self) -> &'static [&'static str] {
        match self {
            Pendulum::Single => &["x", "alpha", "x_dot", "alpha_dot"],
            Pendulum::Double => &["x", "alpha1", "alpha2", "x_dot", "alpha1_dot", "alpha2_dot"],
        }
    }

    /// The pendulum whose state has `n` entries (4 or 6).
    pub const fn of_state_len(n: usize) -> Option<Self> {
        match n {
            4 => Some(Pendulum::Single),
            6 => Some(Pendulum::Double),
            _ => None,
        }
    }

    /// The length of the state (and of a policy's input): 4 or 6.
    pub const fn state_len(self) -> usize {
        match self {
            Pendulum::Single => 4,
            Pendulum::Double => 6,
        }
    }
}

/// The seedable, portable generator every environment owns (PCG XSL RR 128/64).
pub type SipRng = rand_pcg::Pcg64;

/// Errors of this crate. Every variant leaves the environment unchanged.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Error {
    /// A physical parameter is non-finite or out of range; names the field.
    InvalidParameter {
        /// The field's name (see [`PARAM_NAMES`]).
        field: &'static str,
    },
    /// An environment setting is invalid; names the setting and the rule it breaks.
    InvalidConfig {
        /// The setting's name (its path in [`EnvConfig`], e.g. `sensor.noise_std`).
        field: &'static str,
        /// The rule, e.g. `must be in [0, 1e3]`.
        problem: &'static str,
    },
    /// No parameter has that name.
    UnknownParameter,
    /// A voltage was NaN or infinite.
    NonFiniteVoltage,
    /// A state was NaN or infinite.
    NonFiniteState,
    /// The episode has ended (terminated or truncated); call `reset`.
    EpisodeOver,
    /// A batch input has the wrong length.
    LengthMismatch,
}

impl core::fmt::Display for Error {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Error::InvalidParameter { field } => {
                write!(f, "invalid parameter `{field}`: must be finite and positive (damping and km may be 0)")
            }
            Error::InvalidConfig { field, problem } => write!(f, "invalid environment setting `{field}`: {problem}"),
            Error::UnknownParameter => f.write_str("unknown parameter name"),
            Error::NonFiniteVoltage => f.write_str("voltage must be finite (got NaN or infinity)"),
            Error::NonFiniteState => f.write_str("state must be finite"),
            Error::EpisodeOver => f.write_str("the episode has ended; call reset() first"),
            Error::LengthMismatch => f.write_str("input length does not match the number of environments"),
        }
    }
}

impl core::error::Error for Error {}

impl Error {
    /// An [`Error::InvalidConfig`].
    pub const fn config(field: &'static str, problem: &'static str) -> Self {
        Error::InvalidConfig { field, problem }
    }
}

/// Result with this crate's [`Error`].
pub type Result<T> = core::result::Result<T, Error>;
