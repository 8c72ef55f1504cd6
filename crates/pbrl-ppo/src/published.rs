//! PPO at published settings, per task: the hyper-parameters, step budget, environment stack and
//! score with which CleanRL or RL Zoo report a result, and the threshold derived from it. The
//! learning benchmark (`cargo xtask bench ppo`) checks pbrl's PPO against them, and
//! `pbrl probe-task` trains its "trained policy" with them.

use crate::config::PpoConfig;
use crate::eval::evaluate;
use crate::ppo::Ppo;
use crate::rollout::RewardSource;
use burn::tensor::Device;
use pbrl_envs::wrappers::{
    ClipAction, ClipObservation, ClipReward, NormalizeObservation, NormalizeReward,
    RecordEpisodeStatistics, SharedRms,
};
use pbrl_envs::{Env, make};
use rand::SeedableRng;
use rand::rngs::StdRng;

/// How a published result is read, and so how pbrl's run is scored against it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Score {
    /// CleanRL's reading: the mean return of the final 10 % of training episodes.
    TrainingEpisodes,
    /// RL Zoo's reading (`benchmark.md`): the final policy's deterministic evaluation; here the
    /// mean over [`EVAL_EPISODES`] episodes from reset seeds 10 000 + k.
    DeterministicEval,
}

impl Score {
    /// How the score is read, in words (the benchmark's output and summary file).
    pub fn reading(self) -> &'static str {
        match self {
            Score::TrainingEpisodes => "final 10 % of training episodes",
            Score::DeterministicEval => "deterministic evaluation, 20 episodes",
        }
    }
}

/// Episodes of a [`Score::DeterministicEval`].
pub const EVAL_EPISODES: usize = 20;

/// One task's published run.
#[derive(Debug, Clone, Copy)]
pub struct Published {
    pub id: &'static str,
    pub steps: usize,
    pub threshold: f64,
    pub continuous: bool,
    /// The settings the threshold was reached with.
    pub config: fn() -> PpoConfig,
    /// CleanRL's continuous wrapper stack (RL Zoo's `normalize: true` is the same VecNormalize
    /// of observations and rewards, clipped at ±10); otherwise the environment as it is.
    pub normalize: bool,
    pub score: Score,
    /// Where the settings, the budget and the threshold come from.
    pub source: &'static str,
}

/// RL Zoo's settings (rl-baselines3-zoo `hyperparams/ppo.yml` at 208b6fd) on Stable-Baselines3's
/// PPO defaults: learning rate 3e-4 held constant, clip 0.2, no value clipping, value
/// coefficient 0.5, gradient norm 0.5, entropy 0, 64-64 tanh networks, time-limit truncations
/// bootstrapped.
fn rl_zoo(num_envs: usize, num_steps: usize, batch_size: usize, epochs: usize) -> PpoConfig {
    PpoConfig {
        learning_rate: 3e-4,
        anneal_lr: false,
        num_envs,
        num_steps,
        num_minibatches: num_envs * num_steps / batch_size,
        update_epochs: epochs,
        clip_vloss: false,
        ent_coef: 0.0,
        bootstrap_truncated: true,
        ..PpoConfig::cleanrl_discrete()
    }
}

/// RL Zoo's LunarLander-v2 and LunarLanderContinuous-v3 entries (identical): 16 envs × 1024
/// steps, minibatch 64, 4 epochs, γ 0.999, λ 0.98, entropy 0.01, no normalisation.
pub fn rl_zoo_lunar_lander() -> PpoConfig {
    PpoConfig {
        gamma: 0.999,
        gae_lambda: 0.98,
        ent_coef: 0.01,
        ..rl_zoo(16, 1024, 64, 4)
    }
}

/// RL Zoo's Swimmer-v4 entry: 4 envs × 1024 steps, minibatch 256, 10 epochs, lr 6e-4,
/// γ 0.9999, λ 0.98, normalised.
pub fn rl_zoo_swimmer() -> PpoConfig {
    PpoConfig {
        learning_rate: 6e-4,
        gamma: 0.9999,
        gae_lambda: 0.98,
        ..rl_zoo(4, 1024, 256, 10)
    }
}

/// RL Zoo's Pendulum-v1 entry without its gSDE exploration (pbrl's PPO samples a state-
/// independent Gaussian): 4 envs × 1024 steps, minibatch 64, 10 epochs, lr 1e-3, γ 0.9, λ 0.95.
pub fn rl_zoo_pendulum() -> PpoConfig {
    PpoConfig {
        learning_rate: 1e-3,
        gamma: 0.9,
        gae_lambda: 0.95,
        ..rl_zoo(4, 1024, 64, 10)
    }
}

