//! Proximal Policy Optimization (Schulman et al. 2017) with Generalized Advantage Estimation
//! (Schulman et al. 2016), a leaf of the one loop ([`super::run`]), for every task: the same
//! PPO trains every task, in f32 or f64 (`algo.precision`, [`crate::train::config::Precision`]).
//!
//! Each iteration:
//! 1. **Rollout**: `n_envs` environments (environment `i` is the task's training environment
//!    `i`: each its own plant draws, generator and action noise) step side by side for
//!    `rollout_steps` steps; the policy runs once per step on the whole batch. The features of
//!    the task's input layout are normalised by running statistics frozen for the rollout
//!    (`normalize_observations`), then scaled; actions are sampled from the Gaussian policy,
//!    values come from the value network, rewards are the task's. An episode that is truncated
//!    (at `success_steps`) and the rollout's last step are bootstrapped with the value of the
//!    next observation.
//! 2. **Advantages** by GAE(lambda) within each episode; returns `A + V`.
//! 3. **Update**: `epochs` passes over the rollout in `minibatches` shuffled minibatches; per
//!    minibatch the advantages are normalised, the clipped surrogate's gradient
//!    ([`sip_policy::gaussian::GaussianPolicy::ppo_loss_and_grad`]) and the value loss's
//!    ([`sip_policy::mlp::Mlp::value_loss_and_grad`]) each clipped to `max_grad_norm`, and one
//!    Adam step on each network.
//! 4. **Gate** after a rollout the task finds worth validating: the rollout's policy, with the
//!    observation normalisation folded into its feature scales and first-layer biases,
//!    validated by the deployed f32 inference.
//!
//! Trials are episodes, counted over all environments in the order they end (step, then
//! environment). The rollout runs on one thread in a fixed order and every generator is seeded
//! from the run's seed, so a seed and a configuration give the same bits whatever the thread
//! count.

use crate::Error;
use crate::task::TaskSpec;
use crate::task::TrainEnv;
use crate::task::env::MAX_STATE;
use crate::train::common::{
    Columns, ObsNorm, Trajectory, clip_norms, derive_seed, for_each_minibatch, gather_rows, stream,
};
use crate::train::config::{PpoConfig, TrainConfig};
use crate::train::learner::{Batch, Diverged, Episode, Learner};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use sip_dynamics::SipRng;
use sip_policy::file::Network;
use sip_policy::gaussian::{GaussianPolicy, distributions, log_prob_given_ln_sigma};
use sip_policy::mlp::{Mlp, MlpWorkspace, Scalar};
use sip_policy::net::MAX_FEATURES;
use sip_policy::optim::Adam;

/// One environment of the rollout and its slice of the buffers.
struct Lane<T: Scalar> {
    env: TrainEnv,
    rng: SipRng,
    // The observation, `..state` of it.
    obs: [f64; MAX_STATE],
    ep_len: u32,
    ep_ret: f64,
    ep_abs_v: f64,
    ep_std: f64,
    // Per step: the network's input (features, normalised and scaled), the action and its
    // log-likelihood, the reward, whether the episode ended or failed there.
    feats: Vec<T>,
    raw: Vec<f64>,
    actions: Vec<f64>,
    logp: Vec<f64>,
    rewards: Vec<f64>,
    done: Vec<bool>,
    failed: Vec<bool>,
    // (step, the network's input for the observation after it) where the next step does not
    // continue the episode.
    boot: Vec<(usize, Vec<T>)>,
    values: Vec<f64>,
    next_value: Vec<f64>,
}

impl<T: Scalar> Lane<T> {
    fn clear(&mut self) {
        self.feats.clear();
        self.raw.clear();
        self.actions.clear();
        self.logp.clear();
        self.rewards.clear();
        self.done.clear();
        self.failed.clear();
        self.boot.clear();
        self.values.clear();
        self.next_value.clear();
    }
}

/// An episode that ended in a rollout, in the order it ended.
struct Ended {
    step: usize,
    lane: usize,
    episode: Episode,
}

/// The running normalisation of the features, frozen for a rollout: `(f - mean) / std`.
#[derive(Debug, Clone)]
struct Norm {
    mean: Vec<f64>,
    std: Vec<f64>,
}

