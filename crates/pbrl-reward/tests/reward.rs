//! Teachers, corruption, the Bradley–Terry loss and the reward model's training.

use burn::module::Param;
use burn::tensor::{Device, Tensor, TensorData};
use pbrl_envs::{Action, make};
use pbrl_reward::model::ActionEncoding;
use pbrl_reward::teacher::effective_flip_rate;
use pbrl_reward::train::TrainError;
use pbrl_reward::{
    LabeledPair, OutputScale, RewardModelConfig, RewardTrainer, Segment, TeacherConfig, TieRule,
    TrainConfig, collect_pair,
};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

fn device() -> Device {
    pbrl_nn::select_device(None).unwrap().0
}

/// A segment with the given per-step rewards (observations and actions are placeholders).
fn seg(rewards: &[f64]) -> Segment {
    Segment {
        obs: rewards.iter().map(|_| vec![0.0; 2]).collect(),
        actions: rewards
            .iter()
            .map(|_| Action::Continuous(vec![0.0]))
            .collect(),
        rewards: rewards.to_vec(),
        final_obs: vec![0.0; 2],
        ended: false,
        states: Vec::new(),
    }
}

#[test]
fn paper_teacher_compares_returns_and_ties_are_immune_to_corruption() {
    let mut rng = StdRng::seed_from_u64(0);
    let t = TeacherConfig::paper(0.0);
    assert_eq!(
        t.label(seg(&[1.0, 2.0]), seg(&[1.0]), &mut rng)
            .unwrap()
            .label,
        1.0
    );
    assert_eq!(
        t.label(seg(&[1.0]), seg(&[1.0, 2.0]), &mut rng)
            .unwrap()
            .label,
        0.0
    );
    let tie = t.label(seg(&[1.0, 1.0]), seg(&[2.0]), &mut rng).unwrap();
    assert!(tie.tie && tie.label == 1.0);
    // ε = 1 swaps every informative label, and no tie.
    let always = TeacherConfig::paper(1.0);
    let p = always.label(seg(&[3.0]), seg(&[1.0]), &mut rng).unwrap();
    assert!(p.flipped && p.true_label == 1.0 && p.label == 0.0);
    let tie = always.label(seg(&[1.0]), seg(&[1.0]), &mut rng).unwrap();
    assert!(!tie.flipped && tie.label == 1.0);
    // The other tie rules.
    let drop = TeacherConfig {
        ties: TieRule::Drop,
        ..TeacherConfig::paper(0.0)
    };
    assert!(drop.label(seg(&[1.0]), seg(&[1.0]), &mut rng).is_none());
    let half = TeacherConfig {
        ties: TieRule::Half,
        ..TeacherConfig::paper(1.0)
    };
    assert_eq!(
        half.label(seg(&[1.0]), seg(&[1.0]), &mut rng)
            .unwrap()
            .label,
        0.5
    );
}

