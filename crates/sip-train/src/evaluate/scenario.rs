//! The evaluation scenarios of `sip eval`: one controller, the same seeded episodes, the
//! statistics a control engineer compares controllers by.
//!
//! | scenario | what changes from the nominal plant | episode |
//! |---|---|---|
//! | `nominal` | nothing; initial state from the reset box U(-0.05, 0.05)^4 | 10 s |
//! | `long` | nothing (the paper's real-rig trial lasted over 5 minutes) | 300 s |
//! | `tap` | a pendulum tap (`alpha_dot` jumps by `tap_alpha_dot`, default 0.5 rad/s) at 10 s | 20 s |
//! | `noise` | quantised encoders, noise 0.5 mm / 2 mrad, velocities by the 50 rad/s Tustin filter | 30 s |
//! | `delay` | the command lands one sample late (a digital controller's computation time) | 30 s |
//! | `play` | motor play as a voltage dead-band (default 0.5 V half-width) | 30 s |
//! | `play-1v` | motor play of 1 V | 30 s |
//! | `mismatch` | pole length `lp` x 0.8, cart mass `M` x 0.6 (no extra weight); designs stay nominal | 30 s |
//! | `plants` | every uncertain parameter drawn per episode within +-30 % (their own seed stream) | 30 s |
//! | `sensing` | the rig's measurement and delay together: `noise`'s encoders and filter and `delay`'s late command | 30 s |
//! | `rig` | all at once: `noise`'s encoders and filter (no extra noise), `delay`, `plants` at +-20 %, 0.5 V play, random taps of up to 0.5 rad/s every 4 s on average | 30 s |
//! | `full` | every imperfection at the default training's full magnitude at once: the encoders and filter, one sample of delay, `plants` at +-30 %, 1 V of play in every episode, random taps of up to 0.8 rad/s every 4 s on average, and a sample period jittered by +-10 % | 30 s |
//! | `family` | Quanser's four IP02 configurations (the long and the medium pendulum, the cart with and without its weight), episode `i` on member `i mod 4`, under the encoders, the filter and one sample of delay; the nominal plant ignored | 30 s |
//! | `region` | initial angle swept at rest, then initial angular rate swept at upright (both signs) | 10 s each |
//!
//! The double pendulum takes the same scenarios by the same names, those its environment
//! models ([`Scenario::DOUBLE`]; [`super::double`] runs them), and each task lists its own
//! ([`crate::task::TaskInfo::scenarios`]).
//!
//! Every episode scenario is a [`ScenarioSpec`] (an environment, a number of episodes, their
//! length and where they start), run by [`run_spec`] through the one episode runner
//! ([`super::runner::run_episode`]); the post-training balance and tap tests of `train` are specs
//! too.
//!
//! Statistics pool every step of every episode (the true state, not the observation):
//! survival rate, mean survival time, max |alpha|, RMS x, RMS and max |V| of the applied voltage,
//! the fraction of steps whose command reached the voltage limit, and for `tap` the settling
//! time: from the tap until |alpha| last leaves a band of `settle_band_deg` (default 1 deg).
//! For `region`: the largest |alpha_0| (with zero rate) and |alpha_dot_0| (at zero angle) such
//! that every grid point up to it balances for 10 s.

use crate::Error;
use crate::evaluate::pool::Pool;
pub use crate::evaluate::pool::{Settle, SwingUpReport};
use crate::evaluate::runner::{StepRecord, TracePoint};
use crate::train::common::derive_seed;
use crate::train::conditions::RandomizeConfig;
use rand::SeedableRng;
use serde::Serialize;
use sip_control::Controller;
use sip_dynamics::{
    DisturbanceConfig, Env, EnvConfig, Pendulum, RandomTaps, Randomization, SensorConfig, SipRng, State, Tap, Task,
};

/// The stream tag of the `plants` and `rig` scenarios' parameter draws.
pub const PLANTS_STREAM: u64 = 4242;

