//! `sip deploy` (the host loop on a serial port) and `sip rig` (the virtual rig): flags into
//! `sip-hil`'s validated configurations, the run, and the report as JSON.

use crate::cli::{CheckDeviceArgs, ControllerArgs, DeployArgs, MonitorArgs, PlotArgs, RigArgs};
use crate::control::{controller, controller_from};
use crate::{CmdResult, Failure, Flag, parse_floats, runtime, signals, usage};
use serde_json::json;
use sip_dynamics::{DisturbanceConfig, EnvConfig, Params, Pendulum, State, Tap, Task};
use sip_firmware::rig::{Faults, Pacing, RigConfig, RigLogRow, run_rig};
use sip_firmware::sim::DeviceConfig;
use sip_firmware::{CoreConfig, Mode};
use sip_hil::control_loop::{LogRow, LoopConfig, Outcome, run as run_loop};
use sip_hil::estimate::EstimatorConfig;
use sip_hil::monitor::{MonitorConfig, MonitorOutcome, MonitorRow, run_monitor};
use sip_hil::plant::StdClock;
use sip_hil::{InvalidSetting, SafetyConfig, SerialConfig, SerialPlant, StopReason};
use sip_train::evaluate::TracePoint;
use sip_train::output::CsvLog;
use std::io::Write;
use std::sync::atomic::Ordering;
use std::time::Duration;

/// The flag behind a field of `sip-hil`'s configurations (or of the plant's, for the rig).
fn flag_of(field: &str) -> &'static str {
    match field {
        "rate_hz" | "device.firmware.rate_hz" | "device.env.dt" | "dt" => "--rate",
        "duration_s" => "--duration",
        "sensor_timeout_s" | "sensor_timeout_us" => "--sensor-timeout-ms",
        "estimator.cutoff_rad_s" => "--cutoff",
        "safety.max_volts" => "--max-volts",
        "safety.slew_v_per_s" => "--slew",
        "safety.cart_limit_m" => "--cart-limit",
        "safety.pendulum_limit_rad" => "--pendulum-limit",
        "safety.cart_speed_limit_m_s" => "--cart-speed-limit",
        "connect_timeout_s" => "--connect-timeout",
        "faults.delay_ms" => "--delay-ms",
        "faults.silent_after_s" => "--silent-after",
        "faults.hangup_after_s" => "--hangup-after",
        "device.firmware.watchdog_s" => "--watchdog-ms",
        "device.firmware.cart_limit_m" => "--device-cart-limit",
        "max_lost_of_64" => "--loss-budget",
        "max_missed_of_64" => "--deadline-budget",
        "device.firmware.angle_limit_rad" => "--device-angle-limit",
        "device.firmware.protocol" => "--protocol",
        "device.position_noise" => "--noise",
        "device.initial" => "--initial",
        "disturbance.tap" => "--tap/--tap-time",
        "disturbance.play" => "--play",
        "test_volts" => "--test-volts",
        "watchdog_s" => "--watchdog-ms",
        "latch_timeout_s" => "--latch-timeout",
        _ => "invalid setting",
    }
}

/// The encoder resolutions a device announced in its hello (m and rad per count: the cart's, the
/// pivot's and, from a double pendulum, the joint's), or why they cannot be used: each must be
/// finite and in (0, 1e-2] (a cart count of at most 1 cm, a pendulum of at least 629 counts per
/// turn).
fn resolution_of(h: &sip_hil::protocol::Hello2) -> Result<(f64, f64, Option<f64>), String> {
    let (c, p) = (h.cart_m_per_count as f64, h.pendulum_rad_per_count as f64);
    let j = (h.pendulum() == Pendulum::Double).then_some(h.joint_rad_per_count as f64);
    let ok = |v: f64| v.is_finite() && v > 0.0 && v <= 1e-2;
    if ok(c) && ok(p) && j.is_none_or(ok) {
        Ok((c, p, j))
    } else {
        Err(format!(
            "the device announced encoder resolutions of {c} m and {p} rad per count{}, which no IP02 has",
            j.map(|j| format!(" (joint {j} rad)")).unwrap_or_default()
        ))
    }
}

