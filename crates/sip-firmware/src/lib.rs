//! # sip-firmware: the device end of the pendulum rig
//!
//! The code a microcontroller board between the host (`sip deploy`, `sip monitor`) and the
//! IP02's encoders and motor driver runs. `no_std` and allocation free; the peripherals are
//! embedded-hal 1.0 traits (PWM duty, direction and limit-switch pins) and small traits of this
//! crate where embedded-hal has none (a quadrature counter, a microsecond clock); the serial
//! port is `embedded-io`.
//!
//! * [`core`]: the device's logic, with no peripheral or transport in it: the wire protocol's
//!   device side (Hello/Arm/Stop/Sensor/Command/Fault, `docs/protocol.md`), the watchdog, late
//!   commands, the latched cart and angle limits, and **standalone mode**, where the device runs
//!   a [`sip_control::Controller`] itself (the exported policy through `sip-policy`'s no-alloc
//!   inference, LQR, PID) behind the same estimator and safety layer as the host and streams
//!   `Telemetry` frames.
//! * [`hal`]: the peripherals: [`hal::Encoder`] (a wrapping hardware counter unwrapped into a
//!   position), [`hal::Motor`] (PWM and direction with the voltage-to-duty mapping
//!   [`hal::PwmConfig`]: supply voltage, dead-time compensation, polarity), the [`hal::Board`]
//!   the core drives.
//! * [`run`]: [`run::Firmware`], a board's main loop: serial in, sample deadlines, frames out.
//! * [`sim`] (feature `std`): the simulated board (the plant of `sip-dynamics` behind simulated
//!   encoders, PWM and pins) running the core; [`sim::SimPlant`] for in-process loops.
//! * [`rig`] (feature `std`): the virtual rig `sip rig`, the simulated board on a serial port or
//!   pty, in real time or lock-step, with fault injection.
//!
//! An example board-support crate for the RP2040 is in `examples/firmware-rp2040` (outside the
//! workspace: it needs the `thumbv6m-none-eabi` target).
#![cfg_attr(not(feature = "std"), no_std)]
#![warn(missing_docs)]

pub mod core;
pub mod hal;
#[cfg(feature = "std")]
pub mod rig;
pub mod run;
#[cfg(feature = "std")]
pub mod sim;

pub use crate::core::{CommandOutcome, Core, CoreConfig, Counters, Mode, Tick};
pub use crate::hal::{Board, Counter, Encoder, Monotonic, Motor, Peripherals, PwmConfig, QuadratureEncoder};
pub use crate::run::Firmware;
