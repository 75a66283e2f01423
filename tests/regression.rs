//! Regression tests named by the issue and item they guard (issue 26: "What it says must be
//! true"; issue 25: the wire protocol as a contract).

use crate::cli::{sip, text};
use crate::hil::rig;
use crate::reliability::kill;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

fn summary(stdout: &[u8]) -> serde_json::Value {
    let t = text(stdout);
    serde_json::from_str(t.lines().last().unwrap_or_else(|| panic!("no summary line in `{t}`"))).unwrap()
}

/// What every safe stop must show at the rig: the host sent 0 V, then `Stop`.
fn stopped_with_zero_volts(rs: &serde_json::Value) {
    assert_eq!(rs["outcome"], "stopped_by_host", "the host sent Stop: {rs}");
    assert_eq!(rs["last_command_volts"], 0.0, "the last command before Stop was 0 V: {rs}");
    assert_eq!(rs["final_volts"], 0.0, "{rs}");
}

/// Issue 26.1: the live status line was written with `eprint!`, which panics when standard
/// error fails: `2>/dev/full` or a pipe whose reader has gone killed the loop without a Stop.
/// Issue 25.3: a completed run ended with Stop and no 0 V before it; the summary now says
/// whether the device acknowledged the stop.
#[cfg(unix)]
#[test]
fn issue_26_1_deploy_survives_a_failing_stderr_and_stops_with_zero_volts() {
    for stderr in ["full", "closed pipe"] {
        let r = rig(&["--fast", "--duration", "20"]);
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_sip"));
        cmd.args(["deploy", "--port", &r.pty, "--controller", "lqr", "--duration", "4", "--status", "always"]);
        cmd.stdout(Stdio::piped());
        match stderr {
            "full" => cmd.stderr(std::fs::OpenOptions::new().write(true).open("/dev/full").unwrap()),
            _ => cmd.stderr(Stdio::piped()),
        };
        let mut child = cmd.spawn().unwrap();
        drop(child.stderr.take());
        let out = child.wait_with_output().unwrap();
        assert_eq!(out.status.code(), Some(0), "stderr {stderr}: {}", text(&out.stdout));
        let s = summary(&out.stdout);
        assert_eq!(s["outcome"], "completed", "{s}");
        assert_eq!((s["stop"]["sent"].as_bool(), s["stop"]["acknowledged"].as_bool()), (Some(true), Some(true)));
        stopped_with_zero_volts(&r.finish());
    }
}

/// A child of its own session with the slave of a fresh pseudo-terminal as its controlling
/// terminal and standard streams (as in an SSH session); the master's fd is returned.
#[cfg(target_os = "linux")]
fn on_a_terminal(cmd: &mut Command) -> (std::process::Child, std::fs::File) {
    use std::os::fd::{FromRawFd, RawFd};
    use std::os::unix::process::CommandExt;
    let (mut master, mut slave): (RawFd, RawFd) = (-1, -1);
    // SAFETY: openpty writes two fds into the given locations; the other arguments may be null.
    let rc =
        unsafe { libc::openpty(&mut master, &mut slave, std::ptr::null_mut(), std::ptr::null(), std::ptr::null()) };
    assert_eq!(rc, 0, "openpty");
    // SAFETY: in the child between fork and exec, only async-signal-safe calls: a new session,
    // the slave as its controlling terminal and standard streams.
    unsafe {
        cmd.pre_exec(move || {
            if libc::setsid() < 0 || libc::ioctl(slave, libc::TIOCSCTTY, 0) < 0 {
                return Err(std::io::Error::last_os_error());
            }
            for fd in 0..3 {
                libc::dup2(slave, fd);
            }
            libc::close(master);
            Ok(())
        });
    }
    let child = cmd.spawn().unwrap();
    // SAFETY: both fds are ours; the slave is closed here (the child holds its copies).
    unsafe { libc::close(slave) };
    (child, unsafe { std::fs::File::from_raw_fd(master) })
}

