//! The wire protocol between the host (`sip deploy`) and the device (the rig, real or
//! virtual). Layout in `docs/protocol.md`.
//!
//! A frame on the wire is `0x00 || COBS(payload || crc16_le(payload)) || 0x00`, where the
//! payload is one [`Message`] in postcard (varint integers, zig-zag for signed, IEEE-754
//! little-endian floats, the enum variant as a varint index) and the CRC is CRC-16/CCITT-FALSE
//! (`CRC_16_IBM_3740`: polynomial 0x1021, initial value 0xFFFF, no reflection, no final XOR).
//! COBS removes every zero byte from the frame body, so a zero always delimits frames and a
//! decoder resynchronises at the next zero after garbage or a truncated frame.

use crc::{CRC_16_IBM_3740, Crc};
use serde::{Deserialize, Serialize};

/// Protocol version carried in [`Hello`]; bumped on any change a peer must know of.
///
/// Version 2 adds the double pendulum's third encoder: the device's answer [`Hello2`] (which
/// says whether a joint encoder is fitted), the three-encoder sample [`Sensor3Frame`] and its
/// standalone form [`Telemetry3`]. Every
/// version-1 frame keeps its layout and meaning, so the two versions interoperate:
///
/// * a host of version 2 opens with `Hello { version: 2 }`; a version-2 device answers
///   [`Hello2`], a version-1 device `Fault { Protocol }`, and the host then opens again with
///   `Hello { version: 1 }`, which the old device answers with its `Hello` (a single pendulum);
/// * a device of version 2 answers `Hello { version: 1 }` (an old host) with a version-1
///   `Hello` when it is a single pendulum, and with `Fault { Protocol }` when it carries the
///   double pendulum, which an old host cannot run;
/// * a single pendulum's samples are `Sensor` frames in either version; only a device with the
///   joint encoder sends `Sensor3`.
pub const PROTOCOL_VERSION: u16 = 2;

/// The oldest version this side still speaks (see [`PROTOCOL_VERSION`]).
pub const OLDEST_VERSION: u16 = 1;

/// Largest payload (postcard bytes) any message encodes to (a [`Telemetry3`] frame with every
/// varint at its longest).
pub const MAX_PAYLOAD: usize = 31;
/// Largest frame on the wire: two delimiters, COBS overhead and the CRC.
pub const MAX_FRAME: usize = cobs::max_encoding_length(MAX_PAYLOAD + 2) + 2;

const CRC: Crc<u16> = Crc::<u16>::new(&CRC_16_IBM_3740);

/// Status flags of a [`SensorFrame`].
pub mod status {
    /// The device is armed (commands drive the motor).
    pub const ARMED: u8 = 0x01;
    /// The device watchdog has zeroed the motor (no fresh command in time).
    pub const WATCHDOG: u8 = 0x02;
    /// An end-of-track limit switch is pressed.
    pub const LIMIT_SWITCH: u8 = 0x04;
    /// A command arrived after its sample period had ended (it was ignored); set in the next
    /// sample only.
    pub const LATE_COMMAND: u8 = 0x08;
    /// The device itself missed sample deadlines (it was stalled) before this sample: the samples
    /// in between were never sent, and the watchdog gave the host a fresh window. Tells a
    /// device's own overrun apart from a silent host. Set in the first sample after the stall.
    pub const DEVICE_OVERRUN: u8 = 0x10;
    /// The device's own latched limit (cart travel, pendulum angle, end-of-track switch, or a
    /// peripheral failure) holds the motor at 0 V until the host sends `Stop` and `Arm` again.
    pub const LATCHED: u8 = 0x20;
}

/// Version and sampling information: the host's opening of the handshake (every version), and
/// a version-1 device's answer (a version-2 device answers [`Hello2`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Hello {
    /// [`PROTOCOL_VERSION`] of the sender.
    pub version: u16,
    /// Sample rate, Hz (the device's; the host sends the rate it expects, or 0).
    pub rate_hz: u32,
    /// Cart encoder resolution, m/count (0 from the host).
    pub cart_m_per_count: f32,
    /// Pendulum encoder resolution, rad/count (0 from the host).
    pub pendulum_rad_per_count: f32,
}

