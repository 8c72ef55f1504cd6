//! A SAC learner saved mid-run and resumed in a fresh one continues bit for bit: the same
//! losses at every later step, the same evaluation, and at the end a checkpoint identical
//! file for file to the one of a learner never stopped. Bad checkpoints are refused with the
//! file and the field named.

use burn::module::{Module, ModuleVisitor, Param};
use burn::tensor::Tensor;
use pbrl_envs::make;
use pbrl_learner::RewardSource;
use pbrl_nn::floats;
use pbrl_sac::checkpoint::{caller, existing, remove};
use pbrl_sac::{CheckpointError, Sac, SacConfig, StepLog};
use rand::SeedableRng;
use rand::rngs::StdRng;
use std::path::{Path, PathBuf};

fn device() -> burn::tensor::Device {
    pbrl_nn::select_device(None).unwrap().0
}

/// Small networks, an early start and a buffer that wraps around within the run.
fn config() -> SacConfig {
    SacConfig {
        hidden: vec![32, 32],
        batch_size: 32,
        learning_starts: 60,
        buffer_size: 150,
        ..SacConfig::cleanrl()
    }
}

fn fresh(id: &str) -> Sac {
    Sac::new(
        config(),
        make(id).unwrap(),
        5,
        StdRng::seed_from_u64(9),
        &device(),
    )
    .unwrap()
}

fn resumed(id: &str, dir: &Path) -> Result<Sac, CheckpointError> {
    Sac::resume(
        config(),
        make(id).unwrap(),
        5,
        StdRng::seed_from_u64(9),
        &device(),
        dir,
    )
}

/// Why resuming `dir` with these arguments is refused.
fn refusal(config: SacConfig, id: &str, reset_seed: u64, dir: &Path) -> String {
    let rng = StdRng::seed_from_u64(9);
    match Sac::resume(config, make(id).unwrap(), reset_seed, rng, &device(), dir) {
        Ok(_) => panic!(
            "resuming {} with {id}, seed {reset_seed} was accepted",
            dir.display()
        ),
        Err(e) => e.to_string(),
    }
}

/// Every float a step logged, as bits.
fn bits(log: &StepLog) -> Vec<u64> {
    let mut v = Vec::new();
    if let Some((r, n)) = log.episode {
        v.extend([r.to_bits(), n as u64]);
    }
    if let Some(l) = &log.losses {
        for x in [
            l.qf1_loss,
            l.qf2_loss,
            l.qf1_value,
            l.qf2_value,
            l.actor_loss,
            l.alpha,
            l.alpha_loss,
        ] {
            v.push(x.to_bits());
        }
    }
    v
}

fn eval(sac: &mut Sac, id: &str) -> Vec<u64> {
    let envs = (0..3).map(|_| make(id).unwrap()).collect();
    let stats = sac.evaluate(envs, &[Some(1), Some(2), Some(3)], true);
    vec![stats.mean.to_bits()]
}

/// Every parameter's value, as bits.
fn params<M: Module>(m: &M) -> Vec<u32> {
    struct Collect(Vec<u32>);
    impl ModuleVisitor for Collect {
        fn visit_float<const D: usize>(&mut self, p: &Param<Tensor<D>>) {
            self.0.extend(floats(p.val()).iter().map(|x| x.to_bits()));
        }
    }
    let mut c = Collect(Vec::new());
    m.visit(&mut c);
    assert!(!c.0.is_empty());
    c.0
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pbrl-sac-ckpt-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let p = e.unwrap().path();
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read(&p).unwrap(),
            )
        })
        .collect();
    v.sort();
    v
}

/// How a run's steps are rewarded and its first checkpoint written.
#[derive(Clone, Copy, PartialEq)]
enum Kind {
    /// The environment's reward; the checkpoint without the buffer, which the history rebuilds.
    Env,
    /// The environment's reward; the checkpoint with the buffer written all the same (the
    /// format before buffers were rebuilt): the resumed learner finds it is the history's.
    EnvWithBuffer,
    /// A learned reward (a function of the observation and action): the buffer is written.
    Learned,
}

