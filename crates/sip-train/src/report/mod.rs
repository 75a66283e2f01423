//! What a training run reports, built once for every task and algorithm: the weight file with
//! its training metadata, `summary.json`, the closing verdict, and the run directory's files
//! (the command line and `sip_py` only present them). Writing the files is
//! [`crate::output`]'s job.
//!
//! | file | contents |
//! |---|---|
//! | `policy.json` | the policy (the weight file: its task, sample period and training in the metadata) |
//! | `value.json` | PPO only: its value network (`format: "sip-value"`) |
//! | `config.toml` | every setting that ran, resolved (rerun it with `--config`) |
//! | `training.csv` | one row per trial |
//! | `learning_curve.svg` | the task's learning curve, restarts and validations marked |
//! | `rollout.svg` | the evaluation's traces in the paper's figure layout |
//! | `summary.json` | [`summary`] |

pub mod plots;

pub use plots::{
    RegionGrid, grid_svg, identify_svg, learning_curve_svg, region_svg, return_curve_svg, rollout_svg, training_csv,
};

use crate::Error;
use crate::output::RunDir;
use crate::task::{self, Evaluation};
use crate::train::config::TrainConfig;
use crate::train::record::StopCause;
use crate::train::run::Outcome;
use serde_json::{Value, json};
use sip_policy::file::Network;

/// The policy of `outcome` as its weight file: the task, the sample period it was trained at,
/// and in its metadata the training (`success`, `trials`, the run's `seed`, `algo`, and `tool`,
/// the program that trained it).
pub fn weight_file(cfg: &TrainConfig, outcome: &Outcome, tool: &str) -> Network {
    let mut net = outcome.policy.clone();
    net.task = Some(cfg.task.name().into());
    net.sample_period_s = Some(cfg.dt.seconds());
    net.metadata.insert(
        "training".into(),
        json!({"success": outcome.success, "trials": outcome.trials, "seed": cfg.seed,
               "algo": cfg.algo.name(), "tool": tool}),
    );
    net
}

/// `summary.json`: `task`, `algo`, `seed`, `outcome` (`success`, `trial_cap`, `diverged`,
/// `interrupted`), `success`, `complete` and `interrupted` (`stopped`: a signal ended the run
/// or its evaluation), `trials`, `iterations`, `steps` (training's; the gate's are in
/// `gate.steps`), `restarts`, `best_length`, `wall_seconds`, `steps_per_second`, `isa` (the
/// vector unit the batched kernels ran on, [`sip_dynamics::isa`]), `gate`, `diverged_at_trial`
/// (when it diverged) and `evaluation` (when it ran).
pub fn summary(cfg: &TrainConfig, outcome: &Outcome, evaluation: Option<&Evaluation>, stopped: bool) -> Value {
    let mut s = json!({
        "task": cfg.task.name(),
        "algo": cfg.algo.name(),
        "seed": cfg.seed,
        "outcome": outcome.stop.name(),
        "success": outcome.success,
        "complete": !stopped,
        "interrupted": stopped,
        "trials": outcome.trials,
        "iterations": outcome.iterations,
        "steps": outcome.steps,
        "restarts": outcome.restarts,
        "best_length": outcome.best_length,
        "wall_seconds": outcome.wall_seconds,
        "steps_per_second": outcome.steps as f64 / outcome.wall_seconds.max(1e-9),
        "isa": sip_dynamics::isa::active().name(),
        "gate": outcome.gate,
    });
    if let StopCause::Diverged { trial } = outcome.stop {
        s["diverged_at_trial"] = json!(trial);
    }
    if let Some(e) = evaluation {
        s["evaluation"] = e.json.clone();
    }
    s
}

/// The closing line's verdict: how training ended, in words.
pub fn verdict(cfg: &TrainConfig, outcome: &Outcome, stopped: bool) -> String {
    let noun = task::of(cfg).info().trial_noun;
    let g = &outcome.gate;
    match outcome.stop {
        _ if stopped => "interrupted".to_string(),
        StopCause::Success if g.enabled => format!(
            "passed the gate ({}/{} episodes of {} s under the training conditions) after {} {noun}s",
            g.last_survived, g.episodes, g.seconds, outcome.trials
        ),
        StopCause::Success => format!("success after {} {noun}s", outcome.trials),
        StopCause::Diverged { trial } => format!("diverged at {noun} {trial} (kept the best finite policy)"),
        _ if g.enabled => format!(
            "the gate did not pass within {} {noun}s (best validation {}/{})",
            cfg.max_trials, g.best_survived, g.episodes
        ),
        _ => format!("no success within {} {noun}s (best {} steps)", cfg.max_trials, outcome.best_length),
    }
}

/// A training run's closing line: its verdict, steps, seconds and throughput.
pub fn closing_line(verdict: &str, steps: u64, seconds: f64) -> String {
    format!("{verdict}: {steps} steps in {seconds:.2} s ({:.2}M steps/s)", steps as f64 / seconds.max(1e-9) / 1e6)
}

/// Write the run's files (the [module docs](self)) into the staged `dir`; `policy` is the
/// weight file of [`weight_file`].
pub fn write_run(
    dir: &RunDir,
    cfg: &TrainConfig,
    outcome: &Outcome,
    policy: &Network,
    evaluation: Option<&Evaluation>,
    stopped: bool,
) -> Result<(), Error> {
    let spec = task::of(cfg);
    dir.write("policy.json", policy.to_json().as_bytes())?;
    if let Some(value) = &outcome.value {
        dir.write("value.json", value.as_bytes())?;
    }
    let toml = toml::to_string(cfg).map_err(|e| Error::config("(settings)", e.to_string()))?;
    dir.write("config.toml", toml.as_bytes())?;
    dir.write("training.csv", &training_csv(&outcome.history)?)?;
    dir.write("learning_curve.svg", spec.learning_curve_svg(cfg, &outcome.history)?.as_bytes())?;
    if let Some(e) = evaluation.filter(|e| !e.traces.is_empty()) {
        let rows: Vec<(&str, &[crate::evaluate::TracePoint])> =
            e.traces.iter().map(|(t, tr)| (t.as_str(), tr.as_slice())).collect();
        dir.write("rollout.svg", rollout_svg(&rows)?.as_bytes())?;
    }
    let s = summary(cfg, outcome, evaluation, stopped);
    let text = serde_json::to_string_pretty(&s).map_err(|e| Error::config("(summary)", e.to_string()))? + "\n";
    dir.write("summary.json", text.as_bytes())
}
