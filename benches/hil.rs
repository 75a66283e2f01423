//! Wire protocol throughput (issue 6): encoding sensor frames and decoding a byte stream of
//! them, in frames per second.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use sip_hil::protocol::{Decoder, Event, Frame, Message, SensorFrame};
use std::hint::black_box;

fn protocol(c: &mut Criterion) {
    let frames: Vec<Message> = (0..1000u32)
        .map(|k| {
            Message::Sensor(SensorFrame {
                seq: k,
                time_us: k * 20_000,
                cart: (k as i32 * 37) % 9000 - 4500,
                pendulum: (k as i32 * 13) % 200 - 100,
                status: 1,
            })
        })
        .collect();
    let wire: Vec<u8> = frames.iter().flat_map(|m| Frame::new(m).as_bytes().to_vec()).collect();
    let mut g = c.benchmark_group("protocol");
    g.throughput(Throughput::Elements(1000));
    g.bench_function("encode_1000_sensor_frames", |b| {
        b.iter(|| {
            let mut n = 0;
            for m in &frames {
                n += Frame::new(black_box(m)).as_bytes().len();
            }
            n
        })
    });
    g.bench_function("decode_1000_sensor_frames", |b| {
        b.iter(|| {
            let mut d = Decoder::<{ sip_hil::protocol::MAX_FRAME }>::new();
            let mut n = 0u32;
            d.push(black_box(&wire), |e| n += u32::from(matches!(e, Event::Frame(_))));
            assert_eq!(n, 1000);
            n
        })
    });
    g.finish();
}

criterion_group!(benches, protocol);
criterion_main!(benches);
