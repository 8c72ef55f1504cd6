//! The pbrl study's figures and tables, from recorded results alone (`pbrl plot`,
//! `pbrl report`, `pbrl compare`).
//!
//! - [`report`]: `results.md` and `results.csv`: the paper's mean ± sample std, the median
//!   and the slope against ε with their intervals, the tests with Holm's adjustment
//!   ([`family`]), controls, methods, provenance.
//! - [`figures`]: the paper's figures 1, 3–9, the methods and comparison figures.
//! - [`robustness`]: which methods keep their clean-label return under each kind of label
//!   error (`pbrl robustness`).
//! - [`stats`]: the statistics, each with the coverage it has at a study's few seeds.

pub mod family;
pub mod figures;
pub mod labels;
pub mod report;
pub mod robustness;
pub mod stats;
