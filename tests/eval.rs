//! `sip lqr` and `sip eval`.

use crate::cli::{sip, text};

fn golden() -> serde_json::Value {
    serde_json::from_str(include_str!("../crates/sip-control/tests/golden/lqr.json")).unwrap()
}

#[test]
fn lqr_prints_one_json_line_matching_scipy() {
    let g = golden();
    for (flags, key) in [(vec![], "k_continuous"), (vec!["--discrete"], "k_discrete")] {
        let mut args = vec!["lqr"];
        args.extend(flags);
        let out = sip(&args, "");
        assert!(out.status.success(), "{}", text(&out.stderr));
        let s = text(&out.stdout);
        assert_eq!(s.lines().count(), 1);
        let v: serde_json::Value = serde_json::from_str(&s).unwrap();
        let k: Vec<f64> = v["K"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
        let gk = &g["cases"][0][key];
        for i in 0..4 {
            let want = gk[i].as_f64().unwrap();
            assert!((k[i] - want).abs() < 1e-8 * (1.0 + want.abs()), "{key}[{i}]: {} vs {want}", k[i]);
        }
        let eig = v["closed_loop_eigenvalues"].as_array().unwrap();
        assert_eq!(eig.len(), 4);
        for e in eig {
            let (re, im) = (e[0].as_f64().unwrap(), e[1].as_f64().unwrap());
            if key == "k_continuous" {
                assert!(re < 0.0);
            } else {
                assert!(re.hypot(im) < 1.0);
            }
        }
    }
    let out = sip(&["lqr", "--q", "35,350,0.1,0.1", "--r", "0.02"], "");
    let v: serde_json::Value = serde_json::from_str(&text(&out.stdout)).unwrap();
    let want = g["cases"][1]["k_continuous"][1].as_f64().unwrap();
    assert!((v["K"][1].as_f64().unwrap() - want).abs() < 1e-6);
}

#[test]
fn lqr_rejects_singular_and_non_stabilising_weights() {
    for (args, needle) in [
        (vec!["lqr", "--r", "0"], "--r"),
        (vec!["lqr", "--q", "0,4,0,0"], "Q1 = 0"),
        (vec!["lqr", "--q", "0,0,0,0"], "no stabilising solution"),
        (vec!["lqr", "--q", "1,-1,0,0"], "--q"),
        (vec!["lqr", "--q", "1,2,3"], "--q"),
        (vec!["lqr", "--q", "1,nan,0,0"], "--q"),
    ] {
        let out = sip(&args, "");
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(text(&out.stderr).contains(needle), "{args:?}: {}", text(&out.stderr));
        assert!(out.stdout.is_empty());
    }
}

#[test]
fn eval_runs_scenarios_and_writes_json() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("eval.json");
    let plots = dir.path().join("plots");
    let out = sip(
        &[
            "eval",
            "--controller",
            "lqr",
            "--scenario",
            "nominal",
            "--scenario",
            "tap",
            "--episodes",
            "3",
            "--json",
            json.to_str().unwrap(),
            "--plot",
            plots.to_str().unwrap(),
        ],
        "",
    );
    assert!(out.status.success(), "{}", text(&out.stderr));
    let s = text(&out.stdout);
    assert!(s.contains("| nominal | 3 | 100 % |"), "{s}");
    assert!(s.contains("| tap | 3 | 100 % |"), "{s}");
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let sc = v["scenarios"].as_array().unwrap();
    assert_eq!(sc.len(), 2);
    assert_eq!(sc[0]["scenario"], "nominal");
    assert_eq!(sc[0]["survived"], 3);
    assert!(sc[1]["settle_s"].as_f64().unwrap() > 0.0);
    assert!(std::fs::read_to_string(plots.join("tap.svg")).unwrap().starts_with("<svg"));
}

