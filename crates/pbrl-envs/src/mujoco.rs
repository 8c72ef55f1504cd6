//! Gymnasium's MuJoCo v4 tasks on the real MuJoCo 3.17.0 engine (through `mujoco-rs`), following
//! `gymnasium/envs/mujoco/mujoco_env.py` step for step:
//!
//! - step: `ctrl[:] = action`; `mj_step` × frame_skip; `mj_rnePostConstraint`; observation from
//!   qpos/qvel;
//! - reset: `mj_resetData`; qpos/qvel = initial + task noise; `mj_forward`.
//!
//! The model files are Gymnasium's own (fetched from its wheel by `cargo xtask setup`, found
//! through `PBRL_MUJOCO_ASSETS`), or a user's file given to `make_with`.

use crate::env::{Env, Info, Step};
use crate::np_random::{self, NpRandom};
use crate::spaces::{Action, BoxSpace, DType, Space};
use mujoco_rs::prelude::{MjData, MjModel};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, Once, OnceLock};
use std::time::SystemTime;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum MujocoError {
    #[error(
        "no model directory: set PBRL_MUJOCO_ASSETS to a directory holding Gymnasium's {file}, \
         or run `cargo xtask setup`"
    )]
    NoAssets { file: &'static str },
    #[error(
        "model file {path} does not exist (run `cargo xtask setup`, or fix PBRL_MUJOCO_ASSETS)"
    )]
    MissingModel { path: PathBuf },
    #[error("cannot load MuJoCo model {path}: {message}")]
    Load { path: PathBuf, message: String },
    #[error(
        "the loaded MuJoCo library is version {found}, pbrl needs {expected} (mujoco-rs 7.0.0)"
    )]
    Version { found: String, expected: String },
    #[error("model {path} does not fit {id}: {problem}")]
    Shape {
        path: PathBuf,
        id: &'static str,
        problem: String,
    },
}

/// A geom's shape, as [`MujocoEnv::geoms`] reports it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GeomKind {
    Plane,
    Sphere,
    Capsule,
    Cylinder,
    Box,
    Other,
}

/// One geom in world coordinates: its kind, MuJoCo's size parameters, position, orientation
/// (row-major 3 × 3) and colour.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeomPose {
    pub kind: GeomKind,
    pub size: [f64; 3],
    pub pos: [f64; 3],
    pub mat: [f64; 9],
    pub rgba: [f32; 4],
}

/// The MuJoCo tasks, with their Gymnasium v4 constants.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MujocoTask {
    /// `InvertedPendulum-v4`: frame skip 2, +1 per step, terminates when the state is not
    /// finite or |pole angle| > 0.2; reset noise uniform ±0.01 on qpos and qvel.
    InvertedPendulum,
    /// `HalfCheetah-v4`: frame skip 5, reward forward velocity − 0.1·Σa², never terminates;
    /// reset noise uniform ±0.1 on qpos, 0.1·N(0, 1) on qvel; observation drops the root x.
    HalfCheetah,
    /// `Swimmer-v4` (not in the paper): frame skip 4, reward forward velocity − 1e-4·Σa², never
    /// terminates; reset noise uniform ±0.1 on qpos and qvel; observation drops the root x, y.
    Swimmer,
    /// `Reacher-v4` (not in the paper): frame skip 2, reward −‖fingertip − target‖ − Σa²
    /// (measured before the step), never terminates; reset: the arm ±0.1 uniform, the target
    /// uniform in the disc of radius 0.2 (rejection sampling), velocities ±0.005 and the
    /// target's 0; observation cos, sin of the two joints, the target, the joints' velocities
    /// and fingertip − target.
    Reacher,
}

