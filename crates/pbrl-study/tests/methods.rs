//! A study's methods axis (`[[methods]]`): every cell once per reward-learning method, on the
//! same random streams, in `cells/ENV/METHOD/…`; the report compares the methods and the
//! figures draw each method's set and a comparison; bad method lists are errors naming why.

use pbrl_study::config::{load_study, to_toml};
use std::path::{Path, PathBuf};

mod common;
use common::{cell_dirs, scratch_study, sweep_ok, tiny_task};

const METHODS: &str = "[[methods]]\nkind = \"bt\"\n\n[[methods]]\nkind = \"flip_aware\"\n";

fn setup(name: &str, protocol: &str, extra: &str) -> PathBuf {
    scratch_study(
        "methods",
        name,
        &format!(
            "name = \"m\"\nprotocol = \"{protocol}\"\ntasks = [\"task.toml\"]\n\
             epsilons = [0.0, 0.2]\nseeds = [0]\nbaseline = false\n{extra}"
        ),
    )
}

fn error(d: &Path) -> String {
    format!("{:#}", load_study(&d.join("study.toml")).unwrap_err())
}

#[test]
fn each_method_has_its_cells_and_under_6_6_its_own_seed_groups() {
    let d = setup("cells", "paper", METHODS);
    let study = load_study(&d.join("study.toml")).unwrap();
    let dirs = cell_dirs(&study);
    assert_eq!(
        dirs,
        [
            "CartPole-v1/bt/eps-0/seed-0",
            "CartPole-v1/bt/eps-0.2/seed-0",
            "CartPole-v1/flip_aware/eps-0/seed-0",
            "CartPole-v1/flip_aware/eps-0.2/seed-0",
        ]
    );
    // §6.6 chains each method's ε cells, not the methods into one another.
    assert_eq!(study.units(), vec![vec![0, 1], vec![2, 3]]);
    let prev = study.cells[3]
        .previous_dir(&Path::new("/r/cells").join(study.cells[3].rel_dir()))
        .unwrap();
    assert_eq!(
        prev,
        Path::new("/r/cells/CartPole-v1/flip_aware/eps-0/seed-0")
    );
    // The cells say which method they belong to; a study without the axis says nothing.
    assert!(
        to_toml(&study.cells[2])
            .unwrap()
            .contains("[method]\nname = \"flip_aware\"")
    );
    let plain = setup("plain", "paper", "");
    let s = load_study(&plain.join("study.toml")).unwrap();
    assert!(!to_toml(&s.cells[0]).unwrap().contains("method"));
}

