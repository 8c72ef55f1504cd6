//! The pbrl study as a library; the `pbrl` binary only parses arguments and reports.
//!
//! - [`env_cmd`]: `pbrl env list` and `pbrl env rollout`.
//! - [`algorithm1`]: one cell of the study (Algorithm 1 and the task-reward baseline).
//! - [`appendix_e`]: one cell of the appendix-E study (SAC instead of PPO).
//! - [`config`]: task and study TOML files, resolved into cells.
//! - [`results`]: a cell's results directory (CSVs, timings, completion marker).
//! - [`streams`]: every random generator of a cell, named by task, seed, ε, agent, purpose.
//! - [`sweep`]: all cells of a study in worker processes, resumable; [`slurm`]: the same as a
//!   SLURM job array, and `pbrl status`.
//! - [`floor`]: the work a cell cannot avoid, for `cargo xtask bench floor` to price.
//! - [`figures`], [`report`]: the paper's figures and the results table, from results alone;
//!   [`stats`]: the interquartile mean and slope with their bootstrap intervals.

pub mod algorithm1;
pub mod appendix_e;
pub mod config;
pub mod env_cmd;
pub mod figures;
pub mod floor;
pub mod json;
pub mod report;
pub mod results;
pub mod slurm;
pub mod stats;
pub mod streams;
pub mod sweep;
