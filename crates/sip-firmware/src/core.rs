//! The device's logic, free of any peripheral or transport: messages in, messages out, the
//! voltage in force.
//!
//! Per sample period the board calls, in order: [`Core::end_period`] (the watchdog; the sample
//! counter moves on), [`Core::take_sample`] (encoders and limit switch in, the frame to send
//! out, the motor driven), and between samples [`Core::on_message`] for every frame the host
//! sent. Two modes:
//!
//! * **Link** (`sip deploy` on the host): the host runs the controller. Each `Command { seq,
//!   volts }` answering the current sample is held (clamped to +-10 V) and applied at the end
//!   of that sample's period, when the next sample is taken: the voltage over period `k + 1` is
//!   the answer to sample `k`, one whole sample of delay whatever the host's latency within the
//!   period (the delay the training's `actuation.delay_steps = 1` models). A repeat for the same
//!   sample replaces the held answer. One for an older sample is late (ignored, the
//!   `LATE_COMMAND` bit in the next sample). A command of exactly 0 V applies at once, late or
//!   not (stopping is never too late: the host's safe stop is a 0 V command, then `Stop`);
//!   without a fresh command for `watchdog_s` the motor goes to 0 V (`WATCHDOG` bit, one
//!   `Fault { Watchdog }` per trip) until the next command.
//! * **Standalone**: the device runs its own controller at the sample rate, through the same
//!   estimator and safety layer as the host loop (`sip-hil`), and streams `Telemetry` frames
//!   (the sample and its voltage) for `sip monitor` to record. Commands are ignored. Its
//!   controller's answer to sample `k` applies at the end of the period too, so a policy sees the
//!   same one sample of delay whichever side runs it.
//!
//! In both modes the device holds latched limits of its own, whatever the host does: the cart
//! beyond `cart_limit_m`, the pendulum beyond `angle_limit_rad` (off for the swing-up), the
//! end-of-track switch, an encoder count beyond 32 bits, a motor driver that fails. Each sets
//! 0 V, the `LATCHED` bit from then on and one `Fault` frame; only `Stop` then `Arm` clears it.
//! Every input is handled as a value: a frame that is not for the device, a command after
//! `Stop`, a flood of commands: each is a counter, never a panic.

use crate::hal::Board;
use sip_control::Controller;
use sip_dynamics::{Pendulum, SamplePeriod};
use sip_link::estimate::{Estimator, EstimatorConfig};
use sip_link::plant::Sample;
use sip_link::protocol::{Fault, FaultCode, Hello, Hello2, Message, OLDEST_VERSION, PROTOCOL_VERSION, status};
use sip_link::{Safety, SafetyConfig};

/// The voltage range of the IP02's motor, V.
pub const MAX_VOLTS: f32 = 10.0;

/// Who runs the controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Mode {
    /// The host, over the link.
    Link,
    /// The device itself, with this safety layer in front of the motor.
    Standalone(SafetyConfig),
}

/// Settings of the device.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoreConfig {
    /// Sample rate, Hz (`1..=20_000`). Default 50 (the paper's h = 1/50 s).
    pub rate_hz: u32,
    /// 0 V after this long without a fresh command (link mode), s; at least one sample period
    /// and at most 60 s. Default 0.1.
    pub watchdog_s: f64,
    /// Encoder resolutions and, in standalone mode, the velocity filter (the IP02's by
    /// default: 22.7485 um/count, 2 pi/4096 rad/count, 50 rad/s). `pendulum_zero_rad`: the
    /// angle at which the pendulum encoder reads 0 (0 armed upright, pi hanging).
    pub encoders: EstimatorConfig,
    /// The device's latched cart limit, m (`0 < v <= 0.407`, the track ends). Default 0.38.
    pub cart_limit_m: f64,
    /// The device's latched pendulum limit from upright, rad (`0 < v <= pi`), or `None` (the
    /// swing-up). Default 30 deg: wider than the host's 20 deg, so the host's safety layer acts
    /// first and this one catches a host that does not.
    pub angle_limit_rad: Option<f64>,
    /// Link or standalone.
    pub mode: Mode,
    /// The pendulum on the cart. Default single. The double pendulum's device reads the joint
    /// encoder (`encoders.joint_rad_per_count`), sends `Sensor3` samples (`Telemetry3` in
    /// standalone mode, whose controller then takes its six states) and holds its angle limit
    /// on both links.
    pub pendulum: Pendulum,
    /// The newest protocol version the device speaks (`1..=2`). Default 2. 1 is a device of
    /// before the double pendulum: it answers version 2's hello with `Fault { Protocol }` and
    /// version 1's with its `Hello` (a single pendulum only), as such a device's firmware does.
    pub protocol: u16,
}