#[test]
fn eval_of_a_policy_file_and_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let w = dir.path().join("p.json");
    assert!(sip(&["policy", "--weights", w.to_str().unwrap(), "--init", "3"], "").status.success());
    // An untrained policy runs (and fails the pendulum): the command itself succeeds.
    let out = sip(&["eval", "--weights", w.to_str().unwrap(), "--scenario", "nominal", "--episodes", "2"], "");
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(text(&out.stdout).contains("| nominal | 2 |"));
    std::fs::write(dir.path().join("bad.json"), "{\"w1\": 3}").unwrap();
    let bad = dir.path().join("bad.json");
    for (args, needle) in [
        (vec!["eval", "--controller", "mpc"], "invalid value 'mpc'"),
        (vec!["eval", "--controller", "lqr", "--scenario", "windy"], "invalid value 'windy'"),
        (vec!["eval", "--controller", "lqr", "--episodes", "0"], "episodes"),
        (vec!["eval", "--weights", "/nonexistent/p.json"], "--weights"),
        (vec!["eval", "--weights", bad.to_str().unwrap()], "--weights"),
        (vec!["eval"], "give --weights FILE or --controller NAME"),
        (vec!["eval", "--controller", "lqr", "--q", "1,2"], "--q"),
        (vec!["eval", "--controller", "lqr", "--r", "0"], "--r"),
    ] {
        let out = sip(&args, "");
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(text(&out.stderr).contains(needle), "{args:?}: {}", text(&out.stderr));
    }
}

/// Issue 16: `sip eval --task swingup` with the energy controller, and the refusals.
#[test]
fn swing_up_evaluation_reports_success_time_to_upright_and_cart_excursion() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("swing.json");
    let r = sip(
        &["eval", "--task", "swingup", "--controller", "swingup", "--episodes", "10", "--json", json.to_str().unwrap()],
        "",
    );
    assert!(r.status.success(), "{}", text(&r.stderr));
    let out = text(&r.stdout);
    assert!(out.contains("time to upright"), "{out}");
    let doc: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(doc["task"], "swingup");
    let names: Vec<&str> =
        doc["scenarios"].as_array().unwrap().iter().map(|s| s["scenario"].as_str().unwrap()).collect();
    assert_eq!(names, ["nominal", "noise", "delay", "plants", "play"]);
    let nominal = &doc["scenarios"][0]["swingup"];
    assert_eq!(nominal["success_rate"], 1.0, "{nominal}");
    assert!(nominal["max_abs_x_m"].as_f64().unwrap() <= 0.35, "{nominal}");
    assert!(nominal["median_time_to_upright_s"].as_f64().unwrap() < 5.0, "{nominal}");
    // The balance LQR alone cannot swing up: success 0, reported as such.
    let r = sip(&["eval", "--task", "swingup", "--controller", "lqr", "--scenario", "nominal", "--episodes", "3"], "");
    assert!(r.status.success());
    assert!(text(&r.stdout).contains("| nominal | 3 | 0 % |"), "{}", text(&r.stdout));
    for (args, needle) in [
        (vec!["eval", "--task", "swingup", "--weights", "tests/fixtures/policy_h16.json"], "balance policy"),
        (
            vec!["eval", "--task", "swingup", "--controller", "swingup", "--scenario", "tap"],
            "tap is not a scenario of the single pendulum's swing-up",
        ),
        (vec!["eval", "--task", "cartwheel", "--controller", "lqr"], "invalid value 'cartwheel'"),
    ] {
        let r = sip(&args, "");
        assert_eq!(r.status.code(), Some(2), "{args:?}");
        assert!(text(&r.stderr).contains(needle), "{args:?}: {}", text(&r.stderr));
        assert!(r.stdout.is_empty());
    }
}

