//! The learned swing-up: PPO (clipped surrogate, GAE(lambda), a value network, minibatch Adam
//! epochs) on a version-2 network that sees the full angle, `[x, sin alpha, cos alpha, x_dot,
//! alpha_dot]` ([`InputLayout::SinCos`]).
//!
//! The `[ppo]` table holds the algorithm's settings (learning rate and its schedule, gamma,
//! lambda, clip range, entropy bonus, environments, rollout length, epochs, minibatches, gradient
//! clip, advantage normalisation), `[swingup]` ([`SwingUpConfig`]) the network and the starts,
//! and the common tables the plant and its imperfections (`[params]`, `[randomize]`, `[sensing]`,
//! `[actuation]`, `[taps]`), the reward's weights (`[reward]`) and the gate (`[gate]`).
//!
//! Each iteration:
//! 1. **Rollout**: `n_envs` swing-up environments step side by side for `rollout_steps` steps;
//!    the policy runs once per step on the whole batch. Actions are drawn from the Gaussian head,
//!    the reward is
//!    `alive (1 + cos alpha)/2 - x (x/x_limit)^2 - x_dot x_dot^2 - alpha_dot alpha_dot^2 -
//!    volts (V/V_limit)^2` per step and `failure` for the step that leaves the track. A truncated
//!    episode (after `success_steps` steps) and the rollout's last step are bootstrapped with the
//!    value of the next observation.
//! 2. **Advantages** by GAE(lambda) within each episode; returns `A + V`.
//! 3. **Update**: `epochs` passes of `minibatches` shuffled minibatches, advantages normalised
//!    per minibatch, each network's gradient clipped to `max_grad_norm`, one Adam step each.
//! 4. **Gate** every `gate.every` iterations: the mean action of the deployed f32 inference on
//!    `gate.episodes` fresh near-hanging starts under the training conditions (plants drawn by
//!    `[randomize]`, the pairings of measurement and delay in turn under
//!    `swingup.mixed_sensing`, the track of `swingup.track_m`); it passes when at least `gate.min_survival` of them succeed
//!    (within 10 deg of upright for the last 3 s, the cart on the track,
//!    [`crate::evaluate::scenario`]). It stops at the first failure that decides it.
//!
//! Trials are training episodes, counted in the order they end (step, then environment). The
//! rollout runs on one thread in a fixed order and every generator is seeded from the run's
//! seed, so a seed and a configuration give the same bits.

use crate::Error;
use crate::evaluate::scenario::{ScenarioSpec, Start, run_spec};
use crate::train::conditions::RewardConfig;
use crate::train::config::{PpoConfig, TrainConfig};
use crate::train::gate::{GATE_STREAM, GateReport};
use crate::train::ppo::{Columns, Trajectory, clip_norm, for_each_minibatch};
use crate::train::run::{StopCause, TrialRecord, derive_seed};
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};
use sip_dynamics::{Env, EnvConfig, SipRng, State};
use sip_policy::mlp::{GaussianHead, Mlp, MlpWorkspace, Scalar};
use sip_policy::net::{Activation, InputLayout, Network};
use sip_policy::train::{Adam, gaussian_log_prob};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// Features the networks see.
pub const FEATURES: usize = 5;

/// The hidden layers' activation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HiddenActivation {
    /// `tanh` (smooth, as SB3's `MlpPolicy`; about three times slower to train here).
    Tanh,
    /// `max(0, v)` (the default).
    Relu,
}

impl HiddenActivation {
    fn activation(self) -> Activation {
        match self {
            HiddenActivation::Tanh => Activation::Tanh,
            HiddenActivation::Relu => Activation::Relu,
        }
    }
}

