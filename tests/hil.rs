//! `sip rig` + `sip deploy` end to end over a real pseudo-terminal, with faults.

use crate::cli::{sip, text};
use std::io::{BufRead, BufReader, Read};
use std::process::{Child, Command, Stdio};

/// A `sip rig --pty` child, its pty path read from its first line.
pub(crate) struct Rig {
    pub(crate) child: Child,
    pub(crate) pty: String,
    pub(crate) stdout: BufReader<std::process::ChildStdout>,
}

pub(crate) fn rig(args: &[&str]) -> Rig {
    let mut child = Command::new(env!("CARGO_BIN_EXE_sip"))
        .arg("rig")
        .arg("--pty")
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdout = BufReader::new(child.stdout.take().unwrap());
    let mut line = String::new();
    stdout.read_line(&mut line).unwrap();
    let pty = line.trim().strip_prefix("PTY ").unwrap_or_else(|| panic!("first line `{line}`")).to_string();
    Rig { child, pty, stdout }
}

impl Rig {
    /// Wait for the rig to end; its last stdout line (the JSON summary).
    pub(crate) fn finish(mut self) -> serde_json::Value {
        let mut rest = String::new();
        self.stdout.read_to_string(&mut rest).unwrap();
        let status = self.child.wait().unwrap();
        assert!(status.success(), "rig failed: {rest}");
        serde_json::from_str(rest.lines().last().unwrap()).unwrap()
    }
}

fn deploy(pty: &str, args: &[&str]) -> (Option<i32>, serde_json::Value, String) {
    let mut a = vec!["deploy", "--port", pty];
    a.extend_from_slice(args);
    let out = sip(&a, "");
    let stdout = text(&out.stdout);
    let last = stdout.lines().last().unwrap_or_else(|| panic!("no output; stderr: {}", text(&out.stderr)));
    (out.status.code(), serde_json::from_str(last).unwrap(), text(&out.stderr))
}

fn trained_policy(dir: &std::path::Path) -> String {
    let stop = std::sync::atomic::AtomicBool::new(false);
    let out = sip_train::train(&sip_train::TrainConfig::default(), &stop, &mut |_| {}).unwrap();
    assert!(out.success);
    let path = dir.join("policy.json");
    std::fs::write(&path, out.policy.to_json()).unwrap();
    path.to_str().unwrap().to_string()
}

#[test]
fn trained_policy_balances_the_virtual_rig_for_10_s() {
    let dir = tempfile::tempdir().unwrap();
    let policy = trained_policy(dir.path());
    let log = dir.path().join("deploy.csv");
    let r = rig(&["--fast", "--duration", "20", "--log", dir.path().join("rig.csv").to_str().unwrap()]);
    let (code, s, err) = deploy(&r.pty, &["--weights", &policy, "--duration", "10", "--log", log.to_str().unwrap()]);
    assert_eq!(code, Some(0), "{s} {err}");
    assert_eq!(s["outcome"], "completed");
    assert_eq!(s["steps"], 500);
    assert_eq!((s["crc_errors"].as_u64(), s["resyncs"].as_u64()), (Some(0), Some(0)));
    assert!(s["max_abs_alpha_deg"].as_f64().unwrap() < 5.0, "{s}");
    for k in ["deadline_misses", "reason", "max_abs_x_m"] {
        assert!(s.get(k).is_some(), "{k} missing from {s}");
    }
    let lat = &s["loop_latency_us"];
    assert!(
        lat["p50"].as_u64().unwrap() <= lat["p99"].as_u64().unwrap()
            && lat["p99"].as_u64().unwrap() <= lat["max"].as_u64().unwrap()
    );
    let rs = r.finish();
    assert_eq!(rs["outcome"], "stopped_by_host");
    // 500 answers, and the safe stop's 0 V when it reached the rig while sample 499 was current.
    assert!(matches!(rs["commands"].as_u64(), Some(500 | 501)), "{rs}");
    assert_eq!(rs["last_command_volts"], 0.0);
    // The rig's true state agrees: the pole stayed up.
    assert!(rs["max_abs_alpha_deg"].as_f64().unwrap() < 5.0);
    let rows = std::fs::read_to_string(&log).unwrap();
    assert_eq!(rows.lines().count(), 501);
    assert!(rows.starts_with("t_s,seq,device_time_us,cart_counts,pendulum_counts,x,alpha"));
    assert!(std::fs::read_to_string(dir.path().join("rig.csv")).unwrap().lines().count() > 500);
}

