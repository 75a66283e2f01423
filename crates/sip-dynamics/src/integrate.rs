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
//! are set-valued: at zero velocity the friction force is whatever holds the body still, up to
//! its bound. [`step`] resolves them per step, as event-free time-stepping schemes for
//! rigid bodies with friction do (Stewart and Trinkle 1996; Acary and Brogliato 2008): the
//! velocities after the step are `v' = v_free + h M^-1 f` where `v_free` is the step without dry
//! friction, and the friction impulse `h f` is chosen so that each body either ends the step at
//! rest with its friction within the bound (it sticks), or slides with the kinetic force against
//! its new velocity. The two bodies are coupled through the symmetric inverse mass matrix, so the
//! nine combinations of (stick, slide right, slide left) for the cart and the pendulum are tried
//! in a fixed order and the first consistent one is taken. The result never chatters at zero
//! velocity, however long the step: a cart pushed below its friction stays exactly at rest. The
//! cart's bound at rest is `fs` when it starts the step at rest, `fc` when it comes to rest
//! during it. Semi-implicit Euler then moves the positions with the new velocities (friction is
//! part of the scheme); explicit Euler keeps its old-velocity positions, and RK4 takes its
//! smooth step and the friction impulse after it, the positions corrected by half the impulse's
//! velocity change times the step (the friction force acts over the whole step), a body that
//! was at rest and sticks staying put.
//! Without dry friction (the paper's plant) [`step`] is [`step_with`], bit for bit.

use crate::eom::{State, accel_with};
use crate::params::Coeffs;

/// Integration scheme for one step of length `h`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Integrator {
    /// Symplectic (semi-implicit) Euler, the default: `v' = v + h a(s)`, then `p' = p + h v'`.
    #[default]
    #[cfg_attr(feature = "serde", serde(rename = "semi-implicit", alias = "semi-implicit-euler"))]
    SemiImplicitEuler,
    /// The paper's Eq. (Euler) read literally: `v' = v + h a(s)`, `p' = p + h v`.
    #[cfg_attr(feature = "serde", serde(rename = "explicit", alias = "explicit-euler"))]
    ExplicitEuler,
    /// Classical fourth-order Runge-Kutta (voltage and force held over the step).
    #[cfg_attr(feature = "serde", serde(rename = "rk4"))]
    Rk4,
}

impl Integrator {
    /// All schemes, in declaration order.
    pub const ALL: [Integrator; 3] = [Self::SemiImplicitEuler, Self::ExplicitEuler, Self::Rk4];

    /// The one name of the scheme on the command line, in files (TOML, JSON) and in Python:
    /// `semi-implicit`, `explicit` or `rk4`. (Files written before this spelling, with
    /// `semi-implicit-euler` or `explicit-euler`, still read.)
    pub const fn name(self) -> &'static str {
        match self {
            Self::SemiImplicitEuler => "semi-implicit",
            Self::ExplicitEuler => "explicit",
            Self::Rk4 => "rk4",
        }
    }

    /// Inverse of [`Integrator::name`].
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|i| i.name() == s)
    }
}