/// Whether a device of the hello `h` carries the pendulum a run of `N` states controls; the
/// error names both and the flag that runs the device's.
fn check_pendulum<const N: usize>(h: &sip_hil::protocol::Hello2) -> Result<(), String> {
    let run = if N == 6 { Pendulum::Double } else { Pendulum::Single };
    match (h.pendulum(), run) {
        (a, b) if a == b => Ok(()),
        (Pendulum::Double, _) => Err(format!(
            "the device carries the double pendulum (it announced a joint encoder of {} rad per count); this run \
             is the single pendulum's: `sip deploy --double` runs a double-pendulum controller",
            h.joint_rad_per_count
        )),
        (_, _) => Err(format!(
            "the device carries the single pendulum (its hello, protocol version {}, announced no joint encoder); \
             this run is the double pendulum's: run it without --double",
            h.version
        )),
    }
}

/// A serial port opened for the real-time loop: reads time out after 1 ms (how silence is
/// noticed); an error names `--port`.
fn open_port(path: &str, baud: u32) -> CmdResult<serialport::TTYPort> {
    serialport::new(path, baud)
        .timeout(Duration::from_millis(1))
        .open_native()
        .map_err(|e| usage(format!("--port {path}: {e}")))
}

fn setting(e: InvalidSetting) -> Failure {
    usage(format!("{}: {e}", flag_of(e.field)))
}

/// Run `sip deploy`. The last stdout line is the JSON summary; exit status 0 for `completed`,
/// 130 when stopped by a signal, 1 otherwise.
pub fn deploy(args: DeployArgs, out: &mut dyn Write) -> CmdResult {
    deploy_with(args, None, out)
}

/// [`deploy`], or with `excite` the identification's experiments (`sip excite`, either
/// pendulum's) in place of the controller the flags name.
pub(crate) fn deploy_with(
    args: DeployArgs,
    excite: Option<sip_train::identify::excite::Excite>,
    out: &mut dyn Write,
) -> CmdResult {
    let swing = args.task == Task::SwingUp;
    let cfg = LoopConfig {
        rate_hz: args.rate,
        duration_s: args.duration,
        sensor_timeout_s: args.sensor_timeout_ms as f64 / 1000.0,
        safety: SafetyConfig {
            max_volts: args.max_volts,
            slew_v_per_s: args.slew,
            cart_limit_m: args.cart_limit.unwrap_or(if swing { SafetyConfig::swing_up().cart_limit_m } else { 0.30 }),
            pendulum_limit_rad: args.pendulum_limit.to_radians(),
            swing_up: swing,
            cart_speed_limit_m_s: args.cart_speed_limit,
        },
        estimator: EstimatorConfig {
            cutoff_rad_s: args.cutoff,
            pendulum_zero_rad: if swing { std::f64::consts::PI } else { 0.0 },
            ..EstimatorConfig::default()
        },
        max_lost_of_64: args.loss_budget,
        max_missed_of_64: args.deadline_budget,
    };
    cfg.validate().map_err(setting)?;
    SerialConfig { sensor_timeout_us: args.sensor_timeout_ms * 1000, ..SerialConfig::default() }
        .validate()
        .map_err(setting)?;
    // The double pendulum hangs only for its identification's experiments (`sip excite
    // --double`), which take no controller of the user's.
    if args.double && excite.is_none() {
        if swing {
            return Err(usage(
                "--task swingup with --double: the double pendulum's swing-up runs in simulation only (sip train / sip \
                 eval --double --task swingup); the rig runs its balance",
            ));
        }
        let c = &args.controller;
        if c.weights.len() + c.controller.len() != 1 {
            return Err(usage("--double: give exactly one of --weights FILE or --controller lqr"));
        }
    }
    // The plant file's pendulum: the double pendulum's whole (its cart and lower link, and its
    // `[upper]` or the defaults) with `--double`.
    let (params, double, offsets) = if args.double {
        let (d, offsets) = crate::dip_plant_of("--plant", args.plant.as_deref(), &[])?;
        (d.ip02, Some(d), offsets)
    } else {
        let (p, offsets) = crate::plant_of("--plant", args.plant.as_deref(), &[])?;
        (p, None, offsets)
    };
    // The rig's own offsets, when its plant file has them: the encoder's taken off every
    // reading (the pivot's, for the double pendulum), the amplifier's bias off every command.
    let cfg = LoopConfig {
        estimator: EstimatorConfig {
            pendulum_zero_rad: cfg.estimator.pendulum_zero_rad - offsets.alpha_rad,
            ..cfg.estimator
        },
        ..cfg
    };
    if let Some(ex) = excite {
        let mut ctrl = Unbiased { inner: ex, bias: offsets.volts };
        return match double {
            Some(_) => drive::<6>(&args, &mut ctrl, "excite".into(), cfg, out),
            None => drive::<4>(&args, &mut ctrl, "excite".into(), cfg, out),
        };
    }
    if let Some(design) = double {
        // The LQR is designed on the plant file's double pendulum, as the single pendulum's is
        // on its plant.
        let (ctrl, label, _) =
            crate::control::dip_controllers(&args.controller, &design, cfg.period(), Task::Balance, "--weights")?
                .remove(0);
        let mut ctrl = Unbiased { inner: ctrl, bias: offsets.volts };
        return drive::<6>(&args, &mut ctrl, label, cfg, out);
    }
    let (ctrl, label) = controller(&args.controller, &params, cfg.period(), args.task)?;
    let mut ctrl = Unbiased { inner: ctrl, bias: offsets.volts };
    drive::<4>(&args, &mut ctrl, label, cfg, out)
}

