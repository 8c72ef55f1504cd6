//! Drawings of environment states, for the labelling page (`pbrl label`): each state becomes a
//! [`Frame`] of filled polygons, lines and discs in world coordinates, with the box of the world
//! to show, which the page's canvas draws as it is. Written here by hand because Gymnasium's
//! renderers are pygame (classic control, Box2D) and MuJoCo's is OpenGL, none of which a page
//! without external assets can run; the drawings follow Gymnasium's sizes and colours where it
//! has a drawing.
//!
//! A [`Renderer`] draws from a state as [`Env::state`] returns it (CartPole x, ẋ, θ, θ̇;
//! Acrobot θ1, θ2, …; Pendulum θ, θ̇; LunarLander the three bodies' poses; MuJoCo qpos ⊕ qvel,
//! whose geoms it places through MuJoCo's own forward kinematics), so a segment needs to
//! record nothing but its states.

use crate::classic::{Acrobot, CartPole};
use crate::env::Env;
use crate::lunar_lander::{self, LunarLander};
use crate::mujoco::{GeomKind, GeomPose, MujocoEnv, MujocoTask};
use crate::spaces::Action;
use serde::{Deserialize, Serialize};

/// Every task a [`Renderer`] draws.
pub const DRAWN: [&str; 9] = [
    "CartPole-v1",
    "Acrobot-v1",
    "Pendulum-v1",
    "LunarLander-v3",
    "LunarLanderContinuous-v3",
    "InvertedPendulum-v4",
    "HalfCheetah-v4",
    "Swimmer-v4",
    "Reacher-v4",
];

/// One drawing primitive, in world coordinates; colours as `#rrggbb`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "k", rename_all = "lowercase")]
pub enum Shape {
    /// A filled polygon.
    Poly { p: Vec<[f32; 2]>, c: String },
    /// A polyline of width `w` (world units), round caps.
    Line { p: Vec<[f32; 2]>, w: f32, c: String },
    /// A filled disc.
    Disc { p: [f32; 2], r: f32, c: String },
}

/// One state drawn: the world box to show (`[x0, x1, y0, y1]`, y up), the background colour
/// and the shapes in drawing order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Frame {
    pub view: [f32; 4],
    pub bg: String,
    pub shapes: Vec<Shape>,
}

fn rgb(r: u8, g: u8, b: u8) -> String {
    format!("#{r:02x}{g:02x}{b:02x}")
}

fn pt(x: f64, y: f64) -> [f32; 2] {
    [x as f32, y as f32]
}

/// Which plane a MuJoCo model is drawn in: side view (x, z) or top view (x, y).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Plane {
    Side,
    Top,
}

enum Kind {
    CartPole,
    Acrobot,
    Pendulum,
    Lunar {
        terrain: Vec<[f64; 2]>,
        helipad: [f64; 3],
    },
    Mujoco(Box<MujocoEnv>, Plane),
}

/// Draws the states of one task (one episode's, for LunarLander: its terrain is the reset
/// seed's).
pub struct Renderer {
    id: String,
    kind: Kind,
}

impl std::fmt::Debug for Renderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Renderer").field("id", &self.id).finish()
    }
}

/// Why a task cannot be drawn.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error(
        "no drawing of {0} (pbrl draws CartPole, Acrobot, Pendulum, LunarLander and the MuJoCo tasks)"
    )]
    Unknown(String),
    #[error("{id}: a state of {got} values, where the task's has {want}")]
    State { id: String, got: usize, want: usize },
    #[error(transparent)]
    Mujoco(#[from] crate::mujoco::MujocoError),
}

impl Renderer {
    /// A renderer of `id`'s states; `reset_seed` is the episode's (LunarLander draws its
    /// terrain from it; the other tasks ignore it).
    pub fn new(id: &str, reset_seed: u64) -> Result<Self, RenderError> {
        let kind = match id {
            "CartPole-v1" => Kind::CartPole,
            "Acrobot-v1" => Kind::Acrobot,
            "Pendulum-v1" => Kind::Pendulum,
            "LunarLander-v3" | "LunarLanderContinuous-v3" => {
                let mut env = LunarLander::new(id == "LunarLanderContinuous-v3");
                env.reset(Some(reset_seed));
                let (terrain, helipad) = env.terrain();
                Kind::Lunar { terrain, helipad }
            }
            _ => {
                let task = [
                    MujocoTask::InvertedPendulum,
                    MujocoTask::HalfCheetah,
                    MujocoTask::Swimmer,
                    MujocoTask::Reacher,
                ]
                .into_iter()
                .find(|t| t.id() == id)
                .ok_or_else(|| RenderError::Unknown(id.to_string()))?;
                let plane = match task {
                    MujocoTask::Swimmer | MujocoTask::Reacher => Plane::Top,
                    _ => Plane::Side,
                };
                Kind::Mujoco(Box::new(MujocoEnv::new(task)?), plane)
            }
        };
        Ok(Renderer {
            id: id.to_string(),
            kind,
        })
    }

