//! The reward model's members (one by default: the paper's) and what training asks of them:
//! a gradient step on a minibatch, segment sums and preferences of pairs, r̂ of rows.
//!
//! Each member's network goes through `pbrl_nn::nets` (its training pass and Adam); the
//! output scaling, the segment sums and the preference loss are tensor operations on the
//! network's output, whose gradient is handed back to the network's backward pass.

use super::data::{Encoded, Encoder};
use crate::loss::PreferenceLoss;
use crate::model::{OutputScale, RewardModel, RewardModelConfig};
use crate::robust::preference;
use burn::tensor::{Device, Tensor, TensorData};
use pbrl_nn::floats;
use pbrl_nn::nets::{MlpNets, NetSet};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

/// The members, and how their outputs become segment sums and a loss.
pub struct Ensemble {
    members: Vec<MlpNets>,
    pub scale: OutputScale,
    pub encoder: Encoder,
    pub mask_padding: bool,
    pub loss: PreferenceLoss,
    pub learning_rate: f64,
    /// The autodiff device the loss is computed on.
    device: Device,
}

impl std::fmt::Debug for Ensemble {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Ensemble")
            .field("members", &self.members.len())
            .finish_non_exhaustive()
    }
}

/// What the ensemble is built from.
#[derive(Debug, Clone)]
pub struct EnsembleSpec<'a> {
    pub model: &'a RewardModelConfig,
    pub members: usize,
    pub adam_epsilon: f64,
    pub encoder: Encoder,
    pub mask_padding: bool,
    pub loss: PreferenceLoss,
    pub learning_rate: f64,
}

impl Ensemble {
    /// `spec.members` fresh models for `device`: the first member's weights from `rng`, then
    /// a seed from `rng` for each further member's.
    pub fn new(spec: EnsembleSpec, device: &Device, rng: &mut StdRng) -> Self {
        let ad = device.clone().autodiff();
        let input_dim = spec.encoder.input_dim();
        let net = |rng: &mut StdRng| {
            let model = RewardModel::new(spec.model, input_dim, &ad, rng);
            let set = NetSet {
                mlps: vec![model.net],
                extras: Vec::new(),
            };
            MlpNets::new(set, spec.adam_epsilon as f32, device)
        };
        let mut members = vec![net(rng)];
        for _ in 1..spec.members {
            let mut own = StdRng::seed_from_u64(rng.random());
            members.push(net(&mut own));
        }
        Ensemble {
            members,
            scale: spec.model.scale,
            encoder: spec.encoder,
            mask_padding: spec.mask_padding,
            loss: spec.loss,
            learning_rate: spec.learning_rate,
            device: ad,
        }
    }

    pub fn len(&self) -> usize {
        self.members.len()
    }

    pub fn is_empty(&self) -> bool {
        self.members.is_empty()
    }

    /// Member `m` as a Burn module, with its current values.
    pub fn model(&self, m: usize) -> RewardModel {
        RewardModel {
            net: self.members[m].modules().mlps.remove(0),
            scale: self.scale,
        }
    }

    /// `[pairs, 2]` sums of the rewards `r` (one per row of [`Encoder::gather`]) over each
    /// segment's rows, padding masked out when `mask_padding`.
    pub fn segment_sums(&self, r: Tensor<1>, mask: Vec<f32>, device: &Device) -> Tensor<2> {
        let l = self.encoder.segment_len;
        let n = mask.len() / (2 * l);
        let r = r.reshape([n, 2, l]);
        let r = if self.mask_padding {
            r * Tensor::<3>::from_data(TensorData::new(mask, [n, 2, l]), device)
        } else {
            r
        };
        r.sum_dim(2).reshape([n, 2])
    }

