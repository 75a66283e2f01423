//! The loop with the simulated plant (the firmware on the simulated board) in virtual time, the safety layer, the estimator, and the
//! serial plant against a scripted device on byte buffers.

use sip_control::{Lqr, LqrDesign, LqrWeights};
use sip_dynamics::Pendulum;
use sip_dynamics::{Params, SamplePeriod, State};
use sip_firmware::sim::{DeviceConfig, SimPlant};
use sip_hil::control_loop::{LoopConfig, Outcome, run};
use sip_hil::estimate::{Estimator, EstimatorConfig};
use sip_hil::plant::{Clock, ErrorKind, Plant, Sample};
use sip_hil::protocol::{
    CommandFrame, Fault, FaultCode, Frame, Hello, Hello2, Message, PROTOCOL_VERSION, Sensor3Frame, SensorFrame,
};
use sip_hil::{Safety, SafetyConfig, SerialConfig, SerialPlant, StopReason};
use std::cell::Cell;

struct VirtualClock(Cell<u64>);
impl Clock for VirtualClock {
    fn now_us(&self) -> u64 {
        let t = self.0.get() + 10;
        self.0.set(t);
        t
    }
}

fn lqr() -> Lqr {
    Lqr::new(&Params::default(), &LqrWeights::QUANSER, LqrDesign::Discrete { dt: SamplePeriod::PAPER }).unwrap()
}

fn sim(initial: State) -> SimPlant {
    SimPlant::new(DeviceConfig { initial, ..DeviceConfig::default() }).unwrap()
}

#[test]
fn lqr_balances_the_simulated_plant_through_the_loop() {
    let mut plant = sim(State::new(0.0, 0.03, 0.0, 0.0));
    let mut rows = 0;
    let r = run(&mut plant, &mut lqr(), &LoopConfig::default(), &VirtualClock(Cell::new(0)), || false, |_| rows += 1);
    assert_eq!(r.outcome, Outcome::Completed, "{r:?}");
    assert_eq!((r.steps, rows), (500, 500));
    assert!(r.max_abs_alpha_deg < 2.0 && r.max_abs_x_m < 0.05, "{r:?}");
    assert_eq!((r.deadline_misses, r.stale_frames, r.dropped_frames, r.non_finite_commands), (0, 0, 0, 0));
    // The loop left the plant stopped; the true state is near upright.
    assert!(plant.device().state().alpha.abs() < 0.01);
    assert_eq!(plant.device().watchdog_trips(), 0);
}

/// A plant whose link had `waiting` samples queued before the run: its first read passes over
/// them for the newest, as `SerialPlant` does, and counts them skipped.
struct Waiting {
    inner: SimPlant,
    waiting: u64,
    skipped: u64,
}

impl sip_hil::plant::ErrorType for Waiting {
    type Error = <SimPlant as sip_hil::plant::ErrorType>::Error;
}

impl Plant for Waiting {
    fn read_sample(&mut self) -> Result<Sample, Self::Error> {
        while self.waiting > 0 {
            self.inner.read_sample()?;
            self.waiting -= 1;
            self.skipped += 1;
        }
        self.inner.read_sample()
    }
    fn write_command(&mut self, seq: u32, volts: f32) -> Result<(), Self::Error> {
        self.inner.write_command(seq, volts)
    }
    fn safe_stop(&mut self) -> Result<(), Self::Error> {
        self.inner.safe_stop()
    }
    fn link_stats(&self) -> sip_hil::plant::LinkStats {
        sip_hil::plant::LinkStats { skipped_samples: self.skipped, ..self.inner.link_stats() }
    }
}

#[test]
fn samples_waiting_before_the_run_are_not_its_stale_samples() {
    // Three samples queued before the first read (a host that started late): the run's 500
    // samples start at the fourth, and each of them is accounted for once.
    let mut plant = Waiting { inner: sim(State::new(0.0, 0.03, 0.0, 0.0)), waiting: 3, skipped: 0 };
    let r = run(&mut plant, &mut lqr(), &LoopConfig::default(), &VirtualClock(Cell::new(0)), || false, |_| {});
    assert_eq!(r.outcome, Outcome::Completed, "{r:?}");
    assert_eq!((r.steps, r.stale_frames, r.dropped_frames), (500, 0, 0), "{r:?}");
    assert_eq!(plant.link_stats().skipped_samples, 3);
}