/// One evaluation scenario (see the [module docs](self)).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Scenario {
    /// 10 s from the reset distribution.
    Nominal,
    /// 5 minutes from the reset distribution.
    Long,
    /// A pendulum tap 10 s in.
    Tap,
    /// Sensor noise, quantisation and filtered velocity estimates.
    Noise,
    /// One sample of actuation delay.
    Delay,
    /// Motor play.
    Play,
    /// Motor play of 1 V.
    Play1V,
    /// Pole length and cart mass off.
    Mismatch,
    /// A distribution of plants.
    Plants,
    /// The rig's measurement and delay together.
    Sensing,
    /// The rig's imperfections together.
    Rig,
    /// Every imperfection at the training's full magnitude.
    Full,
    /// The IP02 family.
    Family,
    /// Region-of-attraction sweep.
    Region,
}

impl Scenario {
    /// Every scenario, in table order: the single pendulum's balance takes them all.
    pub const ALL: [Scenario; 14] = [
        Scenario::Nominal,
        Scenario::Long,
        Scenario::Tap,
        Scenario::Noise,
        Scenario::Delay,
        Scenario::Play,
        Scenario::Play1V,
        Scenario::Mismatch,
        Scenario::Plants,
        Scenario::Sensing,
        Scenario::Rig,
        Scenario::Full,
        Scenario::Family,
        Scenario::Region,
    ];

    /// The scenarios the verdict "fit for the rig" judges (`full` and `family` are reported
    /// beside it: harder than the rig a policy is deployed on, or another plant; `sensing` too,
    /// its two imperfections being judged one by one and within `rig`).
    pub const fn in_verdict(self) -> bool {
        !matches!(self, Scenario::Full | Scenario::Family | Scenario::Region | Scenario::Sensing)
    }

    /// The double pendulum's scenarios, in table order: those its environment models (not
    /// `long`, `play-1v`, `full` or `family`).
    pub const DOUBLE: [Scenario; 10] = [
        Scenario::Nominal,
        Scenario::Tap,
        Scenario::Noise,
        Scenario::Delay,
        Scenario::Play,
        Scenario::Mismatch,
        Scenario::Plants,
        Scenario::Sensing,
        Scenario::Rig,
        Scenario::Region,
    ];

    /// The scenarios of the double pendulum's swing-up: every one of [`Scenario::DOUBLE`] but
    /// `region` (whose starts are near upright), its last.
    pub const DOUBLE_SWING_UP: &'static [Scenario] = Self::DOUBLE.as_slice().split_at(Self::DOUBLE.len() - 1).0;

    /// The scenarios of the swing-up task (15 s episodes from near hanging; `plants` within
    /// [`SWING_UP_PLANTS_FRACTION`]).
    pub const SWING_UP: [Scenario; 5] =
        [Scenario::Nominal, Scenario::Noise, Scenario::Delay, Scenario::Plants, Scenario::Play];

