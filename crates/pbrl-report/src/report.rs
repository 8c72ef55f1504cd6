//! Aggregation of completed cells into curves and the results table (`pbrl report`), from the
//! results directories alone.

use crate::family::{Family, Verdict, fmt_interval};
use crate::stats::{self, Test};
use anyhow::{Context, Result};
use pbrl_results::CellReward;
use pbrl_results::{CellRecord, read_study, write_atomic};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The paper's task order (figures and tables); other tasks follow in name order.
pub const TASK_ORDER: &[&str] = &[
    "CartPole-v1",
    "Acrobot-v1",
    "InvertedPendulum-v4",
    "HalfCheetah-v4",
    "LunarLander-v3",
    "LunarLanderContinuous-v3",
    "Pendulum-v1",
    "Swimmer-v4",
    "Reacher-v4",
];

/// A curve of the figures: the PbRL agent at one ε, or the task-reward baseline.
#[derive(Debug, Clone, Copy, PartialEq, PartialOrd)]
pub enum Series {
    Pbrl {
        epsilon: f64,
    },
    /// A control: PPO on the untrained reward model, or on a constant reward.
    Control(CellReward),
    Baseline,
}

impl Series {
    /// `learner`: "PPO", "SAC" or "PPO or SAC" (see [`learner`]).
    pub fn name(self, learner: &str) -> String {
        match self {
            Series::Pbrl { epsilon } => format!("ε = {epsilon}"),
            Series::Control(CellReward::Constant) => format!("{learner} on a constant reward"),
            Series::Control(_) => format!("{learner} on an untrained reward model"),
            Series::Baseline => format!("{learner} with task reward"),
        }
    }

    /// Figures' and tables' order: ε ascending, the controls, the baseline.
    fn order(self) -> (u8, f64) {
        match self {
            Series::Pbrl { epsilon } => (0, epsilon),
            Series::Control(c) => (1, c as u8 as f64),
            Series::Baseline => (2, 0.0),
        }
    }
}

/// The learner that trained the agents of `records`, as tables and figures name it: "SAC"
/// for the appendix-E study, "PPO" otherwise, and "PPO or SAC" for a comparison of both
/// (`pbrl compare paper=… appendix-e=…`), whose series are then each directory's own learner.
pub fn learner(records: &[CellRecord]) -> &'static str {
    learner_label(records.iter().map(|r| r.spec.learner()))
}

fn learner_label<'a>(learners: impl Iterator<Item = &'a str>) -> &'static str {
    let (mut ppo, mut sac) = (false, false);
    for l in learners {
        if l == "SAC" {
            sac = true;
        } else {
            ppo = true;
        }
    }
    match (ppo, sac) {
        (true, true) => "PPO or SAC",
        (false, true) => "SAC",
        _ => "PPO",
    }
}

/// One series of one task: per seed, the evaluation mean after every PPO iteration.
#[derive(Debug, Clone)]
pub struct Curve {
    pub series: Series,
    /// Agent steps after each PPO iteration.
    pub steps: Vec<f64>,
    /// `(seed, evaluation means)`, in seed order.
    pub seeds: Vec<(u64, Vec<f64>)>,
}

impl Curve {
    /// Mean and sample standard deviation over seeds at each point.
    pub fn mean_std(&self) -> Vec<(f64, f64)> {
        (0..self.steps.len())
            .map(|i| stats::mean_sd(self.seeds.iter().map(|(_, v)| v[i])))
            .collect()
    }
}

/// Tasks present in `records`, in the paper's order.
pub fn tasks(records: &[CellRecord]) -> Vec<String> {
    let mut t: Vec<String> = records.iter().map(|r| r.spec.task.env_id.clone()).collect();
    t.sort_by_key(|id| {
        (
            TASK_ORDER
                .iter()
                .position(|&o| o == id)
                .unwrap_or(usize::MAX),
            id.clone(),
        )
    });
    t.dedup();
    t
}

fn key(e: f64) -> u64 {
    e.to_bits()
}

/// The curves of one task: one per ε, then the baseline (from the cells that trained one).
pub fn curves(records: &[CellRecord], task: &str) -> Vec<Curve> {
    let mut by: BTreeMap<(u8, u64), Curve> = BTreeMap::new();
    for r in records.iter().filter(|r| r.spec.task.env_id == task) {
        let (agent_series, k) = match r.spec.reward {
            CellReward::Learned => (
                Series::Pbrl {
                    epsilon: r.spec.epsilon,
                },
                (0, key(r.spec.epsilon)),
            ),
            control => (Series::Control(control), (1, control as u64)),
        };
        for (agent, series, k) in [
            ("pbrl", agent_series, k),
            ("baseline", Series::Baseline, (2, 0)),
        ] {
            let rows: Vec<_> = r.evals.iter().filter(|p| p.agent == agent).collect();
            if rows.is_empty() {
                continue;
            }
            let c = by.entry(k).or_insert_with(|| Curve {
                series,
                steps: rows.iter().map(|p| p.steps as f64).collect(),
                seeds: Vec::new(),
            });
            let mut v: Vec<f64> = rows.iter().map(|p| p.eval_mean).collect();
            // Cells of one study share the budget; guard against mixing studies anyway.
            v.resize(c.steps.len(), f64::NAN);
            c.seeds.push((r.spec.seed, v));
        }
    }
    let mut out: Vec<Curve> = by.into_values().collect();
    for c in &mut out {
        c.seeds.sort_by_key(|s| s.0);
    }
    out.sort_by(|a, b| {
        let (x, y) = (a.series.order(), b.series.order());
        x.0.cmp(&y.0).then(x.1.total_cmp(&y.1))
    });
    out
}

/// Reward-model statistics of the last outer iteration for (task, ε), over seeds.
#[derive(Debug, Clone)]
pub struct Accuracy {
    pub epsilon: f64,
    pub seeds: usize,
    /// The paper's Fig. 8 number as the authors computed it: mean of per-batch validation
    /// accuracies against the delivered labels, best over the epochs (mean, std over seeds).
    pub paper: (f64, f64),
    /// Pooled validation accuracy against the delivered labels.
    pub delivered: (f64, f64),
    /// Pooled validation accuracy against the true labels.
    pub true_labels: (f64, f64),
    /// Share of tied pairs (equal true returns).
    pub tie_share: f64,
    pub effective_flip_rate: f64,
    pub pearson: f64,
    /// Pairs the model trained on in its last training (mean over seeds).
    pub trained_on: f64,
}

/// The last outer iteration of `r` that trained its reward model (under the clean tie rule an
/// iteration whose pairs are all ties trains nothing, and the model stays as it was): the
/// model PPO last received. `None` when no iteration trained it.
pub fn last_trained(r: &CellRecord) -> Option<&pbrl_results::OuterCsvRow> {
    last_trained_row(&r.outer)
}

fn last_trained_row(outer: &[pbrl_results::OuterCsvRow]) -> Option<&pbrl_results::OuterCsvRow> {
    outer.iter().rev().find(|o| o.train_pairs > 0)
}

pub fn accuracies(records: &[CellRecord], task: &str) -> Vec<Accuracy> {
    let mut by: BTreeMap<u64, Vec<&CellRecord>> = BTreeMap::new();
    for r in records
        .iter()
        .filter(|r| r.spec.task.env_id == task && r.spec.reward.is_learned())
    {
        by.entry(key(r.spec.epsilon)).or_default().push(r);
    }
    let mut out: Vec<Accuracy> = by
        .into_values()
        .map(|rs| {
            // The model as PPO last received it: the last outer iteration that trained it.
            let model = |f: fn(&pbrl_results::OuterCsvRow) -> f64| {
                rs.iter().filter_map(move |r| last_trained(r).map(f))
            };
            let last = |f: fn(&pbrl_results::OuterCsvRow) -> f64| {
                rs.iter().filter_map(move |r| r.outer.last().map(f))
            };
            Accuracy {
                epsilon: rs[0].spec.epsilon,
                seeds: rs.len(),
                paper: stats::mean_sd(model(|o| o.paper_val_accuracy)),
                delivered: stats::mean_sd(model(|o| o.best_val_accuracy)),
                tie_share: stats::mean_sd(last(|o| o.ties as f64 / o.collected.max(1) as f64)).0,
                true_labels: stats::mean_sd(model(|o| o.val_accuracy_true)),
                effective_flip_rate: stats::mean_sd(model(|o| o.effective_flip_rate)).0,
                pearson: stats::mean_sd(model(|o| o.pearson)).0,
                trained_on: stats::mean_sd(model(|o| o.train_pairs as f64)).0,
            }
        })
        .collect();
    out.sort_by(|a, b| a.epsilon.total_cmp(&b.epsilon));
    out
}