#[test]
fn limits_latch_a_safe_stop() {
    // No control: the pendulum falls past 20 deg.
    let r = run(
        &mut sim(State::new(0.0, 0.05, 0.0, 0.0)),
        &mut |_: &[f64; 4]| 0.0,
        &LoopConfig::default(),
        &VirtualClock(Cell::new(0)),
        || false,
        |_| {},
    );
    assert_eq!((r.outcome, r.reason), (Outcome::Stopped, Some(StopReason::PendulumLimit)));
    assert!(r.steps < 100 && r.max_abs_alpha_deg > 20.0);
    // The cart heading for its soft limit.
    let cfg =
        LoopConfig { safety: SafetyConfig { cart_limit_m: 0.1, ..SafetyConfig::default() }, ..LoopConfig::default() };
    let r =
        run(&mut sim(State::new(0.08, 0.0, 0.6, 0.0)), &mut lqr(), &cfg, &VirtualClock(Cell::new(0)), || false, |_| {});
    assert_eq!((r.outcome, r.reason), (Outcome::Stopped, Some(StopReason::CartLimit)), "{r:?}");
    // An operator interrupt.
    let mut n = 0;
    let r = run(
        &mut sim(State::default()),
        &mut lqr(),
        &LoopConfig::default(),
        &VirtualClock(Cell::new(0)),
        || {
            n += 1;
            n > 10
        },
        |_| {},
    );
    assert_eq!((r.outcome, r.reason, r.steps), (Outcome::Stopped, Some(StopReason::Interrupted), 10));
}

#[test]
fn non_finite_commands_become_zero_volts() {
    let mut k = 0;
    let mut ctrl = lqr();
    let mut c = |o: &[f64; 4]| {
        k += 1;
        if k % 50 == 0 { f64::NAN } else { sip_control::Controller::control(&mut ctrl, o) }
    };
    let mut volts = Vec::new();
    let r = run(
        &mut sim(State::new(0.0, 0.02, 0.0, 0.0)),
        &mut c,
        &LoopConfig::default(),
        &VirtualClock(Cell::new(0)),
        || false,
        |row| volts.push((row.requested, row.volts)),
    );
    assert_eq!(r.outcome, Outcome::Completed);
    assert_eq!(r.non_finite_commands, 10);
    assert!(volts.iter().filter(|(req, _)| req.is_nan()).all(|(_, v)| *v == 0.0));
}

#[test]
fn safety_layer_by_itself() {
    let mut s = Safety::new(SafetyConfig { max_volts: 6.0, slew_v_per_s: 100.0, ..SafetyConfig::default() });
    // Slew: at most 100 V/s * 0.02 s = 2 V per sample.
    assert_eq!(s.filter(5.0, 0.02), 2.0);
    assert_eq!(s.filter(5.0, 0.02), 4.0);
    assert_eq!(s.filter(50.0, 0.02), 6.0); // saturated at 6 V
    assert_eq!(s.filter(f64::NAN, 0.02), 0.0);
    assert_eq!(s.filter(f64::INFINITY, 0.02), 0.0);
    assert_eq!(s.non_finite(), 2);
    assert_eq!(s.filter(-1.0, 0.02), -1.0);
    assert_eq!(s.check_state(0.29, 0.3), None);
    assert_eq!(s.check_state(0.31, 0.0), Some(StopReason::CartLimit));
    // Latched: 0 V whatever the controller asks, and the first reason stays.
    assert_eq!(s.check_state(0.0, 0.0), Some(StopReason::CartLimit));
    assert_eq!(s.filter(3.0, 0.02), 0.0);
    let mut s = Safety::new(SafetyConfig::default());
    assert_eq!(s.check_state(0.0, 21f64.to_radians()), Some(StopReason::PendulumLimit));
    let mut s = Safety::new(SafetyConfig::default());
    assert_eq!(s.check_state(f64::NAN, 0.0), Some(StopReason::PendulumLimit));
    // Swing-up mode: no pendulum limit, the cart's position and speed limits.
    let mut s = Safety::new(SafetyConfig::swing_up());
    assert_eq!(s.check_state(0.35, 3.0), None);
    assert_eq!(s.check_state(0.0, -20.0), None);
    assert_eq!(s.check_speed(1.9), None);
    assert_eq!(s.check_speed(2.1), Some(StopReason::CartSpeed));
    assert_eq!(s.filter(3.0, 0.02), 0.0);
    let mut s = Safety::new(SafetyConfig::swing_up());
    assert_eq!(s.check_state(0.37, 0.0), Some(StopReason::CartLimit));
    let mut s = Safety::new(SafetyConfig::swing_up());
    assert_eq!(s.check_speed(f64::NAN), Some(StopReason::CartSpeed));
    // Outside swing-up mode the speed is not checked.
    assert_eq!(Safety::new(SafetyConfig::default()).check_speed(9.0), None);
    assert!(SafetyConfig { cart_speed_limit_m_s: 0.0, ..SafetyConfig::swing_up() }.validate().is_err());
    assert!(SafetyConfig { max_volts: 12.0, ..SafetyConfig::default() }.validate().is_err());
    assert!(SafetyConfig { slew_v_per_s: 0.0, ..SafetyConfig::default() }.validate().is_err());
}

