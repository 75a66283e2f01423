//! System identification: the plant of a user's rig from its own logs (`sip identify`).
//!
//! * [`excite`]: the experiments (`sip excite`), a controller the host's loop runs.
//! * [`log`]: reading the logs.
//! * [`upper`]: the double pendulum's joint and upper link (`sip identify --double`), the cart
//!   and the lower link held at a fit of this module's.
//! * [`fit`] (this module): the parameters the data determine, by nonlinear least squares over
//!   simulated trajectories (output error over short windows, each window's initial velocities
//!   estimated with the rest), with the Levenberg-Marquardt solver of the `levenberg-marquardt`
//!   crate; standard errors from the Jacobian at the optimum.
//!
//! ## What the data determine
//! Divided through by the translating mass `m_t = M + M_p + J_m K_g^2 / r^2` and by `M_p l_p`,
//! the paper's equations of motion (with the dry friction of sip's model) read
//! ```text
//! x_ddot - rho l_p (cos(a) a_ddot - sin(a) a_dot^2) = A (V + bias) - B x_dot - F_c/m_t sgn(x_dot)
//! 4/3 l_p a_ddot - cos(a) x_ddot - g sin(a)          = -beta a_dot - tau_c/(M_p l_p) sgn(a_dot)
//! ```
//! with `rho = M_p / m_t`, `A = K_g K_t / (R_m r m_t)` (acceleration per volt),
//! `B = (B_eq + K_g^2 K_t K_m / (R_m r^2)) / m_t` and `beta = B_p / (M_p l_p)`. Trajectories
//! depend on the parameters only through these [`GROUPS`] (and `g`, taken as known): a common
//! scale of every mass and force, and how `m_t`, `A` and `B` split into the motor's, the
//! gearbox's and the cart's constants, are not identifiable from any motion. `sip identify`
//! therefore fits the groups and writes a plant that realises them: the paper's `g`, `r`, `K_g`,
//! `K_t`, `K_m`, `J_m` and translating mass, and `M_p`, `M`, `R_m`, `B_eq`, `l_p`, `B_p`, `F_c`,
//! `tau_c` set from the groups. Every trajectory of that plant is the rig's.

pub mod excite;
pub mod log;
pub mod upper;

pub use log::RigLog;

use crate::Error;
use crate::plant::{Estimate, Fit, Offsets, PlantFile};
use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::{DMatrix, DVector, Dyn, Owned};
use rayon::prelude::*;
use sip_dynamics::{Integrator, Params, State, step};
use std::collections::BTreeMap;

/// The identifiable groups, in the fit's order, with their units.
pub const GROUPS: [(&str, &str); 9] = [
    ("lp", "m: pendulum pivot to centre of mass"),
    ("rho", "M_p / m_t"),
    ("accel_per_volt", "m/s^2 per V: K_g K_t / (R_m r m_t)"),
    ("damping", "1/s: (B_eq + K_g^2 K_t K_m / (R_m r^2)) / m_t"),
    ("beta", "1/s m: B_p / (M_p l_p)"),
    ("cart_friction", "m/s^2: F_c / m_t"),
    ("pivot_friction", "m/s^2: tau_c / (M_p l_p)"),
    ("alpha_offset", "rad: what the pendulum encoder reads beyond the angle"),
    ("bias", "V: what the amplifier adds to every command"),
];

/// The groups' values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Groups {
    /// `l_p`, m.
    pub lp: f64,
    /// `M_p / m_t`.
    pub rho: f64,
    /// `A`, m/s^2 per V.
    pub accel_per_volt: f64,
    /// `B`, 1/s.
    pub damping: f64,
    /// `B_p / (M_p l_p)`, m/s.
    pub beta: f64,
    /// `F_c / m_t`, m/s^2.
    pub cart_friction: f64,
    /// `tau_c / (M_p l_p)`, m/s^2.
    pub pivot_friction: f64,
    /// The encoder's offset, rad.
    pub alpha_offset: f64,
    /// The amplifier's bias, V.
    pub bias: f64,
}

impl Groups {
    /// The groups of a plant and its offsets.
    pub fn of(p: &Params, o: &Offsets) -> Self {
        let mt = p.translating_mass();
        let emf = p.kg * p.kg * p.kt * p.km / (p.rm * p.r * p.r);
        Self {
            lp: p.lp,
            rho: p.mp / mt,
            accel_per_volt: p.force_per_volt() / mt,
            damping: (p.beq + emf) / mt,
            beta: p.bp / (p.mp * p.lp),
            cart_friction: p.fc / mt,
            pivot_friction: p.tc / (p.mp * p.lp),
            alpha_offset: o.alpha_rad,
            bias: o.volts,
        }
    }

    /// As an array in [`GROUPS`] order.
    pub fn to_array(&self) -> [f64; 9] {
        [
            self.lp,
            self.rho,
            self.accel_per_volt,
            self.damping,
            self.beta,
            self.cart_friction,
            self.pivot_friction,
            self.alpha_offset,
            self.bias,
        ]
    }