impl MujocoTask {
    pub fn id(self) -> &'static str {
        match self {
            MujocoTask::InvertedPendulum => "InvertedPendulum-v4",
            MujocoTask::HalfCheetah => "HalfCheetah-v4",
            MujocoTask::Swimmer => "Swimmer-v4",
            MujocoTask::Reacher => "Reacher-v4",
        }
    }

    /// Gymnasium's model file name.
    pub fn model_file(self) -> &'static str {
        match self {
            MujocoTask::InvertedPendulum => "inverted_pendulum.xml",
            MujocoTask::HalfCheetah => "half_cheetah.xml",
            MujocoTask::Swimmer => "swimmer.xml",
            MujocoTask::Reacher => "reacher.xml",
        }
    }

    fn frame_skip(self) -> usize {
        match self {
            MujocoTask::InvertedPendulum => 2,
            MujocoTask::HalfCheetah => 5,
            MujocoTask::Swimmer => 4,
            MujocoTask::Reacher => 2,
        }
    }

    fn expected_dims(self) -> (usize, usize, usize) {
        match self {
            MujocoTask::InvertedPendulum => (2, 2, 1),
            MujocoTask::HalfCheetah => (9, 9, 6),
            MujocoTask::Swimmer => (5, 5, 2),
            MujocoTask::Reacher => (4, 4, 2),
        }
    }

    /// The half-width of the uniform reset noise on qpos (and, but for HalfCheetah's normal
    /// velocity noise, qvel): Gymnasium's `reset_noise_scale`.
    fn reset_noise(self) -> f64 {
        match self {
            MujocoTask::InvertedPendulum => 0.01,
            MujocoTask::HalfCheetah | MujocoTask::Swimmer | MujocoTask::Reacher => 0.1,
        }
    }

    /// The weight of the control cost Σa² (Gymnasium's `ctrl_cost_weight`, a Python float, so
    /// the cost is float32 arithmetic): 1 for Reacher, whose cost is unweighted, 0 for
    /// InvertedPendulum, which has none.
    fn ctrl_cost_weight(self) -> f32 {
        match self {
            MujocoTask::HalfCheetah => 0.1,
            MujocoTask::Swimmer => 1e-4,
            MujocoTask::Reacher => 1.0,
            MujocoTask::InvertedPendulum => 0.0,
        }
    }

    /// The leading qpos entries the observation leaves out (the root's position).
    fn skipped_positions(self) -> usize {
        match self {
            MujocoTask::InvertedPendulum => 0,
            MujocoTask::HalfCheetah => 1,
            MujocoTask::Swimmer | MujocoTask::Reacher => 2,
        }
    }
}

/// The directory holding Gymnasium's model files: `PBRL_MUJOCO_ASSETS` at run time, else the
/// one the build was configured with (`.cargo/config.toml`, filled by `cargo xtask setup`).
pub fn assets_dir() -> Option<PathBuf> {
    std::env::var_os("PBRL_MUJOCO_ASSETS")
        .map(PathBuf::from)
        .or_else(|| option_env!("PBRL_MUJOCO_ASSETS").map(PathBuf::from))
}

/// The default model file of `task`.
pub fn default_model_path(task: MujocoTask) -> Result<PathBuf, MujocoError> {
    let dir = assets_dir().ok_or(MujocoError::NoAssets {
        file: task.model_file(),
    })?;
    Ok(dir.join(task.model_file()))
}

static LOGGING: Once = Once::new();

/// Routes MuJoCo's warnings to the `log` crate (instead of a `MUJOCO_LOG.TXT` in the working
/// directory) and checks the library version, once per process, before the first model load.
fn init_mujoco() -> Result<(), MujocoError> {
    LOGGING.call_once(|| {
        // SAFETY: `Once` runs this before any model of this process is created, and every
        // MuJoCo object here is created after `init_mujoco` returns.
        #[allow(unsafe_code)]
        unsafe {
            mujoco_rs::prelude::install_logging_hook()
        };
    });
    // SAFETY: `mj_version` is a pure query of the loaded library.
    #[allow(unsafe_code)]
    let found = unsafe { mujoco_rs::mujoco_c::mj_version() } as u32;
    let expected = mujoco_rs::mujoco_c::mjVERSION_HEADER;
    if found != expected {
        let v = |n: u32| format!("{}.{}.{}", n / 1000, (n / 10) % 100, n % 10);
        return Err(MujocoError::Version {
            found: v(found),
            expected: v(expected),
        });
    }
    Ok(())
}