/// The swing-up's own settings (`[swingup]`). `Default` is the setting chosen by measurement
/// (README, "Swing-up").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SwingUpConfig {
    /// Hidden layer widths of the policy and of the value network, units (1 to 7 layers, each
    /// 1..=256). Default `[64, 64]`.
    pub hidden: Vec<usize>,
    /// Hidden activation, `relu` or `tanh`. Default `relu`.
    pub activation: HiddenActivation,
    /// Multiplies each feature `[x, sin alpha, cos alpha, x_dot, alpha_dot]` before the first
    /// layer (the weight file's `obs_scale`): 1/m, 1, 1, s/m, s/rad. Default
    /// `[2.5, 1, 1, 0.5, 0.1]` (each feature of order 1 over a swing).
    pub obs_scale: [f64; 5],
    /// Fraction of training episodes that start from a random point of the circle (angle
    /// uniform, `alpha_dot` within +-2 rad/s, the cart within +-0.1 m at rest) instead of near
    /// hanging (a common curriculum). The gate and every evaluation start near hanging. Default
    /// 0: measured, half the episodes from the circle kept the policy from ever learning to
    /// start the swing from rest (0 of 20 gate swing-ups after 2.2 M steps, against 20 of 20
    /// after 1.5 M without).
    pub spread_starts: f64,
    /// Half-length of the track in training and in the gate, m: leaving it ends the episode as
    /// a failure. Shorter than the plant's 0.4 m so that the policy keeps inside the rig's
    /// swing-up soft limit (0.36 m, `sip deploy --task swingup`) with a margin; every
    /// evaluation judges it on the full track. Default 0.32.
    pub track_m: f64,
    /// The environments (and the gate's episodes) cycle through the four pairings of the
    /// measurement (`[sensing]`'s, or the exact state) and the actuation delay
    /// (`[actuation]`'s, or none): the policy learns to swing up under each, so that it comes
    /// to rely neither on the filter's lag nor on the delay. Default true.
    pub mixed_sensing: bool,
}

impl Default for SwingUpConfig {
    fn default() -> Self {
        Self {
            hidden: vec![64, 64],
            activation: HiddenActivation::Relu,
            obs_scale: [2.5, 1.0, 1.0, 0.5, 0.1],
            spread_starts: 0.0,
            track_m: 0.32,
            mixed_sensing: true,
        }
    }
}

impl SwingUpConfig {
    /// Check the settings; the error names the first bad one.
    pub fn validate(&self) -> Result<(), Error> {
        let max_hidden = sip_policy::net::MAX_LAYERS - 1;
        if self.hidden.is_empty() || self.hidden.len() > max_hidden {
            return Err(Error::config("swingup.hidden", format!("must list 1 to {max_hidden} layer widths")));
        }
        if !self.hidden.iter().all(|w| (1..=sip_policy::net::MAX_WIDTH).contains(w)) {
            return Err(Error::config(
                "swingup.hidden",
                format!("every width must be in 1..={}", sip_policy::net::MAX_WIDTH),
            ));
        }
        if !self.obs_scale.iter().all(|v| v.is_finite()) {
            return Err(Error::config("swingup.obs_scale", "must be finite"));
        }
        if !(self.spread_starts.is_finite() && (0.0..=1.0).contains(&self.spread_starts)) {
            return Err(Error::config("swingup.spread_starts", "must be in [0, 1]"));
        }
        if !(self.track_m.is_finite() && self.track_m > 0.1 && self.track_m <= 0.4) {
            return Err(Error::config("swingup.track_m", "must be in (0.1, 0.4] m"));
        }
        Ok(())
    }

    fn widths(&self, outputs: usize) -> Vec<usize> {
        let mut w = vec![FEATURES];
        w.extend_from_slice(&self.hidden);
        w.push(outputs);
        w
    }
}

/// The scalar the networks train in: f32 (twice the vector width of f64, and the saved
/// weights are exactly those the f32 inference runs).
type F = f32;

/// The scaled features of an observation (computed in f64, rounded once).
#[inline]
fn features(o: &State, scale: &[f64; 5]) -> [F; 5] {
    let (s, c) = (o.alpha.sin(), o.alpha.cos());
    [o.x * scale[0], s * scale[1], c * scale[2], o.x_dot * scale[3], o.alpha_dot * scale[4]].map(|v| v as F)
}

/// The swing-up reward of one step (module docs).
#[inline]
fn reward(r: &RewardConfig, s: &State, volts: f64, failed: bool, env: &EnvConfig) -> f64 {
    if failed {
        return r.failure;
    }
    let sq = |v: f64| v * v;
    r.alive * 0.5 * (1.0 + s.alpha.cos())
        - r.x * sq(s.x / env.x_limit)
        - r.x_dot * sq(s.x_dot)
        - r.alpha_dot * sq(s.alpha_dot)
        - r.volts * sq(volts / env.voltage_limit)
}

