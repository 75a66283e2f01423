//! How a controller is judged.
//!
//! * [`runner`]: one closed-loop episode of any [`sip_control::Controller`] on an environment,
//!   the one loop behind every evaluation, with a per-step hook for statistics and traces.
//! * [`scenario`]: named scenarios (`sip eval`'s table: nominal, long, tap, noise, play,
//!   mismatch, region) and [`scenario::ScenarioSpec`], the general form the post-training
//!   balance and tap tests also take.
//! * [`double`]: the double pendulum's scenarios and recovered region.
//! * `pool`: the statistics of a scenario's episodes, one pool for both pendulums.
//! * [`controllers`]: the controllers by name: a weight file's policy, LQR, PID, SDRE.

pub mod controllers;
pub mod double;
mod pool;
pub mod runner;
pub mod scenario;
pub mod verdict;

pub use controllers::{BoxedController, Classical, deployed, policy_controller};
pub use runner::{EpisodeEnd, StepRecord, TracePoint, run_episode};
pub use scenario::{
    RegionMap, Scenario, ScenarioReport, ScenarioSettings, ScenarioSpec, Start, run_scenario, run_spec,
};
