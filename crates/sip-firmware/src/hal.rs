//! The board's peripherals, behind embedded-hal 1.0 where it has a trait and a small trait of
//! this crate where it has none:
//!
//! * [`QuadratureEncoder`]: a hardware counter of quadrature pulses, `BITS` wide, that wraps
//!   (embedded-hal 1.0 has no encoder trait). [`Encoder`] unwraps it into a position.
//! * [`Monotonic`]: a microsecond clock that never steps back (embedded-hal 1.0 has delays, no
//!   clock).
//! * [`Motor`]: the motor driver, a PWM channel (`embedded_hal::pwm::SetDutyCycle`) and a
//!   direction pin (`embedded_hal::digital::OutputPin`), with the voltage-to-duty mapping of
//!   [`PwmConfig`].
//! * The end-of-track limit switches: an `embedded_hal::digital::InputPin` (both switches wired
//!   to one input, high when pressed).

use embedded_hal::digital::{InputPin, OutputPin};
use embedded_hal::pwm::SetDutyCycle;

/// A quadrature-encoder counter: the board's timer or PIO block counting encoder edges.
pub trait QuadratureEncoder {
    /// Width of the hardware counter, bits (16 for most STM32 timers, 32 for the RP2040's PIO
    /// counter); `2..=32`.
    const BITS: u32;
    /// The raw counter (its low `BITS` bits are used; it wraps at `2^BITS`).
    fn raw(&mut self) -> u32;
}

/// A monotonic microsecond clock (a free-running timer).
pub trait Monotonic {
    /// Microseconds since an arbitrary start; never decreases.
    fn now_us(&mut self) -> u64;
}

/// Unwraps a `bits`-wide counter that wraps into a signed position in counts.
///
/// Each update adds the signed difference to the previous raw value, so a counter that wraps
/// (65 535 to 0 on a 16-bit timer) keeps counting; this holds while the encoder moves less than
/// `2^(bits-1)` counts between updates (16 bits at 50 Hz: 0.75 m of cart in one sample,
/// 37 m/s). The position is kept in 64 bits and reported in the wire's 32 bits, saturating
/// (with [`Counter::overflowed`] set) beyond them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Counter {
    bits: u32,
    last: u32,
    pos: i64,
}

impl Counter {
    /// A counter whose position is 0 at the raw value `raw` (`bits` is clamped to `2..=32`).
    pub const fn new(bits: u32, raw: u32) -> Self {
        let bits = if bits < 2 {
            2
        } else if bits > 32 {
            32
        } else {
            bits
        };
        Self { bits, last: raw & Self::mask_of(bits), pos: 0 }
    }

    const fn mask_of(bits: u32) -> u32 {
        if bits >= 32 { u32::MAX } else { (1u32 << bits) - 1 }
    }

    /// Add the motion since the last update; returns the position, counts.
    pub fn update(&mut self, raw: u32) -> i32 {
        let mask = Self::mask_of(self.bits);
        let raw = raw & mask;
        let d = raw.wrapping_sub(self.last) & mask;
        let half = 1u64 << (self.bits - 1);
        let delta = if (d as u64) >= half { d as i64 - (1i64 << self.bits) } else { d as i64 };
        self.last = raw;
        self.pos = self.pos.saturating_add(delta);
        self.position()
    }

    /// The position, counts (saturated to 32 bits).
    pub fn position(&self) -> i32 {
        self.pos.clamp(i32::MIN as i64, i32::MAX as i64) as i32
    }

    /// The position no longer fits the wire's 32 bits.
    pub fn overflowed(&self) -> bool {
        self.pos > i32::MAX as i64 || self.pos < i32::MIN as i64
    }
}

/// An encoder and its unwrapped position.
#[derive(Debug)]
pub struct Encoder<E> {
    /// The counter peripheral.
    pub hw: E,
    counter: Counter,
}

impl<E: QuadratureEncoder> Encoder<E> {
    /// Position 0 at the counter's current value (the board's zero: the track centre for the
    /// cart, upright or hanging for the pendulum, as the board is set up).
    pub fn new(mut hw: E) -> Self {
        let raw = hw.raw();
        Self { hw, counter: Counter::new(E::BITS, raw) }
    }