#[test]
fn estimator_positions_and_filtered_velocities() {
    let cfg = EstimatorConfig::default();
    let mut e = Estimator::new(cfg, 0.02);
    // A ramp of 0.1 m/s on the cart (counts) and 1 rad/s on the pendulum.
    let mut obs = [0.0; 4];
    for k in 0..300u32 {
        let t = k as f64 * 0.02;
        let s = Sample {
            seq: k,
            cart_counts: (0.1 * t / cfg.cart_m_per_count).round() as i32,
            pendulum_counts: (1.0 * t / cfg.pendulum_rad_per_count).round() as i32,
            ..Sample::default()
        };
        obs = e.update(&s);
    }
    assert!((obs[2] - 0.1).abs() < 2e-3 && (obs[3] - 1.0).abs() < 2e-2, "{obs:?}");
    assert!((obs[0] - 0.1 * 299.0 * 0.02).abs() < 1e-4);
    // A gap in seq is one longer step: the velocity estimate stays unbiased.
    let last = Sample {
        seq: 305,
        cart_counts: (0.1 * 305.0 * 0.02 / cfg.cart_m_per_count).round() as i32,
        pendulum_counts: (305.0 * 0.02 / cfg.pendulum_rad_per_count).round() as i32,
        ..Sample::default()
    };
    let o = e.update(&last);
    assert!((o[2] - 0.1).abs() < 5e-3, "{o:?}");
}

#[test]
fn device_watchdog_zeroes_the_motor_when_commands_stop() {
    let mut p = sim(State::default());
    p.read_sample().unwrap();
    p.write_command(0, 3.0).unwrap();
    let mut zeroed_at = None;
    for k in 1..20 {
        p.read_sample().unwrap();
        if p.device().core().watchdog_tripped() && zeroed_at.is_none() {
            zeroed_at = Some(k);
        }
        if k < 3 {
            // The simulated bridge applies the command to within one PWM step (12 V / 4200).
            assert!((p.device().volts() - 3.0).abs() < 12.0 / 4200.0, "held until the watchdog fires");
        }
    }
    // The command of sample 0 is held for 0.1 s (5 steps at 50 Hz); the step into sample 6 is
    // the first at 0 V.
    assert_eq!(zeroed_at, Some(6));
    assert_eq!(p.device().volts(), 0.0);
    assert_eq!(p.device().watchdog_trips(), 1);
}

/// A scripted device on byte buffers: reads hand out `rx` in chunks, then time out.
struct Wire {
    rx: Vec<u8>,
    pos: usize,
    chunk: usize,
    tx: Vec<u8>,
    eof: bool,
}

#[derive(Debug)]
struct WireErr(embedded_io::ErrorKind);
impl std::fmt::Display for WireErr {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:?}", self.0)
    }
}
impl std::error::Error for WireErr {}
impl embedded_io::Error for WireErr {
    fn kind(&self) -> embedded_io::ErrorKind {
        self.0
    }
}
impl embedded_io::ErrorType for Wire {
    type Error = WireErr;
}
impl embedded_io::Read for Wire {
    fn read(&mut self, buf: &mut [u8]) -> Result<usize, WireErr> {
        if self.pos >= self.rx.len() {
            return if self.eof { Ok(0) } else { Err(WireErr(embedded_io::ErrorKind::TimedOut)) };
        }
        let n = self.chunk.min(buf.len()).min(self.rx.len() - self.pos);
        buf[..n].copy_from_slice(&self.rx[self.pos..self.pos + n]);
        self.pos += n;
        Ok(n)
    }
}
impl embedded_io::Write for Wire {
    fn write(&mut self, buf: &[u8]) -> Result<usize, WireErr> {
        self.tx.extend_from_slice(buf);
        Ok(buf.len())
    }
    fn flush(&mut self) -> Result<(), WireErr> {
        Ok(())
    }
}

fn sensor(seq: u32) -> Vec<u8> {
    Frame::new(&Message::Sensor(SensorFrame { seq, time_us: seq * 20_000, cart: 10, pendulum: -3, status: 1 }))
        .as_bytes()
        .to_vec()
}

