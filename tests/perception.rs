//! Perception: the three estimators on synthetic data with a known truth, ranking and filters,
//! the re-view decision, bad input, and the example files.
#![allow(non_snake_case)]

use nalgebra::{Point3, Translation3, UnitQuaternion, Vector3};
use pickcell::cell::Cell;
use pickcell::perception::review::{next_view_pose, pointing_error};
use pickcell::perception::synthetic::{SyntheticCapture, SyntheticSettings};
use pickcell::perception::{
    estimate_grasps, Capture, Decision, DepthFormat, DepthImage, EstimatorKind, GraspReport,
    PerceptionError, PerceptionInput, RankOrder, Symmetry,
};
use pickcell::spatial::Pose;
use std::path::{Path, PathBuf};

fn cell(name: &str) -> Cell {
    Cell::resolve(&format!(
        "{}/cell_configs/{name}.toml",
        env!("CARGO_MANIFEST_DIR")
    ))
    .expect("cell loads")
}

fn run(cell: &Cell, cap: &pickcell::perception::synthetic::SyntheticCapture) -> GraspReport {
    let depth = cap.depth.as_ref().map(|d| (d, cap.depth_camera));
    let c = Capture::new(&cap.input, Some(&cell.robot), depth).expect("capture");
    estimate_grasps(&cell.perception, &c).expect("estimate")
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Position (m) and orientation (rad) errors of the chosen grasp against the truth, over `n`
/// seeded single-object scenes. For axisymmetric models the rotation about the axis is free,
/// so the orientation error is the angle between the true and estimated axes.
fn accuracy(name: &str, n: usize, max_tilt: f64) -> (Vec<f64>, Vec<f64>, usize) {
    let cell = cell(name);
    let q = cell.view_configurations[0].clone();
    let base_T_cam = cell.base_T_cam(&q).unwrap();
    let model = &cell.config.object;
    let (mut ep, mut eo, mut failures) = (Vec::new(), Vec::new(), 0);
    for seed in 0..n as u64 {
        let objects = cell.random_bin_objects(1, max_tilt, 1000 + seed);
        let s = SyntheticSettings {
            seed,
            pixel_noise_px: 1.0,
            depth_noise_m: 0.002,
            ..SyntheticSettings::default()
        };
        let cap = cell.synthetic_capture(&q, &objects, &s).unwrap();
        let report = run(&cell, &cap);
        let Some(c) = report.candidates.first() else {
            failures += 1;
            continue;
        };
        assert_eq!(report.decision, Decision::Grasp, "seed {seed}: {report:?}");
        let truth = &cap.truth[0];
        let true_grasp =
            base_T_cam * truth.cam_T_object * model.grasps[c.grasp_index].object_T_grasp;
        ep.push((c.base_T_grasp.translation.vector - true_grasp.translation.vector).norm());
        let angle = match model.symmetry {
            Symmetry::Axisymmetric { axis } => {
                let a_true = (base_T_cam * truth.cam_T_object).rotation * axis.into_inner();
                let a_est = c.base_T_object.rotation * axis.into_inner();
                a_true.angle(&a_est)
            }
            _ => c.base_T_grasp.rotation.angle_to(&true_grasp.rotation),
        };
        eo.push(angle);
    }
    (ep, eo, failures)
}

fn check_accuracy(name: &str, estimator: EstimatorKind, max_tilt: f64) {
    assert_eq!(cell(name).config.object.estimator, estimator);
    let (ep, eo, failures) = accuracy(name, 50, max_tilt);
    let (mp, mo) = (median(ep.clone()), median(eo.clone()));
    eprintln!(
        "{name} ({}): {} of 50 estimated, median position error {:.2} mm, median orientation error {:.2}°, max {:.2} mm / {:.2}°",
        estimator.name(),
        ep.len(),
        mp * 1e3,
        mo.to_degrees(),
        ep.iter().cloned().fold(0.0, f64::max) * 1e3,
        eo.iter().cloned().fold(0.0, f64::max).to_degrees()
    );
    assert!(
        failures <= 5,
        "{name}: {failures} of 50 scenes gave no candidate"
    );
    assert!(
        mp < 0.003,
        "{name}: median position error {:.2} mm",
        mp * 1e3
    );
    assert!(
        mo < 2f64.to_radians(),
        "{name}: median orientation error {:.2}°",
        mo.to_degrees()
    );
}

#[test]
fn keypoint_triples_meet_the_accuracy_target() {
    check_accuracy("panda_auto_parts", EstimatorKind::KeypointTriples, 0.35);
}

#[test]
fn axisymmetric_pca_meets_the_accuracy_target() {
    check_accuracy("aubo_i3_bobbins", EstimatorKind::AxisymmetricPca, 0.2);
}

#[test]
fn planar_meets_the_accuracy_target() {
    check_accuracy("denso_vs6556_usb_packs", EstimatorKind::Planar, 0.35);
}

// ---------------------------------------------------------------------------------------------
// Estimator details

#[test]
fn triples_table_has_every_non_collinear_triple_and_three_keypoints_suffice() {
    let cell = cell("panda_auto_parts");
    let n = cell.config.object.keypoints.len();
    let table = cell.perception.triple_table().unwrap();
    assert_eq!(table.entries.len(), n * (n - 1) * (n - 2) / 6);
    // Algorithm 1: object_T_triple * triple_T_grasp = object_T_grasp for every entry and grasp.
    for e in &table.entries {
        for (g, t) in cell.config.object.grasps.iter().zip(&e.triple_T_grasp) {
            let back = e.object_T_triple * t;
            assert!(
                (back.to_homogeneous() - g.object_T_grasp.to_homogeneous())
                    .abs()
                    .max()
                    < 1e-12
            );
        }
    }
    // Keep exactly three visible keypoints: the paper's triple path runs.
    let q = cell.view_configurations[0].clone();
    let base_T_cam = cell.base_T_cam(&q).unwrap();
    let mut ep = Vec::new();
    for seed in 0..20u64 {
        let objects = cell.random_bin_objects(1, 0.3, 500 + seed);
        let s = SyntheticSettings {
            seed,
            ..SyntheticSettings::default()
        };
        let mut cap = cell.synthetic_capture(&q, &objects, &s).unwrap();
        let det = &mut cap.input.objects[0];
        let mut kept = 0;
        for k in det.keypoints.iter_mut() {
            if k[2] == 2.0 {
                kept += 1;
                if kept > 3 {
                    *k = [0.0, 0.0, 0.0];
                }
            }
        }
        assert_eq!(
            kept.min(3),
            3,
            "seed {seed}: fewer than 3 visible to start with"
        );
        let report = run(&cell, &cap);
        let c = report
            .candidates
            .first()
            .unwrap_or_else(|| panic!("seed {seed}: {report:?}"));
        assert!(c.method.starts_with("triple"), "{}", c.method);
        assert_eq!(c.visible_keypoints, 3);
        let truth = base_T_cam
            * cap.truth[0].cam_T_object
            * cell.config.object.grasps[c.grasp_index].object_T_grasp;
        ep.push((c.base_T_grasp.translation.vector - truth.translation.vector).norm());
    }
    let m = median(ep);
    eprintln!(
        "triples with 3 keypoints: median position error {:.2} mm",
        m * 1e3
    );
    assert!(m < 0.006, "median {m}");
}

#[test]
fn least_squares_rejects_an_outlier_keypoint_and_reports_it() {
    let cell = cell("panda_auto_parts");
    let q = cell.view_configurations[0].clone();
    let base_T_cam = cell.base_T_cam(&q).unwrap();
    let mut checked = 0;
    for seed in 0..10u64 {
        let objects = cell.random_bin_objects(1, 0.2, 700 + seed);
        let s = SyntheticSettings {
            seed,
            keypoints_cam: true,
            render_depth: false,
            ..SyntheticSettings::default()
        };
        let mut cap = cell.synthetic_capture(&q, &objects, &s).unwrap();
        let det = &mut cap.input.objects[0];
        if det.visible_count() < 5 {
            continue;
        }
        // Corrupt one visible keypoint's 3D position by 4 cm.
        let k = (0..det.keypoints.len())
            .find(|&k| det.keypoints[k][2] == 2.0)
            .unwrap();
        let kc = det.keypoints_cam.as_mut().unwrap();
        let p = kc[k].unwrap();
        kc[k] = Some([p[0] + 0.04, p[1], p[2]]);
        let report = run(&cell, &cap);
        let c = &report.candidates[0];
        assert_eq!(c.method, "least_squares");
        assert_eq!(c.outlier_keypoints, vec![k], "seed {seed}");
        assert!(c.fit_residual_m < 0.004, "residual {}", c.fit_residual_m);
        let truth = base_T_cam
            * cap.truth[0].cam_T_object
            * cell.config.object.grasps[c.grasp_index].object_T_grasp;
        assert!((c.base_T_grasp.translation.vector - truth.translation.vector).norm() < 0.005);
        checked += 1;
    }
    assert!(
        checked >= 5,
        "only {checked} scenes had 5 visible keypoints"
    );
}

#[test]
fn planar_survives_depth_holes_and_the_translation_correction_applies() {
    let mut c = cell("denso_vs6556_usb_packs");
    let q = c.view_configurations[0].clone();
    let base_T_cam = c.base_T_cam(&q).unwrap();
    let mut errs = Vec::new();
    for seed in 0..20u64 {
        let objects = c.random_bin_objects(1, 0.3, 300 + seed);
        let s = SyntheticSettings {
            seed,
            hole_probability: 0.3,
            hole_blobs: 40,
            ..SyntheticSettings::default()
        };
        let cap = c.synthetic_capture(&q, &objects, &s).unwrap();
        let report = run(&c, &cap);
        let cand = report
            .candidates
            .first()
            .unwrap_or_else(|| panic!("seed {seed}: {report:?}"));
        let truth =
            base_T_cam * cap.truth[0].cam_T_object * c.config.object.grasps[0].object_T_grasp;
        errs.push((cand.base_T_grasp.translation.vector - truth.translation.vector).norm());
    }
    assert!(median(errs) < 0.003);
    // A correction of +5 mm along the camera's x moves the grasp by 5 mm along it.
    let objects = c.random_bin_objects(1, 0.1, 42);
    let cap = c
        .synthetic_capture(&q, &objects, &SyntheticSettings::default())
        .unwrap();
    let before = run(&c, &cap).candidates[0].cam_T_grasp.translation.vector;
    c.perception.planar.translation_correction.0[0][3] = 0.005;
    let after = run(&c, &cap).candidates[0].cam_T_grasp.translation.vector;
    assert!((after - before - Vector3::new(0.005, 0.0, 0.0)).norm() < 1e-9);
}

#[test]
fn axisymmetric_grasp_is_free_about_the_axis_and_faces_the_camera() {
    let cell = cell("aubo_i3_bobbins");
    let q = cell.view_configurations[0].clone();
    let base_T_cam = cell.base_T_cam(&q).unwrap();
    let objects = cell.random_bin_objects(1, 0.1, 77);
    let cap = cell
        .synthetic_capture(&q, &objects, &SyntheticSettings::default())
        .unwrap();
    let report = run(&cell, &cap);
    let c = &report.candidates[0];
    let axis = c.free_axis_base.expect("free axis");
    // The fingers close along the grasp x, across the tube; the grasp y runs along the body
    // axis (`object_T_grasp` of cell_configs/aubo_i3_bobbins.toml).
    let x = c.base_T_grasp.rotation * Vector3::x();
    let y = c.base_T_grasp.rotation * Vector3::y();
    assert!(
        axis.dot(&x).abs() < 1e-9,
        "the fingers close across the body axis"
    );
    assert!(
        axis.cross(&y).norm() < 1e-9,
        "the grasp y axis is the body axis"
    );
    // The approach points away from the camera.
    let z = c.base_T_grasp.rotation * Vector3::z();
    let to_grasp = c.base_T_grasp.translation.vector - base_T_cam.translation.vector;
    assert!(z.dot(&to_grasp) > 0.0);
    // 3D keypoints from upstream but no depth image: the PCA normal cannot be had, a re-view.
    let s = SyntheticSettings {
        keypoints_cam: true,
        ..SyntheticSettings::default()
    };
    let mut no_depth = cell.synthetic_capture(&q, &objects, &s).unwrap();
    no_depth.depth = None;
    let report = run(&cell, &no_depth);
    assert_eq!(report.decision, Decision::Review);
    assert!(report.review.unwrap().reason.contains("no depth image"));
}

#[test]
fn synthetic_generator_is_deterministic_and_marks_occlusions() {
    let cell = cell("aubo_i3_bobbins");
    let q = cell.view_configurations[0].clone();
    let objects = cell.random_bin_objects(25, 0.25, 9);
    let s = SyntheticSettings {
        seed: 5,
        keypoint_dropout: 0.1,
        hole_blobs: 3,
        ..SyntheticSettings::default()
    };
    let a = cell.synthetic_capture(&q, &objects, &s).unwrap();
    let b = cell.synthetic_capture(&q, &objects, &s).unwrap();
    assert!(
        a.input == b.input && a.truth == b.truth,
        "same seed, same detections"
    );
    let bits = |c: &SyntheticCapture| {
        c.depth
            .as_ref()
            .unwrap()
            .data
            .iter()
            .map(|z| z.to_bits())
            .collect::<Vec<_>>()
    };
    assert!(bits(&a) == bits(&b), "same seed, same depth");
    let other = cell
        .synthetic_capture(
            &q,
            &objects,
            &SyntheticSettings {
                seed: 6,
                ..s.clone()
            },
        )
        .unwrap();
    assert!(a.input != other.input);
    // A stacked scene has occluded objects and occluded keypoints.
    assert!(a.truth.iter().any(|t| t.mask_area_ratio < 0.9));
    assert!(a
        .input
        .objects
        .iter()
        .flat_map(|o| &o.keypoints)
        .any(|k| k[2] == 1.0));
    assert!(a.input.objects.iter().all(|o| o.mask_area_ratio <= 1.0));
}

// ---------------------------------------------------------------------------------------------
// Ranking, filters and reasons

fn multi_object_capture(cell: &Cell, n: usize, seed: u64) -> SyntheticCapture {
    let q = cell.view_configurations[0].clone();
    // Spread objects on the floor without stacking: one per cell of a grid.
    let b = &cell.config.bin;
    let mut poses = Vec::new();
    for i in 0..n {
        let x = (i as f64 - 0.5 * (n as f64 - 1.0)) * 0.12;
        let p = cell.random_bin_objects(1, 0.0, seed + i as u64)[0];
        let bin = b.world_T_bin;
        let local = bin.inverse() * p;
        // Side by side, unturned, so none hides another.
        poses.push(
            bin * Pose::from_parts(
                Translation3::new(x, 0.0, local.translation.z),
                UnitQuaternion::identity(),
            ),
        );
    }
    cell.synthetic_capture(
        &q,
        &poses,
        &SyntheticSettings {
            seed,
            ..SyntheticSettings::default()
        },
    )
    .unwrap()
}

#[test]
fn filters_reject_with_reasons_and_ranking_follows_the_order() {
    let mut cell = cell("denso_vs6556_usb_packs");
    let mut cap = multi_object_capture(&cell, 3, 11);
    assert_eq!(cap.input.objects.len(), 3);
    // Raise the packs to different heights by hand is not needed: distances differ already.
    let mut extra = cap.input.objects[0].clone();
    extra.id = Some(10);
    extra.class = "screwdriver".into();
    cap.input.objects.push(extra);
    let mut low = cap.input.objects[1].clone();
    low.id = Some(11);
    low.score = 0.1;
    cap.input.objects.push(low);
    let mut hidden = cap.input.objects[2].clone();
    hidden.id = Some(12);
    hidden.mask_area_ratio = 0.5;
    cap.input.objects.push(hidden);
    let mut merged = cap.input.objects[2].clone();
    merged.id = Some(13);
    merged.mask_area_ratio = 1.8;
    cap.input.objects.push(merged);
    let report = run(&cell, &cap);
    let codes: Vec<(u64, &str)> = report
        .rejected
        .iter()
        .map(|r| (r.object_id, r.code))
        .collect();
    for expected in [
        (10, "wrong_class"),
        (11, "low_score"),
        (12, "incomplete_mask"),
        (13, "mask_too_large"),
    ] {
        assert!(codes.contains(&expected), "{codes:?}");
    }
    assert!(report.rejected.iter().all(|r| !r.reason.is_empty()));
    assert_eq!(report.candidates.len(), 3);
    let d: Vec<f64> = report
        .candidates
        .iter()
        .map(|c| c.distance_to_camera_m)
        .collect();
    assert!(d.windows(2).all(|w| w[0] <= w[1]), "closest first: {d:?}");
    // Score first.
    for (i, o) in cap.input.objects.iter_mut().enumerate().take(3) {
        o.score = 0.7 + 0.1 * i as f64;
    }
    cell.perception.filters.order = RankOrder::ScoreFirst;
    let report = run(&cell, &cap);
    let s: Vec<f64> = report.candidates.iter().map(|c| c.score).collect();
    assert_eq!(s.len(), 3);
    assert!(s.windows(2).all(|w| w[0] >= w[1]), "score first: {s:?}");
    // Everything filtered: nothing to grasp.
    cell.perception.filters.min_score = 0.99;
    let report = run(&cell, &cap);
    assert_eq!(report.decision, Decision::NothingToGrasp);
    assert!(report.candidates.is_empty());
    assert_eq!(report.rejected.len(), cap.input.objects.len());
}

// ---------------------------------------------------------------------------------------------
// The re-view decision

fn keep_visible(det: &mut pickcell::perception::Detection, n: usize) {
    let mut kept = 0;
    for k in det.keypoints.iter_mut() {
        if k[2] == 2.0 {
            kept += 1;
            if kept > n {
                *k = [0.0, 0.0, 0.0];
            }
        }
    }
}

#[test]
fn few_keypoints_give_a_review_request_on_a_circle_pointing_at_the_centre() {
    let cell = cell("panda_auto_parts");
    let q = cell.view_configurations[0].clone();
    let base_T_cam = cell.base_T_cam(&q).unwrap();
    let objects = cell.random_bin_objects(1, 0.2, 21);
    let mut cap = cell
        .synthetic_capture(&q, &objects, &SyntheticSettings::default())
        .unwrap();
    keep_visible(&mut cap.input.objects[0], 2);
    let report = run(&cell, &cap);
    assert_eq!(report.decision, Decision::Review, "{report:?}");
    let r = report.review.clone().unwrap();
    assert_eq!(
        (r.attempt, r.max_attempts),
        (1, cell.config.review.max_attempts)
    );
    assert!(
        r.reason.contains("2 visible keypoints, 3 needed"),
        "{}",
        r.reason
    );
    // The centre is on the object (bbox centre in 3D): within the part's size of its origin.
    let truth = base_T_cam * cap.truth[0].cam_T_object;
    assert!((r.centre_base - truth.translation.vector).norm() < 0.06);
    // The camera points at the centre, on the circle of the configured radius, same height.
    assert!(pointing_error(&r.first_view().unwrap().base_T_cam, &r.centre_base) < 1e-9);
    let up = cell.up_base();
    let rel = r.first_view().unwrap().base_T_cam.translation.vector - r.centre_base;
    let horiz = rel - up * rel.dot(&up);
    assert!((horiz.norm() - cell.config.review.radius).abs() < 1e-9);
    let h0 = (base_T_cam.translation.vector - r.centre_base).dot(&up);
    assert!((rel.dot(&up) - h0).abs() < 1e-9);
    // The flange pose puts the camera there.
    if let pickcell::perception::CameraMount::EyeInHand { flange_T_cam } = cell.config.camera.mount
    {
        let cam = r.first_view().unwrap().base_T_flange.unwrap() * flange_T_cam;
        assert!(
            (cam.to_homogeneous() - r.first_view().unwrap().base_T_cam.to_homogeneous())
                .abs()
                .max()
                < 1e-12
        );
    }
    // Attempts run out: the object is skipped.
    cap.input.review_attempt = cell.config.review.max_attempts;
    let report = run(&cell, &cap);
    assert_eq!(report.decision, Decision::NothingToGrasp);
    assert_eq!(report.rejected[0].code, "review_exhausted");
}

#[test]
fn successive_views_step_around_the_circle_and_keep_the_centre_in_sight() {
    let centre = Vector3::new(0.5, 0.1, 0.05);
    let up = Vector3::z();
    let mut cam = Pose::from_parts(
        Translation3::new(0.52, 0.08, 0.5),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    );
    let step = 0.5;
    let mut prev_dir: Option<Vector3<f64>> = None;
    for _ in 0..8 {
        cam = next_view_pose(&cam, &centre, &up, 0.1, step);
        assert!(pointing_error(&cam, &centre) < 1e-9);
        let rel = cam.translation.vector - centre;
        let horiz = Vector3::new(rel.x, rel.y, 0.0);
        assert!((horiz.norm() - 0.1).abs() < 1e-9);
        assert!((rel.z - 0.45).abs() < 1e-9);
        if let Some(p) = prev_dir {
            assert!((p.angle(&horiz) - step).abs() < 1e-9);
        }
        prev_dir = Some(horiz);
    }
}

#[test]
fn a_fixed_camera_skips_the_object_instead_of_reviewing() {
    let cell = cell("denso_vs6556_usb_packs");
    let mut cap = multi_object_capture(&cell, 3, 31);
    let first = run(&cell, &cap).candidates[0].object_id;
    let det = cap
        .input
        .objects
        .iter_mut()
        .find(|o| o.id == Some(first))
        .unwrap();
    keep_visible(det, 1);
    let report = run(&cell, &cap);
    assert_eq!(report.decision, Decision::Grasp);
    let r = report
        .rejected
        .iter()
        .find(|r| r.object_id == first)
        .unwrap();
    assert_eq!(r.code, "cannot_review", "{r:?}");
    assert!(report.candidates.iter().all(|c| c.object_id != first));
}

// ---------------------------------------------------------------------------------------------
// Bad input

fn input_problems(text: &str, n_keypoints: usize) -> Vec<String> {
    match PerceptionInput::from_json_str(text) {
        Err(PerceptionError::Input { problems }) => problems,
        Err(e) => panic!("unexpected error {e}"),
        Ok(i) => i.problems(n_keypoints),
    }
}

const GOOD: &str = r#"{
  "camera": {"width": 640, "height": 480, "fx": 600, "fy": 600, "cx": 319.5, "cy": 239.5},
  "base_T_flange": {"position": [0.3, 0, 0.5], "quaternion_xyzw": [1, 0, 0, 0]},
  "objects": [{"id": 3, "class": "part", "score": 0.9,
               "bbox": {"u_min": 100, "v_min": 100, "u_max": 200, "v_max": 180},
               "mask_area_ratio": 0.97,
               "keypoints": [[120, 110, 2], [150, 150, 1], [0, 0, 0]]}]
}"#;

