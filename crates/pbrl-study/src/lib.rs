//! The pbrl study as a library; the `pbrl` binary only parses arguments and reports.
//!
//! - [`env_cmd`]: `pbrl env list` and `pbrl env rollout`.
//! - [`algorithm1`]: one cell of the study (Algorithm 1 and the task-reward baseline).

pub mod algorithm1;
pub mod env_cmd;
pub mod json;
