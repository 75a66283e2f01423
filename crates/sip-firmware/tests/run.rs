//! The board's main loop ([`Firmware`]) on fake peripherals, a fake serial port and a virtual
//! clock: the session, absolute deadlines, stalls; the peripheral sequences (encoder wrap, the
//! PWM mapping, break-before-make); and property tests over arbitrary bytes into the firmware
//! end (nothing panics, the motor stays within +-10 V, the decoder's counters add up).
//!
//! The long fuzz run is `#[ignore]`d and takes its case count from `SIP_FUZZ_CASES`:
//!
//! ```text
//! SIP_FUZZ_CASES=10000000 cargo test --release -p sip-firmware --test run -- --ignored
//! ```

use embedded_hal::digital::{ErrorType as PinErrorType, OutputPin};
use embedded_hal::pwm::{ErrorType as PwmErrorType, SetDutyCycle};
use proptest::prelude::*;
use sip_firmware::core::{Core, CoreConfig};
use sip_firmware::hal::{Board, Counter, Motor, MotorFault, PwmConfig};
use sip_firmware::{Firmware, Monotonic};
use sip_hil::protocol::{
    CommandFrame, Event, Frame, FrameReader, Hello, Hello2, Message, PROTOCOL_VERSION, Sensor3Frame, SensorFrame,
    Telemetry3, status,
};
use std::cell::{Cell, RefCell};
use std::collections::VecDeque;
use std::convert::Infallible;
use std::rc::Rc;

#[derive(Clone, Default)]
struct Wire {
    to_device: Rc<RefCell<VecDeque<u8>>>,
    from_device: Rc<RefCell<Vec<u8>>>,
    chunk: usize,
}

impl embedded_io::ErrorType for Wire {
    type Error = Infallible;
}
impl embedded_io::Read for Wire {
    fn read(&mut self, buf: &mut [u8]) -> Result<usize, Infallible> {
        let mut q = self.to_device.borrow_mut();
        let n = buf.len().min(q.len()).min(self.chunk.max(1));
        for b in buf.iter_mut().take(n) {
            *b = q.pop_front().unwrap_or(0);
        }
        Ok(n)
    }
}
impl embedded_io::ReadReady for Wire {
    fn read_ready(&mut self) -> Result<bool, Infallible> {
        Ok(!self.to_device.borrow().is_empty())
    }
}
impl embedded_io::Write for Wire {
    fn write(&mut self, buf: &[u8]) -> Result<usize, Infallible> {
        self.from_device.borrow_mut().extend_from_slice(buf);
        Ok(buf.len())
    }
    fn flush(&mut self) -> Result<(), Infallible> {
        Ok(())
    }
}

impl Wire {
    fn host_sends(&self, m: &Message) {
        self.to_device.borrow_mut().extend(Frame::new(m).as_bytes());
    }
    fn device_sent(&self) -> Vec<Message> {
        let bytes = std::mem::take(&mut *self.from_device.borrow_mut());
        let mut rx = FrameReader::<4096>::new();
        let mut pos = 0;
        let mut out = vec![];
        while pos < bytes.len() {
            rx.refill(|buf| -> Result<usize, ()> {
                let n = buf.len().min(bytes.len() - pos);
                buf[..n].copy_from_slice(&bytes[pos..pos + n]);
                pos += n;
                Ok(n)
            })
            .unwrap();
            while let Some(m) = rx.next_frame() {
                out.push(m);
            }
        }
        assert_eq!(rx.stats().crc_errors + rx.stats().resyncs, 0, "the device sends clean frames");
        out
    }
}

#[derive(Clone)]
struct Clock(Rc<Cell<u64>>);
impl Monotonic for Clock {
    fn now_us(&mut self) -> u64 {
        self.0.get()
    }
}

/// A board whose encoders read fixed counts and whose motor records what it was driven at.
#[derive(Default)]
struct FakeBoard {
    cart: i32,
    pendulum: i32,
    joint: Option<i32>,
    switch: bool,
    driven: Vec<f32>,
}
impl Board for FakeBoard {
    fn positions(&mut self) -> (i32, i32, bool) {
        (self.cart, self.pendulum, false)
    }
    fn joint(&mut self) -> Option<(i32, bool)> {
        self.joint.map(|j| (j, false))
    }
    fn limit_switch(&mut self) -> bool {
        self.switch
    }
    fn drive(&mut self, volts: f32) -> Result<(), MotorFault> {
        self.driven.push(volts);
        Ok(())
    }
}

