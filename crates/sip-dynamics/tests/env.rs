//! Environment semantics: reset, termination, truncation, clipping, errors, seeding, BatchEnv
//! equivalence, sensor and disturbance models.

#![allow(clippy::field_reassign_with_default)]

use sip_dynamics::*;

fn volts_for(k: usize, i: usize) -> f64 {
    // Deterministic, partly saturating, different per environment.
    14.0 * libm::sin(0.31 * k as f64 + 0.7 * i as f64) + 0.5 * (i % 3) as f64
}

#[test]
fn reset_is_seeded_and_in_range() {
    let cfg = EnvConfig::default();
    let mut a = Env::new(cfg, 7).unwrap();
    let mut b = Env::new(cfg, 7).unwrap();
    assert_eq!(a.observation(), b.observation());
    let o1 = a.reset(Some(123));
    let o2 = b.reset(Some(123));
    assert_eq!(o1, o2);
    let o3 = a.reset(None);
    assert_ne!(o1, o3, "reset(None) continues the stream");
    for k in 0..1000 {
        let o = a.reset(None).to_array();
        assert!(o.iter().all(|v| (-0.05..0.05).contains(v)), "reset {k} out of range: {o:?}");
    }
    let mut c = Env::new(cfg, 8).unwrap();
    assert_ne!(c.reset(Some(1)), a.reset(Some(2)));
}

#[test]
fn zero_voltage_falls_within_a_second_and_reward_is_one_per_surviving_step() {
    let mut env = Env::new(EnvConfig::default(), 0).unwrap();
    env.reset_to(State::new(0.0, 0.05, 0.0, 0.0)).unwrap();
    let mut total = 0.0;
    let mut last = None;
    for _ in 0..100 {
        let s = env.step(0.0).unwrap();
        total += s.reward;
        if s.terminated {
            last = Some(s);
            break;
        }
        assert_eq!(s.reward, 1.0);
    }
    let last = last.expect("upright pendulum with 0 V must fall");
    assert_eq!(last.reward, 0.0);
    assert!(!last.truncated);
    assert!(last.state.alpha.abs() > ALPHA_LIMIT_12_DEG);
    assert_eq!(total, (env.steps() - 1) as f64);
    assert!(env.time() < 1.0, "fell after {} s", env.time());
    assert_eq!(env.step(0.0), Err(Error::EpisodeOver));
}

#[test]
fn truncation_at_max_steps_and_cart_limit() {
    // Pendulum hanging near-still below the cart never fails on alpha only if limits allow:
    // use a huge alpha limit and drive the cart to the track end.
    let cfg =
        EnvConfig { alpha_limit: 10.0, max_steps: 50, reset_low: [0.0; 4], reset_high: [0.0; 4], ..Default::default() };
    let mut env = Env::new(cfg, 0).unwrap();
    let mut n = 0;
    loop {
        let s = env.step(0.0).unwrap();
        n += 1;
        if s.terminated || s.truncated {
            assert!(s.truncated && !s.terminated, "{s:?}");
            break;
        }
    }
    assert_eq!(n, 50);
    let mut env = Env::new(EnvConfig { alpha_limit: 10.0, ..Default::default() }, 0).unwrap();
    env.reset_to(State::default()).unwrap();
    let end = loop {
        let s = env.step(10.0).unwrap();
        if s.terminated {
            break s;
        }
    };
    assert!(end.state.x > 0.4);
}

#[test]
fn voltage_is_clipped_and_non_finite_voltage_is_rejected_without_change() {
    let mut env = Env::new(EnvConfig::default(), 3).unwrap();
    let mut twin = env.clone();
    let s = env.step(25.0).unwrap();
    let t = twin.step(10.0).unwrap();
    assert_eq!(s.voltage, 10.0);
    assert_eq!(s.state, t.state);
    let before = (env.state(), env.steps(), env.observation());
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        assert_eq!(env.step(bad), Err(Error::NonFiniteVoltage));
    }
    assert_eq!(before, (env.state(), env.steps(), env.observation()));
    // The generator did not advance either: the next steps match an untouched copy.
    let mut copy = env.clone();
    assert_eq!(env.step(-3.0), copy.step(-3.0));
    assert_eq!(env.reset(None), copy.reset(None));
}

