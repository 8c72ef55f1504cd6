//! An offline campaign as a study's teacher (`[teacher] kind = "campaign"`, docs/labeling.md):
//! the labelled pairs of a pairs file (`pbrl pairs`) and a labels file (`pbrl label --pairs`),
//! the same pairs whatever the agent does, split evenly over the outer iterations in the pairs
//! file's order. Below `config` (which checks a campaign when a study loads) and `cell` (whose
//! rounds train on it); it reads nothing of either.

use crate::task::TeacherSpec;
use anyhow::{Context, Result, bail};
use pbrl_label::pairs::SegmentRecord;
use pbrl_results::labels::{LabelRecord, Preference, read_labels};
use pbrl_reward::{LabeledPair, Segment, TieRule};
use std::collections::HashMap;

/// A person's preference as a label, "equally good" under the tie rule `ties`; `None` where
/// the pair is dropped.
fn label_of(p: Preference, ties: TieRule) -> Option<f64> {
    match p {
        Preference::A => Some(1.0),
        Preference::B => Some(0.0),
        Preference::Equal => match ties {
            TieRule::Drop => None,
            TieRule::Half => Some(0.5),
            TieRule::FirstPreferred => Some(1.0),
        },
    }
}

/// Segments `a` and `b` labelled by a person's `preference` (none: "can't tell"), with the
/// true-reward teacher's `synthetic` label beside it; `None` where either label is dropped
/// under `ties`. What a human, replayed or campaign teacher's round trains on.
pub(crate) fn person_labelled(
    a: Segment,
    b: Segment,
    preference: Option<Preference>,
    synthetic: Preference,
    ties: TieRule,
) -> Option<LabeledPair> {
    let label = preference.and_then(|c| label_of(c, ties))?;
    let true_label = label_of(synthetic, ties)?;
    Some(LabeledPair {
        a,
        b,
        true_label,
        label,
        tie: synthetic == Preference::Equal,
        flipped: label != true_label && label != 0.5 && true_label != 0.5,
    })
}

/// A recorded segment as the reward model takes it; `None` where the record lacks its
/// observations and actions.
fn segment_of(r: &SegmentRecord) -> Option<Segment> {
    if !r.learnable() {
        return None;
    }
    let (last, obs) = r.obs.split_last()?;
    Some(Segment {
        obs: obs.to_vec(),
        actions: r.actions.clone(),
        rewards: r.rewards.clone(),
        final_obs: last.clone(),
        ended: r.ended,
        states: r.states.clone(),
    })
}

/// The labelled pairs of a campaign teacher (`[teacher] kind = "campaign"`): the pairs of its
/// pairs file that its annotator labelled, in the file's order, each with the annotator's label
/// ("can't tell" drops a pair, "equally good" is a tie under `ties`) and the true-reward
/// teacher's recorded beside it. An error names the file and the pair: a pair of another task
/// than `env_id`, one recorded without observations and actions or with a segment longer than
/// the task's `segment_len`, a label of another pair than the file's, or no label at all.
pub fn campaign_pairs(
    t: &TeacherSpec,
    env_id: &str,
    segment_len: usize,
    ties: TieRule,
) -> Result<Vec<LabeledPair>> {
    let pairs_path = t
        .pairs
        .as_deref()
        .context("a campaign needs its pairs file")?;
    let labels_path = t
        .labels
        .as_deref()
        .context("a campaign needs its labels file")?;
    let annotator = t
        .annotator
        .as_deref()
        .context("a campaign needs its annotator")?;
    let pairs = pbrl_label::pairs::read_pairs(pairs_path)?;
    let mut got: HashMap<String, LabelRecord> = read_labels(labels_path)?
        .into_iter()
        .filter(|l| l.annotator == annotator)
        .map(|l| (l.pair.clone(), l))
        .collect();
    let mut out = Vec::new();
    let mut labelled = 0;
    for p in pairs {
        if p.env_id != env_id {
            bail!(
                "{}: pair {:?} is of {}; this study's task is {env_id}",
                pairs_path.display(),
                p.id,
                p.env_id
            );
        }
        let (Some(a), Some(b)) = (segment_of(&p.a), segment_of(&p.b)) else {
            bail!(
                "{}: pair {:?} was recorded without its observations and actions (a pairs file \
                 from `pbrl pairs` has them); a reward model cannot learn from it",
                pairs_path.display(),
                p.id
            );
        };
        if let Some(long) = [&a, &b].into_iter().find(|s| s.len() > segment_len) {
            bail!(
                "{}: pair {:?} has a segment of {} steps; the task's segment_len is {segment_len} \
                 (record the pairs with `pbrl pairs --len {segment_len}`)",
                pairs_path.display(),
                p.id,
                long.len()
            );
        }
        let Some(l) = got.remove(&p.id) else {
            continue;
        };
        labelled += 1;
        if l.synthetic != p.synthetic {
            bail!(
                "{}: pair {:?} was labelled as a pair whose true-reward label is {:?}; {}'s pair                  {:?} has {:?}: the labels are of other pairs",
                labels_path.display(),
                p.id,
                l.synthetic,
                pairs_path.display(),
                p.id,
                p.synthetic
            );
        }
        out.extend(person_labelled(a, b, l.preference, p.synthetic, ties));
    }
    if let Some(id) = got.keys().min() {
        bail!(
            "{}: {annotator:?} labelled pair {id:?}, which {} does not hold: the labels are of \
             another campaign",
            labels_path.display(),
            pairs_path.display()
        );
    }
    if labelled == 0 {
        bail!(
            "{}: no label by {annotator:?} of a pair of {} (label them with `pbrl label --pairs \
             {} --labels {} --annotator {annotator}`)",
            labels_path.display(),
            pairs_path.display(),
            pairs_path.display(),
            labels_path.display()
        );
    }
    Ok(out)
}

/// Which of `n` campaign pairs outer iteration `d` of `rounds` trains on: an even split in
/// order, `[d·n/D, (d+1)·n/D)`.
pub fn campaign_share(n: usize, d: usize, rounds: usize) -> std::ops::Range<usize> {
    d * n / rounds..(d + 1) * n / rounds
}
