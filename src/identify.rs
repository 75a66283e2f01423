//! `sip excite`, `sip identify` and `sip bringup`: from a user's rig to a plant file, and on to a
//! policy fit for that rig.

use crate::cli::{ControllerArgs, DeployArgs, ExciteArgs, IdentifyArgs};
use crate::{CmdResult, Failure, Flag, parse_floats, runtime, usage};
use serde_json::json;
use sip_dynamics::{Params, Task};
use sip_train::identify::excite::{Excite, ExciteConfig};
use sip_train::identify::upper::{UPPER_GROUPS, fit_upper};
use sip_train::identify::{FitConfig, GROUPS, RigLog, compare, fit};
use sip_train::output::PendingFile;
use sip_train::plant::PlantFile;
use std::io::Write;

/// The experiments of `args`, validated.
pub fn excite_config(args: &ExciteArgs) -> CmdResult<ExciteConfig> {
    let cfg = ExciteConfig {
        rate_hz: args.rate as f64,
        cart_s: args.cart_seconds,
        swing_s: args.swing_seconds,
        amplitude_v: args.amplitude,
        band_hz: parse_floats::<2>("--band", &args.band)?,
        box_m: args.box_m,
        swing_deg: args.swing_deg,
    };
    cfg.validate().map_err(|e| match e {
        sip_train::Error::Config { field, problem } => {
            let flag = match field.as_str() {
                "cart_s" => "--cart-seconds",
                "swing_s" => "--swing-seconds",
                "amplitude_v" => "--amplitude",
                "band_hz" => "--band",
                "box_m" => "--box-m",
                "swing_deg" => "--swing-deg",
                _ => "--rate",
            };
            usage(format!("{flag}: {problem}"))
        }
        other => Failure::from(other),
    })?;
    Ok(cfg)
}

/// Run `sip excite`: the experiments through the real-time loop, its safety layer in swing-up
/// mode (the device armed hanging; no pendulum limit; the cart within `--cart-limit`), every
/// sample logged. The summary line is `sip deploy`'s.
pub fn excite(args: ExciteArgs, out: &mut dyn Write) -> CmdResult {
    let cfg = excite_config(&args)?;
    let deploy = DeployArgs {
        port: args.port,
        controller: ControllerArgs::default(),
        rate: args.rate,
        // Half a second of 0 V at the end: the log ends at rest.
        duration: cfg.duration_s() + 0.5,
        log: Some(args.log),
        max_volts: 10.0,
        slew: 500.0,
        cart_limit: Some(args.cart_limit),
        pendulum_limit: 20.0,
        task: Task::SwingUp,
        double: args.double,
        cart_speed_limit: 2.0,
        sensor_timeout_ms: args.sensor_timeout_ms,
        loss_budget: 16,
        deadline_budget: 16,
        cutoff: 50.0,
        rt_priority: None,
        cpu: None,
        status: "auto".into(),
        baud: args.baud,
        plant: None,
    };
    crate::hil::deploy_with(deploy, Some(Excite::new(cfg)), out)
}

