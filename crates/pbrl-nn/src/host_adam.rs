//! Global-norm clipping and Adam in one pass over the parameters, computed on the host.
//!
//! The same arithmetic as [`crate::clip_grad_norm`] followed by Burn's `Adam` (torch's
//! `clip_grad_norm_` + `optim.Adam`), for CPU backends. Written by hand because Burn's optimiser
//! issues about ten tensor operations per parameter tensor and step, each with its own dispatch
//! overhead, and the clipping two more passes: at PPO's sizes (12 small tensors) that was ≈ 310
//! µs of a ≈ 1280 µs gradient step, for ≈ 40k multiply-adds of work. Here each tensor is read
//! once, updated in a loop the compiler vectorises, and written back once.
//!
//! Only for host backends: on a GPU the parameters would cross the bus every step; [`Optimizer`]
//! falls back to Burn's Adam there.

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param, ParamId};
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::tensor::Tensor;
use std::collections::HashMap;

pub use crate::host_param::HostParam;

/// Adam's moments of one parameter tensor.
#[derive(Debug, Clone)]
struct Moments {
    m: Vec<f32>,
    v: Vec<f32>,
}

/// Adam (β = 0.9, 0.999, no weight decay) with ε and global-norm clipping, on the host.
#[derive(Debug, Clone)]
pub struct HostAdam {
    epsilon: f32,
    beta1: f32,
    beta2: f32,
    time: i32,
    moments: HashMap<ParamId, Moments>,
}

struct Gather {
    /// Emptied as the gradients are read, so that each is moved out rather than copied.
    grads: GradientsParams,
    host: HashMap<ParamId, Vec<f32>>,
    sum_sq: f64,
}

impl ModuleVisitor for Gather {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Some(g) = self.grads.remove::<D>(param.id) {
            let v = crate::floats(g);
            self.sum_sq += sum_of_squares(&v);
            self.host.insert(param.id, v);
        }
    }
}

struct Update<'a> {
    adam: &'a mut HostAdam,
    grads: HashMap<ParamId, Vec<f32>>,
    coef: f32,
    lr: f32,
}

/// `Σ x²` in sixteen float32 lanes summed in float64 at the end (a plain float64 sum is one
/// long dependency chain: ≈ 50 µs of a PPO step's ≈ 40k gradients).
fn sum_of_squares(xs: &[f32]) -> f64 {
    let chunks = xs.chunks_exact(16);
    let tail = chunks.remainder();
    // The accumulators are the closure's own (returned, not captured), so they stay in
    // registers.
    let acc = pulp::Arch::new().dispatch(|| {
        let mut acc = [0f32; 16];
        for c in chunks {
            for (a, &x) in acc.iter_mut().zip(c) {
                *a += x * x;
            }
        }
        acc
    });
    acc.iter().map(|&a| f64::from(a)).sum::<f64>()
        + tail
            .iter()
            .map(|&x| f64::from(x) * f64::from(x))
            .sum::<f64>()
}

/// One parameter's Adam update, in place (Burn's formulation: the bias corrections folded into
/// one factor and into ε). Compiled for AVX2 where the CPU has it: the same operations in wider
/// registers, so the same bits (Rust never fuses a multiply and an add on its own).
fn adam_update(p: &mut [f32], g: &[f32], mo: &mut Moments, k: [f32; 6]) {
    let [coef, b1, b2, combined, eps, lr] = k;
    pulp::Arch::new().dispatch(|| {
        for (((p, &g), m), v) in p.iter_mut().zip(g).zip(&mut mo.m).zip(&mut mo.v) {
            let g = g * coef;
            *m = *m * b1 + g * (1.0 - b1);
            *v = *v * b2 + g * g * (1.0 - b2);
            *p -= (*m * combined / (v.sqrt() + eps)) * lr;
        }
    })
}

impl ModuleMapper for Update<'_> {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let Some(g) = self.grads.remove(&param.id) else {
            return param;
        };
        let mut p = crate::floats(param.val());
        self.adam
            .update_one(param.id, &mut p, &g, self.coef, self.lr);
        crate::host_param::with_values(param, &p)
    }
}

impl HostAdam {
    pub fn new(epsilon: f32) -> Self {
        HostAdam {
            epsilon,
            beta1: 0.9,
            beta2: 0.999,
            time: 0,
            moments: HashMap::new(),
        }
    }

