//! The pbrl study's runner as a library; the `pbrl` binary only parses arguments and reports.
//!
//! - [`config`]: task and study TOML files, resolved into cells; [`task`]: what a cell's
//!   configuration holds besides its grid point (task, protocol switches, teacher, SAC).
//! - [`cell`]: one cell of the study, Algorithm 1 written once over
//!   [`cell_learner::CellLearner`] (the seam, below both); [`learners`]: PPO and SAC behind it.
//! - [`cell_dir`]: running a cell in its results directory (the format is `pbrl-results`').
//! - [`streams`]: every random generator of a cell, named by task, seed, ε, agent, purpose.
//! - [`sweep`]: all cells of a study in worker processes, resumable; [`slurm`]: the same as a
//!   SLURM job array, and `pbrl status`; [`units`]: the units of work and their table, below
//!   both.
//! - [`floor`]: the work a cell cannot avoid, for `cargo xtask bench floor` to price.
//! - [`env_cmd`]: `pbrl env list` and `pbrl env rollout`.
//!
//! Figures and tables are `pbrl-report`'s, which reads results directories only.

pub mod campaign;
pub mod cell;
pub mod cell_dir;
pub mod cell_learner;
pub mod config;
pub mod env_cmd;
pub mod floor;
pub mod human;
pub mod json;
pub mod learners;
pub mod probe;
pub mod probe_task;
pub mod slurm;
pub mod streams;
pub mod sweep;
pub mod task;
pub mod units;