    /// A plant that realises the groups: `prior`'s `g`, `r`, `K_g`, `K_t`, `K_m`, `J_m` and
    /// translating mass; the rest from the groups. Errors when no plant with positive masses
    /// and non-negative damping has them (a fit gone wrong).
    pub fn realise(&self, prior: &Params) -> Result<(Params, Offsets), Error> {
        let mt = prior.translating_mass();
        let r2 = prior.r * prior.r;
        let mp = self.rho * mt;
        // The rotor's share, less where the pendulum leaves too little for a cart of at least
        // 1 % of the translating mass.
        let rotor = (prior.jm * prior.kg * prior.kg / r2).min(mt - mp - 0.01 * mt);
        let m = mt - mp - rotor;
        if !(self.rho > 0.0 && self.rho < 0.98 && rotor > 0.0) {
            return Err(Error::config("rho", format!("{} leaves no mass for the cart", self.rho)));
        }
        let jm = rotor * r2 / (prior.kg * prior.kg);
        // K_g K_t / (R_m r) = A m_t.
        let rm = prior.kg * prior.kt / (prior.r * self.accel_per_volt * mt);
        let c = self.damping * mt;
        let emf = prior.kg * prior.kg * prior.kt * prior.km / (rm * r2);
        // The damping beyond the back-EMF is viscous friction; less than the back-EMF alone
        // is a weaker motor constant (K_m) with no viscous friction.
        let (beq, km) = if c >= emf { (c - emf, prior.km) } else { (0.0, prior.km * c / emf) };
        let p = Params {
            lp: self.lp,
            mp,
            m,
            jm,
            rm,
            beq,
            km,
            bp: (self.beta * mp * self.lp).max(0.0),
            fc: self.cart_friction.max(0.0) * mt,
            fs: 0.0,
            tc: self.pivot_friction.max(0.0) * mp * self.lp,
            ..*prior
        };
        p.validate()?;
        let o = Offsets { alpha_rad: self.alpha_offset, volts: self.bias };
        o.validate()?;
        Ok((p, o))
    }
}

/// Settings of a fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitConfig {
    /// Samples per window of output error. Default 50 (1 s at 50 Hz): long enough for the
    /// coupling and the pendulum's damping to show (with 25, the fit from the paper's plant
    /// stopped in a worse minimum, the pendulum's damping 40 % off), short enough that a wrong
    /// starting guess does not run away (with 100 it did).
    pub window: usize,
    /// Standard deviation of a cart reading, m (one encoder count by default).
    pub sigma_x_m: f64,
    /// Standard deviation of a pendulum reading, rad (one count by default).
    pub sigma_alpha_rad: f64,
    /// A group whose relative standard error exceeds this is not determined. Default 0.1.
    pub max_relative_error: f64,
    /// The delay of a command, whole samples (the protocol's: 1).
    pub delay_samples: usize,
}

impl Default for FitConfig {
    fn default() -> Self {
        Self {
            window: 50,
            sigma_x_m: 22.7485e-6,
            sigma_alpha_rad: 2.0 * core::f64::consts::PI / 4096.0,
            max_relative_error: 0.1,
            delay_samples: 1,
        }
    }
}

/// One window of a log: its samples `start..start + len`.
#[derive(Debug, Clone, Copy)]
struct Window {
    log: usize,
    start: usize,
    len: usize,
}

/// The least-squares problem: globals (log-scaled positive groups, friction as squares, the
/// offsets), then each window's initial velocities.
#[derive(Clone)]
struct Problem<'a> {
    logs: &'a [RigLog],
    windows: Vec<Window>,
    prior: Params,
    cfg: FitConfig,
    x: DVector<f64>,
    /// Whether the pivot's Coulomb friction is in the model (else it is 0 whatever `x[6]`).
    pivot_friction: bool,
}

/// Globals in the parameter vector.
const NG: usize = 9;

/// The residual of a sample that cannot be simulated (in sigmas).
const FAR: f64 = 1e8;

/// Bound the residuals `r`: one that is not finite, or beyond [`FAR`], becomes [`FAR`].
fn bound_far(r: &mut [f64]) {
    for v in r {
        if !v.is_finite() || v.abs() > FAR {
            *v = FAR;
        }
    }
}

/// Each window's rows of the residuals, `channels` per sample after the window's first:
/// (first row, rows), the windows in order and end to end.
fn window_spans(windows: &[Window], channels: usize) -> Vec<(usize, usize)> {
    let mut at = 0;
    windows
        .iter()
        .map(|w| {
            let o = at;
            at += channels * (w.len - 1);
            (o, at - o)
        })
        .collect()
}

/// `buf` cut into the rows of each of `spans` (end to end from row 0, as [`window_spans`]).
fn split_rows<'b>(buf: &'b mut [f64], spans: &[(usize, usize)]) -> Vec<&'b mut [f64]> {
    let mut out = Vec::with_capacity(spans.len());
    let mut rest = buf;
    for &(_, n) in spans {
        let (mine, tail) = rest.split_at_mut(n);
        out.push(mine);
        rest = tail;
    }
    out
}

/// The fit's starts: the prior's pendulum length times these.
const START_LP_FACTORS: [f64; 3] = [1.0, 0.6, 1.5];

/// The solver's patience from each start: at most `patience * (parameters + 1)` residual
/// evaluations. A start that has not converged by then is a bad one (on one log of the
/// bring-up study the start from a pendulum half again as long wandered for 3069 evaluations,
/// five minutes, to end no better than the prior's start after 36).
const START_PATIENCE: usize = 5;

/// The solver of every joint solve.
fn solver() -> LevenbergMarquardt<f64> {
    LevenbergMarquardt::new().with_patience(START_PATIENCE).with_ftol(1e-14).with_xtol(1e-14)
}

