//! N environments stepped by one call, in structure-of-arrays layout.

use crate::env::{EnvConfig, Lane, draw_initial, outcome};
use crate::eom::{State, accel_trig};
use crate::integrate::{Integrator, euler_update, step_with};
use crate::math::{all_finite, clamp_sym, sin_cos};
use crate::params::Coeffs;
use crate::{Error, Result, SipRng};
use alloc::vec;
use alloc::vec::Vec;
use rand::SeedableRng;

/// N independent copies of [`crate::Env`] with one configuration, stepped together.
///
/// * **Layout**: the true states are four arrays (`x`, `alpha`, `x_dot`, `alpha_dot`), so the
///   nominal step is a branch-light loop the compiler vectorises; observations are returned
///   row-major, `N x 4`, as numpy and Gymnasium expect.
/// * **Seeding**: environment `i` owns a generator seeded with `seed + i` (wrapping), exactly as
///   `Env::new(cfg, seed + i)` would.
/// * **Autoreset** (Gymnasium's `SAME_STEP` mode): when environment `i` terminates or truncates
///   in a step, its final observation and true state are stored in
///   [`BatchEnv::final_observations`] / [`BatchEnv::final_states`], it is reset at once from its
///   own generator (as `Env::reset(None)` would), and the observation returned for it is the first
///   observation of the new episode. `rewards`, `terminated` and `truncated` belong to the step
///   that ended the episode.
/// * **Equivalence**: every environment gives exactly the bits that a scalar [`crate::Env`] with
///   the same seed gives when it is reset with `reset(None)` after each episode (tested).
/// * **No allocation per step**: all buffers are allocated by [`BatchEnv::new`].
///
/// The nominal configuration ([`EnvConfig::is_nominal`]) takes a fast path that shares one set of
/// coefficients; sensor models, disturbances and randomisation take a per-environment path with
/// the same arithmetic as [`crate::Env`].
#[derive(Debug, Clone)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct BatchEnv {
    cfg: EnvConfig,
    coeffs: Coeffs,
    nominal: bool,
    x: Vec<f64>,
    alpha: Vec<f64>,
    x_dot: Vec<f64>,
    alpha_dot: Vec<f64>,
    steps: Vec<u32>,
    rngs: Vec<SipRng>,
    lanes: Vec<Lane>,
    obs: Vec<f64>,
    rewards: Vec<f64>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    voltages: Vec<f64>,
    final_obs: Vec<f64>,
    final_state: Vec<f64>,
    autoreset: Autoreset,
    ended: Vec<bool>,
    /// The nominal kernel's scratch: a block's sines, then its cosines. Not state, so not
    /// serialised; allocated here so that no step fills a fresh buffer.
    #[cfg_attr(feature = "serde", serde(skip, default = "trig_scratch"))]
    trig: Vec<f64>,
}

fn trig_scratch() -> Vec<f64> {
    vec![0.0; 2 * BLOCK]
}

impl BatchEnv {
    /// `n` environments (n >= 1) with generators seeded `seed + i`, each reset once.
    pub fn new(cfg: EnvConfig, n: usize, seed: u64) -> Result<Self> {
        cfg.validate()?;
        if n == 0 {
            return Err(Error::config("num_envs", "must be >= 1"));
        }
        let mut b = Self {
            cfg,
            coeffs: cfg.params.coefficients(),
            nominal: cfg.is_nominal(),
            x: vec![0.0; n],
            alpha: vec![0.0; n],
            x_dot: vec![0.0; n],
            alpha_dot: vec![0.0; n],
            steps: vec![0; n],
            rngs: (0..n).map(|i| SipRng::seed_from_u64(seed.wrapping_add(i as u64))).collect(),
            lanes: vec![Lane::new(&cfg); n],
            obs: vec![0.0; 4 * n],
            rewards: vec![0.0; n],
            terminated: vec![false; n],
            truncated: vec![false; n],
            voltages: vec![0.0; n],
            final_obs: vec![0.0; 4 * n],
            final_state: vec![0.0; 4 * n],
            autoreset: Autoreset::SameStep,
            ended: vec![false; n],
            trig: trig_scratch(),
        };
        for i in 0..n {
            b.reset_lane(i);
        }
        Ok(b)
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.x.len()
    }

