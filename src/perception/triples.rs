//! Keypoint triples, seed 001 Algorithms 1-2, and a rigid least-squares fit of all visible
//! keypoints with outlier rejection.
//!
//! Algorithm 1 (once per model): for each of the C(N, 3) keypoint triples, the plane frame
//! `object_T_triple` and every grasp relative to it, `triple_T_grasp = object_T_triple^-1 *
//! object_T_grasp` (Eq. 2). Algorithm 2 (runtime): measure the plane frame of a visible triple
//! in the camera, `cam_T_triple`, and compose `cam_T_grasp = cam_T_triple * triple_T_grasp`.
//! Beyond the paper: every visible triple proposes a pose and the one most keypoints agree with
//! wins (a deterministic, exhaustive RANSAC), then with 4 or more agreeing keypoints the pose is
//! refined by a rigid least-squares (Kabsch) fit and the RMS residual is reported. Of proposals
//! that as many keypoints agree with, the one keeping fewer *suspects* wins, then the one with
//! the lower residual: a suspect is a keypoint whose depth disagrees with the surface the other
//! keypoints fix (a depth lookup on an occluder), and a proposal can only keep it by tilting
//! the pose, which the residual shows.

use super::model::{frame_from_axes, ObjectModel};
use super::{EstimateFailure, ObjectEstimate};
use crate::spatial::Pose;
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq)]
pub struct TripleEntry {
    /// Keypoint indices, ordered so that the edge 0 → 1 is the triangle's longest.
    pub indices: [usize; 3],
    pub object_T_triple: Pose,
    /// `triple_T_grasp` for every grasp of the model, in the model's order.
    pub triple_T_grasp: Vec<Pose>,
    /// Smallest altitude of the model triangle (m): how well the triple fixes a frame.
    pub min_altitude: f64,
}

