//! Training the reward model with the Bradley–Terry cross-entropy (docs/protocol.md §2.4):
//! softmax cross-entropy over the two segment sums [Σ r̂(A), Σ r̂(B)] against the delivered
//! label, on this call's pairs only (the model persists across calls), random 80/20 split,
//! shuffled minibatches, Adam.

use crate::loss::{LossError, PreferenceLoss};
use crate::model::{ActionEncoding, RewardModel};
use crate::robust::{
    LabelFilter, RimeState, coteaching_keep, cross_entropy, precision_recall, preference,
    small_loss,
};
use crate::segment::Segment;
use crate::teacher::{LabeledPair, effective_flip_rate};
use burn::module::Module;
use burn::optim::GradientsParams;
use burn::tensor::{Device, Tensor, TensorData};
use pbrl_nn::floats;
use pbrl_nn::host_adam::Optimizer;
use pbrl_nn::host_mlp::{HostMlp, Tape};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};
use std::sync::OnceLock;
use thiserror::Error;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    pub epochs: usize,
    pub batch_size: usize,
    pub learning_rate: f64,
    /// Adam ε (torch's default, as the authors' reward optimiser).
    pub adam_epsilon: f64,
    /// Fraction of the pairs held out for validation.
    pub val_fraction: f64,
    /// Every segment is padded to this length. Not read from or written to files: the study
    /// sets it from its task's `segment_len` (one key, not two that could disagree).
    #[serde(skip, default = "fifty")]
    pub segment_len: usize,
    /// `false`: the paper's padding (padded rows add r̂ to the sum); `true`: masked out. Not
    /// read from or written to files: the study sets it from quirk §6.2 (`mask_padding`).
    #[serde(skip)]
    pub mask_padding: bool,
    /// The loss minimised (default: the paper's Bradley–Terry cross-entropy). Not read from or
    /// written to task files: the study sets it from its `[reward_loss]` table.
    #[serde(skip)]
    pub loss: PreferenceLoss,
    /// Members of the reward model's ensemble (1: the paper's single model; a filter may fix
    /// it, [`LabelFilter::members`]). Not read from or written to task files: the study sets
    /// it from its method.
    #[serde(skip, default = "one_member")]
    pub ensemble: usize,
    /// Which labels each update trusts (default: all). Set by the study from its method.
    #[serde(skip)]
    pub filter: LabelFilter,
}

fn one_member() -> usize {
    1
}

fn fifty() -> usize {
    50
}

impl TrainConfig {
    /// The paper's: 9 epochs, batch 32, 20 % validation, length 50, unmasked padding.
    pub fn paper(learning_rate: f64) -> Self {
        TrainConfig {
            epochs: 9,
            batch_size: 32,
            learning_rate,
            adam_epsilon: 1e-8,
            val_fraction: 0.2,
            segment_len: 50,
            mask_padding: false,
            loss: PreferenceLoss::Bt,
            ensemble: 1,
            filter: LabelFilter::None,
        }
    }

    /// The members the model has: the filter's number where it fixes one, else `ensemble`.
    pub fn members(&self) -> usize {
        self.filter.members().unwrap_or(self.ensemble)
    }

    pub fn validate(&self) -> Result<(), TrainError> {
        let bad = |field, problem: String| Err(TrainError::Invalid { field, problem });
        if self.epochs == 0 || self.batch_size == 0 || self.segment_len == 0 {
            return bad(
                "epochs",
                "epochs, batch_size and segment_len must be ≥ 1".into(),
            );
        }
        if !(self.learning_rate > 0.0) {
            return bad(
                "learning_rate",
                format!("{} must be > 0", self.learning_rate),
            );
        }
        if !(0.0..1.0).contains(&self.val_fraction) {
            return bad(
                "val_fraction",
                format!("{} is outside [0, 1)", self.val_fraction),
            );
        }
        self.loss.validate()?;
        if self.ensemble == 0 {
            return bad("ensemble", "an ensemble needs at least 1 member".into());
        }
        self.filter.validate().map_err(|e| TrainError::Invalid {
            field: "filter",
            problem: e.to_string(),
        })?;
        Ok(())
    }
}

