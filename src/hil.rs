//! `sip deploy` (the host loop on a serial port) and `sip rig` (the virtual rig).

use crate::cli::{DeployArgs, RigArgs};
use crate::control::{classical, policy_controller};
use crate::{CmdResult, Failure, parse_floats, usage};
use serde_json::json;
use sip_dynamics::{DisturbanceConfig, EnvConfig, State, Tap};
use sip_hil::control_loop::{LogRow, LoopConfig, Outcome, run as run_loop};
use sip_hil::estimate::EstimatorConfig;
use sip_hil::plant::StdClock;
use sip_hil::rig::{Faults, RigConfig, RigLogRow, run_rig};
use sip_hil::{DeviceConfig, SafetyConfig, SerialConfig, SerialPlant};
use std::io::Write;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

fn runtime(e: impl std::fmt::Display) -> Failure {
    Failure::Runtime(anyhow::anyhow!("{e}"))
}

/// A CSV file written to a temporary file beside its path and renamed into place at the end.
struct AtomicCsv {
    writer: csv::Writer<tempfile::NamedTempFile>,
    path: std::path::PathBuf,
}

impl AtomicCsv {
    fn create(path: &str, flag: &str, header: &[&str]) -> CmdResult<Self> {
        let p = Path::new(path);
        let tmp = sip_policy::file::temp_file_beside(p).map_err(|e| usage(format!("{flag} {path}: {e}")))?;
        let mut writer = csv::Writer::from_writer(tmp);
        writer.write_record(header).map_err(runtime)?;
        Ok(Self { writer, path: p.to_path_buf() })
    }

    fn row(&mut self, fields: &[String]) {
        let _ = self.writer.write_record(fields);
    }

    fn finish(self) -> CmdResult {
        let tmp = self.writer.into_inner().map_err(|e| runtime(e.error()))?;
        tmp.as_file().sync_all().map_err(runtime)?;
        tmp.persist(&self.path).map_err(|e| runtime(e.error))?;
        Ok(())
    }
}