/// Several controllers in one call: one report each, a comparison table, one figure per
/// scenario with a row per controller, `{"controllers": [...]}` in the JSON; custom LQR weights
/// change the LQR and name themselves.
#[test]
fn eval_compares_several_controllers_in_one_call() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("eval.json");
    let plots = dir.path().join("plots");
    let out = sip(
        &[
            "eval",
            "--controller",
            "lqr",
            "--controller",
            "pid",
            "--controller",
            "sdre",
            "--q",
            "10,40,0,0",
            "--r",
            "0.001",
            "--scenario",
            "nominal",
            "--scenario",
            "tap",
            "--episodes",
            "4",
            "--json",
            json.to_str().unwrap(),
            "--plot",
            plots.to_str().unwrap(),
        ],
        "",
    );
    assert!(out.status.success(), "{}", text(&out.stderr));
    let stdout = text(&out.stdout);
    assert_eq!(stdout.matches("controller: ").count(), 3, "{stdout}");
    assert!(
        stdout.contains("| controller | nominal: success / RMS x (mm) / RMS V / saturated | tap: success"),
        "{stdout}"
    );
    let doc: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let c = doc["controllers"].as_array().unwrap();
    assert_eq!(c.len(), 3);
    assert_eq!(c[0]["controller"], "lqr (Q [10.0, 40.0, 0.0, 0.0], R 0.001)");
    // The custom weights (for every LQR-based controller of the call) move the LQR.
    let default_lqr =
        sip(&["eval", "--controller", "lqr", "--scenario", "nominal", "--episodes", "4", "--json", "-"], "");
    let t = text(&default_lqr.stdout);
    let d: serde_json::Value = serde_json::from_str(&t[t.find('{').unwrap()..]).unwrap();
    let rms = |v: &serde_json::Value| v["scenarios"][0]["rms_x_m"].as_f64().unwrap();
    assert_ne!(rms(&c[0]), rms(&d));
    let svg = std::fs::read_to_string(plots.join("tap.svg")).unwrap();
    assert!(svg.contains("pid") && svg.matches("angle from upright (deg)").count() == 3, "a row per controller");
    // One controller keeps the single report shape.
    let out = sip(&["eval", "--controller", "lqr", "--scenario", "nominal", "--episodes", "2", "--json", "-"], "");
    let text_out = text(&out.stdout);
    let doc: serde_json::Value = serde_json::from_str(&text_out[text_out.find('{').unwrap()..]).unwrap();
    assert_eq!(doc["controller"], "lqr");
}

/// The `region` scenario maps the recovered region over a grid of initial angles and rates:
/// in the JSON, and as `region_map.svg` (a panel per controller) with `--plot`.
#[test]
fn the_recovered_region_is_mapped_over_its_grid() {
    let dir = tempfile::tempdir().unwrap();
    let plots = dir.path().join("plots");
    let json = dir.path().join("r.json");
    let out = sip(
        &[
            "eval",
            "--controller",
            "lqr",
            "--scenario",
            "region",
            "--plot",
            plots.to_str().unwrap(),
            "--json",
            json.to_str().unwrap(),
        ],
        "",
    );
    assert!(out.status.success(), "{}", text(&out.stderr));
    let doc: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let map = &doc["scenarios"][0]["region"]["map"];
    let (a, r) = (map["alpha0_deg"].as_array().unwrap(), map["alpha_dot0_rad_s"].as_array().unwrap());
    let rec = map["recovered"].as_array().unwrap();
    assert_eq!((a.len(), r.len()), (23, 21));
    assert!(rec.iter().all(|row| row.as_array().unwrap().len() == a.len()) && rec.len() == r.len());
    // Upright at rest is recovered, the corners (11 deg leaning with 2.5 rad/s more) are not.
    assert_eq!(rec[10][11], true);
    assert_eq!(rec[20][22], false);
    assert!(std::fs::read_to_string(plots.join("region_map.svg")).unwrap().contains("recovered region: lqr"));
}

