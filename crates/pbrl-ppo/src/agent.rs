//! Actor and critic (separate MLPs), the policy distributions, and a host copy of the agent
//! for acting one observation at a time.
//!
//! Discrete actions: Categorical over the actor's logits. Continuous: Gaussian with the actor's
//! output as mean and a state-independent log-std parameter (CleanRL's `actor_logstd`).

use burn::module::{Module, Param};
use burn::tensor::activation::log_softmax;
use burn::tensor::{Device, Int, Tensor, TensorData};
use pbrl_envs::{Action, Space};
use pbrl_nn::host_mlp::HostMlp;
use pbrl_nn::nets::{MlpNets, NetSet};
use pbrl_nn::{Activation, Mlp, MlpConfig, floats};
use rand::{Rng, RngExt};
use rand_distr::{Distribution, StandardNormal};

/// `ln √(2π)`.
pub const LN_SQRT_2PI: f64 = 0.918_938_533_204_672_8;

/// What the policy outputs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ActionSpec {
    Discrete { n: usize },
    Continuous { dim: usize },
}

impl ActionSpec {
    pub fn from_space(space: &Space) -> Self {
        match space {
            Space::Discrete(d) => ActionSpec::Discrete { n: d.n },
            Space::Box(b) => ActionSpec::Continuous { dim: b.dim() },
        }
    }

    /// Actor outputs: logits or means.
    pub fn actor_outputs(self) -> usize {
        match self {
            ActionSpec::Discrete { n } => n,
            ActionSpec::Continuous { dim } => dim,
        }
    }

    /// Floats that store one action (1 for an index).
    pub fn action_width(self) -> usize {
        match self {
            ActionSpec::Discrete { .. } => 1,
            ActionSpec::Continuous { dim } => dim,
        }
    }
}

#[derive(Module, Debug)]
pub struct Agent {
    pub actor: Mlp,
    pub critic: Mlp,
    /// `actor_logstd` (continuous actions only).
    pub log_std: Option<Param<Tensor<1>>>,
}

/// Log-probabilities of the taken actions, entropies and values of a batch.
#[derive(Debug)]
pub struct Evaluated {
    pub logprob: Tensor<1>,
    pub entropy: Tensor<1>,
    pub value: Tensor<1>,
}

/// Actions of a batch, as the update feeds them back.
#[derive(Debug, Clone)]
pub enum ActionBatch {
    Discrete(Tensor<1, Int>),
    Continuous(Tensor<2>),
}

impl ActionBatch {
    /// A batch from actions stored row by row as floats (`width` per row, an index as a float
    /// for discrete actions).
    pub fn from_floats(spec: ActionSpec, actions: &[f32], device: &Device) -> Self {
        let width = spec.action_width();
        let m = actions.len() / width;
        match spec {
            ActionSpec::Discrete { .. } => ActionBatch::Discrete(Tensor::<1, Int>::from_data(
                TensorData::new(actions.iter().map(|&a| a as i64).collect::<Vec<_>>(), [m]),
                device,
            )),
            ActionSpec::Continuous { .. } => ActionBatch::Continuous(Tensor::<2>::from_data(
                TensorData::new(actions.to_vec(), [m, width]),
                device,
            )),
        }
    }
}

impl Agent {
    /// The actor's and the critic's places in [`Agent::nets`]; the log-std is its one free
    /// parameter (continuous actions).
    pub const ACTOR: usize = 0;
    pub const CRITIC: usize = 1;

    /// The agent's modules as the set an update trains: actor, critic, log-std (the agent's
    /// own visiting order, the order of the global gradient norm's sum).
    pub fn into_set(self) -> NetSet {
        NetSet {
            mlps: vec![self.actor, self.critic],
            extras: self.log_std.into_iter().collect(),
        }
    }

    /// The agent as the networks an update trains ([`Agent::into_set`]), with CleanRL's Adam
    /// at `adam_epsilon`, for `device`.
    pub fn nets(self, adam_epsilon: f32, device: &Device) -> MlpNets {
        MlpNets::new(self.into_set(), adam_epsilon, device)
    }

    /// The agent `nets` hold, with their current values.
    pub fn from_nets(nets: &MlpNets) -> Self {
        let NetSet { mlps, extras } = nets.modules();
        let [actor, critic]: [Mlp; 2] = mlps.try_into().expect("an actor and a critic");
        Agent {
            actor,
            critic,
            log_std: extras.into_iter().next(),
        }
    }

