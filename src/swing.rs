//! `sip train --task swingup` (and `train --task swingup`): the learned swing-up, its run
//! directory and its post-training evaluation.

use crate::cli::TrainCommand;
use crate::control::{swing_table, swing_verdict};
use crate::train::{exit_status, progress};
use crate::{CmdResult, Flag, runtime, signals};
use serde_json::json;
use sip_train::evaluate::{Scenario, ScenarioReport, ScenarioSettings, TracePoint, run_scenario};
use sip_train::output::{RunDir, RunKind};
use sip_train::report::{return_curve_svg, rollout_svg, training_csv};
use sip_train::train::swingup::{Trainer, value_json};
use sip_train::{StopCause, TrainConfig};
use std::io::Write;
use std::sync::atomic::Ordering;
use std::time::Instant;

/// The held-out evaluation: every swing-up scenario of `sip eval --task swingup`, from the
/// same starts (`sip eval`'s seed 0; training and the gate draw from streams of the run seed).
fn evaluate(
    cfg: &TrainConfig,
    net: &sip_policy::net::Network,
    interrupted: &dyn Fn() -> bool,
) -> CmdResult<Option<(Vec<ScenarioReport>, Vec<TracePoint>)>> {
    let mut ctrl = net.to_f32();
    ctrl.as_ref().check().map_err(runtime)?;
    let base = cfg.nominal_env();
    let settings = ScenarioSettings { episodes: cfg.eval_episodes, ..ScenarioSettings::default() };
    let mut reports = Vec::new();
    let mut trace = Vec::new();
    for s in Scenario::SWING_UP {
        let tr = (s == Scenario::Nominal).then_some(&mut trace);
        let r = run_scenario(&mut ctrl, &base, s, &settings, tr, interrupted)?;
        if !r.complete {
            return Ok(None);
        }
        reports.push(r);
    }
    Ok(Some((reports, trace)))
}

/// Run the swing-up training of a resolved configuration (`task = "swingup"`). Exit status as
/// for `sip train`.
pub fn run(cfg: TrainConfig, args: &TrainCommand, out: &mut dyn Write) -> CmdResult {
    let out_dir = args.out.clone().unwrap_or_else(|| format!("runs/swingup-seed-{}", cfg.seed));
    let run_dir = RunDir::create(&out_dir, RunKind::Train).flag("--out")?;
    let stop = signals::stop_flag();
    let bar = progress(args.quiet, cfg.max_trials as u64, "{elapsed_precise} [{bar:30}] episode {pos}/{len} {msg}");
    let start = Instant::now();
    let (mut steps, mut gate) = (0u64, String::new());
    let gate_n = cfg.gate.episodes;
    let outcome = Trainer::new(&cfg)?.run(&stop, &mut |r| {
        steps += r.length as u64;
        if let Some(g) = r.gate {
            gate = format!(" | gate {g}/{gate_n}");
        }
        let rate = steps as f64 / start.elapsed().as_secs_f64().max(1e-9);
        bar.set_position(r.trial as u64);
        bar.set_message(format!("return {:.0}{gate} | {:.2}M steps/s", r.ret, rate / 1e6));
    })?;
    bar.finish_and_clear();

    let net = outcome.weight_file(cfg.seed, concat!("sip ", env!("CARGO_PKG_VERSION")));
    let interrupted = || stop.load(Ordering::SeqCst);
    let evaluation = if outcome.interrupted { None } else { evaluate(&cfg, &net, &interrupted)? };
    let stopped = outcome.interrupted || interrupted();
    let mut summary = json!({
        "task": "swingup",
        "success": outcome.success,
        "outcome": outcome.stop.name(),
        "complete": !stopped,
        "interrupted": stopped,
        "trials": outcome.trials,
        "iterations": outcome.iterations,
        "steps": outcome.steps,
        "wall_seconds": outcome.wall_seconds,
        "steps_per_second": outcome.steps as f64 / outcome.wall_seconds.max(1e-9),
        "seed": cfg.seed,
        "algo": "ppo",
        "gate": outcome.gate,
    });
    if let StopCause::Diverged { trial } = outcome.stop {
        summary["diverged_at_trial"] = json!(trial);
    }
    if let Some((reports, _)) = &evaluation {
        summary["evaluation"] = json!(reports);
    }
    run_dir.write("policy.json", net.to_json().as_bytes())?;
    run_dir.write("value.json", value_json(&outcome.value, &cfg).as_bytes())?;
    run_dir.write("config.toml", toml::to_string(&cfg).map_err(runtime)?.as_bytes())?;
    run_dir.write("training.csv", &training_csv(&outcome.history)?)?;
    run_dir.write("learning_curve.svg", return_curve_svg(&outcome.history)?.as_bytes())?;
    if let Some((_, trace)) = &evaluation {
        run_dir.write("rollout.svg", rollout_svg(&[("swing-up, nominal plant", trace)])?.as_bytes())?;
    }
    run_dir.write("summary.json", (serde_json::to_string_pretty(&summary)? + "\n").as_bytes())?;
    let dir = run_dir.target().to_path_buf();
    run_dir.commit()?;

    let g = &outcome.gate;
    let verdict = match outcome.stop {
        _ if stopped => "interrupted".to_string(),
        StopCause::Success => format!(
            "passed the gate ({}/{} fresh swing-ups under the training conditions) after {} episodes",
            g.last_survived, g.episodes, outcome.trials
        ),
        StopCause::Diverged { trial } => format!("diverged at episode {trial} (kept the best validated policy)"),
        _ => format!(
            "the gate did not pass within {} episodes (best validation {}/{})",
            cfg.max_trials, g.best_survived, g.episodes
        ),
    };
    crate::train::verdict_line(out, &verdict, outcome.steps, outcome.wall_seconds)?;
    if let Some((reports, _)) = &evaluation {
        writeln!(out, "held-out evaluation ({} near-hanging starts per scenario):", cfg.eval_episodes)?;
        write!(out, "{}", swing_table(reports))?;
        writeln!(out, "{}", swing_verdict(reports))?;
    }
    writeln!(out, "wrote {}", dir.display())?;
    if !args.quiet && !stopped {
        crate::note!(
            "next: sip eval --task swingup --weights {p}   (then sip export / sip rig --task swingup + sip deploy \
             --task swingup)",
            p = dir.join("policy.json").display()
        );
    }
    exit_status(stopped, outcome.stop, "episode", "episode cap reached without passing the gate")
}
