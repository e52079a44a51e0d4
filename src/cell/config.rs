//! The cell configuration, in TOML. Unknown keys are rejected and every problem is reported at
//! once with its key path: the file is parsed into a table, each key is read on its own (so one
//! bad value does not hide the next), then the values are checked together.
//!
//! Units: metres, radians, seconds; quaternions `[x, y, z, w]`, unit within 1e-6 (an error, not
//! silently normalised). Poses: `{ position = [x, y, z], quaternion_xyzw = [x, y, z, w] }`,
//! named `a_T_b` (maps points in frame b into frame a).

use crate::model::{builtin_names, BuiltinRobot, ShapeGeometry};
use crate::perception::{
    AxisymmetricSettings, CameraMount, EstimatorKind, Filters, GraspFrame, LookupSettings,
    ModelKeypoint, ObjectModel, PinholeCamera, PixelMap, PlanarSettings, PoseSpec, ReviewSettings,
    ShapePrimitive, Symmetry, TriplesSettings,
};
use crate::spatial::Pose;
use nalgebra::{Unit, Vector3};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use toml::{Table, Value};

#[derive(Debug, Clone, PartialEq)]
pub enum RobotSpec {
    /// One of [`crate::model::BUILTIN_ROBOTS`], base to flange.
    Builtin { name: String },
    /// A URDF file (resolved relative to the config file) and the chain to use.
    Urdf {
        path: PathBuf,
        base: String,
        tip: String,
        /// What URDF cannot hold, by joint name (`[robot.joint_limits.NAME]`).
        joint_limits: BTreeMap<String, JointRateLimits>,
    },
}

/// Acceleration and jerk limits of one joint of a URDF robot (`[robot.joint_limits.NAME]`):
/// plan checks every sample against them. Rad/s² and rad/s³ (m/s², m/s³ for a prismatic
/// joint); both must be positive and finite.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointRateLimits {
    pub acceleration: f64,
    /// Checked when given.
    pub jerk: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum Gripper {
    /// Two parallel fingers. `finger_size` = [width across the closing direction, thickness
    /// along it, length along the approach] (m).
    ParallelJaw {
        max_opening: f64,
        finger_size: [f64; 3],
        /// z of the fingertips in the TCP frame (m). 0 puts the tips at the TCP; a positive
        /// value lets the fingers reach past it, so that the pads, not the tip edges, close on
        /// a grasp point (a tube's axis).
        #[serde(default)]
        fingertip_z: f64,
        /// Squeeze force of each finger (N); 20 unless given.
        #[serde(default = "default_finger_force")]
        force: f64,
        /// Distance between the pads the fingers open to before a grasp (m); `max_opening`
        /// unless given. Narrower keeps the open fingers off features beside the grasp point
        /// (as a commanded width on a real hand); planning and the sim both use it.
        #[serde(default)]
        open_width: Option<f64>,
    },
    /// A suction cup of this diameter (m).
    Suction { diameter: f64 },
}

fn default_finger_force() -> f64 {
    20.0
}

#[derive(Debug, Clone, PartialEq)]
pub struct ToolConfig {
    pub flange_T_tcp: Pose,
    pub gripper: Gripper,
}

#[derive(Debug, Clone, PartialEq)]
pub struct DepthCameraConfig {
    /// The depth sensor's image size and intrinsics (same optical centre and axes as the
    /// colour camera).
    pub camera: PinholeCamera,
    /// Colour → depth pixel map; default `K_depth K_colour^-1`.
    pub rgb_to_depth: Option<PixelMap>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct CameraConfig {
    /// The colour camera (keypoints and boxes are in its pixels).
    pub camera: PinholeCamera,
    /// Depth is measured from `min_depth` to `max_depth` (m).
    pub min_depth: f64,
    pub max_depth: f64,
    pub mount: CameraMount,
    pub depth: Option<DepthCameraConfig>,
    /// Size [x, y, z] (m, optical frame) of the housing box behind the lens. An eye-in-hand
    /// camera defaults to [`DEFAULT_CAMERA_BODY_SIZE`]; a fixed camera is an obstacle only when
    /// given.
    pub body_size: Option<[f64; 3]>,
}

/// Housing of a RealSense D435 (90 × 25 × 25 mm), the default eye-in-hand camera body.
pub const DEFAULT_CAMERA_BODY_SIZE: [f64; 3] = [0.090, 0.025, 0.025];

/// A static obstacle of the cell besides the bin (a table, a camera mount), in the world frame.
#[derive(Debug, Clone, PartialEq)]
pub struct ObstacleConfig {
    pub name: String,
    pub world_T_obstacle: Pose,
    /// Box, cylinder, capsule or sphere (conventions of [`ShapeGeometry`]).
    pub shape: ShapeGeometry,
    /// Robot bodies that may touch it (e.g. the base link on its mounting table).
    pub allowed_contacts: Vec<String>,
}

/// Collision margins and the grasp-alternative search (`[collision]`; every key has a default).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CollisionConfig {
    /// Arm links, camera and tool against the bin walls and obstacles, along the whole motion
    /// and at the grasp pose (m).
    pub margin: f64,
    /// Between non-adjacent arm bodies (m).
    pub self_margin: f64,
    /// The tool against the bin floor near the grasp, where the object lies (m).
    pub floor_contact_margin: f64,
    /// The tool and camera against neighbouring objects' estimated shapes (m).
    pub neighbour_margin: f64,
    /// Largest tilt of the approach direction away from the nearest obstacle (rad).
    pub max_tilt: f64,
    /// Step of the tilts (rad).
    pub tilt_step: f64,
    /// Step of the rotations about an axisymmetric object's axis (rad).
    pub axial_step: f64,
    /// Motions planned per object, over the alternatives whose grasp pose is clear.
    pub max_motion_plans: u32,
    /// A grasp is refused when this many depth points lie inside the open tool (grown by
    /// `neighbour_margin`) along its final approach, other than points the target's estimated
    /// shape or the bin explain: something no model covers is in the way (a neighbour the
    /// detector missed, or found without a pose). 0 turns the check off.
    pub min_depth_points: u32,
    /// Points within this distance of the target's estimated shape or of the bin are explained
    /// by them (m): the estimate's error plus the depth noise.
    pub depth_point_tolerance: f64,
}

