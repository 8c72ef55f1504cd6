//! `Pendulum-v1` (gymnasium/envs/classic_control/pendulum.py).

use super::{py_sq, py_sq32};
use crate::env::{Env, Info, Step};
use crate::np_random::{self, NpRandom};
use crate::spaces::{Action, BoxSpace, DType, Space};
use std::f64::consts::PI;

const MAX_SPEED: f64 = 8.0;
const MAX_TORQUE: f32 = 2.0;
const DT: f64 = 0.05;
/// `3 * g / (2 * l)` with Gymnasium's defaults g = 10, l = 1 (evaluated as Python does).
const GRAVITY_TERM: f64 = 3.0 * 10.0 / (2.0 * 1.0);
/// `3.0 / (m * l**2)` with m = l = 1: a Python float, which multiplies the float32 torque in
/// float32 (NumPy 2's rule for Python scalars).
const TORQUE_TERM: f32 = 3.0;
/// Reset draws θ from U(−π, π) and θ̇ from U(−1, 1) (`DEFAULT_X`, `DEFAULT_Y`).
const DEFAULT_X: f64 = PI;
const DEFAULT_Y: f64 = 1.0;

/// `((x + π) % (2π)) − π` with NumPy's floored modulo (`npy_divmod`): the remainder takes the
/// divisor's sign, and a zero remainder is +0.
fn angle_normalize(x: f64) -> f64 {
    let b = 2.0 * PI;
    let mut m = (x + PI) % b;
    if m != 0.0 {
        if m < 0.0 {
            m += b;
        }
    } else {
        m = 0.0;
    }
    m - PI
}

/// The inverted pendulum swing-up: a torque in [−2, 2] on a pole that starts at a random angle;
/// reward −(θ² + 0.1 θ̇² + 0.001 u²) with θ normalised to [−π, π); it never terminates
/// (Gymnasium's 200-step time limit ends it).
///
/// The torque is taken as float32, as Gymnasium receives it from a float32 policy: its clip,
/// its square in the cost and its term in the dynamics are float32 operations there, and here.
#[derive(Debug, Clone)]
pub struct Pendulum {
    /// θ, θ̇ (float64, as Gymnasium's `state`).
    state: [f64; 2],
    rng: Option<NpRandom>,
    observation_space: Space,
    action_space: Space,
}

impl Default for Pendulum {
    fn default() -> Self {
        Self::new()
    }
}

impl Pendulum {
    pub fn new() -> Self {
        let high = vec![1.0, 1.0, MAX_SPEED];
        let low = high.iter().map(|h| -h).collect();
        let torque = f64::from(MAX_TORQUE);
        Pendulum {
            state: [0.0; 2],
            rng: None,
            observation_space: Space::Box(BoxSpace::new(low, high, DType::Float32)),
            action_space: Space::Box(BoxSpace::new(vec![-torque], vec![torque], DType::Float32)),
        }
    }

    /// `[cos θ, sin θ, θ̇]` as float32.
    fn obs(&self) -> Vec<f64> {
        let [th, thdot] = self.state;
        [th.cos(), th.sin(), thdot]
            .iter()
            .map(|&v| f64::from(v as f32))
            .collect()
    }
}

impl Env for Pendulum {
    fn id(&self) -> &str {
        "Pendulum-v1"
    }
    fn observation_space(&self) -> &Space {
        &self.observation_space
    }
    fn action_space(&self) -> &Space {
        &self.action_space
    }

    fn reset(&mut self, seed: Option<u64>) -> (Vec<f64>, Info) {
        let rng = np_random::for_reset(seed, self.rng.take());
        let rng = self.rng.insert(rng);
        // `uniform(low=-high, high=high)` with `high = [π, 1]`, element by element.
        let th = rng.uniform(-DEFAULT_X, DEFAULT_X);
        let thdot = rng.uniform(-DEFAULT_Y, DEFAULT_Y);
        self.state = [th, thdot];
        (self.obs(), Info::new())
    }

    fn step(&mut self, action: &Action) -> Step {
        let u = match action {
            Action::Continuous(a) if a.len() == 1 => a[0] as f32,
            other => {
                panic!("Pendulum-v1: action {other} does not have the action space's shape (1,)")
            }
        };
        let [th, thdot] = self.state;
        // `np.clip(u, -max_torque, max_torque)[0]`: float32; NaN stays NaN.
        let u = u.clamp(-MAX_TORQUE, MAX_TORQUE);
        let an = angle_normalize(th);
        // `angle_normalize(th) ** 2 + 0.1 * thdot**2 + 0.001 * (u**2)`: NumPy powers, the last
        // term in float32.
        let costs = py_sq(an) + 0.1 * py_sq(thdot) + f64::from(0.001_f32 * py_sq32(u));
        let newthdot = thdot + (GRAVITY_TERM * th.sin() + f64::from(TORQUE_TERM * u)) * DT;
        let newthdot = newthdot.clamp(-MAX_SPEED, MAX_SPEED);
        let newth = th + newthdot * DT;
        self.state = [newth, newthdot];
        Step {
            obs: self.obs(),
            reward: -costs,
            terminated: false,
            truncated: false,
            info: Info::new(),
        }
    }

    fn state_dim(&self) -> usize {
        2
    }
    fn state(&self) -> Vec<f64> {
        self.state.to_vec()
    }
    fn reset_to_state(&mut self, state: &[f64]) -> Vec<f64> {
        assert_eq!(state.len(), 2, "Pendulum-v1 state is (theta, theta_dot)");
        self.state = [state[0], state[1]];
        self.obs()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// NumPy: `(np.float64(-4.0) + np.pi) % (2 * np.pi) - np.pi` is 2.2831853071795862
    /// (a floored modulo: the remainder is positive), and a multiple of 2π maps to −π.
    #[test]
    fn angles_normalise_with_a_floored_modulo() {
        assert_eq!(angle_normalize(-4.0), (-4.0 + PI) + 2.0 * PI - PI);
        assert!((angle_normalize(-4.0) - 2.283_185_307_179_586).abs() < 1e-15);
        assert_eq!(angle_normalize(-PI), -PI);
        assert_eq!(angle_normalize(1.0), (1.0 + PI) - PI);
    }
}
