//! The PPO loop: rollout, advantages, `update_epochs` passes of shuffled minibatches.

use crate::agent::{ActionSpec, Agent, HostAgent};
use crate::config::{ConfigError, PpoConfig};
use crate::gae::gae;
use crate::loss::{Targets, host_loss_head, normalize_advantages};
use crate::rollout::{RewardSource, Rollout};
use burn::tensor::Device;
use pbrl_envs::{Env, SyncVectorEnv};
use pbrl_learner::RewardSums;
use pbrl_nn::nets::MlpNets;
use rand::RngExt;
use rand::rngs::StdRng;
use serde::Serialize;
use std::time::Instant;

/// What one PPO iteration logs: CleanRL's scalars ([`UpdateStats`]), its wall times
/// ([`IterationTimes`]), and the episodes that ended during its rollout. The two parts are
/// the columns the study writes (`ppo.csv` and `timing.csv`), serialised as they are.
#[derive(Debug, Clone, Default, Serialize)]
pub struct IterationLog {
    pub global_step: usize,
    pub stats: UpdateStats,
    pub times: IterationTimes,
    /// (true return, length) of every episode that ended in this iteration's rollout.
    pub episodes: Vec<(f64, usize)>,
    /// With a learned reward: what it paid on this rollout against the environment's reward
    /// on the same steps (the wrapped reward the task's stack records as the truth).
    #[serde(skip)]
    pub learned: Option<RewardSums>,
}

/// CleanRL's logged scalars of one iteration, from its last minibatch where CleanRL's are.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct UpdateStats {
    pub policy_loss: f64,
    pub value_loss: f64,
    pub entropy: f64,
    pub old_approx_kl: f64,
    pub approx_kl: f64,
    pub clip_fraction: f64,
    pub explained_variance: f64,
    pub learning_rate: f64,
    /// Gradient steps taken (fewer than epochs × minibatches after a target-KL stop).
    pub gradient_steps: usize,
}

/// Wall times of one iteration, in seconds.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct IterationTimes {
    /// Environment steps per second over the whole iteration.
    pub sps: f64,
    pub rollout_secs: f64,
    /// Of `rollout_secs`: inside the environments' `step` (simulator and wrappers).
    pub rollout_env_secs: f64,
    /// Of `rollout_secs`: the policy and value networks choosing actions.
    pub rollout_policy_secs: f64,
    pub reward_secs: f64,
    pub update_secs: f64,
}

/// A PPO learner with its vector of training environments.
pub struct Ppo {
    pub config: PpoConfig,
    /// The actor, the critic and the log-std with their optimiser ([`Agent::nets`]).
    nets: MlpNets,
    /// A plain copy of them for acting, refreshed after every update.
    host: HostAgent,
    envs: SyncVectorEnv<Box<dyn Env>>,
    spec: ActionSpec,
    obs_dim: usize,
    next_obs: Vec<Vec<f64>>,
    next_done: Vec<bool>,
    /// Per-environment sums of the env's reward, for envs without `RecordEpisodeStatistics`.
    ep_acc: Vec<(f64, usize)>,
    rng: StdRng,
    pub global_step: usize,
}

impl std::fmt::Debug for Ppo {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Ppo")
            .field("config", &self.config)
            .field("global_step", &self.global_step)
            .finish_non_exhaustive()
    }
}

impl Ppo {
    /// A fresh agent for `envs` (one per `config.num_envs`): its weights, actions and
    /// minibatch shuffles are drawn from `rng`, the caller's stream for this agent; the
    /// environments are reset with `reset_seed` (env i with `reset_seed + i`). `device` is the
    /// backend's device (an autodiff copy is made here).
    pub fn new(
        config: PpoConfig,
        envs: Vec<Box<dyn Env>>,
        reset_seed: u64,
        mut rng: StdRng,
        device: &Device,
    ) -> Result<Self, ConfigError> {
        config.validate()?;
        if envs.len() != config.num_envs {
            return Err(ConfigError::Invalid {
                field: "num_envs",
                problem: format!(
                    "{} environments given for num_envs = {}",
                    envs.len(),
                    config.num_envs
                ),
            });
        }
        let envs = SyncVectorEnv::new(envs);
        let spec = ActionSpec::from_space(envs.single_action_space());
        let obs_dim = envs.single_observation_space().flat_dim();
        let agent = Agent::new(
            obs_dim,
            spec,
            &config.hidden,
            config.actor_output_gain,
            config.critic_output_gain,
            config.init_log_std,
            &device.clone().autodiff(),
            &mut rng,
        );
        let nets = agent.nets(config.adam_epsilon as f32, device);
        let host = HostAgent::from_nets(&nets, spec);
        let n = config.num_envs;
        let mut ppo = Ppo {
            config,
            nets,
            host,
            envs,
            spec,
            obs_dim,
            next_obs: Vec::new(),
            next_done: vec![false; n],
            ep_acc: vec![(0.0, 0); n],
            rng,
            global_step: 0,
        };
        ppo.reset_envs(reset_seed);
        Ok(ppo)
    }