/// One environment of the rollout and its slice of the buffers.
struct Lane {
    env: Env,
    rng: SipRng,
    obs: State,
    ep_len: u32,
    ep_ret: f64,
    ep_abs_v: f64,
    ep_std: f64,
    feats: Vec<F>,
    actions: Vec<f64>,
    logp: Vec<f64>,
    rewards: Vec<f64>,
    done: Vec<bool>,
    failed: Vec<bool>,
    // (step, features of the observation after it) where the next step does not continue.
    boot: Vec<(usize, [F; 5])>,
    values: Vec<f64>,
    next_value: Vec<f64>,
}

impl Lane {
    fn clear(&mut self) {
        self.feats.clear();
        self.actions.clear();
        self.logp.clear();
        self.rewards.clear();
        self.done.clear();
        self.failed.clear();
        self.boot.clear();
        self.values.clear();
        self.next_value.clear();
    }

    /// A new episode: near hanging (the environment's reset), or with probability `spread`
    /// from a random point of the circle.
    fn begin(&mut self, spread: f64) -> Result<(), Error> {
        self.obs = self.env.reset(None);
        if spread > 0.0 && self.rng.random::<f64>() < spread {
            let u = |rng: &mut SipRng, half: f64| half * (2.0 * rng.random::<f64>() - 1.0);
            let s =
                State::new(u(&mut self.rng, 0.1), u(&mut self.rng, std::f64::consts::PI), 0.0, u(&mut self.rng, 2.0));
            self.obs = self.env.reset_to(s)?;
        }
        Ok(())
    }
}

/// An episode that ended in a rollout.
struct Ended {
    step: usize,
    lane: usize,
    record: TrialRecord,
}

/// What a swing-up training run produced.
#[derive(Debug, Clone)]
pub struct SwingUpOutcome {
    /// Why the run ended.
    pub stop: StopCause,
    /// The gate passed.
    pub success: bool,
    /// Stopped early by the caller (a signal).
    pub interrupted: bool,
    /// Training episodes that ended.
    pub trials: u32,
    /// Environment steps of training (the gate's are in `gate.steps`).
    pub steps: u64,
    /// Iterations (rollout and update).
    pub iterations: u32,
    /// Wall time, s (the gate's validations included).
    pub wall_seconds: f64,
    /// The policy to keep: the one that passed the gate, else the one with the most successes
    /// in a validation, else the last.
    pub policy: Network,
    /// The value network (features in, the value out), saved beside the policy.
    pub value: Mlp<F>,
    /// What the gate did.
    pub gate: GateReport,
    /// Every training episode.
    pub history: Vec<TrialRecord>,
}

impl SwingUpOutcome {
    /// The policy as saved: its metadata say the task (`"task": "swingup"`, what `sip eval`,
    /// `sip deploy` and `sip rig` check) and the training (`success`, `trials`, the run's
    /// `seed`, `algo`, and `tool`, the program that trained it).
    pub fn weight_file(&self, seed: u64, tool: &str) -> Network {
        let mut net = self.policy.clone();
        net.metadata.insert("task".into(), serde_json::json!("swingup"));
        net.metadata.insert(
            "training".into(),
            serde_json::json!({"success": self.success, "trials": self.trials, "seed": seed, "algo": "ppo", "tool": tool}),
        );
        net
    }
}

/// The swing-up PPO trainer.
pub struct Trainer {
    cfg: TrainConfig,
    p: PpoConfig,
    head: GaussianHead,
    policy: Mlp<F>,
    value: Mlp<F>,
    adam_pi: Adam<F>,
    adam_v: Adam<F>,
    lanes: Vec<Lane>,
    shuffle_rng: SipRng,
    env_cfg: EnvConfig,
    ws: MlpWorkspace<F>,
}

