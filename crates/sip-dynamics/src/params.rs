//! Physical parameters of the Quanser IP02 cart with the long single pendulum.
//!
//! Values are the paper's appendix table ("Model parameter values used in Equation (EOM)",
//! Bates, *A Hybrid Approach for Reinforcement Learning Using Virtual Policy Gradient for
//! Balancing an Inverted Pendulum*), for the *weighted cart* configuration (M = 0.94 kg is the
//! 0.57 kg cart plus its 0.37 kg extra weight; Beq = 5.4 belongs to that configuration).
//!
//! Only primitive parameters are stored. Every derived group (the determinant `D(alpha)`, the
//! damping and inertia groups of the equations of motion) is computed by a method, so changing a
//! field can never leave a stale derived constant behind.

use crate::{Error, Result};

/// The primitive physical parameters of the plant (SI units throughout).
///
/// `Default` is the paper's appendix table.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct Params {
    /// `B_p`: viscous damping coefficient as seen at the pendulum axis, N m s/rad.
    /// Default 0.0024. Must be >= 0 (0 removes pendulum friction).
    pub bp: f64,
    /// `B_eq`: equivalent viscous damping coefficient as seen at the motor pinion, N m s/rad.
    /// Default 5.4 (weighted cart; the no-load cart is 4.3). Must be >= 0.
    pub beq: f64,
    /// `g`: gravitational acceleration, m/s^2. Default 9.8.
    pub g: f64,
    /// `I_p`: pendulum moment of inertia about its centre of gravity, kg m^2. Default 8.539e-3.
    ///
    /// Informational: the paper's equations of motion model the rod as uniform (inertia
    /// `4/3 M_p l_p^2` about the pivot) and do not use this value.
    pub ip: f64,
    /// `J_p`: pendulum moment of inertia about its hinge, kg m^2. Default 3.344e-2.
    ///
    /// Informational, like [`Params::ip`]: not used by the paper's equations of motion.
    pub jp: f64,
    /// `J_m`: rotor moment of inertia, kg m^2. Default 3.90e-7.
    pub jm: f64,
    /// `K_g`: planetary gearbox ratio, dimensionless. Default 3.71.
    pub kg: f64,
    /// `K_t`: motor torque constant, N m/A. Default 0.00767.
    pub kt: f64,
    /// `K_m`: back electromotive force constant, V s/rad. Default 0.00767.
    /// Must be >= 0 (0 removes the back-EMF damping, as in the energy test).
    pub km: f64,
    /// `l_p`: pendulum length from pivot to centre of gravity, m. Default 0.3302
    /// (the long pendulum; its full length is 0.6413 m).
    pub lp: f64,
    /// `M`: cart mass, kg. Default 0.94 (cart 0.57 kg plus extra weight 0.37 kg).
    pub m: f64,
    /// `M_p`: pendulum mass, kg. Default 0.230.
    pub mp: f64,
    /// `R_m`: motor armature resistance, ohm. Default 2.6.
    pub rm: f64,
    /// `r_mp`: motor pinion radius, m. Default 6.35e-3.
    pub r: f64,
    /// `F_c`: Coulomb (dry) friction force on the cart, N, opposing its motion. Default 0 (the
    /// paper's plant, viscous friction only). Must be >= 0. The motor's stall force is
    /// [`Params::force_per_volt`] (1.72 N/V by default), so 0.86 N is "0.5 V of friction".
    pub fc: f64,
    /// `F_s`: static friction (stiction) of the cart at rest, N: the force it takes to start the
    /// cart moving. Default 0, which means `F_c` (no stiction beyond the Coulomb level). Must be
    /// 0 or >= `fc`.
    pub fs: f64,
    /// `tau_c`: Coulomb friction torque at the pendulum pivot, N m, opposing its rotation.
    /// Default 0. Must be >= 0.
    pub tc: f64,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            bp: 0.0024,
            beq: 5.4,
            g: 9.8,
            ip: 8.539e-3,
            jp: 3.344e-2,
            jm: 3.90e-7,
            kg: 3.71,
            kt: 0.00767,
            km: 0.00767,
            lp: 0.3302,
            m: 0.94,
            mp: 0.230,
            rm: 2.6,
            r: 6.35e-3,
            fc: 0.0,
            fs: 0.0,
            tc: 0.0,
        }
    }
}

