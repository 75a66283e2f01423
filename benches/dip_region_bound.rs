//! A study, not a timing: how much of the double pendulum's `region` grid (`sip eval --double
//! --scenario region`: both links' initial angles at rest on a 1 deg grid to +-11 deg, 10 s on
//! the nominal plant, failure past 12 deg on either link or 0.4 m on the track) can *any*
//! controller recover, beside the discrete LQR's 235 deg^2?
//!
//! For each grid start the LQR loses, a cross-entropy search over the first 1.4 s of command
//! (35 knots of two samples each, added to the LQR's command and clipped to the 10 V limit;
//! the LQR alone after them) looks for a sequence that survives the 10 s: 40 iterations of 200
//! candidates (the best 20 refit a Gaussian per knot), from five starting means (0, +-15 and
//! +-30 V, so every voltage sequence is within reach), each start's search seeded by its grid
//! index (deterministic whatever the thread count). The plant model is exact and the search
//! knows the start, so what it finds is a lower bound on the best region a feedback law can
//! have (a controller cannot do better than one that sees the future, and the search is not
//! exhaustive). It prints the count beside the LQR's, each failed start's longest survival,
//! and the map (`#` the LQR's, `+` found by the search, `.` neither).
//!
//! `cargo bench --bench dip_region_bound` (about 30 s on two cores).

use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use sip_control::lqr::{LqrDesign, LqrWeights};
use sip_control::{Controller, Lqr};
use sip_dynamics::dip::DipState;
use sip_dynamics::dip_env::{DipEnv, DipEnvConfig};

const KNOTS: usize = 35;
const HOLD: u32 = 2;
const ITERATIONS: usize = 40;
const CANDIDATES: usize = 200;
const ELITE: usize = 20;

/// Steps survived (of the episode's 500) and the largest link angle reached, rad.
fn episode(env: &mut DipEnv, lqr: &Lqr<6>, start: DipState, knots: &[f64; KNOTS]) -> (u32, f64) {
    let mut s = env.reset_to(start).expect("grid starts are finite");
    let mut ctrl = *lqr;
    let (mut n, mut worst) = (0u32, 0.0f64);
    loop {
        let k = (n / HOLD) as usize;
        let extra = knots.get(k).copied().unwrap_or(0.0);
        let step = env.step(ctrl.control(&s.to_array()) + extra).expect("the command is finite");
        s = step.obs;
        worst = worst.max(s.alpha1.abs().max(s.alpha2.abs()));
        if step.terminated {
            return (n, worst);
        }
        n += 1;
        if step.truncated {
            return (n, worst);
        }
    }
}

/// The search for one start: whether it found a surviving sequence, and the longest survival.
fn search(env: &mut DipEnv, lqr: &Lqr<6>, start: DipState, seed: u64) -> (bool, u32) {
    let max_steps = env.config().max_steps;
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    let mut longest = 0;
    for m0 in [0.0, -15.0, 15.0, -30.0, 30.0] {
        let mut mean = [m0; KNOTS];
        let mut sd = [10.0f64; KNOTS];
        for _ in 0..ITERATIONS {
            let mut cands: Vec<([f64; KNOTS], f64)> = (0..CANDIDATES)
                .map(|_| {
                    let mut knots = [0.0; KNOTS];
                    for (j, v) in knots.iter_mut().enumerate() {
                        let z: f64 = StandardNormal.sample(&mut rng);
                        *v = (mean[j] + sd[j] * z).clamp(-60.0, 60.0);
                    }
                    let (n, worst) = episode(env, lqr, start, &knots);
                    // Longer survival first; among equals, the smaller largest angle.
                    (knots, n as f64 - worst)
                })
                .collect();
            cands.sort_by(|a, b| b.1.total_cmp(&a.1));
            longest = longest.max(cands[0].1.ceil() as u32);
            if longest >= max_steps {
                return (true, longest);
            }
            for j in 0..KNOTS {
                let m = cands[..ELITE].iter().map(|c| c.0[j]).sum::<f64>() / ELITE as f64;
                let v = cands[..ELITE].iter().map(|c| (c.0[j] - m).powi(2)).sum::<f64>() / ELITE as f64;
                mean[j] = m;
                sd[j] = v.sqrt().max(0.3);
            }
        }
    }
    (false, longest)
}

fn main() {
    let cfg = DipEnvConfig::default();
    let lqr = Lqr::dip(&cfg.params, &LqrWeights::DIP, LqrDesign::Discrete { dt: cfg.dt }).expect("the LQR exists");
    let axis: Vec<i32> = (-11..=11).collect();
    let grid: Vec<(i32, i32)> = axis.iter().flat_map(|&a| axis.iter().map(move |&b| (a, b))).collect();
    // (the LQR recovers it, the search found a sequence, the longest survival in steps)
    let results: Vec<(bool, bool, u32)> = grid
        .par_iter()
        .enumerate()
        .map(|(i, &(a1, a2))| {
            let start = DipState {
                alpha1: f64::from(a1).to_radians(),
                alpha2: f64::from(a2).to_radians(),
                ..DipState::default()
            };
            let mut env = DipEnv::new(cfg, 0).expect("the default plant is valid");
            if episode(&mut env, &lqr, start, &[0.0; KNOTS]).0 >= cfg.max_steps {
                return (true, true, cfg.max_steps);
            }
            let (found, longest) = search(&mut env, &lqr, start, 0x5eed_0000 + i as u64);
            (false, found, longest)
        })
        .collect();
    let lqr_points = results.iter().filter(|r| r.0).count();
    let found_points = results.iter().filter(|r| r.1).count();
    println!(
        "region grid: the discrete LQR recovers {lqr_points} deg^2, the search {found_points} deg^2 \
         ({:.3}x the LQR's; 1.2x would be {:.0})",
        found_points as f64 / lqr_points as f64,
        1.2 * lqr_points as f64
    );
    let mut lost: Vec<(u32, (i32, i32))> =
        results.iter().zip(&grid).filter(|(r, _)| !r.1).map(|(r, g)| (r.2, *g)).collect();
    lost.sort_by_key(|l| std::cmp::Reverse(l.0));
    print!("longest survival of a start none recovers (steps of 20 ms):");
    for (n, (a1, a2)) in lost.iter().take(10) {
        print!(" ({a1},{a2}) {n}");
    }
    println!();
    println!("map: rows alpha1_0, columns alpha2_0, -11..11 deg");
    for (row, a1) in axis.iter().enumerate() {
        let line: String = results[row * axis.len()..(row + 1) * axis.len()]
            .iter()
            .map(|r| {
                if r.0 {
                    '#'
                } else if r.1 {
                    '+'
                } else {
                    '.'
                }
            })
            .collect();
        println!("{a1:>4} {line}");
    }
}