/// The PPO learner in scalar `T`.
pub struct Ppo<T: Scalar> {
    cfg: TrainConfig,
    task: &'static dyn TaskSpec,
    p: PpoConfig,
    policy: GaussianPolicy<T>,
    value: Mlp<T>,
    adam_pi: Adam<T>,
    adam_v: Adam<T>,
    lanes: Vec<Lane<T>>,
    obs_norm: ObsNorm,
    shuffle_rng: SipRng,
    ws: MlpWorkspace<T>,
    // The last rollout: its normalisation and its policy as deployed.
    norm: Norm,
    rollout_policy: Option<Network>,
    worth: bool,
    // The stream of the networks, continued by each restart.
    init_rng: SipRng,
}

impl<T: Scalar> Ppo<T> {
    /// A learner for a validated configuration.
    pub fn new(cfg: &TrainConfig, p: PpoConfig, task: &'static dyn TaskSpec) -> Result<Self, Error> {
        cfg.validate()?;
        p.validate()?;
        let mut init_rng = SipRng::seed_from_u64(derive_seed(cfg.seed, stream::INIT));
        let (policy, value) = Self::networks(cfg, &p, task, &mut init_rng)?;
        let env_seed = derive_seed(cfg.seed, stream::ENVS);
        let mut lanes = Vec::with_capacity(p.n_envs as usize);
        for i in 0..p.n_envs {
            let mut env = TrainEnv::new(&task.plant(cfg, i), env_seed.wrapping_add(i as u64))?;
            let mut rng = SipRng::seed_from_u64(derive_seed(derive_seed(cfg.seed, stream::ACTIONS), i as u64));
            let mut obs = [0.0; MAX_STATE];
            env.begin(|env, first| task.start(cfg, env, first, &mut rng, 1), &mut obs)?;
            lanes.push(Lane {
                env,
                rng,
                obs,
                ep_len: 0,
                ep_ret: 0.0,
                ep_abs_v: 0.0,
                ep_std: 0.0,
                feats: Vec::new(),
                raw: Vec::new(),
                actions: Vec::new(),
                logp: Vec::new(),
                rewards: Vec::new(),
                done: Vec::new(),
                failed: Vec::new(),
                boot: Vec::new(),
                values: Vec::new(),
                next_value: Vec::new(),
            });
        }
        let n = task.info().inputs.len();
        Ok(Self {
            p,
            adam_pi: Adam::new(policy.net.num_params(), p.lr),
            adam_v: Adam::new(value.num_params(), p.lr),
            policy,
            value,
            lanes,
            obs_norm: ObsNorm::new(n),
            shuffle_rng: SipRng::seed_from_u64(derive_seed(cfg.seed, stream::SHUFFLE)),
            ws: MlpWorkspace::default(),
            norm: Norm { mean: vec![0.0; n], std: vec![1.0; n] },
            rollout_policy: None,
            worth: false,
            init_rng,
            cfg: cfg.clone(),
            task,
        })
    }

    /// A fresh policy and value network, drawn from `rng`.
    fn networks(
        cfg: &TrainConfig,
        p: &PpoConfig,
        task: &'static dyn TaskSpec,
        rng: &mut SipRng,
    ) -> Result<(GaussianPolicy<T>, Mlp<T>), Error> {
        let policy: GaussianPolicy<T> = crate::task::policy(task, cfg, rng)?;
        let v = task.value_shape(cfg, p.value_hidden);
        let mut widths = vec![task.info().inputs.len()];
        widths.extend_from_slice(&v.hidden);
        widths.push(1);
        let value = Mlp::init(&widths, v.activation, cfg.init, v.output_gain, rng)
            .map_err(|e| Error::config("algo.value_hidden", e.to_string()))?;
        Ok((policy, value))
    }

    fn normalisation(&self) -> Norm {
        let n = self.task.info().inputs.len();
        if self.p.normalize_observations && self.obs_norm.count() > 0.0 {
            Norm { mean: self.obs_norm.mean(), std: self.obs_norm.std() }
        } else {
            Norm { mean: vec![0.0; n], std: vec![1.0; n] }
        }
    }

    /// The network's input for the state `s`: the layout's features (into `raw`, for the
    /// running statistics), normalised by `norm`, scaled by the policy's feature scales.
    fn input(&self, s: &[f64; MAX_STATE], norm: &Norm, raw: &mut Vec<f64>, out: &mut Vec<T>) {
        let mut f = [0.0f64; MAX_FEATURES];
        let n = self.policy.inputs.len();
        self.policy.inputs.features_f64(&s[..self.policy.inputs.state_len()], &mut f);
        raw.extend_from_slice(&f[..n]);
        for (((v, m), sd), k) in f[..n].iter().zip(&norm.mean).zip(&norm.std).zip(&self.policy.obs_scale) {
            out.push(T::from_f64((v - m) / sd * k));
        }
    }