#[test]
fn b_pref_teachers_match_their_definitions() {
    let mut rng = StdRng::seed_from_u64(1);
    // Myopic γ = 0.5: A = [4, 0, 0] weighs 4·0.25 = 1 < B = [0, 0, 2] weighs 2.
    let myopic = TeacherConfig {
        gamma: 0.5,
        ..TeacherConfig::paper(0.0)
    };
    assert_eq!(myopic.teacher_return(&seg(&[4.0, 0.0, 0.0])), 1.0);
    assert_eq!(
        myopic
            .label(seg(&[4.0, 0.0, 0.0]), seg(&[0.0, 0.0, 2.0]), &mut rng)
            .unwrap()
            .label,
        0.0
    );
    // Skip: both returns below the threshold → no query.
    let skip = TeacherConfig {
        skip_threshold: Some(5.0),
        ..TeacherConfig::paper(0.0)
    };
    assert!(skip.label(seg(&[4.0]), seg(&[3.0]), &mut rng).is_none());
    assert!(skip.label(seg(&[6.0]), seg(&[3.0]), &mut rng).is_some());
    // Equal: returns within the threshold → 0.5, and a swap leaves it so.
    let equal = TeacherConfig {
        equal_threshold: Some(0.5),
        ..TeacherConfig::paper(1.0)
    };
    assert_eq!(
        equal
            .label(seg(&[3.0]), seg(&[2.8]), &mut rng)
            .unwrap()
            .label,
        0.5
    );
    assert_eq!(
        equal
            .label(seg(&[3.0]), seg(&[2.0]), &mut rng)
            .unwrap()
            .label,
        0.0
    );
    // Stochastic β: P(A) = σ(β (R_A − R_B)); empirical frequency within 4 standard deviations.
    let beta = 0.7;
    let st = TeacherConfig {
        beta: Some(beta),
        ..TeacherConfig::paper(0.0)
    };
    let n = 20_000;
    let a_wins = (0..n)
        .filter(|_| st.label(seg(&[2.0]), seg(&[1.0]), &mut rng).unwrap().label == 1.0)
        .count();
    let p = 1.0 / (1.0 + (-beta * 1.0f64).exp());
    let sd = (p * (1.0 - p) / n as f64).sqrt();
    assert!(
        (a_wins as f64 / n as f64 - p).abs() < 4.0 * sd,
        "{a_wins} of {n}, p = {p}"
    );
}

#[test]
fn label_error_is_the_distance_from_a_perfect_teacher() {
    use pbrl_reward::label_error;
    let mut rng = StdRng::seed_from_u64(3);
    // Myopic γ = 0.5 reverses A = [4, 0, 0] against B = [0, 0, 2] (1 < 2), not [8, 0, 0] against
    // [0, 0, 1] (2 > 1): one wrong label of the two
    // untied pairs (the tie [1] against [1] is left out).
    let myopic = TeacherConfig {
        gamma: 0.5,
        ..TeacherConfig::paper(0.0)
    };
    assert!(myopic.is_bpref() && !TeacherConfig::paper(0.2).is_bpref());
    let pairs: Vec<LabeledPair> = [
        (seg(&[4.0, 0.0, 0.0]), seg(&[0.0, 0.0, 2.0])),
        (seg(&[8.0, 0.0, 0.0]), seg(&[0.0, 0.0, 1.0])),
        (seg(&[1.0]), seg(&[1.0])),
    ]
    .into_iter()
    .map(|(a, b)| myopic.label(a, b, &mut rng).unwrap())
    .collect();
    assert_eq!(label_error(&pairs), 0.5);
    // An "equal" label counts one half; a tie alone has no error to measure.
    let equal = TeacherConfig {
        equal_threshold: Some(0.5),
        ..TeacherConfig::paper(0.0)
    };
    let eq = [equal.label(seg(&[3.0]), seg(&[2.8]), &mut rng).unwrap()];
    assert_eq!(label_error(&eq), 0.5);
    assert!(label_error(&pairs[2..]).is_nan());
    // Under flips alone it is the flip rate.
    let flips = TeacherConfig::paper(0.3);
    let pairs: Vec<LabeledPair> = (0..2000)
        .map(|i| {
            flips
                .label(seg(&[f64::from(i % 5)]), seg(&[2.5]), &mut rng)
                .unwrap()
        })
        .collect();
    assert_eq!(label_error(&pairs), effective_flip_rate(&pairs));
}

#[test]
fn flip_rate_matches_epsilon_within_the_binomial_bound() {
    let n = 20_000;
    for eps in [0.05, 0.2, 0.5] {
        let t = TeacherConfig::paper(eps);
        let mut rng = StdRng::seed_from_u64(7);
        let pairs: Vec<LabeledPair> = (0..n)
            .map(|i| {
                t.label(seg(&[f64::from(i % 7)]), seg(&[3.5]), &mut rng)
                    .unwrap()
            })
            .collect();
        let rate = effective_flip_rate(&pairs);
        let sd = (eps * (1.0 - eps) / n as f64).sqrt();
        assert!(
            (rate - eps).abs() < 4.0 * sd,
            "ε = {eps}: flip rate {rate}, 4σ = {}",
            4.0 * sd
        );
        assert!(pairs.iter().all(|p| p.flipped == (p.label != p.true_label)));
    }
}

