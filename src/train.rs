//! `sip train` (and the `train` binary) and `sip sweep`.

use crate::cli::{SweepArgs, TrainArgs, TrainCommand};
use crate::{CmdResult, Failure, Flag, parse_floats, parse_list, runtime, signals, usage};
use indicatif::{ProgressBar, ProgressStyle};
use serde_json::json;
use sip_dynamics::{DisturbanceConfig, State, Tap};
use sip_policy::file::Weights;
use sip_train::evaluate::scenario::Settle;
use sip_train::evaluate::{ScenarioReport, ScenarioSpec, Start, TracePoint, policy_controller, run_spec};
use sip_train::output::{RunDir, read_text};
use sip_train::report::{learning_curve_svg, rollout_svg, training_csv};
use sip_train::train::sweep::{SweepConfig, markdown, run_sweep, summarise};
use sip_train::train::vpg::derive_seed;
use sip_train::{StopCause, TrainConfig, Trainer};
use std::io::Write;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

/// The initial state of the rollout plots: a 0.02 rad (1.1 deg) tilt at rest.
pub const PLOT_INITIAL: State = State::new(0.0, 0.02, 0.0, 0.0);

/// Largest `--config` file read, bytes.
const MAX_CONFIG_BYTES: u64 = 1 << 20;

/// The flag of a configuration key (`reset_low/reset_high` -> `--reset-low/--reset-high`).
fn flag_of(field: &str) -> String {
    field.split('/').map(|f| format!("--{}", f.replace('_', "-"))).collect::<Vec<_>>().join("/")
}

/// Resolve `--preset`, then `--config`, then the individual flags into a validated config.
/// Errors name the flag (or the config-file key).
pub fn resolve(args: &TrainArgs) -> CmdResult<TrainConfig> {
    let mut cfg = TrainConfig::preset(args.preset.unwrap_or(sip_train::Preset::Default));
    if let Some(path) = &args.config {
        let text = read_text(path, MAX_CONFIG_BYTES).flag("--config")?;
        let table: toml::Table = toml::from_str(&text).map_err(|e| usage(format!("--config: {path}: {e}")))?;
        let overrides = match serde_json::to_value(table) {
            Ok(serde_json::Value::Object(m)) => m,
            _ => return Err(usage(format!("--config: {path}: not a table of settings"))),
        };
        cfg = cfg.with_overrides(&overrides).map_err(|e| usage(format!("--config: {path}: {e}")))?;
    }
    macro_rules! set {
        ($($f:ident),*) => { $( if let Some(v) = args.$f { cfg.$f = v; } )* };
    }
    set!(seed, max_trials, success_steps, lr, gamma, entropy_coef, norm_eps, failure_reward, hidden, mean_scale);
    set!(std_scale, std_floor, restart_after, polish_trials, polish_lr, eval_episodes, eval_seconds, tap_alpha_dot);
    set!(init, integrator);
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
        sip_train::Error::Config { field, problem } => usage(format!("{}: {problem}", flag_of(&field))),
        other => Failure::from(other),
    })?;
    Ok(cfg)
}

fn progress(quiet: bool, len: u64, template: &str) -> ProgressBar {
    let bar = if quiet { ProgressBar::hidden() } else { ProgressBar::new(len) };
    bar.set_style(
        ProgressStyle::with_template(template).unwrap_or_else(|_| ProgressStyle::default_bar()).progress_chars("=> "),
    );
    bar
}

/// The post-training tests: balance from fresh states, the tap test, and the unperturbed trace.
struct Evaluation {
    balance: ScenarioReport,
    tap: ScenarioReport,
    traces: (Vec<TracePoint>, Vec<TracePoint>),
}

