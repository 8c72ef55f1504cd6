//! The PPO loss of one minibatch (CleanRL's, term by term).

use crate::agent::Evaluated;
use crate::config::PpoConfig;
use burn::tensor::Tensor;

/// What a minibatch is regressed towards; constants of the loss.
#[derive(Debug, Clone)]
pub struct Targets {
    pub old_logprob: Tensor<1>,
    /// Already normalised if `norm_adv`.
    pub advantages: Tensor<1>,
    pub returns: Tensor<1>,
    pub old_values: Tensor<1>,
}

/// The loss and its parts (each a one-element tensor), and the ratios for the statistics.
#[derive(Debug, Clone)]
pub struct LossParts {
    pub loss: Tensor<1>,
    pub pg_loss: Tensor<1>,
    pub v_loss: Tensor<1>,
    pub entropy: Tensor<1>,
    pub logratio: Tensor<1>,
}

/// `(adv − mean) / (std + 1e-8)` with torch's unbiased std: per-minibatch advantage
/// normalisation, computed on the host (the advantages are constants of the loss).
pub fn normalize_advantages(adv: &[f32]) -> Vec<f32> {
    let n = adv.len() as f64;
    let mean = adv.iter().map(|&a| a as f64).sum::<f64>() / n;
    let var = adv.iter().map(|&a| (a as f64 - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
    let std = var.sqrt();
    adv.iter()
        .map(|&a| ((a as f64 - mean) / (std + 1e-8)) as f32)
        .collect()
}

/// `loss = pg_loss − ent_coef · entropy + vf_coef · v_loss` with
/// - the clipped surrogate `pg_loss = mean(max(−A·r, −A·clip(r, 1 − ε, 1 + ε)))`,
/// - the value loss `0.5 · mean(max((V − R)², (V_old + clip(V − V_old, −ε, ε) − R)²))` when
///   `clip_vloss`, else `0.5 · mean((V − R)²)`,
/// - the mean entropy of the policy.
pub fn ppo_loss(ev: Evaluated, t: &Targets, cfg: &PpoConfig) -> LossParts {
    let c = cfg.clip_coef;
    let logratio = ev.logprob - t.old_logprob.clone();
    let ratio = logratio.clone().exp();
    let pg1 = t.advantages.clone().neg() * ratio.clone();
    let pg2 = t.advantages.clone().neg() * ratio.clamp(1.0 - c, 1.0 + c);
    let pg_loss = pg1.max_pair(pg2).mean();

    let v = ev.value;
    let unclipped = (v.clone() - t.returns.clone()).powi_scalar(2);
    let v_loss = if cfg.clip_vloss {
        let clipped = t.old_values.clone() + (v - t.old_values.clone()).clamp(-c, c);
        let clipped = (clipped - t.returns.clone()).powi_scalar(2);
        unclipped.max_pair(clipped).mean().mul_scalar(0.5)
    } else {
        unclipped.mean().mul_scalar(0.5)
    };
    let entropy = ev.entropy.mean();
    let loss = pg_loss.clone() - entropy.clone().mul_scalar(cfg.ent_coef)
        + v_loss.clone().mul_scalar(cfg.vf_coef);
    LossParts {
        loss,
        pg_loss,
        v_loss,
        entropy,
        logratio,
    }
}
