//! Training the reward model (docs/protocol.md §2.4): the configured preference loss (the
//! paper's Bradley–Terry cross-entropy over the two segment sums [Σ r̂(A), Σ r̂(B)] against the
//! delivered label by default, [`crate::loss`]) on this call's pairs only (the model persists
//! across calls), a random 80/20 split, shuffled minibatches, Adam. In parts:
//!
//! - [`data`]: what the training side sees of a pair ([`data::Delivered`]: no true reward, no
//!   true label, no flip), its encoding with the paper's padding, the split and the bootstrap;
//! - [`ensemble`]: the members (one by default), their gradient steps, segment sums,
//!   preferences and r̂, each member's network through `pbrl_nn::nets`;
//! - [`filter`]: the epoch loop's rule of which pairs each update trains on (every pair,
//!   RIME, co-teaching), one type per label filter;
//! - [`metrics`]: accuracies against the delivered and the true labels, the effective flip
//!   rate, the correlations with the true reward, a filter's precision and recall: the only
//!   part that reads the teacher's record.

pub mod data;
pub mod ensemble;
pub mod filter;
pub mod metrics;

pub use metrics::{EpochStats, TrainReport, pearson, ranks};

use crate::loss::LossError;
use crate::method::Method;
use crate::model::{ActionEncoding, RewardModel};
use crate::robust::precision_recall;
use crate::segment::Segment;
use crate::teacher::LabeledPair;
use burn::tensor::{Device, Tensor, TensorData};
use data::{Delivered, Encoder, Split};
use ensemble::{Ensemble, EnsembleSpec};
use filter::{Epoch, EpochRule};
use metrics::{EpochFit, Fit};
use pbrl_nn::floats;
use rand::rngs::StdRng;
use serde::{Deserialize, Serialize};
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
        }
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

/// The reward model (an ensemble of [`Method::members`] members, one by default: the
/// paper's), its optimisers, its label filter's rule, and the stream its splits and shuffles
/// are drawn from.
pub struct RewardTrainer {
    ensemble: Ensemble,
    pub config: TrainConfig,
    /// The method it trains by (resolved for its cell: no assumed flip rate left open).
    method: Method,
    rule: Box<dyn EpochRule>,
    rng: StdRng,
}

impl std::fmt::Debug for RewardTrainer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RewardTrainer")
            .field("config", &self.config)
            .finish_non_exhaustive()
    }
}

impl RewardTrainer {
    /// A fresh model for `device`, trained by `method` (resolved: [`Method::resolve`]); its
    /// weights, splits and shuffles are drawn from `rng`, the caller's stream for this model
    /// (the first member's weights first, then a seed for each further member's).
    pub fn new(
        model_cfg: &crate::model::RewardModelConfig,
        config: TrainConfig,
        method: &Method,
        obs_dim: usize,
        encoding: ActionEncoding,
        device: &Device,
        mut rng: StdRng,
    ) -> Result<Self, TrainError> {
        config.validate()?;
        method.loss.validate()?;
        if method.members() == 0 {
            return Err(TrainError::Invalid {
                field: "ensemble",
                problem: "an ensemble needs at least 1 member".into(),
            });
        }
        method.filter.validate().map_err(|e| TrainError::Invalid {
            field: "filter",
            problem: e.to_string(),
        })?;
        let spec = EnsembleSpec {
            model: model_cfg,
            members: method.members(),
            adam_epsilon: config.adam_epsilon,
            encoder: Encoder {
                encoding,
                obs_dim,
                segment_len: config.segment_len,
            },
            mask_padding: config.mask_padding,
            loss: method.loss,
            learning_rate: config.learning_rate,
        };
        let ensemble = Ensemble::new(spec, device, &mut rng);
        Ok(RewardTrainer {
            ensemble,
            rule: filter::rule(method.filter),
            config,
            method: method.clone(),
            rng,
        })
    }

    /// The first member's model (the only one outside an ensemble), with its current values.
    /// It changes only by [`RewardTrainer::train`].
    pub fn model(&self) -> RewardModel {
        self.ensemble.model(0)
    }

    /// The members of the ensemble (1: a single model).
    pub fn members(&self) -> usize {
        self.ensemble.len()
    }

    /// The report of a round with no labelled pair, where nothing is trained (every metric
    /// NaN): [`TrainReport::untrained`], except that under a label filter it flagged none of
    /// the round's (zero) training pairs, so that every round of a filtered cell has the
    /// filter's columns (precision and recall NaN: nothing flagged, no flip to find).
    pub fn untrained_report(&self) -> TrainReport {
        let mut report = TrainReport::untrained();
        if !self.method.filter.is_none() {
            let (p, r) = precision_recall(&[], &[]);
            report.flagged = Some(0);
            report.flag_precision = Some(p);
            report.flag_recall = Some(r);
        }
        report
    }

    pub fn input_dim(&self) -> usize {
        self.ensemble.encoder.input_dim()
    }

    /// The model's input row for (obs, action).
    pub fn encode_row(&self, obs: &[f64], action: Option<&pbrl_envs::Action>, out: &mut Vec<f32>) {
        self.ensemble.encoder.row(obs, action, out);
    }