#[test]
fn invalid_params_and_config_name_the_field() {
    for (name, bad) in [("lp", 0.0), ("m", -1.0), ("rm", f64::NAN), ("bp", -0.1), ("g", f64::INFINITY)] {
        let mut p = Params::default();
        p.set(name, bad).unwrap();
        assert_eq!(
            p.validate(),
            Err(Error::InvalidParameter { field: PARAM_NAMES.iter().find(|n| **n == name).unwrap() })
        );
        let msg = p.validate().unwrap_err().to_string();
        assert!(msg.contains(&format!("`{name}`")), "{msg}");
        assert!(Env::new(EnvConfig { params: p, ..Default::default() }, 0).is_err());
    }
    // Zero damping and back-EMF are allowed (the frictionless plant).
    Params::frictionless().validate().unwrap();
    assert_eq!(Params::default().set("nope", 1.0), Err(Error::UnknownParameter));
    let bad = |cfg: EnvConfig| Env::new(cfg, 0).unwrap_err();
    // A period outside [1e-6, 1] s cannot be made, so no environment can run at one.
    assert!(matches!(SamplePeriod::from_seconds(0.0), Err(Error::InvalidConfig { field: "dt", .. })));
    assert!(matches!(
        bad(EnvConfig { voltage_limit: f64::NAN, ..Default::default() }),
        Error::InvalidConfig { field: "voltage_limit", .. }
    ));
    assert!(matches!(
        bad(EnvConfig { reset_high: [0.5, 0.0, 0.0, 0.0], ..Default::default() }),
        Error::InvalidConfig { .. }
    ));
    assert!(matches!(
        bad(EnvConfig { reset_low: [0.1, 0.0, 0.0, 0.0], reset_high: [0.0; 4], ..Default::default() }),
        Error::InvalidConfig { .. }
    ));
    let mut cfg = EnvConfig::default();
    cfg.sensor.noise_std[1] = -1.0;
    assert!(matches!(bad(cfg), Error::InvalidConfig { field: "sensor.noise_std", .. }));
    let mut env = Env::new(EnvConfig::default(), 0).unwrap();
    assert_eq!(env.reset_to(State::new(f64::NAN, 0.0, 0.0, 0.0)), Err(Error::NonFiniteState));
    assert!(BatchEnv::new(EnvConfig::default(), 0, 0).is_err());
}

/// Run N scalar Envs the way BatchEnv documents (seed + i, reset(None) after each episode) and
/// compare every output bit for bit.
fn check_batch_matches_scalar(cfg: EnvConfig, n: usize, steps: usize) {
    let seed = 1_000;
    let mut batch = BatchEnv::new(cfg, n, seed).unwrap();
    let mut envs: Vec<Env> = (0..n).map(|i| Env::new(cfg, seed + i as u64).unwrap()).collect();
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    let mut resets = 0;
    for k in 0..steps {
        let volts: Vec<f64> = (0..n).map(|i| volts_for(k, i)).collect();
        batch.step(&volts).unwrap();
        for (i, env) in envs.iter_mut().enumerate() {
            let s = env.step(volts[i]).unwrap();
            let ctx = format!("step {k}, env {i}");
            assert_eq!(batch.rewards()[i].to_bits(), s.reward.to_bits(), "{ctx}");
            assert_eq!(batch.terminated()[i], s.terminated, "{ctx}");
            assert_eq!(batch.truncated()[i], s.truncated, "{ctx}");
            assert_eq!(batch.voltages()[i].to_bits(), s.voltage.to_bits(), "{ctx}");
            let row = |v: &[f64]| bits(&v[4 * i..4 * i + 4]);
            if s.terminated || s.truncated {
                resets += 1;
                assert_eq!(row(batch.final_observations()), bits(&s.obs.to_array()), "{ctx} final obs");
                assert_eq!(row(batch.final_states()), bits(&s.state.to_array()), "{ctx} final state");
                let first = env.reset(None);
                assert_eq!(row(batch.observations()), bits(&first.to_array()), "{ctx} reset obs");
            } else {
                assert_eq!(row(batch.observations()), bits(&s.obs.to_array()), "{ctx} obs");
            }
            assert_eq!(bits(&batch.state(i).to_array()), bits(&env.state().to_array()), "{ctx} state");
        }
    }
    assert!(resets > n, "the test must exercise autoreset ({resets} resets)");
}

