use std::io::Write;
use std::process::{Command, Output, Stdio};

pub fn sip(args: &[&str], stdin: &str) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_sip"))
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child.stdin.take().unwrap().write_all(stdin.as_bytes()).unwrap();
    child.wait_with_output().unwrap()
}

pub fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

#[test]
fn cli_definition_is_consistent() {
    use clap::CommandFactory;
    sip::cli::Cli::command().debug_assert();
}

#[test]
fn simulate_prints_the_documented_csv() {
    let out = sip(&["simulate", "--initial", "0,0.05,0,0", "--voltages", "-"], "1.5\n\n# comment\n-20\n0\n");
    assert!(out.status.success(), "{}", text(&out.stderr));
    let s = text(&out.stdout);
    let lines: Vec<&str> = s.lines().collect();
    assert_eq!(lines[0], "step,t,x,alpha,x_dot,alpha_dot,voltage");
    assert_eq!(lines.len(), 5);
    assert_eq!(lines[1], "0,0.0,0.0,0.05,0.0,0.0,0.0");
    assert!(lines[2].starts_with("1,0.02,") && lines[2].ends_with(",1.5"), "{}", lines[2]);
    assert!(lines[3].ends_with(",-10.0"), "clipped: {}", lines[3]);
    // The same numbers as the library rollout, bit for bit.
    let traj = sip_dynamics::rollout::trajectory(
        sip_dynamics::State::new(0.0, 0.05, 0.0, 0.0),
        &[1.5, -20.0, 0.0],
        sip_dynamics::Integrator::SemiImplicitEuler,
        sip_dynamics::SamplePeriod::PAPER,
        true,
    )
    .unwrap();
    for (k, st) in traj.iter().enumerate() {
        let f: Vec<f64> = lines[k + 1].split(',').skip(2).take(4).map(|v| v.parse().unwrap()).collect();
        assert_eq!(f, st.to_array().to_vec(), "row {k}");
    }
}

#[test]
fn simulate_stops_at_the_terminating_step_unless_told_not_to() {
    let out = sip(&["simulate", "--initial", "0,0.1,0,0", "--steps", "200"], "");
    let rows = text(&out.stdout).lines().count() - 1;
    assert!(rows < 100, "should fall within 2 s: {rows} rows");
    let last: Vec<f64> = text(&out.stdout).lines().last().unwrap().split(',').map(|v| v.parse().unwrap()).collect();
    assert!(last[3].abs() > 12f64.to_radians());
    let out =
        sip(&["simulate", "--initial", "0,0.1,0,0", "--steps", "200", "--no-termination", "--integrator", "rk4"], "");
    assert_eq!(text(&out.stdout).lines().count(), 202);
}

#[test]
fn simulate_bad_input_names_the_line_and_prints_nothing() {
    for (input, line) in [("1\n2\nabc\n", "line 3"), ("0.5\nNaN\n", "line 2"), ("inf\n", "line 1")] {
        let out = sip(&["simulate", "--initial", "0,0,0,0", "--voltages", "-"], input);
        assert_eq!(out.status.code(), Some(2));
        assert!(out.stdout.is_empty(), "printed {:?}", text(&out.stdout));
        assert!(text(&out.stderr).contains(line), "{}", text(&out.stderr));
    }
    let out = sip(&["simulate", "--initial", "0,0,0", "--steps", "3"], "");
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out.stderr).contains("--initial"));
    let out = sip(&["simulate", "--initial", "0,0,0,0", "--steps", "3", "--dt", "-1"], "");
    assert_eq!(out.status.code(), Some(2));
    let out = sip(&["simulate", "--initial", "0,0,0,0", "--voltages", "/nonexistent/v.txt"], "");
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn policy_init_then_query() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("p.json");
    let p = path.to_str().unwrap();
    let out = sip(&["policy", "--weights", p, "--init", "7", "--hidden", "32"], "");
    assert!(out.status.success(), "{}", text(&out.stderr));
    let out = sip(&["policy", "--weights", p, "--obs", "0,0.05,0,-0.1"], "");
    assert!(out.status.success(), "{}", text(&out.stderr));
    let v: serde_json::Value = serde_json::from_str(text(&out.stdout).trim()).unwrap();
    let w = sip_policy::file::Network::load(&path).unwrap().to_f32();
    let (m, s) = w.as_ref().distribution(&[0.0, 0.05, 0.0, -0.1]);
    assert_eq!(v["mean"].as_f64().unwrap(), m as f64);
    assert_eq!(v["std"].as_f64().unwrap(), s as f64);
    std::fs::write(&path, "{\"format\": \"sip-policy\", \"version\": 9}").unwrap();
    let out = sip(&["policy", "--weights", p, "--obs", "0,0,0,0"], "");
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out.stderr).contains("version"), "{}", text(&out.stderr));
}

