//! The virtual rig (`sip rig`): the firmware on the simulated board ([`Device`]) behind the
//! wire protocol, sampling on its own clock.
//!
//! A session has three parts: the *handshake* (the host's hello is answered with the device's,
//! then the host arms), then per sample *emit* (take the sample, apply fault injection, send it)
//! and *collect* (receive commands until the next sample is due). The [`Pacing`] decides when
//! that is:
//!
//! * [`Pacing::RealTime`]: samples at absolute deadlines `t0 + k / rate` (no drift; a late wake-up
//!   does not shift later samples). A rig that wakes a whole period or more late (it was stalled:
//!   descheduled, suspended) does not send the backlog: it runs the plant on through the missed
//!   samples, sends the current one with the `DEVICE_OVERRUN` status bit, and gives the host a
//!   fresh watchdog window, so its own stall is reported as an overrun and not blamed on the host.
//! * [`Pacing::LockStep`]: the next sample as soon as the command for the current one arrives
//!   (virtual time, for tests).
//!
//! Everything the device does with what the host sends (commands, the watchdog, late commands,
//! the latched limits, standalone control) is the firmware core's ([`crate::core`]); the rig adds
//! the clock, the serial port and fault injection: dropped, corrupted, delayed sensor frames; a
//! silent device; a hang-up.

use crate::core::{CommandOutcome, Tick};
use crate::sim::{Device, DeviceConfig, sample_of};
use sip_control::Controller;
use sip_dynamics::dip::DipState;
use sip_dynamics::{Pendulum, State};
use sip_link::InvalidSetting;
use sip_link::plant::Sample;
use sip_link::protocol::{
    CommandFrame, DecoderStats, FaultCode, Frame, FrameReader, Hello, Message, PROTOCOL_VERSION, status,
};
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
    /// The delay, ms (at most 60 000).
    pub delay_ms: u64,
    /// Stop sending sensor frames after this long, s (the link stays up).
    pub silent_after_s: Option<f64>,
    /// Close the link after this long, s.
    pub hangup_after_s: Option<f64>,
    /// A deliberately broken board: one rule of the protocol's contract it breaks (for
    /// `sip check-device`, which must fail the item that checks it).
    pub broken: Option<Break>,
}

/// A rule of the contract (`docs/protocol.md`) that a broken board breaks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Break {
    /// Answers a `Hello` of any version with its own.
    Version,
    /// Never sets the `LATE_COMMAND` bit.
    Late,
    /// Takes a command for a future `seq` as the answer to the current sample.
    Future,
    /// Takes a non-finite command as 0 V (a fresh command).
    NonFinite,
    /// The watchdog never trips: the board repeats the last command itself.
    Watchdog,
    /// Ignores `Stop` (no acknowledgement, the samples go on).
    Stop,
    /// Latches its limits silently: no `LATCHED` or limit-switch bit, no `Fault`.
    Latch,
    /// Its clock runs slow: a sample every 1.25 periods of the rate it announces.
    Clock,
}

impl Break {
    /// Every broken board.
    pub const ALL: [Break; 8] = [
        Break::Version,
        Break::Late,
        Break::Future,
        Break::NonFinite,
        Break::Watchdog,
        Break::Stop,
        Break::Latch,
        Break::Clock,
    ];

    /// Its name (`sip rig --break NAME`), which is also the name of the `sip check-device` item
    /// it fails.
    pub fn name(self) -> &'static str {
        match self {
            Break::Version => "version",
            Break::Late => "late",
            Break::Future => "future",
            Break::NonFinite => "non-finite",
            Break::Watchdog => "watchdog",
            Break::Stop => "stop",
            Break::Latch => "latch",
            Break::Clock => "clock",
        }
    }
}

/// When the rig takes its samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pacing {
    /// On the wall clock at absolute deadlines (the default).
    RealTime,
    /// Lock-step: the next sample as soon as the command for the current one arrives.
    LockStep,
}

