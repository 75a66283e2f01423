//! The training path: gradients against finite differences and an independent numpy
//! implementation, Adam against hand-computed steps.
#![cfg(feature = "train")]

use rand::SeedableRng;
use sip_policy::InitScheme;
use sip_policy::file::Dense;
use sip_policy::gaussian::GaussianPolicy;
use sip_policy::mlp::{Mlp, MlpWorkspace};
use sip_policy::net::{Activation, GaussianHead, InputLayout};
use sip_policy::optim::Adam;

type Workspace = MlpWorkspace<f64>;

fn golden_policy() -> GaussianPolicy {
    let layers = [
        Dense {
            w: vec![vec![0.5, -1.2, 0.3, 0.8], vec![-0.7, 2.0, -0.4, 0.1], vec![0.9, 0.6, 1.1, -1.5]],
            b: vec![0.1, -0.2, 0.05],
            activation: Activation::Relu,
        },
        Dense {
            w: vec![vec![1.3, -0.8, 0.6], vec![-0.4, 0.7, 0.2]],
            b: vec![0.02, -0.3],
            activation: Activation::Identity,
        },
    ];
    let head = GaussianHead { mean_scale: 10.0, std_scale: 10.0, std_floor: 1e-3 };
    GaussianPolicy::from_layers(InputLayout::State, &layers, vec![2.0, 1.0, 0.5, 1.0], head).unwrap()
}

/// A fresh 4-`h`-2 ReLU policy (the paper's shape) on the state layout.
fn fresh(h: usize, scheme: InitScheme, head: GaussianHead, rng: &mut rand_pcg::Pcg64) -> GaussianPolicy {
    GaussianPolicy::init(InputLayout::State, &[h], Activation::Relu, scheme, 1.0, vec![1.0; 4], head, rng).unwrap()
}

/// The scaled features of every state, row after row.
fn feats(p: &GaussianPolicy, obs: &[[f64; 4]]) -> Vec<f64> {
    let mut f = Vec::new();
    for o in obs {
        p.features(o, &mut f);
    }
    f
}

fn value_net(h: usize, rng: &mut rand_pcg::Pcg64) -> Mlp {
    Mlp::init(&[4, h, 1], Activation::Relu, InitScheme::Pytorch, 1.0, rng).unwrap()
}

const OBS: [[f64; 4]; 4] =
    [[0.01, 0.02, -0.03, 0.04], [0.1, -0.05, 0.2, 0.3], [-0.2, 0.1, 0.05, -0.4], [0.3, 0.15, -0.1, 0.6]];
const ACTIONS: [f64; 4] = [0.5, -2.0, 3.0, -1.0];
const WEIGHTS: [f64; 4] = [1.2, 0.4, -0.3, -1.3];
const EPS: f64 = 0.05;

// Produced by tests/golden/make_golden.py (numpy, float64), an independent matrix-form
// implementation of the same loss; see the script's docstring.
const GOLDEN_LOSS: f64 = -3.058701984823432;
#[rustfmt::skip]
const GOLDEN_GRAD: [f64; 23] = [
    // gW1 (3 x 4, row-major)
    -5.647851721360692, -1.6582039383378624, 0.7592393536831571, -5.390658225754325,
    0.11578770169952322, -0.028946925424880806, -0.0072367313562202015, 0.11578770169952322,
    -0.011421596616233773, 0.014580269443126487, -0.005734828870472813, -0.002041700384979339,
    // gb1
    -7.437689383733034, -0.28946925424880804, 0.5209985436814423,
    // gW2 (2 x 3)
    -3.5755840160216756, 0.03739342511475719, 0.06312527619768293,
    2.535864066796372, -0.052375983407742986, -0.08301137501661617,
    // gb2
    -4.266805810832221, 3.9709975522552434,
];

fn first_far<'a>(got: &'a [f64], want: &'a [f64], tol: f64) -> Option<(usize, f64, f64)> {
    got.iter()
        .zip(want)
        .enumerate()
        .find(|(_, (g, w))| (*g - *w).abs() > tol * w.abs().max(1e-8))
        .map(|(i, (g, w))| (i, *g, *w))
}

#[test]
fn golden_loss_and_gradient_from_numpy() {
    let p = golden_policy();
    let mut grad = vec![0.0; p.net.num_params()];
    let stats =
        p.vpg_loss_and_grad(&feats(&p, &OBS), &ACTIONS, &WEIGHTS, EPS, &mut grad, &mut Workspace::default()).unwrap();
    assert!((stats.loss - GOLDEN_LOSS).abs() < 1e-12, "loss {} vs {GOLDEN_LOSS}", stats.loss);
    if let Some((i, g, w)) = first_far(&grad, &GOLDEN_GRAD, 1e-12) {
        panic!("gradient[{i}] = {g} vs numpy {w}");
    }
}