    /// Check a batch rebuilt from its serde form (a pickle): a valid configuration, at least one
    /// environment, every per-environment array of the same length, finite states, and the
    /// nominal fast path only for a nominal configuration. A batch built by [`BatchEnv::new`]
    /// always passes.
    pub fn check_restored(&self) -> Result<()> {
        self.cfg.validate()?;
        let n = self.x.len();
        let lens = [
            self.alpha.len(),
            self.x_dot.len(),
            self.alpha_dot.len(),
            self.steps.len(),
            self.rngs.len(),
            self.lanes.len(),
            self.rewards.len(),
            self.terminated.len(),
            self.truncated.len(),
            self.voltages.len(),
            self.ended.len(),
        ];
        let quads = [self.obs.len(), self.final_obs.len(), self.final_state.len()];
        if n == 0 || lens.iter().any(|&l| l != n) || quads.iter().any(|&l| l != 4 * n) {
            return Err(Error::config("num_envs", "the restored arrays disagree in length"));
        }
        if !(all_finite(&self.x) && all_finite(&self.alpha) && all_finite(&self.x_dot) && all_finite(&self.alpha_dot)) {
            return Err(Error::config("state", "must be finite"));
        }
        if self.nominal != self.cfg.is_nominal() || self.coeffs != self.cfg.params.coefficients() {
            return Err(Error::config("params", "the restored coefficients disagree with the parameters"));
        }
        for lane in &self.lanes {
            lane.check_restored(&self.cfg)?;
        }
        Ok(())
    }

    /// Always false (a batch has at least one environment).
    pub fn is_empty(&self) -> bool {
        false
    }

    /// The configuration.
    pub fn config(&self) -> &EnvConfig {
        &self.cfg
    }

    /// Reset environment `i` (reseeded `seed + i` first when `seed` is given).
    fn reset_one(&mut self, i: usize, seed: Option<u64>) {
        if let Some(seed) = seed {
            self.rngs[i] = SipRng::seed_from_u64(seed.wrapping_add(i as u64));
        }
        self.reset_lane(i);
        self.clear(i);
    }

    /// Start environment `i`'s episode at the true state `s` instead of its drawn one (after a
    /// reset: the episode's parameters stay), as [`crate::Env::reset_to`] does. Errors:
    /// [`Error::LengthMismatch`] for `i >= len()`, [`Error::NonFiniteState`]; nothing changes.
    pub fn reset_lane_to(&mut self, i: usize, s: State) -> Result<()> {
        if i >= self.len() {
            return Err(Error::LengthMismatch);
        }
        if !s.is_finite() {
            return Err(Error::NonFiniteState);
        }
        let obs = if self.nominal { s } else { self.lanes[i].observe_reset(&self.cfg, &s, &mut self.rngs[i]) };
        self.set_state(i, s);
        self.obs[4 * i..4 * i + 4].copy_from_slice(&obs.to_array());
        self.steps[i] = 0;
        self.clear(i);
        Ok(())
    }

    fn reset_lane(&mut self, i: usize) {
        let (s, obs) = if self.nominal {
            let s = draw_initial(&self.cfg, &mut self.rngs[i]);
            (s, s)
        } else {
            self.lanes[i].begin(&self.cfg, &mut self.rngs[i])
        };
        self.set_state(i, s);
        self.obs[4 * i..4 * i + 4].copy_from_slice(&obs.to_array());
        self.steps[i] = 0;
    }

    fn set_state(&mut self, i: usize, s: State) {
        self.x[i] = s.x;
        self.alpha[i] = s.alpha;
        self.x_dot[i] = s.x_dot;
        self.alpha_dot[i] = s.alpha_dot;
    }

