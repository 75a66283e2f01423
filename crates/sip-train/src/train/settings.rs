//! The one table of training settings given by name: each [`Setting`] is a flag of `sip train`
//! and `sip sweep` (`--gate-episodes`), the `config.toml` key it sets (`gate.episodes`, the key
//! `sip_py.train` takes too), how its text is read and where it does not apply. The CLI builds
//! its flags and their help from [`SETTINGS`]; nothing restates a key.

use super::config::TrainConfig;
use crate::Error;
use serde_json::{Map, Value};

/// The setting a flag sets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Target {
    /// A `config.toml` key (`a.b` for key `b` of table `a`).
    Key(&'static str),
    /// The learning rate of the run's algorithm (`algo.lr`; ARS: `algo.step`).
    AlgoLr,
    /// The discount factor of the run's algorithm (`algo.gamma`; ARS does not discount).
    AlgoGamma,
}

/// How a flag's text is read.
#[derive(Debug, Clone, Copy)]
pub enum Form {
    /// One value: a number, `true`/`false`, or a word.
    Value,
    /// `N` comma-separated numbers.
    Floats(usize),
    /// One of the names `words()` gives.
    Word(fn() -> Vec<&'static str>),
}

/// A setting given by name.
#[derive(Debug, Clone, Copy)]
pub struct Setting {
    /// The flag, without its dashes (`gate-episodes`).
    pub flag: &'static str,
    /// What it sets.
    pub target: Target,
    /// How its text is read.
    pub form: Form,
    /// The value's placeholder in `--help`.
    pub value_name: &'static str,
    /// One line of help, with the unit.
    pub help: &'static str,
    /// Why it does not apply to the swing-up, when it does not.
    pub not_swingup: Option<&'static str>,
    /// Why it does not apply to a sweep, when it does not.
    pub not_sweep: Option<&'static str>,
}

const fn s(flag: &'static str, key: &'static str, value_name: &'static str, help: &'static str) -> Setting {
    Setting { flag, target: Target::Key(key), form: Form::Value, value_name, help, not_swingup: None, not_sweep: None }
}

impl Setting {
    const fn form(mut self, form: Form) -> Self {
        self.form = form;
        self
    }
    const fn target(mut self, target: Target) -> Self {
        self.target = target;
        self
    }
    const fn not_swingup(mut self, why: &'static str) -> Self {
        self.not_swingup = Some(why);
        self
    }
    const fn not_sweep(mut self, why: &'static str) -> Self {
        self.not_sweep = Some(why);
        self
    }

    /// The `--flag` spelling.
    pub fn long(&self) -> String {
        format!("--{}", self.flag)
    }

    /// The key it sets in `cfg` (which fixes the algorithm), or an error naming the flag (a
    /// key of `[algo]` that the run's algorithm does not have).
    pub fn key(&self, cfg: &TrainConfig) -> Result<&'static str, String> {
        match self.target {
            Target::Key(k) => match k.strip_prefix("algo.") {
                Some(own) if !cfg.algo.keys().iter().any(|key| key == own) => {
                    Err(format!("{}: not a setting of {}, this run's algo", self.long(), cfg.algo.name()))
                }
                _ => Ok(k),
            },
            Target::AlgoLr => Ok(cfg.lr_path()),
            Target::AlgoGamma => {
                cfg.gamma_path().ok_or_else(|| format!("{}: algo {} does not discount", self.long(), cfg.algo.name()))
            }
        }
    }

    /// The key as `--help` names it.
    pub fn key_help(&self) -> &'static str {
        match self.target {
            Target::Key(k) => k,
            Target::AlgoLr => "algo.lr (ARS: algo.step)",
            Target::AlgoGamma => "algo.gamma",
        }
    }

    /// The value of `text`, or an error naming the flag.
    pub fn value(&self, text: &str) -> Result<Value, String> {
        let text = text.trim();
        match self.form {
            Form::Value => Ok(scalar(text)),
            Form::Word(_) => Ok(Value::String(text.to_string())),
            Form::Floats(n) => {
                let v: Result<Vec<f64>, _> = text.split(',').map(|p| p.trim().parse::<f64>()).collect();
                match v {
                    Ok(v) if v.len() == n && v.iter().all(|x| x.is_finite()) => Ok(serde_json::json!(v)),
                    _ => Err(format!("{}: expected {n} comma-separated finite numbers, got `{text}`", self.long())),
                }
            }
        }
    }
}

