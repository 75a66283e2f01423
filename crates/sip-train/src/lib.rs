//! # sip-train: Vanilla Policy Gradient for the IP02 pendulum
//!
//! * [`config`]: [`TrainConfig`], every setting the seed leaves open, with presets.
//! * [`vpg`]: the seed's Algorithm 1 ([`Trainer`], [`train`]).
//! * [`eval`]: balance time from fresh initial states, the tap test, traces.
//! * [`scenario`]: the scenarios of `sip eval` (nominal, long, tap, noise, play, mismatch, region).
//! * [`export`]: `sip export` (MATLAB, C, Rust, ONNX, CSV).
//! * [`report`]: the run directory (policy, config, CSV, summary, plots).
//! * [`sweep`]: the seed's grid over learning rates and discount factors, in parallel.

pub mod config;
pub mod eval;
pub mod export;
pub mod onnx;
pub mod report;
pub mod scenario;
pub mod sweep;
pub mod vpg;

pub use config::{Preset, TrainConfig};
pub use vpg::{Outcome, Trainer, TrialRecord, train};

/// Errors of the trainer.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A setting is invalid; names it.
    #[error("invalid setting `{field}`: {problem}")]
    Config {
        /// The setting.
        field: &'static str,
        /// What is wrong.
        problem: String,
    },
    /// The network produced a non-finite action or gradient.
    #[error("training diverged at trial {trial} (non-finite action or gradient)")]
    Diverged {
        /// The trial.
        trial: u32,
    },
    /// Writing an output failed.
    #[error("{0}")]
    Io(String),
}
