//! The double inverted pendulum on the IP02: a second link on the first, free at a joint at the
//! first link's end, the cart, motor and gearbox of the paper's plant (`docs/double.md` derives
//! the equations step by step).
//!
//! ## The model
//! Generalised coordinates `q = (x, a1, a2)`: the cart position and each link's angle from
//! upright, absolute (from the vertical, not from the link below), counter-clockwise positive as
//! the single pendulum's `alpha`. The lower link is the single pendulum of the paper (a uniform
//! rod of mass `M_p` with its centre of mass `l_p` from the pivot, inertia `4/3 M_p l_p^2` about
//! it, pivot damping `B_p`); it carries at `L_1` from the pivot the joint block (bearing and the
//! third encoder, a point mass `M_j`) and the upper link, a uniform rod of mass `M_2` with its
//! centre of mass `l_2` from the joint (inertia `4/3 M_2 l_2^2` about the joint) and viscous
//! damping `B_2` on the joint's relative rate. The cart, motor and gearbox are the paper's: the
//! motor force `K_g K_t V / (R_m r)`, the back-EMF and viscous damping
//! `(B_eq + K_g^2 K_t K_m / (R_m r^2)) x_dot`, the rotor's inertia reflected into the
//! translating mass.
//!
//! With `c_i = cos(a_i)`, `s_i = sin(a_i)`, `c_12 = cos(a1 - a2)`, `s_12 = sin(a1 - a2)`, the
//! Lagrange equations are `M(q) q_ddot = f(q, q_dot, V, F)`:
//! ```text
//! M = [[ m_t,        -h_1 c_1,       -h_2 c_2     ],
//!      [ -h_1 c_1,    I_1,            k_12 c_12   ],
//!      [ -h_2 c_2,    k_12 c_12,      I_2         ]]
//! f = [ F_v V - B_x x_dot - h_1 s_1 a1_dot^2 - h_2 s_2 a2_dot^2 + F,
//!       h_1 g s_1 - k_12 s_12 a2_dot^2 - B_p a1_dot - B_2 (a1_dot - a2_dot),
//!       h_2 g s_2 + k_12 s_12 a1_dot^2 - B_2 (a2_dot - a1_dot) ]
//! ```
//! with `m_t = M + J_m K_g^2 / r^2 + M_p + M_j + M_2`, `h_1 = M_p l_p + (M_j + M_2) L_1`,
//! `h_2 = M_2 l_2`, `I_1 = 4/3 M_p l_p^2 + (M_j + M_2) L_1^2`, `I_2 = 4/3 M_2 l_2^2`,
//! `k_12 = M_2 L_1 l_2`, `F_v = K_g K_t / (R_m r)` and `B_x = B_eq + K_g^2 K_t K_m / (R_m r^2)`.
//! Without the upper link and the joint block (`M_2, M_j -> 0`) the first two rows are the
//! paper's Eq. (EOM) (tested against [`crate::accelerations`]).
//!
//! Dry friction acts on the three bearings as on the single pendulum's two, by the same scheme
//! ([`crate::mechanism`]'s notes): the cart's Coulomb force `fc` and stiction `fs` on its
//! velocity, the pivot's Coulomb torque `tc` on `a1_dot`, and the joint's `tc2`
//! ([`UpperLink::tc2`]) on the relative rate `a2_dot - a1_dot`, a force `tau` on which enters
//! the equations as `-tau` on the lower link's row and `+tau` on the upper link's.

use crate::Error;
use crate::math::sin_cos;
use crate::mechanism::Integrator;
use crate::mechanism::{DryFriction, Mechanism, step_mechanism};
use crate::params::Params;
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

/// The physical parameters of the double pendulum on the IP02 (SI units throughout): the
/// single pendulum's table for the cart and the lower link, and what the double pendulum adds
/// ([`UpperLink`]).
///
/// `Default` is the IP02 of the paper's table with its long pendulum as the lower link, and
/// [`UpperLink::default`]'s **assumptions** (no public source gives Quanser's double-pendulum
/// module's figures).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct DipParams {
    /// The IP02 and the lower link, as the single pendulum's table: the cart, motor and gearbox
    /// (`m`, `jm`, `kg`, `kt`, `km`, `rm`, `r`, `beq`, `g`) and the lower link (`mp` its mass,
    /// `lp` pivot to its own centre of mass, `bp` the pivot's damping), with the cart's dry
    /// friction (`fc`, `fs`) and the pivot's (`tc`).
    pub ip02: Params,
    /// The joint and the upper link.
    pub upper: UpperLink,
}

