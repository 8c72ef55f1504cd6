//! A multi-layer perceptron built from a serialisable config, the way Burn's examples build
//! every model (`config.init(device)`), with CleanRL's orthogonal initialisation.

use crate::init;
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
        for (i, layer) in self.layers.iter().enumerate() {
            x = layer.forward(x);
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
