//! How a policy is trained.
//!
//! * [`config`]: [`TrainConfig`](config::TrainConfig), every setting with its unit and default, the
//!   presets, and the one merge of overrides (TOML files, Python keywords) onto a preset.
//! * [`conditions`]: what training runs under: the rig's imperfections, the gate's settings.
//! * [`run`]: the one training loop, [`train`], and its [`Outcome`]; [`record`]: what every
//!   run records; [`learner`]: an algorithm as the loop drives it.
//! * [`gate`]: the success gate every algorithm and task ends on.
//! * [`common`]: what the algorithms share (seed streams, returns, running statistics, GAE,
//!   PPO's minibatch schedule).
//! * The algorithms, leaves of the loop: [`vpg`] (the paper's Algorithm 1), [`ppo`] (with GAE,
//!   for every task), [`ars`] (V2-t on linear and MLP policies).
//! * [`sweep`]: the paper's study over learning rates and discount factors, in parallel.

pub mod ars;
pub mod common;
pub mod conditions;
pub mod config;
pub mod gate;
pub mod learner;
pub mod ppo;
pub mod record;
pub mod run;
pub mod settings;
pub mod sweep;
pub mod vpg;

pub use common::derive_seed;
pub use record::{StopCause, TrialRecord};
pub use run::{Outcome, train};