/// What the double pendulum adds to the single pendulum's table: the joint at the lower link's
/// end and the upper link on it (a plant file's `[upper]`, a training config's `[upper]`).
///
/// `Default`: two **assumptions** (no public source gives Quanser's double-pendulum module's
/// figures): the joint block at the long rod's end, 0.6413 m from the pivot, of 0.12 kg, and
/// Quanser's medium pendulum (0.127 kg, 0.1778 m to its centre of gravity; its `config_sp`
/// figures, as [`Params::ip02_family`]) as the upper link, with the lower link's pivot damping
/// at the joint.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct UpperLink {
    /// `L_1`: pivot to the joint, m. Default 0.6413 (the long rod's end; assumption).
    pub joint_at: f64,
    /// `M_j`: the joint block at `L_1` (bearing, the third encoder), a point mass, kg.
    /// Default 0.12 (assumption). Must be >= 0.
    pub joint_mass: f64,
    /// `M_2`: the upper link's mass, kg. Default 0.127 (Quanser's medium pendulum).
    pub m2: f64,
    /// `l_2`: joint to the upper link's centre of mass, m. Default 0.1778 (the medium pendulum).
    pub l2: f64,
    /// `B_2`: viscous damping at the joint, on the relative rate `a2_dot - a1_dot`,
    /// N m s/rad. Default 0.0024 (the pivot's; assumption). Must be >= 0.
    pub b2: f64,
    /// `tau_c2`: Coulomb friction torque at the joint, on the relative rate
    /// `a2_dot - a1_dot`, N m, opposing it. Default 0 (as the paper's plant has no dry friction).
    /// Must be >= 0.
    pub tc2: f64,
}

impl Default for UpperLink {
    fn default() -> Self {
        Self { joint_at: 0.6413, joint_mass: 0.12, m2: 0.127, l2: 0.1778, b2: 0.0024, tc2: 0.0 }
    }
}

impl UpperLink {
    /// The names of the fields, in declaration order (what `--param NAME=VALUE` and `sip_py`'s
    /// `params=` take beside the single pendulum's [`crate::PARAM_NAMES`]).
    pub const NAMES: [&'static str; 6] = ["joint_at", "joint_mass", "m2", "l2", "b2", "tc2"];

    /// Set a field by its name ([`UpperLink::NAMES`]); [`Error::UnknownParameter`] for another
    /// name. The value is not validated here (call [`UpperLink::validate`]).
    pub fn set(&mut self, name: &str, value: f64) -> Result<(), Error> {
        let field = match name {
            "joint_at" => &mut self.joint_at,
            "joint_mass" => &mut self.joint_mass,
            "m2" => &mut self.m2,
            "l2" => &mut self.l2,
            "b2" => &mut self.b2,
            "tc2" => &mut self.tc2,
            _ => return Err(Error::UnknownParameter),
        };
        *field = value;
        Ok(())
    }

    /// Check every field (finite; `joint_at`, `m2`, `l2` positive; `joint_mass`, `b2`, `tc2`
    /// non-negative); the error names the first bad one.
    pub fn validate(&self) -> Result<(), Error> {
        let positive = |v: f64| v.is_finite() && v > 0.0;
        let non_negative = |v: f64| v.is_finite() && v >= 0.0;
        for (field, ok) in [
            ("joint_at", positive(self.joint_at)),
            ("joint_mass", non_negative(self.joint_mass)),
            ("m2", positive(self.m2)),
            ("l2", positive(self.l2)),
            ("b2", non_negative(self.b2)),
            ("tc2", non_negative(self.tc2)),
        ] {
            if !ok {
                return Err(Error::InvalidParameter { field });
            }
        }
        Ok(())
    }
}

impl DipParams {
    /// The frictionless plant of the energy test: no damping anywhere and no back-EMF.
    pub fn frictionless() -> Self {
        Self { ip02: Params::frictionless(), upper: UpperLink { b2: 0.0, ..UpperLink::default() } }
    }

    /// Set a parameter by its name: the single pendulum's ([`crate::PARAM_NAMES`], the IP02
    /// and the lower link) or the joint's and upper link's ([`UpperLink::NAMES`]);
    /// [`Error::UnknownParameter`] for another name. Not validated here.
    pub fn set(&mut self, name: &str, value: f64) -> Result<(), Error> {
        if UpperLink::NAMES.contains(&name) { self.upper.set(name, value) } else { self.ip02.set(name, value) }
    }

    /// Check every parameter; the error names the first bad one.
    pub fn validate(&self) -> Result<(), Error> {
        self.ip02.validate()?;
        self.upper.validate()
    }

