//! Regression tests of issue 13 (safety and data integrity): output paths, signals, stale and
//! stalled devices, bounded memory, whole-directory atomicity, early checks of destinations.
//! Signals are sent with the shell's builtin `kill`; devices are the virtual rig over a pty.

use crate::cli::{sip, text};
use crate::hil::rig;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

pub(crate) fn kill(child: &Child, signal: &str) {
    let status = Command::new("sh").args(["-c", &format!("kill -{signal} {}", child.id())]).status().unwrap();
    assert!(status.success(), "kill -{signal}");
}

fn file_type(p: &Path) -> std::fs::FileType {
    std::fs::symlink_metadata(p).unwrap().file_type()
}

fn no_temporaries(dir: &Path) {
    let names: Vec<String> =
        std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    assert!(!names.iter().any(|n| n.contains(".sip-tmp") || n.contains(".sip-stage")), "{names:?}");
}

const EVAL: [&str; 6] = ["eval", "--controller", "lqr", "--scenario", "nominal", "--episodes"];

/// Issue 13.1 (`--json ./devnull` replaced a device node with a regular file) and issue 26.4
/// (a FIFO without a reader or writer held a command forever): outputs are written whole, as
/// files, never through a symbolic link nor into a device or FIFO, and inputs are read only from
/// regular files; each refusal names the path, exits 2, and leaves the path as it was.
#[cfg(unix)]
#[test]
fn outputs_and_inputs_are_files_never_links_devices_or_fifos() {
    use std::os::unix::fs::FileTypeExt;
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let refused = |args: &[&str], what: &str| {
        let start = Instant::now();
        let out = sip(args, "");
        assert_eq!(out.status.code(), Some(2), "{args:?}: {}", text(&out.stderr));
        assert!(text(&out.stderr).contains(what), "{args:?}: {}", text(&out.stderr));
        assert!(start.elapsed() < Duration::from_secs(60), "{args:?} took {:?}", start.elapsed());
    };
    // A symbolic link to the system's null device, and the null device itself.
    let link = d.join("devnull-link");
    std::os::unix::fs::symlink("/dev/null", &link).unwrap();
    let mut args = EVAL.to_vec();
    args.extend(["1", "--json", link.to_str().unwrap()]);
    refused(&args, "symbolic link");
    assert!(file_type(&link).is_symlink());
    let mut args = EVAL.to_vec();
    args.extend(["1", "--json", "/dev/null"]);
    refused(&args, "device, FIFO");
    assert!(file_type(Path::new("/dev/null")).is_char_device());
    // The issue's own reproduction, a device node made in the directory (needs root).
    let node = d.join("devnull");
    if Command::new("mknod").arg(&node).args(["c", "1", "3"]).status().is_ok_and(|s| s.success()) {
        let mut args = EVAL.to_vec();
        args.extend(["1", "--json", node.to_str().unwrap()]);
        refused(&args, "device, FIFO");
        assert!(file_type(&node).is_char_device(), "the device node stays a device node");
    }
    // A FIFO with nobody at the other end, as an output and as every kind of input.
    let fifo = d.join("fifo");
    assert!(Command::new("mkfifo").arg(&fifo).status().unwrap().success());
    let f = fifo.to_str().unwrap();
    let mut args = EVAL.to_vec();
    args.extend(["1", "--json", f]);
    refused(&args, "device, FIFO");
    refused(&["eval", "--weights", f, "--episodes", "1"], "not a regular file");
    refused(&["policy", "--weights", f, "--obs", "0,0,0,0"], "not a regular file");
    refused(&["train", "--config", f, "--out", d.join("r").to_str().unwrap()], "not a regular file");
    refused(&["simulate", "--initial", "0,0,0,0", "--voltages", f], "not a regular file");
    refused(&["rig", "--pty", "--plant", f], "not a regular file");
    refused(&["deploy", "--port", "/dev/null", "--controller", "lqr", "--log", f], "device, FIFO");
    assert!(file_type(&fifo).is_fifo(), "the FIFO stays a FIFO");
    // `-` is standard output.
    let mut args = EVAL.to_vec();
    args.extend(["1", "--json", "-"]);
    let out = sip(&args, "");
    assert!(text(&out.stdout).contains("\"scenarios\""), "{}", text(&out.stdout));
    // A symbolic link to a regular file: refused, the target untouched.
    let target = d.join("policy-target.json");
    std::fs::write(&target, b"mine").unwrap();
    let plink = d.join("policy.json");
    std::os::unix::fs::symlink("policy-target.json", &plink).unwrap();
    refused(&["policy", "--weights", plink.to_str().unwrap(), "--init", "3"], "symbolic link");
    assert!(file_type(&plink).is_symlink());
    assert_eq!(std::fs::read(&target).unwrap(), b"mine");
    // A directory given where a file belongs is refused, and nothing is written.
    refused(&["policy", "--weights", d.to_str().unwrap(), "--init", "3"], "directory");
    no_temporaries(d);
}