/// Issue 26.1: a terminal hang-up (an SSH session dropping) made deploy exit 101 with no Stop
/// frame: the hang-up's SIGHUP now takes the safe stop, and the writes to the vanished terminal
/// fail without harm.
#[cfg(target_os = "linux")]
#[test]
fn issue_26_1_a_terminal_hangup_is_a_safe_stop() {
    use std::io::Read;
    let r = rig(&["--duration", "30"]);
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_sip"));
    cmd.args(["deploy", "--port", &r.pty, "--controller", "lqr", "--duration", "20", "--status", "always"]);
    cmd.args(["--sensor-timeout-ms", "1000"]);
    let (mut child, mut master) = on_a_terminal(&mut cmd);
    // The status line on the terminal says the loop runs.
    let mut seen = Vec::new();
    let mut buf = [0u8; 256];
    while !String::from_utf8_lossy(&seen).contains("alpha") {
        let n = master.read(&mut buf).unwrap();
        assert!(n > 0, "the terminal closed before the loop ran");
        seen.extend_from_slice(&buf[..n]);
    }
    drop(master);
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(130), "stopped by the hang-up, not a panic (101)");
    stopped_with_zero_volts(&r.finish());
}

/// Issue 26.1: the same panic made `train` and `eval` exit 101 on a hang-up, and `eval --json`
/// never wrote its file: stdout that fails no longer stops a command before its files.
#[cfg(unix)]
#[test]
fn issue_26_1_eval_writes_its_json_when_stdout_fails() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("eval.json");
    let out = Command::new(env!("CARGO_BIN_EXE_sip"))
        .args(["eval", "--controller", "lqr", "--scenario", "nominal", "--episodes", "2"])
        .args(["--json", json.to_str().unwrap()])
        .stdout(std::fs::OpenOptions::new().write(true).open("/dev/full").unwrap())
        .stderr(Stdio::piped())
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1), "lost output is a failure: {}", text(&out.stderr));
    assert!(text(&out.stderr).contains("standard output"), "{}", text(&out.stderr));
    let doc: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(doc["scenarios"][0]["episodes"], 2);
}

fn train(out: &Path) -> std::process::Output {
    sip(
        &[
            "train",
            "--quiet",
            "--preset",
            "nominal",
            "--eval-episodes",
            "1",
            "--eval-seconds",
            "1",
            "--out",
            out.to_str().unwrap(),
        ],
        "",
    )
}

/// Issue 26.2: `train --out` replaced any directory holding a file called `summary.json`, and a
/// rerun into a run directory deleted the `plots/` a user had put there.
#[test]
fn issue_26_2_only_a_marked_run_is_replaced_and_a_users_files_survive() {
    let dir = tempfile::tempdir().unwrap();
    let mine = dir.path().join("mine");
    std::fs::create_dir_all(mine.join("src")).unwrap();
    std::fs::write(mine.join("summary.json"), "{}").unwrap();
    std::fs::write(mine.join("data.csv"), "1").unwrap();
    let out = train(&mine);
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
    assert!(text(&out.stderr).contains("not made by sip"), "{}", text(&out.stderr));
    assert_eq!(std::fs::read_to_string(mine.join("summary.json")).unwrap(), "{}");
    assert!(mine.join("src").is_dir() && mine.join("data.csv").is_file());

    let run = dir.path().join("run");
    assert_eq!(train(&run).status.code(), Some(0));
    assert!(run.join(".sip-run.json").is_file());
    std::fs::create_dir(run.join("plots")).unwrap();
    std::fs::write(run.join("plots/figure.png"), "png").unwrap();
    assert_eq!(train(&run).status.code(), Some(0));
    assert_eq!(std::fs::read_to_string(run.join("plots/figure.png")).unwrap(), "png");
    assert!(run.join("policy.json").is_file());
}

