//! `CartPole-v1` (gymnasium/envs/classic_control/cartpole.py).

use crate::env::{Env, Info, Step};
use crate::np_random::{self, NpRandom};
use crate::spaces::{Action, BoxSpace, DType, DiscreteSpace, Space};

const GRAVITY: f64 = 9.8;
const MASSCART: f64 = 1.0;
const MASSPOLE: f64 = 0.1;
const TOTAL_MASS: f64 = MASSPOLE + MASSCART;
/// Half the pole's length.
const LENGTH: f64 = 0.5;
const POLEMASS_LENGTH: f64 = MASSPOLE * LENGTH;
const FORCE_MAG: f64 = 10.0;
/// Seconds between state updates (explicit Euler).
const TAU: f64 = 0.02;
const THETA_THRESHOLD_RADIANS: f64 = 12.0 * 2.0 * std::f64::consts::PI / 360.0;
const X_THRESHOLD: f64 = 2.4;

/// The cart-pole of Barto, Sutton and Anderson: push left (0) or right (1); +1 per step, the
/// terminating step included; terminates when |x| > 2.4 or |θ| > 12°.
#[derive(Debug, Clone)]
pub struct CartPole {
    state: [f64; 4],
    rng: Option<NpRandom>,
    steps_beyond_terminated: Option<usize>,
    observation_space: Space,
    action_space: Space,
}

impl Default for CartPole {
    fn default() -> Self {
        Self::new()
    }
}

impl CartPole {
    /// The pole's full length (Gymnasium draws `2 · length`).
    pub const POLE_LENGTH: f64 = 2.0 * LENGTH;

    pub fn new() -> Self {
        let high = vec![
            X_THRESHOLD * 2.0,
            f64::INFINITY,
            THETA_THRESHOLD_RADIANS * 2.0,
            f64::INFINITY,
        ];
        let low = high.iter().map(|h| -h).collect();
        CartPole {
            state: [0.0; 4],
            rng: None,
            steps_beyond_terminated: None,
            observation_space: Space::Box(BoxSpace::new(low, high, DType::Float32)),
            action_space: Space::Discrete(DiscreteSpace::new(2)),
        }
    }

    fn obs(&self) -> Vec<f64> {
        self.state.iter().map(|&v| v as f32 as f64).collect()
    }
}

impl Env for CartPole {
    fn id(&self) -> &str {
        "CartPole-v1"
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
        let s = rng.uniform_n(-0.05, 0.05, 4);
        self.state = [s[0], s[1], s[2], s[3]];
        self.steps_beyond_terminated = None;
        (self.obs(), Info::new())
    }

    fn step(&mut self, action: &Action) -> Step {
        let action = match action {
            Action::Discrete(a @ 0..=1) => *a,
            other => panic!("CartPole-v1: action {other} is not in Discrete(2)"),
        };
        let [x, x_dot, theta, theta_dot] = self.state;
        let force = if action == 1 { FORCE_MAG } else { -FORCE_MAG };
        let costheta = theta.cos();
        let sintheta = theta.sin();
        let temp = (force + POLEMASS_LENGTH * (theta_dot * theta_dot) * sintheta) / TOTAL_MASS;
        let thetaacc = (GRAVITY * sintheta - costheta * temp)
            / (LENGTH * (4.0 / 3.0 - MASSPOLE * (costheta * costheta) / TOTAL_MASS));
        let xacc = temp - POLEMASS_LENGTH * thetaacc * costheta / TOTAL_MASS;
        // kinematics_integrator == "euler"
        let x = x + TAU * x_dot;
        let x_dot = x_dot + TAU * xacc;
        let theta = theta + TAU * theta_dot;
        let theta_dot = theta_dot + TAU * thetaacc;
        self.state = [x, x_dot, theta, theta_dot];

        // Gymnasium's comparisons, kept as written: a NaN state does not terminate, while
        // `!(-t..=t).contains(&x)` would.
        #[allow(clippy::manual_range_contains)]
        let terminated = x < -X_THRESHOLD
            || x > X_THRESHOLD
            || theta < -THETA_THRESHOLD_RADIANS
            || theta > THETA_THRESHOLD_RADIANS;
        let reward = if !terminated {
            1.0
        } else if let Some(n) = self.steps_beyond_terminated.as_mut() {
            // Stepping past the end is undefined in Gymnasium; it pays 0 from here on.
            *n += 1;
            0.0
        } else {
            self.steps_beyond_terminated = Some(0);
            1.0
        };
        Step {
            obs: self.obs(),
            reward,
            terminated,
            truncated: false,
            info: Info::new(),
        }
    }

    fn state_dim(&self) -> usize {
        4
    }
    fn state(&self) -> Vec<f64> {
        self.state.to_vec()
    }
    fn reset_to_state(&mut self, state: &[f64]) -> Vec<f64> {
        assert_eq!(
            state.len(),
            4,
            "CartPole-v1 state is (x, x_dot, theta, theta_dot)"
        );
        self.state = [state[0], state[1], state[2], state[3]];
        self.steps_beyond_terminated = None;
        self.obs()
    }
}
