//! The double pendulum's learned balance through the one loop: ARS (VPG, PPO) on the six states
//! under the `double` preset's conditions, its gate, determinism, the saved policy's symmetry
//! and inputs, held-out episodes of `sip eval --double`'s scenarios, and what it refuses.

use sip_dynamics::dip_env::DipEnvConfig;
use sip_policy::net::InputLayout;
use sip_train::evaluate::Scenario;
use sip_train::evaluate::ScenarioSettings;
use sip_train::evaluate::double::run_dip_scenario;
use sip_train::task::double::dip_env_config;
use sip_train::train::config::{AlgoConfig, ArsConfig, ArsPolicy, Pendulum, TrainConfig};
use sip_train::{Algo, Preset, train};
use std::sync::atomic::AtomicBool;

fn on(threads: usize, cfg: &TrainConfig) -> sip_train::Outcome {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| train(cfg, &AtomicBool::new(false), &mut |_| {})).unwrap()
}

/// The mean action of `net` is odd in the six states (the plant's symmetry), and 0 V at the
/// origin, up to the f32 rounding of the pairs' sums.
fn assert_odd(net: &sip_policy::file::Network) {
    let f = net.to_f32();
    let f = f.as_ref();
    for k in 0..200 {
        let t = k as f64 * 0.37;
        let s = [
            0.1 * t.sin(),
            0.1 * (1.3 * t).cos(),
            0.1 * (0.9 * t).sin(),
            0.8 * (0.7 * t).sin(),
            2.0 * (2.1 * t).cos(),
            2.0 * (1.7 * t).sin(),
        ];
        let (u, m) = (f.mean_action(&s), f.mean_action(&s.map(|v| -v)));
        assert!(u.is_finite() && (u + m).abs() <= 1e-4 * u.abs().max(1.0), "{s:?}: {u} and {m}");
    }
    assert!(f.mean_action(&[0.0; 6]).abs() <= 1e-5, "a voltage at the origin");
}

#[test]
fn the_double_pendulum_trains_through_the_one_loop_and_balances_held_out_episodes() {
    let cfg = TrainConfig { seed: 3, ..TrainConfig::preset(Preset::Double) };
    assert_eq!(cfg.pendulum, Pendulum::Double);
    let out = on(1, &cfg);
    assert!(out.success && out.gate.passed, "{:?} {:?}", out.stop, out.gate);
    // Three validations in a row (the gate's confirmations), each of 27 of 30 or more.
    assert!(out.gate.attempts >= 3, "{:?}", out.gate);
    assert!(out.gate.last_survived >= 27 && out.gate.last_rms_x_m <= 0.08, "{:?}", out.gate);
    assert_eq!(out.policy.inputs, InputLayout::DipState);
    assert_odd(&out.policy);
    // Held out: `sip eval --double`'s own scenarios on a seed the training never saw. Every
    // scenario with one imperfection keeps all 20 up (as the discrete LQR does).
    let mut c = out.policy.to_f32();
    let settings = ScenarioSettings { seed: 31_337, ..ScenarioSettings::default() };
    let one_imperfection = |s: &Scenario| !matches!(s, Scenario::Plants | Scenario::Rig | Scenario::Region);
    for s in Scenario::DOUBLE.into_iter().filter(one_imperfection) {
        let r = run_dip_scenario(&mut c, &DipEnvConfig::default(), s, &settings, &|| false).unwrap();
        assert_eq!(r.survived, 20, "{s:?}: {r:?}");
    }
    // The untrained policy (0 V) keeps none of them up: what passed was learned.
    let zero = |_: &[f64; 6]| 0.0;
    let mut zero = zero;
    let r = run_dip_scenario(&mut zero, &DipEnvConfig::default(), Scenario::Nominal, &settings, &|| false).unwrap();
    assert_eq!(r.survived, 0, "{r:?}");
}

#[test]
fn the_double_pendulums_training_gives_the_same_bits_whatever_the_thread_count() {
    for policy in [ArsPolicy::Linear, ArsPolicy::OddMlp] {
        let mut cfg = TrainConfig { seed: 11, max_trials: 200, ..TrainConfig::preset(Preset::Double) };
        cfg.hidden = 8;
        if let AlgoConfig::Ars(a) = &mut cfg.algo {
            a.policy = policy;
        }
        let (a, b) = (on(1, &cfg), on(2, &cfg));
        assert_eq!((&a.policy, a.gate, &a.history), (&b.policy, b.gate, &b.history), "{policy:?}");
        assert_eq!(a.policy.inputs, InputLayout::DipState);
        // The odd network's mirrored pairs hold over six inputs as over four.
        assert_odd(&a.policy);
    }
}

