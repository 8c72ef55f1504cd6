//! The study files under configs/studies resolve into the paper's grid, and bad TOML is an
//! error naming the file, the key and the expected type.

use pbrl_reward::{OutputScale, TieRule};
use pbrl_study::config::{Protocol, load_study, load_task};
use pbrl_study::task::Quirks;
use std::path::{Path, PathBuf};

fn configs() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs")
}

/// Every study file shipped (configs/studies and its folders) loads, with at least one cell:
/// a user's `pbrl sweep` of any of them does not stop at its config.
#[test]
fn every_shipped_study_file_loads() {
    let mut stack = vec![configs().join("studies")];
    let mut loaded = 0;
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "toml") {
                let s = load_study(&p).unwrap_or_else(|e| panic!("{}: {e:#}", p.display()));
                assert!(!s.cells.is_empty(), "{}: no cells", p.display());
                loaded += 1;
            }
        }
    }
    assert!(loaded >= 20, "{loaded} study files");
}

#[test]
fn the_paper_study_is_the_papers_grid() {
    let mut s = load_study(&configs().join("studies/paper.toml")).unwrap();
    // Beside the grid, the two controls of every task and seed.
    let (learned, controls): (Vec<_>, Vec<_>) =
        s.cells.iter().cloned().partition(|c| c.reward.is_learned());
    assert_eq!(controls.len(), 4 * 2 * 10);
    assert!(controls.iter().all(|c| !c.baseline));
    s.cells = learned;
    assert_eq!(s.cells.len(), 4 * 4 * 10);
    assert_eq!(s.cells.iter().filter(|c| c.baseline).count(), 4 * 10);
    assert!(s.cells.iter().all(|c| c.baseline == (c.epsilon == 0.0)));
    assert!(s.cells.iter().all(|c| c.quirks == Quirks::paper()));
    let mut eps: Vec<f64> = s.cells.iter().map(|c| c.epsilon).collect();
    eps.sort_by(f64::total_cmp);
    eps.dedup();
    assert_eq!(eps, vec![0.0, 0.05, 0.2, 0.5]);
    let mut seeds: Vec<u64> = s.cells.iter().map(|c| c.seed).collect();
    seeds.sort();
    seeds.dedup();
    assert_eq!(seeds, (0..10).collect::<Vec<_>>());
    // Every cell's directory is distinct.
    let mut dirs: Vec<_> = s.cells.iter().map(|c| c.rel_dir()).collect();
    dirs.sort();
    dirs.dedup();
    assert_eq!(dirs.len(), s.cells.len());
    assert_eq!(
        s.cells[0].rel_dir(),
        Path::new("CartPole-v1/eps-0/seed-0"),
        "grid order: task, ε, seed"
    );
}