/// Central finite differences of the loss in f64 against the analytic gradient, for every
/// parameter of a realistic network (H = 64, episode of 50 steps), each group reported.
#[test]
fn gradient_matches_finite_differences_for_every_group() {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
    for (head, eps) in [(GaussianHead::PAPER, 0.0), (GaussianHead::volts(10.0), 0.02)] {
        let p = fresh(64, InitScheme::Glorot, head, &mut rng);
        let t_len = 50;
        let obs: Vec<[f64; 4]> = (0..t_len)
            .map(|t| {
                let x = t as f64 * 0.1;
                [0.05 * x.sin(), 0.08 * (1.3 * x).cos(), 0.3 * (0.7 * x).sin(), 0.9 * (0.4 * x).cos()]
            })
            .collect();
        let actions: Vec<f64> = (0..t_len).map(|t| 2.0 * (t as f64 * 0.37).sin()).collect();
        let weights: Vec<f64> = (0..t_len).map(|t| 1.5 - 3.0 * t as f64 / t_len as f64).collect();
        let mut ws = Workspace::default();
        let mut grad = vec![0.0; p.net.num_params()];
        let f = feats(&p, &obs);
        p.vpg_loss_and_grad(&f, &actions, &weights, eps, &mut grad, &mut ws).unwrap();
        let loss_at = |theta: &[f64]| {
            let mut q = p.clone();
            q.net.theta.copy_from_slice(theta);
            let mut g = vec![0.0; q.net.num_params()];
            q.vpg_loss_and_grad(&f, &actions, &weights, eps, &mut g, &mut Workspace::default()).unwrap().loss
        };
        let h = 64;
        let groups = [("W1", 0..4 * h), ("b1", 4 * h..5 * h), ("W2", 5 * h..7 * h), ("b2", 7 * h..7 * h + 2)];
        for (name, range) in groups {
            let mut worst = (0.0f64, 0usize);
            let mut checked = 0;
            for i in range {
                let step = 1e-6 * p.net.theta[i].abs().max(1.0);
                let mut tp = p.net.theta.clone();
                tp[i] += step;
                let mut tm = p.net.theta.clone();
                tm[i] -= step;
                let fd = (loss_at(&tp) - loss_at(&tm)) / (2.0 * step);
                // Skip kinks: a hidden unit whose pre-activation crosses 0 within the step.
                let scale = fd.abs().max(grad[i].abs());
                if scale < 1e-7 {
                    continue;
                }
                let rel = (fd - grad[i]).abs() / scale;
                checked += 1;
                if rel > worst.0 {
                    worst = (rel, i);
                }
            }
            assert!(checked > 0, "{name}: nothing checked");
            assert!(
                worst.0 < 1e-5,
                "{name}: relative error {:e} at theta[{}] (grad {})",
                worst.0,
                worst.1,
                grad[worst.1]
            );
        }
    }
}

#[test]
fn entropy_bonus_raises_sigma() {
    // With zero return weights only the entropy term acts: a gradient step must increase sigma.
    let mut rng = rand_pcg::Pcg64::seed_from_u64(1);
    let mut p = fresh(16, InitScheme::Glorot, GaussianHead::PAPER, &mut rng);
    let obs = [[0.01, 0.02, 0.0, 0.0]; 5];
    let f = feats(&p, &obs);
    let before = p.distribution(&f[..4]).unwrap().1;
    let mut grad = vec![0.0; p.net.num_params()];
    p.vpg_loss_and_grad(&f, &[0.0; 5], &[0.0; 5], 0.1, &mut grad, &mut Workspace::default()).unwrap();
    let mut adam = Adam::new(p.net.num_params(), 0.01);
    adam.step(&mut p.net.theta, &grad).unwrap();
    assert!(p.distribution(&f[..4]).unwrap().1 > before);
}

#[test]
fn bad_inputs_are_rejected() {
    let p = golden_policy();
    let mut grad = vec![0.0; p.net.num_params()];
    let mut ws = Workspace::default();
    let f = feats(&p, &OBS);
    assert!(p.vpg_loss_and_grad(&f, &ACTIONS[..3], &WEIGHTS, 0.0, &mut grad, &mut ws).is_err());
    let mut bad = OBS;
    bad[2][1] = f64::NAN;
    assert_eq!(
        p.vpg_loss_and_grad(&feats(&p, &bad), &ACTIONS, &WEIGHTS, 0.0, &mut grad, &mut ws),
        Err(sip_policy::Error::NonFiniteInput)
    );
    assert!(p.vpg_loss_and_grad(&f, &ACTIONS, &WEIGHTS, 0.0, &mut grad[..5], &mut ws).is_err());
    let mut adam = Adam::new(p.net.num_params(), 0.01);
    let mut theta = p.net.theta.clone();
    let mut g = vec![0.0; p.net.num_params()];
    g[0] = f64::INFINITY;
    assert!(adam.step(&mut theta, &g).is_err());
    assert_eq!(theta, p.net.theta);
    assert_eq!(adam.steps(), 0);
}