#[test]
fn vpg_and_ppo_train_the_double_pendulum_through_the_same_loop_with_the_same_bits_whatever_the_thread_count() {
    for algo in [Algo::Vpg, Algo::Ppo] {
        let mut cfg = TrainConfig { seed: 5, max_trials: 40, hidden: 16, ..TrainConfig::preset(Preset::Double) };
        cfg = cfg.with_algo(algo);
        if let AlgoConfig::Ppo(p) = &mut cfg.algo {
            (p.n_envs, p.rollout_steps, p.minibatches) = (4, 100, 4);
        }
        let (a, b) = (on(1, &cfg), on(2, &cfg));
        assert_eq!((&a.policy, &a.history, &a.value), (&b.policy, &b.history, &b.value), "{algo:?}");
        assert_eq!(a.trials, 40);
        assert_eq!(a.policy.inputs, InputLayout::DipState);
        // Its episodes are the double pendulum's: none longer than 500 steps, and (untrained)
        // most of them fall within two seconds.
        let lengths: Vec<u32> = a.history.iter().map(|r| r.length).collect();
        assert!(lengths.iter().all(|l| (1..=500).contains(l)), "{algo:?} {lengths:?}");
        assert!(lengths.iter().filter(|&&l| l < 100).count() > 20, "{algo:?} {lengths:?}");
        if algo == Algo::Ppo {
            let value: serde_json::Value = serde_json::from_str(a.value.as_deref().unwrap()).unwrap();
            assert_eq!(value["inputs"], "dip_state");
        }
    }
}

#[test]
fn the_double_pendulums_environment_is_the_runs_conditions_on_both_links() {
    let cfg = TrainConfig::preset(Preset::Double);
    let single = cfg.env_config();
    let d = dip_env_config(&single, &cfg.upper);
    assert_eq!(d.params, sip_dynamics::dip::DipParams { ip02: single.params, upper: Default::default() });
    assert_eq!((d.dt, d.action_delay, d.disturbance), (single.dt, 1, single.disturbance));
    assert_eq!(d.reset_low, [-0.05; 6]);
    let s = single.sensor;
    assert_eq!(
        d.sensor.noise_std,
        [s.noise_std[0], s.noise_std[1], s.noise_std[1], s.noise_std[2], s.noise_std[3], s.noise_std[3]]
    );
    assert!(d.sensor.quantize && d.sensor.velocity == s.velocity);
    // The links drawn within the lower link's ranges: masses as `mp`, `l2` as `lp`, `b2` as `bp`.
    let f = |n: &str| single.randomization.factors[sip_dynamics::PARAM_NAMES.iter().position(|p| *p == n).unwrap()];
    assert_eq!(d.randomization.links, [f("mp"), f("mp"), f("lp"), f("bp")]);
    assert_eq!(f("mp"), (0.75, 1.25));
    assert_eq!(d.randomization.ip02, single.randomization);
    assert_eq!(d.reward, cfg.reward);
}

#[test]
fn the_upper_table_is_the_double_pendulums_joint_and_upper_link_and_only_its() {
    let over = |v: serde_json::Value| v.as_object().unwrap().clone();
    let cfg = TrainConfig::preset(Preset::Double)
        .with_overrides(&over(serde_json::json!({"upper": {"m2": 0.2, "joint_at": 0.5}, "params": {"mp": 0.3}})))
        .unwrap();
    let want = sip_dynamics::dip::UpperLink { m2: 0.2, joint_at: 0.5, ..Default::default() };
    assert_eq!(cfg.upper, want);
    // The training plant and the post-training evaluation's both carry it.
    let d = dip_env_config(&cfg.env_config(), &cfg.upper);
    assert_eq!((d.params.upper, d.params.ip02.mp), (want, 0.3));
    // Written out (and read back) where it differs from the default; absent where it does not.
    let text = toml::to_string(&cfg).unwrap();
    assert!(text.contains("[upper]"), "{text}");
    assert_eq!(toml::from_str::<TrainConfig>(&text).unwrap().upper, want);
    assert!(!toml::to_string(&TrainConfig::preset(Preset::Double)).unwrap().contains("[upper]"));
    assert!(!toml::to_string(&TrainConfig::default()).unwrap().contains("upper"));
    // The single pendulum has no upper link; a bad value and an unknown key are named.
    let e = TrainConfig::default().with_overrides(&over(serde_json::json!({"upper": {"m2": 0.2}}))).unwrap_err();
    assert!(e.to_string().contains("upper") && e.to_string().contains("pendulum = \"double\""), "{e}");
    let e = TrainConfig::preset(Preset::Double)
        .with_overrides(&over(serde_json::json!({"upper": {"l2": -0.1}})))
        .unwrap_err();
    assert!(e.to_string().contains("upper.l2"), "{e}");
    let e = TrainConfig::preset(Preset::Double)
        .with_overrides(&over(serde_json::json!({"upper": {"length": 0.1}})))
        .unwrap_err();
    assert!(e.to_string().contains("upper") && e.to_string().contains("length"), "{e}");
}

