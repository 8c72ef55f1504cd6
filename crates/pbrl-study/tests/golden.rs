//! The golden-cell test: tiny cells of every task and learner (PPO and SAC, paper and clean
//! protocol), run through `pbrl sweep`, must reproduce the committed `ppo.csv` / `sac.csv`,
//! `outer.csv` and (quirk §6.6) `carry.json` under `assets/golden/` byte for byte. Published
//! results stay valid only while this passes: a change to what a cell computes updates the
//! golden files, in a commit of its own that says why:
//!
//! ```sh
//! PBRL_GOLDEN=record cargo test -p pbrl-study --test golden
//! ```
//!
//! The bits depend on the floating-point kernels the CPU selects: the flex backend's matrix
//! products use AVX2 and FMA where present, and its SIMD reductions (the sums and means of the
//! reward model's loss) are laid out by the widest vector unit, so a CPU with AVX-512 sums in
//! another order than one without. A set of golden files names the kernel level it was
//! recorded on (`MACHINE`): the main set in `assets/golden/`, further sets in
//! `assets/golden/kernels/LEVEL/` (recorded by the same code on another level: each set's
//! MACHINE says by which commit). The test passes when the fresh cells equal one set byte for
//! byte, and names it; recording writes the set of this machine's level. The main set's
//! label predates the AVX-512 distinction: it was recorded on a 2-vCPU Xeon, and an AMD EPYC
//! without AVX-512 reproduces none of its reward-training losses, with the code that recorded
//! it as with later code (measured at ee49be4).

use std::path::{Path, PathBuf};
use std::process::Command;

const PBRL: &str = env!("CARGO_BIN_EXE_pbrl");
const STUDIES: [&str; 4] = ["ppo-paper", "ppo-clean", "sac-paper", "sac-clean"];
const FILES: [&str; 5] = [
    "ppo.csv",
    "sac.csv",
    "outer.csv",
    "carry.json",
    "reward.csv",
];

/// Files a cell gained after some sets were recorded: a set that holds none of them (recorded
/// before the file existed, on a kernel level no machine of ours has now) is compared on the
/// other files, and the test says so.
const NEWER: [&str; 1] = ["reward.csv"];

/// Whether `set` recorded `file` in any cell.
fn set_has(set: &Path, file: &str) -> bool {
    STUDIES.iter().any(|s| {
        cells(&set.join(s))
            .iter()
            .any(|c| set.join(s).join(c).join(file).exists())
    })
}

fn golden() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/golden")
}

/// The floating-point kernel level of this machine, as the golden files record it.
fn machine() -> String {
    format!("{}, backend flex", pbrl_nn::backend::kernel_level())
}

/// Every recorded set: the main one, then those under `kernels/`, each with its `MACHINE`
/// label.
fn sets() -> Vec<(PathBuf, String)> {
    let label = |d: &Path| {
        std::fs::read_to_string(d.join("MACHINE"))
            .map(|s| s.lines().next().unwrap_or("").trim().to_string())
            .unwrap_or_default()
    };
    let mut out = vec![(golden(), label(&golden()))];
    if let Ok(dirs) = std::fs::read_dir(golden().join("kernels")) {
        let mut more: Vec<PathBuf> = dirs.map(|e| e.unwrap().path()).collect();
        more.sort();
        out.extend(more.into_iter().map(|d| {
            let l = label(&d);
            (d, l)
        }));
    }
    out
}

/// The first file of `fresh` (the scratch run) that differs from `set`, if any.
fn first_difference(scratch: &Path, set: &Path) -> Option<String> {
    for name in STUDIES {
        let (out, dir) = (scratch.join(name), set.join(name));
        let fresh = cells(&out);
        if fresh != cells(&dir) {
            return Some(format!("{name}: the cells are not these"));
        }
        for cell in &fresh {
            for f in FILES {
                if NEWER.contains(&f) && !set_has(set, f) {
                    continue;
                }
                let new = out.join(cell).join(f);
                if new.exists()
                    && std::fs::read(&new).unwrap()
                        != std::fs::read(dir.join(cell).join(f)).unwrap_or_default()
                {
                    return Some(format!("{name}/{}/{f}", cell.display()));
                }
            }
        }
    }
    None
}