#[test]
fn bad_configuration_names_the_field() {
    let e = TeacherConfig::paper(1.5)
        .validate()
        .unwrap_err()
        .to_string();
    assert!(e.contains("teacher.flip_prob") && e.contains("1.5"), "{e}");
    let e = TeacherConfig {
        skip_threshold: Some(-1.0),
        ..TeacherConfig::paper(0.1)
    }
    .validate()
    .unwrap_err()
    .to_string();
    assert!(e.contains("teacher.skip_threshold"), "{e}");
    let e = TeacherConfig {
        equal_threshold: Some(-0.1),
        ..TeacherConfig::paper(0.1)
    }
    .validate()
    .unwrap_err()
    .to_string();
    assert!(e.contains("teacher.equal_threshold"), "{e}");
    let bad = TrainConfig {
        val_fraction: 1.0,
        ..TrainConfig::paper(1e-4)
    };
    assert!(
        bad.validate()
            .unwrap_err()
            .to_string()
            .contains("reward.val_fraction")
    );
    let d = device();
    let cfg = RewardModelConfig {
        hidden: vec![8],
        ..RewardModelConfig::paper(OutputScale::Raw)
    };
    let mut tr = RewardTrainer::new(
        &cfg,
        TrainConfig {
            segment_len: 2,
            ..TrainConfig::paper(1e-3)
        },
        &pbrl_reward::Method::default(),
        2,
        ActionEncoding::Values { dim: 1 },
        &d,
        StdRng::seed_from_u64(0),
    )
    .unwrap();
    assert_eq!(tr.train(&[]).unwrap_err(), TrainError::EmptyDataset);
    let long = TeacherConfig::paper(0.0)
        .label(
            seg(&[1.0, 2.0, 3.0]),
            seg(&[1.0]),
            &mut StdRng::seed_from_u64(0),
        )
        .unwrap();
    let e = tr.train(&[long]).unwrap_err();
    assert_eq!(e, TrainError::SegmentTooLong { len: 3, max: 2 });
    assert!(e.to_string().contains("segment_len = 2"));
}

fn tiny_trainer(mask: bool, seed: u64) -> RewardTrainer {
    let cfg = RewardModelConfig {
        hidden: vec![8, 8],
        ..RewardModelConfig::paper(OutputScale::Sigmoid {
            min: -1.0,
            max: 2.0,
        })
    };
    let tc = TrainConfig {
        segment_len: 4,
        mask_padding: mask,
        ..TrainConfig::paper(1e-3)
    };
    RewardTrainer::new(
        &cfg,
        tc,
        &pbrl_reward::Method::default(),
        2,
        ActionEncoding::OneHot { n: 3 },
        &device(),
        StdRng::seed_from_u64(seed),
    )
    .unwrap()
}

fn discrete_seg(rng: &mut StdRng, len: usize) -> Segment {
    Segment {
        obs: (0..len)
            .map(|_| vec![rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)])
            .collect(),
        actions: (0..len)
            .map(|_| Action::Discrete(rng.random_range(0..3)))
            .collect(),
        rewards: (0..len).map(|_| rng.random_range(0.0..1.0)).collect(),
        final_obs: vec![rng.random_range(-1.0..1.0), 0.5],
        ended: len < 4,
        states: Vec::new(),
    }
}

