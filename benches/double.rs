//! The double pendulum's plant throughput: `DipEnv::step` latency and `DipBatchEnv::step`
//! env-steps/s at 1024 environments, on the nominal plant and under the rig's imperfections
//! (three quantised encoders and the filter, a sample of delay, plants within +-20 %) and with
//! dry friction on all three bearings (the friction solver of `sip_dynamics::mechanism` every
//! step), episode ends and resets included. A bench of its own: in `benches/dynamics.rs` its code moved the
//! single pendulum's `Env::step` figure by 8 % (code layout, not the library).

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use sip_dynamics::Params;
use sip_dynamics::dip::{DipParams, UpperLink};
use sip_dynamics::dip_env::{DipBatchEnv, DipEnv, DipEnvConfig, DipRandomization, DipSensorConfig};
use std::hint::black_box;

fn dip_step(c: &mut Criterion) {
    let mut g = c.benchmark_group("dip_step");
    let rig = DipEnvConfig {
        sensor: DipSensorConfig::realistic([0.0; 3]),
        action_delay: 1,
        randomization: DipRandomization::uncertain(0.2),
        ..DipEnvConfig::default()
    };
    let d = DipParams::default();
    let dry = DipParams { ip02: Params { fc: 0.6, tc: 0.001, ..d.ip02 }, upper: UpperLink { tc2: 0.001, ..d.upper } };
    let friction = DipEnvConfig { params: dry, ..DipEnvConfig::default() };
    let mut k = 0u32;
    for (name, cfg) in [("nominal", DipEnvConfig::default()), ("rig", rig), ("friction", friction)] {
        let mut env = DipEnv::new(cfg, 0).unwrap();
        g.throughput(Throughput::Elements(1));
        g.bench_function(format!("env_{name}"), |b| {
            b.iter(|| {
                k = k.wrapping_add(1);
                let v = if k & 8 == 0 { 1.5 } else { -1.5 };
                match env.step(black_box(v)) {
                    Ok(s) if !(s.terminated || s.truncated) => s.state.x,
                    _ => env.reset(None).x,
                }
            })
        });
        let n = 1024;
        let mut batch = DipBatchEnv::new(cfg, n, 0).unwrap();
        let volts: Vec<f64> = (0..n).map(|i| if i % 2 == 0 { 1.5 } else { -1.5 }).collect();
        g.throughput(Throughput::Elements(n as u64));
        g.bench_function(format!("batch_{name}_1024"), |b| {
            b.iter(|| {
                batch.step(black_box(&volts)).unwrap();
                black_box(batch.observations()[0])
            })
        });
    }
    g.finish();
}

criterion_group!(benches, dip_step);
criterion_main!(benches);
