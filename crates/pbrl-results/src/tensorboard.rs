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
    // The mean true return of the training episodes that ended in the iteration (CleanRL logs
    // each episode; the CSV keeps the iteration's mean, which is what is written here).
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

/// A CSV file as header and records of strings (read from `path` or `path.gz`).
struct Table {
    header: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Table {
    fn read(path: &Path) -> Result<Self> {
        let bytes = crate::read_maybe_gz(path)?;
        let mut r = ::csv::Reader::from_reader(bytes.as_slice());
        let header = r
            .headers()
            .with_context(|| format!("{}: no header", path.display()))?
            .iter()
            .map(String::from)
            .collect();
        let rows = r
            .records()
            .map(|rec| rec.map(|rec| rec.iter().map(String::from).collect()))
            .collect::<std::result::Result<_, _>>()
            .with_context(|| format!("{}: a row cannot be read", path.display()))?;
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
}

/// The scalars of a cell's CSVs, per agent: `(agent, step, tag, value)` in the order of the
/// curves file's rows (then the reward model's, per outer iteration). NaN values (a column
/// with nothing to say at that row, e.g. no episode ended) are left out.
pub fn cell_scalars(dir: &Path) -> Result<Vec<(String, i64, String, f64)>> {
    let curves_file = ["ppo.csv", "sac.csv"]
        .into_iter()
        .find(|f| dir.join(f).is_file() || dir.join(format!("{f}.gz")).is_file())
        .with_context(|| format!("{}: no ppo.csv or sac.csv", dir.display()))?;
    let curves = Table::read(&dir.join(curves_file))?;
    let timing = Table::read(&dir.join("timing.csv")).ok();
    let (agent, steps) = (
        curves
            .col("agent")
            .context("curves file without an agent column")?,
        curves
            .col("steps")
            .context("curves file without a steps column")?,
    );
    let mut out = Vec::new();
    let mut push = |agent: &str, step: i64, tag: &str, v: f64| {
        if v.is_finite() {
            out.push((agent.to_string(), step, tag.to_string(), v));
        }
    };
    // timing.csv's rows are the curves file's, row for row (PPO: per iteration, with SPS).
    let sps = timing.as_ref().and_then(|t| t.col("sps").map(|c| (t, c)));
    for (i, row) in curves.rows.iter().enumerate() {
        let step: i64 = row[steps]
            .parse()
            .with_context(|| format!("{}: steps {:?}", curves_file, row[steps]))?;
        let a = row[agent].as_str();
        for (col, tag) in CURVE_TAGS {
            if let Some(v) = curves.num(row, col) {
                push(a, step, tag, v);
            }
        }
        if let (Some(q1), Some(q2)) = (curves.num(row, "qf1_loss"), curves.num(row, "qf2_loss")) {
            // CleanRL's SAC logs the mean of the two critics' losses as losses/qf_loss.
            push(a, step, "losses/qf_loss", (q1 + q2) / 2.0);
        }
        if let Some((t, c)) = sps
            && let Some(v) = t
                .rows
                .get(i)
                .and_then(|r| r.get(c))
                .and_then(|v| v.parse().ok())
        {
            push(a, step, "charts/SPS", v);
        }
    }
    if let Ok(outer) = Table::read(&dir.join("outer.csv")) {
        let outer_col = curves.col("outer");
        for row in &outer.rows {
            let d = outer.num(row, "outer");
            // The PbRL agent's steps after the outer iteration's training.
            let step = curves
                .rows
                .iter()
                .filter(|r| r[agent] == "pbrl")
                .filter(|r| outer_col.and_then(|c| r[c].parse::<f64>().ok()) == d)
                .filter_map(|r| r[steps].parse::<i64>().ok())
                .max()
                .unwrap_or(0);
            for (col, tag) in OUTER_TAGS {
                if let Some(v) = outer.num(row, col) {
                    push("pbrl", step, tag, v);
                }
            }
            if let (Some(rate), Some(c), Some(t)) = (
                outer.num(row, "effective_flip_rate"),
                outer.num(row, "collected"),
                outer.num(row, "ties"),
            ) {
                // The rate is over the pairs that are not ties: the count of flipped labels.
                push(
                    "pbrl",
                    step,
                    "preferences/flipped",
                    (rate * (c - t)).round(),
                );
            }
        }
    }
    Ok(out)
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

/// Writes the event files of the cell in `dir` from its CSVs into `dir/tb/<agent>/` (replacing
/// earlier ones), the hyper-parameters first; returns their paths. `wall_time` is the time the
/// events are stamped with (seconds since the epoch).
pub fn write_cell_events(dir: &Path, wall_time: f64) -> Result<Vec<PathBuf>> {
    let scalars = cell_scalars(dir)?;
    let text = hyperparameters(dir)?;
    let tb = dir.join("tb");
    if tb.exists() {
        std::fs::remove_dir_all(&tb).with_context(|| format!("cannot clear {}", tb.display()))?;
    }
    let mut agents: Vec<&str> = scalars.iter().map(|s| s.0.as_str()).collect();
    agents.dedup();
    agents.sort_unstable();
    agents.dedup();
    let mut paths = Vec::new();
    for agent in agents {
        let mut w = EventWriter::create(&tb.join(agent), wall_time)?;
        w.add(wall_time, 0, "hyperparameters", &Value::Text(text.clone()))?;
        for (_, step, tag, v) in scalars.iter().filter(|s| s.0 == agent) {
            w.add(wall_time, *step, tag, &Value::Scalar(*v as f32))?;
        }
        w.flush()?;
        paths.push(w.path().to_path_buf());
    }
    Ok(paths)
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
