//! The hardware adapter trait, in the embedded-hal style: an associated error type whose
//! [`Error::kind`] tells generic code what happened, blocking calls, and a blanket impl for
//! `&mut T`. Two implementations ship: `sip_firmware::sim::SimPlant` (in-process, virtual time) and
//! `sip_hil::SerialPlant` (any byte stream speaking the [protocol](crate::protocol)).

/// What kind of failure a [`Plant`] reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum ErrorKind {
    /// No sensor sample arrived within the timeout (a silent device).
    Timeout,
    /// The link is gone (hang-up, end of stream, broken pipe).
    LinkLost,
    /// The device answered with something unexpected (wrong version, a fault report, ...).
    Protocol,
    /// The device reported a fault (watchdog, limit switch).
    DeviceFault,
    /// Anything else.
    Other,
}

/// A [`Plant`] error.
pub trait Error: core::fmt::Debug {
    /// The kind of failure.
    fn kind(&self) -> ErrorKind;
}

impl Error for ErrorKind {
    fn kind(&self) -> ErrorKind {
        *self
    }
}

/// The error type of a [`Plant`].
pub trait ErrorType {
    /// The error.
    type Error: Error;
}

impl<T: ErrorType + ?Sized> ErrorType for &mut T {
    type Error = T::Error;
}

/// One sensor sample, as the device reports it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Sample {
    /// Sample number since arming.
    pub seq: u32,
    /// Device time, us since arming. The wire carries 32 bits (it wraps after 71.6 minutes);
    /// plants unwrap it, so this count keeps growing for runs of any length.
    pub device_time_us: u64,
    /// Cart encoder, counts (0 at the track centre, right positive).
    pub cart_counts: i32,
    /// Pendulum encoder, counts (0 upright, counter-clockwise positive).
    pub pendulum_counts: i32,
    /// Joint encoder of the double pendulum, counts (the upper link relative to the lower, 0
    /// in line, counter-clockwise positive); `None` for the single pendulum.
    pub joint_counts: Option<i32>,
    /// Status flags ([`crate::protocol::status`]).
    pub status: u8,
}

/// Counters of the link between the host and the device (zero for an in-process plant).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct LinkStats {
    /// Frames dropped for a CRC mismatch.
    pub crc_errors: u64,
    /// Garbage or overlong runs skipped while resynchronising.
    pub resyncs: u64,
    /// Samples the plant skipped on purpose because a newer one was already waiting (the host
    /// fell behind); they are not lost on the way.
    pub skipped_samples: u64,
}

/// A pendulum rig: sensor samples in, voltage commands out.
///
/// The plant owns the clock: [`Plant::read_sample`] blocks until the next sample exists (a
/// hardware-clocked device paces the loop; a simulated plant advances virtual time).
pub trait Plant: ErrorType {
    /// The next sensor sample (blocking).
    fn read_sample(&mut self) -> Result<Sample, Self::Error>;

    /// The voltage (V) to apply in answer to sample `seq`.
    fn write_command(&mut self, seq: u32, volts: f32) -> Result<(), Self::Error>;

    /// Stop safely: 0 V and disarm. Must be callable at any time, also after an error.
    fn safe_stop(&mut self) -> Result<(), Self::Error>;

    /// The link's counters so far.
    fn link_stats(&self) -> LinkStats {
        LinkStats::default()
    }
}

impl<T: Plant + ?Sized> Plant for &mut T {
    fn read_sample(&mut self) -> Result<Sample, Self::Error> {
        (**self).read_sample()
    }
    fn write_command(&mut self, seq: u32, volts: f32) -> Result<(), Self::Error> {
        (**self).write_command(seq, volts)
    }
    fn safe_stop(&mut self) -> Result<(), Self::Error> {
        (**self).safe_stop()
    }
    fn link_stats(&self) -> LinkStats {
        (**self).link_stats()
    }
}

/// A monotonic clock in microseconds (for latency statistics and timeouts).
pub trait Clock {
    /// Microseconds since an arbitrary origin; never decreases.
    fn now_us(&self) -> u64;
}

impl<T: Clock + ?Sized> Clock for &T {
    fn now_us(&self) -> u64 {
        (**self).now_us()
    }
}

/// The host's monotonic clock (`std::time::Instant`).
#[cfg(feature = "std")]
#[derive(Debug, Clone, Copy)]
pub struct StdClock {
    origin: std::time::Instant,
}

#[cfg(feature = "std")]
impl Default for StdClock {
    fn default() -> Self {
        Self { origin: std::time::Instant::now() }
    }
}

#[cfg(feature = "std")]
impl Clock for StdClock {
    fn now_us(&self) -> u64 {
        self.origin.elapsed().as_micros() as u64
    }
}
