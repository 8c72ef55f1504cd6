//! A tanh MLP's training pass — forward with its activations kept, backward to the weight and
//! bias gradients — on plain host buffers: the learners' gradient steps on the flex backend.
//!
//! Written by hand because at the learners' sizes (64 to a few thousand rows, layers of 128
//! or 256) Burn's per-operation cost is larger than the arithmetic: a PPO gradient step through
//! the autodiff graph spent about half of its time outside the matrix products, on allocating
//! and copying every intermediate (flex's `FlexTensor::empty`), the graph's bookkeeping and the
//! element-wise passes (`cargo xtask bench floor`, docs/benchmarks.md). Here the buffers live
//! in a [`Tape`] reused from step to step, each layer is one `gemm` call, and the bias and tanh
//! passes are fused loops.
//!
//! It computes exactly what Burn's flex backend computes on the same network (so [`crate::nets`] uses it on
//! flex only; ndarray's matrix kernel sums otherwise): every product is
//! the `gemm` 0.19 call flex's `matmul` makes (same shapes, strides and arguments, flex being
//! built without rayon, so single-threaded), the bias is added after the product, the bias
//! gradient sums the rows in order, and the tanh and its gradient are [`crate::tanh`]'s. The
//! tests hold it bit for bit to the Burn pass it replaces.

use crate::Mlp;
use crate::host_param::with_values;
use crate::mlp::Activation;
use burn::module::ParamId;

/// One linear layer's parameters on the host: `y = x·W + b`, `W` `[d_in, d_out]` row-major.
#[derive(Debug, Clone)]
pub struct HostLayer {
    pub w: Vec<f32>,
    pub b: Vec<f32>,
    pub d_in: usize,
    pub d_out: usize,
    /// The `Param` ids of `w` and `b` in the module this copy came from (the optimiser's keys).
    pub w_id: ParamId,
    pub b_id: ParamId,
}

impl HostLayer {
    /// `y = x·W + b` on `rows` rows (then the tanh where `hidden`), in `y`'s buffer: x `[rows,
    /// d_in]` and W `[d_in, d_out]` contiguous, the product first and the bias after it, as
    /// Burn's `linear` computes it.
    fn forward(&self, x: &[f32], rows: usize, y: &mut Vec<f32>, hidden: bool) {
        // Not cleared: the product overwrites every value (gemm does not read `y`).
        y.resize(rows * self.d_out, 0.0);
        matmul(
            (rows, self.d_out, self.d_in),
            y,
            (x, self.d_in as isize, 1),
            (&self.w, self.d_out as isize, 1),
        );
        add_bias(y, &self.b);
        if hidden {
            crate::tanh::tanh_in_place(y);
        }
    }
}

/// A tanh MLP's parameters copied to the host ([`HostMlp::from_mlp`]), written back with
/// [`HostMlp::write_into`].
#[derive(Debug, Clone)]
pub struct HostMlp {
    pub layers: Vec<HostLayer>,
}

/// A training pass's buffers: each layer's input (the network's input, then every hidden
/// layer's tanh output), the output, and the gradients. Reused across steps, so that a step
/// allocates nothing once the sizes have been seen.
#[derive(Debug, Clone, Default)]
pub struct Tape {
    rows: usize,
    /// `inputs[i]`: layer `i`'s input, `rows × d_in` row-major.
    inputs: Vec<Vec<f32>>,
    /// The last layer's output.
    out: Vec<f32>,
    /// The gradient flowing down, and the next one (swapped layer by layer).
    g: Vec<f32>,
    g_next: Vec<f32>,
    /// `∂L/∂W`, `∂L/∂b` per layer, in the layout of [`HostLayer::w`], [`HostLayer::b`].
    pub dw: Vec<Vec<f32>>,
    pub db: Vec<Vec<f32>>,
}

impl HostMlp {
    /// The host copy of `mlp`, or `None` where this pass does not apply: a ReLU network, or a
    /// layer without a bias (those train through Burn).
    pub fn from_mlp(mlp: &Mlp) -> Option<Self> {
        if mlp.activation != Activation::Tanh {
            return None;
        }
        let layers = mlp
            .layers
            .iter()
            .map(|l| {
                let bias = l.bias.as_ref()?;
                let [d_in, d_out] = l.weight.val().dims();
                Some(HostLayer {
                    w: crate::floats(l.weight.val()),
                    b: crate::floats(bias.val()),
                    d_in,
                    d_out,
                    w_id: l.weight.id,
                    b_id: bias.id,
                })
            })
            .collect::<Option<Vec<_>>>()?;
        Some(HostMlp { layers })
    }

