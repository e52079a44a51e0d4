//! The simulated cell: a rapier3d physics world with the bin and the objects, a simulated arm
//! (a rapier multibody driven by PD joint motors, or an ideal kinematic arm), its tool (a
//! parallel-jaw gripper or a suction cup) and a simulated RGB-D camera.
//!
//! The physics core (`world`, `arm`, `gripper`, `camera`) takes plain numbers (poses, sizes,
//! [`crate::model::ShapeGeometry`] primitives and a [`crate::model::RobotModel`]); `perceive`
//! and `faults` connect it to the `cell` and `perception` layers above.
//!
//! - [`world`]: [`SimWorld`], the bin, the table, objects dropped at seeded poses and settled.
//! - [`arm`]: [`SimArm`] (`command` → `step` → `read`), tracking statistics.
//! - [`gripper`]: [`ParallelJawSpec`], [`SuctionSpec`], the attached [`SimTool`] and the grasp
//!   check ([`GraspMonitor`], [`lift_and_hold`]).
//! - [`camera`]: [`SimCamera`], depth by ray casting, keypoints with occlusion tests.
//! - [`perceive`]: the sim world, arm, tool and camera built from a [`crate::cell::Cell`]
//!   ([`world_for_cell`], [`object_spec`], [`arm_for_cell`], [`tool_spec`], [`sim_camera`]),
//!   and [`to_perception`]: a [`Capture`] as a real detector and RGB-D sensor give it (a
//!   `perception::PerceptionInput`, the depth image in the colour camera's optical frame, its
//!   camera), with the truth per detection id. A depth resolution other than `[camera.depth]`'s
//!   needs [`cell_for_sensor`] (the colour → depth pixel map; a stale map is refused).
//! - [`faults`]: [`FaultConfig`] (the `--faults` TOML: keypoint noise and outliers, missing
//!   keypoints, depth noise and holes, hand-eye error, encoder noise, torque saturation, slip,
//!   perception dropout and garbage; all off by default) and the seeded [`FaultInjector`] the
//!   simulated cell calls, counting what it injected in [`FaultStats`].
//!
//! rapier3d 0.36 works in f32 and glam types (rapier3d-urdf only loads into the f32 build); the
//! crate's f64 nalgebra [`Pose`]s are converted at the edge of this module ([`to_rapier`],
//! [`from_rapier`]). Frames: `world` is the cell frame (z up, gravity along −z); the robot base
//! sits at `world_T_base`.
//!
//! rapier settings that matter, all in [`WorldSettings`] and measured on the seed scenes
//! (`tests/sim_physics.rs`, `benches/sim.rs`): `length_unit = 0.1`; contacts 250 Hz / damping
//! ratio 3 (rapier's 30 Hz / 10 let a 20 N grip sink the fingers through an 18 mm tube); contact
//! recycling off (its tolerance, 5 mm at this length unit, keeps stale points on centimetre
//! parts); a lost-contact repair pass (`sim::contacts`: thin parts of a pile lost contacts;
//! worst penetration over ten piles up to 5 mm without it, 0.3 mm with it); object cylinders as
//! 24-sided prisms (exact parry cylinders on their side roll away with growing speed); objects
//! as one collider per primitive (convex pairs, which the repair can check); 2 solver iterations
//! for the arm, 4 for islands with objects; arm links never sleep; the arm's URDF root fixed
//! (`make_roots_fixed`).
//!
//! Determinism: one seed, one result. Same seed ⇒ bit-identical settled poses (tested in one
//! process and compared across two). The world steps single-threaded; no rayon in rapier here.

pub mod arm;
pub mod calibration_target;
pub mod camera;
mod contacts;
pub mod episode;
pub mod faults;
pub mod gripper;
pub mod perceive;
pub mod world;

