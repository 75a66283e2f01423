//! The wire protocol: bytes pinned against an independent Python implementation of COBS,
//! CRC-16/CCITT-FALSE and postcard's varints, round trips, and a decoder that survives
//! arbitrary bytes.

use proptest::prelude::*;
use sip_link::plant::Sample;
use sip_link::protocol::{
    CommandFrame, Decoder, Event, Fault, FaultCode, Frame, Hello, Hello2, MAX_FRAME, MAX_PAYLOAD, Message,
    Sensor3Frame, SensorFrame, Telemetry, Telemetry3, status,
};

fn hex(s: &str) -> Vec<u8> {
    (0..s.len()).step_by(2).map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap()).collect()
}

fn decode_all(bytes: &[u8]) -> (Vec<Event>, Decoder) {
    let mut d = Decoder::<MAX_FRAME>::new();
    let mut out = Vec::new();
    d.push(bytes, |e| out.push(e));
    (out, d)
}

#[test]
fn wire_bytes_are_pinned() {
    // Computed by hand-written Python (COBS, CRC-16/CCITT-FALSE, varint, zig-zag): docs/protocol.md.
    let cmd = Message::Command(CommandFrame { seq: 5, volts: 1.5 });
    assert_eq!(Frame::new(&cmd).as_bytes(), hex("000304050105c03f0efa00"));
    let sensor = Message::Sensor(SensorFrame {
        seq: 1234,
        time_us: 24_680_000,
        cart: -4396,
        pendulum: 17,
        status: status::ARMED,
    });
    assert_eq!(Frame::new(&sensor).as_bytes(), hex("000e03d209c0ace20bd74422014f8a00"));
    assert_eq!(Frame::new(&Message::Arm).as_bytes(), hex("000401d1f100"));
    let hello = Message::Hello(Hello {
        version: 1,
        rate_hz: 50,
        cart_m_per_count: 22.7485e-6,
        pendulum_rad_per_count: (2.0 * std::f64::consts::PI / 4096.0) as f32,
    });
    assert_eq!(Frame::new(&hello).as_bytes(), hex("00010d013208d4be37db0fc93a90a600"));
}

#[test]
fn version_2_wire_bytes_are_pinned_and_keep_version_1_frames() {
    // Computed by the same hand-written Python as version 1's (docs/protocol.md).
    let pend = (2.0 * std::f64::consts::PI / 4096.0) as f32;
    let hello2 = |joint| {
        Message::Hello2(Hello2 {
            version: 2,
            rate_hz: 50,
            cart_m_per_count: 22.7485e-6,
            pendulum_rad_per_count: pend,
            joint_rad_per_count: joint,
        })
    };
    assert_eq!(Frame::new(&hello2(0.0)).as_bytes(), hex("000c07023208d4be37db0fc93a01010103e24000"));
    assert_eq!(Frame::new(&hello2(pend)).as_bytes(), hex("001207023208d4be37db0fc93adb0fc93a1ae100"));
    let Message::Hello2(h) = hello2(0.0) else { unreachable!() };
    assert_eq!(h.pendulum(), sip_dynamics::Pendulum::Single);
    let Message::Hello2(h) = hello2(pend) else { unreachable!() };
    assert_eq!(h.pendulum(), sip_dynamics::Pendulum::Double);
    let host = Message::Hello(Hello { version: 2, rate_hz: 50, cart_m_per_count: 0.0, pendulum_rad_per_count: 0.0 });
    assert_eq!(Frame::new(&host).as_bytes(), hex("00010302320101010101010103e03800"));
    let s3 = Message::Sensor3(Sensor3Frame {
        seq: 1234,
        time_us: 24_680_000,
        cart: -4396,
        pendulum: 17,
        joint: -5,
        status: status::ARMED,
    });
    assert_eq!(Frame::new(&s3).as_bytes(), hex("000f08d209c0ace20bd7442209017df800"));
    let t3 = Message::Telemetry3(Telemetry3 {
        seq: 1234,
        time_us: 24_680_000,
        cart: -4396,
        pendulum: 17,
        joint: -5,
        volts: -1.25,
        status: status::ARMED,
    });
    assert_eq!(Frame::new(&t3).as_bytes(), hex("000c09d209c0ace20bd74422090106a0bf012c2100"));
    // A sample's wire form: `Sensor3` with the joint encoder (its version-1 part as `sensor()`
    // reads it), the unchanged version-1 `Sensor` without.
    let sample = Sample {
        seq: 1234,
        device_time_us: 24_680_000,
        cart_counts: -4396,
        pendulum_counts: 17,
        joint_counts: Some(-5),
        status: status::ARMED,
    };
    assert_eq!(sample.to_message(), s3);
    assert_eq!(sample.to_telemetry(-1.25), t3);
    assert_eq!(Sample::from_telemetry(&t3), Some((sample, -1.25)));
    let t1 = Sample { joint_counts: None, ..sample }.to_telemetry(-1.25);
    assert!(matches!(t1, Message::Telemetry(t) if t.volts == -1.25 && t.cart == -4396));
    assert_eq!(Sample::from_telemetry(&s3), None);
    assert_eq!(
        Sample::from(match s3 {
            Message::Sensor3(f) => f,
            _ => unreachable!(),
        }),
        sample
    );
    let v1 = Sample { joint_counts: None, ..sample }.to_message();
    assert_eq!(Frame::new(&v1).as_bytes(), hex("000e03d209c0ace20bd74422014f8a00"));
    assert_eq!(s3.sensor(), v1.sensor());
    assert_eq!(Message::Arm.sensor(), None);
    let mut m = s3;
    *m.status_mut().unwrap() |= status::LATCHED;
    assert_eq!(m.sensor().unwrap().status, status::ARMED | status::LATCHED);
    assert!(Message::Stop.status_mut().is_none());
}

