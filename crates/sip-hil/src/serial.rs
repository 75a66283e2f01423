//! [`SerialPlant`]: the [`Plant`] on the other end of a byte stream that speaks the
//! [protocol](crate::protocol): a USB-serial adapter to a rig's microcontroller, or the
//! virtual rig over a pseudo-terminal. Generic over `embedded-io` `Read + Write` (a real port:
//! `serialport` wrapped in `embedded_io_adapters::std::FromStd`; tests: byte slices) and a
//! [`Clock`] for the timeouts.
//!
//! Reads are expected to time out regularly (`ErrorKind::TimedOut`, e.g. a port opened with a
//! 1 ms timeout): that is how the plant notices a silent device. End of stream, a broken pipe or
//! any other I/O error is a lost link.

use crate::plant::{Clock, Error, ErrorKind, ErrorType, LinkStats, Plant, Sample};
use crate::protocol::{
    CommandFrame, DecoderStats, Event, Frame, FrameReader, Hello, Hello2, Message, OLDEST_VERSION, PROTOCOL_VERSION,
};
use crate::{InvalidSetting, check};
use embedded_io::{Error as _, ErrorKind as IoKind, Read, Write};

/// Timeouts of a [`SerialPlant`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SerialConfig {
    /// No sensor frame at all for this long ends a read (`Timeout`), us. Default 100 ms. (The
    /// loop's own `sensor_timeout_s` also counts frames that arrive but are not fresh.)
    pub sensor_timeout_us: u64,
    /// The device must answer the hello within this, us. Default 3 s.
    pub handshake_timeout_us: u64,
    /// After `Stop`, how long the host waits for the device's acknowledgement (its own `Stop`
    /// frame), us. Default 500 ms (a USB-serial adapter's latency both ways, and a busy host, with a margin).
    pub stop_ack_timeout_us: u64,
}

impl Default for SerialConfig {
    fn default() -> Self {
        Self { sensor_timeout_us: 100_000, handshake_timeout_us: 3_000_000, stop_ack_timeout_us: 500_000 }
    }
}

impl SerialConfig {
    /// Every timeout in (0, 60 s].
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        let ok = |us: u64| us > 0 && us <= 60_000_000;
        check(ok(self.sensor_timeout_us), "sensor_timeout_us", "must be in (0, 60 s]")?;
        check(ok(self.handshake_timeout_us), "handshake_timeout_us", "must be in (0, 60 s]")?;
        check(ok(self.stop_ack_timeout_us), "stop_ack_timeout_us", "must be in (0, 60 s]")
    }
}

/// How the last safe stop went (see [`SerialPlant::safe_stop`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct StopReport {
    /// The 0 V command and the `Stop` frame were both written to the link.
    pub sent: bool,
    /// The device acknowledged the `Stop` with its own `Stop` frame within
    /// [`SerialConfig::stop_ack_timeout_us`].
    pub acknowledged: bool,
}

/// A [`SerialPlant`] error: its kind and what happened.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SerialError {
    /// The kind.
    pub kind: ErrorKind,
    /// What happened.
    pub what: &'static str,
}

impl Error for SerialError {
    fn kind(&self) -> ErrorKind {
        self.kind
    }
}

impl core::fmt::Display for SerialError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.what)
    }
}

const fn err(kind: ErrorKind, what: &'static str) -> SerialError {
    SerialError { kind, what }
}

/// The plant over a framed serial link.
///
/// The wire's 32-bit device time (it wraps after 71.6 minutes) is unwrapped here: each sample's
/// time is the previous one plus the signed 32-bit difference, so [`Sample::device_time_us`]
/// keeps growing across wraps while a clock that steps back still shows as stepping back.
///
/// Stopping: [`Plant::safe_stop`] sends a 0 V command and then `Stop`, and waits for the
/// device's acknowledgement ([`SerialPlant::stop_report`]). A plant dropped after
/// [`SerialPlant::connect`] without a safe stop (an early return, a panic that unwinds) stops
/// the device the same way first.
pub struct SerialPlant<T: Read + Write, K: Clock> {
    // `None` only after `into_inner`.
    io: Option<T>,
    clock: K,
    cfg: SerialConfig,
    rx: FrameReader,
    device: Option<Hello2>,
    skipped: u64,
    last_fault: Option<crate::protocol::Fault>,
    time: Option<(u32, i64)>,
    last_seq: Option<u32>,
    // Armed by `connect` and not stopped since.
    running: bool,
    stop: StopReport,
}

