//! A vectorised tanh with its gradient, used by every network of the project.
//!
//! Written by hand because Burn's CPU backends evaluate `tanh` element by element through libm
//! (≈ 15 ns each) and evaluate it again in the backward pass, which is about half of a PPO
//! gradient step (the "stock tanh" column of `cargo xtask bench ppo`, docs/benchmarks.md).
//! Here the value is a rational approximation (Eigen's `ptanh_float`, odd degree-13 numerator
//! over even degree-6 denominator, accurate to a few float32 ulp) evaluated on the host in a
//! loop the compiler vectorises, and the gradient comes from the saved output, without
//! recomputation: `dy/dx = 1 − t²`.
//!
//! On the host backends (flex, ndarray) the tanh is one custom operation of Burn's
//! backend-extension API ([`HostTanh`]): one node on the autodiff graph, which keeps its output
//! `t` for the backward pass, and computes in its input's buffer (and its backward pass in the
//! incoming gradient's) when nothing else holds it.
//! On a GPU backend tensors do not live in host memory and Burn's own tanh is used.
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
use burn::tensor::Tensor;
use std::sync::atomic::{AtomicBool, Ordering};

static STOCK: AtomicBool = AtomicBool::new(false);

/// Makes [`tanh`] use Burn's own `tanh` (`true`) or the vectorised one (`false`, the default):
/// for benchmarks that compare the two on the same networks.
pub fn use_stock_tanh(stock: bool) {
    STOCK.store(stock, Ordering::Relaxed);
}

const CLAMP: f32 = 7.905_311;
#[allow(clippy::excessive_precision)] // Eigen's coefficients as published
const ALPHA: [f32; 7] = [
    4.893_524_6e-3,
    6.372_619_3e-4,
    1.485_722_4e-5,
    5.122_297e-8,
    -8.604_671_5e-11,
    2.000_187_9e-13,
    -2.760_768_5e-16,
];
const BETA: [f32; 4] = [4.893_525e-3, 2.268_434_6e-3, 1.185_347_1e-4, 1.198_258_4e-6];

/// tanh of one float32 by the rational approximation (|error| < 1e-6 everywhere).
#[inline(always)]
pub fn tanh_f32(x: f32) -> f32 {
    let x = x.clamp(-CLAMP, CLAMP);
    let x2 = x * x;
    // Horner's rule with separate multiply and add: `mul_add` is a libm call on x86-64
    // without the FMA target feature, and would keep the loop from vectorising.
    let p = x2 * ALPHA[6] + ALPHA[5];
    let p = x2 * p + ALPHA[4];
    let p = x2 * p + ALPHA[3];
    let p = x2 * p + ALPHA[2];
    let p = x2 * p + ALPHA[1];
    let p = x2 * p + ALPHA[0];
    let q = x2 * BETA[3] + BETA[2];
    let q = x2 * q + BETA[1];
    let q = x2 * q + BETA[0];
    if x.abs() < 4e-4 {
        x
    } else {
        (x * p / q).clamp(-1.0, 1.0)
    }
}

/// `x ← tanh(x)` element-wise, in a loop the compiler vectorises.
#[inline(never)]
pub fn tanh_in_place(xs: &mut [f32]) {
    // Compiled for AVX2 where the CPU has it: the same operations in wider registers give the
    // same bits (Rust never fuses a multiply and an add on its own).
    pulp::Arch::new().dispatch(|| {
        for x in xs.iter_mut() {
            *x = tanh_f32(*x);
        }
    })
}

/// Element-wise tanh with its gradient (see the module documentation).
pub fn tanh<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    if STOCK.load(Ordering::Relaxed) || !crate::backend::is_host(&x.device()) {
        return x.tanh();
    }
    Tensor::from_dispatch(<Dispatch as HostTanh>::pbrl_tanh(x.into_dispatch()))
}

/// The tanh as one custom operation of Burn's backend-extension API (one node on the autodiff
/// graph, its output saved for the backward pass), on the host backends only; [`tanh`] calls it
/// where [`crate::backend::is_host`] holds and Burn's own tanh elsewhere.
#[backend_extension(Flex: cfg(feature = "flex"), NdArray: cfg(feature = "ndarray"), Autodiff)]
pub trait HostTanh: Backend {
    /// `tanh(x)` by [`tanh_f32`], computed in `x`'s buffer when nothing else holds it.
    fn pbrl_tanh(x: FloatTensor<Self>) -> FloatTensor<Self> {
        map_in_place::<Self>(x, tanh_in_place)
    }