#[test]
fn batch_env_is_bit_equal_to_scalar_envs_nominal() {
    for integrator in Integrator::ALL {
        check_batch_matches_scalar(EnvConfig { integrator, max_steps: 60, ..Default::default() }, 7, 400);
    }
}

/// Every vector unit `sip_dynamics::isa` can select on this CPU gives the scalar `Env`'s bits:
/// 37 environments (whole vectors and a remainder at every width) and 165 (two whole blocks of
/// the nominal kernel and a part block), every integrator.
#[test]
fn batch_env_is_bit_equal_to_scalar_envs_on_every_vector_unit() {
    use sip_dynamics::isa::{self, Isa};
    let widest = Isa::detected();
    for unit in Isa::ALL.into_iter().filter(|u| *u <= widest) {
        assert_eq!(isa::set_limit(Some(unit)), unit);
        assert_eq!(isa::active(), unit);
        for integrator in Integrator::ALL {
            for n in [37, 165] {
                check_batch_matches_scalar(EnvConfig { integrator, max_steps: 60, ..Default::default() }, n, 200);
            }
        }
    }
    // A limit wider than the CPU runs is the CPU's widest; none is the CPU's widest.
    assert_eq!(isa::set_limit(Some(Isa::Avx512)), widest);
    assert_eq!(isa::set_limit(None), widest);
}

#[test]
fn batch_env_is_bit_equal_to_scalar_envs_with_dry_friction() {
    let params = Params { fc: 0.9, fs: 1.2, tc: 0.002, ..Params::default() };
    for integrator in Integrator::ALL {
        let cfg = EnvConfig { params, integrator, max_steps: 60, ..Default::default() };
        assert!(!cfg.is_nominal(), "dry friction leaves the smooth fast path");
        check_batch_matches_scalar(cfg, 7, 400);
    }
    // Friction drawn per episode.
    let mut cfg = EnvConfig { params, max_steps: 60, ..Default::default() };
    cfg.randomization = Randomization::default().with("fc", 0.5, 1.5).unwrap().with("tc", 0.0001, 2.0).unwrap();
    check_batch_matches_scalar(cfg, 5, 300);
}

#[test]
fn batch_env_is_bit_equal_to_scalar_envs_with_models() {
    let mut cfg = EnvConfig { max_steps: 80, ..Default::default() };
    cfg.sensor = SensorConfig::realistic([1e-4, 2e-4]);
    cfg.sensor.noise_std[2] = 0.01;
    cfg.disturbance = DisturbanceConfig {
        tap: Some(Tap::Pendulum { time: 0.2, delta_alpha_dot: 0.4 }),
        random_taps: None,
        play: 0.3,
        voltage_noise_std: 0.2,
        period_jitter: 0.1,
    };
    cfg.randomization = Randomization::default().with("lp", 0.9, 1.1).unwrap().with("m", 0.8, 1.2).unwrap();
    check_batch_matches_scalar(cfg, 5, 300);
    cfg.disturbance.tap = Some(Tap::Cart { time: 0.1, force: 3.0, duration: 0.06 });
    cfg.sensor.velocity = VelocityEstimate::True;
    check_batch_matches_scalar(cfg, 5, 300);
    // The rig's imperfections for robust training: a delay line, random taps, per-episode play
    // and linked motor constants.
    cfg.action_delay = 2;
    cfg.disturbance.random_taps = Some(RandomTaps { rate_hz: 2.0, max_delta_alpha_dot: 0.6 });
    cfg.randomization.play_volts = (0.0, 1.0);
    cfg.randomization = cfg.randomization.with("kt", 0.8, 1.2).unwrap();
    cfg.randomization.link_km_kt = true;
    cfg.sensor = SensorConfig::realistic([0.0, 0.0]);
    check_batch_matches_scalar(cfg, 5, 300);
}