impl Default for CollisionConfig {
    fn default() -> Self {
        CollisionConfig {
            margin: 0.005,
            self_margin: 0.002,
            floor_contact_margin: 0.0005,
            neighbour_margin: 0.002,
            max_tilt: 30f64.to_radians(),
            tilt_step: 5f64.to_radians(),
            axial_step: 15f64.to_radians(),
            max_motion_plans: 6,
            min_depth_points: 5,
            depth_point_tolerance: 0.004,
        }
    }
}

impl CollisionConfig {
    pub fn problems(&self, what: &str) -> Vec<String> {
        let mut p = Vec::new();
        for (n, v) in [
            ("margin", self.margin),
            ("self_margin", self.self_margin),
            ("floor_contact_margin", self.floor_contact_margin),
            ("neighbour_margin", self.neighbour_margin),
            ("tilt_step", self.tilt_step),
            ("depth_point_tolerance", self.depth_point_tolerance),
        ] {
            if !(v.is_finite() && v > 0.0) {
                p.push(format!("{what}.{n}: must be positive, got {v}"));
            }
        }
        let half_pi = std::f64::consts::FRAC_PI_2;
        if !(self.max_tilt.is_finite() && (0.0..half_pi).contains(&self.max_tilt)) {
            p.push(format!(
                "{what}.max_tilt: must be in [0, pi/2) rad, got {}",
                self.max_tilt
            ));
        }
        if !(self.axial_step.is_finite()
            && self.axial_step > 0.0
            && self.axial_step <= std::f64::consts::PI)
        {
            p.push(format!(
                "{what}.axial_step: must be in (0, pi] rad, got {}",
                self.axial_step
            ));
        }
        if self.max_motion_plans == 0 {
            p.push(format!("{what}.max_motion_plans: must be at least 1"));
        }
        p
    }
}

/// An open box. `world_T_bin` is the centre of the inner floor surface, z up out of the bin;
/// the inner size runs along its x and y.
#[derive(Debug, Clone, PartialEq)]
pub struct BinConfig {
    pub world_T_bin: Pose,
    pub inner_size: [f64; 2],
    pub wall_thickness: f64,
    /// Wall height above the inner floor (m).
    pub height: f64,
    /// Floor thickness below the inner floor (m).
    pub floor_thickness: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub enum ViewPoseSpec {
    /// Joint values (rad or m), in the robot's joint order.
    Joints(Vec<f64>),
    /// TCP pose in the base frame, reached by IK.
    Tcp(Pose),
}

#[derive(Debug, Clone, PartialEq)]
pub struct ViewPose {
    pub name: String,
    pub pose: ViewPoseSpec,
}

/// Cartesian limits of one motion segment (issue 4: the fast far segment view → approach and
/// the slow near segment approach → grasp). Linear in m/s and m/s², angular in rad/s, rad/s².
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SegmentLimits {
    pub max_linear_velocity: f64,
    pub max_linear_acceleration: f64,
    pub max_angular_velocity: f64,
    pub max_angular_acceleration: f64,
    /// Fixed duration of the segment (s); when absent it follows from the limits.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duration: Option<f64>,
}

impl SegmentLimits {
    pub const FAR_DEFAULT: SegmentLimits = SegmentLimits {
        max_linear_velocity: 0.5,
        max_linear_acceleration: 1.0,
        max_angular_velocity: 1.0,
        max_angular_acceleration: 2.0,
        duration: None,
    };
    pub const NEAR_DEFAULT: SegmentLimits = SegmentLimits {
        max_linear_velocity: 0.05,
        max_linear_acceleration: 0.25,
        max_angular_velocity: 0.3,
        max_angular_acceleration: 0.6,
        duration: None,
    };

    fn problems(&self, what: &str) -> Vec<String> {
        let mut p = Vec::new();
        for (n, v) in [
            ("max_linear_velocity", self.max_linear_velocity),
            ("max_linear_acceleration", self.max_linear_acceleration),
            ("max_angular_velocity", self.max_angular_velocity),
            ("max_angular_acceleration", self.max_angular_acceleration),
        ] {
            if !(v.is_finite() && v > 0.0) {
                p.push(format!("{what}.{n}: must be positive, got {v}"));
            }
        }
        if let Some(d) = self.duration {
            if !(d.is_finite() && d > 0.0) {
                p.push(format!("{what}.duration: must be positive, got {d}"));
            }
        }
        p
    }
}

/// Which way the TCP leaves the grasp (`[motion] lift`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LiftMode {
    /// Back out along the approach axis (fingers around a part must).
    Approach,
    /// Straight up, against gravity (a suction cup may: a tilted part then does not drag along
    /// a wall it leans on).
    Up,
}

/// What the motion planner reads (issue 4).
#[derive(Debug, Clone, PartialEq)]
pub struct MotionConfig {
    /// Distance of the approach point from the grasp, back along the grasp z axis (m, seed 001:
    /// 0.10).
    pub approach_distance: f64,
    /// Retreat after the grasp (m).
    pub lift_distance: f64,
    /// Direction of that retreat.
    pub lift: LiftMode,
    /// CLIK / controller rate (Hz, default 1000).
    pub controller_rate_hz: f64,
    /// View → approach point.
    pub far: SegmentLimits,
    /// Approach point → grasp, and the lift.
    pub near: SegmentLimits,
}

