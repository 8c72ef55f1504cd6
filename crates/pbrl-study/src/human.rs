//! A person as the teacher of a preference round (`[teacher] kind = "human"` or `"replay"`,
//! docs/labeling.md): the round's pairs are written into the cell's directory as
//! `pairs-D.jsonl` (ids `D-K`), the round waits until the annotator has labelled every one of
//! them through `pbrl label CELL_DIR` (their labels in `labels.jsonl`, which outlives an
//! interrupted run), and the reward model trains on what they chose. `replay` reads the same
//! pairs' labels from a file recorded earlier (the cell's streams draw the same pairs again).
//! `campaign` trains on an offline campaign's labelled pairs (`pbrl pairs`, then `pbrl label
//! --pairs`), the same pairs whatever the agent does: they are split evenly over the outer
//! iterations in the pairs file's order.

use crate::cell_learner::Progress;
use crate::config::CellSpec;
use crate::task::TeacherKind;
use anyhow::{Context, Result, bail};
use pbrl_label::pairs::{PairRecord, SegmentRecord, write_pairs};
use pbrl_results::labels::{LabelRecord, Preference, read_labels};
use pbrl_reward::{LabeledPair, Segment, TeacherConfig, TieRule};
use std::collections::HashMap;
use std::path::Path;
use std::time::Duration;

/// The labels file of a human teacher's cell.
pub const LABELS: &str = "labels.jsonl";

/// The pairs file of outer iteration `d`.
pub fn pairs_file(d: usize) -> String {
    format!("pairs-{d}.jsonl")
}

/// How often a waiting round looks for new labels.
const POLL: Duration = Duration::from_millis(500);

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

/// The labelled pairs of outer iteration `d`'s `candidates` (reset seeds `seeds`), as the
/// cell's annotator labelled them. `teacher` gives the true returns (and the tie rule) that
/// each label is held against; "can't tell" drops a pair, "equally good" is a tie.
pub fn labels_of(
    spec: &CellSpec,
    d: usize,
    candidates: Vec<(Segment, Segment)>,
    seeds: &[u64],
    teacher: &TeacherConfig,
    dir: Option<&Path>,
    progress: &mut dyn Progress,
) -> Result<Vec<LabeledPair>> {
    let t = &spec.teacher;
    let annotator = t
        .annotator
        .as_deref()
        .context("a human or replayed teacher needs its annotator")?;
    let ids: Vec<String> = (0..candidates.len()).map(|k| format!("{d}-{k}")).collect();
    let synthetic: Vec<Preference> = candidates
        .iter()
        .map(|(a, b)| Preference::of_returns(teacher.teacher_return(a), teacher.teacher_return(b)))
        .collect();
    let labels_path = match t.kind {
        TeacherKind::Synthetic | TeacherKind::Campaign => {
            unreachable!("the synthetic teacher labels in cell.rs, a campaign's in cell.rs")
        }
        TeacherKind::Replay => t.labels.clone().context("replay needs its labels file")?,
        TeacherKind::Human => {
            let dir = dir.context(
                "a human teacher's cell runs in its results directory (`pbrl sweep` or `pbrl \
                 cell`), where its pairs and labels are kept",
            )?;
            let records: Vec<PairRecord> = candidates
                .iter()
                .zip(&ids)
                .zip(seeds)
                .zip(&synthetic)
                .map(|((((a, b), id), &seed), &s)| PairRecord {
                    id: id.clone(),
                    env_id: spec.task.env_id.clone(),
                    seed,
                    a: record_of(a, teacher),
                    b: record_of(b, teacher),
                    synthetic: s,
                })
                .collect();
            write_pairs(&dir.join(pairs_file(d)), &records)?;
            dir.join(LABELS)
        }
    };
    let mine = |all: Vec<LabelRecord>| -> HashMap<String, LabelRecord> {
        all.into_iter()
            .filter(|l| l.annotator == annotator)
            .map(|l| (l.pair.clone(), l))
            .collect()
    };
    let got = loop {
        let got = mine(read_labels(&labels_path)?);
        let missing = ids.iter().filter(|id| !got.contains_key(*id)).count();
        if missing == 0 {
            break got;
        }
        if t.kind == TeacherKind::Replay {
            let id = ids
                .iter()
                .find(|id| !got.contains_key(*id))
                .expect("missing");
            bail!(
                "{}: no label by {annotator:?} of pair {id:?} (outer iteration {}); replay the \
                 labels of this study's own cells",
                labels_path.display(),
                d + 1
            );
        }
        progress.phase(&format!(
            "outer {}/{}: {missing} of {} pairs await {annotator}'s labels: pbrl label {} \
             --annotator {annotator}",
            d + 1,
            spec.task.outer_iterations,
            ids.len(),
            labels_path.parent().unwrap_or(Path::new(".")).display(),
        ));
        std::thread::sleep(POLL);
    };
    let ties = spec.quirks.ties;
    let mut out = Vec::new();
    for (((a, b), id), s) in candidates.into_iter().zip(&ids).zip(synthetic) {
        let l = &got[id];
        if l.synthetic != s {
            bail!(
                "{}: pair {id:?} was labelled as a pair whose true-reward label is {:?}; this \
                 cell's pair {id:?} has {s:?}: the labels are of other pairs",
                labels_path.display(),
                l.synthetic
            );
        }
        let (Some(label), Some(true_label)) = (
            l.preference.and_then(|p| label_of(p, ties)),
            label_of(s, ties),
        ) else {
            continue;
        };
        out.push(LabeledPair {
            a,
            b,
            true_label,
            label,
            tie: s == Preference::Equal,
            flipped: label != true_label && label != 0.5 && true_label != 0.5,
        });
    }
    Ok(out)
}

/// A segment as a pairs file records it: everything the page draws and a reward model learns
/// from, its return the teacher's.
fn record_of(s: &Segment, teacher: &TeacherConfig) -> SegmentRecord {
    let mut obs = s.obs.clone();
    obs.push(s.final_obs.clone());
    SegmentRecord {
        states: s.states.clone(),
        ret: teacher.teacher_return(s),
        actions: s.actions.clone(),
        obs,
        rewards: s.rewards.clone(),
        ended: s.ended,
    }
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
    t: &crate::task::TeacherSpec,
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
        let (Some(label), Some(true_label)) = (
            l.preference.and_then(|c| label_of(c, ties)),
            label_of(p.synthetic, ties),
        ) else {
            continue;
        };
        out.push(LabeledPair {
            a,
            b,
            true_label,
            label,
            tie: p.synthetic == Preference::Equal,
            flipped: label != true_label && label != 0.5 && true_label != 0.5,
        });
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