/// A version-1 device's hello (what every device before the double pendulum sends).
fn device_hello() -> Vec<u8> {
    Frame::new(&Message::Hello(Hello {
        version: 1,
        rate_hz: 50,
        cart_m_per_count: 2.27485e-5,
        pendulum_rad_per_count: 1.534e-3,
    }))
    .as_bytes()
    .to_vec()
}

#[test]
fn serial_plant_handshakes_reads_through_garbage_and_writes_pinned_commands() {
    let mut rx = device_hello();
    rx.extend(sensor(0));
    rx.extend([0x13, 0x37, 0x00, 0xff, 0x00]); // line noise: two garbage runs
    rx.extend(sensor(1));
    let wire = Wire { rx, pos: 0, chunk: 3, tx: Vec::new(), eof: false };
    let mut p = SerialPlant::new(wire, VirtualClock(Cell::new(0)), SerialConfig::default());
    let hello = p.connect(50).unwrap();
    assert_eq!(hello.rate_hz, 50);
    let s0 = p.read_sample().unwrap();
    assert_eq!((s0.seq, s0.cart_counts, s0.pendulum_counts), (0, 10, -3));
    p.write_command(0, 1.5).unwrap();
    let s1 = p.read_sample().unwrap();
    assert_eq!(s1.seq, 1);
    assert_eq!(p.decoder_stats().resyncs, 2);
    // No more frames: a timeout (the clock advances 10 us per reading, the timeout is 100 ms).
    let e = p.read_sample().unwrap_err();
    assert_eq!(sip_hil::plant::Error::kind(&e), ErrorKind::Timeout);
    p.safe_stop().unwrap();
    // No device answered the Stop (the wire holds no more frames).
    assert_eq!(p.stop_report(), sip_hil::StopReport { sent: true, acknowledged: false });
    // What the host sent, byte for byte: hello, arm, the command, 0 V for the newest sample
    // seen, stop.
    let expected: Vec<u8> = [
        Message::Hello(Hello {
            version: PROTOCOL_VERSION,
            rate_hz: 50,
            cart_m_per_count: 0.0,
            pendulum_rad_per_count: 0.0,
        }),
        Message::Arm,
        Message::Command(CommandFrame { seq: 0, volts: 1.5 }),
        Message::Command(CommandFrame { seq: 1, volts: 0.0 }),
        Message::Stop,
    ]
    .iter()
    .flat_map(|m| Frame::new(m).as_bytes().to_vec())
    .collect();
    assert_eq!(p.into_inner().tx, expected);
}

#[test]
fn serial_plant_keeps_the_newest_sample_and_reports_link_loss_and_faults() {
    // Three samples already waiting: the host gets the newest, the older two count as skipped.
    let mut rx = device_hello();
    for s in 0..3 {
        rx.extend(sensor(s));
    }
    let wire = Wire { rx, pos: 0, chunk: 4096, tx: Vec::new(), eof: true };
    let mut p = SerialPlant::new(wire, VirtualClock(Cell::new(0)), SerialConfig::default());
    p.connect(0).unwrap();
    assert_eq!(p.read_sample().unwrap().seq, 2);
    assert_eq!(p.skipped_samples(), 2);
    // Then the stream ends: link lost.
    assert_eq!(sip_hil::plant::Error::kind(&p.read_sample().unwrap_err()), ErrorKind::LinkLost);
    // A device fault report ends the run with DeviceFault.
    let mut rx = device_hello();
    rx.extend(
        Frame::new(&Message::Fault(sip_hil::protocol::Fault { code: sip_hil::protocol::FaultCode::Watchdog, seq: 7 }))
            .as_bytes(),
    );
    let mut p = SerialPlant::new(
        Wire { rx, pos: 0, chunk: 7, tx: Vec::new(), eof: false },
        VirtualClock(Cell::new(0)),
        SerialConfig::default(),
    );
    p.connect(0).unwrap();
    assert_eq!(sip_hil::plant::Error::kind(&p.read_sample().unwrap_err()), ErrorKind::DeviceFault);
    assert_eq!(p.last_fault().unwrap().seq, 7);
    // A device that never answers the hello.
    let mut p = SerialPlant::new(
        Wire { rx: vec![], pos: 0, chunk: 1, tx: Vec::new(), eof: false },
        VirtualClock(Cell::new(0)),
        SerialConfig { handshake_timeout_us: 1000, ..SerialConfig::default() },
    );
    assert_eq!(sip_hil::plant::Error::kind(&p.connect(0).unwrap_err()), ErrorKind::Timeout);
    // A wrong rate.
    let mut p = SerialPlant::new(
        Wire { rx: device_hello(), pos: 0, chunk: 64, tx: Vec::new(), eof: false },
        VirtualClock(Cell::new(0)),
        SerialConfig::default(),
    );
    assert_eq!(sip_hil::plant::Error::kind(&p.connect(1000).unwrap_err()), ErrorKind::Protocol);
}