    /// The policy as saved and deployed: the layout's features in, the normalisation folded.
    fn deployable(&self, norm: &Norm) -> Network {
        self.policy.fold_normalisation(&norm.mean, &norm.std).to_network()
    }

    /// One rollout of every lane; the episodes that ended, in the order they ended.
    fn rollout(&mut self, trial: u32) -> Result<Vec<Ended>, Diverged> {
        let norm = self.norm.clone();
        let n = self.lanes.len();
        let inputs = self.policy.inputs.len();
        let mut batch: Vec<T> = Vec::with_capacity(n * inputs);
        let mut scratch = Vec::new();
        let mut ended = Vec::new();
        let (mut out64, mut mus, mut sigmas, mut ln_sigmas) = (Vec::new(), vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        let mut lanes = std::mem::take(&mut self.lanes);
        lanes.iter_mut().for_each(Lane::clear);
        let steps = self.p.rollout_steps as usize;
        let mut result = Ok(());
        'rollout: for k in 0..steps {
            batch.clear();
            for lane in &mut lanes {
                let at = batch.len();
                self.input(&lane.obs, &norm, &mut lane.raw, &mut batch);
                lane.feats.extend_from_slice(&batch[at..]);
            }
            let Ok(out) = self.policy.net.forward(&batch, &mut self.ws) else {
                result = Err(Diverged);
                break;
            };
            out64.clear();
            out64.extend(out.iter().map(|v| v.to_f64()));
            distributions(&self.policy.head, &out64, &mut mus, &mut sigmas, &mut ln_sigmas);
            for (i, lane) in lanes.iter_mut().enumerate() {
                let (mu, sigma) = (mus[i], sigmas[i]);
                let z: f64 = StandardNormal.sample(&mut lane.rng);
                let a = mu + sigma * z;
                if !a.is_finite() {
                    result = Err(Diverged);
                    break 'rollout;
                }
                lane.actions.push(a);
                lane.logp.push(log_prob_given_ln_sigma(a, mu, sigma, ln_sigmas[i]));
                let mut next = [0.0; MAX_STATE];
                let Ok(step) = lane.env.step(a, &self.cfg.reward, &mut next) else {
                    result = Err(Diverged);
                    break 'rollout;
                };
                let r = step.reward;
                lane.rewards.push(r);
                lane.ep_len += 1;
                lane.ep_ret += r;
                lane.ep_abs_v += step.voltage.abs();
                lane.ep_std += sigma;
                let over = step.terminated || step.truncated;
                lane.done.push(over);
                lane.failed.push(step.terminated);
                // Bootstrap from the observation after the step (the final one of a truncated
                // episode), unless the episode failed: the next step's value where that step
                // continues the episode, else evaluated below.
                if !step.terminated && (step.truncated || k + 1 == steps) {
                    let mut f = Vec::with_capacity(inputs);
                    scratch.clear();
                    self.input(&next, &norm, &mut scratch, &mut f);
                    lane.boot.push((k, f));
                }
                if over {
                    let len = lane.ep_len.max(1) as f64;
                    let episode = Episode {
                        length: lane.ep_len,
                        failed: step.terminated,
                        ret: lane.ep_ret,
                        mean_abs_v: lane.ep_abs_v / len,
                        mean_std: lane.ep_std / len,
                    };
                    ended.push(Ended { step: k, lane: i, episode });
                    (lane.ep_len, lane.ep_ret, lane.ep_abs_v, lane.ep_std) = (0, 0.0, 0.0, 0.0);
                    let (task, cfg, rng) = (self.task, &self.cfg, &mut lane.rng);
                    if lane.env.restart(|env, first| task.start(cfg, env, first, rng, trial), &mut lane.obs).is_err() {
                        result = Err(Diverged);
                        break 'rollout;
                    }
                } else {
                    lane.obs = next;
                }
            }
        }
        if result.is_ok() {
            result = self.values(&mut lanes);
        }
        self.lanes = lanes;
        result?;
        ended.sort_by_key(|e| (e.step, e.lane));
        Ok(ended)
    }

