//! The preference loss of reward training: the paper's Bradley–Terry cross-entropy and
//! variants meant to withstand corrupted labels.
//!
//! With Δ = R̂(σ_A) − R̂(σ_B), σ the logistic function, ℓ(x) = −log σ(x), y ∈ [0, 1] the
//! delivered label (P(A preferred)) and ε̂ a method's assumed flip rate:
//!
//! | kind | loss of one pair |
//! |---|---|
//! | `bt` | y·ℓ(Δ) + (1−y)·ℓ(−Δ) |
//! | `label_smoothing {margin m}` | `bt` with the target y(1−2m) + m (B-Pref's `label_margin`) |
//! | `conservative {ε̂}` | (1−ε̂)·ℓ(±Δ) + ε̂·ℓ(∓Δ) (cDPO): `bt` with the target y(1−2ε̂) + ε̂ |
//! | `unbiased {ε̂}` | [(1−ε̂)·ℓ(±Δ) − ε̂·ℓ(∓Δ)] / (1−2ε̂) (rDPO): `bt` with the target (y−ε̂)/(1−2ε̂) |
//! | `flip_aware {ε̂}` | cross-entropy of y against P(A) = ε̂ + (1−2ε̂)·σ(Δ), the likelihood under symmetric flips |
//! | `random_response {ε̂}` | cross-entropy of y against P(A) = ε̂/2 + (1−ε̂)·σ(Δ) (`imitation`'s noise model) |
//! | `gce {q}` | (1 − p_y^q)/q with p_y = σ(Δ)^y·σ(−Δ)^(1−y), generalized cross-entropy (Zhang & Sabuncu 2018) |
//!
//! ±Δ is Δ for a label preferring A and −Δ for one preferring B; the target form of
//! `conservative` and `unbiased` is the same sum written for any label in [0, 1] (a 0.5 tie
//! label included). Every loss is the mean over the batch. `bt`, and each variant at the
//! parameter where it reduces to `bt` (m = 0, ε̂ = 0), runs the paper's computation itself, so
//! it gives the same bits.

use burn::tensor::activation::log_softmax;
use burn::tensor::{Device, Tensor, TensorData};
use serde::{Deserialize, Serialize};

/// Which loss reward training minimises (see the module documentation).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum PreferenceLoss {
    /// The paper's Bradley–Terry cross-entropy.
    #[default]
    Bt,
    LabelSmoothing {
        margin: f64,
    },
    Conservative {
        #[serde(default = "cell_epsilon", skip_serializing_if = "is_cell_epsilon")]
        epsilon_hat: f64,
    },
    Unbiased {
        #[serde(default = "cell_epsilon", skip_serializing_if = "is_cell_epsilon")]
        epsilon_hat: f64,
    },
    FlipAware {
        #[serde(default = "cell_epsilon", skip_serializing_if = "is_cell_epsilon")]
        epsilon_hat: f64,
    },
    RandomResponse {
        #[serde(default = "cell_epsilon", skip_serializing_if = "is_cell_epsilon")]
        epsilon_hat: f64,
    },
    Gce {
        q: f64,
    },
}

/// An assumed flip rate a study file leaves out: the cell's own ε, filled in by
/// [`PreferenceLoss::resolve`] (and [`crate::robust::LabelFilter::resolve`]) when the study
/// resolves its cells. NaN until then, so that an unresolved rate fails every range check.
pub const CELL_EPSILON: f64 = f64::NAN;

/// [`CELL_EPSILON`], as a serde default.
pub fn cell_epsilon() -> f64 {
    CELL_EPSILON
}

/// Whether `x` is [`CELL_EPSILON`] (left out of a file when written).
pub fn is_cell_epsilon(x: &f64) -> bool {
    x.is_nan()
}

/// A parameter outside the range its loss allows.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("loss.{field} = {value}: {why}")]
pub struct LossError {
    pub field: &'static str,
    pub value: f64,
    pub why: &'static str,
}

impl PreferenceLoss {
    pub fn is_bt(&self) -> bool {
        *self == PreferenceLoss::Bt
    }