/// The loss by hand: r̂ of every row (real, the padding row with the terminal observation and
/// action 0, then zero rows), summed per segment, softmax cross-entropy against the labels.
fn hand_loss(tr: &RewardTrainer, pairs: &[LabeledPair], mask: bool) -> f64 {
    let mut total = 0.0;
    for p in pairs {
        let mut sums = [0.0f64; 2];
        for (k, s) in [&p.a, &p.b].into_iter().enumerate() {
            let mut rows = Vec::new();
            for t in 0..4 {
                if t < s.len() {
                    tr.encode_row(&s.obs[t], Some(&s.actions[t]), &mut rows);
                } else if t == s.len() {
                    tr.encode_row(&s.final_obs, Some(&Action::Discrete(0)), &mut rows);
                } else {
                    tr.encode_row(&[0.0, 0.0], Some(&Action::Discrete(0)), &mut rows);
                }
            }
            let r = tr.model().clone().predict(rows, tr.input_dim(), &device());
            let used = if mask { s.len() } else { 4 };
            sums[k] = r[..used].iter().map(|&x| f64::from(x)).sum();
        }
        let m = sums[0].max(sums[1]);
        let lse = m + ((sums[0] - m).exp() + (sums[1] - m).exp()).ln();
        total += -(p.label * (sums[0] - lse) + (1.0 - p.label) * (sums[1] - lse));
    }
    total / pairs.len() as f64
}

fn pairs_of(rng: &mut StdRng, n: usize) -> Vec<LabeledPair> {
    let t = TeacherConfig::paper(0.3);
    (0..n)
        .filter_map(|i| {
            let (a, b) = (
                discrete_seg(rng, 1 + i % 4),
                discrete_seg(rng, 1 + (i + 2) % 4),
            );
            t.label(a, b, rng)
        })
        .collect()
}

#[test]
fn bradley_terry_loss_and_padding_match_a_hand_computation() {
    let mut rng = StdRng::seed_from_u64(3);
    let pairs = pairs_of(&mut rng, 12);
    assert!(
        pairs.iter().any(|p| p.a.len() < 4 || p.b.len() < 4),
        "needs padded segments"
    );
    let (unmasked, masked) = (tiny_trainer(false, 5), tiny_trainer(true, 5));
    let lu = unmasked.loss_of(&unmasked.model(), &pairs).unwrap();
    let lm = masked.loss_of(&masked.model(), &pairs).unwrap();
    assert!(
        (lu - hand_loss(&unmasked, &pairs, false)).abs() < 1e-5,
        "unmasked {lu}"
    );
    assert!(
        (lm - hand_loss(&masked, &pairs, true)).abs() < 1e-5,
        "masked {lm}"
    );
    // Same weights, different treatment of the padded rows: the losses differ.
    assert!((lu - lm).abs() > 1e-4);
}

