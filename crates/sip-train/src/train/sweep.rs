//! The paper's hyperparameter study: a grid over learning rates x discount factors x seeds, run in
//! parallel (rayon). Each run is single-threaded and seeded, so every cell's result is the same
//! whatever the thread count.
//!
//! Runs are generated one at a time as workers take them (the grid is never built in memory),
//! a run that diverges is a row with its outcome, and a sweep that is stopped keeps every run
//! that finished.

use crate::Error;
use crate::train::config::TrainConfig;
use crate::train::run::train;
use rayon::prelude::*;
use serde::Serialize;
use std::fmt::Write as _;
use std::sync::atomic::{AtomicBool, Ordering};

/// The grid.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepConfig {
    /// Learning rates. Default {0.001, 0.003, 0.01, 0.03}.
    pub lrs: Vec<f64>,
    /// Discount factors. Default {0.9, 0.95, 0.99, 0.995}.
    pub gammas: Vec<f64>,
    /// Seeds per cell: `base.seed + i` for `i < seeds`. Default 20.
    pub seeds: u32,
    /// Every other setting (the trial cap included).
    pub base: TrainConfig,
}

impl Default for SweepConfig {
    fn default() -> Self {
        Self {
            lrs: vec![0.001, 0.003, 0.01, 0.03],
            gammas: vec![0.9, 0.95, 0.99, 0.995],
            seeds: 20,
            base: TrainConfig::default(),
        }
    }
}

/// One run of the grid (a row of `sweep.csv`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunResult {
    /// Learning rate.
    pub lr: f64,
    /// Discount factor.
    pub gamma: f64,
    /// Seed.
    pub seed: u64,
    /// How the run ended: `success`, `trial_cap` or `diverged`.
    pub outcome: &'static str,
    /// Reached 500 steps within the cap.
    pub success: bool,
    /// Trials to success (or the cap).
    pub trials: u32,
    /// Environment steps.
    pub steps: u64,
    /// Restarts.
    pub restarts: u32,
    /// Wall time, s.
    pub wall_seconds: f64,
}

/// Statistics of one (lr, gamma) cell.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CellStats {
    /// Learning rate.
    pub lr: f64,
    /// Discount factor.
    pub gamma: f64,
    /// Runs.
    pub runs: u32,
    /// Fraction of runs that succeeded.
    pub success_rate: f64,
    /// Mean trials over successful runs (NaN if none).
    pub mean_trials: f64,
    /// Median trials over successful runs (NaN if none).
    pub median_trials: f64,
    /// Fewest trials (0 if none succeeded).
    pub best_trials: u32,
    /// Total wall time of the cell's runs, s.
    pub wall_seconds: f64,
}

/// The paper's summary figures.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Overall {
    /// Fraction of all runs that succeeded (the paper: 91 %).
    pub success_rate: f64,
    /// Mean trials over successful runs (the paper: 807).
    pub mean_trials: f64,
    /// Mean trials over successful runs of the cells kept by [`POOR_CELL_RULE`] (the paper: 355).
    pub mean_trials_good_cells: f64,
    /// Fewest trials of any run (the paper: 54).
    pub best_trials: u32,
    /// Cells dropped as poor.
    pub poor_cells: u32,
    /// Runs that diverged.
    pub diverged: u32,
}

/// The largest grid a sweep runs (lrs x gammas x seeds): memory for the results stays below
/// about 100 MB.
pub const MAX_RUNS: u64 = 1_000_000;

/// What a sweep produced.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepResults {
    /// Every finished run, in grid order (lr, then gamma, then seed).
    pub runs: Vec<RunResult>,
    /// Runs in the grid.
    pub planned: u64,
    /// The sweep was stopped before every run finished.
    pub interrupted: bool,
}

impl SweepConfig {
    /// Runs in the grid.
    pub fn runs(&self) -> u64 {
        self.lrs.len() as u64 * self.gammas.len() as u64 * self.seeds as u64
    }