/// A version-2 device's answer to a host's `Hello { version: 2 }`: its rate, its encoders and
/// whether the joint encoder of the double pendulum is fitted.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Hello2 {
    /// The device's [`PROTOCOL_VERSION`] (2).
    pub version: u16,
    /// Sample rate, Hz.
    pub rate_hz: u32,
    /// Cart encoder resolution, m/count.
    pub cart_m_per_count: f32,
    /// Pivot encoder resolution (the single pendulum, or the double's lower link), rad/count.
    pub pendulum_rad_per_count: f32,
    /// Joint encoder resolution (the upper link relative to the lower), rad/count; 0 when no
    /// joint encoder is fitted (a single pendulum, whose samples are `Sensor` frames).
    pub joint_rad_per_count: f32,
}

impl Hello2 {
    /// The pendulum the device carries: double when a joint encoder is fitted.
    pub fn pendulum(&self) -> sip_dynamics::Pendulum {
        if self.joint_rad_per_count == 0.0 { sip_dynamics::Pendulum::Single } else { sip_dynamics::Pendulum::Double }
    }
}

impl From<Hello> for Hello2 {
    /// What a version-1 device's hello says in version 2's terms (no joint encoder).
    fn from(h: Hello) -> Self {
        Self {
            version: h.version,
            rate_hz: h.rate_hz,
            cart_m_per_count: h.cart_m_per_count,
            pendulum_rad_per_count: h.pendulum_rad_per_count,
            joint_rad_per_count: 0.0,
        }
    }
}

/// One sensor sample, device to host.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct SensorFrame {
    /// Sample number since arming, from 0; wraps at 2^32.
    pub seq: u32,
    /// Device time of the sample, us since arming (wraps after ~71 minutes).
    pub time_us: u32,
    /// Cart encoder, counts (0 at the track centre).
    pub cart: i32,
    /// Pendulum encoder, counts (0 upright; counter-clockwise positive).
    pub pendulum: i32,
    /// [`status`] flags.
    pub status: u8,
}

impl From<SensorFrame> for crate::plant::Sample {
    fn from(s: SensorFrame) -> Self {
        Self {
            seq: s.seq,
            device_time_us: s.time_us as u64,
            cart_counts: s.cart,
            pendulum_counts: s.pendulum,
            joint_counts: None,
            status: s.status,
        }
    }
}

/// One sample of the double pendulum's three encoders, device to host (version 2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Sensor3Frame {
    /// Sample number since arming, from 0; wraps at 2^32.
    pub seq: u32,
    /// Device time of the sample, us since arming (wraps after ~71 minutes).
    pub time_us: u32,
    /// Cart encoder, counts (0 at the track centre).
    pub cart: i32,
    /// Pivot encoder: the lower link from upright, counts (counter-clockwise positive).
    pub pendulum: i32,
    /// Joint encoder: the upper link relative to the lower, counts (0 when in line,
    /// counter-clockwise positive).
    pub joint: i32,
    /// [`status`] flags.
    pub status: u8,
}

impl From<Sensor3Frame> for crate::plant::Sample {
    fn from(s: Sensor3Frame) -> Self {
        Self {
            seq: s.seq,
            device_time_us: s.time_us as u64,
            cart_counts: s.cart,
            pendulum_counts: s.pendulum,
            joint_counts: Some(s.joint),
            status: s.status,
        }
    }
}

impl crate::plant::Sample {
    /// The wire form of a sample: `Sensor3` when it carries the joint encoder, else `Sensor`
    /// (device time wraps at 2^32 us).
    pub fn to_message(&self) -> Message {
        let time_us = self.device_time_us as u32;
        match self.joint_counts {
            Some(joint) => Message::Sensor3(Sensor3Frame {
                seq: self.seq,
                time_us,
                cart: self.cart_counts,
                pendulum: self.pendulum_counts,
                joint,
                status: self.status,
            }),
            None => Message::Sensor(SensorFrame::from(self)),
        }
    }
}

impl crate::plant::Sample {
    /// The standalone form of a sample with the voltage its device chose: `Telemetry3` when it
    /// carries the joint encoder, else `Telemetry`.
    pub fn to_telemetry(&self, volts: f32) -> Message {
        let (seq, time_us, cart, pendulum, status) =
            (self.seq, self.device_time_us as u32, self.cart_counts, self.pendulum_counts, self.status);
        match self.joint_counts {
            Some(joint) => Message::Telemetry3(Telemetry3 { seq, time_us, cart, pendulum, joint, volts, status }),
            None => Message::Telemetry(Telemetry { seq, time_us, cart, pendulum, volts, status }),
        }
    }