fn train_cmd(args: &[&str], out: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_train"));
    c.arg("--quiet").args(args).arg("--out").arg(out).stdout(Stdio::piped()).stderr(Stdio::piped());
    c
}

/// Issue 13.4 and 13.10: SIGTERM and SIGHUP left an empty run directory, and a run into an old
/// directory kept the old `rollout.svg`. Each signal now keeps the best policy, and the run
/// directory is the interrupted run as a whole.
#[cfg(unix)]
#[test]
fn training_keeps_its_results_on_sigterm_and_sighup_and_replaces_the_old_run_whole() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    for signal in ["TERM", "HUP"] {
        // A complete run first (with its rollout.svg) ...
        let out = train_cmd(&["--eval-seconds", "1", "--eval-episodes", "1"], &run).output().unwrap();
        assert!(out.status.success(), "{}", text(&out.stderr));
        assert!(run.join("rollout.svg").is_file());
        // ... then one that cannot succeed, stopped by the signal.
        let child = train_cmd(
            &["--preset", "nominal", "--lr", "1e-9", "--restart-after", "0", "--max-trials", "100000000"],
            &run,
        )
        .spawn()
        .unwrap();
        std::thread::sleep(Duration::from_millis(1500));
        kill(&child, signal);
        let out = child.wait_with_output().unwrap();
        assert_eq!(out.status.code(), Some(130), "SIG{signal}: {}", text(&out.stderr));
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
        assert_eq!((summary["complete"].as_bool(), summary["interrupted"].as_bool()), (Some(false), Some(true)));
        assert!(summary["trials"].as_u64().unwrap() > 0);
        sip_policy::file::Network::load(run.join("policy.json")).unwrap();
        assert!(!run.join("rollout.svg").exists(), "SIG{signal}: the old run's plot must not survive");
        no_temporaries(dir.path());
    }
}

/// Issue 13.4: Ctrl-C during the post-training evaluation was ignored (15.7 s, then exit 0).
#[cfg(unix)]
#[test]
fn a_signal_during_the_post_training_evaluation_stops_it() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    // Training (the nominal preset) succeeds in well under a second; the evaluation would take hours.
    let child =
        train_cmd(&["--preset", "nominal", "--eval-seconds", "86400", "--eval-episodes", "20"], &run).spawn().unwrap();
    std::thread::sleep(Duration::from_millis(2500));
    let t = Instant::now();
    kill(&child, "INT");
    let out = child.wait_with_output().unwrap();
    assert!(t.elapsed() < Duration::from_secs(5), "stopped at once");
    assert_eq!(out.status.code(), Some(130), "{}", text(&out.stderr));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["success"], true);
    assert_eq!(summary["interrupted"], true);
    assert!(summary.get("evaluation").is_none(), "{summary}");
    sip_policy::file::Network::load(run.join("policy.json")).unwrap();
}