impl Trainer {
    /// A trainer for a validated swing-up configuration (`task = "swingup"`).
    pub fn new(cfg: &TrainConfig) -> Result<Self, Error> {
        cfg.validate()?;
        if cfg.task != sip_dynamics::Task::SwingUp {
            return Err(Error::config("task", "the swing-up trainer runs task = \"swingup\""));
        }
        let s = &cfg.swingup;
        let p = cfg.ppo;
        let mut init_rng = SipRng::seed_from_u64(derive_seed(cfg.seed, 1));
        let act = s.activation.activation();
        let bad_net = |e: sip_policy::Error| Error::config("swingup.hidden", e.to_string());
        let policy = Mlp::init(&s.widths(2), act, cfg.init, 0.01, &mut init_rng).map_err(bad_net)?;
        let value = Mlp::init(&s.widths(1), act, cfg.init, 1.0, &mut init_rng).map_err(bad_net)?;
        let env_cfg = training_env(cfg);
        let env_seed = derive_seed(cfg.seed, 2);
        let mut lanes = Vec::with_capacity(p.n_envs as usize);
        for i in 0..p.n_envs {
            // Under `mixed_sensing` the lanes cycle through the pairings of measurement and
            // delay: the policy meets the rig's measurements and exact ones, late and on time.
            let lane_cfg = variant(&env_cfg, s.mixed_sensing, i);
            let env = Env::new(lane_cfg, env_seed.wrapping_add(i as u64))?;
            let mut lane = Lane {
                obs: env.observation(),
                env,
                rng: SipRng::seed_from_u64(derive_seed(derive_seed(cfg.seed, 3), i as u64)),
                ep_len: 0,
                ep_ret: 0.0,
                ep_abs_v: 0.0,
                ep_std: 0.0,
                feats: Vec::new(),
                actions: Vec::new(),
                logp: Vec::new(),
                rewards: Vec::new(),
                done: Vec::new(),
                failed: Vec::new(),
                boot: Vec::new(),
                values: Vec::new(),
                next_value: Vec::new(),
            };
            lane.begin(s.spread_starts)?;
            lanes.push(lane);
        }
        Ok(Self {
            p,
            head: GaussianHead { mean_scale: cfg.mean_scale, std_scale: cfg.std_scale, std_floor: cfg.std_floor },
            adam_pi: Adam::new(policy.num_params(), p.lr),
            adam_v: Adam::new(value.num_params(), p.lr),
            policy,
            value,
            lanes,
            shuffle_rng: SipRng::seed_from_u64(derive_seed(cfg.seed, 5)),
            env_cfg,
            ws: MlpWorkspace::default(),
            cfg: cfg.clone(),
        })
    }

    /// The policy as a version-2 weight file.
    pub fn network(&self) -> Network {
        network_of(&self.policy, &self.cfg)
    }

