//! What reward training can do about corrupted labels beyond its loss ([`crate::loss`]): an
//! ensemble of reward models, a filter that decides which labels to trust ([`LabelFilter`]:
//! RIME, co-teaching), and informative query selection ([`QuerySelection`]) from the
//! ensemble's disagreement. The pieces here are pure functions of the members' predictions,
//! so each can be tested on hand-made numbers; [`crate::train::RewardTrainer`] applies them.

use serde::{Deserialize, Serialize};

/// A label filter: which of a call's training pairs each update sees.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum LabelFilter {
    /// Every pair (the paper).
    #[default]
    None,
    /// RIME (Cheng et al., ICML 2024): before every epoch, a pair is trusted when the
    /// cross-entropy of its label against the ensemble's mean prediction is below
    /// −ln ρ + α·ρ + min(β_t·v, 3), ρ the running maximum (and v the variance) of the trusted
    /// pairs' cross-entropies; a pair whose cross-entropy exceeds −ln τ is trained on with its
    /// label flipped; the others are left out of the epoch.
    Rime(RimeConfig),
    /// Co-teaching (Han et al., NeurIPS 2018): two models; in every minibatch each keeps the
    /// fraction R(t) = 1 − forget_rate·min(t / warmup, 1) of the pairs with its smallest
    /// losses, and the other model is updated on them (t: epochs since the cell began).
    CoTeaching {
        /// Absent: the cell's ε ([`crate::loss::CELL_EPSILON`] until resolved).
        #[serde(
            default = "crate::loss::cell_epsilon",
            skip_serializing_if = "crate::loss::is_cell_epsilon"
        )]
        forget_rate: f64,
        /// Han et al.'s T_k: 10 epochs.
        #[serde(default = "ten")]
        warmup: usize,
    },
}

/// RIME's settings; the defaults are its scripts' (α = 0.5, β from 3 to 1 over 60 epochs,
/// τ = 0.001). Not reproduced: its learning-rate warm-up and its early stop of a feedback
/// round's epochs once training accuracy exceeds 0.98.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RimeConfig {
    #[serde(default = "half")]
    pub alpha: f64,
    #[serde(default = "three")]
    pub beta_init: f64,
    #[serde(default = "one")]
    pub beta_min: f64,
    /// Epochs (counted over the whole cell) over which β falls linearly from `beta_init` to
    /// `beta_min` (RIME's `k`, which counts its epochs too: 60 on its DeepMind Control tasks).
    #[serde(default = "sixty")]
    pub decay_epochs: usize,
    /// A pair whose cross-entropy exceeds −ln τ is flipped for the update.
    #[serde(default = "milli")]
    pub tau: f64,
}

fn ten() -> usize {
    10
}
fn half() -> f64 {
    0.5
}
fn three() -> f64 {
    3.0
}
fn one() -> f64 {
    1.0
}
fn sixty() -> usize {
    60
}
fn milli() -> f64 {
    0.001
}

impl Default for RimeConfig {
    fn default() -> Self {
        RimeConfig {
            alpha: half(),
            beta_init: three(),
            beta_min: one(),
            decay_epochs: sixty(),
            tau: milli(),
        }
    }
}

/// A parameter of a filter or a query selection outside its range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field} = {value}: {why}")]
pub struct RobustError {
    pub field: &'static str,
    pub value: f64,
    pub why: &'static str,
}

fn check(field: &'static str, value: f64, ok: bool, why: &'static str) -> Result<(), RobustError> {
    if ok {
        Ok(())
    } else {
        Err(RobustError { field, value, why })
    }
}

impl LabelFilter {
    pub fn is_none(&self) -> bool {
        *self == LabelFilter::None
    }