/// Settings of the virtual rig.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigConfig {
    /// The simulated device (its `env.dt` is the sample period).
    pub device: DeviceConfig,
    /// Real time or lock-step.
    pub pacing: Pacing,
    /// Longest run after arming, s (at most 1e7).
    pub duration_s: f64,
    /// How long to wait for the host's hello and arm, s (at most 1e6).
    pub connect_timeout_s: f64,
    /// Fault injection.
    pub faults: Faults,
}

impl RigConfig {
    /// Check every setting (the device's too); the error names the first bad one.
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        let check = |ok: bool, field: &'static str, problem: &'static str| {
            if ok { Ok(()) } else { Err(InvalidSetting { field, problem }) }
        };
        let ok = |v: f64, max: f64| v.is_finite() && v > 0.0 && v <= max;
        check(ok(self.duration_s, 1e7), "duration_s", "must be in (0, 1e7] s")?;
        check(ok(self.connect_timeout_s, 1e6), "connect_timeout_s", "must be in (0, 1e6] s")?;
        let f = &self.faults;
        check(f.delay_ms <= 60_000, "faults.delay_ms", "must be at most 60000 ms")?;
        let at = |v: Option<f64>| v.is_none_or(|v| v.is_finite() && (0.0..=1e7).contains(&v));
        check(at(f.silent_after_s), "faults.silent_after_s", "must be in [0, 1e7] s")?;
        check(at(f.hangup_after_s), "faults.hangup_after_s", "must be in [0, 1e7] s")?;
        self.device.firmware.validate().map_err(|e| InvalidSetting { field: device_field(e.field), ..e })?;
        let noise = self.device.position_noise;
        check(noise.iter().all(|v| v.is_finite() && *v >= 0.0), "device.position_noise", "must be finite and >= 0")?;
        check(self.device.initial.is_finite(), "device.initial", "must be finite")?;
        self.device.pwm.validate().map_err(|_| InvalidSetting { field: "device.pwm", problem: "is out of range" })?;
        Device::new(self.device).map(|_| ()).map_err(|e| {
            let field = match e {
                crate::sim::DeviceError::Plant(
                    sip_dynamics::Error::InvalidConfig { field, .. } | sip_dynamics::Error::InvalidParameter { field },
                ) => field,
                _ => "device.env",
            };
            InvalidSetting { field, problem: "is out of range" }
        })
    }
}

/// The rig's name of a firmware setting.
fn device_field(field: &'static str) -> &'static str {
    match field {
        "rate_hz" => "device.firmware.rate_hz",
        "watchdog_s" => "device.firmware.watchdog_s",
        "cart_limit_m" => "device.firmware.cart_limit_m",
        "angle_limit_rad" => "device.firmware.angle_limit_rad",
        "protocol" => "device.firmware.protocol",
        "mode" => "device.firmware.mode",
        f if f.starts_with("safety.") => f,
        _ => "device.firmware",
    }
}

/// How a rig session ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RigOutcome {
    /// The duration ran out.
    Completed,
    /// The host sent `Stop`.
    StoppedByHost,
    /// The rig hung up (fault injection).
    HungUp,
    /// Writing to the host failed.
    LinkLost,
    /// No hello and arm from the host within the connect timeout.
    HostSilent,
    /// Stopped by a signal (SIGINT, SIGTERM, SIGHUP): the motor was set to 0 V.
    Interrupted,
}

/// One row of the rig's log: the true state at each sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigLogRow {
    /// Device time, s.
    pub t_s: f64,
    /// Sample number.
    pub seq: u32,
    /// True state (of the double pendulum: the cart and the lower link).
    pub state: State,
    /// The double pendulum's true state (`None` for the single pendulum).
    pub double: Option<DipState>,
    /// Voltage applied over the step that led here, V.
    pub volts: f64,
    /// The sample as sent (encoder counts, flags).
    pub sample: Sample,
}

