//! The labels a human teacher gave (issue 34; written by `pbrl label`, read by studies and
//! reports): a JSON-lines file, one [`LabelRecord`] per line, appended and
//! fsynced one by one, so that killing the server (or the machine) at any moment loses at most
//! the label being written. Reopening reads every complete line back; a last line cut short by
//! a kill is dropped (and cut off the file) before anything is appended after it.

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
use std::collections::HashSet;
use std::io::{Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// Which segment of a pair is preferred.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Preference {
    A,
    B,
    Equal,
}

impl Preference {
    /// The true-reward teacher's label: the higher return, `Equal` for a tie.
    pub fn of_returns(a: f64, b: f64) -> Self {
        if a > b {
            Preference::A
        } else if b > a {
            Preference::B
        } else {
            Preference::Equal
        }
    }
}

/// What the annotator chose, as the page shows it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Choice {
    Left,
    Right,
    Equal,
    CantTell,
}

/// One label given.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LabelRecord {
    pub pair: String,
    pub annotator: String,
    /// Which segment was drawn on the left (`a` or `b`; the page's sides are randomised per
    /// pair and annotator).
    pub left: Side,
    pub choice: Choice,
    /// The choice in the pair's terms: `a`, `b`, `equal`; none for "can't tell".
    pub preference: Option<Preference>,
    /// The true-reward teacher's label of the pair, beside it.
    pub synthetic: Preference,
    /// Milliseconds from the pair's first frame to the click.
    pub ms: u64,
}

/// A segment of a pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Side {
    A,
    B,
}

impl Choice {
    /// The choice in the pair's terms, given which segment was on the left.
    pub fn preference(self, left: Side) -> Option<Preference> {
        match (self, left) {
            (Choice::Left, Side::A) | (Choice::Right, Side::B) => Some(Preference::A),
            (Choice::Left, Side::B) | (Choice::Right, Side::A) => Some(Preference::B),
            (Choice::Equal, _) => Some(Preference::Equal),
            (Choice::CantTell, _) => None,
        }
    }
}

/// The labels file, open for appending.
#[derive(Debug)]
pub struct LabelStore {
    path: PathBuf,
    file: std::fs::File,
    labels: Vec<LabelRecord>,
    given: HashSet<(String, String)>,
}

impl LabelStore {
    /// Opens (or creates) the labels file at `path`, reading back what it holds.
    pub fn open(path: &Path) -> Result<Self> {
        let mut file = std::fs::OpenOptions::new()
            .create(true)
            .read(true)
            .append(true)
            .open(path)
            .with_context(|| format!("cannot open {}", path.display()))?;
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        let mut labels = Vec::new();
        let mut given = HashSet::new();
        let mut complete = 0;
        for (i, line) in text.split_inclusive('\n').enumerate() {
            if !line.ends_with('\n') {
                // A line cut short by a kill: it was never acknowledged.
                break;
            }
            let r: LabelRecord = serde_json::from_str(line.trim_end()).with_context(|| {
                format!("{}: line {}: not a label record", path.display(), i + 1)
            })?;
            if !given.insert((r.annotator.clone(), r.pair.clone())) {
                bail!(
                    "{}: line {}: a second label of pair {:?} by {:?}",
                    path.display(),
                    i + 1,
                    r.pair,
                    r.annotator
                );
            }
            complete += line.len();
            labels.push(r);
        }
        if complete < text.len() {
            file.set_len(complete as u64)
                .with_context(|| format!("cannot truncate {}", path.display()))?;
            file.seek(SeekFrom::End(0))?;
        }
        Ok(LabelStore {
            path: path.to_path_buf(),
            file,
            labels,
            given,
        })
    }

    /// Every label read or appended, in order.
    pub fn labels(&self) -> &[LabelRecord] {
        &self.labels
    }

    /// Whether `annotator` has labelled `pair`.
    pub fn has(&self, annotator: &str, pair: &str) -> bool {
        self.given
            .contains(&(annotator.to_string(), pair.to_string()))
    }

    /// Appends `r` and waits until it is on disk; a second label of the same pair by the same
    /// annotator is refused.
    pub fn append(&mut self, r: LabelRecord) -> Result<()> {
        if self.has(&r.annotator, &r.pair) {
            bail!("pair {:?} is already labelled by {:?}", r.pair, r.annotator);
        }
        let mut line = serde_json::to_vec(&r)?;
        line.push(b'\n');
        self.file
            .write_all(&line)
            .and_then(|()| self.file.sync_data())
            .with_context(|| format!("cannot write {}", self.path.display()))?;
        self.given.insert((r.annotator.clone(), r.pair.clone()));
        self.labels.push(r);
        Ok(())
    }
}

/// The complete labels of the file at `path`, read without opening it for writing (a server
/// may be appending to it: a last line still being written is not read). A missing file holds
/// none.
pub fn read_labels(path: &Path) -> Result<Vec<LabelRecord>> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(e).with_context(|| format!("cannot read {}", path.display())),
    };
    text.split_inclusive('\n')
        .filter(|l| l.ends_with('\n'))
        .enumerate()
        .map(|(i, l)| {
            serde_json::from_str(l.trim_end())
                .with_context(|| format!("{}: line {}: not a label record", path.display(), i + 1))
        })
        .collect()
}
