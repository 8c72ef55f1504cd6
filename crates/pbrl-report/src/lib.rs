//! The pbrl study's figures and tables, from recorded results alone (`pbrl plot`,
//! `pbrl report`, `pbrl compare`).
//!
//! - [`report`]: `results.md` and `results.csv`: the paper's mean ± std, the interquartile
//!   mean and slope against ε with their bootstrap intervals, controls, methods, provenance.
//! - [`figures`]: the paper's figures 1, 3–9, the methods and comparison figures.
//! - [`stats`]: the interquartile mean and slope with their seeded bootstrap intervals.

pub mod figures;
pub mod report;
pub mod stats;