    /// One gradient step of member `m` on pairs `batch` (labels from `labels`): the network's
    /// forward pass, the scaling, segment sums and loss on its output (a leaf of the graph),
    /// their gradient with respect to the output back through the network, Adam. Returns the
    /// loss.
    pub fn step(&mut self, m: usize, e: &Encoded, labels: &[f32], batch: &[usize]) -> f64 {
        let (x, mask) = self.encoder.gather(e, batch);
        let nets = &mut self.members[m];
        let y = nets.forward(&[&x]).outputs[0].to_vec();
        let len = y.len();
        let y = Tensor::<1>::from_data(TensorData::new(y, [len]), &self.device).require_grad();
        let sums = self.segment_sums(self.scale.apply(y.clone()), mask, &self.device);
        let labels: Vec<f32> = batch.iter().map(|&i| labels[i]).collect();
        let loss = self.loss.of(sums, &labels, &self.device);
        let value = floats(loss.clone())[0] as f64;
        let grads = loss.backward();
        let dy = floats(
            y.grad(&grads)
                .expect("the network's output is on the graph"),
        );
        let nets = &mut self.members[m];
        nets.backward(&[&dy], &[]);
        nets.step(self.learning_rate, None);
        value
    }

    /// Member `m`'s segment sums of pairs `idx`, `[A, B]` per pair (empty for none), off the
    /// autodiff graph.
    pub fn sums(&mut self, m: usize, e: &Encoded, idx: &[usize]) -> Vec<f32> {
        if idx.is_empty() {
            return Vec::new();
        }
        let device = self.device.clone().inner();
        let (x, mask) = self.encoder.gather(e, idx);
        let y = self.members[m].score(0, &x);
        let y = Tensor::<1>::from_data(TensorData::new(y.to_vec(), [y.len()]), &device);
        floats(self.segment_sums(self.scale.apply(y), mask, &device))
    }

    /// The ensemble's segment sums of pairs `idx` (the members' mean; the one member's own
    /// outside an ensemble).
    pub fn mean_sums(&mut self, e: &Encoded, idx: &[usize]) -> Vec<f32> {
        let mut sum = self.sums(0, e, idx);
        for m in 1..self.members.len() {
            for (a, b) in sum.iter_mut().zip(self.sums(m, e, idx)) {
                *a += b;
            }
        }
        let k = self.members.len() as f32;
        if k > 1.0 {
            for a in &mut sum {
                *a /= k;
            }
        }
        sum
    }

    /// Every member's P(A ≻ B) of pairs `idx` (`[member][k]`, k indexing `idx`).
    pub fn preferences(&mut self, e: &Encoded, idx: &[usize]) -> Vec<Vec<f64>> {
        (0..self.members.len())
            .map(|m| {
                let s = self.sums(m, e, idx);
                (0..idx.len())
                    .map(|k| preference(s[2 * k], s[2 * k + 1]))
                    .collect()
            })
            .collect()
    }

    /// Member `m`'s r̂ of encoded input rows (row-major), off the autodiff graph.
    pub fn member_reward(&self, m: usize, rows: &[f32]) -> Vec<f32> {
        let y = self.members[m].predict(0, rows);
        let len = y.len();
        let y = Tensor::<1>::from_data(TensorData::new(y, [len]), &self.device.clone().inner());
        floats(self.scale.apply(y))
    }

    /// The ensemble's r̂ of encoded input rows: its members' mean (in float32).
    pub fn reward(&self, rows: &[f32]) -> Vec<f32> {
        if self.members.len() == 1 {
            return self.member_reward(0, rows);
        }
        let mut sum = self.member_reward(0, rows);
        for m in 1..self.members.len() {
            for (s, r) in sum.iter_mut().zip(self.member_reward(m, rows)) {
                *s += r;
            }
        }
        let k = self.members.len() as f32;
        sum.into_iter().map(|s| s / k).collect()
    }

    /// The ensemble's r̂ of encoded input rows, its members' mean taken in float64 (what the
    /// metrics correlate with the true reward).
    pub fn reward_f64(&self, rows: &[f32]) -> Vec<f64> {
        let mut sum = vec![0.0f64; rows.len() / self.encoder.input_dim()];
        for m in 0..self.members.len() {
            for (s, v) in sum.iter_mut().zip(self.member_reward(m, rows)) {
                *s += f64::from(v);
            }
        }
        if self.members.len() > 1 {
            let k = self.members.len() as f64;
            sum.iter_mut().for_each(|s| *s /= k);
        }
        sum
    }
}