/// Issue 16: the learned swing-up policy (the fixture is `train --task swingup --seed 0`'s
/// policy.json): `sip eval --task swingup` swings up held-out starts with it, and a policy
/// trained for one task is refused for the other.
#[test]
fn the_learned_swing_up_policy_swings_up_in_eval_and_is_refused_for_balance() {
    let fixture = "tests/fixtures/policy_swingup.json";
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("swing.json");
    let r = sip(
        &["eval", "--task", "swingup", "--weights", fixture, "--episodes", "20", "--json", json.to_str().unwrap()],
        "",
    );
    assert!(r.status.success(), "{}", text(&r.stderr));
    let doc: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    // Every scenario (nominal, noise, delay, plants +-10 %, play): at least 95 % of 20 held-out starts.
    for s in doc["scenarios"].as_array().unwrap() {
        let u = &s["swingup"];
        assert!(u["success_rate"].as_f64().unwrap() >= 0.95, "{}: {u}", s["scenario"]);
        assert!(u["max_abs_x_m"].as_f64().unwrap() < 0.35, "{}: {u}", s["scenario"]);
    }
    for (args, needle) in [
        (vec!["eval", "--weights", fixture], "trained for the swing-up"),
        (vec!["rig", "--standalone-weights", fixture, "--pty", "--duration", "1"], "trained for the swing-up"),
    ] {
        let r = sip(&args, "");
        assert_eq!(r.status.code(), Some(2), "{args:?}");
        assert!(text(&r.stderr).contains(needle), "{args:?}: {}", text(&r.stderr));
    }
}

/// Issue 29: the learned double swing-up (the fixture is `sip train --double --task swingup
/// --seed 1`'s policy.json, `--preset double-swingup`, its gate not passed at the cap):
/// `sip eval --double --task swingup` swings both links up from held-out near-hanging starts
/// under the rig's measurement and delay, and upright means upright.
#[test]
fn the_learned_double_swing_up_swings_both_links_up_under_the_rigs_measurement_and_delay() {
    let fixture = "tests/fixtures/policy_dip_swingup_learned.json";
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("swing.json");
    let mut args = vec!["eval", "--double", "--task", "swingup", "--weights", fixture, "--episodes", "20"];
    for s in ["nominal", "noise", "delay", "sensing"] {
        args.extend(["--scenario", s]);
    }
    args.extend(["--json", json.to_str().unwrap()]);
    let r = sip(&args, "");
    assert!(r.status.success(), "{}", text(&r.stderr));
    let doc: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let scenarios = doc["scenarios"].as_array().unwrap();
    assert_eq!(scenarios.len(), 4);
    // Its training ended at the cap without passing its gate, and its label says so, as a
    // single-pendulum policy's does.
    let label = format!("policy {fixture} (its training did not pass its gate)");
    assert_eq!(doc["controller"].as_str(), Some(label.as_str()));
    // The report says what ran, as the single pendulum's does: the task and the settings.
    assert_eq!((doc["task"].as_str(), doc["settings"]["episodes"].as_u64()), (Some("swingup"), Some(20)));
    assert!(text(&r.stdout).contains(&format!("controller: {label}")), "{}", text(&r.stdout));
    // Measured 18-20 of 20 in each (docs/double.md): at least 17.
    for s in scenarios {
        let u = &s["swingup"];
        assert!(u["succeeded"].as_u64().unwrap() >= 17, "{}: {u}", s["scenario"]);
        let t = u["median_time_to_upright_s"].as_f64().unwrap();
        assert!((2.0..12.0).contains(&t), "{}: {u}", s["scenario"]);
        assert!(u["max_abs_x_m"].as_f64().unwrap() <= 0.4, "{}: {u}", s["scenario"]);
    }
}

