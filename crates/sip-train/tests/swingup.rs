//! The learned swing-up: PPO on a full-angle version-2 network. Determinism, the saved forms,
//! the settings it refuses, and the learning claim checked on held-out starts (nominal and
//! +-10 % plants) by the deployed f32 inference.

use serde_json::json;
use sip_dynamics::{EnvConfig, Task};
use sip_policy::file::Network;
use sip_policy::mlp::{Mlp, MlpWorkspace};
use sip_policy::net::InputLayout;
use sip_train::evaluate::{Scenario, ScenarioSettings, run_scenario};
use sip_train::{Error, Outcome, Preset, TrainConfig, train};
use std::sync::atomic::AtomicBool;

fn run(cfg: &TrainConfig) -> Outcome {
    train(cfg, &AtomicBool::new(false), &mut |_| {}).unwrap()
}

/// A short run: few environments, short rollouts, a small budget.
fn short() -> TrainConfig {
    let mut cfg = TrainConfig { seed: 3, max_trials: 12, ..TrainConfig::preset(Preset::SwingUp) };
    let sip_train::AlgoConfig::Ppo(ppo) = &mut cfg.algo else { panic!("the swing-up runs ppo") };
    (ppo.n_envs, ppo.rollout_steps, ppo.minibatches) = (4, 200, 4);
    cfg.gate.episodes = 2;
    cfg.swingup.hidden = vec![16, 16];
    cfg
}

#[test]
fn the_same_seed_gives_the_same_bits_and_another_seed_does_not() {
    let cfg = short();
    let (a, b) = (run(&cfg), run(&cfg));
    assert_eq!(a.policy, b.policy);
    assert_eq!(a.value, b.value);
    assert_eq!(a.history, b.history);
    assert_eq!((a.steps, a.trials), (b.steps, b.trials));
    assert!(a.trials >= 12 && a.history.iter().all(|r| r.length >= 1));
    let c = run(&TrainConfig { seed: 4, ..cfg });
    assert_ne!(a.policy, c.policy);
}

#[test]
fn the_saved_policy_is_a_sin_cos_network_whose_inference_is_the_trained_network() {
    let cfg = short();
    let out = run(&cfg);
    let net = &out.policy;
    assert_eq!(net.inputs, InputLayout::SinCos);
    assert_eq!(net.widths(), vec![5, 16, 16, 2]);
    // Round trip through the file.
    let back = Network::from_json(&net.to_json()).unwrap();
    assert_eq!(&back, net);
    // The f32 inference equals the f64 training network on the scaled features.
    let mut theta = Vec::new();
    for l in &net.layers {
        l.w.iter().for_each(|row| theta.extend_from_slice(row));
        theta.extend_from_slice(&l.b);
    }
    let acts = net.layers.iter().map(|l| l.activation).collect();
    let mlp = Mlp::new(net.widths(), acts, theta).unwrap();
    let head = net.head;
    let f = net.to_f32();
    let mut ws = MlpWorkspace::default();
    for s in [[0.1f64, 3.0, -0.2, 1.5], [-0.3, -7.0, 0.4, -6.0], [0.0, 0.05, 0.0, 0.0]] {
        let feats: Vec<f64> =
            [s[0], s[1].sin(), s[1].cos(), s[2], s[3]].iter().zip(&net.obs_scale).map(|(v, k)| v * k).collect();
        let o = mlp.forward(&feats, &mut ws).unwrap().to_vec();
        let (mu, _) = head.distribution([o[0], o[1]]);
        let m32 = f.as_ref().mean_action(&s) as f64;
        assert!((mu - m32).abs() < 1e-4 * (1.0 + mu.abs()), "{mu} vs {m32} at {s:?}");
    }
    // The value network's file names its layout and holds every layer.
    let v: serde_json::Value = serde_json::from_str(out.value.as_deref().unwrap()).unwrap();
    assert_eq!((v["format"].as_str(), v["inputs"].as_str()), (Some("sip-value"), Some("sin_cos")));
    assert_eq!(v["layers"].as_array().unwrap().len(), 3);
}

#[test]
fn settings_that_do_not_belong_to_the_swing_up_are_refused_by_name() {
    let base = TrainConfig::preset(Preset::SwingUp);
    let field = |over: serde_json::Value| match base.with_overrides(over.as_object().unwrap()) {
        Err(Error::Config { field, .. }) => field,
        other => panic!("{over}: expected an error, got {other:?}"),
    };
    assert_eq!(field(json!({"algo": "vpg"})), "algo");
    assert_eq!(field(json!({"algo": "ars"})), "algo");
    assert_eq!(field(json!({"reward": {"alpha": 1.0}})), "reward.alpha");
    assert_eq!(field(json!({"gate": {"episodes": 0}})), "gate.episodes");
    assert_eq!(field(json!({"swingup": {"hidden": []}})), "swingup.hidden");
    assert_eq!(field(json!({"swingup": {"hidden": [64, 300]}})), "swingup.hidden");
    assert_eq!(field(json!({"swingup": {"spread_starts": 1.5}})), "swingup.spread_starts");
    assert_eq!(field(json!({"swingup": {"activation": "sigmoid"}})), "swingup.activation");
    assert_eq!(field(json!({"algo": {"normalize_observations": true}})), "algo.normalize_observations");
    assert_eq!(field(json!({"ppo": {"normalize_observations": true}})), "algo.normalize_observations");
    assert_eq!(field(json!({"algo": {"directions": 2}})), "algo.directions");
    assert_eq!(field(json!({"task": "pirouette"})), "task");
    // A `[swingup]` table in a balance run is named too.
    match TrainConfig::default().with_overrides(json!({"swingup": {"hidden": [8]}}).as_object().unwrap()) {
        Err(Error::Config { field, .. }) => assert_eq!(field, "swingup.hidden"),
        other => panic!("{other:?}"),
    }
    // The swing-up's own settings in a balance run are refused by name (above); a swing-up
    // configuration runs through the same loop as every other.
    let short = TrainConfig { max_trials: 2, ..short() };
    assert!(train(&short, &AtomicBool::new(false), &mut |_| {}).is_ok());
}

/// The learning claim: the default swing-up run passes its gate, and its policy then swings up
/// from 50 held-out near-hanging starts (those of `sip eval --task swingup`), on the nominal
/// plant and on plants within +-10 %: the target is 95 %.
#[test]
fn the_default_swing_up_learns_a_policy_that_swings_up_held_out_starts() {
    let cfg = TrainConfig::preset(Preset::SwingUp);
    let out = run(&cfg);
    assert!(out.success && out.gate.passed, "{:?} after {} episodes, gate {:?}", out.stop, out.trials, out.gate);
    let mut ctrl = out.policy.to_f32();
    let base = EnvConfig::swing_up();
    assert_eq!(base.task, Task::SwingUp);
    let settings = ScenarioSettings { episodes: 50, ..ScenarioSettings::default() };
    for scenario in [Scenario::Nominal, Scenario::Plants] {
        let r = run_scenario(&mut ctrl, &base, scenario, &settings, None, &|| false).unwrap();
        let u = r.swingup.unwrap();
        assert!(u.success_rate >= 0.95, "{scenario:?}: {:.0} % of 50", 100.0 * u.success_rate);
        assert!(u.max_abs_x_m < 0.4, "{scenario:?}: {}", u.max_abs_x_m);
    }
}