impl RigLogRow {
    /// The CSV header of `sip rig --log` for `pendulum`, in the order of [`RigLogRow::record`].
    pub fn header(pendulum: Pendulum) -> Vec<&'static str> {
        sip_link::log::state_header(pendulum)
    }

    /// The row's CSV fields.
    pub fn record(&self) -> Vec<String> {
        let state = match self.double {
            Some(d) => d.to_array().to_vec(),
            None => self.state.to_array().to_vec(),
        };
        sip_link::log::state_record(self.t_s, &state, &self.volts, &self.sample)
    }
}

/// What the rig reports (the JSON summary of `sip rig`).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RigReport {
    /// How the session ended.
    pub outcome: RigOutcome,
    /// Samples taken and sent (or dropped by fault injection).
    pub samples: u64,
    /// Commands applied.
    pub commands: u64,
    /// Commands that came too late for their sample (ignored).
    pub late_commands: u64,
    /// Times the watchdog zeroed the motor.
    pub watchdog_trips: u32,
    /// Device time of the first watchdog trip, s.
    pub first_watchdog_s: Option<f64>,
    /// Times the rig itself woke a period or more late (real time): its own overruns.
    pub overruns: u64,
    /// Samples skipped by those overruns (never sent).
    pub overrun_samples: u64,
    /// The firmware's latched fault at the end (`LimitSwitch`, `SoftLimit`, `Internal`), if any.
    pub latched: Option<String>,
    /// Decoder counters of what the host sent.
    #[serde(flatten)]
    pub decoder: DecoderStats,
    /// Largest true |alpha| while armed, deg.
    pub max_abs_alpha_deg: f64,
    /// Largest true |x| while armed, m.
    pub max_abs_x_m: f64,
    /// Voltage applied at the end, V.
    pub final_volts: f64,
    /// The voltage of the last command the host sent before `Stop` (a safe stop sends 0 V
    /// first), V; none when no command came.
    pub last_command_volts: Option<f32>,
    /// Largest lateness of a sample behind its absolute deadline, us (real time).
    pub max_wake_late_us: u64,
}

/// Why the rig could not run.
#[derive(Debug)]
pub enum RigError {
    /// A setting is invalid.
    Config(InvalidSetting),
}

impl std::fmt::Display for RigError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RigError::Config(s) => write!(f, "invalid rig settings: {s}"),
        }
    }
}

impl std::error::Error for RigError {}

/// The rig's end of the link: the frame reader and the transport.
struct Io<'a, L: Link> {
    link: &'a mut L,
    rx: FrameReader,
    lost: bool,
}

impl<L: Link> Io<'_, L> {
    fn send(&mut self, bytes: &[u8]) {
        if self.link.write_all(bytes).and_then(|_| self.link.flush()).is_err() {
            self.lost = true;
        }
    }

    fn send_msg(&mut self, msg: &Message) {
        self.send(Frame::new(msg).as_bytes());
    }

    /// Read until the instant `until`, handing every decoded message to `f`; returns true as
    /// soon as `f` returns true (the messages after it in the same read are still handed over),
    /// false when `until` passes or the link is lost.
    fn receive(&mut self, until: Instant, mut f: impl FnMut(Message) -> bool) -> bool {
        loop {
            let mut stop = false;
            while let Some(m) = self.rx.next_frame() {
                stop |= f(m);
            }
            if stop {
                return true;
            }
            let now = Instant::now();
            if now >= until || self.lost {
                return false;
            }
            self.link.set_read_timeout((until - now).min(Duration::from_millis(5)));
            let link = &mut *self.link;
            match self.rx.refill(|buf| link.read(buf)) {
                Ok(0) => std::thread::sleep(Duration::from_millis(1)),
                Ok(_) => {}
                Err(e) if matches!(e.kind(), ErrorKind::TimedOut | ErrorKind::WouldBlock | ErrorKind::Interrupted) => {}
                // EIO on a pty master: no host has the port open right now; keep waiting.
                Err(_) => std::thread::sleep(Duration::from_millis(1)),
            }
        }
    }
}