/// Run `sip deploy`. The last stdout line is the JSON summary; exit status 0 only for
/// `completed`.
pub fn deploy(args: DeployArgs, out: &mut dyn Write) -> CmdResult {
    let rate = args.rate as f64;
    let cfg = LoopConfig {
        rate_hz: rate,
        duration_s: args.duration,
        safety: SafetyConfig {
            max_volts: args.max_volts,
            slew_v_per_s: args.slew,
            cart_limit_m: args.cart_limit,
            pendulum_limit_rad: args.pendulum_limit.to_radians(),
        },
        estimator: EstimatorConfig { cutoff_rad_s: args.cutoff, ..EstimatorConfig::default() },
    };
    cfg.validate().map_err(|f| usage(format!("invalid setting: {f}")))?;
    if args.duration > 1e7 {
        return Err(usage("--duration: at most 1e7 s"));
    }
    if args.sensor_timeout_ms == 0 {
        return Err(usage("--sensor-timeout-ms: must be > 0"));
    }
    let (mut ctrl, label) = match (&args.weights, &args.controller) {
        (Some(p), None) => (policy_controller(p)?, format!("policy {p}")),
        (None, Some(n)) => (classical(n, &sip_dynamics::Params::default(), 1.0 / rate)?, n.clone()),
        _ => return Err(usage("give exactly one of --weights FILE or --controller NAME")),
    };
    let mut log = match &args.log {
        Some(p) => Some(AtomicCsv::create(
            p,
            "--log",
            &[
                "t_s",
                "seq",
                "device_time_us",
                "cart_counts",
                "pendulum_counts",
                "x",
                "alpha",
                "x_dot",
                "alpha_dot",
                "requested_v",
                "command_v",
                "status",
                "latency_us",
            ],
        )?),
        None => None,
    };
    let port = serialport::new(&args.port, args.baud)
        .timeout(Duration::from_millis(1))
        .open_native()
        .map_err(|e| usage(format!("--port {}: {e}", args.port)))?;
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        let _ = ctrlc::set_handler(move || stop.store(true, Ordering::SeqCst));
    }
    let clock = StdClock::default();
    let serial_cfg = SerialConfig {
        sensor_timeout_us: args.sensor_timeout_ms * 1000,
        handshake_timeout_us: 3_000_000,
        rate_hz: args.rate,
    };
    let mut plant = SerialPlant::new(embedded_io_adapters::std::FromStd::new(port), clock, serial_cfg);
    let summary = |outcome: &str, reason: Option<&str>, extra: serde_json::Value| {
        let mut v = json!({"outcome": outcome, "reason": reason, "controller": label, "rate_hz": args.rate});
        if let (Some(o), Some(e)) = (v.as_object_mut(), extra.as_object()) {
            o.extend(e.clone());
        }
        v
    };
    if let Err(e) = plant.connect() {
        let _ = sip_hil::Plant::safe_stop(&mut plant);
        let v = summary("fault", Some(e.what), json!({"steps": 0}));
        writeln!(out, "{v}").map_err(runtime)?;
        return Err(runtime(format!("handshake with {} failed: {}", args.port, e.what)));
    }
    let report = run_loop(
        &mut plant,
        &mut ctrl,
        &cfg,
        &clock,
        || stop.load(Ordering::SeqCst),
        |r: &LogRow| {
            if let Some(l) = log.as_mut() {
                let s = &r.sample;
                l.row(&[
                    format!("{:.6}", r.t_s),
                    s.seq.to_string(),
                    s.device_time_us.to_string(),
                    s.cart_counts.to_string(),
                    s.pendulum_counts.to_string(),
                    r.obs[0].to_string(),
                    r.obs[1].to_string(),
                    r.obs[2].to_string(),
                    r.obs[3].to_string(),
                    r.requested.to_string(),
                    r.volts.to_string(),
                    s.status.to_string(),
                    r.latency_us.to_string(),
                ]);
            }
        },
    );
    let stats = plant.decoder_stats();
    let reason = report.reason.map(|r| match (r, plant.last_fault()) {
        (sip_hil::StopReason::DeviceFault, Some(f)) => format!("device fault: {:?} at sample {}", f.code, f.seq),
        _ => r.name().to_string(),
    });
    let v = summary(
        report.outcome.name(),
        reason.as_deref(),
        json!({
            "steps": report.steps,
            "deadline_misses": report.deadline_misses,
            "crc_errors": stats.crc_errors,
            "resyncs": stats.resyncs,
            "stale_frames": report.stale_frames + plant.skipped_samples(),
            // Gaps the loop saw, less the samples the plant skipped on purpose (counted as stale).
            "dropped_frames": report.dropped_frames.saturating_sub(plant.skipped_samples()),
            "non_finite_commands": report.non_finite_commands,
            "max_abs_alpha_deg": report.max_abs_alpha_deg,
            "max_abs_x_m": report.max_abs_x_m,
            "loop_latency_us": {"p50": report.latency.p50, "p99": report.latency.p99, "max": report.latency.max},
            "duration_s": args.duration,
        }),
    );
    if let Some(l) = log {
        l.finish()?;
    }
    writeln!(out, "{v}").map_err(runtime)?;
    match report.outcome {
        Outcome::Completed => Ok(()),
        _ => Err(runtime(format!("{}: {}", report.outcome.name(), reason.unwrap_or_default()))),
    }
}