    /// The sample a `Telemetry` or `Telemetry3` frame carries, and its voltage.
    pub fn from_telemetry(m: &Message) -> Option<(Self, f32)> {
        let (seq, time_us, cart, pendulum, joint, volts, status) = match *m {
            Message::Telemetry(t) => (t.seq, t.time_us, t.cart, t.pendulum, None, t.volts, t.status),
            Message::Telemetry3(t) => (t.seq, t.time_us, t.cart, t.pendulum, Some(t.joint), t.volts, t.status),
            _ => return None,
        };
        let s = Self {
            seq,
            device_time_us: time_us as u64,
            cart_counts: cart,
            pendulum_counts: pendulum,
            joint_counts: joint,
            status,
        };
        Some((s, volts))
    }
}

impl From<&crate::plant::Sample> for SensorFrame {
    /// The wire form of a sample (device time wraps at 2^32 us).
    fn from(s: &crate::plant::Sample) -> Self {
        Self {
            seq: s.seq,
            time_us: s.device_time_us as u32,
            cart: s.cart_counts,
            pendulum: s.pendulum_counts,
            status: s.status,
        }
    }
}

/// A voltage command for one sample, host to device.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CommandFrame {
    /// The `seq` of the sample this command answers.
    pub seq: u32,
    /// Motor voltage, V.
    pub volts: f32,
}

/// The wire index of `Message::Fault`.
const FAULT_TAG: u8 = 5;

/// Why a device reports a fault.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[non_exhaustive]
pub enum FaultCode {
    /// No fresh command within the watchdog timeout: the motor was set to 0 V.
    Watchdog,
    /// An end-of-track limit switch was hit.
    LimitSwitch,
    /// The device received something it cannot act on.
    Protocol,
    /// A device-side failure (a peripheral that failed to act).
    Internal,
    /// The device's own latched cart or pendulum limit was passed: the motor is at 0 V until
    /// `Stop` and `Arm`.
    SoftLimit,
}

/// A fault report, device to host.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Fault {
    /// What happened.
    pub code: FaultCode,
    /// The sample at which it happened.
    pub seq: u32,
}

/// One sample of a device running its own controller (standalone mode), device to host: the
/// sensor sample and the voltage the device's controller and safety layer chose for it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Telemetry {
    /// Sample number since arming.
    pub seq: u32,
    /// Device time of the sample, us since arming (wraps after ~71 minutes).
    pub time_us: u32,
    /// Cart encoder, counts.
    pub cart: i32,
    /// Pendulum encoder, counts.
    pub pendulum: i32,
    /// The voltage applied from this sample on, V.
    pub volts: f32,
    /// [`status`] flags.
    pub status: u8,
}

/// A standalone double pendulum's sample and its own command (version 2): [`Telemetry`] with the
/// joint encoder.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Telemetry3 {
    /// Sample number since arming.
    pub seq: u32,
    /// Device time of the sample, us since arming (wraps after ~71 minutes).
    pub time_us: u32,
    /// Cart encoder, counts.
    pub cart: i32,
    /// Pivot encoder (the lower link), counts.
    pub pendulum: i32,
    /// Joint encoder (the upper link relative to the lower), counts.
    pub joint: i32,
    /// The voltage applied from this sample on, V.
    pub volts: f32,
    /// [`status`] flags.
    pub status: u8,
}

/// Every message of the protocol. The variant index is the first payload byte.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Message {
    /// 0: version handshake (both directions).
    Hello(Hello),
    /// 1: host asks the device to start sampling and accepting commands.
    Arm,
    /// 2: host asks for a safe stop (0 V, disarm); the device stops streaming.
    Stop,
    /// 3: a sensor sample (device to host).
    Sensor(SensorFrame),
    /// 4: a voltage command (host to device).
    Command(CommandFrame),
    /// 5: a fault report (device to host).
    Fault(Fault),
    /// 6: a standalone device's sample and its own command (device to host).
    Telemetry(Telemetry),
    /// 7: a version-2 device's answer to a version-2 hello (device to host).
    Hello2(Hello2),
    /// 8: a sample of the double pendulum's three encoders (device to host; version 2).
    Sensor3(Sensor3Frame),
    /// 9: a standalone double pendulum's sample and its own command (device to host; version 2).
    Telemetry3(Telemetry3),
}

