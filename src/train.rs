//! `sip train` (and the `train` binary) and `sip sweep`.

use crate::cli::{SweepArgs, TrainArgs, TrainCommand};
use crate::{CmdResult, Failure, Flag, parse_floats, parse_list, runtime, signals, usage};
use indicatif::{ProgressBar, ProgressStyle};
use sip_dynamics::Task;
use sip_train::output::{RunDir, RunKind, read_text};
use sip_train::train::config::Pendulum;
use sip_train::train::settings;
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
        settings::insert(&mut self.map, path, v).map_err(|e| usage(format!("{flag}: {e}")))?;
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
    let pendulum = if args.double { Pendulum::Double } else { Pendulum::Single };
    let default_preset = sip_train::Preset::default_for(args.task.unwrap_or_default(), pendulum);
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
    if let Some(path) = &args.plant {
        let plant = sip_train::plant::PlantFile::load(path).flag("--plant")?;
        if plant.upper.is_some() && !args.double {
            return Err(usage(format!(
                "--plant: {path} describes a double pendulum (it has an [upper] table): train it with --double"
            )));
        }
        cfg = plant.training(&cfg);
    }
    if let Some(t) = args.task {
        let mut m = serde_json::Map::new();
        m.insert("task".into(), serde_json::json!(t.name()));
        cfg = cfg.with_overrides(&m).map_err(|e| usage(format!("--task: {e}")))?;
    }
    if cfg.task == Task::SwingUp {
        for (s, _) in &args.settings.0 {
            if let Some(why) = s.not_swingup {
                return Err(usage(format!("{}: not a swing-up setting: {why}", s.long())));
            }
        }
    }
    if let Some(a) = args.algo {
        let mut m = serde_json::Map::new();
        m.insert("algo".into(), serde_json::json!(a.name()));
        cfg = cfg.with_overrides(&m).map_err(|e| usage(format!("--algo: {e}")))?;
    }
    if args.double {
        let mut m = serde_json::Map::new();
        m.insert("pendulum".into(), serde_json::json!(sip_train::train::config::Pendulum::Double.name()));
        cfg = cfg.with_overrides(&m).map_err(|e| usage(format!("--double: {e}")))?;
    }
    let mut f = Flags::default();
    for (s, text) in &args.settings.0 {
        let path = s.key(&cfg).map_err(usage)?;
        f.set(&s.long(), path, Some(s.value(text).map_err(usage)?))?;
    }
    for kv in &args.set {
        let (path, text) = name_value("--set", kv)?;
        f.set("--set", path, Some(settings::scalar(text)))?;
    }
    for p in &args.params {
        let (name, value) = name_value("--param", p)?;
        let v: f64 = value.parse().map_err(|_| usage(format!("--param {name}: `{value}` is not a number")))?;
        // The double pendulum's own names go to its `[upper]` table.
        let table = if sip_dynamics::dip::UpperLink::NAMES.contains(&name) { "upper" } else { "params" };
        f.set("--param", &format!("{table}.{name}"), Some(v))?;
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
    check_threads(args.threads)?;
    // The training runs on this thread (its stack, its signals); ARS's rollouts go to the
    // process's pool, which `--threads` sizes.
    if let Some(n) = args.threads {
        let sized = rayon::ThreadPoolBuilder::new().num_threads(n).build_global();
        if sized.is_err() && rayon::current_num_threads() != n {
            let now = rayon::current_num_threads();
            return Err(runtime(format!("--threads: this process's pool is already set, to {now} threads")));
        }
    }
    let cfg = resolve(&args.settings)?;
    let spec = task::of(&cfg);
    let out_dir = args.out.clone().unwrap_or_else(|| spec.info().default_run_dir(cfg.seed));
    // The destination is checked (and staged) before any work is done.
    let run_dir = RunDir::create(&out_dir, RunKind::Train).flag("--out")?;
    let stop = signals::stop_flag();
    let noun = spec.info().trial_noun;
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
        let double = cfg.pendulum == sip_train::train::config::Pendulum::Double;
        let policy = dir.join("policy.json").display().to_string();
        crate::note!("{}", next_steps(double, swing, &policy, args.settings.plant.as_deref()));
    }
    exit_status(stopped, outcome.stop, noun, &format!("{noun} cap reached without success"))
}