pub use arm::{ArmGains, ArmKind, ArmSettings, SimArm, StepReport, TrackingStats};
pub use camera::{
    CameraMount, CameraView, Capture, CaptureNoise, DetectionTruth, PixelBox, SimCamera,
    SimDetection,
};
pub use episode::{
    check_episode_settings, run_episode, AttemptTruth, Collision, EpisodeReport, EpisodeSettings,
};
pub use faults::{
    FaultConfig, FaultInjector, FaultStats, GarbageKind, PerceptionFaults, SlipEvent,
};
pub use gripper::{
    lift_and_hold, GraspMonitor, GraspOutcome, GraspReport, GraspSettings, ParallelJaw,
    ParallelJawSpec, SealCheck, SimTool, SuctionCup, SuctionSpec, ToolSpec,
};
pub use perceive::{
    arm_for_cell, bin_spec, cell_for_sensor, depth_pixel_map, object_spec, sim_camera,
    to_perception, tool_spec, world_for_cell, ObjectPhysics, SensorSettings, SimPerception,
};
pub use world::{
    BinSpec, DropReport, DropSettings, ObjectPrimitive, ObjectSpec, Owner, SettleReport,
    SettleSettings, SimObject, SimWorld, TableSpec, WorldSettings,
};

use crate::spatial::Pose;
use nalgebra::{Quaternion, Translation3, UnitQuaternion, Vector3};
use rapier3d::math::{Pose as RPose, Rotation as RRotation, Vector as RVector};

#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error("invalid {what}: {}", .problems.join("; "))]
    Invalid { what: String, problems: Vec<String> },
    #[error("object '{object}': mesh primitives ('{filename}') are not supported; give boxes, cylinders, capsules or spheres")]
    MeshObject { object: String, filename: String },
    #[error("link '{link}': mesh collision geometry ('{filename}') is not supported by the simulated arm")]
    MeshLink { link: String, filename: String },
    #[error("expected {expected} joint values for {what}, got {got}")]
    WrongDof {
        what: &'static str,
        expected: usize,
        got: usize,
    },
    #[error("{what}[{index}] is not finite ({value})")]
    NotFinite {
        what: &'static str,
        index: usize,
        value: f64,
    },
    #[error("robot '{robot}': {problem}")]
    Robot { robot: String, problem: String },
    #[error("object index {index} out of range (the world has {count} objects)")]
    NoSuchObject { index: usize, count: usize },
    #[error("the arm has no {0} attached")]
    NoTool(&'static str),
    #[error("step length {0} s is not a finite positive number")]
    BadStep(f64),
}

/// The crate's f64 pose as rapier's f32 pose.
pub fn to_rapier(p: &Pose) -> RPose {
    let t = p.translation.vector;
    let q = p.rotation.quaternion();
    RPose::from_parts(
        RVector::new(t.x as f32, t.y as f32, t.z as f32),
        RRotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32).normalize(),
    )
}

/// rapier's f32 pose as the crate's f64 pose (the quaternion re-normalised in f64).
pub fn from_rapier(p: &RPose) -> Pose {
    let t = p.translation;
    let q = p.rotation;
    Pose::from_parts(
        Translation3::new(t.x as f64, t.y as f64, t.z as f64),
        UnitQuaternion::new_normalize(Quaternion::new(
            q.w as f64, q.x as f64, q.y as f64, q.z as f64,
        )),
    )
}

pub fn vec_to_rapier(v: &Vector3<f64>) -> RVector {
    RVector::new(v.x as f32, v.y as f32, v.z as f32)
}

pub fn vec_from_rapier(v: RVector) -> Vector3<f64> {
    Vector3::new(v.x as f64, v.y as f64, v.z as f64)
}

fn check_finite(what: &'static str, values: &[f64]) -> Result<(), SimError> {
    for (index, &value) in values.iter().enumerate() {
        if !value.is_finite() {
            return Err(SimError::NotFinite { what, index, value });
        }
    }
    Ok(())
}

/// Collision groups of the cell. The robot (links and tool) never collides with itself here:
/// self-collision is the planner's job (`collision`), and the published capsules of adjacent
/// and near links overlap by design.
pub(crate) mod groups {
    use rapier3d::prelude::{Group, InteractionGroups, InteractionTestMode};
    pub const STATIC: Group = Group::GROUP_1;
    pub const OBJECT: Group = Group::GROUP_2;
    pub const ROBOT: Group = Group::GROUP_3;

    pub fn static_scene() -> InteractionGroups {
        InteractionGroups::new(STATIC, OBJECT.union(ROBOT), InteractionTestMode::And)
    }
    pub fn object() -> InteractionGroups {
        InteractionGroups::new(
            OBJECT,
            STATIC.union(OBJECT).union(ROBOT),
            InteractionTestMode::And,
        )
    }
    pub fn robot() -> InteractionGroups {
        InteractionGroups::new(ROBOT, STATIC.union(OBJECT), InteractionTestMode::And)
    }
}
