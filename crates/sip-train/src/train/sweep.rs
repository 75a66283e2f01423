//! The paper's hyperparameter study, and the same study across algorithms: for each algorithm,
//! a grid over learning rates x discount factors x seeds, run in parallel (rayon). Each run is
//! single-threaded and seeded, so every cell's result is the same whatever the thread count.
//!
//! Runs are generated one at a time as workers take them (the grid is never built in memory),
//! a run that diverges is a row with its outcome, and a sweep that is stopped keeps every run
//! that finished.

use crate::Error;
use crate::train::config::{Algo, AlgoConfig, Preset, TrainConfig};
use crate::train::run::{Outcome, train};
use rayon::prelude::*;
use serde::Serialize;
use std::fmt::Write as _;
use std::sync::atomic::{AtomicBool, Ordering};

/// The paper's learning rates.
pub const PAPER_LRS: [f64; 4] = [0.001, 0.003, 0.01, 0.03];
/// The paper's discount factors.
pub const PAPER_GAMMAS: [f64; 4] = [0.9, 0.95, 0.99, 0.995];

/// The grid.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepConfig {
    /// Algorithms with their settings, each with its own grid, run in this order (each
    /// algorithm at most once). Default `[vpg]` with the default preset's settings.
    pub algos: Vec<AlgoConfig>,
    /// Learning rates (ARS: step sizes) for every algorithm; `None`: each algorithm's own
    /// setting in `base` (one value). Default the paper's {0.001, 0.003, 0.01, 0.03}.
    pub lrs: Option<Vec<f64>>,
    /// Discount factors for every algorithm that discounts (ARS does not: its gamma axis is
    /// dropped); `None`: each algorithm's own setting. Default the paper's
    /// {0.9, 0.95, 0.99, 0.995}.
    pub gammas: Option<Vec<f64>>,
    /// Seeds per cell: `base.seed + i` for `i < seeds`. Default 20.
    pub seeds: u32,
    /// Every other setting (the trial cap included); `base.algo` is replaced by each of
    /// `algos`.
    pub base: TrainConfig,
}

impl Default for SweepConfig {
    fn default() -> Self {
        Self {
            algos: vec![Preset::Default.algo(Algo::Vpg)],
            lrs: Some(PAPER_LRS.to_vec()),
            gammas: Some(PAPER_GAMMAS.to_vec()),
            seeds: 20,
            base: TrainConfig::default(),
        }
    }
}

/// One run of the grid (a row of `sweep.csv`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunResult {
    /// Algorithm.
    pub algo: &'static str,
    /// Learning rate (ARS: step size).
    pub lr: f64,
    /// Discount factor (empty for ARS, which does not discount).
    pub gamma: Option<f64>,
    /// Seed.
    pub seed: u64,
    /// How the run ended: `success`, `trial_cap` or `diverged`.
    pub outcome: &'static str,
    /// Met the success criterion within the cap.
    pub success: bool,
    /// Trials (episodes, over every parallel environment) to success, or to the cap.
    pub trials: u32,
    /// Environment steps (the gate's validation episodes included).
    pub steps: u64,
    /// Restarts (VPG).
    pub restarts: u32,
    /// Wall time, s.
    pub wall_seconds: f64,
}

impl RunResult {
    /// The row of the run of `cfg` that ended with `out` (the same row whoever ran it: `sip
    /// sweep`, or a sweep on a cluster through `sip_py`).
    pub fn of(cfg: &TrainConfig, out: &Outcome) -> Self {
        Self {
            algo: cfg.algo.name(),
            lr: cfg.lr(),
            gamma: cfg.gamma_path().map(|_| cfg.gamma()),
            seed: cfg.seed,
            outcome: out.stop.name(),
            success: out.success,
            trials: out.trials,
            steps: out.steps + out.gate.steps,
            restarts: out.restarts,
            wall_seconds: out.wall_seconds,
        }
    }

