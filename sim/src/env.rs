//! The agent and the environment the navigator talks to: Habitat's discrete actions (ids 0-5),
//! a cylinder agent that moves without sliding, tilt limits, and an [`Observation`] of RGB,
//! depth, semantic ids, pose and intrinsics after every step.
//!
//! Conventions: world Y up; the agent's forward at yaw 0 is -Z; TURN_LEFT increases yaw
//! (counter-clockwise seen from above); tilt > 0 looks up. The camera frame is OpenCV's
//! (x right, y down, z forward): `world_from_camera = T(position + camera height) * R_y(yaw) *
//! R_x(tilt) * R_x(pi)`.

use crate::nav::{Collider, NavGrid};
use crate::raster::{Frame, Rasteriser, SensorConfig, SensorError};
use crate::scene::Scene;
use gsnav_renderer::camera::{Intrinsics, PinholeCamera};
use gsnav_renderer::image::{Image, Rgb8};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use std::sync::Arc;

/// Habitat's discrete actions, with Habitat's ids.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum Action {
    Stop = 0,
    MoveForward = 1,
    TurnLeft = 2,
    TurnRight = 3,
    LookUp = 4,
    LookDown = 5,
}

impl Action {
    pub const ALL: [Action; 6] = [Self::Stop, Self::MoveForward, Self::TurnLeft, Self::TurnRight, Self::LookUp, Self::LookDown];

    /// The action with a Habitat id.
    #[must_use]
    pub fn from_id(id: u8) -> Option<Self> {
        Self::ALL.get(id as usize).copied()
    }

    #[must_use]
    pub fn id(self) -> u8 {
        self as u8
    }
}

/// Agent body and action sizes.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AgentConfig {
    pub radius_m: f32,
    pub height_m: f32,
    pub camera_height_m: f32,
    pub forward_step_m: f32,
    pub turn_deg: f32,
    pub tilt_deg: f32,
    /// Tilt limits (degrees, up positive). gsnav's choice: two tilt steps either way.
    pub tilt_min_deg: f32,
    pub tilt_max_deg: f32,
    /// Episode step limit (Habitat ObjectNav: 500).
    pub max_steps: u32,
}

impl AgentConfig {
    /// The paper's actions: forward 0.2 m, turn 30 deg, look 40 deg.
    #[must_use]
    pub fn paper() -> Self {
        Self {
            radius_m: 0.18,
            height_m: 0.88,
            camera_height_m: 0.88,
            forward_step_m: 0.2,
            turn_deg: 30.0,
            tilt_deg: 40.0,
            tilt_min_deg: -80.0,
            tilt_max_deg: 80.0,
            max_steps: 500,
        }
    }

    /// Habitat's ObjectNav task: forward 0.25 m, turn 30 deg, look 30 deg.
    #[must_use]
    pub fn habitat() -> Self {
        Self { forward_step_m: 0.25, tilt_deg: 30.0, tilt_min_deg: -60.0, tilt_max_deg: 60.0, ..Self::paper() }
    }

    /// A preset by name (`paper`, `habitat`).
    #[must_use]
    pub fn preset(name: &str) -> Option<Self> {
        match name {
            "paper" => Some(Self::paper()),
            "habitat" => Some(Self::habitat()),
            _ => None,
        }
    }
}

impl AgentConfig {
    /// Positive finite sizes, tilt limits around level, at least one step.
    pub fn validate(&self) -> Result<(), EnvError> {
        let bad = |w: String| Err(EnvError::Agent(w));
        for (name, v) in [
            ("radius_m", self.radius_m),
            ("height_m", self.height_m),
            ("camera_height_m", self.camera_height_m),
            ("forward_step_m", self.forward_step_m),
            ("turn_deg", self.turn_deg),
            ("tilt_deg", self.tilt_deg),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(format!("{name} = {v} must be positive and finite"));
            }
        }
        if !(self.tilt_min_deg <= 0.0 && self.tilt_max_deg >= 0.0 && self.tilt_min_deg >= -90.0 && self.tilt_max_deg <= 90.0) {
            return bad(format!("tilt limits [{}, {}] must contain 0 and lie in [-90, 90]", self.tilt_min_deg, self.tilt_max_deg));
        }
        if self.max_steps == 0 {
            return bad("max_steps must be at least 1".into());
        }
        Ok(())
    }
}

impl Default for AgentConfig {
    fn default() -> Self {
        Self::habitat()
    }
}

/// Where the agent is: feet on the floor at `position`, heading `yaw_rad`, camera tilt.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AgentState {
    pub position: Point3<f32>,
    pub yaw_rad: f32,
    pub tilt_rad: f32,
}

