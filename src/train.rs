//! `sip train` (and the `train` binary) and `sip sweep`.

use crate::cli::{SweepArgs, TrainArgs, TrainCommand};
use crate::{CmdResult, Failure, Flag, parse_floats, parse_list, runtime, signals, usage};
use indicatif::{ProgressBar, ProgressStyle};
use sip_dynamics::Task;
use sip_train::output::{RunDir, RunKind, read_text};
use sip_train::train::sweep::{Axis, PAPER_GAMMAS, PAPER_LRS, SweepConfig, markdown, run_sweep, summarise};
use sip_train::{Algo, StopCause, TrainConfig, report, task};
use std::io::Write;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

/// Largest `--config` file read, bytes.
const MAX_CONFIG_BYTES: u64 = 1 << 20;

/// Settings given as flags, with the flag each came from (errors name the flag).
#[derive(Default)]
struct Flags {
    map: serde_json::Map<String, serde_json::Value>,
    names: Vec<(String, String)>,
}

impl Flags {
    /// Set the setting at `path` (`a.b` for a table) from `flag`, when given.
    fn set<T: serde::Serialize>(&mut self, flag: &str, path: &str, value: Option<T>) -> CmdResult {
        let Some(v) = value else { return Ok(()) };
        let v = serde_json::to_value(v).map_err(|e| usage(format!("{flag}: {e}")))?;
        let mut parts: Vec<&str> = path.split('.').collect();
        let last = parts.pop().unwrap_or(path);
        let mut m = &mut self.map;
        for p in parts {
            let e = m.entry(p).or_insert_with(|| serde_json::Value::Object(Default::default()));
            m = match e {
                serde_json::Value::Object(o) => o,
                _ => return Err(usage(format!("{flag}: {path} is not a table"))),
            };
        }
        m.insert(last.to_string(), v);
        self.names.push((path.to_string(), flag.to_string()));
        Ok(())
    }

    /// The flag that set `field` (a setting path; `a/b` for two), or the setting's own name as
    /// a flag.
    fn flag_of(&self, field: &str) -> String {
        let set_by = |f: &str| {
            self.names
                .iter()
                .find(|(p, _)| p == f || f.starts_with(&format!("{p}.")) || p.starts_with(&format!("{f}.")))
                .map(|(_, fl)| fl.clone())
        };
        field.split('/').find_map(set_by).unwrap_or_else(|| {
            field.split('/').map(|f| format!("--{}", f.replace(['_', '.'], "-"))).collect::<Vec<_>>().join("/")
        })
    }
}

/// `NAME=VALUE` of a repeatable flag.
fn name_value<'a>(flag: &str, s: &'a str) -> CmdResult<(&'a str, &'a str)> {
    s.split_once('=')
        .map(|(n, v)| (n.trim(), v.trim()))
        .ok_or_else(|| usage(format!("{flag}: expected NAME=VALUE, got `{s}`")))
}

