//! A person as the teacher of a preference round (`[teacher] kind = "human"` or `"replay"`,
//! docs/labeling.md): the round's pairs are written into the cell's directory as
//! `pairs-D.jsonl` (ids `D-K`), the round waits until the annotator has labelled every one of
//! them through `pbrl label CELL_DIR` (their labels in `labels.jsonl`, which outlives an
//! interrupted run), and the reward model trains on what they chose. `replay` reads the same
//! pairs' labels from a file recorded earlier (the cell's streams draw the same pairs again).
//! (`campaign`, an offline campaign's labelled pairs, is [`crate::campaign`].)

use crate::campaign::person_labelled;
use crate::cell_learner::Progress;
use crate::config::CellSpec;
use crate::task::TeacherKind;
use anyhow::{Context, Result, bail};
use pbrl_label::pairs::{PairRecord, SegmentRecord, write_pairs};
use pbrl_results::labels::{LabelRecord, Preference, read_labels};
use pbrl_reward::{LabeledPair, Segment, TeacherConfig};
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
            unreachable!("the synthetic teacher labels in cell.rs, a campaign's in crate::campaign")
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
        out.extend(person_labelled(a, b, l.preference, s, ties));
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
