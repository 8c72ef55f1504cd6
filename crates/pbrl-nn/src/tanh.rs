//! A vectorised tanh with its gradient, used by every network of the project.
//!
//! Written by hand because Burn's CPU backends evaluate `tanh` element by element through libm
//! (≈ 15 ns each) and evaluate it again in the backward pass, which is about half of a PPO
//! gradient step (`../shared/docs/stack-notes.md`). Here the value is a rational approximation
//! (Eigen's `ptanh_float`, odd degree-13 numerator over even degree-6 denominator, accurate to a
//! few float32 ulp) evaluated on the host in a loop the compiler vectorises, and the gradient
//! `1 − tanh²` is attached without recomputation:
//!
//! `y = x · g + c`, with `t = tanh(x)`, `g = 1 − t²` and `c = t − x · g` constants.
//!
//! Forward, `y = t` to within one float32 rounding; backward, `dy/dx = g`.
//! On a GPU backend tensors do not live in host memory and Burn's own tanh is used.

use burn::tensor::{Tensor, TensorData};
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

/// `g = 1 − tanh²(x)` and `c = tanh(x) − x·g` of every element (see the module documentation);
/// `c` is written over `xs`.
pub fn tanh_slope_offset(xs: &mut [f32]) -> Vec<f32> {
    let mut g = vec![0f32; xs.len()];
    // One loop over slices, inlined into the AVX2 code as in `tanh_in_place` (an iterator's
    // `collect` would be a call compiled for the baseline CPU).
    pulp::Arch::new().dispatch(|| {
        for (x, g) in xs.iter_mut().zip(g.iter_mut()) {
            let t = tanh_f32(*x);
            *g = 1.0 - t * t;
            *x = t - *x * *g;
        }
    });
    g
}

/// Element-wise tanh with its gradient (see the module documentation).
pub fn tanh<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    if STOCK.load(Ordering::Relaxed) || !crate::backend::is_host(&x.device()) {
        return x.tanh();
    }
    let device = x.device();
    let shape = x.shape();
    let mut values = crate::floats(x.clone());
    if !x.is_tracked() {
        tanh_in_place(&mut values);
        return Tensor::<D>::from_data(TensorData::new(values, shape), &device);
    }
    // y = x·g + (t − x·g): forward, the same x·g rounded the same way on both sides, so y is t
    // to within one rounding (exactly t where x·g and t are within a factor 2 of each other);
    // backward, dy/dx = g. Two tracked operations, where `t + (x − detach(x))·g` takes three.
    let g = tanh_slope_offset(&mut values);
    let g = Tensor::<D>::from_data(TensorData::new(g, shape.clone()), &device);
    let c = Tensor::<D>::from_data(TensorData::new(values, shape), &device);
    x * g + c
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