/// Wait for the host's hello (answered by the firmware) and its arm, until `deadline`.
/// `Ok(false)`: the host stayed silent (or `interrupted()` became true).
fn handshake<L: Link, C: Controller<N>, const N: usize>(
    io: &mut Io<'_, L>,
    dev: &mut Device<C, N>,
    deadline: Instant,
    interrupted: &dyn Fn() -> bool,
    broken: Option<Break>,
) -> Result<bool, RigError> {
    while !dev.core().is_armed() {
        if interrupted() {
            return Ok(false);
        }
        let until = deadline.min(Instant::now() + Duration::from_millis(100));
        let mut replies = Vec::new();
        let got = io.receive(until, |m| {
            let hello = matches!(m, Message::Hello(_));
            let arm = matches!(m, Message::Arm);
            // A hello of another version gets `Fault { Protocol }` and the device stays
            // disarmed, waiting for one it speaks.
            let (reply, fault) = dev.on_message(broken_in(m, broken, dev.seq()));
            replies.extend(fault.map(Message::Fault).into_iter().chain(reply));
            hello || arm
        });
        for r in &replies {
            io.send_msg(r);
        }
        if !got && Instant::now() >= deadline {
            return Ok(false);
        }
    }
    Ok(true)
}

/// Send what a sample produced (a fault first, then the sample, subject to fault injection);
/// returns whether the host can answer sample `k`.
fn emit<L: Link>(io: &mut Io<'_, L>, tick: &Tick, k: u64, t_dev: f64, f: &Faults) -> bool {
    let mut tick = *tick;
    let telemetry = matches!(tick.sample, Message::Telemetry(_) | Message::Telemetry3(_));
    if let (Some(s), false) = (tick.sample.status_mut(), telemetry) {
        match f.broken {
            Some(Break::Late) => *s &= !status::LATE_COMMAND,
            Some(Break::Latch) => *s &= !(status::LATCHED | status::LIMIT_SWITCH),
            _ => {}
        }
    }
    if let Some(fault) = tick.fault
        && !(f.broken == Some(Break::Latch) && matches!(fault.code, FaultCode::SoftLimit | FaultCode::LimitSwitch))
    {
        io.send_msg(&Message::Fault(fault));
    }
    let nth = |every: u32| every > 0 && (k + 1).is_multiple_of(every as u64);
    let silent = f.silent_after_s.is_some_and(|s| t_dev >= s);
    if silent || nth(f.drop_every) {
        return false;
    }
    let frame = Frame::new(&tick.sample);
    if nth(f.delay_every) && f.delay_ms > 0 {
        std::thread::sleep(Duration::from_millis(f.delay_ms));
    }
    let mut bytes = frame.as_bytes().to_vec();
    let corrupt = nth(f.corrupt_every);
    if corrupt {
        // Flip bits in the middle of the frame body (never into a delimiter).
        let i = bytes.len() / 2;
        bytes[i] ^= 0x5a;
        if bytes[i] == 0 {
            bytes[i] = 0x01;
        }
    }
    io.send(&bytes);
    !corrupt
}

/// What the host sent while the rig waited for the next sample.
#[derive(Debug, Default)]
struct Collected {
    stopped: bool,
    answered: bool,
    applied: u64,
    last_volts: Option<f32>,
}

