//! The simulated device: the plant of `sip-dynamics` behind encoders, a sample clock and a
//! watchdog. [`Device`] is the core that both the in-process [`SimPlant`] (virtual time) and the
//! virtual rig (`sip rig`, real time over a serial link) drive.

use crate::plant::{ErrorKind, ErrorType, Plant, Sample};
use crate::protocol::status;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use sip_dynamics::sensor::{CART_M_PER_COUNT, PENDULUM_RAD_PER_COUNT};
use sip_dynamics::{Env, EnvConfig, SipRng, State};

/// Half-length of the IP02 track from the centre to the end stops, m (usable travel 0.814 m).
pub const TRACK_END_M: f64 = 0.407;

/// What a device made of a command frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CommandOutcome {
    /// It answers the current sample: applied from the end of that sample's period.
    Applied,
    /// It answers an earlier sample, whose period has ended: ignored, and the next sample
    /// carries the `LATE_COMMAND` status bit.
    Late,
    /// Not armed, a non-finite voltage, or a `seq` from the future: ignored.
    Ignored,
}

/// Settings of a simulated device.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DeviceConfig {
    /// The plant: parameters, integrator, disturbances (tap, play, voltage noise),
    /// randomisation. `dt` is the sample period; its limits and sensor model are replaced (the
    /// device simulates past 12 deg, stops at the track ends, and reports encoder counts).
    pub env: EnvConfig,
    /// Initial state.
    pub initial: State,
    /// Encoder noise before quantisation, `[cart m, pendulum rad]` standard deviations.
    pub position_noise: [f64; 2],
    /// Device watchdog: 0 V when no fresh command for this long, s (default 0.1).
    pub watchdog_s: f64,
    /// Seed of the disturbances and noise.
    pub seed: u64,
    /// The angle (from upright) at which the pendulum encoder reads 0, rad: the pose the device
    /// was armed in. Default 0 (upright); pi for a swing-up from hanging.
    pub pendulum_zero_rad: f64,
}

impl Default for DeviceConfig {
    fn default() -> Self {
        Self {
            env: EnvConfig::default(),
            initial: State::new(0.0, 0.02, 0.0, 0.0),
            position_noise: [0.0; 2],
            watchdog_s: 0.1,
            seed: 0,
            pendulum_zero_rad: 0.0,
        }
    }
}

/// The simulated rig: true state, sample counter, last command, watchdog.
#[derive(Debug, Clone)]
pub struct Device {
    env: Env,
    cfg: DeviceConfig,
    rng: SipRng,
    seq: u32,
    volts: f64,
    fresh: bool,
    last_command_step: Option<u32>,
    watchdog_tripped: bool,
    watchdog_trips: u32,
    late: bool,
    late_commands: u64,
    overrun: bool,
    at_end_stop: bool,
    armed: bool,
}

impl Device {
    /// A device at its initial state, disarmed.
    pub fn new(cfg: DeviceConfig) -> Result<Self, sip_dynamics::Error> {
        let env_cfg =
            EnvConfig { x_limit: TRACK_END_M, alpha_limit: 1e6, max_steps: 0, sensor: Default::default(), ..cfg.env };
        if !cfg.position_noise.iter().all(|v| v.is_finite() && *v >= 0.0) {
            return Err(sip_dynamics::Error::config("position_noise", "must be finite and >= 0"));
        }
        // A watchdog shorter than one sample would zero every command before it could act.
        if !(cfg.watchdog_s.is_finite() && cfg.watchdog_s >= cfg.env.dt && cfg.watchdog_s <= 60.0) {
            return Err(sip_dynamics::Error::config(
                "watchdog_s",
                "must be at least one sample period and at most 60 s",
            ));
        }
        let mut env = Env::new(env_cfg, cfg.seed)?;
        env.reset_to(cfg.initial)?;
        Ok(Self {
            env,
            cfg,
            rng: SipRng::seed_from_u64(cfg.seed ^ 0x5eed),
            seq: 0,
            volts: 0.0,
            fresh: false,
            last_command_step: None,
            watchdog_tripped: false,
            watchdog_trips: 0,
            late: false,
            late_commands: 0,
            overrun: false,
            at_end_stop: false,
            armed: false,
        })
    }

    /// Start sampling: sample 0 is the current state.
    pub fn arm(&mut self) {
        self.armed = true;
        self.last_command_step = Some(0);
    }

    /// Disarm: 0 V from now on.
    pub fn disarm(&mut self) {
        self.armed = false;
        self.volts = 0.0;
    }

    /// Sample period, s.
    pub fn period(&self) -> f64 {
        self.env.config().dt
    }

    /// The current sample number.
    pub fn seq(&self) -> u32 {
        self.seq
    }

    /// The true state.
    pub fn state(&self) -> State {
        self.env.state()
    }

    /// The voltage applied over the last step, V.
    pub fn volts(&self) -> f64 {
        self.volts
    }

