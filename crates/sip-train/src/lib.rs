//! # sip-train: training, evaluation and export of IP02 policies
//!
//! The crate is laid out by purpose:
//!
//! * [`train`](mod@train): how a policy is trained: [`TrainConfig`] (every setting the paper leaves open,
//!   with presets), the rig's imperfections ([`train::conditions`]), the one loop
//!   ([`train::run`]) with the success gate ([`train::gate`]) and the algorithms as its leaves
//!   ([`train::vpg`], the paper's Algorithm 1; [`train::ppo`]; [`train::ars`]), and
//!   [`train::sweep`] (the paper's grid over learning rates and discount factors).
//! * [`task`]: a task's training side in one file each: [`task::balance`] (the paper's) and
//!   [`task::swingup`].
//! * [`evaluate`]: how a controller is judged: one episode runner over `&mut dyn Controller`
//!   ([`evaluate::runner`]) and the named scenarios of `sip eval` ([`evaluate::scenario`]), of
//!   which the post-training balance and tap tests are two.
//! * [`export`]: the policy as files for other tools, one module per format (MATLAB, C, Rust,
//!   ONNX, CSV); every exporter returns bytes.
//! * [`report`]: what a run directory holds beside the policy: `training.csv` and the plots.
//! * [`output`]: the one place where bytes become files: atomic writes, streams, symbolic
//!   links, CSV logs written while a command runs, and run directories that appear as a whole.

pub mod evaluate;
pub mod export;
pub mod identify;
pub mod output;
pub mod plant;
pub mod report;
pub mod task;
pub mod train;

pub use train::config::{Algo, AlgoConfig, Preset, TrainConfig};
pub use train::{Outcome, StopCause, TrialRecord, train};

use std::path::PathBuf;

/// Errors of this crate. Each names what was wrong and where.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A setting is invalid; names it by its configuration-file key.
    #[error("invalid setting `{field}`: {problem}")]
    Config {
        /// The setting (e.g. `lr`, `randomize.lp`).
        field: String,
        /// What is wrong.
        problem: String,
    },
    /// The plant refused a configuration or a state.
    #[error("environment: {0}")]
    Dynamics(#[from] sip_dynamics::Error),
    /// A weight file could not be used.
    #[error(transparent)]
    Weights(#[from] sip_policy::file::FileError),
    /// Reading or writing a file failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// A destination cannot be written as asked (a directory where a file was expected, a
    /// directory of someone else's files, ...).
    #[error("{}: {problem}", path.display())]
    Output {
        /// The path as given.
        path: PathBuf,
        /// What is wrong.
        problem: String,
    },
    /// Encoding CSV failed.
    #[error("CSV: {0}")]
    Csv(#[from] csv::Error),
    /// Drawing a plot failed.
    #[error("plot: {0}")]
    Plot(String),
    /// The data do not determine what was asked of them (identification): a reported failure,
    /// not bad input.
    #[error("{0}")]
    Undetermined(String),
}

impl Error {
    /// A [`Error::Config`] for `field`.
    pub fn config(field: impl Into<String>, problem: impl Into<String>) -> Self {
        Self::Config { field: field.into(), problem: problem.into() }
    }
}
