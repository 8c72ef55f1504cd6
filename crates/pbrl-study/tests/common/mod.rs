//! Helpers shared by the integration tests that run tiny studies through `pbrl`.

use pbrl_study::algorithm1::TaskConfig;

/// The paper's configuration of `id` at a budget of a second or so: 2 outer iterations of 2
/// PPO iterations of 64 steps, 8 pairs, a 16-16 reward model trained 2 epochs.
pub fn tiny_task(id: &str) -> TaskConfig {
    let mut t = TaskConfig::paper(id).unwrap();
    t.outer_iterations = 2;
    t.ppo_iterations = 2;
    t.pairs = 8;
    t.eval_episodes = 2;
    t.ppo.num_steps = 64;
    t.ppo.num_minibatches = 4;
    t.ppo.update_epochs = 2;
    t.reward_model.hidden = vec![16, 16];
    t.reward_train.epochs = 2;
    t
}