    /// `mlp` with this copy's values in its parameters (same ids, same devices, still
    /// requiring gradients where they did).
    pub fn write_into(&self, mut mlp: Mlp) -> Mlp {
        assert_eq!(
            mlp.layers.len(),
            self.layers.len(),
            "write_into: layer count"
        );
        for (layer, h) in mlp.layers.iter_mut().zip(&self.layers) {
            assert_eq!(layer.weight.id, h.w_id, "write_into: another network");
            layer.weight = with_values(layer.weight.clone(), &h.w);
            let bias = layer.bias.take().expect("a host copy's layers have biases");
            layer.bias = Some(with_values(bias, &h.b));
        }
        mlp
    }

    pub fn d_in(&self) -> usize {
        self.layers[0].d_in
    }

    pub fn d_out(&self) -> usize {
        self.layers.last().expect("an MLP has layers").d_out
    }

    /// The acting pass on the `x.len() / d_in` rows of `x`: each layer by
    /// [`crate::dense::dense`], fast on a few rows, bit for bit the plain loop, which is not
    /// the bits of [`HostMlp::forward`]'s `gemm` (its sums are blocked differently). Acting
    /// and evaluation use this one; training the other.
    pub fn infer(&self, x: &[f32]) -> Vec<f32> {
        let rows = x.len() / self.d_in();
        let mut x = x.to_vec();
        for (i, l) in self.layers.iter().enumerate() {
            let mut y = vec![0.0; rows * l.d_out];
            crate::dense::dense(&l.w, &l.b, l.d_in, &x, &mut y);
            if i + 1 < self.layers.len() {
                crate::tanh::tanh_in_place(&mut y);
            }
            x = y;
        }
        x
    }

    /// The forward pass on the `x.len() / d_in` rows of `x`, keeping what the backward pass
    /// needs in `tape`; returns the output (`rows × d_out`).
    pub fn forward<'t>(&self, x: &[f32], tape: &'t mut Tape) -> &'t [f32] {
        let d_in = self.d_in();
        assert_eq!(
            x.len() % d_in,
            0,
            "forward: {} inputs of width {d_in}",
            x.len()
        );
        let rows = x.len() / d_in;
        let n = self.layers.len();
        tape.rows = rows;
        tape.inputs.resize_with(n, Vec::new);
        fill(&mut tape.inputs[0], x);
        for (i, l) in self.layers.iter().enumerate() {
            let hidden = i + 1 < n;
            let mut y = if hidden {
                std::mem::take(&mut tape.inputs[i + 1])
            } else {
                std::mem::take(&mut tape.out)
            };
            l.forward(&tape.inputs[i], rows, &mut y, hidden);
            if hidden {
                tape.inputs[i + 1] = y;
            } else {
                tape.out = y;
            }
        }
        &tape.out
    }

    /// [`HostMlp::forward`]'s output (the same bits) without keeping anything: scoring many
    /// rows with the network.
    pub fn predict(&self, x: &[f32]) -> Vec<f32> {
        let rows = x.len() / self.d_in();
        let (mut x, mut y) = (x.to_vec(), Vec::new());
        for (i, l) in self.layers.iter().enumerate() {
            l.forward(&x, rows, &mut y, i + 1 < self.layers.len());
            std::mem::swap(&mut x, &mut y);
        }
        x
    }

    /// The backward pass of the last [`HostMlp::forward`] on `tape`, from `d_out` = ∂L/∂output
    /// (`rows × d_out`): leaves ∂L/∂W and ∂L/∂b of every layer in `tape.dw`, `tape.db`. The
    /// input's gradient is not computed (the networks' inputs are data).
    pub fn backward(&self, tape: &mut Tape, d_out: &[f32]) {
        let rows = tape.rows;
        let n = self.layers.len();
        assert_eq!(
            d_out.len(),
            rows * self.d_out(),
            "backward: ∂L/∂output size"
        );
        tape.dw.resize_with(n, Vec::new);
        tape.db.resize_with(n, Vec::new);
        fill(&mut tape.g, d_out);
        for i in (0..n).rev() {
            let l = &self.layers[i];
            let x = &tape.inputs[i];
            let g = &tape.g;
            // ∂L/∂W = xᵀ · g: xᵀ [d_in, rows] is x read with swapped strides (Burn's
            // `linear_weight_backward`: `swap_dims` then `matmul`).
            let dw = &mut tape.dw[i];
            dw.resize(l.d_in * l.d_out, 0.0);
            matmul(
                (l.d_in, l.d_out, rows),
                dw,
                (x, 1, l.d_in as isize),
                (g, l.d_out as isize, 1),
            );
            column_sums(g, l.d_out, &mut tape.db[i]);
            if i > 0 {
                // ∂L/∂x = g · Wᵀ (Burn's `linear_x_backward`), then through the tanh whose
                // output `x` is.
                let dx = &mut tape.g_next;
                dx.resize(rows * l.d_in, 0.0);
                matmul(
                    (rows, l.d_in, l.d_out),
                    dx,
                    (g, l.d_out as isize, 1),
                    (&l.w, 1, l.d_out as isize),
                );
                crate::tanh::tanh_backward_in_place(dx, x);
                std::mem::swap(&mut tape.g, &mut tape.g_next);
            }
        }
    }

    /// Every parameter with its gradient from `tape`, in the module's visiting order (each
    /// layer's weight, then its bias): what [`crate::host_adam::HostAdam::step_host`] takes.
    pub fn params_with_grads<'a>(
        &'a mut self,
        tape: &'a Tape,
    ) -> impl Iterator<Item = crate::host_param::HostParam<'a>> + 'a {
        self.layers
            .iter_mut()
            .zip(tape.dw.iter().zip(&tape.db))
            .flat_map(|(l, (dw, db))| {
                [
                    crate::host_param::HostParam {
                        id: l.w_id,
                        value: &mut l.w[..],
                        grad: &dw[..],
                    },
                    crate::host_param::HostParam {
                        id: l.b_id,
                        value: &mut l.b[..],
                        grad: &db[..],
                    },
                ]
            })
    }
}