    /// r̂ for `n` observations (row-major) and actions: what the learner is trained on. An
    /// ensemble's r̂ is its members' mean.
    pub fn reward(&self, obs: &[f32], actions: &[pbrl_envs::Action]) -> Vec<f32> {
        let encoder = &self.ensemble.encoder;
        let mut rows = Vec::with_capacity(actions.len() * encoder.input_dim());
        for (o, a) in obs.chunks_exact(encoder.obs_dim).zip(actions) {
            rows.extend_from_slice(o);
            encoder.encoding.push(Some(a), &mut rows);
        }
        self.ensemble.reward(&rows)
    }

    /// Every member's P(A ≻ B) = σ(Σ r̂(A) − Σ r̂(B)) of each pair (`[member][pair]`), with the
    /// padding of training: what informative query selection ranks candidates by.
    pub fn preferences(
        &mut self,
        pairs: &[(Segment, Segment)],
    ) -> Result<Vec<Vec<f64>>, TrainError> {
        let candidates: Vec<Delivered> = pairs
            .iter()
            .map(|(a, b)| Delivered::candidate(a, b))
            .collect();
        let e = self.ensemble.encoder.encode(&candidates)?;
        let idx: Vec<usize> = (0..pairs.len()).collect();
        Ok(self.ensemble.preferences(&e, &idx))
    }

    /// The training loss (the method's; the paper's Bradley–Terry cross-entropy by default) of `pairs` under `model`, through Burn's graph on `model`'s device: the
    /// loss as a function of a model's weights, for finite differences.
    pub fn loss_of(&self, model: &RewardModel, pairs: &[LabeledPair]) -> Result<f64, TrainError> {
        let delivered: Vec<Delivered> = pairs.iter().map(Delivered::of).collect();
        let encoder = &self.ensemble.encoder;
        let e = encoder.encode(&delivered)?;
        let idx: Vec<usize> = (0..pairs.len()).collect();
        let (x, mask) = encoder.gather(&e, &idx);
        let device = model.net.layers[0].weight.val().device();
        let x = Tensor::<2>::from_data(
            TensorData::new(x, [mask.len(), encoder.input_dim()]),
            &device,
        );
        let sums = self.ensemble.segment_sums(model.forward(x), mask, &device);
        Ok(floats(self.method.loss.of(sums, &e.labels, &device))[0] as f64)
    }

    /// Trains on `pairs` (this call's only), returning the metrics of docs/protocol.md §2.4 and
    /// §6.5. Outside an ensemble and without a filter, the paper's training: shuffled
    /// minibatches of the training split, every epoch. An ensemble's members each train on
    /// their own bootstrap of the training split (without a filter), in turn, each epoch; a
    /// label filter decides which pairs each update sees ([`filter`]).
    pub fn train(&mut self, pairs: &[LabeledPair]) -> Result<TrainReport, TrainError> {
        if pairs.is_empty() {
            return Err(TrainError::EmptyDataset);
        }
        let delivered: Vec<Delivered> = pairs.iter().map(Delivered::of).collect();
        let fit = self.fit(&delivered)?;
        let ensemble = &self.ensemble;
        Ok(metrics::report(pairs, &fit, &ensemble.encoder, |rows| {
            ensemble.reward_f64(rows)
        }))
    }

    /// The training side of [`RewardTrainer::train`]: it sees only what was delivered.
    fn fit(&mut self, pairs: &[Delivered]) -> Result<Fit, TrainError> {
        let e = self.ensemble.encoder.encode(pairs)?;
        let split = Split::draw(pairs.len(), self.config.val_fraction, &mut self.rng);
        let k = self.ensemble.len();
        let plain = k == 1 && self.method.filter.is_none();
        let bootstrap = k > 1 && self.method.filter.is_none();
        let mut sets = split.member_sets(k, bootstrap, &mut self.rng);
        let mut epochs = Vec::with_capacity(self.config.epochs);
        let mut flagged = None;
        for epoch in 0..self.config.epochs {
            let done = self.rule.epoch(Epoch {
                ensemble: &mut self.ensemble,
                data: &e,
                split: &split,
                sets: &mut sets,
                rng: &mut self.rng,
                batch_size: self.config.batch_size,
            });
            if done.flagged.is_some() {
                flagged = done.flagged;
            }
            let val_sums = self.ensemble.mean_sums(&e, &split.val);
            // Training accuracy after the last epoch only (what `outer.csv` reports): the
            // paper's path on the split as this epoch ordered it, the others on the split.
            // A forward pass leaves the weights as they are, so skipping it before changes
            // no later number.
            let train = (epoch + 1 == self.config.epochs).then(|| {
                let idx = if plain {
                    sets[0].clone()
                } else {
                    split.train.clone()
                };
                let sums = self.ensemble.mean_sums(&e, &idx);
                (idx, sums)
            });
            epochs.push(EpochFit {
                loss: done.loss_sum / done.batches as f64,
                train,
                val_sums,
            });
        }
        Ok(Fit {
            split,
            epochs,
            flagged,
            batch_size: self.config.batch_size,
        })
    }
}
