//! The reward model r̂(s, a): observation ⊕ action (one-hot for discrete actions) → 3 × 256
//! tanh → 1, orthogonal init with gain √2 on every layer (the last included), zero biases,
//! then an output scaling to the true reward's range.

use burn::module::Module;
use burn::tensor::activation::sigmoid;
use burn::tensor::{Device, Tensor, TensorData};
use pbrl_envs::{Action, Space};
use pbrl_nn::{Activation, Mlp, MlpConfig};
use rand::Rng;
use serde::{Deserialize, Serialize};

/// How the network's output becomes a reward (docs/protocol.md §3).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind", deny_unknown_fields)]
pub enum OutputScale {
    /// `sigmoid(x) · (max − min) + min` (CartPole (0, 1); MuJoCo tasks).
    Sigmoid { min: f64, max: f64 },
    /// `−sigmoid(x)` ∈ (−1, 0) (Acrobot).
    NegSigmoid,
    /// The linear output (under SAC).
    Raw,
}

impl OutputScale {
    /// The scaling applied to the network's raw outputs `y` (`[n]`).
    pub fn apply(self, y: Tensor<1>) -> Tensor<1> {
        match self {
            OutputScale::Sigmoid { min, max } => sigmoid(y).mul_scalar(max - min).add_scalar(min),
            OutputScale::NegSigmoid => sigmoid(y).neg(),
            OutputScale::Raw => y,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RewardModelConfig {
    pub hidden: Vec<usize>,
    /// Orthogonal-init gain of every layer.
    pub gain: f64,
    pub scale: OutputScale,
}

impl RewardModelConfig {
    /// The paper's network: 3 × 256 tanh, gain √2, with the given scaling.
    pub fn paper(scale: OutputScale) -> Self {
        RewardModelConfig {
            hidden: vec![256, 256, 256],
            gain: std::f64::consts::SQRT_2,
            scale,
        }
    }
}

/// How an action enters the model: its float values, or a one-hot of `n` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ActionEncoding {
    OneHot { n: usize },
    Values { dim: usize },
}

impl ActionEncoding {
    pub fn from_space(space: &Space) -> Self {
        match space {
            Space::Discrete(d) => ActionEncoding::OneHot { n: d.n },
            Space::Box(b) => ActionEncoding::Values { dim: b.dim() },
        }
    }

    pub fn width(self) -> usize {
        match self {
            ActionEncoding::OneHot { n } => n,
            ActionEncoding::Values { dim } => dim,
        }
    }

    /// Appends the encoding of `a` (`None`: the paper's padded action, zeros or one-hot of 0).
    pub fn push(self, a: Option<&Action>, out: &mut Vec<f32>) {
        match (self, a) {
            (ActionEncoding::OneHot { n }, a) => {
                let i = match a {
                    Some(Action::Discrete(i)) => *i as usize,
                    None => 0,
                    Some(other) => panic!("continuous action {other} for a discrete reward model"),
                };
                out.extend((0..n).map(|k| f32::from(u8::from(k == i))));
            }
            (ActionEncoding::Values { dim }, Some(Action::Continuous(v))) => {
                assert_eq!(v.len(), dim, "action width");
                out.extend(v.iter().map(|&x| x as f32));
            }
            (ActionEncoding::Values { dim }, None) => out.extend(std::iter::repeat_n(0.0, dim)),
            (ActionEncoding::Values { .. }, Some(other)) => {
                panic!("discrete action {other} for a continuous reward model")
            }
        }
    }
}

#[derive(Module, Debug)]
pub struct RewardModel {
    pub net: Mlp,
    #[module(skip)]
    pub scale: OutputScale,
}

impl RewardModel {
    pub fn new<R: Rng + ?Sized>(
        cfg: &RewardModelConfig,
        input_dim: usize,
        device: &Device,
        rng: &mut R,
    ) -> Self {
        let mut sizes = vec![input_dim];
        sizes.extend_from_slice(&cfg.hidden);
        sizes.push(1);
        let net = MlpConfig::new(sizes)
            .with_activation(Activation::Tanh)
            .with_hidden_gain(cfg.gain)
            .with_output_gain(cfg.gain)
            .init(device, rng);
        RewardModel {
            net,
            scale: cfg.scale,
        }
    }

    /// `[n, input] → [n]` rewards.
    pub fn forward(&self, x: Tensor<2>) -> Tensor<1> {
        let y = self.net.forward(x);
        let [n, _] = y.dims();
        self.scaled(y.reshape([n]))
    }

    /// The output scaling applied to the network's raw outputs `y` (`[n]`).
    pub fn scaled(&self, y: Tensor<1>) -> Tensor<1> {
        self.scale.apply(y)
    }

    /// Rewards of `n` rows of inputs (row-major), without gradients.
    pub fn predict(&self, inputs: Vec<f32>, input_dim: usize, device: &Device) -> Vec<f32> {
        let n = inputs.len() / input_dim;
        let x = Tensor::<2>::from_data(TensorData::new(inputs, [n, input_dim]), device);
        pbrl_nn::floats(self.forward(x))
    }
}
