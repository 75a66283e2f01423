//! Time integration of Eq. (EOM) over one control period with the voltage held constant
//! (zero-order hold).
//!
//! ## The paper's update scheme and its ambiguity
//! The paper says it uses "a modified version of semi-implicit Euler's method, which almost
//! conserves energy", but its Eq. (Euler), read literally, updates the positions with the *old*
//! velocities (`x_{t+1} = x_t + h x_dot_t`): that is explicit (forward) Euler, which gains energy
//! and drifts. Gymnasium's CartPole `"semi-implicit euler"` updates the velocities first and the
//! positions from the *new* velocities: the symplectic scheme with the energy behaviour the paper
//! describes. sip defaults to the symplectic reading ([`Integrator::SemiImplicitEuler`]), offers
//! the literal reading ([`Integrator::ExplicitEuler`]) and classical RK4 as an accurate
//! reference ([`Integrator::Rk4`]).
//!
//! ## Measured energy behaviour (frictionless plant, no voltage, `tests/physics.rs`)
//! * RK4 at h = 2 ms conserves [`crate::energy`] to ~3e-10 J over 100k steps.
//! * Semi-implicit Euler at h = 20 ms stays in a bounded band: it never gains more than ~5 % of
//!   the swing energy. It is exactly symplectic only for a constant mass matrix; with the IP02's
//!   angle-dependent cart-pendulum coupling (and the velocity-dependent `alpha_dot^2` terms) it
//!   slowly *dissipates*: a 0.8 rad swing about the hanging position loses most of its swing
//!   energy over 100k steps (2000 s), a 0.1 rad swing about a third. Over one 10 s episode the
//!   band is ~12 % of the swing energy.
//! * Explicit Euler gains energy without bound (hundreds of joules over the same run).
//!
//! ## Dry friction
//! Coulomb friction at the cart (`fc`) and the pivot (`tc`) and stiction at the cart (`fs`)
//! are set-valued at zero velocity; [`step`] resolves them per step by the scheme every plant
//! shares ([`crate::mechanism`]'s notes). Without dry friction (the paper's plant) [`step`] is
//! [`step_with`], bit for bit.

use crate::eom::{State, accel_with};
pub use crate::mechanism::Integrator;
use crate::mechanism::{Mechanism, step_mechanism};
use crate::params::Coeffs;

/// Advance `s` by one step of `h` seconds with voltage `volts` (V) and external cart force
/// `force` (N) held constant.
#[inline(always)]
pub fn step_with(c: &Coeffs, integrator: Integrator, h: f64, s: State, volts: f64, force: f64) -> State {
    match integrator {
        Integrator::SemiImplicitEuler | Integrator::ExplicitEuler => {
            let (xdd, add) = accel_with(c, s.x_dot, s.alpha, s.alpha_dot, volts, force);
            euler_update(integrator == Integrator::SemiImplicitEuler, h, &s, xdd, add)
        }
        Integrator::Rk4 => rk4(c, h, s, volts, force),
    }
}

/// One Euler step of `s` over `h` (s) with the accelerations `xdd` (m/s^2) and `add` (rad/s^2):
/// semi-implicit (the velocities first, then the positions from the new velocities) or explicit.
#[inline(always)]
pub fn euler_update(semi_implicit: bool, h: f64, s: &State, xdd: f64, add: f64) -> State {
    let x_dot = s.x_dot + h * xdd;
    let alpha_dot = s.alpha_dot + h * add;
    if semi_implicit {
        State { x: s.x + h * x_dot, alpha: s.alpha + h * alpha_dot, x_dot, alpha_dot }
    } else {
        State { x: s.x + h * s.x_dot, alpha: s.alpha + h * s.alpha_dot, x_dot, alpha_dot }
    }
}

/// Advance `s` by one step as [`step_with`] does, with the plant's dry friction (`c.fc`, `c.fs`,
/// `c.tc`), resolved as [`crate::mechanism`]'s notes say. Without dry friction it is
/// [`step_with`].
#[inline(always)]
pub fn step(c: &Coeffs, integrator: Integrator, h: f64, s: State, volts: f64, force: f64) -> State {
    if c.dry_friction().is_none() {
        return step_with(c, integrator, h, s, volts, force);
    }
    let (q, v) = step_mechanism(c, integrator, h, [s.x, s.alpha], [s.x_dot, s.alpha_dot], volts, force);
    State { x: q[0], alpha: q[1], x_dot: v[0], alpha_dot: v[1] }
}

#[inline(always)]
fn deriv(c: &Coeffs, s: &State, volts: f64, force: f64) -> State {
    let (xdd, add) = accel_with(c, s.x_dot, s.alpha, s.alpha_dot, volts, force);
    State { x: s.x_dot, alpha: s.alpha_dot, x_dot: xdd, alpha_dot: add }
}

#[inline(always)]
fn axpy(s: &State, h: f64, d: &State) -> State {
    State {
        x: s.x + h * d.x,
        alpha: s.alpha + h * d.alpha,
        x_dot: s.x_dot + h * d.x_dot,
        alpha_dot: s.alpha_dot + h * d.alpha_dot,
    }
}

#[inline(always)]
fn rk4(c: &Coeffs, h: f64, s: State, volts: f64, force: f64) -> State {
    let k1 = deriv(c, &s, volts, force);
    let k2 = deriv(c, &axpy(&s, 0.5 * h, &k1), volts, force);
    let k3 = deriv(c, &axpy(&s, 0.5 * h, &k2), volts, force);
    let k4 = deriv(c, &axpy(&s, h, &k3), volts, force);
    let w = h / 6.0;
    State {
        x: s.x + w * (k1.x + 2.0 * k2.x + 2.0 * k3.x + k4.x),
        alpha: s.alpha + w * (k1.alpha + 2.0 * k2.alpha + 2.0 * k3.alpha + k4.alpha),
        x_dot: s.x_dot + w * (k1.x_dot + 2.0 * k2.x_dot + 2.0 * k3.x_dot + k4.x_dot),
        alpha_dot: s.alpha_dot + w * (k1.alpha_dot + 2.0 * k2.alpha_dot + 2.0 * k3.alpha_dot + k4.alpha_dot),
    }
}
