//! # sip-policy: the paper's Gaussian MLP policy
//!
//! The network of the paper's *Training* section: input `s = [x, alpha, x_dot, alpha_dot]`, one
//! hidden layer of `H` ReLU units (64 in the paper; 32 also balances), two outputs: the mean of a
//! normal distribution over the motor voltage (linear) and its standard deviation (softplus).
//!
//! With the scaling settings of [`Scaling`] (all saved in the weight file, never hidden):
//! ```text
//! hidden = relu(W1 (s .* obs_scale) + b1)         W1: H x 4, b1: H
//! out    = W2 hidden + b2                         W2: 2 x H, b2: 2
//! mean   = out[0] * mean_scale                    (V)
//! std    = softplus(out[1]) * std_scale + std_floor   (V), softplus(z) = ln(1 + e^z)
//! ```
//! The paper-faithful setting is `obs_scale = 1`, `mean_scale = std_scale = 1`
//! ([`Scaling::paper`]); `std_floor` keeps the standard deviation from reaching 0 (softplus
//! underflows for very negative inputs and the log-likelihood would become NaN).
//!
//! * [`Policy`]: `#![no_std]`, no allocation, fixed-size `f32` arrays, `H` a const generic;
//!   [`Policy::mean_action`] for deployment, [`Policy::distribution`], [`Policy::sample`].
//! * `train` feature: [`train::TrainPolicy`] (f64) with forward passes that cache activations,
//!   the exact gradient of the VPG loss by manual backprop over a whole episode, and [`train::Adam`].
//! * `std` feature: [`file`](mod@file): the versioned JSON weight file, atomic saves.
//! * `train` feature: [`mlp::Mlp`], the training path of the deeper networks (any depth, batched
//!   on `matrixmultiply`), with PPO's loss for a Gaussian head and a value network's.
//! * [`net`]: deeper networks (weight file version 2): any depth, declared activations and input
//!   layout, no-alloc f32 inference ([`net::NetRef`]).
#![cfg_attr(not(feature = "std"), no_std)]
#![warn(missing_docs)]

#[cfg(feature = "std")]
pub mod file;
mod infer;
mod init;
#[cfg(feature = "train")]
mod kernel;
#[cfg(feature = "train")]
pub mod mlp;
pub mod net;
#[cfg(feature = "train")]
pub mod train;
#[cfg(feature = "train")]
pub mod value;

pub use infer::{DEFAULT_HIDDEN, Policy, softplus, softplus_f64};
pub use init::InitScheme;

/// Errors of the inference path (flat, no payload, no_std).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Error {
    /// An observation component is NaN or infinite.
    NonFiniteInput,
    /// A weight or setting is NaN or infinite, or a scale is not positive.
    InvalidWeights,
    /// The hidden size of the weights differs from the policy's `H`.
    HiddenSizeMismatch,
}

impl core::fmt::Display for Error {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Error::NonFiniteInput => "observation must be finite",
            Error::InvalidWeights => "weights and scaling settings must be finite (scales positive)",
            Error::HiddenSizeMismatch => "hidden size of the weights does not match the policy",
        })
    }
}

impl core::error::Error for Error {}

/// Observation and output scaling (see the crate docs for the formula). Saved in the weight
/// file.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
pub struct Scaling {
    /// Multiplies each observation component before the first layer. Default 1 (paper).
    pub obs_scale: [f64; 4],
    /// Multiplies the first output to give the mean, V. Default 1 (paper).
    pub mean_scale: f64,
    /// Multiplies `softplus(out[1])` to give the standard deviation, V. Default 1 (paper).
    pub std_scale: f64,
    /// Added to the standard deviation so that it never reaches 0, V. Default 1e-3.
    pub std_floor: f64,
}

impl Scaling {
    /// The paper's literal network: raw inputs and outputs (and the 1e-3 V std floor).
    pub const fn paper() -> Self {
        Self { obs_scale: [1.0; 4], mean_scale: 1.0, std_scale: 1.0, std_floor: 1e-3 }
    }

    /// Outputs in units of `volts` (e.g. 10 V: mean and std scaled by the voltage limit).
    pub const fn output_volts(volts: f64) -> Self {
        Self { obs_scale: [1.0; 4], mean_scale: volts, std_scale: volts, std_floor: 1e-3 }
    }

    /// All finite; scales > 0; floor >= 0.
    pub fn is_valid(&self) -> bool {
        self.obs_scale.iter().all(|v| v.is_finite())
            && self.mean_scale.is_finite()
            && self.mean_scale > 0.0
            && self.std_scale.is_finite()
            && self.std_scale > 0.0
            && self.std_floor.is_finite()
            && self.std_floor >= 0.0
    }
}

impl Default for Scaling {
    fn default() -> Self {
        Self::paper()
    }
}
