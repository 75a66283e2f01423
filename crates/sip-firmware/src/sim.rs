//! The simulated board: the plant of `sip-dynamics` behind simulated peripherals (16-bit
//! quadrature counters that wrap, a PWM channel and direction pin driving the motor through
//! [`PwmConfig`], the end-of-track switch), with the firmware [`Core`] on top. [`Device`] is
//! what the virtual rig (`sip rig`, real time over a serial link) and the in-process
//! [`SimPlant`] (virtual time) both run, so every simulated session runs the firmware's code.

use crate::core::{CommandOutcome, Core, CoreConfig, HostControls, Mode, Tick};
use crate::hal::{Encoder, Motor, Peripherals, PwmConfig, QuadratureEncoder};
use core::convert::Infallible;
use embedded_hal::digital::{ErrorType as PinErrorType, InputPin, OutputPin};
use embedded_hal::pwm::{ErrorKind as PwmErrorKind, ErrorType as PwmErrorType, SetDutyCycle};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use sip_control::Controller;
use sip_dynamics::dip::DipState;
use sip_dynamics::dip_env::{DipEnv, DipEnvConfig};
use sip_dynamics::{Env, EnvConfig, Pendulum, SipRng, State};
use sip_link::plant::{ErrorKind, ErrorType, Plant, Sample};
use sip_link::protocol::{Fault, Message};

/// Half-length of the IP02 track from the centre to the end stops, m (usable travel 0.814 m).
pub const TRACK_END_M: f64 = 0.407;

/// The simulated timer's PWM resolution: an 84 MHz timer at 20 kHz (an STM32F4's).
pub const SIM_MAX_DUTY: u16 = 4200;

/// A simulated 16-bit quadrature counter.
#[derive(Debug, Clone, Copy, Default)]
pub struct SimEncoder {
    /// The raw counter.
    pub raw: u32,
}

impl QuadratureEncoder for SimEncoder {
    const BITS: u32 = 16;
    fn raw(&mut self) -> u32 {
        self.raw & 0xffff
    }
}

/// A simulated PWM channel; `fail` makes every call fail (a driver fault).
#[derive(Debug, Clone, Copy, Default)]
pub struct SimPwm {
    /// The duty in force.
    pub duty: u16,
    /// Fail every call.
    pub fail: bool,
}

impl PwmErrorType for SimPwm {
    type Error = PwmErrorKind;
}

impl SetDutyCycle for SimPwm {
    fn max_duty_cycle(&self) -> u16 {
        SIM_MAX_DUTY
    }
    fn set_duty_cycle(&mut self, duty: u16) -> Result<(), PwmErrorKind> {
        if self.fail {
            self.duty = 0;
            return Err(PwmErrorKind::Other);
        }
        self.duty = duty.min(SIM_MAX_DUTY);
        Ok(())
    }
}

/// A simulated output pin.
#[derive(Debug, Clone, Copy, Default)]
pub struct SimPin {
    /// The level.
    pub high: bool,
}

impl PinErrorType for SimPin {
    type Error = Infallible;
}

impl OutputPin for SimPin {
    fn set_low(&mut self) -> Result<(), Infallible> {
        self.high = false;
        Ok(())
    }
    fn set_high(&mut self) -> Result<(), Infallible> {
        self.high = true;
        Ok(())
    }
}

impl InputPin for SimPin {
    fn is_high(&mut self) -> Result<bool, Infallible> {
        Ok(self.high)
    }
    fn is_low(&mut self) -> Result<bool, Infallible> {
        Ok(!self.high)
    }
}

/// The simulated board's peripherals.
pub type SimPeripherals = Peripherals<SimEncoder, SimEncoder, SimPwm, SimPin, SimPin>;

/// Settings of a simulated device.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DeviceConfig {
    /// The plant: parameters, integrator, disturbances (tap, play, voltage noise),
    /// randomisation. Its `dt` is replaced by the firmware's sample period, its limits and
    /// sensor model too (the device simulates past 12 deg, stops at the track ends, and
    /// reports encoder counts).
    pub env: EnvConfig,
    /// Initial state.
    pub initial: State,
    /// Encoder noise before quantisation, `[cart m, pendulum rad]` standard deviations.
    pub position_noise: [f64; 2],
    /// Seed of the disturbances and noise.
    pub seed: u64,
    /// The motor driver's mapping (the simulated bridge applies its inverse).
    pub pwm: PwmConfig,
    /// The firmware's settings: rate, watchdog, encoders (`pendulum_zero_rad`: where the
    /// pendulum encoder reads 0, pi for a swing-up from hanging), latched limits, mode.
    pub firmware: CoreConfig,
    /// The pendulum encoder's mounting error, rad: it reads the angle plus this (a rig whose
    /// upright is not where its encoder says). Default 0.
    pub alpha_offset_rad: f64,
    /// The amplifier's bias, V: the motor sees the commanded voltage plus this. Default 0.
    pub volts_bias: f64,
    /// The double pendulum in place of the single one (`env` and `initial` are then unused,
    /// and the firmware reads a joint encoder). Default `None`.
    pub double: Option<DoubleRig>,
}