#[test]
fn adam_matches_hand_computed_steps() {
    // One parameter, gradients 1.0 then -2.0 then 0.5, lr 0.01, betas 0.9/0.999, eps 1e-8.
    // Step 1: m = 0.1, v = 0.001; mhat = 1, vhat = 1 -> theta = 1 - 0.01 * 1/(1+1e-8).
    // Step 2: m = 0.09 - 0.2 = -0.11, v = 0.000999 + 0.004 = 0.004999;
    //         mhat = -0.11/0.19, vhat = 0.004999/0.001999.
    // Step 3: m = -0.099 + 0.05 = -0.049, v = 0.004994001 + 0.00025 = 0.005244001;
    //         mhat = -0.049/0.271, vhat = 0.005244001/0.002997001.
    let mut adam = Adam::new(1, 0.01);
    let mut theta = [1.0f64];
    let mut expect = 1.0;
    adam.step(&mut theta, &[1.0]).unwrap();
    expect -= 0.01 * 1.0 / (1.0 + 1e-8);
    assert!((theta[0] - expect).abs() < 1e-15, "{} vs {expect}", theta[0]);
    adam.step(&mut theta, &[-2.0]).unwrap();
    expect -= 0.01 * (-0.11 / 0.19) / ((0.004999f64 / 0.001999).sqrt() + 1e-8);
    assert!((theta[0] - expect).abs() < 1e-14, "{} vs {expect}", theta[0]);
    adam.step(&mut theta, &[0.5]).unwrap();
    expect -= 0.01 * (-0.049 / 0.271) / ((0.005244001f64 / 0.002997001).sqrt() + 1e-8);
    assert!((theta[0] - expect).abs() < 1e-14, "{} vs {expect}", theta[0]);
    assert_eq!(adam.steps(), 3);
}

#[test]
fn init_schemes_respect_their_bounds_and_are_seeded() {
    let mk = |scheme, seed| fresh(64, scheme, GaussianHead::PAPER, &mut rand_pcg::Pcg64::seed_from_u64(seed));
    let g = mk(InitScheme::Glorot, 5);
    assert_eq!(g, mk(InitScheme::Glorot, 5));
    assert_ne!(g, mk(InitScheme::Glorot, 6));
    let l1 = (6.0f64 / 68.0).sqrt();
    let l2 = (6.0f64 / 66.0).sqrt();
    let t = &g.net.theta;
    let (w1, b1, w2, b2) = (&t[..256], &t[256..320], &t[320..448], &t[448..]);
    assert!(w1.iter().all(|w| w.abs() <= l1) && w1.iter().any(|w| w.abs() > 0.9 * l1));
    assert!(w2.iter().all(|w| w.abs() <= l2));
    assert!(b1.iter().all(|b| *b == 0.0) && b2 == [0.0, 0.0]);
    let p = mk(InitScheme::Pytorch, 5);
    let t = &p.net.theta;
    assert!(t[..256].iter().all(|w| w.abs() <= 0.5) && t[256..320].iter().any(|b| *b != 0.0));
    assert!(t[320..448].iter().all(|w| w.abs() <= 0.125));
}

// Produced by tests/golden/make_ppo_golden.py (numpy, float64): PPO's clipped surrogate with
// two of the four steps clipped, and the value network's squared error.
const PPO_LOGP_OLD: [f64; 4] = [-2.2, -3.9, -2.6, -2.4];
const PPO_ADV: [f64; 4] = [1.2, -0.4, 0.9, -1.3];
const PPO_GOLDEN_LOSS: f64 = -0.05857168814692974;
#[rustfmt::skip]
const PPO_GOLDEN_GRAD: [f64; 23] = [
    0.0016338185557643584, 0.0010715227333166096, -0.0007033826801284914, 0.0027040762622246592,
    -0.05971418964595883, 0.014928547411489707, 0.003732136852872427, -0.05971418964595883,
    0.015239607331892217, -0.0018662306178359122, -0.002021494626568692, 0.01679454430400193,
    0.05112774422733833, 0.14928547411489707, 0.043535172706029426,
    0.009307785035033708, -0.021336571774306416, -0.034732783812743695,
    0.0137600447979164, 0.024666288038544554, 0.040984383028603404,
    -0.010760786758323149, 0.24594784901075792,
];
const VALUE_GOLDEN_LOSS: f64 = 0.61491327375;
#[rustfmt::skip]
const VALUE_GOLDEN_GRAD: [f64; 13] = [
    0.021452725, -0.00717955, 0.033650574999999995, 0.05669964999999999,
    -0.10439000000000001, 0.052195000000000005, 0.026097500000000003, -0.20878000000000002,
    0.06557249999999998, 0.52195, 0.036720424999999994, -0.08541000000000001,
    -0.3808250000000001,
];

fn golden_value() -> Mlp {
    #[rustfmt::skip]
    let theta = vec![0.3, -0.5, 0.2, 0.1, -0.6, 0.4, 0.8, -0.2, 0.05, -0.1, 0.7, -1.1, 0.3];
    Mlp::new(vec![4, 2, 1], vec![Activation::Relu, Activation::Identity], theta).unwrap()
}