#[derive(Debug, Error, PartialEq)]
pub enum TrainError {
    #[error("reward.{field}: {problem}")]
    Invalid {
        field: &'static str,
        problem: String,
    },
    #[error("reward training got an empty dataset (no labelled pairs)")]
    EmptyDataset,
    #[error("a segment of {len} steps is longer than the padding length segment_len = {max}")]
    SegmentTooLong { len: usize, max: usize },
    #[error(transparent)]
    Loss(#[from] LossError),
}

/// One epoch's numbers.
#[derive(Debug, Clone, Serialize)]
pub struct EpochStats {
    pub loss: f64,
    pub train_accuracy: f64,
    /// Against the delivered (possibly corrupted) labels.
    pub val_accuracy: f64,
    /// Against the true labels.
    pub val_accuracy_true: f64,
    /// The authors' validation accuracy: the mean of per-batch accuracies over the validation
    /// pairs in batches of `batch_size` (the last one the remainder), equal segment sums
    /// counting as "A preferred" and a 0.5 label as "A" (torch's `argmax` on both), against
    /// the delivered labels.
    pub val_accuracy_batch_mean: f64,
    /// The same against the true labels.
    pub val_accuracy_batch_mean_true: f64,
}

/// What one training call measured.
#[derive(Debug, Clone, Serialize)]
pub struct TrainReport {
    pub epochs: Vec<EpochStats>,
    /// The paper's "reward model accuracy": best validation accuracy over the epochs against
    /// the delivered labels.
    pub best_val_accuracy: f64,
    /// Against the true labels, at the epoch of `best_val_accuracy`.
    pub val_accuracy_true: f64,
    /// The paper's Fig. 8 number as the authors computed it: the best
    /// [`EpochStats::val_accuracy_batch_mean`] over the epochs (the first epoch reaching it).
    pub best_val_accuracy_batch_mean: f64,
    /// [`EpochStats::val_accuracy_batch_mean_true`] at that epoch.
    pub val_accuracy_batch_mean_true: f64,
    pub effective_flip_rate: f64,
    /// Correlations of r̂ with the true reward on the validation pairs' real transitions.
    pub pearson: f64,
    pub spearman: f64,
    pub train_pairs: usize,
    pub val_pairs: usize,
    /// Under a label filter: the training pairs it flipped or left out in the last epoch,
    /// and their precision and recall against the pairs the teacher really flipped (`None`
    /// without a filter).
    pub flagged: Option<usize>,
    pub flag_precision: Option<f64>,
    pub flag_recall: Option<f64>,
}

impl TrainReport {
    /// The report of a round with no labelled pair, where nothing was trained: no epochs,
    /// every metric NaN.
    pub fn untrained() -> Self {
        TrainReport {
            epochs: Vec::new(),
            best_val_accuracy: f64::NAN,
            val_accuracy_true: f64::NAN,
            best_val_accuracy_batch_mean: f64::NAN,
            val_accuracy_batch_mean_true: f64::NAN,
            effective_flip_rate: f64::NAN,
            pearson: f64::NAN,
            spearman: f64::NAN,
            train_pairs: 0,
            val_pairs: 0,
            flagged: None,
            flag_precision: None,
            flag_recall: None,
        }
    }
}

/// One member of the reward model's ensemble: its network, its optimiser, and the copies it
/// scores with.
struct Member {
    model: RewardModel,
    optim: Optimizer,
    /// On a GPU backend, a CPU copy of the model for [`RewardTrainer::reward`] on a few rows
    /// (SAC asks for one reward per step), made when first needed after each training call.
    small_batch: OnceLock<RewardModel>,
    /// On flex, a host copy of the network for [`RewardTrainer::reward`] (`None` where
    /// [`HostMlp`] does not apply), made when first needed after each training call.
    host_net: OnceLock<Option<HostMlp>>,
    /// The host pass's buffers: the training step's, and the accuracy passes' (their sizes
    /// differ).
    tapes: [Tape; 2],
}

impl Member {
    fn new(
        model_cfg: &crate::model::RewardModelConfig,
        input_dim: usize,
        adam_epsilon: f64,
        device: &Device,
        rng: &mut StdRng,
    ) -> Self {
        Member {
            model: RewardModel::new(model_cfg, input_dim, device, rng),
            optim: Optimizer::adam(adam_epsilon as f32, device),
            small_batch: OnceLock::new(),
            host_net: OnceLock::new(),
            tapes: Default::default(),
        }
    }

    /// The cached copies are stale once the model has changed.
    fn changed(&mut self) {
        self.small_batch = OnceLock::new();
        self.host_net = OnceLock::new();
    }
}

/// The reward model (an ensemble of [`TrainConfig::ensemble`] members, one by default: the
/// paper's), its optimisers, and the stream its splits and shuffles are drawn from.
pub struct RewardTrainer {
    members: Vec<Member>,
    pub config: TrainConfig,
    encoding: ActionEncoding,
    obs_dim: usize,
    device: Device,
    rng: StdRng,
    /// Whether flex trains the network on a host copy (the default) or through
    /// Burn's graph ([`RewardTrainer::set_host_pass`]).
    host_pass: bool,
    /// RIME's statistics, carried from call to call.
    rime: RimeState,
    /// Epochs trained so far in all calls (co-teaching's clock).
    epochs_done: usize,
}

/// [`RewardTrainer::reward`] on at most this many rows runs on the small-batch device.
const SMALL_BATCH_ROWS: usize = 64;

impl std::fmt::Debug for RewardTrainer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RewardTrainer")
            .field("config", &self.config)
            .finish_non_exhaustive()
    }
}

