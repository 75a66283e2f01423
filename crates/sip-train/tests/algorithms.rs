//! PPO and ARS: determinism whatever the thread count, the exact saved forms (normalisation
//! folded in, a linear policy as a network), and learning claims checked on held-out episodes.

use serde_json::json;
use sip_dynamics::EnvConfig;
use sip_policy::InitScheme;
use sip_policy::gaussian::GaussianPolicy;
use sip_policy::net::{Activation, GaussianHead, InputLayout};
use sip_train::evaluate::{ScenarioSettings, ScenarioSpec, Start, policy_controller, run_scenario, run_spec};
use sip_train::train::config::{AlgoConfig, ArsConfig, ArsPolicy, TrainConfig};
use sip_train::{Algo, Preset, train};
use std::sync::atomic::AtomicBool;

fn on(threads: usize, cfg: &TrainConfig) -> sip_train::Outcome {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| train(cfg, &AtomicBool::new(false), &mut |_| {})).unwrap()
}

/// Held-out balance: `episodes` fresh episodes (a seed far from training's streams) of
/// `seconds` on `env`, by the deployed f32 inference.
fn held_out(policy: &sip_policy::file::Network, env: EnvConfig, episodes: u32, seconds: f64) -> u32 {
    let mut c = policy_controller(policy).unwrap();
    let spec = ScenarioSpec {
        name: "held-out".into(),
        env,
        episodes,
        seconds,
        start: Start::Draw { seed: 987_654_321 },
        settle: None,
        plants: None,
    };
    run_spec(&mut *c, &spec, None, &|| false).unwrap().survived
}

#[test]
fn ppo_and_ars_give_the_same_bits_whatever_the_thread_count() {
    for algo in [Algo::Ppo, Algo::Ars] {
        let cfg = TrainConfig { max_trials: 300, seed: 5, ..TrainConfig::preset(Preset::Nominal).with_algo(algo) };
        let (a, b) = (on(1, &cfg), on(2, &cfg));
        assert_eq!(a.policy, b.policy, "{algo:?}");
        assert_eq!(a.history, b.history, "{algo:?}");
        assert_eq!(a.steps, b.steps);
    }
    // The robust default (ARS on the network, every imperfection, the gate) too.
    let cfg = TrainConfig { max_trials: 400, seed: 2, ..TrainConfig::default() };
    let (a, b) = (on(1, &cfg), on(2, &cfg));
    assert_eq!((a.policy, a.gate), (b.policy, b.gate));
}

/// The same runs give the same bits on every vector unit the training kernels and the plant
/// can run on this CPU (`SIP_ISA`): VPG, PPO and ARS on the nominal task, the robust default and
/// the swing-up.
#[test]
fn training_gives_the_same_bits_on_every_vector_unit() {
    use sip_dynamics::isa::{self, Isa};
    let cfgs = [
        TrainConfig { max_trials: 300, seed: 5, ..TrainConfig::preset(Preset::Nominal) },
        TrainConfig { max_trials: 300, seed: 5, ..TrainConfig::preset(Preset::Nominal).with_algo(Algo::Ppo) },
        TrainConfig { max_trials: 300, seed: 5, ..TrainConfig::preset(Preset::Nominal).with_algo(Algo::Ars) },
        TrainConfig { max_trials: 400, seed: 2, ..TrainConfig::default() },
        // The deep f32 networks (`gemm`'s products) and the swing-up's gate.
        TrainConfig { max_trials: 40, seed: 5, ..TrainConfig::preset(Preset::SwingUp) },
    ];
    let widest = Isa::detected();
    let runs: Vec<(Isa, Vec<sip_train::Outcome>)> = Isa::ALL
        .into_iter()
        .filter(|u| *u <= widest)
        .map(|u| {
            assert_eq!(isa::set_limit(Some(u)), u);
            (u, cfgs.iter().map(|c| on(1, c)).collect())
        })
        .collect();
    isa::set_limit(None);
    let (first, reference) = &runs[0];
    for (unit, outs) in &runs[1..] {
        for ((a, b), c) in reference.iter().zip(outs).zip(&cfgs) {
            let what = format!("{:?} on {first} and {unit}", c.algo.name());
            assert_eq!(a.policy, b.policy, "{what}");
            assert_eq!(a.history, b.history, "{what}");
            assert_eq!((a.steps, a.gate), (b.steps, b.gate), "{what}");
        }
    }
}

