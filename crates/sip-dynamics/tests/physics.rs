//! Physics checks against independent references: a literal transcription of the paper's
//! equations, hand-computed magnitudes, finite differences, symmetry and energy behaviour.

use sip_dynamics::*;

/// The paper's Eq. (EOM) transcribed term by term from the LaTeX, with `libm` trigonometry: an
/// implementation independent of the folded coefficients in `Params::coefficients`.
fn seed_eom(p: &Params, s: &State, v: f64) -> (f64, f64) {
    let (a, ad, xd) = (s.alpha, s.alpha_dot, s.x_dot);
    let (sa, ca) = (libm::sin(a), libm::cos(a));
    let r = p.r;
    let d = 4.0 * p.m * r * r + p.mp * r * r + 4.0 * p.jm * p.kg * p.kg + 3.0 * p.mp * r * r * sa * sa;
    let xdd = -(3.0 * r * r * p.bp * ca * ad) / (p.lp * d)
        - (4.0 * p.mp * p.lp * r * r * sa * ad * ad) / d
        - (4.0 * (p.rm * r * r * p.beq + p.kg * p.kg * p.kt * p.km) * xd) / (p.rm * d)
        + (3.0 * p.mp * r * r * p.g * ca * sa) / d
        + (4.0 * r * p.kg * p.kt * v) / (p.rm * d);
    let inert = p.m * r * r + p.mp * r * r + p.jm * p.kg * p.kg;
    let add = -(3.0 * inert * p.bp * ad) / (p.mp * p.lp * p.lp * d)
        - (3.0 * p.mp * r * r * ca * sa * ad * ad) / d
        - (3.0 * (p.rm * r * r * p.beq + p.kg * p.kg * p.kt * p.km) * ca * xd) / (p.rm * p.lp * d)
        + (3.0 * inert * p.g * sa) / (p.lp * d)
        + (3.0 * r * p.kg * p.kt * ca * v) / (p.rm * p.lp * d);
    (xdd, add)
}

fn close(a: f64, b: f64, rel: f64, what: &str) {
    let tol = rel * a.abs().max(b.abs()).max(1e-12);
    assert!((a - b).abs() <= tol, "{what}: {a} vs {b} (tolerance {tol:e})");
}

#[test]
fn eom_matches_literal_transcription_of_the_seed() {
    let p = Params::default();
    let states = [
        State::new(0.0, 0.0, 0.0, 0.0),
        State::new(0.1, 0.05, -0.2, 0.7),
        State::new(-0.3, -0.2, 0.5, -1.5),
        State::new(0.0, 3.0, 1.0, 4.0),
        State::new(0.2, -2.5, -0.8, 10.0),
    ];
    for s in states {
        for v in [-10.0, -3.3, 0.0, 2.0, 10.0] {
            let (a, b) = accelerations(&p, &s, v);
            let (ea, eb) = seed_eom(&p, &s, v);
            close(a, ea, 1e-12, &format!("x_ddot at {s:?}, {v} V"));
            close(b, eb, 1e-12, &format!("alpha_ddot at {s:?}, {v} V"));
        }
    }
}

#[test]
fn eom_hand_computed_values() {
    // Computed by hand from the appendix table (the sanity magnitudes of `docs/reference.md`):
    // D(0) = 4*0.94*r^2 + 0.23*r^2 + 4*3.9e-7*3.71^2 = 1.8235877e-4 kg m^2.
    let p = Params::default();
    close(p.d0(), 1.823_587_7e-4, 1e-6, "D(0)");
    let (xdd, add) = accelerations(&p, &State::default(), 1.0);
    close(xdd, 1.524, 1e-3, "x_ddot per volt at upright");
    close(add, 3.462, 1e-3, "alpha_ddot per volt at upright");
    let (xdd, _) = accelerations(&p, &State::new(0.0, 0.0, 1.0, 0.0), 0.0);
    close(-xdd, 11.61, 1e-3, "cart velocity damping");
    // Gravity term: alpha_ddot per rad of alpha for small alpha.
    let (_, add) = accelerations(&p, &State::new(0.0, 1e-7, 0.0, 0.0), 0.0);
    close(add / 1e-7, 25.66, 1e-3, "gravity term of alpha_ddot");
    // Lying horizontal (alpha = 90 deg) at rest, no voltage: cos = 0 kills the x_ddot gravity term
    // and D = D(0) + 3 Mp r^2.
    let (xdd, add) = accelerations(&p, &State::new(0.0, core::f64::consts::FRAC_PI_2, 0.0, 0.0), 0.0);
    assert!(xdd.abs() < 1e-12, "x_ddot at 90 deg: {xdd}");
    let d90 = p.d0() + 3.0 * p.mp * p.r * p.r;
    close(add, 3.0 * p.inertia_group() * p.g / (p.lp * d90), 1e-12, "alpha_ddot at 90 deg");
}

