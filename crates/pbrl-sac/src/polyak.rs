//! Polyak averaging of target networks: `target ← τ·online + (1 − τ)·target`, parameter by
//! parameter in module order (CleanRL's `target_param.data.copy_(...)` loop).

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::tensor::Tensor;

struct Collect(Vec<Tensor<1>>);

impl ModuleVisitor for Collect {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let t = param.val().detach();
        let n = t.shape().num_elements();
        self.0.push(t.reshape([n]));
    }
}

struct Blend {
    online: std::vec::IntoIter<Tensor<1>>,
    tau: f64,
}

impl ModuleMapper for Blend {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let online = self
            .online
            .next()
            .expect("online and target networks have the same parameters");
        let tau = self.tau;
        param.map(|target| {
            let shape = target.shape();
            let o: Tensor<D> = online.reshape(shape);
            (o.mul_scalar(tau) + target.mul_scalar(1.0 - tau)).detach()
        })
    }
}

/// Returns `target` moved towards `online` by `tau` (1 copies `online`).
pub fn polyak<M: Module>(online: &M, target: M, tau: f64) -> M {
    let mut c = Collect(Vec::new());
    online.visit(&mut c);
    let mut blend = Blend {
        online: c.0.into_iter(),
        tau,
    };
    let out = target.map(&mut blend);
    assert!(
        blend.online.next().is_none(),
        "online and target networks have the same parameters"
    );
    out
}
