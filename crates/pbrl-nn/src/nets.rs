//! The one seam between a learner and the backend its networks train on.
//!
//! A learner builds its networks once for a device and then asks them for a training pass and
//! for inference; it never asks which backend it is on:
//!
//! - [`MlpNets`] (PPO's actor, critic and log-std; the reward model): tanh MLPs and free
//!   parameter vectors whose loss the learner computes itself from their outputs (a "head"):
//!   [`MlpNets::forward`] gives the outputs, the learner hands back ∂L/∂outputs to
//!   [`MlpNets::backward`], and [`MlpNets::step`] clips and takes Adam's step. Inference:
//!   [`MlpNets::predict`] (the training pass's bits), [`MlpNets::score`] (the same into a reused
//!   buffer), [`MlpNets::host_copy`] (a plain copy for acting).
//! - [`GraphModule`] (SAC's actor and critics): a module whose loss is a tensor expression
//!   through several networks (the actor's loss runs through the critics), trained on Burn's
//!   graph, with an inference copy where small batches are cheap.
//!
//! Behind [`MlpNets`] sit the two implementations that must exist, side by side here and
//! nowhere else:
//!
//! - **host** (the flex backend): the networks' values copied to host vectors once, their
//!   passes by [`crate::host_mlp`] (hand-differentiated, each product the `gemm` call flex
//!   makes), clipping and Adam by [`HostAdam::step_host`]. Written by hand because at the
//!   learners' sizes Burn's per-operation cost is larger than the arithmetic
//!   (docs/benchmarks.md).
//! - **graph** (every other backend): Burn's autodiff; the head's gradient is back-propagated
//!   as the surrogate `Σ outputs · ∂L/∂outputs` ([`crate::surrogate::dot_constant`]), clipping
//!   and Adam by [`Optimizer`].
//!
//! On flex the two compute the same bits; the test `host_and_graph_are_bit_identical` below
//! holds them to each other through several steps at the learners' sizes.

use crate::backend::{Kernels, kernels, small_batch_device};
use crate::host_adam::{HostAdam, Optimizer};
use crate::host_mlp::{HostMlp, Tape};
use crate::host_param::{HostParam, with_values};
use crate::surrogate::dot_constant;
use crate::{Mlp, floats};
use burn::module::{Module, Param, ParamId};
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor, TensorData};

/// The networks one learner trains together, as Burn modules: MLPs, then free parameter
/// vectors (PPO's `actor_logstd`), visited in that order (the order of the global gradient
/// norm's sum).
#[derive(Module, Debug)]
pub struct NetSet {
    pub mlps: Vec<Mlp>,
    pub extras: Vec<Param<Tensor<1>>>,
}

/// [`MlpNets::predict`] on at most this many rows runs on a CPU copy on a GPU backend, where a
/// batch-1 pass costs a kernel launch and a device-to-host copy per layer.
pub const SMALL_BATCH_ROWS: usize = 64;

/// The outputs of a training forward pass, and the free parameters' values.
#[derive(Debug)]
pub struct Pass<'a> {
    /// One per network, `rows × d_out` row-major.
    pub outputs: Vec<&'a [f32]>,
    pub extras: Vec<&'a [f32]>,
}

/// A learner's MLPs and free parameters with their optimiser, built once for a device.
#[derive(Debug)]
pub struct MlpNets {
    imp: Imp,
}

#[derive(Debug)]
enum Imp {
    Host(Box<HostNets>),
    Graph(Box<GraphNets>),
}

/// The host implementation: the values on host vectors, the modules kept for their ids.
#[derive(Debug)]
struct HostNets {
    mlps: Vec<HostMlp>,
    /// One training tape per network, and one for scoring (no backward pass).
    tapes: Vec<Tape>,
    score_tape: Tape,
    extras: Vec<(ParamId, Vec<f32>)>,
    d_extras: Vec<Vec<f32>>,
    adam: HostAdam,
    /// The modules the copies came from (ids, shapes, device); their values are stale until
    /// [`MlpNets::modules`] writes the copies back.
    modules: NetSet,
}