#[test]
fn a_version_1_decoder_reads_version_2_frames_as_garbage() {
    // What a version-1 peer makes of the new variants: a decoder that knows messages 0-6 only
    // (postcard's enum index past its last variant) skips them, never misreads them.
    #[derive(serde::Deserialize, Debug)]
    #[allow(dead_code)]
    enum V1 {
        Hello(Hello),
        Arm,
        Stop,
        Sensor(SensorFrame),
        Command(CommandFrame),
        Fault(Fault),
        Telemetry(Telemetry),
    }
    let s3 = Sensor3Frame { seq: 1, time_us: 20_000, cart: 3, pendulum: -2, joint: 7, status: 1 };
    let h2 = Hello2 {
        version: 2,
        rate_hz: 50,
        cart_m_per_count: 1e-5,
        pendulum_rad_per_count: 1e-3,
        joint_rad_per_count: 1e-3,
    };
    let t3 = Telemetry3 { seq: 1, time_us: 20_000, cart: 3, pendulum: -2, joint: 7, volts: 0.5, status: 1 };
    for m in [Message::Sensor3(s3), Message::Hello2(h2), Message::Telemetry3(t3)] {
        let payload = postcard::to_allocvec(&m).unwrap();
        assert!(postcard::from_bytes::<V1>(&payload).is_err(), "{m:?}");
    }
    // And every version-1 frame means the same to it.
    let payload =
        postcard::to_allocvec(&Message::Sensor(SensorFrame { seq: 1, time_us: 2, cart: 3, pendulum: 4, status: 1 }))
            .unwrap();
    assert!(matches!(postcard::from_bytes::<V1>(&payload), Ok(V1::Sensor(SensorFrame { seq: 1, cart: 3, .. }))));
}

#[test]
fn every_message_round_trips_within_the_size_bound() {
    let extremes = [
        Message::Hello(Hello {
            version: u16::MAX,
            rate_hz: u32::MAX,
            cart_m_per_count: f32::MAX,
            pendulum_rad_per_count: -0.0,
        }),
        Message::Arm,
        Message::Stop,
        Message::Sensor(SensorFrame {
            seq: u32::MAX,
            time_us: u32::MAX,
            cart: i32::MIN,
            pendulum: i32::MAX,
            status: 0xff,
        }),
        Message::Command(CommandFrame { seq: u32::MAX, volts: -10.0 }),
        Message::Fault(Fault { code: FaultCode::Internal, seq: u32::MAX }),
        Message::Fault(Fault { code: FaultCode::SoftLimit, seq: u32::MAX }),
        Message::Telemetry(Telemetry {
            seq: u32::MAX,
            time_us: u32::MAX,
            cart: i32::MIN,
            pendulum: i32::MIN,
            volts: f32::MIN,
            status: 0xff,
        }),
        Message::Hello2(Hello2 {
            version: u16::MAX,
            rate_hz: u32::MAX,
            cart_m_per_count: f32::MAX,
            pendulum_rad_per_count: f32::MIN,
            joint_rad_per_count: -0.0,
        }),
        Message::Sensor3(Sensor3Frame {
            seq: u32::MAX,
            time_us: u32::MAX,
            cart: i32::MIN,
            pendulum: i32::MIN,
            joint: i32::MIN,
            status: 0xff,
        }),
        Message::Telemetry3(Telemetry3 {
            seq: u32::MAX,
            time_us: u32::MAX,
            cart: i32::MIN,
            pendulum: i32::MIN,
            joint: i32::MIN,
            volts: f32::MIN,
            status: 0xff,
        }),
    ];
    // The bound is the largest message's: a `Telemetry3` at its longest fills it exactly.
    assert_eq!(postcard::to_allocvec(extremes.last().unwrap()).unwrap().len(), MAX_PAYLOAD);
    for m in extremes {
        let f = Frame::new(&m);
        assert!(f.as_bytes().len() <= MAX_FRAME && f.as_bytes().len() > 4, "{m:?}");
        let payload = postcard::to_allocvec(&m).unwrap();
        assert!(payload.len() <= MAX_PAYLOAD, "{m:?}: {} bytes", payload.len());
        assert_eq!(f.as_bytes().iter().filter(|b| **b == 0).count(), 2, "only the delimiters are zero");
        let (ev, d) = decode_all(f.as_bytes());
        assert_eq!(ev, vec![Event::Frame(m)]);
        assert_eq!(d.stats().frames, 1);
    }
}

