//! Algorithm 1 of the paper as the authors ran it (docs/protocol.md §2), for one cell
//! (task, seed, ε, learner), written once for every learner: D outer iterations of (collect
//! pairs → label → corrupt → train the reward model → train the agent on r̂, evaluated as it
//! goes), plus, when asked (the ε = 0 cell), the learner's task-reward baseline.
//!
//! What differs between learners (how the agent acts, trains for an outer iteration,
//! evaluates, when its baseline trains, what it records) is behind [`CellLearner`]; the
//! learners are in [`crate::learners`], chosen by the cell's configuration in
//! [`crate::learners::of`].
//!
//! Quirks 1–4 and 6 of the protocol (docs/protocol.md §6) are switches
//! ([`crate::task::Quirks`]); quirk 5 (accuracy against the corrupted labels only) is not a run
//! switch: every cell records the accuracy against both the delivered and the true labels, and
//! the correlation of r̂ with the true reward.

use crate::cell_learner::{Carry, CellLearner, Evaluation, LearnerOutput, Progress};
use crate::config::{CellReward, CellSpec};
use crate::learners;
use crate::streams::{Agent, CellStreams, Purpose};
use anyhow::Result;
use pbrl_envs::{Action, Space};
use pbrl_learner::RewardSource;
use pbrl_results::{OuterCsvRow, PhaseTimes};
use pbrl_reward::model::ActionEncoding;
use pbrl_reward::{
    LabeledPair, OutputScale, RewardTrainer, Segment, TeacherConfig, TrainConfig, TrainReport,
    collect_pair, episode_window,
};
use rand::RngExt;
use rand::rngs::StdRng;
use serde::Serialize;
use std::time::Instant;

/// One outer iteration's preference data and reward-model training.
#[derive(Debug, Clone, Serialize)]
pub struct OuterRow {
    pub outer: usize,
    /// Pairs collected.
    pub collected: usize,
    /// Pairs the teacher labelled (a teacher may drop ties or skip queries).
    pub pairs: usize,
    /// Collected pairs whose (myopic) true returns are equal.
    pub ties: usize,
    pub report: TrainReport,
    /// Environment steps of the collected segments.
    pub collect_steps: usize,
    pub collect_secs: f64,
    pub train_secs: f64,
    /// With `normalize_reward`: the mean and standard deviation of r̂, after this round's
    /// training, over the transitions of the round's labelled pairs.
    pub reward_moments: Option<(f64, f64)>,
    /// Under one of B-Pref's teachers: the round's labels' distance from a perfect teacher's
    /// (`pbrl_reward::label_error`).
    pub label_error: Option<f64>,
}

/// A finished cell: the learner's records, with the PbRL agent's times including the
/// preference rounds', and the rounds themselves.
#[derive(Debug, Clone)]
pub struct CellResult {
    pub learner: LearnerOutput,
    pub outer: Vec<OuterRow>,
}

impl CellResult {
    /// The evaluations of `agent`, in order.
    pub fn evals_of<'a>(&'a self, agent: &'a str) -> impl Iterator<Item = &'a Evaluation> + 'a {
        self.learner.evals.iter().filter(move |e| e.agent == agent)
    }
}

/// The teacher of a cell and its reward training (the task's, with the padding length, the
/// padding switch of §6.2 and the study's loss).
fn teacher_and_training(spec: &CellSpec) -> Result<(TeacherConfig, TrainConfig)> {
    let teacher = spec.teacher.config(spec.epsilon, spec.quirks.ties);
    teacher.validate()?;
    let train = TrainConfig {
        mask_padding: spec.quirks.mask_padding,
        segment_len: spec.task.segment_len,
        ..spec.task.reward_train.clone()
    };
    Ok((teacher, train))
}

/// The generators of the preference rounds.
struct PairRngs {
    pairs: StdRng,
    teacher: StdRng,
    actions: StdRng,
    /// Where each segment's window starts (`segment_windows`).
    windows: StdRng,
}

impl PairRngs {
    fn of(streams: &CellStreams) -> Self {
        PairRngs {
            pairs: streams.rng(Agent::Pbrl, Purpose::PairSeeds),
            teacher: streams.rng(Agent::Pbrl, Purpose::Teacher),
            actions: streams.rng(Agent::Pbrl, Purpose::PairActions),
            windows: streams.rng(Agent::Pbrl, Purpose::SegmentWindows),
        }
    }
}