    /// Read the counter; the position, counts, and whether it overflowed 32 bits.
    pub fn read(&mut self) -> (i32, bool) {
        let raw = self.hw.raw();
        let p = self.counter.update(raw);
        (p, self.counter.overflowed())
    }
}

/// The voltage-to-PWM mapping of an H-bridge motor driver.
///
/// A command of `v` volts gives the duty `|v| / supply_volts` (saturating at 100 %), plus the
/// dead-time compensation `deadtime_ns * pwm_hz` for a non-zero command (during the bridge's
/// dead time neither switch conducts, which costs that fraction of every period), on the
/// direction pin's level for the sign of `v`. Zero, or a non-finite command, gives duty 0.
/// The IP02's motor takes +-10 V (the paper's range), so the supply should be at least 10 V.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PwmConfig {
    /// H-bridge supply, V (`10..=60`). Default 12.
    pub supply_volts: f32,
    /// PWM frequency, Hz (`1..=1_000_000`). Default 20 000.
    pub pwm_hz: u32,
    /// The bridge's dead time, ns (`deadtime_ns * pwm_hz` below 0.2 of a period). Default 500.
    pub deadtime_ns: u32,
    /// The direction pin's level for a positive voltage (cart to the right): true for high.
    /// Default true. Flip it instead of rewiring a motor that runs the wrong way.
    pub positive_high: bool,
}

impl Default for PwmConfig {
    fn default() -> Self {
        Self { supply_volts: 12.0, pwm_hz: 20_000, deadtime_ns: 500, positive_high: true }
    }
}

/// A [`PwmConfig`] setting is out of range: its name and the rule.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BadPwm(pub &'static str);

impl core::fmt::Display for BadPwm {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.0)
    }
}

impl PwmConfig {
    /// Check every setting.
    pub fn validate(&self) -> Result<(), BadPwm> {
        let s = self.supply_volts;
        if !(s.is_finite() && (10.0..=60.0).contains(&s)) {
            return Err(BadPwm("pwm.supply_volts must be in [10, 60] V"));
        }
        if !(1..=1_000_000).contains(&self.pwm_hz) {
            return Err(BadPwm("pwm.pwm_hz must be in 1..=1000000 Hz"));
        }
        if self.deadtime_fraction() >= 0.2 {
            return Err(BadPwm("pwm.deadtime_ns must be below 0.2 of a PWM period"));
        }
        Ok(())
    }

    /// The fraction of a PWM period lost to the dead time.
    pub fn deadtime_fraction(&self) -> f32 {
        self.deadtime_ns as f32 * 1e-9 * self.pwm_hz as f32
    }

    /// The duty (of `max_duty`) and the direction pin's level for `volts`.
    pub fn duty(&self, volts: f32, max_duty: u16) -> (u16, bool) {
        let v = if volts.is_finite() { volts.clamp(-self.supply_volts, self.supply_volts) } else { 0.0 };
        let high = (v >= 0.0) == self.positive_high;
        if v == 0.0 {
            return (0, high);
        }
        let frac = (libm::fabsf(v) / self.supply_volts + self.deadtime_fraction()).min(1.0);
        (libm::roundf(frac * max_duty as f32) as u16, high)
    }

    /// The mean voltage a bridge driven at `duty` of `max_duty` on direction level `high` puts
    /// on the motor (the dead time subtracted): the inverse of [`PwmConfig::duty`] up to the
    /// duty's resolution. The simulated driver applies this.
    pub fn volts(&self, duty: u16, max_duty: u16, high: bool) -> f32 {
        if duty == 0 || max_duty == 0 {
            return 0.0;
        }
        let frac = (duty.min(max_duty) as f32 / max_duty as f32 - self.deadtime_fraction()).max(0.0);
        let sign = if high == self.positive_high { 1.0 } else { -1.0 };
        sign * frac * self.supply_volts
    }
}

/// The motor driver failed to take a duty or a direction.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MotorFault;