    /// Its name in a config file.
    pub fn kind(&self) -> &'static str {
        match self {
            LabelFilter::None => "none",
            LabelFilter::Rime(_) => "rime",
            LabelFilter::CoTeaching { .. } => "co_teaching",
        }
    }

    /// The filter of a cell with corruption `epsilon`: co-teaching's forget rate, left out,
    /// becomes `epsilon` (Han et al. forget the noise rate's share).
    pub fn resolve(self, epsilon: f64) -> Self {
        match self {
            LabelFilter::CoTeaching {
                forget_rate,
                warmup,
            } if forget_rate.is_nan() => LabelFilter::CoTeaching {
                forget_rate: epsilon,
                warmup,
            },
            other => other,
        }
    }

    /// The ensemble size the filter needs, if it fixes one (co-teaching: two models).
    pub fn members(&self) -> Option<usize> {
        match self {
            LabelFilter::CoTeaching { .. } => Some(2),
            _ => None,
        }
    }

    pub fn validate(&self) -> Result<(), RobustError> {
        match *self {
            LabelFilter::None => Ok(()),
            LabelFilter::Rime(c) => {
                check("alpha", c.alpha, c.alpha >= 0.0, "must be ≥ 0")?;
                check(
                    "beta_min",
                    c.beta_min,
                    c.beta_min >= 0.0 && c.beta_min <= c.beta_init,
                    "must be in [0, beta_init]",
                )?;
                check(
                    "decay_epochs",
                    c.decay_epochs as f64,
                    c.decay_epochs >= 1,
                    "must be at least 1",
                )?;
                check(
                    "tau",
                    c.tau,
                    c.tau > 0.0 && c.tau < 1.0,
                    "a flipping threshold −ln τ needs τ in (0, 1)",
                )
            }
            LabelFilter::CoTeaching {
                forget_rate,
                warmup,
            } => {
                check(
                    "forget_rate",
                    forget_rate,
                    (0.0..1.0).contains(&forget_rate),
                    "the share of pairs forgotten must be in [0, 1)",
                )?;
                check(
                    "warmup",
                    warmup as f64,
                    warmup >= 1,
                    "the epochs over which the kept share falls must be at least 1",
                )
            }
        }
    }
}

/// The cross-entropy of label `y` (P(A preferred)) against the predicted P(A) `p`, clamped
/// away from log 0.
pub fn cross_entropy(y: f64, p: f64) -> f64 {
    let p = p.clamp(1e-12, 1.0 - 1e-12);
    -(y * p.ln() + (1.0 - y) * (1.0 - p).ln())
}

/// P(A ≻ B) = σ(sum_A − sum_B) from one member's segment sums.
pub fn preference(sum_a: f32, sum_b: f32) -> f64 {
    1.0 / (1.0 + (f64::from(sum_b) - f64::from(sum_a)).exp())
}

/// RIME's running statistics of the trusted pairs' cross-entropies (its `RunningMeanStd` in
/// `fixed` mode with rate 0.1: the maximum and mean follow a rate-0.1 average, the variance the
/// pooled variance of every trusted value so far).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct RimeState {
    pub max: f64,
    pub mean: f64,
    pub var: f64,
    pub count: usize,
    /// Epochs filtered so far (β's clock).
    pub epochs: usize,
}

/// What a filter decided for one epoch: the pairs (indices into the call's pairs) trained on,
/// those trained on with their label flipped, and the rest, left out.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Decision {
    pub trusted: Vec<usize>,
    pub flipped: Vec<usize>,
    pub dropped: Vec<usize>,
}

impl Decision {
    /// The pairs the filter did not take as labelled: flipped or dropped.
    pub fn flagged(&self) -> Vec<usize> {
        let mut f: Vec<usize> = self.flipped.iter().chain(&self.dropped).copied().collect();
        f.sort_unstable();
        f
    }
}

impl RimeState {
    /// RIME's initial statistics: mean 0, variance 1, maximum 0.
    pub fn new() -> Self {
        RimeState {
            max: 0.0,
            mean: 0.0,
            var: 1.0,
            count: 0,
            epochs: 0,
        }
    }

