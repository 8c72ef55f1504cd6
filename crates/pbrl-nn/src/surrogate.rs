//! Back-propagating gradients computed outside the graph.
//!
//! A loss written on the host (PPO's loss head) gives `∂L/∂y` for the networks' outputs `y`;
//! back-propagating it means differentiating the surrogate `Σ y · ∂L/∂y`. In tensor operations
//! that is a constant tensor, a product and a sum per output, each a node of the autodiff graph
//! with its own backward step; [`dot_constant`] is one node whose backward step hands the
//! constant back as the gradient.
// Upstream marks burn-ndarray deprecated; the design keeps it a selectable backend, and its
// custom-operation impls here name it.
#![cfg_attr(feature = "ndarray", allow(deprecated))]

use crate::values;
#[cfg(feature = "flex")]
use burn::backend::Flex;
#[cfg(feature = "ndarray")]
use burn::backend::NdArray;
use burn::backend::autodiff::Autodiff;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::tensor::FloatTensor;
use burn::backend::{Backend, Dispatch, TensorMetadata, backend_extension};
use burn::tensor::{Tensor, TensorData};

/// `Σ x · d` as a one-element tensor, differentiable in `x` (`∂/∂x = d`), for a constant `d` of
/// `x`'s size in row-major order. One operation on a CPU backend; a product and a sum on a GPU.
pub fn dot_constant<const D: usize>(x: Tensor<D>, d: Vec<f32>) -> Tensor<1> {
    assert_eq!(
        x.shape().num_elements(),
        d.len(),
        "dot_constant: {} values for a tensor of shape {:?}",
        d.len(),
        x.dims()
    );
    if crate::backend::is_host(&x.device()) {
        return Tensor::from_dispatch(<Dispatch as HostDot>::pbrl_dot_constant(
            x.into_dispatch(),
            d,
        ));
    }
    let c = Tensor::<D>::from_data(TensorData::new(d, x.shape()), &x.device());
    (x * c).sum()
}

/// [`dot_constant`] as a custom operation of Burn's backend-extension API (host backends).
#[backend_extension(Flex: cfg(feature = "flex"), NdArray: cfg(feature = "ndarray"), Autodiff)]
pub trait HostDot: Backend {
    /// `Σ x · d` (summed in float64), shape `[1]`.
    fn pbrl_dot_constant(x: FloatTensor<Self>, d: Vec<f32>) -> FloatTensor<Self> {
        let device = x.device();
        let data = values::<Self>(x);
        let xs = data.as_slice::<f32>().expect("a float32 tensor");
        let dot: f64 = xs
            .iter()
            .zip(&d)
            .map(|(&x, &d)| f64::from(x) * f64::from(d))
            .sum();
        Self::float_from_data(TensorData::new(vec![dot as f32], [1]), &device)
    }
}

#[cfg(feature = "flex")]
impl HostDot for Flex {}
#[cfg(feature = "ndarray")]
impl HostDot for NdArray {}

impl<B: Backend + HostDot, C: CheckpointStrategy> HostDot for Autodiff<B, C> {
    fn pbrl_dot_constant(x: FloatTensor<Self>, d: Vec<f32>) -> FloatTensor<Self> {
        #[derive(Debug)]
        struct DotBackward;

        impl<B: Backend> Backward<B, 1> for DotBackward {
            /// The constant and `x`'s shape.
            type State = (Vec<f32>, burn::tensor::Shape);

            fn backward(
                self,
                ops: Ops<Self::State, 1>,
                grads: &mut Gradients,
                _checkpointer: &mut Checkpointer,
            ) {
                let [parent] = ops.parents;
                let grad = grads.consume::<B>(&ops.node);
                let Some(node) = parent else { return };
                let device = grad.device();
                let s = values::<B>(grad)
                    .as_slice::<f32>()
                    .expect("a float32 tensor")[0];
                let (mut d, shape) = ops.state;
                // The seed of a backward pass is 1: the constant itself, unscaled.
                if s != 1.0 {
                    d.iter_mut().for_each(|d| *d *= s);
                }
                let g = B::float_from_data(TensorData::new(d, shape), &device);
                grads.register::<B>(node.id, g);
            }
        }

        match DotBackward
            .prepare::<C>([x.node()])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => {
                let shape = x.primitive().shape();
                let out = B::pbrl_dot_constant(x.into_primitive(), d.clone());
                prep.finish((d, shape), out)
            }
            OpsKind::UnTracked(prep) => prep.finish(B::pbrl_dot_constant(x.into_primitive(), d)),
        }
    }
}
