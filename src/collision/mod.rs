//! Collision checking with parry (`parry3d-f64`, f64 throughout): the bin, static obstacles,
//! the tool (parallel-jaw gripper or suction cup), the eye-in-hand camera body and the arm links.
//!
//! Data types are apart from queries (the parry split), one file per query family:
//! - [`shapes`]: primitives, the tool, the camera body ([`Primitive`], [`ToolGeometry`],
//!   [`CameraBody`]); [`ToolShapes`] is a compiled set of parts rigid with the TCP.
//! - [`scene`]: the bin and other static obstacles in the world frame ([`Bin`], [`ObstacleSet`]).
//! - [`robot`]: the arm's collision bodies posed by FK and the self-collision pair list
//!   ([`RobotGeometry`], the Pinocchio `GeometryModel`), with its workspace [`CollisionData`].
//! - [`pose_check`]: one tool pose (a grasp, gripper open) against obstacles and neighbours.
//! - [`sweep`]: the approach / retreat segment swept continuously (shape casts; conservative
//!   advancement when the orientation changes).
//! - [`trajectory_check`]: a whole joint trajectory by conservative advancement, plus
//!   self-collision; also a single configuration.
//! - [`held`]: a held object along the motions after the grip, each pair keeping
//!   min(margin, its clearance at the grasp − 1 mm).
//! - [`alternatives`]: other grasps for a colliding one, in order of cost.
//!
//! Conventions: every distance is in metres and signed (negative = penetration depth, as far as
//! parry reports it). A pair *collides* when its distance is below the query's safety margin.
//! Tool frame: the TCP frame; its z axis is the approach direction (the grasp frame's z, into the
//! object), a parallel gripper's fingers close along its x axis. Cylinders and capsules have
//! their axis along the local z (as in URDF); a capsule's `length` is the cylinder part.
//!
//! Every query prunes before it asks parry: bounding spheres, covering spheres and
//! separating-axis gaps (all lower bounds of the distance, computed on nalgebra types against the
//! obstacles' exact signed distance fields) decide most pairs; parry's exact distance runs only
//! for pairs that can still be the nearest or break the margin. nalgebra poses
//! ([`crate::spatial::Pose`]) are converted to parry's glam types only for those calls.

pub mod alternatives;
pub mod held;
mod narrow;
pub mod points;
pub mod pose_check;
pub mod robot;
pub mod scene;
pub mod shapes;
pub mod sweep;
pub mod trajectory_check;

pub use alternatives::{
    rank_grasp_alternatives, rank_grasp_alternatives_grouped, AlternativeKind, AlternativeSettings,
    AlternativesReport, ApproachLimit, GraspOption, GraspSymmetry, TriedAlternative,
};
pub use held::{
    check_held, required_clearance, HeldCheckReport, HeldCheckSettings, HeldPairStart,
    HeldViolation,
};
pub use points::{points_in_swept_tool, PointHits};
pub use pose_check::{
    check_grasp_pose, check_tool_pose, check_tool_pose_grouped, ClearanceGroup, PoseCheckSettings,
};
pub use robot::{
    CollisionData, ExcludedPair, ExclusionReason, RobotGeometry, SelfCollisionSettings,
};
pub use scene::{Bin, ObstacleSet};
pub use shapes::{
    CameraBody, NamedPrimitive, ParallelGripper, Primitive, SuctionCup, ToolGeometry, ToolShapes,
};
pub use sweep::{sweep_tool, SweepReport, SweepSettings};
pub use trajectory_check::{
    check_configuration, check_trajectory, CollisionEvent, ConfigurationReport, PairKind,
    TrajectoryCheckSettings, TrajectoryReport, TrajectoryStatus,
};

use crate::kinematics::KinematicsError;

#[derive(Debug, thiserror::Error)]
pub enum CollisionError {
    #[error("link '{link}': mesh collision geometry ('{filename}') is not supported; give primitives (box, cylinder, capsule, sphere) in the URDF")]
    MeshNotSupported { link: String, filename: String },
    #[error("{what}: {problem}")]
    InvalidShape { what: String, problem: String },
    #[error("invalid settings: {}", .problems.join("; "))]
    InvalidSettings { problems: Vec<String> },
    #[error("gripper opening {opening} m is outside [0, {max_opening}] m")]
    OpeningOutOfRange { opening: f64, max_opening: f64 },
    #[error("a suction cup has no opening (got {opening} m); pass None")]
    OpeningOnSuction { opening: f64 },
    #[error("{what}: pose is not finite")]
    PoseNotFinite { what: String },
    #[error("unknown {role} '{name}' (known: {})", .known.join(", "))]
    UnknownName {
        role: &'static str,
        name: String,
        known: Vec<String>,
    },
    #[error("robot geometry was built for '{built}' ({built_dof} joints, {built_links} links), but the model given is '{given}' ({given_dof} joints, {given_links} links)")]
    ModelMismatch {
        built: String,
        built_dof: usize,
        built_links: usize,
        given: String,
        given_dof: usize,
        given_links: usize,
    },
    #[error("prismatic joint '{joint}' needs finite position limits to bound link motion")]
    UnboundedPrismatic { joint: String },
    #[error("trajectory sample {index}: {problem}")]
    BadSample { index: usize, problem: String },
    #[error("parry does not support the shape pair '{a}' / '{b}' for {query}")]
    Unsupported {
        a: String,
        b: String,
        query: &'static str,
    },
    #[error(transparent)]
    Kinematics(#[from] KinematicsError),
}

/// The closest (or first colliding) pair of a query, with witness points in the world frame.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PairReport {
    /// The moving part (tool, camera or link), e.g. `gripper.finger_left`, `panda_link7`.
    pub a: String,
    /// The obstacle (e.g. `bin.wall_x_plus`) or, for self-collision, the other link.
    pub b: String,
    /// Signed distance (m); negative when the two overlap.
    pub distance: f64,
    /// Closest point on `a`, world frame (the deepest point when overlapping).
    pub point_a: [f64; 3],
    /// Closest point on `b`, world frame.
    pub point_b: [f64; 3],
}

/// Result of a static distance query.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct DistanceReport {
    pub margin: f64,
    /// `min_distance < margin`.
    pub collides: bool,
    /// Minimum signed distance over all pairs (m); `f64::INFINITY` (JSON null) when there was
    /// nothing to compare.
    pub min_distance: f64,
    pub closest: Option<PairReport>,
}

pub(crate) fn check_margin(problems: &mut Vec<String>, field: &str, value: f64) {
    if !(value.is_finite() && value > 0.0) {
        problems.push(format!("{field} must be finite and > 0 (got {value})"));
    }
}

pub(crate) fn problems_to_result(problems: Vec<String>) -> Result<(), CollisionError> {
    if problems.is_empty() {
        Ok(())
    } else {
        Err(CollisionError::InvalidSettings { problems })
    }
}