    /// One rollout of every lane; the episodes that ended, in the order they ended. `Err` on a
    /// non-finite action.
    fn rollout(&mut self) -> Result<Vec<Ended>, ()> {
        let scale = self.cfg.swingup.obs_scale;
        let n = self.lanes.len();
        let mut batch = Vec::with_capacity(n * FEATURES);
        let mut ended = Vec::new();
        let reward_cfg = self.cfg.reward;
        let spread = self.cfg.swingup.spread_starts;
        for lane in &mut self.lanes {
            lane.clear();
        }
        let steps = self.p.rollout_steps as usize;
        for k in 0..steps {
            batch.clear();
            for lane in &self.lanes {
                batch.extend_from_slice(&features(&lane.obs, &scale));
            }
            let out = self.policy.forward(&batch, &mut self.ws).map_err(|_| ())?;
            for (i, lane) in self.lanes.iter_mut().enumerate() {
                let (mu, sigma) = self.head.distribution([out[2 * i].to_f64(), out[2 * i + 1].to_f64()]);
                let z: f64 = StandardNormal.sample(&mut lane.rng);
                let a = mu + sigma * z;
                if !a.is_finite() {
                    return Err(());
                }
                lane.feats.extend_from_slice(&batch[i * FEATURES..(i + 1) * FEATURES]);
                lane.actions.push(a);
                lane.logp.push(gaussian_log_prob(a, mu, sigma));
                let step = lane.env.step(a).map_err(|_| ())?;
                let r = reward(&reward_cfg, &step.state, step.voltage, step.terminated, &self.env_cfg);
                lane.rewards.push(r);
                lane.ep_len += 1;
                lane.ep_ret += r;
                lane.ep_abs_v += step.voltage.abs();
                lane.ep_std += sigma;
                let over = step.terminated || step.truncated;
                lane.done.push(over);
                lane.failed.push(step.terminated);
                if !step.terminated && (step.truncated || k + 1 == steps) {
                    lane.boot.push((k, features(&step.obs, &scale)));
                }
                if over {
                    let len = lane.ep_len.max(1) as f64;
                    ended.push(Ended {
                        step: k,
                        lane: i,
                        record: TrialRecord {
                            trial: 0,
                            length: lane.ep_len,
                            mean_abs_v: lane.ep_abs_v / len,
                            mean_std: lane.ep_std / len,
                            loss: 0.0,
                            restarted: false,
                            ret: lane.ep_ret,
                            gate: None,
                        },
                    });
                    (lane.ep_len, lane.ep_ret, lane.ep_abs_v, lane.ep_std) = (0, 0.0, 0.0, 0.0);
                    lane.begin(spread).map_err(|_| ())?;
                } else {
                    lane.obs = step.obs;
                }
            }
        }
        // Values of every step and of the bootstrapped observations.
        let mut boot_feats = Vec::new();
        let mut vals = Vec::new();
        for lane in &mut self.lanes {
            self.value.predict(&lane.feats, &mut vals, &mut self.ws).map_err(|_| ())?;
            lane.values.extend(vals.iter().map(|v| v.to_f64()));
            boot_feats.clear();
            lane.boot.iter().for_each(|b| boot_feats.extend_from_slice(&b.1));
            self.value.predict(&boot_feats, &mut vals, &mut self.ws).map_err(|_| ())?;
            let mut boot = lane.boot.iter().map(|b| b.0).zip(&vals).peekable();
            for k in 0..lane.values.len() {
                let next = if lane.failed[k] {
                    0.0
                } else if let Some((_, v)) = boot.next_if(|b| b.0 == k) {
                    v.to_f64()
                } else {
                    lane.values[k + 1]
                };
                lane.next_value.push(next);
            }
        }
        ended.sort_by_key(|e| (e.step, e.lane));
        Ok(ended)
    }

    /// One update over the rollout; the last minibatch's loss, `Err` when it diverged.
    fn update(&mut self, steps_so_far: u64) -> Result<f64, ()> {
        let p = self.p;
        let mut feats = Vec::new();
        let mut all = Columns::default();
        for lane in &self.lanes {
            feats.extend_from_slice(&lane.feats);
            let tr = Trajectory {
                rewards: &lane.rewards,
                values: &lane.values,
                next_value: &lane.next_value,
                done: &lane.done,
            };
            all.push_lane(&lane.actions, &lane.logp, tr, &p);
        }
        if all.actions.is_empty() {
            return Ok(0.0);
        }
        let lr = p.lr_at(steps_so_far);
        self.adam_pi.lr = lr;
        self.adam_v.lr = lr;
        let mut g_pi = vec![0.0 as F; self.policy.num_params()];
        let mut g_v = vec![0.0 as F; self.value.num_params()];
        let mut m_feats = Vec::new();
        let mut last = 0.0;
        for_each_minibatch(&all, &p, &mut self.shuffle_rng, |chunk, m| {
            m_feats.clear();
            for &i in chunk {
                m_feats.extend_from_slice(&feats[i * FEATURES..(i + 1) * FEATURES]);
            }
            let (policy, ws) = (&self.policy, &mut self.ws);
            let s = policy
                .ppo_loss_and_grad(
                    self.head,
                    &m_feats,
                    &m.actions,
                    &m.logp,
                    &m.adv,
                    p.clip,
                    p.entropy_coef,
                    &mut g_pi,
                    ws,
                )
                .map_err(|_| ())?;
            let vl = self.value.value_loss_and_grad(&m_feats, &m.ret, &mut g_v, &mut self.ws).map_err(|_| ())?;
            clip_norm(&mut g_pi, p.max_grad_norm);
            clip_norm(&mut g_v, p.max_grad_norm);
            self.adam_pi.step(&mut self.policy.theta, &g_pi).map_err(|_| ())?;
            self.adam_v.step(&mut self.value.theta, &g_v).map_err(|_| ())?;
            last = s.loss + vl;
            Ok(())
        })?;
        let f32_ok = self.policy.theta.iter().all(|v| v.is_finite());
        if !f32_ok || !self.value.theta.iter().all(|v| v.is_finite()) {
            return Err(());
        }
        Ok(last)
    }