impl Default for CoreConfig {
    fn default() -> Self {
        Self {
            rate_hz: SamplePeriod::PAPER_HZ,
            watchdog_s: 0.1,
            encoders: EstimatorConfig::default(),
            cart_limit_m: 0.38,
            angle_limit_rad: Some(30f64.to_radians()),
            mode: Mode::Link,
            pendulum: Pendulum::Single,
            protocol: PROTOCOL_VERSION,
        }
    }
}

/// A [`CoreConfig`] setting is out of range: the field and the rule.
pub type InvalidSetting = sip_link::InvalidSetting;

impl CoreConfig {
    /// Check every setting; the error names the first bad one.
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        let bad = |field, problem| Err(InvalidSetting { field, problem });
        if !(1..=20_000).contains(&self.rate_hz) {
            return bad("rate_hz", "must be in 1..=20000 Hz");
        }
        let w = self.watchdog_s;
        if !(w.is_finite() && w >= self.period_s() && w <= 60.0) {
            return bad("watchdog_s", "must be at least one sample period and at most 60 s");
        }
        let e = &self.encoders;
        let res_ok = |r: f64| r.is_finite() && r > 0.0 && r < 1.0;
        if !res_ok(e.cart_m_per_count) {
            return bad("encoders.cart_m_per_count", "must be in (0, 1) m/count");
        }
        if !res_ok(e.pendulum_rad_per_count) {
            return bad("encoders.pendulum_rad_per_count", "must be in (0, 1) rad/count");
        }
        if !(OLDEST_VERSION..=PROTOCOL_VERSION).contains(&self.protocol) {
            return bad("protocol", "must be 1 or 2");
        }
        if self.pendulum == Pendulum::Double && self.protocol < 2 {
            return bad("protocol", "must be 2 for the double pendulum (version 1 has no joint encoder)");
        }
        if self.pendulum == Pendulum::Double && !res_ok(e.joint_rad_per_count) {
            return bad("encoders.joint_rad_per_count", "must be in (0, 1) rad/count");
        }
        if !e.pendulum_zero_rad.is_finite() {
            return bad("encoders.pendulum_zero_rad", "must be finite");
        }
        let nyquist = core::f64::consts::PI * self.rate_hz as f64;
        if !(e.cutoff_rad_s.is_finite() && e.cutoff_rad_s > 0.0 && e.cutoff_rad_s < nyquist) {
            return bad("encoders.cutoff_rad_s", "must be in (0, pi * rate) rad/s");
        }
        let c = self.cart_limit_m;
        if !(c.is_finite() && c > 0.0 && c <= 0.407) {
            return bad("cart_limit_m", "must be in (0, 0.407] m (the track ends)");
        }
        if let Some(a) = self.angle_limit_rad
            && !(a.is_finite() && a > 0.0 && a <= core::f64::consts::PI)
        {
            return bad("angle_limit_rad", "must be in (0, pi] rad");
        }
        if let Mode::Standalone(s) = &self.mode {
            s.validate()?;
        }
        Ok(())
    }

    /// The sample period (`1 / rate_hz`).
    pub fn period(&self) -> SamplePeriod {
        SamplePeriod::from_hz(self.rate_hz.max(1) as f64).unwrap_or_default()
    }

    /// The sample period, s.
    pub fn period_s(&self) -> f64 {
        self.period().seconds()
    }
}

/// What the device made of a command frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CommandOutcome {
    /// It answers the current sample: applied.
    Applied,
    /// It answers an earlier sample, whose period has ended: ignored, and the next sample
    /// carries the `LATE_COMMAND` bit.
    Late,
    /// Not armed, latched, standalone, a non-finite voltage, or a `seq` from the future:
    /// ignored.
    Ignored,
}

