//! The SAC loop of CleanRL's `sac_continuous_action.py`, one environment step at a time.

use crate::buffer::{Batch, ReplayBuffer};
use crate::checkpoint::{
    Bits, CheckpointError, CountingRng, EnvHistory, State, invalid, io, put_f32, record,
    replace_dir, take_f32,
};
use crate::config::{SacConfig, SacConfigError};
use crate::nets::{Actor, Critics, SoftQ};
use burn::module::Module;
use burn::tensor::{Device, Tensor, TensorData};
use pbrl_envs::{Action, Env, EpisodeBatch, Space};
use pbrl_learner::{EvalStats, RewardSource};
use pbrl_nn::floats;
use pbrl_nn::nets::GraphModule;
use rand::rngs::StdRng;
use rand_distr::{Distribution, StandardNormal};
use serde::Serialize;
use std::path::Path;

/// torch's Adam on one scalar (the entropy coefficient's log α), written out because a
/// one-element Burn module would cost more than the arithmetic.
#[derive(Debug, Clone, Default)]
pub struct ScalarAdam {
    m: f64,
    v: f64,
    t: i32,
}

impl ScalarAdam {
    pub(crate) fn parts(&self) -> (Bits, Bits, i32) {
        (self.m.into(), self.v.into(), self.t)
    }

    pub(crate) fn from_parts((m, v, t): (Bits, Bits, i32)) -> Self {
        ScalarAdam {
            m: m.into(),
            v: v.into(),
            t,
        }
    }

    /// One step of `torch.optim.Adam` (β = 0.9, 0.999) on `p` with gradient `g`.
    pub fn step(&mut self, p: f64, g: f64, lr: f64, eps: f64) -> f64 {
        let (b1, b2) = (0.9, 0.999);
        self.t += 1;
        self.m = b1 * self.m + (1.0 - b1) * g;
        self.v = b2 * self.v + (1.0 - b2) * g * g;
        let bc1 = 1.0 - b1.powi(self.t);
        let bc2 = 1.0 - b2.powi(self.t);
        p - (lr / bc1) * self.m / ((self.v.sqrt() / bc2.sqrt()) + eps)
    }
}

/// `r + γ·(1 − done)·(min(Q1', Q2')(s', a') − α·log π(a'|s'))`, without gradients (CleanRL's
/// `next_q_value`); every tensor `[batch, 1]`.
pub fn soft_bellman_target(
    rewards: Tensor<2>,
    not_done: Tensor<2>,
    min_next_q: Tensor<2>,
    next_log_prob: Tensor<2>,
    alpha: f64,
    gamma: f64,
) -> Tensor<2> {
    let soft = min_next_q - next_log_prob.mul_scalar(alpha);
    (rewards + not_done * soft.mul_scalar(gamma)).detach()
}

/// CleanRL's `alpha_loss = mean(−exp(log α)·(log π + target_entropy))` and its derivative with
/// respect to log α (equal to the loss itself).
pub fn alpha_loss(log_alpha: f64, log_probs: &[f32], target_entropy: f64) -> (f64, f64) {
    let m = log_probs
        .iter()
        .map(|&x| f64::from(x) + target_entropy)
        .sum::<f64>()
        / log_probs.len() as f64;
    let loss = -log_alpha.exp() * m;
    (loss, loss)
}

/// The losses of one update (CleanRL's logged scalars).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Losses {
    pub qf1_loss: f64,
    pub qf2_loss: f64,
    pub qf1_value: f64,
    pub qf2_value: f64,
    /// Of the last policy update so far (NaN before the first).
    pub actor_loss: f64,
    pub alpha: f64,
    pub alpha_loss: f64,
}

impl Losses {
    /// Every loss NaN: the row of an evaluation before the first update.
    pub fn nan() -> Self {
        Losses {
            qf1_loss: f64::NAN,
            qf2_loss: f64::NAN,
            qf1_value: f64::NAN,
            qf2_value: f64::NAN,
            actor_loss: f64::NAN,
            alpha: f64::NAN,
            alpha_loss: f64::NAN,
        }
    }
}