/// Issue 13.5: `sip sweep` installed no handler and lost everything; a diverging run aborted it.
#[cfg(unix)]
#[test]
fn a_sweep_keeps_finished_runs_on_a_signal_and_a_diverging_run_is_a_row() {
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("sweep");
    let o = out_dir.to_str().unwrap();
    let r = sip(
        &[
            "sweep",
            "--quiet",
            "--preset",
            "nominal",
            "--lrs",
            "0.01,1e300",
            "--gammas",
            "0.95",
            "--seeds",
            "2",
            "--out",
            o,
        ],
        "",
    );
    assert!(r.status.success(), "{}", text(&r.stderr));
    let csv = std::fs::read_to_string(out_dir.join("sweep.csv")).unwrap();
    assert_eq!(csv.lines().count(), 5, "{csv}");
    assert_eq!(csv.lines().filter(|l| l.contains(",diverged,")).count(), 2, "{csv}");
    // Runs at lr 0.01 finish; runs at lr 1e-9 never do. Stopped, the finished ones are kept.
    let child = Command::new(env!("CARGO_BIN_EXE_sip"))
        .args(["sweep", "--quiet", "--preset", "nominal", "--lrs", "0.01,1e-9", "--gammas", "0.95", "--seeds", "2"])
        .args(["--threads", "2"])
        .args(["--restart-after", "0", "--max-trials", "100000000", "--out", o])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(6000));
    kill(&child, "INT");
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(130), "{}", text(&out.stderr));
    let md = std::fs::read_to_string(out_dir.join("sweep.md")).unwrap();
    assert!(md.contains("Interrupted"), "{md}");
    let csv = std::fs::read_to_string(out_dir.join("sweep.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    assert!(!rows.is_empty() && rows.len() < 4, "{csv}");
    assert!(rows.iter().all(|r| r.starts_with("vpg,0.01,") && r.contains(",success,")), "{csv}");
}

/// Issue 13.6: unbounded reads and buffers.
#[cfg(unix)]
#[test]
fn endless_inputs_and_huge_grids_are_refused_and_long_rollouts_stream() {
    let t = Instant::now();
    let r = sip(&["policy", "--weights", "/dev/zero", "--obs", "0,0,0,0"], "");
    assert_eq!(r.status.code(), Some(2));
    assert!(text(&r.stderr).contains("not a regular file"), "{}", text(&r.stderr));
    let huge = tempfile::NamedTempFile::new().unwrap();
    huge.as_file().set_len(1 << 30).unwrap(); // sparse
    let r = sip(&["policy", "--weights", huge.path().to_str().unwrap(), "--obs", "0,0,0,0"], "");
    assert_eq!(r.status.code(), Some(2));
    assert!(text(&r.stderr).contains("MiB"), "{}", text(&r.stderr));
    // An endless stream on standard input is read up to the cap.
    let mut child = Command::new(env!("CARGO_BIN_EXE_sip"))
        .args(["simulate", "--initial", "0,0,0,0", "--voltages", "-"])
        .stdin(std::fs::File::open("/dev/zero").unwrap())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let status = child.wait().unwrap();
    let mut err = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert_eq!(status.code(), Some(2));
    assert!(err.contains("longer than"), "{err}");
    let r = sip(&["sweep", "--seeds", "4294967295", "--max-trials", "1", "--out", "/nonexistent/x"], "");
    assert_eq!(r.status.code(), Some(2));
    assert!(text(&r.stderr).contains("--seeds"), "{}", text(&r.stderr));
    assert!(t.elapsed() < Duration::from_secs(10), "refused without reading or building it all");
    // 1M steps under a 150 MB address-space limit: the old code held every row and the whole
    // text in memory (about 170 MB); rows now stream.
    let sip_bin = env!("CARGO_BIN_EXE_sip");
    let script = format!(
        "ulimit -v 150000 && exec {sip_bin} simulate --initial 0,0.1,0,0 --steps 1000000 --no-termination | wc -l"
    );
    let out = Command::new("sh").args(["-c", &script]).output().unwrap();
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert_eq!(text(&out.stdout).trim(), "1000002");
}

/// Issue 13.8: a weight of 3.5e38 (finite in f64, infinite in f32) gave a misleading hidden-size
/// error, `{"mean": null}` and C that does not compile.
#[test]
fn weights_beyond_f32_are_refused_naming_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string("tests/fixtures/policy_h16.json").unwrap()).unwrap();
    v["W1"][3][2] = 3.5e38.into();
    let bad = dir.path().join("big.json");
    std::fs::write(&bad, v.to_string()).unwrap();
    let b = bad.to_str().unwrap();
    let o = dir.path().join("out");
    for args in [
        vec!["policy", "--weights", b, "--obs", "0,0,0,0"],
        vec!["eval", "--weights", b, "--scenario", "nominal", "--episodes", "1"],
        vec!["export", "--weights", b, "--format", "c", "--out", o.to_str().unwrap()],
        vec!["deploy", "--port", "/nonexistent/tty", "--weights", b],
    ] {
        let r = sip(&args, "");
        assert_eq!(r.status.code(), Some(2), "{args:?}");
        let e = text(&r.stderr);
        assert!(e.contains("W1[3][2]") && e.contains("f32"), "{args:?}: {e}");
    }
}

