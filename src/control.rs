//! `sip lqr` and `sip eval`: the classical controllers and the evaluation scenarios.

use crate::cli::{ControllerArgs, EvalArgs, LqrArgs};
use crate::{CmdResult, Flag, parse_floats, signals, usage};
use serde_json::json;
use sip_control::{LqrDesign, LqrWeights, lqr};
use sip_dynamics::{EnvConfig, Params, Task};
use sip_policy::file::AnyWeights;
use sip_train::evaluate::{
    BoxedController, Scenario, ScenarioReport, ScenarioSettings, any_policy_controller, run_scenario,
};
use sip_train::output::{self, PendingFile};
use sip_train::report::rollout_svg;
use std::io::Write;
use std::sync::atomic::Ordering;
use std::time::Instant;

/// The LQR weights of `--q`/`--r` (Quanser's where absent).
pub fn lqr_weights(args: &ControllerArgs) -> CmdResult<LqrWeights> {
    let mut w = LqrWeights::QUANSER;
    if let Some(q) = &args.q {
        w.q = parse_floats::<4>("--q", q)?;
        if w.q.iter().any(|v| *v < 0.0) {
            return Err(usage("--q: weights must be >= 0"));
        }
    }
    if let Some(r) = args.r {
        if !(r.is_finite() && r > 0.0) {
            return Err(usage("--r: must be finite and > 0 (R = 0 makes the Riccati equation singular)"));
        }
        w.r = r;
    }
    Ok(w)
}

/// Every controller of `--weights FILE`... and `--controller NAME`... (at least one), sampled
/// every `dt` seconds, with its label for reports. `weights_flag` names the weight files' flag
/// in errors.
pub fn controllers_from(
    args: &ControllerArgs,
    params: &Params,
    dt: f64,
    task: Task,
    weights_flag: &'static str,
) -> CmdResult<Vec<(BoxedController, String)>> {
    if args.weights.is_empty() && args.controller.is_empty() {
        return Err(usage(format!("give {weights_flag} FILE or --controller NAME")));
    }
    let weights = lqr_weights(args)?;
    let custom = args.q.is_some() || args.r.is_some();
    let mut out = Vec::new();
    for c in &args.controller {
        let label =
            if custom { format!("{} (Q {:?}, R {})", c.name(), weights.q, weights.r) } else { c.name().to_string() };
        out.push((c.build(params, dt, &weights)?, label));
    }
    for path in &args.weights {
        let w = AnyWeights::load(path).flag(weights_flag)?;
        check_task(&w, task).map_err(|why| usage(format!("{weights_flag} {path}: {why}")))?;
        out.push((any_policy_controller(&w).flag(weights_flag)?, format!("policy {path}")));
    }
    Ok(out)
}

/// The task a weight file was trained for, from its metadata (`"task"`, written by `sip train`):
/// `None` when the file does not say (files from elsewhere, or from before the swing-up).
fn trained_task(w: &AnyWeights) -> Option<Task> {
    let meta = match w {
        AnyWeights::V1(w) => &w.metadata,
        AnyWeights::V2(n) => &n.metadata,
    };
    meta.get("task").and_then(|t| t.as_str()).and_then(Task::from_name)
}

/// Whether a policy can run `task`: a swing-up needs the full angle (the sin/cos layout of
/// version 2), and a policy trained for one task is refused for the other.
pub fn check_task(w: &AnyWeights, task: Task) -> Result<(), String> {
    let full_circle = matches!(w, AnyWeights::V2(n) if n.inputs == sip_policy::net::InputLayout::SinCos);
    match (task, trained_task(w)) {
        (Task::SwingUp, _) if !full_circle => {
            Err("a policy that sees [x, alpha, x_dot, alpha_dot] (format version 1, \
             or version 2 with inputs \"state\") is a balance policy and cannot swing up; a swing-up policy sees the \
             sin/cos layout (version 2, inputs \"sin_cos\"), or use --controller swingup"
                .into())
        }
        (Task::Balance, Some(Task::SwingUp)) => Err("this policy was trained for the swing-up (its metadata says \
             task \"swingup\"): run it with --task swingup, or train a balance policy"
            .into()),
        (Task::SwingUp, Some(Task::Balance)) => Err("this policy was trained to balance (its metadata says task \
             \"balance\"): run it with --task balance, or train one with `sip train --task swingup`"
            .into()),
        _ => Ok(()),
    }
}