/// What one environment step produced.
#[derive(Debug, Clone, Default)]
pub struct StepLog {
    /// (true return, length) when an episode ended at this step.
    pub episode: Option<(f64, usize)>,
    /// When this step trained the networks.
    pub losses: Option<Losses>,
    /// With a learned reward: (r̂ handed to the learner, the environment's reward) of this step.
    pub learned: Option<(f32, f32)>,
}

/// A SAC learner with its training environment.
pub struct Sac {
    pub config: SacConfig,
    /// On the autodiff device, each with its Adam and its inference copy
    /// (`pbrl_nn::nets::GraphModule`: on a GPU backend a CPU copy for acting one observation
    /// at a time).
    actor: GraphModule<Actor>,
    critics: GraphModule<Critics>,
    targets: Critics,
    pub log_alpha: f64,
    pub alpha: f64,
    alpha_optim: ScalarAdam,
    pub target_entropy: f64,
    buffer: ReplayBuffer,
    /// Whether the replay buffer is what the environment's history rebuilds: every transition
    /// in it stored with the environment's reward since the learner was made, and the buffer
    /// never emptied. A checkpoint then leaves the buffer out (its largest part by far) and
    /// `resume` rebuilds it while replaying the history.
    buffer_in_history: bool,
    env: Box<dyn Env>,
    space: Space,
    obs: Vec<f64>,
    obs_dim: usize,
    act_dim: usize,
    rng: CountingRng,
    /// What the training environment was sent: a checkpoint replays it (see [`crate::checkpoint`]).
    history: EnvHistory,
    reset_seed: u64,
    device: Device,
    /// Steps taken in all.
    pub global_step: usize,
    /// Steps since the replay buffer was last emptied: random actions and learning start
    /// count from here.
    pub phase_step: usize,
    last_actor_loss: f64,
    last_alpha_loss: f64,
    ep: (f64, usize),
}

impl std::fmt::Debug for Sac {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Sac")
            .field("config", &self.config)
            .field("global_step", &self.global_step)
            .field("alpha", &self.alpha)
            .finish_non_exhaustive()
    }
}

fn mat(v: Vec<f32>, rows: usize, cols: usize, device: &Device) -> Tensor<2> {
    Tensor::<2>::from_data(TensorData::new(v, [rows, cols]), device)
}

fn scalar(t: Tensor<1>) -> f64 {
    floats(t)[0] as f64
}

impl Sac {
    /// A fresh learner on `env` (a continuous-action task): its weights, actions and replay
    /// samples are drawn from `rng`, the caller's stream for this agent; the environment is
    /// reset with `reset_seed`. `device` is the backend's device.
    pub fn new(
        config: SacConfig,
        mut env: Box<dyn Env>,
        reset_seed: u64,
        mut rng: StdRng,
        device: &Device,
    ) -> Result<Self, SacConfigError> {
        config.validate()?;
        let space = env.action_space().clone();
        let Space::Box(b) = &space else {
            return Err(SacConfigError::Invalid {
                field: "env",
                value: env.id().to_string(),
                why: "SAC needs a continuous (Box) action space",
            });
        };
        let (low, high) = (b.low.clone(), b.high.clone());
        let obs_dim = env.observation_space().flat_dim();
        let act_dim = low.len();
        let device = device.clone().autodiff();
        let h = &config.hidden;
        let actor = Actor::new(
            obs_dim,
            act_dim,
            h,
            (config.log_std_min, config.log_std_max),
            (&low, &high),
            &device,
            &mut rng,
        );
        let critics = Critics {
            q1: SoftQ::new(obs_dim, act_dim, h, &device, &mut rng),
            q2: SoftQ::new(obs_dim, act_dim, h, &device, &mut rng),
        };
        let targets = critics.clone().no_grad();
        let eps = config.adam_epsilon as f32;
        let actor = GraphModule::new(actor, pbrl_nn::optim::adam(eps).init(), &device);
        let critics = GraphModule::new(critics, pbrl_nn::optim::adam(eps).init(), &device);
        let (obs, _) = env.reset(Some(reset_seed));
        let history = EnvHistory {
            resets: vec![(0, Some(reset_seed))],
            ..EnvHistory::default()
        };
        let (log_alpha, alpha) = if config.autotune {
            (0.0, 1.0)
        } else {
            (config.alpha.ln(), config.alpha)
        };
        Ok(Sac {
            buffer: ReplayBuffer::new(config.buffer_size, obs_dim, act_dim),
            buffer_in_history: true,
            config,
            actor,
            critics,
            targets,
            log_alpha,
            alpha,
            alpha_optim: ScalarAdam::default(),
            target_entropy: -(act_dim as f64),
            env,
            space,
            obs,
            obs_dim,
            act_dim,
            rng: CountingRng::new(rng),
            history,
            reset_seed,
            device,
            global_step: 0,
            phase_step: 0,
            last_actor_loss: f64::NAN,
            last_alpha_loss: f64::NAN,
            ep: (0.0, 0),
        })
    }