/// A fit whose sum of squares is at most this many times the encoders' quantisation alone
/// (`rows / 24` in counts: a reading rounded to a count is off by a uniform error of variance
/// 1/12, and the objective is half the sum) needs no other start: its RMS residual is within
/// 1.5 times the resolution's.
const GOOD_FIT: f64 = 2.25;

/// The likelihood-ratio test's threshold for the pivot's Coulomb friction: chi-square of one
/// degree of freedom at 0.1 %.
const PIVOT_FRICTION_CHI2: f64 = 10.83;

/// At most this many rounds of re-seeding the windows (each followed by a joint solve).
const RESEED_ROUNDS: usize = 3;

impl Problem<'_> {
    fn groups(&self, x: &DVector<f64>) -> Groups {
        Groups {
            lp: x[0].exp(),
            rho: x[1].exp(),
            accel_per_volt: x[2].exp(),
            damping: x[3].exp(),
            beta: x[4].exp(),
            cart_friction: x[5] * x[5],
            pivot_friction: if self.pivot_friction { x[6] * x[6] } else { 0.0 },
            alpha_offset: x[7],
            bias: x[8],
        }
    }

    fn plant(&self, x: &DVector<f64>) -> Option<(Params, Offsets)> {
        self.groups(x).realise(&self.prior).ok()
    }

    /// The residuals of window `w` under parameters `x` into `out` (2 per sample after the
    /// first: cart, pendulum, each over its sigma).
    fn window_residuals(&self, x: &DVector<f64>, plant: &(Params, Offsets), w: usize, out: &mut [f64]) {
        let win = self.windows[w];
        let log = &self.logs[win.log];
        let (p, o) = plant;
        let c = p.coefficients();
        let h = log.period.seconds();
        let k0 = win.start;
        let mut s = State::new(log.x[k0], log.alpha[k0] - o.alpha_rad, x[NG + 2 * w], x[NG + 2 * w + 1]);
        let d = self.cfg.delay_samples;
        for (i, k) in (k0..k0 + win.len - 1).enumerate() {
            // Over period k the voltage in force is the answer to sample k - delay.
            let v = if k >= d { log.volts[k - d] } else { 0.0 };
            let v = (v + o.volts).clamp(-10.0, 10.0);
            s = step(&c, Integrator::SemiImplicitEuler, h, s, v, 0.0);
            out[2 * i] = (s.x - log.x[k + 1]) / self.cfg.sigma_x_m;
            out[2 * i + 1] = (s.alpha + o.alpha_rad - log.alpha[k + 1]) / self.cfg.sigma_alpha_rad;
        }
    }

    fn rows(&self) -> usize {
        self.windows.iter().map(|w| 2 * (w.len - 1)).sum()
    }

    /// Each window's rows of the residuals (two per sample: the cart, the pendulum).
    fn spans(&self) -> Vec<(usize, usize)> {
        window_spans(&self.windows, 2)
    }

    /// The residuals at `x`; a point no plant realises, or where a simulation overflows, has
    /// residuals of [`FAR`] (the solver then steps back instead of stopping).
    fn residuals_at(&self, x: &DVector<f64>) -> Option<DVector<f64>> {
        let Some(plant) = self.plant(x) else {
            return Some(DVector::from_element(self.rows(), FAR));
        };
        let mut r = vec![0.0; self.rows()];
        let chunks = split_rows(&mut r, &self.spans());
        chunks.into_par_iter().enumerate().for_each(|(w, out)| self.window_residuals(x, &plant, w, out));
        bound_far(&mut r);
        Some(DVector::from_vec(r))
    }
}

/// How much the residuals' serial correlation inflates the variance of what they estimate: the
/// integrated autocorrelation time `tau = 1 + 2 sum_k rho_k` of the residuals (each channel
/// within each window: rows `2 i` and `2 i + 1` of a window are sample `i`'s cart and
/// pendulum; the lags pooled over windows and channels), summed over the initial positive
/// sequence of lags (up to the first `rho_k <= 0`, at most [`MAX_LAG`]): the effective number
/// of independent residuals is their count over `tau`. Quantisation residuals of slow motions
/// are strongly correlated (a reading stays on one count for several samples), which a
/// likelihood-ratio test that counts them as independent takes for evidence. At least 1.
fn correlation_inflation(problem: &Problem<'_>, r: &DVector<f64>) -> f64 {
    let rows: Vec<&[f64]> = problem.spans().into_iter().map(|(o, n)| &r.as_slice()[o..o + n]).collect();
    inflation(&rows, 2)
}

/// [`correlation_inflation`] of windows' residuals `rows`, each `channels` interleaved
/// channels per sample (the single pendulum's 2; the double pendulum's 3).
fn inflation(rows: &[&[f64]], channels: usize) -> f64 {
    let lagged = |k: usize| -> f64 {
        rows.iter().map(|w| w.iter().zip(w.iter().skip(channels * k)).map(|(a, b)| a * b).sum::<f64>()).sum()
    };
    let zero = lagged(0);
    if !(zero.is_finite() && zero > 0.0) {
        return 1.0;
    }
    let mut tau = 1.0;
    for k in 1..=MAX_LAG {
        let rho = lagged(k) / zero;
        if !(rho.is_finite() && rho > 0.0) {
            break;
        }
        tau += 2.0 * rho;
    }
    tau
}

