//! `LunarLander-v3` and `LunarLanderContinuous-v3` (gymnasium/envs/box2d/lunar_lander.py,
//! Gymnasium 1.4.0) on the Box2D 2.3 C++ core, ported line by line: Python's float64 arithmetic
//! in Python's order, Box2D's float32 where pybox2d hands values to it.
//!
//! Particles are not simulated: Gymnasium 1.4.0 creates them only when rendering ("particles are
//! just a decoration, with no impact on the physics"), and pbrl does not render. No render mode
//! means no particle bodies, as in `gym.make("LunarLander-v3")`.

use crate::box2d::{Body, BodyKind, BodyState, Material, RevoluteJoint, World};
use crate::env::{Env, Info, Step};
use crate::np_random::{self, NpRandom};
use crate::spaces::{Action, BoxSpace, DType, DiscreteSpace, Space};
use std::f64::consts::PI;
use thiserror::Error;

const FPS: f64 = 50.0;
pub(crate) const SCALE: f64 = 30.0;
const MAIN_ENGINE_POWER: f64 = 13.0;
const SIDE_ENGINE_POWER: f64 = 0.6;
const INITIAL_RANDOM: f64 = 1000.0;
const LANDER_POLY: [(f64, f64); 6] = [
    (-14.0, 17.0),
    (-17.0, 0.0),
    (-17.0, -10.0),
    (17.0, -10.0),
    (17.0, 0.0),
    (14.0, 17.0),
];
const LEG_AWAY: f64 = 20.0;
const LEG_DOWN: f64 = 18.0;
const LEG_W: f64 = 2.0;
const LEG_H: f64 = 8.0;
const LEG_SPRING_TORQUE: f64 = 40.0;
pub(crate) const SIDE_ENGINE_HEIGHT: f64 = 14.0;
pub(crate) const SIDE_ENGINE_AWAY: f64 = 12.0;
pub(crate) const MAIN_ENGINE_Y_LOCATION: f64 = 4.0;
const VIEWPORT_W: f64 = 600.0;
const VIEWPORT_H: f64 = 400.0;
const CHUNKS: usize = 11;

/// Body ids, in the order `reset` creates them.
const MOON: Body = Body(0);
const LANDER: Body = Body(1);
const LEGS: [Body; 2] = [Body(2), Body(3)];

/// The keyword arguments of `gym.make("LunarLander-v3", ...)` besides `continuous` (which the
/// id decides), with Gymnasium's defaults.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LunarLanderOptions {
    /// Must lie in (−12, 0).
    pub gravity: f64,
    pub enable_wind: bool,
    /// Gymnasium warns outside [0, 20]; so does pbrl (on stderr).
    pub wind_power: f64,
    /// Gymnasium warns outside [0, 2]; so does pbrl.
    pub turbulence_power: f64,
}

impl Default for LunarLanderOptions {
    fn default() -> Self {
        LunarLanderOptions {
            gravity: -10.0,
            enable_wind: false,
            wind_power: 15.0,
            turbulence_power: 1.5,
        }
    }
}

#[derive(Debug, Error, PartialEq)]
pub enum LunarLanderError {
    #[error("gravity (current value: {0}) must be between -12 and 0")]
    Gravity(f64),
}

/// The lander's world: the terrain drawn at reset, the lander with its two legs.
#[derive(Debug)]
pub struct LunarLander {
    continuous: bool,
    options: LunarLanderOptions,
    rng: Option<NpRandom>,
    world: Option<World>,
    /// `smooth_y`: the terrain's heights at the 11 chunk boundaries (kept to rebuild the world
    /// for `reset_to_state`).
    terrain: [f64; CHUNKS],
    helipad_y: f64,
    game_over: bool,
    ground_contact: [bool; 2],
    prev_shaping: Option<f64>,
    wind_idx: i64,
    torque_idx: i64,
    observation_space: Space,
    action_space: Space,
}

impl LunarLander {
    /// `gym.make("LunarLander-v3", continuous=continuous)` without its time limit.
    pub fn new(continuous: bool) -> Self {
        Self::with_options(continuous, LunarLanderOptions::default())
            .expect("the default options are valid")
    }