/// Issue 25.3: every stop path sends 0 V before Stop: completion (above), a signal, the safety
/// layer's limit.
#[cfg(unix)]
#[test]
fn issue_25_3_every_stop_path_sends_zero_volts_before_stop() {
    // A signal.
    let r = rig(&["--duration", "20"]);
    let host = Command::new(env!("CARGO_BIN_EXE_sip"))
        .args(["deploy", "--port", &r.pty, "--controller", "lqr", "--duration", "15", "--sensor-timeout-ms", "1000"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(800));
    kill(&host, "TERM");
    let out = host.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(130));
    assert_eq!(summary(&out.stdout)["stop"]["acknowledged"], true);
    stopped_with_zero_volts(&r.finish());
    // The safety layer: a cart limit the pendulum's first push crosses.
    let r = rig(&["--fast", "--duration", "20"]);
    let out =
        sip(&["deploy", "--port", &r.pty, "--controller", "pid", "--duration", "10", "--cart-limit", "0.001"], "");
    let s = summary(&out.stdout);
    assert_eq!((s["outcome"].as_str(), s["reason"].as_str()), (Some("stopped"), Some("cart_limit")), "{s}");
    assert_eq!(s["stop"]["acknowledged"], true);
    stopped_with_zero_volts(&r.finish());
}

/// Issue 26.1: `train` exited 101 on a terminal hang-up (its closing messages panicked on the
/// gone terminal); it now stops as on SIGHUP with its run directory written.
#[cfg(target_os = "linux")]
#[test]
fn issue_26_1_training_on_a_terminal_that_hangs_up_keeps_its_run() {
    use std::io::Read;
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_train"));
    // A gate no policy passes: training runs until it is stopped.
    cmd.args(["--gate-max-rms-x", "0.00001", "--out", run.to_str().unwrap()]);
    let (mut child, mut master) = on_a_terminal(&mut cmd);
    let mut buf = [0u8; 512];
    let mut seen = Vec::new();
    // The progress bar on the terminal says training runs.
    while !String::from_utf8_lossy(&seen).contains("trial") {
        let n = master.read(&mut buf).unwrap();
        assert!(n > 0, "the terminal closed before training ran");
        seen.extend_from_slice(&buf[..n]);
    }
    drop(master);
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(130), "stopped by the hang-up, not a panic (101)");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["complete"], false);
    assert!(run.join("policy.json").is_file());
}

/// Issue 25.1: when a command applies. The document said "from the end of that sample's
/// period", the firmware applied it on arrival and `sip rig` effectively with no delay; the
/// training models one sample. Now all say one sample: the delay measured through the virtual
/// device (the firmware core and simulated board `sip rig` serves, in the host's own loop)
/// equals the delay the default training models, step for step.
#[test]
fn issue_25_1_the_delay_through_the_virtual_rig_is_the_delay_the_policy_was_trained_for() {
    use sip_dynamics::{Env, EnvConfig, State};
    use sip_firmware::sim::{DeviceConfig, SimPlant};
    use sip_hil::control_loop::{LoopConfig, run};
    use sip_hil::plant::Clock;
    struct Lockstep(std::cell::Cell<u64>);
    impl Clock for Lockstep {
        fn now_us(&self) -> u64 {
            let t = self.0.get() + 1;
            self.0.set(t);
            t
        }
    }
    /// 0 V, then 3 V from sample 10 on.
    struct Step(u32);
    impl sip_control::Controller for Step {
        fn control(&mut self, _: &[f64; 4]) -> f64 {
            self.0 += 1;
            if self.0 > 10 { 3.0 } else { 0.0 }
        }
        fn reset(&mut self) {
            self.0 = 0;
        }
    }
    let hanging = State::new(0.0, std::f64::consts::PI, 0.0, 0.0);
    let device = DeviceConfig {
        initial: hanging,
        firmware: sip_firmware::CoreConfig { angle_limit_rad: None, ..Default::default() },
        ..Default::default()
    };
    let mut plant = SimPlant::new(device).unwrap();
    let safety = sip_hil::SafetyConfig::swing_up();
    let cfg = LoopConfig { duration_s: 0.5, safety, ..LoopConfig::default() };
    let mut counts = Vec::new();
    run(&mut plant, &mut Step(0), &cfg, &Lockstep(Default::default()), || false, |r| counts.push(r.sample.cart_counts));
    let moved_on_rig = counts.iter().position(|c| *c != 0).expect("the cart moves");
    // The training's model: the default preset's delay line, the same voltages.
    let delay = sip_train::TrainConfig::preset(sip_train::Preset::Default).actuation.delay_steps;
    let mut env =
        Env::new(EnvConfig { action_delay: delay, x_limit: 1.0, alpha_limit: 10.0, ..Default::default() }, 0).unwrap();
    env.reset_to(hanging).unwrap();
    let mut moved_in_training = None;
    for k in 0..25 {
        let s = env.step(if k >= 10 { 3.0 } else { 0.0 }).unwrap();
        if moved_in_training.is_none() && s.state.x.abs() > 22.7485e-6 / 2.0 {
            moved_in_training = Some(k + 1);
        }
    }
    assert_eq!(delay, 1);
    assert_eq!(Some(moved_on_rig), moved_in_training, "rig counts {counts:?}");
    assert_eq!(moved_on_rig, 12, "the answer to sample 10 moves the cart by sample 12");
}