/// The one controller of `--weights FILE` or `--controller NAME` for `task`, sampled every `dt`
/// seconds, and its label for reports.
pub fn controller(args: &ControllerArgs, params: &Params, dt: f64, task: Task) -> CmdResult<(BoxedController, String)> {
    controller_from(args, params, dt, task, "--weights")
}

/// [`controller`], naming the weight file's flag `weights_flag` in its errors.
pub fn controller_from(
    args: &ControllerArgs,
    params: &Params,
    dt: f64,
    task: Task,
    weights_flag: &'static str,
) -> CmdResult<(BoxedController, String)> {
    if args.weights.len() + args.controller.len() != 1 {
        return Err(usage(format!("give exactly one of {weights_flag} FILE or --controller NAME")));
    }
    Ok(controllers_from(args, params, dt, task, weights_flag)?.remove(0))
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
    let settings =
        ScenarioSettings { episodes: args.episodes, seed: args.seed, tap_alpha_dot: args.tap, ..Default::default() };
    settings.validate().flag("--episodes/--tap")?;
    let mut ctrls = controllers_from(&args.controller, &base.params, base.dt, args.task, "--weights")?;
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
    let mut docs = Vec::new();
    let mut traces: Vec<Vec<Vec<sip_train::evaluate::TracePoint>>> = vec![Vec::new(); scenarios.len()];
    let mut all_complete = true;
    let mut summary: Vec<(String, Vec<ScenarioReport>)> = Vec::new();
    for (ctrl, label) in ctrls.iter_mut() {
        let started = Instant::now();
        let mut reports = Vec::new();
        for (k, s) in scenarios.iter().enumerate() {
            let mut trace = Vec::new();
            let tr = plot_dir.as_ref().map(|_| &mut trace);
            let r = run_scenario(&mut **ctrl, &base, *s, &settings, tr, &interrupted)?;
            traces[k].push(trace);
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
        all_complete &= complete;
        docs.push(json!({
            "controller": label.clone(),
            "settings": settings,
            "task": args.task.name(),
            "scenarios": reports,
            "complete": complete,
            "wall_seconds": secs,
            "verdict": verdict,
        }));
        summary.push((label.clone(), reports));
        if !complete {
            break;
        }
    }
    if summary.len() > 1 {
        write!(out, "\n{}", comparison(&summary, &scenarios))?;
    }
    if let Some(dir) = &plot_dir {
        // One figure per scenario: a row of the four panels per controller, named.
        for (k, s) in scenarios.iter().enumerate() {
            let rows: Vec<(&str, &[sip_train::evaluate::TracePoint])> =
                summary.iter().zip(&traces[k]).map(|((label, _), t)| (label.as_str(), t.as_slice())).collect();
            if !rows.is_empty() {
                output::write(dir.join(format!("{}.svg", s.name())), rollout_svg(&rows)?.as_bytes())?;
            }
        }
        // The recovered region as a map over its grid, a panel per controller.
        let maps: Vec<(&str, &sip_train::evaluate::RegionMap)> = summary
            .iter()
            .filter_map(|(label, reports)| {
                reports.iter().find_map(|r| r.region.as_ref()).map(|g| (label.as_str(), &g.map))
            })
            .collect();
        if !maps.is_empty() {
            output::write(dir.join("region_map.svg"), sip_train::report::region_svg(&maps)?.as_bytes())?;
        }
    }
    if let Some(f) = json_file {
        // One controller: its report (as before); several: `{"controllers": [report, ...]}`.
        let doc = if docs.len() == 1 { docs.remove(0) } else { json!({ "controllers": docs }) };
        f.write((serde_json::to_string_pretty(&doc)? + "\n").as_bytes())?;
    }
    if !all_complete {
        return Err(crate::Failure::Interrupted);
    }
    Ok(())
}

/// The controllers side by side: survival per scenario, one row per controller.
fn comparison(rows: &[(String, Vec<ScenarioReport>)], scenarios: &[Scenario]) -> String {
    let mut s = String::from("| controller |");
    for sc in scenarios {
        s.push_str(&format!(" {} |", sc.name()));
    }
    s.push_str("\n|---|");
    for _ in scenarios {
        s.push_str("---:|");
    }
    s.push('\n');
    for (label, reports) in rows {
        s.push_str(&format!("| {label} |"));
        for r in reports {
            s.push_str(&format!(" {:.0} % |", 100.0 * r.survival_rate));
        }
        s.push('\n');
    }
    s
}