/// The double pendulum of a simulated device.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DoubleRig {
    /// The plant: parameters, integrator, disturbances, randomisation; its `dt`, limits and
    /// sensor model are replaced as the single pendulum's are.
    pub env: DipEnvConfig,
    /// Initial state.
    pub initial: DipState,
    /// The joint encoder's noise before quantisation, rad (standard deviation; the cart's and
    /// the pivot's are [`DeviceConfig::position_noise`]).
    pub joint_noise: f64,
}

impl Default for DoubleRig {
    fn default() -> Self {
        Self {
            env: DipEnvConfig::default(),
            initial: DipState { alpha1: 0.02, alpha2: 0.02, ..DipState::default() },
            joint_noise: 0.0,
        }
    }
}

/// The plant a simulated device carries.
#[expect(
    clippy::large_enum_variant,
    reason = "both plants take over a kilobyte; a box would add an indirection to every step for a fifth of it"
)]
#[derive(Debug)]
enum Model {
    Single(Env),
    Double(DipEnv),
}

impl Default for DeviceConfig {
    fn default() -> Self {
        Self {
            env: EnvConfig::default(),
            initial: State::new(0.0, 0.02, 0.0, 0.0),
            position_noise: [0.0; 2],
            seed: 0,
            pwm: PwmConfig::default(),
            firmware: CoreConfig::default(),
            alpha_offset_rad: 0.0,
            volts_bias: 0.0,
            double: None,
        }
    }
}

/// Why a simulated device could not be built.
#[derive(Debug, Clone, PartialEq)]
pub enum DeviceError {
    /// A firmware setting (the field and the rule).
    Firmware(sip_link::InvalidSetting),
    /// The PWM mapping.
    Pwm(crate::hal::BadPwm),
    /// The plant's settings or the noise.
    Plant(sip_dynamics::Error),
}

impl core::fmt::Display for DeviceError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            DeviceError::Firmware(s) => write!(f, "firmware: {s}"),
            DeviceError::Pwm(p) => write!(f, "{p}"),
            DeviceError::Plant(e) => write!(f, "plant: {e}"),
        }
    }
}

impl std::error::Error for DeviceError {}

/// The simulated rig: the plant, its peripherals, and the firmware core.
#[derive(Debug)]
pub struct Device<C = HostControls, const N: usize = 4> {
    plant: Model,
    cfg: DeviceConfig,
    rng: SipRng,
    core: Core<C, N>,
    board: SimPeripherals,
    at_end_stop: bool,
}

impl Device<HostControls> {
    /// A link-mode device at its initial state, disarmed.
    pub fn new(cfg: DeviceConfig) -> Result<Self, DeviceError> {
        let cfg = DeviceConfig { firmware: CoreConfig { mode: Mode::Link, ..cfg.firmware }, ..cfg };
        Device::with_controller(cfg, HostControls)
    }
}

fn counts(v: f64, per_count: f64) -> u32 {
    // Two's complement into the 16-bit counter (its offset 0x8000: mid-range at the zero).
    (libm::round(v / per_count) as i64).wrapping_add(0x8000) as u32 & 0xffff
}