    /// Empties the replay buffer; the next `learning_starts` steps act at random again
    /// (appendix E: every outer iteration).
    pub fn reset_buffer(&mut self) {
        self.buffer = ReplayBuffer::new(self.config.buffer_size, self.obs_dim, self.act_dim);
        self.buffer_in_history = false;
        self.phase_step = 0;
    }

    /// Resets the training environment with `seed` (the running episode is abandoned).
    pub fn reset_env(&mut self, seed: u64) {
        self.obs = self.env.reset(Some(seed)).0;
        self.history
            .resets
            .push((self.global_step as u64, Some(seed)));
        self.ep = (0.0, 0);
    }

    /// The actor (on the autodiff device).
    pub fn actor(&self) -> &Actor {
        self.actor.module()
    }

    /// The twin critics (on the autodiff device).
    pub fn critics(&self) -> &Critics {
        self.critics.module()
    }

    pub fn buffer_len(&self) -> usize {
        self.buffer.len()
    }

    fn noise(&mut self, rows: usize) -> Tensor<2> {
        let device = self.device.clone();
        self.noise_on(rows, &device)
    }

    fn noise_on(&mut self, rows: usize, device: &Device) -> Tensor<2> {
        let v: Vec<f32> = (0..rows * self.act_dim)
            .map(|_| StandardNormal.sample(&mut self.rng))
            .collect();
        mat(v, rows, self.act_dim, device)
    }

    /// Actions for a batch of observations (row-major), stochastic or `tanh(mean)`. Runs off
    /// the autodiff graph: a tracked forward that is never backpropagated would leave its nodes
    /// registered on the device, and acting happens every step.
    pub fn act_batch(&mut self, obs: &[f32], deterministic: bool) -> Vec<f32> {
        let rows = obs.len() / self.obs_dim;
        let (actor, inner) = self.actor.inference(&self.device);
        let noise = self.noise_on(rows, &inner);
        let o = mat(obs.to_vec(), rows, self.obs_dim, &inner);
        let s = actor.sample(o, noise);
        floats(if deterministic {
            s.mean_action
        } else {
            s.action
        })
    }

    /// One environment step, and (after `learning_starts`) one SAC update.
    pub fn step(&mut self, reward: &mut RewardSource<'_>) -> StepLog {
        let obs32 = to_f32(&self.obs);
        let action: Vec<f64> = if self.phase_step < self.config.learning_starts {
            match self.space.sample(&mut self.rng) {
                Action::Continuous(a) => a,
                Action::Discrete(_) => unreachable!("checked in new"),
            }
        } else {
            self.act_batch(&obs32, false)
                .into_iter()
                .map(f64::from)
                .collect()
        };
        self.history.actions.extend_from_slice(&action);
        let action = Action::Continuous(action);
        let step = self.env.step(&action);
        let (r, learned) = match reward {
            RewardSource::Env => (step.reward as f32, None),
            RewardSource::Learned(f) => {
                self.buffer_in_history = false;
                let r = f(&obs32, std::slice::from_ref(&action))[0];
                (r, Some((r, step.reward as f32)))
            }
        };
        let next32 = to_f32(&step.obs);
        let Action::Continuous(a) = &action else {
            unreachable!()
        };
        self.buffer
            .add(&obs32, &next32, &to_f32(a), r, step.terminated);
        self.ep.0 += step.reward;
        self.ep.1 += 1;
        let mut log = StepLog {
            learned,
            ..StepLog::default()
        };
        if step.terminated || step.truncated {
            log.episode = Some(self.ep);
            self.ep = (0.0, 0);
            self.obs = self.env.reset(None).0;
            // After this step, which `global_step` counts at the end of `step`.
            self.history
                .resets
                .push((self.global_step as u64 + 1, None));
        } else {
            self.obs = step.obs;
        }
        if self.phase_step > self.config.learning_starts {
            log.losses = Some(self.update());
        }
        self.phase_step += 1;
        self.global_step += 1;
        log
    }