fn evaluate(cfg: &TrainConfig, weights: &Weights, interrupted: &dyn Fn() -> bool) -> CmdResult<Option<Evaluation>> {
    let mut ctrl = policy_controller(weights)?;
    let env = cfg.env_config();
    let balance = ScenarioSpec {
        name: "balance".into(),
        env,
        episodes: cfg.eval_episodes,
        seconds: cfg.eval_seconds,
        start: Start::Draw { seed: derive_seed(cfg.seed, 99) },
        settle: None,
    };
    let tapped = Tap::Pendulum { time: 10.0, delta_alpha_dot: cfg.tap_alpha_dot };
    let tap = ScenarioSpec {
        name: "tap".into(),
        env: sip_dynamics::EnvConfig { disturbance: DisturbanceConfig { tap: Some(tapped), ..env.disturbance }, ..env },
        episodes: 1,
        seconds: 20.0,
        start: Start::Fixed { state: PLOT_INITIAL, seed: 0 },
        settle: Some(Settle { time: 10.0, band_deg: 1.0 }),
    };
    let plain = ScenarioSpec { name: "unperturbed".into(), settle: None, env, ..tap.clone() };
    let (mut tr_plain, mut tr_tap) = (Vec::new(), Vec::new());
    let balance = run_spec(&mut *ctrl, &balance, None, interrupted)?;
    let tap = run_spec(&mut *ctrl, &tap, Some(&mut tr_tap), interrupted)?;
    let plain_report = run_spec(&mut *ctrl, &plain, Some(&mut tr_plain), interrupted)?;
    if !(balance.complete && tap.complete && plain_report.complete) {
        return Ok(None);
    }
    Ok(Some(Evaluation { balance, tap, traces: (tr_plain, tr_tap) }))
}

/// Run `sip train`. Exit status: 0 on success, 1 when the trial cap is reached or training
/// diverged, 130 after SIGINT, SIGTERM or SIGHUP (the best policy so far and a summary marked
/// incomplete are written in every case).
pub fn run(args: TrainCommand, out: &mut dyn Write) -> CmdResult {
    let cfg = resolve(&args.settings)?;
    let out_dir = args.out.clone().unwrap_or_else(|| format!("runs/seed-{}", cfg.seed));
    // The destination is checked (and staged) before any work is done.
    let run_dir = RunDir::create(&out_dir, "summary.json").flag("--out")?;
    let stop = signals::stop_flag();
    let bar = progress(args.quiet, cfg.max_trials as u64, "{elapsed_precise} [{bar:30}] trial {pos}/{len} {msg}");
    let start = Instant::now();
    let (mut best, mut steps) = (0u32, 0u64);
    let trainer = Trainer::new(&cfg)?;
    let outcome = trainer.run(&stop, &mut |r| {
        best = best.max(r.length);
        steps += r.length as u64;
        let rate = steps as f64 / start.elapsed().as_secs_f64().max(1e-9);
        bar.set_position(r.trial as u64);
        bar.set_message(format!("last {} best {} | {:.2}M steps/s", r.length, best, rate / 1e6));
    })?;
    bar.finish_and_clear();

    let mut weights = Weights::from_train(&outcome.policy);
    weights.metadata.insert(
        "training".into(),
        json!({"success": outcome.success, "trials": outcome.trials, "seed": cfg.seed, "tool": concat!("sip ", env!("CARGO_PKG_VERSION"))}),
    );
    let interrupted = || stop.load(Ordering::SeqCst);
    let evaluation = if outcome.interrupted { None } else { evaluate(&cfg, &weights, &interrupted)? };
    let stopped = outcome.interrupted || interrupted();
    let mut summary = json!({
        "success": outcome.success,
        "outcome": outcome.stop.name(),
        "complete": !stopped,
        "interrupted": stopped,
        "trials": outcome.trials,
        "steps": outcome.steps,
        "restarts": outcome.restarts,
        "best_length": outcome.best_length,
        "wall_seconds": outcome.wall_seconds,
        "steps_per_second": outcome.steps as f64 / outcome.wall_seconds.max(1e-9),
        "seed": cfg.seed,
    });
    if let StopCause::Diverged { trial } = outcome.stop {
        summary["diverged_at_trial"] = json!(trial);
    }
    if let Some(e) = &evaluation {
        summary["evaluation"] = json!({"balance": e.balance, "tap": e.tap});
    }

    // Every file goes into the staging directory; the run appears as a whole at commit.
    run_dir.write("policy.json", weights.to_json().as_bytes())?;
    run_dir.write("config.toml", toml::to_string(&cfg).map_err(runtime)?.as_bytes())?;
    run_dir.write("training.csv", &training_csv(&outcome.history)?)?;
    run_dir.write("learning_curve.svg", learning_curve_svg(&outcome.history, cfg.success_steps)?.as_bytes())?;
    if let Some(e) = &evaluation {
        let (plain, tapped) = &e.traces;
        let svg = rollout_svg(&[("unperturbed", plain), ("tap at 10 s", tapped)])?;
        run_dir.write("rollout.svg", svg.as_bytes())?;
    }
    run_dir.write("summary.json", (serde_json::to_string_pretty(&summary)? + "\n").as_bytes())?;
    let dir = run_dir.target().to_path_buf();
    run_dir.commit()?;

    let verdict = match outcome.stop {
        _ if stopped => "interrupted".to_string(),
        StopCause::Success => format!("success after {} trials", outcome.trials),
        StopCause::Diverged { trial } => format!("diverged at trial {trial} (kept the best finite policy)"),
        _ => format!("no success within {} trials (best {} steps)", cfg.max_trials, outcome.best_length),
    };
    writeln!(
        out,
        "{verdict}: {} steps in {:.2} s ({:.2}M steps/s)",
        outcome.steps,
        outcome.wall_seconds,
        outcome.steps as f64 / outcome.wall_seconds.max(1e-9) / 1e6
    )?;
    if let Some(e) = &evaluation {
        let b = &e.balance;
        writeln!(
            out,
            "balance test: {}/{} episodes balanced {} s (mean {:.1} s); tap test ({} rad/s at 10 s): {}",
            b.survived,
            b.episodes,
            cfg.eval_seconds,
            b.mean_survival_s,
            cfg.tap_alpha_dot,
            if e.tap.survived == 1 { "recovered" } else { "fell" }
        )?;
    }
    writeln!(out, "wrote {}", dir.display())?;
    if stopped {
        return Err(Failure::Interrupted);
    }
    match outcome.stop {
        StopCause::Success => Ok(()),
        StopCause::Diverged { trial } => Err(runtime(format!("training diverged at trial {trial}"))),
        _ => Err(runtime("trial cap reached without success")),
    }
}

