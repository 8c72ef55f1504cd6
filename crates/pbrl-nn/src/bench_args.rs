//! A benchmark's command line: the one parser every bench of the workspace reads its flags
//! with (`cargo xtask bench NAME -- ARGS`).

use crate::backend::{BackendError, BackendInfo, COMPILED, select_device};
use burn::tensor::Device;

/// Whether this benchmark binary was started to measure: `cargo bench` (which `cargo xtask
/// bench` calls) passes `--bench`; `cargo test --all-targets` (the test command's build, which
/// compiles and lints every target) runs bench targets without it, and they then measure
/// nothing and return.
pub fn measuring() -> bool {
    std::env::args().any(|a| a == "--bench")
}

/// Flags are `--name VALUE` or bare `--name`; a value
/// that does not parse stops the bench with a message naming the flag.
#[derive(Debug, Clone)]
pub struct BenchArgs {
    args: Vec<String>,
}

impl BenchArgs {
    /// The process's arguments.
    pub fn from_env() -> Self {
        Self::new(std::env::args().collect())
    }

    pub fn new(args: Vec<String>) -> Self {
        BenchArgs { args }
    }

    /// The value after `flag` (`--task ID` gives `ID`), if given.
    pub fn value(&self, flag: &str) -> Option<String> {
        self.args
            .iter()
            .position(|a| a == flag)
            .and_then(|i| self.args.get(i + 1))
            .cloned()
    }

    /// Whether the bare flag `flag` is given.
    pub fn flag(&self, flag: &str) -> bool {
        self.args.iter().any(|a| a == flag)
    }

    /// The value after `flag` parsed as a `T`, if given.
    pub fn parse<T: std::str::FromStr>(&self, flag: &str) -> Option<T> {
        self.value(flag).map(|v| {
            v.parse().unwrap_or_else(|_| {
                panic!(
                    "{flag} {v}: not a valid {}",
                    std::any::type_name::<T>()
                        .rsplit("::")
                        .next()
                        .unwrap_or("value")
                )
            })
        })
    }

    /// The value after `flag` parsed as a `T`, or `default`.
    pub fn parse_or<T: std::str::FromStr>(&self, flag: &str, default: T) -> T {
        self.parse(flag).unwrap_or(default)
    }

    /// The backends the bench measures: those named by `--backends a,b`, else every backend
    /// compiled in. A name not compiled in stops the bench saying which feature to enable.
    pub fn backends(&self) -> Vec<String> {
        match self.value("--backends") {
            None => COMPILED.iter().map(|s| s.to_string()).collect(),
            Some(list) => list
                .split(',')
                .map(|name| {
                    select_device(Some(name))
                        .map(|_| name.to_string())
                        .unwrap_or_else(|e| panic!("--backends: {e}"))
                })
                .collect(),
        }
    }

    /// The device of a bench that runs on one backend: the first of [`Self::backends`].
    pub fn device(&self) -> (Device, BackendInfo) {
        let first = self
            .backends()
            .into_iter()
            .next()
            .unwrap_or_else(|| panic!("{}", BackendError::None));
        select_device(Some(&first)).unwrap_or_else(|e| panic!("{e}"))
    }
}

/// One task's row set of a learning benchmark's `summary.csv` (`task,seed,score,reading,
/// threshold,source`).
#[derive(Debug, Clone)]
pub struct SummaryRows<'a> {
    pub task: &'a str,
    /// Per seed, in order from 0.
    pub scores: &'a [f64],
    /// How the score is read (e.g. "final evaluation, 10 episodes").
    pub reading: &'a str,
    pub threshold: f64,
    pub source: &'a str,
}

/// A learning benchmark's directory, `target/bench/NAME/` of the workspace: its curves,
/// `summary.csv` (and, for SAC, `checkpoints/`). `manifest_dir` is the bench crate's
/// `CARGO_MANIFEST_DIR` (a crate under `crates/`).
pub fn bench_dir(manifest_dir: &str, name: &str) -> std::path::PathBuf {
    std::path::Path::new(manifest_dir)
        .join("../../target/bench")
        .join(name)
}

/// Records `rows` in the summary file `path`, replacing that task's earlier rows and keeping
/// the other tasks', ordered as `order` lists the tasks: what `pbrl plot-learning` draws the
/// thresholds from.
pub fn write_summary(path: &std::path::Path, rows: &SummaryRows<'_>, order: &[&str]) {
    let header = "task,seed,score,reading,threshold,source";
    let mut lines: Vec<String> = std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .skip(1)
        .filter(|l| !l.starts_with(&format!("{},", rows.task)))
        .map(str::to_string)
        .collect();
    for (seed, score) in rows.scores.iter().enumerate() {
        lines.push(format!(
            "{},{seed},{score},\"{}\",{},\"{}\"",
            rows.task,
            rows.reading,
            rows.threshold,
            rows.source.replace('"', "'")
        ));
    }
    let rank = |l: &String| {
        let id = l.split(',').next().unwrap_or_default();
        order.iter().position(|o| *o == id).unwrap_or(usize::MAX)
    };
    lines.sort_by_key(rank);
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    }
    std::fs::write(path, format!("{header}\n{}\n", lines.join("\n")))
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
}
