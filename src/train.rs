//! `sip train` (and the `train` binary) and `sip sweep`.

use crate::cli::{SweepArgs, TrainArgs};
use crate::{CmdResult, Failure, parse_floats, usage};
use indicatif::{ProgressBar, ProgressStyle};
use serde_json::json;
use sip_dynamics::{Integrator, State};
use sip_policy::InitScheme;
use sip_policy::file::{Weights, with_policy};
use sip_train::eval::{balance_test, tap_test, trace};
use sip_train::report::{learning_curve_svg, rollout_svg, training_csv, write_file};
use sip_train::sweep::{SweepConfig, markdown, run_sweep, summarise};
use sip_train::{Preset, TrainConfig, Trainer};
use std::io::Write;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// The initial state of the rollout plots: a 0.02 rad (1.1 deg) tilt at rest.
pub const PLOT_INITIAL: State = State::new(0.0, 0.02, 0.0, 0.0);

/// Resolve `--preset`, then `--config`, then the individual flags into a validated config.
/// Errors name the flag (or the config-file key).
pub fn resolve(args: &TrainArgs) -> CmdResult<TrainConfig> {
    let preset = match args.preset.as_deref() {
        None => Preset::Default,
        Some(p) => Preset::from_name(p).ok_or_else(|| usage(format!("--preset: unknown preset `{p}`")))?,
    };
    let mut cfg = TrainConfig::preset(preset);
    if let Some(path) = &args.config {
        let text = std::fs::read_to_string(path).map_err(|e| usage(format!("--config: {path}: {e}")))?;
        // Keys absent from the file keep the preset's values.
        let mut base = toml::Table::try_from(&cfg).map_err(|e| Failure::Runtime(e.into()))?;
        let file: toml::Table = toml::from_str(&text).map_err(|e| usage(format!("--config: {path}: {e}")))?;
        for (k, v) in file {
            if !base.contains_key(&k) {
                return Err(usage(format!("--config: {path}: unknown setting `{k}`")));
            }
            base.insert(k, v);
        }
        cfg = toml::Value::Table(base).try_into().map_err(|e| usage(format!("--config: {path}: {e}")))?;
    }
    macro_rules! set {
        ($($f:ident),*) => { $( if let Some(v) = args.$f { cfg.$f = v; } )* };
    }
    set!(seed, max_trials, success_steps, lr, gamma, entropy_coef, norm_eps, failure_reward, hidden, mean_scale);
    set!(std_scale, std_floor, restart_after, polish_trials, polish_lr, eval_episodes, eval_seconds, tap_alpha_dot);
    if let Some(s) = &args.init {
        cfg.init = InitScheme::from_name(s).ok_or_else(|| usage(format!("--init: unknown scheme `{s}`")))?;
    }
    if let Some(s) = &args.integrator {
        cfg.integrator = Integrator::from_name(s).ok_or_else(|| usage(format!("--integrator: unknown `{s}`")))?;
    }
    if let Some(s) = &args.obs_scale {
        cfg.obs_scale = parse_floats::<4>("--obs-scale", s)?;
    }
    if let Some(s) = &args.reset_low {
        cfg.reset_low = parse_floats::<4>("--reset-low", s)?;
    }
    if let Some(s) = &args.reset_high {
        cfg.reset_high = parse_floats::<4>("--reset-high", s)?;
    }
    cfg.validate().map_err(|e| match e {
        sip_train::Error::Config { field, problem } => {
            let flag = field.split('/').map(|f| format!("--{}", f.replace('_', "-"))).collect::<Vec<_>>().join("/");
            usage(format!("{flag}: {problem}"))
        }
        other => usage(other),
    })?;
    Ok(cfg)
}

fn runtime<E: std::fmt::Display>(e: E) -> Failure {
    Failure::Runtime(anyhow::anyhow!("{e}"))
}

