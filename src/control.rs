//! `sip lqr` and `sip eval`: the classical controllers and the evaluation scenarios.

use crate::cli::{ControllerArgs, EvalArgs, LqrArgs};
use crate::{CmdResult, Flag, parse_floats, signals, usage};
use serde_json::json;
use sip_control::{LqrDesign, LqrWeights, lqr};
use sip_dynamics::{EnvConfig, Params, Task};
use sip_policy::file::Weights;
use sip_train::evaluate::{
    BoxedController, Scenario, ScenarioReport, ScenarioSettings, policy_controller, run_scenario,
};
use sip_train::output::{self, PendingFile};
use sip_train::report::rollout_svg;
use std::io::Write;
use std::sync::atomic::Ordering;
use std::time::Instant;

/// The controller of `--weights FILE` or `--controller NAME`, sampled every `dt` seconds, and
/// its label for reports.
pub fn controller(args: &ControllerArgs, params: &Params, dt: f64) -> CmdResult<(BoxedController, String)> {
    controller_from(args, params, dt, "--weights")
}

/// [`controller`], naming the weight file's flag `weights_flag` in its errors.
pub fn controller_from(
    args: &ControllerArgs,
    params: &Params,
    dt: f64,
    weights_flag: &'static str,
) -> CmdResult<(BoxedController, String)> {
    match (&args.weights, args.controller) {
        (Some(path), None) => {
            let w = Weights::load(path).flag(weights_flag)?;
            Ok((policy_controller(&w).flag(weights_flag)?, format!("policy {path}")))
        }
        (None, Some(c)) => Ok((c.build(params, dt, &LqrWeights::QUANSER)?, c.name().to_string())),
        _ => Err(usage("give exactly one of --weights FILE or --controller NAME")),
    }
}

/// Run `sip lqr`.
pub fn lqr(args: LqrArgs, out: &mut dyn Write) -> CmdResult {
    let q = parse_floats::<4>("--q", &args.q)?;
    if q.iter().any(|v| *v < 0.0) {
        return Err(usage("--q: weights must be >= 0"));
    }
    if !(args.r.is_finite() && args.r > 0.0) {
        return Err(usage("--r: must be finite and > 0 (R = 0 makes the Riccati equation singular)"));
    }
    if !(args.dt.is_finite() && args.dt > 0.0) {
        return Err(usage("--dt: must be finite and > 0"));
    }
    let design = if args.discrete { LqrDesign::Discrete { dt: args.dt } } else { LqrDesign::Continuous };
    let sol = lqr::design(&Params::default(), &LqrWeights { q, r: args.r }, design)
        .map_err(|e| usage(format!("--q/--r: {e}")))?;
    let eig: Vec<[f64; 2]> = sol.closed_loop_eigenvalues.iter().map(|l| [l.re, l.im]).collect();
    let line = json!({
        "K": sol.k,
        "closed_loop_eigenvalues": eig,
        "design": if args.discrete { "discrete" } else { "continuous" },
        "dt": if args.discrete { Some(args.dt) } else { None },
        "q": q,
        "r": args.r,
    });
    writeln!(out, "{line}")?;
    Ok(())
}

fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |v| format!("{v:.digits$}"))
}

/// The report as a Markdown table.
pub fn table(reports: &[ScenarioReport]) -> String {
    let mut s = String::from(
        "| scenario | episodes | survival | mean survival (s) | max abs alpha (deg) | RMS x (mm) | RMS V | max V | saturated | settle after tap (s) | region |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|\n",
    );
    for r in reports {
        let region = r.region.as_ref().map_or("-".into(), |g| {
            format!("alpha0 {:.1} deg, alpha_dot0 {:.2} rad/s", g.max_alpha0_deg, g.max_alpha_dot0_rad_s)
        });
        s += &format!(
            "| {} | {} | {:.0} % | {:.1} | {:.2} | {:.1} | {:.2} | {:.2} | {:.1} % | {} | {} |\n",
            r.scenario,
            r.episodes,
            100.0 * r.survival_rate,
            r.mean_survival_s,
            r.max_abs_alpha_deg,
            1e3 * r.rms_x_m,
            r.rms_volts,
            r.max_abs_volts,
            100.0 * r.saturated_fraction,
            fmt_opt(r.settle_s, 2),
            region
        );
    }
    s
}

/// The swing-up table: success (within 10 deg of upright for the last 3 s, on the track), time to
/// upright, the cart's largest excursion, voltage.
pub fn swing_table(reports: &[ScenarioReport]) -> String {
    let mut s = String::from(
        "| scenario | episodes | success | time to upright, median / max (s) | max abs x (mm) | RMS V | saturated |\n|---|---:|---:|---:|---:|---:|---:|\n",
    );
    for r in reports {
        let Some(u) = &r.swingup else { continue };
        s += &format!(
            "| {} | {} | {:.0} % | {} / {} | {:.0} | {:.2} | {:.1} % |\n",
            r.scenario,
            r.episodes,
            100.0 * u.success_rate,
            fmt_opt(u.median_time_to_upright_s, 2),
            fmt_opt(u.max_time_to_upright_s, 2),
            1e3 * u.max_abs_x_m,
            r.rms_volts,
            100.0 * r.saturated_fraction
        );
    }
    s
}

