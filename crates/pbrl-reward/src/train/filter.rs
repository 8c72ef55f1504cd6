//! The epoch loop's one question: which pairs each update trains on. A label filter answers it
//! ([`EpochRule`]): every pair ([`AllPairs`], the paper's), RIME's trusted and flipped pairs
//! ([`Rime`]), or co-teaching's exchanged small-loss pairs ([`CoTeaching`]). A new filter is a
//! new type implementing [`EpochRule`] and an arm in [`rule`]; the loop is not edited.
//!
//! A rule sees only what the learner was delivered ([`Epoch`]): the encoded pairs with their
//! delivered labels, the split, and the ensemble to ask for steps and predictions.

use super::data::{Encoded, Split, shuffle};
use super::ensemble::Ensemble;
use crate::robust::{
    LabelFilter, RimeConfig, RimeState, coteaching_keep, cross_entropy, small_loss,
};
use rand::rngs::StdRng;

/// What one epoch works with.
#[derive(Debug)]
pub struct Epoch<'a> {
    pub ensemble: &'a mut Ensemble,
    pub data: &'a Encoded,
    pub split: &'a Split,
    /// Each member's pairs (the training split, or its bootstrap), shuffled in place.
    pub sets: &'a mut [Vec<usize>],
    pub rng: &'a mut StdRng,
    pub batch_size: usize,
}

/// What one epoch did.
#[derive(Debug, Clone, Default)]
pub struct EpochDone {
    pub loss_sum: f64,
    pub batches: usize,
    /// The training pairs the filter flipped or left out (`None`: no filter).
    pub flagged: Option<Vec<usize>>,
}

/// A label filter's rule for one epoch; its state (RIME's statistics, co-teaching's clock)
/// lives in the rule and carries from call to call.
pub trait EpochRule: Send {
    fn epoch(&mut self, ep: Epoch<'_>) -> EpochDone;
}

/// The rule of `filter`.
pub fn rule(filter: LabelFilter) -> Box<dyn EpochRule> {
    match filter {
        LabelFilter::None => Box::new(AllPairs),
        LabelFilter::Rime(c) => Box::new(Rime {
            config: c,
            state: RimeState::new(),
        }),
        LabelFilter::CoTeaching {
            forget_rate,
            warmup,
        } => Box::new(CoTeaching {
            forget_rate,
            warmup,
            epochs: 0,
        }),
    }
}

/// Every member on its own pairs, shuffled, in minibatches, one member after the other, with
/// the labels `labels`.
fn every_member(ep: &mut Epoch<'_>, labels: &[f32]) -> (f64, usize) {
    let (mut loss_sum, mut batches) = (0.0, 0);
    for m in 0..ep.sets.len() {
        shuffle(&mut ep.sets[m], ep.rng);
        for batch in ep.sets[m].chunks(ep.batch_size) {
            batches += 1;
            loss_sum += ep.ensemble.step(m, ep.data, labels, batch);
        }
    }
    (loss_sum, batches)
}

/// The paper's: every pair, its delivered label.
#[derive(Debug)]
pub struct AllPairs;

impl EpochRule for AllPairs {
    fn epoch(&mut self, mut ep: Epoch<'_>) -> EpochDone {
        let data = ep.data;
        let (loss_sum, batches) = every_member(&mut ep, &data.labels);
        EpochDone {
            loss_sum,
            batches,
            flagged: None,
        }
    }
}

/// RIME (Cheng et al., ICML 2024): before the epoch, each training pair's cross-entropy
/// against the ensemble's mean prediction decides whether it is trusted, trained on flipped,
/// or left out ([`RimeState::decide`]); every member trains on the trusted and flipped pairs.
#[derive(Debug)]
pub struct Rime {
    pub config: RimeConfig,
    pub state: RimeState,
}

impl EpochRule for Rime {
    fn epoch(&mut self, mut ep: Epoch<'_>) -> EpochDone {
        let train = &ep.split.train;
        let probs = ep.ensemble.preferences(ep.data, train);
        let k = probs.len() as f64;
        let ce: Vec<f64> = (0..train.len())
            .map(|j| {
                let p = probs.iter().map(|m| m[j]).sum::<f64>() / k;
                cross_entropy(f64::from(ep.data.labels[train[j]]), p)
            })
            .collect();
        let d = self.state.decide(&self.config, train, &ce);
        let mut labels = ep.data.labels.clone();
        for &i in &d.flipped {
            labels[i] = 1.0 - labels[i];
        }
        let mut keep: Vec<usize> = d.trusted.iter().chain(&d.flipped).copied().collect();
        keep.sort_unstable();
        for s in ep.sets.iter_mut() {
            s.clone_from(&keep);
        }
        let (loss_sum, batches) = every_member(&mut ep, &labels);
        EpochDone {
            loss_sum,
            batches,
            flagged: Some(d.flagged()),
        }
    }
}

/// Co-teaching (Han et al., NeurIPS 2018): two models see the same minibatches; in each, every
/// model keeps its share R(t) of small-loss pairs and its peer is updated on them.
#[derive(Debug)]
pub struct CoTeaching {
    pub forget_rate: f64,
    pub warmup: usize,
    /// Epochs trained so far in the cell (R(t)'s clock).
    pub epochs: usize,
}

impl EpochRule for CoTeaching {
    fn epoch(&mut self, ep: Epoch<'_>) -> EpochDone {
        let keep = coteaching_keep(self.forget_rate, self.warmup, self.epochs);
        self.epochs += 1;
        shuffle(&mut ep.sets[0], ep.rng);
        let labels = &ep.data.labels;
        let (mut loss_sum, mut batches) = (0.0, 0);
        let mut dropped = Vec::new();
        for batch in ep.sets[0].chunks(ep.batch_size) {
            let probs = ep.ensemble.preferences(ep.data, batch);
            let kept: Vec<Vec<usize>> = probs
                .iter()
                .map(|p| {
                    let losses: Vec<f64> = batch
                        .iter()
                        .zip(p)
                        .map(|(&i, &p)| cross_entropy(f64::from(labels[i]), p))
                        .collect();
                    small_loss(batch, &losses, keep)
                })
                .collect();
            dropped.extend(batch.iter().filter(|i| !kept[0].contains(i)));
            for m in 0..probs.len() {
                // Each model learns from the pairs its peer found easy.
                loss_sum += ep.ensemble.step(m, ep.data, labels, &kept[1 - m]);
                batches += 1;
            }
        }
        dropped.sort_unstable();
        EpochDone {
            loss_sum,
            batches,
            flagged: Some(dropped),
        }
    }
}