/// The encoded rows of a set of pairs: `[pairs, 2, segment_len]` rows of inputs, masks of
/// the real rows, labels, and the true rewards of the real rows.
struct Encoded {
    inputs: Vec<f32>,
    mask: Vec<f32>,
    labels: Vec<f32>,
    true_labels: Vec<f32>,
}

impl RewardTrainer {
    /// A fresh model on `device` (an autodiff copy is used); its weights, splits and shuffles
    /// are drawn from `rng`, the caller's stream for this model (the first member's weights
    /// first, then a seed for each further member's).
    pub fn new(
        model_cfg: &crate::model::RewardModelConfig,
        config: TrainConfig,
        obs_dim: usize,
        encoding: ActionEncoding,
        device: &Device,
        mut rng: StdRng,
    ) -> Result<Self, TrainError> {
        config.validate()?;
        let device = device.clone().autodiff();
        let input_dim = obs_dim + encoding.width();
        let mut members = vec![Member::new(
            model_cfg,
            input_dim,
            config.adam_epsilon,
            &device,
            &mut rng,
        )];
        for _ in 1..config.members() {
            let mut own = StdRng::seed_from_u64(rng.random());
            members.push(Member::new(
                model_cfg,
                input_dim,
                config.adam_epsilon,
                &device,
                &mut own,
            ));
        }
        Ok(RewardTrainer {
            members,
            config,
            encoding,
            obs_dim,
            device,
            rng,
            host_pass: true,
            rime: RimeState::new(),
            epochs_done: 0,
        })
    }

    /// The first member's model (the only one outside an ensemble). It changes only by
    /// [`RewardTrainer::train`].
    pub fn model(&self) -> &RewardModel {
        &self.members[0].model
    }

    /// The members of the ensemble (1: a single model).
    pub fn members(&self) -> usize {
        self.members.len()
    }

    /// The report of a round with no labelled pair, where nothing is trained (every metric
    /// NaN): [`TrainReport::untrained`], except that under a label filter it flagged none of
    /// the round's (zero) training pairs, so that every round of a filtered cell has the
    /// filter's columns (precision and recall NaN: nothing flagged, no flip to find).
    pub fn untrained_report(&self) -> TrainReport {
        let mut report = TrainReport::untrained();
        if !self.config.filter.is_none() {
            let (p, r) = precision_recall(&[], &[]);
            report.flagged = Some(0);
            report.flag_precision = Some(p);
            report.flag_recall = Some(r);
        }
        report
    }

    /// `false`: train through Burn's autodiff graph even on flex, instead of on a
    /// host copy of the network (the same bits, slower): the reference the tests hold the
    /// host pass to.
    pub fn set_host_pass(&mut self, on: bool) {
        self.host_pass = on;
    }

    pub fn input_dim(&self) -> usize {
        self.obs_dim + self.encoding.width()
    }

    /// The model's input row for (obs, action).
    pub fn encode_row(&self, obs: &[f64], action: Option<&pbrl_envs::Action>, out: &mut Vec<f32>) {
        out.extend(obs.iter().map(|&x| x as f32));
        self.encoding.push(action, out);
    }

    /// r̂ for `n` observations (row-major) and actions: what PPO is trained on. An ensemble's
    /// r̂ is its members' mean.
    pub fn reward(&self, obs: &[f32], actions: &[pbrl_envs::Action]) -> Vec<f32> {
        let mut rows = Vec::with_capacity(actions.len() * self.input_dim());
        for (o, a) in obs.chunks_exact(self.obs_dim).zip(actions) {
            rows.extend_from_slice(o);
            self.encoding.push(Some(a), &mut rows);
        }
        if self.members.len() == 1 {
            return self.member_reward(&self.members[0], &rows, actions.len());
        }
        let mut sum = vec![0.0f32; actions.len()];
        for m in &self.members {
            for (s, r) in sum
                .iter_mut()
                .zip(self.member_reward(m, &rows, actions.len()))
            {
                *s += r;
            }
        }
        let k = self.members.len() as f32;
        sum.into_iter().map(|s| s / k).collect()
    }

