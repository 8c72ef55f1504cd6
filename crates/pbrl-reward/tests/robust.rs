//! Ensembles, RIME and co-teaching in reward training, on pairs of a known linear reward whose
//! labels the teacher flips at a known rate.

use burn::tensor::Device;
use pbrl_envs::Action;
use pbrl_reward::model::ActionEncoding;
use pbrl_reward::train::TrainError;
use pbrl_reward::{
    LabelFilter, LabeledPair, Method, OutputScale, RewardModelConfig, RewardTrainer, RimeConfig,
    Segment, TeacherConfig, TrainConfig,
};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

fn device() -> Device {
    pbrl_nn::select_device(None).expect("a CPU backend").0
}

const LEN: usize = 10;

/// A segment of `LEN` steps of the reward 0.8·o₀ − 0.5·o₁ + 0.3·a.
fn segment(rng: &mut StdRng) -> Segment {
    let obs: Vec<Vec<f64>> = (0..LEN)
        .map(|_| (0..2).map(|_| rng.random_range(-1.0..1.0)).collect())
        .collect();
    let acts: Vec<f64> = (0..LEN).map(|_| rng.random_range(-1.0..1.0)).collect();
    let rewards = obs
        .iter()
        .zip(&acts)
        .map(|(o, a)| 0.8 * o[0] - 0.5 * o[1] + 0.3 * a)
        .collect();
    Segment {
        obs,
        actions: acts.iter().map(|&a| Action::Continuous(vec![a])).collect(),
        rewards,
        final_obs: vec![0.0, 0.0],
        ended: false,
        states: Vec::new(),
    }
}

/// `n` pairs labelled by the paper's teacher with flip probability `epsilon`.
fn pairs(n: usize, epsilon: f64, seed: u64) -> Vec<LabeledPair> {
    let mut rng = StdRng::seed_from_u64(seed);
    let teacher = TeacherConfig::paper(epsilon);
    (0..n)
        .map(|_| {
            let (a, b) = (segment(&mut rng), segment(&mut rng));
            teacher.label(a, b, &mut rng).unwrap()
        })
        .collect()
}

fn trainer(
    filter: LabelFilter,
    ensemble: usize,
    epochs: usize,
) -> Result<RewardTrainer, TrainError> {
    let cfg = RewardModelConfig {
        hidden: vec![32, 32],
        ..RewardModelConfig::paper(OutputScale::Raw)
    };
    let tc = TrainConfig {
        epochs,
        segment_len: LEN,
        ..TrainConfig::paper(1e-3)
    };
    // A filter that fixes its members (co-teaching: two) takes no ensemble size.
    let method = Method {
        filter,
        ensemble: (filter.members().is_none() && ensemble != 1).then_some(ensemble),
        ..Method::default()
    };
    RewardTrainer::new(
        &cfg,
        tc,
        &method,
        2,
        ActionEncoding::Values { dim: 1 },
        &device(),
        StdRng::seed_from_u64(5),
    )
}

#[test]
fn rime_flags_the_flipped_labels_better_than_chance() {
    let epsilon = 0.3;
    let data = pairs(500, epsilon, 1);
    let truly = data.iter().filter(|p| p.flipped).count() as f64 / data.len() as f64;
    assert!((truly - epsilon).abs() < 0.06, "flip rate {truly}");
    let mut tr = trainer(LabelFilter::Rime(RimeConfig::default()), 3, 20).unwrap();
    assert_eq!(tr.members(), 3);
    let report = tr.train(&data).unwrap();
    let (p, r) = (report.flag_precision.unwrap(), report.flag_recall.unwrap());
    // Flagging at random would give precision ε and recall (share flagged); RIME's must beat
    // the flip rate on both.
    assert!(
        p > epsilon && r > epsilon,
        "precision {p}, recall {r}, {} flagged of {} training pairs",
        report.flagged.unwrap(),
        report.train_pairs
    );
    // Against the true labels the filtered model is a good ranker.
    assert!(
        report.val_accuracy_true > 0.8,
        "{}",
        report.val_accuracy_true
    );
}