/// Step 1 of Algorithm 1 for outer iteration `d`: the candidate pairs, each from a fresh
/// environment and a random reset seed, acted at random in the first outer iteration and by the
/// learner's agent afterwards (`pool` × the pairs with informative queries).
fn collect_candidates(
    spec: &CellSpec,
    d: usize,
    rngs: &mut PairRngs,
    learner: &mut dyn CellLearner,
    space: &Space,
) -> Vec<(u64, (Segment, Segment))> {
    let task = &spec.task;
    let mut candidates = Vec::with_capacity(task.pairs * spec.method.queries.pool());
    for _ in 0..task.pairs * spec.method.queries.pool() {
        let reset_seed = rngs.pairs.random_range(0..=65534u64);
        let mut env = learner.pair_env();
        let actions = &mut rngs.actions;
        let mut policy = |obs: &[f64]| -> Action {
            if d == 0 {
                space.sample(actions)
            } else {
                learner.pair_action(obs, actions)
            }
        };
        if spec.quirks.segment_windows {
            // Two windows from two episodes of the same start state, each drawn uniformly.
            let starts = &mut rngs.windows;
            let mut start = |n: usize| starts.random_range(0..n);
            let len = task.segment_len;
            let a = episode_window(&mut *env, reset_seed, len, &mut policy, &mut start);
            let b = episode_window(&mut *env, reset_seed, len, &mut policy, &mut start);
            candidates.push((reset_seed, (a, b)));
        } else {
            candidates.push((
                reset_seed,
                collect_pair(&mut *env, reset_seed, task.segment_len, &mut policy),
            ));
        }
    }
    candidates
}

/// Steps 1–4 of Algorithm 1 for outer iteration `d`: `task.pairs` pairs from fresh
/// environments and random reset seeds, acted at random in the first outer iteration and by
/// the learner's agent afterwards, labelled and corrupted by `teacher`, then one reward-model
/// training call. Records the phases' wall time. With informative queries
/// ([`CellSpec::queries`]) `pool` × the pairs are collected and the reward model's ensemble
/// picks the `task.pairs` the teacher labels. A campaign teacher's round collects nothing: it
/// trains on its share of the campaign's labelled pairs ([`crate::campaign::campaign_share`]).
#[allow(clippy::too_many_arguments)]
fn preference_round(
    spec: &CellSpec,
    d: usize,
    teacher: &TeacherConfig,
    trainer: &mut RewardTrainer,
    rngs: &mut PairRngs,
    learner: &mut dyn CellLearner,
    space: &Space,
    times: &mut PhaseTimes,
    archive: &mut Vec<LabeledPair>,
    dir: Option<&std::path::Path>,
    progress: &mut dyn Progress,
) -> Result<OuterRow> {
    let task = &spec.task;
    let d_total = task.outer_iterations;
    let t = Instant::now();
    let (collected, ties, collect_steps, pairs) =
        if spec.teacher.kind == crate::task::TeacherKind::Campaign {
            progress.phase(&format!(
                "outer {}/{d_total}: reading the campaign's labelled pairs",
                d + 1
            ));
            let mut all = crate::campaign::campaign_pairs(
                &spec.teacher,
                &task.env_id,
                task.segment_len,
                spec.quirks.ties,
            )?;
            let share = crate::campaign::campaign_share(all.len(), d, d_total);
            let pairs: Vec<LabeledPair> = all.drain(share).collect();
            let ties = pairs.iter().filter(|p| p.tie).count();
            (pairs.len(), ties, 0, pairs)
        } else {
            collect_and_label(
                spec, d, teacher, trainer, rngs, learner, space, dir, progress,
            )?
        };
    let collect_secs = t.elapsed().as_secs_f64();
    progress.phase(&format!(
        "outer {}/{d_total}: training the reward model",
        d + 1
    ));
    let t = Instant::now();
    // With `accumulate_labels` the model trains on every label so far, this round's last.
    let labelled = pairs.len();
    let label_error = (spec.teacher.kind.is_synthetic() && teacher.is_bpref())
        .then(|| pbrl_reward::label_error(&pairs));
    let pairs = if spec.quirks.accumulate_labels {
        archive.extend(pairs);
        archive.as_slice()
    } else {
        pairs.as_slice()
    };
    // A teacher may label none of the pairs (under the clean tie rule every Acrobot pair is a
    // tie, dropped): the reward model then stays as it was this outer iteration.
    let report = if pairs.is_empty() {
        progress.phase(&format!(
            "outer {}/{d_total}: no labelled pair; the reward model is not trained",
            d + 1
        ));
        trainer.untrained_report()
    } else {
        trainer.train(pairs)?
    };
    let train_secs = t.elapsed().as_secs_f64();
    times.pair_collection += collect_secs;
    times.reward_training += train_secs;
    let reward_moments = if spec.quirks.normalize_reward {
        moments(trainer, &pairs[pairs.len() - labelled..])
    } else {
        None
    };
    Ok(OuterRow {
        outer: d,
        collected,
        pairs: labelled,
        ties,
        report,
        collect_steps,
        collect_secs,
        train_secs,
        reward_moments,
        label_error,
    })
}