/// Algorithm 1's output: one entry per non-collinear triple.
#[derive(Debug, Clone, PartialEq)]
pub struct TripleTable {
    pub entries: Vec<TripleEntry>,
    pub n_keypoints: usize,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TriplesSettings {
    /// Refine with a least-squares fit when 4 or more keypoints agree.
    pub least_squares: bool,
    /// A keypoint farther than this from the fitted model is an outlier (m).
    pub inlier_threshold: f64,
    /// Triples whose model triangle has a smaller altitude are too thin to use (m).
    pub min_triangle_altitude: f64,
}

impl Default for TriplesSettings {
    fn default() -> Self {
        TriplesSettings {
            least_squares: true,
            inlier_threshold: 0.008,
            min_triangle_altitude: 0.01,
        }
    }
}

impl TriplesSettings {
    pub fn problems(&self, what: &str) -> Vec<String> {
        let mut p = Vec::new();
        if !(self.inlier_threshold.is_finite() && self.inlier_threshold > 0.0) {
            p.push(format!(
                "{what}.inlier_threshold: must be positive, got {}",
                self.inlier_threshold
            ));
        }
        if !(self.min_triangle_altitude.is_finite() && self.min_triangle_altitude >= 0.0) {
            p.push(format!(
                "{what}.min_triangle_altitude: must be >= 0, got {}",
                self.min_triangle_altitude
            ));
        }
        p
    }
}

/// The plane frame of three points: origin at the centroid, x along p0 → p1, z the normal of
/// (p1 - p0) × (p2 - p0). None for (nearly) collinear points.
pub fn triple_frame(p0: &Vector3<f64>, p1: &Vector3<f64>, p2: &Vector3<f64>) -> Option<Pose> {
    let x = (p1 - p0).try_normalize(1e-12)?;
    let z = (p1 - p0).cross(&(p2 - p0)).try_normalize(1e-12)?;
    let y = z.cross(&x);
    let c = (p0 + p1 + p2) / 3.0;
    Some(frame_from_axes(&c, &x, &y, &z))
}

fn min_altitude(p: [&Vector3<f64>; 3]) -> f64 {
    let area2 = (p[1] - p[0]).cross(&(p[2] - p[0])).norm();
    let longest = (p[1] - p[0])
        .norm()
        .max((p[2] - p[1]).norm())
        .max((p[0] - p[2]).norm());
    if longest <= 0.0 {
        0.0
    } else {
        area2 / longest
    }
}

/// Algorithm 1.
pub fn precompute(model: &ObjectModel) -> TripleTable {
    let k: Vec<Vector3<f64>> = model.keypoints.iter().map(|k| k.position).collect();
    let n = k.len();
    let mut entries = Vec::new();
    for a in 0..n {
        for b in a + 1..n {
            for c in b + 1..n {
                // Put the longest edge first: the x axis then rests on the best-measured direction.
                let edges = [(a, b, c), (b, c, a), (c, a, b)];
                let &(i0, i1, i2) = edges
                    .iter()
                    .max_by(|x, y| {
                        (k[x.1] - k[x.0])
                            .norm()
                            .total_cmp(&(k[y.1] - k[y.0]).norm())
                    })
                    .unwrap_or(&(a, b, c));
                let Some(object_T_triple) = triple_frame(&k[i0], &k[i1], &k[i2]) else {
                    continue;
                };
                let inv = object_T_triple.inverse();
                entries.push(TripleEntry {
                    indices: [i0, i1, i2],
                    object_T_triple,
                    triple_T_grasp: model
                        .grasps
                        .iter()
                        .map(|g| inv * g.object_T_grasp)
                        .collect(),
                    min_altitude: min_altitude([&k[i0], &k[i1], &k[i2]]),
                });
            }
        }
    }
    TripleTable {
        entries,
        n_keypoints: n,
    }
}

/// Rigid least-squares fit `p ≈ R m + t` (Kabsch, proper rotation). None below 3 points or
/// for collinear sets.
pub fn fit_rigid(model_pts: &[Vector3<f64>], measured: &[Vector3<f64>]) -> Option<Pose> {
    if model_pts.len() < 3 || model_pts.len() != measured.len() {
        return None;
    }
    let n = model_pts.len() as f64;
    let cm = model_pts.iter().sum::<Vector3<f64>>() / n;
    let cp = measured.iter().sum::<Vector3<f64>>() / n;
    let mut h = Matrix3::zeros();
    for (m, p) in model_pts.iter().zip(measured) {
        h += (m - cm) * (p - cp).transpose();
    }
    let svd = h.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    let mut sv: Vec<f64> = svd.singular_values.iter().copied().collect();
    sv.sort_by(f64::total_cmp);
    if sv[1] <= 1e-12 * sv[2].max(1e-300) {
        return None;
    }
    let v = v_t.transpose();
    let d = (v * u.transpose()).determinant().signum();
    let r = v * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * u.transpose();
    let t = cp - r * cm;
    let rot = nalgebra::Rotation3::from_matrix_unchecked(r);
    Some(Pose::from_parts(
        nalgebra::Translation3::from(t),
        nalgebra::UnitQuaternion::from_rotation_matrix(&rot),
    ))
}

fn rms(
    cam_T_object: &Pose,
    model: &[Vector3<f64>],
    pts: &[Option<Vector3<f64>>],
    idx: &[usize],
) -> f64 {
    if idx.is_empty() {
        return 0.0;
    }
    let s: f64 = idx
        .iter()
        .filter_map(|&i| {
            pts[i].map(|p| {
                (cam_T_object * nalgebra::Point3::from(model[i]) - nalgebra::Point3::from(p))
                    .norm_squared()
            })
        })
        .sum();
    (s / idx.len() as f64).sqrt()
}

/// A keypoint is a suspect when its depth disagrees with the others' by more than this many
/// inlier thresholds. The fit of five noisy keypoints predicts the sixth's depth to within a
/// few millimetres only: at 1.4 px and 2 mm of noise, up to 10 mm for the seed cell's part
/// (over 1200 cases), against 13-15 mm for a depth 21.6 mm off that a tilted pose accommodates.
const SUSPECT_FACTOR: f64 = 1.5;

/// For each keypoint of `set`: how far (m) its measured point lies, along its camera ray, from
/// where the rigid fit of the other keypoints of `set` puts it. A depth lookup that lands on an
/// occluder or on the background moves a point along its ray, pixel noise moves it across.
/// Empty below 6 keypoints: a fit of 4 noisy keypoints predicts the fifth's depth too loosely
/// to judge it (at 1.4 px and 2 mm of noise, up to 14 mm off for the seed cell's part).
fn depth_disagreement(
    model: &[Vector3<f64>],
    pts: &[Option<Vector3<f64>>],
    set: &[usize],
) -> Vec<(usize, f64)> {
    if set.len() < 6 {
        return Vec::new();
    }
    let mut out = Vec::with_capacity(set.len());
    for &i in set {
        let Some(p) = pts[i] else { continue };
        let others: Vec<usize> = set.iter().copied().filter(|&j| j != i).collect();
        let mp: Vec<Vector3<f64>> = others.iter().map(|&j| model[j]).collect();
        let pp: Vec<Vector3<f64>> = others.iter().map(|&j| pts[j].unwrap_or_default()).collect();
        let (Some(fit), Some(ray)) = (fit_rigid(&mp, &pp), p.try_normalize(1e-12)) else {
            continue;
        };
        let predicted = (fit * nalgebra::Point3::from(model[i])).coords;
        out.push((i, (p - predicted).dot(&ray).abs()));
    }
    out
}

/// The keypoint of `set` whose depth disagrees most with the others', if by more than `thr`.
fn worst_suspect(
    model: &[Vector3<f64>],
    pts: &[Option<Vector3<f64>>],
    set: &[usize],
    thr: f64,
) -> Option<usize> {
    depth_disagreement(model, pts, set)
        .into_iter()
        .filter(|(_, d)| *d > thr)
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(i, _)| i)
}