/// A clock that advances `step` us per reading: a host that needs `2 step` us per iteration.
struct SlowClock(Cell<u64>, u64);
impl Clock for SlowClock {
    fn now_us(&self) -> u64 {
        let t = self.0.get() + self.1;
        self.0.set(t);
        t
    }
}

#[test]
fn deadlines_are_absolute_on_the_device_time_line() {
    // 2 x 9 ms per iteration: each one is within its 20 ms period, never a miss.
    let r = run(
        &mut sim(State::new(0.0, 0.02, 0.0, 0.0)),
        &mut lqr(),
        &LoopConfig::default(),
        &SlowClock(Cell::new(0), 9_000),
        || false,
        |_| {},
    );
    assert_eq!((r.outcome, r.deadline_misses), (Outcome::Completed, 0));
    // 2 x 11 ms: each iteration alone is only 2 ms over, but the host falls further behind the
    // device every sample, so every deadline after the first few is missed (counted here, with
    // the deadline budget off) ...
    let r = run(
        &mut sim(State::new(0.0, 0.02, 0.0, 0.0)),
        &mut lqr(),
        &LoopConfig { max_missed_of_64: 64, ..LoopConfig::default() },
        &SlowClock(Cell::new(0), 11_000),
        || false,
        |_| {},
    );
    assert!(r.deadline_misses > 490, "{r:?}");
    assert_eq!(r.latency.p50, 11_000);
    // ... and with the default budget (16 of the last 64) the run stops safely at the 17th.
    let r = run(
        &mut sim(State::new(0.0, 0.02, 0.0, 0.0)),
        &mut lqr(),
        &LoopConfig::default(),
        &SlowClock(Cell::new(0), 11_000),
        || false,
        |_| {},
    );
    assert_eq!(
        (r.outcome, r.reason, r.deadline_misses),
        (Outcome::Fault, Some(StopReason::DeadlineMisses), 17),
        "{r:?}"
    );
}

#[test]
fn latency_histogram_matches_sorted_percentiles() {
    use sip_hil::control_loop::{Latency, LatencyHistogram};
    let mut h = LatencyHistogram::new();
    let mut v: Vec<u64> = (0..10_000u64).map(|i| (i * 7919) % 3000 + if i % 500 == 0 { 250_000 } else { 0 }).collect();
    for x in &v {
        h.record(*x);
    }
    let exact = Latency::of(&mut v);
    let got = h.latency();
    assert_eq!(got, exact);
    assert!(got.max > 250_000 && got.p99 < 3000, "{got:?}");
    assert_eq!(LatencyHistogram::new().latency(), Latency::default());
}

/// A scripted device: hello, then the given sensor frames (seq, time_us) in order.
fn fake_device(frames: &[(u32, u32)], clock_step_us: u64) -> SerialPlant<Wire, SlowClock> {
    let mut rx = device_hello();
    for &(seq, time_us) in frames {
        let f = SensorFrame { seq, time_us, cart: 0, pendulum: 0, status: 1 };
        rx.extend(Frame::new(&Message::Sensor(f)).as_bytes());
    }
    // One byte per read: no frame is ever waiting behind another, so none is skipped on purpose.
    let wire = Wire { rx, pos: 0, chunk: 1, tx: Vec::new(), eof: false };
    let mut p = SerialPlant::new(wire, SlowClock(Cell::new(0), clock_step_us), SerialConfig::default());
    p.connect(50).unwrap();
    p
}

fn run_fake(p: &mut SerialPlant<Wire, SlowClock>, duration_s: f64) -> sip_hil::control_loop::Report {
    let clock = SlowClock(Cell::new(0), 1_000);
    let cfg = LoopConfig { duration_s, ..LoopConfig::default() };
    run(p, &mut |_: &[f64; 4]| 0.0, &cfg, &clock, || false, |_| {})
}

/// Issue 13: a device that repeats its sequence number ran 18 s on `--duration 3` without a
/// command; stale samples now count towards the sensor timeout.
#[test]
fn a_device_that_repeats_its_sequence_number_is_stopped_by_the_sensor_timeout() {
    let frames: Vec<(u32, u32)> = (0..2000).map(|_| (7, 140_000)).collect();
    let mut p = fake_device(&frames, 1_000);
    let r = run_fake(&mut p, 3.0);
    assert_eq!((r.outcome, r.reason), (Outcome::Fault, Some(StopReason::StaleSamples)), "{r:?}");
    assert_eq!(r.steps, 1, "only the first sample is answered");
    // 1 ms of host time per frame: the 100 ms timeout ends it after about 100 stale frames.
    assert!((40..=120).contains(&r.stale_frames), "{r:?}");
}