fn step(sac: &mut Sac, kind: Kind) -> StepLog {
    match kind {
        Kind::Env | Kind::EnvWithBuffer => sac.step(&mut RewardSource::Env),
        Kind::Learned => {
            let mut r = |obs: &[f32], acts: &[pbrl_envs::Action]| {
                let pbrl_envs::Action::Continuous(a) = &acts[0] else {
                    unreachable!()
                };
                vec![0.5 * obs[0] - 0.25 * a[0] as f32]
            };
            sac.step(&mut RewardSource::Learned(&mut r))
        }
    }
}

/// `total` steps straight, against `cut` steps, a checkpoint, a fresh learner resumed from it
/// (after an evaluation, which draws from the learner's stream too), and the rest.
fn resumes_bit_for_bit(id: &str, cut: usize, total: usize) {
    resumes_bit_for_bit_as(id, cut, total, Kind::Env)
}

fn resumes_bit_for_bit_as(id: &str, cut: usize, total: usize, kind: Kind) {
    let dir = tmp(&format!("{id}-{cut}-{}", kind as u8));
    let mut straight = fresh(id);
    let mut logs = Vec::new();
    for k in 0..total {
        if k == cut {
            logs.push(eval(&mut straight, id));
        }
        logs.push(bits(&step(&mut straight, kind)));
    }
    logs.push(eval(&mut straight, id));

    let mut first = fresh(id);
    let mut resumed_logs = Vec::new();
    for _ in 0..cut {
        resumed_logs.push(bits(&step(&mut first, kind)));
    }
    let caller = serde_json::json!({"k": 1});
    if kind == Kind::EnvWithBuffer {
        first.save_checkpoint_with_buffer(&dir.join("a"), &caller)
    } else {
        first.save_checkpoint(&dir.join("a"), &caller)
    }
    .unwrap();
    assert_eq!(
        dir.join("a/buffer.bin").exists(),
        kind != Kind::Env,
        "{id}: buffer.bin written"
    );
    drop(first);
    let mut second = resumed(id, &dir.join("a")).unwrap();
    resumed_logs.push(eval(&mut second, id));
    for _ in cut..total {
        resumed_logs.push(bits(&step(&mut second, kind)));
    }
    resumed_logs.push(eval(&mut second, id));
    let episodes = logs.iter().filter(|l| l.len() == 2 || l.len() == 9).count();
    assert!(episodes > 0, "{id}: the run should end an episode");
    for (k, (a, b)) in logs.iter().zip(&resumed_logs).enumerate() {
        assert_eq!(
            a, b,
            "{id}: record {k} differs after resuming at step {cut}"
        );
    }
    assert_eq!(logs.len(), resumed_logs.len());

    straight
        .save_checkpoint(&dir.join("straight"), &serde_json::Value::Null)
        .unwrap();
    second
        .save_checkpoint(&dir.join("resumed"), &serde_json::Value::Null)
        .unwrap();
    let (x, y) = (files(&dir.join("straight")), files(&dir.join("resumed")));
    // Nine files with the buffer, eight where the history rebuilds it (a checkpoint written
    // with the buffer of an environment-rewarded run resumes into a learner that knows it).
    assert_eq!(
        x.len(),
        if kind == Kind::Learned { 9 } else { 8 },
        "{:?}",
        x.iter().map(|f| &f.0).collect::<Vec<_>>()
    );
    assert_eq!(x.len(), y.len());
    for ((nx, bx), (ny, by)) in x.iter().zip(&y) {
        assert_eq!(nx, ny);
        // A parameter's id is drawn when its network is made, and a resumed learner keeps the
        // ids of the learner it resumes (they key Adam's state): the burnpack files of two
        // learners made apart differ in those ids (written in decimal in the optimiser's, so
        // even in length). The parameters' values are compared below; Adam's state, which
        // burn keeps private, shows in every loss after the resume, compared above.
        if !nx.ends_with(".bpk") {
            assert!(
                bx == by,
                "{id}: {nx} differs between the straight and the resumed learner"
            );
        }
    }
    assert_eq!(
        params(straight.actor()),
        params(second.actor()),
        "{id}: the actors"
    );
    assert_eq!(
        params(straight.critics()),
        params(second.critics()),
        "{id}: the critics"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Pendulum: 200-step episodes (one truncation inside the run), the buffer wrapped.
#[test]
fn pendulum_resumes_bit_for_bit() {
    resumes_bit_for_bit("Pendulum-v1", 237, 420);
}

/// LunarLanderContinuous: random actions crash within the run (terminations, resets that
/// continue the environment's generator) and Box2D's world is rebuilt by replay.
#[test]
fn lunar_lander_continuous_resumes_bit_for_bit() {
    resumes_bit_for_bit("LunarLanderContinuous-v3", 181, 300);
}

/// A checkpoint written with its buffer (as before buffers were rebuilt) resumes, and the
/// resumed learner's checkpoints leave the buffer out again.
#[test]
fn a_checkpoint_with_its_buffer_resumes_bit_for_bit() {
    resumes_bit_for_bit_as("Pendulum-v1", 237, 420, Kind::EnvWithBuffer);
}

/// Under a learned reward the history cannot rebuild the buffer: it is written and read back.
#[test]
fn a_learned_reward_run_resumes_bit_for_bit_from_its_buffer() {
    resumes_bit_for_bit_as("Pendulum-v1", 237, 420, Kind::Learned);
    resumes_bit_for_bit_as("LunarLanderContinuous-v3", 181, 300, Kind::Learned);
}

/// A checkpoint saved at step 0 resumes too (nothing to replay).
#[test]
fn a_checkpoint_before_any_step_resumes() {
    resumes_bit_for_bit("Pendulum-v1", 0, 230);
}

#[test]
fn bad_checkpoints_are_refused_naming_what() {
    let dir = tmp("bad");
    let mut sac = fresh("Pendulum-v1");
    for _ in 0..70 {
        sac.step(&mut RewardSource::Env);
    }
    let ck = dir.join("c");
    sac.save_checkpoint_with_buffer(&ck, &serde_json::json!({"curve": [1.5]}))
        .unwrap();
    assert_eq!(caller(&ck).unwrap(), serde_json::json!({"curve": [1.5]}));
    assert_eq!(existing(&ck), Some(ck.clone()));

    let missing = resumed("Pendulum-v1", &dir.join("none"))
        .unwrap_err()
        .to_string();
    assert!(missing.contains("state.json"), "{missing}");

    let other_seed = refusal(config(), "Pendulum-v1", 6, &ck);
    assert!(
        other_seed.contains("reset_seed is 5, resumed with 6"),
        "{other_seed}"
    );

    let other_env = refusal(config(), "LunarLanderContinuous-v3", 5, &ck);
    assert!(other_env.contains("env_id is Pendulum-v1"), "{other_env}");

    let other_gamma = SacConfig {
        gamma: 0.9,
        ..config()
    };
    let other_config = refusal(other_gamma, "Pendulum-v1", 5, &ck);
    assert!(other_config.contains("config is"), "{other_config}");

    // A truncated buffer.
    let buffer = ck.join("buffer.bin");
    let bytes = std::fs::read(&buffer).unwrap();
    std::fs::write(&buffer, &bytes[..bytes.len() - 3]).unwrap();
    let short = resumed("Pendulum-v1", &ck).unwrap_err().to_string();
    assert!(
        short.contains("buffer.bin") && short.contains("shorter"),
        "{short}"
    );
    std::fs::write(&buffer, &bytes).unwrap();

    // Without its buffer, a checkpoint whose state does not say the history rebuilds it.
    std::fs::remove_file(&buffer).unwrap();
    let state = ck.join("state.json");
    let text = std::fs::read_to_string(&state).unwrap();
    let no_file = text.replace("\"buffer_file\": true", "\"buffer_file\": false");
    assert_ne!(no_file, text);
    let not_rebuilt = no_file.replace(
        "\"buffer_in_history\": true",
        "\"buffer_in_history\": false",
    );
    assert_ne!(not_rebuilt, no_file);
    std::fs::write(&state, &not_rebuilt).unwrap();
    let lost = resumed("Pendulum-v1", &ck).unwrap_err().to_string();
    assert!(
        lost.contains("state.json") && lost.contains("no buffer.bin"),
        "{lost}"
    );
    // Its state saying one buffer position, the history rebuilding another.
    std::fs::write(
        &state,
        no_file.replace(
            "\"buffer\": [\n    150,\n    70,\n    70\n  ]",
            "\"buffer\": [\n    150,\n    69,\n    69\n  ]",
        ),
    )
    .unwrap();
    let moved = resumed("Pendulum-v1", &ck).unwrap_err().to_string();
    assert!(
        moved.contains("(150, 69, 69), the history rebuilds (150, 70, 70)"),
        "{moved}"
    );
    // Rebuilt from the history, the same learner.
    std::fs::write(&state, &no_file).unwrap();
    resumed("Pendulum-v1", &ck).unwrap();
    std::fs::write(&state, &text).unwrap();
    std::fs::write(&buffer, &bytes).unwrap();

    // A history whose actions were altered: the replay reaches another observation.
    let history = ck.join("history.bin");
    let mut h = std::fs::read(&history).unwrap();
    let n = h.len();
    h[n - 8..].copy_from_slice(&0.123f64.to_le_bytes());
    std::fs::write(&history, &h).unwrap();
    let replay = resumed("Pendulum-v1", &ck).unwrap_err().to_string();
    assert!(
        replay.contains("did not reach the saved observation"),
        "{replay}"
    );

    // A state whose history length disagrees with its step count.
    let state = ck.join("state.json");
    let text = std::fs::read_to_string(&state).unwrap();
    assert!(text.contains("\"steps\": 70"), "{text}");
    std::fs::write(&state, text.replace("\"steps\": 70", "\"steps\": 69")).unwrap();
    let length = resumed("Pendulum-v1", &ck).unwrap_err().to_string();
    assert!(
        length.contains("a history of 69 steps for global_step 70"),
        "{length}"
    );
    std::fs::write(&state, text).unwrap();

    // A corrupted parameter file.
    std::fs::write(ck.join("actor.bpk"), b"not burnpack").unwrap();
    let actor = resumed("Pendulum-v1", &ck).unwrap_err().to_string();
    assert!(actor.starts_with("checkpoint "), "{actor}");

    remove(&ck).unwrap();
    assert_eq!(existing(&ck), None);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A buffer emptied mid-run (appendix E's outer iterations) is no longer the history's: its
/// checkpoint writes it, and the resumed learner holds the emptied buffer's contents.
#[test]
fn an_emptied_buffer_is_written() {
    let dir = tmp("emptied");
    let mut sac = fresh("Pendulum-v1");
    for _ in 0..40 {
        sac.step(&mut RewardSource::Env);
    }
    sac.reset_buffer();
    for _ in 0..25 {
        sac.step(&mut RewardSource::Env);
    }
    let ck = dir.join("c");
    sac.save_checkpoint(&ck, &serde_json::Value::Null).unwrap();
    assert!(ck.join("buffer.bin").exists());
    let back = resumed("Pendulum-v1", &ck).unwrap();
    assert_eq!((back.buffer_len(), back.phase_step), (25, 25));
    back.save_checkpoint(&dir.join("d"), &serde_json::Value::Null)
        .unwrap();
    assert_eq!(files(&ck), files(&dir.join("d")));
    std::fs::remove_dir_all(&dir).unwrap();
}
