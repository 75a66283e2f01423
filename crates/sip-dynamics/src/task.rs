//! The task of an episode, the dynamics' side of it on one screen: where an episode starts,
//! when it ends, and what a step earns. The training's side of each task (the policy's inputs,
//! the gate, the evaluation) is `sip_train::task`.
//!
//! | task | start | terminates | reward of a surviving step |
//! |---|---|---|---|
//! | `balance` (the paper's) | the reset box around upright | `|alpha| > alpha_limit` or `|x| > x_limit` | `alive` |
//! | `swingup` | the reset box around hanging (`alpha + pi`) | `|x| > x_limit` (the angle is free) | `alive (1 + cos alpha) / 2` |
//!
//! A non-finite state terminates either. From the reward of a surviving step the penalties of
//! [`RewardWeights`] are subtracted; the failing step earns `failure`.

use crate::eom::State;
use crate::math::{abs, sin_cos};
use crate::{Error, Result, SipRng};
use rand::Rng;

/// What an episode asks of the controller.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Task {
    /// Keep the pendulum upright (the paper's task): start near upright, fail beyond
    /// `alpha_limit` or off the track; reward 1 per surviving step.
    #[default]
    #[cfg_attr(feature = "serde", serde(rename = "balance"))]
    Balance,
    /// Swing the pendulum up from hanging and balance it (the self-erecting pendulum): start
    /// near hanging (`alpha = pi` plus the reset box's `alpha`), no angle limit (`alpha` is not
    /// wrapped), fail only off the track; reward `(1 + cos alpha) / 2` per surviving step (1
    /// upright, 0 hanging), 0 for the failing step.
    #[cfg_attr(feature = "serde", serde(rename = "swingup"))]
    SwingUp,
}

impl Task {
    /// Every task.
    pub const ALL: [Task; 2] = [Task::Balance, Task::SwingUp];

    /// `balance` or `swingup`.
    pub const fn name(self) -> &'static str {
        match self {
            Task::Balance => "balance",
            Task::SwingUp => "swingup",
        }
    }

    /// Inverse of [`Task::name`].
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|t| t.name() == s)
    }
}

/// The swing-up episode length, steps (15 s at 50 Hz).
pub const SWING_UP_STEPS: u32 = 750;

/// The weights of the reward: the survival reward of the paper (`alive = 1`, every penalty 0,
/// `failure = 0`), and the physically based terms its future work names. For a step that
/// survives, with the true state after it and the voltage applied during it:
///
/// ```text
/// r = alive_term - x (x / x_limit)^2 - x_dot (x_dot / 1 m/s)^2 - alpha (alpha / alpha_limit)^2
///                - alpha_dot (alpha_dot / 1 rad/s)^2 - volts (V / voltage_limit)^2
/// ```
///
/// with `alive_term` the task's ([`Task::reward`]), and `failure` for the step that fails.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct RewardWeights {
    /// Reward of a surviving step (the task's alive term is scaled by it). Default 1.
    pub alive: f64,
    /// Reward of the failing step. Default 0 (the paper's; Gymnasium's CartPole gives 1).
    pub failure: f64,
    /// Weight of the squared cart position (per x_limit). Default 0.
    pub x: f64,
    /// Weight of the squared cart velocity (per m/s). Default 0.
    pub x_dot: f64,
    /// Weight of the squared angle (per alpha_limit; the balance task only). Default 0.
    pub alpha: f64,
    /// Weight of the squared angular velocity (per rad/s). Default 0.
    pub alpha_dot: f64,
    /// Weight of the squared voltage (per voltage limit). Default 0.
    pub volts: f64,
}

impl Default for RewardWeights {
    fn default() -> Self {
        Self { alive: 1.0, failure: 0.0, x: 0.0, x_dot: 0.0, alpha: 0.0, alpha_dot: 0.0, volts: 0.0 }
    }
}

impl RewardWeights {
    /// Every weight finite and >= 0, `alive` > 0, `failure` finite; the error names the field.
    pub fn validate(&self) -> Result<()> {
        if !(self.alive.is_finite() && self.alive > 0.0) {
            return Err(Error::config("reward.alive", "must be finite and > 0"));
        }
        if !self.failure.is_finite() {
            return Err(Error::config("reward.failure", "must be finite"));
        }
        for (name, w) in [
            ("reward.x", self.x),
            ("reward.x_dot", self.x_dot),
            ("reward.alpha", self.alpha),
            ("reward.alpha_dot", self.alpha_dot),
            ("reward.volts", self.volts),
        ] {
            if !(w.is_finite() && w >= 0.0) {
                return Err(Error::config(name, "must be finite and >= 0"));
            }
        }
        Ok(())
    }
}

/// The limits a task's episodes are judged and rewarded by: where it fails, and the voltage
/// limit (the reward's normalisers).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// The cart's limit, m.
    pub x: f64,
    /// The pendulum's limit from upright, rad (the balance task's).
    pub alpha: f64,
    /// The voltage limit, V.
    pub volts: f64,
}

impl Task {
    /// The reward of one step ending in `s` with `volts` applied during it ([`RewardWeights`];
    /// `failed`: the step that terminated). The alive term: `alive` for the balance,
    /// `alive (1 + cos alpha) / 2` for the swing-up (1 upright, 0 hanging).
    #[inline]
    pub fn reward(self, w: &RewardWeights, s: &State, volts: f64, failed: bool, limits: &Limits) -> f64 {
        if failed {
            return w.failure;
        }
        let sq = |v: f64| v * v;
        let alive = match self {
            Task::Balance => w.alive,
            Task::SwingUp => w.alive * (0.5 * (1.0 + sin_cos(s.alpha).1)),
        };
        alive
            - w.x * sq(s.x / limits.x)
            - w.x_dot * sq(s.x_dot)
            - w.alpha * sq(s.alpha / limits.alpha)
            - w.alpha_dot * sq(s.alpha_dot)
            - w.volts * sq(volts / limits.volts)
    }

    /// Does the episode end at `s` (beyond the limits, or a non-finite state)?
    #[inline(always)]
    pub fn terminated(self, s: &State, limits: &Limits) -> bool {
        let angle_ok = match self {
            Task::Balance => abs(s.alpha) <= limits.alpha,
            Task::SwingUp => s.alpha.is_finite(),
        };
        !(abs(s.x) <= limits.x && angle_ok && s.x_dot.is_finite() && s.alpha_dot.is_finite())
    }

    /// Draw an initial state from the reset box `[low, high]` (one uniform draw per component,
    /// in state order), around the task's starting point.
    pub fn draw_initial(self, low: &[f64; 4], high: &[f64; 4], rng: &mut SipRng) -> State {
        let mut a = [0.0; 4];
        for (i, v) in a.iter_mut().enumerate() {
            let u: f64 = rng.random();
            *v = low[i] + (high[i] - low[i]) * u;
        }
        if self == Task::SwingUp {
            a[1] += core::f64::consts::PI;
        }
        State::from_array(a)
    }
}
