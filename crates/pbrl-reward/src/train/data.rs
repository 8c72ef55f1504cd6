//! What the training side sees of a call's pairs, and how it divides them.
//!
//! [`Delivered`] is a labelled pair as the learner receives it: the two segments' observations
//! and actions and the delivered label, and nothing else. It carries no true reward, no true
//! label and no flip, so the training side (the data, the epoch loop, the label filters)
//! cannot read them; only [`super::metrics`] does.

use super::TrainError;
use crate::model::ActionEncoding;
use crate::segment::Segment;
use crate::teacher::LabeledPair;
use pbrl_envs::Action;
use rand::RngExt;
use rand::rngs::StdRng;

/// One segment as the model reads it: its steps and the observation it ended on.
#[derive(Debug, Clone, Copy)]
pub struct Steps<'a> {
    pub obs: &'a [Vec<f64>],
    pub actions: &'a [Action],
    pub final_obs: &'a [f64],
}

impl<'a> Steps<'a> {
    pub fn of(s: &'a Segment) -> Self {
        Steps {
            obs: &s.obs,
            actions: &s.actions,
            final_obs: &s.final_obs,
        }
    }

    pub fn len(&self) -> usize {
        self.actions.len()
    }

    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }
}

/// A pair as delivered to the learner: two segments and the label P(A preferred).
#[derive(Debug, Clone, Copy)]
pub struct Delivered<'a> {
    pub a: Steps<'a>,
    pub b: Steps<'a>,
    pub label: f64,
}

impl<'a> Delivered<'a> {
    /// What the learner receives of `p`.
    pub fn of(p: &'a LabeledPair) -> Self {
        Delivered {
            a: Steps::of(&p.a),
            b: Steps::of(&p.b),
            label: p.label,
        }
    }

    /// An unlabelled candidate pair (label 0), for scoring.
    pub fn candidate(a: &'a Segment, b: &'a Segment) -> Self {
        Delivered {
            a: Steps::of(a),
            b: Steps::of(b),
            label: 0.0,
        }
    }
}

/// How segments become the model's input rows.
#[derive(Debug, Clone, Copy)]
pub struct Encoder {
    pub encoding: ActionEncoding,
    pub obs_dim: usize,
    /// Every segment is padded to this length.
    pub segment_len: usize,
}

/// The encoded rows of a set of pairs: `[pairs, 2, segment_len]` rows of inputs, the masks of
/// the real rows, and the delivered labels.
#[derive(Debug, Clone, Default)]
pub struct Encoded {
    pub inputs: Vec<f32>,
    pub mask: Vec<f32>,
    pub labels: Vec<f32>,
}

impl Encoder {
    pub fn input_dim(&self) -> usize {
        self.obs_dim + self.encoding.width()
    }

    /// The model's input row for (obs, action).
    pub fn row(&self, obs: &[f64], action: Option<&Action>, out: &mut Vec<f32>) {
        out.extend(obs.iter().map(|&x| x as f32));
        self.encoding.push(action, out);
    }

    /// The rows of `pairs` with the paper's padding: after a segment's steps, its final
    /// observation with a padded action, then zero observations with padded actions.
    pub fn encode(&self, pairs: &[Delivered]) -> Result<Encoded, TrainError> {
        let l = self.segment_len;
        let mut e = Encoded {
            inputs: Vec::with_capacity(pairs.len() * 2 * l * self.input_dim()),
            mask: Vec::with_capacity(pairs.len() * 2 * l),
            labels: Vec::with_capacity(pairs.len()),
        };
        for p in pairs {
            for s in [&p.a, &p.b] {
                if s.len() > l {
                    return Err(TrainError::SegmentTooLong {
                        len: s.len(),
                        max: l,
                    });
                }
                for t in 0..l {
                    if t < s.len() {
                        self.row(&s.obs[t], Some(&s.actions[t]), &mut e.inputs);
                    } else if t == s.len() {
                        self.row(s.final_obs, None, &mut e.inputs);
                    } else {
                        self.row(&vec![0.0; self.obs_dim], None, &mut e.inputs);
                    }
                    e.mask.push(f32::from(u8::from(t < s.len())));
                }
            }
            e.labels.push(p.label as f32);
        }
        Ok(e)
    }

    /// The input rows and padding masks of the encoded pairs `idx`, in order.
    pub fn gather(&self, e: &Encoded, idx: &[usize]) -> (Vec<f32>, Vec<f32>) {
        let (l, d) = (self.segment_len, self.input_dim());
        let rows = 2 * l;
        let mut x = Vec::with_capacity(idx.len() * rows * d);
        let mut m = Vec::with_capacity(idx.len() * rows);
        for &i in idx {
            x.extend_from_slice(&e.inputs[i * rows * d..(i + 1) * rows * d]);
            m.extend_from_slice(&e.mask[i * rows..(i + 1) * rows]);
        }
        (x, m)
    }
}

/// A call's random split: training and validation pairs (indices into the call's pairs).
#[derive(Debug, Clone)]
pub struct Split {
    pub train: Vec<usize>,
    pub val: Vec<usize>,
}

impl Split {
    /// `n` pairs shuffled, the last `round(n · val_fraction)` (at most `n − 1`) held out.
    pub fn draw(n: usize, val_fraction: f64, rng: &mut StdRng) -> Self {
        let mut order: Vec<usize> = (0..n).collect();
        shuffle(&mut order, rng);
        let n_val = ((n as f64) * val_fraction).round() as usize;
        let n_val = n_val.min(n - 1);
        let (train, val) = order.split_at(n - n_val);
        Split {
            train: train.to_vec(),
            val: val.to_vec(),
        }
    }

    /// Each of `members` members' pairs: the training split, or (`bootstrap`) a draw of its
    /// size with replacement from it per member.
    pub fn member_sets(
        &self,
        members: usize,
        bootstrap: bool,
        rng: &mut StdRng,
    ) -> Vec<Vec<usize>> {
        (0..members)
            .map(|_| {
                if bootstrap {
                    (0..self.train.len())
                        .map(|_| self.train[rng.random_range(0..self.train.len())])
                        .collect()
                } else {
                    self.train.clone()
                }
            })
            .collect()
    }
}

/// Fisher–Yates, as `np.random.shuffle`.
pub fn shuffle(v: &mut [usize], rng: &mut StdRng) {
    for i in (1..v.len()).rev() {
        let j = rng.random_range(0..=i);
        v.swap(i, j);
    }
}