    /// Swaps training environments with `other`, each with its running state (the next
    /// observation, done flags, episode sums): `other` continues exactly where this agent's
    /// environments stood, and the reverse. The authors' study trains several agents of a seed
    /// on one environment object this way (protocol §6.6).
    pub fn exchange_envs(&mut self, other: &mut Ppo) {
        assert!(
            self.obs_dim == other.obs_dim && self.config.num_envs == other.config.num_envs,
            "exchange_envs: agents of different tasks or num_envs"
        );
        std::mem::swap(&mut self.envs, &mut other.envs);
        std::mem::swap(&mut self.next_obs, &mut other.next_obs);
        std::mem::swap(&mut self.next_done, &mut other.next_done);
        std::mem::swap(&mut self.ep_acc, &mut other.ep_acc);
    }

    /// Resets every training environment (env i with `seed + i`), as at the start of a run.
    pub fn reset_envs(&mut self, seed: u64) {
        self.next_obs = self.envs.reset(Some(seed)).0;
        self.next_done = vec![false; self.envs.num_envs()];
        self.ep_acc = vec![(0.0, 0); self.envs.num_envs()];
    }

    pub fn host_agent(&self) -> &HostAgent {
        &self.host
    }

    /// The agent's networks as Burn modules, with their current values.
    pub fn agent(&self) -> Agent {
        Agent::from_nets(&self.nets)
    }

    pub fn action_spec(&self) -> ActionSpec {
        self.spec
    }

    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    pub fn envs(&self) -> &SyncVectorEnv<Box<dyn Env>> {
        &self.envs
    }

    /// Collects `num_steps` steps of every environment with the current policy; also returns
    /// the episodes that ended and the seconds spent in the environments and in the networks.
    pub fn collect(&mut self) -> (Rollout, Vec<(f64, usize)>, (f64, f64)) {
        let (t_max, n) = (self.config.num_steps, self.config.num_envs);
        let mut r = Rollout::default();
        let mut episodes = Vec::new();
        let (mut env_secs, mut policy_secs) = (0.0, 0.0);
        for _ in 0..t_max {
            let mut actions = Vec::with_capacity(n);
            for e in 0..n {
                let obs: Vec<f32> = self.next_obs[e].iter().map(|&x| x as f32).collect();
                let t0 = Instant::now();
                let acted = self.host.act(&obs, false, &mut self.rng);
                policy_secs += t0.elapsed().as_secs_f64();
                r.obs.extend_from_slice(&obs);
                r.dones.push(f32::from(u8::from(self.next_done[e])));
                r.logprobs.push(acted.logprob);
                r.values.push(acted.value);
                actions.push(acted.action);
            }
            let t0 = Instant::now();
            let s = self.envs.step(&actions);
            env_secs += t0.elapsed().as_secs_f64();
            self.global_step += n;
            for e in 0..n {
                r.env_rewards.push(s.rewards[e] as f32);
                let acc = &mut self.ep_acc[e];
                acc.0 += s.rewards[e];
                acc.1 += 1;
                let done = s.terminated[e] || s.truncated[e];
                let mut tv = None;
                if done {
                    let info = s.final_info[e].as_ref();
                    let ret = info
                        .and_then(|i| i.get("episode_return"))
                        .copied()
                        .unwrap_or(acc.0);
                    let len = info
                        .and_then(|i| i.get("episode_length"))
                        .map_or(acc.1, |&l| l as usize);
                    episodes.push((ret, len));
                    *acc = (0.0, 0);
                    if self.config.bootstrap_truncated && s.truncated[e] && !s.terminated[e] {
                        let fin: Vec<f32> = s.final_obs[e]
                            .as_ref()
                            .expect("final obs")
                            .iter()
                            .map(|&x| x as f32)
                            .collect();
                        tv = Some(self.host.value(&fin));
                    }
                }
                r.truncation_values.push(tv);
                self.next_done[e] = done;
            }
            r.actions.extend(actions);
            self.next_obs = s.obs;
        }
        (r, episodes, (env_secs, policy_secs))
    }

