//! The identification experiments (`sip excite`), as a controller the host's real-time loop
//! runs inside its safety layer, with the pendulum hanging (the device armed hanging, the
//! host's angle `alpha` about pi):
//!
//! 1. **Cart**: a multisine voltage (equal amplitudes over `band_hz`, Schroeder phases for a low
//!    crest factor) on top of a slow position loop that keeps the cart within a box about the
//!    centre. It excites the motor and cart (force per volt, damping, friction) and, through the
//!    cart's motion, the pendulum.
//! 2. **Pump**: the cart pumps the pendulum's swing up to `swing_deg` from hanging (energy
//!    pumping at the pendulum's own frequency), within the same box, for at most
//!    [`PUMP_SHARE`] of `swing_s`: a rig whose cart friction keeps the swing smaller still gets
//!    the rest of the time as a free swing.
//! 3. **Hold**: a stiff position loop holds the cart where it is and the pendulum swings freely:
//!    its frequency gives the pendulum's length, its decay the pivot's damping and friction.
//!
//! Then 0 V. Every voltage passes the host's safety layer (saturation, slew, the cart limit).
//!
//! On the double pendulum (`sip excite --double`) the same experiments read the cart and the
//! lower link; the upper link follows (see `Controller<6>` for [`Excite`]).

use sip_control::Controller;

/// Settings of the experiments.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExciteConfig {
    /// Sample rate of the loop, Hz (the multisine's time base). Default 50.
    pub rate_hz: f64,
    /// Length of the cart experiment, s. Default 20.
    pub cart_s: f64,
    /// Length of the pump and free swing, s. Default 30 (with 20, the pivot's damping was
    /// undetermined for a third of the plants of the bring-up study).
    pub swing_s: f64,
    /// Peak of the multisine, V. Default 2.5.
    pub amplitude_v: f64,
    /// Band of the multisine, Hz. Default [0.5, 8].
    pub band_hz: [f64; 2],
    /// Half-width of the box the position loop keeps the cart in, m. Default 0.12.
    pub box_m: f64,
    /// The swing the pump aims at, deg from hanging: it stops at the first turning point there
    /// or beyond (or when its time is up, [`PUMP_SHARE`]). Default 25.
    pub swing_deg: f64,
}

impl Default for ExciteConfig {
    fn default() -> Self {
        Self {
            rate_hz: 50.0,
            cart_s: 20.0,
            swing_s: 30.0,
            amplitude_v: 2.5,
            band_hz: [0.5, 8.0],
            box_m: 0.12,
            swing_deg: 25.0,
        }
    }
}

impl ExciteConfig {
    /// Check every setting; the error names the first bad one.
    pub fn validate(&self) -> Result<(), crate::Error> {
        let bad = |f: &str, why: &str| Err(crate::Error::config(f, why));
        if !(self.rate_hz.is_finite() && (1.0..=20_000.0).contains(&self.rate_hz)) {
            return bad("rate_hz", "must be in [1, 20000] Hz");
        }
        if !(self.cart_s.is_finite() && (0.0..=600.0).contains(&self.cart_s)) {
            return bad("cart_s", "must be in [0, 600] s");
        }
        if !(self.swing_s.is_finite() && (0.0..=600.0).contains(&self.swing_s)) {
            return bad("swing_s", "must be in [0, 600] s");
        }
        if self.cart_s + self.swing_s < 4.0 {
            return bad("cart_s", "the experiments must last at least 4 s together");
        }
        if !(self.amplitude_v.is_finite() && self.amplitude_v > 0.0 && self.amplitude_v <= 6.0) {
            return bad("amplitude_v", "must be in (0, 6] V");
        }
        let [lo, hi] = self.band_hz;
        if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo < hi && hi <= 0.4 * self.rate_hz) {
            return bad("band_hz", "must be 0 < lo < hi <= 0.4 x the sample rate");
        }
        if !(self.box_m.is_finite() && self.box_m > 0.0 && self.box_m <= 0.25) {
            return bad("box_m", "must be in (0, 0.25] m");
        }
        if !(self.swing_deg.is_finite() && self.swing_deg > 0.0 && self.swing_deg <= 60.0) {
            return bad("swing_deg", "must be in (0, 60] deg");
        }
        Ok(())
    }

    /// The whole experiment's length, s.
    pub fn duration_s(&self) -> f64 {
        self.cart_s + self.swing_s
    }
}

/// Number of sines of the multisine.
const SINES: usize = 24;