/// The share of tied pairs in each outer iteration for (task, ε): per ε, (mean, std) over
/// seeds per outer iteration, in ε order.
pub fn tie_shares(records: &[CellRecord], task: &str) -> Vec<(f64, Vec<(f64, f64)>)> {
    let mut by: BTreeMap<u64, (f64, Vec<Vec<f64>>)> = BTreeMap::new();
    for r in records
        .iter()
        .filter(|r| r.spec.task.env_id == task && r.spec.reward.is_learned())
    {
        let e = by
            .entry(key(r.spec.epsilon))
            .or_insert((r.spec.epsilon, Vec::new()));
        for (d, o) in r.outer.iter().enumerate() {
            if e.1.len() <= d {
                e.1.push(Vec::new());
            }
            e.1[d].push(o.ties as f64 / o.collected.max(1) as f64);
        }
    }
    let mut out: Vec<(f64, Vec<(f64, f64)>)> = by
        .into_values()
        .map(|(eps, per)| {
            (
                eps,
                per.into_iter()
                    .map(|v| stats::mean_sd(v.into_iter()))
                    .collect(),
            )
        })
        .collect();
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    out
}

fn fmt_ms((m, s): (f64, f64)) -> String {
    if m.is_nan() {
        "—".into()
    } else if s.is_nan() {
        format!("{m:.1} (one seed)")
    } else {
        format!("{m:.1} ± {s:.1}")
    }
}

/// Where a series' seeds lie: the median with its distribution-free 95 % interval, or, with
/// too few seeds for one (fewer than 6), the median and the seeds' values.
pub(crate) fn fmt_located(values: &[f64]) -> String {
    if values.is_empty() {
        return "—".into();
    }
    match stats::median_interval(values, 1.0 - stats::ALPHA) {
        Some(i) => fmt_interval(&i),
        None => {
            let mut v = values.to_vec();
            v.sort_by(f64::total_cmp);
            let seeds: Vec<String> = v.iter().map(|x| format!("{x:.1}")).collect();
            format!("{:.1} (seeds {})", stats::median(values), seeds.join(", "))
        }
    }
}

/// The sentence that says what [`fmt_located`]'s intervals are, at the seed counts `ns`.
fn located_note(ns: &[usize]) -> String {
    let mut ns = ns.to_vec();
    ns.sort_unstable();
    ns.dedup();
    let exact: Vec<String> = ns
        .iter()
        .filter_map(|&n| {
            stats::median_coverage(n, 1.0 - stats::ALPHA)
                .map(|c| format!("{:.1} % at n = {n}", 100.0 * c))
        })
        .collect();
    let mut s = "the median over seeds with its distribution-free 95 % interval (order \
                 statistics of the seeds: coverage at least 95 % whatever the returns' \
                 distribution"
        .to_string();
    if !exact.is_empty() {
        s.push_str(&format!(", {}", exact.join(", ")));
    }
    s.push_str("; below 6 seeds no such interval exists, and the seeds' values are given)");
    s
}

/// A table's header and rule: a column per ε, per control and for the baseline, then `extra`.
fn series_header(
    records: &[CellRecord],
    epsilons: &[f64],
    controls: &[CellReward],
    extra: &[&str],
) -> String {
    let learner = learner(records);
    let mut cols: Vec<String> = epsilons.iter().map(|e| format!("ε = {e}")).collect();
    cols.extend(controls.iter().map(|c| Series::Control(*c).name(learner)));
    cols.push(format!("{learner} with task reward"));
    cols.extend(extra.iter().map(|x| x.to_string()));
    cols.insert(0, "task".into());
    table_head(&cols)
}

/// A Markdown table's header row and rule for `cols`.
fn table_head(cols: &[String]) -> String {
    format!("| {} |\n|{}", cols.join(" | "), "---|".repeat(cols.len()))
}

/// The control series present in `records`, in their order.
pub fn controls(records: &[CellRecord]) -> Vec<CellReward> {
    let mut c: Vec<CellReward> = records
        .iter()
        .map(|r| r.spec.reward)
        .filter(|r| !r.is_learned())
        .collect();
    c.sort();
    c.dedup();
    c
}

/// Per series of `task`, the seeds' final evaluation returns.
pub fn final_returns(records: &[CellRecord], task: &str) -> Vec<(Series, Vec<f64>)> {
    curves(records, task)
        .into_iter()
        .map(|c| {
            let last = c.steps.len() - 1;
            (c.series, c.seeds.iter().map(|(_, v)| v[last]).collect())
        })
        .collect()
}

/// Per task and series, the first evaluation (after the first PPO iteration, or SAC's first
/// evaluation interval: the agent near its starting point) against the last, and how many seeds
/// ended below where they started: a protocol that leaves an agent worse than it began on clean
/// labels fails for another reason than corruption.
fn write_start_vs_final(md: &mut String, records: &[CellRecord], tasks: &[String]) -> Result<()> {
    let learner = learner(records);
    let first_point = match learner {
        "PPO" => "after the first PPO iteration",
        _ => "after the first evaluation interval of SAC steps",
    };
    writeln!(
        md,
        "\nFirst evaluation ({first_point}) against the last, mean ± sample standard deviation over seeds, and the \
         seeds that ended below their first evaluation:\n\n\
         | task | series | first | last | change | seeds ending lower |\n|---|---|---|---|---|---|"
    )?;
    for task in tasks {
        for c in curves(records, task) {
            if c.steps.is_empty() {
                continue;
            }
            let last = c.steps.len() - 1;
            let first = stats::mean_sd(c.seeds.iter().map(|(_, v)| v[0]));
            let end = stats::mean_sd(c.seeds.iter().map(|(_, v)| v[last]));
            let lower = c.seeds.iter().filter(|(_, v)| v[last] < v[0]).count();
            writeln!(
                md,
                "| {task} | {} | {} | {} | {:+.1} | {lower} of {} |",
                c.series.name(learner),
                fmt_ms(first),
                fmt_ms(end),
                end.0 - first.0,
                c.seeds.len()
            )?;
        }
    }
    Ok(())
}

/// The verdicts of a slope against ε and of a shift between two series (positive, negative,
/// neither shown).
const SLOPE_WORDS: (&str, &str, &str) = ("rises with ε", "falls with ε", "no trend shown");
const SHIFT_WORDS: (&str, &str, &str) = ("above", "below", "no difference shown");

/// A long table of tests: a row each, with its interval, p-values and verdicts.
const TESTS_HEAD: &str = "| task | question | estimate [95 % interval] | p | p after Holm | verdict | \
                          verdict after Holm | equivalence |\n|---|---|---|---|---|---|---|---|";

fn test_row(task: &str, question: &str, v: &Verdict, equivalence: &str) -> String {
    format!(
        "| {task} | {question} | {} | {} | {} | {} | {} | {equivalence} |",
        v.interval, v.p, v.p_holm, v.raw, v.holm
    )
}

