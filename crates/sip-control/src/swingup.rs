//! The self-erecting pendulum: energy-based swing-up (Astrom and Furuta 2000, "Swinging up a
//! pendulum by energy control", in the cart form of Quanser's *SIP + IP02 self-erecting* lab),
//! with cart-position regulation and track awareness, switched to the discrete LQR in a catch
//! region around upright.
//!
//! With `alpha` from upright (any number of turns) and the pendulum's own energy relative to
//! upright at rest (a uniform rod of inertia `4/3 M_p l_p^2` about the pivot):
//! ```text
//! E = 2/3 M_p l_p^2 alpha_dot^2 + M_p g l_p (cos(alpha) - 1)     (0 upright, -2 M_p g l_p hanging)
//! ```
//! the pendulum equation of Eq. (EOM) gives `dE/dt = M_p l_p cos(alpha) alpha_dot x_ddot -
//! B_p alpha_dot^2`: a cart acceleration of the sign of `alpha_dot cos(alpha)` pumps energy in.
//! The swing-up mode asks for
//! ```text
//! a = sat_{a_max}( mu (E_ref - E) sign(alpha_dot cos(alpha)) ) - k_x x - k_v x_dot
//! ```
//! (the second part keeps the cart near the centre of the track; the first shrinks as the
//! energy reaches `E_ref`), and turns the acceleration into volts with the cart's linear model
//! at upright, `x_ddot = b V - c x_dot` (`b` and `c` from [`sip_dynamics::linearize`]):
//! `V = (a + c x_dot) / b`. Within `catch_rad` of upright (wrapped angle) the discrete LQR takes
//! over; beyond `release_rad` the swing-up resumes.

use crate::{Controller, Lqr};
use sip_dynamics::{Params, linearize};

/// Settings of [`SwingUp`]. `Default` is the setting tuned for the paper's plant
/// (docs/baselines.md).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SwingUpGains {
    /// Energy gain `mu`, (m/s^2) per joule. Default 150 (the pump saturates until the energy is
    /// within 0.04 J of the target).
    pub mu: f64,
    /// Largest swing-up cart acceleration `a_max`, m/s^2. Default 6.
    pub a_max: f64,
    /// Energy target `E_ref` relative to upright at rest, J. Default 0.
    pub e_ref: f64,
    /// Cart position gain `k_x`, 1/s^2. Default 3.
    pub k_x: f64,
    /// Cart velocity gain `k_v`, 1/s. Default 2.
    pub k_v: f64,
    /// Track guard: when the cart, braking at `a_brake`, would stop beyond this distance from
    /// the centre, it brakes instead of pumping, m. Default 0.3.
    pub x_guard: f64,
    /// Braking acceleration of the track guard, m/s^2. Default 6.
    pub a_brake: f64,
    /// The LQR takes over within this angle of upright, rad. Default 0.5 (29 deg).
    pub catch_rad: f64,
    /// The swing-up resumes beyond this angle of upright, rad. Default 0.8 (46 deg).
    pub release_rad: f64,
}

impl Default for SwingUpGains {
    fn default() -> Self {
        Self {
            mu: 150.0,
            a_max: 6.0,
            e_ref: 0.0,
            k_x: 3.0,
            k_v: 2.0,
            x_guard: 0.3,
            a_brake: 6.0,
            catch_rad: 0.5,
            release_rad: 0.8,
        }
    }
}

/// Which law is in charge.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Pumping energy.
    Swing,
    /// Balancing with the LQR.
    Catch,
}

/// The energy swing-up with an LQR catch, behind [`Controller`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SwingUp {
    gains: SwingUpGains,
    lqr: Lqr,
    /// `M_p l_p^2 * 2/3`, `M_p g l_p`.
    inertia: f64,
    weight: f64,
    /// Cart model `x_ddot = b V - c x_dot`.
    b: f64,
    c: f64,
    mode: Mode,
}

/// `alpha` wrapped to `(-pi, pi]` (0 upright).
pub fn wrap_angle(alpha: f64) -> f64 {
    let two_pi = 2.0 * core::f64::consts::PI;
    let w = alpha - two_pi * libm::floor((alpha + core::f64::consts::PI) / two_pi);
    if w <= -core::f64::consts::PI { w + two_pi } else { w }
}

impl SwingUp {
    /// The controller for `params` with the catch gain `lqr` (design it with
    /// [`crate::lqr::design`], discrete at the sample period, as `sip eval` does).
    pub fn new(params: &Params, lqr: Lqr, gains: SwingUpGains) -> Self {
        let (a, b) = linearize(params);
        Self {
            gains,
            lqr,
            inertia: 2.0 / 3.0 * params.mp * params.lp * params.lp,
            weight: params.mp * params.g * params.lp,
            b: b[2],
            c: -a[(2, 2)],
            mode: Mode::Swing,
        }
    }

    /// The pendulum's energy relative to upright at rest, J.
    pub fn energy(&self, alpha: f64, alpha_dot: f64) -> f64 {
        self.inertia * alpha_dot * alpha_dot + self.weight * (libm::cos(alpha) - 1.0)
    }

    /// The law in charge after the last call.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// The settings.
    pub fn gains(&self) -> SwingUpGains {
        self.gains
    }
}

impl Controller for SwingUp {
    fn control(&mut self, s: &[f64; 4]) -> f64 {
        let g = &self.gains;
        let [x, alpha, x_dot, alpha_dot] = *s;
        let w = wrap_angle(alpha);
        self.mode = match self.mode {
            Mode::Swing if libm::fabs(w) < g.catch_rad => Mode::Catch,
            Mode::Catch if libm::fabs(w) > g.release_rad => Mode::Swing,
            m => m,
        };
        if self.mode == Mode::Catch {
            return self.lqr.control(&[x, w, x_dot, alpha_dot]);
        }
        let e = self.energy(alpha, alpha_dot);
        let phase = alpha_dot * libm::cos(alpha);
        // At rest exactly hanging the phase is 0: push once to start the swing.
        let dir = if phase < 0.0 { -1.0 } else { 1.0 };
        let pump = (g.mu * (g.e_ref - e) * dir).clamp(-g.a_max, g.a_max);
        let stop_at = x + x_dot * libm::fabs(x_dot) / (2.0 * g.a_brake);
        let a = if libm::fabs(stop_at) > g.x_guard && x_dot * stop_at > 0.0 {
            // The track guard: brake now, or the cart cannot stop inside x_guard.
            -g.a_brake * x_dot.signum()
        } else {
            pump - g.k_x * x - g.k_v * x_dot
        };
        (a + self.c * x_dot) / self.b
    }

    fn reset(&mut self) {
        self.mode = Mode::Swing;
    }
}