/// RL Zoo's tuned Reacher-v2 entry: 1 env × 512 steps, minibatch 32, 5 epochs, lr 1.04019e-4,
/// γ 0.9, λ 1.0, clip 0.3, entropy 7.52585e-8, value coefficient 0.950368, gradient norm 0.9,
/// normalised.
pub fn rl_zoo_reacher() -> PpoConfig {
    PpoConfig {
        learning_rate: 1.04019e-4,
        gamma: 0.9,
        gae_lambda: 1.0,
        clip_coef: 0.3,
        ent_coef: 7.52585e-8,
        vf_coef: 0.950368,
        max_grad_norm: 0.9,
        ..rl_zoo(1, 512, 32, 5)
    }
}

/// Every task with a published run, the paper's four first.
pub const PUBLISHED: &[Published] = &[
    Published {
        id: "CartPole-v1",
        steps: 500_000,
        threshold: 475.0,
        continuous: false,
        config: PpoConfig::cleanrl_discrete,
        normalize: false,
        score: Score::TrainingEpisodes,
        source: "CleanRL ppo.py defaults and budget; Gymnasium's reward_threshold",
    },
    Published {
        id: "Acrobot-v1",
        steps: 500_000,
        threshold: -100.0,
        continuous: false,
        config: PpoConfig::cleanrl_discrete,
        normalize: false,
        score: Score::TrainingEpisodes,
        source: "CleanRL ppo.py defaults and budget; Gymnasium's reward_threshold",
    },
    Published {
        id: "InvertedPendulum-v4",
        steps: 1_000_000,
        threshold: 900.0,
        continuous: true,
        config: PpoConfig::cleanrl_continuous,
        normalize: true,
        score: Score::TrainingEpisodes,
        source: "CleanRL ppo_continuous_action.py defaults and budget",
    },
    Published {
        id: "HalfCheetah-v4",
        steps: 1_000_000,
        threshold: 1300.0,
        continuous: true,
        config: PpoConfig::cleanrl_continuous,
        normalize: true,
        score: Score::TrainingEpisodes,
        source: "CleanRL ppo_continuous_action.py defaults and budget",
    },
    // RL Zoo's tasks: the threshold is its published score minus its standard deviation
    // (rl-baselines3-zoo benchmark.md at 0088472: one training run, the final agent evaluated
    // deterministically), at RL Zoo's budget, scored the same way.
    Published {
        id: "LunarLander-v3",
        steps: 1_000_000,
        threshold: 210.0,
        continuous: false,
        config: rl_zoo_lunar_lander,
        normalize: false,
        score: Score::DeterministicEval,
        source: "RL Zoo ppo.yml LunarLander-v2, 1M; benchmark.md ppo LunarLander-v2 242.1 ± 31.8",
    },
    Published {
        id: "LunarLanderContinuous-v3",
        steps: 1_000_000,
        threshold: 239.0,
        continuous: true,
        config: rl_zoo_lunar_lander,
        normalize: false,
        score: Score::DeterministicEval,
        source: "RL Zoo ppo.yml LunarLanderContinuous-v3, 1M; benchmark.md ppo LunarLanderContinuous-v2 270.9 ± 32.1",
    },
    Published {
        id: "Pendulum-v1",
        steps: 100_000,
        threshold: -276.0,
        continuous: true,
        config: rl_zoo_pendulum,
        normalize: false,
        score: Score::DeterministicEval,
        source: "RL Zoo ppo.yml Pendulum-v1 (without gSDE), 100k; benchmark.md ppo Pendulum-v1 -172.2 ± 104.2",
    },
    Published {
        id: "Swimmer-v4",
        steps: 1_000_000,
        threshold: 272.0,
        continuous: true,
        config: rl_zoo_swimmer,
        normalize: true,
        score: Score::DeterministicEval,
        source: "RL Zoo ppo.yml Swimmer-v4, 1M; benchmark.md ppo Swimmer-v3 281.6 ± 9.7",
    },
    // Neither RL Zoo's benchmark.md nor CleanRL's documentation publishes a PPO score for
    // Reacher (v2, v4), so its settings are RL Zoo's tuned ones (where CleanRL publishes
    // nothing, RL Zoo's) and its threshold Gymnasium's reward_threshold, the return at which
    // the task counts as solved: a property of the policy, read from its deterministic
    // evaluation. (CleanRL's continuous defaults reach −8.4 there at 1 M steps, 3 seeds.)
    Published {
        id: "Reacher-v4",
        steps: 1_000_000,
        threshold: -3.75,
        continuous: true,
        config: rl_zoo_reacher,
        normalize: true,
        score: Score::DeterministicEval,
        source: "RL Zoo ppo.yml Reacher-v2, 1M (no published score); Gymnasium's reward_threshold",
    },
];

