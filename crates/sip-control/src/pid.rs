//! PID on the pendulum angle with a cart-position outer loop.
//!
//! Structure (all signals in SI units, `alpha` in rad, command in V):
//! ```text
//! outer (PD on the cart):   alpha_ref = kp_x x + kd_x x_dot_f
//! inner (PID on the angle): e = alpha_ref - alpha
//!                           u = kp_a e + ki_a int(e) - kd_a alpha_dot_f
//! ```
//! With the paper's signs (`alpha` counter-clockwise positive, positive volts push the cart to
//! `+x`) a pendulum leaning to `+alpha` is caught by driving the cart to `-x`, hence
//! `u = -kp_a alpha + ...`; all default gains are positive. To bring the cart back to the centre
//! the pendulum must first lean towards it, so the outer loop sets the angle the inner loop
//! balances about. The derivative acts on the measurement (`-alpha_dot_f` rather than `e_dot`: no
//! derivative kick from the outer loop) and both derivatives are
//! computed from the **positions only**, as a rig's PID would from its encoders: the filtered
//! derivative `wc s / (s + wc)` discretised by Tustin at the sample period (unit gain at low
//! frequency; the zero-order-hold form overstates velocity by ~58 % at 50 Hz; see
//! `docs/reference.md`).
//!
//! Anti-windup by conditional integration: the integrator holds while the unsaturated command is
//! beyond `u_max` and the error would drive it further out, and it is clamped to
//! `|int(e)| <= i_max`. The command is saturated to `+-u_max`.
//!
//! The default gains ([`PidGains::default`]) were tuned on the nominal plant at 50 Hz: they are
//! the cascade form of a discrete LQR gain rounded to two significant figures, plus a small
//! integral action on the angle; the tests show they balance the nominal plant from the whole
//! reset distribution.

use crate::Controller;
use sip_dynamics::SamplePeriod;
use sip_dynamics::sensor::{TustinDerivative, tustin_derivative};

/// PID gains and settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PidGains {
    /// Angle proportional gain, V/rad.
    pub kp_a: f64,
    /// Angle integral gain, V/(rad s).
    pub ki_a: f64,
    /// Angle derivative gain, V s/rad.
    pub kd_a: f64,
    /// Cart proportional gain of the outer loop, rad/m.
    pub kp_x: f64,
    /// Cart derivative gain of the outer loop, rad s/m.
    pub kd_x: f64,
    /// Derivative filter cutoff, rad/s (Quanser's 50 rad/s by default).
    pub cutoff_rad_s: f64,
    /// Command saturation, V (10 V).
    pub u_max: f64,
    /// Integrator clamp, rad s.
    pub i_max: f64,
}

impl Default for PidGains {
    fn default() -> Self {
        Self {
            kp_a: 150.0,
            ki_a: 10.0,
            kd_a: 24.0,
            kp_x: 0.27,
            kd_x: 0.28,
            cutoff_rad_s: 50.0,
            u_max: 10.0,
            i_max: 0.5,
        }
    }
}

impl PidGains {
    /// `Err(field)` when a gain is non-finite or a limit is not positive.
    pub fn validate(&self) -> Result<(), &'static str> {
        let gains =
            [("kp_a", self.kp_a), ("ki_a", self.ki_a), ("kd_a", self.kd_a), ("kp_x", self.kp_x), ("kd_x", self.kd_x)];
        for (name, v) in gains {
            if !v.is_finite() {
                return Err(name);
            }
        }
        for (name, v) in [("cutoff_rad_s", self.cutoff_rad_s), ("u_max", self.u_max), ("i_max", self.i_max)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(name);
            }
        }
        Ok(())
    }
}

/// The cascaded PID controller (see the [module docs](self)).
#[derive(Debug, Clone)]
pub struct Pid {
    g: PidGains,
    h: f64,
    integral: f64,
    /// Tustin coefficients of the derivative filters at the sample period.
    coeffs: (f64, f64),
    dx: TustinDerivative,
    da: TustinDerivative,
}

impl Pid {
    /// A PID running at sample period `dt`. `Err(field)` names an invalid gain.
    pub fn new(gains: PidGains, dt: SamplePeriod) -> Result<Self, &'static str> {
        gains.validate()?;
        let dt = dt.seconds();
        let coeffs = tustin_derivative(gains.cutoff_rad_s, dt);
        Ok(Self { g: gains, h: dt, integral: 0.0, coeffs, dx: TustinDerivative::new(), da: TustinDerivative::new() })
    }

    /// The gains.
    pub fn gains(&self) -> &PidGains {
        &self.g
    }

    /// The integrator state, rad s.
    pub fn integral(&self) -> f64 {
        self.integral
    }
}

impl Controller for Pid {
    fn control(&mut self, obs: &[f64; 4]) -> f64 {
        let (x, alpha) = (obs[0], obs[1]);
        if !(x.is_finite() && alpha.is_finite()) {
            return f64::NAN;
        }
        let g = &self.g;
        let x_dot = self.dx.update_with(x, self.coeffs);
        let alpha_dot = self.da.update_with(alpha, self.coeffs);
        let alpha_ref = g.kp_x * x + g.kd_x * x_dot;
        let e = alpha_ref - alpha;
        let candidate = (self.integral + e * self.h).clamp(-g.i_max, g.i_max);
        let u_free = g.kp_a * e + g.ki_a * candidate - g.kd_a * alpha_dot;
        // Conditional integration: hold the integrator when saturated and winding further out.
        if u_free.abs() <= g.u_max || (u_free > 0.0) != (e * g.ki_a > 0.0) {
            self.integral = candidate;
        }
        let u = g.kp_a * e + g.ki_a * self.integral - g.kd_a * alpha_dot;
        u.clamp(-g.u_max, g.u_max)
    }

    fn reset(&mut self) {
        self.integral = 0.0;
        self.dx = TustinDerivative::new();
        self.da = TustinDerivative::new();
    }
}