/// The motor driver: a PWM channel and a direction pin.
#[derive(Debug)]
pub struct Motor<P, D> {
    /// The PWM channel.
    pub pwm: P,
    /// The direction pin.
    pub dir: D,
    cfg: PwmConfig,
    high: Option<bool>,
}

impl<P: SetDutyCycle, D: OutputPin> Motor<P, D> {
    /// A driver with duty 0 (call [`Motor::set`] before relying on the direction pin).
    pub fn new(pwm: P, dir: D, cfg: PwmConfig) -> Self {
        let mut m = Self { pwm, dir, cfg, high: None };
        let _ = m.pwm.set_duty_cycle_fully_off();
        m
    }

    /// The mapping.
    pub fn config(&self) -> &PwmConfig {
        &self.cfg
    }

    /// Drive `volts`. A change of direction goes through duty 0 first (break before make), so
    /// the bridge never drives the old direction with the new duty. On an error the driver is
    /// left at duty 0 where it still answers.
    pub fn set(&mut self, volts: f32) -> Result<(), MotorFault> {
        let (duty, high) = self.cfg.duty(volts, self.pwm.max_duty_cycle());
        let r = self.apply(duty, high);
        if r.is_err() {
            self.high = None;
            let _ = self.pwm.set_duty_cycle_fully_off();
        }
        r
    }

    fn apply(&mut self, duty: u16, high: bool) -> Result<(), MotorFault> {
        if duty == 0 {
            return self.pwm.set_duty_cycle_fully_off().map_err(|_| MotorFault);
        }
        if self.high != Some(high) {
            self.pwm.set_duty_cycle_fully_off().map_err(|_| MotorFault)?;
            let r = if high { self.dir.set_high() } else { self.dir.set_low() };
            r.map_err(|_| MotorFault)?;
            self.high = Some(high);
        }
        self.pwm.set_duty_cycle(duty).map_err(|_| MotorFault)
    }
}

/// What the core needs of a board: encoder positions, the limit switch, and the motor.
pub trait Board {
    /// Cart and pendulum positions, counts, and whether either overflowed 32 bits.
    fn positions(&mut self) -> (i32, i32, bool);
    /// The double pendulum's joint encoder, counts, and whether it overflowed 32 bits; `None`
    /// on a board without one (the default: a single pendulum's board).
    fn joint(&mut self) -> Option<(i32, bool)> {
        None
    }
    /// An end-of-track limit switch is pressed (a pin that cannot be read counts as pressed).
    fn limit_switch(&mut self) -> bool;
    /// Drive the motor at `volts`.
    fn drive(&mut self, volts: f32) -> Result<(), MotorFault>;
}

/// A board from embedded-hal peripherals: two encoders (three for the double pendulum), the
/// motor driver and the limit-switch input.
#[derive(Debug)]
pub struct Peripherals<CE, PE, P, D, L> {
    /// Cart encoder.
    pub cart: Encoder<CE>,
    /// Pendulum encoder (the double pendulum's pivot).
    pub pendulum: Encoder<PE>,
    /// The double pendulum's joint encoder, a counter of the pendulum encoder's kind; `None`
    /// for the single pendulum.
    pub joint: Option<Encoder<PE>>,
    /// Motor driver.
    pub motor: Motor<P, D>,
    /// Limit switches (high when pressed).
    pub limit: L,
}

impl<CE, PE, P, D, L> Board for Peripherals<CE, PE, P, D, L>
where
    CE: QuadratureEncoder,
    PE: QuadratureEncoder,
    P: SetDutyCycle,
    D: OutputPin,
    L: InputPin,
{
    fn positions(&mut self) -> (i32, i32, bool) {
        let (c, oc) = self.cart.read();
        let (p, op) = self.pendulum.read();
        (c, p, oc || op)
    }

    fn joint(&mut self) -> Option<(i32, bool)> {
        self.joint.as_mut().map(Encoder::read)
    }

    fn limit_switch(&mut self) -> bool {
        self.limit.is_high().unwrap_or(true)
    }

    fn drive(&mut self, volts: f32) -> Result<(), MotorFault> {
        self.motor.set(volts)
    }
}
