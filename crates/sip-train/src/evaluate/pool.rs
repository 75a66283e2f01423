//! The statistics of a scenario, pooled over every step of every episode (the true state, not
//! the observation): one pool for both pendulums, its episodes run by the one episode runner
//! ([`super::runner::run_episode`]).
//!
//! Per step: the largest |x| and each link's largest |angle| (wrapped to (-pi, pi] on the
//! swing-up), the sums of x^2 and of the applied voltage's square, the largest |V| applied, and
//! the steps whose command (the controller's, before clipping) reached the voltage limit. Per
//! episode: survival and its length, the settling time after a tap (until the judged angle,
//! [`Tilt::tilt`], wrapped on the swing-up, last leaves the band), and on the swing-up the time
//! from which it stayed upright when it ended upright ([`Success::SWING_UP`]).

use super::runner::{EpisodeEnd, StepRecord, run_episode};
use crate::Error;
use crate::task::env::Tilt;
use crate::task::success::{Success, SuccessTracker};
use serde::Serialize;
use sip_control::Controller;
use sip_control::swingup::wrap_angle;
use sip_dynamics::dip::DipState;
use sip_dynamics::{Environment, State};

/// The settling-time statistic after a tap.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Settle {
    /// Time of the tap, s.
    pub time: f64,
    /// The band |alpha| must stay inside, deg.
    pub band_deg: f64,
}

/// Swing-up statistics of a scenario (the angle wrapped to (-pi, pi]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SwingUpReport {
    /// Episodes that ended within [`SWING_UP_BAND_DEG`](crate::task::success::SWING_UP_BAND_DEG) of upright for the last
    /// [`SWING_UP_HOLD_S`](crate::task::success::SWING_UP_HOLD_S) s, on the track.
    pub succeeded: u32,
    /// `succeeded / episodes`.
    pub success_rate: f64,
    /// Median over the successful episodes of the time after which the pendulum stayed within
    /// the band, s.
    pub median_time_to_upright_s: Option<f64>,
    /// The longest such time, s.
    pub max_time_to_upright_s: Option<f64>,
    /// Largest |x| over every step of every episode, m.
    pub max_abs_x_m: f64,
}

impl SwingUpReport {
    /// The report of `episodes` episodes of which those that succeeded stayed within the band
    /// after the times `times` (s, any order), the cart within `max_abs_x_m`.
    pub fn of(times: &[f64], episodes: u32, max_abs_x_m: f64) -> Self {
        let mut t = times.to_vec();
        t.sort_by(f64::total_cmp);
        SwingUpReport {
            succeeded: t.len() as u32,
            success_rate: t.len() as f64 / episodes.max(1) as f64,
            median_time_to_upright_s: (!t.is_empty()).then(|| t[t.len() / 2]),
            max_time_to_upright_s: t.last().copied(),
            max_abs_x_m,
        }
    }
}

/// A plant's state as the pool reads it: its `L` link angles from upright, rad.
pub(crate) trait Links<const L: usize>: Tilt {
    /// Each link's angle from upright, rad.
    fn links(&self) -> [f64; L];
}

impl Links<1> for State {
    #[inline]
    fn links(&self) -> [f64; 1] {
        [self.alpha]
    }
}

impl Links<2> for DipState {
    #[inline]
    fn links(&self) -> [f64; 2] {
        [self.alpha1, self.alpha2]
    }
}

/// The pooled statistics of the episodes run so far, of a plant of `L` links.
pub(crate) struct Pool<const L: usize> {
    /// Episodes run to their end (not the interrupted one).
    pub episodes: u32,
    /// Episodes that survived their whole length.
    pub survived: u32,
    survival_s: f64,
    steps: u64,
    saturated: u64,
    /// Each link's largest |angle|, rad.
    pub max_link: [f64; L],
    max_x: f64,
    sum_x2: f64,
    sum_v2: f64,
    max_v: f64,
    settle_sum: f64,
    settled: u32,
    swing: bool,
    /// The swing-up: the times after which the episodes that ended upright stayed so, s.
    pub swing_times: Vec<f64>,
    /// An episode was interrupted: the figures cover the episodes before it.
    pub interrupted: bool,
}

impl<const L: usize> Default for Pool<L> {
    fn default() -> Self {
        Self {
            episodes: 0,
            survived: 0,
            survival_s: 0.0,
            steps: 0,
            saturated: 0,
            max_link: [0.0; L],
            max_x: 0.0,
            sum_x2: 0.0,
            sum_v2: 0.0,
            max_v: 0.0,
            settle_sum: 0.0,
            settled: 0,
            swing: false,
            swing_times: Vec::new(),
            interrupted: false,
        }
    }
}

