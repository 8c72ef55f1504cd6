//! The pbrl study as a library; the `pbrl` binary only parses arguments and reports.
//!
//! - [`env_cmd`]: `pbrl env list` and `pbrl env rollout`.

pub mod env_cmd;
pub mod json;
