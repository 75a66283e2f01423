//! The firmware core on the simulated board: commands, the watchdog, late commands and stalls,
//! the latched limits, a failing driver, the wire's golden bytes, and standalone control
//! checked against the host loop.

use sip_control::{Lqr, LqrDesign, LqrWeights, NetController};
use sip_dynamics::Pendulum;
use sip_dynamics::dip::DipState;
use sip_dynamics::{Params, SamplePeriod, State};
use sip_firmware::core::{CommandOutcome, Core, CoreConfig, HostControls, Mode};
use sip_firmware::hal::{Board, MotorFault};
use sip_firmware::sim::DoubleRig;
use sip_firmware::sim::{Device, DeviceConfig, SimPlant, sample_of};
use sip_hil::SafetyConfig;
use sip_hil::control_loop::{LoopConfig, run};
use sip_hil::estimate::EstimatorConfig;
use sip_hil::plant::{Clock, Sample};
use sip_hil::protocol::{CommandFrame, FaultCode, Frame, Hello, Message, PROTOCOL_VERSION, status};
use std::cell::Cell;

fn status_of(m: &Message) -> u8 {
    sample_of(m).unwrap().status
}

fn armed(cfg: DeviceConfig) -> Device {
    let mut d = Device::new(cfg).unwrap();
    d.arm();
    d
}

fn lqr() -> Lqr {
    Lqr::new(&Params::default(), &LqrWeights::QUANSER, LqrDesign::Discrete { dt: SamplePeriod::PAPER }).unwrap()
}

/// The protocol's late-command status bit is raised (once) for a command that came after its
/// sample's period, and the device's own stall is flagged as an overrun, not a silent host.
#[test]
fn late_commands_and_device_overruns_are_flagged_on_the_wire() {
    let mut d = armed(DeviceConfig::default());
    assert_eq!(d.command(0, 1.0), CommandOutcome::Applied);
    d.advance();
    assert_eq!(status_of(&d.sample().sample) & status::LATE_COMMAND, 0);
    assert_eq!(d.command(0, 2.0), CommandOutcome::Late, "the answer to sample 0 arrives during sample 1");
    assert_eq!(d.command(7, 2.0), CommandOutcome::Ignored, "a seq from the future");
    assert_eq!(d.core().volts(), 1.0, "a late command changes nothing");
    assert_ne!(status_of(&d.sample().sample) & status::LATE_COMMAND, 0);
    assert_eq!(status_of(&d.sample().sample) & status::LATE_COMMAND, 0, "reported once");
    assert_eq!(d.late_commands(), 1);
    // A stall of 20 samples (0.4 s, four times the watchdog): not the host's fault.
    assert_eq!(d.command(1, 1.0), CommandOutcome::Applied);
    d.overrun(20);
    assert_eq!(d.seq(), 21);
    assert_eq!((d.watchdog_trips(), d.core().watchdog_tripped()), (0, false));
    assert_ne!(status_of(&d.sample().sample) & status::DEVICE_OVERRUN, 0);
    assert_eq!(status_of(&d.sample().sample) & status::DEVICE_OVERRUN, 0, "reported once");
    // The host gets a fresh watchdog window from the overrun on: 0.1 s = 5 samples.
    for _ in 0..5 {
        assert_eq!(d.advance(), None);
    }
    let f = d.advance().expect("the sixth sample without a command after the stall trips it");
    assert_eq!((f.code, f.seq), (FaultCode::Watchdog, 27));
    assert_ne!(status_of(&d.sample().sample) & status::WATCHDOG, 0);
    assert_eq!(d.advance(), None, "one fault frame per trip");
    // The next command clears it.
    assert_eq!(d.command(d.seq(), 0.5), CommandOutcome::Applied);
    assert_eq!(status_of(&d.sample().sample) & status::WATCHDOG, 0);
    // A watchdog shorter than one sample is refused, by name.
    let bad = DeviceConfig { firmware: CoreConfig { watchdog_s: 0.01, ..CoreConfig::default() }, ..Default::default() };
    assert!(matches!(Device::new(bad), Err(sip_firmware::sim::DeviceError::Firmware(e)) if e.field == "watchdog_s"));
}

