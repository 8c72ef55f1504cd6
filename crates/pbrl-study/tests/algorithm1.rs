//! Algorithm 1 on a tiny cell, and the paper's numbers in the task configurations (the
//! presets in code and the files under configs/tasks, which must agree).

use pbrl_study::cell::run_cell;
use pbrl_study::config::{CellSpec, Protocol, load_task};
use pbrl_study::task::TaskConfig;
use std::path::Path;

fn task_file(name: &str) -> TaskConfig {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../configs/tasks")
        .join(name);
    load_task(&path).unwrap()
}

fn tiny(env_id: &str) -> TaskConfig {
    let mut t = TaskConfig::paper(env_id).unwrap();
    t.outer_iterations = 2;
    t.ppo_iterations = 2;
    t.pairs = 12;
    t.eval_episodes = 3;
    t.ppo.num_steps = 64;
    t.ppo.num_minibatches = 4;
    t.ppo.update_epochs = 2;
    t.reward_model.hidden = vec![16, 16];
    t.reward_train.epochs = 2;
    t
}

#[test]
fn paper_configs_have_the_papers_numbers() {
    for (id, file, pairs, lr, ppo_lr) in [
        ("CartPole-v1", "cartpole.toml", 125, 1e-4, 3e-5),
        ("Acrobot-v1", "acrobot.toml", 125, 1e-4, 3e-5),
        (
            "InvertedPendulum-v4",
            "inverted_pendulum.toml",
            250,
            3e-5,
            1e-5,
        ),
        ("HalfCheetah-v4", "half_cheetah.toml", 250, 3e-5, 1e-5),
        ("Pendulum-v1", "pendulum.toml", 250, 3e-5, 1e-5),
        ("Swimmer-v4", "swimmer.toml", 250, 3e-5, 1e-5),
        ("Reacher-v4", "reacher.toml", 250, 3e-5, 1e-5),
        ("LunarLander-v3", "lunar_lander.toml", 125, 1e-4, 3e-5),
        (
            "LunarLanderContinuous-v3",
            "lunar_lander_continuous.toml",
            250,
            3e-5,
            1e-5,
        ),
    ] {
        let t = task_file(file);
        assert_eq!(
            t,
            TaskConfig::paper(id).unwrap(),
            "{file} is the paper's {id}"
        );
        assert_eq!(
            (t.outer_iterations, t.pairs, t.segment_len, t.eval_episodes),
            (4, pairs, 50, 20),
            "{id}"
        );
        assert_eq!(t.steps_per_outer(), 98_304, "{id}: 48 × 2048");
        assert_eq!(t.outer_iterations * t.steps_per_outer(), 393_216);
        let val = (t.pairs as f64 * t.reward_train.val_fraction).round() as usize;
        assert_eq!(
            (t.pairs - val, val),
            (pairs * 4 / 5, pairs / 5),
            "{id}: 80/20 split"
        );
        assert_eq!(
            (
                t.reward_train.learning_rate,
                t.reward_train.epochs,
                t.reward_train.batch_size
            ),
            (lr, 9, 32)
        );
        assert_eq!(
            (t.ppo.learning_rate, t.ppo.ent_coef, t.ppo.hidden.clone()),
            (ppo_lr, 0.02, vec![128, 128])
        );
        assert_eq!(t.reward_model.hidden, vec![256, 256, 256]);
        assert_eq!(
            (t.ppo.num_envs, t.ppo.num_minibatches, t.ppo.update_epochs),
            (1, 32, 10),
            "{id}: minibatch 64"
        );
        assert_eq!((t.ppo.max_grad_norm, t.ppo.adam_epsilon), (0.5, 1e-5));
    }
    use pbrl_reward::OutputScale::*;
    let scale = |f| task_file(f).reward_model.scale;
    assert_eq!(scale("cartpole.toml"), Sigmoid { min: 0.0, max: 1.0 });
    assert_eq!(scale("acrobot.toml"), NegSigmoid);
    assert_eq!(
        scale("inverted_pendulum.toml"),
        Sigmoid { min: 0.0, max: 1.0 }
    );
    assert_eq!(
        scale("half_cheetah.toml"),
        Sigmoid {
            min: -10.0,
            max: 10.0
        }
    );
    assert_eq!(task_file("cartpole.toml").reward_clip, None);
    assert_eq!(
        task_file("inverted_pendulum.toml").reward_clip,
        Some((0.0, 1.0))
    );
    assert_eq!(
        task_file("half_cheetah.toml").reward_clip,
        Some((-10.0, 10.0))
    );
    assert!(TaskConfig::paper("Pong-v5").is_none());
}