/// A controller whose commands have the amplifier's bias taken off.
struct Unbiased<C> {
    inner: C,
    bias: f64,
}

impl<C: sip_control::Controller<N>, const N: usize> sip_control::Controller<N> for Unbiased<C> {
    fn control(&mut self, obs: &[f64; N]) -> f64 {
        self.inner.control(obs) - self.bias
    }
    fn reset(&mut self) {
        self.inner.reset();
    }
}

/// The real-time loop of `args` with `ctrl` (of the single pendulum's 4 states or the double's
/// 6) over the serial port: the handshake (a device of the other pendulum is refused), the loop,
/// the safe stop, the log and the summary line.
fn drive<const N: usize>(
    args: &DeployArgs,
    ctrl: &mut dyn sip_control::Controller<N>,
    label: String,
    cfg: LoopConfig,
    out: &mut dyn Write,
) -> CmdResult {
    let serial_cfg = SerialConfig { sensor_timeout_us: args.sensor_timeout_ms * 1000, ..SerialConfig::default() };
    // The log's destination is checked (and its temporary file created) before the port opens.
    let mut log = args.log.as_ref().map(|p| CsvLog::create(p, &LogRow::<N>::header()).flag("--log")).transpose()?;
    let port = open_port(&args.port, args.baud)?;
    if let Some(cpu) = args.cpu {
        crate::rt::pin(cpu).map_err(|e| usage(format!("--cpu: {e}")))?;
    }
    let rt_priority = match args.rt_priority {
        Some(p) => match crate::rt::fifo(p) {
            Ok(()) => Some(p),
            Err(e) => {
                crate::note!("warning: --rt-priority: {e}");
                None
            }
        },
        None => None,
    };
    let show_status = match args.status.as_str() {
        "always" => true,
        "never" => false,
        _ => std::io::IsTerminal::is_terminal(&std::io::stderr()),
    };
    let stop = signals::stop_flag();
    let clock = StdClock::default();
    let mut plant = SerialPlant::new(embedded_io_adapters::std::FromStd::new(port), clock, serial_cfg);
    let header = json!({
        "controller": label,
        "rate_hz": args.rate,
        "duration_s": args.duration,
        "rt_priority": rt_priority.filter(|_| crate::rt::is_fifo()),
        "cpu": args.cpu,
    });
    // The device's own encoder resolutions, as it announced them: never assumed.
    // Armed only once the device is known to carry this run's pendulum at usable resolutions.
    let resolution = plant
        .handshake(args.rate)
        .map_err(|e| e.what.to_string())
        .and_then(|h| check_pendulum::<N>(&h).and_then(|()| resolution_of(&h)))
        .and_then(|r| plant.arm().map(|()| r).map_err(|e| e.what.to_string()));
    let (cart_m_per_count, pendulum_rad_per_count, joint) = match resolution {
        Ok(r) => r,
        Err(what) => {
            let _ = sip_hil::Plant::safe_stop(&mut plant);
            let mut v = json!({"outcome": "fault", "reason": "handshake", "detail": what, "steps": 0,
                "stop": plant.stop_report()});
            merge(&mut v, &header);
            writeln!(out, "{v}")?;
            return Err(runtime(format!("handshake with {} failed: {what}", args.port)));
        }
    };
    let joint_rad_per_count = joint.unwrap_or(cfg.estimator.joint_rad_per_count);
    let cfg = LoopConfig {
        estimator: EstimatorConfig { cart_m_per_count, pendulum_rad_per_count, joint_rad_per_count, ..cfg.estimator },
        ..cfg
    };
    let mut header = header;
    let mut resolution = json!({"cart_m_per_count": cart_m_per_count, "pendulum_rad_per_count": pendulum_rad_per_count,
        "from": "device"});
    if let Some(j) = joint {
        resolution["joint_rad_per_count"] = json!(j);
    }
    merge(&mut header, &json!({"resolution": resolution, "pendulum": if N == 6 { "double" } else { "single" }}));
    let report = run_loop(
        &mut plant,
        ctrl,
        &cfg,
        &clock,
        || stop.load(Ordering::SeqCst),
        |r: &LogRow<N>| {
            if let Some(l) = log.as_mut() {
                l.row(r.record());
            }
            // The live status line, five times a second.
            if show_status && u64::from(r.sample.seq) % u64::from((args.rate / 5).max(1)) == 0 {
                crate::status!(
                    "\r  t {:7.2} s   alpha {:+7.2} deg   V {:+6.2}   misses {}   ",
                    r.t_s,
                    r.obs[1].to_degrees(),
                    r.volts,
                    r.deadline_misses
                );
            }
        },
    );
    if show_status {
        crate::note!();
    }
    let mut v = serde_json::to_value(&report)?;
    merge(&mut v, &header);
    // The loop ends with the safe stop (0 V, then Stop); whether the device acknowledged it.
    v["stop"] = json!(plant.stop_report());
    if let (Some(StopReason::DeviceFault), Some(f)) = (report.reason, plant.last_fault()) {
        v["device_fault"] = json!({"code": format!("{:?}", f.code), "seq": f.seq});
    }
    // The summary is printed even when the log cannot be finished (a full disk); then the
    // log's error, as a failure of the run (exit 1), not of its flags.
    let logged =
        log.map(|l| l.finish().map_err(|e| runtime(format!("--log: the log could not be written: {e}")))).transpose();
    writeln!(out, "{v}")?;
    logged?;
    match (report.outcome, report.reason) {
        (Outcome::Completed, _) => Ok(()),
        (_, Some(StopReason::Interrupted)) => Err(Failure::Interrupted),
        (o, r) => Err(runtime(format!("{}: {}", o.name(), r.map(|r| r.describe()).unwrap_or_default()))),
    }
}

