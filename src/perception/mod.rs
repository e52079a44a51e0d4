//! Perception → grasp frames: object models, the perception input, the three seed estimators,
//! filters and ranking, and the re-view decision.
//!
//! Every estimate is made in the camera (optical) frame and brought into the robot base frame
//! with the hand-eye transform and the capture-time flange pose (seed 001, Eq. 3):
//! `base_T_grasp = base_T_flange * flange_T_cam * cam_T_grasp` (eye-in-hand) or
//! `base_T_cam * cam_T_grasp` (eye-to-hand).

pub mod axisymmetric;
pub mod camera;
pub mod depth;
pub mod input;
pub mod model;
pub mod planar;
pub mod pose_spec;
pub mod ranking;
pub mod review;
pub mod synthetic;
pub mod triples;

pub use axisymmetric::AxisymmetricSettings;
pub use camera::{CameraMount, DepthRange, Intrinsics, PinholeCamera};
pub use depth::{DepthFormat, DepthImage, DepthView, LookupSettings, PixelMap};
pub use input::{Detection, PerceptionInput};
pub use model::{EstimatorKind, GraspFrame, ModelKeypoint, ObjectModel, ShapePrimitive, Symmetry};
pub use planar::{PlanarSettings, TranslationCorrection};
pub use pose_spec::PoseSpec;
pub use ranking::{Filters, RankOrder, Rejection};
pub use review::{ReviewCounter, ReviewRequest, ReviewSettings, ReviewView};
pub use triples::{TripleTable, TriplesSettings};

use crate::kinematics::{base_T_flange, Data};
use crate::model::RobotModel;
use crate::spatial::Pose;
use nalgebra::{Point3, Vector3};

#[derive(Debug, thiserror::Error)]
pub enum PerceptionError {
    #[error("bad perception input:\n  {}", .problems.join("\n  "))]
    Input { problems: Vec<String> },
    #[error("depth image {path}: {reason}")]
    Depth { path: String, reason: String },
    #[error("bad perception setup:\n  {}", .problems.join("\n  "))]
    Setup { problems: Vec<String> },
}

/// One object's pose estimate, in the camera frame.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectEstimate {
    pub cam_T_object: Pose,
    /// `cam_T_grasp` for every grasp of the model, in the model's order.
    pub cam_T_grasps: Vec<Pose>,
    /// RMS distance (m) of the used keypoints to the fitted model.
    pub fit_residual_m: f64,
    pub used_keypoints: Vec<usize>,
    pub outlier_keypoints: Vec<usize>,
    pub method: String,
    /// Axis (camera frame) about which the rotation is free, when it is.
    pub free_axis_cam: Option<Vector3<f64>>,
}

/// The kind of an estimator's failure: whether looking again may cure it, and otherwise the
/// object's rejection code.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FailureKind {
    /// Too few keypoints or depth points: a re-view may cure it.
    LacksData,
    /// The keypoints do not agree with the model (`inconsistent_keypoints`).
    InconsistentKeypoints,
    /// The depth points the estimator fits a plane to are not one surface, or not the one the
    /// keypoints lie on (`poor_surface_fit`).
    PoorSurfaceFit,
}

impl FailureKind {
    /// The rejection code of an object whose estimate failed this way (without a re-view).
    pub fn code(&self) -> &'static str {
        match self {
            FailureKind::LacksData => "insufficient_data",
            FailureKind::InconsistentKeypoints => "inconsistent_keypoints",
            FailureKind::PoorSurfaceFit => "poor_surface_fit",
        }
    }
}

/// Why an estimator gave nothing. `LacksData` failures can be cured by looking again.
#[derive(Debug, Clone, PartialEq)]
pub struct EstimateFailure {
    pub reason: String,
    pub kind: FailureKind,
}

impl EstimateFailure {
    pub fn lacks_data(reason: String) -> EstimateFailure {
        EstimateFailure {
            reason,
            kind: FailureKind::LacksData,
        }
    }
    pub fn inconsistent(reason: String) -> EstimateFailure {
        EstimateFailure {
            reason,
            kind: FailureKind::InconsistentKeypoints,
        }
    }
    pub fn poor_surface_fit(reason: String) -> EstimateFailure {
        EstimateFailure {
            reason,
            kind: FailureKind::PoorSurfaceFit,
        }
    }
}

