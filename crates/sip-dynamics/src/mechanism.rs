//! A plant as its equations of motion: the seam through which every cart-pendulum plant (the
//! single pendulum of the paper, the double pendulum) is integrated by the same schemes, dry
//! friction included.
//!
//! A [`Mechanism`] with `Q` generalised coordinates (the cart first, then the links) gives its
//! accelerations at a state under a voltage and an external cart force; [`step_smooth`]
//! advances it by one step of the smooth schemes of [`Integrator`] (voltage and force held over
//! the step), and [`step_mechanism`] adds its dry friction. The single pendulum's [`Coeffs`] is
//! one (`Q = 2`): [`step_smooth`] on it is [`crate::step_with`] bit for bit (tested), and
//! [`crate::step`] with dry friction is [`step_mechanism`] on it; the double pendulum's
//! [`DipCoeffs`](crate::dip::DipCoeffs) is another (`Q = 3`).
//!
//! ## Dry friction
//! Each of the `Q` bodies' bearings (the cart on its track, the pivot, the double pendulum's
//! joint) may hold a Coulomb friction and, at rest, a static bound (stiction). They act on the
//! mechanism's *friction coordinates*, the rates of the bearings themselves: the cart's velocity,
//! the pivot's rate, the joint's relative rate (`alpha2_dot - alpha1_dot`), a linear change of
//! the generalised coordinates ([`Mechanism::bearings_of`]). In them the inverse mass matrix
//! `W` ([`Mechanism::bearing_inverse_mass`]) says how an impulse on each bearing changes each
//! bearing's rate. A friction force is set-valued at zero rate (whatever holds the bearing still,
//! up to its bound), and each step resolves it as event-free time-stepping schemes for rigid
//! bodies with friction do (Stewart and Trinkle 1996; Acary and Brogliato 2008): the rates after
//! the step are `u' = u_free + h W f`, with `u_free` the smooth step's, and the friction `f`
//! chosen so that each bearing either ends the step at rest with its friction within the bound
//! (it sticks), or slides with the kinetic force against its new rate. The `3^Q` combinations of
//! (stick, slide forward, slide back) are tried in a fixed order (the cart's outermost) and the
//! first consistent one is taken: a bearing pushed below its bound stays exactly at rest however
//! long the step, and never chatters about zero. A bearing's bound is its static one when it
//! starts the step at rest, its kinetic one when it comes to rest during it. Semi-implicit Euler
//! then moves the positions with the new rates (friction is part of the scheme); explicit Euler
//! keeps its old-rate positions, and RK4 takes its smooth step and the friction impulse after
//! it, the positions corrected by half the impulse's rate change times the step (the force acts
//! over the whole step), a bearing that was at rest and sticks staying put. Without dry friction
//! [`step_mechanism`] is [`step_smooth`], bit for bit.

use crate::eom::accel_with;
use crate::math::sin_cos;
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

/// The dry friction of a mechanism's `Q` bearings, in its friction coordinates (the cart's in
/// N, a joint's in N m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DryFriction<const Q: usize> {
    /// The kinetic (Coulomb) level of each bearing, >= 0.
    pub kinetic: [f64; Q],
    /// The bound at rest of a bearing that starts the step at rest, >= its kinetic level.
    pub at_rest: [f64; Q],
}

/// A cart-pendulum plant by its equations of motion: `Q` generalised coordinates `q` (the cart
/// position in m first, then the link angles in rad) and their rates `v`.
pub trait Mechanism<const Q: usize> {
    /// The accelerations `q_ddot` at `(q, v)` with motor voltage `volts` (V, not clipped here)
    /// and an external horizontal force on the cart `force` (N).
    fn accelerations(&self, q: &[f64; Q], v: &[f64; Q], volts: f64, force: f64) -> [f64; Q];

    /// The bearings' dry friction; `None` (the default) when there is none.
    fn dry_friction(&self) -> Option<DryFriction<Q>> {
        None
    }

    /// The inverse mass matrix at `q` in the friction coordinates, symmetric: entry `[i][j]`
    /// is the rate of change of bearing `i`'s rate per unit force on bearing `j`. Only called
    /// when [`Mechanism::dry_friction`] gives some.
    fn bearing_inverse_mass(&self, q: &[f64; Q]) -> [[f64; Q]; Q];