#[test]
fn a_tiny_cell_runs_algorithm_1_and_the_baseline_deterministically() {
    let (device, _) = pbrl_nn::select_device(None).unwrap();
    let task = tiny("CartPole-v1");
    let mut phases = Vec::new();
    let spec = |seed, baseline| CellSpec {
        baseline,
        ..CellSpec::new(task.clone(), seed, 0.2, Protocol::Paper)
    };
    let r = run_cell(&spec(3, true), None, &device, &mut |p: &str| {
        phases.push(p.to_string())
    })
    .unwrap();
    // 2 outer × 2 PPO iterations for each agent, each evaluated.
    assert_eq!(r.outer.len(), 2);
    assert_eq!(r.evals_of("pbrl").count(), 4);
    assert_eq!(r.evals_of("baseline").count(), 4);
    let evals = &r.learner.evals;
    assert!(evals.iter().all(|x| x.eval.returns.len() == 3));
    assert_eq!(evals.last().unwrap().steps, 4 * 64);
    // ppo.csv: a header and a row per evaluation.
    let csv = String::from_utf8(r.learner.curves.csv.clone()).unwrap();
    assert_eq!(r.learner.curves.file, "ppo.csv");
    assert_eq!(csv.lines().count(), 1 + 8);
    assert!(csv.starts_with("agent,outer,iteration,steps,eval_mean,"));
    for o in &r.outer {
        assert_eq!(o.pairs, 12, "the paper's teacher labels every pair");
        assert!(
            o.report.best_val_accuracy.is_nan()
                || (0.0..=1.0).contains(&o.report.best_val_accuracy)
        );
    }
    assert!(
        phases.iter().any(|p| p.contains("collecting 12 pairs"))
            && phases.iter().any(|p| p.contains("baseline PPO iteration"))
    );
    // Same seed, same everything.
    let again = run_cell(&spec(3, true), None, &device, &mut |_: &str| {}).unwrap();
    let key = |r: &pbrl_study::cell::CellResult| {
        let evals: Vec<_> = r
            .learner
            .evals
            .iter()
            .map(|x| x.eval.returns.clone())
            .collect();
        let curves = String::from_utf8(r.learner.curves.csv.clone()).unwrap();
        let outer: Vec<_> = r
            .outer
            .iter()
            .map(|o| format!("{:?}", o.report.epochs))
            .collect();
        format!("{evals:?}{curves}{outer:?}")
    };
    assert_eq!(key(&r), key(&again));
    let other = run_cell(&spec(4, false), None, &device, &mut |_: &str| {}).unwrap();
    assert_ne!(key(&r), key(&other));
}

#[test]
fn a_tiny_mujoco_cell_runs_with_the_clean_switches() {
    let (device, _) = pbrl_nn::select_device(None).unwrap();
    let mut task = tiny("InvertedPendulum-v4");
    task.ppo.num_steps = 32;
    let spec = CellSpec::new(task, 1, 0.5, Protocol::Clean);
    let r = run_cell(&spec, None, &device, &mut |_: &str| {}).unwrap();
    assert_eq!(r.learner.evals.len(), 4);
    // Independent evaluation starts: the episodes are not all from one state.
    assert!(
        r.learner
            .evals
            .iter()
            .all(|x| x.eval.returns.iter().all(|&g| g >= 1.0))
    );
    assert!(r.outer.iter().all(|o| o.report.effective_flip_rate <= 1.0));
}

/// The tasks beyond the paper run a (tiny) cell under both protocols, the baseline beside the
/// PbRL agent, with their shipped task files' settings otherwise: every episode of an
/// evaluation returns a finite return and the teacher labels every pair.
#[test]
fn tiny_cells_run_on_the_tasks_beyond_the_paper() {
    let (device, _) = pbrl_nn::select_device(None).unwrap();
    for (id, protocol) in [
        ("LunarLander-v3", Protocol::Paper),
        ("LunarLanderContinuous-v3", Protocol::Clean),
        ("Pendulum-v1", Protocol::Paper),
        ("Swimmer-v4", Protocol::Clean),
        ("Reacher-v4", Protocol::Paper),
    ] {
        let mut task = tiny(id);
        task.ppo.num_steps = 32;
        let spec = CellSpec {
            baseline: true,
            ..CellSpec::new(task, 2, 0.2, protocol)
        };
        let r = run_cell(&spec, None, &device, &mut |_: &str| {})
            .unwrap_or_else(|e| panic!("{id}: {e:#}"));
        assert_eq!(r.evals_of("pbrl").count(), 4, "{id}");
        assert_eq!(r.evals_of("baseline").count(), 4, "{id}");
        assert!(
            r.learner
                .evals
                .iter()
                .all(|x| x.eval.returns.len() == 3 && x.eval.returns.iter().all(|g| g.is_finite())),
            "{id}"
        );
        assert!(r.outer.iter().all(|o| o.pairs == 12), "{id}");
    }
}

