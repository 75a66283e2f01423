//! The native half of `sip_py.sweep`: the grid of `sip sweep` (the same jobs, in the same
//! order), one run of it, and the report, so that a sweep scheduled by Ray Tune produces the
//! rows, policies, `sweep.csv` and `sweep.md` that `sip sweep` does.
//!
//! A plan is a JSON object: `algos` (names; default the settings' algorithm), `lrs` and
//! `gammas` (`"paper"`, `"own"`, a list, or absent: `sip sweep`'s defaults), `seeds` (per cell,
//! default 20), and `settings` (any `TrainConfig` keys, with `preset`, default `"nominal"`).

use crate::ConfigError;
use crate::policy::{Policy, run_training, train_config, trained_weights};
use pyo3::prelude::*;
use serde_json::{Map, Value};
use sip_train::Algo;
use sip_train::train::sweep::{
    Axis, PAPER_GAMMAS, PAPER_LRS, RunResult, SweepConfig, SweepResults, csv, markdown, summarise,
};

fn axis(v: Option<&Value>, key: &str) -> Result<Option<Axis>, String> {
    match v {
        None | Some(Value::Null) => Ok(None),
        Some(Value::String(s)) if s == "paper" => Ok(Some(Axis::Paper)),
        Some(Value::String(s)) if s == "own" => Ok(Some(Axis::Own)),
        Some(Value::Array(a)) => a
            .iter()
            .map(|x| x.as_f64().filter(|f| f.is_finite()))
            .collect::<Option<Vec<f64>>>()
            .map(|v| Some(Axis::List(v)))
            .ok_or_else(|| format!("{key}: every entry must be a finite number")),
        Some(other) => Err(format!("{key}: expected \"paper\", \"own\" or a list of numbers, got {other}")),
    }
}

/// The validated grid of a plan.
fn plan(json: &str) -> Result<SweepConfig, String> {
    let Ok(Value::Object(mut obj)) = serde_json::from_str::<Value>(json) else {
        return Err("the plan must be a JSON object".into());
    };
    let known = ["algos", "lrs", "gammas", "seeds", "settings"];
    if let Some(k) = obj.keys().find(|k| !known.contains(&k.as_str())) {
        return Err(format!("unknown plan key `{k}` (known: {})", known.join(", ")));
    }
    let mut settings = match obj.remove("settings") {
        None | Some(Value::Null) => Map::new(),
        Some(Value::Object(m)) => m,
        Some(other) => return Err(format!("settings: expected a mapping, got {other}")),
    };
    settings.entry("preset").or_insert_with(|| Value::String("nominal".into()));
    let base = train_config(&Value::Object(settings.clone()).to_string())?;
    let names: Vec<Algo> = match obj.get("algos") {
        None | Some(Value::Null) => vec![base.algo.algo()],
        Some(Value::Array(a)) => a
            .iter()
            .map(|x| {
                let name = x.as_str().unwrap_or_default();
                Algo::from_name(name).ok_or_else(|| format!("algos: unknown algorithm `{x}` (vpg, ppo or ars)"))
            })
            .collect::<Result<_, _>>()?,
        Some(other) => return Err(format!("algos: expected a list of names, got {other}")),
    };
    // Each algorithm takes the settings over the preset's settings of it (as `sip sweep` does).
    let mut algos = Vec::with_capacity(names.len());
    for algo in &names {
        let mut own = settings.clone();
        match own.get_mut("algo") {
            Some(Value::Object(t)) => {
                t.insert("name".into(), Value::String(algo.name().into()));
            }
            _ => {
                own.insert("algo".into(), Value::String(algo.name().into()));
            }
        }
        algos.push(train_config(&Value::Object(own).to_string())?.algo);
    }
    let seeds = match obj.get("seeds") {
        None | Some(Value::Null) => 20,
        Some(v) => v.as_u64().and_then(|n| u32::try_from(n).ok()).ok_or("seeds: expected an integer in 1..=2^32-1")?,
    };
    let cfg = SweepConfig {
        lrs: Axis::resolve(axis(obj.get("lrs"), "lrs")?, &PAPER_LRS, &names),
        gammas: Axis::resolve(axis(obj.get("gammas"), "gammas")?, &PAPER_GAMMAS, &names),
        algos,
        seeds,
        base,
    };
    cfg.validate().map_err(|e| e.to_string())?;
    Ok(cfg)
}