fn inliers(
    cam_T_object: &Pose,
    model: &[Vector3<f64>],
    pts: &[Option<Vector3<f64>>],
    visible: &[usize],
    thr: f64,
) -> Vec<usize> {
    visible
        .iter()
        .copied()
        .filter(|&i| {
            pts[i].is_some_and(|p| {
                (cam_T_object * nalgebra::Point3::from(model[i]) - nalgebra::Point3::from(p)).norm()
                    <= thr
            })
        })
        .collect()
}

/// The proposal of a visible triple that most keypoints agree with.
struct Consensus {
    entry: usize,
    inliers: Vec<usize>,
    cam_T_triple: Pose,
    cam_T_object: Pose,
}

/// Every usable visible triple proposes a pose; keep the one with most agreeing keypoints,
/// then the fewest suspects among them, then the lowest residual, then the best-conditioned.
fn consensus(
    table: &TripleTable,
    m: &[Vector3<f64>],
    points_cam: &[Option<Vector3<f64>>],
    visible: &[usize],
    s: &TriplesSettings,
) -> Option<Consensus> {
    let is_vis = |i: usize| points_cam.get(i).is_some_and(|p| p.is_some());
    let suspects: Vec<usize> = depth_disagreement(m, points_cam, visible)
        .into_iter()
        .filter(|(_, d)| *d > SUSPECT_FACTOR * s.inlier_threshold)
        .map(|(i, _)| i)
        .collect();
    let suspects_in = |inl: &[usize]| inl.iter().filter(|i| suspects.contains(i)).count();
    let mut best: Option<(Consensus, f64)> = None;
    for (entry, e) in table.entries.iter().enumerate() {
        if !e.indices.iter().all(|&i| is_vis(i)) || e.min_altitude < s.min_triangle_altitude {
            continue;
        }
        let p = e.indices.map(|i| points_cam[i].unwrap_or_default());
        let Some(cam_T_triple) = triple_frame(&p[0], &p[1], &p[2]) else {
            continue;
        };
        let cam_T_object = cam_T_triple * e.object_T_triple.inverse();
        let inl = inliers(&cam_T_object, m, points_cam, visible, s.inlier_threshold);
        let err = rms(&cam_T_object, m, points_cam, &inl);
        let better = best.as_ref().is_none_or(|(b, b_err)| {
            inl.len()
                .cmp(&b.inliers.len())
                .then_with(|| suspects_in(&b.inliers).cmp(&suspects_in(&inl)))
                .then_with(|| b_err.total_cmp(&err))
                .then_with(|| {
                    e.min_altitude
                        .total_cmp(&table.entries[b.entry].min_altitude)
                })
                == std::cmp::Ordering::Greater
        });
        if better {
            let c = Consensus {
                entry,
                inliers: inl,
                cam_T_triple,
                cam_T_object,
            };
            best = Some((c, err));
        }
    }
    best.map(|(c, _)| c)
}

