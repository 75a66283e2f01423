//! sip-firmware on an STM32F411 (Cortex-M4F at 100 MHz; a WeAct "Black Pill" board).
//!
//! Wiring (change the pins below to suit your board):
//!
//! | signal | pin | peripheral |
//! |---|---|---|
//! | cart encoder A/B | PA0 / PA1 | TIM2 in encoder mode (32-bit counter) |
//! | pendulum encoder A/B | PB6 / PB7 | TIM4 in encoder mode (16-bit counter, unwrapped by the firmware) |
//! | motor PWM | PA8 | TIM1 channel 1, 20 kHz |
//! | motor direction | PB0 | push-pull output |
//! | end-of-track switches (wired-OR, high when pressed) | PB1 | input, pull-down |
//! | host link | PA2 (TX) / PA3 (RX) | USART2, 115 200 baud 8N1 (a USB-serial adapter) |
//!
//! Build (outside the main workspace; needs `rustup target add thumbv7em-none-eabihf`):
//!
//! ```text
//! cd examples/firmware-stm32f411
//! cargo build --release                         # link mode: `sip deploy` runs the controller
//! cargo build --release --features standalone   # the board runs the exported policy itself
//! probe-rs run --chip STM32F411CEUx target/thumbv7em-none-eabihf/release/sip-firmware-stm32f411
//! ```
//!
//! The policy is `src/sip_policy_weights.rs`, written by `sip export --format rust` from
//! `policy.json`; replace both with your own trained policy.

#![no_std]
#![no_main]

use core::cell::Cell;
use cortex_m::peripheral::DWT;
use cortex_m_rt::entry;
use panic_halt as _;
#[cfg(feature = "standalone")]
use sip_firmware::core::Mode;
use sip_firmware::core::{Core, CoreConfig};
use sip_firmware::hal::{Encoder, Motor, Peripherals, PwmConfig, QuadratureEncoder};
use sip_firmware::{Firmware, Monotonic};
use stm32f4xx_hal::qei::Qei;
use stm32f4xx_hal::serial::Serial;
use stm32f4xx_hal::{pac, prelude::*};

#[cfg(feature = "standalone")]
#[allow(dead_code)]
mod policy {
    include!("sip_policy_weights.rs");
}

/// System clock, Hz.
const SYSCLK_HZ: u32 = 100_000_000;

/// A hardware quadrature counter: TIM2 (32 bits) or TIM4 (16 bits) in encoder mode.
struct Quadrature<T: stm32f4xx_hal::qei::Instance, const BITS: u32>(Qei<T>);

impl<T: stm32f4xx_hal::qei::Instance, const B: u32> QuadratureEncoder for Quadrature<T, B>
where
    T::Width: Into<u32>,
{
    const BITS: u32 = B;
    fn raw(&mut self) -> u32 {
        use embedded_hal_02::Qei as _;
        self.0.count().into()
    }
}

/// The DWT cycle counter as a 64-bit microsecond clock (the 32-bit counter wraps every 43 s;
/// every poll extends it, and the main loop polls far more often than that).
struct Cycles {
    last: Cell<u32>,
    high: Cell<u64>,
}

impl Monotonic for Cycles {
    fn now_us(&mut self) -> u64 {
        let now = DWT::cycle_count();
        if now < self.last.get() {
            self.high.set(self.high.get() + (1u64 << 32));
        }
        self.last.set(now);
        (self.high.get() + now as u64) / (SYSCLK_HZ / 1_000_000) as u64
    }
}

/// USART2 as an embedded-io 0.7 byte stream (the HAL implements an older embedded-io and the
/// non-blocking embedded-hal-nb traits; this adapts the latter).
struct Uart<U: stm32f4xx_hal::serial::Instance> {
    serial: Serial<U>,
    pending: Option<u8>,
}

#[derive(Debug)]
struct UartError;

impl core::fmt::Display for UartError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("USART write failed")
    }
}

impl core::error::Error for UartError {}

impl embedded_io::Error for UartError {
    fn kind(&self) -> embedded_io::ErrorKind {
        embedded_io::ErrorKind::Other
    }
}

impl<U: stm32f4xx_hal::serial::Instance> embedded_io::ErrorType for Uart<U> {
    type Error = UartError;
}