/// Run `sip identify`: read the logs, fit, print the estimates, write the plant file (and the
/// figure). Exit status 0 with a plant file; 1 when the logs do not determine the plant (no
/// file, saying what is missing and which experiment supplies it); 2 for bad logs or flags.
pub fn identify(args: IdentifyArgs, out: &mut dyn Write) -> CmdResult {
    if args.double {
        return identify_upper(args, out);
    }
    let prior = match &args.prior {
        Some(p) => PlantFile::load(p).flag("--prior")?.params,
        None => Params::default(),
    };
    // Destinations first: a bad --out is found before the fit.
    let plant_out = PendingFile::new(&args.out).flag("--out")?;
    let plot = args.plot.as_ref().map(|p| PendingFile::new(p).flag("--plot")).transpose()?;
    let logs = args.logs.iter().map(|p| RigLog::load(p).flag("--log")).collect::<CmdResult<Vec<_>>>()?;
    let cfg = FitConfig { window: args.window, ..FitConfig::default() };
    let result = fit(&logs, &prior, &cfg).flag("--log")?;
    writeln!(out, "| quantity | estimate | standard error | determined |")?;
    writeln!(out, "|---|---:|---:|---|")?;
    for ((name, e), (_, unit)) in result.groups.iter().zip(GROUPS) {
        let ok = if result.undetermined.contains(name) { "no" } else { "yes" };
        writeln!(out, "| `{name}` ({unit}) | {:.6} | {:.2e} | {ok} |", e.value, e.std_error)?;
    }
    writeln!(
        out,
        "residual RMS: cart {:.1} um, pendulum {:.3} deg over {} samples of {} log(s)",
        result.residual_rms[0] * 1e6,
        result.residual_rms[1].to_degrees(),
        result.samples,
        logs.len()
    )?;
    if let Some(f) = plot {
        let rows = compare(&logs[0], &result.params, &result.offsets, cfg.window, cfg.delay_samples);
        let svg = sip_train::report::identify_svg(&rows).flag("--plot")?;
        f.write(svg.as_bytes()).flag("--plot")?;
    }
    write_plant(result.plant_file(&args.logs), plant_out, out)?;
    let p = &result.params;
    writeln!(
        out,
        "{}",
        json!({"written": args.out, "params": {"lp": p.lp, "mp": p.mp, "m": p.m, "rm": p.rm, "beq": p.beq, "bp": p.bp,
            "fc": p.fc, "tc": p.tc}, "offsets": {"alpha_rad": result.offsets.alpha_rad, "volts": result.offsets.volts},
            "undetermined": result.undetermined})
    )?;
    Ok(())
}

/// The fit's plant file written to `dest`; where the logs did not determine it, the JSON line
/// that says why, and exit status 1.
fn write_plant(file: Result<PlantFile, sip_train::Error>, dest: PendingFile, out: &mut dyn Write) -> CmdResult {
    let file = match file {
        Ok(f) => f,
        Err(sip_train::Error::Undetermined(why)) => {
            writeln!(out, "{}", json!({"written": false, "why": why}))?;
            return Err(runtime(format!("no plant file written: {why}")));
        }
        Err(e) => return Err(e.into()),
    };
    dest.write(file.to_toml()?.as_bytes()).flag("--out")
}

/// `sip identify --double`: the joint and the upper link fitted to double-pendulum logs, the
/// cart and the lower link held at `--prior`'s; the file written is the prior's with `[upper]`.
fn identify_upper(args: IdentifyArgs, out: &mut dyn Write) -> CmdResult {
    let Some(prior_path) = &args.prior else {
        return Err(usage(
            "--double needs --prior FILE: the cart and the lower link (sip identify on logs of sip excite with the \
             upper link removed)",
        ));
    };
    if args.plot.is_some() {
        return Err(usage("--plot with --double: the figure is the single pendulum's (its two encoders) only"));
    }
    let prior = PlantFile::load(prior_path).flag("--prior")?;
    let plant_out = PendingFile::new(&args.out).flag("--out")?;
    let logs = args.logs.iter().map(|p| RigLog::load(p).flag("--log")).collect::<CmdResult<Vec<_>>>()?;
    let cfg = FitConfig { window: args.window, ..FitConfig::default() };
    let result = fit_upper(&logs, &prior.double(), &prior.offsets, &cfg).flag("--log")?;
    writeln!(out, "| quantity | estimate | standard error | determined |")?;
    writeln!(out, "|---|---:|---:|---|")?;
    for (name, e) in &result.estimates {
        let unit = UPPER_GROUPS.iter().find(|(n, _)| n == name).map_or("", |(_, u)| *u);
        let ok = if result.undetermined.contains(name) { "no" } else { "yes" };
        writeln!(out, "| `{name}` ({unit}) | {:.6} | {:.2e} | {ok} |", e.value, e.std_error)?;
    }
    let [rx, r1, r2] = result.residual_rms;
    writeln!(
        out,
        "residual RMS: cart {:.1} um, pivot {:.3} deg, joint {:.3} deg over {} samples of {} log(s)",
        rx * 1e6,
        r1.to_degrees(),
        r2.to_degrees(),
        result.samples,
        logs.len()
    )?;
    write_plant(result.plant_file(&prior, &args.logs), plant_out, out)?;
    let (u, p) = (&result.params.upper, &result.params.ip02);
    writeln!(
        out,
        "{}",
        json!({"written": args.out, "upper": {"joint_at": u.joint_at, "joint_mass": u.joint_mass, "m2": u.m2,
            "l2": u.l2, "b2": u.b2, "tc2": u.tc2}, "pivot_refit": result.pivot_refit, "params": {"bp": p.bp, "tc": p.tc},
            "undetermined": result.undetermined})
    )?;
    Ok(())
}