type LinkFirmware = Firmware<FakeBoard, Wire, Clock, sip_firmware::core::HostControls>;

fn firmware() -> (LinkFirmware, Wire, Rc<Cell<u64>>) {
    let wire = Wire { chunk: 7, ..Default::default() };
    let t = Rc::new(Cell::new(1_000_000));
    let core = Core::link(CoreConfig::default()).unwrap();
    (Firmware::new(core, FakeBoard::default(), wire.clone(), Clock(t.clone())), wire, t)
}

fn host_hello() -> Message {
    Message::Hello(Hello { version: PROTOCOL_VERSION, rate_hz: 50, cart_m_per_count: 0.0, pendulum_rad_per_count: 0.0 })
}

fn sensors(ms: &[Message]) -> Vec<SensorFrame> {
    ms.iter().filter_map(|m| if let Message::Sensor(s) = m { Some(*s) } else { None }).collect()
}

#[test]
fn a_session_runs_on_absolute_deadlines_and_commands_drive_the_motor() {
    let (mut fw, wire, t) = firmware();
    assert!(!fw.poll(), "nothing before arming");
    wire.host_sends(&host_hello());
    fw.poll();
    let sent = wire.device_sent();
    assert!(matches!(sent[..], [Message::Hello2(h)] if h.rate_hz == 50 && h.version == PROTOCOL_VERSION), "{sent:?}");
    wire.host_sends(&Message::Arm);
    assert!(fw.poll(), "sample 0 at arming");
    fw.board.cart = -4396;
    fw.board.pendulum = 17;
    // Answer each sample in time; poll every 3 ms (the deadlines are every 20 ms).
    let mut next = 0;
    for _ in 0..340 {
        for s in sensors(&wire.device_sent()) {
            assert_eq!(s.seq, next, "in order, none skipped");
            assert_eq!(s.time_us, next * 20_000);
            assert_eq!(s.cart, if next == 0 { 0 } else { -4396 });
            next += 1;
            wire.host_sends(&Message::Command(CommandFrame { seq: s.seq, volts: 1.5 }));
        }
        t.set(t.get() + 3000);
        fw.poll();
    }
    // 1.02 s of polling: samples 0..=51 at 20 ms each.
    assert_eq!(next + sensors(&wire.device_sent()).len() as u32, 52);
    assert_eq!(fw.core.counters().watchdog_trips, 0);
    assert_eq!(fw.core.volts(), 1.5);
    assert_eq!(fw.board.driven.last(), Some(&1.5));
    // Stop: 0 V, no more samples.
    wire.host_sends(&Message::Stop);
    t.set(t.get() + 100_000);
    fw.poll();
    assert!(sensors(&wire.device_sent()).is_empty());
    assert_eq!(fw.board.driven.last(), Some(&0.0));
}

#[test]
fn a_silent_host_trips_the_watchdog_and_a_stall_is_an_overrun() {
    let (mut fw, wire, t) = firmware();
    wire.host_sends(&host_hello());
    wire.host_sends(&Message::Arm);
    fw.poll();
    wire.host_sends(&Message::Command(CommandFrame { seq: 0, volts: 4.0 }));
    let mut faults = vec![];
    for _ in 0..10 {
        t.set(t.get() + 20_000);
        fw.poll();
        for m in wire.device_sent() {
            if let Message::Fault(f) = m {
                faults.push(f);
            }
        }
    }
    assert_eq!(faults.len(), 1, "{faults:?}");
    assert_eq!(fw.core.volts(), 0.0);
    assert_eq!(fw.board.driven.last(), Some(&0.0), "the motor, not just the core, is at 0 V");
    // The board stalls for 0.5 s: 24 samples never taken, the next flagged.
    let before = fw.core.seq();
    t.set(t.get() + 500_000);
    fw.poll();
    let s = sensors(&wire.device_sent());
    assert_eq!(s.len(), 1);
    assert_eq!(s[0].seq, before + 25);
    assert_ne!(s[0].status & status::DEVICE_OVERRUN, 0);
    assert_eq!(fw.core.counters().overruns, 1);
}

#[derive(Debug, PartialEq, Clone, Copy)]
enum Op {
    Duty(u16),
    High,
    Low,
}