    /// Check the grid and every cell's settings; errors name the setting.
    pub fn validate(&self) -> Result<(), Error> {
        if self.lrs.is_empty() {
            return Err(Error::config("lrs", "needs at least one learning rate"));
        }
        if self.gammas.is_empty() {
            return Err(Error::config("gammas", "needs at least one discount factor"));
        }
        if self.seeds == 0 {
            return Err(Error::config("seeds", "must be >= 1"));
        }
        if self.runs() > MAX_RUNS {
            return Err(Error::config("seeds", format!("the grid has {} runs; at most {MAX_RUNS}", self.runs())));
        }
        let (lr0, gamma0) = (self.base.lr(), self.base.gamma());
        for &lr in &self.lrs {
            self.base.with_lr_gamma(lr, gamma0).validate().map_err(|e| rename(e, "lrs"))?;
        }
        for &gamma in &self.gammas {
            self.base.with_lr_gamma(lr0, gamma).validate().map_err(|e| rename(e, "gammas"))?;
        }
        self.base.validate()
    }

    /// The settings of run `i` of the grid (lr-major, then gamma, then seed).
    pub fn job(&self, i: u64) -> TrainConfig {
        let seeds = self.seeds as u64;
        let per_lr = self.gammas.len() as u64 * seeds;
        let lr = self.lrs[(i / per_lr) as usize];
        let gamma = self.gammas[((i % per_lr) / seeds) as usize];
        TrainConfig { seed: self.base.seed.wrapping_add(i % seeds), ..self.base.with_lr_gamma(lr, gamma) }
    }
}

fn rename(e: Error, list: &str) -> Error {
    match e {
        Error::Config { problem, .. } => Error::config(list, problem),
        other => other,
    }
}

/// The stated rule for "poor settings": a cell is poor when fewer than 80 % of its runs succeed.
pub const POOR_CELL_RULE: f64 = 0.8;

/// Run the grid. `on_done` is called after each finished run (from worker threads). Setting
/// `stop` ends the sweep: runs in progress are abandoned, runs not started are skipped, and the
/// finished ones are returned with `interrupted` set.
pub fn run_sweep(
    cfg: &SweepConfig,
    stop: &AtomicBool,
    on_done: &(dyn Fn(&RunResult) + Sync),
) -> Result<SweepResults, Error> {
    cfg.validate()?;
    let planned = cfg.runs();
    let runs: Vec<Option<RunResult>> = (0..planned)
        .into_par_iter()
        .map(|i| {
            if stop.load(Ordering::Relaxed) {
                return Ok(None);
            }
            let c = cfg.job(i);
            let out = train(&c, stop, &mut |_| {})?;
            if out.interrupted {
                return Ok(None);
            }
            let r = RunResult {
                lr: c.lr(),
                gamma: c.gamma(),
                seed: c.seed,
                outcome: out.stop.name(),
                success: out.success,
                trials: out.trials,
                steps: out.steps,
                restarts: out.restarts,
                wall_seconds: out.wall_seconds,
            };
            on_done(&r);
            Ok(Some(r))
        })
        .collect::<Result<_, Error>>()?;
    let runs: Vec<RunResult> = runs.into_iter().flatten().collect();
    let interrupted = (runs.len() as u64) < planned;
    Ok(SweepResults { runs, planned, interrupted })
}

fn mean(v: &[f64]) -> f64 {
    if v.is_empty() { f64::NAN } else { v.iter().sum::<f64>() / v.len() as f64 }
}