/// Every cell directory under `root/cells`, relative to it, sorted.
fn cells(root: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![root.join("cells")];
    while let Some(d) = stack.pop() {
        if d.join("config.toml").is_file() {
            out.push(d.strip_prefix(root).unwrap().to_path_buf());
            continue;
        }
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            }
        }
    }
    out.sort();
    out
}

#[test]
fn golden_cells_reproduce_their_committed_results_byte_for_byte() {
    let record = std::env::var("PBRL_GOLDEN").as_deref() == Ok("record");
    let here = machine();
    let scratch = std::env::temp_dir().join(format!("pbrl-golden-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&scratch);
    let mut compared = 0;
    for name in STUDIES {
        let out = scratch.join(name);
        let o = Command::new(PBRL)
            .arg("sweep")
            .arg(golden().join(name).join("study.toml"))
            .arg("--out")
            .arg(&out)
            .args(["--jobs", "2"])
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "{name}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let fresh = cells(&out);
        assert!(fresh.len() >= 4, "{name}: {fresh:?}");
        for cell in &fresh {
            let files = FILES
                .iter()
                .filter(|f| out.join(cell).join(f).exists())
                .count();
            assert!(files >= 2, "{name}/{}: no results", cell.display());
            // Every cell's agent trains on r̂ (learned or control): each records what it paid.
            assert!(
                out.join(cell).join("reward.csv").is_file(),
                "{name}/{}: no reward.csv",
                cell.display()
            );
            compared += files;
        }
    }
    assert!(compared >= 24 * 2, "{compared} files compared");
    if record {
        // Into the set of this machine's level (a new one under kernels/ if none has it).
        let set = sets()
            .into_iter()
            .find(|(_, l)| *l == here)
            .map(|(d, _)| d)
            .unwrap_or_else(|| {
                let slug = here
                    .split(|c: char| !c.is_ascii_alphanumeric())
                    .filter(|w| !w.is_empty())
                    .collect::<Vec<_>>()
                    .join("-");
                golden().join("kernels").join(slug)
            });
        std::fs::create_dir_all(&set).unwrap();
        std::fs::write(set.join("MACHINE"), format!("{here}\n")).unwrap();
        for name in STUDIES {
            let (out, dir) = (scratch.join(name), set.join(name));
            let _ = std::fs::remove_dir_all(dir.join("cells"));
            for cell in cells(&out) {
                std::fs::create_dir_all(dir.join(&cell)).unwrap();
                // The cell's config marks the directory as a cell for the comparison.
                for f in FILES.iter().chain(&["config.toml"]) {
                    let new = out.join(&cell).join(f);
                    if new.exists() {
                        std::fs::copy(&new, dir.join(&cell).join(f)).unwrap();
                    }
                }
            }
        }
        eprintln!("golden: recorded the set of {here} in {}", set.display());
    } else {
        let mut tried = Vec::new();
        let mut matched = None;
        for (set, label) in sets() {
            match first_difference(&scratch, &set) {
                None => {
                    matched = Some(label);
                    break;
                }
                Some(diff) => tried.push(format!("  {label} ({}): {diff} differs", set.display())),
            }
        }
        let Some(label) = matched else {
            panic!(
                "on this machine ({here}) the golden cells match no recorded set: what a cell \
                 computes has changed, or this kernel level has no set. If the change is \
                 intended, record the golden files anew (PBRL_GOLDEN=record) in a commit of \
                 its own that says why.\n{}",
                tried.join("\n")
            );
        };
        eprintln!("golden: the fresh cells' {compared} files equal the set recorded on {label}");
        if let Some((set, _)) = sets().into_iter().find(|(_, l)| *l == label) {
            for f in NEWER.iter().filter(|f| !set_has(&set, f)) {
                eprintln!("golden: that set predates {f}: {f} was not compared");
            }
        }
    }
    let _ = std::fs::remove_dir_all(&scratch);
}