#[derive(Debug, Clone, PartialEq)]
pub struct PerceptionConfig {
    pub filters: Filters,
    pub depth_lookup: LookupSettings,
    pub triples: TriplesSettings,
    pub axisymmetric: AxisymmetricSettings,
    pub planar: PlanarSettings,
}

#[derive(Debug, Clone, PartialEq)]
pub struct CellConfig {
    pub name: String,
    pub description: String,
    /// Directory of the config file (None for built-in or in-memory configs).
    pub base_dir: Option<PathBuf>,
    pub robot: RobotSpec,
    pub world_T_base: Pose,
    pub tool: ToolConfig,
    pub camera: CameraConfig,
    pub bin: BinConfig,
    pub view_poses: Vec<ViewPose>,
    pub motion: MotionConfig,
    pub object: ObjectModel,
    pub perception: PerceptionConfig,
    pub review: ReviewSettings,
    /// Static obstacles besides the bin (`[[obstacles]]`).
    pub obstacles: Vec<ObstacleConfig>,
    pub collision: CollisionConfig,
}

/// Reads one table, remembering which keys were used so the rest can be reported as unknown.
struct Section<'a> {
    table: &'a Table,
    path: String,
    used: BTreeSet<String>,
}

fn join(path: &str, key: &str) -> String {
    if path.is_empty() {
        key.to_string()
    } else {
        format!("{path}.{key}")
    }
}

fn one_line(e: impl std::fmt::Display) -> String {
    e.to_string()
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
}

impl<'a> Section<'a> {
    fn new(table: &'a Table, path: &str) -> Section<'a> {
        Section {
            table,
            path: path.to_string(),
            used: BTreeSet::new(),
        }
    }

    fn raw(&mut self, key: &str) -> Option<&'a Value> {
        self.used.insert(key.to_string());
        self.table.get(key)
    }

    fn opt<T: DeserializeOwned>(&mut self, p: &mut Vec<String>, key: &str) -> Option<T> {
        let v = self.raw(key)?;
        match v.clone().try_into::<T>() {
            Ok(t) => Some(t),
            Err(e) => {
                p.push(format!("{}: {}", join(&self.path, key), one_line(e)));
                None
            }
        }
    }

    fn req<T: DeserializeOwned>(&mut self, p: &mut Vec<String>, key: &str) -> Option<T> {
        if !self.table.contains_key(key) {
            self.used.insert(key.to_string());
            p.push(format!("{}: missing", join(&self.path, key)));
            return None;
        }
        self.opt(p, key)
    }

    fn pose(&mut self, p: &mut Vec<String>, key: &str, required: bool) -> Option<Pose> {
        let spec: PoseSpec = if required {
            self.req(p, key)?
        } else {
            self.opt(p, key)?
        };
        match spec {
            PoseSpec::Matrix(_) => {
                p.push(format!(
                    "{}: write poses as {{ position = [x, y, z], quaternion_xyzw = [x, y, z, w] }}",
                    join(&self.path, key)
                ));
                None
            }
            s => match s.to_pose(&join(&self.path, key)) {
                Ok(pose) => Some(pose),
                Err(e) => {
                    p.push(e.to_string());
                    None
                }
            },
        }
    }

    fn table(&mut self, p: &mut Vec<String>, key: &str, required: bool) -> Option<Section<'a>> {
        let path = join(&self.path, key);
        match self.raw(key) {
            None => {
                if required {
                    p.push(format!("{path}: missing section"));
                }
                None
            }
            Some(Value::Table(t)) => Some(Section::new(t, &path)),
            Some(other) => {
                p.push(format!(
                    "{path}: expected a table, got {}",
                    other.type_str()
                ));
                None
            }
        }
    }

    fn tables(&mut self, p: &mut Vec<String>, key: &str) -> Vec<Section<'a>> {
        let path = join(&self.path, key);
        match self.raw(key) {
            None => Vec::new(),
            Some(Value::Array(a)) => a
                .iter()
                .enumerate()
                .filter_map(|(i, v)| match v {
                    Value::Table(t) => Some(Section::new(t, &format!("{path}[{i}]"))),
                    other => {
                        p.push(format!(
                            "{path}[{i}]: expected a table, got {}",
                            other.type_str()
                        ));
                        None
                    }
                })
                .collect(),
            Some(other) => {
                p.push(format!(
                    "{path}: expected an array of tables ([[{key}]]), got {}",
                    other.type_str()
                ));
                Vec::new()
            }
        }
    }

    /// Reports the keys nobody read.
    fn finish(self, p: &mut Vec<String>) {
        for k in self.table.keys() {
            if !self.used.contains(k) {
                let expected: Vec<&str> = self.used.iter().map(String::as_str).collect();
                p.push(format!(
                    "{}: unknown key (expected one of: {})",
                    join(&self.path, k),
                    expected.join(", ")
                ));
            }
        }
    }
}

