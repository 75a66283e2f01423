//! `sip lqr` and `sip eval`: the classical controllers and the evaluation scenarios.

use crate::cli::{ControllerArgs, EvalArgs, LqrArgs};
use crate::{CmdResult, Flag, parse_floats, period, signals, usage};
use serde_json::json;
use sip_control::{LqrDesign, LqrWeights, lqr};
use sip_dynamics::{EnvConfig, Params, Pendulum, SamplePeriod, Task};
use sip_policy::file::Network;
use sip_train::evaluate::controllers::{check_policy, check_rate, policy_label};
use sip_train::evaluate::verdict::{comparison, swing_table, swing_verdict, table, verdict};
use sip_train::evaluate::{
    BoxedController, EvalDocument, Scenario, ScenarioReport, ScenarioSettings, evaluate_double, evaluate_single,
    policy_controller,
};
use sip_train::output::{self, PendingFile};
use sip_train::report::rollout_svg;
use std::io::Write;
use std::sync::atomic::Ordering;
use std::time::Instant;

/// The smallest LQR weight `R` accepted, 1/V^2.
pub const MIN_R: f64 = 1e-9;
/// The largest LQR weight `R` accepted, 1/V^2.
pub const MAX_R: f64 = 1e9;

/// The LQR weights of `--q`/`--r` (Quanser's where absent).
pub fn lqr_weights(args: &ControllerArgs) -> CmdResult<LqrWeights> {
    lqr_weights_or(args, LqrWeights::QUANSER)
}

/// The LQR weights of `--q` (`N` values, each >= 0) and `--r`, `default` where absent.
fn lqr_weights_or<const N: usize>(args: &ControllerArgs, default: LqrWeights<N>) -> CmdResult<LqrWeights<N>> {
    weights_of(args.q.as_deref(), args.r, default)
}