    /// One member's r̂ of the encoded `rows` (`n` of them).
    fn member_reward(&self, m: &Member, rows: &[f32], n: usize) -> Vec<f32> {
        // Off the autodiff graph: a tracked forward that is never backpropagated would leave
        // its nodes registered on the device's graph, and a learner calling this every step
        // (SAC) would slow down step after step.
        let device = self.device.clone().inner();
        if self.host_pass
            && pbrl_nn::backend::is_flex(&device)
            && let Some(h) = m.host_net.get_or_init(|| HostMlp::from_mlp(&m.model.net))
        {
            // The network on the host (the bits of its Burn forward pass), the scaling in
            // tensor operations.
            let y = h.predict(rows);
            let len = y.len();
            let y = Tensor::<1>::from_data(TensorData::new(y, [len]), &device);
            return floats(m.model.valid().scaled(y));
        }
        if n <= SMALL_BATCH_ROWS
            && let Some(host) = pbrl_nn::backend::small_batch_device(&device)
        {
            let model = m
                .small_batch
                .get_or_init(|| m.model.valid().to_device(&host));
            return model
                .clone()
                .predict(rows.to_vec(), self.input_dim(), &host);
        }
        m.model
            .valid()
            .predict(rows.to_vec(), self.input_dim(), &device)
    }

    /// Every member's P(A ≻ B) = σ(Σ r̂(A) − Σ r̂(B)) of each pair (`[member][pair]`), with the
    /// padding of training: what informative query selection ranks candidates by.
    pub fn preferences(
        &mut self,
        pairs: &[(Segment, Segment)],
    ) -> Result<Vec<Vec<f64>>, TrainError> {
        let e = self.encode(pairs.iter().map(|(a, b)| (a, b, 0.0, 0.0)))?;
        let idx: Vec<usize> = (0..pairs.len()).collect();
        let mut members = std::mem::take(&mut self.members);
        let mut out = Vec::with_capacity(members.len());
        for m in &mut members {
            let host = if self.host_pass && pbrl_nn::backend::is_flex(&self.device) {
                HostMlp::from_mlp(&m.model.net)
            } else {
                None
            };
            let s = self.host_sums(&m.model, &e, &idx, host.as_ref(), &mut m.tapes[1]);
            out.push(
                (0..pairs.len())
                    .map(|k| preference(s[2 * k], s[2 * k + 1]))
                    .collect(),
            );
        }
        self.members = members;
        Ok(out)
    }