    fn update(&mut self) -> Losses {
        let n = self.config.batch_size;
        let b: Batch = self.buffer.sample(n, &mut self.rng);
        let dev = self.device.clone();
        let obs = mat(b.obs, n, self.obs_dim, &dev);
        let next_obs = mat(b.next_obs, n, self.obs_dim, &dev);
        let actions = mat(b.actions, n, self.act_dim, &dev);
        let rewards = mat(b.rewards, n, 1, &dev);
        let not_done = mat(b.dones, n, 1, &dev).neg().add_scalar(1.0);
        let gamma = self.config.gamma;
        // Soft Bellman target, without gradients (an untracked copy of the actor records no
        // graph).
        let noise = self.noise(n);
        let next = self
            .actor
            .module()
            .clone()
            .no_grad()
            .sample(next_obs.clone(), noise);
        let next_a = next.action.detach();
        let next_logp = next.log_prob.detach();
        let min_next = self.targets.min_q(next_obs, next_a);
        let target = soft_bellman_target(rewards, not_done, min_next, next_logp, self.alpha, gamma);
        let q1 = self
            .critics
            .module()
            .q1
            .forward(obs.clone(), actions.clone());
        let q2 = self.critics.module().q2.forward(obs.clone(), actions);
        let l1 = (q1.clone() - target.clone()).powi_scalar(2).mean();
        let l2 = (q2.clone() - target).powi_scalar(2).mean();
        let mut losses = Losses {
            qf1_loss: scalar(l1.clone()),
            qf2_loss: scalar(l2.clone()),
            qf1_value: scalar(q1.detach().mean()),
            qf2_value: scalar(q2.detach().mean()),
            ..Losses::default()
        };
        self.critics.step(self.config.q_lr, l1 + l2);
        let pf = self.config.policy_frequency;
        if self.phase_step.is_multiple_of(pf) {
            // TD3-style delayed update, repeated to compensate for the delay. The critics'
            // parameters are untracked here: their gradients from the actor loss would be
            // discarded anyway (CleanRL zeroes them before the next critic step), so only the
            // gradient with respect to the actions flows back.
            let frozen = self.critics.module().clone().no_grad();
            for _ in 0..pf {
                let noise = self.noise(n);
                let s = self.actor.module().sample(obs.clone(), noise);
                let min_q = frozen.min_q(obs.clone(), s.action);
                let actor_loss = (s.log_prob.mul_scalar(self.alpha) - min_q).mean();
                self.last_actor_loss = scalar(actor_loss.clone());
                self.actor.step(self.config.policy_lr, actor_loss);
                if self.config.autotune {
                    let noise = self.noise(n);
                    let actor = self.actor.module().clone().no_grad();
                    let logp = floats(actor.sample(obs.clone(), noise).log_prob);
                    let (loss, grad) = alpha_loss(self.log_alpha, &logp, self.target_entropy);
                    self.last_alpha_loss = loss;
                    self.log_alpha = self.alpha_optim.step(
                        self.log_alpha,
                        grad,
                        self.config.q_lr,
                        self.config.adam_epsilon,
                    );
                    self.alpha = self.log_alpha.exp();
                }
            }
        }
        if self
            .phase_step
            .is_multiple_of(self.config.target_network_frequency)
        {
            let critics = self.critics.module();
            let t = std::mem::replace(&mut self.targets, critics.clone().no_grad());
            self.targets = crate::polyak::polyak(critics, t, self.config.tau).no_grad();
        }
        losses.actor_loss = self.last_actor_loss;
        losses.alpha = self.alpha;
        losses.alpha_loss = self.last_alpha_loss;
        losses
    }

