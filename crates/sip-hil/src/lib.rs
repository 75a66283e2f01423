//! # sip-hil: the path from a trained policy to the pendulum rig
//!
//! * [`control_loop`]: the loop, generic over plant, controller and clock (feature `alloc`).
//! * [`serial`]: [`SerialPlant`] over any `embedded-io` byte stream.
//! * [`monitor`]: record a device that runs its own controller (`sip monitor`).
//! * [`conformance`]: does a device keep the protocol's contract (`sip check-device`; feature
//!   `alloc`).
//!
//! What the host and the device share (the wire protocol, the sample type and the `Plant`
//! trait, the estimator and the safety layer) is the `sip-link` crate, re-exported here as the
//! host uses it; the device end (the firmware, the simulated board, the in-process `SimPlant`
//! and the virtual rig `sip rig`) is `sip-firmware`, which depends on `sip-link`, not on this
//! crate.
//!
//! The serial plant is `no_std` and allocation free; the loop's latency statistics need
//! `alloc`. The wire format is written down in `docs/protocol.md`.
#![cfg_attr(not(feature = "std"), no_std)]
#![warn(missing_docs)]

#[cfg(feature = "alloc")]
extern crate alloc;

#[cfg(feature = "alloc")]
pub mod conformance;
#[cfg(feature = "alloc")]
pub mod control_loop;
pub mod monitor;
pub mod serial;

pub use serial::{SerialConfig, SerialPlant, StopReport};
// The link's own types, as the host uses them.
pub use sip_link::{
    Clock, ErrorKind, InvalidSetting, LinkStats, Plant, Safety, SafetyConfig, Sample, StopReason, estimate, plant,
    protocol, safety,
};

/// `Err(InvalidSetting)` unless `ok`.
pub(crate) fn check(ok: bool, field: &'static str, problem: &'static str) -> Result<(), InvalidSetting> {
    sip_link::check(ok, field, problem)
}