/// Everything fixed for a cell: the model with its precomputed tables, where the camera is,
/// the filters and the estimator settings.
#[derive(Debug, Clone)]
pub struct PerceptionSetup {
    pub model: ObjectModel,
    pub mount: CameraMount,
    pub filters: Filters,
    pub lookup: LookupSettings,
    pub triples: TriplesSettings,
    pub axisymmetric: AxisymmetricSettings,
    pub planar: PlanarSettings,
    /// Colour → depth pixel map; None = from the two cameras' intrinsics (identity when equal).
    pub pixel_map: Option<PixelMap>,
    pub review: ReviewSettings,
    /// What the camera measures: re-view poses must see the object within it.
    pub depth_range: DepthRange,
    /// Distance of the approach point before the grasp, along -z of the grasp frame (m).
    pub approach_distance: f64,
    /// The cell's up direction in base axes.
    pub up_base: Vector3<f64>,
    /// Radius of the model's keypoints about their centroid (m): the extent a re-view must
    /// keep inside the image.
    pub object_radius: f64,
    table: Option<TripleTable>,
    object_T_axis: Option<Pose>,
}

impl PerceptionSetup {
    /// Checks the model and settings and precomputes Algorithm 1's table.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        model: ObjectModel,
        mount: CameraMount,
        filters: Filters,
        lookup: LookupSettings,
        triples: TriplesSettings,
        axisymmetric: AxisymmetricSettings,
        planar: PlanarSettings,
        pixel_map: Option<PixelMap>,
        review: ReviewSettings,
        depth_range: DepthRange,
        approach_distance: f64,
        up_base: Vector3<f64>,
    ) -> Result<PerceptionSetup, PerceptionError> {
        let mut problems = model.problems("object");
        problems.extend(filters.problems("perception.filters"));
        problems.extend(lookup.problems("perception.depth_lookup"));
        problems.extend(triples.problems("perception.triples"));
        problems.extend(axisymmetric.problems("perception.axisymmetric"));
        problems.extend(planar.problems("perception.planar"));
        problems.extend(review.problems("review"));
        problems.extend(depth_range.problems("camera.min_depth", "camera.max_depth"));
        if let Some(m) = &pixel_map {
            problems.extend(m.problems("camera.depth.rgb_to_depth"));
        }
        if !(approach_distance.is_finite() && approach_distance >= 0.0) {
            problems.push(format!(
                "motion.approach_distance: must be >= 0, got {approach_distance}"
            ));
        }
        if up_base.norm() < 1e-9 || !up_base.iter().all(|v| v.is_finite()) {
            problems.push("up direction: must be a non-zero finite vector".into());
        }
        if !problems.is_empty() {
            return Err(PerceptionError::Setup { problems });
        }
        let table = (model.estimator == EstimatorKind::KeypointTriples)
            .then(|| triples::precompute(&model));
        let object_T_axis = model::axis_frame_in_object(&model);
        let object_radius = keypoint_radius(&model);
        Ok(PerceptionSetup {
            model,
            mount,
            filters,
            lookup,
            triples,
            axisymmetric,
            planar,
            pixel_map,
            review,
            depth_range,
            approach_distance,
            up_base: up_base.normalize(),
            object_radius,
            table,
            object_T_axis,
        })
    }

    pub fn triple_table(&self) -> Option<&TripleTable> {
        self.table.as_ref()
    }

    /// Visible keypoints below which the object needs a re-view.
    pub fn min_visible_keypoints(&self) -> u32 {
        self.review
            .min_visible_keypoints
            .unwrap_or(match self.model.estimator {
                EstimatorKind::KeypointTriples => 3,
                EstimatorKind::AxisymmetricPca => 2,
                EstimatorKind::Planar => self.planar.min_in_plane_keypoints,
            })
    }
}