impl<U: stm32f4xx_hal::serial::Instance> embedded_io::ReadReady for Uart<U> {
    fn read_ready(&mut self) -> Result<bool, UartError> {
        use embedded_hal_nb::serial::Read;
        if self.pending.is_none() {
            match self.serial.read() {
                Ok(b) => self.pending = Some(b),
                Err(nb::Error::WouldBlock) => {}
                // Overrun, framing, noise: the byte is lost; the decoder resynchronises.
                Err(nb::Error::Other(_)) => {}
            }
        }
        Ok(self.pending.is_some())
    }
}

impl<U: stm32f4xx_hal::serial::Instance> embedded_io::Read for Uart<U> {
    fn read(&mut self, buf: &mut [u8]) -> Result<usize, UartError> {
        use embedded_hal_nb::serial::Read;
        let mut n = 0;
        while n < buf.len() {
            let byte = match self.pending.take() {
                Some(b) => b,
                None => match self.serial.read() {
                    Ok(b) => b,
                    Err(nb::Error::WouldBlock) if n > 0 => break,
                    Err(nb::Error::WouldBlock) => continue,
                    Err(nb::Error::Other(_)) => continue,
                },
            };
            buf[n] = byte;
            n += 1;
        }
        Ok(n)
    }
}

impl<U: stm32f4xx_hal::serial::Instance> embedded_io::Write for Uart<U> {
    fn write(&mut self, buf: &[u8]) -> Result<usize, UartError> {
        use embedded_hal_nb::serial::Write;
        for &b in buf {
            nb::block!(self.serial.write(b)).map_err(|_| UartError)?;
        }
        Ok(buf.len())
    }
    fn flush(&mut self) -> Result<(), UartError> {
        use embedded_hal_nb::serial::Write;
        nb::block!(self.serial.flush()).map_err(|_| UartError)
    }
}

#[entry]
fn main() -> ! {
    let dp = pac::Peripherals::take().unwrap();
    let mut cp = cortex_m::Peripherals::take().unwrap();
    let rcc = dp.RCC.constrain();
    let clocks = rcc.cfgr.use_hse(25.MHz()).sysclk(SYSCLK_HZ.Hz()).freeze();
    cp.DCB.enable_trace();
    cp.DWT.enable_cycle_counter();

    let gpioa = dp.GPIOA.split();
    let gpiob = dp.GPIOB.split();

    let cart = Quadrature::<_, 32>(Qei::new(dp.TIM2, (gpioa.pa0, gpioa.pa1)));
    let pendulum = Quadrature::<_, 16>(Qei::new(dp.TIM4, (gpiob.pb6, gpiob.pb7)));
    let (_pwm, (ch1, ..)) = dp.TIM1.pwm_hz(20.kHz(), &clocks);
    let mut pwm = ch1.with(gpioa.pa8);
    pwm.enable();
    let dir = gpiob.pb0.into_push_pull_output();
    let limit = gpiob.pb1.into_pull_down_input();
    let motor = Motor::new(pwm, dir, PwmConfig { supply_volts: 12.0, pwm_hz: 20_000, ..PwmConfig::default() });
    let board = Peripherals { cart: Encoder::new(cart), pendulum: Encoder::new(pendulum), joint: None, motor, limit };

    let serial = dp.USART2.serial((gpioa.pa2, gpioa.pa3), 115_200.bps(), &clocks).unwrap();
    let uart = Uart { serial, pending: None };
    let clock = Cycles { last: Cell::new(0), high: Cell::new(0) };

    #[cfg(not(feature = "standalone"))]
    let core = Core::link(CoreConfig::default()).unwrap();
    // The single pendulum's four states (`Core::<_, 6>` with `CoreConfig::pendulum` double and a
    // joint encoder in `Peripherals::joint` for the double pendulum).
    #[cfg(feature = "standalone")]
    let core = Core::<_, 4>::new(
        CoreConfig { mode: Mode::Standalone(sip_link::SafetyConfig::default()), ..CoreConfig::default() },
        sip_control::NetController::new(policy::POLICY).unwrap(),
    )
    .unwrap();

    let mut fw = Firmware::new(core, board, uart, clock);
    loop {
        fw.poll();
    }
}
