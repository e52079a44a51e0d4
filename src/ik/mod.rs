//! Differential and position-level inverse kinematics.
//!
//! - [`clik_step`]: seed 001, Eq. (5)-(6): qdot = J^+ (v_d + K e), damped least squares whose
//!   damping rises smoothly only near singularities, plus a joint-limit null-space term for
//!   redundant arms.
//! - [`qp_step`]: the same tracking objective as a bounded QP (clarabel) under joint position,
//!   velocity and acceleration bounds, for ticks where the plain step would break a bound.
//! - [`solve_ik`]: iterates to a target pose, with deterministic restarts.

mod clik;
mod dls;
mod position;
mod qp;

pub use clik::{clik_step, ClikSettings, ClikStepInfo, Workspace};
pub use position::{solve_ik, IkResult, IkSettings, IkStatus};
pub use qp::{bounded_step, qp_step, QpBounds, QpSettings, QpStatus, QpStepResult};

use nalgebra::{UnitQuaternion, Vector3};

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum IkError {
    #[error(transparent)]
    Kinematics(#[from] crate::kinematics::KinematicsError),
    #[error("invalid setting {field}: {reason}")]
    InvalidSetting { field: &'static str, reason: String },
    #[error("joint '{joint}': {what} limit is needed for this step but the model has none")]
    MissingLimit { joint: String, what: &'static str },
    #[error("{what} is not finite (check q and the target for NaN or infinity)")]
    NonFinite { what: &'static str },
    #[error("{what}: expected {expected} values, got {got}")]
    WrongLength {
        what: &'static str,
        expected: usize,
        got: usize,
    },
}

/// A desired TCP pose and twist in base axes.
#[derive(Debug, Clone, Copy)]
pub struct Target {
    pub position: Vector3<f64>,
    pub orientation: UnitQuaternion<f64>,
    pub linear_velocity: Vector3<f64>,
    pub angular_velocity: Vector3<f64>,
}

impl Target {
    /// A pose to hold (zero feed-forward twist).
    pub fn pose(p: &crate::spatial::Pose) -> Target {
        Target {
            position: p.translation.vector,
            orientation: p.rotation,
            linear_velocity: Vector3::zeros(),
            angular_velocity: Vector3::zeros(),
        }
    }
}

pub(crate) fn positive(field: &'static str, v: f64) -> Result<(), IkError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(IkError::InvalidSetting {
            field,
            reason: format!("must be a positive finite number, got {v}"),
        })
    }
}

pub(crate) fn non_negative(field: &'static str, v: f64) -> Result<(), IkError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(IkError::InvalidSetting {
            field,
            reason: format!("must be a finite number >= 0, got {v}"),
        })
    }
}