    /// What the actor outputs: a Gaussian's means when there is a log-std, logits otherwise.
    pub fn spec(&self) -> ActionSpec {
        let outputs = self
            .actor
            .layers
            .last()
            .expect("the actor has layers")
            .weight
            .val()
            .dims()[1];
        match self.log_std {
            Some(_) => ActionSpec::Continuous { dim: outputs },
            None => ActionSpec::Discrete { n: outputs },
        }
    }

    /// Actor `obs → hidden… → outputs` (output gain `actor_gain`), critic `obs → hidden… → 1`.
    #[allow(clippy::too_many_arguments)] // CleanRL's Agent constructor, one argument per knob
    pub fn new<R: Rng + ?Sized>(
        obs_dim: usize,
        spec: ActionSpec,
        hidden: &[usize],
        actor_gain: f64,
        critic_gain: f64,
        init_log_std: f64,
        device: &Device,
        rng: &mut R,
    ) -> Self {
        let sizes = |out: usize| {
            let mut s = vec![obs_dim];
            s.extend_from_slice(hidden);
            s.push(out);
            s
        };
        // CleanRL builds the critic first, then the actor.
        let critic = MlpConfig::new(sizes(1))
            .with_activation(Activation::Tanh)
            .with_output_gain(critic_gain)
            .init(device, rng);
        let actor = MlpConfig::new(sizes(spec.actor_outputs()))
            .with_activation(Activation::Tanh)
            .with_output_gain(actor_gain)
            .init(device, rng);
        let log_std = match spec {
            ActionSpec::Continuous { dim } => Some(Param::from_tensor(
                Tensor::<1>::ones([dim], device).mul_scalar(init_log_std),
            )),
            ActionSpec::Discrete { .. } => None,
        };
        Agent {
            actor,
            critic,
            log_std,
        }
    }

    pub fn value(&self, obs: Tensor<2>) -> Tensor<1> {
        let v = self.critic.forward(obs);
        let [b, _] = v.dims();
        v.reshape([b])
    }

    /// CleanRL's `get_action_and_value(x, action)`: log-prob of `actions`, entropy, value.
    pub fn evaluate(&self, obs: Tensor<2>, actions: &ActionBatch) -> Evaluated {
        let value = self.value(obs.clone());
        let out = self.actor.forward(obs);
        let [b, k] = out.dims();
        let (logprob, entropy) = match (actions, &self.log_std) {
            (ActionBatch::Discrete(a), None) => {
                let logp = log_softmax(out, 1);
                let taken = logp
                    .clone()
                    .gather(1, a.clone().reshape([b, 1]))
                    .reshape([b]);
                let entropy = (logp.clone().exp() * logp).sum_dim(1).reshape([b]).neg();
                (taken, entropy)
            }
            (ActionBatch::Continuous(a), Some(log_std)) => {
                let log_std = log_std.val().reshape([1, k]);
                let var = log_std.clone().mul_scalar(2.0).exp();
                let diff = a.clone() - out;
                let lp = (diff.clone() * diff).div(var.mul_scalar(2.0)).neg()
                    - log_std.clone()
                    - LN_SQRT_2PI;
                let logprob = lp.sum_dim(1).reshape([b]);
                let ent = (log_std + (0.5 + LN_SQRT_2PI))
                    .sum()
                    .reshape([1])
                    .expand([b]);
                (logprob, ent)
            }
            _ => panic!("action batch does not match the agent's action space"),
        };
        Evaluated {
            logprob,
            entropy,
            value,
        }
    }
}

/// The agent's weights copied to plain vectors, for acting one observation at a time (batch-1
/// inference through a tensor framework costs more than the forward pass itself). Refreshed
/// after every update; checked against the Burn forward pass in the tests.
#[derive(Debug, Clone)]
pub struct HostAgent {
    actor: HostMlp,
    critic: HostMlp,
    log_std: Option<Vec<f32>>,
    spec: ActionSpec,
}

/// One action with what PPO stores about it.
#[derive(Debug, Clone)]
pub struct Acted {
    pub action: Action,
    pub logprob: f32,
    pub value: f32,
}

/// What [`Agent::new`] builds, and what [`HostMlp`] copies.
const TANH: &str = "PPO's networks are tanh MLPs with biases";