/// Issue 25.3: the host's safe stop is 0 V, then `Stop`. A 0 V command is applied even when
/// it is late (stopping is never too late), and the device acknowledges `Stop` with its own.
#[test]
fn a_late_zero_volt_command_still_stops_the_motor_and_stop_is_acknowledged() {
    let mut d = armed(DeviceConfig::default());
    assert_eq!(d.command(0, 3.0), CommandOutcome::Applied);
    d.advance();
    d.advance();
    assert_eq!(d.command(0, 2.0), CommandOutcome::Late);
    assert_eq!(d.core().volts(), 3.0, "a late command of another voltage changes nothing");
    assert_eq!(d.command(0, 0.0), CommandOutcome::Late, "counted late ...");
    assert_eq!(d.core().volts(), 0.0, "... and still 0 V");
    assert_eq!(d.late_commands(), 2);
    let (reply, fault) = d.on_message(Message::Stop);
    assert_eq!((reply, fault), (Some(Message::Stop), None), "Stop is acknowledged");
    assert!(!d.core().is_armed());
}

#[test]
fn commands_after_stop_floods_and_foreign_frames_are_counted_not_obeyed() {
    let mut d = armed(DeviceConfig::default());
    // A flood: 100 commands for the same sample; the last is held and comes into force at the
    // end of the period.
    for i in 0..100 {
        assert_eq!(d.command(0, i as f32 / 10.0), CommandOutcome::Applied);
    }
    assert_eq!(d.core().volts(), 0.0, "nothing applies before the period ends");
    d.advance();
    assert_eq!(d.core().volts(), 9.9);
    assert_eq!((d.core().counters().commands, d.core().counters().repeated_commands), (1, 99));
    assert_eq!(d.command(1, f32::NAN), CommandOutcome::Ignored);
    assert_eq!(d.command(1, 1e9), CommandOutcome::Applied);
    d.advance();
    assert_eq!(d.core().volts(), 10.0, "clamped to the motor's +-10 V");
    // Frames only a device sends, from the host: counted, ignored.
    let sensor =
        Message::Sensor(sip_hil::protocol::SensorFrame { seq: 0, time_us: 0, cart: 0, pendulum: 0, status: 0 });
    assert_eq!(d.on_message(sensor), (None, None));
    assert_eq!(d.core().counters().protocol_errors, 1);
    // A hello of another version gets a protocol fault.
    let (reply, _) = d.on_message(Message::Hello(Hello {
        version: 99,
        rate_hz: 0,
        cart_m_per_count: 0.0,
        pendulum_rad_per_count: 0.0,
    }));
    assert!(matches!(reply, Some(Message::Fault(f)) if f.code == FaultCode::Protocol));
    // Stop: 0 V; a command after it is ignored.
    d.on_message(Message::Stop);
    assert_eq!(d.volts(), 0.0);
    assert_eq!(d.command(0, 5.0), CommandOutcome::Ignored);
    assert_eq!(d.volts(), 0.0);
    assert_eq!(status_of(&d.sample().sample) & status::ARMED, 0);
}