/// `(runs, max_trials)`: the number of runs in the plan's grid and its trial cap (validating
/// the plan: errors name the key).
#[pyfunction]
pub fn sweep_runs(plan_json: &str) -> PyResult<(u64, u32)> {
    let cfg = plan(plan_json).map_err(ConfigError::new_err)?;
    Ok((cfg.runs(), cfg.base.max_trials))
}

/// Check that `overrides_json` (settings laid over every run) is valid for every algorithm of
/// the plan; the error names the setting.
#[pyfunction]
pub fn sweep_check(plan_json: &str, overrides_json: &str) -> PyResult<()> {
    let cfg = plan(plan_json).map_err(ConfigError::new_err)?;
    let Ok(Value::Object(m)) = serde_json::from_str::<Value>(overrides_json) else {
        return Err(ConfigError::new_err("overrides must be a JSON object"));
    };
    for &algo in &cfg.algos {
        let base = sip_train::TrainConfig { algo, ..cfg.base.clone() };
        base.with_overrides(&m).map_err(|e| ConfigError::new_err(e.to_string()))?;
    }
    Ok(())
}

/// Run `index` of the plan's grid, with `overrides_json` (a JSON object of `TrainConfig` keys,
/// possibly empty) laid over it, with the GIL released. Returns `(row_json, policy)`: the row
/// is `sip sweep`'s.
#[pyfunction]
pub fn sweep_run(py: Python<'_>, plan_json: &str, index: u64, overrides_json: &str) -> PyResult<(String, Policy)> {
    let cfg = plan(plan_json).map_err(ConfigError::new_err)?;
    if index >= cfg.runs() {
        return Err(ConfigError::new_err(format!("run {index} is outside the grid of {} runs", cfg.runs())));
    }
    let mut job = cfg.job(index);
    match serde_json::from_str::<Value>(overrides_json) {
        Ok(Value::Object(m)) if m.is_empty() => {}
        Ok(Value::Object(m)) => job = job.with_overrides(&m).map_err(|e| ConfigError::new_err(e.to_string()))?,
        _ => return Err(ConfigError::new_err("overrides must be a JSON object")),
    }
    let out = run_training(py, &job)?;
    let row = serde_json::to_string(&RunResult::of(&job, &out)).map_err(|e| ConfigError::new_err(e.to_string()))?;
    Ok((row, Policy::from_network(trained_weights(&job, &out))?))
}

/// `(sweep.csv, sweep.md)` of the plan for the finished rows (a JSON list of rows as
/// [`sweep_run`] returns them, in any order; extra keys are ignored): the same text `sip sweep`
/// writes for the same rows. Fewer rows than the grid marks the report interrupted.
#[pyfunction]
pub fn sweep_report(plan_json: &str, rows_json: &str) -> PyResult<(String, String)> {
    let cfg = plan(plan_json).map_err(ConfigError::new_err)?;
    let Ok(Value::Array(rows)) = serde_json::from_str::<Value>(rows_json) else {
        return Err(ConfigError::new_err("rows must be a JSON list"));
    };
    let mut runs = rows
        .iter()
        .enumerate()
        .map(|(i, r)| {
            RunResult::from_json(r).ok_or_else(|| ConfigError::new_err(format!("row {i} is not a sweep row: {r}")))
        })
        .collect::<PyResult<Vec<_>>>()?;
    // Grid order (algorithm as listed, then lr, gamma and seed), as `sip sweep` writes it.
    if let Some(r) = runs.iter().find(|r| cfg.job_index(r).is_none()) {
        return Err(ConfigError::new_err(format!("a row is not a run of this grid: {r:?}")));
    }
    runs.sort_by_key(|r| cfg.job_index(r));
    let planned = cfg.runs();
    let results = SweepResults { interrupted: (runs.len() as u64) < planned, runs, planned };
    let (cells, algos) = summarise(&cfg, &results.runs);
    let text = csv(&results.runs).map_err(|e| ConfigError::new_err(e.to_string()))?;
    let csv = String::from_utf8(text).map_err(|e| ConfigError::new_err(e.to_string()))?;
    Ok((csv, markdown(&cfg, &results, &cells, &algos)))
}
