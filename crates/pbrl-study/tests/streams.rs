//! Every random generator of the paper's grids is distinct from every other, by its first
//! outputs; common random numbers share exactly the ε dimension.

use pbrl_study::config::load_study;
use pbrl_study::streams::{Agent, Draws, Purpose};
use rand::Rng;
use std::collections::HashMap;
use std::path::Path;

fn study(name: &str) -> pbrl_study::config::Study {
    load_study(
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../configs/studies")
            .join(name),
    )
    .unwrap()
}

fn first4(mut rng: impl Rng) -> [u64; 4] {
    [
        rng.next_u64(),
        rng.next_u64(),
        rng.next_u64(),
        rng.next_u64(),
    ]
}

#[test]
fn no_two_generators_of_the_paper_and_appendix_e_grids_share_their_first_outputs() {
    let mut seen: HashMap<[u64; 4], String> = HashMap::new();
    let mut n = 0;
    for name in ["paper.toml", "appendix-e.toml"] {
        // The controls draw the ε = 0 cell's streams on purpose (the untrained control starts
        // from its initial model and policy): they are checked in tests/controls.rs.
        for cell in study(name).cells.iter().filter(|c| c.reward.is_learned()) {
            let streams = cell.streams();
            assert_eq!(streams.draws, Draws::Independent);
            for agent in Agent::ALL {
                for purpose in Purpose::ALL {
                    let what = format!("{name} {} {agent:?} {purpose:?}", cell.rel_dir().display());
                    if let Some(before) =
                        seen.insert(first4(streams.rng(agent, purpose)), what.clone())
                    {
                        panic!("{what} draws what {before} draws");
                    }
                    n += 1;
                }
            }
        }
    }
    // 160 PPO cells and 24 SAC cells, 2 agents × 7 purposes each.
    assert_eq!(n, (160 + 24) * 14);
}

#[test]
fn common_random_numbers_share_the_eps_cells_of_a_seed_and_nothing_else() {
    let s = study("paper.toml");
    let mut by_task_seed: HashMap<(String, u64), Vec<[u64; 4]>> = HashMap::new();
    for cell in s.cells.iter().filter(|c| c.reward.is_learned()) {
        let mut streams = cell.streams();
        streams.draws = Draws::Common;
        by_task_seed
            .entry((cell.task.env_id.clone(), cell.seed))
            .or_default()
            .push(first4(streams.rng(Agent::Pbrl, Purpose::Learner)));
    }
    assert_eq!(by_task_seed.len(), 40);
    let mut firsts = Vec::new();
    for (k, v) in &by_task_seed {
        assert_eq!(v.len(), 4);
        assert!(
            v.iter().all(|x| x == &v[0]),
            "{k:?}: ε cells differ under common draws"
        );
        firsts.push(v[0]);
    }
    firsts.sort();
    firsts.dedup();
    assert_eq!(
        firsts.len(),
        40,
        "distinct (task, seed) pairs must not share"
    );
    // Independent draws: the ε cells of a seed differ.
    let c = &s.cells[0];
    let other = s
        .cells
        .iter()
        .find(|x| x.task.env_id == c.task.env_id && x.seed == c.seed && x.epsilon != c.epsilon)
        .unwrap();
    assert_ne!(
        first4(c.streams().rng(Agent::Pbrl, Purpose::Learner)),
        first4(other.streams().rng(Agent::Pbrl, Purpose::Learner))
    );
}

#[test]
fn a_stream_key_encodes_every_field() {
    let s = study("paper.toml");
    let c = s.cells[0].streams();
    let key = |c: &pbrl_study::streams::CellStreams, a, p| {
        pbrl_study::streams::StreamKey {
            cell: c,
            agent: a,
            purpose: p,
        }
        .encode()
    };
    let base = key(&c, Agent::Pbrl, Purpose::Teacher);
    let mut changed = Vec::new();
    let mut x = c.clone();
    x.seed += 1;
    changed.push(key(&x, Agent::Pbrl, Purpose::Teacher));
    let mut x = c.clone();
    x.epsilon = 0.05;
    changed.push(key(&x, Agent::Pbrl, Purpose::Teacher));
    let mut x = c.clone();
    x.env_id = "Acrobot-v1".into();
    changed.push(key(&x, Agent::Pbrl, Purpose::Teacher));
    let mut x = c.clone();
    x.learner = "sac";
    changed.push(key(&x, Agent::Pbrl, Purpose::Teacher));
    changed.push(key(&c, Agent::Baseline, Purpose::Teacher));
    changed.push(key(&c, Agent::Pbrl, Purpose::Evaluation));
    for k in &changed {
        assert_ne!(k, &base);
    }
    // −0 and 0 are one ε.
    let mut x = c.clone();
    x.epsilon = -0.0;
    assert_eq!(key(&x, Agent::Pbrl, Purpose::Teacher), base);
}