    pub fn with_options(
        continuous: bool,
        options: LunarLanderOptions,
    ) -> Result<Self, LunarLanderError> {
        if !(-12.0 < options.gravity && options.gravity < 0.0) {
            return Err(LunarLanderError::Gravity(options.gravity));
        }
        if !(0.0..=20.0).contains(&options.wind_power) {
            log::warn!(
                "wind_power value is recommended to be between 0.0 and 20.0, (current value: {})",
                options.wind_power
            );
        }
        if !(0.0..=2.0).contains(&options.turbulence_power) {
            log::warn!(
                "turbulence_power value is recommended to be between 0.0 and 2.0, (current value: {})",
                options.turbulence_power
            );
        }
        let high = vec![2.5, 2.5, 10.0, 10.0, 2.0 * PI, 10.0, 1.0, 1.0];
        let low = vec![-2.5, -2.5, -10.0, -10.0, -2.0 * PI, -10.0, -0.0, -0.0];
        let action_space = if continuous {
            Space::Box(BoxSpace::uniform(-1.0, 1.0, 2, DType::Float32))
        } else {
            Space::Discrete(DiscreteSpace::new(4))
        };
        Ok(LunarLander {
            continuous,
            options,
            rng: None,
            world: None,
            terrain: [0.0; CHUNKS],
            helipad_y: 0.0,
            game_over: false,
            ground_contact: [false; 2],
            prev_shaping: None,
            wind_idx: 0,
            torque_idx: 0,
            observation_space: Space::Box(BoxSpace::new(low, high, DType::Float32)),
            action_space,
        })
    }

    pub fn continuous(&self) -> bool {
        self.continuous
    }

    /// The terrain's corner points (x, y) in world units, left to right, and the helipad's
    /// x-extent and height: what a drawing of an episode needs beside the bodies' states.
    pub fn terrain(&self) -> (Vec<[f64; 2]>, [f64; 3]) {
        let points = (0..CHUNKS).map(|i| [chunk_x(i), self.terrain[i]]).collect();
        (
            points,
            [
                chunk_x(CHUNKS / 2 - 1),
                chunk_x(CHUNKS / 2 + 1),
                self.helipad_y,
            ],
        )
    }

    /// Creates the world: moon, lander (at `lander`, with `force` applied to its centre) and legs
    /// (at `legs`), as `reset` does. The bodies' velocities are set only when given.
    fn build(
        &mut self,
        lander: BodyState,
        legs: [BodyState; 2],
        force: Option<[f32; 2]>,
        set_velocities: bool,
    ) {
        let w = VIEWPORT_W / SCALE;
        let mut world = World::new([0.0, self.options.gravity as f32]);
        let moon = world.create_body(BodyKind::Static, [0.0, 0.0], 0.0);
        world.add_edge(moon, [0.0, 0.0], [w as f32, 0.0], Material::default());
        let ground = Material {
            density: 0.0,
            friction: 0.1,
            ..Material::default()
        };
        for i in 0..CHUNKS - 1 {
            let p1 = [chunk_x(i) as f32, self.terrain[i] as f32];
            let p2 = [chunk_x(i + 1) as f32, self.terrain[i + 1] as f32];
            world.add_edge(moon, p1, p2, ground);
        }
        let body = world.create_body(BodyKind::Dynamic, [lander[0], lander[1]], lander[2]);
        let poly: Vec<[f32; 2]> = LANDER_POLY
            .iter()
            .map(|&(x, y)| [(x / SCALE) as f32, (y / SCALE) as f32])
            .collect();
        world.add_polygon(
            body,
            &poly,
            Material {
                density: 5.0,
                friction: 0.1,
                restitution: 0.0,
                category_bits: 0x0010,
                mask_bits: 0x001,
            },
        );
        if let Some(f) = force {
            world.apply_force_to_center(body, f, true);
        }
        for (k, i) in [-1.0f64, 1.0].into_iter().enumerate() {
            let s = legs[k];
            let leg = world.create_body(BodyKind::Dynamic, [s[0], s[1]], s[2]);
            world.add_box(
                leg,
                (LEG_W / SCALE) as f32,
                (LEG_H / SCALE) as f32,
                Material {
                    density: 1.0,
                    restitution: 0.0,
                    category_bits: 0x0020,
                    mask_bits: 0x001,
                    ..Material::default()
                },
            );
            let (lower, upper) = if k == 0 {
                (0.9 - 0.5, 0.9)
            } else {
                (-0.9, -0.9 + 0.5)
            };
            world.add_revolute_joint(
                body,
                leg,
                RevoluteJoint {
                    local_anchor_a: [0.0, 0.0],
                    local_anchor_b: [(i * LEG_AWAY / SCALE) as f32, (LEG_DOWN / SCALE) as f32],
                    // pybox2d's revoluteJointDef: bodyB.angle − bodyA.angle at creation, the
                    // legs' ±0.05 at reset (kept for a rebuilt world, whatever its poses).
                    reference_angle: (f64::from((i * 0.05) as f32) - 0.0) as f32,
                    enable_motor: true,
                    enable_limit: true,
                    max_motor_torque: LEG_SPRING_TORQUE as f32,
                    motor_speed: (0.3 * i) as f32,
                    lower_angle: lower as f32,
                    upper_angle: upper as f32,
                },
            );
        }
        if set_velocities {
            world.set_state(LANDER, &lander);
            world.set_state(LEGS[0], &legs[0]);
            world.set_state(LEGS[1], &legs[1]);
        }
        debug_assert_eq!((moon, body), (MOON, LANDER));
        self.world = Some(world);
        self.game_over = false;
        self.ground_contact = [false; 2];
    }