    /// `envs.len()` episodes in lockstep (one batched actor call per step), on the
    /// environments' own reward.
    pub fn evaluate(
        &mut self,
        envs: Vec<Box<dyn Env>>,
        seeds: &[Option<u64>],
        deterministic: bool,
    ) -> EvalStats {
        let mut batch = EpisodeBatch::new(envs, seeds);
        let idle = Action::Continuous(vec![0.0; self.act_dim]);
        while !batch.all_done() {
            let active: Vec<usize> = (0..batch.len()).filter(|&i| batch.active()[i]).collect();
            let obs: Vec<f32> = active
                .iter()
                .flat_map(|&i| batch.obs()[i].iter().map(|&x| x as f32))
                .collect();
            let acts = self.act_batch(&obs, deterministic);
            let mut actions = vec![idle.clone(); batch.len()];
            for (k, &i) in active.iter().enumerate() {
                let a = &acts[k * self.act_dim..(k + 1) * self.act_dim];
                actions[i] = Action::Continuous(a.iter().map(|&x| f64::from(x)).collect());
            }
            batch.step(&actions);
        }
        EvalStats::from_returns(batch.returns().to_vec(), batch.lengths().to_vec())
    }
}

impl Sac {
    /// Writes this learner to the directory `dir` (replacing a checkpoint there; see
    /// [`crate::checkpoint`]), between two steps, with the caller's own progress `caller`
    /// (`caller.json`, read back by [`crate::checkpoint::caller`]): both are replaced together.
    /// The replay buffer is written only where the environment's history cannot rebuild it
    /// (a learned reward, or a buffer emptied since the learner was made).
    pub fn save_checkpoint(
        &self,
        dir: &Path,
        caller: &serde_json::Value,
    ) -> Result<(), CheckpointError> {
        self.save(dir, caller, !self.buffer_in_history)
    }

    /// [`save_checkpoint`](Self::save_checkpoint), writing the replay buffer (`buffer.bin`)
    /// even where the history rebuilds it: a checkpoint that loads without rebuilding, in the
    /// format of checkpoints written before buffers were rebuilt.
    pub fn save_checkpoint_with_buffer(
        &self,
        dir: &Path,
        caller: &serde_json::Value,
    ) -> Result<(), CheckpointError> {
        self.save(dir, caller, true)
    }

    fn save(
        &self,
        dir: &Path,
        caller: &serde_json::Value,
        with_buffer: bool,
    ) -> Result<(), CheckpointError> {
        replace_dir(dir, |tmp| {
            let path = tmp.join("caller.json");
            std::fs::write(&path, caller.to_string()).map_err(io(&path))?;
            self.actor.save(&tmp.join("actor")).map_err(record(tmp))?;
            self.critics
                .save(&tmp.join("critics"))
                .map_err(record(tmp))?;
            let targets = tmp.join("targets.bpk");
            self.targets
                .clone()
                .into_record()
                .save(&targets)
                .map_err(record(&targets))?;
            let b = self.buffer.parts();
            if with_buffer {
                let mut bytes = Vec::new();
                for part in [b.obs, b.next_obs, b.actions, b.rewards, b.dones] {
                    put_f32(&mut bytes, part);
                }
                let path = tmp.join("buffer.bin");
                std::fs::write(&path, bytes).map_err(io(&path))?;
            }
            let mut bytes = Vec::with_capacity(8 * self.history.actions.len());
            for a in &self.history.actions {
                bytes.extend_from_slice(&a.to_le_bytes());
            }
            let path = tmp.join("history.bin");
            std::fs::write(&path, bytes).map_err(io(&path))?;
            let state = State {
                env_id: self.env.id().to_string(),
                reset_seed: self.reset_seed,
                config: serde_json::to_value(&self.config).expect("a SacConfig serialises"),
                obs_dim: self.obs_dim,
                act_dim: self.act_dim,
                log_alpha: self.log_alpha.into(),
                alpha: self.alpha.into(),
                alpha_adam: self.alpha_optim.parts(),
                obs: self.obs.iter().map(|&x| x.into()).collect(),
                global_step: self.global_step,
                phase_step: self.phase_step,
                last_actor_loss: self.last_actor_loss.into(),
                last_alpha_loss: self.last_alpha_loss.into(),
                episode: (self.ep.0.into(), self.ep.1),
                rng_words: self.rng.words(),
                buffer: (b.capacity, b.pos, b.len),
                buffer_in_history: Some(self.buffer_in_history),
                buffer_file: with_buffer,
                resets: self.history.resets.clone(),
                steps: self.global_step as u64,
            };
            let path = tmp.join("state.json");
            let text = serde_json::to_string_pretty(&state).expect("the state serialises");
            std::fs::write(&path, text).map_err(io(&path))
        })
    }

