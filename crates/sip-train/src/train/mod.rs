//! How a policy is trained.
//!
//! * [`config`]: [`TrainConfig`](config::TrainConfig), every setting with its unit and default, the
//!   presets, and the one merge of overrides (TOML files, Python keywords) onto a preset.
//! * [`vpg`]: Vanilla Policy Gradient, the paper's Algorithm 1.
//! * [`sweep`]: the paper's study over learning rates and discount factors, in parallel.

pub mod config;
pub mod sweep;
pub mod vpg;