/// Largest distance of a model keypoint from the keypoints' centroid (m).
fn keypoint_radius(model: &ObjectModel) -> f64 {
    let n = model.keypoints.len().max(1) as f64;
    let centroid = model
        .keypoints
        .iter()
        .fold(Vector3::zeros(), |a, k| a + k.position)
        / n;
    model
        .keypoints
        .iter()
        .map(|k| (k.position - centroid).norm())
        .fold(0.0, f64::max)
}

/// A capture: the parsed input, the flange pose at capture time and the depth image.
#[derive(Debug, Clone, Copy)]
pub struct Capture<'a> {
    pub input: &'a PerceptionInput,
    pub base_T_flange: Option<Pose>,
    /// The depth image and its camera (size and intrinsics).
    pub depth: Option<(&'a DepthImage, PinholeCamera)>,
}

impl<'a> Capture<'a> {
    /// Resolves `base_T_flange` from the input (given, or by FK of `q` on `robot`).
    pub fn new(
        input: &'a PerceptionInput,
        robot: Option<&RobotModel>,
        depth: Option<(&'a DepthImage, PinholeCamera)>,
    ) -> Result<Capture<'a>, PerceptionError> {
        let bad = |m: String| PerceptionError::Input { problems: vec![m] };
        // An image that does not match its camera would be looked up at the wrong pixels (or,
        // short of data, index past its end).
        if let Some((img, cam)) = &depth {
            if img.data.len() != img.width * img.height {
                return Err(bad(format!(
                    "depth: the image has {} values for {}x{} pixels",
                    img.data.len(),
                    img.width,
                    img.height
                )));
            }
            if (img.width, img.height) != (cam.width as usize, cam.height as usize) {
                return Err(bad(format!(
                    "depth: the image is {}x{}, its camera {}x{}",
                    img.width, img.height, cam.width, cam.height
                )));
            }
        }
        let base_T_flange = match (&input.base_T_flange, &input.q) {
            (Some(p), _) => Some(p.to_pose("base_T_flange").map_err(|e| bad(e.to_string()))?),
            (None, Some(q)) => {
                let robot = robot
                    .ok_or_else(|| bad("q: no robot model to compute base_T_flange from".into()))?;
                if q.len() != robot.dof() {
                    return Err(bad(format!(
                        "q: the robot '{}' has {} joints ({}), got {} values",
                        robot.name,
                        robot.dof(),
                        robot.joint_names.join(", "),
                        q.len()
                    )));
                }
                if let Some((i, v)) = robot.first_limit_violation(q) {
                    return Err(bad(format!(
                        "q[{i}]: joint '{}' = {v} is outside its limits [{}, {}]",
                        robot.joint_names[i], robot.limits[i].lower, robot.limits[i].upper
                    )));
                }
                let mut data = Data::new(robot);
                Some(base_T_flange(robot, &mut data, q).map_err(|e| bad(format!("q: {e}")))?)
            }
            (None, None) => None,
        };
        Ok(Capture {
            input,
            base_T_flange,
            depth,
        })
    }
}

