//! The double pendulum's evaluation (`sip eval --double`): the single pendulum's scenarios that
//! the double's environment models ([`Scenario::DOUBLE`]), by the same names, run through the
//! one episode runner ([`super::runner::run_episode`]), and its recovered region over both
//! links' initial angles.
//!
//! | scenario | what changes from the nominal plant | episode |
//! |---|---|---|
//! | `nominal` | nothing; initial state from the reset box U(-0.05, 0.05)^6 | 10 s |
//! | `tap` | a tap on the lower link (`alpha1_dot` jumps by `tap`, default 0.5 rad/s) at 10 s | 20 s |
//! | `noise` | three quantised encoders, noise 0.5 mm / 2 mrad / 2 mrad, velocities by the 50 rad/s Tustin filter | 30 s |
//! | `delay` | the command lands one sample late | 30 s |
//! | `play` | motor play as a voltage dead-band of 0.5 V half-width | 30 s |
//! | `mismatch` | the lower link's `lp` x 0.8, the cart's `M` x 0.6, the upper link's `m2` and `l2` x 0.8; designs stay nominal | 30 s |
//! | `plants` | every uncertain parameter (the single pendulum's and the joint's and upper link's four) drawn per episode within +-30 % | 30 s |
//! | `sensing` | the rig's measurement and delay together: `noise`'s encoders and filter and `delay`'s late command | 30 s |
//! | `rig` | all at once: `noise`'s encoders and filter (no extra noise), `delay`, `plants` at +-20 %, 0.5 V play, random taps of up to 0.5 rad/s on the lower link every 4 s on average | 30 s |
//! | `region` | both links' initial angles swept at rest over a 1 deg grid within the limit | 10 s each |
//!
//! The single pendulum's `long`, `play-1v`, `full` and `family` have no double-pendulum twin
//! yet: they are refused by name.
//!
//! On the swing-up (a base environment of [`sip_dynamics::Task::SwingUp`]) every scenario but
//! `region` runs 15 s episodes from near hanging (the reset box an offset from both links
//! down), and an episode succeeds when it stays on the track with both links within 10 deg of
//! upright for its last 3 s ([`DipReport::swingup`]: the single swing-up's rule and report).
//!
//! Statistics pool every step of every episode (the true state) in the single pendulum's pool,
//! by its rules: survival, mean survival time, the largest |alpha1| and |alpha2| (wrapped to
//! (-180, 180] deg on the swing-up), RMS x, RMS and largest |V| applied, the fraction of steps
//! whose command reached the voltage limit, and for `tap` the settling time: from the tap until
//! the link farther from upright last leaves a band of `settle_band_deg` (1 deg). `region`: the
//! grid points (alpha1_0, alpha2_0) that balance for 10 s, and their area, deg^2 (each point
//! stands for a cell of the grid step squared).

use crate::Error;
use crate::evaluate::pool::Pool;
use crate::evaluate::scenario::{Scenario, ScenarioSettings, Settle, SwingUpReport};
use serde::Serialize;
use sip_control::Controller;
use sip_dynamics::dip::DipState;
use sip_dynamics::dip_env::{DipEnv, DipEnvConfig, DipRandomization, DipSensorConfig};
use sip_dynamics::{RandomTaps, Tap, Task};

