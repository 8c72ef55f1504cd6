//! A config file tells the truth: every key of every shipped task file is honoured (changing
//! it changes the resolved cell that is written into the results directory), and a key that
//! no struct reads is an error naming it.

use pbrl_study::config::{load_study, to_toml};
use std::path::{Path, PathBuf};

fn configs() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs")
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pbrl-keys-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The path of every leaf value (tables recursed, arrays by index).
fn leaves(v: &toml::Value, path: &mut Vec<String>, out: &mut Vec<Vec<String>>) {
    match v {
        toml::Value::Table(t) => {
            if t.contains_key("kind") {
                // An enum's tag: changing it changes the variant (and its fields), one key.
                path.push("kind".into());
                out.push(path.clone());
                path.pop();
            }
            for (k, x) in t.iter().filter(|(k, _)| *k != "kind") {
                path.push(k.clone());
                leaves(x, path, out);
                path.pop();
            }
        }
        toml::Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                path.push(i.to_string());
                leaves(x, path, out);
                path.pop();
            }
        }
        _ => out.push(path.clone()),
    }
}

fn slot<'a>(v: &'a mut toml::Value, path: &[String]) -> &'a mut toml::Value {
    path.iter().fold(v, |v, k| match v {
        toml::Value::Table(t) => t.get_mut(k).unwrap(),
        toml::Value::Array(a) => &mut a[k.parse::<usize>().unwrap()],
        _ => panic!("{path:?}"),
    })
}

/// A different value that keeps the file valid.
fn mutate(root: &mut toml::Value, path: &[String]) {
    if path.last().map(String::as_str) == Some("kind") {
        let table = slot(root, &path[..path.len() - 1]);
        let next = match table["kind"].as_str().unwrap() {
            "sigmoid" => "neg_sigmoid",
            _ => "raw",
        };
        let mut t = toml::Table::new();
        t.insert("kind".into(), toml::Value::String(next.into()));
        *table = toml::Value::Table(t);
        return;
    }
    let v = slot(root, path);
    *v = match v.clone() {
        toml::Value::Integer(i) => toml::Value::Integer(i * 2),
        toml::Value::Float(f) => toml::Value::Float(if f == 0.0 { 0.5 } else { f * 0.5 }),
        toml::Value::Boolean(b) => toml::Value::Boolean(!b),
        toml::Value::String(s) => toml::Value::String(
            match s.as_str() {
                "CartPole-v1" => "Acrobot-v1",
                "Acrobot-v1" => "CartPole-v1",
                "InvertedPendulum-v4" => "HalfCheetah-v4",
                "HalfCheetah-v4" => "InvertedPendulum-v4",
                "Pendulum-v1" => "HalfCheetah-v4",
                "Swimmer-v4" => "HalfCheetah-v4",
                "Reacher-v4" => "HalfCheetah-v4",
                "LunarLander-v3" => "CartPole-v1",
                "LunarLanderContinuous-v3" => "HalfCheetah-v4",
                other => panic!("no mutation for {other:?} at {path:?}"),
            }
            .into(),
        ),
        other => panic!("no mutation for {other:?} at {path:?}"),
    };
}

/// The resolved `config.toml` of the ε = 0, seed 0 cell of a study over `task_text`.
fn resolved(dir: &Path, task_text: &str) -> anyhow::Result<String> {
    std::fs::write(dir.join("task.toml"), task_text).unwrap();
    let study = dir.join("study.toml");
    std::fs::write(
        &study,
        "name = \"k\"\nprotocol = \"paper\"\ntasks = [\"task.toml\"]\nepsilons = [0.0]\nseeds = [0]\n",
    )
    .unwrap();
    to_toml(&load_study(&study)?.cells[0])
}

#[test]
fn every_key_of_every_shipped_task_file_changes_the_resolved_cell() {
    let d = scratch("honoured");
    let mut checked = 0;
    for file in [
        "cartpole.toml",
        "acrobot.toml",
        "inverted_pendulum.toml",
        "half_cheetah.toml",
        "pendulum.toml",
        "swimmer.toml",
        "reacher.toml",
        "lunar_lander.toml",
        "lunar_lander_continuous.toml",
    ] {
        let text = std::fs::read_to_string(configs().join("tasks").join(file)).unwrap();
        let base_value: toml::Value = toml::from_str(&text).unwrap();
        let base = resolved(&d, &text).unwrap();
        let mut paths = Vec::new();
        leaves(&base_value, &mut Vec::new(), &mut paths);
        assert!(paths.len() > 30, "{file}: {} keys", paths.len());
        for path in paths {
            let mut v = base_value.clone();
            mutate(&mut v, &path);
            let text = toml::to_string(&v).unwrap();
            let cell = resolved(&d, &text)
                .unwrap_or_else(|e| panic!("{file}: {} changed: {e:#}", path.join(".")));
            assert_ne!(
                cell,
                base,
                "{file}: changing {} leaves the resolved cell as it was (ignored or overwritten)",
                path.join(".")
            );
            checked += 1;
        }
    }
    assert!(checked > 120, "{checked} keys checked");
}