/// Steps 1–3 of Algorithm 1 for outer iteration `d` from a teacher that labels the round's own
/// pairs (the synthetic teacher, a person, a replay): the pairs collected (and ranked, with
/// informative queries), then labelled; with the pairs collected, the ties among them and the
/// environment steps of their segments.
#[allow(clippy::too_many_arguments)]
fn collect_and_label(
    spec: &CellSpec,
    d: usize,
    teacher: &TeacherConfig,
    trainer: &mut RewardTrainer,
    rngs: &mut PairRngs,
    learner: &mut dyn CellLearner,
    space: &Space,
    dir: Option<&std::path::Path>,
    progress: &mut dyn Progress,
) -> Result<(usize, usize, usize, Vec<LabeledPair>)> {
    let task = &spec.task;
    let d_total = task.outer_iterations;
    progress.phase(&format!(
        "outer {}/{d_total}: collecting {} pairs",
        d + 1,
        task.pairs
    ));
    let mut pairs = Vec::with_capacity(task.pairs);
    let mut ties = 0;
    let collected = collect_candidates(spec, d, rngs, learner, space);
    let collect_steps = collected.iter().map(|(_, (a, b))| a.len() + b.len()).sum();
    let (mut seeds, mut candidates): (Vec<u64>, Vec<(Segment, Segment)>) =
        collected.into_iter().unzip();
    if !spec.method.queries.is_uniform() {
        let probs = trainer.preferences(&candidates)?;
        let chosen = spec.method.queries.select(&probs, task.pairs);
        let keep: std::collections::BTreeSet<usize> = chosen.into_iter().collect();
        (seeds, candidates) = seeds
            .into_iter()
            .zip(candidates)
            .enumerate()
            .filter(|(j, _)| keep.contains(j))
            .map(|(_, c)| c)
            .unzip();
    }
    for (a, b) in &candidates {
        // Counted among the queried pairs, so that ties a teacher drops are counted too.
        ties += usize::from(teacher.teacher_return(a) == teacher.teacher_return(b));
    }
    if spec.teacher.kind.is_synthetic() {
        for (a, b) in candidates {
            if let Some(p) = teacher.label(a, b, &mut rngs.teacher) {
                pairs.push(p);
            }
        }
    } else {
        pairs = crate::human::labels_of(spec, d, candidates, &seeds, teacher, dir, progress)?;
    }
    Ok((task.pairs, ties, collect_steps, pairs))
}

/// The mean and (population) standard deviation of r̂ over the transitions of `pairs`; `None`
/// without any.
fn moments(trainer: &RewardTrainer, pairs: &[LabeledPair]) -> Option<(f64, f64)> {
    let (mut obs, mut actions) = (Vec::new(), Vec::new());
    for seg in pairs.iter().flat_map(|p| [&p.a, &p.b]) {
        for (o, a) in seg.obs.iter().zip(&seg.actions) {
            obs.extend(o.iter().map(|&x| x as f32));
            actions.push(a.clone());
        }
    }
    if actions.is_empty() {
        return None;
    }
    let r: Vec<f64> = trainer
        .reward(&obs, &actions)
        .into_iter()
        .map(f64::from)
        .collect();
    let n = r.len() as f64;
    let mean = r.iter().sum::<f64>() / n;
    let var = r.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
    Some((mean, var.sqrt()))
}

/// `r` standardised by `moments` (a zero spread only centres it).
fn standardize(r: Vec<f32>, moments: Option<(f64, f64)>) -> Vec<f32> {
    match moments {
        None => r,
        Some((mean, sd)) => {
            let sd = if sd > 0.0 { sd } else { 1.0 };
            r.into_iter()
                .map(|x| ((f64::from(x) - mean) / sd) as f32)
                .collect()
        }
    }
}