/// The longest lag (samples) of [`correlation_inflation`]'s sum.
const MAX_LAG: usize = 100;

/// One window's initial velocities alone, the globals held (see [`Problem::reseed`]).
struct WindowProblem<'p, 'a> {
    problem: &'p Problem<'a>,
    plant: &'p (Params, Offsets),
    w: usize,
    v: DVector<f64>,
}

impl WindowProblem<'_, '_> {
    fn residuals_at(&self, v: &DVector<f64>) -> DVector<f64> {
        let mut x = self.problem.x.clone();
        x[NG + 2 * self.w] = v[0];
        x[NG + 2 * self.w + 1] = v[1];
        let mut out = vec![0.0; 2 * (self.problem.windows[self.w].len - 1)];
        self.problem.window_residuals(&x, self.plant, self.w, &mut out);
        bound_far(&mut out);
        DVector::from_vec(out)
    }
}

impl LeastSquaresProblem<f64, Dyn, Dyn> for WindowProblem<'_, '_> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;

    fn set_params(&mut self, v: &DVector<f64>) {
        self.v.copy_from(v);
    }

    fn params(&self) -> DVector<f64> {
        self.v.clone()
    }

    fn residuals(&self) -> Option<DVector<f64>> {
        Some(self.residuals_at(&self.v))
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        let base = self.residuals_at(&self.v);
        let mut j = DMatrix::zeros(base.len(), 2);
        for i in 0..2 {
            let mut vp = self.v.clone();
            let h = 1e-6 * self.v[i].abs().max(1e-3);
            vp[i] += h;
            j.set_column(i, &((self.residuals_at(&vp) - &base) / h));
        }
        Some(j)
    }
}

impl Problem<'_> {
    /// Re-seed each window's initial velocities with the globals held: a window can settle in
    /// a basin of its own (a cart that barely moves under Coulomb friction, its initial
    /// velocity on the wrong side of zero, slips where the rig stuck), and one such window
    /// pulls the globals off (in the bring-up study, one window of 51 at 8 sigmas put the
    /// pivot's damping 22 % off). Each window is solved alone from its current velocities,
    /// the measured ones, and the cart at rest or moving slowly either way; the best is kept.
    /// Returns whether any window improved.
    fn reseed(&mut self) -> bool {
        let Some(plant) = self.plant(&self.x) else { return false };
        let this = &*self;
        let found: Vec<Option<(f64, f64)>> = (0..this.windows.len())
            .into_par_iter()
            .map(|w| {
                let win = this.windows[w];
                let log = &this.logs[win.log];
                let h = log.period.seconds();
                let (vx, va) = (this.x[NG + 2 * w], this.x[NG + 2 * w + 1]);
                let (gx, ga) = (velocity_guess(&log.x, win.start, h), velocity_guess(&log.alpha, win.start, h));
                let start = WindowProblem { problem: this, plant: &plant, w, v: DVector::from_vec(vec![vx, va]) };
                let now = start.residuals_at(&start.v).norm_squared();
                let mut best: Option<(f64, f64, f64)> = None;
                for cx in [vx, -vx, gx, 0.0, 3e-3, -3e-3, 1e-2, -1e-2] {
                    for ca in [va, ga] {
                        let p = WindowProblem { v: DVector::from_vec(vec![cx, ca]), ..start };
                        let (solved, report) = LevenbergMarquardt::new().with_patience(100).minimize(p);
                        let o = 2.0 * report.objective_function;
                        if o.is_finite() && best.is_none_or(|(b, _, _)| o < b) {
                            best = Some((o, solved.v[0], solved.v[1]));
                        }
                    }
                }
                // Better by more than round-off: a new basin, not the same one re-found.
                best.filter(|(o, _, _)| *o < now * (1.0 - 1e-6)).map(|(_, a, b)| (a, b))
            })
            .collect();
        let mut changed = false;
        for (w, v) in found.into_iter().enumerate() {
            if let Some((a, b)) = v {
                self.x[NG + 2 * w] = a;
                self.x[NG + 2 * w + 1] = b;
                changed = true;
            }
        }
        changed
    }
}

impl LeastSquaresProblem<f64, Dyn, Dyn> for Problem<'_> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;

    fn set_params(&mut self, x: &DVector<f64>) {
        self.x.copy_from(x);
    }

    fn params(&self) -> DVector<f64> {
        self.x.clone()
    }

    fn residuals(&self) -> Option<DVector<f64>> {
        self.residuals_at(&self.x)
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        let plant = self.plant(&self.x)?;
        windowed_jacobian(
            &self.x,
            NG,
            2,
            &self.spans(),
            |x| self.residuals_at(x),
            |x, w, out| self.window_residuals(x, &plant, w, out),
        )
    }
}