    /// A row read back from its JSON form (as [`serde`] writes it); `None` when a field is
    /// missing, has the wrong type, or names an unknown algorithm or outcome.
    pub fn from_json(v: &serde_json::Value) -> Option<Self> {
        let algo = Algo::from_name(v.get("algo")?.as_str()?)?.name();
        let outcome = ["success", "trial_cap", "diverged", "interrupted"]
            .into_iter()
            .find(|o| Some(*o) == v.get("outcome").and_then(|o| o.as_str()))?;
        let gamma = match v.get("gamma")? {
            serde_json::Value::Null => None,
            g => Some(g.as_f64()?),
        };
        Some(Self {
            algo,
            lr: v.get("lr")?.as_f64()?,
            gamma,
            seed: v.get("seed")?.as_u64()?,
            outcome,
            success: v.get("success")?.as_bool()?,
            trials: u32::try_from(v.get("trials")?.as_u64()?).ok()?,
            steps: v.get("steps")?.as_u64()?,
            restarts: u32::try_from(v.get("restarts")?.as_u64()?).ok()?,
            wall_seconds: v.get("wall_seconds")?.as_f64()?,
        })
    }
}

/// How a sweep's learning rates or discount factors are given: the paper's grid, each
/// algorithm's own setting, or a list.
#[derive(Debug, Clone, PartialEq)]
pub enum Axis {
    /// The paper's values.
    Paper,
    /// Each algorithm's own setting.
    Own,
    /// These values.
    List(Vec<f64>),
}

impl Axis {
    /// The axis of [`SweepConfig`]: `None` (not given) is the paper's grid for a sweep of VPG
    /// alone and each algorithm's own setting otherwise (`sip sweep`'s default).
    pub fn resolve(given: Option<Axis>, paper: &[f64], algos: &[Algo]) -> Option<Vec<f64>> {
        match given {
            None if algos == [Algo::Vpg] => Some(paper.to_vec()),
            None | Some(Axis::Own) => None,
            Some(Axis::Paper) => Some(paper.to_vec()),
            Some(Axis::List(v)) => Some(v),
        }
    }
}

/// Statistics of one (algo, lr, gamma) cell.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CellStats {
    /// Algorithm.
    pub algo: &'static str,
    /// Learning rate.
    pub lr: f64,
    /// Discount factor (`None` for ARS).
    pub gamma: Option<f64>,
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

/// The paper's summary figures, over one algorithm's runs.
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

/// Median, 90th percentile and worst of a figure over the successful runs (NaN when none).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Spread {
    /// Median.
    pub median: f64,
    /// 90th percentile (nearest rank).
    pub p90: f64,
    /// Largest.
    pub worst: f64,
}

impl Spread {
    fn of(v: &[f64]) -> Self {
        let mut s = v.to_vec();
        s.sort_by(f64::total_cmp);
        let p90 = match s.len() {
            0 => f64::NAN,
            n => s[(9 * n).div_ceil(10) - 1],
        };
        Self { median: median(&s), p90, worst: s.last().copied().unwrap_or(f64::NAN) }
    }

    /// `p90 / median`: the spread the paper complains of (NaN when undefined).
    pub fn ratio(&self) -> f64 {
        self.p90 / self.median
    }
}

/// One algorithm's figures: the paper's, and the distribution to success of trials,
/// environment steps and wall seconds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AlgoStats {
    /// Algorithm.
    pub algo: &'static str,
    /// Runs.
    pub runs: u32,
    /// The paper's figures.
    pub overall: Overall,
    /// Trials to success.
    pub trials: Spread,
    /// Environment steps to success.
    pub steps: Spread,
    /// Wall seconds to success (one thread per run).
    pub wall_seconds: Spread,
}

/// The largest grid a sweep runs (every algorithm's lrs x gammas x seeds together): memory for
/// the results stays below about 100 MB.
pub const MAX_RUNS: u64 = 1_000_000;

/// What a sweep produced.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepResults {
    /// Every finished run, in grid order (algorithm, lr, gamma, then seed).
    pub runs: Vec<RunResult>,
    /// Runs in the grid.
    pub planned: u64,
    /// The sweep was stopped before every run finished.
    pub interrupted: bool,
}