    /// β at the current epoch: linear from `beta_init` to `beta_min` over `decay_epochs`.
    pub fn beta(&self, c: &RimeConfig) -> f64 {
        let slope = (c.beta_init - c.beta_min) / c.decay_epochs as f64;
        (c.beta_init - slope * self.epochs as f64).max(c.beta_min)
    }

    /// The trust threshold: −ln ρ + α·ρ + min(β·v, 3).
    pub fn threshold(&self, c: &RimeConfig) -> f64 {
        let x = self.max;
        -(x + 1e-8).ln() + c.alpha * x + (self.beta(c) * self.var).min(3.0)
    }

    /// One epoch's decision on pairs `idx` whose cross-entropies against the ensemble's mean
    /// prediction are `ce` (one per index), then the statistics updated with the trusted ones.
    pub fn decide(&mut self, c: &RimeConfig, idx: &[usize], ce: &[f64]) -> Decision {
        let trust_below = self.threshold(c);
        let flip_above = -c.tau.ln();
        let mut d = Decision::default();
        let mut trusted_ce = Vec::new();
        for (&i, &x) in idx.iter().zip(ce) {
            // As in RIME's code, the statistics take every value below the trust threshold,
            // flipped or not; a pair both trusted and flipped is trained on once, flipped
            // (RIME's index list holds it twice).
            if x < trust_below {
                trusted_ce.push(x);
            }
            if x > flip_above {
                d.flipped.push(i);
            } else if x < trust_below {
                d.trusted.push(i);
            } else {
                d.dropped.push(i);
            }
        }
        self.update(&trusted_ce);
        self.epochs += 1;
        d
    }

    fn update(&mut self, xs: &[f64]) {
        if xs.is_empty() {
            return;
        }
        let n = xs.len() as f64;
        let batch_mean = xs.iter().sum::<f64>() / n;
        let batch_var = xs.iter().map(|x| (x - batch_mean).powi(2)).sum::<f64>() / n;
        let batch_max = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let delta = batch_mean - self.mean;
        let total = self.count as f64 + n;
        let m2 = self.var * self.count as f64
            + batch_var * n
            + delta * delta * self.count as f64 * n / total;
        self.mean += delta * 0.1;
        self.max += (batch_max - self.max) * 0.1;
        self.var = m2 / total;
        self.count += xs.len();
    }
}

/// Co-teaching's kept share at epoch `t` (0-based, counted over the cell).
pub fn coteaching_keep(forget_rate: f64, warmup: usize, t: usize) -> f64 {
    1.0 - forget_rate * (t as f64 / warmup as f64).min(1.0)
}

/// The `keep` share (at least one) of `idx` with the smallest `losses` (one per index), in
/// `idx`'s order; ties keep the earlier pair.
pub fn small_loss(idx: &[usize], losses: &[f64], keep: f64) -> Vec<usize> {
    let n = ((idx.len() as f64) * keep).round().max(1.0) as usize;
    let mut order: Vec<usize> = (0..idx.len()).collect();
    order.sort_by(|&a, &b| losses[a].total_cmp(&losses[b]).then(a.cmp(&b)));
    let mut kept: Vec<usize> = order[..n.min(idx.len())].to_vec();
    kept.sort_unstable();
    kept.into_iter().map(|k| idx[k]).collect()
}

/// Which candidate pairs are sent to the teacher.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum QuerySelection {
    /// The pairs as collected (the paper).
    #[default]
    Uniform,
    /// From `pool` × the pairs, those with the largest standard deviation of the members'
    /// P(A ≻ B) (B-Pref and PEBBLE's disagreement sampling).
    Disagreement {
        #[serde(default = "ten")]
        pool: usize,
    },
    /// From `pool` × the pairs, those with the largest entropy of the ensemble's mean P(A ≻ B).
    Entropy {
        #[serde(default = "ten")]
        pool: usize,
    },
}

impl QuerySelection {
    pub fn is_uniform(&self) -> bool {
        *self == QuerySelection::Uniform
    }

