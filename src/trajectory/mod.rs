//! Cartesian grasp motions of seed 001, Section 3.4, turned into limit-checked joint
//! trajectories.
//!
//! - [`time_law`]: the quintic s(t) and its duration from Cartesian velocity/acceleration limits.
//! - [`grasp_path`]: Eq. (4): view → approach → grasp, then lift and the move to a place pose or
//!   back to the view pose; orientation by shortest-arc slerp with the same time law.
//! - [`review_circle`]: the re-view arc of the camera around a centre point.
//! - [`tracking`]: CLIK (Eq. 5-6) at the controller rate along any [`CartesianPath`], every
//!   sample checked against joint limits, tracking errors and singularity, with time scaling.
//! - [`limits`]: the same joint-limit checks (position, velocity, acceleration, jerk) on a
//!   trajectory read back from a file.
//! - [`joint_move`]: synchronised quintic free-space moves in joint space (transfer to the place
//!   pose and back).
//! - [`plan`]: [`plan_grasp`] / [`plan_review_circle`] with [`PlanSettings`], the summary and the
//!   trajectory CSV.
//!
//! Paths are data with queries (`point_at`); the tracker is a free function over an immutable
//! model and a reusable workspace.

pub mod grasp_path;
pub mod joint_move;
pub mod limits;
pub mod plan;
pub mod review_circle;
pub mod time_law;
pub mod tracking;

pub use grasp_path::{AfterLift, GraspPath, GraspPathSpec, LinearSegment};
pub use joint_move::{plan_joint_move, JointMoveSettings};
pub use limits::{check_joint_limits, KindReport, LimitBreach, LimitReport};
pub use plan::{
    plan_grasp, plan_review_circle, tcp_T_cam_from_flange, write_trajectory_csv,
    write_trajectory_csv_file, ClikGains, GraspPlan, PlanSettings, PlanSummary, ReviewPlan,
    SettingProblem,
};
pub use review_circle::{ReviewArc, ReviewCirclePath};
pub use time_law::{
    quintic_normalised, QuinticTimeLaw, QUINTIC_PEAK_ACCELERATION, QUINTIC_PEAK_VELOCITY,
};
pub use tracking::{
    sample_jerk, track, track_with_time_scaling, JointExtreme, LimitKind, TrackResult,
    TrackSettings, TrackStatus, TrackSummary, Trajectory,
};

use crate::spatial::Pose;
use nalgebra::Vector3;

#[derive(Debug, thiserror::Error)]
pub enum TrajectoryError {
    #[error("{what}: {reason}")]
    InvalidInput { what: String, reason: String },
    #[error("invalid plan settings: {}", format_problems(.0))]
    InvalidSettings(Vec<SettingProblem>),
    #[error(
        "{name} = {given} s is shorter than the {minimum} s that the {segment} limits allow \
         ({limited_by}); give a longer {name} or leave it out to derive it from the limits"
    )]
    ExplicitTimeTooShort {
        name: &'static str,
        given: f64,
        minimum: f64,
        segment: &'static str,
        limited_by: String,
    },
    #[error("joint '{joint}' has no {what} limit; tracking checks every sample against it (velocity: the URDF's <limit velocity>; acceleration: robots/limits.toml for a built-in robot, [robot.joint_limits.JOINT] in a cell config)")]
    MissingJointLimit { joint: String, what: &'static str },
    #[error("q0 joint '{joint}' = {value} is outside its limits [{lower}, {upper}]")]
    StartOutsideLimits {
        joint: String,
        value: f64,
        lower: f64,
        upper: f64,
    },
    #[error(transparent)]
    Kinematics(#[from] crate::kinematics::KinematicsError),
    #[error(transparent)]
    Ik(#[from] crate::ik::IkError),
    #[error("cannot write {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
}

fn format_problems(problems: &[SettingProblem]) -> String {
    problems
        .iter()
        .map(|p| format!("{}: {}", p.key, p.reason))
        .collect::<Vec<_>>()
        .join("; ")
}

pub(crate) fn invalid(what: impl Into<String>, reason: impl Into<String>) -> TrajectoryError {
    TrajectoryError::InvalidInput {
        what: what.into(),
        reason: reason.into(),
    }
}

/// The named parts of a motion.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// Fast far segment of Eq. (4): view pose → approach pose (orientation reaches R_g).
    ViewToApproach,
    /// Slow near segment: approach → grasp along the grasp z axis, orientation held.
    ApproachToGrasp,
    /// Back out along the approach axis after the grasp.
    Lift,
    ToPlace,
    ToView,
    /// The re-view arc of the camera around the object.
    ReviewArc,
}

impl Phase {
    pub fn name(self) -> &'static str {
        match self {
            Phase::ViewToApproach => "view_to_approach",
            Phase::ApproachToGrasp => "approach_to_grasp",
            Phase::Lift => "lift",
            Phase::ToPlace => "to_place",
            Phase::ToView => "to_view",
            Phase::ReviewArc => "review_arc",
        }
    }
}

