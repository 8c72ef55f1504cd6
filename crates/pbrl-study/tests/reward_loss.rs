//! A study's `[reward_loss]` table: resolved per cell (the assumed flip rate defaulting to the
//! cell's own ε), written into each cell's config, used by reward training, and refused with
//! an error naming the key when a parameter is missing, misplaced or out of range.

use pbrl_reward::PreferenceLoss;
use pbrl_study::config::load_study;
use std::path::{Path, PathBuf};

mod common;
use common::{scratch_study, sweep_ok};

/// A scratch directory with a tiny CartPole `task.toml` and a `study.toml` ending in `extra`.
fn setup(name: &str, epsilons: &str, extra: &str) -> PathBuf {
    scratch_study(
        "loss",
        name,
        &format!(
            "name = \"l\"\nprotocol = \"clean\"\ntasks = [\"task.toml\"]\nepsilons = {epsilons}\n\
             seeds = [0]\nbaseline = false\n{extra}"
        ),
    )
}

fn losses(d: &Path) -> Vec<PreferenceLoss> {
    load_study(&d.join("study.toml"))
        .unwrap()
        .cells
        .iter()
        .map(|c| c.method.loss)
        .collect()
}

fn error(d: &Path) -> String {
    format!("{:#}", load_study(&d.join("study.toml")).unwrap_err())
}

#[test]
fn the_assumed_flip_rate_is_the_cells_own_unless_given() {
    let d = setup(
        "truth",
        "[0.0, 0.2]",
        "[reward_loss]\nkind = \"flip_aware\"\n",
    );
    assert_eq!(
        losses(&d),
        [
            PreferenceLoss::FlipAware { epsilon_hat: 0.0 },
            PreferenceLoss::FlipAware { epsilon_hat: 0.2 }
        ]
    );
    let d = setup(
        "fixed",
        "[0.0, 0.2]",
        "[reward_loss]\nkind = \"unbiased\"\nepsilon_hat = 0.1\n",
    );
    assert_eq!(
        losses(&d),
        [PreferenceLoss::Unbiased { epsilon_hat: 0.1 }; 2]
    );
    let d = setup("default", "[0.2]", "");
    assert_eq!(losses(&d), [PreferenceLoss::Bt]);
}

#[test]
fn bad_loss_tables_are_errors_naming_the_key() {
    for (extra, needle) in [
        (
            "[reward_loss]\nkind = \"unbiased\"\n",
            "reward_loss.epsilon_hat = 0.5",
        ),
        ("[reward_loss]\nkind = \"gce\"\n", "reward_loss.q is needed"),
        (
            "[reward_loss]\nkind = \"gce\"\nq = 1.5\n",
            "reward_loss.q = 1.5",
        ),
        (
            "[reward_loss]\nkind = \"flip_aware\"\nmargin = 0.1\n",
            "reward_loss.margin does not apply",
        ),
        (
            "[reward_loss]\nkind = \"bt\"\nepsilon_hat = 0.1\n",
            "reward_loss.epsilon_hat does not apply",
        ),
        ("[reward_loss]\nkind = \"rime2\"\n", "unknown variant"),
    ] {
        // ε = 0.5 is in the grid: `unbiased` with the cell's own ε cannot divide by 1 − 2ε̂.
        let d = setup("bad", "[0.0, 0.5]", extra);
        let e = error(&d);
        assert!(e.contains(needle), "{extra}: {e}");
        assert!(e.contains("study.toml"), "{extra}: {e}");
    }
}

#[test]
fn cells_record_and_train_with_their_loss() {
    let run = |name: &str, extra: &str| -> PathBuf {
        let d = setup(name, "[0.2]", extra);
        let out = d.join("out");
        sweep_ok(&d, &out, &["--jobs", "1"]);
        out.join("cells/CartPole-v1/eps-0.2/seed-0")
    };
    let bt = run("bt", "");
    let fa = run("fa", "[reward_loss]\nkind = \"flip_aware\"\n");
    let config = |d: &Path| std::fs::read_to_string(d.join("config.toml")).unwrap();
    // The paper's method leaves the cell's config as it always was; another one is written
    // down in the method's table.
    assert!(!config(&bt).contains("method"), "{}", config(&bt));
    assert!(
        config(&fa).contains("[method.loss]\nkind = \"flip_aware\"\nepsilon_hat = 0.2"),
        "{}",
        config(&fa)
    );
    // Same streams, another loss: the reward model's training loss differs.
    let final_loss = |d: &Path| -> Vec<String> {
        std::fs::read_to_string(d.join("outer.csv"))
            .unwrap()
            .lines()
            .skip(1)
            .map(|l| l.split(',').nth(6).unwrap().to_string())
            .collect()
    };
    let (a, b) = (final_loss(&bt), final_loss(&fa));
    assert_eq!(a.len(), b.len());
    assert_ne!(a, b, "flip_aware trained exactly as bt did");
}

/// The method tables (`[method]`, `[[methods]]` with `loss`, `filter`, `queries`) resolve as the
/// flat spelling does; a file that gives one setting in both spellings is an error naming both.
#[test]
fn the_method_tables_resolve_like_the_flat_keys_and_mixing_them_is_an_error() {
    let tables = setup(
        "tables",
        "[0.0, 0.2]",
        "[method]\nloss = { kind = \"flip_aware\" }\n",
    );
    let flat = setup(
        "flat",
        "[0.0, 0.2]",
        "[reward_loss]\nkind = \"flip_aware\"\n",
    );
    assert_eq!(losses(&tables), losses(&flat));
    let study = |d: &Path| load_study(&d.join("study.toml")).unwrap();
    let axis = setup(
        "axis",
        "[0.2]",
        "[[methods]]\nname = \"rime\"\nfilter = { kind = \"rime\" }\n\n[[methods]]\nname = \"co\"\nfilter = { kind = \"co_teaching\" }\n",
    );
    let old = setup(
        "axis-flat",
        "[0.2]",
        "[[methods]]\nkind = \"rime\"\n\n[[methods]]\nname = \"co\"\nkind = \"coteaching\"\n",
    );
    assert_eq!(study(&axis).cells, study(&old).cells);
    let both = setup(
        "both",
        "[0.2]",
        "[reward_loss]\nkind = \"bt\"\n\n[method]\nloss = { kind = \"gce\", q = 0.7 }\n",
    );
    let e = error(&both);
    assert!(e.contains("[method]") && e.contains("[reward_loss]"), "{e}");
    let mixed = setup(
        "mixed",
        "[0.2]",
        "[[methods]]\nname = \"m\"\nkind = \"unbiased\"\nloss = { kind = \"unbiased\" }\n",
    );
    let e = error(&mixed);
    assert!(e.contains("`kind`") && e.contains("`loss`"), "{e}");
    let stray = setup(
        "stray",
        "[0.2]",
        "[method]\nloss = { kind = \"bt\", margin = 0.1 }\n",
    );
    let e = error(&stray);
    assert!(e.contains("margin") && e.contains("bt"), "{e}");
    // A cell's config.toml that mixes the flat keys with the method table.
    let cell = study(&axis).cells[0].clone();
    let mut text = pbrl_study::config::to_toml(&cell).unwrap();
    text = format!("ensemble = 4\n{text}");
    let path = axis.join("mixed-cell.toml");
    std::fs::write(&path, text).unwrap();
    let e = format!("{:#}", pbrl_study::config::load_cell(&path).unwrap_err());
    assert!(
        e.contains("`ensemble`") && e.contains("`method.ensemble`"),
        "{e}"
    );
}
