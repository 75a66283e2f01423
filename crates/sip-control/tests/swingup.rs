//! The energy swing-up with the LQR catch (issue 16): its energy against the plant's own, the
//! angle wrap, and the target: every one of 50 seeded near-hanging starts on the nominal plant
//! upright within 10 deg for the last 3 s of 15, the cart inside +-0.35 m.

use sip_control::lqr::{LqrDesign, LqrWeights};
use sip_control::swingup::{Mode, wrap_angle};
use sip_control::{Controller, Lqr, SwingUp, SwingUpGains};
use sip_dynamics::{Env, EnvConfig, Params, SamplePeriod, State, energy};
use std::f64::consts::PI;

fn controller(params: &Params) -> SwingUp {
    let lqr = Lqr::new(params, &LqrWeights::QUANSER, LqrDesign::Discrete { dt: SamplePeriod::PAPER }).unwrap();
    SwingUp::new(params, lqr, SwingUpGains::default())
}

#[test]
fn the_pendulum_energy_is_the_plants_own_less_the_cart_and_zero_upright() {
    let p = Params::default();
    let c = controller(&p);
    let weight = p.mp * p.g * p.lp;
    assert!((c.energy(PI, 0.0) + 2.0 * weight).abs() < 1e-12, "hanging at rest: -2 M_p g l_p");
    assert_eq!(c.energy(0.0, 0.0), 0.0);
    for (a, ad) in [(0.3, 1.0), (2.5, -4.0), (-7.0, 0.5), (PI, 6.0)] {
        // sip_dynamics::energy with the cart at rest is the pendulum's, from the pivot's height.
        let whole = energy(&p, &State::new(0.0, a, 0.0, ad)) - weight;
        assert!((c.energy(a, ad) - whole).abs() < 1e-12, "{a} {ad}");
    }
}

#[test]
fn angles_wrap_to_minus_pi_pi() {
    for (a, w) in [(0.0, 0.0), (PI, PI), (-PI, PI), (3.0 * PI, PI), (2.0 * PI + 0.1, 0.1), (-2.0 * PI - 0.1, -0.1)] {
        assert!((wrap_angle(a) - w).abs() < 1e-12, "{a} -> {}", wrap_angle(a));
    }
}

#[test]
fn it_swings_up_from_every_near_hanging_start_with_the_cart_inside_35_cm() {
    let cfg = EnvConfig { max_steps: 0, ..EnvConfig::swing_up() };
    let mut c = controller(&cfg.params);
    let mut times = Vec::new();
    let mut max_x: f64 = 0.0;
    for seed in 0..50 {
        let mut env = Env::new(cfg, seed).unwrap();
        c.reset();
        let mut obs = env.observation();
        let mut last_far = 0.0;
        for k in 1..=750 {
            let st = env.step(c.control(&obs.to_array())).unwrap();
            assert!(!st.terminated, "seed {seed}: off the track at {} s", k as f64 * 0.02);
            obs = st.obs;
            max_x = max_x.max(st.state.x.abs());
            if wrap_angle(st.state.alpha).abs() > 10f64.to_radians() {
                last_far = k as f64 * 0.02;
            }
        }
        assert!(last_far <= 12.0, "seed {seed}: not upright for the last 3 s (last away at {last_far} s)");
        assert_eq!(c.mode(), Mode::Catch, "seed {seed}");
        times.push(last_far);
    }
    times.sort_by(f64::total_cmp);
    assert!(max_x <= 0.35, "max |x| {max_x} m");
    assert!(times[25] < 5.0, "median time to upright {} s", times[25]);
}
