//! Pairs to label: a JSON-lines file of [`PairRecord`]s, each two segments of one task with the
//! environment states a drawing needs and their true returns, and the synthetic teacher's label
//! (the true-reward teacher's, which a human's labels are measured against).

use anyhow::{Context, Result, bail, ensure};
use pbrl_envs::{Action, Env, make};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::Path;

/// One segment as the page shows it: the states before each step and after the last
/// (`Env::state`), and its true return; and, where recorded (every pairs file pbrl writes;
/// absent from hand-made ones), what a reward model learns from: the actions taken from each
/// state but the last (the page draws LunarLander's engines from them), the observations
/// before each step and after the last, the per-step rewards, and whether the episode ended in
/// the segment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SegmentRecord {
    pub states: Vec<Vec<f64>>,
    #[serde(rename = "return")]
    pub ret: f64,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub actions: Vec<Action>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub obs: Vec<Vec<f64>>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub rewards: Vec<f64>,
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub ended: bool,
}

impl SegmentRecord {
    /// Whether the segment carries what a reward model learns from (its observations, actions
    /// and rewards), not only what the page draws.
    pub fn learnable(&self) -> bool {
        !self.actions.is_empty()
    }

    /// Its lengths are consistent: one action and one reward per step, one state and one
    /// observation before each step and after the last; `Err` says which is not.
    fn check(&self) -> std::result::Result<(), String> {
        if self.actions.is_empty() && self.obs.is_empty() && self.rewards.is_empty() {
            return Ok(());
        }
        let steps = self.actions.len();
        for (what, got, want) in [
            ("states", self.states.len(), steps + 1),
            ("observations", self.obs.len(), steps + 1),
            ("rewards", self.rewards.len(), steps),
        ] {
            if got != want {
                return Err(format!("{got} {what} for {steps} actions (want {want})"));
            }
        }
        Ok(())
    }
}

pub use pbrl_results::labels::Preference;

/// One pair of a labelling campaign.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PairRecord {
    /// Unique within its file.
    pub id: String,
    pub env_id: String,
    /// The reset seed of both segments' episodes (LunarLander's terrain is drawn from it).
    pub seed: u64,
    pub a: SegmentRecord,
    pub b: SegmentRecord,
    /// The true-reward teacher's label.
    pub synthetic: Preference,
}

/// Reads a pairs file; an error names the file and the line (a malformed record, a duplicate
/// id, a task pbrl cannot draw, a segment without states).
pub fn read_pairs(path: &Path) -> Result<Vec<PairRecord>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut out: Vec<PairRecord> = Vec::new();
    let mut seen = std::collections::HashSet::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let at = || format!("{}: line {}", path.display(), i + 1);
        let p: PairRecord = serde_json::from_str(line).with_context(at)?;
        if !seen.insert(p.id.clone()) {
            bail!("{}: pair id {:?} appears twice", at(), p.id);
        }
        ensure!(
            pbrl_envs::render::DRAWN.contains(&p.env_id.as_str()),
            "{}: pair {:?}: pbrl draws no {} (it draws {})",
            at(),
            p.id,
            p.env_id,
            pbrl_envs::render::DRAWN.join(", ")
        );
        for (side, s) in [("a", &p.a), ("b", &p.b)] {
            ensure!(
                !s.states.is_empty(),
                "{}: pair {:?}: segment {side} has no state",
                at(),
                p.id
            );
            if let Err(e) = s.check() {
                bail!("{}: pair {:?}: segment {side}: {e}", at(), p.id);
            }
        }
        out.push(p);
    }
    ensure!(!out.is_empty(), "{} holds no pair", path.display());
    Ok(out)
}

/// Writes `pairs` as a pairs file (one JSON object per line), atomically: into `PATH.tmp`,
/// fsynced, then renamed, so that a reader (a labelling server polling a running cell's
/// directory) sees the whole file or none of it.
pub fn write_pairs(path: &Path, pairs: &[PairRecord]) -> Result<()> {
    let tmp = path.with_file_name(format!(
        "{}.tmp",
        path.file_name().unwrap_or_default().to_string_lossy()
    ));
    let mut f =
        std::fs::File::create(&tmp).with_context(|| format!("cannot create {}", tmp.display()))?;
    for p in pairs {
        serde_json::to_writer(&mut f, p)?;
        f.write_all(b"\n")?;
    }
    f.sync_all()
        .with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, path)
        .with_context(|| format!("cannot rename {} to {}", tmp.display(), path.display()))
}

/// One segment of `len` steps at most from `reset(seed)` of a freshly made `env_id`, acted by
/// `policy`, with its states, observations, actions and rewards.
pub fn record_segment(
    env: &mut dyn Env,
    seed: u64,
    len: usize,
    policy: &mut dyn FnMut(&[f64]) -> Action,
) -> SegmentRecord {
    let (first, _) = env.reset(Some(seed));
    let mut rec = SegmentRecord {
        states: vec![env.state()],
        ret: 0.0,
        actions: Vec::new(),
        obs: vec![first],
        rewards: Vec::new(),
        ended: false,
    };
    for _ in 0..len {
        let a = policy(rec.obs.last().expect("the first observation"));
        let s = env.step(&a);
        rec.ret += s.reward;
        rec.actions.push(a);
        rec.rewards.push(s.reward);
        rec.states.push(env.state());
        rec.obs.push(s.obs);
        if s.terminated || s.truncated {
            rec.ended = true;
            break;
        }
    }
    rec
}

/// `count` pairs of `env_id` acted uniformly at random, each pair's two segments from one reset
/// seed (drawn from `rng`, as a study's preference round draws them), `len` steps at most; ids
/// `"{prefix}{k}"`.
pub fn random_pairs(
    env_id: &str,
    count: usize,
    len: usize,
    rng: &mut StdRng,
    prefix: &str,
) -> Result<Vec<PairRecord>> {
    let mut env = make(env_id)?;
    pbrl_envs::render::Renderer::new(env_id, 0)?;
    let space = env.action_space().clone();
    let mut out = Vec::with_capacity(count);
    for k in 0..count {
        let seed = rng.random_range(0..=65534u64);
        let mut act_rng = StdRng::seed_from_u64(rng.random::<u64>());
        let mut policy = |_: &[f64]| space.sample(&mut act_rng);
        let a = record_segment(&mut *env, seed, len, &mut policy);
        let b = record_segment(&mut *env, seed, len, &mut policy);
        out.push(PairRecord {
            id: format!("{prefix}{k}"),
            env_id: env_id.to_string(),
            seed,
            synthetic: Preference::of_returns(a.ret, b.ret),
            a,
            b,
        });
    }
    Ok(out)
}