/// Issue 13: a device that resets `seq` reported `completed` after 1 s with no commands.
#[test]
fn a_device_that_resets_its_sequence_number_is_stopped() {
    let frames: Vec<(u32, u32)> = (0..2000u32).map(|i| (i % 10, (i % 10) * 20_000)).collect();
    let mut p = fake_device(&frames, 1_000);
    let r = run_fake(&mut p, 3.0);
    assert_eq!(r.outcome, Outcome::Fault, "{r:?}");
    assert_eq!(r.reason, Some(StopReason::StaleSamples), "{r:?}");
    assert!(r.steps <= 10, "{r:?}");
}

/// Issue 13: the wire's 32-bit time wraps after 71.6 minutes; the host unwraps it (no deadline
/// misses, the run completes on device time), and a clock that steps back is caught.
#[test]
fn device_time_is_unwrapped_and_a_clock_that_steps_back_is_caught() {
    let start = u32::MAX - 50_000; // wraps between samples 2 and 3
    let frames: Vec<(u32, u32)> = (0..400u32).map(|i| (i, start.wrapping_add(i * 20_000))).collect();
    let mut p = fake_device(&frames, 10);
    let clock = VirtualClock(Cell::new(0));
    let cfg = LoopConfig { duration_s: 3.0, ..LoopConfig::default() };
    let mut times = Vec::new();
    let r = run(&mut p, &mut |_: &[f64; 4]| 0.0, &cfg, &clock, || false, |row| times.push(row.sample.device_time_us));
    assert_eq!((r.outcome, r.steps, r.deadline_misses), (Outcome::Completed, 150, 0), "{r:?}");
    assert!(times.windows(2).all(|w| w[1] == w[0] + 20_000), "unwrapped and monotonic");
    assert!(times[10] > u32::MAX as u64);
    // A clock that steps back one second at sample 50.
    let frames: Vec<(u32, u32)> =
        (0..400u32).map(|i| (i, if i < 50 { i * 20_000 } else { i * 20_000 - 1_000_000 })).collect();
    let mut p = fake_device(&frames, 10);
    let r = run(&mut p, &mut |_: &[f64; 4]| 0.0, &cfg, &VirtualClock(Cell::new(0)), || false, |_| {});
    assert_eq!((r.outcome, r.reason, r.steps), (Outcome::Fault, Some(StopReason::DeviceClock), 50), "{r:?}");
    // A sequence that jumps ahead of the clock.
    let frames: Vec<(u32, u32)> = (0..400u32).map(|i| (if i < 20 { i } else { i + 1000 }, i * 20_000)).collect();
    let mut p = fake_device(&frames, 10);
    let r = run(&mut p, &mut |_: &[f64; 4]| 0.0, &cfg, &VirtualClock(Cell::new(0)), || false, |_| {});
    assert_eq!((r.outcome, r.reason, r.steps), (Outcome::Fault, Some(StopReason::DeviceClock), 20), "{r:?}");
    // A consistent gap longer than the sensor timeout (2 s of samples lost).
    let frames: Vec<(u32, u32)> =
        (0..400u32).map(|i| if i < 30 { (i, i * 20_000) } else { (i + 100, (i + 100) * 20_000) }).collect();
    let mut p = fake_device(&frames, 10);
    let r = run(&mut p, &mut |_: &[f64; 4]| 0.0, &cfg, &VirtualClock(Cell::new(0)), || false, |_| {});
    assert_eq!((r.outcome, r.reason, r.steps), (Outcome::Fault, Some(StopReason::SensorTimeout), 30), "{r:?}");
}

#[test]
fn loop_settings_are_bounded_and_named() {
    let d = LoopConfig::default;
    for (cfg, field) in [
        (LoopConfig { rate_hz: 0, ..d() }, "rate_hz"),
        (LoopConfig { duration_s: 1e8, ..d() }, "duration_s"),
        (LoopConfig { sensor_timeout_s: 1e19, ..d() }, "sensor_timeout_s"),
        (LoopConfig { sensor_timeout_s: 0.01, ..d() }, "sensor_timeout_s"),
        (
            LoopConfig { estimator: EstimatorConfig { cutoff_rad_s: 200.0, ..Default::default() }, ..d() },
            "estimator.cutoff_rad_s",
        ),
    ] {
        assert_eq!(cfg.validate().unwrap_err().field, field);
    }
    d().validate().unwrap();
    // 50 rad/s is below the Nyquist limit at 50 Hz (157 rad/s) and 200 rad/s is above it; at
    // 500 Hz both are fine.
    LoopConfig { rate_hz: 500, estimator: EstimatorConfig { cutoff_rad_s: 200.0, ..Default::default() }, ..d() }
        .validate()
        .unwrap();
}