fn merge(v: &mut serde_json::Value, extra: &serde_json::Value) {
    if let (Some(o), Some(e)) = (v.as_object_mut(), extra.as_object()) {
        o.extend(e.clone());
    }
}

/// Run `sip rig`.
pub fn rig(args: RigArgs, out: &mut dyn Write) -> CmdResult {
    if !(1..=20_000).contains(&args.rate) {
        return Err(usage("--rate: must be in 1..=20000 Hz"));
    }
    let swing = args.task == Task::SwingUp;
    let initial = match &args.initial {
        Some(_) if args.double => State::default(),
        Some(s) => State::from_array(parse_floats::<4>("--initial", s)?),
        None if swing => State::new(0.0, std::f64::consts::PI - 1f64.to_radians(), 0.0, 0.0),
        None => State::new(0.0, 0.02, 0.0, 0.0),
    };
    let (noise, joint_noise) = match &args.noise {
        Some(s) if args.double => {
            let [c, p, j] = parse_floats::<3>("--noise", s)?;
            ([c, p], j)
        }
        Some(s) => (parse_floats::<2>("--noise", s)?, 0.0),
        None => ([0.0; 2], 0.0),
    };
    let tap = match args.tap {
        Some(d) if d.is_finite() => Some(Tap::Pendulum { time: args.tap_time, delta_alpha_dot: d }),
        Some(_) => return Err(usage("--tap: must be finite")),
        None => None,
    };
    if !(args.tap_time.is_finite() && args.tap_time >= 0.0) {
        return Err(usage("--tap-time: must be finite and >= 0 s"));
    }
    // A plant file's (or `--param`'s) IP02 and pendulum are the double pendulum's cart and
    // lower link, its `[upper]` the joint and upper link, as `sip train --double` reads them.
    let (dip, offsets) = match args.double {
        true => crate::dip_plant_of("--plant", args.plant.as_deref(), &args.params)?,
        false => {
            let (ip02, offsets) = crate::plant_of("--plant", args.plant.as_deref(), &args.params)?;
            (sip_dynamics::dip::DipParams { ip02, ..Default::default() }, offsets)
        }
    };
    let params = dip.ip02;
    let offsets = sip_train::plant::Offsets {
        alpha_rad: args.alpha_offset.unwrap_or(offsets.alpha_rad),
        volts: args.bias.unwrap_or(offsets.volts),
    };
    offsets.validate().map_err(|e| usage(format!("--alpha-offset/--bias: {e}")))?;
    let disturbance = DisturbanceConfig { tap, play: args.play, ..DisturbanceConfig::default() };
    let env =
        EnvConfig { params, dt: crate::period_of_rate("--rate", args.rate)?, disturbance, ..EnvConfig::default() };
    let double = match (args.double, &args.initial) {
        (false, _) => None,
        (true, initial) => Some(sip_firmware::sim::DoubleRig {
            env: sip_dynamics::dip_env::DipEnvConfig { params: dip, disturbance, ..Default::default() },
            initial: match initial {
                Some(s) => sip_dynamics::dip::DipState::from_array(parse_floats::<6>("--initial", s)?),
                // Armed hanging (both links 1 deg from straight down, in line) for the swing-up
                // board's configuration, which `sip check-device` asks for.
                None if swing => {
                    let a = std::f64::consts::PI - 1f64.to_radians();
                    sip_dynamics::dip::DipState { alpha1: a, alpha2: a, ..Default::default() }
                }
                None => sip_firmware::sim::DoubleRig::default().initial,
            },
            joint_noise,
        }),
    };
    let pendulum = if args.double { Pendulum::Double } else { Pendulum::Single };
    let mut cfg = RigConfig {
        device: DeviceConfig {
            env,
            initial,
            position_noise: noise,
            seed: args.seed,
            pwm: Default::default(),
            firmware: CoreConfig {
                rate_hz: args.rate,
                watchdog_s: args.watchdog_ms as f64 / 1000.0,
                encoders: EstimatorConfig {
                    pendulum_zero_rad: if swing { std::f64::consts::PI } else { 0.0 },
                    ..EstimatorConfig::default()
                },
                cart_limit_m: args.device_cart_limit,
                angle_limit_rad: if swing { None } else { Some(args.device_angle_limit.to_radians()) },
                mode: Mode::Link,
                pendulum,
                protocol: args.protocol,
            },
            alpha_offset_rad: offsets.alpha_rad,
            volts_bias: offsets.volts,
            double,
        },
        pacing: if args.fast { Pacing::LockStep } else { Pacing::RealTime },
        duration_s: args.duration,
        connect_timeout_s: args.connect_timeout,
        faults: Faults {
            drop_every: args.drop_every,
            corrupt_every: args.corrupt_every,
            delay_every: args.delay_every,
            delay_ms: args.delay_ms,
            silent_after_s: args.silent_after,
            hangup_after_s: args.hangup_after,
            broken: args.broken,
        },
    };
    let standalone = ControllerArgs {
        weights: args.standalone_weights.iter().cloned().collect(),
        controller: args.standalone.into_iter().collect(),
        ..ControllerArgs::default()
    };
    // The board's own controller: the single pendulum's (any classical design or policy) or the
    // double's (its LQR or a double-pendulum policy).
    let dt = crate::period_of_rate("--rate", args.rate)?;
    let single =
        || controller_from(&standalone, &Params::default(), dt, args.task, "--standalone-weights").map(|c| c.0);
    let board_design = sip_dynamics::dip::DipParams::default();
    let double = || {
        crate::control::dip_controllers(&standalone, &board_design, dt, Task::Balance, "--standalone-weights")
            .map(|mut c| c.remove(0).0)
    };
    let on_board = !(standalone.weights.is_empty() && standalone.controller.is_empty());
    // Built once here to check the flags before anything opens; each session builds its own.
    if on_board {
        let safety = if swing { SafetyConfig::swing_up() } else { SafetyConfig::default() };
        cfg.device.firmware.mode = Mode::Standalone(safety);
        if args.double {
            double()?;
        } else {
            single()?;
        }
    }
    // Every setting and the log's destination are checked before anything is opened.
    cfg.validate().map_err(setting)?;
    let mut log =
        args.log.as_ref().map(|p| CsvLog::create(p, &RigLogRow::header(pendulum)).flag("--log")).transpose()?;
    let (mut link, _slave) = if args.pty {
        let (master, slave) = serialport::TTYPort::pair().map_err(|e| runtime(format!("--pty: {e}")))?;
        let name = serialport::SerialPort::name(&slave).unwrap_or_default();
        writeln!(out, "PTY {name}")?;
        out.flush()?;
        (master, Some(slave))
    } else {
        let path = args.port.clone().unwrap_or_default();
        let port = open_port(&path, args.baud)?;
        (port, None)
    };
    let stop = signals::stop_flag();
    let interrupted = || stop.load(Ordering::SeqCst);
    let mut session = 0u64;
    let outcome = loop {
        session += 1;
        let write_log = |r: &RigLogRow| {
            if let Some(l) = log.as_mut() {
                l.row(r.record());
            }
        };
        // Each session's board starts afresh: its own controller, from the same settings.
        let report = match (on_board, args.double) {
            (true, false) => run_rig(&mut link, &cfg, single()?, &interrupted, write_log),
            (true, true) => run_rig(&mut link, &cfg, double()?, &interrupted, write_log),
            (false, _) => {
                run_rig::<_, _, 4>(&mut link, &cfg, sip_firmware::core::HostControls, &interrupted, write_log)
            }
        }
        .map_err(runtime)?;
        let mut v = serde_json::to_value(&report)?;
        merge(&mut v, &json!({"rate_hz": args.rate, "realtime": !args.fast}));
        if args.serve {
            merge(&mut v, &json!({"session": session}));
        }
        use sip_firmware::rig::RigOutcome;
        let again = args.serve
            && matches!(report.outcome, RigOutcome::StoppedByHost | RigOutcome::HostSilent | RigOutcome::Completed);
        if !(args.serve && report.outcome == RigOutcome::HostSilent) {
            writeln!(out, "{v}")?;
            out.flush()?;
        }
        if !again {
            break report.outcome;
        }
    };
    // The host reads the acknowledgement of its Stop from the pseudo-terminal's buffer, which
    // the kernel discards when this end closes: give it a moment first.
    if outcome == sip_firmware::rig::RigOutcome::StoppedByHost {
        std::thread::sleep(Duration::from_millis(200));
    }
    drop(link);
    let logged = log.map(|l| l.finish().flag("--log")).transpose();
    logged?;
    if outcome == sip_firmware::rig::RigOutcome::Interrupted {
        return Err(Failure::Interrupted);
    }
    Ok(())
}