/// A grasp the robot can try, in the base frame.
#[derive(Debug, Clone, PartialEq)]
pub struct GraspCandidate {
    pub object_id: u64,
    pub class: String,
    pub score: f64,
    pub estimator: EstimatorKind,
    pub method: String,
    pub grasp_name: String,
    pub grasp_index: usize,
    pub base_T_grasp: Pose,
    pub cam_T_grasp: Pose,
    pub base_T_object: Pose,
    /// `p_g - d z_g`, base frame.
    pub approach_point: Vector3<f64>,
    pub visible_keypoints: usize,
    pub used_keypoints: Vec<usize>,
    pub outlier_keypoints: Vec<usize>,
    pub fit_residual_m: f64,
    pub distance_to_camera_m: f64,
    /// Angle between the approach and straight down (rad).
    pub approach_tilt: f64,
    /// Base-frame axis about which the grasp may turn freely, when it may.
    pub free_axis_base: Option<Vector3<f64>>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Decision {
    /// The first candidate is the grasp to execute.
    Grasp,
    /// Look again first: see `review`.
    Review,
    /// Every object was rejected.
    NothingToGrasp,
}

#[derive(Debug, Clone, PartialEq)]
pub struct GraspReport {
    pub decision: Decision,
    /// Ranked, best first.
    pub candidates: Vec<GraspCandidate>,
    pub rejected: Vec<Rejection>,
    pub review: Option<ReviewRequest>,
    pub base_T_cam: Pose,
    pub warnings: Vec<String>,
}

struct Evaluated {
    index: usize,
    key: (u8, f64),
    outcome: Outcome,
}

enum Outcome {
    Candidate(Box<GraspCandidate>),
    Rejected(&'static str, String),
    NeedsReview {
        reason: String,
        centre_cam: Option<Vector3<f64>>,
    },
}

/// Estimates, filters and ranks every detected object, and decides: grasp, re-view or nothing.
/// Errors only on malformed input.
pub fn estimate_grasps(
    setup: &PerceptionSetup,
    cap: &Capture,
) -> Result<GraspReport, PerceptionError> {
    let input = cap.input;
    let mut problems = input.problems(setup.model.keypoints.len());
    if setup.mount.is_eye_in_hand() && cap.base_T_flange.is_none() {
        problems.push("base_T_flange, q: an eye-in-hand camera needs the flange pose or joint positions at capture time".into());
    }
    if !problems.is_empty() {
        return Err(PerceptionError::Input { problems });
    }
    let base_T_cam = setup
        .mount
        .base_T_cam(cap.base_T_flange.as_ref())
        .ok_or_else(|| PerceptionError::Input {
            problems: vec!["base_T_flange: missing".into()],
        })?;
    let mut warnings = Vec::new();
    let view = cap.depth.map(|(image, depth_cam)| DepthView {
        image,
        colour: input.camera,
        depth: depth_cam,
        map: setup
            .pixel_map
            .unwrap_or_else(|| PixelMap::between(&input.camera, &depth_cam)),
    });
    if input.depth.is_some() && cap.depth.is_none() {
        warnings.push("the input names a depth image but none was loaded".into());
    }
    let min_visible = setup.min_visible_keypoints() as usize;
    let down_base = -setup.up_base;

    let mut evaluated = Vec::with_capacity(input.objects.len());
    for (i, det) in input.objects.iter().enumerate() {
        let id = input.object_id(i);
        if let Some((code, reason)) = ranking::prefilter(det, &setup.model.name, &setup.filters) {
            evaluated.push(Evaluated {
                index: i,
                key: (2, 0.0),
                outcome: Outcome::Rejected(code, reason),
            });
            continue;
        }
        let n = setup.model.keypoints.len();
        let pixels: Vec<[f64; 2]> = det.keypoints.iter().map(|k| [k[0], k[1]]).collect();
        let visible: Vec<bool> = det
            .keypoints
            .iter()
            .map(|k| k[2] == input::VISIBLE as f64)
            .collect();
        let n_visible = visible.iter().filter(|v| **v).count();
        // 3D keypoints: given upstream, else looked up in the depth image.
        let mut points: Vec<Option<Vector3<f64>>> = vec![None; n];
        let mut lookup_notes = Vec::new();
        for k in 0..n {
            if !visible[k] {
                continue;
            }
            if let Some(p) = det.keypoints_cam.as_ref().and_then(|kc| kc[k]) {
                points[k] = Some(Vector3::new(p[0], p[1], p[2]));
            } else if let Some(v) = &view {
                match v.surface_point(pixels[k][0], pixels[k][1], &setup.lookup) {
                    Ok(p) => points[k] = Some(p),
                    Err(e) => lookup_notes.push(format!(
                        "keypoint {k} ('{}'): {}",
                        setup.model.keypoints[k].name, e.0
                    )),
                }
            }
        }
        let (uc, vc) = det.bbox.centre();
        let centre_cam = view
            .as_ref()
            .and_then(|v| {
                let wide = LookupSettings {
                    window_radius_px: setup.lookup.window_radius_px.max(4),
                    ..setup.lookup
                };
                v.surface_point(uc, vc, &wide).ok()
            })
            .or_else(|| {
                let mut z: Vec<f64> = points.iter().flatten().map(|p| p.z).collect();
                z.sort_by(f64::total_cmp);
                z.get(z.len() / 2).map(|&z| input.camera.ray(uc, vc) * z)
            });
        let result = if n_visible < min_visible {
            Err(EstimateFailure::lacks_data(format!(
                "{n_visible} visible keypoints, {min_visible} needed"
            )))
        } else {
            match setup.model.estimator {
                EstimatorKind::KeypointTriples => match &setup.table {
                    Some(t) => triples::estimate(&setup.model, t, &points, &setup.triples),
                    None => Err(EstimateFailure::inconsistent("no triple table".into())),
                },
                EstimatorKind::AxisymmetricPca => match &setup.object_T_axis {
                    Some(ax) => axisymmetric::estimate(
                        &setup.model,
                        ax,
                        &points,
                        pixels[0],
                        view.as_ref(),
                        &setup.axisymmetric,
                    ),
                    None => Err(EstimateFailure::inconsistent(
                        "the model has no axis frame".into(),
                    )),
                },
                EstimatorKind::Planar => planar::estimate(
                    &setup.model,
                    [uc, vc],
                    &pixels,
                    &visible,
                    view.as_ref(),
                    &setup.planar,
                ),
            }
        };
        let outcome = match result {
            Err(f) => {
                let mut reason = f.reason;
                if !lookup_notes.is_empty() {
                    reason = format!(
                        "{reason}; depth lookups failed: {}",
                        lookup_notes.join("; ")
                    );
                }
                match f.kind {
                    FailureKind::LacksData => Outcome::NeedsReview { reason, centre_cam },
                    kind => Outcome::Rejected(kind.code(), reason),
                }
            }
            Ok(est) => {
                // Seed 001, step 3: of the grasps approachable from above, the one closest to the camera.
                let mut best: Option<(usize, f64, f64)> = None;
                let mut tilts = Vec::new();
                for (g, cam_T_grasp) in est.cam_T_grasps.iter().enumerate() {
                    let z_base = (base_T_cam * cam_T_grasp).rotation * Vector3::z();
                    let tilt = z_base.angle(&down_base);
                    tilts.push(tilt);
                    if tilt > setup.filters.max_approach_tilt {
                        continue;
                    }
                    let d = cam_T_grasp.translation.vector.norm();
                    if best.is_none_or(|(_, bd, _)| d < bd) {
                        best = Some((g, d, tilt));
                    }
                }
                match best {
                    None => Outcome::Rejected(
                        "no_approachable_grasp",
                        format!(
                            "every grasp approaches more than {:.1}° from straight down ({})",
                            setup.filters.max_approach_tilt.to_degrees(),
                            tilts
                                .iter()
                                .map(|t| format!("{:.1}°", t.to_degrees()))
                                .collect::<Vec<_>>()
                                .join(", ")
                        ),
                    ),
                    Some((g, d, tilt)) => {
                        let cam_T_grasp = est.cam_T_grasps[g];
                        let base_T_grasp = base_T_cam * cam_T_grasp;
                        let z = base_T_grasp.rotation * Vector3::z();
                        Outcome::Candidate(Box::new(GraspCandidate {
                            object_id: id,
                            class: det.class.clone(),
                            score: det.score,
                            estimator: setup.model.estimator,
                            method: est.method.clone(),
                            grasp_name: setup.model.grasps[g].name.clone(),
                            grasp_index: g,
                            base_T_grasp,
                            cam_T_grasp,
                            base_T_object: base_T_cam * est.cam_T_object,
                            approach_point: base_T_grasp.translation.vector
                                - z * setup.approach_distance,
                            visible_keypoints: n_visible,
                            used_keypoints: est.used_keypoints.clone(),
                            outlier_keypoints: est.outlier_keypoints.clone(),
                            fit_residual_m: est.fit_residual_m,
                            distance_to_camera_m: d,
                            approach_tilt: tilt,
                            free_axis_base: est.free_axis_cam.map(|a| base_T_cam.rotation * a),
                        }))
                    }
                }
            }
        };
        let distance = match &outcome {
            Outcome::Candidate(c) => Some(c.distance_to_camera_m),
            Outcome::NeedsReview { centre_cam, .. } => centre_cam.map(|c| c.norm()),
            Outcome::Rejected(..) => None,
        };
        let key = match outcome {
            Outcome::Rejected(..) => (2, 0.0),
            _ => ranking::rank_key(setup.filters.order, det.score, distance),
        };
        evaluated.push(Evaluated {
            index: i,
            key,
            outcome,
        });
    }
    evaluated.sort_by(|a, b| {
        a.key
            .0
            .cmp(&b.key.0)
            .then(a.key.1.total_cmp(&b.key.1))
            .then(a.index.cmp(&b.index))
    });

    let mut candidates = Vec::new();
    let mut rejected = Vec::new();
    let mut review = None;
    for e in evaluated {
        let det = &input.objects[e.index];
        let id = input.object_id(e.index);
        let reject = |code: &'static str, reason: String| Rejection {
            object_id: id,
            class: det.class.clone(),
            code,
            reason,
        };
        match e.outcome {
            Outcome::Candidate(c) => candidates.push(*c),
            Outcome::Rejected(code, reason) => rejected.push(reject(code, reason)),
            Outcome::NeedsReview { reason, centre_cam } => {
                let is_best = candidates.is_empty() && review.is_none();
                if !is_best {
                    rejected.push(reject("insufficient_data", reason));
                } else if !setup.mount.is_eye_in_hand() {
                    rejected.push(reject(
                        "cannot_review",
                        format!("{reason}; the camera is fixed (eye-to-hand), so there is no other view"),
                    ));
                } else if input.review_attempt >= setup.review.max_attempts {
                    rejected.push(reject(
                        "review_exhausted",
                        format!(
                            "{reason}; {} of {} re-views used, object skipped",
                            input.review_attempt, setup.review.max_attempts
                        ),
                    ));
                } else if let Some(c) = centre_cam {
                    let centre_base = (base_T_cam * Point3::from(c)).coords;
                    let flange_T_cam = match setup.mount {
                        CameraMount::EyeInHand { flange_T_cam } => Some(flange_T_cam),
                        CameraMount::EyeToHand { .. } => None,
                    };
                    let req = review::ViewRequirements {
                        camera: input.camera,
                        depth: setup.depth_range,
                        object_radius: setup.object_radius,
                    };
                    let (views, rejected_views) = review::view_candidates(
                        &base_T_cam,
                        &centre_base,
                        &setup.up_base,
                        &setup.review,
                        &req,
                        flange_T_cam.as_ref(),
                    );
                    if views.is_empty() {
                        let why: Vec<String> = rejected_views
                            .iter()
                            .map(|v| format!("{:+.1}°: {}", v.angle.to_degrees(), v.reason))
                            .collect();
                        rejected.push(reject(
                            "cannot_review",
                            format!(
                                "{reason}; no view on the re-view circle sees it ({})",
                                why.join("; ")
                            ),
                        ));
                    } else {
                        review = Some(ReviewRequest {
                            object_id: id,
                            reason,
                            attempt: input.review_attempt + 1,
                            max_attempts: setup.review.max_attempts,
                            centre_base,
                            radius: setup.review.radius,
                            views,
                            rejected_views,
                        });
                    }
                } else {
                    rejected.push(reject(
                        "cannot_review",
                        format!("{reason}; no depth at the bbox centre to aim a re-view at"),
                    ));
                }
            }
        }
    }
    let decision = if review.is_some() {
        Decision::Review
    } else if candidates.is_empty() {
        Decision::NothingToGrasp
    } else {
        Decision::Grasp
    };
    Ok(GraspReport {
        decision,
        candidates,
        rejected,
        review,
        base_T_cam,
        warnings,
    })
}