#[test]
fn linearization_matches_finite_differences_and_known_eigenvalues() {
    let p = Params::default();
    let (a, b) = linearize(&p);
    let f = |s: [f64; 4], v: f64| derivative(&p, &State::from_array(s), v);
    let eps = 1e-6;
    for j in 0..4 {
        let mut sp = [0.0; 4];
        let mut sm = [0.0; 4];
        sp[j] = eps;
        sm[j] = -eps;
        let (fp, fm) = (f(sp, 0.0), f(sm, 0.0));
        for i in 0..4 {
            let fd = (fp[i] - fm[i]) / (2.0 * eps);
            assert!((fd - a[(i, j)]).abs() <= 1e-6 * (1.0 + a[(i, j)].abs()), "A[{i},{j}] = {} vs fd {fd}", a[(i, j)]);
        }
    }
    let (fp, fm) = (f([0.0; 4], eps), f([0.0; 4], -eps));
    for i in 0..4 {
        let fd = (fp[i] - fm[i]) / (2.0 * eps);
        assert!((fd - b[i]).abs() <= 1e-6 * (1.0 + b[i].abs()), "B[{i}] = {} vs fd {fd}", b[i]);
    }
    let mut eig: Vec<f64> = a
        .complex_eigenvalues()
        .iter()
        .map(|z| {
            assert!(z.im.abs() < 1e-9, "complex eigenvalue {z}");
            z.re
        })
        .collect();
    eig.sort_by(|x, y| x.partial_cmp(y).unwrap());
    let expect = [-11.96, -4.52, 0.0, 4.78];
    for (e, x) in eig.iter().zip(expect) {
        assert!((e - x).abs() < 0.01, "eigenvalues {eig:?} vs {expect:?}");
    }
}

fn rollout(integrator: Integrator, s0: State, volts: impl Fn(usize) -> f64, n: usize) -> Vec<State> {
    let c = Params::default().coefficients();
    let mut s = s0;
    let mut out = vec![s];
    for k in 0..n {
        s = step_with(&c, integrator, 0.02, s, volts(k), 0.0);
        out.push(s);
    }
    out
}

#[test]
fn mirror_symmetry_is_exact() {
    let s0 = State::new(0.03, -0.04, 0.02, 0.1);
    let neg = State::new(-s0.x, -s0.alpha, -s0.x_dot, -s0.alpha_dot);
    let volts = |k: usize| 6.0 * libm::sin(0.37 * k as f64) - 1.5;
    for integ in Integrator::ALL {
        let a = rollout(integ, s0, volts, 300);
        let b = rollout(integ, neg, |k| -volts(k), 300);
        for (k, (sa, sb)) in a.iter().zip(&b).enumerate() {
            for (u, w) in sa.to_array().iter().zip(sb.to_array()) {
                assert_eq!(u.to_bits(), (-w).to_bits(), "{integ}: step {k}: {sa:?} vs {sb:?}");
            }
        }
    }
}

/// Energy over a long swing of the frictionless plant around the hanging position.
fn energy_series(integ: Integrator, h: f64, n: usize) -> (f64, Vec<f64>) {
    let p = Params::frictionless();
    let c = p.coefficients();
    let mut s = State::new(0.0, core::f64::consts::PI - 0.8, 0.0, 0.0);
    let e0 = energy(&p, &s);
    let mut e = Vec::with_capacity(n);
    for _ in 0..n {
        s = step_with(&c, integ, h, s, 0.0, 0.0);
        e.push(energy(&p, &s));
    }
    (e0, e)
}