#[test]
fn the_delay_line_applies_each_command_whole_samples_later() {
    let base = EnvConfig { reset_low: [0.0; 4], reset_high: [0.0; 4], ..Default::default() };
    let volts = [3.0, -2.0, 7.5, 15.0, 0.5, -1.0, 2.0];
    for delay in [0u32, 1, 3] {
        let mut env = Env::new(EnvConfig { action_delay: delay, ..base }, 0).unwrap();
        let mut reference = Env::new(base, 0).unwrap();
        for (k, &v) in volts.iter().enumerate() {
            let s = env.step(v).unwrap();
            // The motor gets the command of `delay` steps ago (0 V before the first), clipped.
            let expect = if k < delay as usize { 0.0 } else { volts[k - delay as usize].clamp(-10.0, 10.0) };
            assert_eq!(s.voltage, expect, "delay {delay}, step {k}");
            assert_eq!(s.state, reference.step(expect).unwrap().state, "same plant as the undelayed voltage");
        }
        // A reset empties the delay line.
        env.reset_to(State::default()).unwrap();
        assert_eq!(env.step(9.0).unwrap().voltage, if delay == 0 { 9.0 } else { 0.0 });
    }
    assert!(Env::new(EnvConfig { action_delay: MAX_ACTION_DELAY + 1, ..base }, 0).is_err());
}

#[test]
fn random_taps_arrive_at_their_rate_and_within_their_bound() {
    use rand::SeedableRng;
    let taps = RandomTaps { rate_hz: 0.25, max_delta_alpha_dot: 0.8 };
    let mut rng = SipRng::seed_from_u64(3);
    let n = 200_000;
    let jumps: Vec<f64> = (0..n).map(|_| taps.draw(0.02, &mut rng)).filter(|v| *v != 0.0).collect();
    // Expected 0.25 * 0.02 * 200000 = 1000 taps; Poisson sd ~32.
    assert!((880..=1120).contains(&jumps.len()), "{}", jumps.len());
    assert!(jumps.iter().all(|v| v.abs() <= 0.8));
    let mean_abs = jumps.iter().map(|v| v.abs()).sum::<f64>() / jumps.len() as f64;
    assert!((mean_abs - 0.4).abs() < 0.03, "uniform in [-0.8, 0.8]: mean |v| 0.4, got {mean_abs}");
    let bad = |t: RandomTaps| {
        let cfg = EnvConfig {
            disturbance: DisturbanceConfig { random_taps: Some(t), ..Default::default() },
            ..Default::default()
        };
        Env::new(cfg, 0).is_err()
    };
    assert!(bad(RandomTaps { rate_hz: -1.0, max_delta_alpha_dot: 0.5 }));
    assert!(bad(RandomTaps { rate_hz: 100.0, max_delta_alpha_dot: 0.5 }));
    assert!(bad(RandomTaps { rate_hz: 1.0, max_delta_alpha_dot: f64::NAN }));
}

#[test]
fn linked_motor_constants_and_episode_play_are_drawn_per_episode() {
    use rand::SeedableRng;
    let r = Randomization { link_km_kt: true, play_volts: (0.2, 0.9), ..Randomization::default() }
        .with("kt", 0.7, 1.3)
        .unwrap()
        .with("km", 5.0, 6.0) // unused when linked
        .unwrap();
    let nominal = Params::default();
    let mut rng = SipRng::seed_from_u64(1);
    for _ in 0..200 {
        let (p, play) = r.sample_episode(&nominal, 0.0, &mut rng);
        let f = p.kt / nominal.kt;
        assert!((0.7..=1.3).contains(&f));
        assert_eq!(p.km / nominal.km, f, "km moves with kt");
        assert!((0.2..=0.9).contains(&play));
    }
    // The episode's draw is what the environment runs.
    let cfg = EnvConfig { randomization: r, ..Default::default() };
    let mut env = Env::new(cfg, 4).unwrap();
    let mut twin = SipRng::seed_from_u64(4);
    let (p, play) = r.sample_episode(&nominal, 0.0, &mut twin);
    assert_eq!((*env.params(), env.play()), (p, play));
    env.reset(None);
    assert_ne!(env.play(), play, "a new episode draws again");
}

