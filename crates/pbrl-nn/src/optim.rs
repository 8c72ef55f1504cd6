//! The optimiser settings: Adam with the caller's ε (CleanRL's 1e-5 for PPO and SAC, torch's
//! default 1e-8 for the reward model, each from its config), CleanRL's learning rate annealed
//! linearly to 0.

use burn::optim::AdamConfig;

/// `optim.Adam(params, lr, eps=epsilon)`; the learning rate is passed at each step.
pub fn adam(epsilon: f32) -> AdamConfig {
    AdamConfig::new().with_epsilon(epsilon)
}

/// CleanRL's `frac = 1 − (iteration − 1) / num_iterations; lr = frac · lr0` for iteration
/// 1 ..= num_iterations.
pub fn annealed_lr(lr0: f64, iteration: usize, num_iterations: usize) -> f64 {
    assert!(
        iteration >= 1 && iteration <= num_iterations,
        "iteration {iteration} of {num_iterations}"
    );
    (1.0 - (iteration - 1) as f64 / num_iterations as f64) * lr0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn annealing_starts_at_lr_and_ends_one_step_above_zero() {
        assert_eq!(annealed_lr(3e-4, 1, 10), 3e-4);
        assert!((annealed_lr(3e-4, 10, 10) - 3e-5).abs() < 1e-12);
    }
}