#[test]
fn ppo_and_value_golden_loss_and_gradient_from_numpy() {
    let p = golden_policy();
    let mut grad = vec![0.0; p.net.num_params()];
    let s = p
        .ppo_loss_and_grad(
            &feats(&p, &OBS),
            &ACTIONS,
            &PPO_LOGP_OLD,
            &PPO_ADV,
            0.2,
            0.01,
            &mut grad,
            &mut Workspace::default(),
        )
        .unwrap();
    assert!((s.loss - PPO_GOLDEN_LOSS).abs() < 1e-14, "loss {} vs {PPO_GOLDEN_LOSS}", s.loss);
    assert_eq!(s.clip_fraction, 0.5, "two of four steps clipped");
    if let Some((i, g, w)) = first_far(&grad, &PPO_GOLDEN_GRAD, 1e-11) {
        panic!("PPO gradient[{i}] = {g} vs numpy {w}");
    }
    let v = golden_value();
    let targets = [1.0, -0.5, 2.0, 0.25];
    let mut g = vec![0.0; v.num_params()];
    let loss = v.value_loss_and_grad(OBS.as_flattened(), &targets, &mut g, &mut Default::default()).unwrap();
    assert!((loss - VALUE_GOLDEN_LOSS).abs() < 1e-14, "value loss {loss}");
    if let Some((i, g, w)) = first_far(&g, &VALUE_GOLDEN_GRAD, 1e-11) {
        panic!("value gradient[{i}] = {g} vs numpy {w}");
    }
}

/// Central finite differences of the PPO loss and the value loss against the analytic
/// gradients (H = 32, 40 steps; ratios spread across the clip range so that both branches are
/// taken; steps close to a clip boundary, where the loss has a kink, are nudged away from it).
#[test]
fn ppo_and_value_gradients_match_finite_differences() {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(11);
    let p = fresh(32, InitScheme::Glorot, GaussianHead::volts(10.0), &mut rng);
    let n = 40;
    let obs: Vec<[f64; 4]> = (0..n)
        .map(|t| {
            let x = t as f64 * 0.13;
            [0.05 * x.sin(), 0.08 * (1.7 * x).cos(), 0.3 * (0.5 * x).sin(), 0.9 * (0.3 * x).cos()]
        })
        .collect();
    let actions: Vec<f64> = (0..n).map(|t| 3.0 * (t as f64 * 0.41).sin()).collect();
    let f = feats(&p, &obs);
    let logp_now: Vec<f64> = f
        .chunks_exact(4)
        .zip(&actions)
        .map(|(x, &a)| {
            let (mu, sigma) = p.distribution(x).unwrap();
            sip_policy::gaussian::gaussian_log_prob(a, mu, sigma)
        })
        .collect();
    // Old log-probabilities that put the ratios between 0.6 and 1.4 (away from 0.8 and 1.2).
    let logp_old: Vec<f64> = logp_now
        .iter()
        .enumerate()
        .map(|(t, l)| {
            let mut r: f64 = 0.6 + 0.8 * ((t * 7) % 20) as f64 / 19.0;
            if (r - 0.8).abs() < 0.03 || (r - 1.2).abs() < 0.03 {
                r += 0.07;
            }
            l - r.ln()
        })
        .collect();
    let adv: Vec<f64> = (0..n).map(|t| (t as f64 * 0.9).cos() * 1.5).collect();
    let mut grad = vec![0.0; p.net.num_params()];
    let mut ws = Workspace::default();
    let stats = p.ppo_loss_and_grad(&f, &actions, &logp_old, &adv, 0.2, 0.01, &mut grad, &mut ws).unwrap();
    assert!(stats.clip_fraction > 0.1 && stats.clip_fraction < 0.9, "{stats:?}");
    let loss_at = |theta: &[f64]| {
        let mut q = p.clone();
        q.net.theta.copy_from_slice(theta);
        let mut g = vec![0.0; q.net.num_params()];
        q.ppo_loss_and_grad(&f, &actions, &logp_old, &adv, 0.2, 0.01, &mut g, &mut Workspace::default()).unwrap().loss
    };
    for i in 0..p.net.num_params() {
        let h = 1e-6 * (1.0 + p.net.theta[i].abs());
        let (mut up, mut dn) = (p.net.theta.clone(), p.net.theta.clone());
        up[i] += h;
        dn[i] -= h;
        let fd = (loss_at(&up) - loss_at(&dn)) / (2.0 * h);
        let err = (fd - grad[i]).abs() / (fd.abs() + grad[i].abs()).max(1e-6);
        assert!(err < 1e-5, "PPO theta[{i}]: analytic {} vs finite difference {fd}", grad[i]);
    }
    let mut v = value_net(16, &mut rng);
    v.theta.iter_mut().enumerate().for_each(|(i, t)| *t += 0.01 * (i as f64).sin());
    let targets: Vec<f64> = (0..n).map(|t| (t as f64 * 0.2).sin()).collect();
    let flat = obs.as_flattened();
    let mut g = vec![0.0; v.num_params()];
    v.value_loss_and_grad(flat, &targets, &mut g, &mut Default::default()).unwrap();
    for (i, &gi) in g.iter().enumerate() {
        let h = 1e-6 * (1.0 + v.theta[i].abs());
        let at = |d: f64| {
            let mut q = v.clone();
            q.theta[i] += d;
            q.value_loss_and_grad(flat, &targets, &mut vec![0.0; q.num_params()], &mut Default::default()).unwrap()
        };
        let fd = (at(h) - at(-h)) / (2.0 * h);
        // Relative error, with a floor: the FD noise of a loss of order 1 is about 1e-10.
        let err = (fd - gi).abs() / (fd.abs() + gi.abs()).max(1e-4);
        assert!(err < 1e-6, "value theta[{i}]: analytic {gi} vs finite difference {fd}");
    }
    // The file round-trips exactly.
    let text = v.value_json(InputLayout::State, &[0.1, 0.2, 0.3, 0.4]);
    let (back, inputs, scale) = Mlp::from_value_json(&text).unwrap();
    assert_eq!((back, inputs, scale), (v, InputLayout::State, vec![0.1, 0.2, 0.3, 0.4]));
}