#[test]
fn energy_rk4_conserves_semi_implicit_bounded_explicit_drifts() {
    let n = 100_000;
    // Energy scale: the swing's potential energy range Mp g lp (1 - cos 0.8) ~ 0.22 J.
    let scale = {
        let p = Params::frictionless();
        p.mp * p.g * p.lp * (1.0 - libm::cos(0.8))
    };
    let (e0, rk) = energy_series(Integrator::Rk4, 0.002, n);
    let dev = rk.iter().map(|e| (e - e0).abs()).fold(0.0, f64::max);
    assert!(dev < 1e-9 * scale.max(1.0) + 1e-9, "RK4 energy deviation {dev:e} J");

    // Semi-implicit Euler: bounded. It never gains more than a few percent of the swing energy
    // (no upward drift: the last tenth rises no higher than the first), and over one 10 s
    // episode it stays within 15 % (the O(h omega) oscillation of a first-order scheme). (Over 100k steps it slowly dissipates: with the IP02's
    // angle-dependent cart-pendulum coupling the velocity-form scheme is not exactly symplectic;
    // see the `integrate` module docs.)
    let (e0, si) = energy_series(Integrator::SemiImplicitEuler, 0.02, n);
    let up = |w: &[f64]| w.iter().map(|e| e - e0).fold(f64::MIN, f64::max);
    let (up_first, up_last) = (up(&si[..n / 10]), up(&si[9 * n / 10..]));
    assert!(up(&si) < 0.06 * scale, "semi-implicit energy rose {:e} J (scale {scale:e})", up(&si));
    assert!(up_last <= up_first, "semi-implicit energy drifts upward: {up_first:e} -> {up_last:e}");
    let episode = si[..500].iter().map(|e| (e - e0).abs()).fold(0.0, f64::max);
    assert!(episode < 0.15 * scale, "semi-implicit energy band over 500 steps: {episode:e} J");
    assert!(si.iter().all(|e| e.is_finite() && *e >= -Params::frictionless().mp * 9.8 * 0.3302 - 1e-12));

    // Explicit Euler (the paper's equation read literally) drifts: it gains energy steadily.
    let (e0, ex) = energy_series(Integrator::ExplicitEuler, 0.02, n);
    let gain = |k: usize| ex[k] - e0;
    assert!(gain(n / 10) > 10.0 * scale, "explicit Euler gained only {:e} J", gain(n / 10));
    assert!(gain(499) > 2.0 * episode, "explicit Euler over 500 steps: {:e} J", gain(499));
    assert!(
        gain(n - 1) > 5.0 * gain(n / 10),
        "explicit Euler energy not drifting: {:e} -> {:e}",
        gain(n / 10),
        gain(n - 1)
    );
}

#[test]
fn rk4_is_fourth_order_and_euler_first_order() {
    // Against an RK4 reference at h/64, error at t = 1 s from a balanced-region state.
    let c = Params::default().coefficients();
    let s0 = State::new(0.0, 0.1, 0.0, 0.0);
    let run = |integ: Integrator, h: f64| {
        let mut s = s0;
        let n = (1.0 / h).round() as usize;
        for _ in 0..n {
            s = step_with(&c, integ, h, s, 1.0, 0.0);
        }
        s.alpha
    };
    let reference = run(Integrator::Rk4, 0.02 / 64.0);
    let err = |integ, h| (run(integ, h) - reference).abs();
    let r4 = err(Integrator::Rk4, 0.02) / err(Integrator::Rk4, 0.01);
    assert!(r4 > 12.0 && r4 < 20.0, "RK4 error ratio on halving h: {r4} (expect ~16)");
    let r1 = err(Integrator::SemiImplicitEuler, 0.02) / err(Integrator::SemiImplicitEuler, 0.01);
    assert!(r1 > 1.6 && r1 < 2.5, "semi-implicit error ratio: {r1} (expect ~2)");
}