#[test]
fn the_latched_limits_hold_zero_volts_until_stop_and_arm() {
    // The pendulum passes the device's 30 deg limit while the host keeps commanding.
    let mut d = armed(DeviceConfig { initial: State::new(0.0, 0.4, 0.0, 0.0), ..Default::default() });
    let mut faults = vec![];
    for _ in 0..100 {
        let t = d.sample();
        faults.extend(t.fault);
        d.command(d.seq(), 2.0);
        faults.extend(d.advance());
    }
    assert_eq!(faults.len(), 1, "{faults:?}");
    assert_eq!(faults[0].code, FaultCode::SoftLimit);
    assert_eq!(d.core().latched(), Some(FaultCode::SoftLimit));
    assert_eq!(d.volts(), 0.0, "no command moves the motor while latched");
    assert_ne!(status_of(&d.sample().sample) & status::LATCHED, 0);
    assert!(d.state().alpha.abs() > 30f64.to_radians());
    // Arming again without a stop changes nothing; stop and arm clear it (and seq restarts).
    d.on_message(Message::Arm);
    assert_eq!(d.core().latched(), Some(FaultCode::SoftLimit));
    d.on_message(Message::Stop);
    d.on_message(Message::Arm);
    assert_eq!((d.core().latched(), d.seq()), (None, 0));

    // The swing-up has no angle limit; the cart limit still holds.
    let swing = CoreConfig { angle_limit_rad: None, cart_limit_m: 0.2, ..CoreConfig::default() };
    let mut d = armed(DeviceConfig { initial: State::new(0.0, 3.0, 0.0, 0.0), firmware: swing, ..Default::default() });
    let mut codes = vec![];
    for _ in 0..200 {
        codes.extend(d.sample().fault.map(|f| f.code));
        d.command(d.seq(), 6.0);
        codes.extend(d.advance().map(|f| f.code));
    }
    assert_eq!(codes, vec![FaultCode::SoftLimit], "the cart, not the hanging pendulum");
    assert!(d.state().x > 0.2);
}

#[test]
fn the_end_of_track_switch_and_a_failing_driver_latch_the_device() {
    // Full voltage with no limit of the device's own before the end stop: the switch trips.
    let open = CoreConfig { cart_limit_m: 0.407, angle_limit_rad: None, ..CoreConfig::default() };
    let mut d = armed(DeviceConfig { firmware: open, ..Default::default() });
    let mut codes = vec![];
    for _ in 0..300 {
        codes.extend(d.sample().fault.map(|f| f.code));
        d.command(d.seq(), 10.0);
        codes.extend(d.advance().map(|f| f.code));
    }
    assert!(d.at_end_stop());
    assert_eq!(codes, vec![FaultCode::LimitSwitch]);
    assert_ne!(status_of(&d.sample().sample) & (status::LIMIT_SWITCH | status::LATCHED), 0);
    // A PWM driver that stops answering: Internal, 0 V.
    let mut d = armed(DeviceConfig::default());
    d.board_mut().motor.pwm.fail = true;
    d.command(0, 3.0);
    assert_eq!(d.core().latched(), Some(FaultCode::Internal));
    assert_eq!(d.volts(), 0.0);
    let t = d.sample();
    assert_ne!(status_of(&t.sample) & status::LATCHED, 0);
}

/// The golden bytes of `docs/protocol.md` come out of the firmware itself.
#[test]
fn the_firmware_sends_the_protocols_golden_bytes() {
    let hex =
        |s: &str| (0..s.len()).step_by(2).map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap()).collect::<Vec<_>>();
    let mut core = Core::link(CoreConfig::default()).unwrap();
    let hello = Message::Hello(Hello {
        version: PROTOCOL_VERSION,
        rate_hz: 0,
        cart_m_per_count: 0.0,
        pendulum_rad_per_count: 0.0,
    });
    // Version 2's hello is answered with `Hello2` (no joint encoder: a single pendulum), an old
    // host's version-1 hello with the version-1 `Hello` it expects, bytes as before.
    let reply = core.on_message(hello).unwrap();
    assert_eq!(Frame::new(&reply).as_bytes(), hex("000c07023208d4be37db0fc93a01010103e24000"));
    let reply = core.on_message(Message::Hello(Hello { version: 1, ..v1_hello() })).unwrap();
    assert_eq!(Frame::new(&reply).as_bytes(), hex("00010d013208d4be37db0fc93a90a600"));
    core.on_message(Message::Arm);
    for k in 0..1234 {
        core.command(k, 0.0);
        core.end_period();
    }
    let t = core.sample(-4396, 17, false, false);
    assert_eq!(Frame::new(&t.sample).as_bytes(), hex("000e03d209c0ace20bd74422014f8a00"));
    assert_eq!(
        Frame::new(&Message::Command(CommandFrame { seq: 5, volts: 1.5 })).as_bytes(),
        hex("0003040501 05c03f0efa00".replace(' ', "").as_str())
    );
}

