//! A human teacher for pbrl (issue 34): pairs of segments served on a local web page
//! (`pbrl label`), each drawn in the browser from its recorded environment states
//! (`pbrl_envs::render`), the annotator's choices stored crash-safe and held against the
//! true-reward teacher's.
//!
//! - [`pairs`]: the pairs file (JSON lines): two segments with their states and true returns,
//!   the synthetic label;
//! - the labels file is `pbrl_results::labels` (JSON lines, fsynced one by one; a restart asks
//!   only what is unanswered), its summary `pbrl_report::labels`;
//! - [`server`]: the page and its API (axum).

pub mod pairs;
pub mod server;
pub use pbrl_results::labels as store;