    fn world(&mut self) -> &mut World {
        self.world
            .as_mut()
            .expect("LunarLander: step() before reset() (\"You forgot to call reset()\")")
    }

    /// The observation of the current state (float64, before the float32 cast).
    fn observe(&self) -> [f64; 8] {
        let world = self.world.as_ref().expect("reset() first");
        let s = world.state(LANDER);
        let (x, y, angle) = (f64::from(s[0]), f64::from(s[1]), f64::from(s[2]));
        let (vx, vy, w) = (f64::from(s[3]), f64::from(s[4]), f64::from(s[5]));
        [
            (x - VIEWPORT_W / SCALE / 2.0) / (VIEWPORT_W / SCALE / 2.0),
            (y - (self.helipad_y + LEG_DOWN / SCALE)) / (VIEWPORT_H / SCALE / 2.0),
            vx * (VIEWPORT_W / SCALE / 2.0) / FPS,
            vy * (VIEWPORT_H / SCALE / 2.0) / FPS,
            angle,
            20.0 * w / FPS,
            if self.ground_contact[0] { 1.0 } else { 0.0 },
            if self.ground_contact[1] { 1.0 } else { 0.0 },
        ]
    }

    /// The engines' throttles and directions for an action, as Gymnasium reads them:
    /// (main engine fires, m_power, side engine fires, direction, s_power).
    fn throttles(&self, action: &Action) -> (bool, f64, bool, f64, f64) {
        match throttles(self.continuous, action) {
            Some(t) => t,
            None => panic!(
                "{}: action {action} is not in the action space {}",
                self.id(),
                self.action_space
            ),
        }
    }
}

/// The engines' throttles and directions for `action` of LunarLander (`continuous`: of
/// LunarLanderContinuous), as Gymnasium reads them: (main engine fires, m_power, side engine
/// fires, direction, s_power); `None` for an action outside the action space. The labelling
/// page draws the engines' flames from it.
pub fn throttles(continuous: bool, action: &Action) -> Option<(bool, f64, bool, f64, f64)> {
    Some(match (continuous, action) {
        (true, Action::Continuous(a)) if a.len() == 2 => {
            // `np.clip(action, -1, +1).astype(np.float64)`.
            let a0 = a[0].clamp(-1.0, 1.0);
            let a1 = a[1].clamp(-1.0, 1.0);
            let main = a0 > 0.0;
            let m_power = if main {
                (a0.clamp(0.0, 1.0) + 1.0) * 0.5
            } else {
                0.0
            };
            let side = a1.abs() > 0.5;
            let (direction, s_power) = if side {
                (np_sign(a1), a1.abs().clamp(0.5, 1.0))
            } else {
                (0.0, 0.0)
            };
            (main, m_power, side, direction, s_power)
        }
        (false, Action::Discrete(a)) if (0..4).contains(a) => {
            let main = *a == 2;
            let side = *a == 1 || *a == 3;
            (
                main,
                if main { 1.0 } else { 0.0 },
                side,
                (*a - 2) as f64,
                if side { 1.0 } else { 0.0 },
            )
        }
        _ => return None,
    })
}

/// Gymnasium's shaping of a state: distance, speed and tilt cost, leg contacts pay (float64, in
/// Python's order).
fn shaping(state: &[f64; 8]) -> f64 {
    -100.0 * (state[0] * state[0] + state[1] * state[1]).sqrt()
        - 100.0 * (state[2] * state[2] + state[3] * state[3]).sqrt()
        - 100.0 * state[4].abs()
        + 10.0 * state[6]
        + 10.0 * state[7]
}

