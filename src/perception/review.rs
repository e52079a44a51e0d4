//! The re-view decision (seed 001, step 4b): when the best object lacks keypoints or data, move
//! the camera on a circle around the centre of its bounding box, pointing at it, and look again.
//!
//! The circle lies in the horizontal plane (normal = the cell's up direction) at the capture
//! camera's height above the centre. Each attempt moves the camera by `angular_step` along it
//! from where it is now (or from its x axis' direction when it is right above the centre); the
//! orientation is the capture orientation turned by the same angle about the up axis and then
//! re-aimed (the smallest rotation) so that the optical axis passes through the centre.

use crate::spatial::Pose;
use nalgebra::{Translation3, Unit, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReviewSettings {
    /// Radius of the circle around the centre (m).
    pub radius: f64,
    /// Angle between successive views on the circle (rad).
    pub angular_step: f64,
    /// Re-views per pick before the object is skipped.
    pub max_attempts: u32,
    /// Fewer visible keypoints than this trigger a re-view (default: what the estimator needs:
    /// 3 for keypoint triples, 2 for axisymmetric bodies, the planar settings' in-plane count).
    pub min_visible_keypoints: Option<u32>,
}

impl Default for ReviewSettings {
    fn default() -> Self {
        ReviewSettings {
            radius: 0.10,
            angular_step: std::f64::consts::FRAC_PI_4,
            max_attempts: 3,
            min_visible_keypoints: None,
        }
    }
}

impl ReviewSettings {
    pub fn problems(&self, what: &str) -> Vec<String> {
        let mut p = Vec::new();
        if !(self.radius.is_finite() && self.radius > 0.0) {
            p.push(format!(
                "{what}.radius: must be positive, got {}",
                self.radius
            ));
        }
        if !(self.angular_step.is_finite()
            && self.angular_step.abs() > 1e-6
            && self.angular_step.abs() <= std::f64::consts::PI)
        {
            p.push(format!(
                "{what}.angular_step: must be non-zero and at most pi rad, got {}",
                self.angular_step
            ));
        }
        p
    }
}

/// Counts re-views of one pick; when they run out the object is skipped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReviewCounter {
    pub used: u32,
    pub max: u32,
}

impl ReviewCounter {
    pub fn new(max: u32) -> ReviewCounter {
        ReviewCounter { used: 0, max }
    }
    pub fn can_review(&self) -> bool {
        self.used < self.max
    }
    /// Records one re-view; false when none was left.
    pub fn record(&mut self) -> bool {
        if self.can_review() {
            self.used += 1;
            true
        } else {
            false
        }
    }
    pub fn reset(&mut self) {
        self.used = 0;
    }
}

/// A request to look again from another pose.
#[derive(Debug, Clone, PartialEq)]
pub struct ReviewRequest {
    pub object_id: u64,
    pub reason: String,
    /// This will be re-view number `attempt` (1-based) of `max_attempts`.
    pub attempt: u32,
    pub max_attempts: u32,
    /// The bounding-box centre in 3D, base frame.
    pub centre_base: Vector3<f64>,
    pub base_T_cam: Pose,
    /// The flange pose that puts the camera there (eye-in-hand).
    pub base_T_flange: Option<Pose>,
    pub radius: f64,
    pub angle: f64,
}

/// Rotation that turns the camera's optical axis (z) onto `dir`, smallest angle.
fn aim(rotation: &UnitQuaternion<f64>, dir: &Vector3<f64>) -> UnitQuaternion<f64> {
    let z = rotation * Vector3::z();
    match UnitQuaternion::rotation_between(&z, dir) {
        Some(r) => r * rotation,
        // Opposite: turn half a turn about the camera's x axis.
        None => {
            UnitQuaternion::from_axis_angle(
                &Unit::new_normalize(rotation * Vector3::x()),
                std::f64::consts::PI,
            ) * rotation
        }
    }
}

/// The next camera pose on the circle around `centre` (all in the base frame); `up` is the
/// cell's up direction in base axes.
pub fn next_view_pose(
    base_T_cam: &Pose,
    centre: &Vector3<f64>,
    up: &Vector3<f64>,
    radius: f64,
    step: f64,
) -> Pose {
    let u = up.normalize();
    let p = base_T_cam.translation.vector;
    let rel = p - centre;
    let height = rel.dot(&u);
    let mut horiz = rel - u * height;
    if horiz.norm() < 1e-3 {
        // Right above: start from the camera's x axis projected on the horizontal plane.
        let x = base_T_cam.rotation * Vector3::x();
        horiz = x - u * x.dot(&u);
        if horiz.norm() < 1e-9 {
            let y = base_T_cam.rotation * Vector3::y();
            horiz = y - u * y.dot(&u);
        }
    }
    let dir0 = horiz.normalize();
    let turn = UnitQuaternion::from_axis_angle(&Unit::new_unchecked(u), step);
    let position = centre + u * height + (turn * dir0) * radius;
    let rotation = aim(&(turn * base_T_cam.rotation), &(centre - position));
    Pose::from_parts(Translation3::from(position), rotation)
}

/// Angle between the optical axis of `base_T_cam` and the direction to `point` (rad).
pub fn pointing_error(base_T_cam: &Pose, point: &Vector3<f64>) -> f64 {
    let z = base_T_cam.rotation * Vector3::z();
    let d = point - base_T_cam.translation.vector;
    z.angle(&d)
}