/// The published run of `id`, if there is one.
pub fn published(id: &str) -> Option<&'static Published> {
    PUBLISHED.iter().find(|p| p.id == id)
}

/// A trained agent with what its observations went through.
#[derive(Debug)]
pub struct Trained {
    pub ppo: Ppo,
    /// The observation statistics the agent was trained behind (with `normalize`).
    pub rms: Option<SharedRms>,
    /// (global step, true return) of every training episode.
    pub episodes: Vec<(usize, f64)>,
}

impl Published {
    /// The training stack: `RecordEpisodeStatistics` innermost (true returns); with `normalize`
    /// ClipAction, NormalizeObservation (on `rms`), clip ±10, NormalizeReward(γ), clip ±10;
    /// without it, continuous actions clipped to the space (as Stable-Baselines3 does).
    pub fn train_env(&self, gamma: f64, rms: Option<&SharedRms>) -> Box<dyn Env> {
        self.wrap(rms.map(|r| (r, true)), rms.map(|_| gamma))
    }

    /// What the trained agent acts in outside training: its observation normalisation frozen,
    /// the environment's own reward.
    pub fn policy_env(&self, rms: Option<&SharedRms>) -> Box<dyn Env> {
        self.wrap(rms.map(|r| (r, false)), None)
    }

    /// The published stack around a fresh environment, `RecordEpisodeStatistics` innermost
    /// (true returns). With `normalize`: ClipAction, NormalizeObservation (on `norm`'s
    /// statistics, updated or frozen as it says; `None`: statistics of its own), clip ±10 and,
    /// given `reward_gamma`, NormalizeReward(γ) and clip ±10. Without `normalize`, continuous
    /// actions clipped to the space (as Stable-Baselines3 does) and nothing else.
    pub fn wrap(
        &self,
        norm: Option<(&SharedRms, bool)>,
        reward_gamma: Option<f64>,
    ) -> Box<dyn Env> {
        let env = RecordEpisodeStatistics::new(make(self.id).expect("registered"));
        if !self.normalize {
            return if self.continuous {
                Box::new(ClipAction::new(env))
            } else {
                Box::new(env)
            };
        }
        let norm = match norm {
            None => NormalizeObservation::new(ClipAction::new(env)),
            Some((rms, update)) => {
                let mut n = NormalizeObservation::shared(ClipAction::new(env), rms.clone());
                n.set_update(update);
                n
            }
        };
        let env = ClipObservation::new(norm, -10.0, 10.0);
        match reward_gamma {
            None => Box::new(env),
            Some(gamma) => Box::new(ClipReward::new(
                NormalizeReward::new(env, gamma),
                -10.0,
                10.0,
            )),
        }
    }

    /// Fresh observation statistics for the task, as `NormalizeObservation` starts them.
    pub fn fresh_rms(&self) -> SharedRms {
        let dim = make(self.id)
            .expect("registered")
            .observation_space()
            .flat_dim();
        NormalizeObservation::<Box<dyn Env>>::new_shared_rms(dim)
    }

    /// Trains one seed at the published settings for `steps` environment steps.
    pub fn train(&self, steps: usize, seed: u64, device: &Device) -> Trained {
        let cfg = (self.config)();
        let rms = self.normalize.then(|| self.fresh_rms());
        let envs = (0..cfg.num_envs)
            .map(|_| self.train_env(cfg.gamma, rms.as_ref()))
            .collect();
        let mut ppo = Ppo::new(cfg.clone(), envs, seed, StdRng::seed_from_u64(seed), device)
            .expect("published settings are valid");
        let iterations = (steps / cfg.batch_size()).max(1);
        let mut episodes = Vec::new();
        ppo.train(
            1..iterations + 1,
            iterations,
            &mut RewardSource::Env,
            |_, _, log| {
                episodes.extend(log.episodes.iter().map(|&(r, _)| (log.global_step, r)));
            },
        );
        Trained { ppo, rms, episodes }
    }

    /// The run's score as the source reads it (see [`Score`]).
    pub fn score(&self, trained: &Trained, seed: u64) -> f64 {
        match self.score {
            Score::TrainingEpisodes => {
                let e = &trained.episodes;
                let tail = &e[e.len() - (e.len() / 10).max(1)..];
                tail.iter().map(|x| x.1).sum::<f64>() / tail.len() as f64
            }
            Score::DeterministicEval => {
                let envs = (0..EVAL_EPISODES)
                    .map(|_| self.policy_env(trained.rms.as_ref()))
                    .collect();
                let seeds: Vec<Option<u64>> = (0..EVAL_EPISODES as u64)
                    .map(|k| Some(10_000 + k))
                    .collect();
                let mut rng = StdRng::seed_from_u64(seed);
                evaluate(trained.ppo.host_agent(), envs, &seeds, true, &mut rng).mean
            }
        }
    }
}
