//! The robot cell: its configuration ([`config`]) and the [`Cell`] built from it, which holds
//! the compiled robot with the tool applied, the perception setup, and the view
//! configurations, ready for the planner and the controller.

pub mod calibration_plan;
pub mod config;
pub mod controller;
pub mod pick;
pub mod scene;

pub use config::{
    BinConfig, CameraConfig, CellConfig, CollisionConfig, ConfigProblems, Gripper, JointRateLimits,
    MotionConfig, ObstacleConfig, RobotSpec, SegmentLimits, ToolConfig, ViewPose, ViewPoseSpec,
};
pub use controller::{
    run_controller, Attempt, CellIo, ControllerError, ControllerSettings, Event, Execution,
    GripSensor, IoError, Perception, PickOutcome, RunReport, StopReason,
};
pub use pick::{
    plan_nudge, plan_pick, plan_settings, NudgePlan, NudgeSettings, ObjectAlternatives, PickMotion,
    PickPlan, RejectedCandidate,
};
pub use scene::{
    check_grasp_motion, check_motion, check_motion_holding, collision_scene, held_object,
    neighbour_shapes, tool_geometry, CellScene, HeldObject, HeldSegmentCheck, MotionCollision,
    PhaseRunCheck, SegmentSweep,
};

use crate::ik::{solve_ik, IkSettings, Workspace};
use crate::kinematics::{base_T_flange, forward_kinematics, Data};
use crate::model::{BuiltinRobot, RobotModel, ShapeGeometry};
use crate::perception::synthetic::{self, SceneObject, SyntheticCapture, SyntheticSettings};
use crate::perception::{CameraMount, PerceptionSetup, PinholeCamera, ShapePrimitive};
use crate::spatial::Pose;
use nalgebra::{Point3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::Path;

/// The cells of the three seeds, compiled in so `--cell NAME` works anywhere.
pub const BUILTIN_CELLS: [(&str, &str); 3] = [
    (
        "aubo_i3_bobbins",
        include_str!("../../cell_configs/aubo_i3_bobbins.toml"),
    ),
    (
        "panda_auto_parts",
        include_str!("../../cell_configs/panda_auto_parts.toml"),
    ),
    (
        "denso_vs6556_usb_packs",
        include_str!("../../cell_configs/denso_vs6556_usb_packs.toml"),
    ),
];

/// The default cell (seed 000).
pub const DEFAULT_CELL: &str = "aubo_i3_bobbins";

pub fn builtin_cell_names() -> Vec<&'static str> {
    BUILTIN_CELLS.iter().map(|(n, _)| *n).collect()
}

#[derive(Debug, thiserror::Error)]
pub enum CellError {
    #[error("{0}")]
    Config(#[from] ConfigProblems),
    #[error("cell '{cell}': {problems}", problems = .problems.join("; "))]
    Build { cell: String, problems: Vec<String> },
    #[error("'{0}' is neither a config file nor a built-in cell ({known})", known = builtin_cell_names().join(", "))]
    Unknown(String),
}

/// A cell ready to run.
#[derive(Debug, Clone)]
pub struct Cell {
    pub config: CellConfig,
    /// Base → flange chain with the TCP offset applied.
    pub robot: RobotModel,
    pub perception: PerceptionSetup,
    pub world_T_base: Pose,
    /// Joint values of each view pose (TCP view poses solved by IK), in config order.
    pub view_configurations: Vec<Vec<f64>>,
}

impl Cell {
    /// A config file path, or the name of a built-in cell.
    pub fn resolve(arg: &str) -> Result<Cell, CellError> {
        let path = Path::new(arg);
        if path.is_file() {
            return Cell::new(CellConfig::load(path)?);
        }
        if let Some((name, text)) = BUILTIN_CELLS.iter().find(|(n, _)| *n == arg) {
            return Cell::new(CellConfig::from_str_in(
                text,
                &format!("built-in cell {name}"),
                None,
            )?);
        }
        Err(CellError::Unknown(arg.to_string()))
    }