    /// Times the watchdog zeroed the motor.
    pub fn watchdog_trips(&self) -> u32 {
        self.watchdog_trips
    }

    /// The watchdog is holding the motor at 0 V.
    pub fn watchdog_tripped(&self) -> bool {
        self.watchdog_tripped
    }

    /// The cart is at an end stop (the simulation holds there).
    pub fn at_end_stop(&self) -> bool {
        self.at_end_stop
    }

    /// Commands that arrived after their sample's period had ended.
    pub fn late_commands(&self) -> u64 {
        self.late_commands
    }

    /// A command for sample `seq` arrived (while the current sample is [`Device::seq`]).
    pub fn command(&mut self, seq: u32, volts: f32) -> CommandOutcome {
        if !self.armed || !volts.is_finite() {
            return CommandOutcome::Ignored;
        }
        let behind = self.seq.wrapping_sub(seq);
        if behind != 0 {
            if behind <= u32::MAX / 2 {
                self.late = true;
                self.late_commands += 1;
                return CommandOutcome::Late;
            }
            return CommandOutcome::Ignored;
        }
        self.volts = (volts as f64).clamp(-10.0, 10.0);
        self.fresh = true;
        self.last_command_step = Some(self.seq);
        self.watchdog_tripped = false;
        CommandOutcome::Applied
    }

    /// The device stalled (it missed its sample deadlines) for `missed` samples: the plant runs
    /// on through them with the command in force (or the watchdog's 0 V), none of them is sent,
    /// and the next sample carries `DEVICE_OVERRUN`. The host could not answer samples it never
    /// got, so the watchdog's window starts afresh: the device's own stall is not blamed on the
    /// host.
    pub fn overrun(&mut self, missed: u32) {
        for _ in 0..missed {
            // A stalled board runs no watchdog: the command in force stays in force.
            self.fresh = true;
            self.advance();
        }
        if missed > 0 {
            self.overrun = true;
            if self.armed {
                self.last_command_step = Some(self.seq);
            }
        }
    }

    /// Advance one sample period with the command in force, then take the next sample. Returns
    /// `true` when the watchdog tripped on this step.
    pub fn advance(&mut self) -> bool {
        let mut tripped_now = false;
        if self.armed {
            let since = self.last_command_step.map_or(u32::MAX, |s| self.seq.wrapping_sub(s));
            if !self.fresh && since as f64 * self.period() >= self.cfg.watchdog_s - 1e-9 {
                if !self.watchdog_tripped {
                    self.watchdog_trips += 1;
                    tripped_now = true;
                }
                self.watchdog_tripped = true;
                self.volts = 0.0;
            }
        } else {
            self.volts = 0.0;
        }
        if !self.at_end_stop {
            match self.env.step(self.volts) {
                Ok(s) if s.terminated => self.at_end_stop = true,
                Ok(_) => {}
                Err(_) => self.at_end_stop = true,
            }
        }
        self.fresh = false;
        self.seq = self.seq.wrapping_add(1);
        tripped_now
    }

    /// The sensor sample of the current state.
    pub fn sample(&mut self) -> Sample {
        let s = self.env.state();
        let mut noise =
            |sd: f64| if sd > 0.0 { Normal::new(0.0, sd).map(|d| d.sample(&mut self.rng)).unwrap_or(0.0) } else { 0.0 };
        let x = s.x + noise(self.cfg.position_noise[0]);
        let a = s.alpha + noise(self.cfg.position_noise[1]);
        let mut flags = 0;
        if self.armed {
            flags |= status::ARMED;
        }
        if self.watchdog_tripped {
            flags |= status::WATCHDOG;
        }
        if self.at_end_stop {
            flags |= status::LIMIT_SWITCH;
        }
        if core::mem::take(&mut self.late) {
            flags |= status::LATE_COMMAND;
        }
        if core::mem::take(&mut self.overrun) {
            flags |= status::DEVICE_OVERRUN;
        }
        Sample {
            seq: self.seq,
            device_time_us: libm::round(self.seq as f64 * self.period() * 1e6) as u64,
            cart_counts: libm::round(x / CART_M_PER_COUNT) as i32,
            pendulum_counts: libm::round((a - self.cfg.pendulum_zero_rad) / PENDULUM_RAD_PER_COUNT) as i32,
            status: flags,
        }
    }
}

/// The in-process plant: a [`Device`] in virtual time. `read_sample` advances the simulation
/// one period (with the command written for the previous sample, or the held / watchdog
/// voltage when none came); nothing sleeps, so a 10 s run takes milliseconds.
#[derive(Debug, Clone)]
pub struct SimPlant {
    device: Device,
    started: bool,
}

impl SimPlant {
    /// An armed simulated plant.
    pub fn new(cfg: DeviceConfig) -> Result<Self, sip_dynamics::Error> {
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
            self.device.advance();
        }
        self.started = true;
        if self.device.at_end_stop() {
            return Err(ErrorKind::DeviceFault);
        }
        Ok(self.device.sample())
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
