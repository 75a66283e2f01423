//! Plant throughput: `Env::step` latency and `BatchEnv::step` env-steps/s (the double
//! pendulum's are `benches/double.rs`).
//!
//! Targets (issue 2): `Env::step` at most 30 ns; `BatchEnv::step` at least 100M env-steps/s on
//! one core from 1024 envs up. Both run the default (nominal) configuration with episode ends and resets
//! included, as training sees them.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use sip_dynamics::{BatchEnv, Env, EnvConfig, Integrator};
use std::hint::black_box;

fn env_step(c: &mut Criterion) {
    let mut g = c.benchmark_group("env_step");
    let mut k = 0u32;
    for integrator in [Integrator::SemiImplicitEuler, Integrator::Rk4] {
        let cfg = EnvConfig { integrator, ..Default::default() };
        let mut env = Env::new(cfg, 0).unwrap();
        g.throughput(Throughput::Elements(1));
        g.bench_function(integrator.name(), |b| {
            b.iter(|| {
                k = k.wrapping_add(1);
                let v = if k & 8 == 0 { 1.5 } else { -1.5 };
                match env.step(black_box(v)) {
                    Ok(s) if !(s.terminated || s.truncated) => s.state.x,
                    _ => env.reset(None).x,
                }
            })
        });
    }
    // The step alone: no episode ends (limits out of reach), so no resets in the loop.
    let cfg = EnvConfig { x_limit: 1e300, alpha_limit: 1e300, max_steps: 0, ..Default::default() };
    let mut env = Env::new(cfg, 0).unwrap();
    g.bench_function("semi-implicit_step_only", |b| {
        b.iter(|| {
            k = k.wrapping_add(1);
            let v = if k & 8 == 0 { 1.5 } else { -1.5 };
            env.step(black_box(v)).map(|s| s.state.x).unwrap_or(0.0)
        })
    });
    g.finish();
}

fn batch_step(c: &mut Criterion) {
    let mut g = c.benchmark_group("batch_step");
    for n in [1usize, 64, 1024, 16384] {
        let mut batch = BatchEnv::new(EnvConfig::default(), n, 0).unwrap();
        let volts: Vec<f64> = (0..n).map(|i| if i % 2 == 0 { 1.5 } else { -1.5 }).collect();
        g.throughput(Throughput::Elements(n as u64));
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| {
                batch.step(black_box(&volts)).unwrap();
                black_box(batch.observations()[0])
            })
        });
    }
    g.finish();
}

criterion_group!(benches, env_step, batch_step);
criterion_main!(benches);