/// Issue 26.7: an export into a directory of an earlier one left its stale files (a deeper
/// network's `W3.csv` beside a shallower one's), and two exports at once mixed. Now the
/// directory's manifest names what the last export wrote, the files it no longer writes go,
/// and nothing else in the directory is touched.
#[test]
fn issue_26_7_an_export_removes_its_own_stale_files_and_nothing_else() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("notes.txt"), b"mine").unwrap();
    let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures");
    let export = |weights: &str| {
        let out = sip(
            &[
                "export",
                "--weights",
                fixtures.join(weights).to_str().unwrap(),
                "--format",
                "csv",
                "--out",
                d.to_str().unwrap(),
            ],
            "",
        );
        assert!(out.status.success(), "{}", text(&out.stderr));
    };
    export("policy_deep.json");
    assert!(d.join("W3.csv").is_file(), "the deep fixture has three layers");
    export("policy_h16.json");
    assert!(!d.join("W3.csv").exists(), "the stale layer is gone");
    assert!(d.join("W2.csv").is_file() && d.join("layers.csv").is_file());
    assert_eq!(std::fs::read(d.join("notes.txt")).unwrap(), b"mine", "the user's file stays");
    // Two exports at once: the directory ends as one export wrote it, not a mix.
    let a = std::thread::spawn({
        let f = fixtures.clone();
        let d = d.to_path_buf();
        move || {
            sip(
                &[
                    "export",
                    "--weights",
                    f.join("policy_deep.json").to_str().unwrap(),
                    "--format",
                    "csv",
                    "--out",
                    d.to_str().unwrap(),
                ],
                "",
            )
        }
    });
    let b = sip(
        &[
            "export",
            "--weights",
            fixtures.join("policy_h16.json").to_str().unwrap(),
            "--format",
            "csv",
            "--out",
            d.to_str().unwrap(),
        ],
        "",
    );
    assert!(a.join().unwrap().status.success() && b.status.success());
    let layers = std::fs::read_to_string(d.join("layers.csv")).unwrap();
    assert_eq!(d.join("W3.csv").exists(), layers.lines().count() == 4, "{layers}");
}

