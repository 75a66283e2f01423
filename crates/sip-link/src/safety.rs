//! The safety layer between the controller and the motor, outside the controller and testable
//! on its own. In order, for every command:
//!
//! 1. a latched stop (see below) gives 0 V from then on;
//! 2. a non-finite command (NaN, inf) gives 0 V (counted);
//! 3. saturation to `+-max_volts` (default 10 V; may be set lower);
//! 4. a slew limit of `slew_v_per_s` (default 500 V/s, i.e. 10 V per 20 ms sample).
//!
//! Latched safe stops: the estimated cart position beyond `+-cart_limit_m` (default 0.30 m,
//! Quanser's lab limit, inside the 0.407 m track ends) or the pendulum beyond
//! `+-pendulum_limit_rad` (default 20 deg). Sensor timeouts, stale samples, an inconsistent
//! device clock, link loss and interrupts are detected by the loop and the plant and latched
//! here the same way ([`Safety::trip`]), so that one place holds why the motor was stopped.

/// Limits of the safety layer. `Default` gives the values in the [module docs](self).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafetyConfig {
    /// Saturation, V (`0 < max_volts <= 10`).
    pub max_volts: f64,
    /// Slew-rate limit, V/s (`> 0`).
    pub slew_v_per_s: f64,
    /// Cart soft limit, m.
    pub cart_limit_m: f64,
    /// Pendulum limit, rad.
    pub pendulum_limit_rad: f64,
    /// Swing-up mode: no pendulum limit (the pendulum swings through every angle), and the cart
    /// speed limit applies. Default false.
    pub swing_up: bool,
    /// Swing-up mode: the cart's speed limit, m/s (`0 < v <= 5`). Default 2.
    pub cart_speed_limit_m_s: f64,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        Self {
            max_volts: 10.0,
            slew_v_per_s: 500.0,
            cart_limit_m: 0.30,
            pendulum_limit_rad: 20f64.to_radians(),
            swing_up: false,
            cart_speed_limit_m_s: 2.0,
        }
    }
}

impl SafetyConfig {
    /// The swing-up setting: no pendulum limit, the cart within 0.36 m (the swing-up uses more
    /// of the track than balancing; the end stops are at 0.407 m) and 2 m/s.
    pub fn swing_up() -> Self {
        Self { swing_up: true, cart_limit_m: 0.36, ..Self::default() }
    }
}

impl SafetyConfig {
    /// Check every limit; the error names the first bad one.
    pub fn validate(&self) -> Result<(), crate::InvalidSetting> {
        use crate::check;
        let m = self.max_volts;
        check(m.is_finite() && m > 0.0 && m <= 10.0, "safety.max_volts", "must be in (0, 10] V")?;
        let s = self.slew_v_per_s;
        check(s.is_finite() && s > 0.0, "safety.slew_v_per_s", "must be finite and > 0 V/s")?;
        let c = self.cart_limit_m;
        check(
            c.is_finite() && c > 0.0 && c <= 0.407,
            "safety.cart_limit_m",
            "must be in (0, 0.407] m (the track ends)",
        )?;
        let p = self.pendulum_limit_rad;
        check(
            p.is_finite() && p > 0.0 && p <= core::f64::consts::PI,
            "safety.pendulum_limit_rad",
            "must be in (0, pi] rad",
        )?;
        let v = self.cart_speed_limit_m_s;
        check(v.is_finite() && v > 0.0 && v <= 5.0, "safety.cart_speed_limit_m_s", "must be in (0, 5] m/s")
    }
}

