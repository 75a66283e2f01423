//! Policy costs: `mean_action` latency of the deployed inference (target at most 100 ns,
//! issue 3), forward + backward over a 500-step episode (reported per step), and PPO's two
//! minibatch gradients (the clipped surrogate of the policy and the value network's squared
//! error, 512 samples); the swing-up's 5-64-64-2 network: its PPO minibatch gradient (128
//! samples) in f64 and f32, and the products at its heart: sip's kernel (`gemm`) beside
//! `matrixmultiply`, which computed them before, on the minibatch's shapes.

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

/// The swing-up's network: the minibatch gradient in both scalars, and its dense products by
/// `sip_policy::gemm` beside `matrixmultiply`.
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
    // The f32 products of a 64-sample minibatch of the 5-64-64-2 network (the swing-up's): a
    // hidden layer's forward pass C += H W^T, its weight gradient delta^T H and its input
    // gradient delta W, each m x k x n with (row, column) strides.
    use sip_policy::gemm::{Mat, Shape, gemm_f32};
    type Strides = (usize, usize);
    type Product = (&'static str, (usize, usize, usize), Strides, Strides, bool);
    let shapes: [Product; 3] = [
        ("forward", (64, 64, 64), (64, 1), (1, 64), true),
        ("weight_grad", (64, 64, 64), (1, 64), (64, 1), false),
        ("input_grad", (64, 64, 64), (64, 1), (64, 1), false),
    ];
    for (name, (m, k, n), (rsa, csa), (rsb, csb), accumulate) in shapes {
        let a: Vec<f32> = (0..m * k).map(|i| (i as f32 * 0.1).sin()).collect();
        let b: Vec<f32> = (0..k * n).map(|i| (i as f32 * 0.2).cos()).collect();
        let mut out = vec![0.0f32; m * n];
        g.throughput(Throughput::Elements((m * k * n) as u64));
        g.bench_function(format!("gemm_{name}_64x64x64_f32_sip"), |bench| {
            bench.iter(|| {
                let (x, y) = (Mat { data: &a, rs: rsa, cs: csa }, Mat { data: &b, rs: rsb, cs: csb });
                gemm_f32(Shape { m, k, n, accumulate }, x, y, &mut out, n, 1);
                black_box(out[0])
            })
        });
        g.bench_function(format!("gemm_{name}_64x64x64_f32_matrixmultiply"), |bench| {
            bench.iter(|| {
                // SAFETY: every operand's m x k, k x n and m x n elements lie inside its vector.
                unsafe {
                    matrixmultiply::sgemm(
                        m,
                        k,
                        n,
                        1.0,
                        a.as_ptr(),
                        rsa as isize,
                        csa as isize,
                        b.as_ptr(),
                        rsb as isize,
                        csb as isize,
                        if accumulate { 1.0 } else { 0.0 },
                        out.as_mut_ptr(),
                        n as isize,
                        1,
                    );
                }
                black_box(out[0])
            })
        });
    }
    g.finish();
}

criterion_group!(benches, policy);
criterion_main!(benches);