fn frames(msgs: &[Message]) -> Vec<u8> {
    msgs.iter().flat_map(|m| Frame::new(m).as_bytes().to_vec()).collect()
}

fn host_hello(version: u16) -> Message {
    Message::Hello(Hello { version, rate_hz: 50, cart_m_per_count: 0.0, pendulum_rad_per_count: 0.0 })
}

fn sensor3(seq: u32, joint: i32) -> Message {
    Message::Sensor3(Sensor3Frame { seq, time_us: seq * 20_000, cart: 10, pendulum: -3, joint, status: 1 })
}

/// A device of before the double pendulum answers version 2's hello with `Fault { Protocol }`:
/// the host greets it again in version 1 and runs it as a single pendulum, bytes as before.
#[test]
fn serial_plant_falls_back_to_version_1_for_an_old_device() {
    let mut rx = frames(&[Message::Fault(Fault { code: FaultCode::Protocol, seq: 0 })]);
    rx.extend(device_hello());
    rx.extend(sensor(0));
    let wire = Wire { rx, pos: 0, chunk: 5, tx: Vec::new(), eof: false };
    let mut p = SerialPlant::new(wire, VirtualClock(Cell::new(0)), SerialConfig::default());
    let h = p.connect(50).unwrap();
    assert_eq!((h.version, h.pendulum()), (1, Pendulum::Single));
    let s = p.read_sample().unwrap();
    assert_eq!((s.seq, s.joint_counts), (0, None));
    assert_eq!(p.into_inner().tx, frames(&[host_hello(PROTOCOL_VERSION), host_hello(1), Message::Arm]));
    // A device that refuses both versions: a protocol error naming them, never armed.
    let rx = frames(&[Message::Fault(Fault { code: FaultCode::Protocol, seq: 0 }); 2]);
    let wire = Wire { rx, pos: 0, chunk: 5, tx: Vec::new(), eof: false };
    let mut p = SerialPlant::new(wire, VirtualClock(Cell::new(0)), SerialConfig::default());
    let e = p.connect(50).unwrap_err();
    assert_eq!(sip_hil::plant::Error::kind(&e), ErrorKind::Protocol, "{e:?}");
    assert!(e.what.contains("neither protocol version 2 nor 1"), "{e:?}");
    assert!(!p.into_inner().tx.ends_with(Frame::new(&Message::Arm).as_bytes()));
}

/// A version-2 device with the joint encoder: its hello says so, its samples carry the joint's
/// counts, and a sample of the other pendulum's kind is a protocol error (the host never runs
/// a double pendulum on two encoders, or reads a third it was not told of).
#[test]
fn serial_plant_reads_the_double_pendulums_third_encoder_and_refuses_the_wrong_kind() {
    let pend = 1.534e-3;
    let double = Hello2 {
        version: PROTOCOL_VERSION,
        rate_hz: 50,
        cart_m_per_count: 2.27485e-5,
        pendulum_rad_per_count: pend,
        joint_rad_per_count: pend,
    };
    let rx = frames(&[Message::Hello2(double), sensor3(0, 7), sensor3(1, -7)]);
    let mut rx = rx;
    rx.extend(sensor(2));
    let wire = Wire { rx, pos: 0, chunk: 4, tx: Vec::new(), eof: false };
    let mut p = SerialPlant::new(wire, VirtualClock(Cell::new(0)), SerialConfig::default());
    assert_eq!(p.connect(50).unwrap().pendulum(), Pendulum::Double);
    assert_eq!(p.read_sample().unwrap().joint_counts, Some(7));
    p.write_command(0, 0.5).unwrap();
    let s = p.read_sample().unwrap();
    assert_eq!((s.seq, s.device_time_us, s.joint_counts), (1, 20_000, Some(-7)));
    p.write_command(1, 0.5).unwrap();
    let e = p.read_sample().unwrap_err();
    assert_eq!(sip_hil::plant::Error::kind(&e), ErrorKind::Protocol);
    assert!(e.what.contains("without it"), "{e:?}");
    // A single pendulum (no joint encoder) that sends a three-encoder sample.
    let rx = frames(&[Message::Hello2(Hello2 { joint_rad_per_count: 0.0, ..double }), sensor3(0, 1)]);
    let wire = Wire { rx, pos: 0, chunk: 4, tx: Vec::new(), eof: false };
    let mut p = SerialPlant::new(wire, VirtualClock(Cell::new(0)), SerialConfig::default());
    assert_eq!(p.connect(50).unwrap().pendulum(), Pendulum::Single);
    assert_eq!(sip_hil::plant::Error::kind(&p.read_sample().unwrap_err()), ErrorKind::Protocol);
    // A joint resolution no IP02 has.
    let rx = frames(&[Message::Hello2(Hello2 { joint_rad_per_count: 0.5, ..double })]);
    let wire = Wire { rx, pos: 0, chunk: 4, tx: Vec::new(), eof: false };
    let mut p = SerialPlant::new(wire, VirtualClock(Cell::new(0)), SerialConfig::default());
    assert_eq!(sip_hil::plant::Error::kind(&p.connect(50).unwrap_err()), ErrorKind::Protocol);
}

