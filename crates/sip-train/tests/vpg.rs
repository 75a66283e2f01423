//! The trainer: returns, one update against an independent computation, a short successful
//! run, determinism, sweeps independent of the thread count, bad settings.

use sip_dynamics::EnvConfig;
use sip_train::evaluate::{ScenarioSpec, Start, policy_controller, run_spec};
use sip_train::train::config::{AlgoConfig, VpgConfig};
use sip_train::train::sweep::{SweepConfig, run_sweep};
use sip_train::train::vpg::Vpg;
use sip_train::train::vpg::normalised_returns;
use sip_train::{Preset, StopCause, TrainConfig, train};

/// The paper's VPG as sip tuned it (the `nominal` preset): the nominal plant, the one-trial
/// criterion. These tests are about the algorithm; the robust default has its own.
fn nominal() -> TrainConfig {
    TrainConfig::preset(Preset::Nominal)
}

fn vpg(c: &TrainConfig) -> VpgConfig {
    match c.algo {
        AlgoConfig::Vpg(v) => v,
        other => panic!("not vpg: {other:?}"),
    }
}

fn with_vpg(f: impl FnOnce(&mut VpgConfig)) -> TrainConfig {
    let mut c = nominal();
    let mut v = vpg(&c);
    f(&mut v);
    c.algo = AlgoConfig::Vpg(v);
    c
}
use std::sync::atomic::AtomicBool;

#[test]
fn normalised_returns_by_hand() {
    let cfg = with_vpg(|v| v.gamma = 0.9);
    let mut w = Vec::new();
    normalised_returns(3, true, &cfg.reward, &vpg(&cfg), &mut w);
    // Rewards [1, 1, 0]: R = [1 + 0.9, 1, 0] = [1.9, 1, 0]; mean 0.9666..., population std
    // sqrt(((0.9333)^2 + (0.0333)^2 + (0.9666)^2) / 3) = 0.77602...
    let r = [1.9, 1.0, 0.0];
    let mean = 2.9 / 3.0;
    let std = (r.iter().map(|x: &f64| (x - mean).powi(2)).sum::<f64>() / 3.0).sqrt();
    assert!((std - 0.776_029_781_4).abs() < 1e-9);
    for t in 0..3 {
        assert!((w[t] - (r[t] - mean) / (std + 1e-8)).abs() < 1e-12, "{w:?}");
    }
    // A success (no failing step): all ones, R_t = (1 - g^(T-t)) / (1 - g).
    normalised_returns(2, false, &cfg.reward, &vpg(&cfg), &mut w);
    assert!((w[0] - 1.0).abs() < 1e-7 && (w[1] + 1.0).abs() < 1e-7, "{w:?}");
    // One step: std 0, weight 0 (no update direction), not NaN.
    normalised_returns(1, true, &cfg.reward, &vpg(&cfg), &mut w);
    assert_eq!(w, vec![0.0]);
    // Gymnasium-style failure reward changes the last return.
    let mut cfg1 = cfg.clone();
    cfg1.reward.failure = 1.0;
    normalised_returns(3, true, &cfg1.reward, &vpg(&cfg1), &mut w);
    let r1 = [1.0 + 0.9 + 0.81, 1.9, 1.0];
    let m1 = r1.iter().sum::<f64>() / 3.0;
    assert!(
        (w[2] - (1.0 - m1) / ((r1.iter().map(|x| (x - m1).powi(2)).sum::<f64>() / 3.0).sqrt() + 1e-8)).abs() < 1e-12
    );
}

#[test]
fn one_update_matches_an_independent_computation() {
    let cfg = TrainConfig { hidden: 8, seed: 4, ..with_vpg(|v| v.gamma = 0.9) };
    let mut trainer = Vpg::new(&cfg, vpg(&cfg), sip_train::task::of(&cfg)).unwrap();
    let before = trainer.policy().clone();
    let obs = [[0.01, 0.02, -0.01, 0.05], [0.015, 0.03, 0.02, 0.2], [0.02, 0.06, 0.05, 0.6]];
    let actions = [1.5, -0.7, 4.0];
    trainer.update_from(&obs, &actions, true).unwrap();
    // Independently: the weights of the hand computation above, the gradient of the (separately
    // validated) loss, and Adam's first step theta - lr * g / (|g| + eps) (m_hat = g, v_hat = g^2).
    let r = [1.9, 1.0, 0.0];
    let mean = 2.9 / 3.0;
    let std = (r.iter().map(|x: &f64| (x - mean).powi(2)).sum::<f64>() / 3.0).sqrt();
    let w: Vec<f64> = r.iter().map(|x| (x - mean) / (std + 1e-8)).collect();
    let mut g: Vec<f64> = vec![0.0; before.net.num_params()];
    let mut f = Vec::new();
    obs.iter().for_each(|o| before.features(o, &mut f));
    before.vpg_loss_and_grad(&f, &actions, &w, 0.0, &mut g, &mut Default::default()).unwrap();
    let after = &trainer.policy().net.theta;
    for i in 0..g.len() {
        let expect: f64 = before.net.theta[i] - 0.01 * g[i] / (g[i].abs() + 1e-8);
        assert!((after[i] - expect).abs() < 1e-15, "theta[{i}]: {} vs {expect}", after[i]);
    }
}

