//! The virtual rig (`sip rig`): a [`Device`] behind the wire protocol, sampling on its own
//! clock. Real time: samples at absolute deadlines `t0 + k / rate` (no drift; a late wake-up
//! does not shift later samples), commands applied from the step after the sample they answer,
//! a device-side watchdog. Fast: lock-step, the next sample as soon as the command for the
//! current one arrives (virtual time, for tests). Fault injection: dropped, corrupted, delayed
//! frames; a silent device; a hang-up.

use crate::plant::Sample;
use crate::protocol::{
    Decoder, DecoderStats, Event, Fault, FaultCode, Frame, Hello, Message, PROTOCOL_VERSION, SensorFrame,
};
use crate::sim::{Device, DeviceConfig};
use sip_dynamics::State;
use sip_dynamics::sensor::{CART_M_PER_COUNT, PENDULUM_RAD_PER_COUNT};
use std::io::{ErrorKind, Read, Write};
use std::time::{Duration, Instant};

/// A duplex byte link whose read timeout can be changed (a serial port or pty).
pub trait Link: Read + Write {
    /// Set the timeout of the next reads.
    fn set_read_timeout(&mut self, t: Duration);
}

impl Link for serialport::TTYPort {
    fn set_read_timeout(&mut self, t: Duration) {
        let _ = serialport::SerialPort::set_timeout(self, t);
    }
}

/// Fault injection.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Faults {
    /// Do not send every Nth sensor frame (0: off).
    pub drop_every: u32,
    /// Corrupt one byte of every Nth sensor frame (0: off).
    pub corrupt_every: u32,
    /// Delay every Nth sensor frame by `delay_ms` (0: off).
    pub delay_every: u32,
    /// The delay, ms.
    pub delay_ms: u64,
    /// Stop sending sensor frames after this long, s (the link stays up).
    pub silent_after_s: Option<f64>,
    /// Close the link after this long, s.
    pub hangup_after_s: Option<f64>,
}

/// Settings of the virtual rig.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigConfig {
    /// The simulated device (its `env.dt` is the sample period).
    pub device: DeviceConfig,
    /// Real time (absolute deadlines) or lock-step.
    pub realtime: bool,
    /// Longest run after arming, s.
    pub duration_s: f64,
    /// How long to wait for the host's hello and arm, s.
    pub connect_timeout_s: f64,
    /// Fault injection.
    pub faults: Faults,
}

/// One row of the rig's log: the true state at each sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigLogRow {
    /// Device time, s.
    pub t_s: f64,
    /// Sample number.
    pub seq: u32,
    /// True state.
    pub state: State,
    /// Voltage applied over the step that led here, V.
    pub volts: f64,
    /// The sample as sent (encoder counts, flags).
    pub sample: Sample,
}

/// What the rig reports.
#[derive(Debug, Clone, PartialEq)]
pub struct RigReport {
    /// `completed` (duration), `stopped by host`, `hung up` (fault injection), `host silent`
    /// (no hello/arm in time).
    pub outcome: &'static str,
    /// Samples taken.
    pub samples: u64,
    /// Commands applied.
    pub commands: u64,
    /// Commands that came too late for their sample (ignored).
    pub late_commands: u64,
    /// Times the watchdog zeroed the motor.
    pub watchdog_trips: u32,
    /// Device time of the first watchdog trip, s.
    pub first_watchdog_s: Option<f64>,
    /// Decoder counters of what the host sent.
    pub decoder: DecoderStats,
    /// Largest true |alpha| while armed, deg.
    pub max_abs_alpha_deg: f64,
    /// Largest true |x| while armed, m.
    pub max_abs_x_m: f64,
    /// Voltage applied at the end, V.
    pub final_volts: f64,
    /// Largest lateness of a sample behind its absolute deadline, us (real time).
    pub max_wake_late_us: u64,
}

/// Why the rig could not run.
#[derive(Debug)]
pub enum RigError {
    /// The device settings are invalid.
    Config(String),
    /// The host spoke an incompatible protocol version.
    Version(u16),
}

