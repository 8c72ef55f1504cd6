//! SAC's pieces against independent computations: the squashed-Gaussian density against a
//! numerically differentiated CDF, the soft Bellman target by hand, Polyak averaging,
//! the direction of entropy tuning, and same seed ⇒ same metrics.

use burn::module::Module;
use burn::tensor::{Device, Tensor, TensorData};
use pbrl_envs::make;
use pbrl_learner::RewardSource;
use pbrl_nn::floats;
use pbrl_sac::nets::{Actor, SoftQ};
use pbrl_sac::polyak::polyak;
use pbrl_sac::{Sac, SacConfig, ScalarAdam, alpha_loss, soft_bellman_target};
use rand::SeedableRng;
use rand::rngs::StdRng;

fn device() -> Device {
    pbrl_nn::select_device(None).unwrap().0
}

fn mat(v: Vec<f32>, rows: usize, cols: usize, d: &Device) -> Tensor<2> {
    Tensor::<2>::from_data(TensorData::new(v, [rows, cols]), d)
}

/// Φ(z) by Simpson's rule on the standard normal density from −12 (independent of any tanh
/// or log-density formula).
fn normal_cdf(z: f64) -> f64 {
    let a = -12.0;
    let n = 20_000;
    let h = (z - a) / n as f64;
    let pdf = |x: f64| (-0.5 * x * x).exp() / (2.0 * std::f64::consts::PI).sqrt();
    let mut s = pdf(a) + pdf(z);
    for i in 1..n {
        s += pdf(a + i as f64 * h) * if i % 2 == 1 { 4.0 } else { 2.0 };
    }
    s * h / 3.0
}

#[test]
fn squashed_gaussian_log_prob_matches_a_numerical_density() {
    let d = device();
    let mut rng = StdRng::seed_from_u64(0);
    let (low, high) = (vec![-3.0, 0.0], vec![3.0, 1.0]);
    let actor = Actor::new(3, 2, &[8, 8], (-5.0, 2.0), (&low, &high), &d, &mut rng);
    let obs = mat(vec![0.3, -0.7, 1.1], 1, 3, &d);
    let at = |z: [f32; 2]| {
        let s = actor.sample(obs.clone(), mat(z.to_vec(), 1, 2, &d));
        (floats(s.action), floats(s.log_prob)[0] as f64)
    };
    // Recover mean and std of the pre-squash Gaussian from draws at noise 0 and 1.
    let scale = [3.0, 0.5];
    let bias = [0.0, 0.5];
    let pre = |a: &[f32], i: usize| ((a[i] as f64 - bias[i]) / scale[i]).atanh();
    let (a0, _) = at([0.0, 0.0]);
    let (a1, _) = at([1.0, 1.0]);
    let mean: Vec<f64> = (0..2).map(|i| pre(&a0, i)).collect();
    let std: Vec<f64> = (0..2).map(|i| pre(&a1, i) - mean[i]).collect();
    assert!(std.iter().all(|&s| s > 0.0));
    for z in [[0.0, 0.0], [0.5, -1.0], [-1.3, 0.8], [1.7, 0.2]] {
        let (a, log_prob) = at(z);
        // P(A_i ≤ a) = Φ((atanh((a − b)/s) − μ)/σ), differentiated numerically in a.
        let mut density = 1.0;
        for i in 0..2 {
            let cdf = |x: f64| normal_cdf((((x - bias[i]) / scale[i]).atanh() - mean[i]) / std[i]);
            let h = 1e-4 * scale[i];
            let ai = a[i] as f64;
            density *= (cdf(ai + h) - cdf(ai - h)) / (2.0 * h);
        }
        let rel = (log_prob.exp() - density).abs() / density;
        assert!(
            rel < 2e-3,
            "noise {z:?}: exp(log π) = {} but the numerical density is {density}",
            log_prob.exp()
        );
    }
}

#[test]
fn the_soft_bellman_target_is_computed_as_by_hand() {
    let d = device();
    let col = |v: Vec<f32>| mat(v, 3, 1, &d);
    let t = soft_bellman_target(
        col(vec![1.0, 2.0, -0.5]),
        col(vec![1.0, 0.0, 1.0]), // 1 − done
        col(vec![10.0, 5.0, -2.0]),
        col(vec![-1.0, 0.5, 3.0]),
        0.2,
        0.99,
    );
    let want = [
        1.0 + 0.99 * (10.0 + 0.2),
        2.0,
        -0.5 + 0.99 * (-2.0 - 0.2 * 3.0),
    ];
    for (g, w) in floats(t).iter().zip(want) {
        assert!((f64::from(*g) - w).abs() < 1e-5, "{g} vs {w}");
    }
}

#[test]
fn polyak_averaging_blends_every_parameter() {
    let d = device();
    let mut rng = StdRng::seed_from_u64(1);
    let online = SoftQ::new(3, 2, &[4], &d, &mut rng);
    let target = SoftQ::new(3, 2, &[4], &d, &mut rng);
    let params = |m: &SoftQ| -> Vec<f32> {
        m.net
            .layers
            .iter()
            .flat_map(|l| {
                let mut v = floats(l.weight.val());
                v.extend(floats(l.bias.as_ref().unwrap().val()));
                v
            })
            .collect()
    };
    let (o, t) = (params(&online), params(&target));
    let blended = params(&polyak(&online, target.clone(), 0.25));
    assert_eq!(blended.len(), o.len());
    for ((b, o), t) in blended.iter().zip(&o).zip(&t) {
        assert!((b - (0.25 * o + 0.75 * t)).abs() < 1e-6);
    }
    assert_eq!(params(&polyak(&online, target, 1.0)), o, "τ = 1 copies");
    assert_ne!(o, t);
}