/// The model compiled from `path`, shared by every environment made from that file. A cell
/// makes an environment for every evaluation episode and every preference pair (thousands
/// per agent), and parsing and compiling the XML each time cost more than the episodes of
/// short ones. Sharing is exact: MuJoCo never writes a model while simulating (each
/// environment has its own `MjData`), and nothing here hands out a mutable model. The key
/// holds the file's length and modification time, so an edited file is compiled anew.
fn compiled(path: &Path) -> Result<Arc<MjModel>, MujocoError> {
    type Key = (PathBuf, u64, Option<SystemTime>);
    static MODELS: OnceLock<Mutex<HashMap<Key, Arc<MjModel>>>> = OnceLock::new();
    let load_error = |message: String| MujocoError::Load {
        path: path.to_path_buf(),
        message,
    };
    let meta = std::fs::metadata(path).map_err(|e| load_error(e.to_string()))?;
    let key = (path.to_path_buf(), meta.len(), meta.modified().ok());
    let mut models = MODELS
        .get_or_init(Default::default)
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    if let Some(m) = models.get(&key) {
        return Ok(m.clone());
    }
    let model = Arc::new(MjModel::from_xml(path).map_err(|e| load_error(e.to_string()))?);
    models.insert(key, model.clone());
    Ok(model)
}

/// `np.linalg.norm(x)` of a short float64 vector: `sqrt(x.dot(x))`. NumPy's `dot` is
/// OpenBLAS's `ddot`, whose kernels accumulated a short vector as a chain of fused
/// multiply-adds where the fixtures were recorded (SkylakeX); so does this, on every machine.
/// Summed with separate roundings instead, some of Reacher's recorded rewards differ in the
/// last bit (tests/tests/gymnasium_parity.rs fails).
fn norm(x: &[f64]) -> f64 {
    x.iter().fold(0.0, |s, v| v.mul_add(*v, s)).sqrt()
}

/// `np.sum(np.square(action))` on a float32 action: float32 arithmetic (NumPy 2's promotion
/// rules), summed left to right (NumPy, for fewer than 8 values); the control costs.
fn sum_of_squares(action: &[f64]) -> f32 {
    action.iter().fold(0.0f32, |s, &x| {
        let x = x as f32;
        s + x * x
    })
}

/// One MuJoCo task with Gymnasium's `MujocoEnv` semantics.
pub struct MujocoEnv {
    task: MujocoTask,
    data: MjData<Arc<MjModel>>,
    frame_skip: usize,
    /// `model.opt.timestep * frame_skip`.
    dt: f64,
    init_qpos: Vec<f64>,
    init_qvel: Vec<f64>,
    nq: usize,
    nv: usize,
    nu: usize,
    rng: Option<NpRandom>,
    /// Reacher's `fingertip` and `target` bodies (ids into `xpos`).
    bodies: Option<(usize, usize)>,
    observation_space: Space,
    action_space: Space,
}

impl std::fmt::Debug for MujocoEnv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MujocoEnv")
            .field("task", &self.task)
            .field("qpos", &self.data.qpos())
            .field("qvel", &self.data.qvel())
            .finish_non_exhaustive()
    }
}

impl MujocoEnv {
    /// Loads `task` from Gymnasium's model file.
    pub fn new(task: MujocoTask) -> Result<Self, MujocoError> {
        Self::from_model_file(task, &default_model_path(task)?)
    }