#[test]
fn batch_seeding_is_reproducible_and_rejects_bad_input_without_change() {
    let cfg = EnvConfig::default();
    let mut a = BatchEnv::new(cfg, 16, 42).unwrap();
    let mut b = BatchEnv::new(cfg, 16, 42).unwrap();
    let volts = vec![1.0; 16];
    for _ in 0..50 {
        a.step(&volts).unwrap();
        b.step(&volts).unwrap();
    }
    assert_eq!(a.observations(), b.observations());
    a.reset(Some(9));
    b.reset(Some(9));
    assert_eq!(a.observations(), b.observations());
    let first = Env::new(cfg, 9 + 3).unwrap().observation().to_array();
    assert_eq!(&a.observations()[12..16], &first);
    let snapshot = a.observations().to_vec();
    assert_eq!(a.step(&[0.0; 3]), Err(Error::LengthMismatch));
    // Every non-finite value at every position (the check runs over whole vectors of voltages).
    for value in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        for k in 0..16 {
            let mut bad = vec![1e300; 16];
            bad[k] = value;
            assert_eq!(a.step(&bad), Err(Error::NonFiniteVoltage), "{value} at {k}");
        }
    }
    assert_eq!(a.observations(), &snapshot[..]);
}

#[test]
fn quantised_observations_lie_on_the_encoder_grid() {
    let mut cfg = EnvConfig::default();
    cfg.sensor.quantize = true;
    let mut env = Env::new(cfg, 5).unwrap();
    for k in 0..200 {
        let s = env.step(2.0 * libm::sin(k as f64 * 0.2)).unwrap();
        if s.terminated || s.truncated {
            env.reset(None);
            continue;
        }
        let cx = s.obs.x / sensor::CART_M_PER_COUNT;
        let ca = s.obs.alpha / sensor::PENDULUM_RAD_PER_COUNT;
        assert!((cx - cx.round()).abs() < 1e-6 && (ca - ca.round()).abs() < 1e-6, "{:?}", s.obs);
        assert!((s.obs.x - s.state.x).abs() <= 0.5 * sensor::CART_M_PER_COUNT + 1e-15);
        assert!((s.obs.alpha - s.state.alpha).abs() <= 0.5 * sensor::PENDULUM_RAD_PER_COUNT + 1e-15);
        assert_eq!(s.obs.x_dot, s.state.x_dot);
    }
}

#[test]
fn tustin_derivative_filter_has_unit_gain_on_a_ramp_and_zoh_would_not() {
    let (h, wc) = (0.02, 50.0);
    let (a, b) = sensor::tustin_derivative(wc, h);
    assert!((a - 1.0 / 3.0).abs() < 1e-15 && (b - 100.0 / 3.0).abs() < 1e-12);
    // Ramp p = v t: the steady-state estimate must equal v.
    let v = 0.37;
    let (mut y, mut prev) = (0.0, 0.0);
    for k in 1..200 {
        let p = v * k as f64 * h;
        y = a * y + b * (p - prev);
        prev = p;
    }
    assert!((y - v).abs() < 1e-12, "Tustin ramp gain: {}", y / v);
    // The zero-order-hold discretisation y_k = e^{-wc h} y + wc (p_k - p_{k-1}) overstates it.
    let az = libm::exp(-wc * h);
    let zoh_gain = wc * h / (1.0 - az);
    assert!((zoh_gain - 1.58).abs() < 0.01, "ZOH gain {zoh_gain}");
}

#[test]
fn filtered_velocity_tracks_the_true_velocity() {
    let mut cfg = EnvConfig { max_steps: 0, x_limit: 10.0, alpha_limit: 10.0, ..Default::default() };
    cfg.sensor.velocity = VelocityEstimate::Filtered { cutoff_rad_s: 50.0 };
    let mut env = Env::new(cfg, 1).unwrap();
    // From hanging at rest, a slow voltage sine moves the cart smoothly (well below the 50 rad/s
    // corner): the estimate must follow the true velocity closely.
    env.reset_to(State::new(0.0, core::f64::consts::PI, 0.0, 0.0)).unwrap();
    let (mut err2, mut ref2) = (0.0, 0.0);
    for k in 0..300 {
        let s = env.step(3.0 * libm::sin(0.02 * k as f64 * 2.0)).unwrap();
        if k >= 20 {
            err2 += (s.obs.x_dot - s.state.x_dot).powi(2);
            ref2 += s.state.x_dot.powi(2);
        }
    }
    let rel = (err2 / ref2).sqrt();
    assert!(rel < 0.1, "relative RMS error of the filtered velocity: {rel}");
}