/// The swing-up verdict: the scenarios where fewer than all episodes succeeded.
pub fn swing_verdict(reports: &[ScenarioReport]) -> String {
    let below: Vec<String> = reports
        .iter()
        .filter_map(|r| r.swingup.map(|u| (r, u)))
        .filter(|(_, u)| u.success_rate < 1.0)
        .map(|(r, u)| format!("{} {:.0} %", r.scenario, 100.0 * u.success_rate))
        .collect();
    if below.is_empty() {
        "verdict: swings up and balances in every episode of every scenario".into()
    } else {
        format!("verdict: swing-up failed in some episodes ({})", below.join(", "))
    }
}

/// The share of episodes every episode scenario must survive for the verdict "fit for the rig".
pub const FIT_SURVIVAL: f64 = 0.99;

/// The one-line verdict on a controller: fit for the rig when it survives at least 99 % of the
/// episodes of every episode scenario that ran (`region` is a sweep, not counted).
pub fn verdict(reports: &[ScenarioReport]) -> String {
    let episodic: Vec<&ScenarioReport> = reports.iter().filter(|r| r.region.is_none() && r.episodes > 0).collect();
    let Some(worst) = episodic.iter().min_by(|a, b| a.survival_rate.total_cmp(&b.survival_rate)) else {
        return "verdict: no episode scenario ran".into();
    };
    let below: Vec<String> = episodic
        .iter()
        .filter(|r| r.survival_rate < FIT_SURVIVAL)
        .map(|r| format!("{} {:.0} %", r.scenario, 100.0 * r.survival_rate))
        .collect();
    if below.is_empty() {
        format!(
            "verdict: fit for the rig (at least {:.0} % survival in every scenario; worst {} at {:.1} %)",
            100.0 * FIT_SURVIVAL,
            worst.scenario,
            100.0 * worst.survival_rate
        )
    } else {
        format!("verdict: not fit for the rig (below {:.0} % survival: {})", 100.0 * FIT_SURVIVAL, below.join(", "))
    }
}

/// Run `sip eval`.
pub fn eval(args: EvalArgs, out: &mut dyn Write) -> CmdResult {
    let swing = args.task == Task::SwingUp;
    let base = if swing { EnvConfig::swing_up() } else { EnvConfig::default() };
    let all: &[Scenario] = if swing { &Scenario::SWING_UP } else { &Scenario::ALL };
    let mut scenarios: Vec<Scenario> = Vec::new();
    for s in if args.scenarios.is_empty() { all.to_vec() } else { args.scenarios.clone() } {
        if !all.contains(&s) {
            let names: Vec<&str> = all.iter().map(|s| s.name()).collect();
            return Err(usage(format!(
                "--scenario: {} is not a swing-up scenario (those are {})",
                s.name(),
                names.join(", ")
            )));
        }
        if !scenarios.contains(&s) {
            scenarios.push(s);
        }
    }
    if swing && args.controller.weights.is_some() {
        return Err(usage(
            "--weights: a sip-policy weight file (format version 1) is a balance policy: it sees \
             [x, alpha, x_dot, alpha_dot] near upright and cannot swing up; use --controller swingup",
        ));
    }
    let settings =
        ScenarioSettings { episodes: args.episodes, seed: args.seed, tap_alpha_dot: args.tap, ..Default::default() };
    settings.validate().flag("--episodes/--tap")?;
    let (mut ctrl, label) = controller(&args.controller, &base.params, base.dt)?;
    // Destinations are checked before the work starts.
    let json_file = args.json.as_ref().map(|p| PendingFile::new(p).flag("--json")).transpose()?;
    let plot_dir = match &args.plot {
        Some(d) => {
            std::fs::create_dir_all(d).flag(&format!("--plot {d}"))?;
            Some(std::path::PathBuf::from(d))
        }
        None => None,
    };
    let stop = signals::stop_flag();
    let interrupted = || stop.load(Ordering::SeqCst);
    let started = Instant::now();
    let mut reports = Vec::new();
    let mut trace = Vec::new();
    for s in &scenarios {
        let tr = plot_dir.as_ref().map(|_| &mut trace);
        let r = run_scenario(&mut *ctrl, &base, *s, &settings, tr, &interrupted)?;
        if let Some(dir) = &plot_dir {
            output::write(dir.join(format!("{}.svg", s.name())), rollout_svg(&[(s.name(), &trace)])?.as_bytes())?;
        }
        let complete = r.complete;
        reports.push(r);
        if !complete {
            break;
        }
    }
    let secs = started.elapsed().as_secs_f64();
    let episodes: u32 = reports.iter().map(|r| r.episodes).sum();
    writeln!(
        out,
        "controller: {label}; task {}; seed {}; {episodes} episodes in {secs:.2} s",
        args.task.name(),
        args.seed
    )?;
    if swing {
        write!(out, "{}", swing_table(&reports))?;
    } else {
        write!(out, "{}", table(&reports))?;
    }
    let verdict = if swing { swing_verdict(&reports) } else { verdict(&reports) };
    writeln!(out, "{verdict}")?;
    let complete = reports.iter().all(|r| r.complete) && reports.len() == scenarios.len();
    if let Some(f) = json_file {
        let doc = json!({
            "controller": label,
            "settings": settings,
            "task": args.task.name(),
            "scenarios": reports,
            "complete": complete,
            "wall_seconds": secs,
            "verdict": verdict,
        });
        f.write((serde_json::to_string_pretty(&doc)? + "\n").as_bytes())?;
    }
    if !complete {
        return Err(crate::Failure::Interrupted);
    }
    Ok(())
}