/// What [`setup`] makes of a cell.
type Setup<'a> = (
    TeacherConfig,
    Box<dyn CellLearner + 'a>,
    Space,
    RewardTrainer,
);

/// A cell's teacher, learner (given the previous cell's `carry` under §6.6), action space and
/// reward model as initialised from its streams.
fn setup<'a>(
    spec: &'a CellSpec,
    carry: Option<&Carry>,
    streams: &'a CellStreams,
    device: &burn::tensor::Device,
) -> Result<Setup<'a>> {
    let (teacher, train_cfg) = teacher_and_training(spec)?;
    let learner = learners::of(spec, carry, streams, device)?;
    let probe = learner.pair_env();
    let space = probe.action_space().clone();
    let trainer = RewardTrainer::new(
        &spec.task.reward_model,
        train_cfg,
        &spec.method,
        probe.observation_space().flat_dim(),
        ActionEncoding::from_space(&space),
        device,
        streams.rng(Agent::Pbrl, Purpose::RewardModel),
    )?;
    Ok((teacher, learner, space, trainer))
}

/// What the reward model of `spec`'s cell pays per step, before any training and after its
/// first preference round, on the transitions of that round's pairs (the initial, random
/// policy's): the same model, streams and pairs as the cell's, no agent trained. A diagnostic
/// (`pbrl probe-reward`): how much the scaled r̂ varies over the states the agent starts from,
/// which is what PPO follows before a task's reward signal shows. Beside the two reward
/// vectors, a flag per transition: whether it is one of the last [`NEAR_END`] steps of a
/// segment in which the episode ended.
pub fn probe_first_round(
    spec: &CellSpec,
    device: &burn::tensor::Device,
) -> Result<(Vec<f32>, Vec<f32>, Vec<bool>)> {
    let streams = spec.streams();
    let (teacher, mut learner, space, mut trainer) = setup(spec, None, &streams, device)?;
    // The round's candidate pairs, collected from fresh copies of the streams the round itself
    // then draws from again (so the same pairs).
    let (mut obs, mut actions, mut near_end) = (Vec::new(), Vec::new(), Vec::new());
    let candidates =
        collect_candidates(spec, 0, &mut PairRngs::of(&streams), &mut *learner, &space);
    for seg in candidates.into_iter().flat_map(|(_, (a, b))| [a, b]) {
        let len = seg.len();
        for (t, (o, act)) in seg.obs.iter().zip(seg.actions).enumerate() {
            obs.extend(o.iter().map(|&x| x as f32));
            actions.push(act);
            near_end.push(seg.ended && t + NEAR_END >= len);
        }
    }
    let before = trainer.reward(&obs, &actions);
    let mut rngs = PairRngs::of(&streams);
    let mut times = PhaseTimes::default();
    preference_round(
        spec,
        0,
        &teacher,
        &mut trainer,
        &mut rngs,
        &mut *learner,
        &space,
        &mut times,
        &mut Vec::new(),
        None,
        &mut |_: &str| {},
    )?;
    Ok((before, trainer.reward(&obs, &actions), near_end))
}

pub(crate) fn csv_bytes<T: Serialize>(rows: &[T]) -> Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in rows {
        w.serialize(r)?;
    }
    Ok(w.into_inner().map_err(|e| e.into_error())?)
}

/// The rows of `outer.csv`.
pub fn outer_rows(outer: &[OuterRow]) -> Vec<OuterCsvRow> {
    outer
        .iter()
        .map(|o| {
            let last = o.report.epochs.last();
            OuterCsvRow {
                outer: o.outer,
                collected: o.collected,
                pairs: o.pairs,
                ties: o.ties,
                train_pairs: o.report.train_pairs,
                val_pairs: o.report.val_pairs,
                final_loss: last.map_or(f64::NAN, |e| e.loss),
                final_train_accuracy: last.and_then(|e| e.train_accuracy).unwrap_or(f64::NAN),
                best_val_accuracy: o.report.best_val_accuracy,
                val_accuracy_true: o.report.val_accuracy_true,
                paper_val_accuracy: o.report.best_val_accuracy_batch_mean,
                paper_val_accuracy_true: o.report.val_accuracy_batch_mean_true,
                effective_flip_rate: o.report.effective_flip_rate,
                pearson: o.report.pearson,
                spearman: o.report.spearman,
                flagged: o.report.flagged,
                flag_precision: o.report.flag_precision,
                flag_recall: o.report.flag_recall,
                label_error: o.label_error,
            }
        })
        .collect()
}

