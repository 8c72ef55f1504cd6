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
//! The bits depend on the floating-point kernels the CPU selects (the flex backend's matrix
//! products use AVX2 and FMA where present), so the golden files name the kernel level they
//! were recorded on (`assets/golden/MACHINE`); on another level this test fails and says so,
//! since it cannot check anything there.

use std::path::{Path, PathBuf};
use std::process::Command;

const PBRL: &str = env!("CARGO_BIN_EXE_pbrl");
const STUDIES: [&str; 4] = ["ppo-paper", "ppo-clean", "sac-paper", "sac-clean"];
const FILES: [&str; 4] = ["ppo.csv", "sac.csv", "outer.csv", "carry.json"];

fn golden() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/golden")
}

/// The floating-point kernel level of this machine, as the golden files record it.
fn machine() -> String {
    #[cfg(target_arch = "x86_64")]
    let level = if std::arch::is_x86_feature_detected!("avx2")
        && std::arch::is_x86_feature_detected!("fma")
    {
        "avx2+fma"
    } else {
        "baseline"
    };
    #[cfg(not(target_arch = "x86_64"))]
    let level = "baseline";
    format!("{} {level}, backend flex", std::env::consts::ARCH)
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
    let recorded_on = golden().join("MACHINE");
    if record {
        std::fs::write(&recorded_on, format!("{here}\n")).unwrap();
    } else {
        let then = std::fs::read_to_string(&recorded_on).unwrap();
        assert_eq!(
            then.trim(),
            here,
            "the golden files were recorded with other floating-point kernels than this \
             machine selects, so they cannot be checked here; record a set of your own with \
             PBRL_GOLDEN=record on a commit whose results you trust"
        );
    }
    let scratch = std::env::temp_dir().join(format!("pbrl-golden-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&scratch);
    let mut compared = 0;
    for name in STUDIES {
        let dir = golden().join(name);
        let out = scratch.join(name);
        let o = Command::new(PBRL)
            .arg("sweep")
            .arg(dir.join("study.toml"))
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
        if record {
            let _ = std::fs::remove_dir_all(dir.join("cells"));
        } else {
            assert_eq!(fresh, cells(&dir), "{name}: the golden cells are not these");
        }
        for cell in &fresh {
            let mut files = 0;
            for f in FILES {
                let new = out.join(cell).join(f);
                if !new.exists() {
                    continue;
                }
                let kept = dir.join(cell).join(f);
                if record {
                    std::fs::create_dir_all(dir.join(cell)).unwrap();
                    std::fs::copy(&new, &kept).unwrap();
                    // The cell's config marks the directory as a cell for the comparison.
                    std::fs::copy(
                        out.join(cell).join("config.toml"),
                        dir.join(cell).join("config.toml"),
                    )
                    .unwrap();
                } else {
                    assert!(
                        std::fs::read(&new).unwrap() == std::fs::read(&kept).unwrap_or_default(),
                        "{name}/{}/{f} differs from the golden file: what a cell computes has \
                         changed. If that is intended, record the golden files anew \
                         (PBRL_GOLDEN=record) in a commit of its own that says why.",
                        cell.display()
                    );
                }
                files += 1;
                compared += 1;
            }
            assert!(files >= 2, "{name}/{}: no results", cell.display());
        }
    }
    assert!(compared >= 24 * 2, "{compared} files compared");
    let _ = std::fs::remove_dir_all(&scratch);
}
