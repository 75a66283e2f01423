//! `sip lqr` and `sip eval`: the classical controllers and the evaluation scenarios.

use crate::cli::{EvalArgs, LqrArgs};
use crate::{CmdResult, Failure, parse_floats, usage};
use serde_json::json;
use sip_control::{Controller, Lqr, LqrDesign, LqrWeights, Pid, PidGains, PolicyController, Sdre, lqr};
use sip_dynamics::{EnvConfig, Params};
use sip_policy::file::{RUNTIME_HIDDEN_SIZES, Weights, with_policy};
use sip_train::report::rollout_svg;
use sip_train::scenario::{Scenario, ScenarioReport, ScenarioSettings, run_scenario};
use std::io::Write;
use std::path::Path;
use std::time::Instant;

/// The names `--controller` accepts.
pub const CONTROLLERS: [&str; 3] = ["lqr", "pid", "sdre"];

/// A boxed controller.
pub type BoxedController = Box<dyn Controller + Send>;

/// Build a classical controller by name for `params` at sample period `dt`: `lqr` (DARE on the
/// zero-order-hold model at `dt`, Quanser's weights), `pid` (default gains), `sdre` (Quanser's
/// weights).
pub fn classical(name: &str, params: &Params, dt: f64) -> CmdResult<BoxedController> {
    let design_err = |e: sip_control::RiccatiError| Failure::Runtime(anyhow::anyhow!("{name}: {e}"));
    Ok(match name {
        "lqr" => Box::new(Lqr::new(params, &LqrWeights::QUANSER, LqrDesign::Discrete { dt }).map_err(design_err)?),
        "pid" => Box::new(
            Pid::new(PidGains::default(), dt).map_err(|f| Failure::Runtime(anyhow::anyhow!("pid: invalid `{f}`")))?,
        ),
        "sdre" => Box::new(Sdre::new(params, &LqrWeights::QUANSER).map_err(design_err)?),
        _ => return Err(usage(format!("--controller: unknown `{name}` (expected one of {})", CONTROLLERS.join(", ")))),
    })
}

/// The trained policy of a weight file as a controller (mean action, f32 inference).
pub fn policy_controller(path: &str) -> CmdResult<BoxedController> {
    let w = Weights::load(path).map_err(|e| usage(format!("--weights: {e}")))?;
    with_policy!(&w, p => Box::new(PolicyController::new(p)) as BoxedController)
        .map_err(|_| usage(format!("--weights: hidden size {} is not one of {RUNTIME_HIDDEN_SIZES:?}", w.hidden())))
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
    writeln!(out, "{line}").map_err(|e| Failure::Runtime(e.into()))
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

/// Run `sip eval`.
pub fn eval(args: EvalArgs, out: &mut dyn Write) -> CmdResult {
    let base = EnvConfig::default();
    let scenarios: Vec<Scenario> = if args.scenarios.is_empty() {
        Scenario::ALL.to_vec()
    } else {
        let mut v = Vec::new();
        for name in &args.scenarios {
            let s = Scenario::from_name(name).ok_or_else(|| {
                let all: Vec<&str> = Scenario::ALL.iter().map(|s| s.name()).collect();
                usage(format!("--scenario: unknown `{name}` (expected one of {})", all.join(", ")))
            })?;
            if !v.contains(&s) {
                v.push(s);
            }
        }
        v
    };
    let settings =
        ScenarioSettings { episodes: args.episodes, seed: args.seed, tap_alpha_dot: args.tap, ..Default::default() };
    settings.validate().map_err(|e| usage(format!("--episodes/--tap: {e}")))?;
    let (mut ctrl, label) = match (&args.weights, &args.controller) {
        (Some(path), None) => (policy_controller(path)?, format!("policy {path}")),
        (None, Some(name)) => (classical(name, &base.params, base.dt)?, name.clone()),
        _ => return Err(usage("give exactly one of --weights FILE or --controller NAME")),
    };
    if let Some(dir) = &args.plot {
        std::fs::create_dir_all(dir).map_err(|e| Failure::Runtime(anyhow::anyhow!("--plot {dir}: {e}")))?;
    }
    let started = Instant::now();
    let mut reports = Vec::new();
    let mut trace = Vec::new();
    for s in &scenarios {
        let tr = args.plot.as_ref().map(|_| &mut trace);
        let r = run_scenario(&mut ctrl, &base, *s, &settings, tr).map_err(|e| Failure::Runtime(e.into()))?;
        if let Some(dir) = &args.plot {
            let svg = rollout_svg(&[(s.name(), &trace)]).map_err(|e| Failure::Runtime(e.into()))?;
            sip_train::report::write_file(Path::new(dir), &format!("{}.svg", s.name()), svg.as_bytes())
                .map_err(|e| Failure::Runtime(e.into()))?;
        }
        reports.push(r);
    }
    let secs = started.elapsed().as_secs_f64();
    let episodes: u32 = reports.iter().map(|r| r.episodes).sum();
    let io = |e: std::io::Error| Failure::Runtime(e.into());
    writeln!(out, "controller: {label}; seed {}; {episodes} episodes in {secs:.2} s", args.seed).map_err(io)?;
    write!(out, "{}", table(&reports)).map_err(io)?;
    if let Some(path) = &args.json {
        let doc = json!({
            "controller": label,
            "settings": settings,
            "scenarios": reports,
            "wall_seconds": secs,
        });
        let text = serde_json::to_string_pretty(&doc).map_err(|e| Failure::Runtime(e.into()))? + "\n";
        sip_policy::file::write_atomic(Path::new(path), text.as_bytes())
            .map_err(|e| Failure::Runtime(anyhow::anyhow!("--json {path}: {e}")))?;
    }
    Ok(())
}
