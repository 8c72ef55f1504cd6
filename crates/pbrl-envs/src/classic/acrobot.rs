//! `Acrobot-v1` (gymnasium/envs/classic_control/acrobot.py), with the book's dynamics.

use super::py_sq;
use crate::env::{Env, Info, Step};
use crate::np_random::{self, NpRandom};
use crate::spaces::{Action, BoxSpace, DType, DiscreteSpace, Space};
use std::f64::consts::PI;

/// Integration time step [s].
const DT: f64 = 0.2;
const LINK_LENGTH_1: f64 = 1.0;
const LINK_MASS_1: f64 = 1.0;
const LINK_MASS_2: f64 = 1.0;
const LINK_COM_POS_1: f64 = 0.5;
const LINK_COM_POS_2: f64 = 0.5;
const LINK_MOI: f64 = 1.0;
const MAX_VEL_1: f64 = 4.0 * PI;
const MAX_VEL_2: f64 = 9.0 * PI;
const AVAIL_TORQUE: [f64; 3] = [-1.0, 0.0, 1.0];
const G: f64 = 9.8;

/// Two links, torque (−1, 0, +1) on the joint between them; −1 per step, 0 on the step that
/// reaches the goal height (−cos θ1 − cos(θ1 + θ2) > 1).
#[derive(Debug, Clone)]
pub struct Acrobot {
    /// θ1, θ2, θ̇1, θ̇2.
    state: [f64; 4],
    rng: Option<NpRandom>,
    observation_space: Space,
    action_space: Space,
}

impl Default for Acrobot {
    fn default() -> Self {
        Self::new()
    }
}

/// `_dsdt`: time derivative of (θ1, θ2, θ̇1, θ̇2) under torque `a`, in Python's operation order.
fn dsdt(s: [f64; 4], a: f64) -> [f64; 4] {
    let (m1, m2, l1, lc1, lc2, i1, i2) = (
        LINK_MASS_1,
        LINK_MASS_2,
        LINK_LENGTH_1,
        LINK_COM_POS_1,
        LINK_COM_POS_2,
        LINK_MOI,
        LINK_MOI,
    );
    let [theta1, theta2, dtheta1, dtheta2] = s;
    let d1 =
        m1 * (lc1 * lc1) + m2 * (l1 * l1 + lc2 * lc2 + 2.0 * l1 * lc2 * theta2.cos()) + i1 + i2;
    let d2 = m2 * (lc2 * lc2 + l1 * lc2 * theta2.cos()) + i2;
    let phi2 = m2 * lc2 * G * (theta1 + theta2 - PI / 2.0).cos();
    let phi1 = -m2 * l1 * lc2 * py_sq(dtheta2) * theta2.sin()
        - 2.0 * m2 * l1 * lc2 * dtheta2 * dtheta1 * theta2.sin()
        + (m1 * lc1 + m2 * l1) * G * (theta1 - PI / 2.0).cos()
        + phi2;
    // book_or_nips == "book"
    let ddtheta2 = (a + d2 / d1 * phi1 - m2 * l1 * lc2 * py_sq(dtheta1) * theta2.sin() - phi2)
        / (m2 * (lc2 * lc2) + i2 - py_sq(d2) / d1);
    let ddtheta1 = -(d2 * ddtheta2 + phi1) / d1;
    [dtheta1, dtheta2, ddtheta1, ddtheta2]
}

/// `rk4(_dsdt, s_augmented, [0, dt])`: one classical Runge–Kutta step (the torque component of
/// the augmented state has zero derivative, so it is carried as a constant).
fn rk4(y0: [f64; 4], a: f64, dt: f64) -> [f64; 4] {
    let dt2 = dt / 2.0;
    let add = |y: [f64; 4], h: f64, k: [f64; 4]| std::array::from_fn(|i| y[i] + h * k[i]);
    let k1 = dsdt(y0, a);
    let k2 = dsdt(add(y0, dt2, k1), a);
    let k3 = dsdt(add(y0, dt2, k2), a);
    let k4 = dsdt(add(y0, dt, k3), a);
    std::array::from_fn(|i| y0[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
}

/// `wrap(x, m, M)`: shifts `x` by whole periods into [m, M].
fn wrap(mut x: f64, m: f64, big_m: f64) -> f64 {
    let diff = big_m - m;
    while x > big_m {
        x -= diff;
    }
    while x < m {
        x += diff;
    }
    x
}

/// `bound(x, m, M)` = Python's `min(max(x, m), M)`.
fn bound(x: f64, m: f64, big_m: f64) -> f64 {
    let lo = if m > x { m } else { x };
    if big_m < lo { big_m } else { lo }
}

impl Acrobot {
    /// Both links' length.
    pub const LINK_LENGTH: f64 = LINK_LENGTH_1;

    pub fn new() -> Self {
        let high = vec![1.0, 1.0, 1.0, 1.0, MAX_VEL_1, MAX_VEL_2];
        let low = high.iter().map(|h| -h).collect();
        Acrobot {
            state: [0.0; 4],
            rng: None,
            observation_space: Space::Box(BoxSpace::new(low, high, DType::Float32)),
            action_space: Space::Discrete(DiscreteSpace::new(3)),
        }
    }

    fn obs(&self) -> Vec<f64> {
        let s = self.state;
        [s[0].cos(), s[0].sin(), s[1].cos(), s[1].sin(), s[2], s[3]]
            .iter()
            .map(|&v| v as f32 as f64)
            .collect()
    }

    fn terminal(&self) -> bool {
        let s = self.state;
        -s[0].cos() - (s[1] + s[0]).cos() > 1.0
    }
}

impl Env for Acrobot {
    fn id(&self) -> &str {
        "Acrobot-v1"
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
        // Gymnasium draws in float64 and stores the start state as float32.
        let s = rng.uniform_n(-0.1, 0.1, 4);
        self.state = std::array::from_fn(|i| s[i] as f32 as f64);
        (self.obs(), Info::new())
    }

    fn step(&mut self, action: &Action) -> Step {
        let torque = match action {
            Action::Discrete(a @ 0..=2) => AVAIL_TORQUE[*a as usize],
            other => panic!("Acrobot-v1: action {other} is not in Discrete(3)"),
        };
        let mut ns = rk4(self.state, torque, DT);
        ns[0] = wrap(ns[0], -PI, PI);
        ns[1] = wrap(ns[1], -PI, PI);
        ns[2] = bound(ns[2], -MAX_VEL_1, MAX_VEL_1);
        ns[3] = bound(ns[3], -MAX_VEL_2, MAX_VEL_2);
        self.state = ns;
        let terminated = self.terminal();
        Step {
            obs: self.obs(),
            reward: if terminated { 0.0 } else { -1.0 },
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
            "Acrobot-v1 state is (theta1, theta2, dtheta1, dtheta2)"
        );
        self.state = [state[0], state[1], state[2], state[3]];
        self.obs()
    }
}