/// Issue 13.9: values that overflowed, panicked in a debug build or produced NaN rows.
#[test]
fn out_of_range_flags_are_errors_naming_the_flag() {
    let port = ["deploy", "--port", "/nonexistent/tty", "--controller", "lqr"];
    let with = |extra: &[&'static str]| {
        let mut v = port.to_vec();
        v.extend_from_slice(extra);
        v
    };
    for (args, needle) in [
        (with(&["--sensor-timeout-ms", "18446744073709551615"]), "--sensor-timeout-ms"),
        (with(&["--cutoff", "200"]), "Nyquist"),
        (with(&["--duration", "1e9"]), "--duration"),
        (vec!["rig", "--pty", "--watchdog-ms", "5"], "--watchdog-ms"),
        (vec!["rig", "--pty", "--tap", "0.5", "--tap-time", "NaN"], "--tap-time"),
        (vec!["rig", "--pty", "--tap", "0.5", "--tap-time", "-1"], "--tap-time"),
        (vec!["simulate", "--initial", "1e308,0,0,0", "--steps", "3"], "--initial"),
        (vec!["simulate", "--initial", "0,0,0,0", "--steps", "3", "--dt", "1e308"], "--dt"),
        (vec!["sweep", "--lr", "0.5", "--lrs", "0.01"], "--lrs"),
        (vec!["sweep", "--eval-episodes", "3"], "--eval-episodes"),
        // A subnormal dt made the gate's 30 s episodes endless (found by benches/reliability.py).
        (vec!["train", "--dt", "1e-320", "--out", "/nonexistent/x"], "--dt"),
        (vec!["train", "--dt", "1e-6", "--gate-seconds", "3600", "--out", "/nonexistent/x"], "gate.seconds"),
    ] {
        let r = sip(&args, "");
        assert_eq!(r.status.code(), Some(2), "{args:?}: {}", text(&r.stderr));
        assert!(text(&r.stderr).contains(needle), "{args:?}: {}", text(&r.stderr));
        assert!(r.stdout.is_empty(), "{args:?}");
    }
}

/// Issue 13.10: two runs into one directory mixed their files (15 of 100 pairs); a directory
/// of someone else's files is never replaced.
#[test]
fn concurrent_runs_into_one_directory_never_mix() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let quick = ["--eval-seconds", "1", "--eval-episodes", "1"];
    for _ in 0..6 {
        let mut a = train_cmd(&quick, &run);
        let mut b = train_cmd(&quick, &run);
        let (a, b) = (a.args(["--seed", "1"]).spawn().unwrap(), b.args(["--seed", "2"]).spawn().unwrap());
        assert!(a.wait_with_output().unwrap().status.success());
        assert!(b.wait_with_output().unwrap().status.success());
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
        let cfg: sip_train::TrainConfig =
            toml::from_str(&std::fs::read_to_string(run.join("config.toml")).unwrap()).unwrap();
        let w = sip_policy::file::Network::load(run.join("policy.json")).unwrap();
        let seed = summary["seed"].as_u64().unwrap();
        assert_eq!(cfg.seed, seed);
        assert_eq!(w.metadata["training"]["seed"].as_u64(), Some(seed));
        no_temporaries(dir.path());
    }
    let home = dir.path().join("home");
    std::fs::create_dir(&home).unwrap();
    std::fs::write(home.join("thesis.tex"), "precious").unwrap();
    let out = train_cmd(&quick, &home).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out.stderr).contains("--out"), "{}", text(&out.stderr));
    assert!(text(&out.stdout).is_empty(), "refused before training");
    assert_eq!(std::fs::read_to_string(home.join("thesis.tex")).unwrap(), "precious");
}

/// Issue 13.11: bad destinations were found only after the work.
#[test]
fn bad_destinations_are_found_before_the_work_starts() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().to_str().unwrap();
    let t = Instant::now();
    let r = sip(&["deploy", "--port", "/nonexistent/tty", "--controller", "lqr", "--log", d], "");
    assert_eq!(r.status.code(), Some(2));
    assert!(text(&r.stderr).contains("--log") && text(&r.stderr).contains("directory"), "{}", text(&r.stderr));
    let blocker = dir.path().join("a-file");
    std::fs::write(&blocker, "x").unwrap();
    let out = train_cmd(&[], &blocker.join("run")).output().unwrap();
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
    assert!(text(&out.stdout).is_empty(), "refused before training");
    assert!(t.elapsed() < Duration::from_secs(10));
}

