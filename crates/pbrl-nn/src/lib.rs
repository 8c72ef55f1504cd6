//! The Burn pieces every pbrl learner shares, each in one place:
//!
//! - [`backend`]: which Burn backend runs the networks (chosen by cargo feature and name, here
//!   and nowhere else), and what a run records about it.
//! - [`mlp`]: an MLP built from a serialisable [`mlp::MlpConfig`], tanh or ReLU, with
//!   orthogonal initialisation ([`init`]).
//! - [`tanh`]: a vectorised tanh with its gradient (Burn's CPU backends evaluate tanh through libm
//!   one element at a time and recompute it in the backward pass).
//! - [`clip`]: gradient clipping by the global norm over all parameters (torch's
//!   `clip_grad_norm_`; Burn's own clipping is per tensor).
//! - [`dense`]: `b + x·W` for a few rows on host slices (the agents' host copies), blocked in
//!   registers, bit for bit the plain loop.
//! - [`nets`]: **the seam** between a learner and its backend: the networks a learner trains,
//!   built once for a device, asked for forward, backward, an optimiser step and inference
//!   (the host and graph implementations side by side, nowhere else).
//! - [`host_mlp`]: a tanh MLP's forward and backward pass on host buffers, bit for bit Burn's
//!   on flex (the host implementation's passes).
//! - [`host_adam`]: clipping and Adam in one host-side pass over the parameters (CPU backends);
//!   [`host_param`]: a parameter's host values, what the two share.
//! - [`optim`]: Adam with ε = 1e-5 and linear learning-rate annealing (CleanRL's).
//! - [`surrogate`]: back-propagating a gradient computed on the host (`Σ y · ∂L/∂y` as one
//!   operation).
//! - [`bench_args`]: the benchmarks' flag parser.

pub mod backend;
pub mod bench_args;
pub mod clip;
pub mod dense;
pub mod host_adam;
pub mod host_mlp;
pub mod host_param;
pub mod init;
pub mod mlp;
pub mod nets;
pub mod optim;
pub mod surrogate;
pub mod tanh;

pub use backend::{BackendInfo, select_device};

/// A float tensor's values on the host, as `f32` (row-major): the one conversion every crate
/// uses to read results, statistics and weights out of Burn.
pub fn floats<const D: usize>(t: burn::tensor::Tensor<D>) -> Vec<f32> {
    t.into_data()
        .convert::<f32>()
        .try_into_vec::<f32>()
        .expect("a float tensor converts to f32")
}
/// A host backend tensor's data as float32, without a copy when the tensor is its buffer's only
/// holder: how the custom operations ([`tanh::HostTanh`], [`surrogate::HostDot`]) read their inputs,
/// as [`floats`] reads a `Tensor`.
pub(crate) fn values<B: burn::backend::Backend>(
    t: burn::backend::tensor::FloatTensor<B>,
) -> burn::tensor::TensorData {
    burn::tensor::read_sync(B::float_into_data(t))
        .expect("a host tensor reads back")
        .convert::<f32>()
}
pub use clip::clip_grad_norm;
pub use mlp::{Activation, Mlp, MlpConfig};