    /// Builds the robot, the perception setup and the view configurations; every problem found
    /// is reported at once (the view poses only when the robot loaded).
    pub fn new(config: CellConfig) -> Result<Cell, CellError> {
        let fail = |problems: Vec<String>| CellError::Build {
            cell: config.name.clone(),
            problems,
        };
        let mut problems = Vec::new();
        let robot = match Self::load_robot(&config) {
            Ok(r) => Some(r),
            Err(p) => {
                problems.push(p);
                None
            }
        };
        let world_T_base = config.world_T_base;
        let up_base = world_T_base.rotation.inverse() * Vector3::z();
        let pc = &config.perception;
        let pixel_map = config.camera.depth.as_ref().map(|d| {
            d.rgb_to_depth.unwrap_or_else(|| {
                crate::perception::PixelMap::between(&config.camera.camera, &d.camera)
            })
        });
        let perception = PerceptionSetup::new(
            config.object.clone(),
            config.camera.mount,
            pc.filters,
            pc.depth_lookup,
            pc.triples,
            pc.axisymmetric,
            pc.planar,
            pixel_map,
            config.review,
            crate::perception::camera::DepthRange {
                min: config.camera.min_depth,
                max: config.camera.max_depth,
            },
            config.motion.approach_distance,
            up_base,
        )
        .map_err(|e| match e {
            crate::perception::PerceptionError::Setup { problems } => problems,
            other => vec![other.to_string()],
        });
        let (robot, perception) = match (robot, perception) {
            (Some(r), Ok(p)) => (r, p),
            (_, p) => {
                problems.extend(p.err().unwrap_or_default());
                return Err(fail(problems));
            }
        };
        let mut view_configurations = Vec::new();
        let mut ws = Workspace::new(&robot);
        for (i, v) in config.view_poses.iter().enumerate() {
            match &v.pose {
                ViewPoseSpec::Joints(q) => {
                    if q.len() != robot.dof() {
                        problems.push(format!(
                            "view_poses[{i}].q: the robot has {} joints ({}), got {} values",
                            robot.dof(),
                            robot.joint_names.join(", "),
                            q.len()
                        ));
                    } else if let Some((j, x)) = robot.first_limit_violation(q) {
                        problems.push(format!(
                            "view_poses[{i}].q[{j}]: joint '{}' = {x} is outside its limits [{}, {}]",
                            robot.joint_names[j], robot.limits[j].lower, robot.limits[j].upper
                        ));
                    } else {
                        view_configurations.push(q.clone());
                    }
                }
                ViewPoseSpec::Tcp(target) => {
                    match solve_ik(&robot, &mut ws, target, &robot.mid_configuration(), &IkSettings::default()) {
                        Ok(r) if r.success() => view_configurations.push(r.q),
                        Ok(r) => problems.push(format!(
                            "view_poses[{i}].base_T_tcp: not reachable within the joint limits (best: {:.2e} m, {:.2e} rad)",
                            r.position_error_m, r.orientation_error_rad
                        )),
                        Err(e) => problems.push(format!("view_poses[{i}].base_T_tcp: {e}")),
                    }
                }
            }
        }
        if !problems.is_empty() {
            return Err(fail(problems));
        }
        Ok(Cell {
            config,
            robot,
            perception,
            world_T_base,
            view_configurations,
        })
    }

    /// The configured robot with the tool's TCP, or the problem with its key path.
    fn load_robot(config: &CellConfig) -> Result<RobotModel, String> {
        let robot = match &config.robot {
            RobotSpec::Builtin { name } => BuiltinRobot::find(name)
                .ok_or_else(|| format!("robot.builtin: unknown robot '{name}'"))?
                .load(),
            RobotSpec::Urdf {
                path, base, tip, ..
            } => RobotModel::from_urdf_file(path, base, tip),
        }
        .map_err(|e| format!("robot: {e}"))?;
        let mut robot = robot
            .with_tcp(&config.tool.flange_T_tcp)
            .map_err(|e| format!("tool.flange_T_tcp: {e}"))?;
        if let RobotSpec::Urdf { joint_limits, .. } = &config.robot {
            for (name, l) in joint_limits {
                let i = robot
                    .joint_names
                    .iter()
                    .position(|n| n == name)
                    .ok_or_else(|| {
                        format!(
                            "robot.joint_limits.{name}: no joint '{name}' on the chain (joints: {})",
                            robot.joint_names.join(", ")
                        )
                    })?;
                robot.limits[i].acceleration = Some(l.acceleration);
                robot.limits[i].jerk = l.jerk;
            }
        }
        Ok(robot)
    }

    pub fn base_T_world(&self) -> Pose {
        self.world_T_base.inverse()
    }

    /// The cell's up direction (world z) in base axes.
    pub fn up_base(&self) -> Vector3<f64> {
        self.perception.up_base
    }

    pub fn base_T_bin(&self) -> Pose {
        self.base_T_world() * self.config.bin.world_T_bin
    }

    pub fn base_T_flange(&self, q: &[f64]) -> Option<Pose> {
        let mut data = Data::new(&self.robot);
        base_T_flange(&self.robot, &mut data, q).ok()
    }

