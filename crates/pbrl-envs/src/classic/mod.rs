//! Gymnasium's classic-control tasks, ported line by line from `gymnasium/envs/classic_control`
//! (gymnasium 1.4.0). Floating-point operations keep Python's evaluation order so that results
//! are bit-identical; the parity tests replay Gymnasium's own trajectories.

pub mod acrobot;
pub mod cartpole;

pub use acrobot::Acrobot;
pub use cartpole::CartPole;