impl Message {
    /// The sensor sample of a `Sensor` or `Sensor3` frame, without the joint encoder: what a
    /// check of a sample's sequence, timing and flags reads, whichever pendulum sent it.
    pub fn sensor(&self) -> Option<SensorFrame> {
        match *self {
            Message::Sensor(s) => Some(s),
            Message::Sensor3(s) => Some(SensorFrame {
                seq: s.seq,
                time_us: s.time_us,
                cart: s.cart,
                pendulum: s.pendulum,
                status: s.status,
            }),
            _ => None,
        }
    }

    /// The [`status`] flags of a sample frame (`Sensor`, `Sensor3`, `Telemetry`, `Telemetry3`).
    pub fn status_mut(&mut self) -> Option<&mut u8> {
        match self {
            Message::Sensor(s) => Some(&mut s.status),
            Message::Sensor3(s) => Some(&mut s.status),
            Message::Telemetry(t) => Some(&mut t.status),
            Message::Telemetry3(t) => Some(&mut t.status),
            _ => None,
        }
    }
}

/// Encoding failed: the output buffer is too small (use [`MAX_FRAME`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BufferTooSmall;

/// Encode `msg` as one delimited frame into `out`; returns the number of bytes written.
pub fn encode(msg: &Message, out: &mut [u8]) -> Result<usize, BufferTooSmall> {
    let mut raw = [0u8; MAX_PAYLOAD + 2];
    let n = postcard::to_slice(msg, &mut raw[..MAX_PAYLOAD]).map_err(|_| BufferTooSmall)?.len();
    let crc = CRC.checksum(&raw[..n]);
    raw[n..n + 2].copy_from_slice(&crc.to_le_bytes());
    let body = n + 2;
    if out.len() < cobs::max_encoding_length(body) + 2 {
        return Err(BufferTooSmall);
    }
    out[0] = 0;
    let m = cobs::encode(&raw[..body], &mut out[1..]);
    out[1 + m] = 0;
    Ok(m + 2)
}

/// A frame encoded into a fixed buffer.
#[derive(Clone, Copy)]
pub struct Frame {
    pub(crate) buf: [u8; MAX_FRAME],
    pub(crate) len: usize,
}

impl Frame {
    /// Encode `msg` (every [`Message`] fits in [`MAX_FRAME`]).
    pub fn new(msg: &Message) -> Self {
        let mut buf = [0u8; MAX_FRAME];
        let len = encode(msg, &mut buf).unwrap_or(0);
        Self { buf, len }
    }

    /// The wire bytes.
    pub fn as_bytes(&self) -> &[u8] {
        &self.buf[..self.len]
    }
}

/// One outcome of feeding bytes to a [`Decoder`]. Every outcome is a value; the decoder never
/// panics and is ready for the next frame after each.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Event {
    /// A valid frame.
    Frame(Message),
    /// A frame whose CRC did not match (a corrupted frame); dropped.
    CrcError,
    /// More bytes than the buffer holds before a delimiter; skipped to the next delimiter.
    Overflow,
    /// Bytes between delimiters that are not a frame (bad COBS, too short, or a payload that is
    /// not a message): garbage, skipped.
    Garbage,
    /// A frame with a valid CRC that is a `Fault` of a code this side does not know (a newer
    /// device): a fault all the same, never garbage.
    UnknownFault(u8),
}

/// Counters of a [`Decoder`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct DecoderStats {
    /// Valid frames decoded.
    pub frames: u64,
    /// Frames dropped for a CRC mismatch.
    pub crc_errors: u64,
    /// Times the decoder discarded garbage or an overlong run and resynchronised on the next
    /// delimiter.
    pub resyncs: u64,
}

/// A fixed-buffer frame accumulator: feed it bytes in any chunking; it emits one [`Event`] per
/// delimited run. `N` bounds the encoded frame body (default [`MAX_FRAME`]).
#[derive(Debug, Clone)]
pub struct Decoder<const N: usize = MAX_FRAME> {
    buf: [u8; N],
    len: usize,
    overflow: bool,
    stats: DecoderStats,
}

impl<const N: usize> Default for Decoder<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> Decoder<N> {
    /// An empty decoder.
    pub const fn new() -> Self {
        Self { buf: [0; N], len: 0, overflow: false, stats: DecoderStats { frames: 0, crc_errors: 0, resyncs: 0 } }
    }