/// Rigid least-squares refits from the consensus `used`, re-selecting the inliers each time. A
/// suspect the fit accommodates (its depth off the others' surface, yet within the threshold
/// of a pose it tilts) is dropped for good while 5 keypoints remain.
fn refine(
    m: &[Vector3<f64>],
    points_cam: &[Option<Vector3<f64>>],
    visible: &[usize],
    mut used: Vec<usize>,
    mut pose: Pose,
    thr: f64,
) -> (Pose, Vec<usize>) {
    let fit = |set: &[usize]| {
        let mp: Vec<Vector3<f64>> = set.iter().map(|&i| m[i]).collect();
        let pp: Vec<Vector3<f64>> = set
            .iter()
            .map(|&i| points_cam[i].unwrap_or_default())
            .collect();
        fit_rigid(&mp, &pp)
    };
    let mut dropped: Vec<usize> = Vec::new();
    for _ in 0..(3 + visible.len()) {
        let Some(f) = fit(&used) else {
            break;
        };
        pose = f;
        if let Some(w) = worst_suspect(m, points_cam, &used, SUSPECT_FACTOR * thr) {
            let without: Vec<usize> = used.iter().copied().filter(|&i| i != w).collect();
            if fit(&without).is_some() {
                dropped.push(w);
                used = without;
                continue;
            }
        }
        let mut next = inliers(&pose, m, points_cam, visible, thr);
        next.retain(|i| !dropped.contains(i));
        if next == used || next.len() < 4 {
            break;
        }
        used = next;
    }
    (pose, used)
}

/// Algorithm 2 with the robust least-squares extension. `points_cam[k]` is the measured 3D
/// position of model keypoint k, when visible.
pub fn estimate(
    model: &ObjectModel,
    table: &TripleTable,
    points_cam: &[Option<Vector3<f64>>],
    s: &TriplesSettings,
) -> Result<ObjectEstimate, EstimateFailure> {
    let m: Vec<Vector3<f64>> = model.keypoints.iter().map(|k| k.position).collect();
    let visible: Vec<usize> = (0..points_cam.len())
        .filter(|&i| points_cam[i].is_some())
        .collect();
    if visible.len() < 3 {
        return Err(EstimateFailure::lacks_data(format!(
            "{} keypoints with 3D positions, the triples estimator needs 3",
            visible.len()
        )));
    }
    let Some(Consensus {
        entry: e_idx,
        inliers: inl,
        cam_T_triple,
        cam_T_object,
    }) = consensus(table, &m, points_cam, &visible, s)
    else {
        return Err(EstimateFailure::lacks_data(format!(
            "the {} visible keypoints form no triangle with an altitude of at least {} m",
            visible.len(),
            s.min_triangle_altitude
        )));
    };
    if inl.len() < 3 {
        return Err(EstimateFailure::inconsistent(format!(
            "no three visible keypoints agree with the model within {} m",
            s.inlier_threshold
        )));
    }
    let outliers: Vec<usize> = visible
        .iter()
        .copied()
        .filter(|i| !inl.contains(i))
        .collect();
    if s.least_squares && inl.len() >= 4 {
        let (pose, used) = refine(
            &m,
            points_cam,
            &visible,
            inl,
            cam_T_object,
            s.inlier_threshold,
        );
        let residual = rms(&pose, &m, points_cam, &used);
        let outliers: Vec<usize> = visible
            .iter()
            .copied()
            .filter(|i| !used.contains(i))
            .collect();
        return Ok(ObjectEstimate {
            cam_T_grasps: model
                .grasps
                .iter()
                .map(|g| pose * g.object_T_grasp)
                .collect(),
            cam_T_object: pose,
            fit_residual_m: residual,
            used_keypoints: used,
            outlier_keypoints: outliers,
            method: "least_squares".into(),
            free_axis_cam: None,
        });
    }
    // The paper's path: the best-conditioned agreeing triple and the precomputed triple_T_grasp.
    let (e_idx, cam_T_triple, cam_T_object) = {
        let mut pick = (e_idx, cam_T_triple, cam_T_object);
        let mut best_alt = table.entries[e_idx].min_altitude;
        for (i, e) in table.entries.iter().enumerate() {
            if e.indices.iter().all(|k| inl.contains(k)) && e.min_altitude > best_alt + 1e-9 {
                let p = e.indices.map(|k| points_cam[k].unwrap_or_default());
                if let Some(ct) = triple_frame(&p[0], &p[1], &p[2]) {
                    pick = (i, ct, ct * e.object_T_triple.inverse());
                    best_alt = e.min_altitude;
                }
            }
        }
        pick
    };
    let e = &table.entries[e_idx];
    Ok(ObjectEstimate {
        cam_T_grasps: e.triple_T_grasp.iter().map(|t| cam_T_triple * t).collect(),
        cam_T_object,
        fit_residual_m: rms(&cam_T_object, &m, points_cam, &inl),
        used_keypoints: e.indices.to_vec(),
        outlier_keypoints: outliers,
        method: format!("triple {:?}", e.indices),
        free_axis_cam: None,
    })
}
