//! Planar objects, seed 002 Section 4.2: a plane fitted to the depth around the target point,
//! a frame whose z axis is the plane normal facing the camera, and the affine translation
//! correction of Eq. (4).
//!
//! The seed builds the plane from three neighbour points B, C, D of the target; here every valid
//! depth pixel within a radius of the target is fitted by least squares with robust refits, so
//! holes and stray pixels of neighbouring objects do not matter; when a seeded MSAC plane fits
//! its inliers markedly better, part of the disc is another surface (a height step) and the
//! MSAC plane is taken. The plane must then be the face the keypoints are on: the depth around
//! the visible keypoints is compared with it, and a plane that is rough or that they do not lie
//! on is rejected. The in-plane rotation comes from the visible keypoints, cut onto the plane
//! by their rays and fitted to the model in 2D; without them it is free (suction does not need
//! it) and the frame's x axis is the camera's x projected onto the plane.

use super::depth::{fit_plane_robust, prefer_msac, DepthView, Plane};
use super::model::{frame_from_axes, ObjectModel};
use super::{EstimateFailure, ObjectEstimate};
use nalgebra::{Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// `p' = A p + b` on camera-frame points in metres: `[[a11, a12, a13, b1], ...]` (Eq. 4 with
/// its millimetre offsets divided by 1000).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct TranslationCorrection(pub [[f64; 4]; 3]);

impl TranslationCorrection {
    pub const IDENTITY: TranslationCorrection = TranslationCorrection([
        [1.0, 0.0, 0.0, 0.0],
        [0.0, 1.0, 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.0],
    ]);

    pub fn apply(&self, p: &Vector3<f64>) -> Vector3<f64> {
        let m = &self.0;
        Vector3::from_fn(|r, _| m[r][0] * p.x + m[r][1] * p.y + m[r][2] * p.z + m[r][3])
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlanarSettings {
    /// Depth pixels within this radius of the target are fitted.
    pub neighbourhood_radius_px: u32,
    /// Fewest valid depth points for a plane.
    pub min_plane_points: u32,
    /// Points within this distance of the plane are never dropped as outliers (m).
    pub inlier_floor: f64,
    /// Fewest visible keypoints that fix the in-plane rotation (below: free rotation).
    pub min_in_plane_keypoints: u32,
    /// A keypoint farther than this from the fitted model is an outlier (m).
    pub keypoint_inlier_threshold: f64,
    /// Largest RMS distance of the plane's inlier depth points to it (m, > 0): a rougher fit
    /// is rejected.
    pub max_plane_rms: f64,
    /// At least half of the visible keypoints must have 3 depth points this close to the plane
    /// within 2 depth pixels (m, > 0), else the plane is on another surface and the estimate
    /// is rejected.
    pub max_keypoint_plane_distance: f64,
    pub translation_correction: TranslationCorrection,
}

impl Default for PlanarSettings {
    fn default() -> Self {
        PlanarSettings {
            neighbourhood_radius_px: 10,
            min_plane_points: 30,
            inlier_floor: 0.004,
            min_in_plane_keypoints: 2,
            keypoint_inlier_threshold: 0.008,
            max_plane_rms: 0.004,
            max_keypoint_plane_distance: 0.006,
            translation_correction: TranslationCorrection::IDENTITY,
        }
    }
}

impl PlanarSettings {
    pub fn problems(&self, what: &str) -> Vec<String> {
        let mut p = Vec::new();
        if self.min_plane_points < 3 {
            p.push(format!(
                "{what}.min_plane_points: at least 3, got {}",
                self.min_plane_points
            ));
        }
        if self.neighbourhood_radius_px == 0 {
            p.push(format!(
                "{what}.neighbourhood_radius_px: must be at least 1"
            ));
        }
        if !(self.inlier_floor.is_finite() && self.inlier_floor > 0.0) {
            p.push(format!(
                "{what}.inlier_floor: must be positive, got {}",
                self.inlier_floor
            ));
        }
        if self.min_in_plane_keypoints == 1 {
            p.push(format!(
                "{what}.min_in_plane_keypoints: one keypoint cannot fix a rotation; use 0 (always free) or >= 2"
            ));
        }
        if !(self.keypoint_inlier_threshold.is_finite() && self.keypoint_inlier_threshold > 0.0) {
            p.push(format!(
                "{what}.keypoint_inlier_threshold: must be positive, got {}",
                self.keypoint_inlier_threshold
            ));
        }
        for (key, v) in [
            ("max_plane_rms", self.max_plane_rms),
            (
                "max_keypoint_plane_distance",
                self.max_keypoint_plane_distance,
            ),
        ] {
            if !(v.is_finite() && v > 0.0) {
                p.push(format!("{what}.{key}: must be positive, got {v}"));
            }
        }
        if !self
            .translation_correction
            .0
            .iter()
            .flatten()
            .all(|v| v.is_finite())
        {
            p.push(format!(
                "{what}.translation_correction: values must be finite"
            ));
        }
        p
    }
}

/// 2D rigid fit `q ≈ R(theta) m + t`; returns (theta, t).
fn fit_2d(m: &[Vector2<f64>], q: &[Vector2<f64>]) -> (f64, Vector2<f64>) {
    let n = m.len() as f64;
    let cm = m.iter().sum::<Vector2<f64>>() / n;
    let cq = q.iter().sum::<Vector2<f64>>() / n;
    let (mut sc, mut ss) = (0.0, 0.0);
    for (a, b) in m.iter().zip(q) {
        let a = a - cm;
        let b = b - cq;
        sc += a.dot(&b);
        ss += a.x * b.y - a.y * b.x;
    }
    let theta = ss.atan2(sc);
    let (s, c) = theta.sin_cos();
    let t = cq - Vector2::new(c * cm.x - s * cm.y, s * cm.x + c * cm.y);
    (theta, t)
}

/// Half size (depth pixels) of the window around a keypoint in which the depth must reach the
/// fitted plane (5 × 5, the default depth lookup's) ...
const KEYPOINT_WINDOW_PX: u32 = 2;
/// ... at this many points: more than one, so that noise alone does not bring a surface a few
/// millimetres off onto the plane; few, since a convex corner covers a quarter of the window.
const SUPPORT_POINTS: usize = 3;

/// The plane of the depth points within `neighbourhood_radius_px` of the target, checked
/// against the depth around the visible keypoints (`pixels`, `visible` as for [`estimate`]).
fn target_plane(
    view: &DepthView,
    target: [f64; 2],
    pixels: &[[f64; 2]],
    visible: &[bool],
    s: &PlanarSettings,
) -> Result<Plane, EstimateFailure> {
    let r = s.neighbourhood_radius_px;
    let (ud, vd) = view.depth_pixel(target[0], target[1]);
    let pts: Vec<Vector3<f64>> = view
        .window_points(target[0], target[1], r)
        .into_iter()
        .filter(|p| {
            // Keep the disc: the pixel of p in the depth image is within r of the target.
            view.depth.project(p).is_some_and(|[u, v]| {
                (u - ud).powi(2) + (v - vd).powi(2) <= (r as f64 + 0.5).powi(2)
            })
        })
        .collect();
    if pts.len() < s.min_plane_points as usize {
        return Err(EstimateFailure::lacks_data(format!(
            "{} valid depth points within {r} px of the target, the plane fit needs {}",
            pts.len(),
            s.min_plane_points
        )));
    }
    let Some(plane) = fit_plane_robust(&pts, s.inlier_floor, 3.0) else {
        return Err(EstimateFailure::lacks_data(
            "the depth points near the target are collinear".into(),
        ));
    };
    let plane = prefer_msac(&pts, plane, s.inlier_floor, 3.0);
    if plane.count < s.min_plane_points as usize {
        return Err(EstimateFailure::lacks_data(format!(
            "{} of the {} depth points within {r} px of the target lie on one plane, the fit needs {}",
            plane.count,
            pts.len(),
            s.min_plane_points
        )));
    }
    if plane.rms > s.max_plane_rms {
        return Err(EstimateFailure::poor_surface_fit(format!(
            "the plane of the depth points around the target has an rms of {:.2} mm, more than max_plane_rms = {:.2} mm",
            plane.rms * 1e3,
            s.max_plane_rms * 1e3
        )));
    }
    // A plane on another surface (a step in the disc) passes the rms test: the keypoints tell.
    // A keypoint needs only a few depth points on the plane in its window, since a corner's
    // reaches past the face's edge, and only half of the keypoints, since a corner's window may
    // lie wholly past it. `nearest`: the distance within which SUPPORT_POINTS points lie.
    let mut nearest = Vec::new();
    for (k, px) in pixels.iter().enumerate() {
        if !visible.get(k).copied().unwrap_or(false) {
            continue;
        }
        let mut d: Vec<f64> = view
            .window_points(px[0], px[1], KEYPOINT_WINDOW_PX)
            .iter()
            .map(|p| plane.distance(p).abs())
            .collect();
        if d.len() >= SUPPORT_POINTS {
            d.sort_by(f64::total_cmp);
            nearest.push(d[SUPPORT_POINTS - 1]);
        }
    }
    let on = nearest
        .iter()
        .filter(|d| **d <= s.max_keypoint_plane_distance)
        .count();
    if 2 * on < nearest.len() {
        let shown: Vec<String> = nearest.iter().map(|d| format!("{:.1}", d * 1e3)).collect();
        return Err(EstimateFailure::poor_surface_fit(format!(
            "the depth around the visible keypoints lies [{}] mm from the plane fitted around the target, fewer than half within max_keypoint_plane_distance = {:.1} mm: the plane is on another surface",
            shown.join(", "),
            s.max_keypoint_plane_distance * 1e3
        )));
    }
    Ok(plane)
}

/// `target` is the colour pixel of the object centre (bbox centre); `pixels[k]` / `visible[k]`
/// are keypoint k's colour pixel and whether it is visible.
pub fn estimate(
    model: &ObjectModel,
    target: [f64; 2],
    pixels: &[[f64; 2]],
    visible: &[bool],
    depth: Option<&DepthView>,
    s: &PlanarSettings,
) -> Result<ObjectEstimate, EstimateFailure> {
    let Some(view) = depth else {
        return Err(EstimateFailure::lacks_data(
            "no depth image for the plane fit".into(),
        ));
    };
    let plane = target_plane(view, target, pixels, visible, s)?;
    // The normal faces the camera (at the origin).
    let n = if plane.normal.dot(&plane.centroid) > 0.0 {
        -plane.normal
    } else {
        plane.normal
    };
    // A basis of the plane: e1 from the camera x axis, e2 = n × e1.
    let cam_x = Vector3::x();
    let e1 = (cam_x - n * n.dot(&cam_x))
        .try_normalize(1e-9)
        .unwrap_or_else(|| (Vector3::y() - n * n.dot(&Vector3::y())).normalize());
    let e2 = n.cross(&e1);
    let on_plane = |px: [f64; 2]| plane.intersect_ray(&view.colour.ray(px[0], px[1]));

    let mut idx: Vec<usize> = (0..visible.len()).filter(|&k| visible[k]).collect();
    let cut: Vec<Option<Vector3<f64>>> = (0..pixels.len())
        .map(|k| {
            if visible[k] {
                on_plane(pixels[k])
            } else {
                None
            }
        })
        .collect();
    idx.retain(|&k| cut[k].is_some());
    let need = s.min_in_plane_keypoints as usize;
    if need >= 2 && idx.len() >= need {
        let to2 = |p: &Vector3<f64>| {
            Vector2::new((p - plane.centroid).dot(&e1), (p - plane.centroid).dot(&e2))
        };
        let mut used = idx.clone();
        let mut outliers = Vec::new();
        loop {
            let m2: Vec<Vector2<f64>> = used
                .iter()
                .map(|&k| {
                    Vector2::new(model.keypoints[k].position.x, model.keypoints[k].position.y)
                })
                .collect();
            let q2: Vec<Vector2<f64>> = used
                .iter()
                .map(|&k| to2(&cut[k].unwrap_or_default()))
                .collect();
            let (theta, t) = fit_2d(&m2, &q2);
            let (sn, cs) = theta.sin_cos();
            let res: Vec<f64> = m2
                .iter()
                .zip(&q2)
                .map(|(m, q)| {
                    (Vector2::new(cs * m.x - sn * m.y, sn * m.x + cs * m.y) + t - q).norm()
                })
                .collect();
            let (worst, worst_res) = res
                .iter()
                .enumerate()
                .max_by(|a, b| a.1.total_cmp(b.1))
                .map(|(i, r)| (i, *r))
                .unwrap_or((0, 0.0));
            if worst_res > s.keypoint_inlier_threshold && used.len() > need.max(2) {
                outliers.push(used.remove(worst));
                continue;
            }
            if worst_res > s.keypoint_inlier_threshold {
                return Err(EstimateFailure::inconsistent(format!(
                    "the visible keypoints do not fit the model's face (worst residual {worst_res:.4} m)"
                )));
            }
            let x = e1 * cs + e2 * sn;
            let y = n.cross(&x);
            let origin = plane.centroid + e1 * t.x + e2 * t.y;
            let origin = s.translation_correction.apply(&origin);
            let cam_T_object = frame_from_axes(&origin, &x, &y, &n);
            let rms = (res.iter().map(|r| r * r).sum::<f64>() / res.len() as f64).sqrt();
            outliers.sort();
            return Ok(ObjectEstimate {
                cam_T_grasps: model
                    .grasps
                    .iter()
                    .map(|g| cam_T_object * g.object_T_grasp)
                    .collect(),
                cam_T_object,
                fit_residual_m: rms,
                used_keypoints: used,
                outlier_keypoints: outliers,
                method: format!(
                    "plane_fit+keypoints ({} depth points, rms {:.2e} m)",
                    plane.count, plane.rms
                ),
                free_axis_cam: None,
            });
        }
    }
    if need > 0 && idx.len() < need {
        return Err(EstimateFailure::lacks_data(format!(
            "{} visible keypoints on the plane, {need} fix the in-plane rotation",
            idx.len()
        )));
    }
    // Free rotation about the normal: the target's ray on the plane.
    let Some(origin) = on_plane(target) else {
        return Err(EstimateFailure::inconsistent(
            "the target's ray runs parallel to the fitted plane".into(),
        ));
    };
    let origin = s.translation_correction.apply(&origin);
    let cam_T_object = frame_from_axes(&origin, &e1, &e2, &n);
    Ok(ObjectEstimate {
        cam_T_grasps: model
            .grasps
            .iter()
            .map(|g| cam_T_object * g.object_T_grasp)
            .collect(),
        cam_T_object,
        fit_residual_m: plane.rms,
        used_keypoints: vec![],
        outlier_keypoints: vec![],
        method: format!(
            "plane_fit ({} depth points, rms {:.2e} m)",
            plane.count, plane.rms
        ),
        free_axis_cam: Some(n),
    })
}
