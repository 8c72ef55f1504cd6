//! MuJoCo tasks beyond the parity fixtures: reset distributions, determinism, model checks.

use pbrl_envs::mujoco::{MujocoEnv, MujocoError, MujocoTask, default_model_path};
use pbrl_envs::{Action, Env, MakeError, MakeOptions, make, make_with};

fn mean_std(xs: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    let m = xs.iter().sum::<f64>() / n;
    (
        m,
        (xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n).sqrt(),
    )
}

#[test]
fn half_cheetah_reset_noise_has_gymnasiums_distribution() {
    let mut env = MujocoEnv::new(MujocoTask::HalfCheetah).unwrap();
    let (mut qpos, mut qvel) = (Vec::new(), Vec::new());
    for seed in 0..400 {
        env.reset(Some(seed));
        let s = env.state();
        qpos.extend_from_slice(&s[..9]); // init_qpos is zero: the noise itself
        qvel.extend_from_slice(&s[9..]);
    }
    assert!(qpos.iter().all(|x| x.abs() <= 0.1));
    let (m, sd) = mean_std(&qpos);
    // Uniform(−0.1, 0.1): mean 0, sd 0.1/√3 ≈ 0.0577; 3600 samples.
    assert!(
        m.abs() < 0.005 && (sd - 0.0577).abs() < 0.003,
        "qpos {m} {sd}"
    );
    let (m, sd) = mean_std(&qvel);
    // 0.1·N(0, 1): sd 0.1 (standard error of the sd ≈ 0.0012).
    assert!(m.abs() < 0.006 && (sd - 0.1).abs() < 0.005, "qvel {m} {sd}");
}

#[test]
fn inverted_pendulum_reset_noise_is_uniform_one_hundredth() {
    let mut env = make("InvertedPendulum-v4").unwrap();
    let mut xs = Vec::new();
    for seed in 0..500 {
        xs.extend(env.reset(Some(seed)).0);
    }
    assert!(xs.iter().all(|x| x.abs() <= 0.01));
    let (m, sd) = mean_std(&xs);
    assert!(
        m.abs() < 0.0005 && (sd - 0.01 / 3f64.sqrt()).abs() < 0.0003,
        "{m} {sd}"
    );
}

#[test]
fn same_seed_same_trajectory_and_unseeded_reset_continues() {
    let run = |seed| {
        let mut env = make("HalfCheetah-v4").unwrap();
        let mut out = env.reset(Some(seed)).0;
        for t in 0..50 {
            let a = Action::Continuous((0..6).map(|i| ((t * 7 + i) as f64).sin()).collect());
            out.extend(env.step(&a).obs);
        }
        out.extend(env.reset(None).0);
        out
    };
    assert_eq!(run(4), run(4));
    assert_ne!(run(4), run(5));
}

#[test]
fn half_cheetah_reports_reward_terms_in_info() {
    let mut env = make("HalfCheetah-v4").unwrap();
    env.reset(Some(0));
    let s = env.step(&Action::Continuous(vec![0.5; 6]));
    let (run, ctrl) = (s.info["reward_run"], s.info["reward_ctrl"]);
    assert!((ctrl + 0.1 * 6.0 * 0.25).abs() < 1e-6, "{ctrl}");
    assert_eq!(s.reward, run + ctrl);
    assert!(!s.terminated);
}

#[test]
fn a_model_of_the_wrong_shape_is_refused_by_name() {
    let pendulum = default_model_path(MujocoTask::InvertedPendulum).unwrap();
    let err = MujocoEnv::from_model_file(MujocoTask::HalfCheetah, &pendulum).unwrap_err();
    assert!(matches!(err, MujocoError::Shape { .. }), "{err}");
    assert!(err.to_string().contains("inverted_pendulum.xml"), "{err}");
    // A user's model file through make_with, and the classic tasks refusing one.
    let opts = MakeOptions {
        model_path: Some(pendulum.clone()),
        ..Default::default()
    };
    assert!(make_with("InvertedPendulum-v4", opts.clone()).is_ok());
    assert!(matches!(
        make_with("CartPole-v1", opts),
        Err(MakeError::NoModelFile { .. })
    ));
    let bad = std::env::temp_dir().join(format!("pbrl-bad-{}.xml", std::process::id()));
    std::fs::write(&bad, "<mujoco><worldbody><body></mujoco>").unwrap();
    let err = MujocoEnv::from_model_file(MujocoTask::InvertedPendulum, &bad).unwrap_err();
    assert!(matches!(err, MujocoError::Load { .. }), "{err}");
}

#[test]
fn time_limit_is_a_thousand_steps() {
    let mut env = make("HalfCheetah-v4").unwrap();
    env.reset(Some(1));
    let zero = Action::Continuous(vec![0.0; 6]);
    let truncated: Vec<usize> = (1..=1000).filter(|_| env.step(&zero).truncated).collect();
    assert_eq!(truncated, [1000]);
}