    pub fn base_T_tcp(&self, q: &[f64]) -> Option<Pose> {
        let mut data = Data::new(&self.robot);
        forward_kinematics(&self.robot, &mut data, q)
            .ok()
            .map(|r| r.to_pose())
    }

    /// The camera pose at configuration q (fixed cameras ignore q).
    pub fn base_T_cam(&self, q: &[f64]) -> Option<Pose> {
        match self.config.camera.mount {
            CameraMount::EyeInHand { flange_T_cam } => {
                self.base_T_flange(q).map(|f| f * flange_T_cam)
            }
            CameraMount::EyeToHand { base_T_cam } => Some(base_T_cam),
        }
    }

    /// The bin as boxes (floor and four walls), posed in the base frame.
    pub fn bin_primitives_base(&self) -> Vec<ShapePrimitive> {
        let b = &self.config.bin;
        let base_T_bin = self.base_T_bin();
        let (lx, ly, t, h, f) = (
            b.inner_size[0],
            b.inner_size[1],
            b.wall_thickness,
            b.height,
            b.floor_thickness,
        );
        let boxed = |size: [f64; 3], c: [f64; 3]| ShapePrimitive {
            geometry: ShapeGeometry::Box { size },
            object_T_shape: base_T_bin
                * Pose::from_parts(
                    Translation3::new(c[0], c[1], c[2]),
                    UnitQuaternion::identity(),
                ),
        };
        vec![
            boxed([lx + 2.0 * t, ly + 2.0 * t, f], [0.0, 0.0, -0.5 * f]),
            boxed([t, ly + 2.0 * t, h], [0.5 * (lx + t), 0.0, 0.5 * h]),
            boxed([t, ly + 2.0 * t, h], [-0.5 * (lx + t), 0.0, 0.5 * h]),
            boxed([lx, t, h], [0.0, 0.5 * (ly + t), 0.5 * h]),
            boxed([lx, t, h], [0.0, -0.5 * (ly + t), 0.5 * h]),
        ]
    }

    /// A top-down grasp pose (approach straight down, x along the bin's x) at a point of the
    /// bin given in bin coordinates.
    pub fn top_down_pose_in_bin(&self, x: f64, y: f64, z: f64) -> Pose {
        let base_T_bin = self.base_T_bin();
        let p = base_T_bin * Point3::new(x, y, z);
        let down = -self.up_base();
        let bx = base_T_bin.rotation * Vector3::x();
        let x_axis = (bx - down * bx.dot(&down)).normalize();
        let y_axis = down.cross(&x_axis);
        crate::perception::model::frame_from_axes(&p.coords, &x_axis, &y_axis, &down)
    }