    /// The coefficients of the equations of motion (see the [module docs](self)).
    pub fn coefficients(&self) -> DipCoeffs {
        let (p, u) = (&self.ip02, &self.upper);
        let carried = u.joint_mass + u.m2;
        DipCoeffs {
            mt: p.translating_mass() + carried,
            h1: p.mp * p.lp + carried * u.joint_at,
            h2: u.m2 * u.l2,
            i1: 4.0 / 3.0 * p.mp * p.lp * p.lp + carried * u.joint_at * u.joint_at,
            i2: 4.0 / 3.0 * u.m2 * u.l2 * u.l2,
            k12: u.m2 * u.joint_at * u.l2,
            fv: p.force_per_volt(),
            bx: p.beq + p.kg * p.kg * p.kt * p.km / (p.rm * p.r * p.r),
            b1: p.bp,
            b2: u.b2,
            g: p.g,
            fc: p.fc,
            fs: p.cart_friction_at_rest(),
            tc: p.tc,
            tc2: u.tc2,
        }
    }
}

/// The coefficients of the double pendulum's equations of motion ([`DipParams::coefficients`];
/// the names of the [module docs](self)).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct DipCoeffs {
    /// `m_t`, the translating mass, kg.
    pub mt: f64,
    /// `h_1`, the first moment about the pivot of the lower link and what it carries, kg m.
    pub h1: f64,
    /// `h_2`, the upper link's first moment about the joint, kg m.
    pub h2: f64,
    /// `I_1`, the lower link's inertia about the pivot with the joint's masses, kg m^2.
    pub i1: f64,
    /// `I_2`, the upper link's inertia about the joint, kg m^2.
    pub i2: f64,
    /// `k_12 = M_2 L_1 l_2`, the links' coupling, kg m^2.
    pub k12: f64,
    /// `F_v`, the motor's force per volt, N/V.
    pub fv: f64,
    /// `B_x`, the cart's damping with the back-EMF, N s/m.
    pub bx: f64,
    /// `B_p`, the pivot's damping, N m s/rad.
    pub b1: f64,
    /// `B_2`, the joint's damping, N m s/rad.
    pub b2: f64,
    /// `g`, m/s^2.
    pub g: f64,
    /// The cart's Coulomb friction force, N (`Params::fc`).
    pub fc: f64,
    /// The cart's friction at rest, N: `max(Params::fs, Params::fc)`.
    pub fs: f64,
    /// The pivot's Coulomb friction torque, N m (`Params::tc`).
    pub tc: f64,
    /// The joint's Coulomb friction torque, N m ([`UpperLink::tc2`]).
    pub tc2: f64,
}

/// The adjugate of the symmetric 3x3 `M = [[a, b, c], [b, d, e], [c, e, f]]` (its upper
/// triangle, row by row) and `1 / det M`.
#[inline(always)]
fn adjugate_sym3(m: [f64; 6]) -> ([f64; 6], f64) {
    let [a, b, c, d, e, f] = m;
    let (c00, c01, c02) = (d * f - e * e, c * e - b * f, b * e - c * d);
    let (c11, c12, c22) = (a * f - c * c, b * c - a * e, a * d - b * b);
    ([c00, c01, c02, c11, c12, c22], 1.0 / (a * c00 + b * c01 + c * c02))
}

/// `M^-1 f` for the symmetric 3x3 `M = [[a, b, c], [b, d, e], [c, e, f]]`, by its adjugate.
#[inline(always)]
fn solve_sym3(m: [f64; 6], r: [f64; 3]) -> [f64; 3] {
    let ([c00, c01, c02, c11, c12, c22], inv_det) = adjugate_sym3(m);
    [
        (c00 * r[0] + c01 * r[1] + c02 * r[2]) * inv_det,
        (c01 * r[0] + c11 * r[1] + c12 * r[2]) * inv_det,
        (c02 * r[0] + c12 * r[1] + c22 * r[2]) * inv_det,
    ]
}

impl DipCoeffs {
    /// The mass matrix `M(q)` (its upper triangle, row by row) from `cos a1`, `cos a2` and
    /// `cos(a1 - a2)`.
    #[inline(always)]
    fn mass_matrix(&self, c1: f64, c2: f64, c12: f64) -> [f64; 6] {
        [self.mt, -self.h1 * c1, -self.h2 * c2, self.i1, self.k12 * c12, self.i2]
    }
}

impl Mechanism<3> for DipCoeffs {
    #[inline(always)]
    fn accelerations(&self, q: &[f64; 3], v: &[f64; 3], volts: f64, force: f64) -> [f64; 3] {
        let (s1, c1) = sin_cos(q[1]);
        let (s2, c2) = sin_cos(q[2]);
        let (s12, c12) = (s1 * c2 - c1 * s2, c1 * c2 + s1 * s2);
        let (w1, w2) = (v[1] * v[1], v[2] * v[2]);
        let rel = v[1] - v[2];
        let m = self.mass_matrix(c1, c2, c12);
        let f = [
            self.fv * volts - self.bx * v[0] - self.h1 * s1 * w1 - self.h2 * s2 * w2 + force,
            self.h1 * self.g * s1 - self.k12 * s12 * w2 - self.b1 * v[1] - self.b2 * rel,
            self.h2 * self.g * s2 + self.k12 * s12 * w1 + self.b2 * rel,
        ];
        solve_sym3(m, f)
    }

