//! The real-time control loop, generic over the [`Plant`], the [`Controller`] and the
//! [`Clock`]: one iteration per sensor sample.
//!
//! ```text
//! sample = plant.read_sample()          // blocks: the device's clock paces the loop
//! obs    = estimator.update(sample)     // counts -> positions, Tustin derivative filter
//! safety.check_state(obs)               // cart / pendulum limits -> latched safe stop
//! volts  = safety.filter(controller.control(obs))   // NaN -> 0, saturation, slew
//! plant.write_command(sample.seq, volts)
//! ```
//!
//! Deadlines are absolute, on the device's time line: the first sample fixes the offset between
//! host and device clocks, and sample `k` (device time `t_k`) must be answered by
//! `offset + t_k + period`, when the next sample is taken. A command sent later is a deadline
//! miss, so a host that falls behind little by little is caught, not just a slow iteration. Loop latency is arrival to command written (p50, p99, max). A
//! sample whose `seq` is not newer than the last is stale (not answered); a gap in `seq` counts
//! the samples dropped on the way. The loop ends `completed` after `duration_s`, `stopped`
//! when the safety layer latched a stop, or `fault` when the plant failed (timeout, link loss,
//! device fault); the plant is stopped safely (0 V) in every case.

use crate::estimate::{Estimator, EstimatorConfig};
use crate::plant::{Clock, Error as _, ErrorKind, Plant, Sample};
use crate::safety::{Safety, SafetyConfig, StopReason};
use sip_control::Controller;

/// Settings of the loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopConfig {
    /// Loop rate, Hz (the device's sample rate).
    pub rate_hz: f64,
    /// Run length, s (`completed` after `rate_hz * duration_s` commands).
    pub duration_s: f64,
    /// Safety limits.
    pub safety: SafetyConfig,
    /// Encoders and velocity filter (its `period_s` is set from `rate_hz`).
    pub estimator: EstimatorConfig,
}

impl Default for LoopConfig {
    fn default() -> Self {
        Self { rate_hz: 50.0, duration_s: 10.0, safety: SafetyConfig::default(), estimator: EstimatorConfig::default() }
    }
}

impl LoopConfig {
    /// `Err(field)` for an invalid setting.
    pub fn validate(&self) -> Result<(), &'static str> {
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0 && self.rate_hz <= 20_000.0) {
            return Err("rate_hz (must be in (0, 20000])");
        }
        if !(self.duration_s.is_finite() && self.duration_s > 0.0) {
            return Err("duration_s (must be > 0)");
        }
        let e = &self.estimator;
        if !(e.cutoff_rad_s.is_finite() && e.cutoff_rad_s > 0.0) {
            return Err("cutoff_rad_s (must be > 0)");
        }
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if !(positive(e.cart_m_per_count) && positive(e.pendulum_rad_per_count)) {
            return Err("encoder resolution (must be > 0)");
        }
        self.safety.validate()
    }
}

/// How the run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// The full duration ran.
    Completed,
    /// The safety layer stopped the motor (a limit).
    Stopped,
    /// The plant or the link failed.
    Fault,
}

impl Outcome {
    /// `completed`, `stopped` or `fault`.
    pub fn name(self) -> &'static str {
        match self {
            Outcome::Completed => "completed",
            Outcome::Stopped => "stopped",
            Outcome::Fault => "fault",
        }
    }
}

/// Latency percentiles, us.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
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
    buckets: Vec<u32>,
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

/// What the loop reports.
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    /// How it ended.
    pub outcome: Outcome,
    /// Why it stopped (none when completed).
    pub reason: Option<StopReason>,
    /// Commands sent.
    pub steps: u64,
    /// Commands sent after their absolute deadline (the next sample's time).
    pub deadline_misses: u64,
    /// Samples not newer than the previous one (not answered).
    pub stale_frames: u64,
    /// Samples missing from the sequence.
    pub dropped_frames: u64,
    /// Commands replaced by 0 V for being non-finite.
    pub non_finite_commands: u64,
    /// Largest |alpha| estimated, deg.
    pub max_abs_alpha_deg: f64,
    /// Largest |x| estimated, m.
    pub max_abs_x_m: f64,
    /// Loop latency, us.
    pub latency: Latency,
}