impl<T: Read + Write, K: Clock> SerialPlant<T, K> {
    /// Wrap a byte stream; call [`SerialPlant::connect`] before the loop.
    pub fn new(io: T, clock: K, cfg: SerialConfig) -> Self {
        Self {
            io: Some(io),
            clock,
            cfg,
            rx: FrameReader::new(),
            device: None,
            skipped: 0,
            last_fault: None,
            time: None,
            last_seq: None,
            running: false,
            stop: StopReport::default(),
        }
    }

    /// Give back the byte stream (without stopping the device).
    pub fn into_inner(mut self) -> T {
        self.running = false;
        match self.io.take() {
            Some(io) => io,
            // `io` is only taken here, by value: unreachable.
            None => unreachable!("SerialPlant::into_inner called twice"),
        }
    }

    /// How the last [`Plant::safe_stop`] went (all false before one).
    pub fn stop_report(&self) -> StopReport {
        self.stop
    }

    /// Decoder counters (frames, CRC errors, resyncs).
    pub fn decoder_stats(&self) -> DecoderStats {
        self.rx.stats()
    }

    /// Sensor frames skipped because a newer one was already waiting (the host fell behind).
    pub fn skipped_samples(&self) -> u64 {
        self.skipped
    }

    /// The device's hello, after [`SerialPlant::connect`] (a version-1 device's in version 2's
    /// terms: no joint encoder).
    pub fn device(&self) -> Option<&Hello2> {
        self.device.as_ref()
    }

    /// The last fault the device reported.
    pub fn last_fault(&self) -> Option<crate::protocol::Fault> {
        self.last_fault
    }

    fn send(&mut self, msg: &Message) -> Result<(), SerialError> {
        let f = Frame::new(msg);
        let io = self.io.as_mut().ok_or(err(ErrorKind::LinkLost, "link lost (the stream was taken)"))?;
        io.write_all(f.as_bytes()).map_err(|_| err(ErrorKind::LinkLost, "link lost (write failed)"))?;
        io.flush().map_err(|_| err(ErrorKind::LinkLost, "link lost (flush failed)"))
    }

    /// The next valid frame, reading until `deadline_us` (then `Timeout`).
    fn next_frame(&mut self, deadline_us: u64, timeout_what: &'static str) -> Result<Message, SerialError> {
        loop {
            while let Some(e) = self.rx.next_event() {
                match e {
                    Event::Frame(m) => return Ok(m),
                    Event::UnknownFault(_) => {
                        return Err(err(
                            ErrorKind::DeviceFault,
                            "the device reported a fault of a code this host does not know",
                        ));
                    }
                    Event::CrcError | Event::Overflow | Event::Garbage => {}
                }
            }
            if self.clock.now_us() > deadline_us {
                return Err(err(ErrorKind::Timeout, timeout_what));
            }
            let Some(io) = self.io.as_mut() else {
                return Err(err(ErrorKind::LinkLost, "link lost (the stream was taken)"));
            };
            match self.rx.refill(|buf| io.read(buf)) {
                Ok(0) => return Err(err(ErrorKind::LinkLost, "link lost (end of stream)")),
                Ok(_) => {}
                Err(e) if matches!(e.kind(), IoKind::TimedOut | IoKind::Interrupted) => {}
                Err(_) => return Err(err(ErrorKind::LinkLost, "link lost (read failed)")),
            }
        }
    }

    /// The unwrapped device time of a sensor frame's 32-bit `time_us`.
    fn unwrap_time(&mut self, raw: u32) -> u64 {
        let t = match self.time {
            None => raw as i64,
            Some((last_raw, last)) => last + raw.wrapping_sub(last_raw) as i32 as i64,
        };
        self.time = Some((raw, t));
        t.max(0) as u64
    }

    /// Handshake: send hello, wait for the device's hello (a protocol version this side speaks,
    /// and the rate `expected_rate_hz` unless it is 0), then arm. The host opens with version 2;
    /// a device that answers `Fault { Protocol }` (a version-1 device) is greeted again with
    /// version 1 and, when it answers, runs as a single pendulum. The answer, in version 2's
    /// terms, says which pendulum the device carries ([`Hello2::pendulum`]).
    pub fn connect(&mut self, expected_rate_hz: u32) -> Result<Hello2, SerialError> {
        let hello = self.handshake(expected_rate_hz)?;
        self.arm()?;
        Ok(hello)
    }