    /// The cart's Coulomb force `fc` and stiction `fs`, the pivot's torque `tc` and the
    /// joint's `tc2`.
    #[inline(always)]
    fn dry_friction(&self) -> Option<DryFriction<3>> {
        if self.fc == 0.0 && self.fs == 0.0 && self.tc == 0.0 && self.tc2 == 0.0 {
            return None;
        }
        Some(DryFriction { kinetic: [self.fc, self.tc, self.tc2], at_rest: [self.fs, self.tc, self.tc2] })
    }

    /// `W = T^-1 M^-1 T^-T` for the bearings' rates `u = T^-1 v = (x_dot, a1_dot, a2_dot -
    /// a1_dot)`.
    fn bearing_inverse_mass(&self, q: &[f64; 3]) -> [[f64; 3]; 3] {
        let (s1, c1) = sin_cos(q[1]);
        let (s2, c2) = sin_cos(q[2]);
        let ([b00, b01, b02, b11, b12, b22], inv_det) = adjugate_sym3(self.mass_matrix(c1, c2, c1 * c2 + s1 * s2));
        let (b00, b01, b02, b11, b12, b22) =
            (b00 * inv_det, b01 * inv_det, b02 * inv_det, b11 * inv_det, b12 * inv_det, b22 * inv_det);
        let (w02, w12) = (b02 - b01, b12 - b11);
        [[b00, b01, w02], [b01, b11, w12], [w02, w12, (b22 - b12) - w12]]
    }

    #[inline(always)]
    fn bearings_of(&self, a: [f64; 3]) -> [f64; 3] {
        [a[0], a[1], a[2] - a[1]]
    }

    #[inline(always)]
    fn coordinates_of(&self, u: [f64; 3]) -> [f64; 3] {
        [u[0], u[1], u[1] + u[2]]
    }
}

/// The double pendulum's state.
///
/// | field | meaning | unit |
/// |---|---|---|
/// | `x` | cart position, right positive, 0 at the track centre | m |
/// | `alpha1` | lower link's angle from upright, counter-clockwise positive | rad |
/// | `alpha2` | upper link's angle from upright (absolute), counter-clockwise positive | rad |
/// | `x_dot`, `alpha1_dot`, `alpha2_dot` | their rates | m/s, rad/s |
///
/// The third encoder, on the joint, reads the relative angle `alpha2 - alpha1`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct DipState {
    /// Cart position, m.
    pub x: f64,
    /// Lower link's angle from upright, rad.
    pub alpha1: f64,
    /// Upper link's angle from upright, rad.
    pub alpha2: f64,
    /// Cart velocity, m/s.
    pub x_dot: f64,
    /// Lower link's rate, rad/s.
    pub alpha1_dot: f64,
    /// Upper link's rate, rad/s.
    pub alpha2_dot: f64,
}

impl DipState {
    /// `[x, alpha1, alpha2, x_dot, alpha1_dot, alpha2_dot]`.
    pub const fn to_array(self) -> [f64; 6] {
        [self.x, self.alpha1, self.alpha2, self.x_dot, self.alpha1_dot, self.alpha2_dot]
    }

    /// Inverse of [`DipState::to_array`].
    pub const fn from_array(a: [f64; 6]) -> Self {
        Self { x: a[0], alpha1: a[1], alpha2: a[2], x_dot: a[3], alpha1_dot: a[4], alpha2_dot: a[5] }
    }

    /// The positions `(x, alpha1, alpha2)` and the rates.
    pub const fn split(self) -> ([f64; 3], [f64; 3]) {
        ([self.x, self.alpha1, self.alpha2], [self.x_dot, self.alpha1_dot, self.alpha2_dot])
    }

    /// Inverse of [`DipState::split`].
    pub const fn join(q: [f64; 3], v: [f64; 3]) -> Self {
        Self { x: q[0], alpha1: q[1], alpha2: q[2], x_dot: v[0], alpha1_dot: v[1], alpha2_dot: v[2] }
    }

    /// True when every component is finite.
    pub fn is_finite(&self) -> bool {
        self.to_array().iter().all(|v| v.is_finite())
    }
}

/// The time derivative of the state, `[x_dot, alpha1_dot, alpha2_dot, x_ddot, alpha1_ddot,
/// alpha2_ddot]`, at voltage `volts` (V) and cart force `force` (N).
pub fn dip_derivative(c: &DipCoeffs, s: &DipState, volts: f64, force: f64) -> [f64; 6] {
    let (q, v) = s.split();
    let a = c.accelerations(&q, &v, volts, force);
    [v[0], v[1], v[2], a[0], a[1], a[2]]
}

/// Advance `s` by one step of `h` seconds (the schemes of [`Integrator`], the same code as the
/// single pendulum's: [`step_mechanism`]).
pub fn dip_step(c: &DipCoeffs, integrator: Integrator, h: f64, s: DipState, volts: f64, force: f64) -> DipState {
    let (q, v) = s.split();
    let (q, v) = step_mechanism(c, integrator, h, q, v, volts, force);
    DipState::join(q, v)
}