impl<const L: usize> Pool<L> {
    /// Run one episode of `ctrl` on `env` from `initial` (`None`: the environment's draw) for
    /// `steps` steps, `swing` when the task is the swing-up, pooling its statistics; `on_step`
    /// sees every step too (a trace). `Ok(true)` when it survived.
    #[allow(clippy::too_many_arguments)]
    pub fn episode<E: Environment<N>, const N: usize>(
        &mut self,
        ctrl: &mut dyn Controller<N>,
        env: &mut E,
        initial: Option<E::State>,
        steps: u32,
        swing: bool,
        settle: Option<Settle>,
        on_step: &mut dyn FnMut(&StepRecord<E::State>),
        interrupted: &dyn Fn() -> bool,
    ) -> Result<bool, Error>
    where
        E::State: Links<L>,
    {
        let limit = env.voltage_limit();
        let dt = env.period().seconds();
        let band = settle.map(|s| (s.time, s.band_deg.to_radians()));
        let mut last_outside: Option<f64> = None;
        self.swing |= swing;
        let mut judge = swing.then(|| SuccessTracker::new(Success::SWING_UP));
        let end = run_episode(ctrl, env, initial, steps, interrupted, &mut |r: &StepRecord<E::State>| {
            on_step(r);
            if r.step == 0 {
                return;
            }
            let s = r.state;
            self.steps += 1;
            self.saturated += u64::from(r.command.abs() >= limit);
            for (max, a) in self.max_link.iter_mut().zip(s.links()) {
                *max = max.max(if swing { wrap_angle(a) } else { a }.abs());
            }
            let x = s.cart();
            self.max_x = self.max_x.max(x.abs());
            if let Some(j) = judge.as_mut() {
                j.observe(r.t, s.tilt());
            }
            self.sum_x2 += x * x;
            self.sum_v2 += r.voltage * r.voltage;
            self.max_v = self.max_v.max(r.voltage.abs());
            if let Some((tap_t, band)) = band
                && r.t >= tap_t
            {
                let tilt = if swing { wrap_angle(s.tilt()) } else { s.tilt() };
                if tilt.abs() > band {
                    last_outside = Some(r.t);
                }
            }
        })?;
        if let EpisodeEnd::Interrupted(_) = end {
            self.interrupted = true;
            return Ok(false);
        }
        let survived = end == EpisodeEnd::Survived;
        self.episodes += 1;
        self.survived += u32::from(survived);
        self.survival_s += end.survived_steps(steps) as f64 * dt;
        if let (Some((tap_t, _)), true) = (band, survived) {
            let end = steps as f64 * dt;
            let settle_s = match last_outside {
                // Still outside the band at the end: not settled.
                Some(t) if t >= end - 0.5 * dt => None,
                Some(t) => Some(t - tap_t),
                None => Some(0.0),
            };
            if let Some(s) = settle_s {
                self.settle_sum += s;
                self.settled += 1;
            }
        }
        if let Some(j) = judge.filter(|j| j.succeeded(end, steps, dt)) {
            self.swing_times.push(j.held_since());
        }
        Ok(survived)
    }

    /// `survived / episodes`.
    pub fn survival_rate(&self) -> f64 {
        self.survived as f64 / self.episodes.max(1) as f64
    }

    /// Mean time survived, s.
    pub fn mean_survival_s(&self) -> f64 {
        self.survival_s / self.episodes.max(1) as f64
    }

    /// RMS cart position, m.
    pub fn rms_x_m(&self) -> f64 {
        (self.sum_x2 / self.steps.max(1) as f64).sqrt()
    }

    /// RMS applied voltage, V.
    pub fn rms_volts(&self) -> f64 {
        (self.sum_v2 / self.steps.max(1) as f64).sqrt()
    }

    /// Largest |applied voltage|, V.
    pub fn max_abs_volts(&self) -> f64 {
        self.max_v
    }

    /// Fraction of steps whose command reached the voltage limit.
    pub fn saturated_fraction(&self) -> f64 {
        self.saturated as f64 / self.steps.max(1) as f64
    }

    /// With a settling statistic (`settle`): the mean settling time of the episodes that settled
    /// (`None` when none did), and how many did; `(None, None)` without.
    pub fn settling(&self, settle: bool) -> (Option<f64>, Option<u32>) {
        let mean = (settle && self.settled > 0).then(|| self.settle_sum / self.settled as f64);
        (mean, settle.then_some(self.settled))
    }

    /// The swing-up's report, when an episode ran on the swing-up.
    pub fn swingup(&self) -> Option<SwingUpReport> {
        self.swing.then(|| SwingUpReport::of(&self.swing_times, self.episodes, self.max_x))
    }
}