#[test]
fn eval_double_runs_the_double_pendulums_lqr_and_refuses_what_it_cannot_run() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("double.json");
    let out = sip(
        &[
            "eval",
            "--double",
            "--controller",
            "lqr",
            "--scenario",
            "nominal",
            "--scenario",
            "rig",
            "--episodes",
            "3",
            "--json",
            json.to_str().unwrap(),
        ],
        "",
    );
    assert!(out.status.success(), "{}", text(&out.stderr));
    let table = text(&out.stdout);
    assert!(table.contains("double pendulum") && table.contains("rig"), "{table}");
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(v["plant"], "double");
    assert_eq!(v["gain"].as_array().unwrap().len(), 6);
    let scenarios = v["scenarios"].as_array().unwrap();
    assert_eq!(scenarios.len(), 2);
    for s in scenarios {
        assert_eq!(s["survived"], 3, "{s}");
    }
    assert_eq!(v["complete"], true);

    // The region's map: both links' initial angles.
    let plots = dir.path().join("plots");
    let args = ["eval", "--double", "--controller", "lqr", "--scenario", "region", "--plot", plots.to_str().unwrap()];
    let out = sip(&args, "");
    assert!(out.status.success(), "{}", text(&out.stderr));
    let svg = std::fs::read_to_string(plots.join("region_map.svg")).unwrap();
    assert!(svg.contains("initial alpha1 (deg)") && svg.contains("initial alpha2 (deg)") && svg.contains("lqr"));

    for (args, needle) in [
        (vec!["--weights", "tests/fixtures/policy_h16.json"], "single-pendulum policy (its 4 inputs"),
        (vec!["--controller", "pid"], "single-pendulum design"),
        (
            vec!["--controller", "lqr", "--plant", "tests/fixtures/policy_h16.json"],
            "--plant: invalid setting `tests/fixtures/policy_h16.json",
        ),
        (
            vec!["--controller", "lqr", "--scenario", "family"],
            "family is not a scenario of the double pendulum's balance",
        ),
        (vec!["--controller", "lqr", "--q", "1,2,3,4"], "expected 6"),
        (vec!["--controller", "lqr", "--task", "swingup"], "a balance design"),
        (vec!["--weights", "tests/fixtures/policy_dip.json", "--task", "swingup"], "cannot swing up"),
        (vec!["--weights", "tests/fixtures/policy_dip_swingup.json"], "run it with --task swingup"),
        (
            vec!["--weights", "tests/fixtures/policy_dip_swingup.json", "--task", "swingup", "--scenario", "region"],
            "not a scenario of the double pendulum's swing-up",
        ),
        (vec![], "give --controller lqr"),
    ] {
        let mut full = vec!["eval", "--double"];
        full.extend(&args);
        let out = sip(&full, "");
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(text(&out.stderr).contains(needle), "{args:?}: {}", text(&out.stderr));
        assert!(out.stdout.is_empty());
    }
}

#[test]
fn train_double_learns_the_double_pendulums_balance_and_sip_eval_double_takes_its_policy() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let args = ["train", "--double", "--seed", "3", "--eval-episodes", "3", "--quiet", "--out", run.to_str().unwrap()];
    let out = sip(&args, "");
    assert!(out.status.success(), "{}", text(&out.stderr));
    let said = text(&out.stdout);
    assert!(said.contains("passed the gate") && said.contains("double pendulum, held-out"), "{said}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
    assert_eq!((summary["success"].as_bool(), summary["algo"].as_str()), (Some(true), Some("ars")));
    assert_eq!(summary["evaluation"]["nominal"]["survived"], 3, "{summary}");
    let config = std::fs::read_to_string(run.join("config.toml")).unwrap();
    assert!(config.contains("pendulum = \"double\""), "{config}");
    let policy = run.join("policy.json");
    let w: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&policy).unwrap()).unwrap();
    assert_eq!((w["inputs"].as_str(), w["task"].as_str()), (Some("dip_state"), Some("balance")));

    // `sip eval --double` runs it; the single pendulum's commands refuse it by name.
    let p = policy.to_str().unwrap();
    let out = sip(&["eval", "--double", "--weights", p, "--scenario", "noise", "--episodes", "2"], "");
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(text(&out.stdout).contains("noise"), "{}", text(&out.stdout));
    let out = sip(&["eval", "--weights", p, "--episodes", "1"], "");
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out.stderr).contains("dip_state"), "{}", text(&out.stderr));

    // What the double pendulum does not train, refused before any work.
    for (extra, needle) in [
        (vec!["--curriculum-trials", "10"], "curriculum"),
        (vec!["--task", "swingup", "--algo", "ars"], "trained by ppo"),
    ] {
        let mut full = vec!["train", "--double", "--quiet", "--out", "unused-double-run"];
        full.extend(&extra);
        let out = sip(&full, "");
        assert_eq!(out.status.code(), Some(2), "{extra:?}");
        assert!(text(&out.stderr).contains(needle), "{extra:?}: {}", text(&out.stderr));
        assert!(!std::path::Path::new("unused-double-run").exists());
    }
}

