//! The scenarios of `sip eval`, each statistic on a case with a known answer.

use sip_control::{Controller, Lqr, LqrDesign, LqrWeights};
use sip_dynamics::{EnvConfig, Params, SamplePeriod};
use sip_train::evaluate::{Scenario, ScenarioReport, ScenarioSettings, run_scenario};

fn lqr() -> Lqr {
    Lqr::new(&Params::default(), &LqrWeights::QUANSER, LqrDesign::Discrete { dt: SamplePeriod::PAPER }).unwrap()
}

fn run<C: Controller>(c: &mut C, s: Scenario, settings: &ScenarioSettings) -> ScenarioReport {
    run_scenario(c, &EnvConfig::default(), s, settings, None, &|| false).unwrap()
}

fn zero() -> impl FnMut(&[f64; 4]) -> f64 {
    |_: &[f64; 4]| 0.0
}

#[test]
fn a_zero_controller_fails_nominal_within_a_second_and_lqr_survives_everything() {
    let set = ScenarioSettings::default();
    let z = run(&mut zero(), Scenario::Nominal, &set);
    assert_eq!((z.episodes, z.survived, z.survival_rate), (20, 0, 0.0));
    assert!(z.mean_survival_s < 1.0, "{}", z.mean_survival_s);
    assert_eq!((z.rms_volts, z.max_abs_volts, z.saturated_fraction), (0.0, 0.0, 0.0));
    // Failing means the true angle passed 12 deg (or the cart left the track).
    assert!(z.max_abs_alpha_deg > 12.0);
    for s in [Scenario::Nominal, Scenario::Long, Scenario::Tap, Scenario::Noise, Scenario::Play, Scenario::Mismatch] {
        let r = run(&mut lqr(), s, &set);
        assert_eq!(r.survived, 20, "{s:?}");
        assert_eq!(r.mean_survival_s, s.seconds());
        assert!(r.max_abs_alpha_deg < 5.0 && r.rms_x_m < 0.05, "{s:?}: {r:?}");
    }
}

#[test]
fn a_bang_controller_is_saturated_all_the_time() {
    let r = run(&mut |_: &[f64; 4]| 25.0, Scenario::Nominal, &ScenarioSettings::default());
    assert_eq!(r.saturated_fraction, 1.0);
    assert_eq!(r.max_abs_volts, 10.0);
    assert!((r.rms_volts - 10.0).abs() < 1e-12);
    assert_eq!(r.survived, 0);
}

#[test]
fn common_random_numbers_make_scenarios_comparable() {
    let set = ScenarioSettings::default();
    let nominal = run(&mut zero(), Scenario::Nominal, &set);
    // The zero controller never lasts 10 s, so the long run fails identically.
    let long = run(&mut zero(), Scenario::Long, &set);
    assert_eq!(long.mean_survival_s, nominal.mean_survival_s);
    assert_eq!(long.max_abs_alpha_deg, nominal.max_abs_alpha_deg);
    // No mismatch: the same plant, the same episodes.
    let same = ScenarioSettings { mismatch_lp: 1.0, mismatch_m: 1.0, ..set };
    let m = run(&mut zero(), Scenario::Mismatch, &same);
    assert_eq!(
        (m.mean_survival_s, m.rms_x_m, m.max_abs_alpha_deg),
        (nominal.mean_survival_s, nominal.rms_x_m, nominal.max_abs_alpha_deg)
    );
    // A command inside the motor's dead-band moves nothing: exactly the zero controller's runs.
    let p = run(&mut |_: &[f64; 4]| 0.4, Scenario::Play, &set);
    assert_eq!((p.mean_survival_s, p.rms_x_m), (nominal.mean_survival_s, nominal.rms_x_m));
    assert_eq!(p.max_abs_volts, 0.4);
    // A real mismatch changes the outcome.
    let m = run(&mut zero(), Scenario::Mismatch, &set);
    assert_ne!(m.mean_survival_s, nominal.mean_survival_s);
}

#[test]
fn settling_time_after_the_tap() {
    // No tap: LQR has long settled by 10 s, so it settles "immediately".
    let calm = ScenarioSettings { tap_alpha_dot: 0.0, ..Default::default() };
    let r = run(&mut lqr(), Scenario::Tap, &calm);
    assert_eq!((r.settle_s, r.settled), (Some(0.0), Some(20)));
    // A 0.5 rad/s tap: out of the 1 deg band for a while, back in well before the end.
    let r = run(&mut lqr(), Scenario::Tap, &ScenarioSettings::default());
    let s = r.settle_s.unwrap();
    assert!(r.settled == Some(20) && s > 0.1 && s < 5.0, "{r:?}");
    // A chattering controller never settles into a 0.001 deg band.
    let narrow = ScenarioSettings { settle_band_deg: 1e-3, ..Default::default() };
    let mut noisy = {
        let mut k = lqr();
        let mut n = 0u32;
        move |o: &[f64; 4]| {
            n += 1;
            k.control(o) + if n.is_multiple_of(2) { 3.0 } else { -3.0 }
        }
    };
    let r = run(&mut noisy, Scenario::Tap, &narrow);
    assert_eq!((r.survived, r.settled, r.settle_s), (20, Some(0), None));
}