    /// The parameters of environment `i`'s current episode (its own draw under randomisation).
    pub fn params(&self, i: usize) -> &crate::Params {
        &self.lanes[i].params
    }

    /// The true state of environment `i`.
    pub fn state(&self, i: usize) -> State {
        State::new(self.x[i], self.alpha[i], self.x_dot[i], self.alpha_dot[i])
    }

    /// Step every environment with its voltage (V, clipped to the limit), then autoreset the
    /// ones that ended.
    ///
    /// Errors (nothing changes): [`Error::LengthMismatch`] when `volts.len() != len()`,
    /// [`Error::NonFiniteVoltage`] when any voltage is NaN or infinite.
    pub fn step(&mut self, volts: &[f64]) -> Result<()> {
        if volts.len() != self.len() {
            return Err(Error::LengthMismatch);
        }
        if !all_finite(volts) {
            return Err(Error::NonFiniteVoltage);
        }
        if self.autoreset == Autoreset::Disabled && self.ended.iter().any(|e| *e) {
            return Err(Error::EpisodeOver);
        }
        if self.nominal {
            // The kernels step every lane; a lane that waits for its reset is reset below, and
            // the nominal path draws nothing from its generator while stepping.
            match self.cfg.integrator {
                Integrator::SemiImplicitEuler => self.step_nominal::<0>(volts),
                Integrator::ExplicitEuler => self.step_nominal::<1>(volts),
                Integrator::Rk4 => self.step_nominal::<2>(volts),
            }
        } else {
            self.step_general(volts);
        }
        match self.autoreset {
            Autoreset::SameStep => self.autoreset(),
            Autoreset::NextStep => {
                // Those that waited are reset (which clears their flags); the others wait from
                // now on if this step ended them.
                for start in (0..self.len()).step_by(FLAGS) {
                    let waited = flagged(&self.ended, &self.ended, start);
                    for i in start..(start + FLAGS).min(self.len()) {
                        self.ended[i] = self.terminated[i] | self.truncated[i];
                    }
                    for i in set_lanes(waited, start) {
                        self.reset_one(i, None);
                    }
                }
            }
            Autoreset::Disabled => {
                for i in 0..self.len() {
                    self.ended[i] = self.terminated[i] || self.truncated[i];
                }
            }
        }
        Ok(())
    }

    /// The nominal step, dispatched at run time to the widest vector unit available within
    /// [`crate::isa`]'s limit (the same IEEE arithmetic in every version: Rust never contracts
    /// `a * b + c` into a fused multiply-add, so wider vectors change the speed, not the bits).
    fn step_nominal<const I: u8>(&mut self, volts: &[f64]) {
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        match crate::isa::active() {
            // SAFETY: `active` is never wider than `Isa::detected`, which checks every feature
            // the kernel is compiled for.
            crate::isa::Isa::Avx512 => return unsafe { self.kernel_avx512::<I>(volts) },
            // SAFETY: as above.
            crate::isa::Isa::Avx2 => return unsafe { self.kernel_avx2::<I>(volts) },
            crate::isa::Isa::Scalar => {}
        }
        self.kernel::<I>(volts)
    }

    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    #[target_feature(enable = "avx512f,avx512dq,avx512vl,avx512bw,avx512cd,avx2,avx,fma,bmi1,bmi2,lzcnt,popcnt")]
    unsafe fn kernel_avx512<const I: u8>(&mut self, volts: &[f64]) {
        self.kernel::<I>(volts)
    }

    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    #[target_feature(enable = "avx2,avx,fma,bmi1,bmi2,lzcnt,popcnt")]
    unsafe fn kernel_avx2<const I: u8>(&mut self, volts: &[f64]) {
        self.kernel::<I>(volts)
    }

