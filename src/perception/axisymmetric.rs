//! Axisymmetric bodies, seed 000: two keypoints A, B on a generatrix plus the PCA normal of the
//! depth points around A (Eq. 2 and Appendix A).
//!
//! i = AB / |AB|, k = i × n / |i × n|, j = k × i, origin A (placed where the model's A falls
//! when its A and B are fitted to the measured pair along their line). The model frame follows
//! from the same construction on the model's keypoints, and the grasp from the model's offset. The
//! rotation about the axis is free: the estimate turns A's generatrix towards the camera.
//!
//! A neighbour within `max_point_distance` of A puts part of the cloud on another surface and
//! tilts the PCA plane: when a seeded MSAC plane fits its inliers markedly better, it replaces
//! the PCA plane (the neighbour's points dropped). A plane that is still rough, or whose normal
//! turns away from the camera (A is on the generatrix facing it), is rejected.

use super::depth::{fit_plane, prefer_msac, DepthView, Plane};
use super::model::{frame_from_axes, ObjectModel, Symmetry};
use super::{EstimateFailure, ObjectEstimate};
use crate::spatial::Pose;
use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AxisymmetricSettings {
    /// n: the keypoint and its n - 1 nearest valid depth points form the PCA point cloud.
    pub pca_neighbours: u32,
    /// Search no farther than this many depth pixels from A for them.
    pub max_search_radius_px: u32,
    /// Only points within this distance of A count (other surfaces are skipped, m).
    pub max_point_distance: f64,
    /// Smallest angle between the PCA normal and the axis AB (rad).
    pub min_normal_axis_angle: f64,
    /// Largest relative difference between the measured |AB| and the model's.
    pub max_length_error: f64,
    /// Points within this distance of the plane around A are never dropped as another
    /// surface's (m, > 0).
    pub inlier_floor: f64,
    /// Largest RMS distance of the kept points to that plane (m, > 0): a rougher fit is
    /// rejected.
    pub max_plane_rms: f64,
    /// Largest angle about the axis between the plane's normal and the direction to the camera
    /// (rad, in (0, pi/2]): A lies on the generatrix facing the camera. Depth noise alone turns
    /// the normal of an 18 mm tube by up to ~40° (2 mm of noise and 1 px on the keypoints).
    pub max_normal_view_angle: f64,
}

impl Default for AxisymmetricSettings {
    fn default() -> Self {
        AxisymmetricSettings {
            pca_neighbours: 150,
            max_search_radius_px: 15,
            max_point_distance: 0.012,
            min_normal_axis_angle: 0.5,
            max_length_error: 0.25,
            inlier_floor: 0.003,
            max_plane_rms: 0.004,
            max_normal_view_angle: 45f64.to_radians(),
        }
    }
}

impl AxisymmetricSettings {
    pub fn problems(&self, what: &str) -> Vec<String> {
        let mut p = Vec::new();
        if self.pca_neighbours < 3 {
            p.push(format!(
                "{what}.pca_neighbours: at least 3 points fix a plane, got {}",
                self.pca_neighbours
            ));
        }
        let window = (2 * self.max_search_radius_px + 1).pow(2);
        if self.pca_neighbours > window {
            p.push(format!(
                "{what}.max_search_radius_px: a radius of {} px holds at most {window} pixels, fewer than pca_neighbours = {}",
                self.max_search_radius_px, self.pca_neighbours
            ));
        }
        if !(self.min_normal_axis_angle.is_finite()
            && self.min_normal_axis_angle > 0.0
            && self.min_normal_axis_angle < std::f64::consts::FRAC_PI_2)
        {
            p.push(format!(
                "{what}.min_normal_axis_angle: must be in (0, pi/2) rad, got {}",
                self.min_normal_axis_angle
            ));
        }
        if !(self.max_point_distance.is_finite() && self.max_point_distance > 0.0) {
            p.push(format!(
                "{what}.max_point_distance: must be positive, got {}",
                self.max_point_distance
            ));
        }
        if !(self.max_length_error.is_finite() && self.max_length_error > 0.0) {
            p.push(format!(
                "{what}.max_length_error: must be positive, got {}",
                self.max_length_error
            ));
        }
        for (key, v) in [
            ("inlier_floor", self.inlier_floor),
            ("max_plane_rms", self.max_plane_rms),
        ] {
            if !(v.is_finite() && v > 0.0) {
                p.push(format!("{what}.{key}: must be positive, got {v}"));
            }
        }
        let v = self.max_normal_view_angle;
        if !(v.is_finite() && v > 0.0 && v <= std::f64::consts::FRAC_PI_2) {
            p.push(format!(
                "{what}.max_normal_view_angle: must be in (0, pi/2] rad, got {v}"
            ));
        }
        p
    }
}

