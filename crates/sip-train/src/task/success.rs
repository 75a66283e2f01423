//! When an episode is a success: the rule of a task's gate and of its held-out evaluation, and
//! the tracker that applies it step by step. A leaf of the crate: the tasks, the gate and the
//! evaluation's statistics all take it from here.

use crate::evaluate::runner::EpisodeEnd;

/// A swing-up succeeds when the pendulum stays within this angle of upright, deg, ...
pub const SWING_UP_BAND_DEG: f64 = 10.0;
/// ... for the last this many seconds of the episode, without leaving the track.
pub const SWING_UP_HOLD_S: f64 = 3.0;

/// When a validation episode is a success.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Success {
    /// It survived its whole length.
    Survived,
    /// It survived, and the pendulum stayed within `band_deg` of upright (the angle wrapped to
    /// (-pi, pi]) for the last `hold_s` seconds.
    HeldUpright {
        /// The band around upright, deg.
        band_deg: f64,
        /// How long the pendulum must stay in it at the end, s.
        hold_s: f64,
    },
}

impl Success {
    /// The swing-up's rule, either pendulum's: within [`SWING_UP_BAND_DEG`] of upright for the
    /// last [`SWING_UP_HOLD_S`] (the gate's, and every swing-up evaluation's).
    pub const SWING_UP: Success = Success::HeldUpright { band_deg: SWING_UP_BAND_DEG, hold_s: SWING_UP_HOLD_S };
}

/// Follows one episode for its [`Success`]: fed every step's time and angle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SuccessTracker {
    rule: Success,
    last_outside: f64,
}

impl SuccessTracker {
    /// A tracker of `rule` for an episode starting now.
    pub fn new(rule: Success) -> Self {
        Self { rule, last_outside: 0.0 }
    }

    /// The state at time `t` (s) after the start.
    #[inline]
    pub fn observe(&mut self, t: f64, alpha: f64) {
        if let Success::HeldUpright { band_deg, .. } = self.rule
            && sip_control::swingup::wrap_angle(alpha).abs() > band_deg.to_radians()
        {
            self.last_outside = t;
        }
    }

    /// The last time the pendulum was outside the band (0 for none, or for [`Success::Survived`]),
    /// s: of an episode that held it upright, its time to upright.
    pub fn held_since(&self) -> f64 {
        self.last_outside
    }

    /// The verdict on an episode of `steps` steps of `dt` that ended as `end`.
    pub fn succeeded(&self, end: EpisodeEnd, steps: u32, dt: f64) -> bool {
        if end != EpisodeEnd::Survived {
            return false;
        }
        match self.rule {
            Success::Survived => true,
            Success::HeldUpright { hold_s, .. } => self.last_outside <= steps as f64 * dt - hold_s + 0.5 * dt,
        }
    }
}
