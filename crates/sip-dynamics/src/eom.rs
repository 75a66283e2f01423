//! The paper's equations of motion (Eq. EOM), their linearisation at the upright equilibrium and
//! the energy of the frictionless plant.

use crate::math::sin_cos;
use crate::params::{Coeffs, Params};
use nalgebra::{Matrix4, Vector4};

/// The plant state `[x, alpha, x_dot, alpha_dot]`.
///
/// | field | meaning | unit |
/// |---|---|---|
/// | `x` | cart position, right positive, 0 at the track centre | m |
/// | `alpha` | pendulum angle from upright, counter-clockwise positive | rad |
/// | `x_dot` | cart velocity | m/s |
/// | `alpha_dot` | pendulum angular velocity | rad/s |
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[repr(C)]
pub struct State {
    /// Cart position, m (right positive).
    pub x: f64,
    /// Pendulum angle from upright, rad (counter-clockwise positive).
    pub alpha: f64,
    /// Cart velocity, m/s.
    pub x_dot: f64,
    /// Pendulum angular velocity, rad/s.
    pub alpha_dot: f64,
}

impl State {
    /// A state from its components.
    pub const fn new(x: f64, alpha: f64, x_dot: f64, alpha_dot: f64) -> Self {
        Self { x, alpha, x_dot, alpha_dot }
    }

    /// `[x, alpha, x_dot, alpha_dot]`.
    pub const fn to_array(self) -> [f64; 4] {
        [self.x, self.alpha, self.x_dot, self.alpha_dot]
    }

    /// Inverse of [`State::to_array`].
    pub const fn from_array(a: [f64; 4]) -> Self {
        Self::new(a[0], a[1], a[2], a[3])
    }

    /// True when every component is finite.
    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.alpha.is_finite() && self.x_dot.is_finite() && self.alpha_dot.is_finite()
    }
}

impl From<[f64; 4]> for State {
    fn from(a: [f64; 4]) -> Self {
        Self::from_array(a)
    }
}

impl From<State> for [f64; 4] {
    fn from(s: State) -> Self {
        s.to_array()
    }
}

/// Accelerations `(x_ddot, alpha_ddot)` of the paper's Eq. (EOM) from the precomputed
/// coefficients, with motor voltage `volts` (V) and an external horizontal force on the cart
/// `force` (N, zero except during a cart tap).
///
/// Both numerators share the one division by `D(alpha)` (computed as a reciprocal).
/// `x` does not enter the dynamics.
#[inline(always)]
pub fn accel_with(c: &Coeffs, x_dot: f64, alpha: f64, alpha_dot: f64, volts: f64, force: f64) -> (f64, f64) {
    let (s, co) = sin_cos(alpha);
    accel_trig(c, x_dot, s, co, alpha_dot, volts, force)
}

/// [`accel_with`] from the angle's sine `s` and cosine `co` (as [`sin_cos`] gives them).
#[inline(always)]
pub fn accel_trig(c: &Coeffs, x_dot: f64, s: f64, co: f64, alpha_dot: f64, volts: f64, force: f64) -> (f64, f64) {
    let inv_d = 1.0 / (c.d0 + c.d_sin2 * (s * s));
    let ad2 = alpha_dot * alpha_dot;
    let cs = co * s;
    let xdd =
        (c.x_bp * co * alpha_dot + c.x_a2 * s * ad2 + c.x_xd * x_dot + c.x_g * cs + c.x_v * volts + c.x_f * force)
            * inv_d;
    let add = (c.a_ad * alpha_dot
        + c.a_a2 * cs * ad2
        + c.a_xd * co * x_dot
        + c.a_g * s
        + c.a_v * co * volts
        + c.a_f * co * force)
        * inv_d;
    (xdd, add)
}

/// Accelerations `(x_ddot [m/s^2], alpha_ddot [rad/s^2])` of the paper's Eq. (EOM) at `state`
/// with motor voltage `volts` (V, not clipped here). Convenience form that derives the
/// coefficients from `params` on each call; hot loops use [`accel_with`].
pub fn accelerations(params: &Params, state: &State, volts: f64) -> (f64, f64) {
    accel_with(&params.coefficients(), state.x_dot, state.alpha, state.alpha_dot, volts, 0.0)
}

/// Time derivative of the state, `[x_dot, alpha_dot, x_ddot, alpha_ddot]`.
pub fn derivative(params: &Params, state: &State, volts: f64) -> [f64; 4] {
    let (xdd, add) = accelerations(params, state, volts);
    [state.x_dot, state.alpha_dot, xdd, add]
}

/// Analytic linearisation `s_dot = A s + B V` of Eq. (EOM) at the upright equilibrium
/// (`s = 0`, `V = 0`), state order `[x, alpha, x_dot, alpha_dot]`, input in volts.
///
/// At `alpha = 0`: `sin(alpha) ~ alpha`, `cos(alpha) ~ 1`, `D(alpha) ~ D(0)` (the `sin^2` term is
/// second order) and the `alpha_dot^2` terms vanish, which leaves
/// ```text
/// A = [[0, 0,        1,          0        ],
///      [0, 0,        0,          1        ],
///      [0, x_g/D0,   x_xd/D0,    x_bp/D0  ],
///      [0, a_g/D0,   a_xd/D0,    a_ad/D0  ]],   B = [0, 0, x_v/D0, a_v/D0]^T
/// ```
/// with the coefficients of [`Coeffs`]. For the default parameters the open-loop eigenvalues are
/// about `0, +4.78, -4.52, -11.96` 1/s.
pub fn linearize(params: &Params) -> (Matrix4<f64>, Vector4<f64>) {
    let c = params.coefficients();
    let d = c.d0;
    #[rustfmt::skip]
    let a = Matrix4::new(
        0.0, 0.0,        1.0,         0.0,
        0.0, 0.0,        0.0,         1.0,
        0.0, c.x_g / d,  c.x_xd / d,  c.x_bp / d,
        0.0, c.a_g / d,  c.a_xd / d,  c.a_ad / d,
    );
    let b = Vector4::new(0.0, 0.0, c.x_v / d, c.a_v / d);
    (a, b)
}

/// Mechanical energy (J) of the plant, the conserved quantity of the frictionless plant
/// ([`Params::frictionless`]) with no voltage applied.
///
/// From the Lagrangian behind Eq. (EOM) (uniform rod, inertia `4/3 M_p l_p^2` about the pivot,
/// centre of mass at `(x - l_p sin(alpha), l_p cos(alpha))`, rotor inertia reflected into the
/// translating mass `M_t = M + M_p + J_m K_g^2 / r^2`):
/// ```text
/// E = 1/2 M_t x_dot^2 - M_p l_p cos(alpha) x_dot alpha_dot + 2/3 M_p l_p^2 alpha_dot^2
///     + M_p g l_p cos(alpha)
/// ```
/// (potential energy zero at the pivot height; upright is the maximum).
pub fn energy(params: &Params, state: &State) -> f64 {
    let c = libm::cos(state.alpha);
    let mt = params.translating_mass();
    let (mp, lp) = (params.mp, params.lp);
    0.5 * mt * state.x_dot * state.x_dot - mp * lp * c * state.x_dot * state.alpha_dot
        + 2.0 / 3.0 * mp * lp * lp * state.alpha_dot * state.alpha_dot
        + mp * params.g * lp * c
}