    /// Run until the gate passes, the trial cap, or `stop` is set.
    pub fn run(mut self, stop: &AtomicBool, on_trial: &mut dyn FnMut(&TrialRecord)) -> Result<SwingUpOutcome, Error> {
        let start = Instant::now();
        let cfg = self.cfg.clone();
        let interrupted = || stop.load(Ordering::Relaxed);
        let mut gate = SwingGate::new(&cfg);
        let mut history: Vec<TrialRecord> = Vec::new();
        let mut steps = 0u64;
        let mut iterations = 0u32;
        let mut cause = StopCause::TrialCap;
        let mut best: Option<(u32, Network)> = None;
        let mut kept: Option<Network> = None;
        while (history.len() as u32) < cfg.max_trials {
            if interrupted() {
                cause = StopCause::Interrupted;
                break;
            }
            let Ok(ended) = self.rollout() else {
                cause = StopCause::Diverged { trial: history.len() as u32 + 1 };
                break;
            };
            iterations += 1;
            steps += self.lanes.iter().map(|l| l.rewards.len() as u64).sum::<u64>();
            let first = history.len();
            for e in ended {
                if history.len() as u32 >= cfg.max_trials {
                    break;
                }
                history.push(TrialRecord { trial: history.len() as u32 + 1, ..e.record });
            }
            let Ok(loss) = self.update(steps) else {
                cause = StopCause::Diverged { trial: history.len() as u32 };
                break;
            };
            history[first..].iter_mut().for_each(|r| r.loss = loss);
            if iterations % cfg.gate.every == 0 {
                let net = self.network();
                match gate.attempt(&net, &interrupted)? {
                    None => {
                        history[first..].iter().for_each(&mut *on_trial);
                        cause = StopCause::Interrupted;
                        break;
                    }
                    Some(succeeded) => {
                        if let Some(last) = history.last_mut() {
                            last.gate = Some(succeeded);
                        }
                        if gate.report.passed {
                            kept = Some(net);
                            history[first..].iter().for_each(&mut *on_trial);
                            cause = StopCause::Success;
                            break;
                        }
                        if best.as_ref().is_none_or(|(b, _)| succeeded > *b) {
                            best = Some((succeeded, net));
                        }
                    }
                }
            }
            history[first..].iter().for_each(&mut *on_trial);
        }
        let success = cause == StopCause::Success;
        let policy = kept.or(best.map(|b| b.1)).unwrap_or_else(|| self.network());
        Ok(SwingUpOutcome {
            stop: cause,
            success,
            interrupted: cause == StopCause::Interrupted,
            trials: history.len() as u32,
            steps,
            iterations,
            wall_seconds: start.elapsed().as_secs_f64(),
            policy,
            value: self.value,
            gate: gate.report,
            history,
        })
    }
}

/// The value network's JSON text (`format: "sip-value"`, version 2: the layers as in a
/// version-2 weight file, on the features of `inputs` scaled by `obs_scale`; one output, the
/// value). Saved beside a run's policy; not needed to deploy it.
pub fn value_json<T: Scalar>(value: &Mlp<T>, cfg: &TrainConfig) -> String {
    let layers: Vec<serde_json::Value> = value
        .to_dense()
        .iter()
        .map(|l| serde_json::json!({"W": l.w, "b": l.b, "activation": l.activation.name()}))
        .collect();
    let v = serde_json::json!({
        "format": "sip-value",
        "version": 2,
        "inputs": InputLayout::SinCos.name(),
        "obs_scale": cfg.swingup.obs_scale,
        "layers": layers,
    });
    serde_json::to_string_pretty(&v).unwrap_or_default() + "\n"
}

/// Variant `k` of the conditions `cfg` under `swingup.mixed_sensing`: `k % 4` picks the
/// measurement (the rig's for 0 and 2, the exact state for 1 and 3) and the actuation delay
/// (the configured one for 0 and 3, none for 1 and 2), so that every pairing occurs; without
/// mixing, `cfg` itself.
fn variant(cfg: &EnvConfig, mixed: bool, k: u32) -> EnvConfig {
    if !mixed {
        return *cfg;
    }
    let sensor = if k % 2 == 0 { cfg.sensor } else { sip_dynamics::SensorConfig::default() };
    let action_delay = if k % 4 == 0 || k % 4 == 3 { cfg.action_delay } else { 0 };
    EnvConfig { sensor, action_delay, ..*cfg }
}

