//! The double pendulum's joint and upper link from a rig's logs (`sip identify --double`).
//!
//! The cart, the motor and the lower link come from a plant file the single pendulum's fit
//! wrote with the upper link removed ([`super::fit`]); with the upper link mounted, logs of
//! `sip excite --double` then determine what the upper link adds (a balance's log, `sip deploy
//! --double --log`, reads as well but does not: near upright the links barely move, and what
//! they do an unstable simulation over a window cannot follow).
//!
//! In the double pendulum's equations of motion (docs/double.md) the joint and the upper link
//! enter through the mass carried at the joint `M_j + M_2` (in `m_t`, `h_1` and `I_1`), the
//! upper link's first moment `M_2 l_2` (`h_2`, `k_12`), its inertia `4/3 M_2 l_2^2` about the
//! joint, and the joint's viscous and Coulomb friction `B_2`, `tau_c2`: with the lower link and
//! the joint's position `L_1` known, `M_j`, `M_2`, `l_2`, `B_2` and `tau_c2` are fitted (`M_j`
//! and the frictions as squares, each free to be 0 with no bound for the solver to stop
//! against). Masses come out in the scale of the lower link's file (the single pendulum's
//! fit fixes it by the paper's translating mass). Where the joint block stayed on the lower
//! link when the upper link came off, the single pendulum's fit has it in its lower link
//! already, and `M_j` comes out near 0: either way the plant's motions are the rig's.
//!
//! The method is the single pendulum's: output error over windows of the logs, each window
//! simulated from its measured positions with its initial velocities (three: the cart's and
//! both links') fitted with the globals by Levenberg-Marquardt, from the prior's upper link and
//! from links a third shorter and half again as long. Then the pivot's damping and Coulomb
//! friction are refitted with the rest, and kept where a likelihood-ratio test says the logs
//! ask for it (the single pendulum's fit can trade its pivot's friction off against its
//! damping); each Coulomb friction is kept only where a likelihood-ratio test asks for it;
//! standard errors come from the Jacobian at the optimum. The residuals are the three
//! encoders' (cart, pivot, and joint: the upper link's angle relative to the lower), each over
//! one count. All of it is in [`UPPER_GROUPS`].

use super::{
    FAR, FitConfig, GOOD_FIT, PIVOT_FRICTION_CHI2, RigLog, START_LP_FACTORS, Window, bound_far, inflation, solver,
    split_rows, velocity_guess, window_spans, windowed_jacobian,
};
use crate::Error;
use crate::plant::{Estimate, Fit, Offsets, PlantFile};
use levenberg_marquardt::LeastSquaresProblem;
use nalgebra::{DMatrix, DVector, Dyn, Owned};
use rayon::prelude::*;
use sip_dynamics::Integrator;
use sip_dynamics::dip::{DipParams, DipState, UpperLink, dip_step};
use std::collections::BTreeMap;

/// The fitted quantities of the joint and the upper link, in the fit's order, with their units.
pub const UPPER_GROUPS: [(&str, &str); 7] = [
    ("joint_mass", "kg: M_j, the joint's own mass at L_1"),
    ("m2", "kg: M_2, the upper link's mass"),
    ("l2", "m: l_2, joint to the upper link's centre of mass"),
    ("b2", "N m s/rad: B_2, the joint's viscous damping"),
    ("tc2", "N m: tau_c2, the joint's Coulomb friction"),
    ("bp", "N m s/rad: B_p, the pivot's viscous damping, refitted"),
    ("tc", "N m: tau_c, the pivot's Coulomb friction, refitted"),
];

/// The quantities a plant file of the upper link must have determined to be written.
pub const UPPER_ESSENTIAL: [&str; 3] = ["joint_mass", "m2", "l2"];

/// Globals in the parameter vector: `u` with `M_j = u^2`, ln M_2, ln l_2, ln B_2, `u` with
/// `tau_c2 = u^2`, ln B_p, and `u` with `tau_c = u^2`.
const NG: usize = 7;