/// A settings table whose every field has a default: each key is merged into the defaults on
/// its own, so each bad or unknown key gives its own problem.
fn settings<T: DeserializeOwned + Serialize + Default>(
    p: &mut Vec<String>,
    parent: &mut Section,
    key: &str,
) -> T {
    let path = join(&parent.path, key);
    let Some(v) = parent.raw(key) else {
        return T::default();
    };
    let Value::Table(user) = v else {
        p.push(format!("{path}: expected a table, got {}", v.type_str()));
        return T::default();
    };
    let defaults = match Value::try_from(T::default()) {
        Ok(Value::Table(t)) => t,
        _ => Table::new(),
    };
    let mut merged = defaults.clone();
    let mut ok = true;
    for (k, val) in user {
        let mut one = defaults.clone();
        one.insert(k.clone(), val.clone());
        match Value::Table(one).try_into::<T>() {
            Ok(_) => {
                merged.insert(k.clone(), val.clone());
            }
            Err(e) => {
                ok = false;
                let msg = one_line(e);
                if msg.contains("unknown field") {
                    p.push(format!("{path}.{k}: unknown key ({msg})"));
                } else {
                    p.push(format!("{path}.{k}: {msg}"));
                }
            }
        }
    }
    if !ok {
        return T::default();
    }
    match Value::Table(merged).try_into::<T>() {
        Ok(t) => t,
        Err(e) => {
            p.push(format!("{path}: {}", one_line(e)));
            T::default()
        }
    }
}

#[derive(Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
enum SymmetryToml {
    None,
    Axisymmetric { axis: [f64; 3] },
    PlanarTwoSided { thickness: f64 },
}

#[derive(Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
enum ShapeToml {
    Box { size: [f64; 3] },
    Cylinder { radius: f64, length: f64 },
    Capsule { radius: f64, length: f64 },
    Sphere { radius: f64 },
}

/// The errors of a config: every problem, each with its key path.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigProblems {
    pub origin: String,
    pub problems: Vec<String>,
}

impl std::fmt::Display for ConfigProblems {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {} problem(s):", self.origin, self.problems.len())?;
        for p in &self.problems {
            write!(f, "\n  {p}")?;
        }
        Ok(())
    }
}

impl std::error::Error for ConfigProblems {}

fn vec3(v: [f64; 3]) -> Vector3<f64> {
    Vector3::new(v[0], v[1], v[2])
}

impl CellConfig {
    /// Reads a config file; a relative URDF path is taken relative to the file.
    pub fn load(path: &Path) -> Result<CellConfig, ConfigProblems> {
        let text = std::fs::read_to_string(path).map_err(|e| ConfigProblems {
            origin: path.display().to_string(),
            problems: vec![format!("cannot read: {e}")],
        })?;
        let dir = path.parent().map(|d| {
            if d.as_os_str().is_empty() {
                PathBuf::from(".")
            } else {
                d.to_path_buf()
            }
        });
        Self::from_str_in(&text, &path.display().to_string(), dir)
    }

    /// Parses config text; relative URDF paths are relative to `base_dir` (an error without one).
    pub fn from_str_in(
        text: &str,
        origin: &str,
        base_dir: Option<PathBuf>,
    ) -> Result<CellConfig, ConfigProblems> {
        let fail = |problems: Vec<String>| ConfigProblems {
            origin: origin.to_string(),
            problems,
        };
        let table: Table = text
            .parse()
            .map_err(|e: toml::de::Error| fail(vec![e.to_string().trim_end().to_string()]))?;
        let mut p = Vec::new();
        let cfg = parse(&table, base_dir, &mut p);
        match cfg {
            Some(c) if p.is_empty() => {
                let sem = c.problems();
                if sem.is_empty() {
                    Ok(c)
                } else {
                    Err(fail(sem))
                }
            }
            _ => Err(fail(p)),
        }
    }

