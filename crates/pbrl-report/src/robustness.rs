//! `pbrl robustness`: which reward-learning methods keep their clean-label return under each
//! kind of label error (issue 36), from several results directories with a methods axis: the
//! first a grid of symmetric flips (its ε = 0 cells are every method's reference), the others
//! one of B-Pref's teachers each (their cells at ε = 0, the teacher being the error).
//!
//! Per task, for each error kind (flips at each ε > 0, then each teacher directory) and each
//! method, the Hodges–Lehmann shift of the method's final returns from its own ε = 0 returns,
//! with its exact interval corrected for the methods compared in that row (Bonferroni: level
//! 1 − 0.05/m), and a verdict: *keeps* where the corrected two-one-sided-tests interval (level
//! 1 − 2·0.05/m) lies inside the task's equivalence margin, *drops* (*rises*) where the
//! corrected 95 % interval lies below (above) 0, else *not decided*. A method whose ε = 0 agents
//! do not beat the constant control (its corrected interval above 0, over the methods) learns
//! nothing from clean labels there, and its verdicts are withheld. Beside them: each error
//! kind's ε-equivalent as measured (the cells' effective flip rate, or `label_error` under a
//! B-Pref teacher), the share of collected pairs left unlabelled (skipped queries, dropped
//! ties), and each method's CPU cost per cell.

use crate::family::fmt_interval;
use crate::report::{self, Series};
use crate::stats::{self, ALPHA};
use anyhow::{Context, Result};
use pbrl_results::{CellRecord, CellReward};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// One directory: its label and its cells.
struct Dir {
    label: String,
    records: Vec<CellRecord>,
}

/// An error kind: a directory's cells at one ε (the flips directory's ε > 0, a teacher's all).
struct Kind<'a> {
    name: String,
    dir: &'a Dir,
    epsilon: f64,
}

/// The final returns of `method`'s PbRL agents in `records` on `task` at `epsilon`.
fn finals(records: &[CellRecord], method: &str, task: &str, epsilon: f64) -> Vec<f64> {
    report::final_returns(&report::of_method(records, method), task)
        .into_iter()
        .find(|(s, _)| *s == Series::Pbrl { epsilon })
        .map(|(_, v)| v)
        .unwrap_or_default()
}

fn constant(records: &[CellRecord], task: &str) -> Vec<f64> {
    report::final_returns(records, task)
        .into_iter()
        .find(|(s, _)| *s == Series::Control(CellReward::Constant))
        .map(|(_, v)| v)
        .unwrap_or_default()
}

