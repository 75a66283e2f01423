//! Property tests over arbitrary byte streams into the host end of the link (the serial plant's
//! sample reader): nothing may panic and every counter stays consistent. The device end's are
//! in `sip-firmware`'s tests.
//!
//! The quick versions run in the test command. The long fuzz runs are `#[ignore]`d and take
//! their case count from `SIP_FUZZ_CASES` (default one million):
//!
//! ```text
//! SIP_FUZZ_CASES=10000000 cargo test --release -p sip-hil --test fuzz -- --ignored
//! ```

use proptest::prelude::*;
use sip_hil::plant::{Clock, Plant};
use sip_hil::protocol::{CommandFrame, Frame, Hello, Hello2, Message, PROTOCOL_VERSION, Sensor3Frame, SensorFrame};
use sip_hil::{SerialConfig, SerialPlant};
use std::cell::Cell;

fn long_cases() -> u32 {
    std::env::var("SIP_FUZZ_CASES").ok().and_then(|s| s.parse().ok()).unwrap_or(1_000_000)
}

/// Bytes: arbitrary, with valid frames mixed in so that the deeper paths are reached.
fn stream() -> impl Strategy<Value = Vec<u8>> {
    let frame = prop_oneof![
        (any::<u32>(), any::<f32>()).prop_map(|(seq, volts)| Message::Command(CommandFrame { seq, volts })),
        Just(Message::Arm),
        Just(Message::Stop),
        (any::<u32>(), any::<u32>(), any::<i32>(), any::<i32>(), any::<u8>()).prop_map(|(seq, t, c, p, s)| {
            Message::Sensor(SensorFrame { seq, time_us: t, cart: c, pendulum: p, status: s })
        }),
        (any::<u32>(), any::<u32>(), any::<i32>(), any::<i32>(), any::<i32>(), any::<u8>()).prop_map(
            |(seq, t, c, p, j, s)| Message::Sensor3(Sensor3Frame {
                seq,
                time_us: t,
                cart: c,
                pendulum: p,
                joint: j,
                status: s
            })
        ),
    ]
    .prop_map(|m| Frame::new(&m).as_bytes().to_vec());
    let piece = prop_oneof![proptest::collection::vec(any::<u8>(), 0..40), frame];
    proptest::collection::vec(piece, 0..60).prop_map(|v| v.concat())
}

struct Bytes {
    data: Vec<u8>,
    pos: usize,
    chunk: usize,
}

#[derive(Debug)]
struct E;
impl core::fmt::Display for E {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("timed out")
    }
}
impl core::error::Error for E {}
impl embedded_io::Error for E {
    fn kind(&self) -> embedded_io::ErrorKind {
        embedded_io::ErrorKind::TimedOut
    }
}
impl embedded_io::ErrorType for Bytes {
    type Error = E;
}
impl embedded_io::Read for Bytes {
    fn read(&mut self, buf: &mut [u8]) -> Result<usize, E> {
        if self.pos >= self.data.len() {
            return Err(E);
        }
        let n = self.chunk.min(buf.len()).min(self.data.len() - self.pos);
        buf[..n].copy_from_slice(&self.data[self.pos..self.pos + n]);
        self.pos += n;
        Ok(n)
    }
}
impl embedded_io::Write for Bytes {
    fn write(&mut self, buf: &[u8]) -> Result<usize, E> {
        Ok(buf.len())
    }
    fn flush(&mut self) -> Result<(), E> {
        Ok(())
    }
}

struct Ticks(Cell<u64>);
impl Clock for Ticks {
    fn now_us(&self) -> u64 {
        let t = self.0.get() + 1000;
        self.0.set(t);
        t
    }
}

/// The host end: the serial plant reading samples from a device's arbitrary bytes, after the
/// hello of a version-1 device (`device` 0), a version-2 single pendulum (1) or a double (2).
fn host_end(bytes: &[u8], chunk: usize, device: u8) -> Result<(), TestCaseError> {
    let v1 = Hello { version: 1, rate_hz: 50, cart_m_per_count: 2e-5, pendulum_rad_per_count: 1e-3 };
    let v2 = |joint| Hello2 { version: PROTOCOL_VERSION, joint_rad_per_count: joint, ..Hello2::from(v1) };
    let hello = Frame::new(&match device {
        0 => Message::Hello(v1),
        1 => Message::Hello2(v2(0.0)),
        _ => Message::Hello2(v2(1e-3)),
    });
    let mut data = hello.as_bytes().to_vec();
    data.extend_from_slice(bytes);
    let mut p = SerialPlant::new(Bytes { data, pos: 0, chunk }, Ticks(Cell::new(0)), SerialConfig::default());
    p.connect(0).map_err(|e| TestCaseError::fail(format!("{e:?}")))?;
    // Until the bytes run out (then a timeout) or the device faults or stops: never a panic.
    for _ in 0..10_000 {
        if p.read_sample().is_err() {
            break;
        }
    }
    let l = p.link_stats();
    let d = p.decoder_stats();
    prop_assert_eq!((l.crc_errors, l.resyncs), (d.crc_errors, d.resyncs));
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

    #[test]
    fn the_host_end_takes_any_bytes(bytes in stream(), chunk in 1usize..100, device in 0u8..3) {
        host_end(&bytes, chunk, device)?;
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: long_cases(), ..ProptestConfig::default() })]

    #[test]
    #[ignore = "long fuzz run: SIP_FUZZ_CASES=N cargo test --release -p sip-hil --test fuzz -- --ignored"]
    fn fuzz_the_host_end(bytes in stream(), chunk in 1usize..100, device in 0u8..3) {
        host_end(&bytes, chunk, device)?;
    }
}