#[test]
fn short_run_succeeds_and_its_policy_balances_from_fresh_states() {
    let cfg = TrainConfig { seed: 0, eval_seconds: 10.0, ..nominal() };
    let out = train(&cfg, &AtomicBool::new(false), &mut |_| {}).unwrap();
    assert!(out.success, "seed 0 should succeed (best {} steps in {} trials)", out.best_length, out.trials);
    assert_eq!(out.history.last().unwrap().length, 500);
    assert_eq!(out.steps, out.history.iter().map(|h| h.length as u64).sum::<u64>());
    let mut ctrl = policy_controller(&out.policy).unwrap();
    let spec = ScenarioSpec {
        name: "balance".into(),
        env: EnvConfig::default(),
        episodes: 20,
        seconds: 10.0,
        start: Start::Draw { seed: 12345 },
        settle: None,
        plants: None,
    };
    let report = run_spec(&mut *ctrl, &spec, None, &|| false).unwrap();
    assert_eq!(report.survived, 20, "{report:?}");
}

#[test]
fn same_seed_same_bits_and_other_seed_differs() {
    let cfg = TrainConfig { seed: 3, max_trials: 300, ..nominal() };
    let run = |c: &TrainConfig| train(c, &AtomicBool::new(false), &mut |_| {}).unwrap().policy.to_json();
    assert_eq!(run(&cfg), run(&cfg));
    assert_ne!(run(&cfg), run(&TrainConfig { seed: 4, ..cfg.clone() }));
}

#[test]
fn trial_cap_is_a_clean_failure_and_restarts_are_counted() {
    let cfg = TrainConfig {
        seed: 1,
        max_trials: 60,
        ..with_vpg(|v| {
            v.lr = 1e-6;
            v.restart_after = 20;
        })
    };
    let out = train(&cfg, &AtomicBool::new(false), &mut |_| {}).unwrap();
    assert!(!out.success);
    assert_eq!(out.trials, 60);
    assert_eq!(out.history.len(), 60);
    assert!(out.restarts >= 1, "restarts {}", out.restarts);
    assert_eq!(out.history.iter().filter(|h| h.restarted).count() as u32, out.restarts);
    // Stopping before the first trial leaves an interrupted, empty run.
    let out = train(&cfg, &AtomicBool::new(true), &mut |_| {}).unwrap();
    assert!(out.interrupted && !out.success && out.trials == 0);
}

#[test]
fn sweep_results_do_not_depend_on_the_thread_count() {
    let cfg = SweepConfig {
        lrs: Some(vec![0.01, 0.03]),
        gammas: Some(vec![0.95, 0.99]),
        seeds: 3,
        base: TrainConfig { max_trials: 400, ..nominal() },
        ..SweepConfig::default()
    };
    let run = |threads| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        let mut r = pool.install(|| run_sweep(&cfg, &AtomicBool::new(false), &|_| {})).unwrap().runs;
        r.iter_mut().for_each(|x| x.wall_seconds = 0.0);
        r
    };
    let one = run(1);
    assert_eq!(one.len(), 12);
    assert_eq!(one, run(2));
}

