//! A multi-layer perceptron built from a serialisable config, the way Burn's examples build
//! every model (`config.init(device)`), with CleanRL's orthogonal initialisation.
// Upstream marks burn-ndarray deprecated; the design keeps it a selectable backend, and its
// custom-operation impls here name it.
#![cfg_attr(feature = "ndarray", allow(deprecated))]

use crate::init;
#[cfg(feature = "flex")]
use burn::backend::Flex;
#[cfg(feature = "ndarray")]
use burn::backend::NdArray;
use burn::backend::autodiff::Autodiff;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::ops::ModuleOps;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Backend, Dispatch, backend_extension};
use burn::config::Config;
use burn::module::Module;
use burn::nn::Linear;
use burn::tensor::{Device, Tensor};
use rand::Rng;

/// Hidden-layer non-linearity.
#[derive(Config, Debug, Copy, PartialEq, Eq)]
pub enum Activation {
    /// [`crate::tanh::tanh`], the vectorised tanh.
    Tanh,
    Relu,
}

/// Layer sizes from input to output, activation, and orthogonal-init gains.
#[derive(Config, Debug, PartialEq)]
pub struct MlpConfig {
    /// `[input, hidden…, output]`; at least two entries.
    pub sizes: Vec<usize>,
    #[config(default = "Activation::Tanh")]
    pub activation: Activation,
    /// Gain of every hidden layer's orthogonal init (CleanRL: √2).
    #[config(default = "std::f64::consts::SQRT_2")]
    pub hidden_gain: f64,
    /// Gain of the output layer's init (CleanRL: 0.01 actor, 1.0 critic).
    #[config(default = 1.0)]
    pub output_gain: f64,
}

#[derive(Module, Debug)]
pub struct Mlp {
    pub layers: Vec<Linear>,
    #[module(skip)]
    pub activation: Activation,
}

impl MlpConfig {
    /// Builds the network on `device`, drawing the initial weights from `rng`.
    pub fn init<R: Rng + ?Sized>(&self, device: &Device, rng: &mut R) -> Mlp {
        assert!(
            self.sizes.len() >= 2,
            "an MLP needs an input and an output size"
        );
        let n = self.sizes.len() - 1;
        let layers = (0..n)
            .map(|i| {
                let gain = if i + 1 == n {
                    self.output_gain
                } else {
                    self.hidden_gain
                };
                init::linear(self.sizes[i], self.sizes[i + 1], gain, device, rng)
            })
            .collect();
        Mlp {
            layers,
            activation: self.activation,
        }
    }
}

impl MlpConfig {
    /// Builds the network with torch's default `nn.Linear` initialisation instead of the
    /// orthogonal one (the gains are ignored): CleanRL's SAC.
    pub fn init_torch_default<R: Rng + ?Sized>(&self, device: &Device, rng: &mut R) -> Mlp {
        assert!(
            self.sizes.len() >= 2,
            "an MLP needs an input and an output size"
        );
        let layers = self
            .sizes
            .windows(2)
            .map(|w| init::torch_default_linear(w[0], w[1], device, rng))
            .collect();
        Mlp {
            layers,
            activation: self.activation,
        }
    }
}

impl Mlp {
    /// `[batch, input] → [batch, output]`; the activation follows every layer but the last.
    pub fn forward(&self, mut x: Tensor<2>) -> Tensor<2> {
        let n = self.layers.len();
        let host = crate::backend::is_host(&x.device());
        for (i, layer) in self.layers.iter().enumerate() {
            x = match &layer.bias {
                Some(bias) if host => Tensor::from_dispatch(<Dispatch as HostLinear>::pbrl_linear(
                    x.into_dispatch(),
                    layer.weight.val().into_dispatch(),
                    bias.val().into_dispatch(),
                )),
                _ => layer.forward(x),
            };
            if i + 1 < n {
                x = match self.activation {
                    Activation::Tanh => crate::tanh::tanh(x),
                    Activation::Relu => burn::tensor::activation::relu(x),
                };
            }
        }
        x
    }
}

/// A linear layer with bias as one operation on the host backends: the backend's own `linear`,
/// which on an autodiff device is Burn's single differentiable `linear` (its backward computes
/// the input, weight and bias gradients in one step). Burn 0.22's dispatch layer does not route
/// `linear` yet (a TODO in `burn-dispatch`), so `Linear::forward` records a matmul and a
/// broadcast add as two operations; this extension (Burn's backend-extension API) routes it.
/// [`Mlp::forward`] uses it where [`crate::backend::is_host`] holds, `Linear::forward` elsewhere.
#[backend_extension(Flex: cfg(feature = "flex"), NdArray: cfg(feature = "ndarray"), Autodiff)]
pub trait HostLinear: Backend {
    /// `x · weight + bias` (`x` `[batch, in]`, `weight` `[in, out]`, `bias` `[out]`).
    fn pbrl_linear(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
    ) -> FloatTensor<Self> {
        <Self as ModuleOps<Self>>::linear(x, weight, Some(bias))
    }
}

#[cfg(feature = "flex")]
impl HostLinear for Flex {}
#[cfg(feature = "ndarray")]
impl HostLinear for NdArray {}
impl<B: Backend, C: CheckpointStrategy> HostLinear for Autodiff<B, C> {}