/// The batched kernels (samples side by side in the forward pass, blocks of hidden units in the
/// backward pass, compiled for the widest vector unit) keep the bits of the one-sample loops
/// they replaced, for every batch and hidden size, tails included, on every vector unit. The reference below is those
/// loops, written out again: a hidden unit from its bias, an output from 0 with its bias last.
#[test]
fn batched_kernels_give_the_bits_of_one_sample_at_a_time_loops() {
    use rand::Rng;
    use sip_dynamics::isa::{self, Isa};
    let mut rng = rand_pcg::Pcg64::seed_from_u64(42);
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    let widest = Isa::detected();
    // Every vector unit: the narrower ones take each block of units in two passes.
    for (unit, h) in
        Isa::ALL.into_iter().filter(|u| *u <= widest).flat_map(|u| [1usize, 8, 16, 17, 40, 64].map(|h| (u, h)))
    {
        assert_eq!(isa::set_limit(Some(unit)), unit);
        let p = fresh(h, InitScheme::Glorot, GaussianHead::volts(10.0), &mut rng);
        let mut v = value_net(h, &mut rng);
        v.theta.iter_mut().for_each(|t| *t += rng.random_range(-0.3..0.3));
        for n in [1usize, 7, 31, 32, 33, 64, 65, 100, 130] {
            let obs: Vec<[f64; 4]> = (0..n).map(|_| std::array::from_fn(|_| rng.random_range(-0.3..0.3))).collect();
            let actions: Vec<f64> = (0..n).map(|_| rng.random_range(-5.0..5.0)).collect();
            let weights: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
            // Policy: the reference forward and backward of the VPG loss.
            let t = &p.net.theta;
            let (w1, b1, w2, b2) = (&t[..4 * h], &t[4 * h..5 * h], &t[5 * h..7 * h], &t[7 * h..]);
            let mut want = vec![0.0; p.net.num_params()];
            let mut z1 = vec![0.0; n * h];
            let mut outs = vec![[0.0; 2]; n];
            let s = obs.clone();
            for t in 0..n {
                let (mut o0, mut o1) = (0.0, 0.0);
                for j in 0..h {
                    let w = &w1[4 * j..4 * j + 4];
                    let z = b1[j] + w[0] * s[t][0] + w[1] * s[t][1] + w[2] * s[t][2] + w[3] * s[t][3];
                    z1[t * h + j] = z;
                    let a = if z > 0.0 { z } else { 0.0 };
                    o0 += w2[j] * a;
                    o1 += w2[h + j] * a;
                }
                outs[t] = [o0 + b2[0], o1 + b2[1]];
                // One sample at a time gives the same bits.
                let mut one = [0.0; 2];
                p.net.forward_one(&s[t], &mut one).unwrap();
                assert_eq!(bits(&one), bits(&outs[t]), "forward_one, h {h}");
            }
            let d_out: Vec<[f64; 2]> = (0..n)
                .map(|t| {
                    // dL/dO for L = -w log pi (eps = 0), as the module docs derive it.
                    let (ms, ss) = (p.head.mean_scale, p.head.std_scale);
                    let o = outs[t];
                    let mu = o[0] * ms;
                    let sigma = sip_policy::softplus_f64(o[1]) * ss + p.head.std_floor;
                    let inv_s = 1.0 / sigma;
                    let zsc = (actions[t] - mu) * inv_s;
                    let dmu = -weights[t] * zsc * inv_s;
                    let dsigma = -weights[t] * (zsc * zsc - 1.0) * inv_s - 0.0 * inv_s;
                    let sig = 1.0 / (1.0 + libm::exp(-o[1]));
                    [dmu * ms, dsigma * ss * sig]
                })
                .collect();
            {
                let (gw1, rest) = want.split_at_mut(4 * h);
                let (gb1, rest) = rest.split_at_mut(h);
                let (gw2, gb2) = rest.split_at_mut(2 * h);
                for t in 0..n {
                    let d = d_out[t];
                    gb2[0] += d[0];
                    gb2[1] += d[1];
                    for j in 0..h {
                        let z = z1[t * h + j];
                        let a = if z > 0.0 { z } else { 0.0 };
                        gw2[j] += d[0] * a;
                        gw2[h + j] += d[1] * a;
                        let dz = if z > 0.0 { d[0] * w2[j] + d[1] * w2[h + j] } else { 0.0 };
                        gb1[j] += dz;
                        for i in 0..4 {
                            gw1[4 * j + i] += dz * s[t][i];
                        }
                    }
                }
            }
            let mut got = vec![0.0; p.net.num_params()];
            p.vpg_loss_and_grad(s.as_flattened(), &actions, &weights, 0.0, &mut got, &mut Workspace::default())
                .unwrap();
            assert_eq!(bits(&got), bits(&want), "policy, {unit}, h {h}, n {n}");
            // Value network: values and the squared-error gradient.
            let mut vals = Vec::new();
            v.predict(obs.as_flattened(), &mut vals, &mut Workspace::default()).unwrap();
            let ones: Vec<f64> = obs
                .iter()
                .map(|o| {
                    let mut y = [0.0];
                    v.forward_one(o, &mut y).unwrap();
                    y[0]
                })
                .collect();
            assert_eq!(bits(&vals), bits(&ones), "values, {unit}, h {h}, n {n}");
            let targets = &weights;
            let (vw1, vb1, vw2) = (&v.theta[..4 * h], &v.theta[4 * h..5 * h], &v.theta[5 * h..6 * h]);
            let mut want = vec![0.0; v.num_params()];
            let mut want_loss = 0.0;
            let inv_n = 1.0 / n as f64;
            for (o, r) in obs.iter().zip(targets) {
                let mut val = 0.0;
                let mut acts = vec![0.0; h];
                for j in 0..h {
                    let w = &vw1[4 * j..4 * j + 4];
                    let z = vb1[j] + w[0] * o[0] + w[1] * o[1] + w[2] * o[2] + w[3] * o[3];
                    acts[j] = if z > 0.0 { z } else { 0.0 };
                    val += vw2[j] * acts[j];
                }
                let val = val + v.theta[6 * h];
                let e = val - r;
                want_loss += 0.5 * e * e * inv_n;
                let dv = e * inv_n;
                want[6 * h] += dv;
                for j in 0..h {
                    want[5 * h + j] += dv * acts[j];
                    let dz = if acts[j] > 0.0 { dv * vw2[j] } else { 0.0 };
                    want[4 * h + j] += dz;
                    for i in 0..4 {
                        want[4 * j + i] += dz * o[i];
                    }
                }
            }
            let mut got = vec![0.0; v.num_params()];
            let loss = v.value_loss_and_grad(obs.as_flattened(), targets, &mut got, &mut Workspace::default()).unwrap();
            assert_eq!(loss.to_bits(), want_loss.to_bits(), "value loss, {unit}, h {h}, n {n}");
            assert_eq!(bits(&got), bits(&want), "value gradient, {unit}, h {h}, n {n}");
        }
    }
    isa::set_limit(None);
}