impl AgentState {
    /// Habitat's agent rotation quaternion `[x, y, z, w]` (rotation about +Y by yaw).
    #[must_use]
    pub fn rotation_xyzw(&self) -> [f32; 4] {
        yaw_to_xyzw(self.yaw_rad)
    }

    /// The agent's forward direction in the floor plane (x, z).
    #[must_use]
    pub fn forward_xz(&self) -> [f32; 2] {
        [-self.yaw_rad.sin(), -self.yaw_rad.cos()]
    }
}

/// `[x, y, z, w]` of a rotation about +Y.
#[must_use]
pub fn yaw_to_xyzw(yaw_rad: f32) -> [f32; 4] {
    [0.0, (yaw_rad / 2.0).sin(), 0.0, (yaw_rad / 2.0).cos()]
}

/// The yaw of a Habitat rotation `[x, y, z, w]` (its rotation about +Y).
#[must_use]
pub fn xyzw_to_yaw(q: [f32; 4]) -> f32 {
    let uq = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[3], q[0], q[1], q[2]));
    let f = uq * Vector3::new(0.0, 0.0, -1.0);
    (-f.x).atan2(-f.z)
}

/// The yaw that faces from `from` toward `to` (floor plane).
#[must_use]
pub fn yaw_towards(from: [f32; 2], to: [f32; 2]) -> f32 {
    let (dx, dz) = (to[0] - from[0], to[1] - from[1]);
    (-dx).atan2(-dz)
}

/// The camera pose for an agent state.
#[must_use]
pub fn world_from_camera(state: &AgentState, camera_height_m: f32) -> Isometry3<f32> {
    let r = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), state.yaw_rad)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), state.tilt_rad)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f32::consts::PI);
    Isometry3::from_parts(Translation3::new(state.position.x, state.position.y + camera_height_m, state.position.z), r)
}

