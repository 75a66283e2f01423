//! How a policy is trained.
//!
//! * [`config`]: [`TrainConfig`](config::TrainConfig), every setting with its unit and default, the
//!   presets, and the one merge of overrides (TOML files, Python keywords) onto a preset.
//! * [`conditions`]: what training runs under: the rig's imperfections, the reward, the gate's
//!   settings.
//! * [`gate`]: the success gate every algorithm ends on.
//! * [`run`]: what every algorithm reports, and [`train`], which runs the one a
//!   configuration names.
//! * [`vpg`]: Vanilla Policy Gradient, the paper's Algorithm 1.
//! * [`ppo`]: Proximal Policy Optimization with GAE, on parallel environments.
//! * [`ars`]: Augmented Random Search (V2-t) on linear and MLP policies.
//! * [`swingup`]: the learned swing-up, PPO on a full-angle version-2 network.
//! * [`sweep`]: the paper's study over learning rates and discount factors, in parallel.

pub mod ars;
pub mod conditions;
pub mod config;
pub mod gate;
pub mod ppo;
pub mod run;
pub mod sweep;
pub mod swingup;
pub mod vpg;

pub use run::{Outcome, StopCause, TrialRecord, derive_seed, train};
