//! Gradient clipping by the global L2 norm over all parameters of a module, as torch's
//! `clip_grad_norm_` (CleanRL's `max_grad_norm`): every gradient is scaled by
//! `min(1, max_norm / (‖g‖ + 1e-6))` with ‖g‖ the norm of all gradients concatenated.
//!
//! Written here because Burn's `GradientClippingConfig::Norm` clips each tensor separately.

use burn::module::{Module, ModuleVisitor, Param, ParamId};
use burn::optim::GradientsParams;
use burn::tensor::Tensor;

/// Visits every float parameter: first summing the squares of its gradient, then scaling it.
struct GlobalNorm<'a> {
    grads: &'a mut GradientsParams,
    /// `None` while measuring; `Some(coef)` while scaling.
    scale: Option<f32>,
    sum_sq: f64,
}

impl ModuleVisitor for GlobalNorm<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let id: ParamId = param.id;
        match self.scale {
            None => {
                if let Some(g) = self.grads.get::<D>(id) {
                    let v = crate::floats(g);
                    self.sum_sq += v.iter().map(|&x| f64::from(x) * f64::from(x)).sum::<f64>();
                }
            }
            Some(coef) => {
                if let Some(g) = self.grads.remove::<D>(id) {
                    self.grads.register::<D>(id, g.mul_scalar(coef));
                }
            }
        }
    }
}

/// Clips `grads` (of `module`) in place to a global norm of at most `max_norm`; returns the
/// norm before clipping.
pub fn clip_grad_norm<M: Module>(module: &M, grads: &mut GradientsParams, max_norm: f64) -> f64 {
    let mut v = GlobalNorm {
        grads,
        scale: None,
        sum_sq: 0.0,
    };
    module.visit(&mut v);
    let norm = v.sum_sq.sqrt();
    let coef = max_norm / (norm + 1e-6);
    if coef < 1.0 {
        v.scale = Some(coef as f32);
        module.visit(&mut v);
    }
    norm
}