    /// Semantic checks of a parsed config.
    pub fn problems(&self) -> Vec<String> {
        let mut p = Vec::new();
        match &self.robot {
            RobotSpec::Builtin { name } => {
                if BuiltinRobot::find(name).is_none() {
                    p.push(format!(
                        "robot.builtin: unknown robot '{name}' (built-in: {})",
                        builtin_names().join(", ")
                    ));
                }
            }
            RobotSpec::Urdf { path, .. } => {
                if !path.is_file() {
                    p.push(format!(
                        "robot.urdf: file {} does not exist",
                        path.display()
                    ));
                }
            }
        }
        match &self.tool.gripper {
            Gripper::ParallelJaw {
                max_opening,
                finger_size,
                fingertip_z,
                force,
                open_width,
            } => {
                if let Some(w) = open_width {
                    if !(w.is_finite() && *w > 0.0 && *w <= *max_opening) {
                        p.push(format!(
                            "tool.gripper.open_width: must be in (0, max_opening = \
                             {max_opening}], got {w}"
                        ));
                    }
                }
                if !(force.is_finite() && *force > 0.0) {
                    p.push(format!(
                        "tool.gripper.force: must be positive (N), got {force}"
                    ));
                }
                if !fingertip_z.is_finite() || fingertip_z.abs() >= finger_size[2] {
                    p.push(format!(
                        "tool.gripper.fingertip_z: must be finite and shorter than the finger \
                         length {}, got {fingertip_z}",
                        finger_size[2]
                    ));
                }
                if !(max_opening.is_finite() && *max_opening > 0.0) {
                    p.push(format!(
                        "tool.gripper.max_opening: must be positive, got {max_opening}"
                    ));
                }
                if !finger_size.iter().all(|v| v.is_finite() && *v > 0.0) {
                    p.push(format!(
                        "tool.gripper.finger_size: sizes must be positive, got {finger_size:?}"
                    ));
                }
            }
            Gripper::Suction { diameter } => {
                if !(diameter.is_finite() && *diameter > 0.0) {
                    p.push(format!(
                        "tool.gripper.diameter: must be positive, got {diameter}"
                    ));
                }
            }
        }
        p.extend(self.camera.camera.problems("camera"));
        let c = &self.camera;
        if !(c.min_depth.is_finite() && c.min_depth >= 0.0) {
            p.push(format!(
                "camera.min_depth: must be >= 0, got {}",
                c.min_depth
            ));
        }
        if !(c.max_depth.is_finite() && c.max_depth > c.min_depth) {
            p.push(format!(
                "camera.max_depth: must be above min_depth ({}), got {}",
                c.min_depth, c.max_depth
            ));
        }
        if let Some(d) = &c.depth {
            p.extend(d.camera.problems("camera.depth"));
            if let Some(m) = &d.rgb_to_depth {
                p.extend(m.problems("camera.depth.rgb_to_depth"));
            }
        }
        let b = &self.bin;
        if !b.inner_size.iter().all(|v| v.is_finite() && *v > 0.0) {
            p.push(format!(
                "bin.inner_size: sizes must be positive, got {:?}",
                b.inner_size
            ));
        }
        for (n, v) in [
            ("wall_thickness", b.wall_thickness),
            ("height", b.height),
            ("floor_thickness", b.floor_thickness),
        ] {
            if !(v.is_finite() && v > 0.0) {
                p.push(format!("bin.{n}: must be positive, got {v}"));
            }
        }
        if self.view_poses.is_empty() {
            p.push("view_poses: at least one [[view_poses]] is needed".into());
        }
        for (i, v) in self.view_poses.iter().enumerate() {
            if self.view_poses[..i].iter().any(|o| o.name == v.name) {
                p.push(format!("view_poses[{i}].name: duplicate name '{}'", v.name));
            }
            if let ViewPoseSpec::Joints(q) = &v.pose {
                if let Some(k) = q.iter().position(|x| !x.is_finite()) {
                    p.push(format!("view_poses[{i}].q[{k}]: not finite"));
                }
            }
        }
        let m = &self.motion;
        if !(m.approach_distance.is_finite() && m.approach_distance >= 0.0) {
            p.push(format!(
                "motion.approach_distance: must be >= 0, got {}",
                m.approach_distance
            ));
        }
        if !(m.lift_distance.is_finite() && m.lift_distance >= 0.0) {
            p.push(format!(
                "motion.lift_distance: must be >= 0, got {}",
                m.lift_distance
            ));
        }
        if !(m.controller_rate_hz.is_finite() && m.controller_rate_hz > 0.0) {
            p.push(format!(
                "motion.controller_rate_hz: must be positive, got {}",
                m.controller_rate_hz
            ));
        }
        p.extend(m.far.problems("motion.far"));
        p.extend(m.near.problems("motion.near"));
        p.extend(self.object.problems("object"));
        let pc = &self.perception;
        p.extend(pc.filters.problems("perception"));
        p.extend(pc.depth_lookup.problems("perception.depth_lookup"));
        p.extend(pc.triples.problems("perception.triples"));
        p.extend(pc.axisymmetric.problems("perception.axisymmetric"));
        p.extend(pc.planar.problems("perception.planar"));
        p.extend(self.review.problems("review"));
        if let Some(size) = self.camera.body_size {
            if !size.iter().all(|v| v.is_finite() && *v > 0.0) {
                p.push(format!(
                    "camera.body_size: sizes must be positive, got {size:?}"
                ));
            }
        }
        for (i, o) in self.obstacles.iter().enumerate() {
            let what = format!("obstacles[{i}]");
            if o.name.trim().is_empty() {
                p.push(format!("{what}.name: must not be empty"));
            } else if o.name.starts_with("bin.") || o.name == "camera.body" {
                p.push(format!(
                    "{what}.name: '{}' is reserved for the bin's parts and the camera body",
                    o.name
                ));
            }
            if self.obstacles[..i].iter().any(|x| x.name == o.name) {
                p.push(format!("{what}.name: duplicate obstacle name '{}'", o.name));
            }
            let dims: Vec<(&str, f64)> = match &o.shape {
                ShapeGeometry::Box { size } => {
                    vec![
                        ("size[0]", size[0]),
                        ("size[1]", size[1]),
                        ("size[2]", size[2]),
                    ]
                }
                ShapeGeometry::Cylinder { radius, length }
                | ShapeGeometry::Capsule { radius, length } => {
                    vec![("radius", *radius), ("length", *length)]
                }
                ShapeGeometry::Sphere { radius } => vec![("radius", *radius)],
                ShapeGeometry::Mesh { .. } => vec![],
            };
            for (n, v) in dims {
                if !(v.is_finite() && v > 0.0) {
                    p.push(format!("{what}.{n}: must be positive, got {v}"));
                }
            }
        }
        p.extend(self.collision.problems("collision"));
        p
    }
}