/// Resolve `--preset`, then `--config`, then the individual flags into a validated config:
/// the file and the flags both go through [`TrainConfig::with_overrides`]. Errors name the flag
/// (or the config-file key).
pub fn resolve(args: &TrainArgs) -> CmdResult<TrainConfig> {
    let default_preset =
        if args.task == Some(Task::SwingUp) { sip_train::Preset::SwingUp } else { sip_train::Preset::Default };
    let mut cfg = TrainConfig::preset(args.preset.unwrap_or(default_preset));
    if let Some(path) = &args.config {
        let text = read_text(path, MAX_CONFIG_BYTES).flag("--config")?;
        let table: toml::Table = toml::from_str(&text).map_err(|e| usage(format!("--config: {path}: {e}")))?;
        let overrides = match serde_json::to_value(table) {
            Ok(serde_json::Value::Object(m)) => m,
            _ => return Err(usage(format!("--config: {path}: not a table of settings"))),
        };
        cfg = cfg.with_overrides(&overrides).map_err(|e| usage(format!("--config: {path}: {e}")))?;
    }
    if let Some(t) = args.task {
        let mut m = serde_json::Map::new();
        m.insert("task".into(), serde_json::json!(t.name()));
        cfg = cfg.with_overrides(&m).map_err(|e| usage(format!("--task: {e}")))?;
    }
    if cfg.task == Task::SwingUp {
        for (given, flag, why) in [
            (
                args.hidden.is_some(),
                "--hidden",
                "the swing-up's layer widths are `swingup.hidden` (--set swingup.hidden=[64,64])",
            ),
            (
                args.obs_scale.is_some(),
                "--obs-scale",
                "the swing-up's feature scales are `swingup.obs_scale` (five values)",
            ),
            (
                args.curriculum_trials.is_some(),
                "--curriculum-trials",
                "the swing-up starts near hanging (see swingup.spread_starts)",
            ),
            (args.eval_seconds.is_some(), "--eval-seconds", "the swing-up's evaluation episodes last 15 s"),
            (args.tap_alpha_dot.is_some(), "--tap-alpha-dot", "the swing-up's evaluation has no tap test"),
        ] {
            if given {
                return Err(usage(format!("{flag}: not a swing-up setting: {why}")));
            }
        }
    }
    if let Some(a) = args.algo {
        let mut m = serde_json::Map::new();
        m.insert("algo".into(), serde_json::json!(a.name()));
        cfg = cfg.with_overrides(&m).map_err(|e| usage(format!("--algo: {e}")))?;
    }
    let algo = cfg.algo.name();
    let mut f = Flags::default();
    f.set("--seed", "seed", args.seed)?;
    f.set("--max-trials", "max_trials", args.max_trials)?;
    f.set("--success-steps", "success_steps", args.success_steps)?;
    f.set("--lr", cfg.lr_path(), args.lr)?;
    match cfg.gamma_path() {
        Some(path) => f.set("--gamma", path, args.gamma)?,
        None if args.gamma.is_some() => return Err(usage(format!("--gamma: algo {algo} does not discount"))),
        None => {}
    }
    f.set("--entropy-coef", "vpg.entropy_coef", args.entropy_coef)?;
    f.set("--norm-eps", "vpg.norm_eps", args.norm_eps)?;
    f.set("--batch-episodes", "vpg.batch_episodes", args.batch_episodes)?;
    f.set("--normalize", "vpg.normalize", args.normalize.as_deref())?;
    f.set("--restart-after", "vpg.restart_after", args.restart_after)?;
    f.set("--polish-trials", "vpg.polish_trials", args.polish_trials)?;
    f.set("--polish-lr", "vpg.polish_lr", args.polish_lr)?;
    f.set("--hidden", "hidden", args.hidden)?;
    f.set("--init", "init", args.init.map(|i| i.name()))?;
    f.set("--mean-scale", "mean_scale", args.mean_scale)?;
    f.set("--std-scale", "std_scale", args.std_scale)?;
    f.set("--std-floor", "std_floor", args.std_floor)?;
    f.set("--dt", "dt", args.dt)?;
    f.set("--integrator", "integrator", args.integrator.map(|i| i.name()))?;
    f.set("--curriculum-trials", "curriculum_trials", args.curriculum_trials)?;
    f.set("--quantize", "sensing.quantize", args.quantize)?;
    f.set("--velocity-filter", "sensing.velocity_filter_rad_s", args.velocity_filter)?;
    f.set("--delay", "actuation.delay_steps", args.delay)?;
    f.set("--voltage-noise", "actuation.voltage_noise_std", args.voltage_noise)?;
    f.set("--tap-rate", "taps.rate_hz", args.tap_rate)?;
    f.set("--tap-max", "taps.max_alpha_dot", args.tap_max)?;
    f.set("--reward-alive", "reward.alive", args.reward_alive)?;
    f.set("--failure-reward", "reward.failure", args.failure_reward)?;
    f.set("--reward-x", "reward.x", args.reward_x)?;
    f.set("--reward-x-dot", "reward.x_dot", args.reward_x_dot)?;
    f.set("--reward-alpha", "reward.alpha", args.reward_alpha)?;
    f.set("--reward-alpha-dot", "reward.alpha_dot", args.reward_alpha_dot)?;
    f.set("--reward-volts", "reward.volts", args.reward_volts)?;
    f.set("--gate-episodes", "gate.episodes", args.gate_episodes)?;
    f.set("--gate-seconds", "gate.seconds", args.gate_seconds)?;
    f.set("--gate-min-survival", "gate.min_survival", args.gate_min_survival)?;
    f.set("--gate-every", "gate.every", args.gate_every)?;
    f.set("--gate-max-rms-x", "gate.max_rms_x_m", args.gate_max_rms_x)?;
    f.set("--eval-episodes", "eval_episodes", args.eval_episodes)?;
    f.set("--eval-seconds", "eval_seconds", args.eval_seconds)?;
    f.set("--tap-alpha-dot", "tap_alpha_dot", args.tap_alpha_dot)?;
    f.set("--clip", "ppo.clip", args.clip)?;
    f.set("--gae-lambda", "ppo.gae_lambda", args.gae_lambda)?;
    f.set("--epochs", "ppo.epochs", args.epochs)?;
    f.set("--minibatches", "ppo.minibatches", args.minibatches)?;
    f.set("--n-envs", "ppo.n_envs", args.n_envs)?;
    f.set("--rollout-steps", "ppo.rollout_steps", args.rollout_steps)?;
    f.set("--ars-policy", "ars.policy", args.ars_policy.as_deref())?;
    f.set("--directions", "ars.directions", args.directions)?;
    f.set("--top", "ars.top", args.top)?;
    f.set("--noise", "ars.noise", args.noise)?;
    for kv in &args.set {
        let (path, text) = name_value("--set", kv)?;
        // A TOML value (`1.0`, `true`, `[0.9, 1.1]`, `"mlp"`), or a bare word as a string.
        let value = toml::from_str::<toml::Table>(&format!("v = {text}"))
            .ok()
            .and_then(|mut t| t.remove("v"))
            .map(|v| serde_json::to_value(v).unwrap_or(serde_json::Value::Null))
            .unwrap_or_else(|| serde_json::Value::String(text.to_string()));
        f.set("--set", path, Some(value))?;
    }
    let vec4 = |flag: &str, s: &Option<String>| s.as_ref().map(|s| parse_floats::<4>(flag, s)).transpose();
    f.set("--obs-scale", "obs_scale", vec4("--obs-scale", &args.obs_scale)?)?;
    f.set("--reset-low", "reset_low", vec4("--reset-low", &args.reset_low)?)?;
    f.set("--reset-high", "reset_high", vec4("--reset-high", &args.reset_high)?)?;
    let pair = |flag: &str, s: &Option<String>| s.as_ref().map(|s| parse_floats::<2>(flag, s)).transpose();
    f.set("--sensor-noise", "sensing.noise", pair("--sensor-noise", &args.sensor_noise)?)?;
    f.set("--play", "actuation.play_volts", pair("--play", &args.play)?)?;
    for p in &args.params {
        let (name, value) = name_value("--param", p)?;
        let v: f64 = value.parse().map_err(|_| usage(format!("--param {name}: `{value}` is not a number")))?;
        f.set("--param", &format!("params.{name}"), Some(v))?;
    }
    if args.no_randomize {
        cfg.randomize = sip_train::train::conditions::RandomizeConfig::default();
    }
    for r in &args.randomize {
        let (name, value) = name_value("--randomize", r)?;
        f.set("--randomize", &format!("randomize.{name}"), Some(parse_floats::<2>("--randomize", value)?))?;
    }
    cfg.with_overrides(&f.map).map_err(|e| match e {
        sip_train::Error::Config { field, problem } => usage(format!("{}: `{field}` {problem}", f.flag_of(&field))),
        other => Failure::from(other),
    })
}