#[test]
fn bad_input_names_the_field() {
    assert!(input_problems(GOOD, 3).is_empty());
    let p = input_problems(GOOD, 4);
    assert!(
        p.iter()
            .any(|m| m.starts_with("objects[0].keypoints: the model has 4 keypoints, got 3")),
        "{p:?}"
    );
    let outside = GOOD.replace("[150, 150, 1]", "[700, 150, 1]");
    let p = input_problems(&outside, 3);
    assert!(
        p.iter().any(|m| m
            .starts_with("objects[0].keypoints[1]: pixel (700, 150) is outside the 640x480 image")),
        "{p:?}"
    );
    let nan = GOOD
        .replace("\"score\": 0.9", "\"score\": NaN")
        .replace("0.97", "Infinity");
    let p = input_problems(&nan, 3);
    assert_eq!(p.len(), 2, "{p:?}");
    assert!(
        p.iter().any(|m| m.starts_with("objects[0].score: NaN")),
        "{p:?}"
    );
    assert!(
        p.iter()
            .any(|m| m.starts_with("objects[0].mask_area_ratio: Infinity")),
        "{p:?}"
    );
    let vis = GOOD.replace("[120, 110, 2]", "[120, 110, 3]");
    assert!(input_problems(&vis, 3)
        .iter()
        .any(|m| m.contains("objects[0].keypoints[0]: visibility")));
    let unknown = GOOD.replace("\"score\"", "\"scor\": 1, \"score\"");
    assert!(input_problems(&unknown, 3)
        .iter()
        .any(|m| m.contains("unknown field `scor`")));
    let quat = GOOD.replace("[1, 0, 0, 0]", "[1, 0, 0, 0.5]");
    assert!(input_problems(&quat, 3)
        .iter()
        .any(|m| m.contains("base_T_flange.quaternion_xyzw")));
    // A missing depth file.
    let with_depth = GOOD.replace(
        "\"objects\"",
        "\"depth\": {\"path\": \"no_such_depth.png\", \"format\": \"png_mm\"}, \"objects\"",
    );
    let input = PerceptionInput::from_json_str(&with_depth).unwrap();
    match input.load_depth(Path::new("/tmp")) {
        Err(PerceptionError::Input { problems }) => {
            assert!(
                problems[0].starts_with("depth.path: file /tmp/no_such_depth.png does not exist"),
                "{problems:?}"
            )
        }
        other => panic!("expected a missing-file error, got {other:?}"),
    }
    // The eye-in-hand cell needs the capture flange pose.
    let cell = cell("panda_auto_parts");
    let mut cap = cell
        .synthetic_capture(
            &cell.view_configurations[0],
            &cell.random_bin_objects(1, 0.1, 1),
            &SyntheticSettings::default(),
        )
        .unwrap();
    cap.input.base_T_flange = None;
    let c = Capture::new(&cap.input, Some(&cell.robot), None).unwrap();
    match estimate_grasps(&cell.perception, &c) {
        Err(PerceptionError::Input { problems }) => {
            assert!(problems.iter().any(|p| p.contains("base_T_flange, q")))
        }
        other => panic!("expected an input error, got {other:?}"),
    }
    // q instead of base_T_flange gives the same answer.
    cap.input.q = Some(cell.view_configurations[0].clone());
    let depth = cap.depth.as_ref().map(|d| (d, cap.depth_camera));
    let c = Capture::new(&cap.input, Some(&cell.robot), depth).unwrap();
    assert_eq!(
        estimate_grasps(&cell.perception, &c).unwrap().decision,
        Decision::Grasp
    );
    cap.input.q = Some(vec![0.0; 3]);
    assert!(Capture::new(&cap.input, Some(&cell.robot), None).is_err());
}