#[test]
fn train_writes_the_run_directory() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().to_str().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_train"))
        .args(["--quiet", "--seed", "0", "--out", d, "--eval-seconds", "10", "--eval-episodes", "5"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}{}", text(&out.stdout), text(&out.stderr));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["success"], true);
    assert_eq!(summary["seed"], 0);
    assert!(summary["trials"].as_u64().unwrap() > 0 && summary["steps"].as_u64().unwrap() > 0);
    assert!(summary["wall_seconds"].as_f64().unwrap() > 0.0);
    assert_eq!(summary["evaluation"]["balance"]["survived"], 5);
    sip_policy::file::Network::load(dir.path().join("policy.json")).unwrap();
    let cfg: sip_train::TrainConfig =
        toml::from_str(&std::fs::read_to_string(dir.path().join("config.toml")).unwrap()).unwrap();
    assert_eq!(cfg, sip_train::TrainConfig { eval_seconds: 10.0, eval_episodes: 5, ..Default::default() });
    assert_eq!(summary["gate"]["passed"], true, "the default trains until the gate passes: {summary}");
    let csv = std::fs::read_to_string(dir.path().join("training.csv")).unwrap();
    assert!(csv.starts_with("trial,length,mean_abs_v,mean_std,loss,restarted,return,gate\n"), "{csv:.80}");
    assert_eq!(csv.lines().count() as u64, summary["trials"].as_u64().unwrap() + 1);
    for f in ["learning_curve.svg", "rollout.svg"] {
        assert!(std::fs::read_to_string(dir.path().join(f)).unwrap().contains("<svg"));
    }
    // Same seed and config: bit-identical policy.json.
    let dir2 = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_train"))
        .args([
            "--quiet",
            "--config",
            dir.path().join("config.toml").to_str().unwrap(),
            "--out",
            dir2.path().to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(out.status.success());
    assert_eq!(
        std::fs::read(dir.path().join("policy.json")).unwrap(),
        std::fs::read(dir2.path().join("policy.json")).unwrap()
    );
}

/// `SIP_ISA` limits the vector unit; a misspelt one, or one the CPU lacks, is refused before
/// anything runs (exit status 2, nothing on stdout), and a run's summary says which it ran on.
#[test]
fn sip_isa_picks_the_vector_unit_and_a_bad_one_is_refused() {
    use sip_dynamics::isa::Isa;
    let sip_with = |isa: Option<&str>, args: &[&str]| {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_sip"));
        match isa {
            Some(v) => cmd.env("SIP_ISA", v),
            None => cmd.env_remove("SIP_ISA"),
        };
        cmd.args(args).stdin(Stdio::null()).output().unwrap()
    };
    let sim = ["simulate", "--initial", "0,0.05,0,0", "--voltages", "-"];
    let mut refused = vec![("avx9", "expected scalar, avx2 or avx512"), ("sse 4", "expected scalar, avx2 or avx512")];
    if Isa::detected() < Isa::Avx512 {
        refused.push(("avx512", "this CPU runs"));
    }
    for (bad, why) in refused {
        let out = sip_with(Some(bad), &sim);
        let err = text(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{bad}: {err}");
        assert!(err.contains("SIP_ISA") && err.contains(why), "{bad}: {err}");
        assert!(out.stdout.is_empty(), "{bad}: {}", text(&out.stdout));
    }
    assert!(sip_with(Some(" Scalar "), &sim).status.success(), "any case, spaces ignored");
    let dir = tempfile::tempdir().unwrap();
    for (isa, name) in [(Some("scalar"), "scalar"), (Some(""), Isa::detected().name()), (None, Isa::detected().name())]
    {
        let d = dir.path().join(format!("run-{name}-{}", isa.is_some()));
        let args = ["train", "--seed", "0", "--eval-episodes", "1", "--eval-seconds", "1"];
        let args = [&args[..], &["--quiet", "--out", d.to_str().unwrap()]].concat();
        let out = sip_with(isa, &args);
        assert!(out.status.success(), "{isa:?}: {}", text(&out.stderr));
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(d.join("summary.json")).unwrap()).unwrap();
        assert_eq!(summary["isa"], name, "{isa:?}");
    }
}

#[test]
fn train_bad_flags_and_config_files_name_the_problem() {
    let dir = tempfile::tempdir().unwrap();
    let run = |args: &[&str]| Command::new(env!("CARGO_BIN_EXE_train")).args(args).output().unwrap();
    for (args, needle) in [
        (vec!["--lr", "0"], "--lr"),
        (vec!["--gamma", "2"], "--gamma"),
        (vec!["--hidden", "300"], "--hidden"),
        (vec!["--reset-high", "0.5,0,0,0"], "--reset-high"),
        (vec!["--algo", "ars", "--batch-episodes", "4"], "--batch-episodes: not a setting of ars"),
        (vec!["--algo", "ars", "--set", "vpg.lr=0.1"], "belongs to algo vpg"),
        (vec!["--set", "algo.clip=0.1"], "algo.clip` is not a setting of ars"),
        (vec!["--algo", "ars", "--gamma", "0.9"], "does not discount"),
        (vec!["--algo", "sgd"], "invalid value 'sgd'"),
        (vec!["--set", "ppo.gae_lambda=1.5", "--algo", "ppo"], "gae_lambda"),
        (vec!["--set", "ppo.minibatches=3", "--algo", "ppo"], "divide"),
        (vec!["--set", "ppo.clip=0", "--algo", "ppo"], "clip"),
        (vec!["--set", "ars.top=9"], "algo.top"),
        (vec!["--set", "algo.top=9"], "algo.top"),
        (vec!["--randomize", "lp=1.2,0.8"], "randomize.lp"),
        (vec!["--play", "-1,1"], "play_volts"),
        (vec!["--delay", "1.5"], "--delay"),
        (vec!["--gate-min-survival", "0"], "gate.min_survival"),
        (vec!["--gate-seconds", "1e9"], "gate.seconds"),
        (vec!["--param", "lp=-1"], "params.lp"),
        (vec!["--param", "colour=3"], "params.colour"),
        (vec!["--obs-scale", "1,2"], "--obs-scale"),
        (vec!["--preset", "nope"], "preset"),
        (vec!["--threads", "0"], "--threads: must be in 1..=1024"),
        (vec!["--threads", "1025"], "--threads: must be in 1..=1024"),
    ] {
        let out = run(&args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(text(&out.stderr).contains(needle), "{args:?}: {}", text(&out.stderr));
    }
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "seed = 1\nlearning_rate = 3\n").unwrap();
    let out = run(&["--config", bad.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out.stderr).contains("learning_rate"), "{}", text(&out.stderr));
    std::fs::write(&bad, "lr = \"fast\"\n").unwrap();
    let out = run(&["--config", bad.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    std::fs::write(&bad, "algo = \"vpg\"\ngamma = 1.5\n").unwrap();
    let out = run(&["--config", bad.to_str().unwrap()]);
    assert!(text(&out.stderr).contains("gamma"), "{}", text(&out.stderr));
}

/// `--threads` (how many workers ARS's rollouts take) leaves the run as it is: one and two
/// workers give the same run directory, byte for byte, but for the wall time in `summary.json`.
#[test]
fn train_threads_leave_the_run_directory_unchanged_but_for_the_wall_time() {
    let dir = tempfile::tempdir().unwrap();
    let run = |threads: &str| {
        let d = dir.path().join(format!("run-{threads}"));
        let out = Command::new(env!("CARGO_BIN_EXE_train"))
            .args(["--quiet", "--seed", "0", "--eval-episodes", "1", "--eval-seconds", "1", "--threads", threads])
            .args(["--out", d.to_str().unwrap()])
            .output()
            .unwrap();
        assert!(out.status.success(), "--threads {threads}: {}", text(&out.stderr));
        d
    };
    let (one, two) = (run("1"), run("2"));
    for file in ["policy.json", "training.csv", "config.toml"] {
        let (a, b) = (std::fs::read(one.join(file)).unwrap(), std::fs::read(two.join(file)).unwrap());
        assert!(a == b, "{file} differs between --threads 1 and 2");
    }
    let summary = |d: &std::path::Path| {
        let mut v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(d.join("summary.json")).unwrap()).unwrap();
        let wall = v["wall_seconds"].take();
        v["steps_per_second"].take();
        assert!(wall.as_f64().is_some_and(|w| w > 0.0), "{wall}");
        v
    };
    assert_eq!(summary(&one), summary(&two));
}

/// Issue 16: `train --task swingup` writes a version-2 run directory (a short run that stops
/// at its episode cap: exit 1, everything written), and the settings it refuses.
#[test]
fn train_task_swingup_writes_a_full_angle_run_and_refuses_what_does_not_apply() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().join("run");
    let out = Command::new(env!("CARGO_BIN_EXE_train"))
        .args(["--quiet", "--task", "swingup", "--max-trials", "8", "--n-envs", "4", "--rollout-steps", "200"])
        .args([
            "--set",
            "ppo.minibatches=4",
            "--gate-episodes",
            "2",
            "--eval-episodes",
            "2",
            "--out",
            d.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1), "{}{}", text(&out.stdout), text(&out.stderr));
    assert!(text(&out.stdout).contains("held-out evaluation"), "{}", text(&out.stdout));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("summary.json")).unwrap()).unwrap();
    assert_eq!((summary["task"].as_str(), summary["outcome"].as_str()), (Some("swingup"), Some("trial_cap")));
    assert_eq!(summary["evaluation"].as_array().unwrap().len(), 5);
    let net = sip_policy::file::Network::load(d.join("policy.json")).unwrap();
    assert_eq!((net.inputs, net.widths()), (sip_policy::net::InputLayout::SinCos, vec![5, 64, 64, 2]));
    assert_eq!((net.task.as_deref(), net.sample_period_s), (Some("swingup"), Some(0.02)));
    let cfg: sip_train::TrainConfig = toml::from_str(&std::fs::read_to_string(d.join("config.toml")).unwrap()).unwrap();
    assert_eq!(cfg.task, sip_dynamics::Task::SwingUp);
    for f in ["value.json", "training.csv", "learning_curve.svg", "rollout.svg"] {
        assert!(d.join(f).exists(), "{f}");
    }
    let run = |args: &[&str]| Command::new(env!("CARGO_BIN_EXE_train")).args(args).output().unwrap();
    for (args, needle) in [
        (vec!["--task", "swingup", "--algo", "vpg"], "trained by ppo"),
        (vec!["--task", "swingup", "--hidden", "32"], "swingup.hidden"),
        (vec!["--task", "swingup", "--obs-scale", "1,1,1,1"], "swingup.obs_scale"),
        (vec!["--task", "swingup", "--reward-alpha", "1"], "reward.alpha"),
        (vec!["--task", "swingup", "--gate-episodes", "0"], "gate.episodes"),
        (vec!["--task", "swingup", "--set", "swingup.track_m=0.5"], "swingup.track_m"),
        (vec!["--set", "swingup.hidden=[8]"], "belongs to task swingup"),
        (vec!["--task", "cartwheel"], "invalid value 'cartwheel'"),
    ] {
        let out = run(&args);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {}", text(&out.stderr));
        assert!(text(&out.stderr).contains(needle), "{args:?}: {}", text(&out.stderr));
    }
    let out = sip(&["sweep", "--task", "swingup", "--seeds", "1", "--out", d.to_str().unwrap()], "");
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
    assert!(text(&out.stderr).contains("studies the balance task"), "{}", text(&out.stderr));
}