impl<C: Controller<N>, const N: usize> Device<C, N> {
    /// A device running `controller` when its mode is standalone, disarmed.
    pub fn with_controller(cfg: DeviceConfig, controller: C) -> Result<Self, DeviceError> {
        let pendulum = if cfg.double.is_some() { Pendulum::Double } else { Pendulum::Single };
        let cfg = DeviceConfig { firmware: CoreConfig { pendulum, ..cfg.firmware }, ..cfg };
        let fw = cfg.firmware;
        let core = Core::new(fw, controller).map_err(DeviceError::Firmware)?;
        cfg.pwm.validate().map_err(DeviceError::Pwm)?;
        if !cfg.position_noise.iter().all(|v| v.is_finite() && *v >= 0.0) {
            return Err(DeviceError::Plant(sip_dynamics::Error::config("position_noise", "must be finite and >= 0")));
        }
        if !(cfg.alpha_offset_rad.is_finite() && cfg.alpha_offset_rad.abs() <= 0.2) {
            return Err(DeviceError::Plant(sip_dynamics::Error::config(
                "alpha_offset_rad",
                "must be within +-0.2 rad",
            )));
        }
        if !(cfg.volts_bias.is_finite() && cfg.volts_bias.abs() <= 2.0) {
            return Err(DeviceError::Plant(sip_dynamics::Error::config("volts_bias", "must be within +-2 V")));
        }
        let plant = match cfg.double {
            None => {
                let env_cfg = EnvConfig {
                    dt: fw.period(),
                    x_limit: TRACK_END_M,
                    alpha_limit: 1e6,
                    max_steps: 0,
                    sensor: Default::default(),
                    ..cfg.env
                };
                let mut env = Env::new(env_cfg, cfg.seed).map_err(DeviceError::Plant)?;
                env.reset_to(cfg.initial).map_err(DeviceError::Plant)?;
                Model::Single(env)
            }
            Some(d) => {
                if !(d.joint_noise.is_finite() && d.joint_noise >= 0.0) {
                    return Err(DeviceError::Plant(sip_dynamics::Error::config(
                        "double.joint_noise",
                        "must be finite and >= 0",
                    )));
                }
                let env_cfg = DipEnvConfig {
                    dt: fw.period(),
                    x_limit: TRACK_END_M,
                    alpha_limit: 1e6,
                    max_steps: 0,
                    sensor: Default::default(),
                    ..d.env
                };
                let mut env = DipEnv::new(env_cfg, cfg.seed).map_err(DeviceError::Plant)?;
                env.reset_to(d.initial).map_err(DeviceError::Plant)?;
                Model::Double(env)
            }
        };
        // The board powers up with the encoders at their zero (the counters mid-range).
        let zero = SimEncoder { raw: 0x8000 };
        let board = Peripherals {
            cart: Encoder::new(zero),
            pendulum: Encoder::new(zero),
            joint: cfg.double.map(|_| Encoder::new(zero)),
            motor: Motor::new(SimPwm::default(), SimPin::default(), cfg.pwm),
            limit: SimPin::default(),
        };
        Ok(Self { plant, cfg, rng: SipRng::seed_from_u64(cfg.seed ^ 0x5eed), core, board, at_end_stop: false })
    }

    /// The firmware core (its counters, latches).
    pub fn core(&self) -> &Core<C, N> {
        &self.core
    }

    /// The simulated peripherals (to inject a driver fault: `board_mut().motor.pwm.fail`).
    pub fn board_mut(&mut self) -> &mut SimPeripherals {
        &mut self.board
    }

    /// Start sampling: sample 0 is the current state.
    pub fn arm(&mut self) {
        self.core.arm();
        let _ = self.core.drive(&mut self.board);
    }

    /// Disarm: 0 V from now on.
    pub fn disarm(&mut self) {
        self.core.disarm();
        let _ = self.core.drive(&mut self.board);
    }

    /// Sample period, s.
    pub fn period(&self) -> f64 {
        self.cfg.firmware.period_s()
    }

    /// The current sample number.
    pub fn seq(&self) -> u32 {
        self.core.seq()
    }

    /// The true state (of the double pendulum: the cart and the lower link).
    pub fn state(&self) -> State {
        match &self.plant {
            Model::Single(env) => env.state(),
            Model::Double(env) => {
                let s = env.state();
                State::new(s.x, s.alpha1, s.x_dot, s.alpha1_dot)
            }
        }
    }

    /// The double pendulum's true state (`None` for the single pendulum).
    pub fn double_state(&self) -> Option<DipState> {
        match &self.plant {
            Model::Single(_) => None,
            Model::Double(env) => Some(env.state()),
        }
    }

    /// The voltage the simulated bridge puts on the motor, V.
    pub fn volts(&self) -> f64 {
        let m = &self.board.motor;
        m.config().volts(m.pwm.duty, SIM_MAX_DUTY, m.dir.high) as f64
    }

    /// Times the watchdog zeroed the motor.
    pub fn watchdog_trips(&self) -> u32 {
        self.core.counters().watchdog_trips
    }

    /// Commands that arrived after their sample's period had ended.
    pub fn late_commands(&self) -> u64 {
        self.core.counters().late_commands
    }

    /// The cart is at an end stop (the simulation holds there).
    pub fn at_end_stop(&self) -> bool {
        self.at_end_stop
    }

    /// A frame from the host; returns the frames to answer with (an answer, a fault).
    pub fn on_message(&mut self, msg: Message) -> (Option<Message>, Option<Fault>) {
        self.core.on_message_driving(msg, &mut self.board)
    }

    /// A command for sample `seq` arrived (while the current sample is [`Device::seq`]).
    pub fn command(&mut self, seq: u32, volts: f32) -> CommandOutcome {
        let r = self.core.command(seq, volts);
        let _ = self.core.drive(&mut self.board);
        r
    }