/// The graph implementation: the modules on the autodiff device.
struct GraphNets {
    /// `None` only while a step moves it through the optimiser.
    set: Option<NetSet>,
    optim: Optimizer,
    /// The tracked outputs of the last forward pass, and their values on the host.
    tracked: Vec<Option<Tensor<2>>>,
    outputs: Vec<Vec<f32>>,
    extras: Vec<Vec<f32>>,
    grads: Option<GradientsParams>,
    /// Where small-batch inference runs (`None`: on the plain device), and the copy there,
    /// made when first needed after each step.
    small: Option<Device>,
    small_copy: std::sync::OnceLock<NetSet>,
    scored: Vec<f32>,
}

impl std::fmt::Debug for GraphNets {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GraphNets").finish_non_exhaustive()
    }
}

impl MlpNets {
    /// `set` (built on `device`'s autodiff device) with Adam at `adam_epsilon`: the host
    /// implementation on flex where every MLP is a tanh MLP with biases, else Burn's graph.
    pub fn new(set: NetSet, adam_epsilon: f32, device: &Device) -> Self {
        if kernels(device) != Kernels::Flex {
            return Self::on_graph(set, adam_epsilon, device);
        }
        match HostNets::of(set, adam_epsilon) {
            Ok(host) => MlpNets {
                imp: Imp::Host(Box::new(host)),
            },
            Err(set) => Self::on_graph(set, adam_epsilon, device),
        }
    }

    /// Burn's graph implementation whatever the backend: the reference the host
    /// implementation is held to.
    pub fn on_graph(set: NetSet, adam_epsilon: f32, device: &Device) -> Self {
        let n = set.mlps.len();
        MlpNets {
            imp: Imp::Graph(Box::new(GraphNets {
                set: Some(set),
                optim: Optimizer::adam(adam_epsilon, device),
                tracked: (0..n).map(|_| None).collect(),
                outputs: vec![Vec::new(); n],
                extras: Vec::new(),
                grads: None,
                small: small_batch_device(device),
                small_copy: std::sync::OnceLock::new(),
                scored: Vec::new(),
            })),
        }
    }