#[test]
fn taps_play_and_randomisation_do_what_they_say() {
    // Pendulum tap: at the step starting at t = 0.1 s the angular velocity jumps.
    let mut cfg = EnvConfig { reset_low: [0.0; 4], reset_high: [0.0; 4], ..Default::default() };
    cfg.disturbance.tap = Some(Tap::Pendulum { time: 0.1, delta_alpha_dot: 0.5 });
    let mut tapped = Env::new(cfg, 0).unwrap();
    let mut plain = Env::new(EnvConfig { disturbance: DisturbanceConfig::default(), ..cfg }, 0).unwrap();
    for k in 0..10 {
        let (a, b) = (tapped.step(0.0).unwrap(), plain.step(0.0).unwrap());
        if k < 5 {
            assert_eq!(a.state, b.state, "before the tap (step {k})");
        } else {
            assert!(a.state.alpha_dot > b.state.alpha_dot + 0.4, "after the tap (step {k})");
        }
    }
    // Cart tap: force during [0.1, 0.16) s = exactly 3 steps at 50 Hz.
    let tap = Tap::Cart { time: 0.1, force: 2.0, duration: 0.06 };
    let active: Vec<u32> = (0..20).filter(|&k| tap.force_at(k, 0.02) != 0.0).collect();
    assert_eq!(active, vec![5, 6, 7]);
    // Play: voltages inside the dead band do nothing.
    cfg.disturbance = DisturbanceConfig { play: 1.0, ..Default::default() };
    let mut playing = Env::new(cfg, 0).unwrap();
    let mut idle = Env::new(EnvConfig { disturbance: DisturbanceConfig::default(), ..cfg }, 0).unwrap();
    for _ in 0..5 {
        assert_eq!(playing.step(0.9).unwrap().state, idle.step(0.0).unwrap().state);
    }
    assert_eq!(disturbance::dead_band(3.0, 1.0), 2.0);
    assert_eq!(disturbance::dead_band(-3.0, 1.0), -2.0);
    // Randomisation: parameters within range, different per episode, reproducible by seed.
    let mut cfg = EnvConfig::default();
    cfg.randomization = Randomization::default().with("lp", 0.8, 1.2).unwrap();
    let mut env = Env::new(cfg, 11).unwrap();
    let mut seen = Vec::new();
    for _ in 0..50 {
        env.reset(None);
        let lp = env.params().lp;
        assert!((0.8 * 0.3302..=1.2 * 0.3302).contains(&lp));
        assert_eq!(env.params().m, 0.94);
        seen.push(lp);
    }
    seen.sort_by(f64::total_cmp);
    assert!(seen[49] - seen[0] > 0.1, "randomisation spread {:?}", (seen[0], seen[49]));
    let mut twin = Env::new(cfg, 11).unwrap();
    let mut env = Env::new(cfg, 11).unwrap();
    for _ in 0..5 {
        env.reset(None);
        twin.reset(None);
        assert_eq!(env.params(), twin.params());
    }
}

#[test]
fn sensor_noise_is_seeded() {
    let mut cfg = EnvConfig::default();
    cfg.sensor.noise_std = [1e-3, 1e-3, 1e-2, 1e-2];
    let run = |seed| {
        let mut env = Env::new(cfg, seed).unwrap();
        (0..20).map(|_| env.step(0.5).unwrap().obs).collect::<Vec<_>>()
    };
    assert_eq!(run(4), run(4));
    assert_ne!(run(4), run(5));
    let mut env = Env::new(cfg, 4).unwrap();
    let s = env.step(0.5).unwrap();
    assert_ne!(s.obs, s.state);
    assert!((s.obs.x - s.state.x).abs() < 6e-3);
}