/// Receive until `until`: every frame goes to the firmware (commands, `Stop`, a repeated
/// hello); in lock-step the answer to the current sample ends the wait.
fn collect<L: Link, C: Controller<N>, const N: usize>(
    io: &mut Io<'_, L>,
    dev: &mut Device<C, N>,
    until: Instant,
    pacing: Pacing,
    broken: Option<Break>,
) -> Collected {
    let mut c = Collected::default();
    let seq = dev.seq();
    let mut replies = Vec::new();
    io.receive(until, |m| match broken_in(m, broken, seq) {
        // A board that ignores Stop.
        Message::Stop if broken == Some(Break::Stop) => false,
        Message::Command(cmd) => {
            c.last_volts = Some(cmd.volts);
            let answered = cmd.seq == seq;
            c.answered |= answered;
            c.applied += u64::from(dev.command(cmd.seq, cmd.volts) == CommandOutcome::Applied);
            answered && pacing == Pacing::LockStep
        }
        Message::Stop => {
            let (reply, fault) = dev.on_message(Message::Stop);
            replies.extend(fault.map(Message::Fault).into_iter().chain(reply));
            c.stopped = true;
            true
        }
        m => {
            let (reply, fault) = dev.on_message(m);
            replies.extend(fault.map(Message::Fault).into_iter().chain(reply));
            false
        }
    });
    for r in &replies {
        io.send_msg(r);
    }
    if broken == Some(Break::Watchdog) && !c.answered && !c.stopped {
        // A board whose watchdog never trips: it answers for the host.
        dev.command(seq, dev.volts() as f32);
    }
    c
}

/// What a broken board makes of a frame from the host (the current sample is `seq`).
fn broken_in(m: Message, broken: Option<Break>, seq: u32) -> Message {
    match (broken, m) {
        (Some(Break::Version), Message::Hello(h)) => Message::Hello(Hello { version: PROTOCOL_VERSION, ..h }),
        (Some(Break::Future), Message::Command(c)) if c.seq.wrapping_sub(seq) <= u32::MAX / 2 => {
            Message::Command(CommandFrame { seq, ..c })
        }
        (Some(Break::NonFinite), Message::Command(c)) if !c.volts.is_finite() => {
            Message::Command(CommandFrame { volts: 0.0, ..c })
        }
        (_, m) => m,
    }
}