/// Run `sip sweep`. Exit status 0 when the grid ran (whatever the runs' outcomes), 130 when it
/// was stopped (the finished runs are written).
pub fn sweep(args: SweepArgs, out: &mut dyn Write) -> CmdResult {
    let t = &args.train;
    for (set, flag, why) in [
        (t.lr.is_some(), "--lr", "a sweep takes its learning rates from --lrs"),
        (t.gamma.is_some(), "--gamma", "a sweep takes its discount factors from --gammas"),
        (t.eval_episodes.is_some(), "--eval-episodes", "a sweep runs no post-training evaluation"),
        (t.eval_seconds.is_some(), "--eval-seconds", "a sweep runs no post-training evaluation"),
        (t.tap_alpha_dot.is_some(), "--tap-alpha-dot", "a sweep runs no post-training evaluation"),
    ] {
        if set {
            return Err(usage(format!("{flag}: {why}")));
        }
    }
    if args.threads.is_some_and(|n| !(1..=1024).contains(&n)) {
        return Err(usage("--threads: must be in 1..=1024 (leave it out for all cores)"));
    }
    let base = resolve(&args.train)?;
    let cfg = SweepConfig {
        lrs: parse_list("--lrs", &args.lrs)?,
        gammas: parse_list("--gammas", &args.gammas)?,
        seeds: args.seeds,
        base,
    };
    cfg.validate().map_err(|e| match e {
        sip_train::Error::Config { field, problem } => usage(format!("{}: {problem}", flag_of(&field))),
        other => Failure::from(other),
    })?;
    let run_dir = RunDir::create(args.out.as_deref().unwrap_or("runs/sweep"), "sweep.csv").flag("--out")?;
    let stop = signals::stop_flag();
    let bar = progress(args.quiet, cfg.runs(), "{elapsed_precise} [{bar:30}] run {pos}/{len} eta {eta}");
    bar.enable_steady_tick(Duration::from_millis(500));
    let pool = rayon::ThreadPoolBuilder::new().num_threads(args.threads.unwrap_or(0)).build().map_err(runtime)?;
    let results = pool.install(|| run_sweep(&cfg, &stop, &|_| bar.inc(1)))?;
    bar.finish_and_clear();
    let (cells, overall) = summarise(&cfg, &results.runs);
    run_dir.write("sweep.csv", &sip_train::train::sweep::csv(&results.runs)?)?;
    let md = markdown(&cfg, &results, &cells, &overall);
    run_dir.write("sweep.md", md.as_bytes())?;
    let dir = run_dir.target().to_path_buf();
    run_dir.commit()?;
    write!(out, "{md}")?;
    writeln!(out, "wrote {}", dir.display())?;
    if results.interrupted {
        return Err(Failure::Interrupted);
    }
    Ok(())
}
