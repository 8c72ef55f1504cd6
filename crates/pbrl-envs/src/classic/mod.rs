//! Gymnasium's classic-control tasks, ported line by line from `gymnasium/envs/classic_control`
//! (gymnasium 1.4.0). Floating-point operations keep Python's evaluation order so that results
//! are bit-identical; the parity tests replay Gymnasium's own trajectories.

pub mod acrobot;
pub mod cartpole;
pub mod pendulum;

/// `x**2` on a NumPy float64, which NumPy evaluates as the C library's `pow(x, 2.0)`: that
/// differs from the correctly rounded `x * x` in the last bit for about 1 value in 1000, so
/// Gymnasium's trajectories need the call itself. `black_box` keeps LLVM from folding it into a
/// multiplication.
fn py_sq(x: f64) -> f64 {
    x.powf(std::hint::black_box(2.0))
}

/// `x**2` on a NumPy float32: the C library's `powf(x, 2.0f)`, which differs from `x * x` in
/// the last bit more often still (Pendulum-v1's torque cost).
fn py_sq32(x: f32) -> f32 {
    x.powf(std::hint::black_box(2.0))
}

pub use acrobot::Acrobot;
pub use cartpole::CartPole;
pub use pendulum::Pendulum;