    /// Its name in a config file.
    pub fn kind(&self) -> &'static str {
        match self {
            QuerySelection::Uniform => "uniform",
            QuerySelection::Disagreement { .. } => "disagreement",
            QuerySelection::Entropy { .. } => "entropy",
        }
    }

    /// Candidates collected per pair sent to the teacher.
    pub fn pool(&self) -> usize {
        match *self {
            QuerySelection::Uniform => 1,
            QuerySelection::Disagreement { pool } | QuerySelection::Entropy { pool } => pool,
        }
    }

    pub fn validate(&self) -> Result<(), RobustError> {
        let p = self.pool();
        check(
            "queries.pool",
            p as f64,
            p >= 1,
            "the candidate pool is a multiple of the pairs, at least 1",
        )
    }

    /// The `n` candidates to label, by index, in collection order: from `probs[member][pair]`
    /// (P(A ≻ B) of every candidate by every member), those with the largest score; ties keep
    /// the earlier candidate.
    pub fn select(&self, probs: &[Vec<f64>], n: usize) -> Vec<usize> {
        let candidates = probs.first().map_or(0, Vec::len);
        let score: Vec<f64> = (0..candidates)
            .map(|j| {
                let ps: Vec<f64> = probs.iter().map(|m| m[j]).collect();
                let k = ps.len() as f64;
                let mean = ps.iter().sum::<f64>() / k;
                match self {
                    QuerySelection::Uniform => 0.0,
                    QuerySelection::Disagreement { .. } => {
                        (ps.iter().map(|p| (p - mean).powi(2)).sum::<f64>() / k).sqrt()
                    }
                    QuerySelection::Entropy { .. } => {
                        let h = |p: f64| if p > 0.0 { -p * p.ln() } else { 0.0 };
                        h(mean) + h(1.0 - mean)
                    }
                }
            })
            .collect();
        let mut order: Vec<usize> = (0..candidates).collect();
        if !self.is_uniform() {
            order.sort_by(|&a, &b| score[b].total_cmp(&score[a]).then(a.cmp(&b)));
        }
        let mut chosen: Vec<usize> = order.into_iter().take(n).collect();
        chosen.sort_unstable();
        chosen
    }
}