    /// Random resting poses of `n` objects dropped into the bin (world frame): random position
    /// and yaw, a tilt of at most `max_tilt` rad, each resting on the floor or on the objects
    /// already below it (a 5 mm height map of their sampled volumes). Seeded.
    pub fn random_bin_objects(&self, n: usize, max_tilt: f64, seed: u64) -> Vec<Pose> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let model = &self.config.object;
        // Points filling each primitive's bounding box, in the object frame.
        let samples: Vec<Vector3<f64>> = model
            .shape
            .iter()
            .flat_map(|s| {
                volume_samples(&s.geometry, 0.005)
                    .into_iter()
                    .map(move |c| (s.object_T_shape * Point3::from(c)).coords)
            })
            .collect();
        let radius = samples
            .iter()
            .map(|p| (p.x * p.x + p.y * p.y).sqrt())
            .fold(0.0, f64::max);
        let b = &self.config.bin;
        let (lx, ly) = (b.inner_size[0], b.inner_size[1]);
        let cell = 0.005;
        let (nx, ny) = (
            (lx / cell).ceil() as usize + 1,
            (ly / cell).ceil() as usize + 1,
        );
        let mut height = vec![0.0f64; nx * ny];
        let index = |x: f64, y: f64| -> usize {
            let i = (((x + 0.5 * lx) / cell).floor().max(0.0) as usize).min(nx - 1);
            let j = (((y + 0.5 * ly) / cell).floor().max(0.0) as usize).min(ny - 1);
            j * nx + i
        };
        let margin = radius;
        let (hx, hy) = ((0.5 * lx - margin).max(0.0), (0.5 * ly - margin).max(0.0));
        let mut poses = Vec::with_capacity(n);
        for _ in 0..n {
            // Of a few random drops, the object settles in the lowest (a crude stand-in for
            // sliding down into gaps).
            let mut best: Option<(f64, Pose, Vec<Vector3<f64>>)> = None;
            for _ in 0..24 {
                let x = rng.random_range(-hx..=hx);
                let y = rng.random_range(-hy..=hy);
                let yaw = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
                let tilt = rng.random_range(0.0..=max_tilt.max(0.0));
                let tilt_dir = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
                let rot = UnitQuaternion::from_axis_angle(
                    &nalgebra::Unit::new_normalize(Vector3::new(
                        tilt_dir.cos(),
                        tilt_dir.sin(),
                        0.0,
                    )),
                    tilt,
                ) * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw);
                let pts: Vec<Vector3<f64>> = samples
                    .iter()
                    .map(|p| rot * p + Vector3::new(x, y, 0.0))
                    .collect();
                // Lowest lift that keeps every sampled point above the height map.
                let z = pts
                    .iter()
                    .map(|p| height[index(p.x, p.y)] - p.z)
                    .fold(f64::NEG_INFINITY, f64::max);
                if best.as_ref().is_none_or(|(bz, _, _)| z < *bz) {
                    best = Some((z, Pose::from_parts(Translation3::new(x, y, z), rot), pts));
                }
            }
            let Some((z, bin_T_object, pts)) = best else {
                break;
            };
            for p in &pts {
                let k = index(p.x, p.y);
                height[k] = height[k].max(z + p.z);
            }
            poses.push(self.config.bin.world_T_bin * bin_T_object);
        }
        poses
    }

    /// Synthetic perception input of objects at `world_T_objects`, seen from configuration q,
    /// with the bin rendered in the depth image.
    pub fn synthetic_capture(
        &self,
        q: &[f64],
        world_T_objects: &[Pose],
        s: &SyntheticSettings,
    ) -> Option<SyntheticCapture> {
        let base_T_cam = self.base_T_cam(q)?;
        let cam_T_base = base_T_cam.inverse();
        let cam_T_world = cam_T_base * self.base_T_world();
        let objects: Vec<SceneObject> = world_T_objects
            .iter()
            .enumerate()
            .map(|(i, w)| SceneObject {
                id: i as u64,
                cam_T_object: cam_T_world * w,
            })
            .collect();
        let statics: Vec<ShapePrimitive> = self
            .bin_primitives_base()
            .into_iter()
            .map(|p| ShapePrimitive {
                object_T_shape: cam_T_base * p.object_T_shape,
                geometry: p.geometry,
            })
            .collect();
        let colour = self.config.camera.camera;
        let depth: Option<PinholeCamera> = self.config.camera.depth.as_ref().map(|d| d.camera);
        let flange = match self.config.camera.mount {
            CameraMount::EyeInHand { .. } => self.base_T_flange(q),
            CameraMount::EyeToHand { .. } => None,
        };
        let mut settings = s.clone();
        settings.min_depth = settings.min_depth.max(self.config.camera.min_depth);
        settings.max_depth = settings.max_depth.min(self.config.camera.max_depth);
        Some(synthetic::render(
            &self.config.object,
            &colour,
            depth.as_ref(),
            &objects,
            &statics,
            flange.as_ref(),
            &settings,
        ))
    }
}

/// A grid of points (spacing at most `step`) filling the bounding box of a primitive.
fn volume_samples(g: &ShapeGeometry, step: f64) -> Vec<Vector3<f64>> {
    let half = match g {
        ShapeGeometry::Box { size } => Vector3::new(size[0], size[1], size[2]) * 0.5,
        ShapeGeometry::Cylinder { radius, length } => Vector3::new(*radius, *radius, 0.5 * length),
        ShapeGeometry::Capsule { radius, length } => {
            Vector3::new(*radius, *radius, 0.5 * length + radius)
        }
        ShapeGeometry::Sphere { radius } => Vector3::new(*radius, *radius, *radius),
        ShapeGeometry::Mesh { .. } => return vec![],
    };
    let count = |h: f64| ((2.0 * h / step).ceil() as usize).max(1) + 1;
    let (cx, cy, cz) = (count(half.x), count(half.y), count(half.z));
    let at = |i: usize, n: usize, h: f64| -h + 2.0 * h * i as f64 / (n - 1) as f64;
    let mut out = Vec::with_capacity(cx * cy * cz);
    for i in 0..cx {
        for j in 0..cy {
            for k in 0..cz {
                out.push(Vector3::new(
                    at(i, cx, half.x),
                    at(j, cy, half.y),
                    at(k, cz, half.z),
                ));
            }
        }
    }
    out
}
