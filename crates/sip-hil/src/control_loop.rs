//! The real-time control loop, generic over the [`Plant`], the [`Controller`] and the
//! [`Clock`]: one iteration per sensor sample.
//!
//! ```text
//! sample = plant.read_sample()          // blocks: the device's clock paces the loop
//! (fresh?, consistent?)                 // stale, reset or jumping samples: see below
//! obs    = estimator.update(sample)     // counts -> positions, Tustin derivative filter
//! safety.check_state(obs)               // cart / pendulum limits -> latched safe stop
//! volts  = safety.filter(controller.control(obs))   // NaN -> 0, saturation, slew
//! plant.write_command(sample.seq, volts)
//! ```
//!
//! Deadlines are absolute, on the device's time line: the first sample fixes the offset between
//! host and device clocks, and sample `k` (device time `t_k`) must be answered by
//! `offset + t_k + period`, when the next sample is taken. A command sent later is a deadline
//! miss, so a host that falls behind little by little is caught, not just a slow iteration.
//! Loop latency is arrival to command written (p50, p99, max).
//!
//! What a sample must be to be answered:
//! * **fresh**: its `seq` is newer than the last answered one (modulo 2^32). A sample that is not
//!   (repeated, or from a reset sequence) is stale: counted, not answered, and it does not reset
//!   the sensor timeout: no fresh sample for `sensor_timeout_s` of host time stops the run
//!   (`stale_samples`), however many stale frames arrive.
//! * **consistent**: its device time advanced by its `seq` advance times the period (within half
//!   a period or 0.5 ms). A clock that steps back or jumps, or a sequence that jumps, stops the run
//!   (`device_clock`). A gap in `seq` counts the samples dropped on the way; a gap longer than the
//!   sensor timeout stops the run (`sensor_timeout`).
//!
//! The run length is device time: the loop ends `completed` when the samples answered span
//! `duration_s` (so dropped frames do not lengthen it and a device cannot end it early by
//! sending samples faster than its clock says), `stopped` when the safety layer latched a stop
//! (a limit, or an interrupt), or `fault` when the plant failed (timeout, stale samples, device
//! clock, link loss, device fault); the plant is stopped safely (0 V) in every case.

use crate::estimate::{Estimator, EstimatorConfig};
use crate::plant::{Clock, Error as _, ErrorKind, LinkStats, Plant, Sample};
use crate::protocol::status;
use crate::safety::{Safety, SafetyConfig, StopReason};
use crate::{InvalidSetting, check};
use sip_control::Controller;
use sip_dynamics::SamplePeriod;

/// Settings of the loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopConfig {
    /// Loop rate, Hz: the device's sample rate (the plant's handshake checks it). Default 50.
    pub rate_hz: u32,
    /// Run length in device time, s. Default 10; at most 1e7.
    pub duration_s: f64,
    /// No fresh sample for this long (host time) stops the run safely, s. Default 0.1; at least
    /// two sample periods, at most 60.
    pub sensor_timeout_s: f64,
    /// Safety limits.
    pub safety: SafetyConfig,
    /// Encoders and velocity filter.
    pub estimator: EstimatorConfig,
    /// The loss budget: the run stops (`frame_loss`) when more than this many of the last 64
    /// samples never arrived. Default 16 (a quarter); 0 to 64 (64: no budget).
    pub max_lost_of_64: u32,
    /// The deadline budget: the run stops (`deadline_misses`) when more than this many of the
    /// last 64 commands were written after their deadline. Default 16; 0 to 64 (64: none).
    pub max_missed_of_64: u32,
}

impl Default for LoopConfig {
    fn default() -> Self {
        Self {
            rate_hz: SamplePeriod::PAPER_HZ,
            duration_s: 10.0,
            sensor_timeout_s: 0.1,
            safety: SafetyConfig::default(),
            estimator: EstimatorConfig::default(),
            max_lost_of_64: 16,
            max_missed_of_64: 16,
        }
    }
}

impl LoopConfig {
    /// The sample period (`1 / rate_hz`; the paper's where the rate is 0, which `validate`
    /// refuses).
    pub fn period(&self) -> SamplePeriod {
        SamplePeriod::from_hz(self.rate_hz as f64).unwrap_or_default()
    }

    /// Sample period, s.
    pub fn period_s(&self) -> f64 {
        self.period().seconds()
    }

