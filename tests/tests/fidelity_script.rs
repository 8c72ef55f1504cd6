//! `assets/fidelity/authors.py published` (issue 37, docs/fidelity.md): the authors' means
//! parsed from a file shaped like their `project/aggregate_plot.py` (never committed, so a
//! stand-in with chosen numbers), signs and baselines recovered per row, and each set against
//! the published paper study's 95 % t-interval: a mean inside and a mean outside it, on a
//! positive-return row and a negative-return row; a row with no common term is refused.
//! `authors.py table`: per seed both programs' returns and CPU seconds, an untimed run kept
//! out of the CPU ratio, the runs' t-interval against both programs' 10-seed means, and the
//! exact rank-sum test against pbrl's seeds, ties included.

use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Writes `project/aggregate_plot.py` under a fresh folder with these `data` rows.
fn fake_code(name: &str, rows: &[&str]) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("project")).unwrap();
    let text = format!(
        "import numpy as np\n\
         environments = ['Cart Pole', 'Acrobot', 'Inverted Pendulum', 'Half Cheetah']\n\
         data = np.array([\n{}\n])\n",
        rows.join(",\n")
    );
    std::fs::write(dir.join("project/aggregate_plot.py"), text).unwrap();
    dir
}

fn published(code: &Path) -> std::process::Output {
    Command::new("python3")
        .arg(root().join("assets/fidelity/authors.py"))
        .arg("published")
        .arg(code)
        .arg(root().join("docs/results/paper"))
        .output()
        .expect("python3 runs")
}

fn row<'a>(out: &'a str, task: &str, series: &str) -> &'a str {
    out.lines()
        .find(|l| l.starts_with(&format!("| {task} | {series} |")))
        .unwrap_or_else(|| panic!("no row {task} {series} in:\n{out}"))
}

#[test]
fn published_means_are_read_signed_and_tested() {
    // CartPole: PbRL / baseline (the denominator common); Acrobot and HalfCheetah: baseline /
    // PbRL (the numerator common, magnitudes of negative returns).
    let code = fake_code(
        "fidelity-published",
        &[
            "    [485.0/470.0, 400.0/470.0, 482.0/470.0, 482.0/470.0]",
            "    [93.8/167.4, 93.8/400.0, 93.8/187.8, 93.8/132.3]",
            "    [620.0/720.0, 420.0/720.0, 300.0/720.0, 410.0/720.0]",
            "    [300.0/387.1, 300.0/447.7, 300.0/495.1, 300.0/529.2]",
        ],
    );
    let out = published(&code);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // The published paper study's CartPole ε = 0: 485.5 ± 15.4 over 10 seeds, t(9) = 2.262.
    assert_eq!(
        row(&text, "CartPole-v1", "ε = 0"),
        "| CartPole-v1 | ε = 0 | 485.0 | 485.5 ± 15.4 | 10 | [474.4, 496.5] | yes |"
    );
    assert!(row(&text, "CartPole-v1", "ε = 0.05").ends_with("| **no** |"));
    assert!(row(&text, "CartPole-v1", "task-reward baseline").contains("| 470.0 |"));
    assert!(row(&text, "Acrobot-v1", "ε = 0").contains("| -167.4 |"));
    assert!(row(&text, "Acrobot-v1", "ε = 0.05").ends_with("| **no** |"));
    assert!(
        row(&text, "Acrobot-v1", "task-reward baseline")
            .starts_with("| Acrobot-v1 | task-reward baseline | -93.8 |")
    );
    assert!(row(&text, "HalfCheetah-v4", "task-reward baseline").ends_with("| **no** |"));
    assert!(
        text.contains("17 of 20 series agree; the others: CartPole-v1 ε = 0.05, Acrobot-v1 ε = 0.05, HalfCheetah-v4 task-reward baseline."),
        "{text}"
    );
}

#[test]
fn a_row_without_a_common_term_is_refused() {
    let code = fake_code(
        "fidelity-published-bad",
        &[
            "    [485.0/470.0, 400.0/471.0, 482.0/470.0, 482.0/470.0]",
            "    [93.8/167.4, 93.8/400.0, 93.8/187.8, 93.8/132.3]",
            "    [620.0/720.0, 420.0/720.0, 300.0/720.0, 410.0/720.0]",
            "    [300.0/387.1, 300.0/447.7, 300.0/495.1, 300.0/529.2]",
        ],
    );
    let out = published(&code);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("aggregate_plot.py: Cart Pole: no term common to the row"),
        "{err}"
    );
}