/// Mechanical energy (J): `1/2 q_dot^T M(q) q_dot + g (h_1 cos a1 + h_2 cos a2)` (potential
/// zero at the pivot's height), conserved by the frictionless plant
/// ([`DipParams::frictionless`]) without voltage or force.
pub fn dip_energy(c: &DipCoeffs, s: &DipState) -> f64 {
    let (s1, c1) = sin_cos(s.alpha1);
    let (s2, c2) = sin_cos(s.alpha2);
    let c12 = c1 * c2 + s1 * s2;
    let (xd, w1, w2) = (s.x_dot, s.alpha1_dot, s.alpha2_dot);
    0.5 * (c.mt * xd * xd + c.i1 * w1 * w1 + c.i2 * w2 * w2) - c.h1 * c1 * xd * w1 - c.h2 * c2 * xd * w2
        + c.k12 * c12 * w1 * w2
        + c.g * (c.h1 * c1 + c.h2 * c2)
}

/// The rate at which the voltage, the cart force and the damping change [`dip_energy`], W:
/// `F_v V x_dot + F x_dot - B_x x_dot^2 - B_p a1_dot^2 - B_2 (a1_dot - a2_dot)^2` (the power
/// balance the equations of motion must keep).
pub fn dip_power(c: &DipCoeffs, s: &DipState, volts: f64, force: f64) -> f64 {
    let rel = s.alpha1_dot - s.alpha2_dot;
    (c.fv * volts + force) * s.x_dot - c.bx * s.x_dot * s.x_dot - c.b1 * s.alpha1_dot * s.alpha1_dot - c.b2 * rel * rel
}

