//! Training throughput, everything included (sampling, plant, forward, backward, Adam, the
//! gate's validation episodes). Each iteration is a whole training run to success; throughput
//! counts its environment steps.
//!
//! - `vpg`: the paper's task (`--preset nominal`), one thread: target at least 1M env-steps/s
//!   (issue 4).
//! - `ppo`: PPO (rollout + GAE + minibatch epochs) on the paper's task, 1 and 2 threads: the
//!   issue-15 target is 5M env-steps/s on one core.
//! - `ars`: the robust default (ARS on the network, every imperfection, the gate), 1 and 2
//!   threads.
//!
//! - `swingup`: the learned swing-up's PPO (`--task swingup`: the f32 5-64-64-2 network, the
//!   rollout, GAE, 5 epochs of 32 minibatches and the gate) over its first 500 episodes, one
//!   thread; the whole run to the gate is timed by `train --task swingup` (docs/baselines.md).
//!
//! Results do not depend on the thread count (tested), so the scaling rows time the same work.

use criterion::{BenchmarkGroup, Criterion, Throughput, criterion_group, criterion_main, measurement::WallTime};
use sip_train::{Algo, Preset, TrainConfig, train};
use std::sync::atomic::AtomicBool;

fn run(cfg: &TrainConfig) -> u64 {
    let out = train(cfg, &AtomicBool::new(false), &mut |_| {}).unwrap();
    assert!(out.success, "the benchmarked run must succeed");
    out.steps + out.gate.steps
}

fn bench(g: &mut BenchmarkGroup<'_, WallTime>, name: &str, cfg: &TrainConfig, threads: usize) {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    let steps = pool.install(|| run(cfg));
    g.throughput(Throughput::Elements(steps));
    g.bench_function(format!("{name}_{threads}_threads_{steps}_steps"), |b| b.iter(|| pool.install(|| run(cfg))));
}

fn training(c: &mut Criterion) {
    let nominal = TrainConfig::preset(Preset::Nominal);
    let mut g = c.benchmark_group("train");
    g.sample_size(20);
    for seed in [0u64, 5] {
        bench(&mut g, &format!("vpg_nominal_seed_{seed}"), &TrainConfig { seed, ..nominal.clone() }, 1);
    }
    g.sample_size(10);
    for threads in [1, 2] {
        bench(&mut g, "ppo_nominal_seed_0", &nominal.with_algo(Algo::Ppo), threads);
    }
    for threads in [1, 2] {
        bench(&mut g, "ars_default_seed_0", &TrainConfig::default(), threads);
    }
    g.finish();
    let swing = TrainConfig { max_trials: 500, ..TrainConfig::preset(Preset::SwingUp) };
    let out = sip_train::train(&swing, &AtomicBool::new(false), &mut |_| {}).unwrap();
    let mut g = c.benchmark_group("swingup");
    g.sample_size(10);
    g.throughput(Throughput::Elements(out.steps + out.gate.steps));
    g.bench_function(format!("ppo_500_episodes_{}_steps", out.steps + out.gate.steps), |b| {
        b.iter(|| sip_train::train(&swing, &AtomicBool::new(false), &mut |_| {}).unwrap())
    });
    g.finish();
}

criterion_group!(benches, training);
criterion_main!(benches);