/// What the agent perceives after each step.
#[derive(Clone, Debug, PartialEq)]
pub struct Observation {
    pub rgb: Image<Rgb8>,
    pub depth: Image<f32>,
    pub semantic: Option<Image<u32>>,
    pub world_from_camera: Isometry3<f32>,
    pub intrinsics: Intrinsics,
    /// Simulated time: step index x 1e8 ns (10 steps per second).
    pub stamp_ns: u64,
    pub agent: AgentState,
    pub step: u32,
    /// The last MOVE_FORWARD was stopped by an obstacle.
    pub collided: bool,
    /// STOP was called or the step limit reached.
    pub done: bool,
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum EnvError {
    #[error(transparent)]
    Sensor(#[from] SensorError),
    #[error("agent start {0:?} is not navigable (the agent's cylinder would overlap an obstacle or leave the floor)")]
    StartNotNavigable([f32; 3]),
    #[error("agent start heading {yaw_rad} rad / tilt {tilt_rad} rad is not finite (a zero or NaN start rotation?)")]
    StartHeadingNotFinite { yaw_rad: f32, tilt_rad: f32 },
    #[error("the scene has no navigable floor")]
    NoFloor,
    #[error("agent config is invalid: {0}")]
    Agent(String),
}

/// The environment: a scene, its collider and grid, an agent and the sensor.
#[derive(Debug)]
pub struct Env {
    pub scene: Arc<Scene>,
    pub collider: Collider,
    pub grid: NavGrid,
    pub agent_cfg: AgentConfig,
    pub sensor_cfg: SensorConfig,
    rasteriser: Rasteriser,
    start: AgentState,
    state: AgentState,
    step: u32,
    done: bool,
    collided: bool,
    /// Distance walked since the reset (metres).
    pub path_length_m: f32,
}

impl Env {
    /// Builds the environment (collider, 5 cm grid). The agent starts at the first navigable
    /// cell of the largest island until [`Env::reset_to`] says otherwise.
    pub fn new(scene: Arc<Scene>, agent_cfg: AgentConfig, sensor_cfg: SensorConfig) -> Result<Self, EnvError> {
        sensor_cfg.validate()?;
        agent_cfg.validate()?;
        let collider = Collider::from_scene(&scene);
        let grid = NavGrid::build(&collider, agent_cfg.radius_m, 0.05);
        let island = grid.largest_island().ok_or(EnvError::NoFloor)?;
        let k = grid.island.iter().position(|&i| i == island).ok_or(EnvError::NoFloor)?;
        let c = grid.centre(k);
        let start = AgentState { position: Point3::new(c[0], scene.floor_y_m, c[1]), yaw_rad: 0.0, tilt_rad: 0.0 };
        let rasteriser = Rasteriser::new(&scene);
        Ok(Self { scene, collider, grid, agent_cfg, sensor_cfg, rasteriser, start, state: start, step: 0, done: false, collided: false, path_length_m: 0.0 })
    }

    /// Sets the start state used by [`Env::reset`] and resets to it.
    pub fn reset_to(&mut self, start: AgentState) -> Result<Observation, EnvError> {
        if !(start.yaw_rad.is_finite() && start.tilt_rad.is_finite()) {
            return Err(EnvError::StartHeadingNotFinite { yaw_rad: start.yaw_rad, tilt_rad: start.tilt_rad });
        }
        if !self.collider.disc_free([start.position.x, start.position.z], self.agent_cfg.radius_m) {
            return Err(EnvError::StartNotNavigable([start.position.x, start.position.y, start.position.z]));
        }
        self.start = start;
        self.reset()
    }

    /// Sets the start state and resets to it without rendering (the caller checked it is free).
    pub fn set_start(&mut self, start: AgentState) {
        self.start = start;
        self.state = start;
        self.step = 0;
        self.done = false;
        self.collided = false;
        self.path_length_m = 0.0;
    }

    /// STOP was called or the step limit reached.
    #[must_use]
    pub fn is_done(&self) -> bool {
        self.done
    }

    /// The last MOVE_FORWARD was stopped by an obstacle.
    #[must_use]
    pub fn collided(&self) -> bool {
        self.collided
    }

    /// Back to the start state, step 0.
    pub fn reset(&mut self) -> Result<Observation, EnvError> {
        self.state = self.start;
        self.step = 0;
        self.done = false;
        self.collided = false;
        self.path_length_m = 0.0;
        self.observe()
    }

    /// Applies an action (ignored once done) and observes.
    pub fn step(&mut self, action: Action) -> Result<Observation, EnvError> {
        self.apply(action);
        self.observe()
    }

    /// Applies an action without rendering (for planners and tests).
    pub fn apply(&mut self, action: Action) {
        if self.done {
            return;
        }
        self.collided = false;
        let a = &self.agent_cfg;
        match action {
            Action::Stop => self.done = true,
            Action::MoveForward => {
                let f = self.state.forward_xz();
                let from = [self.state.position.x, self.state.position.z];
                let (to, hit) = self.collider.sweep(from, [f[0] * a.forward_step_m, f[1] * a.forward_step_m], a.radius_m);
                self.path_length_m += (to[0] - from[0]).hypot(to[1] - from[1]);
                self.state.position.x = to[0];
                self.state.position.z = to[1];
                self.collided = hit;
            }
            Action::TurnLeft => self.state.yaw_rad = wrap_angle(self.state.yaw_rad + a.turn_deg.to_radians()),
            Action::TurnRight => self.state.yaw_rad = wrap_angle(self.state.yaw_rad - a.turn_deg.to_radians()),
            Action::LookUp => self.state.tilt_rad = (self.state.tilt_rad + a.tilt_deg.to_radians()).min(a.tilt_max_deg.to_radians()),
            Action::LookDown => self.state.tilt_rad = (self.state.tilt_rad - a.tilt_deg.to_radians()).max(a.tilt_min_deg.to_radians()),
        }
        self.step += 1;
        if self.step >= a.max_steps {
            self.done = true;
        }
    }

    #[must_use]
    pub fn state(&self) -> AgentState {
        self.state
    }

    #[must_use]
    pub fn camera(&self) -> PinholeCamera {
        PinholeCamera { world_from_camera: world_from_camera(&self.state, self.agent_cfg.camera_height_m), intrinsics: self.sensor_cfg.intrinsics() }
    }

    /// Renders the current view.
    pub fn render(&self, camera: &PinholeCamera) -> Result<Frame, EnvError> {
        Ok(self.rasteriser.render(&self.scene, camera, &self.sensor_cfg)?)
    }

    /// Renders a camera into an existing frame (reusing its buffers).
    pub fn render_into(&self, camera: &PinholeCamera, frame: &mut Frame) -> Result<(), EnvError> {
        Ok(self.rasteriser.render_into(&self.scene, camera, &self.sensor_cfg, frame)?)
    }

    /// The observation at the current state.
    pub fn observe(&self) -> Result<Observation, EnvError> {
        let cam = self.camera();
        let f = self.render(&cam)?;
        Ok(Observation {
            rgb: f.rgb,
            depth: f.depth_m,
            semantic: Some(f.semantic),
            world_from_camera: cam.world_from_camera,
            intrinsics: cam.intrinsics,
            stamp_ns: u64::from(self.step) * 100_000_000,
            agent: self.state,
            step: self.step,
            collided: self.collided,
            done: self.done,
        })
    }
}

/// Wraps an angle to (-pi, pi].
#[must_use]
pub fn wrap_angle(a: f32) -> f32 {
    let t = std::f32::consts::TAU;
    let mut r = a % t;
    if r > std::f32::consts::PI {
        r -= t;
    } else if r <= -std::f32::consts::PI {
        r += t;
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn camera_axes_follow_habitat() {
        // Yaw 0, no tilt: camera z (forward) is world -Z, camera y (down) is world -Y.
        let s = AgentState { position: Point3::new(1.0, 0.0, 2.0), yaw_rad: 0.0, tilt_rad: 0.0 };
        let t = world_from_camera(&s, 0.88);
        let f = t.rotation * Vector3::z();
        let d = t.rotation * Vector3::y();
        assert!((f - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-6);
        assert!((d - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-6);
        assert!((t.translation.vector - Vector3::new(1.0, 0.88, 2.0)).norm() < 1e-6);
        // Turning left by 90 deg faces -X; looking up 30 deg raises the forward axis.
        let l = AgentState { yaw_rad: std::f32::consts::FRAC_PI_2, tilt_rad: 30f32.to_radians(), ..s };
        let f = world_from_camera(&l, 0.88).rotation * Vector3::z();
        assert!((f - Vector3::new(-30f32.to_radians().cos(), 0.5, 0.0)).norm() < 1e-5, "{f:?}");
        assert!((l.forward_xz()[0] + 1.0).abs() < 1e-6);
    }

    #[test]
    fn presets_and_tilt_limits() {
        let p = AgentConfig::paper();
        assert_eq!((p.forward_step_m, p.turn_deg, p.tilt_deg), (0.2, 30.0, 40.0));
        let h = AgentConfig::habitat();
        assert_eq!((h.forward_step_m, h.turn_deg, h.tilt_deg, h.radius_m, h.camera_height_m, h.max_steps), (0.25, 30.0, 30.0, 0.18, 0.88, 500));
        assert!(AgentConfig::preset("nope").is_none());
        assert!(AgentConfig { radius_m: -0.1, ..p }.validate().unwrap_err().to_string().contains("radius_m"));
        assert!(AgentConfig { tilt_min_deg: 10.0, ..p }.validate().is_err());
        assert!(p.validate().is_ok() && h.validate().is_ok());
        assert_eq!(Action::from_id(5), Some(Action::LookDown));
        assert_eq!(Action::from_id(6), None);
        assert_eq!(Action::MoveForward.id(), 1);
        let scene = Arc::new(crate::house::generate_house(0, &crate::house::HouseConfig::default()).unwrap());
        let mut env = Env::new(scene, p, SensorConfig { width: 8, height: 6, ..SensorConfig::default() }).unwrap();
        for _ in 0..3 {
            env.apply(Action::LookUp);
        }
        assert!((env.state().tilt_rad.to_degrees() - 80.0).abs() < 1e-4);
        for _ in 0..6 {
            env.apply(Action::LookDown);
        }
        assert!((env.state().tilt_rad.to_degrees() + 80.0).abs() < 1e-4);
        // Twelve left turns of 30 deg come back to the start heading.
        let yaw0 = env.state().yaw_rad;
        for _ in 0..12 {
            env.apply(Action::TurnLeft);
        }
        assert!(wrap_angle(env.state().yaw_rad - yaw0).abs() < 1e-4);
        // STOP ends the episode; later actions are ignored.
        env.apply(Action::Stop);
        assert!(env.is_done());
        let before = env.state();
        env.apply(Action::MoveForward);
        assert_eq!(env.state(), before);
        // Habitat's 500-step limit.
        env.set_start(before);
        for _ in 0..499 {
            env.apply(Action::TurnLeft);
        }
        assert!(!env.is_done());
        env.apply(Action::TurnLeft);
        assert!(env.is_done());
    }

    #[test]
    fn yaw_quaternion_round_trip() {
        for yaw in [-3.0f32, -1.0, 0.0, 0.5, 2.9] {
            assert!((xyzw_to_yaw(yaw_to_xyzw(yaw)) - yaw).abs() < 1e-5);
        }
        // Habitat: rotation [0, 0.7071, 0, 0.7071] is +90 deg about Y (facing -X).
        assert!((xyzw_to_yaw([0.0, std::f32::consts::FRAC_1_SQRT_2, 0.0, std::f32::consts::FRAC_1_SQRT_2]) - std::f32::consts::FRAC_PI_2).abs() < 1e-5);
        assert!((yaw_towards([0.0, 0.0], [-1.0, 0.0]) - std::f32::consts::FRAC_PI_2).abs() < 1e-6);
    }
}
