//! The re-view decision (seed 001, step 4b): when the best object lacks keypoints or data, move
//! the camera on a circle around the centre of its bounding box, pointing at it, and look again.
//!
//! The circle lies in the horizontal plane (normal = the cell's up direction) at the capture
//! camera's height above the centre. Each attempt moves the camera by `angular_step` along it
//! from where it is now (or from its x axis' direction when it is right above the centre); the
//! orientation is the capture orientation turned by the same angle about the up axis and then
//! re-aimed (the smallest rotation) so that the optical axis passes through the centre.

use super::camera::{DepthRange, PinholeCamera};
use crate::spatial::Pose;
use nalgebra::{Point3, Translation3, Unit, UnitQuaternion, Vector3};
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
    /// Views tried on the circle per re-view: ±`angular_step`, ±2·`angular_step`, … (the first
    /// that passes [`check_view`] is asked for; the planner falls back to the others in order).
    pub max_view_candidates: u32,
}

impl Default for ReviewSettings {
    fn default() -> Self {
        ReviewSettings {
            radius: 0.10,
            angular_step: std::f64::consts::FRAC_PI_4,
            max_attempts: 3,
            min_visible_keypoints: None,
            max_view_candidates: 6,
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
        if !(1..=MAX_VIEW_CANDIDATES).contains(&self.max_view_candidates) {
            p.push(format!(
                "{what}.max_view_candidates: must be in [1, {MAX_VIEW_CANDIDATES}], got {}",
                self.max_view_candidates
            ));
        }
        p
    }
}

/// Upper bound of [`ReviewSettings::max_view_candidates`]: the views checked per re-view.
pub const MAX_VIEW_CANDIDATES: u32 = 32;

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
    pub radius: f64,
    /// The views on the circle that passed [`check_view`], in the order to try them (never
    /// empty: without one the object is rejected instead).
    pub views: Vec<ReviewView>,
    /// The views that did not, with why.
    pub rejected_views: Vec<RejectedView>,
}

impl ReviewRequest {
    /// The view asked for first (`estimate_grasps` never makes a request without one).
    pub fn first_view(&self) -> Option<&ReviewView> {
        self.views.first()
    }
}

/// One camera pose on the re-view circle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReviewView {
    /// Turn about the up axis from the capture pose (rad, signed).
    pub angle: f64,
    pub base_T_cam: Pose,
    /// The flange pose that puts the camera there (eye-in-hand).
    pub base_T_flange: Option<Pose>,
    /// Depth of the centre along the optical axis (m).
    pub depth: f64,
}

/// A view on the circle that cannot see the object.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RejectedView {
    pub angle: f64,
    pub base_T_cam: Pose,
    pub reason: ViewRejection,
}

/// Why a re-view pose would not see the object.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, thiserror::Error)]
#[serde(tag = "code", rename_all = "snake_case")]
pub enum ViewRejection {
    #[error("the centre is {depth:.3} m deep, closer than camera.min_depth ({min:.3} m)")]
    TooClose { depth: f64, min: f64 },
    #[error("the centre is {depth:.3} m deep, farther than camera.max_depth ({max:.3} m)")]
    TooFar { depth: f64, max: f64 },
    /// The ball of the object's extent around the centre leaves the image (pixel of its worst
    /// extreme point given).
    #[error("the object (radius {radius:.3} m) leaves the image: a point of it at pixel ({u:.0}, {v:.0})")]
    OutsideImage { radius: f64, u: f64, v: f64 },
    #[error("the centre is behind the camera")]
    Behind,
}

/// What a re-view must see: the centre within the depth range, and the ball of radius
/// `object_radius` around it inside the image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewRequirements {
    pub camera: PinholeCamera,
    pub depth: DepthRange,
    pub object_radius: f64,
}

/// Checks that a camera at `base_T_cam` sees the ball around `centre` (base frame) whole and
/// within the depth range. The ball's extreme points along the camera's x and y axes stand for
/// its outline (exact for the centre on the optical axis, which is how re-views aim).
pub fn check_view(
    base_T_cam: &Pose,
    centre: &Vector3<f64>,
    req: &ViewRequirements,
) -> Result<f64, ViewRejection> {
    let c = base_T_cam
        .inverse_transform_point(&Point3::from(*centre))
        .coords;
    if c.z <= 0.0 {
        return Err(ViewRejection::Behind);
    }
    if c.z < req.depth.min {
        return Err(ViewRejection::TooClose {
            depth: c.z,
            min: req.depth.min,
        });
    }
    if c.z > req.depth.max {
        return Err(ViewRejection::TooFar {
            depth: c.z,
            max: req.depth.max,
        });
    }
    let r = req.object_radius;
    for offset in [
        Vector3::x() * r,
        -Vector3::x() * r,
        Vector3::y() * r,
        -Vector3::y() * r,
    ] {
        let q = c + offset;
        let inside = req
            .camera
            .project(&q)
            .filter(|[u, v]| req.camera.contains(*u, *v));
        if inside.is_none() {
            let [u, v] = req.camera.project(&q).unwrap_or([f64::NAN, f64::NAN]);
            return Err(ViewRejection::OutsideImage { radius: r, u, v });
        }
    }
    Ok(c.z)
}

/// The views on the circle around `centre`, in the order to try them: turns of +step, −step,
/// +2·step, −2·step, … (at most `settings.max_view_candidates`, never past half a turn), each
/// checked by [`check_view`]. `flange_T_cam` gives each view's flange pose (eye-in-hand).
pub fn view_candidates(
    base_T_cam: &Pose,
    centre: &Vector3<f64>,
    up: &Vector3<f64>,
    settings: &ReviewSettings,
    req: &ViewRequirements,
    flange_T_cam: Option<&Pose>,
) -> (Vec<ReviewView>, Vec<RejectedView>) {
    let step = settings.angular_step;
    let mut views = Vec::new();
    let mut rejected = Vec::new();
    let mut angles = Vec::new();
    for k in 1..=settings.max_view_candidates {
        let a = step * k.div_ceil(2) as f64 * if k % 2 == 1 { 1.0 } else { -1.0 };
        // A turn past half a circle is the same view as a shorter one the other way.
        if a.abs() > std::f64::consts::PI + 1e-9
            || angles.iter().any(|b: &f64| (a - b).abs() < 1e-9)
        {
            continue;
        }
        angles.push(a);
        let pose = next_view_pose(base_T_cam, centre, up, settings.radius, a);
        match check_view(&pose, centre, req) {
            Ok(depth) => views.push(ReviewView {
                angle: a,
                base_T_cam: pose,
                base_T_flange: flange_T_cam.map(|f| pose * f.inverse()),
                depth,
            }),
            Err(reason) => rejected.push(RejectedView {
                angle: a,
                base_T_cam: pose,
                reason,
            }),
        }
    }
    (views, rejected)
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