    /// The friction coordinates of generalised coordinates (or rates) `a`: the identity where
    /// every bearing is a coordinate's own (the default).
    #[inline(always)]
    fn bearings_of(&self, a: [f64; Q]) -> [f64; Q] {
        a
    }

    /// Inverse of [`Mechanism::bearings_of`].
    #[inline(always)]
    fn coordinates_of(&self, u: [f64; Q]) -> [f64; Q] {
        u
    }
}

impl Mechanism<2> for Coeffs {
    #[inline(always)]
    fn accelerations(&self, q: &[f64; 2], v: &[f64; 2], volts: f64, force: f64) -> [f64; 2] {
        let (xdd, add) = accel_with(self, v[0], q[1], v[1], volts, force);
        [xdd, add]
    }

    /// The cart's Coulomb force `fc` and stiction `fs`, the pivot's Coulomb torque `tc`.
    #[inline(always)]
    fn dry_friction(&self) -> Option<DryFriction<2>> {
        if self.fc == 0.0 && self.fs == 0.0 && self.tc == 0.0 {
            return None;
        }
        Some(DryFriction { kinetic: [self.fc, self.tc], at_rest: [self.fs, self.tc] })
    }

    /// `[[4 r^2, 3 r^2 cos(a) / l_p], [.., 3 (M r^2 + M_p r^2 + J_m K_g^2) / (M_p l_p^2)]] / D(a)`
    /// in (cart force, pivot torque): the channels of [`Coeffs`]' `x_f`, `a_f` and `a_t`.
    #[inline(always)]
    fn bearing_inverse_mass(&self, q: &[f64; 2]) -> [[f64; 2]; 2] {
        let (sn, co) = sin_cos(q[1]);
        let inv_d = 1.0 / (self.d0 + self.d_sin2 * (sn * sn));
        let (b00, b01, b11) = (self.x_f * inv_d, self.a_f * co * inv_d, self.a_t * inv_d);
        [[b00, b01], [b01, b11]]
    }
}

#[inline(always)]
fn axpy<const Q: usize>(a: &[f64; Q], s: f64, b: &[f64; Q]) -> [f64; Q] {
    core::array::from_fn(|i| a[i] + s * b[i])
}

/// Advance `(q, v)` by one step of `h` seconds of `integrator` with `volts` and `force` held
/// and the mechanism's dry friction resolved (see the [module docs](self)).
#[inline(always)]
pub fn step_mechanism<M: Mechanism<Q>, const Q: usize>(
    m: &M,
    integrator: Integrator,
    h: f64,
    q: [f64; Q],
    v: [f64; Q],
    volts: f64,
    force: f64,
) -> ([f64; Q], [f64; Q]) {
    let (q1, v_free) = step_smooth(m, integrator, h, q, v, volts, force);
    let Some(dry) = m.dry_friction() else {
        return (q1, v_free);
    };
    let w = m.bearing_inverse_mass(&q);
    let u0 = m.bearings_of(v);
    let u_free = m.bearings_of(v_free);
    let u = resolve(&dry, &w, h, &u0, &u_free);
    let v1 = m.coordinates_of(u);
    let q1 = match integrator {
        Integrator::SemiImplicitEuler => axpy(&q, h, &v1),
        Integrator::ExplicitEuler => q1,
        Integrator::Rk4 => {
            // The friction force acts over the whole step: the positions move by half its rate
            // change times the step; a bearing that was at rest and stays stuck stays put.
            let (p0, p) = (m.bearings_of(q), m.bearings_of(q1));
            m.coordinates_of(core::array::from_fn(|i| {
                if u0[i] == 0.0 && u[i] == 0.0 { p0[i] } else { p[i] + 0.5 * h * (u[i] - u_free[i]) }
            }))
        }
    };
    (q1, v1)
}

/// How a bearing ends a step under dry friction.
#[derive(Clone, Copy, PartialEq)]
enum Mode {
    /// No dry friction on it.
    Free,
    /// At rest, held by a friction force within its bound.
    Stick,
    /// Sliding in the direction of the sign (+1 or -1), against the kinetic force.
    Slide(f64),
}