    /// Loads `task` from a model file of the user's (it must have the task's joints and actuators).
    pub fn from_model_file(task: MujocoTask, path: &Path) -> Result<Self, MujocoError> {
        init_mujoco()?;
        if !path.exists() {
            return Err(MujocoError::MissingModel {
                path: path.to_path_buf(),
            });
        }
        let model = compiled(path)?;
        let (nq, nv, nu) = (
            model.ffi().nq as usize,
            model.ffi().nv as usize,
            model.ffi().nu as usize,
        );
        if (nq, nv, nu) != task.expected_dims() {
            return Err(MujocoError::Shape {
                path: path.to_path_buf(),
                id: task.id(),
                problem: format!(
                    "(nq, nv, nu) = {:?}, expected {:?}",
                    (nq, nv, nu),
                    task.expected_dims()
                ),
            });
        }
        let timestep = model.ffi().opt.timestep;
        let ctrlrange: Vec<[f64; 2]> = model.actuator_ctrlrange().to_vec();
        let data = MjData::new(model);
        let init_qpos = data.qpos().to_vec();
        let init_qvel = data.qvel().to_vec();
        let frame_skip = task.frame_skip();
        let obs_dim = match task {
            // cos, sin of the two joints, the target (2), the joints' velocities (2), a 3-vector.
            MujocoTask::Reacher => 11,
            _ => nq - task.skipped_positions() + nv,
        };
        let bodies = match task {
            MujocoTask::Reacher => {
                let id = |name: &str| {
                    data.model()
                        .name_to_id(mujoco_rs::prelude::MjtObjBase::mjOBJ_BODY, name)
                        .ok_or_else(|| MujocoError::Shape {
                            path: path.to_path_buf(),
                            id: task.id(),
                            problem: format!("no body named {name:?}"),
                        })
                };
                Some((id("fingertip")?, id("target")?))
            }
            _ => None,
        };
        let inf = f64::INFINITY;
        Ok(MujocoEnv {
            task,
            data,
            frame_skip,
            dt: timestep * frame_skip as f64,
            init_qpos,
            init_qvel,
            nq,
            nv,
            nu,
            rng: None,
            bodies,
            observation_space: Space::Box(BoxSpace::uniform(-inf, inf, obs_dim, DType::Float64)),
            // `_set_action_space`: the actuators' ctrlrange, as float32.
            action_space: Space::Box(BoxSpace::new(
                ctrlrange.iter().map(|r| r[0]).collect(),
                ctrlrange.iter().map(|r| r[1]).collect(),
                DType::Float32,
            )),
        })
    }

    pub fn task(&self) -> MujocoTask {
        self.task
    }

    /// Every geom's pose and look after the last step (or reset): what a drawing of the
    /// current state needs (`crate::render`).
    pub fn geoms(&self) -> Vec<GeomPose> {
        let model = self.data.model();
        let (kinds, sizes, rgba) = (model.geom_type(), model.geom_size(), model.geom_rgba());
        let (pos, mat) = (self.data.geom_xpos(), self.data.geom_xmat());
        (0..kinds.len())
            .map(|g| GeomPose {
                kind: match kinds[g] {
                    mujoco_rs::prelude::MjtGeomBase::mjGEOM_PLANE => GeomKind::Plane,
                    mujoco_rs::prelude::MjtGeomBase::mjGEOM_SPHERE => GeomKind::Sphere,
                    mujoco_rs::prelude::MjtGeomBase::mjGEOM_CAPSULE => GeomKind::Capsule,
                    mujoco_rs::prelude::MjtGeomBase::mjGEOM_CYLINDER => GeomKind::Cylinder,
                    mujoco_rs::prelude::MjtGeomBase::mjGEOM_BOX => GeomKind::Box,
                    _ => GeomKind::Other,
                },
                size: sizes[g],
                pos: pos[g],
                mat: mat[g],
                rgba: rgba[g],
            })
            .collect()
    }