/// A real-time run of `samples` samples of device time: each answered, skipped by a host that fell
/// behind on a busy machine (counted stale), or lost on the way (counted dropped), never more or
/// fewer; and nearly all answered.
fn every_sample_accounted_for(s: &serde_json::Value, samples: u64) {
    let n = |k: &str| s[k].as_u64().unwrap_or_else(|| panic!("{k} missing from {s}"));
    assert_eq!(n("steps") + n("stale_frames") + n("dropped_frames"), samples, "{s}");
    assert!(n("steps") >= samples * 95 / 100, "{s}");
}

#[test]
fn real_time_at_50_hz_with_lqr() {
    let r = rig(&["--duration", "4"]);
    // A generous sensor timeout: the test machine may be busy with other tests.
    let (code, s, err) = deploy(&r.pty, &["--controller", "lqr", "--duration", "2", "--sensor-timeout-ms", "1000"]);
    assert_eq!(code, Some(0), "{s} {err}");
    assert_eq!(s["outcome"], "completed", "{s}");
    every_sample_accounted_for(&s, 100);
    let rs = r.finish();
    assert_eq!(rs["realtime"], true);
    assert_eq!(rs["watchdog_trips"], 0);
}

#[test]
fn corrupted_and_dropped_frames_are_survived() {
    let r = rig(&["--fast", "--corrupt-every", "7", "--drop-every", "11", "--duration", "30"]);
    let (code, s, err) = deploy(&r.pty, &["--controller", "lqr", "--duration", "10"]);
    assert_eq!(code, Some(0), "{s} {err}");
    assert_eq!(s["outcome"], "completed");
    assert!(s["crc_errors"].as_u64().unwrap() + s["resyncs"].as_u64().unwrap() > 10, "{s}");
    assert!(s["dropped_frames"].as_u64().unwrap() > 10, "{s}");
    assert!(s["max_abs_alpha_deg"].as_f64().unwrap() < 5.0);
    r.finish();
}

#[test]
fn a_hang_up_stops_the_host_safely() {
    let r = rig(&["--hangup-after", "0.5"]);
    let (code, s, err) = deploy(&r.pty, &["--controller", "lqr", "--duration", "5", "--sensor-timeout-ms", "1000"]);
    assert_ne!(code, Some(0));
    assert_eq!((s["outcome"].as_str(), s["reason"].as_str()), (Some("fault"), Some("link_lost")), "{s}");
    assert!(err.contains("link to the device was lost"));
    assert_eq!(r.finish()["outcome"], "hung_up");
}

#[test]
fn a_silent_device_stops_the_host_safely() {
    let r = rig(&["--silent-after", "0.5", "--duration", "3"]);
    let (code, s, _) = deploy(&r.pty, &["--controller", "lqr", "--duration", "5"]);
    assert_ne!(code, Some(0));
    assert_eq!((s["outcome"].as_str(), s["reason"].as_str()), (Some("fault"), Some("sensor_timeout")), "{s}");
    let steps = s["steps"].as_u64().unwrap();
    assert!((20..=30).contains(&steps), "{steps}");
    assert_eq!(r.finish()["outcome"], "stopped_by_host", "the host's stop reached the rig");
}

#[test]
fn the_cart_soft_limit_latches_a_stop() {
    let r = rig(&["--fast", "--initial", "0.05,0,0.6,0"]);
    let (code, s, _) = deploy(&r.pty, &["--controller", "lqr", "--duration", "5", "--cart-limit", "0.08"]);
    assert_ne!(code, Some(0));
    assert_eq!((s["outcome"].as_str(), s["reason"].as_str()), (Some("stopped"), Some("cart_limit")), "{s}");
    let rs = r.finish();
    assert_eq!(rs["final_volts"], 0.0);
}

