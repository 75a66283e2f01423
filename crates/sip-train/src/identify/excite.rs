//! The identification experiments (`sip excite`), as a controller the host's real-time loop
//! runs inside its safety layer, with the pendulum hanging (the device armed hanging, the
//! host's angle `alpha` about pi):
//!
//! 1. **Cart**: a multisine voltage (equal amplitudes over `band_hz`, Schroeder phases for a low
//!    crest factor) on top of a slow position loop that keeps the cart within a box about the
//!    centre. It excites the motor and cart (force per volt, damping, friction) and, through the
//!    cart's motion, the pendulum.
//! 2. **Pump**: the cart pumps the pendulum's swing up to `swing_deg` from hanging (energy
//!    pumping at the pendulum's own frequency), within the same box.
//! 3. **Hold**: a stiff position loop holds the cart where it is and the pendulum swings freely:
//!    its frequency gives the pendulum's length, its decay the pivot's damping and friction.
//!
//! Then 0 V. Every voltage passes the host's safety layer (saturation, slew, the cart limit).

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
    /// The swing the pump aims at, deg from hanging. Default 25.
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
}

impl Excite {
    /// The experiments of a validated `cfg`.
    pub fn new(cfg: ExciteConfig) -> Self {
        let [lo, hi] = cfg.band_hz;
        let freqs = core::array::from_fn(|i| lo + (hi - lo) * i as f64 / (SINES - 1) as f64);
        // Schroeder's phases: phi_k = -pi k (k - 1) / N.
        let phases = core::array::from_fn(|i| -core::f64::consts::PI * (i * (i + 1)) as f64 / SINES as f64);
        let mut e = Self { cfg, k: 0, freqs, phases, peak: 1.0, pumped: false, hold_at: 0.0 };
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
                // The swing's amplitude from its energy about hanging: cos(theta_max) =
                // cos(theta) - theta_dot^2 / (2 omega^2), omega^2 = 3 g / (4 l_p) of the paper's
                // pendulum (the estimate need not be exact: it only ends the pump).
                let omega2 = 3.0 * 9.8 / (4.0 * 0.3302);
                let c = libm::cos(from_hanging) - alpha_dot * alpha_dot / (2.0 * omega2);
                let amplitude = libm::acos(c.clamp(-1.0, 1.0));
                if amplitude >= target {
                    self.pumped = true;
                    self.hold_at = x;
                    return hold(40.0, 6.0, x);
                }
                // Push the cart against the bob's motion: energy into the swing.
                let pump = -1.5 * libm::tanh(5.0 * alpha_dot * libm::cos(from_hanging));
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
    }
}