/// Precision and recall of `flagged` (pairs a filter flipped or left out) against the pairs the
/// teacher really flipped (`truly[i]`); NaN where undefined (nothing flagged, nothing flipped).
pub fn precision_recall(flagged: &[usize], truly: &[bool]) -> (f64, f64) {
    let hits = flagged.iter().filter(|&&i| truly[i]).count() as f64;
    let flips = truly.iter().filter(|&&f| f).count() as f64;
    let precision = if flagged.is_empty() {
        f64::NAN
    } else {
        hits / flagged.len() as f64
    };
    let recall = if flips == 0.0 { f64::NAN } else { hits / flips };
    (precision, recall)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rime_starts_trusting_everything_and_flips_confident_contradictions() {
        let c = RimeConfig::default();
        let mut s = RimeState::new();
        // At first ρ = 0: the threshold is −ln 1e-8 + min(3·1, 3) ≈ 21.4.
        assert!((s.threshold(&c) - (-(1e-8f64).ln() + 3.0)).abs() < 1e-9);
        let d = s.decide(&c, &[0, 1, 2], &[0.1, 0.7, 30.0]);
        assert_eq!(d.trusted, vec![0, 1]);
        assert_eq!(d.flipped, vec![2]);
        assert!(d.dropped.is_empty());
        // Statistics of the trusted values 0.1 and 0.7: mean 0.4 · 0.1, max 0.7 · 0.1, the
        // pooled variance of a first batch is the batch's (0.09).
        assert!((s.mean - 0.04).abs() < 1e-12 && (s.max - 0.07).abs() < 1e-12);
        assert!((s.var - 0.09).abs() < 1e-12 && s.count == 2 && s.epochs == 1);
        // β falls by (3 − 1)/60 per epoch and stops at 1.
        assert!((s.beta(&c) - (3.0 - 2.0 / 60.0)).abs() < 1e-12);
        // Now ρ = 0.07 and v = 0.09: the threshold is −ln 0.07 + 0.035 + β·0.09 ≈ 2.87; a
        // cross-entropy of 5 is left out, one of 8 (> −ln 0.001 ≈ 6.9) flipped.
        let t = -(0.07f64 + 1e-8).ln() + 0.5 * 0.07 + (3.0 - 2.0 / 60.0) * 0.09;
        assert!((s.threshold(&c) - t).abs() < 1e-12);
        let d = s.decide(&c, &[5, 6, 7], &[0.2, 5.0, 8.0]);
        assert_eq!(
            (d.trusted, d.dropped, d.flipped),
            (vec![5], vec![6], vec![7])
        );
        s.epochs = 100;
        assert_eq!(s.beta(&c), 1.0);
    }

    #[test]
    fn small_loss_keeps_the_share_with_the_smallest_losses() {
        let idx = [10, 11, 12, 13, 14];
        let losses = [0.9, 0.1, 0.5, 0.1, 2.0];
        assert_eq!(small_loss(&idx, &losses, 0.6), vec![11, 12, 13]);
        assert_eq!(small_loss(&idx, &losses, 0.01), vec![11]);
        assert_eq!(small_loss(&idx, &losses, 1.0), idx.to_vec());
        assert_eq!(coteaching_keep(0.2, 10, 0), 1.0);
        assert!((coteaching_keep(0.2, 10, 5) - 0.9).abs() < 1e-12);
        assert!((coteaching_keep(0.2, 10, 50) - 0.8).abs() < 1e-12);
    }

    #[test]
    fn disagreement_picks_the_pairs_the_members_disagree_on() {
        // Three members, five candidates: candidate 3 splits them most, then 1, then 4.
        // (std 0, 0.245, 0, 0.424, 0.082; means 0.5, 0.6, 0.2, 0.6, 0.5.)
        let probs = vec![
            vec![0.5, 0.9, 0.2, 0.99, 0.6],
            vec![0.5, 0.6, 0.2, 0.01, 0.4],
            vec![0.5, 0.3, 0.2, 0.8, 0.5],
        ];
        let d = QuerySelection::Disagreement { pool: 2 };
        assert_eq!(d.select(&probs, 2), vec![1, 3]);
        assert_eq!(d.select(&probs, 3), vec![1, 3, 4]);
        // Entropy of the mean: candidates 0 (0.5) and 4 (0.5) are the most uncertain.
        let e = QuerySelection::Entropy { pool: 2 };
        assert_eq!(e.select(&probs, 2), vec![0, 4]);
        assert_eq!(QuerySelection::Uniform.select(&probs, 2), vec![0, 1]);
    }

    #[test]
    fn precision_and_recall_of_flagged_pairs() {
        let truly = [true, false, true, false, true];
        let (p, r) = precision_recall(&[0, 1, 2], &truly);
        assert!((p - 2.0 / 3.0).abs() < 1e-12 && (r - 2.0 / 3.0).abs() < 1e-12);
        assert!(precision_recall(&[], &truly).0.is_nan());
        assert!(precision_recall(&[1], &[false, false]).1.is_nan());
    }

    #[test]
    fn bad_parameters_are_errors_naming_the_key() {
        let e = LabelFilter::CoTeaching {
            forget_rate: 1.0,
            warmup: 5,
        }
        .validate()
        .unwrap_err();
        assert_eq!(e.field, "forget_rate");
        let e = LabelFilter::Rime(RimeConfig {
            tau: 0.0,
            ..RimeConfig::default()
        })
        .validate()
        .unwrap_err();
        assert_eq!(e.field, "tau");
        let e = QuerySelection::Disagreement { pool: 0 }
            .validate()
            .unwrap_err();
        assert_eq!(e.field, "queries.pool");
    }
}