/// `accumulate_labels`: round d's reward training sees every label of rounds 0..=d (the 80/20
/// split over all of them); without it (the paper), its own round's alone. Off by default in
/// both protocols.
#[test]
fn accumulated_labels_train_the_reward_model_on_every_round_so_far() {
    let (device, _) = pbrl_nn::select_device(None).unwrap();
    assert!(
        !Protocol::Paper.quirks().accumulate_labels && !Protocol::Clean.quirks().accumulate_labels
    );
    let task = tiny("CartPole-v1");
    let trained = |accumulate: bool| {
        let mut spec = CellSpec::new(task.clone(), 5, 0.0, Protocol::Paper);
        spec.quirks.accumulate_labels = accumulate;
        let r = run_cell(&spec, None, &device, &mut |_: &str| {}).unwrap();
        r.outer
            .iter()
            .map(|o| (o.pairs, o.report.train_pairs + o.report.val_pairs))
            .collect::<Vec<_>>()
    };
    let paper = trained(false);
    assert!(
        paper
            .iter()
            .all(|&(labelled, seen)| labelled == 12 && seen == 12),
        "{paper:?}"
    );
    let kept = trained(true);
    assert_eq!(kept, vec![(12, 12), (12, 24)]);
}

/// `continue_envs`: the PbRL agent's training environment continues across rounds instead of
/// being reset with the run seed at each. Pendulum's episodes last 200 steps and a round here is
/// 128: reset every round, no training episode ever ends; continued, the first ends in the
/// second round, at step 200.
#[test]
fn continued_training_environments_finish_episodes_that_span_rounds() {
    let (device, _) = pbrl_nn::select_device(None).unwrap();
    assert!(!Protocol::Paper.quirks().continue_envs && !Protocol::Learning.quirks().continue_envs);
    let mut task = tiny("Pendulum-v1");
    task.ppo.num_envs = 1;
    let run = |continued: bool| {
        let mut spec = CellSpec::new(task.clone(), 2, 0.0, Protocol::Clean);
        spec.quirks.continue_envs = continued;
        let r = run_cell(&spec, None, &device, &mut |_: &str| {}).unwrap();
        String::from_utf8(r.learner.episodes.csv).unwrap()
    };
    let ended = |csv: &str| -> Vec<(usize, usize)> {
        csv.lines()
            .skip(1)
            .filter(|l| l.starts_with("pbrl,"))
            .map(|l| {
                let f: Vec<&str> = l.split(',').collect();
                (f[1].parse().unwrap(), f[3].parse().unwrap())
            })
            .collect()
    };
    assert_eq!(ended(&run(false)), vec![]);
    let continued = run(true);
    assert_eq!(ended(&continued), vec![(256, 200)], "{continued}");
    assert_eq!(run(true), continued, "not deterministic");
}

/// `normalize_reward`: each round records r̂'s mean and spread over its labelled pairs'
/// transitions, and the agent then trains on the standardised reward (so on other numbers than
/// the paper's r̂); off by default in both protocols, and then nothing is recorded.
#[test]
fn a_normalised_reward_is_measured_per_round_and_changes_what_the_agent_learns() {
    let (device, _) = pbrl_nn::select_device(None).unwrap();
    assert!(
        !Protocol::Paper.quirks().normalize_reward && !Protocol::Clean.quirks().normalize_reward
    );
    let task = tiny("Pendulum-v1");
    let run = |normalize: bool| {
        let mut spec = CellSpec::new(task.clone(), 6, 0.0, Protocol::Clean);
        spec.quirks.normalize_reward = normalize;
        run_cell(&spec, None, &device, &mut |_: &str| {}).unwrap()
    };
    let (plain, normalised) = (run(false), run(true));
    assert!(plain.outer.iter().all(|o| o.reward_moments.is_none()));
    for o in &normalised.outer {
        let (mean, sd) = o.reward_moments.expect("recorded");
        assert!(
            mean.is_finite() && sd > 0.0,
            "round {}: {mean} {sd}",
            o.outer
        );
    }
    // The same pairs and reward model in round 0 (nothing the agent did differs yet) ...
    assert_eq!(
        plain.outer[0].report.best_val_accuracy.to_bits(),
        normalised.outer[0].report.best_val_accuracy.to_bits()
    );
    // ... and another agent after training on the standardised reward.
    let curves = |r: &pbrl_study::cell::CellResult| r.learner.curves.csv.clone();
    assert_ne!(curves(&plain), curves(&normalised));
}