#[test]
fn corrupted_truncated_and_garbage_input_resynchronises() {
    let a = Frame::new(&Message::Command(CommandFrame { seq: 1, volts: 2.0 }));
    let b = Frame::new(&Message::Command(CommandFrame { seq: 2, volts: -3.0 }));
    // A flipped bit: CRC error, then the next frame decodes.
    let mut bad = a.as_bytes().to_vec();
    bad[7] ^= 0x10; // 00 03 04 01 01 01 04 [40] crc crc 00: a data byte, not a COBS code byte
    let (ev, d) = decode_all(&[bad.as_slice(), b.as_bytes()].concat());
    assert_eq!(ev, vec![Event::CrcError, Event::Frame(Message::Command(CommandFrame { seq: 2, volts: -3.0 }))]);
    assert_eq!((d.stats().crc_errors, d.stats().frames), (1, 1));
    // A truncated frame (its end lost) merges with the next frame's start: dropped, then the
    // decoder is back in step at the following delimiter.
    let trunc = &a.as_bytes()[..a.as_bytes().len() - 3];
    let (ev, _) = decode_all(&[trunc, b.as_bytes(), b.as_bytes()].concat());
    assert_eq!(ev.iter().filter(|e| matches!(e, Event::Frame(_))).count(), 2, "{ev:?}");
    // Leading garbage without delimiters, then a frame.
    let (ev, d) = decode_all(&[&[1u8, 2, 3, 0xff, 7][..], b.as_bytes()].concat());
    assert_eq!(ev.last(), Some(&Event::Frame(Message::Command(CommandFrame { seq: 2, volts: -3.0 }))));
    assert_eq!(d.stats().resyncs, 1);
    // An overlong run overflows the buffer, is skipped, and the next frame decodes.
    let long = vec![0x55u8; 500];
    let (ev, d) = decode_all(&[&long[..], b.as_bytes()].concat());
    assert_eq!(ev, vec![Event::Overflow, Event::Frame(Message::Command(CommandFrame { seq: 2, volts: -3.0 }))]);
    assert_eq!(d.stats().resyncs, 1);
    // A valid COBS body with a valid CRC that is not a message (unknown variant 9).
    let mut d = Decoder::<MAX_FRAME>::new();
    let mut evs = Vec::new();
    d.push(&hex("000309e0d400"), |e| evs.push(e));
    assert!(matches!(evs[..], [Event::Garbage] | [Event::CrcError]), "{evs:?}");
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    /// Arbitrary bytes never panic the decoder; every outcome is counted.
    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..2000), chunk in 1usize..64) {
        let mut d = Decoder::<MAX_FRAME>::new();
        let mut n = 0u64;
        for c in bytes.chunks(chunk) {
            d.push(c, |_| n += 1);
        }
        let s = d.stats();
        prop_assert_eq!(s.frames + s.crc_errors + s.resyncs, n);
    }

    /// Frames survive any garbage between them: after garbage and a delimiter, every frame that
    /// follows is decoded.
    #[test]
    fn frames_are_recovered_after_garbage(
        garbage in proptest::collection::vec(any::<u8>(), 0..300),
        seqs in proptest::collection::vec(any::<u32>(), 1..20),
        volts in -10.0f32..10.0,
    ) {
        let mut wire = garbage.clone();
        for s in &seqs {
            wire.extend_from_slice(Frame::new(&Message::Command(CommandFrame { seq: *s, volts })).as_bytes());
        }
        let (ev, _) = decode_all(&wire);
        let got: Vec<u32> = ev.iter().filter_map(|e| match e {
            Event::Frame(Message::Command(c)) => Some(c.seq),
            _ => None,
        }).collect();
        // The garbage can at most swallow (corrupt) the first frame it runs into.
        prop_assert!(got.len() >= seqs.len() - 1);
        prop_assert_eq!(&got[got.len() - (seqs.len() - 1)..], &seqs[1..]);
    }
}