    /// Iterations `iterations` (global, 1-based) of a run of `total`, each at
    /// [`PpoConfig::learning_rate_at`] (CleanRL's linear annealing when `anneal_lr`), on
    /// `reward`; `each` hears every iteration's log with the learner after it (to evaluate it,
    /// record it). The loop every caller of PPO runs: the study's cells, the benches, the tests.
    pub fn train(
        &mut self,
        iterations: std::ops::Range<usize>,
        total: usize,
        reward: &mut RewardSource<'_>,
        mut each: impl FnMut(&Ppo, usize, IterationLog),
    ) {
        for k in iterations {
            let lr = self.config.learning_rate_at(k, total);
            let log = self.iteration(reward, lr);
            each(self, k, log);
        }
    }

    /// One iteration: rollout, rewards from `reward`, GAE, and the update at learning rate `lr`.
    pub fn iteration(&mut self, reward: &mut RewardSource<'_>, lr: f64) -> IterationLog {
        let start = Instant::now();
        let (rollout, episodes, (env_secs, policy_secs)) = self.collect();
        let rollout_secs = start.elapsed().as_secs_f64();
        let t_reward = Instant::now();
        let (rewards, learned): (Vec<f32>, _) = match reward {
            RewardSource::Env => (rollout.env_rewards.clone(), None),
            RewardSource::Learned(f) => {
                let r = f(&rollout.obs, &rollout.actions);
                assert_eq!(
                    r.len(),
                    rollout.actions.len(),
                    "learned reward: one value per step"
                );
                let sums = RewardSums::of(&r, &rollout.env_rewards);
                (r, Some(sums))
            }
        };
        let reward_secs = t_reward.elapsed().as_secs_f64();
        let next_value: Vec<f32> = self
            .next_obs
            .iter()
            .map(|o| {
                self.host
                    .value(&o.iter().map(|&x| x as f32).collect::<Vec<_>>())
            })
            .collect();
        let next_done: Vec<f32> = self
            .next_done
            .iter()
            .map(|&d| f32::from(u8::from(d)))
            .collect();
        let (advantages, returns) = gae(
            &rewards,
            &rollout.values,
            &rollout.dones,
            &rollout.truncation_values,
            &next_value,
            &next_done,
            self.config.num_envs,
            self.config.gamma,
            self.config.gae_lambda,
        );
        let t_update = Instant::now();
        let mut stats = self.update(&rollout, &advantages, &returns, lr);
        let update_secs = t_update.elapsed().as_secs_f64();
        stats.learning_rate = lr;
        stats.explained_variance = explained_variance(&rollout.values, &returns);
        IterationLog {
            global_step: self.global_step,
            stats,
            times: IterationTimes {
                sps: self.config.batch_size() as f64 / start.elapsed().as_secs_f64(),
                rollout_secs,
                rollout_env_secs: env_secs,
                rollout_policy_secs: policy_secs,
                reward_secs,
                update_secs,
            },
            episodes,
            learned,
        }
    }