#[test]
fn an_unknown_key_in_any_table_of_a_task_file_is_an_error_naming_it() {
    let d = scratch("unknown");
    let text = std::fs::read_to_string(configs().join("tasks/half_cheetah.toml")).unwrap();
    let base: toml::Value = toml::from_str(&text).unwrap();
    let tables: [&[&str]; 5] = [
        &[],
        &["reward_model"],
        &["reward_model", "scale"],
        &["reward_train"],
        &["ppo"],
    ];
    // Keys the study sets from elsewhere are not accepted in the file either.
    let stray: [(&[&str], &str); 2] = [
        (&["reward_train"], "segment_len"),
        (&["reward_train"], "mask_padding"),
    ];
    let cases = tables.iter().map(|t| (*t, "bogus_key")).chain(stray);
    for (table, key) in cases {
        let mut v = base.clone();
        let path: Vec<String> = table.iter().map(|s| s.to_string()).collect();
        let toml::Value::Table(t) = slot(&mut v, &path) else {
            panic!()
        };
        t.insert(key.into(), toml::Value::Integer(7));
        let err = resolved(&d, &toml::to_string(&v).unwrap()).unwrap_err();
        let msg = format!("{err:#}");
        assert!(
            msg.contains(key) && msg.contains("task.toml"),
            "[{}] {key}: {msg}",
            table.join(".")
        );
    }
}

/// The resolved cells of a study file over the shipped CartPole task.
fn study_cells(dir: &Path, extra: &str) -> anyhow::Result<Vec<String>> {
    let study = dir.join("study.toml");
    std::fs::write(
        &study,
        format!(
            "name = \"k\"\nprotocol = \"paper\"\ntasks = [{:?}]\nepsilons = [0.0, 0.2]\n\
             seeds = [0]\n{extra}",
            configs().join("tasks/cartpole.toml")
        ),
    )
    .unwrap();
    load_study(&study)?.cells.iter().map(to_toml).collect()
}