/// Whether two sets of final returns are equivalent within the task's margin (two one-sided
/// tests at 5 %: the 90 % Hodges–Lehmann interval inside ±margin), and whether either series
/// sits at the task's cap, where a comparison has no room to show a difference.
fn equivalence(task: &str, a: &[f64], b: &[f64]) -> String {
    let Some(margin) = stats::equivalence_margin(task) else {
        return "no margin fixed for this task".into();
    };
    let mut s = match stats::equivalent(a, b, margin) {
        Some((true, i)) => format!(
            "equivalent within ±{margin} (90 %: [{:.1}, {:.1}])",
            i.low, i.high
        ),
        Some((false, i)) => format!(
            "not shown within ±{margin} (90 %: [{:.1}, {:.1}])",
            i.low, i.high
        ),
        None => format!("not assessable at this n (±{margin})"),
    };
    if let Some(cap) = stats::return_cap(task)
        && [a, b].iter().any(|v| stats::median(v) >= cap - margin)
    {
        write!(
            s,
            "; a series within the margin of the {cap} cap: little room to differ"
        )
        .ok();
    }
    s
}

/// The margins of `tasks` beyond the paper's four, as "; ID ±m, …" (empty for the paper's
/// tasks alone, whose reports name theirs in the text).
fn other_margins(tasks: &[String]) -> String {
    const PAPER: [&str; 4] = [
        "CartPole-v1",
        "Acrobot-v1",
        "InvertedPendulum-v4",
        "HalfCheetah-v4",
    ];
    tasks
        .iter()
        .filter(|t| !PAPER.contains(&t.as_str()))
        .filter_map(|t| stats::equivalence_margin(t).map(|m| format!("; {t} ±{m}")))
        .collect()
}

/// Per task, the questions the study's claims rest on: whether the PbRL agent at ε = 0 ends
/// better than it started (the sign test of each seed's last − first evaluation), and how its
/// final returns compare with each control's and the task-reward baseline's (the rank-sum test
/// and the Hodges–Lehmann shift), with an equivalence test where no difference is shown. A
/// PbRL agent no better than a control learnt nothing from the preferences that the control
/// does not get without them.
fn write_findings(
    md: &mut String,
    records: &[CellRecord],
    tasks: &[String],
    family: &mut Family,
) -> Result<()> {
    let controls = controls(records);
    let learner = learner(records);
    writeln!(
        md,
        "\nWhat the PbRL agent at ε = 0 learnt. Its change from the first evaluation to the \
         last: the median of the seeds' changes with the sign test (exact) and its interval. \
         Its final returns against each other series: the Hodges–Lehmann shift (the median of \
         the differences between their seeds) with its exact 95 % interval and the two-sided \
         Wilcoxon–Mann–Whitney rank-sum test (exact, ties at mid-ranks; the seeds of the two \
         series taken as independent sets). A verdict is \"above\", \"below\", \"improves\" or \
         \"worsens\" where p ≤ 0.05, raw and after Holm–Bonferroni over this report's tests. \
         Equivalence: two one-sided tests at 5 % against the task's margin (5 % of its return \
         range, a rule that reads no result: CartPole and Acrobot ±25, InvertedPendulum ±50, \
         HalfCheetah ±79{}), i.e. the 90 % interval inside it; a series at the task's cap is \
         flagged:\n\n{TESTS_HEAD}",
        other_margins(tasks)
    )?;
    for task in tasks {
        let cs = curves(records, task);
        let clean = cs
            .iter()
            .find(|c| c.series == Series::Pbrl { epsilon: 0.0 });
        let Some(clean) = clean.filter(|c| !c.steps.is_empty()) else {
            continue;
        };
        let last = clean.steps.len() - 1;
        let change: Vec<f64> = clean.seeds.iter().map(|(_, v)| v[last] - v[0]).collect();
        let v = family.verdict(
            stats::sign_test(&change),
            ("improves", "worsens", "no change shown"),
        );
        writeln!(
            md,
            "{}",
            test_row(task, "ε = 0: last − first evaluation", &v, "—")
        )?;
        let finals = final_returns(records, task);
        let of = |s: Series| finals.iter().find(|(x, _)| *x == s).map(|(_, v)| v.clone());
        let f0 = of(Series::Pbrl { epsilon: 0.0 }).unwrap_or_default();
        // ε = 0.5 with symmetric flips makes every label independent of the pair: a sanity
        // row against the constant control, outside the family (it supports no claim).
        if let (Some(half), Some(constant)) = (
            of(Series::Pbrl { epsilon: 0.5 }),
            of(Series::Control(CellReward::Constant)),
        ) {
            let v = Family::collecting().verdict(stats::rank_sum(&half, &constant), SHIFT_WORDS);
            let v = Verdict {
                p_holm: "— (outside the family)".into(),
                holm: "—".into(),
                ..v
            };
            writeln!(
                md,
                "{}",
                test_row(
                    task,
                    "sanity: ε = 0.5 (labels carry no information) − constant control",
                    &v,
                    &equivalence(task, &half, &constant)
                )
            )?;
        }
        for s in controls
            .iter()
            .map(|c| Series::Control(*c))
            .chain([Series::Baseline])
        {
            let Some(other) = of(s) else { continue };
            let v = family.verdict(stats::rank_sum(&f0, &other), SHIFT_WORDS);
            let name = match s {
                Series::Baseline => "task-reward baseline".to_string(),
                s => s.name(learner),
            };
            writeln!(
                md,
                "{}",
                test_row(
                    task,
                    &format!("ε = 0 − {name}"),
                    &v,
                    &equivalence(task, &f0, &other)
                )
            )?;
        }
    }
    Ok(())
}

/// The seeds' counts of every series of `tasks` in `records`.
fn seed_counts(records: &[CellRecord], tasks: &[String]) -> Vec<usize> {
    tasks
        .iter()
        .flat_map(|t| final_returns(records, t).into_iter().map(|(_, v)| v.len()))
        .collect()
}

/// Whether a task's corruption verdicts stand: its ε = 0 PbRL agents must end above the
/// constant control, the Hodges–Lehmann shift's interval corrected for the tasks gated
/// together (Bonferroni: level 1 − 0.05 / tasks) lying above 0.
#[derive(Debug, Clone)]
pub enum Gate {
    /// The corrected interval lies above 0: clean labels teach more than a constant reward.
    Passed(stats::Interval),
    /// It does not: the task does not test preferences under this protocol.
    Failed(Option<stats::Interval>),
    /// The study has no constant control (or no ε = 0 agent) to gate with.
    NoControl,
}

impl Gate {
    pub fn passed(&self) -> bool {
        matches!(self, Gate::Passed(_))
    }

    /// What a withheld or ungated verdict says instead.
    fn note(&self) -> &'static str {
        match self {
            Gate::Passed(_) => "",
            Gate::Failed(Some(_)) => "withheld: ε = 0 does not beat the constant control",
            Gate::Failed(None) => "withheld: too few seeds to gate on the constant control",
            Gate::NoControl => "ungated: no constant control",
        }
    }

    /// A verdict as the gate lets it stand.
    fn apply(&self, mut v: Verdict) -> Verdict {
        match self {
            Gate::Passed(_) => v,
            Gate::Failed(_) => {
                v.raw = self.note().into();
                v.holm = self.note().into();
                v
            }
            Gate::NoControl => {
                v.raw = format!("{} ({})", v.raw, self.note());
                v.holm = format!("{} ({})", v.holm, self.note());
                v
            }
        }
    }
}

/// The gate of each of `tasks` (see [`Gate`]), corrected over them.
pub fn gates(records: &[CellRecord], tasks: &[String]) -> Vec<(String, Gate)> {
    let level = 1.0 - stats::ALPHA / tasks.len().max(1) as f64;
    tasks
        .iter()
        .map(|task| {
            let finals = final_returns(records, task);
            let of = |s: Series| finals.iter().find(|(x, _)| *x == s).map(|(_, v)| v);
            let gate = match (
                of(Series::Pbrl { epsilon: 0.0 }),
                of(Series::Control(CellReward::Constant)),
            ) {
                (Some(clean), Some(constant)) => {
                    match stats::shift_interval(clean, constant, level) {
                        Some(i) if i.low > 0.0 => Gate::Passed(i),
                        i => Gate::Failed(i),
                    }
                }
                _ => Gate::NoControl,
            };
            (task.clone(), gate)
        })
        .collect()
}