/// The scenarios `sip bringup` judges a policy on, on the fitted plant.
const BRINGUP_SCENARIOS: [sip_train::evaluate::Scenario; 6] = {
    use sip_train::evaluate::Scenario as S;
    [S::Nominal, S::Noise, S::Delay, S::Play, S::Plants, S::Rig]
};

/// The least held-out survival of a policy fit for its rig.
pub const FIT_SURVIVAL: f64 = 0.99;

/// The gate's cart limit of a bring-up's training, m: the recipe's 40 mm let the policies of
/// fitted plants keep the cart 10-30 % farther out than the LQR designed on the same fit (on the
/// `rig` scenario); 30 mm closes the gap (seeds 0-4 of one fitted plant: 17.1-18.4 mm against the
/// LQR's 17.7); 25 mm did not pass within the cap.
pub const BRINGUP_GATE_RMS_X_M: f64 = 0.03;

/// A candidate ends the search when it survives every selection episode and its cart RMS there
/// is at most this fraction of the fitted LQR's: margins for step 4's held-out episodes (in the
/// bring-up study a candidate at 19.0 mm against the LQR's 19.2 mm on 20 selection episodes kept
/// 18.2 mm against 17.8 mm on step 4's; one that survived 100 of 100 selection episodes lost 2 of
/// step 4's 100; both times the bring-up said not fit). That candidate is the one kept; when none
/// ends the search, one that survived every episode, else one that survived at least 99 %, the
/// closest first.
pub const SELECT_MARGIN: f64 = 0.95;

/// The selection runs this many times step 4's episodes (`--episodes`), seeds of its own.
pub const SELECT_EPISODES: u32 = 3;

/// The training candidates of a bring-up, in order: `(gate cart limit m, its ratio to the
/// fitted LQR's RMS x, trial cap)`, seed `k` for candidate `k`. A candidate's gate is the larger
/// of its limit and its ratio times the cart RMS that the LQR designed on the fit keeps on the
/// fitted plant's `rig` scenario: a plant on which the LQR itself keeps the cart 33 mm out (a
/// long, heavy pendulum with 0.9 N of cart friction, in the bring-up study) gets gates it can
/// pass, the rest the fixed limits. The first whose policy keeps the cart within
/// [`SELECT_MARGIN`] of that LQR's RMS ends the search, else the closest survivor is kept.
/// First the robust recipe's own gate (40 mm RMS under the training conditions), which passes
/// within seconds (and again, with the next seed, while no candidate has survived or the closest
/// is within the margin but lost an episode); then, where the closest survivor keeps the cart
/// beyond the margin (on some fitted plants 10-30 % farther than the LQR), short
/// candidates alternately at 30 and 20 mm, each capped at 10 000 trials (those that pass need a
/// few thousand; one that cannot stops within about 5 s). Which seed gives a close cart varies
/// more than which gate does: on `examples/plants/rig-with-friction.toml` (the medium pendulum
/// with cart friction) candidates kept 13.3-45.3 mm against the LQR's 20.0 mm, at 20 and at
/// 30 mm alike.
pub const CANDIDATES: [(f64, f64, u32); 7] = [
    (0.04, 1.3, 40_000),
    (BRINGUP_GATE_RMS_X_M, 1.0, 10_000),
    (0.02, 0.75, 10_000),
    (BRINGUP_GATE_RMS_X_M, 1.0, 10_000),
    (0.02, 0.75, 10_000),
    (BRINGUP_GATE_RMS_X_M, 1.0, 10_000),
    (0.02, 0.75, 10_000),
];