#[test]
fn every_study_key_changes_the_resolved_cells_and_bad_teachers_are_named() {
    let d = scratch("study");
    let base = study_cells(&d, "").unwrap();
    for extra in [
        "common_random_numbers = true\n",
        "baseline = false\n",
        "seeds_by_task = { \"CartPole-v1\" = [3, 4] }\n",
        "[quirks]\nties = \"half\"\n",
        "[quirks]\nmask_padding = true\n",
        "[quirks]\nshared_normalizer = true\n",
        "[quirks]\neval_same_start = false\n",
        "[quirks]\nshared_training_env = false\n",
        "[quirks]\naccumulate_labels = true\n",
        "[quirks]\nnormalize_reward = true\n",
        "[quirks]\nsegment_windows = true\n",
        "[teacher]\nbeta = 2.0\n",
        "[teacher]\ngamma = 0.9\n",
        "[teacher]\nskip_threshold = 1.0\n",
        "[teacher]\nequal_threshold = 0.5\n",
        "[teacher]\nties = \"drop\"\n",
        "[overrides]\npairs = 7\n",
    ] {
        let cells = study_cells(&d, extra).unwrap_or_else(|e| panic!("{extra}: {e:#}"));
        assert_ne!(cells, base, "{extra} changed no cell");
    }
    // `continue_envs` (without §6.6, which it needs) is written into the cells it changes.
    let own_envs = study_cells(&d, "[quirks]\nshared_training_env = false\n").unwrap();
    let continued = study_cells(
        &d,
        "[quirks]\nshared_training_env = false\ncontinue_envs = true\n",
    )
    .unwrap();
    assert_ne!(continued, own_envs);
    assert!(
        continued[0].contains("continue_envs = true"),
        "{}",
        continued[0]
    );
    assert!(!own_envs[0].contains("continue_envs"), "{}", own_envs[0]);
    // A SAC study cannot take it.
    let sac = std::fs::read_to_string(configs().join("studies/appendix-e.toml"))
        .unwrap()
        .replace("\"../tasks/", &format!("\"{}/tasks/", configs().display()));
    std::fs::write(
        d.join("sac.toml"),
        format!("{sac}\n[quirks]\ncontinue_envs = true\n"),
    )
    .unwrap();
    let msg = format!("{:#}", load_study(&d.join("sac.toml")).unwrap_err());
    assert!(
        msg.contains("quirks.continue_envs") && msg.contains("PPO studies only"),
        "{msg}"
    );
    let cells = study_cells(&d, "[teacher]\nbeta = 2.0\ngamma = 0.9\n").unwrap();
    assert!(
        cells[1].contains("beta = 2.0") && cells[1].contains("gamma = 0.9"),
        "{}",
        cells[1]
    );
    for (extra, names) in [
        ("[teacher]\ngamma = 1.5\n", ["teacher", "gamma"]),
        ("[teacher]\nbeta = -1.0\n", ["teacher", "beta"]),
        (
            "[teacher]\ntemperature = 1.0\n",
            ["study.toml", "temperature"],
        ),
        (
            "[quirks]\nties = \"half\"\n[teacher]\nties = \"drop\"\n",
            ["[teacher] ties", "[quirks] ties"],
        ),
        ("epsilons = [0.2]\n", ["study.toml", "epsilons"]),
        (
            "[teacher]\nkind = \"human\"\n",
            ["teacher.annotator", "human"],
        ),
        (
            "[teacher]\nkind = \"human\"\nannotator = \"ann\"\n",
            ["epsilons = [0.0, 0.2]", "ε = 0 alone"],
        ),
        (
            "[teacher]\nkind = \"replay\"\nannotator = \"ann\"\n",
            ["teacher.labels", "replay"],
        ),
        (
            "[teacher]\nkind = \"replay\"\nannotator = \"ann\"\nlabels = \"nowhere.jsonl\"\n",
            ["teacher.labels", "nowhere.jsonl is not a file"],
        ),
        (
            "[teacher]\nkind = \"human\"\nannotator = \"ann\"\nbeta = 1.0\n",
            ["teacher.beta", "synthetic teacher"],
        ),
        (
            "[teacher]\nkind = \"campaign\"\nannotator = \"ann\"\n",
            ["teacher.labels", "kind = \"campaign\" needs"],
        ),
        (
            "[teacher]\nkind = \"human\"\nannotator = \"ann\"\npairs = \"x.pairs\"\n",
            ["teacher.pairs", "kind = \"campaign\" only"],
        ),
        (
            "[teacher]\nannotator = \"ann\"\n",
            ["teacher.annotator", "\"replay\" or \"campaign\" only"],
        ),
        (
            "[quirks]\ncontinue_envs = true\n",
            ["quirks.continue_envs", "shared_training_env = false"],
        ),
        (
            "seeds_by_task = { \"Acrobot-v1\" = [1] }\n",
            ["seeds_by_task names \"Acrobot-v1\"", "CartPole-v1"],
        ),
        (
            "seeds_by_task = { \"CartPole-v1\" = [] }\n",
            ["seeds_by_task.\"CartPole-v1\"", "no seed"],
        ),
        (
            "seeds_by_task = { \"CartPole-v1\" = [2, 2] }\n",
            ["seeds_by_task.\"CartPole-v1\"", "twice"],
        ),
    ] {
        let msg = format!("{:#}", study_cells(&d, extra).unwrap_err());
        for n in names {
            assert!(msg.contains(n), "{extra}: {msg}");
        }
    }
}

/// The cells of a study of `protocol` on `task` with `extra` lines.
fn protocol_cells(
    dir: &Path,
    protocol: &str,
    task: &str,
    extra: &str,
) -> anyhow::Result<Vec<pbrl_study::config::CellSpec>> {
    let study = dir.join("study.toml");
    std::fs::write(
        &study,
        format!(
            "name = \"k\"\nprotocol = \"{protocol}\"\ntasks = [{:?}]\nepsilons = [0.0]\n\
             seeds = [0]\n{extra}",
            configs().join("tasks").join(task)
        ),
    )
    .unwrap();
    Ok(load_study(&study)?.cells)
}