    /// The learner [`save_checkpoint`](Self::save_checkpoint) wrote to `dir`, made with the
    /// arguments it was first made with ([`new`](Self::new)'s: the same config, a fresh
    /// environment of the same task, the same reset seed and a fresh generator from the same
    /// seed). It continues exactly as the saved learner would have.
    pub fn resume(
        config: SacConfig,
        env: Box<dyn Env>,
        reset_seed: u64,
        rng: StdRng,
        device: &Device,
        dir: &Path,
    ) -> Result<Self, CheckpointError> {
        let path = dir.join("state.json");
        let text = std::fs::read_to_string(&path).map_err(io(&path))?;
        let state: State = serde_json::from_str(&text)
            .map_err(|e| invalid(&path, format!("not a SAC checkpoint's state: {e}")))?;
        let config_json = serde_json::to_value(&config).expect("a SacConfig serialises");
        let given = [
            ("env_id", env.id().to_string(), state.env_id.clone()),
            (
                "reset_seed",
                reset_seed.to_string(),
                state.reset_seed.to_string(),
            ),
            ("config", config_json.to_string(), state.config.to_string()),
        ];
        for (field, now, saved) in given {
            if now != saved {
                return Err(invalid(
                    &path,
                    format!("{field} is {saved}, resumed with {now}"),
                ));
            }
        }
        let mut sac = Sac::new(config, env, reset_seed, rng, device)
            .map_err(|e| invalid(&path, e.to_string()))?;
        if (sac.obs_dim, sac.act_dim) != (state.obs_dim, state.act_dim) {
            return Err(invalid(
                &path,
                format!(
                    "observation and action sizes {:?}, the environment's {:?}",
                    (state.obs_dim, state.act_dim),
                    (sac.obs_dim, sac.act_dim)
                ),
            ));
        }
        sac.actor = sac.actor.load(&dir.join("actor")).map_err(record(dir))?;
        sac.critics = sac
            .critics
            .load(&dir.join("critics"))
            .map_err(record(dir))?;
        let targets = dir.join("targets.bpk");
        let rec = burn::store::ModuleRecord::load(&targets).map_err(record(&targets))?;
        sac.targets = sac
            .targets
            .clone()
            .try_load_record(rec)
            .map_err(record(&targets))?
            .no_grad();
        let (capacity, pos, len) = state.buffer;
        if capacity != sac.config.buffer_size || len > capacity || pos >= capacity.max(1) {
            return Err(invalid(
                &path,
                format!("buffer (capacity, pos, len) {:?}", state.buffer),
            ));
        }
        // The buffer as saved, where it was.
        let path_b = dir.join("buffer.bin");
        let saved_buffer = if state.buffer_file {
            let bytes = std::fs::read(&path_b).map_err(io(&path_b))?;
            let mut at = 0;
            let (o, a) = (len * sac.obs_dim, len * sac.act_dim);
            let obs = take_f32(&bytes, &mut at, o, &path_b)?;
            let next_obs = take_f32(&bytes, &mut at, o, &path_b)?;
            let actions = take_f32(&bytes, &mut at, a, &path_b)?;
            let rewards = take_f32(&bytes, &mut at, len, &path_b)?;
            let dones = take_f32(&bytes, &mut at, len, &path_b)?;
            if at != bytes.len() {
                return Err(invalid(
                    &path_b,
                    format!("{} bytes, longer than its state says", bytes.len()),
                ));
            }
            Some(ReplayBuffer::from_parts(
                capacity,
                sac.obs_dim,
                sac.act_dim,
                pos,
                [obs, next_obs, actions, rewards, dones],
            ))
        } else if state.buffer_in_history == Some(true) {
            None
        } else {
            return Err(invalid(
                &path,
                "no buffer.bin, and the state does not say the history rebuilds the buffer",
            ));
        };
        // The environment, replayed from its history, and the buffer its transitions make
        // (what `step` stores with the environment's reward).
        let path_h = dir.join("history.bin");
        let bytes = std::fs::read(&path_h).map_err(io(&path_h))?;
        if state.steps != state.global_step as u64 {
            return Err(invalid(
                &path,
                format!(
                    "a history of {} steps for global_step {}",
                    state.steps, state.global_step
                ),
            ));
        }
        if bytes.len() as u64 != 8 * state.steps * sac.act_dim as u64 {
            return Err(invalid(
                &path_h,
                format!("{} bytes for {} steps", bytes.len(), state.steps),
            ));
        }
        let actions: Vec<f64> = bytes
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
            .collect();
        if state.resets.first() != Some(&(0, Some(reset_seed))) {
            return Err(invalid(
                &path,
                "the history does not start with the reset seed's reset",
            ));
        }
        let mut rebuilt = ReplayBuffer::new(capacity, sac.obs_dim, sac.act_dim);
        let mut next_reset = 1;
        let mut replayed = sac.obs.clone();
        for (k, a) in actions.chunks_exact(sac.act_dim).enumerate() {
            let step = sac.env.step(&Action::Continuous(a.to_vec()));
            rebuilt.add(
                &to_f32(&replayed),
                &to_f32(&step.obs),
                &to_f32(a),
                step.reward as f32,
                step.terminated,
            );
            replayed = step.obs;
            while let Some(&(at, seed)) = state.resets.get(next_reset) {
                if at != k as u64 + 1 {
                    break;
                }
                replayed = sac.env.reset(seed).0;
                next_reset += 1;
            }
        }
        if next_reset != state.resets.len() {
            return Err(invalid(&path, "a reset after the history's last step"));
        }
        sac.history = EnvHistory {
            resets: state.resets,
            actions,
        };
        // The observation the replay reached, checked against the saved one: the replay's
        // witness.
        let saved: Vec<f64> = state.obs.iter().map(|&b| b.into()).collect();
        if replayed
            .iter()
            .map(|x| x.to_bits())
            .ne(saved.iter().map(|x| x.to_bits()))
        {
            return Err(invalid(
                &path,
                "replaying the environment's history did not reach the saved observation (is the environment deterministic?)",
            ));
        }
        sac.obs = saved;
        match saved_buffer {
            Some(buffer) => {
                // A buffer the history rebuilds is one again (a checkpoint from before the
                // flag was saved learns it here).
                sac.buffer_in_history =
                    state.buffer_in_history.unwrap_or(true) && buffer == rebuilt;
                sac.buffer = buffer;
            }
            None => {
                let r = rebuilt.parts();
                let shape = (r.capacity, r.pos, r.len);
                if shape != state.buffer {
                    return Err(invalid(
                        &path,
                        format!(
                            "buffer (capacity, pos, len) {:?}, the history rebuilds {:?}",
                            state.buffer, shape
                        ),
                    ));
                }
                sac.buffer_in_history = true;
                sac.buffer = rebuilt;
            }
        }
        sac.log_alpha = state.log_alpha.into();
        sac.alpha = state.alpha.into();
        sac.alpha_optim = ScalarAdam::from_parts(state.alpha_adam);
        sac.global_step = state.global_step;
        sac.phase_step = state.phase_step;
        sac.last_actor_loss = state.last_actor_loss.into();
        sac.last_alpha_loss = state.last_alpha_loss.into();
        sac.ep = (state.episode.0.into(), state.episode.1);
        sac.rng.advance(state.rng_words);
        Ok(sac)
    }
}

/// The `f32`s the networks and the replay buffer hold, from the environment's `f64`s: what
/// `step` stores and what `resume` rebuilds the buffer with.
fn to_f32(xs: &[f64]) -> Vec<f32> {
    xs.iter().map(|&x| x as f32).collect()
}