/// The number of parameters.
pub const N_PARAMS: usize = 17;

/// Names of the parameters, in table order, for validation messages, randomisation and files.
pub const PARAM_NAMES: [&str; N_PARAMS] =
    ["bp", "beq", "g", "ip", "jp", "jm", "kg", "kt", "km", "lp", "m", "mp", "rm", "r", "fc", "fs", "tc"];

impl Params {
    /// The paper's appendix table (same as `Default`).
    pub fn paper() -> Self {
        Self::default()
    }

    /// The IP02 family Quanser ships: the long (24 in) and the medium (12 in) pendulum, each on
    /// the cart with and without its 0.37 kg weight, by name. The first is the paper's table.
    /// *Source:* Quanser's `config_sp` (`PEND_TYPE` `'LONG_24IN'`, `'MEDIUM_12IN'`: the
    /// medium pendulum 0.127 kg, 0.1778 m to its centre of gravity, full length 0.3365 m) and
    /// `config_ip02` (`IP02_LOAD_TYPE` `'WEIGHT'`, `'NO_LOAD'`: the cart 0.94 or 0.57 kg,
    /// `B_eq` 5.4 or 4.3) of the `SETUP_IP02_SIP` lab files.
    pub fn ip02_family() -> [(&'static str, Params); 4] {
        let long = Self::default();
        let medium = Self { mp: 0.127, lp: 0.1778, ..long };
        let bare = |p: Self| Self { m: 0.57, beq: 4.3, ..p };
        [
            ("long pendulum, weighted cart", long),
            ("long pendulum, cart alone", bare(long)),
            ("medium pendulum, weighted cart", medium),
            ("medium pendulum, cart alone", bare(medium)),
        ]
    }

    /// The frictionless plant of the energy test: `B_p = B_eq = 0` and no back-EMF (`K_m = 0`).
    /// Its [`crate::energy`] is conserved by the exact flow when no voltage is applied.
    pub fn frictionless() -> Self {
        Self { bp: 0.0, beq: 0.0, km: 0.0, ..Self::default() }
    }

    /// Value of a parameter by its name (see [`PARAM_NAMES`]).
    pub fn get(&self, name: &str) -> Option<f64> {
        self.field(name).map(|i| self.as_array()[i])
    }

    /// Set a parameter by its name. Returns [`Error::UnknownParameter`] for an unknown name; the
    /// value is not validated here (call [`Params::validate`]).
    pub fn set(&mut self, name: &str, value: f64) -> Result<()> {
        let i = self.field(name).ok_or(Error::UnknownParameter)?;
        let mut a = self.as_array();
        a[i] = value;
        *self = Self::from_array(a);
        Ok(())
    }

    fn field(&self, name: &str) -> Option<usize> {
        PARAM_NAMES.iter().position(|n| *n == name)
    }

    /// All parameters in [`PARAM_NAMES`] order.
    pub fn as_array(&self) -> [f64; N_PARAMS] {
        [
            self.bp, self.beq, self.g, self.ip, self.jp, self.jm, self.kg, self.kt, self.km, self.lp, self.m, self.mp,
            self.rm, self.r, self.fc, self.fs, self.tc,
        ]
    }

    /// Inverse of [`Params::as_array`].
    pub fn from_array(a: [f64; N_PARAMS]) -> Self {
        Self {
            bp: a[0],
            beq: a[1],
            g: a[2],
            ip: a[3],
            jp: a[4],
            jm: a[5],
            kg: a[6],
            kt: a[7],
            km: a[8],
            lp: a[9],
            m: a[10],
            mp: a[11],
            rm: a[12],
            r: a[13],
            fc: a[14],
            fs: a[15],
            tc: a[16],
        }
    }

    /// Check every field: all must be finite; damping coefficients `bp`, `beq`, the back-EMF
    /// constant `km` and the friction levels `fc`, `fs`, `tc` must be >= 0 (`fs` 0 or at least
    /// `fc`); every other field must be > 0; and the coefficients of the
    /// equations of motion computed from them must be finite (values like 1e308 pass the first
    /// test and overflow there).
    ///
    /// The error names the first offending field.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in PARAM_NAMES.iter().zip(self.as_array()) {
            let may_be_zero = matches!(*name, "bp" | "beq" | "km" | "fc" | "fs" | "tc");
            let ok = v.is_finite() && if may_be_zero { v >= 0.0 } else { v > 0.0 };
            if !ok {
                return Err(Error::InvalidParameter { field: name });
            }
        }
        if self.fs != 0.0 && self.fs < self.fc {
            return Err(Error::InvalidParameter { field: "fs" });
        }
        let c = self.coefficients();
        let all = [
            c.d0, c.d_sin2, c.x_bp, c.x_a2, c.x_xd, c.x_g, c.x_v, c.x_f, c.a_ad, c.a_a2, c.a_xd, c.a_g, c.a_v, c.a_f,
            c.a_t,
        ];
        if !(all.iter().all(|v| v.is_finite()) && c.d0 > 0.0) {
            return Err(Error::InvalidParameter { field: "params (the equations' coefficients overflow)" });
        }
        Ok(())
    }

    // ---- Derived groups (never stored) -------------------------------------------------

    /// `D(0) = 4 M r^2 + M_p r^2 + 4 J_m K_g^2`, kg m^2: the denominator of the paper's Eq. (EOM)
    /// at upright, `D(alpha) = D(0) + 3 M_p r^2 sin^2(alpha)` (the determinant of the Lagrangian
    /// mass matrix, rod inertia `4/3 M_p l_p^2` about the pivot, scaled by `3 r^2 / (M_p l_p^2)`).
    #[inline(always)]
    pub fn d0(&self) -> f64 {
        let r2 = self.r * self.r;
        4.0 * self.m * r2 + self.mp * r2 + 4.0 * self.jm * self.kg * self.kg
    }

    /// Cart damping group `R_m r^2 B_eq + K_g^2 K_t K_m` (viscous friction plus back-EMF), in
    /// ohm kg m^2 / s. Appears in both equations of motion divided by `R_m`.
    #[inline(always)]
    pub fn cart_damping_group(&self) -> f64 {
        self.rm * self.r * self.r * self.beq + self.kg * self.kg * self.kt * self.km
    }

    /// Inertia group `M r^2 + M_p r^2 + J_m K_g^2`, kg m^2 (the cart side as seen at the pinion).
    #[inline(always)]
    pub fn inertia_group(&self) -> f64 {
        let r2 = self.r * self.r;
        self.m * r2 + self.mp * r2 + self.jm * self.kg * self.kg
    }

    /// Motor force per volt at stall, `K_g K_t / (R_m r)`, N/V.
    #[inline(always)]
    pub fn force_per_volt(&self) -> f64 {
        self.kg * self.kt / (self.rm * self.r)
    }

    /// The cart's friction bound at rest, N: `fs`, or `fc` where `fs` is 0 (no stiction beyond
    /// the Coulomb level).
    #[inline(always)]
    pub fn cart_friction_at_rest(&self) -> f64 {
        self.fs.max(self.fc)
    }

    /// Whether any dry friction (Coulomb or stiction) is modelled.
    #[inline(always)]
    pub fn has_dry_friction(&self) -> bool {
        self.fc > 0.0 || self.fs > 0.0 || self.tc > 0.0
    }

    /// Total translating mass of the Lagrangian, `M + M_p + J_m K_g^2 / r^2`, kg (rotor inertia
    /// reflected through the gearbox and pinion).
    #[inline(always)]
    pub fn translating_mass(&self) -> f64 {
        self.m + self.mp + self.jm * self.kg * self.kg / (self.r * self.r)
    }

    /// The coefficients of the equations of motion, computed from the parameters. They are a
    /// pure function of `self`; [`crate::Env`] recomputes them whenever its parameters change.
    pub fn coefficients(&self) -> Coeffs {
        let r = self.r;
        let r2 = r * r;
        let lp = self.lp;
        let cdg = self.cart_damping_group();
        let ig = self.inertia_group();
        Coeffs {
            d0: self.d0(),
            d_sin2: 3.0 * self.mp * r2,
            x_bp: -3.0 * r2 * self.bp / lp,
            x_a2: -4.0 * self.mp * lp * r2,
            x_xd: -4.0 * cdg / self.rm,
            x_g: 3.0 * self.mp * r2 * self.g,
            x_v: 4.0 * r * self.kg * self.kt / self.rm,
            x_f: 4.0 * r2,
            a_ad: -3.0 * ig * self.bp / (self.mp * lp * lp),
            a_a2: -3.0 * self.mp * r2,
            a_xd: -3.0 * cdg / (self.rm * lp),
            a_g: 3.0 * ig * self.g / lp,
            a_v: 3.0 * r * self.kg * self.kt / (self.rm * lp),
            a_f: 3.0 * r2 / lp,
            a_t: 3.0 * ig / (self.mp * lp * lp),
            fc: self.fc,
            fs: self.cart_friction_at_rest(),
            tc: self.tc,
        }
    }
}