/// The gate table: per task, the ε = 0 agents' shift from the constant control with its
/// corrected interval, and whether the task's corruption verdicts stand.
fn write_gates(md: &mut String, gates: &[(String, Gate)], learner: &str) -> Result<()> {
    let n = gates.len();
    writeln!(
        md,
        "
Which tasks test preferences here: a task's corruption verdicts (its slope against \
         ε) stand only where its ε = 0 PbRL agents end above {learner} on a constant reward, the \
         Hodges–Lehmann shift's exact interval at {:.2} % (95 % corrected for the {n} task(s) \
         of this table, Bonferroni) lying above 0. Elsewhere the slope's estimate is shown and \
         its verdict withheld: the task does not test preferences under this protocol.\n\n\
         | task | ε = 0 − constant control [corrected interval] | corruption verdicts |\n\
         |---|---|---|",
        100.0 * (1.0 - stats::ALPHA / n.max(1) as f64)
    )?;
    for (task, g) in gates {
        let (shift, decision) = match g {
            Gate::Passed(i) => (fmt_interval(i), "stand".to_string()),
            Gate::Failed(Some(i)) => (
                fmt_interval(i),
                "withheld: the task does not test preferences under this protocol".into(),
            ),
            Gate::Failed(None) => (
                "— (too few seeds for the corrected interval)".into(),
                "withheld: too few seeds to show that the task tests preferences".into(),
            ),
            Gate::NoControl => (
                "— (no constant control in this study)".into(),
                "ungated: printed with that mark".into(),
            ),
        };
        writeln!(md, "| {task} | {shift} | {decision} |")?;
    }
    Ok(())
}

/// The median table, the slope of final return against ε and the gates, per task; returns
/// the gates.
fn write_intervals(
    md: &mut String,
    records: &[CellRecord],
    tasks: &[String],
    epsilons: &[f64],
    family: &mut Family,
) -> Result<Vec<(String, Gate)>> {
    writeln!(
        md,
        "\nWhere the final returns lie: {}:\n",
        located_note(&seed_counts(records, tasks))
    )?;
    let controls = controls(records);
    writeln!(md, "{}", series_header(records, epsilons, &controls, &[]))?;
    for task in tasks {
        let finals = final_returns(records, task);
        let of = |s: Series| {
            finals
                .iter()
                .find(|(x, _)| *x == s)
                .map_or("—".to_string(), |(_, v)| fmt_located(v))
        };
        let mut line = format!("| {task} |");
        for e in epsilons {
            write!(line, " {} |", of(Series::Pbrl { epsilon: *e }))?;
        }
        for c in &controls {
            write!(line, " {} |", of(Series::Control(*c)))?;
        }
        write!(line, " {} |", of(Series::Baseline))?;
        writeln!(md, "{line}")?;
    }
    writeln!(
        md,
        "\nSlope of the PbRL agents' final return against ε (least squares over every seed and \
         ε; return per unit of ε), with its 95 % interval and two-sided p-value (Welch-type: \
         each ε's seeds with their own variance, Satterthwaite's degrees of freedom). \"Falls\" \
         or \"rises\" where p ≤ 0.05, raw and after Holm:\n\n{TESTS_HEAD}"
    )?;
    let gates = gates(records, tasks);
    for (task, gate) in &gates {
        // Every slope stays in the family whether or not its verdict stands, so that the
        // gate, which reads no test of the family, changes no other test's adjusted p.
        let v = gate.apply(family.verdict(slope_test(records, task), SLOPE_WORDS));
        writeln!(md, "{}", test_row(task, "slope against ε", &v, "—"))?;
    }
    write_gates(md, &gates, learner(records))?;
    Ok(gates)
}

/// The action-type pair: one dynamics and one reward with discrete and with continuous actions.
pub const ACTION_PAIR: (&str, &str) = ("LunarLander-v3", "LunarLanderContinuous-v3");

/// The tasks with discrete actions among those pbrl registers.
const DISCRETE: [&str; 3] = ["CartPole-v1", "Acrobot-v1", "LunarLander-v3"];

/// The PbRL agents' (ε, final returns) of `task`.
fn epsilon_groups(records: &[CellRecord], task: &str) -> Vec<(f64, Vec<f64>)> {
    final_returns(records, task)
        .into_iter()
        .filter_map(|(s, v)| match s {
            Series::Pbrl { epsilon } => Some((epsilon, v)),
            Series::Control(_) | Series::Baseline => None,
        })
        .collect()
}

/// "The paper's question" (hypothesis 2: PbRL less robust to corruption with continuous than
/// with discrete actions), where the study has the action-type pair: the difference of the
/// discrete and the continuous slope of final return against ε, with its Welch-type interval,
/// its test in the family, and the verdict the gates allow; then every task's gated slope.
fn write_question(
    md: &mut String,
    records: &[CellRecord],
    tasks: &[String],
    gates: &[(String, Gate)],
    family: &mut Family,
) -> Result<()> {
    let (discrete, continuous) = ACTION_PAIR;
    if !tasks.iter().any(|t| t == discrete) || !tasks.iter().any(|t| t == continuous) {
        return Ok(());
    }
    let gate = |t: &str| &gates.iter().find(|(x, _)| x == t).expect("a task").1;
    let test = stats::slope_difference(
        &epsilon_groups(records, discrete),
        &epsilon_groups(records, continuous),
    );
    let v = family.verdict(
        test,
        (
            "continuous falls faster",
            "discrete falls faster",
            "no difference shown",
        ),
    );
    writeln!(
        md,
        "\n## The paper's question\n\nHypothesis 2 of the paper: preference-based learning is \
         less robust to corruption with continuous than with discrete actions. {discrete} and \
         {continuous} are one dynamics and one reward with 4 discrete or 2 continuous actions, \
         so the difference of their slopes of final return against ε (discrete − continuous, \
         return per unit of ε; Welch-type interval and p over both slopes' groups, \
         Satterthwaite's degrees of freedom) asks it with the action type alone changed. \
         Positive: the continuous task loses more return per unit of ε.\n\n{TESTS_HEAD}"
    )?;
    let both = gate(discrete).passed() && gate(continuous).passed();
    // The verdict stands where both tasks pass their gates; else as the first failing gate
    // says.
    let v = match [gate(discrete), gate(continuous)]
        .into_iter()
        .find(|g| !g.passed())
    {
        None => v,
        Some(g) => g.apply(v),
    };
    writeln!(
        md,
        "{}",
        test_row(
            &format!("{discrete} vs {continuous}"),
            "slope difference, discrete − continuous",
            &v,
            "—"
        )
    )?;
    let answer = if !both {
        "The pair cannot answer it under this protocol: the gate (above) withholds the verdict \
         of a task whose clean labels do not beat a constant reward."
            .to_string()
    } else {
        match v.holm.as_str() {
            "continuous falls faster" => {
                "After Holm, the continuous task loses more return per unit of ε than the discrete \
                 one: on this pair the result supports hypothesis 2."
                    .to_string()
            }
            "discrete falls faster" => {
                "After Holm, the discrete task loses more return per unit of ε than the continuous \
                 one: on this pair the result contradicts hypothesis 2."
                    .to_string()
            }
            _ => "After Holm no difference between the two slopes is shown: this pair gives no \
                  support to hypothesis 2 (which is not evidence that the slopes are equal; the \
                  interval above bounds the difference)."
                .to_string(),
        }
    };
    writeln!(md, "\n{answer}\n")?;
    writeln!(
        md,
        "Every task's verdict, as the gates allow (the slopes and their tests are the table \
         above's):\n\n| task | actions | corruption verdicts | slope against ε [95 % \
         interval] |\n|---|---|---|---|"
    )?;
    for task in tasks {
        let actions = if DISCRETE.contains(&task.as_str()) {
            "discrete"
        } else {
            "continuous"
        };
        let g = gate(task);
        let slope = slope_test(records, task)
            .and_then(|t| t.interval)
            .map_or("—".into(), |i| fmt_interval(&i));
        let stand = match g {
            Gate::Passed(_) => "stand",
            Gate::Failed(_) => "withheld (does not test preferences here)",
            Gate::NoControl => "ungated (no constant control)",
        };
        writeln!(md, "| {task} | {actions} | {stand} | {slope} |")?;
    }
    Ok(())
}

