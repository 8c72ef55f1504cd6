//! How well a training call recovered the truth: the one part of reward training that reads
//! the true labels, the flips and the true per-step rewards (docs/protocol.md §2.4, §6.5).
//! The training side hands it what it predicted ([`Fit`]); this module holds the predictions
//! against the teacher's record.

use super::data::{Encoder, Split};
use crate::robust::precision_recall;
use crate::teacher::{LabeledPair, effective_flip_rate};
use serde::Serialize;

/// One epoch's numbers.
#[derive(Debug, Clone, Serialize)]
pub struct EpochStats {
    pub loss: f64,
    /// On the training split, after the last epoch only (`None` before it): `outer.csv`'s
    /// `final_train_accuracy`. Measuring it after every epoch would cost a forward pass over
    /// the training split each time (about a fifth of reward training) for numbers no output
    /// reads.
    pub train_accuracy: Option<f64>,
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

/// What one epoch of training predicted: its mean loss, the ensemble's segment sums of the
/// validation pairs (the split's order) and, after the last epoch only, of the pairs its
/// training accuracy is measured on (`(pairs, sums)`, the sums in that order).
#[derive(Debug, Clone)]
pub struct EpochFit {
    pub loss: f64,
    pub train: Option<(Vec<usize>, Vec<f32>)>,
    pub val_sums: Vec<f32>,
}

/// What a training call hands the metrics: the split, every epoch's predictions, and the pairs
/// a filter flagged in the last epoch.
#[derive(Debug, Clone)]
pub struct Fit {
    pub split: Split,
    pub epochs: Vec<EpochFit>,
    pub flagged: Option<Vec<usize>>,
    pub batch_size: usize,
}

/// The report of a call on `pairs` that trained as `fit` says; `predict` gives the trained
/// ensemble's r̂ of encoded rows (by `encoder`), for the correlations.
pub fn report(
    pairs: &[LabeledPair],
    fit: &Fit,
    encoder: &Encoder,
    predict: impl FnOnce(&[f32]) -> Vec<f64>,
) -> TrainReport {
    let labels: Vec<f32> = pairs.iter().map(|p| p.label as f32).collect();
    let true_labels: Vec<f32> = pairs.iter().map(|p| p.true_label as f32).collect();
    let (val_idx, b) = (&fit.split.val, fit.batch_size);
    let epochs: Vec<EpochStats> = fit
        .epochs
        .iter()
        .map(|ep| EpochStats {
            loss: ep.loss,
            train_accuracy: ep
                .train
                .as_ref()
                .map(|(idx, sums)| pooled_accuracy(sums, idx, &labels)),
            val_accuracy: pooled_accuracy(&ep.val_sums, val_idx, &labels),
            val_accuracy_true: pooled_accuracy(&ep.val_sums, val_idx, &true_labels),
            val_accuracy_batch_mean: batch_mean_accuracy(&ep.val_sums, val_idx, &labels, b),
            val_accuracy_batch_mean_true: batch_mean_accuracy(
                &ep.val_sums,
                val_idx,
                &true_labels,
                b,
            ),
        })
        .collect();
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
    let (mut rows, mut truth) = (Vec::new(), Vec::new());
    for &i in val_idx {
        for s in [&pairs[i].a, &pairs[i].b] {
            for t in 0..s.len() {
                encoder.row(&s.obs[t], Some(&s.actions[t]), &mut rows);
                truth.push(s.rewards[t]);
            }
        }
    }
    let pred = if truth.is_empty() {
        Vec::new()
    } else {
        predict(&rows)
    };
    let (flag_precision, flag_recall) = fit.flagged.as_ref().map_or((None, None), |f| {
        let mut truly = vec![false; pairs.len()];
        for &i in &fit.split.train {
            truly[i] = pairs[i].flipped;
        }
        let (p, r) = precision_recall(f, &truly);
        (Some(p), Some(r))
    });
    TrainReport {
        best_val_accuracy: epochs[best].val_accuracy,
        val_accuracy_true: epochs[best].val_accuracy_true,
        best_val_accuracy_batch_mean: epochs[best_paper].val_accuracy_batch_mean,
        val_accuracy_batch_mean_true: epochs[best_paper].val_accuracy_batch_mean_true,
        epochs,
        effective_flip_rate: effective_flip_rate(pairs),
        pearson: pearson(&pred, &truth),
        spearman: pearson(&ranks(&pred), &ranks(&truth)),
        train_pairs: fit.split.train.len(),
        val_pairs: val_idx.len(),
        flagged: fit.flagged.as_ref().map(|f| f.len()),
        flag_precision,
        flag_recall,
    }
}

/// The authors' accuracy from segment sums `s` of pairs `idx`: per batch of `batch_size`
/// pairs, the share whose `argmax` of the sums (A on equal sums) matches the `argmax` of the
/// label (A for 1 and 0.5), then the mean of the batches' shares.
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

/// Accuracy of the preferences that segment sums `s` of pairs `idx` express, against `labels`
/// (0.5 labels are not counted).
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
