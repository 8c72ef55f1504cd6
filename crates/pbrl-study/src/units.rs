//! The units of work of a sweep and their table (`units.tsv`: `index  cells  directories`),
//! and the check that a completed cell is the one a study asks for: what the local sweep
//! ([`crate::sweep`]) and the SLURM job array ([`crate::slurm`]) share, below both.

use crate::cell_dir::{self, CONFIG};
use crate::config::{CellSpec, Study, load_cell};
use anyhow::{Context, Result, bail};
use pbrl_nn::BackendInfo;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// One unit of work: its cells' directories with their configurations, in order.
pub type Unit<'a> = Vec<(PathBuf, &'a CellSpec)>;

/// The units of `study` in a sweep's order, each as its cells' directories under `out`.
pub fn unit_dirs<'a>(study: &'a Study, out: &Path) -> Vec<Unit<'a>> {
    study
        .units()
        .into_iter()
        .map(|u| {
            u.into_iter()
                .map(|i| {
                    let spec = &study.cells[i];
                    (out.join("cells").join(spec.rel_dir()), spec)
                })
                .collect()
        })
        .collect()
}

/// Writes the units table (`index  cells  directories`, directories relative to `out`).
pub fn write_units(path: &Path, units: &[Unit], out: &Path) -> Result<()> {
    let mut s = String::from("index\tcells\tdirectories\n");
    for (i, u) in units.iter().enumerate() {
        let dirs: Vec<String> = u
            .iter()
            .map(|(d, _)| {
                d.strip_prefix(out)
                    .unwrap_or(d)
                    .to_string_lossy()
                    .to_string()
            })
            .collect();
        writeln!(s, "{i}\t{}\t{}", u.len(), dirs.join(","))?;
    }
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("cannot create {}", parent.display()))?;
    }
    cell_dir::write_atomic(path, s.as_bytes())
}

/// Reads a units table: per unit, its cell directories (absolute, under `out`).
pub fn read_units(path: &Path, out: &Path) -> Result<Vec<Vec<PathBuf>>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    text.lines()
        .skip(1)
        .enumerate()
        .map(|(i, line)| {
            let cols: Vec<&str> = line.split('\t').collect();
            match cols.as_slice() {
                [idx, _, dirs] if idx.parse() == Ok(i) => {
                    Ok(dirs.split(',').map(|d| out.join(d)).collect())
                }
                _ => bail!(
                    "{}: line {}: not `index  cells  directories`",
                    path.display(),
                    i + 2
                ),
            }
        })
        .collect()
}

/// Checks that a completed cell was computed from the same configuration, on the same
/// backend, device and thread count.
pub fn check_same(dir: &Path, spec: &CellSpec, backend: &BackendInfo) -> Result<()> {
    let on_disk = load_cell(&dir.join(CONFIG))?;
    if &on_disk != spec {
        bail!(
            "{} was computed with a different configuration than this study asks for; \
             use another --out directory (or delete that cell to recompute it)",
            dir.display()
        );
    }
    let meta = cell_dir::read_meta(dir)?;
    let then = (&meta.backend, &meta.device, meta.threads);
    let now = (&backend.backend, &backend.device, backend.threads);
    if then != now {
        bail!(
            "{} was computed on backend {} ({}, {} thread(s)) and this sweep runs on {} ({}, {} \
             thread(s)); a results directory holds one backend's results: use another --out \
             directory (or the same --backend as before)",
            dir.display(),
            then.0,
            then.1,
            then.2,
            now.0,
            now.1,
            now.2
        );
    }
    Ok(())
}