/// Run `sip train`. Exit status: 0 on success, 1 when the trial cap is reached, 130 after Ctrl-C
/// (the best policy so far and a summary marked incomplete are written).
pub fn run(args: TrainArgs, out: &mut dyn Write) -> CmdResult {
    let cfg = resolve(&args)?;
    let dir = PathBuf::from(args.out.clone().unwrap_or_else(|| format!("runs/seed-{}", cfg.seed)));
    std::fs::create_dir_all(&dir).map_err(|e| usage(format!("--out: {}: {e}", dir.display())))?;
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        // A second handler cannot be installed in the same process (tests call run twice): ignore.
        let _ = ctrlc::set_handler(move || stop.store(true, Ordering::SeqCst));
    }
    let bar = if args.quiet { ProgressBar::hidden() } else { ProgressBar::new(cfg.max_trials as u64) };
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:30}] trial {pos}/{len} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    let start = Instant::now();
    let (mut best, mut steps) = (0u32, 0u64);
    let trainer = Trainer::new(&cfg).map_err(usage)?;
    let outcome = trainer
        .run(&stop, &mut |r| {
            best = best.max(r.length);
            steps += r.length as u64;
            let rate = steps as f64 / start.elapsed().as_secs_f64().max(1e-9);
            bar.set_position(r.trial as u64);
            bar.set_message(format!("last {} best {} | {:.2}M steps/s", r.length, best, rate / 1e6));
        })
        .map_err(runtime)?;
    bar.finish_and_clear();

    let mut weights = Weights::from_train(&outcome.policy);
    weights.metadata.insert(
        "training".into(),
        json!({"success": outcome.success, "trials": outcome.trials, "seed": cfg.seed, "tool": concat!("sip ", env!("CARGO_PKG_VERSION"))}),
    );
    let env_cfg = cfg.env_config();
    let mut summary = json!({
        "success": outcome.success,
        "complete": !outcome.interrupted,
        "interrupted": outcome.interrupted,
        "trials": outcome.trials,
        "steps": outcome.steps,
        "restarts": outcome.restarts,
        "best_length": outcome.best_length,
        "wall_seconds": outcome.wall_seconds,
        "steps_per_second": outcome.steps as f64 / outcome.wall_seconds.max(1e-9),
        "seed": cfg.seed,
    });
    let mut traces = None;
    if !outcome.interrupted {
        let eval = with_policy!(&weights, p => {
            let mut ctrl = |s: &State| p.mean_action(s.to_array().map(|v| v as f32)) as f64;
            let balance = balance_test(&mut ctrl, &env_cfg, cfg.eval_episodes, cfg.eval_seconds, sip_train::vpg::derive_seed(cfg.seed, 99));
            let tap = tap_test(&mut ctrl, &env_cfg, PLOT_INITIAL, cfg.tap_alpha_dot);
            let plain = trace(&mut ctrl, &env_cfg, PLOT_INITIAL, 20.0, None);
            (balance, tap, plain)
        })
        .map_err(runtime)?;
        let (balance, tap, plain) = (eval.0.map_err(runtime)?, eval.1.map_err(runtime)?, eval.2.map_err(runtime)?);
        summary["evaluation"] = json!({"balance": balance, "tap": tap.0});
        traces = Some((plain.0, tap.1));
    }

    // Files: each written atomically.
    weights.save(dir.join("policy.json")).map_err(runtime)?;
    let toml_text = toml::to_string(&cfg).map_err(runtime)?;
    write_file(&dir, "config.toml", toml_text.as_bytes()).map_err(runtime)?;
    write_file(&dir, "training.csv", &training_csv(&outcome.history).map_err(runtime)?).map_err(runtime)?;
    write_file(
        &dir,
        "learning_curve.svg",
        learning_curve_svg(&outcome.history, cfg.success_steps).map_err(runtime)?.as_bytes(),
    )
    .map_err(runtime)?;
    if let Some((plain, tapped)) = &traces {
        let svg = rollout_svg(&[("unperturbed", plain), ("tap at 10 s", tapped)]).map_err(runtime)?;
        write_file(&dir, "rollout.svg", svg.as_bytes()).map_err(runtime)?;
    }
    let text = serde_json::to_string_pretty(&summary).map_err(runtime)? + "\n";
    write_file(&dir, "summary.json", text.as_bytes()).map_err(runtime)?;

    let verdict = if outcome.interrupted {
        "interrupted".to_string()
    } else if outcome.success {
        format!("success after {} trials", outcome.trials)
    } else {
        format!("no success within {} trials (best {} steps)", cfg.max_trials, outcome.best_length)
    };
    let w = |out: &mut dyn Write, s: String| writeln!(out, "{s}").map_err(runtime);
    w(
        out,
        format!(
            "{verdict}: {} steps in {:.2} s ({:.2}M steps/s)",
            outcome.steps,
            outcome.wall_seconds,
            outcome.steps as f64 / outcome.wall_seconds.max(1e-9) / 1e6
        ),
    )?;
    if let Some(e) = summary.get("evaluation") {
        let b = &e["balance"];
        w(
            out,
            format!(
                "balance test: {}/{} episodes balanced {} s (mean {:.1} s); tap test ({} rad/s at 10 s): {}",
                b["survived"],
                b["episodes"],
                cfg.eval_seconds,
                b["mean_seconds"].as_f64().unwrap_or(0.0),
                cfg.tap_alpha_dot,
                if e["tap"]["survived"] == true { "recovered" } else { "fell" }
            ),
        )?;
    }
    w(out, format!("wrote {}", dir.display()))?;
    if outcome.interrupted {
        return Err(Failure::Interrupted);
    }
    if !outcome.success {
        return Err(Failure::Runtime(anyhow::anyhow!("trial cap reached without success")));
    }
    Ok(())
}