struct VirtualClock(Cell<u64>);
impl Clock for VirtualClock {
    fn now_us(&self) -> u64 {
        let t = self.0.get() + 10;
        self.0.set(t);
        t
    }
}

/// Standalone, the board runs the controller through the same estimator and safety layer as
/// the host loop: the device of `plant` (its firmware switched to standalone) for up to `n`
/// samples (until a latch), beside the host loop on the same plant in link mode, its telemetry
/// (`Telemetry` or the double pendulum's `Telemetry3`: counts and voltage) against the host
/// loop's log, bit for bit. Returns the board's and the host's sample counts and how many were
/// compared.
fn standalone_matches_the_host_loop<C: sip_control::Controller<N> + Clone, const N: usize>(
    ctrl: C,
    plant: DeviceConfig,
    n: usize,
) -> (usize, usize, usize) {
    let safety = SafetyConfig::default();
    let fw = CoreConfig { mode: Mode::Standalone(safety), ..plant.firmware };
    let mut dev = Device::with_controller(DeviceConfig { firmware: fw, ..plant }, ctrl.clone()).unwrap();
    dev.arm();
    let mut board = vec![];
    for k in 0..n {
        if k > 0 {
            dev.advance();
        }
        let t = dev.sample();
        let Some((s, volts)) = Sample::from_telemetry(&t.sample) else { panic!("{t:?}") };
        board.push((s.cart_counts, s.pendulum_counts, s.joint_counts, volts.to_bits()));
        if dev.core().latched().is_some() {
            break;
        }
    }
    let mut sim = SimPlant::new(plant).unwrap();
    let cfg = LoopConfig { duration_s: n as f64 / 50.0, safety, ..LoopConfig::default() };
    let mut host = vec![];
    let mut c = ctrl;
    run(
        &mut sim,
        &mut c,
        &cfg,
        &VirtualClock(Cell::new(0)),
        || false,
        |r| {
            host.push((r.sample.cart_counts, r.sample.pendulum_counts, r.sample.joint_counts, r.volts.to_bits()));
        },
    );
    let m = board.len().min(host.len());
    for k in 0..m.saturating_sub(1) {
        assert_eq!(board[k], host[k], "sample {k}");
    }
    (board.len(), host.len(), m)
}

/// [`standalone_matches_the_host_loop`] on the single pendulum from `initial` for `seconds`:
/// every sample but the last compared, more than `min` of them.
fn standalone_equals_the_host_loop<C: sip_control::Controller + Clone>(
    ctrl: C,
    initial: State,
    seconds: f64,
    min: usize,
) {
    let n = (seconds * 50.0) as usize;
    let (board, host, m) = standalone_matches_the_host_loop(ctrl, DeviceConfig { initial, ..Default::default() }, n);
    assert!(m >= n.min(board) - 1 && m > min, "{board} board, {host} host samples");
}

#[test]
fn standalone_lqr_balances_with_the_host_loops_exact_commands() {
    standalone_equals_the_host_loop(lqr(), State::new(0.0, 0.05, 0.0, 0.0), 10.0, 10);
    // And it balances: 10 s, the pendulum within 3 deg, no latch.
    let fw = CoreConfig { mode: Mode::Standalone(SafetyConfig::default()), ..CoreConfig::default() };
    let mut dev = Device::with_controller(DeviceConfig { firmware: fw, ..Default::default() }, lqr()).unwrap();
    dev.arm();
    let mut worst = 0f64;
    for _ in 0..500 {
        dev.advance();
        let _ = dev.sample();
        worst = worst.max(dev.state().alpha.abs());
    }
    assert!(worst < 3f64.to_radians() && dev.core().latched().is_none(), "{worst}");
}