/// The slope of the PbRL agents' final return against ε in `records`' `task`, with its
/// Welch-type interval and p-value; `None` without two ε of at least two seeds each.
pub fn slope_test(records: &[CellRecord], task: &str) -> Option<Test> {
    let groups: Vec<(f64, Vec<f64>)> = final_returns(records, task)
        .into_iter()
        .filter_map(|(s, v)| match s {
            Series::Pbrl { epsilon } => Some((epsilon, v)),
            Series::Control(_) | Series::Baseline => None,
        })
        .collect();
    stats::slope_test(&groups)
}

/// Several results directories side by side (`pbrl compare`), as `out/name.md`: per task and
/// series the median of each directory's final returns with its interval and each
/// directory's shift from the first (the rank-sum test, raw and after Holm), then each
/// directory's slope against ε. Returns the file's path.
pub fn write_comparison(studies: &[(String, PathBuf)], out: &Path, name: &str) -> Result<PathBuf> {
    anyhow::ensure!(!studies.is_empty(), "compare: no results directory given");
    let records: Vec<Vec<CellRecord>> = studies
        .iter()
        .map(|(_, d)| pbrl_results::read_study(d))
        .collect::<Result<_>>()?;
    let labels: Vec<&str> = studies.iter().map(|(l, _)| l.as_str()).collect();
    let mut family = Family::collecting();
    comparison(&records, &labels, &mut family)?;
    let md = comparison(&records, &labels, &mut Family::adjusting(family))?;
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let path = out.join(format!("{name}.md"));
    write_atomic(&path, md.as_bytes())?;
    Ok(path)
}

fn comparison(records: &[Vec<CellRecord>], labels: &[&str], family: &mut Family) -> Result<String> {
    let all: Vec<CellRecord> = records.iter().flatten().cloned().collect();
    let learner = learner(&all);
    let (first, rest) = (labels[0], &labels[1..]);
    let mut md = format!("# Comparison: {}\n\n", labels.join(", "));
    let mut cols = vec!["task".to_string(), "series".into()];
    cols.extend(labels.iter().map(|l| l.to_string()));
    let head = table_head(&cols);
    let tasks = tasks(&all);
    writeln!(
        md,
        "Final returns per results directory: {}:\n\n{head}",
        located_note(&seed_counts(&all, &tasks))
    )?;
    let mut tests = String::new();
    for task in &tasks {
        let finals: Vec<Vec<(Series, Vec<f64>)>> =
            records.iter().map(|rs| final_returns(rs, task)).collect();
        let mut series: Vec<Series> = finals.iter().flatten().map(|(s, _)| *s).collect();
        series.sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal));
        series.dedup();
        for s in series {
            let of = |f: &Vec<(Series, Vec<f64>)>| {
                f.iter().find(|(x, _)| *x == s).map(|(_, v)| v.clone())
            };
            let mut line = format!("| {task} | {} |", s.name(learner));
            for f in &finals {
                write!(line, " {} |", of(f).map_or("—".into(), |v| fmt_located(&v)))?;
            }
            writeln!(md, "{line}")?;
            let base = of(&finals[0]);
            for (f, l) in finals[1..].iter().zip(rest) {
                let (Some(v), Some(b)) = (of(f), &base) else {
                    continue;
                };
                let verdict = family.verdict(stats::rank_sum(&v, b), SHIFT_WORDS);
                writeln!(
                    tests,
                    "{}",
                    test_row(
                        task,
                        &format!("{}: {l} − {first}", s.name(learner)),
                        &verdict,
                        &equivalence(task, &v, b)
                    )
                )?;
            }
        }
    }
    if !rest.is_empty() {
        writeln!(
            md,
            "\nEach directory's final returns against the first's, per series: the \
             Hodges–Lehmann shift with its exact 95 % interval, the two-sided rank-sum test \
             (exact), verdicts where p ≤ 0.05 raw and after Holm, and the equivalence test \
             against the task's margin (as in `results.md`):\n\n{TESTS_HEAD}\n{}",
            tests.trim_end()
        )?;
    }
    writeln!(
        md,
        "\nSlope of the PbRL agents' final return against ε in each directory (Welch-type \
         interval, as in `results.md`; a verdict stands only where that directory's ε = 0 \
         agents beat its constant control, the gate of `results.md`):\n\n{TESTS_HEAD}"
    )?;
    let gated: Vec<Vec<(String, Gate)>> = records.iter().map(|rs| gates(rs, &tasks)).collect();
    for task in &tasks {
        for ((rs, l), g) in records.iter().zip(labels).zip(&gated) {
            let gate = &g.iter().find(|(t, _)| t == task).expect("every task").1;
            let v = gate.apply(family.verdict(slope_test(rs, task), SLOPE_WORDS));
            writeln!(
                md,
                "{}",
                test_row(task, &format!("slope against ε: {l}"), &v, "—")
            )?;
        }
    }
    writeln!(md, "\n{}", family.summary())?;
    Ok(md)
}

/// Writes `results.md` and `results.csv` into `root`; returns their paths. In a study with a
/// methods axis, a comparison of the methods first, then each method's tables.
pub fn write_report(root: &Path) -> Result<Vec<PathBuf>> {
    let records = read_study(root)?;
    anyhow::ensure!(
        !records.is_empty(),
        "{} holds no completed cell",
        root.display()
    );
    // Twice: the first pass collects the report's tests, the second adjusts them (Holm).
    let mut family = Family::collecting();
    render_report(root, &records, &mut family)?;
    let (md, csv) = render_report(root, &records, &mut Family::adjusting(family))?;
    let md_path = root.join("results.md");
    let csv_path = root.join("results.csv");
    write_atomic(&md_path, md.as_bytes())?;
    write_atomic(&csv_path, &csv)?;
    Ok(vec![md_path, csv_path])
}

/// `results.md` and `results.csv` of `records`, their tests entered into `family`.
fn render_report(
    root: &Path,
    records: &[CellRecord],
    family: &mut Family,
) -> Result<(String, Vec<u8>)> {
    let mut md = String::new();
    let mut csv = csv::Writer::from_writer(Vec::new());
    csv.write_record([
        "task",
        "series",
        "epsilon",
        "seeds",
        "final_return_mean",
        "final_return_sd",
        "final_steps",
        "final_return_median",
        "median_ci_low",
        "median_ci_high",
        "median_ci_coverage",
        "method",
    ])?;
    // The study's name, not the directory's path: a table regenerated from a copy of the
    // cells elsewhere is the same file.
    let study = records[0].spec.study.clone();
    writeln!(md, "# Results: {study}\n")?;
    if let Some(rec) = pbrl_results::sweeps_record(root) {
        let (n, cells) = (rec.sweeps, records.len());
        let computed = rec.computed.min(cells);
        write!(
            md,
            "{n} sweep(s) of `pbrl sweep` recorded in `sweeps.tsv` computed {computed} of these \
             {cells} cells in {:.2} h of wall time",
            rec.wall_secs / 3600.0
        )?;
        if computed < cells {
            write!(
                md,
                "; the other {} by sweeps it does not list (older than the record, or stopped \
                 before they could write their line)",
                cells - computed
            )?;
        }
        md.push_str(".\n\n");
    }
    let methods = methods(records);
    if methods.is_empty() {
        md.push_str(&tables(records, &mut csv, "", family)?);
    } else {
        write_methods(&mut md, records, &methods)?;
        for m in &methods {
            writeln!(md, "\n## Method `{m}`\n")?;
            md.push_str(&tables(&of_method(records, m), &mut csv, m, family)?);
        }
    }
    write_human(&mut md, records)?;
    writeln!(md, "\n{}", family.summary())?;
    Ok((md, csv.into_inner().map_err(|e| e.into_error())?))
}

