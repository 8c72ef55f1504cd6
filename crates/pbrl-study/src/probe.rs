//! `pbrl probe-reward`: what a study's reward model pays per step before the agent has learnt
//! anything — at initialisation (what the untrained control trains on) and after the first
//! preference round — over the transitions of that round's pairs, per seed of a task's ε = 0
//! cells. A task whose true reward is constant per step (CartPole, Acrobot, InvertedPendulum)
//! leaves PPO nothing to follow but this variation until an episode ends early; the probe
//! measures it. Nothing is written to a results directory.

use crate::cell::probe_first_round;
use crate::config::{RewardSource, Study};
use anyhow::{Result, bail};
use std::fmt::Write as _;

/// Quantiles and spread of one set of per-step rewards.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spread {
    pub min: f64,
    pub q10: f64,
    pub median: f64,
    pub q90: f64,
    pub max: f64,
    pub std: f64,
}

impl Spread {
    /// Nearest-rank quantiles; `None` for no value.
    pub fn of(values: &[f32]) -> Option<Spread> {
        if values.is_empty() {
            return None;
        }
        let mut v: Vec<f64> = values.iter().map(|&x| f64::from(x)).collect();
        v.sort_by(f64::total_cmp);
        let q = |p: f64| v[((p * (v.len() - 1) as f64).round()) as usize];
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / v.len() as f64;
        Some(Spread {
            min: v[0],
            q10: q(0.1),
            median: q(0.5),
            q90: q(0.9),
            max: v[v.len() - 1],
            std: var.sqrt(),
        })
    }
}

/// The probe of `task`'s ε = 0 learned cells of `study` (every seed, or those in `seeds`), as
/// a Markdown table: a row per seed and model (untrained, after round 1).
pub fn probe_table(
    study: &Study,
    task: &str,
    seeds: &[u64],
    device: &burn::tensor::Device,
    progress: &mut dyn FnMut(&str),
) -> Result<String> {
    let cells: Vec<_> = study
        .cells
        .iter()
        .filter(|c| {
            c.task.env_id == task
                && c.epsilon == 0.0
                && c.reward == RewardSource::Learned
                && c.sac.is_none()
                && (seeds.is_empty() || seeds.contains(&c.seed))
        })
        .collect();
    if cells.is_empty() {
        bail!(
            "{}: no ε = 0 PPO cell of {task:?}{} to probe",
            study.source.display(),
            if seeds.is_empty() {
                ""
            } else {
                " with those seeds"
            }
        );
    }
    let mut md = format!(
        "Per-step reward the PPO agent is paid (the reward model's scaled output) on the \
         transitions of the first round's pairs ({task}, ε = 0, study {}):\n\n\
         | seed | model | min | 10 % | median | 90 % | max | std |\n|---|---|---|---|---|---|---|---|\n",
        study.name
    );
    for c in cells {
        progress(&format!("{task} seed {}", c.seed));
        let (before, after) = probe_first_round(c, device)?;
        for (name, r) in [("untrained", before), ("after round 1", after)] {
            if let Some(s) = Spread::of(&r) {
                writeln!(
                    md,
                    "| {} | {name} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.4} |",
                    c.seed, s.min, s.q10, s.median, s.q90, s.max, s.std
                )?;
            }
        }
    }
    Ok(md)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spread_takes_nearest_rank_quantiles() {
        let v: Vec<f32> = (0..=10).map(|i| i as f32).collect();
        let s = Spread::of(&v).unwrap();
        assert_eq!(
            (s.min, s.q10, s.median, s.q90, s.max),
            (0.0, 1.0, 5.0, 9.0, 10.0)
        );
        assert!((s.std - 10f64.sqrt()).abs() < 1e-12);
        assert_eq!(Spread::of(&[]), None);
    }
}
