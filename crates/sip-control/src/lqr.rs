//! Linear-quadratic regulator about the upright equilibrium.

use crate::Controller;
use crate::riccati::{self, RiccatiError};
use nalgebra::{Complex, SMatrix};
use sip_dynamics::dip::DipParams;
use sip_dynamics::{Params, SamplePeriod, linearize};

/// Diagonal LQR weights for the state `[x, alpha, x_dot, alpha_dot]` and the voltage input.
///
/// Units: `q` in 1/m^2, 1/rad^2, s^2/m^2, s^2/rad^2 (cost per unit of each state squared) and `r`
/// in 1/V^2, so the cost is `int (s^T Q s + R V^2) dt`.
/// `N = 6`: the double pendulum's `[x, alpha1, alpha2, x_dot, alpha1_dot, alpha2_dot]`, the
/// same units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LqrWeights<const N: usize = 4> {
    /// Diagonal of `Q`, each `>= 0`.
    pub q: [f64; N],
    /// `R > 0`.
    pub r: f64,
}

impl LqrWeights {
    /// Quanser's weights for the IP02 with the long pendulum in the weighted-cart configuration,
    /// "automatic" mode of their course files: `Q = diag(0.75, 4, 0, 0)`, `R = 3e-4`. The default.
    pub const QUANSER: Self = Self { q: [0.75, 4.0, 0.0, 0.0], r: 3e-4 };
    /// Quanser's "manual" weights: `Q = diag(35, 350, 0.1, 0.1)`, `R = 0.02`.
    pub const QUANSER_MANUAL: Self = Self { q: [35.0, 350.0, 0.1, 0.1], r: 0.02 };
}

impl LqrWeights<6> {
    /// sip's weights for the double pendulum (no published design gives them):
    /// `Q = diag(10, 100, 100, 1, 1, 1)`, `R = 0.1`, the best of a sweep of twelve discrete
    /// designs over the scenarios of `sip eval --double` (the largest recovered region, and
    /// the fewest failures where a plant is drawn: none survived every scenario;
    /// `docs/double.md`).
    pub const DIP: Self = Self { q: [10.0, 100.0, 100.0, 1.0, 1.0, 1.0], r: 0.1 };
}

impl<const N: usize> LqrWeights<N> {
    /// `Q` as a matrix.
    pub fn q_matrix(&self) -> SMatrix<f64, N, N> {
        SMatrix::<f64, N, N>::from_diagonal(&nalgebra::SVector::<f64, N>::from(self.q))
    }
}

impl Default for LqrWeights {
    fn default() -> Self {
        Self::QUANSER
    }
}

/// Continuous-time or sampled design.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LqrDesign {
    /// CARE on `(A, B)`: the classical design, `K = R^-1 B^T X`.
    Continuous,
    /// DARE on the zero-order-hold model at sample period `dt` (s): the optimal gain for a
    /// controller that holds its command over each sample, `K = (R + B_d^T X B_d)^-1 B_d^T X A_d`.
    Discrete {
        /// Sample period (the plant's h = 1/50 s in the paper).
        dt: SamplePeriod,
    },
}

/// A designed LQR: the gain and what it was designed from (`N` states: 4 for the single
/// pendulum, 6 for the double, [`design_dip`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LqrSolution<const N: usize = 4> {
    /// The gain `K` (V per unit state), `u = -K s`.
    pub k: [f64; N],
    /// The Riccati solution `X`.
    pub x: SMatrix<f64, N, N>,
    /// Eigenvalues of the closed loop: of `A - B K` (1/s) for [`LqrDesign::Continuous`], of
    /// `A_d - B_d K` (dimensionless, inside the unit circle) for [`LqrDesign::Discrete`].
    pub closed_loop_eigenvalues: [Complex<f64>; N],
    /// The design.
    pub design: LqrDesign,
}

impl LqrDesign {
    fn period(self) -> Option<f64> {
        match self {
            LqrDesign::Continuous => None,
            LqrDesign::Discrete { dt } => Some(dt.seconds()),
        }
    }
}

/// Design an LQR for `params` linearised at the upright equilibrium.
pub fn design(params: &Params, weights: &LqrWeights, design: LqrDesign) -> Result<LqrSolution, RiccatiError> {
    let (a, b) = linearize(params);
    let (k, x, closed_loop_eigenvalues) = riccati::lqr(&a, &b, &weights.q_matrix(), weights.r, design.period())?;
    Ok(LqrSolution { k, x, closed_loop_eigenvalues, design })
}

/// Design an LQR for the double pendulum `params` linearised at upright (both links), state
/// `[x, alpha1, alpha2, x_dot, alpha1_dot, alpha2_dot]`, `Q = diag(q)`, `R = r`.
pub fn design_dip(params: &DipParams, q: [f64; 6], r: f64, design: LqrDesign) -> Result<LqrSolution<6>, RiccatiError> {
    let (a, b) = sip_dynamics::dip::dip_linearize(&params.coefficients());
    let qm = SMatrix::<f64, 6, 6>::from_diagonal(&nalgebra::SVector::<f64, 6>::from(q));
    let (k, x, closed_loop_eigenvalues) = riccati::n6::lqr(&a, &b, &qm, r, design.period())?;
    Ok(LqrSolution { k, x, closed_loop_eigenvalues, design })
}

/// State feedback `u = -K s`, unsaturated (the plant clips): `N = 4` the single pendulum's
/// state (the default), `N = 6` the double pendulum's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lqr<const N: usize = 4> {
    k: [f64; N],
}

impl<const N: usize> Lqr<N> {
    /// A controller with a given gain.
    pub fn from_gain(k: [f64; N]) -> Self {
        Self { k }
    }

    /// The gain `K`.
    pub fn gain(&self) -> [f64; N] {
        self.k
    }
}

impl Lqr {
    /// Design for `params` (see [`design`]).
    pub fn new(params: &Params, weights: &LqrWeights, how: LqrDesign) -> Result<Self, RiccatiError> {
        Ok(Self::from_gain(design(params, weights, how)?.k))
    }
}

impl Lqr<6> {
    /// The double pendulum's LQR for `params` (see [`design_dip`]).
    pub fn dip(params: &DipParams, weights: &LqrWeights<6>, how: LqrDesign) -> Result<Self, RiccatiError> {
        Ok(Self::from_gain(design_dip(params, weights.q, weights.r, how)?.k))
    }
}

impl<const N: usize> Controller<N> for Lqr<N> {
    fn control(&mut self, s: &[f64; N]) -> f64 {
        // Summed left to right, as `-(k0 s0 + k1 s1 + ...)` is.
        let mut acc = self.k[0] * s[0];
        for (k, v) in self.k.iter().zip(s).skip(1) {
            acc += k * v;
        }
        -acc
    }
}
