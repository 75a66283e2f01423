//! Policy costs: `mean_action` latency of the deployed inference (target at most 100 ns,
//! issue 3), forward + backward over a 500-step episode (reported per step), and PPO's two
//! minibatch gradients (the clipped surrogate of the policy and the value network's squared
//! error, 512 samples); the swing-up's 5-64-64-2 network: its PPO minibatch gradient (128
//! samples) in f64 and f32, and the product at its heart, `matrixmultiply` against plain loops.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use rand::SeedableRng;
use sip_policy::InitScheme;
use sip_policy::gaussian::GaussianPolicy;
use sip_policy::mlp::{Mlp, MlpWorkspace, Scalar};
use sip_policy::net::{Activation, GaussianHead, InputLayout};
use std::hint::black_box;

fn policy(c: &mut Criterion) {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(0);
    let t: GaussianPolicy = GaussianPolicy::init(
        InputLayout::State,
        &[64],
        Activation::Relu,
        InitScheme::Pytorch,
        1.0,
        vec![1.0; 4],
        GaussianHead::volts(10.0),
        &mut rng,
    )
    .unwrap();
    let f = t.to_network().to_f32();
    let p = f.as_ref();
    let mut g = c.benchmark_group("policy");
    let mut k = 0u32;
    g.bench_function("mean_action_h64", |b| {
        b.iter(|| {
            k = k.wrapping_add(1);
            let x = (k & 255) as f64 * 1e-3;
            p.mean_action(black_box(&[x, -x, 0.5 * x, 0.1]))
        })
    });
    g.bench_function("distribution_h64", |b| b.iter(|| p.distribution(black_box(&[0.01, 0.02, -0.1, 0.3]))));
    let obs: Vec<[f64; 4]> = (0..500)
        .map(|i| {
            let x = i as f64 * 0.01;
            [0.05 * x.sin(), 0.05 * x.cos(), 0.2 * x.sin(), 0.3 * x.cos()]
        })
        .collect();
    let actions: Vec<f64> = (0..500).map(|i| (i as f64 * 0.3).sin()).collect();
    let weights: Vec<f64> = (0..500).map(|i| 1.0 - i as f64 / 250.0).collect();
    let mut grad = vec![0.0; t.net.num_params()];
    let mut ws = MlpWorkspace::default();
    let feats = obs.as_flattened();
    g.throughput(Throughput::Elements(500));
    g.bench_function("forward_backward_500_steps", |b| {
        b.iter(|| t.vpg_loss_and_grad(black_box(feats), &actions, &weights, 0.0, &mut grad, &mut ws).unwrap().loss)
    });
    let n = 512;
    let obs: Vec<[f64; 4]> = obs.iter().cycle().take(n).copied().collect();
    let obs = obs.as_flattened();
    let actions: Vec<f64> = (0..n).map(|i| (i as f64 * 0.3).sin()).collect();
    let logp_old: Vec<f64> = (0..n).map(|i| -1.0 - 0.1 * (i as f64 * 0.7).cos()).collect();
    let adv: Vec<f64> = (0..n).map(|i| (i as f64 * 0.11).sin()).collect();
    g.throughput(Throughput::Elements(n as u64));
    g.bench_function("ppo_surrogate_grad_512", |b| {
        b.iter(|| t.ppo_loss_and_grad(black_box(obs), &actions, &logp_old, &adv, 0.2, 0.0, &mut grad, &mut ws).unwrap())
    });
    let v: Mlp = Mlp::init(&[4, 64, 1], Activation::Relu, InitScheme::Pytorch, 1.0, &mut rng).unwrap();
    let mut vgrad = vec![0.0; v.num_params()];
    let mut vws = MlpWorkspace::default();
    g.bench_function("value_grad_512", |b| {
        b.iter(|| v.value_loss_and_grad(black_box(obs), &adv, &mut vgrad, &mut vws).unwrap())
    });
    g.finish();
    mlp(c);
}

/// The swing-up's network: the minibatch gradient in both scalars, and the dense product by
/// `matrixmultiply` beside the loops it replaces.
fn mlp(c: &mut Criterion) {
    fn grad<T: Scalar>(g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>, name: &str) {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(1);
        let head = GaussianHead { mean_scale: 10.0, std_scale: 3.0, std_floor: 0.05 };
        let m: GaussianPolicy<T> = GaussianPolicy::init(
            InputLayout::SinCos,
            &[64, 64],
            Activation::Relu,
            InitScheme::Pytorch,
            0.01,
            vec![1.0; 5],
            head,
            &mut rng,
        )
        .unwrap();
        let n = 128;
        let x: Vec<T> = (0..n * 5).map(|i| T::from_f64((i as f64 * 0.37).sin())).collect();
        let actions: Vec<f64> = (0..n).map(|i| (i as f64 * 0.3).sin()).collect();
        let logp_old: Vec<f64> = (0..n).map(|i| -1.0 - 0.1 * (i as f64 * 0.7).cos()).collect();
        let adv: Vec<f64> = (0..n).map(|i| (i as f64 * 0.11).sin()).collect();
        let mut gr = vec![T::ZERO; m.net.num_params()];
        let mut ws = MlpWorkspace::default();
        g.throughput(Throughput::Elements(n as u64));
        g.bench_function(name, |b| {
            b.iter(|| {
                m.ppo_loss_and_grad(black_box(&x), &actions, &logp_old, &adv, 0.2, 0.0, &mut gr, &mut ws).unwrap()
            })
        });
    }
    let mut g = c.benchmark_group("mlp");
    grad::<f64>(&mut g, "swingup_ppo_grad_128_f64");
    grad::<f32>(&mut g, "swingup_ppo_grad_128_f32");
    // C (128 x 64) = A (128 x 64) B^T, B 64 x 64 row-major: a hidden layer's forward product.
    let (n, k, o) = (128usize, 64usize, 64usize);
    let a: Vec<f64> = (0..n * k).map(|i| (i as f64 * 0.1).sin()).collect();
    let w: Vec<f64> = (0..o * k).map(|i| (i as f64 * 0.2).cos()).collect();
    let mut out = vec![0.0; n * o];
    g.throughput(Throughput::Elements((n * k * o) as u64));
    g.bench_function("gemm_128x64x64_matrixmultiply", |b| {
        b.iter(|| {
            // SAFETY: every operand's n x k, k x o and n x o elements lie inside its vector.
            unsafe {
                matrixmultiply::dgemm(
                    n,
                    k,
                    o,
                    1.0,
                    a.as_ptr(),
                    k as isize,
                    1,
                    w.as_ptr(),
                    1,
                    k as isize,
                    0.0,
                    out.as_mut_ptr(),
                    o as isize,
                    1,
                );
            }
            black_box(out[0])
        })
    });
    g.bench_function("gemm_128x64x64_loops", |b| {
        b.iter(|| {
            for (row, x) in out.chunks_exact_mut(o).zip(a.chunks_exact(k)) {
                for (y, wr) in row.iter_mut().zip(w.chunks_exact(k)) {
                    *y = wr.iter().zip(x).map(|(p, q)| p * q).sum();
                }
            }
            black_box(out[0])
        })
    });
    g.finish();
}

criterion_group!(benches, policy);
criterion_main!(benches);