/// The likelihood-ratio test's threshold for refitting the pivot's damping and friction:
/// chi-square of two degrees of freedom at 0.1 %.
const PIVOT_REFIT_CHI2: f64 = 13.82;

/// The Coulomb frictions' places in the parameter vector: the joint's, the pivot's.
const FRICTION: [usize; 2] = [4, 6];

/// The parameters fitted as squares (each may be 0): the joint's mass and the frictions.
const SQUARES: [usize; 3] = [0, 4, 6];

/// Residuals per sample: the cart, the pivot, the joint.
const CHANNELS: usize = 3;

#[derive(Clone)]
struct Problem<'a> {
    logs: &'a [RigLog],
    windows: Vec<Window>,
    /// The cart and the lower link, and the joint's position (`L_1`), held.
    prior: DipParams,
    offsets: Offsets,
    cfg: FitConfig,
    x: DVector<f64>,
    /// Whether the joint's and the pivot's Coulomb frictions are in the model.
    friction: [bool; 2],
    /// Whether the pivot's damping and friction are fitted (else the prior's, whatever `x[5]`
    /// and `x[6]`).
    pivot: bool,
}

impl Problem<'_> {
    /// The double pendulum at `x`; `None` where none realises it.
    fn plant(&self, x: &DVector<f64>) -> Option<DipParams> {
        let m2 = x[1].exp();
        let u = UpperLink {
            joint_mass: x[0] * x[0],
            m2,
            l2: x[2].exp(),
            b2: x[3].exp(),
            tc2: if self.friction[0] { x[4] * x[4] } else { 0.0 },
            ..self.prior.upper
        };
        let ip02 = match self.pivot {
            true => sip_dynamics::Params {
                bp: x[5].exp(),
                tc: if self.friction[1] { x[6] * x[6] } else { 0.0 },
                ..self.prior.ip02
            },
            false => self.prior.ip02,
        };
        let d = DipParams { ip02, upper: u };
        d.validate().ok().map(|_| d)
    }

    fn rows(&self) -> usize {
        self.windows.iter().map(|w| CHANNELS * (w.len - 1)).sum()
    }

    /// Window `w`'s residuals under `upper` and its initial velocities in `x`.
    fn window_residuals(&self, x: &DVector<f64>, plant: &DipParams, w: usize, out: &mut [f64]) {
        let win = self.windows[w];
        let log = &self.logs[win.log];
        let a2 = log.alpha2.as_deref().unwrap_or(&log.alpha);
        let c = plant.coefficients();
        let o = &self.offsets;
        let h = log.period.seconds();
        let k0 = win.start;
        let v0 = NG + CHANNELS * w;
        let mut s = DipState {
            x: log.x[k0],
            alpha1: log.alpha[k0] - o.alpha_rad,
            alpha2: a2[k0] - o.alpha_rad,
            x_dot: x[v0],
            alpha1_dot: x[v0 + 1],
            alpha2_dot: x[v0 + 2],
        };
        let d = self.cfg.delay_samples;
        let (sx, sa) = (self.cfg.sigma_x_m, self.cfg.sigma_alpha_rad);
        for (i, k) in (k0..k0 + win.len - 1).enumerate() {
            let v = if k >= d { log.volts[k - d] } else { 0.0 };
            s = dip_step(&c, Integrator::SemiImplicitEuler, h, s, (v + o.volts).clamp(-10.0, 10.0), 0.0);
            let r = &mut out[CHANNELS * i..CHANNELS * (i + 1)];
            r[0] = (s.x - log.x[k + 1]) / sx;
            r[1] = (s.alpha1 + o.alpha_rad - log.alpha[k + 1]) / sa;
            r[2] = ((s.alpha2 - s.alpha1) - (a2[k + 1] - log.alpha[k + 1])) / sa;
        }
        bound_far(out);
    }

    fn residuals_at(&self, x: &DVector<f64>) -> DVector<f64> {
        let Some(plant) = self.plant(x) else {
            return DVector::from_element(self.rows(), FAR);
        };
        let mut r = vec![0.0; self.rows()];
        split_rows(&mut r, &self.spans())
            .into_par_iter()
            .enumerate()
            .for_each(|(w, out)| self.window_residuals(x, &plant, w, out));
        DVector::from_vec(r)
    }

    /// The residuals' serial correlation time (see [`inflation`]).
    fn inflation(&self, r: &DVector<f64>) -> f64 {
        let rows: Vec<&[f64]> = self.spans().into_iter().map(|(o, n)| &r.as_slice()[o..o + n]).collect();
        inflation(&rows, CHANNELS)
    }

    /// Each window's rows of the residuals: (first row, rows).
    fn spans(&self) -> Vec<(usize, usize)> {
        window_spans(&self.windows, CHANNELS)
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
        Some(self.residuals_at(&self.x))
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        let plant = self.plant(&self.x)?;
        windowed_jacobian(
            &self.x,
            NG,
            CHANNELS,
            &self.spans(),
            |x| Some(self.residuals_at(x)),
            |x, w, out| self.window_residuals(x, &plant, w, out),
        )
    }
}