/// What a run's policy `policy` goes on to: the `sip` commands that take it (the double
/// pendulum's swing-up runs in simulation only: no rig or deploy for it), on the plant file the
/// run trained for (`plant`) where it had one.
fn next_steps(double: bool, swing: bool, policy: &str, plant: Option<&str>) -> String {
    let task_flag = match (swing, double) {
        (true, true) => " --double --task swingup",
        (true, false) => " --task swingup",
        (false, true) => " --double",
        (false, false) => "",
    };
    // A policy trained for a rig's plant file is judged, and run, on that plant.
    let task_flag = match plant {
        Some(file) => format!("{task_flag} --plant {file}"),
        None => task_flag.to_string(),
    };
    let then = if double && swing {
        "then sip export; the double pendulum's swing-up runs in simulation only".to_string()
    } else {
        format!("then sip export / sip rig{task_flag} + sip deploy{task_flag}")
    };
    format!(
        "next: sip eval{task_flag} --weights {policy}   ({then}; `cargo install --path .` puts `sip` on the PATH, \
         or use `cargo run --release --bin sip -- eval{task_flag} --weights {policy}`)"
    )
}

/// `--threads` (`None`: one per core), refused outside 1..=1024.
fn check_threads(threads: Option<usize>) -> CmdResult {
    if threads.is_some_and(|n| !(1..=1024).contains(&n)) {
        return Err(usage("--threads: must be in 1..=1024 (leave it out for all cores)"));
    }
    Ok(())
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
    for (s, _) in &t.settings.0 {
        if let Some(why) = s.not_sweep {
            return Err(usage(format!("{}: {why}", s.long())));
        }
    }
    check_threads(args.threads)?;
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
    // Every algorithm of the sweep takes the same settings, each over the preset's settings of
    // that algorithm, so each must accept them (a VPG flag in a sweep of `--algos vpg` is that
    // run's own setting; in `--algos vpg,ppo` it is an error naming ppo, as in `sip_py.sweep`).
    let base = resolve(&TrainArgs { preset, algo: args.algos.first().copied(), ..args.train.clone() })?;
    let mut algos = vec![base.algo];
    for &algo in args.algos.iter().skip(1) {
        algos.push(resolve(&TrainArgs { preset, algo: Some(algo), ..args.train.clone() })?.algo);
    }
    let names: Vec<Algo> = algos.iter().map(|a| a.algo()).collect();
    let axis = |flag: &str, given: &Option<String>, paper: &[f64]| -> CmdResult<Option<Vec<f64>>> {
        let given = match given.as_deref().map(str::trim) {
            None => None,
            Some("own") => Some(Axis::Own),
            Some("paper") => Some(Axis::Paper),
            Some(list) => Some(Axis::List(parse_list(flag, list)?)),
        };
        Ok(Axis::resolve(given, paper, &names))
    };
    let cfg = SweepConfig {
        lrs: axis("--lrs", &args.lrs, &PAPER_LRS)?,
        gammas: axis("--gammas", &args.gammas, &PAPER_GAMMAS)?,
        algos,
        seeds: args.seeds,
        base,
    };
    if cfg.gammas.is_some() && args.gammas.is_some() && names == [Algo::Ars] {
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

#[cfg(test)]
mod tests {
    use super::next_steps;

    #[test]
    fn the_next_steps_name_the_commands_that_take_the_policy() {
        let p = "runs/x/policy.json";
        let single = next_steps(false, false, p, None);
        assert!(
            single.starts_with("next: sip eval --weights runs/x/policy.json ")
                && single.contains("sip rig + sip deploy")
        );
        assert!(next_steps(false, true, p, None).contains("sip rig --task swingup + sip deploy --task swingup"));
        // The double pendulum's balance goes to its rig and device; its swing-up stays in simulation.
        let double = next_steps(true, false, p, None);
        assert!(
            double.contains("sip eval --double --weights") && double.contains("sip rig --double + sip deploy --double")
        );
        let swing = next_steps(true, true, p, None);
        assert!(swing.contains("sip eval --double --task swingup --weights"), "{swing}");
        assert!(swing.contains("swing-up runs in simulation only") && !swing.contains("sip deploy"), "{swing}");
        // Trained for a rig's plant file: judged and run on it.
        let rig = next_steps(true, false, p, Some("lab.toml"));
        assert!(
            rig.contains("sip eval --double --plant lab.toml --weights")
                && rig.contains("sip rig --double --plant lab.toml + sip deploy --double --plant lab.toml"),
            "{rig}"
        );
    }
}