#[test]
fn a_killed_host_trips_the_rig_watchdog() {
    let r = rig(&["--duration", "2", "--watchdog-ms", "100"]);
    let mut host = Command::new(env!("CARGO_BIN_EXE_sip"))
        .args(["deploy", "--port", &r.pty, "--controller", "lqr", "--duration", "10"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(700));
    host.kill().unwrap();
    host.wait().unwrap();
    let rs = r.finish();
    assert_eq!(rs["watchdog_trips"], 1, "{rs}");
    let t = rs["first_watchdog_s"].as_f64().unwrap();
    assert!(t > 0.3 && t < 1.5, "{rs}");
    assert_eq!(rs["final_volts"], 0.0);
}

#[test]
fn bad_input_to_deploy_and_rig() {
    let (code, _, _) = {
        let out = sip(&["deploy", "--port", "/nonexistent/tty", "--controller", "lqr"], "");
        (out.status.code(), (), text(&out.stderr))
    };
    assert_eq!(code, Some(2));
    for (args, needle) in [
        (vec!["deploy", "--port", "/dev/null", "--controller", "mpc"], "invalid value 'mpc'"),
        (vec!["deploy", "--port", "/dev/null", "--controller", "lqr", "--max-volts", "12"], "max_volts"),
        (vec!["deploy", "--port", "/dev/null"], "give exactly one of --weights FILE or --controller NAME"),
        (vec!["deploy", "--port", "/dev/null", "--controller", "lqr", "--controller", "pid"], "exactly one"),
        (vec!["rig", "--pty", "--rate", "0"], "--rate"),
        (vec!["rig", "--pty", "--initial", "1,2"], "--initial"),
        (vec!["rig"], "required"),
        (vec!["rig", "--pty", "--device-cart-limit", "0.5"], "--device-cart-limit"),
        (vec!["rig", "--pty", "--device-angle-limit", "nan"], "--device-angle-limit"),
        (vec!["rig", "--pty", "--standalone-weights", "/nonexistent"], "--standalone-weights"),
        (vec!["rig", "--pty", "--standalone", "lqr", "--standalone-weights", "x"], "cannot be used with"),
        (vec!["rig", "--pty", "--double", "--initial", "0,0.02,0,0"], "--initial"),
        (vec!["rig", "--pty", "--double", "--noise", "0.001,0.001"], "--noise"),
        (vec!["rig", "--pty", "--double", "--standalone", "pid"], "a single-pendulum design"),
        (vec!["rig", "--pty", "--double", "--param", "tc2=-1"], "invalid parameter `tc2`"),
        (vec!["rig", "--pty", "--double", "--param", "lp=-1"], "--param"),
        (vec!["rig", "--pty", "--double", "--param", "l2=0"], "--plant/--param with --double: invalid parameter `l2`"),
        (vec!["rig", "--pty", "--double", "--param", "l3=0.1"], "unknown parameter `l3`"),
        (vec!["rig", "--pty", "--param", "m2=0.1"], "`m2` is the double pendulum's upper link: give --double"),
        (vec!["rig", "--pty", "--double", "--protocol", "1"], "--protocol"),
        (vec!["rig", "--pty", "--protocol", "3"], "--protocol"),
        (vec!["deploy", "--port", "/dev/null", "--double", "--controller", "pid"], "a single-pendulum design"),
        (
            vec!["deploy", "--port", "/dev/null", "--double", "--controller", "lqr", "--task", "swingup"],
            "--task swingup",
        ),
        (vec!["deploy", "--port", "/dev/null", "--double"], "--weights FILE or --controller lqr"),
        (vec!["monitor", "--port", "/nonexistent/tty"], "--port"),
        (vec!["monitor", "--port", "/dev/null", "--duration", "0"], "--duration"),
        (vec!["monitor", "--port", "/dev/null", "--sensor-timeout-ms", "0"], "--sensor-timeout-ms"),
    ] {
        let out = sip(&args, "");
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(text(&out.stderr).contains(needle), "{args:?}: {}", text(&out.stderr));
    }
}

#[test]
fn real_time_at_500_hz() {
    // The rig's duration only bounds it (deploy's Stop ends it): long enough for a busy machine.
    let r = rig(&["--rate", "500", "--duration", "30"]);
    let (code, s, err) =
        deploy(&r.pty, &["--controller", "lqr", "--rate", "500", "--duration", "1", "--sensor-timeout-ms", "1000"]);
    assert_eq!(code, Some(0), "{s} {err}");
    assert_eq!(s["outcome"], "completed", "{s}");
    every_sample_accounted_for(&s, 500);
    assert!(s["max_abs_alpha_deg"].as_f64().unwrap() < 5.0);
    assert_eq!(r.finish()["rate_hz"], 500);
}

/// The host's log of a swing-up: it started hanging (the host adds pi to the encoder's zero)
/// and ended upright (within 10 deg, whole turns allowed) for its last 3 s.
fn assert_swung_up(log: &std::path::Path) {
    let rows = std::fs::read_to_string(log).unwrap();
    let header: Vec<&str> = rows.lines().next().unwrap().split(',').collect();
    let col = header.iter().position(|h| *h == "alpha").unwrap();
    let alphas: Vec<f64> = rows.lines().skip(1).map(|l| l.split(',').nth(col).unwrap().parse().unwrap()).collect();
    assert!((alphas[0] - std::f64::consts::PI).abs() < 0.03, "{}", alphas[0]);
    for a in &alphas[alphas.len() - 150..] {
        assert!(sip_control::swingup::wrap_angle(*a).abs() < 10f64.to_radians(), "alpha {a}");
    }
}

/// Issue 16: the self-erecting pendulum on the virtual rig, end to end over a pty: the device
/// armed hanging (its pendulum encoder reads 0 there), the host in swing-up mode with the energy
/// controller.
#[test]
fn the_energy_controller_swings_the_virtual_rig_up_from_hanging() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("deploy.csv");
    let r = rig(&["--fast", "--task", "swingup", "--duration", "20"]);
    let (code, s, err) = deploy(
        &r.pty,
        &["--task", "swingup", "--controller", "swingup", "--duration", "10", "--log", log.to_str().unwrap()],
    );
    assert_eq!(code, Some(0), "{s} {err}");
    assert_eq!((s["outcome"].as_str(), s["steps"].as_u64()), (Some("completed"), Some(500)), "{s}");
    assert!(s["max_abs_x_m"].as_f64().unwrap() <= 0.35, "{s}");
    assert_swung_up(&log);
    assert_eq!(r.finish()["outcome"], "stopped_by_host");
    // Balance mode would have latched a stop at 20 deg straight away.
    let r = rig(&["--fast", "--task", "swingup", "--duration", "5"]);
    let (code, s, _) = deploy(&r.pty, &["--controller", "swingup", "--duration", "2"]);
    assert_ne!(code, Some(0));
    assert_eq!(s["reason"], "pendulum_limit", "{s}");
    r.finish();
}