/// `np.array(state, dtype=np.float32)`, carried as float64.
fn float32(state: &[f64; 8]) -> Vec<f64> {
    state.iter().map(|&v| f64::from(v as f32)).collect()
}

/// The world's width and height (the viewport in world units).
pub(crate) fn world_size() -> (f64, f64) {
    (VIEWPORT_W / SCALE, VIEWPORT_H / SCALE)
}

/// The hull's polygon in the lander's frame, world units.
pub(crate) fn hull() -> Vec<(f64, f64)> {
    LANDER_POLY
        .iter()
        .map(|&(x, y)| (x / SCALE, y / SCALE))
        .collect()
}

/// A leg box's half-extents, world units (Box2D's `SetAsBox` takes half-extents).
pub(crate) fn leg_half_extents() -> (f64, f64) {
    (LEG_W / SCALE, LEG_H / SCALE)
}

/// `chunk_x[i] = W / (CHUNKS - 1) * i`.
fn chunk_x(i: usize) -> f64 {
    VIEWPORT_W / SCALE / (CHUNKS - 1) as f64 * i as f64
}

/// `np.sign` on a float64: −1, 0 or 1 (NaN stays NaN; never reached, |x| > 0.5 here).
fn np_sign(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        x
    }
}

/// `tanh(sin(0.02 k) + sin(π 0.01 k))`: the wind's and the turbulence's non-periodic profile.
fn wind_profile(k: i64) -> f64 {
    let k = k as f64;
    ((0.02 * k).sin() + (PI * 0.01 * k).sin()).tanh()
}

impl Env for LunarLander {
    fn id(&self) -> &str {
        if self.continuous {
            "LunarLanderContinuous-v3"
        } else {
            "LunarLander-v3"
        }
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
        let h = VIEWPORT_H / SCALE;
        let mut height = rng.uniform_n(0.0, h / 2.0, CHUNKS + 1);
        self.helipad_y = h / 4.0;
        height[CHUNKS / 2 - 2..=CHUNKS / 2 + 2].fill(self.helipad_y);
        for i in 0..CHUNKS {
            // height[i - 1] at i = 0 is Python's height[-1], the last.
            let prev = height[(i + CHUNKS) % (CHUNKS + 1)];
            self.terrain[i] = 0.33 * (prev + height[i] + height[i + 1]);
        }
        let force = [
            rng.uniform(-INITIAL_RANDOM, INITIAL_RANDOM) as f32,
            rng.uniform(-INITIAL_RANDOM, INITIAL_RANDOM) as f32,
        ];
        if self.options.enable_wind {
            self.wind_idx = rng.integers(-9999, 9999);
            self.torque_idx = rng.integers(-9999, 9999);
        }
        let initial_y = VIEWPORT_H / SCALE;
        let initial_x = VIEWPORT_W / SCALE / 2.0;
        let lander = [initial_x as f32, initial_y as f32, 0.0, 0.0, 0.0, 0.0];
        let leg = |i: f64| {
            [
                (initial_x - i * LEG_AWAY / SCALE) as f32,
                initial_y as f32,
                (i * 0.05) as f32,
                0.0,
                0.0,
                0.0,
            ]
        };
        self.build(lander, [leg(-1.0), leg(1.0)], Some(force), false);
        self.prev_shaping = None;
        let noop = if self.continuous {
            Action::Continuous(vec![0.0, 0.0])
        } else {
            Action::Discrete(0)
        };
        (self.step(&noop).obs, Info::new())
    }