#[test]
fn bad_settings_name_the_field() {
    let field = |c: TrainConfig| match c.validate() {
        Err(sip_train::Error::Config { field, .. }) => field,
        other => panic!("expected an error, got {other:?}"),
    };
    let d = TrainConfig::default;
    assert_eq!(field(with_vpg(|v| v.lr = 0.0)), "algo.lr");
    assert_eq!(field(with_vpg(|v| v.gamma = 1.5)), "algo.gamma");
    assert_eq!(field(with_vpg(|v| v.gamma = f64::NAN)), "algo.gamma");
    assert_eq!(field(TrainConfig { hidden: 300, ..d() }), "hidden");
    assert_eq!(field(TrainConfig { max_trials: 0, ..d() }), "max_trials");
    assert_eq!(field(with_vpg(|v| v.entropy_coef = -1.0)), "algo.entropy_coef");
    assert_eq!(field(TrainConfig { std_scale: 0.0, ..d() }), "std_scale");
    assert_eq!(field(TrainConfig { reset_high: [0.5, 0.0, 0.0, 0.0], ..d() }), "reset_low/reset_high");
    let bad = VpgConfig { lr: -1.0, ..VpgConfig::default() };
    assert!(Vpg::new(&nominal(), bad, sip_train::task::spec(sip_dynamics::Task::Balance)).is_err());
}

#[test]
fn polishing_runs_extra_trials_after_success_without_changing_the_count() {
    let base = TrainConfig { seed: 0, ..nominal() };
    let plain = train(&base, &AtomicBool::new(false), &mut |_| {}).unwrap();
    let cfg = TrainConfig {
        algo: AlgoConfig::Vpg(VpgConfig { polish_trials: 5, polish_lr: 1e-3, ..vpg(&base) }),
        ..base.clone()
    };
    let polished = train(&cfg, &AtomicBool::new(false), &mut |_| {}).unwrap();
    assert!(plain.success && polished.success);
    assert_eq!(polished.trials, plain.trials);
    assert_eq!(polished.history.len() as u32, plain.trials + 5);
    assert!(polished.steps > plain.steps);
    assert_ne!(polished.policy, plain.policy, "polishing must update the policy");
}

/// Issue 13: one diverging run aborted the whole sweep and wrote nothing; it is now a row with
/// its outcome, and a training run that diverges keeps its best finite policy.
#[test]
fn a_diverging_run_is_a_row_and_keeps_its_best_finite_policy() {
    let cfg = TrainConfig { max_trials: 200, ..with_vpg(|v| v.lr = 1e300) };
    let out = train(&cfg, &AtomicBool::new(false), &mut |_| {}).unwrap();
    assert!(matches!(out.stop, StopCause::Diverged { .. }), "{:?}", out.stop);
    out.policy.to_f32().as_ref().check().unwrap();
    let sweep = SweepConfig {
        lrs: Some(vec![0.01, 1e300]),
        gammas: Some(vec![0.95]),
        seeds: 2,
        base: TrainConfig { max_trials: 300, ..nominal() },
        ..SweepConfig::default()
    };
    let r = run_sweep(&sweep, &AtomicBool::new(false), &|_| {}).unwrap();
    assert!(!r.interrupted);
    assert_eq!(r.runs.len(), 4);
    assert!(r.runs[2..].iter().all(|x| x.outcome == "diverged" && !x.success), "{:?}", r.runs);
    // A stopped sweep keeps what finished (here: nothing started) and says so.
    let r = run_sweep(&sweep, &AtomicBool::new(true), &|_| {}).unwrap();
    assert!(r.interrupted && r.runs.is_empty() && r.planned == 4);
    // A grid too large to hold is refused before anything runs.
    let huge = SweepConfig { seeds: u32::MAX, ..sweep };
    assert!(matches!(huge.validate(), Err(sip_train::Error::Config { .. })));
}

#[test]
fn overrides_name_the_key_and_seeds_beyond_i64_survive_a_toml_round_trip() {
    let base = nominal();
    let mut m = serde_json::Map::new();
    m.insert("lr".into(), serde_json::json!(0.02)); // a key of files written before [vpg]
    m.insert("integrator".into(), serde_json::json!("rk4"));
    m.insert("randomize".into(), serde_json::json!({"lp": [0.9, 1.1]})); // merges into the table
    let cfg = base.with_overrides(&m).unwrap();
    assert_eq!((vpg(&cfg).lr, cfg.integrator), (0.02, sip_dynamics::Integrator::Rk4));
    // A VPG setting when another algorithm runs is an error naming the table.
    let e = TrainConfig::default().with_overrides(&m).unwrap_err();
    assert!(matches!(&e, sip_train::Error::Config { field, .. } if field == "vpg.lr"), "{e}");
    assert_eq!(cfg.randomize.get("lp"), [0.9, 1.1]);
    assert_eq!(cfg.randomize.get("m"), base.randomize.get("m"), "the rest of the table stays");
    m.insert("learning_rate".into(), serde_json::json!(3));
    let e = base.with_overrides(&m).unwrap_err();
    assert!(matches!(&e, sip_train::Error::Config { field, .. } if field == "learning_rate"), "{e}");
    let mut m = serde_json::Map::new();
    m.insert("gamma".into(), serde_json::json!("high"));
    let e = base.with_overrides(&m).unwrap_err();
    assert!(matches!(&e, sip_train::Error::Config { field, .. } if field == "vpg.gamma"), "{e}");
    // The one spelling of the integrator, also in files; the old spelling still reads.
    let text = toml::to_string(&TrainConfig { seed: u64::MAX, ..Default::default() }).unwrap();
    assert!(text.contains("integrator = \"semi-implicit\""), "{text}");
    let back: TrainConfig = toml::from_str(&text).unwrap();
    assert_eq!(back.seed, u64::MAX);
    let old: TrainConfig = toml::from_str("integrator = \"semi-implicit-euler\"\nseed = 3\n").unwrap();
    assert_eq!((old.integrator, old.seed), (sip_dynamics::Integrator::SemiImplicitEuler, 3));
}

