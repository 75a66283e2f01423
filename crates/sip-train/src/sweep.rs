//! The seed's hyperparameter study: a grid over learning rates x discount factors x seeds, run in
//! parallel (rayon). Each run is single-threaded and seeded, so every cell's result is the same
//! whatever the thread count.

use crate::Error;
use crate::config::TrainConfig;
use crate::vpg::train;
use rayon::prelude::*;
use serde::Serialize;
use std::fmt::Write as _;
use std::sync::atomic::AtomicBool;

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

/// The seed's summary figures.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Overall {
    /// Fraction of all runs that succeeded (the seed: 91 %).
    pub success_rate: f64,
    /// Mean trials over successful runs (the seed: 807).
    pub mean_trials: f64,
    /// Mean trials over successful runs of the cells kept by [`POOR_CELL_RULE`] (the seed: 355).
    pub mean_trials_good_cells: f64,
    /// Fewest trials of any run (the seed: 54).
    pub best_trials: u32,
    /// Cells dropped as poor.
    pub poor_cells: u32,
}

/// The stated rule for "poor settings": a cell is poor when fewer than 80 % of its runs succeed.
pub const POOR_CELL_RULE: f64 = 0.8;

/// Run the grid. `on_done` is called after each run (from worker threads).
pub fn run_sweep(
    cfg: &SweepConfig,
    stop: &AtomicBool,
    on_done: &(dyn Fn(&RunResult) + Sync),
) -> Result<Vec<RunResult>, Error> {
    if cfg.lrs.is_empty() || cfg.gammas.is_empty() || cfg.seeds == 0 {
        return Err(Error::Config { field: "sweep", problem: "needs at least one lr, one gamma and one seed".into() });
    }
    let mut jobs = Vec::new();
    for &lr in &cfg.lrs {
        for &gamma in &cfg.gammas {
            for i in 0..cfg.seeds {
                let c = TrainConfig { lr, gamma, seed: cfg.base.seed.wrapping_add(i as u64), ..cfg.base.clone() };
                c.validate()?;
                jobs.push(c);
            }
        }
    }
    jobs.par_iter()
        .map(|c| {
            let out = train(c, stop, &mut |_| {})?;
            let r = RunResult {
                lr: c.lr,
                gamma: c.gamma,
                seed: c.seed,
                success: out.success,
                trials: out.trials,
                steps: out.steps,
                restarts: out.restarts,
                wall_seconds: out.wall_seconds,
            };
            on_done(&r);
            Ok(r)
        })
        .collect()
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
    };
    (cells, overall)
}

/// `sweep.csv`.
pub fn csv(results: &[RunResult]) -> Result<Vec<u8>, Error> {
    let mut w = ::csv::Writer::from_writer(Vec::new());
    for r in results {
        w.serialize(r).map_err(|e| Error::Io(e.to_string()))?;
    }
    w.into_inner().map_err(|e| Error::Io(e.to_string()))
}

/// `sweep.md`: the per-cell table and the overall figures beside the seed's.
pub fn markdown(cfg: &SweepConfig, cells: &[CellStats], o: &Overall) -> String {
    let mut s = String::new();
    let b = &cfg.base;
    let _ = writeln!(
        s,
        "# Sweep: lr x gamma x {} seeds (trial cap {}, mean/std scale {}/{} V, restart_after {})\n",
        cfg.seeds, b.max_trials, b.mean_scale, b.std_scale, b.restart_after
    );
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
    let _ = writeln!(s, "\n| figure | this sweep | seed paper |\n|---|---:|---:|");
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
    s
}