    /// [`SerialPlant::connect`] without the arming: the device's hello, checked, for a caller
    /// that decides from it whether to run (a host of the other pendulum refuses before the
    /// device ever samples); then [`SerialPlant::arm`].
    pub fn handshake(&mut self, expected_rate_hz: u32) -> Result<Hello2, SerialError> {
        let hello = match self.greet(PROTOCOL_VERSION, expected_rate_hz)? {
            Some(h) => h,
            None => self
                .greet(OLDEST_VERSION, expected_rate_hz)?
                .ok_or(err(ErrorKind::Protocol, "the device speaks neither protocol version 2 nor 1"))?,
        };
        if let Some(j) = (hello.joint_rad_per_count != 0.0).then_some(hello.joint_rad_per_count)
            && !(j.is_finite() && j > 0.0 && j <= 1e-2)
        {
            return Err(err(ErrorKind::Protocol, "the device announced no usable joint encoder resolution"));
        }
        if expected_rate_hz != 0 && hello.rate_hz != expected_rate_hz {
            return Err(err(ErrorKind::Protocol, "the device's sample rate differs from the expected rate"));
        }
        // The host reads the encoders at the device's resolutions: they must be ones an IP02 can
        // have (at most 1 cm and 0.01 rad per count), or the host would misread every angle.
        let usable = |v: f32| v.is_finite() && v > 0.0 && v <= 1e-2;
        if !(usable(hello.cart_m_per_count) && usable(hello.pendulum_rad_per_count)) {
            return Err(err(ErrorKind::Protocol, "the device announced no usable encoder resolution"));
        }
        self.device = Some(hello);
        Ok(hello)
    }

    /// Arm the device after [`SerialPlant::handshake`]: it starts sampling. From here on a
    /// plant dropped without a safe stop stops the device first.
    pub fn arm(&mut self) -> Result<(), SerialError> {
        if self.device.is_none() {
            return Err(err(ErrorKind::Protocol, "arm before a handshake"));
        }
        self.running = true;
        self.send(&Message::Arm)
    }

    /// A sample is of the pendulum the device announced: three encoders from the double
    /// pendulum, two from the single; a `Protocol` error otherwise.
    fn check_kind(&self, sample: &Sample) -> Result<(), SerialError> {
        let double = self.device.is_some_and(|h| h.pendulum() == sip_dynamics::Pendulum::Double);
        if sample.joint_counts.is_some() == double {
            return Ok(());
        }
        Err(err(
            ErrorKind::Protocol,
            if double {
                "the device announced a joint encoder and sent a sample without it"
            } else {
                "the device announced no joint encoder and sent a sample with one"
            },
        ))
    }

    /// One hello of `version`, and the device's answer: `Some` for a hello of that version,
    /// `None` for `Fault { Protocol }` (the device does not speak it).
    fn greet(&mut self, version: u16, expected_rate_hz: u32) -> Result<Option<Hello2>, SerialError> {
        self.send(&Message::Hello(Hello {
            version,
            rate_hz: expected_rate_hz,
            cart_m_per_count: 0.0,
            pendulum_rad_per_count: 0.0,
        }))?;
        let deadline = self.clock.now_us() + self.cfg.handshake_timeout_us;
        loop {
            match self.next_frame(deadline, "no hello from the device")? {
                Message::Hello2(h) if version == PROTOCOL_VERSION && h.version == PROTOCOL_VERSION => {
                    return Ok(Some(h));
                }
                // A version-1 hello answers either greeting: the device speaks version 1.
                Message::Hello(h) if h.version == OLDEST_VERSION => {
                    return Ok(Some(Hello2::from(h)));
                }
                Message::Hello(_) | Message::Hello2(_) => {
                    return Err(err(ErrorKind::Protocol, "protocol version mismatch"));
                }
                // The refusal of a version is the negotiation's, not a fault of the run.
                Message::Fault(f) if f.code == crate::protocol::FaultCode::Protocol => return Ok(None),
                Message::Fault(f) => {
                    self.last_fault = Some(f);
                    return Err(err(ErrorKind::DeviceFault, "device fault during handshake"));
                }
                _ => {}
            }
        }
    }

    /// Wait up to the acknowledgement timeout for the device's `Stop` (other frames, such as
    /// the samples still on their way, are passed over).
    fn await_stop_ack(&mut self) -> bool {
        let deadline = self.clock.now_us().saturating_add(self.cfg.stop_ack_timeout_us);
        loop {
            match self.next_frame(deadline, "no stop acknowledgement") {
                Ok(Message::Stop) => return true,
                Ok(Message::Fault(f)) => self.last_fault = Some(f),
                Ok(_) => {}
                Err(_) => return false,
            }
        }
    }
}

impl<T: Read + Write, K: Clock> Drop for SerialPlant<T, K> {
    fn drop(&mut self) {
        if self.running {
            let _ = Plant::safe_stop(self);
        }
    }
}