/// The double pendulum's scenarios, of the single pendulum's settings.
impl ScenarioSettings {
    /// The environment of `scenario` from the nominal `base` (no truncation: the runner counts
    /// the steps). A scenario that is not one of [`Scenario::DOUBLE`], or `region` on the
    /// swing-up, is refused by name.
    pub fn dip_env_config(&self, base: &DipEnvConfig, scenario: Scenario) -> Result<DipEnvConfig, Error> {
        let mut cfg = DipEnvConfig { max_steps: 0, ..*base };
        // The joint's encoder has the pivot's noise.
        let noise = [self.noise_std[0], self.noise_std[1], self.noise_std[1]];
        match scenario {
            Scenario::Region if base.task == Task::SwingUp => {
                return Err(Error::config("scenario", "region has no swing-up form (its starts are near upright)"));
            }
            Scenario::Long | Scenario::Play1V | Scenario::Full | Scenario::Family => {
                let names: Vec<&str> = Scenario::DOUBLE.iter().map(|s| s.name()).collect();
                let problem =
                    format!("{} is not a double-pendulum scenario (those are {})", scenario.name(), names.join(", "));
                return Err(Error::config("scenario", problem));
            }
            Scenario::Nominal | Scenario::Region => {}
            Scenario::Tap => {
                cfg.disturbance.tap = Some(Tap::Pendulum { time: self.tap_time, delta_alpha_dot: self.tap_alpha_dot })
            }
            Scenario::Noise => cfg.sensor = DipSensorConfig::realistic(noise),
            Scenario::Delay => cfg.action_delay = self.delay_steps,
            Scenario::Play => cfg.disturbance.play = self.play_volts,
            Scenario::Mismatch => {
                let p = &mut cfg.params;
                p.ip02.lp *= self.mismatch_lp;
                p.ip02.m *= self.mismatch_m;
                p.upper.m2 *= self.mismatch_upper;
                p.upper.l2 *= self.mismatch_upper;
            }
            Scenario::Plants => cfg.randomization = DipRandomization::uncertain(self.plants_fraction),
            Scenario::Sensing => {
                cfg.sensor = DipSensorConfig::realistic(noise);
                cfg.action_delay = self.delay_steps;
            }
            Scenario::Rig => {
                cfg.randomization = DipRandomization::uncertain(self.rig_plants_fraction);
                cfg.sensor = DipSensorConfig::realistic([0.0; 3]);
                cfg.action_delay = self.delay_steps;
                cfg.disturbance.play = self.play_volts;
                cfg.disturbance.random_taps =
                    Some(RandomTaps { rate_hz: self.rig_tap_rate_hz, max_delta_alpha_dot: self.rig_tap_max });
            }
        }
        Ok(cfg)
    }
}

/// The recovered region of the double pendulum: which starts at rest balance.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DipRegion {
    /// The initial angles of both links, deg (the grid's axis, the same for both).
    pub alpha0_deg: Vec<f64>,
    /// `recovered[i][j]`: the start `alpha1 = alpha0_deg[i]`, `alpha2 = alpha0_deg[j]`, at rest
    /// at the centre, balanced for 10 s.
    pub recovered: Vec<Vec<bool>>,
    /// The grid points recovered.
    pub points: u32,
    /// Their area, deg^2 (points times the step squared).
    pub area_deg2: f64,
}

/// The statistics of one scenario of the double pendulum.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DipReport {
    /// Scenario name.
    pub scenario: String,
    /// Episodes run.
    pub episodes: u32,
    /// Episode length, s.
    pub seconds: f64,
    /// Episodes that balanced for the whole length (the swing-up: stayed on the track).
    pub survived: u32,
    /// The swing-up: the episodes that ended with both links within 10 deg of upright for the
    /// last 3 s (and on the track), their times to upright, the cart's largest excursion. `None`
    /// on the balance.
    pub swingup: Option<SwingUpReport>,
    /// `survived / episodes`.
    pub survival_rate: f64,
    /// Mean time balanced, s.
    pub mean_survival_s: f64,
    /// Largest |alpha1| of the true state, deg.
    pub max_abs_alpha1_deg: f64,
    /// Largest |alpha2| of the true state, deg.
    pub max_abs_alpha2_deg: f64,
    /// RMS cart position, m.
    pub rms_x_m: f64,
    /// RMS applied voltage, V.
    pub rms_volts: f64,
    /// Largest |applied voltage|, V.
    pub max_abs_volts: f64,
    /// Fraction of steps whose command reached the voltage limit.
    pub saturated_fraction: f64,
    /// `tap`: mean settling time after the tap over the episodes that settled (both links back
    /// within `settle_band_deg` of upright for good), s.
    pub settle_s: Option<f64>,
    /// `tap`: episodes that settled back into the band.
    pub settled: Option<u32>,
    /// `region`: the recovered region.
    pub region: Option<DipRegion>,
    /// False when interrupted: the figures cover the episodes run so far.
    pub complete: bool,
}