    /// Which implementation runs: `"host"` or `"graph"` (for benchmarks' tables).
    pub fn implementation(&self) -> &'static str {
        match self.imp {
            Imp::Host(_) => "host",
            Imp::Graph(_) => "graph",
        }
    }

    /// The training forward pass: network `i` on the rows of `inputs[i]` (row-major), keeping
    /// what [`MlpNets::backward`] needs.
    pub fn forward(&mut self, inputs: &[&[f32]]) -> Pass<'_> {
        match &mut self.imp {
            Imp::Host(h) => {
                assert_eq!(inputs.len(), h.mlps.len(), "forward: one input per network");
                let outputs = h
                    .mlps
                    .iter()
                    .zip(h.tapes.iter_mut())
                    .zip(inputs)
                    .map(|((m, t), x)| m.forward(x, t))
                    .collect();
                let extras = h.extras.iter().map(|(_, v)| &v[..]).collect();
                Pass { outputs, extras }
            }
            Imp::Graph(g) => {
                let set = g.set.as_ref().expect("the networks");
                assert_eq!(
                    inputs.len(),
                    set.mlps.len(),
                    "forward: one input per network"
                );
                for (i, (mlp, x)) in set.mlps.iter().zip(inputs).enumerate() {
                    let y = mlp.forward(rows_of(mlp, x, &mlp.layers[0].weight.val().device()));
                    g.outputs[i] = floats(y.clone());
                    g.tracked[i] = Some(y);
                }
                g.extras = set.extras.iter().map(|p| floats(p.val())).collect();
                Pass {
                    outputs: g.outputs.iter().map(|v| &v[..]).collect(),
                    extras: g.extras.iter().map(|v| &v[..]).collect(),
                }
            }
        }
    }

    /// The backward pass of the last [`MlpNets::forward`] from ∂L/∂outputs (one per network,
    /// the outputs' layout) and ∂L/∂extras: every parameter's gradient, for [`MlpNets::step`].
    pub fn backward(&mut self, d_outputs: &[&[f32]], d_extras: &[&[f32]]) {
        match &mut self.imp {
            Imp::Host(h) => {
                assert_eq!(
                    d_outputs.len(),
                    h.mlps.len(),
                    "backward: one gradient per network"
                );
                assert_eq!(
                    d_extras.len(),
                    h.extras.len(),
                    "backward: extras' gradients"
                );
                for ((m, t), d) in h.mlps.iter().zip(h.tapes.iter_mut()).zip(d_outputs) {
                    m.backward(t, d);
                }
                h.d_extras = d_extras.iter().map(|d| d.to_vec()).collect();
            }
            Imp::Graph(g) => {
                let set = g.set.as_ref().expect("the networks");
                let mut surrogate: Option<Tensor<1>> = None;
                let mut add = |t: Tensor<1>| {
                    surrogate = Some(match surrogate.take() {
                        Some(s) => s + t,
                        None => t,
                    });
                };
                for (y, d) in g.tracked.iter_mut().zip(d_outputs) {
                    let y = y.take().expect("backward after forward");
                    add(dot_constant(y, d.to_vec()));
                }
                for (p, d) in set.extras.iter().zip(d_extras) {
                    add(dot_constant(p.val(), d.to_vec()));
                }
                let surrogate = surrogate.expect("at least one network");
                g.grads = Some(GradientsParams::from_grads(surrogate.backward(), set));
            }
        }
    }

    /// Clipping to the global norm `max_norm` (none: `None`) and one Adam step at `lr` on the
    /// gradients of the last [`MlpNets::backward`]; returns the norm before clipping (NaN on
    /// the graph without clipping).
    pub fn step(&mut self, lr: f64, max_norm: Option<f64>) -> f64 {
        match &mut self.imp {
            Imp::Host(h) => {
                let HostNets {
                    mlps,
                    tapes,
                    extras,
                    d_extras,
                    adam,
                    ..
                } = &mut **h;
                let nets = mlps
                    .iter_mut()
                    .zip(tapes.iter())
                    .flat_map(|(m, t)| m.params_with_grads(t));
                let free = extras
                    .iter_mut()
                    .zip(d_extras.iter())
                    .map(|((id, v), d)| HostParam {
                        id: *id,
                        value: &mut v[..],
                        grad: &d[..],
                    });
                adam.step_host(lr, nets.chain(free), max_norm)
            }
            Imp::Graph(g) => {
                let grads = g.grads.take().expect("step after backward");
                let set = g.set.take().expect("the networks");
                let (set, norm) = g.optim.step(lr, set, grads, max_norm);
                g.set = Some(set);
                g.small_copy = std::sync::OnceLock::new();
                norm
            }
        }
    }

    /// Network `i`'s outputs on the rows of `x` without gradients: the bits of
    /// [`MlpNets::forward`] (on a GPU backend, up to [`SMALL_BATCH_ROWS`] rows run on a CPU
    /// copy, refreshed after every step).
    pub fn predict(&self, i: usize, x: &[f32]) -> Vec<f32> {
        match &self.imp {
            Imp::Host(h) => h.mlps[i].predict(x),
            Imp::Graph(g) => g.predict(i, x),
        }
    }

    /// [`MlpNets::predict`] into a buffer kept from call to call (scoring many rows often: a
    /// fresh buffer of tens of megabytes would be faulted in and zeroed every time).
    pub fn score(&mut self, i: usize, x: &[f32]) -> &[f32] {
        match &mut self.imp {
            Imp::Host(h) => h.mlps[i].forward(x, &mut h.score_tape),
            Imp::Graph(g) => {
                g.scored = g.predict(i, x);
                &g.scored
            }
        }
    }

    /// A plain host copy of network `i` for acting ([`HostMlp::infer`]), or `None` where it is
    /// not a tanh MLP with biases.
    pub fn host_copy(&self, i: usize) -> Option<HostMlp> {
        match &self.imp {
            Imp::Host(h) => Some(h.mlps[i].clone()),
            Imp::Graph(g) => HostMlp::from_mlp(&g.set.as_ref().expect("the networks").mlps[i]),
        }
    }

    /// Free parameter `j`'s values.
    pub fn extra(&self, j: usize) -> Vec<f32> {
        match &self.imp {
            Imp::Host(h) => h.extras[j].1.clone(),
            Imp::Graph(g) => floats(g.set.as_ref().expect("the networks").extras[j].val()),
        }
    }

    /// The networks as Burn modules with their current values (on the autodiff device).
    pub fn modules(&self) -> NetSet {
        match &self.imp {
            Imp::Host(h) => {
                let mut set = h.modules.clone();
                for (mlp, host) in set.mlps.iter_mut().zip(&h.mlps) {
                    *mlp = host.write_into(mlp.clone());
                }
                for (p, (id, v)) in set.extras.iter_mut().zip(&h.extras) {
                    assert_eq!(p.id, *id, "modules: another parameter");
                    *p = with_values(p.clone(), v);
                }
                set
            }
            Imp::Graph(g) => g.set.clone().expect("the networks"),
        }
    }
}

