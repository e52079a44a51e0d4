//! Perception estimators reject the fits they should (issue 16, items 2-4): a keypoint whose
//! depth landed on an occluder, a plane fitted across a height step, a PCA cloud with a
//! neighbour in it. Every scene is synthetic with a known truth; estimates are compared with it.
#![allow(non_snake_case)]

use nalgebra::{Translation3, UnitQuaternion, Vector3};
use pickcell::cell::{Cell, CellConfig};
use pickcell::model::ShapeGeometry;
use pickcell::perception::synthetic::{render, SceneObject, SyntheticCapture, SyntheticSettings};
use pickcell::perception::{
    estimate_grasps, CameraMount, Capture, GraspCandidate, GraspReport, ShapePrimitive,
};
use pickcell::spatial::Pose;
use std::path::Path;

fn cell(name: &str) -> Cell {
    Cell::resolve(name).expect("built-in cell")
}

fn run(cell: &Cell, cap: &SyntheticCapture) -> GraspReport {
    let depth = cap.depth.as_ref().map(|d| (d, cap.depth_camera));
    let c = Capture::new(&cap.input, Some(&cell.robot), depth).expect("capture");
    estimate_grasps(&cell.perception, &c).expect("estimate")
}

/// Errors of the candidate for scene object 0 against the truth: position (m), rotation (rad)
/// and the angle between its approach (z) and the true one (rad).
fn grasp_error(
    cell: &Cell,
    q: &[f64],
    cap: &SyntheticCapture,
    c: &GraspCandidate,
) -> (f64, f64, f64) {
    let base_T_cam = cell.base_T_cam(q).expect("view pose");
    let truth = base_T_cam
        * cap.truth[0].cam_T_object
        * cell.config.object.grasps[c.grasp_index].object_T_grasp;
    let ep = (c.base_T_grasp.translation.vector - truth.translation.vector).norm();
    let er = c.base_T_grasp.rotation.angle_to(&truth.rotation);
    let ez = (c.base_T_grasp.rotation * Vector3::z()).angle(&(truth.rotation * Vector3::z()));
    (ep, er, ez)
}

/// As `Cell::synthetic_capture`, with extra static boxes (world pose, full size) in the scene.
fn capture_with_boxes(
    cell: &Cell,
    q: &[f64],
    world_T_objects: &[Pose],
    boxes: &[(Pose, [f64; 3])],
    s: &SyntheticSettings,
) -> SyntheticCapture {
    let cam_T_base = cell.base_T_cam(q).expect("view pose").inverse();
    let cam_T_world = cam_T_base * cell.base_T_world();
    let objects: Vec<SceneObject> = world_T_objects
        .iter()
        .enumerate()
        .map(|(i, w)| SceneObject {
            id: i as u64,
            cam_T_object: cam_T_world * w,
        })
        .collect();
    let mut statics: Vec<ShapePrimitive> = cell
        .bin_primitives_base()
        .into_iter()
        .map(|p| ShapePrimitive {
            object_T_shape: cam_T_base * p.object_T_shape,
            geometry: p.geometry,
        })
        .collect();
    statics.extend(boxes.iter().map(|(w, size)| ShapePrimitive {
        object_T_shape: cam_T_world * w,
        geometry: ShapeGeometry::Box { size: *size },
    }));
    let flange = match cell.config.camera.mount {
        CameraMount::EyeInHand { .. } => cell.base_T_flange(q),
        CameraMount::EyeToHand { .. } => None,
    };
    let mut s = s.clone();
    s.min_depth = s.min_depth.max(cell.config.camera.min_depth);
    s.max_depth = s.max_depth.min(cell.config.camera.max_depth);
    let depth = cell.config.camera.depth.as_ref().map(|d| d.camera);
    render(
        &cell.config.object,
        &cell.config.camera.camera,
        depth.as_ref(),
        &objects,
        &statics,
        flange.as_ref(),
        &s,
    )
}

// ---------------------------------------------------------------------------------------------
// Item 2: keypoint triples