/// One algorithm's cells.
#[derive(Debug, Clone, PartialEq)]
struct Grid {
    base: TrainConfig,
    lrs: Vec<f64>,
    gammas: Vec<Option<f64>>,
}

impl Grid {
    fn cells(&self) -> u64 {
        self.lrs.len() as u64 * self.gammas.len() as u64
    }
}

impl SweepConfig {
    /// `algo`'s grid: the base settings with `algo` set, its learning rates and discount
    /// factors.
    fn grid(&self, algo: &AlgoConfig) -> Grid {
        let base = TrainConfig { algo: *algo, ..self.base.clone() };
        let lrs = self.lrs.clone().unwrap_or_else(|| vec![base.lr()]);
        let gammas = match base.gamma_path() {
            None => vec![None],
            Some(_) => self.gammas.clone().unwrap_or_else(|| vec![base.gamma()]).into_iter().map(Some).collect(),
        };
        Grid { base, lrs, gammas }
    }

    /// Runs in the grid.
    pub fn runs(&self) -> u64 {
        self.algos.iter().map(|a| self.grid(a).cells()).sum::<u64>().saturating_mul(self.seeds as u64)
    }

    /// Check the grid and every cell's settings; errors name the setting.
    pub fn validate(&self) -> Result<(), Error> {
        if self.base.task != sip_dynamics::Task::Balance {
            return Err(Error::config(
                "task",
                "a sweep studies the balance task (the swing-up trains one run at a time: `sip train --task swingup`)",
            ));
        }
        if self.algos.is_empty() {
            return Err(Error::config("algos", "needs at least one algorithm"));
        }
        let named = |k: usize| self.algos[k].algo();
        if let Some((i, a)) = self.algos.iter().enumerate().find(|(i, a)| (0..*i).any(|k| named(k) == a.algo())) {
            return Err(Error::config("algos", format!("{} is listed twice (entry {})", a.name(), i + 1)));
        }
        if self.lrs.as_ref().is_some_and(|v| v.is_empty()) {
            return Err(Error::config("lrs", "needs at least one learning rate"));
        }
        if self.gammas.as_ref().is_some_and(|v| v.is_empty()) {
            return Err(Error::config("gammas", "needs at least one discount factor"));
        }
        if self.seeds == 0 {
            return Err(Error::config("seeds", "must be >= 1"));
        }
        if self.runs() > MAX_RUNS {
            return Err(Error::config("seeds", format!("the grid has {} runs; at most {MAX_RUNS}", self.runs())));
        }
        for algo in &self.algos {
            let g = self.grid(algo);
            g.base.validate()?;
            let (lr0, gamma0) = (g.base.lr(), g.base.gamma());
            for &lr in &g.lrs {
                g.base.with_lr_gamma(lr, gamma0).validate().map_err(|e| rename(e, "lrs"))?;
            }
            for gamma in g.gammas.iter().flatten() {
                g.base.with_lr_gamma(lr0, *gamma).validate().map_err(|e| rename(e, "gammas"))?;
            }
        }
        Ok(())
    }

    /// The settings of run `i` of the grid (algorithm-major, then lr, gamma and seed).
    pub fn job(&self, mut i: u64) -> TrainConfig {
        let seeds = self.seeds as u64;
        for algo in &self.algos {
            let g = self.grid(algo);
            let n = g.cells() * seeds;
            if i < n {
                let per_lr = g.gammas.len() as u64 * seeds;
                let lr = g.lrs[(i / per_lr) as usize];
                let gamma = g.gammas[((i % per_lr) / seeds) as usize].unwrap_or_else(|| g.base.gamma());
                return TrainConfig { seed: g.base.seed.wrapping_add(i % seeds), ..g.base.with_lr_gamma(lr, gamma) };
            }
            i -= n;
        }
        // Only for i >= runs(), which run_sweep never asks for.
        self.base.clone()
    }
}