impl std::fmt::Display for RigError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RigError::Config(s) => write!(f, "invalid rig settings: {s}"),
            RigError::Version(v) => write!(f, "host protocol version {v}, rig speaks {PROTOCOL_VERSION}"),
        }
    }
}

impl std::error::Error for RigError {}

struct Io<'a, L: Link> {
    link: &'a mut L,
    dec: Decoder,
    buf: [u8; 512],
    lost: bool,
}

impl<L: Link> Io<'_, L> {
    fn send(&mut self, bytes: &[u8]) {
        if self.link.write_all(bytes).and_then(|_| self.link.flush()).is_err() {
            self.lost = true;
        }
    }

    /// Read until `until` (or one timeout slice if `until` is None), handing every message to `f`;
    /// stops early when `f` returns true.
    fn receive(&mut self, until: Instant, mut f: impl FnMut(Message) -> bool) -> bool {
        loop {
            let now = Instant::now();
            if now >= until || self.lost {
                return false;
            }
            self.link.set_read_timeout((until - now).min(Duration::from_millis(5)));
            match self.link.read(&mut self.buf) {
                Ok(0) => {
                    std::thread::sleep(Duration::from_millis(1));
                }
                Ok(n) => {
                    let mut stop = false;
                    for &b in &self.buf[..n] {
                        if let Some(Event::Frame(m)) = self.dec.feed(b) {
                            stop |= f(m);
                        }
                    }
                    if stop {
                        return true;
                    }
                }
                Err(e) if matches!(e.kind(), ErrorKind::TimedOut | ErrorKind::WouldBlock | ErrorKind::Interrupted) => {}
                Err(_) => {
                    // EIO on a pty master: no host has the port open right now; keep waiting.
                    std::thread::sleep(Duration::from_millis(1));
                }
            }
        }
    }
}