/// FNV-1a over the bits of every state of a fixed 1000-step rollout.
fn digest(states: &[State]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for s in states {
        for v in s.to_array() {
            for b in v.to_bits().to_le_bytes() {
                h ^= b as u64;
                h = h.wrapping_mul(0x0000_0100_0000_01b3);
            }
        }
    }
    h
}

/// Golden digests of a fixed 1000-step rollout per integrator (no termination; voltage a fixed
/// sum of sines, partly saturating). A mismatch means the plant's arithmetic changed: a
/// parameter, the equations, the integrator, the order of floating-point operations, or the
/// sin/cos kernel. Every trained policy, golden trajectory and published number depends on these
/// bits: if the change is intended, say why in the commit and update the digests.
#[test]
fn golden_rollout_digest() {
    let volts = |k: usize| {
        let t = k as f64 * 0.02;
        12.0 * libm::sin(2.1 * t) + 3.0 * libm::sin(7.3 * t)
    };
    let s0 = State::new(0.01, 0.02, -0.01, 0.03);
    let got: Vec<(Integrator, u64)> =
        Integrator::ALL.iter().map(|&i| (i, digest(&rollout(i, s0, |k| volts(k).clamp(-10.0, 10.0), 1000)))).collect();
    let expect = [
        (Integrator::SemiImplicitEuler, GOLDEN[0]),
        (Integrator::ExplicitEuler, GOLDEN[1]),
        (Integrator::Rk4, GOLDEN[2]),
    ];
    assert_eq!(
        got,
        expect,
        "golden digests changed: {:?}",
        got.iter().map(|g| format!("{:#018x}", g.1)).collect::<Vec<_>>()
    );
}

const GOLDEN: [u64; 3] = [0x3bb5_283e_c504_7687, 0xbda1_a656_17a6_a1eb, 0x5941_7430_ff8c_6701];

// ---- Dry friction ----------------------------------------------------------------------

/// The hanging pendulum at rest over a cart at rest.
const HANGING: State = State::new(0.0, core::f64::consts::PI, 0.0, 0.0);

fn run_steps(p: &Params, integ: Integrator, h: f64, s0: State, volts: f64, n: usize) -> Vec<State> {
    let c = p.coefficients();
    let mut s = s0;
    let mut out = vec![s];
    for _ in 0..n {
        s = step(&c, integ, h, s, volts, 0.0);
        out.push(s);
    }
    out
}

#[test]
fn without_dry_friction_the_step_is_the_smooth_step_bit_for_bit() {
    let p = Params::default();
    assert!(!p.has_dry_friction());
    let c = p.coefficients();
    let s = State::new(0.05, 0.1, -0.2, 0.3);
    for integ in Integrator::ALL {
        for v in [-10.0, 0.0, 3.3] {
            let a = step(&c, integ, 0.02, s, v, 0.5);
            let b = step_with(&c, integ, 0.02, s, v, 0.5);
            assert_eq!(a.to_array().map(f64::to_bits), b.to_array().map(f64::to_bits), "{integ}");
        }
    }
}

#[test]
fn a_cart_pushed_below_its_stiction_stays_exactly_at_rest_with_every_scheme() {
    // 1 V pushes with 1.72 N; stiction 2 N holds it, Coulomb 1 N alone would not.
    let p = Params { fc: 1.0, fs: 2.0, ..Params::default() };
    assert!(p.force_per_volt() * 1.0 < 2.0 && p.force_per_volt() > 1.0);
    for integ in Integrator::ALL {
        for volts in [1.0, -1.0, 0.5] {
            let traj = run_steps(&p, integ, 0.02, HANGING, volts, 500);
            assert!(traj.iter().all(|s| s.x == 0.0 && s.x_dot == 0.0), "{integ} {volts} V");
        }
        // The same push on a cart already sliding keeps it sliding (kinetic 1 N < 1.72 N): it
        // speeds up to where the viscous friction takes the rest, (1.72 - 1) N / 13.1 N s/m.
        let moving = State { x_dot: 0.01, ..HANGING };
        let traj = run_steps(&p, integ, 0.02, moving, 1.0, 200);
        assert!(traj.iter().all(|s| s.x_dot > 0.0), "{integ}: the push beats the kinetic friction");
        assert!(traj.last().unwrap().x_dot > 0.04, "{integ}: {:?}", traj.last());
        // Above the stiction it breaks away.
        let traj = run_steps(&p, integ, 0.02, HANGING, 1.5, 50);
        assert!(traj.last().unwrap().x > 1e-3, "{integ}: 2.6 N breaks a 2 N stiction");
    }
}