    fn update(&mut self, r: &Rollout, advantages: &[f32], returns: &[f32], lr: f64) -> UpdateStats {
        let cfg = self.config.clone();
        let b = cfg.batch_size();
        let obs_dim = self.obs_dim;
        let width = self.spec.action_width();
        let act_f = r.action_floats();
        let mut inds: Vec<usize> = (0..b).collect();
        let mut log = UpdateStats::default();
        let mut clipfracs = Vec::new();
        'epochs: for _ in 0..cfg.update_epochs {
            // Fisher–Yates, as np.random.shuffle.
            for i in (1..b).rev() {
                let j = self.rng.random_range(0..=i);
                inds.swap(i, j);
            }
            for mb in inds.chunks(cfg.minibatch_size()) {
                let m = mb.len();
                let rows = |v: &[f32], w: usize| -> Vec<f32> {
                    mb.iter()
                        .flat_map(|&i| v[i * w..(i + 1) * w].iter().copied())
                        .collect()
                };
                let mb_obs = rows(&r.obs, obs_dim);
                let actions = rows(&act_f, width);
                let mut adv = rows(advantages, 1);
                if cfg.norm_adv {
                    adv = normalize_advantages(&adv);
                }
                let targets = Targets {
                    old_logprob: rows(&r.logprobs, 1),
                    advantages: adv,
                    returns: rows(returns, 1),
                    old_values: rows(&r.values, 1),
                };
                let step = gradient_step(
                    &mut self.nets,
                    self.spec,
                    &mb_obs,
                    &actions,
                    &targets,
                    &cfg,
                    lr,
                );
                let (mut kl_old, mut kl, mut clipped) = (0.0, 0.0, 0usize);
                for &lr_ in &step.logratio {
                    let ratio = (lr_ as f64).exp();
                    kl_old += -(lr_ as f64);
                    kl += (ratio - 1.0) - lr_ as f64;
                    clipped += usize::from((ratio - 1.0).abs() > cfg.clip_coef);
                }
                log.old_approx_kl = kl_old / m as f64;
                log.approx_kl = kl / m as f64;
                clipfracs.push(clipped as f64 / m as f64);
                log.policy_loss = step.policy_loss;
                log.value_loss = step.value_loss;
                log.entropy = step.entropy;
                log.gradient_steps += 1;
            }
            if let Some(target) = cfg.target_kl
                && log.approx_kl > target
            {
                break 'epochs;
            }
        }
        log.clip_fraction = clipfracs.iter().sum::<f64>() / clipfracs.len().max(1) as f64;
        self.host = HostAgent::from_nets(&self.nets, self.spec);
        log
    }
}

/// The scalars of one gradient step, and its log-ratios (for KL and clip statistics).
#[derive(Debug, Clone)]
pub struct StepStats {
    pub loss: f64,
    pub policy_loss: f64,
    pub value_loss: f64,
    pub entropy: f64,
    pub logratio: Vec<f32>,
}

/// One gradient step on one minibatch through the seam: the actor's and critic's forward pass,
/// CleanRL's loss and its gradient with respect to their outputs ([`host_loss_head`]), the
/// backward pass, global-norm clipping and Adam. `obs` holds the minibatch's observations row
/// by row, `actions` its actions (an index as a float for discrete actions).
pub fn gradient_step(
    nets: &mut MlpNets,
    spec: ActionSpec,
    obs: &[f32],
    actions: &[f32],
    targets: &Targets,
    cfg: &PpoConfig,
    lr: f64,
) -> StepStats {
    let pass = nets.forward(&[obs, obs]);
    let head = host_loss_head(
        spec,
        pass.outputs[Agent::ACTOR],
        pass.outputs[Agent::CRITIC],
        pass.extras.first().copied(),
        actions,
        targets,
        cfg,
    );
    let d_extras: Vec<&[f32]> = match spec {
        ActionSpec::Continuous { .. } => vec![&head.d_log_std],
        ActionSpec::Discrete { .. } => Vec::new(),
    };
    nets.backward(&[&head.d_out, &head.d_value], &d_extras);
    nets.step(lr, Some(cfg.max_grad_norm));
    StepStats {
        loss: head.loss,
        policy_loss: head.pg_loss,
        value_loss: head.v_loss,
        entropy: head.entropy,
        logratio: head.logratio,
    }
}

/// `1 − Var(returns − values) / Var(returns)` (NaN when the returns are constant).
pub fn explained_variance(values: &[f32], returns: &[f32]) -> f64 {
    let var = |xs: &mut dyn Iterator<Item = f64>| {
        let v: Vec<f64> = xs.collect();
        let m = v.iter().sum::<f64>() / v.len() as f64;
        v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64
    };
    let var_y = var(&mut returns.iter().map(|&x| x as f64));
    if var_y == 0.0 {
        return f64::NAN;
    }
    let var_res = var(&mut returns
        .iter()
        .zip(values)
        .map(|(&r, &v)| r as f64 - v as f64));
    1.0 - var_res / var_y
}