#[test]
fn ppo_learns_the_nominal_task_and_its_policy_balances_held_out_episodes() {
    // With the paper's one-trial criterion a policy may last 10 s and drift off later; a short
    // validation (20 episodes of 30 s) makes "learned" mean something, and the held-out check
    // below uses other episodes. (With 10, the f32 networks' seed 1 passed and then held 17 of
    // the 20: over seeds 0-149, f32 and f64 pass a 10-episode validation equally often, 132
    // times, and their policies then hold 300 s alike, 114 and 115 times in 100 of 100.)
    let mut cfg =
        TrainConfig { seed: 1, max_trials: 40_000, ..TrainConfig::preset(Preset::Nominal).with_algo(Algo::Ppo) };
    cfg.gate.episodes = 20;
    let out = train(&cfg, &AtomicBool::new(false), &mut |_| {}).unwrap();
    assert!(out.success && out.gate.passed, "{:?} after {} trials", out.stop, out.trials);
    let survived = held_out(&out.policy, EnvConfig::default(), 20, 30.0);
    assert!(survived >= 18, "{survived}/20 held-out 30 s episodes");
    assert!(out.value.is_some(), "PPO saves its value network");
}

#[test]
fn ars_learns_linear_and_network_policies_that_balance_held_out_episodes() {
    for policy in [ArsPolicy::Linear, ArsPolicy::Mlp, ArsPolicy::OddMlp] {
        let ars = ArsConfig { policy, ..ArsConfig::default() };
        let mut cfg = TrainConfig {
            algo: AlgoConfig::Ars(ars),
            seed: 3,
            max_trials: 20_000,
            ..TrainConfig::preset(Preset::Nominal)
        };
        cfg.gate.episodes = 10; // a short validation instead of the one-trial criterion
        let out = train(&cfg, &AtomicBool::new(false), &mut |_| {}).unwrap();
        assert!(out.success && out.gate.passed, "{policy:?}: {:?}", out.stop);
        assert_eq!(held_out(&out.policy, EnvConfig::default(), 20, 30.0), 20, "{policy:?}");
        if policy == ArsPolicy::Linear {
            assert_eq!(out.policy.widths(), [4, sip_train::train::ars::LINEAR_HIDDEN, 2]);
        }
    }
}

/// The default, robust, recipe: a claim on held-out episodes of the rig scenario (fresh plants,
/// sensing, delay, play and random taps from `sip eval`'s own seeds), not the gate's.
#[test]
fn the_default_policy_survives_held_out_rig_episodes() {
    let out = train(&TrainConfig { seed: 7, ..TrainConfig::default() }, &AtomicBool::new(false), &mut |_| {}).unwrap();
    assert!(out.success && out.gate.passed, "{:?}", out.stop);
    // Odd, as the plant is: the mirrored state gets the mirrored voltage, and the origin none
    // (up to the f32 rounding of the pairs' sums in another order).
    let f32_net = out.policy.to_f32();
    let net = f32_net.as_ref();
    for k in 0..200 {
        let t = k as f64 * 0.37;
        let s = [0.1 * t.sin(), 0.15 * (1.3 * t).cos(), 0.8 * (0.7 * t).sin(), 2.0 * (2.1 * t).cos()];
        let (u, m) = (net.mean_action(&s), net.mean_action(&s.map(|v| -v)));
        assert!((u + m).abs() <= 1e-4 * u.abs().max(1.0), "{s:?}: {u} and {m}");
    }
    assert!(net.mean_action(&[0.0; 4]).abs() <= 1e-5, "a voltage at the origin");
    let mut c = policy_controller(&out.policy).unwrap();
    let settings = ScenarioSettings { episodes: 20, seed: 31337, ..Default::default() };
    for s in [sip_train::evaluate::Scenario::Rig, sip_train::evaluate::Scenario::Play1V] {
        let r = run_scenario(&mut *c, &EnvConfig::default(), s, &settings, None, &|| false).unwrap();
        assert_eq!(r.survived, 20, "{s:?}: {r:?}");
    }
}