/// The training environment: the training conditions on the track of `swingup.track_m`.
fn training_env(cfg: &TrainConfig) -> EnvConfig {
    EnvConfig { x_limit: cfg.swingup.track_m, ..cfg.env_config() }
}

/// `policy` as a version-2 weight file of `cfg`'s head and feature scales.
fn network_of(policy: &Mlp<F>, cfg: &TrainConfig) -> Network {
    Network {
        inputs: InputLayout::SinCos,
        layers: policy.to_dense(),
        obs_scale: cfg.swingup.obs_scale.to_vec(),
        mean_scale: cfg.mean_scale,
        std_scale: cfg.std_scale,
        std_floor: cfg.std_floor,
        metadata: Default::default(),
    }
}

/// The swing-up gate: fresh near-hanging starts under the training conditions.
struct SwingGate {
    spec: ScenarioSpec,
    mixed: bool,
    base_seed: u64,
    report: GateReport,
}

impl SwingGate {
    fn new(cfg: &TrainConfig) -> Self {
        let g = cfg.gate;
        let episodes = g.episodes.max(1);
        let needed = ((g.min_survival * episodes as f64) - 1e-9).ceil().max(1.0) as u32;
        Self {
            spec: ScenarioSpec {
                name: "gate".into(),
                env: EnvConfig { max_steps: 0, ..training_env(cfg) },
                episodes,
                seconds: g.seconds,
                start: Start::Draw { seed: 0 },
                settle: None,
                plants: None,
            },
            mixed: cfg.swingup.mixed_sensing,
            base_seed: derive_seed(cfg.seed, GATE_STREAM),
            report: GateReport {
                enabled: true,
                passed: false,
                attempts: 0,
                episodes,
                seconds: g.seconds,
                needed: needed.min(episodes),
                last_survived: 0,
                best_survived: 0,
                last_rms_x_m: 0.0,
                max_rms_x_m: 0.0,
                steps: 0,
            },
        }
    }

    /// Validate `net`: `Some(successes)`, or `None` when interrupted. The validation stops as
    /// soon as it cannot pass (a failing policy costs one episode, not all of them).
    fn attempt(&mut self, net: &Network, interrupted: &dyn Fn() -> bool) -> Result<Option<u32>, Error> {
        let mut ctrl = net.to_f32();
        ctrl.as_ref().check().map_err(|e| Error::config("swingup", e.to_string()))?;
        // Fresh starts every attempt (never those of training or of an earlier attempt).
        let base = self.base_seed.wrapping_add(self.report.attempts as u64 * self.spec.episodes as u64);
        let allowed = self.spec.episodes - self.report.needed;
        let (mut ok, mut failed, mut sum_x2, mut run) = (0u32, 0u32, 0.0, 0u32);
        for i in 0..self.spec.episodes {
            // The pairings of measurement and delay in turn, as in training (`mixed_sensing`).
            let env = variant(&self.spec.env, self.mixed, i);
            let start = Start::Draw { seed: base.wrapping_add(i as u64) };
            let spec = ScenarioSpec { episodes: 1, start, env, ..self.spec.clone() };
            let r = run_spec(&mut ctrl, &spec, None, interrupted)?;
            if !r.complete {
                return Ok(None);
            }
            run += 1;
            self.report.steps += (r.seconds / spec.env.dt).round() as u64;
            sum_x2 += r.rms_x_m * r.rms_x_m;
            if r.swingup.is_some_and(|s| s.succeeded == 1) {
                ok += 1;
            } else {
                failed += 1;
                if failed > allowed {
                    break;
                }
            }
        }
        let r_rms = (sum_x2 / run.max(1) as f64).sqrt();
        let rep = &mut self.report;
        rep.attempts += 1;
        rep.last_survived = ok;
        rep.best_survived = rep.best_survived.max(ok);
        rep.last_rms_x_m = r_rms;
        rep.passed = ok >= rep.needed;
        Ok(Some(ok))
    }
}