    /// Check every setting; the error names the first bad one.
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        check((1..=20_000).contains(&self.rate_hz), "rate_hz", "must be in 1..=20000 Hz")?;
        let d = self.duration_s;
        check(d.is_finite() && d > 0.0 && d <= 1e7, "duration_s", "must be in (0, 1e7] s")?;
        let t = self.sensor_timeout_s;
        check(t.is_finite() && t <= 60.0, "sensor_timeout_s", "must be at most 60 s")?;
        check(t >= 2.0 * self.period_s(), "sensor_timeout_s", "must be at least two sample periods")?;
        let e = &self.estimator;
        let nyquist = core::f64::consts::PI * self.rate_hz as f64;
        check(
            e.cutoff_rad_s.is_finite() && e.cutoff_rad_s > 0.0 && e.cutoff_rad_s < nyquist,
            "estimator.cutoff_rad_s",
            "must be > 0 and below the Nyquist limit pi * rate_hz rad/s",
        )?;
        let positive = |v: f64| v.is_finite() && v > 0.0;
        check(positive(e.cart_m_per_count), "estimator.cart_m_per_count", "must be finite and > 0")?;
        check(positive(e.pendulum_rad_per_count), "estimator.pendulum_rad_per_count", "must be finite and > 0")?;
        check(e.pendulum_zero_rad.is_finite(), "estimator.pendulum_zero_rad", "must be finite")?;
        check(self.max_lost_of_64 <= 64, "max_lost_of_64", "must be in 0..=64")?;
        check(self.max_missed_of_64 <= 64, "max_missed_of_64", "must be in 0..=64")?;
        self.safety.validate()
    }
}

/// How the run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// The full duration ran.
    Completed,
    /// The safety layer stopped the motor (a limit, or an interrupt).
    Stopped,
    /// The plant or the link failed.
    Fault,
}

impl Outcome {
    /// `completed`, `stopped` or `fault`.
    pub const fn name(self) -> &'static str {
        match self {
            Outcome::Completed => "completed",
            Outcome::Stopped => "stopped",
            Outcome::Fault => "fault",
        }
    }
}

/// Latency percentiles, us.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct Latency {
    /// Median.
    pub p50: u64,
    /// 99th percentile.
    pub p99: u64,
    /// Largest.
    pub max: u64,
}

/// A latency histogram with 1 us buckets up to 100 ms (above that, only the count and the
/// maximum are kept): bounded memory for runs of any length, exact percentiles below 100 ms.
#[derive(Debug, Clone)]
pub struct LatencyHistogram {
    buckets: alloc::vec::Vec<u32>,
    count: u64,
    max: u64,
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self::new()
    }
}

impl LatencyHistogram {
    /// Buckets of 1 us: 0 ..= 100 000 us.
    pub const RANGE_US: u64 = 100_000;

    /// An empty histogram.
    pub fn new() -> Self {
        Self { buckets: alloc::vec![0; Self::RANGE_US as usize + 1], count: 0, max: 0 }
    }

    /// Record one latency, us.
    pub fn record(&mut self, us: u64) {
        let i = us.min(Self::RANGE_US) as usize;
        self.buckets[i] = self.buckets[i].saturating_add(1);
        self.count += 1;
        self.max = self.max.max(us);
    }

    /// Nearest-rank percentiles (a percentile beyond 100 ms reads as the maximum).
    pub fn latency(&self) -> Latency {
        if self.count == 0 {
            return Latency::default();
        }
        let rank = |p: f64| {
            let want = libm::ceil(p * self.count as f64).max(1.0) as u64;
            let mut seen = 0u64;
            for (us, n) in self.buckets.iter().enumerate() {
                seen += *n as u64;
                if seen >= want {
                    return if us as u64 == Self::RANGE_US { self.max } else { us as u64 };
                }
            }
            self.max
        };
        Latency { p50: rank(0.50), p99: rank(0.99), max: self.max }
    }
}

impl Latency {
    /// Percentiles of `samples` (sorted in place; nearest-rank).
    pub fn of(samples: &mut [u64]) -> Self {
        if samples.is_empty() {
            return Self::default();
        }
        samples.sort_unstable();
        let rank = |p: f64| samples[(libm::ceil(p * samples.len() as f64) as usize).clamp(1, samples.len()) - 1];
        Self { p50: rank(0.50), p99: rank(0.99), max: samples[samples.len() - 1] }
    }
}