    fn encode<'a>(
        &self,
        pairs: impl Iterator<Item = (&'a Segment, &'a Segment, f64, f64)>,
    ) -> Result<Encoded, TrainError> {
        let l = self.config.segment_len;
        let (lo, _) = pairs.size_hint();
        let mut e = Encoded {
            inputs: Vec::with_capacity(lo * 2 * l * self.input_dim()),
            mask: Vec::with_capacity(lo * 2 * l),
            labels: Vec::new(),
            true_labels: Vec::new(),
        };
        for (a, b, label, true_label) in pairs {
            for s in [a, b] {
                if s.len() > l {
                    return Err(TrainError::SegmentTooLong {
                        len: s.len(),
                        max: l,
                    });
                }
                for t in 0..l {
                    if t < s.len() {
                        self.encode_row(&s.obs[t], Some(&s.actions[t]), &mut e.inputs);
                    } else if t == s.len() {
                        // The paper's padding: the terminal observation with a padded action...
                        self.encode_row(&s.final_obs, None, &mut e.inputs);
                    } else {
                        // ...then zero observations with padded actions.
                        self.encode_row(&vec![0.0; self.obs_dim], None, &mut e.inputs);
                    }
                    e.mask.push(f32::from(u8::from(t < s.len())));
                }
            }
            e.labels.push(label as f32);
            e.true_labels.push(true_label as f32);
        }
        Ok(e)
    }

    fn encode_labeled(&self, pairs: &[LabeledPair]) -> Result<Encoded, TrainError> {
        self.encode(pairs.iter().map(|p| (&p.a, &p.b, p.label, p.true_label)))
    }

    /// Segment sums `[pairs, 2]` of the encoded pairs `idx`, by `model` on `device` (the
    /// autodiff device to train, the plain one to evaluate).
    fn sums(&self, model: &RewardModel, device: &Device, e: &Encoded, idx: &[usize]) -> Tensor<2> {
        let (x, m) = self.gather(e, idx);
        let x = Tensor::<2>::from_data(TensorData::new(x, [m.len(), self.input_dim()]), device);
        self.segment_sums(model.forward(x), m, device)
    }

    /// The input rows and padding masks of the encoded pairs `idx`, in order.
    fn gather(&self, e: &Encoded, idx: &[usize]) -> (Vec<f32>, Vec<f32>) {
        let (l, d) = (self.config.segment_len, self.input_dim());
        let rows = 2 * l;
        let mut x = Vec::with_capacity(idx.len() * rows * d);
        let mut m = Vec::with_capacity(idx.len() * rows);
        for &i in idx {
            x.extend_from_slice(&e.inputs[i * rows * d..(i + 1) * rows * d]);
            m.extend_from_slice(&e.mask[i * rows..(i + 1) * rows]);
        }
        (x, m)
    }

    /// `[pairs, 2]` sums of the rewards `r` (one per row of [`RewardTrainer::gather`]) over each
    /// segment's rows, padding masked out when `mask_padding`.
    fn segment_sums(&self, r: Tensor<1>, mask: Vec<f32>, device: &Device) -> Tensor<2> {
        let l = self.config.segment_len;
        let n = mask.len() / (2 * l);
        let r = r.reshape([n, 2, l]);
        let r = if self.config.mask_padding {
            r * Tensor::<3>::from_data(TensorData::new(mask, [n, 2, l]), device)
        } else {
            r
        };
        r.sum_dim(2).reshape([n, 2])
    }

    /// One training step of member `m` on pairs `batch` (labels from `labels`) with the
    /// network's layers on the host ([`pbrl_nn::host_mlp`], on flex): the network's forward and
    /// backward passes and Adam on `host`, the output scaling, segment sums and loss in tensor
    /// operations on its output (a leaf of the graph), as [`RewardTrainer::bt_loss`] computes
    /// them. The same bits as the step through Burn's graph; returns the loss.
    fn host_step(
        &self,
        m: &mut Member,
        host: &mut HostMlp,
        tape: &mut Tape,
        e: &Encoded,
        labels: &[f32],
        batch: &[usize],
    ) -> f64 {
        let (x, mask) = self.gather(e, batch);
        let y = host.forward(&x, tape);
        let y = Tensor::<1>::from_data(TensorData::new(y.to_vec(), [y.len()]), &self.device)
            .require_grad();
        let sums = self.segment_sums(m.model.scaled(y.clone()), mask, &self.device);
        let labels: Vec<f32> = batch.iter().map(|&i| labels[i]).collect();
        let loss = self.config.loss.of(sums, &labels, &self.device);
        let value = floats(loss.clone())[0] as f64;
        let grads = loss.backward();
        let dy = floats(
            y.grad(&grads)
                .expect("the network's output is on the graph"),
        );
        host.backward(tape, &dy);
        let adam = m
            .optim
            .host_mut()
            .expect("a CPU backend's optimiser is HostAdam");
        adam.step_host(
            self.config.learning_rate,
            host.params_with_grads(tape),
            None,
        );
        value
    }

    /// One training step of member `m` on pairs `batch`: on its host copy where there is one,
    /// else through Burn's graph. Returns the loss.
    fn step(
        &self,
        m: &mut Member,
        host: &mut Option<(HostMlp, Tape)>,
        e: &Encoded,
        labels: &[f32],
        batch: &[usize],
    ) -> f64 {
        if let Some((h, tape)) = host {
            return self.host_step(m, h, tape, e, labels, batch);
        }
        let loss = self.bt_loss(&m.model, e, labels, batch);
        let value = floats(loss.clone())[0] as f64;
        let grads = GradientsParams::from_grads(loss.backward(), &m.model);
        let lr = self.config.learning_rate;
        m.model = m.optim.step(lr, m.model.clone(), grads, None).0;
        value
    }

    /// The training loss ([`TrainConfig::loss`]; the paper's Bradley–Terry cross-entropy by
    /// default) of `pairs` under `model`.
    pub fn loss_of(&self, model: &RewardModel, pairs: &[LabeledPair]) -> Result<f64, TrainError> {
        let e = self.encode_labeled(pairs)?;
        let idx: Vec<usize> = (0..pairs.len()).collect();
        let loss = self.bt_loss(model, &e, &e.labels, &idx);
        Ok(floats(loss)[0] as f64)
    }

    /// The training loss of pairs `idx` with labels from `labels` ([`TrainConfig::loss`]; the
    /// paper's: the Bradley–Terry cross-entropy −mean(y · log σ_A + (1 − y) · log σ_B) with
    /// (σ_A, σ_B) = softmax(Σ r̂(A), Σ r̂(B)), y = P(A preferred)).
    fn bt_loss(
        &self,
        model: &RewardModel,
        e: &Encoded,
        labels: &[f32],
        idx: &[usize],
    ) -> Tensor<1> {
        let labels: Vec<f32> = idx.iter().map(|&i| labels[i]).collect();
        self.config.loss.of(
            self.sums(model, &self.device, e, idx),
            &labels,
            &self.device,
        )
    }

    /// `model`'s segment sums of pairs `idx`, `[A, B]` per pair (empty for none); the network's
    /// pass on `host` (the training's host copy and a tape of its own) where there is one (in
    /// `tape`), the same bits.
    fn host_sums(
        &self,
        model: &RewardModel,
        e: &Encoded,
        idx: &[usize],
        host: Option<&HostMlp>,
        tape: &mut Tape,
    ) -> Vec<f32> {
        if idx.is_empty() {
            return Vec::new();
        }
        // Off the autodiff graph: nothing backpropagates through these sums, and a tracked
        // forward would keep every layer's activations of all the pairs alive for nothing.
        let device = self.device.clone().inner();
        let Some(h) = host else {
            return floats(self.sums(&model.valid(), &device, e, idx));
        };
        let (x, mask) = self.gather(e, idx);
        let y = h.forward(&x, tape);
        let y = Tensor::<1>::from_data(TensorData::new(y.to_vec(), [y.len()]), &device);
        floats(self.segment_sums(model.valid().scaled(y), mask, &device))
    }

    /// The ensemble's segment sums of pairs `idx` (the members' mean; the one member's own
    /// outside an ensemble), with each member's host copy in `hosts` where there is one.
    fn ensemble_sums(
        &self,
        members: &mut [Member],
        hosts: &[Option<(HostMlp, Tape)>],
        e: &Encoded,
        idx: &[usize],
    ) -> Vec<f32> {
        let mut all = members.iter_mut().zip(hosts).map(|(m, h)| {
            self.host_sums(
                &m.model,
                e,
                idx,
                h.as_ref().map(|(h, _)| h),
                &mut m.tapes[1],
            )
        });
        let first = all.next().unwrap_or_default();
        let mut sum = first;
        let mut k = 1.0f32;
        for s in all {
            for (a, b) in sum.iter_mut().zip(s) {
                *a += b;
            }
            k += 1.0;
        }
        if k > 1.0 {
            for a in &mut sum {
                *a /= k;
            }
        }
        sum
    }

    /// Every member's P(A ≻ B) of pairs `idx` (`[member][k]`, k indexing `idx`).
    fn member_preferences(
        &self,
        members: &mut [Member],
        hosts: &[Option<(HostMlp, Tape)>],
        e: &Encoded,
        idx: &[usize],
    ) -> Vec<Vec<f64>> {
        members
            .iter_mut()
            .zip(hosts)
            .map(|(m, h)| {
                let s = self.host_sums(
                    &m.model,
                    e,
                    idx,
                    h.as_ref().map(|(h, _)| h),
                    &mut m.tapes[1],
                );
                (0..idx.len())
                    .map(|k| preference(s[2 * k], s[2 * k + 1]))
                    .collect()
            })
            .collect()
    }

    /// The authors' accuracy from segment sums `s` of pairs `idx`: per batch of `batch_size`
    /// pairs, the share whose `argmax` of the sums (A on equal sums) matches the `argmax` of
    /// the label (A for 1 and 0.5), then the mean of the batches' shares.
    fn batch_mean_accuracy(s: &[f32], idx: &[usize], labels: &[f32], batch_size: usize) -> f64 {
        if idx.is_empty() {
            return f64::NAN;
        }
        let shares: Vec<f64> = idx
            .chunks(batch_size)
            .enumerate()
            .map(|(b, batch)| {
                let right = batch
                    .iter()
                    .enumerate()
                    .filter(|&(k, &i)| {
                        let k = b * batch_size + k;
                        (s[2 * k] >= s[2 * k + 1]) == (labels[i] >= 0.5)
                    })
                    .count();
                right as f64 / batch.len() as f64
            })
            .collect();
        shares.iter().sum::<f64>() / shares.len() as f64
    }

    /// Accuracy of the preferences that segment sums `s` of pairs `idx` express, against
    /// `labels` (0.5 labels are not counted).
    fn pooled_accuracy(s: &[f32], idx: &[usize], labels: &[f32]) -> f64 {
        if idx.is_empty() {
            return f64::NAN;
        }
        let (mut right, mut counted) = (0, 0);
        for (k, &i) in idx.iter().enumerate() {
            let y = labels[i];
            if y == 0.5 {
                continue;
            }
            counted += 1;
            right += usize::from((s[2 * k] > s[2 * k + 1]) == (y > 0.5));
        }
        if counted == 0 {
            f64::NAN
        } else {
            right as f64 / counted as f64
        }
    }

    /// Trains on `pairs` (this call's only), returning the metrics of docs/protocol.md §2.4 and
    /// §6.5. Outside an ensemble and without a filter, the paper's training: shuffled
    /// minibatches of the training split, every epoch. An ensemble's members each train on
    /// their own bootstrap of the training split (without a filter), in turn, each epoch;
    /// under RIME every member trains on the epoch's trusted and flipped pairs; under
    /// co-teaching both models see the same minibatches, each updated on the other's
    /// small-loss pairs.
    pub fn train(&mut self, pairs: &[LabeledPair]) -> Result<TrainReport, TrainError> {
        if pairs.is_empty() {
            return Err(TrainError::EmptyDataset);
        }
        let e = self.encode_labeled(pairs)?;
        let mut order: Vec<usize> = (0..pairs.len()).collect();
        shuffle(&mut order, &mut self.rng);
        let n_val = ((pairs.len() as f64) * self.config.val_fraction).round() as usize;
        let n_val = n_val.min(pairs.len() - 1);
        let (train_idx, val_idx) = order.split_at(pairs.len() - n_val);
        let (train_idx, val_idx) = (train_idx.to_vec(), val_idx.to_vec());
        let filter = self.config.filter;
        let k = self.members.len();
        // Each member's pairs: the training split (in the order each epoch shuffles it), or
        // an ensemble member's bootstrap of it.
        let mut sets: Vec<Vec<usize>> = (0..k)
            .map(|_| {
                if k == 1 || !filter.is_none() {
                    train_idx.clone()
                } else {
                    (0..train_idx.len())
                        .map(|_| train_idx[self.rng.random_range(0..train_idx.len())])
                        .collect()
                }
            })
            .collect();
        let truly: Vec<bool> = {
            let mut t = vec![false; pairs.len()];
            for &i in &train_idx {
                t[i] = pairs[i].flipped;
            }
            t
        };
        let mut flagged: Option<Vec<usize>> = None;
        let mut epochs = Vec::new();
        // On flex the network trains on a host copy (Burn's bits there), written back after each
        // epoch.
        // The buffers are the members', kept from call to call: allocated afresh, tens of
        // megabytes would be faulted in and zeroed by the kernel at every call.
        let mut members = std::mem::take(&mut self.members);
        let on_host = self.host_pass && pbrl_nn::backend::is_flex(&self.device);
        let mut hosts: Vec<Option<(HostMlp, Tape)>> = members
            .iter_mut()
            .map(|m| {
                let tape = std::mem::take(&mut m.tapes[0]);
                if on_host {
                    HostMlp::from_mlp(&m.model.net).map(|h| (h, tape))
                } else {
                    None
                }
            })
            .collect();
        for _ in 0..self.config.epochs {
            let mut labels = std::borrow::Cow::Borrowed(&e.labels);
            if let LabelFilter::Rime(c) = filter {
                let probs = self.member_preferences(&mut members, &hosts, &e, &train_idx);
                let ce: Vec<f64> = (0..train_idx.len())
                    .map(|j| {
                        let p = probs.iter().map(|m| m[j]).sum::<f64>() / k as f64;
                        cross_entropy(f64::from(e.labels[train_idx[j]]), p)
                    })
                    .collect();
                let d = self.rime.decide(&c, &train_idx, &ce);
                let flipped = labels.to_mut();
                for &i in &d.flipped {
                    flipped[i] = 1.0 - flipped[i];
                }
                let mut keep: Vec<usize> = d.trusted.iter().chain(&d.flipped).copied().collect();
                keep.sort_unstable();
                flagged = Some(d.flagged());
                for s in &mut sets {
                    s.clone_from(&keep);
                }
            }
            let (mut loss_sum, mut batches) = (0.0, 0);
            if let LabelFilter::CoTeaching {
                forget_rate,
                warmup,
            } = filter
            {
                let keep = coteaching_keep(forget_rate, warmup, self.epochs_done);
                shuffle(&mut sets[0], &mut self.rng);
                let mut dropped = Vec::new();
                for batch in sets[0].chunks(self.config.batch_size) {
                    let probs = self.member_preferences(&mut members, &hosts, &e, batch);
                    let kept: Vec<Vec<usize>> = probs
                        .iter()
                        .map(|p| {
                            let losses: Vec<f64> = batch
                                .iter()
                                .zip(p)
                                .map(|(&i, &p)| cross_entropy(f64::from(e.labels[i]), p))
                                .collect();
                            small_loss(batch, &losses, keep)
                        })
                        .collect();
                    dropped.extend(batch.iter().filter(|i| !kept[0].contains(i)));
                    for (m, (member, host)) in members.iter_mut().zip(&mut hosts).enumerate() {
                        // Each model learns from the pairs its peer found easy.
                        let peer = &kept[1 - m];
                        loss_sum += self.step(member, host, &e, &labels, peer);
                        batches += 1;
                    }
                }
                dropped.sort_unstable();
                flagged = Some(dropped);
            } else {
                for (m, (member, host)) in members.iter_mut().zip(&mut hosts).enumerate() {
                    shuffle(&mut sets[m], &mut self.rng);
                    for batch in sets[m].chunks(self.config.batch_size) {
                        batches += 1;
                        loss_sum += self.step(member, host, &e, &labels, batch);
                    }
                }
            }
            self.epochs_done += 1;
            for (m, host) in members.iter_mut().zip(&hosts) {
                if let Some((h, _)) = host {
                    m.model.net = h.write_into(m.model.net.clone());
                }
                m.changed();
            }
            // The paper's path measures training accuracy on the split as this epoch ordered
            // it; the others on the split.
            let acc_idx = if k == 1 && filter.is_none() {
                &sets[0]
            } else {
                &train_idx
            };
            let val = self.ensemble_sums(&mut members, &hosts, &e, &val_idx);
            let train_sums = self.ensemble_sums(&mut members, &hosts, &e, acc_idx);
            let b = self.config.batch_size;
            epochs.push(EpochStats {
                loss: loss_sum / batches as f64,
                train_accuracy: Self::pooled_accuracy(&train_sums, acc_idx, &e.labels),
                val_accuracy: Self::pooled_accuracy(&val, &val_idx, &e.labels),
                val_accuracy_true: Self::pooled_accuracy(&val, &val_idx, &e.true_labels),
                val_accuracy_batch_mean: Self::batch_mean_accuracy(&val, &val_idx, &e.labels, b),
                val_accuracy_batch_mean_true: Self::batch_mean_accuracy(
                    &val,
                    &val_idx,
                    &e.true_labels,
                    b,
                ),
            });
        }
        for (m, host) in members.iter_mut().zip(hosts) {
            m.tapes[0] = host.map(|(_, t)| t).unwrap_or_default();
        }
        self.members = members;
        // The first epoch reaching the best value (the authors keep the first epoch that beats
        // the best so far, strictly).
        let first_best = |score: fn(&EpochStats) -> f64| {
            epochs
                .iter()
                .enumerate()
                .max_by(|a, b| score(a.1).total_cmp(&score(b.1)).then(b.0.cmp(&a.0)))
                .map_or(0, |(i, _)| i)
        };
        let best = first_best(|e| e.val_accuracy);
        let best_paper = first_best(|e| e.val_accuracy_batch_mean);
        // Correlation of r̂ with the true reward on the held-out real transitions.
        let (mut pred_rows, mut truth) = (Vec::new(), Vec::new());
        for &i in &val_idx {
            for s in [&pairs[i].a, &pairs[i].b] {
                for t in 0..s.len() {
                    self.encode_row(&s.obs[t], Some(&s.actions[t]), &mut pred_rows);
                    truth.push(s.rewards[t]);
                }
            }
        }
        let pred: Vec<f64> = if truth.is_empty() {
            Vec::new()
        } else {
            let device = self.device.clone().inner();
            let mut sum: Vec<f64> = vec![0.0; truth.len()];
            for m in &self.members {
                let p = m
                    .model
                    .valid()
                    .predict(pred_rows.clone(), self.input_dim(), &device);
                for (s, v) in sum.iter_mut().zip(p) {
                    *s += f64::from(v);
                }
            }
            let k = self.members.len() as f64;
            if self.members.len() > 1 {
                sum.iter_mut().for_each(|s| *s /= k);
            }
            sum
        };
        let (flag_precision, flag_recall) = flagged.as_ref().map_or((None, None), |f| {
            let (p, r) = precision_recall(f, &truly);
            (Some(p), Some(r))
        });
        Ok(TrainReport {
            best_val_accuracy: epochs[best].val_accuracy,
            val_accuracy_true: epochs[best].val_accuracy_true,
            best_val_accuracy_batch_mean: epochs[best_paper].val_accuracy_batch_mean,
            val_accuracy_batch_mean_true: epochs[best_paper].val_accuracy_batch_mean_true,
            epochs,
            effective_flip_rate: effective_flip_rate(pairs),
            pearson: pearson(&pred, &truth),
            spearman: pearson(&ranks(&pred), &ranks(&truth)),
            train_pairs: train_idx.len(),
            val_pairs: val_idx.len(),
            flagged: flagged.map(|f| f.len()),
            flag_precision,
            flag_recall,
        })
    }
}