/// With 1.4 px of keypoint noise, one keypoint's depth is moved 21.6 mm towards the camera
/// along its ray, as a lookup landing on an occluder in front of the part does. On main 12 of
/// these 360 cases kept it, up to 12 mm / 16° off: a tie between the consensus that kept it
/// and the one that dropped it went to the larger triangle (another keypoint was rejected
/// instead), or the least-squares fit, tilted to take it in, kept all six.
#[test]
fn a_keypoint_whose_depth_landed_on_an_occluder_is_the_one_dropped() {
    let cell = cell("panda_auto_parts");
    let q = cell.view_configurations[0].clone();
    let mut cases = 0;
    let mut failures = Vec::new();
    for seed in 0..60u64 {
        let objects = cell.random_bin_objects(1, 0.3, 4000 + seed);
        let s = SyntheticSettings {
            seed,
            pixel_noise_px: 1.4,
            keypoints_cam: true,
            render_depth: false,
            ..SyntheticSettings::default()
        };
        let clean = cell.synthetic_capture(&q, &objects, &s).expect("capture");
        let det = &clean.input.objects[0];
        // Four other keypoints must be left to fit.
        if det.visible_count() < 5 {
            continue;
        }
        for k in (0..det.keypoints.len()).filter(|&k| det.keypoints[k][2] == 2.0) {
            let mut cap = clean.clone();
            let kc = cap.input.objects[0]
                .keypoints_cam
                .as_mut()
                .expect("3D keypoints");
            let Some(p) = kc[k] else { continue };
            let p = Vector3::new(p[0], p[1], p[2]);
            let on_occluder = p - p.normalize() * 0.0216;
            kc[k] = Some([on_occluder.x, on_occluder.y, on_occluder.z]);
            cases += 1;
            let report = run(&cell, &cap);
            let Some(c) = report.candidates.first() else {
                failures.push(format!(
                    "seed {seed} k {k}: no candidate {:?}",
                    report.rejected
                ));
                continue;
            };
            let (ep, er, _) = grasp_error(&cell, &q, &cap, c);
            if c.used_keypoints.contains(&k) || ep > 0.006 || er > 6f64.to_radians() {
                failures.push(format!(
                    "seed {seed} k {k}: used {:?}, outliers {:?}, {:.1} mm / {:.1}°",
                    c.used_keypoints,
                    c.outlier_keypoints,
                    ep * 1e3,
                    er.to_degrees()
                ));
            }
        }
    }
    assert!(cases >= 100, "only {cases} cases");
    assert!(
        failures.is_empty(),
        "{} of {cases} cases kept the occluded keypoint or missed the grasp:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

// ---------------------------------------------------------------------------------------------
// Item 3: planar

/// A USB pack on the bin floor with a stack beside it whose top is 30 or 70 mm higher (the issue
/// saw the plane fitted on the pack on top, 67-81 mm from the target's face), its edge crossing
/// the disc around the target at several offsets. The mask filter is off: it is the estimator's
/// own check that is under test. Each estimate must be rejected as a poor surface fit or lie
/// on the target's face; on main the least-squares plane across the 30 mm step was accepted
/// 35-51° off.
#[test]
fn a_plane_across_a_height_step_is_rejected_or_on_the_targets_face() {
    let mut cell = cell("denso_vs6556_usb_packs");
    cell.perception.filters.min_mask_area_ratio = 0.0;
    let q = cell.view_configurations[0].clone();
    let world_T_bin = cell.config.bin.world_T_bin;
    let (mut rejected, mut accepted, mut failures) = (0, 0, Vec::new());
    for (height, delta) in [0.032, 0.072]
        .into_iter()
        .flat_map(|h| [-0.015, -0.01, -0.005, 0.0, 0.005, 0.01, 0.015, 0.02].map(|d| (h, d)))
    {
        for yaw in [0.0, 0.5] {
            let target = world_T_bin
                * Pose::from_parts(
                    Translation3::new(0.02, 0.01, 0.002),
                    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
                );
            // The stack's near edge runs `delta` past the target's centre along the bin's x.
            let stack = world_T_bin
                * Pose::from_parts(
                    Translation3::new(0.02 + delta + 0.05, 0.01, 0.5 * height),
                    UnitQuaternion::identity(),
                );
            let s = SyntheticSettings {
                seed: 7,
                ..SyntheticSettings::default()
            };
            let cap =
                capture_with_boxes(&cell, &q, &[target], &[(stack, [0.10, 0.12, height])], &s);
            let report = run(&cell, &cap);
            let case = format!("step {height} m, delta {delta}, yaw {yaw}");
            if let Some(c) = report.candidates.iter().find(|c| c.object_id == 0) {
                let (ep, _, ez) = grasp_error(&cell, &q, &cap, c);
                accepted += 1;
                if ep > 0.004 || ez > 5f64.to_radians() {
                    failures.push(format!(
                        "{case}: accepted {:.1} mm / {:.1}° off ({})",
                        ep * 1e3,
                        ez.to_degrees(),
                        c.method
                    ));
                }
            } else if let Some(r) = report.rejected.iter().find(|r| r.object_id == 0) {
                rejected += 1;
                if r.code != "poor_surface_fit" || r.reason.is_empty() {
                    failures.push(format!("{case}: rejected as {}: {}", r.code, r.reason));
                }
            } else {
                failures.push(format!(
                    "{case}: neither a candidate nor rejected: {report:?}"
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    // Both outcomes are exercised: the stack covers most of the disc, or less than half.
    assert!(
        rejected >= 2 && accepted >= 2,
        "{rejected} rejected, {accepted} accepted"
    );
}

// ---------------------------------------------------------------------------------------------
// Item 4: axisymmetric

/// A bobbin on the floor and a neighbour resting against it, beside and higher, touching it:
/// the neighbour's flank lies within `max_point_distance` of keypoint A and fills part of the
/// PCA cloud (on main: 68°, 55° and 33° off the true approach at 10, 12 and 13 mm beside, the
/// grasp 12, 8 and 5 mm off). At zero keypoint noise each bobbin must be rejected as a poor
/// surface fit or grasped within 3 mm and 15° of the truth. For scale: a clean bobbin here is
/// 0.6 mm / 3.7° off at 1 mm of depth noise; where the robust refit keeps the cloud, the
/// neighbour's points near the contact stay in it and leave about 2 mm / 13°.
#[test]
fn a_neighbour_in_the_pca_cloud_does_not_tilt_the_approach() {
    let mut cell = cell("aubo_i3_bobbins");
    // The neighbour hides part of the tube: the estimator is under test, not the mask filter.
    cell.perception.filters.min_mask_area_ratio = 0.0;
    let q = cell.view_configurations[0].clone();
    let world_T_bin = cell.config.bin.world_T_bin;
    // Axis along the bin's x, 16 mm up (on its flanges); A on the top generatrix.
    let target = world_T_bin
        * Pose::from_parts(
            Translation3::new(0.0, 0.0, 0.016),
            UnitQuaternion::identity(),
        );
    let (mut estimated, mut rejected, mut failures) = (0, 0, Vec::new());
    for dy in [0.010f64, 0.012, 0.013, 0.014, 0.016] {
        // The tubes (9 mm radius) touch: the axes are 18.3 mm apart.
        let dz = (0.0183f64.powi(2) - dy * dy).sqrt();
        let neighbour = world_T_bin
            * Pose::from_parts(
                Translation3::new(0.0, dy, 0.016 + dz),
                UnitQuaternion::identity(),
            );
        let s = SyntheticSettings {
            seed: 3,
            pixel_noise_px: 0.0,
            depth_noise_m: 0.001,
            ..SyntheticSettings::default()
        };
        let cap = cell
            .synthetic_capture(&q, &[target, neighbour], &s)
            .expect("capture");
        let report = run(&cell, &cap);
        match report.candidates.iter().find(|c| c.object_id == 0) {
            Some(c) => {
                estimated += 1;
                let (ep, _, ez) = grasp_error(&cell, &q, &cap, c);
                if ep > 0.003 || ez > 15f64.to_radians() {
                    failures.push(format!(
                        "dy {dy}: {:.1} mm, approach {:.1}° off ({})",
                        ep * 1e3,
                        ez.to_degrees(),
                        c.method
                    ));
                }
            }
            None => match report.rejected.iter().find(|r| r.object_id == 0) {
                Some(r) if r.code == "poor_surface_fit" => rejected += 1,
                other => failures.push(format!("dy {dy}: rejected as {other:?}")),
            },
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    // Both outcomes are exercised: the neighbour fills most of the cloud, or a part of it.
    assert!(
        estimated >= 3 && rejected >= 1,
        "{estimated} estimated, {rejected} rejected"
    );
}

/// A plane fit rougher than `max_plane_rms` is rejected with the code `poor_surface_fit` and a
/// reason naming the rms and the limit (here a limit below what 2 mm of depth noise gives).
#[test]
fn a_plane_around_a_rougher_than_allowed_is_rejected_as_a_poor_surface_fit() {
    let text = seed_text("aubo_i3_bobbins").replace(
        "[perception.axisymmetric]\n",
        "[perception.axisymmetric]\nmax_plane_rms = 0.0005\n",
    );
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("cell_configs");
    let config = CellConfig::from_str_in(&text, "test", Some(dir)).expect("config loads");
    let cell = Cell::new(config).expect("cell builds");
    let q = cell.view_configurations[0].clone();
    let objects = cell.random_bin_objects(1, 0.1, 77);
    let cap = cell
        .synthetic_capture(&q, &objects, &SyntheticSettings::default())
        .expect("capture");
    let report = run(&cell, &cap);
    assert!(report.candidates.is_empty(), "{:?}", report.candidates);
    let r = &report.rejected[0];
    assert_eq!(r.code, "poor_surface_fit", "{r:?}");
    assert!(
        r.reason.contains("rms") && r.reason.contains("max_plane_rms = 0.50 mm"),
        "{}",
        r.reason
    );
}

// ---------------------------------------------------------------------------------------------
// The new settings

fn problems_of(text: &str) -> Vec<String> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("cell_configs");
    match CellConfig::from_str_in(text, "test", Some(dir)) {
        Ok(_) => vec![],
        Err(e) => e.problems,
    }
}

fn seed_text(name: &str) -> String {
    std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("cell_configs/{name}.toml")),
    )
    .expect("seed cell config")
}

#[test]
fn the_new_plane_keys_are_validated_with_their_key_paths() {
    let planar = seed_text("denso_vs6556_usb_packs").replace(
        "[perception.planar]\n",
        "[perception.planar]\nmax_plane_rms = -0.001\nmax_keypoint_plane_distance = 0.0\n",
    );
    let p = problems_of(&planar);
    for want in [
        "perception.planar.max_plane_rms: must be positive, got -0.001",
        "perception.planar.max_keypoint_plane_distance: must be positive, got 0",
    ] {
        assert!(p.iter().any(|m| m == want), "{want} not in {p:?}");
    }
    let axisymmetric = seed_text("aubo_i3_bobbins").replace(
        "[perception.axisymmetric]\n",
        "[perception.axisymmetric]\ninlier_floor = nan\nmax_plane_rms = -1.0\n",
    );
    let p = problems_of(&axisymmetric);
    for want in [
        "perception.axisymmetric.inlier_floor: must be positive, got NaN",
        "perception.axisymmetric.max_plane_rms: must be positive, got -1",
    ] {
        assert!(p.iter().any(|m| m == want), "{want} not in {p:?}");
    }
    // Valid values load.
    let ok = seed_text("denso_vs6556_usb_packs").replace(
        "[perception.planar]\n",
        "[perception.planar]\nmax_plane_rms = 0.005\nmax_keypoint_plane_distance = 0.008\n",
    );
    assert_eq!(problems_of(&ok), Vec::<String>::new());
}
