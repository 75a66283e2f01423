//! `sip monitor`: record a device that runs its own controller (the firmware's standalone
//! mode). The host arms it, records every `Telemetry` frame (the sample and the voltage the
//! device chose), and stops it at the end, on a device fault, a lost link, a silent device or a
//! signal. The host sends no commands: the device's own safety layer and latched limits act.

use crate::estimate::{Estimator, EstimatorConfig};
use crate::plant::{Clock, Error as _, ErrorKind, LinkStats, Plant, Sample};
use crate::protocol::{Fault, Telemetry, status};
use crate::serial::SerialPlant;
use crate::{InvalidSetting, check};
use embedded_io::{Read, Write};

/// Half the IP02's track, m: a cart reported beyond it is not on the rig.
const TRACK_HALF_M: f64 = 0.5;

/// Settings of a monitor session.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MonitorConfig {
    /// The device's sample rate, Hz (`1..=20_000`).
    pub rate_hz: u32,
    /// Longest session in device time, s (`0 < v <= 1e7`).
    pub duration_s: f64,
    /// Encoders and the velocity filter of the recorded observations.
    pub estimator: EstimatorConfig,
}

impl MonitorConfig {
    /// Check every setting; the error names the first bad one.
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        check((1..=20_000).contains(&self.rate_hz), "rate_hz", "must be in 1..=20000 Hz")?;
        let d = self.duration_s;
        check(d.is_finite() && d > 0.0 && d <= 1e7, "duration_s", "must be in (0, 1e7] s")
    }
}

/// How a monitor session ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum MonitorOutcome {
    /// The duration ran out.
    Completed,
    /// The device reported a fault (its latched limit, its watchdog, a driver fault).
    DeviceFault,
    /// No telemetry within the sensor timeout.
    SensorTimeout,
    /// The link was lost.
    LinkLost,
    /// The device spoke out of protocol (e.g. it is in link mode).
    Protocol,
    /// Frames kept coming but none advanced the sample number within the sensor timeout.
    StaleTelemetry,
    /// The device said what cannot be: a voltage that is not a number or beyond +-10 V, a cart
    /// off the track.
    Implausible,
    /// The device's latched limit holds its motor at 0 V (it says so in its status).
    Latched,
    /// Stopped by a signal.
    Interrupted,
}

/// One row of `sip monitor --log`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MonitorRow {
    /// Device time, s.
    pub t_s: f64,
    /// The frame.
    pub telemetry: Telemetry,
    /// The observation `[x, alpha, x_dot, alpha_dot]` the host's estimator makes of it.
    pub obs: [f64; 4],
}

impl MonitorRow {
    /// The CSV header of `sip monitor --log`, in the order of [`MonitorRow::record`].
    pub const HEADER: [&'static str; 10] =
        ["t_s", "seq", "x", "alpha", "x_dot", "alpha_dot", "volts", "cart_counts", "pendulum_counts", "status"];

    /// The row's CSV fields.
    #[cfg(feature = "std")]
    pub fn record(&self) -> [std::string::String; 10] {
        use std::string::ToString;
        let t = &self.telemetry;
        [
            std::format!("{:.6}", self.t_s),
            t.seq.to_string(),
            self.obs[0].to_string(),
            self.obs[1].to_string(),
            self.obs[2].to_string(),
            self.obs[3].to_string(),
            t.volts.to_string(),
            t.cart.to_string(),
            t.pendulum.to_string(),
            t.status.to_string(),
        ]
    }
}

/// The summary of a monitor session (the JSON line of `sip monitor`).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct MonitorReport {
    /// How it ended.
    pub outcome: MonitorOutcome,
    /// What happened, for people.
    pub detail: &'static str,
    /// Telemetry frames recorded.
    pub samples: u64,
    /// Sample numbers never received (gaps in `seq`).
    pub missing_samples: u64,
    /// Device time of the last frame, s.
    pub device_time_s: f64,
    /// Largest |alpha| from upright, deg.
    pub max_abs_alpha_deg: f64,
    /// Largest |x|, m.
    pub max_abs_x_m: f64,
    /// RMS of the device's voltage, V.
    pub rms_volts: f64,
    /// Frames at the motor's +-10 V.
    pub saturated: u64,
    /// The device's latched limit held the motor at 0 V in the last frame.
    pub latched: bool,
    /// The device's fault report, if it sent one.
    pub device_fault: Option<Fault>,
    /// Link counters.
    pub link: LinkStats,
}