fn median(v: &[f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n % 2 == 1 { s[n / 2] } else { 0.5 * (s[n / 2 - 1] + s[n / 2]) }
}

/// Per-cell statistics (grid order) and the overall figures.
pub fn summarise(cfg: &SweepConfig, results: &[RunResult]) -> (Vec<CellStats>, Overall) {
    let mut cells = Vec::new();
    for &lr in &cfg.lrs {
        for &gamma in &cfg.gammas {
            let runs: Vec<&RunResult> = results.iter().filter(|r| r.lr == lr && r.gamma == gamma).collect();
            let ok: Vec<f64> = runs.iter().filter(|r| r.success).map(|r| r.trials as f64).collect();
            cells.push(CellStats {
                lr,
                gamma,
                runs: runs.len() as u32,
                success_rate: ok.len() as f64 / runs.len().max(1) as f64,
                mean_trials: mean(&ok),
                median_trials: median(&ok),
                best_trials: runs.iter().filter(|r| r.success).map(|r| r.trials).min().unwrap_or(0),
                wall_seconds: runs.iter().map(|r| r.wall_seconds).sum(),
            });
        }
    }
    let ok: Vec<f64> = results.iter().filter(|r| r.success).map(|r| r.trials as f64).collect();
    let good: Vec<f64> = results
        .iter()
        .filter(|r| r.success)
        .filter(|r| cells.iter().any(|c| c.lr == r.lr && c.gamma == r.gamma && c.success_rate >= POOR_CELL_RULE))
        .map(|r| r.trials as f64)
        .collect();
    let overall = Overall {
        success_rate: ok.len() as f64 / results.len().max(1) as f64,
        mean_trials: mean(&ok),
        mean_trials_good_cells: mean(&good),
        best_trials: results.iter().filter(|r| r.success).map(|r| r.trials).min().unwrap_or(0),
        poor_cells: cells.iter().filter(|c| c.success_rate < POOR_CELL_RULE).count() as u32,
        diverged: results.iter().filter(|r| r.outcome == "diverged").count() as u32,
    };
    (cells, overall)
}

/// `sweep.csv`.
pub fn csv(results: &[RunResult]) -> Result<Vec<u8>, Error> {
    let mut w = ::csv::Writer::from_writer(Vec::new());
    for r in results {
        w.serialize(r)?;
    }
    w.into_inner().map_err(|e| Error::Csv(e.into_error().into()))
}

/// `sweep.md`: the per-cell table and the overall figures beside the paper's.
pub fn markdown(cfg: &SweepConfig, results: &SweepResults, cells: &[CellStats], o: &Overall) -> String {
    let mut s = String::new();
    let b = &cfg.base;
    let _ = writeln!(
        s,
        "# Sweep: lr x gamma x {} seeds ({}, trial cap {}, mean/std scale {}/{} V, restart_after {})\n",
        cfg.seeds,
        b.algo.name(),
        b.max_trials,
        b.mean_scale,
        b.std_scale,
        b.vpg.restart_after
    );
    if results.interrupted {
        let _ = writeln!(
            s,
            "**Interrupted: {} of {} runs finished; the figures below cover those only.**\n",
            results.runs.len(),
            results.planned
        );
    }
    let _ = writeln!(s, "| lr | gamma | success | mean trials | median trials | best | wall (s) |");
    let _ = writeln!(s, "|---:|---:|---:|---:|---:|---:|---:|");
    let f = |v: f64| if v.is_nan() { "-".to_string() } else { format!("{v:.0}") };
    for c in cells {
        let _ = writeln!(
            s,
            "| {} | {} | {:.0} % | {} | {} | {} | {:.1} |",
            c.lr,
            c.gamma,
            100.0 * c.success_rate,
            f(c.mean_trials),
            f(c.median_trials),
            if c.best_trials > 0 { c.best_trials.to_string() } else { "-".into() },
            c.wall_seconds
        );
    }
    let _ = writeln!(s, "\n| figure | this sweep | the paper |\n|---|---:|---:|");
    let _ = writeln!(s, "| runs reaching 10 s | {:.0} % | 91 % |", 100.0 * o.success_rate);
    let _ = writeln!(s, "| mean trials (successful runs) | {} | 807 |", f(o.mean_trials));
    let _ = writeln!(
        s,
        "| mean trials, poor cells dropped ({} cells with < {:.0} % success) | {} | 355 |",
        o.poor_cells,
        100.0 * POOR_CELL_RULE,
        f(o.mean_trials_good_cells)
    );
    let _ = writeln!(s, "| best run (trials) | {} | 54 |", o.best_trials);
    if o.diverged > 0 {
        let _ = writeln!(s, "| runs that diverged | {} | - |", o.diverged);
    }
    s
}