fn parse(root: &Table, base_dir: Option<PathBuf>, p: &mut Vec<String>) -> Option<CellConfig> {
    let mut top = Section::new(root, "");
    let name: Option<String> = top.req(p, "name");
    let description: String = top.opt(p, "description").unwrap_or_default();

    // [robot]
    let mut robot = None;
    let mut world_T_base = None;
    if let Some(mut s) = top.table(p, "robot", true) {
        let builtin: Option<String> = s.opt(p, "builtin");
        let urdf: Option<String> = s.opt(p, "urdf");
        let base: Option<String> = s.opt(p, "base");
        let tip: Option<String> = s.opt(p, "tip");
        let joint_limits = parse_joint_limits(&mut s, p);
        robot = match (builtin, urdf) {
            (Some(name), None) => {
                if base.is_some() || tip.is_some() {
                    p.push("robot.base, robot.tip: only for robot.urdf; built-in robots use base to flange".into());
                }
                if !joint_limits.is_empty() {
                    p.push("robot.joint_limits: only for robot.urdf; built-in robots take theirs from robots/limits.toml".into());
                }
                Some(RobotSpec::Builtin { name })
            }
            (None, Some(path)) => {
                match (base, tip) {
                    (Some(base), Some(tip)) => {
                        let rel = PathBuf::from(&path);
                        let resolved = if rel.is_absolute() {
                            Some(rel)
                        } else {
                            match &base_dir {
                                Some(d) => Some(d.join(rel)),
                                None => {
                                    p.push(format!(
                                    "robot.urdf: relative path '{path}' in a config that is not a file; give an absolute path"
                                ));
                                    None
                                }
                            }
                        };
                        resolved.map(|path| RobotSpec::Urdf {
                            path,
                            base,
                            tip,
                            joint_limits,
                        })
                    }
                    _ => {
                        p.push("robot.base, robot.tip: a URDF needs the base and tip links of the chain".into());
                        None
                    }
                }
            }
            (Some(_), Some(_)) => {
                p.push("robot: give either builtin or urdf, not both".into());
                None
            }
            (None, None) => {
                p.push("robot: give builtin = \"NAME\" or urdf = \"PATH\"".into());
                None
            }
        };
        world_T_base = s.pose(p, "world_T_base", true);
        s.finish(p);
    }

    // [tool]
    let mut tool = None;
    if let Some(mut s) = top.table(p, "tool", true) {
        let flange_T_tcp = s.pose(p, "flange_T_tcp", true);
        let gripper: Option<Gripper> = s.req(p, "gripper");
        s.finish(p);
        if let (Some(flange_T_tcp), Some(gripper)) = (flange_T_tcp, gripper) {
            tool = Some(ToolConfig {
                flange_T_tcp,
                gripper,
            });
        }
    }

    // [camera]
    let mut camera = None;
    if let Some(mut s) = top.table(p, "camera", true) {
        let width: Option<u32> = s.req(p, "width");
        let height: Option<u32> = s.req(p, "height");
        let fx: Option<f64> = s.req(p, "fx");
        let fy: Option<f64> = s.req(p, "fy");
        let cx: Option<f64> = s.req(p, "cx");
        let cy: Option<f64> = s.req(p, "cy");
        let min_depth: f64 = s.opt(p, "min_depth").unwrap_or(0.0);
        let max_depth: f64 = s.opt(p, "max_depth").unwrap_or(10.0);
        let body_size: Option<[f64; 3]> = s.opt(p, "body_size");
        let in_hand = s.pose(p, "flange_T_cam", false);
        let fixed = s.pose(p, "base_T_cam", false);
        let mount = match (
            s.table.contains_key("flange_T_cam"),
            s.table.contains_key("base_T_cam"),
        ) {
            (true, true) => {
                p.push(
                    "camera: give flange_T_cam (eye-in-hand) or base_T_cam (eye-to-hand), not both"
                        .into(),
                );
                None
            }
            (false, false) => {
                p.push(
                    "camera: missing flange_T_cam (eye-in-hand) or base_T_cam (eye-to-hand)".into(),
                );
                None
            }
            _ => in_hand
                .map(|flange_T_cam| CameraMount::EyeInHand { flange_T_cam })
                .or(fixed.map(|base_T_cam| CameraMount::EyeToHand { base_T_cam })),
        };
        let mut depth = None;
        if let Some(mut d) = s.table(p, "depth", false) {
            let w: Option<u32> = d.req(p, "width");
            let h: Option<u32> = d.req(p, "height");
            let k: [Option<f64>; 4] = [
                d.req(p, "fx"),
                d.req(p, "fy"),
                d.req(p, "cx"),
                d.req(p, "cy"),
            ];
            let map: Option<PixelMap> = d.opt(p, "rgb_to_depth");
            d.finish(p);
            if let (Some(w), Some(h), [Some(fx), Some(fy), Some(cx), Some(cy)]) = (w, h, k) {
                depth = Some(DepthCameraConfig {
                    camera: PinholeCamera {
                        width: w,
                        height: h,
                        fx,
                        fy,
                        cx,
                        cy,
                    },
                    rgb_to_depth: map,
                });
            }
        }
        s.finish(p);
        if let (Some(width), Some(height), Some(fx), Some(fy), Some(cx), Some(cy), Some(mount)) =
            (width, height, fx, fy, cx, cy, mount)
        {
            camera = Some(CameraConfig {
                camera: PinholeCamera {
                    width,
                    height,
                    fx,
                    fy,
                    cx,
                    cy,
                },
                min_depth,
                max_depth,
                mount,
                depth,
                body_size: body_size.or(in_hand.map(|_| DEFAULT_CAMERA_BODY_SIZE)),
            });
        }
    }

    // [bin]
    let mut bin = None;
    if let Some(mut s) = top.table(p, "bin", true) {
        let world_T_bin = s.pose(p, "world_T_bin", true);
        let inner_size: Option<[f64; 2]> = s.req(p, "inner_size");
        let wall_thickness: Option<f64> = s.req(p, "wall_thickness");
        let height: Option<f64> = s.req(p, "height");
        let floor_thickness: f64 = s.opt(p, "floor_thickness").unwrap_or(0.005);
        s.finish(p);
        if let (Some(world_T_bin), Some(inner_size), Some(wall_thickness), Some(height)) =
            (world_T_bin, inner_size, wall_thickness, height)
        {
            bin = Some(BinConfig {
                world_T_bin,
                inner_size,
                wall_thickness,
                height,
                floor_thickness,
            });
        }
    }

    // [[view_poses]]
    let mut view_poses = Vec::new();
    let mut views_ok = true;
    for mut s in top.tables(p, "view_poses") {
        let name: Option<String> = s.req(p, "name");
        let q: Option<Vec<f64>> = s.opt(p, "q");
        let tcp = s.pose(p, "base_T_tcp", false);
        let has_q = s.table.contains_key("q");
        let has_tcp = s.table.contains_key("base_T_tcp");
        let path = s.path.clone();
        s.finish(p);
        let pose = match (has_q, has_tcp) {
            (true, false) => q.map(ViewPoseSpec::Joints),
            (false, true) => tcp.map(ViewPoseSpec::Tcp),
            (true, true) => {
                p.push(format!("{path}: give q or base_T_tcp, not both"));
                None
            }
            (false, false) => {
                p.push(format!(
                    "{path}: give q (joint values) or base_T_tcp (TCP pose in the base frame)"
                ));
                None
            }
        };
        match (name, pose) {
            (Some(name), Some(pose)) => view_poses.push(ViewPose { name, pose }),
            _ => views_ok = false,
        }
    }
    if !root.contains_key("view_poses") {
        p.push("view_poses: missing (add at least one [[view_poses]])".into());
    }

    // [motion]
    let mut motion = MotionConfig {
        approach_distance: 0.10,
        lift_distance: 0.10,
        lift: LiftMode::Approach,
        controller_rate_hz: 1000.0,
        far: SegmentLimits::FAR_DEFAULT,
        near: SegmentLimits::NEAR_DEFAULT,
    };
    if let Some(mut s) = top.table(p, "motion", false) {
        if let Some(v) = s.opt(p, "approach_distance") {
            motion.approach_distance = v;
        }
        if let Some(v) = s.opt(p, "lift_distance") {
            motion.lift_distance = v;
        }
        if let Some(v) = s.opt(p, "lift") {
            motion.lift = v;
        }
        if let Some(v) = s.opt(p, "controller_rate_hz") {
            motion.controller_rate_hz = v;
        }
        for (key, slot) in [("far", &mut motion.far), ("near", &mut motion.near)] {
            if let Some(mut seg) = s.table(p, key, false) {
                let mut get = |k: &str, v: &mut f64| {
                    if let Some(x) = seg.opt::<f64>(p, k) {
                        *v = x;
                    }
                };
                get("max_linear_velocity", &mut slot.max_linear_velocity);
                get("max_linear_acceleration", &mut slot.max_linear_acceleration);
                get("max_angular_velocity", &mut slot.max_angular_velocity);
                get(
                    "max_angular_acceleration",
                    &mut slot.max_angular_acceleration,
                );
                slot.duration = seg.opt(p, "duration");
                seg.finish(p);
            }
        }
        s.finish(p);
    }

    // [object]
    let object = top
        .table(p, "object", true)
        .and_then(|s| parse_object(s, p));

    // [perception]
    let mut perception = PerceptionConfig {
        filters: Filters::default(),
        depth_lookup: LookupSettings::default(),
        triples: TriplesSettings::default(),
        axisymmetric: AxisymmetricSettings::default(),
        planar: PlanarSettings::default(),
    };
    if let Some(mut s) = top.table(p, "perception", false) {
        perception.depth_lookup = settings(p, &mut s, "depth_lookup");
        perception.triples = settings(p, &mut s, "triples");
        perception.axisymmetric = settings(p, &mut s, "axisymmetric");
        perception.planar = settings(p, &mut s, "planar");
        // The remaining keys of [perception] are the filters.
        let mut rest = Table::new();
        for (k, v) in s.table {
            if !s.used.contains(k) {
                rest.insert(k.clone(), v.clone());
            }
        }
        let mut wrapper = Table::new();
        wrapper.insert("perception".into(), Value::Table(rest));
        let mut ws = Section::new(&wrapper, "");
        perception.filters = settings(p, &mut ws, "perception");
    }

    // [review]
    let review: ReviewSettings = settings(p, &mut top, "review");

    // [[obstacles]]
    let mut obstacles = Vec::new();
    let mut obstacles_ok = true;
    for mut o in top.tables(p, "obstacles") {
        let name: Option<String> = o.req(p, "name");
        let pose = o.pose(p, "world_T_obstacle", true);
        let allowed_contacts: Vec<String> = o.opt(p, "allowed_contacts").unwrap_or_default();
        let shape = shape_keys(&mut o, &["name", "world_T_obstacle", "allowed_contacts"], p);
        o.finish(p);
        match (name, pose, shape) {
            (Some(name), Some(world_T_obstacle), Some(shape)) => obstacles.push(ObstacleConfig {
                name,
                world_T_obstacle,
                shape,
                allowed_contacts,
            }),
            _ => obstacles_ok = false,
        }
    }

    // [collision]
    let collision: CollisionConfig = settings(p, &mut top, "collision");
    top.finish(p);

    Some(CellConfig {
        name: name?,
        description,
        base_dir,
        robot: robot?,
        world_T_base: world_T_base?,
        tool: tool?,
        camera: camera?,
        bin: bin?,
        view_poses: if views_ok { view_poses } else { return None },
        motion,
        object: object?,
        perception,
        review,
        obstacles: if obstacles_ok {
            obstacles
        } else {
            return None;
        },
        collision,
    })
}