    /// How many values a state of the task has.
    pub fn state_dim(&self) -> usize {
        match &self.kind {
            Kind::CartPole | Kind::Acrobot => 4,
            Kind::Pendulum => 2,
            Kind::Lunar { .. } => 18,
            Kind::Mujoco(env, _) => env.state_dim(),
        }
    }

    /// The drawing of `state`.
    pub fn frame(&mut self, state: &[f64]) -> Result<Frame, RenderError> {
        self.frame_acting(state, None)
    }

    /// The drawing of `state` with `action` being taken from it: LunarLander's engines that
    /// fire are drawn as flames (the other tasks' drawings show no action). An action outside
    /// the task's action space is drawn as no action.
    pub fn frame_acting(
        &mut self,
        state: &[f64],
        action: Option<&Action>,
    ) -> Result<Frame, RenderError> {
        let want = self.state_dim();
        if state.len() != want {
            return Err(RenderError::State {
                id: self.id.clone(),
                got: state.len(),
                want,
            });
        }
        Ok(match &mut self.kind {
            Kind::CartPole => cartpole(state),
            Kind::Acrobot => acrobot(state),
            Kind::Pendulum => pendulum(state),
            Kind::Lunar { terrain, helipad } => {
                let mut f = lunar(state, terrain, *helipad);
                let continuous = self.id == "LunarLanderContinuous-v3";
                if let Some(t) = action.and_then(|a| lunar_lander::throttles(continuous, a)) {
                    // Under the hull and the legs, as Gymnasium's particles are.
                    let mut shapes = flames(&state[0..3], t);
                    shapes.append(&mut f.shapes);
                    f.shapes = shapes;
                }
                f
            }
            Kind::Mujoco(env, plane) => {
                env.reset_to_state(state);
                mujoco(env.task(), &env.geoms(), *plane)
            }
        })
    }
}

/// Gymnasium's CartPole drawing: a 600-pixel screen for 4.8 world units, cart 50 × 30, pole 10
/// wide and `2·length` long, the axle a quarter of the cart's height above its centre.
fn cartpole(s: &[f64]) -> Frame {
    let (x, theta) = (s[0], s[2]);
    let px = 4.8 / 600.0;
    let (cw, ch) = (25.0 * px, 15.0 * px);
    let axle = ch / 2.0;
    let tip = (
        x + theta.sin() * CartPole::POLE_LENGTH,
        axle + theta.cos() * CartPole::POLE_LENGTH,
    );
    Frame {
        view: [-2.4, 2.4, -0.6, 1.4],
        bg: rgb(255, 255, 255),
        shapes: vec![
            Shape::Line {
                p: vec![pt(-2.4, 0.0), pt(2.4, 0.0)],
                w: px as f32,
                c: rgb(0, 0, 0),
            },
            Shape::Poly {
                p: vec![
                    pt(x - cw, -ch),
                    pt(x + cw, -ch),
                    pt(x + cw, ch),
                    pt(x - cw, ch),
                ],
                c: rgb(0, 0, 0),
            },
            Shape::Line {
                p: vec![pt(x, axle), pt(tip.0, tip.1)],
                w: (10.0 * px) as f32,
                c: rgb(202, 152, 101),
            },
            Shape::Disc {
                p: pt(x, axle),
                r: (5.0 * px) as f32,
                c: rgb(129, 132, 203),
            },
        ],
    }
}