/// PPO's validations on the robust gate never take more than their share of the run's
/// env-steps (a validation runs only when it fits at its longest), the candidates turned away
/// are counted, and without a share the same run validates more.
#[test]
fn ppo_validations_keep_within_their_share_of_the_env_steps() {
    let run = |share: f64| {
        let mut cfg = TrainConfig { seed: 0, max_trials: 6000, ..TrainConfig::default().with_algo(Algo::Ppo) };
        let AlgoConfig::Ppo(p) = &mut cfg.algo else { unreachable!() };
        p.validation_share = share;
        train(&cfg, &AtomicBool::new(false), &mut |_| {}).unwrap()
    };
    let free = run(0.0);
    let free_share = free.gate.steps as f64 / (free.steps + free.gate.steps) as f64;
    assert_eq!(free.gate.skipped, 0);
    assert!(free_share > 0.2, "without a share the validations took {free_share:.3} (the test needs more)");
    let held = run(0.1);
    let total = (held.steps + held.gate.steps) as f64;
    assert!(held.gate.attempts > 0, "{:?}", held.gate);
    assert!(held.gate.steps as f64 <= 0.1 * total, "{} of {total}", held.gate.steps);
    assert!(
        held.gate.skipped > 0 && held.gate.attempts < free.gate.attempts,
        "{:?} against {:?}",
        held.gate,
        free.gate
    );
    // A share of all the steps or more, or not a number, is refused, naming the setting.
    for bad in [1.0, -0.1, f64::NAN] {
        let mut cfg = TrainConfig::default().with_algo(Algo::Ppo);
        let AlgoConfig::Ppo(p) = &mut cfg.algo else { unreachable!() };
        p.validation_share = bad;
        let e = cfg.validate().unwrap_err().to_string();
        assert!(e.contains("algo.validation_share"), "{bad}: {e}");
    }
}

#[test]
fn an_odd_policy_is_refused_where_it_cannot_be_odd() {
    let odd = AlgoConfig::Ars(ArsConfig { policy: ArsPolicy::OddMlp, ..ArsConfig::default() });
    let base = TrainConfig { algo: odd, max_trials: 10, ..TrainConfig::preset(Preset::Nominal) };
    let centred = AlgoConfig::Ars(ArsConfig { policy: ArsPolicy::OddMlp, center_states: true, ..ArsConfig::default() });
    for (cfg, names) in [
        (TrainConfig { hidden: 63, ..base.clone() }, "hidden"),
        (TrainConfig { algo: centred, ..base.clone() }, "center_states"),
    ] {
        let Err(e) = train(&cfg, &AtomicBool::new(false), &mut |_| {}) else { panic!("{names}: not refused") };
        assert!(e.to_string().contains(names), "{e}");
    }
}

#[test]
fn folding_the_normalisation_is_exact_and_a_linear_policy_is_an_exact_network() {
    use rand::SeedableRng;
    let mut rng = rand_pcg::Pcg64::seed_from_u64(9);
    let p = GaussianPolicy::init(
        InputLayout::State,
        &[32],
        Activation::Relu,
        InitScheme::Glorot,
        1.0,
        vec![1.0; 4],
        GaussianHead::volts(10.0),
        &mut rng,
    )
    .unwrap();
    let (mean, std) = ([0.01, -0.02, 0.1, 0.3], [0.05, 0.02, 0.2, 0.8]);
    let f = p.fold_normalisation(&mean, &std);
    let dist = |p: &GaussianPolicy, s: &[f64; 4]| {
        let mut x = [0.0; 4];
        p.features_into(s, &mut x);
        p.distribution(&x).unwrap()
    };
    for k in 0..50 {
        let s = [0.01 * k as f64, -0.003 * k as f64, 0.02, (k as f64 * 0.3).sin()];
        let n: [f64; 4] = std::array::from_fn(|i| (s[i] - mean[i]) / std[i]);
        let (a, b) = (dist(&p, &n), dist(&f, &s));
        assert!((a.0 - b.0).abs() < 1e-12 && (a.1 - b.1).abs() < 1e-12, "{a:?} {b:?}");
    }
    // A linear ARS policy, saved: the f32 network's mean is the linear law.
    let mut cfg = TrainConfig { max_trials: 64, ..TrainConfig::preset(Preset::Nominal).with_algo(Algo::Ars) };
    cfg.gate.episodes = 0;
    let out = train(&cfg, &AtomicBool::new(false), &mut |_| {}).unwrap();
    let net = out.policy.to_f32();
    let (w1, b1) = (&out.policy.layers[0].w[0], &out.policy.layers[0].b);
    let k = &out.policy.obs_scale;
    for j in 0..50 {
        let s = [0.002 * j as f64, 0.01 * (j as f64).cos(), -0.05, 0.1 * (j as f64).sin()];
        let z: f64 = (0..4).map(|i| w1[i] * s[i] * k[i]).sum::<f64>() + b1[0];
        let linear = z * out.policy.head.mean_scale;
        let got = net.as_ref().mean_action(&s.map(|v| v as f32 as f64)) as f64;
        assert!((got - linear).abs() < 1e-4 * (1.0 + linear.abs()), "{got} vs {linear}");
    }
}

