//! Preference learning for the study (docs/protocol.md §2–§3, §6):
//!
//! - [`segment`]: pairs of rollouts from one reset seed, at most `max_len` steps each;
//! - [`teacher`]: synthetic teachers (the paper's, and B-Pref's stochastic, myopic, skip, equal
//!   and mistake teachers) with label corruption; every pair keeps its true and delivered label;
//! - [`loss`]: the preference loss: Bradley–Terry and its noise-robust variants;
//! - [`robust`]: ensembles, label filters (RIME, co-teaching) and informative queries;
//! - [`method`]: a reward-learning method (loss, filter, queries, ensemble size), resolved per
//!   cell;
//! - [`model`]: the reward model r̂(s, a), observation ⊕ action → 3×256 tanh → 1, scaled;
//! - [`train`]: Bradley–Terry cross-entropy training with the paper's padding or masking, and
//!   its metrics (accuracies, effective flip rate, correlations with the true reward).

pub mod loss;
pub mod method;
pub mod model;
pub mod robust;
pub mod segment;
pub mod teacher;
pub mod train;

pub use loss::PreferenceLoss;
pub use method::{Method, MethodError};
pub use model::{OutputScale, RewardModel, RewardModelConfig};
pub use robust::{LabelFilter, QuerySelection, RimeConfig};
pub use segment::{Segment, collect_pair, episode_window};
pub use teacher::{LabeledPair, TeacherConfig, TieRule, label_error};
pub use train::{RewardTrainer, TrainConfig, TrainReport};