    /// `grad · (1 − t²)`, the backward pass of [`HostTanh::pbrl_tanh`] from its output `t`,
    /// computed in `grad`'s buffer when nothing else holds it.
    fn pbrl_tanh_backward(grad: FloatTensor<Self>, t: FloatTensor<Self>) -> FloatTensor<Self> {
        let t = values::<Self>(t);
        let t = t.as_slice::<f32>().expect("a float32 tensor");
        map_in_place::<Self>(grad, |g| tanh_backward_in_place(g, t))
    }
}

#[cfg(feature = "flex")]
impl HostTanh for Flex {}
#[cfg(feature = "ndarray")]
impl HostTanh for NdArray {}

impl<B: Backend + HostTanh, C: CheckpointStrategy> HostTanh for Autodiff<B, C> {
    fn pbrl_tanh(x: FloatTensor<Self>) -> FloatTensor<Self> {
        #[derive(Debug)]
        struct TanhBackward;

        impl<B: Backend + HostTanh> Backward<B, 1> for TanhBackward {
            /// The forward output `t`.
            type State = FloatTensor<B>;

            fn backward(
                self,
                ops: Ops<Self::State, 1>,
                grads: &mut Gradients,
                _checkpointer: &mut Checkpointer,
            ) {
                let [parent] = ops.parents;
                let grad = grads.consume::<B>(&ops.node);
                if let Some(node) = parent {
                    grads.register::<B>(node.id, B::pbrl_tanh_backward(grad, ops.state));
                }
            }
        }

        match TanhBackward
            .prepare::<C>([x.node()])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => {
                let t = B::pbrl_tanh(x.into_primitive());
                prep.finish(t.clone(), t)
            }
            OpsKind::UnTracked(prep) => prep.finish(B::pbrl_tanh(x.into_primitive())),
        }
    }
}

/// `f` applied to the tensor's values in place, as a tensor on the same device.
fn map_in_place<B: Backend>(t: FloatTensor<B>, f: impl FnOnce(&mut [f32])) -> FloatTensor<B> {
    let device = t.device();
    let mut data = values::<B>(t);
    f(data.as_mut_slice::<f32>().expect("a float32 tensor"));
    B::float_from_data(data, &device)
}

/// `g ← g · (1 − t²)` element-wise (AVX2 where the CPU has it, as [`tanh_in_place`]).
pub(crate) fn tanh_backward_in_place(g: &mut [f32], t: &[f32]) {
    assert_eq!(
        g.len(),
        t.len(),
        "tanh backward: gradient and output differ in size"
    );
    pulp::Arch::new().dispatch(|| {
        for (g, &t) in g.iter_mut().zip(t) {
            *g *= 1.0 - t * t;
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accurate_to_one_millionth_everywhere() {
        let mut worst = 0f64;
        let mut x = -12.0f64;
        while x <= 12.0 {
            let e = (f64::from(tanh_f32(x as f32)) - (x as f32 as f64).tanh()).abs();
            worst = worst.max(e);
            x += 1.0 / 4096.0;
        }
        assert!(worst < 1e-6, "max |error| {worst}");
        assert_eq!(tanh_f32(0.0), 0.0);
        assert_eq!(tanh_f32(1e-5), 1e-5);
        assert!(tanh_f32(f32::MAX) <= 1.0 && tanh_f32(-f32::MAX) >= -1.0);
    }

    #[test]
    fn odd_bounded_and_monotone_to_within_its_error() {
        let mut prev = -1.0f32;
        for i in -4000..=4000 {
            let x = i as f32 / 400.0;
            let y = tanh_f32(x);
            assert_eq!(tanh_f32(-x), -y);
            assert!((-1.0..=1.0).contains(&y));
            assert!(y >= prev - 1e-6, "decreases at {x}: {prev} -> {y}");
            prev = y;
        }
    }
}