fn deploy_child(pty: &str, extra: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_sip"))
        .args(["deploy", "--port", pty, "--controller", "lqr"])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Issue 13.2: `sip deploy` ignored SIGTERM and SIGHUP: no 0 V, no Stop, no summary, a hidden
/// partial log. Every terminating signal now takes the safe stop of Ctrl-C.
#[cfg(unix)]
#[test]
fn deploy_stops_safely_on_sigterm_and_sighup_and_keeps_its_log() {
    let dir = tempfile::tempdir().unwrap();
    for signal in ["TERM", "HUP", "INT"] {
        let r = rig(&["--duration", "20"]);
        let log = dir.path().join(format!("deploy-{signal}.csv"));
        let host =
            deploy_child(&r.pty, &["--duration", "15", "--sensor-timeout-ms", "1000", "--log", log.to_str().unwrap()]);
        std::thread::sleep(Duration::from_millis(1200));
        kill(&host, signal);
        let out = host.wait_with_output().unwrap();
        assert_eq!(out.status.code(), Some(130), "SIG{signal}: {}", text(&out.stderr));
        let s: serde_json::Value = serde_json::from_str(text(&out.stdout).lines().last().unwrap()).unwrap();
        assert_eq!((s["outcome"].as_str(), s["reason"].as_str()), (Some("stopped"), Some("interrupted")), "{s}");
        let rows = std::fs::read_to_string(&log).unwrap().lines().count() as u64;
        assert_eq!(rows, s["steps"].as_u64().unwrap() + 1, "the whole log, in place");
        let rs = r.finish();
        assert_eq!(rs["outcome"], "stopped_by_host", "SIG{signal}: the host sent Stop: {rs}");
        assert_eq!(rs["final_volts"], 0.0);
        assert_eq!(rs["watchdog_trips"], 0, "{rs}");
        no_temporaries(dir.path());
    }
}

/// `sip monitor` takes the same safe stop on every terminating signal: `Stop` sent (the board's
/// own controller goes to 0 V), the summary printed, the whole log in place.
#[cfg(unix)]
#[test]
fn monitor_stops_a_standalone_board_safely_on_every_signal() {
    let dir = tempfile::tempdir().unwrap();
    for signal in ["TERM", "HUP", "INT"] {
        let r = rig(&["--standalone", "lqr", "--duration", "20"]);
        let log = dir.path().join(format!("monitor-{signal}.csv"));
        let host = Command::new(env!("CARGO_BIN_EXE_sip"))
            .args(["monitor", "--port", &r.pty, "--duration", "15", "--log", log.to_str().unwrap()])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_millis(1200));
        kill(&host, signal);
        let out = host.wait_with_output().unwrap();
        assert_eq!(out.status.code(), Some(130), "SIG{signal}: {}", text(&out.stderr));
        let s: serde_json::Value = serde_json::from_str(text(&out.stdout).lines().last().unwrap()).unwrap();
        assert_eq!(s["outcome"], "interrupted", "{s}");
        let rows = std::fs::read_to_string(&log).unwrap().lines().count() as u64;
        assert_eq!(rows, s["samples"].as_u64().unwrap() + 1, "the whole log, in place");
        let rs = r.finish();
        assert_eq!(rs["outcome"], "stopped_by_host", "SIG{signal}: {rs}");
        assert_eq!(rs["final_volts"], 0.0);
        no_temporaries(dir.path());
    }
}

/// Issue 13.12: after a stall longer than its watchdog the rig sent its backlog without waiting
/// and blamed the host ("device fault: Watchdog"). It now reports its own overrun.
#[cfg(unix)]
#[test]
fn a_stalled_rig_reports_its_own_overrun_instead_of_blaming_the_host() {
    let r = rig(&["--duration", "6", "--watchdog-ms", "100"]);
    let host = deploy_child(&r.pty, &["--duration", "3", "--sensor-timeout-ms", "2000"]);
    std::thread::sleep(Duration::from_millis(1000));
    kill(&r.child, "STOP");
    std::thread::sleep(Duration::from_millis(400));
    kill(&r.child, "CONT");
    let out = host.wait_with_output().unwrap();
    let s: serde_json::Value = serde_json::from_str(text(&out.stdout).lines().last().unwrap()).unwrap();
    assert_eq!(out.status.code(), Some(0), "{s} {}", text(&out.stderr));
    assert_eq!(s["outcome"], "completed");
    assert!(s["device_overruns"].as_u64().unwrap() >= 1, "the host saw the flag: {s}");
    assert!(s["dropped_frames"].as_u64().unwrap() >= 15, "the stall's samples were never sent: {s}");
    let rs = r.finish();
    assert!(rs["overruns"].as_u64().unwrap() >= 1, "{rs}");
    assert_eq!(rs["watchdog_trips"], 0, "the rig's own stall is not the host's silence: {rs}");
}
