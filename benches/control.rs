//! Controller cost per call (LQR, PID, SDRE, the policy's mean action) and `sip eval`
//! throughput (nominal 10 s episodes per second), issue 7.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use sip_control::{Controller, Lqr, LqrDesign, LqrWeights, Pid, PidGains, Sdre};
use sip_dynamics::{EnvConfig, Params, SamplePeriod};
use sip_train::evaluate::{Scenario, ScenarioSettings, run_scenario};
use std::hint::black_box;

fn observations() -> Vec<[f64; 4]> {
    (0..256)
        .map(|i| {
            let t = i as f64 * 0.05;
            [0.05 * t.sin(), 0.08 * t.cos(), 0.2 * t.sin(), 0.5 * t.cos()]
        })
        .collect()
}

fn per_call<C: Controller>(
    g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    name: &str,
    mut c: C,
) {
    let obs = observations();
    let mut k = 0usize;
    g.bench_function(name, |b| {
        b.iter(|| {
            k = (k + 1) & 255;
            c.control(black_box(&obs[k]))
        })
    });
}

/// A policy trained with the default settings (seed 0), so that eval episodes run their full
/// length as a deployed policy's would.
fn policy() -> sip_policy::file::NetF32 {
    let stop = std::sync::atomic::AtomicBool::new(false);
    let out = sip_train::train(&sip_train::TrainConfig::default(), &stop, &mut |_| {}).unwrap();
    assert!(out.success);
    out.policy.to_f32()
}

fn controllers(c: &mut Criterion) {
    let p = Params::default();
    let lqr = Lqr::new(&p, &LqrWeights::QUANSER, LqrDesign::Discrete { dt: SamplePeriod::PAPER }).unwrap();
    let mut g = c.benchmark_group("controller_call");
    per_call(&mut g, "lqr", lqr);
    per_call(&mut g, "pid", Pid::new(PidGains::default(), SamplePeriod::PAPER).unwrap());
    per_call(&mut g, "sdre", Sdre::new(&p, &LqrWeights::QUANSER).unwrap());
    per_call(&mut g, "policy_h64", policy());
    g.finish();

    let mut g = c.benchmark_group("eval_nominal_episodes");
    let set = ScenarioSettings { episodes: 20, ..Default::default() };
    g.throughput(Throughput::Elements(20));
    let base = EnvConfig::default();
    g.bench_function("lqr", |b| {
        let mut c = lqr;
        b.iter(|| run_scenario(&mut c, &base, Scenario::Nominal, &set, None, &|| false).unwrap())
    });
    g.bench_function("policy_h64", |b| {
        let mut c = policy();
        b.iter(|| run_scenario(&mut c, &base, Scenario::Nominal, &set, None, &|| false).unwrap())
    });
    g.sample_size(10);
    g.bench_function("sdre", |b| {
        let mut c = Sdre::new(&p, &LqrWeights::QUANSER).unwrap();
        b.iter(|| run_scenario(&mut c, &base, Scenario::Nominal, &set, None, &|| false).unwrap())
    });
    g.finish();
}

criterion_group!(benches, controllers);
criterion_main!(benches);