fn weights_of<const N: usize>(q: Option<&str>, r: Option<f64>, default: LqrWeights<N>) -> CmdResult<LqrWeights<N>> {
    let mut w = default;
    if let Some(q) = q {
        w.q = parse_floats::<N>("--q", q)?;
        if w.q.iter().any(|v| *v < 0.0) {
            return Err(usage("--q: weights must be >= 0"));
        }
    }
    if let Some(r) = r {
        if !(r.is_finite() && (MIN_R..=MAX_R).contains(&r)) {
            return Err(usage(format!(
                "--r: must be in [{MIN_R:e}, {MAX_R:e}] 1/V^2 (R = 0 makes the Riccati equation singular, and R \
                 outside this range makes it too ill-conditioned to solve in double precision)"
            )));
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
    dt: SamplePeriod,
    task: Task,
    weights_flag: &'static str,
) -> CmdResult<Vec<(BoxedController, String)>> {
    if args.weights.is_empty() && args.controller.is_empty() {
        return Err(usage(format!("give {weights_flag} FILE or --controller NAME")));
    }
    let weights = lqr_weights(args)?;
    let design = match &args.design_plant {
        Some(_) => crate::plant_of("--design-plant", args.design_plant.as_deref(), &[])?.0,
        None => *params,
    };
    let params = &design;
    let mut out = Vec::new();
    for c in &args.controller {
        out.push((c.build(params, dt, &weights)?, c.label(&weights)));
    }
    for path in &args.weights {
        let (w, label) = load_policy(path, weights_flag, Pendulum::Single, task, dt, args.allow_rate_mismatch)?;
        out.push((policy_controller(&w).flag(weights_flag)?, label));
    }
    Ok(out)
}

/// The policy of the weight file `path` (given as `weights_flag`) for `task` on `pendulum` at
/// the period `dt`, and its label for reports. A policy of the other pendulum or task is refused
/// ([`check_policy`]), as is one trained at another period unless
/// `allow_rate_mismatch` (then a warning). A policy whose training stopped before its gate
/// passed says so in its label, so in every report.
fn load_policy(
    path: &str,
    weights_flag: &str,
    pendulum: Pendulum,
    task: Task,
    dt: SamplePeriod,
    allow_rate_mismatch: bool,
) -> CmdResult<(Network, String)> {
    let w = Network::load(path).flag(weights_flag)?;
    check_policy(&w, pendulum, task).map_err(|why| usage(format!("{weights_flag} {path}: {why}")))?;
    if let Err(why) = check_rate(&w, dt) {
        if !allow_rate_mismatch {
            return Err(usage(format!("{weights_flag} {path}: {why}; --allow-rate-mismatch runs it anyway")));
        }
        crate::note!("warning: {weights_flag} {path}: {why}");
    }
    let label = policy_label(path, &w);
    Ok((w, label))
}

/// The one controller of `--weights FILE` or `--controller NAME` for `task`, sampled every `dt`
/// seconds, and its label for reports.
pub fn controller(
    args: &ControllerArgs,
    params: &Params,
    dt: SamplePeriod,
    task: Task,
) -> CmdResult<(BoxedController, String)> {
    controller_from(args, params, dt, task, "--weights")
}

/// [`controller`], naming the weight file's flag `weights_flag` in its errors.
pub fn controller_from(
    args: &ControllerArgs,
    params: &Params,
    dt: SamplePeriod,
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
    let design =
        if args.discrete { LqrDesign::Discrete { dt: period("--dt", args.dt)? } } else { LqrDesign::Continuous };
    let (k, eigenvalues, q, r) = if args.double {
        let w = weights_of(args.q.as_deref(), args.r, LqrWeights::DIP)?;
        let sol = lqr::design_dip(&sip_dynamics::dip::DipParams::default(), w.q, w.r, design)
            .map_err(|e| usage(format!("--q/--r: {e}")))?;
        (sol.k.to_vec(), sol.closed_loop_eigenvalues.to_vec(), w.q.to_vec(), w.r)
    } else {
        let w = weights_of(args.q.as_deref(), args.r, LqrWeights::QUANSER)?;
        let sol = lqr::design(&Params::default(), &w, design).map_err(|e| usage(format!("--q/--r: {e}")))?;
        (sol.k.to_vec(), sol.closed_loop_eigenvalues.to_vec(), w.q.to_vec(), w.r)
    };
    let eig: Vec<[f64; 2]> = eigenvalues.iter().map(|l| [l.re, l.im]).collect();
    let line = json!({
        "K": k,
        "closed_loop_eigenvalues": eig,
        "design": if args.discrete { "discrete" } else { "continuous" },
        "dt": if args.discrete { Some(args.dt) } else { None },
        "plant": if args.double { "double" } else { "single" },
        "q": q,
        "r": r,
    });
    writeln!(out, "{line}")?;
    Ok(())
}

/// The scenarios `names` (`--scenario`, each once, in the order given; none: all of the task's),
/// each of which must be one of the task's, else refused naming those it takes.
fn scenarios_of(names: &[String], pendulum: Pendulum, task: Task) -> CmdResult<Vec<Scenario>> {
    Scenario::select(names, pendulum, task).map_err(|e| usage(format!("--scenario: {e}")))
}

/// Run `sip eval`.
pub fn eval(args: EvalArgs, out: &mut dyn Write) -> CmdResult {
    if args.double {
        return eval_double(args, out);
    }
    let swing = args.task == Task::SwingUp;
    let (params, _) = crate::plant_of("--plant", args.plant.as_deref(), &[])?;
    let base = EnvConfig {
        dt: period("--dt", args.dt)?,
        params,
        ..if swing { EnvConfig::swing_up() } else { EnvConfig::default() }
    };
    let scenarios = scenarios_of(&args.scenarios, Pendulum::Single, args.task)?;
    let settings =
        ScenarioSettings { episodes: args.episodes, seed: args.seed, tap_alpha_dot: args.tap, ..Default::default() };
    settings.validate().flag("--episodes/--tap")?;
    let mut ctrls = controllers_from(&args.controller, &base.params, base.dt, args.task, "--weights")?;
    // Destinations are checked before the work starts.
    let json_file = args.json.as_ref().map(|p| PendingFile::new(p).flag("--json")).transpose()?;
    let plot_dir = plot_dir(args.plot.as_deref())?;
    let stop = signals::stop_flag();
    let interrupted = || stop.load(Ordering::SeqCst);
    let mut docs = Vec::new();
    let mut traces: Vec<Vec<Vec<sip_train::evaluate::TracePoint>>> = vec![Vec::new(); scenarios.len()];
    let mut all_complete = true;
    let mut summary: Vec<(String, Vec<ScenarioReport>)> = Vec::new();
    for (ctrl, label) in ctrls.iter_mut() {
        let started = Instant::now();
        let (reports, scenario_traces) =
            evaluate_single(&mut **ctrl, &base, &scenarios, &settings, plot_dir.is_some(), &interrupted)?;
        for (k, t) in scenario_traces.into_iter().enumerate() {
            traces[k].push(t);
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
        let doc = EvalDocument::new(label, Pendulum::Single, args.task, &settings, &reports, scenarios.len(), secs);
        let complete = doc.complete;
        all_complete &= complete;
        docs.push(EvalDocument { verdict: Some(&verdict), ..doc }.to_json());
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
    finish_eval(json_file, docs, all_complete)
}

/// `--plot DIR` of `sip eval`, created before the work starts.
fn plot_dir(dir: Option<&str>) -> CmdResult<Option<std::path::PathBuf>> {
    match dir {
        Some(d) => {
            std::fs::create_dir_all(d).flag(&format!("--plot {d}"))?;
            Ok(Some(std::path::PathBuf::from(d)))
        }
        None => Ok(None),
    }
}

/// The end of `sip eval` (either plant): `--json`'s document (one controller: its report;
/// several: `{"controllers": [report, ...]}`), then the interrupt's status if a report is short.
fn finish_eval(json_file: Option<PendingFile>, mut docs: Vec<serde_json::Value>, all_complete: bool) -> CmdResult {
    if let Some(f) = json_file {
        let doc = if docs.len() == 1 { docs.remove(0) } else { json!({ "controllers": docs }) };
        f.write((serde_json::to_string_pretty(&doc)? + "\n").as_bytes())?;
    }
    if !all_complete {
        return Err(crate::Failure::Interrupted);
    }
    Ok(())
}

/// A double-pendulum controller of `sip eval --double`, its label, and its gain (the LQR's).
pub(crate) type DipController = (Box<dyn sip_control::Controller<6>>, String, Option<[f64; 6]>);

/// The double pendulum's controllers of `task` that `c` names: its LQR (discrete, at `dt`,
/// designed on `design`; the balance only) and its policies (weight files of a double-pendulum
/// layout; a single-pendulum policy or one of the other task is refused by name
/// ([`check_policy`]), as is a policy of another rate unless `--allow-rate-mismatch`).
pub(crate) fn dip_controllers(
    c: &ControllerArgs,
    design: &sip_dynamics::dip::DipParams,
    dt: SamplePeriod,
    task: Task,
    weights_flag: &str,
) -> CmdResult<Vec<DipController>> {
    use sip_control::Lqr;
    if let Some(other) = c.controller.iter().find(|k| k.name() != "lqr") {
        return Err(usage(format!(
            "--controller {}: a single-pendulum design; --double takes --controller lqr",
            other.name()
        )));
    }
    if !c.controller.is_empty() {
        sip_train::evaluate::controllers::check_dip_lqr(task)
            .map_err(|why| usage(format!("--controller lqr: {why} (--weights FILE)")))?;
    }
    let mut ctrls: Vec<DipController> = Vec::new();
    if !c.controller.is_empty() {
        let weights = lqr_weights_or(c, LqrWeights::DIP)?;
        let lqr = Lqr::dip(design, &weights, LqrDesign::Discrete { dt }).map_err(|e| usage(format!("--q/--r: {e}")))?;
        let label = sip_train::evaluate::controllers::dip_lqr_label(&weights);
        ctrls.push((Box::new(lqr), label, Some(lqr.gain())));
    }
    for path in &c.weights {
        let (w, label) = load_policy(path, weights_flag, Pendulum::Double, task, dt, c.allow_rate_mismatch)?;
        let f = w.to_f32();
        f.as_ref().check().map_err(|e| usage(format!("{weights_flag} {path}: layers: {e}")))?;
        ctrls.push((Box::new(f), label, None));
    }
    Ok(ctrls)
}

/// `sip eval --double`: the double pendulum's LQR and policies (inputs `dip_state`) on its
/// scenarios (a table each, JSON, the region's map with `--plot`), on the double pendulum of
/// `--plant` (its cart and lower link, and its `[upper]` or the defaults), the LQR designed on
/// it or on `--design-plant`; with `--task swingup` its swing-up policies on the swing-up's
/// scenarios. What the double pendulum does not take (a single-pendulum policy, the single
/// pendulum's other controllers and scenarios, a policy of the other task) is refused by name.
fn eval_double(args: EvalArgs, out: &mut dyn Write) -> CmdResult {
    use sip_dynamics::dip_env::DipEnvConfig;
    use sip_train::evaluate::double::dip_table;
    let c = &args.controller;
    if c.controller.is_empty() && c.weights.is_empty() {
        return Err(usage("--double: give --controller lqr or --weights FILE (a double-pendulum policy)"));
    }
    let swing = args.task == Task::SwingUp;
    let scenarios = scenarios_of(&args.scenarios, Pendulum::Double, args.task)?;
    let (params, _) = crate::dip_plant_of("--plant", args.plant.as_deref(), &[])?;
    let task = if swing { DipEnvConfig::swing_up() } else { DipEnvConfig::default() };
    let base = DipEnvConfig { dt: period("--dt", args.dt)?, params, ..task };
    let design = match &c.design_plant {
        Some(_) => crate::dip_plant_of("--design-plant", c.design_plant.as_deref(), &[])?.0,
        None => params,
    };
    let settings =
        ScenarioSettings { episodes: args.episodes, seed: args.seed, tap_alpha_dot: args.tap, ..Default::default() };
    settings.validate().flag("--episodes/--tap")?;
    let mut ctrls = dip_controllers(c, &design, base.dt, args.task, "--weights")?;
    let json_file = args.json.as_ref().map(|p| PendingFile::new(p).flag("--json")).transpose()?;
    let plot_dir = plot_dir(args.plot.as_deref())?;
    let stop = signals::stop_flag();
    let interrupted = || stop.load(Ordering::SeqCst);
    let mut docs = Vec::new();
    let mut regions = Vec::new();
    let mut all_complete = true;
    for (ctrl, label, gain) in ctrls.iter_mut() {
        let started = Instant::now();
        let reports = evaluate_double(&mut **ctrl, &base, &scenarios, &settings, &interrupted)?;
        let secs = started.elapsed().as_secs_f64();
        let episodes: u32 = reports.iter().map(|r| r.episodes).sum();
        writeln!(out, "controller: {label}; seed {}; {episodes} episodes in {secs:.2} s", args.seed)?;
        write!(out, "{}", dip_table(&reports))?;
        if let Some(g) = reports.iter().find_map(|r| r.region.clone()) {
            regions.push((label.clone(), g));
        }
        let doc = EvalDocument::new(label, Pendulum::Double, args.task, &settings, &reports, scenarios.len(), secs);
        let complete = doc.complete;
        all_complete &= complete;
        docs.push(EvalDocument { gain: gain.as_ref().map(|g| g.as_slice()), ..doc }.to_json());
        if !complete {
            break;
        }
    }
    if let Some(dir) = &plot_dir {
        // The recovered region over both links' initial angles, a panel per controller: rows
        // the upper link's angle, columns the lower's.
        let maps: Vec<(String, Vec<Vec<bool>>, &sip_train::evaluate::double::DipRegion)> = regions
            .iter()
            .map(|(label, g)| {
                let n = g.alpha0_deg.len();
                let rows = (0..n).map(|j| (0..n).map(|i| g.recovered[i][j]).collect()).collect();
                (label.clone(), rows, g)
            })
            .collect();
        let grids: Vec<(&str, sip_train::report::RegionGrid<'_>)> = maps
            .iter()
            .map(|(label, rows, g)| {
                let grid = sip_train::report::RegionGrid {
                    x: &g.alpha0_deg,
                    y: &g.alpha0_deg,
                    recovered: rows,
                    x_desc: "initial alpha1 (deg)",
                    y_desc: "initial alpha2 (deg)",
                    y_decimals: 0,
                };
                (label.as_str(), grid)
            })
            .collect();
        if !grids.is_empty() {
            output::write(dir.join("region_map.svg"), sip_train::report::grid_svg(&grids)?.as_bytes())?;
        }
    }
    finish_eval(json_file, docs, all_complete)
}