/// Numerators of the paper's equations of motion, one coefficient per term, each still to be
/// divided by `D(alpha) = d0 + d_sin2 sin^2(alpha)`. Computed by [`Params::coefficients`]; never
/// edit these by hand (edit the [`Params`] and recompute).
///
/// ```text
/// x_ddot     = [x_bp cos(a) a_dot + x_a2 sin(a) a_dot^2 + x_xd x_dot + x_g cos(a) sin(a)
///               + x_v V + x_f F] / D
/// alpha_ddot = [a_ad a_dot + a_a2 cos(a) sin(a) a_dot^2 + a_xd cos(a) x_dot + a_g sin(a)
///               + a_v cos(a) V + a_f cos(a) F] / D
/// ```
/// `F` is an external horizontal force on the cart (N), zero except during a cart tap; it enters
/// exactly as the motor force `K_g K_t V / (R_m r)` does. A torque `tau` at the pivot (N m) adds
/// `a_f cos(a) tau` to the first numerator and `a_t tau` to the second (the inverse mass matrix
/// is symmetric: the cart force's effect on `alpha` equals the torque's on `x`); the dry
/// friction `fc`, `fs`, `tc` enters through these two channels (see [`crate::integrate`]).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Coeffs {
    /// `D(0)`, kg m^2.
    pub d0: f64,
    /// `3 M_p r^2`, kg m^2.
    pub d_sin2: f64,
    /// `-3 r^2 B_p / l_p`.
    pub x_bp: f64,
    /// `-4 M_p l_p r^2`.
    pub x_a2: f64,
    /// `-4 (R_m r^2 B_eq + K_g^2 K_t K_m) / R_m`.
    pub x_xd: f64,
    /// `3 M_p r^2 g`.
    pub x_g: f64,
    /// `4 r K_g K_t / R_m`.
    pub x_v: f64,
    /// `4 r^2` (external cart force).
    pub x_f: f64,
    /// `-3 (M r^2 + M_p r^2 + J_m K_g^2) B_p / (M_p l_p^2)`.
    pub a_ad: f64,
    /// `-3 M_p r^2`.
    pub a_a2: f64,
    /// `-3 (R_m r^2 B_eq + K_g^2 K_t K_m) / (R_m l_p)`.
    pub a_xd: f64,
    /// `3 (M r^2 + M_p r^2 + J_m K_g^2) g / l_p`.
    pub a_g: f64,
    /// `3 r K_g K_t / (R_m l_p)`.
    pub a_v: f64,
    /// `3 r^2 / l_p` (external cart force).
    pub a_f: f64,
    /// `3 (M r^2 + M_p r^2 + J_m K_g^2) / (M_p l_p^2)` (a torque at the pivot).
    pub a_t: f64,
    /// Cart Coulomb friction force, N (`Params::fc`).
    pub fc: f64,
    /// Cart friction at rest, N: `max(Params::fs, Params::fc)`.
    pub fs: f64,
    /// Pivot Coulomb friction torque, N m (`Params::tc`).
    pub tc: f64,
}