/// A tiny learning-protocol cell: the published stack (Swimmer's CleanRL stack, the baseline's
/// reward normalised), evaluations every `eval_every` iterations and at each round's last (the
/// others NaN in `ppo.csv`, absent from the evaluations), and `reward.csv` with a row per
/// round of what the standardised r̂ paid on the agent's own transitions.
#[test]
fn a_learning_protocol_cell_evaluates_per_round_and_measures_what_r_hat_paid() {
    use pbrl_study::config::LearningTable;
    use pbrl_study::task::EnvStack;
    let (device, _) = pbrl_nn::select_device(None).unwrap();
    let mut task = TaskConfig::paper("Swimmer-v4").unwrap();
    LearningTable {
        pairs_per_round: 6,
        label_budget: 12,
        evals_per_round: 1,
        ..LearningTable::default()
    }
    .apply(&mut task)
    .unwrap();
    assert_eq!(
        (task.stack, task.outer_iterations, task.pairs),
        (EnvStack::Published, 2, 6)
    );
    // Shrunk to a test's size: 3 iterations of 4 × 32 steps a round, evaluated at the 2nd and
    // the 3rd (the round's last).
    task.ppo_iterations = 3;
    task.eval_every = 2;
    task.ppo.num_steps = 32;
    task.ppo.num_minibatches = 2;
    task.ppo.update_epochs = 1;
    task.eval_episodes = 2;
    task.reward_model.hidden = vec![16, 16];
    task.reward_train.epochs = 2;
    let mut spec = CellSpec::new(task, 3, 0.0, Protocol::Learning);
    spec.baseline = true;
    let r = run_cell(&spec, None, &device, &mut |_: &str| {}).unwrap();
    // Labels accumulate: 6 then 12 pairs trained on (80/20 split).
    let trained: Vec<usize> = r
        .outer
        .iter()
        .map(|o| o.report.train_pairs + o.report.val_pairs)
        .collect();
    assert_eq!(trained, vec![6, 12]);
    assert!(r.outer.iter().all(|o| o.reward_moments.is_some()));
    // Evaluations at iterations 2, 3, 5, 6 of each agent.
    for agent in ["pbrl", "baseline"] {
        let steps: Vec<usize> = r.evals_of(agent).map(|e| e.steps).collect();
        assert_eq!(steps, vec![256, 384, 640, 768], "{agent}");
    }
    let curves = String::from_utf8(r.learner.curves.csv.clone()).unwrap();
    assert_eq!(
        curves
            .lines()
            .filter(|l| l.contains(",NaN,NaN,NaN,NaN"))
            .count(),
        4
    );
    // reward.csv: the PbRL agent's two rounds, 384 steps each, r̂ standardised so its spread
    // is of order 1; the baseline trains on the task's reward and has no row.
    let reward = String::from_utf8(r.learner.reward.expect("reward.csv").csv).unwrap();
    let rows: Vec<Vec<&str>> = reward
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    assert_eq!(
        reward.lines().next().unwrap(),
        "agent,outer,steps,reward_mean,reward_std,share_positive,pearson_true,true_mean"
    );
    assert_eq!(rows.len(), 2);
    for (d, row) in rows.iter().enumerate() {
        assert_eq!(
            (row[0], row[1], row[2]),
            ("pbrl", d.to_string().as_str(), "384")
        );
        let sd: f64 = row[4].parse().unwrap();
        let share: f64 = row[5].parse().unwrap();
        let pearson: f64 = row[6].parse().unwrap();
        assert!(sd > 0.05 && sd < 20.0, "{reward}");
        assert!(
            (0.0..=1.0).contains(&share) && (-1.0..=1.0).contains(&pearson),
            "{reward}"
        );
    }
}

/// The published stack: with `normalize` (Swimmer, RL Zoo's `normalize: true`) the baseline's
/// training environment hands PPO a normalised reward while the PbRL agent's, the pairs' and
/// the evaluations' environments hand the true one; without it (LunarLander) both are the
/// environment's own reward.
#[test]
fn only_the_baselines_environment_normalises_the_published_reward() {
    use pbrl_envs::Action;
    use pbrl_study::config::LearningTable;
    for (id, normalised) in [("Swimmer-v4", true), ("LunarLanderContinuous-v3", false)] {
        let mut task = TaskConfig::paper(id).unwrap();
        LearningTable::default().apply(&mut task).unwrap();
        let (mut plain, mut base) = (task.make_env(None), task.make_baseline_env(None));
        plain.reset(Some(4));
        base.reset(Some(4));
        let dim = plain.action_space().flat_dim();
        let (mut same, mut steps) = (0, 0);
        for k in 0..50 {
            let a = Action::Continuous(vec![((k % 7) as f64 - 3.0) / 3.0; dim]);
            let (p, b) = (plain.step(&a), base.step(&a));
            assert_eq!(p.obs, b.obs, "{id}: the same observations");
            same += usize::from(p.reward == b.reward);
            steps += 1;
        }
        if normalised {
            assert!(same < steps, "{id}: the baseline's reward is normalised");
        } else {
            assert_eq!(same, steps, "{id}: no reward normalisation");
        }
    }
}