/// What the loop reports (the JSON summary of `sip deploy`).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Report {
    /// How it ended.
    pub outcome: Outcome,
    /// Why it stopped (none when completed).
    pub reason: Option<StopReason>,
    /// Commands sent (samples answered).
    pub steps: u64,
    /// Device time spanned by the samples answered, s.
    pub device_seconds: f64,
    /// Commands sent after their absolute deadline (the next sample's time).
    pub deadline_misses: u64,
    /// Samples not answered because they were not fresh, or skipped on purpose by the plant
    /// because a newer one was waiting.
    pub stale_frames: u64,
    /// Samples missing from the sequence (lost on the way).
    pub dropped_frames: u64,
    /// Frames dropped for a CRC mismatch.
    pub crc_errors: u64,
    /// Garbage or overlong runs skipped by the decoder.
    pub resyncs: u64,
    /// Commands replaced by 0 V for being non-finite.
    pub non_finite_commands: u64,
    /// Commands saturated by the safety layer.
    pub saturated_commands: u64,
    /// Commands changed by the slew limit.
    pub slew_limited_commands: u64,
    /// Samples flagged `LATE_COMMAND` by the device (a command of ours arrived too late).
    pub late_commands: u64,
    /// Samples flagged `DEVICE_OVERRUN` by the device (the device itself stalled).
    pub device_overruns: u64,
    /// Largest |alpha| estimated, deg.
    pub max_abs_alpha_deg: f64,
    /// Largest |x| estimated, m.
    pub max_abs_x_m: f64,
    /// RMS of the voltage sent, V.
    pub rms_volts: f64,
    /// Loop latency, us.
    #[serde(rename = "loop_latency_us")]
    pub latency: Latency,
}

impl Report {
    fn new() -> Self {
        Self {
            outcome: Outcome::Completed,
            reason: None,
            steps: 0,
            device_seconds: 0.0,
            deadline_misses: 0,
            stale_frames: 0,
            dropped_frames: 0,
            crc_errors: 0,
            resyncs: 0,
            non_finite_commands: 0,
            saturated_commands: 0,
            slew_limited_commands: 0,
            late_commands: 0,
            device_overruns: 0,
            max_abs_alpha_deg: 0.0,
            max_abs_x_m: 0.0,
            rms_volts: 0.0,
            latency: Latency::default(),
        }
    }
}

/// One logged sample of the pendulum whose state has `N` entries (4 or 6).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LogRow<const N: usize = 4> {
    /// Host time since the loop started, s.
    pub t_s: f64,
    /// The sample.
    pub sample: Sample,
    /// The observation: `[x, alpha, x_dot, alpha_dot]`, or the double pendulum's
    /// `[x, alpha1, alpha2, x_dot, alpha1_dot, alpha2_dot]`.
    pub obs: [f64; N],
    /// The controller's command, V.
    pub requested: f64,
    /// The voltage sent, V.
    pub volts: f32,
    /// Arrival to command written, us.
    pub latency_us: u64,
    /// Deadline misses so far (for a live status display; not a CSV column).
    pub deadline_misses: u64,
}

impl<const N: usize> LogRow<N> {
    /// The CSV header of `sip deploy --log`, in the order of [`LogRow::record`]: the sample
    /// (`joint_counts` for the double pendulum), the state's entries
    /// ([`sip_dynamics::Pendulum::state_names`]), the commands, the status and the latency.
    #[cfg(feature = "alloc")]
    pub fn header() -> alloc::vec::Vec<&'static str> {
        let pendulum = sip_dynamics::Pendulum::of_state_len(N).unwrap_or_default();
        let mut h = alloc::vec!["t_s", "seq", "device_time_us", "cart_counts", "pendulum_counts"];
        if pendulum == sip_dynamics::Pendulum::Double {
            h.push("joint_counts");
        }
        h.extend(pendulum.state_names());
        h.extend(["requested_v", "command_v", "status", "latency_us"]);
        h
    }

    /// The row's CSV fields (numbers as Rust's `Display` writes them: exact round trip).
    #[cfg(feature = "alloc")]
    pub fn record(&self) -> alloc::vec::Vec<alloc::string::String> {
        use alloc::format;
        use alloc::string::ToString;
        let s = &self.sample;
        let mut r = alloc::vec![
            format!("{:.6}", self.t_s),
            s.seq.to_string(),
            s.device_time_us.to_string(),
            s.cart_counts.to_string(),
            s.pendulum_counts.to_string(),
        ];
        if N == 6 {
            r.push(s.joint_counts.unwrap_or(0).to_string());
        }
        r.extend(self.obs.iter().map(f64::to_string));
        r.extend([
            self.requested.to_string(),
            self.volts.to_string(),
            s.status.to_string(),
            self.latency_us.to_string(),
        ]);
        r
    }
}

fn reason_of(kind: ErrorKind) -> StopReason {
    match kind {
        ErrorKind::Timeout => StopReason::SensorTimeout,
        ErrorKind::LinkLost => StopReason::LinkLost,
        ErrorKind::DeviceFault => StopReason::DeviceFault,
        _ => StopReason::Protocol,
    }
}