#[test]
fn a_sweep_over_algorithms_gives_each_its_grid_and_the_same_bits_whatever_the_thread_count() {
    use sip_train::train::sweep::{SweepConfig, run_sweep, summarise};
    let base = TrainConfig { max_trials: 120, ..TrainConfig::preset(Preset::Nominal) };
    let cfg = SweepConfig {
        algos: Algo::ALL.map(|a| base.with_algo(a).algo).to_vec(),
        lrs: None,
        gammas: Some(vec![0.95, 0.99]),
        seeds: 2,
        base: base.clone(),
    };
    // VPG and PPO: one lr (their own) x two gammas; ARS: one step size, no gamma axis.
    assert_eq!(cfg.runs(), (2 + 2 + 1) * 2);
    let run = |threads| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        let mut r = pool.install(|| run_sweep(&cfg, &AtomicBool::new(false), &|_| {})).unwrap();
        r.runs.iter_mut().for_each(|x| x.wall_seconds = 0.0);
        r
    };
    let one = run(1);
    assert_eq!(one, run(2));
    let algos: Vec<&str> = one.runs.iter().map(|r| r.algo).collect();
    assert_eq!(algos, ["vpg", "vpg", "vpg", "vpg", "ppo", "ppo", "ppo", "ppo", "ars", "ars"]);
    let lr = |a: Algo| base.with_algo(a).lr();
    assert_eq!((one.runs[0].lr, one.runs[0].gamma), (lr(Algo::Vpg), Some(0.95)));
    assert_eq!((one.runs[6].lr, one.runs[6].gamma), (lr(Algo::Ppo), Some(0.99)));
    assert_eq!((one.runs[9].lr, one.runs[9].gamma, one.runs[9].seed), (lr(Algo::Ars), None, base.seed + 1));
    // Each row is the run `sip train` would make with the same settings.
    let ars = TrainConfig { seed: base.seed + 1, ..base.with_algo(Algo::Ars) };
    let alone = train(&ars, &AtomicBool::new(false), &mut |_| {}).unwrap();
    assert_eq!(
        (alone.trials, alone.steps, alone.success),
        (one.runs[9].trials, one.runs[9].steps, one.runs[9].success)
    );
    let (cells, stats) = summarise(&cfg, &one.runs);
    assert_eq!(cells.len(), 5);
    assert_eq!(stats.iter().map(|s| (s.algo, s.runs)).collect::<Vec<_>>(), [("vpg", 4), ("ppo", 4), ("ars", 2)]);
    // Duplicate or missing algorithms name the setting.
    let ars = base.with_algo(Algo::Ars).algo;
    let other_ars = AlgoConfig::Ars(ArsConfig { directions: 4, ..ArsConfig::default() });
    for algos in [vec![], vec![ars, other_ars]] {
        let bad = SweepConfig { algos, ..cfg.clone() };
        assert!(matches!(bad.validate(), Err(sip_train::Error::Config { field, .. }) if field == "algos"));
    }
}

#[test]
fn sweep_spreads_are_median_nearest_rank_p90_and_worst_of_the_successful_runs() {
    use sip_train::train::sweep::{RunResult, SweepConfig, summarise};
    let ars = Preset::Default.algo(Algo::Ars);
    let cfg = SweepConfig { algos: vec![ars], lrs: None, gammas: None, seeds: 11, ..SweepConfig::default() };
    let row = |i: u32, success: bool| RunResult {
        algo: "ars",
        lr: cfg.base.with_algo(Algo::Ars).lr(),
        gamma: None,
        seed: i as u64,
        outcome: if success { "success" } else { "trial_cap" },
        success,
        trials: 10 * i,
        steps: 100 * i as u64,
        restarts: 0,
        wall_seconds: i as f64,
    };
    // Ten successes with 10..100 trials, and one failure at the cap that must not count.
    let rows: Vec<RunResult> = (1..=10).map(|i| row(i, true)).chain([row(1000, false)]).collect();
    let (cells, stats) = summarise(&cfg, &rows);
    let a = &stats[0];
    assert_eq!((a.trials.median, a.trials.p90, a.trials.worst), (55.0, 90.0, 100.0));
    assert_eq!((a.steps.median, a.steps.p90), (550.0, 900.0));
    assert!((a.steps.ratio() - 900.0 / 550.0).abs() < 1e-12);
    assert!((a.overall.success_rate - 10.0 / 11.0).abs() < 1e-12);
    assert_eq!((a.overall.best_trials, cells[0].runs), (10, 11));
}