const MODES: [Mode; 3] = [Mode::Stick, Mode::Slide(1.0), Mode::Slide(-1.0)];

/// `sum_j w[i][j] f[j]` over `j` in order, the first term not added to a zero.
#[inline(always)]
fn row_dot<const Q: usize>(w: &[[f64; Q]; Q], i: usize, f: &[f64; Q]) -> f64 {
    let mut acc = w[i][0] * f[0];
    for j in 1..Q {
        acc += w[i][j] * f[j];
    }
    acc
}

/// Solve `a x = b` for the `n` bearings of `idx` (a symmetric positive definite block of `w`):
/// by Cramer's rule for one and two, by Gaussian elimination (no pivoting: the block is
/// positive definite) for more.
fn solve_block<const Q: usize>(w: &[[f64; Q]; Q], idx: &[usize; Q], n: usize, b: &[f64; Q]) -> [f64; Q] {
    let mut x = [0.0; Q];
    match n {
        0 => {}
        1 => x[0] = b[0] / w[idx[0]][idx[0]],
        2 => {
            let (a, o, d) = (w[idx[0]][idx[0]], w[idx[0]][idx[1]], w[idx[1]][idx[1]]);
            let det = a * d - o * o;
            x[0] = (d * b[0] - o * b[1]) / det;
            x[1] = (a * b[1] - o * b[0]) / det;
        }
        _ => {
            let mut a = [[0.0; Q]; Q];
            let mut r = *b;
            for i in 0..n {
                for j in 0..n {
                    a[i][j] = w[idx[i]][idx[j]];
                }
            }
            for k in 0..n {
                let pivot = a[k];
                for i in k + 1..n {
                    let l = a[i][k] / pivot[k];
                    for (x, p) in a[i][k..n].iter_mut().zip(&pivot[k..n]) {
                        *x -= l * p;
                    }
                    r[i] -= l * r[k];
                }
            }
            for i in (0..n).rev() {
                let mut s = r[i];
                for j in i + 1..n {
                    s -= a[i][j] * x[j];
                }
                x[i] = s / a[i][i];
            }
        }
    }
    x
}

/// The bearings' rates at the end of a step that starts at the rates `u0` and whose rates
/// without dry friction would be `u_free`: the friction impulse resolved as the
/// [module docs](self) say.
fn resolve<const Q: usize>(
    dry: &DryFriction<Q>,
    w: &[[f64; Q]; Q],
    h: f64,
    u0: &[f64; Q],
    u_free: &[f64; Q],
) -> [f64; Q] {
    let hold: [f64; Q] = core::array::from_fn(|i| if u0[i] == 0.0 { dry.at_rest[i] } else { dry.kinetic[i] });
    let free: [bool; Q] = core::array::from_fn(|i| hold[i] == 0.0 && dry.kinetic[i] == 0.0);
    // The force per unit step that stops a bearing: `r = -u_free / h`.
    let r: [f64; Q] = core::array::from_fn(|i| -u_free[i] / h);
    let tol = |bound: f64| bound * (1.0 + 1e-12);
    let combinations = free.iter().map(|&f| if f { 1 } else { 3 }).product::<usize>();
    for c in 0..combinations {
        // Decode `c` with the last bearing the fastest digit.
        let mut rest = c;
        let mut modes = [Mode::Free; Q];
        for i in (0..Q).rev() {
            if !free[i] {
                modes[i] = MODES[rest % 3];
                rest /= 3;
            }
        }
        // The sliding bearings' forces are known; the sticking ones' solve their block.
        let mut f: [f64; Q] = core::array::from_fn(|i| match modes[i] {
            Mode::Slide(sign) => -sign * dry.kinetic[i],
            _ => 0.0,
        });
        let mut idx = [0usize; Q];
        let mut n = 0;
        for (i, m) in modes.iter().enumerate() {
            if *m == Mode::Stick {
                idx[n] = i;
                n += 1;
            }
        }
        let mut rhs = [0.0; Q];
        for k in 0..n {
            let i = idx[k];
            let mut b = r[i];
            for j in 0..Q {
                if modes[j] != Mode::Stick {
                    b -= w[i][j] * f[j];
                }
            }
            rhs[k] = b;
        }
        let x = solve_block(w, &idx, n, &rhs);
        for k in 0..n {
            f[idx[k]] = x[k];
        }
        let u: [f64; Q] =
            core::array::from_fn(|i| if modes[i] == Mode::Stick { 0.0 } else { u_free[i] + h * row_dot(w, i, &f) });
        let ok = (0..Q).all(|i| match modes[i] {
            Mode::Free => true,
            Mode::Stick => f[i].abs() <= tol(hold[i]),
            Mode::Slide(sign) => u[i] * sign > 0.0,
        });
        if ok {
            return u;
        }
    }
    // No combination is consistent only through rounding at a boundary: slide every bearing
    // against its free rate.
    let f: [f64; Q] = core::array::from_fn(|i| -dry.kinetic[i] * u_free[i].signum());
    core::array::from_fn(|i| u_free[i] + h * row_dot(w, i, &f))
}

