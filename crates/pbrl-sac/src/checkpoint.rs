//! Saving a SAC learner mid-run and resuming it, bit for bit: the resumed learner takes the
//! same steps, draws the same numbers and ends with the same weights as one never stopped.
//! (The SAC benchmarks' budgets take hours a seed, longer than a working session.)
//!
//! A checkpoint is a directory: the actor's and the critics' parameters with their Adam states
//! and the target critics (burnpack, full precision, `*.bpk`), the environment's history
//! (`history.bin`), every scalar (`state.json`, each `f64` as its bits, NaN included), the
//! caller's progress (`caller.json`: a benchmark's curve so far) and, where the history cannot
//! rebuild it, the replay buffer (`buffer.bin`, raw little-endian `f32`).
//!
//! The buffer is most of a checkpoint's bytes (80 bytes a step on Swimmer, against 16 for the
//! history), and while every transition in it was stored with the environment's reward and it
//! was never emptied, it is exactly what replaying the history stores: `resume` rebuilds it
//! there, checked against the saved (capacity, position, length). A learned reward or an
//! emptied buffer (appendix E) makes the learner write it. A checkpoint written with its
//! buffer (as all were before) is compared on resume with the rebuilt one, and a resumed
//! learner whose buffer is the history's leaves it out of its next checkpoints.
//!
//! Two states are not serialisable and are rebuilt instead, which `resume` checks:
//! - The random stream: `StdRng` hides its ChaCha state, so the learner counts the 32-bit words
//!   it draws ([`CountingRng`]) and `resume` advances a fresh generator from the same seed by as
//!   many (ChaCha's `BlockRng` takes one word per `u32`, two per `u64`, ⌈n/4⌉ per `n` bytes).
//! - The training environment: pbrl's environments do not expose their internal state (a Box2D
//!   world least of all), so the learner records its resets and the actions it sent, and
//!   `resume` replays them on a fresh environment (deterministic, as the parity fixtures show).
//!   The replayed observation must equal the saved one bit for bit, or `resume` refuses.

use rand::rngs::StdRng;
use rand::{Rng, TryRng};
use serde::{Deserialize, Serialize};
use std::convert::Infallible;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// `StdRng`, counting the 32-bit words drawn from it.
#[derive(Debug)]
pub struct CountingRng {
    inner: StdRng,
    words: u64,
}

impl CountingRng {
    pub fn new(inner: StdRng) -> Self {
        CountingRng { inner, words: 0 }
    }

    /// Words drawn since [`new`](Self::new) (or since the position [`advance`](Self::advance)
    /// restored).
    pub fn words(&self) -> u64 {
        self.words
    }

    /// Draws and discards `words` words: the generator is then where one that drew them is.
    pub fn advance(&mut self, words: u64) {
        let mut left = words;
        let mut chunk = [0u8; 4096];
        while left >= 1024 {
            self.inner.fill_bytes(&mut chunk);
            left -= 1024;
        }
        for _ in 0..left {
            self.inner.next_u32();
        }
        self.words += words;
    }
}

impl TryRng for CountingRng {
    type Error = Infallible;

    fn try_next_u32(&mut self) -> Result<u32, Infallible> {
        self.words += 1;
        self.inner.try_next_u32()
    }

    fn try_next_u64(&mut self) -> Result<u64, Infallible> {
        self.words += 2;
        self.inner.try_next_u64()
    }

    fn try_fill_bytes(&mut self, dst: &mut [u8]) -> Result<(), Infallible> {
        self.words += dst.len().div_ceil(4) as u64;
        self.inner.try_fill_bytes(dst)
    }
}

/// What the training environment was sent since it was made: its resets (the number of steps
/// before each, and its seed) and every action, flattened (the learner's `global_step` actions).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EnvHistory {
    pub resets: Vec<(u64, Option<u64>)>,
    pub actions: Vec<f64>,
}

#[derive(Debug, Error)]
pub enum CheckpointError {
    #[error("checkpoint {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("checkpoint {path}: {source}")]
    Record {
        path: PathBuf,
        source: burn::store::RecordError,
    },
    #[error("checkpoint {path}: {why}")]
    Invalid { path: PathBuf, why: String },
}

pub(crate) fn io(path: &Path) -> impl FnOnce(std::io::Error) -> CheckpointError + '_ {
    move |source| CheckpointError::Io {
        path: path.to_path_buf(),
        source,
    }
}

pub(crate) fn record(path: &Path) -> impl FnOnce(burn::store::RecordError) -> CheckpointError + '_ {
    move |source| CheckpointError::Record {
        path: path.to_path_buf(),
        source,
    }
}

pub(crate) fn invalid(path: &Path, why: impl Into<String>) -> CheckpointError {
    CheckpointError::Invalid {
        path: path.to_path_buf(),
        why: why.into(),
    }
}

/// An `f64` kept exactly (and NaN kept at all) in JSON: its bits.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
#[serde(transparent)]
pub(crate) struct Bits(u64);

impl From<f64> for Bits {
    fn from(x: f64) -> Self {
        Bits(x.to_bits())
    }
}

impl From<Bits> for f64 {
    fn from(b: Bits) -> f64 {
        f64::from_bits(b.0)
    }
}