    /// The scenarios of `pendulum`'s `task`, in table order (what each task's `TaskInfo` lists).
    pub const fn of(pendulum: Pendulum, task: Task) -> &'static [Scenario] {
        match (pendulum, task) {
            (Pendulum::Single, Task::Balance) => &Self::ALL,
            (Pendulum::Single, Task::SwingUp) => &Self::SWING_UP,
            (Pendulum::Double, Task::Balance) => &Self::DOUBLE,
            (Pendulum::Double, Task::SwingUp) => Self::DOUBLE_SWING_UP,
        }
    }

    /// The scenarios of `names` for `pendulum`'s `task`, in the order given, each once; all of
    /// the task's ([`Scenario::of`]) when `names` is empty. A name that is not one of them is
    /// refused: "`X` is not a scenario of the single pendulum's balance (those are ...)".
    pub fn select<S: AsRef<str>>(names: &[S], pendulum: Pendulum, task: Task) -> Result<Vec<Scenario>, String> {
        let all = Self::of(pendulum, task);
        let mut scenarios: Vec<Scenario> = Vec::new();
        for name in names {
            let name = name.as_ref();
            let Some(s) = Scenario::from_name(name).filter(|s| all.contains(s)) else {
                let names: Vec<&str> = all.iter().map(|s| s.name()).collect();
                let task = if task == Task::SwingUp { "swing-up" } else { "balance" };
                return Err(format!(
                    "{name} is not a scenario of the {} pendulum's {task} (those are {})",
                    pendulum.name(),
                    names.join(", ")
                ));
            };
            if !scenarios.contains(&s) {
                scenarios.push(s);
            }
        }
        Ok(if scenarios.is_empty() { all.to_vec() } else { scenarios })
    }

    /// The name used on the command line and in reports.
    pub const fn name(self) -> &'static str {
        match self {
            Scenario::Nominal => "nominal",
            Scenario::Long => "long",
            Scenario::Tap => "tap",
            Scenario::Noise => "noise",
            Scenario::Delay => "delay",
            Scenario::Play => "play",
            Scenario::Play1V => "play-1v",
            Scenario::Mismatch => "mismatch",
            Scenario::Plants => "plants",
            Scenario::Sensing => "sensing",
            Scenario::Rig => "rig",
            Scenario::Full => "full",
            Scenario::Family => "family",
            Scenario::Region => "region",
        }
    }

    /// Inverse of [`Scenario::name`].
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|s| s.name() == name)
    }

    /// Episode length on the balance, s.
    pub const fn seconds(self) -> f64 {
        match self {
            Scenario::Nominal | Scenario::Region => 10.0,
            Scenario::Long => 300.0,
            Scenario::Tap => 20.0,
            Scenario::Noise
            | Scenario::Delay
            | Scenario::Play
            | Scenario::Play1V
            | Scenario::Mismatch
            | Scenario::Plants
            | Scenario::Sensing
            | Scenario::Rig
            | Scenario::Full
            | Scenario::Family => 30.0,
        }
    }

    /// Episode length of the task `task`, s: [`Scenario::seconds`] on the balance,
    /// [`SWING_UP_SECONDS`] (15 s) on the swing-up.
    pub const fn seconds_of(self, task: Task) -> f64 {
        match task {
            Task::Balance => self.seconds(),
            Task::SwingUp => SWING_UP_SECONDS,
        }
    }
}

/// Scenario settings, of both pendulums (the double takes the single's, its joint encoder the
/// pivot's noise). `Default` gives the values in the [module docs](self).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ScenarioSettings {
    /// Episodes per scenario (not used by `region`, which runs its grid). Default 20.
    pub episodes: u32,
    /// Seed of the initial states and noise; episode `i` of every scenario uses the same stream.
    pub seed: u64,
    /// Pendulum tap, rad/s (the jump in `alpha_dot`). Default 0.5.
    pub tap_alpha_dot: f64,
    /// Time of the tap, s. Default 10.
    pub tap_time: f64,
    /// Settling band after the tap, deg. Default 1.
    pub settle_band_deg: f64,
    /// Position noise standard deviations `[x (m), alpha (rad)]` of `noise`. Default [5e-4, 2e-3].
    pub noise_std: [f64; 2],
    /// Motor play (dead-band half-width), V. Default 0.5.
    pub play_volts: f64,
    /// Factor on the pole length `lp` in `mismatch`. Default 0.8.
    pub mismatch_lp: f64,
    /// Factor on the cart mass `M` in `mismatch`. Default 0.6.
    pub mismatch_m: f64,
    /// The double pendulum's `mismatch`: factor on the upper link's mass `m2` and length `l2`.
    /// Default 0.8.
    pub mismatch_upper: f64,
    /// Actuation delay of `delay` and `rig`, samples. Default 1.
    pub delay_steps: u32,
    /// Motor play of `play-1v`, V. Default 1.
    pub play_strong_volts: f64,
    /// Half-width of the parameter ranges of `plants` (every uncertain parameter within
    /// `1 +- plants_fraction`). Default 0.3.
    pub plants_fraction: f64,
    /// Half-width of the parameter ranges of `rig`. Default 0.2.
    pub rig_plants_fraction: f64,
    /// Random taps of `rig`: mean rate, 1/s. Default 0.25.
    pub rig_tap_rate_hz: f64,
    /// Random taps of `rig`: largest jump of `alpha_dot`, rad/s. Default 0.5.
    pub rig_tap_max: f64,
    /// The double pendulum's `region`: the step of its grid of both links' initial angles, deg.
    /// Default 1.
    pub region_step_deg: f64,
}