/// The pump's longest share of the swing experiment; the rest is the free swing. (In the
/// bring-up study the pump of three long pendulums on carts with 0.8-1.2 N of friction levelled
/// off at 15-18 deg and ran to the end: no free swing, and the pivot's damping was taken for
/// pivot friction on two of them.)
pub const PUMP_SHARE: f64 = 0.4;

/// The pump's largest voltage (on top of the position loop), V.
const PUMP_V: f64 = 2.5;

/// The experiments as a controller.
#[derive(Debug, Clone)]
pub struct Excite {
    cfg: ExciteConfig,
    k: u64,
    freqs: [f64; SINES],
    phases: [f64; SINES],
    peak: f64,
    pumped: bool,
    hold_at: f64,
    /// The pendulum's velocity at the last sample (a change of sign is a turning point).
    last_alpha_dot: f64,
}

impl Excite {
    /// The experiments of a validated `cfg`.
    pub fn new(cfg: ExciteConfig) -> Self {
        let [lo, hi] = cfg.band_hz;
        let freqs = core::array::from_fn(|i| lo + (hi - lo) * i as f64 / (SINES - 1) as f64);
        // Schroeder's phases: phi_k = -pi k (k - 1) / N.
        let phases = core::array::from_fn(|i| -core::f64::consts::PI * (i * (i + 1)) as f64 / SINES as f64);
        let mut e = Self { cfg, k: 0, freqs, phases, peak: 1.0, pumped: false, hold_at: 0.0, last_alpha_dot: 0.0 };
        // Scale to the asked peak over the first 20 s.
        let n = (20.0 * cfg.rate_hz) as u64;
        e.peak = (0..n).map(|k| e.multisine(k as f64 / cfg.rate_hz).abs()).fold(1e-9, f64::max);
        e
    }

    fn multisine(&self, t: f64) -> f64 {
        self.freqs.iter().zip(&self.phases).map(|(f, p)| libm::sin(2.0 * core::f64::consts::PI * f * t + p)).sum()
    }

    /// Which experiment runs at sample `k`: 0 cart, 1 pump, 2 hold, 3 done.
    pub fn phase(&self) -> u8 {
        let t = self.k as f64 / self.cfg.rate_hz;
        if t < self.cfg.cart_s {
            0
        } else if t >= self.cfg.duration_s() {
            3
        } else if !self.pumped {
            1
        } else {
            2
        }
    }
}

impl Controller for Excite {
    fn control(&mut self, obs: &[f64; 4]) -> f64 {
        let [x, alpha, x_dot, alpha_dot] = *obs;
        let phase = self.phase();
        let t = self.k as f64 / self.cfg.rate_hz;
        self.k += 1;
        // The pendulum's angle from hanging.
        let from_hanging = libm::remainder(alpha - core::f64::consts::PI, 2.0 * core::f64::consts::PI);
        // A slow position loop (about 0.6 Hz, overdamped with the motor's own damping).
        let hold = |kp: f64, kd: f64, at: f64| -kp * (x - at) - kd * x_dot;
        match phase {
            0 => {
                // Fade in and out over 0.5 s: no step at either end.
                let ramp = (t / 0.5).min(1.0).min((self.cfg.cart_s - t) / 0.5).max(0.0);
                let v = self.cfg.amplitude_v * ramp * self.multisine(t) / self.peak;
                // Harder inside the last fifth of the box.
                let edge = (x.abs() / self.cfg.box_m - 0.8).max(0.0) * 5.0;
                v + hold(8.0 * (1.0 + 4.0 * edge), 1.0, 0.0)
            }
            1 => {
                let target = self.cfg.swing_deg.to_radians();
                // The swing's amplitude read where it is, at its turning points (the velocity
                // changes sign), whatever the pendulum's length; the pump's time is up after its
                // share of the swing experiment.
                let turning = alpha_dot * self.last_alpha_dot <= 0.0 && self.last_alpha_dot != 0.0;
                self.last_alpha_dot = alpha_dot;
                if (turning && from_hanging.abs() >= target) || t - self.cfg.cart_s >= PUMP_SHARE * self.cfg.swing_s {
                    self.pumped = true;
                    self.hold_at = x;
                    return hold(40.0, 6.0, x);
                }
                // Push the cart against the bob's motion: energy into the swing.
                let pump = -PUMP_V * libm::tanh(5.0 * alpha_dot * libm::cos(from_hanging));
                pump + hold(10.0, 1.0, 0.0)
            }
            2 => hold(40.0, 6.0, self.hold_at),
            _ => 0.0,
        }
    }