fn shuffle(v: &mut [usize], rng: &mut StdRng) {
    for i in (1..v.len()).rev() {
        let j = rng.random_range(0..=i);
        v.swap(i, j);
    }
}

/// Pearson's correlation (NaN when either side is constant or empty).
pub fn pearson(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len() as f64;
    if x.len() < 2 || x.len() != y.len() {
        return f64::NAN;
    }
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in x.iter().zip(y) {
        sxy += (a - mx) * (b - my);
        sxx += (a - mx).powi(2);
        syy += (b - my).powi(2);
    }
    if sxx == 0.0 || syy == 0.0 {
        f64::NAN
    } else {
        sxy / (sxx * syy).sqrt()
    }
}

/// Ranks with ties averaged (for Spearman's correlation).
pub fn ranks(x: &[f64]) -> Vec<f64> {
    let mut idx: Vec<usize> = (0..x.len()).collect();
    idx.sort_by(|&a, &b| x[a].total_cmp(&x[b]));
    let mut r = vec![0.0; x.len()];
    let mut i = 0;
    while i < idx.len() {
        let mut j = i;
        while j + 1 < idx.len() && x[idx[j + 1]] == x[idx[i]] {
            j += 1;
        }
        let avg = (i + j) as f64 / 2.0 + 1.0;
        for k in i..=j {
            r[idx[k]] = avg;
        }
        i = j + 1;
    }
    r
}