/// Run `sip bringup`: in `--out`, each step once (a step whose file is there is done: an
/// interrupted bring-up resumes where it stopped):
///
/// 1. `excite.csv`: `sip excite` on the rig (written under another name until the experiment
///    completed);
/// 2. `plant.toml`, `identify.svg`: `sip identify`;
/// 3. `train/`: `train --plant plant.toml` (the default recipe around the fitted plant);
/// 4. `eval.json`: the policy and the discrete LQR designed on the fitted plant, on it, in the
///    scenarios of the rig's imperfections;
/// 5. `report.md`: the verdict, whether the policy is fit for this rig and why.
///
/// Exit status 0 when the policy is fit for the rig, 1 when it is not (or a step failed), 2 for
/// bad flags, 130 after a signal (the motor stopped safely; the finished steps kept).
pub fn bringup(args: crate::cli::BringupArgs, out: &mut dyn Write) -> CmdResult {
    use crate::cli::{TrainArgs, TrainCommand};
    use sip_train::evaluate::{Classical, ScenarioSettings, policy_controller, run_scenario};
    use std::path::Path;
    let dir = Path::new(&args.out);
    if std::fs::symlink_metadata(dir).is_ok_and(|m| !m.is_dir() || m.file_type().is_symlink()) {
        return Err(usage(format!("--out {}: not a directory", args.out)));
    }
    std::fs::create_dir_all(dir).flag("--out")?;
    let path = |name: &str| dir.join(name).to_string_lossy().into_owned();
    let stop = crate::signals::stop_flag();
    let interrupted = || stop.load(std::sync::atomic::Ordering::SeqCst);
    // 1. The experiments.
    if !dir.join("excite.csv").is_file() {
        writeln!(out, "bring-up 1/5: the identification experiments on {}", args.port)?;
        let partial = path(".excite.partial.csv");
        let ex = ExciteArgs {
            port: args.port.clone(),
            log: partial.clone(),
            rate: args.rate,
            cart_seconds: 20.0,
            swing_seconds: 30.0,
            amplitude: 2.5,
            band: "0.5,8".into(),
            box_m: 0.12,
            swing_deg: 25.0,
            cart_limit: 0.3,
            sensor_timeout_ms: 100,
            double: false,
            baud: args.baud,
        };
        let r = excite(ex, out);
        if r.is_err() {
            let _ = std::fs::remove_file(&partial);
            return r;
        }
        std::fs::rename(&partial, dir.join("excite.csv")).flag("--out")?;
    }
    if interrupted() {
        return Err(Failure::Interrupted);
    }
    // 2. The fit.
    if !dir.join("plant.toml").is_file() {
        writeln!(out, "bring-up 2/5: identification")?;
        identify(
            IdentifyArgs {
                logs: vec![path("excite.csv")],
                out: path("plant.toml"),
                prior: None,
                window: FitConfig::default().window,
                plot: Some(path("identify.svg")),
                double: false,
            },
            out,
        )?;
    }
    let plant = PlantFile::load(&path("plant.toml")).flag("--out")?;
    // 3. Training around the fit: candidates of successive seeds, each held against the LQR
    // designed on the same fit on the fitted plant's `rig` scenario (episodes of their own, not
    // those of step 4); the first that survives and keeps the cart as close as the LQR is kept,
    // or after CANDIDATES the closest.
    let train_dir = dir.join("train");
    if !train_dir.join("policy.json").is_file() {
        writeln!(out, "bring-up 3/5: training for the fitted plant")?;
        let flag = |name: &str| {
            sip_train::train::settings::SETTINGS
                .iter()
                .find(|s| s.flag == name)
                .ok_or_else(|| runtime(format!("internal: no setting --{name}")))
        };
        let base = sip_dynamics::EnvConfig { params: plant.params, ..Default::default() };
        let select = ScenarioSettings {
            episodes: args.episodes.saturating_mul(SELECT_EPISODES),
            seed: 1_000_003,
            ..Default::default()
        };
        let rig = sip_train::evaluate::Scenario::Rig;
        let mut lqr = Classical::Lqr.build(&plant.params, base.dt, &sip_control::LqrWeights::QUANSER)?;
        let lqr_rms = run_scenario(&mut *lqr, &base, rig, &select, None, &interrupted)?.rms_x_m;
        let mut best: Option<((u8, f64), String)> = None;
        for (k, &planned) in CANDIDATES.iter().enumerate() {
            // A tighter gate only where the cart is what is wrong: where the closest candidate
            // so far survived (at least 99 %) but kept the cart beyond the margin. Otherwise the
            // next is the recipe's own again, with the next seed: while none has survived (on a
            // hard plant, a long, heavy pendulum with 1 N of cart friction, the tighter gates did
            // not pass within their caps, and survival comes first), and where one is close
            // enough but lost an episode (in the bring-up study, four plants whose first
            // candidate was well within the margin at 99 % spent six tighter candidates failing
            // their caps, up to 104 s per plant).
            let too_far = best.as_ref().is_some_and(|((tier, rms), _)| *tier < 3 && *rms > SELECT_MARGIN * lqr_rms);
            let (limit, ratio, cap) = if k > 0 && !too_far { CANDIDATES[0] } else { planned };
            let gate = limit.max(ratio * lqr_rms).min(0.2);
            let name = format!(".candidate-{k}");
            let seed = args.seed.wrapping_add(k as u64);
            let mut settings = TrainArgs { plant: Some(path("plant.toml")), ..TrainArgs::default() };
            settings.settings = crate::cli::SettingFlags(vec![
                (flag("seed")?, seed.to_string()),
                (flag("gate-max-rms-x")?, gate.to_string()),
                (flag("max-trials")?, cap.to_string()),
            ]);
            let cmd = TrainCommand { out: Some(path(&name)), quiet: true, threads: None, settings };
            match crate::train::run(cmd, out) {
                Ok(()) => {}
                Err(Failure::Interrupted) => return Err(Failure::Interrupted),
                // A candidate that did not pass its gate is not kept.
                Err(Failure::Runtime(_)) => {
                    writeln!(out, "candidate {k} (seed {seed}, gate {:.1} mm): did not pass its gate", 1e3 * gate)?;
                    continue;
                }
                Err(e) => return Err(e),
            }
            let net = sip_policy::file::Network::load(dir.join(&name).join("policy.json")).flag("--out")?;
            let r = run_scenario(&mut *policy_controller(&net)?, &base, rig, &select, None, &interrupted)?;
            writeln!(
                out,
                "candidate {k} (seed {seed}, gate {:.1} mm): survived {}/{} episodes, cart {:.1} mm RMS on the fitted rig scenario (the LQR: {:.1} mm)",
                1e3 * gate,
                r.survived,
                r.episodes,
                1e3 * r.rms_x_m,
                1e3 * lqr_rms
            )?;
            // The first that survives every episode within the margin is the one kept; else,
            // in order, one that survived every episode, then one that survived 99 %, closest.
            if r.survival_rate >= 1.0 && r.rms_x_m <= SELECT_MARGIN * lqr_rms {
                best = Some(((0, r.rms_x_m), name));
                break;
            }
            let score = match r.survival_rate {
                s if s >= 1.0 => (1, r.rms_x_m),
                s if s >= FIT_SURVIVAL => (2, r.rms_x_m),
                _ => (3, f64::INFINITY),
            };
            if best.as_ref().is_none_or(|(s, _)| score < *s) {
                best = Some((score, name));
            }
        }
        let Some((_, chosen)) = best else {
            return Err(runtime(format!("no candidate of {} passed its gate", CANDIDATES.len())));
        };
        std::fs::rename(dir.join(&chosen), &train_dir).flag("--out")?;
        for k in 0..CANDIDATES.len() {
            let _ = sip_train::output::remove_run(&dir.join(format!(".candidate-{k}")));
        }
    }
    if interrupted() {
        return Err(Failure::Interrupted);
    }
    // 4. The evaluation on the fitted plant, beside the LQR designed on it.
    let policy = sip_policy::file::Network::load(train_dir.join("policy.json")).flag("--out")?;
    let base = sip_dynamics::EnvConfig { params: plant.params, ..Default::default() };
    let settings = ScenarioSettings { episodes: args.episodes, seed: 1, ..Default::default() };
    let lqr = Classical::Lqr.build(&plant.params, base.dt, &sip_control::LqrWeights::QUANSER)?;
    let mut rows = Vec::new();
    for (label, mut ctrl) in [("policy", policy_controller(&policy)?), ("LQR on the fit", lqr)] {
        let mut reports = Vec::new();
        for s in BRINGUP_SCENARIOS {
            let r = run_scenario(&mut *ctrl, &base, s, &settings, None, &interrupted)?;
            if !r.complete {
                return Err(Failure::Interrupted);
            }
            reports.push(r);
        }
        rows.push((label.to_string(), reports));
    }
    let (policy_reports, lqr_reports) = (&rows[0].1, &rows[1].1);
    let worst = policy_reports.iter().map(|r| r.survival_rate).fold(1.0, f64::min);
    let rms_policy = policy_reports.iter().find(|r| r.scenario == "rig").map_or(f64::NAN, |r| r.rms_x_m);
    let rms_lqr = lqr_reports.iter().find(|r| r.scenario == "rig").map_or(f64::NAN, |r| r.rms_x_m);
    let fit_for_rig = worst >= FIT_SURVIVAL && rms_policy <= rms_lqr;
    let doc = json!({"controllers": rows.iter().map(|(l, r)| json!({"controller": l, "scenarios": r})).collect::<Vec<_>>(),
        "fit": fit_for_rig, "worst_survival": worst, "rig_rms_x_m": {"policy": rms_policy, "lqr": rms_lqr}});
    sip_train::output::write(dir.join("eval.json"), (serde_json::to_string_pretty(&doc)? + "\n").as_bytes())?;
    // 5. The report.
    let table = sip_train::evaluate::verdict::comparison(&rows, &BRINGUP_SCENARIOS);
    let fitline = plant.fit.as_ref().map_or(String::new(), |f| {
        let est: Vec<String> =
            f.estimates.iter().map(|(n, e)| format!("| `{n}` | {:.6} | {:.2e} |", e.value, e.std_error)).collect();
        format!(
            "| quantity | estimate | standard error |\n|---|---:|---:|\n{}\n\nNot determined: {}.\n",
            est.join("\n"),
            if f.undetermined.is_empty() { "nothing".to_string() } else { f.undetermined.join(", ") }
        )
    });
    let why = if fit_for_rig {
        format!(
            "**Fit for this rig**: the policy survived at least {:.0} % of the held-out episodes of every scenario \
             (worst {:.1} %) on the fitted plant, and keeps the cart within {:.1} mm RMS under the rig's imperfections, \
             no more than the LQR designed on the same fit ({:.1} mm).",
            100.0 * FIT_SURVIVAL,
            100.0 * worst,
            1e3 * rms_policy,
            1e3 * rms_lqr
        )
    } else {
        format!(
            "**Not fit for this rig**: worst held-out survival {:.1} % (needs {:.0} %), cart {:.1} mm RMS under the rig's \
             imperfections against the fitted LQR's {:.1} mm.",
            100.0 * worst,
            100.0 * FIT_SURVIVAL,
            1e3 * rms_policy,
            1e3 * rms_lqr
        )
    };
    let report = format!(
        "# Bring-up of {}\n\n{why}\n\n## The fitted plant (`plant.toml`)\n\n{fitline}\n![measured against simulated](identify.svg)\n\n\
         ## Training (`train/`)\n\n![learning curve](train/learning_curve.svg)\n\n![rollout](train/rollout.svg)\n\n\
         ## Evaluation on the fitted plant (`eval.json`, {} episodes per scenario)\n\n{table}\n",
        args.port, args.episodes
    );
    sip_train::output::write(dir.join("report.md"), report.as_bytes())?;
    writeln!(out, "bring-up 5/5: {}", if fit_for_rig { "fit for this rig" } else { "not fit for this rig" })?;
    writeln!(out, "{why}")?;
    writeln!(out, "wrote {}", dir.display())?;
    if fit_for_rig { Ok(()) } else { Err(runtime("the policy is not fit for this rig (see report.md)")) }
}