#[test]
fn clean_and_quick_studies_switch_what_they_say() {
    let clean = load_study(&configs().join("studies/clean.toml")).unwrap();
    // The grid's 160 cells and, as in the paper study, two controls per task and seed.
    assert_eq!(clean.cells.len(), 240);
    assert_eq!(
        clean
            .cells
            .iter()
            .filter(|c| !c.reward.is_learned())
            .count(),
        80
    );
    assert!(clean.cells.iter().all(|c| c.quirks == Quirks::clean()));
    assert!(clean.cells.iter().all(|c| c.protocol == Protocol::Clean));
    for (file, quirks) in [
        ("quick-paper.toml", Quirks::paper()),
        ("quick-clean.toml", Quirks::clean()),
    ] {
        let q = load_study(&configs().join("studies").join(file)).unwrap();
        assert_eq!(q.cells.len(), 4 * 4 * 2, "{file}");
        assert!(q.cells.iter().all(|c| c.quirks == quirks), "{file}");
        // Reduced budgets, the rest of the paper's configuration kept.
        let c = &q.cells[0].task;
        assert!(c.outer_iterations < 4 && c.ppo_iterations < 48 && c.eval_episodes < 20);
        assert_eq!((c.pairs, c.ppo.num_steps), (125, 2048));
    }
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pbrl-config-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn cartpole_text() -> String {
    std::fs::read_to_string(configs().join("tasks/cartpole.toml")).unwrap()
}

#[test]
fn bad_task_files_name_the_file_key_and_type() {
    let d = scratch("task");
    let err = |text: String| {
        let p = write(&d, "task.toml", &text);
        format!("{:#}", load_task(&p).unwrap_err())
    };
    let e = err(cartpole_text().replace("pairs = 125", "pairs = 125\npears = 3"));
    assert!(e.contains("task.toml") && e.contains("pears"), "{e}");
    assert!(e.contains("unknown field"), "{e}");
    let e = err(cartpole_text().replace("pairs = 125", "pairs = \"many\""));
    assert!(e.contains("task.toml") && e.contains("pairs"), "{e}");
    assert!(e.contains("expected usize") || e.contains("integer"), "{e}");
    let e = err(cartpole_text().replace("num_steps = 2048", "num_steps = 2048.5"));
    assert!(e.contains("num_steps") && e.contains("task.toml"), "{e}");
    let e = err(cartpole_text().replace("learning_rate = 0.00003", "learning_rate = -1.0"));
    assert!(
        e.contains("task.toml") && e.contains("learning_rate"),
        "{e}"
    );
    let e = err(cartpole_text().replace("\"CartPole-v1\"", "\"CartPole-v9\""));
    assert!(
        e.contains("CartPole-v9") && e.contains("pbrl env list"),
        "{e}"
    );
    let e = err(cartpole_text().replace("kind = \"sigmoid\"", "kind = \"softplus\""));
    assert!(e.contains("softplus") && e.contains("task.toml"), "{e}");
    let e = err(cartpole_text().replace("pairs = 125\n", ""));
    assert!(e.contains("missing field") && e.contains("pairs"), "{e}");
    let e = format!("{:#}", load_task(&d.join("absent.toml")).unwrap_err());
    assert!(e.contains("absent.toml"), "{e}");
}

#[test]
fn bad_study_files_name_the_file_and_key() {
    let d = scratch("study");
    write(&d, "cartpole.toml", &cartpole_text());
    let study = |body: &str| {
        let p = write(&d, "study.toml", body);
        load_study(&p)
    };
    let head = "name = \"t\"\nprotocol = \"paper\"\ntasks = [\"cartpole.toml\"]\n";
    let ok = study(&format!(
        "{head}epsilons = [0.0, 0.5]\nseeds = [3]\n[quirks]\nties = \"half\"\n"
    ))
    .unwrap();
    assert_eq!(ok.cells.len(), 2);
    assert_eq!(
        ok.cells[1].quirks.ties,
        TieRule::Half,
        "a quirk switched on its own"
    );
    assert!(
        ok.cells[1].quirks.eval_same_start,
        "the others keep the protocol's"
    );
    let e = |body: String| format!("{:#}", study(&body).unwrap_err());
    let m = e(format!("{head}epsilons = [0.0]\nseeds = [0]\ncolour = 1\n"));
    assert!(m.contains("study.toml") && m.contains("colour"), "{m}");
    let m = e(format!("{head}epsilons = [1.5]\nseeds = [0]\n"));
    assert!(
        m.contains("study.toml") && m.contains("epsilons") && m.contains("1.5"),
        "{m}"
    );
    let m = e(format!("{head}epsilons = [0.0]\nseeds = [-1]\n"));
    assert!(m.contains("study.toml") && m.contains("seeds"), "{m}");
    let m = e(
        "name = \"t\"\nprotocol = \"sloppy\"\ntasks = []\nepsilons = [0.0]\nseeds = [0]\n".into(),
    );
    assert!(m.contains("protocol") && m.contains("sloppy"), "{m}");
    let m = e(format!(
        "{head}epsilons = [0.0]\nseeds = [0]\n[overrides]\nppo_iterations = 0\n"
    ));
    assert!(
        m.contains("overrides") && m.contains("ppo_iterations"),
        "{m}"
    );
    let m = e("name = \"t\"\nprotocol = \"paper\"\ntasks = [\"nope.toml\"]\nepsilons = [0.0]\nseeds = [0]\n".into());
    assert!(m.contains("nope.toml"), "{m}");
    let m = e(format!(
        "{head}epsilons = [0.0]\nseeds = [0]\n[quirks]\nties = \"coin\"\n"
    ));
    assert!(m.contains("ties") && m.contains("coin"), "{m}");
}

#[test]
fn the_appendix_e_study_is_the_papers_sac_grid() {
    let s = load_study(&configs().join("studies/appendix-e.toml")).unwrap();
    assert_eq!(s.cells.len(), 2 * 4 * 3, "2 MuJoCo tasks × 4 ε × 3 seeds");
    assert_eq!(s.cells.iter().filter(|c| c.baseline).count(), 2 * 3);
    for c in &s.cells {
        let sac = c.sac.as_ref().expect("every cell runs SAC");
        assert_eq!(c.task.outer_iterations, 4);
        assert_eq!(
            (c.task.pairs, c.task.reward_train.learning_rate),
            (250, 3e-5)
        );
        assert_eq!(
            (
                sac.steps_per_outer,
                sac.eval_every,
                sac.eval_episodes,
                sac.baseline_steps
            ),
            (15_000, 500, 10, 58_001)
        );
        let k = &sac.config;
        assert_eq!(k, &pbrl_sac::SacConfig::paper());
        assert_eq!(
            (
                k.buffer_size,
                k.learning_starts,
                k.batch_size,
                k.policy_frequency
            ),
            (500_000, 5_000, 256, 4)
        );
        assert_eq!(
            (k.gamma, k.tau, k.policy_lr, k.q_lr),
            (0.99, 0.005, 3e-4, 1e-3)
        );
        assert_eq!(k.hidden, vec![256, 256]);
    }
    let q = load_study(&configs().join("studies/appendix-e-quick-paper.toml")).unwrap();
    assert_eq!(q.cells.len(), 2 * 4 * 2);
    let clean = load_study(&configs().join("studies/appendix-e-clean.toml")).unwrap();
    assert!(clean.cells.iter().all(|c| c.quirks == Quirks::clean()));
    // The diagnostic beside it: appendix E's InvertedPendulum ε = 0 cells, their baselines off
    // and SAC paid the sigmoid-scaled output; everything else (the streams' inputs included)
    // the same, so each of its cells is a twin of one of appendix E's.
    let e = load_study(&configs().join("studies/appendix-e.toml")).unwrap();
    let sig = load_study(&configs().join("studies/appendix-e-sigmoid.toml")).unwrap();
    assert_eq!(sig.cells.len(), 3);
    for c in &sig.cells {
        let mut twin = e
            .cells
            .iter()
            .find(|x| x.task.env_id == c.task.env_id && x.seed == c.seed && x.epsilon == c.epsilon)
            .expect("a twin in appendix-e")
            .clone();
        assert_eq!(
            (twin.task.env_id.as_str(), twin.epsilon),
            ("InvertedPendulum-v4", 0.0)
        );
        assert_eq!(twin.task.reward_model.scale, OutputScale::Raw);
        twin.study = c.study.clone();
        twin.baseline = false;
        twin.task.reward_model.scale = OutputScale::Sigmoid { min: 0.0, max: 1.0 };
        assert_eq!(&twin, c, "seed {}", c.seed);
    }
}

#[test]
fn sac_studies_need_their_table_and_mujoco_tasks() {
    let d = scratch("sac");
    write(&d, "cartpole.toml", &cartpole_text());
    let pend = std::fs::read_to_string(configs().join("tasks/inverted_pendulum.toml")).unwrap();
    write(&d, "pendulum.toml", &pend);
    let sac_table =
        "[sac]\nsteps_per_outer = 100\neval_every = 50\neval_episodes = 2\nbaseline_steps = 101\n";
    let study = |body: &str| {
        let p = write(&d, "study.toml", body);
        load_study(&p).map_err(|e| format!("{e:#}"))
    };
    let head = "name = \"s\"\nprotocol = \"paper\"\nepsilons = [0.0]\nseeds = [0]\n";
    let ok = study(&format!(
        "{head}learner = \"sac\"\ntasks = [\"pendulum.toml\"]\n{sac_table}\
         [sac.steps_per_outer_by_task]\n\"InvertedPendulum-v4\" = 70\n"
    ))
    .unwrap();
    let cell = ok.cells[0].sac.as_ref().unwrap();
    assert_eq!(cell.steps_per_outer, 70, "the per-task budget wins");
    assert_eq!(
        cell.config,
        pbrl_sac::SacConfig::paper(),
        "[sac.config] defaults to the paper's"
    );
    let m = study(&format!(
        "{head}learner = \"sac\"\ntasks = [\"pendulum.toml\"]\n"
    ))
    .unwrap_err();
    assert!(m.contains("[sac]"), "{m}");
    let m = study(&format!("{head}tasks = [\"pendulum.toml\"]\n{sac_table}")).unwrap_err();
    assert!(m.contains("learner"), "{m}");
    let m = study(&format!(
        "{head}learner = \"sac\"\ntasks = [\"cartpole.toml\"]\n{sac_table}"
    ))
    .unwrap_err();
    assert!(
        m.contains("continuous actions") && m.contains("CartPole-v1"),
        "{m}"
    );
    let m = study(&format!(
        "{head}learner = \"sac\"\ntasks = [\"pendulum.toml\"]\n{}",
        sac_table.replace("eval_every = 50", "eval_every = 0")
    ))
    .unwrap_err();
    assert!(m.contains("eval_every"), "{m}");
    let m = study(&format!(
        "{head}learner = \"sac\"\ntasks = [\"pendulum.toml\"]\n{sac_table}[sac.config]\ntau = 0.5\n"
    ))
    .unwrap_err();
    assert!(
        m.contains("missing field"),
        "a partial [sac.config] is an error: {m}"
    );
}