/// Gymnasium's Acrobot drawing: two unit links from the pivot, θ measured from hanging down,
/// the goal height (1 above the pivot) as a line.
fn acrobot(s: &[f64]) -> Frame {
    let (t1, t2) = (s[0], s[1]);
    let l = Acrobot::LINK_LENGTH;
    let p1 = (l * t1.sin(), -l * t1.cos());
    let p2 = (p1.0 + l * (t1 + t2).sin(), p1.1 - l * (t1 + t2).cos());
    let link = rgb(0, 204, 204);
    let joint = rgb(204, 204, 0);
    Frame {
        view: [-2.2, 2.2, -2.2, 2.2],
        bg: rgb(255, 255, 255),
        shapes: vec![
            Shape::Line {
                p: vec![pt(-2.2, 1.0), pt(2.2, 1.0)],
                w: 0.02,
                c: rgb(0, 0, 0),
            },
            Shape::Line {
                p: vec![pt(0.0, 0.0), pt(p1.0, p1.1)],
                w: 0.2,
                c: link.clone(),
            },
            Shape::Line {
                p: vec![pt(p1.0, p1.1), pt(p2.0, p2.1)],
                w: 0.2,
                c: link,
            },
            Shape::Disc {
                p: pt(0.0, 0.0),
                r: 0.1,
                c: joint.clone(),
            },
            Shape::Disc {
                p: pt(p1.0, p1.1),
                r: 0.1,
                c: joint,
            },
        ],
    }
}

/// Gymnasium's Pendulum drawing: a unit rod from the axle, θ = 0 upright.
fn pendulum(s: &[f64]) -> Frame {
    let theta = s[0];
    let tip = (-theta.sin(), theta.cos());
    Frame {
        view: [-2.2, 2.2, -2.2, 2.2],
        bg: rgb(255, 255, 255),
        shapes: vec![
            Shape::Line {
                p: vec![pt(0.0, 0.0), pt(tip.0, tip.1)],
                w: 0.2,
                c: rgb(204, 77, 77),
            },
            Shape::Disc {
                p: pt(tip.0, tip.1),
                r: 0.1,
                c: rgb(204, 77, 77),
            },
            Shape::Disc {
                p: pt(0.0, 0.0),
                r: 0.05,
                c: rgb(0, 0, 0),
            },
        ],
    }
}

/// Gymnasium's LunarLander drawing: the moon's surface under the terrain, the helipad's flags,
/// the lander's hull and its legs at their poses.
fn lunar(s: &[f64], terrain: &[[f64; 2]], helipad: [f64; 3]) -> Frame {
    let (w, h) = lunar_lander::world_size();
    let mut shapes = Vec::new();
    for pair in terrain.windows(2) {
        shapes.push(Shape::Poly {
            p: vec![
                pt(pair[0][0], pair[0][1]),
                pt(pair[1][0], pair[1][1]),
                pt(pair[1][0], 0.0),
                pt(pair[0][0], 0.0),
            ],
            c: rgb(255, 255, 255),
        });
    }
    for x in [helipad[0], helipad[1]] {
        let top = helipad[2] + 50.0 / lunar_lander::SCALE;
        shapes.push(Shape::Line {
            p: vec![pt(x, helipad[2]), pt(x, top)],
            w: 1.0 / lunar_lander::SCALE as f32,
            c: rgb(255, 255, 255),
        });
        shapes.push(Shape::Poly {
            p: vec![
                pt(x, top),
                pt(x, top - 10.0 / lunar_lander::SCALE),
                pt(
                    x + 25.0 / lunar_lander::SCALE,
                    top - 5.0 / lunar_lander::SCALE,
                ),
            ],
            c: rgb(204, 204, 0),
        });
    }
    let place = |body: &[f64], local: &[(f64, f64)]| -> Vec<[f32; 2]> {
        let (x, y, a) = (body[0], body[1], body[2]);
        let (c, sn) = (a.cos(), a.sin());
        local
            .iter()
            .map(|&(u, v)| pt(x + c * u - sn * v, y + sn * u + c * v))
            .collect()
    };
    let (lw, lh) = lunar_lander::leg_half_extents();
    let leg: Vec<(f64, f64)> = vec![(-lw, -lh), (lw, -lh), (lw, lh), (-lw, lh)];
    for k in 1..3 {
        shapes.push(Shape::Poly {
            p: place(&s[6 * k..6 * k + 3], &leg),
            c: rgb(128, 102, 230),
        });
    }
    shapes.push(Shape::Poly {
        p: place(&s[0..3], &lunar_lander::hull()),
        c: rgb(128, 102, 230),
    });
    Frame {
        view: [0.0, w as f32, 0.0, h as f32],
        bg: rgb(0, 0, 0),
        shapes,
    }
}

