//! [`SerialPlant`]: the [`Plant`] on the other end of a byte stream that speaks the
//! [protocol](crate::protocol): a USB-serial adapter to a rig's microcontroller, or the
//! virtual rig over a pseudo-terminal. Generic over `embedded-io` `Read + Write` (a real port:
//! `serialport` wrapped in `embedded_io_adapters::std::FromStd`; tests: byte slices) and a
//! [`Clock`] for the timeouts.
//!
//! Reads are expected to time out regularly (`ErrorKind::TimedOut`, e.g. a port opened with a
//! 1 ms timeout): that is how the plant notices a silent device. End of stream, a broken pipe or
//! any other I/O error is a lost link.

use crate::plant::{Clock, Error, ErrorKind, ErrorType, Plant, Sample};
use crate::protocol::{CommandFrame, Decoder, DecoderStats, Event, Frame, Hello, Message, PROTOCOL_VERSION};
use embedded_io::{Error as _, ErrorKind as IoKind, Read, Write};

/// Timeouts of a [`SerialPlant`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SerialConfig {
    /// No sensor frame for this long ends the run (`Timeout`), us. Default 100 ms.
    pub sensor_timeout_us: u64,
    /// The device must answer the hello and start streaming within this, us. Default 2 s.
    pub handshake_timeout_us: u64,
    /// The rate the host expects, Hz (0: accept the device's).
    pub rate_hz: u32,
}

impl Default for SerialConfig {
    fn default() -> Self {
        Self { sensor_timeout_us: 100_000, handshake_timeout_us: 2_000_000, rate_hz: 0 }
    }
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
pub struct SerialPlant<T, K> {
    io: T,
    clock: K,
    cfg: SerialConfig,
    dec: Decoder,
    rx: [u8; 512],
    pos: usize,
    len: usize,
    device: Option<Hello>,
    skipped: u64,
    last_fault: Option<crate::protocol::Fault>,
}

impl<T: Read + Write, K: Clock> SerialPlant<T, K> {
    /// Wrap a byte stream; call [`SerialPlant::connect`] before the loop.
    pub fn new(io: T, clock: K, cfg: SerialConfig) -> Self {
        Self {
            io,
            clock,
            cfg,
            dec: Decoder::new(),
            rx: [0; 512],
            pos: 0,
            len: 0,
            device: None,
            skipped: 0,
            last_fault: None,
        }
    }

    /// Give back the byte stream.
    pub fn into_inner(self) -> T {
        self.io
    }

    /// Decoder counters (frames, CRC errors, resyncs).
    pub fn decoder_stats(&self) -> DecoderStats {
        self.dec.stats()
    }

    /// Sensor frames skipped because a newer one was already waiting (the host fell behind).
    pub fn skipped_samples(&self) -> u64 {
        self.skipped
    }

    /// The device's hello, after [`SerialPlant::connect`].
    pub fn device(&self) -> Option<&Hello> {
        self.device.as_ref()
    }

    /// The last fault the device reported.
    pub fn last_fault(&self) -> Option<crate::protocol::Fault> {
        self.last_fault
    }

    fn send(&mut self, msg: &Message) -> Result<(), SerialError> {
        let f = Frame::new(msg);
        self.io.write_all(f.as_bytes()).map_err(|_| err(ErrorKind::LinkLost, "link lost (write failed)"))?;
        self.io.flush().map_err(|_| err(ErrorKind::LinkLost, "link lost (flush failed)"))
    }

    /// The next event from bytes already received, if any.
    fn buffered_event(&mut self) -> Option<Event> {
        while self.pos < self.len {
            let b = self.rx[self.pos];
            self.pos += 1;
            if let Some(e) = self.dec.feed(b) {
                return Some(e);
            }
        }
        None
    }

    /// The next valid frame, reading until `deadline_us` (then `Timeout`).
    fn next_frame(&mut self, deadline_us: u64, timeout_what: &'static str) -> Result<Message, SerialError> {
        loop {
            while let Some(e) = self.buffered_event() {
                if let Event::Frame(m) = e {
                    return Ok(m);
                }
            }
            if self.clock.now_us() > deadline_us {
                return Err(err(ErrorKind::Timeout, timeout_what));
            }
            match self.io.read(&mut self.rx) {
                Ok(0) => return Err(err(ErrorKind::LinkLost, "link lost (end of stream)")),
                Ok(n) => {
                    self.pos = 0;
                    self.len = n;
                }
                Err(e) if matches!(e.kind(), IoKind::TimedOut | IoKind::Interrupted) => {}
                Err(_) => return Err(err(ErrorKind::LinkLost, "link lost (read failed)")),
            }
        }
    }

    /// Handshake: send hello, wait for the device's hello (same protocol version, and the
    /// expected rate if one was set), then arm.
    pub fn connect(&mut self) -> Result<Hello, SerialError> {
        self.send(&Message::Hello(Hello {
            version: PROTOCOL_VERSION,
            rate_hz: self.cfg.rate_hz,
            cart_m_per_count: 0.0,
            pendulum_rad_per_count: 0.0,
        }))?;
        let deadline = self.clock.now_us() + self.cfg.handshake_timeout_us;
        let hello = loop {
            match self.next_frame(deadline, "no hello from the device")? {
                Message::Hello(h) => break h,
                Message::Fault(f) => {
                    self.last_fault = Some(f);
                    return Err(err(ErrorKind::DeviceFault, "device fault during handshake"));
                }
                _ => {}
            }
        };
        if hello.version != PROTOCOL_VERSION {
            return Err(err(ErrorKind::Protocol, "protocol version mismatch"));
        }
        if self.cfg.rate_hz != 0 && hello.rate_hz != self.cfg.rate_hz {
            return Err(err(ErrorKind::Protocol, "device sample rate differs from --rate"));
        }
        self.device = Some(hello);
        self.send(&Message::Arm)?;
        Ok(hello)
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
                match self.buffered_event() {
                    Some(Event::Frame(m)) => m,
                    Some(_) => continue,
                    None => break,
                }
            } else {
                self.next_frame(deadline, "sensor timeout")?
            };
            match msg {
                Message::Sensor(s) => {
                    if got.is_some() {
                        self.skipped += 1;
                    }
                    got = Some(Sample::from(s));
                }
                Message::Fault(f) => {
                    self.last_fault = Some(f);
                    return Err(err(ErrorKind::DeviceFault, "the device reported a fault"));
                }
                Message::Stop => return Err(err(ErrorKind::LinkLost, "the device stopped")),
                _ => {}
            }
        }
        got.ok_or(err(ErrorKind::Timeout, "sensor timeout"))
    }

    fn write_command(&mut self, seq: u32, volts: f32) -> Result<(), SerialError> {
        self.send(&Message::Command(CommandFrame { seq, volts }))
    }

    fn safe_stop(&mut self) -> Result<(), SerialError> {
        self.send(&Message::Stop)
    }
}