#[test]
fn a_sweep_compares_the_methods_on_the_same_draws() {
    let d = setup(
        "sweep",
        "clean",
        &format!("controls = [\"constant\"]\n{METHODS}"),
    );
    let out = d.join("out");
    sweep_ok(&d, &out, &["--jobs", "2", "--plot"]);
    let ppo =
        |c: &str| std::fs::read(out.join("cells/CartPole-v1").join(c).join("ppo.csv")).unwrap();
    // At ε = 0 the flip-aware likelihood (ε̂ = ε = 0) is the paper's loss: on the same draws,
    // the same agent, byte for byte. At ε = 0.2 it is another loss.
    assert_eq!(ppo("bt/eps-0/seed-0"), ppo("flip_aware/eps-0/seed-0"));
    assert_ne!(ppo("bt/eps-0.2/seed-0"), ppo("flip_aware/eps-0.2/seed-0"));
    let md = std::fs::read_to_string(out.join("results.md")).unwrap();
    for s in [
        "Methods compared",
        "## Method `bt`",
        "## Method `flip_aware`",
    ] {
        assert!(md.contains(s), "results.md lacks {s:?}:\n{md}");
    }
    // The control reads no label: its one cell per seed stands beside every method, as a row
    // of the comparison and a series of each method's tables.
    assert!(
        out.join("cells/CartPole-v1/constant/seed-0/DONE").is_file(),
        "the control's cell"
    );
    assert!(
        md.contains("| PPO on a constant reward (no preferences) |"),
        "the comparison lacks the control:\n{md}"
    );
    for m in ["bt", "flip_aware"] {
        let section = md.split(&format!("## Method `{m}`")).nth(1).unwrap();
        let section = section.split("## Method").next().unwrap();
        assert!(
            section.contains("PPO on a constant reward"),
            "method {m}'s tables lack the control:\n{section}"
        );
    }
    for f in [
        "figures/methods.svg",
        "figures/bt/fig1.svg",
        "figures/flip_aware/fig1.svg",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let csv = std::fs::read_to_string(out.join("results.csv")).unwrap();
    assert!(csv.lines().next().unwrap().ends_with(",method"));
    assert!(csv.lines().any(|l| l.ends_with(",flip_aware")));
}

#[test]
fn bad_method_lists_are_errors_naming_why() {
    let both = setup(
        "both",
        "clean",
        &format!("[reward_loss]\nkind = \"bt\"\n\n{METHODS}"),
    );
    assert!(error(&both).contains("not both"), "{}", error(&both));
    let twice = setup(
        "twice",
        "clean",
        "[[methods]]\nkind = \"bt\"\n\n[[methods]]\nkind = \"bt\"\n",
    );
    assert!(
        error(&twice).contains("two methods are named \"bt\""),
        "{}",
        error(&twice)
    );
    let named = setup(
        "named",
        "clean",
        "[[methods]]\nkind = \"bt\"\n\n[[methods]]\nname = \"a/b\"\nkind = \"bt\"\n",
    );
    assert!(
        error(&named).contains("methods[1].name"),
        "{}",
        error(&named)
    );
    let control = setup(
        "control",
        "clean",
        "controls = [\"constant\"]\n[[methods]]\nname = \"constant\"\nkind = \"bt\"\n",
    );
    assert!(
        error(&control).contains("methods[0] is named \"constant\""),
        "{}",
        error(&control)
    );
    let param = setup("param", "clean", "[[methods]]\nkind = \"gce\"\n");
    assert!(
        error(&param).contains("methods") && error(&param).contains("q"),
        "{}",
        error(&param)
    );
}

const ROBUST: &str = "[[methods]]\nkind = \"bt\"\n\n\
    [[methods]]\nkind = \"rime\"\n\n\
    [[methods]]\nkind = \"coteaching\"\nwarmup = 4\n\n\
    [[methods]]\nname = \"disagree\"\nkind = \"bt\"\nensemble = 3\nqueries = \"disagreement\"\npool = 3\n";

#[test]
fn ensembles_filters_and_informative_queries_run_as_methods() {
    let d = setup("robust", "clean", ROBUST);
    let study = load_study(&d.join("study.toml")).unwrap();
    let rime = &study.cells[2];
    assert_eq!(rime.method.name.as_deref(), Some("rime"));
    assert_eq!(
        rime.method.members(),
        3,
        "RIME's default ensemble, as its scripts'"
    );
    assert!(matches!(
        rime.method.filter,
        pbrl_reward::LabelFilter::Rime(_)
    ));
    let text = to_toml(rime).unwrap();
    assert!(
        text.contains("[method.filter]") && text.contains("kind = \"rime\""),
        "{text}"
    );
    // A cell round-trips through its config.toml.
    let back: pbrl_study::config::CellSpec = toml::from_str(&text).unwrap();
    assert_eq!(&back, rime);
    // The paper's cells say nothing of ensembles, filters or queries.
    let bt = to_toml(&study.cells[0]).unwrap();
    assert!(!bt.contains("filter") && !bt.contains("ensemble") && !bt.contains("queries"));
    let out = d.join("out");
    sweep_ok(&d, &out, &["--jobs", "2"]);
    let outer = |c: &str| {
        std::fs::read_to_string(out.join("cells/CartPole-v1").join(c).join("outer.csv")).unwrap()
    };
    // The filters record what they flagged; the paper's columns stay as they were.
    for c in ["rime/eps-0.2/seed-0", "coteaching/eps-0.2/seed-0"] {
        let header = outer(c).lines().next().unwrap().to_string();
        assert!(
            header.ends_with(",flagged,flag_precision,flag_recall"),
            "{c}: {header}"
        );
    }
    assert!(
        outer("bt/eps-0.2/seed-0")
            .lines()
            .next()
            .unwrap()
            .ends_with(",spearman")
    );
    // Informative queries label as many pairs as uniform ones, chosen from 3× as many.
    let rows = outer("disagree/eps-0.2/seed-0");
    let bt_rows = outer("bt/eps-0.2/seed-0");
    let col = |t: &str, k: usize| -> Vec<String> {
        t.lines()
            .skip(1)
            .map(|l| l.split(',').nth(k).unwrap().to_string())
            .collect()
    };
    assert_eq!(col(&rows, 1), col(&bt_rows, 1), "pairs queried");
    assert_ne!(rows, bt_rows);
}

#[test]
fn a_filtered_cell_whose_rounds_train_nothing_keeps_the_filter_columns() {
    // Under the clean tie rule every pair of a random Acrobot policy is a tie (both segments
    // −1 per step), dropped: no round trains. RIME's cell still completes and its outer.csv
    // still has the filter's columns, as it must when only some rounds train (seen in a
    // full InvertedPendulum run, where the cell failed on a row without them).
    let d = scratch_study(
        "methods",
        "idle-filter",
        "name = \"m\"\nprotocol = \"clean\"\ntasks = [\"acrobot.toml\"]\n\
         epsilons = [0.2]\nseeds = [0]\nbaseline = false\n[[methods]]\nkind = \"rime\"\n",
    );
    std::fs::write(
        d.join("acrobot.toml"),
        to_toml(&tiny_task("Acrobot-v1")).unwrap(),
    )
    .unwrap();
    let out = d.join("out");
    sweep_ok(&d, &out, &[]);
    let text = std::fs::read_to_string(out.join("cells/Acrobot-v1/rime/eps-0.2/seed-0/outer.csv"))
        .unwrap();
    let mut lines = text.lines();
    assert!(
        lines
            .next()
            .unwrap()
            .ends_with(",flagged,flag_precision,flag_recall"),
        "{text}"
    );
    for l in lines {
        let f: Vec<&str> = l.split(',').collect();
        assert_eq!(f[2], "0", "no pair labelled: {l}");
        assert_eq!(f[15..], ["0", "NaN", "NaN"], "{l}");
    }
}

#[test]
fn bad_robust_parameters_are_errors_naming_the_key() {
    for (name, table, key) in [
        ("ens0", "kind = \"bt\"\nensemble = 0", "ensemble"),
        ("cot", "kind = \"coteaching\"\nwarmup = 0", "warmup"),
        (
            "cotr",
            "kind = \"coteaching\"\nforget_rate = 1.2\nwarmup = 2",
            "forget_rate",
        ),
        ("tau", "kind = \"rime\"\ntau = 2.0", "tau"),
        ("q1", "kind = \"bt\"\nqueries = \"entropy\"", "ensemble ≥ 2"),
        ("pool", "kind = \"bt\"\npool = 4", "pool"),
        (
            "cotens",
            "kind = \"coteaching\"\nforget_rate = 0.3\nwarmup = 2\nensemble = 3",
            "ensemble",
        ),
    ] {
        let d = setup(name, "clean", &format!("[[methods]]\n{table}\n"));
        let e = error(&d);
        assert!(e.contains(key), "{name}: {e}");
    }
}

/// The methods of a misspecification study: `unbiased` told the true ε, half and twice it,
/// the last two only where they differ from the first (ε > 0) and can run (ε̂ < 0.5).
const MISSPECIFIED: &str = "[[methods]]\nname = \"unbiased\"\nloss = { kind = \"unbiased\" }\n\n\
    [[methods]]\nname = \"unbiased_half\"\nloss = { kind = \"unbiased\" }\nepsilon_hat_scale = 0.5\n\
    epsilons = [0.2]\n\n\
    [[methods]]\nname = \"unbiased_twice\"\nloss = { kind = \"unbiased\" }\nepsilon_hat_scale = 2.0\n\
    epsilons = [0.2]\n";

#[test]
fn a_method_may_run_at_some_of_the_epsilons_with_a_misspecified_flip_rate() {
    let d = setup("misspecified", "clean", MISSPECIFIED);
    let study = load_study(&d.join("study.toml")).unwrap();
    let dirs = cell_dirs(&study);
    assert_eq!(
        dirs,
        [
            "CartPole-v1/unbiased/eps-0/seed-0",
            "CartPole-v1/unbiased/eps-0.2/seed-0",
            "CartPole-v1/unbiased_half/eps-0.2/seed-0",
            "CartPole-v1/unbiased_twice/eps-0.2/seed-0",
        ]
    );
    let hats: Vec<f64> = study
        .cells
        .iter()
        .map(|c| match c.method.loss {
            pbrl_reward::PreferenceLoss::Unbiased { epsilon_hat } => epsilon_hat,
            ref l => panic!("{l:?}"),
        })
        .collect();
    assert_eq!(hats, [0.0, 0.2, 0.1, 0.4]);
    // The cell's config writes ε̂ out, not the scale.
    let text = to_toml(&study.cells[3]).unwrap();
    assert!(
        text.contains("epsilon_hat = 0.4") && !text.contains("epsilon_hat_scale"),
        "{text}"
    );
    // A sweep and its report: the methods table has a dash where a method does not run.
    let out = d.join("out");
    sweep_ok(&d, &out, &["--jobs", "2", "--plot"]);
    let md = std::fs::read_to_string(out.join("results.md")).unwrap();
    let row = md
        .lines()
        .find(|l| l.starts_with("| unbiased_half |"))
        .unwrap_or_else(|| panic!("no unbiased_half row:\n{md}"));
    assert!(row.starts_with("| unbiased_half | — |"), "{row}");
}

#[test]
fn a_method_that_cannot_run_at_an_epsilon_or_skips_a_bad_one_names_its_key() {
    // Twice 0.4 is 0.8, which the unbiased loss cannot take: refused, naming the scale.
    let over = setup(
        "over",
        "clean",
        "[[methods]]\nname = \"twice\"\nloss = { kind = \"unbiased\" }\nepsilon_hat_scale = 2.0\n",
    );
    std::fs::write(
        over.join("study.toml"),
        std::fs::read_to_string(over.join("study.toml"))
            .unwrap()
            .replace("epsilons = [0.0, 0.2]", "epsilons = [0.0, 0.4]"),
    )
    .unwrap();
    let e = error(&over);
    assert!(
        e.contains("methods") && e.contains("epsilon_hat_scale = 2") && e.contains("ε = 0.4"),
        "{e}"
    );
    for (name, protocol, methods, want) in [
        (
            "outside",
            "clean",
            "[[methods]]\nname = \"bt\"\nepsilons = [0.3]\n",
            "methods[0].epsilons (bt): 0.3 is not one of",
        ),
        (
            "empty",
            "clean",
            "[[methods]]\nname = \"bt\"\nepsilons = []\n",
            "methods[0].epsilons (bt): empty",
        ),
        (
            "twice-eps",
            "clean",
            "[[methods]]\nname = \"bt\"\nepsilons = [0.2, 0.2]\n",
            "names an ε twice",
        ),
        // §6.6 chains a seed's ε cells: a method cannot skip some of them there.
        (
            "chained",
            "paper",
            "[[methods]]\nname = \"bt\"\nepsilons = [0.2]\n",
            "shared training environment",
        ),
    ] {
        let e = error(&setup(name, protocol, methods));
        assert!(e.contains(want), "{name}: {e}");
    }
}

#[test]
fn a_b_pref_teachers_cells_record_their_labels_distance_from_a_perfect_teacher() {
    let d = setup(
        "myopic",
        "clean",
        "[teacher]\ngamma = 0.9\nequal_threshold = 0.5\n",
    );
    let out = d.join("out");
    sweep_ok(&d, &out, &["--jobs", "2"]);
    let text =
        std::fs::read_to_string(out.join("cells/CartPole-v1/eps-0.2/seed-0/outer.csv")).unwrap();
    let head: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let col = head
        .iter()
        .position(|c| *c == "label_error")
        .unwrap_or_else(|| panic!("no label_error column: {head:?}"));
    for line in text.lines().skip(1) {
        let v: f64 = line.split(',').nth(col).unwrap().parse().unwrap();
        assert!(v.is_nan() || (0.0..=1.0).contains(&v), "{line}");
    }
    // The paper's teacher writes no such column (the published cells' files are unchanged).
    let plain = setup("plain-teacher", "clean", "");
    let out = plain.join("out");
    sweep_ok(&plain, &out, &["--jobs", "2"]);
    let text =
        std::fs::read_to_string(out.join("cells/CartPole-v1/eps-0.2/seed-0/outer.csv")).unwrap();
    assert!(!text.lines().next().unwrap().contains("label_error"));
}