#[test]
fn reward_model_gradients_match_finite_differences() {
    let mut rng = StdRng::seed_from_u64(4);
    let pairs = pairs_of(&mut rng, 10);
    let tr = tiny_trainer(false, 6);
    let ad = device().autodiff();
    // The autodiff gradient of the loss w.r.t. the first layer's weight.
    let w = tr.model().net.layers[0].weight.val();
    let shape = w.dims();
    let base: Vec<f32> = w
        .clone()
        .into_data()
        .convert::<f32>()
        .try_into_vec::<f32>()
        .unwrap();
    let with_w = |v: Vec<f32>| {
        let mut m = tr.model().clone();
        m.net.layers[0].weight = Param::from_tensor(
            Tensor::<2>::from_data(TensorData::new(v, shape), &ad).require_grad(),
        );
        m
    };
    let model = with_w(base.clone());
    let wt = model.net.layers[0].weight.val();
    // Recompute the loss as a tensor through the public pieces: train one batch's loss value
    // via loss_of on the host side, and the gradient through a Burn backward of the same loss.
    let loss_t = {
        let refs = &pairs;
        // loss_of returns a float; for the gradient use the model's forward on the encoded rows.
        let mut rows = Vec::new();
        let mut coef = Vec::new();
        for p in refs {
            for (k, s) in [&p.a, &p.b].into_iter().enumerate() {
                for t in 0..4 {
                    if t < s.len() {
                        tr.encode_row(&s.obs[t], Some(&s.actions[t]), &mut rows);
                    } else if t == s.len() {
                        tr.encode_row(&s.final_obs, None, &mut rows);
                    } else {
                        tr.encode_row(&[0.0, 0.0], None, &mut rows);
                    }
                    coef.push(k);
                }
            }
        }
        let n = pairs.len();
        let x = Tensor::<2>::from_data(TensorData::new(rows, [n * 8, tr.input_dim()]), &ad);
        let sums = model
            .forward(x)
            .reshape([n, 2, 4])
            .sum_dim(2)
            .reshape([n, 2]);
        let logp = burn::tensor::activation::log_softmax(sums, 1);
        let y: Vec<f32> = pairs
            .iter()
            .flat_map(|p| [p.label as f32, 1.0 - p.label as f32])
            .collect();
        (logp * Tensor::<2>::from_data(TensorData::new(y, [n, 2]), &ad))
            .sum_dim(1)
            .mean()
            .neg()
    };
    let loss_here: f64 = loss_t
        .clone()
        .into_data()
        .convert::<f32>()
        .try_into_vec::<f32>()
        .unwrap()[0] as f64;
    assert!(
        (loss_here - tr.loss_of(&model, &pairs).unwrap()).abs() < 1e-5,
        "the test's loss is the trainer's"
    );
    let g: Vec<f32> = wt
        .grad(&loss_t.backward())
        .unwrap()
        .into_data()
        .convert::<f32>()
        .try_into_vec::<f32>()
        .unwrap();
    let mut nonzero = 0;
    for idx in [0usize, 3, 9, 17, 30] {
        let h = 1e-2f32;
        let at = |d: f32| {
            let mut v = base.clone();
            v[idx] += d;
            tr.loss_of(&with_w(v), &pairs).unwrap()
        };
        let fd = (at(h) - at(-h)) / (2.0 * h as f64);
        assert!(
            (g[idx] as f64 - fd).abs() < 1e-3 + 2e-2 * fd.abs(),
            "w[{idx}]: autodiff {} vs fd {fd}",
            g[idx]
        );
        nonzero += usize::from(fd.abs() > 1e-4);
    }
    assert!(nonzero >= 3);
}

/// Clean labels from a known linear reward: the model must rank segments almost perfectly
/// and correlate with the true reward.
#[test]
fn learns_a_linear_reward_from_clean_labels() {
    let w = [0.8, -0.5, 0.3];
    let mut rng = StdRng::seed_from_u64(11);
    let make_seg = |rng: &mut StdRng| {
        let len = 20;
        let obs: Vec<Vec<f64>> = (0..len)
            .map(|_| (0..2).map(|_| rng.random_range(-1.0..1.0)).collect())
            .collect();
        let acts: Vec<f64> = (0..len).map(|_| rng.random_range(-1.0..1.0)).collect();
        let rewards = obs
            .iter()
            .zip(&acts)
            .map(|(o, a)| w[0] * o[0] + w[1] * o[1] + w[2] * a)
            .collect();
        Segment {
            obs,
            actions: acts.iter().map(|&a| Action::Continuous(vec![a])).collect(),
            rewards,
            final_obs: vec![0.0, 0.0],
            ended: false,
            states: Vec::new(),
        }
    };
    let teacher = TeacherConfig::paper(0.0);
    let pairs: Vec<LabeledPair> = (0..600)
        .map(|_| {
            teacher
                .label(make_seg(&mut rng), make_seg(&mut rng), &mut rng)
                .unwrap()
        })
        .collect();
    let cfg = RewardModelConfig {
        hidden: vec![64, 64],
        ..RewardModelConfig::paper(OutputScale::Raw)
    };
    let tc = TrainConfig {
        epochs: 30,
        segment_len: 20,
        learning_rate: 1e-3,
        ..TrainConfig::paper(1e-3)
    };
    let mut tr = RewardTrainer::new(
        &cfg,
        tc,
        &pbrl_reward::Method::default(),
        2,
        ActionEncoding::Values { dim: 1 },
        &device(),
        StdRng::seed_from_u64(0),
    )
    .unwrap();
    let report = tr.train(&pairs).unwrap();
    assert_eq!((report.train_pairs, report.val_pairs), (480, 120));
    assert!(
        report.best_val_accuracy >= 0.95,
        "val accuracy {}",
        report.best_val_accuracy
    );
    assert!(
        report.pearson >= 0.9 && report.spearman >= 0.9,
        "pearson {} spearman {}",
        report.pearson,
        report.spearman
    );
    assert_eq!(report.effective_flip_rate, 0.0);
}