/// One logged sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LogRow {
    /// Host time since the loop started, s.
    pub t_s: f64,
    /// The sample.
    pub sample: Sample,
    /// The observation `[x, alpha, x_dot, alpha_dot]`.
    pub obs: [f64; 4],
    /// The controller's command, V.
    pub requested: f64,
    /// The voltage sent, V.
    pub volts: f32,
    /// Arrival to command written, us.
    pub latency_us: u64,
}

fn reason_of(kind: ErrorKind) -> StopReason {
    match kind {
        ErrorKind::Timeout => StopReason::SensorTimeout,
        ErrorKind::LinkLost => StopReason::LinkLost,
        ErrorKind::DeviceFault => StopReason::DeviceFault,
        _ => StopReason::Protocol,
    }
}

/// Run the loop until the duration ends, a limit trips, the plant fails, or `interrupted()`
/// returns true (checked once per sample). `on_sample` sees every answered sample.
pub fn run<P: Plant + ?Sized, C: Controller + ?Sized, K: Clock + ?Sized>(
    plant: &mut P,
    controller: &mut C,
    cfg: &LoopConfig,
    clock: &K,
    mut interrupted: impl FnMut() -> bool,
    mut on_sample: impl FnMut(&LogRow),
) -> Report {
    let period = 1.0 / cfg.rate_hz;
    let period_us = (period * 1e6) as u64;
    let n_steps = libm::round(cfg.duration_s * cfg.rate_hz) as u64;
    let mut est = Estimator::new(EstimatorConfig { period_s: period, ..cfg.estimator });
    let mut safety = Safety::new(cfg.safety);
    controller.reset();
    let start = clock.now_us();
    let mut latencies = LatencyHistogram::new();
    let mut report = Report {
        outcome: Outcome::Completed,
        reason: None,
        steps: 0,
        deadline_misses: 0,
        stale_frames: 0,
        dropped_frames: 0,
        non_finite_commands: 0,
        max_abs_alpha_deg: 0.0,
        max_abs_x_m: 0.0,
        latency: Latency::default(),
    };
    let mut last_seq: Option<u32> = None;
    let mut offset_us: Option<i128> = None;
    while report.steps < n_steps {
        if interrupted() {
            report.outcome = Outcome::Stopped;
            report.reason = Some(StopReason::Interrupted);
            break;
        }
        let sample = match plant.read_sample() {
            Ok(s) => s,
            Err(e) => {
                report.outcome = Outcome::Fault;
                report.reason = Some(reason_of(e.kind()));
                break;
            }
        };
        let arrival = clock.now_us();
        if let Some(l) = last_seq {
            let ahead = sample.seq.wrapping_sub(l);
            if ahead == 0 || ahead > u32::MAX / 2 {
                report.stale_frames += 1;
                continue;
            }
            report.dropped_frames += (ahead - 1) as u64;
        }
        last_seq = Some(sample.seq);
        let offset = *offset_us.get_or_insert(arrival as i128 - sample.device_time_us as i128);
        let deadline = offset + sample.device_time_us as i128 + period_us as i128;
        let obs = est.update(&sample);
        report.max_abs_x_m = report.max_abs_x_m.max(obs[0].abs());
        report.max_abs_alpha_deg = report.max_abs_alpha_deg.max(obs[1].abs().to_degrees());
        let requested = if safety.check_state(obs[0], obs[1]).is_some() { 0.0 } else { controller.control(&obs) };
        let volts = safety.filter(requested, period);
        if let Some(r) = safety.latched() {
            report.outcome = Outcome::Stopped;
            report.reason = Some(r);
            let _ = plant.write_command(sample.seq, 0.0);
            break;
        }
        if let Err(e) = plant.write_command(sample.seq, volts) {
            report.outcome = Outcome::Fault;
            report.reason = Some(reason_of(e.kind()));
            break;
        }
        let done = clock.now_us();
        let latency = done.saturating_sub(arrival);
        latencies.record(latency);
        if done as i128 > deadline {
            report.deadline_misses += 1;
        }
        report.steps += 1;
        on_sample(&LogRow {
            t_s: (arrival.saturating_sub(start)) as f64 * 1e-6,
            sample,
            obs,
            requested,
            volts,
            latency_us: latency,
        });
    }
    let _ = plant.safe_stop();
    report.non_finite_commands = safety.non_finite();
    report.latency = latencies.latency();
    report
}