/// The estimator of the double pendulum: the upper link is the pivot's angle plus the joint's,
/// and every velocity is the same Tustin filter as the single pendulum's (checked against the
/// single pendulum's estimator fed the same positions).
#[test]
fn the_double_pendulums_estimate_adds_the_joint_to_the_pivot() {
    let cfg = EstimatorConfig::default();
    let mut est = Estimator::new(cfg, 0.02);
    let mut lower = Estimator::new(cfg, 0.02);
    // The upper link's absolute counts through a single-pendulum estimator.
    let mut upper = Estimator::new(cfg, 0.02);
    for k in 0..40u32 {
        let (c, p, j) = ((k * k) as i32, (3 * k) as i32 - 50, 20 - (k as i32));
        let s = Sample {
            seq: k,
            device_time_us: k as u64 * 20_000,
            cart_counts: c,
            pendulum_counts: p,
            joint_counts: Some(j),
            status: 1,
        };
        let o = est.update_double(&s);
        let l = lower.update(&Sample { joint_counts: None, ..s });
        let u = upper.update(&Sample { pendulum_counts: p + j, joint_counts: None, ..s });
        assert_eq!([o[0], o[1], o[3], o[4]], l, "the cart and the lower link as the single pendulum's");
        assert!((o[2] - u[1]).abs() < 1e-12 && (o[5] - u[3]).abs() < 1e-9, "{o:?} {u:?}");
    }
}

/// The loop runs the double pendulum with its 6-state LQR through the firmware on the
/// simulated board (three encoders, version 2); without control, the upper link's fall
/// stops it at the pendulum limit.
#[test]
fn the_loop_balances_the_simulated_double_pendulum_and_judges_both_links() {
    use sip_dynamics::dip::{DipParams, DipState};
    use sip_firmware::sim::DoubleRig;
    let dip = |initial| {
        SimPlant::new(DeviceConfig {
            double: Some(DoubleRig { initial, ..DoubleRig::default() }),
            ..DeviceConfig::default()
        })
        .unwrap()
    };
    let mut lqr =
        Lqr::dip(&DipParams::default(), &LqrWeights::DIP, LqrDesign::Discrete { dt: SamplePeriod::PAPER }).unwrap();
    let mut plant = dip(DipState { alpha1: 0.02, alpha2: -0.01, ..DipState::default() });
    let r = run(
        &mut plant,
        &mut lqr,
        &LoopConfig::default(),
        &VirtualClock(Cell::new(0)),
        || false,
        |row| {
            assert!(row.sample.joint_counts.is_some());
        },
    );
    assert_eq!(r.outcome, Outcome::Completed, "{r:?}");
    assert_eq!(r.steps, 500);
    assert!(r.max_abs_alpha_deg < 3.0 && r.max_abs_x_m < 0.1, "{r:?}");
    let s = plant.device().double_state().unwrap();
    assert!(s.alpha1.abs() < 0.01 && s.alpha2.abs() < 0.01, "{s:?}");
    // No control, the lower link upright and the upper one leaning: the upper link falls past
    // the 20 deg limit (the lower is pushed the other way, less far).
    let mut plant = dip(DipState { alpha2: 0.05, ..DipState::default() });
    let r =
        run(&mut plant, &mut |_: &[f64; 6]| 0.0, &LoopConfig::default(), &VirtualClock(Cell::new(0)), || false, |_| {});
    assert_eq!((r.outcome, r.reason), (Outcome::Stopped, Some(StopReason::PendulumLimit)));
    assert!(r.max_abs_alpha_deg > 20.0, "{r:?}");
    assert!(plant.device().double_state().unwrap().alpha2.abs() > 20f64.to_radians());
}