/// A study taught by a person (`[teacher] kind = "human"`): every annotator's labels in its
/// cells (`labels.jsonl`) held against the true-reward teacher, the measured flip rate being
/// the person's ε. Nothing where no cell holds labels.
fn write_human(md: &mut String, records: &[CellRecord]) -> Result<()> {
    let mut labels = Vec::new();
    let mut cells = 0;
    for r in records {
        let l = pbrl_results::labels::read_labels(&r.dir.join("labels.jsonl"))?;
        cells += usize::from(!l.is_empty());
        labels.extend(l);
    }
    if labels.is_empty() {
        return Ok(());
    }
    writeln!(
        md,
        "\n## The human teacher\n\nThe labels a person gave in {cells} cell(s)          (`labels.jsonl`), each held against the true-reward teacher's label of the same pair:\n\n{}",
        crate::labels::summary_markdown(&labels)
    )?;
    Ok(())
}

/// The methods of a study with a methods axis, in their order of appearance; empty otherwise.
pub fn methods(records: &[CellRecord]) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for m in records.iter().filter_map(|r| r.spec.method.as_ref()) {
        if !out.contains(m) {
            out.push(m.clone());
        }
    }
    out
}

/// The cells of method `m`, and the study's control cells (which read no preference, so
/// belong to no method and sit beside every method's series).
pub fn of_method(records: &[CellRecord], m: &str) -> Vec<CellRecord> {
    records
        .iter()
        .filter(|r| r.spec.method.as_deref() == Some(m) || !r.spec.reward.is_learned())
        .cloned()
        .collect()
}

/// Per task, the interquartile mean of the final returns with its interval, a row per method
/// and a column per ε.
fn write_methods(md: &mut String, records: &[CellRecord], methods: &[String]) -> Result<()> {
    let mut epsilons: Vec<f64> = records.iter().map(|r| r.spec.epsilon).collect();
    epsilons.sort_by(f64::total_cmp);
    epsilons.dedup();
    writeln!(
        md,
        "Methods compared: {}. Every method trains on the same pairs and labels from the \
         same initial weights (the cells' random streams do not depend on the method).\n",
        located_note(&seed_counts(records, &tasks(records)))
    )?;
    for task in tasks(records) {
        writeln!(md, "### {task}\n")?;
        let mut cols = vec!["method".to_string()];
        cols.extend(epsilons.iter().map(|e| format!("ε = {e}")));
        let head = table_head(&cols);
        writeln!(md, "{head}")?;
        for m in methods {
            let finals = final_returns(&of_method(records, m), &task);
            let mut line = format!("| {m} |");
            for e in &epsilons {
                let i = finals
                    .iter()
                    .find(|(s, _)| *s == Series::Pbrl { epsilon: *e })
                    .map_or("—".into(), |(_, v)| fmt_located(v));
                write!(line, " {i} |")?;
            }
            writeln!(md, "{line}")?;
        }
        // The controls read no label: one value, repeated under every ε as the level a
        // method has to beat to have learnt anything from the preferences.
        let learner = learner(records);
        for c in controls(records) {
            let finals = final_returns(records, &task);
            let i = finals
                .iter()
                .find(|(s, _)| *s == Series::Control(c))
                .map_or("—".into(), |(_, v)| fmt_located(v));
            let mut line = format!("| {} (no preferences) |", Series::Control(c).name(learner));
            for _ in &epsilons {
                write!(line, " {i} |")?;
            }
            writeln!(md, "{line}")?;
        }
        writeln!(md)?;
        // The reward model itself: its accuracy against the true labels, and what a label
        // filter flagged, at the last outer iteration (mean over seeds).
        writeln!(
            md,
            "Reward model after the last outer iteration that trained it (mean over seeds): \
             validation accuracy \
             against the true labels; for a label filter, the precision / recall of the \
             training pairs it flipped or left out against the pairs the teacher flipped.\n"
        )?;
        writeln!(md, "{head}")?;
        for m in methods {
            let mut line = format!("| {m} |");
            for e in &epsilons {
                let last: Vec<pbrl_results::OuterCsvRow> = records
                    .iter()
                    .filter(|r| {
                        r.spec.method.as_deref() == Some(m.as_str())
                            && r.spec.task.env_id == task
                            && r.spec.reward.is_learned()
                            && r.spec.epsilon == *e
                    })
                    .filter_map(|r| last_trained(r).cloned())
                    .collect();
                let mean = |f: &dyn Fn(&pbrl_results::OuterCsvRow) -> Option<f64>| {
                    let v: Vec<f64> = last
                        .iter()
                        .filter_map(f)
                        .filter(|x| x.is_finite())
                        .collect();
                    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
                };
                let acc = mean(&|o| Some(o.val_accuracy_true));
                let flags = mean(&|o| o.flag_precision).zip(mean(&|o| o.flag_recall));
                let acc = acc.map_or("–".to_string(), |a| format!("{a:.3}"));
                match flags {
                    Some((p, r)) => write!(line, " {acc} ({p:.2} / {r:.2}) |")?,
                    None => write!(line, " {acc} |")?,
                }
            }
            writeln!(md, "{line}")?;
        }
        writeln!(md)?;
    }
    Ok(())
}