fn fill(dst: &mut Vec<f32>, src: &[f32]) {
    dst.clear();
    dst.extend_from_slice(src);
}

/// `y[r] += b` for every row `r` (Burn adds the bias to the product as a broadcast add).
fn add_bias(y: &mut [f32], b: &[f32]) {
    pulp::Arch::new().dispatch(|| {
        for row in y.chunks_exact_mut(b.len()) {
            for (y, &b) in row.iter_mut().zip(b) {
                *y += b;
            }
        }
    })
}

/// `out[c] = Σ_r g[r][c]`, rows summed in order (flex's `sum_dim` over the first axis).
fn column_sums(g: &[f32], cols: usize, out: &mut Vec<f32>) {
    out.clear();
    out.resize(cols, 0.0);
    pulp::Arch::new().dispatch(|| {
        for row in g.chunks_exact(cols) {
            for (o, &x) in out.iter_mut().zip(row) {
                *o += x;
            }
        }
    })
}

/// `dst = lhs · rhs` for `(m, n, k)`: `dst` `[m, n]` contiguous row-major, each operand a slice
/// read with (row stride, column stride) in elements: the call flex's `matmul` makes for
/// operands with those strides (`alpha` 0 so `dst` is not read, `beta` 1, no conjugation,
/// single-threaded).
fn matmul(
    (m, n, k): (usize, usize, usize),
    dst: &mut [f32],
    (lhs, lhs_rs, lhs_cs): (&[f32], isize, isize),
    (rhs, rhs_rs, rhs_cs): (&[f32], isize, isize),
) {
    // Every element an operand's strides reach must be inside its slice: the last one is the
    // farthest (strides are positive), and that is what makes the raw-pointer call sound.
    let last = |rows: usize, cols: usize, rs: isize, cs: isize| {
        (rows as isize - 1) * rs + (cols as isize - 1) * cs
    };
    assert!(m > 0 && n > 0 && k > 0, "matmul: empty product {m}×{k}×{n}");
    assert!(lhs_rs > 0 && lhs_cs > 0 && rhs_rs > 0 && rhs_cs > 0);
    assert_eq!(dst.len(), m * n, "matmul: destination size");
    assert!(
        last(m, k, lhs_rs, lhs_cs) < lhs.len() as isize,
        "matmul: lhs too short"
    );
    assert!(
        last(k, n, rhs_rs, rhs_cs) < rhs.len() as isize,
        "matmul: rhs too short"
    );
    gemm_f32(m, n, k, dst, (lhs, lhs_rs, lhs_cs), (rhs, rhs_rs, rhs_cs));
}

