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
//! `+-pendulum_limit_rad` (default 20 deg). Sensor timeouts and link loss are detected by the
//! loop and the plant and stop the same way.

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
}

impl Default for SafetyConfig {
    fn default() -> Self {
        Self { max_volts: 10.0, slew_v_per_s: 500.0, cart_limit_m: 0.30, pendulum_limit_rad: 20f64.to_radians() }
    }
}

impl SafetyConfig {
    /// `Err(field)` for an invalid limit.
    pub fn validate(&self) -> Result<(), &'static str> {
        if !(self.max_volts.is_finite() && self.max_volts > 0.0 && self.max_volts <= 10.0) {
            return Err("max_volts (must be in (0, 10] V)");
        }
        if !(self.slew_v_per_s.is_finite() && self.slew_v_per_s > 0.0) {
            return Err("slew_v_per_s (must be > 0)");
        }
        if !(self.cart_limit_m.is_finite() && self.cart_limit_m > 0.0) {
            return Err("cart_limit_m (must be > 0)");
        }
        if !(self.pendulum_limit_rad.is_finite() && self.pendulum_limit_rad > 0.0) {
            return Err("pendulum_limit_rad (must be > 0)");
        }
        Ok(())
    }
}

/// Why the loop stopped the motor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum StopReason {
    /// The cart passed its soft limit.
    CartLimit,
    /// The pendulum passed its limit.
    PendulumLimit,
    /// No fresh sensor frame within the timeout.
    SensorTimeout,
    /// The link to the device was lost.
    LinkLost,
    /// The device reported a fault.
    DeviceFault,
    /// The device spoke out of protocol.
    Protocol,
    /// The operator interrupted the run.
    Interrupted,
}

impl StopReason {
    /// A short machine-readable name.
    pub fn name(self) -> &'static str {
        match self {
            StopReason::CartLimit => "cart soft limit",
            StopReason::PendulumLimit => "pendulum limit",
            StopReason::SensorTimeout => "sensor timeout",
            StopReason::LinkLost => "link lost",
            StopReason::DeviceFault => "device fault",
            StopReason::Protocol => "protocol error",
            StopReason::Interrupted => "interrupted",
        }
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
            if !(x.is_finite() && alpha.is_finite()) || alpha.abs() > self.cfg.pendulum_limit_rad {
                self.latched = Some(StopReason::PendulumLimit);
            } else if x.abs() > self.cfg.cart_limit_m {
                self.latched = Some(StopReason::CartLimit);
            }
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

    /// Commands saturated.
    pub fn saturated(&self) -> u64 {
        self.saturated
    }

    /// Commands slew-limited.
    pub fn slew_limited(&self) -> u64 {
        self.slew_limited
    }
}