impl HostNets {
    /// Host copies of `set`, which they keep for its ids; `set` back where an MLP is not a
    /// tanh MLP with biases.
    fn of(set: NetSet, adam_epsilon: f32) -> Result<Self, NetSet> {
        let Some(mlps) = set
            .mlps
            .iter()
            .map(HostMlp::from_mlp)
            .collect::<Option<Vec<_>>>()
        else {
            return Err(set);
        };
        Ok(HostNets {
            tapes: vec![Tape::default(); mlps.len()],
            mlps,
            score_tape: Tape::default(),
            extras: set.extras.iter().map(|p| (p.id, floats(p.val()))).collect(),
            d_extras: Vec::new(),
            adam: HostAdam::new(adam_epsilon),
            modules: set,
        })
    }
}

impl GraphNets {
    fn predict(&self, i: usize, x: &[f32]) -> Vec<f32> {
        let set = self.set.as_ref().expect("the networks");
        let rows = x.len() / input_width(&set.mlps[i]);
        // Off the autodiff graph: a tracked forward that is never backpropagated would leave
        // its nodes registered on the device's graph.
        let (mlp, device) = match &self.small {
            Some(cpu) if rows <= SMALL_BATCH_ROWS => (
                self.small_copy
                    .get_or_init(|| set.valid().to_device(cpu))
                    .mlps[i]
                    .clone(),
                cpu.clone(),
            ),
            _ => (
                set.mlps[i].valid(),
                set.mlps[i].layers[0].weight.val().device().inner(),
            ),
        };
        floats(mlp.forward(rows_of(&mlp, x, &device)))
    }
}

/// The width of `mlp`'s input rows.
fn input_width(mlp: &Mlp) -> usize {
    mlp.layers[0].weight.val().dims()[0]
}

/// The rows of `x` (row-major, `mlp`'s input width) as a tensor on `device`.
fn rows_of(mlp: &Mlp, x: &[f32], device: &Device) -> Tensor<2> {
    let d_in = input_width(mlp);
    Tensor::<2>::from_data(TensorData::new(x.to_vec(), [x.len() / d_in, d_in]), device)
}

/// A module trained on Burn's graph with its own optimiser (SAC's actor, its twin critics),
/// and the copy inference runs on: on a GPU backend a CPU copy (acting one observation at a
/// time there costs a launch per operation), made when first needed after each step.
pub struct GraphModule<M> {
    module: M,
    optim: ModuleOptimizer,
    small: Option<Device>,
    copy: Option<M>,
}

