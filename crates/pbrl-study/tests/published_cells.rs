//! The published cells stay what their study files compute: for every results directory in
//! `docs/results/` whose study file is in `configs/studies/`, the study resolves to cells equal
//! to the committed cells' `config.toml` (read as committed, through the flat method keys of
//! the cells written before the method tables), and the directory's `study.toml` copy still
//! parses. A resumed sweep of a published study would refuse a cell that differs.

use pbrl_study::config::{StudyFile, load_cell, load_study, parse_toml};
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

#[test]
fn every_published_cell_is_the_cell_its_study_file_resolves_to() {
    let results = root().join("docs/results");
    let mut studies = 0;
    let mut compared = 0;
    let mut with_methods = 0;
    // The top-level results directories, and those of a curve's points (the label-budget
    // curve's `budget-N/`, from configs/studies/label-budget/).
    let mut dirs: Vec<(PathBuf, PathBuf)> = Vec::new();
    for e in std::fs::read_dir(&results).unwrap() {
        let dir = e.unwrap().path();
        dirs.push((dir.clone(), root().join("configs/studies")));
        if dir.file_name().is_some_and(|n| n == "label-budget") {
            for p in std::fs::read_dir(&dir).unwrap() {
                dirs.push((
                    p.unwrap().path(),
                    root().join("configs/studies/label-budget"),
                ));
            }
        }
    }
    for (dir, configs) in dirs {
        let copy = dir.join("study.toml");
        if !copy.is_file() {
            continue;
        }
        let text = std::fs::read_to_string(&copy).unwrap();
        let file: StudyFile = parse_toml(&copy, &text).unwrap();
        let source = configs.join(format!("{}.toml", file.name));
        if !source.is_file() {
            continue;
        }
        let study = load_study(&source).unwrap();
        studies += 1;
        for spec in &study.cells {
            let config = dir.join("cells").join(spec.rel_dir()).join("config.toml");
            if !config.is_file() {
                continue;
            }
            let published = load_cell(&config).unwrap();
            assert!(
                published == *spec,
                "{}: the committed cell differs from what {} resolves to",
                config.display(),
                source.display()
            );
            compared += 1;
            with_methods += usize::from(spec.method.name.is_some());
        }
    }
    assert!(studies >= 8, "only {studies} published studies found");
    assert!(compared >= 900, "only {compared} cells compared");
    assert!(
        with_methods >= 90,
        "only {with_methods} methods-axis cells compared"
    );
}

/// `pbrl status` counts a complete cell as done only when its records read: one whose
/// curves file holds only its header is reported as failed, with the reason.
#[test]
fn status_reports_a_complete_cell_whose_records_are_empty() {
    use std::io::Write;
    let src = root().join("docs/results/paper/cells/CartPole-v1/eps-0/seed-0");
    let out = std::env::temp_dir().join(format!("pbrl-status-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let cell = out.join("cells/CartPole-v1/eps-0/seed-0");
    std::fs::create_dir_all(&cell).unwrap();
    for e in std::fs::read_dir(&src).unwrap() {
        let p = e.unwrap().path();
        std::fs::copy(&p, cell.join(p.file_name().unwrap())).unwrap();
    }
    let done = |out: &Path| {
        pbrl_study::slurm::status(out)
            .unwrap()
            .into_iter()
            .map(|(_, s)| s)
            .collect::<Vec<_>>()
    };
    assert_eq!(done(&out), [pbrl_study::slurm::UnitState::Done]);
    let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    enc.write_all(b"agent,outer,iteration,steps,eval_mean\n")
        .unwrap();
    std::fs::write(cell.join("ppo.csv.gz"), enc.finish().unwrap()).unwrap();
    match &done(&out)[..] {
        [pbrl_study::slurm::UnitState::Failed { log_tail, .. }] => {
            assert!(log_tail[0].contains("unreadable") && log_tail[0].contains("ppo.csv"));
        }
        other => panic!("{other:?}"),
    }
    let _ = std::fs::remove_dir_all(&out);
}

/// The annotated study file of `configs/README.md` is a study file: its keys parse, so the
/// reference cannot drift from the format.
#[test]
fn the_annotated_study_file_of_the_configs_readme_parses() {
    let readme = std::fs::read_to_string(root().join("configs/README.md")).unwrap();
    let block = readme
        .split("```toml\n")
        .nth(1)
        .and_then(|rest| rest.split("```").next())
        .expect("configs/README.md holds a ```toml block");
    let file: StudyFile = parse_toml(Path::new("configs/README.md"), block).unwrap();
    let method = file.method.expect("the example has a [method] table");
    assert_eq!(method.loss.kind(), "flip_aware");
}