/// The head's vectorised kernels (both losses, every vector unit) give the bits of the head's
/// formulas evaluated sample by sample with `libm`'s `exp`, `log` and `log1p`, summed in sample
/// order: over outputs that reach the softplus' far tails and ratios clipped on either side.
#[test]
fn the_heads_batched_terms_have_the_bits_of_libms_sample_by_sample_formulas() {
    use rand::Rng;
    use sip_dynamics::isa::{self, Isa};
    const HALF_LN_2PI: f64 = 0.918_938_533_204_672_8;
    let mut rng = rand_pcg::Pcg64::seed_from_u64(11);
    let mut p =
        fresh(16, InitScheme::Glorot, GaussianHead { mean_scale: 4.0, std_scale: 2.0, std_floor: 1e-3 }, &mut rng);
    // Output weights large enough that o1 spans tens: softplus far into both tails.
    let h = 16;
    p.net.theta[5 * h..7 * h].iter_mut().for_each(|w| *w *= 40.0);
    let (clip, coef) = (0.2, 0.01);
    let widest = Isa::detected();
    for unit in Isa::ALL.into_iter().filter(|u| *u <= widest) {
        assert_eq!(isa::set_limit(Some(unit)), unit);
        for n in [1usize, 5, 8, 9, 31, 64, 100] {
            let obs: Vec<[f64; 4]> = (0..n).map(|_| std::array::from_fn(|_| rng.random_range(-1.0..1.0))).collect();
            let f = feats(&p, &obs);
            let actions: Vec<f64> = (0..n).map(|_| rng.random_range(-15.0..15.0)).collect();
            let adv: Vec<f64> = (0..n).map(|_| rng.random_range(-2.0..2.0)).collect();
            // The reference, one sample at a time.
            let inv_n = 1.0 / n as f64;
            let eps = coef * inv_n;
            let (mut loss, mut entropy, mut kl, mut clipped_share) = (0.0, 0.0, 0.0, 0.0);
            let (mut vpg_loss, mut sum_mu, mut sum_sigma) = (0.0, 0.0, 0.0);
            let (mut logp_old, mut w) = (Vec::new(), Vec::new());
            for t in 0..n {
                let mut o = [0.0; 2];
                p.net.forward_one(&f[4 * t..4 * t + 4], &mut o).unwrap();
                let mu = o[0] * p.head.mean_scale;
                let sp = o[1].max(0.0) + libm::log1p(libm::exp(-o[1].abs()));
                let sigma = sp * p.head.std_scale + p.head.std_floor;
                let ln_s = libm::log(sigma);
                let z = (actions[t] - mu) * (1.0 / sigma);
                let logp = -0.5 * z * z - ln_s - HALF_LN_2PI;
                let ent = ln_s + HALF_LN_2PI + 0.5;
                // Old log-likelihoods that put the ratio below, inside and above the clip range.
                let old = logp + [-0.5, 0.0, 0.05, 0.5][t % 4];
                logp_old.push(old);
                let ratio = libm::exp(logp - old);
                let c = ratio.clamp(1.0 - clip, 1.0 + clip);
                let active = ratio * adv[t] <= c * adv[t];
                w.push(if active { adv[t] * ratio * inv_n } else { 0.0 });
                loss -= (ratio * adv[t]).min(c * adv[t]) * inv_n + eps * ent;
                entropy += ent * inv_n;
                kl += (old - logp) * inv_n;
                clipped_share += if active { 0.0 } else { inv_n };
                vpg_loss += -adv[t] * logp - coef * ent;
                sum_mu += mu;
                sum_sigma += sigma;
            }
            let mut g_ppo = vec![0.0; p.net.num_params()];
            let s = p
                .ppo_loss_and_grad(&f, &actions, &logp_old, &adv, clip, coef, &mut g_ppo, &mut Workspace::default())
                .unwrap();
            let what = format!("{unit}, n {n}");
            assert_eq!(
                [s.loss, s.entropy, s.approx_kl, s.clip_fraction].map(f64::to_bits),
                [loss, entropy, kl, clipped_share].map(f64::to_bits),
                "PPO's terms, {what}"
            );
            assert!(s.clip_fraction > 0.0 && s.clip_fraction < 1.0 || n < 4, "{what}: clipping not exercised");
            let mut g = vec![0.0; p.net.num_params()];
            let v = p.vpg_loss_and_grad(&f, &actions, &adv, coef, &mut g, &mut Workspace::default()).unwrap();
            let k = n as f64;
            assert_eq!(
                [v.loss, v.mean_mu, v.mean_sigma].map(f64::to_bits),
                [vpg_loss, sum_mu / k, sum_sigma / k].map(f64::to_bits),
                "VPG's terms, {what}"
            );
            // PPO's gradient is VPG's with the per-sample weights `A r / n` (0 where clipped) and
            // the entropy coefficient over n: the same dL/dO, the same bits.
            p.vpg_loss_and_grad(&f, &actions, &w, eps, &mut g, &mut Workspace::default()).unwrap();
            assert_eq!(
                g_ppo.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                g.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                "PPO's gradient, {what}"
            );
        }
    }
    isa::set_limit(None);
}