/// One episode of `ctrl` on `env` from `initial` into `pool`; `Ok(true)` when it survived.
fn episode(
    pool: &mut Pool<2>,
    ctrl: &mut dyn Controller<6>,
    env: &mut DipEnv,
    initial: Option<DipState>,
    steps: u32,
    settle: Option<Settle>,
    interrupted: &dyn Fn() -> bool,
) -> Result<bool, Error> {
    let swing = env.config().task == Task::SwingUp;
    pool.episode(ctrl, env, initial, steps, swing, settle, &mut |_| {}, interrupted)
}

fn report(pool: &Pool<2>, scenario: Scenario, task: Task, settle: bool, region: Option<DipRegion>) -> DipReport {
    let (settle_s, settled) = pool.settling(settle);
    DipReport {
        scenario: scenario.name().to_string(),
        episodes: pool.episodes,
        seconds: scenario.seconds_of(task),
        survived: pool.survived,
        swingup: pool.swingup(),
        survival_rate: pool.survival_rate(),
        mean_survival_s: pool.mean_survival_s(),
        max_abs_alpha1_deg: pool.max_link[0].to_degrees(),
        max_abs_alpha2_deg: pool.max_link[1].to_degrees(),
        rms_x_m: pool.rms_x_m(),
        rms_volts: pool.rms_volts(),
        max_abs_volts: pool.max_abs_volts(),
        saturated_fraction: pool.saturated_fraction(),
        settle_s,
        settled,
        region,
        complete: !pool.interrupted,
    }
}

/// Run `scenario` for `ctrl` on the nominal environment `base` (its task the balance or the
/// swing-up). Episode `i` of every scenario starts from the same draw (the environment
/// re-seeded `seed + i`), so that controllers and scenarios compare on the same starts.
/// A scenario the double pendulum does not take ([`ScenarioSettings::dip_env_config`]) is an
/// error.
pub fn run_dip_scenario(
    ctrl: &mut dyn Controller<6>,
    base: &DipEnvConfig,
    scenario: Scenario,
    settings: &ScenarioSettings,
    interrupted: &dyn Fn() -> bool,
) -> Result<DipReport, Error> {
    settings.validate()?;
    let task = base.task;
    let cfg = settings.dip_env_config(base, scenario)?;
    let mut env = DipEnv::new(cfg, settings.seed)?;
    let steps = cfg.dt.steps(scenario.seconds_of(task));
    let mut pool = Pool::default();
    if scenario == Scenario::Region {
        let region = region(ctrl, &mut env, &mut pool, steps, settings.region_step_deg, interrupted)?;
        return Ok(report(&pool, scenario, task, false, Some(region)));
    }
    let settle = settings.settle(scenario);
    for i in 0..settings.episodes {
        env.reset(Some(settings.seed.wrapping_add(i as u64)));
        let start = env.state();
        episode(&mut pool, ctrl, &mut env, Some(start), steps, settle, interrupted)?;
        if pool.interrupted {
            break;
        }
    }
    Ok(report(&pool, scenario, task, settle.is_some(), None))
}

fn region(
    ctrl: &mut dyn Controller<6>,
    env: &mut DipEnv,
    pool: &mut Pool<2>,
    steps: u32,
    step_deg: f64,
    interrupted: &dyn Fn() -> bool,
) -> Result<DipRegion, Error> {
    // The grid's points strictly inside the limit, symmetric about 0.
    let limit_deg = env.config().alpha_limit.to_degrees();
    let half = ((limit_deg / step_deg) - 1e-9).floor() as i32;
    let axis: Vec<f64> = (-half..=half).map(|k| k as f64 * step_deg).collect();
    let mut recovered = vec![vec![false; axis.len()]; axis.len()];
    'grid: for (i, a1) in axis.iter().enumerate() {
        for (j, a2) in axis.iter().enumerate() {
            let start = DipState { alpha1: a1.to_radians(), alpha2: a2.to_radians(), ..DipState::default() };
            recovered[i][j] = episode(pool, ctrl, env, Some(start), steps, None, interrupted)?;
            if pool.interrupted {
                break 'grid;
            }
        }
    }
    let points = recovered.iter().flatten().filter(|r| **r).count() as u32;
    Ok(DipRegion { alpha0_deg: axis, recovered, points, area_deg2: points as f64 * step_deg * step_deg })
}