#[cfg(unix)]
#[test]
fn ctrl_c_writes_the_best_policy_and_an_incomplete_summary() {
    let dir = tempfile::tempdir().unwrap();
    // A learning rate too small to succeed and a huge cap: only Ctrl-C ends it.
    let child = Command::new(env!("CARGO_BIN_EXE_train"))
        .args(["--quiet", "--preset", "nominal", "--lr", "1e-9", "--restart-after", "0", "--max-trials", "100000000"])
        .arg("--out")
        .arg(dir.path())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(1500));
    // The shell's builtin `kill` (no dependency on procps).
    let status = Command::new("sh").args(["-c", &format!("kill -INT {}", child.id())]).status().unwrap();
    assert!(status.success());
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(130), "{}", text(&out.stderr));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["complete"], false);
    assert_eq!(summary["interrupted"], true);
    assert_eq!(summary["success"], false);
    assert!(summary["trials"].as_u64().unwrap() > 0);
    sip_policy::file::Network::load(dir.path().join("policy.json")).unwrap();
    let csv = std::fs::read_to_string(dir.path().join("training.csv")).unwrap();
    assert_eq!(csv.lines().count() as u64, summary["trials"].as_u64().unwrap() + 1);
}

/// SIGTERM and SIGHUP stop the swing-up's training as Ctrl-C does: exit 130, the run directory
/// written whole (the best policy so far, a summary marked incomplete).
#[cfg(unix)]
#[test]
fn signals_stop_the_swing_up_training_with_its_results_kept() {
    for signal in ["TERM", "HUP"] {
        let dir = tempfile::tempdir().unwrap();
        let child = Command::new(env!("CARGO_BIN_EXE_train"))
            .args(["--quiet", "--task", "swingup", "--max-trials", "100000000", "--out"])
            .arg(dir.path())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        std::thread::sleep(std::time::Duration::from_millis(2500));
        let status = Command::new("sh").args(["-c", &format!("kill -{signal} {}", child.id())]).status().unwrap();
        assert!(status.success());
        let out = child.wait_with_output().unwrap();
        assert_eq!(out.status.code(), Some(130), "{signal}: {}", text(&out.stderr));
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.path().join("summary.json")).unwrap()).unwrap();
        assert_eq!((summary["complete"].as_bool(), summary["interrupted"].as_bool()), (Some(false), Some(true)));
        assert_eq!(summary["task"], "swingup");
        sip_policy::file::Network::load(dir.path().join("policy.json")).unwrap();
        let csv = std::fs::read_to_string(dir.path().join("training.csv")).unwrap();
        assert_eq!(csv.lines().count() as u64, summary["trials"].as_u64().unwrap() + 1);
    }
}