/// The mean over `records`' rounds of the labels' measured error: `label_error` where the
/// cells record it (a B-Pref teacher), else the effective flip rate.
fn measured_error<'a>(records: impl Iterator<Item = &'a CellRecord>) -> Option<f64> {
    let v: Vec<f64> = records
        .flat_map(|r| r.outer.iter())
        .map(|o| o.label_error.unwrap_or(o.effective_flip_rate))
        .filter(|x| x.is_finite())
        .collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// Whether `method` is a variant of another of `methods`: named `BASE_…` after one of them
/// (`unbiased_half` of `unbiased`: the same loss told a misspecified ε̂).
fn is_variant(method: &str, methods: &[String]) -> bool {
    methods
        .iter()
        .any(|b| b != method && method.starts_with(&format!("{b}_")))
}

/// One comparison's cell: the shift with its corrected interval and the verdict.
fn verdict(task: &str, a: &[f64], reference: &[f64], m: usize) -> String {
    if a.is_empty() {
        return "—".into();
    }
    if reference.is_empty() {
        return "no ε = 0 reference".into();
    }
    let level = 1.0 - ALPHA / m as f64;
    let Some(i) = stats::shift_interval(a, reference, level) else {
        let estimate = stats::rank_sum(a, reference).map_or(f64::NAN, |t| t.estimate);
        return format!("{estimate:.1} (no corrected interval at this n)");
    };
    let margin = stats::equivalence_margin(task);
    let tost = stats::shift_interval(a, reference, 1.0 - 2.0 * ALPHA / m as f64);
    let word = match (margin, tost) {
        (Some(mg), Some(t)) if t.low > -mg && t.high < mg => format!("**keeps** (±{mg})"),
        _ if i.high < 0.0 => "**drops**".to_string(),
        _ if i.low > 0.0 => "**rises**".to_string(),
        _ => "not decided".to_string(),
    };
    format!("{} {word}", fmt_interval(&i))
}

/// The report of `studies` (`(label, results directory)`, the flips grid first) in
/// `out/robustness.md`. Returns its path.
pub fn write_robustness(studies: &[(String, PathBuf)], out: &Path) -> Result<PathBuf> {
    anyhow::ensure!(
        !studies.is_empty(),
        "robustness: give the flips study first, then a directory per teacher"
    );
    let dirs: Vec<Dir> = studies
        .iter()
        .map(|(label, d)| {
            Ok(Dir {
                label: label.clone(),
                records: pbrl_results::read_study(d)?,
            })
        })
        .collect::<Result<_>>()?;
    for (d, (_, path)) in dirs.iter().zip(studies) {
        anyhow::ensure!(
            !report::methods(&d.records).is_empty(),
            "{}: no methods axis ([[methods]]); robustness compares methods",
            path.display()
        );
    }
    let md = render(&dirs)?;
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let path = out.join("robustness.md");
    pbrl_results::write_atomic(&path, md.as_bytes())?;
    Ok(path)
}

fn render(dirs: &[Dir]) -> Result<String> {
    let flips = &dirs[0];
    let mut methods: Vec<String> = Vec::new();
    for d in dirs {
        for m in report::methods(&d.records) {
            if !methods.contains(&m) {
                methods.push(m);
            }
        }
    }
    let mut kinds: Vec<Kind> = Vec::new();
    for (i, d) in dirs.iter().enumerate() {
        let mut eps: Vec<f64> = d
            .records
            .iter()
            .filter(|r| r.spec.reward.is_learned())
            .map(|r| r.spec.epsilon)
            .filter(|&e| i > 0 || e > 0.0)
            .collect();
        eps.sort_by(f64::total_cmp);
        eps.dedup();
        for e in eps {
            let name = if i == 0 || e > 0.0 {
                format!("{} ε = {e}", d.label)
            } else {
                d.label.clone()
            };
            kinds.push(Kind {
                name,
                dir: d,
                epsilon: e,
            });
        }
    }
    let mut md = format!(
        "# Which methods keep their clean-label return\n\nError kinds: {}; the reference of \
         every method is its own ε = 0 cells in `{}` (a method without any there: `bt`'s, which \
         is what a loss told ε̂ = k·ε computes at ε = 0). Methods: {}.\n\n\
         Each cell: the Hodges–Lehmann shift of the method's final returns under the error \
         from its ε = 0 returns, with its exact interval at 1 − 0.05/m (Bonferroni; m, the \
         methods of its family that ran in the row: the methods, or their variants, a method \
         named `BASE_…` after another being one, e.g. a misspecified ε̂), and a verdict: \
         **keeps** where the two one-sided tests' interval at 1 − 2·0.05/m lies inside the \
         task's equivalence margin, **drops** or **rises** where the corrected interval lies \
         below or above 0, else not decided. A method's verdicts are withheld on a task where \
         its ε = 0 agents do not beat the constant control (the corrected interval above 0, \
         over the methods with ε = 0 cells of their own; the others share `bt`'s).\n",
        kinds
            .iter()
            .map(|k| k.name.as_str())
            .collect::<Vec<_>>()
            .join(", "),
        flips.label,
        methods.join(", ")
    );
    let all: Vec<&CellRecord> = dirs.iter().flat_map(|d| d.records.iter()).collect();
    let mut tasks: Vec<String> = Vec::new();
    for d in dirs {
        for t in report::tasks(&d.records) {
            if !tasks.contains(&t) {
                tasks.push(t);
            }
        }
    }
    for task in &tasks {
        writeln!(md, "\n## {task}\n")?;
        // Each method's own ε = 0 returns, read once; a method without any is measured
        // against `bt`'s.
        let clean: Vec<Vec<f64>> = methods
            .iter()
            .map(|meth| finals(&flips.records, meth, task, 0.0))
            .collect();
        let bt = finals(&flips.records, "bt", task, 0.0);
        let own_of = |meth: &str| &clean[methods.iter().position(|x| x == meth).unwrap()];
        let reference = |meth: &str| -> &[f64] {
            let own = own_of(meth);
            if own.is_empty() { &bt } else { own }
        };
        let control = constant(&flips.records, task);
        // Which methods learn from clean labels here at all: a test per method with ε = 0 cells
        // of its own (the others share `bt`'s, and its verdict), corrected over those.
        let m = clean.iter().filter(|v| !v.is_empty()).count().max(1);
        let learns: Vec<(String, String, bool)> = methods
            .iter()
            .map(|meth| {
                let r = reference(meth);
                match stats::shift_interval(r, &control, 1.0 - ALPHA / m as f64) {
                    _ if control.is_empty() || r.is_empty() => (
                        meth.clone(),
                        "— (no constant control or no ε = 0 cells)".into(),
                        true,
                    ),
                    Some(i) => (meth.clone(), fmt_interval(&i), i.low > 0.0),
                    None => (
                        meth.clone(),
                        "no corrected interval at this n".into(),
                        false,
                    ),
                }
            })
            .collect();
        let cols = methods.join(" | ");
        let rule = "|---".repeat(methods.len() + 1);
        writeln!(
            md,
            "Median final return (seeds' median with its interval):\n\n| error | {cols} |\n{rule}|"
        )?;
        let median_row = |name: &str, get: &dyn Fn(&str) -> Vec<f64>| {
            let cells: Vec<String> = methods
                .iter()
                .map(|meth| {
                    let v = get(meth);
                    if v.is_empty() {
                        "—".into()
                    } else {
                        report::fmt_located(&v)
                    }
                })
                .collect();
            format!("| {name} | {} |", cells.join(" | "))
        };
        let own_clean: Vec<String> = clean
            .iter()
            .map(|own| {
                if own.is_empty() {
                    "— (measured against `bt`'s)".into()
                } else {
                    report::fmt_located(own)
                }
            })
            .collect();
        writeln!(md, "| none (ε = 0) | {} |", own_clean.join(" | "))?;
        for k in &kinds {
            writeln!(
                md,
                "{}",
                median_row(&k.name, &|meth| finals(
                    &k.dir.records,
                    meth,
                    task,
                    k.epsilon
                ))
            )?;
        }
        if !control.is_empty() {
            writeln!(
                md,
                "\nPPO on a constant reward (no preferences): {}.",
                report::fmt_located(&control)
            )?;
        }
        writeln!(
            md,
            "\nε = 0 − constant control [interval corrected over the {m} method(s) with ε = 0 \
             cells of their own]: {}.\n",
            learns
                .iter()
                .map(|(meth, s, ok)| format!(
                    "`{meth}` {s}{}",
                    if *ok { "" } else { " (does not beat it)" }
                ))
                .collect::<Vec<_>>()
                .join("; ")
        )?;
        writeln!(
            md,
            "Shift from the method's ε = 0 return [corrected interval] and verdict:\n\n| error | \
             measured label error | {cols} |\n|---{rule}|"
        )?;
        for k in &kinds {
            let here: Vec<&CellRecord> = k
                .dir
                .records
                .iter()
                .filter(|r| {
                    r.spec.task.env_id == *task
                        && r.spec.reward.is_learned()
                        && r.spec.epsilon == k.epsilon
                })
                .collect();
            let err = measured_error(here.iter().copied())
                .map_or("—".to_string(), |e| format!("{e:.3}"));
            let (collected, labelled) = here
                .iter()
                .flat_map(|r| r.outer.iter())
                .fold((0, 0), |(c, l), o| (c + o.collected, l + o.pairs));
            let err = if collected > labelled {
                format!(
                    "{err}; {:.0} % unlabelled",
                    100.0 * (collected - labelled) as f64 / collected as f64
                )
            } else {
                err
            };
            // The row's two families, each corrected over the methods of it that ran here:
            // the methods, and their variants (a misspecified ε̂).
            let ran = |meth: &str| !finals(&k.dir.records, meth, task, k.epsilon).is_empty();
            let family_size = |variant: bool| {
                methods
                    .iter()
                    .filter(|x| is_variant(x, &methods) == variant && ran(x))
                    .count()
                    .max(1)
            };
            let cells: Vec<String> = learns
                .iter()
                .map(|(meth, _, ok)| {
                    let a = finals(&k.dir.records, meth, task, k.epsilon);
                    if a.is_empty() {
                        "—".into()
                    } else if !ok {
                        "withheld".into()
                    } else {
                        let m = family_size(is_variant(meth, &methods));
                        verdict(task, &a, reference(meth), m)
                    }
                })
                .collect();
            writeln!(md, "| {} | {err} | {} |", k.name, cells.join(" | "))?;
        }
    }
    writeln!(
        md,
        "\n## Cost per cell\n\nCPU hours per cell (the cells' `cpu_secs`; wall time where a \
         cell has none), mean over every directory's cells of the method:\n\n| method | cells | \
         CPU hours per cell |\n|---|---|---|"
    )?;
    for meth in &methods {
        let cells: Vec<&&CellRecord> = all
            .iter()
            .filter(|r| r.spec.method.as_deref() == Some(meth.as_str()))
            .collect();
        let secs: f64 = cells
            .iter()
            .map(|r| r.meta.cpu_secs.unwrap_or(r.meta.wall_secs))
            .sum();
        writeln!(
            md,
            "| {meth} | {} | {:.3} |",
            cells.len(),
            secs / 3600.0 / cells.len().max(1) as f64
        )?;
    }
    Ok(md)
}