/// Issue 27: a new rig's whole path on the virtual rig, told a plant that `sip` is not (the
/// medium pendulum on the cart without its weight, Coulomb friction, an encoder offset and an
/// amplifier bias): `sip bringup` excites it, identifies it, trains for it and says the policy is
/// fit for it; the identified groups are the plant's; a second run resumes (every step done).
/// The rig is lock-step (`--fast`): the test is about the path, not the clock.
#[cfg(unix)]
#[test]
fn issue_27_bringup_identifies_a_rig_sip_was_not_told_and_trains_a_policy_fit_for_it() {
    let dir = tempfile::tempdir().unwrap();
    let plant = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/plants/rig-with-friction.toml");
    let r = rig(&["--fast", "--task", "swingup", "--plant", plant.to_str().unwrap(), "--duration", "120"]);
    let out = dir.path().join("bringup");
    let run = sip(&["bringup", "--port", &r.pty, "--out", out.to_str().unwrap()], "");
    let stdout = text(&run.stdout);
    assert_eq!(run.status.code(), Some(0), "{stdout}{}", text(&run.stderr));
    assert!(stdout.contains("fit for this rig"), "{stdout}");
    for f in ["excite.csv", "plant.toml", "identify.svg", "train/policy.json", "eval.json", "report.md"] {
        assert!(out.join(f).is_file(), "{f}");
    }
    // The fitted groups are the true plant's (medium pendulum 0.1778 m, cart friction, offsets).
    let fit = sip_train::plant::PlantFile::load(out.join("plant.toml").to_str().unwrap()).unwrap();
    let truth = sip_train::plant::PlantFile::load(plant.to_str().unwrap()).unwrap();
    let (g, t) = (
        sip_train::identify::Groups::of(&fit.params, &fit.offsets),
        sip_train::identify::Groups::of(&truth.params, &truth.offsets),
    );
    for (name, (a, b)) in ["lp", "rho", "accel_per_volt", "damping"].iter().zip([
        (g.lp, t.lp),
        (g.rho, t.rho),
        (g.accel_per_volt, t.accel_per_volt),
        (g.damping, t.damping),
    ]) {
        assert!((a - b).abs() <= 0.05 * b, "{name}: {a} against {b}");
    }
    assert!((g.cart_friction - t.cart_friction).abs() <= 0.05 * t.cart_friction, "{g:?} {t:?}");
    assert!((g.alpha_offset - t.alpha_offset).abs() <= 0.1f64.to_radians());
    assert!((g.bias - t.bias).abs() <= 0.05);
    // Resumed: nothing left to do but the report.
    let again = sip(&["bringup", "--port", "/dev/null", "--out", out.to_str().unwrap()], "");
    assert_eq!(again.status.code(), Some(0), "{}", text(&again.stderr));
    assert!(!text(&again.stdout).contains("bring-up 1/5"), "the experiments were not rerun");
    let mut child = r.child;
    let _ = child.kill();
    let _ = child.wait();
}

/// Issue 27, bad input: a log with a gap, one without the needed columns, and logs that do not
/// determine the plant (a cart at rest) get a clear error naming the file and line (exit 2), or
/// no plant file and the experiment that would supply what is missing (exit 1).
#[test]
fn issue_27_identify_refuses_bad_logs_and_writes_no_plant_from_data_that_do_not_determine_it() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let log = |name: &str, rows: usize, f: &dyn Fn(usize) -> String| {
        let mut s = String::from(
            "t_s,seq,device_time_us,cart_counts,pendulum_counts,x,alpha,x_dot,alpha_dot,requested_v,command_v,status,latency_us\n",
        );
        for k in 0..rows {
            s.push_str(&f(k));
            s.push('\n');
        }
        let p = d.join(name);
        std::fs::write(&p, s).unwrap();
        p.to_string_lossy().into_owned()
    };
    let row = |k: usize| format!("0,{k},{},0,0,0,3.14159,0,0,0,0,1,10", k * 20_000);
    let gap = log("gap.csv", 300, &|k| row(if k >= 150 { k + 3 } else { k }));
    let out = d.join("plant.toml");
    let o = out.to_str().unwrap();
    let r = sip(&["identify", "--log", &gap, "--out", o], "");
    assert_eq!(r.status.code(), Some(2));
    assert!(text(&r.stderr).contains("gap.csv: line 152"), "{}", text(&r.stderr));
    let cols = d.join("monitor.csv");
    std::fs::write(&cols, "t_s,seq,x,alpha,x_dot,alpha_dot,volts\n0,0,0,0,0,0,0\n").unwrap();
    let r = sip(&["identify", "--log", cols.to_str().unwrap(), "--out", o], "");
    assert_eq!(r.status.code(), Some(2));
    assert!(text(&r.stderr).contains("no `device_time_us` column"), "{}", text(&r.stderr));
    let still = log("still.csv", 500, &row);
    let r = sip(&["identify", "--log", &still, "--out", o], "");
    assert_eq!(r.status.code(), Some(1), "{}", text(&r.stdout));
    assert!(text(&r.stderr).contains("do not determine"), "{}", text(&r.stderr));
    assert!(text(&r.stderr).contains("cart excitation"), "{}", text(&r.stderr));
    assert!(!out.exists(), "no plant file from data that do not determine it");
}