impl Default for ScenarioSettings {
    fn default() -> Self {
        Self {
            episodes: 20,
            seed: 0,
            tap_alpha_dot: 0.5,
            tap_time: 10.0,
            settle_band_deg: 1.0,
            noise_std: [5e-4, 2e-3],
            play_volts: 0.5,
            mismatch_lp: 0.8,
            mismatch_m: 0.6,
            mismatch_upper: 0.8,
            delay_steps: 1,
            play_strong_volts: 1.0,
            plants_fraction: 0.3,
            rig_plants_fraction: 0.2,
            rig_tap_rate_hz: 0.25,
            rig_tap_max: 0.5,
            region_step_deg: 1.0,
        }
    }
}

impl ScenarioSettings {
    /// Check every setting; the error names the first bad one.
    pub fn validate(&self) -> Result<(), Error> {
        let bad = |field: &str, problem: &str| Err(Error::config(field, problem));
        if self.episodes == 0 {
            return bad("episodes", "must be at least 1");
        }
        if !self.tap_alpha_dot.is_finite() {
            return bad("tap", "must be finite");
        }
        if !(self.tap_time.is_finite() && self.tap_time >= 0.0 && self.tap_time < Scenario::Tap.seconds()) {
            return bad("tap_time", "must be in [0, 20) s");
        }
        if !(self.settle_band_deg.is_finite() && self.settle_band_deg > 0.0) {
            return bad("settle_band_deg", "must be finite and > 0");
        }
        if !self.noise_std.iter().all(|s| s.is_finite() && *s >= 0.0) {
            return bad("noise_std", "must be finite and >= 0");
        }
        if !(self.play_volts.is_finite() && self.play_volts >= 0.0) {
            return bad("play", "must be finite and >= 0");
        }
        for (f, v) in [
            ("mismatch_lp", self.mismatch_lp),
            ("mismatch_m", self.mismatch_m),
            ("mismatch_upper", self.mismatch_upper),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(f, "must be finite and > 0");
            }
        }
        if self.delay_steps > sip_dynamics::MAX_ACTION_DELAY {
            return bad("delay_steps", "must be at most 8");
        }
        if !(self.play_strong_volts.is_finite() && self.play_strong_volts >= 0.0) {
            return bad("play_strong_volts", "must be finite and >= 0");
        }
        for (f, v) in [("plants_fraction", self.plants_fraction), ("rig_plants_fraction", self.rig_plants_fraction)] {
            if !(v.is_finite() && (0.0..1.0).contains(&v)) {
                return bad(f, "must be in [0, 1)");
            }
        }
        if !(self.rig_tap_rate_hz.is_finite() && self.rig_tap_rate_hz >= 0.0 && self.rig_tap_rate_hz <= 50.0) {
            return bad("rig_tap_rate_hz", "must be in [0, 50] per second");
        }
        if !(self.rig_tap_max.is_finite() && self.rig_tap_max >= 0.0 && self.rig_tap_max <= 100.0) {
            return bad("rig_tap_max", "must be in [0, 100] rad/s");
        }
        if !(self.region_step_deg.is_finite() && self.region_step_deg >= 0.1) {
            return bad("region_step_deg", "must be at least 0.1 deg");
        }
        Ok(())
    }

    /// The environment of `scenario` built on `base` (no truncation: episodes run to
    /// [`Scenario::seconds`]).
    pub fn env_config(&self, base: &EnvConfig, scenario: Scenario) -> EnvConfig {
        let mut cfg = EnvConfig { max_steps: 0, ..*base };
        match scenario {
            Scenario::Nominal | Scenario::Long | Scenario::Region => {}
            Scenario::Tap => {
                let tap = Tap::Pendulum { time: self.tap_time, delta_alpha_dot: self.tap_alpha_dot };
                cfg.disturbance = DisturbanceConfig { tap: Some(tap), ..cfg.disturbance };
            }
            Scenario::Noise => cfg.sensor = SensorConfig::realistic(self.noise_std),
            Scenario::Delay => cfg.action_delay = self.delay_steps,
            Scenario::Sensing => {
                cfg.sensor = SensorConfig::realistic(self.noise_std);
                cfg.action_delay = self.delay_steps;
            }
            Scenario::Play => cfg.disturbance.play = self.play_volts,
            Scenario::Play1V => cfg.disturbance.play = self.play_strong_volts,
            Scenario::Mismatch => {
                cfg.params.lp *= self.mismatch_lp;
                cfg.params.m *= self.mismatch_m;
            }
            // The plants are drawn per episode by the spec (their own seed stream).
            Scenario::Plants => {}
            Scenario::Rig => {
                cfg.sensor = SensorConfig::realistic([0.0, 0.0]);
                cfg.action_delay = self.delay_steps;
                cfg.disturbance.play = self.play_volts;
                cfg.disturbance.random_taps =
                    Some(RandomTaps { rate_hz: self.rig_tap_rate_hz, max_delta_alpha_dot: self.rig_tap_max });
            }
            Scenario::Full => {
                cfg.sensor = SensorConfig::realistic([0.0, 0.0]);
                cfg.action_delay = self.delay_steps;
                cfg.disturbance.play = FULL_PLAY_VOLTS;
                cfg.disturbance.period_jitter = FULL_PERIOD_JITTER;
                cfg.disturbance.random_taps =
                    Some(RandomTaps { rate_hz: self.rig_tap_rate_hz, max_delta_alpha_dot: FULL_TAP_MAX });
            }
            Scenario::Family => {
                cfg.sensor = SensorConfig::realistic([0.0, 0.0]);
                cfg.action_delay = self.delay_steps;
            }
        }
        cfg
    }

    /// The settling statistic of `scenario`: `tap`'s, from the tap until the judged angle last
    /// leaves `settle_band_deg`; `None` for every other scenario.
    pub fn settle(&self, scenario: Scenario) -> Option<Settle> {
        (scenario == Scenario::Tap).then_some(Settle { time: self.tap_time, band_deg: self.settle_band_deg })
    }

    /// The episode scenario `scenario` as a spec (`None` for `region`, which is a grid).
    pub fn spec(&self, base: &EnvConfig, scenario: Scenario) -> Option<ScenarioSpec> {
        if scenario == Scenario::Region {
            return None;
        }
        let settle = self.settle(scenario);
        let plants = match scenario {
            Scenario::Plants if base.task == Task::SwingUp => Some(SWING_UP_PLANTS_FRACTION),
            Scenario::Plants | Scenario::Full => Some(self.plants_fraction),
            Scenario::Rig => Some(self.rig_plants_fraction),
            _ => None,
        }
        .map(|f| Plants {
            randomization: RandomizeConfig::uncertain(f).randomization([0.0, 0.0]),
            seed: derive_seed(self.seed, PLANTS_STREAM),
            cycle: None,
        })
        .or_else(|| {
            (scenario == Scenario::Family).then(|| Plants {
                randomization: Randomization::default(),
                seed: 0,
                cycle: Some(sip_dynamics::Params::ip02_family().map(|(_, p)| p)),
            })
        });
        Some(ScenarioSpec {
            name: scenario.name().to_string(),
            env: self.env_config(base, scenario),
            episodes: self.episodes,
            seconds: scenario.seconds_of(base.task),
            start: Start::Draw { seed: self.seed },
            settle,
            plants,
        })
    }
}

