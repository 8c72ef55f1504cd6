//! Generalised advantage estimation, CleanRL's loop.

/// Advantages and returns of a rollout of `num_steps` steps of `num_envs` environments
/// (index `t * num_envs + e`).
///
/// - `dones[t]`: the episode ended before step t (obs t starts a new one), CleanRL's `dones`;
/// - `next_done`, `next_value`: the same for the observation after the last step;
/// - `truncation_values[t]`: `Some(V(final obs))` when step t ended its episode by truncation
///   and truncated episodes are bootstrapped (`bootstrap_truncated`); CleanRL passes `None`
///   everywhere and treats truncation as termination.
#[allow(clippy::too_many_arguments)]
pub fn gae(
    rewards: &[f32],
    values: &[f32],
    dones: &[f32],
    truncation_values: &[Option<f32>],
    next_value: &[f32],
    next_done: &[f32],
    num_envs: usize,
    gamma: f64,
    lambda: f64,
) -> (Vec<f32>, Vec<f32>) {
    let n = rewards.len();
    assert!(n.is_multiple_of(num_envs) && values.len() == n && dones.len() == n);
    let num_steps = n / num_envs;
    let mut adv = vec![0f32; n];
    for e in 0..num_envs {
        let mut lastgaelam = 0f64;
        for t in (0..num_steps).rev() {
            let i = t * num_envs + e;
            let (nextnonterminal, nextvalue) = if t == num_steps - 1 {
                (1.0 - next_done[e] as f64, next_value[e] as f64)
            } else {
                (
                    1.0 - dones[i + num_envs] as f64,
                    values[i + num_envs] as f64,
                )
            };
            let mut reward = rewards[i] as f64;
            if let Some(v) = truncation_values[i] {
                // A truncated step: its episode ended but its value did not; bootstrap from the
                // final observation (nextnonterminal is 0 for it, cutting the GAE chain).
                reward += gamma * v as f64;
            }
            let delta = reward + gamma * nextvalue * nextnonterminal - values[i] as f64;
            lastgaelam = delta + gamma * lambda * nextnonterminal * lastgaelam;
            adv[i] = lastgaelam as f32;
        }
    }
    let returns = adv.iter().zip(values).map(|(a, v)| a + v).collect();
    (adv, returns)
}