impl HostAgent {
    pub fn from_agent(agent: &Agent, spec: ActionSpec) -> Self {
        HostAgent {
            actor: HostMlp::from_mlp(&agent.actor).expect(TANH),
            critic: HostMlp::from_mlp(&agent.critic).expect(TANH),
            log_std: agent.log_std.as_ref().map(|p| floats(p.val())),
            spec,
        }
    }

    /// The plain copy of `nets` ([`Agent::nets`]) for the action space `spec`.
    pub fn from_nets(nets: &MlpNets, spec: ActionSpec) -> Self {
        HostAgent {
            actor: nets.host_copy(Agent::ACTOR).expect(TANH),
            critic: nets.host_copy(Agent::CRITIC).expect(TANH),
            log_std: match spec {
                ActionSpec::Continuous { .. } => Some(nets.extra(0)),
                ActionSpec::Discrete { .. } => None,
            },
            spec,
        }
    }

    pub fn value(&self, obs: &[f32]) -> f32 {
        self.critic.infer(obs)[0]
    }

    /// Actor outputs (logits or means) for one observation, or for each of several (row-major),
    /// row by row the same values.
    pub fn actor_out(&self, obs: &[f32]) -> Vec<f32> {
        self.actor.infer(obs)
    }

    /// Logits or means per observation.
    pub fn actor_outputs(&self) -> usize {
        self.spec.actor_outputs()
    }

    /// Samples an action (or takes the mode when `deterministic`), with its log-probability
    /// and the state's value: what a PPO rollout stores.
    pub fn act<R: Rng + ?Sized>(&self, obs: &[f32], deterministic: bool, rng: &mut R) -> Acted {
        let out = self.actor_out(obs);
        let value = self.value(obs);
        let (action, logprob) = self.sample(&out, deterministic, rng);
        Acted {
            action,
            logprob,
            value,
        }
    }

    /// The action alone, from the actor alone (pair collection, which needs no value): the
    /// same action, from the same draws, as [`HostAgent::act`].
    pub fn action<R: Rng + ?Sized>(&self, obs: &[f32], deterministic: bool, rng: &mut R) -> Action {
        self.sample(&self.actor_out(obs), deterministic, rng).0
    }

    /// An action and its log-probability from the actor's outputs `out` (logits or means) for
    /// one observation.
    pub fn sample<R: Rng + ?Sized>(
        &self,
        out: &[f32],
        deterministic: bool,
        rng: &mut R,
    ) -> (Action, f32) {
        match self.spec {
            ActionSpec::Discrete { .. } => {
                let max = out.iter().copied().fold(f32::NEG_INFINITY, f32::max) as f64;
                let exps: Vec<f64> = out.iter().map(|&l| (l as f64 - max).exp()).collect();
                let z: f64 = exps.iter().sum();
                let a = if deterministic {
                    argmax(out)
                } else {
                    let u = rng.random::<f64>() * z;
                    let mut acc = 0.0;
                    let mut pick = exps.len() - 1;
                    for (i, e) in exps.iter().enumerate() {
                        acc += e;
                        if u < acc {
                            pick = i;
                            break;
                        }
                    }
                    pick
                };
                let logprob = (out[a] as f64 - max - z.ln()) as f32;
                (Action::Discrete(a as i64), logprob)
            }
            ActionSpec::Continuous { .. } => {
                let log_std = self
                    .log_std
                    .as_ref()
                    .expect("continuous agent has a log-std");
                let mut lp = 0.0f64;
                let a: Vec<f64> = out
                    .iter()
                    .zip(log_std)
                    .map(|(&m, &ls)| {
                        let z: f64 = if deterministic {
                            0.0
                        } else {
                            StandardNormal.sample(rng)
                        };
                        let std = (ls as f64).exp();
                        // Stored as float32, as the agent's tensors are.
                        let a = (m as f64 + std * z) as f32 as f64;
                        let d = a - m as f64;
                        lp += -(d * d) / (2.0 * std * std) - ls as f64 - LN_SQRT_2PI;
                        a
                    })
                    .collect();
                (Action::Continuous(a), lp as f32)
            }
        }
    }
}

fn argmax(xs: &[f32]) -> usize {
    let mut best = 0;
    for (i, &x) in xs.iter().enumerate() {
        if x > xs[best] {
            best = i;
        }
    }
    best
}