/// The f32 shallow kernels (the balance's PPO trains in f32) keep the one-sample formulas'
/// order too: the batched forward pass of the 4-H-2 policy and the 4-H-1 value network equals
/// the one-sample pass bit for bit, and the policy's gradient equals the sums over samples in
/// order, in f32, of the reference backward pass.
#[test]
fn the_f32_shallow_kernels_give_the_bits_of_one_sample_at_a_time_loops() {
    use rand::Rng;
    let mut rng = rand_pcg::Pcg64::seed_from_u64(43);
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    let head = GaussianHead::volts(10.0);
    let widest = sip_dynamics::isa::Isa::detected();
    // Every vector unit: the narrower ones take each block of units in two passes.
    for (unit, h) in sip_dynamics::isa::Isa::ALL
        .into_iter()
        .filter(|u| *u <= widest)
        .flat_map(|u| [1usize, 8, 16, 17, 40, 64].map(|h| (u, h)))
    {
        assert_eq!(sip_dynamics::isa::set_limit(Some(unit)), unit);
        let p: GaussianPolicy<f32> = GaussianPolicy::init(
            InputLayout::State,
            &[h],
            Activation::Relu,
            InitScheme::Glorot,
            1.0,
            vec![1.0; 4],
            head,
            &mut rng,
        )
        .unwrap();
        let v: Mlp<f32> = Mlp::init(&[4, h, 1], Activation::Relu, InitScheme::Pytorch, 1.0, &mut rng).unwrap();
        for n in [1usize, 7, 8, 16, 25, 31, 33, 64, 65, 100, 130] {
            let s: Vec<[f32; 4]> = (0..n).map(|_| std::array::from_fn(|_| rng.random_range(-0.5f32..0.5))).collect();
            let actions: Vec<f64> = (0..n).map(|_| rng.random_range(-5.0..5.0)).collect();
            let weights: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
            let mut ws = MlpWorkspace::<f32>::default();
            let outs = p.net.forward(s.as_flattened(), &mut ws).unwrap().to_vec();
            let vals = v.forward(s.as_flattened(), &mut ws).unwrap().to_vec();
            let (mut one, mut val) = (Vec::new(), Vec::new());
            for x in &s {
                let (mut o, mut y) = ([0.0f32; 2], [0.0f32]);
                p.net.forward_one(x, &mut o).unwrap();
                v.forward_one(x, &mut y).unwrap();
                one.extend(o);
                val.extend(y);
            }
            assert_eq!(bits(&outs), bits(&one), "policy forward, {unit}, h {h}, n {n}");
            assert_eq!(bits(&vals), bits(&val), "value forward, {unit}, h {h}, n {n}");
            // The reference backward pass of the VPG loss (eps = 0), in f32, samples in order.
            let t = &p.net.theta;
            let (w1, b1, w2) = (&t[..4 * h], &t[4 * h..5 * h], &t[5 * h..7 * h]);
            let mut want = vec![0.0f32; p.net.num_params()];
            let (gw1, rest) = want.split_at_mut(4 * h);
            let (gb1, rest) = rest.split_at_mut(h);
            let (gw2, gb2) = rest.split_at_mut(2 * h);
            for (t, x) in s.iter().enumerate() {
                let o = [one[2 * t] as f64, one[2 * t + 1] as f64];
                let mu = o[0] * head.mean_scale;
                let sigma = sip_policy::softplus_f64(o[1]) * head.std_scale + head.std_floor;
                let inv_s = 1.0 / sigma;
                let zsc = (actions[t] - mu) * inv_s;
                let dmu = -weights[t] * zsc * inv_s;
                let dsigma = -weights[t] * (zsc * zsc - 1.0) * inv_s - 0.0 * inv_s;
                let sig = 1.0 / (1.0 + libm::exp(-o[1]));
                let d = [(dmu * head.mean_scale) as f32, (dsigma * head.std_scale * sig) as f32];
                gb2[0] += d[0];
                gb2[1] += d[1];
                for j in 0..h {
                    let w = &w1[4 * j..4 * j + 4];
                    let z = b1[j] + w[0] * x[0] + w[1] * x[1] + w[2] * x[2] + w[3] * x[3];
                    let a = if z > 0.0 { z } else { 0.0 };
                    gw2[j] += d[0] * a;
                    gw2[h + j] += d[1] * a;
                    let dz = if z > 0.0 { d[0] * w2[j] + d[1] * w2[h + j] } else { 0.0 };
                    gb1[j] += dz;
                    for i in 0..4 {
                        gw1[4 * j + i] += dz * x[i];
                    }
                }
            }
            let mut got = vec![0.0f32; p.net.num_params()];
            p.vpg_loss_and_grad(s.as_flattened(), &actions, &weights, 0.0, &mut got, &mut ws).unwrap();
            assert_eq!(bits(&got), bits(&want), "policy gradient, {unit}, h {h}, n {n}");
        }
    }
    sip_dynamics::isa::set_limit(None);
}