/// Episodes on a distribution of plants: episode `i` runs on parameters drawn around the
/// spec's nominal ones by `randomization`, from a generator seeded `seed + i` (a stream of its
/// own: the initial states stay those of every other spec with the same seed); or, with
/// `cycle`, on the plants of the cycle in turn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plants {
    /// The parameter ranges.
    pub randomization: Randomization,
    /// The seed of episode 0's draw.
    pub seed: u64,
    /// Plants taken in turn instead of drawn (the `family` scenario).
    pub cycle: Option<[sip_dynamics::Params; 4]>,
}

/// The motor play of the `full` scenario, V: the default training's largest.
pub const FULL_PLAY_VOLTS: f64 = 1.0;
/// The largest random tap of the `full` scenario, rad/s: the default training's.
pub const FULL_TAP_MAX: f64 = 0.8;
/// The jitter of the `full` scenario's sample period (a fraction): a host loop that is not
/// real-time, 10 % either way.
pub const FULL_PERIOD_JITTER: f64 = 0.1;

impl Plants {
    /// The parameters of episode `i` around `nominal`.
    pub fn draw(&self, nominal: &sip_dynamics::Params, i: u32) -> sip_dynamics::Params {
        if let Some(c) = self.cycle {
            return c[i as usize % c.len()];
        }
        let mut rng = SipRng::seed_from_u64(self.seed.wrapping_add(i as u64));
        self.randomization.sample(nominal, &mut rng)
    }
}