/// Run the rig on `link` until the duration ends, the host stops it, or a hang-up is injected.
pub fn run_rig<L: Link>(link: &mut L, cfg: &RigConfig, mut log: impl FnMut(&RigLogRow)) -> Result<RigReport, RigError> {
    let ok = |v: f64, max: f64| v.is_finite() && v > 0.0 && v <= max;
    if !ok(cfg.duration_s, 1e7) || !ok(cfg.connect_timeout_s, 1e6) {
        return Err(RigError::Config("duration_s must be in (0, 1e7] s and connect_timeout_s in (0, 1e6] s".into()));
    }
    let mut dev = Device::new(cfg.device).map_err(|e| RigError::Config(e.to_string()))?;
    let period = dev.period();
    let rate_hz = (1.0 / period).round() as u32;
    let mut io = Io { link, dec: Decoder::new(), buf: [0; 512], lost: false };
    let mut report = RigReport {
        outcome: "completed",
        samples: 0,
        commands: 0,
        late_commands: 0,
        watchdog_trips: 0,
        first_watchdog_s: None,
        decoder: DecoderStats::default(),
        max_abs_alpha_deg: 0.0,
        max_abs_x_m: 0.0,
        final_volts: 0.0,
        max_wake_late_us: 0,
    };
    // Handshake: hello, then arm.
    let connect_deadline = Instant::now() + Duration::from_secs_f64(cfg.connect_timeout_s);
    let mut version = None;
    let mut armed = false;
    while !armed {
        let got = io.receive(connect_deadline, |m| match m {
            Message::Hello(h) => {
                version = Some(h.version);
                true
            }
            Message::Arm => {
                armed = true;
                true
            }
            _ => false,
        });
        if !got {
            report.outcome = "host silent";
            report.decoder = io.dec.stats();
            return Ok(report);
        }
        if let Some(v) = version.take() {
            if v != PROTOCOL_VERSION {
                io.send(Frame::new(&Message::Fault(Fault { code: FaultCode::Protocol, seq: 0 })).as_bytes());
                return Err(RigError::Version(v));
            }
            let hello = Hello {
                version: PROTOCOL_VERSION,
                rate_hz,
                cart_m_per_count: CART_M_PER_COUNT as f32,
                pendulum_rad_per_count: PENDULUM_RAD_PER_COUNT as f32,
            };
            io.send(Frame::new(&Message::Hello(hello)).as_bytes());
        }
    }
    dev.arm();
    let t0 = Instant::now();
    let n_max = (cfg.duration_s / period).round() as u64;
    let f = cfg.faults;
    let mut host_gone = false;
    for k in 0..=n_max {
        let t_dev = k as f64 * period;
        let deadline = t0 + Duration::from_secs_f64(t_dev);
        if cfg.realtime {
            let now = Instant::now();
            if now < deadline {
                std::thread::sleep(deadline - now);
            }
            report.max_wake_late_us =
                report.max_wake_late_us.max(Instant::now().saturating_duration_since(deadline).as_micros() as u64);
        }
        if k > 0 && dev.advance() {
            report.watchdog_trips += 1;
            report.first_watchdog_s.get_or_insert(t_dev);
            io.send(Frame::new(&Message::Fault(Fault { code: FaultCode::Watchdog, seq: dev.seq() })).as_bytes());
        }
        if let Some(h) = f.hangup_after_s {
            if t_dev >= h {
                report.outcome = "hung up";
                break;
            }
        }
        let sample = dev.sample();
        let st = dev.state();
        report.samples += 1;
        report.max_abs_alpha_deg = report.max_abs_alpha_deg.max(st.alpha.abs().to_degrees());
        report.max_abs_x_m = report.max_abs_x_m.max(st.x.abs());
        log(&RigLogRow { t_s: t_dev, seq: sample.seq, state: st, volts: dev.volts(), sample });
        if k == n_max {
            break;
        }
        let nth = |every: u32| every > 0 && (k + 1) % every as u64 == 0;
        let silent = f.silent_after_s.is_some_and(|s| t_dev >= s);
        // In lock-step, a sample the host cannot have received gets no answer: do not wait.
        let unanswerable = silent || nth(f.drop_every) || nth(f.corrupt_every);
        if !silent && !nth(f.drop_every) {
            let mut frame = Frame::new(&Message::Sensor(SensorFrame::from(&sample)));
            if nth(f.delay_every) && f.delay_ms > 0 {
                std::thread::sleep(Duration::from_millis(f.delay_ms));
            }
            if nth(f.corrupt_every) {
                // Flip bits in the middle of the frame body (never into a delimiter).
                let i = frame.len / 2;
                frame.buf[i] ^= 0x5a;
                if frame.buf[i] == 0 {
                    frame.buf[i] = 0x01;
                }
            }
            io.send(frame.as_bytes());
        }
        if io.lost {
            report.outcome = "link lost";
            break;
        }
        // Receive commands until the next sample is due (real time) or the answer arrives (fast).
        let until = if cfg.realtime {
            t0 + Duration::from_secs_f64((k + 1) as f64 * period)
        } else if host_gone || unanswerable {
            Instant::now() + Duration::from_millis(2)
        } else {
            Instant::now() + Duration::from_secs(1)
        };
        let seq = dev.seq();
        let mut stopped = false;
        let mut answered = false;
        let mut late = 0u64;
        let mut applied = 0u64;
        io.receive(until, |m| match m {
            Message::Command(c) => {
                if c.seq == seq {
                    applied += u64::from(dev.command(c.seq, c.volts, false));
                    answered = true;
                    !cfg.realtime
                } else {
                    late += 1;
                    false
                }
            }
            Message::Stop => {
                stopped = true;
                true
            }
            _ => false,
        });
        report.commands += applied;
        report.late_commands += late;
        if !cfg.realtime && !unanswerable {
            host_gone = !answered;
        }
        if stopped {
            dev.disarm();
            report.outcome = "stopped by host";
            break;
        }
    }
    report.decoder = io.dec.stats();
    report.final_volts = dev.volts();
    Ok(report)
}