/// The result of the upper link's fit.
#[derive(Debug, Clone, PartialEq)]
pub struct UpperIdentified {
    /// The double pendulum: the prior's cart and lower link, the fitted joint and upper link.
    pub params: DipParams,
    /// Each of [`UPPER_GROUPS`] with its standard error (the pivot's two only where they were
    /// refitted).
    pub estimates: Vec<(&'static str, Estimate)>,
    /// RMS residual: cart (m), pivot (rad), joint (rad).
    pub residual_rms: [f64; 3],
    /// What the data did not determine (kept at the prior's value).
    pub undetermined: Vec<&'static str>,
    /// Whether the pivot's damping and friction were refitted (else the prior's are kept: the
    /// refit did not lower the sum of squares by more than chance, or did not pin both).
    pub pivot_refit: bool,
    /// Samples fitted.
    pub samples: u64,
    /// The solver's residual evaluations.
    pub evaluations: usize,
}

/// Fit the joint and the upper link to double-pendulum `logs`, the cart and the lower link (and
/// the joint's position `L_1`, and the offsets) held at `prior`'s; `prior`'s upper link is the
/// fit's start.
pub fn fit_upper(
    logs: &[RigLog],
    prior: &DipParams,
    offsets: &Offsets,
    cfg: &FitConfig,
) -> Result<UpperIdentified, Error> {
    if logs.is_empty() {
        return Err(Error::config("--log", "give at least one log"));
    }
    if let Some(l) = logs.iter().find(|l| l.alpha2.is_none()) {
        return Err(Error::config(
            l.path.clone(),
            "a single pendulum's log (no alpha1 and alpha2 columns): the upper link's fit needs the double pendulum's \
             (sip excite --double)",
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
    prior.validate().map_err(|e| Error::config("--prior", e.to_string()))?;
    let mut windows = Vec::new();
    let mut v0 = Vec::new();
    for (li, l) in logs.iter().enumerate() {
        let h = l.period.seconds();
        let a2 = l.alpha2.as_deref().unwrap_or(&l.alpha);
        let mut start = cfg.delay_samples.max(2);
        while start + cfg.window <= l.len() {
            windows.push(Window { log: li, start, len: cfg.window });
            v0.extend([
                velocity_guess(&l.x, start, h),
                velocity_guess(&l.alpha, start, h),
                velocity_guess(a2, start, h),
            ]);
            start += cfg.window - 1;
        }
    }
    if windows.is_empty() {
        return Err(Error::config("--log", format!("no log has a window of {} samples", cfg.window)));
    }
    let rows: usize = windows.iter().map(|w| CHANNELS * (w.len - 1)).sum();
    // At the three encoders' resolution, as the single pendulum's fit reads it.
    let good_enough = GOOD_FIT * rows as f64 / 24.0;
    let u0 = prior.upper;
    let mut best: Option<(f64, Problem<'_>)> = None;
    let mut evaluations = 0;
    for factor in START_LP_FACTORS {
        let mut x = vec![
            u0.joint_mass.max(1e-3).sqrt(),
            u0.m2.ln(),
            (u0.l2 * factor).ln(),
            u0.b2.max(1e-5).ln(),
            0.02,
            prior.ip02.bp.max(1e-5).ln(),
            prior.ip02.tc.max(1e-4).sqrt(),
        ];
        x.extend_from_slice(&v0);
        let start = Problem {
            logs,
            windows: windows.clone(),
            prior: *prior,
            offsets: *offsets,
            cfg: *cfg,
            x: DVector::from_vec(x),
            friction: [true; 2],
            pivot: false,
        };
        let (problem, report) = solver().minimize(start);
        evaluations += report.number_of_evaluations;
        let objective = report.objective_function;
        if !objective.is_finite() {
            continue;
        }
        if best.as_ref().is_none_or(|(o, _)| objective < *o) {
            best = Some((objective, problem));
        }
        if objective <= good_enough {
            break;
        }
    }
    let Some((objective, problem)) = best else {
        return Err(Error::config("--log", "the fit diverged from every start"));
    };
    // The joint's Coulomb friction only where the data ask for it, as the single pendulum's
    // pivot's (`super::fit`): it trades off against the viscous damping over a swing's decay.
    let (problem, objective) = without_friction_if_by_chance(problem, objective, 0, rows, &mut evaluations);
    // Then the pivot's damping and friction, from the upper link's fit: the lower link's file
    // holds the single pendulum's, which the swing of both links may correct (that fit trades
    // the pivot's friction off against its damping: on a heavy lower link it found a friction
    // the rig did not have). Kept where it lowers the sum of squares by more than two
    // parameters would by chance (chi-square of two degrees of freedom at 0.1 %, in units of
    // the residual variance times the residuals' correlation time), then its friction tested
    // as the joint's, and kept only where the refit pins both (else the prior's pivot stays).
    let r = problem.residuals_at(&problem.x);
    let tau = problem.inflation(&r);
    let (freed, report) = solver().minimize(Problem { pivot: true, ..problem.clone() });
    evaluations += report.number_of_evaluations;
    let dof = rows.saturating_sub(problem.x.len()).max(1) as f64;
    let gain = 2.0 * (objective - report.objective_function) / (2.0 * objective / dof) / tau;
    if report.objective_function.is_finite() && gain > PIVOT_REFIT_CHI2 {
        let (freed, _) = without_friction_if_by_chance(freed, report.objective_function, 1, rows, &mut evaluations);
        let refit = summarise(&freed, prior, cfg, evaluations)?;
        if !refit.undetermined.iter().any(|n| matches!(*n, "bp" | "tc")) {
            return Ok(refit);
        }
    }
    summarise(&problem, prior, cfg, evaluations)
}

/// `problem` without Coulomb friction `k` (the joint's 0, the pivot's 1) unless that friction
/// lowers the sum of squares (`objective` with it) by more than a likelihood-ratio test at 0.1 %
/// allows one parameter by chance (chi-square 10.83 in units of the residual variance times the
/// residuals' correlation time); with the objective of the one kept.
fn without_friction_if_by_chance<'a>(
    problem: Problem<'a>,
    objective: f64,
    k: usize,
    rows: usize,
    evaluations: &mut usize,
) -> (Problem<'a>, f64) {
    let r = problem.residuals_at(&problem.x);
    let tau = problem.inflation(&r);
    let mut without = problem.clone();
    without.friction[k] = false;
    without.x[FRICTION[k]] = 0.0;
    let (solved, report) = solver().minimize(without);
    *evaluations += report.number_of_evaluations;
    let dof = rows.saturating_sub(problem.x.len()).max(1) as f64;
    let variance = 2.0 * objective / dof;
    let gain = 2.0 * (report.objective_function - objective) / variance / tau;
    if report.objective_function.is_finite() && gain <= PIVOT_FRICTION_CHI2 {
        (solved, report.objective_function)
    } else {
        (problem, objective)
    }
}

/// The fit at `problem`'s optimum: the plant, each quantity's standard error, what is not
/// determined (kept at `prior`'s), the residuals.
fn summarise(
    problem: &Problem<'_>,
    prior: &DipParams,
    cfg: &FitConfig,
    evaluations: usize,
) -> Result<UpperIdentified, Error> {
    let u0 = prior.upper;
    let fitted = problem.plant(&problem.x).ok_or_else(|| Error::config("--log", "the fit diverged"))?;
    let upper = fitted.upper;
    let r = problem.residuals_at(&problem.x);
    // The Jacobian in the quantities' own units ([`UPPER_GROUPS`]): the log and square scales'
    // derivatives vanish or blow up at 0. A friction's column is the model's with it, at its
    // value (0 where the test left it out: its standard error then says how well the logs pin
    // it at none).
    let mut j = problem.jacobian().ok_or_else(|| Error::config("--log", "the fit diverged"))?;
    let full = Problem { friction: [true; 2], pivot: true, ..problem.clone() };
    let natural = [upper.joint_mass, upper.m2, upper.l2, upper.b2, upper.tc2, fitted.ip02.bp, fitted.ip02.tc];
    for (i, &g) in natural.iter().enumerate() {
        let d = (1e-4 * g).max(1e-7);
        let mut xp = problem.x.clone();
        xp[i] = if SQUARES.contains(&i) { (g + d).sqrt() } else { (g + d).ln() };
        let rp = full.residuals_at(&xp);
        j.set_column(i, &((rp - &r) / d));
    }
    // The pivot's, when the test kept the prior's: not fitted, not reported.
    let reported = if problem.pivot { UPPER_GROUPS.len() } else { 5 };
    if !problem.pivot {
        j = j.remove_columns(5, 2);
    }
    let (m, n) = (r.len(), j.ncols());
    let dof = m.saturating_sub(n).max(1) as f64;
    let s2 = r.norm_squared() / dof * problem.inflation(&r);
    let jtj = j.transpose() * &j;
    let cov = match jtj.clone().try_inverse() {
        Some(inv) => inv * s2,
        None => {
            jtj.pseudo_inverse(1e-12).map(|p| p * s2).unwrap_or_else(|_| DMatrix::from_element(n, n, f64::INFINITY))
        }
    };
    let se = |i: usize| {
        let v = cov[(i, i)].max(0.0).sqrt();
        if v.is_finite() && j.column(i).norm() > 0.0 { v } else { f64::INFINITY }
    };
    let mut estimates = Vec::new();
    let mut undetermined = Vec::new();
    for (i, (name, _)) in UPPER_GROUPS.iter().enumerate().take(reported) {
        let e = Estimate { value: natural[i], std_error: se(i) };
        let determined = match i {
            // The joint's mass (which may be none): to 10 % of the mass at the joint.
            0 => e.std_error <= cfg.max_relative_error * (e.value + upper.m2),
            // A Coulomb friction: to 0.2 mN m, or 10 %.
            4 | 6 => e.std_error <= 2e-4 + cfg.max_relative_error * e.value,
            _ => e.std_error <= cfg.max_relative_error * e.value.abs(),
        };
        if !determined {
            undetermined.push(*name);
        }
        estimates.push((*name, e));
    }
    let mut fitted = fitted;
    for name in &undetermined {
        match *name {
            "b2" => fitted.upper.b2 = u0.b2,
            "tc2" => fitted.upper.tc2 = u0.tc2,
            _ => {}
        }
    }
    let mut sq = [0.0; CHANNELS];
    for s in r.as_slice().chunks_exact(CHANNELS) {
        for (a, v) in sq.iter_mut().zip(s) {
            *a += v * v;
        }
    }
    let per = (m / CHANNELS).max(1) as f64;
    let residual_rms = [
        (sq[0] / per).sqrt() * cfg.sigma_x_m,
        (sq[1] / per).sqrt() * cfg.sigma_alpha_rad,
        (sq[2] / per).sqrt() * cfg.sigma_alpha_rad,
    ];
    let samples = problem.windows.iter().map(|w| w.len as u64).sum();
    Ok(UpperIdentified {
        params: fitted,
        estimates,
        residual_rms,
        undetermined,
        pivot_refit: problem.pivot,
        samples,
        evaluations,
    })
}

impl UpperIdentified {
    /// The plant file of the fit: `prior`'s (the cart, the lower link, the offsets and their
    /// fit) with the fitted `[upper]` and `[upper_fit]`; an error when one of
    /// [`UPPER_ESSENTIAL`] is not determined, naming it.
    pub fn plant_file(&self, prior: &PlantFile, logs: &[String]) -> Result<PlantFile, Error> {
        let missing: Vec<&str> = self.undetermined.iter().copied().filter(|g| UPPER_ESSENTIAL.contains(g)).collect();
        if !missing.is_empty() {
            return Err(Error::Undetermined(format!(
                "the logs do not determine the upper link's {} (from a cart excitation and a free swing with both \
                 links hanging: sip excite --double)",
                missing.join(", ")
            )));
        }
        let relative_std_error: BTreeMap<String, f64> = self
            .estimates
            .iter()
            .filter(|(n, _)| *n != "tc2" && *n != "tc")
            .map(|(n, e)| {
                let r =
                    if self.undetermined.contains(n) { f64::INFINITY } else { e.std_error / e.value.abs().max(1e-12) };
                (n.to_string(), r.min(1.0))
            })
            .collect();
        let mut p = prior.clone();
        p.params = self.params.ip02;
        p.upper = Some(self.params.upper);
        p.upper_fit = Some(Fit {
            logs: logs.to_vec(),
            samples: self.samples,
            estimates: self.estimates.iter().map(|(n, e)| (n.to_string(), *e)).collect(),
            residual_rms: [self.residual_rms[0], self.residual_rms[2]],
            undetermined: self.undetermined.iter().map(|s| s.to_string()).collect(),
            relative_std_error,
        });
        Ok(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::identify::excite::{Excite, ExciteConfig};
    use sip_control::Controller;
    use sip_dynamics::Params;

    /// A log of the double pendulum `truth` under `sip excite --double`'s experiments, simulated
    /// as the device does it: the answer to sample k in force over period k + 1, the three
    /// encoders quantised to counts (the joint's read relative to the lower link).
    pub(crate) fn simulated_double_log(truth: &DipParams, o: &Offsets, seconds: f64) -> RigLog {
        let h = 0.02;
        let n = (seconds / h) as usize;
        let cfg = ExciteConfig { cart_s: seconds / 2.0, swing_s: seconds / 2.0, ..ExciteConfig::default() };
        let mut ex = Excite::new(cfg);
        let c = truth.coefficients();
        let pi = core::f64::consts::PI;
        let mut s = DipState { x: 0.0, alpha1: pi, alpha2: pi, x_dot: 0.0, alpha1_dot: 0.0, alpha2_dot: 0.0 };
        let q = |v: f64, r: f64| (v / r).round() * r;
        let (rx, ra) = (22.7485e-6, 2.0 * pi / 4096.0);
        let (mut xs, mut a1s, mut a2s, mut vs) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let mut applied = 0.0;
        let mut prev = [0.0, pi + o.alpha_rad, pi + o.alpha_rad];
        for _ in 0..n {
            let (mx, m1) = (q(s.x, rx), q(s.alpha1 + o.alpha_rad, ra));
            let m2 = m1 + q(s.alpha2 - s.alpha1, ra);
            let obs = [mx, m1, m2, (mx - prev[0]) / h, (m1 - prev[1]) / h, (m2 - prev[2]) / h];
            prev = [mx, m1, m2];
            let cmd = Controller::<6>::control(&mut ex, &obs).clamp(-10.0, 10.0);
            xs.push(mx);
            a1s.push(m1);
            a2s.push(m2);
            vs.push(cmd);
            s = dip_step(&c, Integrator::SemiImplicitEuler, h, s, (applied + o.volts).clamp(-10.0, 10.0), 0.0);
            applied = cmd;
        }
        RigLog {
            path: "simulated".into(),
            period: sip_dynamics::SamplePeriod::PAPER,
            x: xs,
            alpha: a1s,
            alpha2: Some(a2s),
            volts: vs,
        }
    }

    fn estimate(fit: &UpperIdentified, name: &str) -> Estimate {
        fit.estimates.iter().find(|(n, _)| *n == name).unwrap().1
    }

    #[test]
    fn the_upper_links_fit_recovers_a_simulated_link_from_the_default_start() {
        // The cart and the lower link as a single pendulum's fit gives them (the rig's, known);
        // an upper link longer, heavier and more damped than the default, a lighter joint.
        let ip02 = Params { lp: 0.3, mp: 0.21, fc: 0.3, ..Params::default() };
        let upper = UpperLink { joint_mass: 0.08, m2: 0.2, l2: 0.25, b2: 0.004, ..UpperLink::default() };
        let truth = DipParams { ip02, upper };
        let o = Offsets { alpha_rad: 0.01, volts: 0.1 };
        let log = simulated_double_log(&truth, &o, 30.0);
        let prior = DipParams { ip02, upper: UpperLink::default() };
        let fit = fit_upper(std::slice::from_ref(&log), &prior, &o, &FitConfig::default()).unwrap();
        let u = fit.params.upper;
        for (name, got, want) in
            [("joint_mass", u.joint_mass, 0.08), ("m2", u.m2, 0.2), ("l2", u.l2, 0.25), ("b2", u.b2, 0.004)]
        {
            assert!((got - want).abs() <= 0.03 * want, "{name}: {got} against {want} ({fit:?})");
        }
        // No friction where there is none, the joint's position and the lower link untouched.
        assert!(u.tc2 <= 2e-4, "{fit:?}");
        assert_eq!((u.joint_at, fit.params.ip02), (UpperLink::default().joint_at, ip02));
        assert!(fit.undetermined.is_empty(), "{:?}", fit.undetermined);
        // The standard errors cover the truth (three of them) and are small.
        for (name, want) in [("m2", 0.2), ("l2", 0.25), ("joint_mass", 0.08)] {
            let e = estimate(&fit, name);
            assert!(
                e.std_error < 0.02 * want && (e.value - want).abs() <= 3.0 * e.std_error + 1e-3 * want,
                "{name}: {e:?}"
            );
        }
        // At the encoders' resolution: within two counts RMS on each.
        let count = 2.0 * core::f64::consts::PI / 4096.0;
        assert!(fit.residual_rms[1] < 2.0 * count && fit.residual_rms[2] < 2.0 * count, "{:?}", fit.residual_rms);
    }

    #[test]
    fn the_joints_friction_is_found_where_it_is_and_logs_of_the_wrong_pendulum_are_refused() {
        let ip02 = Params::default();
        let upper = UpperLink { tc2: 0.002, b2: 0.001, ..UpperLink::default() };
        let truth = DipParams { ip02, upper };
        let log = simulated_double_log(&truth, &Offsets::default(), 30.0);
        let fit =
            fit_upper(std::slice::from_ref(&log), &DipParams::default(), &Offsets::default(), &FitConfig::default())
                .unwrap();
        let u = fit.params.upper;
        assert!((u.tc2 - 0.002).abs() <= 0.15 * 0.002, "{fit:?}");
        assert!((u.m2 - upper.m2).abs() <= 0.03 * upper.m2 && (u.l2 - upper.l2).abs() <= 0.03 * upper.l2, "{fit:?}");
        // A single pendulum's log for the upper link, a double's for the single fit: refused,
        // naming the log and the command that takes it.
        let single = RigLog { alpha2: None, ..log.clone() };
        let e = fit_upper(&[single], &DipParams::default(), &Offsets::default(), &FitConfig::default()).unwrap_err();
        assert!(e.to_string().contains("sip excite --double"), "{e}");
        let e = super::super::fit(&[log], &Params::default(), &FitConfig::default()).unwrap_err();
        assert!(e.to_string().contains("sip identify --double"), "{e}");
    }

    #[test]
    fn a_pivot_the_single_pendulums_fit_got_wrong_is_refitted_and_a_right_one_kept() {
        // The lower link's file with a pivot friction the rig does not have and half its
        // damping (the single pendulum's fit can trade one for the other).
        let truth = DipParams { ip02: Params { fc: 0.3, ..Params::default() }, upper: UpperLink::default() };
        let log = simulated_double_log(&truth, &Offsets::default(), 30.0);
        let wrong = DipParams { ip02: Params { bp: 0.0012, tc: 0.0015, ..truth.ip02 }, ..truth };
        let fit = fit_upper(std::slice::from_ref(&log), &wrong, &Offsets::default(), &FitConfig::default()).unwrap();
        let (p, u) = (fit.params.ip02, fit.params.upper);
        assert!(fit.pivot_refit, "{fit:?}");
        assert!((p.bp - 0.0024).abs() <= 0.05 * 0.0024 && p.tc <= 2e-4, "{p:?}");
        assert!((u.m2 - truth.upper.m2).abs() <= 0.03 * truth.upper.m2, "{u:?}");
        assert!((u.l2 - truth.upper.l2).abs() <= 0.03 * truth.upper.l2, "{u:?}");
        assert!(estimate(&fit, "bp").std_error < 0.05 * 0.0024, "{fit:?}");
        // The right pivot is kept as the file has it, and not reported as fitted.
        let fit = fit_upper(std::slice::from_ref(&log), &truth, &Offsets::default(), &FitConfig::default()).unwrap();
        assert!(!fit.pivot_refit && fit.params.ip02 == truth.ip02, "{fit:?}");
        assert!(fit.estimates.iter().all(|(n, _)| *n != "bp" && *n != "tc"));
    }

    #[test]
    fn a_plant_file_of_the_upper_link_keeps_the_lower_links_and_refuses_an_undetermined_link() {
        let prior = PlantFile::new(Params { lp: 0.31, ..Params::default() }, Offsets { alpha_rad: 0.01, volts: 0.0 });
        let fit = UpperIdentified {
            params: DipParams { ip02: prior.params, upper: UpperLink { m2: 0.2, ..UpperLink::default() } },
            estimates: vec![("m2", Estimate { value: 0.2, std_error: 0.001 })],
            residual_rms: [1e-5, 1e-3, 2e-3],
            undetermined: vec![],
            pivot_refit: false,
            samples: 1500,
            evaluations: 10,
        };
        let file = fit.plant_file(&prior, &["a.csv".into()]).unwrap();
        let back = PlantFile::from_toml(&file.to_toml().unwrap()).unwrap();
        assert_eq!(back, file);
        assert_eq!((back.params, back.offsets, back.upper.unwrap().m2), (prior.params, prior.offsets, 0.2));
        assert_eq!(back.upper_fit.as_ref().unwrap().residual_rms, [1e-5, 2e-3]);
        let vague = UpperIdentified { undetermined: vec!["l2"], ..fit };
        let e = vague.plant_file(&prior, &[]).unwrap_err().to_string();
        assert!(e.contains("l2") && e.contains("sip excite --double"), "{e}");
    }
}