impl SweepConfig {
    /// The index in the grid of the run `r` is the row of (its algorithm, lr, gamma and seed),
    /// the inverse of [`SweepConfig::job`]; `None` when the grid has no such run.
    pub fn job_index(&self, r: &RunResult) -> Option<u64> {
        let seeds = self.seeds as u64;
        let mut offset = 0;
        for algo in &self.algos {
            let g = self.grid(algo);
            if algo.name() == r.algo {
                let l = g.lrs.iter().position(|&x| x == r.lr)? as u64;
                let k = g.gammas.iter().position(|&x| x == r.gamma)? as u64;
                let s = r.seed.wrapping_sub(g.base.seed);
                return (s < seeds).then(|| offset + (l * g.gammas.len() as u64 + k) * seeds + s);
            }
            offset += g.cells() * seeds;
        }
        None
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
            let r = RunResult::of(&c, &out);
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

/// Per-cell statistics (grid order) and each algorithm's figures.
pub fn summarise(cfg: &SweepConfig, results: &[RunResult]) -> (Vec<CellStats>, Vec<AlgoStats>) {
    let mut cells = Vec::new();
    let mut algos = Vec::new();
    for algo in &cfg.algos {
        let g = cfg.grid(algo);
        let name = algo.name();
        let first = cells.len();
        for &lr in &g.lrs {
            for &gamma in &g.gammas {
                let runs: Vec<&RunResult> =
                    results.iter().filter(|r| r.algo == name && r.lr == lr && r.gamma == gamma).collect();
                let ok: Vec<f64> = runs.iter().filter(|r| r.success).map(|r| r.trials as f64).collect();
                cells.push(CellStats {
                    algo: name,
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
        let mine = &cells[first..];
        let runs: Vec<&RunResult> = results.iter().filter(|r| r.algo == name).collect();
        let ok: Vec<&RunResult> = runs.iter().copied().filter(|r| r.success).collect();
        let trials: Vec<f64> = ok.iter().map(|r| r.trials as f64).collect();
        let good: Vec<f64> = ok
            .iter()
            .filter(|r| mine.iter().any(|c| c.lr == r.lr && c.gamma == r.gamma && c.success_rate >= POOR_CELL_RULE))
            .map(|r| r.trials as f64)
            .collect();
        let overall = Overall {
            success_rate: ok.len() as f64 / runs.len().max(1) as f64,
            mean_trials: mean(&trials),
            mean_trials_good_cells: mean(&good),
            best_trials: ok.iter().map(|r| r.trials).min().unwrap_or(0),
            poor_cells: mine.iter().filter(|c| c.success_rate < POOR_CELL_RULE).count() as u32,
            diverged: runs.iter().filter(|r| r.outcome == "diverged").count() as u32,
        };
        algos.push(AlgoStats {
            algo: name,
            runs: runs.len() as u32,
            overall,
            trials: Spread::of(&trials),
            steps: Spread::of(&ok.iter().map(|r| r.steps as f64).collect::<Vec<_>>()),
            wall_seconds: Spread::of(&ok.iter().map(|r| r.wall_seconds).collect::<Vec<_>>()),
        });
    }
    (cells, algos)
}

/// `sweep.csv`.
pub fn csv(results: &[RunResult]) -> Result<Vec<u8>, Error> {
    let mut w = ::csv::Writer::from_writer(Vec::new());
    for r in results {
        w.serialize(r)?;
    }
    w.into_inner().map_err(|e| Error::Csv(e.into_error().into()))
}

/// `sweep.md`: the per-cell table, each algorithm's spread to success, and the paper's figures
/// beside each algorithm's.
pub fn markdown(cfg: &SweepConfig, results: &SweepResults, cells: &[CellStats], algos: &[AlgoStats]) -> String {
    let mut s = String::new();
    let b = &cfg.base;
    let names: Vec<&str> = cfg.algos.iter().map(|a| a.name()).collect();
    let _ = writeln!(
        s,
        "# Sweep: {} x lr x gamma x {} seeds (trial cap {}, success: {})\n",
        names.join(", "),
        cfg.seeds,
        b.max_trials,
        if !b.gate.is_paper() {
            format!("the gate, {} episodes of {} s", b.gate.episodes, b.gate.seconds)
        } else {
            format!("the first {}-step episode", b.success_steps)
        }
    );
    if results.interrupted {
        let _ = writeln!(
            s,
            "**Interrupted: {} of {} runs finished; the figures below cover those only.**\n",
            results.runs.len(),
            results.planned
        );
    }
    let f = |v: f64| if v.is_nan() { "-".to_string() } else { format!("{v:.0}") };
    let _ = writeln!(s, "| algo | lr | gamma | success | mean trials | median trials | best | wall (s) |");
    let _ = writeln!(s, "|---|---:|---:|---:|---:|---:|---:|---:|");
    for c in cells {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:.0} % | {} | {} | {} | {:.1} |",
            c.algo,
            c.lr,
            c.gamma.map_or("-".to_string(), |g| g.to_string()),
            100.0 * c.success_rate,
            f(c.mean_trials),
            f(c.median_trials),
            if c.best_trials > 0 { c.best_trials.to_string() } else { "-".into() },
            c.wall_seconds
        );
    }
    let _ = writeln!(s, "\nTo success, over the successful runs (median / p90 / worst; p90/median of env-steps):\n");
    let _ = writeln!(s, "| algo | success | trials | env-steps | p90/median | wall |");
    let _ = writeln!(s, "|---|---:|---:|---:|---:|---:|");
    let g = |v: f64| match v {
        v if v.is_nan() => "-".to_string(),
        v if v < 0.1 => format!("{:.2} ms", 1e3 * v),
        v => format!("{v:.2} s"),
    };
    for a in algos {
        let _ = writeln!(
            s,
            "| {} | {:.0} % of {} | {} / {} / {} | {} / {} / {} | {} | {} / {} / {} |",
            a.algo,
            100.0 * a.overall.success_rate,
            a.runs,
            f(a.trials.median),
            f(a.trials.p90),
            f(a.trials.worst),
            f(a.steps.median),
            f(a.steps.p90),
            f(a.steps.worst),
            if a.steps.ratio().is_nan() { "-".to_string() } else { format!("{:.2}", a.steps.ratio()) },
            g(a.wall_seconds.median),
            g(a.wall_seconds.p90),
            g(a.wall_seconds.worst),
        );
    }
    let _ = write!(s, "\n| figure | the paper |");
    for a in algos {
        let _ = write!(s, " {} |", a.algo);
    }
    let _ = write!(s, "\n|---|---:|");
    for _ in algos {
        let _ = write!(s, "---:|");
    }
    let _ = writeln!(s);
    let row = |s: &mut String, label: &str, paper: &str, v: &dyn Fn(&AlgoStats) -> String| {
        let _ = write!(s, "| {label} | {paper} |");
        for a in algos {
            let _ = write!(s, " {} |", v(a));
        }
        let _ = writeln!(s);
    };
    row(&mut s, "runs succeeding", "91 %", &|a| format!("{:.0} %", 100.0 * a.overall.success_rate));
    row(&mut s, "mean trials (successful runs)", "807", &|a| f(a.overall.mean_trials));
    row(&mut s, &format!("mean trials, poor cells (< {:.0} % success) dropped", 100.0 * POOR_CELL_RULE), "355", &|a| {
        format!("{} ({} poor)", f(a.overall.mean_trials_good_cells), a.overall.poor_cells)
    });
    row(&mut s, "median trials", "-", &|a| f(a.trials.median));
    row(&mut s, "best run (trials)", "54", &|a| {
        if a.overall.best_trials > 0 { a.overall.best_trials.to_string() } else { "-".into() }
    });
    if algos.iter().any(|a| a.overall.diverged > 0) {
        row(&mut s, "runs that diverged", "-", &|a| a.overall.diverged.to_string());
    }
    s
}