    /// `model.opt.timestep * frame_skip`: simulated seconds per environment step.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    pub fn frame_skip(&self) -> usize {
        self.frame_skip
    }

    /// Exactly the simulator calls of one environment step (`ctrl[:] = ctrl`, `mj_step` ×
    /// frame_skip, `mj_rnePostConstraint`) and nothing else: the reference for measuring the
    /// environment's own overhead.
    pub fn simulate(&mut self, ctrl: &[f64]) {
        self.do_simulation(ctrl);
    }

    /// One `mj_step` with the current controls.
    pub fn raw_mj_step(&mut self) {
        self.data.step();
    }

    /// `get_body_com("fingertip") - get_body_com("target")` (the bodies' frames, `xpos`).
    fn fingertip_to_target(&self) -> [f64; 3] {
        let (f, t) = self.bodies.expect("Reacher's bodies");
        let xpos = self.data.xpos();
        [
            xpos[f][0] - xpos[t][0],
            xpos[f][1] - xpos[t][1],
            xpos[f][2] - xpos[t][2],
        ]
    }

    fn obs(&self) -> Vec<f64> {
        if self.task == MujocoTask::Reacher {
            let (q, v) = (self.data.qpos(), self.data.qvel());
            let d = self.fingertip_to_target();
            return vec![
                q[0].cos(),
                q[1].cos(),
                q[0].sin(),
                q[1].sin(),
                q[2],
                q[3],
                v[0],
                v[1],
                d[0],
                d[1],
                d[2],
            ];
        }
        let skip = self.task.skipped_positions();
        let mut obs = Vec::with_capacity(self.nq - skip + self.nv);
        obs.extend_from_slice(&self.data.qpos()[skip..]);
        obs.extend_from_slice(self.data.qvel());
        obs
    }

    /// `set_state(qpos, qvel)`: writes the state, then `mj_forward`.
    fn set_state(&mut self, qpos: &[f64], qvel: &[f64]) {
        self.data.qpos_mut().copy_from_slice(qpos);
        self.data.qvel_mut().copy_from_slice(qvel);
        self.data.forward();
    }

    /// `do_simulation(ctrl, frame_skip)` then `mj_rnePostConstraint`.
    fn do_simulation(&mut self, ctrl: &[f64]) {
        self.data.ctrl_mut().copy_from_slice(ctrl);
        for _ in 0..self.frame_skip {
            self.data.step();
        }
        self.data.rne_post_constraint();
    }
}

impl Env for MujocoEnv {
    fn id(&self) -> &str {
        self.task.id()
    }
    fn observation_space(&self) -> &Space {
        &self.observation_space
    }
    fn action_space(&self) -> &Space {
        &self.action_space
    }

    fn reset(&mut self, seed: Option<u64>) -> (Vec<f64>, Info) {
        let mut rng = np_random::for_reset(seed, self.rng.take());
        self.data.reset();
        let (qpos, qvel): (Vec<f64>, Vec<f64>) = match self.task {
            MujocoTask::InvertedPendulum | MujocoTask::Swimmer => {
                let scale = self.task.reset_noise();
                let dq = rng.uniform_n(-scale, scale, self.nq);
                let dv = rng.uniform_n(-scale, scale, self.nv);
                (
                    self.init_qpos.iter().zip(&dq).map(|(a, b)| a + b).collect(),
                    self.init_qvel.iter().zip(&dv).map(|(a, b)| a + b).collect(),
                )
            }
            MujocoTask::HalfCheetah => {
                let scale = self.task.reset_noise();
                let dq = rng.uniform_n(-scale, scale, self.nq);
                let dv: Vec<f64> = (0..self.nv).map(|_| rng.standard_normal()).collect();
                (
                    self.init_qpos.iter().zip(&dq).map(|(a, b)| a + b).collect(),
                    self.init_qvel
                        .iter()
                        .zip(&dv)
                        .map(|(a, b)| a + scale * b)
                        .collect(),
                )
            }
            MujocoTask::Reacher => {
                let scale = self.task.reset_noise();
                let dq = rng.uniform_n(-scale, scale, self.nq);
                let mut qpos: Vec<f64> =
                    dq.iter().zip(&self.init_qpos).map(|(a, b)| a + b).collect();
                let goal = loop {
                    let g = rng.uniform_n(-0.2, 0.2, 2);
                    if norm(&g) < 0.2 {
                        break g;
                    }
                };
                qpos[2..].copy_from_slice(&goal);
                let dv = rng.uniform_n(-0.005, 0.005, self.nv);
                let mut qvel: Vec<f64> =
                    self.init_qvel.iter().zip(&dv).map(|(a, b)| a + b).collect();
                qvel[2] = 0.0;
                qvel[3] = 0.0;
                (qpos, qvel)
            }
        };
        self.rng = Some(rng);
        self.set_state(&qpos, &qvel);
        (self.obs(), Info::new())
    }

