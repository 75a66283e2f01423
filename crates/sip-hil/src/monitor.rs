//! `sip monitor`: record a device that runs its own controller (the firmware's standalone
//! mode). The host arms it, records every `Telemetry` frame (the sample and the voltage the
//! device chose), and stops it at the end, on a device fault, a lost link, a silent device or a
//! signal. The host sends no commands: the device's own safety layer and latched limits act.

use crate::estimate::{Estimator, EstimatorConfig};
use crate::plant::{Clock, Error as _, ErrorKind, LinkStats, Plant, Sample};
use crate::protocol::{Fault, status};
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

/// One row of `sip monitor --log`, of the pendulum whose state has `N` entries (4 or 6).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MonitorRow<const N: usize = 4> {
    /// Device time, s.
    pub t_s: f64,
    /// The sample the frame carries (device time unwrapped; the joint's counts from a double
    /// pendulum).
    pub sample: Sample,
    /// The voltage the device chose for it, V.
    pub volts: f32,
    /// The observation the host's estimator makes of it: `[x, alpha, x_dot, alpha_dot]`, or the
    /// double pendulum's `[x, alpha1, alpha2, x_dot, alpha1_dot, alpha2_dot]`.
    pub obs: [f64; N],
}

impl<const N: usize> MonitorRow<N> {
    /// The CSV header of `sip monitor --log`, in the order of [`MonitorRow::record`].
    #[cfg(feature = "std")]
    pub fn header() -> std::vec::Vec<&'static str> {
        sip_link::log::state_header(sip_dynamics::Pendulum::of_state_len(N).unwrap_or_default())
    }

    /// The row's CSV fields.
    #[cfg(feature = "std")]
    pub fn record(&self) -> std::vec::Vec<std::string::String> {
        sip_link::log::state_record(self.t_s, &self.obs, &self.volts, &self.sample)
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
/// `N` is the device's pendulum's state (4, or 6 for the double pendulum its hello announced).
pub fn run_monitor<T: Read + Write, K: Clock, const N: usize>(
    plant: &mut SerialPlant<T, K>,
    cfg: &MonitorConfig,
    interrupted: impl Fn() -> bool,
    mut log: impl FnMut(&MonitorRow<N>),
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
        let (t, volts) = match plant.read_telemetry() {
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
        let t_s = t.device_time_us as f64 * 1e-6;
        let obs: [f64; N] = est.observe(&t);
        if !(volts.is_finite() && libm::fabsf(volts) <= 10.5) {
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
        // The largest tilt from upright of any link.
        let from_upright = |a: f64| libm::fabs(libm::remainder(a, 2.0 * core::f64::consts::PI));
        let tilt = obs[1..N / 2].iter().fold(0.0f64, |m, a| m.max(from_upright(*a)));
        r.max_abs_alpha_deg = r.max_abs_alpha_deg.max(tilt.to_degrees());
        r.max_abs_x_m = r.max_abs_x_m.max(libm::fabs(obs[0]));
        sum_sq += (volts as f64) * (volts as f64);
        r.saturated += u64::from(libm::fabsf(volts) >= 9.999);
        r.latched = t.status & status::LATCHED != 0;
        log(&MonitorRow { t_s, sample: t, volts, obs });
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