/// The double swing-up runs through the same loop, gate and evaluation: a short run (its
/// episode cap far below what the swing-up needs) writes a policy of the sin/cos layout and
/// task `swingup`, its evaluation reports each swing-up scenario's upright episodes, and the
/// commands take it on `--task swingup` only.
#[test]
fn train_double_swingup_runs_the_loop_and_its_policy_goes_to_eval_double_swingup_only() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let args = [
        "train",
        "--double",
        "--task",
        "swingup",
        "--seed",
        "1",
        "--max-trials",
        "64",
        "--eval-episodes",
        "2",
        "--quiet",
        "--out",
        run.to_str().unwrap(),
    ];
    let out = sip(&args, "");
    // The cap is reached without success: exit status 1, the run kept.
    assert_eq!(out.status.code(), Some(1), "{}", text(&out.stderr));
    let said = text(&out.stdout);
    assert!(said.contains("double swing-up, held-out episodes upright for the last 3 s"), "{said}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
    assert_eq!((summary["algo"].as_str(), summary["task"].as_str()), (Some("ppo"), Some("swingup")));
    assert_eq!(summary["success"], false);
    let rig = &summary["evaluation"]["rig"];
    assert_eq!((rig["episodes"].as_u64(), rig["seconds"].as_f64()), (Some(2), Some(15.0)), "{summary}");
    assert!(rig["swingup"]["succeeded"].as_u64().unwrap() <= 2 && summary["evaluation"]["region"].is_null());
    let policy = run.join("policy.json");
    let w: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&policy).unwrap()).unwrap();
    assert_eq!((w["inputs"].as_str(), w["task"].as_str()), (Some("dip_sin_cos"), Some("swingup")));
    assert_eq!(w["layers"][0]["W"][0].as_array().unwrap().len(), 8);
    let p = policy.to_str().unwrap();
    let out =
        sip(&["eval", "--double", "--task", "swingup", "--weights", p, "--scenario", "delay", "--episodes", "2"], "");
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(text(&out.stdout).contains("upright"), "{}", text(&out.stdout));
    for (args, needle) in [
        (vec!["eval", "--double", "--weights", p], "trained for the double pendulum's swing-up"),
        (vec!["eval", "--task", "swingup", "--weights", p], "double-pendulum policy"),
        (
            vec!["eval", "--task", "swingup", "--controller", "swingup", "--scenario", "sensing"],
            "sensing is not a scenario of the single pendulum's swing-up (those are nominal, noise, delay, plants, play)",
        ),
    ] {
        let out = sip(&args, "");
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(text(&out.stderr).contains(needle), "{args:?}: {}", text(&out.stderr));
    }
}