#[test]
fn same_seed_gives_identical_labels_splits_and_weights() {
    let run = |seed| {
        let mut rng = StdRng::seed_from_u64(seed);
        let pairs = pairs_of(&mut rng, 40);
        let labels: Vec<f64> = pairs.iter().map(|p| p.label).collect();
        let mut tr = tiny_trainer(false, seed);
        let report = tr.train(&pairs).unwrap();
        let probe = tr.reward(&[0.1, 0.2], &[Action::Discrete(1)]);
        (labels, format!("{:?}", report.epochs), probe)
    };
    assert_eq!(run(1), run(1));
    assert_ne!(run(1).2, run(2).2);
}

#[test]
fn pairs_start_from_the_same_state_and_stop_at_the_end() {
    let mut env = make("CartPole-v1").unwrap();
    let mut rng = StdRng::seed_from_u64(0);
    let mut policy = |_: &[f64]| Action::Discrete(rng.random_range(0..2));
    let (a, b) = collect_pair(&mut *env, 123, 50, &mut policy);
    assert_eq!(a.obs[0], b.obs[0]);
    assert!(a.len() <= 50 && b.len() <= 50);
    for s in [&a, &b] {
        if s.len() < 50 {
            assert!(s.ended, "a short segment ended its episode");
        }
        assert_eq!(s.ret(), s.len() as f64);
    }
}

/// A window is `max_len` consecutive steps of one whole episode, starting where `start` says:
/// replaying the episode's actions from the same reset reproduces it step for step, and the
/// last window holds the episode's end.
#[test]
fn an_episode_window_is_a_stretch_of_the_whole_episode() {
    use pbrl_reward::episode_window;
    let mut env = make("Pendulum-v1").unwrap();
    let torque = |k: usize| Action::Continuous(vec![((k % 5) as f64 - 2.0) / 2.0]);
    let (mut k, mut n_seen) = (0, 0);
    let mut policy = |_: &[f64]| {
        k += 1;
        torque(k - 1)
    };
    let mut start = |n: usize| {
        n_seen = n;
        17
    };
    let w = episode_window(&mut *env, 9, 50, &mut policy, &mut start);
    // Pendulum's 200-step episodes have 151 windows of 50.
    assert_eq!((n_seen, w.len(), w.ended), (151, 50, false));
    let (mut obs, _) = env.reset(Some(9));
    for t in 0..67 {
        let s = env.step(&torque(t));
        if t >= 17 {
            assert_eq!(w.obs[t - 17], obs, "step {t}");
            assert_eq!(w.rewards[t - 17], s.reward, "step {t}");
        }
        obs = s.obs;
    }
    assert_eq!(w.final_obs, obs);
    // The last window ends with the episode; a window longer than the episode is all of it.
    let mut j = 0;
    let mut policy = |_: &[f64]| {
        j += 1;
        torque(j - 1)
    };
    let last = episode_window(&mut *env, 9, 50, &mut policy, &mut |n| n - 1);
    assert!(last.ended && last.len() == 50);
    let mut cart = make("CartPole-v1").unwrap();
    let mut right = |_: &[f64]| Action::Discrete(1);
    let whole = episode_window(&mut *cart, 3, 500, &mut right, &mut |_| unreachable!());
    assert!(whole.ended && whole.len() < 500, "{}", whole.len());
}
