//! The PPO loss of one minibatch (CleanRL's, term by term), written once: [`host_loss_head`],
//! the loss as a function of the networks' outputs (logits or means, values, log-std), with
//! its gradient with respect to those outputs written out, computed on the host. Written by
//! hand because at minibatch 64 the loss is about thirty small tensor operations whose
//! dispatch and graph bookkeeping (forward and backward) cost more than the arithmetic;
//! [`crate::ppo::gradient_step`] hands the gradient to the networks' backward pass
//! (`pbrl_nn::nets`), on every backend.
//!
//! `tests/correctness.rs` holds it to the same loss in Burn tensor operations differentiated
//! by Burn's autodiff (its reference `ppo_loss`, from CleanRL's code term by term) and to
//! finite differences.

use crate::agent::{ActionSpec, LN_SQRT_2PI};
use crate::config::PpoConfig;

/// What a minibatch is regressed towards; constants of the loss, one value per row.
#[derive(Debug, Clone)]
pub struct Targets {
    pub old_logprob: Vec<f32>,
    /// Already normalised if `norm_adv`.
    pub advantages: Vec<f32>,
    pub returns: Vec<f32>,
    pub old_values: Vec<f32>,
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

/// The loss's scalars and its gradient with respect to the networks' outputs.
#[derive(Debug, Clone)]
pub struct HeadGrads {
    pub loss: f64,
    pub pg_loss: f64,
    pub v_loss: f64,
    pub entropy: f64,
    pub logratio: Vec<f32>,
    /// `∂L/∂out`, `[m, k]` row-major: logits (discrete) or means (continuous).
    pub d_out: Vec<f32>,
    /// `∂L/∂value`, `[m]`.
    pub d_value: Vec<f32>,
    /// `∂L/∂log_std`, `[k]` (continuous only; empty otherwise).
    pub d_log_std: Vec<f32>,
}

/// CleanRL's PPO loss and its gradient, from the networks' outputs on the host: `out` the actor's
/// `[m, k]` outputs, `value` the critic's `[m]`, `log_std` the `[k]` log-std (continuous),
/// `actions` `[m, width]` (an index as a float for discrete actions).
///
/// `loss = pg_loss − ent_coef · entropy + vf_coef · v_loss` with the clipped surrogate
/// `pg_loss = mean(max(−A·r, −A·clip(r, 1 − ε, 1 + ε)))`, the value loss
/// `0.5 · mean(max((V − R)², (V_old + clip(V − V_old, −ε, ε) − R)²))` when `clip_vloss`, else
/// `0.5 · mean((V − R)²)`, and the policy's mean entropy. Elementwise arithmetic is in float32
/// (as torch's), means in float64. Where Burn's
/// `max_pair` and `clamp` pick a branch, so does this: ties go to the unclipped term, and a
/// clamp passes the gradient on its closed range.
pub fn host_loss_head(
    spec: ActionSpec,
    out: &[f32],
    value: &[f32],
    log_std: Option<&[f32]>,
    actions: &[f32],
    t: &Targets,
    cfg: &PpoConfig,
) -> HeadGrads {
    let m = value.len();
    let k = spec.actor_outputs();
    assert_eq!(out.len(), m * k, "actor outputs are [m, k]");
    assert_eq!(
        actions.len(),
        m * spec.action_width(),
        "actions are [m, width]"
    );
    let inv_m = 1.0 / m as f64;
    let c = cfg.clip_coef as f32;
    let ent = cfg.ent_coef;
    let mut d_out = vec![0f32; m * k];
    let mut d_log_std = vec![0f64; if log_std.is_some() { k } else { 0 }];
    let mut logratio = Vec::with_capacity(m);
    let (mut pg_sum, mut ent_sum) = (0f64, 0f64);
    let mut logp = vec![0f32; k];
    for i in 0..m {
        let row = &out[i * k..(i + 1) * k];
        let d = &mut d_out[i * k..(i + 1) * k];
        // Log-probability of the taken action (and, discrete, the row's log-softmax and
        // entropy).
        let (lp, h) = match (spec, log_std) {
            (ActionSpec::Discrete { .. }, None) => {
                let max = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                let lse = max + row.iter().map(|&z| (z - max).exp()).sum::<f32>().ln();
                for (l, &z) in logp.iter_mut().zip(row) {
                    *l = z - lse;
                }
                let h = -logp.iter().map(|&l| l.exp() * l).sum::<f32>();
                (logp[actions[i] as usize], h)
            }
            (ActionSpec::Continuous { .. }, Some(ls)) => {
                let a = &actions[i * k..(i + 1) * k];
                let mut lp = 0f32;
                for j in 0..k {
                    let var = (2.0 * ls[j]).exp();
                    let diff = a[j] - row[j];
                    lp += -(diff * diff) / (2.0 * var) - ls[j] - LN_SQRT_2PI as f32;
                }
                (lp, 0.0)
            }
            _ => panic!("the action space does not match the agent's outputs"),
        };
        let lr = lp - t.old_logprob[i];
        let ratio = lr.exp();
        logratio.push(lr);
        let a = t.advantages[i];
        let pg1 = -a * ratio;
        let pg2 = -a * ratio.clamp(1.0 - c, 1.0 + c);
        // max_pair: the clipped term only where it is strictly larger, and there the clamp
        // is active (inside the range the two terms are equal), so its gradient is zero.
        let (pg, dpg) = if pg1 < pg2 {
            (pg2, 0.0)
        } else {
            (pg1, -a * ratio)
        };
        pg_sum += f64::from(pg);
        ent_sum += f64::from(h);
        // ∂L/∂logprob of this row.
        let g = f64::from(dpg) * inv_m;
        match log_std {
            None => {
                let taken = actions[i] as usize;
                for j in 0..k {
                    let l = f64::from(logp[j]);
                    let p = l.exp();
                    let onehot = if j == taken { 1.0 } else { 0.0 };
                    // ∂logp_taken/∂z_j = δ − p_j;  ∂H/∂z_j = −p_j (log p_j + H).
                    let dh = -p * (l + f64::from(h));
                    d[j] = (g * (onehot - p) - ent * inv_m * dh) as f32;
                }
            }
            Some(ls) => {
                let a = &actions[i * k..(i + 1) * k];
                for j in 0..k {
                    let var = f64::from((2.0 * ls[j]).exp());
                    let diff = f64::from(a[j] - row[j]);
                    // ∂logp/∂μ = (a − μ)/σ²;  ∂logp/∂log σ = (a − μ)²/σ² − 1.
                    d[j] = (g * diff / var) as f32;
                    d_log_std[j] += g * (diff * diff / var - 1.0);
                }
            }
        }
    }
    let entropy = match log_std {
        Some(ls) => ls
            .iter()
            .map(|&l| f64::from(l + (0.5 + LN_SQRT_2PI) as f32))
            .sum::<f64>(),
        None => ent_sum * inv_m,
    };
    // The entropy of a state-independent Gaussian: ∂H/∂log σ_j = 1.
    let d_log_std = d_log_std.iter().map(|&d| (d - ent) as f32).collect();
    // Value loss.
    let mut v_sum = 0f64;
    let mut d_value = Vec::with_capacity(m);
    for ((&v, &r), &old) in value.iter().zip(&t.returns).zip(&t.old_values) {
        let u = (v - r) * (v - r);
        let (term, dv) = if cfg.clip_vloss {
            let dv = v - old;
            let clipped = old + dv.clamp(-c, c);
            let cl = (clipped - r) * (clipped - r);
            if u < cl {
                let pass = if (-c..=c).contains(&dv) { 1.0 } else { 0.0 };
                (cl, (clipped - r) * pass)
            } else {
                (u, v - r)
            }
        } else {
            (u, v - r)
        };
        v_sum += f64::from(term);
        // ∂(0.5 · mean(x²))/∂x = x / m, times vf_coef.
        d_value.push((f64::from(dv) * inv_m * cfg.vf_coef) as f32);
    }
    let pg_loss = pg_sum * inv_m;
    let v_loss = 0.5 * v_sum * inv_m;
    HeadGrads {
        loss: pg_loss - ent * entropy + cfg.vf_coef * v_loss,
        pg_loss,
        v_loss,
        entropy,
        logratio,
        d_out,
        d_value,
        d_log_std,
    }
}