/// Issue 16: the learned swing-up policy (a version-2 network of the full angle, the fixture of
/// `train --task swingup --seed 0`) swings the virtual rig up over the pty, through the host's
/// estimator and the safety layer's swing-up mode, inside the cart's soft limit.
#[test]
fn the_learned_policy_swings_the_virtual_rig_up_from_hanging() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("deploy.csv");
    let r = rig(&["--fast", "--task", "swingup", "--duration", "20"]);
    let weights = "tests/fixtures/policy_swingup.json";
    let (code, s, err) = deploy(
        &r.pty,
        &["--task", "swingup", "--weights", weights, "--duration", "10", "--log", log.to_str().unwrap()],
    );
    assert_eq!(code, Some(0), "{s} {err}");
    assert_eq!((s["outcome"].as_str(), s["steps"].as_u64()), (Some("completed"), Some(500)), "{s}");
    assert!(s["max_abs_x_m"].as_f64().unwrap() <= 0.33, "{s}");
    assert_swung_up(&log);
    assert_eq!(r.finish()["outcome"], "stopped_by_host");
}

fn monitor(pty: &str, args: &[&str]) -> (Option<i32>, serde_json::Value, String) {
    let mut a = vec!["monitor", "--port", pty];
    a.extend_from_slice(args);
    let out = sip(&a, "");
    let stdout = text(&out.stdout);
    let last = stdout.lines().last().unwrap_or_else(|| panic!("no output; stderr: {}", text(&out.stderr)));
    (out.status.code(), serde_json::from_str(last).unwrap(), text(&out.stderr))
}

/// Standalone mode: the firmware runs the trained policy itself on the simulated board, and
/// `sip monitor` records its telemetry (CSV and the four-panel plot) through a tap.
#[test]
fn the_firmware_balances_with_the_trained_policy_on_board_and_the_host_records_it() {
    let dir = tempfile::tempdir().unwrap();
    let policy = trained_policy(dir.path());
    let r = rig(&["--standalone-weights", &policy, "--duration", "20", "--tap", "0.4", "--tap-time", "1"]);
    let log = dir.path().join("monitor.csv");
    let plot = dir.path().join("monitor.svg");
    let (code, s, err) =
        monitor(&r.pty, &["--duration", "4", "--log", log.to_str().unwrap(), "--plot", plot.to_str().unwrap()]);
    assert_eq!(code, Some(0), "{s} {err}");
    assert_eq!((s["outcome"].as_str(), s["samples"].as_u64()), (Some("completed"), Some(201)), "{s}");
    assert_eq!(s["missing_samples"], 0);
    assert!(s["max_abs_alpha_deg"].as_f64().unwrap() < 8.0 && s["latched"] == false, "{s}");
    let rows = std::fs::read_to_string(&log).unwrap();
    assert_eq!(rows.lines().count(), 202, "header and 201 frames");
    let volts: Vec<f64> = rows.lines().skip(1).map(|l| l.split(',').nth(6).unwrap().parse().unwrap()).collect();
    assert!(volts.iter().any(|v| v.abs() > 0.05), "the board's own controller drove the motor");
    assert!(std::fs::read_to_string(&plot).unwrap().contains("angle from upright (deg)"));
    let rs = r.finish();
    assert_eq!((rs["outcome"].as_str(), rs["commands"].as_u64()), (Some("stopped_by_host"), Some(0)), "{rs}");
}