    fn reset(&mut self) {
        self.k = 0;
        self.pumped = false;
        self.hold_at = 0.0;
        self.last_alpha_dot = 0.0;
    }
}

/// The double pendulum's experiments (`sip excite --double`): the same three, read from the
/// cart and the lower link (`[x, alpha1, alpha2, x_dot, alpha1_dot, alpha2_dot]`): the multisine
/// moves both links through the cart, the pump swings the lower link (and the upper with it),
/// and in the hold both swing freely, their two modes beating.
impl Controller<6> for Excite {
    fn control(&mut self, obs: &[f64; 6]) -> f64 {
        let [x, alpha1, _, x_dot, alpha1_dot, _] = *obs;
        Controller::<4>::control(self, &[x, alpha1, x_dot, alpha1_dot])
    }

    fn reset(&mut self) {
        Controller::<4>::reset(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sip_dynamics::{Integrator, Params, State, step};

    /// Run the experiments on `p` (exact readings, the protocol's sample of delay); returns the
    /// time the pump ended (s), the swing's amplitude then (deg from hanging, from the
    /// pendulum's energy) and the cart's largest excursion (m).
    fn pump_end(p: &Params, cfg: ExciteConfig) -> (f64, f64, f64) {
        let c = p.coefficients();
        let h = 1.0 / cfg.rate_hz;
        let mut ex = Excite::new(cfg);
        let mut s = State::new(0.0, core::f64::consts::PI - 0.02, 0.0, 0.0);
        let mut applied = 0.0;
        let mut reach = 0.0f64;
        for k in 0.. {
            reach = reach.max(s.x.abs());
            if ex.phase() == 2 {
                let theta = libm::remainder(s.alpha - core::f64::consts::PI, 2.0 * core::f64::consts::PI);
                let omega2 = 3.0 * p.g / (4.0 * p.lp);
                let cos_max = libm::cos(theta) - s.alpha_dot * s.alpha_dot / (2.0 * omega2);
                return (k as f64 * h, libm::acos(cos_max.clamp(-1.0, 1.0)).to_degrees(), reach);
            }
            assert!(ex.phase() < 3, "the pump never ended");
            let cmd = ex.control(&s.to_array()).clamp(-10.0, 10.0);
            s = step(&c, Integrator::SemiImplicitEuler, h, s, applied, 0.0);
            applied = cmd;
        }
        unreachable!()
    }

    #[test]
    fn the_pump_ends_at_its_swing_whatever_the_pendulum_and_leaves_time_for_a_free_swing() {
        let cfg = ExciteConfig { cart_s: 4.0, ..ExciteConfig::default() };
        // The swing is read at its turning points: a short and a long pendulum end at or a
        // little past 25 deg (one half-period's growth at most), the cart well inside its box.
        // (The last: plant 19 of the bring-up study, a long heavy pendulum on a cart with
        // 0.76 N of friction, which the earlier 1.5 V pump left at 15 deg.)
        let plant_19 = Params {
            bp: 0.0019868,
            beq: 5.9652,
            jm: 4.6902e-7,
            kt: 0.0075987,
            km: 0.0075987,
            lp: 0.41582,
            m: 0.85193,
            mp: 0.28277,
            rm: 2.8919,
            fc: 0.75646,
            ..Params::default()
        };
        let short_and_long = [0.17, 0.3302, 0.42].map(|lp| Params { lp, mp: 0.23 * lp / 0.3302, ..Params::default() });
        for p in short_and_long.into_iter().chain([plant_19]) {
            let lp = p.lp;
            let (t, amplitude, reach) = pump_end(&p, cfg);
            eprintln!(
                "lp {lp}: pump ended after {:.2} s at {amplitude:.1} deg, the cart within {reach:.3} m",
                t - cfg.cart_s
            );
            assert!((25.0..35.0).contains(&amplitude), "lp {lp}: ended at {amplitude} deg");
            assert!(t < cfg.cart_s + PUMP_SHARE * cfg.swing_s, "lp {lp}: ended at {t} s");
            assert!(reach < cfg.box_m, "lp {lp}: the cart went {reach} m out");
        }
        // A swing the pump cannot reach: the pump's time is up after its share.
        let (t, amplitude, _) = pump_end(&Params::default(), ExciteConfig { swing_deg: 60.0, ..cfg });
        assert!((t - (cfg.cart_s + PUMP_SHARE * cfg.swing_s)).abs() < 0.03, "ended at {t} s");
        assert!(amplitude < 60.0);
    }
}