/// The swing-up task (issue 16): a hanging start, no angle limit, the upright reward, the cart
/// limit kept, and BatchEnv still bit-equal to Env.
#[test]
fn the_swing_up_task_starts_hanging_has_no_angle_limit_and_pays_for_upright() {
    use sip_dynamics::Task;
    let cfg = EnvConfig::swing_up();
    assert_eq!((cfg.task, cfg.max_steps), (Task::SwingUp, 750));
    for seed in 0..20 {
        let mut env = Env::new(cfg, seed).unwrap();
        let s = env.state();
        assert!((s.alpha - std::f64::consts::PI).abs() <= 0.05 && s.x.abs() <= 0.05, "{s:?}");
        // Hanging is stable: with no input the episode runs its 750 steps, earning almost nothing.
        let mut total = 0.0;
        for k in 0..750 {
            let st = env.step(0.0).unwrap();
            assert!(!st.terminated, "seed {seed} step {k}");
            assert_eq!(st.truncated, k == 749);
            assert!((st.reward - 0.5 * (1.0 + st.state.alpha.cos())).abs() < 1e-15);
            total += st.reward;
        }
        assert!(total < 1.0, "hanging earns about nothing: {total}");
    }
    // Upright, the reward is 1; the angle may pass any value (a full turn) without terminating.
    let mut env = Env::new(cfg, 0).unwrap();
    env.reset_to(State::new(0.0, 0.0, 0.0, 0.0)).unwrap();
    assert_eq!(env.step(0.0).unwrap().reward, 1.0);
    env.reset_to(State::new(0.0, 0.0, 0.0, 12.0)).unwrap();
    let mut max_alpha: f64 = 0.0;
    for _ in 0..100 {
        let st = env.step(0.0).unwrap();
        assert!(!st.terminated);
        max_alpha = max_alpha.max(st.state.alpha.abs());
    }
    assert!(max_alpha > 2.0 * std::f64::consts::PI, "the angle is not wrapped: {max_alpha}");
    // The cart's limit stays.
    env.reset_to(State::new(0.39, std::f64::consts::PI, 1.0, 0.0)).unwrap();
    assert!((0..10).any(|_| env.step(0.0).map(|s| s.terminated).unwrap_or(true)));
    // Balance is unchanged: the same seed gives the same episode as before the task existed.
    let mut a = Env::new(EnvConfig::default(), 3).unwrap();
    let mut b = Env::new(EnvConfig { task: Task::Balance, ..Default::default() }, 3).unwrap();
    assert_eq!(a.step(1.0).unwrap(), b.step(1.0).unwrap());
    // An alpha reset range beyond +-pi/2 of hanging is refused.
    let wide = EnvConfig { reset_low: [0.0, -2.0, 0.0, 0.0], reset_high: [0.0; 4], ..cfg };
    assert!(matches!(Env::new(wide, 0).err(), Some(Error::InvalidConfig { field: "reset_low/reset_high", .. })));
}

#[test]
fn batch_env_is_bit_equal_to_scalar_envs_on_the_swing_up_task() {
    let cfg = EnvConfig { max_steps: 120, ..EnvConfig::swing_up() };
    check_batch_matches_scalar(cfg, 6, 400);
    let mut rig = cfg;
    rig.sensor = SensorConfig::realistic([0.0, 0.0]);
    rig.action_delay = 1;
    rig.randomization = Randomization::default().with("lp", 0.9, 1.1).unwrap();
    check_batch_matches_scalar(rig, 4, 300);
}