/// The firmware's own latched limit stops the board's controller; `monitor` reports the
/// device's fault; a link-mode device is refused by `monitor` (it sends sensor frames).
#[test]
fn the_device_limit_latches_standalone_and_monitor_refuses_a_link_mode_device() {
    // LQR from 0.25 m off centre with a 0.2 m device limit.
    let r = rig(&["--standalone", "lqr", "--initial", "0.25,0,0,0", "--device-cart-limit", "0.2", "--duration", "10"]);
    let (code, s, _) = monitor(&r.pty, &["--duration", "3"]);
    assert_eq!(code, Some(1));
    assert_eq!(s["outcome"], "device_fault", "{s}");
    assert_eq!(s["device_fault"]["code"], "SoftLimit", "{s}");
    let rs = r.finish();
    assert_eq!(rs["latched"], "SoftLimit", "{rs}");
    let r = rig(&["--fast", "--duration", "5"]);
    let (code, s, _) = monitor(&r.pty, &["--duration", "1"]);
    assert_eq!((code, s["outcome"].as_str()), (Some(1), Some("protocol")), "{s}");
    let _ = r.finish();
}

/// `sip rig --serve` keeps serving: two hosts one after the other, a summary line each, then a
/// signal ends it; `sip deploy`'s real-time options and status line; `sip plot` draws the log.
#[test]
fn the_rig_serves_session_after_session_and_deploy_takes_its_realtime_options() {
    let dir = tempfile::tempdir().unwrap();
    let mut r = rig(&["--fast", "--serve", "--duration", "30"]);
    let log = dir.path().join("deploy.csv");
    for k in 0..2 {
        let mut args = vec!["--controller", "lqr", "--duration", "1", "--status", "always", "--rt-priority", "10"];
        if k == 0 {
            args.extend(["--cpu", "0", "--log", log.to_str().unwrap()]);
        }
        let (code, s, err) = deploy(&r.pty, &args);
        assert_eq!((code, s["outcome"].as_str()), (Some(0), Some("completed")), "{s} {err}");
        assert!(err.contains("misses 0"), "the status line: {err}");
        // SCHED_FIFO where this system permits it, else a warning that says why.
        assert!(s["rt_priority"] == 10 || err.contains("SCHED_FIFO priority 10"), "{s} {err}");
        let mut line = String::new();
        r.stdout.read_line(&mut line).unwrap();
        let v: serde_json::Value = serde_json::from_str(&line).unwrap();
        assert_eq!((v["session"].as_u64(), v["outcome"].as_str()), (Some(k + 1), Some("stopped_by_host")), "{v}");
    }
    crate::reliability::kill(&r.child, "TERM");
    let status = r.child.wait().unwrap();
    assert_eq!(status.code(), Some(130));
    // The log of the first session, drawn.
    let svg = dir.path().join("deploy.svg");
    let out = sip(&["plot", "--log", log.to_str().unwrap(), "--out", svg.to_str().unwrap()], "");
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(text(&out.stdout).contains("\"rows\":50"), "{}", text(&out.stdout));
    assert!(std::fs::read_to_string(&svg).unwrap().contains("angle from upright (deg)"));
    for (args, needle) in [
        (vec!["plot", "--log", "/nonexistent.csv", "--out", "x.svg"], "--log"),
        (vec!["deploy", "--port", "/dev/null", "--controller", "lqr", "--rt-priority", "0"], "--rt-priority"),
        (vec!["deploy", "--port", "/dev/null", "--controller", "lqr", "--status", "loud"], "--status"),
    ] {
        let o = sip(&args, "");
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        assert!(text(&o.stderr).contains(needle), "{args:?}: {}", text(&o.stderr));
    }
    let bad = dir.path().join("bad.csv");
    std::fs::write(&bad, "t_s,x,alpha,x_dot,volts\n0,0,nan,0,0\n").unwrap();
    let o = sip(&["plot", "--log", bad.to_str().unwrap(), "--out", dir.path().join("b.svg").to_str().unwrap()], "");
    assert!(o.status.code() == Some(2) && text(&o.stderr).contains("row 2"), "{}", text(&o.stderr));
    assert!(!dir.path().join("b.svg").exists(), "nothing written for a bad log");
}