/// Issue 24.4: the algorithm and its settings are one tagged table, `[algo]` with `name`; a key
/// of another algorithm is refused by the table itself, a change of algorithm takes the
/// preset's settings of the new one, and files of the earlier form still read.
#[test]
fn the_algorithm_is_one_tagged_table_and_files_of_the_earlier_form_still_read() {
    let over = |cfg: &TrainConfig, v: serde_json::Value| cfg.with_overrides(v.as_object().unwrap());
    let field = |r: Result<TrainConfig, sip_train::Error>| match r {
        Err(sip_train::Error::Config { field, problem }) => format!("{field}: {problem}"),
        other => panic!("expected an error, got {other:?}"),
    };
    for preset in Preset::ALL {
        let cfg = TrainConfig::preset(preset);
        let text = toml::to_string(&cfg).unwrap();
        assert!(text.contains(&format!("[algo]\nname = \"{}\"\n", cfg.algo.name())), "{text}");
        assert!(!text.contains("[vpg]") && !text.contains("[ppo]") && !text.contains("[ars]"));
        // What a run writes reads back to the same settings.
        let table: toml::Table = toml::from_str(&text).unwrap();
        let back = over(&cfg, serde_json::to_value(table).unwrap()).unwrap();
        assert_eq!(back, cfg, "{}", preset.name());
    }
    let robust = TrainConfig::default();
    // A change of algorithm takes the preset's settings of it (the robust PPO restarts).
    let ppo = over(&robust, json!({"algo": {"name": "ppo", "clip": 0.1}})).unwrap();
    let AlgoConfig::Ppo(p) = ppo.algo else { panic!("{:?}", ppo.algo) };
    assert_eq!((p.clip, p.restart_after), (0.1, 100_000));
    assert_eq!(over(&robust, json!({"algo": "ppo"})).unwrap(), robust.with_algo(Algo::Ppo));
    // The run's algorithm keeps its own settings; a key of another one is named.
    let tuned = over(&ppo, json!({"algo": {"epochs": 7}})).unwrap();
    assert!(matches!(tuned.algo, AlgoConfig::Ppo(q) if q.epochs == 7 && q.clip == 0.1));
    assert!(field(over(&robust, json!({"algo": {"clip": 0.1}}))).starts_with("algo.clip: is not a setting of ars"));
    assert!(field(over(&robust, json!({"algo": {"name": "sgd"}}))).starts_with("algo.name: must be vpg, ppo or ars"));
    assert!(field(over(&robust, json!({"algo": 3}))).starts_with("algo: must be a table"));
    assert!(field(over(&robust, json!({"algo": {"name": "vpg", "lr": "fast"}}))).starts_with("algo.lr: invalid type"));
    // The earlier form: a table named after the run's algorithm sets its keys, one of another
    // algorithm is an error naming it, and a whole file as sip wrote it reads.
    let a = over(&robust, json!({"ars": {"directions": 16, "top": 2}})).unwrap();
    assert!(matches!(a.algo, AlgoConfig::Ars(s) if s.directions == 16 && s.top == 2 && s.step == 0.02));
    let e = field(over(&robust, json!({"ppo": {"clip": 0.1}})));
    assert_eq!(e, "ppo.clip: belongs to algo ppo, but this run's algo is ars");
    let old = json!({
        "algo": "ppo",
        "vpg": {"lr": 0.5},
        "ppo": {"n_envs": 8, "minibatches": 2},
        "ars": {"directions": 3, "top": 1},
    });
    let read = over(&TrainConfig::preset(Preset::Nominal), old).unwrap();
    assert!(matches!(read.algo, AlgoConfig::Ppo(q) if q.n_envs == 8 && q.minibatches == 2 && q.restart_after == 0));
}