/// Record the device on `plant` (after [`SerialPlant::connect`]) until `cfg.duration_s` of
/// device time, a fault, a silent device, a lost link or `interrupted()`; then send `Stop`.
pub fn run_monitor<T: Read + Write, K: Clock>(
    plant: &mut SerialPlant<T, K>,
    cfg: &MonitorConfig,
    interrupted: impl Fn() -> bool,
    mut log: impl FnMut(&MonitorRow),
) -> MonitorReport {
    let mut est = Estimator::new(cfg.estimator, 1.0 / cfg.rate_hz.max(1) as f64);
    let mut r = MonitorReport {
        outcome: MonitorOutcome::Completed,
        detail: "the duration ran out",
        samples: 0,
        missing_samples: 0,
        device_time_s: 0.0,
        max_abs_alpha_deg: 0.0,
        max_abs_x_m: 0.0,
        rms_volts: 0.0,
        saturated: 0,
        latched: false,
        device_fault: None,
        link: LinkStats::default(),
    };
    let mut sum_sq = 0.0;
    let mut last_seq: Option<u32> = None;
    let mut last_fresh_us = plant.now_us();
    loop {
        if interrupted() {
            (r.outcome, r.detail) = (MonitorOutcome::Interrupted, "interrupted by a signal");
            break;
        }
        let t = match plant.read_telemetry() {
            Ok(t) => t,
            Err(e) => {
                r.outcome = match e.kind() {
                    ErrorKind::DeviceFault => MonitorOutcome::DeviceFault,
                    ErrorKind::Timeout => MonitorOutcome::SensorTimeout,
                    ErrorKind::Protocol => MonitorOutcome::Protocol,
                    _ => MonitorOutcome::LinkLost,
                };
                r.detail = e.what;
                r.device_fault = plant.last_fault();
                break;
            }
        };
        if let Some(l) = last_seq {
            let ahead = t.seq.wrapping_sub(l);
            if ahead == 0 || ahead > u32::MAX / 2 {
                // Not a new sample: the device repeats itself, or its count went back.
                if plant.now_us().saturating_sub(last_fresh_us) > plant.sensor_timeout_us() {
                    (r.outcome, r.detail) = (
                        MonitorOutcome::StaleTelemetry,
                        "no new sample within the timeout (the sample number stopped)",
                    );
                    break;
                }
                continue;
            }
            r.missing_samples += u64::from(ahead - 1);
        }
        last_seq = Some(t.seq);
        last_fresh_us = plant.now_us();
        let device_time_us = plant.device_time_us().unwrap_or(0);
        let t_s = device_time_us as f64 * 1e-6;
        let sample = Sample {
            seq: t.seq,
            device_time_us,
            cart_counts: t.cart,
            pendulum_counts: t.pendulum,
            joint_counts: None,
            status: t.status,
        };
        let obs = est.update(&sample);
        if !(t.volts.is_finite() && libm::fabsf(t.volts) <= 10.5) {
            (r.outcome, r.detail) =
                (MonitorOutcome::Implausible, "the device reported a voltage beyond +-10 V or not a number");
            break;
        }
        if !(obs[0].is_finite() && libm::fabs(obs[0]) <= TRACK_HALF_M) {
            (r.outcome, r.detail) = (MonitorOutcome::Implausible, "the device reported the cart off the track");
            break;
        }
        r.samples += 1;
        r.device_time_s = t_s;
        let from_upright = libm::fabs(libm::remainder(obs[1], 2.0 * core::f64::consts::PI));
        r.max_abs_alpha_deg = r.max_abs_alpha_deg.max(from_upright.to_degrees());
        r.max_abs_x_m = r.max_abs_x_m.max(libm::fabs(obs[0]));
        sum_sq += (t.volts as f64) * (t.volts as f64);
        r.saturated += u64::from(libm::fabsf(t.volts) >= 9.999);
        r.latched = t.status & status::LATCHED != 0;
        log(&MonitorRow { t_s, telemetry: t, obs });
        if r.latched {
            (r.outcome, r.detail) = (MonitorOutcome::Latched, "the device's latched limit holds the motor at 0 V");
            break;
        }
        if t_s >= cfg.duration_s - 0.5 / cfg.rate_hz.max(1) as f64 {
            break;
        }
    }
    let _ = plant.safe_stop();
    r.rms_volts = if r.samples > 0 { libm::sqrt(sum_sq / r.samples as f64) } else { 0.0 };
    r.link = plant.link_stats();
    r
}