/// The device's counters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Counters {
    /// Samples taken while armed.
    pub samples: u64,
    /// Commands applied.
    pub commands: u64,
    /// Commands that answered an earlier sample.
    pub late_commands: u64,
    /// Further commands for a sample already answered (the last one is in force).
    pub repeated_commands: u64,
    /// Commands ignored: not armed (a command after `Stop`), latched, standalone, non-finite,
    /// or from the future.
    pub ignored_commands: u64,
    /// Frames the device cannot act on (a device-to-host message, a hello of another version).
    pub protocol_errors: u64,
    /// Times the watchdog zeroed the motor.
    pub watchdog_trips: u32,
    /// Times a latched limit stopped the motor.
    pub latches: u32,
    /// Times the device missed its sample deadlines.
    pub overruns: u64,
}

/// The frames one sample produces, in order: an optional fault, then the sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tick {
    /// A fault that latched on this sample.
    pub fault: Option<Fault>,
    /// `Sensor` (link mode) or `Telemetry` (standalone); the double pendulum's `Sensor3` or
    /// `Telemetry3`.
    pub sample: Message,
}

/// A controller for link mode, where the host controls: always 0 V (it is never called).
#[derive(Debug, Clone, Copy, Default)]
pub struct HostControls;

impl<const N: usize> Controller<N> for HostControls {
    fn control(&mut self, _: &[f64; N]) -> f64 {
        0.0
    }
}

/// The device; `N` is the length of its standalone controller's state (4: the single pendulum,
/// 6: the double).
#[derive(Debug, Clone)]
pub struct Core<C = HostControls, const N: usize = 4> {
    cfg: CoreConfig,
    controller: C,
    estimator: Estimator,
    safety: Safety,
    armed: bool,
    seq: u32,
    volts: f32,
    held: Option<f32>,
    fresh: bool,
    last_answered: u32,
    watchdog: bool,
    late: bool,
    overrun: bool,
    latched: Option<FaultCode>,
    counters: Counters,
}

impl Core<HostControls> {
    /// A link-mode device (the host controls); the settings must be valid.
    pub fn link(cfg: CoreConfig) -> Result<Self, InvalidSetting> {
        Self::new(CoreConfig { mode: Mode::Link, ..cfg }, HostControls)
    }
}

impl<C: Controller<N>, const N: usize> Core<C, N> {
    /// A device, disarmed; `controller` runs in standalone mode (a controller of the pendulum
    /// the settings name: 4 states for the single pendulum, 6 for the double).
    pub fn new(cfg: CoreConfig, controller: C) -> Result<Self, InvalidSetting> {
        cfg.validate()?;
        if matches!(cfg.mode, Mode::Standalone(_)) && N != cfg.pendulum.state_len() {
            return Err(InvalidSetting {
                field: "pendulum",
                problem: "is not the standalone controller's (4 states: single, 6: double)",
            });
        }
        let safety = match cfg.mode {
            Mode::Standalone(s) => s,
            Mode::Link => SafetyConfig::default(),
        };
        Ok(Self {
            cfg,
            controller,
            estimator: Estimator::new(cfg.encoders, cfg.period_s()),
            safety: Safety::new(safety),
            armed: false,
            seq: 0,
            volts: 0.0,
            held: None,
            fresh: false,
            last_answered: 0,
            watchdog: false,
            late: false,
            overrun: false,
            latched: None,
            counters: Counters::default(),
        })
    }

    /// The settings.
    pub fn config(&self) -> &CoreConfig {
        &self.cfg
    }

    /// The current sample number.
    pub fn seq(&self) -> u32 {
        self.seq
    }

    /// Armed: sampling, and the motor follows the commands (or the device's controller).
    pub fn is_armed(&self) -> bool {
        self.armed
    }

    /// The voltage in force, V.
    pub fn volts(&self) -> f32 {
        self.volts
    }

    /// The watchdog holds the motor at 0 V.
    pub fn watchdog_tripped(&self) -> bool {
        self.watchdog
    }