/// The deployed f32 inference (`NetRef::raw_outputs`) on every vector unit the training build
/// dispatches it to has the bits of the module docs' sums, computed here unit by unit: a unit
/// with fewer than `LANES` inputs from its bias, input after input; a wider one in `LANES`
/// partial sums (the tail into the first lanes) added as a fixed tree, then to its bias. Deep
/// networks whose layers take every path of the kernel (units four at a time and one by one,
/// narrow and wide inputs).
#[test]
fn the_deployed_inference_has_the_documented_sums_bits_on_every_vector_unit() {
    use sip_dynamics::isa::{self, Isa};
    use sip_policy::file::Network;
    use sip_policy::net::LANES;
    fn reference(r: &sip_policy::NetRef<'_>, s: &[f64; 4]) -> [f32; 2] {
        let mut h: Vec<f32> = s.iter().zip(r.obs_scale).map(|(v, k)| *v as f32 * k).collect();
        let (mut wi, mut bi) = (0, 0);
        for (l, act) in r.activations.iter().enumerate() {
            let (i, o) = (r.widths[l], r.widths[l + 1]);
            h = (0..o)
                .map(|j| {
                    let w = &r.weights[wi + j * i..wi + (j + 1) * i];
                    let z = if i < LANES {
                        let mut acc = r.biases[bi + j];
                        for (w, x) in w.iter().zip(&h) {
                            acc += w * x;
                        }
                        acc
                    } else {
                        let mut a = [0.0f32; LANES];
                        for (k, (w, x)) in w.iter().zip(&h).enumerate() {
                            a[k % LANES] += w * x;
                        }
                        r.biases[bi + j] + (((a[0] + a[4]) + (a[2] + a[6])) + ((a[1] + a[5]) + (a[3] + a[7])))
                    };
                    if *act == Activation::Relu { if z > 0.0 { z } else { 0.0 } } else { z }
                })
                .collect();
            wi += i * o;
            bi += o;
        }
        [h[0], h[1]]
    }
    let mut rng = rand_pcg::Pcg64::seed_from_u64(21);
    let widest = Isa::detected();
    for hidden in [vec![5], vec![13, 9], vec![64, 64], vec![67, 30, 8], vec![256]] {
        let p: GaussianPolicy = GaussianPolicy::init(
            InputLayout::State,
            &hidden,
            Activation::Relu,
            InitScheme::Pytorch,
            1.0,
            vec![1.3, 0.7, 0.5, 0.2],
            GaussianHead::volts(10.0),
            &mut rng,
        )
        .unwrap();
        let net: Network = p.to_network();
        let f = net.to_f32();
        let r = f.as_ref();
        r.check().unwrap();
        let states: Vec<[f64; 4]> = (0..200)
            .map(|i| {
                let x = i as f64 * 0.37;
                [0.3 * x.sin(), 0.2 * (1.3 * x).cos(), 2.0 * (0.7 * x).sin(), 4.0 * (2.3 * x).cos()]
            })
            .collect();
        let want: Vec<[u32; 2]> = states.iter().map(|s| reference(&r, s).map(f32::to_bits)).collect();
        for unit in Isa::ALL.into_iter().filter(|u| *u <= widest) {
            assert_eq!(isa::set_limit(Some(unit)), unit);
            let got: Vec<[u32; 2]> = states.iter().map(|s| r.raw_outputs(s).map(f32::to_bits)).collect();
            assert_eq!(got, want, "{hidden:?} on {unit}");
        }
    }
    isa::set_limit(None);
}