/// Issue 29 (the double pendulum's downstream) and issue 27 (a rig's own plant): a lab's double
/// pendulum whose upper link is not sip's default (longer, heavier, more damped, a lighter
/// joint) on a cart with friction, an encoder offset and an amplifier bias. With the cart and
/// the lower link known (the file a single pendulum's fit writes with the upper link removed),
/// `sip excite --double` on the virtual rig and `sip identify --double` find the upper link;
/// the file written is the prior's with `[upper]`. Logs and devices of the other pendulum are
/// refused, naming what to run instead. Lock-step (`--fast`): the test is about the fit.
#[cfg(unix)]
#[test]
fn issue_29_identify_double_finds_a_rigs_upper_link_from_its_experiments() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let head = "format = \"sip-plant\"\nversion = 1\n[params]\nfc = 0.3\nlp = 0.31\n";
    let offsets = "[offsets]\nalpha_rad = 0.01\nvolts = 0.1\n";
    let lower = format!("{head}{offsets}");
    let truth = format!("{head}[upper]\njoint_mass = 0.08\nm2 = 0.2\nl2 = 0.25\nb2 = 0.004\n{offsets}");
    let (base, rig_plant) = (d.join("lower.toml"), d.join("truth.toml"));
    std::fs::write(&base, lower).unwrap();
    std::fs::write(&rig_plant, &truth).unwrap();
    let p = |x: &Path| x.to_str().unwrap().to_string();
    let r = rig(&["--fast", "--double", "--task", "swingup", "--plant", &p(&rig_plant), "--duration", "60"]);
    let log = d.join("excite.csv");
    let run = sip(
        &["excite", "--double", "--port", &r.pty, "--log", &p(&log), "--cart-seconds", "15", "--swing-seconds", "15"],
        "",
    );
    assert_eq!(run.status.code(), Some(0), "{}{}", text(&run.stdout), text(&run.stderr));
    assert_eq!(summary(&run.stdout)["pendulum"], "double");
    let mut child = r.child;
    let _ = child.kill();
    let _ = child.wait();
    let out = d.join("plant.toml");
    let fit = sip(&["identify", "--double", "--prior", &p(&base), "--log", &p(&log), "--out", &p(&out)], "");
    assert_eq!(fit.status.code(), Some(0), "{}{}", text(&fit.stdout), text(&fit.stderr));
    let got = sip_train::plant::PlantFile::load(&p(&out)).unwrap();
    let want = sip_train::plant::PlantFile::load(&p(&rig_plant)).unwrap();
    let (g, w) = (got.upper.unwrap(), want.upper.unwrap());
    for (name, a, b) in
        [("joint_mass", g.joint_mass, w.joint_mass), ("m2", g.m2, w.m2), ("l2", g.l2, w.l2), ("b2", g.b2, w.b2)]
    {
        assert!((a - b).abs() <= 0.02 * b, "{name}: {a} against {b}");
    }
    assert!(g.tc2 <= 2e-4, "{g:?}");
    // The cart, the lower link and the offsets are the prior's, as are the joint's position.
    let prior = sip_train::plant::PlantFile::load(&p(&base)).unwrap();
    assert_eq!((got.params, got.offsets, g.joint_at), (prior.params, prior.offsets, w.joint_at));
    assert!(got.upper_fit.is_some());
    // The wrong pendulum's log, a missing prior: refused by name, no file written.
    let none = d.join("none.toml");
    for (args, says) in [
        (vec!["identify", "--log", &p(&log), "--out", &p(&none)], "sip identify --double"),
        (vec!["identify", "--double", "--log", &p(&log), "--out", &p(&none)], "--prior"),
    ] {
        let r = sip(&args, "");
        assert_eq!(r.status.code(), Some(2), "{args:?}");
        assert!(text(&r.stderr).contains(says), "{args:?}: {}", text(&r.stderr));
    }
    assert!(!none.exists());
    // A single pendulum's device for the double pendulum's experiments: refused at the handshake.
    let r = rig(&["--fast", "--task", "swingup", "--duration", "5"]);
    let run = sip(&["excite", "--double", "--port", &r.pty, "--log", &p(&d.join("x.csv"))], "");
    assert_ne!(run.status.code(), Some(0));
    assert!(text(&run.stderr).contains("double"), "{}", text(&run.stderr));
    let mut child = r.child;
    let _ = child.kill();
    let _ = child.wait();
}
