//! TensorBoard event files of a cell's learning curves, under CleanRL's tag names.
//!
//! `tb/<agent>/events.out.tfevents.<secs>.pbrl` in a cell's directory, one run per agent (the
//! PbRL agent, the task-reward baseline), made from the cell's CSVs by [`write_cell_events`]:
//! the CSVs stay the record, and the event files are a view of them, so a recorded directory
//! (gzipped CSVs included) and a running cell give the same scalars.
//!
//! Written by hand: the one maintained crate (tboard 0.1.1) needs `protoc` at build time, and
//! tensorboard-rs is unmaintained since 2022, while the format is small. An event file is a
//! sequence of TFRecords (tensorflow/core/lib/io/record_writer.cc): `u64` length (little
//! endian), `u32` masked CRC32C of those 8 bytes, the payload, `u32` masked CRC32C of the
//! payload; a masked CRC is `((crc >> 15) | (crc << 17)) + 0xa282ead8`. Each payload is an
//! `Event` protocol buffer (tensorflow/core/util/event.proto): `wall_time` (1, double), `step`
//! (2, int64), `file_version` (3, string: "brain.Event:2" in the first record) or `summary`
//! (5): `Summary.value` (1, repeated) of `tag` (1, string) and `simple_value` (2, float), or,
//! for text, `metadata` (9: `plugin_data` (1) with `plugin_name` (1) "text") and `tensor` (8: a
//! `TensorProto` of `dtype` (1) DT_STRING = 7, `tensor_shape` (2) with one `dim` (2) of `size`
//! (1) 1, and `string_val` (8)), which is what `torch.utils.tensorboard`'s `add_text` writes.
//! A reader stops at a torn last record, so a cell killed mid-write loses only that record.

use anyhow::{Context, Result};
use std::collections::VecDeque;
use std::io::Write;
use std::path::{Path, PathBuf};

fn masked_crc(bytes: &[u8]) -> u32 {
    let crc = crc32c::crc32c(bytes);
    (crc.rotate_right(15)).wrapping_add(0xa282_ead8)
}

/// A protocol-buffer message being written: fields in field-number order.
#[derive(Default)]
struct Message(Vec<u8>);

impl Message {
    fn varint(&mut self, mut v: u64) {
        loop {
            let byte = (v & 0x7f) as u8;
            v >>= 7;
            if v == 0 {
                self.0.push(byte);
                return;
            }
            self.0.push(byte | 0x80);
        }
    }

    fn key(&mut self, field: u32, wire: u8) {
        self.varint((u64::from(field) << 3) | u64::from(wire));
    }

    fn double(&mut self, field: u32, v: f64) {
        self.key(field, 1);
        self.0.extend_from_slice(&v.to_le_bytes());
    }

    fn float(&mut self, field: u32, v: f32) {
        self.key(field, 5);
        self.0.extend_from_slice(&v.to_le_bytes());
    }

    fn int(&mut self, field: u32, v: i64) {
        self.key(field, 0);
        self.varint(v as u64);
    }

    fn bytes(&mut self, field: u32, v: &[u8]) {
        self.key(field, 2);
        self.varint(v.len() as u64);
        self.0.extend_from_slice(v);
    }

    fn message(&mut self, field: u32, m: Message) {
        self.bytes(field, &m.0);
    }
}

/// One value of a summary: a scalar, or a text entry.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    Scalar(f32),
    Text(String),
}

fn event(wall_time: f64, step: i64, tag: &str, value: &Value) -> Vec<u8> {
    let mut v = Message::default();
    match value {
        Value::Scalar(x) => {
            v.bytes(1, tag.as_bytes());
            v.float(2, *x);
        }
        Value::Text(text) => {
            v.bytes(1, format!("{tag}/text_summary").as_bytes());
            let mut tensor = Message::default();
            tensor.int(1, 7); // DT_STRING
            let mut dim = Message::default();
            dim.int(1, 1);
            let mut shape = Message::default();
            shape.message(2, dim);
            tensor.message(2, shape);
            tensor.bytes(8, text.as_bytes());
            v.message(8, tensor);
            let mut plugin = Message::default();
            plugin.bytes(1, b"text");
            let mut metadata = Message::default();
            metadata.message(1, plugin);
            v.message(9, metadata);
        }
    }
    let mut summary = Message::default();
    summary.message(1, v);
    let mut e = Message::default();
    e.double(1, wall_time);
    e.int(2, step);
    e.message(5, summary);
    e.0
}

