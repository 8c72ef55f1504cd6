//! Gymnasium-faithful environments for the pbrl study.
//!
//! - [`Env`]: Gymnasium's `reset(seed) -> (obs, info)` / `step(action) -> Step` contract.
//! - [`spaces`]: `Box` and `Discrete` spaces with seeded sampling.
//! - [`classic`]: `CartPole-v1`, `Acrobot-v1` and `Pendulum-v1`, bit-identical to Gymnasium 1.4.0.
//! - [`mujoco`]: `InvertedPendulum-v4`, `HalfCheetah-v4`, `Swimmer-v4` and `Reacher-v4` on
//!   MuJoCo 3.17.0.
//! - [`lunar_lander`]: `LunarLander-v3` and `LunarLanderContinuous-v3` on the Box2D 2.3 C++ core
//!   ([`box2d`], compiled from the pinned `box2d-py` 2.3.8 source).
//! - [`registry`]: `make("CartPole-v1")` with the registered time limit.
//! - [`render`]: drawings of states as shapes, for the labelling page.
//! - [`vector`]: Gymnasium 0.29 `SyncVectorEnv` (same-step autoreset) and a one-episode batch.
//! - [`wrappers`]: Gymnasium's ClipAction, NormalizeObservation, NormalizeReward, clipping.
//! - [`np_random`]: NumPy's seeded generator, which Gymnasium's resets draw from.
//!
//! This crate knows nothing of Burn or of learning.

pub mod box2d;
pub mod classic;
pub mod env;
pub mod lunar_lander;
pub mod mujoco;
pub mod np_random;
pub mod registry;
pub mod render;
pub mod spaces;
pub mod time_limit;
pub mod vector;
pub mod wrappers;

pub use env::{Env, Info, Step};
pub use registry::{EnvSpec, MakeError, MakeOptions, make, make_with};
pub use spaces::{Action, BoxSpace, DType, DiscreteSpace, Space};
pub use time_limit::TimeLimit;
pub use vector::{EpisodeBatch, SyncVectorEnv, VecStep};