/// A lab's double pendulum in a plant file (`[upper]`: its joint and upper link) reaches the
/// training's plant (the same policy as `--param`), `sip eval --double`'s scenarios and the LQR's
/// design; a single-pendulum command refuses it by name.
#[test]
fn a_double_pendulums_plant_file_sets_the_upper_link_for_train_and_eval() {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, upper: &str| {
        let path = dir.path().join(name);
        std::fs::write(&path, format!("format = \"sip-plant\"\nversion = 1\n\n[upper]\n{upper}")).unwrap();
        path.to_str().unwrap().to_string()
    };
    // The LQR designed on the file's short, light upper link balances it; designed on the
    // default upper link (a single pendulum's file: `--design-plant`), it falls at once.
    let short = write("short.toml", "m2 = 0.05\nl2 = 0.07\n");
    let single = dir.path().join("single.toml");
    std::fs::write(&single, "format = \"sip-plant\"\nversion = 1\n").unwrap();
    let json = dir.path().join("eval.json");
    let survived = |extra: &[&str]| {
        let mut args = vec!["eval", "--double", "--controller", "lqr", "--plant", &short, "--scenario", "nominal"];
        args.extend(["--episodes", "20", "--json", json.to_str().unwrap()]);
        args.extend(extra);
        let out = sip(&args, "");
        assert!(out.status.success(), "{}", text(&out.stderr));
        let doc: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        doc["scenarios"][0]["survived"].as_u64().unwrap()
    };
    assert_eq!(survived(&[]), 20);
    assert_eq!(survived(&["--design-plant", single.to_str().unwrap()]), 0);

    // Training: the file's upper link is the nominal plant, as the same `--param`s make it.
    let mild = write("mild.toml", "m2 = 0.15\nl2 = 0.2\n");
    let mut policies = Vec::new();
    for (name, extra) in
        [("file", vec!["--plant", mild.as_str()]), ("param", vec!["--param", "m2=0.15", "--param", "l2=0.2"])]
    {
        let run = dir.path().join(name);
        let mut args = vec!["train", "--double", "--seed", "3", "--eval-episodes", "3", "--quiet"];
        args.extend(["--out", run.to_str().unwrap()]);
        args.extend(&extra);
        let out = sip(&args, "");
        assert!(out.status.success(), "{}", text(&out.stderr));
        let config = std::fs::read_to_string(run.join("config.toml")).unwrap();
        assert!(config.contains("[upper]") && config.contains("m2 = 0.15") && config.contains("l2 = 0.2"), "{config}");
        policies.push(std::fs::read(run.join("policy.json")).unwrap());
    }
    assert!(policies[0] == policies[1], "the plant file and --param train the same policy");

    for (args, needle) in [
        (
            vec!["train", "--plant", mild.as_str()],
            "describes a double pendulum (it has an [upper] table): train it with --double",
        ),
        (vec!["train", "--param", "m2=0.1"], "belongs to the double pendulum"),
        (vec!["eval", "--controller", "lqr", "--plant", mild.as_str()], "describes a double pendulum"),
        (vec!["train", "--double", "--param", "l2=-1"], "upper.l2"),
    ] {
        let mut full = args.clone();
        full.extend(["--quiet", "--out", "unused-upper-run"]);
        if args[0] == "eval" {
            full.truncate(args.len());
        }
        let out = sip(&full, "");
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(text(&out.stderr).contains(needle), "{args:?}: {}", text(&out.stderr));
        assert!(!std::path::Path::new("unused-upper-run").exists());
    }
}