/// The forward-difference Jacobian at `x` of an output-error problem over windows: `ng` global
/// parameters, which move every row (`all`: every residual), then `per_window` of each window's
/// own (its initial velocities), which move only its rows, `spans[w]` = (first row, rows)
/// (`window`: window `w`'s residuals into a slice). The single pendulum's fit and the upper
/// link's ([`upper`]).
fn windowed_jacobian(
    x: &DVector<f64>,
    ng: usize,
    per_window: usize,
    spans: &[(usize, usize)],
    all: impl Fn(&DVector<f64>) -> Option<DVector<f64>> + Sync,
    window: impl Fn(&DVector<f64>, usize, &mut [f64]) + Sync,
) -> Option<DMatrix<f64>> {
    let base = all(x)?;
    let mut j = DMatrix::zeros(base.len(), x.len());
    let step_of = |v: f64| 1e-6 * v.abs().max(1e-3);
    let cols: Vec<Option<DVector<f64>>> = (0..ng)
        .into_par_iter()
        .map(|i| {
            let mut xp = x.clone();
            let hstep = step_of(x[i]);
            xp[i] += hstep;
            all(&xp).map(|r| (r - &base) / hstep)
        })
        .collect();
    for (i, c) in cols.into_iter().enumerate() {
        j.set_column(i, &c?);
    }
    let blocks: Vec<(usize, usize, Vec<f64>)> = (0..spans.len() * per_window)
        .into_par_iter()
        .map(|wv| {
            let (w, col) = (wv / per_window, ng + wv);
            let (o, rows) = spans[w];
            let mut xp = x.clone();
            let hstep = step_of(x[col]);
            xp[col] += hstep;
            let mut out = vec![0.0; rows];
            window(&xp, w, &mut out);
            let d: Vec<f64> = out.iter().zip(base.rows(o, rows).iter()).map(|(a, b)| (a - b) / hstep).collect();
            (col, o, d)
        })
        .collect();
    for (col, o, d) in blocks {
        for (r, v) in d.into_iter().enumerate() {
            j[(o + r, col)] = v;
        }
    }
    Some(j)
}

/// The initial velocities of a window from the measured positions (a central difference over
/// two samples each side).
fn velocity_guess(v: &[f64], k: usize, h: f64) -> f64 {
    let lo = k.saturating_sub(2);
    let hi = (k + 2).min(v.len() - 1);
    if hi > lo { (v[hi] - v[lo]) / ((hi - lo) as f64 * h) } else { 0.0 }
}

/// The result of a fit.
#[derive(Debug, Clone, PartialEq)]
pub struct Identified {
    /// The plant realising the groups.
    pub params: Params,
    /// The offsets.
    pub offsets: Offsets,
    /// Each group with its standard error.
    pub groups: Vec<(&'static str, Estimate)>,
    /// RMS residual: cart (m) and pendulum (rad).
    pub residual_rms: [f64; 2],
    /// Groups the data did not determine (relative error above the bound).
    pub undetermined: Vec<&'static str>,
    /// Samples fitted.
    pub samples: u64,
    /// The solver's iterations (residual evaluations).
    pub evaluations: usize,
}

/// The experiment that determines a group (for the message when it is missing).
pub fn experiment_for(group: &str) -> &'static str {
    match group {
        "lp" | "beta" | "pivot_friction" | "alpha_offset" => {
            "a free swing of the pendulum (sip excite, its pump and hold: --swing-seconds)"
        }
        _ => "a cart excitation with the pendulum hanging (sip excite: --cart-seconds)",
    }
}

/// The groups a plant file must have determined to be written. The pivot's damping `beta` is
/// not among them: it barely changes a balance and a short free swing may not pin it (the
/// prior's `B_p` is kept, and trained over +-50 %, when it is not determined).
pub const ESSENTIAL: [&str; 4] = ["lp", "rho", "accel_per_volt", "damping"];