#[allow(unsafe_code)]
fn gemm_f32(
    m: usize,
    n: usize,
    k: usize,
    dst: &mut [f32],
    (lhs, lhs_rs, lhs_cs): (&[f32], isize, isize),
    (rhs, rhs_rs, rhs_cs): (&[f32], isize, isize),
) {
    // SAFETY: `matmul` checked that every index the strides reach lies inside its slice and
    // that `dst` holds `m × n` values; `dst` is borrowed mutably, so it aliases neither operand.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            n as isize,
            false,
            lhs.as_ptr(),
            lhs_cs,
            lhs_rs,
            rhs.as_ptr(),
            rhs_cs,
            rhs_rs,
            0.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

#[cfg(all(test, feature = "flex"))]
mod tests {
    use super::*;
    use crate::MlpConfig;
    use crate::surrogate::dot_constant;
    use burn::optim::GradientsParams;
    use burn::tensor::{Device, Tensor, TensorData};
    use rand::SeedableRng;
    use rand::rngs::StdRng;

    fn uniform(n: usize, rng: &mut StdRng) -> Vec<f32> {
        use rand::RngExt;
        (0..n).map(|_| rng.random_range(-2.0f32..2.0)).collect()
    }

    /// The host pass against Burn's on the same network, inputs and output gradient: the
    /// output and every parameter gradient equal bit for bit.
    fn same_as_burn(sizes: Vec<usize>, rows: usize) {
        let device = Device::flex().autodiff();
        let mut rng = StdRng::seed_from_u64(7);
        let mlp = MlpConfig::new(sizes.clone()).init(&device, &mut rng);
        let x = uniform(rows * sizes[0], &mut rng);
        let d = uniform(rows * sizes[sizes.len() - 1], &mut rng);

        let y = mlp.forward(Tensor::<2>::from_data(
            TensorData::new(x.clone(), [rows, sizes[0]]),
            &device,
        ));
        let y_burn = crate::floats(y.clone());
        let grads = GradientsParams::from_grads(dot_constant(y, d.clone()).backward(), &mlp);

        let host = HostMlp::from_mlp(&mlp).expect("a tanh MLP with biases");
        let mut tape = Tape::default();
        // Twice, so that the second pass runs in the first one's buffers.
        assert_eq!(host.predict(&x), y_burn, "predict");
        for _ in 0..2 {
            assert_eq!(host.forward(&x, &mut tape), &y_burn[..], "output");
            host.backward(&mut tape, &d);
            for (i, l) in mlp.layers.iter().enumerate() {
                let dw = crate::floats(grads.get::<2>(l.weight.id).expect("a weight gradient"));
                let bias = l.bias.as_ref().expect("a bias");
                let db = crate::floats(grads.get::<1>(bias.id).expect("a bias gradient"));
                assert_eq!(tape.dw[i], dw, "layer {i} weight gradient");
                assert_eq!(tape.db[i], db, "layer {i} bias gradient");
            }
        }
    }

    #[test]
    fn bit_for_bit_burns_pass_at_ppo_sizes() {
        // CleanRL's actor and critic on a minibatch of 64 (HalfCheetah's widths).
        same_as_burn(vec![17, 128, 128, 6], 64);
        same_as_burn(vec![17, 128, 128, 1], 64);
        // CartPole's actor.
        same_as_burn(vec![4, 128, 128, 2], 64);
    }

    #[test]
    fn bit_for_bit_burns_pass_at_reward_model_sizes() {
        same_as_burn(vec![23, 256, 256, 256, 1], 300);
        // Odd sizes everywhere: gemm's edge tiles.
        same_as_burn(vec![3, 5, 1], 7);
        same_as_burn(vec![1, 33, 2], 1);
    }

    #[test]
    fn written_back_values_are_the_modules() {
        let device = Device::flex().autodiff();
        let mut rng = StdRng::seed_from_u64(3);
        let mlp = MlpConfig::new(vec![3, 8, 2]).init(&device, &mut rng);
        let mut host = HostMlp::from_mlp(&mlp).expect("tanh");
        host.layers[1].b[0] = 42.0;
        host.layers[0].w[5] = -1.5;
        let back = host.write_into(mlp.clone());
        let again = HostMlp::from_mlp(&back).expect("tanh");
        assert_eq!(again.layers[1].b, host.layers[1].b);
        assert_eq!(again.layers[0].w, host.layers[0].w);
        assert_eq!(again.layers[0].w_id, mlp.layers[0].weight.id);
        assert!(back.layers[0].weight.val().is_require_grad());
        let relu = MlpConfig::new(vec![3, 8, 2])
            .with_activation(Activation::Relu)
            .init(&device, &mut rng);
        assert!(HostMlp::from_mlp(&relu).is_none());
    }
}