/// Issue 25.6: `sip check-device` against the virtual rig passes every item, and against each
/// deliberately broken board fails the item that board breaks. Real time (the watchdog and the
/// clock are what is checked), one board at a time, a check about 7 s; the watchdog's window
/// is 400 ms on both ends, so that a host descheduled on a busy machine does not trip it where
/// the check does not mean to.
#[cfg(unix)]
#[test]
fn check_device_passes_the_virtual_rig_and_fails_each_broken_board_on_its_item() {
    let boards: Vec<Option<&str>> =
        std::iter::once(None).chain(sip_firmware::rig::Break::ALL.iter().map(|b| Some(b.name()))).collect();
    for board in boards {
        let mut args = vec!["--serve", "--task", "swingup", "--duration", "120", "--watchdog-ms", "400"];
        if let Some(name) = board {
            args.extend(["--break", name]);
        }
        let mut r = rig(&args);
        let dir = tempfile::tempdir().unwrap();
        let json = dir.path().join("check.json");
        let out =
            sip(&["check-device", "--port", &r.pty, "--watchdog-ms", "400", "--json", json.to_str().unwrap()], "");
        let _ = r.child.kill();
        let _ = r.child.wait();
        let doc: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        let stdout = text(&out.stdout);
        let items = doc["items"].as_array().unwrap();
        assert_eq!(items.len(), sip_hil::conformance::ITEMS.len(), "{stdout}");
        let failed: Vec<&str> =
            items.iter().filter(|i| !i["passed"].as_bool().unwrap()).map(|i| i["name"].as_str().unwrap()).collect();
        match board {
            None => {
                assert_eq!(out.status.code(), Some(0), "{stdout}{}", text(&out.stderr));
                assert!(failed.is_empty(), "{stdout}");
                assert!(doc["stop_acknowledged"].as_bool().unwrap(), "{stdout}");
            }
            Some(name) => {
                assert_eq!(out.status.code(), Some(1), "--break {name}: {stdout}");
                assert!(failed.contains(&name), "--break {name} must fail `{name}`: {stdout}");
                assert!(!failed.contains(&"handshake"), "--break {name}: {stdout}");
                assert!(text(&out.stderr).contains(name), "--break {name}: {}", text(&out.stderr));
            }
        }
    }
}

/// The conformance check holds for the double pendulum's board (protocol version 2, three
/// encoders: `Sensor3` samples) and for a board of protocol version 1 (which refuses version 2's
/// hello and is greeted again in version 1): every item passes on both, and the handshake row
/// says which pendulum and version it met.
#[test]
fn check_device_passes_the_double_pendulums_board_and_a_version_1_board() {
    for (board, seen) in [
        ("--double", "hello of version 2 at 50 Hz, double pendulum"),
        ("--protocol", "hello of version 1 at 50 Hz, single pendulum"),
    ] {
        let mut args = vec!["--serve", "--task", "swingup", "--duration", "120", "--watchdog-ms", "400", board];
        if board == "--protocol" {
            args.push("1");
        }
        let mut r = rig(&args);
        let out = sip(&["check-device", "--port", &r.pty, "--watchdog-ms", "400"], "");
        let _ = r.child.kill();
        let _ = r.child.wait();
        let stdout = text(&out.stdout);
        assert_eq!(out.status.code(), Some(0), "{board}: {stdout}{}", text(&out.stderr));
        assert!(stdout.contains("12 of 12 items pass"), "{board}: {stdout}");
        assert!(stdout.contains(seen), "{board}: {stdout}");
    }
}