/// A progress bar (hidden with `quiet`).
pub(crate) fn progress(quiet: bool, len: u64, template: &str) -> ProgressBar {
    let bar = if quiet { ProgressBar::hidden() } else { ProgressBar::new(len) };
    bar.set_style(
        ProgressStyle::with_template(template).unwrap_or_else(|_| ProgressStyle::default_bar()).progress_chars("=> "),
    );
    bar
}

/// Run `sip train` (every task and algorithm). Exit status: 0 on success, 1 when the trial cap
/// is reached or training diverged, 130 after SIGINT, SIGTERM or SIGHUP (the best policy so far
/// and a summary marked incomplete are written in every case).
pub fn run(args: TrainCommand, out: &mut dyn Write) -> CmdResult {
    let cfg = resolve(&args.settings)?;
    let spec = task::spec(cfg.task);
    let out_dir = args.out.clone().unwrap_or_else(|| spec.default_run_dir(cfg.seed));
    // The destination is checked (and staged) before any work is done.
    let run_dir = RunDir::create(&out_dir, RunKind::Train).flag("--out")?;
    let stop = signals::stop_flag();
    let noun = spec.trial_noun();
    let bar = progress(
        args.quiet,
        cfg.max_trials as u64,
        &format!("{{elapsed_precise}} [{{bar:30}}] {noun} {{pos}}/{{len}} {{msg}}"),
    );
    let start = Instant::now();
    let (mut best, mut steps, mut gate) = (0u32, 0u64, String::new());
    let gate_n = cfg.gate.episodes;
    let swing = cfg.task == Task::SwingUp;
    let outcome = sip_train::train(&cfg, &stop, &mut |r| {
        best = best.max(r.length);
        steps += r.length as u64;
        if let Some(g) = r.gate {
            gate = format!(" | gate {g}/{gate_n}");
        }
        let rate = steps as f64 / start.elapsed().as_secs_f64().max(1e-9);
        bar.set_position(r.trial as u64);
        let what = if swing { format!("return {:.0}", r.ret) } else { format!("last {} best {}", r.length, best) };
        bar.set_message(format!("{what}{gate} | {:.2}M steps/s", rate / 1e6));
    })?;
    bar.finish_and_clear();

    let net = report::weight_file(&cfg, &outcome, concat!("sip ", env!("CARGO_PKG_VERSION")));
    let interrupted = || stop.load(Ordering::SeqCst);
    let evaluation = if outcome.interrupted { None } else { spec.evaluate(&cfg, &net, &interrupted)? };
    let stopped = outcome.interrupted || interrupted();
    // Every file goes into the staging directory; the run appears as a whole at commit.
    report::write_run(&run_dir, &cfg, &outcome, &net, evaluation.as_ref(), stopped)?;
    let dir = run_dir.target().to_path_buf();
    run_dir.commit()?;

    let verdict = report::verdict(&cfg, &outcome, stopped);
    writeln!(out, "{}", report::closing_line(&verdict, outcome.steps, outcome.wall_seconds))?;
    if let Some(e) = &evaluation {
        for line in &e.lines {
            writeln!(out, "{line}")?;
        }
    }
    writeln!(out, "wrote {}", dir.display())?;
    if !args.quiet && !stopped {
        // Where the quick start goes next: the `sip` command (on stderr: stdout stays the record).
        let task_flag = if swing { " --task swingup" } else { "" };
        crate::note!(
            "next: sip eval{task_flag} --weights {p}   (then sip export / sip rig{task_flag} + sip deploy{task_flag}; \
             `cargo install --path .` puts `sip` on the PATH, or use `cargo run --release --bin sip -- eval{task_flag} \
             --weights {p}`)",
            p = dir.join("policy.json").display()
        );
    }
    exit_status(stopped, outcome.stop, noun, &format!("{noun} cap reached without success"))
}

