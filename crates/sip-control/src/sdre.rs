//! State-dependent Riccati equation (SDRE) control.
//!
//! Eq. (EOM) of the paper is written exactly as `s_dot = A(s) s + B(s) V` with
//! ```text
//! A(s) = [[0, 0,                      1,              0                                  ],
//!         [0, 0,                      0,              1                                  ],
//!         [0, x_g cos(a) sinc(a) / D, x_xd / D,       (x_bp cos(a) + x_a2 sin(a) a_dot) / D ],
//!         [0, a_g sinc(a) / D,        a_xd cos(a) / D, (a_ad + a_a2 cos(a) sin(a) a_dot) / D]]
//! B(s) = [0, 0, x_v / D, a_v cos(a) / D]^T,     D = D(a),  sinc(a) = sin(a) / a
//! ```
//! (coefficients of [`sip_dynamics::Coeffs`]); at `s = 0` this is the linearisation. Each call
//! solves the CARE for `(A(s), B(s), Q, R)` and returns `u = -R^-1 B(s)^T X(s) s`. The
//! factorisation is not unique (the `a_dot^2` terms could be split differently); this one keeps
//! `A(s)` bounded on the whole admissible range.
//!
//! The paper notes that SDRE is expensive: one 8x8 matrix-sign iteration per sample (see the
//! benchmarks for the cost per call). Where the CARE has no stabilising solution at some state,
//! the controller keeps the last good gain (the fallback is counted).

use crate::Controller;
use crate::lqr::LqrWeights;
use crate::riccati::{self, RiccatiError};
use nalgebra::{Matrix4, Vector4};
use sip_dynamics::{Coeffs, Params};

/// SDRE controller.
#[derive(Debug, Clone)]
pub struct Sdre {
    c: Coeffs,
    q: Matrix4<f64>,
    r: f64,
    fallback_k: Vector4<f64>,
    last_k: Vector4<f64>,
    fallbacks: u64,
}

/// `sin(a) / a`, with its Taylor series near 0.
fn sinc(a: f64) -> f64 {
    if a.abs() < 1e-4 { 1.0 - a * a / 6.0 } else { libm::sin(a) / a }
}

/// The state-dependent factorisation `(A(s), B(s))` of Eq. (EOM) (see the [module docs](self)).
pub fn factorisation(c: &Coeffs, s: &[f64; 4]) -> (Matrix4<f64>, Vector4<f64>) {
    let (a, ad) = (s[1], s[3]);
    let (sn, co) = (libm::sin(a), libm::cos(a));
    let d = c.d0 + c.d_sin2 * sn * sn;
    let sc = sinc(a);
    #[rustfmt::skip]
    let am = Matrix4::new(
        0.0, 0.0,                   1.0,              0.0,
        0.0, 0.0,                   0.0,              1.0,
        0.0, c.x_g * co * sc / d,   c.x_xd / d,       (c.x_bp * co + c.x_a2 * sn * ad) / d,
        0.0, c.a_g * sc / d,        c.a_xd * co / d,  (c.a_ad + c.a_a2 * co * sn * ad) / d,
    );
    (am, Vector4::new(0.0, 0.0, c.x_v / d, c.a_v * co / d))
}

impl Sdre {
    /// An SDRE controller for `params` with weights `weights` (Quanser's LQR weights by
    /// default). Fails when the CARE has no stabilising solution at the upright equilibrium.
    pub fn new(params: &Params, weights: &LqrWeights) -> Result<Self, RiccatiError> {
        let zero = Vector4::zeros();
        let mut s = Self {
            c: params.coefficients(),
            q: weights.q_matrix(),
            r: weights.r,
            fallback_k: zero,
            last_k: zero,
            fallbacks: 0,
        };
        s.fallback_k = Vector4::from(s.gain_at(&[0.0; 4])?);
        s.last_k = s.fallback_k;
        Ok(s)
    }

    /// The gain `K(s)` at a state (solving the CARE there).
    pub fn gain_at(&self, s: &[f64; 4]) -> Result<[f64; 4], RiccatiError> {
        let (a, b) = factorisation(&self.c, s);
        let x = riccati::care(&a, &b, &self.q, self.r)?;
        let k = b.transpose() * x / self.r;
        Ok([k[0], k[1], k[2], k[3]])
    }

    /// Calls at which the CARE failed and the last good gain was used.
    pub fn fallbacks(&self) -> u64 {
        self.fallbacks
    }
}

impl Controller for Sdre {
    fn control(&mut self, s: &[f64; 4]) -> f64 {
        if !s.iter().all(|v| v.is_finite()) {
            return f64::NAN;
        }
        match self.gain_at(s) {
            Ok(k) => self.last_k = Vector4::from(k),
            Err(_) => self.fallbacks += 1,
        }
        -self.last_k.dot(&Vector4::from(*s))
    }

    fn reset(&mut self) {
        self.last_k = self.fallback_k;
    }
}