    fn step(&mut self, action: &Action) -> Step {
        let a = match action {
            Action::Continuous(a) if a.len() == self.nu => a,
            other => panic!(
                "{}: action {other} does not have the action space's shape ({},)",
                self.task.id(),
                self.nu
            ),
        };
        match self.task {
            MujocoTask::InvertedPendulum => {
                self.do_simulation(a);
                let obs = self.obs();
                let terminated = !obs.iter().all(|x| x.is_finite()) || obs[1].abs() > 0.2;
                Step {
                    obs,
                    reward: 1.0,
                    terminated,
                    truncated: false,
                    info: Info::new(),
                }
            }
            MujocoTask::Reacher => {
                // Measured before the step, as Gymnasium's reacher_v4 does.
                let reward_dist = -norm(&self.fingertip_to_target());
                // `-np.square(a).sum()` (a weight of 1: the product is exact).
                let reward_ctrl = -(self.task.ctrl_cost_weight() * sum_of_squares(a));
                self.do_simulation(a);
                let mut info = Info::new();
                info.insert("reward_dist", reward_dist);
                info.insert("reward_ctrl", f64::from(reward_ctrl));
                Step {
                    obs: self.obs(),
                    reward: reward_dist + f64::from(reward_ctrl),
                    terminated: false,
                    truncated: false,
                    info,
                }
            }
            MujocoTask::HalfCheetah | MujocoTask::Swimmer => {
                let x_before = self.data.qpos()[0];
                self.do_simulation(a);
                let x_after = self.data.qpos()[0];
                let x_velocity = (x_after - x_before) / self.dt;
                // `w * np.sum(np.square(action))`, w a Python float: float32 too.
                let weight = self.task.ctrl_cost_weight();
                let ctrl_cost = f64::from(weight * sum_of_squares(a));
                let forward_reward = 1.0 * x_velocity;
                let mut info = Info::new();
                info.insert("x_position", x_after);
                info.insert("x_velocity", x_velocity);
                info.insert("reward_run", forward_reward);
                info.insert("reward_ctrl", -ctrl_cost);
                Step {
                    obs: self.obs(),
                    reward: forward_reward - ctrl_cost,
                    terminated: false,
                    truncated: false,
                    info,
                }
            }
        }
    }

    fn state_dim(&self) -> usize {
        self.nq + self.nv
    }
    fn state(&self) -> Vec<f64> {
        let mut s = self.data.qpos().to_vec();
        s.extend_from_slice(self.data.qvel());
        s
    }
    fn reset_to_state(&mut self, state: &[f64]) -> Vec<f64> {
        assert_eq!(
            state.len(),
            self.nq + self.nv,
            "{} state is qpos ⊕ qvel",
            self.task.id()
        );
        self.data.reset();
        let (qpos, qvel) = state.split_at(self.nq);
        self.set_state(qpos, qvel);
        self.obs()
    }
}