struct Log(Rc<RefCell<Vec<Op>>>);
impl PwmErrorType for Log {
    type Error = Infallible;
}
impl SetDutyCycle for Log {
    fn max_duty_cycle(&self) -> u16 {
        1000
    }
    fn set_duty_cycle(&mut self, d: u16) -> Result<(), Infallible> {
        self.0.borrow_mut().push(Op::Duty(d));
        Ok(())
    }
}
impl PinErrorType for Log {
    type Error = Infallible;
}
impl OutputPin for Log {
    fn set_low(&mut self) -> Result<(), Infallible> {
        self.0.borrow_mut().push(Op::Low);
        Ok(())
    }
    fn set_high(&mut self) -> Result<(), Infallible> {
        self.0.borrow_mut().push(Op::High);
        Ok(())
    }
}

#[test]
fn the_motor_maps_volts_to_duty_and_breaks_before_it_reverses() {
    let log = Rc::new(RefCell::new(vec![]));
    let cfg = PwmConfig { supply_volts: 12.0, pwm_hz: 20_000, deadtime_ns: 500, positive_high: true };
    let mut m = Motor::new(Log(log.clone()), Log(log.clone()), cfg);
    m.set(6.0).unwrap();
    m.set(3.0).unwrap();
    m.set(-12.0).unwrap();
    m.set(f32::NAN).unwrap();
    m.set(1e9).unwrap();
    // 6 V of 12: 50 % plus the 1 % dead time; the direction set while the duty is 0.
    assert_eq!(
        *log.borrow(),
        vec![
            Op::Duty(0),
            Op::Duty(0),
            Op::High,
            Op::Duty(510),
            Op::Duty(260),
            Op::Duty(0),
            Op::Low,
            Op::Duty(1000),
            Op::Duty(0),
            Op::Duty(0),
            Op::High,
            Op::Duty(1000),
        ]
    );
    // Flipped polarity: a positive voltage drives the pin low.
    let flipped = PwmConfig { positive_high: false, ..cfg };
    assert!(!flipped.duty(2.0, 1000).1);
    // The simulated bridge inverts the mapping to within one duty step.
    for v in [-10.0f32, -3.3, -0.01, 0.0, 0.5, 7.25, 10.0] {
        let (d, high) = cfg.duty(v, 4200);
        assert!((cfg.volts(d, 4200, high) - v).abs() <= 12.0 / 4200.0, "{v}");
    }
    assert!(PwmConfig { supply_volts: 5.0, ..cfg }.validate().is_err());
    assert!(PwmConfig { deadtime_ns: 20_000, ..cfg }.validate().is_err());
}

#[test]
fn a_16_bit_counter_that_wraps_keeps_counting() {
    let mut c = Counter::new(16, 65_530);
    assert_eq!(c.update(65_535), 5);
    assert_eq!(c.update(4), 10, "wrapped forward");
    assert_eq!(c.update(65_526), -4, "wrapped back past the start");
    let mut big = Counter::new(32, 0);
    for _ in 0..4 {
        big.update(0x4000_0000);
        big.update(0x8000_0000 - 1);
        big.update(0xC000_0000);
        big.update(0);
    }
    assert_eq!(big.position(), i32::MAX, "saturates on the wire");
    assert!(big.overflowed());
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn the_counter_equals_the_sum_of_its_moves(start in any::<u32>(), moves in proptest::collection::vec(-32_767i64..32_767, 0..200)) {
        let mut c = Counter::new(16, start);
        let mut raw = start as i64;
        let mut sum = 0i64;
        for d in moves {
            raw += d;
            sum += d;
            prop_assert_eq!(c.update(raw.rem_euclid(1 << 16) as u32) as i64, sum);
        }
    }
}