/// The tables of one set of cells (a study, or one method of it) in Markdown, and its rows of
/// `results.csv` (their `method` column `method`).
fn tables(
    records: &[CellRecord],
    csv: &mut csv::Writer<Vec<u8>>,
    method: &str,
    family: &mut Family,
) -> Result<String> {
    let mut md = String::new();
    let tasks = tasks(records);
    let mut epsilons: Vec<f64> = records
        .iter()
        .filter(|r| r.spec.reward.is_learned())
        .map(|r| r.spec.epsilon)
        .collect();
    epsilons.sort_by(f64::total_cmp);
    epsilons.dedup();

    writeln!(
        md,
        "Final evaluation return (mean ± sample standard deviation, n − 1, over seeds of each \
         agent's last evaluation), from the recorded results.\n"
    )?;
    let controls = controls(records);
    writeln!(
        md,
        "{}",
        series_header(records, &epsilons, &controls, &["seeds"])
    )?;
    for task in &tasks {
        let cs = curves(records, task);
        let mut line = format!("| {task} |");
        let mut seeds = 0;
        let mut final_of = |c: &Curve| -> (f64, f64) {
            let last = c.steps.len() - 1;
            stats::mean_sd(c.seeds.iter().map(|(_, v)| v[last]))
        };
        for e in &epsilons {
            let c = cs.iter().find(|c| c.series == Series::Pbrl { epsilon: *e });
            let ms = c.map_or((f64::NAN, f64::NAN), &mut final_of);
            write!(line, " {} |", fmt_ms(ms))?;
            if let Some(c) = c {
                seeds = seeds.max(c.seeds.len());
            }
        }
        for k in &controls {
            let c = cs.iter().find(|c| c.series == Series::Control(*k));
            write!(
                line,
                " {} |",
                fmt_ms(c.map_or((f64::NAN, f64::NAN), &mut final_of))
            )?;
        }
        let b = cs.iter().find(|c| c.series == Series::Baseline);
        write!(
            line,
            " {} | {seeds} |",
            fmt_ms(b.map_or((f64::NAN, f64::NAN), &mut final_of))
        )?;
        writeln!(md, "{line}")?;
        for c in &cs {
            let (m, s) = final_of(c);
            let last = c.steps.len() - 1;
            let finals: Vec<f64> = c.seeds.iter().map(|(_, v)| v[last]).collect();
            let located = stats::median_interval(&finals, 1.0 - stats::ALPHA);
            let part =
                |f: fn(&stats::Interval) -> f64| located.as_ref().map_or(f64::NAN, f).to_string();
            let (series, eps) = match c.series {
                Series::Pbrl { epsilon } => ("pbrl", epsilon.to_string()),
                Series::Control(c) => (c.name(), String::new()),
                Series::Baseline => ("baseline", String::new()),
            };
            csv.write_record([
                task.as_str(),
                series,
                &eps,
                &c.seeds.len().to_string(),
                &m.to_string(),
                &s.to_string(),
                &c.steps.last().copied().unwrap_or(f64::NAN).to_string(),
                &stats::median(&finals).to_string(),
                &part(|i| i.low),
                &part(|i| i.high),
                &part(|i| i.coverage),
                method,
            ])?;
        }
    }
    let gates = write_intervals(&mut md, records, &tasks, &epsilons, family)?;
    write_question(&mut md, records, &tasks, &gates, family)?;
    write_start_vs_final(&mut md, records, &tasks)?;
    write_findings(&mut md, records, &tasks, family)?;
    writeln!(
        md,
        "\nReward model after the last outer iteration that trained it (mean ± sample standard \
         deviation over seeds; \
         under the clean tie rule an outer iteration whose pairs are all ties trains nothing): \
         the pairs it trained on then; the paper's Fig. 8 \
         number as the authors computed it (best over the epochs of the mean of per-batch \
         validation accuracies against the delivered labels, equal sums counting as \"A \
         preferred\"); the pooled validation accuracy (each pair once) against the delivered \
         labels and, at the same epoch, against the true labels; the share of tied pairs in \
         the last outer iteration; the \
         effective flip rate of the delivered labels; the Pearson correlation of r̂ with the \
         true reward.\n"
    )?;
    writeln!(
        md,
        "| task | ε | trained on (pairs) | paper accuracy | pooled (delivered) | pooled (true) | ties | effective flip rate | Pearson |\n|---|---|---|---|---|---|---|---|---|"
    )?;
    let (mut pearson_nan, mut accuracy_nan) = (false, false);
    for task in &tasks {
        for a in accuracies(records, task) {
            writeln!(
                md,
                "| {task} | {} | {:.1} | {:.3} ± {:.3} | {:.3} ± {:.3} | {:.3} ± {:.3} | {:.2} | {:.3} | {:.3} |",
                a.epsilon,
                a.trained_on,
                a.paper.0,
                a.paper.1,
                a.delivered.0,
                a.delivered.1,
                a.true_labels.0,
                a.true_labels.1,
                a.tie_share,
                a.effective_flip_rate,
                a.pearson
            )?;
            if a.true_labels.0.is_nan() {
                accuracy_nan = true;
            } else if a.pearson.is_nan() {
                pearson_nan = true;
            }
        }
    }
    if accuracy_nan {
        writeln!(
            md,
            "\nAn accuracy of NaN (and then a Pearson correlation of NaN) means no validation \
             pair: in some seed the model's last training had none (it trained on one or two \
             labelled pairs, every other pair a tie, dropped), or the model never trained (every \
             pair of every outer iteration a dropped tie; \"trained on\" is then NaN too)."
        )?;
    }
    if pearson_nan {
        writeln!(
            md,
            "\nA Pearson correlation of NaN is undefined, not missing: the true reward is \
             constant on those validation transitions (CartPole and InvertedPendulum pay 1 per \
             step; Acrobot pays −1 until the goal)."
        )?;
    }
    // Cells recorded with their process's CPU time (`meta.json`'s `cpu_secs`) get a column of
    // it: their cost whatever shared the machine. Directories without any keep the old table.
    let cpu_measured = records.iter().any(|r| r.meta.cpu_secs.is_some());
    writeln!(
        md,
        "\nWall time per cell (mean over the cells of each task; the ε = 0 cells include the \
         baseline agent; core-hours: the cells' wall time times their threads, summed{}):\n\n\
         | task | cells | mean s / cell | of which baseline | core-hours |{} backend |\n\
         |---|---|---|---|---|{}---|",
        if cpu_measured {
            "; CPU hours: the CPU time their processes spent on them, user and system, summed \
             over the cells that recorded it (their cost whatever else shared the machine; \
             wall time then overstates it)"
        } else {
            ""
        },
        if cpu_measured {
            " CPU hours (cells) |"
        } else {
            ""
        },
        if cpu_measured { "---|" } else { "" },
    )?;
    for task in &tasks {
        let rs: Vec<&CellRecord> = records
            .iter()
            .filter(|r| &r.spec.task.env_id == task)
            .collect();
        let wall = stats::mean_sd(rs.iter().map(|r| r.meta.wall_secs)).0;
        let base: Vec<f64> = rs
            .iter()
            .filter_map(|r| r.meta.baseline.as_ref().map(|b| b.total()))
            .collect();
        let base = if base.is_empty() {
            "—".to_string()
        } else {
            format!("{:.1} s", base.iter().sum::<f64>() / base.len() as f64)
        };
        let mut backends: Vec<String> = rs.iter().map(|r| r.meta.backend.clone()).collect();
        backends.sort();
        backends.dedup();
        let core_hours = core_hours(rs.iter().copied());
        let cpu = if cpu_measured {
            let measured: Vec<f64> = rs.iter().filter_map(|r| r.meta.cpu_secs).collect();
            format!(
                " {:.2} ({}) |",
                measured.iter().sum::<f64>() / 3600.0,
                measured.len()
            )
        } else {
            String::new()
        };
        writeln!(
            md,
            "| {task} | {} | {wall:.1} | {base} | {core_hours:.2} |{cpu} {} |",
            rs.len(),
            backends.join(", ")
        )?;
    }
    // A directory that mixes backends (a sweep refuses to, but cells can be copied in) says
    // which cell came from where.
    let machine = |r: &CellRecord| {
        format!(
            "{} on {} ({} thread(s))",
            r.meta.backend, r.meta.device, r.meta.threads
        )
    };
    let mut machines: Vec<String> = records.iter().map(machine).collect();
    machines.sort();
    machines.dedup();
    if machines.len() > 1 {
        writeln!(
            md,
            "\nThis directory holds cells of {} backends; per cell:\n\n| cell | backend |\n|---|---|",
            machines.len()
        )?;
        for r in records {
            let rel = r.spec.rel_dir();
            writeln!(md, "| {} | {} |", rel.display(), machine(r))?;
        }
    }
    write_provenance(&mut md, records)?;
    Ok(md)
}

/// Which code computed the cells, where, and what they cost in all (from their `meta.json`).
fn write_provenance(md: &mut String, records: &[CellRecord]) -> Result<()> {
    let distinct = |f: fn(&CellRecord) -> String| {
        let mut v: Vec<String> = records.iter().map(f).collect();
        v.sort();
        v.dedup();
        v
    };
    let commits = distinct(|r| {
        if r.meta.commit.is_empty() {
            "not recorded".into()
        } else {
            r.meta.commit.clone()
        }
    });
    // The kernel level beside the machine where a cell recorded it (cells recorded before it
    // was name the machine alone, as their published tables do).
    let machines = distinct(
        |r| match (r.meta.machine.is_empty(), r.meta.kernels.is_empty()) {
            (true, _) => "not recorded".into(),
            (false, true) => r.meta.machine.clone(),
            (false, false) => format!("{} [{}]", r.meta.machine, r.meta.kernels),
        },
    );
    let core_hours = core_hours(records.iter());
    writeln!(
        md,
        "\nComputed by commit {} on {} ({} cells, {core_hours:.2} core-hours in all: \
         cell wall time × threads).",
        commits.join(", "),
        machines.join("; "),
        records.len()
    )?;
    Ok(())
}

/// The core-hours of `cells`: each cell's wall time times the threads it ran on, summed.
fn core_hours<'a>(cells: impl Iterator<Item = &'a CellRecord>) -> f64 {
    cells
        .map(|r| r.meta.wall_secs * r.meta.threads.max(1) as f64)
        .sum::<f64>()
        / 3600.0
}

