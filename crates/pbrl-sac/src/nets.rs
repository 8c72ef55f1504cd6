//! CleanRL's SAC networks: a tanh-squashed Gaussian actor and soft Q networks, 256-256 ReLU,
//! torch's default initialisation.

use burn::module::Module;
use burn::nn::Linear;
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor, TensorData};
use pbrl_nn::{Activation, Mlp, MlpConfig};
use rand::Rng;

/// The actor: `obs → hidden (ReLU) → mean, log_std`, log_std squashed into
/// `[log_std_min, log_std_max]` by `min + ½(max − min)(tanh(x) + 1)`.
#[derive(Module, Debug)]
pub struct Actor {
    pub trunk: Mlp,
    pub mean: Linear,
    pub log_std: Linear,
    #[module(skip)]
    pub log_std_min: f64,
    #[module(skip)]
    pub log_std_max: f64,
    /// `(high − low) / 2` and `(high + low) / 2` of the action space, `[1, act_dim]`.
    #[module(skip)]
    pub action_scale: Vec<f32>,
    #[module(skip)]
    pub action_bias: Vec<f32>,
}

/// One draw of the actor for a batch.
#[derive(Debug)]
pub struct ActorSample {
    /// Rescaled to the action bounds, `[batch, act_dim]`.
    pub action: Tensor<2>,
    /// `log π(action | obs)` with the tanh and scale correction, `[batch, 1]`.
    pub log_prob: Tensor<2>,
    /// `tanh(mean)` rescaled: the deterministic action.
    pub mean_action: Tensor<2>,
}

impl Actor {
    #[allow(clippy::too_many_arguments)]
    pub fn new<R: Rng + ?Sized>(
        obs_dim: usize,
        act_dim: usize,
        hidden: &[usize],
        (log_std_min, log_std_max): (f64, f64),
        (low, high): (&[f64], &[f64]),
        device: &Device,
        rng: &mut R,
    ) -> Self {
        let mut sizes = vec![obs_dim];
        sizes.extend_from_slice(hidden);
        let trunk = MlpConfig::new(sizes)
            .with_activation(Activation::Relu)
            .init_torch_default(device, rng);
        let h = *hidden.last().expect("at least one hidden layer");
        Actor {
            trunk,
            mean: pbrl_nn::init::torch_default_linear(h, act_dim, device, rng),
            log_std: pbrl_nn::init::torch_default_linear(h, act_dim, device, rng),
            log_std_min,
            log_std_max,
            action_scale: low
                .iter()
                .zip(high)
                .map(|(l, h)| ((h - l) / 2.0) as f32)
                .collect(),
            action_bias: low
                .iter()
                .zip(high)
                .map(|(l, h)| ((h + l) / 2.0) as f32)
                .collect(),
        }
    }

    fn row(&self, v: &[f32], device: &Device) -> Tensor<2> {
        Tensor::<2>::from_data(TensorData::new(v.to_vec(), [1, v.len()]), device)
    }

    /// The squashed Gaussian for `obs` with the standard-normal draws `noise` (same shape as
    /// the action): `x = mean + std·noise`, `y = tanh(x)`, `action = y·scale + bias`,
    /// `log π = Σ [log N(x; mean, std) − log(scale·(1 − y²) + 1e-6)]`.
    pub fn sample(&self, obs: Tensor<2>, noise: Tensor<2>) -> ActorSample {
        let device = obs.device();
        let h = relu(self.trunk.forward(obs));
        let mean = self.mean.forward(h.clone());
        let t = pbrl_nn::tanh::tanh(self.log_std.forward(h));
        let (lo, hi) = (self.log_std_min, self.log_std_max);
        let log_std = t.add_scalar(1.0).mul_scalar(0.5 * (hi - lo)).add_scalar(lo);
        let std = log_std.clone().exp();
        let x = mean.clone() + std * noise.clone();
        let y = pbrl_nn::tanh::tanh(x);
        let scale = self.row(&self.action_scale, &device);
        let bias = self.row(&self.action_bias, &device);
        let action = y.clone() * scale.clone() + bias.clone();
        // log N(x; mean, std) with (x − mean)/std = noise.
        let half_log_2pi = 0.5 * (2.0 * std::f64::consts::PI).ln();
        let normal = noise.powi_scalar(2).mul_scalar(-0.5) - log_std;
        let normal = normal.sub_scalar(half_log_2pi);
        let correction = (scale.clone() * y.powi_scalar(2).neg().add_scalar(1.0))
            .add_scalar(1e-6)
            .log();
        let log_prob = (normal - correction).sum_dim(1);
        let mean_action = pbrl_nn::tanh::tanh(mean) * scale + bias;
        ActorSample {
            action,
            log_prob,
            mean_action,
        }
    }
}

/// `Q(obs, action)`: `obs ⊕ action → hidden (ReLU) → 1`.
#[derive(Module, Debug)]
pub struct SoftQ {
    pub net: Mlp,
}

impl SoftQ {
    pub fn new<R: Rng + ?Sized>(
        obs_dim: usize,
        act_dim: usize,
        hidden: &[usize],
        device: &Device,
        rng: &mut R,
    ) -> Self {
        let mut sizes = vec![obs_dim + act_dim];
        sizes.extend_from_slice(hidden);
        sizes.push(1);
        SoftQ {
            net: MlpConfig::new(sizes)
                .with_activation(Activation::Relu)
                .init_torch_default(device, rng),
        }
    }

    /// `[batch, 1]`.
    pub fn forward(&self, obs: Tensor<2>, action: Tensor<2>) -> Tensor<2> {
        self.net.forward(Tensor::cat(vec![obs, action], 1))
    }
}

/// The twin soft Q networks, one module so that one optimiser steps both (CleanRL's
/// `q_optimizer` over `qf1` and `qf2`).
#[derive(Module, Debug)]
pub struct Critics {
    pub q1: SoftQ,
    pub q2: SoftQ,
}

impl Critics {
    /// `min(Q1, Q2)`, `[batch, 1]`.
    pub fn min_q(&self, obs: Tensor<2>, action: Tensor<2>) -> Tensor<2> {
        let a = self.q1.forward(obs.clone(), action.clone());
        let b = self.q2.forward(obs, action);
        a.min_pair(b)
    }
}