impl std::fmt::Display for Phase {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A phase and its time span [start, end] in seconds from the start of the motion.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct PhaseSpan {
    #[serde(rename = "name")]
    pub phase: Phase,
    pub start: f64,
    pub end: f64,
}

/// Cartesian limits of one segment, for the TCP (linear: m/s, m/s^2; angular: rad/s, rad/s^2).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CartesianLimits {
    pub linear_velocity: f64,
    pub linear_acceleration: f64,
    pub angular_velocity: f64,
    pub angular_acceleration: f64,
}

impl CartesianLimits {
    /// Problems with the limits, keys prefixed by `prefix` (for example `far`).
    pub fn problems(&self, prefix: &str) -> Vec<SettingProblem> {
        let mut out = Vec::new();
        for (name, v) in [
            ("linear_velocity", self.linear_velocity),
            ("linear_acceleration", self.linear_acceleration),
            ("angular_velocity", self.angular_velocity),
            ("angular_acceleration", self.angular_acceleration),
        ] {
            if !(v.is_finite() && v > 0.0) {
                out.push(SettingProblem {
                    key: format!("{prefix}.{name}"),
                    reason: format!("must be a positive finite number, got {v}"),
                });
            }
        }
        out
    }

    pub fn validate(&self, what: &str) -> Result<(), TrajectoryError> {
        let p = self.problems(what);
        if p.is_empty() {
            Ok(())
        } else {
            Err(TrajectoryError::InvalidSettings(p))
        }
    }
}

/// Desired TCP pose and twist (base axes, at the TCP origin) at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathPoint {
    pub pose: Pose,
    pub linear_velocity: Vector3<f64>,
    pub angular_velocity: Vector3<f64>,
    /// Speed of the current segment's time law as a fraction of its peak: 0 at rest (segment
    /// ends), 1 at the peak. The tracker fades redundancy motion with it so that every segment
    /// starts and ends at rest.
    pub speed_ratio: f64,
}

/// A timed Cartesian path of the TCP made of named phases.
pub trait CartesianPath {
    /// Total duration (s); the path holds its last pose after it.
    fn duration(&self) -> f64;
    /// The phases in time order; consecutive phases share their boundary times.
    fn phases(&self) -> &[PhaseSpan];
    /// Desired pose and twist at `t` (held at the ends outside [0, duration]) and the index of
    /// the phase `t` falls in (a boundary belongs to the phase that starts there).
    fn point_at(&self, t: f64) -> (PathPoint, usize);
    /// Index of the phase at `t`, as `point_at` would report it.
    fn phase_index_at(&self, t: f64) -> usize {
        let phases = self.phases();
        phases
            .iter()
            .position(|p| t < p.end)
            .unwrap_or(phases.len().saturating_sub(1))
    }
    /// The duration the Cartesian limits allow for phase `i` at the least (s).
    fn min_phase_duration(&self, i: usize) -> f64;
    /// Gives phase `i` a new duration (>= `min_phase_duration`, keeping its geometry and time
    /// law shape); later phases shift. Used by time scaling.
    fn set_phase_duration(&mut self, i: usize, duration: f64) -> Result<(), TrajectoryError>;
}

/// Duration of a segment rounded up to whole controller ticks (a phase boundary then falls on
/// a sample). The small slack absorbs round-off so that 1.2 s at 1 ms stays 1200 ticks.
pub(crate) fn ticks_for(duration: f64, tick: f64) -> u64 {
    if duration <= 0.0 {
        return 0;
    }
    (duration / tick - 1e-6).ceil().max(1.0) as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_round_up_but_absorb_round_off() {
        assert_eq!(ticks_for(1.2, 1e-3), 1200);
        assert_eq!(ticks_for(1.2001, 1e-3), 1201);
        assert_eq!(ticks_for(0.0, 1e-3), 0);
        assert_eq!(ticks_for(1e-9, 1e-3), 1);
    }
}