#[test]
fn coteaching_keeps_its_share_of_every_minibatch() {
    // forget_rate 0.4 reached after 2 epochs: the third epoch keeps 60 % of each batch of 32
    // (19 of them), so 13 of every full batch are left out by the first model.
    let filter = LabelFilter::CoTeaching {
        forget_rate: 0.4,
        warmup: 2,
    };
    let mut tr = trainer(filter, 1, 3).unwrap();
    assert_eq!(tr.members(), 2, "co-teaching trains two models");
    let data = pairs(200, 0.2, 2);
    let report = tr.train(&data).unwrap();
    // 160 training pairs: 5 batches of 32.
    assert_eq!(report.train_pairs, 160);
    assert_eq!(report.flagged, Some(5 * (32 - 19)));
    assert!(report.flag_precision.unwrap() >= 0.0 && report.flag_recall.unwrap() >= 0.0);
}

#[test]
fn an_ensemble_scores_with_its_members_mean_and_its_members_differ() {
    let mut tr = trainer(LabelFilter::None, 3, 3).unwrap();
    let data = pairs(120, 0.0, 3);
    tr.train(&data).unwrap();
    let cands: Vec<(Segment, Segment)> = data[..5]
        .iter()
        .map(|p| (p.a.clone(), p.b.clone()))
        .collect();
    let probs = tr.preferences(&cands).unwrap();
    assert_eq!((probs.len(), probs[0].len()), (3, 5));
    assert!(probs[0] != probs[1] && probs[1] != probs[2], "{probs:?}");
    // r̂ of the ensemble is the members' mean: its segment sums give the mean of the members'
    // sums, so P(A) from r̂ lies between the members' extremes.
    for (j, (a, b)) in cands.iter().enumerate() {
        let obs = |s: &Segment| -> Vec<f32> { s.obs.iter().flatten().map(|&x| x as f32).collect() };
        let ra: f32 = tr.reward(&obs(a), &a.actions).iter().sum();
        let rb: f32 = tr.reward(&obs(b), &b.actions).iter().sum();
        let p = 1.0 / (1.0 + f64::from(rb - ra).exp());
        let (lo, hi) = probs
            .iter()
            .fold((1.0f64, 0.0f64), |(lo, hi), m| (lo.min(m[j]), hi.max(m[j])));
        // Sums without the padding row here (the segments are full), so within rounding.
        assert!(p >= lo - 1e-4 && p <= hi + 1e-4, "{p} outside [{lo}, {hi}]");
    }
}

#[test]
fn bad_ensemble_and_filter_parameters_are_errors_naming_the_key() {
    let e = trainer(LabelFilter::None, 0, 1).unwrap_err();
    assert!(e.to_string().contains("ensemble"), "{e}");
    let e = trainer(
        LabelFilter::CoTeaching {
            forget_rate: 1.5,
            warmup: 1,
        },
        1,
        1,
    )
    .unwrap_err();
    assert!(e.to_string().contains("forget_rate"), "{e}");
}

#[test]
fn a_filter_reports_its_columns_on_a_round_it_did_not_train() {
    // A round whose pairs are all ties (dropped by the clean tie rule) trains nothing; under a
    // filter it still says what it flagged (nothing), so every row of a filtered cell's
    // outer.csv has the same columns.
    let rime = trainer(LabelFilter::Rime(RimeConfig::default()), 3, 1).unwrap();
    let r = rime.untrained_report();
    assert_eq!(r.flagged, Some(0));
    assert!(r.flag_precision.unwrap().is_nan() && r.flag_recall.unwrap().is_nan());
    assert!(r.best_val_accuracy.is_nan() && r.epochs.is_empty());
    let plain = trainer(LabelFilter::None, 1, 1).unwrap();
    let r = plain.untrained_report();
    assert_eq!(
        (r.flagged, r.flag_precision, r.flag_recall),
        (None, None, None)
    );
}