    #[inline(always)]
    fn kernel<const I: u8>(&mut self, volts: &[f64]) {
        let n = self.x.len();
        let mut start = 0;
        while start < n {
            let end = (start + BLOCK).min(n);
            let r = start..end;
            let (sn, cs) = self.trig.split_at_mut(BLOCK);
            nominal_block::<I>(
                &self.cfg,
                &self.coeffs,
                sn,
                cs,
                &volts[r.clone()],
                &mut self.x[r.clone()],
                &mut self.alpha[r.clone()],
                &mut self.x_dot[r.clone()],
                &mut self.alpha_dot[r.clone()],
                &mut self.steps[r.clone()],
                &mut self.rewards[r.clone()],
                &mut self.terminated[r.clone()],
                &mut self.truncated[r.clone()],
                &mut self.voltages[r],
                &mut self.obs[4 * start..4 * end],
            );
            start = end;
        }
    }

    fn step_general(&mut self, volts: &[f64]) {
        for (i, &v) in volts.iter().enumerate() {
            if self.ended[i] {
                // Waiting for its reset (NextStep): not stepped, its generator untouched.
                continue;
            }
            let mut s = self.state(i);
            let r = self.lanes[i].advance(&self.cfg, &mut self.rngs[i], &mut s, &mut self.steps[i], v);
            self.set_state(i, s);
            self.obs[4 * i..4 * i + 4].copy_from_slice(&r.obs.to_array());
            self.rewards[i] = r.reward;
            self.terminated[i] = r.terminated;
            self.truncated[i] = r.truncated;
            self.voltages[i] = r.voltage;
        }
    }

    /// Gymnasium's `SAME_STEP` autoreset: keep the final observation and state of every
    /// environment that ended, then reset it.
    fn autoreset(&mut self) {
        for start in (0..self.len()).step_by(FLAGS) {
            for i in set_lanes(flagged(&self.terminated, &self.truncated, start), start) {
                let s = self.state(i).to_array();
                self.final_state[4 * i..4 * i + 4].copy_from_slice(&s);
                let (obs, fin) = (&self.obs, &mut self.final_obs);
                fin[4 * i..4 * i + 4].copy_from_slice(&obs[4 * i..4 * i + 4]);
                self.reset_lane(i);
            }
        }
    }

    /// Steps taken so far in each environment's current episode.
    pub fn episode_steps(&self) -> &[u32] {
        &self.steps
    }
}

/// What every batch of environments has the same ([`BatchEnv`], `DipBatchEnv`), over fields of
/// the same names and its own `reset_one(i, seed)`: the resets, the autoreset mode and the
/// outputs of the last step, rows of `$row` states (`$layout` names them).
macro_rules! lane_outputs {
    ($batch:ident, $row:literal, $layout:literal) => {
        impl $batch {
            /// Reset every environment. `Some(seed)` re-seeds environment `i` with `seed + i`
            /// first.
            pub fn reset(&mut self, seed: Option<u64>) {
                for i in 0..self.len() {
                    self.reset_one(i, seed);
                }
            }

            /// Reset the environments where `mask` is true (environment `i` reseeded with
            /// `seed + i` when `seed` is given); the others keep their episodes. Errors:
            /// [`Error::LengthMismatch`] when `mask.len() != len()`.
            pub fn reset_lanes(&mut self, mask: &[bool], seed: Option<u64>) -> Result<()> {
                if mask.len() != self.len() {
                    return Err(Error::LengthMismatch);
                }
                for (i, _) in mask.iter().enumerate().filter(|(_, m)| **m) {
                    self.reset_one(i, seed);
                }
                Ok(())
            }

            /// Environment `i`'s outputs as a reset leaves them: no reward, neither flag, no
            /// voltage, not waiting.
            fn clear(&mut self, i: usize) {
                self.rewards[i] = 0.0;
                self.terminated[i] = false;
                self.truncated[i] = false;
                self.voltages[i] = 0.0;
                self.ended[i] = false;
            }

            /// The autoreset mode (default [`Autoreset::SameStep`]).
            pub fn autoreset_mode(&self) -> Autoreset {
                self.autoreset
            }

            /// Set the autoreset mode; environments that ended and wait for a reset keep waiting.
            pub fn set_autoreset_mode(&mut self, mode: Autoreset) {
                self.autoreset = mode;
            }

            /// The environments whose episode ended and that wait for a reset (`NextStep`: at the
            /// next step; `Disabled`: at `reset_lanes`). Always false in `SameStep`.
            pub fn ended(&self) -> &[bool] {
                &self.ended
            }

            #[doc = concat!("Observations, row-major `N x ", $row, "` (`", $layout, "` per row).")]
            pub fn observations(&self) -> &[f64] {
                &self.obs
            }

            /// Rewards of the last step.
            pub fn rewards(&self) -> &[f64] {
                &self.rewards
            }

            /// Which environments terminated in the last step.
            pub fn terminated(&self) -> &[bool] {
                &self.terminated
            }

            /// Which environments were truncated in the last step.
            pub fn truncated(&self) -> &[bool] {
                &self.truncated
            }

            /// The clipped voltages applied in the last step, V.
            pub fn voltages(&self) -> &[f64] {
                &self.voltages
            }

            #[doc = concat!("Final observations (row-major `N x ", $row, "`) of the environments that ended in the")]
            /// last step (`SameStep`); rows of the others are stale.
            pub fn final_observations(&self) -> &[f64] {
                &self.final_obs
            }

            #[doc = concat!("Final true states (row-major `N x ", $row, "`) of the environments that ended in the")]
            /// last step (`SameStep`); rows of the others are stale.
            pub fn final_states(&self) -> &[f64] {
                &self.final_state
            }
        }
    };
}