#[test]
fn standalone_runs_the_exported_policy_const() {
    mod exported {
        include!("../../../tests/fixtures/sip_policy_weights_h16.rs");
    }
    let file =
        sip_policy::file::Network::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/fixtures/policy_h16.json"))
            .unwrap()
            .to_f32();
    // The const export and the weight file are the same policy, bit for bit.
    let obs = [0.01, 0.02, -0.1, 0.3];
    assert_eq!(exported::POLICY.mean_action(&obs).to_bits(), file.as_ref().mean_action(&obs).to_bits());
    standalone_equals_the_host_loop(
        NetController::new(exported::POLICY).unwrap(),
        State::new(0.0, 0.02, 0.0, 0.0),
        2.0,
        10,
    );
}

#[test]
fn link_mode_ignores_a_controller_and_standalone_ignores_commands() {
    let fw = CoreConfig { mode: Mode::Standalone(SafetyConfig::default()), ..CoreConfig::default() };
    let mut core = Core::new(fw, lqr()).unwrap();
    core.arm();
    assert_eq!(core.command(0, 3.0), CommandOutcome::Ignored);
    let mut link = Core::<HostControls>::link(fw).unwrap();
    assert_eq!(link.config().mode, Mode::Link);
    link.arm();
    assert_eq!(link.command(0, 3.0), CommandOutcome::Applied);
}

#[test]
fn every_firmware_setting_is_checked_by_name() {
    let d = CoreConfig::default;
    for (cfg, field) in [
        (CoreConfig { rate_hz: 0, ..d() }, "rate_hz"),
        (CoreConfig { watchdog_s: f64::NAN, ..d() }, "watchdog_s"),
        (CoreConfig { cart_limit_m: 0.5, ..d() }, "cart_limit_m"),
        (CoreConfig { angle_limit_rad: Some(-1.0), ..d() }, "angle_limit_rad"),
        (CoreConfig { protocol: 0, ..d() }, "protocol"),
        (CoreConfig { protocol: 3, ..d() }, "protocol"),
        (CoreConfig { pendulum: Pendulum::Double, protocol: 1, ..d() }, "protocol"),
        (
            CoreConfig {
                pendulum: Pendulum::Double,
                encoders: EstimatorConfig { joint_rad_per_count: 0.0, ..Default::default() },
                ..d()
            },
            "encoders.joint_rad_per_count",
        ),
        (
            CoreConfig { mode: Mode::Standalone(SafetyConfig { max_volts: 20.0, ..Default::default() }), ..d() },
            "safety.max_volts",
        ),
    ] {
        assert_eq!(cfg.validate().unwrap_err().field, field);
    }
}

/// A deeper network (weight file version 2) runs on the board from its Rust export (`static`
/// arrays behind a `NetRef`), through the same estimator and safety layer as the host.
#[test]
fn standalone_runs_a_deeper_networks_rust_export() {
    mod deep {
        include!("../../../tests/fixtures/sip_policy_weights_deep.rs");
    }
    // Random weights: it drives the pendulum over within a few samples, every one equal.
    let c = sip_control::NetController::new(deep::POLICY).unwrap();
    standalone_equals_the_host_loop(c, State::new(0.0, 0.02, 0.0, 0.0), 1.0, 5);
}

fn v1_hello() -> Hello {
    Hello { version: 1, rate_hz: 0, cart_m_per_count: 0.0, pendulum_rad_per_count: 0.0 }
}