    /// The latched fault holding the motor at 0 V, if any.
    pub fn latched(&self) -> Option<FaultCode> {
        self.latched
    }

    /// The counters.
    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    /// The device's answer to a host's version-2 hello (its rate, encoder resolutions and
    /// whether the joint encoder is fitted).
    pub fn hello(&self) -> Hello2 {
        let e = &self.cfg.encoders;
        Hello2 {
            version: PROTOCOL_VERSION,
            rate_hz: self.cfg.rate_hz,
            cart_m_per_count: e.cart_m_per_count as f32,
            pendulum_rad_per_count: e.pendulum_rad_per_count as f32,
            joint_rad_per_count: match self.cfg.pendulum {
                Pendulum::Single => 0.0,
                Pendulum::Double => e.joint_rad_per_count as f32,
            },
        }
    }

    /// The answer to a host's hello of `version`: [`Core::hello`] for version 2 (from a device
    /// that speaks it); for version 1 (an old host) the version-1 `Hello` of a single pendulum,
    /// or `Fault { Protocol }` from the double pendulum, which an old host cannot run;
    /// `Fault { Protocol }` for any other.
    pub fn answer_hello(&mut self, version: u16) -> Message {
        let h = self.hello();
        match (version, self.cfg.pendulum) {
            (PROTOCOL_VERSION, _) if self.cfg.protocol >= PROTOCOL_VERSION => Message::Hello2(h),
            (OLDEST_VERSION, Pendulum::Single) => Message::Hello(Hello {
                version: OLDEST_VERSION,
                rate_hz: h.rate_hz,
                cart_m_per_count: h.cart_m_per_count,
                pendulum_rad_per_count: h.pendulum_rad_per_count,
            }),
            _ => {
                self.counters.protocol_errors += 1;
                Message::Fault(Fault { code: FaultCode::Protocol, seq: self.seq })
            }
        }
    }

    /// Start sampling from `seq` 0, latches cleared, the controller reset. Arming an armed
    /// device changes nothing.
    pub fn arm(&mut self) {
        if self.armed {
            return;
        }
        self.armed = true;
        self.seq = 0;
        self.last_answered = 0;
        self.fresh = false;
        self.watchdog = false;
        self.late = false;
        self.overrun = false;
        self.latched = None;
        self.volts = 0.0;
        self.held = None;
        self.controller.reset();
        self.estimator = Estimator::new(self.cfg.encoders, self.cfg.period_s());
        self.safety = Safety::new(*self.safety.config());
    }

    /// Stop: 0 V, disarmed.
    pub fn disarm(&mut self) {
        self.armed = false;
        self.volts = 0.0;
        self.held = None;
    }

    /// Act on a frame from the host; returns the frame to answer with, if any. A `Command`
    /// changes [`Core::volts`]: the board drives the motor with it (see [`Core::on_message_driving`]).
    pub fn on_message(&mut self, msg: Message) -> Option<Message> {
        match msg {
            Message::Hello(h) => Some(self.answer_hello(h.version)),
            Message::Arm => {
                self.arm();
                None
            }
            Message::Stop => {
                self.disarm();
                // The acknowledgement: the host knows the motor is off and the device disarmed.
                Some(Message::Stop)
            }
            Message::Command(c) => {
                self.command(c.seq, c.volts);
                None
            }
            Message::Sensor(_)
            | Message::Fault(_)
            | Message::Telemetry(_)
            | Message::Hello2(_)
            | Message::Sensor3(_)
            | Message::Telemetry3(_) => {
                self.counters.protocol_errors += 1;
                None
            }
        }
    }

    /// [`Core::on_message`], then the motor driven at the voltage in force (a driver that
    /// fails latches the device); returns the answer and, when the driver failed, the fault.
    pub fn on_message_driving(&mut self, msg: Message, board: &mut impl Board) -> (Option<Message>, Option<Fault>) {
        let reply = self.on_message(msg);
        let fault = self.drive(board);
        (reply, fault)
    }