#[test]
fn the_learning_protocol_trains_published_ppo_over_its_label_budget() {
    use pbrl_study::config::Quirks;
    use pbrl_study::task::EnvStack;
    let d = scratch("learning");
    // Defaults: 1,000 labels in rounds of 100; LunarLanderContinuous's published PPO (RL Zoo,
    // 1 M steps = 61 iterations of 16 × 1024) split into 10 rounds of 6 iterations.
    let cells = protocol_cells(&d, "learning", "lunar_lander_continuous.toml", "").unwrap();
    let t = &cells[0].task;
    let published = pbrl_ppo::published::published("LunarLanderContinuous-v3").unwrap();
    assert_eq!(cells[0].quirks, Quirks::learning());
    assert!(
        cells[0].quirks.accumulate_labels
            && cells[0].quirks.normalize_reward
            && cells[0].quirks.segment_windows
    );
    assert_eq!(t.ppo, (published.config)());
    assert_eq!(
        (t.outer_iterations, t.pairs, t.ppo_iterations),
        (10, 100, 6)
    );
    assert_eq!(
        (t.stack, t.reward_clip, t.eval_every),
        (EnvStack::Published, None, 6)
    );
    // The keys, each honoured.
    let cells = protocol_cells(
        &d,
        "learning",
        "half_cheetah.toml",
        "[learning]\npairs_per_round = 30\nlabel_budget = 300\nevals_per_round = 4\n",
    )
    .unwrap();
    let t = &cells[0].task;
    // CleanRL's HalfCheetah: 1 M steps = 488 iterations of 2048, 48 per round.
    assert_eq!(
        (t.outer_iterations, t.pairs, t.ppo_iterations),
        (10, 30, 48)
    );
    assert_eq!(t.eval_every, 12);
    assert!(t.ppo.anneal_lr && t.ppo.learning_rate == 3e-4 && t.ppo.ent_coef == 0.0);
    // ppo = "task": the task file's PPO and wrappers, the rounds from the budget.
    let cells = protocol_cells(
        &d,
        "learning",
        "half_cheetah.toml",
        "[learning]\nppo = \"task\"\npairs_per_round = 50\nlabel_budget = 200\n",
    )
    .unwrap();
    let t = &cells[0].task;
    assert_eq!((t.outer_iterations, t.pairs, t.ppo_iterations), (4, 50, 48));
    assert_eq!((t.stack, t.ppo.learning_rate), (EnvStack::Paper, 1e-5));
    // The switches can still be set one by one.
    let cells = protocol_cells(
        &d,
        "learning",
        "pendulum.toml",
        "[quirks]\naccumulate_labels = false\n",
    )
    .unwrap();
    assert!(!cells[0].quirks.accumulate_labels && cells[0].quirks.normalize_reward);
    // Bad input, each error naming its key.
    for (protocol, task, extra, names) in [
        (
            "paper",
            "pendulum.toml",
            "[learning]\nlabel_budget = 100\n",
            &["[learning]", "protocol = \"learning\""][..],
        ),
        (
            "clean",
            "pendulum.toml",
            "[learning]\n",
            &["[learning]", "Clean"][..],
        ),
        (
            "learning",
            "pendulum.toml",
            "[learning]\npairs_per_round = 30\nlabel_budget = 100\n",
            &[
                "learning.label_budget = 100",
                "learning.pairs_per_round = 30",
            ][..],
        ),
        (
            "learning",
            "pendulum.toml",
            "[learning]\nlabel_budget = 0\n",
            &["learning.label_budget = 0", "positive"][..],
        ),
        (
            "learning",
            "pendulum.toml",
            "[learning]\nlabel_budget = -300\n",
            &["learning.label_budget = -300", "positive"][..],
        ),
        (
            "learning",
            "pendulum.toml",
            "[learning]\npairs_per_round = -10\n",
            &["learning.pairs_per_round = -10"][..],
        ),
        (
            "learning",
            "pendulum.toml",
            "[overrides]\nouter_iterations = 2\n",
            &["overrides.outer_iterations", "label_budget"][..],
        ),
        (
            "learning",
            "pendulum.toml",
            "[learning]\nbudget = 100\n",
            &["budget", "study.toml"][..],
        ),
        (
            // Pendulum's published budget is 24 iterations: 100 rounds leave none.
            "learning",
            "pendulum.toml",
            "[learning]\npairs_per_round = 10\nlabel_budget = 1000\n",
            &["learning", "100 preference rounds", "24 PPO iterations"][..],
        ),
        (
            "learning",
            "pendulum.toml",
            "[learning]\nevals_per_round = 5\n",
            &["learning.evals_per_round = 5", "2 PPO iterations"][..],
        ),
    ] {
        let msg = format!(
            "{:#}",
            protocol_cells(&d, protocol, task, extra).unwrap_err()
        );
        for n in names {
            assert!(msg.contains(n), "{protocol} {extra}: {msg}");
        }
    }
}