/// How many steps before an episode's end [`probe_first_round`] counts as near it.
pub const NEAR_END: usize = 10;

/// The constant control's reward per step: the middle of the reward model's output range
/// ([`midpoint`]), what a model that has learnt nothing outputs; under `normalize_reward` 0,
/// the mean of the standardised r̂ every learned agent of the cell's protocol trains on. The
/// midpoint is what an agent on r̂ as the model outputs it would see; once r̂ is standardised
/// no agent sees it, and it differs by task (0.5 on LunarLander-v3's sigmoid range [0, 1], 0 on
/// LunarLanderContinuous-v3's [−10, 10]): on a task whose episodes end early a positive
/// constant pays for staying alive, so the two twins' controls would ask different questions
/// (docs/results.md, "The paper's question").
pub fn constant_reward(scale: OutputScale, normalize_reward: bool) -> f32 {
    if normalize_reward {
        0.0
    } else {
        midpoint(scale)
    }
}

/// The middle of the reward model's output range: the constant control's reward where r̂ is
/// not standardised ([`constant_reward`]).
pub fn midpoint(scale: OutputScale) -> f32 {
    match scale {
        OutputScale::Sigmoid { min, max } => ((min + max) / 2.0) as f32,
        OutputScale::NegSigmoid => -0.5,
        OutputScale::Raw => 0.0,
    }
}

/// Runs one cell. `carry` is what the previous cell of its seed group left (§6.6; `None` for
/// the first cell of a group, or without §6.6). `progress` hears a short phase description as
/// the cell advances.
pub fn run_cell(
    spec: &CellSpec,
    carry: Option<&Carry>,
    device: &burn::tensor::Device,
    progress: &mut dyn Progress,
) -> Result<CellResult> {
    run_cell_in(spec, carry, device, progress, None)
}

/// [`run_cell`] in the cell's results directory `dir`, where a human teacher's pairs and
/// labels are (`[teacher] kind = "human"` needs one).
pub fn run_cell_in(
    spec: &CellSpec,
    carry: Option<&Carry>,
    device: &burn::tensor::Device,
    progress: &mut dyn Progress,
    dir: Option<&std::path::Path>,
) -> Result<CellResult> {
    let task = &spec.task;
    let streams = spec.streams();
    let mut rngs = PairRngs::of(&streams);
    let (teacher, mut learner, space, mut trainer) = setup(spec, carry, &streams, device)?;
    let mut outer = Vec::new();
    let mut round_times = PhaseTimes::default();
    // Every label so far (kept only with `accumulate_labels`).
    let mut archive = Vec::new();
    let constant = constant_reward(task.reward_model.scale, spec.quirks.normalize_reward);
    for d in 0..task.outer_iterations {
        // A control cell collects no pairs and trains no reward model.
        if spec.reward.is_learned() {
            let row = preference_round(
                spec,
                d,
                &teacher,
                &mut trainer,
                &mut rngs,
                &mut *learner,
                &space,
                &mut round_times,
                &mut archive,
                dir,
                progress,
            )?;
            if let Ok(csv) = csv_bytes(&outer_rows(std::slice::from_ref(&row))) {
                progress.rows(&crate::cell_learner::Table {
                    file: "outer.csv",
                    csv,
                });
            }
            outer.push(row);
        }
        // `normalize_reward`: the round's moments (a control cell has no round, so none).
        let moments = outer.last().and_then(|o: &OuterRow| o.reward_moments);
        let mut reward = |obs: &[f32], actions: &[Action]| match spec.reward {
            CellReward::Learned => standardize(trainer.reward(obs, actions), moments),
            // The untrained control's model is the learned cells' initial one, never trained.
            CellReward::Untrained => trainer.reward(obs, actions),
            CellReward::Constant => vec![constant; actions.len()],
        };
        learner.train_outer(d, &mut RewardSource::Learned(&mut reward), progress)?;
    }
    let mut learner = learner.finish(progress)?;
    learner.pbrl_times.pair_collection += round_times.pair_collection;
    learner.pbrl_times.reward_training += round_times.reward_training;
    Ok(CellResult { learner, outer })
}