/// The learning curve marks the network's restarts and the gate's validations, with tidy
/// integer ticks.
#[test]
fn the_learning_curve_marks_restarts_and_gate_validations() {
    use sip_train::TrialRecord;
    let rec = |trial: u32, length: u32, restarted: bool, gate: Option<u32>| TrialRecord {
        trial,
        length,
        mean_abs_v: 1.0,
        mean_std: 1.0,
        loss: 0.0,
        restarted,
        ret: length as f64,
        gate,
    };
    let history: Vec<TrialRecord> =
        (1..=50).map(|t| rec(t, 10 * t, t == 20, if t % 10 == 0 { Some(t / 10) } else { None })).collect();
    let svg = sip_train::report::learning_curve_svg(&history, 500, Some(4)).unwrap();
    assert!(svg.contains("\nrestart\n") && svg.contains("\ngate survivors\n"), "legend entries");
    assert!(svg.contains("\ngate passes at 4\n") && svg.contains("\nsuccess: 500\n"), "the pass marks");
    assert!(svg.contains("\nmoving average of 5 trials\n"), "the moving average");
    assert_eq!(svg.matches("<circle").count(), 5 + 1, "five validations and the legend's marker");
    let plain: Vec<TrialRecord> = (1..=50).map(|t| rec(t, 10 * t, false, None)).collect();
    let svg = sip_train::report::learning_curve_svg(&plain, 500, None).unwrap();
    assert!(!svg.contains("restart") && !svg.contains("gate survivors") && !svg.contains("gate passes"));
    assert!(!svg.contains(".5\n</text>"), "integer ticks only");
    // A long run stays a small file, and its peaks survive the thinning.
    let long: Vec<TrialRecord> =
        (1..=200_000).map(|t| rec(t, if t == 123_457 { 5000 } else { 10 + t % 7 }, false, None)).collect();
    let svg = sip_train::report::learning_curve_svg(&long, 500, None).unwrap();
    assert!(svg.len() < 400_000, "{} bytes", svg.len());
    assert!(svg.contains("moving average of 500 trials"));
}

/// Issue 26.13: a rollout figure shares its axes across rows, never prints `-0` on a tick,
/// names the angle from upright, and stays small for a long episode.
#[test]
fn rollout_figures_share_axes_and_stay_small() {
    use sip_train::evaluate::TracePoint;
    let trace = |amp: f64, n: usize| -> Vec<TracePoint> {
        (0..n)
            .map(|k| {
                let t = k as f64 * 0.02;
                TracePoint::new(sip_dynamics::State::new(amp * (t).sin(), 0.01 * t.cos(), 0.0, 0.0), t, -0.001 * amp)
            })
            .collect()
    };
    let (a, b) = (trace(0.01, 15_000), trace(0.05, 15_000));
    let svg = sip_train::report::rollout_svg(&[("small", &a), ("large", &b)]).unwrap();
    assert!(svg.len() < 1_000_000, "{} bytes for two 300-s rows", svg.len());
    assert!(!svg.contains(">-0<") && !svg.contains("\n-0\n") && !svg.contains("-0.0\n"), "no negative zero ticks");
    assert!(svg.contains("angle from upright (deg)"));
    // Shared position axis: the small row's panel is labelled to the large row's 50 mm.
    let ticks_50 = svg.matches("\n50\n").count() + svg.matches("\n50.0\n").count();
    assert!(ticks_50 >= 2, "both rows' position panels reach 50 mm: {ticks_50}");
}