/// The reports as a text table, one scenario a row (`upright` and `t_up_s`, the median time to
/// upright of the episodes that held, on the swing-up).
pub fn dip_table(reports: &[DipReport]) -> String {
    let mut s = String::from(
        "scenario   episodes  survived  upright  t_up_s  mean_s  max|a1|deg  max|a2|deg  rms_x_mm  rms_V  max|V|  sat%  \
         settle_s  region_deg2\n",
    );
    for r in reports {
        let region = r.region.as_ref().map_or("-".to_string(), |g| format!("{:.0}", g.area_deg2));
        let upright = r.swingup.map_or("-".to_string(), |u| format!("{:.0}%", 100.0 * u.success_rate));
        // The median time to upright of the swing-ups that held.
        let t_up = r.swingup.and_then(|u| u.median_time_to_upright_s).map_or("-".to_string(), |t| format!("{t:.2}"));
        // The mean settling time after the tap of the episodes that settled.
        let settle = r.settle_s.map_or("-".to_string(), |t| format!("{t:.2}"));
        s += &format!(
            "{:<10} {:>8}  {:>7.0}%  {:>7}  {:>6}  {:>6.2}  {:>10.2}  {:>10.2}  {:>8.1}  {:>5.2}  {:>6.2}  {:>4.1}  {:>8}  {:>11}{}\n",
            r.scenario,
            r.episodes,
            100.0 * r.survival_rate,
            upright,
            t_up,
            r.mean_survival_s,
            r.max_abs_alpha1_deg,
            r.max_abs_alpha2_deg,
            1e3 * r.rms_x_m,
            r.rms_volts,
            r.max_abs_volts,
            100.0 * r.saturated_fraction,
            settle,
            region,
            if r.complete { "" } else { "  (interrupted)" },
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f64::consts::PI;
    use sip_control::{Lqr, LqrDesign, LqrWeights};

    fn lqr(base: &DipEnvConfig) -> Lqr<6> {
        Lqr::dip(&base.params, &LqrWeights::DIP, LqrDesign::Discrete { dt: base.dt }).unwrap()
    }

    #[test]
    fn the_double_pendulums_lqr_survives_every_scenario_and_its_region_is_point_symmetric() {
        let base = DipEnvConfig::default();
        let mut ctrl = lqr(&base);
        let settings = ScenarioSettings { episodes: 5, ..ScenarioSettings::default() };
        let mut reports = Vec::new();
        for scenario in Scenario::DOUBLE.into_iter().filter(|s| *s != Scenario::Region) {
            let r = run_dip_scenario(&mut ctrl, &base, scenario, &settings, &|| false).unwrap();
            assert!(r.complete && r.episodes == 5);
            // On the design's own plant it survives everything; on drawn plants most episodes
            // (a linear design's limit: docs/double.md).
            let drawn = matches!(scenario, Scenario::Plants | Scenario::Rig);
            assert!(r.survived == 5 || (drawn && r.survived >= 4), "{}", dip_table(&[r]));
            reports.push(r);
        }
        // The tap's settling time: both links back within 1 deg of upright for good, some time
        // after the tap at 10 s and before the episode's end at 20 s; no other scenario has one.
        let tap = &reports[1];
        assert_eq!((tap.scenario.as_str(), tap.settled), ("tap", Some(5)));
        assert!(tap.settle_s.is_some_and(|t| t > 0.1 && t < 10.0), "{tap:?}");
        assert!(reports.iter().filter(|r| r.scenario != "tap").all(|r| (r.settle_s, r.settled) == (None, None)));
        assert!(dip_table(&reports[1..2]).contains(&format!("{:.2}", tap.settle_s.unwrap())));
        // The drawn plants are not the nominal one: the same starts go differently than with a
        // spread of 0 (the nominal plant), whose episodes run the nominal plant.
        let plants = &reports[6];
        assert_eq!(plants.scenario, "plants");
        let none = ScenarioSettings { plants_fraction: 0.0, ..settings };
        let fixed = run_dip_scenario(&mut ctrl, &base, Scenario::Plants, &none, &|| false).unwrap();
        assert_eq!(fixed.survived, 5);
        assert_ne!(fixed.max_abs_alpha1_deg, plants.max_abs_alpha1_deg);
        assert_ne!(fixed.rms_volts, plants.rms_volts);
        let coarse = ScenarioSettings { region_step_deg: 3.0, ..settings };
        let r = run_dip_scenario(&mut ctrl, &base, Scenario::Region, &coarse, &|| false).unwrap();
        let g = r.region.unwrap();
        // 3 deg steps strictly inside 12 deg: -9..9, seven per axis.
        assert_eq!(g.alpha0_deg, vec![-9.0, -6.0, -3.0, 0.0, 3.0, 6.0, 9.0]);
        let n = g.alpha0_deg.len();
        // The plant and a linear controller are odd in the state: a start and its negative
        // share their fate, bit for bit.
        for i in 0..n {
            for j in 0..n {
                assert_eq!(g.recovered[i][j], g.recovered[n - 1 - i][n - 1 - j], "({i}, {j})");
            }
        }
        // Upright at rest balances; both links leaning the same way by 9 deg does not.
        assert!(g.recovered[3][3] && !g.recovered[6][6]);
        assert_eq!(g.points, g.recovered.iter().flatten().filter(|b| **b).count() as u32);
        assert_eq!(g.area_deg2, 9.0 * g.points as f64);
        assert_eq!(r.episodes, (n * n) as u32);
    }

    #[test]
    fn the_swing_up_runs_fifteen_seconds_from_hanging_and_counts_only_what_ends_upright() {
        let swing = DipEnvConfig::swing_up();
        let settings = ScenarioSettings { episodes: 3, ..ScenarioSettings::default() };
        // 0 V: both links hang on the track for the whole episode, never upright.
        let mut zero = |_: &[f64; 6]| 0.0;
        let r = run_dip_scenario(&mut zero, &swing, Scenario::Nominal, &settings, &|| false).unwrap();
        assert_eq!((r.episodes, r.survived, r.seconds), (3, 3, 15.0));
        assert_eq!(r.swingup.map(|u| u.succeeded), Some(0));
        assert!(r.max_abs_alpha1_deg > 170.0, "{r:?}");
        // The balance's LQR from upright (the swing-up's rule judges it: both links within
        // 10 deg for the last 3 s) counts as upright; started hanging, it is not.
        let base = DipEnvConfig::default();
        let mut lqr = lqr(&base);
        let mut env = DipEnv::new(DipEnvConfig { max_steps: 0, ..swing }, 0).unwrap();
        let mut pool = Pool::default();
        for (a1, a2, upright) in [(0.05, -0.03, 1), (-0.04, 0.06, 2), (PI, PI, 2)] {
            let start = DipState { alpha1: a1, alpha2: a2, ..DipState::default() };
            episode(&mut pool, &mut lqr, &mut env, Some(start), 750, None, &|| false).unwrap();
            assert_eq!(pool.swing_times.len(), upright, "from ({a1}, {a2})");
        }
        // A whole turn of both links is upright to the rule (the angle wrapped): a controller
        // that sees the wrapped angles holds it and counts.
        let mut wrapped = |s: &[f64; 6]| {
            let w = sip_control::swingup::wrap_angle;
            sip_control::Controller::control(&mut lqr, &[s[0], w(s[1]), w(s[2]), s[3], s[4], s[5]])
        };
        let turned = DipState { alpha1: 2.0 * PI + 0.05, alpha2: -2.0 * PI, ..DipState::default() };
        assert!(episode(&mut pool, &mut wrapped, &mut env, Some(turned), 750, None, &|| false).unwrap());
        assert_eq!(pool.swing_times.len(), 3);
        // Held from the start: upright at once, its time 0 (within a step of it).
        assert!(pool.swing_times.iter().all(|t| *t <= 0.02), "{:?}", pool.swing_times);
        let u = report(&pool, Scenario::Nominal, Task::SwingUp, false, None).swingup.unwrap();
        assert_eq!((u.succeeded, u.median_time_to_upright_s.is_some()), (3, true));
        let r = run_dip_scenario(&mut lqr, &swing, Scenario::Nominal, &settings, &|| false).unwrap();
        assert_eq!(r.swingup.map(|u| u.succeeded), Some(0), "{r:?}");
        // The balance reports no upright count.
        let r = run_dip_scenario(&mut lqr, &base, Scenario::Nominal, &settings, &|| false).unwrap();
        assert_eq!((r.swingup, r.seconds), (None, 10.0));
        assert!(dip_table(&[r]).contains("upright"));
    }

    #[test]
    fn an_interrupted_scenario_says_so_and_bad_settings_are_refused() {
        let base = DipEnvConfig::default();
        let mut ctrl = lqr(&base);
        let r = run_dip_scenario(&mut ctrl, &base, Scenario::Nominal, &ScenarioSettings::default(), &|| true).unwrap();
        assert!(!r.complete && r.episodes == 0);
        for bad in [
            ScenarioSettings { episodes: 0, ..ScenarioSettings::default() },
            ScenarioSettings { tap_alpha_dot: f64::NAN, ..ScenarioSettings::default() },
            ScenarioSettings { region_step_deg: 0.0, ..ScenarioSettings::default() },
        ] {
            assert!(run_dip_scenario(&mut ctrl, &base, Scenario::Nominal, &bad, &|| false).is_err());
        }
        // The swing-up's scenarios: all but the region, which it refuses.
        assert_eq!(Scenario::DOUBLE_SWING_UP, &Scenario::DOUBLE[..9]);
        assert!(!Scenario::DOUBLE_SWING_UP.contains(&Scenario::Region));
        let swing = DipEnvConfig::swing_up();
        let e = run_dip_scenario(&mut ctrl, &swing, Scenario::Region, &ScenarioSettings::default(), &|| false);
        assert!(e.unwrap_err().to_string().contains("region has no swing-up form"));
        // The double's magnitudes are the single pendulum's settings, the joint's encoder taking
        // the pivot's noise, the upper link its own mismatch factor.
        let set = ScenarioSettings {
            noise_std: [1e-3, 3e-3],
            delay_steps: 2,
            mismatch_lp: 0.9,
            mismatch_m: 0.7,
            mismatch_upper: 0.5,
            tap_time: 4.0,
            ..ScenarioSettings::default()
        };
        let of = |s| set.dip_env_config(&base, s).unwrap();
        assert_eq!(of(Scenario::Noise).sensor, DipSensorConfig::realistic([1e-3, 3e-3, 3e-3]));
        assert_eq!((of(Scenario::Sensing).sensor, of(Scenario::Sensing).action_delay), (of(Scenario::Noise).sensor, 2));
        assert_eq!((of(Scenario::Delay).action_delay, of(Scenario::Rig).action_delay), (2, 2));
        let (p, q) = (base.params, of(Scenario::Mismatch).params);
        assert_eq!(
            [q.ip02.lp, q.ip02.m, q.upper.m2, q.upper.l2],
            [p.ip02.lp * 0.9, p.ip02.m * 0.7, p.upper.m2 * 0.5, p.upper.l2 * 0.5]
        );
        assert_eq!(of(Scenario::Tap).disturbance.tap, Some(Tap::Pendulum { time: 4.0, delta_alpha_dot: 0.5 }));
        // The single pendulum's scenarios that the double does not model are refused by name,
        // on either task, and nothing else is.
        for (s, base) in Scenario::ALL.into_iter().flat_map(|s| [(s, base), (s, swing)]) {
            let r = ScenarioSettings::default().dip_env_config(&base, s);
            let double = if base.task == Task::SwingUp { Scenario::DOUBLE_SWING_UP } else { &Scenario::DOUBLE };
            assert_eq!(r.is_ok(), double.contains(&s), "{}", s.name());
            if !Scenario::DOUBLE.contains(&s) {
                let e = r.unwrap_err().to_string();
                assert!(e.contains(&format!("{} is not a double-pendulum scenario", s.name())), "{e}");
            }
        }
    }
}