/// The flames of LunarLander's engines as `throttles` fire them from a hull at `pose` (x, y,
/// angle): Gymnasium draws each impulse as a particle that flies off from where the impulse
/// is applied, opposite to the push it gives; here each engine that fires is one flame from that
/// point in that direction, its length in proportion to the engine's power (the dispersion,
/// Gymnasium's random jitter of the point, left out). Colours of a fresh particle's.
fn flames(
    pose: &[f64],
    (main, m_power, side, direction, s_power): (bool, f64, bool, f64, f64),
) -> Vec<Shape> {
    use lunar_lander::{MAIN_ENGINE_Y_LOCATION, SCALE, SIDE_ENGINE_AWAY, SIDE_ENGINE_HEIGHT};
    let (x, y, angle) = (pose[0], pose[1], pose[2]);
    let tip = (angle.sin(), angle.cos());
    let side_dir = (-tip.1, tip.0);
    let flame = |from: (f64, f64), dir: (f64, f64), len: f64, half: f64, c: String| {
        let n = (dir.0 * dir.0 + dir.1 * dir.1).sqrt().max(1e-12);
        let (u, v) = (dir.0 / n, dir.1 / n);
        Shape::Poly {
            p: vec![
                pt(from.0 - v * half, from.1 + u * half),
                pt(from.0 + u * len, from.1 + v * len),
                pt(from.0 + v * half, from.1 - u * half),
            ],
            c,
        }
    };
    let mut out = Vec::new();
    if main {
        let reach = MAIN_ENGINE_Y_LOCATION / SCALE;
        let (ox, oy) = (tip.0 * reach, -tip.1 * reach);
        out.push(flame(
            (x + ox, y + oy),
            (ox, oy),
            24.0 / SCALE * m_power,
            6.0 / SCALE,
            rgb(255, 140, 64),
        ));
    }
    if side {
        let lever = direction * SIDE_ENGINE_AWAY / SCALE;
        let (ox, oy) = (side_dir.0 * lever, -side_dir.1 * lever);
        out.push(flame(
            (
                x + ox - tip.0 * 17.0 / SCALE,
                y + oy + tip.1 * SIDE_ENGINE_HEIGHT / SCALE,
            ),
            (ox, oy),
            14.0 / SCALE * s_power,
            3.0 / SCALE,
            rgb(255, 200, 120),
        ));
    }
    out
}