    fn step_plant(&mut self) {
        if !self.at_end_stop {
            let v = self.volts() + self.cfg.volts_bias;
            let stopped = match &mut self.plant {
                Model::Single(env) => env.step(v).map(|s| s.terminated),
                Model::Double(env) => env.step(v).map(|s| s.terminated),
            };
            // A step that fails (a state gone non-finite) holds the cart too.
            self.at_end_stop = stopped.unwrap_or(true);
        }
        self.board.limit.high = self.at_end_stop;
    }

    /// The device stalled (it missed its sample deadlines) for `missed` samples: the plant runs
    /// on through them with the command in force, none of them is sent, and the next sample
    /// carries `DEVICE_OVERRUN`.
    pub fn overrun(&mut self, missed: u32) {
        for _ in 0..missed {
            self.step_plant();
            self.core.end_period_stalled();
            let _ = self.core.drive(&mut self.board);
        }
        if missed > 0 {
            self.core.overrun();
        }
    }

    /// Advance one sample period: the plant steps through the period that ends with what the
    /// bridge applied over it, then the firmware ends the period (the answer to its sample
    /// comes into force, or the watchdog's 0 V) and the sample number moves on. Returns the
    /// watchdog's fault when it tripped on this step (or a driver fault).
    pub fn advance(&mut self) -> Option<Fault> {
        self.step_plant();
        let f = self.core.end_period();
        let d = self.core.drive(&mut self.board);
        f.or(d)
    }

    /// Take the sample of the current state (encoder noise, quantisation, the 16-bit counters)
    /// through the firmware: what it sends.
    pub fn sample(&mut self) -> Tick {
        // (x, the pivot's angle, the joint's relative angle)
        let (x, a, joint) = match &self.plant {
            Model::Single(env) => (env.state().x, env.state().alpha, None),
            Model::Double(env) => {
                let s = env.state();
                (s.x, s.alpha1, Some((s.alpha2 - s.alpha1, self.cfg.double.map_or(0.0, |d| d.joint_noise))))
            }
        };
        let mut noise =
            |sd: f64| if sd > 0.0 { Normal::new(0.0, sd).map(|d| d.sample(&mut self.rng)).unwrap_or(0.0) } else { 0.0 };
        let x = x + noise(self.cfg.position_noise[0]);
        let a = a + self.cfg.alpha_offset_rad + noise(self.cfg.position_noise[1]);
        let joint = joint.map(|(j, sd)| j + noise(sd));
        let enc = self.cfg.firmware.encoders;
        self.board.cart.hw.raw = counts(x, enc.cart_m_per_count);
        self.board.pendulum.hw.raw = counts(a - enc.pendulum_zero_rad, enc.pendulum_rad_per_count);
        if let (Some(j), Some(e)) = (joint, self.board.joint.as_mut()) {
            e.hw.raw = counts(j, enc.joint_rad_per_count);
        }
        self.board.limit.high = self.at_end_stop;
        self.core.take_sample(&mut self.board)
    }
}

/// The host's view of a sample frame.
pub fn sample_of(msg: &Message) -> Option<Sample> {
    match *msg {
        Message::Sensor(s) => Some(Sample::from(s)),
        Message::Sensor3(s) => Some(Sample::from(s)),
        _ => Sample::from_telemetry(msg).map(|(s, _)| s),
    }
}

/// The in-process plant: a [`Device`] in virtual time. `read_sample` advances the simulation
/// one period (with the command written for the previous sample, or the watchdog's 0 V when
/// none came); nothing sleeps, so a 10 s run takes milliseconds.
#[derive(Debug)]
pub struct SimPlant {
    device: Device,
    started: bool,
}

impl SimPlant {
    /// An armed simulated plant.
    pub fn new(cfg: DeviceConfig) -> Result<Self, DeviceError> {
        let mut device = Device::new(cfg)?;
        device.arm();
        Ok(Self { device, started: false })
    }

    /// The simulated device (true state, watchdog counters).
    pub fn device(&self) -> &Device {
        &self.device
    }
}

impl ErrorType for SimPlant {
    type Error = ErrorKind;
}

impl Plant for SimPlant {
    fn read_sample(&mut self) -> Result<Sample, ErrorKind> {
        if self.started {
            let _ = self.device.advance();
        }
        self.started = true;
        if self.device.at_end_stop() {
            return Err(ErrorKind::DeviceFault);
        }
        let t = self.device.sample();
        if t.fault.is_some() {
            return Err(ErrorKind::DeviceFault);
        }
        sample_of(&t.sample).ok_or(ErrorKind::Other)
    }

    fn write_command(&mut self, seq: u32, volts: f32) -> Result<(), ErrorKind> {
        self.device.command(seq, volts);
        Ok(())
    }

    fn safe_stop(&mut self) -> Result<(), ErrorKind> {
        self.device.disarm();
        Ok(())
    }
}