    /// Whether the loss assumes a flip rate ε̂ (given, or taken from the cell).
    pub fn assumes_flip_rate(&self) -> bool {
        matches!(
            self,
            PreferenceLoss::Conservative { .. }
                | PreferenceLoss::Unbiased { .. }
                | PreferenceLoss::FlipAware { .. }
                | PreferenceLoss::RandomResponse { .. }
        )
    }

    /// Whether an assumed flip rate is left to the cell's ε ([`CELL_EPSILON`]).
    pub fn takes_cell_epsilon(&self) -> bool {
        match *self {
            PreferenceLoss::Conservative { epsilon_hat: e }
            | PreferenceLoss::Unbiased { epsilon_hat: e }
            | PreferenceLoss::FlipAware { epsilon_hat: e }
            | PreferenceLoss::RandomResponse { epsilon_hat: e } => e.is_nan(),
            _ => false,
        }
    }

    /// The loss of a cell with corruption `epsilon`: an assumed flip rate left out becomes
    /// `epsilon` (the method is told the truth).
    pub fn resolve(self, epsilon: f64) -> Self {
        let fill = |e: f64| if e.is_nan() { epsilon } else { e };
        match self {
            PreferenceLoss::Conservative { epsilon_hat: e } => PreferenceLoss::Conservative {
                epsilon_hat: fill(e),
            },
            PreferenceLoss::Unbiased { epsilon_hat: e } => PreferenceLoss::Unbiased {
                epsilon_hat: fill(e),
            },
            PreferenceLoss::FlipAware { epsilon_hat: e } => PreferenceLoss::FlipAware {
                epsilon_hat: fill(e),
            },
            PreferenceLoss::RandomResponse { epsilon_hat: e } => PreferenceLoss::RandomResponse {
                epsilon_hat: fill(e),
            },
            other => other,
        }
    }