/// The geometry keys of a shape table (`type` and its dimensions), read together as one tagged
/// table; `other` are the table's other keys.
/// `[robot.joint_limits.NAME]` tables: `acceleration` (required) and `jerk` (optional), each a
/// positive finite number. Joint names are checked against the chain when the cell is built.
fn parse_joint_limits(s: &mut Section, p: &mut Vec<String>) -> BTreeMap<String, JointRateLimits> {
    let mut out = BTreeMap::new();
    let Some(mut t) = s.table(p, "joint_limits", false) else {
        return out;
    };
    let table = t.table;
    for name in table.keys() {
        let Some(mut j) = t.table(p, name, true) else {
            continue;
        };
        let acceleration: Option<f64> = j.req(p, "acceleration");
        let jerk: Option<f64> = j.opt(p, "jerk");
        let path = j.path.clone();
        j.finish(p);
        let mut ok = true;
        for (key, v) in [("acceleration", acceleration), ("jerk", jerk)] {
            if let Some(v) = v.filter(|v| !(v.is_finite() && *v > 0.0)) {
                p.push(format!(
                    "{path}.{key}: must be a positive finite number (rad/s^{}, or m/s^{} for a prismatic joint), got {v}",
                    if key == "jerk" { 3 } else { 2 },
                    if key == "jerk" { 3 } else { 2 },
                ));
                ok = false;
            }
        }
        if let (Some(acceleration), true) = (acceleration, ok) {
            out.insert(name.clone(), JointRateLimits { acceleration, jerk });
        }
    }
    t.finish(p);
    out
}

