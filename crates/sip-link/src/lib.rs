//! # sip-link: the link between the rig's host and its device
//!
//! What both ends of the rig link share, and nothing else (the interface crate of the
//! postcard-rpc pattern): the host (`sip-hil`: `sip deploy`, `sip monitor`) and the device
//! (`sip-firmware`: a board, the simulated board, `sip rig`) each depend on this crate, never
//! on each other.
//!
//! * [`protocol`]: the wire format `0x00 || COBS(postcard(message) || CRC16) || 0x00` and a
//!   fixed-buffer [`protocol::Decoder`] whose every outcome is a value (`docs/protocol.md`).
//! * [`plant`]: the sample type [`plant::Sample`] and the [`plant::Plant`] trait (embedded-hal
//!   style: an associated error with a kind, blocking calls) that a host loop drives and a
//!   simulated device implements.
//! * [`estimate`]: encoder counts to positions; the Tustin derivative filter for velocities.
//! * [`safety`]: NaN guard, saturation, slew limit, cart and pendulum limits with latched stop.
//! * `log` (std): the columns of a log of the state at each sample, both ends'.
//!
//! `no_std` and allocation free.
#![cfg_attr(not(feature = "std"), no_std)]
#![warn(missing_docs)]

pub mod estimate;
#[cfg(feature = "std")]
pub mod log;
pub mod plant;
pub mod protocol;
pub mod safety;

pub use plant::{Clock, ErrorKind, LinkStats, Plant, Sample};
pub use protocol::{Decoder, Event, FrameReader, Message};
pub use safety::{Safety, SafetyConfig, StopReason};

/// A setting of this crate's configurations is out of range: names the field (as in the
/// struct) and the rule it breaks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct InvalidSetting {
    /// The field, e.g. `sensor_timeout_s` or `safety.max_volts`.
    pub field: &'static str,
    /// The rule, e.g. `must be in (0, 60] s`.
    pub problem: &'static str,
}

impl core::fmt::Display for InvalidSetting {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "`{}` {}", self.field, self.problem)
    }
}

impl core::error::Error for InvalidSetting {}

/// `Err(InvalidSetting)` unless `ok` (the validation helper of every configuration on both ends).
pub fn check(ok: bool, field: &'static str, problem: &'static str) -> Result<(), InvalidSetting> {
    if ok { Ok(()) } else { Err(InvalidSetting { field, problem }) }
}
