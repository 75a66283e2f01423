//! # sip-policy: the one policy model
//!
//! The paper's *Training* section trains a Gaussian MLP: input `s = [x, alpha, x_dot,
//! alpha_dot]`, one hidden layer of 64 ReLU units, two outputs, the mean of a normal
//! distribution over the motor voltage (linear) and its standard deviation (softplus). sip has
//! one model of that kind for every task and algorithm: a dense network of any depth with
//! declared activations and a declared input layout, then the Gaussian head (the paper's
//! network is its 4-64-2 case).
//!
//! * [`net`]: the inference, `no_std`, f32, no allocation, over borrowed weights
//!   ([`net::NetRef`]; a firmware keeps them in `static` arrays), with the head's settings
//!   ([`net::GaussianHead`]) and the input layouts ([`net::InputLayout`]).
//! * `std` feature: [`file`](mod@file): the weight file, [`file::Network`] (version 2; version-1
//!   files of the 4-H-2 network are converted on loading), and its owned f32 form
//!   [`file::NetF32`].
//! * `train` feature: [`mlp::Mlp`], the one training network (f32 or f64, any depth, batched
//!   forward and backward passes), [`gaussian::GaussianPolicy`] (the network with the head:
//!   log-likelihoods, the VPG and PPO losses with their exact gradients), and
//!   [`optim::Adam`].
//!
//! With the head's settings (saved in the weight file, never hidden):
//! ```text
//! mean = out[0] * mean_scale                        (V)
//! std  = softplus(out[1]) * std_scale + std_floor   (V), softplus(z) = ln(1 + e^z)
//! ```
//! The paper-faithful setting is `obs_scale = 1`, `mean_scale = std_scale = 1`
//! ([`net::GaussianHead::PAPER`]); `std_floor` keeps the standard deviation from reaching 0
//! (softplus underflows for very negative inputs and the log-likelihood would become NaN).
#![cfg_attr(not(feature = "std"), no_std)]
#![warn(missing_docs)]

#[cfg(feature = "std")]
pub mod file;
#[cfg(feature = "train")]
pub mod gaussian;
// The deep networks' dense products (public for the benchmarks only).
#[cfg(feature = "train")]
mod dispatch;
#[cfg(feature = "train")]
#[doc(hidden)]
pub mod gemm;
mod init;
#[cfg(feature = "train")]
mod kernel;
pub mod math;
#[cfg(feature = "train")]
pub mod mlp;
pub mod net;
#[cfg(feature = "train")]
pub mod optim;

pub use init::InitScheme;
pub use net::{GaussianHead, InputLayout, NetRef, softplus, softplus_f64};

/// The paper's hidden layer size.
pub const DEFAULT_HIDDEN: usize = 64;

/// Errors of the network and its inference (flat, no payload, no_std).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Error {
    /// An input is NaN or infinite.
    NonFiniteInput,
    /// A weight or setting is NaN or infinite, or a scale is not positive.
    InvalidWeights,
    /// The shapes of the weights, the inputs or a buffer do not agree.
    HiddenSizeMismatch,
}

impl core::fmt::Display for Error {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Error::NonFiniteInput => "input must be finite",
            Error::InvalidWeights => "weights and head settings must be finite (scales positive)",
            Error::HiddenSizeMismatch => "the shapes of the network, its inputs or its buffers do not agree",
        })
    }
}

impl core::error::Error for Error {}