/// Analytic linearisation `s_dot = A s + B V` at upright (`s = 0`, `V = 0`), state order
/// `[x, alpha1, alpha2, x_dot, alpha1_dot, alpha2_dot]`, input in volts: with `M_0 = M(0)`,
/// `A = [[0, I], [M_0^-1 K, M_0^-1 D]]` and `B = [0; M_0^-1 (F_v, 0, 0)]`, where
/// `K = diag(0, h_1 g, h_2 g)` (gravity) and `D` the damping
/// `[[-B_x, 0, 0], [0, -B_p - B_2, B_2], [0, B_2, -B_2]]`.
pub fn dip_linearize(c: &DipCoeffs) -> (SMatrix<f64, 6, 6>, SVector<f64, 6>) {
    #[rustfmt::skip]
    let m0 = Matrix3::new(
        c.mt,   -c.h1,  -c.h2,
        -c.h1,  c.i1,   c.k12,
        -c.h2,  c.k12,  c.i2,
    );
    let k = Matrix3::from_diagonal(&Vector3::new(0.0, c.h1 * c.g, c.h2 * c.g));
    #[rustfmt::skip]
    let d = Matrix3::new(
        -c.bx, 0.0,           0.0,
        0.0,   -c.b1 - c.b2,  c.b2,
        0.0,   c.b2,          -c.b2,
    );
    // M_0 is positive definite for any valid plant (a kinetic energy's matrix).
    let inv = m0.try_inverse().unwrap_or_else(Matrix3::zeros);
    let mut a = SMatrix::<f64, 6, 6>::zeros();
    a.fixed_view_mut::<3, 3>(0, 3).copy_from(&Matrix3::identity());
    a.fixed_view_mut::<3, 3>(3, 0).copy_from(&(inv * k));
    a.fixed_view_mut::<3, 3>(3, 3).copy_from(&(inv * d));
    let mut b = SVector::<f64, 6>::zeros();
    b.fixed_rows_mut::<3>(3).copy_from(&(inv * Vector3::new(c.fv, 0.0, 0.0)));
    (a, b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{State, accelerations};
    use core::f64::consts::PI;

    /// A deterministic uniform draw in [-1, 1).
    fn uniform(seed: &mut u64) -> f64 {
        *seed ^= *seed << 13;
        *seed ^= *seed >> 7;
        *seed ^= *seed << 17;
        (*seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }

    fn random_state(seed: &mut u64) -> DipState {
        let mut u = || uniform(seed);
        DipState::from_array([0.4 * u(), 3.2 * u(), 3.2 * u(), 2.0 * u(), 10.0 * u(), 15.0 * u()])
    }

    #[test]
    fn without_the_upper_link_the_lower_is_the_papers_pendulum() {
        // An upper link of a picogram on an undamped joint, and no joint block: the cart's and
        // the lower link's accelerations are the paper's Eq. (EOM) to the coupling's order
        // (1e-12). (The joint's damping would act on the lower link whatever the upper's mass.)
        let p = DipParams {
            upper: UpperLink { joint_mass: 0.0, m2: 1e-12, b2: 0.0, ..UpperLink::default() },
            ..DipParams::default()
        };
        let c = p.coefficients();
        let mut seed = 7;
        for _ in 0..10_000 {
            let s = random_state(&mut seed);
            let volts = 10.0 * uniform(&mut seed);
            let [xdd, a1dd, _] =
                c.accelerations(&[s.x, s.alpha1, s.alpha2], &[s.x_dot, s.alpha1_dot, s.alpha2_dot], volts, 0.0);
            let (want_x, want_a) = accelerations(&p.ip02, &State::new(s.x, s.alpha1, s.x_dot, s.alpha1_dot), volts);
            assert!((xdd - want_x).abs() <= 1e-9 * (1.0 + want_x.abs()), "{s:?}: {xdd} against {want_x}");
            assert!((a1dd - want_a).abs() <= 1e-9 * (1.0 + want_a.abs()), "{s:?}: {a1dd} against {want_a}");
        }
    }

    /// The plant with dry friction on all three bearings (N, N, N m, N m).
    fn dry(fc: f64, fs: f64, tc: f64, tc2: f64) -> DipParams {
        let p = DipParams::default();
        DipParams { ip02: Params { fc, fs, tc, ..p.ip02 }, upper: UpperLink { tc2, ..p.upper } }
    }

    #[test]
    fn every_step_keeps_the_friction_law_on_all_three_bearings() {
        // Independent of the solver's bearing coordinates and inverse: the generalised impulse
        // of a step is M(q) (v' - v_free) by a mass matrix built here (nalgebra), resolved onto
        // the bearings (cart, pivot, joint on the relative rate); each bearing must either be
        // exactly at rest with its force within its bound, or slide against its force.
        let mut seed = 11;
        let (mut stuck, mut slid) = (0, 0);
        for k in 0..20_000 {
            let p = dry(0.5 + uniform(&mut seed).abs(), 2.5, 0.01 + 0.02 * uniform(&mut seed).abs(), 0.01);
            let c = p.coefficients();
            let smooth = DipCoeffs { fc: 0.0, fs: 0.0, tc: 0.0, tc2: 0.0, ..c };
            let mut s = random_state(&mut seed);
            // A third of the states start with a bearing at rest, and small pushes.
            for i in 3..6 {
                if uniform(&mut seed) < -0.3 {
                    s = DipState::from_array(core::array::from_fn(|j| if j == i { 0.0 } else { s.to_array()[j] }));
                }
            }
            if s.alpha2_dot == 0.0 {
                s.alpha2_dot = s.alpha1_dot;
            }
            let (volts, h) = (2.0 * uniform(&mut seed), [0.02, 0.002][k % 2]);
            let free = dip_step(&smooth, Integrator::SemiImplicitEuler, h, s, volts, 0.0);
            let next = dip_step(&c, Integrator::SemiImplicitEuler, h, s, volts, 0.0);
            let (c1, c2, c12) = (s.alpha1.cos(), s.alpha2.cos(), (s.alpha1 - s.alpha2).cos());
            #[rustfmt::skip]
            let m = Matrix3::new(
                c.mt,         -c.h1 * c1,    -c.h2 * c2,
                -c.h1 * c1,   c.i1,          c.k12 * c12,
                -c.h2 * c2,   c.k12 * c12,   c.i2,
            );
            let dv = Vector3::new(
                next.x_dot - free.x_dot,
                next.alpha1_dot - free.alpha1_dot,
                next.alpha2_dot - free.alpha2_dot,
            );
            let g = m * dv / h;
            // g = J^T f with the bearings' rates u = J v = (x_dot, a1_dot, a2_dot - a1_dot).
            let f = [g[0], g[1] + g[2], g[2]];
            let u0 = [s.x_dot, s.alpha1_dot, s.alpha2_dot - s.alpha1_dot];
            let u = [next.x_dot, next.alpha1_dot, next.alpha2_dot - next.alpha1_dot];
            let kinetic = [c.fc, c.tc, c.tc2];
            let at_rest = [c.fs, c.tc, c.tc2];
            for i in 0..3 {
                let scale = 1e-6 * (1.0 + f[i].abs() + at_rest[i]);
                if u[i] == 0.0 {
                    let bound = if u0[i] == 0.0 { at_rest[i] } else { kinetic[i] };
                    assert!(f[i].abs() <= bound + scale, "bearing {i} stuck with {} > {bound}: {s:?}", f[i]);
                    stuck += 1;
                } else {
                    assert!(
                        (f[i] + kinetic[i] * u[i].signum()).abs() <= scale,
                        "bearing {i} slides with {}: {s:?}",
                        f[i]
                    );
                    slid += 1;
                }
            }
            // Semi-implicit Euler moves the positions with the new rates.
            assert_eq!(next.x, s.x + h * next.x_dot);
            assert_eq!(next.alpha2, s.alpha2 + h * next.alpha2_dot);
        }
        assert!(stuck > 2_000 && slid > 20_000, "both cases met: {stuck} stuck, {slid} sliding");
    }

    #[test]
    fn a_joint_held_by_its_friction_turns_both_links_as_one_body() {
        // Both links hanging, the upper bent 0.3 rad at the joint, the cart driven back and
        // forth: a joint friction of 1 N m holds the bend exactly, with every scheme; one of
        // 1e-4 N m lets the links swing apart.
        let s0 = DipState::from_array([0.0, PI, PI + 0.3, 0.0, 0.0, 0.0]);
        let drive = |k: usize| 6.0 * (k as f64 * 0.1).sin();
        for integ in Integrator::ALL {
            for (tc2, held) in [(1.0, true), (1e-4, false)] {
                let c = dry(0.0, 0.0, 0.0, tc2).coefficients();
                let mut s = s0;
                let mut moved = 0.0f64;
                for k in 0..300 {
                    s = dip_step(&c, integ, 0.02, s, drive(k), 0.0);
                    moved = moved.max((s.alpha1 - PI).abs());
                    let bend = s.alpha2 - s.alpha1;
                    if held {
                        assert!((bend - 0.3).abs() < 1e-12, "{integ}: the joint slipped to {bend} at step {k}");
                    }
                }
                assert!(moved > 0.05, "{integ}: the links swing ({moved} rad)");
                if !held {
                    assert!((s.alpha2 - s.alpha1 - 0.3).abs() > 0.01, "{integ}: a weak joint friction lets them bend");
                }
            }
        }
    }

    #[test]
    fn a_cart_pushed_below_its_stiction_stays_exactly_at_rest() {
        // 1 V pushes with 1.72 N; a stiction of 2 N holds the cart, whatever the links do.
        let c = dry(1.0, 2.0, 0.0, 0.0).coefficients();
        for integ in Integrator::ALL {
            let mut s = DipState::from_array([0.0, PI, PI, 0.0, 0.0, 0.0]);
            for _ in 0..500 {
                s = dip_step(&c, integ, 0.02, s, 1.0, 0.0);
                assert!(s.x == 0.0 && s.x_dot == 0.0, "{integ}: {s:?}");
            }
            let mut s = DipState::from_array([0.0, PI, PI, 0.0, 0.0, 0.0]);
            for _ in 0..50 {
                s = dip_step(&c, integ, 0.02, s, 1.5, 0.0);
            }
            assert!(s.x > 1e-3, "{integ}: 2.6 N breaks a 2 N stiction: {s:?}");
        }
    }

    #[test]
    fn dry_friction_dissipates_exactly_the_work_it_does() {
        // Independent check: with only dry friction (no viscous terms, no back-EMF, no voltage),
        // the energy lost equals fc |dx| + tc |d alpha1| + tc2 |d (alpha2 - alpha1)|, summed
        // along a fine RK4 trajectory.
        let f = DipParams::frictionless();
        let p = DipParams { ip02: Params { fc: 0.4, tc: 0.002, ..f.ip02 }, upper: UpperLink { tc2: 0.003, ..f.upper } };
        let c = p.coefficients();
        let h = 1e-4;
        let mut s = DipState::from_array([0.0, 2.5, 1.0, 0.4, 1.0, -2.0]);
        let e0 = dip_energy(&c, &s);
        let mut work = 0.0;
        for _ in 0..30_000 {
            let n = dip_step(&c, Integrator::Rk4, h, s, 0.0, 0.0);
            work += p.ip02.fc * (n.x - s.x).abs()
                + p.ip02.tc * (n.alpha1 - s.alpha1).abs()
                + p.upper.tc2 * ((n.alpha2 - n.alpha1) - (s.alpha2 - s.alpha1)).abs();
            s = n;
        }
        let lost = e0 - dip_energy(&c, &s);
        assert!(lost > 0.05, "it dissipates: {lost} J");
        assert!((lost - work).abs() <= 0.02 * work, "energy lost {lost} J against the friction's work {work} J");
    }

    #[test]
    fn the_frictionless_plant_keeps_its_energy_under_rk4() {
        let c = DipParams::frictionless().coefficients();
        // Both links swinging hard through every configuration (a chaotic motion).
        let mut s = DipState::from_array([0.0, 2.0, -1.0, 0.3, 1.0, -2.0]);
        let e0 = dip_energy(&c, &s);
        let mut worst = 0.0f64;
        for _ in 0..20_000 {
            s = dip_step(&c, Integrator::Rk4, 5e-4, s, 0.0, 0.0);
            worst = worst.max((dip_energy(&c, &s) - e0).abs());
        }
        assert!(s.is_finite());
        // The swing energy is about 2 J: RK4's error over 10 s stays below a microjoule.
        assert!(worst < 1e-6, "energy drifted by {worst} J");
    }

    #[test]
    fn voltage_force_and_damping_change_the_energy_by_their_power() {
        // dE/dt = power, at random states: a central difference of the energy along the exact
        // flow (RK4 over +-1 us) against the power balance. This checks the damping, motor and
        // force terms of f independently of the mass matrix.
        let c = DipParams::default().coefficients();
        let mut seed = 11;
        for _ in 0..1000 {
            let s = random_state(&mut seed);
            let (volts, force) = (10.0 * uniform(&mut seed), uniform(&mut seed));
            let h = 1e-6;
            let fwd = dip_step(&c, Integrator::Rk4, h, s, volts, force);
            let back = dip_step(&c, Integrator::Rk4, -h, s, volts, force);
            let de = (dip_energy(&c, &fwd) - dip_energy(&c, &back)) / (2.0 * h);
            let want = dip_power(&c, &s, volts, force);
            assert!((de - want).abs() <= 1e-5 * (1.0 + want.abs()), "{s:?}: {de} against {want}");
        }
    }

    #[test]
    fn the_linearisation_is_the_jacobian_at_upright() {
        let c = DipParams::default().coefficients();
        let (a, b) = dip_linearize(&c);
        let f = |s: [f64; 6], v: f64| dip_derivative(&c, &DipState::from_array(s), v, 0.0);
        for j in 0..6 {
            let h = 1e-6;
            let (mut up, mut down) = ([0.0; 6], [0.0; 6]);
            up[j] = h;
            down[j] = -h;
            let (fu, fd) = (f(up, 0.0), f(down, 0.0));
            for i in 0..6 {
                let d = (fu[i] - fd[i]) / (2.0 * h);
                assert!((d - a[(i, j)]).abs() <= 1e-6 * (1.0 + d.abs()), "A[{i},{j}]: {} against {d}", a[(i, j)]);
            }
        }
        let (fu, fd) = (f([0.0; 6], 1e-3), f([0.0; 6], -1e-3));
        for i in 0..6 {
            let d = (fu[i] - fd[i]) / 2e-3;
            assert!((d - b[i]).abs() <= 1e-9 * (1.0 + d.abs()), "B[{i}]: {} against {d}", b[i]);
        }
        // Upright is unstable with two unstable modes (one per link) and the cart's integrator.
        let unstable = a.complex_eigenvalues().iter().filter(|l| l.re > 1e-9).count();
        assert_eq!(unstable, 2, "{:?}", a.complex_eigenvalues());
    }

    #[test]
    fn bad_parameters_are_refused_by_name() {
        let bad = |p: DipParams| p.validate().err();
        assert_eq!(DipParams::default().validate(), Ok(()));
        let named = |field| Some(Error::InvalidParameter { field });
        assert_eq!(
            bad(DipParams { upper: UpperLink { m2: 0.0, ..UpperLink::default() }, ..DipParams::default() }),
            named("m2")
        );
        assert_eq!(
            bad(DipParams { upper: UpperLink { l2: f64::NAN, ..UpperLink::default() }, ..DipParams::default() }),
            named("l2")
        );
        assert_eq!(
            bad(DipParams { upper: UpperLink { joint_at: -1.0, ..UpperLink::default() }, ..DipParams::default() }),
            named("joint_at")
        );
        assert_eq!(
            bad(DipParams { upper: UpperLink { joint_mass: -0.1, ..UpperLink::default() }, ..DipParams::default() }),
            named("joint_mass")
        );
        assert_eq!(
            bad(DipParams { upper: UpperLink { b2: f64::INFINITY, ..UpperLink::default() }, ..DipParams::default() }),
            named("b2")
        );
        assert_eq!(
            bad(DipParams { upper: UpperLink { tc2: -0.01, ..UpperLink::default() }, ..DipParams::default() }),
            named("tc2")
        );
        assert_eq!(
            bad(DipParams { ip02: Params { fc: 1.0, fs: 0.5, ..Params::default() }, ..DipParams::default() }),
            named("fs")
        );
        // Set by name: the single pendulum's names on the IP02 and lower link, the joint's and
        // upper link's on them.
        let mut p = DipParams::default();
        p.set("tc2", 0.02).unwrap();
        p.set("mp", 0.3).unwrap();
        assert_eq!((p.upper.tc2, p.ip02.mp, p.upper.m2), (0.02, 0.3, UpperLink::default().m2));
        assert_eq!(p.set("l3", 1.0), Err(Error::UnknownParameter));
        let dry = DipParams { ip02: Params { fc: 0.5, tc: 0.01, ..Params::default() }, ..DipParams::default() };
        assert_eq!(bad(DipParams { upper: UpperLink { tc2: 0.01, ..UpperLink::default() }, ..dry }), None);
        assert_eq!(
            bad(DipParams { ip02: Params { mp: -1.0, ..Params::default() }, ..DipParams::default() }),
            named("mp")
        );
    }
}