#[test]
fn sweep_over_algorithms_reports_each_and_bad_lists_name_the_flag() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sweep");
    let o = out.to_str().unwrap();
    let r = sip(&["sweep", "--quiet", "--algos", "vpg,ars", "--seeds", "3", "--threads", "2", "--out", o], "");
    assert!(r.status.success(), "{}", text(&r.stderr));
    let csv = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().collect();
    assert!(rows[0].starts_with("algo,lr,gamma,seed,outcome,success,trials,steps"), "{csv}");
    // Two algorithms, each at its own settings (not the paper's VPG grid): 3 + 3 rows.
    assert_eq!(rows.len(), 7, "{csv}");
    assert!(rows[1..4].iter().all(|r| r.starts_with("vpg,0.01,0.95,")), "{csv}");
    assert!(rows[4..].iter().all(|r| r.starts_with("ars,0.1,,")), "{csv}");
    let md = std::fs::read_to_string(out.join("sweep.md")).unwrap();
    assert!(md.contains("| figure | the paper | vpg | ars |"), "{md}");
    assert!(md.contains("p90/median"), "{md}");
    for (args, needle) in [
        (vec!["sweep", "--algos", "vpg,sgd"], "invalid value 'sgd'"),
        (vec!["sweep", "--algos", "ars,ars"], "--algos"),
        (vec!["sweep", "--algo", "ppo", "--algos", "vpg"], "--algo"),
        (vec!["sweep", "--algos", "ars", "--gammas", "0.9"], "does not discount"),
        (vec!["sweep", "--algos", "ppo", "--lrs", "fast"], "--lrs"),
        (vec!["sweep", "--algos", "ppo", "--set", "ppo.gae_lambda=2"], "gae_lambda"),
        // Every algorithm of a sweep runs with the same settings, so each must own them.
        (vec!["sweep", "--preset", "default", "--algos", "vpg,ppo", "--batch-episodes", "4"], "not a setting of ppo"),
    ] {
        let r = sip(&args, "");
        assert_eq!(r.status.code(), Some(2), "{args:?}: {}", text(&r.stderr));
        assert!(text(&r.stderr).contains(needle), "{args:?}: {}", text(&r.stderr));
        assert!(r.stdout.is_empty(), "{args:?}");
    }
}

#[test]
fn a_sweep_of_one_algorithm_takes_that_algorithms_own_settings_whatever_the_presets_algo() {
    // The default preset trains ARS; a sweep of `--algos vpg` on it takes `[vpg]` flags.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sweep");
    let o = out.to_str().unwrap();
    let run = |extra: &[&str]| {
        let mut args = vec!["sweep", "--quiet", "--preset", "default", "--algos", "vpg", "--lrs", "own"];
        args.extend(["--gammas", "own", "--seeds", "1", "--max-trials", "24", "--out", o]);
        args.extend(extra);
        let r = sip(&args, "");
        assert!(r.status.success(), "{extra:?}: {}", text(&r.stderr));
        let csv = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
        let row: Vec<String> = csv.lines().nth(1).unwrap().split(',').map(String::from).collect();
        assert_eq!(row[0], "vpg", "{csv}");
        row[8].parse::<u32>().unwrap()
    };
    assert_eq!(run(&[]), 0, "the default preset's VPG never restarts");
    assert!(run(&["--restart-after", "3"]) > 0, "--restart-after reached the run");
}