fn shape_keys(s: &mut Section, other: &[&str], p: &mut Vec<String>) -> Option<ShapeGeometry> {
    // Keys that are no geometry key of any shape are left unread, so `finish` names them.
    const GEOMETRY: [&str; 4] = ["type", "size", "radius", "length"];
    let mut geo = Table::new();
    for (k, v) in s.table {
        if !other.contains(&k.as_str()) && GEOMETRY.contains(&k.as_str()) {
            geo.insert(k.clone(), v.clone());
            s.used.insert(k.clone());
        }
    }
    match Value::Table(geo).try_into::<ShapeToml>() {
        Ok(g) => Some(match g {
            ShapeToml::Box { size } => ShapeGeometry::Box { size },
            ShapeToml::Cylinder { radius, length } => ShapeGeometry::Cylinder { radius, length },
            ShapeToml::Capsule { radius, length } => ShapeGeometry::Capsule { radius, length },
            ShapeToml::Sphere { radius } => ShapeGeometry::Sphere { radius },
        }),
        Err(e) => {
            p.push(format!("{}: {}", s.path, one_line(e)));
            None
        }
    }
}

fn parse_object(mut s: Section, p: &mut Vec<String>) -> Option<ObjectModel> {
    let name: Option<String> = s.req(p, "name");
    let estimator: Option<EstimatorKind> = s.req(p, "estimator");
    let symmetry = match s.req::<SymmetryToml>(p, "symmetry") {
        Some(SymmetryToml::None) => Some(Symmetry::None),
        Some(SymmetryToml::Axisymmetric { axis }) => {
            let a = vec3(axis);
            if (a.norm() - 1.0).abs() > 1e-6 {
                p.push(format!(
                    "object.symmetry.axis: must be a unit vector, its norm is {}",
                    a.norm()
                ));
                None
            } else {
                Some(Symmetry::Axisymmetric {
                    axis: Unit::new_normalize(a),
                })
            }
        }
        Some(SymmetryToml::PlanarTwoSided { thickness }) => {
            Some(Symmetry::PlanarTwoSided { thickness })
        }
        None => None,
    };
    let mut ok = true;
    let mut keypoints = Vec::new();
    for mut k in s.tables(p, "keypoints") {
        let name: Option<String> = k.req(p, "name");
        let pos: Option<[f64; 3]> = k.req(p, "position");
        k.finish(p);
        match (name, pos) {
            (Some(name), Some(pos)) => keypoints.push(ModelKeypoint {
                name,
                position: vec3(pos),
            }),
            _ => ok = false,
        }
    }
    let mut grasps = Vec::new();
    for mut g in s.tables(p, "grasps") {
        let name: Option<String> = g.req(p, "name");
        let pose = g.pose(p, "object_T_grasp", true);
        let kp: Option<String> = g.opt(p, "keypoint");
        let path = g.path.clone();
        g.finish(p);
        let keypoint = match kp {
            None => Some(None),
            Some(n) => match keypoints.iter().position(|k| k.name == n) {
                Some(i) => Some(Some(i)),
                None => {
                    p.push(format!("{path}.keypoint: no keypoint named '{n}'"));
                    None
                }
            },
        };
        match (name, pose, keypoint) {
            (Some(name), Some(object_T_grasp), Some(keypoint)) => grasps.push(GraspFrame {
                name,
                object_T_grasp,
                keypoint,
            }),
            _ => ok = false,
        }
    }
    let mut shape = Vec::new();
    for mut sh in s.tables(p, "shape") {
        let path = sh.path.clone();
        let pose = sh
            .pose(p, "object_T_shape", false)
            .unwrap_or_else(Pose::identity);
        // The geometry keys are read together, as one tagged table.
        let mut geo = Table::new();
        for (k, v) in sh.table {
            if k != "object_T_shape" {
                geo.insert(k.clone(), v.clone());
                sh.used.insert(k.clone());
            }
        }
        match Value::Table(geo).try_into::<ShapeToml>() {
            Ok(g) => shape.push(ShapePrimitive {
                geometry: match g {
                    ShapeToml::Box { size } => ShapeGeometry::Box { size },
                    ShapeToml::Cylinder { radius, length } => {
                        ShapeGeometry::Cylinder { radius, length }
                    }
                    ShapeToml::Capsule { radius, length } => {
                        ShapeGeometry::Capsule { radius, length }
                    }
                    ShapeToml::Sphere { radius } => ShapeGeometry::Sphere { radius },
                },
                object_T_shape: pose,
            }),
            Err(e) => {
                p.push(format!("{path}: {}", one_line(e)));
                ok = false;
            }
        }
        sh.finish(p);
    }
    s.finish(p);
    if !ok {
        return None;
    }
    Some(ObjectModel {
        name: name?,
        keypoints,
        grasps,
        symmetry: symmetry?,
        estimator: estimator?,
        shape,
    })
}