impl core::fmt::Display for Integrator {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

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
/// `c.tc`; see the module's notes). Without dry friction it is [`step_with`].
#[inline(always)]
pub fn step(c: &Coeffs, integrator: Integrator, h: f64, s: State, volts: f64, force: f64) -> State {
    if c.fc == 0.0 && c.fs == 0.0 && c.tc == 0.0 {
        return step_with(c, integrator, h, s, volts, force);
    }
    match integrator {
        Integrator::SemiImplicitEuler => {
            let (xdd, add) = accel_with(c, s.x_dot, s.alpha, s.alpha_dot, volts, force);
            let (x_dot, alpha_dot) = dry_friction(c, h, &s, s.x_dot + h * xdd, s.alpha_dot + h * add);
            State { x: s.x + h * x_dot, alpha: s.alpha + h * alpha_dot, x_dot, alpha_dot }
        }
        Integrator::ExplicitEuler => {
            let (xdd, add) = accel_with(c, s.x_dot, s.alpha, s.alpha_dot, volts, force);
            let (x_dot, alpha_dot) = dry_friction(c, h, &s, s.x_dot + h * xdd, s.alpha_dot + h * add);
            State { x: s.x + h * s.x_dot, alpha: s.alpha + h * s.alpha_dot, x_dot, alpha_dot }
        }
        Integrator::Rk4 => {
            let n = rk4(c, h, s, volts, force);
            let (x_dot, alpha_dot) = dry_friction(c, h, &s, n.x_dot, n.alpha_dot);
            // The friction force acts over the whole step: the positions move by half its
            // velocity change times the step; a body that was at rest and stays stuck stays put.
            let moved = |p0: f64, p: f64, v0: f64, v_free: f64, v: f64| {
                if v0 == 0.0 && v == 0.0 { p0 } else { p + 0.5 * h * (v - v_free) }
            };
            State {
                x: moved(s.x, n.x, s.x_dot, n.x_dot, x_dot),
                alpha: moved(s.alpha, n.alpha, s.alpha_dot, n.alpha_dot, alpha_dot),
                x_dot,
                alpha_dot,
            }
        }
    }
}

/// How a body ends a step under dry friction.
#[derive(Clone, Copy, PartialEq)]
enum Mode {
    /// No dry friction on it.
    Free,
    /// At rest, held by a friction force within its bound.
    Stick,
    /// Sliding in the direction of the sign (+1 or -1), against the kinetic force.
    Slide(f64),
}

/// The velocities `(x_dot, alpha_dot)` at the end of a step from `s` whose velocities without
/// dry friction would be `(vx, va)`: the friction impulse resolved as the module's notes say.
fn dry_friction(c: &Coeffs, h: f64, s: &State, vx: f64, va: f64) -> (f64, f64) {
    let (sn, co) = crate::math::sin_cos(s.alpha);
    let inv_d = 1.0 / (c.d0 + c.d_sin2 * (sn * sn));
    // The inverse mass matrix in (cart force, pivot torque), symmetric.
    let (b00, b01, b11) = (c.x_f * inv_d, c.a_f * co * inv_d, c.a_t * inv_d);
    let cart_hold = if s.x_dot == 0.0 { c.fs } else { c.fc };
    let modes = |bound: f64, kinetic: f64| -> [Option<Mode>; 3] {
        if bound == 0.0 && kinetic == 0.0 {
            [Some(Mode::Free), None, None]
        } else {
            [Some(Mode::Stick), Some(Mode::Slide(1.0)), Some(Mode::Slide(-1.0))]
        }
    };
    // The impulse per unit step that stops a body: `r = -v_free / h`.
    let (r0, r1) = (-vx / h, -va / h);
    let tol = |bound: f64| bound * (1.0 + 1e-12);
    for mx in modes(cart_hold, c.fc).into_iter().flatten() {
        for ma in modes(c.tc, c.tc).into_iter().flatten() {
            let known = |m: Mode, kinetic: f64| match m {
                Mode::Slide(sign) => -sign * kinetic,
                _ => 0.0,
            };
            let (f, t) = match (mx, ma) {
                (Mode::Stick, Mode::Stick) => {
                    let det = b00 * b11 - b01 * b01;
                    ((b11 * r0 - b01 * r1) / det, (b00 * r1 - b01 * r0) / det)
                }
                (Mode::Stick, _) => {
                    let t = known(ma, c.tc);
                    ((r0 - b01 * t) / b00, t)
                }
                (_, Mode::Stick) => {
                    let f = known(mx, c.fc);
                    (f, (r1 - b01 * f) / b11)
                }
                _ => (known(mx, c.fc), known(ma, c.tc)),
            };
            let nx = if mx == Mode::Stick { 0.0 } else { vx + h * (b00 * f + b01 * t) };
            let na = if ma == Mode::Stick { 0.0 } else { va + h * (b01 * f + b11 * t) };
            let ok = |m: Mode, force: f64, v: f64, bound: f64| match m {
                Mode::Free => true,
                Mode::Stick => force.abs() <= tol(bound),
                Mode::Slide(sign) => v * sign > 0.0,
            };
            if ok(mx, f, nx, cart_hold) && ok(ma, t, na, c.tc) {
                return (nx, na);
            }
        }
    }
    // No combination is consistent only through rounding at a boundary: slide both against
    // their free velocities.
    let f = -c.fc * vx.signum();
    let t = -c.tc * va.signum();
    (vx + h * (b00 * f + b01 * t), va + h * (b01 * f + b11 * t))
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