/// An event file being written, a record at a time.
#[derive(Debug)]
pub struct EventWriter {
    file: std::io::BufWriter<std::fs::File>,
    path: PathBuf,
}

impl EventWriter {
    /// Creates `dir/events.out.tfevents.<wall_time>.pbrl` (and `dir`), its first record the
    /// file version.
    pub fn create(dir: &Path, wall_time: f64) -> Result<Self> {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let path = dir.join(format!("events.out.tfevents.{}.pbrl", wall_time as u64));
        let file = std::fs::File::create(&path)
            .with_context(|| format!("cannot create {}", path.display()))?;
        let mut w = EventWriter {
            file: std::io::BufWriter::new(file),
            path,
        };
        let mut e = Message::default();
        e.double(1, wall_time);
        e.bytes(3, b"brain.Event:2");
        w.record(&e.0)?;
        Ok(w)
    }

    fn record(&mut self, payload: &[u8]) -> Result<()> {
        let len = (payload.len() as u64).to_le_bytes();
        let mut r = Vec::with_capacity(payload.len() + 16);
        r.extend_from_slice(&len);
        r.extend_from_slice(&masked_crc(&len).to_le_bytes());
        r.extend_from_slice(payload);
        r.extend_from_slice(&masked_crc(payload).to_le_bytes());
        self.file
            .write_all(&r)
            .with_context(|| format!("cannot write {}", self.path.display()))
    }

    /// Appends one value at `step`.
    pub fn add(&mut self, wall_time: f64, step: i64, tag: &str, value: &Value) -> Result<()> {
        self.record(&event(wall_time, step, tag, value))
    }