/// `state.json`: every scalar of the learner, and what it must be resumed with.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct State {
    pub env_id: String,
    pub reset_seed: u64,
    pub config: serde_json::Value,
    pub obs_dim: usize,
    pub act_dim: usize,
    pub log_alpha: Bits,
    pub alpha: Bits,
    pub alpha_adam: (Bits, Bits, i32),
    pub obs: Vec<Bits>,
    pub global_step: usize,
    pub phase_step: usize,
    pub last_actor_loss: Bits,
    pub last_alpha_loss: Bits,
    pub episode: (Bits, usize),
    pub rng_words: u64,
    pub buffer: (usize, usize, usize),
    /// Whether the history rebuilds the buffer (`Sac`'s flag); absent, as in checkpoints
    /// written before buffers were rebuilt, it is decided on resume by comparing the two.
    #[serde(default)]
    pub buffer_in_history: Option<bool>,
    /// Whether `buffer.bin` was written (absent: it was).
    #[serde(default = "written")]
    pub buffer_file: bool,
    pub resets: Vec<(u64, Option<u64>)>,
    /// The history's length in steps: `global_step`, kept as the length `history.bin` is
    /// checked against.
    pub steps: u64,
}

fn written() -> bool {
    true
}

/// Little-endian bytes of `f32`s.
pub(crate) fn put_f32(out: &mut Vec<u8>, xs: &[f32]) {
    out.reserve(4 * xs.len());
    for x in xs {
        out.extend_from_slice(&x.to_le_bytes());
    }
}

/// Reads `n` little-endian `f32`s from `bytes` at `*at`.
pub(crate) fn take_f32(
    bytes: &[u8],
    at: &mut usize,
    n: usize,
    path: &Path,
) -> Result<Vec<f32>, CheckpointError> {
    let end = *at + 4 * n;
    let slice = bytes.get(*at..end).ok_or_else(|| {
        invalid(
            path,
            format!("{} bytes, shorter than its state says", bytes.len()),
        )
    })?;
    *at = end;
    Ok(slice
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")))
        .collect())
}

/// Writes `dir` through a sibling `dir.tmp` and renames: a run stopped while saving leaves the
/// previous checkpoint (as `dir`, or as `dir.old` if stopped between the two renames).
pub(crate) fn replace_dir(
    dir: &Path,
    write: impl FnOnce(&Path) -> Result<(), CheckpointError>,
) -> Result<(), CheckpointError> {
    let tmp = sibling(dir, "tmp");
    let old = sibling(dir, "old");
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(io(&tmp))?;
    }
    std::fs::create_dir_all(&tmp).map_err(io(&tmp))?;
    write(&tmp)?;
    if dir.exists() {
        if old.exists() {
            std::fs::remove_dir_all(&old).map_err(io(&old))?;
        }
        std::fs::rename(dir, &old).map_err(io(dir))?;
    }
    std::fs::rename(&tmp, dir).map_err(io(dir))?;
    if old.exists() {
        std::fs::remove_dir_all(&old).map_err(io(&old))?;
    }
    Ok(())
}

/// The checkpoint directory to read: `dir`, or `dir.old` when a save was stopped between its
/// renames; `None` when there is none.
pub fn existing(dir: &Path) -> Option<PathBuf> {
    let old = sibling(dir, "old");
    if dir.join("state.json").exists() {
        Some(dir.to_path_buf())
    } else if old.join("state.json").exists() {
        Some(old)
    } else {
        None
    }
}

/// The caller's progress saved with the learner in the checkpoint `dir`.
pub fn caller(dir: &Path) -> Result<serde_json::Value, CheckpointError> {
    let path = dir.join("caller.json");
    let text = std::fs::read_to_string(&path).map_err(io(&path))?;
    serde_json::from_str(&text).map_err(|e| invalid(&path, e.to_string()))
}

/// Removes a checkpoint and its siblings (a finished run's).
pub fn remove(dir: &Path) -> Result<(), CheckpointError> {
    for d in [dir.to_path_buf(), sibling(dir, "old"), sibling(dir, "tmp")] {
        if d.exists() {
            std::fs::remove_dir_all(&d).map_err(io(&d))?;
        }
    }
    Ok(())
}

fn sibling(dir: &Path, ext: &str) -> PathBuf {
    let mut name = dir.file_name().unwrap_or_default().to_os_string();
    name.push(".");
    name.push(ext);
    dir.with_file_name(name)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// Advancing a fresh generator by the words another drew puts it where that one is, for
    /// every mix of draws and every count around ChaCha's 64-word blocks.
    #[test]
    fn advance_reaches_the_same_position() {
        for n in [0usize, 1, 2, 3, 63, 64, 65, 127, 1023, 1024, 1025, 5000] {
            let mut a = CountingRng::new(StdRng::seed_from_u64(7));
            for i in 0..n {
                match i % 3 {
                    0 => {
                        a.next_u32();
                    }
                    1 => {
                        a.next_u64();
                    }
                    _ => {
                        let mut b = [0u8; 5];
                        a.fill_bytes(&mut b);
                    }
                }
            }
            let mut b = CountingRng::new(StdRng::seed_from_u64(7));
            b.advance(a.words());
            assert_eq!(a.words(), b.words());
            let next_a: Vec<u64> = (0..10).map(|_| a.next_u64()).collect();
            let next_b: Vec<u64> = (0..10).map(|_| b.next_u64()).collect();
            assert_eq!(next_a, next_b, "after {n} draws");
        }
    }

    /// And a miscount shows: one word off gives another stream.
    #[test]
    fn a_word_off_is_another_stream() {
        let mut a = CountingRng::new(StdRng::seed_from_u64(7));
        a.next_u64();
        let mut b = CountingRng::new(StdRng::seed_from_u64(7));
        b.advance(a.words() - 1);
        assert_ne!(a.next_u64(), b.next_u64());
    }
}