/// Run `sip monitor`. The last stdout line is the JSON summary; exit status 0 for `completed`,
/// 130 when stopped by a signal, 1 otherwise.
pub fn monitor(args: MonitorArgs, out: &mut dyn Write) -> CmdResult {
    let swing = args.task == Task::SwingUp;
    let cfg = MonitorConfig {
        rate_hz: args.rate,
        duration_s: args.duration,
        estimator: EstimatorConfig {
            pendulum_zero_rad: if swing { std::f64::consts::PI } else { 0.0 },
            ..EstimatorConfig::default()
        },
    };
    cfg.validate().map_err(setting)?;
    let serial_cfg = SerialConfig { sensor_timeout_us: args.sensor_timeout_ms * 1000, ..SerialConfig::default() };
    serial_cfg.validate().map_err(setting)?;
    // The log's and the plot's destinations are checked (their temporary files made) before the
    // port opens; the log's columns are those of the pendulum the device announces.
    let log = args.log.as_ref().map(|p| CsvLog::open(p).flag("--log")).transpose()?;
    let plot = args.plot.as_ref().map(|p| sip_train::output::PendingFile::new(p).flag("--plot")).transpose()?;
    let port = open_port(&args.port, args.baud)?;
    let mut plant = SerialPlant::new(embedded_io_adapters::std::FromStd::new(port), StdClock::default(), serial_cfg);
    let (hello, (cart_m_per_count, pendulum_rad_per_count, joint)) =
        match plant.handshake(args.rate).map_err(|e| e.what.to_string()).and_then(|h| Ok((h, resolution_of(&h)?))) {
            Ok(r) => r,
            Err(what) => {
                let _ = sip_hil::Plant::safe_stop(&mut plant);
                writeln!(out, "{}", json!({"outcome": "fault", "reason": "handshake", "detail": what, "samples": 0}))?;
                return Err(runtime(format!("handshake with {} failed: {what}", args.port)));
            }
        };
    // Armed only once the device is known to carry a pendulum this recording can read.
    if hello.pendulum() == Pendulum::Double && swing {
        let _ = sip_hil::Plant::safe_stop(&mut plant);
        return Err(usage(
            "--task swingup: the device carries the double pendulum, whose swing-up runs in simulation only; the rig \
             runs its balance",
        ));
    }
    if let Err(e) = plant.arm() {
        let _ = sip_hil::Plant::safe_stop(&mut plant);
        return Err(runtime(format!("{}: {}", args.port, e.what)));
    }
    // The device's own resolutions, as it announced them.
    let cfg = MonitorConfig {
        estimator: EstimatorConfig {
            cart_m_per_count,
            pendulum_rad_per_count,
            joint_rad_per_count: joint.unwrap_or(cfg.estimator.joint_rad_per_count),
            ..cfg.estimator
        },
        ..cfg
    };
    let session = MonitorSession { plant: &mut plant, cfg, log, plot, stop: signals::stop_flag() };
    let (report, logged, plotted) = match hello.pendulum() {
        Pendulum::Single => session.run::<4>(),
        Pendulum::Double => session.run::<6>(),
    };
    let mut v = serde_json::to_value(&report)?;
    merge(
        &mut v,
        &json!({"rate_hz": args.rate, "duration_s": args.duration, "stop": plant.stop_report(),
            "pendulum": hello.pendulum().name()}),
    );
    writeln!(out, "{v}")?;
    logged?;
    plotted?;
    match report.outcome {
        MonitorOutcome::Completed => Ok(()),
        MonitorOutcome::Interrupted => Err(Failure::Interrupted),
        o => Err(runtime(format!("{o:?}: {}", report.detail))),
    }
}