    /// Writes what is buffered, so that a reader sees every whole record so far.
    pub fn flush(&mut self) -> Result<()> {
        self.file
            .flush()
            .with_context(|| format!("cannot write {}", self.path.display()))
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// The columns of a curves file (`ppo.csv`, `sac.csv`) and the tags they are written under:
/// CleanRL's where CleanRL logs the quantity, `eval/episodic_return` for the evaluation.
pub const CURVE_TAGS: &[(&str, &str)] = &[
    ("eval_mean", "eval/episodic_return"),
    // The mean true return of the training episodes that ended since the previous row, for a
    // cell recorded without `episodes.csv` (CleanRL logs each episode, as `episodes.csv` does).
    ("train_return_mean", "charts/episodic_return"),
    ("learning_rate", "charts/learning_rate"),
    ("value_loss", "losses/value_loss"),
    ("policy_loss", "losses/policy_loss"),
    ("entropy", "losses/entropy"),
    ("old_approx_kl", "losses/old_approx_kl"),
    ("approx_kl", "losses/approx_kl"),
    ("clip_fraction", "losses/clipfrac"),
    ("explained_variance", "losses/explained_variance"),
    ("qf1_value", "losses/qf1_values"),
    ("qf2_value", "losses/qf2_values"),
    ("qf1_loss", "losses/qf1_loss"),
    ("qf2_loss", "losses/qf2_loss"),
    ("actor_loss", "losses/actor_loss"),
    ("alpha", "losses/alpha"),
    ("alpha_loss", "losses/alpha_loss"),
];

/// The columns of `outer.csv` and their tags (the PbRL agent's run, at its step count when the
/// outer iteration's training ended).
pub const OUTER_TAGS: &[(&str, &str)] = &[
    ("final_train_accuracy", "reward_model/train_accuracy"),
    ("best_val_accuracy", "reward_model/val_accuracy"),
    ("val_accuracy_true", "reward_model/val_accuracy_true"),
    ("pearson", "reward_model/pearson"),
    ("pairs", "preferences/labelled"),
    ("ties", "preferences/ties"),
];

/// A CSV file as header and records of strings (from `path` or `path.gz`, or from bytes).
struct Table {
    header: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Table {
    fn read(path: &Path) -> Result<Self> {
        let bytes = crate::read_maybe_gz(path)?;
        Self::parse(&bytes).with_context(|| format!("{}", path.display()))
    }

    fn parse(bytes: &[u8]) -> Result<Self> {
        let mut r = ::csv::Reader::from_reader(bytes);
        let header = r
            .headers()
            .context("no header")?
            .iter()
            .map(String::from)
            .collect();
        let rows = r
            .records()
            .map(|rec| rec.map(|rec| rec.iter().map(String::from).collect()))
            .collect::<std::result::Result<_, _>>()
            .context("a row cannot be read")?;
        Ok(Table { header, rows })
    }

    fn col(&self, name: &str) -> Option<usize> {
        self.header.iter().position(|h| h == name)
    }

    fn num(&self, row: &[String], name: &str) -> Option<f64> {
        self.col(name)
            .and_then(|i| row.get(i))
            .and_then(|v| v.parse().ok())
    }

    fn text<'r>(&self, row: &'r [String], name: &str) -> Option<&'r str> {
        self.col(name).and_then(|i| row.get(i)).map(String::as_str)
    }
}

/// A tag and its value.
type Scalar = (&'static str, f64);

/// A CSV row's agent, step and scalars.
type Row<S> = (String, i64, S);

/// A row of a curves file: its agent, its step, and its scalars `(tag, value)` (NaN values,
/// a column with nothing to say at that row, left out). `episodes`: the cell records its
/// episodes one by one, so the row's mean return is not written.
fn curve_row(t: &Table, row: &[String], episodes: bool) -> Result<Row<Vec<Scalar>>> {
    let agent = t
        .text(row, "agent")
        .context("a curves row without an agent")?;
    let step = t
        .text(row, "steps")
        .and_then(|v| v.parse().ok())
        .context("a curves row without a step count")?;
    let mut out: Vec<(&'static str, f64)> = CURVE_TAGS
        .iter()
        .filter_map(|(col, tag)| t.num(row, col).map(|v| (*tag, v)))
        .collect();
    if let (Some(q1), Some(q2)) = (t.num(row, "qf1_loss"), t.num(row, "qf2_loss")) {
        // CleanRL's SAC logs the mean of the two critics' losses as losses/qf_loss.
        out.push(("losses/qf_loss", (q1 + q2) / 2.0));
    }
    out.retain(|(tag, v)| v.is_finite() && !(episodes && *tag == "charts/episodic_return"));
    Ok((agent.to_string(), step, out))
}

/// An `episodes.csv` row: its agent, step, and CleanRL's two scalars of an episode.
fn episode_row(t: &Table, row: &[String]) -> Option<Row<[Scalar; 2]>> {
    Some((
        t.text(row, "agent")?.to_string(),
        t.text(row, "steps")?.parse().ok()?,
        [
            ("charts/episodic_return", t.num(row, "episodic_return")?),
            ("charts/episodic_length", t.num(row, "episodic_length")?),
        ],
    ))
}

/// The SPS of a `timing.csv` row (PPO's; SAC's timing has none).
fn timing_row(t: &Table, row: &[String]) -> Option<f64> {
    t.num(row, "sps").filter(|v| v.is_finite())
}

/// The scalars of an `outer.csv` row (the PbRL agent's run).
fn outer_row(t: &Table, row: &[String]) -> Vec<(&'static str, f64)> {
    let mut out: Vec<(&'static str, f64)> = OUTER_TAGS
        .iter()
        .filter_map(|(col, tag)| t.num(row, col).map(|v| (*tag, v)))
        .collect();
    if let (Some(rate), Some(c), Some(ties)) = (
        t.num(row, "effective_flip_rate"),
        t.num(row, "collected"),
        t.num(row, "ties"),
    ) {
        // The rate is over the pairs that are not ties: the count of flipped labels.
        out.push(("preferences/flipped", (rate * (c - ties)).round()));
    }
    out.retain(|(_, v)| v.is_finite());
    out
}

/// CleanRL's `hyperparameters` text: a Markdown table of every key of the cell's
/// `config.toml` (nested tables as dotted keys).
pub fn hyperparameters(dir: &Path) -> Result<String> {
    let path = dir.join(crate::CONFIG);
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("cannot read {}", path.display()))?;
    let value: toml::Table =
        toml::from_str(&text).with_context(|| format!("{}: not TOML", path.display()))?;
    let mut rows = Vec::new();
    fn walk(prefix: &str, t: &toml::Table, rows: &mut Vec<String>) {
        for (k, v) in t {
            let key = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            match v {
                toml::Value::Table(inner) => walk(&key, inner, rows),
                v => rows.push(format!("|{key}|{v}|")),
            }
        }
    }
    walk("", &value, &mut rows);
    Ok(format!("|param|value|\n|-|-|\n{}", rows.join("\n")))
}

/// One agent's `episodes.csv` rows not yet handed over, with their steps.
type EpisodeQueue<'t> = VecDeque<(i64, &'t [String])>;

/// Writes the event files of the cell in `dir` from its CSVs into `dir/tb/<agent>/` (replacing
/// earlier ones), the hyper-parameters first; returns their paths. `wall_time` is the time the
/// events are stamped with (seconds since the epoch). The rows go through [`LiveEvents`] in
/// the order a running cell hands them over, so the files are the ones the cell wrote as it ran
/// (its wall times aside): outer iteration d's reward-model row before that iteration's curves
/// rows; each curves row after its agent's episodes that ended up to its step, and before its
/// `timing.csv` row.
pub fn write_cell_events(dir: &Path, wall_time: f64) -> Result<Vec<PathBuf>> {
    let curves_file = ["ppo.csv", "sac.csv"]
        .into_iter()
        .find(|f| dir.join(f).is_file() || dir.join(format!("{f}.gz")).is_file())
        .with_context(|| format!("{}: no ppo.csv or sac.csv", dir.display()))?;
    let curves = Table::read(&dir.join(curves_file))?;
    let timing = Table::read(&dir.join("timing.csv")).ok();
    let outer = Table::read(&dir.join("outer.csv")).ok();
    let episodes = Table::read(&dir.join("episodes.csv")).ok();
    let mut live = LiveEvents::create(dir, Some(wall_time))?;
    live.episodes = episodes.is_some();
    // Each agent's episodes in file order (their steps never decrease).
    let mut queues: Vec<(String, EpisodeQueue)> = Vec::new();
    if let Some(e) = &episodes {
        for r in &e.rows {
            let Some((agent, step, _)) = episode_row(e, r) else {
                continue;
            };
            match queues.iter_mut().find(|(a, _)| *a == agent) {
                Some((_, q)) => q.push_back((step, r)),
                None => queues.push((agent, VecDeque::from([(step, r.as_slice())]))),
            }
        }
    }
    let outer_rows = outer.as_ref().map_or(&[][..], |o| &o.rows[..]);
    let mut next_outer = 0;
    for (i, row) in curves.rows.iter().enumerate() {
        let (agent, step, _) = curve_row(&curves, row, live.episodes)
            .with_context(|| format!("{}: {curves_file}", dir.display()))?;
        let d = curves.num(row, "outer").unwrap_or(0.0);
        if let Some(o) = &outer {
            while next_outer < outer_rows.len()
                && o.num(&outer_rows[next_outer], "outer").unwrap_or(0.0) <= d
            {
                live.row("outer.csv", o, &outer_rows[next_outer])?;
                next_outer += 1;
            }
        }
        if let (Some(e), Some((_, q))) = (&episodes, queues.iter_mut().find(|(a, _)| *a == agent)) {
            while let Some((_, r)) = q.pop_front_if(|(s, _)| *s <= step) {
                live.row("episodes.csv", e, r)?;
            }
        }
        live.row(curves_file, &curves, row)?;
        if let Some(t) = &timing
            && let Some(r) = t.rows.get(i)
        {
            live.row("timing.csv", t, r)?;
        }
    }
    if let Some(o) = &outer {
        for r in &outer_rows[next_outer..] {
            live.row("outer.csv", o, r)?;
        }
    }
    live.finish()
}

/// The event files of a running cell, written as its CSV rows are made (the same scalars as
/// [`write_cell_events`] makes of the finished CSVs, stamped with the time each arrives).
#[derive(Debug)]
pub struct LiveEvents {
    tb: PathBuf,
    text: String,
    /// `None`: the clock; `Some(t)`: every event stamped `t`.
    wall_time: Option<f64>,
    writers: Vec<(String, EventWriter)>,
    /// The last curves row's agent and step (its `timing.csv` row follows it).
    last: Option<(String, i64)>,
    pbrl_step: i64,
    /// The cell records its episodes one by one (`episodes.csv`).
    episodes: bool,
}

fn now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

impl LiveEvents {
    /// For the cell in `dir` (its `config.toml` written): clears `dir/tb`.
    pub fn create(dir: &Path, wall_time: Option<f64>) -> Result<Self> {
        let tb = dir.join("tb");
        if tb.exists() {
            std::fs::remove_dir_all(&tb)
                .with_context(|| format!("cannot clear {}", tb.display()))?;
        }
        Ok(LiveEvents {
            tb,
            text: hyperparameters(dir)?,
            wall_time,
            writers: Vec::new(),
            last: None,
            pbrl_step: 0,
            episodes: false,
        })
    }

    fn time(&self) -> f64 {
        self.wall_time.unwrap_or_else(now)
    }

    fn writer(&mut self, agent: &str) -> Result<&mut EventWriter> {
        if let Some(i) = self.writers.iter().position(|(a, _)| a == agent) {
            return Ok(&mut self.writers[i].1);
        }
        let t = self.time();
        let mut w = EventWriter::create(&self.tb.join(agent), t)?;
        w.add(t, 0, "hyperparameters", &Value::Text(self.text.clone()))?;
        self.writers.push((agent.to_string(), w));
        Ok(&mut self.writers.last_mut().expect("just pushed").1)
    }

    /// One scalar of `agent`'s run.
    pub fn scalar(&mut self, agent: &str, step: i64, tag: &str, v: f64) -> Result<()> {
        let t = self.time();
        self.writer(agent)?
            .add(t, step, tag, &Value::Scalar(v as f32))
    }

    /// Rows of the cell's file `file` as they are made: `csv` is that file's header and the
    /// new rows (`ppo.csv`/`sac.csv`, then the same rows' `timing.csv`; `outer.csv`).
    pub fn rows(&mut self, file: &str, csv: &[u8]) -> Result<()> {
        let t = Table::parse(csv).with_context(|| format!("a live row of {file}"))?;
        if file == "episodes.csv" {
            self.episodes = true;
        }
        for row in &t.rows {
            self.row(file, &t, row)?;
        }
        for (_, w) in &mut self.writers {
            w.flush()?;
        }
        Ok(())
    }

    /// One row of the cell's file `file` (whose header `t` holds).
    fn row(&mut self, file: &str, t: &Table, row: &[String]) -> Result<()> {
        match file {
            "ppo.csv" | "sac.csv" => {
                let (agent, step, scalars) = curve_row(t, row, self.episodes)?;
                for (tag, v) in scalars {
                    self.scalar(&agent, step, tag, v)?;
                }
                if agent == "pbrl" {
                    self.pbrl_step = step;
                }
                self.last = Some((agent, step));
            }
            "episodes.csv" => {
                if let Some((agent, step, values)) = episode_row(t, row) {
                    for (tag, v) in values {
                        self.scalar(&agent, step, tag, v)?;
                    }
                }
            }
            "timing.csv" => {
                if let (Some(sps), Some((agent, step))) = (timing_row(t, row), self.last.clone()) {
                    self.scalar(&agent, step, "charts/SPS", sps)?;
                }
            }
            "outer.csv" => {
                for (tag, v) in outer_row(t, row) {
                    self.scalar("pbrl", self.pbrl_step, tag, v)?;
                }
            }
            _ => {}
        }
        Ok(())
    }

    /// Flushes and closes the files; returns their paths, in agent order.
    pub fn finish(mut self) -> Result<Vec<PathBuf>> {
        self.writers.sort_by(|a, b| a.0.cmp(&b.0));
        let mut paths = Vec::new();
        for (_, mut w) in self.writers {
            w.flush()?;
            paths.push(w.path().to_path_buf());
        }
        Ok(paths)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// CRC-32C of "123456789" is 0xE3069283 (the check value of the Castagnoli polynomial);
    /// masked (rotated right by 15, plus 0xa282ead8, computed apart): 0xC78AB0E5.
    #[test]
    fn crc_and_mask() {
        assert_eq!(crc32c::crc32c(b"123456789"), 0xE306_9283);
        assert_eq!(masked_crc(b"123456789"), 0xC78A_B0E5);
    }

    #[test]
    fn varints_are_little_endian_base_128() {
        let mut m = Message::default();
        m.varint(300);
        assert_eq!(m.0, vec![0xAC, 0x02]);
        let mut m = Message::default();
        m.int(2, -1);
        // Field 2, varint: key 0x10, then ten bytes for a negative int64.
        assert_eq!(m.0.len(), 11);
        assert_eq!(m.0[0], 0x10);
    }
}