pub(crate) use lane_outputs;

lane_outputs!(BatchEnv, 4, "[x, alpha, x_dot, alpha_dot]");

/// Environments per block of the nominal kernel: small enough that a block's arrays stay in L1
/// between its passes (blocks of 32, 128 and 256 measured the same or slower).
const BLOCK: usize = 64;

/// One block of at most [`BLOCK`] nominal environments, stepped with integrator `I` (0
/// semi-implicit Euler, 1 explicit Euler, 2 RK4), in the arithmetic of [`step_with`]; `sn` and
/// `cs` are scratch for the block's sines and cosines.
///
/// The block runs in passes over its environments: the sines and cosines (Euler steps only), the
/// accelerations and the update, the limits and rewards, the observation rows. Each pass keeps
/// fewer constants live than the whole step would, so the compiler keeps them in registers (on
/// AVX2's 16 as well as AVX-512's 32); every value is computed by the same operations in the same
/// order as [`crate::Env`] computes it, so the bits do not change. The slices are arguments, not
/// fields of the batch, so that the compiler knows that they do not overlap and needs no run-time
/// checks of their addresses.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn nominal_block<const I: u8>(
    cfg: &EnvConfig,
    c: &Coeffs,
    sn: &mut [f64],
    cs: &mut [f64],
    volts: &[f64],
    x: &mut [f64],
    alpha: &mut [f64],
    x_dot: &mut [f64],
    alpha_dot: &mut [f64],
    steps: &mut [u32],
    rewards: &mut [f64],
    term: &mut [bool],
    trunc: &mut [bool],
    vout: &mut [f64],
    obs: &mut [f64],
) {
    let n = volts.len().min(BLOCK);
    let (x, alpha, x_dot, alpha_dot) = (&mut x[..n], &mut alpha[..n], &mut x_dot[..n], &mut alpha_dot[..n]);
    let (steps, rewards, term, trunc, vout) =
        (&mut steps[..n], &mut rewards[..n], &mut term[..n], &mut trunc[..n], &mut vout[..n]);
    let (sn, cs) = (&mut sn[..n], &mut cs[..n]);
    let h = cfg.dt.seconds();
    if I < 2 {
        for j in 0..n {
            (sn[j], cs[j]) = sin_cos(alpha[j]);
        }
    }
    for j in 0..n {
        let v = clamp_sym(volts[j], cfg.voltage_limit);
        let s0 = State::new(x[j], alpha[j], x_dot[j], alpha_dot[j]);
        let s = match I {
            0 | 1 => {
                let (xdd, add) = accel_trig(c, s0.x_dot, sn[j], cs[j], s0.alpha_dot, v, 0.0);
                euler_update(I == 0, h, &s0, xdd, add)
            }
            _ => step_with(c, Integrator::Rk4, h, s0, v, 0.0),
        };
        x[j] = s.x;
        alpha[j] = s.alpha;
        x_dot[j] = s.x_dot;
        alpha_dot[j] = s.alpha_dot;
        vout[j] = v;
    }
    for j in 0..n {
        let s = State::new(x[j], alpha[j], x_dot[j], alpha_dot[j]);
        let k = steps[j] + 1;
        steps[j] = k;
        let (te, tr) = outcome(cfg, &s, k);
        term[j] = te;
        trunc[j] = tr;
        rewards[j] = if te { 0.0 } else { 1.0 };
    }
    for (j, o) in obs[..4 * n].chunks_exact_mut(4).enumerate() {
        o[0] = x[j];
        o[1] = alpha[j];
        o[2] = x_dot[j];
        o[3] = alpha_dot[j];
    }
}