/// Where the episodes of a spec start.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Start {
    /// Episode `i` starts from the environment's reset distribution with its generator seeded
    /// `seed + i` (common random numbers: episode `i` starts alike in every spec with the same
    /// seed and reset box).
    Draw {
        /// The seed of episode 0.
        seed: u64,
    },
    /// Every episode starts from this true state (the generator seeded `seed + i` for noise).
    Fixed {
        /// The state.
        state: State,
        /// The seed of episode 0's noise.
        seed: u64,
    },
}

/// An episode scenario in general form: what `sip eval`'s named scenarios and `train`'s
/// post-training tests are.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioSpec {
    /// Name in reports.
    pub name: String,
    /// The environment (its `max_steps` is ignored: episodes last `seconds`).
    pub env: EnvConfig,
    /// Episodes.
    pub episodes: u32,
    /// Episode length, s.
    pub seconds: f64,
    /// Where episodes start.
    pub start: Start,
    /// The settling statistic, if any.
    pub settle: Option<Settle>,
    /// A distribution of plants, if any.
    pub plants: Option<Plants>,
}

/// Largest recovered initial conditions of the `region` scenario.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RegionReport {
    /// Largest |alpha_0| (deg, zero initial rate) up to which every grid point balances 10 s.
    pub max_alpha0_deg: f64,
    /// Grid step of the angle sweep, deg.
    pub alpha_step_deg: f64,
    /// Largest |alpha_dot_0| (rad/s, upright start) up to which every grid point balances 10 s.
    pub max_alpha_dot0_rad_s: f64,
    /// Grid step of the rate sweep, rad/s.
    pub alpha_dot_step_rad_s: f64,
    /// The recovered region as a map: every combination of an initial angle and an initial
    /// rate (cart at rest at the centre), balanced for 10 s or not.
    pub map: RegionMap,
}

/// A map of the recovered region over a grid of initial angles and rates.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RegionMap {
    /// Initial angles, deg (columns).
    pub alpha0_deg: Vec<f64>,
    /// Initial rates, rad/s (rows).
    pub alpha_dot0_rad_s: Vec<f64>,
    /// `recovered[row][col]`: the start (`alpha0_deg[col]`, `alpha_dot0_rad_s[row]`) balanced
    /// for the whole episode.
    pub recovered: Vec<Vec<bool>>,
}

/// Statistics of one scenario.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScenarioReport {
    /// Scenario name.
    pub scenario: String,
    /// Episodes run.
    pub episodes: u32,
    /// Episode length, s.
    pub seconds: f64,
    /// Episodes that balanced for the full length.
    pub survived: u32,
    /// `survived / episodes`.
    pub survival_rate: f64,
    /// Mean time balanced, s.
    pub mean_survival_s: f64,
    /// Largest |alpha| of the true state over all steps, deg.
    pub max_abs_alpha_deg: f64,
    /// RMS cart position over all steps, m.
    pub rms_x_m: f64,
    /// RMS applied voltage, V.
    pub rms_volts: f64,
    /// Largest |applied voltage|, V.
    pub max_abs_volts: f64,
    /// Fraction of steps whose command reached the voltage limit.
    pub saturated_fraction: f64,
    /// `tap`: mean settling time after the tap over the episodes that settled, s.
    pub settle_s: Option<f64>,
    /// `tap`: episodes that settled back into the band.
    pub settled: Option<u32>,
    /// `region`: the recovered region.
    pub region: Option<RegionReport>,
    /// Swing-up episodes: success and time to upright.
    pub swingup: Option<SwingUpReport>,
    /// False when the evaluation was interrupted: the figures cover the episodes run so far.
    pub complete: bool,
}

/// The parameter spread of the swing-up `plants` scenario (every uncertain parameter within
/// `1 +- 0.1`).
pub const SWING_UP_PLANTS_FRACTION: f64 = 0.1;

/// The episode length of every swing-up scenario, s.
pub const SWING_UP_SECONDS: f64 = 15.0;
pub use crate::task::success::{SWING_UP_BAND_DEG, SWING_UP_HOLD_S};