    /// Its name in a config file.
    pub fn kind(&self) -> &'static str {
        match self {
            PreferenceLoss::Bt => "bt",
            PreferenceLoss::LabelSmoothing { .. } => "label_smoothing",
            PreferenceLoss::Conservative { .. } => "conservative",
            PreferenceLoss::Unbiased { .. } => "unbiased",
            PreferenceLoss::FlipAware { .. } => "flip_aware",
            PreferenceLoss::RandomResponse { .. } => "random_response",
            PreferenceLoss::Gce { .. } => "gce",
        }
    }

    pub fn validate(&self) -> Result<(), LossError> {
        let check = |field, value: f64, ok: bool, why| {
            if ok {
                Ok(())
            } else {
                Err(LossError { field, value, why })
            }
        };
        match *self {
            PreferenceLoss::Bt => Ok(()),
            PreferenceLoss::LabelSmoothing { margin: m } => check(
                "margin",
                m,
                (0.0..0.5).contains(&m),
                "a label margin must be in [0, 0.5)",
            ),
            PreferenceLoss::Conservative { epsilon_hat: e }
            | PreferenceLoss::FlipAware { epsilon_hat: e } => check(
                "epsilon_hat",
                e,
                (0.0..0.5).contains(&e),
                "an assumed flip rate must be in [0, 0.5): at 0.5 the labels carry no signal",
            ),
            PreferenceLoss::Unbiased { epsilon_hat: e } => check(
                "epsilon_hat",
                e,
                (0.0..0.5).contains(&e),
                "the unbiased loss divides by 1 − 2ε̂, so ε̂ must be in [0, 0.5)",
            ),
            PreferenceLoss::RandomResponse { epsilon_hat: e } => check(
                "epsilon_hat",
                e,
                (0.0..1.0).contains(&e),
                "a random-response rate must be in [0, 1)",
            ),
            PreferenceLoss::Gce { q } => check(
                "q",
                q,
                q > 0.0 && q <= 1.0,
                "generalized cross-entropy needs q in (0, 1]",
            ),
        }
    }

    /// The loss of a batch, `[1]`, from its segment sums `[n, 2]` (Σ r̂ of A, of B) and its
    /// delivered labels (`n` values, P(A preferred)).
    pub fn of(&self, sums: Tensor<2>, labels: &[f32], device: &Device) -> Tensor<1> {
        let logp = log_softmax(sums, 1);
        let target = |t: &dyn Fn(f32) -> f32| -> Tensor<2> {
            let y: Vec<f32> = labels.iter().flat_map(|&y| [t(y), 1.0 - t(y)]).collect();
            Tensor::<2>::from_data(TensorData::new(y, [labels.len(), 2]), device)
        };
        // −mean(t·log σ_A + (1 − t)·log σ_B): the paper's loss for the target t.
        let soft_ce =
            |y: Tensor<2>, logp: Tensor<2>| (logp * y).sum_dim(1).mean().neg().reshape([1]);
        match *self {
            PreferenceLoss::Bt
            | PreferenceLoss::LabelSmoothing { margin: 0.0 }
            | PreferenceLoss::Conservative { epsilon_hat: 0.0 }
            | PreferenceLoss::Unbiased { epsilon_hat: 0.0 }
            | PreferenceLoss::FlipAware { epsilon_hat: 0.0 }
            | PreferenceLoss::RandomResponse { epsilon_hat: 0.0 } => soft_ce(target(&|y| y), logp),
            PreferenceLoss::LabelSmoothing { margin: m } => {
                let m = m as f32;
                soft_ce(target(&|y| y * (1.0 - 2.0 * m) + m), logp)
            }
            PreferenceLoss::Conservative { epsilon_hat: e } => {
                let e = e as f32;
                soft_ce(target(&|y| y * (1.0 - 2.0 * e) + e), logp)
            }
            PreferenceLoss::Unbiased { epsilon_hat: e } => {
                let e = e as f32;
                soft_ce(target(&|y| (y - e) / (1.0 - 2.0 * e)), logp)
            }
            PreferenceLoss::FlipAware { epsilon_hat: e } => {
                // P(A) = ε̂ + (1 − 2ε̂)·σ(Δ), P(B) = ε̂ + (1 − 2ε̂)·σ(−Δ): they sum to 1.
                let noisy = logp.exp().mul_scalar(1.0 - 2.0 * e).add_scalar(e).log();
                soft_ce(target(&|y| y), noisy)
            }
            PreferenceLoss::RandomResponse { epsilon_hat: e } => {
                let noisy = logp.exp().mul_scalar(1.0 - e).add_scalar(e / 2.0).log();
                soft_ce(target(&|y| y), noisy)
            }
            PreferenceLoss::Gce { q } => {
                // log p_y = y·log σ_A + (1 − y)·log σ_B.
                let log_py = (logp * target(&|y| y)).sum_dim(1);
                log_py
                    .mul_scalar(q)
                    .exp()
                    .neg()
                    .add_scalar(1.0)
                    .div_scalar(q)
                    .mean()
                    .reshape([1])
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::Tensor;

    fn device() -> Device {
        pbrl_nn::select_device(None).expect("a CPU backend").0
    }

    /// ℓ(x) = −log σ(x), in f64.
    fn ell(x: f64) -> f64 {
        (1.0 + (-x).exp()).ln()
    }

    fn sigma(x: f64) -> f64 {
        1.0 / (1.0 + (-x).exp())
    }

    /// The loss of one pair by its formula in the module documentation, in f64.
    fn by_hand(loss: PreferenceLoss, delta: f64, y: f64) -> f64 {
        let ce = |p_a: f64| -(y * p_a.ln() + (1.0 - y) * (1.0 - p_a).ln());
        match loss {
            PreferenceLoss::Bt => y * ell(delta) + (1.0 - y) * ell(-delta),
            PreferenceLoss::LabelSmoothing { margin: m } => {
                let t = y * (1.0 - 2.0 * m) + m;
                t * ell(delta) + (1.0 - t) * ell(-delta)
            }
            PreferenceLoss::Conservative { epsilon_hat: e } => {
                // (1−ε̂)·ℓ(±Δ) + ε̂·ℓ(∓Δ), for hard labels y ∈ {0, 1}.
                let s = if y > 0.5 { delta } else { -delta };
                (1.0 - e) * ell(s) + e * ell(-s)
            }
            PreferenceLoss::Unbiased { epsilon_hat: e } => {
                let s = if y > 0.5 { delta } else { -delta };
                ((1.0 - e) * ell(s) - e * ell(-s)) / (1.0 - 2.0 * e)
            }
            PreferenceLoss::FlipAware { epsilon_hat: e } => ce(e + (1.0 - 2.0 * e) * sigma(delta)),
            PreferenceLoss::RandomResponse { epsilon_hat: e } => {
                ce(e / 2.0 + (1.0 - e) * sigma(delta))
            }
            PreferenceLoss::Gce { q } => {
                let py = sigma(delta).powf(y) * sigma(-delta).powf(1.0 - y);
                (1.0 - py.powf(q)) / q
            }
        }
    }

    const LOSSES: [PreferenceLoss; 7] = [
        PreferenceLoss::Bt,
        PreferenceLoss::LabelSmoothing { margin: 0.1 },
        PreferenceLoss::Conservative { epsilon_hat: 0.2 },
        PreferenceLoss::Unbiased { epsilon_hat: 0.3 },
        PreferenceLoss::FlipAware { epsilon_hat: 0.2 },
        PreferenceLoss::RandomResponse { epsilon_hat: 0.4 },
        PreferenceLoss::Gce { q: 0.7 },
    ];

    /// Segment sums with the given differences (A's sum Δ/2 + c, B's −Δ/2 + c).
    fn batch(deltas: &[f64]) -> Vec<f32> {
        deltas
            .iter()
            .enumerate()
            .flat_map(|(i, &d)| {
                let c = 0.3 * i as f64;
                [(d / 2.0 + c) as f32, (-d / 2.0 + c) as f32]
            })
            .collect()
    }

    fn loss_value(loss: PreferenceLoss, sums: &[f32], labels: &[f32], device: &Device) -> f64 {
        let n = labels.len();
        let s = Tensor::<2>::from_data(TensorData::new(sums.to_vec(), [n, 2]), device);
        pbrl_nn::floats(loss.of(s, labels, device))[0] as f64
    }

    #[test]
    fn every_loss_equals_its_formula_on_a_small_batch() {
        let device = device();
        let deltas = [-2.5, -0.7, 0.0, 0.4, 1.9, 3.2];
        let labels = [1.0f32, 0.0, 1.0, 0.0, 1.0, 0.0];
        let sums = batch(&deltas);
        for loss in LOSSES {
            let got = loss_value(loss, &sums, &labels, &device);
            let want = deltas
                .iter()
                .zip(&labels)
                .map(|(&d, &y)| {
                    // The f32 sums' own difference, as the model computes it.
                    let i = deltas.iter().position(|&x| x == d).unwrap();
                    let d = f64::from(sums[2 * i]) - f64::from(sums[2 * i + 1]);
                    by_hand(loss, d, f64::from(y))
                })
                .sum::<f64>()
                / deltas.len() as f64;
            assert!(
                (got - want).abs() < 2e-6 * (1.0 + want.abs()),
                "{}: {got} against {want}",
                loss.kind()
            );
        }
    }

    #[test]
    fn every_gradient_matches_finite_differences() {
        let device = device();
        let ad = device.clone().autodiff();
        let deltas = [-1.5, -0.2, 0.6, 2.1];
        let labels = [1.0f32, 0.0, 0.0, 1.0];
        let sums = batch(&deltas);
        for loss in LOSSES {
            let s =
                Tensor::<2>::from_data(TensorData::new(sums.clone(), [4, 2]), &ad).require_grad();
            let grads = loss.of(s.clone(), &labels, &ad).backward();
            let g = pbrl_nn::floats(s.grad(&grads).expect("a gradient"));
            // Central differences of the f64 formula with respect to each sum.
            let f = |sums: &[f64]| -> f64 {
                (0..4)
                    .map(|i| by_hand(loss, sums[2 * i] - sums[2 * i + 1], f64::from(labels[i])))
                    .sum::<f64>()
                    / 4.0
            };
            let base: Vec<f64> = sums.iter().map(|&x| f64::from(x)).collect();
            for j in 0..8 {
                let h = 1e-5;
                let (mut up, mut down) = (base.clone(), base.clone());
                up[j] += h;
                down[j] -= h;
                let fd = (f(&up) - f(&down)) / (2.0 * h);
                assert!(
                    (f64::from(g[j]) - fd).abs() < 1e-4,
                    "{} ∂/∂s[{j}]: autodiff {} against finite differences {fd}",
                    loss.kind(),
                    g[j]
                );
            }
        }
    }

    #[test]
    fn the_unbiased_loss_is_unbiased_under_symmetric_flips() {
        // E over flips with probability ε of the unbiased loss on the delivered label equals
        // the clean loss on the true label: exactly, and by Monte Carlo within 4 standard
        // errors.
        let e = 0.3;
        let loss = PreferenceLoss::Unbiased { epsilon_hat: e };
        let mut rng_state = 12345u64;
        let mut uniform = || {
            // A small LCG is enough for a Monte Carlo check of a two-point distribution.
            rng_state = rng_state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (rng_state >> 11) as f64 / (1u64 << 53) as f64
        };
        for delta in [-2.0, -0.5, 0.3, 1.7] {
            for y in [0.0, 1.0] {
                let clean = by_hand(PreferenceLoss::Bt, delta, y);
                let exact = (1.0 - e) * by_hand(loss, delta, y) + e * by_hand(loss, delta, 1.0 - y);
                assert!((exact - clean).abs() < 1e-12, "{exact} against {clean}");
                let n = 200_000;
                let draws: Vec<f64> = (0..n)
                    .map(|_| {
                        let delivered = if uniform() < e { 1.0 - y } else { y };
                        by_hand(loss, delta, delivered)
                    })
                    .collect();
                let mean = draws.iter().sum::<f64>() / n as f64;
                let var = draws.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
                let se = (var / n as f64).sqrt();
                assert!(
                    (mean - clean).abs() < 4.0 * se,
                    "{mean} ± {se} against {clean}"
                );
            }
        }
        // And the implementation agrees with the formula it was checked against.
        let device = device();
        let sums = batch(&[0.8]);
        let d = f64::from(sums[0]) - f64::from(sums[1]);
        let got = loss_value(loss, &sums, &[0.0], &device);
        assert!((got - by_hand(loss, d, 0.0)).abs() < 1e-5);
    }

    #[test]
    fn variants_at_their_clean_parameter_are_bt_bit_for_bit() {
        let device = device();
        let sums = batch(&[-1.2, 0.1, 0.9, 2.5, -0.3]);
        let labels = [1.0f32, 0.0, 0.5, 1.0, 0.0];
        let bt = loss_value(PreferenceLoss::Bt, &sums, &labels, &device);
        for loss in [
            PreferenceLoss::LabelSmoothing { margin: 0.0 },
            PreferenceLoss::FlipAware { epsilon_hat: 0.0 },
            PreferenceLoss::Conservative { epsilon_hat: 0.0 },
            PreferenceLoss::Unbiased { epsilon_hat: 0.0 },
            PreferenceLoss::RandomResponse { epsilon_hat: 0.0 },
        ] {
            let got = loss_value(loss, &sums, &labels, &device);
            assert_eq!(got.to_bits(), bt.to_bits(), "{}", loss.kind());
        }
    }

    #[test]
    fn parameters_out_of_range_are_errors_naming_the_key() {
        for (loss, key) in [
            (
                PreferenceLoss::Unbiased { epsilon_hat: 0.5 },
                "loss.epsilon_hat",
            ),
            (
                PreferenceLoss::FlipAware { epsilon_hat: 0.7 },
                "loss.epsilon_hat",
            ),
            (PreferenceLoss::Gce { q: 0.0 }, "loss.q"),
            (PreferenceLoss::Gce { q: 1.5 }, "loss.q"),
            (
                PreferenceLoss::LabelSmoothing { margin: -0.1 },
                "loss.margin",
            ),
            (
                PreferenceLoss::RandomResponse {
                    epsilon_hat: f64::NAN,
                },
                "loss.epsilon_hat",
            ),
        ] {
            let e = loss.validate().unwrap_err().to_string();
            assert!(e.starts_with(key), "{e}");
        }
        for loss in LOSSES {
            loss.validate().unwrap();
        }
    }
}