/// Why the loop stopped the motor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum StopReason {
    /// The cart passed its soft limit.
    CartLimit,
    /// The pendulum passed its limit.
    PendulumLimit,
    /// The cart moved faster than its speed limit (swing-up mode).
    CartSpeed,
    /// No sensor frame within the timeout (a silent device).
    SensorTimeout,
    /// Frames kept coming but none was fresh (a repeated or reset sequence number) within the
    /// sensor timeout.
    StaleSamples,
    /// The device's time stamps disagree with its sequence numbers (a clock that jumped or
    /// stepped back, or a sequence that jumped).
    DeviceClock,
    /// The link to the device was lost.
    LinkLost,
    /// The device reported a fault.
    DeviceFault,
    /// The device spoke out of protocol.
    Protocol,
    /// The operator interrupted the run (SIGINT, SIGTERM or SIGHUP).
    Interrupted,
    /// A sample said the device is not armed (it reset, or disarmed itself).
    DeviceNotArmed,
    /// A sample said the device's watchdog holds the motor at 0 V (the host's commands did not
    /// arrive in time).
    DeviceWatchdog,
    /// A sample said the end-of-track limit switch is closed.
    LimitSwitch,
    /// A sample said the device's own latched limit holds the motor at 0 V.
    DeviceLatched,
    /// More sensor frames were lost than the loop's loss budget allows.
    FrameLoss,
    /// More commands missed their deadline than the loop's deadline budget allows.
    DeadlineMisses,
}

impl StopReason {
    /// The machine-readable name (as in the JSON summary): `cart_limit`, `pendulum_limit`,
    /// `cart_speed`, `sensor_timeout`, `stale_samples`, `device_clock`, `link_lost`, `device_fault`,
    /// `protocol`, `interrupted`, `device_not_armed`, `device_watchdog`, `limit_switch`,
    /// `device_latched`, `frame_loss`, `deadline_misses`.
    pub const fn name(self) -> &'static str {
        match self {
            StopReason::CartLimit => "cart_limit",
            StopReason::PendulumLimit => "pendulum_limit",
            StopReason::CartSpeed => "cart_speed",
            StopReason::SensorTimeout => "sensor_timeout",
            StopReason::StaleSamples => "stale_samples",
            StopReason::DeviceClock => "device_clock",
            StopReason::LinkLost => "link_lost",
            StopReason::DeviceFault => "device_fault",
            StopReason::Protocol => "protocol",
            StopReason::Interrupted => "interrupted",
            StopReason::DeviceNotArmed => "device_not_armed",
            StopReason::DeviceWatchdog => "device_watchdog",
            StopReason::LimitSwitch => "limit_switch",
            StopReason::DeviceLatched => "device_latched",
            StopReason::FrameLoss => "frame_loss",
            StopReason::DeadlineMisses => "deadline_misses",
        }
    }

    /// A short description for people.
    pub const fn describe(self) -> &'static str {
        match self {
            StopReason::CartLimit => "the cart passed its soft limit",
            StopReason::PendulumLimit => "the pendulum passed its limit",
            StopReason::CartSpeed => "the cart moved faster than its speed limit",
            StopReason::SensorTimeout => "no sensor frame within the timeout",
            StopReason::StaleSamples => "no fresh sample within the timeout (repeated or reset sequence numbers)",
            StopReason::DeviceClock => "the device clock or sequence jumped",
            StopReason::LinkLost => "the link to the device was lost",
            StopReason::DeviceFault => "the device reported a fault",
            StopReason::Protocol => "the device spoke out of protocol",
            StopReason::Interrupted => "interrupted by a signal",
            StopReason::DeviceNotArmed => "the device said it is not armed",
            StopReason::DeviceWatchdog => "the device's watchdog holds the motor at 0 V",
            StopReason::LimitSwitch => "the device's end-of-track switch is closed",
            StopReason::DeviceLatched => "the device's own latched limit holds the motor at 0 V",
            StopReason::FrameLoss => "more sensor frames were lost than the loss budget allows",
            StopReason::DeadlineMisses => "more commands missed their deadline than the deadline budget allows",
        }
    }
}

impl core::fmt::Display for StopReason {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.describe())
    }
}