/// The double pendulum's device: version 2's hello says it has the joint encoder, an old host's
/// version-1 hello is refused (it cannot run three encoders), its samples are `Sensor3` frames
/// (bytes pinned against the independent Python of docs/protocol.md), and its angle limit holds
/// for the upper link as for the lower.
#[test]
fn the_double_pendulums_device_announces_its_joint_encoder_and_sends_three() {
    let hex =
        |s: &str| (0..s.len()).step_by(2).map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap()).collect::<Vec<_>>();
    let cfg = CoreConfig { pendulum: Pendulum::Double, ..CoreConfig::default() };
    let mut core = Core::link(cfg).unwrap();
    let v2 = Message::Hello(Hello { version: PROTOCOL_VERSION, ..v1_hello() });
    let reply = core.on_message(v2).unwrap();
    assert_eq!(Frame::new(&reply).as_bytes(), hex("001207023208d4be37db0fc93adb0fc93a1ae100"));
    let Message::Hello2(h) = reply else { panic!("{reply:?}") };
    assert_eq!(h.pendulum(), Pendulum::Double);
    assert_eq!(
        core.on_message(Message::Hello(v1_hello())),
        Some(Message::Fault(sip_hil::protocol::Fault { code: FaultCode::Protocol, seq: 0 }))
    );
    assert_eq!(core.counters().protocol_errors, 1);
    core.on_message(Message::Arm);
    for k in 0..1234 {
        core.command(k, 0.0);
        core.end_period();
    }
    let t = core.sample3(-4396, 17, Some(-5), false, false);
    assert_eq!(Frame::new(&t.sample).as_bytes(), hex("000f08d209c0ace20bd7442209017df800"));
    assert_eq!(t.fault, None);
    // The upper link 40 deg from upright while the lower one is upright: past the device's
    // 30 deg, latched.
    let per = cfg.encoders.joint_rad_per_count;
    let t = core.sample3(0, 0, Some((40f64.to_radians() / per).round() as i32), false, false);
    assert_eq!(t.fault.map(|f| f.code), Some(FaultCode::SoftLimit));
    assert_ne!(sample_of(&t.sample).unwrap().status & status::LATCHED, 0);
    // The lower link at +25 deg and the upper one at -25 deg relative to it (in line with the
    // vertical): both within the limit.
    let mut core = Core::link(cfg).unwrap();
    core.arm();
    let a = (25f64.to_radians() / per).round() as i32;
    assert_eq!(core.sample3(0, a, Some(-a), false, false).fault, None);
}

/// A device of before the double pendulum (`protocol: 1`) refuses version 2's hello, which
/// makes the host greet it again in version 1.
#[test]
fn an_old_device_refuses_version_2_and_answers_version_1() {
    let mut core = Core::link(CoreConfig { protocol: 1, ..CoreConfig::default() }).unwrap();
    let v2 = Message::Hello(Hello { version: PROTOCOL_VERSION, ..v1_hello() });
    assert!(matches!(core.on_message(v2), Some(Message::Fault(f)) if f.code == FaultCode::Protocol));
    assert!(matches!(core.on_message(Message::Hello(v1_hello())), Some(Message::Hello(h)) if h.version == 1));
    core.arm();
    assert!(matches!(core.sample(1, 2, false, false).sample, Message::Sensor(_)));
}

/// A board without a joint encoder under the double pendulum's firmware is a missing
/// peripheral: latched `Internal`, 0 V, never a sample read as the links in line.
#[test]
fn the_double_pendulums_firmware_on_a_board_without_a_joint_encoder_latches() {
    struct TwoEncoders;
    impl Board for TwoEncoders {
        fn positions(&mut self) -> (i32, i32, bool) {
            (0, 0, false)
        }
        fn limit_switch(&mut self) -> bool {
            false
        }
        fn drive(&mut self, _: f32) -> Result<(), MotorFault> {
            Ok(())
        }
    }
    let mut core = Core::link(CoreConfig { pendulum: Pendulum::Double, ..CoreConfig::default() }).unwrap();
    core.arm();
    let t = core.take_sample(&mut TwoEncoders);
    assert_eq!(t.fault.map(|f| f.code), Some(FaultCode::Internal));
    assert_eq!(core.latched(), Some(FaultCode::Internal));
    assert_eq!(core.volts(), 0.0);
}