/// Run the rig on `link` until the duration ends, the host stops it, a hang-up is injected, or
/// `interrupted()` returns true (checked every sample; the motor is set to 0 V). In standalone
/// mode (`cfg.device.firmware.mode`) the firmware runs `controller`; in link mode it is unused.
pub fn run_rig<L: Link, C: Controller<N>, const N: usize>(
    link: &mut L,
    cfg: &RigConfig,
    controller: C,
    interrupted: &dyn Fn() -> bool,
    mut log: impl FnMut(&RigLogRow),
) -> Result<RigReport, RigError> {
    cfg.validate().map_err(RigError::Config)?;
    let mut dev = Device::with_controller(cfg.device, controller).map_err(|_| {
        RigError::Config(InvalidSetting { field: "device", problem: "is not a valid device configuration" })
    })?;
    let period = dev.period();
    // A board with a slow clock samples at 1.25 periods of the rate it announces.
    let wall_period = if cfg.faults.broken == Some(Break::Clock) { 1.25 * period } else { period };
    let mut io = Io { link, rx: FrameReader::new(), lost: false };
    let mut report = RigReport {
        outcome: RigOutcome::Completed,
        samples: 0,
        commands: 0,
        late_commands: 0,
        watchdog_trips: 0,
        first_watchdog_s: None,
        overruns: 0,
        overrun_samples: 0,
        latched: None,
        decoder: DecoderStats::default(),
        max_abs_alpha_deg: 0.0,
        max_abs_x_m: 0.0,
        final_volts: 0.0,
        last_command_volts: None,
        max_wake_late_us: 0,
    };
    let connect_deadline = Instant::now() + Duration::from_secs_f64(cfg.connect_timeout_s);
    if !handshake(&mut io, &mut dev, connect_deadline, interrupted, cfg.faults.broken)? {
        report.outcome = if interrupted() { RigOutcome::Interrupted } else { RigOutcome::HostSilent };
        report.decoder = io.rx.stats();
        return Ok(report);
    }
    let t0 = Instant::now();
    let n_max = (cfg.duration_s / period).round() as u64;
    let f = cfg.faults;
    let mut host_gone = false;
    let mut k: u64 = 0;
    loop {
        if interrupted() {
            dev.disarm();
            report.outcome = RigOutcome::Interrupted;
            break;
        }
        if cfg.pacing == Pacing::RealTime {
            let deadline = t0 + Duration::from_secs_f64(k as f64 * wall_period);
            let now = Instant::now();
            if now < deadline {
                std::thread::sleep(deadline - now);
            }
            let late = Instant::now().saturating_duration_since(deadline);
            let missed = (late.as_secs_f64() / wall_period).floor() as u64;
            if k > 0 && missed > 0 {
                // Stalled: skip to the sample that is due now (never past the end).
                let missed = missed.min(n_max.saturating_sub(k));
                dev.overrun(missed as u32);
                k += missed;
                report.overruns += 1;
                report.overrun_samples += missed;
            }
            let deadline = t0 + Duration::from_secs_f64(k as f64 * wall_period);
            let late_us = Instant::now().saturating_duration_since(deadline).as_micros() as u64;
            report.max_wake_late_us = report.max_wake_late_us.max(late_us);
        }
        let t_dev = k as f64 * period;
        if k > 0
            && let Some(fault) = dev.advance()
        {
            if fault.code == FaultCode::Watchdog {
                report.first_watchdog_s.get_or_insert(t_dev);
            }
            io.send_msg(&Message::Fault(fault));
        }
        if f.hangup_after_s.is_some_and(|h| t_dev >= h) {
            report.outcome = RigOutcome::HungUp;
            break;
        }
        let tick = dev.sample();
        let sample = sample_of(&tick.sample).unwrap_or_default();
        let (st, double) = (dev.state(), dev.double_state());
        report.samples += 1;
        // The largest tilt of any link from upright.
        let tilt = double.map_or(st.alpha.abs(), |d| d.alpha1.abs().max(d.alpha2.abs()));
        report.max_abs_alpha_deg = report.max_abs_alpha_deg.max(tilt.to_degrees());
        report.max_abs_x_m = report.max_abs_x_m.max(st.x.abs());
        log(&RigLogRow { t_s: t_dev, seq: sample.seq, state: st, double, volts: dev.volts(), sample });
        if k >= n_max {
            break;
        }
        let answerable = emit(&mut io, &tick, k, t_dev, &f);
        if io.lost {
            report.outcome = RigOutcome::LinkLost;
            break;
        }
        let standalone = matches!(cfg.device.firmware.mode, crate::core::Mode::Standalone(_));
        let until = match cfg.pacing {
            Pacing::RealTime => t0 + Duration::from_secs_f64((k + 1) as f64 * wall_period),
            // In lock-step, a sample the host cannot have received (or need not answer: the
            // device controls itself) gets no answer: do not wait.
            Pacing::LockStep if host_gone || !answerable || standalone => Instant::now() + Duration::from_millis(2),
            Pacing::LockStep => Instant::now() + Duration::from_secs(1),
        };
        let c = collect(&mut io, &mut dev, until, cfg.pacing, f.broken);
        report.commands += c.applied;
        report.last_command_volts = c.last_volts.or(report.last_command_volts);
        if cfg.pacing == Pacing::LockStep && answerable && !standalone {
            host_gone = !c.answered;
        }
        if c.stopped {
            report.outcome = RigOutcome::StoppedByHost;
            break;
        }
        k += 1;
    }
    report.watchdog_trips = dev.watchdog_trips();
    report.late_commands = dev.late_commands();
    report.latched = dev.core().latched().map(|c| format!("{c:?}"));
    report.decoder = io.rx.stats();
    report.final_volts = dev.volts();
    Ok(report)
}