/// Run `sip rig`.
pub fn rig(args: RigArgs, out: &mut dyn Write) -> CmdResult {
    if args.rate == 0 || args.rate > 20_000 {
        return Err(usage("--rate: must be in 1..=20000 Hz"));
    }
    let initial = State::from_array(parse_floats::<4>("--initial", &args.initial)?);
    let noise = match &args.noise {
        Some(s) => parse_floats::<2>("--noise", s)?,
        None => [0.0; 2],
    };
    if noise.iter().any(|v| *v < 0.0) {
        return Err(usage("--noise: standard deviations must be >= 0"));
    }
    let positive = |flag: &str, v: f64| {
        if v.is_finite() && v > 0.0 { Ok(v) } else { Err(usage(format!("{flag}: must be finite and > 0"))) }
    };
    // Bounded so that every time computed from them fits a `Duration`.
    let bounded = |flag: &str, v: f64, max: f64| {
        positive(flag, v)?;
        if v <= max { Ok(v) } else { Err(usage(format!("{flag}: at most {max} s"))) }
    };
    bounded("--duration", args.duration, 1e7)?;
    bounded("--connect-timeout", args.connect_timeout, 1e6)?;
    for (flag, v) in [("--silent-after", args.silent_after), ("--hangup-after", args.hangup_after)] {
        if let Some(v) = v {
            if !(v.is_finite() && v >= 0.0) {
                return Err(usage(format!("{flag}: must be finite and >= 0")));
            }
        }
    }
    if args.delay_ms > 60_000 {
        return Err(usage("--delay-ms: at most 60000"));
    }
    if args.watchdog_ms == 0 {
        return Err(usage("--watchdog-ms: must be > 0"));
    }
    let tap = match args.tap {
        Some(d) if d.is_finite() => Some(Tap::Pendulum { time: args.tap_time, delta_alpha_dot: d }),
        Some(_) => return Err(usage("--tap: must be finite")),
        None => None,
    };
    let env = EnvConfig {
        dt: 1.0 / args.rate as f64,
        disturbance: DisturbanceConfig { tap, play: args.play, ..DisturbanceConfig::default() },
        ..EnvConfig::default()
    };
    let cfg = RigConfig {
        device: DeviceConfig {
            env,
            initial,
            position_noise: noise,
            watchdog_s: args.watchdog_ms as f64 / 1000.0,
            seed: args.seed,
        },
        realtime: !args.fast,
        duration_s: args.duration,
        connect_timeout_s: args.connect_timeout,
        faults: Faults {
            drop_every: args.drop_every,
            corrupt_every: args.corrupt_every,
            delay_every: args.delay_every,
            delay_ms: args.delay_ms,
            silent_after_s: args.silent_after,
            hangup_after_s: args.hangup_after,
        },
    };
    // Check the device settings before opening anything.
    sip_hil::Device::new(cfg.device).map_err(|e| usage(format!("invalid rig settings: {e}")))?;
    let mut log = match &args.log {
        Some(p) => Some(AtomicCsv::create(
            p,
            "--log",
            &["t_s", "seq", "x", "alpha", "x_dot", "alpha_dot", "volts", "cart_counts", "pendulum_counts", "status"],
        )?),
        None => None,
    };
    let (mut link, _slave) = if args.pty {
        let (master, slave) = serialport::TTYPort::pair().map_err(|e| runtime(format!("--pty: {e}")))?;
        let name = serialport::SerialPort::name(&slave).unwrap_or_default();
        writeln!(out, "PTY {name}").map_err(runtime)?;
        out.flush().map_err(runtime)?;
        (master, Some(slave))
    } else {
        let path = args.port.clone().unwrap_or_default();
        let port = serialport::new(&path, args.baud)
            .timeout(Duration::from_millis(1))
            .open_native()
            .map_err(|e| usage(format!("--port {path}: {e}")))?;
        (port, None)
    };
    let report = run_rig(&mut link, &cfg, |r: &RigLogRow| {
        if let Some(l) = log.as_mut() {
            let s = r.state;
            l.row(&[
                format!("{:.6}", r.t_s),
                r.seq.to_string(),
                s.x.to_string(),
                s.alpha.to_string(),
                s.x_dot.to_string(),
                s.alpha_dot.to_string(),
                r.volts.to_string(),
                r.sample.cart_counts.to_string(),
                r.sample.pendulum_counts.to_string(),
                r.sample.status.to_string(),
            ]);
        }
    })
    .map_err(runtime)?;
    drop(link);
    if let Some(l) = log {
        l.finish()?;
    }
    let v = json!({
        "outcome": report.outcome,
        "samples": report.samples,
        "commands": report.commands,
        "late_commands": report.late_commands,
        "watchdog_trips": report.watchdog_trips,
        "first_watchdog_s": report.first_watchdog_s,
        "crc_errors": report.decoder.crc_errors,
        "resyncs": report.decoder.resyncs,
        "max_abs_alpha_deg": report.max_abs_alpha_deg,
        "max_abs_x_m": report.max_abs_x_m,
        "final_volts": report.final_volts,
        "max_wake_late_us": report.max_wake_late_us,
        "rate_hz": args.rate,
        "realtime": !args.fast,
    });
    writeln!(out, "{v}").map_err(runtime)?;
    Ok(())
}