#[test]
fn sensor_noise_reaches_the_controller_but_not_the_statistics() {
    let set = ScenarioSettings::default();
    let clean = run(&mut lqr(), Scenario::Nominal, &set);
    let noisy = run(&mut lqr(), Scenario::Noise, &set);
    // Noise (through the derivative filter) makes the commands busier...
    assert!(noisy.rms_volts > 3.0 * clean.rms_volts, "{} vs {}", noisy.rms_volts, clean.rms_volts);
    // ...while the statistics use the true state: the pendulum stays within a few degrees.
    assert!(noisy.max_abs_alpha_deg < 5.0);
}

#[test]
fn sensing_is_the_noise_scenarios_encoders_with_the_delay_scenarios_late_command() {
    let set = ScenarioSettings::default();
    let base = EnvConfig::default();
    let of = |s| set.env_config(&base, s);
    let (noise, delay, sensing) = (of(Scenario::Noise), of(Scenario::Delay), of(Scenario::Sensing));
    assert_eq!(sensing, EnvConfig { action_delay: delay.action_delay, ..noise });
    assert!(sensing.action_delay == 1 && !sensing.sensor.is_identity() && noise.action_delay == 0);
    // The LQR balances through both, its commands busier than under either alone.
    let r = run(&mut lqr(), Scenario::Sensing, &set);
    assert_eq!((r.scenario.as_str(), r.survived, r.seconds), ("sensing", 20, 30.0));
    for s in [Scenario::Noise, Scenario::Delay] {
        let one = run(&mut lqr(), s, &set);
        assert!(r.rms_volts > one.rms_volts, "{s:?}: {} vs {}", r.rms_volts, one.rms_volts);
    }
    // It is reported beside the verdict, which judges noise and delay one by one and in `rig`.
    assert!(!Scenario::Sensing.in_verdict() && Scenario::Noise.in_verdict() && Scenario::Delay.in_verdict());
}

#[test]
fn region_of_attraction() {
    let set = ScenarioSettings::default();
    let r = run(&mut lqr(), Scenario::Region, &set).region.unwrap();
    // docs/reference.md (the IP02's LQR): with +-10 V an LQR recovers any angle inside +-12 deg
    // from rest; the real limit is the initial rate, about 1.4-1.7 rad/s.
    assert!(r.max_alpha0_deg >= 11.5, "{r:?}");
    assert!((1.4..=1.7).contains(&r.max_alpha_dot0_rad_s), "{r:?}");
    let z = run(&mut zero(), Scenario::Region, &set).region.unwrap();
    assert_eq!((z.max_alpha0_deg, z.max_alpha_dot0_rad_s), (0.0, 0.0));
}

#[test]
fn bad_settings_are_named() {
    let c = &mut zero();
    for (set, field) in [
        (ScenarioSettings { episodes: 0, ..Default::default() }, "episodes"),
        (ScenarioSettings { tap_alpha_dot: f64::NAN, ..Default::default() }, "tap"),
        (ScenarioSettings { play_volts: -1.0, ..Default::default() }, "play"),
        (ScenarioSettings { mismatch_lp: 0.0, ..Default::default() }, "mismatch_lp"),
        (ScenarioSettings { mismatch_upper: f64::INFINITY, ..Default::default() }, "mismatch_upper"),
        (ScenarioSettings { region_step_deg: 0.05, ..Default::default() }, "region_step_deg"),
    ] {
        let e = run_scenario(c, &EnvConfig::default(), Scenario::Nominal, &set, None, &|| false).unwrap_err();
        assert!(e.to_string().contains(field), "{e}");
    }
    assert_eq!(Scenario::from_name("tap"), Some(Scenario::Tap));
    assert_eq!(Scenario::from_name("nope"), None);
    assert!(Scenario::ALL.iter().all(|s| Scenario::from_name(s.name()) == Some(*s)));
}

#[test]
fn an_interrupted_scenario_says_so_and_counts_only_what_ran() {
    let mut calls = 0u32;
    let stop = std::cell::Cell::new(false);
    let mut c = |o: &[f64; 4]| {
        calls += 1;
        if calls == 1200 {
            stop.set(true);
        }
        lqr().control(o)
    };
    let r =
        run_scenario(&mut c, &EnvConfig::default(), Scenario::Long, &ScenarioSettings::default(), None, &|| stop.get())
            .unwrap();
    assert!(!r.complete);
    assert_eq!(r.episodes, 0, "the one episode in progress was cut short and is not counted: {r:?}");
    let r = run(&mut lqr(), Scenario::Nominal, &ScenarioSettings::default());
    assert!(r.complete);
}