impl<T: Read + Write, K: Clock> SerialPlant<T, K> {
    /// The next telemetry frame of a device running its own controller (standalone mode),
    /// waiting up to the sensor timeout: its sample (device time unwrapped like a sample's;
    /// the joint's counts from a double pendulum) and the voltage the device chose. A device in
    /// link mode (sensor frames), or a frame of the other pendulum than the hello announced, is
    /// a `Protocol` error.
    pub fn read_telemetry(&mut self) -> Result<(Sample, f32), SerialError> {
        let deadline = self.clock.now_us() + self.cfg.sensor_timeout_us;
        loop {
            let m = self.next_frame(deadline, "no telemetry within the timeout")?;
            if let Some((s, volts)) = Sample::from_telemetry(&m) {
                self.check_kind(&s)?;
                self.last_seq = Some(s.seq);
                let device_time_us = self.unwrap_time(s.device_time_us as u32);
                return Ok((Sample { device_time_us, ..s }, volts));
            }
            match m {
                Message::Sensor(_) | Message::Sensor3(_) => {
                    return Err(err(ErrorKind::Protocol, "the device sends sensor frames: it is in link mode"));
                }
                Message::Fault(f) => {
                    self.last_fault = Some(f);
                    return Err(err(ErrorKind::DeviceFault, "the device reported a fault"));
                }
                Message::Stop => return Err(err(ErrorKind::LinkLost, "the device stopped")),
                _ => {}
            }
        }
    }

    /// The host's clock, us.
    pub fn now_us(&self) -> u64 {
        self.clock.now_us()
    }

    /// The sensor timeout, us.
    pub fn sensor_timeout_us(&self) -> u64 {
        self.cfg.sensor_timeout_us
    }

    /// The unwrapped device time of the last sample or telemetry frame, us.
    pub fn device_time_us(&self) -> Option<u64> {
        self.time.map(|(_, t)| t.max(0) as u64)
    }
}

impl<T: Read + Write, K: Clock> ErrorType for SerialPlant<T, K> {
    type Error = SerialError;
}

impl<T: Read + Write, K: Clock> Plant for SerialPlant<T, K> {
    fn read_sample(&mut self) -> Result<Sample, SerialError> {
        let deadline = self.clock.now_us() + self.cfg.sensor_timeout_us;
        let mut got: Option<Sample> = None;
        loop {
            let msg = if got.is_some() {
                // Drain what is already here without blocking: keep the newest sample.
                match self.rx.next_event() {
                    Some(Event::Frame(m)) => m,
                    Some(_) => continue,
                    None => break,
                }
            } else {
                self.next_frame(deadline, "sensor timeout")?
            };
            let (sample, time_us) = match msg {
                Message::Sensor(s) => (Sample::from(s), s.time_us),
                Message::Sensor3(s) => (Sample::from(s), s.time_us),
                Message::Fault(f) => {
                    self.last_fault = Some(f);
                    return Err(err(ErrorKind::DeviceFault, "the device reported a fault"));
                }
                Message::Stop => return Err(err(ErrorKind::LinkLost, "the device stopped")),
                _ => continue,
            };
            self.check_kind(&sample)?;
            if got.is_some() {
                self.skipped += 1;
            }
            self.last_seq = Some(sample.seq);
            got = Some(Sample { device_time_us: self.unwrap_time(time_us), ..sample });
        }
        got.ok_or(err(ErrorKind::Timeout, "sensor timeout"))
    }

    fn write_command(&mut self, seq: u32, volts: f32) -> Result<(), SerialError> {
        self.send(&Message::Command(CommandFrame { seq, volts }))
    }

    /// 0 V (a command for the newest sample seen: a device applies a 0 V command whatever
    /// sample it answers), then `Stop`, then up to [`SerialConfig::stop_ack_timeout_us`] for the
    /// device's acknowledgement. Both frames are sent even when the first write fails.
    fn safe_stop(&mut self) -> Result<(), SerialError> {
        self.running = false;
        let seq = self.last_seq.unwrap_or(0);
        let zero = self.send(&Message::Command(CommandFrame { seq, volts: 0.0 }));
        let stop = self.send(&Message::Stop);
        let sent = zero.is_ok() && stop.is_ok();
        let acknowledged = sent && self.await_stop_ack();
        self.stop = StopReport { sent, acknowledged };
        zero.and(stop)
    }

    fn link_stats(&self) -> LinkStats {
        let d = self.rx.stats();
        LinkStats { crc_errors: d.crc_errors, resyncs: d.resyncs, skipped_samples: self.skipped }
    }
}
