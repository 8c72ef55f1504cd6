//! The learners Algorithm 1 ([`crate::cell`]) can train: each implements
//! [`crate::cell_learner::CellLearner`] over its crate, and [`of`] picks one from a cell's
//! configuration. A new learner adds its module here and one arm to [`of`].
//!
//! - [`ppo`]: PPO, the paper's learner (`pbrl-ppo`).
//! - [`sac`]: SAC, the paper's appendix E (`pbrl-sac`).

pub mod ppo;
pub mod sac;

use crate::cell_learner::{Carry, CellLearner};
use crate::config::CellSpec;
use crate::streams::CellStreams;
use anyhow::Result;

/// The learner of the cell `spec`: SAC when it has a `[sac]` table, PPO otherwise. `carry` is
/// what the previous cell of its seed group left (§6.6).
pub fn of<'a>(
    spec: &'a CellSpec,
    carry: Option<&Carry>,
    streams: &'a CellStreams,
    device: &burn::tensor::Device,
) -> Result<Box<dyn CellLearner + 'a>> {
    Ok(match &spec.sac {
        Some(cell) => {
            anyhow::ensure!(
                carry.is_none(),
                "an appendix-E (SAC) cell continues no other cell's training environment"
            );
            Box::new(sac::SacLearner::new(spec, cell, streams, device)?)
        }
        None => Box::new(ppo::PpoLearner::new(spec, carry, streams, device)?),
    })
}