/// One `sip monitor` recording, for the pendulum of `N` states the device announced.
struct MonitorSession<'a> {
    plant: &'a mut SerialPlant<embedded_io_adapters::std::FromStd<serialport::TTYPort>, StdClock>,
    cfg: MonitorConfig,
    log: Option<CsvLog>,
    plot: Option<sip_train::output::PendingFile>,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
}

impl MonitorSession<'_> {
    /// The recording, then the log and the plot written (their errors returned beside the
    /// report, which is printed whatever they are). The plot shows the cart and the (lower) link.
    fn run<const N: usize>(self) -> (sip_hil::monitor::MonitorReport, CmdResult, CmdResult) {
        let mut log = self.log;
        if let Some(l) = log.as_mut() {
            l.header(&MonitorRow::<N>::header());
        }
        let mut trace = Vec::new();
        let want_plot = self.plot.is_some();
        let stop = self.stop;
        let report = run_monitor(
            self.plant,
            &self.cfg,
            || stop.load(Ordering::SeqCst),
            |r: &MonitorRow<N>| {
                if let Some(l) = log.as_mut() {
                    l.row(r.record());
                }
                if want_plot {
                    // [x, alpha, x_dot, alpha_dot]: the double pendulum's lower link.
                    let o = &r.obs;
                    let state = State::new(o[0], o[1], o[N / 2], o[N / 2 + 1]);
                    trace.push(TracePoint::new(state, r.t_s, r.volts as f64));
                }
            },
        );
        let logged = log.map(|l| l.finish().flag("--log")).transpose().map(|_| ());
        let plotted = self
            .plot
            .map(|f| {
                let svg = sip_train::report::rollout_svg(&[("device", &trace)]).flag("--plot")?;
                f.write(svg.as_bytes()).flag("--plot")
            })
            .transpose()
            .map(|_| ());
        (report, logged, plotted)
    }
}