impl<M> std::fmt::Debug for GraphModule<M> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GraphModule").finish_non_exhaustive()
    }
}

impl<M: Module + Clone> GraphModule<M> {
    /// `module` (on `device`'s autodiff device) trained by `optim`.
    pub fn new(module: M, optim: ModuleOptimizer, device: &Device) -> Self {
        GraphModule {
            module,
            optim,
            small: small_batch_device(device),
            copy: None,
        }
    }

    /// The tracked module, to build a loss from.
    pub fn module(&self) -> &M {
        &self.module
    }

    /// One optimiser step at `lr` on the gradients of `loss` with respect to this module.
    pub fn step(&mut self, lr: f64, loss: Tensor<1>) {
        let grads = GradientsParams::from_grads(loss.backward(), &self.module);
        self.module = self.optim.step(lr, self.module.clone(), grads);
        self.copy = None;
    }

    /// Writes the module's parameters to `path.bpk` and its optimiser's state to
    /// `path.optim.bpk` (burnpack, full precision: a resumed run continues bit for bit).
    pub fn save(&self, path: &std::path::Path) -> Result<(), burn::store::RecordError> {
        self.module
            .clone()
            .into_record()
            .save(path.with_extension("bpk"))?;
        self.optim
            .to_record()
            .save(path.with_extension("optim.bpk"))
    }

    /// The parameters and optimiser state [`save`](Self::save) wrote to `path`, loaded over
    /// this module (same architecture). The parameters keep their recorded ids, which key the
    /// optimiser's state.
    pub fn load(self, path: &std::path::Path) -> Result<Self, burn::store::RecordError> {
        let record = burn::store::ModuleRecord::load(path.with_extension("bpk"))?;
        let module = self.module.try_load_record(record)?;
        let optim = burn::optim::OptimizerRecord::load(path.with_extension("optim.bpk"))?;
        Ok(GraphModule {
            module,
            optim: self.optim.load_record(optim),
            small: self.small,
            copy: None,
        })
    }

    /// The module to run inference with, off the autodiff graph, and the device its inputs go
    /// to.
    pub fn inference(&mut self, device: &Device) -> (M, Device) {
        match &self.small {
            Some(cpu) => {
                let copy = self
                    .copy
                    .get_or_insert_with(|| self.module.valid().to_device(cpu));
                (copy.clone(), cpu.clone())
            }
            None => (self.module.valid(), device.clone().inner()),
        }
    }
}

#[cfg(all(test, feature = "flex"))]
mod tests {
    use super::*;
    use crate::MlpConfig;
    use rand::rngs::StdRng;
    use rand::{RngExt, SeedableRng};

    fn uniform(n: usize, rng: &mut StdRng) -> Vec<f32> {
        (0..n).map(|_| rng.random_range(-1.0f32..1.0)).collect()
    }

    fn bits(set: &NetSet) -> Vec<Vec<u32>> {
        let mut out = Vec::new();
        for m in &set.mlps {
            for l in &m.layers {
                out.push(floats(l.weight.val()).iter().map(|x| x.to_bits()).collect());
                let b = l.bias.as_ref().expect("a bias");
                out.push(floats(b.val()).iter().map(|x| x.to_bits()).collect());
            }
        }
        for p in &set.extras {
            out.push(floats(p.val()).iter().map(|x| x.to_bits()).collect());
        }
        out
    }