    /// Clips `grads` to a global norm of `max_norm` (none when `None`) and takes one Adam step
    /// with learning rate `lr`; returns the module and the norm before clipping.
    pub fn step<M: Module>(
        &mut self,
        lr: f64,
        module: M,
        grads: GradientsParams,
        max_norm: Option<f64>,
    ) -> (M, f64) {
        let mut gather = Gather {
            grads,
            host: HashMap::new(),
            sum_sq: 0.0,
        };
        module.visit(&mut gather);
        let norm = gather.sum_sq.sqrt();
        let coef = clip_coef(norm, max_norm);
        self.time += 1;
        let mut update = Update {
            grads: gather.host,
            adam: self,
            coef,
            lr: lr as f32,
        };
        (module.map(&mut update), norm)
    }

    /// [`HostAdam::step`] on parameters held on the host (a learner's host training pass),
    /// given in the module's visiting order: the same norm, clipping and update, so the same
    /// bits as [`HostAdam::step`] on the module they came from. Returns the norm before
    /// clipping.
    pub fn step_host<'a>(
        &mut self,
        lr: f64,
        params: impl IntoIterator<Item = HostParam<'a>>,
        max_norm: Option<f64>,
    ) -> f64 {
        let mut params: Vec<HostParam<'a>> = params.into_iter().collect();
        let norm = params
            .iter()
            .map(|p| sum_of_squares(p.grad))
            .fold(0.0, |acc, s| acc + s)
            .sqrt();
        let coef = clip_coef(norm, max_norm);
        self.time += 1;
        for p in &mut params {
            assert_eq!(p.value.len(), p.grad.len(), "step_host: gradient size");
            self.update_one(p.id, p.value, p.grad, coef, lr as f32);
        }
        norm
    }

    /// One parameter's Adam update at the current time step.
    fn update_one(&mut self, id: ParamId, p: &mut [f32], g: &[f32], coef: f32, lr: f32) {
        let mo = self.moments.entry(id).or_insert_with(|| Moments {
            m: vec![0.0; p.len()],
            v: vec![0.0; p.len()],
        });
        let bc2_sqrt = (1.0 - self.beta2.powi(self.time)).sqrt();
        let combined = bc2_sqrt / (1.0 - self.beta1.powi(self.time));
        adam_update(
            p,
            g,
            mo,
            [
                coef,
                self.beta1,
                self.beta2,
                combined,
                self.epsilon * bc2_sqrt,
                lr,
            ],
        );
    }
}

/// torch's `clip_grad_norm_` factor: `max / (norm + 1e-6)` where that is below 1.
fn clip_coef(norm: f64, max_norm: Option<f64>) -> f32 {
    match max_norm {
        Some(max) if max / (norm + 1e-6) < 1.0 => (max / (norm + 1e-6)) as f32,
        _ => 1.0,
    }
}

/// Clipping and Adam for a learner: [`HostAdam`] on a CPU backend, Burn's Adam after
/// [`crate::clip_grad_norm`] on a GPU one.
pub enum Optimizer {
    Host(HostAdam),
    Burn(ModuleOptimizer),
}

impl std::fmt::Debug for Optimizer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Optimizer::Host(_) => "Optimizer::Host",
            Optimizer::Burn(_) => "Optimizer::Burn",
        })
    }
}

impl Optimizer {
    /// Adam with `epsilon` for a module on `device`.
    pub fn adam(epsilon: f32, device: &burn::tensor::Device) -> Self {
        if crate::backend::is_host(device) {
            Optimizer::Host(HostAdam::new(epsilon))
        } else {
            Optimizer::Burn(crate::optim::adam(epsilon).init())
        }
    }

    /// See [`HostAdam::step`].
    pub fn step<M: Module>(
        &mut self,
        lr: f64,
        module: M,
        mut grads: GradientsParams,
        max_norm: Option<f64>,
    ) -> (M, f64) {
        match self {
            Optimizer::Host(a) => a.step(lr, module, grads, max_norm),
            Optimizer::Burn(o) => {
                let norm = match max_norm {
                    Some(max) => crate::clip_grad_norm(&module, &mut grads, max),
                    None => f64::NAN,
                };
                (o.step(lr, module, grads), norm)
            }
        }
    }
}
