//! A parameter's values on the host, and the way back into a module: what the host training
//! pass ([`crate::host_mlp`]) and the host optimiser ([`crate::host_adam`]) share (below both,
//! so that neither imports the other).

use burn::module::{Param, ParamId};
use burn::tensor::{Tensor, TensorData};

/// A parameter held on the host, with its gradient: what
/// [`crate::host_adam::HostAdam::step_host`] updates.
#[derive(Debug)]
pub struct HostParam<'a> {
    /// The module's id of the parameter (the key of its moments).
    pub id: ParamId,
    pub value: &'a mut [f32],
    pub grad: &'a [f32],
}

/// `param` holding `values` (its shape, id and device kept; still requiring gradients where it
/// did): how host copies are written back into a module.
pub fn with_values<const D: usize>(param: Param<Tensor<D>>, values: &[f32]) -> Param<Tensor<D>> {
    let (id, tensor, mapper) = param.consume();
    let device = tensor.device();
    let shape = tensor.shape();
    assert_eq!(shape.num_elements(), values.len(), "with_values: size");
    let require_grad = tensor.is_require_grad();
    let mut t = Tensor::<D>::from_data(TensorData::new(values.to_vec(), shape), &device);
    if require_grad {
        t = t.require_grad();
    }
    Param::from_mapped_value(id, t, mapper)
}
