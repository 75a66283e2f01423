//! From encoder counts to the controller's observation: `[x, alpha, x_dot, alpha_dot]` for the
//! single pendulum, `[x, alpha1, alpha2, x_dot, alpha1_dot, alpha2_dot]` for the double (the
//! state of `sip_dynamics::dip::DipState`: both angles absolute from upright, the upper one the
//! pivot's reading plus the joint encoder's, as the simulated encoders of `DipEnv` report them).
//!
//! Positions are counts times the encoder resolution (defaults: the IP02's 22.7485 um/count
//! cart encoder and 4096 counts/rev pendulum encoder, zero at the track centre and upright).
//! Velocities come from the derivative filter `wc s / (s + wc)` (default wc = 50 rad/s, Quanser's
//! choice) discretised by Tustin at the loop period; unlike the zero-order-hold form, which
//! overstates velocity by ~58 % at 50 Hz, Tustin keeps unit gain at low frequency. When samples
//! were dropped (a gap in `seq`) the filter treats the gap as one longer step: it is re-derived
//! for that step's length, so velocities stay unbiased.

use crate::plant::Sample;
use sip_dynamics::sensor::{CART_M_PER_COUNT, PENDULUM_RAD_PER_COUNT, TustinDerivative};

/// Encoder resolutions and the velocity filter (the sample period is the loop's, given to
/// [`Estimator::new`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimatorConfig {
    /// Cart, m/count. Default 22.7485e-6 (the IP02's).
    pub cart_m_per_count: f64,
    /// Pendulum (the double pendulum's lower link), rad/count. Default 2 pi / 4096.
    pub pendulum_rad_per_count: f64,
    /// The double pendulum's joint encoder (the upper link relative to the lower), rad/count.
    /// Default 2 pi / 4096; unused for the single pendulum.
    pub joint_rad_per_count: f64,
    /// Derivative filter cutoff, rad/s. Default 50 (Quanser's); must lie below the Nyquist
    /// limit `pi * rate`.
    pub cutoff_rad_s: f64,
    /// The angle (from upright) at which the pendulum encoder reads 0, rad: where the device
    /// was armed. Default 0 (armed upright, for balancing); pi for the swing-up (armed hanging).
    pub pendulum_zero_rad: f64,
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        Self {
            cart_m_per_count: CART_M_PER_COUNT,
            pendulum_rad_per_count: PENDULUM_RAD_PER_COUNT,
            joint_rad_per_count: PENDULUM_RAD_PER_COUNT,
            cutoff_rad_s: 50.0,
            pendulum_zero_rad: 0.0,
        }
    }
}

/// The state estimator of the loop.
#[derive(Debug, Clone)]
pub struct Estimator {
    cfg: EstimatorConfig,
    period_s: f64,
    last_seq: Option<u32>,
    dx: TustinDerivative,
    da: TustinDerivative,
    da2: TustinDerivative,
}

impl Estimator {
    /// A fresh estimator for samples `period_s` seconds apart.
    pub fn new(cfg: EstimatorConfig, period_s: f64) -> Self {
        Self {
            cfg,
            period_s,
            last_seq: None,
            dx: TustinDerivative::new(),
            da: TustinDerivative::new(),
            da2: TustinDerivative::new(),
        }
    }

    /// Positions of a sample, `(x m, alpha rad)`.
    pub fn positions(&self, s: &Sample) -> (f64, f64) {
        (
            s.cart_counts as f64 * self.cfg.cart_m_per_count,
            s.pendulum_counts as f64 * self.cfg.pendulum_rad_per_count + self.cfg.pendulum_zero_rad,
        )
    }

    /// The upper link's absolute angle of the double pendulum, rad: the pivot's angle plus the
    /// joint encoder's (the pivot's alone for a sample without the joint encoder).
    pub fn upper_angle(&self, s: &Sample) -> f64 {
        self.positions(s).1 + s.joint_counts.unwrap_or(0) as f64 * self.cfg.joint_rad_per_count
    }

    /// The single pendulum's observation `[x, alpha, x_dot, alpha_dot]` for a new sample. The
    /// first sample starts the filters from rest.
    pub fn update(&mut self, s: &Sample) -> [f64; 4] {
        let [x, a, _, xd, ad, _] = self.update_all(s);
        [x, a, xd, ad]
    }

    /// The double pendulum's observation `[x, alpha1, alpha2, x_dot, alpha1_dot, alpha2_dot]`
    /// for a new sample (a sample without the joint encoder reads the links in line).
    pub fn update_double(&mut self, s: &Sample) -> [f64; 6] {
        self.update_all(s)
    }

    /// The observation of the pendulum whose state has `N` entries: [`Estimator::update`] for
    /// 4, [`Estimator::update_double`] for 6 (no other length compiles).
    pub fn observe<const N: usize>(&mut self, s: &Sample) -> [f64; N] {
        const { assert!(N == 4 || N == 6, "a pendulum's state has 4 or 6 entries") };
        let all = self.update_all(s);
        // 4: [x, alpha, x_dot, alpha_dot]; 6: the whole state.
        let from: &[usize] = if N == 4 { &[0, 1, 3, 4] } else { &[0, 1, 2, 3, 4, 5] };
        core::array::from_fn(|i| all[from[i]])
    }

    fn update_all(&mut self, s: &Sample) -> [f64; 6] {
        let (x, a) = self.positions(s);
        // The first sample starts the filters from rest (their output is 0 then).
        let steps = self.last_seq.map_or(1, |l| s.seq.wrapping_sub(l).max(1));
        self.last_seq = Some(s.seq);
        let (h, wc) = (self.period_s * steps as f64, self.cfg.cutoff_rad_s);
        let (xd, ad) = (self.dx.update(x, wc, h), self.da.update(a, wc, h));
        if s.joint_counts.is_none() {
            // The single pendulum: no upper link to filter (the links read in line).
            return [x, a, a, xd, ad, ad];
        }
        let a2 = self.upper_angle(s);
        [x, a, a2, xd, ad, self.da2.update(a2, wc, h)]
    }
}