#[test]
fn entropy_tuning_moves_alpha_towards_the_target_entropy() {
    let target_entropy = -2.0;
    // Policy entropy below the target (log π high): α must grow, and shrink in the opposite case.
    for (log_pi, grows) in [(5.0f32, true), (-6.0f32, false)] {
        let mut log_alpha = 0.0;
        let mut adam = ScalarAdam::default();
        for _ in 0..10 {
            let (_, g) = alpha_loss(log_alpha, &[log_pi, log_pi + 0.5], target_entropy);
            log_alpha = adam.step(log_alpha, g, 1e-3, 1e-8);
        }
        assert_eq!(
            log_alpha > 0.0,
            grows,
            "log π = {log_pi}: log α = {log_alpha}"
        );
        // Adam's first steps have size lr whatever the gradient's scale.
        assert!((log_alpha.abs() - 1e-2).abs() < 1e-4, "{log_alpha}");
    }
    // The loss's derivative in log α, by central differences.
    let lp = [0.3f32, -1.2, 2.0];
    let (l, g) = alpha_loss(0.4, &lp, -1.0);
    let h = 1e-6;
    let num = (alpha_loss(0.4 + h, &lp, -1.0).0 - alpha_loss(0.4 - h, &lp, -1.0).0) / (2.0 * h);
    assert!((g - num).abs() < 1e-6 && l.is_finite());
}

fn tiny() -> SacConfig {
    SacConfig {
        learning_starts: 40,
        batch_size: 16,
        hidden: vec![16, 16],
        ..SacConfig::paper()
    }
}

fn weights(sac: &Sac) -> (Vec<f32>, Vec<f32>) {
    (
        floats(sac.actor().mean.weight.val()),
        floats(sac.critics().q1.net.layers[0].weight.val()),
    )
}

fn run(seed: u64, steps: usize) -> (Vec<String>, f64) {
    let env = make("InvertedPendulum-v4").unwrap();
    let mut sac = Sac::new(tiny(), env, seed, StdRng::seed_from_u64(seed), &device()).unwrap();
    let before = weights(&sac);
    let mut logs = Vec::new();
    for _ in 0..steps {
        let l = sac.step(&mut RewardSource::Env);
        logs.push(format!("{:?} {:?}", l.episode, l.losses));
    }
    let after = weights(&sac);
    assert_ne!(before.0, after.0, "the actor learned");
    assert_ne!(before.1, after.1, "the critics learned");
    (logs, sac.alpha)
}

#[test]
fn same_seed_same_metrics_and_learning_changes_alpha() {
    let (a, alpha) = run(3, 120);
    let (b, _) = run(3, 120);
    assert_eq!(a, b);
    let (c, _) = run(4, 120);
    assert_ne!(a, c);
    assert!(
        a[..41].iter().all(|l| l.ends_with("None")),
        "no update before learning_starts"
    );
    assert!(a[41..].iter().all(|l| l.contains("Some(Losses")));
    assert!(alpha != 1.0, "autotuning moved α from its initial 1");
}

#[test]
fn learned_rewards_reach_the_buffer_and_bad_configs_are_refused() {
    let env = make("InvertedPendulum-v4").unwrap();
    let mut sac = Sac::new(tiny(), env, 0, StdRng::seed_from_u64(0), &device()).unwrap();
    let mut calls = 0;
    let mut r = |obs: &[f32], acts: &[pbrl_envs::Action]| {
        calls += 1;
        assert_eq!((obs.len(), acts.len()), (4, 1));
        vec![0.5]
    };
    for _ in 0..10 {
        sac.step(&mut RewardSource::Learned(&mut r));
    }
    assert_eq!(calls, 10);
    assert_eq!(sac.buffer_len(), 10);
    sac.reset_buffer();
    assert_eq!((sac.buffer_len(), sac.phase_step), (0, 0));
    let bad = SacConfig {
        tau: 0.0,
        ..SacConfig::paper()
    };
    let e = Sac::new(
        bad,
        make("InvertedPendulum-v4").unwrap(),
        0,
        StdRng::seed_from_u64(0),
        &device(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("tau"), "{e}");
    let e = Sac::new(
        SacConfig::paper(),
        make("CartPole-v1").unwrap(),
        0,
        StdRng::seed_from_u64(0),
        &device(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("continuous"), "{e}");
    // Evaluation on the true reward in lockstep.
    let envs = (0..3)
        .map(|_| make("InvertedPendulum-v4").unwrap())
        .collect();
    let stats = sac.evaluate(envs, &[Some(1), Some(2), Some(3)], true);
    assert_eq!(stats.returns.len(), 3);
    assert!(stats.returns.iter().all(|&g| g >= 1.0));
    let _ = sac.actor().clone().no_grad();
}
