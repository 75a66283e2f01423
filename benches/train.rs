//! Training throughput on one thread, everything included (sampling, plant, forward, backward,
//! Adam): target at least 1M env-steps/s (issue 4). Each iteration is a whole training run of the
//! default configuration (seed 0, to success); throughput counts its environment steps.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use sip_train::{TrainConfig, train};
use std::sync::atomic::AtomicBool;

fn training(c: &mut Criterion) {
    let mut g = c.benchmark_group("train");
    g.sample_size(20);
    for seed in [0u64, 5] {
        let cfg = TrainConfig { seed, ..Default::default() };
        let steps = train(&cfg, &AtomicBool::new(false), &mut |_| {}).unwrap().steps;
        g.throughput(Throughput::Elements(steps));
        g.bench_function(format!("default_seed_{seed}_{steps}_steps"), |b| {
            b.iter(|| train(&cfg, &AtomicBool::new(false), &mut |_| {}).unwrap().trials)
        });
    }
    g.finish();
}

criterion_group!(benches, training);
criterion_main!(benches);