/// The label budget of the learned cells of `records` (outer iterations × pairs per round),
/// which must all share one; controls and baselines carry none.
pub fn label_budget(records: &[CellRecord]) -> Result<usize> {
    let mut budgets: Vec<usize> = records
        .iter()
        .filter(|r| r.spec.reward.is_learned())
        .map(|r| {
            let t = &r.spec.task;
            match (t.outer_iterations, t.pairs) {
                (Some(d), Some(p)) => Ok(d * p),
                _ => Err(anyhow::anyhow!(
                    "{}: config.toml has no outer_iterations or pairs",
                    r.dir.display()
                )),
            }
        })
        .collect::<Result<_>>()?;
    budgets.sort_unstable();
    budgets.dedup();
    match budgets.as_slice() {
        [b] => Ok(*b),
        [] => anyhow::bail!("no learned cell, so no label budget"),
        many => anyhow::bail!("the learned cells have several label budgets: {many:?}"),
    }
}

/// One point of a label-budget curve: its budget and its directory's cells.
pub type BudgetPoint = (usize, Vec<CellRecord>);

/// Reads the results directories of a label-budget curve, each a study at one budget (the
/// learned cells' outer iterations × pairs), sorted by budget.
pub fn read_budget_points(dirs: &[PathBuf]) -> Result<Vec<BudgetPoint>> {
    anyhow::ensure!(!dirs.is_empty(), "label-budget: no results directory given");
    let mut points = Vec::new();
    for d in dirs {
        let records = read_study(d)?;
        let b = label_budget(&records).with_context(|| d.display().to_string())?;
        anyhow::ensure!(
            !points.iter().any(|(x, _): &BudgetPoint| *x == b),
            "{}: a second directory at {b} labels",
            d.display()
        );
        points.push((b, records));
    }
    points.sort_by_key(|p| p.0);
    Ok(points)
}

/// The label-budget curve's table (`label-budget.md`): per task and budget, where the ε = 0
/// agents' final returns lie, with the controls and the baseline (which do not depend on the
/// budget) from whichever directory ran them; then each budget's shift from every control
/// and the baseline (rank-sum test, Hodges–Lehmann shift, Holm over the family).
pub fn write_label_budget(points: &[BudgetPoint], out: &Path) -> Result<PathBuf> {
    let mut family = Family::collecting();
    label_budget_md(points, &mut family)?;
    let md = label_budget_md(points, &mut Family::adjusting(family))?;
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let path = out.join("label-budget.md");
    write_atomic(&path, md.as_bytes())?;
    Ok(path)
}

/// The series of `points` that do not depend on the budget (controls, baseline), each from
/// the first directory that has it.
pub fn budget_references(points: &[BudgetPoint], task: &str) -> Vec<(Series, Vec<f64>)> {
    let mut out: Vec<(Series, Vec<f64>)> = Vec::new();
    for (_, rs) in points {
        for (s, v) in final_returns(rs, task) {
            if !matches!(s, Series::Pbrl { .. }) && !out.iter().any(|(x, _)| *x == s) {
                out.push((s, v));
            }
        }
    }
    out
}

/// The ε = 0 agents' final returns of `task` at each budget of `points`.
pub fn budget_finals(points: &[BudgetPoint], task: &str) -> Vec<(usize, Vec<f64>)> {
    points
        .iter()
        .filter_map(|(b, rs)| {
            final_returns(rs, task)
                .into_iter()
                .find(|(s, _)| *s == Series::Pbrl { epsilon: 0.0 })
                .map(|(_, v)| (*b, v))
        })
        .collect()
}

fn label_budget_md(points: &[BudgetPoint], family: &mut Family) -> Result<String> {
    let all: Vec<CellRecord> = points.iter().flat_map(|p| p.1.iter().cloned()).collect();
    let learner = learner(&all);
    let tasks = tasks(&all);
    let mut md = String::from("# Final return against the label budget (clean labels)\n\n");
    let mut cols = vec!["task".to_string()];
    cols.extend(points.iter().map(|(b, _)| format!("{b} labels")));
    let refs: Vec<Series> = {
        let mut v: Vec<Series> = tasks
            .iter()
            .flat_map(|t| budget_references(points, t).into_iter().map(|(s, _)| s))
            .collect();
        v.sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal));
        v.dedup();
        v
    };
    cols.extend(refs.iter().map(|s| s.name(learner)));
    writeln!(
        md,
        "The PbRL agent's final evaluation return at ε = 0 for each total number of labels, \
         beside the series that do not depend on it: {}:\n\n{}",
        // Each budget's seeds, not all budgets' pooled as one series.
        located_note(
            &points
                .iter()
                .flat_map(|(_, rs)| seed_counts(rs, &tasks))
                .collect::<Vec<_>>()
        ),
        table_head(&cols)
    )?;
    let mut tests = String::new();
    for task in &tasks {
        let finals = budget_finals(points, task);
        let references = budget_references(points, task);
        let mut line = format!("| {task} |");
        for (b, _) in points {
            let v = finals
                .iter()
                .find(|(x, _)| x == b)
                .map(|(_, v)| v.as_slice());
            write!(line, " {} |", v.map_or("—".into(), fmt_located))?;
        }
        for s in &refs {
            let v = references
                .iter()
                .find(|(x, _)| x == s)
                .map(|(_, v)| v.as_slice());
            write!(line, " {} |", v.map_or("—".into(), fmt_located))?;
        }
        writeln!(md, "{line}")?;
        for (b, v) in &finals {
            for (s, other) in &references {
                let verdict = family.verdict(stats::rank_sum(v, other), SHIFT_WORDS);
                let name = match s {
                    Series::Baseline => "task-reward baseline".to_string(),
                    s => s.name(learner),
                };
                writeln!(
                    tests,
                    "{}",
                    test_row(
                        task,
                        &format!("{b} labels − {name}"),
                        &verdict,
                        &equivalence(task, v, other)
                    )
                )?;
            }
        }
    }
    writeln!(
        md,
        "\nEach budget's final returns against each reference series: the Hodges–Lehmann \
         shift with its exact 95 % interval, the two-sided rank-sum test (exact; the smallest p \
         it can give with m seeds against n is 2 / C(m + n, m), 0.1 at 3 against 3, where a \
         row shows a direction and no verdict), verdicts where p ≤ 0.05 raw and after Holm over this table:\n\n\
         {TESTS_HEAD}\n{}",
        tests.trim_end()
    )?;
    writeln!(md, "\n{}", family.summary())?;
    writeln!(
        md,
        "\n![Final return against the label budget](label-budget.png)"
    )?;
    Ok(md)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_comparison_of_ppo_and_sac_names_both_learners() {
        assert_eq!(learner_label(["PPO", "PPO"].into_iter()), "PPO");
        assert_eq!(learner_label(["SAC", "SAC"].into_iter()), "SAC");
        assert_eq!(learner_label(["PPO", "SAC"].into_iter()), "PPO or SAC");
        assert_eq!(learner_label(["SAC", "PPO"].into_iter()), "PPO or SAC");
        assert_eq!(learner_label(std::iter::empty()), "PPO");
    }

    #[test]
    fn the_model_ppo_last_received_is_from_the_last_round_that_trained_it() {
        // Round 0 trained on 90 pairs; rounds 1 and 2 were all ties, dropped: nothing trained.
        let csv = "outer,collected,pairs,ties,train_pairs,val_pairs,final_loss,\
                   final_train_accuracy,best_val_accuracy,val_accuracy_true,paper_val_accuracy,\
                   paper_val_accuracy_true,effective_flip_rate,pearson,spearman\n\
                   0,125,113,12,90,23,0.5,0.8,0.75,0.7,0.74,0.69,0.1,NaN,NaN\n\
                   1,125,0,125,0,0,NaN,NaN,NaN,NaN,NaN,NaN,NaN,NaN,NaN\n\
                   2,125,0,125,0,0,NaN,NaN,NaN,NaN,NaN,NaN,NaN,NaN,NaN\n";
        let rows: Vec<pbrl_results::OuterCsvRow> = csv::Reader::from_reader(csv.as_bytes())
            .deserialize()
            .collect::<std::result::Result<_, _>>()
            .unwrap();
        assert_eq!(last_trained_row(&rows).map(|o| o.outer), Some(0));
        assert_eq!(last_trained_row(&rows[1..]).map(|o| o.outer), None);
        assert_eq!(last_trained_row(&[]), None);
    }
}