/// Fit the groups to `logs`, starting from `prior` (the paper's plant, or the last fit).
pub fn fit(logs: &[RigLog], prior: &Params, cfg: &FitConfig) -> Result<Identified, Error> {
    if logs.is_empty() {
        return Err(Error::config("--log", "give at least one log"));
    }
    if let Some(l) = logs.iter().find(|l| l.alpha2.is_some()) {
        return Err(Error::config(
            l.path.clone(),
            "a double pendulum's log (alpha1 and alpha2): fit the cart and the lower link from a log with the upper \
             link removed, then the upper link with sip identify --double",
        ));
    }
    if !(4..=500).contains(&cfg.window) {
        return Err(Error::config("window", "must be 4 to 500 samples"));
    }
    let period = logs[0].period;
    if let Some(l) = logs.iter().find(|l| !l.period.agrees(period)) {
        return Err(Error::config(
            l.path.clone(),
            format!("recorded at {}, where {} was recorded at {period}: fit logs of one rate", l.period, logs[0].path),
        ));
    }
    let mut windows = Vec::new();
    let mut x0 = Vec::new();
    for (li, l) in logs.iter().enumerate() {
        let h = l.period.seconds();
        let mut start = cfg.delay_samples.max(2);
        while start + cfg.window <= l.len() {
            windows.push(Window { log: li, start, len: cfg.window });
            x0.push(velocity_guess(&l.x, start, h));
            x0.push(velocity_guess(&l.alpha, start, h));
            start += cfg.window - 1;
        }
    }
    let g0 = Groups::of(prior, &Offsets::default());
    // Output error has local minima: the fit starts from the prior and, unless that start
    // already fits to the encoders' resolution, from pendulums a third shorter and longer (the
    // pendulum's frequency is what a wrong start gets most wrong), and keeps the best.
    let rows: usize = windows.iter().map(|w| 2 * (w.len - 1)).sum();
    let good_enough = GOOD_FIT * rows as f64 / 24.0;
    let mut best: Option<(f64, Problem<'_>)> = None;
    let mut evaluations = 0;
    for lp_factor in START_LP_FACTORS {
        let mut x = vec![
            (g0.lp * lp_factor).ln(),
            g0.rho.ln(),
            g0.accel_per_volt.ln(),
            g0.damping.ln(),
            g0.beta.max(1e-6).ln(),
            0.3,
            0.05,
            0.0,
            0.0,
        ];
        x.extend_from_slice(&x0);
        let start = Problem {
            logs,
            windows: windows.clone(),
            prior: *prior,
            cfg: *cfg,
            x: DVector::from_vec(x),
            pivot_friction: true,
        };
        let (mut problem, report) = solver().minimize(start);
        evaluations += report.number_of_evaluations;
        let mut objective = report.objective_function;
        if !objective.is_finite() {
            continue;
        }
        // Windows stuck in a basin of their own: re-seed them and solve again while that helps
        // (a fit already at the encoders' resolution has none worth the solves).
        for _ in 0..RESEED_ROUNDS {
            if objective <= good_enough {
                break;
            }
            let mut seeded = problem.clone();
            if !seeded.reseed() {
                break;
            }
            let (solved, report) = solver().minimize(seeded);
            evaluations += report.number_of_evaluations;
            if !(report.objective_function.is_finite() && report.objective_function < objective * (1.0 - 1e-9)) {
                break;
            }
            objective = report.objective_function;
            problem = solved;
        }
        if best.as_ref().is_none_or(|(o, _)| objective < *o) {
            best = Some((objective, problem));
        }
        if objective <= good_enough {
            break;
        }
    }
    let Some((objective, mut problem)) = best else {
        return Err(Error::config("--log", "the fit diverged from every start"));
    };
    // The pivot's Coulomb friction only where the data ask for it: it trades off against the
    // viscous damping `beta` over a swing's decay (in the bring-up study a plant without pivot
    // friction got 0.001 m/s^2 of it and its `beta` 8 % low). The fit without it is kept unless
    // the friction lowers the sum of squares by more than a likelihood-ratio test at 0.1 %
    // allows one parameter by chance (chi-square of one degree of freedom above 10.83, in units
    // of the residual variance times the residuals' correlation time: quantised readings are
    // correlated along a window, and counted as independent they made the test keep a friction
    // that was not there on five of the study's 20 frictionless plants).
    if problem.x[6] != 0.0 {
        let inflation = problem.residuals().map_or(1.0, |r| correlation_inflation(&problem, &r));
        let mut without = problem.clone();
        without.pivot_friction = false;
        without.x[6] = 0.0;
        let (solved, report) = solver().minimize(without);
        evaluations += report.number_of_evaluations;
        let dof = rows.saturating_sub(problem.x.len()).max(1) as f64;
        let variance = 2.0 * objective / dof;
        let gain = 2.0 * (report.objective_function - objective) / variance / inflation;
        if report.objective_function.is_finite() && gain <= PIVOT_FRICTION_CHI2 {
            problem = solved;
        }
    }
    let r = problem.residuals().ok_or_else(|| Error::config("--log", "the fit diverged"))?;
    let mut j = problem.jacobian().ok_or_else(|| Error::config("--log", "the fit diverged"))?;
    // The friction columns in the groups' own units (the square's derivative vanishes at 0,
    // which would make a frictionless fit look undetermined).
    // Without pivot friction in the model, its column is the model's with it, at 0: its
    // standard error then says how well the logs pin the friction at none.
    let full = Problem { pivot_friction: true, ..problem.clone() };
    for i in [5, 6] {
        let g = problem.x[i] * problem.x[i];
        let d = (1e-3 * g).max(1e-4);
        let mut xp = problem.x.clone();
        xp[i] = (g + d).sqrt();
        let rp = full.residuals_at(&xp).ok_or_else(|| Error::config("--log", "the fit diverged"))?;
        j.set_column(i, &((rp - &r) / d));
    }
    let (m, n) = (r.len(), problem.x.len());
    let dof = (m.saturating_sub(n)).max(1) as f64;
    // The residual variance, inflated by the residuals' serial correlation: the count of
    // independent residuals is theirs over `tau` (the standard errors of independent ones would
    // be `sqrt(tau)` too small).
    let s2 = r.norm_squared() / dof * correlation_inflation(&problem, &r);
    let jtj = j.transpose() * &j;
    let cov = match jtj.clone().try_inverse() {
        Some(inv) => inv * s2,
        // Rank-deficient: the directions the data do not see get an infinite variance below.
        None => {
            jtj.pseudo_inverse(1e-12).map(|p| p * s2).unwrap_or_else(|_| DMatrix::from_element(n, n, f64::INFINITY))
        }
    };
    let g = problem.groups(&problem.x);
    let vals = g.to_array();
    let mut groups = Vec::new();
    let mut undetermined = Vec::new();
    for (i, (name, _)) in GROUPS.iter().enumerate() {
        let var = cov[(i, i)].max(0.0);
        // Log-scaled groups: se(g) = g se(ln g); squares: se(u^2) = 2 |u| se(u).
        let seen = j.column(i).norm() > 0.0;
        let se = match i {
            0..=4 => vals[i] * var.sqrt(),
            _ => var.sqrt(),
        };
        let se = if se.is_finite() && seen { se } else { f64::INFINITY };
        let determined = match i {
            0..=4 => se <= cfg.max_relative_error * vals[i].abs(),
            // Friction: determined to a tenth of a volt's worth of force, or to 10 %.
            5 => se <= (0.1 * g.accel_per_volt).max(cfg.max_relative_error * vals[i]),
            6 => se <= 0.02 * 9.8 * 0.01 + cfg.max_relative_error * vals[i],
            7 => se <= 1e-3,
            _ => se <= 0.02,
        };
        if !determined {
            undetermined.push(*name);
        }
        groups.push((*name, Estimate { value: vals[i], std_error: se }));
    }
    // A group the data did not determine keeps the prior's value (beta, the frictions).
    let mut g = g;
    for name in &undetermined {
        match *name {
            "beta" => g.beta = g0.beta,
            "cart_friction" => g.cart_friction = g0.cart_friction,
            "pivot_friction" => g.pivot_friction = g0.pivot_friction,
            _ => {}
        }
    }
    let (params, offsets) = g.realise(prior)?;
    let samples = problem.windows.iter().map(|w| w.len as u64).sum();
    let (mut sx, mut sa) = (0.0, 0.0);
    for pair in r.as_slice().chunks_exact(2) {
        sx += pair[0] * pair[0];
        sa += pair[1] * pair[1];
    }
    let half = (m / 2).max(1) as f64;
    let residual_rms = [(sx / half).sqrt() * cfg.sigma_x_m, (sa / half).sqrt() * cfg.sigma_alpha_rad];
    Ok(Identified { params, offsets, groups, residual_rms, undetermined, samples, evaluations })
}

impl Identified {
    /// The plant file of the fit (`logs` named in it); an error when an [`ESSENTIAL`] group is
    /// not determined, naming it and the experiment that would determine it.
    pub fn plant_file(&self, logs: &[String]) -> Result<PlantFile, Error> {
        let missing: Vec<&str> = self.undetermined.iter().copied().filter(|g| ESSENTIAL.contains(g)).collect();
        if !missing.is_empty() {
            let why: Vec<String> = missing.iter().map(|g| format!("{g} (from {})", experiment_for(g))).collect();
            return Err(Error::Undetermined(format!("the logs do not determine {}", why.join("; "))));
        }
        let rel = |name: &str| {
            self.groups.iter().find(|(n, _)| *n == name).map(|(_, e)| e.std_error / e.value.abs().max(1e-12))
        };
        let mut relative_std_error = BTreeMap::new();
        // Each parameter the fit set, with the relative error of the group that sets it.
        for (param, group) in
            [("lp", "lp"), ("mp", "rho"), ("rm", "accel_per_volt"), ("beq", "damping"), ("bp", "beta")]
        {
            if let Some(r) = rel(group) {
                // An undetermined group's parameter is trained over the widest range.
                let r = if self.undetermined.contains(&group) { f64::INFINITY } else { r };
                relative_std_error.insert(param.to_string(), r.min(1.0));
            }
        }
        let mut p = PlantFile::new(self.params, self.offsets);
        p.fit = Some(Fit {
            logs: logs.to_vec(),
            samples: self.samples,
            estimates: self.groups.iter().map(|(n, e)| (n.to_string(), *e)).collect(),
            residual_rms: self.residual_rms,
            undetermined: self.undetermined.iter().map(|s| s.to_string()).collect(),
            relative_std_error,
        });
        Ok(p)
    }
}

/// Measured against simulated, window by window, for the figure: `(t, x, x_sim, alpha,
/// alpha_sim)` per sample of the first log.
pub fn compare(log: &RigLog, params: &Params, offsets: &Offsets, window: usize, delay: usize) -> Vec<[f64; 5]> {
    let c = params.coefficients();
    let h = log.period.seconds();
    let mut out = Vec::with_capacity(log.len());
    let mut start = delay.max(2);
    while start + window <= log.len() {
        let mut s = State::new(
            log.x[start],
            log.alpha[start] - offsets.alpha_rad,
            velocity_guess(&log.x, start, h),
            velocity_guess(&log.alpha, start, h),
        );
        for k in start..start + window - 1 {
            let v = if k >= delay { log.volts[k - delay] } else { 0.0 };
            s = step(&c, Integrator::SemiImplicitEuler, h, s, (v + offsets.volts).clamp(-10.0, 10.0), 0.0);
            out.push([(k + 1) as f64 * h, log.x[k + 1], s.x, log.alpha[k + 1], s.alpha + offsets.alpha_rad]);
        }
        start += window - 1;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A log of `truth` under the experiments, simulated as the device does it: the answer to
    /// sample k in force over period k + 1, positions quantised to encoder counts.
    pub(crate) fn simulated_log(truth: &Params, o: &Offsets, seconds: f64) -> RigLog {
        use crate::identify::excite::{Excite, ExciteConfig};
        use sip_control::Controller;
        let h = 0.02;
        let n = (seconds / h) as usize;
        let cfg = ExciteConfig { cart_s: seconds / 2.0, swing_s: seconds / 2.0, ..ExciteConfig::default() };
        let mut ex = Excite::new(cfg);
        let c = truth.coefficients();
        let mut s = State::new(0.0, core::f64::consts::PI, 0.0, 0.0);
        let (mut xs, mut als, mut vs) = (Vec::new(), Vec::new(), Vec::new());
        let q = |v: f64, r: f64| (v / r).round() * r;
        let (rx, ra) = (22.7485e-6, 2.0 * core::f64::consts::PI / 4096.0);
        let mut applied = 0.0;
        let (mut px, mut pa) = (0.0, core::f64::consts::PI + o.alpha_rad);
        for _ in 0..n {
            let (mx, ma) = (q(s.x, rx), q(s.alpha + o.alpha_rad, ra));
            let obs = [mx, ma, (mx - px) / h, (ma - pa) / h];
            (px, pa) = (mx, ma);
            let cmd = ex.control(&obs).clamp(-10.0, 10.0);
            xs.push(mx);
            als.push(ma);
            vs.push(cmd);
            s = step(&c, Integrator::SemiImplicitEuler, h, s, (applied + o.volts).clamp(-10.0, 10.0), 0.0);
            applied = cmd;
        }
        RigLog {
            path: "simulated".into(),
            period: sip_dynamics::SamplePeriod::PAPER,
            x: xs,
            alpha: als,
            alpha2: None,
            volts: vs,
        }
    }

    #[test]
    fn the_fit_recovers_a_simulated_plant() {
        let truth = Params { lp: 0.28, mp: 0.2, m: 0.7, beq: 4.8, rm: 2.9, bp: 0.003, fc: 0.6, ..Params::default() };
        recovers(truth, Offsets { alpha_rad: 0.01, volts: 0.15 });
        // Motor constants, rotor and friction all off the prior (a plant of the bring-up study).
        let truth = Params {
            bp: 0.0018735,
            beq: 6.5257,
            jm: 4.5172e-7,
            kt: 0.0089987,
            km: 0.0089987,
            lp: 0.28167,
            m: 0.93743,
            mp: 0.22303,
            rm: 2.8365,
            fc: 0.08699,
            ..Params::default()
        };
        recovers(truth, Offsets { alpha_rad: -0.016464, volts: 0.20146 });
        // A long pendulum on a cart with 1 N of friction (plant 7 of the bring-up study): the
        // pump levels off below its target, and the pivot's damping comes from the free swing
        // after the pump's share of the time.
        let truth = Params {
            bp: 0.0019253,
            beq: 5.4073,
            jm: 5.0281e-7,
            kt: 0.0077334,
            km: 0.0077334,
            lp: 0.38380,
            m: 0.96234,
            mp: 0.27972,
            rm: 2.1822,
            fc: 0.98604,
            ..Params::default()
        };
        recovers(truth, Offsets { alpha_rad: 0.0027156, volts: -0.024521 });
        // With Coulomb friction at the pivot (0.014 m/s^2 of the group): the likelihood-ratio
        // test keeps it, and it is recovered beside `beta`.
        let truth = Params {
            lp: 0.28,
            mp: 0.2,
            m: 0.7,
            beq: 4.8,
            rm: 2.9,
            bp: 0.003,
            fc: 0.6,
            tc: 0.0008,
            ..Params::default()
        };
        recovers(truth, Offsets { alpha_rad: -0.005, volts: 0.05 });
    }

    fn recovers(truth: Params, o: Offsets) {
        let log = simulated_log(&truth, &o, 40.0);
        let r = fit(&[log], &Params::default(), &FitConfig::default()).unwrap();
        let want = Groups::of(&truth, &o).to_array();
        for ((name, e), w) in r.groups.iter().zip(want) {
            eprintln!("{name}: {} +- {} (true {w})", e.value, e.std_error);
        }
        for ((name, e), w) in r.groups.iter().zip(want) {
            let tol = match *name {
                "alpha_offset" => 0.1f64.to_radians(),
                "bias" => 0.05,
                "pivot_friction" => (0.1 * w).max(0.002),
                _ => 0.05 * w.abs(),
            };
            assert!((e.value - w).abs() <= tol, "{name}: {} against {w}", e.value);
            // A plant without pivot friction is fitted without it: the likelihood-ratio test,
            // with the residuals' correlation counted, finds no need for it (counted as
            // independent, the first plant's statistic was 36, above the 10.83 of 0.1 %).
            if *name == "pivot_friction" && w == 0.0 {
                assert_eq!(e.value, 0.0, "a pivot friction the plant does not have");
            }
        }
    }

    #[test]
    fn groups_realise_a_plant_with_the_same_groups() {
        let truth = Params {
            lp: 0.17,
            mp: 0.127,
            m: 0.57,
            beq: 4.3,
            rm: 2.9,
            bp: 0.003,
            fc: 0.5,
            tc: 0.001,
            ..Params::default()
        };
        let o = Offsets { alpha_rad: 0.01, volts: 0.2 };
        let g = Groups::of(&truth, &o);
        let (p, o2) = g.realise(&Params::default()).unwrap();
        let g2 = Groups::of(&p, &o2);
        for (a, b) in g.to_array().iter().zip(g2.to_array()) {
            assert!((a - b).abs() <= 1e-12 * a.abs().max(1e-9), "{a} {b}");
        }
        // Same groups, same trajectories: the two plants are one to any experiment.
        let (c1, c2) = (truth.coefficients(), p.coefficients());
        let mut s1 = State::new(0.01, 3.0, 0.1, -0.5);
        let mut s2 = s1;
        for k in 0..500 {
            let v = 3.0 * libm::sin(0.1 * k as f64);
            s1 = step(&c1, Integrator::SemiImplicitEuler, 0.02, s1, v, 0.0);
            s2 = step(&c2, Integrator::SemiImplicitEuler, 0.02, s2, v, 0.0);
        }
        for (a, b) in s1.to_array().iter().zip(s2.to_array()) {
            assert!((a - b).abs() < 1e-9, "{s1:?} {s2:?}");
        }
    }
}