#[test]
fn the_double_pendulum_refuses_what_it_does_not_train_naming_it() {
    let double = TrainConfig::preset(Preset::Double);
    for (cfg, field, says) in [
        (TrainConfig { task: sip_dynamics::Task::SwingUp, ..double.clone() }, "algo", "trained by ppo"),
        (TrainConfig { curriculum_trials: 100, ..double.clone() }, "curriculum_trials", "not used"),
        (TrainConfig { obs_scale: [2.0; 4], ..double.clone() }, "obs_scale", "not used"),
    ] {
        let e = train(&cfg, &AtomicBool::new(false), &mut |_| {}).unwrap_err().to_string();
        assert!(e.contains(field) && e.contains(says), "{e}");
    }
    // An odd network needs a state layout; both plants' are.
    let odd = AlgoConfig::Ars(ArsConfig { policy: ArsPolicy::OddMlp, ..ArsConfig::default() });
    let cfg = TrainConfig { algo: odd, max_trials: 4, hidden: 8, ..double };
    assert!(train(&cfg, &AtomicBool::new(false), &mut |_| {}).is_ok());
}

/// The double swing-up is a task of the one loop: its spec (the sin/cos layout of both links,
/// the swing-up's scales, network and gate), its plant (hanging starts, free angles, the
/// swing-up's track, the pairings of measurement and delay), PPO on it deterministic whatever
/// the thread count, and what it does not take refused by name.
#[test]
fn the_double_swing_up_is_a_task_of_the_one_loop_and_deterministic() {
    use sip_train::task::{PlantConfig, Success};
    let over = |v: serde_json::Value| v.as_object().unwrap().clone();
    let cfg = TrainConfig::preset(Preset::SwingUp)
        .with_overrides(&over(serde_json::json!({"pendulum": "double", "max_trials": 96, "seed": 2})))
        .unwrap();
    // Its preset: the swing-up's recipe on the double pendulum, the validations held to a third
    // of the env-steps, a longer cap, and the single swing-up's earlier rollouts (32 environments
    // at 3e-4, with which the double's figures were measured).
    let preset = TrainConfig::preset(Preset::DoubleSwingUp);
    preset.validate().unwrap();
    assert_eq!((preset.pendulum, preset.task, preset.max_trials), (Pendulum::Double, cfg.task, 450_000));
    // Whole 15 s training episodes and one confirmation, where the single's are 8 s and two.
    assert_eq!((preset.success_steps, preset.gate.confirm), (sip_dynamics::SWING_UP_STEPS, 1));
    assert_eq!((cfg.success_steps, cfg.gate.confirm), (400, 2));
    let (AlgoConfig::Ppo(ours), AlgoConfig::Ppo(single)) = (&preset.algo, &cfg.algo) else { panic!("ppo") };
    assert_eq!(ours.validation_share, 1.0 / 3.0);
    assert_eq!((ours.n_envs, ours.lr), (32, 3e-4));
    assert_eq!(sip_train::train::config::PpoConfig { validation_share: 0.0, n_envs: 16, lr: 6e-4, ..*ours }, *single);
    assert_eq!(Preset::from_name("double-swingup"), Some(Preset::DoubleSwingUp));
    let spec = sip_train::task::of(&cfg);
    assert_eq!(spec.info().inputs, InputLayout::DipSinCos);
    let s = cfg.swingup.obs_scale;
    assert_eq!(spec.obs_scale(&cfg), vec![s[0], s[1], s[2], s[1], s[2], s[3], s[4], s[4]]);
    assert_eq!(spec.policy_shape(&cfg).hidden, vec![64, 64]);
    assert!(matches!(spec.info().success, Success::HeldUpright { band_deg: 10.0, hold_s: 3.0 }));
    assert_eq!(spec.info().default_run_dir(4), "runs/double-swingup-seed-4");
    let plants: Vec<DipEnvConfig> = (0..4)
        .map(|k| match spec.plant(&cfg, k) {
            PlantConfig::Double(d) => d,
            other => panic!("{other:?}"),
        })
        .collect();
    for d in &plants {
        assert_eq!((d.task, d.x_limit, d.max_steps), (sip_dynamics::Task::SwingUp, 0.32, cfg.success_steps));
        assert_eq!(d.params.upper, cfg.upper);
    }
    // The rig's measurement on 0 and 2, exact on 1 and 3; the delay on 0 and 3.
    assert!(!plants[0].sensor.is_identity() && plants[1].sensor.is_identity() && !plants[2].sensor.is_identity());
    assert_eq!(plants.iter().map(|d| d.action_delay).collect::<Vec<_>>(), vec![1, 0, 0, 1]);
    // Through the loop: the same bits on one thread and on two.
    let (a, b) = (on(1, &cfg), on(2, &cfg));
    assert_eq!(a.policy.to_json(), b.policy.to_json());
    assert_eq!(a.policy.inputs, InputLayout::DipSinCos);
    assert!(!a.success && a.trials >= 96, "{:?}", a.stop);
    let e = TrainConfig {
        swingup: sip_train::train::config::SwingUpConfig { spread_starts: 0.5, ..cfg.swingup.clone() },
        ..cfg
    }
    .validate()
    .unwrap_err()
    .to_string();
    assert!(e.contains("swingup.spread_starts") && e.contains("double"), "{e}");
}