/// The outward surface normal at A (facing the camera) from the plane of the depth points
/// around A's pixel `pixel_a`, with that plane and the number of its points dropped as another
/// surface's. `a` is A's 3D point, `i` the unit axis AB.
fn normal_at_a(
    view: &DepthView,
    a: &Vector3<f64>,
    i: &Vector3<f64>,
    pixel_a: [f64; 2],
    s: &AxisymmetricSettings,
) -> Result<(Vector3<f64>, Plane, usize), EstimateFailure> {
    let cloud = view.nearest_points_near(
        pixel_a[0],
        pixel_a[1],
        s.pca_neighbours as usize,
        s.max_search_radius_px,
        Some((*a, s.max_point_distance)),
    );
    if cloud.len() < s.pca_neighbours as usize {
        return Err(EstimateFailure::lacks_data(format!(
            "{} valid depth points within {} px of A, the PCA needs {}",
            cloud.len(),
            s.max_search_radius_px,
            s.pca_neighbours
        )));
    }
    let Some(plane) = fit_plane(&cloud) else {
        return Err(EstimateFailure::lacks_data(
            "the depth points around A are collinear".into(),
        ));
    };
    let plane = prefer_msac(&cloud, plane, s.inlier_floor, 3.0);
    let dropped = cloud.len() - plane.count;
    if plane.rms > s.max_plane_rms {
        return Err(EstimateFailure::poor_surface_fit(format!(
            "the plane of the {} depth points around A has an rms of {:.2} mm ({dropped} more dropped as another surface's), more than max_plane_rms = {:.2} mm",
            plane.count,
            plane.rms * 1e3,
            s.max_plane_rms * 1e3
        )));
    }
    // Face the camera (the camera centre is the origin).
    let n = if plane.normal.dot(&(-a)) < 0.0 {
        -plane.normal
    } else {
        plane.normal
    };
    let along = i.cross(&n).norm();
    if along < s.min_normal_axis_angle.sin() {
        return Err(EstimateFailure::inconsistent(format!(
            "the PCA normal is within {:.1}° of the axis AB",
            along.asin().to_degrees()
        )));
    }
    // A lies on the generatrix facing the camera, so the normal there, seen along the axis,
    // points at the camera; a neighbour's flank that fills the cloud turns it away.
    let across = |v: Vector3<f64>| (v - i * v.dot(i)).try_normalize(1e-9);
    if let (Some(n_across), Some(view_across)) = (across(n), across(-a)) {
        let turn = n_across.dot(&view_across).clamp(-1.0, 1.0).acos();
        if turn > s.max_normal_view_angle {
            return Err(EstimateFailure::poor_surface_fit(format!(
                "the normal of the plane around A turns {:.1}° away from the camera about the axis, more than max_normal_view_angle = {:.1}°: the depth points around A lie on another surface",
                turn.to_degrees(),
                s.max_normal_view_angle.to_degrees()
            )));
        }
    }
    Ok((n, plane, dropped))
}

/// `points_cam[0]`, `points_cam[1]` are A and B; `pixel_a` is A's colour pixel.
pub fn estimate(
    model: &ObjectModel,
    object_T_axis: &Pose,
    points_cam: &[Option<Vector3<f64>>],
    pixel_a: [f64; 2],
    depth: Option<&DepthView>,
    s: &AxisymmetricSettings,
) -> Result<ObjectEstimate, EstimateFailure> {
    let Symmetry::Axisymmetric { .. } = model.symmetry else {
        return Err(EstimateFailure::inconsistent(
            "the model is not axisymmetric".into(),
        ));
    };
    let (Some(a), Some(b)) = (
        points_cam.first().copied().flatten(),
        points_cam.get(1).copied().flatten(),
    ) else {
        let missing: Vec<&str> = [0usize, 1]
            .iter()
            .filter(|&&i| points_cam.get(i).copied().flatten().is_none())
            .map(|&i| model.keypoints[i].name.as_str())
            .collect();
        return Err(EstimateFailure::lacks_data(format!(
            "axis keypoint(s) {} not visible with a 3D position",
            missing.join(", ")
        )));
    };
    let Some(view) = depth else {
        return Err(EstimateFailure::lacks_data(
            "no depth image for the PCA normal around keypoint A".into(),
        ));
    };
    let ab = b - a;
    let model_len = (model.keypoints[1].position - model.keypoints[0].position).norm();
    let len = ab.norm();
    if (len - model_len).abs() > s.max_length_error * model_len {
        return Err(EstimateFailure::inconsistent(format!(
            "|AB| = {len:.4} m, the model says {model_len:.4} m (more than {:.0} % apart)",
            s.max_length_error * 100.0
        )));
    }
    let i = ab / len;
    let (n, plane, dropped) = normal_at_a(view, &a, &i, pixel_a, s)?;
    let cross = i.cross(&n);
    let k = cross.normalize();
    let j = k.cross(&i);
    // The model's A and B fitted to the measured pair along their line (a 1D rigid fit): the
    // frame origin splits the length error between A and B instead of putting it all on B.
    let a_fit = (a + b) * 0.5 - i * (0.5 * model_len);
    let cam_T_axis = frame_from_axes(&a_fit, &i, &j, &k);
    let cam_T_object = cam_T_axis * object_T_axis.inverse();
    let pred_a = cam_T_object * Point3::from(model.keypoints[0].position);
    let pred_b = cam_T_object * Point3::from(model.keypoints[1].position);
    let residual = (((pred_a - Point3::from(a)).norm_squared()
        + (pred_b - Point3::from(b)).norm_squared())
        / 2.0)
        .sqrt();
    let axis_cam = match model.symmetry {
        Symmetry::Axisymmetric { axis } => cam_T_object.rotation * axis.into_inner(),
        _ => i,
    };
    Ok(ObjectEstimate {
        cam_T_grasps: model
            .grasps
            .iter()
            .map(|g| cam_T_object * g.object_T_grasp)
            .collect(),
        cam_T_object,
        fit_residual_m: residual,
        used_keypoints: vec![0, 1],
        outlier_keypoints: vec![],
        method: format!(
            "two_keypoints_pca (n = {}, {dropped} dropped, plane rms {:.2e} m)",
            plane.count, plane.rms
        ),
        free_axis_cam: Some(axis_cam),
    })
}