/// A MuJoCo model's geoms projected on its plane, the camera following its first body.
fn mujoco(task: MujocoTask, geoms: &[GeomPose], plane: Plane) -> Frame {
    let project = |p: [f64; 3]| -> [f64; 2] {
        match plane {
            Plane::Side => [p[0], p[2]],
            Plane::Top => [p[0], p[1]],
        }
    };
    let colour = |g: &GeomPose| {
        let c = |v: f32| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
        rgb(c(g.rgba[0]), c(g.rgba[1]), c(g.rgba[2]))
    };
    let mut shapes = Vec::new();
    let mut drawn = Vec::new();
    for g in geoms {
        match g.kind {
            GeomKind::Plane | GeomKind::Other => {}
            GeomKind::Sphere => shapes.push(Shape::Disc {
                p: fpt(project(g.pos)),
                r: g.size[0] as f32,
                c: colour(g),
            }),
            GeomKind::Capsule | GeomKind::Cylinder => {
                // The geom's axis is its local z, the third column of the row-major matrix.
                let axis = [g.mat[2], g.mat[5], g.mat[8]];
                let half = g.size[1];
                let a = project(std::array::from_fn(|i| g.pos[i] - half * axis[i]));
                let b = project(std::array::from_fn(|i| g.pos[i] + half * axis[i]));
                if (a[0] - b[0]).hypot(a[1] - b[1]) < 1e-6 {
                    shapes.push(Shape::Disc {
                        p: fpt(a),
                        r: g.size[0] as f32,
                        c: colour(g),
                    });
                } else {
                    shapes.push(Shape::Line {
                        p: vec![fpt(a), fpt(b)],
                        w: (2.0 * g.size[0]) as f32,
                        c: colour(g),
                    });
                }
            }
            GeomKind::Box => {
                let mut corners = Vec::with_capacity(8);
                for sx in [-1.0, 1.0] {
                    for sy in [-1.0, 1.0] {
                        for sz in [-1.0, 1.0] {
                            let l = [sx * g.size[0], sy * g.size[1], sz * g.size[2]];
                            let w: [f64; 3] = std::array::from_fn(|i| {
                                g.pos[i]
                                    + g.mat[3 * i] * l[0]
                                    + g.mat[3 * i + 1] * l[1]
                                    + g.mat[3 * i + 2] * l[2]
                            });
                            corners.push(project(w));
                        }
                    }
                }
                shapes.push(Shape::Poly {
                    p: hull(corners).into_iter().map(fpt).collect(),
                    c: colour(g),
                });
            }
        }
        if !matches!(g.kind, GeomKind::Plane | GeomKind::Other) {
            drawn.push(project(g.pos));
        }
    }
    // The camera follows HalfCheetah's torso (its first geom), the mean of Swimmer's geoms.
    let c = match task {
        MujocoTask::HalfCheetah => drawn.first().copied().unwrap_or([0.0, 0.0]),
        _ => {
            let n = drawn.len().max(1) as f64;
            [
                drawn.iter().map(|p| p[0]).sum::<f64>() / n,
                drawn.iter().map(|p| p[1]).sum::<f64>() / n,
            ]
        }
    };
    let view = match task {
        MujocoTask::HalfCheetah => [c[0] - 2.5, c[0] + 2.5, -0.6, 1.9],
        MujocoTask::InvertedPendulum => [-1.2, 1.2, -0.7, 1.0],
        MujocoTask::Swimmer => [c[0] - 2.4, c[0] + 2.4, c[1] - 1.6, c[1] + 1.6],
        MujocoTask::Reacher => [-0.3, 0.3, -0.3, 0.3],
    };
    // The floor of a side view, as a line under everything, with a mark every half metre so
    // that a camera following the body still shows it move.
    if plane == Plane::Side {
        let mut floor = vec![Shape::Line {
            p: vec![pt(view[0] - 1.0, 0.0), pt(view[1] + 1.0, 0.0)],
            w: 0.01,
            c: rgb(90, 90, 90),
        }];
        let mut x = (view[0] / 0.5).floor() * 0.5;
        while x <= view[1] {
            floor.push(Shape::Line {
                p: vec![pt(x, 0.0), pt(x - 0.1, -0.1)],
                w: 0.01,
                c: rgb(90, 90, 90),
            });
            x += 0.5;
        }
        shapes.splice(0..0, floor);
    } else if task == MujocoTask::Swimmer {
        // A half-metre grid under the swimmer, so that its motion shows.
        let mut grid = Vec::new();
        let mut x = (view[0] / 0.5).floor() * 0.5;
        while x <= view[1] {
            grid.push(Shape::Line {
                p: vec![pt(x, view[2]), pt(x, view[3])],
                w: 0.01,
                c: rgb(200, 205, 210),
            });
            x += 0.5;
        }
        let mut y = (view[2] / 0.5).floor() * 0.5;
        while y <= view[3] {
            grid.push(Shape::Line {
                p: vec![pt(view[0], y), pt(view[1], y)],
                w: 0.01,
                c: rgb(200, 205, 210),
            });
            y += 0.5;
        }
        shapes.splice(0..0, grid);
    }
    Frame {
        view: view.map(|v| v as f32),
        bg: rgb(235, 240, 245),
        shapes,
    }
}

fn fpt(p: [f64; 2]) -> [f32; 2] {
    [p[0] as f32, p[1] as f32]
}

/// The convex hull of `points`, counter-clockwise (Andrew's monotone chain).
fn hull(mut points: Vec<[f64; 2]>) -> Vec<[f64; 2]> {
    points.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    points.dedup();
    if points.len() < 3 {
        return points;
    }
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let mut lower: Vec<[f64; 2]> = Vec::new();
    for &p in &points {
        while lower.len() >= 2 && cross(lower[lower.len() - 2], lower[lower.len() - 1], p) <= 0.0 {
            lower.pop();
        }
        lower.push(p);
    }
    let mut upper: Vec<[f64; 2]> = Vec::new();
    for &p in points.iter().rev() {
        while upper.len() >= 2 && cross(upper[upper.len() - 2], upper[upper.len() - 1], p) <= 0.0 {
            upper.pop();
        }
        upper.push(p);
    }
    lower.pop();
    upper.pop();
    lower.extend(upper);
    lower
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_square_seen_from_its_corners_hulls_to_four_points() {
        let h = hull(vec![
            [0.0, 0.0],
            [1.0, 0.0],
            [0.5, 0.5],
            [1.0, 1.0],
            [0.0, 1.0],
        ]);
        assert_eq!(h, vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]);
    }
}