/// Run `sip check-device`: every item of the conformance check as a table, the JSON with
/// `--json`; exit status 0 when every item passes, 130 when stopped by a signal (after 0 V and
/// Stop), 1 otherwise.
pub fn check_device(args: CheckDeviceArgs, out: &mut dyn Write) -> CmdResult {
    use sip_hil::conformance::{CheckConfig, check_device as run_check};
    let cfg = CheckConfig {
        rate_hz: args.rate,
        watchdog_s: args.watchdog_ms as f64 / 1e3,
        test_volts: args.test_volts,
        latch_timeout_s: args.latch_timeout,
        ..CheckConfig::default()
    };
    cfg.validate().map_err(setting)?;
    let json_file = args.json.as_ref().map(|p| sip_train::output::PendingFile::new(p).flag("--json")).transpose()?;
    let port = open_port(&args.port, args.baud)?;
    let stop = signals::stop_flag();
    let report = run_check(embedded_io_adapters::std::FromStd::new(port), &StdClock::default(), &cfg, &|| {
        stop.load(Ordering::SeqCst)
    });
    writeln!(out, "| item | result | seen |\n|---|---|---|")?;
    for i in &report.items {
        writeln!(out, "| {} | {} | {} |", i.name, if i.passed { "pass" } else { "FAIL" }, i.seen)?;
    }
    let passed = report.items.iter().filter(|i| i.passed).count();
    writeln!(
        out,
        "{passed} of {} items pass; the last 0 V and Stop {}",
        report.items.len(),
        if report.stop_acknowledged { "were acknowledged" } else { "were NOT acknowledged" }
    )?;
    if let Some(f) = json_file {
        f.write((serde_json::to_string_pretty(&report)? + "\n").as_bytes()).flag("--json")?;
    }
    if report.interrupted {
        Err(Failure::Interrupted)
    } else if report.passed() {
        Ok(())
    } else {
        let failed: Vec<&str> = report.items.iter().filter(|i| !i.passed).map(|i| i.name).collect();
        Err(runtime(format!("the device failed {}", failed.join(", "))))
    }
}