    fn step(&mut self, action: &Action) -> Step {
        let (main, m_power, side, direction, s_power) = self.throttles(action);
        let contact = self.ground_contact[0] || self.ground_contact[1];
        if self.options.enable_wind && !contact {
            let wind_mag = wind_profile(self.wind_idx) * self.options.wind_power;
            self.wind_idx += 1;
            self.world()
                .apply_force_to_center(LANDER, [wind_mag as f32, 0.0], true);
            let torque_mag = wind_profile(self.torque_idx) * self.options.turbulence_power;
            self.torque_idx += 1;
            self.world().apply_torque(LANDER, torque_mag as f32, true);
        }
        let s = self.world().state(LANDER);
        let angle = f64::from(s[2]);
        let tip = (angle.sin(), angle.cos());
        let side_dir = (-tip.1, tip.0);
        let rng = self.rng.as_mut().expect("reset() first");
        let dispersion = [
            rng.uniform(-1.0, 1.0) / SCALE,
            rng.uniform(-1.0, 1.0) / SCALE,
        ];
        let pos = (f64::from(s[0]), f64::from(s[1]));
        if main {
            let reach = MAIN_ENGINE_Y_LOCATION / SCALE + 2.0 * dispersion[0];
            let ox = tip.0 * reach + side_dir.0 * dispersion[1];
            let oy = -tip.1 * reach - side_dir.1 * dispersion[1];
            let impulse_pos = [(pos.0 + ox) as f32, (pos.1 + oy) as f32];
            let impulse = [
                (-ox * MAIN_ENGINE_POWER * m_power) as f32,
                (-oy * MAIN_ENGINE_POWER * m_power) as f32,
            ];
            self.world()
                .apply_linear_impulse(LANDER, impulse, impulse_pos, true);
        }
        if side {
            let lever = 3.0 * dispersion[1] + direction * SIDE_ENGINE_AWAY / SCALE;
            let ox = tip.0 * dispersion[0] + side_dir.0 * lever;
            let oy = -tip.1 * dispersion[0] - side_dir.1 * lever;
            // Gymnasium's 17 (presumably meant as SIDE_ENGINE_HEIGHT, which is 14) is kept.
            let impulse_pos = [
                (pos.0 + ox - tip.0 * 17.0 / SCALE) as f32,
                (pos.1 + oy + tip.1 * SIDE_ENGINE_HEIGHT / SCALE) as f32,
            ];
            let impulse = [
                (-ox * SIDE_ENGINE_POWER * s_power) as f32,
                (-oy * SIDE_ENGINE_POWER * s_power) as f32,
            ];
            self.world()
                .apply_linear_impulse(LANDER, impulse, impulse_pos, true);
        }
        let events = self.world().step((1.0 / FPS) as f32, 6 * 30, 2 * 30);
        // The ContactDetector's callbacks, replayed in Box2D's order.
        for e in events {
            let touches = |b: Body| e.a == b || e.b == b;
            if e.begin && touches(LANDER) {
                self.game_over = true;
            }
            for (i, leg) in LEGS.into_iter().enumerate() {
                if touches(leg) {
                    self.ground_contact[i] = e.begin;
                }
            }
        }
        let state = self.observe();
        let shaping = shaping(&state);
        let mut reward = match self.prev_shaping {
            Some(prev) => shaping - prev,
            None => 0.0,
        };
        self.prev_shaping = Some(shaping);
        reward -= m_power * 0.30;
        reward -= s_power * 0.03;
        let mut terminated = false;
        if self.game_over || state[0].abs() >= 1.0 {
            terminated = true;
            reward = -100.0;
        }
        if !self.world().is_awake(LANDER) {
            terminated = true;
            reward = 100.0;
        }
        Step {
            obs: float32(&state),
            reward,
            terminated,
            truncated: false,
            info: Info::new(),
        }
    }

    /// The lander's and then each leg's x, y, angle, vx, vy and angular velocity (18 values).
    fn state_dim(&self) -> usize {
        18
    }

    fn state(&self) -> Vec<f64> {
        let world = self.world.as_ref().expect("reset() first");
        [LANDER, LEGS[0], LEGS[1]]
            .into_iter()
            .flat_map(|b| world.state(b))
            .map(f64::from)
            .collect()
    }

    /// Rebuilds the world on the current terrain with the three bodies at `state` (a fresh world:
    /// no contact carried over, the legs' contacts found by the next step) and returns the
    /// observation; the next reward is the change in shaping from it.
    fn reset_to_state(&mut self, state: &[f64]) -> Vec<f64> {
        assert_eq!(
            state.len(),
            18,
            "{} state is 3 bodies × (x, y, angle, vx, vy, ω)",
            self.id()
        );
        assert!(self.world.is_some(), "reset() before reset_to_state()");
        let body = |k: usize| -> BodyState { std::array::from_fn(|j| state[6 * k + j] as f32) };
        self.build(body(0), [body(1), body(2)], None, true);
        let obs = self.observe();
        self.prev_shaping = Some(shaping(&obs));
        float32(&obs)
    }
}