#[test]
fn a_sliding_cart_comes_to_rest_without_chattering() {
    // No viscous friction or back-EMF: only Coulomb friction stops the cart.
    let p = Params { fc: 1.0, beq: 0.0, km: 0.0, bp: 0.0, ..Params::default() };
    for integ in Integrator::ALL {
        let traj = run_steps(&p, integ, 0.02, State { x_dot: 0.3, ..HANGING }, 0.0, 500);
        let stop = traj.iter().position(|s| s.x_dot == 0.0).expect("the cart stops");
        // Stopped within a few steps of the time the friction takes off a frictionless
        // cart's momentum (the swinging pendulum it set going moves the time a little).
        let t_stop = stop as f64 * 0.02;
        let t_ideal = 0.3 * p.translating_mass() / 1.0;
        assert!((t_stop - t_ideal).abs() < 0.25 * t_ideal, "{integ}: stopped at {t_stop} s, ideal {t_ideal}");
        // It never slides backwards through zero on a scheme that does not pump the pendulum
        // up (explicit Euler gains energy, and its growing swing pulls the cart back).
        if integ != Integrator::ExplicitEuler {
            assert!(traj[..stop + 50].iter().all(|s| s.x_dot >= 0.0), "{integ}: the cart chattered");
        }
        // The swinging pendulum can pull it off again, but it never jitters about zero step by
        // step: no two consecutive sign changes of the velocity.
        let signs: Vec<i8> = traj.iter().map(|s| (s.x_dot > 0.0) as i8 - (s.x_dot < 0.0) as i8).collect();
        let flips = signs.windows(3).filter(|w| w[0] != 0 && w[1] == 0 && w[2] == -w[0]).count();
        assert_eq!(flips, 0, "{integ}");
    }
}

#[test]
fn dry_friction_dissipates_exactly_the_work_it_does() {
    // Independent check: with only dry friction (no viscous terms, no back-EMF, no voltage),
    // the energy lost equals fc * (distance slid) + tc * (angle turned), integrated along a
    // fine RK4 trajectory.
    let p = Params { fc: 0.4, tc: 0.002, beq: 0.0, km: 0.0, bp: 0.0, ..Params::default() };
    let h = 1e-4;
    let c = p.coefficients();
    let mut s = State::new(0.0, 2.5, 0.4, 1.0);
    let e0 = energy(&p, &s);
    let mut work = 0.0;
    for _ in 0..30_000 {
        let n = step(&c, Integrator::Rk4, h, s, 0.0, 0.0);
        work += p.fc * (n.x - s.x).abs() + p.tc * (n.alpha - s.alpha).abs();
        s = n;
    }
    let lost = e0 - energy(&p, &s);
    assert!(lost > 0.05, "it dissipates: {lost} J");
    close(lost, work, 0.02, "energy lost vs friction work");
}

#[test]
fn friction_parameters_are_validated() {
    assert!(Params { fc: -1.0, ..Params::default() }.validate().is_err());
    assert!(Params { tc: f64::NAN, ..Params::default() }.validate().is_err());
    assert_eq!(
        Params { fc: 1.0, fs: 0.5, ..Params::default() }.validate(),
        Err(Error::InvalidParameter { field: "fs" })
    );
    Params { fc: 1.0, fs: 0.0, ..Params::default() }.validate().unwrap();
    Params { fc: 1.0, fs: 1.5, tc: 0.01, ..Params::default() }.validate().unwrap();
}