    /// The same networks through both implementations on flex, several steps with gradients
    /// drawn at random (clipped or not): every output, prediction, score, norm and parameter
    /// equal bit for bit.
    fn same_bits(sizes: &[Vec<usize>], extras: &[usize], rows: usize, max_norm: Option<f64>) {
        let device = Device::flex();
        let ad = device.clone().autodiff();
        let mut rng = StdRng::seed_from_u64(11);
        let set = NetSet {
            mlps: sizes
                .iter()
                .map(|s| MlpConfig::new(s.clone()).init(&ad, &mut rng))
                .collect(),
            extras: extras
                .iter()
                .map(|&n| {
                    Param::from_tensor(
                        Tensor::<1>::from_data(TensorData::new(uniform(n, &mut rng), [n]), &ad)
                            .require_grad(),
                    )
                })
                .collect(),
        };
        let mut host = MlpNets::new(set.clone(), 1e-5, &device);
        let mut graph = MlpNets::on_graph(set, 1e-5, &device);
        assert_eq!(
            (host.implementation(), graph.implementation()),
            ("host", "graph")
        );
        for step in 0..3 {
            let xs: Vec<Vec<f32>> = sizes
                .iter()
                .map(|s| uniform(rows * s[0], &mut rng))
                .collect();
            let ds: Vec<Vec<f32>> = sizes
                .iter()
                .map(|s| uniform(rows * s[s.len() - 1], &mut rng))
                .collect();
            let des: Vec<Vec<f32>> = extras.iter().map(|&n| uniform(n, &mut rng)).collect();
            let inputs: Vec<&[f32]> = xs.iter().map(|x| &x[..]).collect();
            let (a, b) = (host.forward(&inputs), graph.forward(&inputs));
            assert_eq!(a.outputs, b.outputs, "step {step}: outputs");
            assert_eq!(a.extras, b.extras, "step {step}: extras");
            let d: Vec<&[f32]> = ds.iter().map(|x| &x[..]).collect();
            let de: Vec<&[f32]> = des.iter().map(|x| &x[..]).collect();
            host.backward(&d, &de);
            graph.backward(&d, &de);
            let (na, nb) = (host.step(1e-2, max_norm), graph.step(1e-2, max_norm));
            if max_norm.is_some() {
                assert_eq!(na.to_bits(), nb.to_bits(), "step {step}: norm");
            }
            assert_eq!(
                bits(&host.modules()),
                bits(&graph.modules()),
                "step {step}: parameters"
            );
            for (i, x) in xs.iter().enumerate() {
                let p = host.predict(i, x);
                assert_eq!(p, graph.predict(i, x), "step {step}: predict {i}");
                assert_eq!(host.score(i, x), &p[..], "step {step}: score {i}");
                assert_eq!(graph.score(i, x), &p[..], "step {step}: graph score {i}");
            }
        }
    }

    #[test]
    fn host_and_graph_are_bit_identical() {
        // PPO at the paper's sizes: actor and critic on a minibatch of 64, a log-std,
        // clipped at 0.5 (HalfCheetah's widths).
        same_bits(
            &[vec![17, 64, 64, 6], vec![17, 64, 64, 1]],
            &[6],
            64,
            Some(0.5),
        );
        // The reward model's shape on a batch of segments, unclipped.
        same_bits(&[vec![23, 256, 256, 256, 1]], &[], 300, None);
        // Odd sizes: gemm's edge tiles.
        same_bits(&[vec![3, 5, 1], vec![3, 7, 2]], &[2], 7, Some(1e-3));
    }

    #[test]
    fn a_relu_network_trains_on_the_graph() {
        let device = Device::flex();
        let mut rng = StdRng::seed_from_u64(1);
        let mlp = MlpConfig::new(vec![3, 4, 1])
            .with_activation(crate::Activation::Relu)
            .init(&device.clone().autodiff(), &mut rng);
        let set = NetSet {
            mlps: vec![mlp],
            extras: Vec::new(),
        };
        let mut nets = MlpNets::new(set, 1e-5, &device);
        assert_eq!(nets.implementation(), "graph");
        assert!(nets.host_copy(0).is_none());
        let x = [0.5f32, -0.2, 0.1];
        let before = nets.predict(0, &x);
        let _ = nets.forward(&[&x]);
        nets.backward(&[&[1.0]], &[]);
        nets.step(0.1, None);
        assert_ne!(nets.predict(0, &x), before, "the step moved nothing");
    }
}