    /// The values of every step of the rollout and of the bootstrapped observations (they do
    /// not steer the rollout, so they are computed in one batch per lane afterwards).
    fn values(&mut self, lanes: &mut [Lane<T>]) -> Result<(), Diverged> {
        let mut vals = Vec::new();
        let mut boot_feats = Vec::new();
        for lane in lanes {
            self.value.predict(&lane.feats, &mut vals, &mut self.ws).map_err(|_| Diverged)?;
            lane.values.extend(vals.iter().map(|v| v.to_f64()));
            boot_feats.clear();
            lane.boot.iter().for_each(|b| boot_feats.extend_from_slice(&b.1));
            self.value.predict(&boot_feats, &mut vals, &mut self.ws).map_err(|_| Diverged)?;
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
        Ok(())
    }

    /// One update over the rollout; the last minibatch's loss.
    fn learn(&mut self, steps_so_far: u64) -> Result<f64, ()> {
        let p = self.p;
        let inputs = self.policy.inputs.len();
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
        let mut g_pi = vec![T::ZERO; self.policy.net.num_params()];
        let mut g_v = vec![T::ZERO; self.value.num_params()];
        let mut m_feats = Vec::new();
        let mut last = 0.0;
        for_each_minibatch(&all, &p, &mut self.shuffle_rng, |chunk, m| {
            m_feats.clear();
            gather_rows(&feats, inputs, chunk, &mut m_feats);
            let s = self
                .policy
                .ppo_loss_and_grad(
                    &m_feats,
                    &m.actions,
                    &m.logp,
                    &m.adv,
                    p.clip,
                    p.entropy_coef,
                    &mut g_pi,
                    &mut self.ws,
                )
                .map_err(|_| ())?;
            let vl = self.value.value_loss_and_grad(&m_feats, &m.ret, &mut g_v, &mut self.ws).map_err(|_| ())?;
            clip_norms(&mut g_pi, &mut g_v, p.max_grad_norm);
            self.adam_pi.step(&mut self.policy.net.theta, &g_pi).map_err(|_| ())?;
            self.adam_v.step(&mut self.value.theta, &g_v).map_err(|_| ())?;
            last = s.loss + vl;
            Ok(())
        })?;
        if !self.policy.is_f32_finite() || !self.value.theta.iter().all(|v| v.is_finite()) {
            return Err(());
        }
        Ok(last)
    }
}

impl<T: Scalar> Learner for Ppo<T> {
    fn initial_policy(&self) -> Result<Network, Error> {
        Ok(self.deployable(&self.normalisation()))
    }

    fn collect(&mut self, trial: u32) -> Result<Batch, Diverged> {
        self.norm = self.normalisation();
        let ended = self.rollout(trial)?;
        self.rollout_policy = Some(self.deployable(&self.norm));
        let failed = ended.iter().filter(|e| e.episode.failed).count();
        self.worth = self.task.worth_validating(failed, ended.len());
        let env_steps = self.lanes.iter().map(|l| l.rewards.len() as u64).sum();
        Ok(Batch { episodes: ended.into_iter().map(|e| e.episode).collect(), env_steps: Some(env_steps) })
    }

    fn episode_policy(&self, _: usize) -> Option<Network> {
        self.rollout_policy.clone()
    }

    fn update(&mut self, steps: u64) -> Result<Option<f64>, Diverged> {
        if self.p.normalize_observations {
            for l in &self.lanes {
                self.obs_norm.update(&l.raw);
            }
        }
        self.learn(steps).map(Some).map_err(|()| Diverged)
    }

    fn candidate(&self, _recorded: usize) -> Result<Option<Network>, Diverged> {
        Ok(if self.worth { self.rollout_policy.clone() } else { None })
    }

    fn restart_after(&self) -> u32 {
        self.p.restart_after
    }

    fn validation_share(&self) -> f64 {
        self.p.validation_share
    }

    fn restart(&mut self) -> Result<(), Error> {
        // Fresh networks, optimisers and statistics; the environments run on.
        let fresh = Self::networks(&self.cfg, &self.p, self.task, &mut self.init_rng)?;
        (self.policy, self.value) = fresh;
        self.adam_pi = Adam::new(self.policy.net.num_params(), self.p.lr);
        self.adam_v = Adam::new(self.value.num_params(), self.p.lr);
        self.obs_norm = ObsNorm::new(self.task.info().inputs.len());
        Ok(())
    }

    fn value_file(&self) -> Option<String> {
        // The value network sees the policy's input: fold the normalisation in as for it.
        let norm = self.normalisation();
        let n = self.policy.inputs.len();
        let scale: Vec<f64> = (0..n).map(|i| self.policy.obs_scale[i] / norm.std[i]).collect();
        let shift: Vec<f64> = (0..n).map(|i| norm.mean[i] * scale[i]).collect();
        Some(self.value.fold_input_shift(&shift).value_json(self.policy.inputs, &scale))
    }
}