    /// A command for sample `seq` arrived (while the current sample is [`Core::seq`]).
    pub fn command(&mut self, seq: u32, volts: f32) -> CommandOutcome {
        if !self.armed || self.latched.is_some() || !volts.is_finite() || matches!(self.cfg.mode, Mode::Standalone(_)) {
            self.counters.ignored_commands += 1;
            return CommandOutcome::Ignored;
        }
        let behind = self.seq.wrapping_sub(seq);
        if behind != 0 {
            if behind <= u32::MAX / 2 {
                self.late = true;
                self.counters.late_commands += 1;
                if volts == 0.0 {
                    // Stopping is never too late; the watchdog's window stays as it was.
                    self.volts = 0.0;
                }
                return CommandOutcome::Late;
            }
            self.counters.ignored_commands += 1;
            return CommandOutcome::Ignored;
        }
        if self.fresh {
            self.counters.repeated_commands += 1;
        } else {
            self.counters.commands += 1;
        }
        let v = volts.clamp(-MAX_VOLTS, MAX_VOLTS);
        if v == 0.0 {
            // Stopping is never too late, nor held.
            self.volts = 0.0;
        }
        self.held = Some(v);
        self.fresh = true;
        self.last_answered = seq;
        self.watchdog = false;
        CommandOutcome::Applied
    }

    /// The end of the current sample period: the watchdog (link mode) decides the voltage of
    /// the next period, and the sample number moves on. Returns the watchdog's fault when it
    /// tripped now.
    pub fn end_period(&mut self) -> Option<Fault> {
        let mut tripped = false;
        let held = self.held.take();
        if !self.armed || self.latched.is_some() {
            self.volts = 0.0;
        } else if let Some(v) = held {
            // The answer to the sample whose period ends (the host's, or in standalone mode the
            // device's own controller's): in force for the next period.
            self.volts = v;
        } else if self.cfg.mode == Mode::Link {
            let since = self.seq.wrapping_sub(self.last_answered);
            if !self.fresh && since as f64 * self.cfg.period_s() >= self.cfg.watchdog_s - 1e-9 {
                if !self.watchdog {
                    self.counters.watchdog_trips += 1;
                    tripped = true;
                }
                self.watchdog = true;
                self.volts = 0.0;
            }
        }
        self.fresh = false;
        self.seq = self.seq.wrapping_add(1);
        tripped.then_some(Fault { code: FaultCode::Watchdog, seq: self.seq })
    }

    /// The device missed its deadlines for `missed` samples (it was stalled): they were never
    /// taken, the command in force stays in force through them (a stalled board runs no
    /// watchdog), the next sample carries `DEVICE_OVERRUN`, and the watchdog's window starts
    /// afresh: the device's own stall is not blamed on the host. The board steps through them
    /// with [`Core::end_period_stalled`].
    pub fn overrun(&mut self) {
        self.overrun = true;
        self.counters.overruns += 1;
        if self.armed {
            self.last_answered = self.seq;
        }
    }

    /// One missed sample of a stall: the sample number moves on, the command stays in force.
    pub fn end_period_stalled(&mut self) {
        self.fresh = true;
        let _ = self.end_period();
    }

    fn latch(&mut self, code: FaultCode) -> Option<Fault> {
        self.volts = 0.0;
        if self.latched.is_some() {
            return None;
        }
        self.latched = Some(code);
        self.counters.latches += 1;
        Some(Fault { code, seq: self.seq })
    }

    /// Drive the motor at the voltage in force; a driver that fails latches `Internal`.
    pub fn drive(&mut self, board: &mut impl Board) -> Option<Fault> {
        if board.drive(self.volts).is_ok() {
            return None;
        }
        let f = self.latch(FaultCode::Internal);
        let _ = board.drive(0.0);
        f
    }