#[test]
fn lqr_double_designs_the_double_pendulums_gain() {
    use sip_control::{LqrDesign, LqrWeights, lqr};
    let out = sip(&["lqr", "--double", "--discrete"], "");
    assert!(out.status.success(), "{}", text(&out.stderr));
    let v: serde_json::Value = serde_json::from_str(&text(&out.stdout)).unwrap();
    assert_eq!(v["plant"], "double");
    let w = LqrWeights::DIP;
    let want = lqr::design_dip(
        &sip_dynamics::dip::DipParams::default(),
        w.q,
        w.r,
        LqrDesign::Discrete { dt: sip_dynamics::SamplePeriod::PAPER },
    )
    .unwrap();
    let k: Vec<f64> = v["K"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    assert_eq!(k, want.k.to_vec());
    assert_eq!(v["closed_loop_eigenvalues"].as_array().unwrap().len(), 6);
    for (args, needle) in [
        (vec!["lqr", "--double", "--q", "1,2,3,4"], "expected 6"),
        (vec!["lqr", "--q", "1,2,3,4,5,6"], "expected 4"),
        (vec!["lqr", "--double", "--q", "0,0,0,0,0,0"], "no stabilising solution"),
        (vec!["lqr", "--double", "--r", "0"], "--r"),
    ] {
        let out = sip(&args, "");
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(text(&out.stderr).contains(needle), "{args:?}: {}", text(&out.stderr));
    }
}

#[test]
fn a_double_pendulum_policy_file_runs_through_eval_double_as_the_lqr_it_encodes() {
    // The discrete LQR as a 6-2-2 ReLU network, `mean = relu(-K s) - relu(K s) = -K s`: the
    // policy path (weight file, f32 inference, the controller over six states) must give the
    // LQR's figures; a single-pendulum run refuses the file by name.
    use sip_control::{Lqr, LqrDesign, LqrWeights};
    use sip_policy::file::{Dense, Network};
    use sip_policy::net::{Activation, GaussianHead, InputLayout};
    let lqr = Lqr::dip(
        &sip_dynamics::dip::DipParams::default(),
        &LqrWeights::DIP,
        LqrDesign::Discrete { dt: sip_dynamics::SamplePeriod::PAPER },
    )
    .unwrap();
    let k = lqr.gain().to_vec();
    let net = Network {
        inputs: InputLayout::DipState,
        layers: vec![
            Dense { w: vec![k.iter().map(|v| -v).collect(), k.clone()], b: vec![0.0; 2], activation: Activation::Relu },
            Dense { w: vec![vec![1.0, -1.0], vec![0.0, 0.0]], b: vec![0.0, 0.0], activation: Activation::Identity },
        ],
        obs_scale: vec![1.0; 6],
        head: GaussianHead::PAPER,
        task: Some("balance".into()),
        sample_period_s: Some(0.02),
        metadata: Default::default(),
    };
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("lqr_policy.json");
    std::fs::write(&path, net.to_json()).unwrap();
    let json = dir.path().join("both.json");
    let p = path.to_str().unwrap();
    let mut args = vec!["eval", "--double", "--controller", "lqr", "--weights", p, "--episodes", "5"];
    args.extend(["--scenario", "nominal", "--scenario", "noise", "--scenario", "delay"]);
    args.extend(["--json", json.to_str().unwrap()]);
    let out = sip(&args, "");
    assert!(out.status.success(), "{}", text(&out.stderr));
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let c = v["controllers"].as_array().unwrap();
    assert_eq!(c.len(), 2);
    for (a, b) in c[0]["scenarios"].as_array().unwrap().iter().zip(c[1]["scenarios"].as_array().unwrap()) {
        assert_eq!(a["survived"], 5, "{a}");
        assert_eq!(a["survived"], b["survived"], "{a} / {b}");
        // f32 inference against the f64 gain: the same trajectories to the float's precision,
        // except where the encoders' counts turn a rounding into a count (noise: 2 %).
        let (va, vb) = (a["rms_volts"].as_f64().unwrap(), b["rms_volts"].as_f64().unwrap());
        let tol = if a["scenario"] == "noise" { 0.02 } else { 1e-3 };
        assert!((va - vb).abs() <= tol * va, "{}: {va} against {vb}", a["scenario"]);
    }
    let out = sip(&["eval", "--weights", p, "--scenario", "nominal"], "");
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out.stderr).contains("a double-pendulum policy (inputs \"dip_state\""), "{}", text(&out.stderr));
}