/// Environments per word of flags ([`flagged`], [`set_lanes`]).
const FLAGS: usize = 64;

/// Bit `k` set where `a[start + k] | b[start + k]`, for the (at most) [`FLAGS`] environments from
/// `start`: found without a branch per environment. About one environment in twenty ends in a
/// step, at random, so a branch per environment would be mispredicted at nearly every end; the
/// loops over the set bits mispredict about once per 64.
#[inline(always)]
fn flagged(a: &[bool], b: &[bool], start: usize) -> u64 {
    let end = (start + FLAGS).min(a.len());
    let (a, b) = (&a[start..end], &b[start..end]);
    let mut mask = 0u64;
    for (k, (a, b)) in a.chunks(8).zip(b.chunks(8)).enumerate() {
        mask |= bits_of(a, b) << (8 * k);
    }
    mask
}

/// The environments `start + k` for the set bits `k` of `mask` (from [`flagged`]), lowest first.
#[inline(always)]
fn set_lanes(mut mask: u64, start: usize) -> impl Iterator<Item = usize> {
    core::iter::from_fn(move || {
        (mask != 0).then(|| {
            let k = mask.trailing_zeros() as usize;
            mask &= mask - 1;
            start + k
        })
    })
}

/// Bit `k` set where `a[k] | b[k]` (at most 8 flags each): the flags as the bytes of a word,
/// gathered into its top byte by one multiplication (each byte's bit lands on its own bit, with no
/// carries between them).
#[inline(always)]
fn bits_of(a: &[bool], b: &[bool]) -> u64 {
    let word = |f: &[bool]| match <&[bool; 8]>::try_from(f) {
        Ok(f) => u64::from_le_bytes(f.map(u8::from)),
        Err(_) => f.iter().enumerate().fold(0, |w, (k, &f)| w | (u64::from(f) << (8 * k))),
    };
    (word(a) | word(b)).wrapping_mul(0x0102_0408_1020_4080) >> 56
}

/// What [`BatchEnv::step`] does with an environment whose episode ended (Gymnasium's
/// autoreset modes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Autoreset {
    /// Reset it within the step that ended it; the last observation and state are kept in
    /// [`BatchEnv::final_observations`] / [`BatchEnv::final_states`] (Gymnasium `SAME_STEP`).
    /// The default.
    #[default]
    SameStep,
    /// The next step resets it instead of stepping it: that step returns its first observation,
    /// reward 0 and neither flag (Gymnasium `NEXT_STEP`).
    NextStep,
    /// Never: an ended environment waits for [`BatchEnv::reset_lanes`]; stepping the batch while
    /// one waits is [`Error::EpisodeOver`] (Gymnasium `DISABLED`).
    Disabled,
}