/// A training command's exit: 130 when stopped by a signal, 0 on success, 1 when training
/// diverged (at the `unit`, trial or episode, it names) or hit its cap (`at_cap`).
pub(crate) fn exit_status(stopped: bool, stop: StopCause, unit: &str, at_cap: &str) -> CmdResult {
    if stopped {
        return Err(Failure::Interrupted);
    }
    match stop {
        StopCause::Success => Ok(()),
        StopCause::Diverged { trial } => Err(runtime(format!("training diverged at {unit} {trial}"))),
        _ => Err(runtime(at_cap)),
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
    if t.task == Some(Task::SwingUp) || t.preset == Some(sip_train::Preset::SwingUp) {
        return Err(usage(
            "--task: a sweep studies the balance task (the swing-up trains one run at a time: sip train --task swingup)",
        ));
    }
    if t.algo.is_some() && !args.algos.is_empty() {
        return Err(usage("--algo: a sweep takes its algorithms from --algos (give one or the other)"));
    }
    // A sweep studies the paper's task unless told otherwise.
    let preset = Some(t.preset.unwrap_or(sip_train::Preset::Nominal));
    // Every algorithm of the sweep takes the same settings, so each must accept them (a
    // `[vpg]` flag in a sweep of `--algos vpg` is that run's own setting; in `--algos vpg,ppo`
    // it is an error naming ppo, as in `sip_py.sweep`).
    let base = resolve(&TrainArgs { preset, algo: args.algos.first().copied(), ..args.train.clone() })?;
    for &algo in args.algos.iter().skip(1) {
        resolve(&TrainArgs { preset, algo: Some(algo), ..args.train.clone() })?;
    }
    let algos = if args.algos.is_empty() { vec![base.algo] } else { args.algos.clone() };
    let axis = |flag: &str, given: &Option<String>, paper: &[f64]| -> CmdResult<Option<Vec<f64>>> {
        let given = match given.as_deref().map(str::trim) {
            None => None,
            Some("own") => Some(Axis::Own),
            Some("paper") => Some(Axis::Paper),
            Some(list) => Some(Axis::List(parse_list(flag, list)?)),
        };
        Ok(Axis::resolve(given, paper, &algos))
    };
    let cfg = SweepConfig {
        lrs: axis("--lrs", &args.lrs, &PAPER_LRS)?,
        gammas: axis("--gammas", &args.gammas, &PAPER_GAMMAS)?,
        algos,
        seeds: args.seeds,
        base,
    };
    if cfg.gammas.is_some() && args.gammas.is_some() && cfg.algos == [Algo::Ars] {
        return Err(usage("--gammas: ARS does not discount"));
    }
    cfg.validate().map_err(|e| match e {
        sip_train::Error::Config { field, problem } => {
            let flag = match field.as_str() {
                "algos" => "--algos".to_string(),
                "lrs" => "--lrs".to_string(),
                "gammas" => "--gammas".to_string(),
                "seeds" => "--seeds".to_string(),
                other => format!("--{}", other.replace('_', "-")),
            };
            usage(format!("{flag}: {problem}"))
        }
        other => Failure::from(other),
    })?;
    let run_dir = RunDir::create(args.out.as_deref().unwrap_or("runs/sweep"), RunKind::Sweep).flag("--out")?;
    let stop = signals::stop_flag();
    let bar = progress(args.quiet, cfg.runs(), "{elapsed_precise} [{bar:30}] run {pos}/{len} eta {eta}");
    bar.enable_steady_tick(Duration::from_millis(500));
    let pool = rayon::ThreadPoolBuilder::new().num_threads(args.threads.unwrap_or(0)).build().map_err(runtime)?;
    let results = pool.install(|| run_sweep(&cfg, &stop, &|_| bar.inc(1)))?;
    bar.finish_and_clear();
    let (cells, algos) = summarise(&cfg, &results.runs);
    run_dir.write("sweep.csv", &sip_train::train::sweep::csv(&results.runs)?)?;
    let md = markdown(&cfg, &results, &cells, &algos);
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