/// Bytes: arbitrary, with valid frames mixed in so that the deeper paths are reached.
fn stream() -> impl Strategy<Value = Vec<u8>> {
    let frame = prop_oneof![
        (any::<u32>(), any::<f32>()).prop_map(|(seq, volts)| Message::Command(CommandFrame { seq, volts })),
        (0u32..64, -20f32..20.0).prop_map(|(seq, volts)| Message::Command(CommandFrame { seq, volts })),
        Just(Message::Arm),
        Just(Message::Stop),
        Just(host_hello()),
        Just(Message::Hello(Hello { version: 1, rate_hz: 50, cart_m_per_count: 0.0, pendulum_rad_per_count: 0.0 })),
        (any::<u32>(), any::<u32>(), any::<i32>(), any::<i32>(), any::<u8>()).prop_map(|(seq, t, c, p, s)| {
            Message::Sensor(SensorFrame { seq, time_us: t, cart: c, pendulum: p, status: s })
        }),
        // Version 2's device-to-host frames, sent the wrong way.
        (any::<u32>(), any::<i32>(), any::<u8>()).prop_map(|(seq, j, s)| {
            Message::Sensor3(Sensor3Frame { seq, time_us: seq, cart: j, pendulum: -j, joint: j, status: s })
        }),
        (any::<u32>(), any::<f32>()).prop_map(|(seq, volts)| {
            Message::Telemetry3(Telemetry3 { seq, time_us: 0, cart: 1, pendulum: 2, joint: 3, volts, status: 1 })
        }),
        any::<f32>().prop_map(|j| Message::Hello2(Hello2 {
            version: 2,
            rate_hz: 50,
            cart_m_per_count: 1e-5,
            pendulum_rad_per_count: 1e-3,
            joint_rad_per_count: j
        })),
    ]
    .prop_map(|m| Frame::new(&m).as_bytes().to_vec());
    let piece = prop_oneof![proptest::collection::vec(any::<u8>(), 0..40), frame];
    proptest::collection::vec(piece, 0..60).prop_map(|v| v.concat())
}

/// The firmware end: arbitrary bytes from the host, arbitrary encoder counts, polled at
/// arbitrary times, on the single pendulum's board or (`joint` counts given) the double's.
/// Nothing panics; the motor stays a finite voltage within +-10 V; every frame the device sends
/// decodes cleanly; the decoder's counters add up.
fn firmware_end(
    bytes: &[u8],
    chunk: usize,
    step_us: u64,
    counts: (i32, i32),
    joint: Option<i32>,
) -> Result<(), TestCaseError> {
    let wire = Wire { chunk, ..Default::default() };
    let t = Rc::new(Cell::new(0));
    let pendulum = if joint.is_some() { sip_dynamics::Pendulum::Double } else { sip_dynamics::Pendulum::Single };
    let core = Core::link(CoreConfig { pendulum, ..CoreConfig::default() }).unwrap();
    let board = FakeBoard { cart: counts.0, pendulum: counts.1, joint, ..Default::default() };
    let mut fw = Firmware::new(core, board, wire.clone(), Clock(t.clone()));
    wire.to_device.borrow_mut().extend(bytes);
    let mut rounds = 0;
    while !wire.to_device.borrow().is_empty() || rounds < 10 {
        t.set(t.get() + step_us);
        fw.poll();
        rounds += 1;
        prop_assert!(rounds < 100_000);
    }
    for v in &fw.board.driven {
        prop_assert!(v.is_finite() && v.abs() <= 10.0, "{}", v);
    }
    let sent = wire.device_sent();
    prop_assert_eq!(fw.link_counters().frames_sent, sent.len() as u64);
    // What the firmware decoded, decoded again independently: the same counts.
    let mut rx = FrameReader::<{ 1 << 16 }>::new();
    let mut events = (0u64, 0u64);
    rx.refill(|buf| -> Result<usize, ()> {
        let n = buf.len().min(bytes.len());
        buf[..n].copy_from_slice(&bytes[..n]);
        Ok(n)
    })
    .unwrap();
    while let Some(e) = rx.next_event() {
        match e {
            Event::Frame(_) => events.0 += 1,
            _ => events.1 += 1,
        }
    }
    let d = fw.decoder_stats();
    prop_assert_eq!((d.frames, d.crc_errors + d.resyncs), events);
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 384, ..ProptestConfig::default() })]

    #[test]
    fn the_firmware_end_takes_any_bytes(bytes in stream(), chunk in 1usize..100, step in 1u64..50_000, counts in any::<(i32, i32)>(), joint in proptest::option::of(any::<i32>())) {
        firmware_end(&bytes, chunk, step, counts, joint)?;
    }
}

fn long_cases() -> u32 {
    std::env::var("SIP_FUZZ_CASES").ok().and_then(|s| s.parse().ok()).unwrap_or(1_000_000)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: long_cases(), ..ProptestConfig::default() })]

    #[test]
    #[ignore = "long fuzz run: SIP_FUZZ_CASES=N cargo test --release -p sip-firmware --test run -- --ignored"]
    fn fuzz_the_firmware_end(bytes in stream(), chunk in 1usize..100, step in 1u64..50_000, counts in any::<(i32, i32)>(), joint in proptest::option::of(any::<i32>())) {
        firmware_end(&bytes, chunk, step, counts, joint)?;
    }
}