/// The safety layer's state.
#[derive(Debug, Clone)]
pub struct Safety {
    cfg: SafetyConfig,
    last: f64,
    latched: Option<StopReason>,
    non_finite: u64,
    saturated: u64,
    slew_limited: u64,
}

impl Safety {
    /// A fresh layer (last output 0 V, nothing latched).
    pub fn new(cfg: SafetyConfig) -> Self {
        Self { cfg, last: 0.0, latched: None, non_finite: 0, saturated: 0, slew_limited: 0 }
    }

    /// The limits.
    pub fn config(&self) -> &SafetyConfig {
        &self.cfg
    }

    /// Check the estimated positions; latches and returns a stop when a limit is passed (a
    /// non-finite position also stops, as the pendulum limit).
    pub fn check_state(&mut self, x: f64, alpha: f64) -> Option<StopReason> {
        if self.latched.is_none() {
            let beyond = !self.cfg.swing_up && alpha.abs() > self.cfg.pendulum_limit_rad;
            if !(x.is_finite() && alpha.is_finite()) || beyond {
                self.latched = Some(StopReason::PendulumLimit);
            } else if x.abs() > self.cfg.cart_limit_m {
                self.latched = Some(StopReason::CartLimit);
            }
        }
        self.latched
    }

    /// Check a state `[positions, rates]` (the cart then each link, then their rates: the single
    /// pendulum's 4 entries or the double's 6) where it will be `t` seconds on at its rates
    /// (`t = 0`: where it is): the cart and each link's angle, each by [`Safety::check_state`],
    /// the first stop returned. How the host loop and a standalone board both judge a sample.
    pub fn check_positions(&mut self, state: &[f64], t: f64) -> Option<StopReason> {
        let (q, dq) = state.split_at(state.len() / 2);
        let at = |i: usize| if t == 0.0 { q[i] } else { q[i] + dq[i] * t };
        (1..q.len()).find_map(|i| self.check_state(at(0), at(i)))
    }

    /// In swing-up mode, check the estimated cart velocity against its limit; latches and
    /// returns a stop when it is passed (or not finite). Outside swing-up mode, the latched stop.
    pub fn check_speed(&mut self, x_dot: f64) -> Option<StopReason> {
        let too_fast = !x_dot.is_finite() || x_dot.abs() > self.cfg.cart_speed_limit_m_s;
        if self.latched.is_none() && self.cfg.swing_up && too_fast {
            self.latched = Some(StopReason::CartSpeed);
        }
        self.latched
    }

    /// Latch a stop for an external reason (timeout, link loss).
    pub fn trip(&mut self, reason: StopReason) {
        if self.latched.is_none() {
            self.latched = Some(reason);
        }
    }

    /// The latched stop, if any.
    pub fn latched(&self) -> Option<StopReason> {
        self.latched
    }

    /// The voltage to send for controller command `cmd` one sample of `dt` seconds after the
    /// previous one.
    pub fn filter(&mut self, cmd: f64, dt: f64) -> f32 {
        let v = if self.latched.is_some() {
            0.0
        } else if !cmd.is_finite() {
            self.non_finite += 1;
            0.0
        } else {
            let m = self.cfg.max_volts;
            let sat = cmd.clamp(-m, m);
            if sat != cmd {
                self.saturated += 1;
            }
            let step = self.cfg.slew_v_per_s * dt;
            let lim = sat.clamp(self.last - step, self.last + step);
            if lim != sat {
                self.slew_limited += 1;
            }
            lim
        };
        self.last = v;
        v as f32
    }

    /// Commands replaced by 0 V for being non-finite.
    pub fn non_finite(&self) -> u64 {
        self.non_finite
    }

    /// Commands saturated to `+-max_volts`.
    pub fn saturated(&self) -> u64 {
        self.saturated
    }

    /// Commands changed by the slew limit.
    pub fn slew_limited(&self) -> u64 {
        self.slew_limited
    }
}