/// Run `sip plot`: a CSV log drawn in the paper's four-panel layout.
pub fn plot(args: PlotArgs, out: &mut dyn Write) -> CmdResult {
    let dest = sip_train::output::PendingFile::new(&args.out).flag("--out")?;
    let text = sip_train::output::read_text(&args.log, 1 << 30).flag("--log")?;
    let mut rd = csv::Reader::from_reader(text.as_bytes());
    let header = rd.headers().map_err(|e| usage(format!("--log {}: {e}", args.log)))?.clone();
    let col = |name: &str| {
        header.iter().position(|h| h == name).ok_or_else(|| {
            usage(format!("--log {}: no `{name}` column (a deploy, monitor or rig log has one)", args.log))
        })
    };
    // The voltage: `command_v` in a deploy log, `volts` in monitor and rig logs.
    let v = match header.iter().position(|h| h == "command_v") {
        Some(j) => j,
        None => col("volts")?,
    };
    // A double pendulum's log: its lower link in the angle's panel.
    let double = !header.iter().any(|h| h == "alpha") && header.iter().any(|h| h == "alpha1");
    let (t, x, a, xd) = (col("t_s")?, col("x")?, col(if double { "alpha1" } else { "alpha" })?, col("x_dot")?);
    let mut trace = Vec::new();
    for (i, rec) in rd.records().enumerate() {
        let rec = rec.map_err(|e| usage(format!("--log {}: row {}: {e}", args.log, i + 2)))?;
        let num = |j: usize| -> CmdResult<f64> {
            let f = rec.get(j).unwrap_or("");
            f.parse::<f64>().ok().filter(|v| v.is_finite()).ok_or_else(|| {
                usage(format!("--log {}: row {}: `{f}` in `{}` is not a finite number", args.log, i + 2, &header[j]))
            })
        };
        let state = State::new(num(x)?, num(a)?, num(xd)?, 0.0);
        trace.push(TracePoint::new(state, num(t)?, num(v)?));
    }
    if trace.is_empty() {
        return Err(usage(format!("--log {}: no rows", args.log)));
    }
    // A deploy log holds what the host knew: the encoders' positions and its filtered
    // velocities, not the true state (a rig log's `x`, `alpha` are the simulation's own).
    let deploy_log = header.iter().any(|h| h == "command_v");
    let title = args
        .title
        .clone()
        .unwrap_or_else(|| if deploy_log { format!("{} (the host's estimates)", args.log) } else { args.log.clone() });
    let title = if double { format!("{title}, lower link") } else { title };
    let svg = sip_train::report::rollout_svg(&[(title.as_str(), &trace)]).flag("--out")?;
    dest.write(svg.as_bytes()).flag("--out")?;
    if args.out != "-" {
        let what = if deploy_log {
            "the host's estimates (encoder positions, filtered velocities)"
        } else {
            "the log's state"
        };
        writeln!(out, "{}", json!({"rows": trace.len(), "out": args.out, "drawn": what}))?;
    }
    Ok(())
}