/// One episode through the runner, pooling its statistics (the trace, if any, cleared and
/// recorded); `Ok(true)` when it survived.
#[allow(clippy::too_many_arguments)]
fn pooled_episode(
    ctrl: &mut dyn Controller,
    env: &mut Env,
    initial: State,
    steps: u32,
    settle: Option<Settle>,
    pool: &mut Pool<1>,
    mut trace: Option<&mut Vec<TracePoint>>,
    interrupted: &dyn Fn() -> bool,
) -> Result<bool, Error> {
    let swing = env.config().task == Task::SwingUp;
    if let Some(tr) = trace.as_deref_mut() {
        tr.clear();
    }
    let mut record = |r: &StepRecord| {
        if let Some(tr) = trace.as_deref_mut() {
            tr.push(TracePoint::new(r.state, r.t, r.voltage));
        }
    };
    pool.episode(ctrl, env, Some(initial), steps, swing, settle, &mut record, interrupted)
}

fn finish(name: &str, seconds: f64, settle: bool, pool: &Pool<1>, region: Option<RegionReport>) -> ScenarioReport {
    let (settle_s, settled) = pool.settling(settle);
    ScenarioReport {
        scenario: name.to_string(),
        episodes: pool.episodes,
        seconds,
        survived: pool.survived,
        survival_rate: pool.survival_rate(),
        mean_survival_s: pool.mean_survival_s(),
        max_abs_alpha_deg: pool.max_link[0].to_degrees(),
        rms_x_m: pool.rms_x_m(),
        rms_volts: pool.rms_volts(),
        max_abs_volts: pool.max_abs_volts(),
        saturated_fraction: pool.saturated_fraction(),
        settle_s,
        settled,
        region,
        swingup: pool.swingup(),
        complete: !pool.interrupted,
    }
}

/// Run a spec: every episode through the runner, statistics pooled. With `trace`, the first
/// episode's trajectory is recorded in the paper's figure units.
pub fn run_spec(
    ctrl: &mut dyn Controller,
    spec: &ScenarioSpec,
    mut trace: Option<&mut Vec<TracePoint>>,
    interrupted: &dyn Fn() -> bool,
) -> Result<ScenarioReport, Error> {
    if spec.episodes == 0 {
        return Err(Error::config("episodes", "must be at least 1"));
    }
    if !(spec.seconds.is_finite() && spec.seconds > 0.0) {
        return Err(Error::config("seconds", "must be finite and > 0"));
    }
    let cfg = EnvConfig { max_steps: 0, ..spec.env };
    let (seed, fixed) = match spec.start {
        Start::Draw { seed } => (seed, None),
        Start::Fixed { state, seed } => (seed, Some(state)),
    };
    let mut env = Env::new(cfg, seed)?;
    let steps = cfg.dt.steps(spec.seconds);
    let mut pool = Pool::default();
    for i in 0..spec.episodes {
        if let Some(plants) = &spec.plants {
            env.set_params(plants.draw(&cfg.params, i))?;
        }
        // Episode i of every spec with this seed starts from the same draw.
        env.reset(Some(seed.wrapping_add(i as u64)));
        let initial = fixed.unwrap_or_else(|| env.state());
        let tr = if i == 0 { trace.as_deref_mut() } else { None };
        pooled_episode(ctrl, &mut env, initial, steps, spec.settle, &mut pool, tr, interrupted)?;
        if pool.interrupted {
            break;
        }
    }
    Ok(finish(&spec.name, spec.seconds, spec.settle.is_some(), &pool, None))
}

/// Angle grid step of the region sweep, deg.
pub const REGION_ALPHA_STEP_DEG: f64 = 0.5;
/// Angle step of the region map, deg (up to the failure angle).
pub const REGION_MAP_ALPHA_STEP_DEG: f64 = 1.0;
/// Rate step of the region map, rad/s (up to `REGION_MAP_RATE_MAX`).
pub const REGION_MAP_RATE_STEP: f64 = 0.25;
/// Largest rate of the region map, rad/s.
pub const REGION_MAP_RATE_MAX: f64 = 2.5;
/// Rate grid step of the region sweep, rad/s.
pub const REGION_RATE_STEP: f64 = 0.05;
/// Largest rate tried, rad/s.
pub const REGION_RATE_MAX: f64 = 5.0;