/// Run `sip sweep`.
pub fn sweep(args: SweepArgs, out: &mut dyn Write) -> CmdResult {
    let base = resolve(&args.train)?;
    let parse_list = |flag: &str, s: &str| -> CmdResult<Vec<f64>> {
        s.split(',')
            .map(|p| {
                p.trim()
                    .parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| usage(format!("{flag}: `{p}` is not a number")))
            })
            .collect()
    };
    let cfg = SweepConfig {
        lrs: parse_list("--lrs", &args.lrs)?,
        gammas: parse_list("--gammas", &args.gammas)?,
        seeds: args.seeds,
        base,
    };
    if args.seeds == 0 {
        return Err(usage("--seeds: must be >= 1"));
    }
    let dir = PathBuf::from(args.train.out.clone().unwrap_or_else(|| "runs/sweep".into()));
    std::fs::create_dir_all(&dir).map_err(|e| usage(format!("--out: {}: {e}", dir.display())))?;
    let total = (cfg.lrs.len() * cfg.gammas.len()) as u64 * cfg.seeds as u64;
    let bar = if args.train.quiet { ProgressBar::hidden() } else { ProgressBar::new(total) };
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:30}] run {pos}/{len} eta {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.enable_steady_tick(Duration::from_millis(500));
    let stop = AtomicBool::new(false);
    let pool = rayon::ThreadPoolBuilder::new().num_threads(args.threads.unwrap_or(0)).build().map_err(runtime)?;
    let results = pool.install(|| run_sweep(&cfg, &stop, &|_| bar.inc(1))).map_err(usage)?;
    bar.finish_and_clear();
    let (cells, overall) = summarise(&cfg, &results);
    write_file(&dir, "sweep.csv", &sip_train::sweep::csv(&results).map_err(runtime)?).map_err(runtime)?;
    let md = markdown(&cfg, &cells, &overall);
    write_file(&dir, "sweep.md", md.as_bytes()).map_err(runtime)?;
    write!(out, "{md}").map_err(runtime)?;
    writeln!(out, "wrote {}", dir.display()).map_err(runtime)?;
    Ok(())
}