    /// The counters.
    pub fn stats(&self) -> DecoderStats {
        self.stats
    }

    /// Feed one byte.
    pub fn feed(&mut self, byte: u8) -> Option<Event> {
        if byte != 0 {
            if self.len < N {
                self.buf[self.len] = byte;
                self.len += 1;
            } else {
                self.overflow = true;
            }
            return None;
        }
        let (len, overflow) = (self.len, self.overflow);
        self.len = 0;
        self.overflow = false;
        if overflow {
            self.stats.resyncs += 1;
            return Some(Event::Overflow);
        }
        if len == 0 {
            return None; // two delimiters in a row: the gap between frames
        }
        let ev = Self::decode(&mut self.buf[..len]);
        match ev {
            Event::Frame(_) => self.stats.frames += 1,
            Event::CrcError => self.stats.crc_errors += 1,
            Event::Overflow | Event::Garbage => self.stats.resyncs += 1,
            Event::UnknownFault(_) => self.stats.frames += 1,
        }
        Some(ev)
    }

    fn decode(body: &mut [u8]) -> Event {
        let Ok(n) = cobs::decode_in_place(body) else {
            return Event::Garbage;
        };
        if n < 3 {
            return Event::Garbage;
        }
        let (payload, crc) = body[..n].split_at(n - 2);
        if CRC.checksum(payload).to_le_bytes() != [crc[0], crc[1]] {
            return Event::CrcError;
        }
        match postcard::take_from_bytes::<Message>(payload) {
            Ok((m, [])) => Event::Frame(m),
            // `Fault` is variant 5; its code the next varint.
            _ if payload.len() >= 2 && payload[0] == FAULT_TAG => Event::UnknownFault(payload[1]),
            _ => Event::Garbage,
        }
    }

    /// Feed a slice; calls `on_event` for each outcome, in order.
    pub fn push(&mut self, bytes: &[u8], mut on_event: impl FnMut(Event)) {
        for &b in bytes {
            if let Some(e) = self.feed(b) {
                on_event(e);
            }
        }
    }
}

/// A [`Decoder`] with a receive buffer: bytes come in by [`FrameReader::refill`] (one read of
/// whatever transport the caller has) and leave as events by [`FrameReader::next_event`]. The
/// one frame reader of both ends of the link: the host's `SerialPlant` and the virtual rig.
#[derive(Debug, Clone)]
pub struct FrameReader<const B: usize = 512> {
    dec: Decoder,
    buf: [u8; B],
    pos: usize,
    len: usize,
}

impl<const B: usize> Default for FrameReader<B> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const B: usize> FrameReader<B> {
    /// An empty reader.
    pub const fn new() -> Self {
        Self { dec: Decoder::new(), buf: [0; B], pos: 0, len: 0 }
    }

    /// The next decoded event from the bytes already received, if any.
    pub fn next_event(&mut self) -> Option<Event> {
        while self.pos < self.len {
            let b = self.buf[self.pos];
            self.pos += 1;
            if let Some(e) = self.dec.feed(b) {
                return Some(e);
            }
        }
        None
    }

    /// The next valid frame from the bytes already received (CRC errors and garbage are
    /// counted by the decoder and skipped).
    pub fn next_frame(&mut self) -> Option<Message> {
        while let Some(e) = self.next_event() {
            if let Event::Frame(m) = e {
                return Some(m);
            }
        }
        None
    }

    /// True when every received byte has been decoded.
    pub fn is_drained(&self) -> bool {
        self.pos >= self.len
    }

    /// Receive more bytes with one call of `read` (which fills a buffer and returns how many
    /// bytes it wrote). Only call it when drained; bytes not yet decoded would be lost otherwise,
    /// so a reader that is not drained returns `Ok(0)` without reading.
    pub fn refill<E>(&mut self, read: impl FnOnce(&mut [u8]) -> Result<usize, E>) -> Result<usize, E> {
        if !self.is_drained() {
            return Ok(0);
        }
        let n = read(&mut self.buf)?.min(B);
        self.pos = 0;
        self.len = n;
        Ok(n)
    }

    /// The decoder's counters.
    pub fn stats(&self) -> DecoderStats {
        self.dec.stats()
    }
}
