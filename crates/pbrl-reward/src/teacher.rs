//! Synthetic teachers: the paper's (deterministic comparison of true returns, ties labelled "A
//! preferred", each label swapped with probability ε) and B-Pref's simulated teachers
//! (stochastic, myopic, skip, equal, mistake), all one composable config value.
//!
//! A label is the probability that segment A is preferred: 1, 0, or 0.5 for "equal".

use crate::segment::Segment;
use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// What to do with an exact tie of (possibly myopic) returns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TieRule {
    /// The paper's code: "A preferred", and a swap leaves it so (it swaps two equal entries).
    FirstPreferred,
    /// The pair is not labelled at all.
    Drop,
    /// Labelled 0.5/0.5 (a swap leaves it so).
    Half,
}

/// B-Pref's teacher parameters; the paper's teacher is [`TeacherConfig::paper`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TeacherConfig {
    /// Rationality β of the Bradley–Terry choice model; `None` = perfectly rational
    /// (deterministic comparison).
    pub beta: Option<f64>,
    /// Myopic discount γ: step h of an H-step segment weighs γ^(H−1−h); 1 = not myopic.
    pub gamma: f64,
    /// Skip the query when both returns are below this threshold.
    pub skip_threshold: Option<f64>,
    /// Label 0.5/0.5 when the returns differ by less than this.
    pub equal_threshold: Option<f64>,
    /// Probability ε that a label is swapped (the mistake teacher; the paper's corruption).
    pub flip_prob: f64,
    pub ties: TieRule,
}

#[derive(Debug, Error, PartialEq)]
pub enum TeacherError {
    #[error("teacher.{field}: {value} {problem}")]
    Invalid {
        field: &'static str,
        value: f64,
        problem: &'static str,
    },
}

/// A labelled pair, with what the teacher really thought.
#[derive(Debug, Clone)]
pub struct LabeledPair {
    pub a: Segment,
    pub b: Segment,
    /// The label before corruption: P(A preferred) ∈ {0, 0.5, 1}.
    pub true_label: f64,
    /// The label delivered to the learner.
    pub label: f64,
    /// The (myopic) returns were exactly equal.
    pub tie: bool,
    /// The corruption swapped this label (and it changed).
    pub flipped: bool,
}

impl TeacherConfig {
    /// The paper's teacher with corruption ε.
    pub fn paper(epsilon: f64) -> Self {
        TeacherConfig {
            beta: None,
            gamma: 1.0,
            skip_threshold: None,
            equal_threshold: None,
            flip_prob: epsilon,
            ties: TieRule::FirstPreferred,
        }
    }

    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), TeacherError> {
        let bad = |field, value, problem| {
            Err(TeacherError::Invalid {
                field,
                value,
                problem,
            })
        };
        if !(0.0..=1.0).contains(&self.flip_prob) {
            return bad("flip_prob", self.flip_prob, "is outside [0, 1]");
        }
        if !(self.gamma > 0.0 && self.gamma <= 1.0) {
            return bad("gamma", self.gamma, "is outside (0, 1]");
        }
        if let Some(b) = self.beta
            && !(b > 0.0)
        {
            return bad("beta", b, "must be > 0");
        }
        for (field, t) in [
            ("skip_threshold", self.skip_threshold),
            ("equal_threshold", self.equal_threshold),
        ] {
            if let Some(t) = t
                && !(t >= 0.0)
            {
                return bad(field, t, "must be ≥ 0");
            }
        }
        Ok(())
    }

    /// Whether any of B-Pref's parameters is set (stochastic, myopic, skip, equal): a teacher
    /// whose labels can disagree with the true returns without a flip.
    pub fn is_bpref(&self) -> bool {
        self.beta.is_some()
            || self.gamma != 1.0
            || self.skip_threshold.is_some()
            || self.equal_threshold.is_some()
    }

    /// The (myopic) return the teacher compares.
    pub fn teacher_return(&self, s: &Segment) -> f64 {
        let h = s.rewards.len();
        s.rewards
            .iter()
            .enumerate()
            .map(|(i, r)| self.gamma.powi((h - 1 - i) as i32) * r)
            .sum()
    }

    /// Labels one pair, or `None` when the teacher skips it (or drops a tie).
    pub fn label<R: Rng + ?Sized>(
        &self,
        a: Segment,
        b: Segment,
        rng: &mut R,
    ) -> Option<LabeledPair> {
        let (ra, rb) = (self.teacher_return(&a), self.teacher_return(&b));
        if let Some(t) = self.skip_threshold
            && ra < t
            && rb < t
        {
            return None;
        }
        let tie = ra == rb;
        let equal = self.equal_threshold.is_some_and(|t| (ra - rb).abs() < t);
        let true_label = if tie && !equal {
            match self.ties {
                TieRule::FirstPreferred => 1.0,
                TieRule::Drop => return None,
                TieRule::Half => 0.5,
            }
        } else if equal {
            0.5
        } else {
            match self.beta {
                None => f64::from(u8::from(ra > rb)),
                Some(beta) => {
                    // P(A ≻ B) = σ(β (R_A − R_B)), sampled.
                    let p = 1.0 / (1.0 + (-beta * (ra - rb)).exp());
                    f64::from(u8::from(rng.random::<f64>() < p))
                }
            }
        };
        // Corruption: swap with probability ε. Swapping 0.5/0.5 or a first-preferred tie (two
        // equal entries in the authors' code) changes nothing.
        // One draw per labelled pair whatever ε is, so that cells sharing a teacher stream
        // (common random numbers) flip nested sets of pairs as ε grows.
        let swap = rng.random::<f64>() < self.flip_prob;
        let immune = tie || true_label == 0.5;
        let label = if swap && !immune {
            1.0 - true_label
        } else {
            true_label
        };
        Some(LabeledPair {
            a,
            b,
            true_label,
            label,
            tie,
            flipped: label != true_label,
        })
    }
}

/// How far the delivered labels are from a perfect teacher's (the undiscounted true returns
/// compared, no noise): over the pairs whose true returns differ, the mean of |label −
/// perfect label|, so a wrong label counts 1 and a 0.5 "equal" label counts ½. Under flips
/// alone this is the effective flip rate; under B-Pref's teachers it is their ε-equivalent
/// (NaN when every pair's true returns are equal).
pub fn label_error(pairs: &[LabeledPair]) -> f64 {
    let untied: Vec<f64> = pairs
        .iter()
        .filter(|p| p.a.ret() != p.b.ret())
        .map(|p| (p.label - f64::from(u8::from(p.a.ret() > p.b.ret()))).abs())
        .collect();
    if untied.is_empty() {
        return f64::NAN;
    }
    untied.iter().sum::<f64>() / untied.len() as f64
}

/// The fraction of informative (non-tie, not 0.5) labels whose delivered label differs from
/// the true one: the corruption the learner actually faced.
pub fn effective_flip_rate(pairs: &[LabeledPair]) -> f64 {
    let informative: Vec<&LabeledPair> = pairs
        .iter()
        .filter(|p| !p.tie && p.true_label != 0.5)
        .collect();
    if informative.is_empty() {
        return 0.0;
    }
    informative.iter().filter(|p| p.flipped).count() as f64 / informative.len() as f64
}