/// Gymnasium's NEXT_STEP: the step after an episode ends resets that environment instead of
/// stepping it (its first observation, reward 0, neither flag), bit for bit as scalar `Env`s
/// reset at that moment; DISABLED: an ended environment waits for `reset_lanes`, and stepping
/// the batch meanwhile is refused without a change.
#[test]
fn next_step_and_disabled_autoreset_match_scalar_envs() {
    use sip_dynamics::Autoreset;
    let mut models = EnvConfig { max_steps: 70, ..Default::default() };
    models.sensor = SensorConfig::realistic([1e-4, 2e-4]);
    models.disturbance.voltage_noise_std = 0.2;
    models.randomization = Randomization::default().with("lp", 0.9, 1.1).unwrap();
    // 150 environments: two whole blocks of 64 flags and a part block.
    for (cfg, n) in [(EnvConfig { max_steps: 50, ..Default::default() }, 6), (models, 6)]
        .into_iter()
        .chain([(EnvConfig { max_steps: 50, ..Default::default() }, 150), (models, 150)])
    {
        let mut batch = BatchEnv::new(cfg, n, 7).unwrap();
        batch.set_autoreset_mode(Autoreset::NextStep);
        let mut envs: Vec<Env> = (0..n).map(|i| Env::new(cfg, 7 + i as u64).unwrap()).collect();
        let mut waiting = vec![false; n];
        let mut resets = 0;
        for k in 0..400 {
            let volts: Vec<f64> = (0..n).map(|i| volts_for(k, i)).collect();
            batch.step(&volts).unwrap();
            for (i, env) in envs.iter_mut().enumerate() {
                let ctx = format!("step {k}, env {i}");
                let (obs, reward, term, trunc) = if waiting[i] {
                    resets += 1;
                    waiting[i] = false;
                    (env.reset(None), 0.0, false, false)
                } else {
                    let s = env.step(volts[i]).unwrap();
                    waiting[i] = s.terminated || s.truncated;
                    (s.obs, s.reward, s.terminated, s.truncated)
                };
                let row: Vec<u64> = batch.observations()[4 * i..4 * i + 4].iter().map(|v| v.to_bits()).collect();
                assert_eq!(row, obs.to_array().map(f64::to_bits).to_vec(), "{ctx}");
                assert_eq!(
                    (batch.rewards()[i], batch.terminated()[i], batch.truncated()[i]),
                    (reward, term, trunc),
                    "{ctx}"
                );
                assert_eq!(batch.ended()[i], waiting[i], "{ctx}");
            }
        }
        assert!(resets > n, "{resets} resets");
    }
    // DISABLED.
    let cfg = EnvConfig { max_steps: 5, ..Default::default() };
    let mut batch = BatchEnv::new(cfg, 3, 1).unwrap();
    batch.set_autoreset_mode(Autoreset::Disabled);
    for _ in 0..5 {
        batch.step(&[0.0; 3]).unwrap();
    }
    assert_eq!(batch.ended(), &[true; 3]);
    let before = batch.observations().to_vec();
    assert_eq!(batch.step(&[0.0; 3]), Err(sip_dynamics::Error::EpisodeOver));
    assert_eq!(batch.observations(), &before[..], "a refused step changes nothing");
    assert!(batch.reset_lanes(&[true], None).is_err());
    batch.reset_lanes(&[true, true, true], Some(9)).unwrap();
    let fresh = BatchEnv::new(cfg, 3, 9).unwrap();
    assert_eq!(batch.observations(), fresh.observations(), "reset_lanes with seed s: lane i gets s + i");
    batch.step(&[0.0; 3]).unwrap();
}

#[test]
fn batch_reset_lane_to_equals_env_reset_to_and_refuses_bad_input() {
    let mut cfg = EnvConfig { max_steps: 50, ..Default::default() };
    cfg.sensor = SensorConfig::realistic([1e-4, 2e-4]);
    let s = State::new(0.05, -0.03, 0.1, 0.2);
    let mut batch = BatchEnv::new(cfg, 3, 5).unwrap();
    let mut env = Env::new(cfg, 6).unwrap();
    batch.reset_lane_to(1, s).unwrap();
    let obs = env.reset_to(s).unwrap();
    let row = |b: &BatchEnv| b.observations()[4..8].iter().map(|v| v.to_bits()).collect::<Vec<_>>();
    assert_eq!(row(&batch), obs.to_array().map(f64::to_bits).to_vec());
    for k in 0..40 {
        batch.step(&[0.0, volts_for(k, 1), 0.0]).unwrap();
        let e = env.step(volts_for(k, 1)).unwrap();
        if e.terminated || e.truncated {
            let fin: Vec<u64> = batch.final_observations()[4..8].iter().map(|v| v.to_bits()).collect();
            assert_eq!(fin, e.obs.to_array().map(f64::to_bits).to_vec(), "step {k}");
            assert!(k > 2, "the episode ran from the given state");
            break;
        }
        assert_eq!(row(&batch), e.obs.to_array().map(f64::to_bits).to_vec(), "step {k}");
    }
    let before = batch.observations().to_vec();
    assert_eq!(batch.reset_lane_to(3, s), Err(sip_dynamics::Error::LengthMismatch));
    assert_eq!(batch.reset_lane_to(0, State::new(f64::NAN, 0.0, 0.0, 0.0)), Err(sip_dynamics::Error::NonFiniteState));
    assert_eq!(batch.observations(), &before[..]);
}