/// The simulated double pendulum's board: the joint encoder reads the upper link relative to
/// the lower (quantised to its counts), the pivot the lower link, the cart the cart.
#[test]
fn the_simulated_double_pendulum_reads_its_three_encoders() {
    let initial = DipState { x: 0.01, alpha1: 0.03, alpha2: -0.02, ..DipState::default() };
    let mut d =
        armed(DeviceConfig { double: Some(DoubleRig { initial, ..DoubleRig::default() }), ..DeviceConfig::default() });
    assert_eq!(d.double_state(), Some(initial));
    let enc = d.core().config().encoders;
    let Message::Sensor3(s) = d.sample().sample else { panic!("a double pendulum's sample is Sensor3") };
    assert_eq!(s.cart, (0.01 / enc.cart_m_per_count).round() as i32);
    assert_eq!(s.pendulum, (0.03 / enc.pendulum_rad_per_count).round() as i32);
    assert_eq!(s.joint, (-0.05 / enc.joint_rad_per_count).round() as i32);
    // Unpowered, it falls and the device's own limit latches it.
    let mut latched = false;
    for _ in 0..200 {
        d.advance();
        latched |= d.sample().fault.is_some_and(|f| f.code == FaultCode::SoftLimit);
    }
    assert!(latched, "{:?}", d.double_state());
}

/// [`standalone_matches_the_host_loop`] on the double pendulum from `initial` for up to `n`
/// samples: how many were compared.
fn double_standalone_equals_the_host_loop<C: sip_control::Controller<6> + Clone>(
    ctrl: C,
    initial: DipState,
    n: usize,
) -> usize {
    let double = Some(DoubleRig { initial, ..DoubleRig::default() });
    standalone_matches_the_host_loop(ctrl, DeviceConfig { double, ..Default::default() }, n).2
}

/// The double pendulum's board runs its own 6-state controller (standalone) through the same
/// estimator and safety layer as the host loop: from the same start its `Telemetry3` frames are
/// the host loop's log, bit for bit, and it balances; so does the exported `const` of a
/// double-pendulum network (`sip export --format rust`) until the limit stops it. A controller
/// of the other pendulum's state length is refused by name.
#[test]
fn the_double_pendulums_board_runs_its_own_controller_as_the_host_would() {
    let lqr6 = Lqr::dip(
        &sip_dynamics::dip::DipParams::default(),
        &LqrWeights::DIP,
        LqrDesign::Discrete { dt: SamplePeriod::PAPER },
    )
    .unwrap();
    let initial = DipState { alpha1: 0.03, alpha2: -0.02, ..DipState::default() };
    assert_eq!(double_standalone_equals_the_host_loop(lqr6, initial, 500), 500);
    let double = Some(DoubleRig { initial, ..DoubleRig::default() });
    let fw = CoreConfig { mode: Mode::Standalone(SafetyConfig::default()), ..CoreConfig::default() };
    let mut dev = Device::with_controller(DeviceConfig { double, firmware: fw, ..Default::default() }, lqr6).unwrap();
    dev.arm();
    for _ in 0..500 {
        dev.advance();
        let _ = dev.sample();
    }
    assert!(dev.core().latched().is_none());
    let s = dev.double_state().unwrap();
    assert!(s.alpha1.abs() < 0.01 && s.alpha2.abs() < 0.01, "{s:?}");
    // The exported network of tests/fixtures/policy_dip.json (an untrained 6-8-2 network: it
    // does not balance, and the comparison runs until a limit stops both).
    mod exported {
        include!("../../../tests/fixtures/sip_policy_weights_dip.rs");
    }
    let m = double_standalone_equals_the_host_loop(NetController::new(exported::POLICY).unwrap(), initial, 200);
    assert!(m > 5, "{m} samples");
    // A single pendulum's controller on the double pendulum's board, and back.
    let e = Device::with_controller(DeviceConfig { double, firmware: fw, ..Default::default() }, lqr()).unwrap_err();
    assert!(e.to_string().contains("pendulum"), "{e}");
    assert!(Core::new(CoreConfig { pendulum: Pendulum::Double, ..fw }, lqr()).is_err());
    assert!(Core::new(fw, lqr6).is_err());
}