/// `sip check-device` on a port where nothing answers: every item fails with the reason, the
/// closing 0 V and Stop are reported as not acknowledged, exit 1.
#[cfg(unix)]
#[test]
fn check_device_on_a_silent_port_fails_every_item_and_says_why() {
    let (_master, slave) = serialport::TTYPort::pair().unwrap();
    let name = serialport::SerialPort::name(&slave).unwrap();
    let out = sip(&["check-device", "--port", &name], "");
    let stdout = text(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{stdout}");
    assert!(stdout.contains("| handshake | FAIL | not run: no hello within 1 s |"), "{stdout}");
    assert!(stdout.contains("| latch | FAIL | not run: no hello within 1 s |"), "{stdout}");
    assert!(stdout.contains("0 of 12 items pass; the last 0 V and Stop were NOT acknowledged"), "{stdout}");
}

/// Issue 29: the double pendulum's learned balance on the virtual rig over a real pty: the
/// device announces its joint encoder (protocol version 2), sends three encoders, and the host
/// runs the 6-input policy through the same loop, safety layer and log.
#[test]
fn a_learned_double_pendulum_policy_balances_the_virtual_double_rig() {
    let dir = tempfile::tempdir().unwrap();
    let stop = std::sync::atomic::AtomicBool::new(false);
    let cfg = sip_train::TrainConfig::preset(sip_train::Preset::Double);
    let out = sip_train::train(&cfg, &stop, &mut |_| {}).unwrap();
    assert!(out.success);
    let policy = dir.path().join("policy.json");
    std::fs::write(&policy, out.policy.to_json()).unwrap();
    let policy_path = policy.to_str().unwrap().to_string();
    let log = dir.path().join("deploy.csv");
    // The rig's encoders read with noise and the motor has play: not the training's nominal plant.
    let r = rig(&["--double", "--fast", "--duration", "20", "--noise", "0.0001,0.001,0.001", "--play", "0.3"]);
    let (code, s, err) = deploy(
        &r.pty,
        &["--double", "--weights", policy.to_str().unwrap(), "--duration", "10", "--log", log.to_str().unwrap()],
    );
    assert_eq!(code, Some(0), "{s} {err}");
    assert_eq!(
        (s["outcome"].as_str(), s["steps"].as_u64(), s["pendulum"].as_str()),
        (Some("completed"), Some(500), Some("double"))
    );
    assert!(s["resolution"]["joint_rad_per_count"].as_f64().unwrap() > 0.0, "{s}");
    assert!(s["max_abs_alpha_deg"].as_f64().unwrap() < 10.0, "{s}");
    let rs = r.finish();
    assert_eq!(rs["outcome"], "stopped_by_host");
    let rows = std::fs::read_to_string(&log).unwrap();
    assert_eq!(rows.lines().count(), 501);
    assert!(
        rows.starts_with("t_s,seq,device_time_us,cart_counts,pendulum_counts,joint_counts,x,alpha1,alpha2,"),
        "{rows:.200}"
    );
    // The joint encoder moved: the links did not stay in line by accident of the wire.
    let joints: std::collections::BTreeSet<&str> = rows.lines().skip(1).map(|l| l.split(',').nth(5).unwrap()).collect();
    assert!(joints.len() > 3, "{joints:?}");
    // The same policy on the board itself (standalone): `sip monitor` reads the pendulum from
    // the device's hello and records its three encoders (`Telemetry3`).
    let r =
        rig(&["--double", "--standalone-weights", &policy_path, "--duration", "20", "--noise", "0.0001,0.001,0.001"]);
    let mlog = dir.path().join("monitor.csv");
    let (code, s, err) = monitor(&r.pty, &["--duration", "3", "--log", mlog.to_str().unwrap()]);
    assert_eq!(code, Some(0), "{s} {err}");
    assert_eq!(
        (s["outcome"].as_str(), s["pendulum"].as_str(), s["missing_samples"].as_u64()),
        (Some("completed"), Some("double"), Some(0)),
        "{s}"
    );
    assert!(s["max_abs_alpha_deg"].as_f64().unwrap() < 10.0 && s["latched"] == false, "{s}");
    let rows = std::fs::read_to_string(&mlog).unwrap();
    assert!(
        rows.starts_with(
            "t_s,seq,x,alpha1,alpha2,x_dot,alpha1_dot,alpha2_dot,volts,cart_counts,pendulum_counts,joint_counts,status"
        ),
        "{rows:.200}"
    );
    assert_eq!(rows.lines().count(), 1 + s["samples"].as_u64().unwrap() as usize);
    let rs = r.finish();
    assert_eq!((rs["outcome"].as_str(), rs["commands"].as_u64()), (Some("stopped_by_host"), Some(0)), "{rs}");
}

/// A device of the other pendulum is refused at the handshake, naming both, before the motor
/// moves (the rig saw no command and took no sample); a device of before the double pendulum
/// (protocol version 1) still runs.
#[test]
fn a_device_of_the_other_pendulum_is_refused_and_an_old_device_still_runs() {
    for (rig_args, deploy_args, needle) in [
        (vec!["--double"], vec![], "the device carries the double pendulum"),
        (vec![], vec!["--double"], "the device carries the single pendulum"),
        (vec!["--protocol", "1"], vec!["--double"], "protocol version 1, announced no joint encoder"),
    ] {
        let mut a = rig_args.clone();
        a.extend(["--fast", "--connect-timeout", "1"]);
        let r = rig(&a);
        let mut d = deploy_args.clone();
        d.extend(["--controller", "lqr", "--duration", "2"]);
        let (code, s, err) = deploy(&r.pty, &d);
        assert_eq!(code, Some(1), "{s} {err}");
        assert_eq!(s["reason"], "handshake", "{s}");
        assert!(s["detail"].as_str().unwrap().contains(needle), "{rig_args:?} {deploy_args:?}: {s}");
        assert!(err.contains(needle), "{err}");
        assert_eq!(s["stop"]["sent"], true, "{s}");
        let rs = r.finish();
        assert_eq!((rs["commands"].as_u64(), rs["samples"].as_u64()), (Some(0), Some(0)), "{rs}");
    }
    let r = rig(&["--protocol", "1", "--fast", "--duration", "5"]);
    let (code, s, err) = deploy(&r.pty, &["--controller", "lqr", "--duration", "2"]);
    assert_eq!(code, Some(0), "{s} {err}");
    assert_eq!((s["outcome"].as_str(), s["steps"].as_u64()), (Some("completed"), Some(100)));
    assert_eq!(r.finish()["outcome"], "stopped_by_host");
}

/// The rig's offsets reach the double pendulum's host loop too: on a virtual double rig whose
/// pivot encoder reads 0.01 rad high and whose amplifier adds 0.4 V, the LQR without the rig's
/// plant file holds the links up with the cart drifted far off centre; with the file (its
/// `[offsets]`), the encoder's offset comes off every reading and the bias off every command,
/// and the cart stays at the centre.
#[test]
fn the_double_pendulums_deploy_takes_the_rigs_offsets_from_its_plant_file() {
    let dir = tempfile::tempdir().unwrap();
    let plant = dir.path().join("rig.toml");
    std::fs::write(
        &plant,
        "format = \"sip-plant\"\nversion = 1\n\n[params]\n\n[offsets]\nalpha_rad = 0.01\nvolts = 0.4\n",
    )
    .unwrap();
    let mut drift = Vec::new();
    for with_file in [false, true] {
        let r = rig(&["--double", "--fast", "--duration", "12", "--alpha-offset", "0.01", "--bias", "0.4"]);
        let log = dir.path().join(format!("deploy-{with_file}.csv"));
        let mut args = vec!["--double", "--controller", "lqr", "--duration", "10", "--log", log.to_str().unwrap()];
        if with_file {
            args.extend(["--plant", plant.to_str().unwrap()]);
        }
        let (code, s, err) = deploy(&r.pty, &args);
        assert_eq!((code, s["outcome"].as_str()), (Some(0), Some("completed")), "{s} {err}");
        r.finish();
        // The cart's mean position over the last 2 s.
        let rows = std::fs::read_to_string(&log).unwrap();
        let xs: Vec<f64> = rows.lines().skip(1).map(|l| l.split(',').nth(6).unwrap().parse().unwrap()).collect();
        drift.push(xs[xs.len() - 100..].iter().sum::<f64>() / 100.0);
    }
    assert!(drift[0].abs() > 0.05, "without the offsets the cart drifts: {drift:?}");
    assert!(drift[1].abs() < 0.01, "with them it stays centred: {drift:?}");
}

/// A lab's own double pendulum, its joint and upper link in the plant file's `[upper]`: on a
/// virtual rig with a short, light upper link (5 cm to its centre of mass, 50 g), the LQR
/// designed on the default upper link loses it within seconds; designed on the file, it
/// balances for the whole run.
#[test]
fn the_double_pendulums_deploy_designs_its_lqr_on_the_plant_files_upper_link() {
    let dir = tempfile::tempdir().unwrap();
    let plant = dir.path().join("short.toml");
    std::fs::write(&plant, "format = \"sip-plant\"\nversion = 1\n\n[upper]\nm2 = 0.05\nl2 = 0.07\n").unwrap();
    let plant = plant.to_str().unwrap();
    let mut outcomes = Vec::new();
    for with_file in [false, true] {
        let r = rig(&["--double", "--plant", plant, "--fast", "--duration", "7"]);
        let mut args = vec!["--double", "--controller", "lqr", "--duration", "5"];
        if with_file {
            args.extend(["--plant", plant]);
        }
        let (_, s, err) = deploy(&r.pty, &args);
        outcomes.push((s["outcome"].as_str().map(str::to_string), s["steps"].as_u64(), err));
        r.finish();
    }
    assert_ne!(outcomes[0].0.as_deref(), Some("completed"), "designed on the default upper link: {outcomes:?}");
    assert!(outcomes[0].1.unwrap() < 200, "{outcomes:?}");
    assert_eq!((outcomes[1].0.as_deref(), outcomes[1].1), (Some("completed"), Some(250)), "{outcomes:?}");
}