#[test]
fn depth_files_round_trip() {
    let dir = std::env::temp_dir().join(format!("pickcell_depth_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut img = DepthImage::new_invalid(7, 5);
    for (i, z) in img.data.iter_mut().enumerate() {
        if i % 4 != 0 {
            *z = 0.3 + 0.001 * i as f32;
        }
    }
    let png = dir.join("d.png");
    img.save_png_mm(&png).unwrap();
    let back = DepthImage::load(&png, DepthFormat::PngMm, Some((7, 5))).unwrap();
    for (a, b) in img.data.iter().zip(&back.data) {
        assert!(a.is_nan() && b.is_nan() || (a - b).abs() < 6e-4, "{a} {b}");
    }
    assert!(DepthImage::load(&png, DepthFormat::PngMm, Some((8, 5))).is_err());
    let raw = dir.join("d.f32");
    img.save_f32_m(&raw).unwrap();
    let back = DepthImage::load(&raw, DepthFormat::F32M, Some((7, 5))).unwrap();
    for (a, b) in img.data.iter().zip(&back.data) {
        assert!(a.is_nan() && b.is_nan() || a == b);
    }
    match DepthImage::load(&raw, DepthFormat::F32M, Some((6, 5))) {
        Err(PerceptionError::Depth { reason, .. }) => assert!(reason.contains("bytes"), "{reason}"),
        other => panic!("{other:?}"),
    }
    std::fs::remove_dir_all(&dir).ok();
}

// ---------------------------------------------------------------------------------------------
// Example files: tests/data/perception/<cell>.json and <cell>_few_keypoints.json, generated here
// from known poses. `PICKCELL_REGENERATE_EXAMPLES=1 cargo test --test perception examples`
// rewrites them; otherwise the committed files must match what the generator gives now.

const STEMS: [&str; 3] = [
    "aubo_i3_bobbins",
    "panda_auto_parts",
    "denso_vs6556_usb_packs",
];

fn data_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/perception")
}

/// The example scene of a cell: (full capture, few-keypoints capture).
fn example_captures(stem: &str) -> (SyntheticCapture, SyntheticCapture) {
    let c = cell(stem);
    let (n, tilt, seed) = match stem {
        "aubo_i3_bobbins" => (25, 0.25, 2024),
        "panda_auto_parts" => (5, 0.3, 2025),
        _ => (12, 0.12, 2026),
    };
    let q = c.view_configurations[0].clone();
    let objects = c.random_bin_objects(n, tilt, seed);
    let s = SyntheticSettings {
        seed,
        pixel_noise_px: 1.0,
        depth_noise_m: 0.002,
        keypoint_dropout: 0.05,
        hole_probability: 0.005,
        hole_blobs: 4,
        ..SyntheticSettings::default()
    };
    let mut cap = c.synthetic_capture(&q, &objects, &s).unwrap();
    cap.round_for_file();
    // As the PNG stores it: whole millimetres.
    if let Some(d) = &mut cap.depth {
        for z in d.data.iter_mut() {
            *z = if z.is_finite() {
                ((*z as f64 * 1e3).round() * 1e-3) as f32
            } else {
                f32::NAN
            };
        }
    }
    cap.set_depth_file(&format!("{stem}_depth.png"), DepthFormat::PngMm);
    let mut few = cap.clone();
    match stem {
        // Eye-in-hand cells: a view in which no object shows enough keypoints.
        "aubo_i3_bobbins" => few
            .input
            .objects
            .iter_mut()
            .for_each(|o| keep_visible(o, 1)),
        "panda_auto_parts" => few
            .input
            .objects
            .iter_mut()
            .for_each(|o| keep_visible(o, 2)),
        // The fixed camera: only the best object lacks keypoints; it is skipped.
        _ => {
            let best = run(&c, &cap).candidates[0].object_id;
            keep_visible(
                few.input
                    .objects
                    .iter_mut()
                    .find(|o| o.id == Some(best))
                    .unwrap(),
                1,
            );
        }
    }
    (cap, few)
}

fn values_close(a: &serde_json::Value, b: &serde_json::Value, path: &str) -> Result<(), String> {
    use serde_json::Value::*;
    match (a, b) {
        (Number(x), Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            if (x - y).abs() <= 1e-6 * (1.0 + x.abs()) {
                Ok(())
            } else {
                Err(format!("{path}: {x} != {y}"))
            }
        }
        (Array(x), Array(y)) if x.len() == y.len() => x
            .iter()
            .zip(y)
            .enumerate()
            .try_for_each(|(i, (x, y))| values_close(x, y, &format!("{path}[{i}]"))),
        (Object(x), Object(y)) if x.len() == y.len() => {
            x.iter().try_for_each(|(k, v)| match y.get(k) {
                Some(w) => values_close(v, w, &format!("{path}.{k}")),
                None => Err(format!("{path}.{k}: missing")),
            })
        }
        _ if a == b => Ok(()),
        _ => Err(format!("{path}: {a} != {b}")),
    }
}

#[test]
fn examples_are_current() {
    let regenerate = std::env::var_os("PICKCELL_REGENERATE_EXAMPLES").is_some();
    let dir = data_dir();
    for stem in STEMS {
        let (full, few) = example_captures(stem);
        for (name, cap) in [
            (format!("{stem}.json"), &full),
            (format!("{stem}_few_keypoints.json"), &few),
        ] {
            let text = serde_json::to_string_pretty(&cap.input).unwrap() + "\n";
            let path = dir.join(&name);
            if regenerate {
                std::fs::create_dir_all(&dir).unwrap();
                std::fs::write(&path, &text).unwrap();
                continue;
            }
            let committed = std::fs::read_to_string(&path).unwrap_or_else(|e| {
                panic!(
                    "{}: {e} (regenerate with PICKCELL_REGENERATE_EXAMPLES=1)",
                    path.display()
                )
            });
            let a: serde_json::Value = serde_json::from_str(&committed).unwrap();
            let b: serde_json::Value = serde_json::from_str(&text).unwrap();
            if let Err(e) = values_close(&a, &b, "") {
                panic!(
                    "{} is out of date ({e}); regenerate with PICKCELL_REGENERATE_EXAMPLES=1",
                    path.display()
                );
            }
        }
        let depth = full.depth.as_ref().unwrap();
        let png = dir.join(format!("{stem}_depth.png"));
        if regenerate {
            depth.save_png_mm(&png).unwrap();
            continue;
        }
        let committed = DepthImage::load_png_mm(&png).unwrap();
        assert_eq!(
            (committed.width, committed.height),
            (depth.width, depth.height)
        );
        let differing = committed
            .data
            .iter()
            .zip(&depth.data)
            .filter(|(a, b)| !(a.is_nan() && b.is_nan() || (**a - **b).abs() <= 1.5e-3))
            .count();
        assert!(
            differing * 1000 <= depth.data.len(),
            "{}: {differing} pixels differ",
            png.display()
        );
    }
}

fn load_example(stem: &str, file: &str) -> (Cell, GraspReport) {
    let c = cell(stem);
    let path = data_dir().join(file);
    let input = PerceptionInput::from_file(&path).unwrap();
    let depth = input.load_depth(&data_dir()).unwrap();
    let cap = Capture::new(&input, Some(&c.robot), depth.as_ref().map(|(i, k)| (i, *k))).unwrap();
    let report = estimate_grasps(&c.perception, &cap).unwrap();
    (c, report)
}

#[test]
fn example_files_give_a_candidate_or_a_review_request() {
    for stem in STEMS {
        let (c, report) = load_example(stem, &format!("{stem}.json"));
        assert_eq!(
            report.decision,
            Decision::Grasp,
            "{stem}: {:?}",
            report.rejected
        );
        // The scene is a stacked bin: some objects are rejected, each with a reason.
        assert!(!report.rejected.is_empty(), "{stem}");
        // Candidates lie in the bin.
        let bin = c.base_T_bin();
        for cand in &report.candidates {
            let local = bin.inverse() * Point3::from(cand.base_T_grasp.translation.vector);
            let b = &c.config.bin;
            assert!(
                local.x.abs() < 0.5 * b.inner_size[0] && local.y.abs() < 0.5 * b.inner_size[1],
                "{stem}: {local}"
            );
            assert!(
                local.z > -0.005 && local.z < b.height + 0.05,
                "{stem}: {local}"
            );
        }
        let (_, few) = load_example(stem, &format!("{stem}_few_keypoints.json"));
        if c.config.camera.mount.is_eye_in_hand() {
            assert_eq!(few.decision, Decision::Review, "{stem}");
        } else {
            assert_eq!(few.decision, Decision::Grasp, "{stem}");
            assert!(
                few.rejected.iter().any(|r| r.code == "cannot_review"),
                "{stem}: {:?}",
                few.rejected
            );
        }
    }
}

// ---------------------------------------------------------------------------------------------
// The commands

fn pickcell(args: &[&str]) -> (i32, serde_json::Value, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_pickcell"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    let v = serde_json::from_str(stdout.trim()).unwrap_or(serde_json::Value::Null);
    (
        out.status.code().unwrap_or(-1),
        v,
        String::from_utf8_lossy(&out.stderr).to_string(),
    )
}

#[test]
fn grasps_command_prints_candidates_reviews_and_exit_codes() {
    let (code, v, err) = pickcell(&[
        "grasps",
        "--cell",
        "cell_configs/panda_auto_parts.toml",
        "--perception",
        "tests/data/perception/panda_auto_parts.json",
    ]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(v["decision"], "grasp");
    let c = &v["candidates"][0];
    for key in [
        "object_id",
        "estimator",
        "base_T_grasp",
        "approach_point",
        "visible_keypoints",
        "fit_residual_m",
    ] {
        assert!(!c[key].is_null(), "{key} missing in {c}");
    }
    assert_eq!(
        c["base_T_grasp"]["quaternion_xyzw"]
            .as_array()
            .unwrap()
            .len(),
        4
    );
    // The approach point is approach_distance back along the grasp z axis.
    let p: Vec<f64> = c["base_T_grasp"]["position"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let a: Vec<f64> = c["approach_point"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let d = ((p[0] - a[0]).powi(2) + (p[1] - a[1]).powi(2) + (p[2] - a[2]).powi(2)).sqrt();
    assert!((d - 0.10).abs() < 1e-9);
    // Built-in cell name, review request.
    let (code, v, err) = pickcell(&[
        "grasps",
        "--cell",
        "aubo_i3_bobbins",
        "--perception",
        "tests/data/perception/aubo_i3_bobbins_few_keypoints.json",
    ]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(v["decision"], "review");
    assert!(v["review"]["base_T_cam"]["position"].is_array());
    assert!(v["review"]["ik"]["reachable"].is_boolean());
    // Every object rejected: exit 1 with the result printed.
    let strict = std::env::temp_dir().join(format!("pickcell_strict_{}.toml", std::process::id()));
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("cell_configs/denso_vs6556_usb_packs.toml"),
    )
    .unwrap()
    .replace("min_score = 0.6", "min_score = 1.0");
    std::fs::write(&strict, text).unwrap();
    let perception = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/perception/denso_vs6556_usb_packs.json");
    let (code, v, _) = pickcell(&[
        "grasps",
        "--cell",
        strict.to_str().unwrap(),
        "--perception",
        perception.to_str().unwrap(),
    ]);
    assert_eq!(code, 1);
    assert_eq!(v["decision"], "nothing_to_grasp");
    assert!(v["rejected"]
        .as_array()
        .unwrap()
        .iter()
        .all(|r| r["code"] == "low_score"));
    std::fs::remove_file(&strict).ok();
    // Bad input: exit 2.
    let (code, _, err) = pickcell(&[
        "grasps",
        "--cell",
        "panda_auto_parts",
        "--perception",
        "tests/data/perception/aubo_i3_bobbins.json",
    ]);
    assert_eq!(code, 2);
    assert!(err.contains("keypoints"), "{err}");
    let (code, _, _) = pickcell(&["grasps", "--cell", "no_such_cell", "--perception", "x.json"]);
    assert_eq!(code, 2);
}

#[test]
fn check_command_summarises_every_seed_cell() {
    for stem in STEMS {
        let (code, v, err) = pickcell(&["check", &format!("cell_configs/{stem}.toml")]);
        assert_eq!(code, 0, "{stem}: {err}");
        assert_eq!(v["valid"], true);
        assert!(
            v["reach"]
                .as_array()
                .unwrap()
                .iter()
                .all(|r| r["reachable"] == true),
            "{stem}"
        );
    }
    let (code, v, _) = pickcell(&["check", "panda_auto_parts"]);
    assert_eq!(code, 0);
    assert_eq!(v["object"]["keypoint_triples"], 20);
}

#[test]
fn the_rgb_to_depth_map_is_used_for_every_depth_lookup() {
    // The Kinect-like cell has 1920x1080 colour and 512x424 depth: the default map is
    // K_depth K_colour^-1. Giving it explicitly changes nothing; a wrong map breaks the fit.
    let mut c = cell("denso_vs6556_usb_packs");
    let q = c.view_configurations[0].clone();
    let objects = c.random_bin_objects(1, 0.2, 5);
    let cap = c
        .synthetic_capture(&q, &objects, &SyntheticSettings::default())
        .unwrap();
    let default = run(&c, &cap).candidates[0].base_T_grasp;
    let colour = c.config.camera.camera;
    let depth = c.config.camera.depth.as_ref().unwrap().camera;
    let map = pickcell::perception::PixelMap::between(&colour, &depth);
    assert!((map.0[0][0] - 365.0 / 1060.0).abs() < 1e-12);
    c.perception.pixel_map = Some(map);
    let explicit = run(&c, &cap).candidates[0].base_T_grasp;
    assert!(
        (explicit.to_homogeneous() - default.to_homogeneous())
            .abs()
            .max()
            < 1e-12
    );
    // Shifted by 60 depth pixels, the plane is fitted on the bin floor beside the pack.
    let mut shifted = map;
    shifted.0[0][2] += 60.0;
    c.perception.pixel_map = Some(shifted);
    let report = run(&c, &cap);
    let moved = report
        .candidates
        .first()
        .map(|k| (k.base_T_grasp.translation.vector - default.translation.vector).norm());
    assert!(moved.is_none_or(|d| d > 0.001), "{moved:?}");
}