/// Advance `(q, v)` by one step of `h` seconds of `integrator` with `volts` and `force` held,
/// without dry friction (the schemes of [`Integrator`]: semi-implicit Euler moves the positions
/// with the new velocities, explicit Euler with the old, RK4 is the classical fourth-order
/// scheme).
#[inline(always)]
pub fn step_smooth<M: Mechanism<Q>, const Q: usize>(
    m: &M,
    integrator: Integrator,
    h: f64,
    q: [f64; Q],
    v: [f64; Q],
    volts: f64,
    force: f64,
) -> ([f64; Q], [f64; Q]) {
    match integrator {
        Integrator::SemiImplicitEuler => {
            let a = m.accelerations(&q, &v, volts, force);
            let v1 = axpy(&v, h, &a);
            (axpy(&q, h, &v1), v1)
        }
        Integrator::ExplicitEuler => {
            let a = m.accelerations(&q, &v, volts, force);
            (axpy(&q, h, &v), axpy(&v, h, &a))
        }
        Integrator::Rk4 => {
            let k1v = m.accelerations(&q, &v, volts, force);
            let k1q = v;
            let (q2, v2) = (axpy(&q, 0.5 * h, &k1q), axpy(&v, 0.5 * h, &k1v));
            let (k2q, k2v) = (v2, m.accelerations(&q2, &v2, volts, force));
            let (q3, v3) = (axpy(&q, 0.5 * h, &k2q), axpy(&v, 0.5 * h, &k2v));
            let (k3q, k3v) = (v3, m.accelerations(&q3, &v3, volts, force));
            let (q4, v4) = (axpy(&q, h, &k3q), axpy(&v, h, &k3v));
            let (k4q, k4v) = (v4, m.accelerations(&q4, &v4, volts, force));
            let w = h / 6.0;
            let q1 = core::array::from_fn(|i| q[i] + w * (k1q[i] + 2.0 * k2q[i] + 2.0 * k3q[i] + k4q[i]));
            let v1 = core::array::from_fn(|i| v[i] + w * (k1v[i] + 2.0 * k2v[i] + 2.0 * k3v[i] + k4v[i]));
            (q1, v1)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Params, State, step_with};

    #[test]
    fn the_single_pendulum_through_the_mechanism_is_step_with_bit_for_bit() {
        let c = Params::default().coefficients();
        let mut rng = 0x9E37_79B9_7F4A_7C15u64;
        let mut u = || {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            (rng >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for integrator in Integrator::ALL {
            for _ in 0..2000 {
                let s = State::new(0.3 * u(), 3.2 * u(), 2.0 * u(), 10.0 * u());
                let (volts, force) = (10.0 * u(), u());
                let want = step_with(&c, integrator, 0.02, s, volts, force);
                let (q, v) = step_mechanism(&c, integrator, 0.02, [s.x, s.alpha], [s.x_dot, s.alpha_dot], volts, force);
                let got = State::new(q[0], q[1], v[0], v[1]);
                assert_eq!(got.to_array().map(f64::to_bits), want.to_array().map(f64::to_bits), "{integrator}: {s:?}");
            }
        }
    }
}