#[test]
fn the_side_by_side_table_puts_both_programs_and_the_published_means_together() {
    let code = fake_code(
        "fidelity-table",
        &[
            "    [485.0/470.0, 400.0/470.0, 482.0/470.0, 482.0/470.0]",
            "    [93.8/167.4, 93.8/400.0, 93.8/187.8, 93.8/132.3]",
            "    [620.0/720.0, 420.0/720.0, 300.0/720.0, 410.0/720.0]",
            "    [300.0/387.1, 300.0/447.7, 300.0/495.1, 300.0/529.2]",
        ],
    );
    // pbrl's cells "run here": the published paper cells of seeds 0 and 1, given CPU times.
    let fresh = code.join("fresh");
    for (seed, cpu) in [(0, 500.0), (1, 300.0)] {
        let rel = format!("cells/CartPole-v1/eps-0/seed-{seed}");
        pbrl_tests::copy_tree(
            &root().join("docs/results/paper").join(&rel),
            &fresh.join(&rel),
        );
        let meta = fresh.join(&rel).join("meta.json");
        let text = std::fs::read_to_string(&meta).unwrap();
        std::fs::write(
            &meta,
            text.replacen('{', &format!("{{\"cpu_secs\": {cpu},"), 1),
        )
        .unwrap();
    }
    // Seed 1's CPU seconds were not recorded: in the returns, out of the CPU ratio.
    let runs = code.join("runs.jsonl");
    std::fs::write(
        &runs,
        "{\"env_id\": \"CartPole-v1\", \"seed\": 0, \"steps_per_outer\": 100000, \
         \"outer_iterations\": 4, \"baseline\": 421.5, \"eps0\": 480.25, \"wall_secs\": 1100.0, \
         \"cpu_secs\": 1000.0}\n\
         {\"env_id\": \"CartPole-v1\", \"seed\": 1, \"steps_per_outer\": 100000, \
         \"outer_iterations\": 4, \"baseline\": 425.5, \"eps0\": 500.0, \"wall_secs\": 1200.0, \
         \"cpu_secs\": null, \"note\": \"lost\"}\n",
    )
    .unwrap();
    let out = Command::new("python3")
        .arg(root().join("assets/fidelity/authors.py"))
        .arg("table")
        .arg(&runs)
        .arg(&fresh)
        .arg(root().join("docs/results/paper"))
        .arg("--code")
        .arg(&code)
        .output()
        .expect("python3 runs");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let seed = text
        .lines()
        .find(|l| l.starts_with("| CartPole-v1 | 0 |"))
        .unwrap_or_else(|| panic!("{text}"));
    assert!(
        seed.starts_with("| CartPole-v1 | 0 | 421.5 | 480.2 | 1000 |"),
        "{seed}"
    );
    assert!(
        text.lines()
            .any(|l| l.starts_with("| CartPole-v1 | 1 | 425.5 | 500.0 | — |")),
        "an untimed run: {text}"
    );
    let task = text
        .lines()
        .find(|l| l.starts_with("| CartPole-v1 | 2 |"))
        .unwrap_or_else(|| panic!("{text}"));
    assert!(
        task.starts_with("| CartPole-v1 | 2 | 423.5 | 490.1 |"),
        "the means over both seeds: {task}"
    );
    assert!(
        task.ends_with("| 470.0 | 485.0 | 1000 / 500 | 2.0 |"),
        "the published means and the CPU ratio of the timed seed only: {task}"
    );
    // The runs' 95 % t-interval at n = 2, 423.5 ± 12.706 × 2.83 / √2 = [398.1, 448.9], holds
    // neither the (fake) published baseline 470.0 nor pbrl's paper-study mean, 468.8 over 10
    // seeds.
    let baseline = text
        .lines()
        .find(|l| l.starts_with("| CartPole-v1 | task-reward baseline |"))
        .unwrap_or_else(|| panic!("{text}"));
    assert_eq!(
        baseline,
        "| CartPole-v1 | task-reward baseline | 423.5 ± 2.8 | 2 | [398.1, 448.9] | 470.0 | **no** | 468.8 (10) | **no** | 0.121 | 0.242 |"
    );
    // The exact rank-sum test against pbrl's 10 seeds: the two runs rank 2nd and 3rd of 12
    // (one of pbrl's baselines, 409.9, is lower), a rank sum 8 from its mean of 13; 8 of the
    // 66 ways of drawing two ranks lie as far: p = 0.121; after Holm over the table's two
    // tests, 2 × 0.121 = 0.242.
    // ε = 0: 490.1 ± 14.0, an interval of ± 125.5 that holds both 10-seed means; 500.0 ties
    // two of pbrl's seeds (mid-ranks). Holm: the larger p times 1, and no less than the
    // smaller's adjusted 0.242.
    let eps0 = text
        .lines()
        .find(|l| l.starts_with("| CartPole-v1 | ε = 0 |"))
        .unwrap_or_else(|| panic!("{text}"));
    assert!(
        eps0.ends_with("| 485.0 | yes | 485.5 (10) | yes | 0.742 | 0.742 |"),
        "{eps0}"
    );
}