fn run_region(
    ctrl: &mut dyn Controller,
    cfg: &EnvConfig,
    seed: u64,
    trace: Option<&mut Vec<TracePoint>>,
    interrupted: &dyn Fn() -> bool,
) -> Result<ScenarioReport, Error> {
    let mut env = Env::new(*cfg, seed)?;
    let steps = cfg.dt.steps(Scenario::Region.seconds());
    let mut pool = Pool::default();
    let limit_deg = cfg.alpha_limit.to_degrees();
    let mut sweep = |make: &dyn Fn(f64) -> State, step: f64, max: f64, pool: &mut Pool<1>| -> Result<f64, Error> {
        let mut best = 0.0;
        let mut k = 1;
        while k as f64 * step <= max + 1e-9 {
            let v = k as f64 * step;
            for s in [v, -v] {
                if !pooled_episode(ctrl, &mut env, make(s), steps, None, pool, None, interrupted)? {
                    return Ok(best);
                }
            }
            best = v;
            k += 1;
        }
        Ok(best)
    };
    let alpha_max = (limit_deg / REGION_ALPHA_STEP_DEG).ceil() * REGION_ALPHA_STEP_DEG - REGION_ALPHA_STEP_DEG;
    let a0 = sweep(&|d: f64| State::new(0.0, d.to_radians(), 0.0, 0.0), REGION_ALPHA_STEP_DEG, alpha_max, &mut pool)?;
    let r0 = sweep(&|r: f64| State::new(0.0, 0.0, 0.0, r), REGION_RATE_STEP, REGION_RATE_MAX, &mut pool)?;
    if let Some(tr) = trace {
        let mut p = Pool::default();
        let start = State::new(0.0, a0.to_radians(), 0.0, 0.0);
        pooled_episode(ctrl, &mut env, start, steps, None, &mut p, Some(tr), interrupted)?;
    }
    // The map: its episodes do not enter the scenario's statistics.
    let grid = |step: f64, max: f64| {
        let k = (max / step + 1e-9).floor() as i64;
        (-k..=k).map(|i| i as f64 * step).collect::<Vec<f64>>()
    };
    let alphas = grid(REGION_MAP_ALPHA_STEP_DEG, alpha_max);
    let rates = grid(REGION_MAP_RATE_STEP, REGION_MAP_RATE_MAX);
    let mut recovered = Vec::with_capacity(rates.len());
    let mut scratch = Pool::default();
    for &r in &rates {
        let mut row = Vec::with_capacity(alphas.len());
        for &a in &alphas {
            let start = State::new(0.0, a.to_radians(), 0.0, r);
            row.push(pooled_episode(ctrl, &mut env, start, steps, None, &mut scratch, None, interrupted)?);
        }
        recovered.push(row);
    }
    let region = RegionReport {
        max_alpha0_deg: a0,
        alpha_step_deg: REGION_ALPHA_STEP_DEG,
        max_alpha_dot0_rad_s: r0,
        alpha_dot_step_rad_s: REGION_RATE_STEP,
        map: RegionMap { alpha0_deg: alphas, alpha_dot0_rad_s: rates, recovered },
    };
    Ok(finish(Scenario::Region.name(), Scenario::Region.seconds(), false, &pool, Some(region)))
}

/// Run one named scenario of `ctrl` on `base` (the nominal environment: parameters,
/// integrator, h, limits, reset box). With `trace`, the first episode's trajectory (or, for
/// `region`, the largest recovered angle) is recorded in the paper's figure units.
pub fn run_scenario(
    ctrl: &mut dyn Controller,
    base: &EnvConfig,
    scenario: Scenario,
    settings: &ScenarioSettings,
    trace: Option<&mut Vec<TracePoint>>,
    interrupted: &dyn Fn() -> bool,
) -> Result<ScenarioReport, Error> {
    settings.validate()?;
    match settings.spec(base, scenario) {
        Some(spec) => run_spec(ctrl, &spec, trace, interrupted),
        None => run_region(ctrl, &settings.env_config(base, scenario), settings.seed, trace, interrupted),
    }
}