/// A value as written on a command line or after `--set PATH=`: a whole number, a number, a
/// TOML value (`true`, `[0.9, 1.1]`, `"mlp"`), or else a bare word as a string.
pub fn scalar(text: &str) -> Value {
    if let Ok(u) = text.parse::<u64>() {
        return Value::from(u);
    }
    if let Ok(i) = text.parse::<i64>() {
        return Value::from(i);
    }
    if let Ok(x) = text.parse::<f64>() {
        // `nan` and `inf` stay words: no setting takes them, and the error then quotes them.
        return serde_json::Number::from_f64(x).map_or_else(|| Value::String(text.to_string()), Value::Number);
    }
    toml::from_str::<toml::Table>(&format!("v = {text}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .and_then(|v| serde_json::to_value(v).ok())
        .unwrap_or_else(|| Value::String(text.to_string()))
}

/// Insert `value` at the key `path` (`a.b`) of `map`.
pub fn insert(map: &mut Map<String, Value>, path: &str, value: Value) -> Result<(), Error> {
    let mut parts: Vec<&str> = path.split('.').collect();
    let last = parts.pop().unwrap_or(path);
    let mut m = map;
    for p in parts {
        let e = m.entry(p).or_insert_with(|| Value::Object(Map::new()));
        m = match e {
            Value::Object(o) => o,
            _ => return Err(Error::config(path, "is not a table")),
        };
    }
    m.insert(last.to_string(), value);
    Ok(())
}

fn normalize_words() -> Vec<&'static str> {
    vec!["episode", "batch"]
}
fn ars_policy_words() -> Vec<&'static str> {
    vec!["linear", "mlp", "odd_mlp"]
}
fn init_words() -> Vec<&'static str> {
    sip_policy::InitScheme::ALL.iter().map(|i| i.name()).collect()
}
fn precision_words() -> Vec<&'static str> {
    crate::train::config::Precision::ALL.iter().map(|p| p.name()).collect()
}
fn integrator_words() -> Vec<&'static str> {
    sip_dynamics::Integrator::ALL.iter().map(|i| i.name()).collect()
}

const NO_EVAL: &str = "a sweep runs no post-training evaluation";