    /// Take the sample: the encoders and the limit switch from `board`; the latched limits;
    /// in standalone mode the controller; the motor driven. Returns what to send. The double
    /// pendulum's device on a board without a joint encoder latches `Internal` (a missing
    /// peripheral).
    pub fn take_sample(&mut self, board: &mut impl Board) -> Tick {
        let (cart, pendulum, mut overflow) = board.positions();
        let joint = match self.cfg.pendulum {
            Pendulum::Single => None,
            Pendulum::Double => {
                let (j, o) = board.joint().unwrap_or((0, true));
                overflow |= o;
                Some(j)
            }
        };
        let switch = board.limit_switch();
        let mut tick = self.sample3(cart, pendulum, joint, switch, overflow);
        if let Some(f) = self.drive(board) {
            tick.fault = tick.fault.or(Some(f));
            match &mut tick.sample {
                Message::Telemetry(t) => t.volts = 0.0,
                Message::Telemetry3(t) => t.volts = 0.0,
                _ => {}
            }
            if let Some(s) = tick.sample.status_mut() {
                *s |= status::LATCHED;
            }
        }
        tick
    }

    /// The sample of counts `cart` and `pendulum` with the limit switch `switch` (and
    /// `overflow`: a count beyond 32 bits): the latched limits, then in standalone mode the
    /// controller. The voltage for the next period is [`Core::volts`] afterwards.
    pub fn sample(&mut self, cart: i32, pendulum: i32, switch: bool, overflow: bool) -> Tick {
        self.sample3(cart, pendulum, None, switch, overflow)
    }

    /// [`Core::sample`] with the double pendulum's joint encoder `joint` (counts; `None` for
    /// the single pendulum): both links are held to the angle limit, and the sample is a
    /// `Sensor3` frame.
    pub fn sample3(&mut self, cart: i32, pendulum: i32, joint: Option<i32>, switch: bool, overflow: bool) -> Tick {
        let mut fault = None;
        let raw = Sample {
            seq: self.seq,
            device_time_us: libm::round(self.seq as f64 * 1e6 / self.cfg.rate_hz as f64) as u64,
            cart_counts: cart,
            pendulum_counts: pendulum,
            joint_counts: joint,
            status: 0,
        };
        if self.armed {
            self.counters.samples += 1;
            let (x, a) = self.estimator.positions(&raw);
            let from_upright = |a: f64| libm::fabs(sip_control::swingup::wrap_angle(a));
            let tilt = match joint {
                Some(_) => from_upright(a).max(from_upright(self.estimator.upper_angle(&raw))),
                None => from_upright(a),
            };
            let angle_out = self.cfg.angle_limit_rad.is_some_and(|l| tilt > l);
            let code = if switch {
                Some(FaultCode::LimitSwitch)
            } else if overflow {
                Some(FaultCode::Internal)
            } else if libm::fabs(x) > self.cfg.cart_limit_m || angle_out {
                Some(FaultCode::SoftLimit)
            } else {
                None
            };
            if let Some(code) = code {
                fault = self.latch(code);
            }
            if let Mode::Standalone(_) = self.cfg.mode {
                let obs: [f64; N] = self.estimator.observe(&raw);
                // The cart and each link's angle, as the host loop judges them.
                let stop = self.safety.check_positions(&obs, 0.0).or(self.safety.check_speed(obs[N / 2]));
                let cmd = self.controller.control(&obs);
                let v = self.safety.filter(cmd, self.cfg.period_s());
                if stop.is_some() {
                    fault = fault.or(self.latch(FaultCode::SoftLimit));
                }
                if self.latched.is_none() {
                    // Applied at the end of the period, as a host's command is.
                    self.held = Some(v as f32);
                }
            }
        }
        let mut flags = 0;
        if self.armed {
            flags |= status::ARMED;
        }
        if self.watchdog {
            flags |= status::WATCHDOG;
        }
        if switch {
            flags |= status::LIMIT_SWITCH;
        }
        if core::mem::take(&mut self.late) {
            flags |= status::LATE_COMMAND;
        }
        if core::mem::take(&mut self.overrun) {
            flags |= status::DEVICE_OVERRUN;
        }
        if self.latched.is_some() {
            flags |= status::LATCHED;
        }
        let sample = match self.cfg.mode {
            Mode::Link => Sample { status: flags, ..raw }.to_message(),
            Mode::Standalone(_) => {
                // The controller's answer to this sample (in force from the next).
                let volts = if self.latched.is_some() { 0.0 } else { self.held.unwrap_or(self.volts) };
                Sample { status: flags, ..raw }.to_telemetry(volts)
            }
        };
        Tick { fault, sample }
    }
}