/// The last 64 sample slots, a bit each.
#[derive(Debug, Clone, Copy, Default)]
struct Window(u64);

impl Window {
    fn push(&mut self, set: bool) {
        self.0 = (self.0 << 1) | u64::from(set);
    }
    fn push_many(&mut self, set: bool, n: u32) {
        for _ in 0..n.min(64) {
            self.push(set);
        }
    }
    fn count(&self) -> u32 {
        self.0.count_ones()
    }
}

/// The last answered sample, for the freshness and clock checks.
#[derive(Debug, Clone, Copy)]
struct Last {
    seq: u32,
    time_us: u64,
}

/// Run the loop until the duration ends, a limit trips, the plant fails, or `interrupted()`
/// returns true (checked once per sample). `on_sample` sees every answered sample.
///
/// The pendulum is the controller's: `N = 4` inputs run the single pendulum, `N = 6` the double
/// (its samples carry the joint encoder; the pendulum limit holds for both links, each judged
/// from upright).
pub fn run<P: Plant + ?Sized, C: Controller<N> + ?Sized, K: Clock + ?Sized, const N: usize>(
    plant: &mut P,
    controller: &mut C,
    cfg: &LoopConfig,
    clock: &K,
    mut interrupted: impl FnMut() -> bool,
    mut on_sample: impl FnMut(&LogRow<N>),
) -> Report {
    let period = cfg.period_s();
    let period_us = 1e6 * period;
    let timeout_us = (cfg.sensor_timeout_s * 1e6) as u64;
    // Consistency of device time with seq: within half a period, or 0.5 ms at high rates.
    let tolerance_us = (0.5 * period_us).max(500.0);
    let n_samples = libm::round(cfg.duration_s * cfg.rate_hz as f64).max(1.0);
    let mut est = Estimator::new(cfg.estimator, period);
    let mut safety = Safety::new(cfg.safety);
    controller.reset();
    let start = clock.now_us();
    let mut latencies = LatencyHistogram::new();
    let mut report = Report::new();
    let mut first: Option<(u64, i128)> = None; // (device time of the first sample, host - device offset)
    let mut skipped_before = 0;
    let mut last: Option<Last> = None;
    let mut last_fresh_us = start;
    let mut sum_v2 = 0.0;
    let mut fault = false;
    // The last 64 sample slots: a bit per slot, set when the sample was lost (or its command
    // missed its deadline).
    let (mut lost, mut missed) = (Window::default(), Window::default());
    loop {
        if interrupted() {
            safety.trip(StopReason::Interrupted);
            break;
        }
        let sample = match plant.read_sample() {
            Ok(s) => s,
            Err(e) => {
                safety.trip(reason_of(e.kind()));
                fault = true;
                break;
            }
        };
        let arrival = clock.now_us();
        if let Some(l) = last {
            let ahead = sample.seq.wrapping_sub(l.seq);
            if ahead == 0 || ahead > u32::MAX / 2 {
                report.stale_frames += 1;
                if arrival.saturating_sub(last_fresh_us) > timeout_us {
                    safety.trip(StopReason::StaleSamples);
                    fault = true;
                    break;
                }
                continue;
            }
            let dt = sample.device_time_us as f64 - l.time_us as f64;
            if (dt - ahead as f64 * period_us).abs() > tolerance_us {
                safety.trip(StopReason::DeviceClock);
                fault = true;
                break;
            }
            if dt > timeout_us as f64 + tolerance_us {
                // The device itself says nothing reached us for longer than the timeout.
                safety.trip(StopReason::SensorTimeout);
                fault = true;
                break;
            }
            report.dropped_frames += (ahead - 1) as u64;
            // A gap the device's own stall left is not the link's loss.
            lost.push_many(sample.status & status::DEVICE_OVERRUN == 0, ahead - 1);
        }
        lost.push(false);
        if lost.count() > cfg.max_lost_of_64 {
            safety.trip(StopReason::FrameLoss);
            fault = true;
            break;
        }
        // What the device says of itself is believed: a device that is not armed, whose
        // watchdog or latched limit holds the motor, or whose end-of-track switch is closed
        // ends the run with that reason.
        let said = [
            (sample.status & status::ARMED == 0, StopReason::DeviceNotArmed),
            (sample.status & status::LATCHED != 0, StopReason::DeviceLatched),
            (sample.status & status::LIMIT_SWITCH != 0, StopReason::LimitSwitch),
            (sample.status & status::WATCHDOG != 0, StopReason::DeviceWatchdog),
        ];
        if let Some((_, reason)) = said.iter().find(|(s, _)| *s) {
            safety.trip(*reason);
            fault = true;
            break;
        }
        // Samples lost since the last one: the cart and pendulum may have moved that long at
        // the speeds they had, and the limits are judged with that margin.
        // (A device that stalled says so, and held its voltage: its gap is not the link's.)
        let gap_s = match last {
            Some(l) if sample.status & status::DEVICE_OVERRUN == 0 => {
                sample.seq.wrapping_sub(l.seq).saturating_sub(1) as f64 * period
            }
            _ => 0.0,
        };
        last = Some(Last { seq: sample.seq, time_us: sample.device_time_us });
        last_fresh_us = arrival;
        if first.is_none() {
            // Samples the plant passed over before the run's first one (waiting since the
            // device started) are outside the run: not its stale samples.
            skipped_before = plant.link_stats().skipped_samples;
        }
        let (t0, offset) =
            *first.get_or_insert((sample.device_time_us, arrival as i128 - sample.device_time_us as i128));
        let deadline = offset + sample.device_time_us as i128 + period_us as i128;
        report.late_commands += u64::from(sample.status & status::LATE_COMMAND != 0);
        report.device_overruns += u64::from(sample.status & status::DEVICE_OVERRUN != 0);
        let obs: [f64; N] = est.observe(&sample);
        // The positions and their rates: x and alpha (single), or x, alpha1 and alpha2 (double).
        let (q, dq) = obs.split_at(N / 2);
        let tilt = q[1..].iter().fold(0.0f64, |m, a| m.max(a.abs()));
        report.max_abs_x_m = report.max_abs_x_m.max(obs[0].abs());
        report.max_abs_alpha_deg = report.max_abs_alpha_deg.max(tilt.to_degrees());
        // Each link's angle is judged by the pendulum limit, the cart's position and speed by
        // theirs; over a gap, at the rates they had.
        let stopped = safety
            .check_positions(&obs, 0.0)
            .or_else(|| safety.check_speed(dq[0]))
            .or_else(|| (gap_s > 0.0).then(|| safety.check_positions(&obs, gap_s)).flatten());
        let requested = if stopped.is_some() { 0.0 } else { controller.control(&obs) };
        let volts = safety.filter(requested, period);
        if safety.latched().is_some() {
            let _ = plant.write_command(sample.seq, 0.0);
            break;
        }
        if let Err(e) = plant.write_command(sample.seq, volts) {
            safety.trip(reason_of(e.kind()));
            fault = true;
            break;
        }
        let done = clock.now_us();
        let latency = done.saturating_sub(arrival);
        latencies.record(latency);
        let late = done as i128 > deadline;
        report.deadline_misses += u64::from(late);
        missed.push(late);
        if missed.count() > cfg.max_missed_of_64 {
            safety.trip(StopReason::DeadlineMisses);
            fault = true;
            let _ = plant.write_command(sample.seq, 0.0);
            break;
        }
        report.steps += 1;
        sum_v2 += (volts as f64) * (volts as f64);
        let index = libm::round(sample.device_time_us.saturating_sub(t0) as f64 / period_us);
        report.device_seconds = (index + 1.0) * period;
        on_sample(&LogRow {
            t_s: (arrival.saturating_sub(start)) as f64 * 1e-6,
            sample,
            obs,
            requested,
            volts,
            latency_us: latency,
            deadline_misses: report.deadline_misses,
        });
        if index + 1.0 >= n_samples {
            break;
        }
    }
    let _ = plant.safe_stop();
    report.reason = safety.latched();
    report.outcome = match report.reason {
        None => Outcome::Completed,
        Some(_) if fault => Outcome::Fault,
        Some(_) => Outcome::Stopped,
    };
    let link: LinkStats = plant.link_stats();
    report.crc_errors = link.crc_errors;
    report.resyncs = link.resyncs;
    // Samples the plant skipped on purpose within the run show as gaps to the loop: they are
    // stale, not lost.
    let skipped = link.skipped_samples.saturating_sub(skipped_before);
    report.stale_frames += skipped;
    report.dropped_frames = report.dropped_frames.saturating_sub(skipped);
    report.non_finite_commands = safety.non_finite();
    report.saturated_commands = safety.saturated();
    report.slew_limited_commands = safety.slew_limited();
    report.rms_volts = if report.steps > 0 { libm::sqrt(sum_v2 / report.steps as f64) } else { 0.0 };
    report.latency = latencies.latency();
    report
}