/// Every setting with a flag of its own, in `--help` order. Any other key is reached with
/// `--set PATH=VALUE`.
pub const SETTINGS: &[Setting] = &[
    s("seed", "seed", "SEED", "Run seed"),
    s("max-trials", "max_trials", "N", "Trial cap, restarts included"),
    s("success-steps", "success_steps", "N", "Length of a training episode, steps"),
    s("lr", "", "LR", "Learning rate of the algorithm (ARS: its step size)")
        .target(Target::AlgoLr)
        .not_sweep("a sweep takes its learning rates from --lrs"),
    s("gamma", "", "GAMMA", "Discount factor of the algorithm")
        .target(Target::AlgoGamma)
        .not_sweep("a sweep takes its discount factors from --gammas"),
    s("entropy-coef", "algo.entropy_coef", "C", "VPG, PPO: entropy bonus coefficient, >= 0, raises the std"),
    s("norm-eps", "algo.norm_eps", "EPS", "VPG: epsilon of the return normalisation"),
    s("batch-episodes", "algo.batch_episodes", "N", "VPG: episodes per update"),
    s("normalize", "algo.normalize", "HOW", "VPG: return normalisation, per `episode` (the paper's) or `batch`")
        .form(Form::Word(normalize_words)),
    s("restart-after", "algo.restart_after", "N", "VPG, PPO: restart after N trials without progress, 0 = never"),
    s("polish-trials", "algo.polish_trials", "N", "VPG: polishing trials after success, 0 = none"),
    s("polish-lr", "algo.polish_lr", "LR", "VPG: polishing learning rate"),
    s("hidden", "hidden", "N", "Hidden units")
        .not_swingup("the swing-up's layer widths are `swingup.hidden` (--set swingup.hidden=[64,64])"),
    s("init", "init", "SCHEME", "Initialisation scheme of the network").form(Form::Word(init_words)),
    s("obs-scale", "obs_scale", "K1,K2,K3,K4", "Observation scale of x, alpha, x_dot, alpha_dot")
        .form(Form::Floats(4))
        .not_swingup("the swing-up's feature scales are `swingup.obs_scale` (five values)"),
    s("mean-scale", "mean_scale", "V", "Mean output scale, V"),
    s("std-scale", "std_scale", "V", "Std output scale, V"),
    s("std-floor", "std_floor", "V", "Std floor, V"),
    s("dt", "dt", "S", "Sample (control) period, s"),
    s("integrator", "integrator", "NAME", "Integration scheme of the plant").form(Form::Word(integrator_words)),
    s("reset-low", "reset_low", "X,ALPHA,XDOT,ALPHADOT", "Initial-state box, lower corner (m, rad, m/s, rad/s)")
        .form(Form::Floats(4)),
    s("reset-high", "reset_high", "X,ALPHA,XDOT,ALPHADOT", "Initial-state box, upper corner").form(Form::Floats(4)),
    s("curriculum-trials", "curriculum_trials", "N", "Grow the reset box from a fifth to all of it over N trials")
        .not_swingup("the swing-up starts near hanging (see swingup.spread_starts)"),
    s("quantize", "sensing.quantize", "BOOL", "Quantise the observed positions to encoder counts: true or false"),
    s(
        "velocity-filter",
        "sensing.velocity_filter_rad_s",
        "RAD_S",
        "Velocities from the derivative filter with this corner, rad/s; 0 = true velocities",
    ),
    s("sensor-noise", "sensing.noise", "X_M,ALPHA_RAD", "Position noise (std), m and rad").form(Form::Floats(2)),
    s("delay", "actuation.delay_steps", "N", "Actuation delay, whole samples"),
    s("play", "actuation.play_volts", "LO,HI", "Motor play per episode from U(LO, HI), V").form(Form::Floats(2)),
    s("voltage-noise", "actuation.voltage_noise_std", "V", "Voltage noise (std), V"),
    s("period-jitter", "actuation.period_jitter", "F", "Jittered sample period: each step dt (1 + F u), u in [-1, 1]"),
    s("tap-rate", "taps.rate_hz", "HZ", "Random taps per second"),
    s("tap-max", "taps.max_alpha_dot", "RAD_S", "Largest random tap, rad/s"),
    s("reward-alive", "reward.alive", "R", "Reward of a surviving step"),
    s("failure-reward", "reward.failure", "R", "Reward of the failing step"),
    s("reward-x", "reward.x", "W", "Penalty weight of (x / x_limit)^2"),
    s("reward-x-dot", "reward.x_dot", "W", "Penalty weight of x_dot^2"),
    s("reward-alpha", "reward.alpha", "W", "Penalty weight of (alpha / alpha_limit)^2"),
    s("reward-alpha-dot", "reward.alpha_dot", "W", "Penalty weight of alpha_dot^2"),
    s("reward-volts", "reward.volts", "W", "Penalty weight of (V / voltage_limit)^2"),
    s("gate-episodes", "gate.episodes", "N", "Validation episodes of the gate; 0 = the paper's one-trial criterion"),
    s("gate-seconds", "gate.seconds", "S", "Length of each validation episode, s"),
    s("gate-min-survival", "gate.min_survival", "F", "Fraction of validation episodes that must survive"),
    s("gate-every", "gate.every", "N", "Fewest trials between two validations"),
    s("gate-max-rms-x", "gate.max_rms_x_m", "M", "Largest RMS cart position of a validation, m; 0 = no check"),
    s("gate-confirm", "gate.confirm", "N", "Further fresh validations a passing policy must pass too"),
    s("eval-episodes", "eval_episodes", "N", "Episodes of the balance test after training").not_sweep(NO_EVAL),
    s("eval-seconds", "eval_seconds", "S", "Length of each balance-test episode, s")
        .not_swingup("the swing-up's evaluation episodes last 15 s")
        .not_sweep(NO_EVAL),
    s("tap-alpha-dot", "tap_alpha_dot", "RAD_S", "Tap of the tap test, rad/s")
        .not_swingup("the swing-up's evaluation has no tap test")
        .not_sweep(NO_EVAL),
    s("clip", "algo.clip", "EPS", "PPO: clip range of the ratio"),
    s("gae-lambda", "algo.gae_lambda", "LAMBDA", "PPO: GAE's lambda"),
    s("epochs", "algo.epochs", "N", "PPO: passes over each rollout"),
    s("minibatches", "algo.minibatches", "N", "PPO: minibatches per pass"),
    s("n-envs", "algo.n_envs", "N", "PPO: parallel environments"),
    s("rollout-steps", "algo.rollout_steps", "N", "PPO: steps per environment per rollout"),
    s(
        "validation-share",
        "algo.validation_share",
        "F",
        "PPO: the largest share of the run's env-steps the gate's validations may take; 0 = no limit",
    ),
    s(
        "precision",
        "algo.precision",
        "SCALAR",
        "PPO: the networks' scalar, f32 or f64 (f64: the balance's bits before f32)",
    )
    .form(Form::Word(precision_words)),
    s("ars-policy", "algo.policy", "KIND", "ARS: the policy searched, linear, mlp or odd_mlp")
        .form(Form::Word(ars_policy_words)),
    s("directions", "algo.directions", "N", "ARS: directions per iteration"),
    s("top", "algo.top", "N", "ARS: best directions used"),
    s("noise", "algo.noise", "SIGMA", "ARS: exploration noise"),
];

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Preset;

    #[test]
    fn every_setting_sets_a_key_the_config_has_under_its_type() {
        let nominal = TrainConfig::preset(Preset::Nominal);
        let mut flags = std::collections::HashSet::new();
        for s in SETTINGS {
            assert!(flags.insert(s.flag), "--{} twice", s.flag);
            let mut applies = 0;
            for algo in crate::Algo::ALL {
                let cfg = nominal.with_algo(algo);
                let Ok(key) = s.key(&cfg) else {
                    // Only a key of another algorithm's table (or ARS's missing gamma) is refused.
                    assert!(matches!(s.target, Target::AlgoGamma) || s.key_help().starts_with("algo."));
                    continue;
                };
                applies += 1;
                let mut cur = serde_json::to_value(&cfg).unwrap();
                for part in key.split('.') {
                    cur = cur.get(part).unwrap_or_else(|| panic!("--{}: no key {key}", s.flag)).clone();
                }
                // The current value, written as a user would, reads back to the same config.
                let text = match &cur {
                    Value::Array(a) => a.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(","),
                    Value::String(w) => w.clone(),
                    other => other.to_string(),
                };
                let mut m = Map::new();
                insert(&mut m, key, s.value(&text).unwrap()).unwrap();
                assert_eq!(cfg.with_overrides(&m).unwrap(), cfg, "--{} {text} ({})", s.flag, algo.name());
                if let Form::Word(words) = s.form {
                    assert!(words().contains(&text.as_str()), "--{}: `{text}` not among its words", s.flag);
                }
            }
            assert!(applies > 0, "--{} applies to no algorithm", s.flag);
        }
        // A flag of another algorithm's table is refused, naming the flag and the algorithm.
        let clip = SETTINGS.iter().find(|s| s.flag == "clip").unwrap();
        assert_eq!(clip.key(&nominal).unwrap_err(), "--clip: not a setting of vpg, this run's algo");
        assert_eq!(clip.key(&nominal.with_algo(crate::Algo::Ppo)), Ok("algo.clip"));
    }

    #[test]
    fn values_read_as_numbers_words_and_lists() {
        assert_eq!(scalar("18446744073709551615"), Value::from(u64::MAX));
        assert_eq!(scalar("-1"), Value::from(-1));
        assert_eq!(scalar("1e-3"), serde_json::json!(1e-3));
        assert_eq!(scalar("true"), Value::Bool(true));
        assert_eq!(scalar("[0.9, 1.1]"), serde_json::json!([0.9, 1.1]));
        assert_eq!(scalar("mlp"), Value::String("mlp".into()));
        assert_eq!(scalar("nan"), Value::String("nan".into()));
        let play = SETTINGS.iter().find(|s| s.flag == "play").unwrap();
        assert_eq!(play.value("0, 0.6").unwrap(), serde_json::json!([0.0, 0.6]));
        assert!(play.value("0").unwrap_err().contains("--play: expected 2"));
        assert!(play.value("0,inf").is_err());
        let gamma = SETTINGS.iter().find(|s| s.flag == "gamma").unwrap();
        assert!(gamma.key(&TrainConfig::preset(Preset::Default)).unwrap_err().contains("does not discount"));
    }
}
