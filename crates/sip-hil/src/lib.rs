//! # sip-hil: the path from a trained policy to the pendulum rig
//!
//! * [`plant`]: the [`Plant`] trait (embedded-hal style: associated error with a kind,
//!   blocking calls, blanket `&mut T` impl) and [`Clock`].
//! * [`protocol`]: the wire format `0x00 || COBS(postcard(message) || CRC16) || 0x00` and a
//!   fixed-buffer [`Decoder`] whose every outcome is a value.
//! * [`safety`]: NaN guard, saturation, slew limit, cart and pendulum limits with latched stop.
//! * [`estimate`]: encoder counts to positions; Tustin derivative filter for velocities.
//! * [`control_loop`]: the loop, generic over plant, controller and clock (feature `alloc`).
//! * [`serial`]: [`SerialPlant`] over any `embedded-io` byte stream.
//! * [`monitor`]: record a device that runs its own controller (`sip monitor`).
//!
//! The device end of the link (the firmware, the simulated board, the in-process `SimPlant`
//! and the virtual rig `sip rig`) is the `sip-firmware` crate, which builds on this one's
//! protocol, estimator and safety layer.
//!
//! The traits, protocol, safety layer, estimator and the serial plant are `no_std` and
//! allocation free; the loop's latency statistics need `alloc`. The wire format is written down
//! in `docs/protocol.md`.
#![cfg_attr(not(feature = "std"), no_std)]
#![warn(missing_docs)]

#[cfg(feature = "alloc")]
extern crate alloc;

#[cfg(feature = "alloc")]
pub mod control_loop;
pub mod estimate;
pub mod monitor;
pub mod plant;
pub mod protocol;
pub mod safety;
pub mod serial;

pub use plant::{Clock, ErrorKind, LinkStats, Plant, Sample};
pub use protocol::{Decoder, Event, FrameReader, Message};
pub use safety::{Safety, SafetyConfig, StopReason};
pub use serial::{SerialConfig, SerialPlant, StopReport};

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

/// `Err(InvalidSetting)` unless `ok`.
pub(crate) fn check(ok: bool, field: &'static str, problem: &'static str) -> Result<(), InvalidSetting> {
    if ok { Ok(()) } else { Err(InvalidSetting { field, problem }) }
}
